//! The offboard sequence PX4 requires, as a pure state machine over time: no I/O, no clock.
//!
//! ```text
//! WaitingForAutopilot --heartbeat--> WaitingForArm (disarmed, arming not configured)
//!                                --> Streaming (armed, or arming configured)
//! WaitingForArm --armed--> Streaming
//! Streaming (setpoints flow) --after stream_before_switch--> Requesting: DO_SET_MODE OFFBOARD
//!   (param1 = 1 custom-mode flag, param2 = 6 main mode), repeated every retry_interval
//! Requesting --heartbeat shows OFFBOARD, armed--> Active
//!            --heartbeat shows OFFBOARD, disarmed, arming configured--> Arming: ARM_DISARM(1)
//!            --max_requests rejected or unanswered--> Refused
//! Active --heartbeat leaves OFFBOARD or disarms--> PilotTookOver (setpoints stop at once)
//! Active --hand_over() (the loop gave up: solver or state lost)--> HandedOver: DO_SET_MODE hold
//! Active, Requesting, Arming --stop() (a deliberate end: --duration, SIGINT, SIGTERM)-->
//!   Stopping: DO_SET_MODE hold, setpoints still flow, the request repeated every retry_interval
//! Stopping --from the next period on, a heartbeat after the request shows a mode other than
//!            OFFBOARD--> HandedOver (the period that requests the hold still streams and logs
//!            `stopping`, so the log always shows the request)
//!          --handover_timeout without one--> HandedOver (setpoints stop; PX4's offboard-loss
//!            failsafe takes over if the request never arrived)
//!          --cut_short() (a second SIGINT or SIGTERM: the user will not wait)--> HandedOver
//!            (setpoints stop at once; the same as the timeout, sooner)
//! any --no heartbeat for heartbeat_timeout--> WaitingForAutopilot (setpoints stop)
//! WaitingForAutopilot, after losing the autopilot while Active --heartbeat shows OFFBOARD,
//!   armed--> Active (PX4 kept offboard through the gap)
//!                     --heartbeat shows another mode--> PilotTookOver (PX4 or the pilot left
//!   offboard meanwhile, e.g. its offboard-loss failsafe: fly does not take the vehicle back)
//! ```
//!
//! The autopilot's HEARTBEAT is the truth about the mode; a `COMMAND_ACK` that rejects a request
//! is logged and counted against `max_requests`. After `PilotTookOver`, `HandedOver` and
//! `Refused` the machine stays passive (no setpoints, no mode requests): `fly` does not fight
//! the pilot or PX4; restarting `fly` starts the sequence again. If the vehicle is already in
//! OFFBOARD and armed when the first heartbeat arrives (a restart within `COM_OF_LOSS_T`), the
//! machine goes straight to `Active`.

use super::px4::Px4Mode;

/// The sequence's settings (the `[offboard]` table of the fly config).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct OffboardConfig {
    /// Arm the vehicle after switching to offboard (default false: the pilot arms).
    pub arm: bool,
    /// s, setpoints streamed before the first mode request (PX4 needs more than 1 s).
    pub stream_before_switch: f64,
    /// s, between repeated requests.
    pub retry_interval: f64,
    /// Requests (mode or arm) before giving up.
    pub max_requests: u32,
    /// s, no heartbeat for this long means the autopilot is gone.
    pub heartbeat_timeout: f64,
    /// The mode requested when `fly` hands control back to PX4.
    pub handover_mode: HandoverMode,
    /// s, a deliberate stop streams setpoints until PX4 shows it has left OFFBOARD, at most
    /// this long.
    pub handover_timeout: f64,
}

impl Default for OffboardConfig {
    fn default() -> Self {
        OffboardConfig {
            arm: false,
            stream_before_switch: 1.5,
            retry_interval: 1.0,
            max_requests: 5,
            heartbeat_timeout: 3.0,
            handover_mode: HandoverMode::Hold,
            handover_timeout: 2.0,
        }
    }
}

/// Where control goes when `fly` gives it up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HandoverMode {
    /// AUTO.LOITER: holds position, needs no RC.
    Hold,
    /// POSCTL: position mode, for a pilot on the sticks.
    Position,
    /// AUTO.LAND.
    Land,
}

impl HandoverMode {
    pub fn px4_mode(self) -> Px4Mode {
        match self {
            HandoverMode::Hold => Px4Mode::HOLD,
            HandoverMode::Position => Px4Mode::POSITION,
            HandoverMode::Land => Px4Mode::LAND,
        }
    }
}

/// Where the sequence is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    WaitingForAutopilot,
    WaitingForArm,
    Streaming {
        since: f64,
    },
    Requesting {
        last: f64,
        requests: u32,
    },
    Arming {
        last: f64,
        requests: u32,
    },
    Active {
        since: f64,
    },
    /// Stopping deliberately: `handover_mode` requested at `at`, setpoints still flowing.
    Stopping {
        at: f64,
        last: f64,
        requests: u32,
    },
    PilotTookOver {
        at: f64,
        mode: Px4Mode,
    },
    HandedOver {
        at: f64,
        last: f64,
        requests: u32,
    },
    Refused {
        at: f64,
    },
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::WaitingForAutopilot => "waiting_for_autopilot",
            Phase::WaitingForArm => "waiting_for_arm",
            Phase::Streaming { .. } => "streaming",
            Phase::Requesting { .. } => "requesting_offboard",
            Phase::Arming { .. } => "arming",
            Phase::Active { .. } => "offboard",
            Phase::Stopping { .. } => "stopping",
            Phase::PilotTookOver { .. } => "pilot_took_over",
            Phase::HandedOver { .. } => "handed_over",
            Phase::Refused { .. } => "refused",
        }
    }
}

/// What the autopilot said, as of this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotView {
    pub mode: Px4Mode,
    pub armed: bool,
    /// s, when its last heartbeat arrived.
    pub heartbeat_t: f64,
}

/// A command to send this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    SetMode(Px4Mode),
    Arm,
}

/// Something worth a log line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    AutopilotFound,
    AutopilotLost,
    OffboardEntered,
    PilotTookOver(Px4Mode),
    HandedOver(Px4Mode),
    /// A deliberate stop requested this mode; setpoints go on until PX4 shows it.
    StopRequested(Px4Mode),
    /// The stop is done: PX4 shows this mode (not OFFBOARD).
    Stopped(Px4Mode),
    /// PX4 did not show the requested mode within `handover_timeout`: setpoints stopped.
    StopUnconfirmed(Px4Mode),
    /// The stop was cut short (a second signal) before PX4 showed this mode: setpoints stopped.
    StopCutShort(Px4Mode),
    /// The autopilot, lost while fly was in control, is back in this mode (not OFFBOARD):
    /// fly stays passive.
    LeftOffboardWhileLost(Px4Mode),
    Refused,
    /// The hover throttle in use, and whether the autopilot gave it (else the config or 0.5).
    HoverThrottle(f64, bool),
}

/// The decision of one tick (`Default`: nothing sent, nothing requested, no event).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Decision {
    /// Send a setpoint this tick.
    pub stream: bool,
    /// The controller's output reaches the vehicle (offboard is active).
    pub in_control: bool,
    pub request: Option<Request>,
    pub event: Option<Event>,
}

/// The state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offboard {
    cfg: OffboardConfig,
    phase: Phase,
    /// The autopilot was lost while `Active`: when it is back, fly resumes only if the vehicle
    /// is still in OFFBOARD (the same rule as a pilot's switch within the gap).
    lost_in_control: bool,
}

impl Offboard {
    pub fn new(cfg: OffboardConfig) -> Offboard {
        Offboard { cfg, phase: Phase::WaitingForAutopilot, lost_in_control: false }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Gives control back to PX4 (the loop cannot fly): from `Active` (or `Stopping`), or while
    /// streaming before the switch. No effect in the passive phases.
    pub fn hand_over(&mut self, now: f64) -> Decision {
        let mut d = Decision::default();
        match self.phase {
            Phase::Active { .. } | Phase::Requesting { .. } | Phase::Arming { .. } | Phase::Stopping { .. } => {
                let mode = self.cfg.handover_mode.px4_mode();
                self.phase = Phase::HandedOver { at: now, last: now, requests: 1 };
                d.request = Some(Request::SetMode(mode));
                d.event = Some(Event::HandedOver(mode));
            }
            Phase::Streaming { .. } => self.phase = Phase::WaitingForArm,
            _ => {}
        }
        d
    }

    /// Ends a deliberate stop at once, before PX4 showed the mode (the user asked twice):
    /// from `Stopping` to `HandedOver`, setpoints stop; PX4's offboard-loss failsafe covers a
    /// request that did not arrive. No effect in any other phase.
    pub fn cut_short(&mut self, now: f64) -> Decision {
        let mut d = Decision::default();
        if let Phase::Stopping { .. } = self.phase {
            self.phase = Phase::HandedOver { at: now, last: now, requests: self.cfg.max_requests };
            d.event = Some(Event::StopCutShort(self.cfg.handover_mode.px4_mode()));
        }
        d
    }

    /// Ends the flight deliberately (the loop can still fly): from `Active`, `Requesting` or
    /// `Arming`, requests `handover_mode` and goes `Stopping` (setpoints keep flowing until PX4
    /// shows the switch); before the switch, stops streaming at once (`WaitingForArm`). No
    /// effect in the passive phases or while `Stopping`.
    pub fn stop(&mut self, now: f64) -> Decision {
        let mut d = Decision::default();
        match self.phase {
            Phase::Active { .. } | Phase::Requesting { .. } | Phase::Arming { .. } => {
                let mode = self.cfg.handover_mode.px4_mode();
                self.phase = Phase::Stopping { at: now, last: now, requests: 1 };
                d.request = Some(Request::SetMode(mode));
                d.event = Some(Event::StopRequested(mode));
            }
            Phase::Streaming { .. } => self.phase = Phase::WaitingForArm,
            _ => {}
        }
        d
    }

    /// One tick at `now`: the autopilot's latest heartbeat (if any), whether a request of ours
    /// was rejected since the last tick, and whether the loop has a usable setpoint.
    pub fn update(&mut self, now: f64, autopilot: Option<AutopilotView>, rejected: bool, can_stream: bool) -> Decision {
        let cfg = self.cfg;
        let mut d = Decision::default();
        let alive = autopilot.filter(|a| now - a.heartbeat_t <= cfg.heartbeat_timeout);
        let Some(ap) = alive else {
            if !matches!(self.phase, Phase::WaitingForAutopilot) {
                let passive = matches!(
                    self.phase,
                    Phase::PilotTookOver { .. } | Phase::HandedOver { .. } | Phase::Refused { .. }
                );
                if !passive {
                    self.lost_in_control = matches!(self.phase, Phase::Active { .. });
                    self.phase = Phase::WaitingForAutopilot;
                    d.event = Some(Event::AutopilotLost);
                }
            }
            return d;
        };
        let due = |last: f64| now - last >= cfg.retry_interval;
        loop {
            match self.phase {
                Phase::WaitingForAutopilot => {
                    d.event = Some(Event::AutopilotFound);
                    let resumable = ap.mode.is_offboard() && ap.armed;
                    if std::mem::take(&mut self.lost_in_control) && !resumable {
                        self.phase = Phase::PilotTookOver { at: now, mode: ap.mode };
                        d.event = Some(Event::LeftOffboardWhileLost(ap.mode));
                        return d;
                    }
                    self.phase = if resumable {
                        d.event = Some(Event::OffboardEntered);
                        Phase::Active { since: now }
                    } else if ap.armed || cfg.arm {
                        Phase::Streaming { since: now }
                    } else {
                        Phase::WaitingForArm
                    };
                    continue;
                }
                Phase::WaitingForArm => {
                    if ap.armed {
                        self.phase = Phase::Streaming { since: now };
                        continue;
                    }
                }
                Phase::Streaming { since } => {
                    if !can_stream {
                        self.phase = Phase::Streaming { since: now };
                    } else {
                        d.stream = true;
                        if now - since >= cfg.stream_before_switch {
                            self.phase = Phase::Requesting { last: now, requests: 1 };
                            d.request = Some(Request::SetMode(Px4Mode::OFFBOARD));
                        }
                    }
                }
                Phase::Requesting { last, requests } => {
                    d.stream = can_stream;
                    if ap.mode.is_offboard() {
                        if ap.armed {
                            self.phase = Phase::Active { since: now };
                            d.event = Some(Event::OffboardEntered);
                            d.in_control = can_stream;
                        } else if cfg.arm {
                            self.phase = Phase::Arming { last: now, requests: 1 };
                            d.request = Some(Request::Arm);
                        }
                    } else if requests >= cfg.max_requests && (rejected || due(last)) {
                        self.phase = Phase::Refused { at: now };
                        d.event = Some(Event::Refused);
                        d.stream = false;
                    } else if due(last) || rejected {
                        self.phase = Phase::Requesting { last: now, requests: requests + 1 };
                        d.request = Some(Request::SetMode(Px4Mode::OFFBOARD));
                    }
                }
                Phase::Arming { last, requests } => {
                    d.stream = can_stream;
                    if !ap.mode.is_offboard() {
                        self.phase = Phase::PilotTookOver { at: now, mode: ap.mode };
                        d.event = Some(Event::PilotTookOver(ap.mode));
                        d.stream = false;
                    } else if ap.armed {
                        self.phase = Phase::Active { since: now };
                        d.event = Some(Event::OffboardEntered);
                        d.in_control = can_stream;
                    } else if requests >= cfg.max_requests && (rejected || due(last)) {
                        self.phase = Phase::Refused { at: now };
                        d.event = Some(Event::Refused);
                        d.stream = false;
                    } else if due(last) || rejected {
                        self.phase = Phase::Arming { last: now, requests: requests + 1 };
                        d.request = Some(Request::Arm);
                    }
                }
                Phase::Active { .. } => {
                    if !ap.mode.is_offboard() || !ap.armed {
                        self.phase = Phase::PilotTookOver { at: now, mode: ap.mode };
                        d.event = Some(Event::PilotTookOver(ap.mode));
                    } else {
                        d.stream = can_stream;
                        d.in_control = can_stream;
                    }
                }
                Phase::Stopping { at, last, requests } => {
                    let target = cfg.handover_mode.px4_mode();
                    if now > at && ap.heartbeat_t > at && !ap.mode.is_offboard() {
                        // Done: PX4 flies in its own mode; nothing more to request. Not in the
                        // period of the request itself (a reply within it is read in the next).
                        self.phase = Phase::HandedOver { at: now, last: now, requests: cfg.max_requests };
                        d.event = Some(Event::Stopped(ap.mode));
                    } else if now - at >= cfg.handover_timeout {
                        self.phase = Phase::HandedOver { at: now, last: now, requests: cfg.max_requests };
                        d.event = Some(Event::StopUnconfirmed(target));
                    } else {
                        d.stream = can_stream;
                        d.in_control = can_stream && ap.mode.is_offboard() && ap.armed;
                        if requests < cfg.max_requests && (due(last) || rejected) {
                            self.phase = Phase::Stopping { at, last: now, requests: requests + 1 };
                            d.request = Some(Request::SetMode(target));
                        }
                    }
                }
                Phase::HandedOver { at, last, requests } => {
                    let target = cfg.handover_mode.px4_mode();
                    if ap.mode.main != target.main && requests < cfg.max_requests && due(last) {
                        self.phase = Phase::HandedOver { at, last: now, requests: requests + 1 };
                        d.request = Some(Request::SetMode(target));
                    }
                }
                Phase::PilotTookOver { .. } | Phase::Refused { .. } => {}
            }
            return d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ap(mode: Px4Mode, armed: bool, t: f64) -> Option<AutopilotView> {
        Some(AutopilotView { mode, armed, heartbeat_t: t })
    }

    #[test]
    fn streams_before_requesting_and_enters_offboard_from_a_hover() {
        let mut o = Offboard::new(OffboardConfig::default());
        let hold = Px4Mode::HOLD;
        assert!(!o.update(0.0, None, false, true).stream);
        let d = o.update(0.1, ap(hold, true, 0.1), false, true);
        assert_eq!(d.event, Some(Event::AutopilotFound));
        assert!(d.stream && d.request.is_none());
        // Not before stream_before_switch.
        assert!(o.update(1.5, ap(hold, true, 1.5), false, true).request.is_none());
        let d = o.update(1.7, ap(hold, true, 1.7), false, true);
        assert_eq!(d.request, Some(Request::SetMode(Px4Mode::OFFBOARD)));
        assert!(d.stream && !d.in_control);
        let d = o.update(1.8, ap(Px4Mode::OFFBOARD, true, 1.8), false, true);
        assert_eq!(d.event, Some(Event::OffboardEntered));
        assert!(d.stream && d.in_control);
        // The pilot switches away: no setpoint on that very tick.
        let d = o.update(5.0, ap(Px4Mode::POSITION, true, 5.0), false, true);
        assert_eq!(d.event, Some(Event::PilotTookOver(Px4Mode::POSITION)));
        assert!(!d.stream);
        // ... and none later, even if the mode comes back: no fighting.
        assert!(!o.update(6.0, ap(Px4Mode::OFFBOARD, true, 6.0), false, true).stream);
    }

    #[test]
    fn disarmed_waits_unless_arming_is_configured_then_arms_after_the_switch() {
        let mut o = Offboard::new(OffboardConfig::default());
        let pos = Px4Mode::POSITION;
        assert!(!o.update(0.0, ap(pos, false, 0.0), false, true).stream);
        assert_eq!(o.phase(), Phase::WaitingForArm);
        let mut o = Offboard::new(OffboardConfig { arm: true, ..OffboardConfig::default() });
        assert!(o.update(0.0, ap(pos, false, 0.0), false, true).stream);
        assert_eq!(o.update(2.0, ap(pos, false, 2.0), false, true).request, Some(Request::SetMode(Px4Mode::OFFBOARD)));
        assert_eq!(o.update(2.1, ap(Px4Mode::OFFBOARD, false, 2.1), false, true).request, Some(Request::Arm));
        assert_eq!(o.update(2.2, ap(Px4Mode::OFFBOARD, true, 2.2), false, true).event, Some(Event::OffboardEntered));
    }

    #[test]
    fn rejections_are_bounded_and_handover_requests_the_configured_mode() {
        let cfg = OffboardConfig { max_requests: 2, ..OffboardConfig::default() };
        let mut o = Offboard::new(cfg);
        let hold = Px4Mode::HOLD;
        o.update(0.0, ap(hold, true, 0.0), false, true);
        assert!(o.update(2.0, ap(hold, true, 2.0), false, true).request.is_some());
        assert!(o.update(2.1, ap(hold, true, 2.1), true, true).request.is_some());
        assert_eq!(o.update(2.2, ap(hold, true, 2.2), true, true).event, Some(Event::Refused));
        assert!(!o.update(9.0, ap(hold, true, 9.0), false, true).stream);

        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::OFFBOARD, true, 0.0), false, true);
        assert!(matches!(o.phase(), Phase::Active { .. }));
        let d = o.hand_over(1.0);
        assert_eq!(d.request, Some(Request::SetMode(Px4Mode::HOLD)));
        assert!(!o.update(1.1, ap(Px4Mode::OFFBOARD, true, 1.1), false, true).stream);
        // Repeated until PX4 shows the mode.
        assert_eq!(
            o.update(2.1, ap(Px4Mode::OFFBOARD, true, 2.1), false, true).request,
            Some(Request::SetMode(Px4Mode::HOLD))
        );
        assert!(o.update(3.2, ap(Px4Mode::HOLD, true, 3.2), false, true).request.is_none());
    }

    #[test]
    fn a_stop_streams_until_px4_shows_the_handover_mode_or_the_timeout() {
        let mut o = Offboard::new(OffboardConfig::default());
        let off = Px4Mode::OFFBOARD;
        o.update(0.0, ap(off, true, 0.0), false, true);
        let d = o.stop(1.0);
        assert_eq!(
            (d.request, d.event),
            (Some(Request::SetMode(Px4Mode::HOLD)), Some(Event::StopRequested(Px4Mode::HOLD)))
        );
        assert!(matches!(o.phase(), Phase::Stopping { .. }));
        // PX4 answered within the very period of the request: that period still streams.
        let mut quick = o;
        let d = quick.update(1.0, ap(Px4Mode::HOLD, true, 1.0 + 1e-4), false, true);
        assert!(d.stream && d.event.is_none() && matches!(quick.phase(), Phase::Stopping { .. }));
        assert_eq!(
            quick.update(1.1, ap(Px4Mode::HOLD, true, 1.0 + 1e-4), false, true).event,
            Some(Event::Stopped(Px4Mode::HOLD))
        );
        // A heartbeat older than the request still shows OFFBOARD: keep streaming.
        let d = o.update(1.1, ap(off, true, 0.9), false, true);
        assert!(d.stream && d.in_control && d.event.is_none());
        assert!(o.stop(1.1).request.is_none(), "a second stop changes nothing");
        // Unanswered: repeated after retry_interval.
        assert_eq!(o.update(2.05, ap(off, true, 2.0), false, true).request, Some(Request::SetMode(Px4Mode::HOLD)));
        let d = o.update(2.2, ap(Px4Mode::HOLD, true, 2.15), false, true);
        assert_eq!(d.event, Some(Event::Stopped(Px4Mode::HOLD)));
        assert!(!d.stream && matches!(o.phase(), Phase::HandedOver { .. }));
        assert!(o.update(4.0, ap(off, true, 4.0), false, true).request.is_none(), "passive after the stop");

        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(off, true, 0.0), false, true);
        o.stop(1.0);
        assert!(o.update(2.9, ap(off, true, 2.9), false, true).stream);
        let d = o.update(3.0, ap(off, true, 3.0), false, true);
        assert_eq!(d.event, Some(Event::StopUnconfirmed(Px4Mode::HOLD)));
        assert!(!d.stream);

        // Cut short while stopping: passive at once, nothing more requested; elsewhere no effect.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(off, true, 0.0), false, true);
        assert_eq!(o.cut_short(0.5).event, None, "not stopping: nothing to cut");
        assert!(matches!(o.phase(), Phase::Active { .. }));
        o.stop(1.0);
        assert!(o.update(1.1, ap(off, true, 1.1), false, true).stream);
        assert_eq!(o.cut_short(1.2).event, Some(Event::StopCutShort(Px4Mode::HOLD)));
        let d = o.update(1.3, ap(off, true, 1.3), false, true);
        assert!(!d.stream && d.request.is_none() && matches!(o.phase(), Phase::HandedOver { .. }));
        assert!(o.update(2.5, ap(off, true, 2.5), false, true).request.is_none(), "no request after the cut");

        // Before the switch nothing is requested and the stream stops.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::POSITION, true, 0.0), false, true);
        assert_eq!(o.stop(0.5), Decision::default());
        assert_eq!(o.phase(), Phase::WaitingForArm);
    }

    #[test]
    fn after_losing_the_autopilot_in_control_fly_resumes_only_if_it_is_still_in_offboard() {
        let off = Px4Mode::OFFBOARD;
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(off, true, 0.0), false, true);
        assert_eq!(o.update(3.5, ap(off, true, 0.0), false, true).event, Some(Event::AutopilotLost));
        // Back in hold (PX4's offboard-loss failsafe ran meanwhile): passive, nothing requested.
        let mut failsafed = o;
        let d = failsafed.update(5.0, ap(Px4Mode::HOLD, true, 5.0), false, true);
        assert_eq!(d.event, Some(Event::LeftOffboardWhileLost(Px4Mode::HOLD)));
        assert!(!d.stream && d.request.is_none());
        for t in [6.0, 8.0, 12.0] {
            let d = failsafed.update(t, ap(Px4Mode::HOLD, true, t), false, true);
            assert!(!d.stream && d.request.is_none(), "no offboard request at {t} s");
        }
        // Back still in OFFBOARD and armed: fly flies on.
        let d = o.update(5.0, ap(off, true, 5.0), false, true);
        assert!(d.stream && d.in_control && matches!(o.phase(), Phase::Active { .. }));
        // Lost before it ever had control: the sequence starts again as at launch.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::POSITION, true, 0.0), false, true);
        o.update(3.5, ap(Px4Mode::POSITION, true, 0.0), false, true);
        o.update(5.0, ap(Px4Mode::POSITION, true, 5.0), false, true);
        assert!(matches!(o.phase(), Phase::Streaming { .. }));
    }

    #[test]
    fn a_silent_autopilot_stops_the_stream() {
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::OFFBOARD, true, 0.0), false, true);
        assert!(o.update(1.0, ap(Px4Mode::OFFBOARD, true, 0.0), false, true).stream);
        let d = o.update(3.5, ap(Px4Mode::OFFBOARD, true, 0.0), false, true);
        assert_eq!(d.event, Some(Event::AutopilotLost));
        assert!(!d.stream);
    }
}
