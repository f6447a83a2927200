//! The pre-flight check of PX4's parameters: what `fly` reads from the autopilot before it
//! takes the vehicle, and what each value means for a body-rate OFFBOARD flight.
//!
//! [`PARAMS`] are asked for with `PARAM_REQUEST_READ` (the same rounds as `SENS_DPRES_OFF`, at
//! `offboard.retry_interval`, at most `offboard.max_requests` rounds); PX4 v1.12 does not answer
//! a name it lacks (no `PARAM_VALUE`, no STATUSTEXT), so a missing one is known when the rounds
//! run out. [`Px4Params`] keeps what came back (PX4 sends integers bytewise in the float field,
//! `MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`); [`check`] turns them into [`Finding`]s:
//!
//! | parameter | warned about (refused by `fly --strict`) |
//! | --- | --- |
//! | `COM_OF_LOSS_T` | above 1 s (PX4 flies fly's last rates and thrust that long after fly stops) or below 0.2 s (a late setpoint on a loaded companion trips the failsafe) |
//! | `COM_OBL_ACT` | -1 (disabled), 3 (terminate), 4 (lockdown): the loss without RC |
//! | `COM_OBL_RC_ACT` | -1 (disabled), 6 (terminate), 7 (lockdown): the loss with RC |
//! | `COM_RC_OVERRIDE` | bit 1 (offboard) clear while an RC transmitter is an input (`COM_RC_IN_MODE` 0, 2, 3) |
//! | `MAV_TYPE` | not a multirotor (2 quad, 13 hexa, 14 octo, 15 tri) |
//! | `THR_MDL_FAC` | non-zero while `thrust.curve` is non-zero (the curve applied twice) |
//! | `SENS_EN_DLVR` | 0 with the pitot on PX4 (the driver is off); absent is a note (v1.12 has no DLVR driver) |
//! | `MAV_x_RATE` | the streams fly asks for exceed the onboard link's budget (bytes/s) |
//!
//! Notes (printed, never refused): `MPC_USE_HTE` 1 (PX4 flies its own hover-thrust estimate, so
//! `MPC_THR_HOVER` may be stale), `MAV_x_FORWARD` 0 on the onboard link (QGroundControl does not
//! see fly's STATUSTEXT), a parameter this PX4 lacks, a link whose rate is not a parameter.
//!
//! The link: the `MAV_x` instance with `MAV_x_MODE` 2 (Onboard) and a port (`MAV_x_CONFIG` not
//! 0). PX4 SITL starts its links from its startup script (no `MAV_x_CONFIG` at all): its rate is
//! not checked there. `MAV_x_RATE` 0 is half the serial line's capacity (baud / 20 bytes/s, the
//! baud of fly's own `serial:` address). The streams' bytes are the mavlink crate's encoded
//! lengths plus the MAVLink 2 frame (12 bytes, 13 more signed), at the rates fly requests.
//!
//! Nothing here allocates: the findings are a fixed array of static texts and numbers.

use super::requests::ParamRequest;
use crate::mavlink::link::Link;
use ::mavlink::MessageData;
use ::mavlink::dialects::common::{self as mav, MavParamType};

/// The parameters asked for, in this order.
pub const PARAMS: [&str; 22] = [
    "COM_OF_LOSS_T",
    "COM_OBL_ACT",
    "COM_OBL_RC_ACT",
    "COM_RC_OVERRIDE",
    "COM_RC_IN_MODE",
    "MAV_TYPE",
    "THR_MDL_FAC",
    "MPC_USE_HTE",
    "SENS_EN_DLVR",
    "SENS_DPRES_OFF",
    "MAV_0_CONFIG",
    "MAV_1_CONFIG",
    "MAV_2_CONFIG",
    "MAV_0_MODE",
    "MAV_1_MODE",
    "MAV_2_MODE",
    "MAV_0_RATE",
    "MAV_1_RATE",
    "MAV_2_RATE",
    "MAV_0_FORWARD",
    "MAV_1_FORWARD",
    "MAV_2_FORWARD",
];

/// The values of [`PARAMS`] PX4 sent.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Px4Params {
    values: [Option<f64>; PARAMS.len()],
}

/// A `PARAM_VALUE`'s number: a float as is, an integer from its bytes (PX4 sends them bytewise).
pub fn decode(value: f32, kind: MavParamType) -> f64 {
    use MavParamType as T;
    let bits = value.to_bits();
    match kind {
        T::MAV_PARAM_TYPE_REAL32 | T::MAV_PARAM_TYPE_REAL64 => f64::from(value),
        T::MAV_PARAM_TYPE_UINT8 => f64::from(bits as u8),
        T::MAV_PARAM_TYPE_INT8 => f64::from(bits as u8 as i8),
        T::MAV_PARAM_TYPE_UINT16 => f64::from(bits as u16),
        T::MAV_PARAM_TYPE_INT16 => f64::from(bits as u16 as i16),
        T::MAV_PARAM_TYPE_UINT32 => f64::from(bits),
        _ => f64::from(bits as i32),
    }
}

impl Px4Params {
    /// One `PARAM_VALUE` (any other name is ignored).
    pub fn on_value(&mut self, p: &mav::PARAM_VALUE_DATA) {
        let id = p.param_id.to_str().unwrap_or("");
        if let Some(i) = PARAMS.iter().position(|n| *n == id) {
            let v = decode(p.param_value, p.param_type);
            if v.is_finite() {
                self.values[i] = Some(v);
            }
        }
    }

    /// Sets `name` (tests, and values known otherwise).
    pub fn set(&mut self, name: &str, value: f64) {
        if let Some(i) = PARAMS.iter().position(|n| *n == name) {
            self.values[i] = Some(value);
        }
    }

    /// The value of `name`, if PX4 sent it.
    pub fn get(&self, name: &str) -> Option<f64> {
        PARAMS.iter().position(|n| *n == name).and_then(|i| self.values[i])
    }

    /// The names not received yet.
    pub fn missing(&self) -> impl Iterator<Item = &'static str> + '_ {
        PARAMS.iter().zip(self.values.iter()).filter(|(_, v)| v.is_none()).map(|(n, _)| *n)
    }

    /// Every one of [`PARAMS`] arrived.
    pub fn complete(&self) -> bool {
        self.values.iter().all(Option::is_some)
    }
}

/// The reads of [`PARAMS`]: one [`ParamRequest`] each (asked together, each until it arrives
/// or its requests run out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamReads {
    reads: [ParamRequest; PARAMS.len()],
}

impl ParamReads {
    /// At most `max` requests of each, `interval` s apart.
    pub fn new(max: u32, interval: f64) -> ParamReads {
        ParamReads { reads: PARAMS.map(|name| ParamRequest::new(name, true, max, interval)) }
    }

    /// One tick at `now` with the values `got` so far (`heard`: the autopilot is): every read
    /// polled; `true` once all settled.
    pub fn poll(&mut self, now: f64, got: &Px4Params, heard: bool, link: &Link, target: (u8, u8)) -> bool {
        for (name, read) in PARAMS.iter().zip(self.reads.iter_mut()) {
            let _ = read.poll(now, got.get(name), heard, link, target);
        }
        self.reads.iter().all(ParamRequest::settled)
    }
}

/// How a finding weighs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// As fly needs it.
    Ok,
    /// Said, never refused.
    Note,
    /// Refused by `fly --strict`.
    Warn,
}

impl Level {
    /// The word printed before the finding.
    pub fn name(self) -> &'static str {
        match self {
            Level::Ok => "ok",
            Level::Note => "note",
            Level::Warn => "WARNING",
        }
    }
}

/// One line of the check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finding {
    /// The parameter (or `MAV_x_RATE` of the link found).
    pub name: &'static str,
    /// Its value (`None`: PX4 does not have it).
    pub value: Option<f64>,
    /// How it weighs.
    pub level: Level,
    /// What the value means for the flight.
    pub text: &'static str,
    /// The numbers of the link's budget (bytes/s requested, bytes/s allowed), NaN elsewhere.
    pub budget: (f64, f64),
}

/// What the check needs besides PX4's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Context {
    /// `thrust.curve`.
    pub thrust_curve: f64,
    /// `thrust.hover_throttle` is configured (MPC_THR_HOVER not used).
    pub hover_configured: bool,
    /// The pitot is read from PX4 (not the companion's I2C, not none).
    pub pitot_on_px4: bool,
    /// Bytes/s of the streams fly requests ([`requested_bytes_per_s`]).
    pub requested: f64,
    /// fly's own serial baud (a `serial:` address), for `MAV_x_RATE` 0.
    pub serial_baud: Option<u32>,
}

/// At most this many findings.
pub const MAX_FINDINGS: usize = 12;

/// The check's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Check {
    findings: [Option<Finding>; MAX_FINDINGS],
}

impl Check {
    /// The findings, in the order checked.
    pub fn findings(&self) -> impl Iterator<Item = &Finding> {
        self.findings.iter().flatten()
    }

    /// How many findings weigh `level`.
    pub fn count(&self, level: Level) -> usize {
        self.findings().filter(|f| f.level == level).count()
    }

    fn push(&mut self, f: Finding) {
        if let Some(slot) = self.findings.iter_mut().find(|s| s.is_none()) {
            *slot = Some(f);
        }
    }
}

/// MAVLink 2 framing around a payload: start byte, 9 header bytes, 2 checksum bytes.
pub const FRAME_OVERHEAD: usize = 12;
/// A signed frame's signature.
pub const SIGNATURE: usize = 13;

/// Bytes/s of one message at `hz` (its full encoded length: PX4 trims trailing zeros, so this
/// is the upper bound).
pub fn stream_bytes<M: MessageData>(hz: f64, signed: bool) -> f64 {
    hz * (M::ENCODED_LEN + FRAME_OVERHEAD + if signed { SIGNATURE } else { 0 }) as f64
}

/// Bytes/s of the streams fly requests: the state (`ODOMETRY`, or `LOCAL_POSITION_NED` and
/// `ATTITUDE_QUATERNION`) at `state_hz`, the pitot's message at `pitot_hz` (`None`: no pitot
/// from PX4), the heartbeat, and the answers to fly's TIMESYNC (1 Hz).
pub fn requested_bytes_per_s(odometry: bool, state_hz: f64, pitot: Option<(bool, f64)>, signed: bool) -> f64 {
    let state = if odometry {
        stream_bytes::<mav::ODOMETRY_DATA>(state_hz, signed)
    } else {
        stream_bytes::<mav::LOCAL_POSITION_NED_DATA>(state_hz, signed)
            + stream_bytes::<mav::ATTITUDE_QUATERNION_DATA>(state_hz, signed)
    };
    let pitot = match pitot {
        Some((true, hz)) => stream_bytes::<mav::HIGHRES_IMU_DATA>(hz, signed),
        Some((false, hz)) => stream_bytes::<mav::SCALED_PRESSURE_DATA>(hz, signed),
        None => 0.0,
    };
    state + pitot + stream_bytes::<mav::HEARTBEAT_DATA>(1.0, signed) + stream_bytes::<mav::TIMESYNC_DATA>(1.0, signed)
}

const MULTIROTORS: [f64; 4] = [2.0, 13.0, 14.0, 15.0];

/// The check of `p` for a flight under `ctx`.
pub fn check(p: &Px4Params, ctx: &Context) -> Check {
    let mut c = Check { findings: [None; MAX_FINDINGS] };
    let nan = (f64::NAN, f64::NAN);
    let mut say = |name: &'static str, level: Level, text: &'static str| {
        c.push(Finding { name, value: p.get(name), level, text, budget: nan });
    };
    let absent = "this PX4 does not have it";
    match p.get("COM_OF_LOSS_T") {
        None => say("COM_OF_LOSS_T", Level::Warn, absent),
        Some(t) if t > 1.0 => say(
            "COM_OF_LOSS_T",
            Level::Warn,
            "PX4 flies fly's last rates and thrust this long after fly stops: set at most 1 s (0.5 s)",
        ),
        Some(t) if t < 0.2 => {
            say("COM_OF_LOSS_T", Level::Warn, "a setpoint this late on a loaded companion trips the failsafe")
        }
        Some(_) => say("COM_OF_LOSS_T", Level::Ok, "the offboard-loss timeout"),
    }
    match p.get("COM_OBL_ACT") {
        None => say("COM_OBL_ACT", Level::Note, absent),
        Some(a) if a == -1.0 || a == 3.0 || a == 4.0 => say(
            "COM_OBL_ACT",
            Level::Warn,
            "the offboard loss without RC is disabled, terminates or locks down: set 0 (Land) or 1 (Hold)",
        ),
        Some(_) => say("COM_OBL_ACT", Level::Ok, "the offboard-loss action without RC"),
    }
    match p.get("COM_OBL_RC_ACT") {
        None => say("COM_OBL_RC_ACT", Level::Note, absent),
        Some(a) if a == -1.0 || a == 6.0 || a == 7.0 => say(
            "COM_OBL_RC_ACT",
            Level::Warn,
            "the offboard loss with RC is disabled, terminates or locks down: set 0 (Position)",
        ),
        Some(_) => say("COM_OBL_RC_ACT", Level::Ok, "the offboard-loss action with RC"),
    }
    let rc_transmitter = p.get("COM_RC_IN_MODE").is_none_or(|m| m == 0.0 || m == 2.0 || m == 3.0);
    match p.get("COM_RC_OVERRIDE") {
        None => say("COM_RC_OVERRIDE", Level::Note, absent),
        Some(v) if (v as i64) & 2 != 0 => {
            say("COM_RC_OVERRIDE", Level::Ok, "moving the sticks takes the vehicle back from OFFBOARD")
        }
        Some(_) if rc_transmitter => say(
            "COM_RC_OVERRIDE",
            Level::Warn,
            "the sticks do not take the vehicle back from OFFBOARD: set bit 1 (2, or 3 with auto modes)",
        ),
        Some(_) => say(
            "COM_RC_OVERRIDE",
            Level::Note,
            "no stick override of OFFBOARD (no RC transmitter input: COM_RC_IN_MODE 1 or 4)",
        ),
    }
    match p.get("MAV_TYPE") {
        Some(t) if MULTIROTORS.contains(&t) => say("MAV_TYPE", Level::Ok, "a multirotor"),
        None => say("MAV_TYPE", Level::Warn, absent),
        Some(_) => say("MAV_TYPE", Level::Warn, "not a multirotor (2, 13, 14, 15): fly's model is one"),
    }
    match p.get("THR_MDL_FAC") {
        Some(f) if f != 0.0 && ctx.thrust_curve != 0.0 => say(
            "THR_MDL_FAC",
            Level::Warn,
            "PX4 linearises the thrust with it and thrust.curve does again: set thrust.curve = 0",
        ),
        None => say("THR_MDL_FAC", Level::Note, absent),
        Some(_) => say("THR_MDL_FAC", Level::Ok, "PX4 applies it to fly's thrust (thrust.curve stays 0)"),
    }
    if !ctx.hover_configured {
        match p.get("MPC_USE_HTE") {
            Some(1.0) => say(
                "MPC_USE_HTE",
                Level::Note,
                "PX4 flies its hover-thrust estimate: MPC_THR_HOVER, which fly reads, may be stale",
            ),
            None => say("MPC_USE_HTE", Level::Note, absent),
            Some(_) => say("MPC_USE_HTE", Level::Ok, "PX4 hovers on MPC_THR_HOVER, as fly reads it"),
        }
    }
    if ctx.pitot_on_px4 {
        match p.get("SENS_EN_DLVR") {
            None => say(
                "SENS_EN_DLVR",
                Level::Note,
                "no DLVR driver in this PX4 (v1.12 has MS4525, MS5525, SDP3x, ETS): the probe needs one it has",
            ),
            Some(0.0) => say("SENS_EN_DLVR", Level::Warn, "the DLVR driver is off: no differential pressure"),
            Some(_) => say("SENS_EN_DLVR", Level::Ok, "the DLVR driver is on"),
        }
    }
    link_budget(p, ctx, &mut c);
    c
}

const RATE: [&str; 3] = ["MAV_0_RATE", "MAV_1_RATE", "MAV_2_RATE"];
const FORWARD: [&str; 3] = ["MAV_0_FORWARD", "MAV_1_FORWARD", "MAV_2_FORWARD"];

/// The onboard link's `MAV_x_RATE` against the requested bytes/s, and its forwarding.
fn link_budget(p: &Px4Params, ctx: &Context, c: &mut Check) {
    let nan = (f64::NAN, f64::NAN);
    let configs = ["MAV_0_CONFIG", "MAV_1_CONFIG", "MAV_2_CONFIG"];
    let modes = ["MAV_0_MODE", "MAV_1_MODE", "MAV_2_MODE"];
    if configs.iter().all(|n| p.get(n).is_none()) {
        c.push(Finding {
            name: "MAV_x_RATE",
            value: None,
            level: Level::Note,
            text: "no MAV_x_CONFIG: PX4's startup script starts its links (SITL); their rate is not checked",
            budget: (ctx.requested, f64::NAN),
        });
        return;
    }
    let Some(i) = (0..3).find(|&i| p.get(modes[i]) == Some(2.0) && p.get(configs[i]).is_some_and(|v| v != 0.0)) else {
        c.push(Finding {
            name: "MAV_x_RATE",
            value: None,
            level: Level::Note,
            text: "no MAV_x instance is an onboard link on a port (MAV_x_MODE 2, MAV_x_CONFIG set): not checked",
            budget: (ctx.requested, f64::NAN),
        });
        return;
    };
    let rate = p.get(RATE[i]);
    let budget = match (rate, ctx.serial_baud) {
        (Some(r), _) if r > 0.0 => Some(r),
        (Some(_), Some(baud)) => Some(f64::from(baud) / 20.0),
        _ => None,
    };
    let (level, text) = match budget {
        None => (Level::Note, "0: half the line's capacity, unknown to fly on this link: not checked"),
        Some(b) if ctx.requested > b => (
            Level::Warn,
            "the streams fly asks for exceed this link's budget (PX4 slows every stream): raise MAV_x_RATE",
        ),
        Some(_) => (Level::Ok, "the onboard link's budget holds fly's streams"),
    };
    c.push(Finding { name: RATE[i], value: rate, level, text, budget: (ctx.requested, budget.unwrap_or(f64::NAN)) });
    if p.get(FORWARD[i]) == Some(0.0) {
        c.push(Finding {
            name: FORWARD[i],
            value: Some(0.0),
            level: Level::Note,
            text: "the onboard link forwards nothing: QGroundControl does not see fly's STATUSTEXT",
            budget: nan,
        });
    }
}

/// One line of the check, for the terminal and the log's companion file.
pub fn line(f: &Finding) -> String {
    let value = f.value.map_or("absent".to_string(), |v| format!("{v}"));
    let budget = if f.budget.0.is_finite() {
        if f.budget.1.is_finite() {
            format!(" ({:.0} B/s requested, {:.0} B/s allowed)", f.budget.0, f.budget.1)
        } else {
            format!(" ({:.0} B/s requested)", f.budget.0)
        }
    } else {
        String::new()
    };
    format!("{} {} = {value}: {}{budget}", f.level.name(), f.name, f.text)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PX4 SITL v1.12's values (its `param show`, the default airframe).
    fn sitl() -> Px4Params {
        let mut p = Px4Params::default();
        for (n, v) in [
            ("COM_OF_LOSS_T", 1.0),
            ("COM_OBL_ACT", 0.0),
            ("COM_OBL_RC_ACT", 0.0),
            ("COM_RC_OVERRIDE", 1.0),
            ("COM_RC_IN_MODE", 1.0),
            ("MAV_TYPE", 2.0),
            ("THR_MDL_FAC", 0.0),
            ("MPC_USE_HTE", 1.0),
            ("SENS_DPRES_OFF", 0.001),
            ("MAV_0_MODE", 0.0),
            ("MAV_1_MODE", 2.0),
            ("MAV_2_MODE", 0.0),
            ("MAV_0_RATE", 1200.0),
            ("MAV_1_RATE", 0.0),
            ("MAV_2_RATE", 0.0),
        ] {
            p.set(n, v);
        }
        p
    }

    fn ctx() -> Context {
        Context {
            thrust_curve: 0.0,
            hover_configured: false,
            pitot_on_px4: true,
            requested: requested_bytes_per_s(false, 50.0, Some((true, 100.0)), false),
            serial_baud: None,
        }
    }

    #[test]
    fn px4_sitls_defaults_pass_and_each_wrong_value_is_warned_about() {
        let c = check(&sitl(), &ctx());
        assert_eq!(c.count(Level::Warn), 0, "{:?}", c.findings().map(line).collect::<Vec<_>>());
        let warned = |edit: &dyn Fn(&mut Px4Params), cx: Context| {
            let mut p = sitl();
            edit(&mut p);
            let c = check(&p, &cx);
            c.findings().filter(|f| f.level == Level::Warn).map(|f| f.name).collect::<Vec<_>>()
        };
        assert_eq!(warned(&|p| p.set("COM_OF_LOSS_T", 5.0), ctx()), ["COM_OF_LOSS_T"]);
        assert_eq!(warned(&|p| p.set("COM_OF_LOSS_T", 0.1), ctx()), ["COM_OF_LOSS_T"]);
        assert_eq!(warned(&|p| p.set("COM_OBL_ACT", -1.0), ctx()), ["COM_OBL_ACT"]);
        assert_eq!(warned(&|p| p.set("COM_OBL_RC_ACT", 6.0), ctx()), ["COM_OBL_RC_ACT"]);
        assert_eq!(warned(&|p| p.set("COM_RC_IN_MODE", 0.0), ctx()), ["COM_RC_OVERRIDE"]);
        assert!(warned(&|p| p.set("COM_RC_OVERRIDE", 3.0), ctx()).is_empty());
        assert_eq!(warned(&|p| p.set("MAV_TYPE", 1.0), ctx()), ["MAV_TYPE"]);
        assert_eq!(warned(&|p| p.set("THR_MDL_FAC", 0.3), Context { thrust_curve: 0.3, ..ctx() }), ["THR_MDL_FAC"]);
        assert!(warned(&|p| p.set("THR_MDL_FAC", 0.3), ctx()).is_empty(), "PX4 applies its own curve");
        assert_eq!(warned(&|p| p.set("SENS_EN_DLVR", 0.0), ctx()), ["SENS_EN_DLVR"]);
    }

    #[test]
    fn the_onboard_links_rate_is_checked_against_the_requested_bytes() {
        // 50 Hz LOCAL_POSITION_NED + ATTITUDE_QUATERNION, 100 Hz HIGHRES_IMU, heartbeat, TIMESYNC.
        let req = ctx().requested;
        let expected =
            50.0 * ((28 + 12) + (48 + 12)) as f64 + 100.0 * (63 + 12) as f64 + (9 + 12) as f64 + (18 + 12) as f64;
        assert_eq!(req, expected);
        let mut p = sitl();
        p.set("MAV_1_CONFIG", 102.0);
        p.set("MAV_0_CONFIG", 101.0);
        p.set("MAV_2_CONFIG", 0.0);
        p.set("MAV_1_RATE", 5000.0);
        p.set("MAV_1_FORWARD", 0.0);
        let c = check(&p, &ctx());
        let rate = c.findings().find(|f| f.name == "MAV_1_RATE").unwrap();
        assert_eq!((rate.level, rate.budget), (Level::Warn, (req, 5000.0)));
        assert!(c.findings().any(|f| f.name == "MAV_1_FORWARD" && f.level == Level::Note));
        // 0: baud / 20 of fly's own serial line.
        p.set("MAV_1_RATE", 0.0);
        let c = check(&p, &Context { serial_baud: Some(921_600), ..ctx() });
        let rate = c.findings().find(|f| f.name == "MAV_1_RATE").unwrap();
        assert_eq!((rate.level, rate.budget.1), (Level::Ok, 46_080.0));
        // SITL: no MAV_x_CONFIG, a note.
        let c = check(&sitl(), &ctx());
        assert!(c.findings().any(|f| f.name == "MAV_x_RATE" && f.level == Level::Note));
    }

    #[test]
    fn integers_are_read_from_their_bytes() {
        let mut p = Px4Params::default();
        p.on_value(&mav::PARAM_VALUE_DATA {
            param_value: f32::from_bits(3),
            param_count: 1,
            param_index: 0,
            param_id: "COM_RC_OVERRIDE".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_INT32,
        });
        p.on_value(&mav::PARAM_VALUE_DATA {
            param_value: 0.5,
            param_count: 1,
            param_index: 1,
            param_id: "COM_OF_LOSS_T".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        assert_eq!((p.get("COM_RC_OVERRIDE"), p.get("COM_OF_LOSS_T")), (Some(3.0), Some(0.5)));
        assert_eq!(p.missing().count(), PARAMS.len() - 2);
    }
}
