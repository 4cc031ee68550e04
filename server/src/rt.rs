//! Real-time scheduling for the loop thread, where the OS allows it.

/// Applies SCHED_FIFO `priority` (if > 0) and pins to `cpu` (if given) for
/// the calling thread; says what was done and what the OS refused.
pub fn apply(priority: i32, cpu: Option<usize>) -> String {
    let mut notes = Vec::new();
    if priority > 0 {
        // no page faults on the loop: lock the process's memory (as real-time programs do)
        // SAFETY: plain syscall with valid flags.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            notes.push("memory locked (mlockall)".to_string());
        } else {
            notes.push(format!("mlockall refused by the OS ({})", std::io::Error::last_os_error()));
        }
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: plain syscall on the calling thread with a valid parameter struct.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            notes.push(format!("loop thread runs SCHED_FIFO priority {priority}"));
        } else {
            notes.push(format!(
                "SCHED_FIFO priority {priority} refused by the OS ({}); the loop runs on the default scheduler",
                std::io::Error::last_os_error()
            ));
        }
    } else {
        notes.push("loop thread on the default scheduler (realtime.priority = 0)".to_string());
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
    notes.join("; ")
}

/// Waits until `deadline` as the loop thread does: sleeps until `spin`
/// before it, then spins the rest (a sleep alone wakes up to a scheduler
/// tick late). Allocates nothing and takes no lock.
pub fn sleep_then_spin(deadline: std::time::Instant, spin: std::time::Duration) {
    let now = std::time::Instant::now();
    if deadline > now + spin {
        std::thread::sleep(deadline - now - spin);
    }
    while std::time::Instant::now() < deadline {
        std::hint::spin_loop();
    }
}
