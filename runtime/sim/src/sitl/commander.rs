//! PX4's commander on the points a client meets, as a pure state machine over time (no I/O):
//! flight modes and their requirements, arming, the offboard signal, the failsafes.
//!
//! Read from PX4's source (v1.14-v1.16, `src/modules/commander/`):
//!
//! - **Mode requirements** (`ModeUtil/mode_requirements.cpp`, multicopter): POSCTL local position
//!   and manual control (RC); ALTCTL local altitude and RC; AUTO.LOITER (Hold) global and local
//!   position; AUTO.TAKEOFF local position; AUTO.RTL global position and home; AUTO.LAND nothing
//!   the sitl can lose; OFFBOARD the offboard signal. Armed, a mode whose requirements fail is
//!   `TEMPORARILY_REJECTED` (`UserModeIntention::change`); disarmed, any mode can be selected.
//!   Modes the sitl does not fly (MANUAL, STABILIZED, ACRO, MISSION, ...) are `UNSUPPORTED`.
//! - **Offboard signal** (`HealthAndArmingChecks/checks/offboardCheck.cpp`): present while the
//!   last SET_ATTITUDE_TARGET or SET_POSITION_TARGET_LOCAL_NED is younger than `COM_OF_LOSS_T`;
//!   one setpoint is enough to enter OFFBOARD.
//! - **Arming** (`Commander::handle_command`, `arm`/`disarm`): refused (`TEMPORARILY_REJECTED`)
//!   in AUTO.LAND and AUTO.RTL (`mode_req_prevent_arming`) and when the current mode's
//!   requirements fail (OFFBOARD without the signal, POSCTL without RC); disarming refused in the
//!   air; param2 = 21196 forces either. Auto-disarm `COM_DISARM_LAND` s after landing,
//!   `COM_DISARM_PRFLT` (10 s) after arming on the ground without taking off.
//! - **Failsafes** (`failsafe/failsafe.cpp`, `framework.cpp`): offboard loss after `COM_OF_LOSS_T`
//!   takes `COM_OBL_RC_ACT` (0 PosCtrl, 1 AltCtrl, 2 Stabilized, 3 RTL, 4 Land, 5 Hold,
//!   6 Terminate, 7 Disarm); a fallback whose mode cannot run falls through PosCtrl -> AltCtrl ->
//!   Stabilized -> Hold -> RTL -> Land (without RC: Hold with a global position, else Land). RC
//!   loss after `COM_RC_LOSS_T` takes `NAV_RCL_ACT` (1 Hold, 2 RTL, 3 Land, 5 Terminate,
//!   6 Disarm; 0 none) unless `COM_RCL_EXCEPT` bit 2 exempts OFFBOARD; data-link (ground station
//!   heartbeat) loss after `COM_DL_LOSS_T` takes `NAV_DLL_ACT` (same actions; 0 none).
//!   Terminate is flown as a disarm (motors off).

use windmpc_runtime::mavlink::px4::{FORCE_ARM_MAGIC, MainMode, Px4Mode};

/// `MAV_RESULT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    /// `MAV_RESULT_ACCEPTED`: done.
    Accepted = 0,
    /// `MAV_RESULT_TEMPORARILY_REJECTED`: not now (a mode's requirements fail, arming in Land or
    /// RTL, disarming in the air).
    TemporarilyRejected = 1,
    /// `MAV_RESULT_DENIED`: not valid (a bad param, a mode without the custom-mode flag, a message
    /// the sitl does not send).
    Denied = 2,
    /// `MAV_RESULT_UNSUPPORTED`: a mode or command the sitl does not fly.
    Unsupported = 3,
    /// `MAV_RESULT_FAILED`: tried and failed (an interval for a message the sitl does not stream).
    Failed = 4,
}

/// Why the mode changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeReason {
    /// Requested by a command (set mode, arm, takeoff, land, RTL).
    Command,
    /// The offboard-loss failsafe: no setpoint for `COM_OF_LOSS_T`.
    OffboardLoss,
    /// The RC-loss failsafe: no RC for `COM_RC_LOSS_T`.
    RcLoss,
    /// The data-link-loss failsafe: no ground-station heartbeat for `COM_DL_LOSS_T`.
    DataLinkLoss,
    /// AUTO.TAKEOFF complete (goes on in Hold, or Land if Hold cannot run).
    TakeoffDone,
    /// AUTO.RTL reached home (goes on in Land).
    RtlHome,
}

impl ModeReason {
    /// The reason as the event log and the JSON report write it.
    pub fn name(self) -> &'static str {
        match self {
            ModeReason::Command => "command",
            ModeReason::OffboardLoss => "failsafe: offboard setpoints lost",
            ModeReason::RcLoss => "failsafe: RC lost",
            ModeReason::DataLinkLoss => "failsafe: data link lost",
            ModeReason::TakeoffDone => "takeoff complete",
            ModeReason::RtlHome => "home reached",
        }
    }

    /// Whether a failsafe (offboard, RC or data-link loss) caused the change.
    pub fn is_failsafe(self) -> bool {
        matches!(self, ModeReason::OffboardLoss | ModeReason::RcLoss | ModeReason::DataLinkLoss)
    }
}

/// A mode change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeChange {
    /// s, sim time of the change.
    pub t: f64,
    /// The mode before.
    pub from: Px4Mode,
    /// The mode after.
    pub to: Px4Mode,
    /// Why.
    pub reason: ModeReason,
}

/// PX4 modes the sitl flies beyond those `fly` names.
pub const ALTITUDE: Px4Mode = Px4Mode { main: MainMode::Altitude as u8, sub: 0 };
/// AUTO.TAKEOFF: climb to `MIS_TAKEOFF_ALT`, then Hold.
pub const TAKEOFF: Px4Mode = Px4Mode { main: MainMode::Auto as u8, sub: 2 };
/// AUTO.RTL: back to home, then Land.
pub const RTL: Px4Mode = Px4Mode { main: MainMode::Auto as u8, sub: 5 };

/// s, PX4's `COM_DISARM_PRFLT`: armed on the ground and never flown.
pub const DISARM_PREFLIGHT: f64 = 10.0;

/// The modes the sitl flies.
pub const MODES: [Px4Mode; 7] =
    [Px4Mode::POSITION, ALTITUDE, Px4Mode::OFFBOARD, Px4Mode::HOLD, Px4Mode::LAND, TAKEOFF, RTL];

/// The commander's parameters (PX4 names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommanderConfig {
    /// s, `COM_OF_LOSS_T`.
    pub offboard_loss_timeout: f64,
    /// `COM_OBL_RC_ACT`.
    pub offboard_loss_action: i32,
    /// s, `COM_DISARM_LAND` (<= 0: off).
    pub disarm_land: f64,
    /// s, `COM_RC_LOSS_T`.
    pub rc_loss_timeout: f64,
    /// `NAV_RCL_ACT`.
    pub rc_loss_action: i32,
    /// `COM_RCL_EXCEPT` (bit 2: ignore RC loss in OFFBOARD).
    pub rc_loss_except: i32,
    /// s, `COM_DL_LOSS_T`.
    pub datalink_loss_timeout: f64,
    /// `NAV_DLL_ACT`.
    pub datalink_loss_action: i32,
}

impl Default for CommanderConfig {
    fn default() -> Self {
        CommanderConfig {
            offboard_loss_timeout: 1.0,
            offboard_loss_action: 0,
            disarm_land: 2.0,
            rc_loss_timeout: 0.5,
            rc_loss_action: 2,
            rc_loss_except: 0,
            datalink_loss_timeout: 10.0,
            datalink_loss_action: 0,
        }
    }
}

/// What the vehicle has, updated every pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Availability {
    /// A global position (GPS: latitude, longitude, altitude).
    pub global_position: bool,
    /// A local position (the NED estimate).
    pub local_position: bool,
    /// A home position (AUTO.RTL needs one).
    pub home: bool,
    /// An RC is configured (`--rc`).
    pub rc_configured: bool,
    /// On the ground (the land detector).
    pub landed: bool,
}

/// A failsafe action (PX4's `Action`, in order of precedence).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Action {
    /// No action.
    None,
    /// Switch to POSCTL (Position).
    PosCtrl,
    /// Switch to ALTCTL (Altitude).
    AltCtrl,
    /// Switch to STABILIZED (not flown here: falls through to Hold).
    Stabilized,
    /// Switch to AUTO.LOITER (Hold).
    Hold,
    /// Switch to AUTO.RTL.
    Rtl,
    /// Switch to AUTO.LAND.
    Land,
    /// Motors off at once.
    Disarm,
    /// Flight termination, flown as a disarm (motors off).
    Terminate,
}

impl Action {
    /// `COM_OBL_RC_ACT`.
    pub fn from_offboard_loss_param(v: i32) -> Action {
        match v {
            1 => Action::AltCtrl,
            2 => Action::Stabilized,
            3 => Action::Rtl,
            4 => Action::Land,
            5 => Action::Hold,
            6 => Action::Terminate,
            7 => Action::Disarm,
            _ => Action::PosCtrl,
        }
    }

    /// `NAV_RCL_ACT` and `NAV_DLL_ACT`.
    pub fn from_link_loss_param(v: i32) -> Action {
        match v {
            1 => Action::Hold,
            2 => Action::Rtl,
            3 => Action::Land,
            5 => Action::Terminate,
            6 => Action::Disarm,
            _ => Action::None,
        }
    }
}

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct Commander {
    /// Its parameters (PX4 names).
    pub cfg: CommanderConfig,
    mode: Px4Mode,
    armed: bool,
    have: Availability,
    last_setpoint: Option<f64>,
    /// s, when the RC was lost (`None`: present or never configured).
    rc_lost_at: Option<f64>,
    /// s, the last ground-station heartbeat.
    last_gcs: Option<f64>,
    landed_since: Option<f64>,
    /// In the air since arming (auto-disarm then after COM_DISARM_LAND, else COM_DISARM_PRFLT).
    airborne: bool,
    /// The failsafes that have fired and not cleared (each fires once per loss).
    offboard_loss_fired: bool,
    rc_loss_fired: bool,
    datalink_loss_fired: bool,
}

/// What a command did: its result, a mode change, a STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The COMMAND_ACK result.
    pub result: CommandResult,
    /// The mode change it made, if any.
    pub change: Option<ModeChange>,
    /// A STATUSTEXT to send (PX4's words for a refusal or a disarm).
    pub text: Option<String>,
}

impl Outcome {
    fn ok(change: Option<ModeChange>) -> Outcome {
        Outcome { result: CommandResult::Accepted, change, text: None }
    }

    fn refused(result: CommandResult, text: String) -> Outcome {
        Outcome { result, change: None, text: Some(text) }
    }
}

/// What a tick did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tick {
    /// The mode change a failsafe or a finished mode made, if any.
    pub change: Option<ModeChange>,
    /// Disarmed (auto-disarm after landing, or a Disarm/Terminate failsafe).
    pub disarmed: bool,
    /// A STATUSTEXT to send (the failsafe's or auto-disarm's warning).
    pub text: Option<String>,
}

impl Commander {
    /// A commander in `mode`, `armed` or not, with what the vehicle has (`have`); no setpoint, RC
    /// or ground-station heartbeat seen yet.
    pub fn new(cfg: CommanderConfig, mode: Px4Mode, armed: bool, have: Availability) -> Commander {
        Commander {
            cfg,
            mode,
            armed,
            have,
            last_setpoint: None,
            rc_lost_at: None,
            last_gcs: None,
            landed_since: None,
            airborne: armed,
            offboard_loss_fired: false,
            rc_loss_fired: false,
            datalink_loss_fired: false,
        }
    }

    /// The current flight mode.
    pub fn mode(&self) -> Px4Mode {
        self.mode
    }

    /// Whether the motors are armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// What the vehicle had at the last [`Commander::update`].
    pub fn availability(&self) -> Availability {
        self.have
    }

    /// The vehicle's state at `t`: what it has, whether it is on the ground.
    pub fn update(&mut self, t: f64, have: Availability) {
        if have.landed && self.landed_since.is_none() {
            self.landed_since = Some(t);
        }
        if !have.landed {
            self.landed_since = None;
            self.airborne |= self.armed;
        }
        self.have = have;
    }

    /// A proof-of-life setpoint arrived at `t`.
    pub fn on_setpoint(&mut self, t: f64) {
        self.last_setpoint = Some(t);
    }

    /// A ground station's heartbeat arrived at `t`.
    pub fn on_gcs_heartbeat(&mut self, t: f64) {
        self.last_gcs = Some(t);
        self.datalink_loss_fired = false;
    }

    /// The RC is lost (`Some(t)`) or back (`None`).
    pub fn set_rc_lost(&mut self, at: Option<f64>) {
        if at.is_none() {
            self.rc_loss_fired = false;
        }
        self.rc_lost_at = at;
    }

    /// Whether the RC is there at `t` (configured and not lost for `COM_RC_LOSS_T`).
    pub fn rc_ok(&self, t: f64) -> bool {
        self.have.rc_configured && self.rc_lost_at.is_none_or(|l| t - l <= self.cfg.rc_loss_timeout)
    }

    /// PX4's offboard signal at `t`.
    pub fn offboard_signal(&self, t: f64) -> bool {
        self.last_setpoint.is_some_and(|l| t - l <= self.cfg.offboard_loss_timeout)
    }

    /// Whether `mode` can run at `t` (PX4's mode requirements).
    pub fn can_run(&self, mode: Px4Mode, t: f64) -> bool {
        let h = &self.have;
        match mode {
            m if m == Px4Mode::POSITION => h.local_position && self.rc_ok(t),
            m if m == ALTITUDE => self.rc_ok(t),
            m if m == Px4Mode::HOLD => h.global_position && h.local_position,
            m if m == TAKEOFF => h.local_position,
            m if m == RTL => h.global_position && h.home,
            m if m == Px4Mode::LAND => true,
            m if m.is_offboard() => self.offboard_signal(t),
            _ => false,
        }
    }

    fn switch(&mut self, t: f64, to: Px4Mode, reason: ModeReason) -> Option<ModeChange> {
        let from = self.mode;
        self.mode = to;
        if to.is_offboard() {
            self.offboard_loss_fired = false;
        }
        (from != to).then_some(ModeChange { t, from, to, reason })
    }

    /// A mode asked for by a client (DO_SET_MODE, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH).
    pub fn request_mode(&mut self, t: f64, mode: Px4Mode) -> Outcome {
        let Some(mode) = MODES.into_iter().find(|m| m.main == mode.main && (m.main != 4 || m.sub == mode.sub)) else {
            return Outcome::refused(CommandResult::Unsupported, format!("Mode {} not supported", mode.name()));
        };
        if self.armed && !self.can_run(mode, t) {
            return Outcome::refused(
                CommandResult::TemporarilyRejected,
                format!("Switching to {} is currently not possible", mode.name()),
            );
        }
        Outcome::ok(self.switch(t, mode, ModeReason::Command))
    }

    /// `MAV_CMD_DO_SET_MODE` (param1 base mode with the custom flag, param2 main, param3 sub).
    pub fn set_mode(&mut self, t: f64, p1: f32, p2: f32, p3: f32) -> Outcome {
        match Px4Mode::from_set_mode_params(p1, p2, p3) {
            Some(mode) => self.request_mode(t, mode),
            None => Outcome::refused(CommandResult::Denied, "Only custom modes are supported".into()),
        }
    }

    /// `MAV_CMD_COMPONENT_ARM_DISARM` at `t` (param1 1 arm, 0 disarm; param2 21196 forces).
    pub fn arm_disarm(&mut self, t: f64, p1: f32, p2: f32) -> Outcome {
        let forced = p2.round() == FORCE_ARM_MAGIC;
        let rejected = |text: &str| Outcome::refused(CommandResult::TemporarilyRejected, text.to_string());
        if p1.round() == 1.0 {
            if self.armed {
                return Outcome::ok(None);
            }
            if !forced {
                if self.mode == Px4Mode::LAND || self.mode == RTL {
                    return rejected("Arming denied: mode prevents arming");
                }
                if !self.can_run(self.mode, t) {
                    return rejected(&format!("Arming denied: {} requirements not met", self.mode.name()));
                }
            }
            self.armed = true;
            self.airborne = false;
            self.landed_since = self.have.landed.then_some(t);
            Outcome { text: Some("Armed by external command".into()), ..Outcome::ok(None) }
        } else if p1.round() == 0.0 {
            if !self.armed {
                return Outcome::ok(None);
            }
            if !forced && !self.have.landed {
                return rejected("Disarming denied: not landed");
            }
            self.armed = false;
            Outcome { text: Some("Disarmed by external command".into()), ..Outcome::ok(None) }
        } else {
            Outcome::refused(CommandResult::Denied, format!("Unsupported ARM_DISARM param: {p1:.3}"))
        }
    }

    /// Takeoff done or home reached: the mode the vehicle goes on in.
    pub fn finished(&mut self, t: f64, reason: ModeReason) -> Option<ModeChange> {
        let next = if reason == ModeReason::RtlHome { Px4Mode::LAND } else { Px4Mode::HOLD };
        let next = if self.can_run(next, t) { next } else { Px4Mode::LAND };
        self.switch(t, next, reason)
    }

    /// The mode a failsafe `action` resolves to at `t` (PX4's fallback chain), `None` for
    /// Disarm/Terminate (motors off) and None.
    fn resolve(&self, action: Action, t: f64) -> Option<Option<Px4Mode>> {
        let chain = [
            (Action::PosCtrl, Some(Px4Mode::POSITION)),
            (Action::AltCtrl, Some(ALTITUDE)),
            // STABILIZED is not flown by the sitl (no stick input): the chain goes on to Hold.
            (Action::Stabilized, None),
            (Action::Hold, Some(Px4Mode::HOLD)),
            (Action::Rtl, Some(RTL)),
            (Action::Land, Some(Px4Mode::LAND)),
        ];
        match action {
            Action::None => None,
            Action::Disarm | Action::Terminate => Some(None),
            _ => {
                let start = chain.iter().position(|(a, _)| *a == action).unwrap_or(0);
                let mode = chain[start..].iter().filter_map(|(_, m)| *m).find(|m| self.can_run(*m, t));
                Some(Some(mode.unwrap_or(Px4Mode::LAND)))
            }
        }
    }

    fn apply(&mut self, t: f64, action: Action, reason: ModeReason, what: &str) -> Tick {
        match self.resolve(action, t) {
            None => Tick::default(),
            Some(None) => {
                self.armed = false;
                Tick { change: None, disarmed: true, text: Some(format!("Failsafe: {what}, disarming")) }
            }
            Some(Some(mode)) => {
                let change = self.switch(t, mode, reason);
                Tick { change, disarmed: false, text: Some(format!("Failsafe: {what}, activating {}", mode.name())) }
            }
        }
    }

    /// The commander's checks at `t`: auto-disarm, then the failsafes (one per pass).
    pub fn tick(&mut self, t: f64) -> Tick {
        // COM_DISARM_LAND after a landing, COM_DISARM_PRFLT (10 s) when armed and never flown;
        // not while a takeoff or OFFBOARD is about to lift the vehicle.
        let limit = if self.airborne { self.cfg.disarm_land } else { DISARM_PREFLIGHT };
        if self.armed
            && self.cfg.disarm_land > 0.0
            && self.landed_since.is_some_and(|s| t - s >= limit)
            && !(self.mode.is_offboard() || self.mode == TAKEOFF)
        {
            self.armed = false;
            return Tick { change: None, disarmed: true, text: Some("Disarmed by landing".into()) };
        }
        if !self.armed {
            return Tick::default();
        }
        if self.mode.is_offboard() && !self.offboard_signal(t) && !self.offboard_loss_fired {
            self.offboard_loss_fired = true;
            let a = Action::from_offboard_loss_param(self.cfg.offboard_loss_action);
            return self.apply(t, a, ModeReason::OffboardLoss, "offboard lost");
        }
        let rc_lost = self.have.rc_configured && !self.rc_ok(t);
        let exempt = self.mode.is_offboard() && self.cfg.rc_loss_except & 4 != 0;
        if rc_lost && !exempt && !self.rc_loss_fired {
            self.rc_loss_fired = true;
            let a = Action::from_link_loss_param(self.cfg.rc_loss_action);
            return self.apply(t, a, ModeReason::RcLoss, "manual control lost");
        }
        let dl_lost = self.last_gcs.is_some_and(|l| t - l > self.cfg.datalink_loss_timeout);
        if dl_lost && !self.datalink_loss_fired {
            self.datalink_loss_fired = true;
            let a = Action::from_link_loss_param(self.cfg.datalink_loss_action);
            return self.apply(t, a, ModeReason::DataLinkLoss, "data link lost");
        }
        Tick::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GPS_NO_RC: Availability =
        Availability { global_position: true, local_position: true, home: true, rc_configured: false, landed: false };

    fn hovering(have: Availability, mode: Px4Mode) -> Commander {
        Commander::new(CommanderConfig::default(), mode, true, have)
    }

    #[test]
    fn one_recent_setpoint_grants_offboard_and_its_loss_falls_back_to_hold_without_rc() {
        let mut c = hovering(GPS_NO_RC, Px4Mode::HOLD);
        assert_eq!(c.set_mode(0.0, 1.0, 6.0, 0.0).result, CommandResult::TemporarilyRejected);
        // The packed word in param2 is main mode 0: not a mode the sitl flies.
        assert_eq!(c.set_mode(0.1, 1.0, 393216.0, 0.0).result, CommandResult::Unsupported);
        c.on_setpoint(1.0);
        let o = c.set_mode(1.05, 1.0, 6.0, 0.0);
        assert_eq!(o.result, CommandResult::Accepted);
        assert_eq!(o.change.unwrap().to, Px4Mode::OFFBOARD);
        assert_eq!(c.tick(1.9), Tick::default());
        // COM_OBL_RC_ACT 0 (PosCtrl) needs RC: without it the chain ends in Hold.
        let t = c.tick(2.05);
        let ch = t.change.unwrap();
        assert_eq!((ch.to, ch.reason), (Px4Mode::HOLD, ModeReason::OffboardLoss));
        assert!(t.text.unwrap().contains("AUTO.LOITER"));
        // A stale signal: OFFBOARD is refused again.
        assert_eq!(c.set_mode(3.5, 1.0, 6.0, 0.0).result, CommandResult::TemporarilyRejected);
    }

    #[test]
    fn offboard_loss_takes_com_obl_rc_act_through_the_fallback_chain() {
        let with_rc = Availability { rc_configured: true, ..GPS_NO_RC };
        let no_gps = Availability { global_position: false, home: false, ..GPS_NO_RC };
        for (have, act, expected) in [
            (with_rc, 0, Some(Px4Mode::POSITION)),
            (with_rc, 1, Some(ALTITUDE)),
            (GPS_NO_RC, 0, Some(Px4Mode::HOLD)),
            (GPS_NO_RC, 3, Some(RTL)),
            (GPS_NO_RC, 4, Some(Px4Mode::LAND)),
            (no_gps, 0, Some(Px4Mode::LAND)),
            (no_gps, 5, Some(Px4Mode::LAND)),
            (GPS_NO_RC, 7, None),
        ] {
            let mut c = hovering(have, Px4Mode::HOLD);
            c.cfg.offboard_loss_action = act;
            c.on_setpoint(0.0);
            assert!(c.set_mode(0.0, 1.0, 6.0, 0.0).change.is_some());
            let t = c.tick(1.5);
            assert_eq!(t.change.map(|ch| ch.to), expected, "COM_OBL_RC_ACT {act}, {have:?}");
            assert_eq!(t.disarmed, expected.is_none());
            // It fires once.
            assert_eq!(c.tick(1.6), Tick::default());
        }
    }

    #[test]
    fn armed_modes_need_their_requirements_disarmed_any_mode_goes() {
        let mut c = hovering(GPS_NO_RC, Px4Mode::HOLD);
        let r = c.set_mode(0.0, 1.0, 3.0, 0.0);
        assert_eq!(r.result, CommandResult::TemporarilyRejected, "POSCTL without RC");
        assert!(r.text.unwrap().contains("POSCTL"));
        assert_eq!(c.set_mode(0.0, 1.0, 4.0, 6.0).result, CommandResult::Accepted, "Land always");
        assert_eq!(c.set_mode(0.0, 1.0, 1.0, 0.0).result, CommandResult::Unsupported, "MANUAL not flown");
        assert_eq!(c.set_mode(0.0, 0.0, 3.0, 0.0).result, CommandResult::Denied, "no custom-mode flag");
        let indoor = Availability { global_position: false, home: false, rc_configured: true, ..GPS_NO_RC };
        let mut c = hovering(indoor, Px4Mode::POSITION);
        assert_eq!(c.set_mode(0.0, 1.0, 4.0, 3.0).result, CommandResult::TemporarilyRejected, "Hold needs GPS");
        assert_eq!(c.set_mode(0.0, 1.0, 4.0, 5.0).result, CommandResult::TemporarilyRejected, "RTL needs GPS");
        assert_eq!(c.set_mode(0.0, 1.0, 4.0, 2.0).result, CommandResult::Accepted, "Takeoff: local position");
        let mut c =
            Commander::new(CommanderConfig::default(), Px4Mode::HOLD, false, Availability { landed: true, ..indoor });
        assert_eq!(c.set_mode(0.0, 1.0, 6.0, 0.0).result, CommandResult::Accepted, "disarmed: OFFBOARD selectable");
    }

    #[test]
    fn arming_follows_px4s_checks_and_disarms_after_landing() {
        let ground = Availability { landed: true, ..GPS_NO_RC };
        let mut c = Commander::new(CommanderConfig::default(), Px4Mode::LAND, false, ground);
        assert_eq!(c.arm_disarm(0.0, 1.0, 0.0).result, CommandResult::TemporarilyRejected, "Land prevents arming");
        assert_eq!(c.arm_disarm(0.0, 1.0, FORCE_ARM_MAGIC).result, CommandResult::Accepted, "forced");
        c.arm_disarm(0.0, 0.0, 0.0);
        c.set_mode(0.0, 1.0, 6.0, 0.0);
        assert_eq!(c.arm_disarm(0.1, 1.0, 0.0).result, CommandResult::TemporarilyRejected, "OFFBOARD without signal");
        c.on_setpoint(0.2);
        assert_eq!(c.arm_disarm(0.25, 1.0, 0.0).result, CommandResult::Accepted);
        // In the air: disarm refused unless forced.
        c.update(1.0, GPS_NO_RC);
        assert_eq!(c.arm_disarm(1.0, 0.0, 0.0).result, CommandResult::TemporarilyRejected);
        assert!(c.armed());
        // Land, touch down, and COM_DISARM_LAND later the motors stop.
        c.set_mode(1.0, 1.0, 4.0, 6.0);
        c.update(5.0, ground);
        assert!(!c.tick(6.9).disarmed);
        let t = c.tick(7.0);
        assert!(t.disarmed && !c.armed());
        assert_eq!(t.text.as_deref(), Some("Disarmed by landing"));
        // Armed on the ground in Hold and never flown: COM_DISARM_PRFLT.
        assert_eq!(c.set_mode(8.0, 1.0, 4.0, 3.0).result, CommandResult::Accepted);
        assert_eq!(c.arm_disarm(8.0, 1.0, 0.0).result, CommandResult::Accepted);
        assert!(!c.tick(17.9).disarmed);
        assert!(c.tick(18.0).disarmed);
    }

    #[test]
    fn rc_loss_and_data_link_loss_take_their_actions() {
        let with_rc = Availability { rc_configured: true, ..GPS_NO_RC };
        let mut c = hovering(with_rc, Px4Mode::POSITION);
        c.set_rc_lost(Some(1.0));
        assert_eq!(c.tick(1.4), Tick::default());
        let t = c.tick(1.6);
        assert_eq!(t.change.map(|ch| (ch.to, ch.reason)), Some((RTL, ModeReason::RcLoss)), "NAV_RCL_ACT 2: RTL");
        // COM_RCL_EXCEPT bit 2: RC loss ignored in OFFBOARD.
        let mut c = hovering(with_rc, Px4Mode::POSITION);
        c.cfg.rc_loss_except = 4;
        c.on_setpoint(0.0);
        c.set_mode(0.0, 1.0, 6.0, 0.0);
        c.on_setpoint(1.0);
        c.set_rc_lost(Some(0.5));
        assert_eq!(c.tick(1.5).change, None);
        // NAV_DLL_ACT 0 (PX4's default): nothing; 3: Land after COM_DL_LOSS_T.
        let mut c = hovering(GPS_NO_RC, Px4Mode::HOLD);
        c.on_gcs_heartbeat(0.0);
        assert_eq!(c.tick(11.0), Tick::default());
        let mut c = hovering(GPS_NO_RC, Px4Mode::HOLD);
        c.cfg.datalink_loss_action = 3;
        c.on_gcs_heartbeat(0.0);
        assert_eq!(c.tick(9.9), Tick::default());
        let t = c.tick(10.1);
        assert_eq!(t.change.map(|ch| (ch.to, ch.reason)), Some((Px4Mode::LAND, ModeReason::DataLinkLoss)));
    }
}
