//! `windmpc bench --load`: the control loop's step time under load, on this machine's wall
//! clock. The flight loop ([`Flight::tick`], the same one `fly` runs) is ticked in real time at
//! the model's rate against an in-process autopilot (already in OFFBOARD and armed, state at
//! 50 Hz with noise, the pitot at 100 Hz with a gusting reading) over an in-memory link, in four
//! conditions of `--load-seconds` each:
//!
//! | condition | what runs beside the loop |
//! | --- | --- |
//! | `idle` | nothing the bench starts |
//! | `cpu` | one CPU-bound spinning thread per other core (`available_parallelism - 1`, at least one) |
//! | `slow-log` | the flight log on a writer that stalls 2 s of every 5 s (an SD card flushing) |
//! | `cpu+slow-log` | both |
//!
//! Reported per condition: the tick's work time (from the state snapshot to the log row), p50,
//! p99 and max in us; deadline misses (work over `control.deadline` of the period, as the
//! flight's own monitor counts them) and late ticks (a period started more than a period
//! late), each per hour; log rows dropped. Timings are this machine's: rerun the command to
//! compare.
//!
//! The claims the timing-under-load table makes are checked as ratios measured side by side in
//! the same run ([`targets`]): no tick's work reaches the deadline in any condition (max /
//! deadline below 1: a log written on the tick's thread puts the writer's 2 s stall into a tick,
//! a ratio near 50), and the stalling writer does not slow the ticks it does not stall (its p99
//! within [`STALL_P99_RATIO`] of the same CPU load's p99 with a sink). `windmpc bench --load
//! --check` exits non-zero when one fails. The CPU-bound conditions are not compared with idle:
//! on a machine doing other work the spinner's cost is that work's, not the loop's.
use mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType, SCALED_PRESSURE_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use mpc_generated::generated::TS;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use windmpc_runtime::mavlink::flight::config::FlyConfig;
use windmpc_runtime::mavlink::flight::log::{FlightLog, LogQueue};
use windmpc_runtime::mavlink::flight::{self, Flight};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::estimate::quaternion_zyx;
use windmpc_runtime::mavlink::px4::{MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_FLAG_SAFETY_ARMED, Px4Mode};
use windmpc_runtime::wind::{Pipeline, PipelineConfig};

/// One condition's figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoadResult {
    pub condition: &'static str,
    pub ticks: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub deadline_us: f64,
    pub deadline_misses: u64,
    pub misses_per_hour: f64,
    pub late_ticks: u64,
    pub late_per_hour: f64,
    pub log_drops: u64,
    pub spinners: usize,
}

/// The bound on a p99 ratio between two conditions of one run (see the module doc): wide
/// enough for a shared machine's noise, three orders of magnitude below a stall on the tick.
pub const STALL_P99_RATIO: f64 = 3.0;

/// One of the table's claims, measured in one run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Target {
    /// What is compared, e.g. `p99 slow-log / p99 idle`.
    pub name: String,
    /// The measured ratio.
    pub ratio: f64,
    /// The bound it must stay below.
    pub bound: f64,
    /// `ratio < bound`.
    pub pass: bool,
}

/// The table's claims as ratios of the conditions of one run: each slow-log condition's p99
/// against the same CPU load without the stall, and every condition's max against its deadline. Conditions missing from `results` are skipped.
pub fn targets(results: &[LoadResult]) -> Vec<Target> {
    let get = |name: &str| results.iter().find(|r| r.condition == name);
    let mut out = Vec::new();
    let mut ratio = |name: String, ratio: f64, bound: f64| {
        // A NaN (no ticks) fails.
        out.push(Target { name, ratio, bound, pass: ratio < bound });
    };
    for (num, den) in [("slow-log", "idle"), ("cpu+slow-log", "cpu")] {
        if let (Some(a), Some(b)) = (get(num), get(den)) {
            ratio(format!("p99 {num} / p99 {den}"), a.p99_us / b.p99_us, STALL_P99_RATIO);
        }
    }
    for r in results {
        ratio(format!("max {} / deadline", r.condition), r.max_us / r.deadline_us, 1.0);
    }
    out
}

/// A writer that stalls `stall` of every `every` (wall clock).
struct StallingWriter {
    start: Instant,
    stall: Duration,
    every: Duration,
}

impl Write for StallingWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let phase = self.start.elapsed().as_secs_f64() % self.every.as_secs_f64();
        if phase < self.stall.as_secs_f64() {
            std::thread::sleep(self.stall - Duration::from_secs_f64(phase));
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn frame(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader { system_id: 1, component_id: 1, sequence: seq }, msg);
    raw.raw_bytes().to_vec()
}

/// A small seeded generator (xorshift) for the state's noise.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// Runs one condition for `seconds` s of wall time.
fn condition(
    model: &windmpc_model::Model,
    name: &'static str,
    spinners: usize,
    slow_log: bool,
    seconds: f64,
) -> anyhow::Result<LoadResult> {
    let stop = Arc::new(AtomicBool::new(false));
    let spin: Vec<_> = (0..spinners)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 1u64;
                while !stop.load(Ordering::Relaxed) {
                    for _ in 0..10_000 {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                }
            })
        })
        .collect();
    let mut cfg = FlyConfig::default();
    cfg.thrust.hover_throttle = Some(0.5);
    let deadline_us = cfg.control.deadline * TS * 1e6;
    let mut pcfg = PipelineConfig::from_model(model);
    pcfg.pitot = model.pitot_profile(None).map_err(|i| anyhow::anyhow!("pitot profile: {}", i.reason))?;
    let pipeline = Pipeline::new(pcfg)?;
    let log = if slow_log {
        let w = StallingWriter { start: Instant::now(), stall: Duration::from_secs(2), every: Duration::from_secs(5) };
        FlightLog::from_writer(w)?
    } else {
        FlightLog::from_writer(std::io::sink())?
    };
    let log = LogQueue::spawn(log, 1024)?;
    let epoch = Instant::now();
    let (inbox, handler) = flight::inbox_handler(4096);
    let lo = LinkOptions { url: "mem:bench".into(), own: (1, 191), accept: Accept::FirstAutopilot, signing: None };
    let link = Link::open(&lo, epoch, handler)?;
    let mut flight = Flight::new(cfg, mpc_generated::DEFAULT_PARAMS, Some(pipeline), Some(log));
    let (mut seq, mut noise, mut sent) = (0u8, Noise(0x2545_f491_4f6c_dd1d), Vec::new());
    let mut feed = |msg: &MavMessage, t: f64| {
        link.receive(&frame(seq, msg), t);
        seq = seq.wrapping_add(1);
    };
    let period = Duration::from_secs_f64(TS);
    let mut next = Instant::now();
    let (mut next_state, mut next_pitot, mut next_hb) = (0.0, 0.0, 0.0);
    let mut work = Vec::with_capacity((seconds / TS) as usize + 16);
    let warmup = 2.0;
    let (mut misses, mut late) = (0u64, 0u64);
    loop {
        let now_i = Instant::now();
        if now_i < next {
            std::thread::sleep(next - now_i);
        } else if now_i - next > period {
            next = now_i;
            late += 1;
        }
        let t = epoch.elapsed().as_secs_f64();
        if t >= warmup + seconds {
            break;
        }
        // The autopilot's messages since the last tick (stamped with its boot clock, 10 s ahead).
        let ms = |t: f64| ((10.0 + t) * 1e3) as u32;
        while next_hb <= t {
            let base = MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_SAFETY_ARMED;
            feed(
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: Px4Mode::OFFBOARD.custom_mode(),
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                    base_mode: MavModeFlag::from_bits_truncate(base),
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }),
                t,
            );
            next_hb += 1.0;
        }
        while next_state <= t {
            let e = [0.02 * noise.next(), 0.02 * noise.next(), 0.05 * noise.next()];
            let q = quaternion_zyx(&e).map(|v| v as f32);
            let (x, y, z) = (0.05 * noise.next(), 0.05 * noise.next(), -2.0 + 0.05 * noise.next());
            let (vx, vy) = (0.1 * noise.next(), 0.1 * noise.next());
            feed(
                &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: ms(next_state),
                    x: x as f32,
                    y: y as f32,
                    z: z as f32,
                    vx: vx as f32,
                    vy: vy as f32,
                    vz: 0.0,
                }),
                t,
            );
            feed(
                &MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: ms(next_state),
                    q1: q[0],
                    q2: q[1],
                    q3: q[2],
                    q4: q[3],
                    ..Default::default()
                }),
                t,
            );
            next_state += 0.02;
        }
        while next_pitot <= t {
            // A gust: 2 to 6 m/s over 4 s, as dynamic pressure (hPa).
            let v = 4.0 + 2.0 * (next_pitot * std::f64::consts::TAU / 4.0).sin();
            feed(
                &MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                    time_boot_ms: ms(next_pitot),
                    press_abs: 1013.0,
                    press_diff: (0.5 * 1.225 * v * v / 100.0) as f32,
                    temperature: 2000,
                    temperature_press_diff: 2000,
                }),
                t,
            );
            next_pitot += 0.01;
        }
        let t0 = Instant::now();
        let before = flight.stats.deadline_misses;
        let _ = flight.tick(t, &link, &inbox);
        let us = t0.elapsed().as_secs_f64() * 1e6;
        if t >= warmup {
            work.push(us);
            misses += flight.stats.deadline_misses - before;
        }
        sent.clear();
        link.take_sent(&mut sent);
        next += period;
    }
    let log_drops = flight.stats.log_drops;
    anyhow::ensure!(flight.stats.in_control_ticks > 0, "{name}: the loop never took control");
    let _ = flight.finish();
    stop.store(true, Ordering::Relaxed);
    for s in spin {
        let _ = s.join();
    }
    work.sort_by(f64::total_cmp);
    let q = |p: f64| work.get(((work.len() as f64 * p) as usize).min(work.len().saturating_sub(1))).copied();
    let hours = seconds / 3600.0;
    Ok(LoadResult {
        condition: name,
        ticks: work.len() as u64,
        p50_us: q(0.5).unwrap_or(f64::NAN),
        p99_us: q(0.99).unwrap_or(f64::NAN),
        max_us: work.last().copied().unwrap_or(f64::NAN),
        deadline_us,
        deadline_misses: misses,
        misses_per_hour: misses as f64 / hours,
        late_ticks: late,
        late_per_hour: late as f64 / hours,
        log_drops,
        spinners,
    })
}

/// Every condition, `seconds` s each; prints the table.
pub fn run(model: &windmpc_model::Model, seconds: f64) -> anyhow::Result<Vec<LoadResult>> {
    anyhow::ensure!(seconds > 0.0 && seconds.is_finite(), "--load-seconds must be > 0, got {seconds}");
    let others = std::thread::available_parallelism().map_or(1, |n| n.get().saturating_sub(1).max(1));
    let conditions =
        [("idle", 0, false), ("cpu", others, false), ("slow-log", 0, true), ("cpu+slow-log", others, true)];
    println!(
        "timing under load: Flight::tick at {:.0} Hz, {seconds} s per condition (after 2 s of warm-up), wall-clock us; deadline {:.0} us ({} of the period)",
        1.0 / TS,
        FlyConfig::default().control.deadline * TS * 1e6,
        FlyConfig::default().control.deadline
    );
    println!(
        "{:<14} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7} {:>9} {:>6} {:>9}",
        "condition", "spinners", "ticks", "p50", "p99", "max", "misses", "misses/h", "late", "log drops"
    );
    let mut out = Vec::new();
    for (name, spinners, slow) in conditions {
        let r = condition(model, name, spinners, slow, seconds)?;
        println!(
            "{:<14} {:>8} {:>8} {:>8.1} {:>9.1} {:>7.0} {:>7} {:>9.0} {:>6} {:>9}",
            r.condition,
            r.spinners,
            r.ticks,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.deadline_misses,
            r.misses_per_hour,
            r.late_ticks,
            r.log_drops
        );
        out.push(r);
    }
    println!("targets (ratios of this run's conditions):");
    for t in targets(&out) {
        println!("  {:<34} {:>8.3}  < {:<5} {}", t.name, t.ratio, t.bound, if t.pass { "ok" } else { "FAILED" });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(condition: &'static str, p99_us: f64, max_us: f64) -> LoadResult {
        LoadResult {
            condition,
            ticks: 600,
            p50_us: p99_us / 3.0,
            p99_us,
            max_us,
            deadline_us: 16_667.0,
            deadline_misses: 0,
            misses_per_hour: 0.0,
            late_ticks: 0,
            late_per_hour: 0.0,
            log_drops: 0,
            spinners: usize::from(condition.starts_with("cpu")),
        }
    }

    #[test]
    fn a_stall_that_reaches_the_tick_fails_its_target_and_a_quiet_run_passes() {
        let quiet = [
            result("idle", 400.0, 900.0),
            result("cpu", 450.0, 1000.0),
            result("slow-log", 500.0, 1200.0),
            result("cpu+slow-log", 520.0, 1300.0),
        ];
        let t = targets(&quiet);
        assert_eq!(t.len(), 6, "{t:?}");
        assert!(t.iter().all(|t| t.pass), "{t:?}");
        // The log written on the tick's thread (measured so: a queue of one row, blocking): the
        // 2 s stall inside one tick of five seconds (max 0.8 s), the others quick.
        let mut stalled = quiet.clone();
        stalled[2] = result("slow-log", 63.0, 8.0e5);
        stalled[3] = result("cpu+slow-log", 13_000.0, 8.0e5);
        let failed: Vec<String> = targets(&stalled).into_iter().filter(|t| !t.pass).map(|t| t.name).collect();
        assert_eq!(failed, ["p99 cpu+slow-log / p99 cpu", "max slow-log / deadline", "max cpu+slow-log / deadline"]);
        // A condition with no ticks fails every target it is in rather than passes.
        let mut empty = quiet.clone();
        empty[1] = result("cpu", f64::NAN, f64::NAN);
        let failed: Vec<String> = targets(&empty).into_iter().filter(|t| !t.pass).map(|t| t.name).collect();
        assert_eq!(failed, ["p99 cpu+slow-log / p99 cpu", "max cpu / deadline"]);
    }
}
