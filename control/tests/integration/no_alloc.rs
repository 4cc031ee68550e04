//! The per-sample steps allocate nothing (`docs/MODEL.md` §5: no allocation on the loop).
//! A counting allocator counts this thread's allocations around the steps.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use fingerlab_control::sim::Simulation;
use fingerlab_control::{ControllerConfig, Method, Trajectory, TwinParams};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

#[test]
fn controller_twin_and_simulation_steps_allocate_nothing() {
    let mut twin = TwinParams::default();
    twin.disturbance.sinusoids.push(fingerlab_control::twin::SinusoidParams { amplitude_rad: 0.01, frequency_hz: 1.0, phase_rad: 0.0 });
    twin.disturbance.steps.push(fingerlab_control::twin::StepParams { t_s: 5.0, size_rad: 0.02 });
    // a faulty regulator (every part of it) is on the per-sample path too
    twin.regulator = fingerlab_control::RegulatorParams { gain: 0.9, gain_drift_per_s: -0.001, offset_pa: 500.0, dead_band_pa: 200.0 };
    for method in Method::ALL {
        let mut run = Simulation::new(&ControllerConfig::paper(method), &twin, Trajectory::sine(), 1).unwrap();
        run.step();
        let before = allocations();
        for k in 0..600 {
            run.step();
            if k == 300 {
                // a method switch and a gain change between samples are allocation-free too
                run.controller_mut().set_method(Method::ProposedInverse);
                let g = run.controller_mut().gains();
                run.controller_mut().set_gains(g);
            }
        }
        assert_eq!(allocations() - before, 0, "{method} allocated");
    }
    // and the counter works
    let before = allocations();
    // a heap allocation on purpose: the counter must see it
    #[allow(clippy::useless_vec)]
    let v = vec![1u8; 16];
    assert!(allocations() > before && v.len() == 16);
}
