//! The soak: `fly`'s flight loop ([`Flight::tick`]) against the simulated vehicle
//! ([`SitlVehicle`], PX4 on MAVLink) for hours of simulated flight, in lockstep on one injected
//! clock over in-memory links (`mem:`), with faults switched on and off on a schedule.
//!
//! ```text
//! tick k, t = k Ts:  vehicle.pass(t)  -> its frames -> [message faults] -> [link faults] -> fly's link (t_rx = t)
//!                    flight.tick(t)   (the counting allocator on)
//!                    fly's frames     -> [link faults] -> the vehicle's link (t_rx = t)
//! ```
//!
//! The schedule repeats every [`CYCLE`] s of simulated time after [`START`] s of start-up (the
//! vehicle hovers in Hold, fly asks for MPC_THR_HOVER, streams, enters OFFBOARD); each fault has
//! its window in the cycle ([`SCHEDULE`]) and the rest is quiet:
//!
//! | fault | how | where |
//! | --- | --- | --- |
//! | pitot dropout, stuck, spikes | SCALED_PRESSURE dropped / its `press_diff` frozen / 300 Pa spikes on 5 % | the wire (message level) |
//! | state delay, loss | state messages held back 60 ms / dropped for 0.2 s every 5 s | the wire (message level) |
//! | EKF reset | the reported position jumps by 0.36 m (and back the next cycle), under fly's 0.5 m uncounted-jump rule: only ODOMETRY's `reset_counter`, which counts it, can make fly re-anchor | the wire (message level) |
//! | velocity glitch | the reported north velocity 3 m/s off for 0.2 s every 5 s: fly pushes back against the QP's bounds | the wire (message level) |
//! | frame loss, bursts, reordering | 20 % lost / 0.25 s lost every 5 s / 20 % held behind the next, both ways | `sitl::relay::FaultQueue` |
//! | solver overrun | 3 ticks in a row whose work clock says 1.2 x the deadline, every 5 s | fly's injected [`SteppedClock`] |
//! | autopilot reboot | once, after the soak's hours | `autopilot-reboot` in `SitlOptions::faults` |
//!
//! Asserted: no panic; no heap allocation inside `Flight::tick` after start-up (the count is
//! the test thread's, inside the call only); the process's live heap flat over the cycles; no
//! drift of the position RMSE (the mean of the last third of the cycles at most [`RMSE_DRIFT`]
//! times the first third's plus [`RMSE_FLOOR`], no cycle beyond twice the first third's plus
//! twice the floor; the RMSE leaves out the velocity glitch and 5 s after it); the QP
//! iterations' p99 (a count, not a wall time) within [`QP_P99`], over all feedback steps and over
//! the velocity glitch windows, where bounds are active (the p99 there must be above 0: in the
//! steady wind alone it is 0 and the bound could not fail); per fault window, the fallback,
//! stale and cut counts within the bounds the fault explains; fly in control from entry to the
//! reboot; the clock map's offset within [`OFFSET_BOUND`] of the vehicle's true boot offset, and
//! reset by the reboot, which fly logs as `AutopilotRebooted` (not a takeover); every fallback tick's log row names its reason (never `ok`), the log
//! complete (no row dropped). The figures are printed (`--nocapture`).
//!
//! Length: `WINDMPC_SOAK_HOURS` (default 2 h of simulated flight; CI runs the default). 24 h:
//!
//! ```text
//! WINDMPC_SOAK_HOURS=24 cargo test --release -p windmpc --test soak -- --nocapture
//! ```
#![cfg(feature = "simulator")]

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use windmpc_runtime::control::supervisor::MAX_QP_ITERATIONS;
use windmpc_runtime::mavlink::flight::config::FlyConfig;
use windmpc_runtime::mavlink::flight::log::{FlightLog, HEADER, LogQueue};
use windmpc_runtime::mavlink::flight::{self, Flight, SteppedClock};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::offboard::{Event, Phase};
use windmpc_runtime::wind::{Pipeline, PipelineConfig};
use windmpc_sim::sitl::link_faults::LinkSchedule;
use windmpc_sim::sitl::relay::{FaultQueue, Faults};
use windmpc_sim::sitl::{SitlOptions, SitlVehicle, WindChoice};

const TS: f64 = mpc_generated::generated::TS;

// ---- the counting allocator -------------------------------------------------------------

/// Counts the test thread's allocations while `COUNTING` is set (inside `Flight::tick`), and
/// every thread's live heap bytes.
struct Counting;

static LIVE_BYTES: AtomicI64 = AtomicI64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNTED: Cell<u64> = const { Cell::new(0) };
}

fn note_alloc(size: usize) {
    LIVE_BYTES.fetch_add(size as i64, Ordering::Relaxed);
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = COUNTED.try_with(|n| n.set(n.get() + 1));
        }
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_alloc(new_size);
        LIVE_BYTES.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE_BYTES.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Runs `f` with the test thread's allocations counted: (its result, the allocations).
fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = COUNTED.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    let out = f();
    COUNTING.with(|c| c.set(false));
    (out, COUNTED.with(Cell::get) - before)
}

// ---- the schedule --------------------------------------------------------------------------

/// s of simulated time before the schedule starts (start-up: offboard is entered at about 2 s).
const START: f64 = 20.0;
/// s, the schedule's period; also the RMSE window.
const CYCLE: f64 = 600.0;
/// s after a fault window in which what it caused is still counted as its.
const TAIL: f64 = 1.0;
/// The mean RMSE of the last third of the cycles within this factor of the first third's (the
/// schedule and the wind repeat, so a controller or estimator that drifts shows), plus
/// [`RMSE_FLOOR`]: the offset-free MPC holds a few mm, where one cycle's faults move the RMSE by
/// a fifth (measured on s500: 0.0061-0.0085 m per cycle, thirds 0.0074 / 0.0068 / 0.0074 m).
const RMSE_DRIFT: f64 = 1.25;
/// m, the absolute allowance beside [`RMSE_DRIFT`], and (doubled) beside twice the first
/// third's mean for any single cycle.
const RMSE_FLOOR: f64 = 0.002;
/// The QP iterations' p99 over the soak's feedback steps (a quarter of the solver's cap; the
/// measured p99 is printed).
const QP_P99: usize = MAX_QP_ITERATIONS / 4;
/// s, the clock map's offset stays within this of the true one (the vehicle's boot time on the
/// lockstep clock); the smallest latency of stamped messages is what it measures.
const OFFSET_BOUND: f64 = 0.03;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    PitotDropout,
    PitotStuck,
    PitotSpikes,
    StateDelay,
    StateLoss,
    EkfReset,
    FrameLoss,
    FrameBursts,
    Reordering,
    SolverOverrun,
    VelocityGlitch,
}

const FAULTS: [Fault; 11] = [
    Fault::PitotDropout,
    Fault::PitotStuck,
    Fault::PitotSpikes,
    Fault::StateDelay,
    Fault::StateLoss,
    Fault::EkfReset,
    Fault::FrameLoss,
    Fault::FrameBursts,
    Fault::Reordering,
    Fault::SolverOverrun,
    Fault::VelocityGlitch,
];

/// (fault, start in the cycle, length), s.
const SCHEDULE: [(Fault, f64, f64); 11] = [
    (Fault::PitotDropout, 30.0, 20.0),
    (Fault::PitotStuck, 70.0, 20.0),
    (Fault::PitotSpikes, 110.0, 20.0),
    (Fault::StateDelay, 150.0, 20.0),
    (Fault::StateLoss, 190.0, 20.0),
    (Fault::EkfReset, 230.0, 20.0),
    (Fault::FrameLoss, 270.0, 20.0),
    (Fault::FrameBursts, 310.0, 20.0),
    (Fault::Reordering, 350.0, 20.0),
    (Fault::SolverOverrun, 390.0, 20.0),
    (Fault::VelocityGlitch, 430.0, 20.0),
];

/// s, state messages held back during `StateDelay`: 60 ms, or less where the lockstep's ticks
/// would make it reach fly's state timeout (a held message comes out at the first tick after
/// its due time, up to a period later, and its age is then read up to a period after that: at
/// 20 Hz a 60 ms delay is 100 ms old when read, stale by fly's 0.1 s rule). Flown, not stale.
fn state_delay() -> f64 {
    let timeout = windmpc_runtime::mavlink::flight::config::Telemetry::default().state_timeout;
    (timeout - 1.5 * TS).min(0.06)
}
/// s of every 5 s: state lost (`StateLoss`), frames lost both ways (`FrameBursts`).
const STATE_GAP: f64 = 0.2;
const BURST: f64 = 0.25;
/// Ticks in a row the solver overruns, every 5 s.
const OVERRUN_TICKS: u64 = 3;
/// m, the EKF reset's jump (reversed on odd cycles): 0.36 m, under fly's uncounted jump rule
/// (`supervisor::RESET_JUMP_M`, 0.5 m), so that only ODOMETRY's `reset_counter` can make fly
/// re-anchor its reference.
const RESET_JUMP: [f64; 3] = [0.3, -0.2, 0.0];
/// m/s added to the reported north velocity for [`GLITCH`] s of every 5 s in the
/// `VelocityGlitch` window (an EKF velocity glitch): fly pushes back hard enough that the QP's
/// rate and tilt bounds are active, which a steady wind never makes them.
const GLITCH_SPEED: f32 = 3.0;
const GLITCH: f64 = 0.2;
/// s after a velocity glitch window left out of the position RMSE (the glitch moves the vehicle
/// by design; the RMSE looks for drift).
const GLITCH_SETTLE: f64 = 5.0;

impl Fault {
    fn name(self) -> &'static str {
        match self {
            Fault::PitotDropout => "pitot-dropout",
            Fault::PitotStuck => "pitot-stuck",
            Fault::PitotSpikes => "pitot-spikes",
            Fault::StateDelay => "state-delay",
            Fault::StateLoss => "state-loss",
            Fault::EkfReset => "ekf-reset",
            Fault::FrameLoss => "frame-loss",
            Fault::FrameBursts => "frame-bursts",
            Fault::Reordering => "reordering",
            Fault::SolverOverrun => "solver-overrun",
            Fault::VelocityGlitch => "velocity-glitch",
        }
    }

    /// The most fallback ticks one window of this fault may cause (the stale or cut ticks it
    /// makes, plus two for the edges); a fault that leaves the state and the solver alone
    /// causes none.
    fn fallback_bound(self) -> u64 {
        let per = |gap: f64| (gap / TS).ceil() as u64 + 2;
        match self {
            Fault::PitotDropout
            | Fault::PitotStuck
            | Fault::PitotSpikes
            | Fault::StateDelay
            | Fault::EkfReset
            | Fault::VelocityGlitch => 0,
            // Four gaps, each stale from fly's 0.1 s state timeout on.
            Fault::StateLoss => 4 * per(STATE_GAP),
            Fault::FrameBursts => 4 * per(BURST),
            Fault::SolverOverrun => 4 * OVERRUN_TICKS,
            // 20 % of frames lost or reordered: a state older than 0.1 s needs five 50 Hz
            // states in a row lost (0.2^5), a few ticks a window at most.
            Fault::FrameLoss | Fault::Reordering => 10,
        }
    }
}

/// The fault active at `s` s into the schedule, with its window's start.
fn active(s: f64) -> Option<(Fault, f64, f64)> {
    if s < 0.0 {
        return None;
    }
    let c = s % CYCLE;
    SCHEDULE.iter().find(|(_, from, len)| c >= *from && c < from + len).map(|&(f, from, len)| (f, c - from, len))
}

/// In a window at `w` s since its start: inside one of the short repeated events (every 5 s,
/// lasting `len` s).
fn pulse(w: f64, len: f64) -> bool {
    w % 5.0 < len
}

// ---- the wire ------------------------------------------------------------------------------

/// What the wire does to the vehicle's messages (the faults above the link).
struct MessageFaults {
    rng: StdRng,
    /// The `press_diff` frozen at the start of a stuck window.
    stuck: Option<f32>,
    /// m, the EKF's frame shift so far, and the resets counted.
    shift: [f64; 3],
    resets: u8,
    /// The cycle whose reset was applied.
    reset_cycle: Option<u64>,
    /// State messages held back: (due, bytes).
    delayed: std::collections::VecDeque<(f64, Vec<u8>)>,
}

fn is_state(m: &MavMessage) -> bool {
    matches!(
        m,
        MavMessage::LOCAL_POSITION_NED(_)
            | MavMessage::ATTITUDE_QUATERNION(_)
            | MavMessage::ATTITUDE(_)
            | MavMessage::ODOMETRY(_)
    )
}

fn encode(h: MavHeader, m: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(h, m);
    raw.raw_bytes().to_vec()
}

impl MessageFaults {
    /// One datagram from the vehicle at `t` with `fault` active (`w` s into its window, in
    /// cycle `cycle`): what goes on to the link (`out`), now or later.
    fn apply(&mut self, bytes: Vec<u8>, t: f64, fault: Option<(Fault, f64)>, cycle: u64, out: &mut Vec<Vec<u8>>) {
        let mut rd = mavlink::MavlinkReader::new(&bytes[..]);
        let Ok((h, mut m)) = rd.read_any_message::<MavMessage>() else {
            out.push(bytes);
            return;
        };
        let mut changed = false;
        if !matches!(fault, Some((Fault::PitotStuck, _))) {
            self.stuck = None;
        }
        if let MavMessage::SCALED_PRESSURE(p) = &mut m {
            match fault {
                Some((Fault::PitotDropout, _)) => return,
                Some((Fault::PitotStuck, _)) => {
                    p.press_diff = *self.stuck.get_or_insert(p.press_diff);
                    changed = true;
                }
                Some((Fault::PitotSpikes, _)) if self.rng.random::<f64>() < 0.05 => {
                    p.press_diff += if self.rng.random::<f64>() < 0.5 { 3.0 } else { -3.0 };
                    changed = true;
                }
                _ => {}
            }
        }
        if matches!(fault, Some((Fault::EkfReset, _))) && self.reset_cycle != Some(cycle) {
            self.reset_cycle = Some(cycle);
            let sign = if cycle.is_multiple_of(2) { 1.0 } else { -1.0 };
            for (s, j) in self.shift.iter_mut().zip(RESET_JUMP) {
                *s += sign * j;
            }
            self.resets = self.resets.wrapping_add(1);
        }
        let shift = self.shift.map(|v| v as f32);
        if let Some((Fault::VelocityGlitch, w)) = fault
            && pulse(w, GLITCH)
        {
            match &mut m {
                MavMessage::LOCAL_POSITION_NED(p) => {
                    p.vx += GLITCH_SPEED;
                    changed = true;
                }
                MavMessage::ODOMETRY(o) => {
                    // Body FRD velocity: the vehicle faces north.
                    o.vx += GLITCH_SPEED;
                    changed = true;
                }
                _ => {}
            }
        }
        match &mut m {
            MavMessage::LOCAL_POSITION_NED(p) if self.resets > 0 => {
                (p.x, p.y, p.z) = (p.x + shift[0], p.y + shift[1], p.z + shift[2]);
                changed = true;
            }
            MavMessage::ODOMETRY(o) if self.resets > 0 => {
                (o.x, o.y, o.z) = (o.x + shift[0], o.y + shift[1], o.z + shift[2]);
                o.reset_counter = o.reset_counter.wrapping_add(self.resets);
                changed = true;
            }
            _ => {}
        }
        let bytes = if changed { encode(h, &m) } else { bytes };
        if is_state(&m) {
            match fault {
                Some((Fault::StateLoss, w)) if pulse(w, STATE_GAP) => return,
                Some((Fault::StateDelay, _)) => {
                    self.delayed.push_back((t + state_delay(), bytes));
                    return;
                }
                _ => {}
            }
        }
        out.push(bytes);
    }

    /// The held-back state messages due at `t`.
    fn release(&mut self, t: f64, out: &mut Vec<Vec<u8>>) {
        while self.delayed.front().is_some_and(|(due, _)| *due <= t) {
            out.push(self.delayed.pop_front().expect("front").1);
        }
    }
}

/// The link faults of a fault window (both ways).
fn link_faults(fault: Option<(Fault, f64)>) -> Faults {
    match fault {
        Some((Fault::FrameLoss, _)) => Faults { loss: 0.2, ..Faults::default() },
        Some((Fault::FrameBursts, w)) if pulse(w, BURST) => Faults { loss: 1.0, ..Faults::default() },
        Some((Fault::Reordering, _)) => Faults { reorder: 0.2, ..Faults::default() },
        _ => Faults::default(),
    }
}

// ---- the log -------------------------------------------------------------------------------

/// What the log writer saw: rows, fallback rows and their reasons.
#[derive(Default, Debug)]
struct LogTally {
    rows: u64,
    /// Rows of a fallback tick (fallback_steps > 0 and the MPC's setpoint sent).
    fallback_rows: u64,
    /// Fallback rows whose solver_status gives no reason (`ok`, `none`, empty).
    without_reason: u64,
    reasons: Vec<(String, u64)>,
    bad_rows: u64,
    /// m/s, the largest |pitot_raw| logged (the spikes show here).
    pitot_raw_max: f64,
}

/// A writer that reads the CSV as it is written (nothing kept but the tally).
struct TallyWriter {
    line: Vec<u8>,
    header_seen: bool,
    tally: Arc<Mutex<LogTally>>,
    rows: Arc<AtomicU64>,
    columns: (usize, usize, usize, usize),
    pitot_raw: usize,
}

impl TallyWriter {
    fn row(&mut self) {
        let text = String::from_utf8_lossy(&self.line);
        if !self.header_seen {
            self.header_seen = true;
            return;
        }
        let c: Vec<&str> = text.split(',').collect();
        let (status, steps, setpoint, n) = self.columns;
        let mut t = self.tally.lock().unwrap();
        t.rows += 1;
        if let Some(v) = c.get(self.pitot_raw).and_then(|v| v.parse::<f64>().ok())
            && v.is_finite()
        {
            t.pitot_raw_max = t.pitot_raw_max.max(v.abs());
        }
        if c.len() != n {
            t.bad_rows += 1;
        } else if c[steps].parse::<u32>().is_ok_and(|s| s > 0) && c[setpoint] == "mpc" {
            t.fallback_rows += 1;
            let why = c[status];
            if matches!(why, "ok" | "none" | "") {
                t.without_reason += 1;
            }
            match t.reasons.iter_mut().find(|(r, _)| r == why) {
                Some((_, k)) => *k += 1,
                None => t.reasons.push((why.to_string(), 1)),
            }
        }
        drop(t);
        self.rows.fetch_add(1, Ordering::Relaxed);
    }
}

impl Write for TallyWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        for &b in buf {
            if b == b'\n' {
                self.row();
                self.line.clear();
            } else {
                self.line.push(b);
            }
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

// ---- the soak ------------------------------------------------------------------------------

/// One fault's counts over its windows.
#[derive(Debug, Default, Clone, Copy)]
struct FaultCounts {
    windows: u64,
    fallback: u64,
    fallback_max: u64,
    stale: u64,
    cuts: u64,
    degraded: u64,
    resets: u64,
}

/// The counters of `Flight::stats` a window is charged with.
fn counters(s: &flight::FlightStats) -> [u64; 5] {
    [s.fallback_ticks, s.stale_ticks, s.deadline_cuts, s.degraded_preview_ticks, s.estimator_resets]
}

fn soak_hours() -> f64 {
    match std::env::var("WINDMPC_SOAK_HOURS") {
        Ok(v) => v.parse::<f64>().ok().filter(|h| h.is_finite() && *h > 0.0).unwrap_or_else(|| {
            panic!("WINDMPC_SOAK_HOURS=`{v}`: expected a positive number of hours of simulated flight")
        }),
        Err(_) => 2.0,
    }
}

#[test]
fn hours_of_flight_under_scheduled_faults_stay_in_control_allocation_free_and_flat() {
    let wall = Instant::now();
    let (_, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert!(n >= 1, "the counting allocator counts nothing");
    let hours = soak_hours();
    let cycles = ((hours * 3600.0) / CYCLE).ceil().max(1.0) as usize;
    let soak_end = START + cycles as f64 * CYCLE;
    let reboot_at = soak_end + 5.0;
    let end = reboot_at + 10.0;

    let model = windmpc_model::Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let mut opts = SitlOptions::new("mem:vehicle");
    opts.wind = WindChoice::Steady(3.0);
    opts.seed = 5;
    opts.quiet = true;
    opts.faults = LinkSchedule::new(&[format!("autopilot-reboot:at={reboot_at}").parse().unwrap()]).unwrap();
    let mut vehicle = SitlVehicle::new(&model, &opts, Instant::now()).unwrap();

    let mut cfg = FlyConfig::default();
    // The round trip is read at the lockstep's tick: a clean link measures one period and a
    // frame reordered behind the next adds a period each way, which at 20 Hz (0.15 s) would be
    // over the default 0.07 s on a link a real radio would not slow at all. The check stays on,
    // above the lockstep's resolution: no round-trip hand-over may happen.
    cfg.telemetry.max_round_trip = cfg.telemetry.max_round_trip.max(3.5 * TS);
    // A work clock step that makes any tick's work exceed the deadline.
    let overrun = 1.2 * cfg.control.deadline * TS;
    let mut pcfg = PipelineConfig::from_model(&model);
    pcfg.pitot = model.pitot_profile(cfg.telemetry.pitot_profile.as_deref()).unwrap();
    let pipeline = Pipeline::new(pcfg).unwrap();
    let tally = Arc::new(Mutex::new(LogTally::default()));
    let rows_written = Arc::new(AtomicU64::new(0));
    let col = |name: &str| HEADER.split(',').position(|c| c == name).unwrap();
    let writer = TallyWriter {
        line: Vec::with_capacity(1024),
        header_seen: false,
        tally: tally.clone(),
        rows: rows_written.clone(),
        columns: (col("solver_status"), col("fallback_steps"), col("setpoint"), HEADER.split(',').count()),
        pitot_raw: col("pitot_raw"),
    };
    const LOG_QUEUE: u64 = 1024;
    let log = LogQueue::spawn(FlightLog::from_writer(writer).unwrap(), LOG_QUEUE as usize).unwrap();
    let (inbox, handler) = flight::inbox_handler(4096);
    let lo = LinkOptions { url: "mem:fly".into(), own: (1, 191), accept: Accept::FirstAutopilot, signing: None };
    let link = Link::open(&lo, Instant::now(), handler).unwrap();
    let mut flight = Flight::new(cfg, mpc_generated::DEFAULT_PARAMS, Some(pipeline), Some(log));
    let step = Arc::new(AtomicU64::new(0f64.to_bits()));
    flight.set_work_clock(Box::new(SteppedClock::new(step.clone())));

    let mut msg_faults = MessageFaults {
        rng: StdRng::seed_from_u64(11),
        stuck: None,
        shift: [0.0; 3],
        resets: 0,
        reset_cycle: None,
        delayed: std::collections::VecDeque::with_capacity(64),
    };
    let (mut down, mut up) = (FaultQueue::new(Faults::default(), 3), FaultQueue::new(Faults::default(), 4));
    let (mut frames, mut passed) = (Vec::with_capacity(256), Vec::with_capacity(256));

    let mut counts = [FaultCounts::default(); FAULTS.len()];
    // The window being charged: (fault, counters at its start, its end).
    let mut open: Option<(Fault, [u64; 5], f64)> = None;
    let mut qp_hist = vec![0u64; MAX_QP_ITERATIONS + 1];
    // The same over the velocity glitch windows, where the bounds are active.
    let mut qp_glitch = vec![0u64; MAX_QP_ITERATIONS + 1];
    let (mut sq, mut samples) = (0.0, 0u64);
    let mut rmse: Vec<f64> = Vec::with_capacity(cycles);
    let mut live: Vec<i64> = Vec::with_capacity(cycles + 1);
    let (mut allocs_startup, mut allocs_soak, mut soak_ticks) = (0u64, 0u64, 0u64);
    let mut entry: Option<(f64, [f64; 3])> = None;
    let mut out_of_control: Vec<f64> = Vec::with_capacity(16);
    let (mut offset_err_max, mut offset_samples) = (0.0f64, 0u64);
    let mut log_waits = 0u64;
    let mut after_reboot: Vec<(f64, &'static str, bool)> = Vec::with_capacity(1024);
    let mut overrun_left = 0u64;
    // fly's events (offboard entered, estimator resets, the hand-over after the reboot), the first 256.
    let mut events = Vec::with_capacity(256);
    let mut last_overrun_pulse = f64::NEG_INFINITY;
    // fly's events from the reboot on.
    let mut reboot_events = Vec::with_capacity(16);

    let n_ticks = (end / TS).ceil() as u64;
    for k in 1..=n_ticks {
        let t = k as f64 * TS;
        let s = t - START;
        let act = if t < soak_end { active(s) } else { None };
        let fault = act.map(|(f, w, _)| (f, w));
        let cycle = (s.max(0.0) / CYCLE) as u64;

        // The vehicle, then its frames through the wire to fly.
        assert!(vehicle.pass(t, t), "the vehicle's inbox failed at {t} s");
        let vlink = &vehicle.links()[0];
        vlink.take_sent(&mut frames);
        for f in frames.drain(..) {
            msg_faults.apply(f, t, fault, cycle, &mut passed);
        }
        msg_faults.release(t, &mut passed);
        let lf = link_faults(fault);
        down.set_faults(lf);
        up.set_faults(lf);
        for f in passed.drain(..) {
            down.push(f, t);
        }
        for d in down.pop_due(t) {
            link.receive(&d, t);
        }

        // The solver overrun: its work clock says every reading of 3 ticks took 1.2 x the deadline.
        if let Some((Fault::SolverOverrun, w)) = fault {
            let p = (w / 5.0).floor();
            if p != last_overrun_pulse {
                last_overrun_pulse = p;
                overrun_left = OVERRUN_TICKS;
            }
        }
        let slow = overrun_left > 0;
        overrun_left = overrun_left.saturating_sub(1);
        step.store(if slow { overrun } else { 0.0 }.to_bits(), Ordering::Relaxed);

        let before = counters(&flight.stats);
        let (r, allocs) = counted(|| flight.tick(t, &link, &inbox));
        if let Some(e) = r.event
            && events.len() < events.capacity()
        {
            events.push((t, e));
        }
        if t >= reboot_at
            && let Some(e) = r.event
            && reboot_events.len() < reboot_events.capacity()
        {
            reboot_events.push((t, e));
        }
        if t < START {
            allocs_startup += allocs;
        } else {
            allocs_soak += allocs;
            soak_ticks += 1;
        }

        link.take_sent(&mut frames);
        for f in frames.drain(..) {
            up.push(f, t);
        }
        let vlink = &vehicle.links()[0];
        for d in up.pop_due(t) {
            vlink.receive(&d, t);
        }

        // What the tick did.
        let p = vehicle.true_position();
        if entry.is_none() && matches!(flight.phase(), Phase::Active { .. }) {
            entry = Some((t, p));
        }
        if t >= reboot_at {
            after_reboot.push((t, r.phase.name(), r.setpoint.is_some()));
        } else if t >= START {
            if !matches!(flight.phase(), Phase::Active { .. }) && out_of_control.len() < 16 {
                out_of_control.push(t);
            }
            if r.solve_us.is_finite() {
                qp_hist[r.qp_iterations.min(MAX_QP_ITERATIONS)] += 1;
                if matches!(fault, Some((Fault::VelocityGlitch, _))) {
                    qp_glitch[r.qp_iterations.min(MAX_QP_ITERATIONS)] += 1;
                }
            }
            let c = s.max(0.0) % CYCLE;
            let (g_from, g_len) = SCHEDULE.iter().find(|x| x.0 == Fault::VelocityGlitch).map(|x| (x.1, x.2)).unwrap();
            let settling = c >= g_from && c < g_from + g_len + GLITCH_SETTLE;
            if let Some((_, e)) = entry
                && !settling
            {
                sq += (0..3).map(|i| (p[i] - e[i]).powi(2)).sum::<f64>();
                samples += 1;
            }
            if let Some(o) = inbox.lock().unwrap().telemetry.clock.offset() {
                offset_err_max = offset_err_max.max(o.abs());
                offset_samples += 1;
            }
        }
        // Fault windows (with their tail) charged with what happened in them.
        let now_counters = counters(&flight.stats);
        if let Some((f, at, until)) = open
            && t >= until
        {
            let c = &mut counts[FAULTS.iter().position(|x| *x == f).unwrap()];
            let d: Vec<u64> = now_counters.iter().zip(at).map(|(a, b)| a - b).collect();
            c.windows += 1;
            c.fallback += d[0];
            c.fallback_max = c.fallback_max.max(d[0]);
            c.stale += d[1];
            c.cuts += d[2];
            c.degraded += d[3];
            c.resets += d[4];
            open = None;
        }
        if open.is_none()
            && let Some((f, w, len)) = act
            && w < TS
        {
            open = Some((f, before, t - w + len + TAIL));
        }
        // A cycle ends: its RMSE and the live heap.
        if t >= START && ((s + TS) / CYCLE).floor() > (s / CYCLE).floor() && t < soak_end {
            rmse.push((sq / samples.max(1) as f64).sqrt());
            (sq, samples) = (0.0, 0);
            live.push(LIVE_BYTES.load(Ordering::Relaxed));
        }
        // The log writer keeps up (lockstep runs faster than real time; a row dropped would
        // hide a fallback's reason).
        while k.saturating_sub(rows_written.load(Ordering::Relaxed)) > LOG_QUEUE / 2 {
            log_waits += 1;
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
    let stats = flight.stats;
    let clock = inbox.lock().unwrap().telemetry.clock;
    flight.finish().unwrap();
    let wall_s = wall.elapsed().as_secs_f64();
    let tally = tally.lock().unwrap();

    // The report.
    let quantile = |hist: &[u64], q: f64| {
        let total: u64 = hist.iter().sum();
        let mut acc = 0;
        hist.iter()
            .position(|&n| {
                acc += n;
                acc as f64 >= q * total as f64
            })
            .unwrap_or(0)
    };
    let total: u64 = qp_hist.iter().sum();
    let (qp_p50, qp_p99) = (quantile(&qp_hist, 0.5), quantile(&qp_hist, 0.99));
    let qp_max = qp_hist.iter().rposition(|&n| n > 0).unwrap_or(0);
    let glitch_total: u64 = qp_glitch.iter().sum();
    let (glitch_p50, glitch_p99) = (quantile(&qp_glitch, 0.5), quantile(&qp_glitch, 0.99));
    let glitch_max = qp_glitch.iter().rposition(|&n| n > 0).unwrap_or(0);
    let glitch_active: u64 = qp_glitch[1..].iter().sum();
    eprintln!(
        "soak: {:.2} h simulated ({cycles} cycles of {CYCLE} s) in {wall_s:.1} s wall ({:.0}x real time), model {}",
        end / 3600.0,
        end / wall_s,
        mpc_generated::generated::MODEL_PATH
    );
    eprintln!(
        "soak: allocations in Flight::tick: {allocs_startup} in start-up, {allocs_soak} in {soak_ticks} ticks after ({:.3} per tick)",
        allocs_soak as f64 / soak_ticks.max(1) as f64
    );
    let kib: Vec<String> = live.iter().map(|b| format!("{:.0}", *b as f64 / 1024.0)).collect();
    eprintln!("soak: live heap at each cycle's end (KiB): {}", kib.join(" "));
    let rm: Vec<String> = rmse.iter().map(|r| format!("{r:.4}")).collect();
    eprintln!("soak: position RMSE per cycle (m): {}", rm.join(" "));
    eprintln!("soak: QP iterations p50 {qp_p50}, p99 {qp_p99}, max {qp_max} over {total} feedback steps");
    eprintln!(
        "soak: QP iterations in the velocity glitch windows p50 {glitch_p50}, p99 {glitch_p99}, max {glitch_max}; \
         {glitch_active} of {glitch_total} feedback steps iterated (a bound active)"
    );
    eprintln!(
        "soak: clock map offset error max {:.4} s over {offset_samples} ticks; resets {}",
        offset_err_max,
        clock.resets()
    );
    eprintln!("soak: {stats:?}");
    eprintln!("soak: log {tally:?}, writer waits {log_waits}");
    eprintln!(
        "soak: fault | windows | fallback ticks (max per window, bound) | stale | cuts | degraded preview | resets"
    );
    for (f, c) in FAULTS.iter().zip(&counts) {
        eprintln!(
            "soak: {:>14} | {:>3} | {:>5} ({:>3}, {:>3}) | {:>5} | {:>4} | {:>6} | {:>3}",
            f.name(),
            c.windows,
            c.fallback,
            c.fallback_max,
            f.fallback_bound(),
            c.stale,
            c.cuts,
            c.degraded,
            c.resets
        );
    }
    let shown: Vec<String> = events.iter().take(40).map(|(t, e)| format!("{t:.2} s {e:?}")).collect();
    eprintln!("soak: fly's events: {}", shown.join("; "));
    let first_after: Vec<_> = after_reboot.iter().filter(|r| r.1 != "offboard").take(3).collect();
    eprintln!("soak: after the reboot at {reboot_at:.1} s: {first_after:?}, last {:?}", after_reboot.last());

    // The assertions.
    assert!(entry.is_some_and(|(t, _)| t < START), "offboard not entered in start-up: {entry:?}");
    assert_eq!(allocs_soak, 0, "Flight::tick allocated after start-up");
    assert!(out_of_control.is_empty(), "fly out of control before the reboot at {out_of_control:?}");
    assert_eq!(stats.handovers, 0, "a hand-over before the reboot");
    for (f, c) in FAULTS.iter().zip(&counts) {
        assert_eq!(c.windows, cycles as u64, "{}: windows", f.name());
        assert!(c.fallback_max <= f.fallback_bound(), "{}: {} fallback ticks in one window", f.name(), c.fallback_max);
    }
    let count = |f: Fault| counts[FAULTS.iter().position(|x| *x == f).unwrap()];
    // Each fault did what it says (a fault that changed nothing would pass the bounds above).
    assert!(count(Fault::PitotDropout).degraded > 0 && count(Fault::PitotStuck).degraded > 0);
    // A 300 Pa spike reads above 20 m/s; the steady 3 m/s wind never does.
    assert!(tally.pitot_raw_max > 10.0, "no spike reached the pipeline: {tally:?}");
    assert_eq!(count(Fault::EkfReset).resets, cycles as u64, "one estimator reset followed per window");
    assert_eq!(stats.estimator_resets, cycles as u64, "no reset seen where there was none");
    assert!(count(Fault::StateLoss).stale > 0 && count(Fault::FrameBursts).stale > 0);
    assert_eq!(count(Fault::SolverOverrun).cuts, 4 * OVERRUN_TICKS * cycles as u64);
    assert_eq!(stats.deadline_cuts, 4 * OVERRUN_TICKS * cycles as u64, "cuts outside the overruns");
    // No drift: the last third of the cycles no worse than the first third (RMSE_DRIFT), and no
    // cycle beyond twice the first third.
    assert_eq!(rmse.len(), cycles);
    let third = (cycles / 3).max(1);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (first, last) = (mean(&rmse[..third]), mean(&rmse[cycles - third..]));
    eprintln!("soak: RMSE first third {first:.4} m, last third {last:.4} m");
    assert!(last.is_finite() && last <= RMSE_DRIFT * first + RMSE_FLOOR, "RMSE drifted: {first} m -> {last} m");
    for (i, r) in rmse.iter().enumerate() {
        assert!(r.is_finite() && *r <= 2.0 * first + 2.0 * RMSE_FLOOR, "cycle {i}: RMSE {r} m, first third {first} m");
    }
    // Flat memory: the live heap at each cycle's end within 256 KiB of the first cycle's.
    for (i, b) in live.iter().enumerate() {
        assert!(b - live[0] <= 256 * 1024, "cycle {i}: live heap {b} B, first {} B", live[0]);
    }
    assert!(qp_p99 <= QP_P99, "QP iterations p99 {qp_p99}");
    // The glitches make bounds active (the QP iterates), so the p99 bound is one that can fail.
    assert!(glitch_p99 > 0, "no bound active in the velocity glitch windows: the p99 check checks nothing");
    assert!(glitch_p99 <= QP_P99, "QP iterations p99 {glitch_p99} in the velocity glitch windows");
    assert!(offset_samples > 0 && offset_err_max <= OFFSET_BOUND, "clock map offset off by {offset_err_max} s");
    // Every fallback logged with its reason, no row lost.
    assert_eq!(stats.log_drops, 0);
    assert_eq!(tally.bad_rows, 0);
    assert_eq!(tally.without_reason, 0, "fallback rows without a reason: {tally:?}");
    assert_eq!(tally.fallback_rows, stats.fallback_ticks, "fallback ticks and the log's fallback rows");
    // The reboot: the clock map starts again, fly sees a reboot (not a pilot's takeover),
    // leaves control and stops streaming.
    assert!(clock.resets() >= 1, "the reboot did not reset the clock map");
    eprintln!("soak: fly's events from the reboot on: {reboot_events:?}");
    assert!(
        matches!(reboot_events.first(), Some((_, Event::AutopilotRebooted(true)))),
        "the reboot not seen as one: {reboot_events:?}"
    );
    assert!(!reboot_events.iter().any(|(_, e)| matches!(e, Event::PilotTookOver(_))), "{reboot_events:?}");
    let (t_last, phase, _) = *after_reboot.last().unwrap();
    assert!(phase != "offboard", "still in offboard at {t_last} s after a reboot at {reboot_at} s");
    let last_sent = after_reboot.iter().rposition(|r| r.2).map(|i| after_reboot[i].0);
    assert!(last_sent.is_none_or(|t| t < reboot_at + 2.0), "setpoints streamed after the reboot until {last_sent:?}");
}
