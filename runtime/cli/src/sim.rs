//! `windmpc sim SCENARIO`: the paper's experiments on the simulator (see `--help`).
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;
use windmpc_sim::closed_loop::ControllerKind;
use windmpc_sim::experiments::shard::{self, Exec, PartMeta, Shard, ShardDone};
use windmpc_sim::experiments::{self, Common};
use windmpc_sim::plant::Physics;
use windmpc_sim::wind_field::{Coherence, FanSetting};

/// The experiments (paper Section V).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scenario {
    /// 60 s hover in IEC class A turbulence at 4 m/s, 1 m boom, every controller: a table and a plot.
    Hover,
    /// Indoor fan gust (4 and 2 m/s), 1 m boom, 10 runs aligned on onset (paper Fig. 8).
    Gust,
    /// Booms 0.5-1.25 m at both fan settings (paper Table II).
    Booms,
    /// Booms 0-2.5 m x mean winds 2, 4, 7, 10 m/s x 10 seeds x 70 s, std of the x error (paper Fig. 6).
    Sweep,
    /// 4 m/s, the motors slowed x1-x8 x booms, aware and px4 (paper Fig. 7); --rate-limits: the MPC's rate bound instead.
    Rates,
    /// Mean 4 m/s with gusts to ~7.5 m/s, GPS-like estimate: x and y RMSE (paper Fig. 10).
    Outdoor,
    /// Each of the plant's effects beyond eq. (2) alone, on hover and gust x RMSE (`--physics paper` plus one).
    Ablation,
    /// 4 m/s IEC hover with the mean wind 0-90 deg off the boom, aware and aware+i, heading
    /// control off and on.
    Heading,
    /// The hover with each fault alone (or each `--fault` given), against no fault (`--fault NAME[:k=v,...]`).
    Faults,
}

/// Arguments of `windmpc sim`.
#[derive(Debug, clap::Args)]
#[command(after_help = "\
Every scenario writes DIR/summary.json (its inputs and either `controllers`, keyed by controller, or
`cells`), CSV traces, PNG plots and DIR/report.md (the paper's numbers beside ours). Controllers:
px4 (PX4 position mode, default gains), unaware (MPC, zero preview), aware (MPC with the pitot
pipeline's preview: the paper's system), hold (the wind now at the vehicle held over the horizon),
oracle (the true future wind at the vehicle: an upper bound), aware+comp (aware with motion and
filter-delay compensation), unaware+i and aware+i (the same MPCs made offset-free: a disturbance
estimate in the model, as `windmpc fly` flies by default). A run that leaves a 3 m box or tilts beyond 60 deg is counted as lost.
The same --seed gives a byte-identical summary.json.

On a cluster: `--shard K/N` flies the K-th of N disjoint parts of the runs (job i when i % N = K-1)
and writes only DIR/part.json [default DIR: results/SCENARIO/shard-K-of-N]; `windmpc sim merge
DIR...` checks the parts belong together (scenario, flags, seed, build, grid, every shard once) and
writes the summary.json (byte-identical to the unsharded run's), report, plots and traces of one run
[default --out: results/SCENARIO]. Every scenario but ablation shards.

Examples:
  windmpc sim hover
  windmpc sim gust --runs 10 --out results/gust
  windmpc sim sweep --coherence taylor,simley-pao --out results/sweep
  windmpc sim rates --booms 0:2:0.25 --rate-limits 30,60,90,120,180
  windmpc sim sweep --shard 2/8 --out parts/2 && windmpc sim merge parts/*
  windmpc sim hover --fault pitot-dropout:start=20,duration=5 --fault solver-overrun:every=1
  windmpc sim faults --duration 30")]
#[command(subcommand_negates_reqs = true, args_conflicts_with_subcommands = true)]
pub struct SimArgs {
    #[command(subcommand)]
    pub command: Option<SimCommand>,
    /// Which experiment.
    #[arg(value_enum, required = true)]
    pub scenario: Option<Scenario>,
    /// Runs (seeds) per setting [default: hover 2, outdoor 5, rates 3, others 10].
    #[arg(long)]
    pub runs: Option<usize>,
    /// Base seed: fields, sensor and estimate noise of every run derive from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder [default: results/SCENARIO].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Evaluated seconds per run, after 5 s of settling [default: hover 60, sweep/rates 70,
    /// outdoor 60, gust/booms 12 from 2 s before onset].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Comma-separated controllers [default: hover/gust/outdoor all, booms/sweep/rates aware].
    #[arg(long, value_delimiter = ',')]
    pub controllers: Option<Vec<ControllerKind>>,
    /// Mean winds, m/s (sweep) [default: 2,4,7,10].
    #[arg(long)]
    pub winds: Option<String>,
    /// Boom lengths, m, as `start:end:step` or a list (sweep, rates, booms).
    #[arg(long)]
    pub booms: Option<String>,
    /// MPC roll/pitch rate limits, deg/s (rates: the artificial bound instead of the slowed motors).
    #[arg(long)]
    pub rate_limits: Option<String>,
    /// Longitudinal coherence of the IEC field, comma-separated: taylor (frozen), simley-pao,
    /// kristensen (eddy lifetime, the default) [default: sweep taylor,kristensen; others kristensen].
    #[arg(long, value_delimiter = ',')]
    pub coherence: Option<Vec<Coherence>>,
    /// Fan settings for gust and booms, comma-separated [default: high,low].
    #[arg(long, value_delimiter = ',')]
    pub fan: Option<Vec<FanArg>>,
    /// Leave the boom's centre-of-mass shift unbalanced (default: counterweighted, as the paper's simulation).
    #[arg(long)]
    pub com_shift: bool,
    /// The plant's physics: `full` (every effect beyond eq. (2): rotor aerodynamics, motors,
    /// body and boom drag, the rotor's flow at the probe, the physical fan jet, gyro filtering,
    /// jitter, the vehicle's spread) or `paper` (none: eq. (2) and first-order thrust, the plant
    /// being the MPC's own model).
    #[arg(long, value_enum, default_value_t = PhysicsLevel::Full)]
    pub physics: PhysicsLevel,
    /// Effects to switch off, comma-separated (rotor-drag, inflow, lift, flapping, hub-offset,
    /// body-drag, boom-drag, motors, probe-flow, fan-jet, gyro-filter, jitter, spread,
    /// uw-correlation, local-advection).
    #[arg(long, value_delimiter = ',')]
    pub without: Option<Vec<String>>,
    /// Effects to switch on over `--physics paper` (same names): `--only rotor-drag` shows one alone.
    #[arg(long, value_delimiter = ',', conflicts_with = "without")]
    pub only: Option<Vec<String>>,
    /// Height (m) the IEC field takes as its hub height: its length scales follow it (IEC
    /// 61400-1: Lambda_1 = 0.7 z below 60 m). The paper's TurbSim hub height is not given; 2 m is
    /// its hover height.
    #[arg(long, default_value_t = 2.0)]
    pub height: f64,
    /// deg, the mean wind comes from this far off the boom (hover, outdoor) [default: 0, head-on].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub wind_dir: f64,
    /// Mean wind directions off the boom, deg (heading) [default: 0,30,60,90].
    #[arg(long)]
    pub wind_dirs: Option<String>,
    /// The MPCs turn the boom into the wind (hover, outdoor; `heading` runs both).
    #[arg(long)]
    pub heading: bool,
    /// The wind pipeline's first stage for every run: `ema` (the paper's) or `kalman`
    /// (`runtime/src/wind/kalman.rs`) [default: the model file's `pitot.estimator`].
    #[arg(long, value_enum)]
    pub estimator: Option<EstimatorArg>,
    /// Model file [default: the one the solver was generated from].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Fly only the K-th of N disjoint parts of the runs and write DIR/part.json (see below).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// A fault injected into every run (repeatable; hover and faults), as `NAME` or `NAME:k=v,...`.
    #[arg(long = "fault", value_name = "NAME[:k=v,...]", long_help = fault_help())]
    pub faults: Vec<windmpc_sim::faults::Fault>,
    /// Who flies the vehicle: `sim` (our PX4-like cascade in process) or `px4` (the real PX4 SITL,
    /// with our plant as its simulator: hover, gust and outdoor; controllers px4, unaware, aware,
    /// unaware+i, aware+i; each run in real time).
    #[arg(long, value_enum, default_value_t = Autopilot::Sim)]
    pub autopilot: Autopilot,
    /// PX4 SITL build for `--autopilot px4` (a folder with bin/px4 and etc/) [default: $WINDMPC_PX4].
    #[arg(long, value_name = "DIR")]
    pub px4: Option<PathBuf>,
    /// PX4 instance for `--autopilot px4`: its ports are shifted by it (simulator TCP 4560 + N,
    /// onboard UDP 14540 + N, ground station UDP 18570 + N).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..10))]
    pub px4_instance: u16,
    /// Plant time per wall time for the `px4` controller's runs under `--autopilot px4` (the MPC
    /// runs fly at 1: `fly` runs on the wall clock).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
}

/// `--autopilot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Autopilot {
    Sim,
    Px4,
}

/// `windmpc sim merge`.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {
    /// Combine the parts written by `--shard K/N` into one run: summary.json, report, plots, traces.
    Merge(MergeArgs),
}

/// Arguments of `windmpc sim merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shards' folders (or their part.json files), every shard of one run once.
    #[arg(required = true, value_name = "DIR")]
    pub parts: Vec<PathBuf>,
    /// Output folder [default: results/SCENARIO].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `--fault`'s long help: every fault, its parameters with their defaults, its behaviour.
fn fault_help() -> String {
    String::from(
        "A fault injected into every run (repeatable), as NAME or NAME:k=v,... (the parameters not given \
         keep their defaults). Applies to hover (its report.md gets the faults' cost against the same runs \
         without them, its summary.json their specs and that table) and faults (each given fault alone; without \
         --fault, every fault with its defaults). Times are run times in s, the 5 s settle included. The \
         faults, their parameters [defaults] and the controller's defined behaviour:\n",
    ) + &windmpc_sim::faults::help_lines::<windmpc_sim::faults::FaultKind>()
}

/// `--estimator`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EstimatorArg {
    Ema,
    Kalman,
}

impl From<EstimatorArg> for windmpc_model::WindEstimator {
    fn from(e: EstimatorArg) -> Self {
        match e {
            EstimatorArg::Ema => windmpc_model::WindEstimator::Ema,
            EstimatorArg::Kalman => windmpc_model::WindEstimator::Kalman,
        }
    }
}

/// `--physics`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PhysicsLevel {
    Paper,
    Full,
}

/// The plant's effects of `--physics`, `--without` and `--only`.
pub fn physics(args: &SimArgs) -> anyhow::Result<Physics> {
    let mut p = match (args.physics, &args.only) {
        (_, Some(_)) | (PhysicsLevel::Paper, None) => Physics::paper(),
        (PhysicsLevel::Full, None) => Physics::full(),
    };
    for name in args.only.iter().flatten() {
        p = p.set(name, true)?;
    }
    for name in args.without.iter().flatten() {
        p = p.set(name, false)?;
    }
    Ok(p)
}

/// A fan setting on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FanArg {
    Low,
    High,
}

impl From<FanArg> for FanSetting {
    fn from(f: FanArg) -> FanSetting {
        match f {
            FanArg::Low => FanSetting::Low,
            FanArg::High => FanSetting::High,
        }
    }
}

/// The model file (`None`: the one the solver was generated from), refused unless it is the one
/// the solver was generated from (N, Ts and the weights are baked in at build time).
pub fn load_model(path: Option<&std::path::Path>) -> anyhow::Result<(windmpc_model::Model, PathBuf)> {
    let model_path = path.map_or_else(|| PathBuf::from(mpc_generated::generated::MODEL_PATH), PathBuf::from);
    let model = windmpc_model::Model::load(&model_path)?;
    let text = std::fs::read_to_string(&model_path)?;
    anyhow::ensure!(
        windmpc_model::fnv1a64(&text) == u64::from_str_radix(mpc_generated::generated::MODEL_HASH, 16)?,
        "{} is not the model the solver was generated from ({}); rebuild with WINDMPC_MODEL={}",
        model_path.display(),
        mpc_generated::generated::MODEL_FILE,
        model_path.display()
    );
    Ok((model, model_path))
}

pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    if let Some(SimCommand::Merge(m)) = &args.command {
        return merge(m);
    }
    let scenario = args.scenario.context("a scenario is needed (see windmpc sim --help)")?;
    let exec = match args.shard {
        None => Exec::All,
        Some(shard) => {
            anyhow::ensure!(
                scenario != Scenario::Ablation,
                "--shard {shard}: ablation flies one list of runs per physics row and cannot be sharded; run it on one \
                 machine, or shard `windmpc sim hover --only NAME` and `windmpc sim gust --only NAME` per effect"
            );
            Exec::Shard(Box::new(part_meta(scenario, shard, args.seed)?))
        }
    };
    run_scenario(args, scenario, exec)
}

/// The scenario's name in outputs and default folders.
fn scenario_name(scenario: Scenario) -> String {
    format!("{scenario:?}").to_lowercase()
}

/// The arguments after `sim` without `--shard`, `--out` and `--quiet` (what a part records and
/// the merge runs again).
fn part_args(argv: &[String]) -> Vec<String> {
    let after: Vec<&String> = argv.iter().skip_while(|a| *a != "sim").skip(1).collect();
    let mut out = Vec::new();
    let mut skip_value = false;
    for a in after {
        if std::mem::take(&mut skip_value) {
            continue;
        }
        match a.as_str() {
            "--shard" | "--out" => skip_value = true,
            "--quiet" => {}
            s if s.starts_with("--shard=") || s.starts_with("--out=") => {}
            _ => out.push(a.clone()),
        }
    }
    out
}

/// `windmpc sim ARGS` parsed (the canonical form parts are compared on is its `Debug`).
fn parse_sim(args: &[String]) -> anyhow::Result<SimArgs> {
    let cli = crate::Cli::try_parse_from(["windmpc", "sim"].into_iter().map(String::from).chain(args.iter().cloned()))
        .map_err(|e| anyhow::anyhow!("the part's arguments `{}` do not parse: {e}", args.join(" ")))?;
    match cli.command {
        crate::Command::Sim(a) => Ok(a),
        _ => anyhow::bail!("the part's arguments `{}` are not `windmpc sim`'s", args.join(" ")),
    }
}

/// A shard's metadata from this process's command line.
fn part_meta(scenario: Scenario, shard: Shard, seed: u64) -> anyhow::Result<PartMeta> {
    let args = part_args(&std::env::args().collect::<Vec<_>>());
    let flags = format!("{:?}", parse_sim(&args)?);
    Ok(PartMeta { scenario: scenario_name(scenario), args, flags, seed, shard })
}

/// `windmpc sim merge`: the parts checked, then the scenario run on their results.
fn merge(m: &MergeArgs) -> anyhow::Result<()> {
    let merged = shard::merge(&m.parts)?;
    let mut args = parse_sim(&merged.meta.args)?;
    anyhow::ensure!(
        format!("{args:?}") == merged.meta.flags,
        "this build reads the parts' arguments `{}` differently from the build that wrote them",
        merged.meta.args.join(" ")
    );
    let scenario = args.scenario.context("the parts name no scenario")?;
    anyhow::ensure!(scenario_name(scenario) == merged.meta.scenario, "the parts' arguments are not their scenario's");
    args.out = m.out.clone();
    args.quiet = m.quiet;
    let n = merged.parts.len();
    run_scenario(&args, scenario, Exec::Merge(Arc::new(merged)))?;
    println!("merged {n} parts");
    Ok(())
}

/// The PX4 set-up of `--autopilot px4` (`None` for `sim`).
fn autopilot(args: &SimArgs, scenario: Scenario) -> anyhow::Result<Option<Arc<windmpc_sim::px4::Px4Setup>>> {
    if args.autopilot == Autopilot::Sim {
        return Ok(None);
    }
    anyhow::ensure!(
        matches!(scenario, Scenario::Hover | Scenario::Gust | Scenario::Outdoor),
        "--autopilot px4 flies hover, gust and outdoor, not {}",
        scenario_name(scenario)
    );
    anyhow::ensure!(args.shard.is_none(), "--autopilot px4 runs in real time on this machine and cannot be sharded");
    anyhow::ensure!(
        scenario != Scenario::Gust || args.fan.as_ref().is_some_and(|f| f.len() == 1),
        "--autopilot px4 flies the gust at one fan setting: give --fan high or --fan low"
    );
    anyhow::ensure!(
        args.faults.is_empty(),
        "--fault is injected by the in-process simulator; --autopilot px4 flies none"
    );
    anyhow::ensure!(args.speed.is_finite() && args.speed > 0.0, "--speed must be > 0, got {}", args.speed);
    let install = windmpc_sim::px4::Px4Install::find(args.px4.as_deref())?;
    let fly = std::env::current_exe().context("cannot find this windmpc executable (its `fly` flies the MPCs)")?;
    Ok(Some(Arc::new(windmpc_sim::px4::Px4Setup {
        install,
        fly,
        instance: args.px4_instance,
        speed: args.speed,
        runs: Default::default(),
        version: Default::default(),
        in_process: Default::default(),
        param_overrides: Vec::new(),
    })))
}

/// Runs `scenario` with `args` (flying every job, one shard's, or the merged parts').
fn run_scenario(args: &SimArgs, scenario: Scenario, exec: Exec) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let (model, model_path) = load_model(args.model.as_deref())?;
    if let Some(d) = args.duration {
        anyhow::ensure!(d > 0.0 && d.is_finite(), "--duration must be > 0 s, got {d}");
    }
    let name = scenario_name(scenario);
    let out = args.out.clone().unwrap_or_else(|| match &exec {
        Exec::Shard(meta) => {
            PathBuf::from("results").join(&name).join(format!("shard-{}-of-{}", meta.shard.k, meta.shard.n))
        }
        Exec::All | Exec::Merge(_) => PathBuf::from("results").join(&name),
    });
    let common = Common {
        model,
        model_path,
        runs: args.runs,
        seed: args.seed,
        out,
        duration: args.duration,
        controllers: args.controllers.clone(),
        coherence: args.coherence.clone(),
        com_shift: args.com_shift,
        quiet: args.quiet,
        progress: crate::progress::bars(),
        physics: physics(args)?,
        height: args.height,
        wind_dir_deg: args.wind_dir,
        heading: args.heading,
        estimator: args.estimator.map(Into::into),
        exec,
        faults: args.faults.clone(),
        autopilot: autopilot(args, scenario)?,
    };
    anyhow::ensure!(
        args.wind_dir.is_finite() && args.wind_dir.abs() <= 180.0,
        "--wind-dir {}: not an angle in [-180, 180] deg",
        args.wind_dir,
    );
    anyhow::ensure!(
        args.faults.is_empty() || matches!(scenario, Scenario::Hover | Scenario::Faults),
        "--fault applies to the hover and faults scenarios, not {name}"
    );
    let list = |flag: &str, v: &Option<String>| -> anyhow::Result<Option<Vec<f64>>> {
        v.as_deref().map(experiments::parse_range).transpose().map_err(|e| anyhow::anyhow!("--{flag} {e}"))
    };
    let winds = list("winds", &args.winds)?;
    let booms = list("booms", &args.booms)?;
    let rate_limits = list("rate-limits", &args.rate_limits)?;
    let wind_dirs = list("wind-dirs", &args.wind_dirs)?;
    let fans: Vec<FanSetting> = args
        .fan
        .as_ref()
        .map_or_else(|| vec![FanSetting::High, FanSetting::Low], |v| v.iter().map(|&f| f.into()).collect());
    let result = match scenario {
        Scenario::Hover => experiments::hover::run(&common),
        Scenario::Gust => experiments::gust::run(&common, &fans),
        Scenario::Booms => experiments::booms::run(&common, &fans, booms),
        Scenario::Sweep => experiments::sweep::run(&common, winds, booms),
        Scenario::Rates => experiments::rates::run(&common, booms, rate_limits),
        Scenario::Outdoor => experiments::outdoor::run(&common),
        Scenario::Ablation => experiments::ablation::run(&common),
        Scenario::Heading => experiments::heading::run(&common, wind_dirs),
        Scenario::Faults => experiments::faults::run(&common),
    };
    let table = match result.map_err(|e| e.downcast::<ShardDone>()) {
        Ok(table) => table,
        Err(Ok(done)) => {
            let path = done.part.write(&common.out)?;
            println!("{name}: {done}; wrote {} in {:.1} s", path.display(), started.elapsed().as_secs_f64());
            return Ok(());
        }
        Err(Err(e)) => return Err(e),
    };
    print!("{table}");
    println!(
        "wrote {} (summary.json, report.md, plots, traces) in {:.1} s",
        common.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
