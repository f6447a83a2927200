//! Side-by-side benchmarks: the generated solver against its baselines, in one process.
//!
//! Every solver flies the same closed loops ([`crate::nominal::run_with`], plant = the
//! hand-written RK4 of the model at Ts, perfect preview, one RTI step per control step) as its
//! own closed loop:
//! - `acados-comparable`: from hover at the origin in `w(t) = 4 + 1.5 sin(0.7 t) + sin(2.3 t +
//!   1)` m/s, the loop of the acados anchors;
//! - `constrained`: 2 m behind the reference in the same gusts around 10 m/s, with the tilt
//!   bound tightened at run time to [`CONSTRAINED_TILT`] rad (`Solver::set_bounds`, the
//!   baselines' `OcpSpec`), below the pitch that the gust peaks need: the tilt rows become active
//!   at the start and again at every gust peak, so constrained steps recur through the loop
//!   instead of only at its start.
//!
//! The solvers ([`loops`]):
//! - `generated`: the generated solver, prepare and feedback timed apart;
//! - `interpreted`: the same algorithm over runtime-sized matrices with the model evaluated by
//!   a tape interpreter ([`crate::reference::interpreted`]): the ratio to it is what code
//!   generation buys;
//! - `sparse_clarabel`: SQP-RTI on the sparse multiple-shooting QP, clarabel at its default
//!   tolerances, set up once and updated between steps ([`crate::reference::sparse_rti`]): the
//!   best generic QP route;
//! - `generic`: the clarity reference ([`crate::reference::ReferenceSqp`]: dual-number
//!   Jacobians, O(N^3) dense condensing into fresh matrices, clarabel rebuilt each step at 1e-12);
//!   it differs from the generated solver in every inner algorithm.
//!
//! The baselines time their phases (linearization, condensing or QP assembly, QP). A step counts
//! as constrained when its QP ends with a non-empty working set (`StepReport::active_constraints`
//! of the generated solver, the interpreted solver's `DenseQp` working set).
//! The generated and the interpreted loops are repeated after a warm-up run, interleaved (one run
//! of each per round, [`loops::interleaved`]), every repetition's steps pooled (medians of one
//! pooled sample, never the best of several); the two clarabel routes run once. The QP alone is timed on one condensed QP of the constrained loop
//! (`bench/qp.rs`).
pub mod counts;
mod cpu_clock;
pub mod loops;
mod qp;

use crate::reference::{OcpSpec, PhaseTimes};
use crate::stats::{median, percentile};
use loops::SolverRun;
use mpc_generated::{NX, Solver};
use serde::Serialize;

/// The tilt bound (rad, |phi| and |theta|) of the `constrained` loop.
pub const CONSTRAINED_TILT: f64 = 0.2;

/// Distribution of per-step times (us).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Timing {
    /// us, the median.
    pub median: f64,
    /// us, the 90th percentile.
    pub p90: f64,
    /// us, the 99th percentile.
    pub p99: f64,
    /// us, the slowest.
    pub max: f64,
    /// Samples.
    pub samples: usize,
}

impl Timing {
    /// The order statistics of `us`.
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

/// The steps whose QP ended with a non-empty working set, and their times (us).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ConstrainedSteps {
    /// Such steps in one run of the loop.
    pub count: usize,
    /// us, the median.
    pub p50: f64,
    /// us, the 99th percentile.
    pub p99: f64,
    /// us, the slowest.
    pub max: f64,
}

impl ConstrainedSteps {
    /// `us` holds whole runs of the loop, `active` one run's activity.
    fn of(us: &[f64], active: &[bool]) -> ConstrainedSteps {
        let times: Vec<f64> = us.iter().zip(active.iter().cycle()).filter_map(|(&t, &a)| a.then_some(t)).collect();
        ConstrainedSteps {
            count: active.iter().filter(|a| **a).count(),
            p50: median(&times),
            p99: percentile(&times, 0.99),
            max: times.iter().copied().fold(f64::NAN, f64::max),
        }
    }
}

/// Medians of the phases (us).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PhaseMedians {
    /// us, linearization.
    pub linearize: f64,
    /// us, condensing.
    pub condense: f64,
    /// us, the QP.
    pub qp: f64,
}

impl PhaseMedians {
    fn of(phases: &[PhaseTimes]) -> PhaseMedians {
        let pick = |f: fn(&PhaseTimes) -> f64| median(&phases.iter().map(f).collect::<Vec<_>>());
        PhaseMedians { linearize: pick(|p| p.linearize_us), condense: pick(|p| p.condense_us), qp: pick(|p| p.qp_us) }
    }
}

/// One baseline on one loop.
#[derive(Debug, Clone, Serialize)]
pub struct BaselineBench {
    /// Wall-clock time per step.
    pub timing: Timing,
    /// The thread's CPU time per step (the wall-clock time less any wait while preempted).
    pub cpu: Timing,
    /// Its phases' medians.
    pub phases: PhaseMedians,
    /// m, the loop's x RMSE.
    pub x_rmse: f64,
    /// Steps that failed.
    pub failures: usize,
    /// Largest |u0 - u0 generated| over the loop.
    pub max_u0_difference: f64,
    /// Its steps with a non-empty working set (CPU time), where it reports its QP's working set
    /// (the interpreted baseline).
    pub constrained_steps_cpu: Option<ConstrainedSteps>,
    /// Its median over the generated solver's, wall-clock and CPU time.
    pub ratio_to_generated: f64,
    /// Its median CPU time over the generated solver's.
    pub cpu_ratio_to_generated: f64,
}

/// One closed loop, every solver.
#[derive(Debug, Clone, Serialize)]
pub struct LoopBench {
    /// The loop's name.
    pub name: &'static str,
    /// Control steps.
    pub steps: usize,
    /// The generated solver's wall-clock and CPU time per step.
    pub generated: Timing,
    /// The generated solver's CPU time per step.
    pub generated_cpu: Timing,
    /// RTI phases of the generated solver (medians, us).
    pub prepare_us: f64,
    /// us, the generated solver's median feedback phase.
    pub feedback_us: f64,
    /// The generated solver's steps with a non-empty working set: wall-clock and CPU time.
    pub constrained_steps: ConstrainedSteps,
    /// The generated solver's CPU time on the constrained steps.
    pub constrained_steps_cpu: ConstrainedSteps,
    /// Per step, the least CPU time of the generated solver over the timed repetitions
    /// ([`loops::Repeated::fastest_cpu_per_step`]: the step's own cost, without the machine's
    /// interference), then its distribution over the steps of one run: all steps, and those
    /// with a non-empty working set.
    pub generated_fastest_of_repetitions: Timing,
    /// The same, each step's fastest repetition.
    pub constrained_steps_fastest_of_repetitions: ConstrainedSteps,
    /// The same with each step's median CPU time over the repetitions
    /// ([`loops::Repeated::median_cpu_per_step`]).
    pub generated_median_of_repetitions: Timing,
    /// The same, each step's median repetition.
    pub constrained_steps_median_of_repetitions: ConstrainedSteps,
    /// m, the generated solver's x RMSE.
    pub x_rmse_generated: f64,
    /// Steps of the generated solver that failed.
    pub failures_generated: usize,
    /// The interpreted solver (absent with `--generated-only`).
    pub interpreted: Option<BaselineBench>,
    /// The sparse clarabel route.
    pub sparse_clarabel: Option<BaselineBench>,
    /// The generic reference.
    pub generic: Option<BaselineBench>,
}

/// The QP alone, on one condensed QP.
#[derive(Debug, Clone, Serialize)]
pub struct QpBench {
    /// Linearization: N calls of the generated `dynamics_jac` (us).
    pub linearize_us: f64,
    /// The dense QP's matrix phase with the Riccati factor given (`set_cholesky_transposed`, us).
    pub factorize_us: f64,
    /// The dense QP's own factorization of the same Hessian (`set_matrices`, us).
    pub dense_cholesky_us: f64,
    /// Vector phase of the dense QP, cold and warm (us).
    pub solve_cold_us: f64,
    /// us, a warm solve after new matrices.
    pub solve_warm_us: f64,
    /// Vector phase, warm, after new matrices: the working set re-factored first (us; the
    /// median of matrix phase + solve less the matrix phase's median).
    pub solve_refactored_us: f64,
    /// Constraints active at the solution.
    pub active_constraints: usize,
    /// clarabel on the same condensed QP, setup + solve (us).
    pub clarabel_condensed_us: f64,
    /// clarabel on the sparse (uncondensed, multiple-shooting) QP of the same iterate: setup and
    /// solve (us).
    pub clarabel_sparse_setup_us: f64,
    /// us, clarabel on the sparse QP of the same iterate.
    pub clarabel_sparse_solve_us: f64,
    /// max |z_dense - z_clarabel|.
    pub max_solution_difference: f64,
}

/// The cost floor: operations of one step against the machine's peak.
#[derive(Debug, Clone, Serialize)]
pub struct CostFloor {
    /// Operations of one unconstrained RTI step ([`mpc_generated::flops::rti_step`]).
    pub ops_prepare: usize,
    /// Floating-point operations of the feedback phase.
    pub ops_feedback: usize,
    /// Operations / median step time of the first loop (GFLOP/s).
    pub achieved_gflops: f64,
    /// One core's double-precision peak: clock x FMA lanes x 2 x 2 FMA units (see
    /// [`machine_peak`]); `None` where /proc/cpuinfo does not tell.
    pub peak_gflops_one_core: Option<f64>,
    /// The processor's name.
    pub cpu: String,
    /// Bytes held by one generated solver.
    pub solver_memory_bytes: usize,
}

/// All results of `windmpc bench`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Each loop's figures.
    pub loops: Vec<LoopBench>,
    /// The QP alone.
    pub qp: Option<QpBench>,
    /// The operation counts.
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
    /// Timed repetitions of the generated and interpreted loops (after one warm-up run).
    pub repetitions: usize,
    /// Repetitions of each QP timing.
    pub qp_repetitions: usize,
    /// Only the generated solver (the baselines and the QP timings are skipped; for the scaling
    /// table).
    pub generated_only: bool,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig { duration: 70.0, repetitions: 5, qp_repetitions: 200, generated_only: false }
    }
}

/// One benchmark loop: start, mean wind, and the tilt bound if the loop tightens it.
#[derive(Debug, Clone, Copy)]
pub struct Scenario {
    /// The loop's name.
    pub name: &'static str,
    /// The initial state.
    pub x0: [f64; NX],
    /// m/s, the mean headwind of its gusts.
    pub mean_wind: f64,
    /// |phi|, |theta| bound (rad) replacing the model file's, when set.
    pub tilt_bound: Option<f64>,
}

/// The benchmark loops.
pub const SCENARIOS: [Scenario; 2] = [
    Scenario { name: "acados-comparable", x0: [0.0; NX], mean_wind: 4.0, tilt_bound: None },
    Scenario {
        name: "constrained",
        x0: [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        mean_wind: 10.0,
        tilt_bound: Some(CONSTRAINED_TILT),
    },
];

impl Scenario {
    /// The OCP of this loop: `spec` with the loop's tilt bound on phi and theta (states 6, 7)
    /// where the model bounds them (the generated solver can bound only the states its model
    /// file bounds; a model without tilt bounds keeps none).
    pub fn spec(&self, spec: &OcpSpec) -> OcpSpec {
        let mut s = spec.clone();
        if let Some(t) = self.tilt_bound {
            for i in [6, 7] {
                if s.x_lower[i].is_finite() || s.x_upper[i].is_finite() {
                    s.x_lower[i] = -t;
                    s.x_upper[i] = t;
                }
            }
        }
        s
    }
}

/// Runs every benchmark; `progress` is told the name of each stage as it starts.
pub fn run(spec: &OcpSpec, config: &BenchConfig, mut progress: impl FnMut(&str)) -> BenchReport {
    let params = spec.params;
    let mut loops = Vec::new();
    for sc in &SCENARIOS {
        let sc_spec = sc.spec(spec);
        let generated_run = || loops::generated(params, &sc_spec, sc, config.duration);
        let interpreted_run = || loops::interpreted(params, &sc_spec, sc, config.duration);
        let mut side_by_side: Vec<&dyn Fn() -> SolverRun> = vec![&generated_run];
        if !config.generated_only {
            side_by_side.push(&interpreted_run);
        }
        progress(&format!("{}: generated solver{}", sc.name, if config.generated_only { "" } else { ", interpreted" }));
        let mut pooled = loops::interleaved(config.repetitions, &side_by_side);
        let interpreted = if config.generated_only { None } else { pooled.pop() };
        let Some(generated) = pooled.pop() else {
            continue; // (One pooled result per solver: not reached.)
        };
        let (g, g_cpu) = (Timing::of(&generated.step_us), Timing::of(&generated.cpu_us));
        let (fastest, typical) = (generated.fastest_cpu_per_step(), generated.median_cpu_per_step());
        let baseline = |r: loops::Repeated| {
            let (timing, cpu) = (Timing::of(&r.step_us), Timing::of(&r.cpu_us));
            BaselineBench {
                timing,
                cpu,
                constrained_steps_cpu: (!r.last.active.is_empty())
                    .then(|| ConstrainedSteps::of(&r.cpu_us, &r.last.active)),
                phases: PhaseMedians::of(&r.phases),
                x_rmse: r.last.result.rmse[0],
                failures: r.last.result.failures,
                max_u0_difference: loops::max_input_difference(&generated.last.result, &r.last.result),
                ratio_to_generated: timing.median / g.median,
                cpu_ratio_to_generated: cpu.median / g_cpu.median,
            }
        };
        let mut once = |label: &str, run: &dyn Fn() -> SolverRun| {
            if config.generated_only {
                return None;
            }
            progress(&format!("{}: {label}", sc.name));
            loops::interleaved(0, &[run]).pop().map(baseline)
        };
        let sparse_clarabel =
            once("sparse clarabel", &|| loops::sparse_clarabel(params, &sc_spec, sc, config.duration));
        let generic = once("generic reference", &|| loops::generic(params, &sc_spec, sc, config.duration));
        let interpreted = interpreted.map(baseline);
        loops.push(LoopBench {
            name: sc.name,
            steps: generated.last.result.step_us.len(),
            generated: g,
            generated_cpu: g_cpu,
            prepare_us: median(&generated.phases.iter().map(|p| p.linearize_us).collect::<Vec<_>>()),
            feedback_us: median(&generated.phases.iter().map(|p| p.qp_us).collect::<Vec<_>>()),
            constrained_steps: ConstrainedSteps::of(&generated.step_us, &generated.last.active),
            constrained_steps_cpu: ConstrainedSteps::of(&generated.cpu_us, &generated.last.active),
            generated_fastest_of_repetitions: Timing::of(&fastest),
            constrained_steps_fastest_of_repetitions: ConstrainedSteps::of(&fastest, &generated.last.active),
            generated_median_of_repetitions: Timing::of(&typical),
            constrained_steps_median_of_repetitions: ConstrainedSteps::of(&typical, &generated.last.active),
            x_rmse_generated: generated.last.result.rmse[0],
            failures_generated: generated.last.result.failures,
            interpreted,
            sparse_clarabel,
            generic,
        });
    }
    let qp = if config.generated_only {
        None
    } else {
        progress("QP alone");
        Some(qp::qp_bench(spec, params, config))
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
