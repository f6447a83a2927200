//! PX4's commander on the points that matter to an offboard controller, as a pure state
//! machine over time (no I/O): flight mode, arming, the offboard proof-of-life rule and the
//! offboard-loss failsafe.
//!
//! - `DO_SET_MODE` is decoded as PX4 does (param1 custom-mode flag, param2 main mode number,
//!   param3 sub mode; see [`windmpc_runtime::mavlink::px4`]). OFFBOARD is accepted only while setpoints
//!   stream: the current stream started more than `offboard_min_stream` ago and the last
//!   setpoint is younger than `offboard_loss_timeout`; otherwise `TEMPORARILY_REJECTED`.
//!   POSCTL, AUTO.LOITER (hold) and AUTO.LAND are accepted; other modes are `UNSUPPORTED`.
//! - `COMPONENT_ARM_DISARM`: arm always; disarm when landed or forced (param2 = 21196).
//! - In OFFBOARD, no setpoint for `offboard_loss_timeout` (PX4 `COM_OF_LOSS_T`, 1 s since
//!   v1.14) triggers the failsafe: AUTO.LOITER (hold), as PX4 without RC.

use windmpc_runtime::mavlink::px4::{FORCE_ARM_MAGIC, Px4Mode};

/// `MAV_RESULT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    Accepted = 0,
    TemporarilyRejected = 1,
    Denied = 2,
    Unsupported = 3,
}

/// Why the mode changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeReason {
    Command,
    OffboardLoss,
    Landed,
}

/// A mode change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeChange {
    pub t: f64,
    pub from: Px4Mode,
    pub to: Px4Mode,
    pub reason: ModeReason,
}

/// The commander's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommanderConfig {
    /// s, PX4 `COM_OF_LOSS_T`.
    pub offboard_loss_timeout: f64,
    /// s, setpoints needed before OFFBOARD is accepted (PX4: "more than a second").
    pub offboard_min_stream: f64,
}

impl Default for CommanderConfig {
    fn default() -> Self {
        CommanderConfig { offboard_loss_timeout: 1.0, offboard_min_stream: 1.0 }
    }
}

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct Commander {
    cfg: CommanderConfig,
    mode: Px4Mode,
    armed: bool,
    stream_start: Option<f64>,
    last_setpoint: Option<f64>,
}

impl Commander {
    pub fn new(cfg: CommanderConfig, mode: Px4Mode, armed: bool) -> Commander {
        Commander { cfg, mode, armed, stream_start: None, last_setpoint: None }
    }

    pub fn mode(&self) -> Px4Mode {
        self.mode
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// A proof-of-life setpoint arrived at `t`.
    pub fn on_setpoint(&mut self, t: f64) {
        let fresh = self.last_setpoint.is_some_and(|l| t - l <= self.cfg.offboard_loss_timeout);
        if !fresh {
            self.stream_start = Some(t);
        }
        self.last_setpoint = Some(t);
    }

    /// Whether setpoints stream well enough for OFFBOARD at `t`.
    pub fn streaming(&self, t: f64) -> bool {
        match (self.stream_start, self.last_setpoint) {
            (Some(s), Some(l)) => t - s > self.cfg.offboard_min_stream && t - l <= self.cfg.offboard_loss_timeout,
            _ => false,
        }
    }

    fn switch(&mut self, t: f64, to: Px4Mode, reason: ModeReason) -> Option<ModeChange> {
        let from = self.mode;
        self.mode = to;
        (from != to).then_some(ModeChange { t, from, to, reason })
    }

    /// `MAV_CMD_DO_SET_MODE`.
    pub fn set_mode(&mut self, t: f64, p1: f32, p2: f32, p3: f32) -> (CommandResult, Option<ModeChange>) {
        let Some(mode) = Px4Mode::from_set_mode_params(p1, p2, p3) else {
            return (CommandResult::Denied, None);
        };
        let known = [Px4Mode::OFFBOARD, Px4Mode::POSITION, Px4Mode::HOLD, Px4Mode::LAND];
        let Some(mode) = known.into_iter().find(|m| m.main == mode.main && (m.main != 4 || m.sub == mode.sub)) else {
            return (CommandResult::Unsupported, None);
        };
        if mode.is_offboard() && !self.streaming(t) {
            return (CommandResult::TemporarilyRejected, None);
        }
        (CommandResult::Accepted, self.switch(t, mode, ModeReason::Command))
    }

    /// `MAV_CMD_COMPONENT_ARM_DISARM`.
    pub fn arm_disarm(&mut self, p1: f32, p2: f32, landed: bool) -> CommandResult {
        if p1 == 1.0 {
            self.armed = true;
            CommandResult::Accepted
        } else if p1 == 0.0 && (landed || p2 == FORCE_ARM_MAGIC) {
            self.armed = false;
            CommandResult::Accepted
        } else {
            CommandResult::Denied
        }
    }

    /// Landed after AUTO.LAND: disarm, back to position mode.
    pub fn landed(&mut self, t: f64) -> Option<ModeChange> {
        self.armed = false;
        self.switch(t, Px4Mode::POSITION, ModeReason::Landed)
    }

    /// The failsafe check at `t`.
    pub fn tick(&mut self, t: f64) -> Option<ModeChange> {
        let lost = self.last_setpoint.is_none_or(|l| t - l > self.cfg.offboard_loss_timeout);
        if self.mode.is_offboard() && lost {
            return self.switch(t, Px4Mode::HOLD, ModeReason::OffboardLoss);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offboard_needs_a_stream_and_is_lost_after_the_timeout() {
        let mut c = Commander::new(CommanderConfig::default(), Px4Mode::POSITION, true);
        assert_eq!(c.set_mode(0.0, 1.0, 6.0, 0.0).0, CommandResult::TemporarilyRejected);
        for k in 0..40 {
            c.on_setpoint(k as f64 * 0.033);
        }
        // The packed word in param2 is not main mode 6.
        assert_eq!(c.set_mode(1.3, 1.0, 393216.0, 0.0).0, CommandResult::Unsupported);
        let (r, change) = c.set_mode(1.3, 1.0, 6.0, 0.0);
        assert_eq!(r, CommandResult::Accepted);
        assert_eq!(change.unwrap().to, Px4Mode::OFFBOARD);
        assert!(c.tick(2.0).is_none());
        let lost = c.tick(2.4).unwrap();
        assert_eq!((lost.to, lost.reason), (Px4Mode::HOLD, ModeReason::OffboardLoss));
        // A new stream must last a second again before OFFBOARD.
        c.on_setpoint(10.0);
        assert_eq!(c.set_mode(10.5, 1.0, 6.0, 0.0).0, CommandResult::TemporarilyRejected);
    }

    #[test]
    fn arming_and_disarming_follow_px4() {
        let mut c = Commander::new(CommanderConfig::default(), Px4Mode::POSITION, false);
        assert_eq!(c.arm_disarm(1.0, 0.0, true), CommandResult::Accepted);
        assert!(c.armed());
        assert_eq!(c.arm_disarm(0.0, 0.0, false), CommandResult::Denied);
        assert_eq!(c.arm_disarm(0.0, FORCE_ARM_MAGIC, false), CommandResult::Accepted);
        assert_eq!(c.set_mode(0.0, 0.0, 3.0, 0.0).0, CommandResult::Denied);
        assert_eq!(c.set_mode(0.0, 1.0, 4.0, 3.0).1.unwrap().to, Px4Mode::HOLD);
    }
}
