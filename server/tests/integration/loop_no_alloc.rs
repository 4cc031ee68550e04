//! The loop thread allocates (and frees) nothing while it runs: commands,
//! swaps, a run, a trip and shutdown included. A counting allocator counts
//! the loop thread's own calls.

use crate::common;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use std::time::{Duration, Instant};

use fingerlab_control::{Gains, Method, Trajectory};
use fingerlab_server::rt_loop::{self, LoopCmd, LoopEvent, StopReason};
use fingerlab_server::supervisor::Supervisor;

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

/// Receives loop events until one matches `want` (or 30 s pass), keeping them all in `seen`.
fn wait_event(rx: &crossbeam_channel::Receiver<LoopEvent>, seen: &mut Vec<LoopEvent>, want: impl Fn(&LoopEvent) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !seen.iter().any(&want) {
        match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(e) => seen.push(e),
            Err(_) => panic!("the loop never reported the event waited for; it reported {seen:?}"),
        }
    }
}

/// Waits until the loop has handed on `n` more steps than `from`.
fn wait_steps(rx: &crossbeam_channel::Receiver<fingerlab_server::rt_loop::Telemetry>, from: usize, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while rx.len() < from + n {
        assert!(Instant::now() < deadline, "the loop made {} steps, not {n}", rx.len() - from);
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn the_loop_allocates_nothing() {
    TRACE.store(std::env::var_os("ALLOC_TRACE").is_some(), std::sync::atomic::Ordering::Relaxed);
    let (mut parts, ends) = common::twin_loop(0.001);
    // a busy machine makes a 1 kHz loop miss deadlines, and the deadline
    // watchdog would end the runs early and at random: here it never trips
    // (the trip path is taken by the emergency stop; loop_commands tests the watchdog)
    parts.supervisor = Supervisor::new(60e3, 1e6, 0.001, 3, u32::MAX);
    let (cmd_tx, tel_rx, rec_rx, ev_rx) = (ends.commands, ends.telemetry, ends.record, ends.events);
    let looper = std::thread::spawn(move || {
        COUNTING.with(|c| c.set(true));
        let parts = rt_loop::run(parts);
        COUNTING.with(|c| c.set(false));
        drop(parts);
        TRACES.with(|t| {
            for bt in t.borrow().iter().take(4) {
                eprintln!("--- allocation on the loop thread:\n{bt}");
            }
        });
        CALLS.with(Cell::get)
    });
    // everything the loop can be told, built here (allocation is the sender's);
    // each is sent once the loop has taken the one before and run on for 100 steps
    let mut seen = vec![];
    let step = |cmd: LoopCmd, taken: &dyn Fn(&LoopEvent) -> bool, seen: &mut Vec<LoopEvent>| {
        cmd_tx.send(cmd).unwrap();
        wait_event(&ev_rx, seen, taken);
        wait_steps(&tel_rx, tel_rx.len(), 100);
    };
    step(LoopCmd::Start { run: 1, seed: 3, samples: 100_000 }, &|e| matches!(e, LoopEvent::RunStarted { run: 1, .. }), &mut seen);
    step(LoopCmd::SetGains(Gains::new(1.2, 4.0, -0.5, 0.0, 0.8).unwrap()), &|e| matches!(e, LoopEvent::GainsChanged { .. }), &mut seen);
    step(LoopCmd::SetMethod(Method::ProposedInverse), &|e| matches!(e, LoopEvent::MethodSwitched { method: Method::ProposedInverse, .. }), &mut seen);
    step(LoopCmd::SetReference(Box::new(Trajectory::sine())), &|e| matches!(e, LoopEvent::ReferenceInstalled { .. }), &mut seen);
    step(LoopCmd::SetMethod(Method::CRcf), &|e| matches!(e, LoopEvent::MethodSwitched { method: Method::CRcf, .. }), &mut seen);
    step(LoopCmd::Estop, &|e| matches!(e, LoopEvent::RunStopped { run: 1, .. }), &mut seen);
    step(LoopCmd::Start { run: 2, seed: 4, samples: 50 }, &|e| matches!(e, LoopEvent::RunStopped { run: 2, .. }), &mut seen);
    step(LoopCmd::Start { run: 3, seed: 5, samples: 100_000 }, &|e| matches!(e, LoopEvent::RunStarted { run: 3, .. }), &mut seen);
    step(LoopCmd::Stop, &|e| matches!(e, LoopEvent::RunStopped { run: 3, .. }), &mut seen);
    cmd_tx.send(LoopCmd::Shutdown).unwrap();
    let calls = looper.join().unwrap();
    seen.extend(ev_rx.try_iter());
    assert!(seen.iter().any(|e| matches!(e, LoopEvent::RunStopped { run: 1, reason: StopReason::Tripped(_), .. })), "{seen:?}");
    assert!(seen.iter().any(|e| matches!(e, LoopEvent::RunStopped { run: 2, samples: 50, reason: StopReason::Completed, .. })), "{seen:?}");
    assert!(seen.iter().any(|e| matches!(e, LoopEvent::RunStopped { run: 3, reason: StopReason::Stopped, .. })), "{seen:?}");
    assert!(seen.iter().any(|e| matches!(e, LoopEvent::Ended { .. })));
    // runs 1 and 3 went on for at least 500 and 100 steps, run 2 was completed
    assert!(tel_rx.len() >= 900 && rec_rx.len() >= 650, "the loop ran ({} steps, {} recorded)", tel_rx.len(), rec_rx.len());
    assert_eq!(calls, 0, "the loop thread called the allocator {calls} times");
}

#[test]
fn the_counting_allocator_counts() {
    // the same counting a loop thread gets, on a thread that allocates, reallocates and frees
    let calls = std::thread::spawn(|| {
        COUNTING.with(|c| c.set(true));
        let mut v: Vec<u64> = Vec::with_capacity(1);
        v.extend(0..100);
        drop(std::hint::black_box(v));
        COUNTING.with(|c| c.set(false));
        CALLS.with(Cell::get)
    })
    .join()
    .unwrap();
    assert!(calls >= 3, "an allocation, a reallocation and a free counted {calls} calls");
}
