//! `faults`: the hover (IEC class A at 4 m/s, 1 m boom) with each fault of [`crate::faults`]
//! alone, against the same runs without a fault (same fields, seeds and noise: common random
//! numbers), the way `ablation` switches on one effect a row; and the fault table the `hover`
//! scenario's report gets with `--fault` (its faults together, against none).
//!
//! A row's cost is its x (and 3-D) RMSE minus the no-fault row's, over the runs neither lost.
//! Beside it, what the run showed of the defined behaviour ([`FaultKind::behaviour`]): failed
//! steps (fallbacks, hand-overs included), degraded previews, stale and held estimates,
//! re-anchors, cut steps, hand-overs to PX4, runs lost. A lost run is counted, never averaged in.
use super::hover::{BOOM, MEAN_WIND};
use super::output::{ensure_dir, write_report, write_summary};
use super::stats::{fmt_m, pool};
use super::{Common, IecHover, run_iec_hover};
use crate::closed_loop::{ControllerKind, RunResult, Site};
use crate::faults::{Fault, FaultKind};
use crate::wind_field::Coherence;
use serde::Serialize;
use serde_json::json;

/// The controllers of the scenario by default: the paper's system.
pub const CONTROLLERS: [ControllerKind; 1] = [ControllerKind::Aware];

/// What the runs of one controller under one fault set showed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observed {
    /// m, mean over surviving runs of the per-run x RMSE.
    pub rmse_x: Option<f64>,
    /// m, the same of the 3-D error (`sqrt(rmse_x^2 + rmse_y^2 + rmse_z^2)` of the means).
    pub rmse_3d: Option<f64>,
    /// m, `rmse_x` minus the no-fault row's (`None` on the no-fault row or if either is lost).
    pub cost_x: Option<f64>,
    /// m, the 3-D RMSE's cost against the same runs without the fault.
    pub cost_3d: Option<f64>,
    /// Runs flown.
    pub runs: usize,
    /// Runs lost.
    pub lost: usize,
    /// Failed control steps (shifted solution or hand-over), over all runs.
    pub fallbacks: usize,
    /// Control periods whose preview was degraded.
    pub degraded_previews: usize,
    /// Pitot samples the fault changed.
    pub pitot_samples_faulted: usize,
    /// Periods flown on an estimate that was not new.
    pub held_states: usize,
    /// Periods whose estimate was stale.
    pub stale_states: usize,
    /// Estimator resets re-anchored.
    pub reanchors: usize,
    /// Steps cut by the deadline.
    pub cut_steps: usize,
    /// Runs that handed over to PX4's position cascade.
    pub handovers: usize,
    /// s, the earliest hand-over (run time).
    pub first_handover_s: Option<f64>,
}

impl Observed {
    fn of<'a>(runs: impl IntoIterator<Item = &'a RunResult> + Clone, none: Option<&Observed>) -> Observed {
        let s = pool(runs.clone());
        let rmse_3d = match (s.rmse_x, s.rmse_y, s.rmse_z) {
            (Some(x), Some(y), Some(z)) => Some((x * x + y * y + z * z).sqrt()),
            _ => None,
        };
        let sum = |f: &dyn Fn(&RunResult) -> usize| runs.clone().into_iter().map(f).sum::<usize>();
        let diff = |a: Option<f64>, b: Option<Option<f64>>| match (a, b.flatten()) {
            (Some(a), Some(b)) => Some(a - b),
            _ => None,
        };
        Observed {
            rmse_x: s.rmse_x,
            rmse_3d,
            cost_x: diff(s.rmse_x, none.map(|n| n.rmse_x)),
            cost_3d: diff(rmse_3d, none.map(|n| n.rmse_3d)),
            runs: s.runs,
            lost: s.lost,
            fallbacks: s.fallbacks,
            degraded_previews: sum(&|r| r.degraded_previews),
            pitot_samples_faulted: sum(&|r| r.faults.pitot_samples),
            held_states: sum(&|r| r.faults.held_states),
            stale_states: sum(&|r| r.faults.stale_states),
            reanchors: sum(&|r| r.faults.reanchors),
            cut_steps: sum(&|r| r.faults.overruns),
            handovers: sum(&|r| usize::from(r.faults.handed_over.is_some())),
            first_handover_s: runs.into_iter().filter_map(|r| r.faults.handed_over).reduce(f64::min),
        }
    }
}

/// One row of the table: a fault set (`none`, one spec, or several joined by ` + `), a controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The fault as given (`NAME[:k=v,...]`).
    pub fault: String,
    /// The controller flown.
    pub controller: &'static str,
    /// What was seen.
    #[serde(flatten)]
    pub observed: Observed,
}

/// The rows of `sets` (label, results; the first is the no-fault set) for each controller.
pub fn rows(sets: &[(String, Vec<RunResult>)], controllers: &[ControllerKind]) -> Vec<Row> {
    let mut rows = Vec::new();
    for &c in controllers {
        fn of(r: &[RunResult], c: ControllerKind) -> Vec<&RunResult> {
            r.iter().filter(|r| r.controller == c).collect()
        }
        let none = sets.first().map(|(_, r)| Observed::of(of(r, c), None));
        for (i, (label, results)) in sets.iter().enumerate() {
            let observed = match (i, &none) {
                (0, Some(n)) => n.clone(),
                _ => Observed::of(of(results, c), none.as_ref()),
            };
            rows.push(Row { fault: label.clone(), controller: c.name(), observed });
        }
    }
    rows
}

/// The table of `rows` as text.
pub fn table(rows: &[Row]) -> String {
    let w = rows.iter().map(|r| r.fault.len()).max().unwrap_or(5).max(5);
    let mut t = format!(
        "{:<w$} {:<10} {:>8} {:>8} {:>8} {:>8} {:>5} {:>5} {:>5} {:>6} {:>5} {:>5} {:>5} {:>9}\n",
        "fault",
        "controller",
        "rmse_x m",
        "cost_x m",
        "rmse m",
        "cost m",
        "lost",
        "fallb",
        "degr",
        "stale",
        "held",
        "reanc",
        "cuts",
        "hand-over",
    );
    for r in rows {
        let o = &r.observed;
        let handover = match o.first_handover_s {
            Some(t) => format!("{}@{t:.2}s", o.handovers),
            None => "0".to_string(),
        };
        t += &format!(
            "{:<w$} {:<10} {:>8} {:>8} {:>8} {:>8} {:>5} {:>5} {:>5} {:>6} {:>5} {:>5} {:>5} {:>9}\n",
            r.fault,
            r.controller,
            fmt_m(o.rmse_x),
            fmt_m(o.cost_x),
            fmt_m(o.rmse_3d),
            fmt_m(o.cost_3d),
            format!("{}/{}", o.lost, o.runs),
            o.fallbacks,
            o.degraded_previews,
            o.stale_states,
            o.held_states,
            o.reanchors,
            o.cut_steps,
            handover,
        );
    }
    t
}

/// The report's text under a fault table: the columns, and each fault's defined behaviour.
pub fn legend(faults: &[Fault]) -> String {
    let mut kinds: Vec<FaultKind> = faults.iter().map(|f| f.kind).collect();
    kinds.sort();
    kinds.dedup();
    let mut t = String::from(
        "Columns: `rmse_x`, `rmse` (3-D) over the runs not lost and their `cost` against the `none` row (same \
         fields, seeds and noise); `lost` runs / runs; `fallb` failed control steps (the shifted solution, or hover \
         thrust at a hand-over); `degr` control periods flown on the zero preview (a degraded pipeline preview); \
         `stale` periods whose estimate was older than the `fly` config's `state_timeout` (the step ran on a NaN \
         state: a failed step, never the old estimate); `held` periods on an estimate that was not new; `reanc` \
         estimator resets re-anchored on; `cuts` steps cut by a missed deadline (`Controller::skip`); `hand-over` \
         runs handed over to PX4's position cascade and the earliest time (final: PX4 holds where its own estimate \
         was, to the end of the run). Times are run times, the 5 s settle included.\n\nThe defined behaviour of each \
         fault (`windmpc_sim::faults`):\n\n",
    );
    for k in kinds {
        t += &format!("- `{}`: {}.\n", k.name(), k.behaviour());
    }
    t
}

/// `Err` naming the fault whose window starts after a run of `end` s (it would never act).
pub fn check_windows(faults: &[Fault], end: f64) -> anyhow::Result<()> {
    for f in faults {
        anyhow::ensure!(
            f.start() < end,
            "--fault {}: starts at {} s, after the run's end at {end} s (settle + --duration)",
            f.spec(),
            f.start()
        );
    }
    Ok(())
}

/// The label of a fault set.
pub fn label(faults: &[Fault]) -> String {
    if faults.is_empty() {
        return "none".to_string();
    }
    faults.iter().map(Fault::spec).collect::<Vec<_>>().join(" + ")
}

/// For the `hover` scenario with `--fault`: its `results` (under `common.faults`) against the
/// same setup without them.
pub fn against_none(
    common: &Common,
    setup: &IecHover,
    controllers: &[ControllerKind],
    results: &[RunResult],
) -> anyhow::Result<Vec<Row>> {
    let mut rc = common.clone();
    rc.faults.clear();
    let none = run_iec_hover(&rc, setup, controllers, "no fault")?;
    Ok(rows(&[("none".to_string(), none), (label(&common.faults), results.to_vec())], controllers))
}

/// Runs the scenario, writes its outputs and returns the table printed on stdout.
pub fn run(common: &Common) -> anyhow::Result<String> {
    let runs = common.runs_or(2);
    let duration = common.duration_or(60.0);
    let controllers = common.controllers_or(&CONTROLLERS);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let settle = 5.0;
    let faults: Vec<Fault> = if common.faults.is_empty() {
        FaultKind::ALL.iter().map(|&k| Fault::new(k)).collect()
    } else {
        common.faults.clone()
    };
    check_windows(&faults, settle + duration)?;
    let setup = IecHover { mean: MEAN_WIND, coherence, boom: BOOM, runs, duration, settle, site: Site::Simulation };
    let mut rc = common.clone();
    rc.faults.clear();
    let mut sets = vec![("none".to_string(), run_iec_hover(&rc, &setup, &controllers, "none")?)];
    for f in &faults {
        rc.faults = vec![*f];
        sets.push((f.spec(), run_iec_hover(&rc, &setup, &controllers, f.kind.name())?));
    }
    let rows = rows(&sets, &controllers);
    let table = format!(
        "faults: hover {runs} x {duration:.0} s in IEC class A turbulence at {MEAN_WIND} m/s ({}), {BOOM} m boom, each fault alone\n{}",
        coherence.name(),
        table(&rows)
    );
    ensure_dir(&common.out)?;
    write_summary(
        &common.out,
        &json!({
            "scenario": "faults",
            "inputs": {
                "model": common.model_path.display().to_string(), "seed": common.seed, "com_shift": common.com_shift,
                "runs": runs, "duration_s": duration, "settle_s": settle, "mean_wind_m_s": MEAN_WIND,
                "coherence": coherence.name(), "boom_m": BOOM, "physics": common.physics.on(), "estimator": common.estimator_name(),
                "iec_height_m": common.height,
                "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
                "faults": faults.iter().map(Fault::spec).collect::<Vec<_>>(),
            },
            "cells": rows,
        }),
    )?;
    write_report(
        &common.out,
        &common.model,
        &format!(
            "# faults\n\n```\n{table}```\n\nEach row injects one fault (its spec with every parameter) into the hover of \
             the `hover` scenario, with the same fields, seeds and noise as the `none` row. Rerun: `windmpc sim faults \
             --duration {duration} --runs {runs} --seed {}`; one fault with other parameters: `--fault \
             NAME:k=v,...`.\n\n{}",
            common.seed,
            legend(&faults)
        ),
    )?;
    Ok(table)
}
