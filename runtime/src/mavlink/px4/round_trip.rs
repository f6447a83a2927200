//! The link's round trip, from MAVLink `TIMESYNC`: what the state's timestamps cannot show.
//!
//! The clock map ([`crate::mavlink::px4::clock`]) aligns the autopilot's stamps by the *minimum* one-way
//! latency, so a state that always arrives late looks fresh: a constant telemetry delay is
//! invisible to `state_timeout`. In the simulator the MPC flies two control periods of state
//! delay at no cost and is lost at three (`windmpc sim faults --fault state-delay:delay=0.1`);
//! a slow radio link can add that much. So `fly` measures the round trip itself: once a second
//! (four a second at first) it sends `TIMESYNC { tc1: 0, ts1: our time in ns }`, and PX4's
//! `MavlinkTimesync` answers `tc1 = its time, ts1 mirrored`, addressed to us
//! (`mavlink_timesync.cpp`); the round trip is the answer's arrival less `ts1`. The loop's extra delay is about that round trip (the state
//! comes down, the setpoint goes up).
//!
//! [`RoundTrip::typical`] is the median of the last [`SAMPLES`] answers (a one-off spike of a
//! busy link does not count, a slow link does). Answers to requests that are not ours (another
//! client's `ts1`, or another system's or component's target) are ignored. Allocation-free.

/// Answers kept in the inbox between two ticks.
pub const REPLY_RING: usize = 4;
/// Round trips the median is taken over.
pub const SAMPLES: usize = 5;
/// Requests remembered (an answer to an older one is ignored).
const SENT: usize = 4;
/// s, an answer later than this is not a round trip (a stale or foreign one).
const MAX_ROUND_TRIP: f64 = 5.0;

/// One `TIMESYNC` answer (`tc1 != 0`) as the inbox saw it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Reply {
    /// The mirrored request stamp (ns of the requester's clock).
    pub ts1: i64,
    /// Whom it answers (0 when the frame had no MAVLink 2 extension).
    pub target: (u8, u8),
    /// Arrival, ns of our clock.
    pub rx_ns: i64,
}

impl Reply {
    /// An answer (`tc1 != 0`, `ts1`, addressed to `target`) received at `t_rx` s (`None` for a
    /// receive time that is not finite).
    pub fn received(ts1: i64, target: (u8, u8), t_rx: f64) -> Option<Reply> {
        t_rx.is_finite().then(|| Reply { ts1, target, rx_ns: ns(t_rx) })
    }
}

/// The inbox's ring of answers.
pub type Replies = crate::mavlink::px4::inbox::Ring<Reply, REPLY_RING>;

/// `fly`'s side: its requests and the round trips they measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundTrip {
    own: (u8, u8),
    sent: [i64; SENT],
    n_sent: usize,
    samples: [f64; SAMPLES],
    n_samples: usize,
    next_request: f64,
    seen: u64,
}

impl RoundTrip {
    /// For requests sent as system/component `own`.
    pub fn new(own: (u8, u8)) -> RoundTrip {
        RoundTrip {
            own,
            sent: [i64::MIN; SENT],
            n_sent: 0,
            samples: [0.0; SAMPLES],
            n_samples: 0,
            next_request: f64::NEG_INFINITY,
            seen: 0,
        }
    }

    /// The request to send at `now` (s): four a second until [`SAMPLES`] answers came back (so
    /// the median is known before `fly` asks for OFFBOARD), then one; its `ts1`, remembered.
    pub fn request(&mut self, now: f64) -> Option<i64> {
        if !(now.is_finite() && now >= self.next_request) {
            return None;
        }
        self.next_request = now + if self.n_samples < SAMPLES { 0.25 } else { 1.0 };
        let ts1 = ns(now);
        self.sent[self.n_sent % SENT] = ts1;
        self.n_sent += 1;
        Some(ts1)
    }

    /// Takes the inbox's answers since the last call.
    pub fn read(&mut self, replies: &Replies) {
        let mut new = [Reply::default(); REPLY_RING];
        let (n, total) = replies.since(self.seen, &mut new);
        self.seen = total;
        for r in &new[..n] {
            let ours = self.sent.contains(&r.ts1) && (r.target == (0, 0) || r.target == self.own);
            let rtt = (r.rx_ns - r.ts1) as f64 * 1e-9;
            if ours && (0.0..MAX_ROUND_TRIP).contains(&rtt) {
                self.samples[self.n_samples % SAMPLES] = rtt;
                self.n_samples += 1;
            }
        }
    }

    /// s, the median of the last [`SAMPLES`] round trips (`None` before the first answer: an
    /// autopilot that does not answer `TIMESYNC` leaves it unknown).
    pub fn typical(&self) -> Option<f64> {
        let n = self.n_samples.min(SAMPLES);
        if n == 0 {
            return None;
        }
        let mut v = self.samples;
        let v = &mut v[..n];
        v.sort_unstable_by(f64::total_cmp);
        Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
    }

    /// Round trips measured so far.
    pub fn count(&self) -> usize {
        self.n_samples
    }
}

/// ns of a time in s (saturating).
fn ns(t: f64) -> i64 {
    (t * 1e9).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inbox's side: an answer received at `t_rx`.
    fn answer(inbox: &mut Replies, ts1: i64, target: (u8, u8), t_rx: f64) {
        if let Some(r) = Reply::received(ts1, target, t_rx) {
            inbox.push(r);
        }
    }

    #[test]
    fn the_median_of_our_answers_is_the_round_trip() {
        let mut inbox = Replies::default();
        let mut rt = RoundTrip::new((1, 191));
        assert_eq!(rt.typical(), None);
        let mut t = 10.0;
        for rtt in [0.08, 0.09, 0.5, 0.085, 0.07] {
            let ts1 = rt.request(t).unwrap();
            assert_eq!(rt.request(t + 0.2), None, "four a second at first");
            answer(&mut inbox, ts1, (1, 191), t + rtt);
            rt.read(&inbox);
            t += 0.25;
        }
        assert_eq!(rt.count(), 5);
        assert!(rt.request(t).is_some());
        assert_eq!(rt.request(t + 0.5), None, "then once a second");
        // One 0.5 s spike among 70-90 ms: the median.
        assert!((rt.typical().unwrap() - 0.085).abs() < 1e-9, "{:?}", rt.typical());
    }

    #[test]
    fn answers_that_are_not_ours_are_ignored() {
        let mut inbox = Replies::default();
        let mut rt = RoundTrip::new((1, 191));
        let ts1 = rt.request(3.0).unwrap();
        answer(&mut inbox, ts1 + 1, (1, 191), 3.05); // another client's stamp
        answer(&mut inbox, ts1, (1, 190), 3.05); // addressed to another component
        answer(&mut inbox, ts1, (2, 191), 3.05); // ... another system
        answer(&mut inbox, ts1, (1, 191), 2.9); // before it was sent
        rt.read(&inbox);
        assert_eq!(rt.count(), 0);
        answer(&mut inbox, ts1, (0, 0), 3.04); // MAVLink 1: no target
        rt.read(&inbox);
        assert!((rt.typical().unwrap() - 0.04).abs() < 1e-9);
        // An answer to a request four requests back is forgotten.
        for k in 1..=4 {
            rt.request(3.0 + k as f64).unwrap();
        }
        answer(&mut inbox, ts1, (1, 191), 8.0);
        rt.read(&inbox);
        assert_eq!(rt.count(), 1);
        answer(&mut inbox, 0, (1, 191), f64::NAN);
        rt.read(&inbox);
        assert_eq!(rt.count(), 1);
    }

    #[test]
    fn more_answers_between_two_reads_than_the_ring_keeps_only_the_newest() {
        let mut inbox = Replies::default();
        let mut rt = RoundTrip::new((1, 191));
        let ts1 = rt.request(1.0).unwrap();
        for k in 0..10 {
            answer(&mut inbox, ts1, (1, 191), 1.0 + 0.01 * k as f64);
        }
        rt.read(&inbox);
        assert_eq!(rt.count(), REPLY_RING);
    }
}
