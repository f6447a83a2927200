//! What the receive thread leaves for the control loop: the latest telemetry, the pitot queue,
//! the autopilot's mode and arming state, and the command acknowledgements.
//!
//! The link's handler calls [`Inbox::on_message`] for every admitted message (already filtered
//! to the autopilot's ids); the loop locks the inbox once per tick, copies what it needs and
//! drains the pitot queue. Fixed-size storage only: nothing here allocates after creation.

use crate::mavlink::px4::estimate::StateStreams;
use crate::mavlink::px4::offboard::AutopilotView;
use crate::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use crate::wind::PushSource;
use ::mavlink::MavHeader;
use ::mavlink::dialects::common::MavMessage;

/// PX4's hover throttle parameter.
pub const HOVER_PARAM: &str = "MPC_THR_HOVER";
/// PX4's differential-pressure zero offset (Pa), read when `telemetry.pitot_offset_from_px4`.
pub const DPRES_OFF_PARAM: &str = "SENS_DPRES_OFF";

/// Acknowledgements kept between two ticks (older ones are overwritten).
pub const ACK_RING: usize = 16;

/// The last `N` items of a kind the inbox received, with their running count: a reader that
/// keeps the count it has seen takes only the new ones ([`Ring::since`]). Allocation-free;
/// items older than the last `N` are overwritten.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ring<T, const N: usize> {
    items: [T; N],
    total: u64,
}

impl<T: Copy + Default, const N: usize> Default for Ring<T, N> {
    fn default() -> Self {
        Ring { items: [T::default(); N], total: 0 }
    }
}

impl<T: Copy, const N: usize> Ring<T, N> {
    /// Keeps `item` (the oldest is overwritten once full).
    pub fn push(&mut self, item: T) {
        self.items[(self.total % N as u64) as usize] = item;
        self.total += 1;
    }

    /// The items received after the first `seen` (at most `N`, oldest first) and the new total.
    pub fn since(&self, seen: u64, out: &mut [T; N]) -> (usize, u64) {
        let new = (self.total - seen.min(self.total)).min(N as u64) as usize;
        for (k, slot) in out.iter_mut().take(new).enumerate() {
            *slot = self.items[((self.total - new as u64 + k as u64) % N as u64) as usize];
        }
        (new, self.total)
    }
}

/// One `COMMAND_ACK`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ack {
    /// The command it answers (`MAV_CMD`).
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
/// new, and the loss counted for it is taken back. A gap of more than 128 frames in a row, or a
/// counter that restarted (the autopilot rebooted, a new connection), reads as late frames:
/// after [`RESYNC`] of them in a row the counter is followed from there.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sequence {
    last: Option<u8>,
    late_run: u32,
    /// Frames counted.
    pub received: u64,
    /// Frames missing from the sequence.
    pub lost: u64,
    /// Frames seen twice.
    pub duplicates: u64,
    /// Frames behind the newest.
    pub late: u64,
}

/// `SCALED_PRESSURE.press_diff` as PX4 sends it, made into readings.
///
/// PX4 sends `SCALED_PRESSURE` whenever the baro *or* the differential-pressure topic updates,
/// stamped with the baro's time (`streams/SCALED_PRESSURE.hpp`): the same `press_diff` repeats
/// under new stamps (each baro update), and two readings can share one stamp. So a value equal to
/// the last one is a repeat and dropped (a real reading that happens to equal the last one is
/// lost too: the filter holds the value anyway), and each new reading is stamped with its own
/// arrival (our clock), the nearest to when the differential-pressure sample really came in; the
/// message's stamp still feeds the clock map. The effective pitot rate is the lower of the
/// sensor's update rate in PX4 and the stream's rate (`telemetry.pitot_rate_hz`): `readings`
/// over the flight time says it. `press_diff` is raw (PX4 subtracts `SENS_DPRES_OFF` only for
/// its own airspeed): the zero offset is the configured one, or the mean of the readings while
/// the vehicle is disarmed (tared on the ground), frozen at arming.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PitotIn {
    last: Option<u32>,
    /// Which message the readings may come from (the flight's `telemetry.pitot`).
    pub wanted: PitotWanted,
    /// The message the readings come from, once chosen.
    pub wire: Option<PitotWire>,
    /// When the first `HIGHRES_IMU` with a differential pressure arrived (`auto`).
    first_highres: Option<f64>,
    /// Pa, the configured zero offset (`telemetry.pitot_offset_pa`).
    pub configured_offset: Option<f64>,
    /// `SENS_DPRES_OFF` is wanted (`telemetry.pitot_offset_from_px4`): only then does a
    /// `PARAM_VALUE` of it (a ground station's parameter download shows it too) set the offset.
    pub px4_offset_wanted: bool,
    /// Pa, PX4's `SENS_DPRES_OFF`, once it arrived (wanted).
    pub px4_offset: Option<f64>,
    tare_sum: f64,
    /// Readings averaged into the tare (disarmed).
    pub tare_n: u64,
    /// New readings queued.
    pub readings: u64,
    /// Messages whose `press_diff` repeated the last one (dropped).
    pub repeats: u64,
}

impl PitotIn {
    /// Pa, the offset in use.
    pub fn offset(&self) -> f64 {
        self.configured_offset.or(self.px4_offset).unwrap_or(if self.tare_n > 0 {
            self.tare_sum / self.tare_n as f64
        } else {
            0.0
        })
    }

    /// One `press_diff` (hPa) received at `t_rx` while the vehicle is `armed` (`None`: not
    /// known yet); the reading to queue `(t, Pa)`, or `None` for a repeat.
    pub fn reading(&mut self, press_diff_hpa: f32, t_rx: f64, armed: Option<bool>) -> Option<(f64, f64)> {
        if !press_diff_hpa.is_finite() {
            return None;
        }
        if self.last == Some(press_diff_hpa.to_bits()) {
            self.repeats += 1;
            return None;
        }
        self.last = Some(press_diff_hpa.to_bits());
        let pa = f64::from(press_diff_hpa) * 100.0;
        if self.configured_offset.is_none() && self.px4_offset.is_none() && armed == Some(false) {
            self.tare_sum += pa;
            self.tare_n += 1;
        }
        self.readings += 1;
        Some((t_rx, pa - self.offset()))
    }
}

/// s: under `telemetry.pitot = "auto"`, a `SCALED_PRESSURE` that has not come this long after
/// the first `HIGHRES_IMU` with a differential pressure will not come (the autopilot refused the
/// stream, as stock PX4 v1.12 does), and `HIGHRES_IMU` is read.
pub const PITOT_AUTO_WAIT: f64 = 2.0;

/// The message the pitot readings come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PitotWire {
    /// `SCALED_PRESSURE.press_diff`.
    ScaledPressure,
    /// `HIGHRES_IMU.diff_pressure`.
    HighresImu,
}

/// Which of PX4's messages the pitot readings may come from: the flight's `telemetry.pitot` as
/// PX4's side sees it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum PitotWanted {
    /// `SCALED_PRESSURE` when PX4 sends it, else `HIGHRES_IMU` [`PITOT_AUTO_WAIT`] after its first
    /// differential pressure.
    #[default]
    Auto,
    /// This message only.
    Only(PitotWire),
    /// None of PX4's (the pitot is on the companion's bus, or there is none).
    NotFromPx4,
}

impl PitotWire {
    /// The message's name.
    pub fn name(self) -> &'static str {
        match self {
            PitotWire::ScaledPressure => "SCALED_PRESSURE.press_diff (hPa)",
            PitotWire::HighresImu => "HIGHRES_IMU.diff_pressure (Pa, as PX4 v1.12 sends it)",
        }
    }
}

impl PitotIn {
    /// Whether a message of `wire` at `t_rx` feeds the pitot (choosing the wire under `auto`).
    pub fn takes(&mut self, wire: PitotWire, t_rx: f64) -> bool {
        if let Some(w) = self.wire {
            return w == wire;
        }
        let choose = match (self.wanted, wire) {
            (PitotWanted::Only(w), _) => w == wire,
            (PitotWanted::Auto, PitotWire::ScaledPressure) => true,
            (PitotWanted::Auto, PitotWire::HighresImu) => {
                let first = *self.first_highres.get_or_insert(t_rx);
                t_rx - first >= PITOT_AUTO_WAIT
            }
            (PitotWanted::NotFromPx4, _) => false,
        };
        if choose {
            self.wire = Some(wire);
        }
        choose
    }
}

/// Late frames in a row after which the counter is taken to have restarted.
pub const RESYNC: u32 = 8;

/// How a frame relates to the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// The next frame (or after a gap).
    New,
    /// The same sequence number again.
    Duplicate,
    /// Behind the newest.
    Late,
}

impl Sequence {
    /// Where the frame numbered `seq` stands, counted.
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
                self.late_run = 0;
                Order::New
            }
            _ if self.late_run + 1 >= RESYNC => {
                self.late_run = 0;
                self.last = Some(seq);
                Order::New
            }
            _ => {
                self.late += 1;
                self.late_run += 1;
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

/// StateStreams messages whose arrival the loop tracks (for the interval requests).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Arrivals {
    /// ODOMETRY samples.
    pub odometry: u64,
    /// LOCAL_POSITION_NED samples.
    pub local_position: u64,
    /// ATTITUDE_QUATERNION samples.
    pub attitude: u64,
    /// SCALED_PRESSURE samples.
    pub scaled_pressure: u64,
    /// HIGHRES_IMU samples.
    pub highres_imu: u64,
}

/// The receive side's shared state.
#[derive(Debug, Clone)]
pub struct Inbox {
    /// The state's messages as they arrived.
    pub telemetry: StateStreams,
    /// The pitot's readings, queued for the loop.
    pub pitot: PushSource,
    /// What the autopilot's heartbeat says (`None`: not heard).
    pub autopilot: Option<AutopilotView>,
    /// How many of each telemetry message arrived.
    pub arrivals: Arrivals,
    /// PX4's `MPC_THR_HOVER`, once a `PARAM_VALUE` carried it.
    pub hover_throttle: Option<f64>,
    /// Readings a pitot source on the companion (the DLVR on I2C) rejected: stale, fault or
    /// out-of-range frames, failed bus reads ([`crate::mavlink::flight::spawn_pitot_reader`]).
    pub pitot_source_rejects: u64,
    /// The autopilot's sequence numbers (loss, duplicates, late frames).
    pub sequence: Sequence,
    /// The pitot as PX4 sends it (see [`PitotIn`]).
    pub pitot_in: PitotIn,
    /// Heartbeats dropped because they were duplicates or arrived after a newer frame (their
    /// mode could be older than the one shown).
    pub stale_heartbeats: u64,
    /// `TIMESYNC` answers (`tc1 != 0`), for the round trip ([`crate::mavlink::px4::round_trip`]).
    pub timesync: crate::mavlink::px4::round_trip::Replies,
    /// PX4's parameters of the pre-flight check ([`super::preflight`]).
    pub px4_params: super::preflight::Px4Params,
    /// What PX4 says of the vehicle: landed state, EKF2's flags ([`super::state`]).
    pub px4: super::state::Px4State,
    /// PX4's hover thrust while it holds the vehicle ([`super::hover`]).
    pub hover: super::hover::HoverThrust,
    acks: Ring<Ack, ACK_RING>,
    /// The last `SCALED_PRESSURE` stamp fed to the clock map (ms).
    baro_stamp: Option<u32>,
}

impl Inbox {
    /// An empty inbox whose pitot queue holds `pitot_capacity` readings.
    pub fn new(pitot_capacity: usize) -> Inbox {
        Inbox {
            telemetry: StateStreams::default(),
            pitot: PushSource::with_capacity(pitot_capacity),
            autopilot: None,
            arrivals: Arrivals::default(),
            hover_throttle: None,
            pitot_source_rejects: 0,
            sequence: Sequence::default(),
            pitot_in: PitotIn::default(),
            stale_heartbeats: 0,
            timesync: Default::default(),
            px4_params: Default::default(),
            px4: Default::default(),
            hover: Default::default(),
            acks: Ring::default(),
            baro_stamp: None,
        }
    }

    /// Acknowledgements received after the first `seen` (at most [`ACK_RING`]), and the new total.
    pub fn acks_since(&self, seen: u64, out: &mut [Ack; ACK_RING]) -> (usize, u64) {
        self.acks.since(seen, out)
    }

    /// The newest velocity estimate (NED), from ODOMETRY or LOCAL_POSITION_NED.
    fn velocity(&self) -> Option<[f64; 3]> {
        let odo = self.telemetry.odometry.map(|(pv, _)| pv);
        match (odo, self.telemetry.local_position) {
            (Some(a), Some(b)) => Some(if a.t >= b.t { a.value.v } else { b.value.v }),
            (a, b) => a.or(b).map(|s| s.value.v),
        }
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
                self.acks.push(Ack {
                    command: a.command as u32,
                    result: a.result as u8,
                    target: (a.target_system, a.target_component),
                });
            }
            MavMessage::TIMESYNC(t) if t.tc1 != 0 => {
                if let Some(r) =
                    crate::mavlink::px4::round_trip::Reply::received(t.ts1, (t.target_system, t.target_component), t_rx)
                {
                    self.timesync.push(r);
                }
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
                    o.reset_counter,
                    o.pose_covariance[0].max(o.pose_covariance[6]).max(o.pose_covariance[11]),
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
                // The stamp is the baro's, not the message's: PX4 sends SCALED_PRESSURE on each
                // differential-pressure update too, under the last baro stamp, which stalls with
                // the baro. It is not the reading's time, and it feeds the clock map only when it
                // changed (a stamp repeated while a stalled baro's falls a second behind the
                // state's would read as the autopilot's reboot; a changed one is as fresh as the
                // state's, and keeps the map's offset when the state's stamps arrive late).
                if self.baro_stamp != Some(p.time_boot_ms) {
                    self.baro_stamp = Some(p.time_boot_ms);
                    self.telemetry.clock.observe(f64::from(p.time_boot_ms) * 1e-3, t_rx);
                }
                let armed = self.autopilot.map(|a| a.armed);
                if p.press_diff.is_finite()
                    && self.pitot_in.takes(PitotWire::ScaledPressure, t_rx)
                    && let Some((t, pa)) = self.pitot_in.reading(p.press_diff, t_rx, armed)
                {
                    self.pitot.push_pa(t, pa);
                }
                self.arrivals.scaled_pressure += 1;
            }
            MavMessage::HIGHRES_IMU(h) => {
                // Bit 10: a new differential pressure (PX4 sets it when its topic updated).
                let fresh = h.fields_updated.bits() & (1 << 10) != 0;
                let armed = self.autopilot.map(|a| a.armed);
                if fresh
                    && h.diff_pressure.is_finite()
                    && self.pitot_in.takes(PitotWire::HighresImu, t_rx)
                    && let Some((t, pa)) = self.pitot_in.reading(h.diff_pressure / 100.0, t_rx, armed)
                {
                    self.pitot.push_pa(t, pa);
                }
                self.arrivals.highres_imu += 1;
            }
            MavMessage::PARAM_VALUE(p) => {
                let v = f64::from(p.param_value);
                let id = p.param_id.to_str().unwrap_or("");
                if id == HOVER_PARAM && v > 0.0 && v < 1.0 {
                    self.hover_throttle = Some(v);
                }
                if id == DPRES_OFF_PARAM && self.pitot_in.px4_offset_wanted && v.is_finite() {
                    self.pitot_in.px4_offset = Some(v);
                }
                self.px4_params.on_value(p);
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.px4.landed = Some((super::state::Landed::from_mavlink(e.landed_state), t_rx));
            }
            MavMessage::ESTIMATOR_STATUS(e) => self.px4.estimator = Some((e.flags.bits(), t_rx)),
            MavMessage::ATTITUDE_TARGET(a) => {
                let thrust = f64::from(a.thrust);
                self.px4.attitude_target = Some((thrust, t_rx));
                let flying = self.autopilot.is_some_and(|ap| self.px4.flying_itself(t_rx, ap.mode, ap.armed));
                if flying && self.velocity().is_some_and(super::hover::steady) {
                    self.hover.push(t_rx, thrust);
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ::mavlink::dialects::common::{
        COMMAND_ACK_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavModeFlag, MavResult,
        MavState, MavType,
    };

    fn header(sequence: u8) -> MavHeader {
        MavHeader { system_id: 1, component_id: 1, sequence }
    }

    fn heartbeat(mode: Px4Mode) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::from_bits_truncate(MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_SAFETY_ARMED),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn position(time_boot_ms: u32, x: f32) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms, x, ..Default::default() })
    }

    #[test]
    fn loss_comes_from_sequence_numbers_across_the_wrap_and_late_frames_are_not_loss() {
        let mut s = Sequence::default();
        // 1000 frames sent, every third lost, across three wraps of the 8-bit counter.
        for k in 0..1000u32 {
            if k % 3 != 1 {
                assert_eq!(s.observe(k as u8), Order::New);
            }
        }
        assert!((s.loss() - 333.0 / 999.0).abs() < 1e-3, "loss {}", s.loss());
        // A duplicate, then a late frame: neither new, and the late one is not lost any more.
        let lost = s.lost;
        assert_eq!(s.observe(999u32 as u8), Order::Duplicate);
        assert_eq!(s.observe(997u32 as u8), Order::Late);
        assert_eq!(s.lost, lost - 1);
        // A restarted counter is followed after RESYNC frames.
        for k in 0..RESYNC {
            s.observe(100 + k as u8);
        }
        assert_eq!(s.observe(100 + RESYNC as u8), Order::New);
    }

    #[test]
    fn an_old_heartbeat_or_telemetry_sample_never_overwrites_a_newer_one() {
        let mut ib = Inbox::new(16);
        ib.on_message(&header(10), &heartbeat(Px4Mode::OFFBOARD), 1.0);
        ib.on_message(&header(12), &heartbeat(Px4Mode::HOLD), 2.0);
        // The OFFBOARD heartbeat again, delayed on the link (sequence 11, behind 12).
        ib.on_message(&header(11), &heartbeat(Px4Mode::OFFBOARD), 2.1);
        ib.on_message(&header(12), &heartbeat(Px4Mode::OFFBOARD), 2.2);
        let a = ib.autopilot.unwrap();
        assert_eq!((a.mode, a.heartbeat_t), (Px4Mode::HOLD, 2.0));
        assert_eq!(ib.stale_heartbeats, 2);
        // Any later frame keeps it alive.
        ib.on_message(&header(13), &position(3000, 1.0), 3.0);
        assert_eq!(ib.autopilot.unwrap().seen_t, 3.0);
        // Position samples: a reordered older one and a duplicate leave the newest in place.
        ib.on_message(&header(14), &position(2990, 5.0), 3.01);
        ib.on_message(&header(15), &position(3000, 6.0), 3.02);
        assert_eq!(ib.telemetry.local_position.unwrap().value.p[0], 1.0);
        assert_eq!(ib.telemetry.out_of_order, 2);
        ib.on_message(&header(16), &position(3020, 7.0), 3.03);
        assert_eq!(ib.telemetry.local_position.unwrap().value.p[0], 7.0);
        // An autopilot restart (its clock back to 0) is taken, not refused for ever.
        ib.on_message(&header(17), &position(10, 8.0), 3.04);
        assert_eq!(ib.telemetry.local_position.unwrap().value.p[0], 8.0);
    }

    /// `auto`: SCALED_PRESSURE when it comes; else, PITOT_AUTO_WAIT after the first HIGHRES_IMU
    /// with a new differential pressure, HIGHRES_IMU's Pa (only the flagged ones); a forced
    /// source takes only its own message.
    #[test]
    fn the_pitot_source_is_chosen_from_what_the_autopilot_sends() {
        use ::mavlink::dialects::common::{HIGHRES_IMU_DATA, HighresImuUpdatedFlags, SCALED_PRESSURE_DATA};
        let highres = |pa: f32, fresh: bool| {
            MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                diff_pressure: pa,
                fields_updated: HighresImuUpdatedFlags::from_bits_truncate(if fresh { 0x400 } else { 0 }),
                ..Default::default()
            })
        };
        let scaled =
            |hpa: f32| MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA { press_diff: hpa, ..Default::default() });
        // Stock v1.12: HIGHRES_IMU only.
        let mut ib = Inbox::new(16);
        ib.pitot_in.wanted = PitotWanted::Auto;
        ib.on_message(&header(0), &highres(10.0, true), 0.0);
        ib.on_message(&header(1), &highres(11.0, true), 1.0);
        assert_eq!((ib.pitot_in.wire, ib.pitot_in.readings), (None, 0), "waits for SCALED_PRESSURE first");
        ib.on_message(&header(2), &highres(12.0, true), PITOT_AUTO_WAIT);
        ib.on_message(&header(3), &highres(12.5, false), PITOT_AUTO_WAIT + 0.1);
        ib.on_message(&header(4), &highres(13.0, true), PITOT_AUTO_WAIT + 0.2);
        assert_eq!(ib.pitot_in.wire, Some(PitotWire::HighresImu));
        assert_eq!(ib.pitot_in.readings, 2, "only the messages flagging a new differential pressure");
        ib.on_message(&header(5), &scaled(0.5), PITOT_AUTO_WAIT + 0.3);
        assert_eq!(ib.pitot_in.readings, 2, "chosen once");
        // A PX4 that sends SCALED_PRESSURE: it is taken, in hPa, and HIGHRES_IMU is not.
        let mut ib = Inbox::new(16);
        ib.pitot_in.wanted = PitotWanted::Auto;
        ib.on_message(&header(0), &highres(10.0, true), 0.0);
        ib.on_message(&header(1), &scaled(0.2), 0.5);
        ib.on_message(&header(2), &highres(30.0, true), 3.0);
        assert_eq!((ib.pitot_in.wire, ib.pitot_in.readings), (Some(PitotWire::ScaledPressure), 1));
        // Forced HIGHRES_IMU takes its first flagged message at once, in Pa.
        let mut ib = Inbox::new(16);
        ib.pitot_in.wanted = PitotWanted::Only(PitotWire::HighresImu);
        ib.pitot_in.configured_offset = Some(0.0);
        ib.on_message(&header(0), &scaled(0.2), 0.0);
        ib.on_message(&header(1), &highres(25.0, true), 0.1);
        assert_eq!((ib.pitot_in.wire, ib.pitot_in.readings), (Some(PitotWire::HighresImu), 1));
    }

    /// PX4's SCALED_PRESSURE: a new baro stamp with the old press_diff is a repeat; two new
    /// readings under one stamp are both kept, at their arrival; the zero offset is tared while
    /// disarmed and frozen at arming.
    #[test]
    fn scaled_pressure_is_deduplicated_stamped_at_arrival_and_tared_while_disarmed() {
        use ::mavlink::dialects::common::SCALED_PRESSURE_DATA;
        let sp = |time_boot_ms, press_diff| {
            MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA { time_boot_ms, press_diff, ..Default::default() })
        };
        let mut ib = Inbox::new(64);
        let mut disarmed = heartbeat(Px4Mode::POSITION);
        if let MavMessage::HEARTBEAT(h) = &mut disarmed {
            h.base_mode = MavModeFlag::from_bits_truncate(MODE_FLAG_CUSTOM_MODE_ENABLED);
        }
        let mut seq = 0u8;
        let mut feed = |ib: &mut Inbox, m: &MavMessage, t: f64| {
            seq = seq.wrapping_add(1);
            ib.on_message(&header(seq), m, t);
        };
        feed(&mut ib, &disarmed, 0.0);
        // On the ground: +0.02 and +0.04 hPa (a 3 Pa mean offset), each repeated under the next
        // baro stamps.
        for (k, dp) in [0.02f32, 0.02, 0.02, 0.04, 0.04].into_iter().enumerate() {
            feed(&mut ib, &sp(1000 + 10 * k as u32, dp), 1.0 + 0.01 * k as f64);
        }
        assert_eq!((ib.pitot_in.readings, ib.pitot_in.repeats, ib.pitot_in.tare_n), (2, 3, 2));
        assert!((ib.pitot_in.offset() - 3.0).abs() < 1e-4);
        // Armed: the tare is frozen; two readings sharing one baro stamp are both kept.
        feed(&mut ib, &heartbeat(Px4Mode::POSITION), 2.0);
        feed(&mut ib, &sp(2000, 0.50), 2.001);
        feed(&mut ib, &sp(2000, 0.53), 2.006);
        assert_eq!(ib.pitot_in.tare_n, 2);
        let mut got = Vec::new();
        while let Some(Ok(r)) = crate::wind::PressureSource::poll(&mut ib.pitot, 10.0) {
            got.push((r.t, r.dp_pa));
        }
        let last_two = &got[got.len() - 2..];
        assert_eq!(last_two[0].0, 2.001);
        assert_eq!(last_two[1].0, 2.006, "stamped at arrival, not the shared baro stamp");
        assert!((last_two[0].1 - 47.0).abs() < 1e-3 && (last_two[1].1 - 50.0).abs() < 1e-3, "{got:?}");
        // A configured offset wins over the tare.
        let mut p = PitotIn { configured_offset: Some(1.0), ..PitotIn::default() };
        assert_eq!(p.reading(0.02, 0.0, Some(false)).map(|r| r.1.round()), Some(1.0));
        assert_eq!(p.tare_n, 0);
    }

    /// The baro stalls (its stamp stays at 1 s) while the differential pressure and the state
    /// go on for 3 s: no clock restart, no reboot.
    #[test]
    fn a_stalled_baro_stamp_is_not_a_reboot() {
        use ::mavlink::dialects::common::SCALED_PRESSURE_DATA;
        let mut ib = Inbox::new(1024);
        ib.pitot_in.configured_offset = Some(0.0);
        for k in 0..300u32 {
            let t = 1.0 + 0.01 * f64::from(k);
            ib.on_message(&header((2 * k) as u8), &position(1000 + 10 * k, 0.0), t);
            let sp = SCALED_PRESSURE_DATA { time_boot_ms: 1000, press_diff: 0.01 * k as f32, ..Default::default() };
            ib.on_message(&header((2 * k + 1) as u8), &MavMessage::SCALED_PRESSURE(sp), t + 0.001);
        }
        assert_eq!(ib.telemetry.clock.resets(), 0, "a stalled baro stamp read as a restart");
        assert_eq!(ib.pitot_in.readings, 300);
    }

    #[test]
    fn sens_dpres_off_sets_the_offset_only_when_wanted_and_stops_the_tare() {
        use ::mavlink::dialects::common::{MavParamType, PARAM_VALUE_DATA};
        let value = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: 2.5,
            param_count: 1,
            param_index: 0,
            param_id: DPRES_OFF_PARAM.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let h = MavHeader { system_id: 1, component_id: 1, sequence: 0 };
        let mut ib = Inbox::new(16);
        // A ground station's parameter download shows it too: not wanted, not used.
        ib.on_message(&h, &value, 1.0);
        assert_eq!(ib.pitot_in.px4_offset, None);
        ib.pitot_in.px4_offset_wanted = true;
        ib.on_message(&MavHeader { sequence: 1, ..h }, &value, 1.1);
        assert_eq!((ib.pitot_in.px4_offset, ib.pitot_in.offset()), (Some(2.5), 2.5));
        // Disarmed readings no longer tare: 0.1 hPa = 10 Pa comes out as 7.5 Pa.
        assert_eq!(ib.pitot_in.reading(0.1, 2.0, Some(false)).map(|r| r.1), Some(10.000000149011612 - 2.5));
        assert_eq!(ib.pitot_in.tare_n, 0);
    }

    #[test]
    fn acks_carry_their_target_so_only_ours_count() {
        let mut ib = Inbox::new(16);
        let ack = |target_system, target_component| {
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_DO_SET_MODE,
                result: MavResult::MAV_RESULT_DENIED,
                target_system,
                target_component,
                ..Default::default()
            })
        };
        ib.on_message(&header(1), &ack(255, 190), 1.0);
        ib.on_message(&header(2), &ack(1, 191), 1.0);
        let mut out = [Ack::default(); ACK_RING];
        let (n, _) = ib.acks_since(0, &mut out);
        assert_eq!(n, 2);
        assert!(!out[0].is_for((1, 191)), "a ground station's refusal is not ours");
        assert!(out[1].is_for((1, 191)));
    }
}
