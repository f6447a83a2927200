//! The transport delay of eq. (8): `tau = D / V_safe`, `V_safe = max(MA(v), V_th)`.
//!
//! Under Taylor's frozen-turbulence hypothesis the flow the probe measures at the boom tip
//! reaches the drone `D / U` later, `U` the mean wind (estimated by the moving average of the
//! filtered speed over `T_MA`). The floor `V_th` keeps `tau` finite at near-zero wind; before any
//! sample the mean is taken as `V_th` too, so `tau` starts at its largest value `D / V_th`.

use super::moving_average::MovingAverage;

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayEstimator {
    ma: MovingAverage,
    boom_length: f64,
    v_threshold: f64,
}

impl DelayEstimator {
    /// An estimator for a boom of `boom_length` m, with the pipeline's V_th, T_MA and sample rate.
    pub fn new(boom_length: f64, v_threshold: f64, ma_window: f64, sample_rate: f64) -> DelayEstimator {
        DelayEstimator { ma: MovingAverage::new(ma_window, sample_rate), boom_length, v_threshold }
    }

    /// Pushes one filtered wind speed.
    pub fn update(&mut self, t: f64, v_filtered: f64) {
        self.ma.update(t, v_filtered);
    }

    /// The moving average, `None` before the first sample.
    pub fn mean(&self) -> Option<f64> {
        self.ma.mean()
    }

    /// `V_safe = max(MA, V_th)` (m/s).
    pub fn v_safe(&self) -> f64 {
        match self.ma.mean() {
            Some(m) if m > self.v_threshold => m,
            _ => self.v_threshold,
        }
    }

    /// `tau = D / V_safe` (s).
    pub fn tau(&self) -> f64 {
        self.boom_length / self.v_safe()
    }

    /// Forgets the history.
    pub fn reset(&mut self) {
        self.ma.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tau_is_boom_over_the_floored_mean() {
        let mut d = DelayEstimator::new(1.0, 1.0, 1.0, 100.0);
        assert_eq!(d.tau(), 1.0);
        for i in 0..200 {
            d.update(i as f64 * 0.01, 4.0);
        }
        assert!((d.v_safe() - 4.0).abs() < 1e-12);
        assert!((d.tau() - 0.25).abs() < 1e-12);
        for i in 200..400 {
            d.update(i as f64 * 0.01, 0.3);
        }
        assert_eq!(d.v_safe(), 1.0);
        assert_eq!(d.tau(), 1.0);
        d.reset();
        assert_eq!(d.mean(), None);
    }
}
