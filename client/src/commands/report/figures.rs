//! The figures of `docs/RESULTS.md` (PNG only): the paper figures' analogues,
//! the pole map and one robustness heat map per method.

use std::path::Path;

use fingerlab_control::robustness::{DELAYS, RATIOS, TAUS_S};
use fingerlab_control::stability::{LinearLoop, OperatingPoint};
use fingerlab_control::{ControllerConfig, GainUpdate, Method};

use super::studies::Studies;
use crate::commands::compare::paper_figure;
use crate::failure::Failure;
use crate::plots::{Chart, Drawing, Figure, Formats, HeatMap, PALETTE, Panel, PoleMap, PoleSet, Series};

/// Writes every figure into `dir`.
pub fn write_all(s: &Studies, dir: &Path) -> Result<(), Failure> {
    for run in &s.scenarios {
        if let Some((stem, chart)) = run.plan.scenario.as_ref().and_then(|sc| paper_figure(sc, &run.entries)) {
            chart.write_as(&dir.join(stem), Formats::Png)?;
        }
    }
    fig08(s).write_as(&dir.join("fig08_sweep"), Formats::Png)?;
    pole_map().write_as(&dir.join("poles"), Formats::Png)?;
    for m in Method::ALL {
        heat_map(s, m).write_as(&dir.join(format!("robustness_{m}")), Formats::Png)?;
    }
    Ok(())
}

/// The Fig. 8 analogue: the sweep's loops in effective pressure against the
/// command, one colour per amplitude, with the fitted `K_s u` line.
fn fig08(s: &Studies) -> Drawing {
    let f = &s.fig08;
    let finger = &s.base.finger;
    let mut series: Vec<Series> = vec![];
    // each amplitude's triangle is 2 ramps; the rest at 0 closes the last loop
    let per = (20.0 / s.base.dt_s).round() as usize * 2;
    for (i, a) in super::studies::SWEEP_AMPLITUDES_KPA.iter().enumerate() {
        let part = f.samples.iter().skip(i * per).take(if i + 1 == super::studies::SWEEP_AMPLITUDES_KPA.len() { usize::MAX } else { per });
        let (u, p): (Vec<f64>, Vec<f64>) = part.map(|x| (x.command_pa / 1e3, finger.pressure_for(x.angle_rad) / 1e3)).unzip();
        series.push(Series::new(format!("measured, triangle to {a} kPa"), PALETTE[i % PALETTE.len()], u, p));
    }
    let u: Vec<f64> = f.samples.iter().map(|x| x.command_pa / 1e3).collect();
    series.push(Series::new("identified PI model H_p(u)", PALETTE[4], u.clone(), f.model_pa.iter().map(|p| p / 1e3)));
    let top = u.iter().copied().fold(0.0, f64::max);
    series.push(Series::new(format!("K_s u, identified K_s = {:.4}", f.model.k_s), BLACKISH, [0.0, top], [0.0, f.model.k_s * top]));
    Drawing::ChartLegendLeft(Chart {
        title: "Fig. 8 analogue: sweeps of the default twin (seed 0) and the fitted K_s".into(),
        x_label: "command u (kPa)".into(),
        y_label: "effective pressure N^-1(y) / γ (kPa)".into(),
        series,
    })
}

const BLACKISH: plotters::style::RGBColor = plotters::style::RGBColor(20, 20, 20);

fn points(l: &LinearLoop) -> Vec<(f64, f64)> {
    l.poles().iter().map(|z| (z.re, z.im)).collect()
}

/// The poles of every loop at Table 1 (tau_p = 0.1 s, K_s matched), one
/// panel per frame delay, with the PD loop's locus as Kp runs over (-1, 0).
fn pole_map() -> PoleMap {
    let at = |m: Method, d: usize, point: OperatingPoint| LinearLoop::new(&ControllerConfig::paper(m), 0.1, 0.75, d, point);
    let zero = OperatingPoint::default();
    let big = OperatingPoint { error_rad: 0.5, ..zero };
    let panels = DELAYS
        .iter()
        .map(|&d| {
            let locus: Vec<(f64, f64)> = (1..100)
                .flat_map(|i| {
                    let mut config = ControllerConfig::paper(Method::HsCPdRcf);
                    let kp = -(i as f64) / 100.0;
                    config.gains = GainUpdate { kp: Some(kp), ..Default::default() }.apply(&config.gains).unwrap_or(config.gains);
                    points(&LinearLoop::new(&config, 0.1, 0.75, d, zero))
                })
                .collect();
            let sets = vec![
                PoleSet { name: "PD loop as Kp runs over (-1, 0)".into(), color: PALETTE[7], size: 2, poles: locus },
                PoleSet { name: "rcf (no F)".into(), color: PALETTE[3], size: 7, poles: points(&at(Method::Rcf, d, zero)) },
                PoleSet { name: "c-rcf (no F, K_s = 1)".into(), color: PALETTE[1], size: 7, poles: points(&at(Method::CRcf, d, zero)) },
                PoleSet { name: "c-pd-rcf (PD, K_s = 1)".into(), color: PALETTE[2], size: 7, poles: points(&at(Method::CPdRcf, d, zero)) },
                PoleSet { name: "hs-c-pd-rcf = proposed at zero error".into(), color: PALETTE[0], size: 7, poles: points(&at(Method::HsCPdRcf, d, zero)) },
                PoleSet { name: "proposed at a 0.5 rad error (K_F = 0.95)".into(), color: PALETTE[4], size: 4, poles: points(&at(Method::Proposed, d, big)) },
            ];
            (format!("{d} frame(s) of delay"), sets)
        })
        .collect();
    PoleMap { title: "Poles of the linearised loop (docs/MODEL.md §10), tau_p = 0.1 s, Table 1 gains".into(), panels }
}

fn heat_map(s: &Studies, m: Method) -> HeatMap {
    let panel = |d: usize, f: &dyn Fn(&fingerlab_control::robustness::GridCell) -> f64, what: &str| Panel {
        title: format!("{what}, {d} frame(s) of delay"),
        columns: RATIOS.iter().map(|r| format!("{r}")).collect(),
        rows: TAUS_S.iter().map(|t| format!("{t}")).collect(),
        values: TAUS_S.iter().map(|&tau| RATIOS.iter().map(|&r| s.cell(m, d, tau, r).map(f).unwrap_or(f64::NAN)).collect()).collect(),
    };
    HeatMap {
        title: format!("{m}: RMSE and vibration of θ (rad) on the clean staircase"),
        axes: ("controller K_s / twin K_s".into(), "tau_p (s)".into()),
        panels: vec![
            DELAYS.iter().map(|&d| panel(d, &|c| c.rmse_rad, "RMSE")).collect(),
            DELAYS.iter().map(|&d| panel(d, &|c| c.vibration_rad, "vibration")).collect(),
        ],
    }
}
