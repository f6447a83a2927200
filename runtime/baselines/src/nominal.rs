//! The nominal-model closed loop: the generated solver against the model it was generated from.
//!
//! Plant: the model's RK4 step at Ts with the true wind held over each interval, computed by the
//! hand-written reference implementation ([`crate::reference::rk4_step`], not the generated
//! code, so a generator bug cannot hide in both controller and plant); the vehicle faces the
//! wind at psi = 0 and the wind blows toward -x, into the probe, so the along-boom headwind
//! preview is exactly the wind speed. Perfect preview: `w_j = w(t_k + j Ts)`. The wind-unaware controller is the
//! same solver with a zero preview. Nothing here is tuned: the weights, bounds and physics are
//! the model file's.
use crate::reference::rk4_step;
use mpc_generated::generated::{GRAVITY, RK4_SUBSTEPS, TS};
use mpc_generated::{N, NU, NX, Params};
use std::time::Instant;
use windmpc_runtime::control::Controller;

/// The gusty wind of the nominal loop: `mean + 1.5 sin(0.7 t) + sin(2.3 t + 1)` m/s.
pub fn gusts_around(mean: f64) -> impl Fn(f64) -> f64 {
    move |t| mean + 1.5 * (0.7 * t).sin() + (2.3 * t + 1.0).sin()
}

/// The main job's wind: [`gusts_around`] 4 m/s.
pub fn gusty_wind(t: f64) -> f64 {
    gusts_around(4.0)(t)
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
    /// The commanded input of each step.
    pub inputs: Vec<[f64; NU]>,
}

/// What a controller returns for one step: the command and whether it is a fallback.
pub type Command = ([f64; NU], bool);

/// Runs `duration` seconds from `x0` in `wind(t)` with any controller (`control(x, preview)`).
pub fn run_with(
    params: Params,
    duration: f64,
    x0: [f64; NX],
    wind: impl Fn(f64) -> f64,
    preview: Preview,
    mut control: impl FnMut(&[f64; NX], &[f64; N + 1]) -> Command,
) -> LoopResult {
    let steps = (duration / TS).round() as usize;
    let mut x = x0;
    let mut sq = [0.0; 3];
    let mut failures = 0;
    let mut step_us = Vec::with_capacity(steps);
    let mut trace = Vec::with_capacity(steps);
    let mut inputs = Vec::with_capacity(steps);
    let mut horizon = [0.0; N + 1];
    for k in 0..steps {
        let t = k as f64 * TS;
        for (j, w) in horizon.iter_mut().enumerate() {
            *w = match preview {
                Preview::Perfect => wind(t + j as f64 * TS),
                Preview::None => 0.0,
            };
        }
        let start = Instant::now();
        let (u, fallback) = control(&x, &horizon);
        step_us.push(start.elapsed().as_secs_f64() * 1e6);
        failures += usize::from(fallback);
        let w = wind(t);
        trace.push([t, x[0], x[1], x[2], x[6], x[7], u[0], w]);
        inputs.push(u);
        x = rk4_step(&x, &u, w, &params, GRAVITY, TS, RK4_SUBSTEPS);
        for i in 0..3 {
            sq[i] += x[i] * x[i];
        }
    }
    LoopResult { rmse: sq.map(|s| (s / steps.max(1) as f64).sqrt()), step_us, failures, trace, inputs }
}

/// Runs `duration` seconds from hover at the origin with the generated MPC.
pub fn run(params: Params, duration: f64, wind: impl Fn(f64) -> f64, preview: Preview) -> LoopResult {
    let mut controller = Controller::new(params, [0.0; NX]);
    run_with(params, duration, [0.0; NX], wind, preview, |x, w| {
        let out = controller.step(x, w);
        (out.u, out.fallback)
    })
}
