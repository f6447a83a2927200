//! The timestamped preview buffer `B = {(t_i, v_i)}` of eq. (9): a fixed-capacity ring that is
//! allocated once and never again; when full, a push overwrites the oldest entry.
//!
//! Invariants: timestamps strictly increase from the oldest to the newest entry and every
//! stored value is finite (pushes that would break either are refused, returning an error).
//!
//! [`PreviewBuffer::interp`] linearly interpolates between the two entries around the query
//! time, so it is exact (to rounding) on a piecewise-linear signal whose breakpoints are sample
//! times. It never extrapolates; it says what it found instead:
//! - before the oldest entry: [`Lookup::BeforeStart`] (the buffer does not reach back that far);
//! - after the newest entry: [`Lookup::AfterEnd`] with the newest value (the caller decides
//!   whether holding it is allowed);
//! - between two entries farther apart than `max_gap`: [`Lookup::Gap`] (data is missing there).

/// What the buffer holds at a query time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lookup {
    /// The interpolated value.
    Value(f64),
    /// The buffer is empty.
    Empty,
    /// The query precedes the oldest entry.
    BeforeStart,
    /// The query follows the newest entry (whose value and time are given).
    /// After the newest sample: it is held.
    AfterEnd {
        /// s, the newest sample's time.
        t_newest: f64,
        /// m/s, its value.
        v_newest: f64,
    },
    /// The two entries around the query are more than `max_gap` apart.
    /// Inside a hole longer than the allowed gap.
    Gap {
        /// s, the sample before the hole.
        t_before: f64,
        /// s, the sample after it.
        t_after: f64,
    },
}

/// A push the buffer refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushError {
    /// Time or value is NaN or infinite.
    NonFinite,
    /// The time does not come after the newest entry.
    NotIncreasing,
}

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewBuffer {
    t: Box<[f64]>,
    v: Box<[f64]>,
    /// Physical index of the oldest entry.
    head: usize,
    len: usize,
}

impl PreviewBuffer {
    /// A buffer of `capacity` entries (at least 2).
    pub fn with_capacity(capacity: usize) -> PreviewBuffer {
        let cap = capacity.max(2);
        PreviewBuffer { t: vec![0.0; cap].into_boxed_slice(), v: vec![0.0; cap].into_boxed_slice(), head: 0, len: 0 }
    }

    /// A buffer for `duration` seconds at `sample_rate` Hz, with a 25 % (+16) margin for jitter.
    pub fn for_duration(duration: f64, sample_rate: f64) -> PreviewBuffer {
        let n = (1.25 * duration * sample_rate).ceil();
        PreviewBuffer::with_capacity(if n.is_finite() && n > 0.0 { n as usize + 16 } else { 16 })
    }

    /// The most samples it holds.
    pub fn capacity(&self) -> usize {
        self.t.len()
    }

    /// The samples it holds.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn phys(&self, i: usize) -> usize {
        (self.head + i) % self.t.len()
    }

    /// Entry `i` counted from the oldest (`i < len`).
    pub fn get(&self, i: usize) -> Option<(f64, f64)> {
        (i < self.len).then(|| {
            let p = self.phys(i);
            (self.t[p], self.v[p])
        })
    }

    /// The oldest sample `(t, v)`.
    pub fn oldest(&self) -> Option<(f64, f64)> {
        self.get(0)
    }

    /// The newest sample `(t, v)`.
    pub fn newest(&self) -> Option<(f64, f64)> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    /// Appends `(t, v)`; overwrites the oldest entry when full.
    pub fn push(&mut self, t: f64, v: f64) -> Result<(), PushError> {
        if !t.is_finite() || !v.is_finite() {
            return Err(PushError::NonFinite);
        }
        // Both finite here, so `<=` is the negation of `>`.
        if let Some((tn, _)) = self.newest()
            && t <= tn
        {
            return Err(PushError::NotIncreasing);
        }
        if self.len == self.t.len() {
            self.head = self.phys(1);
            self.len -= 1;
        }
        let p = self.phys(self.len);
        self.t[p] = t;
        self.v[p] = v;
        self.len += 1;
        Ok(())
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// The buffer at time `t`; see the module doc for the cases.
    pub fn interp(&self, t: f64, max_gap: f64) -> Lookup {
        let Some((t_new, v_new)) = self.newest() else { return Lookup::Empty };
        let t_old = self.get(0).map_or(t_new, |(t, _)| t);
        if t.is_nan() || t < t_old {
            return Lookup::BeforeStart;
        }
        if t >= t_new {
            return if t == t_new {
                Lookup::Value(v_new)
            } else {
                Lookup::AfterEnd { t_newest: t_new, v_newest: v_new }
            };
        }
        // First logical index whose time exceeds t: 1..len-1 here.
        let (mut lo, mut hi) = (0usize, self.len - 1);
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if self.t[self.phys(mid)] <= t { lo = mid } else { hi = mid }
        }
        let (p0, p1) = (self.phys(lo), self.phys(hi));
        let (t0, t1) = (self.t[p0], self.t[p1]);
        if t == t0 {
            return Lookup::Value(self.v[p0]);
        }
        if t1 - t0 > max_gap {
            return Lookup::Gap { t_before: t0, t_after: t1 };
        }
        let (v0, v1) = (self.v[p0], self.v[p1]);
        Lookup::Value(v0 + (v1 - v0) * ((t - t0) / (t1 - t0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_exact_on_a_piecewise_linear_signal() {
        // Breakpoints at sample times, irregular spacing.
        let knots = [(0.0, 1.0), (0.013, 2.5), (0.02, -1.0), (0.05, 0.0), (0.051, 4.0), (0.08, 4.0)];
        let mut b = PreviewBuffer::with_capacity(16);
        for &(t, v) in &knots {
            b.push(t, v).unwrap();
        }
        let f = |t: f64| {
            let i = knots.windows(2).position(|w| t >= w[0].0 && t <= w[1].0).unwrap();
            let ((t0, v0), (t1, v1)) = (knots[i], knots[i + 1]);
            v0 + (v1 - v0) * (t - t0) / (t1 - t0)
        };
        for k in 0..=800 {
            let t = k as f64 * 1e-4;
            let Lookup::Value(v) = b.interp(t, 1.0) else { panic!("t = {t}: {:?}", b.interp(t, 1.0)) };
            assert!((v - f(t)).abs() < 1e-12, "t = {t}: {v} vs {}", f(t));
        }
        for &(t, v) in &knots {
            assert_eq!(b.interp(t, 1.0), Lookup::Value(v));
        }
    }

    #[test]
    fn never_extrapolates() {
        let mut b = PreviewBuffer::with_capacity(4);
        assert_eq!(b.interp(0.0, 1.0), Lookup::Empty);
        b.push(1.0, 2.0).unwrap();
        assert_eq!(b.interp(1.0, 1.0), Lookup::Value(2.0));
        assert_eq!(b.interp(0.5, 1.0), Lookup::BeforeStart);
        assert_eq!(b.interp(f64::NAN, 1.0), Lookup::BeforeStart);
        assert_eq!(b.interp(1.5, 1.0), Lookup::AfterEnd { t_newest: 1.0, v_newest: 2.0 });
        b.push(3.0, 4.0).unwrap();
        assert_eq!(b.interp(2.0, 1.0), Lookup::Gap { t_before: 1.0, t_after: 3.0 });
        assert_eq!(b.interp(2.0, 2.0), Lookup::Value(3.0));
    }

    #[test]
    fn refuses_disorder_and_non_finite_and_wraps_without_growing() {
        let mut b = PreviewBuffer::with_capacity(3);
        b.push(0.0, 0.0).unwrap();
        assert_eq!(b.push(0.0, 1.0), Err(PushError::NotIncreasing));
        assert_eq!(b.push(-1.0, 1.0), Err(PushError::NotIncreasing));
        assert_eq!(b.push(1.0, f64::NAN), Err(PushError::NonFinite));
        assert_eq!(b.push(f64::INFINITY, 1.0), Err(PushError::NonFinite));
        for i in 1..10 {
            b.push(i as f64, i as f64 * 10.0).unwrap();
        }
        assert_eq!(b.len(), 3);
        assert_eq!(b.capacity(), 3);
        assert_eq!(b.oldest(), Some((7.0, 70.0)));
        assert_eq!(b.newest(), Some((9.0, 90.0)));
        assert_eq!(b.interp(7.5, 1.0), Lookup::Value(75.0));
        assert_eq!(b.interp(6.9, 1.0), Lookup::BeforeStart);
        b.clear();
        assert!(b.is_empty());
    }

    #[test]
    fn capacity_covers_the_duration_with_margin() {
        let b = PreviewBuffer::for_duration(120.0, 100.0);
        assert_eq!(b.capacity(), 15016);
    }
}
