//! The fallback policy of the controller: when a step fails, fly the last good solution shifted
//! to the current time, for a bounded number of steps; past that, or with no solution to shift,
//! hand the vehicle over to the autopilot.
//!
//! The plan is the input trajectory `u_0..u_{N-1}` of the last successful step; `age` steps
//! later its input for now is `u_age`. A good step replaces the plan and clears the count.
use mpc_generated::{N, NU};

/// Consecutive failed steps flown on the shifted plan by default before handing over
/// (1/3 s at 30 Hz).
pub const DEFAULT_MAX_FALLBACK_STEPS: usize = 10;

/// What to command on a failed step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fallback {
    /// The last good plan's input for now.
    Shifted([f64; NU]),
    /// No usable plan (none yet, or `max_steps` failures in a row): the autopilot must take over.
    HandOver,
}

/// The last good plan and the failures since.
#[derive(Debug, Clone)]
pub struct FallbackPlan {
    plan: [[f64; NU]; N],
    have_plan: bool,
    /// Steps since the plan was made (0 on the step that made it).
    age: usize,
    /// Failed steps in a row.
    consecutive_failures: usize,
    max_steps: usize,
}

impl FallbackPlan {
    /// No plan yet; at most `max_steps` (capped at `N - 1`) failed steps flown on one.
    pub fn new(max_steps: usize) -> FallbackPlan {
        FallbackPlan {
            plan: [[0.0; NU]; N],
            have_plan: false,
            age: 0,
            consecutive_failures: 0,
            max_steps: max_steps.min(N - 1),
        }
    }

    /// The bound on consecutive fallback steps (at most `N - 1`: the plan's length).
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Changes the bound (capped at `N - 1`).
    pub fn set_max_steps(&mut self, max_steps: usize) {
        self.max_steps = max_steps.min(N - 1);
    }

    /// A good step: its inputs become the plan.
    pub fn succeeded(&mut self, inputs: &[[f64; NU]; N]) {
        self.plan = *inputs;
        self.have_plan = true;
        self.age = 0;
        self.consecutive_failures = 0;
    }

    /// A failed step: what to fly instead.
    pub fn failed(&mut self) -> Fallback {
        self.consecutive_failures += 1;
        self.age += 1;
        if !self.have_plan || self.consecutive_failures > self.max_steps {
            return Fallback::HandOver;
        }
        self.plan.get(self.age).map_or(Fallback::HandOver, |u| Fallback::Shifted(*u))
    }

    /// Failed steps in a row (0 after a good one).
    pub fn consecutive_failures(&self) -> usize {
        self.consecutive_failures
    }

    /// Forgets the plan (after a reset the old trajectory means nothing).
    pub fn clear(&mut self) {
        self.have_plan = false;
        self.age = 0;
    }
}
