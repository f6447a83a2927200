//! What the receive thread leaves for the control loop: the latest telemetry, the pitot queue,
//! the autopilot's mode and arming state, and the command acknowledgements.
//!
//! The link's handler calls [`Inbox::on_message`] for every admitted message (already filtered
//! to the autopilot's ids); the loop locks the inbox once per tick, copies what it needs and
//! drains the pitot queue. Fixed-size storage only: nothing here allocates after creation.

use super::estimate::Telemetry;
use super::offboard::AutopilotView;
use super::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use crate::wind::PushSource;
use ::mavlink::MavHeader;
use ::mavlink::dialects::common::MavMessage;

/// PX4's hover throttle parameter.
pub const HOVER_PARAM: &str = "MPC_THR_HOVER";

/// Acknowledgements kept between two ticks (older ones are overwritten).
pub const ACK_RING: usize = 16;

/// One `COMMAND_ACK`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ack {
    pub command: u32,
    /// `MAV_RESULT`.
    pub result: u8,
    /// Whom it answers (`target_system`, `target_component`; MAVLink 2 extensions, 0 when the
    /// frame had none). PX4 sends every ack on every link with these set to the requester.
    pub target: (u8, u8),
}

impl Ack {
    /// The ack answers a request of `own` (system, component): addressed to it, or to nobody in
    /// particular (a MAVLink 1 ack or an autopilot that leaves the target empty).
    pub fn is_for(&self, own: (u8, u8)) -> bool {
        self.target == own || self.target == (0, 0)
    }
}

/// The autopilot's frame sequence numbers: loss, duplicates and reordering, from the MAVLink
/// header's `sequence` (one counter per sending link; PX4 increments it for every frame).
///
/// A frame `d = seq - last` (mod 256) ahead, `1 <= d <= 128`, is new and `d - 1` frames were lost;
/// `d = 0` is a duplicate; a frame behind (`d > 128`) arrived late, after a newer one: it is not
/// new, and the loss counted for it is taken back. A gap of more than 128 frames in a row (a few
/// seconds at PX4's rates) reads as late frames: the loss figure is a lower bound then.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sequence {
    last: Option<u8>,
    pub received: u64,
    pub lost: u64,
    pub duplicates: u64,
    pub late: u64,
}

/// How a frame relates to the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    New,
    Duplicate,
    Late,
}

impl Sequence {
    pub fn observe(&mut self, seq: u8) -> Order {
        self.received += 1;
        let Some(last) = self.last else {
            self.last = Some(seq);
            return Order::New;
        };
        match seq.wrapping_sub(last) {
            0 => {
                self.duplicates += 1;
                Order::Duplicate
            }
            d @ 1..=128 => {
                self.lost += u64::from(d - 1);
                self.last = Some(seq);
                Order::New
            }
            _ => {
                self.late += 1;
                self.lost = self.lost.saturating_sub(1);
                Order::Late
            }
        }
    }

    /// Lost frames over those sent (received and lost), 0 before any frame.
    pub fn loss(&self) -> f64 {
        let new = self.received - self.duplicates;
        let sent = new + self.lost;
        if sent == 0 { 0.0 } else { self.lost as f64 / sent as f64 }
    }
}

/// Telemetry messages whose arrival the loop tracks (for the interval requests).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Arrivals {
    pub odometry: u64,
    pub local_position: u64,
    pub attitude: u64,
    pub scaled_pressure: u64,
}

/// The receive side's shared state.
#[derive(Debug, Clone)]
pub struct Inbox {
    pub telemetry: Telemetry,
    pub pitot: PushSource,
    pub autopilot: Option<AutopilotView>,
    pub arrivals: Arrivals,
    /// PX4's `MPC_THR_HOVER`, once a `PARAM_VALUE` carried it.
    pub hover_throttle: Option<f64>,
    /// Readings a pitot source on the companion (the DLVR on I2C) rejected: stale, fault or
    /// out-of-range frames, failed bus reads ([`super::flight::spawn_pitot_reader`]).
    pub pitot_source_rejects: u64,
    /// The autopilot's sequence numbers (loss, duplicates, late frames).
    pub sequence: Sequence,
    /// Heartbeats dropped because they were duplicates or arrived after a newer frame (their
    /// mode could be older than the one shown).
    pub stale_heartbeats: u64,
    acks: [Ack; ACK_RING],
    acks_total: u64,
}

impl Inbox {
    pub fn new(pitot_capacity: usize) -> Inbox {
        Inbox {
            telemetry: Telemetry::default(),
            pitot: PushSource::with_capacity(pitot_capacity),
            autopilot: None,
            arrivals: Arrivals::default(),
            hover_throttle: None,
            pitot_source_rejects: 0,
            sequence: Sequence::default(),
            stale_heartbeats: 0,
            acks: [Ack::default(); ACK_RING],
            acks_total: 0,
        }
    }

    /// Acknowledgements received after the first `seen` (at most [`ACK_RING`]), and the new total.
    pub fn acks_since(&self, seen: u64, out: &mut [Ack; ACK_RING]) -> (usize, u64) {
        let new = (self.acks_total - seen.min(self.acks_total)).min(ACK_RING as u64) as usize;
        for (k, slot) in out.iter_mut().take(new).enumerate() {
            let idx = (self.acks_total - new as u64 + k as u64) as usize % ACK_RING;
            *slot = self.acks[idx];
        }
        (new, self.acks_total)
    }

    /// One admitted message received at `t_rx`.
    pub fn on_message(&mut self, header: &MavHeader, msg: &MavMessage, t_rx: f64) {
        let order = self.sequence.observe(header.sequence);
        if let Some(a) = &mut self.autopilot {
            // Any admitted frame proves the autopilot alive, not the 1 Hz heartbeat alone.
            a.seen_t = a.seen_t.max(t_rx);
        }
        match msg {
            MavMessage::HEARTBEAT(_) if order != Order::New => self.stale_heartbeats += 1,
            MavMessage::HEARTBEAT(h) => {
                let base = h.base_mode.bits();
                let mode = if base & MODE_FLAG_CUSTOM_MODE_ENABLED != 0 {
                    Px4Mode::from_custom_mode(h.custom_mode)
                } else {
                    Px4Mode { main: 0, sub: 0 }
                };
                self.autopilot = Some(AutopilotView {
                    mode,
                    armed: base & MODE_FLAG_SAFETY_ARMED != 0,
                    heartbeat_t: t_rx,
                    seen_t: t_rx,
                });
            }
            MavMessage::COMMAND_ACK(a) => {
                self.acks[(self.acks_total % ACK_RING as u64) as usize] = Ack {
                    command: a.command as u32,
                    result: a.result as u8,
                    target: (a.target_system, a.target_component),
                };
                self.acks_total += 1;
            }
            MavMessage::ODOMETRY(o) => {
                let _ = self.telemetry.on_odometry(
                    o.time_usec,
                    o.frame_id as u8,
                    o.child_frame_id as u8,
                    [o.x, o.y, o.z],
                    o.q,
                    [o.vx, o.vy, o.vz],
                    [o.rollspeed, o.pitchspeed, o.yawspeed],
                    t_rx,
                );
                self.arrivals.odometry += 1;
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let _ = self.telemetry.on_local_position(p.time_boot_ms, [p.x, p.y, p.z], [p.vx, p.vy, p.vz], t_rx);
                self.arrivals.local_position += 1;
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                let _ = self.telemetry.on_attitude_quaternion(
                    a.time_boot_ms,
                    [a.q1, a.q2, a.q3, a.q4],
                    [a.rollspeed, a.pitchspeed, a.yawspeed],
                    t_rx,
                );
                self.arrivals.attitude += 1;
            }
            MavMessage::SCALED_PRESSURE(p) => {
                let t = self.telemetry.clock.observe(f64::from(p.time_boot_ms) * 1e-3, t_rx);
                self.pitot.push_press_diff_hpa(t, f64::from(p.press_diff));
                self.arrivals.scaled_pressure += 1;
            }
            MavMessage::PARAM_VALUE(p) => {
                let v = f64::from(p.param_value);
                if p.param_id.to_str().is_ok_and(|id| id == HOVER_PARAM) && v > 0.0 && v < 1.0 {
                    self.hover_throttle = Some(v);
                }
            }
            _ => {}
        }
    }
}
