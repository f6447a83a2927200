//! `windmpc sitl [--mavlink URL]`: the simulated vehicle as a PX4-SITL-like MAVLink vehicle
//! (see [`windmpc_sim::sitl`]). Defaults fly together with `windmpc fly --connect udpin:0.0.0.0:14540`.
use std::path::PathBuf;
use windmpc_runtime::mavlink::link::signing::SigningKey;
use windmpc_sim::sitl::commander::CommanderConfig;
use windmpc_sim::sitl::link_faults::{LinkFault, LinkFaultKind, LinkSchedule};
use windmpc_sim::sitl::{SitlOptions, WindChoice};

fn parse_home(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> =
        s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|e| format!("`{s}`: {e}"))?;
    match v.as_slice() {
        [lat, lon, alt] if lat.abs() <= 90.0 && lon.abs() <= 180.0 && alt.is_finite() => Ok([*lat, *lon, *alt]),
        _ => Err(format!("`{s}`: expected LAT,LON,ALT")),
    }
}

fn parse_param(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("`{s}`: expected NAME=VALUE"))?;
    let v = value.trim().parse::<f64>().map_err(|e| format!("`{s}`: {e}"))?;
    Ok((name.trim().to_string(), v))
}

/// `--fault`'s long help: every link fault, its parameters with their defaults, fly's behaviour.
fn fault_help() -> String {
    String::from(
        "A fault on the --mavlink link (repeatable), as NAME or NAME:k=v,... (the parameters not given keep \
         their defaults). Times are the vehicle's sim time in s since sitl started; frame faults act on whole \
         datagrams both ways (UDP links only: a relay in front of the link) and combine when several are on. \
         --loss, --latency, --reorder and --reboot-at are the same faults for the whole run. The faults, \
         their parameters [defaults] and fly's defined behaviour:\n",
    ) + &windmpc_sim::faults::help_lines::<LinkFaultKind>()
}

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
    /// Start on the ground, disarmed (default: armed, hovering at 2 m: in POSCTL with --rc,
    /// in Hold (AUTO.LOITER) without).
    #[arg(long)]
    pub landed: bool,
    /// An RC transmitter is configured (the pilot's sticks and mode switch); PX4 SITL has none,
    /// so POSCTL and ALTCTL are refused while armed and failsafes fall back without them.
    #[arg(long, overrides_with = "no_rc")]
    pub rc: bool,
    /// No RC (the default).
    #[arg(long)]
    pub no_rc: bool,
    /// The RC is lost this many seconds (sim time) after boot: PX4's RC-loss failsafe (NAV_RCL_ACT).
    #[arg(long)]
    pub rc_loss_at: Option<f64>,
    /// An indoor vehicle: local position only (no GPS, no global position, no home).
    #[arg(long)]
    pub no_gps: bool,
    /// Home as LAT,LON,ALT (deg, deg, m AMSL; default PX4 SITL's 47.397742,8.545594,488).
    #[arg(long, value_parser = parse_home)]
    pub home: Option<[f64; 3]>,
    /// Pa, the differential-pressure sensor's zero offset (SCALED_PRESSURE.press_diff carries it,
    /// as PX4 sends the raw reading).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub dp_offset: f64,
    /// Run the vehicle this many times faster than real time (its timestamps are sim time, as
    /// PX4 SITL's in lockstep).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// A link fault (repeatable), as NAME or NAME:k=v,... (`--help` lists them).
    #[arg(long = "fault", value_name = "NAME[:k=v,...]", long_help = fault_help())]
    pub faults: Vec<LinkFault>,
    /// The same as `--fault frame-loss:p=P` (the whole run).
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// The same as `--fault frame-latency:delay=MS/1000` (ms, the whole run).
    #[arg(long, default_value_t = 0.0)]
    pub latency: f64,
    /// The same as `--fault frame-reorder:p=P` (the whole run).
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// The same as `--fault autopilot-reboot:at=T` (s of sim time after boot).
    #[arg(long)]
    pub reboot_at: Option<f64>,
    /// Set a parameter at boot, NAME=VALUE (e.g. COM_OBL_RC_ACT=5); repeatable.
    #[arg(long = "param", value_parser = parse_param)]
    pub params: Vec<(String, f64)>,
    /// Wind: calm, steady:SPEED (m/s headwind), fan, fan:high, fan:low (the indoor fan gust,
    /// its clock starting when OFFBOARD is first entered).
    #[arg(long, default_value = "calm")]
    pub wind: WindChoice,
    /// deg, the wind comes from this far east of north (the vehicle boots facing north, its
    /// boom along +x: 0 is head-on).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub wind_dir: f64,
    /// Seeds the wind field and the sensor and estimate noise (as `windmpc sim`'s runs).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub duration: Option<f64>,
    /// PX4 COM_OF_LOSS_T: offboard setpoints missing this long trigger the failsafe (s).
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
    anyhow::ensure!(args.speed.is_finite() && args.speed > 0.0, "--speed must be > 0, got {}", args.speed);
    let rc = args.rc && !args.no_rc;
    anyhow::ensure!(
        rc || !args.no_gps || args.landed,
        "--no-gps without --rc: PX4 has no mode to hover in (Hold needs a global position, POSCTL an RC); add --rc or --landed"
    );
    let params = args
        .params
        .iter()
        .map(|(name, v)| {
            // Integers travel bytewise, as PARAM_SET carries them.
            let int = windmpc_sim::sitl::params::px4_defaults(0.5, rc, 1.0).get(name).map(|p| p.is_int());
            anyhow::ensure!(int.is_some(), "--param {name}: no such parameter");
            Ok((name.clone(), if int == Some(true) { f32::from_bits(*v as i32 as u32) } else { *v as f32 }))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut opts = SitlOptions::new(&args.mavlink);
    opts.gcs = args.gcs.clone();
    opts.landed = args.landed;
    opts.wind = args.wind;
    anyhow::ensure!(
        args.wind_dir.is_finite() && args.wind_dir.abs() <= 360.0,
        "--wind-dir {}: not an angle in degrees",
        args.wind_dir
    );
    opts.wind_dir_deg = args.wind_dir;
    opts.seed = args.seed;
    opts.duration = args.duration;
    opts.signing = signing;
    opts.commander =
        CommanderConfig { offboard_loss_timeout: args.offboard_loss_timeout, ..CommanderConfig::default() };
    opts.eval = (args.eval_from, args.eval_for);
    opts.report = args.report.clone();
    opts.rc = rc;
    opts.rc_loss_at = args.rc_loss_at;
    opts.gps = !args.no_gps;
    opts.home = args.home.unwrap_or(windmpc_sim::sitl::PX4_SITL_HOME);
    opts.dp_offset = args.dp_offset;
    opts.speed = args.speed;
    opts.params = params;
    opts.faults = LinkSchedule::with_flags(&args.faults, args.loss, args.latency, args.reorder, args.reboot_at)
        .map_err(anyhow::Error::msg)?;
    windmpc_sim::sitl::run(&model, &opts)?;
    Ok(())
}
