//! `windmpc bench [--json F]`: the generated solver against the generic reference, side by side
//! in one process (see [`crate::bench`] for what is measured).
use crate::bench::{self, BenchConfig, Timing};
use crate::reference::OcpSpec;
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `windmpc bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Also write the results as JSON (`rti_step_us.generated/generic` with median, p90, p99,
    /// max; `speedup_vs_generic`; every loop and the QP figures).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Simulated seconds per closed loop (2100 steps at 70 s).
    #[arg(long, default_value_t = 70.0)]
    pub duration: f64,
    /// Timed repetitions of the generated loops (after one warm-up run).
    #[arg(long, default_value_t = 5)]
    pub repetitions: usize,
    /// Only the generated solver (no generic loops, no clarabel): for the scaling table.
    #[arg(long)]
    pub generated_only: bool,
    /// Model file the generic reference reads (must be the one the solver was generated from).
    #[arg(long, default_value = "models/s500.toml")]
    pub model: PathBuf,
}

fn row(name: &str, solver: &str, t: &Timing, rmse: f64) {
    println!(
        "{name:<19} {solver:<10} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>12.5}",
        t.median, t.p90, t.p99, t.max, rmse
    );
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
    let spec = OcpSpec::from_model(&model);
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

    println!("per control step, us (generated: {} timed runs after a warm-up; generic: one run)", config.repetitions);
    println!(
        "{:<19} {:<10} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "loop", "solver", "median", "p90", "p99", "max", "x RMSE m"
    );
    for l in &report.loops {
        row(l.name, "generated", &l.generated, l.x_rmse_generated);
        if args.generated_only {
            println!(
                "{:<19} prepare {:.1} us + feedback {:.1} us, failures {}",
                "", l.prepare_us, l.feedback_us, l.failures_generated
            );
            continue;
        }
        row(l.name, "generic", &l.generic, l.x_rmse_generic);
        println!(
            "{:<19} speedup {:.1}x, prepare {:.1} us + feedback {:.1} us, max |u0 diff| {:.1e}, failures {} / {}",
            "",
            l.speedup_vs_generic,
            l.prepare_us,
            l.feedback_us,
            l.max_u0_difference,
            l.failures_generated,
            l.failures_generic
        );
    }
    if let Some(q) = &report.qp {
        println!(
            "one step's phases and the QP alone (constrained loop, {} active constraints), us:",
            q.active_constraints
        );
        println!(
            "  linearize (N x dynamics_jac) {:.1}, QP matrix phase with the Riccati factor {:.1} (its own Cholesky of H instead: {:.1}), dense QP cold {:.1} / warm {:.1}",
            q.linearize_us, q.factorize_us, q.dense_cholesky_us, q.solve_cold_us, q.solve_warm_us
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
        let json = serde_json::json!({
            "rti_step_us": { "generated": main.generated, "generic": main.generic },
            "speedup_vs_generic": main.speedup_vs_generic,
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
