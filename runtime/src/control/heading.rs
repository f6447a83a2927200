//! Heading into the wind: the yaw reference turned slowly so the boom (body +x) points into the
//! mean wind, which the paper leaves to the operator ("known in advance or estimated by letting
//! the drone slightly drift").
//!
//! The mean wind's direction is read from the tilt needed to hold position. In a steady hover the
//! thrust's horizontal part balances every horizontal force the air puts on the vehicle (eq. (2)'s
//! drag, rotor drag, whatever the model lacks), so the air's push is
//!
//! ```text
//! a_air = (T / m) [r13, r23]          (NED, m/s^2; r = R(eta) e3, the body z axis)
//! ```
//!
//! whatever the controller knows. It is low-passed over `time_constant` (turbulence and
//! manoeuvres average out), and while it is at least `min_accel` (a wind the vehicle feels) the
//! target heading is upwind, `atan2(-a_e, -a_n)`. The reference moves toward it at most
//! `max_rate`, and only while the boom is more than `dead_band` off it (no hunting in a gusty
//! wind whose direction wanders).
//!
//! Nothing here allocates or panics: a non-finite input skips the update.

use mpc_generated::{NU, NX};

/// How the heading follows the wind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingSettings {
    /// s, the low-pass on the air's push.
    pub time_constant: f64,
    /// m/s^2, the smallest push that has a direction worth turning to.
    pub min_accel: f64,
    /// rad, the boom this close to upwind is left where it is.
    pub dead_band: f64,
    /// rad/s, the yaw reference's largest rate.
    pub max_rate: f64,
}

impl HeadingSettings {
    /// 5 s of averaging (five times the horizon; gusts of the IEC field's seconds average out),
    /// 0.05 m/s^2 (eq. (2)'s drag on the S500 at about 3 m/s), 10 deg of dead band and
    /// 10 deg/s: a 90 deg turn in 9 s, slow beside the MPC's 1 s horizon.
    pub const DEFAULT: HeadingSettings = HeadingSettings {
        time_constant: 5.0,
        min_accel: 0.05,
        dead_band: 10.0 * std::f64::consts::PI / 180.0,
        max_rate: 10.0 * std::f64::consts::PI / 180.0,
    };
}

impl Default for HeadingSettings {
    fn default() -> Self {
        HeadingSettings::DEFAULT
    }
}

/// The heading controller: the filtered push and the yaw reference it turns.
#[derive(Debug, Clone)]
pub struct HeadingControl {
    settings: HeadingSettings,
    push: [f64; 2],
    reference: Option<f64>,
    turning: bool,
}

impl HeadingControl {
    /// Nothing learnt yet; the first update starts from the heading it is given.
    pub fn new(settings: HeadingSettings) -> HeadingControl {
        HeadingControl { settings, push: [0.0; 2], reference: None, turning: false }
    }

    /// Forgets the wind; the next update starts from the heading it is given.
    pub fn reset(&mut self) {
        self.push = [0.0; 2];
        self.reference = None;
        self.turning = false;
    }

    /// m/s^2 NED, the filtered push of the air (north, east).
    pub fn push(&self) -> [f64; 2] {
        self.push
    }

    /// rad, the upwind heading, once the push is large enough to have one.
    pub fn upwind(&self) -> Option<f64> {
        let [n, e] = self.push;
        (n.hypot(e) >= self.settings.min_accel).then(|| (-e).atan2(-n))
    }

    /// One period of `dt` s: the state `x`, the input `u` flown and the model's mass `mass`.
    /// `psi_ref` is the current yaw reference (the first call starts from it). Returns the new
    /// yaw reference (rad, continuous: it moves by at most `max_rate * dt`, never wraps).
    pub fn update(&mut self, x: &[f64; NX], u: &[f64; NU], mass: f64, dt: f64, psi_ref: f64) -> f64 {
        let reference = *self.reference.get_or_insert(psi_ref);
        let (phi, theta, psi) = (x[6], x[7], x[8]);
        let ok = [phi, theta, psi, u[0], mass, dt, psi_ref].iter().all(|v| v.is_finite()) && mass > 0.0 && dt > 0.0;
        if !ok {
            return reference;
        }
        let (sphi, cphi) = phi.sin_cos();
        let (sth, _) = theta.sin_cos();
        let (spsi, cpsi) = psi.sin_cos();
        let r13 = cphi * sth * cpsi + sphi * spsi;
        let r23 = cphi * sth * spsi - sphi * cpsi;
        let k = u[0] / mass;
        let alpha = 1.0 - (-dt / self.settings.time_constant).exp();
        self.push[0] += alpha * (k * r13 - self.push[0]);
        self.push[1] += alpha * (k * r23 - self.push[1]);
        let Some(target) = self.upwind() else { return reference };
        // The error to the target, wrapped to (-pi, pi]: the reference turns the short way.
        let tau = std::f64::consts::TAU;
        let error = target - reference - tau * ((target - reference) / tau).round();
        // Hysteresis: a turn starts beyond the dead band and goes on to the target.
        if error.abs() > self.settings.dead_band {
            self.turning = true;
        }
        if !self.turning {
            return reference;
        }
        let step = error.clamp(-self.settings.max_rate * dt, self.settings.max_rate * dt);
        if (error - step).abs() < 1e-9 {
            self.turning = false;
        }
        let next = reference + step;
        self.reference = Some(next);
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hover attitude holding against an air push `a` (NED) at heading `psi`: the thrust's
    /// horizontal part cancels it.
    fn hover_state(a: [f64; 2], psi: f64, g: f64) -> [f64; NX] {
        // Hover: (T/m) R e3 = g e3 + a, so r = R e3 = (a_n, a_e, g) / |.| and T/m = |(a_n, a_e, g)|.
        let norm = (a[0] * a[0] + a[1] * a[1] + g * g).sqrt();
        let r = [a[0] / norm, a[1] / norm];
        // Solve r13, r23 for phi, theta at yaw psi: [r13, r23] = Rz(psi) [cphi sth, -sphi].
        let (s, c) = psi.sin_cos();
        let bx = c * r[0] + s * r[1];
        let by = -s * r[0] + c * r[1];
        let phi = (-by).asin();
        let theta = (bx / phi.cos()).asin();
        let mut x = [0.0; NX];
        x[6] = phi;
        x[7] = theta;
        x[8] = psi;
        x
    }

    #[test]
    fn turns_the_boom_into_a_crosswind_at_its_rate_and_stops_in_the_dead_band() {
        let (m, g, dt) = (2.0, 9.81, 1.0 / 30.0);
        let s = HeadingSettings::DEFAULT;
        let mut h = HeadingControl::new(s);
        // The wind blows from the east (from +e to -e): its push is toward -e; upwind is east,
        // psi = +90 deg. The vehicle starts at psi = 0: 90 deg off.
        let a = [0.0, -0.3];
        let mut psi = 0.0;
        let mut max_step: f64 = 0.0;
        for _ in 0..(60.0 / dt) as usize {
            let x = hover_state(a, psi, g);
            let norm = (a[0] * a[0] + a[1] * a[1] + g * g).sqrt();
            let next = h.update(&x, &[m * norm, 0.0, 0.0, 0.0], m, dt, psi);
            max_step = max_step.max((next - psi).abs());
            psi = next; // the MPC tracks the slow reference
        }
        let up = h.upwind().unwrap();
        assert!((up - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "upwind {up}");
        assert!((psi - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "heading {psi}");
        assert!(max_step <= s.max_rate * dt + 1e-12, "{max_step}");
    }

    #[test]
    fn holds_in_calm_air_within_the_dead_band_and_on_bad_input() {
        let (m, g, dt) = (2.0, 9.81, 1.0 / 30.0);
        let s = HeadingSettings::DEFAULT;
        // Calm: no push, no direction.
        let mut h = HeadingControl::new(s);
        for _ in 0..300 {
            assert_eq!(h.update(&hover_state([0.0, 0.0], 0.3, g), &[m * g, 0.0, 0.0, 0.0], m, dt, 0.3), 0.3);
        }
        assert!(h.upwind().is_none());
        // Upwind 5 deg off the boom (inside the 10 deg dead band): no turn.
        let mut h = HeadingControl::new(s);
        let off = 5.0f64.to_radians();
        let a = [-0.3 * off.cos(), -0.3 * off.sin()];
        let norm = (0.09 + g * g).sqrt();
        for _ in 0..900 {
            assert_eq!(h.update(&hover_state(a, 0.0, g), &[m * norm, 0.0, 0.0, 0.0], m, dt, 0.0), 0.0);
        }
        assert!((h.upwind().unwrap() - off).abs() < 1e-3);
        // NaN in, the reference out unchanged.
        assert_eq!(h.update(&[f64::NAN; NX], &[m * g, 0.0, 0.0, 0.0], m, dt, 0.0), 0.0);
        assert!(h.push().iter().all(|v| v.is_finite()));
    }
}
