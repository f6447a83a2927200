//! `heading`: the boom off the wind. Hover in IEC class A turbulence at 4 m/s with the
//! mean wind 0-90 deg off the boom, each MPC with and without heading control
//! (`windmpc_runtime::control::heading`: the yaw reference turned slowly upwind). The paper
//! points the boom into the wind by hand; off the wind the probe reads only the along-boom part
//! (times the probe's yaw response) and the preview misses the rest.
use super::output::{ensure_dir, write_report, write_summary};
use super::plot::{Line, Panel, draw};
use super::stats::{Stats, fmt_m, pool};
use super::{Common, Job, fields, run_jobs};
use crate::closed_loop::{ControllerKind, RunConfig, RunResult, Site};
use crate::wind_field::Coherence;
use serde_json::json;

/// m/s, the mean wind.
pub const MEAN_WIND: f64 = 4.0;
/// m, the boom.
pub const BOOM: f64 = 1.0;
/// s before the window: the heading filter's 5 s and a 90 deg turn at 10 deg/s fit in it.
pub const SETTLE: f64 = 20.0;

/// One setting's pooled figures.
struct Cell {
    controller: ControllerKind,
    wind_dir: f64,
    heading: bool,
    stats: Stats,
    /// m, mean over surviving runs of the horizontal RMSE `sqrt(rmse_x^2 + rmse_y^2)`.
    rmse_h: Option<f64>,
    /// deg, mean over surviving runs of the boom's final angle off the mean wind.
    final_off_wind: Option<f64>,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Flies the scenario and writes its outputs; returns the table.
///
/// # Errors
///
/// A model or field that cannot be flown, or an output that cannot be written.
pub fn run(common: &Common, wind_dirs: Option<Vec<f64>>) -> anyhow::Result<String> {
    let runs = common.runs_or(2);
    let duration = common.duration_or(40.0);
    let controllers = common.controllers_or(&[ControllerKind::Aware, ControllerKind::AwareI]);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let dirs = wind_dirs.unwrap_or_else(|| vec![0.0, 30.0, 60.0, 90.0]);
    if let Some(bad) = dirs.iter().find(|d| !(d.is_finite() && d.abs() <= 180.0)) {
        anyhow::bail!("--wind-dirs: {bad} deg is not an angle in [-180, 180]");
    }
    let specs: Vec<fields::FieldSpec> = (0..runs)
        .map(|r| fields::FieldSpec::Iec {
            mean: MEAN_WIND,
            coherence,
            seed: common.run_seed(r),
            duration: SETTLE + duration + 2.0,
            height: common.height,
            uw: common.physics.uw_correlation,
            local: common.physics.local_advection,
        })
        .collect();
    let built = super::build_fields(common, &specs)?;
    let mut jobs = Vec::new();
    for &dir in &dirs {
        for &c in &controllers {
            for heading in [false, true] {
                for r in 0..runs {
                    let mut cfg = RunConfig::new(c, common.boom(BOOM), duration, common.run_seed(r), Site::Simulation);
                    cfg.physics = common.physics;
                    cfg.settle = SETTLE;
                    cfg.wind_dir_deg = dir;
                    cfg.heading = heading && c.is_mpc();
                    cfg.trace = true;
                    jobs.push(Job { field: r, cfg });
                }
            }
        }
    }
    let results = run_jobs(common, &built, &jobs, "heading")?;
    let mut cells = Vec::new();
    for (chunk, job) in results.chunks(runs).zip(jobs.chunks(runs)) {
        let cfg = &job[0].cfg;
        let kept: Vec<&RunResult> = chunk.iter().filter(|r| r.lost.is_none()).collect();
        let rmse_h: Vec<f64> = kept.iter().map(|r| r.rmse[0].hypot(r.rmse[1])).collect();
        let off: Vec<f64> = kept
            .iter()
            .filter_map(|r| r.trace.last())
            .map(|row| {
                let e = row.euler[2] - cfg.wind_dir_deg.to_radians();
                (e - std::f64::consts::TAU * (e / std::f64::consts::TAU).round()).to_degrees().abs()
            })
            .collect();
        cells.push(Cell {
            controller: cfg.controller,
            wind_dir: cfg.wind_dir_deg,
            heading: cfg.heading,
            stats: pool(chunk),
            rmse_h: mean(&rmse_h),
            final_off_wind: mean(&off),
        });
    }

    ensure_dir(&common.out)?;
    let mut table = format!(
        "heading: {runs} x {duration:.0} s (after {SETTLE:.0} s) in IEC class A turbulence at {MEAN_WIND} m/s, {BOOM} m boom, the wind off the boom\n\
         {:<11} {:>7} {:>7} {:>9} {:>9} {:>9} {:>9} {:>5}\n",
        "controller", "dir deg", "heading", "rmse_h m", "rmse_x m", "rmse_y m", "off deg", "lost"
    );
    for c in &cells {
        table += &format!(
            "{:<11} {:>7.0} {:>7} {:>9} {:>9} {:>9} {:>9} {:>5}\n",
            c.controller.name(),
            c.wind_dir,
            if c.heading { "on" } else { "off" },
            fmt_m(c.rmse_h),
            fmt_m(c.stats.rmse_x),
            fmt_m(c.stats.rmse_y),
            c.final_off_wind.map_or("-".into(), |v| format!("{v:.1}")),
            c.stats.lost
        );
    }
    let mut panel = Panel {
        title: format!("horizontal RMSE, the mean wind off the boom ({MEAN_WIND} m/s, {BOOM} m boom)"),
        x_label: "wind direction off the boom [deg]".into(),
        y_label: "horizontal RMSE [m]".into(),
        lines: Vec::new(),
    };
    for &c in &controllers {
        for heading in [false, true] {
            let mut line = Line {
                label: format!("{} heading {}", c.name(), if heading { "on" } else { "off" }),
                ..Line::default()
            };
            for cell in cells.iter().filter(|x| x.controller == c && x.heading == heading) {
                if let Some(v) = cell.rmse_h {
                    line.points.push((cell.wind_dir, v));
                }
            }
            panel.lines.push(line);
        }
    }
    draw(&common.out.join("heading.png"), &[panel])?;

    let cell_json: Vec<serde_json::Value> = cells
        .iter()
        .map(|c| {
            json!({
                "controller": c.controller.name(), "wind_dir_deg": c.wind_dir, "heading": c.heading,
                "rmse_h": c.rmse_h, "final_off_wind_deg": c.final_off_wind,
                "rmse_x": c.stats.rmse_x, "rmse_y": c.stats.rmse_y, "std_x": c.stats.std_x,
                "mean_x": c.stats.mean_x, "runs": c.stats.runs, "lost": c.stats.lost, "fallbacks": c.stats.fallbacks,
            })
        })
        .collect();
    let summary = json!({
        "scenario": "heading",
        "inputs": {
            "model": common.model_path.display().to_string(), "runs": runs, "seed": common.seed,
            "duration_s": duration, "settle_s": SETTLE, "mean_wind_m_s": MEAN_WIND, "boom_m": BOOM,
            "wind_dirs_deg": dirs, "coherence": coherence.name(), "com_shift": common.com_shift,
            "physics": common.physics.on(), "estimator": common.estimator_name(), "iec_height_m": common.height,
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "cells": cell_json,
    });
    write_summary(&common.out, &summary)?;
    let get = |c: ControllerKind, dir: f64, heading: bool| {
        cells.iter().find(|x| x.controller == c && x.wind_dir == dir && x.heading == heading).and_then(|x| x.rmse_h)
    };
    let mut findings = String::new();
    for &c in &controllers {
        for &dir in dirs.iter().filter(|&&d| d != 0.0) {
            if let (Some(off), Some(on), Some(head_on)) = (get(c, dir, false), get(c, dir, true), get(c, 0.0, false)) {
                findings += &format!(
                    "- `{}`, wind {dir:.0} deg off the boom: horizontal RMSE {off:.4} m without heading control, \
                     {on:.4} m with it ({:+.0} %); head-on (0 deg, the paper's set-up) {head_on:.4} m.\n",
                    c.name(),
                    100.0 * (on / off - 1.0)
                );
            }
        }
    }
    write_report(
        &common.out,
        &common.model,
        &format!(
            "# heading\n\n```\n{table}```\n\nHow measured: {runs} IEC class A fields at {MEAN_WIND} m/s ({} coherence), \
             each turned about the vertical so the mean wind comes from `dir` off the vehicle's initial heading \
             (`--wind-dir`); every controller and direction on the same realizations. With heading control the yaw \
             reference turns upwind (the air's push read from the hover tilt, low-passed over 5 s, a 10 deg dead band, \
             at most 10 deg/s); `off deg` is the boom's final angle off the mean wind. The window opens {SETTLE:.0} s \
             after the start, when a 90 deg turn is done. The paper turns the boom into the wind by hand (\"known in \
             advance or estimated by letting the drone slightly drift\") and reports nothing off the wind.\n\n{findings}",
            coherence.name()
        ),
    )?;
    Ok(table)
}
