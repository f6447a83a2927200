//! `windmpc advise-boom`: which boom length for this vehicle in this wind (see `--help`).
//!
//! The flags and their checks; the flying and the analysis are
//! `windmpc_sim::experiments::advise` (over the `sweep` scenario's grid).
use std::path::PathBuf;
use windmpc_sim::experiments::advise::{self, AdviceConfig};
use windmpc_sim::experiments::{Common, parse_range};
use windmpc_sim::plant::Physics;
use windmpc_sim::wind_field::Coherence;
use windmpc_sim::wind_field::iec::MEAN_SPEED_RANGE;

/// The quick grid (the default): booms 0-2 m by 0.25, 4 seeds x 30 s.
const QUICK: (&str, usize, f64) = ("0:2:0.25", 4, 30.0);
/// The full grid (`--full`): the `sweep` scenario's booms 0-2.5 m by 0.25, 10 seeds x 70 s.
const FULL: (&str, usize, f64) = ("0:2.5:0.25", 10, 70.0);

/// Arguments of `windmpc advise-boom`.
#[derive(Debug, clap::Args)]
#[command(after_help = "\
Flies the `aware` controller (the paper's system) over the boom lengths in IEC class A turbulence at
the mean wind, and the vehicle without a probe (`unaware`, no boom) on the same fields, under each
wind-evolution model. Per model: the recommended boom (lowest mean std of the x error among booms
that lost no run), its uncertainty across seeds (the standard deviation of the argmin over 1000
bootstrap resamples of the seeds, with the 5-95 % interval and each seed's own argmin), and whether
any boom beats none (paired over seeds against the vehicle without a probe). The answer is the
default model's (kristensen); the others show how it moves with the wind-evolution model.

Writes DIR/advice.json (the answer, every curve, the inputs) and DIR/advice.png (one panel per
model). The same --seed gives a byte-identical advice.json. Quick by default (booms 0:2:0.25,
4 seeds x 30 s); --full flies the sweep's grid (booms 0:2.5:0.25, 10 seeds x 70 s).

Examples:
  windmpc advise-boom --model models/s500.toml --wind 4
  windmpc advise-boom --model models/s500.toml --wind 7 --full --out results/advise-7
  windmpc advise-boom --model models/s500.toml --wind 4 --coherence taylor --booms 0,0.5,1,1.5")]
pub struct AdviseArgs {
    /// The vehicle's model file (the one the solver was generated from: `WINDMPC_MODEL=FILE cargo build`).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Mean wind speed, m/s (0.5 to 50: the IEC field's range).
    #[arg(long, value_name = "SPEED", allow_negative_numbers = true)]
    pub wind: String,
    /// Wind-evolution models, comma-separated: taylor (frozen), simley-pao, kristensen [default: all].
    #[arg(long, value_delimiter = ',')]
    pub coherence: Option<Vec<Coherence>>,
    /// The full grid (booms 0:2.5:0.25, 10 seeds x 70 s) instead of the quick one.
    #[arg(long)]
    pub full: bool,
    /// Boom lengths, m, as `start:end:step` or a list [default: 0:2:0.25, --full 0:2.5:0.25].
    #[arg(long)]
    pub booms: Option<String>,
    /// Seeds per boom [default: 4, --full 10].
    #[arg(long)]
    pub runs: Option<usize>,
    /// Evaluated seconds per run, after 5 s of settling [default: 30, --full 70].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Base seed: the fields, the noise and the bootstrap derive from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder [default: results/advise-boom].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `--wind`, checked: a finite mean wind speed in the IEC field's range.
pub fn wind(text: &str) -> anyhow::Result<f64> {
    let (lo, hi) = MEAN_SPEED_RANGE;
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--wind `{text}` is not a number (a mean wind speed in m/s, {lo} to {hi})"))?;
    anyhow::ensure!(
        v.is_finite() && (lo..=hi).contains(&v),
        "--wind {text}: the mean wind speed must be {lo} to {hi} m/s (the IEC field's range)"
    );
    Ok(v)
}

pub fn run(args: &AdviseArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let wind = wind(&args.wind)?;
    anyhow::ensure!(
        args.model.is_file(),
        "--model {}: no such file (the vehicle's model file, e.g. models/s500.toml)",
        args.model.display()
    );
    let (model, model_path) = crate::sim::load_model(Some(&args.model))?;
    let grid = if args.full { FULL } else { QUICK };
    let booms = parse_range(args.booms.as_deref().unwrap_or(grid.0)).map_err(|e| anyhow::anyhow!("--booms {e}"))?;
    anyhow::ensure!(
        booms.iter().all(|&b| b >= 0.0),
        "--booms {}: boom lengths must be >= 0 m",
        args.booms.as_deref().unwrap_or(grid.0)
    );
    let runs = args.runs.unwrap_or(grid.1);
    anyhow::ensure!(runs >= 1, "--runs 0: at least one seed per boom");
    let duration = args.duration.unwrap_or(grid.2);
    anyhow::ensure!(duration > 0.0 && duration.is_finite(), "--duration {duration}: must be > 0 s");
    let coherences = args.coherence.clone().unwrap_or_else(|| Coherence::ALL.to_vec());
    let common = Common {
        model,
        model_path,
        runs: Some(runs),
        seed: args.seed,
        out: args.out.clone().unwrap_or_else(|| PathBuf::from("results").join("advise-boom")),
        duration: Some(duration),
        controllers: None,
        coherence: Some(coherences.clone()),
        com_shift: false,
        quiet: args.quiet,
        progress: crate::progress::bars(),
        physics: Physics::full(),
        // As `windmpc sim --height`'s default: the paper's 2 m hover as the IEC hub height.
        height: 2.0,
        wind_dir_deg: 0.0,
        heading: false,
        estimator: None,
        exec: Default::default(),
        faults: Vec::new(),
        autopilot: None,
    };
    let cfg = AdviceConfig { wind, booms, runs, duration, coherences, full: args.full };
    let (table, _) = advise::run(&common, &cfg)?;
    print!("{table}");
    println!("wrote {} (advice.json, advice.png) in {:.1} s", common.out.display(), started.elapsed().as_secs_f64());
    Ok(())
}
