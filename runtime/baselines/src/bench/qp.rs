//! One step's phases and the QP alone, on the first condensed QP of the constrained loop with an
//! active constraint: the dense QP (cold and warm) against clarabel on the same condensed QP and
//! on the sparse QP of the same iterate.
use super::{BenchConfig, QpBench, SCENARIOS, Scenario};
use crate::nominal::{Preview, gusts_around, run_with};
use crate::reference::{OcpSpec, solve_dense_qp, solve_sparse_subproblem};
use crate::stats::median;
use mpc_generated::generated::dynamics_jac;
use mpc_generated::qp::DenseQp;
use mpc_generated::{N, NC, NU, NV, NX, Params, Solver};
use nalgebra::DMatrix;
use std::time::Instant;

/// Times the phases of one step and the QP against clarabel on the first condensed QP of the
/// constrained loop with an active constraint.
pub(super) fn qp_bench(spec: &OcpSpec, params: Params, config: &BenchConfig) -> QpBench {
    let sc: &Scenario = &SCENARIOS[1];
    let spec = &sc.spec(spec);
    let mut solver = Solver::new(params);
    let _ = solver.set_bounds(super::loops::generated_bounds(&params, spec));
    let mut last_wind = [0.0; N + 1];
    let mut last_x = [0.0; NX];
    let mut captured = false;
    run_with(params, 2.0, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        if !captured {
            let report = solver.rti_step(x, w, &[0.0; NX]);
            last_wind = *w;
            last_x = *x;
            // Keep the first QP with an active constraint (the constrained loop's start).
            captured = report.qp_iterations > 0;
        }
        (solver.u0(), false)
    });
    let qp = solver.condensed_qp();
    let hessian = qp.hessian();
    let reps = config.qp_repetitions.max(1);

    let (mut a, mut b) = ([[0.0; NX]; NX], [[0.0; NU]; NX]);
    let lin = time_median(reps, || {
        for j in 0..N {
            std::hint::black_box(dynamics_jac(
                &solver.states()[j],
                &solver.inputs()[j],
                last_wind[j],
                &params,
                &mut a,
                &mut b,
            ));
            std::hint::black_box((&mut a, &mut b));
        }
    });
    let mut dense: Box<DenseQp<NV, NC>> = DenseQp::new_boxed();
    let factorize = time_median(reps, || {
        let _ = dense.set_cholesky_transposed(qp.lt, qp.c);
    });
    let dense_cholesky = time_median(reps, || {
        let _ = dense.set_matrices(&hessian, qp.c);
    });
    let _ = dense.set_cholesky_transposed(qp.lt, qp.c);
    let cold = time_median(reps, || {
        dense.cold_start();
        std::hint::black_box(dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200));
    });
    let outcome = dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200);
    let warm = time_median(reps, || {
        std::hint::black_box(dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200));
    });
    // New matrices (the same ones, set again), then the warm solve: it re-factors the working
    // set, as the solve of every RTI step with an active constraint does.
    let refactored = time_median(reps, || {
        let _ = dense.set_cholesky_transposed(qp.lt, qp.c);
        std::hint::black_box(dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200));
    }) - factorize;
    let h = DMatrix::from_fn(NV, NV, |i, j| hessian[i][j]);
    let c = DMatrix::from_fn(NC, NV, |i, j| qp.c[i][j]);
    let clarabel_reps = (reps / 10).max(3);
    let mut z = Vec::new();
    let clarabel = time_median(clarabel_reps, || {
        if let Ok(s) = solve_dense_qp(&h, qp.g, qp.lb, qp.ub, &c, qp.lc, qp.uc) {
            z = s.z;
        }
    });
    let (mut sparse_setup, mut sparse_solve) = (Vec::new(), Vec::new());
    for _ in 0..clarabel_reps {
        if let Ok(step) =
            solve_sparse_subproblem(spec, solver.states(), solver.inputs(), &last_wind, &last_x, &[0.0; NX])
        {
            sparse_setup.push(step.setup_us);
            sparse_solve.push(step.solve_us);
        }
    }
    let max_solution_difference = dense
        .solution()
        .iter()
        .zip(&z)
        .map(|(p, q)| (p - q).abs())
        .fold(if z.len() == NV { 0.0 } else { f64::NAN }, f64::max);
    QpBench {
        linearize_us: lin,
        factorize_us: factorize,
        dense_cholesky_us: dense_cholesky,
        solve_cold_us: cold,
        solve_warm_us: warm,
        solve_refactored_us: refactored,
        active_constraints: outcome.active_constraints,
        clarabel_condensed_us: clarabel,
        clarabel_sparse_setup_us: median(&sparse_setup),
        clarabel_sparse_solve_us: median(&sparse_solve),
        max_solution_difference,
    }
}

/// Median wall-clock time of `f` over `reps` calls (us).
fn time_median(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut us = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t = Instant::now();
        f();
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    median(&us)
}
