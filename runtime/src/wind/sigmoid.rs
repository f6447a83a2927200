//! Sigmoid down-weighting around `V_th` (paper Section III, third stage): readings below about
//! 1 m/s are unreliable (quantization and noise through the square root), so they are smoothly
//! pushed toward zero instead of being cut off: `y = v * s(v)`, `s(v) = 1 / (1 + exp(-(v - V_th) / w))`
//! with the width `w` from the model file. At `V_th` the output is half the input; far above it
//! the input passes unchanged. Negative readings (flow from behind) are weighted toward zero as
//! well. Stateless.

/// See the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmoidWeight {
    /// m/s, the centre V_th.
    pub v_threshold: f64,
    /// m/s, the width of the transition.
    pub width: f64,
}

impl SigmoidWeight {
    /// The weight around `v_threshold` of `width`.
    pub fn new(v_threshold: f64, width: f64) -> SigmoidWeight {
        SigmoidWeight { v_threshold, width }
    }

    /// The weight `s(v)` in [0, 1].
    pub fn weight(&self, v: f64) -> f64 {
        // exp overflows to +inf far below the threshold, and 1/(1+inf) = 0: no NaN.
        1.0 / (1.0 + (-(v - self.v_threshold) / self.width).exp())
    }

    /// The down-weighted value `v * s(v)`.
    pub fn apply(&self, v: f64) -> f64 {
        v * self.weight(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_at_the_threshold_and_pass_through_far_above() {
        let s = SigmoidWeight::new(1.0, 0.2);
        assert_eq!(s.apply(1.0), 0.5);
        assert_eq!(s.weight(1.0), 0.5);
        assert!((s.apply(4.0) - 4.0).abs() < 1e-5);
        // One width above: 1/(1+e^-1).
        assert!((s.weight(1.2) - 1.0 / (1.0 + (-1.0f64).exp())).abs() < 1e-15);
        // Symmetry of the weight about the threshold.
        assert!((s.weight(0.7) + s.weight(1.3) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn far_below_is_zero_not_nan() {
        let s = SigmoidWeight::new(1.0, 0.01);
        assert_eq!(s.weight(-1e6), 0.0);
        assert_eq!(s.apply(-50.0), 0.0);
        assert!(s.apply(0.0) == 0.0);
    }
}
