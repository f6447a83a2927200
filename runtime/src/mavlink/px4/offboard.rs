//! The offboard sequence PX4 requires, as a pure state machine over time: no I/O, no clock.
//!
//! ```text
//! WaitingForAutopilot --heartbeat--> WaitingForArm (disarmed, arming not configured)
//!                                --> Streaming (armed, or arming configured)
//! WaitingForArm --armed--> Streaming
//! Streaming (setpoints flow) --after stream_before_switch--> Requesting: DO_SET_MODE OFFBOARD
//!   (param1 = 1 custom-mode flag, param2 = 6 main mode), repeated every retry_interval (a
//!   rejection is counted, and retried at that pace too, never on the next tick)
//! Requesting --heartbeat shows OFFBOARD, armed--> Active
//!            --heartbeat shows OFFBOARD, disarmed, arming configured--> Arming: ARM_DISARM(1)
//!            --max_requests rejected or unanswered--> Refused
//! Active --heartbeat leaves OFFBOARD or disarms--> PilotTookOver (setpoints stop at once)
//! Active, Requesting, Arming --stop() (a deliberate end: --duration, SIGINT, SIGTERM) or
//!   hand_over() (the loop cannot fly: solver or state lost)--> HandingOver
//! Active --stop() on a view (the inbox's, now) that shows the pilot's mode--> PilotTookOver
//! HandingOver: setpoints go on (the MPC's while it can fly, else level attitude at hover
//!   thrust, chosen by the loop); while PX4 shows OFFBOARD the first mode of the hand-over chain
//!   is requested (`handover_mode`; "auto": Hold, then Position, then Land), each refusal
//!   (COMMAND_ACK not accepted) moving to the next, an unanswered request repeated every
//!   retry_interval
//! HandingOver --from the next period on, a heartbeat after the start shows a mode other than
//!               OFFBOARD (the one PX4 granted, or the pilot's)--> HandedOver
//!             --handover_timeout without one--> HandedOver (setpoints stop; PX4's
//!               offboard-loss failsafe takes over if every request was lost)
//!             --cut_short() (a second SIGINT or SIGTERM: the user will not wait)--> HandedOver
//!             --the autopilot silent for heartbeat_timeout--> HandedOver
//! any other --the autopilot silent for heartbeat_timeout--> WaitingForAutopilot (setpoints stop)
//! Streaming, Requesting, Arming, Active, HandingOver --rebooted() (the autopilot's clock
//!   restarted: the loop's clock map reset)--> AutopilotRebooted (setpoints stop; a rebooted
//!   autopilot comes back disarmed, in its boot mode: not fly's to take back)
//! WaitingForAutopilot, after losing the autopilot while Active --heartbeat shows OFFBOARD,
//!   armed--> Active (PX4 kept offboard through the gap)
//!                     --heartbeat shows another mode--> PilotTookOver (PX4 or the pilot left
//!   offboard meanwhile, e.g. its offboard-loss failsafe: fly does not take the vehicle back)
//! ```
//!
//! The autopilot's HEARTBEAT is the truth about the mode; any admitted frame proves it alive
//! ([`AutopilotView::seen_t`]: at 30 % frame loss three heartbeats in a row are lost every
//! ~40 s, the 50 Hz telemetry never for long). A `COMMAND_ACK` that rejects a request is logged
//! and counted against `max_requests`. After `PilotTookOver`, `HandedOver`, `AutopilotRebooted`
//! and `Refused` the machine stays passive (no setpoints, no mode requests): `fly` does not
//! fight the pilot or PX4; restarting `fly` starts the sequence again. If the vehicle is already
//! in OFFBOARD and armed when the first heartbeat arrives (a restart within `COM_OF_LOSS_T`),
//! the machine goes straight to `Active`.
//!
//! Why the hand-over streams: PX4 keeps OFFBOARD engaged and flies the last rate and thrust
//! setpoint until the offboard signal is older than `COM_OF_LOSS_T` (1 s by default); stopping
//! the setpoints at the request would leave the vehicle on a stale command and, if the mode is
//! refused (Hold without a global position, indoors), end in the offboard-loss failsafe. PX4's
//! commander grants AUTO.LOITER only with a global position, POSCTL only with RC (manual
//! control), AUTO.LAND whenever armed, and answers the rest TEMPORARILY_REJECTED.

use crate::mavlink::px4::Px4Mode;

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
    /// s, no admitted frame from the autopilot for this long means it is gone.
    pub heartbeat_timeout: f64,
    /// The mode requested when `fly` hands control back to PX4.
    pub handover_mode: HandoverMode,
    /// s, a hand-over streams setpoints until PX4 shows it has left OFFBOARD, at most this long.
    pub handover_timeout: f64,
    /// The PX4 modes `fly` may take the vehicle over from, and only while PX4 says it is in
    /// the air (`EXTENDED_SYS_STATE`; default Hold and Position). A failsafe mode (RTL, Land)
    /// never: a config naming one is refused.
    pub takeover: super::state::TakeoverModes,
}

impl Default for OffboardConfig {
    fn default() -> Self {
        OffboardConfig {
            arm: false,
            stream_before_switch: 1.5,
            retry_interval: 1.0,
            max_requests: 5,
            heartbeat_timeout: 3.0,
            handover_mode: HandoverMode::Auto,
            handover_timeout: 3.0,
            takeover: super::state::TakeoverModes::default(),
        }
    }
}

/// Where control goes when `fly` gives it up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HandoverMode {
    /// Hold, else Position, else Land: each refusal moves to the next (the modes PX4 grants
    /// with a global position, with RC, always).
    Auto,
    /// AUTO.LOITER only: holds position, needs a global position (GPS) and no RC.
    Hold,
    /// POSCTL only: position mode, for a pilot on the sticks (needs RC).
    Position,
    /// AUTO.LAND only.
    Land,
}

const AUTO_CHAIN: [Px4Mode; 3] = [Px4Mode::HOLD, Px4Mode::POSITION, Px4Mode::LAND];

impl HandoverMode {
    /// The modes requested in turn, each after the refusal of the one before.
    pub fn chain(self) -> &'static [Px4Mode] {
        match self {
            HandoverMode::Auto => &AUTO_CHAIN,
            HandoverMode::Hold => &AUTO_CHAIN[0..1],
            HandoverMode::Position => &AUTO_CHAIN[1..2],
            HandoverMode::Land => &AUTO_CHAIN[2..3],
        }
    }
}

/// Why `fly` hands control back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Why {
    /// A deliberate end (`--duration`, SIGINT, SIGTERM, SIGHUP): the MPC can still fly.
    Stop,
    /// The MPC cannot fly (solver failures or a stale state beyond the fallback).
    CannotFly,
}

/// Where the sequence is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// No autopilot heard yet.
    WaitingForAutopilot,
    /// Waiting for the vehicle to be armed (`arm = false`).
    WaitingForArm,
    /// Streaming setpoints before the mode request (PX4 needs them first).
    Streaming {
        /// s, since when.
        since: f64,
    },
    /// Asking for OFFBOARD.
    Requesting {
        /// s, the last request.
        last: f64,
        /// Requests sent.
        requests: u32,
    },
    /// Asking to arm (`arm = true`).
    Arming {
        /// s, the last request.
        last: f64,
        /// Requests sent.
        requests: u32,
    },
    /// In control: PX4 flies our setpoints.
    Active {
        /// s, since when.
        since: f64,
    },
    /// Giving control back since `at`: setpoints still flow; `step` indexes the hand-over
    /// chain, `requests` of that mode were sent, the last at `last`.
    HandingOver {
        /// Why.
        why: Why,
        /// s, since when.
        at: f64,
        /// s, the last request.
        last: f64,
        /// Requests of this mode sent.
        requests: u32,
        /// The hand-over chain's mode asked for.
        step: usize,
    },
    /// The pilot (or PX4) switched out of OFFBOARD: passive.
    PilotTookOver {
        /// s, when.
        at: f64,
        /// The mode it switched to.
        mode: Px4Mode,
    },
    /// Handed over: passive.
    HandedOver {
        /// s, when.
        at: f64,
    },
    /// The autopilot restarted while fly streamed on its own account.
    AutopilotRebooted {
        /// s, when.
        at: f64,
    },
    /// PX4 refused offboard or arming `max_requests` times: passive.
    Refused {
        /// s, when.
        at: f64,
    },
}

impl Phase {
    /// The log word.
    pub fn name(&self) -> &'static str {
        match self {
            Phase::WaitingForAutopilot => "waiting_for_autopilot",
            Phase::WaitingForArm => "waiting_for_arm",
            Phase::Streaming { .. } => "streaming",
            Phase::Requesting { .. } => "requesting_offboard",
            Phase::Arming { .. } => "arming",
            Phase::Active { .. } => "offboard",
            Phase::HandingOver { why: Why::Stop, .. } => "stopping",
            Phase::HandingOver { why: Why::CannotFly, .. } => "handing_over",
            Phase::PilotTookOver { .. } => "pilot_took_over",
            Phase::HandedOver { .. } => "handed_over",
            Phase::AutopilotRebooted { .. } => "autopilot_rebooted",
            Phase::Refused { .. } => "refused",
        }
    }

    /// No setpoints, no requests: the pilot or PX4 has the vehicle (or it never was fly's).
    pub fn is_passive(&self) -> bool {
        matches!(
            self,
            Phase::WaitingForAutopilot
                | Phase::WaitingForArm
                | Phase::PilotTookOver { .. }
                | Phase::HandedOver { .. }
                | Phase::AutopilotRebooted { .. }
                | Phase::Refused { .. }
        )
    }
}

/// What the autopilot said, as of this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotView {
    /// Its mode.
    pub mode: Px4Mode,
    /// Armed.
    pub armed: bool,
    /// s, when its last heartbeat arrived (the mode's time).
    pub heartbeat_t: f64,
    /// s, when its last admitted frame of any kind arrived (proof of life).
    pub seen_t: f64,
}

/// A command to send this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// DO_SET_MODE to this mode.
    SetMode(Px4Mode),
    /// Arm.
    Arm,
}

/// Which of our requests the autopilot rejected since the last tick (`COMMAND_ACK` addressed to
/// us, result neither ACCEPTED nor IN_PROGRESS).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rejected {
    /// A DO_SET_MODE was refused.
    pub set_mode: bool,
    /// An arm was refused.
    pub arm: bool,
}

/// Something worth a log line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The autopilot was heard.
    AutopilotFound,
    /// No frame from the autopilot for `heartbeat_timeout`: setpoints stopped.
    AutopilotLost,
    /// PX4 shows OFFBOARD on our request: in control.
    OffboardEntered,
    /// The pilot switched to this mode: setpoints stopped.
    PilotTookOver(Px4Mode),
    /// A hand-over began; this mode requested (`None`: PX4 was not in OFFBOARD, nothing to
    /// request). Setpoints go on until PX4 shows it has left OFFBOARD.
    HandoverStarted(Why, Option<Px4Mode>),
    /// PX4 refused `refused`; `next` requested now (the same mode: retried at the retry pace).
    ModeRefused {
        /// The mode refused.
        refused: Px4Mode,
        /// The mode requested now.
        next: Px4Mode,
    },
    /// Done: PX4's heartbeat shows `granted` (not OFFBOARD); `asked` was the last request.
    HandedOver {
        /// Why.
        why: Why,
        /// The mode PX4 shows.
        granted: Px4Mode,
        /// The mode last asked for.
        asked: Option<Px4Mode>,
    },
    /// PX4 did not show a mode other than OFFBOARD within `handover_timeout` (or fell silent):
    /// setpoints stopped.
    HandoverUnconfirmed(Why, Option<Px4Mode>),
    /// The stop was cut short (a second signal) before PX4 showed a mode: setpoints stopped.
    StopCutShort(Option<Px4Mode>),
    /// The autopilot, lost while fly was in control, is back in this mode (not OFFBOARD):
    /// fly stays passive.
    LeftOffboardWhileLost(Px4Mode),
    /// PX4 refused offboard or arming `max_requests` times: passive.
    Refused,
    /// The hover throttle in use, and whether the autopilot gave it (else the config or 0.5).
    HoverThrottle(f64, bool),
    /// The pitot's zero offset and where it comes from, said when decided and when its source
    /// changes (`super::pitot_zero`; `Unknown`: the preview is refused).
    PitotZero(super::pitot_zero::PitotZero),
    /// The pre-flight check of PX4's parameters is done (`super::preflight`): its warnings and
    /// notes; `refused`: `--strict` and warnings, the vehicle is not taken.
    Preflight {
        /// Findings `fly --strict` refuses.
        warnings: u8,
        /// Findings said, never refused.
        notes: u8,
        /// `--strict` and warnings: the vehicle is not taken.
        refused: bool,
    },
    /// The estimator reset its position by this jump (m, NED): the reference moved with it.
    EstimatorReset([f64; 3]),
    /// The autopilot restarted (its clock began again from zero). `true`: fly was streaming on
    /// its own account and stopped (passive for good); `false`: it was passive anyway.
    AutopilotRebooted(bool),
    /// s, the link's typical round trip exceeded `telemetry.max_round_trip`: the hand-over
    /// reported before this began for it (`mavlink::px4::round_trip`).
    LinkTooSlow(f64),
    /// fly does not request OFFBOARD: the takeover rule says why (said when the reason changes).
    TakeoverWaits(super::state::Blocked),
    /// PX4's hover thrust, measured in its hold (`ATTITUDE_TARGET`), flown from now; beside it
    /// PX4's `MPC_THR_HOVER` and the configured value, when known.
    HoverMeasured {
        /// PX4's hover thrust (normalized).
        measured: f64,
        /// PX4's `MPC_THR_HOVER`, if read.
        px4: Option<f64>,
        /// `thrust.hover_throttle`, if set.
        configured: Option<f64>,
    },
    /// PX4 sent `ATTITUDE_TARGET` but held no steady hover within `hover::MAX_WAIT_S`: the
    /// configured or PX4's `MPC_THR_HOVER` is flown (the value).
    HoverNotMeasured(f64),
    /// The estimator reset its heading by this jump (rad): the heading reference moved with it.
    HeadingReset(f64),
}

/// The decision of one tick (`Default`: nothing sent, nothing requested, no event).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Decision {
    /// Send a setpoint this tick.
    pub stream: bool,
    /// The controller's output reaches the vehicle (offboard is active).
    pub in_control: bool,
    /// A command to send this tick.
    pub request: Option<Request>,
    /// What happened, if anything.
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
    /// The mode of the last heartbeat seen by [`Offboard::update`].
    last_mode: Option<Px4Mode>,
    /// The takeover rule says no ([`super::state::Px4State::takeover`]): OFFBOARD is not
    /// requested (the stream goes on).
    blocked: bool,
    /// The mode of our last DO_SET_MODE and when it was sent, until its ack.
    asked: Option<(Px4Mode, f64)>,
    /// The mode PX4 accepted (its matched COMMAND_ACK) and when: PX4's mode from then until a
    /// heartbeat after it shows the mode itself.
    granted: Option<(Px4Mode, f64)>,
}

impl Offboard {
    /// The sequence for `cfg`, before any autopilot is heard.
    pub fn new(cfg: OffboardConfig) -> Offboard {
        Offboard {
            cfg,
            phase: Phase::WaitingForAutopilot,
            lost_in_control: false,
            last_mode: None,
            blocked: false,
            asked: None,
            granted: None,
        }
    }

    /// Whether the takeover rule forbids requesting OFFBOARD now (the loop says, each tick).
    pub fn set_takeover_blocked(&mut self, blocked: bool) {
        self.blocked = blocked;
    }

    /// PX4 accepted our last DO_SET_MODE at `now` (a COMMAND_ACK ACCEPTED addressed to us): it
    /// is in that mode from now, up to a second before its next heartbeat says so.
    pub fn mode_accepted(&mut self, now: f64) {
        if let Some((m, sent)) = self.asked.take() {
            // Never before the request itself (an ack read in the tick that sent it).
            self.granted = Some((m, now.max(sent + 1e-6)));
        }
    }

    /// The view with the acked mode while the heartbeats are older than the ack.
    fn with_granted(&mut self, view: Option<AutopilotView>) -> Option<AutopilotView> {
        let v = view?;
        match self.granted {
            Some((mode, t)) if v.heartbeat_t < t => Some(AutopilotView { mode, heartbeat_t: t, ..v }),
            Some(_) => {
                self.granted = None;
                Some(v)
            }
            None => Some(v),
        }
    }

    /// Remembers the mode a decision at `now` requests (for its ack).
    fn note(&mut self, now: f64, d: Decision) -> Decision {
        if let Some(Request::SetMode(m)) = d.request {
            self.asked = Some((m, now));
        }
        d
    }

    /// Where the sequence is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The mode the hand-over asks for now (`None` outside a hand-over).
    pub fn handover_target(&self) -> Option<Px4Mode> {
        match self.phase {
            Phase::HandingOver { step, .. } => self.cfg.handover_mode.chain().get(step).copied(),
            _ => None,
        }
    }

    fn begin_handover(&mut self, why: Why, now: f64) -> Decision {
        let mut d = Decision::default();
        match self.phase {
            Phase::Active { .. } | Phase::Requesting { .. } | Phase::Arming { .. } => {
                // A mode request only while PX4 is in OFFBOARD: otherwise the request would
                // switch the pilot's own mode.
                let first = self.cfg.handover_mode.chain()[0];
                let ask = self.last_mode.is_some_and(Px4Mode::is_offboard).then_some(first);
                self.phase =
                    Phase::HandingOver { why, at: now, last: now, requests: u32::from(ask.is_some()), step: 0 };
                d.stream = true;
                d.request = ask.map(Request::SetMode);
                d.event = Some(Event::HandoverStarted(why, ask));
            }
            Phase::Streaming { .. } => self.phase = Phase::WaitingForArm,
            _ => {}
        }
        d
    }

    /// Gives control back to PX4 because the loop cannot fly: from `Active`, `Requesting` or
    /// `Arming` to `HandingOver` (a deliberate stop under way stays one); before the switch,
    /// stops streaming. No effect in the passive phases.
    pub fn hand_over(&mut self, now: f64) -> Decision {
        let d = self.begin_handover(Why::CannotFly, now);
        self.note(now, d)
    }

    /// Ends the flight deliberately (the loop can still fly): from `Active`, `Requesting` or
    /// `Arming` to `HandingOver`; before the switch, stops streaming at once (`WaitingForArm`).
    /// No effect in the passive phases or while handing over.
    ///
    /// `autopilot` is the inbox's view now, not the last tick's: a pilot's switch that arrived
    /// within the last period is seen (in control: the pilot took over, nothing is requested;
    /// a request over the pilot's mode would take the vehicle from them). A silent autopilot
    /// (no view, or none within `heartbeat_timeout`) is asked nothing; the next update ends
    /// the stop.
    pub fn stop(&mut self, now: f64, autopilot: Option<AutopilotView>) -> Decision {
        let autopilot = self.with_granted(autopilot);
        let d = self.stop_on(now, autopilot);
        self.note(now, d)
    }

    fn stop_on(&mut self, now: f64, autopilot: Option<AutopilotView>) -> Decision {
        let alive = autopilot.filter(|a| now - a.seen_t.max(a.heartbeat_t) <= self.cfg.heartbeat_timeout);
        let Some(ap) = alive else {
            self.last_mode = None;
            let d = self.begin_handover(Why::Stop, now);
            return Decision { stream: false, ..d };
        };
        self.last_mode = Some(ap.mode);
        if matches!(self.phase, Phase::Active { .. }) && (!ap.mode.is_offboard() || !ap.armed) {
            self.phase = Phase::PilotTookOver { at: now, mode: ap.mode };
            return Decision { event: Some(Event::PilotTookOver(ap.mode)), ..Decision::default() };
        }
        self.begin_handover(Why::Stop, now)
    }

    /// The autopilot restarted (the caller saw its clock begin again): from any phase where fly
    /// streams on its own account (streaming, requesting, arming, in control, handing over) to
    /// `AutopilotRebooted`, setpoints and requests stopped. A rebooted PX4 is disarmed in its
    /// boot mode, with none of the offboard state it had: fly does not take it back (restart
    /// fly to fly again; lost while in control counts as in control). In the other passive
    /// phases only the event.
    pub fn rebooted(&mut self, now: f64) -> Decision {
        let streaming = !self.phase.is_passive() || self.lost_in_control;
        if streaming {
            self.phase = Phase::AutopilotRebooted { at: now };
        }
        self.lost_in_control = false;
        self.last_mode = None;
        Decision { event: Some(Event::AutopilotRebooted(streaming)), ..Decision::default() }
    }

    /// Ends a hand-over at once, before PX4 showed a mode (the user asked twice):
    /// setpoints stop; PX4's offboard-loss failsafe covers a request that did not arrive. No
    /// effect in any other phase.
    pub fn cut_short(&mut self, now: f64) -> Decision {
        let mut d = Decision::default();
        if let Phase::HandingOver { requests, .. } = self.phase {
            let asked = self.handover_target().filter(|_| requests > 0);
            self.phase = Phase::HandedOver { at: now };
            d.event = Some(Event::StopCutShort(asked));
        }
        d
    }

    /// One tick at `now`: the autopilot's latest view (if any), which requests of ours were
    /// rejected since the last tick, and whether the loop has a usable setpoint. A mode PX4
    /// accepted ([`Offboard::mode_accepted`]) stands for the heartbeat until a newer one comes.
    pub fn update(
        &mut self,
        now: f64,
        autopilot: Option<AutopilotView>,
        rejected: Rejected,
        can_stream: bool,
    ) -> Decision {
        let autopilot = self.with_granted(autopilot);
        let d = self.update_on(now, autopilot, rejected, can_stream);
        self.note(now, d)
    }

    fn update_on(
        &mut self,
        now: f64,
        autopilot: Option<AutopilotView>,
        rejected: Rejected,
        can_stream: bool,
    ) -> Decision {
        let cfg = self.cfg;
        let mut d = Decision::default();
        let alive = autopilot.filter(|a| now - a.seen_t.max(a.heartbeat_t) <= cfg.heartbeat_timeout);
        let Some(ap) = alive else {
            if let Phase::HandingOver { why, requests, .. } = self.phase {
                let asked = self.handover_target().filter(|_| requests > 0);
                self.phase = Phase::HandedOver { at: now };
                d.event = Some(Event::HandoverUnconfirmed(why, asked));
            } else if !self.phase.is_passive() || matches!(self.phase, Phase::WaitingForArm) {
                self.lost_in_control = matches!(self.phase, Phase::Active { .. });
                self.phase = Phase::WaitingForAutopilot;
                d.event = Some(Event::AutopilotLost);
            }
            return d;
        };
        self.last_mode = Some(ap.mode);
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
                        if now - since >= cfg.stream_before_switch && !self.blocked {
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
                    } else if self.blocked {
                        // The vehicle landed, or PX4 switched to a mode fly may not take: ask
                        // no more until the rule allows it again.
                    } else if requests >= cfg.max_requests && (rejected.set_mode || due(last)) {
                        self.phase = Phase::Refused { at: now };
                        d.event = Some(Event::Refused);
                        d.stream = false;
                    } else if due(last) {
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
                    } else if requests >= cfg.max_requests && (rejected.arm || due(last)) {
                        self.phase = Phase::Refused { at: now };
                        d.event = Some(Event::Refused);
                        d.stream = false;
                    } else if due(last) {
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
                Phase::HandingOver { why, at, last, requests, step } => {
                    let chain = cfg.handover_mode.chain();
                    let asked = chain[step];
                    if now > at && ap.heartbeat_t > at && !ap.mode.is_offboard() {
                        // Done: PX4 (or the pilot) flies in a mode of its own; nothing more is
                        // requested. Not in the period of the start itself (a reply within it is
                        // read in the next).
                        self.phase = Phase::HandedOver { at: now };
                        let asked = (requests > 0 || step > 0).then_some(asked);
                        d.event = Some(Event::HandedOver { why, granted: ap.mode, asked });
                    } else if now - at >= cfg.handover_timeout {
                        self.phase = Phase::HandedOver { at: now };
                        let asked = (requests > 0 || step > 0).then_some(asked);
                        d.event = Some(Event::HandoverUnconfirmed(why, asked));
                    } else {
                        d.stream = true;
                        d.in_control = can_stream && ap.mode.is_offboard() && ap.armed;
                        if !ap.mode.is_offboard() {
                            // An older heartbeat: wait for one after the start.
                        } else if rejected.set_mode && requests > 0 && step + 1 < chain.len() {
                            let next = chain[step + 1];
                            self.phase = Phase::HandingOver { why, at, last: now, requests: 1, step: step + 1 };
                            d.request = Some(Request::SetMode(next));
                            d.event = Some(Event::ModeRefused { refused: asked, next });
                        } else if requests == 0 || (requests < cfg.max_requests && due(last)) {
                            self.phase = Phase::HandingOver { why, at, last: now, requests: requests + 1, step };
                            d.request = Some(Request::SetMode(asked));
                            if rejected.set_mode {
                                d.event = Some(Event::ModeRefused { refused: asked, next: asked });
                            }
                        } else if rejected.set_mode {
                            d.event = Some(Event::ModeRefused { refused: asked, next: asked });
                        }
                    }
                }
                Phase::PilotTookOver { .. }
                | Phase::HandedOver { .. }
                | Phase::AutopilotRebooted { .. }
                | Phase::Refused { .. } => {}
            }
            return d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NONE: Rejected = Rejected { set_mode: false, arm: false };
    const MODE_REFUSED: Rejected = Rejected { set_mode: true, arm: false };

    fn ap(mode: Px4Mode, armed: bool, t: f64) -> Option<AutopilotView> {
        Some(AutopilotView { mode, armed, heartbeat_t: t, seen_t: t })
    }

    /// In OFFBOARD and armed at t = 0.
    fn active(cfg: OffboardConfig) -> Offboard {
        let mut o = Offboard::new(cfg);
        o.update(0.0, ap(Px4Mode::OFFBOARD, true, 0.0), NONE, true);
        assert!(matches!(o.phase(), Phase::Active { .. }));
        o
    }

    #[test]
    fn streams_before_requesting_and_enters_offboard_from_a_hover() {
        let mut o = Offboard::new(OffboardConfig::default());
        let hold = Px4Mode::HOLD;
        assert!(!o.update(0.0, None, NONE, true).stream);
        let d = o.update(0.1, ap(hold, true, 0.1), NONE, true);
        assert_eq!(d.event, Some(Event::AutopilotFound));
        assert!(d.stream && d.request.is_none());
        // Not before stream_before_switch.
        assert!(o.update(1.5, ap(hold, true, 1.5), NONE, true).request.is_none());
        let d = o.update(1.7, ap(hold, true, 1.7), NONE, true);
        assert_eq!(d.request, Some(Request::SetMode(Px4Mode::OFFBOARD)));
        assert!(d.stream && !d.in_control);
        let d = o.update(1.8, ap(Px4Mode::OFFBOARD, true, 1.8), NONE, true);
        assert_eq!(d.event, Some(Event::OffboardEntered));
        assert!(d.stream && d.in_control);
        // The pilot switches away: no setpoint on that very tick.
        let d = o.update(5.0, ap(Px4Mode::POSITION, true, 5.0), NONE, true);
        assert_eq!(d.event, Some(Event::PilotTookOver(Px4Mode::POSITION)));
        assert!(!d.stream);
        // ... and none later, even if the mode comes back: no fighting.
        assert!(!o.update(6.0, ap(Px4Mode::OFFBOARD, true, 6.0), NONE, true).stream);
    }

    #[test]
    fn a_blocked_takeover_streams_without_requesting_and_an_ack_is_the_mode() {
        let mut o = Offboard::new(OffboardConfig::default());
        let hold = Px4Mode::HOLD;
        o.set_takeover_blocked(true);
        o.update(0.0, ap(hold, true, 0.0), NONE, true);
        for t in [1.0, 2.0, 5.0] {
            let d = o.update(t, ap(hold, true, t), NONE, true);
            assert!(d.stream && d.request.is_none(), "at {t} s: {d:?}");
        }
        o.set_takeover_blocked(false);
        let d = o.update(5.1, ap(hold, true, 5.0), NONE, true);
        assert_eq!(d.request, Some(Request::SetMode(Px4Mode::OFFBOARD)));
        // Blocked again while requesting (the vehicle landed): no more requests.
        o.set_takeover_blocked(true);
        assert!(o.update(7.0, ap(hold, true, 7.0), NONE, true).request.is_none());
        o.set_takeover_blocked(false);
        assert!(o.update(7.1, ap(hold, true, 7.0), NONE, true).request.is_some());
        // PX4 accepts: in control at once, though its heartbeat (7.0 s) still shows Hold.
        o.mode_accepted(7.12);
        let d = o.update(7.13, ap(hold, true, 7.0), NONE, true);
        assert_eq!(d.event, Some(Event::OffboardEntered));
        assert!(d.in_control);
        assert!(o.update(7.5, ap(hold, true, 7.0), NONE, true).in_control, "an older heartbeat is not a takeover");
        // A heartbeat after the ack showing Hold is the pilot's.
        let d = o.update(8.1, ap(hold, true, 8.0), NONE, true);
        assert_eq!(d.event, Some(Event::PilotTookOver(hold)));
        // The hand-over's accepted Hold ends it before the heartbeat.
        let mut o = active(OffboardConfig::default());
        assert_eq!(o.hand_over(1.0).request, Some(Request::SetMode(Px4Mode::HOLD)));
        o.mode_accepted(1.01);
        let d = o.update(1.03, ap(Px4Mode::OFFBOARD, true, 0.9), NONE, false);
        assert_eq!(d.event, Some(Event::HandedOver { why: Why::CannotFly, granted: hold, asked: Some(hold) }));
        // An ack with nothing asked changes nothing.
        let mut o = active(OffboardConfig::default());
        o.mode_accepted(1.0);
        assert!(o.update(1.1, ap(Px4Mode::OFFBOARD, true, 0.5), NONE, true).in_control);
    }

    #[test]
    fn disarmed_waits_unless_arming_is_configured_then_arms_after_the_switch() {
        let mut o = Offboard::new(OffboardConfig::default());
        let pos = Px4Mode::POSITION;
        assert!(!o.update(0.0, ap(pos, false, 0.0), NONE, true).stream);
        assert_eq!(o.phase(), Phase::WaitingForArm);
        let mut o = Offboard::new(OffboardConfig { arm: true, ..OffboardConfig::default() });
        assert!(o.update(0.0, ap(pos, false, 0.0), NONE, true).stream);
        assert_eq!(o.update(2.0, ap(pos, false, 2.0), NONE, true).request, Some(Request::SetMode(Px4Mode::OFFBOARD)));
        assert_eq!(o.update(2.1, ap(Px4Mode::OFFBOARD, false, 2.1), NONE, true).request, Some(Request::Arm));
        // A rejected arm is retried at the retry pace, not on the next tick.
        let arm_refused = Rejected { set_mode: false, arm: true };
        assert!(o.update(2.2, ap(Px4Mode::OFFBOARD, false, 2.2), arm_refused, true).request.is_none());
        assert_eq!(o.update(3.1, ap(Px4Mode::OFFBOARD, false, 3.1), NONE, true).request, Some(Request::Arm));
        assert_eq!(o.update(3.2, ap(Px4Mode::OFFBOARD, true, 3.2), NONE, true).event, Some(Event::OffboardEntered));
    }

    #[test]
    fn a_rejection_is_retried_at_the_retry_pace_and_the_requests_are_bounded() {
        let cfg = OffboardConfig { max_requests: 3, ..OffboardConfig::default() };
        let mut o = Offboard::new(cfg);
        let hold = Px4Mode::HOLD;
        o.update(0.0, ap(hold, true, 0.0), NONE, true);
        assert!(o.update(2.0, ap(hold, true, 2.0), NONE, true).request.is_some());
        // Rejected at once: not requested again before retry_interval (1 s) has passed.
        for t in [2.05, 2.1, 2.5, 2.9] {
            assert!(o.update(t, ap(hold, true, t), MODE_REFUSED, true).request.is_none(), "retried at {t} s");
        }
        assert!(o.update(3.0, ap(hold, true, 3.0), NONE, true).request.is_some());
        assert!(o.update(4.0, ap(hold, true, 4.0), MODE_REFUSED, true).request.is_some());
        assert_eq!(o.update(4.1, ap(hold, true, 4.1), MODE_REFUSED, true).event, Some(Event::Refused));
        assert!(!o.update(9.0, ap(hold, true, 9.0), NONE, true).stream);
    }

    #[test]
    fn any_admitted_frame_keeps_the_autopilot_alive_between_lost_heartbeats() {
        let mut o = active(OffboardConfig::default());
        // Heartbeats lost for 10 s, telemetry arriving: still in control.
        for k in 1..=100 {
            let t = 0.1 * k as f64;
            let view = Some(AutopilotView { mode: Px4Mode::OFFBOARD, armed: true, heartbeat_t: 0.0, seen_t: t - 0.02 });
            let d = o.update(t, view, NONE, true);
            assert!(d.stream && d.in_control && d.event.is_none(), "at {t} s: {d:?}");
        }
        // Nothing at all for heartbeat_timeout: lost.
        let view = Some(AutopilotView { mode: Px4Mode::OFFBOARD, armed: true, heartbeat_t: 0.0, seen_t: 9.98 });
        assert_eq!(o.update(13.0, view, NONE, true).event, Some(Event::AutopilotLost));
    }

    /// PX4's commander indoors without RC (motion capture, no GPS): Hold and Position are
    /// TEMPORARILY_REJECTED, Land granted. The chain moves on at each refusal and the setpoints
    /// flow until PX4's heartbeat shows the granted mode.
    #[test]
    fn auto_handover_moves_down_the_chain_on_refusals_and_streams_until_px4_shows_the_granted_mode() {
        for why in [Why::Stop, Why::CannotFly] {
            let mut o = active(OffboardConfig::default());
            let off = Px4Mode::OFFBOARD;
            let d = if why == Why::Stop { o.stop(1.0, ap(Px4Mode::OFFBOARD, true, 0.9)) } else { o.hand_over(1.0) };
            assert_eq!(d.request, Some(Request::SetMode(Px4Mode::HOLD)));
            assert_eq!(d.event, Some(Event::HandoverStarted(why, Some(Px4Mode::HOLD))));
            assert!(d.stream);
            let d = o.update(1.03, ap(off, true, 0.9), MODE_REFUSED, false);
            assert_eq!(d.request, Some(Request::SetMode(Px4Mode::POSITION)));
            assert_eq!(d.event, Some(Event::ModeRefused { refused: Px4Mode::HOLD, next: Px4Mode::POSITION }));
            assert!(d.stream, "streams while the loop cannot fly (the loop sends the safe setpoint)");
            let d = o.update(1.07, ap(off, true, 0.9), MODE_REFUSED, false);
            assert_eq!(d.request, Some(Request::SetMode(Px4Mode::LAND)));
            assert_eq!(o.handover_target(), Some(Px4Mode::LAND));
            // Land accepted; PX4's next heartbeat comes up to a second later: setpoints go on.
            for k in 0..25 {
                let t = 1.1 + 0.033 * k as f64;
                let d = o.update(t, ap(off, true, 0.9), NONE, false);
                assert!(d.stream && d.request.is_none(), "at {t} s: {d:?}");
            }
            let d = o.update(2.0, ap(Px4Mode::LAND, true, 1.95), NONE, false);
            assert_eq!(d.event, Some(Event::HandedOver { why, granted: Px4Mode::LAND, asked: Some(Px4Mode::LAND) }));
            assert!(!d.stream && matches!(o.phase(), Phase::HandedOver { .. }));
        }
    }

    #[test]
    fn an_explicit_handover_mode_is_retried_at_the_retry_pace_not_replaced() {
        let cfg = OffboardConfig { handover_mode: HandoverMode::Hold, ..OffboardConfig::default() };
        let mut o = active(cfg);
        let off = Px4Mode::OFFBOARD;
        assert_eq!(o.hand_over(1.0).request, Some(Request::SetMode(Px4Mode::HOLD)));
        let d = o.update(1.05, ap(off, true, 1.0), MODE_REFUSED, false);
        assert!(d.request.is_none() && d.stream);
        assert_eq!(d.event, Some(Event::ModeRefused { refused: Px4Mode::HOLD, next: Px4Mode::HOLD }));
        assert_eq!(o.update(2.0, ap(off, true, 1.9), NONE, false).request, Some(Request::SetMode(Px4Mode::HOLD)));
        // Unanswered up to handover_timeout: setpoints stop, PX4's failsafe decides.
        assert!(o.update(3.9, ap(off, true, 3.8), NONE, false).stream);
        let d = o.update(4.0, ap(off, true, 3.9), NONE, false);
        assert_eq!(d.event, Some(Event::HandoverUnconfirmed(Why::CannotFly, Some(Px4Mode::HOLD))));
        assert!(!d.stream);
    }

    /// The outdoor case of the report: Hold granted, then the pilot switches to Position. Today's
    /// machine asked for Hold again; fly must never request a mode once PX4 shows one of its own.
    #[test]
    fn after_the_handover_fly_never_requests_a_mode_again_whatever_the_pilot_selects() {
        let mut o = active(OffboardConfig::default());
        o.hand_over(1.0);
        let d = o.update(1.5, ap(Px4Mode::HOLD, true, 1.4), NONE, false);
        assert!(matches!(d.event, Some(Event::HandedOver { granted: Px4Mode::HOLD, .. })));
        for k in 0..100 {
            let t = 2.0 + 0.1 * k as f64;
            let d = o.update(t, ap(Px4Mode::POSITION, true, t), MODE_REFUSED, true);
            assert!(d.request.is_none() && !d.stream, "at {t} s: {d:?}");
        }
        // The pilot switches during the hand-over: that mode ends it, nothing more requested.
        let mut o = active(OffboardConfig::default());
        o.stop(1.0, ap(Px4Mode::OFFBOARD, true, 0.9));
        let d = o.update(1.2, ap(Px4Mode::POSITION, true, 1.1), NONE, true);
        assert_eq!(
            d.event,
            Some(Event::HandedOver { why: Why::Stop, granted: Px4Mode::POSITION, asked: Some(Px4Mode::HOLD) })
        );
        for t in [2.5, 4.0] {
            assert!(o.update(t, ap(Px4Mode::POSITION, true, t), NONE, true).request.is_none());
        }
    }

    #[test]
    fn a_stop_streams_until_px4_shows_the_handover_mode_or_the_timeout() {
        let mut o = active(OffboardConfig::default());
        let off = Px4Mode::OFFBOARD;
        let d = o.stop(1.0, ap(off, true, 0.9));
        assert_eq!(
            (d.request, d.event),
            (Some(Request::SetMode(Px4Mode::HOLD)), Some(Event::HandoverStarted(Why::Stop, Some(Px4Mode::HOLD))))
        );
        assert_eq!(o.phase().name(), "stopping");
        // PX4 answered within the very period of the request: that period still streams.
        let mut quick = o;
        let d = quick.update(1.0, ap(Px4Mode::HOLD, true, 1.0 + 1e-4), NONE, true);
        assert!(d.stream && d.event.is_none() && quick.phase().name() == "stopping");
        assert!(matches!(
            quick.update(1.1, ap(Px4Mode::HOLD, true, 1.0 + 1e-4), NONE, true).event,
            Some(Event::HandedOver { granted: Px4Mode::HOLD, .. })
        ));
        // A heartbeat older than the request still shows OFFBOARD: keep streaming.
        let d = o.update(1.1, ap(off, true, 0.9), NONE, true);
        assert!(d.stream && d.in_control && d.event.is_none());
        assert!(o.stop(1.1, ap(off, true, 1.0)).request.is_none(), "a second stop changes nothing");
        // Unanswered: repeated after retry_interval.
        assert_eq!(o.update(2.05, ap(off, true, 2.0), NONE, true).request, Some(Request::SetMode(Px4Mode::HOLD)));
        let d = o.update(2.2, ap(Px4Mode::HOLD, true, 2.15), NONE, true);
        assert!(matches!(d.event, Some(Event::HandedOver { granted: Px4Mode::HOLD, .. })));
        assert!(!d.stream && matches!(o.phase(), Phase::HandedOver { .. }));
        assert!(o.update(4.0, ap(off, true, 4.0), NONE, true).request.is_none(), "passive after the stop");

        let mut o = active(OffboardConfig::default());
        o.stop(1.0, ap(Px4Mode::OFFBOARD, true, 0.9));
        assert!(o.update(3.9, ap(off, true, 3.9), NONE, true).stream);
        let d = o.update(4.0, ap(off, true, 4.0), NONE, true);
        assert_eq!(d.event, Some(Event::HandoverUnconfirmed(Why::Stop, Some(Px4Mode::HOLD))));
        assert!(!d.stream);

        // Cut short while stopping: passive at once, nothing more requested; elsewhere no effect.
        let mut o = active(OffboardConfig::default());
        assert_eq!(o.cut_short(0.5).event, None, "not stopping: nothing to cut");
        o.stop(1.0, ap(Px4Mode::OFFBOARD, true, 0.9));
        assert!(o.update(1.1, ap(off, true, 1.1), NONE, true).stream);
        assert_eq!(o.cut_short(1.2).event, Some(Event::StopCutShort(Some(Px4Mode::HOLD))));
        let d = o.update(1.3, ap(off, true, 1.3), NONE, true);
        assert!(!d.stream && d.request.is_none() && matches!(o.phase(), Phase::HandedOver { .. }));
        assert!(o.update(2.5, ap(off, true, 2.5), NONE, true).request.is_none(), "no request after the cut");

        // Before the switch nothing is requested and the stream stops.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::POSITION, true, 0.0), NONE, true);
        assert_eq!(o.stop(0.5, ap(Px4Mode::POSITION, true, 0.0)), Decision::default());
        assert_eq!(o.phase(), Phase::WaitingForArm);
        // While the OFFBOARD request is pending (PX4 still in the pilot's Position): no mode
        // request, which would switch the pilot's mode; the next heartbeat ends it.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::POSITION, true, 0.0), NONE, true);
        o.update(2.0, ap(Px4Mode::POSITION, true, 2.0), NONE, true);
        assert!(matches!(o.phase(), Phase::Requesting { .. }));
        let d = o.stop(2.1, ap(Px4Mode::POSITION, true, 2.0));
        assert_eq!((d.request, d.event), (None, Some(Event::HandoverStarted(Why::Stop, None))));
        let d = o.update(2.2, ap(Px4Mode::POSITION, true, 2.15), NONE, true);
        assert_eq!(d.event, Some(Event::HandedOver { why: Why::Stop, granted: Px4Mode::POSITION, asked: None }));
        assert!(d.request.is_none());
    }

    #[test]
    fn after_losing_the_autopilot_in_control_fly_resumes_only_if_it_is_still_in_offboard() {
        let off = Px4Mode::OFFBOARD;
        let mut o = active(OffboardConfig::default());
        assert_eq!(o.update(3.5, ap(off, true, 0.0), NONE, true).event, Some(Event::AutopilotLost));
        // Back in hold (PX4's offboard-loss failsafe ran meanwhile): passive, nothing requested.
        let mut failsafed = o;
        let d = failsafed.update(5.0, ap(Px4Mode::HOLD, true, 5.0), NONE, true);
        assert_eq!(d.event, Some(Event::LeftOffboardWhileLost(Px4Mode::HOLD)));
        assert!(!d.stream && d.request.is_none());
        for t in [6.0, 8.0, 12.0] {
            let d = failsafed.update(t, ap(Px4Mode::HOLD, true, t), NONE, true);
            assert!(!d.stream && d.request.is_none(), "no offboard request at {t} s");
        }
        // Back still in OFFBOARD and armed: fly flies on.
        let d = o.update(5.0, ap(off, true, 5.0), NONE, true);
        assert!(d.stream && d.in_control && matches!(o.phase(), Phase::Active { .. }));
        // Lost before it ever had control: the sequence starts again as at launch.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::POSITION, true, 0.0), NONE, true);
        o.update(3.5, ap(Px4Mode::POSITION, true, 0.0), NONE, true);
        o.update(5.0, ap(Px4Mode::POSITION, true, 5.0), NONE, true);
        assert!(matches!(o.phase(), Phase::Streaming { .. }));
    }

    /// The pilot's switch arrived in the last period, before the stop: the stop sees it (the
    /// inbox's view, not the last update's) and requests nothing over the pilot's mode.
    #[test]
    fn a_stop_decides_on_the_current_view_and_never_asks_over_the_pilots_new_mode() {
        let mut o = active(OffboardConfig::default());
        assert!(o.update(1.0, ap(Px4Mode::OFFBOARD, true, 1.0), NONE, true).in_control);
        let d = o.stop(1.03, ap(Px4Mode::POSITION, true, 1.02));
        assert_eq!((d.request, d.event), (None, Some(Event::PilotTookOver(Px4Mode::POSITION))));
        assert!(!d.stream && o.phase().is_passive());
        assert_eq!(o.update(1.06, ap(Px4Mode::POSITION, true, 1.02), NONE, true), Decision::default());
        // A silent autopilot is asked nothing.
        let mut o = active(OffboardConfig::default());
        let d = o.stop(5.0, ap(Px4Mode::OFFBOARD, true, 0.0));
        assert!(d.request.is_none() && !d.stream, "{d:?}");
    }

    #[test]
    fn a_reboot_ends_the_flight_passively_and_is_not_a_pilot_takeover() {
        for stopping in [false, true] {
            let mut o = active(OffboardConfig::default());
            if stopping {
                o.stop(1.0, ap(Px4Mode::OFFBOARD, true, 0.9));
            }
            let d = o.rebooted(1.5);
            assert_eq!(d.event, Some(Event::AutopilotRebooted(true)));
            assert!(!d.stream && d.request.is_none());
            assert_eq!(o.phase().name(), "autopilot_rebooted");
            // Back disarmed in Hold: no takeover logged, nothing sent or requested, ever.
            for t in [1.6, 3.0, 10.0] {
                let d = o.update(t, ap(Px4Mode::HOLD, false, t), NONE, true);
                assert_eq!(d, Decision::default(), "at {t} s");
            }
        }
        // Lost while in control, then rebooted: passive too.
        let mut o = active(OffboardConfig::default());
        o.update(3.5, ap(Px4Mode::OFFBOARD, true, 0.0), NONE, true);
        assert_eq!(o.rebooted(4.0).event, Some(Event::AutopilotRebooted(true)));
        assert!(!o.update(4.1, ap(Px4Mode::OFFBOARD, true, 4.1), NONE, true).stream);
        // Before fly ever streamed: only the event; the sequence goes on.
        let mut o = Offboard::new(OffboardConfig::default());
        o.update(0.0, ap(Px4Mode::POSITION, false, 0.0), NONE, true);
        assert_eq!(o.rebooted(1.0).event, Some(Event::AutopilotRebooted(false)));
        assert_eq!(o.phase(), Phase::WaitingForArm);
    }

    #[test]
    fn a_silent_autopilot_stops_the_stream() {
        let mut o = active(OffboardConfig::default());
        assert!(o.update(1.0, ap(Px4Mode::OFFBOARD, true, 0.0), NONE, true).stream);
        let d = o.update(3.5, ap(Px4Mode::OFFBOARD, true, 0.0), NONE, true);
        assert_eq!(d.event, Some(Event::AutopilotLost));
        assert!(!d.stream);
        // Silent during a hand-over: it ends (unconfirmed), setpoints stop.
        let mut o = active(OffboardConfig::default());
        o.hand_over(1.0);
        let d = o.update(3.5, ap(Px4Mode::OFFBOARD, true, 0.4), NONE, false);
        assert_eq!(d.event, Some(Event::HandoverUnconfirmed(Why::CannotFly, Some(Px4Mode::HOLD))));
        assert!(!d.stream && matches!(o.phase(), Phase::HandedOver { .. }));
    }
}
