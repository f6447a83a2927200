//! Exponential moving average (paper Section III, first stage): suppresses the Gaussian
//! vibration noise of the instantaneous reading.
//!
//! `y_i = y_{i-1} + a (x_i - y_{i-1})` with `a = alpha_EMA` at the nominal sensor rate, exactly the
//! paper's filter when samples arrive at that rate. Samples that arrive at another interval `dt`
//! use `a = 1 - (1 - alpha)^(dt * rate)`, the same time constant (two half-period steps decay
//! like one full one), so a MAVLink source with jitter does not change the filter's bandwidth.
//! The first sample initializes the state (no start-up transient from zero).
//!
//! Group delay at low frequency: `(1 - alpha) / alpha` samples (0.19 s for alpha = 0.05 at
//! 100 Hz); this is the lag the optional delay compensation removes from the buffer's timestamps.
//! A sample that is not pushed (flagged unusable upstream) leaves the state as it is: the filter
//! holds its last output.

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct Ema {
    alpha: f64,
    sample_rate: f64,
    /// (time of the last sample, output).
    state: Option<(f64, f64)>,
}

impl Ema {
    /// `alpha` in (0, 1] at `sample_rate` (Hz).
    pub fn new(alpha: f64, sample_rate: f64) -> Ema {
        Ema { alpha, sample_rate, state: None }
    }

    /// Filters `x` observed at time `t` (s). A non-increasing `t` counts as one nominal period.
    pub fn update(&mut self, t: f64, x: f64) -> f64 {
        let y = match self.state {
            None => x,
            Some((t_last, y)) => {
                let periods = (t - t_last) * self.sample_rate;
                let a = if periods.is_nan() || periods <= 0.0 || (periods - 1.0).abs() < 1e-6 {
                    self.alpha
                } else {
                    1.0 - (1.0 - self.alpha).powf(periods)
                };
                y + a * (x - y)
            }
        };
        self.state = Some((t, y));
        y
    }

    /// The last output, if any sample was pushed since the last reset.
    pub fn value(&self) -> Option<f64> {
        self.state.map(|(_, y)| y)
    }

    /// Forgets the state: the next sample starts the filter again.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Low-frequency group delay (s): `(1 - alpha) / (alpha * rate)`.
    pub fn group_delay(&self) -> f64 {
        (1.0 - self.alpha) / (self.alpha * self.sample_rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_is_one_minus_decay_to_the_n() {
        let alpha = 0.05;
        let mut e = Ema::new(alpha, 100.0);
        for i in 0..10 {
            assert_eq!(e.update(i as f64 * 0.01, 0.0), 0.0);
        }
        for n in 1..400 {
            let y = e.update((9 + n) as f64 * 0.01, 1.0);
            let expected = 1.0 - (1.0 - alpha).powi(n);
            assert!((y - expected).abs() < 1e-12, "n = {n}: {y} vs {expected}");
        }
    }

    #[test]
    fn first_sample_initializes_and_reset_forgets() {
        let mut e = Ema::new(0.05, 100.0);
        assert_eq!(e.value(), None);
        assert_eq!(e.update(0.0, 3.0), 3.0);
        e.reset();
        assert_eq!(e.update(0.01, -2.0), -2.0);
    }

    #[test]
    fn ramp_lags_by_the_group_delay() {
        let (alpha, rate) = (0.05, 100.0);
        let mut e = Ema::new(alpha, rate);
        let slope = 2.0; // per second
        let mut y = 0.0;
        let mut t = 0.0;
        for i in 0..3000 {
            t = i as f64 / rate;
            y = e.update(t, slope * t);
        }
        let lag = (slope * t - y) / slope;
        assert!((lag - e.group_delay()).abs() < 1e-9, "lag {lag} vs {}", e.group_delay());
        assert!((e.group_delay() - 0.19).abs() < 1e-12);
    }

    #[test]
    fn half_period_steps_match_one_full_period() {
        let mut full = Ema::new(0.05, 100.0);
        let mut half = Ema::new(0.05, 100.0);
        full.update(0.0, 0.0);
        half.update(0.0, 0.0);
        let a = full.update(0.01, 1.0);
        half.update(0.005, 1.0);
        let b = half.update(0.01, 1.0);
        assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        // A long gap forgets the old state almost entirely.
        let c = half.update(100.0, 5.0);
        assert!((c - 5.0).abs() < 1e-12);
    }
}
