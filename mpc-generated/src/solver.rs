//! The SQP-RTI solver over the generated model: workspace, condensing, iterations.
//!
//! All memory is one zeroed heap block made by [`Solver::new`]; no step allocates. Every input
//! is checked before it touches the workspace, so a bad call leaves the solver as it was and
//! reports a [`Status`] instead of panicking.

use crate::generated::{
    BODY_RATE_MAX, BOUNDED_STATES, P_DIAG, Q_DIAG, R_DIAG, STATE_LOWER, STATE_UPPER, THRUST_OVER_WEIGHT, dynamics,
    dynamics_jac, jac_u_mul_vec, jac_u_t_mul, jac_u_t_mul_vec, jac_x_mul, jac_x_mul_vec, jac_x_t_mul, jac_x_t_mul_vec,
};
use crate::qp::{DenseQp, QpStatus};
use crate::{N, NB, NC, NU, NV, NX, Params};

/// Outcome of a solver call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// `solve`: the step fell below the tolerance. `rti_step`/`feedback`: the QP was solved.
    Converged,
    /// `solve` ran out of SQP iterations, or the QP hit its iteration cap (its best point is
    /// applied).
    MaxIterations,
    /// The QP has no feasible point (e.g. a tilt bound that the rate bounds cannot reach).
    Infeasible,
    /// An input (x0, wind, reference, bounds or parameters) is NaN or infinite where it may not
    /// be, or the iterate left the finite numbers; nothing was changed.
    NonFiniteInput,
    /// The condensed Hessian is not positive definite (cannot happen with R > 0 unless the
    /// linearization is non-finite).
    NotConvex,
}

impl Status {
    /// Whether the returned input may be applied.
    pub fn is_usable(self) -> bool {
        matches!(self, Status::Converged | Status::MaxIterations)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::Infeasible => "infeasible",
            Status::NonFiniteInput => "non_finite_input",
            Status::NotConvex => "not_convex",
        }
    }
}

/// What one solver call did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    pub status: Status,
    /// SQP iterations (1 for an RTI step).
    pub sqp_iterations: usize,
    /// Active-set iterations of the QP, summed over the SQP iterations.
    pub qp_iterations: usize,
    /// Constraints in the QP's working set after the call (0 when the step failed early).
    pub active_constraints: usize,
    /// OCP cost of the new iterate.
    pub cost: f64,
    /// Infinity norm of the last step (du, dx).
    pub step_norm: f64,
}

/// Run-time bounds. Only the states of `BOUNDED_STATES` can be bounded (the structure is fixed at
/// build time); an infinite entry switches a bound off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub u_lower: [f64; NU],
    pub u_upper: [f64; NU],
    /// Bounds on `x[BOUNDED_STATES[b]]`, stages 1..N.
    pub x_lower: [f64; NB],
    pub x_upper: [f64; NB],
}

impl Bounds {
    /// The model file's bounds for a vehicle of `params.mass` (thrust bounds scale with weight).
    pub fn from_model(params: &Params) -> Bounds {
        let weight = params.u_hover()[0];
        let mut u_lower = [0.0; NU];
        let mut u_upper = [0.0; NU];
        u_lower[0] = THRUST_OVER_WEIGHT[0] * weight;
        u_upper[0] = THRUST_OVER_WEIGHT[1] * weight;
        for i in 0..3 {
            u_lower[i + 1] = -BODY_RATE_MAX[i];
            u_upper[i + 1] = BODY_RATE_MAX[i];
        }
        Bounds {
            u_lower,
            u_upper,
            x_lower: BOUNDED_STATES.map(|s| STATE_LOWER[s]),
            x_upper: BOUNDED_STATES.map(|s| STATE_UPPER[s]),
        }
    }

    fn is_valid(&self) -> bool {
        let pair_ok = |lo: f64, hi: f64| !lo.is_nan() && !hi.is_nan() && lo <= hi;
        (0..NU).all(|i| pair_ok(self.u_lower[i], self.u_upper[i]))
            && (0..NB).all(|b| pair_ok(self.x_lower[b], self.x_upper[b]))
    }
}

/// Options of the full SQP ([`Solver::solve`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpOptions {
    /// Stop when the step's infinity norm (du and dx) is below this.
    pub tolerance: f64,
    pub max_iterations: usize,
    /// Active-set iterations per QP.
    pub max_qp_iterations: usize,
}

impl Default for SqpOptions {
    fn default() -> Self {
        SqpOptions { tolerance: 1e-10, max_iterations: 50, max_qp_iterations: 200 }
    }
}

/// A view of the condensed QP `min 1/2 z' H z + g' z, lb <= z <= ub, lc <= C z <= uc` in QP
/// order (`z` holds `du` with the stages reversed, see [`qp_index`]), with `H = L L'`.
#[derive(Debug, Clone, Copy)]
pub struct CondensedQp<'a> {
    /// Lower Cholesky factor of `H` (zero above the diagonal).
    pub l: &'a [[f64; NV]; NV],
    pub c: &'a [[f64; NV]; NC],
    pub g: &'a [f64; NV],
    pub lb: &'a [f64; NV],
    pub ub: &'a [f64; NV],
    pub lc: &'a [f64; NC],
    pub uc: &'a [f64; NC],
}

impl CondensedQp<'_> {
    /// `H = L L'` (allocates; for tests and benchmarks, not the control step).
    pub fn hessian(&self) -> Box<[[f64; NV]; NV]> {
        let mut h: Box<[[f64; NV]; NV]> = bytemuck::zeroed_box();
        for i in 0..NV {
            for j in 0..=i {
                let v: f64 = (0..=j).map(|k| self.l[i][k] * self.l[j][k]).sum();
                h[i][j] = v;
                h[j][i] = v;
            }
        }
        h
    }
}

/// Position of `du_stage[r]` among the QP's variables: stages in reverse order, so that the
/// Riccati recursion, which eliminates the last stage first, yields a lower-triangular factor.
pub fn qp_index(stage: usize, r: usize) -> usize {
    (N - 1 - stage) * NU + r
}

/// Cholesky factor of a small symmetric positive definite matrix (lower triangle read).
fn cholesky_small<const K: usize>(m: &[[f64; K]; K]) -> Option<[[f64; K]; K]> {
    let mut l = [[0.0; K]; K];
    for j in 0..K {
        let d = m[j][j] - (0..j).map(|q| l[j][q] * l[j][q]).sum::<f64>();
        if !(d.is_finite() && d > 0.0) {
            return None;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..K {
            l[i][j] = (m[i][j] - (0..j).map(|q| l[i][q] * l[j][q]).sum::<f64>()) / l[j][j];
        }
    }
    Some(l)
}

/// Everything a step touches, sized at compile time.
#[derive(bytemuck::Zeroable)]
struct Workspace {
    /// Guess (then iterate) of the states `x_0..x_N` and inputs `u_0..u_{N-1}`.
    xbar: [[f64; NX]; N + 1],
    ubar: [[f64; NU]; N],
    wind: [f64; N + 1],
    xref: [f64; NX],
    /// Linearization of each interval.
    a: [[[f64; NX]; NX]; N],
    b: [[[f64; NU]; NX]; N],
    defect: [[f64; NX]; N],
    /// `sens[s][i] = d x_{s+1} / d u_i` for `i <= s`.
    sens: [[[[f64; NU]; NX]; N]; N],
    /// State deviation with `du = 0` (free response), then the full step `dx`.
    dx: [[f64; NX]; N + 1],
    /// Lower Cholesky factor of the condensed Hessian, QP order (zero above the diagonal).
    l: [[f64; NV]; NV],
    c: [[f64; NV]; NC],
    grad: [f64; NV],
    lb: [f64; NV],
    ub: [f64; NV],
    lc: [f64; NC],
    uc: [f64; NC],
    initialized: bool,
    shift_pending: bool,
    prepared: bool,
}

/// The generated SQP-RTI solver. Create once; every later call is allocation-free.
pub struct Solver {
    ws: Box<Workspace>,
    qp: Box<DenseQp<NV, NC>>,
    params: Params,
    bounds: Bounds,
    max_qp_iterations: usize,
}

impl Default for Solver {
    fn default() -> Self {
        Solver::new(Params::default())
    }
}

impl Solver {
    /// A solver for `params` with the model file's bounds.
    pub fn new(params: Params) -> Solver {
        Solver {
            ws: bytemuck::zeroed_box(),
            qp: DenseQp::new_boxed(),
            params,
            bounds: Bounds::from_model(&params),
            max_qp_iterations: SqpOptions::default().max_qp_iterations,
        }
    }

    /// Bytes the solver holds (workspace and QP), all allocated by [`Solver::new`].
    pub const fn memory_bytes() -> usize {
        std::mem::size_of::<Workspace>() + std::mem::size_of::<DenseQp<NV, NC>>() + std::mem::size_of::<Solver>()
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn bounds(&self) -> &Bounds {
        &self.bounds
    }

    /// Changes the physical parameters (the next step re-linearizes with them). Bounds stay as
    /// they are; call [`Solver::set_bounds`] with `Bounds::from_model(&params)` to rescale the
    /// thrust bounds with the new weight.
    pub fn set_params(&mut self, params: Params) -> Result<(), Status> {
        if !params.is_valid() {
            return Err(Status::NonFiniteInput);
        }
        self.params = params;
        self.ws.prepared = false;
        Ok(())
    }

    pub fn set_bounds(&mut self, bounds: Bounds) -> Result<(), Status> {
        if !bounds.is_valid() {
            return Err(Status::NonFiniteInput);
        }
        self.bounds = bounds;
        Ok(())
    }

    /// Active-set iterations allowed per QP (RTI steps; `solve` takes its own from options).
    pub fn set_max_qp_iterations(&mut self, n: usize) {
        self.max_qp_iterations = n.max(1);
    }

    /// Forgets the trajectory: the next step starts cold (`xbar_j = x0`, `ubar_j = u_hover`).
    pub fn reset(&mut self) {
        self.ws.initialized = false;
        self.ws.shift_pending = false;
        self.ws.prepared = false;
        self.qp.cold_start();
    }

    /// The first input of the current iterate.
    pub fn u0(&self) -> [f64; NU] {
        self.ws.ubar[0]
    }

    /// Predicted states `x_0..x_N` of the current iterate.
    pub fn states(&self) -> &[[f64; NX]; N + 1] {
        &self.ws.xbar
    }

    /// Inputs `u_0..u_{N-1}` of the current iterate.
    pub fn inputs(&self) -> &[[f64; NU]; N] {
        &self.ws.ubar
    }

    /// The condensed QP of the last feedback (matrices of the last prepare), for benchmarks and
    /// tests that hold the dense QP solver against others.
    pub fn condensed_qp(&self) -> CondensedQp<'_> {
        let ws = &*self.ws;
        CondensedQp { l: &ws.l, c: &ws.c, g: &ws.grad, lb: &ws.lb, ub: &ws.ub, lc: &ws.lc, uc: &ws.uc }
    }

    /// Cold start around `x0`.
    fn initialize(&mut self, x0: &[f64; NX]) {
        let hover = self.params.u_hover();
        self.ws.xbar = [*x0; N + 1];
        self.ws.ubar = [hover; N];
        self.ws.initialized = true;
        self.ws.shift_pending = false;
        self.ws.prepared = false;
        self.qp.cold_start();
    }

    /// One real-time iteration: [`Solver::prepare`] then [`Solver::feedback`].
    pub fn rti_step(&mut self, x0: &[f64; NX], wind: &[f64; N + 1], xref: &[f64; NX]) -> StepReport {
        if !all_finite(x0) {
            return StepReport::failed(Status::NonFiniteInput);
        }
        if !self.ws.initialized {
            self.initialize(x0);
        }
        if let Err(status) = self.prepare(wind, xref) {
            return StepReport::failed(status);
        }
        self.feedback(x0)
    }

    /// RTI preparation: shift the previous iterate by one interval, linearize along it with the
    /// new wind preview, condense `H` and `C` and factor `H`. Needs no state estimate. Before the
    /// first step (no iterate yet) the guess is `xref` held over the horizon.
    pub fn prepare(&mut self, wind: &[f64; N + 1], xref: &[f64; NX]) -> Result<(), Status> {
        if !all_finite(wind) || !all_finite(xref) {
            return Err(Status::NonFiniteInput);
        }
        if !self.ws.initialized {
            self.initialize(xref);
        }
        self.ws.wind = *wind;
        self.ws.xref = *xref;
        if self.ws.shift_pending {
            self.shift();
        }
        self.linearize();
        if !self.linearization_is_finite() {
            self.reset();
            return Err(Status::NonFiniteInput);
        }
        if !self.condense_matrices() {
            self.ws.prepared = false;
            return Err(Status::NotConvex);
        }
        let ws = &*self.ws;
        if let Err(status) = self.qp.set_cholesky(&ws.l, &ws.c) {
            self.ws.prepared = false;
            return Err(qp_status(status));
        }
        self.ws.prepared = true;
        Ok(())
    }

    /// RTI feedback: with the new state estimate `x0`, condense the vectors, solve the QP and
    /// take the full step. Needs a `prepare` since the last feedback.
    pub fn feedback(&mut self, x0: &[f64; NX]) -> StepReport {
        if !all_finite(x0) {
            return StepReport::failed(Status::NonFiniteInput);
        }
        if !self.ws.prepared {
            let (wind, xref) = (self.ws.wind, self.ws.xref);
            if let Err(status) = self.prepare(&wind, &xref) {
                return StepReport::failed(status);
            }
        }
        let report = self.sqp_iteration(x0, self.max_qp_iterations);
        self.ws.prepared = false;
        self.ws.shift_pending = report.status.is_usable();
        report
    }

    /// Full SQP from a cold start to `options.tolerance` (reference quality, not real-time).
    pub fn solve(&mut self, x0: &[f64; NX], wind: &[f64; N + 1], xref: &[f64; NX], options: &SqpOptions) -> StepReport {
        if !all_finite(x0) || !all_finite(wind) || !all_finite(xref) {
            return StepReport::failed(Status::NonFiniteInput);
        }
        self.initialize(x0);
        let mut total = StepReport::failed(Status::MaxIterations);
        total.sqp_iterations = 0;
        for _ in 0..options.max_iterations.max(1) {
            if let Err(status) = self.prepare(wind, xref) {
                total.status = status;
                return total;
            }
            let r = self.sqp_iteration(x0, options.max_qp_iterations);
            total.sqp_iterations += 1;
            total.qp_iterations += r.qp_iterations;
            total.cost = r.cost;
            total.step_norm = r.step_norm;
            if !r.status.is_usable() {
                total.status = r.status;
                return total;
            }
            if r.step_norm < options.tolerance && r.status == Status::Converged {
                total.status = Status::Converged;
                break;
            }
        }
        self.ws.prepared = false;
        self.ws.shift_pending = total.status.is_usable();
        total
    }

    /// Shifts the iterate one interval ahead; the new last state is simulated with the last
    /// input held and the new preview's wind of that interval.
    fn shift(&mut self) {
        let ws = &mut *self.ws;
        ws.ubar.copy_within(1.., 0);
        ws.xbar.copy_within(1.., 0);
        ws.xbar[N] = dynamics(&ws.xbar[N - 1], &ws.ubar[N - 1], ws.wind[N - 1], &self.params);
        ws.shift_pending = false;
    }

    fn linearize(&mut self) {
        let ws = &mut *self.ws;
        for j in 0..N {
            let next = dynamics_jac(&ws.xbar[j], &ws.ubar[j], ws.wind[j], &self.params, &mut ws.a[j], &mut ws.b[j]);
            for i in 0..NX {
                ws.defect[j][i] = next[i] - ws.xbar[j + 1][i];
            }
        }
    }

    fn linearization_is_finite(&self) -> bool {
        let ws = &*self.ws;
        ws.defect.iter().all(|d| all_finite(d))
            && ws.a.iter().all(|a| a.iter().all(|r| all_finite(r)))
            && ws.b.iter().all(|b| b.iter().all(|r| all_finite(r)))
    }

    /// `sens`, the Cholesky factor of the condensed Hessian (by the backward Riccati recursion,
    /// see [`Solver::factor_hessian`]) and the rows `C` of the bounded states. Returns `false`
    /// when a Riccati pivot is not positive definite.
    fn condense_matrices(&mut self) -> bool {
        let ws = &mut *self.ws;
        // Sensitivities: d x_{i+1} / d u_i = B_i, then d x_{s+1} / d u_i = A_s d x_s / d u_i.
        for i in 0..N {
            ws.sens[i][i] = ws.b[i];
            for s in i + 1..N {
                let (done, rest) = ws.sens.split_at_mut(s);
                jac_x_mul::<NU>(&ws.a[s], &done[s - 1][i], &mut rest[0][i]);
            }
        }
        // Rows of the bounded states: stage s = 1..N, row (s-1) NB + b, entries G_si[state][:].
        for s in 1..=N {
            for (bi, &state) in BOUNDED_STATES.iter().enumerate() {
                let row = &mut ws.c[(s - 1) * NB + bi];
                row.fill(0.0);
                for i in 0..s {
                    for r in 0..NU {
                        row[qp_index(i, r)] = ws.sens[s - 1][i][state][r];
                    }
                }
            }
        }
        self.factor_hessian()
    }

    /// The lower Cholesky factor `L` of the condensed Hessian in QP order (stages reversed, see
    /// [`qp_index`]), without forming the Hessian: eliminating `du_{N-1}` first is one step of
    /// the backward Riccati recursion. With `P_N = P` and, for `k = N-1 .. 0`,
    ///
    /// ```text
    /// M_k = R + B_k' P_{k+1} B_k = D_k D_k'        (diagonal block of L: D_k)
    /// S_k = B_k' P_{k+1} A_k,   K_k = D_k^-1 S_k
    /// L[du_i, du_k] = (K_k G_ki)'   for i < k      (G_ki = d x_k / d u_i)
    /// P_k = Q + A_k' P_{k+1} A_k - K_k' K_k
    /// ```
    ///
    /// O(N nx^3 + N^2 nx nu^2) instead of forming `H` (O(N^2 nx^2 nu)) and factoring it
    /// (O(N^3 nu^3)).
    fn factor_hessian(&mut self) -> bool {
        let ws = &mut *self.ws;
        let mut p = [[0.0; NX]; NX];
        for i in 0..NX {
            p[i][i] = P_DIAG[i];
        }
        for k in (0..N).rev() {
            let (a, b) = (&ws.a[k], &ws.b[k]);
            let mut bt_p = [[0.0; NX]; NU];
            jac_u_t_mul::<NX>(b, &p, &mut bt_p);
            let mut m = [[0.0; NU]; NU];
            for r in 0..NU {
                for c in 0..=r {
                    let v: f64 = (0..NX).map(|j| bt_p[r][j] * b[j][c]).sum();
                    m[r][c] = v + if r == c { R_DIAG[r] } else { 0.0 };
                }
            }
            let Some(d) = cholesky_small(&m) else { return false };
            for r in 0..NU {
                for c in 0..=r {
                    ws.l[qp_index(k, r)][qp_index(k, c)] = d[r][c];
                }
            }
            if k == 0 {
                break;
            }
            // S' = A' (B' P)' = A' P B, then K = D^-1 S by forward substitution.
            let pb: [[f64; NU]; NX] = std::array::from_fn(|i| std::array::from_fn(|r| bt_p[r][i]));
            let mut st = [[0.0; NU]; NX];
            jac_x_t_mul::<NU>(a, &pb, &mut st);
            let mut kt = [[0.0; NX]; NU];
            for r in 0..NU {
                for j in 0..NX {
                    let partial: f64 = (0..r).map(|q| d[r][q] * kt[q][j]).sum();
                    kt[r][j] = (st[j][r] - partial) / d[r][r];
                }
            }
            // Off-diagonal blocks: L[du_i rows][du_k columns] = (K_k G_ki)'.
            for i in 0..k {
                let g = &ws.sens[k - 1][i];
                for r in 0..NU {
                    for c in 0..NU {
                        let e: f64 = (0..NX).map(|j| kt[r][j] * g[j][c]).sum();
                        ws.l[qp_index(i, c)][qp_index(k, r)] = e;
                    }
                }
            }
            // P_k = Q + A' P A - K' K.
            let mut at_p = [[0.0; NX]; NX];
            jac_x_t_mul::<NX>(a, &p, &mut at_p);
            let pa: [[f64; NX]; NX] = std::array::from_fn(|i| std::array::from_fn(|j| at_p[j][i]));
            let mut at_p_a = [[0.0; NX]; NX];
            jac_x_t_mul::<NX>(a, &pa, &mut at_p_a);
            for i in 0..NX {
                for j in 0..=i {
                    let kk: f64 = (0..NU).map(|r| kt[r][i] * kt[r][j]).sum();
                    let v = at_p_a[i][j] - kk + if i == j { Q_DIAG[i] } else { 0.0 };
                    p[i][j] = v;
                    p[j][i] = v;
                }
            }
        }
        true
    }

    /// Vector condensing, QP, full step.
    fn sqp_iteration(&mut self, x0: &[f64; NX], max_qp_iterations: usize) -> StepReport {
        let hover = self.params.u_hover();
        let bounds = self.bounds;
        let ws = &mut *self.ws;
        // Free response: dx_0 = x0 - xbar_0, dx_{s+1} = A_s dx_s + d_s.
        for i in 0..NX {
            ws.dx[0][i] = x0[i] - ws.xbar[0][i];
        }
        for s in 0..N {
            let adx = jac_x_mul_vec(&ws.a[s], &ws.dx[s]);
            for i in 0..NX {
                ws.dx[s + 1][i] = adx[i] + ws.defect[s][i];
            }
        }
        // Gradient: l_N = P e_N, l_s = Q e_s + A_s' l_{s+1}, g_i = B_i' l_{i+1} + R (ubar_i - u_hover),
        // with e_s = xbar_s + dx_s - xref the predicted error of the free response.
        let mut l = [0.0; NX];
        for s in (1..=N).rev() {
            let carried = if s < N { jac_x_t_mul_vec(&ws.a[s], &l) } else { [0.0; NX] };
            let w = if s == N { &P_DIAG } else { &Q_DIAG };
            for i in 0..NX {
                l[i] = w[i] * (ws.xbar[s][i] + ws.dx[s][i] - ws.xref[i]) + carried[i];
            }
            let gi = jac_u_t_mul_vec(&ws.b[s - 1], &l);
            for r in 0..NU {
                ws.grad[qp_index(s - 1, r)] = gi[r] + R_DIAG[r] * (ws.ubar[s - 1][r] - hover[r]);
            }
        }
        for i in 0..N {
            for r in 0..NU {
                ws.lb[qp_index(i, r)] = bounds.u_lower[r] - ws.ubar[i][r];
                ws.ub[qp_index(i, r)] = bounds.u_upper[r] - ws.ubar[i][r];
            }
        }
        for s in 1..=N {
            for (bi, &state) in BOUNDED_STATES.iter().enumerate() {
                let free = ws.xbar[s][state] + ws.dx[s][state];
                ws.lc[(s - 1) * NB + bi] = bounds.x_lower[bi] - free;
                ws.uc[(s - 1) * NB + bi] = bounds.x_upper[bi] - free;
            }
        }
        let outcome = self.qp.solve(&ws.grad, &ws.lb, &ws.ub, &ws.lc, &ws.uc, max_qp_iterations);
        let status = match outcome.status {
            QpStatus::Optimal => Status::Converged,
            QpStatus::MaxIterations => Status::MaxIterations,
            other => return StepReport { qp_iterations: outcome.iterations, ..StepReport::failed(qp_status(other)) },
        };
        let du = self.qp.solution();
        // Full step along the linearized dynamics.
        let mut step_norm = 0.0f64;
        let mut dxs = ws.dx[0];
        for s in 0..N {
            let du_s: [f64; NU] = std::array::from_fn(|r| du[qp_index(s, r)]);
            for i in 0..NX {
                ws.xbar[s][i] += dxs[i];
                step_norm = step_norm.max(dxs[i].abs());
            }
            for r in 0..NU {
                ws.ubar[s][r] += du_s[r];
                step_norm = step_norm.max(du_s[r].abs());
            }
            let adx = jac_x_mul_vec(&ws.a[s], &dxs);
            let bdu = jac_u_mul_vec(&ws.b[s], &du_s);
            for i in 0..NX {
                dxs[i] = adx[i] + bdu[i] + ws.defect[s][i];
            }
        }
        for i in 0..NX {
            ws.xbar[N][i] += dxs[i];
            step_norm = step_norm.max(dxs[i].abs());
        }
        if !step_norm.is_finite() {
            self.reset();
            return StepReport::failed(Status::NonFiniteInput);
        }
        let cost = self.cost();
        StepReport { status, sqp_iterations: 1, qp_iterations: outcome.iterations, active_constraints: outcome.active_constraints, cost, step_norm }
    }

    /// OCP cost of the current iterate.
    pub fn cost(&self) -> f64 {
        let ws = &*self.ws;
        let hover = self.params.u_hover();
        let weighted = |x: &[f64; NX], w: &[f64; NX]| (0..NX).map(|i| w[i] * (x[i] - ws.xref[i]).powi(2)).sum::<f64>();
        let stages: f64 = (0..N)
            .map(|j| {
                weighted(&ws.xbar[j], &Q_DIAG)
                    + (0..NU).map(|r| R_DIAG[r] * (ws.ubar[j][r] - hover[r]).powi(2)).sum::<f64>()
            })
            .sum();
        stages + weighted(&ws.xbar[N], &P_DIAG)
    }
}

impl StepReport {
    fn failed(status: Status) -> StepReport {
        StepReport { status, sqp_iterations: 0, qp_iterations: 0, active_constraints: 0, cost: f64::NAN, step_norm: f64::NAN }
    }
}

fn qp_status(s: QpStatus) -> Status {
    match s {
        QpStatus::Optimal => Status::Converged,
        QpStatus::MaxIterations => Status::MaxIterations,
        QpStatus::Infeasible => Status::Infeasible,
        QpStatus::NotConvex => Status::NotConvex,
        QpStatus::NonFinite => Status::NonFiniteInput,
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Riccati-built factor against the Hessian condensed the plain way,
    /// `H_ik = sum_{s > max(i,k)} G_si' W_s G_sk + R delta_ik`.
    #[test]
    fn riccati_factor_reproduces_the_condensed_hessian() {
        let mut solver = Solver::default();
        let mut x0 = [0.0; NX];
        x0[0] = 1.0;
        x0[6] = 0.3;
        x0[8] = 0.5;
        let wind: [f64; N + 1] = std::array::from_fn(|j| 6.0 + (j as f64 * 0.3).sin());
        // Two steps, so the linearization is along a non-trivial shifted trajectory.
        solver.rti_step(&x0, &wind, &[0.0; NX]);
        solver.prepare(&wind, &[0.0; NX]).unwrap();
        let ws = &*solver.ws;
        let h = solver.condensed_qp().hessian();
        let mut worst = 0.0f64;
        let mut scale = 0.0f64;
        for i in 0..N {
            for k in 0..N {
                for r in 0..NU {
                    for c in 0..NU {
                        let mut v = if i == k && r == c { R_DIAG[r] } else { 0.0 };
                        for s in i.max(k) + 1..=N {
                            let w = if s == N { &P_DIAG } else { &Q_DIAG };
                            v += (0..NX).map(|j| ws.sens[s - 1][i][j][r] * w[j] * ws.sens[s - 1][k][j][c]).sum::<f64>();
                        }
                        worst = worst.max((h[qp_index(i, r)][qp_index(k, c)] - v).abs());
                        scale = scale.max(v.abs());
                    }
                }
            }
        }
        assert!(worst < 1e-10 * scale, "max |L L' - H| = {worst:e} (max |H| = {scale:e})");
    }

    #[test]
    fn qp_order_reverses_the_stages() {
        assert_eq!(qp_index(N - 1, 0), 0);
        assert_eq!(qp_index(0, NU - 1), NV - 1);
    }
}
