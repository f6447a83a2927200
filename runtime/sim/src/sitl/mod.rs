//! `windmpc sitl`: the simulator's vehicle ([`crate::SimVehicle`]: 6-DOF plant under PX4's
//! rate loop) as a MAVLink vehicle that behaves like PX4 SITL on the offboard-relevant points.
//!
//! # What this module owns
//!
//! - [`commander`]: modes, arming, the OFFBOARD proof-of-life rule, the offboard-loss failsafe;
//! - [`streams`]: telemetry at the intervals asked with `MAV_CMD_SET_MESSAGE_INTERVAL`;
//! - here: the real-time loop that ties the plant, the PX4-like position controller
//!   ([`crate::position_control`]), the simulated pitot and estimate, and the links.
//!
//! # Behaviour
//!
//! ```text
//! real time, physics at simulator.physics_rate (1200 Hz), caught up every ~1 ms:
//!   OFFBOARD:           the last SET_ATTITUDE_TARGET (rates + normalized thrust) -> rate loop
//!   POSCTL, AUTO.LOITER: PX4 position cascade (100 Hz) holding where the mode was entered
//!   AUTO.LAND:          the cascade descending at 0.7 m/s, disarm on the ground
//!   disarmed:           motors off; the ground (local z = 0) holds the vehicle
//! links (--mavlink, and --gcs for a pilot's ground station): every COMMAND_LONG gets a
//!   COMMAND_ACK; HEARTBEAT at 1 Hz and at once on a mode change (PX4 packs the mode as
//!   main << 16 | sub << 24); PARAM_VALUE for MPC_THR_HOVER (the plant's hover command);
//!   LOCAL_POSITION_NED, ATTITUDE_QUATERNION, ODOMETRY from the simulated estimate
//!   (motion-capture-like noise and latency), SCALED_PRESSURE.press_diff from the simulated
//!   DLVR (decoded frame, hPa), each at its requested interval
//! ```
//!
//! Frames: the simulation's frame has its origin at the hover point (so the wind fields see the
//! vehicle where the in-process experiments fly it); the MAVLink local frame is that shifted
//! by `HOVER_ALTITUDE` up, with the ground at local z = 0. The scenario clock of the wind field
//! starts when OFFBOARD is first entered (the paper enters offboard from a hover, then the gust
//! comes). Defaults like PX4 SITL: system 1, component 1, sends to 127.0.0.1:14540; starts
//! armed, hovering at 2 m in position mode; `--landed` starts on the ground, disarmed.
//! Deviation from PX4: the extra heartbeat on every mode change (PX4 waits for the next 1 Hz
//! one), which makes the offboard controller's reaction measurable to one period.

pub mod commander;
pub mod streams;

use crate::SimVehicle;
use crate::closed_loop::Site;
use crate::estimate::StateEstimator;
use crate::experiments::fields::{FieldSpec, build};
use crate::pitot::SimPitot;
use crate::plant::RigidBodyState;
use crate::position_control::{PoseEstimate, Px4PositionControl};
use crate::rate_control::RateSetpoint;
use crate::vehicle::BoomConfig;
use crate::wind_field::FanSetting;
use crate::wind_field::{Steady, WindField};
use ::mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavParamType, MavResult, MavSeverity, MavState, MavType,
    ODOMETRY_DATA, PARAM_VALUE_DATA, SCALED_PRESSURE_DATA, SET_ATTITUDE_TARGET_DATA, STATUSTEXT_DATA,
};
use commander::{CommandResult, Commander, CommanderConfig, ModeChange, ModeReason};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use streams::Streams;
use windmpc_model::Model;
use windmpc_runtime::mavlink::estimate::quaternion_zyx;
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use windmpc_runtime::mavlink::signing::SigningKey;
use windmpc_runtime::wind::dlvr::Dlvr;

/// m, the hover altitude above the ground at start.
pub const HOVER_ALTITUDE: f64 = 2.0;
/// m/s, AUTO.LAND descent rate.
pub const LAND_SPEED: f64 = 0.7;

/// The wind the vehicle flies in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindChoice {
    /// Still air.
    Calm,
    /// A steady headwind (m/s, toward -x).
    Steady(f64),
    /// The indoor fan gust (the `gust` experiment's field for this seed).
    Fan(FanSetting),
}

impl std::str::FromStr for WindChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "calm" => Ok(WindChoice::Calm),
            "fan" | "fan:high" => Ok(WindChoice::Fan(FanSetting::High)),
            "fan:low" => Ok(WindChoice::Fan(FanSetting::Low)),
            _ => match s.strip_prefix("steady:").map(str::parse::<f64>) {
                Some(Ok(v)) if v.is_finite() => Ok(WindChoice::Steady(v)),
                _ => Err(format!("`{s}`: expected calm, steady:SPEED, fan, fan:high or fan:low")),
            },
        }
    }
}

/// How to run the vehicle.
#[derive(Debug, Clone)]
pub struct SitlOptions {
    pub mavlink: String,
    pub gcs: Option<String>,
    pub landed: bool,
    pub wind: WindChoice,
    pub seed: u64,
    /// s of wall time to run (`None`: until killed).
    pub duration: Option<f64>,
    pub signing: Option<SigningKey>,
    pub commander: CommanderConfig,
    /// Scenario-clock window of the error statistics: `(from, length)` in s.
    pub eval: (f64, f64),
    /// Where to write the JSON report at the end.
    pub report: Option<std::path::PathBuf>,
}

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

/// One line of the event log and the JSON report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModeEvent {
    pub t: f64,
    pub from: &'static str,
    pub to: &'static str,
    pub reason: &'static str,
    /// Setpoints received after leaving OFFBOARD (filled while the next mode lasts).
    pub setpoints_after: u64,
}

/// The end-of-run report.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SitlReport {
    pub wall_s: f64,
    pub offboard_entries: u32,
    pub failsafes: u32,
    pub mode_events: Vec<ModeEvent>,
    pub setpoints_received: u64,
    /// Setpoints per second while in OFFBOARD.
    pub offboard_setpoint_rate_hz: f64,
    /// m, RMSE of the true position about the OFFBOARD entry point over the eval window.
    pub rmse: [f64; 3],
    pub eval_samples: u64,
    pub eval_window: (f64, f64),
    /// The scenario's first OFFBOARD entry, s of wall time.
    pub scenario_start: Option<f64>,
    pub hover_command: f64,
    pub lost: bool,
}

/// The wind field of a choice and seed.
pub fn wind_field(choice: WindChoice, seed: u64, duration: f64) -> anyhow::Result<Box<dyn WindField>> {
    Ok(match choice {
        WindChoice::Calm => Box::new(Steady { velocity: [0.0; 3] }),
        WindChoice::Steady(v) => Box::new(Steady::headwind(v)),
        WindChoice::Fan(fan) => build(&FieldSpec::FanSetting { fan, seed, duration })?.field,
    })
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

/// Runs the vehicle; prints status and event lines to stdout.
pub fn run(model: &Model, opts: &SitlOptions) -> anyhow::Result<SitlReport> {
    let boom = BoomConfig::from_model(model);
    let mut vehicle = SimVehicle::new(model, &boom);
    let dt = vehicle.dt();
    let hover = vehicle.hover_command();
    let ground_z = HOVER_ALTITUDE; // sim frame
    let to_local = |p: [f64; 3]| [p[0], p[1], p[2] - HOVER_ALTITUDE];
    if opts.landed {
        vehicle.plant_mut().set_state(RigidBodyState::at_rest([0.0, 0.0, ground_z], 0.0));
    }
    let field_len = opts.duration.unwrap_or(600.0) + 60.0;
    let field = wind_field(opts.wind, opts.seed, field_len)?;
    let props = vehicle.plant().mass_properties().clone();
    let mut estimator =
        StateEstimator::new(&Site::Indoor.estimate_noise(model), dt, opts.seed.wrapping_mul(3) ^ 0xe571);
    let mut pitot = SimPitot::new(model, &props, opts.seed.wrapping_mul(7) ^ 0x9170);
    let dlvr = Dlvr::new(model.pitot.full_scale);
    let pc = &model.simulator.position_control;
    let mut position = Px4PositionControl::new(pc, model.environment.gravity, hover);
    let physics_rate = model.simulator.physics_rate;
    let every = |rate: f64| ((physics_rate / rate).round() as u64).max(1);
    let position_every = every(pc.loop_rate);
    let pitot_every = every(model.pitot.sample_rate);

    let epoch = Instant::now();
    let inbox = Arc::new(Mutex::new(SitlInbox::default()));
    let own = (1u8, 1u8);
    let mut links = Vec::new();
    for (i, url) in std::iter::once(&opts.mavlink).chain(opts.gcs.as_ref()).enumerate() {
        let shared = inbox.clone();
        let handler = move |h: ::mavlink::MavHeader, m: MavMessage, t: f64| {
            let Ok(mut ib) = shared.lock() else { return };
            let from = (h.system_id as u8, h.component_id);
            let ours = |s: u8, c: u8| (s == 0 || s == own.0) && (c == 0 || c == own.1);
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
        let lo = LinkOptions { url: url.clone(), own, accept: Accept::Any, signing: opts.signing.clone() };
        links.push(Link::open(&lo, epoch, handler)?);
    }

    let mut commander = Commander::new(opts.commander, Px4Mode::POSITION, !opts.landed);
    let mut streams = Streams::px4_onboard_defaults();
    let mut hold_point = vehicle.state().position;
    let mut report = SitlReport { hover_command: hover, eval_window: opts.eval, ..SitlReport::default() };
    let mut scenario_start: Option<f64> = None;
    let mut entry_point = [0.0; 3];
    let mut sq = [0.0; 3];
    let mut last_setpoint_count = 0u64;
    let mut offboard_time = 0.0;
    let mut offboard_setpoints = 0u64;
    let mut after_exit: Option<usize> = None;
    let mut next_heartbeat = 0.0;
    let mut next_status = 1.0;
    let mut latest_pitot: Option<(f64, f64)> = None;
    let mut pitot_sent_t = f64::NEG_INFINITY;
    let mut k: u64 = 0;
    estimator.record(0.0, vehicle.state());
    let send_all = |links: &[Link], m: &MavMessage| {
        for l in links {
            let _ = l.send(m);
        }
    };
    let heartbeat = |c: &Commander| {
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
    };
    println!(
        "sitl: {} (gcs {}), {} at {:.1} m, {}, wind {:?}, seed {}, hover command {:.4}",
        opts.mavlink,
        opts.gcs.as_deref().unwrap_or("none"),
        if opts.landed { "landed, disarmed" } else { "armed, hovering" },
        if opts.landed { 0.0 } else { HOVER_ALTITUDE },
        Px4Mode::POSITION.name(),
        opts.wind,
        opts.seed,
        hover
    );

    loop {
        let wall = epoch.elapsed().as_secs_f64();
        if opts.duration.is_some_and(|d| wall >= d) {
            break;
        }
        // Commands and setpoints since the last pass.
        let (commands, params, setpoint, setpoint_t, n_setpoints) = {
            let Ok(mut ib) = inbox.lock() else { break };
            let n = ib.setpoint_stamps;
            ib.setpoint_stamps = 0;
            (
                std::mem::take(&mut ib.commands),
                std::mem::take(&mut ib.param_requests),
                ib.setpoint.clone(),
                ib.setpoint_t,
                n,
            )
        };
        if n_setpoints > 0 {
            commander.on_setpoint(setpoint_t);
            if commander.mode().is_offboard() {
                offboard_setpoints += n_setpoints;
            } else if let Some(i) = after_exit {
                report.mode_events[i].setpoints_after += n_setpoints;
            }
        }
        report.setpoints_received += n_setpoints;
        last_setpoint_count += n_setpoints;
        let mut changes: Vec<ModeChange> = Vec::new();
        let landed_now = vehicle.state().position[2] >= ground_z - 0.01;
        for (li, from, c) in commands {
            let (res, change) = match c.command {
                MavCmd::MAV_CMD_DO_SET_MODE => commander.set_mode(wall, c.param1, c.param2, c.param3),
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => (commander.arm_disarm(c.param1, c.param2, landed_now), None),
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => (streams.set_interval(c.param1, c.param2), None),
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
            let _ = links[li].send(&ack);
        }
        for (li, _, id) in params {
            if id == windmpc_runtime::mavlink::inbox::HOVER_PARAM {
                let _ = links[li].send(&MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                    param_value: hover as f32,
                    param_count: 1,
                    param_index: 0,
                    param_id: id.as_str().into(),
                    param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                }));
            }
        }
        changes.extend(commander.tick(wall));

        // Physics up to now.
        let target = (wall / dt) as u64;
        let mut steps = 0;
        while k < target && steps < 2400 {
            let t = k as f64 * dt;
            let t_field = scenario_start.map_or(0.0, |s| (t - s).max(0.0));
            let shifted = Shifted { inner: &*field, t_offset: t - t_field };
            if k.is_multiple_of(pitot_every) {
                let s = pitot.sample(t, vehicle.state(), &shifted);
                if let Ok(r) = dlvr.decode(&s.frame) {
                    latest_pitot = Some((t, r.dp_pa));
                }
            }
            let mode = commander.mode();
            if !commander.armed() {
                vehicle.set_rate_setpoint(RateSetpoint { body_rates: [0.0; 3], thrust: 0.0 });
            } else if mode.is_offboard() {
                if let Some(sp) = &setpoint {
                    let rates_given = sp.type_mask.bits() & 0b011 == 0;
                    let thrust = if sp.thrust.is_finite() { f64::from(sp.thrust).clamp(0.0, 1.0) } else { 0.0 };
                    if rates_given {
                        let r = [sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate]
                            .map(|v| if v.is_finite() { f64::from(v) } else { 0.0 });
                        vehicle.set_rate_setpoint(RateSetpoint { body_rates: r, thrust });
                    }
                }
            } else if k.is_multiple_of(position_every)
                && let Some(e) = estimator.estimate()
            {
                if mode == Px4Mode::LAND {
                    hold_point[2] = (hold_point[2] + LAND_SPEED * dt * position_every as f64).min(ground_z + 0.5);
                }
                let pose = PoseEstimate { position: e.position, velocity: e.velocity, attitude: e.attitude };
                vehicle.set_rate_setpoint(position.update(&pose, &hold_point, dt * position_every as f64));
            }
            vehicle.step(&shifted);
            // The ground.
            let s = *vehicle.state();
            if s.position[2] > ground_z && s.velocity[2] >= 0.0 {
                let mut g = RigidBodyState::at_rest([s.position[0], s.position[1], ground_z], 0.0);
                g.motor_thrust = s.motor_thrust;
                vehicle.plant_mut().set_state(g);
                if mode == Px4Mode::LAND {
                    changes.extend(commander.landed(t));
                }
            }
            let s = vehicle.state();
            estimator.record(t + dt, s);
            if let Some(start) = scenario_start {
                let tf = t - start;
                if tf >= opts.eval.0
                    && tf < opts.eval.0 + opts.eval.1
                    && k.is_multiple_of(every(1.0 / mpc_generated::generated::TS))
                {
                    for i in 0..3 {
                        let e = s.position[i] - entry_point[i];
                        sq[i] += e * e;
                    }
                    report.eval_samples += 1;
                }
            }
            if s.position.iter().any(|p| !p.is_finite()) {
                report.lost = true;
            }
            k += 1;
            steps += 1;
        }
        if commander.mode().is_offboard() {
            offboard_time += wall - report.wall_s;
        }
        report.wall_s = wall;

        // Mode changes: heartbeat at once, hold point, scenario clock, events.
        for ch in &changes {
            if ch.to.is_offboard() {
                report.offboard_entries += 1;
                if scenario_start.is_none() {
                    scenario_start = Some(ch.t);
                    entry_point = vehicle.state().position;
                    report.scenario_start = Some(ch.t);
                }
            } else {
                hold_point = vehicle.state().position;
                position = Px4PositionControl::new(pc, model.environment.gravity, hover);
            }
            if ch.reason == ModeReason::OffboardLoss {
                report.failsafes += 1;
            }
            report.mode_events.push(ModeEvent {
                t: ch.t,
                from: ch.from.name(),
                to: ch.to.name(),
                reason: reason_name(ch.reason),
                setpoints_after: 0,
            });
            after_exit = (ch.from.is_offboard()).then_some(report.mode_events.len() - 1);
            println!("sitl: t={:.3} mode {} -> {} ({})", ch.t, ch.from.name(), ch.to.name(), reason_name(ch.reason));
            send_all(&links, &heartbeat(&commander));
            if ch.reason == ModeReason::OffboardLoss {
                let mut text = [0u8; 50];
                let msg = b"Failsafe: offboard lost, holding";
                text[..msg.len()].copy_from_slice(msg);
                send_all(
                    &links,
                    &MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                        severity: MavSeverity::MAV_SEVERITY_WARNING,
                        text: text.into(),
                        id: 0,
                        chunk_seq: 0,
                    }),
                );
            }
        }
        if wall >= next_heartbeat {
            next_heartbeat = wall + 1.0;
            send_all(&links, &heartbeat(&commander));
        }

        // Telemetry.
        let t_sim = k as f64 * dt;
        let boot_ms = (t_sim * 1e3) as u32;
        if let Some(e) = streams.due_state(t_sim).then(|| estimator.estimate()).flatten() {
            let p = to_local(e.position);
            let q = quaternion_zyx(&e.euler).map(|v| v as f32);
            let ms = (e.t * 1e3) as u32;
            if streams.take(streams::LOCAL_POSITION_NED, t_sim) {
                send_all(
                    &links,
                    &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                        time_boot_ms: ms,
                        x: p[0] as f32,
                        y: p[1] as f32,
                        z: p[2] as f32,
                        vx: e.velocity[0] as f32,
                        vy: e.velocity[1] as f32,
                        vz: e.velocity[2] as f32,
                    }),
                );
            }
            if streams.take(streams::ATTITUDE_QUATERNION, t_sim) {
                send_all(
                    &links,
                    &MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                        time_boot_ms: ms,
                        q1: q[0],
                        q2: q[1],
                        q3: q[2],
                        q4: q[3],
                        rollspeed: e.body_rates[0] as f32,
                        pitchspeed: e.body_rates[1] as f32,
                        yawspeed: e.body_rates[2] as f32,
                        repr_offset_q: [0.0; 4],
                    }),
                );
            }
            if streams.take(streams::ODOMETRY, t_sim) {
                let mut cov = [0.0f32; 21];
                cov[0] = f32::NAN;
                send_all(
                    &links,
                    &MavMessage::ODOMETRY(ODOMETRY_DATA {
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
                    }),
                );
            }
        }
        if let Some((tp, dp)) = latest_pitot
            && tp > pitot_sent_t
            && streams.take(streams::SCALED_PRESSURE, t_sim)
        {
            pitot_sent_t = tp;
            send_all(
                &links,
                &MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                    time_boot_ms: (tp * 1e3) as u32,
                    press_abs: 1013.25,
                    press_diff: (dp / 100.0) as f32,
                    temperature: 2000,
                    temperature_press_diff: 0,
                }),
            );
        }
        let _ = boot_ms;

        if wall >= next_status {
            next_status = wall + 1.0;
            let s = vehicle.state();
            let p = to_local(s.position);
            println!(
                "sitl: t {:.1} s | {} {} | pos ({:.2},{:.2},{:.2}) | setpoints {} /s | rx {}",
                wall,
                commander.mode().name(),
                if commander.armed() { "armed" } else { "disarmed" },
                p[0],
                p[1],
                p[2],
                last_setpoint_count,
                links[0].stats().accepted
            );
            last_setpoint_count = 0;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let n = report.eval_samples.max(1) as f64;
    report.rmse = sq.map(|s| (s / n).sqrt());
    report.offboard_setpoint_rate_hz =
        if offboard_time > 0.0 { offboard_setpoints as f64 / offboard_time } else { 0.0 };
    println!(
        "sitl: done: offboard entries {}, failsafes {}, setpoints {}, offboard setpoint rate {:.1} Hz, rmse ({:.4}, {:.4}, {:.4}) m over {} samples",
        report.offboard_entries,
        report.failsafes,
        report.setpoints_received,
        report.offboard_setpoint_rate_hz,
        report.rmse[0],
        report.rmse[1],
        report.rmse[2],
        report.eval_samples
    );
    if let Some(path) = &opts.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    Ok(report)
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
