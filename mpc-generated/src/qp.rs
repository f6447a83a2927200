//! Dense QP solver for the condensed SQP-RTI problem: a Goldfarb-Idnani dual active-set method
//! with warm start, sizes fixed at compile time, no heap after construction, no panics.
//!
//! # Problem
//!
//! ```text
//! minimize    1/2 z^T H z + g^T z
//! subject to  lb <= z   <= ub      NV box rows    (-inf / +inf: that side is absent)
//!             lc <= C z <= uc      NC general rows (NC = 0 allowed)
//! ```
//!
//! `H` (NV x NV) symmetric positive definite, `C` (NC x NV) dense. The two sides of a row are
//! one constraint, active at one side at most; `lower == upper` is an equality (never dropped,
//! multiplier of either sign). KKT conditions, in the sign convention of the multipliers
//! ([`DenseQp::bound_multipliers`], [`DenseQp::general_multipliers`]): `H z + g + lambda_box +
//! C^T lambda_general = 0`, `lambda > 0` only at an active upper side, `< 0` only at an active
//! lower side.
//!
//! # Method
//!
//! Goldfarb & Idnani (1983), "A numerically stable dual method for solving strictly convex
//! quadratic programs", the method of quadprog. The iterate `z` is always the minimizer subject
//! to the working set `W` (as equalities) with multipliers `u >= 0` on `W`: dual feasible, primal
//! infeasible until the end. From `W = {}`, `z = -H^{-1} g`, each iteration takes the most
//! violated row (rows scaled to unit norm so that violations compare) and moves along the primal
//! direction `J2 J2^T n = H^{-1} n - J1 J1^T n` (which keeps `W` satisfied) and the dual
//! direction `(-r, 1)`:
//!
//! - full step: the row becomes active and joins `W`;
//! - partial step: a member's multiplier reaches zero first; it leaves `W`, and the same row is
//!   continued;
//! - neither (the row depends linearly on `W` and no multiplier decreases): the dual is
//!   unbounded, the QP `Infeasible`.
//!
//! The cost never decreases (it strictly increases at every full step), which gives finite
//! termination in exact arithmetic; the iteration cap bounds it in floating point.
//!
//! Factorization: `H = L L^T` once per matrices (`set_matrices`, or given by `set_cholesky`),
//! and for the working set the thin factorization `L^{-1} N = Q1 R` of its normals `N` (`Q1`
//! orthonormal columns, `R` upper triangular); Goldfarb and Idnani's `J = L^{-T} Q` enters only
//! through products with `L^{-1}` and `L^{-T}` and is never formed (see the `working_set`
//! module). Adding a row computes `w = L^{-1} n` and `d = Q1^T w` (the coordinates), the
//! remainder `w - Q1 d` (Gram-Schmidt, re-orthogonalized once), whose norm is the pivot and
//! whose `L^{-T}` image is the primal direction; `R` gains the column `[d; pivot]`. Dropping a
//! member removes its column of `R`; Givens rotations of adjacent rows restore the triangle,
//! applied to the same columns of `Q1`. The coordinates are carried through every rotation,
//! so they are computed once per added row. Each solve pass ends by recomputing `z` and `u`
//! directly from the factorization (`z = L^{-T} (Q1 (R^{-T} b + Q1^T L^{-1} g) - L^{-1} g)`,
//! with one refinement of the members' residuals), which removes the drift of the incremental
//! updates; should the exact point violate a row, the iteration continues.
//!
//! No step is cubic: with an empty working set the iterate is `-H^{-1} g`, two triangular
//! solves with `L` (`NV^2`), and the first constraint costs two more.
//!
//! # Warm start
//!
//! `solve` starts from the working set of the previous call (`cold_start` empties it):
//!
//! 1. members whose active side now has an infinite bound leave it;
//! 2. after `set_matrices`, the factorization is rebuilt: the members are added again in their
//!    order, factorization only (a forward substitution and a projection each, no primal or
//!    dual step), skipping any that is now linearly
//!    dependent on those before, so nothing of the old matrices survives. With unchanged
//!    matrices the factorization is kept as it is;
//! 3. `z` and `u` are computed on that working set; while a multiplier has the wrong sign, the
//!    most negative one is dropped and they are recomputed: a dual feasible start;
//! 4. the normal iteration follows.
//!
//! [`DenseQp::seed_lower_bounds`] gives an empty working set a guess of members (treated as in
//! step 2), and [`DenseQp::restore_working_set`] undoes a solve whose result the caller
//! discards (the members go back to those it started from, re-factored at the next solve).
//!
//! `QpOutcome::iterations` counts working-set changes (additions in the iteration, drops in
//! steps 3 and 4): the quantity capped by `max_iter`. The rebuild of step 2 (at most `NV`
//! additions, no steps) is not counted.
//!
//! # Complexity and memory
//!
//! - `set_matrices`: `NV^3 / 6` multiply-adds (Cholesky) + `NC NV`; `set_cholesky`: `NV^2 / 2`
//!   (copy) + `NC NV`.
//! - `solve`, per addition with `q` members: `NV^2` for the two triangular solves (less for a
//!   bound on a late variable), `O(q NV)` for the projections, `O(NC NV)` for the violation
//!   scan, `O(q^2)` for the dual step; per drop at position `k`: `O(NV (q - k) + q^2)`, and
//!   `NV^2 / 2` when the addition continues (the step direction); per pass
//!   `3 NV^2 / 2 + O(q NV)` for the exact recomputation; per member re-factored after new
//!   matrices `NV^2 / 2 + O(q NV)`. A solve with `m` changes costs `O(m NV^2)`; one that ends
//!   with an empty working set `O(NV^2 + NC NV)`.
//! - Memory: `3 NV^2 + NC NV + O(NV + NC)` doubles inline (405 kB at NV = 120, NC = 60),
//!   allocated once by [`DenseQp::new_boxed`].
//!
//! # Tolerances
//!
//! [`FEASIBILITY_TOL`] (1e-9, relative to `max(1, |bound|)` in unit-row scaling) decides
//! violation; [`DEPENDENCE_TOL`] (1e-10) linear dependence; [`DUAL_STEP_TOL`] and
//! [`MULTIPLIER_TOL`] (1e-12) the zero tests on multipliers. `H` must be numerically positive
//! definite: every Cholesky pivot above `NV eps max_i H_ii`.
//!
//! # Why this method for condensed RTI
//!
//! - Condensing leaves a small dense QP (N NU = 120 inputs) with few active constraints near
//!   hover. A dual active-set method starts at the unconstrained minimizer, which the Cholesky
//!   factor of the matrix phase gives at once (no phase 1 to find a feasible point, which the
//!   tilt rows would make non-trivial), and then pays `O(NV^2)` per active constraint. An
//!   interior point method pays an `O(NV^3)` factorization per iteration, 10 or so of them,
//!   every time, and cannot be warm-started.
//! - It splits along RTI's phases: the Cholesky factorization is in the matrix phase (prepare,
//!   before the state arrives); `solve` (feedback) is quadratic per change.
//! - Between RTI steps the active set barely changes, which the warm start turns into a few
//!   iterations; with unchanged matrices the factorization is reused as it is.
//! - Active-set solutions are exact: multipliers and active rows to rounding, rather than an
//!   interior point `1e-8` away from the boundary.
//!
//! Timings (`cargo bench -p mpc-generated --bench qp`) and their history are in
//! `benches/README.md`.

mod factor;
mod rows;
mod working_set;

use bytemuck::Zeroable;

use factor::Factor;
pub(crate) use factor::all_finite;
use rows::{Constraint, QpBounds, RowKind, Side, violation_tolerance};
use working_set::{Blocking, Normal, WorkingSet};

/// Feasibility tolerance, relative: a unit-normal row with bound `b` counts as violated when it
/// is off by more than `FEASIBILITY_TOL * max(1, |b|)`.
pub const FEASIBILITY_TOL: f64 = 1e-9;
/// A constraint is linearly dependent on the working set when its component outside the working
/// normals' span is below `DEPENDENCE_TOL` times its norm (both in the `H^{-1}` metric).
pub const DEPENDENCE_TOL: f64 = 1e-10;
/// Entries of the dual step below `DUAL_STEP_TOL * max(1, |r|_inf)` count as zero in the ratio
/// test (a multiplier that does not decrease cannot block).
pub const DUAL_STEP_TOL: f64 = 1e-12;
/// A warm-start multiplier counts as negative below `-MULTIPLIER_TOL * max(1, |u|_inf)`.
pub const MULTIPLIER_TOL: f64 = 1e-12;

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// KKT conditions hold to the tolerances.
    Optimal,
    /// The iteration cap was hit; the solution is the best available point (see [`DenseQp::solve`]).
    MaxIterations,
    /// The constraints admit no point (or `lower > upper` in some row).
    Infeasible,
    /// `H` is not (numerically) positive definite, or no matrices were set.
    NotConvex,
    /// NaN or infinity in `H`, `C` or `g`, or NaN in a bound.
    NonFinite,
}

/// The result of one [`DenseQp::solve`].
#[derive(Debug, Clone, Copy)]
pub struct QpOutcome {
    /// How the solve ended.
    pub status: QpStatus,
    /// Working-set changes (constraint additions and drops) made by this solve: what
    /// `max_iter` caps. The re-factorization of the warm working set after new matrices is
    /// not counted (see the module documentation, "Warm start").
    pub iterations: usize,
    /// Constraints in the final working set.
    pub active_constraints: usize,
}

/// Whether usable matrices are set.
#[derive(Clone, Copy, PartialEq, Eq, Zeroable)]
#[repr(u8)]
enum MatrixState {
    /// No positive definite `H` has been factored (never set, or `NotConvex`).
    NotFactored = 0,
    Ready = 1,
    /// The last `set_matrices` saw a non-finite entry.
    NonFinite = 2,
}

impl MatrixState {
    fn check(self) -> Result<(), QpStatus> {
        match self {
            MatrixState::Ready => Ok(()),
            MatrixState::NotFactored => Err(QpStatus::NotConvex),
            MatrixState::NonFinite => Err(QpStatus::NonFinite),
        }
    }
}

/// The iteration cap of one solve.
struct Budget {
    used: usize,
    max: usize,
}

impl Budget {
    /// Counts one working-set change; `false` (nothing counted) when the cap is reached.
    fn spend(&mut self) -> bool {
        let available = self.used < self.max;
        self.used += usize::from(available);
        available
    }
}

/// A violated side of a row and by how much (unit-normal scaling, positive).
struct Violation {
    constraint: Constraint,
    amount: f64,
}

/// The step taken along the current primal-dual direction.
enum Step {
    /// Makes the candidate active: it joins the working set.
    Full(f64),
    /// Stops where the multiplier of the member at `position` reaches zero: it is dropped.
    Partial { length: f64, position: usize },
}

impl Step {
    /// The shorter of the full primal step (`None`: the candidate is dependent, no primal step
    /// exists) and the dual step to the first blocking multiplier; `None` when neither exists,
    /// i.e. the dual is unbounded and the QP infeasible.
    fn choose(full: Option<f64>, blocking: Option<Blocking>) -> Option<Self> {
        match (full, blocking) {
            (Some(full), Some(blocking)) if blocking.step < full => {
                Some(Step::Partial { length: blocking.step, position: blocking.position })
            }
            (Some(full), _) => Some(Step::Full(full)),
            (None, Some(blocking)) => Some(Step::Partial { length: blocking.step, position: blocking.position }),
            (None, None) => None,
        }
    }

    fn length(&self) -> f64 {
        match *self {
            Step::Full(length) | Step::Partial { length, .. } => length,
        }
    }
}

/// The normal of `constraint`, oriented so that the active side reads `n^T z >= b`.
fn oriented_normal<const NV: usize, const NC: usize>(
    c_unit: &[[f64; NV]; NC],
    constraint: Constraint,
) -> Normal<'_, NV> {
    let sign = constraint.side.orientation();
    match (constraint.kind, c_unit.get(constraint.index)) {
        (RowKind::General, Some(row)) => Normal::Dense { row, sign },
        _ => Normal::Unit { index: constraint.index, sign },
    }
}

/// Dense strictly convex QP `min 1/2 z^T H z + g^T z, lb <= z <= ub, lc <= C z <= uc`, solved by
/// a dual active-set method with warm start. All memory is inline; create it with
/// [`DenseQp::new_boxed`].
#[derive(Zeroable)]
pub struct DenseQp<const NV: usize, const NC: usize> {
    /// `H = L L^T`.
    factor: Factor<NV>,
    /// Rows of `C` scaled to unit norm.
    c_unit: [[f64; NV]; NC],
    /// Norms of the rows of `C` (0 for an all-zero row).
    c_norm: [f64; NC],
    working_set: WorkingSet<NV, NC>,
    /// The current iterate; after a solve, the solution.
    z: [f64; NV],
    /// The dual step `r` of the iteration.
    dual_step: [f64; NV],
    bound_multipliers: [f64; NV],
    general_multipliers: [f64; NC],
    matrices: MatrixState,
    /// New matrices were set: the working set must be re-factored before the next solve.
    refactor_pending: bool,
}

impl<const NV: usize, const NC: usize> DenseQp<NV, NC> {
    /// A solver without matrices, on the heap (its only allocation), never on the stack.
    #[cfg(feature = "std")]
    pub fn new_boxed() -> Box<Self> {
        bytemuck::zeroed_box()
    }

    /// Matrix phase: factors `H = L L^T` and scales the rows of `C`. Cost `NV^3 / 6`
    /// multiply-adds (Cholesky) + `NC NV`.
    ///
    /// Only the symmetric part of `h` matters (`(H + H^T) / 2` is factored). `Err(NonFinite)` for
    /// a non-finite entry, `Err(NotConvex)` when `H` is not numerically positive definite (a
    /// Cholesky pivot at most `NV * eps * max_i H_ii`). After an error, `solve` returns the same
    /// status until matrices are set successfully. The working set is kept: the next `solve`
    /// re-factors it for the new matrices (see the module documentation).
    pub fn set_matrices(&mut self, h: &[[f64; NV]; NV], c: &[[f64; NV]; NC]) -> Result<(), QpStatus> {
        let result = self.factor(h, c);
        self.record_matrices(result)
    }

    /// Matrix phase with the Cholesky factor given: like [`Self::set_matrices`] for
    /// `H = L L^T`, without the factorization (cost `NV^2 / 2` for the copy + `NC NV`).
    ///
    /// `l` is lower triangular (entries above the diagonal are ignored). `Err(NotConvex)` when
    /// its lower triangle has a non-finite entry or a diagonal entry is not above
    /// `sqrt(NV eps) * max_k L_kk` (the pivot test of `set_matrices`: `L L^T` not numerically
    /// positive definite); `Err(NonFinite)` for a non-finite entry of `c`. Errors and the working
    /// set behave as in `set_matrices`.
    pub fn set_cholesky(&mut self, l: &[[f64; NV]; NV], c: &[[f64; NV]; NC]) -> Result<(), QpStatus> {
        let result = self.take_factor(c, |factor| factor.set_cholesky(l));
        self.record_matrices(result)
    }

    /// [`Self::set_cholesky`] with `U = L^T` given instead of `L`, in the layout the solver
    /// stores its factor in (row `k` of `U` is column `k` of `L`): the copy is one contiguous
    /// slice per row instead of a transposition. `lt` is upper triangular (entries below the
    /// diagonal are ignored); the checks and errors are those of `set_cholesky`, on `L^T`.
    pub fn set_cholesky_transposed(&mut self, lt: &[[f64; NV]; NV], c: &[[f64; NV]; NC]) -> Result<(), QpStatus> {
        let result = self.take_factor(c, |factor| factor.set_cholesky_transposed(lt));
        self.record_matrices(result)
    }

    /// Records the outcome of a matrix phase: whether `solve` may run, and that the working set
    /// must be re-factored.
    fn record_matrices(&mut self, result: Result<(), QpStatus>) -> Result<(), QpStatus> {
        self.matrices = match result {
            Ok(()) => MatrixState::Ready,
            Err(QpStatus::NonFinite) => MatrixState::NonFinite,
            Err(_) => MatrixState::NotFactored,
        };
        self.refactor_pending = true;
        result
    }

    /// Checks the matrices, factors `H`, scales the rows of `C`.
    fn factor(&mut self, h: &[[f64; NV]; NV], c: &[[f64; NV]; NC]) -> Result<(), QpStatus> {
        if !all_finite(h.as_flattened()) || !all_finite(c.as_flattened()) {
            return Err(QpStatus::NonFinite);
        }
        self.factor.factor(h)?;
        factor::normalize_rows(c, &mut self.c_unit, &mut self.c_norm);
        Ok(())
    }

    /// Checks `c`, takes the factor by `set_factor` (see [`Self::set_cholesky`]), scales the
    /// rows of `C`.
    fn take_factor(
        &mut self,
        c: &[[f64; NV]; NC],
        set_factor: impl FnOnce(&mut Factor<NV>) -> Result<(), QpStatus>,
    ) -> Result<(), QpStatus> {
        if !all_finite(c.as_flattened()) {
            return Err(QpStatus::NonFinite);
        }
        set_factor(&mut self.factor)?;
        factor::normalize_rows(c, &mut self.c_unit, &mut self.c_norm);
        Ok(())
    }

    /// Forgets the working set: the next solve starts from the unconstrained minimizer.
    pub fn cold_start(&mut self) {
        self.working_set.reset();
        self.refactor_pending = false;
    }

    /// Puts the working set back to the members the last `solve` started from, so that a
    /// solve whose result the caller discards leaves no trace on the next warm start. The next `solve` re-factors them. Solution and
    /// multipliers stay those of the discarded solve.
    pub fn restore_working_set(&mut self) {
        self.working_set.restore_saved();
        self.refactor_pending = true;
    }

    /// A warm start for an empty working set: the lower bounds `lb_i <= z_i`, `i` in `indices`,
    /// become its members, factorized at the next solve (like members after new matrices; a
    /// member whose bound is then absent leaves, and step 3 of "Warm start" drops those with a
    /// multiplier of the wrong sign). Does nothing when the working set is not empty.
    pub fn seed_lower_bounds(&mut self, indices: core::ops::Range<usize>) {
        if self.working_set.len() > 0 {
            return;
        }
        let end = indices.end.min(NV);
        let members = (indices.start..end).map(|index| Constraint { kind: RowKind::Bound, side: Side::Lower, index });
        self.working_set.seed(members);
        self.refactor_pending = true;
    }

    /// Constraints in the working set.
    pub fn active_constraints(&self) -> usize {
        self.working_set.len()
    }

    /// The solution of the last solve (see [`Self::solve`] for the non-optimal cases).
    pub fn solution(&self) -> &[f64; NV] {
        &self.z
    }

    /// Multipliers of the box: `lambda_i > 0` when the upper bound `z_i <= ub_i` is active,
    /// `< 0` when the lower bound is active, 0 otherwise, so that `H z + g + lambda_box +
    /// C^T lambda_general = 0` at the solution.
    pub fn bound_multipliers(&self) -> &[f64; NV] {
        &self.bound_multipliers
    }

    /// Multipliers of the rows of `C`, same convention: positive when `C_j z <= uc_j` is
    /// active, negative when `lc_j <= C_j z` is active.
    pub fn general_multipliers(&self) -> &[f64; NC] {
        &self.general_multipliers
    }

    /// Vector phase: solves for `g` and the bounds, warm-started from the previous working set,
    /// with at most `max_iter` working-set changes.
    ///
    /// Infinite bounds are absent constraints; `lower == upper` is an equality. Before any
    /// iteration: `NonFinite` for a non-finite `g` or a NaN bound, `Infeasible` for
    /// `lower > upper` (or a bound that cannot hold, `lower = +inf`); in those cases, and when the
    /// matrices are not usable, nothing changes (solution, multipliers and working set are those
    /// of the previous solve).
    ///
    /// The solution lies in the box `[lb, ub]` (unless it overflowed: `NonFinite`). On `Optimal`
    /// it is the QP solution. On `MaxIterations` and `Infeasible` it is the best available
    /// primal point: the last dual iterate (which satisfies the working set with equality and
    /// whose cost is a lower bound on the optimal cost), moved into the box; the general rows
    /// may be violated. The multipliers are those of that iterate; the working set is kept for
    /// the next warm start.
    pub fn solve(
        &mut self,
        g: &[f64; NV],
        lb: &[f64; NV],
        ub: &[f64; NV],
        lc: &[f64; NC],
        uc: &[f64; NC],
        max_iter: usize,
    ) -> QpOutcome {
        self.solve_by(Self::run, g, lb, ub, lc, uc, max_iter)
    }

    /// [`Self::solve`] with the iteration `run` ([`Self::run`], or in the tests
    /// [`Self::run_portable`] to hold the AVX2 variant against it).
    #[allow(clippy::too_many_arguments)]
    fn solve_by(
        &mut self,
        run: fn(&mut Self, &[f64; NV], &QpBounds<NV, NC>, &mut Budget) -> QpStatus,
        g: &[f64; NV],
        lb: &[f64; NV],
        ub: &[f64; NV],
        lc: &[f64; NC],
        uc: &[f64; NC],
        max_iter: usize,
    ) -> QpOutcome {
        let rejected = |status| QpOutcome { status, iterations: 0, active_constraints: self.working_set.len() };
        if let Err(status) = self.matrices.check() {
            return rejected(status);
        }
        if !all_finite(g) {
            return rejected(QpStatus::NonFinite);
        }
        let bounds = match QpBounds::checked(lb, ub, lc, uc, &self.c_norm) {
            Ok(bounds) => bounds,
            Err(status) => return rejected(status),
        };
        let mut budget = Budget { used: 0, max: max_iter };
        self.working_set.save();
        let status = run(self, g, &bounds, &mut budget);
        self.publish(&bounds);
        QpOutcome { status, iterations: budget.used, active_constraints: self.working_set.len() }
    }

    /// [`Self::run_portable`], compiled for AVX2 when the processor has it (detected at run
    /// time): the same operations in the same order (no fused multiply-add), so the same
    /// result to the bit, on vectors twice as wide as the SSE2 baseline's.
    fn run(&mut self, g: &[f64; NV], bounds: &QpBounds<NV, NC>, budget: &mut Budget) -> QpStatus {
        // Run-time detection needs `std`; a `no_std` build takes the portable path.
        #[cfg(all(target_arch = "x86_64", feature = "std"))]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            return unsafe { self.run_avx2(g, bounds, budget) };
        }
        self.run_portable(g, bounds, budget)
    }

    /// [`Self::run_portable`] with AVX2 enabled (its kernels are inlined into it).
    #[cfg(all(target_arch = "x86_64", feature = "std"))]
    #[target_feature(enable = "avx2")]
    fn run_avx2(&mut self, g: &[f64; NV], bounds: &QpBounds<NV, NC>, budget: &mut Budget) -> QpStatus {
        self.run_portable(g, bounds, budget)
    }

    /// Passes of "exact start, then iterate": each pass recomputes the iterate from the
    /// factorization (removing the drift of the incremental updates) and ends when that exact
    /// iterate violates nothing.
    #[inline(always)]
    fn run_portable(&mut self, g: &[f64; NV], bounds: &QpBounds<NV, NC>, budget: &mut Budget) -> QpStatus {
        self.warm_working_set(bounds);
        loop {
            if let Err(status) = self.start_dual_feasible(g, bounds, budget) {
                return status;
            }
            let Some(violation) = self.most_violated(bounds) else {
                return self.optimal_if_finite();
            };
            if let Err(status) = self.iterate(violation, bounds, budget) {
                return status;
            }
        }
    }

    /// `Optimal`, or `NonFinite` when the solution overflowed (finite data of extreme range).
    fn optimal_if_finite(&self) -> QpStatus {
        if self.z.iter().all(|v| v.is_finite()) { QpStatus::Optimal } else { QpStatus::NonFinite }
    }

    /// Keeps the previous working set where it still makes sense: a constraint whose bound is
    /// now absent leaves it; after new matrices, the rest is re-factored from scratch,
    /// in order, leaving out constraints that became linearly dependent.
    #[inline(always)]
    fn warm_working_set(&mut self, bounds: &QpBounds<NV, NC>) {
        let has_bound = |c: Constraint| bounds.value(c.kind, c.index, c.side).is_finite();
        if self.refactor_pending {
            let c_unit = &self.c_unit;
            self.working_set.refactor(&self.factor, has_bound, |c| oriented_normal(c_unit, c));
            self.refactor_pending = false;
        } else {
            self.working_set.retain(has_bound);
        }
    }

    /// Sets `z` to the minimizer on the working set and drops the constraint with the most
    /// negative multiplier until all are of the right sign: a dual feasible start.
    #[inline(always)]
    fn start_dual_feasible(
        &mut self,
        g: &[f64; NV],
        bounds: &QpBounds<NV, NC>,
        budget: &mut Budget,
    ) -> Result<(), QpStatus> {
        loop {
            let c_unit = &self.c_unit;
            self.working_set.minimize_on_working_set(
                g,
                |c| bounds.oriented_value(c),
                |c| oriented_normal(c_unit, c),
                &self.factor,
                &mut self.z,
            );
            let Some(position) = self.working_set.most_negative_multiplier(|c| bounds.is_equality(c)) else {
                return Ok(());
            };
            if !budget.spend() {
                return Err(QpStatus::MaxIterations);
            }
            self.working_set.remove(position);
        }
    }

    /// The dual active-set iteration: adds `first`, then the most violated constraint, until
    /// none is left.
    #[inline(always)]
    fn iterate(&mut self, first: Violation, bounds: &QpBounds<NV, NC>, budget: &mut Budget) -> Result<(), QpStatus> {
        let mut next = Some(first);
        while let Some(violation) = next {
            if !budget.spend() {
                return Err(QpStatus::MaxIterations);
            }
            self.add(violation, bounds, budget)?;
            next = self.most_violated(bounds);
        }
        Ok(())
    }

    /// The most violated side of a row outside the working set, in unit-normal scaling.
    #[inline(always)]
    fn most_violated(&self, bounds: &QpBounds<NV, NC>) -> Option<Violation> {
        let mut worst: Option<Violation> = None;
        let mut consider = |kind: RowKind, index: usize, value: f64| {
            let violation = Self::violation(bounds, kind, index, value);
            if let Some(v) = violation
                && worst.as_ref().is_none_or(|w| v.amount > w.amount)
            {
                worst = Some(v);
            }
        };
        for (index, &value) in self.z.iter().enumerate() {
            if !self.working_set.contains(RowKind::Bound, index) {
                consider(RowKind::Bound, index, value);
            }
        }
        for (index, row) in self.c_unit.iter().enumerate() {
            if !self.working_set.contains(RowKind::General, index) {
                consider(RowKind::General, index, factor::dot(row, &self.z));
            }
        }
        worst
    }

    /// The violated side of the row, if any, whose unit-normal product with `z` is `value`.
    #[inline(always)]
    fn violation(bounds: &QpBounds<NV, NC>, kind: RowKind, index: usize, value: f64) -> Option<Violation> {
        let lower = bounds.value(kind, index, Side::Lower);
        let upper = bounds.value(kind, index, Side::Upper);
        // At most one side is violated (lower <= upper); an absent side gives -inf.
        let (below, above) = (lower - value, value - upper);
        let (side, amount, bound) =
            if below >= above { (Side::Lower, below, lower) } else { (Side::Upper, above, upper) };
        (amount > violation_tolerance(bound))
            .then_some(Violation { constraint: Constraint { kind, side, index }, amount })
    }

    /// One Goldfarb-Idnani iteration: moves along the primal-dual direction of the violated
    /// constraint, dropping blocking members, until it is active and joins the working set.
    #[inline(always)]
    fn add(&mut self, violation: Violation, bounds: &QpBounds<NV, NC>, budget: &mut Budget) -> Result<(), QpStatus> {
        let constraint = violation.constraint;
        self.working_set.load_candidate(oriented_normal(&self.c_unit, constraint), &self.factor);
        let mut slack = -violation.amount;
        let mut candidate_multiplier = 0.0;
        loop {
            let pivot = self.working_set.reduce_candidate();
            let independent = self.working_set.is_independent(pivot);
            let full = independent.then(|| -slack / (pivot * pivot));
            self.working_set.dual_step(&mut self.dual_step);
            let blocking = self.working_set.blocking(&self.dual_step, |c| bounds.is_equality(c));
            let step = Step::choose(full, blocking).ok_or(QpStatus::Infeasible)?;
            let length = step.length();
            if independent {
                self.move_primal(length * pivot);
                slack += length * pivot * pivot;
            }
            self.working_set.step_multipliers(length, &self.dual_step);
            candidate_multiplier += length;
            match step {
                Step::Full(_) => {
                    self.working_set.append_candidate(constraint, candidate_multiplier);
                    return Ok(());
                }
                Step::Partial { position, .. } => {
                    if !budget.spend() {
                        return Err(QpStatus::MaxIterations);
                    }
                    self.working_set.remove(position);
                }
            }
        }
    }

    /// `z <- z + scale * L^{-T} Q[:, len]`.
    #[inline(always)]
    fn move_primal(&mut self, scale: f64) {
        if let Some(direction) = self.working_set.step_direction(&self.factor) {
            for (zi, &di) in self.z.iter_mut().zip(direction) {
                *zi += scale * di;
            }
        }
    }

    /// Writes the multipliers in the public sign convention and moves `z` into the box.
    fn publish(&mut self, bounds: &QpBounds<NV, NC>) {
        self.bound_multipliers.fill(0.0);
        self.general_multipliers.fill(0.0);
        for (constraint, u) in self.working_set.members() {
            // Inequality multipliers are >= 0 up to rounding; report the exact sign.
            let u = if bounds.is_equality(constraint) { u } else { u.max(0.0) };
            let lambda = -constraint.side.orientation() * u;
            let index = constraint.index;
            match constraint.kind {
                RowKind::Bound => {
                    if let Some(m) = self.bound_multipliers.get_mut(index) {
                        *m = lambda;
                    }
                }
                RowKind::General => {
                    if let (Some(m), Some(&norm)) = (self.general_multipliers.get_mut(index), self.c_norm.get(index)) {
                        *m = lambda / norm;
                    }
                }
            }
        }
        bounds.clip_to_box(&mut self.z);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INF: f64 = f64::INFINITY;
    /// `min (z0 - 1)^2 + 2 (z1 - 1)^2`: `H = diag(2, 4)`, `g = (-2, -4)`.
    const H: [[f64; 2]; 2] = [[2.0, 0.0], [0.0, 4.0]];
    const G: [f64; 2] = [-2.0, -4.0];
    const FREE_LB: [f64; 2] = [-INF, -INF];
    const FREE_UB: [f64; 2] = [INF, INF];

    fn solver<const NC: usize>(c: &[[f64; 2]; NC]) -> Box<DenseQp<2, NC>> {
        let mut qp = DenseQp::new_boxed();
        qp.set_matrices(&H, c).expect("H is positive definite");
        qp
    }

    fn assert_close(actual: &[f64], expected: &[f64]) {
        let error = actual.iter().zip(expected).fold(0.0, |m: f64, (a, e)| m.max((a - e).abs()));
        assert!(error < 1e-12, "{actual:?} != {expected:?}");
    }

    #[test]
    fn unconstrained_minimizer() {
        let mut qp = solver::<0>(&[]);
        let outcome = qp.solve(&G, &FREE_LB, &FREE_UB, &[], &[], 10);
        assert_eq!((outcome.status, outcome.iterations), (QpStatus::Optimal, 0));
        assert_close(qp.solution(), &[1.0, 1.0]);
    }

    #[test]
    fn box_multipliers_are_positive_at_upper_and_negative_at_lower_bounds() {
        let mut qp = solver::<0>(&[]);
        let outcome = qp.solve(&G, &[-INF, 2.0], &[0.5, INF], &[], &[], 10);
        assert_eq!((outcome.status, outcome.active_constraints), (QpStatus::Optimal, 2));
        assert_close(qp.solution(), &[0.5, 2.0]);
        // H z + g + lambda = 0: lambda = (2 - 2 * 0.5, 4 - 4 * 2).
        assert_close(qp.bound_multipliers(), &[1.0, -4.0]);
    }

    #[test]
    fn general_row_multiplier_is_scaled_back_to_the_row_as_given() {
        // 2 z0 + 2 z1 <= 2: z = (1/3, 2/3), 2 lambda = 4/3.
        let mut qp = solver(&[[2.0, 2.0]]);
        let outcome = qp.solve(&G, &FREE_LB, &FREE_UB, &[-INF], &[2.0], 10);
        assert_eq!(outcome.status, QpStatus::Optimal);
        assert_close(qp.solution(), &[1.0 / 3.0, 2.0 / 3.0]);
        assert_close(qp.general_multipliers(), &[2.0 / 3.0]);
    }

    #[test]
    fn equality_row_multiplier_takes_either_sign() {
        let mut qp = solver(&[[1.0, 1.0]]);
        for (target, lambda) in [(1.0, 4.0 / 3.0), (3.0, -4.0 / 3.0)] {
            // z0 + z1 = target: z_i = 1 - lambda / h_i, 2 - 3 lambda / 4 = target.
            let outcome = qp.solve(&G, &FREE_LB, &FREE_UB, &[target], &[target], 10);
            assert_eq!(outcome.status, QpStatus::Optimal);
            assert_close(qp.solution(), &[1.0 - lambda / 2.0, 1.0 - lambda / 4.0]);
            assert_close(qp.general_multipliers(), &[lambda]);
        }
    }

    #[test]
    fn zero_row_is_checked_then_absent() {
        let mut qp = solver(&[[0.0, 0.0]]);
        let outcome = qp.solve(&G, &FREE_LB, &FREE_UB, &[-1.0], &[1.0], 10);
        assert_eq!(outcome.status, QpStatus::Optimal);
        assert_close(qp.solution(), &[1.0, 1.0]);
        let outcome = qp.solve(&G, &FREE_LB, &FREE_UB, &[0.5], &[1.0], 10);
        assert_eq!(outcome.status, QpStatus::Infeasible);
    }

    #[test]
    fn only_the_symmetric_part_of_h_matters() {
        let mut qp = DenseQp::<2, 0>::new_boxed();
        qp.set_matrices(&[[2.0, 3.0], [-3.0, 4.0]], &[]).expect("sym(H) = diag(2, 4)");
        qp.solve(&G, &FREE_LB, &FREE_UB, &[], &[], 10);
        assert_close(qp.solution(), &[1.0, 1.0]);
    }

    #[test]
    fn overflowing_solution_is_non_finite() {
        let mut qp = DenseQp::<2, 0>::new_boxed();
        qp.set_matrices(&[[1e-300, 0.0], [0.0, 1e-300]], &[]).expect("PD, if badly scaled");
        let outcome = qp.solve(&[1e10, 0.0], &FREE_LB, &FREE_UB, &[], &[], 10);
        assert_eq!(outcome.status, QpStatus::NonFinite);
    }

    #[test]
    fn warm_start_resolves_the_same_problem_without_iterations() {
        let c = [[1.0, 1.0], [1.0, -1.0]];
        let mut qp = solver(&c);
        let (lb, ub, lc, uc) = ([0.4, -INF], [INF, INF], [-INF, -INF], [1.0, 0.0]);
        let cold = qp.solve(&G, &lb, &ub, &lc, &uc, 10);
        assert_eq!(cold.status, QpStatus::Optimal);
        assert!(cold.iterations > 0);
        let solution = *qp.solution();
        let warm = qp.solve(&G, &lb, &ub, &lc, &uc, 10);
        assert_eq!((warm.status, warm.iterations), (QpStatus::Optimal, 0));
        assert_close(qp.solution(), &solution);
        // New matrices (here: the same): the working set is re-factored, still no iteration.
        qp.set_matrices(&H, &c).expect("PD");
        let refactored = qp.solve(&G, &lb, &ub, &lc, &uc, 10);
        assert_eq!((refactored.status, refactored.iterations), (QpStatus::Optimal, 0));
        assert_close(qp.solution(), &solution);
        qp.cold_start();
        assert_eq!(qp.solve(&G, &lb, &ub, &lc, &uc, 10).iterations, cold.iterations);
    }

    #[test]
    fn seeded_lower_bounds_give_the_cold_solution() {
        // Both lower bounds violated by the unconstrained minimizer (1, 1); one of them only
        // matters once the general row pushes z down: seeding both is a warm start, not a
        // constraint (the wrong-sign member is dropped).
        let c = [[1.0, 1.0]];
        let (lb, ub, lc, uc) = ([1.5, 0.2], [INF, INF], [-INF], [1.8]);
        let mut cold = solver(&c);
        let reference = cold.solve(&G, &lb, &ub, &lc, &uc, 10);
        let mut seeded = solver(&c);
        seeded.seed_lower_bounds(0..2);
        let outcome = seeded.solve(&G, &lb, &ub, &lc, &uc, 10);
        assert_eq!((outcome.status, reference.status), (QpStatus::Optimal, QpStatus::Optimal));
        assert_close(seeded.solution(), cold.solution());
        assert_close(seeded.solution(), &[1.5, 0.3]);
        assert!(outcome.iterations <= reference.iterations);
    }

    /// The AVX2 variant of the iteration (taken at run time where the processor has it) gives
    /// the portable variant's result to the bit: cold, warm, and warm after new matrices (the
    /// re-factored working set). Skipped on a processor without AVX2, where `solve` is the
    /// portable variant.
    #[test]
    fn avx2_and_portable_iterations_agree_to_the_bit() {
        use rand::{RngExt, SeedableRng, rngs::StdRng};
        #[cfg(target_arch = "x86_64")]
        let has_avx2 = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let has_avx2 = false;
        if !has_avx2 {
            return;
        }
        const NV: usize = 36;
        const NC: usize = 18;
        let mut rng = StdRng::seed_from_u64(31);
        let mut random = |scale: f64| rng.random_range(-scale..scale);
        let mut m = [[0.0; NV]; NV];
        m.iter_mut().flatten().for_each(|v| *v = random(1.0));
        let mut c = [[0.0; NV]; NC];
        c.iter_mut().flatten().for_each(|v| *v = random(1.0));
        let hessian = |m: &[[f64; NV]; NV]| {
            let mut h = [[0.0; NV]; NV];
            for i in 0..NV {
                for j in 0..NV {
                    h[i][j] = factor::dot(&m[i], &m[j]) + if i == j { 1.0 } else { 0.0 };
                }
            }
            h
        };
        let g: [f64; NV] = std::array::from_fn(|_| random(20.0));
        let (lb, ub) = ([-1.0; NV], [1.0; NV]);
        let (lc, uc) = ([-2.0; NC], [2.0; NC]);
        let (mut avx2, mut portable) = (DenseQp::<NV, NC>::new_boxed(), DenseQp::<NV, NC>::new_boxed());
        let mut compared = 0;
        for round in 0..3 {
            if round > 0 {
                m.iter_mut().flatten().for_each(|v| *v += random(0.1));
            }
            let h = hessian(&m);
            avx2.set_matrices(&h, &c).expect("PD");
            portable.set_matrices(&h, &c).expect("PD");
            for _ in 0..2 {
                let a = avx2.solve_by(DenseQp::run, &g, &lb, &ub, &lc, &uc, 100);
                let p = portable.solve_by(DenseQp::run_portable, &g, &lb, &ub, &lc, &uc, 100);
                assert_eq!(
                    (a.status, a.iterations, a.active_constraints),
                    (p.status, p.iterations, p.active_constraints)
                );
                assert_eq!(a.status, QpStatus::Optimal);
                assert!(
                    a.active_constraints >= 4,
                    "{} active: too few to exercise the working set",
                    a.active_constraints
                );
                assert_eq!(avx2.solution(), portable.solution());
                assert_eq!(avx2.bound_multipliers(), portable.bound_multipliers());
                assert_eq!(avx2.general_multipliers(), portable.general_multipliers());
                compared += 1;
            }
        }
        assert_eq!(compared, 6);
    }

    #[test]
    fn warm_constraint_whose_bound_disappears_leaves_the_working_set() {
        let mut qp = solver::<0>(&[]);
        qp.solve(&G, &[-INF, -INF], &[0.5, 0.5], &[], &[], 10);
        let outcome = qp.solve(&G, &[-INF, -INF], &[INF, 0.5], &[], &[], 10);
        assert_eq!((outcome.status, outcome.active_constraints), (QpStatus::Optimal, 1));
        assert_close(qp.solution(), &[1.0, 0.5]);
    }
}
