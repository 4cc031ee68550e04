//! Real-time scheduling for the loop thread, and a lower level for the
//! camera's threads, where the OS allows it (docs/ARCHITECTURE.md, Processes:
//! scheduling).
//!
//! `[realtime] priority = "auto"` (the default) asks for SCHED_FIFO at
//! [`AUTO_PRIORITY`] and locks memory when the process may (root,
//! CAP_SYS_NICE, or an RLIMIT_RTPRIO that allows the level, as the systemd
//! unit sets), and otherwise runs on the default scheduler with one warning
//! line saying how to allow it. A runaway real-time thread cannot freeze the
//! machine: "auto" takes SCHED_FIFO only while the kernel's RT throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`) is on, and the loop's spin before
//! each deadline is bounded by `spin_us` ([`sleep_then_spin`]).

use std::time::{Duration, Instant};

/// The SCHED_FIFO level "auto" gives the loop thread: mid-range, as
/// ros2_control and PREEMPT_RT setups use, below the kernel's own threaded
/// interrupts and watchdogs (which run at 50 or 99 on RT kernels: equal to the
/// former is fine, both are FIFO and short).
pub const AUTO_PRIORITY: i32 = 50;

/// How far below the loop the camera process and the server's vision thread
/// run: above ordinary work (every SCHED_OTHER thread), below the loop.
pub const HELPER_BELOW_LOOP: i32 = 10;

/// The configured scheduling of the loop thread (`[realtime] priority`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Priority {
    /// SCHED_FIFO at [`AUTO_PRIORITY`] where permitted, else the default scheduler.
    Auto,
    /// `0`: the default scheduler; `1..=99`: that SCHED_FIFO level, or a refusal.
    Fixed(i32),
}

/// What the loop thread got.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scheduling {
    /// The SCHED_FIFO level granted, if any.
    pub fifo: Option<i32>,
    /// Memory locked (mlockall).
    pub memory_locked: bool,
    /// What was done and refused, for the banner and `status`.
    pub message: String,
    /// For "auto" without permission: one line saying how to allow it.
    pub warning: Option<String>,
}

impl Scheduling {
    /// The level for the camera process and the vision thread: below the loop, if it runs SCHED_FIFO.
    pub fn helper_priority(&self) -> Option<i32> {
        self.fifo.map(|p| (p - HELPER_BELOW_LOOP).max(1))
    }
}

/// Whether the kernel's RT throttling is on (`sched_rt_runtime_us` not -1):
/// real-time threads then leave the rest of the machine at least
/// `1 - runtime/period` of every period (5 % by default).
pub fn rt_throttling() -> Option<(i64, i64)> {
    let read = |f: &str| std::fs::read_to_string(format!("/proc/sys/kernel/{f}")).ok().and_then(|s| s.trim().parse::<i64>().ok());
    match (read("sched_rt_runtime_us"), read("sched_rt_period_us")) {
        (Some(r), Some(p)) if r >= 0 => Some((r, p)),
        _ => None,
    }
}

fn lock_memory() -> Result<(), std::io::Error> {
    // no page faults on the loop: lock the process's memory (as real-time programs do)
    // SAFETY: plain syscall with valid flags.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// Sets SCHED_FIFO `priority` on the calling thread.
pub fn set_fifo(priority: i32) -> Result<(), std::io::Error> {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: plain syscall on the calling thread with a valid parameter struct.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// Applies SCHED_FIFO `priority` (if > 0) and pins to `cpu` (if given) for
/// the calling thread; says what was done and what the OS refused.
pub fn apply(priority: i32, cpu: Option<usize>) -> String {
    apply_policy(Priority::Fixed(priority), cpu).message
}

/// Applies the configured scheduling and pinning to the calling thread.
pub fn apply_policy(priority: Priority, cpu: Option<usize>) -> Scheduling {
    let mut notes = Vec::new();
    let mut s = Scheduling { fifo: None, memory_locked: false, message: String::new(), warning: None };
    match priority {
        Priority::Fixed(p) if p > 0 => {
            match lock_memory() {
                Ok(()) => {
                    s.memory_locked = true;
                    notes.push("memory locked (mlockall)".to_string());
                }
                Err(e) => notes.push(format!("mlockall refused by the OS ({e})")),
            }
            match set_fifo(p) {
                Ok(()) => {
                    s.fifo = Some(p);
                    notes.push(format!("loop thread runs SCHED_FIFO priority {p}"));
                }
                Err(e) => notes.push(format!("SCHED_FIFO priority {p} refused by the OS ({e}); the loop runs on the default scheduler")),
            }
        }
        Priority::Fixed(_) => notes.push("loop thread on the default scheduler (realtime.priority = 0)".to_string()),
        Priority::Auto => {
            let p = AUTO_PRIORITY;
            let refused = if rt_throttling().is_none() {
                Some("the kernel's RT throttling is off (kernel.sched_rt_runtime_us = -1), so a runaway real-time thread could freeze the machine".to_string())
            } else {
                set_fifo(p).err().map(|e| format!("the OS refused it ({e})"))
            };
            match refused {
                None => {
                    s.fifo = Some(p);
                    notes.push(format!("loop thread runs SCHED_FIFO priority {p} (realtime.priority = \"auto\")"));
                    match lock_memory() {
                        Ok(()) => {
                            s.memory_locked = true;
                            notes.push("memory locked (mlockall)".to_string());
                        }
                        Err(e) => notes.push(format!("mlockall refused by the OS ({e}; allow it with LimitMEMLOCK=infinity)")),
                    }
                }
                Some(why) => {
                    notes.push("loop thread on the default scheduler (realtime.priority = \"auto\": real-time not permitted)".to_string());
                    s.warning = Some(format!(
                        "WARNING: real-time scheduling not used: {why}. To allow SCHED_FIFO {p} for the loop: run as root, or give the binary \
                         CAP_SYS_NICE (sudo setcap cap_sys_nice,cap_ipc_lock+ep fingerlab-server), or raise RLIMIT_RTPRIO to {p} \
                         (LimitRTPRIO=99 as deploy/fingerlab-server.service does; `ulimit -r {p}` in a shell allowed to); \
                         realtime.priority = 0 turns this off without the warning"
                    ));
                }
            }
        }
    }
    if let Some(cpu) = cpu {
        // SAFETY: cpu_set_t is plain data; CPU_SET writes inside it; the syscall reads it.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc == 0 {
            notes.push(format!("pinned to CPU {cpu}"));
        } else {
            notes.push(format!("pinning to CPU {cpu} refused by the OS ({})", std::io::Error::last_os_error()));
        }
    }
    s.message = notes.join("; ");
    s
}

/// The SCHED_FIFO level the loop thread will get for `priority`, found on a
/// throwaway thread (so that the camera's threads, started before the loop,
/// can be placed below it).
pub fn would_grant(priority: Priority) -> Option<i32> {
    let level = match priority {
        Priority::Auto if rt_throttling().is_some() => AUTO_PRIORITY,
        Priority::Fixed(p) if p > 0 => p,
        _ => return None,
    };
    std::thread::spawn(move || set_fifo(level).is_ok()).join().unwrap_or(false).then_some(level)
}

/// The calling thread's scheduling policy and level (`SCHED_OTHER` is 0).
pub fn current() -> (i32, i32) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscalls on the calling thread; `param` is a valid out-parameter.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        libc::sched_getparam(0, &mut param);
        (policy, param.sched_priority)
    }
}

/// Waits until `deadline` as the loop thread does: sleeps until `spin`
/// before it, then spins the rest (a sleep alone wakes up to a scheduler
/// tick late). The spin never lasts longer than `spin` after the sleep
/// returns (and not at all when the deadline has passed): a real-time loop
/// leaves the CPU to others for all but `spin` of each period. Allocates
/// nothing and takes no lock.
pub fn sleep_then_spin(deadline: Instant, spin: Duration) {
    let now = Instant::now();
    if deadline > now + spin {
        std::thread::sleep(deadline - now - spin);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spin_before_a_deadline_is_bounded() {
        let spin = Duration::from_micros(300);
        // a deadline well ahead: sleeps most of it, spins at most `spin`
        let start = Instant::now();
        let deadline = start + Duration::from_millis(20);
        let cpu_before = thread_cpu();
        sleep_then_spin(deadline, spin);
        let busy = thread_cpu() - cpu_before;
        assert!(Instant::now() >= deadline);
        // the thread's CPU time over a 20 ms wait: the spin plus slack, never the whole wait
        assert!(busy < Duration::from_millis(5), "{busy:?} of CPU for a 20 ms wait with a 300 us spin");
        // a deadline already passed: no spin at all
        let t = Instant::now();
        sleep_then_spin(t - Duration::from_millis(1), spin);
        assert!(t.elapsed() < Duration::from_millis(1));
    }

    fn thread_cpu() -> Duration {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: valid out-parameter for a plain syscall.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
    }

    #[test]
    fn off_means_off_and_helpers_run_below_the_loop() {
        let s = apply_policy(Priority::Fixed(0), None);
        assert_eq!((s.fifo, s.warning), (None, None));
        assert!(s.message.contains("default scheduler (realtime.priority = 0)"), "{}", s.message);
        let granted = Scheduling { fifo: Some(AUTO_PRIORITY), memory_locked: true, message: String::new(), warning: None };
        assert_eq!(granted.helper_priority(), Some(AUTO_PRIORITY - HELPER_BELOW_LOOP));
        assert_eq!(Scheduling { fifo: Some(3), ..granted.clone() }.helper_priority(), Some(1));
        assert_eq!(Scheduling { fifo: None, ..granted }.helper_priority(), None);
    }

    #[test]
    fn auto_takes_fifo_where_permitted_and_warns_once_where_not() {
        // on a thread of its own: the test runner's threads keep their scheduling
        let s = std::thread::spawn(|| {
            let s = apply_policy(Priority::Auto, None);
            (s, current())
        })
        .join()
        .unwrap();
        let (s, (policy, level)) = s;
        match s.fifo {
            Some(p) => {
                assert_eq!((p, policy, level), (AUTO_PRIORITY, libc::SCHED_FIFO, AUTO_PRIORITY));
                assert!(s.warning.is_none() && s.message.contains("SCHED_FIFO priority 50"), "{s:?}");
                assert!(rt_throttling().is_some(), "auto took real time with RT throttling off");
            }
            None => {
                assert_eq!(policy, libc::SCHED_OTHER);
                let w = s.warning.expect("one warning line");
                assert!(w.starts_with("WARNING") && w.contains("CAP_SYS_NICE") && w.contains("RLIMIT_RTPRIO") && !w.contains('\n'), "{w}");
                assert!(s.message.contains("default scheduler"), "{}", s.message);
            }
        }
    }
}
