//! An estimator's yaw reset, told from a turn.
//!
//! EKF2 resets its yaw when it realigns (a magnetometer or vision yaw fused again, an in-flight
//! alignment); the position reset's rule ([`super::supervisor::estimator_jump`]) has its heading
//! twin here:
//! between two fresh states, the heading's change beyond what the last state's body rates
//! explain is a reset when it is larger than [`YAW_RESET_RAD`], or when the estimator's reset
//! counter moved (any jump above [`COUNTED_MIN_RAD`]). PX4 v1.12's `ODOMETRY` never fills
//! `reset_counter` (its stream leaves it 0), so on v1.12 the jump alone tells it. The
//! supervisor moves its heading reference by the jump, so the vehicle is not turned across it.

use super::supervisor::{Sample, unwrap_heading};

/// rad, a heading jump beyond the rates' that is a yaw reset without a reset counter.
pub const YAW_RESET_RAD: f64 = 0.2;
/// rad, the least jump a counted reset moves the reference by (below it: the position moved).
pub const COUNTED_MIN_RAD: f64 = 0.05;
/// s, states further apart are not compared (the position rule's window).
pub const WINDOW_S: f64 = 0.5;

/// The heading jump (rad, within pi) between `last` and `now`, if it is a yaw reset.
pub fn heading_jump(last: &Sample, now: &Sample, counted: bool) -> Option<f64> {
    let dt = now.t - last.t;
    if !(0.0..=WINDOW_S).contains(&dt) {
        return None;
    }
    let (phi, theta) = (last.x[6], last.x[7]);
    let [_, q, r] = last.rates;
    // ZYX Euler: psi_dot = (q sin(phi) + r cos(phi)) / cos(theta).
    let psi_dot = (q * phi.sin() + r * phi.cos()) / theta.cos().max(0.1);
    let jump = unwrap_heading(now.x[8] - last.x[8] - psi_dot * dt, 0.0);
    if !jump.is_finite() {
        return None;
    }
    let limit = if counted { COUNTED_MIN_RAD } else { YAW_RESET_RAD };
    (jump.abs() > limit).then_some(jump)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(t: f64, psi: f64, r: f64) -> Sample {
        let mut x = [0.0; 9];
        x[8] = psi;
        Sample { x, rates: [0.0, 0.0, r], t, reset_counter: Some(0) }
    }

    #[test]
    fn a_jump_beyond_the_yaw_rate_is_a_reset_and_a_turn_is_not() {
        // A 1 rad/s turn over 20 ms: 0.02 rad, all explained.
        assert_eq!(heading_jump(&state(1.0, 0.5, 1.0), &state(1.02, 0.52, 1.0), false), None);
        // EKF2 realigns by 0.6 rad.
        let j = heading_jump(&state(1.0, 0.5, 0.0), &state(1.02, 1.1, 0.0), false).unwrap();
        assert!((j - 0.6).abs() < 1e-12);
        // Across the +-pi wrap: 3.1 -> -3.0 is a 0.18 rad turn, not a 6.1 rad jump.
        assert_eq!(heading_jump(&state(1.0, 3.1, 0.0), &state(1.02, -3.0, 0.0), false), None);
        let j = heading_jump(&state(1.0, 3.0, 0.0), &state(1.02, -2.8, 0.0), false).unwrap();
        assert!((j - (std::f64::consts::TAU - 5.8)).abs() < 1e-9, "{j}");
        // Counted by the estimator: a small jump moves the reference too; none at all does not.
        assert!(heading_jump(&state(1.0, 0.5, 0.0), &state(1.02, 0.58, 0.0), true).is_some());
        assert_eq!(heading_jump(&state(1.0, 0.5, 0.0), &state(1.02, 0.53, 0.0), true), None, "estimate noise");
        assert_eq!(heading_jump(&state(1.0, 0.5, 0.0), &state(1.02, 0.5, 0.0), true), None);
        // A gap is not compared.
        assert_eq!(heading_jump(&state(1.0, 0.5, 0.0), &state(2.0, 1.5, 0.0), false), None);
    }
}
