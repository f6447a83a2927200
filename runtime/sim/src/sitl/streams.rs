//! Telemetry streams at the intervals an offboard controller asks for with
//! `MAV_CMD_SET_MESSAGE_INTERVAL` (param1 message id, param2 interval in us: -1 off, 0 default).
//!
//! Defaults (what this vehicle sends before anyone asks, a PX4-onboard-like set):
//! LOCAL_POSITION_NED 30 Hz, ATTITUDE_QUATERNION 50 Hz, SCALED_PRESSURE 10 Hz, ODOMETRY off.

use super::commander::CommandResult;

pub const LOCAL_POSITION_NED: u32 = 32;
pub const ATTITUDE_QUATERNION: u32 = 31;
pub const SCALED_PRESSURE: u32 = 29;
pub const ODOMETRY: u32 = 331;

/// One stream: its id, default and current interval (s; `None` off) and next due time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stream {
    id: u32,
    default: Option<f64>,
    interval: Option<f64>,
    next: f64,
}

/// The streams.
#[derive(Debug, Clone, PartialEq)]
pub struct Streams {
    streams: [Stream; 4],
}

impl Streams {
    pub fn px4_onboard_defaults() -> Streams {
        let s = |id, default: Option<f64>| Stream { id, default, interval: default, next: 0.0 };
        Streams {
            streams: [
                s(LOCAL_POSITION_NED, Some(1.0 / 30.0)),
                s(ATTITUDE_QUATERNION, Some(1.0 / 50.0)),
                s(SCALED_PRESSURE, Some(0.1)),
                s(ODOMETRY, None),
            ],
        }
    }

    /// `MAV_CMD_SET_MESSAGE_INTERVAL`.
    pub fn set_interval(&mut self, id: f32, interval_us: f32) -> CommandResult {
        let Some(s) = self.streams.iter_mut().find(|s| s.id as f32 == id) else {
            return CommandResult::Unsupported;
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

    /// Whether any state stream is due at `t`.
    pub fn due_state(&self, t: f64) -> bool {
        self.streams.iter().any(|s| s.id != SCALED_PRESSURE && s.interval.is_some() && t >= s.next)
    }

    /// Whether stream `id` is due at `t`; if so it is scheduled for its next interval.
    pub fn take(&mut self, id: u32, t: f64) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else { return false };
        match s.interval {
            Some(iv) if t >= s.next => {
                // Keep the phase; after a stall, restart from now instead of bursting.
                s.next = if t - s.next > iv { t + iv } else { s.next + iv };
                true
            }
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_are_set_disabled_and_reset_to_default() {
        let mut s = Streams::px4_onboard_defaults();
        assert!(!s.take(ODOMETRY, 0.0));
        assert_eq!(s.set_interval(331.0, 20000.0), CommandResult::Accepted);
        let n = (0..1000).filter(|k| s.take(ODOMETRY, *k as f64 * 0.001)).count();
        assert_eq!(n, 50);
        assert_eq!(s.set_interval(331.0, -1.0), CommandResult::Accepted);
        assert!(!s.take(ODOMETRY, 5.0));
        assert_eq!(s.set_interval(999.0, 1000.0), CommandResult::Unsupported);
        assert_eq!(s.set_interval(32.0, 0.0), CommandResult::Accepted);
        assert!(s.take(LOCAL_POSITION_NED, 0.0));
    }
}
