//! The same Gauss-Newton subproblem as the condensed path (`condense.rs`), in sparse
//! (uncondensed, multiple-shooting) form, solved by clarabel: the benchmark's "clarabel on the
//! sparse QP".
//!
//! Variables `z = (dx_0, .., dx_N, du_0, .., du_{N-1})` (`9(N+1) + 4N`), with `A_j`, `B_j`, `d_j`
//! the linearization at the guess `(xbar, ubar)` (`condense::linearize`, shared with the
//! condensed path):
//!
//! ```text
//! min  1/2 z'Pz + q'z
//!      P = 2 blkdiag(Q, .., Q, P_N, R, .., R)                    (diagonal)
//!      q = 2 (Q (xbar_j - xref))_{j<N}, 2 P_N (xbar_N - xref), 2 (R (ubar_j - u_hover))_j
//! s.t. dx_0 = x0 - xbar_0                                         (zero cone)
//!      dx_{j+1} - A_j dx_j - B_j du_j = d_j       j = 0..N-1      (zero cone)
//!      u_lower - ubar_j <= du_j <= u_upper - ubar_j               (nonnegative cone)
//!      x_lower[s] - xbar_j[s] <= dx_j[s] <= x_upper[s] - xbar_j[s]   j = 1..N, s bounded
//! ```
//!
//! `1/2 z'Pz + q'z = cost(xbar + dx, ubar + du) - cost(xbar, ubar)` exactly ([`OcpSpec::cost`],
//! no 1/2), the scaling of the condensed QP; the two objectives differ only by their constants,
//! and [`SubproblemStep::cost`] adds them back. SolverBounds are handled as in [`solve_dense_qp`]: an
//! infinite bound is dropped, a pair of equal bounds is one equality row. `P` (upper triangle) and
//! `A` are assembled as sparse matrices directly: `P` is diagonal and `A` block-banded, `O(N)`
//! nonzeros.
//!
//! [`solve_condensed_subproblem`] runs the existing condensed path on the same data and returns
//! the same [`SubproblemStep`], so that the two forms can be compared and timed side by side.

use super::clarabel_qp::{ClarabelRun, run_clarabel, solve_dense_qp};
use super::condense::{CondensedQp, Linearization, linearize};
use super::error::ReferenceError;
use super::sqp::OcpSpec;
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

const NX: usize = 9;
const NU: usize = 4;

/// The full step of one subproblem and how clarabel got there.
#[derive(Debug, Clone, PartialEq)]
pub struct SubproblemStep {
    /// N+1 state steps (`dx[0] = x0 - xbar[0]`).
    pub dx: Vec<[f64; NX]>,
    /// N input steps.
    pub du: Vec<[f64; NU]>,
    /// The QP's objective plus its constant: [`OcpSpec::cost`] at `(xbar + dx, ubar + du)`.
    pub cost: f64,
    /// Clarabel's status: `Solved`, or `AlmostSolved` (reduced accuracy, still returned).
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Wall-clock time of clarabel's setup (`DefaultSolver::new`) and of its solve (us); the QP
    /// assembly before it is not included.
    pub setup_us: f64,
    /// us, the solve's time.
    pub solve_us: f64,
}

/// The subproblem at the guess `(xbar, ubar)` in sparse form, solved by clarabel.
/// `xbar` holds N+1 states, `ubar` N inputs, `wind` N+1 values; all finite.
pub fn solve_sparse_subproblem(
    spec: &OcpSpec,
    xbar: &[[f64; NX]],
    ubar: &[[f64; NU]],
    wind: &[f64],
    x0: &[f64; NX],
    xref: &[f64; NX],
) -> Result<SubproblemStep, ReferenceError> {
    check_subproblem_inputs(spec, xbar, ubar, wind, x0, xref)?;
    let lin = linearize(spec, xbar, ubar, wind);
    let layout = Layout { n: spec.n };
    let (p, q) = cost_terms(spec, xbar, ubar, xref, layout);
    let (a, b, cones) = constraints(spec, xbar, ubar, x0, &lin, layout);
    let run = run_clarabel(&p, &q, &a, &b, &cones)?;
    let (dx, du) = layout.split(&run.x);
    Ok(step(dx, du, run.obj_val + spec.cost(xbar, ubar, xref), run))
}

/// The same subproblem by the existing condensed path (`condense::CondensedQp` and
/// [`solve_dense_qp`]).
pub fn solve_condensed_subproblem(
    spec: &OcpSpec,
    xbar: &[[f64; NX]],
    ubar: &[[f64; NU]],
    wind: &[f64],
    x0: &[f64; NX],
    xref: &[f64; NX],
) -> Result<SubproblemStep, ReferenceError> {
    check_subproblem_inputs(spec, xbar, ubar, wind, x0, xref)?;
    let lin = linearize(spec, xbar, ubar, wind);
    let qp = CondensedQp::build(spec, xbar, ubar, x0, xref, &lin);
    let sol = solve_dense_qp(&qp.h, &qp.g, &qp.lb, &qp.ub, &qp.c, &qp.lc, &qp.uc)?;
    let (free, _) = qp.expand(&vec![0.0; NU * spec.n]);
    let constant = spec.cost(&add(xbar, &free), ubar, xref);
    let (dx, du) = qp.expand(&sol.z);
    let run = ClarabelRun {
        x: sol.z,
        status: sol.status,
        iterations: sol.iterations,
        obj_val: sol.obj_val,
        setup_us: sol.setup_us,
        solve_us: sol.solve_us,
    };
    Ok(step(dx, du, run.obj_val + constant, run))
}

fn step(dx: Vec<[f64; NX]>, du: Vec<[f64; NU]>, cost: f64, run: ClarabelRun) -> SubproblemStep {
    SubproblemStep {
        dx,
        du,
        cost,
        status: run.status,
        iterations: run.iterations,
        setup_us: run.setup_us,
        solve_us: run.solve_us,
    }
}

fn add<const K: usize>(a: &[[f64; K]], b: &[[f64; K]]) -> Vec<[f64; K]> {
    a.iter().zip(b).map(|(a, b)| std::array::from_fn(|k| a[k] + b[k])).collect()
}

/// A valid spec, N+1 states, N inputs, N+1 winds, everything finite.
fn check_subproblem_inputs(
    spec: &OcpSpec,
    xbar: &[[f64; NX]],
    ubar: &[[f64; NU]],
    wind: &[f64],
    x0: &[f64; NX],
    xref: &[f64; NX],
) -> Result<(), ReferenceError> {
    spec.validate()?;
    let n = spec.n;
    for (input, expected, got) in [("xbar", n + 1, xbar.len()), ("ubar", n, ubar.len()), ("wind", n + 1, wind.len())] {
        if expected != got {
            return Err(ReferenceError::WrongLength { input, expected, got });
        }
    }
    let flat_x = xbar.as_flattened();
    let flat_u = ubar.as_flattened();
    for (input, v) in [("xbar", flat_x), ("ubar", flat_u), ("wind", wind), ("x0", &x0[..]), ("xref", &xref[..])] {
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Err(ReferenceError::NonFinite { input, index, value: v[index] });
        }
    }
    Ok(())
}

/// Where each step component sits in `z`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Layout {
    pub(super) n: usize,
}

impl Layout {
    pub(super) fn x(self, j: usize, s: usize) -> usize {
        NX * j + s
    }

    pub(super) fn u(self, j: usize, k: usize) -> usize {
        NX * (self.n + 1) + NU * j + k
    }

    pub(super) fn len(self) -> usize {
        NX * (self.n + 1) + NU * self.n
    }

    fn split(self, z: &[f64]) -> (Vec<[f64; NX]>, Vec<[f64; NU]>) {
        let (x, u) = z.split_at(NX * (self.n + 1));
        let dx = x.chunks_exact(NX).map(|c| std::array::from_fn(|s| c[s])).collect();
        let du = u.chunks_exact(NU).map(|c| std::array::from_fn(|k| c[k])).collect();
        (dx, du)
    }
}

/// The diagonal `P` (as an upper triangle, exact zeros dropped) and the linear term `q`.
fn cost_terms(
    spec: &OcpSpec,
    xbar: &[[f64; NX]],
    ubar: &[[f64; NU]],
    xref: &[f64; NX],
    layout: Layout,
) -> (CscMatrix<f64>, Vec<f64>) {
    let mut weight = vec![0.0; layout.len()];
    let mut q = vec![0.0; layout.len()];
    for (j, x) in xbar.iter().enumerate() {
        let w = if j == spec.n { &spec.p } else { &spec.q };
        for s in 0..NX {
            weight[layout.x(j, s)] = 2.0 * w[s];
            q[layout.x(j, s)] = 2.0 * w[s] * (x[s] - xref[s]);
        }
    }
    let u_hover = spec.u_hover();
    for (j, u) in ubar.iter().enumerate() {
        for k in 0..NU {
            weight[layout.u(j, k)] = 2.0 * spec.r[k];
            q[layout.u(j, k)] = 2.0 * spec.r[k] * (u[k] - u_hover[k]);
        }
    }
    (diagonal_csc(&weight), q)
}

fn diagonal_csc(d: &[f64]) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for (i, &v) in d.iter().enumerate() {
        if v != 0.0 {
            rowval.push(i);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(d.len(), d.len(), colptr, rowval, nzval)
}

/// Constraint rows `a'z (+ s) = b` in triplet form, exact zeros dropped.
#[derive(Debug, Default)]
struct Rows {
    row: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
    rhs: Vec<f64>,
}

impl Rows {
    fn push(&mut self, entries: impl IntoIterator<Item = (usize, f64)>, rhs: f64) {
        let r = self.rhs.len();
        for (c, v) in entries {
            if v != 0.0 {
                self.row.push(r);
                self.col.push(c);
                self.val.push(v);
            }
        }
        self.rhs.push(rhs);
    }

    fn len(&self) -> usize {
        self.rhs.len()
    }
}

/// `lower <= z[col] <= upper`: one equality row if the bounds are equal, otherwise one
/// inequality row per finite bound.
fn push_bound(eq: &mut Rows, ineq: &mut Rows, col: usize, lower: f64, upper: f64) {
    if lower == upper {
        eq.push([(col, 1.0)], upper);
        return;
    }
    if upper.is_finite() {
        ineq.push([(col, 1.0)], upper);
    }
    if lower.is_finite() {
        ineq.push([(col, -1.0)], -lower);
    }
}

/// Clarabel's `A`, `b` and cones: the equality rows (initial value, dynamics, equal bounds) in
/// the zero cone, then the bound rows in the nonnegative cone.
fn constraints(
    spec: &OcpSpec,
    xbar: &[[f64; NX]],
    ubar: &[[f64; NU]],
    x0: &[f64; NX],
    lin: &Linearization,
    layout: Layout,
) -> (CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
    let (mut eq, mut ineq) = (Rows::default(), Rows::default());
    for s in 0..NX {
        eq.push([(layout.x(0, s), 1.0)], x0[s] - xbar[0][s]);
    }
    for j in 0..spec.n {
        for r in 0..NX {
            let a = (0..NX).map(|c| (layout.x(j, c), -lin.a[j][(r, c)]));
            let b = (0..NU).map(|c| (layout.u(j, c), -lin.b[j][(r, c)]));
            eq.push(std::iter::once((layout.x(j + 1, r), 1.0)).chain(a).chain(b), lin.d[j][r]);
        }
    }
    let (u_lower, u_upper) = (spec.u_lower(), spec.u_upper());
    for (j, u) in ubar.iter().enumerate() {
        for k in 0..NU {
            push_bound(&mut eq, &mut ineq, layout.u(j, k), u_lower[k] - u[k], u_upper[k] - u[k]);
        }
    }
    for (j, x) in xbar.iter().enumerate().skip(1) {
        for s in spec.bounded_states() {
            push_bound(&mut eq, &mut ineq, layout.x(j, s), spec.x_lower[s] - x[s], spec.x_upper[s] - x[s]);
        }
    }
    let (n_eq, n_ineq) = (eq.len(), ineq.len());
    let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
    if n_ineq > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_ineq));
    }
    let Rows { mut row, mut col, mut val, mut rhs } = eq;
    row.extend(ineq.row.iter().map(|r| r + n_eq));
    col.extend(ineq.col);
    val.extend(ineq.val);
    rhs.extend(ineq.rhs);
    let a = CscMatrix::new_from_triplets(n_eq + n_ineq, layout.len(), row, col, val);
    (a, rhs, cones)
}

#[cfg(test)]
mod tests {
    use super::*;
    use windmpc_model::Model;

    fn spec(n: usize) -> OcpSpec {
        let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/s500.toml")).unwrap();
        OcpSpec { n, ..OcpSpec::from_model(&model) }
    }

    /// One equality row per state component and stage, one bound row per finite bound, and the
    /// block-banded sparsity: a dynamics row touches at most 9 + 9 + 4 variables.
    #[test]
    fn sparse_qp_has_the_multiple_shooting_shape() {
        let spec = spec(4);
        let n = spec.n;
        let (xbar, ubar) = (vec![[0.0; NX]; n + 1], vec![spec.u_hover(); n]);
        let lin = linearize(&spec, &xbar, &ubar, &vec![3.0; n + 1]);
        let layout = Layout { n };
        let (a, b, cones) = constraints(&spec, &xbar, &ubar, &[0.0; NX], &lin, layout);
        let n_ineq = 2 * NU * n + 2 * spec.bounded_states().len() * n;
        assert_eq!(cones, vec![SupportedConeT::ZeroConeT(NX * (n + 1)), SupportedConeT::NonnegativeConeT(n_ineq)]);
        assert_eq!((a.m, a.n, b.len()), (NX * (n + 1) + n_ineq, layout.len(), a.m));
        assert!(a.nnz() <= NX + NX * n * (1 + NX + NU) + n_ineq, "nnz {}", a.nnz());
        let (p, q) = cost_terms(&spec, &xbar, &ubar, &[0.0; NX], layout);
        assert!(p.nnz() <= layout.len() && q.iter().all(|v| *v == 0.0));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let spec = spec(3);
        let (xbar, ubar, wind) = (vec![[0.0; NX]; 4], vec![spec.u_hover(); 3], vec![1.0; 4]);
        let e = solve_sparse_subproblem(&spec, &xbar[..3], &ubar, &wind, &[0.0; NX], &[0.0; NX]).unwrap_err();
        assert!(matches!(e, ReferenceError::WrongLength { input: "xbar", .. }), "{e}");
        let mut bad = ubar.clone();
        bad[2][1] = f64::NAN;
        let e = solve_sparse_subproblem(&spec, &xbar, &bad, &wind, &[0.0; NX], &[0.0; NX]).unwrap_err();
        assert!(matches!(e, ReferenceError::NonFinite { input: "ubar", index: 9, .. }), "{e}");
        let e = solve_condensed_subproblem(&spec, &xbar, &ubar, &wind[..2], &[0.0; NX], &[0.0; NX]).unwrap_err();
        assert!(matches!(e, ReferenceError::WrongLength { input: "wind", .. }), "{e}");
        let invalid = OcpSpec { n: 0, ..spec };
        let e = solve_sparse_subproblem(&invalid, &xbar, &ubar, &wind, &[0.0; NX], &[0.0; NX]).unwrap_err();
        assert!(matches!(e, ReferenceError::InvalidSpec { field: "n", .. }), "{e}");
    }
}
