//! `gust`: the indoor fan gust (paper Fig. 8): the sheet opens in front of a fan 2.5 m upstream,
//! 1 m boom, motion-capture estimate, the indoor pipeline profile (`T_MA` = 0.1 s), 10 runs per
//! fan setting aligned on the gust's onset at the vehicle; mean x error with a one-sigma band
//! and the RMSE per controller over the window `[onset - 2 s, onset + duration - 2 s]`.
use super::fields::{FieldSpec, fan_name};
use super::output::{ensure_dir, file_key, write_columns, write_report, write_summary, write_trace};
use super::plot::{Line, Panel, draw};
use super::stats::{Stats, fmt_m, pool};
use super::{Common, Job, build_fields, run_jobs};
use crate::closed_loop::{ControllerKind, RunConfig, RunResult, Site};
use crate::wind_field::FanSetting;
use mpc_generated::generated::TS;
use serde_json::json;

/// s of the window before the onset.
pub const BEFORE_ONSET: f64 = 2.0;
/// The paper's Fig. 8 RMSEs (4 m/s gust, 1 m boom): px4, unaware, aware.
pub const PAPER_FIG8: [(ControllerKind, f64); 3] =
    [(ControllerKind::Px4, 0.144), (ControllerKind::Unaware, 0.120), (ControllerKind::Aware, 0.048)];

/// Every run of one (fan, boom, controller) setting, with the onsets of its fields.
pub struct FanCell {
    /// The fan setting.
    pub fan: FanSetting,
    /// m, the boom.
    pub boom: f64,
    /// The controller.
    pub controller: ControllerKind,
    /// Its runs.
    pub runs: Vec<RunResult>,
    /// s, the gust's onset at the vehicle in each run.
    pub onsets: Vec<f64>,
}

/// Runs fans x booms x controllers x runs on shared fan realizations (one per fan and run).
pub fn fan_runs(
    common: &Common,
    fans: &[FanSetting],
    booms: &[f64],
    controllers: &[ControllerKind],
    runs: usize,
    duration: f64,
    what: &str,
) -> anyhow::Result<Vec<FanCell>> {
    let mut specs = Vec::new();
    for &fan in fans {
        for r in 0..runs {
            let (seed, duration) = (common.run_seed(r), 8.0 + duration + BEFORE_ONSET);
            specs.push(if common.physics.fan_jet {
                FieldSpec::FanSetting { fan, seed, duration }
            } else {
                FieldSpec::FanStep { fan, seed, duration }
            });
        }
    }
    let fields = build_fields(common, &specs)?;
    let mut jobs = Vec::new();
    let mut keys = Vec::new();
    for (fi, &fan) in fans.iter().enumerate() {
        for &boom in booms {
            for &c in controllers {
                keys.push((fan, boom, c));
                for r in 0..runs {
                    let field = fi * runs + r;
                    let onset = fields[field].onset.unwrap_or(3.0);
                    let mut cfg = RunConfig::new(c, common.boom(boom), duration, common.run_seed(r), Site::Indoor);
                    cfg.physics = common.physics;
                    cfg.settle = (onset - BEFORE_ONSET).max(0.0);
                    cfg.trace = true;
                    jobs.push(Job { field, cfg });
                }
            }
        }
    }
    let results = run_jobs(common, &fields, &jobs, what)?;
    let mut out = Vec::new();
    for (i, (fan, boom, controller)) in keys.into_iter().enumerate() {
        let chunk = &results[i * runs..(i + 1) * runs];
        let onsets = jobs[i * runs..(i + 1) * runs].iter().map(|j| fields[j.field].onset.unwrap_or(3.0)).collect();
        out.push(FanCell { fan, boom, controller, runs: chunk.to_vec(), onsets });
    }
    Ok(out)
}

/// The runs' x error and probe headwind on a common grid relative to onset: `(t_rel, mean, sd)`
/// per column (runs that were lost are left out).
pub fn aligned(setting: &FanCell, duration: f64) -> (Vec<f64>, [Vec<f64>; 2], [Vec<f64>; 2]) {
    let n = (duration / TS).round() as usize;
    let grid: Vec<f64> = (0..=n).map(|i| -BEFORE_ONSET + i as f64 * TS).collect();
    let mut cols: [Vec<Vec<f64>>; 2] = [Vec::new(), Vec::new()];
    for (run, &onset) in setting.runs.iter().zip(&setting.onsets) {
        if run.lost.is_some() || run.trace.is_empty() {
            continue;
        }
        for (c, pick) in
            [|r: &crate::closed_loop::TraceRow| r.position[0], |r: &crate::closed_loop::TraceRow| r.wind_probe]
                .iter()
                .enumerate()
        {
            cols[c].push(grid.iter().map(|&tr| interp(&run.trace, onset + tr, pick)).collect());
        }
    }
    let stat = |rows: &Vec<Vec<f64>>| -> (Vec<f64>, Vec<f64>) {
        (0..grid.len())
            .map(|i| {
                let v: Vec<f64> = rows.iter().map(|r| r[i]).filter(|x| x.is_finite()).collect();
                if v.is_empty() {
                    return (f64::NAN, f64::NAN);
                }
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let sd =
                    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(2).saturating_sub(1) as f64).sqrt();
                (m, sd)
            })
            .unzip()
    };
    let (mx, sx) = stat(&cols[0]);
    let (mw, sw) = stat(&cols[1]);
    (grid, [mx, mw], [sx, sw])
}

fn interp(trace: &[crate::closed_loop::TraceRow], t: f64, f: &dyn Fn(&crate::closed_loop::TraceRow) -> f64) -> f64 {
    let i = trace.partition_point(|r| r.t <= t);
    if i == 0 || i >= trace.len() {
        return f64::NAN;
    }
    let (a, b) = (&trace[i - 1], &trace[i]);
    let s = (t - a.t) / (b.t - a.t);
    f(a) + s * (f(b) - f(a))
}

/// Flies the scenario (paper Fig. 8) and writes its outputs; returns the table.
///
/// # Errors
///
/// A model or field that cannot be flown, or an output that cannot be written.
pub fn run(common: &Common, fans: &[FanSetting]) -> anyhow::Result<String> {
    let runs = common.runs_or(10);
    let duration = common.duration_or(12.0);
    let controllers = common.controllers_or(&ControllerKind::ALL);
    let settings = fan_runs(common, fans, &[1.0], &controllers, runs, duration, "gust")?;
    ensure_dir(&common.out)?;
    let traces = common.out.join("traces");
    ensure_dir(&traces)?;
    let mut by_fan = serde_json::Map::new();
    let mut table = String::new();
    let mut first: Option<serde_json::Map<String, serde_json::Value>> = None;
    let mut per_fan_stats: Vec<(FanSetting, Vec<(ControllerKind, Stats)>)> = Vec::new();
    for &fan in fans {
        let mine: Vec<&FanCell> = settings.iter().filter(|s| s.fan == fan).collect();
        let stats: Vec<(ControllerKind, Stats)> = mine.iter().map(|s| (s.controller, pool(&s.runs))).collect();
        let mut obj = serde_json::Map::new();
        for (c, s) in &stats {
            obj.insert(c.name().into(), serde_json::to_value(s)?);
        }
        if first.is_none() {
            first = Some(obj.clone());
        }
        by_fan.insert(fan_name(fan).into(), serde_json::Value::Object(obj));
        table += &format!(
            "gust, fan {} (~{} m/s), 1 m boom, {runs} runs aligned on onset, window {:.0} s\n{:<11} {:>9} {:>9} {:>9} {:>5} {:>5}\n",
            fan_name(fan),
            fan.nominal_speed(),
            duration,
            "controller",
            "rmse_x m",
            "(sd)",
            "paper m",
            "runs",
            "lost"
        );
        for (c, s) in &stats {
            let paper = PAPER_FIG8
                .iter()
                .find(|(k, _)| *k == *c && fan == FanSetting::High)
                .map_or("-".into(), |(_, v)| format!("{v:.3}"));
            table += &format!(
                "{:<11} {:>9} {:>9} {:>9} {:>5} {:>5}\n",
                c.name(),
                fmt_m(s.rmse_x),
                fmt_m(s.rmse_x_sd),
                paper,
                s.runs,
                s.lost
            );
        }
        // Aligned curves, CSV and plot.
        let mut header = vec!["t_rel".to_string()];
        let mut cols = Vec::new();
        let mut panel = Panel {
            title: format!("mean x error, one sigma band, fan {} (aligned on onset)", fan_name(fan)),
            x_label: "t - onset [s]".into(),
            y_label: "x error [m]".into(),
            lines: Vec::new(),
        };
        let mut wind = Panel {
            title: "headwind at the boom tip, pooled over runs".into(),
            x_label: "t - onset [s]".into(),
            y_label: "wind [m/s]".into(),
            lines: Vec::new(),
        };
        for s in &mine {
            let (grid, mean, sd) = aligned(s, duration);
            if cols.is_empty() {
                cols.push(grid.clone());
            }
            header.push(format!("mean_x_{}", s.controller.name()));
            header.push(format!("sd_x_{}", s.controller.name()));
            cols.push(mean[0].clone());
            cols.push(sd[0].clone());
            panel.lines.push(Line {
                label: s.controller.name().into(),
                points: grid.iter().copied().zip(mean[0].iter().copied()).collect(),
                band: (0..grid.len()).map(|i| (grid[i], mean[0][i] - sd[0][i], mean[0][i] + sd[0][i])).collect(),
                ..Line::default()
            });
            if wind.lines.is_empty() {
                header.push("mean_wind_probe".into());
                cols.push(mean[1].clone());
                wind.lines.push(Line {
                    label: "true headwind at the tip".into(),
                    points: grid.iter().copied().zip(mean[1].iter().copied()).collect(),
                    band: (0..grid.len()).map(|i| (grid[i], mean[1][i] - sd[1][i], mean[1][i] + sd[1][i])).collect(),
                    ..Line::default()
                });
            }
            for (r, run) in s.runs.iter().enumerate() {
                write_trace(
                    &traces.join(format!("gust_{}_{}_run{r}.csv", fan_name(fan), file_key(s.controller.name()))),
                    run,
                )?;
            }
        }
        let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
        write_columns(&common.out.join(format!("gust_{}_mean.csv", fan_name(fan))), &header_refs, &cols)?;
        draw(&common.out.join(format!("gust_{}.png", fan_name(fan))), &[panel, wind])?;
        per_fan_stats.push((fan, stats));
    }
    let mut summary = json!({
        "scenario": "gust",
        "inputs": {
            "model": common.model_path.display().to_string(), "runs": runs, "seed": common.seed,
            "window_s": duration, "window_start_before_onset_s": BEFORE_ONSET, "boom_m": 1.0,
            "fans": fans.iter().map(|&f| fan_name(f)).collect::<Vec<_>>(), "com_shift": common.com_shift, "physics": common.physics.on(), "estimator": common.estimator_name(),
            "site": "indoor (motion capture, pitot profile `indoor`: T_MA = 0.1 s)",
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "controllers": first.unwrap_or_default(),
        "fans": by_fan,
    });
    let m = &common.model;
    let force = 0.5 * m.environment.air_density * m.drag_area() * FanSetting::High.nominal_speed().powi(2);
    let lean_deg = (force / (m.mpc_mass() * m.environment.gravity)).atan().to_degrees();
    let s_aero = &m.simulator.aero;
    let hover_omega = (m.mpc_mass() * m.environment.gravity / (4.0 * s_aero.thrust_coefficient)).sqrt();
    let rotor_drag_per_ms = if common.physics.rotor_drag { hover_omega * s_aero.rotor_drag_coefficient } else { 0.0 };
    let mut text = report(
        &table,
        &per_fan_stats,
        runs,
        duration,
        (m.drag_area(), force, lean_deg),
        (&common.physics, rotor_drag_per_ms),
    );
    // Through PX4: the first fan's figures beside the same jobs in process.
    if let Some((_, first_fan)) = per_fan_stats.first() {
        crate::px4::report::annotate(common, first_fan, &mut summary, &mut text, &mut table)?;
    }
    write_summary(&common.out, &summary)?;
    write_report(&common.out, &common.model, &text)?;
    Ok(table)
}

/// `drag`: Cd A (m^2), the eq. (2) force at the high setting (N) and the lean it needs (deg).
fn report(
    table: &str,
    per_fan: &[(FanSetting, Vec<(ControllerKind, Stats)>)],
    runs: usize,
    duration: f64,
    drag: (f64, f64, f64),
    plant: (&crate::plant::Physics, f64),
) -> String {
    let (drag_area, force, lean_deg) = drag;
    let (physics, rotor_drag_per_ms) = plant;
    let mut s = format!("# gust\n\n```\n{table}```\n\n");
    s += &format!(
        "How measured: {runs} runs per fan setting, each its own fan realization (opening time, plateau speed, jet axis, \
         turbulence: `sim::wind_field::fan`), the same one for every controller; the x RMSE of the true position over \
         {duration:.0} s from {BEFORE_ONSET} s before the gust reaches the vehicle, then averaged over runs (sd across runs \
         in parentheses). `summary.json`'s `controllers` is the first fan listed (high by default), `fans` holds both.\n\n"
    );
    s += "| controller | paper RMSE (Fig. 8, ~4 m/s) | ours (high) |\n| --- | --- | --- |\n";
    if let Some((_, stats)) = per_fan.iter().find(|(f, _)| *f == FanSetting::High) {
        for (c, v) in PAPER_FIG8 {
            let ours = stats.iter().find(|(k, _)| *k == c).and_then(|(_, s)| s.rmse_x);
            s += &format!("| {} | {v:.3} m | {} |\n", c.name(), fmt_m(ours));
        }
    }
    let ours = |c: ControllerKind| {
        per_fan
            .iter()
            .find(|(f, _)| *f == FanSetting::High)
            .and_then(|(_, st)| st.iter().find(|(k, _)| *k == c))
            .and_then(|(_, s)| s.rmse_x)
    };
    let (px4, unaware, aware, oracle) = (
        ours(ControllerKind::Px4),
        ours(ControllerKind::Unaware),
        ours(ControllerKind::Aware),
        ours(ControllerKind::Oracle),
    );
    if let (Some(px4), Some(aware)) = (px4, aware) {
        if !physics.any_wrench() {
            s += &format!(
                "\n## Where ours differ, and why (`--physics paper`)\n\n\
                 - Every error is smaller than on the hardware: px4 by {:.1}x, aware by {:.1}x. The plant's only aerodynamic \
                 force is eq. (2), the MPC's own drag model: {force:.2} N at 4 m/s for Cd A = {drag_area} m^2, a {lean_deg:.1} deg lean, \
                 so the aware MPC's preview feeds forward the exact force. `--physics full` (the default) adds what a real \
                 vehicle and fan have.\n",
                0.144 / px4,
                0.048 / aware,
            );
        } else {
            let rotor = 4.0 * rotor_drag_per_ms;
            s += &format!(
                "\n## Where ours differ, and why\n\n\
                 - The plant is not the MPC's model (`--physics full`): at hover in a 4 m/s stream the four rotors' H-force \
                 alone is {:.2} N ({rotor:.3} N per m/s), against eq. (2)'s {force:.2} N for Cd A = {drag_area} m^2 (a {lean_deg:.1} deg lean), \
                 and the fan's jet (`sim::wind_field::fan`) has a front at half the flow's speed, a centreline inside \
                 its potential core from the fan to the vehicle (the free-jet law's core, 5.8 fan diameters = 5.2 m, \
                 against the 2.5 m to the hover point: the probe of any boom reads the centreline speed that reaches the \
                 vehicle, probe / vehicle 1.0 on the axis), turbulence growing from 5 % at the fan's face to 14.6 % at \
                 the vehicle (10.7 % at a 1 m boom's probe), and an end. Nothing was tuned to the paper's numbers.\n\
                 - Ours against the paper: px4 {:.3} m (paper 0.144), unaware {} (0.120), aware {:.3} m (0.048). What \
                 remains different is in the plant's assumptions (listed below), not measured on the S500: above all \
                 the fan (its diameter is assumed from its 13 000 CFM rating; its outflow is the paper's ~4 m/s, the \
                 rating's free-air flow being 2.4 times that) and the rotor coefficients (Gazebo's x500).\n\
                 - `oracle` (the true future wind at the vehicle) scores {}: `oracle`, `aware` and `unaware` fly the \
                 paper's eq. (2), which has no rotor drag, so their feed-forward is eq. (2)'s force alone; `aware+drag` \
                 and `aware+i` fly the model file's rotor drag too (see the model line below).\n\
                 - The unaware MPC has no integral action: an unmodelled steady force leaves an offset inside its RMSE \
                 that PX4's velocity integrator removes.\n",
                rotor * 4.0,
                px4,
                fmt_m(unaware),
                aware,
                fmt_m(oracle),
            );
        }
    }
    s
}
