//! The camera process when the server runs it (`camera.spawn = true`): a
//! [`Supervised`] child whose process id shows in `status` and whose ends
//! and failed starts go to the `events` stream as `camera.exited` and
//! `camera.spawn_failed`.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use super::Notify;
use super::shared::CameraShared;
use crate::child::{Backoff, ChildEvent, Supervised};

/// The camera process the server started, watched and restarted.
pub struct CameraProcess {
    child: Supervised,
}

impl CameraProcess {
    /// Starts `command` (program and arguments) and starts it again, after a
    /// pause, whenever it ends, until [`CameraProcess::stop`].
    /// `fifo`: the SCHED_FIFO level of the process (below the loop's), if the loop runs real-time.
    pub fn spawn(command: Vec<String>, shared: Arc<CameraShared>, notify: Notify, fifo: Option<i32>) -> anyhow::Result<Self> {
        anyhow::ensure!(!command.is_empty(), "camera.command is empty");
        let program = command[0].clone();
        let on_event = Box::new(move |e: &ChildEvent| match e {
            ChildEvent::Started { pid } => shared.pid.store(*pid, Ordering::Relaxed),
            ChildEvent::SpawnFailed { .. } => notify("camera.spawn_failed", e.message("camera process", &program)),
            ChildEvent::Exited { .. } => {
                shared.pid.store(0, Ordering::Relaxed);
                notify("camera.exited", e.message("camera process", &program));
            }
        });
        Ok(Self { child: Supervised::spawn_scheduled("camera process", command, Backoff::default(), fifo, on_event)? })
    }

    /// Stops the camera process.
    pub fn stop(self) {
        self.child.stop();
    }
}
