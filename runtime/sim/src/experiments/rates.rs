//! `rates`: a slower drone (paper Fig. 7): 4 m/s IEC class A x booms, `aware` against `px4`.
//!
//! The platform's agility is a physical knob: the motors' time constants (spin-up and
//! spin-down, and the first-order lag at `--physics paper`) multiplied by 1, 2, 4 and 8
//! ([`MOTOR_TIME_SCALES`]), the rate loop's gains left at PX4's defaults, so the inner loop's
//! bandwidth falls as a real heavier-propellered vehicle's does; every controller flies the same
//! slowed plant. The MPC's rate bound stays the model file's (it is never active: the tilt the
//! turbulence needs is reached well under 30 deg/s). With `--limits` the scenario is the old
//! artificial one instead: the MPC's roll and pitch rate bound tightened (deg/s) on the model
//! file's plant.
use super::fields::FieldSpec;
use super::output::{ensure_dir, write_report, write_summary};
use super::plot::{Line, Panel, draw};
use super::stats::{fmt_m, pool};
use super::sweep::{Cell, grid};
use super::{Common, Job, build_fields, run_jobs};
use crate::closed_loop::{ControllerKind, RunConfig, Site};
use crate::wind_field::Coherence;
use serde_json::json;

/// m/s, the mean wind.
pub const WIND: f64 = 4.0;

/// The motors' time constants over the model file's, slowest last.
pub const MOTOR_TIME_SCALES: [f64; 4] = [1.0, 2.0, 4.0, 8.0];

/// Flies the scenario (paper Fig. 7) and writes its outputs; returns the table.
///
/// # Errors
///
/// A model or field that cannot be flown, or an output that cannot be written.
pub fn run(common: &Common, booms: Option<Vec<f64>>, limits: Option<Vec<f64>>) -> anyhow::Result<String> {
    let booms = booms.unwrap_or_else(|| (0..=8).map(|i| i as f64 * 0.25).collect());
    match limits {
        Some(limits) => run_limits(common, booms, limits),
        None => run_agility(common, booms),
    }
}

/// The physical knob: the motors slowed (see the module doc).
fn run_agility(common: &Common, booms: Vec<f64>) -> anyhow::Result<String> {
    let runs = common.runs_or(3);
    let duration = common.duration_or(70.0);
    let controllers = common.controllers_or(&[ControllerKind::Aware, ControllerKind::Px4]);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let rows = grid_slowed(common, coherence, &booms, &controllers, runs, duration)?;
    ensure_dir(&common.out)?;
    let a = &common.model.simulator.aero;
    let mut table = format!(
        "rates: {WIND} m/s, {runs} seeds x {duration:.0} s, {} coherence; motors slowed (time constants x the model file's: spin-up {} s, spin-down {} s); std_x (m) per boom, `L` = a run was lost\n{:>12}",
        coherence.name(),
        a.time_constant_up,
        a.time_constant_down,
        "motors"
    );
    for b in &booms {
        table += &format!(" {b:>7.2}");
    }
    table += "\n";
    let mut panels = Vec::new();
    let mut cell_json = Vec::new();
    for &c in &controllers {
        let mut panel = Panel {
            title: format!("std of the x error, motors slowed ({}, {WIND} m/s)", c.name()),
            x_label: "boom length [m]".into(),
            y_label: "std x error [m]".into(),
            lines: Vec::new(),
        };
        for (scale, cells) in &rows {
            table += &format!("{:>12}", format!("x{scale:.0} {}", c.name()));
            let mut line = Line { label: format!("motors x{scale:.0}"), ..Line::default() };
            for cell in cells.iter().filter(|x| x.controller == c) {
                let mark = if cell.stats.lost > 0 { "L" } else { " " };
                table += &format!(" {:>6}{mark}", fmt_m(cell.stats.std_x).trim_start_matches('0'));
                if let Some(s) = cell.stats.std_x {
                    line.points.push((cell.boom, s));
                    if cell.stats.lost > 0 {
                        line.marks.push((cell.boom, s));
                    }
                }
                let mut v = cell.json()?;
                if let Some(o) = v.as_object_mut() {
                    o.insert("motor_time_scale".into(), json!(scale));
                }
                cell_json.push(v);
            }
            table += "\n";
            panel.lines.push(line);
        }
        panels.push(panel);
    }
    draw(&common.out.join("rates.png"), &panels)?;
    // The preview's gain per agility: px4's std_x over aware's at the best boom.
    let mut gains = String::new();
    if controllers.contains(&ControllerKind::Aware) && controllers.contains(&ControllerKind::Px4) {
        for (scale, cells) in &rows {
            let best = super::sweep::optimum(cells.iter().filter(|x| x.controller == ControllerKind::Aware));
            let px4 = cells.iter().filter(|x| x.controller == ControllerKind::Px4).filter_map(|x| x.stats.std_x);
            let px4: Vec<f64> = px4.collect();
            let px4_mean = px4.iter().sum::<f64>() / px4.len().max(1) as f64;
            if let Some(b) = best.and_then(|b| b.stats.std_x.map(|s| (b.boom, s))) {
                gains += &format!(
                    "- motors x{scale:.0}: aware's best boom {:.2} m, std_x {:.3} m; px4 {:.3} m (mean over booms): \
                     px4 / aware {:.2}\n",
                    b.0,
                    b.1,
                    px4_mean,
                    px4_mean / b.1
                );
            }
        }
    }
    let summary = json!({
        "scenario": "rates",
        "inputs": {
            "model": common.model_path.display().to_string(), "runs": runs, "seed": common.seed,
            "duration_s": duration, "wind_m_s": WIND, "booms_m": booms, "motor_time_scales": MOTOR_TIME_SCALES,
            "coherence": coherence.name(), "com_shift": common.com_shift, "physics": common.physics.on(), "estimator": common.estimator_name(), "iec_height_m": common.height,
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "cells": cell_json,
    });
    write_summary(&common.out, &summary)?;
    write_report(
        &common.out,
        &common.model,
        &format!(
            "# rates\n\n```\n{table}```\n\nHow measured: as `sweep` at {WIND} m/s, with the plant's motors slowed: every \
             motor time constant multiplied by the factor (no rebuild; the same for every controller and boom; the rate \
             loop's PX4 gains unchanged, so its bandwidth falls with the motors'). Paper (Fig. 7): slower platforms \
             benefit more from preview. The MPC's rate bound is the model file's throughout.\n\n{gains}"
        ),
    )?;
    Ok(table)
}

/// Motor scales x booms x controllers x runs at [`WIND`]; one IEC field per run, shared by every
/// scale, boom and controller. Rows in [`MOTOR_TIME_SCALES`]' order.
fn grid_slowed(
    common: &Common,
    coherence: Coherence,
    booms: &[f64],
    controllers: &[ControllerKind],
    runs: usize,
    duration: f64,
) -> anyhow::Result<Vec<(f64, Vec<Cell>)>> {
    let settle = 5.0;
    let specs: Vec<FieldSpec> = (0..runs)
        .map(|r| FieldSpec::Iec {
            mean: WIND,
            coherence,
            seed: common.run_seed(r),
            duration: settle + duration + 2.0,
            height: common.height,
            uw: common.physics.uw_correlation,
            local: common.physics.local_advection,
        })
        .collect();
    let fields = build_fields(common, &specs)?;
    let (mut jobs, mut keys) = (Vec::new(), Vec::new());
    for scale in MOTOR_TIME_SCALES {
        for &boom in booms {
            for &c in controllers {
                keys.push((scale, c, boom));
                for r in 0..runs {
                    let mut cfg = RunConfig::new(c, common.boom(boom), duration, common.run_seed(r), Site::Simulation);
                    cfg.settle = settle;
                    cfg.physics = common.physics;
                    cfg.motor_time_scale = scale;
                    jobs.push(Job { field: r, cfg });
                }
            }
        }
    }
    let results = run_jobs(common, &fields, &jobs, "rates")?;
    let mut rows: Vec<(f64, Vec<Cell>)> = MOTOR_TIME_SCALES.iter().map(|&s| (s, Vec::new())).collect();
    for (i, (scale, controller, boom)) in keys.into_iter().enumerate() {
        let cell = Cell {
            controller,
            coherence,
            wind: WIND,
            boom,
            rate_limit_deg_s: None,
            stats: pool(&results[i * runs..(i + 1) * runs]),
            per_run: results[i * runs..(i + 1) * runs].to_vec(),
        };
        if let Some(row) = rows.iter_mut().find(|r| r.0 == scale) {
            row.1.push(cell);
        }
    }
    Ok(rows)
}

/// The artificial bound on the MPC's roll and pitch rates (`--limits`).
fn run_limits(common: &Common, booms: Vec<f64>, limits: Vec<f64>) -> anyhow::Result<String> {
    let runs = common.runs_or(3);
    let duration = common.duration_or(70.0);
    let controllers = common.controllers_or(&[ControllerKind::Aware]);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let lim: Vec<Option<f64>> = limits.iter().map(|&l| Some(l)).collect();
    let cells = grid(common, &[coherence], &[WIND], &lim, &booms, &controllers, runs, duration, "rates")?;
    ensure_dir(&common.out)?;
    let mut table = format!(
        "rates: {WIND} m/s, {runs} seeds x {duration:.0} s, {} coherence; std_x (m) per boom, `L` = a run was lost\n{:>9}",
        coherence.name(),
        "deg/s"
    );
    for b in &booms {
        table += &format!(" {b:>7.2}");
    }
    table += "\n";
    let mut panels = Vec::new();
    for &c in &controllers {
        let mut panel = Panel {
            title: format!("std of the x error, MPC body-rate bound tightened ({}, {WIND} m/s)", c.name()),
            x_label: "boom length [m]".into(),
            y_label: "std x error [m]".into(),
            lines: Vec::new(),
        };
        for &l in &limits {
            let row: Vec<&Cell> = cells.iter().filter(|x| x.controller == c && x.rate_limit_deg_s == Some(l)).collect();
            table += &format!("{:>9}", format!("{l:.0} {}", &c.name()[..1]));
            let mut line = Line { label: format!("{l:.0} deg/s"), ..Line::default() };
            for cell in row {
                let mark = if cell.stats.lost > 0 { "L" } else { " " };
                table += &format!(" {:>6}{mark}", fmt_m(cell.stats.std_x).trim_start_matches('0'));
                if let Some(s) = cell.stats.std_x {
                    line.points.push((cell.boom, s));
                    if cell.stats.lost > 0 {
                        line.marks.push((cell.boom, s));
                    }
                }
            }
            table += "\n";
            panel.lines.push(line);
        }
        panels.push(panel);
    }
    draw(&common.out.join("rates.png"), &panels)?;
    // Booms at which every limit gave the same figure: the bound was never reached there.
    let inactive: Vec<f64> = booms
        .iter()
        .copied()
        .filter(|&b| {
            let v: Vec<Option<f64>> = cells.iter().filter(|c| c.boom == b).map(|c| c.stats.std_x).collect();
            v.windows(2).all(|w| w[0] == w[1])
        })
        .collect();
    let lost_at = |l: f64| cells.iter().filter(|c| c.rate_limit_deg_s == Some(l)).map(|c| c.stats.lost).sum::<usize>();
    let (lo, hi) = (
        limits.iter().copied().fold(f64::INFINITY, f64::min),
        limits.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let finding = if inactive.is_empty() {
        String::from("The bound changed the result at every boom.")
    } else {
        format!(
            "At booms {:?} m every limit gave the same figure to the last digit: the MPC never asked for more than the \
             tightest bound there, so the bound was never active. The tilt needed to reject the turbulence here is \
             the MPC's eq. (2) drag (about 1.4 deg per 4 m/s of wind; the plant's rotor drag, which the MPC does not \
             know, adds about as much again, but the MPC only plans what it models), and reaching it takes less than \
             30 deg/s. \
             Where the boom's inertia makes the inner loop slow (longer booms), the bound matters the other way: \
             {} runs were lost at {lo:.0} deg/s against {} at {hi:.0} deg/s (a tight bound keeps the MPC from exciting \
             the slow loop). So the paper's trend (slower platforms gain more from preview) does not appear: in our \
             plant the rate bound is not what limits the response.",
            inactive,
            lost_at(lo),
            lost_at(hi)
        )
    };
    let cell_json: Vec<serde_json::Value> = cells.iter().map(Cell::json).collect::<anyhow::Result<_>>()?;
    let summary = json!({
        "scenario": "rates",
        "inputs": {
            "model": common.model_path.display().to_string(), "runs": runs, "seed": common.seed,
            "duration_s": duration, "wind_m_s": WIND, "booms_m": booms, "rate_limits_deg_s": limits,
            "coherence": coherence.name(), "com_shift": common.com_shift, "physics": common.physics.on(), "estimator": common.estimator_name(), "iec_height_m": common.height,
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "cells": cell_json,
    });
    write_summary(&common.out, &summary)?;
    write_report(
        &common.out,
        &common.model,
        &format!(
            "# rates\n\n```\n{table}```\n\nHow measured: as `sweep` at {WIND} m/s, with the MPC's bounds on the roll and pitch \
             rates (`u[1]`, `u[2]`) set to the limit at run time (`Solver::set_bounds`, no rebuild); the yaw-rate bound and \
             every other number unchanged. Paper (Fig. 7): slower platforms benefit more from preview, and once the boom \
             is long enough that the needed rate falls below the bound, all limits converge.\n\n{finding}\n"
        ),
    )?;
    Ok(table)
}
