//! The model file's schema: its tables, TOML loading, validation and the content hash.
use crate::{NU, NX, Params, STATE_NAMES};
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// A model file that failed to load: which file, which field, which value, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError {
    /// The model file.
    pub file: PathBuf,
    /// Dotted path of the field (`vehicle.mass`), empty when the file itself is unreadable.
    pub field: String,
    /// The offending value as written (or a description when there is none).
    pub value: String,
    /// Why the value was refused.
    pub reason: String,
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.reason)
        } else {
            write!(f, "{}: field `{}` = {}: {}", self.file.display(), self.field, self.value, self.reason)
        }
    }
}

impl std::error::Error for ModelError {}

/// The vehicle without boom: mass and drag.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    /// The vehicle's name (reports).
    pub name: String,
    /// kg, the drone without boom and sensor.
    pub mass: f64,
    /// Drag coefficient Cd (-).
    pub drag_coefficient: f64,
    /// Effective frontal area A (m^2).
    pub frontal_area: f64,
    /// kg/s, linear rotor drag `d_x, d_y, d_z` on the air-relative velocity in body axes,
    /// `F = -R diag(d) R^T (v - v^w)` (the rotor-drag literature's H-force and induced-inflow
    /// damping). Absent: zeros, the paper's eq. (2). Run-time parameters (`Params::rotor_drag`):
    /// `windmpc identify` fits them from flight logs.
    #[serde(default)]
    pub rotor_drag: [f64; 3],
}

/// The boom carrying the pitot-static probe ahead of the vehicle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Boom {
    /// m, sensor-to-drone distance D.
    pub length: f64,
    /// kg/m.
    pub linear_density: f64,
    /// kg.
    pub sensor_mass: f64,
}

/// The air and gravity (`[environment]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// kg/m^3.
    pub air_density: f64,
    /// m/s^2.
    pub gravity: f64,
}

/// The horizon (`[horizon]`), baked into the generated solver.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Horizon {
    /// N, the number of shooting intervals.
    pub steps: usize,
    /// Ts in seconds.
    pub sample_time: f64,
    /// RK4 steps per interval.
    pub rk4_substeps: usize,
}

/// Diagonal weights of the OCP (Q, R on `u - u_hover`, P) and the penalty of the soft state
/// bounds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Q, the stage weights on `x`.
    pub state: [f64; NX],
    /// R, the weights on `u - u_hover`.
    pub input: [f64; NU],
    /// P, the terminal weights on `x`.
    pub terminal: [f64; NX],
    /// Exact L1 penalty on the violation `s` of a state bound, in cost per unit of that state
    /// (1/rad for a tilt bound): the OCP cost gains `slack_l1 s + slack_l2 s^2` per bound and
    /// stage. Large enough, the bounds hold exactly whenever they can. Required when a state
    /// bound is finite.
    #[serde(default)]
    pub slack_l1: Option<f64>,
    /// Quadratic penalty on the same violation (cost per unit of the state squared), > 0.
    #[serde(default)]
    pub slack_l2: Option<f64>,
}

/// Default bounds; their values can change at run time, their structure (which state bounds are
/// finite) is fixed at build time.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelBounds {
    /// Thrust bounds as multiples of the MPC weight m g.
    pub thrust_over_weight: [f64; 2],
    /// rad/s, symmetric bounds on the body rates.
    pub body_rate_max: [f64; 3],
    /// Lower state bounds on stages 1..N (`-inf`: none).
    pub state_lower: [f64; NX],
    /// Upper state bounds on stages 1..N (`inf`: none).
    pub state_upper: [f64; NX],
}

/// The wind-sensing pipeline (run time only).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pitot {
    /// Hz.
    pub sample_rate: f64,
    /// -, alpha_EMA at the sensor rate, in (0, 1].
    pub ema_alpha: f64,
    /// s.
    pub rolling_max_window: f64,
    /// m/s.
    pub v_threshold: f64,
    /// m/s.
    pub sigmoid_width: f64,
    /// s.
    pub moving_average_window: f64,
    /// s.
    pub buffer_duration: f64,
    /// inH2O, the sensor's +- range.
    pub full_scale: f64,
    /// s, longest hole between used samples that the preview interpolates across.
    pub max_gap: f64,
    /// s, a reading bit-identical for this long means the sensor is stuck (inf disables).
    pub stuck_window: f64,
    /// deg, increasing.
    pub cp_alpha_deg: Vec<f64>,
    /// -, the pressure coefficient at each of `cp_alpha_deg`.
    pub cp_value: Vec<f64>,
    /// Add the boom tip's velocity back to the reading (off in the paper).
    pub motion_compensation: bool,
    /// Shift timestamps by the EMA's group delay (off in the paper).
    pub delay_compensation: bool,
    /// The first filtering stage: `"ema"` (the paper's, the default) or `"kalman"`.
    #[serde(default)]
    pub estimator: WindEstimator,
    /// The Kalman estimator's wind and sensor model (`[pitot.kalman]`; used with
    /// `estimator = "kalman"`).
    #[serde(default)]
    pub kalman: KalmanSettings,
}

/// The first filtering stage of the wind pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WindEstimator {
    /// The paper's exponential moving average (`ema_alpha`).
    #[default]
    Ema,
    /// A Kalman filter on a mean-plus-turbulence wind model (`[pitot.kalman]`).
    Kalman,
}

/// The Kalman wind estimator's model (`runtime/src/wind/kalman.rs`). The defaults are
/// assumptions, stated with the model files' values.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanSettings {
    /// Pa rms, the pressure noise of one reading (sensor and vibration).
    pub noise_pa: f64,
    /// -, the turbulence's standard deviation over the mean wind.
    pub turbulence_intensity: f64,
    /// s, the turbulence's integral time scale (its first-order correlation time).
    pub integral_time: f64,
    /// m/s per sqrt(s), how fast the mean wind wanders.
    pub mean_walk: f64,
}

impl Default for KalmanSettings {
    fn default() -> Self {
        KalmanSettings { noise_pa: 1.5, turbulence_intensity: 0.15, integral_time: 1.0, mean_walk: 0.05 }
    }
}

/// A field of one table that failed a check: the field's name within the table, its value, why.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldIssue {
    /// The field's name within its table.
    pub field: String,
    /// The value as written.
    pub value: String,
    /// Why it was refused.
    pub reason: String,
}

impl Pitot {
    /// Checks the table's values (the model loader and the wind pipeline both call this).
    pub fn check(&self) -> Result<(), FieldIssue> {
        let p = self;
        positive("sample_rate", p.sample_rate)?;
        if !(p.ema_alpha > 0.0 && p.ema_alpha <= 1.0) {
            return Err(err("ema_alpha", fmt_f64(p.ema_alpha), "must be in (0, 1]"));
        }
        non_negative("rolling_max_window", p.rolling_max_window)?;
        positive("kalman.noise_pa", p.kalman.noise_pa)?;
        positive("kalman.turbulence_intensity", p.kalman.turbulence_intensity)?;
        positive("kalman.integral_time", p.kalman.integral_time)?;
        non_negative("kalman.mean_walk", p.kalman.mean_walk)?;
        positive("v_threshold", p.v_threshold)?;
        positive("sigmoid_width", p.sigmoid_width)?;
        positive("moving_average_window", p.moving_average_window)?;
        positive("buffer_duration", p.buffer_duration)?;
        positive("full_scale", p.full_scale)?;
        positive("max_gap", p.max_gap)?;
        if p.stuck_window.is_nan() || p.stuck_window <= 0.0 {
            return Err(err("stuck_window", fmt_f64(p.stuck_window), "must be > 0 (inf disables)"));
        }
        if p.cp_alpha_deg.len() < 2 || p.cp_alpha_deg.len() != p.cp_value.len() {
            return Err(err(
                "cp_value",
                format!("{} entries", p.cp_value.len()),
                &format!("needs at least 2 entries and as many as cp_alpha_deg ({})", p.cp_alpha_deg.len()),
            ));
        }
        for (i, w) in p.cp_alpha_deg.windows(2).enumerate() {
            if w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater) {
                return Err(err(&format!("cp_alpha_deg[{}]", i + 1), fmt_f64(w[1]), "must be strictly increasing"));
            }
        }
        for (i, &v) in p.cp_value.iter().enumerate() {
            positive(&format!("cp_value[{i}]"), v)?;
        }
        Ok(())
    }
}

/// Simulator-only data: the plant, its PX4-like inner loops and its sensors (run time only).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Simulator {
    /// kg m^2, diagonal inertia of the drone without boom.
    pub inertia_drone: [f64; 3],
    /// m, centre to motor.
    pub arm_length: f64,
    /// s, first-order motor thrust lag.
    pub motor_time_constant: f64,
    /// N, one motor's thrust at full command (thrust is linear in the command, PX4's
    /// `THR_MDL_FAC = 0`).
    pub motor_thrust_max: f64,
    /// m, yaw reaction torque per newton of motor thrust.
    pub motor_torque_coefficient: f64,
    /// m, propeller radius (rotor downwash at the probe).
    pub rotor_radius: f64,
    /// Whether the boom's shift of the centre of mass is balanced by a counterweight.
    pub boom_counterweighted: bool,
    /// Hz, rigid-body integration rate.
    pub physics_rate: f64,
    /// s, from an MPC command to the rate controller.
    pub command_latency: f64,
    /// Pa rms, pressure noise at the probe.
    pub pitot_noise_pa: f64,
    /// m, decay length of the rotor downwash at the probe beyond the rotor disks.
    pub downwash_decay_length: f64,
    /// PX4's body-rate PID and mixer (`[simulator.rate_control]`).
    pub rate_control: RateControl,
    /// PX4's position mode, the `px4` baseline (`[simulator.position_control]`).
    pub position_control: PositionControl,
    /// The plant's aerodynamics and motors beyond eq. (2): what the MPC does not model.
    pub aero: Aero,
    /// The inner loop's gyro filtering, the estimate's and link's timing jitter, the run-to-run
    /// spread of the vehicle.
    pub sensing: Sensing,
    /// The simulated probe's own response to the flow angle.
    pub probe: Probe,
    /// The estimate's errors indoors (motion capture).
    pub estimate_indoor: EstimateNoise,
    /// The estimate's errors outdoors (GPS).
    pub estimate_outdoor: EstimateNoise,
    /// The raw sensors the vehicle gives PX4 when it flies behind the real autopilot (PX4's
    /// simulator protocol): IMU, magnetometer, barometer, GPS and motion capture.
    #[serde(default)]
    pub hil: HilSensors,
}

/// Rotor aerodynamics, motors, body and boom drag and the rotor's flow at the probe: the
/// physics of the plant that the MPC's eq. (2) leaves out. Every number names its source in the
/// model file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aero {
    /// N/(rad/s)^2, static thrust `k_f omega^2` of one rotor.
    pub thrust_coefficient: f64,
    /// rad/s, rotor speed at full command.
    pub rotor_speed_max: f64,
    /// rad/s, rotor speed at zero command (armed idle).
    pub rotor_speed_min: f64,
    /// s, rotor-speed time constant when spinning up.
    pub time_constant_up: f64,
    /// s, ... when spinning down.
    pub time_constant_down: f64,
    /// -, PX4's `THR_MDL_FAC`: the command's thrust model `c = (1 - f) u + f u^2`.
    pub thrust_model_factor: f64,
    /// N/((rad/s)(m/s)), in-plane rotor drag (H-force) per rotor speed and in-plane airspeed.
    pub rotor_drag_coefficient: f64,
    /// N/((rad/s)(m/s)), thrust change per rotor speed and axial airspeed (induced inflow).
    pub inflow_coefficient: f64,
    /// N/(m/s)^2, thrust gain per in-plane airspeed squared (translational lift).
    pub translational_lift_coefficient: f64,
    /// N m/((rad/s)(m/s)), blade-flapping hub moment per rotor speed and in-plane airspeed.
    pub flapping_coefficient: f64,
    /// m, height of the rotor plane above the centre of mass.
    pub hub_height: f64,
    /// m^2, body drag area `Cd A` along body x, y, z.
    pub body_drag_area: [f64; 3],
    /// m, outer diameter of the boom tube.
    pub boom_diameter: f64,
    /// -, drag coefficient of the boom in cross-flow.
    pub boom_drag_coefficient: f64,
    /// Blades per rotor (blade-passage frequency at the probe).
    pub blades: f64,
    /// -, rms pressure pulsation at the probe's ports over the disk loading `T / A`, at one rotor
    /// radius from the tip path.
    pub blade_passage_pressure: f64,
}

/// The simulated pitot-static probe's true response: its pressure coefficient against the angle
/// between the boom axis and the flow it sees (the plant's probe; the pipeline inverts its own
/// calibration, `[pitot] cp_*`, and never reads this table).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Probe {
    /// deg, from 0 to 90, strictly increasing (beyond 90 deg, flow from behind, the probe reads
    /// minus the mirrored value).
    pub cp_alpha_deg: Vec<f64>,
    /// -, `(p_t - p_s) / (rho V^2 / 2)` at those angles.
    pub cp_value: Vec<f64>,
    /// deg, the largest angle of the table that is measured (the entries beyond it are
    /// assumptions): the simulator counts the readings taken beyond it.
    pub measured_to_deg: f64,
}

impl Probe {
    /// The coefficient at `alpha_deg` in `[0, 90]`, linear between the table's angles.
    pub fn cp(&self, alpha_deg: f64) -> f64 {
        let (a, v) = (&self.cp_alpha_deg, &self.cp_value);
        let k = a.iter().rposition(|&d| d <= alpha_deg).unwrap_or(0).min(a.len() - 2);
        let f = (alpha_deg - a[k]) / (a[k + 1] - a[k]);
        v[k] + f * (v[k + 1] - v[k])
    }

    fn check(&self) -> Result<(), FieldIssue> {
        let (a, v) = (&self.cp_alpha_deg, &self.cp_value);
        if a.len() < 2 || a.len() != v.len() {
            return Err(err(
                "cp_value",
                format!("{} entries", v.len()),
                &format!("needs at least 2 entries and as many as cp_alpha_deg ({})", a.len()),
            ));
        }
        if a[0] != 0.0 {
            return Err(err("cp_alpha_deg[0]", fmt_f64(a[0]), "must be 0 (the table starts on the boom axis)"));
        }
        let last = a.len() - 1;
        if a[last] != 90.0 {
            return Err(err(&format!("cp_alpha_deg[{last}]"), fmt_f64(a[last]), "must be 90 (flow across the boom)"));
        }
        for (i, w) in a.windows(2).enumerate() {
            if w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater) {
                return Err(err(&format!("cp_alpha_deg[{}]", i + 1), fmt_f64(w[1]), "must be strictly increasing"));
            }
        }
        for (i, &c) in v.iter().enumerate() {
            if !(-2.0..=2.0).contains(&c) {
                return Err(err(&format!("cp_value[{i}]"), fmt_f64(c), "must be a number in [-2, 2]"));
            }
        }
        if !(0.0..=90.0).contains(&self.measured_to_deg) {
            return Err(err("measured_to_deg", fmt_f64(self.measured_to_deg), "must be in [0, 90]"));
        }
        Ok(())
    }
}

/// Gyro filtering, timing jitter and the spread of the vehicle between runs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensing {
    /// Hz, PX4 `IMU_GYRO_CUTOFF`: second-order low-pass on the gyro the rate loop reads.
    pub gyro_cutoff: f64,
    /// Hz, PX4 `IMU_GYRO_NF0_FRQ` (0: off).
    pub gyro_notch_frequency: f64,
    /// Hz, PX4 `IMU_GYRO_NF0_BW`.
    pub gyro_notch_bandwidth: f64,
    /// s, one-sigma jitter of the estimate's latency.
    pub estimate_jitter: f64,
    /// s, one-sigma jitter of the offboard link (MPC command to the rate loop).
    pub link_jitter: f64,
    /// Relative one-sigma spread between runs of mass, drag areas, rotor coefficients (thrust,
    /// drag), hover thrust (through the thrust coefficient) and motor time constants.
    pub spread_mass: f64,
    /// Relative one-sigma spread of the drag areas.
    pub spread_drag: f64,
    /// Relative one-sigma spread of the rotor coefficients.
    pub spread_thrust: f64,
    /// Relative one-sigma spread of the motor time constants.
    pub spread_motor_time: f64,
}

/// PX4's body-rate PID (mc_rate_control) and the quad-X mixer.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateControl {
    /// Hz.
    pub loop_rate: f64,
    /// Per axis (roll, pitch, yaw), normalized torque per rad/s.
    pub p: [f64; 3],
    /// Integral gains per axis.
    pub i: [f64; 3],
    /// Derivative gains per axis (on the measured rate).
    pub d: [f64; 3],
    /// Integrator limits per axis.
    pub integrator_limit: [f64; 3],
    /// Hz, low-pass on the measured rate derivative of the D term.
    pub d_cutoff: f64,
    /// Motor command per unit roll or pitch torque command.
    pub mixer_roll_pitch: f64,
    /// Motor command per unit yaw torque command.
    pub mixer_yaw: f64,
}

/// PX4's position mode: position P, velocity PID, attitude P (the `px4` baseline).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionControl {
    /// Hz.
    pub loop_rate: f64,
    /// 1/s, (x, y, z).
    pub position_p: [f64; 3],
    /// 1/s, velocity P gains (x, y, z).
    pub velocity_p: [f64; 3],
    /// 1/s^2, velocity I gains.
    pub velocity_i: [f64; 3],
    /// -, velocity D gains.
    pub velocity_d: [f64; 3],
    /// Hz.
    pub velocity_d_cutoff: f64,
    /// m/s: horizontal, up, down.
    pub velocity_max: [f64; 3],
    /// deg, the largest tilt the cascade commands (`MPC_TILTMAX_AIR`).
    pub tilt_max_deg: f64,
    /// Normalized collective thrust floor.
    pub thrust_min: f64,
    /// 1/s, roll, pitch, yaw.
    pub attitude_p: [f64; 3],
    /// deg/s.
    pub rate_max_deg: [f64; 3],
}

/// The raw sensors of the vehicle behind PX4 (`[simulator.hil]`): what PX4's EKF2 fuses, where
/// the in-process runs take a fused estimate ([`EstimateNoise`]) instead. GPS and motion capture
/// take their errors from `estimate_outdoor` and `estimate_indoor`; these are the rest.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HilSensors {
    /// Hz, HIL_SENSOR messages (PX4 SITL integrates its IMU at 250 Hz, IMU_INTEG_RATE).
    pub sensor_rate: f64,
    /// rad/s/sqrt(Hz), white gyro noise.
    pub gyro_noise_density: f64,
    /// m/s^2/sqrt(Hz), white accelerometer noise.
    pub accel_noise_density: f64,
    /// gauss rms per sample, magnetometer noise.
    pub mag_noise: f64,
    /// m rms per sample, barometric altitude noise.
    pub baro_noise: f64,
    /// Hz, HIL_GPS messages outdoors.
    pub gps_rate: f64,
    /// Hz, motion-capture poses (VISION_POSITION_ESTIMATE) indoors.
    pub mocap_rate: f64,
}

impl Default for HilSensors {
    fn default() -> Self {
        HilSensors {
            sensor_rate: 250.0,
            gyro_noise_density: 0.00018665,
            accel_noise_density: 0.00186,
            mag_noise: 0.001,
            baro_noise: 0.05,
            gps_rate: 10.0,
            mocap_rate: 50.0,
        }
    }
}

/// The state estimate's errors (motion capture indoors, GPS outdoors).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateNoise {
    /// m rms, white.
    pub position_noise: f64,
    /// m rms of a first-order Gauss-Markov position error.
    pub position_drift: f64,
    /// s, its correlation time.
    pub drift_time: f64,
    /// m/s rms.
    pub velocity_noise: f64,
    /// rad rms.
    pub attitude_noise: f64,
    /// s.
    pub latency: f64,
}

/// Named overrides of the `[pitot]` table (`[pitot_profiles.NAME]`), e.g. the paper's indoor `T_MA`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PitotProfile {
    /// s, replaces `pitot.moving_average_window`.
    pub moving_average_window: Option<f64>,
}

/// A validated model file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// `[vehicle]`.
    pub vehicle: Vehicle,
    /// `[boom]`.
    pub boom: Boom,
    /// `[environment]`.
    pub environment: Environment,
    /// `[horizon]`.
    pub horizon: Horizon,
    /// `[weights]`.
    pub weights: Weights,
    /// `[bounds]`.
    pub bounds: ModelBounds,
    /// `[pitot]`.
    pub pitot: Pitot,
    /// Named pipeline profiles (`[pitot_profiles.indoor]`), applied with [`Model::pitot_profile`].
    #[serde(default)]
    pub pitot_profiles: std::collections::BTreeMap<String, PitotProfile>,
    /// `[simulator]`: the simulated vehicle.
    pub simulator: Simulator,
}

impl Model {
    /// Reads and validates a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ModelError {
            file: path.to_path_buf(),
            field: String::new(),
            value: String::new(),
            reason: format!("cannot read: {e}"),
        })?;
        Model::parse(&text, path)
    }

    /// Parses and validates model text; `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Model, ModelError> {
        let model: Model = toml::from_str(text).map_err(|e| parse_error(file, text, &e))?;
        model.validate(file)?;
        Ok(model)
    }

    /// Mass of the boom and its sensor (kg).
    pub fn boom_mass(&self) -> f64 {
        self.boom.linear_density * self.boom.length + self.boom.sensor_mass
    }

    /// The MPC mass: drone + boom + sensor (kg).
    pub fn mpc_mass(&self) -> f64 {
        self.vehicle.mass + self.boom_mass()
    }

    /// The `[pitot]` table with the named profile's overrides (`None`: the table as written).
    pub fn pitot_profile(&self, name: Option<&str>) -> Result<Pitot, FieldIssue> {
        let Some(name) = name else { return Ok(self.pitot.clone()) };
        let Some(profile) = self.pitot_profiles.get(name) else {
            let known: Vec<&str> = self.pitot_profiles.keys().map(String::as_str).collect();
            return Err(err("pitot_profiles", name.to_string(), &format!("no such profile (known: {known:?})")));
        };
        let mut pitot = self.pitot.clone();
        if let Some(w) = profile.moving_average_window {
            pitot.moving_average_window = w;
        }
        pitot.check().map_err(|i| FieldIssue { field: format!("pitot_profiles.{name}.{}", i.field), ..i })?;
        Ok(pitot)
    }

    /// The prediction model's run-time parameters for this file's vehicle and boom.
    pub fn params(&self) -> Params {
        self.params_for_boom(self.boom.length)
    }

    /// The prediction model's run-time parameters with a boom of `length` m instead of the
    /// file's (the MPC mass is drone + boom + sensor; drag and air density are the file's): a
    /// boom-length sweep needs no rebuild.
    pub fn params_for_boom(&self, length: f64) -> Params {
        Params {
            mass: self.vehicle.mass + self.boom.linear_density * length + self.boom.sensor_mass,
            drag_area: self.drag_area(),
            air_density: self.environment.air_density,
            disturbance: [0.0; 3],
            rotor_drag: self.vehicle.rotor_drag,
        }
    }

    /// Cd * A (m^2).
    pub fn drag_area(&self) -> f64 {
        self.vehicle.drag_coefficient * self.vehicle.frontal_area
    }

    /// `[slack_l1, slack_l2]` of the soft state bounds (zeros when the model has none).
    pub fn slack_weights(&self) -> [f64; 2] {
        [self.weights.slack_l1.unwrap_or(0.0), self.weights.slack_l2.unwrap_or(0.0)]
    }

    /// Indices of the states with at least one finite bound: each becomes a QP row per stage.
    pub fn bounded_states(&self) -> Vec<usize> {
        (0..NX).filter(|&i| self.bounds.state_lower[i].is_finite() || self.bounds.state_upper[i].is_finite()).collect()
    }

    fn validate(&self, file: &Path) -> Result<(), ModelError> {
        self.check().map_err(|i| ModelError {
            file: file.to_path_buf(),
            field: i.field,
            value: i.value,
            reason: i.reason,
        })
    }

    /// Checks every field; the issue names the field by its dotted path.
    fn check(&self) -> Result<(), FieldIssue> {
        positive("vehicle.mass", self.vehicle.mass)?;
        positive("vehicle.drag_coefficient", self.vehicle.drag_coefficient)?;
        positive("vehicle.frontal_area", self.vehicle.frontal_area)?;
        for (i, &v) in self.vehicle.rotor_drag.iter().enumerate() {
            non_negative(&format!("vehicle.rotor_drag[{i}]"), v)?;
        }
        non_negative("boom.length", self.boom.length)?;
        non_negative("boom.linear_density", self.boom.linear_density)?;
        non_negative("boom.sensor_mass", self.boom.sensor_mass)?;
        positive("environment.air_density", self.environment.air_density)?;
        positive("environment.gravity", self.environment.gravity)?;
        if self.horizon.steps == 0 {
            return Err(err("horizon.steps", "0".into(), "must be at least 1"));
        }
        if self.horizon.steps > 400 {
            return Err(err("horizon.steps", self.horizon.steps.to_string(), "must be at most 400 (dense condensing)"));
        }
        positive("horizon.sample_time", self.horizon.sample_time)?;
        if self.horizon.rk4_substeps == 0 || self.horizon.rk4_substeps > 8 {
            return Err(err("horizon.rk4_substeps", self.horizon.rk4_substeps.to_string(), "must be between 1 and 8"));
        }
        for (name, values) in [
            ("weights.state", &self.weights.state[..]),
            ("weights.input", &self.weights.input[..]),
            ("weights.terminal", &self.weights.terminal[..]),
        ] {
            for (i, &v) in values.iter().enumerate() {
                non_negative(&format!("{name}[{i}]"), v)?;
            }
        }
        for (i, &v) in self.weights.input.iter().enumerate() {
            if v <= 0.0 {
                return Err(err(
                    &format!("weights.input[{i}]"),
                    fmt_f64(v),
                    "must be > 0 (R must be positive definite)",
                ));
            }
        }
        for (name, value) in [("weights.slack_l1", self.weights.slack_l1), ("weights.slack_l2", self.weights.slack_l2)]
        {
            match value {
                Some(v) => positive(name, v)?,
                None if !self.bounded_states().is_empty() => {
                    return Err(err(name, "(missing)".into(), "required when a state bound is finite (soft bounds)"));
                }
                None => {}
            }
        }
        let [tlo, thi] = self.bounds.thrust_over_weight;
        non_negative("bounds.thrust_over_weight[0]", tlo)?;
        positive("bounds.thrust_over_weight[1]", thi)?;
        if tlo > thi {
            return Err(err(
                "bounds.thrust_over_weight",
                format!("[{}, {}]", fmt_f64(tlo), fmt_f64(thi)),
                "lower bound > upper bound",
            ));
        }
        for (i, &v) in self.bounds.body_rate_max.iter().enumerate() {
            positive(&format!("bounds.body_rate_max[{i}]"), v)?;
        }
        for i in 0..NX {
            let (lo, hi) = (self.bounds.state_lower[i], self.bounds.state_upper[i]);
            if lo.is_nan() {
                return Err(err(&format!("bounds.state_lower[{i}]"), fmt_f64(lo), "must be a number or -inf"));
            }
            if hi.is_nan() {
                return Err(err(&format!("bounds.state_upper[{i}]"), fmt_f64(hi), "must be a number or inf"));
            }
            if lo > hi {
                return Err(err(
                    &format!("bounds.state_lower[{i}]"),
                    fmt_f64(lo),
                    &format!("lower bound > upper bound ({}) for state {}", fmt_f64(hi), STATE_NAMES[i]),
                ));
            }
        }
        self.pitot.check().map_err(|i| FieldIssue { field: format!("pitot.{}", i.field), ..i })?;
        let s = &self.simulator;
        for (i, &v) in s.inertia_drone.iter().enumerate() {
            positive(&format!("simulator.inertia_drone[{i}]"), v)?;
        }
        for (name, v) in [
            ("arm_length", s.arm_length),
            ("motor_time_constant", s.motor_time_constant),
            ("motor_thrust_max", s.motor_thrust_max),
            ("rotor_radius", s.rotor_radius),
            ("physics_rate", s.physics_rate),
            ("downwash_decay_length", s.downwash_decay_length),
            ("rate_control.loop_rate", s.rate_control.loop_rate),
            ("rate_control.d_cutoff", s.rate_control.d_cutoff),
            ("rate_control.mixer_roll_pitch", s.rate_control.mixer_roll_pitch),
            ("rate_control.mixer_yaw", s.rate_control.mixer_yaw),
            ("position_control.loop_rate", s.position_control.loop_rate),
            ("position_control.velocity_d_cutoff", s.position_control.velocity_d_cutoff),
            ("position_control.tilt_max_deg", s.position_control.tilt_max_deg),
            ("estimate_indoor.drift_time", s.estimate_indoor.drift_time),
            ("estimate_outdoor.drift_time", s.estimate_outdoor.drift_time),
            ("hil.sensor_rate", s.hil.sensor_rate),
            ("hil.gps_rate", s.hil.gps_rate),
            ("hil.mocap_rate", s.hil.mocap_rate),
        ] {
            positive(&format!("simulator.{name}"), v)?;
        }
        let a = &s.aero;
        for (name, v) in [
            ("thrust_coefficient", a.thrust_coefficient),
            ("rotor_speed_max", a.rotor_speed_max),
            ("time_constant_up", a.time_constant_up),
            ("time_constant_down", a.time_constant_down),
            ("boom_diameter", a.boom_diameter),
            ("blades", a.blades),
        ] {
            positive(&format!("simulator.aero.{name}"), v)?;
        }
        for (name, v) in [
            ("rotor_speed_min", a.rotor_speed_min),
            ("thrust_model_factor", a.thrust_model_factor),
            ("rotor_drag_coefficient", a.rotor_drag_coefficient),
            ("inflow_coefficient", a.inflow_coefficient),
            ("translational_lift_coefficient", a.translational_lift_coefficient),
            ("flapping_coefficient", a.flapping_coefficient),
            ("hub_height", a.hub_height),
            ("body_drag_area[0]", a.body_drag_area[0]),
            ("body_drag_area[1]", a.body_drag_area[1]),
            ("body_drag_area[2]", a.body_drag_area[2]),
            ("boom_drag_coefficient", a.boom_drag_coefficient),
            ("blade_passage_pressure", a.blade_passage_pressure),
        ] {
            non_negative(&format!("simulator.aero.{name}"), v)?;
        }
        if a.rotor_speed_min >= a.rotor_speed_max {
            return Err(err(
                "simulator.aero.rotor_speed_min",
                fmt_f64(a.rotor_speed_min),
                "must be below rotor_speed_max",
            ));
        }
        if a.thrust_model_factor > 1.0 {
            return Err(err("simulator.aero.thrust_model_factor", fmt_f64(a.thrust_model_factor), "must be in [0, 1]"));
        }
        s.probe.check().map_err(|i| FieldIssue { field: format!("simulator.probe.{}", i.field), ..i })?;
        let g = &s.sensing;
        positive("simulator.sensing.gyro_cutoff", g.gyro_cutoff)?;
        for (name, v) in [
            ("gyro_notch_frequency", g.gyro_notch_frequency),
            ("gyro_notch_bandwidth", g.gyro_notch_bandwidth),
            ("estimate_jitter", g.estimate_jitter),
            ("link_jitter", g.link_jitter),
            ("spread_mass", g.spread_mass),
            ("spread_drag", g.spread_drag),
            ("spread_thrust", g.spread_thrust),
            ("spread_motor_time", g.spread_motor_time),
        ] {
            non_negative(&format!("simulator.sensing.{name}"), v)?;
        }
        for (name, v) in [
            ("motor_torque_coefficient", s.motor_torque_coefficient),
            ("command_latency", s.command_latency),
            ("pitot_noise_pa", s.pitot_noise_pa),
            ("position_control.thrust_min", s.position_control.thrust_min),
        ] {
            non_negative(&format!("simulator.{name}"), v)?;
        }
        let rc = &s.rate_control;
        let pc = &s.position_control;
        for (name, values) in [
            ("rate_control.p", rc.p),
            ("rate_control.i", rc.i),
            ("rate_control.d", rc.d),
            ("rate_control.integrator_limit", rc.integrator_limit),
            ("position_control.position_p", pc.position_p),
            ("position_control.velocity_p", pc.velocity_p),
            ("position_control.velocity_i", pc.velocity_i),
            ("position_control.velocity_d", pc.velocity_d),
            ("position_control.velocity_max", pc.velocity_max),
            ("position_control.attitude_p", pc.attitude_p),
            ("position_control.rate_max_deg", pc.rate_max_deg),
        ] {
            for (i, &v) in values.iter().enumerate() {
                non_negative(&format!("simulator.{name}[{i}]"), v)?;
            }
        }
        for (table, e) in [("estimate_indoor", &s.estimate_indoor), ("estimate_outdoor", &s.estimate_outdoor)] {
            for (name, v) in [
                ("position_noise", e.position_noise),
                ("position_drift", e.position_drift),
                ("velocity_noise", e.velocity_noise),
                ("attitude_noise", e.attitude_noise),
                ("latency", e.latency),
            ] {
                non_negative(&format!("simulator.{table}.{name}"), v)?;
            }
        }
        for (name, v) in [
            ("gyro_noise_density", s.hil.gyro_noise_density),
            ("accel_noise_density", s.hil.accel_noise_density),
            ("mag_noise", s.hil.mag_noise),
            ("baro_noise", s.hil.baro_noise),
        ] {
            non_negative(&format!("simulator.hil.{name}"), v)?;
        }
        for name in self.pitot_profiles.keys() {
            self.pitot_profile(Some(name))?;
        }
        Ok(())
    }
}

/// 64-bit FNV-1a of a model file's text: identifies its content in the generated header, and
/// lets the runtime check that a model file is the one its solver was generated from.
pub fn fnv1a64(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

fn err(field: &str, value: String, reason: &str) -> FieldIssue {
    FieldIssue { field: field.to_string(), value, reason: reason.to_string() }
}

fn positive(field: &str, v: f64) -> Result<(), FieldIssue> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(err(field, fmt_f64(v), "must be a finite number > 0")) }
}

fn non_negative(field: &str, v: f64) -> Result<(), FieldIssue> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(err(field, fmt_f64(v), "must be a finite number >= 0")) }
}

/// Formats a float the way TOML writes it (`inf`, `-inf`, `nan`).
fn fmt_f64(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v}")
    }
}

/// Turns a TOML/serde error into a [`ModelError`] with the field path and the offending text.
fn parse_error(file: &Path, text: &str, e: &toml::de::Error) -> ModelError {
    let message = e.message().to_string();
    let (mut field, mut value) = (String::new(), String::from("(see line)"));
    if let Some(span) = e.span() {
        let snippet = text.get(span.clone()).unwrap_or("").trim();
        let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
        // The table in force: the header on the span's own line, or the last one before it.
        let line_end = text[span.start.min(text.len())..].find('\n').map_or(text.len(), |i| span.start + i);
        field = table_at(text, line_end).unwrap_or_default();
        if let Some(key) = key_at_line(text, span.start) {
            field = if field.is_empty() { key } else { format!("{field}.{key}") };
        }
        value = if snippet.len() > 60 || snippet.contains('\n') {
            format!("(line {line})")
        } else {
            format!("{snippet} (line {line})")
        };
    }
    if let Some(missing) = message.strip_prefix("missing field `").and_then(|m| m.split('`').next()) {
        let table = e.span().and_then(|sp| {
            let line_end = text[sp.start.min(text.len())..].find('\n').map_or(text.len(), |i| sp.start + i);
            table_at(text, line_end)
        });
        let table = table.unwrap_or_default();
        field = if table.is_empty() { missing.to_string() } else { format!("{table}.{missing}") };
        value = "(missing)".into();
    }
    ModelError { file: file.to_path_buf(), field, value, reason: message }
}

/// The `[table]` header in force at byte `pos`.
fn table_at(text: &str, pos: usize) -> Option<String> {
    text[..pos.min(text.len())].lines().rev().find_map(|l| {
        let l = l.trim();
        (l.starts_with('[') && l.ends_with(']')).then(|| l.trim_matches(['[', ']']).trim().to_string())
    })
}

/// The `key =` on the line holding byte `pos`, if that line is a key/value line.
fn key_at_line(text: &str, pos: usize) -> Option<String> {
    let start = text[..pos.min(text.len())].rfind('\n').map_or(0, |i| i + 1);
    let line = text[start..].lines().next()?;
    let (key, _) = line.split_once('=')?;
    let key = key.trim();
    (!key.is_empty() && !key.starts_with('[')).then(|| key.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_text() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/s500.toml")).unwrap()
    }

    fn parse_edit(from: &str, to: &str) -> Result<Model, ModelError> {
        let text = default_text();
        assert!(text.contains(from), "test edit target `{from}` not in s500.toml");
        Model::parse(&text.replacen(from, to, 1), Path::new("models/edited.toml"))
    }

    #[test]
    fn default_model_matches_the_paper_table() {
        let m = Model::parse(&default_text(), Path::new("models/s500.toml")).unwrap();
        assert_eq!(m.vehicle.mass, 2.06);
        assert!((m.mpc_mass() - 2.106).abs() < 1e-12);
        assert_eq!(m.horizon.steps, 30);
        assert_eq!(m.horizon.sample_time, 1.0 / 30.0);
        assert_eq!(m.weights.terminal, m.weights.state.map(|q| 2.0 * q));
        assert_eq!(m.bounded_states(), vec![6, 7]);
        assert!((m.drag_area() - 0.05).abs() < 1e-15);
    }

    #[test]
    fn negative_mass_names_file_field_value() {
        let e = parse_edit("mass = 2.06", "mass = -2.06").unwrap_err();
        assert_eq!(e.field, "vehicle.mass");
        assert_eq!(e.value, "-2.06");
        let msg = e.to_string();
        assert!(msg.contains("models/edited.toml") && msg.contains("vehicle.mass") && msg.contains("-2.06"), "{msg}");
    }

    #[test]
    fn missing_field_is_named() {
        let e = parse_edit("mass = 2.06               # kg, the drone without boom and sensor (m_drone)\n", "")
            .unwrap_err();
        assert_eq!(e.field, "vehicle.mass", "{e}");
        assert!(e.to_string().contains("missing field"), "{e}");
    }

    #[test]
    fn zero_horizon_and_bad_sample_time() {
        let e = parse_edit("steps = 30", "steps = 0").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("horizon.steps", "0"));
        let e = parse_edit("sample_time = 0.03333333333333333", "sample_time = -0.1").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("horizon.sample_time", "-0.1"));
        let e = parse_edit("sample_time = 0.03333333333333333", "sample_time = 0.0").unwrap_err();
        assert_eq!(e.field, "horizon.sample_time");
    }

    #[test]
    fn negative_weight_and_crossed_bounds() {
        let e = parse_edit("state = [5.0, 5.0, 3.0", "state = [5.0, -5.0, 3.0").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("weights.state[1]", "-5"));
        let e = parse_edit("thrust_over_weight = [0.2, 2.0]", "thrust_over_weight = [2.5, 2.0]").unwrap_err();
        assert_eq!(e.field, "bounds.thrust_over_weight");
        assert!(e.to_string().contains("lower bound > upper bound"));
        let e = parse_edit("-0.6, -0.6, -inf]", "0.7, -0.6, -inf]").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("bounds.state_lower[6]", "0.7"));
    }

    #[test]
    fn slack_weights_are_checked_and_required_with_state_bounds() {
        let m = Model::parse(&default_text(), Path::new("models/s500.toml")).unwrap();
        assert!(m.slack_weights().iter().all(|&w| w > 0.0));
        let e = parse_edit("slack_l1 = ", "slack_l1 = -").unwrap_err();
        assert_eq!(e.field, "weights.slack_l1", "{e}");
        let line = default_text().lines().find(|l| l.starts_with("slack_l2")).unwrap().to_string();
        let e = parse_edit(&line, "").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("weights.slack_l2", "(missing)"), "{e}");
        // Without state bounds the slack weights may be left out.
        let unbounded = default_text()
            .replace(&line, "")
            .replace("-0.6, -0.6, -inf]", "-inf, -inf, -inf]")
            .replace("0.6, 0.6, inf]", "inf, inf, inf]");
        let m = Model::parse(&unbounded, Path::new("models/unbounded.toml")).unwrap();
        assert!(m.bounded_states().is_empty());
        assert_eq!(m.slack_weights()[1], 0.0);
    }

    #[test]
    fn type_errors_and_unknown_fields_name_the_field() {
        let e = parse_edit("steps = 30", "steps = \"thirty\"").unwrap_err();
        assert_eq!(e.field, "horizon.steps", "{e}");
        assert!(e.value.contains("thirty"), "{e}");
        let e = parse_edit("mass = 2.06", "mas = 2.06").unwrap_err();
        assert!(e.to_string().contains("mas"), "{e}");
    }

    #[test]
    fn indoor_profile_overrides_the_moving_average_only() {
        let m = Model::parse(&default_text(), Path::new("models/s500.toml")).unwrap();
        let indoor = m.pitot_profile(Some("indoor")).unwrap();
        assert_eq!(indoor.moving_average_window, 0.1);
        assert_eq!(Pitot { moving_average_window: m.pitot.moving_average_window, ..indoor }, m.pitot);
        assert_eq!(m.pitot_profile(None).unwrap(), m.pitot);
        let e = m.pitot_profile(Some("attic")).unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("pitot_profiles", "attic"));
        let e = parse_edit("moving_average_window = 0.1 ", "moving_average_window = -0.1 ").unwrap_err();
        assert_eq!(e.field, "pitot_profiles.indoor.moving_average_window", "{e}");
    }

    #[test]
    fn simulator_fields_are_checked_by_name() {
        let e = parse_edit("motor_thrust_max = 9.0", "motor_thrust_max = 0.0").unwrap_err();
        assert_eq!(e.field, "simulator.motor_thrust_max");
        let e = parse_edit("latency = 0.02 ", "latency = -0.02 ").unwrap_err();
        assert_eq!(e.field, "simulator.estimate_outdoor.latency", "{e}");
    }

    #[test]
    fn the_probes_true_cp_table_is_checked_by_name() {
        let m = Model::parse(&default_text(), Path::new("models/s500.toml")).unwrap();
        let p = &m.simulator.probe;
        // The measured part is the paper's Fig. 2, the pipeline's calibration table.
        for (a, c) in m.pitot.cp_alpha_deg.iter().zip(&m.pitot.cp_value) {
            assert!((p.cp(*a) - c).abs() < 1e-12, "{a} deg");
        }
        assert_eq!(p.measured_to_deg, *m.pitot.cp_alpha_deg.last().unwrap());
        assert!((p.cp(45.0) - 0.5 * (p.cp(40.0) + p.cp(50.0))).abs() < 1e-12);
        let table = "cp_alpha_deg = [0.0, 10.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0";
        let e = parse_edit(table, "cp_alpha_deg = [5.0, 10.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("simulator.probe.cp_alpha_deg[0]", "5"), "{e}");
        let e = parse_edit("80.0, 90.0]", "80.0, 85.0]").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("simulator.probe.cp_alpha_deg[11]", "85"), "{e}");
        let e = parse_edit("40.0, 50.0, 60.0", "40.0, 60.0, 60.0").unwrap_err();
        assert_eq!(e.field, "simulator.probe.cp_alpha_deg[8]", "{e}");
        let e = parse_edit("0.62, 0.42, 0.25", "0.62, 4.2, 0.25").unwrap_err();
        assert_eq!((e.field.as_str(), e.value.as_str()), ("simulator.probe.cp_value[7]", "4.2"), "{e}");
        let e = parse_edit("0.04, 0.0]", "0.04]").unwrap_err();
        assert_eq!(e.field, "simulator.probe.cp_value", "{e}");
        let e = parse_edit("measured_to_deg = 40.0", "measured_to_deg = 120.0").unwrap_err();
        assert_eq!(e.field, "simulator.probe.measured_to_deg", "{e}");
    }

    #[test]
    fn unreadable_file_is_named() {
        let e = Model::load("models/does-not-exist.toml").unwrap_err();
        assert!(e.to_string().starts_with("models/does-not-exist.toml: cannot read"), "{e}");
    }
}
