//! Behaviour of the loop on the twin (issue: control core, "Behaviour on the twin").

use fingerlab_control::identify::{IdentifyOptions, identify, sweep_commands};
use fingerlab_control::sim::{Simulation, open_loop, simulate};
use fingerlab_control::{ControllerConfig, Interpolation, Method, PiModel, Trajectory, TwinParams, U_MAX_PA};

fn deterministic_rig(method: Method, trajectory: Trajectory) -> Simulation {
    Simulation::new(&ControllerConfig::paper(method), &TwinParams::deterministic(), trajectory, 0).unwrap()
}

#[test]
fn proposed_settles_every_staircase_step_to_1e_3() {
    let staircase = Trajectory::staircase();
    let samples = simulate(&ControllerConfig::paper(Method::Proposed), &TwinParams::deterministic(), &staircase, 60.0, 0).unwrap();
    assert_eq!(samples.len(), 600);
    for step in 0..5 {
        // the last sample of each 10 s step
        let s = &samples[step * 100 + 99];
        let err = (s.reference_rad - s.angle_rad).abs();
        assert!(err <= 1e-3, "step {step} ends {err} rad off");
    }
    // The last step (0 rad) is out of reach: with u >= 0 the play hysteresis
    // keeps H_p(0) = sum w_i min(h_i, F_i) > 0 after the finger was loaded,
    // so the twin's floor is theta(H_p(0)) ~ 0.18 rad. The controller must sit
    // at u = 0 (saturated, no windup) and the finger at that floor.
    let rig = {
        let mut rig = deterministic_rig(Method::Proposed, staircase);
        for _ in 0..600 {
            rig.step();
        }
        rig
    };
    let floor = rig.twin().finger().theta(rig.twin().hysteresis().peek(0.0));
    let last = &samples[599];
    assert_eq!(last.command_pa, 0.0);
    assert!(floor > 0.1, "floor {floor}");
    assert!((last.angle_rad - floor).abs() <= 1e-3, "angle {} floor {floor}", last.angle_rad);
}

#[test]
fn beyond_reach_saturates_then_settles_without_windup() {
    // 3.0 rad is within the convergence bound but beyond what 60 kPa gives through the twin's K_s = 0.75
    let tr = Trajectory::new(&[(0.0, 3.0), (20.0, 1.0), (40.0, 1.0)], Interpolation::Step, std::f64::consts::PI).unwrap();
    let mut rig = deterministic_rig(Method::Proposed, tr);
    let samples: Vec<_> = (0..400).map(|_| rig.step()).collect();
    assert!(samples[100..200].iter().all(|s| s.command_pa == U_MAX_PA), "command saturates while out of reach");
    // settled: from this sample on, |r - y| stays within 5 % of the 2 rad step
    let after = &samples[200..];
    let settle = (0..after.len()).find(|&n| after[n..].iter().all(|q| (q.reference_rad - q.angle_rad).abs() <= 0.1));
    assert!(settle.is_some_and(|n| n <= 30), "settled after {settle:?} samples");
}

#[test]
fn method_switch_mid_run_is_bumpless() {
    // the switch at t = 15 s: mid-way through the staircase's 1.0 rad step (10-20 s), the loop settled
    const AT: usize = 150;
    let staircase = Trajectory::staircase();
    for from in Method::ALL {
        // the command's own movement around that sample when nothing is switched
        let mut rig = deterministic_rig(from, staircase.clone());
        let plain: Vec<_> = (0..AT + 10).map(|_| rig.step()).collect();
        let own = plain[AT - 10..].windows(2).map(|w| (w[1].command_pa - w[0].command_pa).abs()).fold(0.0, f64::max);
        let u = plain[AT - 1].command_pa;
        assert!(u > 10e3, "{from}: the finger is loaded at the switch ({u} Pa)");
        for to in Method::ALL.into_iter().filter(|m| *m != from) {
            let mut rig = deterministic_rig(from, staircase.clone());
            let before: Vec<_> = (0..AT).map(|_| rig.step()).collect();
            assert_eq!(before[AT - 1], plain[AT - 1], "the same run up to the switch");
            rig.controller_mut().set_method(to);
            let after = rig.step();
            // the jump at the switch, against the loop's own movement there and 1 % of the command
            let jump = (after.command_pa - before[AT - 1].command_pa).abs();
            let bound = own + 0.01 * u;
            println!("{from} -> {to}: jump {jump:.1} Pa, bound {bound:.1} Pa (own movement {own:.1} Pa, command {u:.0} Pa)");
            assert!(jump <= bound, "switch {from} -> {to} jumps {jump} Pa > {bound} Pa");
        }
    }
}

#[test]
fn identification_recovers_twin_ks_within_2_percent() {
    let twin = TwinParams::default();
    let commands = sweep_commands(&[15e3, 30e3, 45e3, 60e3], 20.0, 0.1);
    let samples = open_loop(&twin, &commands, 0.1, 1).unwrap();
    let u: Vec<f64> = samples.iter().map(|s| s.command_pa).collect();
    let y: Vec<f64> = samples.iter().map(|s| s.angle_rad).collect();
    let model = identify(&Default::default(), &u, &y, &IdentifyOptions::default()).unwrap();
    assert!((model.k_s - 0.75).abs() / 0.75 < 0.02, "K_s {}", model.k_s);
    // loop shape: the fitted H_p against the twin's true H_p on the same commands
    let mut fitted = PiModel::new(&model.params()).unwrap();
    let mut truth = PiModel::new(&twin.hysteresis_params()).unwrap();
    let (mut se, mut range) = (0.0, 0.0f64);
    for &u in &commands {
        let (a, b) = (fitted.step(u), truth.step(u));
        se += (a - b) * (a - b);
        range = range.max(b);
    }
    let shape = (se / commands.len() as f64).sqrt() / range;
    assert!(shape < 0.01, "loop shape RMS {shape} of range");
}

#[test]
fn same_seed_same_run() {
    let run = |seed| simulate(&ControllerConfig::paper(Method::Proposed), &TwinParams::default(), &Trajectory::staircase(), 60.0, seed).unwrap();
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}
