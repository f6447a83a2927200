//! A dense, box- and row-constrained QP solved by clarabel (interior point), to tight tolerances.
//!
//! `min 1/2 z'Hz + g'z  s.t.  lb <= z <= ub,  lc <= C z <= uc`. Each finite bound becomes one row
//! of clarabel's `A z + s = b, s >= 0`; a pair of equal finite bounds becomes one equality row
//! (zero cone); infinite bounds are dropped. Only the symmetric part of `H` is used.

use super::error::ReferenceError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use std::time::Instant;

/// The primal solution of [`solve_dense_qp`] and how clarabel got there.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQpSolution {
    /// The solution.
    pub z: Vec<f64>,
    /// Clarabel's status: `Solved`, or `AlmostSolved` (reduced accuracy, still returned).
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's objective `1/2 z'Hz + g'z` at `z`.
    pub obj_val: f64,
    /// Wall-clock time of clarabel's setup (`DefaultSolver::new`) and of its solve (us).
    pub setup_us: f64,
    /// us, the solve's time.
    pub solve_us: f64,
}

/// Clarabel's duality-gap and feasibility tolerances, far below its 1e-8 defaults so that the
/// reference SQP can converge to steps of 1e-10.
const QP_TOL: f64 = 1e-12;

/// min 1/2 z'Hz + g'z  s.t. lb <= z <= ub, lc <= C z <= uc; infinite entries mean "no bound".
/// `h` is nv x nv, `c` is nc x nv (nc may be 0).
pub fn solve_dense_qp(
    h: &DMatrix<f64>,
    g: &[f64],
    lb: &[f64],
    ub: &[f64],
    c: &DMatrix<f64>,
    lc: &[f64],
    uc: &[f64],
) -> Result<DenseQpSolution, ReferenceError> {
    let nv = g.len();
    check_dimensions(h, g, lb, ub, c, lc, uc)?;
    check_finite("h", h.as_slice())?;
    check_finite("g", g)?;
    check_finite("c", c.as_slice())?;
    check_bounds("lb/ub", lb, ub)?;
    check_bounds("lc/uc", lc, uc)?;

    let rows = constraint_rows(lb, ub, lc, uc);
    let (a, b, cones) = assemble_constraints(&rows, c, nv);
    let p = upper_triangle_csc(h);
    let run = run_clarabel(&p, g, &a, &b, &cones)?;
    Ok(DenseQpSolution {
        z: run.x,
        status: run.status,
        iterations: run.iterations,
        obj_val: run.obj_val,
        setup_us: run.setup_us,
        solve_us: run.solve_us,
    })
}

/// One clarabel solve that ended `Solved` or `AlmostSolved`, with its setup and solve times.
pub(super) struct ClarabelRun {
    pub x: Vec<f64>,
    pub status: String,
    pub iterations: u32,
    pub obj_val: f64,
    pub setup_us: f64,
    pub solve_us: f64,
}

/// `min 1/2 x'Px + q'x  s.t.  A x + s = b, s in cones` with [`settings`], setup and solve timed
/// separately; any status but `Solved` / `AlmostSolved` is an error.
pub(super) fn run_clarabel(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<ClarabelRun, ReferenceError> {
    let start = Instant::now();
    let mut solver =
        DefaultSolver::new(p, q, a, b, cones, settings()).map_err(|e| ReferenceError::QpSetup(e.to_string()))?;
    let setup_us = start.elapsed().as_secs_f64() * 1e6;
    let start = Instant::now();
    solver.solve();
    let solve_us = start.elapsed().as_secs_f64() * 1e6;
    let s = &solver.solution;
    match s.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(ClarabelRun {
            x: s.x.clone(),
            status: s.status.to_string(),
            iterations: s.iterations,
            obj_val: s.obj_val,
            setup_us,
            solve_us,
        }),
        status => Err(ReferenceError::QpFailed { status: status.to_string(), iterations: s.iterations }),
    }
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: QP_TOL,
        tol_gap_rel: QP_TOL,
        tol_feas: QP_TOL,
        tol_ktratio: 1e-10,
        ..DefaultSettings::default()
    }
}

fn check_dimensions(
    h: &DMatrix<f64>,
    g: &[f64],
    lb: &[f64],
    ub: &[f64],
    c: &DMatrix<f64>,
    lc: &[f64],
    uc: &[f64],
) -> Result<(), ReferenceError> {
    let (nv, nc) = (g.len(), c.nrows());
    let want = |input, expected, got| {
        if expected == got { Ok(()) } else { Err(ReferenceError::WrongLength { input, expected, got }) }
    };
    want("h (rows)", nv, h.nrows())?;
    want("h (columns)", nv, h.ncols())?;
    want("lb", nv, lb.len())?;
    want("ub", nv, ub.len())?;
    if nc > 0 {
        want("c (columns)", nv, c.ncols())?;
    }
    want("lc", nc, lc.len())?;
    want("uc", nc, uc.len())
}

fn check_finite(input: &'static str, v: &[f64]) -> Result<(), ReferenceError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(ReferenceError::NonFinite { input, index, value: v[index] }),
        None => Ok(()),
    }
}

/// Each pair must satisfy `lo <= hi`, `lo < inf`, `hi > -inf` (NaN fails).
fn check_bounds(input: &'static str, lo: &[f64], hi: &[f64]) -> Result<(), ReferenceError> {
    for (index, (&lower, &upper)) in lo.iter().zip(hi).enumerate() {
        if lower.is_nan() || upper.is_nan() || lower > upper || lower == f64::INFINITY || upper == f64::NEG_INFINITY {
            return Err(ReferenceError::CrossedBounds { input, index, lower, upper });
        }
    }
    Ok(())
}

/// What a constraint row multiplies: one variable or one row of `C`.
#[derive(Debug, Clone, Copy)]
enum Lhs {
    Var(usize),
    Row(usize),
}

/// `sign * lhs (=|<=) rhs`.
#[derive(Debug, Clone, Copy)]
struct Row {
    lhs: Lhs,
    sign: f64,
    rhs: f64,
    equality: bool,
}

/// The finite bounds as rows, equalities first (clarabel's cones are listed in row order).
fn constraint_rows(lb: &[f64], ub: &[f64], lc: &[f64], uc: &[f64]) -> Vec<Row> {
    let pairs = lb
        .iter()
        .zip(ub)
        .enumerate()
        .map(|(i, (&l, &u))| (Lhs::Var(i), l, u))
        .chain(lc.iter().zip(uc).enumerate().map(|(k, (&l, &u))| (Lhs::Row(k), l, u)));
    let mut equalities = Vec::new();
    let mut inequalities = Vec::new();
    for (lhs, lower, upper) in pairs {
        if lower == upper {
            equalities.push(Row { lhs, sign: 1.0, rhs: upper, equality: true });
            continue;
        }
        if upper.is_finite() {
            inequalities.push(Row { lhs, sign: 1.0, rhs: upper, equality: false });
        }
        if lower.is_finite() {
            inequalities.push(Row { lhs, sign: -1.0, rhs: -lower, equality: false });
        }
    }
    equalities.extend(inequalities);
    equalities
}

/// Clarabel's `A`, `b` and cone list for the rows.
fn assemble_constraints(
    rows: &[Row],
    c: &DMatrix<f64>,
    nv: usize,
) -> (CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
    let mut a = DMatrix::zeros(rows.len(), nv);
    for (r, row) in rows.iter().enumerate() {
        match row.lhs {
            Lhs::Var(i) => a[(r, i)] = row.sign,
            Lhs::Row(k) => a.row_mut(r).copy_from(&(c.row(k) * row.sign)),
        }
    }
    let n_eq = rows.iter().filter(|r| r.equality).count();
    let n_ineq = rows.len() - n_eq;
    let mut cones = Vec::new();
    if n_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_eq));
    }
    if n_ineq > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_ineq));
    }
    (dense_to_csc(&a, false), rows.iter().map(|r| r.rhs).collect(), cones)
}

/// The upper triangle of `(H + H') / 2` in compressed-column form.
fn upper_triangle_csc(h: &DMatrix<f64>) -> CscMatrix<f64> {
    let sym = (h + h.transpose()) * 0.5;
    dense_to_csc(&sym, true)
}

/// Compressed-column form of a dense matrix, exact zeros dropped (below the diagonal too when
/// `upper_only`).
fn dense_to_csc(m: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for j in 0..m.ncols() {
        let last = if upper_only { j + 1 } else { m.nrows() };
        for i in 0..last {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m.nrows(), m.ncols(), colptr, rowval, nzval)
}
