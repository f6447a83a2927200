//! The flight application: `fly`'s loop ([`Flight`]), its config, its log and its life around
//! the ticks. It joins the link, PX4's side and the control layer; the per-tick rules it flies
//! by are the control layer's ([`crate::control::supervisor`]), shared with the simulator.
//!
//! # What this tree owns
//!
//! - this module: [`Flight`], one tick per model period;
//! - [`config`]: the `fly` config file; [`log`]: the CSV flight log and its writer thread;
//! - [`gcs_report`]: fly's events as STATUSTEXT and its state as NAMED_VALUE_FLOAT;
//! - [`report`]: each tick's report, the flight's counters;
//! - [`text`]: what `fly` says to its user (event sentences, the status line, the summary);
//! - [`lifecycle`]: the loop at the model's rate and why it stopped, the deliberate stop, the
//!   in-control marker, the signing timestamp across restarts;
//! - [`pitot_reader`]: the companion's own pitot on a thread of its own;
//! - [`work_clock`]: the clock the deadline monitor measures with.
//!
//! # One tick
//!
//! One tick per model period (`Ts`), each step a method of [`Flight`], in this order:
//!
//! ```text
//! 1. snapshot:      lock the inbox: copy telemetry, mode and acks; state estimate (staleness
//!                   check); drain the pitot queue into the wind pipeline (the estimate's attitude);
//!                   the autopilot's clock restarted (the clock map reset): it rebooted, the
//!                   flight ends passively (`AutopilotRebooted`, nothing stepped or sent)
//! 2. read_acks:     refusals of our DO_SET_MODE / ARM (acks addressed to our ids only)
//! 3. read_hover_throttle: PX4's MPC_THR_HOVER until known; read_params: the pre-flight check's
//!                   parameters (`px4::preflight`), then the pitot's zero (`px4::pitot_zero`;
//!                   none: no preview); under `--strict` nothing is flown before the check, nor
//!                   after a warning
//!                   measure_hover: PX4's own hover thrust in its hold (ATTITUDE_TARGET);
//!                   takeover_rule: OFFBOARD only in the air, from `offboard.takeover`'s
//!                   modes, on an estimate EKF2 vouches for
//! 4. feedback:      MPC step with the new state and the preview (degraded -> zero preview);
//!                   solver failure or stale state -> the shifted previous solution, at most
//!                   `max_fallback_steps` periods
//! 5. decide:        offboard state machine (mode, liveness, acks) -> stream? in control?
//!                   request? No input while streaming on our account -> hand over
//! 6. send_setpoint: SET_ATTITUDE_TARGET: rates + normalized thrust from the MPC, or, handing
//!                   over without a plan, level attitude at hover thrust
//! 7. prepare_next:  preparation for the next period (RTI split; see `prepare`)
//! 8. send_requests: mode, arm, message intervals, 1 Hz HEARTBEAT
//! 9. write_log:     the log row; the deadline monitor counts overruns; the event's STATUSTEXT
//!                   and the 2 Hz NAMED_VALUE_FLOATs for a ground station ([`gcs_report`])
//! ```
//!
//! The reference is the position (and heading) where offboard is entered, plus the configured
//! offset; before that it follows the vehicle, so the setpoints streamed before the switch hold
//! the current position. The deadline monitor counts ticks whose work from the state snapshot to
//! the setpoint took more than `deadline` of the period, and ticks that started a period late
//! (the schedule then skips ahead instead of bursting). Nothing in a tick allocates.
//!
//! [`run`] ends on `--duration` or on a stop signal (an atomic the caller's signal handler sets,
//! read once per period): [`Flight::stop`] requests `handover_mode` and the ticks go on,
//! setpoints included, until PX4 shows it has left OFFBOARD or `handover_timeout` passes.

pub mod config;
pub mod fifo;
pub mod gcs_report;
pub mod lifecycle;
pub mod log;
pub mod pitot_reader;
pub mod report;
mod snapshot;
mod takeover;
pub mod text;
pub mod work_clock;

pub use lifecycle::{StopCause, inbox_handler, run};
pub use pitot_reader::spawn_pitot_reader;
pub use report::{FlightStats, SetpointKind, TickReport, preview_name};
pub use work_clock::{MonotonicClock, SteppedClock, WorkClock};

use crate::control::Controller;
use crate::control::disturbance::DisturbanceSettings;
use crate::control::supervisor::{HandOver, Rti, Supervisor, TickMode};
use crate::mavlink::link::Link;
use crate::mavlink::px4::estimate::{NoState, Px4Estimate};
use crate::mavlink::px4::inbox::{ACK_RING, Ack, Arrivals, HOVER_PARAM, Inbox, PitotWire};
use crate::mavlink::px4::offboard::{Decision, Event, Offboard, Phase, Rejected};
use crate::mavlink::px4::pitot_zero::PitotZero;
use crate::mavlink::px4::preflight::{self, Check, ParamReads};
use crate::mavlink::px4::requests::{self, ParamRead, ParamRequest, StreamRequests, StreamWants};
use crate::mavlink::px4::round_trip::RoundTrip;
use crate::mavlink::px4::setpoint::{RateSetpoint, ThrustModel};
use crate::wind::{Pipeline, PreviewStatus};
use config::FlyConfig;
use log::{LogQueue, Px4Columns};
use mpc_generated::generated::TS;
use mpc_generated::{N, NU, NX, Params};
use report::NO_PREVIEW;
use snapshot::Snapshot;
use std::sync::Mutex;

/// The feedback step's result.
struct Feedback {
    /// The input to send (`None`: no state to act on, or the fallback is used up).
    u: Option<[f64; NU]>,
    solve_us: f64,
    solver_status: &'static str,
    fallback_steps: usize,
    qp_iterations: usize,
}

impl Feedback {
    fn none() -> Feedback {
        Feedback { u: None, solve_us: f64::NAN, solver_status: "none", fallback_steps: 0, qp_iterations: 0 }
    }
}

/// The loop's state between ticks.
pub struct Flight {
    cfg: FlyConfig,
    params: Params,
    weight: f64,
    thrust: ThrustModel,
    /// PX4's `MPC_THR_HOVER`, until known (settled at once when configured).
    hover: ParamRequest,
    /// The pre-flight check's parameters (`SENS_DPRES_OFF` among them), each read until it
    /// arrives or its requests run out.
    param_reads: ParamReads,
    /// The pre-flight check, once every read settled.
    check: Option<Check>,
    /// `fly --strict`: no flight before the check, none after a warning; fly's serial baud.
    strict: bool,
    serial_baud: Option<u32>,
    /// The pitot zero last said (its kind), and whether the preview is refused for want of one.
    zero_said: Option<u8>,
    zero_refused: bool,
    /// A parameter event (hover, check, zero) that met an offboard event: the next tick's.
    param_event: Option<Event>,
    /// STATUSTEXT and NAMED_VALUE_FLOAT for a ground station.
    ground_station: gcs_report::GroundStation,
    controller: Controller,
    pipeline: Option<Pipeline>,
    offboard: Offboard,
    /// The per-tick rules: the reference, estimator resets, the heading, the QP's time budget,
    /// deadline misses, the hand-over for a slow loop or link.
    supervisor: Supervisor,
    /// rad, the last estimated heading (the level setpoint's).
    heading: f64,
    /// An event of a step before the offboard decision, reported with this tick's.
    pending_event: Option<Event>,
    preview: [f64; N + 1],
    acks_seen: u64,
    acks: [Ack; ACK_RING],
    next_heartbeat: f64,
    /// The telemetry rates asked for.
    streams: StreamRequests,
    log: Option<LogQueue>,
    work_clock: Box<dyn WorkClock>,
    /// The clock map's restarts already acted on.
    clock_resets_seen: u64,
    /// `TIMESYNC` requests and the round trips they measured (`max_round_trip`).
    round_trip: RoundTrip,
    /// The takeover rule and the hover measurement ([`takeover`]).
    takeover: takeover::Takeover,
    /// The flight's counters so far.
    pub stats: FlightStats,
}

impl Flight {
    /// The loop for `cfg` and the model's `params` (without rotor drag unless `control.rotor_drag`), the wind `pipeline` (`None`: no pitot) and the flight `log` (`None`: none kept).
    pub fn new(cfg: FlyConfig, params: Params, pipeline: Option<Pipeline>, log: Option<LogQueue>) -> Flight {
        let params = if cfg.control.rotor_drag { params } else { params.without_rotor_drag() };
        let offboard = Offboard::new(cfg.offboard);
        let hover = mpc_generated::u_hover(&params);
        Flight {
            weight: hover[0],
            thrust: cfg.thrust.model(ThrustModel::default().hover_throttle),
            hover: ParamRequest::new(
                HOVER_PARAM,
                cfg.thrust.hover_throttle.is_none(),
                cfg.offboard.max_requests,
                cfg.offboard.retry_interval,
            ),
            param_reads: ParamReads::new(cfg.offboard.max_requests, cfg.offboard.retry_interval),
            check: None,
            strict: false,
            serial_baud: None,
            zero_said: None,
            zero_refused: cfg.telemetry.pitot.from_px4(),
            param_event: None,
            ground_station: Default::default(),
            controller: {
                let mut c = Controller::new(params, [0.0; NX]);
                c.set_max_fallback_steps(cfg.control.max_fallback_steps as usize);
                if cfg.control.integral {
                    c.set_integral(Some(DisturbanceSettings {
                        time_constant: cfg.control.integral_time_constant,
                        ..DisturbanceSettings::DEFAULT
                    }));
                }
                c
            },
            params,
            pipeline,
            offboard,
            supervisor: Supervisor::new(cfg.supervisor_settings()),
            heading: 0.0,
            pending_event: None,
            preview: [0.0; N + 1],
            acks_seen: 0,
            acks: [Ack::default(); ACK_RING],
            next_heartbeat: 0.0,
            streams: StreamRequests::new(
                StreamWants {
                    state_source: cfg.telemetry.state_source,
                    state_rate_hz: cfg.telemetry.state_rate_hz,
                    pitot: cfg.telemetry.pitot.px4_wanted(),
                    pitot_rate_hz: cfg.telemetry.pitot_rate_hz,
                },
                cfg.offboard.max_requests,
                cfg.offboard.retry_interval,
            ),
            log,
            work_clock: Box::new(MonotonicClock::default()),
            clock_resets_seen: 0,
            round_trip: RoundTrip::new((cfg.companion.system_id, cfg.companion.component_id)),
            takeover: Default::default(),
            stats: FlightStats::default(),
            cfg,
        }
    }

    /// `fly --strict` (`strict`): the vehicle is not taken before the pre-flight check, nor at
    /// all after one of its warnings ([`Flight::refused`]); `serial_baud`: fly's own serial
    /// line, for a `MAV_x_RATE` of 0.
    pub fn set_preflight(&mut self, strict: bool, serial_baud: Option<u32>) {
        self.strict = strict;
        self.serial_baud = serial_baud;
    }

    /// The pre-flight check, once done.
    pub fn preflight(&self) -> Option<&Check> {
        self.check.as_ref()
    }

    /// `--strict` and the check warned: the flight ends without taking the vehicle.
    pub fn refused(&self) -> bool {
        self.strict && self.check.is_some_and(|c| c.count(preflight::Level::Warn) > 0)
    }

    /// The MPC may fly: the hover throttle known and, under `--strict`, the check passed.
    fn ready(&self) -> bool {
        self.hover.settled() && (!self.strict || self.check.is_some_and(|c| c.count(preflight::Level::Warn) == 0))
    }

    /// The clock the deadline monitor reads (lockstep tests inject one).
    pub fn set_work_clock(&mut self, clock: Box<dyn WorkClock>) {
        self.work_clock = clock;
    }

    /// Where the offboard sequence is.
    pub fn phase(&self) -> Phase {
        self.offboard.phase()
    }

    /// The model parameters the MPC flies.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// One control period at `now` (s since start): the steps below, in this order.
    pub fn tick(&mut self, now: f64, link: &Link, inbox: &Mutex<Inbox>) -> TickReport {
        self.stats.ticks += 1;
        let tick_start = self.work_clock.now();
        let Some(snap) = self.snapshot(now, inbox) else {
            return self.idle_report(now);
        };
        let rejected = self.read_acks(now, snap.n_acks);
        let target = link.autopilot().unwrap_or((1, 1));
        // One parameter event a tick: the check's and the zero's wait for a tick without the
        // hover's; one that met an offboard event waits for the next tick.
        let hover_event = match self.param_event.take() {
            Some(e) => Some(e),
            None => match self.read_hover_throttle(now, link, target, &snap) {
                Some(e) => Some(e),
                None => self.read_params(now, link, target, &snap),
            },
        };
        // An autopilot reboot (its clock restarted: the map reset) ends the flight before
        // anything is stepped or sent on the old view.
        let reboot = (snap.clock_resets > self.clock_resets_seen).then(|| {
            self.clock_resets_seen = snap.clock_resets;
            self.offboard.rebooted(now)
        });
        self.measure_hover(&snap);
        self.takeover_rule(now, &snap);
        let passive = self.offboard.phase().is_passive();
        let ready = self.ready();
        let fb = if !passive && ready { self.feedback(&snap.estimate, tick_start) } else { Feedback::none() };
        let mut d = self.decide(now, &snap, rejected, fb.u.is_some(), passive);
        if let Some(r) = reboot {
            d.event = r.event.or(d.event);
        }
        let (setpoint, kind) = self.send_setpoint(now, link, target, &d, fb.u);
        if d.in_control {
            self.stats.in_control_ticks += 1;
        }
        let work = self.work_clock.now() - tick_start;
        let deadline_miss = work > self.supervisor.deadline_s();
        self.stats.deadline_misses += u64::from(deadline_miss);
        self.supervisor.record_deadline(deadline_miss);
        let (preview_status, prepare_us) =
            if !passive && ready { self.prepare_next(now) } else { (NO_PREVIEW, f64::NAN) };
        let forwarded_sent = self.send_requests(now, link, target, &d, &snap.arrivals, snap.pitot_wire);
        let tau = self.pipeline.as_ref().map_or(f64::NAN, Pipeline::tau);
        let report = TickReport {
            t: now,
            phase: self.offboard.phase(),
            mode: snap.autopilot.map(|a| a.mode),
            armed: snap.autopilot.is_some_and(|a| a.armed),
            state: snap.estimate.ok(),
            xref: *self.supervisor.reference(),
            setpoint,
            setpoint_kind: kind,
            u: fb.u.unwrap_or([f64::NAN; NU]),
            preview: preview_status,
            preview_w0: self.preview[0],
            tau,
            solve_us: fb.solve_us,
            prepare_us,
            // An event of an earlier step waits for a tick without one of its own.
            event: match d.event {
                Some(e) => {
                    self.param_event = hover_event;
                    Some(e)
                }
                None => hover_event.or_else(|| self.pending_event.take()).or_else(|| self.dequeue()),
            },
            link_loss: snap.sequence.loss(),
            qp_iterations: fb.qp_iterations,
            round_trip: self.round_trip.typical().unwrap_or(f64::NAN),
        };
        self.ground_station.report(link, &report, fb.solver_status, forwarded_sent);
        self.stats.gcs_texts = self.ground_station.texts;
        self.stats.gcs_texts_dropped = self.ground_station.texts_dropped;
        if let Some(log) = &mut self.log {
            let xref = self.supervisor.reference();
            let mut row = report.row(
                xref,
                self.pipeline.as_ref(),
                self.preview[0],
                fb.solver_status,
                fb.fallback_steps,
                deadline_miss,
            );
            let clock = &snap.clock;
            row.px4 = Px4Columns {
                px4_time_boot_ms: clock.offset().map_or(f64::NAN, |o| (now - o) / clock.rate() * 1e3),
                clock_offset: clock.offset().unwrap_or(f64::NAN),
                preflight_warnings: self.check.map_or(-1, |c| c.count(preflight::Level::Warn) as i32),
                hover_thrust: self.thrust.hover_throttle,
                hover_disagreement: self.takeover.hover_disagreement.unwrap_or(f64::NAN),
            };
            if self.zero_refused && self.pipeline.is_some() {
                row.preview_status = "no_zero";
            }
            log.push(row, report.event.is_some());
            self.stats.log_drops = log.drops();
        }
        report
    }

    /// Step 3: PX4's `MPC_THR_HOVER`, asked for at the retry pace until it arrives or the
    /// requests run out (then the config's or 0.5).
    fn read_hover_throttle(&mut self, now: f64, link: &Link, target: (u8, u8), snap: &Snapshot) -> Option<Event> {
        match self.hover.poll(now, snap.hover_param, snap.autopilot.is_some(), link, target)? {
            ParamRead::Arrived(h) => Some(self.hover_param_arrived(h)),
            ParamRead::GaveUp => Some(Event::HoverThrottle(self.thrust.hover_throttle, false)),
        }
    }

    /// Step 3b: PX4's parameters of the pre-flight check, `SENS_DPRES_OFF` among them, each
    /// read as `MPC_THR_HOVER` is; once every read settled, the check ([`preflight::check`]);
    /// then the pitot's zero ([`PitotZero`]), said whenever its source changes, and the preview
    /// refused without one.
    fn read_params(&mut self, now: f64, link: &Link, target: (u8, u8), snap: &Snapshot) -> Option<Event> {
        if self.check.is_none() && self.param_reads.poll(now, &snap.px4_params, snap.autopilot.is_some(), link, target)
        {
            let c = preflight::check(&snap.px4_params, &self.preflight_context(snap.pitot_wire));
            self.check = Some(c);
            let warnings = c.count(preflight::Level::Warn).min(255) as u8;
            return Some(Event::Preflight {
                warnings,
                notes: c.count(preflight::Level::Note).min(255) as u8,
                refused: self.strict && warnings > 0,
            });
        }
        if !self.cfg.telemetry.pitot.from_px4() {
            return None;
        }
        let asked_done = self.check.is_some() || !self.cfg.telemetry.px4_offset_wanted();
        let zero = PitotZero::of(&snap.pitot_in, asked_done, snap.autopilot.map(|a| a.armed));
        self.zero_refused = !zero.is_some_and(PitotZero::known);
        let z = zero?;
        if self.zero_said == Some(z.kind()) {
            return None;
        }
        self.zero_said = Some(z.kind());
        Some(Event::PitotZero(z))
    }

    /// What the check weighs PX4's values against.
    fn preflight_context(&self, wire: Option<PitotWire>) -> preflight::Context {
        use crate::mavlink::px4::estimate::StateSource;
        let t = &self.cfg.telemetry;
        let pitot_on_px4 = t.pitot.from_px4();
        let highres = t.pitot == config::PitotSource::HighresImu || wire == Some(PitotWire::HighresImu);
        preflight::Context {
            thrust_curve: self.cfg.thrust.curve,
            hover_configured: self.cfg.thrust.hover_throttle.is_some(),
            pitot_on_px4,
            requested: preflight::requested_bytes_per_s(
                t.state_source == StateSource::Odometry,
                t.state_rate_hz,
                pitot_on_px4.then_some((highres, t.pitot_rate_hz)),
                self.cfg.signing.is_some(),
            ),
            serial_baud: self.serial_baud,
        }
    }

    /// Step 4: the MPC's feedback on the preparation made after the last send. Without a fresh
    /// state the step fails as a non-finite state does, so the controller's fallback (the
    /// shifted previous solution, then hand-over) covers a stale estimate too, in every phase
    /// where fly streams on its own account (requesting, arming, in control, handing over).
    ///
    /// The deadline: the QP's iterations are capped by the time left of `deadline` of the period
    /// since `tick_start` (at the learnt cost of one iteration); with no time for one, the step
    /// is cut (not run) and the fallback flies. Both are counted as `deadline_cuts`.
    fn feedback(&mut self, estimate: &Result<Px4Estimate, NoState>, tick_start: f64) -> Feedback {
        let phase = self.offboard.phase();
        // The reference holds from offboard entry until the flight ends.
        let holds_reference = matches!(phase, Phase::Active { .. } | Phase::HandingOver { .. });
        let on_our_account = holds_reference || matches!(phase, Phase::Requesting { .. } | Phase::Arming { .. });
        let mode = TickMode { holds_reference, on_our_account };
        let sample = estimate.as_ref().ok().map(Px4Estimate::sample);
        let (x, state) = self.supervisor.state(&mut self.controller, sample.as_ref(), mode, Rti::Split(&self.preview));
        self.stats.stale_ticks += u64::from(state.stale);
        if let Some(jump) = state.reanchored {
            self.stats.estimator_resets += 1;
            self.pending_event = Some(Event::EstimatorReset(jump));
        }
        if let Some(dpsi) = state.heading_reset {
            self.stats.heading_resets += 1;
            self.enqueue(Event::HeadingReset(dpsi));
        }
        let Some(x) = x else {
            return Feedback::none();
        };
        let t0 = self.work_clock.now();
        let left = self.supervisor.deadline_s() - (t0 - tick_start);
        let fresh = estimate.is_ok();
        let step = self.supervisor.solve(&mut self.controller, &x, fresh, left, mode, Rti::Split(&self.preview));
        let solve_s = self.work_clock.now() - t0;
        self.supervisor.learn(solve_s, &step);
        let (out, cut) = (step.out, step.cut);
        self.stats.deadline_cuts += u64::from(cut);
        let solve_us = solve_s * 1e6;
        if out.fallback {
            self.stats.solver_failures += u64::from(estimate.is_ok() && !cut);
            self.stats.fallback_ticks += u64::from(!out.hand_over);
        }
        Feedback {
            u: (!out.hand_over).then_some(out.u),
            solve_us,
            solver_status: if cut {
                "deadline_cut"
            } else if estimate.is_ok() {
                out.report.status.as_str()
            } else {
                "stale_state"
            },
            fallback_steps: out.consecutive_failures,
            qp_iterations: out.report.qp_iterations,
        }
    }

    /// Step 5: the offboard decision; a loop that cannot fly (no input) while streaming on its
    /// own account hands over.
    fn decide(&mut self, now: f64, snap: &Snapshot, rejected: Rejected, have_u: bool, passive: bool) -> Decision {
        let mut d = self.offboard.update(now, snap.autopilot, rejected, have_u);
        let on_our_account =
            matches!(self.offboard.phase(), Phase::Active { .. } | Phase::Requesting { .. } | Phase::Arming { .. });
        // The link's round trip, once two answers came back (an autopilot that does not answer
        // TIMESYNC is flown as before).
        let rtt = self.round_trip.typical().filter(|_| self.round_trip.count() >= 2);
        if !passive
            && on_our_account
            && self.ready()
            && let Some(why) = self.supervisor.hand_over(have_u, rtt)
        {
            let h = self.offboard.hand_over(now);
            self.stats.handovers += 1;
            match why {
                HandOver::NoInput => {}
                HandOver::DeadlineMisses => self.stats.deadline_handovers += 1,
                HandOver::LinkTooSlow(r) => {
                    self.stats.latency_handovers += 1;
                    self.pending_event = Some(Event::LinkTooSlow(r));
                }
            }
            d = Decision { event: h.event.or(d.event), request: h.request, stream: h.stream, in_control: false };
        }
        if matches!(d.event, Some(Event::OffboardEntered))
            && let Ok(s) = &snap.estimate
        {
            self.supervisor.anchor(&mut self.controller, &s.sample());
        }
        d
    }

    /// Step 6: the setpoint, if the machine streams: the MPC's input while it has one; during a
    /// hand-over without one, level attitude at the heading with hover thrust.
    fn send_setpoint(
        &mut self,
        now: f64,
        link: &Link,
        target: (u8, u8),
        d: &Decision,
        u: Option<[f64; NU]>,
    ) -> (Option<RateSetpoint>, SetpointKind) {
        if !d.stream {
            return (None, SetpointKind::None);
        }
        let time_boot_ms = (now * 1e3) as u32;
        if let Some(u) = u {
            let sp = RateSetpoint::from_input(&u, &self.thrust, self.weight);
            requests::send(link, &sp.message(time_boot_ms, target));
            self.stats.setpoints_sent += 1;
            return (Some(sp), SetpointKind::Mpc);
        }
        if matches!(self.offboard.phase(), Phase::HandingOver { .. }) {
            let thrust = self.thrust.hover_throttle.clamp(self.thrust.min, self.thrust.max);
            requests::send(
                link,
                &crate::mavlink::px4::setpoint::level_message(self.heading, thrust, time_boot_ms, target),
            );
            self.stats.setpoints_sent += 1;
            self.stats.level_setpoints += 1;
            return (Some(RateSetpoint { rates: [0.0; 3], thrust }), SetpointKind::Level);
        }
        (None, SetpointKind::None)
    }

    /// Step 7: preparation for the next period, off the latency path: the preview at the next
    /// tick's time (its samples are the ones in B now; eq. 9 holds the newest beyond).
    fn prepare_next(&mut self, now: f64) -> (PreviewStatus, f64) {
        let t0 = self.work_clock.now();
        let status = self.fill_preview(now + TS);
        let _ = self.controller.prepare(&self.preview);
        (status, (self.work_clock.now() - t0) * 1e6)
    }

    /// Step 8: the mode or arm request of this tick, the 1 Hz heartbeat, the telemetry rates;
    /// whether it sent a message PX4 forwards to the ground station (the heartbeat, a TIMESYNC:
    /// [`gcs_report`] sends nothing beside one).
    fn send_requests(
        &mut self,
        now: f64,
        link: &Link,
        target: (u8, u8),
        d: &Decision,
        arrivals: &Arrivals,
        pitot_wire: Option<PitotWire>,
    ) -> bool {
        let mut forwarded = false;
        if let Some(r) = d.request {
            requests::mode_request(link, target, r);
        }
        if now >= self.next_heartbeat {
            requests::heartbeat(link);
            self.next_heartbeat = now + 1.0;
            forwarded = true;
        }
        if link.autopilot().is_some() {
            self.streams.send(now, link, target, arrivals, pitot_wire);
            if let Some(ts1) = self.round_trip.request(now) {
                requests::timesync(link, target, ts1);
                forwarded = true;
            }
        }
        forwarded
    }

    /// The report of a tick that did nothing at `now`.
    fn idle_report(&self, now: f64) -> TickReport {
        let round_trip = self.round_trip.typical().unwrap_or(f64::NAN);
        TickReport::idle(now, self.offboard.phase(), *self.supervisor.reference(), round_trip)
    }

    fn fill_preview(&mut self, now: f64) -> PreviewStatus {
        let status = match (&self.pipeline, self.cfg.control.wind_preview) {
            (Some(p), true) if !self.zero_refused => p.preview(now, TS, &mut self.preview),
            _ => {
                self.preview = [0.0; N + 1];
                PreviewStatus::Degraded(crate::wind::DegradedReason::NoData)
            }
        };
        if !status.is_good() {
            self.stats.degraded_preview_ticks += 1;
        }
        status
    }
}
