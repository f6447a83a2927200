//! The pitot in the loop: the probe tip's true position and velocity, the wind there, the rotor
//! downwash, through the independent sensor model ([`crate::sensor_model`]) into DLVR
//! frames at the model file's `pitot.sample_rate`.
//!
//! ```text
//! tip:      p_tip = p + R r_probe,   v_tip = v + R (omega x r_probe)
//! air:      a = v_w(p_tip, t) + R (0, 0, v_dw) - v_tip          (relative to the probe, NED)
//! downwash: v_dw = v_i f(L) (1 + 0.3 n),  v_i = sqrt(T_motor / (2 rho pi r^2))   (momentum theory)
//!           f = 1 while the tip is within the rotor disks' front edge x_e = arm / sqrt 2 + r,
//!           exp(-((L - x_e) / downwash_decay_length)^2) beyond it
//! frame:    DlvrSensorModel::frame_for_flow(a, R, n)   (Cp(alpha) from the 3-D flow angle, noise, counts)
//! ```
//!
//! The vehicle's own motion enters the reading as on the real boom; the downwash (an
//! assumption in its profile and its 30 % fluctuation) tilts the flow into the probe and
//! corrupts booms shorter than about 0.4 m, where the paper found the readings unusable.
use super::plant::{RigidBodyState, add, mat_vec, sub};
use super::vehicle::MassProperties;
use super::wind_field::WindField;
use crate::sensor_model::DlvrSensorModel;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use windmpc_model::Model;

/// Relative rms fluctuation of the downwash at the probe (assumption).
pub const DOWNWASH_FLUCTUATION: f64 = 0.3;

/// One reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PitotSample {
    /// s.
    pub t: f64,
    /// The DLVR's I2C frame.
    pub frame: [u8; 4],
    /// m/s, the true wind at the tip along the boom axis, positive into the probe (what a
    /// perfect, motionless probe would read).
    pub true_headwind: f64,
    /// m/s, the downwash velocity at the tip.
    pub downwash: f64,
}

/// See the module doc.
#[derive(Debug)]
pub struct SimPitot {
    sensor: DlvrSensorModel,
    probe: [f64; 3],
    boom_length: f64,
    disk_edge: f64,
    disk_area: f64,
    decay: f64,
    rho: f64,
    rng: StdRng,
}

impl SimPitot {
    /// The probe of `props` (boom length, lever arm) on the model file's vehicle, noise seeded
    /// by `seed`.
    pub fn new(model: &Model, props: &MassProperties, seed: u64) -> SimPitot {
        let s = &model.simulator;
        let mut sensor = DlvrSensorModel::from_model(model, s.pitot_noise_pa);
        sensor.tip_position_body = props.probe_position;
        SimPitot {
            sensor,
            probe: props.probe_position,
            boom_length: props.boom.length,
            disk_edge: s.arm_length / std::f64::consts::SQRT_2 + s.rotor_radius,
            disk_area: std::f64::consts::PI * s.rotor_radius * s.rotor_radius,
            decay: s.downwash_decay_length,
            rho: model.environment.air_density,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// The mean downwash velocity (m/s) at the tip for a mean motor thrust (N).
    pub fn downwash(&self, motor_thrust: f64) -> f64 {
        let v_i = (motor_thrust.max(0.0) / (2.0 * self.rho * self.disk_area)).sqrt();
        let beyond = (self.boom_length - self.disk_edge).max(0.0);
        v_i * (-(beyond / self.decay).powi(2)).exp()
    }

    /// A reading at time `t` of the vehicle in `state` in `field`.
    pub fn sample(&mut self, t: f64, state: &RigidBodyState, field: &dyn WindField) -> PitotSample {
        let (p_tip, v_tip) = state.body_point(self.probe);
        let rot = state.rotation();
        let wind = field.velocity(p_tip, t);
        let mean_thrust = state.motor_thrust.iter().sum::<f64>() / 4.0;
        let n_dw: f64 = StandardNormal.sample(&mut self.rng);
        let n_p: f64 = StandardNormal.sample(&mut self.rng);
        let dw = self.downwash(mean_thrust) * (1.0 + DOWNWASH_FLUCTUATION * n_dw);
        let air = sub(add(wind, mat_vec(&rot, [0.0, 0.0, dw])), v_tip);
        let axis = [rot[0][0], rot[1][0], rot[2][0]];
        let true_headwind = -(wind[0] * axis[0] + wind[1] * axis[1] + wind[2] * axis[2]);
        PitotSample { t, frame: self.sensor.frame_for_flow(air, &rot, n_p), true_headwind, downwash: dw }
    }
}
