//! Moving average over `T_MA` of the filtered wind speed (paper eq. 8): the mean wind that
//! carries the frozen turbulence from the probe to the drone.
//!
//! Time-windowed like [`RollingMax`](super::rolling_max::RollingMax): the samples with
//! `t_now - t_i < T_MA` (1 ns tolerance). A running sum gives O(1) updates; it is recomputed
//! exactly once per buffer length of updates so rounding does not accumulate over a long flight.
//! Storage (`1.5 * T_MA * rate + 16` samples) is allocated once; samples beyond it drop the
//! oldest, shortening the window. A sample that is not pushed leaves the mean as it is.

const EDGE_TOLERANCE: f64 = 1e-9;

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingAverage {
    window: f64,
    t: Box<[f64]>,
    v: Box<[f64]>,
    head: usize,
    len: usize,
    sum: f64,
    since_recompute: usize,
}

impl MovingAverage {
    /// A moving average over `window` s at `sample_rate` Hz.
    pub fn new(window: f64, sample_rate: f64) -> MovingAverage {
        let cap = (1.5 * window * sample_rate).ceil().max(0.0) as usize + 16;
        MovingAverage {
            window,
            t: vec![0.0; cap].into_boxed_slice(),
            v: vec![0.0; cap].into_boxed_slice(),
            head: 0,
            len: 0,
            sum: 0.0,
            since_recompute: 0,
        }
    }

    fn idx(&self, i: usize) -> usize {
        (self.head + i) % self.t.len()
    }

    fn pop_front(&mut self) {
        self.sum -= self.v[self.head];
        self.head = self.idx(1);
        self.len -= 1;
    }

    /// Pushes `x` at time `t` (non-decreasing) and returns the mean over the window.
    pub fn update(&mut self, t: f64, x: f64) -> f64 {
        if self.len == self.t.len() {
            self.pop_front();
        }
        let back = self.idx(self.len);
        self.t[back] = t;
        self.v[back] = x;
        self.len += 1;
        self.sum += x;
        while self.len > 1 && t - self.t[self.head] >= self.window - EDGE_TOLERANCE {
            self.pop_front();
        }
        self.since_recompute += 1;
        if self.since_recompute >= self.t.len() {
            self.since_recompute = 0;
            self.sum = (0..self.len).map(|i| self.v[self.idx(i)]).sum();
        }
        self.sum / self.len as f64
    }

    /// The mean over the window, `None` before the first sample.
    pub fn mean(&self) -> Option<f64> {
        (self.len > 0).then(|| self.sum / self.len as f64)
    }

    /// Number of samples in the window.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every sample.
    pub fn reset(&mut self) {
        self.head = 0;
        self.len = 0;
        self.sum = 0.0;
        self.since_recompute = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_of_the_last_window() {
        let mut m = MovingAverage::new(0.05, 100.0); // 5 samples
        assert_eq!(m.mean(), None);
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let want = [1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0];
        for (i, (&x, &w)) in xs.iter().zip(&want).enumerate() {
            assert!((m.update(i as f64 * 0.01, x) - w).abs() < 1e-12, "sample {i}");
        }
        assert_eq!(m.len(), 5);
        m.reset();
        assert!(m.is_empty());
    }

    #[test]
    fn full_periods_of_a_sinusoid_average_to_the_offset() {
        let mut m = MovingAverage::new(10.0, 100.0);
        let mut mean = 0.0;
        for i in 0..5000 {
            let t = i as f64 * 0.01;
            mean = m.update(t, 4.0 + (2.0 * std::f64::consts::PI * 0.7 * t).sin());
        }
        assert_eq!(m.len(), 1000);
        assert!((mean - 4.0).abs() < 1e-12, "{mean}");
    }

    #[test]
    fn long_runs_do_not_accumulate_rounding() {
        let mut m = MovingAverage::new(0.1, 100.0);
        for i in 0..200_000 {
            m.update(i as f64 * 0.01, if i % 2 == 0 { 1e6 } else { 1e-3 });
        }
        for i in 200_000..200_010 {
            m.update(i as f64 * 0.01, 1.0);
        }
        assert!((m.mean().unwrap() - 1.0).abs() < 1e-9, "{:?}", m.mean());
    }
}
