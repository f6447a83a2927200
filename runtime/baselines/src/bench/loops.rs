//! The benchmark's closed loops, one function per solver, each timing its steps (and the phases
//! the solver reports) on [`run_with`], and recording, where the solver reports it, whether the
//! step's QP ended with a non-empty working set.
use super::Scenario;
use super::cpu_clock::thread_cpu_us;
use crate::nominal::{LoopResult, Preview, gusts_around, run_with};
use crate::reference::interpreted::InterpretedRti;
use crate::reference::{OcpSpec, PhaseTimes, ReferenceSqp, SparseClarabelRti};
use crate::stats::median;
use mpc_generated::generated::BOUNDED_STATES;
use mpc_generated::{NU, NX, Params, Solver, SolverBounds};
use std::time::Instant;

/// One run of a loop by one solver.
#[derive(Debug, Clone)]
pub struct SolverRun {
    /// What the loop did.
    pub result: LoopResult,
    /// The phases of each step, where the solver reports them (the generated solver: prepare
    /// as `linearize_us`, feedback as `qp_us`, see [`generated`]).
    pub phases: Vec<PhaseTimes>,
    /// Whether each step's QP ended with a non-empty working set.
    pub active: Vec<bool>,
    /// CPU time of the calling thread per step (us), the wall-clock times being in `result`.
    pub cpu_us: Vec<f64>,
}

/// Several runs of a loop, pooled.
#[derive(Debug, Clone)]
pub struct Repeated {
    /// The last run (trajectories, RMSE, failures, activity).
    pub last: SolverRun,
    /// Every timed run's step times and phases, in order.
    pub step_us: Vec<f64>,
    /// us, each step's thread CPU time.
    pub cpu_us: Vec<f64>,
    /// Each step's phases.
    pub phases: Vec<PhaseTimes>,
}

impl Repeated {
    /// Per step, the least CPU time over the timed runs. The loop is deterministic (every run
    /// does the same work at the same step, to the bit), so this is what the step itself costs,
    /// without the preemption and the cache interference of other work on the machine that the
    /// pooled times include.
    pub fn fastest_cpu_per_step(&self) -> Vec<f64> {
        self.cpu_per_step(|times| times.iter().copied().fold(f64::INFINITY, f64::min))
    }

    /// Per step, the median CPU time over the timed runs: the step's typical cost, robust to a
    /// slow spell that hits fewer than half of the runs.
    pub fn median_cpu_per_step(&self) -> Vec<f64> {
        self.cpu_per_step(median)
    }

    /// `statistic` of each step's CPU times over the timed runs.
    fn cpu_per_step(&self, statistic: impl Fn(&[f64]) -> f64) -> Vec<f64> {
        let steps = self.last.cpu_us.len();
        let runs: Vec<&[f64]> = self.cpu_us.chunks_exact(steps.max(1)).collect();
        (0..steps).map(|i| statistic(&runs.iter().map(|run| run[i]).collect::<Vec<_>>())).collect()
    }
}

/// Each of `runs` once as warm-up, then `repetitions` rounds of timed runs, one run of each
/// solver per round, each solver's runs pooled; with 0 repetitions, each solver's one run is
/// the timed one. Interleaving the solvers spreads each one's runs over the whole measurement,
/// so that a slow spell of the machine (they last seconds on a shared VM) falls on all of them
/// alike instead of on one solver's whole sample, and each step's fastest run
/// ([`Repeated::fastest_cpu_per_step`]) is taken from runs seconds apart.
pub fn interleaved(repetitions: usize, runs: &[&dyn Fn() -> SolverRun]) -> Vec<Repeated> {
    let mut pooled: Vec<Repeated> = runs
        .iter()
        .map(|run| Repeated { last: run(), step_us: Vec::new(), cpu_us: Vec::new(), phases: Vec::new() })
        .collect();
    for rep in 0..repetitions.max(1) {
        for (r, run) in pooled.iter_mut().zip(runs) {
            if rep > 0 || repetitions > 0 {
                r.last = run();
            }
            r.step_us.extend_from_slice(&r.last.result.step_us);
            r.cpu_us.extend_from_slice(&r.last.cpu_us);
            r.phases.extend_from_slice(&r.last.phases);
        }
    }
    pooled
}

/// The generated solver's bounds for `spec` (the model file's, with the loop's tilt bound).
pub fn generated_bounds(params: &Params, spec: &OcpSpec) -> SolverBounds {
    let mut b = SolverBounds::from_model(params);
    for (bi, &s) in BOUNDED_STATES.iter().enumerate() {
        b.x_lower[bi] = spec.x_lower[s];
        b.x_upper[bi] = spec.x_upper[s];
    }
    b
}

/// The generated solver, prepare and feedback timed apart (`linearize_us` holds prepare,
/// `qp_us` feedback).
pub fn generated(params: Params, spec: &OcpSpec, sc: &Scenario, duration: f64) -> SolverRun {
    let mut solver = Solver::new(params);
    let bounds_ok = solver.set_bounds(generated_bounds(&params, spec)).is_ok();
    let (mut phases, mut active, mut cpu_us) = (Vec::new(), Vec::new(), Vec::new());
    let result = run_with(params, duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        let cpu = thread_cpu_us();
        let t0 = Instant::now();
        if !bounds_ok || solver.prepare(w, &[0.0; NX]).is_err() {
            solver.reset();
            active.push(false);
            cpu_us.push(thread_cpu_us() - cpu);
            return (mpc_generated::u_hover(&params), true);
        }
        let t1 = Instant::now();
        let report = solver.feedback(x);
        let t2 = Instant::now();
        cpu_us.push(thread_cpu_us() - cpu);
        phases.push(PhaseTimes {
            linearize_us: (t1 - t0).as_secs_f64() * 1e6,
            condense_us: 0.0,
            qp_us: (t2 - t1).as_secs_f64() * 1e6,
        });
        if report.status.is_usable() {
            active.push(report.active_constraints > 0);
            (solver.u0(), false)
        } else {
            active.push(false);
            solver.reset();
            (mpc_generated::u_hover(&params), true)
        }
    });
    SolverRun { result, phases, active, cpu_us }
}

/// The interpreted baseline ([`InterpretedRti`]).
pub fn interpreted(params: Params, spec: &OcpSpec, sc: &Scenario, duration: f64) -> SolverRun {
    let mut solver = InterpretedRti::new(spec).ok();
    let (mut phases, mut active, mut cpu_us) = (Vec::new(), Vec::new(), Vec::new());
    let result = run_with(params, duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        let Some(s) = solver.as_mut() else { return (mpc_generated::u_hover(&params), true) };
        let cpu = thread_cpu_us();
        let step = s.rti_step(x, w, &[0.0; NX]);
        cpu_us.push(thread_cpu_us() - cpu);
        match step {
            Ok(step) => {
                phases.push(step.phases);
                active.push(step.active_constraints > 0);
                (step.u0, false)
            }
            Err(_) => {
                s.reset();
                active.push(false);
                (mpc_generated::u_hover(&params), true)
            }
        }
    });
    SolverRun { result, phases, active, cpu_us }
}

/// clarabel on the sparse QP, updated between steps ([`SparseClarabelRti`]).
pub fn sparse_clarabel(params: Params, spec: &OcpSpec, sc: &Scenario, duration: f64) -> SolverRun {
    let mut solver = SparseClarabelRti::new(spec).ok();
    let (mut phases, mut cpu_us) = (Vec::new(), Vec::new());
    let result = run_with(params, duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        let Some(s) = solver.as_mut() else { return (mpc_generated::u_hover(&params), true) };
        let cpu = thread_cpu_us();
        let step = s.rti_step(x, w, &[0.0; NX]);
        cpu_us.push(thread_cpu_us() - cpu);
        match step {
            Ok(step) => {
                phases.push(step.phases);
                (step.u0, false)
            }
            Err(_) => {
                s.reset();
                (mpc_generated::u_hover(&params), true)
            }
        }
    });
    SolverRun { result, phases, active: Vec::new(), cpu_us }
}

/// The generic reference ([`ReferenceSqp`]).
pub fn generic(params: Params, spec: &OcpSpec, sc: &Scenario, duration: f64) -> SolverRun {
    let mut reference = ReferenceSqp::new(spec.clone());
    let (mut phases, mut cpu_us) = (Vec::new(), Vec::new());
    let result = run_with(params, duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        let cpu = thread_cpu_us();
        let step = reference.rti_step(x, w, &[0.0; NX]);
        cpu_us.push(thread_cpu_us() - cpu);
        match step {
            Ok(s) => {
                phases.push(reference.last_phases());
                (s.u0, false)
            }
            Err(_) => {
                reference.reset();
                (mpc_generated::u_hover(&params), true)
            }
        }
    });
    SolverRun { result, phases, active: Vec::new(), cpu_us }
}

/// Largest difference of the commanded inputs between two runs of one loop.
pub fn max_input_difference(a: &LoopResult, b: &LoopResult) -> f64 {
    a.inputs
        .iter()
        .zip(&b.inputs)
        .map(|(p, q)| (0..NU).map(|i| (p[i] - q[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}
