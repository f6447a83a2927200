//! The SQP-RTI solver over the generated model: its API, workspace and iterations. Condensing
//! is in [`crate::condense`], the QP in [`crate::qp`], the softened QP in [`crate::elastic`].
//!
//! All memory is allocated by [`Solver::new`]; no step allocates. Every input is checked before
//! it touches the workspace, and a call that fails leaves the solver as it was before it (the
//! iterate, the QP working sets and the pending shift) and reports a [`Status`] instead of
//! panicking. The one exception is a linearization that leaves the finite numbers, after which
//! the solver starts cold.

use crate::condense::{self, InputJacobians, QpBounds, Sensitivities, StateJacobians, Trajectory};
use crate::elastic::ElasticQp;
use crate::generated::{
    BODY_RATE_MAX, BOUNDED_STATES, P_DIAG, Q_DIAG, R_DIAG, SLACK_L1, SLACK_L2, STATE_LOWER, STATE_UPPER,
    THRUST_OVER_WEIGHT, dynamics, dynamics_jac,
};
use crate::held::{self, Held};
use crate::qp::{DenseQp, QpStatus, all_finite};
use crate::{N, NB, NC, NU, NV, NX, Params};
#[cfg(not(feature = "std"))]
use windmpc_model::float::Float;

/// Whether the model has state bounds (QP rows): only then can the hard QP be infeasible and
/// the elastic QP is needed. `!=` rather than `>`, which reads as always false when NC = 0.
const HAS_STATE_BOUNDS: bool = NC != 0;

/// Outcome of a solver call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// `solve`: the step fell below the tolerance. `rti_step`/`feedback`: the QP was solved (the
    /// hard one, or the elastic one when the state bounds could not hold; see
    /// [`StepReport::bound_slack`]).
    Converged,
    /// `solve` ran out of SQP iterations; its last iterate is applied.
    MaxIterations,
    /// The QP hit its iteration cap ([`Solver::set_max_qp_iterations`]); nothing was applied.
    QpMaxIterations,
    /// The QP has no feasible point. With soft state bounds this needs infeasible input bounds,
    /// which [`Solver::set_bounds`] rejects, so it is not expected; nothing was applied.
    Infeasible,
    /// An input (x0, wind, reference, bounds or parameters) is NaN or infinite where it may not
    /// be, or the iterate left the finite numbers.
    NonFiniteInput,
    /// SolverBounds with a lower side above the upper side (e.g. `T_min > T_max`); rejected.
    InvalidBounds,
    /// The condensed Hessian is not positive definite (cannot happen with R > 0 unless the
    /// linearization is non-finite).
    NotConvex,
}

impl Status {
    /// Whether the returned input may be applied.
    pub fn is_usable(self) -> bool {
        matches!(self, Status::Converged | Status::MaxIterations)
    }

    /// The status's name in logs and JSON (`converged`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::QpMaxIterations => "qp_max_iterations",
            Status::Infeasible => "infeasible",
            Status::NonFiniteInput => "non_finite_input",
            Status::InvalidBounds => "invalid_bounds",
            Status::NotConvex => "not_convex",
        }
    }
}

/// What one solver call did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// How the call ended.
    pub status: Status,
    /// SQP iterations (1 for an RTI step).
    pub sqp_iterations: usize,
    /// Active-set iterations (working-set changes) of the QPs, summed over the SQP iterations.
    pub qp_iterations: usize,
    /// Constraints in the working set of the QP that gave the step, after it (0 when the step
    /// failed before a QP was solved).
    pub active_constraints: usize,
    /// The largest relaxation of a state bound in the last QP (units of the state): 0 when the
    /// hard QP was feasible, positive when the elastic QP gave the step.
    pub bound_slack: f64,
    /// OCP cost of the new iterate, soft-bound penalties included.
    pub cost: f64,
    /// Infinity norm of the last step (du, dx).
    pub step_norm: f64,
}

/// Run-time bounds. Only the states of `BOUNDED_STATES` can be bounded (the structure is fixed at
/// build time); an infinite entry switches a bound off. Input bounds are hard; state bounds are
/// soft (exact penalty, see `elastic.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverBounds {
    /// Lower input bounds `[T, wx, wy, wz]`.
    pub u_lower: [f64; NU],
    /// Upper input bounds.
    pub u_upper: [f64; NU],
    /// SolverBounds on `x[BOUNDED_STATES[b]]`, stages 1..N.
    pub x_lower: [f64; NB],
    /// Upper bounds of the bounded states.
    pub x_upper: [f64; NB],
}

impl SolverBounds {
    /// The model file's bounds for a vehicle of `params.mass` (thrust bounds scale with weight).
    pub fn from_model(params: &Params) -> SolverBounds {
        let weight = crate::u_hover(params)[0];
        let mut u_lower = [0.0; NU];
        let mut u_upper = [0.0; NU];
        u_lower[0] = THRUST_OVER_WEIGHT[0] * weight;
        u_upper[0] = THRUST_OVER_WEIGHT[1] * weight;
        for i in 0..3 {
            u_lower[i + 1] = -BODY_RATE_MAX[i];
            u_upper[i + 1] = BODY_RATE_MAX[i];
        }
        SolverBounds {
            u_lower,
            u_upper,
            x_lower: BOUNDED_STATES.map(|s| STATE_LOWER[s]),
            x_upper: BOUNDED_STATES.map(|s| STATE_UPPER[s]),
        }
    }

    /// `NonFiniteInput` for a NaN; `InvalidBounds` for a lower side above its upper side or a
    /// side that can never hold (`lower = +inf`, `upper = -inf`). Infinite sides are absent.
    fn check(&self) -> Result<(), Status> {
        let pairs = || self.u_lower.iter().zip(&self.u_upper).chain(self.x_lower.iter().zip(&self.x_upper));
        if pairs().any(|(lo, hi)| lo.is_nan() || hi.is_nan()) {
            return Err(Status::NonFiniteInput);
        }
        if pairs().any(|(&lo, &hi)| lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY) {
            return Err(Status::InvalidBounds);
        }
        Ok(())
    }
}

/// Options of the full SQP ([`Solver::solve`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpOptions {
    /// Stop when the step's infinity norm (du and dx) is below this.
    pub tolerance: f64,
    /// SQP iterations at most.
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
/// order (`z` holds `du` with the stages reversed, see [`crate::qp_index`]), with `H = L L'`.
#[derive(Debug, Clone, Copy)]
pub struct CondensedQp<'a> {
    /// `L^T`, the Cholesky factor of `H = L L'` transposed (upper triangular: `lt[j][i] =
    /// L_ij`; zero below the diagonal), the layout of `DenseQp::set_cholesky_transposed`.
    pub lt: &'a [[f64; NV]; NV],
    /// The general constraints' rows.
    pub c: &'a [[f64; NV]; NC],
    /// The gradient.
    pub g: &'a [f64; NV],
    /// Lower variable bounds.
    pub lb: &'a [f64; NV],
    /// Upper variable bounds.
    pub ub: &'a [f64; NV],
    /// Lower constraint bounds.
    pub lc: &'a [f64; NC],
    /// Upper constraint bounds.
    pub uc: &'a [f64; NC],
}

impl CondensedQp<'_> {
    /// `H = L L'` (allocates; for tests and benchmarks, not the control step).
    #[cfg(feature = "std")]
    pub fn hessian(&self) -> Box<[[f64; NV]; NV]> {
        let mut h: Box<[[f64; NV]; NV]> = bytemuck::zeroed_box();
        for i in 0..NV {
            for j in 0..=i {
                let v: f64 = (0..=j).map(|k| self.lt[k][i] * self.lt[k][j]).sum();
                h[i][j] = v;
                h[j][i] = v;
            }
        }
        h
    }
}

/// The part of the solver's state a failed call must leave as it was.
#[derive(Clone, Copy, bytemuck::Zeroable)]
struct Iterate {
    /// Guess (then iterate) of the states `x_0..x_N` and inputs `u_0..u_{N-1}`.
    xbar: [[f64; NX]; N + 1],
    ubar: [[f64; NU]; N],
    initialized: bool,
    /// The next prepare shifts the iterate one interval ahead (set by a successful step).
    shift_pending: bool,
}

/// Everything a step touches, sized at compile time.
#[derive(bytemuck::Zeroable)]
struct Workspace {
    iterate: Iterate,
    /// The iterate before the last prepare: what a failed feedback goes back to.
    checkpoint: Iterate,
    wind: [f64; N + 1],
    xref: [f64; NX],
    /// Linearization of each interval.
    a: StateJacobians,
    b: InputJacobians,
    defect: [[f64; NX]; N],
    sens: Sensitivities,
    /// State deviation with `du = 0` (free response).
    dx: [[f64; NX]; N + 1],
    /// `L^T`: the Cholesky factor of the condensed Hessian, QP order, transposed (see
    /// `condense::riccati_factor`; zero below the diagonal).
    lt: [[f64; NV]; NV],
    c: [[f64; NV]; NC],
    grad: [f64; NV],
    lb: [f64; NV],
    ub: [f64; NV],
    lc: [f64; NC],
    uc: [f64; NC],
    prepared: bool,
}

impl Workspace {
    /// The condensed QP this workspace holds (the hard QP the feedback solves first, and the
    /// elastic QP's data when that one is infeasible).
    fn condensed_qp(&self) -> CondensedQp<'_> {
        CondensedQp { lt: &self.lt, c: &self.c, g: &self.grad, lb: &self.lb, ub: &self.ub, lc: &self.lc, uc: &self.uc }
    }
}

/// Where the softened QP is held: boxed with `std`, when the model has state bounds; without
/// `std` inline, in an array of one (of none without state bounds), so that [`Solver::new_in`]
/// can zero it in place like the rest.
#[cfg(feature = "std")]
type ElasticSlot = Option<Held<ElasticQp>>;
#[cfg(not(feature = "std"))]
type ElasticSlot = [Held<ElasticQp>; HAS_STATE_BOUNDS as usize];

/// The softened QP of `slot`, if the model has one.
fn elastic_qp(slot: &mut ElasticSlot) -> Option<&mut ElasticQp> {
    #[cfg(feature = "std")]
    {
        slot.as_deref_mut()
    }
    #[cfg(not(feature = "std"))]
    {
        slot.first_mut().map(|e| &mut **e)
    }
}

/// The generated SQP-RTI solver. Create once; every later call is allocation-free.
///
/// With `std` (the default) its workspace and QPs are on the heap; without it they are inside
/// the `Solver` value ([`Solver::memory_bytes`] in all), which then belongs in a `static`.
pub struct Solver {
    ws: Held<Workspace>,
    qp: Held<DenseQp<NV, NC>>,
    /// The softened QP, when the model has state bounds.
    elastic: ElasticSlot,
    params: Params,
    bounds: SolverBounds,
    max_qp_iterations: usize,
}

impl Default for Solver {
    fn default() -> Self {
        Solver::new(crate::DEFAULT_PARAMS)
    }
}

impl Solver {
    /// A solver for `params` with the model file's bounds.
    pub fn new(params: Params) -> Solver {
        Solver {
            ws: held::zeroed(),
            qp: held::zeroed(),
            #[cfg(feature = "std")]
            elastic: HAS_STATE_BOUNDS.then(ElasticQp::new_held),
            #[cfg(not(feature = "std"))]
            elastic: core::array::from_fn(|_| ElasticQp::new_held()),
            params,
            bounds: SolverBounds::from_model(&params),
            max_qp_iterations: SqpOptions::default().max_qp_iterations,
        }
    }

    /// Without `std`: a solver for `params` built in `slot` (a `static`, say) where it lies.
    /// [`Solver::new`] returns the same solver by value, and the compiler builds such a value on
    /// the stack before it moves it, which a flight controller's stack cannot hold
    /// ([`Solver::memory_bytes`]); this never puts it there. An earlier solver in `slot` is
    /// overwritten (it owns no other memory).
    #[cfg(not(feature = "std"))]
    pub fn new_in(slot: &mut core::mem::MaybeUninit<Solver>, params: Params) -> &mut Solver {
        let p = slot.as_mut_ptr();
        // SAFETY: `p` is valid for writes of one `Solver`; every field is written before the
        // reference is made: the held parts zeroed in place (all-zero is a valid workspace, QP
        // and elastic QP, as `held::zeroed` relies on), then the elastic QP's constants, then
        // the small fields by value.
        unsafe {
            held::zero_in_place(&raw mut (*p).ws);
            held::zero_in_place(&raw mut (*p).qp);
            held::zero_in_place(&raw mut (*p).elastic);
            for e in (*p).elastic.iter_mut() {
                e.write_constants();
            }
            (&raw mut (*p).params).write(params);
            (&raw mut (*p).bounds).write(SolverBounds::from_model(&params));
            (&raw mut (*p).max_qp_iterations).write(SqpOptions::default().max_qp_iterations);
            slot.assume_init_mut()
        }
    }

    /// Bytes the solver holds (workspace and QPs), all allocated by [`Solver::new`].
    #[cfg(feature = "std")]
    pub const fn memory_bytes() -> usize {
        let elastic = if HAS_STATE_BOUNDS { core::mem::size_of::<ElasticQp>() } else { 0 };
        core::mem::size_of::<Workspace>()
            + core::mem::size_of::<DenseQp<NV, NC>>()
            + elastic
            + core::mem::size_of::<Solver>()
    }

    /// Bytes the solver holds: without `std`, all of it is the `Solver` value.
    #[cfg(not(feature = "std"))]
    pub const fn memory_bytes() -> usize {
        core::mem::size_of::<Solver>()
    }

    /// The run-time parameters in use.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The bounds in use.
    pub fn bounds(&self) -> &SolverBounds {
        &self.bounds
    }

    /// Changes the physical parameters (the next step re-linearizes with them). SolverBounds stay as
    /// they are; call [`Solver::set_bounds`] with `SolverBounds::from_model(&params)` to rescale the
    /// thrust bounds with the new weight. `Err(NonFiniteInput)` (nothing changed) for a mass
    /// that is not positive and finite, or a negative or non-finite drag area or air density.
    pub fn set_params(&mut self, params: Params) -> Result<(), Status> {
        if !params.is_valid() {
            return Err(Status::NonFiniteInput);
        }
        self.params = params;
        self.ws.prepared = false;
        Ok(())
    }

    /// Changes the bounds from the next feedback on. `Err` (nothing changed): `NonFiniteInput`
    /// for a NaN, `InvalidBounds` for a lower side above its upper side (or a side that can
    /// never hold, `lower = +inf`).
    pub fn set_bounds(&mut self, bounds: SolverBounds) -> Result<(), Status> {
        bounds.check()?;
        self.bounds = bounds;
        Ok(())
    }

    /// Active-set iterations allowed per QP (RTI steps; `solve` takes its own from options).
    /// The elastic QP, when needed, is allowed `NC` more (it first fixes its slacks at zero).
    pub fn set_max_qp_iterations(&mut self, n: usize) {
        self.max_qp_iterations = n.max(1);
    }

    /// Forgets the trajectory: the next step starts cold (`xbar_j = x0`, `ubar_j = u_hover`).
    pub fn reset(&mut self) {
        self.ws.iterate.initialized = false;
        self.ws.iterate.shift_pending = false;
        self.ws.prepared = false;
        self.qp.cold_start();
        if let Some(elastic) = elastic_qp(&mut self.elastic) {
            elastic.cold_start();
        }
    }

    /// The first input of the current iterate.
    pub fn u0(&self) -> [f64; NU] {
        self.ws.iterate.ubar[0]
    }

    /// Predicted states `x_0..x_N` of the current iterate.
    pub fn states(&self) -> &[[f64; NX]; N + 1] {
        &self.ws.iterate.xbar
    }

    /// Inputs `u_0..u_{N-1}` of the current iterate.
    pub fn inputs(&self) -> &[[f64; NU]; N] {
        &self.ws.iterate.ubar
    }

    /// The wind preview of the last preparation (the last finite one given): what the next
    /// feedback flies.
    pub fn wind(&self) -> &[f64; N + 1] {
        &self.ws.wind
    }

    /// Constraints in the hard QP's working set (what the next step warm-starts from).
    pub fn active_constraints(&self) -> usize {
        self.qp.active_constraints()
    }

    /// The condensed QP of the last feedback (matrices of the last prepare), for benchmarks and
    /// tests that hold the dense QP solver against others.
    pub fn condensed_qp(&self) -> CondensedQp<'_> {
        self.ws.condensed_qp()
    }

    /// Cold start around `x0`.
    fn initialize(&mut self, x0: &[f64; NX]) {
        let hover = crate::u_hover(&self.params);
        let it = &mut self.ws.iterate;
        it.xbar = [*x0; N + 1];
        it.ubar = [hover; N];
        it.initialized = true;
        it.shift_pending = false;
        self.ws.prepared = false;
        self.qp.cold_start();
        if let Some(elastic) = elastic_qp(&mut self.elastic) {
            elastic.cold_start();
        }
    }

    /// One real-time iteration: [`Solver::prepare`] then [`Solver::feedback`]. Before the first
    /// step (no iterate yet) the guess is `x0` held over the horizon.
    pub fn rti_step(&mut self, x0: &[f64; NX], wind: &[f64; N + 1], xref: &[f64; NX]) -> StepReport {
        if !all_finite(x0) || !all_finite(wind) || !all_finite(xref) {
            return StepReport::failed(Status::NonFiniteInput);
        }
        let before = self.ws.iterate;
        if !self.ws.iterate.initialized {
            self.initialize(x0);
        }
        if let Err(status) = self.prepare_from(before, wind, xref) {
            return StepReport::failed(status);
        }
        self.feedback(x0)
    }

    /// RTI preparation: shift the previous iterate by one interval, linearize along it with the
    /// new wind preview, condense `H` and `C` and factor `H`. Needs no state estimate. Before the
    /// first step (no iterate yet, the guess is built from the first state) it only records the
    /// preview and the reference, and the first `feedback` prepares, so that `prepare` +
    /// `feedback` is `rti_step` from the first step on. On `Err` the iterate is as before the
    /// call (unless the linearization left the finite numbers: `NonFiniteInput`, and the solver
    /// starts cold).
    pub fn prepare(&mut self, wind: &[f64; N + 1], xref: &[f64; NX]) -> Result<(), Status> {
        if !all_finite(wind) || !all_finite(xref) {
            return Err(Status::NonFiniteInput);
        }
        if !self.ws.iterate.initialized {
            self.ws.wind = *wind;
            self.ws.xref = *xref;
            self.ws.prepared = false;
            return Ok(());
        }
        self.prepare_from(self.ws.iterate, wind, xref)
    }

    /// [`Solver::prepare`] after its checks; `before` is the iterate a failure goes back to.
    fn prepare_from(&mut self, before: Iterate, wind: &[f64; N + 1], xref: &[f64; NX]) -> Result<(), Status> {
        self.ws.checkpoint = before;
        self.ws.wind = *wind;
        self.ws.xref = *xref;
        if self.ws.iterate.shift_pending {
            self.shift();
        }
        self.linearize();
        if !self.linearization_is_finite() {
            self.reset();
            return Err(Status::NonFiniteInput);
        }
        let ws = &mut *self.ws;
        condense::sensitivities(&ws.a, &ws.b, &mut ws.sens);
        condense::state_rows(&ws.sens, &mut ws.c);
        let result = if !condense::riccati_factor(&ws.a, &ws.b, &ws.sens, &mut ws.lt) {
            Err(Status::NotConvex)
        } else {
            self.qp.set_cholesky_transposed(&ws.lt, &ws.c).map_err(qp_status)
        };
        if let Err(status) = result {
            self.rollback();
            return Err(status);
        }
        self.ws.prepared = true;
        Ok(())
    }

    /// Puts the iterate back to the last checkpoint; the next call prepares again.
    fn rollback(&mut self) {
        self.ws.iterate = self.ws.checkpoint;
        self.ws.prepared = false;
    }

    /// RTI feedback: with the new state estimate `x0`, condense the vectors, solve the QP (the
    /// elastic one if the hard one is infeasible) and take the full step. Needs a `prepare`
    /// since the last feedback (it runs one with the last preview otherwise, and on the first
    /// step). A failed feedback
    /// leaves the iterate and the working sets as they were before the last prepare.
    pub fn feedback(&mut self, x0: &[f64; NX]) -> StepReport {
        if !all_finite(x0) {
            return StepReport::failed(Status::NonFiniteInput);
        }
        if !self.ws.prepared {
            let (wind, xref, before) = (self.ws.wind, self.ws.xref, self.ws.iterate);
            if !self.ws.iterate.initialized {
                self.initialize(x0);
            }
            if let Err(status) = self.prepare_from(before, &wind, &xref) {
                return StepReport::failed(status);
            }
        }
        let report = self.sqp_iteration(x0, self.max_qp_iterations);
        self.ws.prepared = false;
        if report.status.is_usable() {
            self.ws.iterate.shift_pending = true;
        } else if self.ws.iterate.initialized {
            // (Not after a step that overflowed: that one reset the solver.)
            self.rollback();
        }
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
            if let Err(status) = self.prepare_from(self.ws.iterate, wind, xref) {
                total.status = status;
                return total;
            }
            let r = self.sqp_iteration(x0, options.max_qp_iterations);
            total.sqp_iterations += 1;
            total.qp_iterations += r.qp_iterations;
            total.active_constraints = r.active_constraints;
            total.bound_slack = r.bound_slack;
            total.cost = r.cost;
            total.step_norm = r.step_norm;
            if !r.status.is_usable() {
                total.status = r.status;
                self.ws.prepared = false;
                return total;
            }
            if r.step_norm < options.tolerance {
                total.status = Status::Converged;
                break;
            }
        }
        self.ws.prepared = false;
        self.ws.iterate.shift_pending = total.status.is_usable();
        total
    }

    /// Shifts the iterate one interval ahead; the new last state is simulated with the last
    /// input held and the new preview's wind of that interval.
    fn shift(&mut self) {
        let ws = &mut *self.ws;
        let it = &mut ws.iterate;
        it.ubar.copy_within(1.., 0);
        it.xbar.copy_within(1.., 0);
        it.xbar[N] = dynamics(&it.xbar[N - 1], &it.ubar[N - 1], ws.wind[N - 1], &self.params);
        it.shift_pending = false;
    }

    fn linearize(&mut self) {
        let ws = &mut *self.ws;
        let it = &ws.iterate;
        for j in 0..N {
            let next = dynamics_jac(&it.xbar[j], &it.ubar[j], ws.wind[j], &self.params, &mut ws.a[j], &mut ws.b[j]);
            for i in 0..NX {
                ws.defect[j][i] = next[i] - it.xbar[j + 1][i];
            }
        }
    }

    fn linearization_is_finite(&self) -> bool {
        let ws = &*self.ws;
        all_finite(ws.defect.as_flattened())
            & all_finite(ws.a.as_flattened().as_flattened())
            & all_finite(ws.b.as_flattened().as_flattened())
    }

    /// Vector condensing, QP (hard, then elastic if the hard one is infeasible), full step. On
    /// failure the iterate is untouched and the working sets are as before the call.
    fn sqp_iteration(&mut self, x0: &[f64; NX], max_qp_iterations: usize) -> StepReport {
        let hover = crate::u_hover(&self.params);
        let ws = &mut *self.ws;
        condense::free_response(&ws.a, &ws.defect, x0, &ws.iterate.xbar[0], &mut ws.dx);
        let trajectory =
            Trajectory { xbar: &ws.iterate.xbar, ubar: &ws.iterate.ubar, dx: &ws.dx, xref: &ws.xref, u_hover: &hover };
        condense::gradient(&ws.a, &ws.b, &trajectory, &mut ws.grad);
        let out = QpBounds { lb: &mut ws.lb, ub: &mut ws.ub, lc: &mut ws.lc, uc: &mut ws.uc };
        condense::qp_bounds(&self.bounds, &trajectory, out);
        let mut outcome = self.qp.solve(&ws.grad, &ws.lb, &ws.ub, &ws.lc, &ws.uc, max_qp_iterations);
        let mut iterations = outcome.iterations;
        let mut bound_slack = 0.0;
        if outcome.status != QpStatus::Optimal {
            self.qp.restore_working_set();
        }
        let mut du: &[f64] = self.qp.solution();
        if outcome.status == QpStatus::Infeasible
            && let Some(elastic) = elastic_qp(&mut self.elastic)
        {
            let hard = ws.condensed_qp();
            outcome = elastic.solve(&hard, max_qp_iterations.saturating_add(NC));
            iterations += outcome.iterations;
            if outcome.status != QpStatus::Optimal {
                elastic.restore_working_set();
            }
            bound_slack = elastic.max_slack();
            du = elastic.du();
        }
        let status = match outcome.status {
            QpStatus::Optimal => Status::Converged,
            other => {
                return StepReport {
                    qp_iterations: iterations,
                    active_constraints: outcome.active_constraints,
                    ..StepReport::failed(qp_status(other))
                };
            }
        };
        let it = &mut ws.iterate;
        let dx0 = ws.dx[0];
        let step_norm = condense::expand(&ws.a, &ws.b, &ws.defect, &dx0, du, &mut it.xbar, &mut it.ubar);
        if !step_norm.is_finite() {
            self.reset();
            return StepReport::failed(Status::NonFiniteInput);
        }
        let cost = self.cost();
        StepReport {
            status,
            sqp_iterations: 1,
            qp_iterations: iterations,
            active_constraints: outcome.active_constraints,
            bound_slack,
            cost,
            step_norm,
        }
    }

    /// OCP cost of the current iterate, with the soft-bound penalty
    /// `SLACK_L1 v + SLACK_L2 v^2` of every state-bound violation `v`.
    pub fn cost(&self) -> f64 {
        let ws = &*self.ws;
        let it = &ws.iterate;
        let hover = crate::u_hover(&self.params);
        let weighted = |x: &[f64; NX], w: &[f64; NX]| (0..NX).map(|i| w[i] * (x[i] - ws.xref[i]).powi(2)).sum::<f64>();
        let stages: f64 = (0..N)
            .map(|j| {
                weighted(&it.xbar[j], &Q_DIAG)
                    + (0..NU).map(|r| R_DIAG[r] * (it.ubar[j][r] - hover[r]).powi(2)).sum::<f64>()
            })
            .sum();
        let mut penalty = 0.0;
        for s in 1..=N {
            for (bi, &state) in BOUNDED_STATES.iter().enumerate() {
                let x = it.xbar[s][state];
                let v = (self.bounds.x_lower[bi] - x).max(x - self.bounds.x_upper[bi]).max(0.0);
                penalty += SLACK_L1 * v + SLACK_L2 * v * v;
            }
        }
        stages + weighted(&it.xbar[N], &P_DIAG) + penalty
    }
}

impl StepReport {
    /// The report of a step that did not run to a usable solution.
    pub fn failed(status: Status) -> StepReport {
        StepReport {
            status,
            sqp_iterations: 0,
            qp_iterations: 0,
            active_constraints: 0,
            bound_slack: 0.0,
            cost: f64::NAN,
            step_norm: f64::NAN,
        }
    }
}

fn qp_status(s: QpStatus) -> Status {
    match s {
        QpStatus::Optimal => Status::Converged,
        QpStatus::MaxIterations => Status::QpMaxIterations,
        QpStatus::Infeasible => Status::Infeasible,
        QpStatus::NotConvex => Status::NotConvex,
        QpStatus::NonFinite => Status::NonFiniteInput,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp_index;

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

    /// The L1 weight of the model file is large enough: where the hard QP is feasible with
    /// active tilt rows, the elastic QP has the same solution with zero slack.
    #[test]
    fn elastic_qp_equals_the_hard_qp_where_that_is_feasible() {
        let Some(_) = BOUNDED_STATES.iter().position(|&s| s == 6) else { return };
        let mut solver = Solver::default();
        let x0 = [0.0, 0.0, 0.0, -3.0, 3.0, 1.0, 0.55, 0.55, -0.4];
        let wind = [2.0; N + 1];
        let mut tested = 0;
        for _ in 0..5 {
            let report = solver.rti_step(&x0, &wind, &[0.0; NX]);
            assert_eq!((report.status, report.bound_slack), (Status::Converged, 0.0), "{report:?}");
            let active_rows = solver.qp.general_multipliers().iter().filter(|m| **m != 0.0).count();
            let hard_du = *solver.qp.solution();
            let ws = &*solver.ws;
            let hard = ws.condensed_qp();
            let mut elastic = ElasticQp::new_held();
            let outcome = elastic.solve(&hard, 1000);
            assert_eq!(outcome.status, QpStatus::Optimal);
            let difference = hard_du.iter().zip(elastic.du()).fold(0.0, |m: f64, (a, b)| m.max((a - b).abs()));
            assert!(difference < 1e-9, "|du_elastic - du_hard| = {difference:e}");
            assert!(elastic.max_slack() < 1e-12, "slack {}", elastic.max_slack());
            // The exact-penalty condition itself: every state-row multiplier (QP scale) below
            // rho = SLACK_L1 / 2.
            let largest = solver.qp.general_multipliers().iter().fold(0.0, |m: f64, v| m.max(v.abs()));
            assert!(largest < 0.5 * SLACK_L1, "largest multiplier {largest} vs rho {}", 0.5 * SLACK_L1);
            tested += usize::from(active_rows > 0);
        }
        assert!(tested > 0, "some step must have active tilt rows");
    }

    #[test]
    fn qp_order_reverses_the_stages() {
        assert_eq!(qp_index(N - 1, 0), 0);
        assert_eq!(qp_index(0, NU - 1), NV - 1);
    }
}
