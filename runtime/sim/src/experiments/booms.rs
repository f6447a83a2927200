//! `booms`: the indoor boom-length comparison (paper Table II): booms 0.5, 0.75, 1.0, 1.25 m at
//! both fan settings, 10 runs each, the `aware` controller unless `--controllers` says more;
//! the same fan realizations for every boom (common random numbers).
use super::Common;
use super::fields::fan_name;
use super::gust::{BEFORE_ONSET, fan_runs};
use super::output::{ensure_dir, write_report, write_summary};
use super::plot::{Line, Panel, draw};
use super::stats::{fmt_m, fmt_tail, pool};
use crate::closed_loop::ControllerKind;
use crate::wind_field::FanSetting;
use serde_json::json;

/// A mean RMSE with its standard deviation over runs (m).
pub type MeanSd = (f64, f64);

/// Paper Table II: boom (m), mean RMSE (sd) at 2 m/s, at 4 m/s.
pub const PAPER_TABLE2: [(f64, MeanSd, MeanSd); 4] = [
    (0.5, (0.0593, 0.010), (0.0836, 0.009)),
    (0.75, (0.0602, 0.008), (0.0722, 0.009)),
    (1.0, (0.0569, 0.010), (0.0652, 0.017)),
    (1.25, (0.0552, 0.006), (0.0538, 0.009)),
];

/// Flies the scenario (paper Table II) and writes its outputs; returns the table.
///
/// # Errors
///
/// A model or field that cannot be flown, or an output that cannot be written.
pub fn run(common: &Common, fans: &[FanSetting], booms: Option<Vec<f64>>) -> anyhow::Result<String> {
    let runs = common.runs_or(10);
    let duration = common.duration_or(12.0);
    let controllers = common.controllers_or(&[ControllerKind::Aware]);
    let booms = booms.unwrap_or_else(|| PAPER_TABLE2.iter().map(|r| r.0).collect());
    let settings = fan_runs(common, fans, &booms, &controllers, runs, duration, "booms")?;
    ensure_dir(&common.out)?;
    let mut cells = Vec::new();
    let mut table = format!(
        "booms: indoor fan gust, {runs} runs per cell, window {duration:.0} s from {BEFORE_ONSET} s before onset\n{:<11} {:>5} {:>6} {:>9} {:>8} {:>16} {:>5} {:>13}\n",
        "controller", "fan", "boom m", "rmse_x m", "(sd)", "paper m (sd)", "lost", "cp-tail % (q)"
    );
    let mut panels = Vec::new();
    for &fan in fans {
        let mut panel = Panel {
            title: format!(
                "x RMSE against boom length, fan {} (~{} m/s), mean and sd over runs",
                fan_name(fan),
                fan.nominal_speed()
            ),
            x_label: "boom length [m]".into(),
            y_label: "x RMSE [m]".into(),
            lines: Vec::new(),
        };
        for &c in &controllers {
            let mut line = Line { label: c.name().into(), ..Line::default() };
            for s in settings.iter().filter(|s| s.fan == fan && s.controller == c) {
                let st = pool(&s.runs);
                let paper = PAPER_TABLE2
                    .iter()
                    .find(|r| (r.0 - s.boom).abs() < 1e-9)
                    .map(|r| if fan == FanSetting::Low { r.1 } else { r.2 });
                table += &format!(
                    "{:<11} {:>5} {:>6.2} {:>9} {:>8} {:>16} {:>5} {:>13}\n",
                    c.name(),
                    fan_name(fan),
                    s.boom,
                    fmt_m(st.rmse_x),
                    fmt_m(st.rmse_x_sd),
                    paper.map_or("-".into(), |(m, sd)| format!("{m:.4} ({sd:.3})")),
                    st.lost,
                    fmt_tail(&st)
                );
                if let (Some(m), Some(sd)) = (st.rmse_x, st.rmse_x_sd) {
                    line.points.push((s.boom, m));
                    line.band.push((s.boom, m - sd, m + sd));
                }
                let mut cell = serde_json::to_value(&st)?;
                if let Some(o) = cell.as_object_mut() {
                    o.insert("controller".into(), json!(c.name()));
                    o.insert("wind".into(), json!(fan.nominal_speed()));
                    o.insert("fan".into(), json!(fan_name(fan)));
                    o.insert("boom".into(), json!(s.boom));
                    o.insert("paper_rmse_x".into(), json!(paper.map(|p| p.0)));
                }
                cells.push(cell);
            }
            panel.lines.push(line);
        }
        panel.lines.push(Line {
            label: "paper (aware, hardware)".into(),
            points: PAPER_TABLE2.iter().map(|r| (r.0, if fan == FanSetting::Low { r.1.0 } else { r.2.0 })).collect(),
            ..Line::default()
        });
        panels.push(panel);
    }
    draw(&common.out.join("booms.png"), &panels)?;
    let summary = json!({
        "scenario": "booms",
        "inputs": {
            "model": common.model_path.display().to_string(), "runs": runs, "seed": common.seed,
            "window_s": duration, "booms_m": booms, "fans": fans.iter().map(|&f| fan_name(f)).collect::<Vec<_>>(),
            "com_shift": common.com_shift, "physics": common.physics.on(), "estimator": common.estimator_name(), "site": "indoor (motion capture, pitot profile `indoor`)",
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "cells": cells,
    });
    write_summary(&common.out, &summary)?;
    write_report(
        &common.out,
        &common.model,
        &format!(
            "# booms\n\n```\n{table}```\n\nHow measured: as `gust` (each run its own fan realization, the same for every \
             boom), the x RMSE per run over the window, mean and sd over {runs} runs. The paper's column is its Table II \
             (hardware, 10 runs). `cp-tail`: the share of the probe's readings taken at flow angles beyond the \
             measured range of its Cp table (`[simulator.probe] measured_to_deg`, the paper's Fig. 2), where the \
             table is an assumption, and in brackets the share of the dynamic pressure they carried.\n\n\
             Where ours differ: at `--physics paper` (the plant is the MPC's own model) the trend with boom length is \
             the paper's and every RMSE is about ten times below the hardware's, for the reasons the `gust` report \
             gives. With the full plant (the default) the fan's jet is inside its potential core from the fan to the \
             vehicle (5.8 fan diameters, 5.2 m, against 2.5 m), so every probe reads the centreline speed that reaches \
             the vehicle; only the turbulence differs along the boom (10.7 % at 1 m from the vehicle against 14.6 % at \
             it). The fan's diameter is assumed from its 13 000 CFM rating, its outflow is the paper's ~4 m/s: this is \
             the scenario's largest uncertainty. The paper's 1.5 m boom was not flown for safety; our rate loop holds \
             to about 1.5 m (see \
             `sweep`).\n"
        ),
    )?;
    Ok(table)
}
