//! The PX4 link's pure parts on arbitrary input (proptest): the admission gate as a stateful
//! sequence of frames, stream reassembly at arbitrary split points, the inbox on arbitrary
//! messages, the clock map on arbitrary sequences, the signing key parser, the offboard state
//! machine on arbitrary autopilot behaviour, and the fly config (anything accepted starts a
//! flight that ticks without a panic; anything refused names the file and the field).
//!
//! Nothing may panic. What each asserts is in its doc. The budget is proptest's default case
//! count, fewer for the config (each case builds a flight and runs MPC ticks); `PROPTEST_CASES`
//! sets every test's count for a long run: `PROPTEST_CASES=20000 cargo test --release -p
//! windmpc-runtime --test prop_mavlink`. Each run draws a new seed and prints it
//! (`tests/support/fuzz_seed.rs`): `PROPTEST_RNG_SEED` replays one.
use ::mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd,
    MavFrame, MavMessage, MavModeFlag, MavParamType, MavResult, MavState, MavType, ODOMETRY_DATA, PARAM_VALUE_DATA,
    SCALED_PRESSURE_DATA,
};
use ::mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use proptest::prelude::*;
use std::io::Read;
use std::path::Path;
use std::sync::{Mutex, OnceLock};
use windmpc_runtime::mavlink::flight::Flight;
use windmpc_runtime::mavlink::flight::config::{ConfigError, FlyConfig, PitotSource};
use windmpc_runtime::mavlink::link::signing::{ANY_LINK_ID, SigningKey};
use windmpc_runtime::mavlink::link::{Accept, Gate, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::clock::{ClockMap, MAX_RATE, MIN_RATE};
use windmpc_runtime::mavlink::px4::estimate::{StateSource, euler_zyx, quaternion_zyx};
use windmpc_runtime::mavlink::px4::inbox::{ACK_RING, Ack, Inbox};
use windmpc_runtime::mavlink::px4::offboard::{
    AutopilotView, Decision, Event, Offboard, OffboardConfig, Rejected, Request,
};
use windmpc_runtime::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use windmpc_runtime::wind::PressureSource;

#[path = "../../tests/support/fuzz_seed.rs"]
mod fuzz_seed;

fn config(cases: u32) -> ProptestConfig {
    fuzz_seed::config("prop_mavlink", Some(cases))
}

fn heartbeat(autopilot: MavAutopilot, mode: Px4Mode, armed: bool) -> MavMessage {
    let base = MODE_FLAG_CUSTOM_MODE_ENABLED | if armed { MODE_FLAG_SAFETY_ARMED } else { 0 };
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot,
        base_mode: MavModeFlag::from_bits_truncate(base),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn pressure(ms: u32) -> MavMessage {
    MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA { time_boot_ms: ms, press_diff: 0.3, ..Default::default() })
}

// ---------------------------------------------------------------------------------------------
// The gate

/// One frame of a gate sequence.
#[derive(Debug, Clone)]
struct GateFrame {
    sys: u8,
    comp: u8,
    /// 0: an autopilot's heartbeat, 1: a ground station's, 2: telemetry.
    kind: u8,
    /// 0: unsigned MAVLink 2, 1: signed with the key, 2: with another key, 3: the key on a link
    /// id not accepted, 4: MAVLink 1.
    signing: u8,
    /// Send an earlier frame's bytes again instead (a replay).
    replay: Option<prop::sample::Index>,
    /// Flip this byte (index into the frame) by this mask.
    corrupt: Option<(prop::sample::Index, u8)>,
}

fn gate_frame() -> impl Strategy<Value = GateFrame> {
    (
        prop_oneof![Just(1u8), Just(2), Just(42)],
        prop_oneof![Just(1u8), Just(2)],
        0u8..3,
        0u8..5,
        proptest::option::weighted(0.1, any::<prop::sample::Index>()),
        proptest::option::weighted(0.1, (any::<prop::sample::Index>(), 1u8..=255)),
    )
        .prop_map(|(sys, comp, kind, signing, replay, corrupt)| GateFrame {
            sys,
            comp,
            kind,
            signing,
            replay,
            corrupt,
        })
}

fn encode(f: &GateFrame, seq: u8, key: &SigningKey) -> Vec<u8> {
    let msg = match f.kind {
        0 => heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, Px4Mode::POSITION, true),
        1 => heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID, Px4Mode::POSITION, false),
        _ => pressure(u32::from(seq)),
    };
    let header = MavHeader { system_id: u32::from(f.sys), component_id: f.comp, sequence: seq };
    if f.signing == 4 {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.serialize_message(header, &msg);
        return raw.raw_bytes().to_vec();
    }
    let mut raw = MAVLinkV2MessageRaw::new();
    let signer = match f.signing {
        1 => Some(key.signing_data()),
        2 => Some(SigningKey { secret: [0x5a; 32], ..key.clone() }.signing_data()),
        3 => Some(SigningKey { link_id: 9, ..key.clone() }.signing_data()),
        _ => None,
    };
    match signer {
        Some(s) => {
            raw.serialize_message_for_signing(header, &msg);
            s.sign_message(&mut raw);
        }
        None => raw.serialize_message(header, &msg),
    }
    raw.raw_bytes().to_vec()
}

/// The gate on a sequence of frames from three systems, signed, unsigned, wrongly signed,
/// replayed and corrupted: every frame is counted once (the counters add up to the frames); the
/// gate locks onto the first autopilot heartbeat it admits and never onto another; every
/// admitted frame is from the locked ids (or is that first heartbeat); with signing, only
/// frames signed with the key on an accepted link id are admitted, and no frame's bytes are
/// admitted twice; a corrupted frame is never admitted.
fn run_gate(frames: &[GateFrame], accept: Accept, signing: bool) -> Result<(), TestCaseError> {
    let key =
        SigningKey { secret: [0x11; 32], link_id: 0, accepted_link_ids: ANY_LINK_ID }.accepting_link_ids(&[0, 200]);
    let mut gate = Gate::new(accept, signing.then_some(&key));
    let mut sent: Vec<Vec<u8>> = Vec::new();
    let mut admitted_bytes: Vec<Vec<u8>> = Vec::new();
    let mut locked: Option<(u8, u8)> = match accept {
        Accept::Only { system, component: Some(c) } => Some((system, c)),
        _ => None,
    };
    for (k, f) in frames.iter().enumerate() {
        let (mut bytes, replayed) = match (&f.replay, sent.is_empty()) {
            (Some(i), false) => (sent[i.index(sent.len())].clone(), true),
            _ => (encode(f, k as u8, &key), false),
        };
        let original = bytes.clone();
        // A flipped byte the frame's CRC (or, with signing on, its signature) covers: without
        // signing, a signed frame's signature block (its last 13 bytes) is not checked.
        let signed_frame = bytes[0] == 0xfd && bytes[2] & 1 == 1;
        let corrupted = if let Some((i, mask)) = f.corrupt {
            let at = i.index(bytes.len());
            bytes[at] ^= mask;
            signing || !signed_frame || at < bytes.len() - 13
        } else {
            false
        };
        let before = gate.stats;
        let mut got = Vec::new();
        gate.admit_datagram(&bytes, |_, h, m| got.push((h, m)));
        prop_assert!(got.len() <= 1);
        let s = gate.stats;
        let counted = s.accepted
            + s.other_system
            + s.before_autopilot
            + s.unsigned
            + s.bad_signature
            + s.unparsable
            + s.other_link_id;
        prop_assert_eq!(counted, s.frames, "every frame counted once: {:?}", s);
        if let Some((h, m)) = got.first() {
            prop_assert!(!corrupted, "a corrupted frame admitted: {:?}\n{:02x?}\n{:02x?}", f, original, bytes);
            let ids = (h.system_id as u8, h.component_id);
            match locked {
                Some(l) => prop_assert_eq!(ids, l, "admitted from another system than the autopilot's"),
                None if accept == Accept::Any => {}
                None => {
                    let autopilot_heartbeat =
                        matches!(m, MavMessage::HEARTBEAT(hb) if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID);
                    prop_assert!(autopilot_heartbeat, "admitted before an autopilot was heard: {:?}", m);
                    if let Accept::Only { system, .. } = accept {
                        prop_assert_eq!(ids.0, system);
                    }
                    locked = Some(ids);
                }
            }
            if accept != Accept::Any {
                prop_assert_eq!(gate.autopilot(), locked);
            }
            if signing {
                prop_assert!(!replayed || !admitted_bytes.contains(&bytes), "a replay admitted");
                prop_assert!(
                    f.signing == 1 || replayed,
                    "admitted with signing {} (0 none, 2 wrong key, 3 other link, 4 v1)",
                    f.signing
                );
                admitted_bytes.push(bytes.clone());
            }
        } else {
            prop_assert!(s.frames - before.frames <= 1);
        }
        if accept != Accept::Any {
            prop_assert_eq!(gate.autopilot(), locked, "the lock moved");
        }
        if !replayed {
            sent.push(original);
        }
    }
    Ok(())
}

fn accept() -> impl Strategy<Value = Accept> {
    prop_oneof![
        Just(Accept::FirstAutopilot),
        Just(Accept::Any),
        Just(Accept::Only { system: 2, component: None }),
        Just(Accept::Only { system: 1, component: Some(1) }),
    ]
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn the_gate_keeps_its_identity_and_signing_rules_on_any_sequence(
        frames in proptest::collection::vec(gate_frame(), 1..60),
        accept in accept(),
        signing in any::<bool>(),
    ) {
        run_gate(&frames, accept, signing)?;
    }
}

// ---------------------------------------------------------------------------------------------
// Stream reassembly

/// A byte stream delivered in the given pieces, a read timeout (as `READ_TIMEOUT` gives) after
/// some of them, as a TCP socket or a serial port with a timeout does.
struct Pieces {
    exhausted: std::sync::Arc<std::sync::atomic::AtomicBool>,
    data: Vec<u8>,
    cuts: std::collections::VecDeque<(usize, bool)>,
    at: usize,
    pending_timeout: bool,
}

impl Read for Pieces {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if std::mem::take(&mut self.pending_timeout) {
            return Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "read timeout"));
        }
        let end = match self.cuts.pop_front() {
            Some((len, timeout)) => {
                self.pending_timeout = timeout;
                (self.at + len).min(self.data.len())
            }
            None => self.data.len(),
        };
        if self.at == self.data.len() {
            self.exhausted.store(true, std::sync::atomic::Ordering::Relaxed);
            return Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "nothing more"));
        }
        let n = (end - self.at).max(1).min(buf.len());
        buf[..n].copy_from_slice(&self.data[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// Frames (MAVLink 1 and 2) with garbage between them, cut into arbitrary pieces with read
    /// timeouts between some: the stream reader (the transports' `stream::Reader`, read as
    /// `Stream::receive` reads it) gives every frame back whole, in order, and nothing else.
    #[test]
    fn stream_reassembly_finds_every_frame_at_any_split(
        frames in proptest::collection::vec((any::<bool>(), 0u32..5000, proptest::collection::vec(any::<u8>(), 0..24)), 1..12),
        cuts in proptest::collection::vec((1usize..40, proptest::bool::weighted(0.3)), 0..200),
    ) {
        let mut data = Vec::new();
        let mut want = Vec::new();
        for (k, (v1, ms, garbage)) in frames.iter().enumerate() {
            // Garbage without start markers (a start marker in garbage may begin a false frame
            // that reaches into the next real one: the reader skips it once it fails its CRC,
            // which the tail of zeros below guarantees for the last one).
            data.extend(garbage.iter().map(|b| if *b == 0xfd || *b == 0xfe { 0 } else { *b }));
            let header = MavHeader { system_id: 1, component_id: 1, sequence: k as u8 };
            let bytes = if *v1 {
                let mut raw = MAVLinkV1MessageRaw::new();
                raw.serialize_message(header, &pressure(*ms));
                raw.raw_bytes().to_vec()
            } else {
                let mut raw = MAVLinkV2MessageRaw::new();
                raw.serialize_message(header, &pressure(*ms));
                raw.raw_bytes().to_vec()
            };
            data.extend_from_slice(&bytes);
            want.push((k as u8, *ms));
        }
        data.extend_from_slice(&[0u8; 300]);
        let exhausted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let source = Pieces { exhausted: exhausted.clone(), data, cuts: cuts.into_iter().collect(), at: 0, pending_timeout: false };
        let mut reader: windmpc_runtime::mavlink::link::stream::Reader = ::mavlink::MavlinkReader::new(Box::new(source));
        let mut got = Vec::new();
        while !exhausted.load(std::sync::atomic::Ordering::Relaxed) {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    let version = raw.version();
                    let msg = MavMessage::parse(version, raw.message_id(), raw.payload());
                    let Ok(MavMessage::SCALED_PRESSURE(p)) = msg else {
                        return Err(TestCaseError::fail(format!("not a frame sent: {msg:?}")));
                    };
                    got.push((raw.sequence(), p.time_boot_ms));
                    prop_assert!(matches!(version, MavlinkVersion::V1 | MavlinkVersion::V2));
                }
                Err(::mavlink::error::MessageReadError::Io(e))
                    if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => {}
                Err(::mavlink::error::MessageReadError::Parse(_)) => {}
                Err(e) => return Err(TestCaseError::fail(format!("the stream failed: {e:?}"))),
            }
        }
        prop_assert_eq!(got, want);
    }
}

// ---------------------------------------------------------------------------------------------
// The inbox

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -50.0f32..50.0,
        1 => any::<f32>(),
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::MAX), Just(0.0)],
    ]
}

fn quaternion() -> impl Strategy<Value = [f32; 4]> {
    prop_oneof![
        // Unit (from Euler angles), scaled by up to 40 %.
        4 => (proptest::array::uniform3(-4.0f64..4.0), 0.6f32..1.4).prop_map(|(e, s)| quaternion_zyx(&e).map(|v| v as f32 * s)),
        1 => proptest::array::uniform4(any_f32()),
    ]
}

fn frame() -> impl Strategy<Value = MavFrame> {
    prop_oneof![
        Just(MavFrame::MAV_FRAME_LOCAL_NED),
        Just(MavFrame::MAV_FRAME_LOCAL_FRD),
        Just(MavFrame::MAV_FRAME_BODY_FRD),
        Just(MavFrame::MAV_FRAME_GLOBAL),
    ]
}

fn time_ms() -> impl Strategy<Value = u32> {
    prop_oneof![4 => 0u32..20_000, 1 => any::<u32>()]
}

fn message() -> impl Strategy<Value = MavMessage> {
    let v3 = || proptest::array::uniform3(any_f32());
    prop_oneof![
        (any::<u32>(), any::<u8>(), any::<bool>()).prop_map(|(custom, base, autopilot)| MavMessage::HEARTBEAT(
            HEARTBEAT_DATA {
                custom_mode: custom,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: if autopilot {
                    MavAutopilot::MAV_AUTOPILOT_PX4
                } else {
                    MavAutopilot::MAV_AUTOPILOT_INVALID
                },
                base_mode: MavModeFlag::from_bits_truncate(base),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }
        )),
        (
            prop_oneof![4 => 0u64..20_000_000, 1 => any::<u64>()],
            frame(),
            frame(),
            v3(),
            quaternion(),
            v3(),
            v3(),
            any::<u8>()
        )
            .prop_map(|(time_usec, frame_id, child_frame_id, p, q, v, w, reset_counter)| MavMessage::ODOMETRY(
                ODOMETRY_DATA {
                    time_usec,
                    frame_id,
                    child_frame_id,
                    x: p[0],
                    y: p[1],
                    z: p[2],
                    q,
                    vx: v[0],
                    vy: v[1],
                    vz: v[2],
                    rollspeed: w[0],
                    pitchspeed: w[1],
                    yawspeed: w[2],
                    reset_counter,
                    ..Default::default()
                }
            )),
        (time_ms(), v3(), v3()).prop_map(|(time_boot_ms, p, v)| MavMessage::LOCAL_POSITION_NED(
            LOCAL_POSITION_NED_DATA { time_boot_ms, x: p[0], y: p[1], z: p[2], vx: v[0], vy: v[1], vz: v[2] }
        )),
        (time_ms(), quaternion(), v3()).prop_map(|(time_boot_ms, q, w)| MavMessage::ATTITUDE_QUATERNION(
            ATTITUDE_QUATERNION_DATA {
                time_boot_ms,
                q1: q[0],
                q2: q[1],
                q3: q[2],
                q4: q[3],
                rollspeed: w[0],
                pitchspeed: w[1],
                yawspeed: w[2],
                ..Default::default()
            }
        )),
        (time_ms(), any_f32()).prop_map(|(time_boot_ms, press_diff)| MavMessage::SCALED_PRESSURE(
            SCALED_PRESSURE_DATA { time_boot_ms, press_diff, ..Default::default() }
        )),
        (0usize..3, any_f32()).prop_map(|(id, v)| MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: v,
            param_count: 1,
            param_index: 0,
            param_id: ["MPC_THR_HOVER", "SENS_DPRES_OFF", "OTHER"][id].into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })),
        (any::<u8>(), any::<u8>(), any::<bool>()).prop_map(|(ts, tc, ok)| MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            result: if ok { MavResult::MAV_RESULT_ACCEPTED } else { MavResult::MAV_RESULT_DENIED },
            target_system: ts,
            target_component: tc,
            ..Default::default()
        })),
    ]
}

fn attitude_ok(euler: &[f64; 3]) -> bool {
    let pi = std::f64::consts::PI;
    let q = quaternion_zyx(euler);
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    euler.iter().all(|v| v.is_finite())
        && euler[0].abs() <= pi
        && euler[1].abs() <= pi / 2.0 + 1e-12
        && euler[2].abs() <= pi
        && (norm - 1.0).abs() < 1e-9
        && euler_zyx(&q)
            .iter()
            .zip(euler)
            .all(|(a, b)| (a - b).abs() < 1e-6 || (a - b).abs() > std::f64::consts::TAU - 1e-6)
}

proptest! {
    #![proptest_config(config(256))]

    /// Any sequence of the messages the inbox reads, with any values (NaN, infinities, huge,
    /// degenerate quaternions, unknown frames, clock jumps), sequence numbers and receive gaps:
    /// every stored part of the state is finite, its attitude a unit rotation (Euler angles in
    /// range whose quaternion has norm 1), its sample time never after its receive time nor
    /// after now; the estimate is finite or refused; the pitot readings are finite; the hover
    /// throttle, when taken, is in (0, 1).
    #[test]
    fn the_inbox_keeps_a_finite_state_on_any_messages(
        msgs in proptest::collection::vec((message(), any::<u8>(), prop_oneof![4 => 0.0f64..0.05, 1 => 0.0f64..5.0]), 1..80),
        source in prop_oneof![Just(StateSource::Auto), Just(StateSource::Odometry), Just(StateSource::LocalPosition)],
    ) {
        let mut ib = Inbox::new(32);
        let mut t_rx = 10.0;
        for (msg, seq, dt) in &msgs {
            t_rx += dt;
            ib.on_message(&MavHeader { system_id: 1, component_id: 1, sequence: *seq }, msg, t_rx);
            let tm = &ib.telemetry;
            if let Some((pv, att)) = &tm.odometry {
                prop_assert!(pv.value.p.iter().chain(&pv.value.v).chain(&att.value.rates).all(|v| v.is_finite()));
                prop_assert!(attitude_ok(&att.value.euler), "{:?}", att.value.euler);
                prop_assert!(pv.t <= t_rx && att.t <= t_rx && pv.t.is_finite(), "sample {} after receive {}", pv.t, t_rx);
            }
            if let Some(pv) = &tm.local_position {
                prop_assert!(pv.value.p.iter().chain(&pv.value.v).all(|v| v.is_finite()));
                prop_assert!(pv.t <= t_rx && pv.t.is_finite(), "sample {} after receive {}", pv.t, t_rx);
            }
            if let Some(att) = &tm.attitude {
                prop_assert!(attitude_ok(&att.value.euler), "{:?}", att.value.euler);
                prop_assert!(att.value.rates.iter().all(|v| v.is_finite()));
                prop_assert!(att.t <= t_rx && att.t.is_finite(), "sample {} after receive {}", att.t, t_rx);
            }
            if let Ok(s) = tm.estimate(source, t_rx, 0.1) {
                prop_assert!(s.x.iter().chain(&s.rates).all(|v| v.is_finite()) && s.t <= t_rx);
            }
            if let Some(h) = ib.hover_throttle {
                prop_assert!(h > 0.0 && h < 1.0);
            }
            if let Some(a) = ib.autopilot {
                prop_assert!(a.heartbeat_t <= a.seen_t && a.seen_t <= t_rx);
            }
            let mut acks = [Ack::default(); ACK_RING];
            let (n, _) = ib.acks_since(0, &mut acks);
            prop_assert!(n <= ACK_RING);
            while let Some(r) = ib.pitot.poll(t_rx) {
                if let Ok(r) = r {
                    prop_assert!(r.dp_pa.is_finite() && r.t <= t_rx, "{:?}", r);
                }
            }
        }
    }

    /// The clock map on any sequence of stamps (jumps back and forth, NaN, huge values) and
    /// receive times that never go back: a mapped time is never after its receive time and is
    /// finite, the rate stays within its bounds, the offset is finite once a sample was taken.
    #[test]
    fn the_clock_map_never_maps_after_the_receive_time(
        samples in proptest::collection::vec((
            prop_oneof![6 => 0.0f64..0.05, 1 => 0.0f64..3.0],
            prop_oneof![6 => -0.01f64..0.06, 1 => -50.0f64..50.0, 1 => Just(f64::NAN), 1 => any::<f64>()],
        ), 1..300),
    ) {
        let mut c = ClockMap::new();
        let (mut t_rx, mut t_remote) = (3.0, 100.0);
        for (dt, d_remote) in samples {
            t_rx += dt;
            let remote = if d_remote.is_finite() && d_remote.abs() < 1e6 { t_remote + d_remote } else { d_remote };
            if remote.is_finite() && remote.abs() < 1e6 {
                t_remote = remote;
            }
            let t = c.observe(remote, t_rx);
            prop_assert!(t <= t_rx && t.is_finite(), "mapped {} for receive {}", t, t_rx);
            prop_assert!((MIN_RATE..=MAX_RATE).contains(&c.rate()), "rate {}", c.rate());
            if let Some(o) = c.offset() {
                prop_assert!(o.is_finite());
            }
        }
    }

    /// A real autopilot's clock (our rate, any offset) with one-way latencies from 0 to 1 ms and
    /// samples 5-50 ms apart: the rate stays 1 and a mapped time lies between the true sample
    /// time and its arrival.
    #[test]
    fn the_clock_map_is_exact_within_the_latency_on_a_real_autopilot(
        offset in -1e4f64..1e4,
        samples in proptest::collection::vec((0.005f64..0.05, 0.0f64..0.001), 2..600),
    ) {
        let mut c = ClockMap::new();
        let mut t_true = 5.0;
        for (dt, latency) in samples {
            t_true += dt;
            let t_rx = t_true + latency;
            let t = c.observe(t_true - offset, t_rx);
            prop_assert_eq!(c.rate(), 1.0);
            prop_assert!(t >= t_true - 1e-9 && t <= t_rx, "mapped {} for truth {} arrival {}", t, t_true, t_rx);
        }
    }

    /// Any bytes as a key file: never a panic; a key is accepted only as 64 hex digits (and
    /// then is their value) or exactly 32 raw bytes (and then is those), never all zero; a
    /// refusal says what was expected or that the key is unset.
    #[test]
    fn the_signing_key_parser_accepts_only_hex_or_raw_keys(
        bytes in prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..80),
            proptest::collection::vec(any::<u8>(), 32..=32),
            "[ \n\t]{0,3}[0-9a-fA-F]{62,66}[ \n\t]{0,3}".prop_map(String::into_bytes),
            "[0-9a-gA-G]{64}".prop_map(String::into_bytes),
            "[0-9a-f\u{e9}]{63}".prop_map(String::into_bytes),
        ],
        link_id in any::<u8>(),
    ) {
        match SigningKey::parse(&bytes, link_id) {
            Ok(k) => {
                prop_assert_ne!(k.secret, [0u8; 32]);
                prop_assert_eq!(k.link_id, link_id);
                let text = std::str::from_utf8(&bytes).ok().map(str::trim);
                match text {
                    Some(t) if t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()) => {
                        for i in 0..32 {
                            prop_assert_eq!(k.secret[i], u8::from_str_radix(&t[2 * i..2 * i + 2], 16).unwrap());
                        }
                    }
                    _ => {
                        prop_assert_eq!(bytes.len(), 32);
                        prop_assert_eq!(&k.secret[..], &bytes[..]);
                    }
                }
            }
            Err(e) => prop_assert!(e.contains("expected 64 hexadecimal digits or 32 raw bytes") || e.contains("all zero"), "{}", e),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The offboard state machine

/// What the autopilot does in one period.
#[derive(Debug, Clone)]
struct ApStep {
    dt: f64,
    /// Heard this period (a heartbeat); else silent.
    heard: bool,
    mode: u8,
    armed: bool,
    rejected: Rejected,
    can_stream: bool,
    /// 0: update, 1: stop() first, 2: hand_over() first, 3: cut_short() first, 4: rebooted()
    /// first (the loop saw the autopilot's clock restart).
    call: u8,
}

fn ap_step() -> impl Strategy<Value = ApStep> {
    (
        prop_oneof![8 => 0.02f64..0.05, 1 => 0.3f64..4.0],
        proptest::bool::weighted(0.9),
        prop_oneof![6 => Just(0u8), 1 => 1u8..5],
        proptest::bool::weighted(0.85),
        (proptest::bool::weighted(0.1), proptest::bool::weighted(0.1)),
        proptest::bool::weighted(0.9),
        prop_oneof![20 => Just(0u8), 1 => 1u8..5],
    )
        .prop_map(|(dt, heard, mode, armed, (set_mode, arm), can_stream, call)| ApStep {
            dt,
            heard,
            mode,
            armed,
            rejected: Rejected { set_mode, arm },
            can_stream,
            call,
        })
}

fn mode_of(k: u8) -> Px4Mode {
    [Px4Mode::OFFBOARD, Px4Mode::HOLD, Px4Mode::POSITION, Px4Mode::LAND, Px4Mode { main: 1, sub: 0 }][usize::from(k)]
}

proptest! {
    #![proptest_config(config(256))]

    /// The offboard machine against an autopilot that switches modes, disarms, refuses, falls
    /// silent and comes back, with stops, hand-overs, cut-shorts and reboots at any time: after
    /// the pilot took over, after a refusal (`Refused`), after a reboot while streaming and
    /// after a hand-over ended, no setpoint and no request ever again; while the autopilot is lost, none either, and once lost in control it
    /// is flown again only if it comes back in OFFBOARD and armed; a mode request during a
    /// hand-over only while the autopilot shows OFFBOARD; an arm request only in OFFBOARD.
    #[test]
    fn the_offboard_machine_never_streams_or_requests_after_the_pilot_a_refusal_or_a_loss(
        steps in proptest::collection::vec(ap_step(), 1..200),
        arm in any::<bool>(),
        handover in prop_oneof![
            Just(windmpc_runtime::mavlink::px4::offboard::HandoverMode::Auto),
            Just(windmpc_runtime::mavlink::px4::offboard::HandoverMode::Land),
        ],
    ) {
        let cfg = OffboardConfig { arm, handover_mode: handover, ..OffboardConfig::default() };
        let mut m = Offboard::new(cfg);
        let mut now = 0.0;
        let mut view: Option<AutopilotView> = None;
        let mut over: Option<String> = None;
        let mut lost_in_control = false;
        let mut seen: Option<AutopilotView> = None;
        for s in &steps {
            now += s.dt;
            if s.heard {
                view = Some(AutopilotView { mode: mode_of(s.mode), armed: s.armed, heartbeat_t: now, seen_t: now });
            }
            let alive = view.filter(|v| now - v.seen_t <= cfg.heartbeat_timeout);
            // hand_over() and cut_short() decide on the view the last update gave (the machine
            // has not seen this period's heartbeat yet); stop() and update() on this period's.
            let mut decisions: Vec<(Decision, Option<AutopilotView>)> = Vec::new();
            match s.call {
                1 => decisions.push((m.stop(now, view), alive)),
                2 => decisions.push((m.hand_over(now), seen)),
                3 => decisions.push((m.cut_short(now), seen)),
                4 => decisions.push((m.rebooted(now), seen)),
                _ => {}
            }
            let before = m.phase();
            decisions.push((m.update(now, view, s.rejected, s.can_stream), alive));
            seen = alive;
            for (d, alive) in &decisions {
                let alive = *alive;
                if let Some(why) = &over {
                    prop_assert!(!d.stream && d.request.is_none(), "{:?} after {}", d, why);
                }
                if alive.is_none() {
                    prop_assert!(!d.stream && d.request.is_none(), "{:?} with the autopilot lost", d);
                }
                if let Some(Request::SetMode(mode)) = d.request
                    && mode != Px4Mode::OFFBOARD
                {
                    prop_assert!(alive.is_some_and(|v| v.mode.is_offboard()), "hand-over request {:?} outside OFFBOARD", mode);
                }
                if d.request == Some(Request::Arm) {
                    prop_assert!(alive.is_some_and(|v| v.mode.is_offboard()) && arm);
                }
                match d.event {
                    Some(Event::PilotTookOver(_)) => over = Some("the pilot took over".into()),
                    Some(Event::Refused) => over = Some("a refusal".into()),
                    Some(Event::LeftOffboardWhileLost(_)) => over = Some("a loss in control, back in another mode".into()),
                    Some(Event::AutopilotRebooted(true)) => over = Some("a reboot while fly streamed".into()),
                    Some(Event::HandedOver { .. } | Event::HandoverUnconfirmed(..) | Event::StopCutShort(_)) => {
                        over = Some("the hand-over".into());
                    }
                    Some(Event::AutopilotLost) => {
                        lost_in_control = matches!(before, windmpc_runtime::mavlink::px4::offboard::Phase::Active { .. });
                    }
                    Some(Event::OffboardEntered) if lost_in_control => {
                        prop_assert!(alive.is_some_and(|v| v.mode.is_offboard() && v.armed));
                        lost_in_control = false;
                    }
                    Some(Event::AutopilotFound) => lost_in_control = false,
                    _ => {}
                }
            }
            if over.is_some() {
                prop_assert!(m.phase().is_passive(), "{:?}", m.phase());
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The fly config

/// Every key of the config file with a value that is usually in range.
const KEYS: &[(&str, &str)] = &[
    ("autopilot.system_id", "1"),
    ("autopilot.component_id", "1"),
    ("companion.system_id", "1"),
    ("companion.component_id", "191"),
    ("telemetry.state_source", "\"auto\""),
    ("telemetry.state_rate_hz", "50.0"),
    ("telemetry.pitot", "\"none\""),
    ("telemetry.pitot_rate_hz", "100.0"),
    ("telemetry.state_timeout", "0.1"),
    ("telemetry.pitot_offset_pa", "0.0"),
    ("telemetry.pitot_offset_from_px4", "false"),
    ("offboard.arm", "false"),
    ("offboard.stream_before_switch", "1.5"),
    ("offboard.retry_interval", "1.0"),
    ("offboard.max_requests", "5"),
    ("offboard.heartbeat_timeout", "3.0"),
    ("offboard.handover_mode", "\"auto\""),
    ("offboard.handover_timeout", "3.0"),
    ("offboard.takeover", "[\"hold\", \"position\"]"),
    ("thrust.measure_hover", "true"),
    ("thrust.hover_throttle", "0.5"),
    ("thrust.curve", "0.0"),
    ("thrust.min", "0.0"),
    ("thrust.max", "1.0"),
    ("control.wind_preview", "true"),
    ("control.max_fallback_steps", "10"),
    ("control.deadline", "0.5"),
    ("control.max_deadline_misses", "5"),
    ("control.reference_offset", "[0.0, 0.0, 0.0]"),
];

fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => prop_oneof![-1e3f64..1e3, -2.0f64..2.0, Just(0.0), Just(1e300), Just(-1e-300), Just(1e-9)].prop_map(|v| format!("{v:?}")),
        1 => prop_oneof![Just("nan"), Just("inf"), Just("-inf")].prop_map(str::to_string),
        2 => prop_oneof![Just(0i64), Just(1), Just(-1), Just(255), Just(256), Just(31), Just(4_294_967_296)].prop_map(|v| v.to_string()),
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => prop_oneof![Just("\"auto\""), Just("\"odometry\""), Just("\"hold\""), Just("\"land\""), Just("\"i2c\""), Just("\"gps\""), Just("\"\"")].prop_map(str::to_string),
        1 => proptest::collection::vec(prop_oneof![-1e3f64..1e3, Just(f64::NAN)], 0..5)
            .prop_map(|v| format!("[{}]", v.iter().map(|x| if x.is_nan() { "nan".to_string() } else { format!("{x:?}") }).collect::<Vec<_>>().join(", "))),
    ]
}

/// A config file: some keys with their usual value or an arbitrary one, sometimes an unknown key.
fn config_text() -> impl Strategy<Value = (String, Vec<String>)> {
    (
        proptest::collection::vec((any::<prop::sample::Index>(), proptest::option::weighted(0.6, toml_value())), 0..8),
        proptest::bool::weighted(0.05),
    )
        .prop_map(|(edits, unknown)| {
            let mut chosen: Vec<(String, String)> = Vec::new();
            for (i, v) in edits {
                let (key, usual) = KEYS[i.index(KEYS.len())];
                chosen.retain(|(k, _)| k != key);
                chosen.push((key.to_string(), v.unwrap_or_else(|| usual.to_string())));
            }
            if unknown {
                chosen.push(("control.integral_gain".to_string(), "1.0".to_string()));
            }
            chosen.sort();
            let mut text = String::new();
            let mut table = "";
            for (k, v) in &chosen {
                let (t, leaf) = k.split_once('.').unwrap();
                if t != table {
                    text.push_str(&format!("[{t}]\n"));
                    table = t;
                }
                text.push_str(&format!("{leaf} = {v}\n"));
            }
            (text, chosen.into_iter().map(|(k, _)| k).collect())
        })
}

/// One link for every case (its receive thread lives as long as the test process): nothing
/// listens to it, so what the flight sends goes nowhere.
fn link() -> &'static Link {
    static LINK: OnceLock<Link> = OnceLock::new();
    LINK.get_or_init(|| {
        let opts = LinkOptions {
            url: "udpin:127.0.0.1:0".into(),
            own: (1, 191),
            accept: Accept::FirstAutopilot,
            signing: None,
        };
        Link::open(&opts, std::time::Instant::now(), |_, _, _| {}).unwrap()
    })
}

proptest! {
    #![proptest_config(config(48))]

    /// Arbitrary config files: a refused one gets an error naming the file and one of the keys
    /// it set (or the unknown one); an accepted one builds a flight that flies, with an armed
    /// vehicle in OFFBOARD, a state and PX4's hover throttle: a setpoint every tick, finite and
    /// within the thrust bounds, and no panic.
    #[test]
    fn any_config_is_refused_by_field_or_flies_without_a_panic((text, keys) in config_text()) {
        let file = Path::new("fly.toml");
        match FlyConfig::parse(&text, file) {
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("fly.toml"), "{}", msg);
                let named = keys.iter().any(|k| {
                    let leaf = k.split_once('.').unwrap().1;
                    msg.contains(k.as_str()) || msg.contains(leaf)
                });
                prop_assert!(named, "no field named in `{}` for\n{}", msg, text);
                if let ConfigError::Field { field, .. } = &e {
                    prop_assert!(keys.iter().any(|k| field.starts_with(k.as_str())), "{} not set in\n{}", field, text);
                }
            }
            Ok(mut cfg) => {
                // The lockstep flight has no pitot (the pipeline is the wind tests' subject).
                cfg.telemetry.pitot = PitotSource::None;
                let thrust = cfg.thrust;
                let cfg_timeouts = (cfg.telemetry.state_timeout, cfg.offboard.heartbeat_timeout);
                let mut flight = Flight::new(cfg, mpc_generated::DEFAULT_PARAMS, None, None);
                let inbox = Mutex::new(Inbox::new(16));
                let mut seq = 0u8;
                let mut feed = |ib: &Mutex<Inbox>, msg: &MavMessage, t: f64| {
                    seq = seq.wrapping_add(1);
                    ib.lock().unwrap().on_message(&MavHeader { system_id: 1, component_id: 1, sequence: seq }, msg, t);
                };
                // PX4's MPC_THR_HOVER, as PX4 answers fly's first request: without it (and no
                // `thrust.hover_throttle`) fly waits for it and sends nothing.
                feed(&inbox, &MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                    param_value: 0.5,
                    param_count: 1,
                    param_index: 0,
                    param_id: "MPC_THR_HOVER".into(),
                    param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                }), 0.5);
                let ts = mpc_generated::generated::TS;
                // Ticks with a setpoint, from the second on (the first takes the state).
                let mut sent = 0;
                for k in 0..8 {
                    let t = 0.5 + k as f64 * ts;
                    let ms = (t * 1e3) as u32;
                    feed(&inbox, &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, Px4Mode::OFFBOARD, true), t);
                    feed(&inbox, &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: ms, z: -2.0, ..Default::default() }), t);
                    feed(&inbox, &MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA { time_boot_ms: ms, q1: 1.0, ..Default::default() }), t);
                    let r = flight.tick(t + 0.001, link(), &inbox);
                    if let Some(sp) = r.setpoint {
                        sent += usize::from(k > 0);
                        prop_assert!(sp.rates.iter().all(|v| v.is_finite()), "{:?}", sp);
                        let (lo, hi) = (thrust.min.max(0.0), thrust.max.min(1.0));
                        prop_assert!(sp.thrust >= lo && sp.thrust <= hi, "thrust {} outside [{}, {}]", sp.thrust, lo, hi);
                    }
                }
                // It flew: fly took the vehicle already in OFFBOARD and streamed every tick after
                // the first. Unless a timeout is shorter than the 1 ms between this feed and the
                // tick (then the state or the autopilot is never fresh: accepted, not flyable), or
                // fly handed the vehicle back by its own rule: a deadline no step meets
                // (`control.deadline` 1e-9) cuts the first steps, with no plan yet to shift the
                // MPC cannot fly and hands over, and a hand-over that ends at once
                // (`offboard.handover_timeout` 1e-9) sends nothing after it.
                let fresh = cfg_timeouts.0 > 0.001 && cfg_timeouts.1 > 0.001;
                let st = flight.stats;
                let handed_back = st.handovers > 0 && (st.deadline_cuts > 0 || st.deadline_handovers > 0) && matches!(flight.phase(), windmpc_runtime::mavlink::px4::offboard::Phase::HandedOver { .. });
                prop_assert!(!fresh || sent == 7 || handed_back, "setpoints in {} of the 7 ticks after the first, phase {:?}, {:?}, for\n{}", sent, flight.phase(), flight.stats, text);
                let _ = flight.stop(1.0, link(), &inbox);
                prop_assert!(flight.finish().is_ok());
            }
        }
    }
}
