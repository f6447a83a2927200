//! `windmpc sitl`: the simulator's vehicle ([`crate::SimVehicle`]: 6-DOF plant under PX4's
//! rate loop) as a MAVLink vehicle that behaves like PX4 SITL to any PX4 client (`windmpc fly`,
//! MAVSDK, a ground station): docs/src/fly/sitl-model.md lists what it models of PX4
//! and what not.
//!
//! # What this module owns
//!
//! - [`commander`]: modes and their requirements, arming, the offboard signal, the failsafes
//!   (offboard, RC and data-link loss with PX4's fallback chain), as a pure state machine;
//! - [`streams`]: the messages PX4 streams on its onboard link, at its default rates, settable
//!   with `SET_MESSAGE_INTERVAL` and sent once on `REQUEST_MESSAGE`;
//! - [`params`]: the parameter table and protocol (list, read, set; integers bytewise);
//! - [`link_faults`]: the link faults (`--fault frame-loss`, ..., `autopilot-reboot`; the old
//!   `--loss`, `--latency`, `--reorder`, `--reboot-at`) and their schedule;
//! - [`relay`]: the frame faults as a UDP relay;
//! - [`vehicle`]: [`SitlVehicle`], the simulated rig ([`crate::SimRig`], the one the in-process
//!   closed loop flies) with the PX4-like position and attitude control, the commander, the
//!   streams and the links, one named step each;
//! - here: the options, the report, and [`run`], the loop over those steps.
//!
//! # Behaviour
//!
//! ```text
//! sim time = speed x wall time; physics at simulator.physics_rate (1200 Hz), caught up every ~1 ms:
//!   OFFBOARD:   the last SET_ATTITUDE_TARGET (rates, or a quaternion through PX4's attitude
//!               control) or SET_POSITION_TARGET_LOCAL_NED (position / velocity / acceleration
//!               through the position cascade)
//!   POSCTL, ALTCTL, AUTO.LOITER: the PX4 position cascade (100 Hz) holding where the mode was entered
//!   AUTO.TAKEOFF: climb to MIS_TAKEOFF_ALT, then Hold; AUTO.RTL: home at the altitude it is at,
//!               then Land; AUTO.LAND: descend at MPC_LAND_SPEED, disarm COM_DISARM_LAND later
//!   disarmed:   motors off; the ground (local z = 0) holds the vehicle
//! links (--mavlink, and --gcs for a ground station): COMMAND_LONG and COMMAND_INT acked with
//!   PX4's results; HEARTBEAT at 1 Hz only (PX4 packs the mode as main << 16 | sub << 24);
//!   the telemetry from the simulated estimate (motion-capture-like noise and latency), stamped
//!   with the vehicle's sim time since boot
//! ```
//!
//! Frames: the simulation's frame has its origin at the hover point (so the wind fields see the
//! vehicle where the in-process experiments fly it); the MAVLink local frame is that shifted
//! by `HOVER_ALTITUDE` up, with the ground at local z = 0, its origin home. The scenario clock of
//! the wind field starts when OFFBOARD is first entered (the paper enters offboard from a hover,
//! then the gust comes). Defaults like PX4 SITL: system 1, component 1, sends to
//! 127.0.0.1:14540, no RC; starts armed, hovering at 2 m in Hold (POSCTL with `--rc`);
//! `--landed` starts on the ground, disarmed.

pub mod commander;
pub mod link_faults;
pub mod params;
pub mod relay;
pub mod streams;
pub mod vehicle;

use crate::experiments::fields::{FieldSpec, build};
use crate::wind_field::FanSetting;
use crate::wind_field::{Steady, WindField};
use commander::CommanderConfig;
use std::time::{Duration, Instant};
pub use vehicle::SitlVehicle;
use windmpc_model::Model;
use windmpc_runtime::mavlink::link::signing::SigningKey;

/// m, the hover altitude above the ground at start.
pub const HOVER_ALTITUDE: f64 = 2.0;

/// PX4 SITL's default home (`PX4_HOME_LAT`, `PX4_HOME_LON`, `PX4_HOME_ALT`): deg, deg, m AMSL.
pub const PX4_SITL_HOME: [f64; 3] = [47.397742, 8.545594, 488.0];

/// m, the Earth's radius of the flat-Earth map around home (PX4's `CONSTANTS_RADIUS_OF_EARTH`).
pub const EARTH_RADIUS: f64 = 6_371_000.0;

/// Latitude and longitude (deg) of a point `north`, `east` m from `home` (deg, deg, m AMSL), on the
/// flat-Earth map PX4 SITL's simulators use over a few hundred metres.
pub fn latitude_longitude(home: [f64; 3], north: f64, east: f64) -> (f64, f64) {
    let lat = home[0] + (north / EARTH_RADIUS).to_degrees();
    let lon = home[1] + (east / (EARTH_RADIUS * home[0].to_radians().cos())).to_degrees();
    (lat, lon)
}

/// The wind the vehicle flies in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindChoice {
    /// Still air.
    Calm,
    /// A steady headwind (m/s, toward -x).
    Steady(f64),
    /// The indoor fan gust (the `gust` experiment's field for this seed).
    Fan(FanSetting),
}

impl std::str::FromStr for WindChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "calm" => Ok(WindChoice::Calm),
            "fan" | "fan:high" => Ok(WindChoice::Fan(FanSetting::High)),
            "fan:low" => Ok(WindChoice::Fan(FanSetting::Low)),
            _ => match s.strip_prefix("steady:").map(str::parse::<f64>) {
                Some(Ok(v)) if v.is_finite() => Ok(WindChoice::Steady(v)),
                _ => Err(format!("`{s}`: expected calm, steady:SPEED, fan, fan:high or fan:low")),
            },
        }
    }
}

/// How to run the vehicle.
#[derive(Debug, Clone)]
pub struct SitlOptions {
    /// The offboard link's URL (`--mavlink`; PX4 SITL's is `udpout:127.0.0.1:14540`).
    pub mavlink: String,
    /// A second link for a ground station (`--gcs`): the pilot's mode switches; its heartbeats feed
    /// the data-link-loss failsafe.
    pub gcs: Option<String>,
    /// Start on the ground, disarmed (else armed, hovering).
    pub landed: bool,
    /// The wind the vehicle flies in.
    pub wind: WindChoice,
    /// deg, the field turned about the vertical (`wind_field::Rotated`): the wind comes from
    /// this far east of north.
    pub wind_dir_deg: f64,
    /// Seed of the sensor noise, the wind field and the link faults' draws.
    pub seed: u64,
    /// s of wall time to run (`None`: until killed).
    pub duration: Option<f64>,
    /// The MAVLink 2 signing key of the links (`None`: unsigned).
    pub signing: Option<SigningKey>,
    /// The commander's parameters; `offboard_loss_timeout` is the default of `COM_OF_LOSS_T`, the
    /// rest come from the parameter table.
    pub commander: CommanderConfig,
    /// Scenario-clock window of the error statistics: `(from, length)` in s.
    pub eval: (f64, f64),
    /// Where to write the JSON report at the end.
    pub report: Option<std::path::PathBuf>,
    /// An RC is configured (`--rc`; PX4 SITL has none).
    pub rc: bool,
    /// The RC is lost at this sim time (s).
    pub rc_loss_at: Option<f64>,
    /// A GPS (global position, home); without one the vehicle has a local position only.
    pub gps: bool,
    /// Home: deg, deg, m AMSL.
    pub home: [f64; 3],
    /// Pa, the differential-pressure sensor's zero offset in SCALED_PRESSURE.
    pub dp_offset: f64,
    /// Sim time runs this many times the wall clock.
    pub speed: f64,
    /// Parameters set at boot (name, value as PARAM_SET carries it).
    pub params: Vec<(String, f32)>,
    /// Faults on the `--mavlink` link (frame faults: a UDP relay in front of it) and the
    /// autopilot's reboot.
    pub faults: link_faults::LinkSchedule,
    /// No status or event lines on stdout (a lockstep test of hours of flight).
    pub quiet: bool,
}

impl SitlOptions {
    /// The defaults of `windmpc sitl` sending to `mavlink`.
    pub fn new(mavlink: &str) -> SitlOptions {
        SitlOptions {
            mavlink: mavlink.to_string(),
            gcs: None,
            landed: false,
            wind: WindChoice::Calm,
            wind_dir_deg: 0.0,
            seed: 1,
            duration: None,
            signing: None,
            commander: CommanderConfig::default(),
            eval: (0.0, 1e9),
            report: None,
            rc: false,
            rc_loss_at: None,
            gps: true,
            home: PX4_SITL_HOME,
            dp_offset: 0.0,
            speed: 1.0,
            params: Vec::new(),
            faults: link_faults::LinkSchedule::default(),
            quiet: false,
        }
    }
}

/// One line of the event log and the JSON report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModeEvent {
    /// s of sim time.
    pub t: f64,
    /// The mode before (PX4's name).
    pub from: &'static str,
    /// The mode after (PX4's name).
    pub to: &'static str,
    /// Why ([`commander::ModeReason::name`]).
    pub reason: &'static str,
    /// Setpoints received after the first heartbeat that showed the vehicle out of OFFBOARD
    /// (filled while the next mode lasts).
    pub setpoints_after: u64,
}

/// The end-of-run report.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SitlReport {
    /// s of wall time run.
    pub wall_s: f64,
    /// s of sim time run.
    pub sim_s: f64,
    /// Times the vehicle entered OFFBOARD.
    pub offboard_entries: u32,
    /// Mode changes a failsafe made (offboard, RC or data-link loss).
    pub failsafes: u32,
    /// Autopilot reboots (the `autopilot-reboot` fault).
    pub reboots: u32,
    /// Every mode change, in order.
    pub mode_events: Vec<ModeEvent>,
    /// Offboard setpoints received (SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED), in any
    /// mode.
    pub setpoints_received: u64,
    /// Setpoints received while in OFFBOARD.
    pub offboard_setpoints: u64,
    /// Setpoints per second of sim time while in OFFBOARD.
    pub offboard_setpoint_rate_hz: f64,
    /// Frames missing in the senders' MAVLink sequence numbers (lost on the way).
    pub sequence_gaps: u64,
    /// m, RMSE of the true position about the OFFBOARD entry point over the eval window.
    pub rmse: [f64; 3],
    /// m, the mean of that error (the steady offset).
    pub mean: [f64; 3],
    /// Samples in `rmse` and `mean`.
    pub eval_samples: u64,
    /// The eval window as given ([`SitlOptions::eval`]): `(from, length)` in s.
    pub eval_window: (f64, f64),
    /// The scenario's first OFFBOARD entry, s of sim time.
    pub scenario_start: Option<f64>,
    /// The plant's hover command (normalized thrust; PX4's `MPC_THR_HOVER`).
    pub hover_command: f64,
    /// The simulation diverged: a position went non-finite.
    pub lost: bool,
}

/// The wind field of a choice and seed.
pub fn wind_field(choice: WindChoice, seed: u64, duration: f64) -> anyhow::Result<Box<dyn WindField>> {
    Ok(match choice {
        WindChoice::Calm => Box::new(Steady { velocity: [0.0; 3] }),
        WindChoice::Steady(v) => Box::new(Steady::headwind(v)),
        WindChoice::Fan(fan) => build(&FieldSpec::FanSetting { fan, seed, duration })?.field,
    })
}

/// Runs the vehicle until `opts.duration` s of wall time (or for ever), its sim time `speed`
/// times the wall clock; prints status and event lines to stdout, writes the report to
/// `opts.report`.
pub fn run(model: &Model, opts: &SitlOptions) -> anyhow::Result<SitlReport> {
    let epoch = Instant::now();
    let mut vehicle = SitlVehicle::new(model, opts, epoch)?;
    println!("{}", vehicle.banner());
    loop {
        let wall = epoch.elapsed().as_secs_f64();
        if opts.duration.is_some_and(|d| wall >= d) {
            break;
        }
        if !vehicle.pass(wall * opts.speed, wall) {
            break;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let report = vehicle.finish();
    println!("{}", report.closing_line());
    if let Some(path) = &opts.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    Ok(report)
}

impl SitlReport {
    /// The last line `sitl` prints.
    pub fn closing_line(&self) -> String {
        format!(
            "sitl: done: offboard entries {}, failsafes {}, setpoints {}, offboard setpoint rate {:.1} Hz, rmse ({:.4}, {:.4}, {:.4}) m over {} samples",
            self.offboard_entries,
            self.failsafes,
            self.setpoints_received,
            self.offboard_setpoint_rate_hz,
            self.rmse[0],
            self.rmse[1],
            self.rmse[2],
            self.eval_samples
        )
    }
}
