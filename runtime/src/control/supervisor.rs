//! The per-tick rules around the controller that `fly` and the simulator's closed loop both fly
//! by: one implementation, no clock, no lock, no link. The caller measures time and knows the
//! offboard phase; the supervisor decides what the MPC steps on and when it must hand over.
//!
//! # What this module owns
//!
//! | rule | where |
//! | --- | --- |
//! | the reference: it follows the vehicle (plus `reference_offset`) until the caller says it holds, then holds | [`Supervisor::state`], [`Supervisor::anchor`] |
//! | an estimator reset while holding: the reference moves by the jump, the disturbance estimate re-anchors, a split step prepares again | [`Supervisor::state`], [`estimator_jump`] |
//! | the heading: unwrapped to within pi of the reference; turned into the wind while holding, on good steps (`heading_into_wind`) | [`Supervisor::state`], [`Supervisor::solve`] |
//! | a stale state: the step runs on a NaN state while the vehicle flies on our account (the controller's fallback: the shifted previous solution, then hand-over) | [`Supervisor::state`] |
//! | the QP's time budget: the iterations the time left allows, a cut when not one fits, the cost of one iteration learnt | [`qp_budget`], [`Supervisor::solve`], [`Supervisor::learn`] |
//! | deadline misses in a row, and the link too slow for the loop: hand-over | [`Supervisor::record_deadline`], [`Supervisor::hand_over`] |
//!
//! # One tick
//!
//! ```text
//! state(ctl, sample, mode, rti)  -> the state to step on (None: nothing to step)
//! solve(ctl, &x, fresh, left, ..) -> the controller's output, its QP budget, cut or not
//! learn(solve_s, &step)           (a caller with a clock: the cost of one QP iteration)
//! record_deadline(missed)         (after the setpoint went out)
//! hand_over(have_input, rtt)      -> why the MPC must give the vehicle back, if it must
//! ```
//!
//! `fly` steps the RTI split ([`Rti::Split`]: the feedback on last period's preparation, the
//! preparation after the send) on its work clock; the closed loop steps it whole
//! ([`Rti::Whole`]) with no clock, an injected overrun being a step with no time left. Nothing
//! here allocates or panics.
use super::Controller;
use super::heading::{HeadingControl, HeadingSettings};
use mpc_generated::generated::TS;
use mpc_generated::{N, NX, Status};

pub use super::ControlOutput;

/// m, a position jump beyond what the velocity explains, between two fresh states, that is an
/// estimator reset.
pub const RESET_JUMP_M: f64 = 0.5;
/// s, states further apart than this are not compared (a gap, not a jump).
pub const RESET_WINDOW_S: f64 = 0.5;
/// The QP's iteration cap when the time left does not bound it (the solver's default).
pub const MAX_QP_ITERATIONS: usize = 200;

/// The estimator reset between two fresh states `last` and `now` (`(t, x)`: sample time, the
/// MPC's state), if there is one: the position jump beyond what `last`'s velocity explains,
/// when `counted` (the estimator's reset counter moved) or when it is longer than
/// [`RESET_JUMP_M`]. States more than [`RESET_WINDOW_S`] apart (or out of order) are not
/// compared.
pub fn estimator_jump(last: (f64, &[f64; NX]), now: (f64, &[f64; NX]), counted: bool) -> Option<[f64; 3]> {
    let dt = now.0 - last.0;
    if !(0.0..=RESET_WINDOW_S).contains(&dt) {
        return None;
    }
    let jump: [f64; 3] = std::array::from_fn(|i| now.1[i] - last.1[i] - last.1[3 + i] * dt);
    let size = (jump[0] * jump[0] + jump[1] * jump[1] + jump[2] * jump[2]).sqrt();
    (counted || size > RESET_JUMP_M).then_some(jump)
}

/// The time a feedback step may take: `None` (cut: no time for one QP iteration), or the
/// QP's iteration cap. `left` is the time left before the deadline, `iteration_s` the learnt
/// cost of one QP iteration (the step's fixed part counted as one more); 0 while unknown.
pub fn qp_budget(left: f64, iteration_s: f64) -> Option<usize> {
    if left.is_nan() || left <= 0.0 {
        return None;
    }
    if iteration_s.is_nan() || iteration_s <= 0.0 {
        return Some(MAX_QP_ITERATIONS);
    }
    let n = (left / iteration_s).floor() - 1.0;
    if n < 1.0 { None } else { Some((n.min(MAX_QP_ITERATIONS as f64)) as usize) }
}

/// The heading `psi` moved by whole turns to lie within pi of `reference`.
pub fn unwrap_heading(psi: f64, reference: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    psi - tau * ((psi - reference) / tau).round()
}

/// The rules' settings (`fly`'s `[control]` and `[telemetry]` fields of the same names; the
/// simulator flies the defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorSettings {
    /// m NED, added to the position where the reference starts to hold.
    pub reference_offset: [f64; 3],
    /// Turn the yaw reference into the mean wind while the reference holds
    /// ([`super::heading`]).
    pub heading_into_wind: bool,
    /// Fraction of the period allowed from the state to the setpoint.
    pub deadline: f64,
    /// Deadline misses in a row that hand over (0: never).
    pub max_deadline_misses: u32,
    /// s, a link whose typical round trip is longer hands over (0: off).
    pub max_round_trip: f64,
    /// s, an older state is stale (the state's source judges it; this is the limit it uses).
    pub state_timeout: f64,
    /// Failed steps in a row flown on the shifted previous solution before hand-over.
    pub max_fallback_steps: u32,
}

impl SupervisorSettings {
    /// Half the period for the feedback, five misses in a row, a 70 ms round trip, a state
    /// older than 0.1 s stale, ten fallback steps, no offset, the heading left alone.
    pub const DEFAULT: SupervisorSettings = SupervisorSettings {
        reference_offset: [0.0; 3],
        heading_into_wind: false,
        deadline: 0.5,
        max_deadline_misses: 5,
        max_round_trip: 0.07,
        state_timeout: 0.1,
        max_fallback_steps: super::fallback::DEFAULT_MAX_FALLBACK_STEPS as u32,
    };
}

impl Default for SupervisorSettings {
    fn default() -> Self {
        SupervisorSettings::DEFAULT
    }
}

/// A fresh state estimate as the rules read it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// s, its sample time (any origin, the caller's clock).
    pub t: f64,
    /// The MPC's state `[p, v, phi, theta, psi]`.
    pub x: [f64; NX],
    /// The estimator's reset counter (`ODOMETRY.reset_counter`; `None`: the source has none).
    pub reset_counter: Option<u8>,
    /// rad/s, the body rates (FRD): what a heading change between two samples may owe to a turn.
    pub rates: [f64; 3],
}

/// Where the vehicle is, as the rules need it this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickMode {
    /// The reference holds (the MPC is in control or handing over); otherwise it follows the
    /// vehicle and nothing is learnt.
    pub holds_reference: bool,
    /// The vehicle flies our setpoints on our account (a stale state then steps on NaN: the
    /// fallback; otherwise nothing is stepped).
    pub on_our_account: bool,
}

impl TickMode {
    /// In control: the reference holds, the vehicle flies on our account.
    pub const IN_CONTROL: TickMode = TickMode { holds_reference: true, on_our_account: true };
}

/// How the controller is stepped.
#[derive(Debug, Clone, Copy)]
pub enum Rti<'a> {
    /// The feedback on the preparation made last period with this preview (`fly`); a reference
    /// moved before the feedback is prepared again with it.
    Split(&'a [f64; N + 1]),
    /// The whole step (preparation, then feedback) with this preview (the closed loop).
    Whole(&'a [f64; N + 1]),
}

/// What [`Supervisor::state`] did besides choosing the state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StateReport {
    /// m NED, the estimator reset the reference moved by.
    pub reanchored: Option<[f64; 3]>,
    /// rad, the estimator's yaw reset the heading reference moved by.
    pub heading_reset: Option<f64>,
    /// The state was stale (none given).
    pub stale: bool,
}

/// One step's result.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    /// The controller's output.
    pub out: ControlOutput,
    /// The QP's iteration cap it ran with (`None`: cut, not run).
    pub budget: Option<usize>,
    /// Cut for the deadline: not run, or stopped at the cap the time left allowed.
    pub cut: bool,
    /// It stepped on a fresh state (not the stale state's NaN).
    pub fresh: bool,
}

/// Why the MPC must give the vehicle back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HandOver {
    /// It has no input to fly (the fallback used up, or nothing to step on).
    NoInput,
    /// `max_deadline_misses` misses in a row.
    DeadlineMisses,
    /// The link's typical round trip (s) is longer than `max_round_trip`.
    LinkTooSlow(f64),
}

/// The rules' state between ticks (see the module doc).
#[derive(Debug, Clone)]
pub struct Supervisor {
    settings: SupervisorSettings,
    xref: [f64; NX],
    heading: Option<HeadingControl>,
    /// The last fresh state (for estimator resets).
    last: Option<Sample>,
    /// s, the learnt cost of one QP iteration (0 until a full step was measured).
    qp_iteration_s: f64,
    misses_in_row: u32,
}

impl Supervisor {
    /// The rules with `settings`, the reference at the origin, level, heading north.
    pub fn new(settings: SupervisorSettings) -> Supervisor {
        Supervisor {
            settings,
            xref: [0.0; NX],
            heading: settings.heading_into_wind.then(|| HeadingControl::new(HeadingSettings::DEFAULT)),
            last: None,
            qp_iteration_s: 0.0,
            misses_in_row: 0,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &SupervisorSettings {
        &self.settings
    }

    /// The reference the controller tracks.
    pub fn reference(&self) -> &[f64; NX] {
        &self.xref
    }

    /// s, the time from state to setpoint a tick may take.
    pub fn deadline_s(&self) -> f64 {
        self.settings.deadline * TS
    }

    /// s, the learnt cost of one QP iteration (0 until measured).
    pub fn qp_iteration_s(&self) -> f64 {
        self.qp_iteration_s
    }

    /// Deadline misses in a row so far.
    pub fn misses_in_row(&self) -> u32 {
        self.misses_in_row
    }

    /// The reference at `s` (its position plus `reference_offset`, level, its heading), given to
    /// `ctl`: where the reference starts to hold.
    pub fn anchor(&mut self, ctl: &mut Controller, s: &Sample) {
        let off = self.settings.reference_offset;
        self.xref = [s.x[0] + off[0], s.x[1] + off[1], s.x[2] + off[2], 0.0, 0.0, 0.0, 0.0, 0.0, s.x[8]];
        ctl.set_reference(self.xref);
    }

    /// The state to step on this tick from `sample` (`None`: stale or none), and what the
    /// reference did: it follows a fresh state until it holds, then moves across an estimator
    /// reset only; the heading unwrapped to within pi of the reference. A stale state is NaN
    /// while on our account (the fallback), else there is nothing to step.
    pub fn state(
        &mut self,
        ctl: &mut Controller,
        sample: Option<&Sample>,
        mode: TickMode,
        rti: Rti<'_>,
    ) -> (Option<[f64; NX]>, StateReport) {
        let mut report = StateReport::default();
        let Some(s) = sample else {
            report.stale = true;
            return (mode.on_our_account.then_some([f64::NAN; NX]), report);
        };
        if !mode.holds_reference {
            self.anchor(ctl, s);
        } else {
            report.reanchored = self.follow_estimator_reset(ctl, s, rti);
            report.heading_reset = self.follow_heading_reset(ctl, s, rti);
        }
        self.last = Some(*s);
        let mut x = s.x;
        x[8] = unwrap_heading(x[8], self.xref[8]);
        (Some(x), report)
    }

    /// An estimator reset (EKF2 after a GPS glitch, a vision re-localisation): the reset
    /// counter moved, or the position jumped by more than [`RESET_JUMP_M`] beyond what the
    /// velocity explains. The reference moves by the same jump, so the vehicle is not flown
    /// across it. A yaw reset moves the heading reference ([`Supervisor::follow_heading_reset`]).
    fn follow_estimator_reset(&mut self, ctl: &mut Controller, s: &Sample, rti: Rti<'_>) -> Option<[f64; 3]> {
        let last = self.last?;
        let counted = matches!((s.reset_counter, last.reset_counter), (Some(a), Some(b)) if a != b);
        let jump = estimator_jump((last.t, &last.x), (s.t, &s.x), counted)?;
        for (r, j) in self.xref.iter_mut().zip(jump) {
            *r += j;
        }
        ctl.set_reference(self.xref);
        // The jump is not motion: the disturbance estimate does not learn from it.
        ctl.reanchor_disturbance();
        if let Rti::Split(preview) = rti {
            // The preparation made last period holds the old reference: made again (one extra
            // preparation, on this tick only).
            let _ = ctl.prepare(preview);
        }
        Some(jump)
    }

    /// A yaw reset (EKF2 realigning its heading: [`super::heading_reset::heading_jump`]): the
    /// heading reference moves by the jump, as a position reset moves the position reference, so
    /// the vehicle is not turned across it.
    fn follow_heading_reset(&mut self, ctl: &mut Controller, s: &Sample, rti: Rti<'_>) -> Option<f64> {
        let last = self.last?;
        let counted = matches!((s.reset_counter, last.reset_counter), (Some(a), Some(b)) if a != b);
        let jump = super::heading_reset::heading_jump(&last, s, counted)?;
        self.xref[8] += jump;
        ctl.set_reference(self.xref);
        if let Rti::Split(preview) = rti {
            let _ = ctl.prepare(preview);
        }
        Some(jump)
    }

    /// The step from `x` (the state [`Supervisor::state`] chose; `fresh`: not the stale NaN)
    /// with `left` s before the deadline: capped at the iterations that fit (a fresh state
    /// only), cut when not one does; then, while the reference holds, the heading turned on a
    /// good step, and before it holds nothing learnt (the disturbance and the wind's push
    /// reset).
    pub fn solve(
        &mut self,
        ctl: &mut Controller,
        x: &[f64; NX],
        fresh: bool,
        left: f64,
        mode: TickMode,
        rti: Rti<'_>,
    ) -> Step {
        let budget = if fresh { qp_budget(left, self.qp_iteration_s) } else { Some(MAX_QP_ITERATIONS) };
        if budget.is_none() && left > 0.0 {
            // Cut on the learnt cost alone (time was left): halve it, so that a cost learnt from
            // one preempted step (a loaded machine) cannot cut every step after it; a step runs
            // again within a few periods and is measured.
            self.qp_iteration_s *= 0.5;
        }
        let out = match (budget, rti) {
            (Some(n), Rti::Split(_)) => ctl.feedback_bounded(x, n),
            (Some(n), Rti::Whole(preview)) => ctl.step_bounded(x, preview, n),
            (None, _) => ctl.skip(),
        };
        if !mode.holds_reference {
            // Nothing to learn before the reference holds (the vehicle flies the autopilot's
            // mode or sits on the ground, not our input): the estimate starts there, from zero.
            ctl.reset_disturbance();
            if let Some(h) = self.heading.as_mut() {
                h.reset();
            }
        } else if let Some(h) = self.heading.as_mut()
            && fresh
            && !out.fallback
        {
            let psi = h.update(x, &out.u, ctl.solver().params().mass, TS, self.xref[8]);
            if psi != self.xref[8] {
                self.xref[8] = psi;
                ctl.set_reference(self.xref);
            }
        }
        let capped = budget.is_some_and(|n| n < MAX_QP_ITERATIONS) && out.report.status == Status::QpMaxIterations;
        Step { out, budget, cut: budget.is_none() || capped, fresh }
    }

    /// The step took `solve_s` s (the caller's clock): the cost of one QP iteration learnt from
    /// a usable step (its fixed part counted as one iteration; a moving average).
    pub fn learn(&mut self, solve_s: f64, step: &Step) {
        if step.out.report.status.is_usable() && solve_s.is_finite() && solve_s >= 0.0 {
            let per = solve_s / (1 + step.out.report.qp_iterations) as f64;
            self.qp_iteration_s = if self.qp_iteration_s > 0.0 { 0.9 * self.qp_iteration_s + 0.1 * per } else { per };
        }
    }

    /// This tick missed its deadline, or did not.
    pub fn record_deadline(&mut self, missed: bool) {
        self.misses_in_row = if missed { self.misses_in_row.saturating_add(1) } else { 0 };
    }

    /// `max_deadline_misses` misses in a row.
    pub fn too_slow(&self) -> bool {
        let max = self.settings.max_deadline_misses;
        max > 0 && self.misses_in_row >= max
    }

    /// Why the MPC must hand over, if it must: no input to fly (`have_input` false), too many
    /// deadline misses in a row, or the link's typical round trip `round_trip` (s; `None`
    /// until measured) over `max_round_trip`. In that order.
    pub fn hand_over(&self, have_input: bool, round_trip: Option<f64>) -> Option<HandOver> {
        let limit = self.settings.max_round_trip;
        if !have_input {
            Some(HandOver::NoInput)
        } else if self.too_slow() {
            Some(HandOver::DeadlineMisses)
        } else {
            round_trip.filter(|&r| limit > 0.0 && r > limit).map(HandOver::LinkTooSlow)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_qp_budget_is_the_time_left_in_iterations_and_none_without_time_for_one() {
        let it = 1e-4;
        assert_eq!(qp_budget(0.0, it), None, "the deadline passed");
        assert_eq!(qp_budget(-1e-3, it), None);
        assert_eq!(qp_budget(f64::NAN, it), None);
        assert_eq!(qp_budget(1.5 * it, it), None, "the fixed part and not one iteration");
        assert_eq!(qp_budget(5.0 * it, it), Some(4), "one unit for the step's fixed part");
        assert_eq!(qp_budget(1.0, it), Some(MAX_QP_ITERATIONS), "never above the solver's own cap");
        assert_eq!(qp_budget(1e-3, 0.0), Some(MAX_QP_ITERATIONS), "cost not learnt yet");
    }

    #[test]
    fn heading_unwraps_to_within_pi_of_the_reference() {
        let pi = std::f64::consts::PI;
        assert!((unwrap_heading(-pi + 0.1, pi - 0.1) - (pi + 0.1)).abs() < 1e-12);
        assert!((unwrap_heading(0.3, 0.0) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn a_jump_is_a_reset_when_counted_or_long_and_never_across_a_gap() {
        let a = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut b = a;
        b[0] = 0.1 + 0.3;
        assert!(estimator_jump((0.0, &a), (0.1, &b), false).is_none(), "0.3 m beyond the motion");
        let j = estimator_jump((0.0, &a), (0.1, &b), true).unwrap();
        assert!((j[0] - 0.3).abs() < 1e-12, "{j:?}");
        b[0] = 0.1 + 0.6;
        assert!(estimator_jump((0.0, &a), (0.1, &b), false).is_some());
        assert!(estimator_jump((0.0, &a), (0.6, &b), true).is_none(), "a gap, not a jump");
    }

    #[test]
    fn misses_in_row_hand_over_before_a_slow_link_and_a_good_tick_clears_them() {
        let settings = SupervisorSettings { max_deadline_misses: 2, ..SupervisorSettings::DEFAULT };
        let mut s = Supervisor::new(settings);
        assert_eq!(s.hand_over(true, Some(0.01)), None);
        assert_eq!(s.hand_over(true, Some(0.2)), Some(HandOver::LinkTooSlow(0.2)));
        s.record_deadline(true);
        assert_eq!(s.hand_over(true, None), None);
        s.record_deadline(true);
        assert_eq!(s.hand_over(true, Some(0.2)), Some(HandOver::DeadlineMisses));
        assert_eq!(s.hand_over(false, None), Some(HandOver::NoInput));
        s.record_deadline(false);
        assert_eq!(s.hand_over(true, None), None);
        let off = Supervisor::new(SupervisorSettings { max_round_trip: 0.0, ..settings });
        assert_eq!(off.hand_over(true, Some(10.0)), None, "0 switches the round-trip rule off");
    }
}
