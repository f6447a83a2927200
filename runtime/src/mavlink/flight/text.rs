//! What `fly` says to its user: each event as a sentence ([`event_text`]), the live status line
//! ([`status_line`]) and the end-of-flight summary ([`summary`]). The binary prints them; the
//! ground station's shorter forms are [`super::gcs_report`]'s.

use super::report::{FlightStats, SetpointKind, TickReport, preview_name};
use crate::mavlink::link::LinkStats;
use crate::mavlink::px4::Px4Mode;
use crate::mavlink::px4::offboard::{Event, Why};

/// The sentence that says event `e` (at the tick of report `r`).
pub fn event_text(e: Event, r: &TickReport) -> String {
    let cannot = "the MPC cannot fly (solver failures, a stale or unusable state)";
    let prefix = |why: Why| if why == Why::Stop { "stopping" } else { cannot };
    match e {
        Event::AutopilotFound => "autopilot found".into(),
        Event::AutopilotLost => "autopilot lost (no frame from it): setpoints stopped".into(),
        Event::OffboardEntered => format!(
            "offboard entered; reference NED ({:.2}, {:.2}, {:.2}) m, heading {:.3} rad",
            r.xref[0], r.xref[1], r.xref[2], r.xref[8]
        ),
        Event::PilotTookOver(m) => format!("pilot took over (mode {}): setpoints stopped", m.name()),
        Event::AutopilotRebooted(true) => {
            "the autopilot rebooted (its clock restarted): setpoints stopped, fly stays passive".into()
        }
        Event::AutopilotRebooted(false) => "the autopilot rebooted (its clock restarted)".into(),
        Event::LeftOffboardWhileLost(m) => format!(
            "autopilot back in {} (it left OFFBOARD while the link was down): fly stays passive (restart it to fly again)",
            m.name()
        ),
        Event::HandoverStarted(why, Some(m)) => format!(
            "{}: requested PX4 {}; setpoints go on until it shows a mode other than OFFBOARD",
            prefix(why),
            m.name()
        ),
        Event::HandoverStarted(why, None) => format!(
            "{}: PX4 is not in OFFBOARD, nothing requested; setpoints go on until its next heartbeat",
            prefix(why)
        ),
        Event::ModeRefused { refused, next } if refused == next => {
            format!("PX4 refused {}: asked again at the retry pace", refused.name())
        }
        Event::ModeRefused { refused, next } => {
            format!("PX4 refused {}: requested PX4 {}", refused.name(), next.name())
        }
        Event::HandedOver { why, granted, asked } => match asked {
            Some(m) if m != granted => {
                format!(
                    "{}: handed over to PX4 {} (its heartbeat; fly asked for {})",
                    prefix(why),
                    granted.name(),
                    m.name()
                )
            }
            _ => format!("{}: handed over to PX4 {} (its ack or heartbeat)", prefix(why), granted.name()),
        },
        Event::HandoverUnconfirmed(why, m) => format!(
            "{}: PX4 did not leave OFFBOARD ({}): setpoints stopped, its offboard-loss failsafe decides",
            prefix(why),
            m.map_or("nothing requested".to_string(), |m| format!("asked for {}", m.name()))
        ),
        Event::StopCutShort(m) => format!(
            "stopping: cut short by a second signal before PX4 showed {}: setpoints stopped",
            m.map_or("a mode of its own", Px4Mode::name)
        ),
        Event::HoverThrottle(h, true) => format!("hover throttle {h:.3} (the autopilot's MPC_THR_HOVER)"),
        Event::HoverThrottle(h, false) => {
            format!("hover throttle {h:.3} (config or default; MPC_THR_HOVER not received)")
        }
        Event::PitotZero(z) => z.describe(),
        Event::Preflight { warnings, notes, refused } => format!(
            "pre-flight check of PX4's parameters: {warnings} warnings, {notes} notes{}",
            if refused { "; --strict: refused, the vehicle is not taken (exit 4)" } else { "" }
        ),
        Event::Refused => "PX4 refused offboard or arming: giving up (restart fly to try again)".into(),
        Event::LinkTooSlow(r) => format!(
            "the link's round trip is {:.0} ms (TIMESYNC), over telemetry.max_round_trip: handed the vehicle to \
             PX4 (a state that late costs the MPC its margin)",
            r * 1e3
        ),
        Event::TakeoverWaits(b) => b.describe(),
        Event::HoverMeasured { measured, px4, configured } => hover_text(measured, px4, configured),
        Event::HoverNotMeasured(h) => format!(
            "PX4 held no steady hover within {} s: flying hover throttle {h:.3} (config or MPC_THR_HOVER)",
            crate::mavlink::px4::hover::MAX_WAIT_S
        ),
        Event::HeadingReset(d) => {
            format!("estimator yaw reset: heading jumped {d:.3} rad; the heading reference moved with it")
        }
        Event::EstimatorReset(j) => format!(
            "estimator reset: position jumped ({:.2}, {:.2}, {:.2}) m; the reference moved with it",
            j[0], j[1], j[2]
        ),
    }
}

/// The hover thrust measured in PX4's hold, beside PX4's `MPC_THR_HOVER` and the configured
/// value; a disagreement beyond `hover::DISAGREEMENT` is a WARNING.
fn hover_text(measured: f64, px4: Option<f64>, configured: Option<f64>) -> String {
    use crate::mavlink::px4::hover::{DISAGREEMENT, disagreement};
    let mut text = format!("hover thrust {measured:.3} measured in PX4's hold (ATTITUDE_TARGET), flown");
    for (name, v) in [("MPC_THR_HOVER", px4), ("thrust.hover_throttle", configured)] {
        if let Some(v) = v {
            let d = disagreement(measured, v);
            text += &format!("; {name} {v:.3} ({:+.0} %)", 100.0 * (v - measured) / measured);
            if d > DISAGREEMENT {
                text += &format!(
                    " WARNING: {name} is {:.0} % off PX4's own hover (set it, or fix the model's mass)",
                    100.0 * d
                );
            }
        }
    }
    text
}

/// The one-line live status.
pub fn status_line(r: &TickReport, st: &FlightStats, s: &LinkStats) -> String {
    let pos = r.state.map_or("no state".to_string(), |st| {
        let e = [st.x[0] - r.xref[0], st.x[1] - r.xref[1], st.x[2] - r.xref[2]];
        format!(
            "pos ({:.2},{:.2},{:.2}) err {:.2} m age {:.0} ms rtt {}",
            st.x[0],
            st.x[1],
            st.x[2],
            (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt(),
            (r.t - st.t) * 1e3,
            if r.round_trip.is_finite() { format!("{:.0} ms", r.round_trip * 1e3) } else { "-".into() }
        )
    });
    let sp = match (r.setpoint, r.setpoint_kind) {
        (Some(sp), SetpointKind::Level) => format!("level thr {:.3}", sp.thrust),
        (Some(sp), _) => {
            format!("thr {:.3} rates ({:.2},{:.2},{:.2})", sp.thrust, sp.rates[0], sp.rates[1], sp.rates[2])
        }
        (None, _) => "-".to_string(),
    };
    format!(
        "t {:.1} s | {} {} {} | {pos} | {sp} | wind {:.2} m/s {} tau {:.2} s | feedback {:.0} us prepare {:.0} us | sent {} miss {} cut {} fb {} | loss {:.1} % drop other {} unsigned {} badsig {}",
        r.t,
        r.mode.map_or("-", |m| m.name()),
        if r.armed { "armed" } else { "disarmed" },
        r.phase.name(),
        r.preview_w0,
        preview_name(r.preview),
        r.tau,
        r.solve_us,
        r.prepare_us,
        st.setpoints_sent,
        st.deadline_misses,
        st.deadline_cuts,
        st.fallback_ticks,
        100.0 * r.link_loss,
        s.other_system,
        s.unsigned,
        s.bad_signature
    )
}

/// The end-of-flight counters, the flight's and the link's, on one line.
pub fn summary(st: &FlightStats, s: &LinkStats, pitot_rejects: u64) -> String {
    format!(
        "ticks {}, setpoints {}, in control {}, solver failures {}, stale {}, fallback {}, handovers {}, degraded preview {}, deadline misses {}, deadline cuts {}, deadline hand-overs {}, round-trip hand-overs {}, late ticks {}, rejected acks {}, pitot source rejects {}, estimator resets {} (yaw {}), EKF2 flags bad {}, ground station texts {} (dropped {}); link: frames {} accepted {} other_system {} before_autopilot {} unsigned {} bad_signature {} unparsable {} io_errors {} connections {} sent {}",
        st.ticks,
        st.setpoints_sent,
        st.in_control_ticks,
        st.solver_failures,
        st.stale_ticks,
        st.fallback_ticks,
        st.handovers,
        st.degraded_preview_ticks,
        st.deadline_misses,
        st.deadline_cuts,
        st.deadline_handovers,
        st.latency_handovers,
        st.late_ticks,
        st.rejected_acks,
        pitot_rejects,
        st.estimator_resets,
        st.heading_resets,
        st.estimator_flag_ticks,
        st.gcs_texts,
        st.gcs_texts_dropped,
        s.frames,
        s.accepted,
        s.other_system,
        s.before_autopilot,
        s.unsigned,
        s.bad_signature,
        s.unparsable,
        s.io_errors,
        s.connections,
        s.sent
    )
}
