//! Load on the machine for the tests and benches that show a run survives
//! a busy machine (issue 25): `n` busy loops (`while :; do :; done`), each a
//! shell of its own at the default priority, as a compile or an analysis
//! script beside the rig would be.

use std::process::{Child, Command, Stdio};

/// `n` busy loops, ended (killed and reaped) when dropped, also when the
/// test that made them panics.
#[derive(Debug)]
pub struct BusyLoops(Vec<Child>);

impl BusyLoops {
    /// Starts `n` busy loops.
    pub fn start(n: usize) -> Self {
        let loops = (0..n)
            .map(|_| {
                Command::new("sh")
                    .args(["-c", "while :; do :; done"])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .expect("start a busy loop")
            })
            .collect();
        Self(loops)
    }

    /// How many are running (a loop that died would make the load lighter
    /// than claimed).
    pub fn running(&mut self) -> usize {
        self.0.iter_mut().map(|c| matches!(c.try_wait(), Ok(None))).filter(|alive| *alive).count()
    }
}

impl Drop for BusyLoops {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
