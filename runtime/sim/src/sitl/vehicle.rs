//! [`SitlVehicle`]: the simulated rig behind MAVLink, one pass of the real-time loop split into
//! its steps.
//!
//! ```text
//! pass(wall):  drain_inbox        setpoints, commands and parameter requests since the last pass
//!              answer_commands    COMMAND_ACK for each, PARAM_VALUE, the commander's rules
//!              step_physics       the rig up to `wall` (the setpoint or the position cascade)
//!              apply_mode_changes heartbeat, hold point, scenario clock, events, STATUSTEXT
//!              send_heartbeat     1 Hz
//!              send_telemetry     the streams due
//!              print_status       1 Hz
//! ```
use super::commander::{CommandResult, Commander, ModeChange, ModeReason};
use super::streams::{self, Streams};
use super::{HOVER_ALTITUDE, LAND_SPEED, ModeEvent, SitlOptions, SitlReport, wind_field};
use crate::closed_loop::Site;
use crate::plant::RigidBodyState;
use crate::position_control::{PoseEstimate, Px4PositionControl};
use crate::rate_control::RateSetpoint;
use crate::rig::SimRig;
use crate::vehicle::BoomConfig;
use crate::wind_field::WindField;
use ::mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavParamType, MavResult, MavSeverity, MavState, MavType,
    ODOMETRY_DATA, PARAM_VALUE_DATA, SCALED_PRESSURE_DATA, SET_ATTITUDE_TARGET_DATA, STATUSTEXT_DATA,
};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use windmpc_model::Model;
use windmpc_runtime::mavlink::estimate::quaternion_zyx;
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use windmpc_runtime::wind::dlvr::Dlvr;

/// The vehicle's own system and component id (PX4 SITL's).
const OWN: (u8, u8) = (1, 1);

/// At most this many physics steps per pass (2 s at 1200 Hz): after a stall the vehicle
/// catches up over several passes instead of freezing the links.
const MAX_STEPS_PER_PASS: u32 = 2400;

/// What the receive threads leave for the loop.
#[derive(Default)]
struct SitlInbox {
    setpoint: Option<SET_ATTITUDE_TARGET_DATA>,
    setpoint_t: f64,
    setpoints: u64,
    setpoint_stamps: u64,
    commands: Vec<(usize, (u8, u8), COMMAND_LONG_DATA)>,
    param_requests: Vec<(usize, (u8, u8), String)>,
}

/// Commands and parameter requests of one pass: (link index, sender, request).
struct Requests {
    commands: Vec<(usize, (u8, u8), COMMAND_LONG_DATA)>,
    params: Vec<(usize, (u8, u8), String)>,
}

/// The statistics of the evaluation window and the offboard periods, beside the report.
#[derive(Default)]
struct Tally {
    /// The scenario clock's origin: the first OFFBOARD entry (s of wall time).
    scenario_start: Option<f64>,
    entry_point: [f64; 3],
    sq: [f64; 3],
    setpoints_this_second: u64,
    offboard_time: f64,
    offboard_setpoints: u64,
    /// The event of the last exit from OFFBOARD, while its setpoints are counted.
    after_exit: Option<usize>,
}

/// The simulated vehicle as a PX4-SITL-like MAVLink vehicle.
pub struct SitlVehicle<'m> {
    model: &'m Model,
    opts: &'m SitlOptions,
    rig: SimRig,
    field: Box<dyn WindField>,
    dlvr: Dlvr,
    position: Px4PositionControl,
    hold_point: [f64; 3],
    commander: Commander,
    streams: Streams,
    links: Vec<Link>,
    inbox: Arc<Mutex<SitlInbox>>,
    /// The last SET_ATTITUDE_TARGET received.
    setpoint: Option<SET_ATTITUDE_TARGET_DATA>,
    /// The last decoded pitot reading: (sample time, Pa), and the sample time last sent.
    latest_pitot: Option<(f64, f64)>,
    pitot_sent_t: f64,
    next_heartbeat: f64,
    next_status: f64,
    report: SitlReport,
    tally: Tally,
}

/// m, NED z of the ground in the simulation's frame (origin at the hover point).
const GROUND_Z: f64 = HOVER_ALTITUDE;

/// The MAVLink local frame (ground at z = 0) of a simulation-frame position.
fn to_local(p: [f64; 3]) -> [f64; 3] {
    [p[0], p[1], p[2] - HOVER_ALTITUDE]
}

fn result(r: CommandResult) -> MavResult {
    match r {
        CommandResult::Accepted => MavResult::MAV_RESULT_ACCEPTED,
        CommandResult::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        CommandResult::Denied => MavResult::MAV_RESULT_DENIED,
        CommandResult::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
    }
}

fn reason_name(r: ModeReason) -> &'static str {
    match r {
        ModeReason::Command => "command",
        ModeReason::OffboardLoss => "failsafe: offboard setpoints lost",
        ModeReason::Landed => "landed",
    }
}

impl<'m> SitlVehicle<'m> {
    /// The vehicle of `model` with the rig of the `indoor` site (motion-capture-like estimate),
    /// its links open; `epoch` is the wall-clock origin of every receive stamp.
    pub fn new(model: &'m Model, opts: &'m SitlOptions, epoch: Instant) -> anyhow::Result<SitlVehicle<'m>> {
        let start = opts.landed.then(|| RigidBodyState::at_rest([0.0, 0.0, GROUND_Z], 0.0));
        let rig = SimRig::new(model, &BoomConfig::from_model(model), Site::Indoor, opts.seed, start);
        let field = wind_field(opts.wind, opts.seed, opts.duration.unwrap_or(600.0) + 60.0)?;
        let inbox = Arc::new(Mutex::new(SitlInbox::default()));
        let links = std::iter::once(&opts.mavlink)
            .chain(opts.gcs.as_ref())
            .enumerate()
            .map(|(i, url)| open_link(i, url, opts, &inbox, epoch))
            .collect::<anyhow::Result<Vec<Link>>>()?;
        let hover_command = rig.vehicle().hover_command();
        Ok(SitlVehicle {
            model,
            opts,
            position: rig.position_control(model),
            hold_point: rig.state().position,
            rig,
            field,
            dlvr: Dlvr::new(model.pitot.full_scale),
            commander: Commander::new(opts.commander, Px4Mode::POSITION, !opts.landed),
            streams: Streams::px4_onboard_defaults(),
            links,
            inbox,
            setpoint: None,
            latest_pitot: None,
            pitot_sent_t: f64::NEG_INFINITY,
            next_heartbeat: 0.0,
            next_status: 1.0,
            report: SitlReport { hover_command, eval_window: opts.eval, ..SitlReport::default() },
            tally: Tally::default(),
        })
    }

    /// The first line `sitl` prints.
    pub fn banner(&self) -> String {
        let o = self.opts;
        format!(
            "sitl: {} (gcs {}), {} at {:.1} m, {}, wind {:?}, seed {}, hover command {:.4}",
            o.mavlink,
            o.gcs.as_deref().unwrap_or("none"),
            if o.landed { "landed, disarmed" } else { "armed, hovering" },
            if o.landed { 0.0 } else { HOVER_ALTITUDE },
            Px4Mode::POSITION.name(),
            o.wind,
            o.seed,
            self.report.hover_command
        )
    }

    /// One pass of the real-time loop at `wall` s; `false` once the inbox is unusable (a
    /// receive thread panicked while holding it).
    pub fn pass(&mut self, wall: f64) -> bool {
        let Some(requests) = self.drain_inbox() else { return false };
        let mut changes = self.answer_commands(wall, requests);
        changes.extend(self.commander.tick(wall));
        self.step_physics(wall, &mut changes);
        self.apply_mode_changes(&changes);
        self.send_heartbeat(wall);
        self.send_telemetry();
        self.print_status(wall);
        true
    }

    /// The report at the end of the run.
    pub fn finish(mut self) -> SitlReport {
        let n = self.report.eval_samples.max(1) as f64;
        self.report.rmse = self.tally.sq.map(|s| (s / n).sqrt());
        let t = &self.tally;
        self.report.offboard_setpoint_rate_hz =
            if t.offboard_time > 0.0 { t.offboard_setpoints as f64 / t.offboard_time } else { 0.0 };
        self.report
    }

    /// Takes what the receive threads left: the latest setpoint (proof of life for the
    /// commander, counted in or out of OFFBOARD), the commands and parameter requests.
    fn drain_inbox(&mut self) -> Option<Requests> {
        let (requests, setpoint_t, n) = {
            let mut ib = self.inbox.lock().ok()?;
            let n = std::mem::take(&mut ib.setpoint_stamps);
            self.setpoint = ib.setpoint.clone();
            let requests =
                Requests { commands: std::mem::take(&mut ib.commands), params: std::mem::take(&mut ib.param_requests) };
            (requests, ib.setpoint_t, n)
        };
        if n > 0 {
            self.commander.on_setpoint(setpoint_t);
            if self.commander.mode().is_offboard() {
                self.tally.offboard_setpoints += n;
            } else if let Some(i) = self.tally.after_exit {
                self.report.mode_events[i].setpoints_after += n;
            }
        }
        self.report.setpoints_received += n;
        self.tally.setpoints_this_second += n;
        Some(requests)
    }

    /// Acks every command on the link it came from, answers the parameter requests; the mode
    /// changes the commands made.
    fn answer_commands(&mut self, wall: f64, requests: Requests) -> Vec<ModeChange> {
        let mut changes = Vec::new();
        let landed_now = self.rig.state().position[2] >= GROUND_Z - 0.01;
        for (li, from, c) in requests.commands {
            let (res, change) = match c.command {
                MavCmd::MAV_CMD_DO_SET_MODE => self.commander.set_mode(wall, c.param1, c.param2, c.param3),
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                    (self.commander.arm_disarm(c.param1, c.param2, landed_now), None)
                }
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => (self.streams.set_interval(c.param1, c.param2), None),
                _ => (CommandResult::Unsupported, None),
            };
            changes.extend(change);
            let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: c.command,
                result: result(res),
                progress: 0,
                result_param2: 0,
                target_system: from.0,
                target_component: from.1,
            });
            let _ = self.links[li].send(&ack);
        }
        for (li, _, id) in requests.params {
            if id == windmpc_runtime::mavlink::inbox::HOVER_PARAM {
                let _ = self.links[li].send(&MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                    param_value: self.report.hover_command as f32,
                    param_count: 1,
                    param_index: 0,
                    param_id: id.as_str().into(),
                    param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                }));
            }
        }
        changes
    }

    /// Steps the rig up to `wall` s (at most [`MAX_STEPS_PER_PASS`]): the offboard setpoint
    /// in OFFBOARD, the position cascade otherwise, motors off when disarmed; the ground; the
    /// evaluation window's error.
    fn step_physics(&mut self, wall: f64, changes: &mut Vec<ModeChange>) {
        let target = (wall / self.rig.dt()) as u64;
        let mut steps = 0;
        while self.rig.step_index() < target && steps < MAX_STEPS_PER_PASS {
            let t = self.rig.time();
            let t_field = self.tally.scenario_start.map_or(0.0, |s| (t - s).max(0.0));
            let shifted = Shifted { inner: &*self.field, t_offset: t - t_field };
            if self.rig.pitot_due() {
                let s = self.rig.sample_pitot(&shifted);
                if let Ok(r) = self.dlvr.decode(&s.frame) {
                    self.latest_pitot = Some((t, r.dp_pa));
                }
            }
            let mode = self.commander.mode();
            if !self.commander.armed() {
                self.rig.vehicle_mut().set_rate_setpoint(RateSetpoint { body_rates: [0.0; 3], thrust: 0.0 });
            } else if mode.is_offboard() {
                if let Some(sp) = self.setpoint.as_ref().and_then(offboard_rates) {
                    self.rig.vehicle_mut().set_rate_setpoint(sp);
                }
            } else if self.rig.position_due()
                && let Some(e) = self.rig.try_estimate()
            {
                let period = self.rig.position_period();
                if mode == Px4Mode::LAND {
                    self.hold_point[2] = (self.hold_point[2] + LAND_SPEED * period).min(GROUND_Z + 0.5);
                }
                let pose = PoseEstimate { position: e.position, velocity: e.velocity, attitude: e.attitude };
                let sp = self.position.update(&pose, &self.hold_point, period);
                self.rig.vehicle_mut().set_rate_setpoint(sp);
            }
            let eval_due = self.rig.control_due();
            if self.rig.step(&shifted, Some(GROUND_Z)) && mode == Px4Mode::LAND {
                changes.extend(self.commander.landed(t));
            }
            let s = self.rig.state();
            if let Some(start) = self.tally.scenario_start {
                let tf = t - start;
                let (from, length) = self.opts.eval;
                if tf >= from && tf < from + length && eval_due {
                    for i in 0..3 {
                        let e = s.position[i] - self.tally.entry_point[i];
                        self.tally.sq[i] += e * e;
                    }
                    self.report.eval_samples += 1;
                }
            }
            if s.position.iter().any(|p| !p.is_finite()) {
                self.report.lost = true;
            }
            steps += 1;
        }
        if self.commander.mode().is_offboard() {
            self.tally.offboard_time += wall - self.report.wall_s;
        }
        self.report.wall_s = wall;
    }

    /// Each mode change: a heartbeat at once, a new hold point (outside OFFBOARD), the
    /// scenario clock (the first OFFBOARD entry), the event, a STATUSTEXT on a failsafe.
    fn apply_mode_changes(&mut self, changes: &[ModeChange]) {
        for ch in changes {
            if ch.to.is_offboard() {
                self.report.offboard_entries += 1;
                if self.tally.scenario_start.is_none() {
                    self.tally.scenario_start = Some(ch.t);
                    self.tally.entry_point = self.rig.state().position;
                    self.report.scenario_start = Some(ch.t);
                }
            } else {
                self.hold_point = self.rig.state().position;
                self.position = self.rig.position_control(self.model);
            }
            if ch.reason == ModeReason::OffboardLoss {
                self.report.failsafes += 1;
            }
            self.report.mode_events.push(ModeEvent {
                t: ch.t,
                from: ch.from.name(),
                to: ch.to.name(),
                reason: reason_name(ch.reason),
                setpoints_after: 0,
            });
            self.tally.after_exit = ch.from.is_offboard().then_some(self.report.mode_events.len() - 1);
            println!("sitl: t={:.3} mode {} -> {} ({})", ch.t, ch.from.name(), ch.to.name(), reason_name(ch.reason));
            self.send_all(&self.heartbeat());
            if ch.reason == ModeReason::OffboardLoss {
                let mut text = [0u8; 50];
                let msg = b"Failsafe: offboard lost, holding";
                text[..msg.len()].copy_from_slice(msg);
                self.send_all(&MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_WARNING,
                    text: text.into(),
                    id: 0,
                    chunk_seq: 0,
                }));
            }
        }
    }

    fn send_heartbeat(&mut self, wall: f64) {
        if wall >= self.next_heartbeat {
            self.next_heartbeat = wall + 1.0;
            self.send_all(&self.heartbeat());
        }
    }

    /// HEARTBEAT with PX4's custom mode and the armed flag.
    fn heartbeat(&self) -> MavMessage {
        let c = &self.commander;
        let mut base = MODE_FLAG_CUSTOM_MODE_ENABLED;
        if c.armed() {
            base |= MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: c.mode().custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::from_bits_truncate(base),
            system_status: if c.armed() { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
            mavlink_version: 3,
        })
    }

    fn send_all(&self, m: &MavMessage) {
        for l in &self.links {
            let _ = l.send(m);
        }
    }

    /// The state streams from the simulated estimate, the pitot from the last new reading,
    /// each at its interval.
    fn send_telemetry(&mut self) {
        let t_sim = self.rig.time();
        if self.streams.due_state(t_sim)
            && let Some(e) = self.rig.try_estimate()
        {
            let p = to_local(e.position);
            let q = quaternion_zyx(&e.euler).map(|v| v as f32);
            let ms = (e.t * 1e3) as u32;
            if self.streams.take(streams::LOCAL_POSITION_NED, t_sim) {
                self.send_all(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: ms,
                    x: p[0] as f32,
                    y: p[1] as f32,
                    z: p[2] as f32,
                    vx: e.velocity[0] as f32,
                    vy: e.velocity[1] as f32,
                    vz: e.velocity[2] as f32,
                }));
            }
            if self.streams.take(streams::ATTITUDE_QUATERNION, t_sim) {
                self.send_all(&MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: ms,
                    q1: q[0],
                    q2: q[1],
                    q3: q[2],
                    q4: q[3],
                    rollspeed: e.body_rates[0] as f32,
                    pitchspeed: e.body_rates[1] as f32,
                    yawspeed: e.body_rates[2] as f32,
                    repr_offset_q: [0.0; 4],
                }));
            }
            if self.streams.take(streams::ODOMETRY, t_sim) {
                let mut cov = [0.0f32; 21];
                cov[0] = f32::NAN;
                self.send_all(&MavMessage::ODOMETRY(ODOMETRY_DATA {
                    time_usec: (e.t * 1e6) as u64,
                    x: p[0] as f32,
                    y: p[1] as f32,
                    z: p[2] as f32,
                    q,
                    vx: e.velocity[0] as f32,
                    vy: e.velocity[1] as f32,
                    vz: e.velocity[2] as f32,
                    rollspeed: e.body_rates[0] as f32,
                    pitchspeed: e.body_rates[1] as f32,
                    yawspeed: e.body_rates[2] as f32,
                    pose_covariance: cov,
                    velocity_covariance: cov,
                    frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                    child_frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                    ..Default::default()
                }));
            }
        }
        if let Some((tp, dp)) = self.latest_pitot
            && tp > self.pitot_sent_t
            && self.streams.take(streams::SCALED_PRESSURE, t_sim)
        {
            self.pitot_sent_t = tp;
            self.send_all(&MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                time_boot_ms: (tp * 1e3) as u32,
                press_abs: 1013.25,
                press_diff: (dp / 100.0) as f32,
                temperature: 2000,
                temperature_press_diff: 0,
            }));
        }
    }

    fn print_status(&mut self, wall: f64) {
        if wall < self.next_status {
            return;
        }
        self.next_status = wall + 1.0;
        let p = to_local(self.rig.state().position);
        println!(
            "sitl: t {:.1} s | {} {} | pos ({:.2},{:.2},{:.2}) | setpoints {} /s | rx {}",
            wall,
            self.commander.mode().name(),
            if self.commander.armed() { "armed" } else { "disarmed" },
            p[0],
            p[1],
            p[2],
            self.tally.setpoints_this_second,
            self.links[0].stats().accepted
        );
        self.tally.setpoints_this_second = 0;
    }
}

/// The rate and thrust setpoint of a SET_ATTITUDE_TARGET that gives body rates (non-finite
/// values flown as zero, thrust clamped to [0, 1]); `None` when it gives no rates.
fn offboard_rates(sp: &SET_ATTITUDE_TARGET_DATA) -> Option<RateSetpoint> {
    let rates_given = sp.type_mask.bits() & 0b011 == 0;
    if !rates_given {
        return None;
    }
    let thrust = if sp.thrust.is_finite() { f64::from(sp.thrust).clamp(0.0, 1.0) } else { 0.0 };
    let body_rates = [sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate]
        .map(|v| if v.is_finite() { f64::from(v) } else { 0.0 });
    Some(RateSetpoint { body_rates, thrust })
}

/// Opens link `i` (`url`): what it receives for this vehicle goes to `inbox`.
fn open_link(
    i: usize,
    url: &str,
    opts: &SitlOptions,
    inbox: &Arc<Mutex<SitlInbox>>,
    epoch: Instant,
) -> anyhow::Result<Link> {
    let shared = inbox.clone();
    let handler = move |h: ::mavlink::MavHeader, m: MavMessage, t: f64| {
        let Ok(mut ib) = shared.lock() else { return };
        let from = (h.system_id as u8, h.component_id);
        let ours = |s: u8, c: u8| (s == 0 || s == OWN.0) && (c == 0 || c == OWN.1);
        match m {
            MavMessage::SET_ATTITUDE_TARGET(sp) if ours(sp.target_system, sp.target_component) => {
                ib.setpoint = Some(sp);
                ib.setpoint_t = t;
                ib.setpoints += 1;
                ib.setpoint_stamps += 1;
            }
            MavMessage::COMMAND_LONG(c) if ours(c.target_system, c.target_component) && ib.commands.len() < 256 => {
                ib.commands.push((i, from, c));
            }
            MavMessage::PARAM_REQUEST_READ(p)
                if ours(p.target_system, p.target_component) && ib.param_requests.len() < 256 =>
            {
                let id = p.param_id.to_str().unwrap_or("").to_string();
                ib.param_requests.push((i, from, id));
            }
            _ => {}
        }
    };
    let lo = LinkOptions { url: url.to_string(), own: OWN, accept: Accept::Any, signing: opts.signing.clone() };
    Ok(Link::open(&lo, epoch, handler)?)
}

/// A field queried on the scenario clock (`t - t_offset`).
struct Shifted<'a> {
    inner: &'a dyn WindField,
    t_offset: f64,
}

impl WindField for Shifted<'_> {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        self.inner.velocity(p, t - self.t_offset)
    }
}
