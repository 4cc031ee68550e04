//! The generated blocks of `docs/RESULTS.md`, each a pure function of the
//! [`Studies`]. Every table says above it the command that makes it.

use fingerlab_control::Method;
use fingerlab_control::robustness::{DELAYS, RATIOS, TAUS_S};
use fingerlab_control::scenario::{PAPER_METHODS, regulator_faults};
use fingerlab_control::score::{MIN_HOLD_S, MIN_STEP_RAD, SETTLING_BAND};
use fingerlab_control::stability::{LinearLoop, OperatingPoint};
use fingerlab_control::tracking::k_f;
use fingerlab_control::twin::TwinParams;

use super::studies::{PlanRun, SENSITIVITY_TAUS_S, SWEEP_AMPLITUDES_KPA, Studies};
use super::{Block, claims, findings};
use crate::commands::compare::paper_figure_stem;
use crate::report::{markdown_table, short, table_legend};

/// Every block, in the order a new RESULTS.md would hold them.
pub fn all(s: &Studies) -> Vec<Block> {
    vec![
        Block { id: "settings", heading: "Settings", text: settings(s) },
        Block { id: "findings", heading: "The paper's findings in the twin", text: findings::table(s) },
        Block { id: "fig18", heading: "All methods under the disturbance (Fig. 18)", text: scenario_table(s.scenario("fig18"), true) },
        Block { id: "clean", heading: "Without disturbance or noise", text: scenario_table(s.scenario("clean"), false) },
        Block { id: "figures", heading: "The paper's figures", text: figures(s) },
        Block { id: "fig08", heading: "Fig. 8 analogue: finding K_s", text: fig08(s) },
        Block { id: "claims", heading: "The paper's words about its figures, measured", text: claims::block(s.scenario("fig18")) },
        Block { id: "floor", heading: "The floor at 0 rad", text: floor(s) },
        Block { id: "k", heading: "K has no effect", text: k_block(s) },
        Block { id: "poles", heading: "The linearised loop", text: poles(s) },
        Block { id: "delay", heading: "The frame delay changes the ranking", text: delay(s) },
        Block { id: "sensitivity", heading: "Sensitivity to the lag and the delay", text: sensitivity(s) },
        Block { id: "grid", heading: "Robustness grid", text: grid(s) },
        Block { id: "model-error", heading: "proposed-inverse with model error", text: model_error(s) },
        Block { id: "regulator", heading: "Pressure-side disturbances", text: regulator(s) },
        Block { id: "scores", heading: "How runs are scored", text: scores() },
    ]
}

/// The command that prints a scenario's table.
pub fn compare_command(id: &str) -> String {
    format!("fingerlab compare --scenario {id} --out out/{id}")
}

fn settings(s: &Studies) -> String {
    let t = TwinParams::default();
    let g = s.base.gains;
    let ou = t.disturbance.ou.map(|o| format!("OU output disturbance sigma {} rad, tau {} s, bound {} rad", o.sigma_rad, o.tau_s, t.disturbance.bound_rad));
    format!(
        "Twin (docs/MODEL.md §7, its defaults): K_s {}, n = {} thresholds of the paper's density, tau_p {} s in {} ms sub-steps, {}, \
         measurement noise {} rad, {} frame of delay, a healthy regulator. Controller (Table 1): K = {}, lambda = {}, Kp = {}, \
         Kd = {}, dt = {} s, K_s = {} (the twin's), u in [0, {} kPa]. Reference: the staircase preset (0.5, 1.0, 1.5, 1.0, 0.5, 0 rad, \
         10 s each).\n",
        t.k_s,
        t.n_thresholds,
        t.tau_p_s,
        t.substep_s * 1e3,
        ou.unwrap_or_else(|| "no output disturbance".into()),
        t.noise_rad,
        t.delay_samples,
        g.k(),
        g.lambda(),
        g.kp(),
        g.kd(),
        s.base.dt_s,
        g.k_s(),
        s.base.u_max_pa / 1e3,
    )
}

/// `compare`'s table for a plan, with its command and intro.
pub fn scenario_table(run: &PlanRun, with_figure: bool) -> String {
    let Some(sc) = run.plan.scenario.as_ref() else { return String::new() };
    let mut out = format!(
        "`{}`\n\n{}\n{}\n\n{}",
        compare_command(sc.id),
        run.plan.intro(&fingerlab_control::ControllerConfig::paper(Method::Proposed)),
        table_legend(),
        markdown_table(&run.summaries)
    );
    if with_figure {
        if let Some(stem) = paper_figure_stem(sc) {
            out.push_str(&format!("\n![Fig. {} analogue](figures/{stem}.png)\n", sc.figure.unwrap_or(0)));
        }
    }
    out
}

fn figures(s: &Studies) -> String {
    let mut out = String::from(
        "Each figure is one scenario of docs/MODEL.md §11, drawn from its first seed; the file is named after the paper's figure \
         only because the scenario holds that figure's settings. Fig. 8 (the K_s measurement) has its own section below; Fig. 11 \
         is a photograph of the equipment and has no analogue. The paper draws the output disturbance on its own nowhere; the \
         twin's is shown last, under its own name.\n",
    );
    for run in &s.scenarios {
        let Some(sc) = run.plan.scenario.as_ref() else { continue };
        let Some(stem) = paper_figure_stem(sc) else { continue };
        if sc.figure == Some(18) {
            continue; // with its table above
        }
        let numbers = match sc.plot {
            fingerlab_control::scenario::Plot::Angle(m) => format!(
                " `{m}`: RMSE {} rad against the measurement, {} rad against the truth; vibration of θ {} rad (mean of {} seed(s)).",
                short(run.mean(m, "rmse_rad")),
                short(run.mean(m, "truth_rmse_rad")),
                short(run.mean(m, "truth_vibration_rad")),
                sc.seeds
            ),
            fingerlab_control::scenario::Plot::Command(m) => {
                let e = run.runs(m).next();
                let col = |f: &dyn Fn(&fingerlab_control::Sample) -> f64| e.map(|e| e.samples.iter().map(f).collect::<Vec<f64>>()).unwrap_or_default();
                let (u, p) = (col(&|x: &fingerlab_control::Sample| x.command_pa), col(&|x: &fingerlab_control::Sample| x.pressure_pa));
                let tv = |v: &[f64]| v.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / 1e3;
                let peak = |v: &[f64]| v.iter().fold(0.0f64, |a, &b| a.max(b)) / 1e3;
                format!(
                    " `{m}`, seed 0: command up to {} kPa, pressure up to {} kPa; total variation of the command {} kPa, of the pressure {} kPa (RMSE {} rad against the truth, mean of {} seed(s)).",
                    short(peak(&u)),
                    short(peak(&p)),
                    short(tv(&u)),
                    short(tv(&p)),
                    short(run.mean(m, "truth_rmse_rad")),
                    sc.seeds
                )
            }
            fingerlab_control::scenario::Plot::Disturbance => {
                let d: Vec<f64> = run.entries.first().map(|e| e.samples.iter().map(|x| x.disturbance_rad).collect()).unwrap_or_default();
                let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt();
                let peak = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                format!(" RMS {} rad, largest |Δd| {} rad (seed 0).", short(rms), short(peak))
            }
            _ => String::new(),
        };
        let name = match sc.figure {
            Some(n) => format!("Fig. {n} analogue"),
            None => "The twin's output disturbance (no figure of the paper)".into(),
        };
        out.push_str(&format!("\n**{name}**: {}. `{}`.{numbers}\n\n![{name}](figures/{stem}.png)\n", sc.title, compare_command(sc.id)));
    }
    out
}

fn fig08(s: &Studies) -> String {
    let f = &s.fig08;
    format!(
        "`fingerlab sweep --out sweep.csv` then `fingerlab identify --run sweep.csv --out model.json` (their defaults: the default \
         twin of the settings above, seed 0, triangles of {} kPa with 20 s ramps; 64 thresholds, command-to-angle delays up to 5 \
         samples; the report runs the same functions without the CSV in between). The figure draws the sweep as the paper's Fig. 8 \
         does the rig's: each measured angle as the effective pressure `N^-1(y) / gamma` it implies, against the command, one loop \
         per amplitude, with the fitted line `K_s u` and the identified PI model.\n\n\
         | identified K_s | fit error (kPa) | delay chosen (samples) | samples fitted | the twin's K_s |\n|---|---|---|---|---|\n\
         | {} | {} | {} | {} | {} |\n\n\
         The paper's own K_s is not given: its Fig. 8 is the measurement it was read from, and our copy has no value. The twin's \
         0.75 is our choice (docs/MODEL.md D3); the sweep recovers it, which shows the identification works, not that 0.75 is the \
         rig's value. On a rig the same two commands give its K_s (`fingerlab sweep` on the hardware backend).\n\n\
         ![Fig. 8 analogue](figures/fig08_sweep.png)\n",
        SWEEP_AMPLITUDES_KPA.iter().map(|a| format!("{a}")).collect::<Vec<_>>().join(", "),
        short(f.model.k_s),
        short(f.model.fit_rmse_kpa),
        f.model.lag_samples,
        f.model.samples,
        TwinParams::default().k_s
    )
}

fn floor(s: &Studies) -> String {
    let f = &s.floor;
    let mut out = format!(
        "After the staircase the play operators keep `H_p(0) = {} kPa` (the `proposed` run of `clean`, computed by the report), \
         which holds the finger at θ = {} rad with the command at 0. RMSE over the first 50 s only (before the 0 rad step), \
         mean of the 5 seeds of `fig18`:\n\n| method | RMSE, first 50 s (rad) | against the truth (rad) |\n|---|---|---|\n",
        short(f.h_p0_pa / 1e3),
        short(f.theta_rad)
    );
    for (m, measured, truth) in &f.first_50_s {
        out.push_str(&format!("| `{m}` | {} | {} |\n", short(*measured), short(*truth)));
    }
    out
}

fn k_block(s: &Studies) -> String {
    format!(
        "`proposed` on the `fig18` twin (seed 0) with K = 0.5 and with K = 2: the commands differ by at most {} Pa over the \
         60 s (rounding). K enters only A and B, and `u = B^-1(omega* - A(N(omega*))) = D~(omega*)` for every K (eq. 32).\n",
        if s.k_effect_pa == 0.0 { "0".into() } else { format!("{:.1e}", s.k_effect_pa) }
    )
}

fn radius(m: Method, tau: f64, delay: usize, point: OperatingPoint) -> f64 {
    LinearLoop::new(&fingerlab_control::ControllerConfig::paper(m), tau, 0.75, delay, point).spectral_radius()
}

fn poles(s: &Studies) -> String {
    let families = [
        (Method::Rcf, "`rcf` (no F, K_s = 0.75)"),
        (Method::CRcf, "`c-rcf` (no F, K_s = 1)"),
        (Method::CPdRcf, "`c-pd-rcf` (PD, K_s = 1)"),
        (Method::HsCPdRcf, "`hs-c-pd-rcf`, `proposed`, `proposed-inverse` (PD, K_s = 0.75)"),
    ];
    let mut out = String::from(
        "Largest pole magnitude of the linearised loop (docs/MODEL.md §10) at 1 rad and zero error, Table 1's gains, twin K_s = 0.75; \
         below 1 a disturbance dies out by that factor per sample, at 1 it rings for ever, above 1 it grows until the command saturates \
         (`fingerlab report`; `fingerlab_control::stability`):\n\n| loop | delay (frames) |",
    );
    for tau in TAUS_S {
        out.push_str(&format!(" tau_p = {tau} s |"));
    }
    out.push_str("\n|---|---|");
    out.push_str(&"---|".repeat(TAUS_S.len()));
    out.push('\n');
    for (m, name) in families {
        for d in DELAYS {
            out.push_str(&format!("| {name} | {d} |"));
            for tau in TAUS_S {
                out.push_str(&format!(" {} |", short(radius(m, tau, d, OperatingPoint::default()))));
            }
            out.push('\n');
        }
    }
    out.push_str("\nThe same for the PD loop against Kp (tau_p = 0.1 s):\n\n| delay (frames) |");
    let kps = [-0.95, -0.8, -0.63, -0.5, -0.3, -0.1];
    for kp in kps {
        out.push_str(&format!(" Kp = {kp} |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(kps.len()));
    out.push('\n');
    for d in DELAYS {
        out.push_str(&format!("| {d} |"));
        for kp in kps {
            let mut config = fingerlab_control::ControllerConfig::paper(Method::HsCPdRcf);
            config.gains = fingerlab_control::GainUpdate { kp: Some(kp), ..Default::default() }.apply(&config.gains).unwrap_or(config.gains);
            out.push_str(&format!(" {} |", short(LinearLoop::new(&config, 0.1, 0.75, d, OperatingPoint::default()).spectral_radius())));
        }
        out.push('\n');
    }
    out.push_str("\nThe improved PD's gain factor K_F at the error it sees, and the loop it makes (tau_p = 0.1 s; c0 = 1 + K_F (Kp + Kd/dt) is the loop's integrator gain, 1 without F):\n\n| error (rad) | K_F | c0 | largest pole, 0 frames | 1 frame | 2 frames |\n|---|---|---|---|---|---|\n");
    let g = s.base.gains;
    for e in [0.0, 0.1, 0.5, 1.0, 1.5] {
        let point = OperatingPoint { error_rad: e, ..Default::default() };
        let l = LinearLoop::new(&fingerlab_control::ControllerConfig::paper(Method::Proposed), 0.1, 0.75, 1, point);
        out.push_str(&format!(
            "| {e} | {} | {} | {} | {} | {} |\n",
            short(k_f(g.lambda(), g.kp(), e)),
            short(l.c0),
            short(radius(Method::Proposed, 0.1, 0, point)),
            short(radius(Method::Proposed, 0.1, 1, point)),
            short(radius(Method::Proposed, 0.1, 2, point))
        ));
    }
    out.push_str(
        "\nChecked against simulation: the poles fitted to the error after a 0.01 rad step at 1 rad (noise and disturbance off; \
         `fingerlab_control::stability::simulated_poles`), on a plant whose hysteresis is its gain (what the linearisation assumes) \
         and on the twin with its PI hysteresis:\n\n| method | delay | tau_p (s) | twin K_s | linearised | simulated, hysteresis as its gain | simulated, PI hysteresis |\n|---|---|---|---|---|---|---|\n",
    );
    for c in &s.decay {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into());
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {:.4} | {} | {} |\n",
            c.method,
            c.delay,
            c.tau_p_s,
            c.k_s_plant,
            c.linear,
            opt(c.gain_only),
            opt(c.with_hysteresis)
        ));
    }
    out.push_str("\n![pole map](figures/poles.png)\n");
    out
}

fn delay(s: &Studies) -> String {
    let mut out = String::from(
        "The clean twin (no disturbance, no noise) with tau_p = 0.1 s and matched K_s, RMSE against the truth on the staircase, \
         by frame delay (from the robustness grid; rank 1 is best):\n\n| method |",
    );
    for d in DELAYS {
        out.push_str(&format!(" {d} frame(s) | rank |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|---|".repeat(DELAYS.len()));
    out.push('\n');
    let rmse = |m: Method, d: usize| s.cell(m, d, 0.1, 1.0).map(|c| c.rmse_rad).unwrap_or(f64::NAN);
    for m in Method::ALL {
        out.push_str(&format!("| `{m}` |"));
        for d in DELAYS {
            let rank = 1 + Method::ALL.iter().filter(|&&o| rmse(o, d) < rmse(m, d)).count();
            out.push_str(&format!(" {} | {rank} |", short(rmse(m, d))));
        }
        out.push('\n');
    }
    out
}

fn grid(s: &Studies) -> String {
    let n_cells = TAUS_S.len() * RATIOS.len();
    let mut out = format!(
        "Every method on the clean staircase (no disturbance, no noise) over frame delay {:?} x tau_p {:?} s x controller K_s / twin \
         K_s {:?} (the controller keeps K_s = 0.75; the twin gets 0.75 / ratio; `c-rcf` and `c-pd-rcf` divide by 1 whatever the twin). \
         Scores against the truth. Median over the {n_cells} (tau_p, ratio) cells of each delay, and in how many of the 60 cells the \
         linearised loop (at zero error, §10) is not stable (largest pole >= 1) or within 1 % of it:\n\n\
         | method | median RMSE, 0 / 1 / 2 frames (rad) | median vibration of θ, 0 / 1 / 2 frames (rad) | worst RMSE (rad) | cells with largest pole >= 1 / >= 0.99 |\n|---|---|---|---|---|\n",
        DELAYS, TAUS_S, RATIOS
    );
    for m in Method::ALL {
        let cells: Vec<_> = s.grid.iter().filter(|c| c.method == m).collect();
        let med = |d: usize, f: &dyn Fn(&fingerlab_control::robustness::GridCell) -> f64| {
            let mut v: Vec<f64> = cells.iter().filter(|c| c.delay == d).map(|c| f(c)).collect();
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        let rm: Vec<String> = DELAYS.iter().map(|&d| short(med(d, &|c| c.rmse_rad))).collect();
        let vb: Vec<String> = DELAYS.iter().map(|&d| short(med(d, &|c| c.vibration_rad))).collect();
        let worst = cells.iter().map(|c| c.rmse_rad).fold(0.0, f64::max);
        let unstable = cells.iter().filter(|c| c.spectral_radius >= 1.0 - 1e-9).count();
        let near = cells.iter().filter(|c| c.spectral_radius >= 0.99).count();
        out.push_str(&format!("| `{m}` | {} | {} | {} | {unstable} / {near} |\n", rm.join(" / "), vb.join(" / "), short(worst)));
    }
    out.push_str("\nThe method with the lowest RMSE in each cell:\n");
    for d in DELAYS {
        out.push_str(&format!("\n{d} frame(s) of delay:\n\n| tau_p (s) |"));
        for r in RATIOS {
            out.push_str(&format!(" ratio {r} |"));
        }
        out.push_str("\n|---|");
        out.push_str(&"---|".repeat(RATIOS.len()));
        out.push('\n');
        for tau in TAUS_S {
            out.push_str(&format!("| {tau} |"));
            for r in RATIOS {
                let best = Method::ALL
                    .iter()
                    .filter_map(|&m| s.cell(m, d, tau, r))
                    .min_by(|a, b| a.rmse_rad.total_cmp(&b.rmse_rad))
                    .map(|c| format!("`{}` {}", c.method, short(c.rmse_rad)))
                    .unwrap_or_default();
                out.push_str(&format!(" {best} |"));
            }
            out.push('\n');
        }
    }
    out.push_str("\nHeat maps, one per method (top row RMSE, bottom row vibration of θ; one panel per delay):\n\n");
    for m in Method::ALL {
        out.push_str(&format!("![robustness of {m}](figures/robustness_{m}.png)\n"));
    }
    out
}

fn sensitivity(s: &Studies) -> String {
    let mut out = String::from(
        "The clean twin (no disturbance, no noise, matched K_s) with frame delay 0 / 1 / 2 and lag tau_p 0 / 0.05 / 0.1 / 0.2 s, \
         staircase, against the truth (`fingerlab report`; tau_p = 0.05-0.2 s are cells of the robustness grid below, tau_p = 0 is \
         run for this table; `fingerlab compare --seeds 1 --disturbance none --noise-rad 0 --delay-samples D --tau-p T --out out/d-t` prints \
         one row). Each cell: rank by RMSE (1 is best) / vibration of θ (rad). The twin's defaults are 1 frame and 0.1 s \
         (docs/MODEL.md D16, D17).\n\n| delay | tau_p (s) |",
    );
    for m in Method::ALL {
        out.push_str(&format!(" `{m}` |"));
    }
    out.push_str(" best |\n|---|---|");
    out.push_str(&"---|".repeat(Method::ALL.len() + 1));
    out.push('\n');
    for d in DELAYS {
        for tau in SENSITIVITY_TAUS_S {
            let rmse = |m: Method| s.sensitivity_cell(m, d, tau).map(|c| c.rmse_rad).unwrap_or(f64::NAN);
            out.push_str(&format!("| {d} | {tau} |"));
            for m in Method::ALL {
                let rank = 1 + Method::ALL.iter().filter(|&&o| rmse(o) < rmse(m)).count();
                let v = s.sensitivity_cell(m, d, tau).map(|c| c.vibration_rad).unwrap_or(f64::NAN);
                out.push_str(&format!(" {rank} / {} |", short(v)));
            }
            let best = Method::ALL.iter().copied().min_by(|&a, &b| rmse(a).total_cmp(&rmse(b))).unwrap_or(Method::Proposed);
            out.push_str(&format!(" `{best}` |\n"));
        }
    }
    let (held, cells) = findings::brake_holds(s);
    let g = s.base.gains;
    let kf = k_f(g.lambda(), g.kp(), super::studies::LARGEST_STEP_RAD);
    out.push_str(&format!(
        "\nThe brake check (finding 6): K_F only scales the PD's brake down, to no less than K_F({} rad) = {} of it on this \
         staircase, whose steps are {} rad. So `proposed` should vibrate at least as much as `hs-c-pd-rcf` (the full brake) and \
         at most as much as `hs-c-pd-rcf` with Kp and Kd x {} (the weakest brake, Kp = {}). It fails if either inequality does (by more than \
         rounding, 1e-9 relative); it holds in {held} of {cells} cells:\n\n\
         | delay | tau_p (s) | `hs-c-pd-rcf` (rad) | `proposed` (rad) | weakest brake (rad) | holds |\n|---|---|---|---|---|---|\n",
        super::studies::LARGEST_STEP_RAD,
        short(kf),
        super::studies::LARGEST_STEP_RAD,
        short(kf),
        short(g.kp() * kf)
    ));
    for b in &s.brake {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            b.delay,
            b.tau_p_s,
            short(b.full),
            short(b.proposed),
            short(b.weakest),
            if b.holds() { "yes" } else { "**no**" }
        ));
    }
    out
}

fn model_error(s: &Studies) -> String {
    let mut out = String::from(
        "Each plant is the clean twin (one frame of delay, no disturbance, no noise) with the hysteresis named, all with K_s = 0.75. \
         Its model is identified as a user would: `fingerlab sweep` (default noise and disturbance, seed 1) then `fingerlab identify` \
         (64 thresholds). RMSE against the truth on the staircase (`fingerlab report`; `fingerlab_control::robustness::model_error`):\n\n\
         | plant | identified K_s | fit error (kPa) | `proposed-inverse`, exact model | identified model | paper's model | `proposed` |\n|---|---|---|---|---|---|---|\n",
    );
    for r in &s.model_error {
        out.push_str(&format!(
            "| {} ({}) | {} | {} | {} | {} | {} | {} |\n",
            r.plant,
            r.description,
            short(r.identified.k_s),
            short(r.identified.fit_rmse_kpa),
            short(r.exact.rmse_rad),
            short(r.identified_run.rmse_rad),
            short(r.paper_model.rmse_rad),
            short(r.proposed.rmse_rad)
        ));
    }
    out
}

fn regulator(s: &Studies) -> String {
    let runs: Vec<(&str, &str, &PlanRun)> = std::iter::once(("no fault", "fingerlab compare --disturbance none --out out/no-fault", &s.no_fault))
        .chain(regulator_faults().iter().map(|(id, _, _)| {
            let run = s.scenario(id);
            (*id, "", run)
        }))
        .collect();
    let mut out = String::from(
        "The faults of docs/MODEL.md §7.2 in place of the output disturbance (noise 5 mrad and one frame of delay stay), 5 seeds, \
         mean RMSE against the truth and vibration of θ. Commands: `fingerlab compare --disturbance none --out out/no-fault` for the \
         first column, then",
    );
    for (id, title, _) in regulator_faults() {
        out.push_str(&format!(" `{}` ({title});", compare_command(id)));
    }
    out.push_str(" each prints the full table.\n\n| method |");
    for (name, _, _) in &runs {
        out.push_str(&format!(" {name}: RMSE (rad) | vibration (rad) |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|---|".repeat(runs.len()));
    out.push('\n');
    for m in Method::ALL {
        out.push_str(&format!("| `{m}` |"));
        for (_, _, run) in &runs {
            out.push_str(&format!(" {} | {} |", short(run.mean(m, "truth_rmse_rad")), short(run.mean(m, "truth_vibration_rad"))));
        }
        out.push('\n');
    }
    out.push_str("\nThe paper's five methods by RMSE against the truth, best first:\n\n");
    for (name, _, run) in &runs {
        let mut five = PAPER_METHODS.to_vec();
        five.sort_by(|&a, &b| run.mean(a, "truth_rmse_rad").total_cmp(&run.mean(b, "truth_rmse_rad")));
        let order: Vec<String> = five.iter().map(|m| format!("`{m}`")).collect();
        out.push_str(&format!("- {name}: {}\n", order.join(" < ")));
    }
    out
}

fn scores() -> String {
    format!(
        "Per run and per segment (docs/MODEL.md §8, `fingerlab_control::score`): RMSE and IAE of r - y, and the vibration index \
         TV(y) - TV(r), always. A *hold* is a stretch where the reference keeps one value for at least {MIN_HOLD_S} s (and 5 samples); \
         overshoot (in % of the step), the {}% settling time and the largest error after settling are computed only for a hold that a \
         step of at least {MIN_STEP_RAD} rad leads into, and are `-` (`null` in JSON) everywhere else — on ramps, sines and small \
         steps they are not defined, rather than divided by a step of almost nothing.\n",
        SETTLING_BAND * 100.0
    )
}
