//! The rigid-body plant: 6-DOF with quaternion attitude, four first-order motors, eq. (2) drag on
//! the full 3-D relative wind, gravity.
//!
//! State (NED inertial, body FRD, origin at the centre of mass): position `p`, velocity `v`,
//! attitude `q` (unit quaternion, body to NED), body rates `omega`, motor thrusts `T_i`.
//!
//! ```text
//! p'     = v
//! M v'   = M g e3 + R(q) (0, 0, -sum T_i) - 1/2 rho Cd A |v - v_w| (v - v_w)
//! I w'   = sum r_i x (0, 0, -T_i) + sum s_i k_m T_i e3 - w x I w
//! q'     = 1/2 q (0, w)
//! T_i'   = (c_i T_max - T_i) / tau_m,     c_i in [0, 1] the motor command (per-motor limits)
//! ```
//!
//! `r_i` are the motor positions about the centre of mass (so an unbalanced boom's offset makes
//! the thrust pitch the nose down), `s_i` the spin directions, `k_m` the torque coefficient; all
//! numbers come from the model file's `[simulator]` table and the boom ([`super::vehicle`]).
//! The drag acts at the centre of mass with the wind there, sampled once per step and held
//! over it (the wind changes on scales of 0.1 s, a step is 1/1200 s). Integration: classic RK4
//! with the quaternion renormalized after each step; its error is measured in
//! `runtime/tests/sim_plant.rs` (fourth order; about 3e-12 m of position error over 2 s of
//! manoeuvring at 1200 Hz).
use super::vehicle::{BoomConfig, MassProperties};
use super::wind_field::WindField;
use windmpc_model::Model;

/// Number of values in the integrated state.
const NS: usize = 17;

/// The plant's state, see the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// m, NED, of the centre of mass.
    pub position: [f64; 3],
    /// m/s, NED.
    pub velocity: [f64; 3],
    /// Unit quaternion `[w, x, y, z]`, body FRD to NED.
    pub attitude: [f64; 4],
    /// rad/s, body FRD.
    pub body_rates: [f64; 3],
    /// N, per motor (PX4 quad-X order).
    pub motor_thrust: [f64; 4],
}

impl RigidBodyState {
    /// At rest at `position`, level, facing +x, motors at `thrust` each.
    pub fn at_rest(position: [f64; 3], thrust: f64) -> RigidBodyState {
        RigidBodyState {
            position,
            velocity: [0.0; 3],
            attitude: [1.0, 0.0, 0.0, 0.0],
            body_rates: [0.0; 3],
            motor_thrust: [thrust; 4],
        }
    }

    /// Rotation matrix body to NED.
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        rotation(&self.attitude)
    }

    /// ZYX Euler angles `[phi, theta, psi]` (rad), the MPC's attitude.
    pub fn euler(&self) -> [f64; 3] {
        euler_from_quaternion(&self.attitude)
    }

    /// Angle between the body z axis and the vertical (rad).
    pub fn tilt(&self) -> f64 {
        self.rotation()[2][2].clamp(-1.0, 1.0).acos()
    }

    /// A point fixed in the body at `r` (m, FRD from the centre of mass): its NED position and
    /// velocity.
    pub fn body_point(&self, r: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let rot = self.rotation();
        let w = self.body_rates;
        let wxr = cross(w, r);
        let p = add(self.position, mat_vec(&rot, r));
        let v = add(self.velocity, mat_vec(&rot, wxr));
        (p, v)
    }

    fn to_array(self) -> [f64; NS] {
        let mut s = [0.0; NS];
        s[0..3].copy_from_slice(&self.position);
        s[3..6].copy_from_slice(&self.velocity);
        s[6..10].copy_from_slice(&self.attitude);
        s[10..13].copy_from_slice(&self.body_rates);
        s[13..17].copy_from_slice(&self.motor_thrust);
        s
    }

    fn from_array(s: &[f64; NS]) -> RigidBodyState {
        RigidBodyState {
            position: [s[0], s[1], s[2]],
            velocity: [s[3], s[4], s[5]],
            attitude: [s[6], s[7], s[8], s[9]],
            body_rates: [s[10], s[11], s[12]],
            motor_thrust: [s[13], s[14], s[15], s[16]],
        }
    }
}

/// The rigid-body plant. See the module doc.
#[derive(Debug, Clone)]
pub struct Plant {
    props: MassProperties,
    gravity: f64,
    /// 1/2 rho Cd A.
    drag: f64,
    thrust_max: f64,
    torque_coefficient: f64,
    motor_time_constant: f64,
    state: RigidBodyState,
    t: f64,
}

impl Plant {
    /// The model file's vehicle with `boom`, at rest in hover trim at the origin at `t = 0`.
    pub fn new(model: &Model, boom: &BoomConfig) -> Plant {
        let props = MassProperties::new(model, *boom);
        let s = &model.simulator;
        let mut plant = Plant {
            gravity: model.environment.gravity,
            drag: 0.5 * model.environment.air_density * model.drag_area(),
            thrust_max: s.motor_thrust_max,
            torque_coefficient: s.motor_torque_coefficient,
            motor_time_constant: s.motor_time_constant,
            state: RigidBodyState::at_rest([0.0; 3], 0.0),
            t: 0.0,
            props,
        };
        plant.state = RigidBodyState::at_rest([0.0; 3], plant.hover_thrust_per_motor());
        plant
    }

    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    pub fn set_state(&mut self, state: RigidBodyState) {
        self.state = state;
    }

    /// s, simulated time.
    pub fn time(&self) -> f64 {
        self.t
    }

    pub fn mass_properties(&self) -> &MassProperties {
        &self.props
    }

    /// N, one motor's thrust at full command.
    pub fn motor_thrust_max(&self) -> f64 {
        self.thrust_max
    }

    /// N per motor that holds the vehicle's weight (still air, level).
    pub fn hover_thrust_per_motor(&self) -> f64 {
        self.props.mass * self.gravity / 4.0
    }

    /// The normalized collective command (0..1) of hover: what PX4's hover-thrust estimate
    /// converges to.
    pub fn hover_command(&self) -> f64 {
        self.hover_thrust_per_motor() / self.thrust_max
    }

    /// Advances `dt` seconds with motor commands `commands` (each clamped to [0, 1]) in the wind
    /// `field` (sampled at the centre of mass at the start of the step).
    pub fn step(&mut self, dt: f64, commands: &[f64; 4], field: &dyn WindField) {
        let wind = field.velocity(self.state.position, self.t);
        self.step_in_wind(dt, commands, wind);
    }

    /// As [`Plant::step`] with the air velocity at the vehicle given (m/s, NED).
    pub fn step_in_wind(&mut self, dt: f64, commands: &[f64; 4], wind: [f64; 3]) {
        let c = commands.map(|c| if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) });
        let s0 = self.state.to_array();
        let k1 = self.derivative(&s0, &c, wind);
        let k2 = self.derivative(&axpy(&s0, 0.5 * dt, &k1), &c, wind);
        let k3 = self.derivative(&axpy(&s0, 0.5 * dt, &k2), &c, wind);
        let k4 = self.derivative(&axpy(&s0, dt, &k3), &c, wind);
        let mut s = s0;
        for i in 0..NS {
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        let n = (s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]).sqrt();
        for v in &mut s[6..10] {
            *v /= n;
        }
        self.state = RigidBodyState::from_array(&s);
        self.t += dt;
    }

    /// The force (N, NED) and body torque (N m) acting now with wind `wind`, for tests.
    pub fn force_and_torque(&self, wind: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let s = self.state.to_array();
        let (acc, wdot) = self.accelerations(&s, wind);
        let i = self.props.inertia;
        let w = self.state.body_rates;
        let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
        let gyro = cross(w, iw);
        (
            acc.map(|a| a * self.props.mass),
            [i[0] * wdot[0] + gyro[0], i[1] * wdot[1] + gyro[1], i[2] * wdot[2] + gyro[2]],
        )
    }

    fn accelerations(&self, s: &[f64; NS], wind: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let q = [s[6], s[7], s[8], s[9]];
        let rot = rotation(&q);
        let v = [s[3], s[4], s[5]];
        let w = [s[10], s[11], s[12]];
        let thrust = [s[13], s[14], s[15], s[16]];
        let total: f64 = thrust.iter().sum();
        let rel = sub(v, wind);
        let speed = norm(rel);
        let m = self.props.mass;
        let mut acc = [0.0; 3];
        for i in 0..3 {
            acc[i] = -rot[i][2] * total / m - self.drag * speed * rel[i] / m;
        }
        acc[2] += self.gravity;
        let mut torque = [0.0; 3];
        for k in 0..4 {
            let r = self.props.motor_positions[k];
            let t = thrust[k];
            // r x (0, 0, -T)
            torque[0] += -r[1] * t;
            torque[1] += r[0] * t;
            torque[2] += self.props.motor_spin[k] * self.torque_coefficient * t;
        }
        let i = self.props.inertia;
        let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
        let gyro = cross(w, iw);
        let wdot = [(torque[0] - gyro[0]) / i[0], (torque[1] - gyro[1]) / i[1], (torque[2] - gyro[2]) / i[2]];
        (acc, wdot)
    }

    fn derivative(&self, s: &[f64; NS], commands: &[f64; 4], wind: [f64; 3]) -> [f64; NS] {
        let (acc, wdot) = self.accelerations(s, wind);
        let q = [s[6], s[7], s[8], s[9]];
        let w = [s[10], s[11], s[12]];
        let mut d = [0.0; NS];
        d[0..3].copy_from_slice(&s[3..6]);
        d[3..6].copy_from_slice(&acc);
        // q' = 1/2 q (0, w)
        d[6] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2]);
        d[7] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]);
        d[8] = 0.5 * (q[0] * w[1] - q[1] * w[2] + q[3] * w[0]);
        d[9] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]);
        d[10..13].copy_from_slice(&wdot);
        for k in 0..4 {
            d[13 + k] = (commands[k] * self.thrust_max - s[13 + k]) / self.motor_time_constant;
        }
        d
    }
}

/// Rotation matrix (body to NED) of a unit quaternion `[w, x, y, z]`.
pub fn rotation(q: &[f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = *q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// ZYX Euler angles `[phi, theta, psi]` of a unit quaternion (body to NED).
pub fn euler_from_quaternion(q: &[f64; 4]) -> [f64; 3] {
    let r = rotation(q);
    let phi = r[2][1].atan2(r[2][2]);
    let theta = (-r[2][0]).clamp(-1.0, 1.0).asin();
    let psi = r[1][0].atan2(r[0][0]);
    [phi, theta, psi]
}

/// The unit quaternion of ZYX Euler angles.
pub fn quaternion_from_euler(e: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (0.5 * e[0]).sin_cos();
    let (sp, cp) = (0.5 * e[1]).sin_cos();
    let (sy, cy) = (0.5 * e[2]).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

pub(crate) fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn axpy(s: &[f64; NS], h: f64, k: &[f64; NS]) -> [f64; NS] {
    let mut out = *s;
    for i in 0..NS {
        out[i] += h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        for e in [[0.1, -0.2, 0.3], [-0.5, 0.4, -2.0], [0.0, 0.0, 3.0]] {
            let back = euler_from_quaternion(&quaternion_from_euler(e));
            for i in 0..3 {
                assert!((back[i] - e[i]).abs() < 1e-12, "{e:?} -> {back:?}");
            }
        }
        // Pitch nose-up tilts the body x axis up (NED z negative).
        let r = rotation(&quaternion_from_euler([0.0, 0.3, 0.0]));
        assert!(r[2][0] < 0.0);
    }
}
