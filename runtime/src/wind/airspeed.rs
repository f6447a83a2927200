//! Pitot airspeed (paper eq. 1 and Section III): `V_p = sqrt(2 |dp| / rho)` with the sign kept,
//! the boom-to-wind angle from the attitude estimate, and the boom tip's own velocity along the
//! boom axis (for the optional motion compensation).
//!
//! Sign convention: positive airspeed is flow entering the probe from its front (wind coming
//! from ahead of the boom, or the boom moving forward). A negative `dp` (flow from behind) gives
//! a negative airspeed: it is reported, not folded into a positive one.

/// Signed pitot airspeed (m/s): `sign(dp) * sqrt(2 |dp| / rho)`. NaN in, NaN out.
pub fn airspeed_from_dp(dp_pa: f64, air_density: f64) -> f64 {
    let v = (2.0 * dp_pa.abs() / air_density).sqrt();
    if dp_pa < 0.0 { -v } else { v }
}

/// Differential pressure (Pa) a signed airspeed produces with a pressure coefficient `cp`
/// (the inverse of [`airspeed_from_dp`] times `cp`).
pub fn dp_from_airspeed(v: f64, air_density: f64, cp: f64) -> f64 {
    let q = 0.5 * air_density * cp * v * v;
    if v < 0.0 { -q } else { q }
}

/// The attitude estimate: ZYX Euler angles of body FRD relative to NED (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Attitude {
    /// rad, roll.
    pub phi: f64,
    /// rad, pitch.
    pub theta: f64,
    /// rad, yaw.
    pub psi: f64,
}

impl Attitude {
    /// The body x axis (the boom axis) in NED: `R(eta) e1 = [c(th)c(psi), c(th)s(psi), -s(th)]`.
    pub fn boom_axis_ned(&self) -> [f64; 3] {
        let (st, ct) = self.theta.sin_cos();
        let (sp, cp) = self.psi.sin_cos();
        [ct * cp, ct * sp, -st]
    }

    /// Whether every angle is finite.
    pub fn is_finite(&self) -> bool {
        self.phi.is_finite() && self.theta.is_finite() && self.psi.is_finite()
    }
}

/// Angle (rad, in [0, pi]) between the boom axis and the horizontal direction the wind comes
/// from. `wind_from_heading = None` is the paper's setup, the boom aligned with the wind
/// (heading = wind direction), where the angle is `|theta|` (roll does not move the body x axis).
pub fn boom_wind_angle(att: &Attitude, wind_from_heading: Option<f64>) -> f64 {
    match wind_from_heading {
        None => att.theta.abs(),
        Some(psi_w) => {
            let b = att.boom_axis_ned();
            let (s, c) = psi_w.sin_cos();
            let d = [c, s, 0.0];
            let dot = b[0] * d[0] + b[1] * d[1];
            // |b x d| with d horizontal.
            let cross = [-b[2] * d[1], b[2] * d[0], b[0] * d[1] - b[1] * d[0]];
            let n = (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
            n.atan2(dot)
        }
    }
}

/// The vehicle's motion, for the motion compensation (NED velocity, body FRD rates).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// m/s, NED.
    pub velocity_ned: [f64; 3],
    /// rad/s, body FRD.
    pub body_rates: [f64; 3],
}

impl Motion {
    /// m/s, the fastest vehicle velocity the compensation takes: the speed of sound (a pitot's
    /// incompressible reading means nothing beyond it, and no multirotor comes near it).
    pub const MAX_SPEED: f64 = 340.0;
    /// rad/s, the fastest body rate it takes (a racing quadrotor's flips stay under 40).
    pub const MAX_RATE: f64 = 100.0;

    /// Whether the motion is one a vehicle can have: each velocity component within
    /// [`Motion::MAX_SPEED`] and each rate within [`Motion::MAX_RATE`] (a NaN or an infinity
    /// fails the comparison too). Beyond that a state estimate is broken, and its `1e308` m/s
    /// would overflow the pipeline's moving average.
    pub fn is_plausible(&self) -> bool {
        self.velocity_ned.iter().all(|v| v.abs() <= Motion::MAX_SPEED)
            && self.body_rates.iter().all(|w| w.abs() <= Motion::MAX_RATE)
    }
}

/// Velocity (m/s) of the boom tip along the boom axis (positive forward, into the wind):
/// `e1 . (R^T v + omega x r_tip)`. With the tip on the body x axis the rotational part has no
/// component along the axis; it matters for a probe mounted above or below the centre of mass.
pub fn tip_velocity_along_boom(att: &Attitude, motion: &Motion, tip_body: [f64; 3]) -> f64 {
    let b = att.boom_axis_ned();
    let v = motion.velocity_ned;
    let w = motion.body_rates;
    let translational = b[0] * v[0] + b[1] * v[1] + b[2] * v[2];
    // x component of omega x r.
    let rotational = w[1] * tip_body[2] - w[2] * tip_body[1];
    translational + rotational
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn airspeed_keeps_the_sign_and_inverts_dp() {
        let rho = 1.225;
        assert!((airspeed_from_dp(9.8, rho) - 4.0).abs() < 1e-12);
        assert!((airspeed_from_dp(-9.8, rho) + 4.0).abs() < 1e-12);
        assert_eq!(airspeed_from_dp(0.0, rho), 0.0);
        assert!(airspeed_from_dp(f64::NAN, rho).is_nan());
        for v in [-7.0, -1.0, 0.0, 0.5, 3.0, 10.0] {
            assert!((airspeed_from_dp(dp_from_airspeed(v, rho, 1.0), rho) - v).abs() < 1e-12);
        }
    }

    #[test]
    fn aligned_boom_angle_is_abs_theta_and_heading_offsets_add() {
        let att = Attitude { phi: 0.3, theta: -0.2, psi: 1.0 };
        assert_eq!(boom_wind_angle(&att, None), 0.2);
        assert!((boom_wind_angle(&att, Some(1.0)) - 0.2).abs() < 1e-12);
        // Level, heading 30 deg off the wind: the angle is 30 deg.
        let level = Attitude { phi: 0.0, theta: 0.0, psi: 0.5 };
        assert!((boom_wind_angle(&level, Some(0.0)) - 0.5).abs() < 1e-12);
        // Facing away from the wind: 180 deg.
        let away = Attitude { psi: std::f64::consts::PI, ..Attitude::default() };
        assert!((boom_wind_angle(&away, Some(0.0)) - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn tip_velocity_projects_the_vehicle_velocity_and_rotation() {
        let att = Attitude { phi: 0.0, theta: 0.0, psi: std::f64::consts::FRAC_PI_2 };
        let m = Motion { velocity_ned: [1.0, 2.0, 3.0], body_rates: [0.0, 0.5, 0.7] };
        // Heading east: the boom axis is +E.
        assert!((tip_velocity_along_boom(&att, &m, [1.0, 0.0, 0.0]) - 2.0).abs() < 1e-12);
        // A tip 0.1 m below the centre (z down) moves forward under a nose-up pitch rate.
        assert!((tip_velocity_along_boom(&att, &m, [1.0, 0.0, 0.1]) - (2.0 + 0.05)).abs() < 1e-12);
    }
}
