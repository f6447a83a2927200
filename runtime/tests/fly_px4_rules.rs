//! `fly`'s control loop ([`Flight::tick`]) against a model of PX4's commander, in lockstep on
//! an injected clock: the autopilot's frames go straight into the inbox with the receive times
//! of the simulated link, the loop ticks at the model's period, and what `fly` sends (a real UDP
//! link to a socket of this test, on a port the OS picks) is read back after each tick and acted
//! on as PX4 would.
//!
//! The commander rules played here, read from PX4's source (`src/modules/commander/`): every
//! SET_ATTITUDE_TARGET is offboard proof of life; OFFBOARD is granted with a recent signal;
//! AUTO.LOITER (Hold) needs a global position, POSCTL needs RC, AUTO.LAND is granted whenever
//! armed, a refused mode is answered TEMPORARILY_REJECTED; every COMMAND_ACK carries the
//! requester as target; HEARTBEAT at 1 Hz only (a mode change shows at the next one); in
//! OFFBOARD with the signal older than `COM_OF_LOSS_T` (1 s), checked at 10 Hz, the
//! offboard-loss failsafe fires (Land without RC). Frame loss is random, by a seeded generator.

use mavlink::MavHeader;
use mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, ATTITUDE_TARGET_DATA, COMMAND_ACK_DATA, ESTIMATOR_STATUS_DATA, EXTENDED_SYS_STATE_DATA,
    EstimatorStatusFlags, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavFrame, MavLandedState,
    MavMessage, MavModeFlag, MavParamType, MavResult, MavSeverity, MavState, MavType, MavVtolState, ODOMETRY_DATA,
    PARAM_VALUE_DATA,
};
use std::net::UdpSocket;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use windmpc_runtime::mavlink::flight::config::{FlyConfig, PitotSource};
use windmpc_runtime::mavlink::flight::{Flight, SteppedClock};
use windmpc_runtime::mavlink::link::{Accept, Gate, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::inbox::Inbox;
use windmpc_runtime::mavlink::px4::offboard::{Event, Phase, Why};
use windmpc_runtime::mavlink::px4::pitot_zero::PitotZero;
use windmpc_runtime::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};

const TS: f64 = mpc_generated::generated::TS;
const COM_OF_LOSS_T: f64 = 1.0;
const OWN: (u8, u8) = (1, 191);

/// A small seeded generator (SplitMix64) for the frame loss.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The vehicle's side: PX4's commander rules and its streams.
struct Px4 {
    mode: Px4Mode,
    armed: bool,
    global_position: bool,
    rc: bool,
    /// Telemetry stops from this time on (the estimator lost its source).
    telemetry_until: f64,
    /// A gap in the telemetry: (from, to).
    telemetry_gap: (f64, f64),
    /// Probability that a frame to fly is lost.
    loss: f64,
    /// PX4 SITL lockstep: the autopilot's clock runs at this real-time factor.
    rtf: f64,
    /// An estimator reset: from this time on the reported position is moved by this jump (m).
    reset: (f64, [f32; 3]),
    /// The state as one ODOMETRY (child frame BODY_FRD, its `reset_counter` counting the reset)
    /// instead of LOCAL_POSITION_NED + ATTITUDE_QUATERNION.
    odometry: bool,
    rng: Rng,
    seq: u8,
    next_heartbeat: f64,
    next_telemetry: f64,
    next_check: f64,
    last_signal: f64,
    /// When the offboard-loss failsafe fired.
    failsafe: Option<f64>,
    /// (time, mode) of every DO_SET_MODE fly sent.
    set_modes: Vec<(f64, Px4Mode)>,
    /// (time, kind) of every setpoint, and the largest setpoint gap in OFFBOARD: between two
    /// setpoints, and the age of the last one at each of the commander's 10 Hz checks (what its
    /// offboard-loss check measures), so a stream that stops and never resumes counts too.
    setpoints: Vec<(f64, u16)>,
    max_gap_in_offboard: f64,
    /// (time, mode) of every mode change.
    changes: Vec<(f64, Px4Mode)>,
    /// A ground station's DO_SET_MODE refusal, sent to every link (as PX4 does) at these times.
    gcs_refusals: Vec<f64>,
    /// PX4's SENS_DPRES_OFF (Pa), answered to PARAM_REQUEST_READ (`None`: never answered).
    dpres_off: Option<f32>,
    /// The acks of granted mode changes are lost on the link (fly sees the mode at the next
    /// heartbeat only).
    lose_granted_acks: bool,
    /// PX4's land detector (EXTENDED_SYS_STATE).
    landed: MavLandedState,
    /// EKF2's flags (ESTIMATOR_STATUS, 1 Hz) lose the horizontal aiding from this time on.
    estimator_bad_from: f64,
    /// A yaw reset: from this time on the reported heading is moved by this jump (rad).
    yaw_reset: (f64, f32),
    /// PX4's hold thrust, sent as ATTITUDE_TARGET at 10 Hz outside OFFBOARD (`None`: not sent).
    hover_thrust: Option<f32>,
    next_target: f64,
    /// (time, param id) of every PARAM_REQUEST_READ fly sent.
    param_requests: Vec<(f64, String)>,
    /// The other parameters PX4 answers (name, value, integer), as PX4 SITL v1.12 has them.
    params: Vec<(&'static str, f64, bool)>,
    /// (time, severity, text) of fly's STATUSTEXTs and (time, name) of its NAMED_VALUE_FLOATs
    /// that reached the ground station's link. PX4 v1.12 forwards through a buffer its GCS
    /// instance drains once per loop, resending the first message queued and marking the rest
    /// read: of fly's untargeted messages (HEARTBEAT, TIMESYNC, STATUSTEXT, NAMED_VALUE_FLOAT)
    /// that arrive in one tick, only the first gets there; the others are counted in `forward_lost`.
    texts: Vec<(f64, MavSeverity, String)>,
    named: Vec<(f64, String)>,
    forward_lost: u32,
}

/// PX4 SITL v1.12's values of the pre-flight check's parameters (its `param show`; no
/// MAV_x_CONFIG, no SENS_EN_DLVR in that build).
fn px4_sitl_params() -> Vec<(&'static str, f64, bool)> {
    vec![
        ("COM_OF_LOSS_T", 1.0, false),
        ("COM_OBL_ACT", 0.0, true),
        ("COM_OBL_RC_ACT", 0.0, true),
        ("COM_RC_OVERRIDE", 1.0, true),
        ("COM_RC_IN_MODE", 1.0, true),
        ("MAV_TYPE", 2.0, true),
        ("THR_MDL_FAC", 0.0, false),
        ("MPC_USE_HTE", 1.0, true),
        ("MAV_0_MODE", 0.0, true),
        ("MAV_1_MODE", 2.0, true),
        ("MAV_2_MODE", 0.0, true),
        ("MAV_0_RATE", 1200.0, true),
        ("MAV_1_RATE", 0.0, true),
        ("MAV_2_RATE", 0.0, true),
        ("MAV_0_FORWARD", 1.0, true),
        ("MAV_1_FORWARD", 0.0, true),
        ("MAV_2_FORWARD", 0.0, true),
    ]
}

impl Px4 {
    fn new(global_position: bool, rc: bool) -> Px4 {
        Px4 {
            mode: Px4Mode::POSITION,
            armed: true,
            global_position,
            rc,
            telemetry_until: f64::INFINITY,
            telemetry_gap: (f64::INFINITY, f64::INFINITY),
            loss: 0.0,
            rtf: 1.0,
            reset: (f64::INFINITY, [0.0; 3]),
            odometry: false,
            rng: Rng(7),
            seq: 0,
            next_heartbeat: 0.0,
            next_telemetry: 0.0,
            next_check: 0.0,
            last_signal: f64::NEG_INFINITY,
            failsafe: None,
            set_modes: Vec::new(),
            setpoints: Vec::new(),
            max_gap_in_offboard: 0.0,
            changes: Vec::new(),
            gcs_refusals: Vec::new(),
            dpres_off: None,
            param_requests: Vec::new(),
            params: px4_sitl_params(),
            texts: Vec::new(),
            named: Vec::new(),
            forward_lost: 0,
            lose_granted_acks: false,
            landed: MavLandedState::MAV_LANDED_STATE_IN_AIR,
            estimator_bad_from: f64::INFINITY,
            yaw_reset: (f64::INFINITY, 0.0),
            hover_thrust: None,
            next_target: 0.0,
        }
    }

    fn set_mode(&mut self, t: f64, mode: Px4Mode) {
        if mode != self.mode {
            self.mode = mode;
            self.changes.push((t, mode));
        }
    }

    /// One frame to fly at `t`, unless the link loses it (its sequence number is spent either way).
    fn emit(&mut self, inbox: &Mutex<Inbox>, t: f64, msg: &MavMessage) {
        let header = MavHeader { system_id: 1, component_id: 1, sequence: self.seq };
        self.seq = self.seq.wrapping_add(1);
        if self.rng.uniform() >= self.loss {
            inbox.lock().unwrap().on_message(&header, msg, t);
        }
    }

    fn heartbeat(&self) -> MavMessage {
        let mut base = MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::from_bits_truncate(base),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    /// Everything the vehicle does up to `t` (1 ms steps): streams, the commander's check.
    fn run_until(&mut self, inbox: &Mutex<Inbox>, t: f64) {
        loop {
            let next = self.next_heartbeat.min(self.next_telemetry).min(self.next_check);
            if next > t {
                return;
            }
            if next == self.next_check {
                self.next_check += 0.1;
                if self.mode.is_offboard() {
                    self.max_gap_in_offboard = self.max_gap_in_offboard.max(next - self.last_signal);
                }
                if self.mode.is_offboard() && next - self.last_signal > COM_OF_LOSS_T && self.failsafe.is_none() {
                    self.failsafe = Some(next);
                    let fallback = if self.rc { Px4Mode::POSITION } else { Px4Mode::LAND };
                    self.set_mode(next, fallback);
                }
                for k in 0..self.gcs_refusals.len() {
                    if (self.gcs_refusals[k] - next).abs() < 0.05 {
                        let ack = ack(MavResult::MAV_RESULT_DENIED, (255, 190));
                        self.emit(inbox, next, &ack);
                    }
                }
            } else if next == self.next_heartbeat {
                self.next_heartbeat += 1.0;
                let hb = self.heartbeat();
                self.emit(inbox, next, &hb);
                // PX4's land detector: in the air (it streams this at 5 Hz; once a second here).
                let landed = MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                    vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                    landed_state: self.landed,
                });
                self.emit(inbox, next, &landed);
                // EKF2's solution flags: a GPS hover; without aiding, constant-position mode.
                let flags = if next >= self.estimator_bad_from { 1 | 4 | 32 | 128 } else { 831 };
                let status = MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
                    flags: EstimatorStatusFlags::from_bits_truncate(flags),
                    ..Default::default()
                });
                self.emit(inbox, next, &status);
                if let Some(thrust) = self.hover_thrust {
                    // PX4's ATTITUDE_TARGET at 10 Hz: its hold's thrust (ours in OFFBOARD).
                    while self.next_target < next + 1.0 {
                        let t_msg = self.next_target;
                        self.next_target += 0.1;
                        if !self.mode.is_offboard() {
                            let at = MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA { thrust, ..Default::default() });
                            self.emit(inbox, t_msg, &at);
                        }
                    }
                }
            } else {
                self.next_telemetry += 0.02;
                let gap = next >= self.telemetry_gap.0 && next < self.telemetry_gap.1;
                if next < self.telemetry_until && !gap {
                    let ms = (40_000.0 + self.rtf * next * 1e3).round() as u32;
                    let j = if next >= self.reset.0 { self.reset.1 } else { [0.0; 3] };
                    if self.odometry {
                        let odometry = MavMessage::ODOMETRY(ODOMETRY_DATA {
                            time_usec: u64::from(ms) * 1000,
                            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                            x: 1.0 + j[0],
                            y: -2.0 + j[1],
                            z: -2.0 + j[2],
                            q: [1.0, 0.0, 0.0, 0.0],
                            reset_counter: u8::from(next >= self.reset.0),
                            ..Default::default()
                        });
                        self.emit(inbox, next + 0.0005, &odometry);
                        continue;
                    }
                    let pos = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                        time_boot_ms: ms,
                        x: 1.0 + j[0],
                        y: -2.0 + j[1],
                        z: -2.0 + j[2],
                        ..Default::default()
                    });
                    let yaw = if next >= self.yaw_reset.0 { self.yaw_reset.1 } else { 0.0 };
                    let att = MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                        time_boot_ms: ms,
                        q1: (0.5 * yaw).cos(),
                        q4: (0.5 * yaw).sin(),
                        ..Default::default()
                    });
                    self.emit(inbox, next + 0.0005, &pos);
                    self.emit(inbox, next + 0.0005, &att);
                }
            }
        }
    }

    /// Acts on what fly sent in the tick at `t`.
    fn receive(&mut self, inbox: &Mutex<Inbox>, t: f64, socket: &UdpSocket) {
        let mut gate = Gate::new(Accept::Any, None);
        let mut buf = [0u8; 2048];
        let mut msgs = Vec::new();
        while let Ok(n) = socket.recv(&mut buf) {
            gate.admit_datagram(&buf[..n], |_, _, m| msgs.push(m));
        }
        let mut forwarded = 0;
        for m in msgs {
            let untargeted = matches!(
                m,
                MavMessage::HEARTBEAT(_)
                    | MavMessage::TIMESYNC(_)
                    | MavMessage::STATUSTEXT(_)
                    | MavMessage::NAMED_VALUE_FLOAT(_)
            );
            forwarded += u32::from(untargeted);
            // PX4 handles it either way; only its copy for the ground station is lost.
            let lost = untargeted && forwarded > 1;
            self.forward_lost += u32::from(lost);
            match m {
                MavMessage::SET_ATTITUDE_TARGET(sp) => {
                    if self.mode.is_offboard() {
                        self.max_gap_in_offboard = self.max_gap_in_offboard.max(t - self.last_signal);
                    }
                    self.setpoints.push((t, u16::from(sp.type_mask.bits())));
                    self.last_signal = t;
                }
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                    let mode = Px4Mode::from_set_mode_params(c.param1, c.param2, c.param3).expect("custom mode");
                    self.set_modes.push((t, mode));
                    let granted = match mode {
                        Px4Mode::OFFBOARD => t - self.last_signal < COM_OF_LOSS_T,
                        Px4Mode::HOLD => self.global_position,
                        Px4Mode::POSITION => self.rc,
                        Px4Mode::LAND => self.armed,
                        _ => false,
                    };
                    let result = if granted {
                        MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                    };
                    if granted {
                        self.set_mode(t, mode);
                    }
                    if !(granted && self.lose_granted_acks) {
                        self.emit(inbox, t + 0.002, &ack(result, OWN));
                    }
                }
                MavMessage::STATUSTEXT(_) | MavMessage::NAMED_VALUE_FLOAT(_) if lost => {}
                MavMessage::STATUSTEXT(st) => {
                    let text = st.text.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                    self.texts.push((t, st.severity, text));
                }
                MavMessage::NAMED_VALUE_FLOAT(v) => self.named.push((t, v.name.to_str().unwrap_or("").to_string())),
                MavMessage::PARAM_REQUEST_READ(r) => {
                    let id = r.param_id.to_str().unwrap_or("").to_string();
                    if let (Some(v), "SENS_DPRES_OFF") = (self.dpres_off, id.as_str()) {
                        let value = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                            param_value: v,
                            param_count: 1000,
                            param_index: 0,
                            param_id: r.param_id,
                            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                        });
                        self.emit(inbox, t + 0.003, &value);
                    }
                    // PX4 sends integers bytewise; a name it lacks gets no answer (v1.12).
                    if let Some(&(_, v, int)) = self.params.iter().find(|(n, _, _)| *n == id) {
                        let (param_value, param_type) = if int {
                            (f32::from_bits(v as i32 as u32), MavParamType::MAV_PARAM_TYPE_INT32)
                        } else {
                            (v as f32, MavParamType::MAV_PARAM_TYPE_REAL32)
                        };
                        let value = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                            param_value,
                            param_count: 1000,
                            param_index: 1,
                            param_id: r.param_id,
                            param_type,
                        });
                        self.emit(inbox, t + 0.003, &value);
                    }
                    self.param_requests.push((t, id));
                }
                _ => {}
            }
        }
    }
}

fn ack(result: MavResult, target: (u8, u8)) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        result,
        target_system: target.0,
        target_component: target.1,
        ..Default::default()
    })
}

/// fly's loop, a socket that receives what it sends, and the vehicle.
struct Bench {
    flight: Flight,
    link: Link,
    socket: UdpSocket,
    inbox: Mutex<Inbox>,
    px4: Px4,
    k: u64,
    /// (time, phase name, event) of every tick with an event.
    events: Vec<(f64, &'static str, Event)>,
    phases: Vec<(f64, &'static str)>,
    /// Times of the ticks without a fresh state.
    stale: Vec<f64>,
    /// (time, largest |roll|, |pitch| rate sent, reference position) of every tick.
    sent: Vec<(f64, f64, [f64; 3])>,
    /// (time, heading reference, estimated heading, thrust sent) of every tick.
    headings: Vec<(f64, f64, f64, f64)>,
}

impl Bench {
    fn new(px4: Px4) -> Bench {
        Bench::with_config(px4, |_| {})
    }

    fn with_config(px4: Px4, edit: impl FnOnce(&mut FlyConfig)) -> Bench {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.set_nonblocking(true).unwrap();
        let url = format!("udpout:{}", socket.local_addr().unwrap());
        let opts = LinkOptions { url, own: OWN, accept: Accept::FirstAutopilot, signing: None };
        let link = Link::open(&opts, Instant::now(), |_, _, _| {}).unwrap();
        let mut cfg = FlyConfig::default();
        cfg.thrust.hover_throttle = Some(0.5);
        cfg.telemetry.pitot = PitotSource::None;
        edit(&mut cfg);
        let mut flight = Flight::new(cfg, mpc_generated::DEFAULT_PARAMS, None, None);
        // Lockstep: the deadline reads a clock that does not move, so how fast this machine
        // (or qemu-user, for the Pi build) steps the solver never changes a result; the deadline
        // tests set a clock of their own.
        flight.set_work_clock(Box::new(SteppedClock::new(Arc::new(AtomicU64::new(0f64.to_bits())))));
        Bench {
            flight,
            link,
            socket,
            inbox: Mutex::new(Inbox::new(64)),
            px4,
            k: 0,
            events: Vec::new(),
            phases: Vec::new(),
            stale: Vec::new(),
            sent: Vec::new(),
            headings: Vec::new(),
        }
    }

    fn now(&self) -> f64 {
        self.k as f64 * TS
    }

    /// Ticks until `t_end` (s); `at(bench, t)` runs before each tick.
    fn run(&mut self, t_end: f64, mut at: impl FnMut(&mut Bench, f64)) {
        while self.now() < t_end {
            self.k += 1;
            let t = self.now();
            self.px4.run_until(&self.inbox, t);
            at(self, t);
            let r = self.flight.tick(t, &self.link, &self.inbox);
            if let Some(e) = r.event {
                self.events.push((t, r.phase.name(), e));
            }
            self.phases.push((t, r.phase.name()));
            if r.state.is_none() {
                self.stale.push(t);
            }
            let rate = r.setpoint.map_or(0.0, |sp| sp.rates[0].abs().max(sp.rates[1].abs()));
            self.sent.push((t, rate, [r.xref[0], r.xref[1], r.xref[2]]));
            let psi = r.state.map_or(f64::NAN, |s| s.x[8]);
            self.headings.push((t, r.xref[8], psi, r.setpoint.map_or(f64::NAN, |sp| sp.thrust)));
            // The datagrams are in the socket's buffer once send returned (loopback).
            self.px4.receive(&self.inbox, t, &self.socket);
        }
    }

    fn event(&self, f: impl Fn(&Event) -> bool) -> Option<(f64, Event)> {
        self.events.iter().find(|(_, _, e)| f(e)).map(|&(t, _, e)| (t, e))
    }

    fn offboard_entered(&self) -> f64 {
        self.event(|e| matches!(e, Event::OffboardEntered)).expect("offboard entered").0
    }
}

/// Indoors (no global position, no RC), the state lost in OFFBOARD: the shifted plan, then the
/// hand-over: Hold refused, Position refused, Land granted; setpoints never lapse while PX4 is
/// in OFFBOARD, PX4's offboard-loss failsafe never fires, and fly logs the mode PX4 shows.
#[test]
fn indoors_the_lost_state_hands_over_to_land_with_no_setpoint_gap_and_no_failsafe() {
    let mut px4 = Px4::new(false, false);
    px4.telemetry_until = 6.0;
    let mut b = Bench::new(px4);
    b.run(10.0, |_, _| {});
    let entered = b.offboard_entered();
    assert!(entered < 3.0, "offboard entered at {entered} s");
    let (t_start, start) = b.event(|e| matches!(e, Event::HandoverStarted(..))).expect("hand-over started");
    assert_eq!(start, Event::HandoverStarted(Why::CannotFly, Some(Px4Mode::HOLD)));
    let asked: Vec<Px4Mode> = b.px4.set_modes.iter().map(|&(_, m)| m).filter(|m| !m.is_offboard()).collect();
    assert_eq!(asked, [Px4Mode::HOLD, Px4Mode::POSITION, Px4Mode::LAND], "the chain, one request each");
    let (t_done, done) = b.event(|e| matches!(e, Event::HandedOver { .. })).expect("handed over");
    assert_eq!(done, Event::HandedOver { why: Why::CannotFly, granted: Px4Mode::LAND, asked: Some(Px4Mode::LAND) });
    assert_eq!(b.px4.failsafe, None, "PX4's offboard-loss failsafe fired");
    assert_eq!(b.px4.mode, Px4Mode::LAND);
    let gap = b.px4.max_gap_in_offboard;
    assert!(gap <= 1.5 * TS, "a setpoint gap of {gap} s while PX4 was in OFFBOARD");
    // After the plan ran out: level attitude + thrust (type_mask 7).
    let level = b.px4.setpoints.iter().filter(|&&(t, m)| t >= t_start && m == 7).count();
    // How many depends on the model's rate and how long its shifted plan lasts (s500: more than
    // 10; hexa at 20 Hz, its plan 0.5 s: 7) before PX4's 1 Hz heartbeat shows Land; the gap
    // bound above says they never lapsed.
    assert!(level >= 3, "{level} level setpoints during the hand-over");
    assert!(b.flight.stats.level_setpoints as usize == level);
    let granted_t = b.px4.changes.iter().find(|c| c.1 == Px4Mode::LAND).unwrap().0;
    eprintln!(
        "indoors: state lost at 6.00 s, hand-over began {t_start:.3} s, Land granted {:.3} s after, shown to fly {:.3} s after; max setpoint gap in OFFBOARD {:.1} ms",
        granted_t - t_start,
        t_done - t_start,
        gap * 1e3
    );
    assert!(t_done - t_start < 1.0 + 3.0 * TS, "PX4's next heartbeat within a second");
    // Passive after: nothing more sent.
    let last_request = b.px4.set_modes.last().unwrap().0;
    assert!(last_request < t_done && b.px4.setpoints.last().unwrap().0 <= t_done);
}

/// Outdoors with RC: a deliberate stop is granted Hold; the pilot then switches to Position.
/// fly must not ask for Hold again (today's machine did, up to four times).
#[test]
fn outdoors_after_the_hold_the_pilot_switches_to_position_and_fly_requests_nothing() {
    let mut b = Bench::new(Px4::new(true, true));
    let mut stopped = false;
    b.run(14.0, |b, t| {
        if t >= 5.0 && !stopped {
            stopped = true;
            b.flight.stop(t, &b.link, &b.inbox);
        }
        if (t - 8.0).abs() < TS / 2.0 {
            b.px4.set_mode(t, Px4Mode::POSITION);
        }
    });
    let (_, done) = b.event(|e| matches!(e, Event::HandedOver { .. })).expect("handed over");
    assert_eq!(done, Event::HandedOver { why: Why::Stop, granted: Px4Mode::HOLD, asked: Some(Px4Mode::HOLD) });
    let after: Vec<_> = b.px4.set_modes.iter().filter(|&&(t, _)| t > 5.0 + TS).collect();
    assert!(after.is_empty(), "mode requests after the hand-over: {after:?}");
    assert_eq!(b.px4.mode, Px4Mode::POSITION, "the pilot's mode stands");
    assert_eq!(b.px4.failsafe, None);
    assert!(b.px4.max_gap_in_offboard <= 1.5 * TS);
}

/// The pilot switches to Position and PX4's heartbeat showing it arrives in the same period as
/// a deliberate stop (`--duration` or a signal), after the last tick: the stop decides on the
/// inbox's view now, sees the pilot's mode and requests nothing (a Hold request, granted with a
/// global position, would take the vehicle from the pilot).
#[test]
fn a_stop_in_the_period_of_the_pilots_switch_requests_no_mode_over_it() {
    let mut b = Bench::new(Px4::new(true, true));
    let mut stop_t = None;
    b.run(8.0, |b, t| {
        if t >= 5.0 && stop_t.is_none() {
            stop_t = Some(t);
            b.px4.set_mode(t, Px4Mode::POSITION);
            let hb = b.px4.heartbeat();
            b.px4.emit(&b.inbox, t, &hb);
            let r = b.flight.stop(t, &b.link, &b.inbox).expect("the stop's report");
            assert_eq!(r.event, Some(Event::PilotTookOver(Px4Mode::POSITION)));
            b.px4.receive(&b.inbox, t, &b.socket);
        }
    });
    let stop_t = stop_t.unwrap();
    assert!(b.offboard_entered() < stop_t);
    let requests: Vec<_> = b.px4.set_modes.iter().filter(|(_, m)| !m.is_offboard()).collect();
    assert!(requests.is_empty(), "mode requests over the pilot's Position: {requests:?}");
    assert_eq!(b.px4.mode, Px4Mode::POSITION, "the pilot's mode stands");
    assert!(b.px4.setpoints.iter().all(|(t, _)| *t < stop_t), "setpoints after the stop");
    assert!(b.flight.phase().is_passive() && !b.flight.stopping());
    assert_eq!(b.flight.stats.handovers, 0);
}

/// Random loss of the autopilot's frames: fly stays in control for a minute (alive from any
/// frame, not three heartbeats in a row) and measures the loss from sequence numbers.
#[test]
fn at_10_and_30_percent_frame_loss_fly_stays_in_control_and_measures_the_loss() {
    for loss in [0.1, 0.3] {
        let mut px4 = Px4::new(true, true);
        px4.loss = loss;
        let mut b = Bench::new(px4);
        b.run(64.0, |_, _| {});
        let entered = b.offboard_entered();
        let lost = b.events.iter().filter(|(_, _, e)| matches!(e, Event::AutopilotLost | Event::HandoverStarted(..)));
        assert_eq!(lost.count(), 0, "at {loss}: {:?}", b.events);
        let after: Vec<_> = b.phases.iter().filter(|(t, _)| *t > entered).collect();
        let in_offboard = after.iter().filter(|(_, p)| *p == "offboard").count();
        assert_eq!(in_offboard, after.len(), "at {loss}: out of offboard");
        let measured = b.inbox.lock().unwrap().sequence.loss();
        assert!((measured - loss).abs() < 0.03, "loss {measured} measured, {loss} applied");
        let st = b.flight.stats;
        eprintln!(
            "loss {:.0} %: measured {:.1} %, in control {} of {} ticks after entry, stale ticks {}, fallback {}, failsafe {:?}",
            loss * 100.0,
            measured * 100.0,
            st.in_control_ticks,
            after.len(),
            st.stale_ticks,
            st.fallback_ticks,
            b.px4.failsafe
        );
        assert_eq!(b.px4.failsafe, None);
        assert!(st.in_control_ticks as f64 >= 0.99 * after.len() as f64);
    }
}

/// A stale state while the OFFBOARD request is pending is covered by the shifted plan, as in
/// control (one stale tick handed over at once before).
#[test]
fn a_short_state_gap_while_requesting_offboard_is_flown_on_the_shifted_plan() {
    let mut px4 = Px4::new(true, true);
    // The request goes out after 1.5 s of streaming (~1.53 s); its ack is lost, so PX4 shows
    // OFFBOARD at its 2 s heartbeat; the gap makes about five ticks of that wait stale.
    px4.telemetry_gap = (1.6, 1.85);
    px4.lose_granted_acks = true;
    let mut b = Bench::new(px4);
    b.run(5.0, |_, _| {});
    assert!(b.flight.stats.stale_ticks >= 3, "the gap made {} ticks stale", b.flight.stats.stale_ticks);
    assert!(b.event(|e| matches!(e, Event::HandoverStarted(..))).is_none(), "{:?}", b.events);
    assert!(matches!(b.flight.phase(), Phase::Active { .. }), "{:?}", b.flight.phase());
    let stale_requesting =
        b.phases.iter().filter(|(t, p)| (1.7..1.85).contains(t) && *p == "requesting_offboard").count();
    assert!(stale_requesting > 0);
}

/// A ground station's refused DO_SET_MODE, acked on fly's link too (PX4 sends every ack on
/// every link, addressed to the requester), is not fly's refusal.
#[test]
fn a_ground_stations_refusal_is_not_counted_as_flys() {
    let mut px4 = Px4::new(true, true);
    px4.gcs_refusals = vec![1.6, 1.7, 1.8, 2.5, 3.0];
    let mut b = Bench::new(px4);
    b.run(4.0, |_, _| {});
    assert_eq!(b.flight.stats.rejected_acks, 0);
    assert!(matches!(b.flight.phase(), Phase::Active { .. }));
    // fly's own refusal counts: Hold refused indoors.
    let mut b = Bench::new(Px4::new(false, false));
    let mut stopped = false;
    b.run(5.0, |b, t| {
        if t >= 3.0 && !stopped {
            stopped = true;
            b.flight.stop(t, &b.link, &b.inbox);
        }
    });
    assert_eq!(b.flight.stats.rejected_acks, 2, "Hold and Position refused");
}

/// PX4 SITL in lockstep stamps its telemetry with simulation time, running at the real-time
/// factor: at 0.5 and 1.5 the state is never stale and fly stays in control (a constant clock
/// offset drifted (1 - RTF) s per second and marked fresh state stale within a fraction of one).
#[test]
fn under_a_real_time_factor_of_half_and_one_and_a_half_the_state_stays_fresh() {
    for rtf in [0.5, 1.5] {
        let mut px4 = Px4::new(true, true);
        px4.rtf = rtf;
        let mut b = Bench::new(px4);
        b.run(30.0, |_, _| {});
        let st = b.flight.stats;
        let entered = b.offboard_entered();
        let after = b.phases.iter().filter(|(t, _)| *t > entered).count();
        let stale_after = b.stale.iter().filter(|&&t| t > entered).count();
        let first_second = b.stale.iter().filter(|&&t| t < 1.0).count();
        eprintln!(
            "RTF {rtf}: stale ticks {stale_after} after entry ({first_second} in the first second, while the rate is learnt), in control {} of {after}",
            st.in_control_ticks
        );
        assert_eq!(stale_after, 0, "RTF {rtf}: stale after entry at {:?}", b.stale);
        assert_eq!(
            st.stale_ticks as usize, first_second,
            "RTF {rtf}: stale only while the rate is learnt: {:?}",
            b.stale
        );
        assert!(matches!(b.flight.phase(), Phase::Active { .. }), "RTF {rtf}: {:?}", b.events);
    }
}

/// An estimator reset in OFFBOARD (EKF2 after a GPS glitch: the position jumps 4 m north,
/// 1 m east, the vehicle does not move): the reference moves by the jump, so fly does not fly
/// the vehicle 4 m back to where the old estimate put it.
#[test]
fn an_estimator_reset_moves_the_reference_by_the_jump_instead_of_being_flown() {
    let mut px4 = Px4::new(true, true);
    px4.reset = (6.0, [4.0, 1.0, 0.0]);
    let mut b = Bench::new(px4);
    b.run(10.0, |_, _| {});
    let max_rate = b.sent.iter().filter(|s| s.0 > 6.0).map(|s| s.1).fold(0.0, f64::max);
    let xref = b.sent.last().unwrap().2;
    let reset = b.event(|e| matches!(e, Event::EstimatorReset(_))).expect("the reset seen");
    let Event::EstimatorReset(j) = reset.1 else { unreachable!() };
    assert!((j[0] - 4.0).abs() < 0.05 && (j[1] - 1.0).abs() < 0.05 && j[2].abs() < 0.05, "{j:?}");
    assert!((xref[0] - 5.0).abs() < 0.05 && (xref[1] + 1.0).abs() < 0.05, "reference {xref:?}");
    assert_eq!(b.flight.stats.estimator_resets, 1);
    eprintln!("estimator reset: jump {j:?}, reference {xref:?}, largest roll/pitch rate after it {max_rate:.3} rad/s");
    assert!(max_rate < 0.05, "fly flew the jump: {max_rate} rad/s");
}

/// A reset the position alone would not reveal (0.3 m, under the 0.5 m jump bound), counted by
/// `ODOMETRY.reset_counter`: the reference moves with it all the same.
#[test]
fn an_estimator_reset_counted_by_odometry_moves_the_reference_by_its_small_jump() {
    let mut px4 = Px4::new(true, true);
    px4.odometry = true;
    px4.reset = (6.0, [0.3, 0.0, 0.0]);
    let mut b = Bench::new(px4);
    b.run(10.0, |_, _| {});
    let reset = b.event(|e| matches!(e, Event::EstimatorReset(_)));
    let reset = reset.unwrap_or_else(|| panic!("no reset seen: {:?}, {:?}", b.events, b.flight.phase()));
    let Event::EstimatorReset(j) = reset.1 else { unreachable!() };
    assert!((j[0] - 0.3).abs() < 0.05 && j[1].abs() < 0.05 && j[2].abs() < 0.05, "{j:?}");
    let xref = b.sent.last().unwrap().2;
    assert!((xref[0] - 1.3).abs() < 0.05, "reference {xref:?}");
    assert_eq!(b.flight.stats.estimator_resets, 1);
}

/// A bench whose deadline clock the test controls: the step per reading (s).
fn slow_bench(edit: impl FnOnce(&mut FlyConfig)) -> (Bench, Arc<AtomicU64>) {
    let mut b = Bench::with_config(Px4::new(true, true), edit);
    let step = Arc::new(AtomicU64::new(0f64.to_bits()));
    b.flight.set_work_clock(Box::new(SteppedClock::new(step.clone())));
    (b, step)
}

/// The deadline (0.5 of the period by default) already passed when the feedback would start:
/// the step is cut (the QP not run), the shifted plan flown; three slow ticks in a row (fewer
/// than `max_deadline_misses` = 5) are counted as misses and cuts and the flight goes on.
#[test]
fn a_step_without_time_left_is_cut_and_a_short_burst_of_misses_is_flown_through() {
    let (mut b, step) = slow_bench(|_| {});
    let deadline = 0.5 * TS;
    let mut slow = 0;
    b.run(8.0, |_, t| {
        let on = t >= 5.0 && slow < 3;
        slow += usize::from(on);
        step.store(if on { 1.2 * deadline } else { 0.0 }.to_bits(), Ordering::Relaxed);
    });
    let st = b.flight.stats;
    eprintln!(
        "deadline burst: misses {}, cuts {}, fallback {}, handovers {}",
        st.deadline_misses, st.deadline_cuts, st.fallback_ticks, st.handovers
    );
    assert_eq!((st.deadline_misses, st.deadline_cuts), (3, 3));
    assert_eq!(st.fallback_ticks, 3, "the cut steps flown on the shifted plan");
    assert_eq!(st.solver_failures, 0, "a cut is not a solver failure");
    assert_eq!((st.handovers, st.deadline_handovers), (0, 0), "{:?}", b.events);
    assert!(matches!(b.flight.phase(), Phase::Active { .. }), "{:?}", b.flight.phase());
    assert!(b.px4.max_gap_in_offboard <= 1.5 * TS);
}

/// One slow feedback step with time still left (0.9 of the deadline: a step preempted on a
/// loaded machine) teaches the loop a cost per QP iteration that leaves no time for one; the
/// next steps are cut, but not for ever: each such cut halves the learnt cost, so within a few
/// periods the MPC steps again, and the fallback never runs out (it did: every step after was
/// cut, the shifted plan ran out and fly handed over, or never entered OFFBOARD).
#[test]
fn one_slow_step_does_not_cut_every_step_after_it() {
    let (mut b, step) = slow_bench(|_| {});
    let deadline = 0.5 * TS;
    let mut slowed = false;
    b.run(8.0, |b, t| {
        let on = t >= 5.0 && !slowed && matches!(b.flight.phase(), Phase::Active { .. });
        slowed |= on;
        step.store(if on { 0.9 * deadline } else { 0.0 }.to_bits(), Ordering::Relaxed);
    });
    let st = b.flight.stats;
    eprintln!("one slow step: cuts {}, fallback {}, handovers {}", st.deadline_cuts, st.fallback_ticks, st.handovers);
    assert!(slowed);
    assert!((1..=3).contains(&st.deadline_cuts), "{} steps cut after one slow step", st.deadline_cuts);
    assert_eq!(st.handovers, 0, "{:?}", b.events);
    assert!(matches!(b.flight.phase(), Phase::Active { .. }), "{:?}", b.flight.phase());
    assert!(b.px4.max_gap_in_offboard <= 1.5 * TS);
}

/// Every tick slow from 5 s on: `max_deadline_misses` (3 here) misses in a row hand over,
/// well before the fallback's 10 cut steps would; the hand-over streams until PX4 shows Hold.
#[test]
fn repeated_deadline_misses_hand_over_before_the_fallback_runs_out() {
    let (mut b, step) = slow_bench(|c| c.control.max_deadline_misses = 3);
    let deadline = 0.5 * TS;
    b.run(9.0, |_, t| {
        let on = t >= 5.0;
        step.store(if on { 1.2 * deadline } else { 0.0 }.to_bits(), Ordering::Relaxed);
    });
    let (t_start, start) = b.event(|e| matches!(e, Event::HandoverStarted(..))).expect("hand-over started");
    assert_eq!(start, Event::HandoverStarted(Why::CannotFly, Some(Px4Mode::HOLD)));
    let slow_ticks = ((t_start - 5.0) / TS).round() as i64 + 1;
    eprintln!("deadline: every tick slow from 5 s, hand-over at the {slow_ticks}th slow tick");
    assert_eq!(slow_ticks, 4, "hand-over at {t_start} s: the tick after the third miss");
    let st = b.flight.stats;
    assert_eq!((st.handovers, st.deadline_handovers), (1, 1));
    assert!(st.deadline_misses >= 3 && st.deadline_cuts >= 3);
    let (_, done) = b.event(|e| matches!(e, Event::HandedOver { .. })).expect("handed over");
    assert_eq!(done, Event::HandedOver { why: Why::CannotFly, granted: Px4Mode::HOLD, asked: Some(Px4Mode::HOLD) });
    assert_eq!(b.px4.failsafe, None);
    assert!(b.px4.max_gap_in_offboard <= 1.5 * TS);
}

/// The pitot's zero: PX4's SENS_DPRES_OFF, asked for at connection with the pre-flight check's
/// parameters, is used and said; a vehicle armed at start whose PX4 never answers has no zero
/// (never tared): the preview is refused and said, after `max_requests` rounds at the retry
/// pace; a configured offset wins over PX4's.
#[test]
fn the_pitot_zero_is_px4s_sens_dpres_off_and_an_armed_start_without_one_refuses_the_preview() {
    let asked = |b: &Bench| b.px4.param_requests.iter().filter(|(_, id)| id == "SENS_DPRES_OFF").count();
    let zero = |b: &Bench| b.event(|e| matches!(e, Event::PitotZero(_)));
    let mut px4 = Px4::new(true, true);
    px4.dpres_off = Some(2.75);
    let mut b = Bench::with_config(px4, |c| c.telemetry.pitot = PitotSource::Auto);
    b.run(3.0, |_, _| {});
    assert_eq!(asked(&b), 1, "asked once: {:?}", b.px4.param_requests);
    let (t, e) = zero(&b).expect("the zero said");
    assert_eq!(e, Event::PitotZero(PitotZero::Px4(2.75)));
    let ib = b.inbox.lock().unwrap();
    assert_eq!((ib.pitot_in.px4_offset, ib.pitot_in.offset()), (Some(2.75), 2.75));
    eprintln!("SENS_DPRES_OFF 2.75 Pa read at {t:.3} s");
    drop(ib);

    // PX4 never answers and the vehicle is armed (never tared): five rounds a second apart,
    // then no zero, said.
    let mut b = Bench::with_config(Px4::new(true, true), |c| c.telemetry.pitot = PitotSource::Auto);
    b.run(8.0, |_, _| {});
    assert_eq!(asked(&b), 5);
    let (t, e) = zero(&b).expect("the missing zero said");
    assert_eq!(e, Event::PitotZero(PitotZero::Unknown));
    assert!(t >= 4.0, "said at {t:.2} s, before the requests ran out");
    assert_eq!(b.inbox.lock().unwrap().pitot_in.px4_offset, None);

    // A configured offset wins; a SENS_DPRES_OFF that arrives anyway changes nothing.
    let mut px4 = Px4::new(true, true);
    px4.dpres_off = Some(2.75);
    let mut b = Bench::with_config(px4, |c| {
        c.telemetry.pitot = PitotSource::Auto;
        c.telemetry.pitot_offset_pa = Some(1.5);
    });
    b.run(3.0, |_, _| {});
    assert_eq!(zero(&b).map(|z| z.1), Some(Event::PitotZero(PitotZero::Configured(1.5))));
    assert_eq!(b.inbox.lock().unwrap().pitot_in.offset(), 1.5);
    // No pitot from PX4: nothing said about a zero.
    let mut b = Bench::new(Px4::new(true, true));
    b.run(3.0, |_, _| {});
    assert!(zero(&b).is_none());
}

/// The pre-flight check against PX4 SITL v1.12's parameters (the hover throttle configured: no
/// MPC_USE_HTE note): every one asked for, the two it
/// lacks (no MAV_x_CONFIG: the link's rate not checked; no SENS_EN_DLVR) known when the rounds
/// run out; no warning, so `--strict` flies. A COM_OF_LOSS_T of 5 s warns: without `--strict`
/// fly flies anyway, with it no setpoint is ever sent and the flight is refused.
#[test]
fn the_preflight_check_passes_px4_sitls_parameters_and_strict_refuses_a_wrong_one() {
    let mut b = Bench::with_config(Px4::new(true, true), |c| c.telemetry.pitot = PitotSource::Auto);
    b.flight.set_preflight(true, None);
    b.run(9.0, |_, _| {});
    let (t, e) = b.event(|e| matches!(e, Event::Preflight { .. })).expect("the check said");
    assert_eq!(e, Event::Preflight { warnings: 0, notes: 3, refused: false });
    let c = b.flight.preflight().unwrap();
    let lines: Vec<String> = c.findings().map(windmpc_runtime::mavlink::px4::preflight::line).collect();
    eprintln!("check at {t:.2} s:\n{}", lines.join("\n"));
    assert!(lines.iter().any(|l| l.starts_with("note MAV_x_RATE")), "{lines:?}");
    // Asked each round until the rounds ran out: present ones once, absent ones five times.
    let asked = |id: &str| b.px4.param_requests.iter().filter(|(_, n)| n == id).count();
    assert_eq!((asked("COM_OF_LOSS_T"), asked("MAV_1_CONFIG"), asked("SENS_EN_DLVR")), (1, 5, 5));
    // --strict: the first setpoint only after the check; then fly flies.
    let first = b.px4.setpoints.first().expect("setpoints after the check").0;
    assert!(first >= t, "a setpoint at {first:.2} s before the check at {t:.2} s");
    assert!(b.event(|e| matches!(e, Event::OffboardEntered)).is_some());
    assert!(!b.flight.refused());

    let wrong = |strict: bool| {
        let mut px4 = Px4::new(true, true);
        px4.params.iter_mut().find(|p| p.0 == "COM_OF_LOSS_T").unwrap().1 = 5.0;
        let mut b = Bench::with_config(px4, |c| c.telemetry.pitot = PitotSource::Auto);
        b.flight.set_preflight(strict, None);
        b.run(9.0, |_, _| {});
        b
    };
    let b = wrong(false);
    assert_eq!(
        b.event(|e| matches!(e, Event::Preflight { .. })).map(|e| e.1),
        Some(Event::Preflight { warnings: 1, notes: 3, refused: false })
    );
    assert!(b.event(|e| matches!(e, Event::OffboardEntered)).is_some(), "without --strict fly flies");
    let b = wrong(true);
    assert_eq!(
        b.event(|e| matches!(e, Event::Preflight { .. })).map(|e| e.1),
        Some(Event::Preflight { warnings: 1, notes: 3, refused: true })
    );
    assert!(b.flight.refused());
    assert!(b.px4.setpoints.is_empty() && b.px4.set_modes.is_empty(), "--strict took the vehicle");
}

/// What a ground station sees of fly: a STATUSTEXT per event with its severity (the check, the
/// entry into OFFBOARD, a hand-over because the MPC cannot fly), and the previewed wind and the
/// MPC's state as NAMED_VALUE_FLOAT at 2 Hz each, never faster.
#[test]
fn a_ground_station_sees_fly_s_events_and_its_state_at_two_hertz() {
    let mut b = Bench::new(Px4::new(true, true));
    b.px4.telemetry_until = 8.0;
    b.run(10.0, |_, _| {});
    let texts = &b.px4.texts;
    eprintln!("{texts:?}");
    assert_eq!(b.px4.forward_lost, 0, "fly sent two messages PX4 forwards in one tick");
    let has = |sev: MavSeverity, start: &str| texts.iter().any(|(_, s, t)| *s == sev && t.starts_with(start));
    assert!(has(MavSeverity::MAV_SEVERITY_INFO, "windmpc: pre-flight check: 0 warnings"));
    assert!(has(MavSeverity::MAV_SEVERITY_NOTICE, "windmpc: in control (OFFBOARD)"));
    assert!(has(MavSeverity::MAV_SEVERITY_ERROR, "windmpc: MPC cannot fly: handing over"));
    for name in ["wm_wind", "wm_qp_us", "wm_status"] {
        let t: Vec<f64> = b.px4.named.iter().filter(|(_, n)| n == name).map(|(t, _)| *t).collect();
        assert!(t.len() >= 18, "{name}: {} values in 10 s", t.len());
        assert!(t.windows(2).all(|w| w[1] - w[0] >= 0.5 - 1e-9), "{name} faster than 2 Hz: {t:?}");
    }
}

/// PX4 says the vehicle is on the ground (armed in Hold, never flown): fly streams but never
/// requests OFFBOARD, and says why; once PX4 says it flies, fly takes it. In the air in a
/// failsafe mode (RTL): never, whatever the config.
#[test]
fn on_the_ground_or_in_a_failsafe_mode_fly_never_requests_offboard_and_says_why() {
    use windmpc_runtime::mavlink::px4::state::{Blocked, Landed};
    let mut px4 = Px4::new(true, true);
    px4.mode = Px4Mode::HOLD;
    px4.landed = MavLandedState::MAV_LANDED_STATE_ON_GROUND;
    let mut b = Bench::new(px4);
    b.run(6.0, |_, _| {});
    assert!(b.px4.set_modes.is_empty(), "requests on the ground: {:?}", b.px4.set_modes);
    assert!(b.event(|e| *e == Event::TakeoverWaits(Blocked::NotInAir(Landed::OnGround))).is_some(), "{:?}", b.events);
    b.px4.landed = MavLandedState::MAV_LANDED_STATE_IN_AIR;
    b.run(10.0, |_, _| {});
    let entered = b.offboard_entered();
    assert!(entered > 6.0 && entered < 9.0, "taken at {entered} s, in the air from 6 s");

    let rtl = Px4Mode { main: 4, sub: 5 };
    let mut px4 = Px4::new(true, true);
    px4.mode = rtl;
    let mut b = Bench::with_config(px4, |c| {
        c.offboard.takeover = windmpc_runtime::mavlink::px4::state::TakeoverModes::of(&[
            windmpc_runtime::mavlink::px4::state::TakeoverMode::Rtl,
            windmpc_runtime::mavlink::px4::state::TakeoverMode::Hold,
        ]);
    });
    b.run(8.0, |_, _| {});
    assert!(b.px4.set_modes.is_empty(), "requests in RTL: {:?}", b.px4.set_modes);
    assert!(b.event(|e| *e == Event::TakeoverWaits(Blocked::Mode(rtl))).is_some(), "{:?}", b.events);
}

/// PX4's matched COMMAND_ACK is the mode: fly is in control a tick after PX4 accepts OFFBOARD,
/// and the hand-over ends at the ack of Hold, not up to a second later at the heartbeat.
#[test]
fn the_accepted_ack_is_the_mode_before_the_heartbeat_shows_it() {
    let mut b = Bench::new(Px4::new(true, true));
    let mut stopped = false;
    b.run(6.0, |b, t| {
        if t >= 4.3 && !stopped {
            stopped = true;
            b.flight.stop(t, &b.link, &b.inbox);
            b.px4.receive(&b.inbox, t, &b.socket);
        }
    });
    let asked = b.px4.set_modes.iter().find(|m| m.1.is_offboard()).unwrap().0;
    let entered = b.offboard_entered();
    assert!(entered - asked <= 1.5 * TS, "OFFBOARD asked {asked:.3} s, in control {entered:.3} s");
    let granted = b.px4.changes.iter().find(|c| c.1 == Px4Mode::HOLD).unwrap().0;
    let (done, e) = b.event(|e| matches!(e, Event::HandedOver { .. })).unwrap();
    assert_eq!(e, Event::HandedOver { why: Why::Stop, granted: Px4Mode::HOLD, asked: Some(Px4Mode::HOLD) });
    assert!(done - granted <= 1.5 * TS, "Hold granted {granted:.3} s, handed over {done:.3} s");
    assert!(b.px4.setpoints.last().unwrap().0 <= done, "no setpoint after the hand-over");
    eprintln!(
        "ack: OFFBOARD in control {:.0} ms after the request, Hold {:.0} ms after its grant",
        1e3 * (entered - asked),
        1e3 * (done - granted)
    );
}

/// EKF2 loses its horizontal aiding in OFFBOARD (ESTIMATOR_STATUS: CONST_POS_MODE, no
/// velocity or position flags): the estimate is unusable, fly flies the shifted plan and hands
/// over, though the position still arrives.
#[test]
fn ekf2_flags_without_a_position_make_fly_hand_over() {
    let mut px4 = Px4::new(true, true);
    px4.estimator_bad_from = 4.5;
    let mut b = Bench::new(px4);
    b.run(8.0, |_, _| {});
    let (t, e) = b.event(|e| matches!(e, Event::HandoverStarted(..))).expect("a hand-over");
    assert_eq!(e, Event::HandoverStarted(Why::CannotFly, Some(Px4Mode::HOLD)));
    // The next ESTIMATOR_STATUS (1 Hz: at 5 s), then max_fallback_steps of the shifted plan.
    assert!(t > 5.0 && t < 5.0 + 12.0 * TS, "hand-over at {t:.3} s");
    assert!(b.flight.stats.estimator_flag_ticks > 0);
}

/// A yaw reset in OFFBOARD (EKF2 realigns its heading by 0.5 rad, the vehicle does not turn):
/// the heading reference moves by the jump, so fly does not turn the vehicle back.
#[test]
fn a_yaw_reset_moves_the_heading_reference_by_its_jump() {
    let mut px4 = Px4::new(true, true);
    px4.yaw_reset = (5.0, 0.5);
    let mut b = Bench::new(px4);
    b.run(8.0, |_, _| {});
    let (t, e) = b.event(|e| matches!(e, Event::HeadingReset(_))).expect("the yaw reset seen");
    let Event::HeadingReset(j) = e else { unreachable!() };
    assert!((j - 0.5).abs() < 0.01 && (5.0..5.1).contains(&t), "{j} rad at {t} s");
    let (_, psi_ref, psi, _) = *b.headings.last().unwrap();
    assert!((psi_ref - 0.5).abs() < 0.01 && (psi - psi_ref).abs() < 0.01, "reference {psi_ref}, heading {psi}");
    assert_eq!(b.flight.stats.heading_resets, 1);
}

/// PX4 holds with thrust 0.62 (ATTITUDE_TARGET), the config says 0.5: fly measures PX4's hover
/// before the switch, flies it, and says the disagreement.
#[test]
fn the_hover_thrust_is_measured_from_px4s_hold_and_flown() {
    let mut px4 = Px4::new(true, true);
    px4.mode = Px4Mode::HOLD;
    px4.hover_thrust = Some(0.62);
    let mut b = Bench::new(px4);
    b.run(8.0, |_, _| {});
    let (t, e) = b.event(|e| matches!(e, Event::HoverMeasured { .. })).expect("measured");
    let Event::HoverMeasured { measured, configured, .. } = e else { unreachable!() };
    assert!((measured - 0.62).abs() < 1e-3 && configured == Some(0.5), "{e:?}");
    let entered = b.offboard_entered();
    assert!(t < entered && t >= 1.4, "measured at {t} s (15 samples at 10 Hz), offboard at {entered} s");
    let flown: Vec<f64> = b.headings.iter().filter(|h| h.0 > entered + 1.0).map(|h| h.3).collect();
    let mean = flown.iter().sum::<f64>() / flown.len() as f64;
    assert!((mean - 0.62).abs() < 0.02, "thrust flown {mean:.3} in a still hover");
    // Off: the configured 0.5 is flown.
    let mut px4 = Px4::new(true, true);
    px4.mode = Px4Mode::HOLD;
    px4.hover_thrust = Some(0.62);
    let mut b = Bench::with_config(px4, |c| c.thrust.measure_hover = false);
    b.run(6.0, |_, _| {});
    assert!(b.event(|e| matches!(e, Event::HoverMeasured { .. })).is_none());
    let entered = b.offboard_entered();
    let flown: Vec<f64> = b.headings.iter().filter(|h| h.0 > entered + 1.0).map(|h| h.3).collect();
    assert!((flown.iter().sum::<f64>() / flown.len() as f64 - 0.5).abs() < 0.02);
}
