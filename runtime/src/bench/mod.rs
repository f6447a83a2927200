//! Side-by-side benchmarks: the generated solver against the generic reference, in one process.
//!
//! Both solvers run the same closed loops ([`crate::sim::nominal::run_with`], plant = the
//! hand-written RK4 of the model at Ts, perfect preview, one RTI step per control step):
//! - `acados-comparable`: 70 s (2100 steps) from hover at the origin in
//!   `w(t) = 4 + 1.5 sin(0.7 t) + sin(2.3 t + 1)` m/s, the loop of the acados anchors;
//! - `constrained`: 2 m behind the reference (downwind) in 10 m/s of headwind with the same gusts, so rate and tilt
//!   bounds become active.
//!
//! Each loop runs as its own closed loop per solver; since the algorithms are the same, their
//! inputs must agree step by step (the largest |u0 difference| is reported). Times are
//! wall-clock per control step; the generated loop is repeated and the first run discarded as
//! warm-up. The QP alone is timed on the condensed QP of one step of the constrained loop.
use crate::reference::{OcpSpec, ReferenceSqp, solve_dense_qp, solve_sparse_subproblem};
use crate::sim::nominal::{LoopResult, Preview, gusts_around, median, percentile, run_with};
use mpc_generated::generated::dynamics_jac;
use mpc_generated::qp::DenseQp;
use mpc_generated::{N, NC, NU, NV, NX, Params, Solver};
use nalgebra::DMatrix;
use serde::Serialize;
use std::time::Instant;

/// Distribution of per-step times (us).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Timing {
    pub median: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
    pub samples: usize,
}

impl Timing {
    pub fn of(us: &[f64]) -> Timing {
        Timing {
            median: median(us),
            p90: percentile(us, 0.9),
            p99: percentile(us, 0.99),
            max: us.iter().copied().fold(f64::NAN, f64::max),
            samples: us.len(),
        }
    }
}

/// One closed loop, both solvers.
#[derive(Debug, Clone, Serialize)]
pub struct LoopBench {
    pub name: &'static str,
    pub steps: usize,
    pub generated: Timing,
    pub generic: Timing,
    /// RTI phases of the generated solver (medians, us).
    pub prepare_us: f64,
    pub feedback_us: f64,
    pub x_rmse_generated: f64,
    pub x_rmse_generic: f64,
    /// Largest |u0 generated - u0 generic| over the loop.
    pub max_u0_difference: f64,
    pub failures_generated: usize,
    pub failures_generic: usize,
    pub speedup_vs_generic: f64,
}

/// The QP alone, on one condensed QP.
#[derive(Debug, Clone, Serialize)]
pub struct QpBench {
    /// Linearization: N calls of the generated `dynamics_jac` (us).
    pub linearize_us: f64,
    /// The dense QP's matrix phase with the Riccati factor given (`set_cholesky`, us).
    pub factorize_us: f64,
    /// The dense QP's own factorization of the same Hessian (`set_matrices`, us).
    pub dense_cholesky_us: f64,
    /// Vector phase of the dense QP, cold and warm (us).
    pub solve_cold_us: f64,
    pub solve_warm_us: f64,
    pub active_constraints: usize,
    /// clarabel on the same condensed QP, setup + solve (us).
    pub clarabel_condensed_us: f64,
    /// clarabel on the sparse (uncondensed, multiple-shooting) QP of the same iterate: setup and
    /// solve (us).
    pub clarabel_sparse_setup_us: f64,
    pub clarabel_sparse_solve_us: f64,
    /// max |z_dense - z_clarabel|.
    pub max_solution_difference: f64,
}

/// The cost floor: operations of one step against the machine's peak.
#[derive(Debug, Clone, Serialize)]
pub struct CostFloor {
    /// Operations of one unconstrained RTI step ([`mpc_generated::flops::rti_step`]).
    pub ops_prepare: usize,
    pub ops_feedback: usize,
    /// Operations / median step time of the first loop (GFLOP/s).
    pub achieved_gflops: f64,
    /// One core's double-precision peak: clock x FMA lanes x 2 x 2 FMA units (see
    /// [`machine_peak`]); `None` where /proc/cpuinfo does not tell.
    pub peak_gflops_one_core: Option<f64>,
    pub cpu: String,
    /// Bytes held by one generated solver.
    pub solver_memory_bytes: usize,
}

/// All results of `windmpc bench`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub loops: Vec<LoopBench>,
    pub qp: Option<QpBench>,
    pub cost_floor: CostFloor,
}

/// One core's peak double-precision GFLOP/s from /proc/cpuinfo: `MHz x lanes x 2 (FMA) x 2
/// (FMA units)`, lanes 8 with AVX-512, 4 with AVX2, 2 otherwise (x86); the CPU's name.
pub fn machine_peak() -> (Option<f64>, String) {
    let Ok(info) = std::fs::read_to_string("/proc/cpuinfo") else { return (None, "unknown".into()) };
    let field = |name: &str| {
        info.lines().find(|l| l.starts_with(name)).and_then(|l| l.split_once(':')).map(|(_, v)| v.trim().to_string())
    };
    let cpu = field("model name").unwrap_or_else(|| "unknown".into());
    let flags = field("flags").unwrap_or_default();
    let lanes = if flags.split(' ').any(|f| f == "avx512f") {
        8.0
    } else if flags.split(' ').any(|f| f == "avx2") {
        4.0
    } else {
        2.0
    };
    let mhz = field("cpu MHz").and_then(|v| v.parse::<f64>().ok());
    (mhz.map(|m| m * 1e-3 * lanes * 2.0 * 2.0), cpu)
}

/// Settings of a run.
#[derive(Debug, Clone, Copy)]
pub struct BenchConfig {
    /// Simulated seconds per loop.
    pub duration: f64,
    /// Timed repetitions of the generated loop (after one warm-up run).
    pub repetitions: usize,
    /// Repetitions of each QP timing.
    pub qp_repetitions: usize,
    /// Only the generated solver (the generic loops and the clarabel QP are skipped; for the
    /// scaling table).
    pub generated_only: bool,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig { duration: 70.0, repetitions: 5, qp_repetitions: 200, generated_only: false }
    }
}

struct Scenario {
    name: &'static str,
    x0: [f64; NX],
    mean_wind: f64,
}

const SCENARIOS: [Scenario; 2] = [
    Scenario { name: "acados-comparable", x0: [0.0; NX], mean_wind: 4.0 },
    Scenario { name: "constrained", x0: [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], mean_wind: 10.0 },
];

/// Runs every benchmark; `progress` is told the name of each stage as it starts.
pub fn run(spec: &OcpSpec, config: &BenchConfig, mut progress: impl FnMut(&str)) -> BenchReport {
    let params =
        Params { mass: spec.params.mass, drag_area: spec.params.drag_area, air_density: spec.params.air_density };
    let mut loops = Vec::new();
    for sc in &SCENARIOS {
        progress(&format!("{}: generated solver", sc.name));
        let mut prepare = Vec::new();
        let mut feedback = Vec::new();
        let mut generated_us = Vec::new();
        let mut generated = None;
        for rep in 0..=config.repetitions {
            let (r, p, f) = generated_loop(params, sc, config.duration);
            if rep > 0 {
                generated_us.extend_from_slice(&r.step_us);
                prepare.extend(p);
                feedback.extend(f);
            }
            generated = Some(r);
        }
        let generated = generated.expect("at least one run");
        progress(&format!("{}: generic reference", sc.name));
        let mut reference = ReferenceSqp::new(spec.clone());
        let mut failures_generic = 0;
        let generic_duration = if config.generated_only { 0.0 } else { config.duration };
        let generic =
            run_with(params, generic_duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
                match reference.rti_step(x, w, &[0.0; NX]) {
                    Ok(s) => (s.u0, false),
                    Err(_) => {
                        failures_generic += 1;
                        reference.reset();
                        (params.u_hover(), true)
                    }
                }
            });
        let max_u0_difference = max_input_difference(&generated, &generic);
        let (g, r) = (Timing::of(&generated_us), Timing::of(&generic.step_us));
        loops.push(LoopBench {
            name: sc.name,
            steps: generated.step_us.len(),
            generated: g,
            generic: r,
            prepare_us: median(&prepare),
            feedback_us: median(&feedback),
            x_rmse_generated: generated.rmse[0],
            x_rmse_generic: generic.rmse[0],
            max_u0_difference,
            failures_generated: generated.failures,
            failures_generic,
            speedup_vs_generic: r.median / g.median,
        });
    }
    let qp = if config.generated_only {
        None
    } else {
        progress("QP alone");
        Some(qp_bench(spec, params, config))
    };
    let ops = mpc_generated::flops::rti_step();
    let (peak, cpu) = machine_peak();
    let cost_floor = CostFloor {
        ops_prepare: ops.prepare,
        ops_feedback: ops.feedback,
        achieved_gflops: ops.total() as f64 / (loops[0].generated.median * 1e3),
        peak_gflops_one_core: peak,
        cpu,
        solver_memory_bytes: Solver::memory_bytes(),
    };
    BenchReport { loops, qp, cost_floor }
}

/// The generated loop with prepare and feedback timed apart.
fn generated_loop(params: Params, sc: &Scenario, duration: f64) -> (LoopResult, Vec<f64>, Vec<f64>) {
    let mut solver = Solver::new(params);
    let (mut prepare, mut feedback) = (Vec::new(), Vec::new());
    let r = run_with(params, duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        let t0 = Instant::now();
        if solver.prepare(w, &[0.0; NX]).is_err() {
            solver.reset();
            return (params.u_hover(), true);
        }
        let t1 = Instant::now();
        let report = solver.feedback(x);
        let t2 = Instant::now();
        prepare.push((t1 - t0).as_secs_f64() * 1e6);
        feedback.push((t2 - t1).as_secs_f64() * 1e6);
        if report.status.is_usable() {
            (solver.u0(), false)
        } else {
            solver.reset();
            (params.u_hover(), true)
        }
    });
    (r, prepare, feedback)
}

/// Largest difference of the commanded inputs between two runs of one loop.
fn max_input_difference(a: &LoopResult, b: &LoopResult) -> f64 {
    a.inputs
        .iter()
        .zip(&b.inputs)
        .map(|(p, q)| (0..NU).map(|i| (p[i] - q[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}

/// Times the phases of one step and the QP against clarabel on the first condensed QP of the
/// constrained loop with an active constraint.
fn qp_bench(spec: &OcpSpec, params: Params, config: &BenchConfig) -> QpBench {
    let sc = &SCENARIOS[1];
    let mut solver = Solver::new(params);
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
        let _ = dense.set_cholesky(qp.l, qp.c);
    });
    let dense_cholesky = time_median(reps, || {
        let _ = dense.set_matrices(&hessian, qp.c);
    });
    let _ = dense.set_cholesky(qp.l, qp.c);
    let cold = time_median(reps, || {
        dense.cold_start();
        std::hint::black_box(dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200));
    });
    let outcome = dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200);
    let warm = time_median(reps, || {
        std::hint::black_box(dense.solve(qp.g, qp.lb, qp.ub, qp.lc, qp.uc, 200));
    });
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
