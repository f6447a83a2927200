//! The `px4` baseline: PX4's position mode holding a point (mc_pos_control's `PositionControl`
//! and mc_att_control's `AttitudeControl`) with the model file's default gains, driving the same
//! rate controller as the MPC.
//!
//! ```text
//! v_sp  = K_p (p_sp - p)                           (|v_sp_xy| <= v_max_xy, -v_up <= v_sp_z <= v_dn)
//! a_sp  = K_vp (v_sp - v) + I - K_vd LPF(dv/dt)    I += K_vi (v_sp - v) dt  (|I_z| <= g; xy: tracking anti-windup)
//! body_z = normalize(-a_x, -a_y, g), tilt-limited to MPC_TILTMAX_AIR
//! T     = (a_z T_h / g - T_h) / (body_z . e_z),  T <= -MPC_THR_MIN        (PX4 thrust model, T_h hover thrust)
//! q_sp  = the attitude with body z along body_z and yaw 0
//! w_sp  = attitude P on the quaternion error (roll/pitch full, yaw weighted by MC_YAW_WEIGHT), clamped to MC_*RATE_MAX
//! ```
//!
//! `T_h` is the vehicle's true hover command: PX4's hover-thrust estimator converged
//! (an assumption; it runs in position mode only). The loop runs at
//! `position_control.loop_rate` on the state estimate.
use super::plant::{cross, dot, norm, rotation};
use super::rate_control::RateSetpoint;
use windmpc_model::PositionControl;

/// MC_YAW_WEIGHT (PX4 default).
const YAW_WEIGHT: f64 = 0.4;

/// See the module doc.
#[derive(Debug, Clone)]
pub struct Px4PositionControl {
    gains: PositionControl,
    gravity: f64,
    hover_thrust: f64,
    integral: [f64; 3],
    last_velocity: Option<[f64; 3]>,
    velocity_dot: [f64; 3],
}

/// The estimate the cascade reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    /// m, NED.
    pub position: [f64; 3],
    /// m/s, NED.
    pub velocity: [f64; 3],
    /// `[w, x, y, z]`, body to NED.
    pub attitude: [f64; 4],
}

impl Px4PositionControl {
    /// The cascade with the model file's `gains`, `gravity` and the plant's hover thrust.
    pub fn new(gains: &PositionControl, gravity: f64, hover_thrust: f64) -> Px4PositionControl {
        Px4PositionControl {
            gains: gains.clone(),
            gravity,
            hover_thrust,
            integral: [0.0; 3],
            last_velocity: None,
            velocity_dot: [0.0; 3],
        }
    }

    /// One update `dt` after the last, holding `position_sp` with yaw 0.
    pub fn update(&mut self, est: &PoseEstimate, position_sp: &[f64; 3], dt: f64) -> RateSetpoint {
        let g = &self.gains;
        // Position P -> velocity setpoint, limited.
        let mut v_sp: [f64; 3] = std::array::from_fn(|i| g.position_p[i] * (position_sp[i] - est.position[i]));
        let vxy = (v_sp[0] * v_sp[0] + v_sp[1] * v_sp[1]).sqrt();
        if vxy > g.velocity_max[0] {
            v_sp[0] *= g.velocity_max[0] / vxy;
            v_sp[1] *= g.velocity_max[0] / vxy;
        }
        v_sp[2] = v_sp[2].clamp(-g.velocity_max[1], g.velocity_max[2]);
        // Velocity derivative, low-passed (MPC_VELD_LP).
        if let Some(last) = self.last_velocity {
            let a = 1.0 - (-2.0 * std::f64::consts::PI * g.velocity_d_cutoff * dt).exp();
            for i in 0..3 {
                self.velocity_dot[i] += a * ((est.velocity[i] - last[i]) / dt - self.velocity_dot[i]);
            }
        }
        self.last_velocity = Some(est.velocity);
        let mut v_err: [f64; 3] = std::array::from_fn(|i| v_sp[i] - est.velocity[i]);
        let mut acc: [f64; 3] = std::array::from_fn(|i| {
            g.velocity_p[i] * v_err[i] + self.integral[i] - g.velocity_d[i] * self.velocity_dot[i]
        });
        // Acceleration -> thrust direction with the tilt limit.
        let mut body_z = normalize([-acc[0], -acc[1], self.gravity]);
        let tilt_max = g.tilt_max_deg.to_radians();
        let tilt = body_z[2].clamp(-1.0, 1.0).acos();
        if tilt > tilt_max {
            let h = (body_z[0] * body_z[0] + body_z[1] * body_z[1]).sqrt().max(1e-12);
            let s = tilt_max.sin() / h;
            body_z = [body_z[0] * s, body_z[1] * s, tilt_max.cos()];
            // The horizontal acceleration that the limited tilt delivers (for the anti-windup).
            let lim = tilt_max.tan() * self.gravity;
            let axy = (acc[0] * acc[0] + acc[1] * acc[1]).sqrt().max(1e-12);
            let limited = [acc[0] * lim / axy, acc[1] * lim / axy];
            for i in 0..2 {
                v_err[i] -= 2.0 / g.velocity_p[i].max(1e-9) * (acc[i] - limited[i]);
            }
            acc[..2].copy_from_slice(&limited);
        }
        let th = self.hover_thrust;
        let mut collective = (acc[2] * th / self.gravity - th) / body_z[2].max(1e-3);
        collective = collective.min(-g.thrust_min).max(-1.0);
        // Integrators (PX4: vertical anti-windup when the thrust saturates; |I_z| <= g).
        let saturated = collective <= -1.0 + 1e-9 || collective >= -g.thrust_min - 1e-9;
        for i in 0..3 {
            if i == 2 && saturated {
                continue;
            }
            self.integral[i] += g.velocity_i[i] * v_err[i] * dt;
        }
        self.integral[2] = self.integral[2].clamp(-self.gravity, self.gravity);
        let rates = attitude_control(&est.attitude, body_z, 0.0, g.attitude_p, g.rate_max_deg.map(f64::to_radians));
        RateSetpoint { body_rates: rates, thrust: -collective }
    }
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let n = norm(v).max(1e-12);
    v.map(|x| x / n)
}

/// Quaternion product `a b` (`[w, x, y, z]`).
fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn qconj(q: [f64; 4]) -> [f64; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

/// The shortest rotation taking `from` onto `to` (unit vectors).
fn q_between(from: [f64; 3], to: [f64; 3]) -> [f64; 4] {
    let c = cross(from, to);
    let d = dot(from, to);
    if d < -1.0 + 1e-9 {
        // Opposite: any perpendicular axis.
        return [0.0, 1.0, 0.0, 0.0];
    }
    let q = [1.0 + d, c[0], c[1], c[2]];
    let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    q.map(|v| v / n)
}

/// The attitude with body z along `body_z` and heading `yaw` (PX4's `bodyzToAttitude`).
fn attitude_from_body_z(body_z: [f64; 3], yaw: f64) -> [f64; 4] {
    let y_c = [-yaw.sin(), yaw.cos(), 0.0];
    let x = normalize(cross(y_c, body_z));
    let y = cross(body_z, x);
    // Rotation matrix with columns x, y, z -> quaternion.
    let r = [[x[0], y[0], body_z[0]], [x[1], y[1], body_z[1]], [x[2], y[2], body_z[2]]];
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    q.map(|v| v / n)
}

/// PX4's `AttitudeControl::update`: rate setpoint from the attitude `q` towards body z
/// `body_z_sp` and heading `yaw_sp`, yaw de-weighted, clamped to `rate_max`.
pub fn attitude_control(q: &[f64; 4], body_z_sp: [f64; 3], yaw_sp: f64, p: [f64; 3], rate_max: [f64; 3]) -> [f64; 3] {
    let qd = attitude_from_body_z(body_z_sp, yaw_sp);
    let r = rotation(q);
    let e_z = [r[0][2], r[1][2], r[2][2]];
    let rd = rotation(&qd);
    let e_z_d = [rd[0][2], rd[1][2], rd[2][2]];
    // Reduced setpoint: the tilt correction only.
    let qd_red = qmul(q_between(e_z, e_z_d), *q);
    let mut q_mix = qmul(qconj(qd_red), qd);
    if q_mix[0] < 0.0 {
        q_mix = q_mix.map(|v| -v);
    }
    let w = q_mix[0].clamp(-1.0, 1.0);
    let z = q_mix[3].clamp(-1.0, 1.0);
    let qd = qmul(qd_red, [(YAW_WEIGHT * w.acos()).cos(), 0.0, 0.0, (YAW_WEIGHT * z.asin()).sin()]);
    let mut qe = qmul(qconj(*q), qd);
    if qe[0] < 0.0 {
        qe = qe.map(|v| -v);
    }
    let eq = [2.0 * qe[1], 2.0 * qe[2], 2.0 * qe[3]];
    // PX4 divides the yaw gain by the yaw weight to undo the weight's scaling of the output.
    let gain = [p[0], p[1], p[2] / YAW_WEIGHT];
    std::array::from_fn(|i| (eq[i] * gain[i]).clamp(-rate_max[i], rate_max[i]))
}
