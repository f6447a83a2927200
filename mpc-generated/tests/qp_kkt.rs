//! The dense QP solver against the KKT conditions, a known solution, and clarabel, on random
//! instances shaped like the condensed MPC problem; warm start against cold start; and the
//! error statuses.
//!
//! Instances are built backwards from a chosen solution `z*` and multipliers: a chosen fraction
//! of box bounds and general rows is placed exactly at `z*` (some with zero multiplier, i.e.
//! weakly active), the rest strictly inactive or absent, and `g = -H z* - lambda_box -
//! C^T lambda_general`. So `z*` is the unique solution and the active fraction is known.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use mpc_generated::qp::{DenseQp, QpOutcome, QpStatus};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

mod qp_instances;
use qp_instances::*;

const KKT_TOL: f64 = 1e-8;
const CLARABEL_TOL: f64 = 1e-6;

fn max_abs(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(0.0, |m, v| m.max(v.abs()))
}

fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    max_abs(a.iter().zip(b).map(|(x, y)| x - y))
}

/// The worst scaled residual of each KKT condition.
#[derive(Debug, Default)]
struct KktResiduals {
    stationarity: f64,
    primal: f64,
    complementarity: f64,
}

impl KktResiduals {
    fn worst(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.complementarity)
    }
}

/// Complementarity and sign of one row's multiplier: `lambda > 0` needs the upper side active,
/// `lambda < 0` the lower side; measured as `|lambda| * (distance to that side)`.
fn complementarity(lambda: f64, value: f64, lower: f64, upper: f64) -> f64 {
    let gap = if lambda > 0.0 {
        upper - value
    } else if lambda < 0.0 {
        value - lower
    } else {
        0.0
    };
    (lambda.abs() * gap).abs()
}

/// The relative violation of `lower <= value <= upper`.
fn primal_violation(value: f64, lower: f64, upper: f64) -> f64 {
    let below = (lower - value) / (1.0 + lower.abs());
    let above = (value - upper) / (1.0 + upper.abs());
    below.max(above).max(0.0)
}

fn kkt_residuals<const NV: usize, const NC: usize>(
    instance: &Instance<NV, NC>,
    solver: &DenseQp<NV, NC>,
) -> KktResiduals {
    let z = solver.solution();
    let (lambda_box, lambda_general) = (solver.bound_multipliers(), solver.general_multipliers());
    let cz: Vec<f64> = instance.c.iter().map(|row| dot(row, z)).collect();
    let mut scale = 1.0 + max_abs(instance.g);
    let mut stationarity = 0.0f64;
    for (i, (h_row, &g_i)) in instance.h.iter().zip(&instance.g).enumerate() {
        let hz = dot(h_row, z);
        let ct_lambda: f64 = (instance.c.iter().zip(lambda_general)).map(|(row, lambda)| row[i] * lambda).sum();
        let lambda_i = lambda_box[i];
        scale = scale.max(hz.abs()).max(ct_lambda.abs()).max(lambda_i.abs());
        stationarity = stationarity.max((hz + g_i + lambda_i + ct_lambda).abs());
    }
    let mut residuals = KktResiduals { stationarity: stationarity / scale, ..KktResiduals::default() };
    for i in 0..NV {
        let (l, u) = (instance.lb[i], instance.ub[i]);
        residuals.primal = residuals.primal.max(primal_violation(z[i], l, u));
        residuals.complementarity = residuals.complementarity.max(complementarity(lambda_box[i], z[i], l, u) / scale);
    }
    for j in 0..NC {
        let (l, u) = (instance.lc[j], instance.uc[j]);
        residuals.primal = residuals.primal.max(primal_violation(cz[j], l, u));
        residuals.complementarity =
            residuals.complementarity.max(complementarity(lambda_general[j], cz[j], l, u) / scale);
    }
    residuals
}

/// The instance in clarabel's form `min 1/2 x^T P x + q^T x, A x + s = b, s >= 0`, one row per
/// finite bound, solved to the tightest of the tolerances 1e-14, 1e-12, 1e-10 that it reaches
/// (at 1e-10 the error in `z` reaches 2e-6 on the instances with condition number 1e6; at 1e-14
/// clarabel sometimes stops with `InsufficientProgress`).
fn clarabel_solution<const NV: usize, const NC: usize>(instance: &Instance<NV, NC>) -> Vec<f64> {
    let problem = ClarabelProblem::new(instance);
    for tolerance in [1e-14, 1e-12, 1e-10] {
        let solver = problem.solve(&instance.g, tolerance);
        if solver.solution.status == SolverStatus::Solved {
            return solver.solution.x.clone();
        }
    }
    panic!("clarabel did not solve the instance");
}

/// `P` (upper triangle), `A`, `b` of clarabel's form.
struct ClarabelProblem {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
}

impl ClarabelProblem {
    fn new<const NV: usize, const NC: usize>(instance: &Instance<NV, NC>) -> Self {
        let unit = |i: usize, sign: f64| {
            let mut row = vec![0.0; NV];
            row[i] = sign;
            row
        };
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for i in 0..NV {
            if instance.ub[i].is_finite() {
                rows.push((unit(i, 1.0), instance.ub[i]));
            }
            if instance.lb[i].is_finite() {
                rows.push((unit(i, -1.0), -instance.lb[i]));
            }
        }
        for j in 0..NC {
            if instance.uc[j].is_finite() {
                rows.push((instance.c[j].to_vec(), instance.uc[j]));
            }
            if instance.lc[j].is_finite() {
                rows.push((instance.c[j].iter().map(|v| -v).collect(), -instance.lc[j]));
            }
        }
        let p = csc_from_columns(NV, NV, |col| (0..=col).map(move |row| (row, instance.h[row][col])));
        let a = csc_from_columns(rows.len(), NV, |col| rows.iter().enumerate().map(move |(r, (row, _))| (r, row[col])));
        let b = rows.iter().map(|(_, bound)| *bound).collect();
        Self { p, a, b }
    }

    fn solve(&self, g: &[f64], tolerance: f64) -> DefaultSolver<f64> {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(tolerance)
            .tol_gap_rel(tolerance)
            .tol_feas(tolerance)
            .max_iter(200)
            .build()
            .expect("settings");
        let cones = [NonnegativeConeT(self.b.len())];
        let mut solver = DefaultSolver::new(&self.p, g, &self.a, &self.b, &cones, settings).expect("clarabel setup");
        solver.solve();
        solver
    }
}

/// A CSC matrix from `(row, value)` entries per column (zeros dropped).
fn csc_from_columns<I: Iterator<Item = (usize, f64)>>(
    m: usize,
    n: usize,
    column: impl Fn(usize) -> I,
) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for col in 0..n {
        for (row, value) in column(col).filter(|&(_, v)| v != 0.0) {
            rowval.push(row);
            nzval.push(value);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

fn shapes(weakly_active: f64) -> Vec<Shape> {
    let mut shapes = Vec::new();
    for hessian in [Hessian::Random, Hessian::IllConditioned] {
        for rows in [Rows::Dense, Rows::LowerBlockTriangular] {
            for (box_active, general_active) in [(0.0, 0.0), (0.1, 0.1), (0.3, 0.3), (0.6, 0.5)] {
                shapes.push(Shape { hessian, rows, box_active, general_active, weakly_active });
            }
        }
    }
    shapes
}

/// The worst figures over a batch of instances.
#[derive(Debug, Default)]
struct BatchReport {
    instances: usize,
    worst_kkt: f64,
    worst_error: f64,
    worst_clarabel_difference: f64,
    iterations: usize,
    active: usize,
}

/// Solves `count` random instances of every shape (cold); checks KKT, the known solution and,
/// when no constraint is weakly active, clarabel.
fn check_random_instances<const NV: usize, const NC: usize>(
    seed: u64,
    count: usize,
    weakly_active: f64,
) -> BatchReport {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut solver = DenseQp::<NV, NC>::new_boxed();
    let mut report = BatchReport::default();
    for shape in shapes(weakly_active) {
        for _ in 0..count {
            let instance = random_instance::<NV, NC>(&mut rng, shape);
            solver.set_matrices(&instance.h, &instance.c).expect("PD");
            solver.cold_start();
            let outcome = solve(&mut solver, &instance);
            assert_eq!(outcome.status, QpStatus::Optimal, "{shape:?} {outcome:?}");
            let residuals = kkt_residuals(&instance, &solver);
            assert!(residuals.worst() < KKT_TOL, "{shape:?}: {residuals:?}");
            let z = solver.solution();
            let error = max_difference(z, &instance.solution);
            let tolerance = match shape.hessian {
                Hessian::Random => 1e-9,
                Hessian::IllConditioned => 1e-6,
            };
            assert!(error < tolerance, "{shape:?}: |z - z*| = {error:e}");
            if weakly_active == 0.0 {
                // Strictly complementary: the working set is the active set, except for
                // dependent active constraints (more than NV; or in the triangular rows, a row on
                // the first variables only when their bounds are active too).
                assert!(outcome.active_constraints <= instance.active, "{shape:?}");
                if matches!(shape.rows, Rows::Dense) && instance.active <= NV {
                    assert_eq!(outcome.active_constraints, instance.active, "{shape:?}");
                }
                let difference = max_difference(z, &clarabel_solution(&instance));
                assert!(difference < CLARABEL_TOL, "{shape:?}: |z - clarabel| = {difference:e}");
                report.worst_clarabel_difference = report.worst_clarabel_difference.max(difference);
            }
            report.instances += 1;
            report.worst_kkt = report.worst_kkt.max(residuals.worst());
            report.worst_error = report.worst_error.max(error);
            report.iterations += outcome.iterations;
            report.active += instance.active;
        }
    }
    println!("NV = {NV}, NC = {NC}, weakly active {weakly_active}: {report:?}");
    report
}

#[test]
fn random_mpc_sized_instances_satisfy_kkt_and_match_clarabel() {
    let strict = check_random_instances::<120, 60>(1, 13, 0.0);
    assert!(strict.instances >= 200);
    check_random_instances::<120, 60>(2, 3, 0.2);
}

#[test]
fn random_small_instances_satisfy_kkt_and_match_clarabel() {
    for (seed, weakly_active) in [(3, 0.0), (4, 0.3)] {
        check_random_instances::<8, 3>(seed, 20, weakly_active);
        check_random_instances::<8, 0>(seed, 20, weakly_active);
        check_random_instances::<1, 1>(seed, 5, weakly_active);
    }
}

/// Mean iterations of warm and cold solves of perturbed problems, and the largest difference
/// between their solutions.
#[derive(Debug, Default)]
struct WarmVersusCold {
    solves: usize,
    warm_iterations: usize,
    cold_iterations: usize,
    worst_difference: f64,
}

impl WarmVersusCold {
    fn record<const NV: usize, const NC: usize>(
        &mut self,
        warm: (&DenseQp<NV, NC>, QpOutcome),
        cold: (&DenseQp<NV, NC>, QpOutcome),
    ) {
        assert_eq!(warm.1.status, QpStatus::Optimal);
        assert_eq!(cold.1.status, QpStatus::Optimal);
        self.solves += 1;
        self.warm_iterations += warm.1.iterations;
        self.cold_iterations += cold.1.iterations;
        let difference = max_difference(warm.0.solution(), cold.0.solution());
        self.worst_difference = self.worst_difference.max(difference);
    }

    fn means(&self) -> (f64, f64) {
        let n = self.solves.max(1) as f64;
        (self.warm_iterations as f64 / n, self.cold_iterations as f64 / n)
    }
}

/// Warm start from the solution of an instance, on the instance with `g` and the bounds moved by
/// up to 1 % (same matrices), and with also `H` and `C` moved by up to 1e-3 (new matrices: the
/// working set is re-factored), against a cold solve of the same perturbed problem.
#[test]
fn warm_start_matches_cold_start_with_fewer_iterations() {
    let mut rng = StdRng::seed_from_u64(5);
    let (mut warm, mut cold) = (DenseQp::<120, 60>::new_boxed(), DenseQp::<120, 60>::new_boxed());
    let (mut same_matrices, mut new_matrices) = (WarmVersusCold::default(), WarmVersusCold::default());
    for shape in shapes(0.0) {
        for _ in 0..4 {
            let base = random_instance::<120, 60>(&mut rng, shape);
            for (next, tally) in [
                (perturbed_vectors(&mut rng, &base, 1e-2), &mut same_matrices),
                (perturbed_matrices(&mut rng, &base, 1e-3), &mut new_matrices),
            ] {
                warm.set_matrices(&base.h, &base.c).expect("PD");
                warm.cold_start();
                assert_eq!(solve(&mut warm, &base).status, QpStatus::Optimal);
                warm.set_matrices(&next.h, &next.c).expect("PD");
                let warm_outcome = solve(&mut warm, &next);
                cold.set_matrices(&next.h, &next.c).expect("PD");
                cold.cold_start();
                let cold_outcome = solve(&mut cold, &next);
                tally.record((&warm, warm_outcome), (&cold, cold_outcome));
                assert!(kkt_residuals(&next, &warm).worst() < KKT_TOL);
            }
        }
    }
    for (label, tally) in [("same matrices", &same_matrices), ("new matrices", &new_matrices)] {
        let (warm_mean, cold_mean) = tally.means();
        println!(
            "{label}: {} solves, mean iterations warm {warm_mean:.2} cold {cold_mean:.2}, |z_warm - z_cold| <= {:e}",
            tally.solves, tally.worst_difference
        );
        // The ill-conditioned shapes (cond H = 1e6) bound the agreement: z is computed from
        // -H^{-1} g, whose rounding is about cond(H) eps |z|, and warm and cold reach the
        // solution along different working-set histories (measured worst 1.3e-9).
        assert!(tally.worst_difference < 1e-8, "{label}: {tally:?}");
        assert!(warm_mean <= cold_mean, "{label}: {tally:?}");
    }
}

/// A small problem `min 1/2 |z - target|^2` (H = I), box `|z_i| <= 1`, one general row.
struct Small {
    h: [[f64; 8]; 8],
    c: [[f64; 8]; 1],
    g: [f64; 8],
    lb: [f64; 8],
    ub: [f64; 8],
    lc: [f64; 1],
    uc: [f64; 1],
}

impl Small {
    fn new() -> Self {
        let mut h = [[0.0; 8]; 8];
        (0..8).for_each(|i| h[i][i] = 1.0);
        Small {
            h,
            c: [[1.0; 8]],
            g: [-3.0, 3.0, -3.0, 3.0, -3.0, 3.0, -3.0, 3.0],
            lb: [-1.0; 8],
            ub: [1.0; 8],
            lc: [f64::NEG_INFINITY],
            uc: [f64::INFINITY],
        }
    }

    fn solve(&self, qp: &mut DenseQp<8, 1>, max_iter: usize) -> QpOutcome {
        qp.solve(&self.g, &self.lb, &self.ub, &self.lc, &self.uc, max_iter)
    }
}

fn small_solver(problem: &Small) -> Box<DenseQp<8, 1>> {
    let mut qp = DenseQp::<8, 1>::new_boxed();
    qp.set_matrices(&problem.h, &problem.c).expect("PD");
    qp
}

#[test]
fn general_row_beyond_reachable_range_is_infeasible() {
    let mut problem = Small::new();
    problem.lc = [8.5]; // sum z_i <= 8 in the box
    let mut qp = small_solver(&problem);
    let outcome = problem.solve(&mut qp, MAX_ITER);
    assert_eq!(outcome.status, QpStatus::Infeasible);
    let in_box = qp.solution().iter().all(|z| z.abs() <= 1.0);
    assert!(in_box, "{:?}", qp.solution());
    // Reachable again: solves (warm from the working set of the infeasible attempt).
    problem.lc = [7.5];
    let outcome = problem.solve(&mut qp, MAX_ITER);
    assert_eq!(outcome.status, QpStatus::Optimal);
    assert!((qp.solution().iter().sum::<f64>() - 7.5).abs() < 1e-12);
}

#[test]
fn contradictory_general_rows_are_infeasible() {
    let mut qp = DenseQp::<2, 2>::new_boxed();
    let h = [[1.0, 0.0], [0.0, 1.0]];
    // z0 + z1 >= 1 and 2 z0 + 2 z1 <= 1.
    qp.set_matrices(&h, &[[1.0, 1.0], [2.0, 2.0]]).expect("PD");
    let free = [f64::NEG_INFINITY, f64::NEG_INFINITY];
    let outcome =
        qp.solve(&[0.0; 2], &free, &[f64::INFINITY; 2], &[1.0, f64::NEG_INFINITY], &[f64::INFINITY, 1.0], MAX_ITER);
    assert_eq!(outcome.status, QpStatus::Infeasible);
}

#[test]
fn invalid_vectors_are_rejected_before_iterating() {
    let problem = Small::new();
    let mut qp = small_solver(&problem);
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::Optimal);
    let solution = *qp.solution();
    type Corruption = fn(&mut Small);
    let cases: [(&str, Corruption, QpStatus); 6] = [
        ("NaN in g", |p| p.g[3] = f64::NAN, QpStatus::NonFinite),
        ("inf in g", |p| p.g[0] = f64::INFINITY, QpStatus::NonFinite),
        ("NaN bound", |p| p.ub[2] = f64::NAN, QpStatus::NonFinite),
        ("NaN general bound", |p| p.lc[0] = f64::NAN, QpStatus::NonFinite),
        ("lb > ub", |p| p.lb[1] = 2.0, QpStatus::Infeasible),
        ("lb = +inf", |p| (p.lb[1], p.ub[1]) = (f64::INFINITY, f64::INFINITY), QpStatus::Infeasible),
    ];
    for (label, corrupt, expected) in cases {
        let mut bad = Small::new();
        corrupt(&mut bad);
        let outcome = bad.solve(&mut qp, MAX_ITER);
        assert_eq!(outcome.status, expected, "{label}");
        assert_eq!(outcome.iterations, 0, "{label}");
        assert_eq!(qp.solution(), &solution, "{label}: solution kept");
    }
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::Optimal);
}

#[test]
fn non_positive_definite_or_non_finite_matrices_are_rejected() {
    let problem = Small::new();
    let mut qp = DenseQp::<8, 1>::new_boxed();
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::NotConvex, "no matrices yet");
    let mut indefinite = problem.h;
    indefinite[4][4] = -1.0;
    assert_eq!(qp.set_matrices(&indefinite, &problem.c), Err(QpStatus::NotConvex));
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::NotConvex);
    let mut singular = problem.h;
    singular[4][4] = 0.0;
    assert_eq!(qp.set_matrices(&singular, &problem.c), Err(QpStatus::NotConvex));
    let mut nan = problem.h;
    nan[0][1] = f64::NAN;
    assert_eq!(qp.set_matrices(&nan, &problem.c), Err(QpStatus::NonFinite));
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::NonFinite);
    let infinite_row = [[f64::INFINITY; 8]];
    assert_eq!(qp.set_matrices(&problem.h, &infinite_row), Err(QpStatus::NonFinite));
    qp.set_matrices(&problem.h, &problem.c).expect("PD again");
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::Optimal);
}

#[test]
fn iteration_cap_returns_max_iterations_with_a_point_in_the_box() {
    let mut problem = Small::new();
    problem.uc = [0.5];
    let mut qp = small_solver(&problem);
    let outcome = problem.solve(&mut qp, 1);
    assert_eq!(outcome.status, QpStatus::MaxIterations);
    assert_eq!(outcome.iterations, 1);
    assert!(qp.solution().iter().all(|z| z.abs() <= 1.0));
    // The cap leaves a usable working set: the next solve continues from it.
    let outcome = problem.solve(&mut qp, MAX_ITER);
    assert_eq!(outcome.status, QpStatus::Optimal);
    qp.cold_start();
    let cold = problem.solve(&mut qp, MAX_ITER);
    assert!(cold.iterations > 1, "{cold:?}");
}

/// Arbitrary data (extreme magnitudes, infinities, NaN, contradictory bounds, tiny caps): never a
/// panic, and `Optimal` only with a finite solution in the box.
#[test]
fn arbitrary_inputs_never_panic() {
    let mut rng = StdRng::seed_from_u64(9);
    let mut qp = DenseQp::<8, 3>::new_boxed();
    let special = [0.0, 1e-300, 1e300, f64::INFINITY, f64::NAN, 1.0];
    let value = |rng: &mut StdRng| {
        if rng.random_bool(0.01) {
            let v = special[rng.random_range(0..special.len())];
            if rng.random_bool(0.5) { v } else { -v }
        } else {
            uniform(rng, -2.0, 2.0)
        }
    };
    for _ in 0..3000 {
        let mut h = [[0.0; 8]; 8];
        let mut c = [[0.0; 8]; 3];
        for (i, row) in h.iter_mut().enumerate() {
            row[i] = 1.0 + uniform(&mut rng, 0.0, 1.0);
        }
        if rng.random_bool(0.3) {
            h.iter_mut().flatten().for_each(|v| *v += value(&mut rng));
        }
        c.iter_mut().flatten().for_each(|v| *v = value(&mut rng));
        let matrices = qp.set_matrices(&h, &c);
        let vector = |rng: &mut StdRng| -> [f64; 8] { std::array::from_fn(|_| value(rng)) };
        let (g, mut lb, mut ub) = (vector(&mut rng), vector(&mut rng), vector(&mut rng));
        let mut lc: [f64; 3] = std::array::from_fn(|_| value(&mut rng));
        let mut uc: [f64; 3] = std::array::from_fn(|_| value(&mut rng));
        if rng.random_bool(0.9) {
            let ordered = |(l, u): (&mut f64, &mut f64)| (*l, *u) = (l.min(*u), l.max(*u));
            lb.iter_mut().zip(&mut ub).for_each(ordered);
            lc.iter_mut().zip(&mut uc).for_each(ordered);
        }
        let outcome = qp.solve(&g, &lb, &ub, &lc, &uc, rng.random_range(0..30));
        if let Err(status) = matrices {
            assert_eq!(outcome.status, status);
        }
        if outcome.status == QpStatus::Optimal {
            for ((z, l), u) in qp.solution().iter().zip(lb).zip(ub) {
                assert!(z.is_finite() && l <= *z && z <= &u, "{z} not in [{l}, {u}]");
            }
        }
    }
}

/// The lower Cholesky factor of the symmetric positive definite `h` (textbook, row by row).
fn cholesky<const N: usize>(h: &[[f64; N]; N]) -> Box<[[f64; N]; N]> {
    let mut l = boxed_matrix::<N, N>();
    for i in 0..N {
        for j in 0..=i {
            let s = h[i][j] - dot(&l[i][..j], &l[j][..j]);
            l[i][j] = if i == j { s.sqrt() } else { s / l[j][j] };
        }
    }
    l
}

/// `set_cholesky(chol(H))` then `solve` gives the solution of `set_matrices(H)` then `solve`,
/// with and without active constraints, cold and warm (re-factoring the working set).
#[test]
fn given_cholesky_factor_solves_like_set_matrices() {
    let mut rng = StdRng::seed_from_u64(21);
    let (mut own, mut given) = (DenseQp::<120, 60>::new_boxed(), DenseQp::<120, 60>::new_boxed());
    let mut worst: f64 = 0.0;
    for rows in [Rows::Dense, Rows::LowerBlockTriangular] {
        for active in [0.0, 0.1, 0.3] {
            let shape = Shape {
                hessian: Hessian::Random,
                rows,
                box_active: active,
                general_active: active,
                weakly_active: 0.0,
            };
            for _ in 0..3 {
                let instance = random_instance::<120, 60>(&mut rng, shape);
                let mut l = cholesky(&instance.h);
                // Entries above the diagonal are ignored.
                l[0][1] = f64::NAN;
                l[3][100] = 1e300;
                own.set_matrices(&instance.h, &instance.c).expect("PD");
                given.set_cholesky(&l, &instance.c).expect("valid factor");
                let (a, b) = (solve(&mut own, &instance), solve(&mut given, &instance));
                assert_eq!((a.status, b.status), (QpStatus::Optimal, QpStatus::Optimal));
                assert_eq!(a.active_constraints, b.active_constraints);
                worst = worst
                    .max(max_difference(own.solution(), given.solution()))
                    .max(max_difference(own.bound_multipliers(), given.bound_multipliers()));
            }
        }
    }
    assert!(worst < 1e-10, "worst difference {worst:e}");
}

/// `set_cholesky_transposed(L^T)` is `set_cholesky(L)`: the same solution and multipliers to
/// the bit, cold and warm; entries below the diagonal of `L^T` are ignored; the same checks.
#[test]
fn transposed_cholesky_factor_is_the_factor() {
    let mut rng = StdRng::seed_from_u64(22);
    let (mut lower, mut transposed) = (DenseQp::<120, 60>::new_boxed(), DenseQp::<120, 60>::new_boxed());
    let shape =
        Shape { hessian: Hessian::Random, rows: Rows::Dense, box_active: 0.2, general_active: 0.2, weakly_active: 0.0 };
    for _ in 0..3 {
        let instance = random_instance::<120, 60>(&mut rng, shape);
        let l = cholesky(&instance.h);
        let mut lt = [[0.0; 120]; 120];
        for (i, row) in l.iter().enumerate() {
            for (j, &value) in row.iter().enumerate().take(i + 1) {
                lt[j][i] = value;
            }
        }
        lt[1][0] = f64::NAN;
        lt[100][3] = 1e300;
        lower.set_cholesky(&l, &instance.c).expect("valid factor");
        transposed.set_cholesky_transposed(&lt, &instance.c).expect("valid factor");
        for _ in 0..2 {
            let (a, b) = (solve(&mut lower, &instance), solve(&mut transposed, &instance));
            assert_eq!((a.status, a.active_constraints), (b.status, b.active_constraints));
            assert!(a.active_constraints > 0);
            assert_eq!(lower.solution(), transposed.solution());
            assert_eq!(lower.bound_multipliers(), transposed.bound_multipliers());
            assert_eq!(lower.general_multipliers(), transposed.general_multipliers());
        }
    }
    let mut lt = [[0.0; 120]; 120];
    (0..120).for_each(|i| lt[i][i] = 1.0);
    let c = [[0.0; 120]; 60];
    assert!(transposed.set_cholesky_transposed(&lt, &c).is_ok());
    lt[4][90] = f64::INFINITY;
    assert_eq!(transposed.set_cholesky_transposed(&lt, &c), Err(QpStatus::NotConvex));
    lt[4][90] = 0.0;
    lt[7][7] = 1e-9;
    assert_eq!(transposed.set_cholesky_transposed(&lt, &c), Err(QpStatus::NotConvex));
}

#[test]
fn invalid_cholesky_factors_are_rejected() {
    let problem = Small::new();
    let mut qp = DenseQp::<8, 1>::new_boxed();
    let identity = problem.h;
    qp.set_cholesky(&identity, &problem.c).expect("L = I");
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::Optimal);
    for (entry, value) in [((4, 4), 0.0), ((4, 4), -1.0), ((4, 4), 1e-9), ((5, 2), f64::NAN), ((7, 7), f64::INFINITY)] {
        let mut l = identity;
        l[entry.0][entry.1] = value;
        assert_eq!(qp.set_cholesky(&l, &problem.c), Err(QpStatus::NotConvex), "{entry:?} = {value}");
        assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::NotConvex);
    }
    assert_eq!(qp.set_cholesky(&identity, &[[f64::NAN; 8]]), Err(QpStatus::NonFinite));
    qp.set_cholesky(&identity, &problem.c).expect("valid again");
    assert_eq!(problem.solve(&mut qp, MAX_ITER).status, QpStatus::Optimal);
}
