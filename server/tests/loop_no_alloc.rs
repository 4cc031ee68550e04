//! The loop thread allocates (and frees) nothing while it runs: commands,
//! swaps, a run, a trip and shutdown included. A counting allocator counts
//! the loop thread's own calls.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
mod common;

use std::time::Duration;

use fingerlab_control::{Gains, Method, Trajectory};
use fingerlab_server::rt_loop::{self, LoopCmd, LoopEvent};

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static CALLS: Cell<usize> = const { Cell::new(0) };
}

/// Set `ALLOC_TRACE=1` to print where the loop thread allocated.
static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

thread_local! {
    static TRACES: std::cell::RefCell<Vec<String>> = const { std::cell::RefCell::new(Vec::new()) };
}

fn note() {
    if COUNTING.with(Cell::get) {
        CALLS.with(|c| c.set(c.get() + 1));
        if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
            COUNTING.with(|c| c.set(false));
            let bt = std::backtrace::Backtrace::force_capture().to_string();
            TRACES.with(|t| t.borrow_mut().push(bt));
            COUNTING.with(|c| c.set(true));
        }
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note();
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_loop_allocates_nothing() {
    TRACE.store(std::env::var_os("ALLOC_TRACE").is_some(), std::sync::atomic::Ordering::Relaxed);
    let (parts, ends) = common::twin_loop(0.001);
    let (cmd_tx, tel_rx, rec_rx, ev_rx) = (ends.commands, ends.telemetry, ends.record, ends.events);
    let looper = std::thread::spawn(move || {
        COUNTING.with(|c| c.set(true));
        let parts = rt_loop::run(parts);
        COUNTING.with(|c| c.set(false));
        drop(parts);
        TRACES.with(|t| for bt in t.borrow().iter().take(4) { eprintln!("--- allocation on the loop thread:\n{bt}"); });
        CALLS.with(Cell::get)
    });
    // everything the loop can be told, built here (allocation is the sender's)
    let cmds = vec![
        LoopCmd::Start { run: 1, seed: 3, samples: 100_000 },
        LoopCmd::SetGains(Gains::new(1.2, 4.0, -0.5, 0.0, 0.8).unwrap()),
        LoopCmd::SetMethod(Method::ProposedInverse),
        LoopCmd::SetReference(Box::new(Trajectory::sine())),
        LoopCmd::SetMethod(Method::CRcf),
        LoopCmd::Estop,
        LoopCmd::Start { run: 2, seed: 4, samples: 50 },
        LoopCmd::Stop,
    ];
    for c in cmds {
        cmd_tx.send(c).unwrap();
        std::thread::sleep(Duration::from_millis(30));
    }
    std::thread::sleep(Duration::from_millis(100));
    cmd_tx.send(LoopCmd::Shutdown).unwrap();
    let calls = looper.join().unwrap();
    let events: Vec<LoopEvent> = ev_rx.try_iter().collect();
    assert!(events.iter().any(|e| matches!(e, LoopEvent::ReferenceInstalled { .. })));
    assert!(events.iter().any(|e| matches!(e, LoopEvent::Tripped { .. })));
    // (a loaded machine skips deadlines: any real run of steps will do)
    assert!(tel_rx.len() > 100 && rec_rx.len() > 50, "the loop ran ({} steps)", tel_rx.len());
    assert_eq!(calls, 0, "the loop thread called the allocator {calls} times");
}
