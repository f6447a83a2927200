//! `ablation`: each of the plant's effects beyond eq. (2) alone, on the hover and the
//! gust results: `paper` (the plant is the MPC's own model), every [`Physics::NAMES`] effect on
//! its own over `paper`, and `full` (all of them). Same seeds, fields and noise for every row
//! (common random numbers), the same parameters for every scenario, boom and controller.
use super::gust::{PAPER_FIG8, fan_runs};
use super::output::{ensure_dir, write_report, write_summary};
use super::stats::{fmt_m, pool};
use super::{Common, IecHover, run_iec_hover};
use crate::closed_loop::{ControllerKind, Site};
use crate::plant::Physics;
use crate::wind_field::{Coherence, FanSetting};
use serde_json::json;

/// The controllers of the ablation.
pub const CONTROLLERS: [ControllerKind; 5] =
    [ControllerKind::Px4, ControllerKind::Unaware, ControllerKind::Aware, ControllerKind::Hold, ControllerKind::Oracle];

/// The rows: `(name, physics)`.
pub fn rows() -> Vec<(String, Physics)> {
    let mut v = vec![("paper".to_string(), Physics::paper())];
    for n in Physics::NAMES {
        v.push((format!("only {n}"), Physics::only(n).expect("known name")));
    }
    v.push(("full".to_string(), Physics::full()));
    v
}

/// Runs the scenario, writes its outputs and returns the table printed on stdout.
pub fn run(common: &Common) -> anyhow::Result<String> {
    let hover_runs = common.runs_or(2);
    let gust_runs = common.runs_or(5);
    let hover_duration = common.duration_or(60.0);
    let gust_duration = common.duration_or(12.0);
    let controllers = common.controllers_or(&CONTROLLERS);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let mut cells = Vec::new();
    let mut table = format!(
        "ablation: x RMSE (m), hover {hover_runs} x {hover_duration:.0} s at 4 m/s ({}) and fan gust high {gust_runs} runs, 1 m boom\n{:<18}",
        coherence.name(),
        "physics"
    );
    for c in &controllers {
        table += &format!(" {:>9}", format!("h:{}", c.name()));
    }
    for c in &controllers {
        table += &format!(" {:>9}", format!("g:{}", c.name()));
    }
    table += "\n";
    for (name, physics) in rows() {
        let mut rc = common.clone();
        rc.physics = physics;
        rc.quiet = true;
        let setup = IecHover {
            mean: 4.0,
            coherence,
            boom: 1.0,
            runs: hover_runs,
            duration: hover_duration,
            settle: 5.0,
            site: Site::Simulation,
        };
        let hover = run_iec_hover(&rc, &setup, &controllers, "hover")?;
        rc.runs = Some(gust_runs);
        let gust = fan_runs(&rc, &[FanSetting::High], &[1.0], &controllers, gust_runs, gust_duration, "gust")?;
        table += &format!("{name:<18}");
        let mut row_h = Vec::new();
        for &c in &controllers {
            let s = pool(hover.iter().filter(|r| r.controller == c));
            table += &format!(" {:>9}", fmt_m(s.rmse_x));
            row_h.push(s);
        }
        let mut row_g = Vec::new();
        for &c in &controllers {
            let cell = gust.iter().find(|g| g.controller == c);
            let s = pool(cell.into_iter().flat_map(|g| g.runs.iter()));
            table += &format!(" {:>9}", fmt_m(s.rmse_x));
            row_g.push(s);
        }
        table += "\n";
        for (i, &c) in controllers.iter().enumerate() {
            cells.push(json!({"physics": name, "scenario": "hover", "controller": c.name(),
                "rmse_x": row_h[i].rmse_x, "std_x": row_h[i].std_x, "mean_x": row_h[i].mean_x,
                "runs": row_h[i].runs, "lost": row_h[i].lost}));
            cells.push(json!({"physics": name, "scenario": "gust", "controller": c.name(),
                "rmse_x": row_g[i].rmse_x, "std_x": row_g[i].std_x, "mean_x": row_g[i].mean_x,
                "runs": row_g[i].runs, "lost": row_g[i].lost}));
        }
    }
    let paper: Vec<String> = PAPER_FIG8.iter().map(|(c, v)| format!("{} {v}", c.name())).collect();
    table += &format!("paper (Fig. 8, gust high): {}\n", paper.join(", "));
    ensure_dir(&common.out)?;
    write_summary(
        &common.out,
        &json!({
            "scenario": "ablation",
            "inputs": {
                "model": common.model_path.display().to_string(), "seed": common.seed, "com_shift": common.com_shift,
                "hover_runs": hover_runs, "gust_runs": gust_runs, "hover_duration_s": hover_duration,
                "gust_duration_s": gust_duration, "coherence": coherence.name(), "boom_m": 1.0,
                "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
            },
            "cells": cells,
        }),
    )?;
    write_report(
        &common.out,
        &common.model,
        &format!(
            "# ablation\n\n```\n{table}```\n\nEach row switches on one of the plant's effects beyond eq. (2) over the \
             `paper` plant (which is the MPC's own model), with the same fields, seeds and noise as every other row; `full` \
             has them all. `h:` columns are the hover in IEC turbulence (x RMSE), `g:` the indoor fan gust (high setting, \
             the window of Fig. 8). The MPC keeps eq. (2) in every row: what moves a row is model mismatch. The MPC has no \
             integral action, so an unmodelled steady force (rotor drag, a probe that reads high) shows as a steady offset \
             inside its RMSE, while PX4's velocity integrator removes it.\n"
        ),
    )?;
    Ok(table)
}
