//! What `fly` sends PX4 besides its setpoints: the 1 Hz `HEARTBEAT`, the mode and arm commands,
//! the telemetry rates (`MAV_CMD_SET_MESSAGE_INTERVAL`), parameter reads (`PARAM_REQUEST_READ`)
//! and `TIMESYNC`; and the one rule every repeated request follows ([`Retried`]): sent at once,
//! again every `retry_interval` until answered, at most `max_requests` times.
//!
//! Message ids are the mavlink crate's (`MessageData::ID`), never typed by hand. A send error
//! is counted by the link and never stops the loop.
use super::estimate::StateSource;
use super::inbox::{Arrivals, PitotWanted, PitotWire};
use super::offboard::Request;
use crate::mavlink::link::Link;
use ::mavlink::MessageData;
use ::mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, HIGHRES_IMU_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType, ODOMETRY_DATA, PARAM_REQUEST_READ_DATA,
    SCALED_PRESSURE_DATA, TIMESYNC_DATA,
};

/// `ODOMETRY`'s message id (the state, with PX4's reset counter).
pub const MSG_ODOMETRY: u32 = ODOMETRY_DATA::ID;
/// `LOCAL_POSITION_NED`'s message id (the state's position and velocity half).
pub const MSG_LOCAL_POSITION_NED: u32 = LOCAL_POSITION_NED_DATA::ID;
/// `ATTITUDE_QUATERNION`'s message id (the state's attitude half).
pub const MSG_ATTITUDE_QUATERNION: u32 = ATTITUDE_QUATERNION_DATA::ID;
/// `SCALED_PRESSURE`'s message id (the pitot's differential pressure).
pub const MSG_SCALED_PRESSURE: u32 = SCALED_PRESSURE_DATA::ID;
/// `HIGHRES_IMU`'s message id (the pitot's differential pressure, PX4's onboard link).
pub const MSG_HIGHRES_IMU: u32 = HIGHRES_IMU_DATA::ID;

/// Sends `msg`; a send error is counted by the link and never stops the loop.
pub fn send(link: &Link, msg: &MavMessage) {
    let _ = link.send(msg);
}

/// `COMMAND_LONG` with `cmd` and its seven parameters `p` to `target` (system, component).
pub fn command(cmd: MavCmd, target: (u8, u8), p: [f32; 7]) -> MavMessage {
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

/// Our 1 Hz `HEARTBEAT`: an onboard controller, active.
pub fn heartbeat(link: &Link) {
    send(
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

/// The offboard machine's request `r`: `DO_SET_MODE` with PX4's mode parameters, or arm.
pub fn mode_request(link: &Link, target: (u8, u8), r: Request) {
    let msg = match r {
        Request::SetMode(mode) => {
            let (p1, p2, p3) = super::set_mode_params(mode);
            command(MavCmd::MAV_CMD_DO_SET_MODE, target, [p1, p2, p3, 0.0, 0.0, 0.0, 0.0])
        }
        Request::Arm => command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, target, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    };
    send(link, &msg);
}

/// `TIMESYNC` asking for the round trip of `ts1` (ns, our clock).
pub fn timesync(link: &Link, target: (u8, u8), ts1: i64) {
    send(
        link,
        &MavMessage::TIMESYNC(TIMESYNC_DATA { tc1: 0, ts1, target_system: target.0, target_component: target.1 }),
    );
}

/// A request repeated until answered: due at once, then every `interval` s, at most `max`
/// times; exhausted once the last one's wait is over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Retried {
    max: u32,
    interval: f64,
    sent: u32,
    next: f64,
}

impl Retried {
    /// At most `max` requests, `interval` s apart.
    pub fn new(max: u32, interval: f64) -> Retried {
        Retried { max, interval, sent: 0, next: 0.0 }
    }

    /// Requests sent so far.
    pub fn sent(&self) -> u32 {
        self.sent
    }

    /// Time for the next request at `now`: counted (the caller sends it).
    pub fn due(&mut self, now: f64) -> bool {
        if self.sent >= self.max || now < self.next {
            return false;
        }
        self.sent += 1;
        self.next = now + self.interval;
        true
    }

    /// Every request sent and the last one's wait over at `now`: no answer is coming.
    pub fn exhausted(&self, now: f64) -> bool {
        self.sent >= self.max && now >= self.next
    }
}

/// How a parameter read ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamRead {
    /// PX4 answered with this value.
    Arrived(f64),
    /// The requests ran out unanswered.
    GaveUp,
}

/// One PX4 parameter read by name (`PARAM_REQUEST_READ`, index -1) at the [`Retried`] pace
/// while the autopilot is heard, until it arrives or the requests run out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamRequest {
    name: &'static str,
    retry: Retried,
    settled: bool,
}

impl ParamRequest {
    /// A read of `name` (settled from the start when not `wanted`), at most `max` requests
    /// `interval` s apart.
    pub fn new(name: &'static str, wanted: bool, max: u32, interval: f64) -> ParamRequest {
        ParamRequest { name, retry: Retried::new(max, interval), settled: !wanted }
    }

    /// It arrived, ran out, or was never wanted.
    pub fn settled(&self) -> bool {
        self.settled
    }

    /// One tick at `now`: `value` is what the inbox holds of it (`None` yet), `heard` whether
    /// the autopilot is; asks again when due. The outcome on the tick it settles.
    pub fn poll(
        &mut self,
        now: f64,
        value: Option<f64>,
        heard: bool,
        link: &Link,
        target: (u8, u8),
    ) -> Option<ParamRead> {
        if self.settled {
            return None;
        }
        if let Some(v) = value {
            self.settled = true;
            return Some(ParamRead::Arrived(v));
        }
        if self.retry.exhausted(now) {
            self.settled = true;
            return Some(ParamRead::GaveUp);
        }
        if heard && self.retry.due(now) {
            send(
                link,
                &MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: target.0,
                    target_component: target.1,
                    param_id: self.name.into(),
                }),
            );
        }
        None
    }
}

/// The telemetry `fly` asks PX4 for, and at which rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamWants {
    /// Where the state comes from (which of ODOMETRY and the pair to ask for).
    pub state_source: StateSource,
    /// Hz, the state's messages.
    pub state_rate_hz: f64,
    /// Where the pitot's reading comes from.
    pub pitot: PitotWanted,
    /// Hz, the pitot's message.
    pub pitot_rate_hz: f64,
}

/// The telemetry rates (`MAV_CMD_SET_MESSAGE_INTERVAL`): every message once, then again each
/// retry until it arrives (the ack does not say which message it answers), at most
/// `max_requests` rounds; HIGHRES_IMU's rate once more when `auto` chooses it late.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamRequests {
    wants: StreamWants,
    rounds: Retried,
    /// HIGHRES_IMU's rate was asked for after `auto` chose it.
    highres_requested: bool,
}

impl StreamRequests {
    /// The requests for `wants`, at most `max` rounds `interval` s apart.
    pub fn new(wants: StreamWants, max: u32, interval: f64) -> StreamRequests {
        StreamRequests { wants, rounds: Retried::new(max, interval), highres_requested: false }
    }

    /// One tick at `now`: a round when due (what `arrivals` has not seen yet), the pitot's
    /// message as the inbox chose it (`pitot_wire`).
    pub fn send(
        &mut self,
        now: f64,
        link: &Link,
        target: (u8, u8),
        arrivals: &Arrivals,
        pitot_wire: Option<PitotWire>,
    ) {
        let w = self.wants;
        let pitot_us = (1e6 / w.pitot_rate_hz) as f32;
        if self.rounds.due(now) {
            let state_us = (1e6 / w.state_rate_hz) as f32;
            let src = w.state_source;
            // The first round sets every rate; later rounds repeat what has not arrived yet.
            let first = self.rounds.sent() == 1;
            let missing = |arrived: u64| first || arrived == 0;
            let mut wanted = [(0u32, 0f32, true); 5];
            wanted[0] = (MSG_ODOMETRY, state_us, src != StateSource::LocalPosition && missing(arrivals.odometry));
            let pair = src != StateSource::Odometry;
            wanted[1] = (MSG_LOCAL_POSITION_NED, state_us, pair && missing(arrivals.local_position));
            wanted[2] = (MSG_ATTITUDE_QUATERNION, state_us, pair && missing(arrivals.attitude));
            // `auto` asks for SCALED_PRESSURE until HIGHRES_IMU is chosen, then for HIGHRES_IMU
            // at the pitot's rate (PX4 streams it on its onboard link at 50 Hz unasked).
            let scaled = w.pitot == PitotWanted::Only(PitotWire::ScaledPressure)
                || (w.pitot == PitotWanted::Auto && pitot_wire != Some(PitotWire::HighresImu));
            let highres =
                w.pitot == PitotWanted::Only(PitotWire::HighresImu) || pitot_wire == Some(PitotWire::HighresImu);
            wanted[3] = (MSG_SCALED_PRESSURE, pitot_us, scaled && missing(arrivals.scaled_pressure));
            wanted[4] = (MSG_HIGHRES_IMU, pitot_us, highres && missing(arrivals.highres_imu));
            for (id, interval, needed) in wanted {
                if needed {
                    let p = [id as f32, interval, 0.0, 0.0, 0.0, 0.0, 1.0];
                    send(link, &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, target, p));
                }
            }
        }
        // `auto` chose HIGHRES_IMU after the request rounds began: its rate once, now.
        if pitot_wire == Some(PitotWire::HighresImu) && !self.highres_requested {
            self.highres_requested = true;
            let p = [MSG_HIGHRES_IMU as f32, pitot_us, 0.0, 0.0, 0.0, 0.0, 1.0];
            send(link, &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, target, p));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_retried_request_is_due_at_once_then_each_interval_and_exhausted_after_the_last_wait() {
        let mut r = Retried::new(2, 1.0);
        assert!(!r.exhausted(0.0));
        assert!(r.due(0.0), "the first at once");
        assert!(!r.due(0.5), "not before the interval");
        assert!(r.due(1.0));
        assert!(!r.due(5.0), "at most max");
        assert!(!r.exhausted(1.5), "the last one's wait is not over");
        assert!(r.exhausted(2.0));
        assert_eq!(r.sent(), 2);
    }

    #[test]
    fn message_ids_are_the_dialects() {
        assert_eq!((MSG_ODOMETRY, MSG_LOCAL_POSITION_NED, MSG_ATTITUDE_QUATERNION), (331, 32, 31));
        assert_eq!((MSG_SCALED_PRESSURE, MSG_HIGHRES_IMU), (29, 105));
    }
}
