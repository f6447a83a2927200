//! PX4's side: what PX4 says and what it is asked, as `fly` reads and writes it; no clock of
//! its own (times are the caller's), no flight policy.
//!
//! # What this tree owns
//!
//! - this module: PX4's custom modes and the `DO_SET_MODE` parameters (below);
//! - [`inbox`]: what the receive thread leaves for the loop (telemetry, the pitot queue, the
//!   mode, acks, parameters, sequence numbers);
//! - [`estimate`]: the state from `ODOMETRY` or `LOCAL_POSITION_NED` + `ATTITUDE_QUATERNION`
//!   ([`estimate::Px4Estimate`], from [`estimate::StateStreams`]);
//! - [`clock`]: the autopilot-to-our-clock map (receive stamps, sliding minimum, restarts);
//! - [`round_trip`]: the link's `TIMESYNC` round trip;
//! - [`offboard`]: PX4's offboard sequence as a pure state machine;
//! - [`setpoint`]: the thrust model and `SET_ATTITUDE_TARGET`;
//! - [`requests`]: what is asked of PX4 (heartbeat, mode and arm, telemetry rates, parameter
//!   reads, `TIMESYNC`) and the one retry rule they follow.
//! - [`preflight`]: the pre-flight check of PX4's parameters (what is read, what each value
//!   means for a body-rate OFFBOARD flight, the onboard link's byte budget);
//! - [`pitot_zero`]: the pitot's zero offset (configured, PX4's `SENS_DPRES_OFF`, the tare) and
//!   whether the preview may fly on it;
//! - [`state`]: what PX4 says of the vehicle beyond its mode (landed state, EKF2's flags) and
//!   the takeover rule; [`hover`]: PX4's hover thrust, measured from its `ATTITUDE_TARGET` while
//!   it holds.
//!
//! PX4's side of the protocol: custom modes, the packed `HEARTBEAT.custom_mode` word, and the
//! command parameters PX4 reads (PX4's `px4_custom_mode.h` and `commander`).
//!
//! PX4's `px4_custom_mode` union is `{uint16 reserved; uint8 main_mode; uint8 sub_mode}`, so in
//! `HEARTBEAT.custom_mode` the main mode sits in bits 16..24 and the sub mode in bits 24..32
//! (OFFBOARD = `6 << 16` = 393216). `MAV_CMD_DO_SET_MODE` is read differently: PX4's commander
//! takes `param1` as the base mode flags (acting only with `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`),
//! `param2` as the *main mode number* and `param3` as the sub mode, each cast to `uint8`. Sending
//! the packed word in `param2` truncates to main mode 0 ("Unsupported main mode"), a common bug;
//! [`set_mode_params`] is the one place that builds these parameters.

pub mod clock;
pub mod estimate;
pub mod hover;
pub mod inbox;
pub mod offboard;
pub mod pitot_zero;
pub mod preflight;
pub mod requests;
pub mod round_trip;
pub mod setpoint;
pub mod state;

/// `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`.
pub const MODE_FLAG_CUSTOM_MODE_ENABLED: u8 = 1;
/// `MAV_MODE_FLAG_SAFETY_ARMED`.
pub const MODE_FLAG_SAFETY_ARMED: u8 = 128;
/// `ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE`: body rates + thrust, the quaternion ignored.
pub const TYPE_MASK_RATES_THRUST: u8 = 128;
/// `MAV_CMD_COMPONENT_ARM_DISARM` param2 that overrides the checks (not used by `fly`).
pub const FORCE_ARM_MAGIC: f32 = 21196.0;

/// PX4 main modes (`px4_custom_mode.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MainMode {
    /// Manual.
    Manual = 1,
    /// Altitude.
    Altitude = 2,
    /// Position.
    Position = 3,
    /// Auto (its sub mode: Hold, Takeoff, Mission, RTL, Land, ...).
    Auto = 4,
    /// Acro.
    Acro = 5,
    /// Offboard.
    Offboard = 6,
    /// Stabilized.
    Stabilized = 7,
    /// Rattitude.
    Rattitude = 8,
}

/// PX4 auto sub modes (main mode AUTO).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AutoSubMode {
    /// Ready.
    Ready = 1,
    /// Takeoff.
    Takeoff = 2,
    /// "Hold".
    Loiter = 3,
    /// Mission.
    Mission = 4,
    /// Return to launch.
    Rtl = 5,
    /// Land.
    Land = 6,
}

/// A PX4 flight mode: main mode number and sub mode number as PX4 packs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Px4Mode {
    /// The main mode ([`MainMode`] as a number).
    pub main: u8,
    /// The sub mode (Auto's: [`AutoSubMode`] as a number; 0 otherwise).
    pub sub: u8,
}

impl Px4Mode {
    /// Offboard.
    pub const OFFBOARD: Px4Mode = Px4Mode { main: MainMode::Offboard as u8, sub: 0 };
    /// Position.
    pub const POSITION: Px4Mode = Px4Mode { main: MainMode::Position as u8, sub: 0 };
    /// Hold (Auto, Loiter).
    pub const HOLD: Px4Mode = Px4Mode { main: MainMode::Auto as u8, sub: AutoSubMode::Loiter as u8 };
    /// Land (Auto, Land).
    pub const LAND: Px4Mode = Px4Mode { main: MainMode::Auto as u8, sub: AutoSubMode::Land as u8 };

    /// Decodes `HEARTBEAT.custom_mode`.
    pub fn from_custom_mode(custom_mode: u32) -> Px4Mode {
        Px4Mode { main: ((custom_mode >> 16) & 0xff) as u8, sub: ((custom_mode >> 24) & 0xff) as u8 }
    }

    /// The packed `HEARTBEAT.custom_mode` word.
    pub fn custom_mode(self) -> u32 {
        (u32::from(self.main) << 16) | (u32::from(self.sub) << 24)
    }

    /// Offboard, whatever the sub mode.
    pub fn is_offboard(self) -> bool {
        self.main == MainMode::Offboard as u8
    }

    /// A short name for logs and the status line.
    pub fn name(self) -> &'static str {
        match (self.main, self.sub) {
            (1, _) => "MANUAL",
            (2, _) => "ALTCTL",
            (3, _) => "POSCTL",
            (4, 1) => "AUTO.READY",
            (4, 2) => "AUTO.TAKEOFF",
            (4, 3) => "AUTO.LOITER",
            (4, 4) => "AUTO.MISSION",
            (4, 5) => "AUTO.RTL",
            (4, 6) => "AUTO.LAND",
            (4, _) => "AUTO",
            (5, _) => "ACRO",
            (6, _) => "OFFBOARD",
            (7, _) => "STABILIZED",
            (8, _) => "RATTITUDE",
            _ => "UNKNOWN",
        }
    }

    /// Decodes `MAV_CMD_DO_SET_MODE` parameters the way PX4's commander does (the inverse of
    /// [`set_mode_params`]); `None` without the custom-mode flag.
    pub fn from_set_mode_params(param1: f32, param2: f32, param3: f32) -> Option<Px4Mode> {
        let base = param1 as u8;
        (base & MODE_FLAG_CUSTOM_MODE_ENABLED != 0).then_some(Px4Mode { main: param2 as u8, sub: param3 as u8 })
    }
}

/// `MAV_CMD_DO_SET_MODE` `(param1, param2, param3)` for `mode`: the custom-mode flag, the main
/// mode number, the sub mode number.
pub fn set_mode_params(mode: Px4Mode) -> (f32, f32, f32) {
    (f32::from(MODE_FLAG_CUSTOM_MODE_ENABLED), f32::from(mode.main), f32::from(mode.sub))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offboard_packs_as_px4_and_set_mode_sends_the_main_mode_number() {
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 393216);
        assert_eq!(Px4Mode::from_custom_mode(393216), Px4Mode::OFFBOARD);
        assert_eq!(Px4Mode::from_custom_mode(Px4Mode::HOLD.custom_mode()), Px4Mode::HOLD);
        assert_eq!(Px4Mode::HOLD.custom_mode(), (4 << 16) | (3 << 24));
        assert_eq!(set_mode_params(Px4Mode::OFFBOARD), (1.0, 6.0, 0.0));
        // PX4 casts param2 to uint8: the packed word would become main mode 0.
        assert_eq!(Px4Mode::from_set_mode_params(1.0, 6.0, 0.0), Some(Px4Mode::OFFBOARD));
        assert_eq!(Px4Mode::from_set_mode_params(0.0, 6.0, 0.0), None);
        assert_eq!(Px4Mode::from_custom_mode(393216).name(), "OFFBOARD");
    }
}
