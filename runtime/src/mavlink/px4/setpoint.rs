//! The setpoint PX4 receives: `SET_ATTITUDE_TARGET` with body rates (FRD, rad/s) and a
//! collective thrust normalized to `[0, 1]`, the attitude ignored (`type_mask` = 128).
//!
//! The MPC's thrust is a force (N). PX4 takes a normalized command `s` and treats it as
//! *relative thrust*: its control allocator already inverts the motor curve `THR_MDL_FAC`
//! (`FunctionMotors::updateValues`) before the outputs, so the command sent is proportional to
//! thrust, and [`ThrustModel`] is linear by default (`curve` = 0): `T(s) = m g s / s_h`, with
//! `s_h` the hover throttle (PX4's own assumption: its position controller,
//! `PositionControl::_accelerationControl`, takes specific thrust as `g s / s_h`). Set `curve` =
//! `k` only if PX4's `THR_MDL_FAC` is 0 *and* the motors really are nonlinear (a thrust-stand
//! fit of `f(s) = (1 - k) s + k s^2`); never copy PX4's `THR_MDL_FAC` into it, or the curve is inverted
//! twice. The model: `T(s) = m g f(s) / f(s_h)`, inverted as the root of the quadratic, clamped
//! to `[min, max]`.
//!
//! The hover throttle: `thrust.hover_throttle` from the config, else PX4's `MPC_THR_HOVER`
//! read at start. With `MPC_USE_HTE = 1` (PX4's default) PX4's own position modes fly on its
//! hover-thrust *estimate*, which is not written back to `MPC_THR_HOVER`: the parameter is only
//! the estimator's initial value, and `fly` then flies on that parameter (the estimator does not
//! run in offboard rate mode). If the vehicle's log shows a different `hover_thrust_estimate`,
//! put that figure in `thrust.hover_throttle`.

use mpc_generated::NU;

/// Normalized thrust <-> force.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThrustModel {
    /// Normalized thrust that holds the vehicle's weight (PX4 `MPC_THR_HOVER`), in (0, 1).
    pub hover_throttle: f64,
    /// Curve factor `k` in [0, 1] (PX4 `THR_MDL_FAC`): 0 linear, 1 quadratic in the command.
    pub curve: f64,
    /// Smallest command sent, in [0, 1).
    pub min: f64,
    /// Largest command sent, in (min, 1].
    pub max: f64,
}

impl Default for ThrustModel {
    fn default() -> Self {
        ThrustModel { hover_throttle: 0.5, curve: 0.0, min: 0.0, max: 1.0 }
    }
}

impl ThrustModel {
    fn relative(&self, s: f64) -> f64 {
        (1.0 - self.curve) * s + self.curve * s * s
    }

    /// The normalized command for `thrust` (N) on a vehicle of weight `weight` (N), clamped.
    /// A non-finite thrust gives the hover throttle.
    pub fn normalize(&self, thrust: f64, weight: f64) -> f64 {
        let r = thrust / weight * self.relative(self.hover_throttle);
        if !r.is_finite() {
            return self.hover_throttle.clamp(self.min, self.max);
        }
        let k = self.curve;
        let s = if k.abs() < 1e-9 {
            r
        } else {
            let b = 1.0 - k;
            (-b + (b * b + 4.0 * k * r.max(0.0)).sqrt()) / (2.0 * k)
        };
        s.clamp(self.min, self.max)
    }

    /// The force (N) a normalized command produces (the inverse of [`ThrustModel::normalize`]).
    pub fn thrust(&self, s: f64, weight: f64) -> f64 {
        weight * self.relative(s.clamp(0.0, 1.0)) / self.relative(self.hover_throttle)
    }

    /// The first field that is out of range, as `(field, value, rule)`.
    pub fn check(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !(ok(self.hover_throttle, 0.0, 1.0) && self.hover_throttle > 0.0 && self.hover_throttle < 1.0) {
            return Err(("hover_throttle", self.hover_throttle, "must be in (0, 1)"));
        }
        if !ok(self.curve, 0.0, 1.0) {
            return Err(("curve", self.curve, "must be in [0, 1]"));
        }
        if !(ok(self.min, 0.0, 1.0) && self.min < 1.0) {
            return Err(("min", self.min, "must be in [0, 1)"));
        }
        if !(ok(self.max, 0.0, 1.0) && self.max > self.min) {
            return Err(("max", self.max, "must be in (min, 1]"));
        }
        Ok(())
    }
}

/// What one control period sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSetpoint {
    /// rad/s, body FRD.
    pub rates: [f64; 3],
    /// Normalized collective thrust in `[0, 1]`.
    pub thrust: f64,
}

impl RateSetpoint {
    /// The MPC input `u = [T, wx, wy, wz]` through the thrust model.
    pub fn from_input(u: &[f64; NU], model: &ThrustModel, weight: f64) -> RateSetpoint {
        let rate = |v: f64| if v.is_finite() { v } else { 0.0 };
        RateSetpoint { rates: [rate(u[1]), rate(u[2]), rate(u[3])], thrust: model.normalize(u[0], weight) }
    }

    /// The `SET_ATTITUDE_TARGET` message for the autopilot `(system, component)`.
    pub fn message(&self, time_boot_ms: u32, target: (u8, u8)) -> ::mavlink::dialects::common::MavMessage {
        use ::mavlink::dialects::common::{AttitudeTargetTypemask, MavMessage, SET_ATTITUDE_TARGET_DATA};
        MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            time_boot_ms,
            q: [1.0, 0.0, 0.0, 0.0],
            body_roll_rate: self.rates[0] as f32,
            body_pitch_rate: self.rates[1] as f32,
            body_yaw_rate: self.rates[2] as f32,
            thrust: self.thrust as f32,
            target_system: target.0,
            target_component: target.1,
            type_mask: AttitudeTargetTypemask::from_bits_truncate(crate::mavlink::px4::TYPE_MASK_RATES_THRUST),
            thrust_body: [0.0; 3],
        })
    }
}

/// `ATTITUDE_TARGET_TYPEMASK` for attitude + thrust, the body rates ignored (1 | 2 | 4).
pub const TYPE_MASK_ATTITUDE_THRUST: u8 = 7;

/// The safe setpoint of a hand-over once the MPC's plan is used up: level attitude at heading
/// `yaw` (rad) with the normalized thrust `thrust`, as `SET_ATTITUDE_TARGET` with attitude +
/// thrust (`type_mask` 7, one of the two combinations PX4 flies in offboard on a multicopter).
pub fn level_message(
    yaw: f64,
    thrust: f64,
    time_boot_ms: u32,
    target: (u8, u8),
) -> ::mavlink::dialects::common::MavMessage {
    use ::mavlink::dialects::common::{AttitudeTargetTypemask, MavMessage, SET_ATTITUDE_TARGET_DATA};
    let yaw = if yaw.is_finite() { yaw } else { 0.0 };
    let q = crate::mavlink::px4::estimate::quaternion_zyx(&[0.0, 0.0, yaw]);
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms,
        q: q.map(|v| v as f32),
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: thrust as f32,
        target_system: target.0,
        target_component: target.1,
        type_mask: AttitudeTargetTypemask::from_bits_truncate(TYPE_MASK_ATTITUDE_THRUST),
        thrust_body: [0.0; 3],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_weight_gives_hover_throttle_and_the_curve_inverts() {
        for curve in [0.0, 0.3, 1.0] {
            let m = ThrustModel { hover_throttle: 0.4, curve, ..ThrustModel::default() };
            assert!((m.normalize(20.0, 20.0) - 0.4).abs() < 1e-12);
            for s in [0.1, 0.4, 0.7, 0.95] {
                assert!((m.normalize(m.thrust(s, 20.0), 20.0) - s).abs() < 1e-12, "curve {curve} s {s}");
            }
            assert_eq!(m.normalize(1e6, 20.0), 1.0);
            assert_eq!(m.normalize(-5.0, 20.0), 0.0);
            assert_eq!(m.normalize(f64::NAN, 20.0), 0.4);
        }
        // Linear: twice the weight is twice the hover throttle.
        assert!((ThrustModel::default().normalize(2.0 * 9.81, 9.81) - 1.0).abs() < 1e-12);
        assert!(ThrustModel { hover_throttle: 1.2, ..ThrustModel::default() }.check().is_err());
    }

    #[test]
    fn the_message_carries_rates_thrust_and_the_rates_only_type_mask() {
        let sp = RateSetpoint::from_input(&[2.0 * 9.81, 0.1, -0.2, f64::NAN], &ThrustModel::default(), 2.0 * 9.81);
        assert_eq!(sp.rates, [0.1, -0.2, 0.0]);
        let ::mavlink::dialects::common::MavMessage::SET_ATTITUDE_TARGET(m) = sp.message(7, (1, 1)) else {
            panic!("not SET_ATTITUDE_TARGET")
        };
        assert_eq!(m.type_mask.bits(), 128);
        assert_eq!((m.thrust, m.body_roll_rate, m.target_system), (0.5, 0.1, 1));
    }

    #[test]
    fn the_level_setpoint_is_attitude_and_thrust_at_the_heading() {
        let ::mavlink::dialects::common::MavMessage::SET_ATTITUDE_TARGET(m) = level_message(1.0, 0.45, 7, (1, 1))
        else {
            panic!("not SET_ATTITUDE_TARGET")
        };
        assert_eq!(m.type_mask.bits(), 7);
        let q = m.q.map(f64::from);
        assert!((q[0] - 0.5f64.cos()).abs() < 1e-6 && q[1] == 0.0 && q[2] == 0.0 && (q[3] - 0.5f64.sin()).abs() < 1e-6);
        assert_eq!(m.thrust, 0.45);
    }
}
