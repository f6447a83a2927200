//! `windmpc sitl [--mavlink URL]`: the simulated vehicle as a PX4-SITL-like MAVLink vehicle
//! (see [`windmpc_sim::sitl`]). Defaults fly together with `windmpc fly --connect udpin:0.0.0.0:14540`.
use std::path::PathBuf;
use windmpc_runtime::mavlink::signing::SigningKey;
use windmpc_sim::sitl::commander::CommanderConfig;
use windmpc_sim::sitl::{SitlOptions, WindChoice};

/// Arguments of `windmpc sitl`.
#[derive(Debug, clap::Args)]
pub struct SitlArgs {
    /// The offboard link (like PX4 SITL: sends to 127.0.0.1:14540); any of fly's schemes, e.g.
    /// tcpin:127.0.0.1:5760 to listen for `fly --connect tcpout:127.0.0.1:5760`.
    #[arg(long, default_value = "udpout:127.0.0.1:14540")]
    pub mavlink: String,
    /// A second link for a ground station (the pilot's mode switches), e.g. udpin:127.0.0.1:14550.
    #[arg(long)]
    pub gcs: Option<String>,
    /// Start on the ground, disarmed (default: armed, hovering at 2 m in position mode).
    #[arg(long)]
    pub landed: bool,
    /// Wind: calm, steady:SPEED (m/s headwind), fan, fan:high, fan:low (the indoor fan gust,
    /// its clock starting when OFFBOARD is first entered).
    #[arg(long, default_value = "calm")]
    pub wind: WindChoice,
    /// Seeds the wind field and the sensor and estimate noise (as `windmpc sim`'s runs).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub duration: Option<f64>,
    /// PX4 COM_OF_LOSS_T: offboard setpoints missing this long trigger the hold failsafe (s).
    #[arg(long, default_value_t = 1.0)]
    pub offboard_loss_timeout: f64,
    /// MAVLink 2 signing key file (64 hex digits or 32 bytes): sign, and accept only signed.
    #[arg(long)]
    pub signing_key: Option<PathBuf>,
    /// Position-error statistics window on the scenario clock: start (s after OFFBOARD entry).
    #[arg(long, default_value_t = 0.0)]
    pub eval_from: f64,
    /// ... and length (s).
    #[arg(long, default_value_t = 1e9)]
    pub eval_for: f64,
    /// Write the end-of-run report (JSON) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Model file (default: the one the solver was generated from).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

pub fn run(args: &SitlArgs) -> anyhow::Result<()> {
    let path = super::fly::model_path(args.model.as_deref());
    let model = super::fly::load_model(&path)?;
    anyhow::ensure!(
        args.offboard_loss_timeout.is_finite() && args.offboard_loss_timeout > 0.0,
        "--offboard-loss-timeout must be > 0 s, got {}",
        args.offboard_loss_timeout
    );
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be > 0 s, got {d}");
    }
    let signing = match &args.signing_key {
        Some(p) => Some(SigningKey::load(p, 0)?),
        None => None,
    };
    let opts = SitlOptions {
        mavlink: args.mavlink.clone(),
        gcs: args.gcs.clone(),
        landed: args.landed,
        wind: args.wind,
        seed: args.seed,
        duration: args.duration,
        signing,
        commander: CommanderConfig { offboard_loss_timeout: args.offboard_loss_timeout, ..CommanderConfig::default() },
        eval: (args.eval_from, args.eval_for),
        report: args.report.clone(),
    };
    windmpc_sim::sitl::run(&model, &opts)?;
    Ok(())
}
