//! Rolling maximum over `T_RM` (paper Section III, second stage): rejects the brief dips caused
//! by off-axis turbulence.
//!
//! The window holds the samples with `t_now - t_i < T_RM` (a 1 ns tolerance keeps the edge
//! from depending on rounding: at 100 Hz and `T_RM = 0.1 s` exactly 10 samples); `T_RM = 0` is
//! the identity. A monotonic deque gives O(1) amortized updates; its storage is allocated once,
//! for twice the nominal number of samples in the window. If samples arrive faster than that, the
//! oldest candidate is dropped and the window is shorter than `T_RM` (documented, never a panic).
//! A sample that is not pushed leaves the window as it is (the output holds).

/// Tolerance on the window edge (s).
const EDGE_TOLERANCE: f64 = 1e-9;

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct RollingMax {
    window: f64,
    t: Box<[f64]>,
    v: Box<[f64]>,
    /// Index of the front (the current maximum).
    head: usize,
    len: usize,
}

impl RollingMax {
    /// A window of `window` seconds for samples at about `sample_rate` Hz.
    pub fn new(window: f64, sample_rate: f64) -> RollingMax {
        let cap = (2.0 * window * sample_rate).ceil().max(0.0) as usize + 4;
        RollingMax {
            window,
            t: vec![0.0; cap].into_boxed_slice(),
            v: vec![0.0; cap].into_boxed_slice(),
            head: 0,
            len: 0,
        }
    }

    fn idx(&self, i: usize) -> usize {
        (self.head + i) % self.t.len()
    }

    /// Pushes `x` at time `t` (non-decreasing) and returns the maximum over the window.
    pub fn update(&mut self, t: f64, x: f64) -> f64 {
        // Drop the candidates the new sample dominates.
        while self.len > 0 && self.v[self.idx(self.len - 1)] <= x {
            self.len -= 1;
        }
        if self.len == self.t.len() {
            self.head = self.idx(1);
            self.len -= 1;
        }
        let back = self.idx(self.len);
        self.t[back] = t;
        self.v[back] = x;
        self.len += 1;
        // Drop what left the window, never the newest sample.
        while self.len > 1 && t - self.t[self.head] >= self.window - EDGE_TOLERANCE {
            self.head = self.idx(1);
            self.len -= 1;
        }
        self.v[self.head]
    }

    /// The current maximum, if any sample is in the window.
    pub fn value(&self) -> Option<f64> {
        (self.len > 0).then(|| self.v[self.head])
    }

    /// Forgets every sample.
    pub fn reset(&mut self) {
        self.head = 0;
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_sequence_with_a_three_sample_window() {
        // 10 Hz, 0.3 s window: the max of the last 3 samples.
        let mut r = RollingMax::new(0.3, 10.0);
        let x = [1.0, 3.0, 2.0, 5.0, 4.0, 1.0, 1.0, 1.0, 0.0, 2.0];
        let expected = [1.0, 3.0, 3.0, 5.0, 5.0, 5.0, 4.0, 1.0, 1.0, 2.0];
        for (i, (&xi, &ei)) in x.iter().zip(&expected).enumerate() {
            assert_eq!(r.update(i as f64 * 0.1, xi), ei, "sample {i}");
        }
    }

    #[test]
    fn paper_window_holds_ten_samples_at_100_hz() {
        let mut r = RollingMax::new(0.1, 100.0);
        assert_eq!(r.update(0.0, 7.0), 7.0);
        for i in 1..10 {
            assert_eq!(r.update(i as f64 * 0.01, 0.0), 7.0, "sample {i}");
        }
        assert_eq!(r.update(0.1, 0.0), 0.0);
    }

    #[test]
    fn matches_brute_force_on_a_pseudo_random_sequence() {
        let mut r = RollingMax::new(0.25, 100.0);
        let mut s = 12345u64;
        let mut hist = Vec::new();
        for i in 0..2000usize {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let x = ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5;
            hist.push(x);
            let got = r.update(i as f64 * 0.01, x);
            let lo = i.saturating_sub(24);
            let want = hist[lo..=i].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(got, want, "sample {i}");
        }
    }

    #[test]
    fn zero_window_is_the_identity_and_reset_empties() {
        let mut r = RollingMax::new(0.0, 100.0);
        for (i, x) in [3.0, 1.0, 2.0, -1.0].into_iter().enumerate() {
            assert_eq!(r.update(i as f64 * 0.01, x), x);
        }
        r.reset();
        assert_eq!(r.value(), None);
    }

    #[test]
    fn faster_than_nominal_shrinks_the_window_without_panicking() {
        let mut r = RollingMax::new(0.1, 100.0); // capacity 24
        let mut last = 0.0;
        for i in 0..1000 {
            // 10 kHz, strictly decreasing: every sample stays a candidate.
            last = r.update(i as f64 * 1e-4, -(i as f64));
        }
        assert!(last <= -(999.0 - 24.0));
    }
}
