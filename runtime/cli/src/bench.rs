//! `windmpc bench [--json F]`: the generated solver against the generic reference, side by side
//! in one process (see [`windmpc_baselines::bench`] for what is measured); `--load`: the flight
//! loop's step time under load ([`crate::bench_load`]).
use anyhow::Context;
use std::path::PathBuf;
use windmpc_baselines::bench::{self, BaselineBench, BenchConfig, Timing};
use windmpc_baselines::reference::OcpSpec;

/// Arguments of `windmpc bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Also write the results as JSON (`rti_step_us.generated/interpreted/sparse_clarabel/generic`
    /// with median, p90, p99, max on the acados-comparable loop; `speedup_vs_*`; every loop with
    /// its phases, `constrained_steps: {count, p50, p99, max}` and, per step the fastest of the
    /// repetitions, `generated_fastest_of_repetitions` and
    /// `constrained_steps_fastest_of_repetitions` (`*_median_of_repetitions`: each step's median
    /// of the repetitions); the QP figures).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Simulated seconds per closed loop (2100 steps at 70 s).
    #[arg(long, default_value_t = 70.0)]
    pub duration: f64,
    /// Timed repetitions of the generated and interpreted loops (after one warm-up run).
    #[arg(long, default_value_t = 5)]
    pub repetitions: usize,
    /// Only the generated solver (no baselines, no QP timings): for the scaling table.
    #[arg(long)]
    pub generated_only: bool,
    /// Count instead of timing: floating-point operations and (where the CPU's counters can be
    /// read: perf_event_open, as on the Pi 4) instructions and cycles per RTI step of the
    /// generated solver on the acados-comparable loop, with the estimated Cortex-A72 step time
    /// (see windmpc_baselines::bench::counts). `--duration` sets the loop's length.
    #[arg(long)]
    pub counts: bool,
    /// Timing under load instead: the flight loop's step time in real time at the model's rate,
    /// idle, beside CPU-bound threads, with a stalling log writer, and both (see
    /// `bench_load`): p50 / p99 / max and deadline misses per hour.
    #[arg(long)]
    pub load: bool,
    /// With `--load`: exit non-zero when one of the table's targets fails: a tick's work reaching
    /// the deadline in any condition (a stalled log writer reaching the tick), or the stalling
    /// writer slowing the other ticks (p99 against the same load with a sink, over 3x).
    #[arg(long, requires = "load")]
    pub check: bool,
    /// Wall-clock seconds per `--load` condition.
    #[arg(long, default_value_t = 60.0)]
    pub load_seconds: f64,
    /// Model file the generic reference reads (must be the one the solver was generated from).
    #[arg(long, default_value = "models/s500.toml")]
    pub model: PathBuf,
}

/// The times of one table row: wall-clock, then CPU time.
struct Times<'a> {
    wall: &'a Timing,
    cpu: &'a Timing,
    ratio: f64,
    cpu_ratio: f64,
}

/// One table row: times, accuracy, ratios, phases.
fn row(name: &str, solver: &str, t: &Times, rmse: f64, diff: Option<f64>, phases: &str) {
    let diff = diff.map_or("-".to_string(), |d| format!("{d:.1e}"));
    println!(
        "{name:<18} {solver:<16} {:>8.1} {:>8.1} {:>8.1} | {:>8.1} {:>8.1} {:>8.1} | {:>8.5} {:>8} {:>6.1}x {:>6.1}x  {phases}",
        t.wall.median, t.wall.p99, t.wall.max, t.cpu.median, t.cpu.p99, t.cpu.max, rmse, diff, t.ratio, t.cpu_ratio
    );
}

fn baseline_row(solver: &str, b: &Option<BaselineBench>) {
    if let Some(b) = b {
        let p = &b.phases;
        let phases = format!(
            "linearize {:.1} + condense {:.1} + QP {:.1}{}",
            p.linearize,
            p.condense,
            p.qp,
            if b.failures > 0 { format!(", {} failures", b.failures) } else { String::new() }
        );
        let t =
            Times { wall: &b.timing, cpu: &b.cpu, ratio: b.ratio_to_generated, cpu_ratio: b.cpu_ratio_to_generated };
        row("", solver, &t, b.x_rmse, Some(b.max_u0_difference), &phases);
        if let Some(k) = &b.constrained_steps_cpu {
            println!(
                "{:<18} {solver}, steps with a non-empty working set: {}; CPU p50 {:.1} p99 {:.1} max {:.1}",
                "", k.count, k.p50, k.p99, k.max
            );
        }
    }
}

pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.duration > 0.0 && args.duration.is_finite(),
        "--duration must be > 0 s, got {}",
        args.duration
    );
    let model = windmpc_model::Model::load(&args.model)?;
    anyhow::ensure!(
        windmpc_model::fnv1a64(&std::fs::read_to_string(&args.model)?)
            == u64::from_str_radix(mpc_generated::generated::MODEL_HASH, 16)?,
        "{} is not the model the solver was generated from ({}); rebuild with WINDMPC_MODEL={}",
        args.model.display(),
        mpc_generated::generated::MODEL_FILE,
        args.model.display()
    );
    if args.load {
        let results = crate::bench_load::run(&model, args.load_seconds)?;
        let targets = crate::bench_load::targets(&results);
        if let Some(path) = &args.json {
            let json = serde_json::json!({
                "load": results,
                "targets": targets,
                "model": mpc_generated::generated::MODEL_FILE,
            });
            std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        let failed: Vec<&str> = targets.iter().filter(|t| !t.pass).map(|t| t.name.as_str()).collect();
        anyhow::ensure!(!args.check || failed.is_empty(), "timing under load: targets failed: {}", failed.join("; "));
        return Ok(());
    }
    let spec = OcpSpec::from_model(&model);
    if args.counts {
        return counts(args, &spec);
    }
    let config = BenchConfig {
        duration: args.duration,
        repetitions: args.repetitions,
        generated_only: args.generated_only,
        ..BenchConfig::default()
    };
    #[cfg(feature = "simulator")]
    let report = {
        let bar = indicatif::ProgressBar::new_spinner();
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        let report = bench::run(&spec, &config, |stage| bar.set_message(stage.to_string()));
        bar.finish_and_clear();
        report
    };
    // The lean onboard build links no progress bar: the stages go to stderr.
    #[cfg(not(feature = "simulator"))]
    let report = bench::run(&spec, &config, |stage| eprintln!("{stage}"));

    println!(
        "per control step, us: wall-clock | CPU time of the thread (generated, interpreted: {} timed runs after a warm-up, pooled; sparse clarabel, generic: one run); ratios of the medians to the generated solver's",
        config.repetitions
    );
    println!(
        "{:<18} {:<16} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>7} {:>7}  phases (medians, wall-clock)",
        "loop", "solver", "median", "p99", "max", "median", "p99", "max", "x RMSE m", "max|du0|", "ratio", "cpu"
    );
    for l in &report.loops {
        let split = format!("prepare {:.1} + feedback {:.1}", l.prepare_us, l.feedback_us);
        let t = Times { wall: &l.generated, cpu: &l.generated_cpu, ratio: 1.0, cpu_ratio: 1.0 };
        row(l.name, "generated", &t, l.x_rmse_generated, None, &split);
        baseline_row("interpreted", &l.interpreted);
        baseline_row("sparse clarabel", &l.sparse_clarabel);
        baseline_row("generic", &l.generic);
        let (c, k) = (&l.constrained_steps, &l.constrained_steps_cpu);
        println!(
            "{:<18} generated, steps with a non-empty working set: {} of {}; wall p50 {:.1} p99 {:.1} max {:.1} | CPU p50 {:.1} p99 {:.1} max {:.1}; failures {}",
            "", c.count, l.steps, c.p50, c.p99, c.max, k.p50, k.p99, k.max, l.failures_generated
        );
        let per_step = [
            ("fastest", &l.generated_fastest_of_repetitions, &l.constrained_steps_fastest_of_repetitions),
            ("median", &l.generated_median_of_repetitions, &l.constrained_steps_median_of_repetitions),
        ];
        for (statistic, f, fc) in per_step {
            println!(
                "{:<18} generated, each step's {statistic} CPU time of the {} runs: median {:.1} p99 {:.1} max {:.1}; steps with a working set p50 {:.1} p99 {:.1} max {:.1}",
                "",
                config.repetitions.max(1),
                f.median,
                f.p99,
                f.max,
                fc.p50,
                fc.p99,
                fc.max
            );
        }
    }
    if let Some(q) = &report.qp {
        println!(
            "one step's phases and the QP alone (constrained loop, {} active constraints), us:",
            q.active_constraints
        );
        println!(
            "  linearize (N x dynamics_jac) {:.1}, QP matrix phase with the Riccati factor {:.1} (its own Cholesky of H instead: {:.1}), dense QP cold {:.1} / warm {:.1} / warm after new matrices (working set re-factored) {:.1}",
            q.linearize_us,
            q.factorize_us,
            q.dense_cholesky_us,
            q.solve_cold_us,
            q.solve_warm_us,
            q.solve_refactored_us
        );
        println!(
            "  clarabel: condensed QP {:.1} (max |z diff| vs dense {:.1e}), sparse QP setup {:.1} + solve {:.1}",
            q.clarabel_condensed_us, q.max_solution_difference, q.clarabel_sparse_setup_us, q.clarabel_sparse_solve_us
        );
    }
    let c = &report.cost_floor;
    let peak = c.peak_gflops_one_core.map_or("unknown".to_string(), |p| format!("{p:.0} GFLOP/s"));
    println!(
        "cost floor: {} operations per step ({} prepare + {} feedback), {:.2} GFLOP/s achieved against a one-core peak of {} ({}); solver memory {} kB",
        c.ops_prepare + c.ops_feedback,
        c.ops_prepare,
        c.ops_feedback,
        c.achieved_gflops,
        peak,
        c.cpu,
        c.solver_memory_bytes / 1024
    );

    if let Some(path) = &args.json {
        let main = &report.loops[0];
        let timing = |b: &Option<BaselineBench>| b.as_ref().map(|b| b.timing);
        let cpu = |b: &Option<BaselineBench>| b.as_ref().map(|b| b.cpu);
        let ratio = |b: &Option<BaselineBench>| b.as_ref().map(|b| b.ratio_to_generated);
        let cpu_ratio = |b: &Option<BaselineBench>| b.as_ref().map(|b| b.cpu_ratio_to_generated);
        let json = serde_json::json!({
            "rti_step_us": {
                "generated": main.generated,
                "interpreted": timing(&main.interpreted),
                "sparse_clarabel": timing(&main.sparse_clarabel),
                "generic": timing(&main.generic),
            },
            "rti_step_cpu_us": {
                "generated": main.generated_cpu,
                "interpreted": cpu(&main.interpreted),
                "sparse_clarabel": cpu(&main.sparse_clarabel),
                "generic": cpu(&main.generic),
            },
            "speedup_vs_interpreted": ratio(&main.interpreted),
            "speedup_vs_sparse_clarabel": ratio(&main.sparse_clarabel),
            "speedup_vs_generic": ratio(&main.generic),
            "cpu_speedup_vs_interpreted": cpu_ratio(&main.interpreted),
            "cpu_speedup_vs_sparse_clarabel": cpu_ratio(&main.sparse_clarabel),
            "cpu_speedup_vs_generic": cpu_ratio(&main.generic),
            "loops": report.loops,
            "qp": report.qp,
            "cost_floor": report.cost_floor,
            "model": mpc_generated::generated::MODEL_FILE,
        });
        std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `bench --counts`: the counted cost of a step, and the Cortex-A72 step time it means.
fn counts(args: &BenchArgs, spec: &OcpSpec) -> anyhow::Result<()> {
    use bench::counts::{A72_IPC, PAPER_PI4_STEP_MS, PI4_CLOCKS_GHZ, a72_estimate};
    let r = bench::counts::run(mpc_generated::DEFAULT_PARAMS, spec, args.duration);
    println!(
        "RTI step of the generated solver, {} loop, {} steps ({} with active constraints)",
        r.scenario, r.steps, r.constrained_steps
    );
    println!(
        "floating-point operations per step (unconstrained; a floor with active constraints): {} ({} prepare + {} feedback)",
        r.ops_prepare + r.ops_feedback,
        r.ops_prepare,
        r.ops_feedback
    );
    match (&r.instructions, &r.cycles, r.ipc) {
        (Some(i), Some(c), Some(ipc)) => {
            println!(
                "instructions per step (perf_event_open, user space): median {:.0} p99 {:.0} max {:.0} mean {:.0}; {:.2} per operation",
                i.median,
                i.p99,
                i.max,
                i.mean,
                r.instructions_per_op.unwrap_or(f64::NAN)
            );
            println!(
                "cycles per step: median {:.0} p99 {:.0} max {:.0}; measured IPC {ipc:.2}",
                c.median, c.p99, c.max
            );
            for ghz in PI4_CLOCKS_GHZ {
                let at = |ipc: f64| a72_estimate(i.median, ipc, ghz);
                println!(
                    "at {ghz} GHz: {:.0} us per step at the measured IPC; assumed A72 IPC {} / {} / {}: {:.0} / {:.0} / {:.0} us (the paper's Python + acados: ~{PAPER_PI4_STEP_MS} ms on the Pi 4)",
                    i.median / (ipc * ghz * 1e3),
                    A72_IPC[0],
                    A72_IPC[1],
                    A72_IPC[2],
                    at(A72_IPC[0]),
                    at(A72_IPC[1]),
                    at(A72_IPC[2])
                );
            }
        }
        _ => println!(
            "instructions: not counted here ({}); runtime/deploy/count-a72.sh counts them for aarch64 under qemu-user",
            r.counters_unavailable.as_deref().unwrap_or("no counts")
        ),
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&r)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
