//! [`SitlVehicle`]: the simulated rig behind MAVLink, one pass of the loop split into its steps.
//!
//! ```text
//! pass(t):     drain_inbox        setpoints, commands, parameter requests, heartbeats since the last pass
//!              answer_commands    COMMAND_ACK for each (PX4's results), PARAM_VALUE, the commander's rules
//!              step_physics       the rig up to sim time t (the offboard setpoint or the mode's cascade)
//!              apply_mode_changes hold point, scenario clock, events, STATUSTEXT
//!              send_telemetry     the streams due (HEARTBEAT among them, 1 Hz)
//!              print_status       1 Hz
//! ```
//!
//! Every time the vehicle stamps (`time_boot_ms`, `time_usec`, the commander's clock) is its
//! own simulation time since boot, as PX4 SITL in lockstep stamps it.
use super::commander::{Availability, CommandResult, Commander, CommanderConfig, ModeChange, ModeReason, RTL, TAKEOFF};
use super::params::{self, Params, SetResult};
use super::streams::{self, Streams};
use super::{HOVER_ALTITUDE, ModeEvent, SitlOptions, SitlReport, wind_field};
use crate::closed_loop::Site;
use crate::estimate::StateEstimate;
use crate::plant::{RigidBodyState, rotation};
use crate::position_control::{PoseEstimate, Px4PositionControl, attitude_control};
use crate::rate_control::RateSetpoint;
use crate::rig::SimRig;
use crate::vehicle::BoomConfig;
use crate::wind_field::WindField;
use ::mavlink::dialects::common::{
    ALTITUDE_DATA, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, ATTITUDE_TARGET_DATA, AUTOPILOT_VERSION_DATA,
    AttitudeTargetTypemask, BATTERY_STATUS_DATA, COMMAND_ACK_DATA, ESTIMATOR_STATUS_DATA, EXTENDED_SYS_STATE_DATA,
    EstimatorStatusFlags, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, GpsFixType, HEARTBEAT_DATA, HIGHRES_IMU_DATA,
    HOME_POSITION_DATA, HighresImuUpdatedFlags, LOCAL_POSITION_NED_DATA, MESSAGE_INTERVAL_DATA, MavAutopilot,
    MavBatteryFunction, MavBatteryType, MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavParamType,
    MavProtocolCapability, MavResult, MavSeverity, MavState, MavSysStatusSensor, MavType, MavVtolState, ODOMETRY_DATA,
    PARAM_VALUE_DATA, SCALED_PRESSURE_DATA, SET_ATTITUDE_TARGET_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
    STATUSTEXT_DATA, SYS_STATUS_DATA, TIMESYNC_DATA,
};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use windmpc_model::Model;
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::estimate::quaternion_zyx;
use windmpc_runtime::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use windmpc_runtime::wind::dlvr::Dlvr;

/// The vehicle's own system and component id (PX4 SITL's).
const OWN: (u8, u8) = (1, 1);

/// At most this many physics steps per pass (2 s at 1200 Hz): after a stall the vehicle
/// catches up over several passes instead of freezing the links.
const MAX_STEPS_PER_PASS: u32 = 2400;

/// Hz, the barometer's rate: SCALED_PRESSURE carries its timestamp (PX4 SITL's baro).
const BARO_RATE: f64 = 50.0;

/// The last offboard setpoint.
#[derive(Debug, Clone)]
pub enum Offboard {
    /// A SET_ATTITUDE_TARGET (attitude quaternion and thrust).
    Attitude(SET_ATTITUDE_TARGET_DATA),
    /// A SET_POSITION_TARGET_LOCAL_NED (position, velocity or acceleration in local NED).
    Local(SET_POSITION_TARGET_LOCAL_NED_DATA),
}

/// A command from either COMMAND_LONG or COMMAND_INT, as PX4's `vehicle_command` holds it.
#[derive(Debug, Clone, Copy)]
struct Command {
    command: MavCmd,
    params: [f32; 7],
}

/// A parameter request: by name or index, a list, or a set.
#[derive(Debug, Clone)]
enum ParamRequest {
    Read(String, i16),
    List,
    Set(String, f32),
}

/// What the receive threads leave for the loop.
#[derive(Default)]
struct SitlInbox {
    setpoint: Option<Offboard>,
    /// Setpoints since the last drain.
    setpoint_stamps: u64,
    commands: Vec<(usize, (u8, u8), Command)>,
    param_requests: Vec<(usize, ParamRequest)>,
    /// `TIMESYNC` requests (`tc1 == 0`): the link, the sender, its `ts1`.
    timesync: Vec<(usize, (u8, u8), i64)>,
    gcs_heartbeats: u64,
    /// Per sender, the last MAVLink sequence number; the gaps seen.
    last_seq: Vec<((u8, u8), u8)>,
    sequence_gaps: u64,
}

/// Commands and parameter requests of one pass.
struct Requests {
    commands: Vec<(usize, (u8, u8), Command)>,
    params: Vec<(usize, ParamRequest)>,
    timesync: Vec<(usize, (u8, u8), i64)>,
}

/// The statistics of the evaluation window and the offboard periods, beside the report.
#[derive(Default)]
struct Tally {
    /// The scenario clock's origin: the first OFFBOARD entry (s of sim time).
    scenario_start: Option<f64>,
    entry_point: [f64; 3],
    sq: [f64; 3],
    sum: [f64; 3],
    setpoints_this_second: u64,
    offboard_time: f64,
    offboard_setpoints: u64,
    /// The event of the last exit from OFFBOARD, once a heartbeat has shown the new mode.
    after_exit: Option<usize>,
    /// The exit whose heartbeat has not gone out yet.
    exit_pending: Option<usize>,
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
    params: Params,
    streams: Streams,
    links: Vec<Link>,
    /// The fault relay in front of the `--mavlink` link (the frame faults).
    relay: Option<super::relay::Relay>,
    /// The wall-clock origin of the links' receive stamps.
    epoch: Instant,
    /// s of sim time of the last (re)boot: every stamp is time since it.
    boot: f64,
    /// s of sim time of the last state stamp sent: the estimate's latency jitters, and PX4's
    /// stamps never go backwards, so neither do ours.
    last_state_t: f64,
    inbox: Arc<Mutex<SitlInbox>>,
    setpoint: Option<Offboard>,
    /// The rate setpoint of the last attitude-control update (quaternion setpoints).
    attitude_rates: Option<RateSetpoint>,
    /// The last decoded pitot reading: (sample time, Pa); the reading and baro sample sent last.
    latest_pitot: Option<(f64, f64)>,
    pitot_sent_t: f64,
    /// The pitot sample time the last HIGHRES_IMU flagged as new.
    highres_pitot_t: f64,
    baro_sent_t: f64,
    next_status: f64,
    /// m above home, the altitude AUTO.TAKEOFF climbs to.
    takeoff_altitude: f64,
    /// s of sim time of the last pass.
    now: f64,
    report: SitlReport,
    tally: Tally,
}

/// m, NED z of the ground in the simulation's frame (origin at the hover point).
const GROUND_Z: f64 = HOVER_ALTITUDE;

/// The MAVLink local frame (ground at z = 0) of a simulation-frame position.
fn to_local(p: [f64; 3]) -> [f64; 3] {
    [p[0], p[1], p[2] - HOVER_ALTITUDE]
}

/// The simulation frame of a MAVLink local-frame position.
fn from_local(p: [f64; 3]) -> [f64; 3] {
    [p[0], p[1], p[2] + HOVER_ALTITUDE]
}

fn result(r: CommandResult) -> MavResult {
    match r {
        CommandResult::Accepted => MavResult::MAV_RESULT_ACCEPTED,
        CommandResult::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        CommandResult::Denied => MavResult::MAV_RESULT_DENIED,
        CommandResult::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        CommandResult::Failed => MavResult::MAV_RESULT_FAILED,
    }
}

/// A STATUSTEXT (truncated to its 50 characters).
pub fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    let mut bytes = [0u8; 50];
    let n = text.len().min(50);
    bytes[..n].copy_from_slice(&text.as_bytes()[..n]);
    MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: bytes.into(), id: 0, chunk_seq: 0 })
}

/// The commander's parameters from the table.
fn commander_config(p: &Params) -> CommanderConfig {
    CommanderConfig {
        offboard_loss_timeout: p.num("COM_OF_LOSS_T"),
        offboard_loss_action: p.num("COM_OBL_RC_ACT") as i32,
        disarm_land: p.num("COM_DISARM_LAND"),
        rc_loss_timeout: p.num("COM_RC_LOSS_T"),
        rc_loss_action: p.num("NAV_RCL_ACT") as i32,
        rc_loss_except: p.num("COM_RCL_EXCEPT") as i32,
        datalink_loss_timeout: p.num("COM_DL_LOSS_T"),
        datalink_loss_action: p.num("NAV_DLL_ACT") as i32,
    }
}

/// Heading (rad) of a `[w, x, y, z]` quaternion.
fn yaw_of(q: &[f64; 4]) -> f64 {
    (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
}

impl<'m> SitlVehicle<'m> {
    /// The vehicle of `model` with the rig of the `indoor` site (motion-capture-like estimate),
    /// its links open; `epoch` is the wall-clock origin of the links' receive stamps.
    pub fn new(model: &'m Model, opts: &'m SitlOptions, epoch: Instant) -> anyhow::Result<SitlVehicle<'m>> {
        let start = opts.landed.then(|| RigidBodyState::at_rest([0.0, 0.0, GROUND_Z], 0.0));
        let rig = SimRig::new(model, &BoomConfig::from_model(model), Site::Indoor, opts.seed, start);
        let field = wind_field(opts.wind, opts.seed, opts.duration.unwrap_or(600.0) * opts.speed + 60.0)?;
        let field: Box<dyn WindField> = if opts.wind_dir_deg != 0.0 {
            Box::new(crate::wind_field::Rotated { inner: field, angle: opts.wind_dir_deg.to_radians() })
        } else {
            field
        };
        let inbox = Arc::new(Mutex::new(SitlInbox::default()));
        // A `mem:` link's frames are moved by the caller (a lockstep test), who applies the
        // schedule's frame faults itself (`opts.faults.at(t)` into a `relay::FaultQueue`).
        let relay = if opts.faults.any_frame_fault() && !opts.mavlink.starts_with("mem:") {
            Some(super::relay::Relay::start(&opts.mavlink, opts.faults.clone(), opts.seed, opts.speed, epoch)?)
        } else {
            None
        };
        let links = open_links(opts, relay.as_ref(), &inbox, epoch)?;
        let hover_command = rig.vehicle().hover_command();
        let mut params = params::px4_defaults(hover_command, opts.rc, opts.commander.offboard_loss_timeout);
        for (name, value) in &opts.params {
            anyhow::ensure!(params.set(name, *value) != SetResult::Unknown, "--param {name}: no such parameter");
        }
        let have = Availability {
            global_position: opts.gps,
            local_position: true,
            home: opts.gps,
            rc_configured: opts.rc,
            landed: opts.landed,
        };
        let mode = if opts.rc || !opts.gps { Px4Mode::POSITION } else { Px4Mode::HOLD };
        let takeoff_altitude = params.num("MIS_TAKEOFF_ALT");
        let mut commander = Commander::new(commander_config(&params), mode, !opts.landed, have);
        commander.set_rc_lost(opts.rc_loss_at);
        Ok(SitlVehicle {
            model,
            opts,
            position: rig.position_control(model),
            hold_point: rig.state().position,
            rig,
            field,
            dlvr: Dlvr::new(model.pitot.full_scale),
            commander,
            params,
            streams: Streams::px4_onboard_defaults(),
            links,
            relay,
            epoch,
            boot: 0.0,
            last_state_t: f64::NEG_INFINITY,
            inbox,
            setpoint: None,
            attitude_rates: None,
            latest_pitot: None,
            pitot_sent_t: f64::NEG_INFINITY,
            highres_pitot_t: f64::NEG_INFINITY,
            baro_sent_t: f64::NEG_INFINITY,
            next_status: 1.0,
            takeoff_altitude,
            now: 0.0,
            report: SitlReport { hover_command, eval_window: opts.eval, ..SitlReport::default() },
            tally: Tally::default(),
        })
    }

    /// The first line `sitl` prints.
    pub fn banner(&self) -> String {
        let o = self.opts;
        format!(
            "sitl: {} (gcs {}), {} at {:.1} m, {}, {}, {}, wind {:?}, seed {}, speed {}, hover command {:.4}",
            o.mavlink,
            o.gcs.as_deref().unwrap_or("none"),
            if o.landed { "landed, disarmed" } else { "armed, hovering" },
            if o.landed { 0.0 } else { HOVER_ALTITUDE },
            self.commander.mode().name(),
            if o.rc { "RC" } else { "no RC" },
            if o.gps { "GPS" } else { "no GPS (local position only)" },
            o.wind,
            o.seed,
            o.speed,
            self.report.hover_command
        )
    }

    /// The current flight mode and arming state.
    pub fn mode(&self) -> (Px4Mode, bool) {
        (self.commander.mode(), self.commander.armed())
    }

    /// The true position in the MAVLink local frame (m, NED, ground at z = 0), not the estimate.
    pub fn true_position(&self) -> [f64; 3] {
        to_local(self.rig.state().position)
    }

    /// The open links, `--mavlink` first (new ones after a reboot); a lockstep test moves the
    /// frames of `mem:` links itself ([`Link::take_sent`], [`Link::receive`]).
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// A status or event line on stdout, unless `opts.quiet`.
    fn say(&self, line: std::fmt::Arguments<'_>) {
        if !self.opts.quiet {
            println!("{line}");
        }
    }

    /// One pass of the loop at sim time `t` s; `false` once the inbox is unusable (a receive
    /// thread panicked while holding it).
    pub fn pass(&mut self, t: f64, wall: f64) -> bool {
        self.now = t;
        if self.opts.faults.reboot_at().is_some_and(|r| t >= r && self.boot < r) {
            self.reboot(t);
        }
        let Some(requests) = self.drain_inbox(t) else { return false };
        let mut changes = self.answer_commands(t, requests);
        let tick = self.commander.tick(t);
        changes.extend(tick.change);
        if let Some(text) = &tick.text {
            self.send_all(&statustext(MavSeverity::MAV_SEVERITY_WARNING, text));
            self.say(format_args!("sitl: t={t:.3} {text}"));
        }
        self.step_physics(t, &mut changes);
        self.apply_mode_changes(&changes);
        self.send_telemetry(t);
        self.print_status(t);
        self.report.wall_s = wall;
        true
    }

    /// The autopilot restarts at `t`: its clock (every stamp) and its links' sequence numbers
    /// from zero, disarmed in its boot mode, the default streams; the parameters kept (PX4 saves
    /// them). A vehicle in the air falls: the motors stop with the autopilot.
    fn reboot(&mut self, t: f64) {
        self.say(format_args!("sitl: t={t:.3} rebooting the autopilot"));
        self.boot = t;
        self.last_state_t = t;
        self.links.clear();
        let mut reopened = None;
        // A listening link's old socket closes with its receive thread (within its 100 ms read
        // timeout): retry the bind for a while.
        for _ in 0..40 {
            match open_links(self.opts, self.relay.as_ref(), &self.inbox, self.epoch) {
                Ok(l) => {
                    reopened = Some(l);
                    break;
                }
                Err(_) => std::thread::sleep(std::time::Duration::from_millis(50)),
            }
        }
        self.links = reopened.unwrap_or_default();
        if let Ok(mut ib) = self.inbox.lock() {
            *ib = SitlInbox::default();
        }
        let from = self.commander.mode();
        let have = self.commander.availability();
        let mode = if self.opts.rc || !self.opts.gps { Px4Mode::POSITION } else { Px4Mode::HOLD };
        self.commander = Commander::new(commander_config(&self.params), mode, false, have);
        self.commander.set_rc_lost(self.opts.rc_loss_at);
        self.streams = Streams::px4_onboard_defaults();
        self.streams.rebase(t);
        self.setpoint = None;
        self.report.reboots += 1;
        self.report.mode_events.push(ModeEvent {
            t,
            from: from.name(),
            to: mode.name(),
            reason: "reboot",
            setpoints_after: 0,
        });
    }

    /// The report at the end of the run.
    pub fn finish(mut self) -> SitlReport {
        let n = self.report.eval_samples.max(1) as f64;
        self.report.rmse = self.tally.sq.map(|s| (s / n).sqrt());
        self.report.mean = self.tally.sum.map(|s| s / n);
        let t = &self.tally;
        self.report.offboard_setpoint_rate_hz =
            if t.offboard_time > 0.0 { t.offboard_setpoints as f64 / t.offboard_time } else { 0.0 };
        self.report.offboard_setpoints = t.offboard_setpoints;
        self.report.sim_s = self.now;
        if let Ok(ib) = self.inbox.lock() {
            self.report.sequence_gaps = ib.sequence_gaps;
        }
        self.report
    }

    /// Takes what the receive threads left: the latest setpoint (proof of life for the
    /// commander, counted in or out of OFFBOARD), the commands and parameter requests.
    fn drain_inbox(&mut self, t: f64) -> Option<Requests> {
        let (requests, n, gcs) = {
            let mut ib = self.inbox.lock().ok()?;
            let n = std::mem::take(&mut ib.setpoint_stamps);
            if n > 0 {
                self.setpoint = ib.setpoint.clone();
            }
            let requests = Requests {
                commands: std::mem::take(&mut ib.commands),
                params: std::mem::take(&mut ib.param_requests),
                timesync: std::mem::take(&mut ib.timesync),
            };
            (requests, n, std::mem::take(&mut ib.gcs_heartbeats))
        };
        if gcs > 0 {
            self.commander.on_gcs_heartbeat(t);
        }
        if n > 0 {
            self.commander.on_setpoint(t);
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

    fn send_param(&self, li: usize, index: usize) {
        if let Some((name, value)) = self.params.at(index) {
            let _ = self.links[li].send(&MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                param_value: value.wire(),
                param_count: self.params.count() as u16,
                param_index: index as u16,
                param_id: name.into(),
                param_type: if value.is_int() {
                    MavParamType::MAV_PARAM_TYPE_INT32
                } else {
                    MavParamType::MAV_PARAM_TYPE_REAL32
                },
            }));
        }
    }

    /// Acks every command on the link it came from with PX4's result, answers the parameter
    /// and `TIMESYNC` requests; the mode changes the commands made.
    fn answer_commands(&mut self, t: f64, requests: Requests) -> Vec<ModeChange> {
        // As PX4's MavlinkTimesync: every request (tc1 = 0, whatever its target) answered at
        // once with tc1 = our boot time in ns and ts1 mirrored, addressed to the requester.
        for &(li, from, ts1) in &requests.timesync {
            let _ = self.links[li].send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: (((t - self.boot).max(0.0) * 1e9) as i64).max(1),
                ts1,
                target_system: from.0,
                target_component: from.1,
            }));
        }
        let mut changes = Vec::new();
        for (li, from, c) in requests.commands {
            let p = c.params;
            let mut text = None;
            let res = match c.command {
                MavCmd::MAV_CMD_DO_SET_MODE => {
                    let o = self.commander.set_mode(t, p[0], p[1], p[2]);
                    changes.extend(o.change);
                    text = o.text;
                    o.result
                }
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                    let o = self.commander.arm_disarm(t, p[0], p[1]);
                    text = o.text;
                    if o.result == CommandResult::Accepted && self.commander.armed() {
                        // Armed on the ground: hold where it stands until a mode moves it.
                        self.hold_point = self.rig.state().position;
                        self.position = self.rig.position_control(self.model);
                    }
                    o.result
                }
                MavCmd::MAV_CMD_NAV_TAKEOFF | MavCmd::MAV_CMD_NAV_LAND | MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                    let mode = match c.command {
                        MavCmd::MAV_CMD_NAV_TAKEOFF => TAKEOFF,
                        MavCmd::MAV_CMD_NAV_LAND => Px4Mode::LAND,
                        _ => RTL,
                    };
                    if c.command == MavCmd::MAV_CMD_NAV_TAKEOFF {
                        // param7: the takeoff altitude AMSL; NaN: MIS_TAKEOFF_ALT above home.
                        self.takeoff_altitude = if p[6].is_finite() {
                            (f64::from(p[6]) - self.opts.home[2]).max(0.5)
                        } else {
                            self.params.num("MIS_TAKEOFF_ALT")
                        };
                    }
                    let o = self.commander.request_mode(t, mode);
                    changes.extend(o.change);
                    text = o.text;
                    o.result
                }
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.streams.set_interval(p[0], p[1]),
                #[allow(deprecated)]
                MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => match self.streams.interval_us(p[0]) {
                    Some(us) => {
                        let _ = self.links[li].send(&MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                            interval_us: us,
                            message_id: p[0] as u16,
                        }));
                        CommandResult::Accepted
                    }
                    None => CommandResult::Failed,
                },
                MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                    let id = p[0];
                    let sendable = |id: f32| {
                        (id != streams::HOME_POSITION as f32
                            && id != streams::GPS_RAW_INT as f32
                            && id != streams::GLOBAL_POSITION_INT as f32)
                            || self.opts.gps
                    };
                    if sendable(id) { self.streams.request_once(id) } else { CommandResult::Denied }
                }
                #[allow(deprecated)]
                MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                    self.streams.request_once(streams::AUTOPILOT_VERSION as f32)
                }
                _ => CommandResult::Unsupported,
            };
            if let Some(text) = text {
                let severity = if res == CommandResult::Accepted {
                    MavSeverity::MAV_SEVERITY_INFO
                } else {
                    MavSeverity::MAV_SEVERITY_CRITICAL
                };
                self.send_all(&statustext(severity, &text));
                self.say(format_args!("sitl: t={t:.3} {text}"));
            }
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
        for (li, req) in requests.params {
            match req {
                ParamRequest::List => (0..self.params.count()).for_each(|i| self.send_param(li, i)),
                ParamRequest::Read(name, index) => {
                    let i = if index >= 0 { Some(index as usize) } else { self.params.index_of(&name) };
                    match i.filter(|i| *i < self.params.count()) {
                        Some(i) => self.send_param(li, i),
                        None => self.unknown_param(li, &name),
                    }
                }
                ParamRequest::Set(name, wire) => match self.params.set(&name, wire) {
                    SetResult::Set(i, _) => {
                        self.commander.cfg = commander_config(&self.params);
                        self.send_param(li, i);
                    }
                    SetResult::Unknown => self.unknown_param(li, &name),
                },
            }
        }
        changes
    }

    fn unknown_param(&self, li: usize, name: &str) {
        let _ =
            self.links[li].send(&statustext(MavSeverity::MAV_SEVERITY_ERROR, &format!("[pm] unknown param: {name}")));
    }

    /// What the vehicle has and whether it is on the ground, for the commander.
    fn availability(&self) -> Availability {
        let s = self.rig.state();
        Availability {
            landed: s.position[2] >= GROUND_Z - 0.02 && s.velocity[2].abs() < 0.2,
            ..self.commander.availability()
        }
    }

    /// The rate setpoint of the offboard setpoint (`None`: keep the last one), at the cascade's
    /// period for attitude and position targets.
    fn offboard_setpoint(&mut self) -> Option<RateSetpoint> {
        match self.setpoint.clone()? {
            Offboard::Attitude(sp) => {
                let mask = sp.type_mask.bits();
                let thrust = if sp.thrust.is_finite() { f64::from(sp.thrust).clamp(0.0, 1.0) } else { 0.0 };
                let q = sp.q.map(f64::from);
                let qn = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                if mask & 128 == 0 && qn > 0.5 {
                    // The quaternion: PX4's attitude controller, at the cascade's period.
                    if self.rig.position_due()
                        && let Some(e) = self.rig.try_estimate()
                    {
                        let qd = q.map(|v| v / qn);
                        let r = rotation(&qd);
                        let body_z = [r[0][2], r[1][2], r[2][2]];
                        let g = &self.model.simulator.position_control;
                        let rates = attitude_control(
                            &e.attitude,
                            body_z,
                            yaw_of(&qd),
                            g.attitude_p,
                            g.rate_max_deg.map(f64::to_radians),
                        );
                        self.attitude_rates = Some(RateSetpoint { body_rates: rates, thrust });
                    }
                    self.attitude_rates
                } else if mask & 0b011 == 0 {
                    let body_rates = [sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate]
                        .map(|v| if v.is_finite() { f64::from(v) } else { 0.0 });
                    Some(RateSetpoint { body_rates, thrust })
                } else {
                    None
                }
            }
            Offboard::Local(sp) => {
                if !self.rig.position_due() {
                    return None;
                }
                let e = self.rig.try_estimate()?;
                let mask = sp.type_mask.bits();
                let g = &self.model.simulator.position_control;
                let mut target = e.position;
                for i in 0..3 {
                    let pos = [sp.x, sp.y, sp.z][i];
                    let vel = [sp.vx, sp.vy, sp.vz][i];
                    let acc = [sp.afx, sp.afy, sp.afz][i];
                    if mask & (1 << i) == 0 && pos.is_finite() {
                        target[i] = from_local([f64::from(sp.x), f64::from(sp.y), f64::from(sp.z)])[i];
                    } else if mask & (8 << i) == 0 && vel.is_finite() {
                        // The position P term then asks exactly this velocity.
                        target[i] = e.position[i] + f64::from(vel) / g.position_p[i];
                    } else if mask & (64 << i) == 0 && acc.is_finite() {
                        // The velocity P term then asks exactly this acceleration.
                        let v_sp = e.velocity[i] + f64::from(acc) / g.velocity_p[i];
                        target[i] = e.position[i] + v_sp / g.position_p[i];
                    } else {
                        target[i] = self.hold_point[i];
                    }
                }
                let pose = PoseEstimate { position: e.position, velocity: e.velocity, attitude: e.attitude };
                Some(self.position.update(&pose, &target, self.rig.position_period()))
            }
        }
    }

    /// Steps the rig up to sim time `t` (at most [`MAX_STEPS_PER_PASS`]): the offboard setpoint
    /// in OFFBOARD, the mode's cascade otherwise, motors off when disarmed; the ground; the
    /// evaluation window's error.
    fn step_physics(&mut self, t_end: f64, changes: &mut Vec<ModeChange>) {
        let target = (t_end / self.rig.dt()) as u64;
        let mut steps = 0;
        let t0 = self.rig.time();
        while self.rig.step_index() < target && steps < MAX_STEPS_PER_PASS {
            let t = self.rig.time();
            let t_field = self.tally.scenario_start.map_or(0.0, |s| (t - s).max(0.0));
            if self.rig.pitot_due() {
                let shifted = Shifted { inner: &*self.field, t_offset: t - t_field };
                let s = self.rig.sample_pitot(&shifted);
                if let Ok(r) = self.dlvr.decode(&s.frame) {
                    self.latest_pitot = Some((t, r.dp_pa));
                }
            }
            let mode = self.commander.mode();
            if !self.commander.armed() {
                self.rig.vehicle_mut().set_rate_setpoint(RateSetpoint { body_rates: [0.0; 3], thrust: 0.0 });
            } else if mode.is_offboard() {
                if let Some(sp) = self.offboard_setpoint() {
                    self.rig.vehicle_mut().set_rate_setpoint(sp);
                }
            } else if self.rig.position_due()
                && let Some(e) = self.rig.try_estimate()
            {
                let period = self.rig.position_period();
                if mode == Px4Mode::LAND {
                    let speed = self.params.num("MPC_LAND_SPEED");
                    self.hold_point[2] = (self.hold_point[2] + speed * period).min(GROUND_Z + 0.5);
                } else if mode == TAKEOFF {
                    let goal = GROUND_Z - self.takeoff_altitude.max(0.5);
                    self.hold_point[2] = goal;
                    if (e.position[2] - goal).abs() < 0.1 {
                        changes.extend(self.commander.finished(t, ModeReason::TakeoffDone));
                    }
                } else if mode == RTL {
                    self.hold_point[0] = 0.0;
                    self.hold_point[1] = 0.0;
                    if e.position[0].hypot(e.position[1]) < 0.3 {
                        changes.extend(self.commander.finished(t, ModeReason::RtlHome));
                    }
                }
                let pose = PoseEstimate { position: e.position, velocity: e.velocity, attitude: e.attitude };
                let sp = self.position.update(&pose, &self.hold_point, period);
                self.rig.vehicle_mut().set_rate_setpoint(sp);
            }
            let eval_due = self.rig.control_due();
            let shifted = Shifted { inner: &*self.field, t_offset: t - t_field };
            self.rig.step(&shifted, Some(GROUND_Z));
            let s = self.rig.state();
            if let Some(start) = self.tally.scenario_start {
                let tf = t - start;
                let (from, length) = self.opts.eval;
                if tf >= from && tf < from + length && eval_due {
                    for i in 0..3 {
                        let e = s.position[i] - self.tally.entry_point[i];
                        self.tally.sq[i] += e * e;
                        self.tally.sum[i] += e;
                    }
                    self.report.eval_samples += 1;
                }
            }
            if s.position.iter().any(|p| !p.is_finite()) {
                self.report.lost = true;
            }
            steps += 1;
        }
        let have = self.availability();
        self.commander.update(self.rig.time(), have);
        if self.commander.mode().is_offboard() {
            self.tally.offboard_time += self.rig.time() - t0;
        }
    }

    /// Each mode change: a new hold point (outside OFFBOARD), the scenario clock (the first
    /// OFFBOARD entry), the event. PX4 announces it in the next 1 Hz HEARTBEAT only.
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
            if ch.reason.is_failsafe() {
                self.report.failsafes += 1;
            }
            self.report.mode_events.push(ModeEvent {
                t: ch.t,
                from: ch.from.name(),
                to: ch.to.name(),
                reason: ch.reason.name(),
                setpoints_after: 0,
            });
            self.tally.after_exit = None;
            self.tally.exit_pending = ch.from.is_offboard().then_some(self.report.mode_events.len() - 1);
            self.say(format_args!(
                "sitl: t={:.3} mode {} -> {} ({})",
                ch.t,
                ch.from.name(),
                ch.to.name(),
                ch.reason.name()
            ));
            self.send_all(&statustext(MavSeverity::MAV_SEVERITY_INFO, &format!("Mode: {}", ch.to.name())));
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

    /// (lat, lon) in 1e-7 deg and the altitude AMSL in m of a simulation-frame position.
    fn global(&self, p: [f64; 3]) -> (i32, i32, f64) {
        let l = to_local(p);
        let (lat, lon) = super::latitude_longitude(self.opts.home, l[0], l[1]);
        ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32, self.opts.home[2] - l[2])
    }

    fn sys_status(&self, t: f64) -> MavMessage {
        use MavSysStatusSensor as S;
        let mut present = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S::MAV_SYS_STATUS_SENSOR_3D_MAG
            | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
            | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | S::MAV_SYS_STATUS_AHRS
            | S::MAV_SYS_STATUS_SENSOR_BATTERY
            | S::MAV_SYS_STATUS_PREARM_CHECK;
        present |= if self.opts.gps { S::MAV_SYS_STATUS_SENSOR_GPS } else { S::MAV_SYS_STATUS_SENSOR_VISION_POSITION };
        if self.opts.rc {
            present |= S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER;
        }
        let mut health = present;
        if !self.commander.rc_ok(t) {
            health.remove(S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER);
        }
        let mode = self.commander.mode();
        let armable = mode != Px4Mode::LAND && mode != RTL && self.commander.can_run(mode, t);
        if !armable {
            health.remove(S::MAV_SYS_STATUS_PREARM_CHECK);
        }
        let (volts, amps, remaining) = self.battery(t);
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: present,
            onboard_control_sensors_health: health,
            load: 200,
            voltage_battery: (volts * 1e3) as u16,
            current_battery: (amps * 100.0) as i16,
            battery_remaining: remaining as i8,
            ..Default::default()
        })
    }

    /// A simple 4S battery: (V, A, %), draining over 30 min of flight.
    fn battery(&self, t: f64) -> (f64, f64, f64) {
        let remaining = (100.0 - t / 18.0).clamp(0.0, 100.0);
        let volts = 4.0 * (3.5 + 0.7 * remaining / 100.0);
        let amps = if self.commander.armed() { 18.0 } else { 0.4 };
        (volts, amps, remaining)
    }

    /// The streams due at sim time `t`, from the simulated estimate (motion-capture-like noise
    /// and latency), the pitot from its last new reading.
    fn send_telemetry(&mut self, t: f64) {
        let us = ((t - self.boot) * 1e6) as u64;
        if self.streams.take(streams::HEARTBEAT, t) {
            self.send_all(&self.heartbeat());
            // The exit from OFFBOARD is visible from now: count the setpoints after it.
            if let Some(i) = self.tally.exit_pending.take() {
                self.tally.after_exit = Some(i);
            }
        }
        if self.streams.take(streams::SYS_STATUS, t) {
            self.send_all(&self.sys_status(t));
        }
        if self.streams.take(streams::EXTENDED_SYS_STATE, t) {
            let landed = self.availability().landed;
            let mode = self.commander.mode();
            let state = if !landed && mode == Px4Mode::LAND {
                MavLandedState::MAV_LANDED_STATE_LANDING
            } else if mode == TAKEOFF && self.commander.armed() {
                MavLandedState::MAV_LANDED_STATE_TAKEOFF
            } else if landed {
                MavLandedState::MAV_LANDED_STATE_ON_GROUND
            } else {
                MavLandedState::MAV_LANDED_STATE_IN_AIR
            };
            self.send_all(&MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: state,
            }));
        }
        if self.streams.take(streams::ATTITUDE_TARGET, t) {
            // PX4's: the thrust of the setpoint flown (its hold's, or ours in OFFBOARD).
            let sp = self.rig.vehicle().setpoint();
            self.send_all(&MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA {
                time_boot_ms: (us / 1000) as u32,
                q: [1.0, 0.0, 0.0, 0.0],
                body_roll_rate: sp.body_rates[0] as f32,
                body_pitch_rate: sp.body_rates[1] as f32,
                body_yaw_rate: sp.body_rates[2] as f32,
                thrust: sp.thrust as f32,
                type_mask: AttitudeTargetTypemask::empty(),
            }));
        }
        if self.streams.take(streams::ESTIMATOR_STATUS, t) {
            // EKF2's solution flags: a position source fused (GPS or vision), or, without an
            // estimate, constant-position mode (attitude and height only).
            let flags =
                if self.rig.try_estimate().is_some() { 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512 } else { 1 | 4 | 32 | 128 };
            self.send_all(&MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
                time_usec: us,
                flags: EstimatorStatusFlags::from_bits_truncate(flags),
                ..Default::default()
            }));
        }
        if self.streams.take(streams::BATTERY_STATUS, t) {
            let (volts, amps, remaining) = self.battery(t);
            let mut voltages = [u16::MAX; 10];
            voltages[..4].fill((volts / 4.0 * 1e3) as u16);
            self.send_all(&MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                current_consumed: (t / 3600.0 * amps * 1e3) as i32,
                energy_consumed: -1,
                temperature: i16::MAX,
                voltages,
                current_battery: (amps * 100.0) as i16,
                id: 0,
                battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                battery_remaining: remaining as i8,
                time_remaining: 0,
                ..Default::default()
            }));
        }
        if self.streams.take(streams::AUTOPILOT_VERSION, t) {
            use MavProtocolCapability as C;
            self.send_all(&MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
                capabilities: C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                    | C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                uid: 0x7769_6e64_6d70_6301,
                // PX4 v1.15.0, release type FIRMWARE_VERSION_TYPE_OFFICIAL (255).
                flight_sw_version: (1 << 24) | (15 << 16) | 255,
                vendor_id: 0,
                product_id: 0,
                ..Default::default()
            }));
        }
        let gps = self.opts.gps;
        if gps && self.streams.take(streams::HOME_POSITION, t) {
            let [lat, lon, alt] = self.opts.home;
            self.send_all(&MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (lat * 1e7).round() as i32,
                longitude: (lon * 1e7).round() as i32,
                altitude: (alt * 1e3).round() as i32,
                q: [1.0, 0.0, 0.0, 0.0],
                time_usec: us,
                ..Default::default()
            }));
        }
        let state_ids = [
            streams::LOCAL_POSITION_NED,
            streams::ATTITUDE_QUATERNION,
            streams::ATTITUDE,
            streams::ODOMETRY,
            streams::GLOBAL_POSITION_INT,
            streams::GPS_RAW_INT,
            streams::ALTITUDE,
        ];
        if self.streams.any_due(&state_ids, t)
            && let Some(e) = self.rig.try_estimate()
        {
            self.send_state(&e, t);
        }
        self.send_pressure(t);
        self.send_highres_imu(t);
    }

    /// The state streams due at `t` from the estimate `e`.
    fn send_state(&mut self, e: &StateEstimate, t: f64) {
        let p = to_local(e.position);
        let q = quaternion_zyx(&e.euler).map(|v| v as f32);
        let stamp = e.t.max(self.last_state_t);
        self.last_state_t = stamp;
        let ms = ((stamp - self.boot).max(0.0) * 1e3) as u32;
        let e_us = ((stamp - self.boot).max(0.0) * 1e6) as u64;
        if self.streams.take(streams::LOCAL_POSITION_NED, t) {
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
        if self.streams.take(streams::ATTITUDE_QUATERNION, t) {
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
        if self.streams.take(streams::ATTITUDE, t) {
            self.send_all(&MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: e.euler[0] as f32,
                pitch: e.euler[1] as f32,
                yaw: e.euler[2] as f32,
                rollspeed: e.body_rates[0] as f32,
                pitchspeed: e.body_rates[1] as f32,
                yawspeed: e.body_rates[2] as f32,
            }));
        }
        if self.streams.take(streams::ODOMETRY, t) {
            // PX4's ODOMETRY stream: pose in LOCAL_NED, velocity in the body frame (BODY_FRD).
            let r = rotation(&e.attitude);
            let v_body: [f64; 3] = std::array::from_fn(|j| (0..3).map(|i| r[i][j] * e.velocity[i]).sum());
            let mut cov = [0.0f32; 21];
            cov[0] = f32::NAN;
            self.send_all(&MavMessage::ODOMETRY(ODOMETRY_DATA {
                time_usec: e_us,
                x: p[0] as f32,
                y: p[1] as f32,
                z: p[2] as f32,
                q,
                vx: v_body[0] as f32,
                vy: v_body[1] as f32,
                vz: v_body[2] as f32,
                rollspeed: e.body_rates[0] as f32,
                pitchspeed: e.body_rates[1] as f32,
                yawspeed: e.body_rates[2] as f32,
                pose_covariance: cov,
                velocity_covariance: cov,
                frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                ..Default::default()
            }));
        }
        let (lat, lon, alt) = self.global(e.position);
        if self.streams.take(streams::ALTITUDE, t) {
            let rel = -p[2] as f32;
            self.send_all(&MavMessage::ALTITUDE(ALTITUDE_DATA {
                time_usec: e_us,
                altitude_monotonic: alt as f32,
                altitude_amsl: alt as f32,
                altitude_local: rel,
                altitude_relative: rel,
                altitude_terrain: f32::NAN,
                bottom_clearance: rel,
            }));
        }
        if !self.opts.gps {
            return;
        }
        let hdg = (e.euler[2].to_degrees().rem_euclid(360.0) * 100.0) as u16;
        if self.streams.take(streams::GLOBAL_POSITION_INT, t) {
            self.send_all(&MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat,
                lon,
                alt: (alt * 1e3) as i32,
                relative_alt: (-p[2] * 1e3) as i32,
                vx: (e.velocity[0] * 100.0) as i16,
                vy: (e.velocity[1] * 100.0) as i16,
                vz: (e.velocity[2] * 100.0) as i16,
                hdg,
            }));
        }
        if self.streams.take(streams::GPS_RAW_INT, t) {
            let ground_speed = e.velocity[0].hypot(e.velocity[1]);
            let cog = e.velocity[1].atan2(e.velocity[0]).to_degrees().rem_euclid(360.0);
            self.send_all(&MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                time_usec: e_us,
                lat,
                lon,
                alt: (alt * 1e3) as i32,
                eph: 70,
                epv: 110,
                vel: (ground_speed * 100.0) as u16,
                cog: (cog * 100.0) as u16,
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                satellites_visible: 12,
                alt_ellipsoid: (alt * 1e3) as i32,
                h_acc: 500,
                v_acc: 800,
                vel_acc: 200,
                hdg_acc: 0,
                yaw: 0,
            }));
        }
    }

    /// SCALED_PRESSURE as PX4 stamps it: sent when the baro or the differential pressure
    /// updated since the last one, `time_boot_ms` the baro's sample time, `press_diff` the
    /// latest differential reading (repeated until the next) plus the sensor's zero offset.
    fn send_pressure(&mut self, t: f64) {
        let baro_t = (t * BARO_RATE).floor() / BARO_RATE;
        let Some((tp, dp)) = self.latest_pitot else { return };
        if (tp > self.pitot_sent_t || baro_t > self.baro_sent_t) && self.streams.take(streams::SCALED_PRESSURE, t) {
            self.pitot_sent_t = tp;
            self.baro_sent_t = baro_t;
            let alt = self.global(self.rig.state().position).2;
            // The standard atmosphere's pressure at the vehicle's altitude, hPa.
            let press_abs = crate::px4::hil::isa(alt).0;
            self.send_all(&MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                time_boot_ms: ((baro_t - self.boot).max(0.0) * 1e3) as u32,
                press_abs: press_abs as f32,
                press_diff: ((dp + self.opts.dp_offset) / 100.0) as f32,
                temperature: 2000,
                temperature_press_diff: 2000,
            }));
        }
    }

    /// HIGHRES_IMU as PX4 v1.12's onboard link streams it (50 Hz, unasked): the pressures in Pa
    /// (`abs_pressure` and `diff_pressure`, where the MAVLink spec says hPa), bit 10 of
    /// `fields_updated` set when a new differential reading came in since the last message.
    fn send_highres_imu(&mut self, t: f64) {
        if !self.streams.take(streams::HIGHRES_IMU, t) {
            return;
        }
        let alt = self.global(self.rig.state().position).2;
        let press_abs = crate::px4::hil::isa(alt).0;
        let (tp, dp) = self.latest_pitot.unwrap_or((f64::NEG_INFINITY, 0.0));
        let fresh = tp > self.highres_pitot_t;
        self.highres_pitot_t = self.highres_pitot_t.max(tp);
        let fields = 0x1ff | 0x200 | if fresh { 0x400 } else { 0 };
        self.send_all(&MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
            time_usec: ((t - self.boot).max(0.0) * 1e6) as u64,
            zacc: -9.81,
            abs_pressure: (press_abs * 100.0) as f32,
            diff_pressure: (dp + self.opts.dp_offset) as f32,
            pressure_alt: alt as f32,
            temperature: 20.0,
            fields_updated: HighresImuUpdatedFlags::from_bits_truncate(fields),
            ..Default::default()
        }));
    }

    fn print_status(&mut self, t: f64) {
        if t < self.next_status {
            return;
        }
        self.next_status = t + 1.0;
        if self.opts.quiet {
            self.tally.setpoints_this_second = 0;
            return;
        }
        let p = to_local(self.rig.state().position);
        println!(
            "sitl: t {:.1} s | {} {} | pos ({:.2},{:.2},{:.2}) | setpoints {} /s | rx {}",
            t,
            self.commander.mode().name(),
            if self.commander.armed() { "armed" } else { "disarmed" },
            p[0],
            p[1],
            p[2],
            self.tally.setpoints_this_second,
            self.links.first().map_or(0, |l| l.stats().accepted)
        );
        self.tally.setpoints_this_second = 0;
    }
}

/// Opens the `--mavlink` link (through the fault relay if there is one) and the `--gcs` link.
fn open_links(
    opts: &SitlOptions,
    relay: Option<&super::relay::Relay>,
    inbox: &Arc<Mutex<SitlInbox>>,
    epoch: Instant,
) -> anyhow::Result<Vec<Link>> {
    let main = relay.map_or(opts.mavlink.as_str(), |r| r.vehicle_url.as_str());
    std::iter::once(main)
        .chain(opts.gcs.as_deref())
        .enumerate()
        .map(|(i, url)| open_link(i, url, opts, inbox, epoch))
        .collect()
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
    let handler = move |h: ::mavlink::MavHeader, m: MavMessage, _t: f64| {
        let Ok(mut ib) = shared.lock() else { return };
        let from = (h.system_id as u8, h.component_id);
        match ib.last_seq.iter().position(|(s, _)| *s == from) {
            Some(k) => {
                let gap = h.sequence.wrapping_sub(ib.last_seq[k].1).wrapping_sub(1);
                // A reordered or repeated frame is not a gap.
                if gap < 128 {
                    ib.sequence_gaps += u64::from(gap);
                }
                ib.last_seq[k].1 = h.sequence;
            }
            None if ib.last_seq.len() < 64 => ib.last_seq.push((from, h.sequence)),
            None => {}
        }
        let ours = |s: u8, c: u8| (s == 0 || s == OWN.0) && (c == 0 || c == OWN.1);
        let command = |command, params| Command { command, params };
        match m {
            MavMessage::HEARTBEAT(hb) if hb.mavtype == MavType::MAV_TYPE_GCS => ib.gcs_heartbeats += 1,
            MavMessage::SET_ATTITUDE_TARGET(sp) if ours(sp.target_system, sp.target_component) => {
                ib.setpoint = Some(Offboard::Attitude(sp));
                ib.setpoint_stamps += 1;
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)
                if ours(sp.target_system, sp.target_component)
                    && sp.coordinate_frame == MavFrame::MAV_FRAME_LOCAL_NED =>
            {
                ib.setpoint = Some(Offboard::Local(sp));
                ib.setpoint_stamps += 1;
            }
            MavMessage::COMMAND_LONG(c) if ours(c.target_system, c.target_component) && ib.commands.len() < 256 => {
                let p = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
                ib.commands.push((i, from, command(c.command, p)));
            }
            MavMessage::COMMAND_INT(c) if ours(c.target_system, c.target_component) && ib.commands.len() < 256 => {
                let p = [c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z];
                ib.commands.push((i, from, command(c.command, p)));
            }
            MavMessage::PARAM_REQUEST_READ(p)
                if ours(p.target_system, p.target_component) && ib.param_requests.len() < 256 =>
            {
                let id = p.param_id.to_str().unwrap_or("").to_string();
                ib.param_requests.push((i, ParamRequest::Read(id, p.param_index)));
            }
            MavMessage::TIMESYNC(ts) if ts.tc1 == 0 && ib.timesync.len() < 64 => ib.timesync.push((i, from, ts.ts1)),
            MavMessage::PARAM_REQUEST_LIST(p) if ours(p.target_system, p.target_component) => {
                ib.param_requests.push((i, ParamRequest::List));
            }
            MavMessage::PARAM_SET(p) if ours(p.target_system, p.target_component) && ib.param_requests.len() < 256 => {
                let id = p.param_id.to_str().unwrap_or("").to_string();
                ib.param_requests.push((i, ParamRequest::Set(id, p.param_value)));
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
