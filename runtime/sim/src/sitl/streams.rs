//! The messages PX4 streams on its onboard link (`mavlink start -m onboard`, the SITL API port
//! 14540), at the default rates of `mavlink_main.cpp`'s `MAVLINK_MODE_ONBOARD` table, each
//! settable with `MAV_CMD_SET_MESSAGE_INTERVAL` (param1 message id, param2 interval in us: -1
//! off, 0 default) and sent once on `MAV_CMD_REQUEST_MESSAGE` (param1 message id).
//!
//! ```text
//! HEARTBEAT 1 Hz             SYS_STATUS 5 Hz          EXTENDED_SYS_STATE 5 Hz
//! ATTITUDE 100 Hz            ATTITUDE_QUATERNION 50   LOCAL_POSITION_NED 30    ODOMETRY off until asked
//! GLOBAL_POSITION_INT 50     GPS_RAW_INT 10 (the GPS rate)                     ALTITUDE 10
//! HOME_POSITION 0.5          BATTERY_STATUS 0.5       HIGHRES_IMU 50 (diff_pressure in Pa, as PX4 v1.12)
//! ATTITUDE_TARGET 10 (thrust: |thrust_body| of the setpoint flown)   ESTIMATOR_STATUS 1 (EKF2's solution flags)
//! SCALED_PRESSURE, AUTOPILOT_VERSION: off until asked (not in PX4's onboard set)
//! ```
//!
//! As PX4 SITL v1.12 streams them to a companion that asked for nothing (measured side by side
//! with this vehicle in `runtime/cli/tests/px4_sitl.rs`): v1.12 sends no ODOMETRY until asked
//! (later PX4 streams it at 30 Hz; v1.12 is the one tested here, and a client that never asks
//! for its state fails on it). Not sent here (no client of ours reads them): TIMESYNC 10 Hz
//! (PX4 starts the exchange; we answer one), ACTUATOR_CONTROL_TARGET,
//! POSITION_TARGET_GLOBAL_INT and POSITION_TARGET_LOCAL_NED, SERVO_OUTPUT_RAW, VFR_HUD 10 Hz,
//! LINK_NODE_STATUS, PING, SYSTEM_TIME 1 Hz, VIBRATION 0.5 Hz.
//!
//! ```text
//! ```
//!
//! A message id the sitl does not send: SET_MESSAGE_INTERVAL is FAILED (PX4's
//! `set_message_interval` finds no stream of that name), REQUEST_MESSAGE is DENIED (PX4's
//! `handle_request_message_command`).

use super::commander::CommandResult;
use ::mavlink::MessageData;
use ::mavlink::dialects::common as c;

/// Message id of HEARTBEAT.
pub const HEARTBEAT: u32 = c::HEARTBEAT_DATA::ID;
/// Message id of SYS_STATUS.
pub const SYS_STATUS: u32 = c::SYS_STATUS_DATA::ID;
/// Message id of GPS_RAW_INT.
pub const GPS_RAW_INT: u32 = c::GPS_RAW_INT_DATA::ID;
/// Message id of SCALED_PRESSURE.
pub const SCALED_PRESSURE: u32 = c::SCALED_PRESSURE_DATA::ID;
/// Message id of ATTITUDE.
pub const ATTITUDE: u32 = c::ATTITUDE_DATA::ID;
/// Message id of HIGHRES_IMU.
pub const HIGHRES_IMU: u32 = c::HIGHRES_IMU_DATA::ID;
/// Message id of ATTITUDE_QUATERNION.
pub const ATTITUDE_QUATERNION: u32 = c::ATTITUDE_QUATERNION_DATA::ID;
/// Message id of LOCAL_POSITION_NED.
pub const LOCAL_POSITION_NED: u32 = c::LOCAL_POSITION_NED_DATA::ID;
/// Message id of GLOBAL_POSITION_INT.
pub const GLOBAL_POSITION_INT: u32 = c::GLOBAL_POSITION_INT_DATA::ID;
/// Message id of ALTITUDE.
pub const ALTITUDE: u32 = c::ALTITUDE_DATA::ID;
/// Message id of BATTERY_STATUS.
pub const BATTERY_STATUS: u32 = c::BATTERY_STATUS_DATA::ID;
/// Message id of AUTOPILOT_VERSION.
pub const AUTOPILOT_VERSION: u32 = c::AUTOPILOT_VERSION_DATA::ID;
/// Message id of HOME_POSITION.
pub const HOME_POSITION: u32 = c::HOME_POSITION_DATA::ID;
/// Message id of EXTENDED_SYS_STATE.
pub const EXTENDED_SYS_STATE: u32 = c::EXTENDED_SYS_STATE_DATA::ID;
/// Message id of ODOMETRY.
pub const ODOMETRY: u32 = c::ODOMETRY_DATA::ID;
/// Message id of ATTITUDE_TARGET.
pub const ATTITUDE_TARGET: u32 = c::ATTITUDE_TARGET_DATA::ID;
/// Message id of ESTIMATOR_STATUS.
pub const ESTIMATOR_STATUS: u32 = c::ESTIMATOR_STATUS_DATA::ID;

/// The default rates (Hz; 0 off).
pub const PX4_ONBOARD: [(u32, f64); 17] = [
    (ATTITUDE_TARGET, 10.0),
    (ESTIMATOR_STATUS, 1.0),
    (HEARTBEAT, 1.0),
    (SYS_STATUS, 5.0),
    (GPS_RAW_INT, 10.0),
    (SCALED_PRESSURE, 0.0),
    (ATTITUDE, 100.0),
    (ATTITUDE_QUATERNION, 50.0),
    (LOCAL_POSITION_NED, 30.0),
    (GLOBAL_POSITION_INT, 50.0),
    (ALTITUDE, 10.0),
    (BATTERY_STATUS, 0.5),
    (AUTOPILOT_VERSION, 0.0),
    (HOME_POSITION, 0.5),
    (EXTENDED_SYS_STATE, 5.0),
    (ODOMETRY, 0.0),
    (HIGHRES_IMU, 50.0),
];

/// One stream: its id, default and current interval (s; `None` off), next due time and
/// whether a one-off send was requested.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stream {
    id: u32,
    default: Option<f64>,
    interval: Option<f64>,
    next: f64,
    once: bool,
}

/// The streams.
#[derive(Debug, Clone, PartialEq)]
pub struct Streams {
    streams: Vec<Stream>,
}

impl Streams {
    /// Every stream at PX4's onboard default rate ([`PX4_ONBOARD`]), none requested once.
    pub fn px4_onboard_defaults() -> Streams {
        let streams = PX4_ONBOARD
            .iter()
            .map(|&(id, hz)| {
                let default = (hz > 0.0).then(|| 1.0 / hz);
                Stream { id, default, interval: default, next: 0.0, once: false }
            })
            .collect();
        Streams { streams }
    }

    fn find(&mut self, id: f32) -> Option<&mut Stream> {
        if !(id.is_finite() && id >= 0.0) {
            return None;
        }
        self.streams.iter_mut().find(|s| s.id == id.round() as u32)
    }

    /// `MAV_CMD_SET_MESSAGE_INTERVAL`.
    pub fn set_interval(&mut self, id: f32, interval_us: f32) -> CommandResult {
        let Some(s) = self.find(id) else {
            return CommandResult::Failed;
        };
        s.interval = if interval_us == -1.0 {
            None
        } else if interval_us == 0.0 {
            s.default
        } else if interval_us.is_finite() && interval_us > 0.0 {
            Some((f64::from(interval_us) * 1e-6).max(1e-3))
        } else {
            return CommandResult::Denied;
        };
        CommandResult::Accepted
    }

    /// `MAV_CMD_GET_MESSAGE_INTERVAL`: the interval in us (-1 off), `None` for an id not sent.
    pub fn interval_us(&mut self, id: f32) -> Option<i32> {
        self.find(id).map(|s| s.interval.map_or(-1, |iv| (iv * 1e6).round() as i32))
    }

    /// `MAV_CMD_REQUEST_MESSAGE`: sends `id` once at the next chance.
    pub fn request_once(&mut self, id: f32) -> CommandResult {
        match self.find(id) {
            Some(s) => {
                s.once = true;
                CommandResult::Accepted
            }
            None => CommandResult::Denied,
        }
    }

    /// Whether stream `id` is due at `t` (its interval, or a one-off request); if so it is
    /// scheduled for its next interval.
    pub fn take(&mut self, id: u32, t: f64) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else { return false };
        let once = std::mem::take(&mut s.once);
        match s.interval {
            Some(iv) if t >= s.next => {
                // Keep the phase; after a stall, restart from now instead of bursting.
                s.next = if t - s.next > iv { t + iv } else { s.next + iv };
                true
            }
            _ => once,
        }
    }

    /// Every stream due from `t` on (after a reboot at `t`).
    pub fn rebase(&mut self, t: f64) {
        for s in &mut self.streams {
            s.next = t;
        }
    }

    /// Whether any of `ids` is due at `t` (without taking it).
    pub fn any_due(&self, ids: &[u32], t: f64) -> bool {
        self.streams.iter().any(|s| ids.contains(&s.id) && (s.once || s.interval.is_some_and(|_| t >= s.next)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_are_set_disabled_reset_and_requested_once() {
        let mut s = Streams::px4_onboard_defaults();
        // PX4 v1.12's onboard defaults: ATTITUDE_QUATERNION at 50 Hz, ODOMETRY and SCALED_PRESSURE off.
        let n = (0..1000).filter(|k| s.take(ATTITUDE_QUATERNION, *k as f64 * 0.001)).count();
        assert_eq!(n, 50);
        assert!(!s.take(ODOMETRY, 0.0));
        assert!(!s.take(SCALED_PRESSURE, 0.0));
        assert_eq!(s.set_interval(331.0, 20000.0), CommandResult::Accepted);
        let n = (1000..2000).filter(|k| s.take(ODOMETRY, *k as f64 * 0.001)).count();
        assert_eq!(n, 50);
        assert_eq!(s.interval_us(331.0), Some(20000));
        assert_eq!(s.set_interval(331.0, -1.0), CommandResult::Accepted);
        assert!(!s.take(ODOMETRY, 5.0));
        assert_eq!(s.interval_us(331.0), Some(-1));
        assert_eq!(s.set_interval(999.0, 1000.0), CommandResult::Failed);
        assert_eq!(s.set_interval(32.0, -7.0), CommandResult::Denied);
        assert_eq!(s.set_interval(32.0, 0.0), CommandResult::Accepted);
        assert!(s.take(LOCAL_POSITION_NED, 0.0));
        // REQUEST_MESSAGE: once, even for a stream that is off.
        assert_eq!(s.request_once(148.0), CommandResult::Accepted);
        assert!(s.any_due(&[AUTOPILOT_VERSION], 0.0));
        assert!(s.take(AUTOPILOT_VERSION, 0.0));
        assert!(!s.take(AUTOPILOT_VERSION, 0.1));
        assert_eq!(s.request_once(12345.0), CommandResult::Denied);
        // HEARTBEAT: 1 Hz, nothing extra.
        let n = (0..10_000).filter(|k| s.take(HEARTBEAT, *k as f64 * 0.001)).count();
        assert_eq!(n, 10);
    }
}
