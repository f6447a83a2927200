//! The `fly` configuration file (TOML), every field optional; the defaults fly PX4 SITL.
//!
//! ```toml
//! model = "models/s500.toml"      # model file (pitot, boom, air); default: the one the solver was built from
//! in_control_marker = "/var/lib/windmpc/in-control"  # absent: none; see below
//!
//! [autopilot]
//! system_id = 0                   # 0: the first autopilot heard; else only this system
//! component_id = 0                # 0: that system's first autopilot component
//!
//! [companion]                     # our own ids
//! system_id = 1
//! component_id = 191              # MAV_COMP_ID_ONBOARD_COMPUTER
//!
//! [signing]                       # absent: no signing
//! key_file = "/etc/windmpc/mavlink.key"   # 64 hex digits or 32 raw bytes
//! timestamp_file = "/var/lib/windmpc/mavlink.timestamp"  # absent: KEY_NAME.timestamp in
//!                                 # $STATE_DIRECTORY (the service), else KEY_FILE.timestamp
//! link_id = 0
//! accept_link_ids = [0]           # incoming signatures only on these links (absent or []: any)
//!
//! [telemetry]
//! state_source = "auto"           # "auto", "odometry", "local_position"
//! state_rate_hz = 50.0            # requested with MAV_CMD_SET_MESSAGE_INTERVAL
//! pitot = "auto"                  # "auto" (what PX4 sends), "scaled_pressure" (press_diff, hPa),
//!                                 # "highres_imu" (diff_pressure, Pa as PX4 v1.12 sends it), "i2c" (feature i2c), "none"
//! pitot_rate_hz = 100.0
//! pitot_profile = "indoor"        # a [pitot_profiles.NAME] of the model file; absent: its [pitot]
//! i2c_bus = "/dev/i2c-1"
//! state_timeout = 0.1             # s, an older state is stale
//! max_position_std = 1.0          # m, ODOMETRY's position std above this: the estimator lost its position, an unusable state (0: off)
//! max_round_trip = 0.07           # s, a slower link (TIMESYNC round trip) hands over, or is never taken (0: off)
//! pitot_offset_pa = 0.0           # Pa subtracted from press_diff; absent: PX4's SENS_DPRES_OFF (see pitot_zero)
//! pitot_offset_from_px4 = true    # absent: true unless pitot_offset_pa is set; false: only the tare while disarmed
//!
//! [offboard]
//! arm = false                     # arm after switching (default: the pilot arms)
//! stream_before_switch = 1.5      # s
//! retry_interval = 1.0            # s
//! max_requests = 5
//! heartbeat_timeout = 3.0         # s without any admitted frame from the autopilot
//! handover_mode = "auto"          # "auto" (Hold, else Position, else Land), "hold", "position", "land"
//! handover_timeout = 3.0          # s, a hand-over streams until PX4 shows it left OFFBOARD
//! takeover = ["hold", "position"] # PX4 modes fly takes the vehicle over from, only in the air
//!                                 # (EXTENDED_SYS_STATE); also "altitude", "stabilized", "manual",
//!                                 # "acro", "mission"; never "rtl" or "land" (refused)
//!
//! [thrust]                        # normalized thrust model (see setpoint.rs)
//! hover_throttle = 0.5            # absent: PX4's MPC_THR_HOVER, read from the autopilot (0.5 if it never answers)
//! measure_hover = true            # fly the hover thrust PX4 holds with (ATTITUDE_TARGET before the switch)
//! curve = 0.0                     # 0: PX4 inverts THR_MDL_FAC itself; see setpoint.rs
//! min = 0.0
//! max = 1.0
//!
//! [control]
//! wind_preview = true             # false: the wind-unaware MPC (zero preview)
//! integral = true                 # offset-free MPC (disturbance estimate); false: the paper's MPC
//! integral_time_constant = 1.0    # s, how fast the disturbance estimate follows
//! rotor_drag = true               # the model file's rotor drag in the model; false: the paper's eq. (2)
//! heading_into_wind = false       # turn the boom slowly into the mean wind (control::heading)
//! max_fallback_steps = 10         # shifted previous solution at most this many periods
//! deadline = 0.5                  # fraction of the period allowed from state to setpoint
//! max_deadline_misses = 5         # misses in a row that hand over (0: never)
//! reference_offset = [0.0, 0.0, 0.0]  # m NED, added to the position where offboard is entered
//! ```
//!
//! `in_control_marker`: a file `fly` writes when PX4 enters OFFBOARD on its account and removes
//! when it exits. A `fly` that finds it at start refuses to fly (exit 3, naming the file): the
//! last one ended while in control of the vehicle (it crashed or was killed), and a fly
//! restarted by a service must not take an armed vehicle back from the pilot or PX4's
//! failsafe. Delete it once the vehicle is safe. For a service (the deployment sets it, and its
//! unit does not restart on exit 3); absent, a new `fly` may resume a vehicle still in OFFBOARD.
//!
//! Unknown fields are errors; every error names the file, the field and the value.

use crate::control::supervisor::SupervisorSettings;
use crate::mavlink::px4::estimate::StateSource;
use crate::mavlink::px4::inbox::{PitotWanted, PitotWire};
use crate::mavlink::px4::offboard::OffboardConfig;
use crate::mavlink::px4::setpoint::ThrustModel;

/// The `[thrust]` table: the thrust model, with the hover throttle optional.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThrustSection {
    /// `None`: read PX4's `MPC_THR_HOVER` from the autopilot.
    pub hover_throttle: Option<f64>,
    /// The thrust curve `k` of `f(s) = (1 - k) s + k s^2` (0: linear, as PX4 assumes; never
    /// PX4's `THR_MDL_FAC`: see `px4::setpoint`).
    pub curve: f64,
    /// The smallest normalized thrust sent.
    pub min: f64,
    /// The largest normalized thrust sent.
    pub max: f64,
    /// Measure the hover thrust from PX4's own hover before the switch (`ATTITUDE_TARGET` in
    /// Hold, `mavlink::px4::hover`) and fly it instead of `hover_throttle` or `MPC_THR_HOVER`.
    pub measure_hover: bool,
}

impl Default for ThrustSection {
    fn default() -> Self {
        let m = ThrustModel::default();
        ThrustSection { hover_throttle: None, curve: m.curve, min: m.min, max: m.max, measure_hover: true }
    }
}

impl ThrustSection {
    /// The model with `hover` where the file gives no hover throttle.
    pub fn model(&self, hover: f64) -> ThrustModel {
        ThrustModel {
            hover_throttle: self.hover_throttle.unwrap_or(hover),
            curve: self.curve,
            min: self.min,
            max: self.max,
        }
    }
}
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
/// The `fly` config file (every field optional; the module doc lists them with their defaults).
pub struct FlyConfig {
    /// The model file (`None`: the one the solver was generated from).
    pub model: Option<PathBuf>,
    /// The in-control marker (see the module doc; `None`: none).
    pub in_control_marker: Option<PathBuf>,
    /// `[autopilot]`: whose frames are admitted.
    pub autopilot: Ids,
    /// `[companion]`: our own ids.
    pub companion: CompanionIds,
    /// `[signing]`: MAVLink 2 signing (`None`: off).
    pub signing: Option<SigningSection>,
    /// `[telemetry]`: the state and the pitot.
    pub telemetry: Telemetry,
    /// `[offboard]`: the offboard sequence and the hand-over.
    pub offboard: OffboardConfig,
    /// `[thrust]`: the thrust model.
    pub thrust: ThrustSection,
    /// `[control]`: the MPC and the per-tick rules.
    pub control: Control,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
/// `[autopilot]`: the autopilot's ids (0: the first autopilot heard, any component).
pub struct Ids {
    /// Its system id (0: the first autopilot heard).
    pub system_id: u8,
    /// Its component id (0: the first autopilot component of that system).
    pub component_id: u8,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
/// `[companion]`: the ids `fly` sends with.
pub struct CompanionIds {
    /// Our system id (the autopilot's, 1 by default).
    pub system_id: u8,
    /// Our component id (191, `MAV_COMP_ID_ONBOARD_COMPUTER`, by default).
    pub component_id: u8,
}

impl Default for CompanionIds {
    fn default() -> Self {
        CompanionIds { system_id: 1, component_id: 191 }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
/// `[signing]`: MAVLink 2 signing.
pub struct SigningSection {
    /// The 32-byte key file (its signing timestamp is kept beside it).
    pub key_file: PathBuf,
    #[serde(default)]
    /// The link id our frames carry.
    pub link_id: u8,
    /// Incoming signatures accepted only with these link ids (empty: any).
    #[serde(default)]
    pub accept_link_ids: Vec<u8>,
    /// Where the last signing timestamp is kept (absent: `KEY_NAME.timestamp` in systemd's
    /// `STATE_DIRECTORY` when fly runs as the service, else beside the key file).
    #[serde(default)]
    pub timestamp_file: Option<PathBuf>,
}

/// Where the pitot readings come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PitotSource {
    /// What the autopilot sends: `SCALED_PRESSURE` when it answers the interval request with
    /// it, else `HIGHRES_IMU.diff_pressure` (stock PX4 v1.12 never sends `SCALED_PRESSURE`);
    /// chosen once, within [`crate::mavlink::px4::inbox::PITOT_AUTO_WAIT`] of the first `HIGHRES_IMU` that
    /// carries a differential pressure, and said at start.
    Auto,
    /// `SCALED_PRESSURE.press_diff` (hPa) from the autopilot.
    ScaledPressure,
    /// `HIGHRES_IMU.diff_pressure`, in Pa as PX4 v1.12 fills it (its stream copies the
    /// `differential_pressure` topic's Pa, although the MAVLink spec says hPa), taken only from
    /// messages whose `fields_updated` flags a new differential pressure (bit 10).
    HighresImu,
    /// The DLVR on the companion's I2C bus (needs the `i2c` feature).
    I2c,
    /// No pitot: the wind-unaware MPC.
    None,
}

impl PitotSource {
    /// The readings come from PX4 (`auto`, `scaled_pressure`, `highres_imu`): its zero is fly's
    /// to find (`crate::mavlink::px4::pitot_zero`).
    pub fn from_px4(self) -> bool {
        self.px4_wanted() != PitotWanted::NotFromPx4
    }

    /// Which of PX4's messages the readings may come from.
    pub fn px4_wanted(self) -> PitotWanted {
        match self {
            PitotSource::Auto => PitotWanted::Auto,
            PitotSource::ScaledPressure => PitotWanted::Only(PitotWire::ScaledPressure),
            PitotSource::HighresImu => PitotWanted::Only(PitotWire::HighresImu),
            PitotSource::I2c | PitotSource::None => PitotWanted::NotFromPx4,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
/// `[telemetry]`: where the state and the pitot come from, at which rates, and when a state is stale.
pub struct Telemetry {
    /// Which messages build the state.
    pub state_source: StateSource,
    /// Hz, the state's messages asked for.
    pub state_rate_hz: f64,
    /// Where the pitot's reading comes from.
    pub pitot: PitotSource,
    /// Hz, the pitot's message asked for (or the I2C read rate).
    pub pitot_rate_hz: f64,
    /// A `[pitot_profiles.NAME]` table of the model file (`None`: its `[pitot]`).
    pub pitot_profile: Option<String>,
    /// The I2C bus of the DLVR (`pitot = "i2c"`).
    pub i2c_bus: PathBuf,
    /// s, an older state is stale.
    pub state_timeout: f64,
    /// m: an `ODOMETRY` whose position standard deviation (its `pose_covariance`) exceeds this
    /// is an unusable state, flown as a stale one (the fallback, then the hand-over): PX4's
    /// estimator lost its GPS or motion capture, and in body-rate OFFBOARD PX4 itself does not
    /// step in. 0: not checked; a NaN covariance (none given) is never a loss.
    pub max_position_std: f64,
    /// s, the longest typical `TIMESYNC` round trip fly flies on (`mavlink::px4::round_trip`): a
    /// slower link hands over, before offboard entry or in control. 0: not checked.
    pub max_round_trip: f64,
    /// Pa, the pitot's zero offset subtracted from `SCALED_PRESSURE.press_diff` (PX4 sends it
    /// raw: its `SENS_DPRES_OFF` is applied only to its own airspeed). `None`: PX4's
    /// `SENS_DPRES_OFF`, else the tare while disarmed, else no preview (`super::pitot_zero`).
    pub pitot_offset_pa: Option<f64>,
    /// The zero offset is PX4's `SENS_DPRES_OFF`, read with `PARAM_REQUEST_READ` at connection.
    /// `None` (absent): yes unless `pitot_offset_pa` is set; `false`: only the tare while
    /// disarmed (and no preview for a fly started armed). `true` not with `pitot_offset_pa`.
    pub pitot_offset_from_px4: Option<bool>,
}

impl Default for Telemetry {
    fn default() -> Self {
        Telemetry {
            state_source: StateSource::Auto,
            state_rate_hz: 50.0,
            pitot: PitotSource::Auto,
            pitot_rate_hz: 100.0,
            pitot_profile: None,
            i2c_bus: PathBuf::from("/dev/i2c-1"),
            state_timeout: SupervisorSettings::DEFAULT.state_timeout,
            max_position_std: 1.0,
            max_round_trip: SupervisorSettings::DEFAULT.max_round_trip,
            pitot_offset_pa: None,
            pitot_offset_from_px4: None,
        }
    }
}

impl Telemetry {
    /// PX4's `SENS_DPRES_OFF` is the zero (absent: unless an offset is configured).
    pub fn px4_offset_wanted(&self) -> bool {
        self.pitot_offset_from_px4.unwrap_or(self.pitot_offset_pa.is_none())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
/// `[control]`: the MPC flown and the per-tick rules' settings (`control::supervisor`).
pub struct Control {
    /// The pitot pipeline's preview flown (false: the wind-unaware MPC).
    pub wind_preview: bool,
    /// Offset-free MPC: the disturbance observer on (`control::disturbance`), from offboard
    /// entry on, reset on every new session and hand-over.
    pub integral: bool,
    /// s, the observer's time constant.
    pub integral_time_constant: f64,
    /// The model file's rotor drag (`[vehicle] rotor_drag`) in the MPC's model; false: the
    /// paper's eq. (2) alone.
    pub rotor_drag: bool,
    /// Turn the yaw reference slowly into the mean wind while in control (`control::heading`).
    pub heading_into_wind: bool,
    /// Failed steps in a row flown on the shifted previous solution before hand-over.
    pub max_fallback_steps: u32,
    /// Fraction of the period allowed from the state to the setpoint.
    pub deadline: f64,
    /// Deadline misses in a row that hand over (0: never).
    pub max_deadline_misses: u32,
    /// m NED, added to the position where offboard is entered.
    pub reference_offset: [f64; 3],
}

impl Default for Control {
    fn default() -> Self {
        Control {
            wind_preview: true,
            integral: true,
            integral_time_constant: crate::control::disturbance::DisturbanceSettings::DEFAULT.time_constant,
            rotor_drag: true,
            heading_into_wind: SupervisorSettings::DEFAULT.heading_into_wind,
            max_fallback_steps: SupervisorSettings::DEFAULT.max_fallback_steps,
            deadline: SupervisorSettings::DEFAULT.deadline,
            max_deadline_misses: SupervisorSettings::DEFAULT.max_deadline_misses,
            reference_offset: SupervisorSettings::DEFAULT.reference_offset,
        }
    }
}

/// A configuration that was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        /// The config file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// It is not TOML of the config's shape (an unknown field, a wrong type).
    #[error("{}: {message}", file.display())]
    Parse {
        /// The config file.
        file: PathBuf,
        /// The parser's message (it names the field).
        message: String,
    },
    /// A field's value breaks its rule.
    #[error("{}: `{field}` = {value}: {rule}", file.display())]
    Field {
        /// The config file.
        file: PathBuf,
        /// The field (`control.deadline`).
        field: String,
        /// Its value.
        value: String,
        /// The rule it breaks.
        rule: String,
    },
}

impl FlyConfig {
    /// The per-tick rules' settings (`control::supervisor`): its `[control]` and `[telemetry]`
    /// fields of the same names.
    pub fn supervisor_settings(&self) -> SupervisorSettings {
        SupervisorSettings {
            reference_offset: self.control.reference_offset,
            heading_into_wind: self.control.heading_into_wind,
            deadline: self.control.deadline,
            max_deadline_misses: self.control.max_deadline_misses,
            max_round_trip: self.telemetry.max_round_trip,
            state_timeout: self.telemetry.state_timeout,
            max_fallback_steps: self.control.max_fallback_steps,
        }
    }

    /// Reads and checks a config file.
    pub fn load(file: &Path) -> Result<FlyConfig, ConfigError> {
        let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read { file: file.into(), source })?;
        FlyConfig::parse(&text, file)
    }

    /// Parses and checks config text (`file` names it in errors).
    pub fn parse(text: &str, file: &Path) -> Result<FlyConfig, ConfigError> {
        let cfg: FlyConfig =
            toml::from_str(text).map_err(|e| ConfigError::Parse { file: file.into(), message: e.to_string() })?;
        cfg.check(file)?;
        Ok(cfg)
    }

    /// The range checks serde cannot express.
    pub fn check(&self, file: &Path) -> Result<(), ConfigError> {
        let field = |field: &str, value: f64, rule: &str| ConfigError::Field {
            file: file.into(),
            field: field.into(),
            value: value.to_string(),
            rule: rule.into(),
        };
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(field(name, v, "must be a finite number > 0")) }
        };
        positive("telemetry.state_rate_hz", self.telemetry.state_rate_hz)?;
        positive("telemetry.pitot_rate_hz", self.telemetry.pitot_rate_hz)?;
        positive("telemetry.state_timeout", self.telemetry.state_timeout)?;
        if !(self.telemetry.max_position_std.is_finite() && self.telemetry.max_position_std >= 0.0) {
            return Err(field(
                "telemetry.max_position_std",
                self.telemetry.max_position_std,
                "must be finite and >= 0 (0: off)",
            ));
        }
        if !(self.telemetry.max_round_trip.is_finite() && self.telemetry.max_round_trip >= 0.0) {
            return Err(field(
                "telemetry.max_round_trip",
                self.telemetry.max_round_trip,
                "must be finite and >= 0 (0: off)",
            ));
        }
        positive("offboard.retry_interval", self.offboard.retry_interval)?;
        positive("offboard.heartbeat_timeout", self.offboard.heartbeat_timeout)?;
        positive("offboard.handover_timeout", self.offboard.handover_timeout)?;
        if !(self.offboard.stream_before_switch.is_finite() && self.offboard.stream_before_switch >= 1.0) {
            return Err(field(
                "offboard.stream_before_switch",
                self.offboard.stream_before_switch,
                "must be >= 1 s (PX4 needs setpoints for more than a second before OFFBOARD)",
            ));
        }
        if self.telemetry.pitot_offset_from_px4 == Some(true)
            && let Some(o) = self.telemetry.pitot_offset_pa
        {
            return Err(field(
                "telemetry.pitot_offset_pa",
                o,
                "cannot be set with telemetry.pitot_offset_from_px4 = true (choose one)",
            ));
        }
        if let Some(m) = self.offboard.takeover.iter().find(|m| m.is_failsafe()) {
            return Err(ConfigError::Field {
                file: file.into(),
                field: "offboard.takeover".into(),
                value: format!("{:?}", m.name()),
                rule:
                    "is a failsafe mode of PX4's: fly never takes the vehicle over from it (name hold, position, ...)"
                        .into(),
            });
        }
        if self.offboard.takeover.iter().next().is_none() {
            return Err(ConfigError::Field {
                file: file.into(),
                field: "offboard.takeover".into(),
                value: "[]".into(),
                rule: "must name at least one mode (default [\"hold\", \"position\"])".into(),
            });
        }
        if self.offboard.max_requests == 0 {
            return Err(field("offboard.max_requests", 0.0, "must be >= 1"));
        }
        if !(self.control.deadline.is_finite() && self.control.deadline > 0.0 && self.control.deadline <= 1.0) {
            return Err(field(
                "control.deadline",
                self.control.deadline,
                "must be in (0, 1] (a fraction of the period)",
            ));
        }
        positive("control.integral_time_constant", self.control.integral_time_constant)?;
        for (i, v) in self.control.reference_offset.iter().enumerate() {
            if !v.is_finite() {
                return Err(field(&format!("control.reference_offset[{i}]"), *v, "must be finite"));
            }
        }
        if self.control.max_fallback_steps as usize > mpc_generated::N {
            return Err(field(
                "control.max_fallback_steps",
                f64::from(self.control.max_fallback_steps),
                &format!("must be <= N = {} (the shifted solution runs out)", mpc_generated::N),
            ));
        }
        self.thrust
            .model(ThrustModel::default().hover_throttle)
            .check()
            .map_err(|(name, v, rule)| field(&format!("thrust.{name}"), v, rule))?;
        if self.telemetry.pitot == PitotSource::I2c && !cfg!(feature = "i2c") {
            return Err(ConfigError::Field {
                file: file.into(),
                field: "telemetry.pitot".into(),
                value: "\"i2c\"".into(),
                rule: "this build has no I2C support (build with --features i2c)".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pitot_offset_comes_from_px4_or_the_config_not_both() {
        let f = Path::new("fly.toml");
        let c = FlyConfig::parse("[telemetry]\npitot_offset_from_px4 = true\n", f).unwrap();
        assert!(c.telemetry.px4_offset_wanted() && c.telemetry.pitot_offset_pa.is_none());
        // Absent: PX4's unless an offset is configured.
        assert!(FlyConfig::default().telemetry.px4_offset_wanted());
        let c = FlyConfig::parse("[telemetry]\npitot_offset_pa = 1.0\n", f).unwrap();
        assert!(!c.telemetry.px4_offset_wanted());
        let c = FlyConfig::parse("[telemetry]\npitot_offset_from_px4 = false\n", f).unwrap();
        assert!(!c.telemetry.px4_offset_wanted());
        let both = "[telemetry]\npitot_offset_from_px4 = true\npitot_offset_pa = 1.0\n";
        let e = FlyConfig::parse(both, f).unwrap_err().to_string();
        assert!(e.contains("telemetry.pitot_offset_pa") && e.contains("choose one"), "{e}");
    }

    #[test]
    fn empty_file_is_the_defaults_and_errors_name_file_field_and_value() {
        let f = Path::new("fly.toml");
        assert_eq!(FlyConfig::parse("", f).unwrap(), FlyConfig::default());
        let c =
            FlyConfig::parse("[thrust]\nhover_throttle = 0.62\n[offboard]\nhandover_mode = \"position\"\n", f).unwrap();
        assert_eq!(c.thrust.hover_throttle, Some(0.62));
        let e = FlyConfig::parse("[thrust]\nhover_throttle = 1.5\n", f).unwrap_err().to_string();
        assert!(e.contains("fly.toml") && e.contains("thrust.hover_throttle") && e.contains("1.5"), "{e}");
        let e = FlyConfig::parse("[thrust]\nhover = 0.5\n", f).unwrap_err().to_string();
        assert!(e.contains("fly.toml") && e.contains("hover"), "{e}");
        let e = FlyConfig::parse("[telemetry]\nstate_source = \"gps\"\n", f).unwrap_err().to_string();
        assert!(e.contains("state_source") && e.contains("gps"), "{e}");
        let e = FlyConfig::parse("[offboard]\nstream_before_switch = 0.5\n", f).unwrap_err().to_string();
        assert!(e.contains("offboard.stream_before_switch") && e.contains("0.5"), "{e}");
        let e = FlyConfig::parse("[control]\nintegral_time_constant = -2.0\n", f).unwrap_err().to_string();
        assert!(e.contains("control.integral_time_constant") && e.contains("-2"), "{e}");
        let e = FlyConfig::parse("[telemetry]\nmax_round_trip = -0.1\n", f).unwrap_err().to_string();
        assert!(e.contains("telemetry.max_round_trip") && e.contains("-0.1"), "{e}");
        assert_eq!(FlyConfig::parse("[telemetry]\nmax_round_trip = 0\n", f).unwrap().telemetry.max_round_trip, 0.0);
        for failsafe in ["rtl", "land"] {
            let text = format!("[offboard]\ntakeover = [\"hold\", \"{failsafe}\"]\n");
            let e = FlyConfig::parse(&text, f).unwrap_err().to_string();
            assert!(e.contains("fly.toml") && e.contains("offboard.takeover") && e.contains(failsafe), "{e}");
        }
        let e = FlyConfig::parse("[offboard]\ntakeover = []\n", f).unwrap_err().to_string();
        assert!(e.contains("offboard.takeover") && e.contains("[]"), "{e}");
        let e = FlyConfig::parse("[offboard]\ntakeover = [\"orbit\"]\n", f).unwrap_err().to_string();
        assert!(e.contains("fly.toml") && e.contains("orbit"), "{e}");
        let c = FlyConfig::parse("[offboard]\ntakeover = [\"altitude\"]\n", f).unwrap();
        assert_eq!(c.offboard.takeover.to_toml(), "[\"altitude\"]");
        assert_eq!(FlyConfig::default().offboard.takeover.to_toml(), "[\"hold\", \"position\"]");
        let paper = FlyConfig::parse("[control]\nintegral = false\n", f).unwrap();
        assert!(!paper.control.integral && FlyConfig::default().control.integral);
    }
}
