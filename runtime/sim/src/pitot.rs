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
//!
//! # The rotor's flow field ([`crate::plant::Physics::probe_flow`])
//!
//! With the probe flow on, the assumed downwash profile above is replaced by each rotor's flow
//! at the tip, from momentum theory and the vortex-cylinder picture of an actuator disk
//! (Branlard, *Wind Turbine Aerodynamics and Vorticity-Based Methods*, 2017, ch. 17; Leishman,
//! *Principles of Helicopter Aerodynamics*, 2006, ch. 2):
//!
//! ```text
//! v_i   = v_h^2 / sqrt(V^2 + v_i^2),  v_h = sqrt(T / (2 rho A))     Glauert's induced velocity at in-plane airspeed V
//! d     = r_tip - r_hub (body),  wake centre shifted downstream by d_z V_xy / v_i (the wake's skew, tan chi = V / v_i)
//! wake  (below the disk, within R of the skewed centre):  u = v_i (1 + d_z / sqrt(d_z^2 + R^2)) e_z (1 + 0.3 n)   the cylinder's axial velocity
//! else  (outside the wake):  u = -A v_i / (4 pi |d|^2) d / |d|       the far field of the vortex cylinder: a sink drawing air toward the disk
//! ports: p = sqrt 2 c_bp (T / A) min(1, (R / s)^3) sin(B Omega t + phase_i),  s the distance to the tip path   blade passage
//! ```
//!
//! The sink's flow runs along the boom into the probe, so a short boom reads high by physics
//! (about 0.1 m/s at 1 m, 0.4 m/s at 0.5 m, over 1 m/s at 0.3 m in hover, summed over the four
//! rotors), and the blade-passage pulsation (at about 250 Hz, aliased by the 100 Hz sampling)
//! grows as the tip nears the tip path.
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
    /// rad, `[0, pi]`, the angle between the boom axis and the air at the tip, relative to the
    /// tip, that the probe reads ([`DlvrSensorModel::flow_angle`]).
    pub flow_angle: f64,
    /// m/s, that air's speed.
    pub flow_speed: f64,
}

/// How many of a run's readings the probe took at flow angles beyond its table's measured range
/// (`[simulator.probe] measured_to_deg`), where the true `Cp` is an assumption, and what share of
/// the dynamic pressure they carried.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProbeExposure {
    /// Readings taken.
    pub readings: usize,
    /// Readings beyond the measured range.
    pub beyond: usize,
    /// (m/s)^2, the flow speed squared summed over the readings.
    pub q: f64,
    /// (m/s)^2, ... over the readings beyond the measured range.
    pub q_beyond: f64,
}

impl ProbeExposure {
    /// Counts a reading; `measured_to` (rad) is the table's measured range.
    pub fn add(&mut self, s: &PitotSample, measured_to: f64) {
        let q = s.flow_speed * s.flow_speed;
        self.readings += 1;
        self.q += q;
        // Flow from behind (alpha > 90 deg) reads the mirrored table.
        if s.flow_angle.min(std::f64::consts::PI - s.flow_angle) > measured_to {
            self.beyond += 1;
            self.q_beyond += q;
        }
    }

    /// Sums two counts (the runs of a cell).
    pub fn merged(self, o: ProbeExposure) -> ProbeExposure {
        ProbeExposure {
            readings: self.readings + o.readings,
            beyond: self.beyond + o.beyond,
            q: self.q + o.q,
            q_beyond: self.q_beyond + o.q_beyond,
        }
    }

    /// The share of the readings beyond the measured range (0 without readings).
    pub fn share(&self) -> f64 {
        if self.readings == 0 { 0.0 } else { self.beyond as f64 / self.readings as f64 }
    }

    /// The share of the dynamic pressure they carried (0 without flow).
    pub fn q_share(&self) -> f64 {
        if self.q > 0.0 { self.q_beyond / self.q } else { 0.0 }
    }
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
    /// The rotor's flow field (module doc) instead of the assumed downwash profile.
    flow: Option<RotorFlow>,
}

/// What the rotor flow at the probe needs.
#[derive(Debug, Clone)]
struct RotorFlow {
    /// Hub positions about the centre of mass (body FRD), the rotor plane at the hub height.
    hubs: [[f64; 3]; 4],
    radius: f64,
    k_f: f64,
    blades: f64,
    blade_passage: f64,
}

impl SimPitot {
    /// The probe of `props` (boom length, lever arm) on the model file's vehicle, noise seeded
    /// by `seed`.
    pub fn new(model: &Model, props: &MassProperties, seed: u64) -> SimPitot {
        SimPitot::with_flow(model, props, seed, false)
    }

    /// As [`SimPitot::new`]; with `rotor_flow` the rotor's flow field of the module doc.
    pub fn with_flow(model: &Model, props: &MassProperties, seed: u64, rotor_flow: bool) -> SimPitot {
        let s = &model.simulator;
        let a = &s.aero;
        let flow = rotor_flow.then(|| RotorFlow {
            hubs: props.motor_positions.map(|r| [r[0], r[1], r[2] - a.hub_height]),
            radius: s.rotor_radius,
            k_f: a.thrust_coefficient,
            blades: a.blades,
            blade_passage: a.blade_passage_pressure,
        });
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
            flow,
        }
    }

    /// The rotors' induced flow at the tip (m/s, body FRD) and the blade-passage pressure at the
    /// ports (Pa) at time `t`, the vehicle in `state` with the air moving at `air_body` (m/s,
    /// body) relative to it; `n` a standard normal draw for the wake's fluctuation.
    fn rotor_flow(
        &self,
        flow: &RotorFlow,
        t: f64,
        state: &RigidBodyState,
        air_body: [f64; 3],
        n: f64,
    ) -> ([f64; 3], f64) {
        let area = std::f64::consts::PI * flow.radius * flow.radius;
        let v_xy = (air_body[0] * air_body[0] + air_body[1] * air_body[1]).sqrt();
        let mut u = [0.0; 3];
        let mut p = 0.0;
        for (k, hub) in flow.hubs.iter().enumerate() {
            let thrust = state.motor_thrust[k].max(0.0);
            let v_h = (thrust / (2.0 * self.rho * area)).sqrt();
            if v_h <= 0.0 {
                continue;
            }
            let mut v_i = v_h;
            for _ in 0..4 {
                v_i = v_h * v_h / (v_xy * v_xy + v_i * v_i).sqrt();
            }
            let d = sub(self.probe, *hub);
            let (ex, ey) = (d[0] - d[2] * air_body[0] / v_i, d[1] - d[2] * air_body[1] / v_i);
            if d[2] > 0.0 && (ex * ex + ey * ey).sqrt() < flow.radius {
                u[2] += v_i
                    * (1.0 + d[2] / (d[2] * d[2] + flow.radius * flow.radius).sqrt())
                    * (1.0 + DOWNWASH_FLUCTUATION * n);
            } else {
                let r2 = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).max(flow.radius * flow.radius);
                let r = r2.sqrt();
                let sink = area * v_i / (4.0 * std::f64::consts::PI * r2);
                for j in 0..3 {
                    u[j] -= sink * d[j] / r;
                }
            }
            let radial = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let s = ((radial - flow.radius).powi(2) + d[2] * d[2]).sqrt().max(1e-3);
            let omega = (thrust / flow.k_f).sqrt();
            let amp =
                std::f64::consts::SQRT_2 * flow.blade_passage * thrust / area * (flow.radius / s).powi(3).min(1.0);
            p += amp * (flow.blades * omega * t + 1.3 * k as f64).sin();
        }
        (u, p)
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
        let axis = [rot[0][0], rot[1][0], rot[2][0]];
        let true_headwind = -(wind[0] * axis[0] + wind[1] * axis[1] + wind[2] * axis[2]);
        if let Some(flow) = &self.flow {
            let rel = sub(wind, state.velocity);
            let air_body: [f64; 3] =
                std::array::from_fn(|j| rot[0][j] * rel[0] + rot[1][j] * rel[1] + rot[2][j] * rel[2]);
            let (u, p) = self.rotor_flow(flow, t, state, air_body, n_dw);
            let air = sub(add(wind, mat_vec(&rot, u)), v_tip);
            let (flow_angle, flow_speed) = DlvrSensorModel::flow_angle(air, &rot);
            return PitotSample {
                t,
                frame: self.sensor.frame_for_flow_with(air, &rot, n_p, p),
                true_headwind,
                downwash: u[2],
                flow_angle,
                flow_speed,
            };
        }
        let dw = self.downwash(mean_thrust) * (1.0 + DOWNWASH_FLUCTUATION * n_dw);
        let air = sub(add(wind, mat_vec(&rot, [0.0, 0.0, dw])), v_tip);
        let (flow_angle, flow_speed) = DlvrSensorModel::flow_angle(air, &rot);
        PitotSample {
            t,
            frame: self.sensor.frame_for_flow(air, &rot, n_p),
            true_headwind,
            downwash: dw,
            flow_angle,
            flow_speed,
        }
    }
}
