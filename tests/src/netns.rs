//! A lab of hosts in Linux network namespaces: one namespace per host, each
//! joined by a veth pair to a bridge in the `router` host's namespace, so
//! that every host reaches every other on 10.77.0.0/24 (the router is
//! 10.77.0.1) and nothing else. Interfaces and addresses exist only inside
//! these namespaces: the veth pairs are made inside them, never in the
//! machine's own. Everything is removed when the [`Lab`] drops, also when a
//! test panics, and a lab left behind by a killed test run is swept away
//! when the next one starts.
//!
//! Processes run on a host with `ip netns exec`; they are killed when their
//! [`HostProc`] drops (before the lab, which owns none of them).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The official zenoh router the lab tests run: `zenohd` on `PATH`, else
/// `~/.cargo/bin/zenohd` (`cargo install zenohd --version 1.10.2 --locked`;
/// scripts/test.sh installs it).
pub fn zenohd() -> Option<std::path::PathBuf> {
    std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join("zenohd")).find(|f| f.is_file()))
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".cargo/bin/zenohd")).filter(|f| f.is_file()))
}

/// The name every namespace of these tests starts with, then the pid of the
/// test process that made it and the number of the lab in that process
/// (tests of one binary run in parallel, each with a lab of its own).
const PREFIX: &str = "flab";

/// Labs made by this process so far.
static LABS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Whether this machine can make network namespaces (root and `ip`).
pub fn available() -> Result<(), String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let euid = status.lines().find_map(|l| l.strip_prefix("Uid:")).and_then(|l| l.split_whitespace().nth(1)).unwrap_or("");
    if euid != "0" {
        return Err("not root: network namespaces need CAP_SYS_ADMIN".into());
    }
    match Command::new("ip").arg("-V").output() {
        Ok(o) if o.status.success() => Ok(()),
        _ => Err("`ip` (iproute2) is not installed".into()),
    }
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip").args(args).output().map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if o.status.success() { Ok(()) } else { Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim())) }
}

/// Removes the namespaces of test processes that are gone.
pub fn sweep_stale() {
    let Ok(o) = Command::new("ip").args(["netns", "list"]).output() else { return };
    for line in String::from_utf8_lossy(&o.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        let Some(rest) = name.strip_prefix(PREFIX) else { continue };
        let Some((pid, _)) = rest.split_once('-') else { continue };
        if pid.parse::<u32>().is_ok() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

/// The lab's namespaces.
pub struct Lab {
    hosts: Vec<(String, String)>,
}

impl Lab {
    /// Makes host `router` (10.77.0.1, the bridge) and one host per name
    /// (10.77.0.2, .3, ...), in namespaces no other lab uses (named
    /// `flab<pid>-<n>-<host>`). Sweeps stale labs first. A lab half made is
    /// removed again when this fails.
    pub fn new(hosts: &[&str]) -> Result<Self, String> {
        sweep_stale();
        let id = format!("{PREFIX}{}-{}", std::process::id(), LABS.fetch_add(1, std::sync::atomic::Ordering::Relaxed));
        let mut lab = Lab { hosts: vec![] };
        let router = format!("{id}-router");
        ip(&["netns", "add", &router])?;
        lab.hosts.push(("router".into(), router.clone()));
        ip(&["-n", &router, "link", "set", "lo", "up"])?;
        ip(&["-n", &router, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &router, "addr", "add", "10.77.0.1/24", "dev", "br0"])?;
        ip(&["-n", &router, "link", "set", "br0", "up"])?;
        for (i, h) in hosts.iter().enumerate() {
            let ns = format!("{id}-{h}");
            ip(&["netns", "add", &ns])?;
            lab.hosts.push((h.to_string(), ns.clone()));
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            // made inside the host's namespace, its peer end moved straight into the router's
            ip(&["-n", &ns, "link", "add", "eth0", "type", "veth", "peer", "name", h, "netns", &router])?;
            ip(&["-n", &router, "link", "set", h, "master", "br0", "up"])?;
            ip(&["-n", &ns, "addr", "add", &format!("{}/24", Self::addr_of(i + 2)), "dev", "eth0"])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
        }
        Ok(lab)
    }

    fn addr_of(n: usize) -> String {
        format!("10.77.0.{n}")
    }

    /// The namespace of host `host`.
    pub fn ns(&self, host: &str) -> &str {
        self.hosts.iter().find(|(h, _)| h == host).map(|(_, n)| n.as_str()).unwrap_or_else(|| panic!("no host {host}"))
    }

    /// The address of host `host`.
    pub fn addr(&self, host: &str) -> String {
        let i = self.hosts.iter().position(|(h, _)| h == host).unwrap_or_else(|| panic!("no host {host}"));
        Self::addr_of(i + 1)
    }

    /// A command that runs `program` on `host`.
    pub fn command(&self, host: &str, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", self.ns(host)]).arg(program);
        c
    }

    /// Runs `program args` on `host` to its end.
    pub fn run(&self, host: &str, program: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
        let mut c = self.command(host, program);
        c.args(args);
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().expect("ip netns exec")
    }

    /// Starts `program args` on `host`, its stdout lines on a channel.
    pub fn spawn(&self, host: &str, program: &Path, args: &[&str], log: &Path) -> HostProc {
        let mut c = self.command(host, program);
        c.args(args);
        HostProc::start(c, log)
    }

    /// Makes address `addr` unreachable from `host`: a blackhole route for
    /// it in `host`'s namespace (so a test shows that `host`'s traffic takes
    /// another way). Gone with the lab.
    pub fn unroute(&self, host: &str, addr: &str) -> Result<(), String> {
        ip(&["-n", self.ns(host), "route", "add", "blackhole", &format!("{addr}/32")])
    }

    /// Takes host `host`'s link down (`false`) or up again.
    pub fn link(&self, host: &str, up: bool) -> Result<(), String> {
        ip(&["-n", self.ns(host), "link", "set", "eth0", if up { "up" } else { "down" }])
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        for (_, ns) in self.hosts.iter().rev() {
            // a process still inside keeps a namespace alive, not its name
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

/// A process on a host of the lab: killed when dropped.
pub struct HostProc {
    /// The child (`ip netns exec` execs the program: this is its pid).
    pub child: Child,
    /// Its stdout, line by line.
    pub lines: mpsc::Receiver<String>,
}

impl HostProc {
    /// Starts `c` (on this host, or in a namespace when `c` is an `ip netns
    /// exec`), its stdout read line by line, its stderr into `log`.
    pub fn start(mut c: Command, log: &Path) -> HostProc {
        c.stdin(Stdio::null()).stdout(Stdio::piped());
        c.stderr(std::fs::File::create(log).map(Stdio::from).unwrap_or_else(|_| Stdio::null()));
        let mut child = c.spawn().unwrap_or_else(|e| panic!("start {:?}: {e}", c.get_program()));
        let (tx, rx) = mpsc::channel();
        if let Some(out) = child.stdout.take() {
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            });
        }
        HostProc { child, lines: rx }
    }

    /// Waits up to `timeout` for a line that satisfies `pred`; returns it.
    pub fn wait_line(&self, timeout: Duration, pred: impl Fn(&str) -> bool) -> Option<String> {
        let end = Instant::now() + timeout;
        loop {
            let left = end.checked_duration_since(Instant::now())?;
            match self.lines.recv_timeout(left) {
                Ok(l) if pred(&l) => return Some(l),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }

    /// Every line printed so far.
    pub fn drain(&self) -> Vec<String> {
        self.lines.try_iter().collect()
    }

    /// Waits up to `timeout` for the process to exit (killing it then), and
    /// returns every line it printed that [`Self::wait_line`] did not take,
    /// to the last one: the reader of its stdout is still reading what the
    /// pipe holds when the process has exited, so this reads until the pipe's
    /// end (a [`Self::drain`] right after the exit can miss the last lines).
    pub fn finish(&mut self, timeout: Duration) -> Vec<String> {
        let end = Instant::now() + timeout;
        while self.child.try_wait().ok().flatten().is_none() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(50));
        }
        self.kill();
        let mut lines = Vec::new();
        // the pipe is closed now: its reader ends as soon as it has read the rest
        while let Ok(l) = self.lines.recv_timeout(Duration::from_secs(5)) {
            lines.push(l);
        }
        lines
    }

    /// Kills it now.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for HostProc {
    fn drop(&mut self) {
        self.kill();
    }
}
