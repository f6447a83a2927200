//! The control loop of `fly`: one tick per model period (`Ts`), in this order:
//!
//! ```text
//! 1. lock the inbox: copy telemetry, mode and acks; state estimate (staleness check);
//!    drain the pitot queue into the wind pipeline (attitude = the estimate's)
//! 2. offboard state machine (heartbeat mode, acks) -> stream? in control? request?
//! 3. feedback: MPC step with the new state and the preview (degraded -> zero preview);
//!    solver failure or stale state -> the shifted previous solution, at most
//!    `max_fallback_steps` periods, then hand over to PX4 (hold / position / land)
//! 4. send SET_ATTITUDE_TARGET (rates + normalized thrust) if the machine streams
//! 5. preparation for the next period (RTI split; see `prepare`)
//! 6. requests (mode, arm, message intervals), 1 Hz HEARTBEAT, log row, deadline monitor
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

use super::config::{FlyConfig, PitotSource};
use super::estimate::StateEstimate;
use super::flight_log::{FlightLog, Row};
use super::inbox::{ACK_RING, Ack, Inbox};
use super::link::{Link, LinkStats};
use super::offboard::{Decision, Event, Offboard, Phase, Request};
use super::px4::{self, Px4Mode};
use super::setpoint::{RateSetpoint, ThrustModel};
use crate::control::Controller;
use crate::wind::{Attitude, Pipeline, PressureSource, PreviewStatus};
use ::mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    PARAM_REQUEST_READ_DATA,
};
use mpc_generated::generated::TS;
use mpc_generated::{N, NU, NX, Params};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// MAVLink message ids the loop asks for.
pub const MSG_ODOMETRY: u32 = 331;
pub const MSG_LOCAL_POSITION_NED: u32 = 32;
pub const MSG_ATTITUDE_QUATERNION: u32 = 31;
pub const MSG_SCALED_PRESSURE: u32 = 29;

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
    pub late_ticks: u64,
    pub handovers: u64,
    pub rejected_acks: u64,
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
    pub setpoint: Option<RateSetpoint>,
    pub u: [f64; NU],
    pub preview: PreviewStatus,
    pub preview_w0: f64,
    pub tau: f64,
    /// us, the feedback phase (state to command).
    pub solve_us: f64,
    /// us, the preparation phase (after the send).
    pub prepare_us: f64,
    pub event: Option<Event>,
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
    controller: Controller,
    pipeline: Option<Pipeline>,
    offboard: Offboard,
    xref: [f64; NX],
    preview: [f64; N + 1],
    acks_seen: u64,
    acks: [Ack; ACK_RING],
    next_heartbeat: f64,
    interval_requests: u32,
    next_interval_request: f64,
    log: Option<FlightLog>,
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

/// The heading `psi` moved by whole turns to lie within pi of `reference`.
pub fn unwrap_heading(psi: f64, reference: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    psi - tau * ((psi - reference) / tau).round()
}

impl Flight {
    pub fn new(cfg: FlyConfig, params: Params, pipeline: Option<Pipeline>, log: Option<FlightLog>) -> Flight {
        let offboard = Offboard::new(cfg.offboard);
        let hover = mpc_generated::u_hover(&params);
        Flight {
            weight: hover[0],
            thrust: cfg.thrust.model(ThrustModel::default().hover_throttle),
            hover_known: cfg.thrust.hover_throttle.is_some(),
            hover_requests: 0,
            next_hover_request: 0.0,
            controller: {
                let mut c = Controller::new(params, [0.0; NX]);
                c.set_max_fallback_steps(cfg.control.max_fallback_steps as usize);
                c
            },
            params,
            pipeline,
            offboard,
            xref: [0.0; NX],
            preview: [0.0; N + 1],
            acks_seen: 0,
            acks: [Ack::default(); ACK_RING],
            next_heartbeat: 0.0,
            interval_requests: 0,
            next_interval_request: 0.0,
            log,
            stats: FlightStats::default(),
            cfg,
        }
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
    fn request_intervals(&mut self, link: &Link, target: (u8, u8), inbox: &super::inbox::Arrivals, now: f64) {
        if now < self.next_interval_request || self.interval_requests >= self.cfg.offboard.max_requests {
            return;
        }
        self.next_interval_request = now + self.cfg.offboard.retry_interval;
        self.interval_requests += 1;
        let state_us = (1e6 / self.cfg.telemetry.state_rate_hz) as f32;
        let pitot_us = (1e6 / self.cfg.telemetry.pitot_rate_hz) as f32;
        use super::estimate::StateSource;
        let src = self.cfg.telemetry.state_source;
        // The first round sets every rate; later rounds repeat what has not arrived yet.
        let missing = |arrived: u64| self.interval_requests == 1 || arrived == 0;
        let mut wanted = [(0u32, 0f32, true); 4];
        wanted[0] = (MSG_ODOMETRY, state_us, src != StateSource::LocalPosition && missing(inbox.odometry));
        let pair = src != StateSource::Odometry;
        wanted[1] = (MSG_LOCAL_POSITION_NED, state_us, pair && missing(inbox.local_position));
        wanted[2] = (MSG_ATTITUDE_QUATERNION, state_us, pair && missing(inbox.attitude));
        let pitot = self.cfg.telemetry.pitot == PitotSource::ScaledPressure;
        wanted[3] = (MSG_SCALED_PRESSURE, pitot_us, pitot && missing(inbox.scaled_pressure));
        for (id, interval, needed) in wanted {
            if needed {
                let p = [id as f32, interval, 0.0, 0.0, 0.0, 0.0, 1.0];
                Self::send(link, &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, target, p));
            }
        }
    }

    /// One control period at `now` (s since start).
    pub fn tick(&mut self, now: f64, link: &Link, inbox: &Mutex<Inbox>) -> TickReport {
        self.stats.ticks += 1;
        let tick_start = std::time::Instant::now();
        // 1. Snapshot.
        let (estimate, autopilot, arrivals, n_acks, hover_param) = {
            let Ok(mut ib) = inbox.lock() else {
                return self.idle_report(now);
            };
            let est = ib.telemetry.estimate(self.cfg.telemetry.state_source, now, self.cfg.telemetry.state_timeout);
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
            (est, ib.autopilot, ib.arrivals, n, ib.hover_throttle)
        };
        let mut rejected = false;
        for a in &self.acks[..n_acks] {
            let ours = a.command == MavCmd::MAV_CMD_DO_SET_MODE as u32
                || a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u32;
            let ok =
                a.result == MavResult::MAV_RESULT_ACCEPTED as u8 || a.result == MavResult::MAV_RESULT_IN_PROGRESS as u8;
            if ours && !ok {
                rejected = true;
                self.stats.rejected_acks += 1;
            }
        }
        let target = link.autopilot().unwrap_or((1, 1));
        let mut hover_event = None;
        if !self.hover_known {
            if let Some(h) = hover_param {
                self.thrust.hover_throttle = h;
                self.hover_known = true;
                hover_event = Some(Event::HoverThrottle(h, true));
            } else if self.hover_requests >= self.cfg.offboard.max_requests && now >= self.next_hover_request {
                self.hover_known = true;
                hover_event = Some(Event::HoverThrottle(self.thrust.hover_throttle, false));
            } else if autopilot.is_some() && now >= self.next_hover_request {
                self.hover_requests += 1;
                self.next_hover_request = now + self.cfg.offboard.retry_interval;
                Self::send(
                    link,
                    &MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                        param_index: -1,
                        target_system: target.0,
                        target_component: target.1,
                        param_id: super::inbox::HOVER_PARAM.into(),
                    }),
                );
            }
        }

        // 2.-3. Feedback (when the sequence is past waiting), then the offboard decision.
        let phase = self.offboard.phase();
        let passive = matches!(
            phase,
            Phase::WaitingForAutopilot
                | Phase::WaitingForArm
                | Phase::PilotTookOver { .. }
                | Phase::HandedOver { .. }
                | Phase::Refused { .. }
        );
        // The reference holds from offboard entry until the flight ends.
        let active = matches!(phase, Phase::Active { .. } | Phase::Stopping { .. });
        let mut preview_status = PreviewStatus::Degraded(crate::wind::DegradedReason::NoData);
        let mut solve_us = f64::NAN;
        let mut prepare_us = f64::NAN;
        let mut solver_status = "none";
        let mut u = [f64::NAN; NU];
        let mut have_u = false;
        let mut fallback_steps = 0;
        if !passive && self.hover_known {
            // Feedback on the preparation made after the last send. Without a fresh state the
            // step fails as a non-finite state does, so the controller's fallback (the shifted
            // previous solution, then hand-over) covers a stale estimate too.
            let x = match &estimate {
                Ok(s) => {
                    if !active {
                        self.set_reference(s);
                    }
                    let mut x = s.x;
                    x[8] = unwrap_heading(x[8], self.xref[8]);
                    Some(x)
                }
                Err(_) => {
                    self.stats.stale_ticks += 1;
                    active.then_some([f64::NAN; NX])
                }
            };
            if let Some(x) = x {
                let t0 = std::time::Instant::now();
                let out = self.controller.feedback(&x);
                solve_us = t0.elapsed().as_secs_f64() * 1e6;
                solver_status = if estimate.is_ok() { out.report.status.as_str() } else { "stale_state" };
                fallback_steps = out.consecutive_failures;
                if out.fallback {
                    self.stats.solver_failures += u64::from(estimate.is_ok());
                    self.stats.fallback_ticks += u64::from(!out.hand_over);
                }
                if !out.hand_over {
                    u = out.u;
                    have_u = true;
                }
            }
        }
        let mut d: Decision = self.offboard.update(now, autopilot, rejected, have_u);
        let in_control_phase = matches!(
            self.offboard.phase(),
            Phase::Active { .. } | Phase::Requesting { .. } | Phase::Arming { .. } | Phase::Stopping { .. }
        );
        if !have_u && !passive && in_control_phase && self.hover_known {
            let h = self.offboard.hand_over(now);
            self.stats.handovers += 1;
            d = Decision { event: h.event.or(d.event), request: h.request, stream: false, in_control: false };
        }
        if matches!(d.event, Some(Event::OffboardEntered))
            && let Ok(s) = &estimate
        {
            self.set_reference(s);
        }

        // 4. Send.
        let mut setpoint = None;
        if d.stream && have_u {
            let sp = RateSetpoint::from_input(&u, &self.thrust, self.weight);
            Self::send(link, &sp.message((now * 1e3) as u32, target));
            self.stats.setpoints_sent += 1;
            setpoint = Some(sp);
        }
        if d.in_control {
            self.stats.in_control_ticks += 1;
        }
        let work = tick_start.elapsed().as_secs_f64();
        let deadline_miss = work > self.cfg.control.deadline * TS;
        self.stats.deadline_misses += u64::from(deadline_miss);

        // 5. Preparation for the next period, off the latency path: the preview at the next
        //    tick's time (its samples are the ones in B now; eq. 9 holds the newest beyond).
        if !passive && self.hover_known {
            let t0 = std::time::Instant::now();
            preview_status = self.fill_preview(now + TS);
            let _ = self.controller.prepare(&self.preview);
            prepare_us = t0.elapsed().as_secs_f64() * 1e6;
        }

        // 6. Requests, heartbeat, log.
        if let Some(r) = d.request {
            self.request(link, target, r);
        }
        if now >= self.next_heartbeat {
            Self::heartbeat(link);
            self.next_heartbeat = now + 1.0;
        }
        if link.autopilot().is_some() {
            self.request_intervals(link, target, &arrivals, now);
        }
        let (tau, v_raw, v_filt) = match &self.pipeline {
            Some(p) => {
                let e = p.last_estimate();
                (p.tau(), e.map_or(f64::NAN, |e| e.v_raw), e.map_or(f64::NAN, |e| e.v_filtered))
            }
            None => (f64::NAN, f64::NAN, f64::NAN),
        };
        let report = TickReport {
            t: now,
            phase: self.offboard.phase(),
            mode: autopilot.map(|a| a.mode),
            armed: autopilot.is_some_and(|a| a.armed),
            state: estimate.ok(),
            xref: self.xref,
            setpoint,
            u,
            preview: preview_status,
            preview_w0: self.preview[0],
            tau,
            solve_us,
            prepare_us,
            event: d.event.or(hover_event),
        };
        if let Some(log) = &mut self.log {
            let x = report.state.map_or([f64::NAN; NX], |s| s.x);
            let _ = log.write(&Row {
                t: now,
                phase: report.phase.name(),
                mode: report.mode.map_or("none", Px4Mode::name),
                armed: report.armed,
                x,
                state_age: report.state.map_or(f64::NAN, |s| now - s.t),
                xref: [self.xref[0], self.xref[1], self.xref[2], self.xref[8]],
                sent: setpoint.is_some(),
                u,
                thrust_norm: setpoint.map_or(f64::NAN, |s| s.thrust),
                pitot_raw: v_raw,
                pitot_filtered: v_filt,
                preview_w0: self.preview[0],
                preview_status: preview_name(preview_status),
                tau,
                solve_us,
                prepare_us,
                solver_status,
                fallback_steps: fallback_steps as u32,
                deadline_miss,
            });
            if report.event.is_some() {
                let _ = log.flush();
            }
        }
        report
    }

    fn idle_report(&self, now: f64) -> TickReport {
        TickReport {
            t: now,
            phase: self.offboard.phase(),
            mode: None,
            armed: false,
            state: None,
            xref: self.xref,
            setpoint: None,
            u: [f64::NAN; NU],
            preview: PreviewStatus::Degraded(crate::wind::DegradedReason::NoData),
            preview_w0: 0.0,
            tau: f64::NAN,
            solve_us: f64::NAN,
            prepare_us: f64::NAN,
            event: None,
        }
    }

    fn set_reference(&mut self, s: &StateEstimate) {
        let off = self.cfg.control.reference_offset;
        self.xref = [s.x[0] + off[0], s.x[1] + off[1], s.x[2] + off[2], 0.0, 0.0, 0.0, 0.0, 0.0, s.x[8]];
        self.controller.set_reference(self.xref);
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
    /// streaming until PX4 shows the switch ([`Flight::stopping`]).
    pub fn stop(&mut self, now: f64, link: &Link) -> Option<TickReport> {
        let d = self.offboard.stop(now);
        let r = d.request?;
        self.stats.handovers += 1;
        self.request(link, link.autopilot().unwrap_or((1, 1)), r);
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
        matches!(self.offboard.phase(), Phase::Stopping { .. })
    }

    /// Flushes, syncs and closes the log (nothing written is lost).
    pub fn finish(&mut self) -> std::io::Result<()> {
        match self.log.take() {
            Some(log) => log.close(),
            None => Ok(()),
        }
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
                    && let Some(r) = flight.stop(now, link)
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

    #[test]
    fn heading_unwraps_to_within_pi_of_the_reference() {
        let pi = std::f64::consts::PI;
        assert!((unwrap_heading(-pi + 0.1, pi - 0.1) - (pi + 0.1)).abs() < 1e-12);
        assert!((unwrap_heading(0.3, 0.0) - 0.3).abs() < 1e-12);
    }
}
