//! PX4's body-rate controller (mc_rate_control) and the quad-X mixer, with the model file's
//! gains (PX4 defaults, tuned for the S500 without boom and never retuned).
//!
//! ```text
//! e      = omega_sp - omega
//! torque = P e + I_state - D omega_dot_f               (normalized torque, per axis)
//! I_state += i_factor I e dt,  |I_state| <= integrator_limit,  i_factor = max(0, 1 - (e / 400 deg/s)^2)
//! omega_dot_f: the measured rate's derivative through a first-order low-pass at d_cutoff
//! ```
//!
//! as PX4's `RateControl::update` (D on the measurement, no feed-forward by default). The mixer
//! turns collective thrust and the three torques into motor commands in [0, 1]:
//! `c_i = thrust + mix_rp (roll_i tau_x + pitch_i tau_y) + mix_yaw spin_i tau_z`, with roll/pitch
//! kept at the cost of collective thrust when a motor would leave [0, 1] (PX4's desaturation
//! order), then yaw, then a clamp (the per-motor limits). The gyro is taken as exact.
use windmpc_model::RateControl;

/// A body-rate setpoint with collective thrust: what PX4 receives in offboard rate mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSetpoint {
    /// rad/s, body FRD.
    pub body_rates: [f64; 3],
    /// Normalized collective thrust in [0, 1].
    pub thrust: f64,
}

/// See the module doc.
#[derive(Debug, Clone)]
pub struct RateController {
    gains: RateControl,
    integral: [f64; 3],
    last_rate: Option<[f64; 3]>,
    rate_dot: [f64; 3],
}

impl RateController {
    /// The controller with the model file's `gains`.
    pub fn new(gains: &RateControl) -> RateController {
        RateController { gains: gains.clone(), integral: [0.0; 3], last_rate: None, rate_dot: [0.0; 3] }
    }

    /// Zeroes the integrators and filters.
    pub fn reset(&mut self) {
        self.integral = [0.0; 3];
        self.last_rate = None;
        self.rate_dot = [0.0; 3];
    }

    /// One update `dt` seconds after the last: the normalized torque command per axis.
    pub fn update(&mut self, setpoint: &[f64; 3], rate: &[f64; 3], dt: f64) -> [f64; 3] {
        let g = &self.gains;
        if let Some(last) = self.last_rate {
            let a = 1.0 - (-2.0 * std::f64::consts::PI * g.d_cutoff * dt).exp();
            for i in 0..3 {
                let raw = (rate[i] - last[i]) / dt;
                self.rate_dot[i] += a * (raw - self.rate_dot[i]);
            }
        }
        self.last_rate = Some(*rate);
        let mut torque = [0.0; 3];
        let limit = 400f64.to_radians();
        for i in 0..3 {
            let e = setpoint[i] - rate[i];
            torque[i] = g.p[i] * e + self.integral[i] - g.d[i] * self.rate_dot[i];
            let i_factor = (1.0 - (e / limit).powi(2)).max(0.0);
            self.integral[i] =
                (self.integral[i] + i_factor * g.i[i] * e * dt).clamp(-g.integrator_limit[i], g.integrator_limit[i]);
        }
        torque
    }

    /// The quad-X mix of collective thrust and torques into motor commands (see the module doc).
    pub fn mix(&self, thrust: f64, torque: &[f64; 3]) -> [f64; 4] {
        mix(&self.gains, thrust, torque)
    }
}

/// Roll, pitch and yaw factors per motor (PX4 quad-X order: front-right, rear-left, front-left,
/// rear-right): a positive roll torque needs the left motors, a positive pitch the front ones,
/// a positive yaw the counter-clockwise ones (1 and 2).
const ROLL: [f64; 4] = [-1.0, 1.0, 1.0, -1.0];
const PITCH: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
const YAW: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// The mixer of [`RateController::mix`].
pub fn mix(g: &RateControl, thrust: f64, torque: &[f64; 3]) -> [f64; 4] {
    let thrust = if thrust.is_finite() { thrust.clamp(0.0, 1.0) } else { 0.0 };
    let tq = torque.map(|t| if t.is_finite() { t.clamp(-1.0, 1.0) } else { 0.0 });
    let rp: [f64; 4] = std::array::from_fn(|k| g.mixer_roll_pitch * (ROLL[k] * tq[0] + PITCH[k] * tq[1]));
    let (lo, hi) = rp.iter().fold((0.0f64, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    // Keep roll and pitch: shift the collective into [-lo, 1 - hi] if that is not empty,
    // otherwise scale roll/pitch down to span [0, 1] exactly.
    let (collective, scale) =
        if hi - lo <= 1.0 { (thrust.clamp(-lo, 1.0 - hi), 1.0) } else { (-lo / (hi - lo), 1.0 / (hi - lo)) };
    std::array::from_fn(|k| (collective + scale * rp[k] + g.mixer_yaw * YAW[k] * tq[2]).clamp(0.0, 1.0))
}
