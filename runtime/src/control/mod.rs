//! The control loop around the generated solver: one RTI step per control period, whole
//! ([`Controller::step`]) or split along its phases ([`Controller::feedback`] right after a new
//! state estimate, [`Controller::prepare`] after the command is sent), the run-time setters,
//! and the fallback when a step fails ([`fallback`]).
//!
//! A failed step (a non-finite state or preview, a QP iteration cap) never reaches the vehicle
//! as garbage: the controller flies the last good solution shifted to the current time for at
//! most `max_fallback_steps` steps, then sets [`ControlOutput::hand_over`]: the autopilot must
//! take over (its position hold), and `u` is hover thrust with zero body rates as a last
//! resort. The solver is left as it was before the failed call, so the next good step
//! warm-starts from the last good iterate; the first good step clears the fallback.
//!
//! The sequence for the flight loop, each period:
//!
//! ```text
//! new state x  -> feedback(&x) -> send out.u -> prepare(&wind) (the next period's preview)
//! ```
//!
//! `step(&x, &wind)` is `prepare(&wind)` then `feedback(&x)`, with the same result.
//!
//! Its fallback and recovery are tested on the nominal closed loop by the baselines
//! (`runtime/baselines/tests/control_fallback.rs`: the plant there is the reference RK4).
//!
//! With [`Controller::set_integral`] the controller is offset-free: a [`disturbance`] observer
//! updates the model's unmodelled acceleration each period from its prediction error, and the
//! next preparation plans with it (reset on hand-over and on [`Controller::reset`]).
//!
//! Offset-free also in its reference (a target calculation, [`Controller::target`]): the
//! solver tracks the user's reference with the roll and pitch of the steady tilt that cancels
//! the estimate, `(T/m) R e3 = g e3 + d`, so the angle weights of `Q` no longer trade that tilt
//! for a position error. Without integral action the target is the reference itself (the
//! paper's level attitude).
pub mod disturbance;
pub mod fallback;
pub mod heading;
pub mod heading_reset;
pub mod supervisor;

use disturbance::{DisturbanceObserver, DisturbanceSettings};
use fallback::{DEFAULT_MAX_FALLBACK_STEPS, Fallback, FallbackPlan};
use mpc_generated::generated::GRAVITY;
use mpc_generated::{N, NU, NX, Params, Solver, SolverBounds, Status, StepReport};

/// The reference `xref` with the roll and pitch of the steady tilt that holds the vehicle
/// against the acceleration `d` (NED, m/s^2) at `xref`'s heading: the thrust direction `R e3`
/// along `g e3 + d`. Unchanged for `d = 0`, or for a `d` that leaves no upward thrust (then
/// no steady tilt exists).
pub fn steady_tilt_reference(xref: &[f64; NX], d: [f64; 3]) -> [f64; NX] {
    let f = [d[0], d[1], GRAVITY + d[2]];
    let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    let mut r = *xref;
    if !(f[2] > 0.0 && norm.is_finite()) {
        return r;
    }
    let (s, c) = xref[8].sin_cos();
    // In the heading frame R e3 = (cos phi sin theta, -sin phi, cos phi cos theta).
    let fx = c * f[0] + s * f[1];
    let fy = -s * f[0] + c * f[1];
    r[6] = (-fy / norm).clamp(-1.0, 1.0).asin();
    r[7] = fx.atan2(f[2]);
    r
}

/// What one control step commands and how it got there.
#[derive(Debug, Clone, Copy)]
pub struct ControlOutput {
    /// `[T (N), wx, wy, wz (rad/s)]`.
    pub u: [f64; NU],
    /// The solver's report of this step.
    pub report: StepReport,
    /// The solver failed: `u` is the previous solution shifted to now (or, with `hand_over`,
    /// hover).
    pub fallback: bool,
    /// The MPC has no usable command (more than `max_fallback_steps` failures in a row, or a
    /// failure before any success): the autopilot must take over. `u` is hover thrust with zero
    /// body rates.
    pub hand_over: bool,
    /// Failed steps in a row, this one included (0 on a good step).
    pub consecutive_failures: usize,
}

/// The MPC controller: the generated solver, the reference, the fallback plan and (offset-free)
/// the disturbance observer.
pub struct Controller {
    solver: Solver,
    xref: [f64; NX],
    fallback: FallbackPlan,
    failures: usize,
    observer: Option<DisturbanceObserver>,
}

impl Controller {
    /// A controller for `params` (the model file's bounds for that mass) tracking `xref`, with
    /// [`DEFAULT_MAX_FALLBACK_STEPS`].
    pub fn new(params: Params, xref: [f64; NX]) -> Controller {
        Controller {
            solver: Solver::new(params),
            xref,
            fallback: FallbackPlan::new(DEFAULT_MAX_FALLBACK_STEPS),
            failures: 0,
            observer: None,
        }
    }

    /// Integral action on (`Some`: offset-free, with these settings; invalid ones are replaced
    /// by the defaults, see [`DisturbanceSettings::check`]) or off (`None`: the paper's MPC).
    /// Either way the estimate starts at zero.
    pub fn set_integral(&mut self, settings: Option<DisturbanceSettings>) {
        self.observer = settings.map(DisturbanceObserver::new);
        self.set_disturbance([0.0; 3]);
    }

    /// The observer, when integral action is on.
    pub fn observer(&self) -> Option<&DisturbanceObserver> {
        self.observer.as_ref()
    }

    /// m/s^2 NED, the disturbance the solver plans with (zero without integral action).
    pub fn disturbance(&self) -> [f64; 3] {
        self.solver.params().disturbance
    }

    /// The disturbance estimate back to zero (integral action stays on or off).
    pub fn reset_disturbance(&mut self) {
        if let Some(obs) = self.observer.as_mut() {
            obs.reset();
        }
        self.set_disturbance([0.0; 3]);
    }

    /// The next state does not follow from the last by motion (an estimator reset): the
    /// observer does not update from it.
    pub fn reanchor_disturbance(&mut self) {
        if let Some(obs) = self.observer.as_mut() {
            obs.reanchor();
        }
    }

    fn set_disturbance(&mut self, d: [f64; 3]) {
        if self.solver.params().disturbance != d {
            // Finite by construction (the observer never holds a non-finite estimate).
            let _ = self.solver.set_params(Params { disturbance: d, ..*self.solver.params() });
        }
    }

    /// After a step from `x` flying `out` with stage-0 wind `wind0`: the observer learns from
    /// the next state (held on a fallback or a thrust at its bound; reset on hand-over).
    fn observe_applied(&mut self, x: &[f64; NX], out: &ControlOutput, wind0: f64) {
        if out.hand_over {
            self.reset_disturbance();
            return;
        }
        let Some(obs) = self.observer.as_mut() else { return };
        let b = self.solver.bounds();
        let tol = 1e-6 * b.u_upper[0].abs().max(1.0);
        let saturated = out.u[0] >= b.u_upper[0] - tol || out.u[0] <= b.u_lower[0] + tol;
        obs.applied(x, &out.u, wind0, out.fallback || saturated);
    }

    /// The observer's update from the new state `x`, handed to the solver's parameters (the
    /// next preparation plans with it).
    fn observe_state(&mut self, x: &[f64; NX]) {
        let params = *self.solver.params();
        if let Some(obs) = self.observer.as_mut() {
            let d = obs.update(x, &params);
            self.set_disturbance(d);
        }
    }

    /// How many failed steps in a row fly the shifted previous solution before `hand_over`
    /// (at most `N - 1`, the plan's length; 0 hands over at the first failure).
    pub fn set_max_fallback_steps(&mut self, steps: usize) {
        self.fallback.set_max_steps(steps);
    }

    /// The bound on failed steps in a row flown on the shifted plan.
    pub fn max_fallback_steps(&self) -> usize {
        self.fallback.max_steps()
    }

    /// The generated solver.
    pub fn solver(&self) -> &Solver {
        &self.solver
    }

    /// The solver, for what the setters below do not cover.
    pub fn solver_mut(&mut self) -> &mut Solver {
        &mut self.solver
    }

    /// The user's reference (`[p, v, phi, theta, psi]`), before the target calculation.
    pub fn reference(&self) -> &[f64; NX] {
        &self.xref
    }

    /// The reference the solver tracks: the user's ([`Controller::reference`]) with, when
    /// integral action is on, the steady tilt that cancels the disturbance estimate
    /// ([`steady_tilt_reference`]: the target calculation).
    pub fn target(&self) -> [f64; NX] {
        if self.observer.is_some() {
            steady_tilt_reference(&self.xref, self.solver.params().disturbance)
        } else {
            self.xref
        }
    }

    /// Changes the reference the next steps track (the warm start is kept).
    pub fn set_reference(&mut self, xref: [f64; NX]) {
        self.xref = xref;
    }

    /// Changes the physical parameters (e.g. the MPC mass for another boom) and scales the
    /// thrust bounds with the new weight (their ratio to `m g` is kept; rate bounds unchanged).
    /// `Err` (nothing changed) for invalid parameters.
    /// The disturbance is the controller's (the observer's estimate), not `params`'.
    pub fn set_params(&mut self, params: Params) -> Result<(), Status> {
        let params = Params { disturbance: self.solver.params().disturbance, ..params };
        let ratio = params.mass / self.solver.params().mass;
        let mut bounds = *self.solver.bounds();
        bounds.u_lower[0] *= ratio;
        bounds.u_upper[0] *= ratio;
        self.solver.set_params(params)?;
        self.solver.set_bounds(bounds)
    }

    /// Changes the bounds from the next step on. `Err(NonFiniteInput)` for a NaN,
    /// `Err(InvalidBounds)` for a lower side above its upper side; nothing changed.
    pub fn set_bounds(&mut self, bounds: SolverBounds) -> Result<(), Status> {
        self.solver.set_bounds(bounds)
    }

    /// Symmetric body-rate limits `|w_i| <= max[i]` (rad/s) from the next step on.
    /// `Err(InvalidBounds)` for a negative limit, `Err(NonFiniteInput)` for a NaN.
    pub fn set_body_rate_limits(&mut self, max: [f64; 3]) -> Result<(), Status> {
        let mut bounds = *self.solver.bounds();
        for (i, &m) in max.iter().enumerate() {
            bounds.u_lower[i + 1] = -m;
            bounds.u_upper[i + 1] = m;
        }
        self.solver.set_bounds(bounds)
    }

    /// Failed steps so far (fallback or hand-over).
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// One control period: the RTI step from state `x` with the wind preview `wind` (N+1
    /// values; zeros for the wind-unaware controller).
    /// With integral action, the observer first updates from `x` and the step plans with it.
    pub fn step(&mut self, x: &[f64; NX], wind: &[f64; N + 1]) -> ControlOutput {
        self.observe_state(x);
        let target = self.target();
        let report = self.solver.rti_step(x, wind, &target);
        let out = self.output(report);
        self.observe_applied(x, &out, self.solver.wind()[0]);
        out
    }

    /// The feedback phase, right after a new state estimate: uses the preparation of the last
    /// [`Controller::prepare`] (or prepares with the last good preview if there was none).
    /// With integral action, the observer updates from `x` after the feedback (which uses the
    /// preparation as it was): the next preparation plans with the new estimate.
    pub fn feedback(&mut self, x: &[f64; NX]) -> ControlOutput {
        let report = self.solver.feedback(x);
        let out = self.output(report);
        self.observe_state(x);
        self.observe_applied(x, &out, self.solver.wind()[0]);
        out
    }

    /// [`Controller::feedback`] with the QP's active-set iterations capped at `max_qp_iterations`
    /// (at least 1): a QP that needs more fails as `QpMaxIterations` and the fallback flies.
    pub fn feedback_bounded(&mut self, x: &[f64; NX], max_qp_iterations: usize) -> ControlOutput {
        self.solver.set_max_qp_iterations(max_qp_iterations);
        self.feedback(x)
    }

    /// [`Controller::step`] with the QP's active-set iterations capped at `max_qp_iterations`
    /// (at least 1), as [`Controller::feedback_bounded`] caps the feedback.
    pub fn step_bounded(&mut self, x: &[f64; NX], wind: &[f64; N + 1], max_qp_iterations: usize) -> ControlOutput {
        self.solver.set_max_qp_iterations(max_qp_iterations);
        self.step(x, wind)
    }

    /// No feedback this period (no time left for it: a deadline cut): counted as a failed step,
    /// the fallback flies (the shifted previous solution, then hand-over). The solver is left as
    /// it is; the next preparation prepares again from the same iterate.
    pub fn skip(&mut self) -> ControlOutput {
        let report = StepReport::failed(Status::QpMaxIterations);
        if let Some(obs) = self.observer.as_mut() {
            obs.reanchor();
        }
        self.output(report)
    }

    /// The preparation phase for the next period, after the command is sent: `wind` is the
    /// preview for the next state's time. On `Err` (a non-finite preview) nothing changes and
    /// the next feedback prepares with the last good preview.
    pub fn prepare(&mut self, wind: &[f64; N + 1]) -> Result<(), Status> {
        let target = self.target();
        self.solver.prepare(wind, &target)
    }

    /// Forgets the trajectory, the fallback plan and the disturbance estimate: the next step
    /// starts cold (a new offboard session, a mode change).
    pub fn reset(&mut self) {
        self.solver.reset();
        self.fallback.clear();
        self.reset_disturbance();
    }

    fn output(&mut self, report: StepReport) -> ControlOutput {
        if report.status.is_usable() {
            self.fallback.succeeded(self.solver.inputs());
            return ControlOutput {
                u: self.solver.u0(),
                report,
                fallback: false,
                hand_over: false,
                consecutive_failures: 0,
            };
        }
        self.failures += 1;
        let (u, hand_over) = match self.fallback.failed() {
            Fallback::Shifted(u) => (u, false),
            Fallback::HandOver => (mpc_generated::u_hover(self.solver.params()), true),
        };
        ControlOutput {
            u,
            report,
            fallback: true,
            hand_over,
            consecutive_failures: self.fallback.consecutive_failures(),
        }
    }
}
