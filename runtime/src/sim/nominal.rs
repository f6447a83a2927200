//! The nominal-model closed loop: the generated solver against the model it was generated from.
//!
//! Plant: the model's RK4 step at Ts with the true wind held over each interval, computed by the
//! hand-written reference implementation ([`crate::reference::rk4_step`], not the generated
//! code, so a generator bug cannot hide in both controller and plant); the wind blows
//! along the inertial x axis (the vehicle faces it at psi = 0), so the along-boom preview is
//! exactly the wind. Perfect preview: `w_j = w(t_k + j Ts)`. The wind-unaware controller is the
//! same solver with a zero preview. Nothing here is tuned: the weights, bounds and physics are
//! the model file's.
use crate::control::Controller;
use crate::reference::{rk4_step, PhysicalParams};
use mpc_generated::generated::{GRAVITY, RK4_SUBSTEPS, TS};
use mpc_generated::{Params, N, NX};
use std::time::Instant;

/// The gusty wind of the nominal loop: `4 + 1.5 sin(0.7 t) + sin(2.3 t + 1)` m/s.
pub fn gusty_wind(t: f64) -> f64 {
    4.0 + 1.5 * (0.7 * t).sin() + (2.3 * t + 1.0).sin()
}

/// How the controller sees the wind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preview {
    /// `w_j = w(t_k + j Ts)`.
    Perfect,
    /// Zero preview: the wind-unaware controller.
    None,
}

/// One closed-loop run.
#[derive(Debug, Clone)]
pub struct LoopResult {
    /// Root-mean-square position error per axis over the run (m).
    pub rmse: [f64; 3],
    /// Wall-clock time of each control step (us), in step order.
    pub step_us: Vec<f64>,
    /// Steps where the solver failed and the hover fallback flew.
    pub failures: usize,
    /// `t, px, py, pz, phi, theta, T, wind` per step.
    pub trace: Vec<[f64; 8]>,
}

/// Runs `duration` seconds from hover at the origin in `wind(t)`.
pub fn run(params: Params, duration: f64, wind: impl Fn(f64) -> f64, preview: Preview) -> LoopResult {
    let steps = (duration / TS).round() as usize;
    let mut controller = Controller::new(params, [0.0; NX]);
    let mut x = [0.0; NX];
    let mut sq = [0.0; 3];
    let mut step_us = Vec::with_capacity(steps);
    let mut trace = Vec::with_capacity(steps);
    let mut horizon = [0.0; N + 1];
    let plant = PhysicalParams { mass: params.mass, drag_area: params.drag_area, air_density: params.air_density };
    for k in 0..steps {
        let t = k as f64 * TS;
        for (j, w) in horizon.iter_mut().enumerate() {
            *w = match preview {
                Preview::Perfect => wind(t + j as f64 * TS),
                Preview::None => 0.0,
            };
        }
        let start = Instant::now();
        let out = controller.step(&x, &horizon);
        step_us.push(start.elapsed().as_secs_f64() * 1e6);
        let w = wind(t);
        trace.push([t, x[0], x[1], x[2], x[6], x[7], out.u[0], w]);
        x = rk4_step(&x, &out.u, w, &plant, GRAVITY, TS, RK4_SUBSTEPS);
        for i in 0..3 {
            sq[i] += x[i] * x[i];
        }
    }
    LoopResult { rmse: sq.map(|s| (s / steps.max(1) as f64).sqrt()), step_us, failures: controller.failures(), trace }
}

/// The median of a sample (NaN for an empty one).
pub fn median(values: &[f64]) -> f64 {
    percentile(values, 0.5)
}

/// The `q`-quantile (0..1) by nearest rank.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let idx = ((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    v[idx]
}
