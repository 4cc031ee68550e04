//! Benchmarks P1 and P2 of docs/BENCHMARKS.md, and the robustness grid of
//! `docs/MODEL.md` §12 (its time is in docs/BENCHMARKS.md).
//!
//! P1: one controller step per method (n = 64 thresholds), and one twin sample.
//! P2: a 60 s staircase run on the twin (1 ms sub-steps), and `compare` of
//!     6 methods x 5 seeds (the computation; files and figures are the CLI's).
//!
//! Grid: the robustness grid of `docs/MODEL.md` §12, 6 methods x 60 plants
//!     (360 runs of the 60 s staircase).
//!
//! Run: `cargo bench -p fingerlab-control --bench control`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fingerlab_control::robustness::grid;
use fingerlab_control::sim::{compare, simulate};
use fingerlab_control::{Controller, ControllerConfig, Method, Trajectory, Twin, TwinParams};

/// (r, y) pairs of a real closed-loop run, so the controller sees realistic states.
fn closed_loop_inputs() -> Vec<(f64, f64)> {
    let samples = simulate(&ControllerConfig::paper(Method::Proposed), &TwinParams::default(), &Trajectory::staircase(), 60.0, 1).unwrap();
    samples.iter().map(|s| (s.reference_rad, s.angle_rad)).collect()
}

fn p1_controller_step(c: &mut Criterion) {
    let inputs = closed_loop_inputs();
    let mut group = c.benchmark_group("p1_controller_step");
    for method in Method::ALL {
        let mut controller = Controller::new(&ControllerConfig::paper(method)).unwrap();
        let mut k = 0;
        group.bench_function(method.id(), |b| {
            b.iter(|| {
                let (r, y) = inputs[k];
                k = (k + 1) % inputs.len();
                if k == 0 {
                    controller.reset();
                }
                black_box(controller.step(black_box(r), black_box(y)))
            })
        });
    }
    group.finish();
}

fn p1_twin_sample(c: &mut Criterion) {
    let mut twin = Twin::new(&TwinParams::default(), 0.1, 1).unwrap();
    let mut k = 0u32;
    c.bench_function("p1_twin_sample_dt0.1_100_substeps", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let y = twin.measure();
            twin.apply(black_box(20_000.0 + (k % 200) as f64 * 100.0));
            black_box(y)
        })
    });
    let mut twin = Twin::new(&TwinParams::default(), 0.001, 1).unwrap();
    c.bench_function("p1_twin_sample_dt0.001_1_substep", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let y = twin.measure();
            twin.apply(black_box(20_000.0 + (k % 200) as f64 * 100.0));
            black_box(y)
        })
    });
}

fn p2_offline(c: &mut Criterion) {
    let staircase = Trajectory::staircase();
    let twin = TwinParams::default();
    c.bench_function("p2_staircase_60s_proposed_inverse", |b| {
        b.iter(|| black_box(simulate(&ControllerConfig::paper(Method::ProposedInverse), &twin, &staircase, 60.0, 1).unwrap()))
    });
    let seeds: Vec<u64> = (0..5).collect();
    let mut group = c.benchmark_group("p2_compare");
    group.sample_size(20);
    group.bench_function("6_methods_x_5_seeds", |b| {
        b.iter(|| black_box(compare(&ControllerConfig::paper(Method::Proposed), &twin, &staircase, 60.0, &Method::ALL, &seeds, || {}).unwrap()))
    });
    group.finish();
}

fn robustness_grid(c: &mut Criterion) {
    let staircase = Trajectory::staircase();
    let base = ControllerConfig::paper(Method::Proposed);
    let mut group = c.benchmark_group("robustness");
    group.sample_size(10);
    group.bench_function("grid_6_methods_x_60_plants", |b| b.iter(|| black_box(grid(&base, &staircase, 60.0, &Method::ALL).unwrap())));
    group.finish();
}

criterion_group!(benches, p1_controller_step, p1_twin_sample, p2_offline, robustness_grid);
criterion_main!(benches);
