//! What QGroundControl sees of `fly`: its events as `STATUSTEXT` (a severity each, the text
//! prefixed `windmpc:`, at most 50 bytes), and its state as `NAMED_VALUE_FLOAT` at
//! [`VALUES_HZ`]: `wm_wind` (the previewed along-boom wind now, m/s), `wm_qp_us` (the feedback
//! step's time, us) and `wm_status` (the MPC's state: [`status_code`]). Both are broadcast (no
//! target): PX4 forwards them from the onboard link to the ground station's when the onboard
//! instance forwards (`MAV_x_FORWARD` 1; PX4 SITL's links all do).
//!
//! Sent from the control loop without allocating: each text is formatted into the message's own
//! 50-byte array (a longer one is cut).

use super::report::TickReport;
use crate::mavlink::link::Link;
use crate::mavlink::px4::offboard::{Event, Why};
use crate::mavlink::px4::pitot_zero::PitotZero;
use ::mavlink::dialects::common::{MavMessage, MavSeverity, NAMED_VALUE_FLOAT_DATA, STATUSTEXT_DATA};
use std::io::Write;

/// Hz, each NAMED_VALUE_FLOAT's rate (QGroundControl's MAVLink inspector plots them).
pub const VALUES_HZ: f64 = 2.0;

/// The reporter's pace.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GroundStation {
    next_values: f64,
    /// STATUSTEXTs sent.
    pub texts: u64,
    /// NAMED_VALUE_FLOATs sent.
    pub values: u64,
}

/// `wm_status`: 0 the MPC's solution, 1 its shifted previous one (a failed step), 2 a step cut
/// for the deadline, 3 a stale state, 4 no step (not flying).
pub fn status_code(solver_status: &str) -> f32 {
    match solver_status {
        "none" => 4.0,
        "stale_state" => 3.0,
        "deadline_cut" => 2.0,
        "converged" | "max_iterations" | "qp_max_iterations" => 0.0,
        _ => 1.0,
    }
}

impl GroundStation {
    /// One tick: the event's STATUSTEXT, and the values when due.
    pub fn report(&mut self, link: &Link, r: &TickReport, solver_status: &str) {
        if let Some(e) = r.event
            && let Some(msg) = statustext(e, r)
        {
            self.texts += 1;
            let _ = link.send(&msg);
        }
        if r.t < self.next_values {
            return;
        }
        self.next_values = r.t + 1.0 / VALUES_HZ;
        let time_boot_ms = (r.t * 1e3) as u32;
        let solve = if r.solve_us.is_finite() { r.solve_us as f32 } else { 0.0 };
        for (name, value) in
            [("wm_wind", r.preview_w0 as f32), ("wm_qp_us", solve), ("wm_status", status_code(solver_status))]
        {
            self.values += 1;
            let _ = link.send(&MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms,
                value,
                name: name.into(),
            }));
        }
    }
}

/// The STATUSTEXT of event `e` (`None`: not one a ground station needs).
pub fn statustext(e: Event, r: &TickReport) -> Option<MavMessage> {
    use MavSeverity as S;
    let mut text = [0u8; 50];
    let mut w = &mut text[..];
    let cannot = |why: Why| if why == Why::Stop { "stop" } else { "MPC cannot fly" };
    // A text longer than 50 bytes is cut (the write fails once the array is full).
    let severity = match e {
        Event::AutopilotFound => return None,
        Event::AutopilotLost => {
            let _ = write!(w, "windmpc: autopilot lost, setpoints stopped");
            S::MAV_SEVERITY_WARNING
        }
        Event::OffboardEntered => {
            let _ = write!(w, "windmpc: in control (OFFBOARD)");
            S::MAV_SEVERITY_NOTICE
        }
        Event::PilotTookOver(m) => {
            let _ = write!(w, "windmpc: pilot took over ({}), passive", m.name());
            S::MAV_SEVERITY_NOTICE
        }
        Event::HandoverStarted(why, m) => {
            let _ = write!(w, "windmpc: {}: handing over to {}", cannot(why), m.map_or("PX4", |m| m.name()));
            if why == Why::Stop { S::MAV_SEVERITY_NOTICE } else { S::MAV_SEVERITY_ERROR }
        }
        Event::ModeRefused { refused, next } => {
            let _ = write!(w, "windmpc: PX4 refused {}, asking {}", refused.name(), next.name());
            S::MAV_SEVERITY_WARNING
        }
        Event::HandedOver { why, granted, .. } => {
            let _ = write!(w, "windmpc: {}: handed over to {}", cannot(why), granted.name());
            if why == Why::Stop { S::MAV_SEVERITY_NOTICE } else { S::MAV_SEVERITY_WARNING }
        }
        Event::HandoverUnconfirmed(..) => {
            let _ = write!(w, "windmpc: PX4 stayed in OFFBOARD: its failsafe decides");
            S::MAV_SEVERITY_CRITICAL
        }
        Event::StopCutShort(_) => {
            let _ = write!(w, "windmpc: stop cut short, setpoints stopped");
            S::MAV_SEVERITY_WARNING
        }
        Event::LeftOffboardWhileLost(m) => {
            let _ = write!(w, "windmpc: back in {} after a link loss, passive", m.name());
            S::MAV_SEVERITY_WARNING
        }
        Event::Refused => {
            let _ = write!(w, "windmpc: PX4 refused offboard or arming");
            S::MAV_SEVERITY_ERROR
        }
        Event::TakeoverWaits(b) => {
            use crate::mavlink::px4::state::Blocked;
            let _ = match b {
                Blocked::NoLandedState | Blocked::NotInAir(_) => write!(w, "windmpc: not in the air: waiting"),
                Blocked::Mode(m) => write!(w, "windmpc: not taking over from {}", m.name()),
                Blocked::Estimate(_) => write!(w, "windmpc: EKF2 estimate not valid: waiting"),
                Blocked::MeasuringHover => write!(w, "windmpc: measuring PX4's hover thrust"),
            };
            S::MAV_SEVERITY_INFO
        }
        Event::HoverMeasured { measured, px4, configured } => {
            let off = [px4, configured]
                .into_iter()
                .flatten()
                .map(|v| crate::mavlink::px4::hover::disagreement(measured, v))
                .fold(0.0, f64::max);
            let _ = write!(w, "windmpc: hover thrust {measured:.3} ({:+.0} % off)", 100.0 * off);
            if off > crate::mavlink::px4::hover::DISAGREEMENT { S::MAV_SEVERITY_WARNING } else { S::MAV_SEVERITY_INFO }
        }
        Event::HoverNotMeasured(h) => {
            let _ = write!(w, "windmpc: no steady hover: thrust {h:.3}");
            S::MAV_SEVERITY_WARNING
        }
        Event::HeadingReset(d) => {
            let _ = write!(w, "windmpc: yaw reset {d:.2} rad, reference moved");
            S::MAV_SEVERITY_INFO
        }
        Event::HoverThrottle(h, from_px4) => {
            let _ = write!(w, "windmpc: hover throttle {h:.3}{}", if from_px4 { " (MPC_THR_HOVER)" } else { "" });
            S::MAV_SEVERITY_INFO
        }
        Event::PitotZero(z) => match z {
            PitotZero::Unknown => {
                let _ = write!(w, "windmpc: pitot has no zero: no wind preview");
                S::MAV_SEVERITY_WARNING
            }
            PitotZero::Configured(o) | PitotZero::Px4(o) | PitotZero::Tare { pa: o, .. } => {
                let _ = write!(w, "windmpc: pitot zero {o:.2} Pa");
                S::MAV_SEVERITY_INFO
            }
        },
        Event::Preflight { warnings, notes, refused } => {
            let _ = write!(
                w,
                "windmpc: pre-flight check: {warnings} warnings, {notes} notes{}",
                if refused { ", refused" } else { "" }
            );
            match (warnings, refused) {
                (0, _) => S::MAV_SEVERITY_INFO,
                (_, true) => S::MAV_SEVERITY_ERROR,
                _ => S::MAV_SEVERITY_WARNING,
            }
        }
        Event::EstimatorReset(j) => {
            let _ = write!(w, "windmpc: estimator reset, reference moved {:.2} m", (j[0] * j[0] + j[1] * j[1]).sqrt());
            S::MAV_SEVERITY_WARNING
        }
        Event::AutopilotRebooted(_) => {
            let _ = write!(w, "windmpc: autopilot rebooted, passive");
            S::MAV_SEVERITY_WARNING
        }
        Event::LinkTooSlow(rtt) => {
            let _ = write!(w, "windmpc: link round trip {:.0} ms: handing over", rtt * 1e3);
            S::MAV_SEVERITY_WARNING
        }
    };
    let _ = r;
    Some(MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: text.into(), id: 0, chunk_seq: 0 }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mavlink::px4::Px4Mode;
    use crate::mavlink::px4::offboard::Phase;

    fn report() -> TickReport {
        TickReport {
            t: 1.0,
            phase: Phase::WaitingForAutopilot,
            mode: None,
            armed: true,
            state: None,
            xref: [0.0; mpc_generated::NX],
            setpoint: None,
            setpoint_kind: super::super::report::SetpointKind::None,
            u: [0.0; mpc_generated::NU],
            preview: crate::wind::PreviewStatus::Good,
            preview_w0: 3.5,
            tau: 0.1,
            solve_us: 420.0,
            prepare_us: 100.0,
            event: None,
            link_loss: 0.0,
            qp_iterations: 3,
            round_trip: f64::NAN,
        }
    }

    fn text(m: &MavMessage) -> (MavSeverity, String) {
        let MavMessage::STATUSTEXT(s) = m else { panic!("{m:?}") };
        (s.severity, s.text.to_str().unwrap_or("").trim_end_matches('\0').to_string())
    }

    #[test]
    fn events_map_to_severities_and_fit_the_50_bytes() {
        let r = report();
        let (s, t) = text(&statustext(Event::OffboardEntered, &r).unwrap());
        assert_eq!((s, t.as_str()), (MavSeverity::MAV_SEVERITY_NOTICE, "windmpc: in control (OFFBOARD)"));
        let (s, t) = text(&statustext(Event::PitotZero(PitotZero::Unknown), &r).unwrap());
        assert_eq!(s, MavSeverity::MAV_SEVERITY_WARNING);
        assert!(t.contains("no wind preview"), "{t}");
        let (s, _) = text(&statustext(Event::Preflight { warnings: 2, notes: 1, refused: true }, &r).unwrap());
        assert_eq!(s, MavSeverity::MAV_SEVERITY_ERROR);
        let (s, t) = text(&statustext(Event::HandoverStarted(Why::CannotFly, Some(Px4Mode::HOLD)), &r).unwrap());
        assert_eq!(s, MavSeverity::MAV_SEVERITY_ERROR);
        assert!(t.len() <= 50 && t.starts_with("windmpc: MPC cannot fly: handing over to AUTO"), "{t}");
        assert!(statustext(Event::AutopilotFound, &r).is_none());
        assert_eq!(status_code("converged"), 0.0);
        assert_eq!(status_code("stale_state"), 3.0);
    }
}
