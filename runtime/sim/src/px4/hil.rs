//! The vehicle behind PX4: the model file's plant, its probe in the rotors' flow and the wind
//! field, stepped one sensor period at a time, turned into what PX4's simulator interface reads
//! (HIL_SENSOR, HIL_GPS or motion capture, HIL_STATE_QUATERNION), and flown on PX4's motor
//! outputs (HIL_ACTUATOR_CONTROLS).
//!
//! # The motors
//!
//! PX4's `quad_w` mixer (airframe 10016) numbers the motors 1 front-right (CCW), 2 rear-left
//! (CCW), 3 front-left (CW), 4 rear-right (CW): the plant's own order
//! ([`crate::vehicle::MassProperties::motor_positions`], `motor_spin`), so output `i` drives
//! plant motor `i`. The mixer's geometry (the Iris is wider than long) only scales PX4's
//! allocation; its rate loop closes around our inertia and arms. PX4 applies `THR_MDL_FAC`
//! before its outputs, so an output `u` is the ESC's command (rotor speed linear in it); the
//! plant takes PX4's thrust setpoint `c = (1 - f) u + f u^2` (its `thrust_model_factor` `f`,
//! which the bridge also gives PX4 as `THR_MDL_FAC`) and inverts it back to `u` itself. Disarmed,
//! PX4 sends zeros and the motors idle on the ground.
//!
//! # The sensors (body FRD, NED; every noise from the model file's `[simulator.hil]`)
//!
//! ```text
//! accel   specific force R^T (dv/dt - g e3) over the sensor period, + N(0, accel_noise_density^2 rate)
//! gyro    body rates + N(0, gyro_noise_density^2 rate)
//! mag     the Earth's field at PX4 SITL's home (EARTH_FIELD) rotated into the body, + N(0, mag_noise^2)
//! baro    ISA pressure at home altitude + height, + N(0, baro_noise^2) in metres
//! diff    the probe's DLVR frame, decoded (its noise, quantisation and the rotors' flow), in hPa,
//!         flagged only in the HIL_SENSOR after a new sample (pitot.sample_rate)
//! GPS     (outdoors) estimate_outdoor's errors on position and velocity, at gps_rate, to PX4's home
//! mocap   (indoors) estimate_indoor's errors, VISION_POSITION_ESTIMATE at mocap_rate, PX4's local NED
//! ```
//!
//! The simulation's frame has its origin at the hover point, [`crate::sitl::HOVER_ALTITUDE`] above the
//! ground (where the in-process experiments fly); PX4's local frame has its origin on the ground
//! at home. Seeds: the spread, the probe and the GPS/motion-capture errors are drawn as
//! [`crate::SimRig`] draws them for the same seed; the IMU's from `seed * 13 ^ 0x4a11`.
use crate::estimate::StateEstimator;
use crate::pitot::{PitotSample, SimPitot};
use crate::plant::{Physics, Plant, RigidBodyState};
use crate::rig::SimRig;
use crate::vehicle::BoomConfig;
use crate::wind_field::WindField;
use mavlink::dialects::common::{
    GpsFixType, HIL_GPS_DATA, HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, HilSensorUpdatedFlags, MavMessage,
    VISION_POSITION_ESTIMATE_DATA,
};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use windmpc_model::Model;
use windmpc_runtime::wind::dlvr::Dlvr;

/// PX4 SITL's default home (`PX4_HOME_LAT`, `PX4_HOME_LON`, `PX4_HOME_ALT`): deg, deg, m AMSL.
pub use crate::sitl::PX4_SITL_HOME as HOME;

/// Gauss, NED: the Earth's field at PX4 SITL's home (Zurich; WMM2020 for 2021: 0.48 G,
/// inclination 63.5 deg, declination 2.8 deg east), which PX4's own tables also give there, so
/// its EKF2 sees a consistent heading.
pub const EARTH_FIELD: [f64; 3] = [0.2140, 0.0105, 0.4296];

/// Where the run is flown: which position sensor PX4 gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Positioning {
    /// HIL_GPS (outdoors, or the paper's simulation study: its `estimate_*` errors decide).
    Gps,
    /// Motion capture as VISION_POSITION_ESTIMATE, no GPS (indoors).
    MotionCapture,
}

/// The wind field's clock: frozen at its time 0 until the scenario starts (the vehicle takes
/// off and is handed over in the field's first instant), then running.
pub struct FieldClock<'a> {
    /// The wind the plant flies in.
    pub field: &'a dyn WindField,
    /// Plant time (s) at which the field's time 0 passes.
    pub start: Option<f64>,
}

impl FieldClock<'_> {
    fn time(&self, t: f64) -> f64 {
        self.start.map_or(0.0, |s| (t - s).max(0.0))
    }
}

impl WindField for FieldClock<'_> {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        self.field.velocity(p, self.time(t))
    }
}

/// The vehicle and its sensors (see the module doc).
pub struct HilVehicle {
    plant: Plant,
    pitot: SimPitot,
    dlvr: Dlvr,
    fix: StateEstimator,
    rng: StdRng,
    positioning: Positioning,
    substeps: u32,
    dt: f64,
    period: f64,
    ground_z: f64,
    thrust_model: f64,
    noise: windmpc_model::HilSensors,
    next_pitot: f64,
    pitot_period: f64,
    next_fix: f64,
    fix_period: f64,
    next_truth: f64,
    /// The last probe sample (for the trace) and whether HIL_SENSOR has carried it yet.
    last_pitot: Option<(PitotSample, f64, bool)>,
    commands: [f64; 4],
}

/// What one sensor period produced.
pub struct Step {
    /// Messages for PX4, in order.
    pub messages: Vec<MavMessage>,
    /// A new probe sample this period (the trace and the probe's exposure count it).
    pub pitot: Option<PitotSample>,
}

impl HilVehicle {
    /// The model's vehicle with `boom` and `physics`, on the ground below the hover point, its
    /// sensors seeded from `seed`.
    pub fn new(
        model: &Model,
        boom: &BoomConfig,
        physics: Physics,
        seed: u64,
        positioning: Positioning,
        fix_noise: &windmpc_model::EstimateNoise,
        ground_z: f64,
    ) -> HilVehicle {
        let spread = SimRig::spread(model, seed, &physics);
        let mut plant = Plant::with_physics(model, boom, physics, spread);
        plant.set_state(RigidBodyState::at_rest([0.0, 0.0, ground_z], 0.0));
        let noise = model.simulator.hil.clone();
        let period = 1.0 / noise.sensor_rate;
        let substeps = (model.simulator.physics_rate * period).ceil().max(1.0) as u32;
        let dt = period / f64::from(substeps);
        let props = plant.mass_properties().clone();
        let mut fix = StateEstimator::new(fix_noise, dt, seed.wrapping_mul(3) ^ 0xe571);
        fix.record(0.0, plant.state());
        let fix_rate = match positioning {
            Positioning::Gps => noise.gps_rate,
            Positioning::MotionCapture => noise.mocap_rate,
        };
        HilVehicle {
            pitot: SimPitot::with_flow(model, &props, seed.wrapping_mul(7) ^ 0x9170, physics.probe_flow),
            dlvr: Dlvr::new(model.pitot.full_scale),
            fix,
            rng: StdRng::seed_from_u64(seed.wrapping_mul(13) ^ 0x4a11),
            positioning,
            substeps,
            dt,
            period,
            ground_z,
            thrust_model: model.simulator.aero.thrust_model_factor,
            next_pitot: 0.0,
            pitot_period: 1.0 / model.pitot.sample_rate,
            next_fix: 0.0,
            fix_period: 1.0 / fix_rate,
            next_truth: 0.0,
            last_pitot: None,
            commands: [0.0; 4],
            noise,
            plant,
        }
    }

    /// s, one sensor period (the lockstep step).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// s, the plant's time (PX4's clock is this, in microseconds).
    pub fn time(&self) -> f64 {
        self.plant.time()
    }

    /// The plant's state.
    pub fn state(&self) -> &RigidBodyState {
        self.plant.state()
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The hover thrust setpoint PX4 should start from (`MPC_THR_HOVER`): the nominal vehicle's.
    pub fn hover_setpoint(&self) -> f64 {
        self.plant.hover_command()
    }

    /// PX4's motor outputs (HIL_ACTUATOR_CONTROLS `controls[0..4]`, ESC commands in [0, 1]);
    /// disarmed, the motors get zero.
    pub fn set_outputs(&mut self, outputs: [f32; 4], armed: bool) {
        let f = self.thrust_model;
        self.commands = if armed {
            outputs.map(|u| {
                let u = f64::from(u).clamp(0.0, 1.0);
                (1.0 - f) * u + f * u * u
            })
        } else {
            [0.0; 4]
        };
    }

    /// Advances one sensor period in `field` and returns what PX4 gets for the new time.
    pub fn step(&mut self, field: &dyn WindField) -> Step {
        let v0 = self.plant.state().velocity;
        let mut new_pitot = None;
        for _ in 0..self.substeps {
            let t = self.plant.time();
            if t + 1e-9 >= self.next_pitot {
                self.next_pitot += self.pitot_period;
                let s = self.pitot.sample(t, self.plant.state(), field);
                let dp = self.dlvr.decode(&s.frame).map(|r| r.dp_pa).unwrap_or(f64::NAN);
                self.last_pitot = Some((s, dp, false));
                new_pitot = Some(s);
            }
            self.plant.step(self.dt, &self.commands, field);
            let s = *self.plant.state();
            if s.position[2] > self.ground_z && s.velocity[2] >= 0.0 {
                let mut g = RigidBodyState::at_rest([s.position[0], s.position[1], self.ground_z], 0.0);
                g.attitude = level_heading(&s.attitude);
                g.motor_thrust = s.motor_thrust;
                self.plant.set_state(g);
            }
            self.fix.record(self.plant.time(), self.plant.state());
        }
        let t = self.plant.time();
        let s = *self.plant.state();
        let mut messages = vec![self.sensor_message(t, &s, v0)];
        if t + 1e-9 >= self.next_fix {
            self.next_fix += self.fix_period;
            if let Some(e) = self.fix.estimate() {
                messages.push(match self.positioning {
                    Positioning::Gps => gps_message(t, e.position, e.velocity, self.ground_z),
                    Positioning::MotionCapture => mocap_message(t, e.position, e.euler, self.ground_z),
                });
            }
        }
        if t + 1e-9 >= self.next_truth {
            self.next_truth += 0.02;
            messages.push(truth_message(t, &s, self.ground_z));
        }
        Step { messages, pitot: new_pitot }
    }

    /// HIL_SENSOR for the state `s` at `t`, `v0` the velocity a period earlier.
    fn sensor_message(&mut self, t: f64, s: &RigidBodyState, v0: [f64; 3]) -> MavMessage {
        let g = self.plant.gravity();
        let r = s.rotation();
        let a = [
            (s.velocity[0] - v0[0]) / self.period,
            (s.velocity[1] - v0[1]) / self.period,
            (s.velocity[2] - v0[2]) / self.period - g,
        ];
        let body =
            |v: [f64; 3]| -> [f64; 3] { std::array::from_fn(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2]) };
        let rate = self.noise.sensor_rate;
        let sa = self.noise.accel_noise_density * rate.sqrt();
        let sg = self.noise.gyro_noise_density * rate.sqrt();
        let mut n = |sigma: f64| -> f64 {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            sigma * z
        };
        let acc = body(a).map(|x| x + n(sa));
        let gyro = s.body_rates.map(|x| x + n(sg));
        let mag = body(EARTH_FIELD).map(|x| x + n(self.noise.mag_noise));
        let height = self.ground_z - s.position[2];
        let alt = HOME[2] + height + n(self.noise.baro_noise);
        let (pressure, temperature) = isa(alt);
        let mut fields = HilSensorUpdatedFlags::from_bits_truncate(0x1fff & !0x400);
        let mut diff = 0.0;
        if let Some((_, dp, sent)) = self.last_pitot.as_mut()
            && !*sent
        {
            *sent = true;
            if dp.is_finite() {
                diff = *dp / 100.0;
                fields |= HilSensorUpdatedFlags::from_bits_truncate(0x400);
            }
        }
        MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
            time_usec: micros(t),
            xacc: acc[0] as f32,
            yacc: acc[1] as f32,
            zacc: acc[2] as f32,
            xgyro: gyro[0] as f32,
            ygyro: gyro[1] as f32,
            zgyro: gyro[2] as f32,
            xmag: mag[0] as f32,
            ymag: mag[1] as f32,
            zmag: mag[2] as f32,
            abs_pressure: pressure as f32,
            diff_pressure: diff as f32,
            pressure_alt: alt as f32,
            temperature: temperature as f32,
            fields_updated: fields,
            id: 0,
        })
    }
}

/// The attitude `q` with its roll and pitch removed (a vehicle resting on the ground).
fn level_heading(q: &[f64; 4]) -> [f64; 4] {
    let psi = crate::plant::euler_from_quaternion(q)[2];
    [(psi / 2.0).cos(), 0.0, 0.0, (psi / 2.0).sin()]
}

/// Microseconds of `t` s.
fn micros(t: f64) -> u64 {
    (t * 1e6).round().max(0.0) as u64
}

/// hPa and degC of the International Standard Atmosphere at `alt` m AMSL.
pub fn isa(alt: f64) -> (f64, f64) {
    let temperature = 288.15 - 0.0065 * alt;
    (1013.25 * (temperature / 288.15).powf(5.255_88), temperature - 273.15)
}

/// The simulation's position (origin at the hover point, `ground_z` below it the ground at
/// home) as latitude, longitude (deg) and altitude (m AMSL).
pub fn geodetic(p: [f64; 3], ground_z: f64) -> (f64, f64, f64) {
    let (lat, lon) = crate::sitl::latitude_longitude(HOME, p[0], p[1]);
    (lat, lon, HOME[2] + ground_z - p[2])
}

fn gps_message(t: f64, p: [f64; 3], v: [f64; 3], ground_z: f64) -> MavMessage {
    let (lat, lon, alt) = geodetic(p, ground_z);
    let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
    let cog = v[1].atan2(v[0]).to_degrees().rem_euclid(360.0);
    MavMessage::HIL_GPS(HIL_GPS_DATA {
        time_usec: micros(t),
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: (alt * 1e3).round() as i32,
        eph: 30,
        epv: 40,
        vel: (speed * 100.0).round() as u16,
        vn: (v[0] * 100.0).round() as i16,
        ve: (v[1] * 100.0).round() as i16,
        vd: (v[2] * 100.0).round() as i16,
        cog: (cog * 100.0).round() as u16,
        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX as u8,
        satellites_visible: 12,
        id: 0,
        yaw: 0,
    })
}

fn mocap_message(t: f64, p: [f64; 3], euler: [f64; 3], ground_z: f64) -> MavMessage {
    let mut covariance = [0.0f32; 21];
    covariance[0] = f32::NAN;
    MavMessage::VISION_POSITION_ESTIMATE(VISION_POSITION_ESTIMATE_DATA {
        usec: micros(t),
        x: p[0] as f32,
        y: p[1] as f32,
        z: (p[2] - ground_z) as f32,
        roll: euler[0] as f32,
        pitch: euler[1] as f32,
        yaw: euler[2] as f32,
        covariance,
        reset_counter: 0,
    })
}

fn truth_message(t: f64, s: &RigidBodyState, ground_z: f64) -> MavMessage {
    let (lat, lon, alt) = geodetic(s.position, ground_z);
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: micros(t),
        attitude_quaternion: s.attitude.map(|q| q as f32),
        rollspeed: s.body_rates[0] as f32,
        pitchspeed: s.body_rates[1] as f32,
        yawspeed: s.body_rates[2] as f32,
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: (alt * 1e3).round() as i32,
        vx: (s.velocity[0] * 100.0).round() as i16,
        vy: (s.velocity[1] * 100.0).round() as i16,
        vz: (s.velocity[2] * 100.0).round() as i16,
        ind_airspeed: 0,
        true_airspeed: 0,
        xacc: 0,
        yacc: 0,
        zacc: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wind_field::Steady;

    fn model() -> Model {
        Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/s500.toml")).unwrap()
    }

    #[test]
    fn at_rest_on_the_ground_the_imu_reads_gravity_and_the_baro_home() {
        let m = model();
        let noise = m.simulator.estimate_indoor.clone();
        let mut v = HilVehicle::new(&m, &BoomConfig::from_model(&m), Physics::full(), 1, Positioning::Gps, &noise, 2.0);
        let calm = Steady { velocity: [0.0; 3] };
        let mut acc_z = 0.0;
        let mut baro = 0.0;
        let n = 250;
        for _ in 0..n {
            let step = v.step(&calm);
            let MavMessage::HIL_SENSOR(h) = &step.messages[0] else { panic!("the first message is HIL_SENSOR") };
            acc_z += f64::from(h.zacc) / f64::from(n);
            baro += f64::from(h.pressure_alt) / f64::from(n);
        }
        assert!((acc_z + m.environment.gravity).abs() < 0.01, "specific force z {acc_z}");
        assert!((baro - HOME[2]).abs() < 0.02, "baro altitude {baro}");
        assert!((v.time() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn hovering_on_the_hover_outputs_the_vehicle_holds_its_height() {
        let m = model();
        let noise = m.simulator.estimate_indoor.clone();
        let physics = Physics::paper();
        let mut v = HilVehicle::new(&m, &BoomConfig::from_model(&m), physics, 1, Positioning::Gps, &noise, 2.0);
        v.plant.set_state(RigidBodyState::at_rest([0.0; 3], v.plant.hover_thrust_per_motor()));
        // The ESC command whose setpoint is the hover setpoint (THR_MDL_FAC inverted as PX4 does).
        let f = m.simulator.aero.thrust_model_factor;
        let c = v.hover_setpoint();
        let u = if f > 1e-9 { (-(1.0 - f) + ((1.0 - f).powi(2) + 4.0 * f * c).sqrt()) / (2.0 * f) } else { c };
        v.set_outputs([u as f32; 4], true);
        let calm = Steady { velocity: [0.0; 3] };
        for _ in 0..250 {
            v.step(&calm);
        }
        assert!(v.state().position[2].abs() < 0.01, "sank or climbed to z = {}", v.state().position[2]);
        v.set_outputs([u as f32; 4], false);
        for _ in 0..500 {
            v.step(&calm);
        }
        assert_eq!(v.state().position[2], 2.0, "disarmed, it falls to the ground and rests there");
    }

    #[test]
    fn the_earth_field_is_the_one_at_home() {
        let f = EARTH_FIELD;
        let total = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        let inclination = f[2].atan2((f[0] * f[0] + f[1] * f[1]).sqrt()).to_degrees();
        let declination = f[1].atan2(f[0]).to_degrees();
        assert!((total - 0.48).abs() < 0.005 && (inclination - 63.5).abs() < 0.2 && (declination - 2.8).abs() < 0.2);
    }
}
