//! What PX4 says about the vehicle beyond its mode, and the rule for taking it over.
//!
//! As PX4 v1.12 streams them on its onboard link (`mavlink_main.cpp`, `MAVLINK_MODE_ONBOARD`):
//!
//! - `EXTENDED_SYS_STATE` (5 Hz): `landed_state` from PX4's land detector: `ON_GROUND` while it
//!   says landed, else `IN_AIR`, `TAKEOFF` or `LANDING` while an auto mode flies a takeoff or a
//!   landing setpoint;
//! - `ESTIMATOR_STATUS` (1 Hz): EKF2's `solution_status_flags` (`Ekf::get_ekf_soln_status`):
//!   attitude, horizontal and vertical velocity, relative horizontal and absolute vertical
//!   position while EKF2 fuses a source for them (GPS, vision, flow; baro, vision, GPS,
//!   range height) and no fault; `CONST_POS_MODE` once it has no horizontal aiding left;
//! - `ATTITUDE_TARGET` (10 Hz): `thrust` = |thrust_body| of PX4's attitude setpoint: in Hold,
//!   the normalized thrust PX4 hovers with ([`super::hover`]);
//! - no `CURRENT_MODE` (that message came after v1.12): the mode is the HEARTBEAT's, and the
//!   matched `COMMAND_ACK` of our DO_SET_MODE ([`super::offboard`]).
//!
//! [`Px4State::takeover`] is the rule `fly` requests OFFBOARD by: PX4 says the vehicle is in
//! the air (not on the ground, not taking off or landing), in one of `offboard.takeover`'s modes
//! (never a failsafe mode such as RTL or Land), with an estimate EKF2 vouches for.

use super::Px4Mode;
use ::mavlink::dialects::common::MavLandedState;

/// s: a landed state or estimator status older than this is not known any more (PX4 sends
/// them at 5 and 1 Hz).
pub const STALE_S: f64 = 3.0;

/// `ESTIMATOR_STATUS` flags (`ESTIMATOR_STATUS_FLAGS`) an estimate must have to be flown on:
/// attitude, horizontal and vertical velocity, relative horizontal and absolute vertical
/// position.
pub const ESTIMATOR_REQUIRED: u16 = 1 | 2 | 4 | 8 | 32;
/// Flags that make it unusable: `CONST_POS_MODE` (no horizontal aiding: EKF2 holds a constant
/// position), `ACCEL_ERROR`.
pub const ESTIMATOR_BAD: u16 = 128 | 2048;

/// Whether EKF2's flags vouch for the estimate.
pub fn estimator_ok(flags: u16) -> bool {
    flags & ESTIMATOR_REQUIRED == ESTIMATOR_REQUIRED && flags & ESTIMATOR_BAD == 0
}

/// PX4's land detector as `EXTENDED_SYS_STATE` says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Landed {
    /// Not said.
    Undefined,
    /// On the ground (PX4's land detector says landed).
    OnGround,
    /// In the air.
    InAir,
    /// Taking off (an auto mode flies a takeoff setpoint).
    Takeoff,
    /// Landing (an auto mode flies a landing setpoint).
    Landing,
}

impl Landed {
    /// From `EXTENDED_SYS_STATE.landed_state`.
    pub fn from_mavlink(s: MavLandedState) -> Landed {
        match s {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND => Landed::OnGround,
            MavLandedState::MAV_LANDED_STATE_IN_AIR => Landed::InAir,
            MavLandedState::MAV_LANDED_STATE_TAKEOFF => Landed::Takeoff,
            MavLandedState::MAV_LANDED_STATE_LANDING => Landed::Landing,
            _ => Landed::Undefined,
        }
    }

    /// Words for the event line.
    pub fn name(self) -> &'static str {
        match self {
            Landed::Undefined => "undefined",
            Landed::OnGround => "on the ground",
            Landed::InAir => "in the air",
            Landed::Takeoff => "taking off",
            Landed::Landing => "landing",
        }
    }
}

/// A mode `offboard.takeover` may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TakeoverMode {
    /// AUTO.LOITER.
    Hold,
    /// POSCTL.
    Position,
    /// ALTCTL.
    Altitude,
    /// STABILIZED.
    Stabilized,
    /// MANUAL.
    Manual,
    /// ACRO.
    Acro,
    /// AUTO.MISSION.
    Mission,
    /// AUTO.RTL: a failsafe mode, refused in a config.
    Rtl,
    /// AUTO.LAND: a failsafe mode, refused in a config.
    Land,
}

const ALL: [TakeoverMode; 9] = [
    TakeoverMode::Hold,
    TakeoverMode::Position,
    TakeoverMode::Altitude,
    TakeoverMode::Stabilized,
    TakeoverMode::Manual,
    TakeoverMode::Acro,
    TakeoverMode::Mission,
    TakeoverMode::Rtl,
    TakeoverMode::Land,
];

impl TakeoverMode {
    /// PX4's failsafe modes: PX4 lets a user take over from them, `fly` never does.
    pub fn is_failsafe(self) -> bool {
        matches!(self, TakeoverMode::Rtl | TakeoverMode::Land)
    }

    /// Its name in the config file.
    pub fn name(self) -> &'static str {
        match self {
            TakeoverMode::Hold => "hold",
            TakeoverMode::Position => "position",
            TakeoverMode::Altitude => "altitude",
            TakeoverMode::Stabilized => "stabilized",
            TakeoverMode::Manual => "manual",
            TakeoverMode::Acro => "acro",
            TakeoverMode::Mission => "mission",
            TakeoverMode::Rtl => "rtl",
            TakeoverMode::Land => "land",
        }
    }

    /// Whether PX4's `mode` is this one.
    pub fn matches(self, mode: Px4Mode) -> bool {
        let (main, sub) = (mode.main, mode.sub);
        match self {
            TakeoverMode::Hold => mode == Px4Mode::HOLD,
            TakeoverMode::Position => main == 3,
            TakeoverMode::Altitude => main == 2,
            TakeoverMode::Stabilized => main == 7,
            TakeoverMode::Manual => main == 1,
            TakeoverMode::Acro => main == 5,
            TakeoverMode::Mission => (main, sub) == (4, 4),
            TakeoverMode::Rtl => (main, sub) == (4, 5),
            TakeoverMode::Land => (main, sub) == (4, 6),
        }
    }
}

/// The set of modes `offboard.takeover` names (default Hold and Position), as a bit set so the
/// config stays `Copy`. In the file: a list of names, `["hold", "position"]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TakeoverModes(u16);

impl Default for TakeoverModes {
    fn default() -> Self {
        TakeoverModes::of(&[TakeoverMode::Hold, TakeoverMode::Position])
    }
}

impl TakeoverModes {
    /// The set of `modes`.
    pub fn of(modes: &[TakeoverMode]) -> TakeoverModes {
        TakeoverModes(modes.iter().fold(0, |b, m| b | (1 << *m as u16)))
    }

    /// Whether the set names `m`.
    pub fn contains(self, m: TakeoverMode) -> bool {
        self.0 & (1 << m as u16) != 0
    }

    /// The modes named, in a fixed order.
    pub fn iter(self) -> impl Iterator<Item = TakeoverMode> {
        ALL.into_iter().filter(move |m| self.contains(*m))
    }

    /// Whether `fly` may take the vehicle over from PX4's `mode` (never from a failsafe mode,
    /// whatever the set says).
    pub fn allows(self, mode: Px4Mode) -> bool {
        self.iter().any(|m| !m.is_failsafe() && m.matches(mode))
    }

    /// The set as the file writes it, e.g. `["hold", "position"]`.
    pub fn to_toml(self) -> String {
        let names: Vec<String> = self.iter().map(|m| format!("{:?}", m.name())).collect();
        format!("[{}]", names.join(", "))
    }
}

impl<'de> serde::Deserialize<'de> for TakeoverModes {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v: Vec<TakeoverMode> = serde::Deserialize::deserialize(d)?;
        Ok(TakeoverModes::of(&v))
    }
}

impl serde::Serialize for TakeoverModes {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let v: Vec<TakeoverMode> = self.iter().collect();
        v.serialize(s)
    }
}

/// Why `fly` does not request OFFBOARD now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Blocked {
    /// No `EXTENDED_SYS_STATE` from PX4 within [`STALE_S`]: it has not said the vehicle flies.
    NoLandedState,
    /// PX4 says the vehicle is not in the air.
    NotInAir(Landed),
    /// PX4's mode is not one of `offboard.takeover` (or a failsafe mode).
    Mode(Px4Mode),
    /// EKF2's flags do not vouch for the estimate.
    Estimate(u16),
    /// PX4's hover thrust is being measured (Hold, `ATTITUDE_TARGET`).
    MeasuringHover,
}

impl Blocked {
    /// Why, for the event line.
    pub fn describe(self) -> String {
        match self {
            Blocked::NoLandedState => {
                "PX4 has not said the vehicle is in the air (no EXTENDED_SYS_STATE): not taking it".into()
            }
            Blocked::NotInAir(l) => format!("PX4 says the vehicle is {}: not taking it until it flies", l.name()),
            Blocked::Mode(m) => format!(
                "PX4 flies {}, not a mode of offboard.takeover (failsafe modes never): not taking the vehicle",
                m.name()
            ),
            Blocked::Estimate(f) => {
                format!("EKF2's flags 0x{f:03x} do not vouch for the position estimate: not taking the vehicle")
            }
            Blocked::MeasuringHover => {
                "measuring PX4's hover thrust in its hold (ATTITUDE_TARGET) before the switch".into()
            }
        }
    }
}

/// The receive side's record of what PX4 says (in the inbox).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Px4State {
    /// The last landed state and when it arrived.
    pub landed: Option<(Landed, f64)>,
    /// The last `ESTIMATOR_STATUS.flags` and when they arrived.
    pub estimator: Option<(u16, f64)>,
    /// The last `ATTITUDE_TARGET.thrust` and when it arrived.
    pub attitude_target: Option<(f64, f64)>,
}

impl Px4State {
    /// The landed state at `now`, if fresh.
    pub fn landed_at(&self, now: f64) -> Option<Landed> {
        self.landed.filter(|(_, t)| now - t <= STALE_S).map(|(l, _)| l)
    }

    /// EKF2's flags at `now` when they do not vouch for the estimate (fresh ones only: an
    /// autopilot that sends no `ESTIMATOR_STATUS` is judged by the covariance alone).
    pub fn estimate_bad(&self, now: f64) -> Option<u16> {
        self.estimator.filter(|(f, t)| now - t <= STALE_S && !estimator_ok(*f)).map(|(f, _)| f)
    }

    /// Whether PX4 flies the vehicle itself in the air now: armed, in the air, not OFFBOARD.
    pub fn flying_itself(&self, now: f64, mode: Px4Mode, armed: bool) -> bool {
        armed && !mode.is_offboard() && self.landed_at(now) == Some(Landed::InAir)
    }

    /// The takeover rule at `now` for PX4's `mode`: `None` when `fly` may request OFFBOARD.
    /// `on_ground_ok`: `offboard.arm` (fly arms the vehicle itself, on the ground by definition).
    pub fn takeover(&self, now: f64, mode: Px4Mode, modes: TakeoverModes, on_ground_ok: bool) -> Option<Blocked> {
        if !on_ground_ok {
            match self.landed_at(now) {
                None => return Some(Blocked::NoLandedState),
                Some(Landed::InAir) => {}
                Some(l) => return Some(Blocked::NotInAir(l)),
            }
        }
        if !modes.allows(mode) {
            return Some(Blocked::Mode(mode));
        }
        self.estimate_bad(now).map(Blocked::Estimate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_takeover_needs_the_air_a_listed_mode_and_a_vouched_estimate() {
        let modes = TakeoverModes::default();
        let mut s = Px4State::default();
        assert_eq!(s.takeover(0.0, Px4Mode::HOLD, modes, false), Some(Blocked::NoLandedState));
        s.landed = Some((Landed::OnGround, 0.0));
        assert_eq!(s.takeover(0.5, Px4Mode::HOLD, modes, false), Some(Blocked::NotInAir(Landed::OnGround)));
        assert_eq!(s.takeover(0.5, Px4Mode::HOLD, modes, true), None, "offboard.arm: on the ground by definition");
        s.landed = Some((Landed::Takeoff, 1.0));
        assert_eq!(s.takeover(1.0, Px4Mode::HOLD, modes, false), Some(Blocked::NotInAir(Landed::Takeoff)));
        s.landed = Some((Landed::InAir, 2.0));
        assert_eq!(s.takeover(2.0, Px4Mode::HOLD, modes, false), None);
        assert_eq!(s.takeover(2.0, Px4Mode::POSITION, modes, false), None);
        assert_eq!(s.takeover(2.0 + STALE_S + 0.1, Px4Mode::HOLD, modes, false), Some(Blocked::NoLandedState));
        // Never from a failsafe mode, not even when a set names it.
        let rtl = Px4Mode { main: 4, sub: 5 };
        assert_eq!(s.takeover(2.0, rtl, modes, false), Some(Blocked::Mode(rtl)));
        let named = TakeoverModes::of(&[TakeoverMode::Rtl, TakeoverMode::Land]);
        assert_eq!(s.takeover(2.0, rtl, named, false), Some(Blocked::Mode(rtl)));
        assert_eq!(s.takeover(2.0, Px4Mode::LAND, named, false), Some(Blocked::Mode(Px4Mode::LAND)));
        // EKF2 in constant-position mode (its GPS or vision lost).
        s.estimator = Some((ESTIMATOR_REQUIRED | 128, 2.0));
        assert_eq!(s.takeover(2.0, Px4Mode::HOLD, modes, false), Some(Blocked::Estimate(ESTIMATOR_REQUIRED | 128)));
        s.estimator = Some((ESTIMATOR_REQUIRED | 16 | 256 | 512, 2.0));
        assert_eq!(s.takeover(2.0, Px4Mode::HOLD, modes, false), None);
    }

    #[test]
    fn estimator_flags_as_ekf2_sets_them() {
        // A healthy GPS hover: attitude, velocities, positions (relative, absolute, predicted).
        assert!(estimator_ok(1 | 2 | 4 | 8 | 16 | 32 | 256 | 512));
        // No horizontal aiding: no velocity_horiz, const_pos_mode set.
        assert!(!estimator_ok(1 | 4 | 32 | 128));
        assert!(!estimator_ok(ESTIMATOR_REQUIRED | 2048), "accel error");
        assert!(!estimator_ok(ESTIMATOR_REQUIRED & !8), "no relative horizontal position");
    }

    #[test]
    fn the_mode_set_reads_and_writes_the_names() {
        let m = TakeoverModes::default();
        assert_eq!(m.to_toml(), "[\"hold\", \"position\"]");
        assert!(m.allows(Px4Mode::HOLD) && m.allows(Px4Mode::POSITION) && !m.allows(Px4Mode::OFFBOARD));
        assert!(!m.allows(Px4Mode { main: 2, sub: 0 }));
        assert!(TakeoverModes::of(&[TakeoverMode::Altitude]).allows(Px4Mode { main: 2, sub: 0 }));
    }
}
