//! What QGroundControl sees of `fly`: its events as `STATUSTEXT` (a severity each, the text
//! prefixed `windmpc:`, at most 50 bytes), and its state as `NAMED_VALUE_FLOAT` at
//! [`VALUES_HZ`]: `wm_wind` (the previewed along-boom wind now, m/s), `wm_qp_us` (the feedback
//! step's time, us) and `wm_status` (the MPC's state: [`status_code`]). Both are broadcast (no
//! target): PX4 forwards them from the onboard link to the ground station's when the onboard
//! instance forwards (`MAV_x_FORWARD` 1; PX4 SITL's links all do).
//!
//! **One forwarded message per tick.** PX4 v1.12 hands a forwarded message to the ground
//! station's instance through a buffer that instance drains once per loop (1.5 ms at SITL's link
//! rate, longer on a loaded computer), and each drain resends the first message queued and marks
//! up to a whole `mavlink_message_t` of bytes read (`Mavlink::pass_message` and the main loop's
//! "pass messages from other UARTs" in `mavlink_main.cpp`): of two messages fly sends back to
//! back, QGroundControl gets the first. PX4 forwards every message fly sends without a target:
//! its HEARTBEAT (`MAV_HB_FORW_EN` 1 by default), its TIMESYNC (v1.12's has no target fields),
//! and these. So [`GroundStation::report`] sends at most one per tick and none on a tick that
//! already sent a heartbeat or a TIMESYNC; a text, which is lost when an earlier message still
//! waits in PX4's buffer, goes only after a tick that sent nothing PX4 forwards (a period, 33 ms
//! at 30 Hz, of margin for PX4's loop). A text waits in a queue of [`TEXT_QUEUE`]; texts go
//! first, then the value due longest.
//!
//! Sent from the control loop without allocating: each text is formatted into the message's own
//! 50-byte array (a longer one is cut).

use super::fifo::Fifo;
use super::report::TickReport;
use crate::mavlink::link::Link;
use crate::mavlink::px4::offboard::{Event, Why};
use crate::mavlink::px4::pitot_zero::PitotZero;
use ::mavlink::dialects::common::{MavMessage, MavSeverity, NAMED_VALUE_FLOAT_DATA, STATUSTEXT_DATA};
use std::io::Write;

/// Hz, each NAMED_VALUE_FLOAT's rate (QGroundControl's MAVLink inspector plots them).
pub const VALUES_HZ: f64 = 2.0;

/// The NAMED_VALUE_FLOATs, in the order they are sent.
pub const VALUE_NAMES: [&str; 3] = ["wm_wind", "wm_qp_us", "wm_status"];

/// Texts waiting for a tick of their own; one more is dropped (and counted).
pub const TEXT_QUEUE: usize = 8;

/// A STATUSTEXT's severity and its 50 bytes.
pub type Text = (MavSeverity, [u8; 50]);

/// The reporter's pace and its queue of texts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GroundStation {
    next_value: [f64; VALUE_NAMES.len()],
    queue: Fifo<Text, TEXT_QUEUE>,
    /// The last tick sent a message PX4 forwards.
    last_forwarded: bool,
    /// STATUSTEXTs sent.
    pub texts: u64,
    /// STATUSTEXTs dropped: the queue was full.
    pub texts_dropped: u64,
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
    /// One tick: the event's STATUSTEXT queued, then at most one message sent (the oldest text
    /// after a quiet tick, else the value due longest); none when `forwarded_sent` (this tick
    /// already sent a message PX4 forwards: see the module doc).
    pub fn report(&mut self, link: &Link, r: &TickReport, solver_status: &str, forwarded_sent: bool) {
        if let Some(text) = r.event.and_then(statustext)
            && !self.queue.push(text)
        {
            self.texts_dropped += 1;
        }
        let quiet_before = !self.last_forwarded;
        self.last_forwarded = forwarded_sent || self.send_one(link, r, solver_status, quiet_before);
    }

    /// The oldest text if the last tick sent nothing PX4 forwards (while a text waits after a
    /// tick that did, nothing: this tick stays quiet for it), else the value due longest;
    /// whether it sent one.
    fn send_one(&mut self, link: &Link, r: &TickReport, solver_status: &str, quiet_before: bool) -> bool {
        if !self.queue.is_empty() {
            if !quiet_before {
                return false;
            }
            let Some((severity, text)) = self.queue.pop() else { return false };
            self.texts += 1;
            let _ = link.send(&MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: text.into(),
                id: 0,
                chunk_seq: 0,
            }));
            return true;
        }
        let due = (0..VALUE_NAMES.len())
            .filter(|&i| r.t >= self.next_value[i])
            .min_by(|&a, &b| self.next_value[a].total_cmp(&self.next_value[b]));
        let Some(i) = due else { return false };
        self.next_value[i] = r.t + 1.0 / VALUES_HZ;
        self.values += 1;
        let value = match i {
            0 => r.preview_w0 as f32,
            1 if r.solve_us.is_finite() => r.solve_us as f32,
            1 => 0.0,
            _ => status_code(solver_status),
        };
        let _ = link.send(&MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: (r.t * 1e3) as u32,
            value,
            name: VALUE_NAMES[i].into(),
        }));
        true
    }
}

/// The STATUSTEXT of event `e`: its severity and text (`None`: not one a ground station needs).
pub fn statustext(e: Event) -> Option<Text> {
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
    Some((severity, text))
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

    fn text(&(severity, bytes): &Text) -> (MavSeverity, String) {
        (severity, String::from_utf8_lossy(&bytes).trim_end_matches('\0').to_string())
    }

    /// 10 s at 30 Hz: for the first 10 ticks an event each and a heartbeat each (the queue of 8
    /// fills: 2 texts dropped, counted), then an event every 7th tick and a heartbeat or a
    /// TIMESYNC every 15th: at most one message a tick, none beside those, a text only after a
    /// tick without one, the texts in order, each value at 2 Hz and never faster.
    #[test]
    fn one_forwarded_message_a_tick_texts_first_and_none_beside_a_heartbeat() {
        use crate::mavlink::link::{Accept, Gate, LinkOptions};
        let opts = LinkOptions { url: "mem:gcs".into(), own: (1, 191), accept: Accept::Any, signing: None };
        let link = Link::open(&opts, std::time::Instant::now(), |_, _, _| {}).unwrap();
        let mut gate = Gate::new(Accept::Any, None);
        let mut gcs = GroundStation::default();
        let (mut queued, mut texts, mut named) = (Vec::new(), Vec::new(), Vec::new());
        let mut frames = Vec::new();
        let mut last_forwarded = false;
        for k in 0..300 {
            let mut r = report();
            r.t = f64::from(k) / 30.0;
            let events =
                [Event::OffboardEntered, Event::HoverThrottle(0.5, true), Event::PitotZero(PitotZero::Unknown)];
            if k < 10 || k % 7 == 0 {
                r.event = Some(events[k as usize % 3]);
                queued.push(text(&statustext(events[k as usize % 3]).unwrap()).1);
            }
            let forwarded_sent = k < 10 || k % 15 == 14;
            gcs.report(&link, &r, "converged", forwarded_sent);
            frames.clear();
            link.take_sent(&mut frames);
            assert!(frames.len() <= usize::from(!forwarded_sent), "tick {k}: {} messages", frames.len());
            let before = last_forwarded;
            last_forwarded = forwarded_sent || !frames.is_empty();
            for f in &frames {
                gate.admit_datagram(f, |_, _, m| match m {
                    MavMessage::STATUSTEXT(s) => {
                        assert!(!before, "tick {k}: a text right after a forwarded message");
                        texts.push(s.text.to_str().unwrap_or("").trim_end_matches('\0').to_string())
                    }
                    MavMessage::NAMED_VALUE_FLOAT(v) => named.push((r.t, v.name.to_str().unwrap_or("").to_string())),
                    m => panic!("{m:?}"),
                });
            }
        }
        assert_eq!((gcs.texts_dropped, gcs.queue.is_empty()), (2, true), "{gcs:?}");
        let kept: Vec<&String> =
            queued.iter().enumerate().filter(|(i, _)| !(8..10).contains(i)).map(|(_, t)| t).collect();
        assert_eq!(texts.iter().collect::<Vec<_>>(), kept, "in order");
        for name in VALUE_NAMES {
            let t: Vec<f64> = named.iter().filter(|(_, n)| n == name).map(|(t, _)| *t).collect();
            assert!(t.len() >= 18, "{name}: {} values in 10 s", t.len());
            assert!(t.windows(2).all(|w| w[1] - w[0] >= 0.5 - 1e-9), "{name} faster than 2 Hz: {t:?}");
        }
    }

    #[test]
    fn events_map_to_severities_and_fit_the_50_bytes() {
        let (s, t) = text(&statustext(Event::OffboardEntered).unwrap());
        assert_eq!((s, t.as_str()), (MavSeverity::MAV_SEVERITY_NOTICE, "windmpc: in control (OFFBOARD)"));
        let (s, t) = text(&statustext(Event::PitotZero(PitotZero::Unknown)).unwrap());
        assert_eq!(s, MavSeverity::MAV_SEVERITY_WARNING);
        assert!(t.contains("no wind preview"), "{t}");
        let (s, _) = text(&statustext(Event::Preflight { warnings: 2, notes: 1, refused: true }).unwrap());
        assert_eq!(s, MavSeverity::MAV_SEVERITY_ERROR);
        let (s, t) = text(&statustext(Event::HandoverStarted(Why::CannotFly, Some(Px4Mode::HOLD))).unwrap());
        assert_eq!(s, MavSeverity::MAV_SEVERITY_ERROR);
        assert!(t.len() <= 50 && t.starts_with("windmpc: MPC cannot fly: handing over to AUTO"), "{t}");
        assert!(statustext(Event::AutopilotFound).is_none());
        assert_eq!(status_code("converged"), 0.0);
        assert_eq!(status_code("stale_state"), 3.0);
    }
}
