//! `windmpc sim SCENARIO`: the paper's experiments in simulation.
//!
//! Until the full simulator lands, `hover` is the nominal-model closed loop ([`crate::sim::nominal`]):
//! 70 s in gusty wind (`4 + 1.5 sin(0.7 t) + sin(2.3 t + 1)` m/s) with the default model's 1 m
//! boom, the wind-aware MPC (perfect preview) against the same MPC with zero preview.
use crate::sim::nominal::{self, Preview, gusty_wind, median, percentile};
use anyhow::Context;
use mpc_generated::Params;
use std::io::Write;
use std::path::PathBuf;

/// The experiments.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Scenario {
    /// Closed-loop hover in gusty wind: wind-aware vs wind-unaware MPC (nominal model for now).
    Hover,
}

/// Arguments of `windmpc sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Which experiment.
    #[arg(value_enum)]
    pub scenario: Scenario,
    /// Simulated seconds per run.
    #[arg(long, default_value_t = 70.0)]
    pub duration: f64,
    /// Output folder for summary.json and CSV traces (nothing is written without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    match args.scenario {
        Scenario::Hover => hover(args),
    }
}

fn hover(args: &SimArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.duration > 0.0 && args.duration.is_finite(),
        "--duration must be > 0 s, got {}",
        args.duration
    );
    let params = Params::default();
    let aware = nominal::run(params, args.duration, gusty_wind, Preview::Perfect);
    let unaware = nominal::run(params, args.duration, gusty_wind, Preview::None);
    let reduction = 100.0 * (1.0 - aware.rmse[0] / unaware.rmse[0]);
    println!(
        "hover, nominal model: {:.0} s in wind 4 + 1.5 sin(0.7 t) + sin(2.3 t + 1) m/s, 1 m boom, perfect preview",
        args.duration
    );
    println!(
        "{:<22} {:>10} {:>10} {:>10} {:>12} {:>10} {:>9}",
        "controller", "x RMSE m", "y RMSE m", "z RMSE m", "step med us", "p99 us", "failures"
    );
    for (name, r) in [("MPC, wind preview", &aware), ("MPC, no preview", &unaware)] {
        println!(
            "{:<22} {:>10.4} {:>10.4} {:>10.4} {:>12.1} {:>10.1} {:>9}",
            name,
            r.rmse[0],
            r.rmse[1],
            r.rmse[2],
            median(&r.step_us),
            percentile(&r.step_us, 0.99),
            r.failures
        );
    }
    println!("wind preview reduces the x RMSE by {reduction:.1} %");
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let summary = serde_json::json!({
            "scenario": "hover",
            "plant": "nominal model (RK4 at Ts, wind held per interval)",
            "duration_s": args.duration,
            "x_rmse": { "preview": aware.rmse[0], "no_preview": unaware.rmse[0] },
            "rmse_xyz": { "preview": aware.rmse, "no_preview": unaware.rmse },
            "x_rmse_reduction_percent": reduction,
            "step_us_median": { "preview": median(&aware.step_us), "no_preview": median(&unaware.step_us) },
            "failures": { "preview": aware.failures, "no_preview": unaware.failures },
        });
        std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary)? + "\n")?;
        for (name, r) in [("hover_preview.csv", &aware), ("hover_no_preview.csv", &unaware)] {
            let path = dir.join(name);
            let mut f = std::io::BufWriter::new(
                std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?,
            );
            writeln!(f, "t,px,py,pz,phi,theta,thrust,wind")?;
            for row in &r.trace {
                let cells: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
                writeln!(f, "{}", cells.join(","))?;
            }
        }
        println!("wrote {}", dir.display());
    }
    Ok(())
}
