//! Time alignment between the autopilot's boot clock and ours.
//!
//! Method: receive stamps, aligned by a sliding minimum of `t_rx - t_remote` (no TIMESYNC
//! round trips). Every timestamped message (`time_boot_ms`, `time_usec`) gives one sample of
//! `t_rx - t_remote = offset + latency`, where `latency >= 0` is the link and scheduling delay.
//! The smallest such sample over the last [`WINDOW`] seconds is the offset plus the *minimum*
//! latency, so `t_remote + offset` maps the autopilot's sample time into our monotonic clock
//! without the jitter of individual receive stamps (UDP bursts, serial batching) and never later
//! than the message's own arrival. Why not TIMESYNC: it needs a request/response exchange on the
//! same link, its estimate carries half the round-trip asymmetry, and a one-way or lossy link
//! leaves it unconverged; the minimum of one-way samples converges from the first message, needs
//! nothing from the autopilot and its bias (the minimum link latency, well under a millisecond
//! on UDP and about 2 ms for an ODOMETRY frame at 921600 baud) is constant. Clock drift (ppm) is
//! followed because the minimum is taken over a sliding window (two half-window buckets).
//!
//! An autopilot reboot (its clock jumping back by more than [`RESET_JUMP`]) resets the map.
//! All methods are allocation-free and total: a non-finite sample is ignored.

/// s, the sliding window of the minimum.
pub const WINDOW: f64 = 10.0;
/// s, a backward jump of the remote clock this large means the autopilot restarted.
pub const RESET_JUMP: f64 = 1.0;

/// Maps autopilot time (s since its boot) into our monotonic clock (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMap {
    /// Minimum of `t_rx - t_remote` in the current half-window bucket.
    current: f64,
    /// The same over the previous bucket.
    previous: f64,
    bucket_start: f64,
    last_remote: f64,
    samples: u64,
    resets: u64,
}

impl Default for ClockMap {
    fn default() -> Self {
        ClockMap::new()
    }
}

impl ClockMap {
    pub const fn new() -> ClockMap {
        ClockMap {
            current: f64::INFINITY,
            previous: f64::INFINITY,
            bucket_start: f64::NEG_INFINITY,
            last_remote: f64::NEG_INFINITY,
            samples: 0,
            resets: 0,
        }
    }

    /// Takes one message stamped `t_remote` by the autopilot and received at `t_rx`; returns the
    /// message's sample time in our clock.
    pub fn observe(&mut self, t_remote: f64, t_rx: f64) -> f64 {
        if !t_remote.is_finite() || !t_rx.is_finite() {
            return t_rx;
        }
        if self.samples > 0 && t_remote < self.last_remote - RESET_JUMP {
            let resets = self.resets + 1;
            *self = ClockMap::new();
            self.resets = resets;
        }
        if t_rx - self.bucket_start >= 0.5 * WINDOW {
            self.previous = self.current;
            self.current = f64::INFINITY;
            self.bucket_start = t_rx;
        }
        self.current = self.current.min(t_rx - t_remote);
        self.last_remote = self.last_remote.max(t_remote);
        self.samples += 1;
        self.to_local(t_remote).min(t_rx)
    }

    /// `offset` such that `t_local = t_remote + offset`; `None` before the first sample.
    pub fn offset(&self) -> Option<f64> {
        let o = self.current.min(self.previous);
        o.is_finite().then_some(o)
    }

    /// An autopilot time in our clock (NaN before the first sample).
    pub fn to_local(&self, t_remote: f64) -> f64 {
        self.offset().map_or(f64::NAN, |o| t_remote + o)
    }

    /// Times the autopilot's clock was seen to restart.
    pub fn resets(&self) -> u64 {
        self.resets
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_latency_sample_sets_the_offset_and_jitter_does_not_move_it() {
        let mut c = ClockMap::new();
        assert!(c.offset().is_none());
        // Remote clock 100 s behind ours; latencies 1..5 ms, the smallest 1 ms.
        for k in 0..200 {
            let t_remote = 0.01 * k as f64;
            let latency = 0.001 + 0.004 * ((k * 7 % 5) as f64 / 4.0);
            let t_local = c.observe(t_remote, t_remote + 100.0 + latency);
            assert!(t_local <= t_remote + 100.0 + latency);
        }
        assert!((c.offset().unwrap() - 100.001).abs() < 1e-9);
        // A reboot (remote clock back to 0) resets the map instead of mapping into the past.
        let t = c.observe(0.0, 103.0);
        assert_eq!(c.resets(), 1);
        assert!((t - 103.0).abs() < 1e-12);
        assert!((c.offset().unwrap() - 103.0).abs() < 1e-12);
        assert_eq!(c.observe(f64::NAN, 104.0), 104.0);
    }

    #[test]
    fn the_window_follows_a_slow_drift() {
        let mut c = ClockMap::new();
        // 200 ppm drift over 60 s: the offset grows by 12 ms; the estimate follows within a window.
        for k in 0..6000 {
            let t_rx = 0.01 * k as f64;
            let t_remote = t_rx * (1.0 - 200e-6);
            c.observe(t_remote, t_rx + 0.0005);
        }
        let true_offset = 60.0 * 200e-6 + 0.0005;
        assert!((c.offset().unwrap() - true_offset).abs() < WINDOW * 200e-6 + 1e-6);
    }
}
