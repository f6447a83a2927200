//! The OCP data ([`OcpSpec`]) and the Gauss-Newton SQP around it ([`ReferenceSqp`]): solved to
//! convergence from a cold start, or one real-time iteration per call with shifting.

use super::clarabel_qp::solve_dense_qp;
use super::condense::{CondensedQp, linearize};
pub use super::error::ReferenceError;
use super::ode::rk4_step;
use super::phases::PhaseTimes;
use super::sparse_qp::{SubproblemStep, solve_condensed_subproblem, solve_sparse_subproblem};
use std::time::Instant;
use windmpc_model::Model;
use windmpc_model::Params;

const NX: usize = 9;
const NU: usize = 4;

/// The default convergence tolerance of [`ReferenceSqp::solve`] on `max(|du|_inf, |dx|_inf)`.
pub const DEFAULT_TOL: f64 = 1e-10;

/// The OCP: horizon, weights, bounds and physical parameters, all runtime-sized.
#[derive(Debug, Clone, PartialEq)]
pub struct OcpSpec {
    /// N, the number of shooting intervals.
    pub n: usize,
    /// s, Ts.
    pub ts: f64,
    /// RK4 steps per interval.
    pub substeps: usize,
    /// m/s^2, g.
    pub gravity: f64,
    /// Diagonal of Q (stages 0..N-1).
    pub q: [f64; NX],
    /// Diagonal of R, on `u - u_hover`.
    pub r: [f64; NU],
    /// Diagonal of P (stage N).
    pub p: [f64; NX],
    /// The run-time parameters (mass, drag, air).
    pub params: Params,
    /// Thrust bounds as multiples of `mass * gravity`.
    pub thrust_over_weight: [f64; 2],
    /// rad/s, symmetric bounds on `wx, wy, wz`.
    pub body_rate_max: [f64; 3],
    /// State bounds on stages 1..N; a component with both bounds infinite is unconstrained.
    pub x_lower: [f64; NX],
    /// Upper state bounds on stages 1..N.
    pub x_upper: [f64; NX],
}

impl OcpSpec {
    /// The OCP of a model file (MPC mass = drone + boom + sensor).
    pub fn from_model(m: &Model) -> OcpSpec {
        OcpSpec {
            n: m.horizon.steps,
            ts: m.horizon.sample_time,
            substeps: m.horizon.rk4_substeps,
            gravity: m.environment.gravity,
            q: m.weights.state,
            r: m.weights.input,
            p: m.weights.terminal,
            params: Params {
                mass: m.mpc_mass(),
                drag_area: m.drag_area(),
                air_density: m.environment.air_density,
                disturbance: [0.0; 3],
                rotor_drag: m.vehicle.rotor_drag,
            },
            thrust_over_weight: m.bounds.thrust_over_weight,
            body_rate_max: m.bounds.body_rate_max,
            x_lower: m.bounds.state_lower,
            x_upper: m.bounds.state_upper,
        }
    }

    /// `(m g, 0, 0, 0)`.
    pub fn u_hover(&self) -> [f64; NU] {
        [self.params.mass * self.gravity, 0.0, 0.0, 0.0]
    }

    /// Input lower bounds `(T_min, -wx_max, -wy_max, -wz_max)`.
    pub fn u_lower(&self) -> [f64; NU] {
        let [rx, ry, rz] = self.body_rate_max;
        [self.thrust_over_weight[0] * self.params.mass * self.gravity, -rx, -ry, -rz]
    }

    /// Input upper bounds `(T_max, wx_max, wy_max, wz_max)`.
    pub fn u_upper(&self) -> [f64; NU] {
        let [rx, ry, rz] = self.body_rate_max;
        [self.thrust_over_weight[1] * self.params.mass * self.gravity, rx, ry, rz]
    }

    /// Indices of the state components with at least one finite bound.
    pub fn bounded_states(&self) -> Vec<usize> {
        (0..NX).filter(|&s| self.x_lower[s].is_finite() || self.x_upper[s].is_finite()).collect()
    }

    /// `sum_j (x_j - xref)'Q(x_j - xref) + (u_j - u_hover)'R(u_j - u_hover) + (x_N - xref)'P(x_N - xref)`
    /// (no 1/2). `x` must hold N+1 states and `u` N inputs; otherwise the result is NaN.
    pub fn cost(&self, x: &[[f64; NX]], u: &[[f64; NU]], xref: &[f64; NX]) -> f64 {
        if x.len() != self.n + 1 || u.len() != self.n {
            return f64::NAN;
        }
        let quad = |w: &[f64], v: &[f64], r: &[f64]| -> f64 {
            w.iter().zip(v).zip(r).map(|((w, v), r)| w * (v - r) * (v - r)).sum()
        };
        let u_hover = self.u_hover();
        let stages: f64 = x.iter().zip(u).map(|(xj, uj)| quad(&self.q, xj, xref) + quad(&self.r, uj, &u_hover)).sum();
        stages + quad(&self.p, &x[self.n], xref)
    }

    /// Checks every field's domain (the model loader's rules, for specs built by hand).
    pub fn validate(&self) -> Result<(), ReferenceError> {
        let bad = |field, reason: &str| Err(ReferenceError::InvalidSpec { field, reason: reason.to_string() });
        let finite_ge = |v: &[f64], lo: f64| v.iter().all(|x| x.is_finite() && *x >= lo);
        let finite_gt = |v: &[f64], lo: f64| v.iter().all(|x| x.is_finite() && *x > lo);
        if self.n == 0 {
            return bad("n", "must be at least 1");
        }
        if self.substeps == 0 {
            return bad("substeps", "must be at least 1");
        }
        let checks: [(&'static str, bool, &str); 11] = [
            ("ts", finite_gt(&[self.ts], 0.0), "must be finite and > 0"),
            ("gravity", finite_gt(&[self.gravity], 0.0), "must be finite and > 0"),
            ("q", finite_ge(&self.q, 0.0), "entries must be finite and >= 0"),
            ("r", finite_gt(&self.r, 0.0), "entries must be finite and > 0"),
            ("p", finite_ge(&self.p, 0.0), "entries must be finite and >= 0"),
            ("params.mass", finite_gt(&[self.params.mass], 0.0), "must be finite and > 0"),
            ("params.drag_area", finite_ge(&[self.params.drag_area], 0.0), "must be finite and >= 0"),
            ("params.air_density", finite_ge(&[self.params.air_density], 0.0), "must be finite and >= 0"),
            (
                "thrust_over_weight",
                finite_ge(&self.thrust_over_weight, 0.0) && self.thrust_over_weight[0] <= self.thrust_over_weight[1],
                "must be finite, >= 0 and increasing",
            ),
            ("body_rate_max", finite_ge(&self.body_rate_max, 0.0), "entries must be finite and >= 0"),
            (
                "x_lower/x_upper",
                self.x_lower
                    .iter()
                    .zip(&self.x_upper)
                    .all(|(l, u)| l <= u && *l < f64::INFINITY && *u > f64::NEG_INFINITY),
                "need lower <= upper, lower < inf, upper > -inf (no NaN)",
            ),
        ];
        match checks.iter().find(|(_, ok, _)| !ok) {
            Some(&(field, _, reason)) => bad(field, reason),
            None => Ok(()),
        }
    }
}

/// A solution of the OCP (or the current RTI iterate).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSolution {
    /// The input to apply now, `u[0]`.
    pub u0: [f64; NU],
    /// N inputs.
    pub u: Vec<[f64; NU]>,
    /// N+1 states (`x[0]` = x0 once the first step is taken).
    pub x: Vec<[f64; NX]>,
    /// SQP iterations (QP solves) of this call.
    pub iterations: usize,
    /// The last step was below the tolerance ([`DEFAULT_TOL`] for [`ReferenceSqp::rti_step`]).
    pub converged: bool,
    /// [`OcpSpec::cost`] of `(x, u)`.
    pub cost: f64,
}

/// The SQP's guess `(xbar_0..N, ubar_0..N-1)`, the point the next iteration linearizes at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guess<'a> {
    /// The states `xbar_0..N`.
    pub x: &'a [[f64; NX]],
    /// The inputs `ubar_0..N-1`.
    pub u: &'a [[f64; NU]],
}

/// The generic reference SQP: Gauss-Newton, multiple shooting, full steps, condensed dense QP
/// solved by clarabel. It keeps its guess between calls (for RTI and warm starts).
#[derive(Debug, Clone)]
pub struct ReferenceSqp {
    spec: OcpSpec,
    xbar: Vec<[f64; NX]>,
    ubar: Vec<[f64; NU]>,
    /// No guess yet: the next call starts from `xbar_j = x0`, `ubar_j = u_hover`.
    cold: bool,
    /// Wall-clock time of the last iteration's phases.
    last_phases: PhaseTimes,
}

impl ReferenceSqp {
    /// The solver for `spec`.
    pub fn new(spec: OcpSpec) -> Self {
        let (xbar, ubar) = (vec![[0.0; NX]; spec.n + 1], vec![spec.u_hover(); spec.n]);
        ReferenceSqp { spec, xbar, ubar, cold: true, last_phases: PhaseTimes::default() }
    }

    /// Its specification.
    pub fn spec(&self) -> &OcpSpec {
        &self.spec
    }

    /// Time of the last SQP iteration by phase: linearization (dual-number Jacobians),
    /// condensing (dense, into fresh matrices), QP (clarabel at 1e-12, set up anew, and the
    /// step). A shift before it is not included.
    pub fn last_phases(&self) -> PhaseTimes {
        self.last_phases
    }

    /// Forgets the guess: the next call cold-starts.
    pub fn reset(&mut self) {
        self.cold = true;
    }

    /// The current guess, `None` before the first call or after [`reset`](Self::reset).
    pub fn guess(&self) -> Option<Guess<'_>> {
        (!self.cold).then_some(Guess { x: &self.xbar, u: &self.ubar })
    }

    /// The next iteration's subproblem at the current guess (cold-started if there is none, no
    /// shift), in sparse form by clarabel; the guess is not updated.
    pub fn sparse_subproblem(
        &mut self,
        x0: &[f64; NX],
        wind: &[f64],
        xref: &[f64; NX],
    ) -> Result<SubproblemStep, ReferenceError> {
        self.check_inputs(x0, wind, xref)?;
        self.cold_start_if_needed(x0);
        solve_sparse_subproblem(&self.spec, &self.xbar, &self.ubar, wind, x0, xref)
    }

    /// [`sparse_subproblem`](Self::sparse_subproblem) by the condensed path: the step that
    /// [`solve_warm`](Self::solve_warm) with `max_iter = 1` would take.
    pub fn condensed_subproblem(
        &mut self,
        x0: &[f64; NX],
        wind: &[f64],
        xref: &[f64; NX],
    ) -> Result<SubproblemStep, ReferenceError> {
        self.check_inputs(x0, wind, xref)?;
        self.cold_start_if_needed(x0);
        solve_condensed_subproblem(&self.spec, &self.xbar, &self.ubar, wind, x0, xref)
    }

    /// Iterates from a cold start until `max(|du|_inf, |dx|_inf) < tol` or `max_iter` iterations.
    pub fn solve(
        &mut self,
        x0: &[f64; NX],
        wind: &[f64],
        xref: &[f64; NX],
        tol: f64,
        max_iter: usize,
    ) -> Result<ReferenceSolution, ReferenceError> {
        self.reset();
        self.solve_warm(x0, wind, xref, tol, max_iter)
    }

    /// [`solve`](Self::solve) from the current guess (no reset, no shift): e.g. re-solving from a
    /// solution, which must take a single iteration. Cold-starts if there is no guess.
    pub fn solve_warm(
        &mut self,
        x0: &[f64; NX],
        wind: &[f64],
        xref: &[f64; NX],
        tol: f64,
        max_iter: usize,
    ) -> Result<ReferenceSolution, ReferenceError> {
        self.check_inputs(x0, wind, xref)?;
        if tol.is_nan() {
            return Err(ReferenceError::NonFinite { input: "tol", index: 0, value: tol });
        }
        self.cold_start_if_needed(x0);
        let mut iterations = 0;
        let mut converged = false;
        while iterations < max_iter && !converged {
            converged = self.iterate(x0, wind, xref)? < tol;
            iterations += 1;
        }
        Ok(self.solution(xref, iterations, converged))
    }

    /// One real-time iteration: shift the previous guess (except right after a cold start), then
    /// one SQP iteration with the new `x0` (initial-value embedding).
    pub fn rti_step(
        &mut self,
        x0: &[f64; NX],
        wind: &[f64],
        xref: &[f64; NX],
    ) -> Result<ReferenceSolution, ReferenceError> {
        self.check_inputs(x0, wind, xref)?;
        if !self.cold_start_if_needed(x0) {
            self.shift(wind);
        }
        let step = self.iterate(x0, wind, xref)?;
        Ok(self.solution(xref, 1, step < DEFAULT_TOL))
    }

    fn check_inputs(&self, x0: &[f64; NX], wind: &[f64], xref: &[f64; NX]) -> Result<(), ReferenceError> {
        self.spec.validate()?;
        let expected = self.spec.n + 1;
        if wind.len() != expected {
            return Err(ReferenceError::WrongLength { input: "wind", expected, got: wind.len() });
        }
        for (input, v) in [("x0", &x0[..]), ("wind", wind), ("xref", &xref[..])] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(ReferenceError::NonFinite { input, index, value: v[index] });
            }
        }
        Ok(())
    }

    /// Sets `xbar_j = x0`, `ubar_j = u_hover` if there is no guess; returns whether it did.
    fn cold_start_if_needed(&mut self, x0: &[f64; NX]) -> bool {
        if !self.cold {
            return false;
        }
        self.xbar.fill(*x0);
        self.ubar.fill(self.spec.u_hover());
        self.cold = false;
        true
    }

    /// Moves the guess one interval ahead; the new last state is simulated with `wind[N-1]`.
    fn shift(&mut self, wind: &[f64]) {
        let n = self.spec.n;
        self.ubar.rotate_left(1);
        if n >= 2 {
            // ubar_{N-1} is kept: it now sits at N-2, where the old ubar_0 did not land.
            self.ubar[n - 1] = self.ubar[n - 2];
        }
        self.xbar.rotate_left(1);
        let s = &self.spec;
        self.xbar[n] =
            rk4_step(&self.xbar[n - 1], &self.ubar[n - 1], wind[n - 1], &s.params, s.gravity, s.ts, s.substeps);
    }

    /// One Gauss-Newton iteration with a full step; returns `max(|du|_inf, |dx|_inf)`.
    fn iterate(&mut self, x0: &[f64; NX], wind: &[f64], xref: &[f64; NX]) -> Result<f64, ReferenceError> {
        let t0 = Instant::now();
        let lin = linearize(&self.spec, &self.xbar, &self.ubar, wind);
        let t1 = Instant::now();
        let qp = CondensedQp::build(&self.spec, &self.xbar, &self.ubar, x0, xref, &lin);
        let t2 = Instant::now();
        let sol = solve_dense_qp(&qp.h, &qp.g, &qp.lb, &qp.ub, &qp.c, &qp.lc, &qp.uc)?;
        let (dx, du) = qp.expand(&sol.z);
        let mut step: f64 = 0.0;
        for (x, d) in self.xbar.iter_mut().zip(&dx) {
            for (xi, di) in x.iter_mut().zip(d) {
                *xi += di;
                step = step.max(di.abs());
            }
        }
        for (u, d) in self.ubar.iter_mut().zip(&du) {
            for (ui, di) in u.iter_mut().zip(d) {
                *ui += di;
                step = step.max(di.abs());
            }
        }
        let us = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e6;
        self.last_phases =
            PhaseTimes { linearize_us: us(t0, t1), condense_us: us(t1, t2), qp_us: us(t2, Instant::now()) };
        Ok(step)
    }

    fn solution(&self, xref: &[f64; NX], iterations: usize, converged: bool) -> ReferenceSolution {
        ReferenceSolution {
            u0: self.ubar[0],
            u: self.ubar.clone(),
            x: self.xbar.clone(),
            iterations,
            converged,
            cost: self.spec.cost(&self.xbar, &self.ubar, xref),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec_with_horizon(n: usize) -> OcpSpec {
        let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/s500.toml")).unwrap();
        OcpSpec { n, ..OcpSpec::from_model(&model) }
    }

    /// Stage `j` of the guess is tagged with `j` so that moves are visible.
    fn tagged(n: usize) -> ReferenceSqp {
        let mut sqp = ReferenceSqp::new(spec_with_horizon(n));
        sqp.xbar = (0..=n).map(|j| [j as f64 * 0.01; NX]).collect();
        sqp.ubar = (0..n).map(|j| [20.0 + j as f64, 0.1 * j as f64, 0.0, 0.0]).collect();
        sqp.cold = false;
        sqp
    }

    #[test]
    fn shift_moves_the_guess_one_interval_and_simulates_the_tail() {
        for n in [1, 2, 5] {
            let mut sqp = tagged(n);
            let (xbar, ubar) = (sqp.xbar.clone(), sqp.ubar.clone());
            let wind: Vec<f64> = (0..=n).map(|j| 1.0 + j as f64).collect();
            sqp.shift(&wind);
            for j in 0..n.saturating_sub(1) {
                assert_eq!(sqp.ubar[j], ubar[j + 1], "n {n}: ubar_{j}");
            }
            assert_eq!(sqp.ubar[n - 1], ubar[n - 1], "n {n}: ubar_N-1 is kept");
            for j in 0..n {
                assert_eq!(sqp.xbar[j], xbar[j + 1], "n {n}: xbar_{j}");
            }
            let s = &sqp.spec;
            let tail = rk4_step(&xbar[n], &ubar[n - 1], wind[n - 1], &s.params, s.gravity, s.ts, s.substeps);
            assert_eq!(sqp.xbar[n], tail, "n {n}: xbar_N = F(xbar_N-1, ubar_N-1, w_N-1)");
        }
    }

    #[test]
    fn cost_is_the_weighted_sum_of_squares_and_nan_on_wrong_lengths() {
        let spec = spec_with_horizon(2);
        let mut x = vec![[0.0; NX]; 3];
        let mut u = vec![spec.u_hover(); 2];
        x[1][0] = 1.0; // Q[0] = 5
        x[2][6] = 0.5; // P[6] = 12
        u[0][0] += 2.0; // R[0] = 0.1
        u[1][3] = -1.0; // R[3] = 1
        let want = 5.0 + 12.0 * 0.25 + 0.1 * 4.0 + 1.0;
        assert!((spec.cost(&x, &u, &[0.0; NX]) - want).abs() < 1e-12);
        assert!(spec.cost(&x[..2], &u, &[0.0; NX]).is_nan());
    }
}
