//! `outdoor`: the outdoor flight (paper Fig. 10): IEC class A turbulence at a mean 4 m/s (its
//! gusts reach about 7.5 m/s, the paper's), a GPS-like state estimate, the pipeline as written
//! (`T_MA` = 60 s), 1 m boom aligned with the mean wind: x and y RMSE per controller.
use super::output::{ensure_dir, file_key, write_report, write_summary, write_trace};
use super::plot::{Line, Panel, draw};
use super::stats::{Stats, fmt_m, pool};
use super::{Common, IecHover, run_iec_hover};
use crate::closed_loop::{ControllerKind, Site};
use crate::wind_field::Coherence;
use serde_json::json;

/// m/s, the mean wind.
pub const MEAN_WIND: f64 = 4.0;

/// Flies the scenario (paper Fig. 10) and writes its outputs; returns the table.
///
/// # Errors
///
/// A model or field that cannot be flown, or an output that cannot be written.
pub fn run(common: &Common) -> anyhow::Result<String> {
    let runs = common.runs_or(5);
    let duration = common.duration_or(60.0);
    let controllers = common.controllers_or(&ControllerKind::ALL);
    let coherence = common.coherence_or(&[Coherence::Kristensen])[0];
    let settle = 5.0;
    let setup = IecHover { mean: MEAN_WIND, coherence, boom: 1.0, runs, duration, settle, site: Site::Outdoor };
    let results = run_iec_hover(common, &setup, &controllers, "outdoor")?;
    let per: Vec<(ControllerKind, Stats)> =
        controllers.iter().map(|&c| (c, pool(results.iter().filter(|r| r.controller == c)))).collect();
    ensure_dir(&common.out)?;
    let traces = common.out.join("traces");
    ensure_dir(&traces)?;
    for (i, r) in results.iter().enumerate() {
        write_trace(
            &traces.join(format!("outdoor_{}_run{}.csv", file_key(r.controller.name()), i / controllers.len())),
            r,
        )?;
    }
    let mut obj = serde_json::Map::new();
    for (c, s) in &per {
        obj.insert(c.name().into(), serde_json::to_value(s)?);
    }
    let get =
        |k: ControllerKind, f: fn(&Stats) -> Option<f64>| per.iter().find(|(c, _)| *c == k).and_then(|(_, s)| f(s));
    let pct = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => Some(100.0 * (1.0 - a / b)),
        _ => None,
    };
    // The paper's figures come from the flight log, i.e. the vehicle's own estimate: compare
    // like with like, and give the true error beside it.
    let x_gain =
        pct(get(ControllerKind::Aware, |s| s.rmse_x_estimate), get(ControllerKind::Px4, |s| s.rmse_x_estimate));
    let y_gain =
        pct(get(ControllerKind::Aware, |s| s.rmse_y_estimate), get(ControllerKind::Px4, |s| s.rmse_y_estimate));
    let x_gain_true = pct(get(ControllerKind::Aware, |s| s.rmse_x), get(ControllerKind::Px4, |s| s.rmse_x));
    let px4_xy =
        match (get(ControllerKind::Px4, |s| s.rmse_x_estimate), get(ControllerKind::Px4, |s| s.rmse_y_estimate)) {
            (Some(x), Some(y)) if y > 0.0 => Some(100.0 * (x / y - 1.0)),
            _ => None,
        };
    let mut summary = json!({
        "scenario": "outdoor",
        "inputs": {
            "model": common.model_path.display().to_string(), "runs": runs, "seed": common.seed,
            "duration_s": duration, "settle_s": settle, "mean_wind_m_s": MEAN_WIND, "coherence": coherence.name(),
            "boom_m": 1.0, "com_shift": common.com_shift, "physics": common.physics.on(), "estimator": common.estimator_name(), "iec_height_m": common.height, "site": "outdoor (GPS-like estimate, T_MA as written)",
            "wind_dir_deg": common.wind_dir_deg, "heading": common.heading,
            "controllers": controllers.iter().map(|c| c.name()).collect::<Vec<_>>(),
        },
        "controllers": obj,
        "x_rmse_reduction_aware_vs_px4_percent": x_gain,
        "y_rmse_reduction_aware_vs_px4_percent": y_gain,
        "x_rmse_reduction_aware_vs_px4_true_percent": x_gain_true,
        "px4_x_over_y_rmse_excess_percent": px4_xy,
        "figures_from": "the estimated position (as the paper's flight log); rmse_x/rmse_y are the true errors",
    });
    let mut table = format!(
        "outdoor: {runs} x {duration:.0} s, IEC class A at {MEAN_WIND} m/s, GPS-like estimate, 1 m boom\n{:<11} {:>9} {:>9} {:>12} {:>5} {:>5}\n",
        "controller", "rmse_x m", "rmse_y m", "x est m", "runs", "lost"
    );
    for (c, s) in &per {
        table += &format!(
            "{:<11} {:>9} {:>9} {:>12} {:>5} {:>5}\n",
            c.name(),
            fmt_m(s.rmse_x),
            fmt_m(s.rmse_y),
            fmt_m(s.rmse_x_estimate),
            s.runs,
            s.lost
        );
    }
    let f = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.0} %"));
    let way = |v: Option<f64>| match v {
        Some(x) if x < 0.0 => format!("{:.0} % higher", -x),
        Some(x) => format!("{x:.0} % lower"),
        None => "-".into(),
    };
    table += &format!(
        "aware vs px4, on the estimate (the paper's measure): x RMSE {}, y {} (paper: 54 % lower, about the same); on the true position: x {}\n",
        way(x_gain),
        way(y_gain),
        way(x_gain_true)
    );
    let panels: Vec<Panel> = [0usize, 1]
        .iter()
        .map(|&axis| Panel {
            title: format!("{} position error, run 0", ["x", "y"][axis]),
            x_label: "t [s]".into(),
            y_label: format!("{} error [m]", ["x", "y"][axis]),
            lines: results[..controllers.len()]
                .iter()
                .map(|r| Line {
                    label: r.controller.name().into(),
                    points: r.trace.iter().map(|row| (row.t, row.position[axis])).collect(),
                    ..Line::default()
                })
                .collect(),
        })
        .collect();
    draw(&common.out.join("outdoor.png"), &panels)?;
    let mut text = format!(
        "# outdoor\n\n```\n{table}```\n\nHow measured: {runs} runs of {duration:.0} s, one IEC field per run shared by every \
             controller. The paper's figures are from its flight log, i.e. the estimated position; ours are on the \
             estimate too (`x est`), with the true error beside (`rmse_x`, `rmse_y`).\n\n\
             | figure | paper (Fig. 10) | ours |\n| --- | --- | --- |\n\
             | x RMSE reduction, aware vs px4 | 54 % | {} (true position: {}) |\n\
             | y RMSE reduction, aware vs px4 | about the same | {} |\n\
             | px4: x RMSE above y RMSE | 47 % | {} |\n\n\
             Why the true-position gain is smaller: the GPS-like estimate wanders (a Gauss-Markov error, see the \
             assumptions) and every controller holds the estimate, not the truth, so that wander is in every true error \
             alike and no preview removes it. Why the gain on the estimate is below the paper's: with `--physics paper` \
             the plant's only wind force is the MPC's own drag model, so the px4 baseline is displaced less than on the \
             real vehicle (see the `gust` report); with the full plant (the default) the mean wind's unmodelled rotor \
             drag (about as large as eq. (2)'s) leaves the MPC, which has no integral action, a steady offset (`mean_x` \
             in `summary.json`) that PX4's velocity integrator removes, and that offset is in its RMSE. The lateral \
             wind (0.8 of the longitudinal sigma, not measured by a single probe) is the same for both.\n",
        f(x_gain),
        f(x_gain_true),
        f(y_gain),
        f(px4_xy)
    );
    crate::px4::report::annotate(common, &per, &mut summary, &mut text, &mut table)?;
    write_summary(&common.out, &summary)?;
    write_report(&common.out, &common.model, &text)?;
    Ok(table)
}
