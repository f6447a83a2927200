//! Offset-free MPC: the estimate of the acceleration the prediction model lacks (rotor drag,
//! a wrong mass or hover thrust, a drag model that is off), from the model's own prediction
//! error, fed to the solver as [`Params::disturbance`] over the whole horizon.
//!
//! Each control period, with the state `x_k` just measured and the previous period's state
//! `x_{k-1}`, applied input `u_{k-1}` and preview `w_{k-1}` (stage 0):
//!
//! ```text
//! e_k = (v_k - F(x_{k-1}, u_{k-1}, w_{k-1}; d_{k-1})_v) / Ts     unexplained acceleration (m/s^2)
//! d_k = clamp(d_{k-1} + g e_k),   g = 1 - exp(-Ts / tau)          a first-order integrator
//! ```
//!
//! `F` is the generated RK4 model the solver plans with, so at rest `d` settles where the
//! model's prediction matches the vehicle's motion: the MPC then plans against the force it was
//! missing, and the steady position offset goes (the integral action PX4's velocity loop has).
//! The innovations telescope (`sum e_k ~ (v_end - v_start) / Ts` of the noise), so velocity
//! noise `sigma_v` costs about `sigma_v / tau` in `d`, not `sigma_v / Ts`.
//!
//! Anti-windup: `d` is clamped (horizontal norm and vertical part separately), and it is not
//! updated after a step whose thrust was at its bound or that fell back (the vehicle did not
//! fly what the model was told). The estimate is reset (to zero) on hand-over and whenever the
//! controller is reset (a new offboard session, a mode change); a period without a step (a
//! missed state, a skipped feedback) re-anchors the prediction without updating.
//!
//! Nothing here allocates or panics: a non-finite state or prediction skips the update.

use mpc_generated::generated::{TS, dynamics};
use mpc_generated::{NU, NX, Params};

/// How fast the estimate follows and how large it may grow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceSettings {
    /// s, the integrator's time constant `tau`.
    pub time_constant: f64,
    /// m/s^2, the largest horizontal estimate (norm of the north and east parts).
    pub max_horizontal: f64,
    /// m/s^2, the largest vertical estimate (either sign).
    pub max_vertical: f64,
}

impl DisturbanceSettings {
    /// `tau` = 1 s: several times the MPC's 1 s horizon would leave the offset for tens of
    /// seconds; much shorter and the estimate follows the gusts the preview is for. The limits,
    /// 0.3 g horizontally (a 17 deg tilt) and 0.25 g vertically, stay inside the model's thrust
    /// and tilt bounds, so a wound-up estimate cannot plan beyond them.
    pub const DEFAULT: DisturbanceSettings =
        DisturbanceSettings { time_constant: 1.0, max_horizontal: 2.94, max_vertical: 2.45 };

    /// `Err` names the field and the value: the time constant must be finite and > 0, the
    /// limits finite and >= 0.
    pub fn check(&self) -> Result<(), String> {
        if !(self.time_constant.is_finite() && self.time_constant > 0.0) {
            return Err(format!("time_constant = {}: must be a finite number of seconds > 0", self.time_constant));
        }
        for (name, v) in [("max_horizontal", self.max_horizontal), ("max_vertical", self.max_vertical)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v}: must be a finite acceleration >= 0 (m/s^2)"));
            }
        }
        Ok(())
    }
}

impl Default for DisturbanceSettings {
    fn default() -> Self {
        DisturbanceSettings::DEFAULT
    }
}

/// What the last period applied: the start of the next prediction.
#[derive(Debug, Clone, Copy)]
struct Applied {
    x: [f64; NX],
    u: [f64; NU],
    wind: f64,
}

/// The disturbance observer of the offset-free MPC.
#[derive(Debug, Clone)]
pub struct DisturbanceObserver {
    settings: DisturbanceSettings,
    gain: f64,
    estimate: [f64; 3],
    last: Option<Applied>,
    updates: u64,
}

impl DisturbanceObserver {
    /// An observer at zero. The settings must pass [`DisturbanceSettings::check`] (else the
    /// defaults are used: the hot path never fails on them).
    pub fn new(settings: DisturbanceSettings) -> DisturbanceObserver {
        let settings = if settings.check().is_ok() { settings } else { DisturbanceSettings::DEFAULT };
        DisturbanceObserver {
            gain: 1.0 - (-TS / settings.time_constant).exp(),
            settings,
            estimate: [0.0; 3],
            last: None,
            updates: 0,
        }
    }

    /// The observer's settings (after [`DisturbanceSettings::check`]).
    pub fn settings(&self) -> &DisturbanceSettings {
        &self.settings
    }

    /// m/s^2 NED, the current estimate.
    pub fn estimate(&self) -> [f64; 3] {
        self.estimate
    }

    /// Updates applied since the start (or the last reset).
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Back to zero, nothing to predict from.
    pub fn reset(&mut self) {
        self.estimate = [0.0; 3];
        self.last = None;
        self.updates = 0;
    }

    /// No prediction from the last period (a missed or skipped step): the next state anchors.
    pub fn reanchor(&mut self) {
        self.last = None;
    }

    /// The state `x` arrived one period after the last [`DisturbanceObserver::applied`]:
    /// updates the estimate from the prediction error under `params` (the solver's, whose own
    /// `disturbance` is ignored: the observer's estimate is the one predicted with). Returns the
    /// estimate.
    pub fn update(&mut self, x: &[f64; NX], params: &Params) -> [f64; 3] {
        let Some(last) = self.last.take() else { return self.estimate };
        if !x.iter().all(|v| v.is_finite()) {
            return self.estimate;
        }
        let p = Params { disturbance: self.estimate, ..*params };
        let predicted = dynamics(&last.x, &last.u, last.wind, &p);
        let mut next = self.estimate;
        for i in 0..3 {
            next[i] += self.gain * (x[3 + i] - predicted[3 + i]) / TS;
        }
        if !next.iter().all(|v| v.is_finite()) {
            return self.estimate;
        }
        let horizontal = next[0].hypot(next[1]);
        if horizontal > self.settings.max_horizontal {
            let s = self.settings.max_horizontal / horizontal;
            next[0] *= s;
            next[1] *= s;
        }
        next[2] = next[2].clamp(-self.settings.max_vertical, self.settings.max_vertical);
        self.estimate = next;
        self.updates += 1;
        self.estimate
    }

    /// The step from `x` flew `u` with stage-0 wind `wind`. `hold`: the vehicle will not fly
    /// what the model was told (thrust at its bound, a fallback): the next update is skipped
    /// (anti-windup).
    pub fn applied(&mut self, x: &[f64; NX], u: &[f64; NU], wind: f64, hold: bool) {
        self.last = (!hold && x.iter().chain(u).all(|v| v.is_finite()) && wind.is_finite()).then_some(Applied {
            x: *x,
            u: *u,
            wind,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpc_generated::{DEFAULT_PARAMS, u_hover};

    /// A plant that is the model plus a constant acceleration `true_d`, under a fixed input:
    /// the estimate converges to `true_d` with the integrator's time constant.
    #[test]
    fn converges_to_a_constant_unmodelled_acceleration() {
        let true_d = [0.4, -0.25, 0.3];
        let plant = Params { disturbance: true_d, ..DEFAULT_PARAMS };
        let mut obs = DisturbanceObserver::new(DisturbanceSettings::DEFAULT);
        let u = u_hover(&DEFAULT_PARAMS);
        let mut x = [0.0; NX];
        let steps = (5.0 / TS).round() as usize; // 5 time constants
        for _ in 0..steps {
            obs.applied(&x, &u, 2.0, false);
            x = dynamics(&x, &u, 2.0, &plant);
            obs.update(&x, &DEFAULT_PARAMS);
        }
        let d = obs.estimate();
        for i in 0..3 {
            // exp(-5) = 0.7 % left after five time constants; 2 % margin.
            assert!((d[i] - true_d[i]).abs() < 0.02 * true_d[i].abs(), "axis {i}: {d:?} against {true_d:?}");
        }
        assert_eq!(obs.updates(), steps as u64);
    }

    #[test]
    fn is_clamped_held_on_saturation_and_reset() {
        let plant = Params { disturbance: [9.0, 9.0, -9.0], ..DEFAULT_PARAMS };
        let s = DisturbanceSettings::DEFAULT;
        let mut obs = DisturbanceObserver::new(s);
        let u = u_hover(&DEFAULT_PARAMS);
        let mut x = [0.0; NX];
        for _ in 0..(10.0 / TS) as usize {
            obs.applied(&x, &u, 0.0, false);
            x = dynamics(&x, &u, 0.0, &plant);
            obs.update(&x, &DEFAULT_PARAMS);
            x = [0.0; NX]; // keep the vehicle near the model's envelope
        }
        let d = obs.estimate();
        assert!((d[0].hypot(d[1]) - s.max_horizontal).abs() < 1e-9, "{d:?}");
        assert!((d[2] + s.max_vertical).abs() < 1e-12, "{d:?}");

        // A held step (saturated thrust) does not update; nor does a state after a re-anchor.
        let n = obs.updates();
        obs.applied(&x, &u, 0.0, true);
        obs.update(&dynamics(&x, &u, 0.0, &plant), &DEFAULT_PARAMS);
        obs.applied(&x, &u, 0.0, false);
        obs.reanchor();
        obs.update(&dynamics(&x, &u, 0.0, &plant), &DEFAULT_PARAMS);
        assert_eq!(obs.updates(), n);

        // Non-finite input never reaches the estimate.
        obs.applied(&x, &u, 0.0, false);
        obs.update(&[f64::NAN; NX], &DEFAULT_PARAMS);
        obs.applied(&x, &[f64::INFINITY; NU], 0.0, false);
        obs.update(&x, &DEFAULT_PARAMS);
        assert!(obs.estimate().iter().all(|v| v.is_finite()));
        assert_eq!(obs.updates(), n);

        obs.reset();
        assert_eq!((obs.estimate(), obs.updates()), ([0.0; 3], 0));
    }

    #[test]
    fn bad_settings_are_named_and_replaced_by_the_defaults() {
        let bad = DisturbanceSettings { time_constant: 0.0, ..DisturbanceSettings::DEFAULT };
        assert!(bad.check().unwrap_err().contains("time_constant = 0"));
        let bad_limit = DisturbanceSettings { max_vertical: f64::NAN, ..DisturbanceSettings::DEFAULT };
        assert!(bad_limit.check().unwrap_err().contains("max_vertical = NaN"));
        assert_eq!(*DisturbanceObserver::new(bad).settings(), DisturbanceSettings::DEFAULT);
    }
}
