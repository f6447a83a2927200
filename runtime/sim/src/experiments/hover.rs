//! `hover`: 60 s hover in IEC class A turbulence at 4 m/s mean, 1 m boom, every controller on the
//! same realizations (the README's main job).
use super::output::{ensure_dir, file_key, write_report, write_summary, write_trace};
use super::plot::{Line, Panel, draw};
use super::stats::{Stats, fmt_m, pool};
use super::{Common, IecHover, run_iec_hover};
use crate::closed_loop::{ControllerKind, RunResult, Site};
use crate::wind_field::Coherence;
use serde_json::json;

/// m/s, the mean wind.
pub const MEAN_WIND: f64 = 4.0;
/// m, the boom.
pub const BOOM: f64 = 1.0;

/// Runs the scenario, writes its outputs and returns the table printed on stdout.
pub fn run(common: &Common) -> anyhow::Result<String> {
    let runs = common.runs_or(2);
    let duration = common.duration_or(60.0);
    let controllers = common.controllers_or(&ControllerKind::ALL);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let settle = 5.0;
    let setup = IecHover { mean: MEAN_WIND, coherence, boom: BOOM, runs, duration, settle, site: Site::Simulation };
    super::faults::check_windows(&common.faults, settle + duration)?;
    let results = run_iec_hover(common, &setup, &controllers, "hover")?;
    // With `--fault`: the same runs without the faults, for the faults' cost.
    let fault_rows = if common.faults.is_empty() {
        None
    } else {
        Some(super::faults::against_none(common, &setup, &controllers, &results)?)
    };
    let per: Vec<(ControllerKind, Stats)> =
        controllers.iter().map(|&c| (c, pool(results.iter().filter(|r| r.controller == c)))).collect();

    ensure_dir(&common.out)?;
    let mut obj = serde_json::Map::new();
    for (c, s) in &per {
        obj.insert(c.name().to_string(), serde_json::to_value(s)?);
    }
    let mut summary = json!({
        "scenario": "hover",
        "inputs": {
            "model": common.model_path.display().to_string(),
            "runs": runs, "seed": common.seed, "duration_s": duration, "settle_s": settle,
            "mean_wind_m_s": MEAN_WIND, "turbulence": "IEC 61400-1 class A (NTM, Kaimal)",
            "coherence": coherence.name(), "boom_m": BOOM, "com_shift": common.com_shift, "physics": common.physics.on(), "estimator": common.estimator_name(), "iec_height_m": common.height,
            "wind_dir_deg": common.wind_dir_deg, "heading": common.heading,
            "site": "simulation (clean estimate, T_MA as written)",
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "controllers": obj,
    });
    if let Some(rows) = &fault_rows {
        summary["inputs"]["faults"] = json!(common.faults.iter().map(|f| f.spec()).collect::<Vec<_>>());
        summary["faults"] = serde_json::to_value(rows)?;
    }
    let traces = common.out.join("traces");
    ensure_dir(&traces)?;
    for (i, r) in results.iter().enumerate() {
        let run = i / controllers.len();
        write_trace(&traces.join(format!("hover_{}_run{run}.csv", file_key(r.controller.name()))), r)?;
    }
    plot(common, &results[..controllers.len()])?;
    let table = table(&per, runs, duration);
    let mut text = report(&per, &table, runs, duration, coherence);
    let mut table = table;
    if let Some(rows) = &fault_rows {
        let t = super::faults::table(rows);
        text += &format!(
            "\n## Faults\n\nEvery run above flew with `{}`. Their cost against the same runs without them:\n\n```\n{t}```\n\n{}",
            super::faults::label(&common.faults),
            super::faults::legend(&common.faults)
        );
        table += &format!("faults against none:\n{t}");
    }
    crate::px4::report::annotate(common, &per, &mut summary, &mut text, &mut table)?;
    write_summary(&common.out, &summary)?;
    write_report(&common.out, &common.model, &text)?;
    Ok(table)
}

fn table(per: &[(ControllerKind, Stats)], runs: usize, duration: f64) -> String {
    let mut t = format!(
        "hover: {runs} x {duration:.0} s in IEC class A turbulence at {MEAN_WIND} m/s, {BOOM} m boom\n{:<11} {:>9} {:>9} {:>9} {:>9} {:>9} {:>5} {:>5}\n",
        "controller", "rmse_x m", "std_x m", "mean_x m", "rmse_y m", "rmse_z m", "runs", "lost"
    );
    for (c, s) in per {
        t += &format!(
            "{:<11} {:>9} {:>9} {:>9} {:>9} {:>9} {:>5} {:>5}\n",
            c.name(),
            fmt_m(s.rmse_x),
            fmt_m(s.std_x),
            fmt_m(s.mean_x),
            fmt_m(s.rmse_y),
            fmt_m(s.rmse_z),
            s.runs,
            s.lost
        );
    }
    // How much the wind preview helps: `aware` (the paper's system) and `aware+i` (offset-free)
    // against each baseline that ran.
    let rmse = |k: ControllerKind| per.iter().find(|(c, _)| *c == k).and_then(|(_, s)| s.rmse_x);
    type Baselines<'a> = &'a [(ControllerKind, &'a str)];
    let headlines: [(ControllerKind, &str, Baselines); 2] = [
        (
            ControllerKind::Aware,
            "with the wind preview (aware)",
            &[
                (ControllerKind::Unaware, "unaware"),
                (ControllerKind::Px4, "px4"),
                (ControllerKind::Hold, "hold (the value of the preview itself)"),
            ],
        ),
        (
            ControllerKind::AwareI,
            "offset-free with the preview (aware+i)",
            &[(ControllerKind::UnawareI, "unaware+i"), (ControllerKind::Px4, "px4")],
        ),
    ];
    for (subject, label, baselines) in headlines {
        let Some(x) = rmse(subject) else { continue };
        let parts: Vec<String> = baselines
            .iter()
            .filter_map(|&(k, name)| {
                rmse(k).filter(|&b| b > 0.0).map(|b| {
                    let change = 100.0 * (x / b - 1.0);
                    let way = if change <= 0.0 { "lower" } else { "higher" };
                    format!("{:.0} % {way} than {name}", change.abs())
                })
            })
            .collect();
        if !parts.is_empty() {
            t += &format!("{label} the x RMSE is {}\n", parts.join(", "));
        }
    }
    t
}

fn plot(common: &Common, first_run: &[RunResult]) -> anyhow::Result<()> {
    let err = Panel {
        title: "x position error, run 0".into(),
        x_label: "t [s]".into(),
        y_label: "x error [m]".into(),
        lines: first_run
            .iter()
            .map(|r| Line {
                label: r.controller.name().into(),
                points: r.trace.iter().map(|row| (row.t, row.position[0])).collect(),
                ..Line::default()
            })
            .collect(),
    };
    let mut wind = Panel {
        title: "headwind, run 0".into(),
        x_label: "t [s]".into(),
        y_label: "wind [m/s]".into(),
        lines: Vec::new(),
    };
    if let Some(r) = first_run.iter().find(|r| r.controller == ControllerKind::Aware).or(first_run.first()) {
        wind.lines.push(Line {
            label: "at the vehicle (true)".into(),
            points: r.trace.iter().map(|x| (x.t, x.wind_vehicle)).collect(),
            ..Line::default()
        });
        wind.lines.push(Line {
            label: "at the probe (true)".into(),
            points: r.trace.iter().map(|x| (x.t, x.wind_probe)).collect(),
            ..Line::default()
        });
        wind.lines.push(Line {
            label: "pipeline output".into(),
            points: r.trace.iter().map(|x| (x.t, x.wind_filtered)).collect(),
            ..Line::default()
        });
    }
    draw(&common.out.join("hover.png"), &[err, wind])
}

fn report(per: &[(ControllerKind, Stats)], table: &str, runs: usize, duration: f64, coherence: Coherence) -> String {
    let get = |k: ControllerKind| per.iter().find(|(c, _)| *c == k).and_then(|(_, s)| s.rmse_x);
    let red = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.0} %", 100.0 * (1.0 - a / b)),
        _ => "-".into(),
    };
    format!(
        "# hover\n\n```\n{table}```\n\n\
         How measured: {runs} runs of {duration:.0} s (after 5 s of settling) in one IEC 61400-1 class A field per run \
         ({} coherence), the same realization and sensor noise for every controller; RMSE and standard \
         deviation of the true position error per run, averaged over runs that were not lost.\n\n\
         | figure | paper | ours |\n| --- | --- | --- |\n\
         | x RMSE reduction, aware vs px4 | 66 % (indoor gust, Fig. 8); 54 % (outdoor, Fig. 10) | {} |\n\
         | x RMSE reduction, aware vs unaware | 60 % (indoor gust, Fig. 8) | {} |\n\
         | x RMSE reduction, aware+i vs px4 | (the paper's MPC has no integral action) | {} |\n\
         | x RMSE reduction, aware+i vs unaware+i | (idem) | {} |\n\n\
         The paper gives no hover-in-turbulence RMSE at 1 m and 4 m/s beyond Fig. 6's curve; the comparisons above are \
         the nearest it reports. `oracle` knows the future wind at the vehicle: it bounds what any preview can buy. \
         `hold` knows the wind now at the vehicle (the preview's first stage held): `aware` against `hold` is the value \
         of the preview itself. The `unaware` MPC has no integral action, so the mean wind leaves a steady offset \
         (`mean_x`) that its RMSE contains and its `std_x` does not; PX4's velocity integrator removes it. Neither \
         has the paper's `aware`: the plant's forces beyond eq. (2) (rotor drag, flapping) push it downwind too. \
         `unaware+i` and `aware+i` are the same MPCs made offset-free: a disturbance observer estimates the \
         acceleration the model lacks from its own prediction error (time constant 1 s) and the MPC plans with \
         it over the horizon (`runtime/src/control/disturbance.rs`; `windmpc fly`'s default). `aware+i` against \
         `unaware+i` is the value of the preview once the offset is gone.\n",
        coherence.name(),
        red(get(ControllerKind::Aware), get(ControllerKind::Px4)),
        red(get(ControllerKind::Aware), get(ControllerKind::Unaware)),
        red(get(ControllerKind::AwareI), get(ControllerKind::Px4)),
        red(get(ControllerKind::AwareI), get(ControllerKind::UnawareI)),
    )
}
