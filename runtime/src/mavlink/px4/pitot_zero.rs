//! The pitot's zero offset, and whether the preview may fly on it.
//!
//! PX4 sends the differential pressure raw (its `SENS_DPRES_OFF` corrects only its own
//! airspeed), so `fly` subtracts a zero of its own, from the first of:
//!
//! 1. `telemetry.pitot_offset_pa` (configured: measured by the user);
//! 2. PX4's `SENS_DPRES_OFF`, asked for at connection (the offset PX4's airspeed calibration
//!    wrote, in Pa; the preferred one: calibrated with the probe covered);
//! 3. the tare: the mean of the readings while the vehicle is disarmed, frozen at arming. Only a
//!    `fly` that saw the vehicle disarmed has one, and outdoors it absorbs the ground wind
//!    (a gust on the ground becomes a wind of the opposite sign in the air).
//!
//! A `fly` started on an armed vehicle never tares. With none of the three (PX4 did not answer,
//! nothing configured, never disarmed), the zero is [`PitotZero::Unknown`]: the preview is
//! refused (the wind-unaware MPC flies: a wrong zero is a steady false wind), said at the start
//! in an event, on the ground station and on every log row (`preview_status` = `no_zero`).
//! While the zero is not decided yet (PX4's answer pending, or disarmed with no reading yet)
//! the preview waits too.

use super::inbox::PitotIn;

/// Where the zero comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PitotZero {
    /// Pa, `telemetry.pitot_offset_pa`.
    Configured(f64),
    /// Pa, PX4's `SENS_DPRES_OFF`.
    Px4(f64),
    /// The mean of the readings while disarmed.
    Tare {
        /// Pa, the zero.
        pa: f64,
        /// Readings averaged.
        n: u64,
    },
    /// None of them: no preview.
    Unknown,
}

impl PitotZero {
    /// The zero for `p`: `None` while undecided. `asked_done`: PX4's `SENS_DPRES_OFF` arrived or
    /// its requests ran out (or it is not asked for); `armed`: the vehicle's state now (`None`
    /// before its first heartbeat).
    pub fn of(p: &PitotIn, asked_done: bool, armed: Option<bool>) -> Option<PitotZero> {
        if let Some(o) = p.configured_offset {
            return Some(PitotZero::Configured(o));
        }
        if let Some(o) = p.px4_offset {
            return Some(PitotZero::Px4(o));
        }
        if !asked_done {
            return None;
        }
        if p.tare_n > 0 {
            return Some(PitotZero::Tare { pa: p.offset(), n: p.tare_n });
        }
        match armed {
            Some(true) => Some(PitotZero::Unknown),
            _ => None,
        }
    }

    /// The preview may fly on it.
    pub fn known(self) -> bool {
        self != PitotZero::Unknown
    }

    /// Which of the four (the event is said when it changes).
    pub fn kind(self) -> u8 {
        match self {
            PitotZero::Configured(_) => 0,
            PitotZero::Px4(_) => 1,
            PitotZero::Tare { .. } => 2,
            PitotZero::Unknown => 3,
        }
    }

    /// The sentence for the terminal and the journal.
    pub fn describe(self) -> String {
        match self {
            PitotZero::Configured(o) => format!("pitot zero offset {o:.2} Pa (telemetry.pitot_offset_pa)"),
            PitotZero::Px4(o) if o == 0.0 => format!(
                "pitot zero offset {o:.2} Pa (PX4's SENS_DPRES_OFF at its default: calibrate the airspeed sensor in \
                 QGroundControl with the probe covered)"
            ),
            PitotZero::Px4(o) => format!("pitot zero offset {o:.3} Pa (PX4's SENS_DPRES_OFF)"),
            PitotZero::Tare { pa, n } => format!(
                "pitot zero offset {pa:.2} Pa, tared over {n} readings while disarmed (frozen at arming; outdoors a \
                 tare absorbs the ground wind: prefer PX4's calibrated SENS_DPRES_OFF)"
            ),
            PitotZero::Unknown => "WARNING: the pitot has no zero offset: PX4 gave no SENS_DPRES_OFF, \
                 telemetry.pitot_offset_pa is not set, and the vehicle was armed when fly started (never tared): \
                 the preview is refused, fly flies the wind-unaware MPC"
                .to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_armed_start_without_px4s_or_a_configured_offset_has_no_zero() {
        let p = PitotIn::default();
        assert_eq!(PitotZero::of(&p, false, Some(true)), None, "PX4's answer pending");
        assert_eq!(PitotZero::of(&p, true, Some(true)), Some(PitotZero::Unknown));
        assert_eq!(PitotZero::of(&p, true, Some(false)), None, "disarmed: the tare is coming");
        let mut p = PitotIn::default();
        p.px4_offset = Some(0.001);
        assert_eq!(PitotZero::of(&p, false, Some(true)), Some(PitotZero::Px4(0.001)));
        p.configured_offset = Some(2.0);
        assert_eq!(PitotZero::of(&p, true, Some(true)), Some(PitotZero::Configured(2.0)));
        // Disarmed readings tare (PX4's offset not there); armed, the tare stays.
        let mut p = PitotIn::default();
        let _ = p.reading(0.03, 0.0, Some(false));
        assert_eq!(PitotZero::of(&p, true, Some(true)).map(PitotZero::kind), Some(2));
        assert!(!PitotZero::Unknown.known() && PitotZero::Px4(0.0).known());
    }
}
