//! Steps 3c and 3d of a tick: PX4's hover thrust measured in its own hold, and the takeover
//! rule (OFFBOARD only in the air, from `offboard.takeover`'s modes, on an estimate EKF2
//! vouches for, once the hover is measured); with the events they say, queued one a tick.
use super::Flight;
use super::fifo::Fifo;
use super::snapshot::Snapshot;
use crate::mavlink::px4::hover::{self, disagreement};
use crate::mavlink::px4::offboard::{Event, Phase};
use crate::mavlink::px4::state::Blocked;

/// What the takeover rule and the hover measurement keep between ticks.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Takeover {
    /// The rule's last reason not to take the vehicle (said when it changes).
    blocked: Option<Blocked>,
    /// Since when the rule allowed the takeover but for the hover measurement.
    hover_wait_since: Option<f64>,
    /// PX4's hover thrust as measured in its hold (flown from then on).
    hover_measured: Option<f64>,
    /// No steady hold within `hover::MAX_WAIT_S`: the measurement given up.
    hover_gave_up: bool,
    /// PX4's `MPC_THR_HOVER`, once read.
    hover_param: Option<f64>,
    /// The measured hover's larger relative disagreement with `MPC_THR_HOVER` or the
    /// configured value (NaN until measured and compared; the flight log's column).
    pub(super) hover_disagreement: Option<f64>,
    /// Events of these steps, reported one a tick.
    queued: Fifo<Event, 4>,
}

/// The larger relative disagreement of `px4` or `configured` from the measured hover thrust.
fn larger_disagreement(measured: f64, px4: Option<f64>, configured: Option<f64>) -> Option<f64> {
    [px4, configured].into_iter().flatten().map(|v| disagreement(measured, v)).reduce(f64::max)
}

impl Flight {
    /// Step 3, `MPC_THR_HOVER` arrived: flown unless PX4's hover was measured first (then it
    /// is compared with it).
    pub(super) fn hover_param_arrived(&mut self, h: f64) -> Event {
        let t = &mut self.takeover;
        t.hover_param = Some(h);
        if let Some(m) = t.hover_measured {
            t.hover_disagreement = larger_disagreement(m, Some(h), self.cfg.thrust.hover_throttle);
            return Event::HoverMeasured { measured: m, px4: Some(h), configured: self.cfg.thrust.hover_throttle };
        }
        self.thrust.hover_throttle = h;
        Event::HoverThrottle(h, true)
    }

    /// Step 3c: PX4's hover thrust, measured in its own hold before the switch
    /// ([`crate::mavlink::px4::hover`], `thrust.measure_hover`): once steady, it is the hover
    /// throttle flown.
    pub(super) fn measure_hover(&mut self, snap: &Snapshot) {
        let before_switch = matches!(self.offboard.phase(), Phase::WaitingForArm | Phase::Streaming { .. });
        if !self.cfg.thrust.measure_hover || self.takeover.hover_measured.is_some() || !before_switch {
            return;
        }
        let Some(m) = snap.hover else {
            return;
        };
        self.thrust.hover_throttle = m.thrust;
        let (px4, configured) = (self.takeover.hover_param.or(snap.hover_param), self.cfg.thrust.hover_throttle);
        let t = &mut self.takeover;
        t.hover_measured = Some(m.thrust);
        t.hover_disagreement = larger_disagreement(m.thrust, px4, configured);
        self.enqueue(Event::HoverMeasured { measured: m.thrust, px4, configured });
    }

    /// Step 3d: the takeover rule ([`crate::mavlink::px4::state::Px4State::takeover`]):
    /// OFFBOARD only while PX4 says the vehicle is in the air, in one of `offboard.takeover`'s
    /// modes, with an estimate EKF2 vouches for, and (`thrust.measure_hover`) once PX4's hover
    /// thrust is measured or [`hover::MAX_WAIT_S`] passed while PX4 sends `ATTITUDE_TARGET`;
    /// the reason is said when it changes.
    pub(super) fn takeover_rule(&mut self, now: f64, snap: &Snapshot) {
        let Some(ap) = snap.autopilot else {
            return;
        };
        let mut why = snap.px4.takeover(now, ap.mode, self.cfg.offboard.takeover, self.cfg.offboard.arm);
        let target_fresh = snap.px4.attitude_target.is_some_and(|(_, t)| now - t <= 1.0);
        let t = &mut self.takeover;
        if why.is_none() && self.cfg.thrust.measure_hover && t.hover_measured.is_none() && !t.hover_gave_up {
            let since = *t.hover_wait_since.get_or_insert(now);
            if target_fresh && now - since < hover::MAX_WAIT_S {
                why = Some(Blocked::MeasuringHover);
            } else if target_fresh {
                t.hover_gave_up = true;
                self.enqueue(Event::HoverNotMeasured(self.thrust.hover_throttle));
            }
        } else if why.is_some() {
            t.hover_wait_since = None;
        }
        self.offboard.set_takeover_blocked(why.is_some());
        let matters =
            matches!(self.offboard.phase(), Phase::WaitingForArm | Phase::Streaming { .. } | Phase::Requesting { .. });
        if why != self.takeover.blocked && matters {
            self.takeover.blocked = why;
            if let Some(w) = why {
                self.enqueue(Event::TakeoverWaits(w));
            }
        }
    }

    /// Queues an event of these steps (at most four wait; more are dropped).
    pub(super) fn enqueue(&mut self, e: Event) {
        self.takeover.queued.push(e);
    }

    /// The oldest queued event.
    pub(super) fn dequeue(&mut self) -> Option<Event> {
        self.takeover.queued.pop()
    }
}
