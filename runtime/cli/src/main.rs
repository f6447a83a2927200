//! `windmpc`: onboard wind-preview MPC for multirotors.
//!
//! The binary's subcommands over the crates below it: `fly`, `solve`, `pitot` (the onboard crate,
//! `windmpc-runtime`), `bench` (`windmpc-baselines`), and with the default feature `simulator`
//! `sim`, `sitl` and `advise-boom` (`windmpc-sim`). One module a subcommand: its argument type and what it
//! prints or writes.
use clap::{Parser, Subcommand};

#[cfg(feature = "simulator")]
mod advise;
mod bench;
mod bench_load;
mod fly;
#[cfg(feature = "simulator")]
mod identify;
mod logger;
mod pitot;
#[cfg(feature = "simulator")]
mod progress;
#[cfg(feature = "simulator")]
mod sim;
#[cfg(feature = "simulator")]
mod sitl;
mod solve;

#[derive(Parser)]
#[command(
    name = "windmpc",
    version,
    about = "Onboard wind-preview MPC for multirotors (pitot-static preview, generated SQP-RTI solver)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One OCP solve from a JSON case (x0, wind, optional xref and mode); JSON result on stdout.
    Solve(solve::SolveArgs),
    /// The paper's experiments on the simulator (hover, gust, booms, sweep, rates, outdoor): tables, plots, reports; `sim merge` joins shards.
    #[cfg(feature = "simulator")]
    Sim(sim::SimArgs),
    /// Which boom length for this vehicle in this wind: the boom sweep as a recommendation with its uncertainty.
    #[cfg(feature = "simulator")]
    AdviseBoom(advise::AdviseArgs),
    /// Benchmark the generated solver against the generic reference, side by side.
    Bench(bench::BenchArgs),
    /// Replay a recorded pitot log through the wind pipeline (CSV out: t, v_raw, v_filtered, tau).
    Pitot(pitot::PitotArgs),
    /// Fly PX4 in offboard mode with the wind-preview MPC (MAVLink: body rates + thrust).
    Fly(fly::FlyArgs),
    /// The simulated vehicle as a PX4-SITL-like MAVLink vehicle (flies with `windmpc fly`).
    #[cfg(feature = "simulator")]
    Sitl(sitl::SitlArgs),
    /// Fit the model's drag (Cd*A, rotor drag), thrust gain and hover throttle from flight logs (fly CSV, PX4 ULog, sim traces).
    #[cfg(feature = "simulator")]
    Identify(identify::IdentifyArgs),
}

fn main() -> std::process::ExitCode {
    logger::init();
    let cli = Cli::parse();
    let done = |r: anyhow::Result<()>| r.map(|()| std::process::ExitCode::SUCCESS);
    let result = match &cli.command {
        Command::Solve(a) => done(solve::run(a)),
        #[cfg(feature = "simulator")]
        Command::Sim(a) => done(sim::run(a)),
        #[cfg(feature = "simulator")]
        Command::AdviseBoom(a) => done(advise::run(a)),
        Command::Bench(a) => done(bench::run(a)),
        Command::Pitot(a) => done(pitot::run(a)),
        // 0, 130 after SIGINT, 3 for a left in-control marker (see `windmpc fly --help`).
        Command::Fly(a) => fly::run(a),
        #[cfg(feature = "simulator")]
        Command::Sitl(a) => done(sitl::run(a)),
        #[cfg(feature = "simulator")]
        Command::Identify(a) => done(identify::run(a)),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("windmpc: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
