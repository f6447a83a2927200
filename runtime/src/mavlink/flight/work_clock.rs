//! The clock `fly`'s deadline monitor measures a tick's work with: the machine's monotonic
//! clock, or, in lockstep tests, one that advances by a step the test sets.
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The clock the deadline monitor measures a tick's work with (s, monotonic, any origin). The
/// default is the machine's monotonic clock; lockstep tests inject one that makes a step look
/// slow. Read a few times a tick: it must not allocate or block.
pub trait WorkClock: Send {
    /// s, now (monotonic, any origin).
    fn now(&mut self) -> f64;
}

/// [`WorkClock`] on `std::time::Instant`.
pub struct MonotonicClock(std::time::Instant);

impl Default for MonotonicClock {
    fn default() -> Self {
        MonotonicClock(std::time::Instant::now())
    }
}

impl WorkClock for MonotonicClock {
    fn now(&mut self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

/// [`WorkClock`] for lockstep runs: every reading advances it by the step (s, as `f64` bits) in
/// `step` (0: the work takes no time), which the caller may raise to make a tick look slow
/// (a solver overrun), with no wall clock involved.
pub struct SteppedClock {
    t: f64,
    step: Arc<AtomicU64>,
}

impl SteppedClock {
    /// From 0, advancing by the step `step` holds at each reading.
    pub fn new(step: Arc<AtomicU64>) -> SteppedClock {
        SteppedClock { t: 0.0, step }
    }
}

impl WorkClock for SteppedClock {
    fn now(&mut self) -> f64 {
        self.t += f64::from_bits(self.step.load(Ordering::Relaxed));
        self.t
    }
}
