//! Per-run figures pooled into the summary's numbers.
//!
//! Every figure is the mean over the runs that were not lost of that run's own figure (RMSE
//! or standard deviation of the true position error over the evaluation window), with the
//! standard deviation across those runs beside it (the paper's Table II form: mean (sd)).
//! Lost runs are counted in `lost` and excluded; with no run left a figure is `None` (`null`).
use crate::closed_loop::RunResult;
use serde::Serialize;

/// Pooled figures of one setting (one controller, or one cell).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stats {
    /// m, mean over surviving runs of the per-run RMSE of x, y, z.
    pub rmse_x: Option<f64>,
    /// m, the same for y.
    pub rmse_y: Option<f64>,
    /// m, the same for z.
    pub rmse_z: Option<f64>,
    /// m, standard deviation across runs of the per-run x RMSE.
    pub rmse_x_sd: Option<f64>,
    /// m, mean over surviving runs of the per-run standard deviation of the x error.
    pub std_x: Option<f64>,
    /// m, its standard deviation across runs.
    pub std_x_sd: Option<f64>,
    /// m, mean x error (the steady offset the mean wind pushes the vehicle to).
    pub mean_x: Option<f64>,
    /// m, per-run RMSE of the *estimated* x and y (what the vehicle's own estimate shows,
    /// the only error a flight log has).
    pub rmse_x_estimate: Option<f64>,
    /// m, the same for y.
    pub rmse_y_estimate: Option<f64>,
    /// Runs done (lost ones included).
    pub runs: usize,
    /// Runs that left the 3 m box or tilted beyond 60 deg.
    pub lost: usize,
    /// MPC steps that fell back to hover, over all runs.
    pub fallbacks: usize,
    /// -, the share of the probe's readings (every run) taken at flow angles beyond its `Cp`
    /// table's measured range (`[simulator.probe] measured_to_deg`), where the table is an
    /// assumption, and the share of the dynamic pressure they carried.
    pub probe_beyond_measured: f64,
    /// -, the share of the dynamic pressure those readings carried.
    pub probe_q_beyond_measured: f64,
}

fn mean_sd(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (Some(m), Some(sd))
}

/// Pools the runs of one setting.
pub fn pool<'a>(runs: impl IntoIterator<Item = &'a RunResult>) -> Stats {
    let runs: Vec<&RunResult> = runs.into_iter().collect();
    let kept: Vec<&RunResult> = runs.iter().copied().filter(|r| r.lost.is_none()).collect();
    let col = |f: &dyn Fn(&RunResult) -> f64| kept.iter().map(|r| f(r)).collect::<Vec<f64>>();
    let (rmse_x, rmse_x_sd) = mean_sd(&col(&|r| r.rmse[0]));
    let (std_x, std_x_sd) = mean_sd(&col(&|r| r.std[0]));
    let exposure = runs.iter().fold(crate::pitot::ProbeExposure::default(), |a, r| a.merged(r.probe));
    Stats {
        rmse_x,
        rmse_y: mean_sd(&col(&|r| r.rmse[1])).0,
        rmse_z: mean_sd(&col(&|r| r.rmse[2])).0,
        rmse_x_sd,
        std_x,
        std_x_sd,
        mean_x: mean_sd(&col(&|r| r.mean[0])).0,
        rmse_x_estimate: mean_sd(&col(&|r| r.rmse_estimate[0])).0,
        rmse_y_estimate: mean_sd(&col(&|r| r.rmse_estimate[1])).0,
        runs: runs.len(),
        lost: runs.len() - kept.len(),
        fallbacks: runs.iter().map(|r| r.fallbacks).sum(),
        probe_beyond_measured: exposure.share(),
        probe_q_beyond_measured: exposure.q_share(),
    }
}

/// The probe's readings beyond its `Cp` table's measured range, in % of the readings and (in
/// brackets) of the dynamic pressure.
pub fn fmt_tail(s: &Stats) -> String {
    format!("{:.1} ({:.1})", 100.0 * s.probe_beyond_measured, 100.0 * s.probe_q_beyond_measured)
}

/// `v` with 4 significant decimals in m, or "lost" / "-".
pub fn fmt_m(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.4}"))
}
