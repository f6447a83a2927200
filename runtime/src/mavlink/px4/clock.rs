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
//! followed because the minimum is taken over a sliding window (two buckets).
//!
//! Offset *and rate*: under PX4 SITL lockstep the autopilot's clock is simulation time, running
//! at the real-time factor (0.5-1.5 is common), not at the wall clock's rate; a constant offset
//! would then drift by `(1 - RTF)` s per second and mark fresh state stale within a second. The
//! map is `t_local = rate * t_remote + offset`: each bucket keeps its lowest-latency point (the
//! smallest `t_rx - rate * t_remote`), and when a bucket closes the rate is the slope between
//! the lowest points of the last two buckets when they lie at least half a bucket apart
//! (clamped to [`MIN_RATE`, `MAX_RATE`]). The buckets start short (0.25 s, doubling up to half
//! the window) so the rate is known within about a second. A rate within [`RATE_SNAP`] of 1 is
//! taken as 1 (a real autopilot, or lockstep near real time): then, as before, the window's
//! minimum follows the drift.
//!
//! An autopilot reboot (its clock jumping back by more than [`RESET_JUMP`]) resets the map.
//! All methods are allocation-free and total: a non-finite sample is ignored.

/// s, the sliding window of the minimum (two buckets of half of it, once grown).
pub const WINDOW: f64 = 10.0;
/// s, a backward jump of the remote clock this large means the autopilot restarted.
pub const RESET_JUMP: f64 = 1.0;
/// s, the first bucket's length (each next one twice as long, up to `WINDOW / 2`).
pub const FIRST_BUCKET: f64 = 0.25;
/// The smallest rate estimate accepted (our seconds per autopilot second).
pub const MIN_RATE: f64 = 0.2;
/// The largest rate estimate accepted (our seconds per autopilot second).
pub const MAX_RATE: f64 = 5.0;
/// A rate within this of 1 is taken as 1. Measured: `sitl` on a loaded machine tilted the
/// slope by about 1.4 %, which marked fresh state stale within seconds; a lockstep factor
/// within 3 % of 1 is followed by the window's minimum only (a lag of up to 3 % of the window).
pub const RATE_SNAP: f64 = 0.03;

/// The lowest-latency sample of a bucket.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    remote: f64,
    rx: f64,
}

/// Maps autopilot time (s since its boot) into our monotonic clock (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMap {
    current: Option<Point>,
    previous: Option<Point>,
    bucket_start: f64,
    bucket_len: f64,
    rate: f64,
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
    /// A map that has seen nothing.
    pub const fn new() -> ClockMap {
        ClockMap {
            current: None,
            previous: None,
            bucket_start: f64::NEG_INFINITY,
            bucket_len: FIRST_BUCKET,
            rate: 1.0,
            last_remote: f64::NEG_INFINITY,
            samples: 0,
            resets: 0,
        }
    }

    fn residual(&self, p: Option<Point>) -> f64 {
        p.map_or(f64::INFINITY, |p| p.rx - self.rate * p.remote)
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
        if self.bucket_start == f64::NEG_INFINITY {
            self.bucket_start = t_rx;
        } else if t_rx - self.bucket_start >= self.bucket_len {
            // The slope between two lowest points, if they lie far enough apart that latency
            // jitter cannot tilt it (half the closing bucket's length).
            if let (Some(a), Some(b)) = (self.previous, self.current)
                && b.rx - a.rx >= 0.5 * self.bucket_len
                && b.remote - a.remote > 1e-3
            {
                let r = ((b.rx - a.rx) / (b.remote - a.remote)).clamp(MIN_RATE, MAX_RATE);
                // Within RATE_SNAP of 1 it is 1: a real autopilot (ppm), whose drift the window's
                // minimum follows as before; latency stalls of a loaded machine cannot tilt it.
                self.rate = if (r - 1.0).abs() <= RATE_SNAP { 1.0 } else { r };
            }
            self.previous = self.current;
            self.current = None;
            self.bucket_start = t_rx;
            self.bucket_len = (2.0 * self.bucket_len).min(0.5 * WINDOW);
        }
        let p = Point { remote: t_remote, rx: t_rx };
        if t_rx - self.rate * t_remote < self.residual(self.current) {
            self.current = Some(p);
        }
        self.last_remote = self.last_remote.max(t_remote);
        self.samples += 1;
        self.to_local(t_remote).min(t_rx)
    }

    /// `offset` such that `t_local = rate * t_remote + offset`; `None` before the first sample.
    pub fn offset(&self) -> Option<f64> {
        let o = self.residual(self.current).min(self.residual(self.previous));
        o.is_finite().then_some(o)
    }

    /// Our seconds per autopilot second (1 until two buckets have closed).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// An autopilot time in our clock (NaN before the first sample).
    pub fn to_local(&self, t_remote: f64) -> f64 {
        self.offset().map_or(f64::NAN, |o| self.rate * t_remote + o)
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
        // Within RATE_SNAP of 1: the rate stays 1 and the window's minimum follows the drift.
        assert_eq!(c.rate(), 1.0);
        let true_offset = 60.0 * 200e-6 + 0.0005;
        assert!((c.offset().unwrap() - true_offset).abs() < WINDOW * 200e-6 + 1e-6);
    }

    /// PX4 SITL in lockstep: its clock runs at the real-time factor. Latency 1..5 ms of jitter
    /// (1 ms minimum). After the first second the mapped sample time is within 5 ms of the truth
    /// for a minute (a constant offset would be off by (1 - RTF) s per second).
    #[test]
    fn the_map_follows_a_real_time_factor_of_half_and_one_and_a_half() {
        for rtf in [0.5, 1.5] {
            let mut c = ClockMap::new();
            let mut worst: f64 = 0.0;
            for k in 0..6000 {
                let t_true = 3.0 + 0.01 * k as f64; // our clock at the sample
                let t_remote = 40.0 + rtf * (t_true - 3.0);
                let latency = 0.001 + 0.004 * ((k * 7 % 5) as f64 / 4.0);
                let t_local = c.observe(t_remote, t_true + latency);
                if t_true > 4.0 {
                    worst = worst.max((t_local - (t_true + 0.001)).abs());
                }
            }
            eprintln!("RTF {rtf}: rate {:.6}, worst clock error {:.2} ms", c.rate(), worst * 1e3);
            assert!((c.rate() - 1.0 / rtf).abs() < 1e-3, "rate {}", c.rate());
            assert!(worst < 0.005, "RTF {rtf}: clock error up to {worst} s");
        }
    }

    /// A loaded machine: latency 1 ms at best, most samples 2..12 ms late, one in seven 40 ms,
    /// and stalls of 0.4 s every 1.7 s in which every sample is 30 ms later, the autopilot's
    /// clock at our rate: the rate stays 1 and the mapped time within 45 ms of the truth after
    /// the first second (a state goes stale at 100 ms).
    #[test]
    fn latency_stalls_do_not_tilt_a_real_autopilots_clock() {
        let mut c = ClockMap::new();
        let mut worst: f64 = 0.0;
        for k in 0..3000u64 {
            let t_true = 0.02 * k as f64;
            let stall = if t_true % 1.7 < 0.4 { 0.030 } else { 0.0 };
            let latency = stall
                + match k % 7 {
                    0 => 0.040,
                    3 => 0.001,
                    j => 0.002 + 0.002 * ((k * 13 + j) % 6) as f64,
                };
            let t_local = c.observe(5.0 + t_true, t_true + latency);
            if t_true > 1.0 {
                worst = worst.max((t_local - (t_true + 0.001)).abs());
            }
        }
        eprintln!("stalls: rate {:.5}, worst clock error {:.2} ms", c.rate(), worst * 1e3);
        assert_eq!(c.rate(), 1.0);
        assert!(worst < 0.045, "clock error up to {worst} s");
    }
}
