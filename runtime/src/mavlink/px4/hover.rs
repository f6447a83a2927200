//! PX4's own hover thrust, measured from its `ATTITUDE_TARGET` while it holds the vehicle.
//!
//! In Hold (and Position mode, sticks centred) PX4's position controller flies the thrust its
//! hover-thrust estimator learnt (`MPC_USE_HTE`, on by default in v1.12), not `MPC_THR_HOVER`,
//! and `ATTITUDE_TARGET.thrust` (10 Hz on the onboard link) is that setpoint's |thrust_body|,
//! normalized as `fly`'s `SET_ATTITUDE_TARGET` thrust is. So the thrust PX4 hovers with, before
//! the switch, is the hover throttle `fly` should fly: a wrong `MPC_THR_HOVER` (or a configured
//! value from another payload) no longer costs the hover its height.
//!
//! Only samples of a steady hover count: PX4 flying itself in the air (armed, not OFFBOARD,
//! `EXTENDED_SYS_STATE` in the air) with the vehicle still (|v_z| below [`STEADY_VZ`], |v_xy|
//! below [`STEADY_VXY`]). The measurement is the mean of the samples of the last [`WINDOW_S`],
//! once there are at least [`MIN_SAMPLES`] and their standard deviation is below [`MAX_STD`].
//! Fixed storage, nothing allocated.

/// s, the window averaged.
pub const WINDOW_S: f64 = 2.0;
/// Samples the window must hold (PX4 sends 10 a second).
pub const MIN_SAMPLES: usize = 15;
/// Standard deviation (normalized thrust) above which the hover is not steady.
pub const MAX_STD: f64 = 0.02;
/// m/s, the vertical speed of a steady hover.
pub const STEADY_VZ: f64 = 0.2;
/// m/s, the horizontal speed of a steady hover.
pub const STEADY_VXY: f64 = 0.5;
/// Relative disagreement between the measured hover thrust and the one configured or read
/// from `MPC_THR_HOVER` that is said loudly.
pub const DISAGREEMENT: f64 = 0.10;
/// s: the takeover waits at most this long for a steady measurement while PX4 sends
/// `ATTITUDE_TARGET`; then `fly` flies the configured or PX4's `MPC_THR_HOVER` and says so.
pub const MAX_WAIT_S: f64 = 8.0;

const RING: usize = 64;

/// The measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverMeasurement {
    /// Normalized thrust, the window's mean.
    pub thrust: f64,
    /// The window's standard deviation.
    pub std: f64,
    /// Samples in the window.
    pub samples: usize,
}

/// The steady samples of PX4's `ATTITUDE_TARGET.thrust`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverThrust {
    ring: [(f64, f64); RING],
    total: usize,
}

impl Default for HoverThrust {
    fn default() -> Self {
        HoverThrust { ring: [(f64::NEG_INFINITY, 0.0); RING], total: 0 }
    }
}

/// Whether a sample at velocity `v` (NED, m/s) is of a steady hover.
pub fn steady(v: [f64; 3]) -> bool {
    v[2].abs() < STEADY_VZ && v[0].hypot(v[1]) < STEADY_VXY
}

impl HoverThrust {
    /// One `ATTITUDE_TARGET.thrust` received at `t` of a steady hover flown by PX4 (the caller
    /// judges that); non-finite or out-of-range values are dropped.
    pub fn push(&mut self, t: f64, thrust: f64) {
        if !(thrust.is_finite() && thrust > 0.0 && thrust < 1.0) {
            return;
        }
        self.ring[self.total % RING] = (t, thrust);
        self.total += 1;
    }

    /// The measurement at `now`, if the last [`WINDOW_S`] hold a steady hover.
    pub fn measure(&self, now: f64) -> Option<HoverMeasurement> {
        let (mut n, mut sum, mut sq) = (0usize, 0.0, 0.0);
        for &(t, x) in &self.ring {
            if t <= now && now - t <= WINDOW_S {
                n += 1;
                sum += x;
                sq += x * x;
            }
        }
        if n < MIN_SAMPLES {
            return None;
        }
        let mean = sum / n as f64;
        let std = (sq / n as f64 - mean * mean).max(0.0).sqrt();
        (std <= MAX_STD).then_some(HoverMeasurement { thrust: mean, std, samples: n })
    }
}

/// The relative disagreement of `other` from the measured `measured` (|other - m| / m).
pub fn disagreement(measured: f64, other: f64) -> f64 {
    (other - measured).abs() / measured
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_steady_window_measures_its_mean_and_a_short_or_noisy_one_nothing() {
        let mut h = HoverThrust::default();
        for k in 0..10 {
            h.push(0.1 * k as f64, 0.62);
        }
        assert_eq!(h.measure(0.9), None, "10 samples: too few");
        for k in 10..30 {
            h.push(0.1 * k as f64, if k % 2 == 0 { 0.61 } else { 0.63 });
        }
        let m = h.measure(2.9).unwrap();
        assert!((m.thrust - 0.62).abs() < 2e-3 && m.samples >= MIN_SAMPLES, "{m:?}");
        // The window moves on: 5 s later nothing is recent.
        assert_eq!(h.measure(8.0), None);
        // Noisy: alternating 0.55 / 0.70 (std 0.075).
        let mut noisy = HoverThrust::default();
        for k in 0..30 {
            noisy.push(0.1 * k as f64, if k % 2 == 0 { 0.55 } else { 0.70 });
        }
        assert_eq!(noisy.measure(2.9), None);
        // Garbage is dropped.
        let mut g = HoverThrust::default();
        for k in 0..30 {
            g.push(0.1 * k as f64, f64::NAN);
        }
        assert_eq!(g.measure(2.9), None);
        assert!(steady([0.1, 0.1, 0.05]) && !steady([0.0, 0.0, 0.5]) && !steady([1.0, 0.0, 0.0]));
        assert!((disagreement(0.5, 0.35) - 0.3).abs() < 1e-12);
    }
}
