//! A child process the server starts, watches and starts again when it ends
//! (the camera process today; any helper process tomorrow).
//!
//! One watcher thread per child: it spawns the process, polls it, and after
//! it ends waits a backoff that doubles while the child keeps dying young
//! and falls back to the minimum once it has run a while. The child is
//! spawned *from the watcher thread*, which lives as long as the
//! [`Supervised`] handle does: `PR_SET_PDEATHSIG` follows the spawning thread,
//! so the child gets SIGTERM if the server dies. Dropping the handle (or
//! [`Supervised::stop`]) sends SIGTERM, waits up to 2 s, then kills.
//!
//! What happens is reported through a callback ([`ChildEvent`]) and can be
//! read at any time ([`Supervised::state`]); the wording of the reports is
//! the caller's, from [`ChildEvent::message`] and [`ChildEvent::code`].

use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long to wait before starting a child again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// The first wait, and the wait after a child that ran longer than `settled`.
    pub min: Duration,
    /// The longest wait.
    pub max: Duration,
    /// A child that ran this long is healthy: its next wait is `min` again.
    pub settled: Duration,
    /// The wait after the program could not be started at all.
    pub spawn_failed: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self { min: Duration::from_millis(500), max: Duration::from_secs(8), settled: Duration::from_secs(10), spawn_failed: Duration::from_secs(2) }
    }
}

impl Backoff {
    /// The wait after a child that ran for `ran`, when the wait before was `previous`.
    pub fn next(&self, previous: Duration, ran: Duration) -> Duration {
        if ran > self.settled { self.min } else { (previous * 2).clamp(self.min, self.max) }
    }
}

/// What the watcher saw.
#[derive(Debug)]
pub enum ChildEvent {
    /// The child runs with this process id.
    Started {
        /// Its process id.
        pid: u32,
    },
    /// The program could not be started; the watcher tries again after `retry_in`.
    SpawnFailed {
        /// Why.
        error: std::io::Error,
        /// The wait before the next try.
        retry_in: Duration,
    },
    /// The child ended; it is started again after `restart_in`.
    Exited {
        /// How it ended.
        status: ExitStatus,
        /// The wait before it is started again.
        restart_in: Duration,
    },
}

impl ChildEvent {
    /// A short code: `started`, `spawn_failed`, `exited`.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Started { .. } => "started",
            Self::SpawnFailed { .. } => "spawn_failed",
            Self::Exited { .. } => "exited",
        }
    }

    /// The event as a person reads it, for the child called `name` running `program`.
    pub fn message(&self, name: &str, program: &str) -> String {
        match self {
            Self::Started { pid } => format!("the {name} runs as process {pid}"),
            Self::SpawnFailed { error, .. } => format!("cannot start the {name} {program:?}: {error}"),
            Self::Exited { status, restart_in } => format!("the {name} ended ({status}); starting it again in {:.1} s", restart_in.as_secs_f64()),
        }
    }
}

/// Where a supervised child is, readable from any thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChildState {
    /// Its process id while it runs.
    pub pid: Option<u32>,
    /// How many times it was started.
    pub starts: u64,
    /// How many times it ended.
    pub exits: u64,
}

#[derive(Debug, Default)]
struct Counters {
    pid: AtomicU32,
    starts: AtomicU64,
    exits: AtomicU64,
}

/// What to report to.
pub type OnEvent = Box<dyn Fn(&ChildEvent) + Send>;

/// A supervised child process: started again whenever it ends, killed when this is dropped.
pub struct Supervised {
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    thread: Option<JoinHandle<()>>,
}

impl Supervised {
    /// Starts `command` (program and arguments) under the name `name` (a
    /// person reads it; its watcher thread is called after it) and starts it
    /// again after `backoff` whenever it ends, until the handle is dropped.
    pub fn spawn(name: &str, command: Vec<String>, backoff: Backoff, on_event: OnEvent) -> anyhow::Result<Self> {
        Self::spawn_scheduled(name, command, backoff, None, on_event)
    }

    /// [`Supervised::spawn`], the child (every thread it starts) at SCHED_FIFO `fifo` if given and the OS allows.
    pub fn spawn_scheduled(name: &str, command: Vec<String>, backoff: Backoff, fifo: Option<i32>, on_event: OnEvent) -> anyhow::Result<Self> {
        anyhow::ensure!(!command.is_empty(), "the command line of the {name} is empty");
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(Counters::default());
        let (s, c) = (stop.clone(), counters.clone());
        let thread = std::thread::Builder::new().name(name.replace(' ', "-")).spawn(move || watch(&command, backoff, fifo, &*on_event, &s, &c))?;
        Ok(Self { stop, counters, thread: Some(thread) })
    }

    /// Where the child is now.
    pub fn state(&self) -> ChildState {
        let pid = self.counters.pid.load(Ordering::Relaxed);
        ChildState { pid: (pid != 0).then_some(pid), starts: self.counters.starts.load(Ordering::Relaxed), exits: self.counters.exits.load(Ordering::Relaxed) }
    }

    /// Stops the child (SIGTERM, then SIGKILL after 2 s) and its watcher.
    pub fn stop(self) {
        drop(self);
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn watch(command: &[String], backoff: Backoff, fifo: Option<i32>, on_event: &dyn Fn(&ChildEvent), stop: &AtomicBool, counters: &Counters) {
    let mut wait = Duration::ZERO;
    while !stop.load(Ordering::Relaxed) {
        let mut c = match start(command, fifo) {
            Ok(c) => c,
            Err(error) => {
                on_event(&ChildEvent::SpawnFailed { error, retry_in: backoff.spawn_failed });
                sleep_unless(stop, backoff.spawn_failed);
                continue;
            }
        };
        counters.pid.store(c.id(), Ordering::Relaxed);
        counters.starts.fetch_add(1, Ordering::Relaxed);
        on_event(&ChildEvent::Started { pid: c.id() });
        let started = Instant::now();
        let status = loop {
            if stop.load(Ordering::Relaxed) {
                terminate(&mut c);
                counters.pid.store(0, Ordering::Relaxed);
                return;
            }
            if let Ok(Some(st)) = c.try_wait() {
                break st;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        counters.pid.store(0, Ordering::Relaxed);
        counters.exits.fetch_add(1, Ordering::Relaxed);
        wait = backoff.next(wait, started.elapsed());
        on_event(&ChildEvent::Exited { status, restart_in: wait });
        sleep_unless(stop, wait);
    }
}

fn sleep_unless(stop: &AtomicBool, d: Duration) {
    let until = Instant::now() + d;
    while !stop.load(Ordering::Relaxed) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn start(command: &[String], fifo: Option<i32>) -> std::io::Result<Child> {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(&command[0]);
    cmd.args(&command[1..]).stdin(Stdio::null());
    // SAFETY: prctl and sched_setscheduler are async-signal-safe syscalls; the
    // first only asks the kernel to send SIGTERM to the child when the thread
    // that spawned it ends, the second sets the child's scheduling.
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            // sched_setscheduler is a plain syscall; a refusal leaves the default scheduler
            if let Some(p) = fifo {
                let param = libc::sched_param { sched_priority: p };
                libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
            }
            Ok(())
        });
    }
    cmd.spawn()
}

fn terminate(c: &mut Child) {
    // SAFETY: sends SIGTERM to our own child.
    unsafe {
        libc::kill(c.id() as i32, libc::SIGTERM);
    }
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        if let Ok(Some(_)) = c.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    fn quick() -> Backoff {
        Backoff { min: Duration::from_millis(20), max: Duration::from_millis(80), settled: Duration::from_secs(10), spawn_failed: Duration::from_millis(20) }
    }

    fn recording() -> (Arc<Mutex<Vec<String>>>, OnEvent) {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        (seen, Box::new(move |e: &ChildEvent| s.lock().unwrap().push(e.code().to_string())))
    }

    fn wait_until(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
        let until = Instant::now() + limit;
        while Instant::now() < until {
            if f() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        f()
    }

    #[test]
    fn backoff_doubles_while_the_child_dies_young_and_resets_once_it_settled() {
        let b = Backoff::default();
        let young = Duration::from_secs(1);
        let mut w = Duration::ZERO;
        let mut waits = vec![];
        for _ in 0..6 {
            w = b.next(w, young);
            waits.push(w.as_millis());
        }
        assert_eq!(waits, [500, 1000, 2000, 4000, 8000, 8000]);
        assert_eq!(b.next(Duration::from_secs(8), Duration::from_secs(11)), Duration::from_millis(500));
    }

    #[test]
    fn a_child_that_fails_is_started_again() {
        let (seen, on_event) = recording();
        let child = Supervised::spawn("test child", vec!["false".into()], quick(), on_event).unwrap();
        assert!(wait_until(Duration::from_secs(5), || child.state().starts >= 3), "started only {} times", child.state().starts);
        assert!(child.state().exits >= 2);
        drop(child);
        let seen = seen.lock().unwrap();
        assert_eq!(seen[..4], ["started", "exited", "started", "exited"]);
    }

    #[test]
    fn a_running_child_reports_its_pid_and_is_killed_on_drop() {
        let (_, on_event) = recording();
        let child = Supervised::spawn("test sleeper", vec!["sleep".into(), "30".into()], quick(), on_event).unwrap();
        assert!(wait_until(Duration::from_secs(5), || child.state().pid.is_some()));
        let pid = child.state().pid.unwrap();
        assert_eq!(child.state().exits, 0);
        let t = Instant::now();
        drop(child);
        // reaped by the watcher: the process id no longer exists
        // SAFETY: signal 0 only asks whether the process exists.
        assert_eq!(unsafe { libc::kill(pid as i32, 0) }, -1);
        assert!(t.elapsed() < Duration::from_secs(2), "sleep should end on SIGTERM, took {:?}", t.elapsed());
    }

    #[test]
    fn a_missing_program_is_reported_and_tried_again() {
        let (seen, on_event) = recording();
        let child = Supervised::spawn("test ghost", vec!["/nonexistent/fingerlab-no-such-program".into()], quick(), on_event).unwrap();
        assert!(wait_until(Duration::from_secs(5), || seen.lock().unwrap().len() >= 2));
        assert_eq!(child.state().starts, 0);
        drop(child);
        assert!(seen.lock().unwrap().iter().all(|c| c == "spawn_failed"));
    }

    #[test]
    fn an_empty_command_line_is_refused() {
        let (_, on_event) = recording();
        assert!(Supervised::spawn("test nothing", vec![], quick(), on_event).is_err());
    }

    #[test]
    fn messages_name_the_child() {
        let e = ChildEvent::SpawnFailed { error: std::io::Error::from(std::io::ErrorKind::NotFound), retry_in: Duration::from_secs(2) };
        assert!(e.message("camera process", "cam").starts_with("cannot start the camera process \"cam\": "));
    }
}
