//! The control loop of `fly`: one tick per model period (`Ts`), each step a method of
//! [`Flight`], in this order:
//!
//! ```text
//! 1. snapshot:      lock the inbox: copy telemetry, mode and acks; state estimate (staleness
//!                   check); drain the pitot queue into the wind pipeline (the estimate's attitude);
//!                   the autopilot's clock restarted (the clock map reset): it rebooted, the
//!                   flight ends passively (`AutopilotRebooted`, nothing stepped or sent)
//! 2. read_acks:     refusals of our DO_SET_MODE / ARM (acks addressed to our ids only)
//! 3. read_hover_throttle: PX4's MPC_THR_HOVER until known
//! 4. feedback:      MPC step with the new state and the preview (degraded -> zero preview);
//!                   solver failure or stale state -> the shifted previous solution, at most
//!                   `max_fallback_steps` periods
//! 5. decide:        offboard state machine (mode, liveness, acks) -> stream? in control?
//!                   request? No input while streaming on our account -> hand over
//! 6. send_setpoint: SET_ATTITUDE_TARGET: rates + normalized thrust from the MPC, or, handing
//!                   over without a plan, level attitude at hover thrust
//! 7. prepare_next:  preparation for the next period (RTI split; see `prepare`)
//! 8. send_requests: mode, arm, message intervals, 1 Hz HEARTBEAT
//! 9. write_log:     the log row; the deadline monitor counts overruns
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
pub mod log;

use crate::control::Controller;
use crate::control::disturbance::DisturbanceSettings;
use crate::control::supervisor::{HandOver, Rti, Supervisor, TickMode};
use crate::mavlink::flight::config::{FlyConfig, PitotSource};
use crate::mavlink::flight::log::{LogQueue, Row};
use crate::mavlink::link::{Link, LinkStats};
use crate::mavlink::px4::estimate::{NoState, StateEstimate};
use crate::mavlink::px4::inbox::{ACK_RING, Ack, Arrivals, Inbox, PitotWire, Sequence};
use crate::mavlink::px4::offboard::{AutopilotView, Decision, Event, Offboard, Phase, Rejected, Request};
use crate::mavlink::px4::round_trip::RoundTrip;
use crate::mavlink::px4::setpoint::{RateSetpoint, ThrustModel};
use crate::mavlink::px4::{self, Px4Mode};
use crate::wind::{Attitude, Pipeline, PressureSource, PreviewStatus};
use ::mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    PARAM_REQUEST_READ_DATA, TIMESYNC_DATA,
};
use mpc_generated::generated::TS;
use mpc_generated::{N, NU, NX, Params};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// MAVLink message ids the loop asks for.
pub const MSG_ODOMETRY: u32 = 331;
pub const MSG_LOCAL_POSITION_NED: u32 = 32;
pub const MSG_ATTITUDE_QUATERNION: u32 = 31;
pub const MSG_SCALED_PRESSURE: u32 = 29;
pub const MSG_HIGHRES_IMU: u32 = <::mavlink::dialects::common::HIGHRES_IMU_DATA as ::mavlink::MessageData>::ID;

/// Counters over the flight.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlightStats {
    pub ticks: u64,
    pub setpoints_sent: u64,
    pub in_control_ticks: u64,
    pub solver_failures: u64,
    pub stale_ticks: u64,
    pub fallback_ticks: u64,
    pub degraded_preview_ticks: u64,
    pub deadline_misses: u64,
    /// Feedback steps cut for the deadline: skipped (no time left for one QP iteration) or
    /// stopped at the iteration cap the time left allowed; the fallback flew instead.
    pub deadline_cuts: u64,
    /// Hand-overs after `max_deadline_misses` misses in a row.
    pub deadline_handovers: u64,
    pub late_ticks: u64,
    pub handovers: u64,
    /// Our mode and arm requests the autopilot refused (acks addressed to us).
    pub rejected_acks: u64,
    /// Level-attitude hover setpoints sent during a hand-over (the MPC's plan used up).
    pub level_setpoints: u64,
    /// Log rows dropped because the writer thread fell behind (the queue was full).
    pub log_drops: u64,
    /// Log rows the writer could not write (a failed write: a full disk), known at the close.
    pub log_lost: u64,
    /// Estimator resets followed by moving the reference.
    pub estimator_resets: u64,
    /// Hand-overs because the link's round trip exceeded `max_round_trip`.
    pub latency_handovers: u64,
}

/// What one tick sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointKind {
    None,
    /// The MPC's rates and thrust (or its shifted previous solution).
    Mpc,
    /// Level attitude at the heading, hover thrust (a hand-over without a plan).
    Level,
}

impl SetpointKind {
    pub fn name(self) -> &'static str {
        match self {
            SetpointKind::None => "none",
            SetpointKind::Mpc => "mpc",
            SetpointKind::Level => "level",
        }
    }
}

const NO_PREVIEW: PreviewStatus = PreviewStatus::Degraded(crate::wind::DegradedReason::NoData);

/// The clock the deadline monitor measures a tick's work with (s, monotonic, any origin). The
/// default is the machine's monotonic clock; lockstep tests inject one that makes a step look
/// slow. Read a few times a tick: it must not allocate or block.
pub trait WorkClock: Send {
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

/// The inbox as one tick sees it.
struct Snapshot {
    estimate: Result<StateEstimate, NoState>,
    autopilot: Option<AutopilotView>,
    arrivals: Arrivals,
    /// The message the pitot readings come from, once chosen.
    pitot_wire: Option<PitotWire>,
    n_acks: usize,
    hover_param: Option<f64>,
    pitot_offset: Option<f64>,
    tare: f64,
    sequence: Sequence,
    /// Restarts of the autopilot's clock the clock map has seen.
    clock_resets: u64,
}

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

/// What one tick did (for the status line and tests).
#[derive(Debug, Clone, Copy)]
pub struct TickReport {
    pub t: f64,
    pub phase: Phase,
    pub mode: Option<Px4Mode>,
    pub armed: bool,
    pub state: Option<StateEstimate>,
    pub xref: [f64; NX],
    /// What was sent (a level setpoint shows as zero rates and its thrust).
    pub setpoint: Option<RateSetpoint>,
    pub setpoint_kind: SetpointKind,
    pub u: [f64; NU],
    pub preview: PreviewStatus,
    pub preview_w0: f64,
    pub tau: f64,
    /// us, the feedback phase (state to command).
    pub solve_us: f64,
    /// us, the preparation phase (after the send).
    pub prepare_us: f64,
    pub event: Option<Event>,
    /// The autopilot's frames lost so far (0..1, from sequence numbers).
    pub link_loss: f64,
    /// QP iterations of this tick's feedback step (0 when none ran): the solve's cost as a
    /// count, which a lockstep test can bound where wall time cannot be.
    pub qp_iterations: usize,
    /// s, the link's typical `TIMESYNC` round trip (NaN until measured; `round_trip`).
    pub round_trip: f64,
}

/// The loop's state between ticks.
pub struct Flight {
    cfg: FlyConfig,
    params: Params,
    weight: f64,
    thrust: ThrustModel,
    hover_known: bool,
    hover_requests: u32,
    next_hover_request: f64,
    /// `SENS_DPRES_OFF` wanted and not settled yet (arrived, or the requests ran out).
    pitot_offset_pending: bool,
    pitot_offset_requests: u32,
    next_pitot_offset_request: f64,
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
    interval_requests: u32,
    /// HIGHRES_IMU's rate was asked for after `auto` chose it.
    highres_requested: bool,
    next_interval_request: f64,
    log: Option<LogQueue>,
    work_clock: Box<dyn WorkClock>,
    /// The clock map's restarts already acted on.
    clock_resets_seen: u64,
    /// `TIMESYNC` requests and the round trips they measured (`max_round_trip`).
    round_trip: RoundTrip,
    pub stats: FlightStats,
}

fn command(cmd: MavCmd, target: (u8, u8), p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    })
}

impl Flight {
    pub fn new(cfg: FlyConfig, params: Params, pipeline: Option<Pipeline>, log: Option<LogQueue>) -> Flight {
        let params = if cfg.control.rotor_drag { params } else { params.without_rotor_drag() };
        let offboard = Offboard::new(cfg.offboard);
        let hover = mpc_generated::u_hover(&params);
        Flight {
            weight: hover[0],
            thrust: cfg.thrust.model(ThrustModel::default().hover_throttle),
            hover_known: cfg.thrust.hover_throttle.is_some(),
            hover_requests: 0,
            next_hover_request: 0.0,
            pitot_offset_pending: cfg.telemetry.pitot_offset_from_px4,
            pitot_offset_requests: 0,
            next_pitot_offset_request: 0.0,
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
            interval_requests: 0,
            highres_requested: false,
            next_interval_request: 0.0,
            log,
            work_clock: Box::new(MonotonicClock::default()),
            clock_resets_seen: 0,
            round_trip: RoundTrip::new((cfg.companion.system_id, cfg.companion.component_id)),
            stats: FlightStats::default(),
            cfg,
        }
    }

    /// The clock the deadline monitor reads (lockstep tests inject one).
    pub fn set_work_clock(&mut self, clock: Box<dyn WorkClock>) {
        self.work_clock = clock;
    }

    pub fn phase(&self) -> Phase {
        self.offboard.phase()
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Sends; a send error is counted by the link and never stops the loop.
    fn send(link: &Link, msg: &MavMessage) {
        let _ = link.send(msg);
    }

    fn heartbeat(link: &Link) {
        Self::send(
            link,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
        );
    }

    fn request(&self, link: &Link, target: (u8, u8), r: Request) {
        let msg = match r {
            Request::SetMode(mode) => {
                let (p1, p2, p3) = px4::set_mode_params(mode);
                command(MavCmd::MAV_CMD_DO_SET_MODE, target, [p1, p2, p3, 0.0, 0.0, 0.0, 0.0])
            }
            Request::Arm => command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, target, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        };
        Self::send(link, &msg);
    }

    /// The telemetry `fly` needs at the configured rates: every message once, then again each
    /// `retry_interval` until it arrives (the ack of `MAV_CMD_SET_MESSAGE_INTERVAL` does not say
    /// which message it answers), at most `max_requests` rounds.
    fn request_intervals(
        &mut self,
        link: &Link,
        target: (u8, u8),
        inbox: &Arrivals,
        pitot_wire: Option<PitotWire>,
        now: f64,
    ) {
        if now < self.next_interval_request || self.interval_requests >= self.cfg.offboard.max_requests {
            return;
        }
        self.next_interval_request = now + self.cfg.offboard.retry_interval;
        self.interval_requests += 1;
        let state_us = (1e6 / self.cfg.telemetry.state_rate_hz) as f32;
        let pitot_us = (1e6 / self.cfg.telemetry.pitot_rate_hz) as f32;
        use crate::mavlink::px4::estimate::StateSource;
        let src = self.cfg.telemetry.state_source;
        // The first round sets every rate; later rounds repeat what has not arrived yet.
        let missing = |arrived: u64| self.interval_requests == 1 || arrived == 0;
        let mut wanted = [(0u32, 0f32, true); 5];
        wanted[0] = (MSG_ODOMETRY, state_us, src != StateSource::LocalPosition && missing(inbox.odometry));
        let pair = src != StateSource::Odometry;
        wanted[1] = (MSG_LOCAL_POSITION_NED, state_us, pair && missing(inbox.local_position));
        wanted[2] = (MSG_ATTITUDE_QUATERNION, state_us, pair && missing(inbox.attitude));
        // `auto` asks for SCALED_PRESSURE until HIGHRES_IMU is chosen, then for HIGHRES_IMU at
        // the pitot's rate (PX4 streams it on its onboard link at 50 Hz unasked).
        let wire = self.cfg.telemetry.pitot;
        let scaled = matches!(wire, PitotSource::ScaledPressure)
            || (wire == PitotSource::Auto && pitot_wire != Some(PitotWire::HighresImu));
        let highres = wire == PitotSource::HighresImu || pitot_wire == Some(PitotWire::HighresImu);
        wanted[3] = (MSG_SCALED_PRESSURE, pitot_us, scaled && missing(inbox.scaled_pressure));
        wanted[4] = (MSG_HIGHRES_IMU, pitot_us, highres && missing(inbox.highres_imu));
        for (id, interval, needed) in wanted {
            if needed {
                let p = [id as f32, interval, 0.0, 0.0, 0.0, 0.0, 1.0];
                Self::send(link, &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, target, p));
            }
        }
    }

    /// One control period at `now` (s since start): the steps below, in this order.
    pub fn tick(&mut self, now: f64, link: &Link, inbox: &Mutex<Inbox>) -> TickReport {
        self.stats.ticks += 1;
        let tick_start = self.work_clock.now();
        let Some(snap) = self.snapshot(now, inbox) else {
            return self.idle_report(now);
        };
        let rejected = self.read_acks(snap.n_acks);
        let target = link.autopilot().unwrap_or((1, 1));
        let hover_event = self.read_hover_throttle(now, link, target, &snap);
        // One parameter event a tick: the offset's waits for a tick without the hover's.
        let hover_event = match hover_event {
            Some(e) => Some(e),
            None => self.read_pitot_offset(now, link, target, &snap),
        };
        // An autopilot reboot (its clock restarted: the map reset) ends the flight before
        // anything is stepped or sent on the old view.
        let reboot = (snap.clock_resets > self.clock_resets_seen).then(|| {
            self.clock_resets_seen = snap.clock_resets;
            self.offboard.rebooted(now)
        });
        let passive = self.offboard.phase().is_passive();
        let fb =
            if !passive && self.hover_known { self.feedback(&snap.estimate, tick_start) } else { Feedback::none() };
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
            if !passive && self.hover_known { self.prepare_next(now) } else { (NO_PREVIEW, f64::NAN) };
        self.send_requests(now, link, target, &d, &snap.arrivals, snap.pitot_wire);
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
            event: d.event.or(hover_event).or_else(|| self.pending_event.take()),
            link_loss: snap.sequence.loss(),
            qp_iterations: fb.qp_iterations,
            round_trip: self.round_trip.typical().unwrap_or(f64::NAN),
        };
        self.write_log(&report, fb.solver_status, fb.fallback_steps, deadline_miss);
        report
    }

    /// Step 1: the inbox under its lock, copied; the pitot queue drained into the wind pipeline
    /// (with the estimate's attitude). `None` if the lock is poisoned.
    fn snapshot(&mut self, now: f64, inbox: &Mutex<Inbox>) -> Option<Snapshot> {
        let mut ib = inbox.lock().ok()?;
        ib.pitot_in.px4_offset_wanted = self.cfg.telemetry.pitot_offset_from_px4;
        ib.pitot_in.wanted = Some(self.cfg.telemetry.pitot);
        ib.telemetry.max_position_std = self.cfg.telemetry.max_position_std;
        let est = ib.telemetry.estimate(self.cfg.telemetry.state_source, now, self.cfg.telemetry.state_timeout);
        if let Ok(s) = &est {
            self.heading = s.x[8];
        }
        if let Some(p) = &mut self.pipeline {
            if let Ok(s) = &est {
                p.set_attitude(Attitude { phi: s.x[6], theta: s.x[7], psi: s.x[8] });
            }
            p.drain(&mut ib.pitot, now);
        } else {
            while !ib.pitot.is_empty() {
                let _ = crate::wind::PressureSource::poll(&mut ib.pitot, now);
            }
        }
        let (n, total) = ib.acks_since(self.acks_seen, &mut self.acks);
        self.acks_seen = total;
        self.round_trip.read(&ib.timesync);
        Some(Snapshot {
            estimate: est,
            autopilot: ib.autopilot,
            arrivals: ib.arrivals,
            pitot_wire: ib.pitot_in.wire,
            n_acks: n,
            hover_param: ib.hover_throttle,
            pitot_offset: ib.pitot_in.px4_offset,
            tare: ib.pitot_in.offset(),
            sequence: ib.sequence,
            clock_resets: ib.telemetry.clock.resets(),
        })
    }

    /// Step 2: the new acks that answer our mode and arm requests (addressed to our system
    /// and component: PX4 sends every ack on every link, a ground station's refusal is not
    /// ours) and are refusals.
    fn read_acks(&mut self, n_acks: usize) -> Rejected {
        let own = (self.cfg.companion.system_id, self.cfg.companion.component_id);
        let mut rejected = Rejected::default();
        for a in &self.acks[..n_acks] {
            let ok =
                a.result == MavResult::MAV_RESULT_ACCEPTED as u8 || a.result == MavResult::MAV_RESULT_IN_PROGRESS as u8;
            if ok || !a.is_for(own) {
                continue;
            }
            if a.command == MavCmd::MAV_CMD_DO_SET_MODE as u32 {
                rejected.set_mode = true;
            } else if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u32 {
                rejected.arm = true;
            } else {
                continue;
            }
            self.stats.rejected_acks += 1;
        }
        rejected
    }

    /// Step 3: PX4's `MPC_THR_HOVER`, asked for at the retry pace until it arrives or the
    /// requests run out (then the config's or 0.5).
    fn read_hover_throttle(&mut self, now: f64, link: &Link, target: (u8, u8), snap: &Snapshot) -> Option<Event> {
        if self.hover_known {
            return None;
        }
        if let Some(h) = snap.hover_param {
            self.thrust.hover_throttle = h;
            self.hover_known = true;
            return Some(Event::HoverThrottle(h, true));
        }
        if self.hover_requests >= self.cfg.offboard.max_requests && now >= self.next_hover_request {
            self.hover_known = true;
            return Some(Event::HoverThrottle(self.thrust.hover_throttle, false));
        }
        if snap.autopilot.is_some() && now >= self.next_hover_request {
            self.hover_requests += 1;
            self.next_hover_request = now + self.cfg.offboard.retry_interval;
            Self::request_param(link, target, crate::mavlink::px4::inbox::HOVER_PARAM);
        }
        None
    }

    /// Asks the autopilot for parameter `id` by name (`PARAM_REQUEST_READ`, index -1).
    fn request_param(link: &Link, target: (u8, u8), id: &str) {
        Self::send(
            link,
            &MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: target.0,
                target_component: target.1,
                param_id: id.into(),
            }),
        );
    }

    /// Step 3b: PX4's `SENS_DPRES_OFF` when `telemetry.pitot_offset_from_px4`, asked for as
    /// `MPC_THR_HOVER` is (the inbox applies it when it arrives; the tare while disarmed until
    /// then, and for good if the requests run out).
    fn read_pitot_offset(&mut self, now: f64, link: &Link, target: (u8, u8), snap: &Snapshot) -> Option<Event> {
        if !self.pitot_offset_pending {
            return None;
        }
        if let Some(o) = snap.pitot_offset {
            self.pitot_offset_pending = false;
            return Some(Event::PitotOffset(o, true));
        }
        if self.pitot_offset_requests >= self.cfg.offboard.max_requests && now >= self.next_pitot_offset_request {
            self.pitot_offset_pending = false;
            return Some(Event::PitotOffset(snap.tare, false));
        }
        if snap.autopilot.is_some() && now >= self.next_pitot_offset_request {
            self.pitot_offset_requests += 1;
            self.next_pitot_offset_request = now + self.cfg.offboard.retry_interval;
            Self::request_param(link, target, crate::mavlink::px4::inbox::DPRES_OFF_PARAM);
        }
        None
    }

    /// Step 4: the MPC's feedback on the preparation made after the last send. Without a fresh
    /// state the step fails as a non-finite state does, so the controller's fallback (the
    /// shifted previous solution, then hand-over) covers a stale estimate too, in every phase
    /// where fly streams on its own account (requesting, arming, in control, handing over).
    ///
    /// The deadline: the QP's iterations are capped by the time left of `deadline` of the period
    /// since `tick_start` (at the learnt cost of one iteration); with no time for one, the step
    /// is cut (not run) and the fallback flies. Both are counted as `deadline_cuts`.
    fn feedback(&mut self, estimate: &Result<StateEstimate, NoState>, tick_start: f64) -> Feedback {
        let phase = self.offboard.phase();
        // The reference holds from offboard entry until the flight ends.
        let holds_reference = matches!(phase, Phase::Active { .. } | Phase::HandingOver { .. });
        let on_our_account = holds_reference || matches!(phase, Phase::Requesting { .. } | Phase::Arming { .. });
        let mode = TickMode { holds_reference, on_our_account };
        let sample = estimate.as_ref().ok().map(StateEstimate::sample);
        let (x, state) = self.supervisor.state(&mut self.controller, sample.as_ref(), mode, Rti::Split(&self.preview));
        self.stats.stale_ticks += u64::from(state.stale);
        if let Some(jump) = state.reanchored {
            self.stats.estimator_resets += 1;
            self.pending_event = Some(Event::EstimatorReset(jump));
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
            && self.hover_known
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
            Self::send(link, &sp.message(time_boot_ms, target));
            self.stats.setpoints_sent += 1;
            return (Some(sp), SetpointKind::Mpc);
        }
        if matches!(self.offboard.phase(), Phase::HandingOver { .. }) {
            let thrust = self.thrust.hover_throttle.clamp(self.thrust.min, self.thrust.max);
            Self::send(link, &crate::mavlink::px4::setpoint::level_message(self.heading, thrust, time_boot_ms, target));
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

    /// Step 8: the mode or arm request of this tick, the 1 Hz heartbeat, the telemetry rates.
    fn send_requests(
        &mut self,
        now: f64,
        link: &Link,
        target: (u8, u8),
        d: &Decision,
        arrivals: &Arrivals,
        pitot_wire: Option<PitotWire>,
    ) {
        if let Some(r) = d.request {
            self.request(link, target, r);
        }
        if now >= self.next_heartbeat {
            Self::heartbeat(link);
            self.next_heartbeat = now + 1.0;
        }
        if link.autopilot().is_some() {
            self.request_intervals(link, target, arrivals, pitot_wire, now);
            // `auto` chose HIGHRES_IMU after the request rounds began: its rate once, now.
            if pitot_wire == Some(PitotWire::HighresImu) && !self.highres_requested {
                self.highres_requested = true;
                let p =
                    [MSG_HIGHRES_IMU as f32, (1e6 / self.cfg.telemetry.pitot_rate_hz) as f32, 0.0, 0.0, 0.0, 0.0, 1.0];
                Self::send(link, &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, target, p));
            }
            if let Some(ts1) = self.round_trip.request(now) {
                Self::send(
                    link,
                    &MavMessage::TIMESYNC(TIMESYNC_DATA {
                        tc1: 0,
                        ts1,
                        target_system: target.0,
                        target_component: target.1,
                    }),
                );
            }
        }
    }

    /// Step 9: the log row (flushed on an event).
    fn write_log(
        &mut self,
        report: &TickReport,
        solver_status: &'static str,
        fallback_steps: usize,
        deadline_miss: bool,
    ) {
        let Some(log) = &mut self.log else {
            return;
        };
        let (v_raw, v_filt) = match self.pipeline.as_ref().and_then(Pipeline::last_estimate) {
            Some(e) => (e.v_raw, e.v_filtered),
            None => (f64::NAN, f64::NAN),
        };
        let now = report.t;
        let row = Row {
            t: now,
            phase: report.phase.name(),
            mode: report.mode.map_or("none", Px4Mode::name),
            armed: report.armed,
            x: report.state.map_or([f64::NAN; NX], |s| s.x),
            state_age: report.state.map_or(f64::NAN, |s| now - s.t),
            xref: {
                let r = self.supervisor.reference();
                [r[0], r[1], r[2], r[8]]
            },
            sent: report.setpoint.is_some(),
            u: report.u,
            thrust_norm: report.setpoint.map_or(f64::NAN, |s| s.thrust),
            pitot_raw: v_raw,
            pitot_filtered: v_filt,
            preview_w0: self.preview[0],
            preview_status: preview_name(report.preview),
            tau: report.tau,
            solve_us: report.solve_us,
            prepare_us: report.prepare_us,
            solver_status,
            fallback_steps: fallback_steps as u32,
            deadline_miss,
            setpoint: report.setpoint_kind.name(),
            link_loss: report.link_loss,
            end_reason: "",
        };
        log.push(row, report.event.is_some());
        self.stats.log_drops = log.drops();
    }

    fn idle_report(&self, now: f64) -> TickReport {
        TickReport {
            t: now,
            phase: self.offboard.phase(),
            mode: None,
            armed: false,
            state: None,
            xref: *self.supervisor.reference(),
            setpoint: None,
            setpoint_kind: SetpointKind::None,
            u: [f64::NAN; NU],
            preview: NO_PREVIEW,
            preview_w0: 0.0,
            tau: f64::NAN,
            solve_us: f64::NAN,
            prepare_us: f64::NAN,
            event: None,
            link_loss: 0.0,
            qp_iterations: 0,
            round_trip: self.round_trip.typical().unwrap_or(f64::NAN),
        }
    }

    fn fill_preview(&mut self, now: f64) -> PreviewStatus {
        let status = match (&self.pipeline, self.cfg.control.wind_preview) {
            (Some(p), true) => p.preview(now, TS, &mut self.preview),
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

    /// Ends the flight deliberately: while in control (or switching), requests `handover_mode`
    /// so that PX4 holds instead of waiting for the offboard-loss failsafe; the next ticks keep
    /// streaming until PX4 shows the switch ([`Flight::stopping`]). Decides on the inbox's view
    /// of the autopilot now (a mode the pilot switched to since the last tick is seen: no request
    /// over it).
    pub fn stop(&mut self, now: f64, link: &Link, inbox: &Mutex<Inbox>) -> Option<TickReport> {
        let view = inbox.lock().ok().and_then(|ib| ib.autopilot);
        let d = self.offboard.stop(now, view);
        d.event?;
        self.stats.handovers += u64::from(matches!(d.event, Some(Event::HandoverStarted(..))));
        if let Some(r) = d.request {
            self.request(link, link.autopilot().unwrap_or((1, 1)), r);
        }
        let mut report = self.idle_report(now);
        report.event = d.event;
        Some(report)
    }

    /// Cuts a deliberate stop short (the user signalled again): setpoints stop now, without
    /// waiting for PX4 to show the mode; the tick after logs it.
    pub fn cut_stop_short(&mut self, now: f64) -> Option<TickReport> {
        let d = self.offboard.cut_short(now);
        let mut report = self.idle_report(now);
        report.event = Some(d.event?);
        Some(report)
    }

    /// A deliberate stop is under way (setpoints still flow until PX4 shows the switch).
    pub fn stopping(&self) -> bool {
        matches!(self.offboard.phase(), Phase::HandingOver { .. })
    }

    /// Closes the log queue: the writer thread writes what is queued, flushes, syncs and closes
    /// the file (rows dropped while it stalled are counted in `stats.log_drops`); its end row
    /// says `closed` ([`Flight::finish_because`] gives the cause).
    pub fn finish(&mut self) -> std::io::Result<()> {
        self.finish_because(crate::mavlink::flight::log::end::CLOSED)
    }

    /// [`Flight::finish`] with the end row's reason (one of [`crate::mavlink::flight::log::end`]'s words).
    pub fn finish_because(&mut self, reason: &'static str) -> std::io::Result<()> {
        let Some(log) = self.log.take() else {
            return Ok(());
        };
        let (result, lost) = log.close_within(reason, crate::mavlink::flight::log::CLOSE_TIMEOUT);
        self.stats.log_lost = lost;
        result
    }
}

/// The preview status as a log word.
pub fn preview_name(s: PreviewStatus) -> &'static str {
    use crate::wind::DegradedReason as D;
    match s {
        PreviewStatus::Good => "good",
        PreviewStatus::Degraded(D::NoData) => "no_data",
        PreviewStatus::Degraded(D::Warmup) => "warmup",
        PreviewStatus::Degraded(D::Stale) => "stale",
        PreviewStatus::Degraded(D::Rejecting(_)) => "rejecting",
        PreviewStatus::Degraded(D::Gap) => "gap",
        PreviewStatus::Degraded(D::Stuck) => "stuck",
        PreviewStatus::Degraded(D::InvalidRequest) => "invalid",
    }
}

/// The shared inbox and a handler for [`Link::open`] that fills it.
pub fn inbox_handler(
    pitot_capacity: usize,
) -> (Arc<Mutex<Inbox>>, impl FnMut(::mavlink::MavHeader, MavMessage, f64) + Send + 'static) {
    let inbox = Arc::new(Mutex::new(Inbox::new(pitot_capacity)));
    let shared = inbox.clone();
    let handler = move |h: ::mavlink::MavHeader, m: MavMessage, t: f64| {
        if let Ok(mut ib) = shared.lock() {
            ib.on_message(&h, &m, t);
        }
    };
    (inbox, handler)
}

/// Polls a pressure source on the companion itself (the DLVR on I2C) on a thread of its own,
/// `rate` times per second on a fixed schedule, and queues its readings where SCALED_PRESSURE
/// would go, stamped with our clock (s since `epoch`) at the read; rejected readings are
/// counted (`Inbox::pitot_source_rejects`). The thread ends once the inbox is dropped.
pub fn spawn_pitot_reader<S: PressureSource + Send + 'static>(
    mut source: S,
    rate: f64,
    inbox: &Arc<Mutex<Inbox>>,
    epoch: std::time::Instant,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let inbox = Arc::downgrade(inbox);
    let period = std::time::Duration::from_secs_f64(1.0 / rate);
    std::thread::Builder::new().name("pitot-reader".into()).spawn(move || {
        let mut next = std::time::Instant::now();
        while let Some(inbox) = inbox.upgrade() {
            let reading = source.poll(epoch.elapsed().as_secs_f64());
            if let Ok(mut ib) = inbox.lock() {
                match reading {
                    Some(Ok(r)) => {
                        ib.pitot.push_pa(r.t, r.dp_pa);
                    }
                    Some(Err(_)) => ib.pitot_source_rejects += 1,
                    None => {}
                }
            }
            drop(inbox);
            next += period;
            let now = std::time::Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                next = now;
            }
        }
    })
}

/// Why [`run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCause {
    /// `duration` passed.
    Duration,
    /// The stop flag was set to this signal number.
    Signal(usize),
}

/// Runs ticks every `Ts` from `epoch` until `duration` (s) has passed (forever with `None`) or
/// `signal` is non-zero (a signal handler stores the signal's number; read and cleared once per
/// period), then stops deliberately ([`Flight::stop`]) and returns once the stop is done; a
/// second signal while stopping cuts the stop short ([`Flight::cut_stop_short`]); `status` is
/// called after every tick. The caller closes the log ([`Flight::finish`]).
///
/// Returns with a tick logged after the stop ended (its phase `handed_over`, or where the
/// flight already was).
pub fn run(
    flight: &mut Flight,
    link: &Link,
    inbox: &Mutex<Inbox>,
    epoch: std::time::Instant,
    duration: Option<f64>,
    signal: &AtomicUsize,
    mut status: impl FnMut(&TickReport, &Flight, &LinkStats),
) -> StopCause {
    let period = std::time::Duration::from_secs_f64(TS);
    let mut next = std::time::Instant::now();
    let mut cause = None;
    loop {
        let now_i = std::time::Instant::now();
        if now_i < next {
            std::thread::sleep(next - now_i);
        } else if now_i - next > period {
            // A whole period late: skip ahead rather than burst.
            flight.stats.late_ticks += 1;
            next = now_i;
        }
        let now = epoch.elapsed().as_secs_f64();
        let raised = signal.swap(0, Ordering::Relaxed);
        let mut last_tick = false;
        match cause {
            None => {
                cause = match raised {
                    0 if duration.is_some_and(|d| now >= d) => Some(StopCause::Duration),
                    0 => None,
                    s => Some(StopCause::Signal(s)),
                };
                if cause.is_some()
                    && let Some(r) = flight.stop(now, link, inbox)
                {
                    status(&r, flight, &link.stats());
                }
            }
            Some(_) if raised != 0 => {
                if let Some(r) = flight.cut_stop_short(now) {
                    status(&r, flight, &link.stats());
                    last_tick = true;
                }
            }
            Some(_) => {}
        }
        if let Some(c) = cause
            && !flight.stopping()
            && !last_tick
        {
            return c;
        }
        let report = flight.tick(now, link, inbox);
        status(&report, flight, &link.stats());
        next += period;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pitot_reader_queues_readings_counts_rejects_and_ends_with_the_inbox() {
        use crate::wind::dlvr::{Dlvr, DlvrStatus};
        use crate::wind::source::{DlvrSource, FrameReader};
        // A bus that gives: good, good, stale, failed read, over and over.
        struct Bus(u32, [u8; 4], [u8; 4]);
        impl FrameReader for Bus {
            type Error = ();
            fn read_frame(&mut self, frame: &mut [u8; 4]) -> Result<(), ()> {
                self.0 += 1;
                *frame = match self.0 % 4 {
                    0 => return Err(()),
                    3 => self.2,
                    _ => self.1,
                };
                Ok(())
            }
        }
        let d = Dlvr::L10D;
        let bus = Bus(0, d.encode(DlvrStatus::Ok, 8200, 20.0), d.encode(DlvrStatus::Stale, 8200, 20.0));
        let inbox = Arc::new(Mutex::new(Inbox::new(4096)));
        let epoch = std::time::Instant::now();
        let reader = spawn_pitot_reader(DlvrSource::new(bus, d, 200.0), 200.0, &inbox, epoch).unwrap();
        let start = std::time::Instant::now();
        let (good, rejects, readings) = loop {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let mut ib = inbox.lock().unwrap();
            if ib.pitot.len() >= 20 {
                let (n, rejects) = (ib.pitot.len(), ib.pitot_source_rejects);
                let readings: Vec<_> = std::iter::from_fn(|| ib.pitot.poll(0.0)).collect();
                break (n, rejects, readings);
            }
            assert!(start.elapsed().as_secs() < 10, "the reader queued {} readings", ib.pitot.len());
        };
        // Two good frames for every stale frame and failed read, in that order.
        assert!(good.abs_diff(rejects as usize) <= 2, "{good} readings, {rejects} rejects");
        let dp = 8.0 * d.pa_per_count();
        assert!(readings.iter().all(|r| r.as_ref().is_ok_and(|r| (r.dp_pa - dp).abs() < 1e-12)));
        let t: Vec<f64> = readings.iter().map(|r| r.as_ref().unwrap().t).collect();
        assert!(t.windows(2).all(|w| w[1] > w[0]) && t[0] >= 0.0, "stamped with our clock at the read");
        // The flight ends (its inbox dropped): the thread ends too.
        drop(inbox);
        reader.join().unwrap();
    }
}
