//! End to end over UDP loopback: `windmpc sitl` (the simulator's vehicle as a PX4-like MAVLink
//! vehicle) and `windmpc fly`, as two processes, in real time.
//!
//! What these tests cannot see: the vehicle is built on the same `Link`, `Px4Mode`,
//! `quaternion_zyx` and `SigningKey` as `fly`, so a convention bug shared by both (a custom-mode
//! packing, a quaternion order or yaw sign, a signing detail) cancels out here. Each of those
//! encodings is checked once against code that is not ours: MAVSDK-Python's `mavsdk_server`
//! decodes the sitl's HEARTBEAT modes, ATTITUDE/quaternion, positions and parameters and encodes
//! its own setpoints and DO_SET_MODE (`sitl_interop.rs`, `tests/interop/mavsdk_sitl.py`), and
//! pymavlink plays the autopilot to `fly` (`fly_pymavlink.rs`, signing included).
//!
//! - the fan-gust hover: >= 20 s in OFFBOARD, x RMSE within 25 % of the in-process closed loop
//!   (`sim::closed_loop::run`, `aware`, the same seed and field); every setpoint fly logged as
//!   sent reached the vehicle (no gap in fly's MAVLink sequence numbers), one per control
//!   period of fly's own log;
//! - offboard loss: killing `fly` makes the vehicle fail safe (no RC: Hold, PX4's fallback for
//!   `COM_OBL_RC_ACT` 0); a new `fly` resumes; each step waits on the event before it (fly's
//!   log, the vehicle's heartbeat), not on a fixed sleep;
//! - pilot takeover (`--rc`): a ground station switches the vehicle to POSCTL; `fly` stops (after
//!   the 1 Hz heartbeat that shows POSCTL, at most the setpoints of one period in flight reach
//!   the vehicle) and logs it;
//! - Ctrl-C: SIGINT to `fly` in offboard makes it request hold (no failsafe), stream until the
//!   vehicle shows it, close a complete log and exit 130 (SIGTERM: 0); against an autopilot that
//!   never answers the request, a second SIGINT stops the setpoints at once;
//! - TCP: the vehicle listens, `fly` connects, flies offboard and stops in hold; through a relay
//!   that goes down for 4.5 s, `fly` hands over, reconnects, and leaves the vehicle in hold;
//! - strangers: another system id claiming POSCTL, random bytes, truncated frames and wrong CRCs
//!   sent to `fly`'s port change nothing; with signing on, unsigned frames that claim to be the
//!   autopilot are dropped and counted.
//!
//! Every test takes free ports from the OS, so tests and test runs run in parallel. Figures are
//! counts (fly's log rows, MAVLink sequence numbers, the vehicle's sim-time samples) and
//! positions, never wall-clock timings.
#![cfg(feature = "simulator")]

use mavlink::dialects::common::{
    ATTITUDE_QUATERNION_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd,
    MavMessage, MavModeFlag, MavState, MavType,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use mpc_generated::generated::TS;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use windmpc_runtime::mavlink::px4::Px4Mode;

#[allow(dead_code)]
mod support;
use support::{BIN, Proc, fly, fly_on, free_tcp_port, free_udp_port, scratch};

/// `windmpc sitl` sending to fly's UDP `port`, writing its JSON report into `dir`.
struct Sitl {
    proc: Proc,
    report: PathBuf,
}

impl Sitl {
    /// Starts it and gives it 300 ms to open its link before fly starts.
    fn start(port: u16, args: &[&str], dir: &Path) -> Sitl {
        Sitl::start_on(&format!("udpout:127.0.0.1:{port}"), args, dir)
    }

    /// The same, on the link `url`.
    fn start_on(url: &str, args: &[&str], dir: &Path) -> Sitl {
        let report = dir.join("sitl.json");
        let mut c = Command::new(BIN);
        c.args(["sitl", "--mavlink", url]).args(args).arg("--report").arg(&report);
        let proc = Proc::spawn("sitl", &mut c);
        std::thread::sleep(Duration::from_millis(300));
        Sitl { proc, report }
    }

    /// Waits for it to end (asserting success): its output and its report.
    fn finish(self) -> (String, serde_json::Value) {
        let out = self.proc.finish();
        let report = serde_json::from_str(&std::fs::read_to_string(&self.report).unwrap()).unwrap();
        (out, report)
    }
}

/// fly's config for the tests that are not about a stale state: a loaded 2-core machine (load 8,
/// a build beside the suite) can stall either process for a few hundred ms, so fly waits 0.5 s
/// (not the default 0.1 s) before it calls the state stale. `lost_telemetry_...` keeps the
/// default: a stale state is its subject.
fn loaded_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("fly-loaded.toml");
    std::fs::write(&cfg, "[telemetry]\nstate_timeout = 0.5\n").unwrap();
    cfg
}

/// s of wall time the durations below leave for fly to reach OFFBOARD (about 3 s on an idle
/// machine: the first heartbeat, MPC_THR_HOVER, 1.5 s of setpoints before the switch), so that
/// a loaded machine's slow start never cuts a test's window short. Each test's fly and sitl
/// durations add it to what the test needs after the entry.
const START_SLACK: f64 = 8.0;

fn secs(s: f64) -> String {
    s.to_string()
}

fn frame(sys: u8, comp: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader { system_id: u32::from(sys), component_id: comp, sequence: 0 }, msg);
    raw.raw_bytes().to_vec()
}

fn heartbeat(custom_mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::from_bits_truncate(1 | 128),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Rows of fly's CSV log as (phase, sent).
fn log_rows(log: &Path) -> Vec<(String, bool)> {
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[1].to_string(), c[18] == "1")
        })
        .collect()
}

/// fly's log as its phases, each run of equal phases once.
fn phase_runs(log: &Path) -> Vec<String> {
    let mut runs: Vec<String> = Vec::new();
    for (phase, _) in log_rows(log) {
        if runs.last() != Some(&phase) {
            runs.push(phase);
        }
    }
    runs
}

/// A ground station (system 255) sends the sitl's `--gcs` port a COMMAND_LONG for the vehicle.
fn gcs_command(gcs: u16, command: MavCmd, param1: f32, param2: f32) {
    let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1,
        param2,
        command,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let gs = UdpSocket::bind("127.0.0.1:0").unwrap();
    gs.send_to(&frame(255, 190, &cmd), ("127.0.0.1", gcs)).unwrap();
}

/// The vehicle entered OFFBOARD once, on fly's request, and left it for hold on fly's request:
/// no failsafe, no takeover.
fn assert_offboard_by_command_then_hold_by_command(r: &serde_json::Value, context: &str) {
    let expected: Vec<(String, String, String)> = vec![
        ("AUTO.LOITER".into(), "OFFBOARD".into(), "command".into()),
        ("OFFBOARD".into(), "AUTO.LOITER".into(), "command".into()),
    ];
    assert_eq!(mode_events(r), expected, "{context}");
    assert_eq!(r["failsafes"], 0, "{context}");
}

/// fly's log ends in offboard, then the deliberate stop: hold requested (`stopping`), then the
/// hand-over.
fn assert_log_ends_in_a_deliberate_stop(log: &Path) {
    let runs = phase_runs(log);
    assert!(runs.ends_with(&["offboard".into(), "stopping".into(), "handed_over".into()]), "{runs:?}");
}

fn mode_events(r: &serde_json::Value) -> Vec<(String, String, String)> {
    r["mode_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (e["from"].as_str().unwrap().into(), e["to"].as_str().unwrap().into(), e["reason"].as_str().unwrap().into())
        })
        .collect()
}

/// Waits (at most ~20 s) until fly's log shows the offboard phase; the log is flushed on every
/// event. Returns `fly`; if it never got there, kills it and fails with the log's phases and
/// fly's output.
fn wait_for_offboard(log: &Path, what: &str, fly: Proc) -> Proc {
    let entered = (0..400).any(|_| {
        std::thread::sleep(Duration::from_millis(50));
        std::fs::read_to_string(log).is_ok_and(|t| t.lines().any(|l| l.split(',').nth(1) == Some("offboard")))
    });
    if !entered {
        let phases = if log.exists() { format!("{:?}", phase_runs(log)) } else { "no log".into() };
        fly.signal(libc::SIGKILL);
        let (_, out, err) = fly.output();
        panic!("{what}: fly did not reach offboard; its log's phases: {phases}\n{out}{err}");
    }
    fly
}

/// Every setpoint fly's log says it sent reached the vehicle: the vehicle's count equals the
/// log's (one may be in flight when fly's log closes), and fly's MAVLink sequence numbers show
/// no frame lost on the way.
fn assert_every_setpoint_arrived(log: &Path, r: &serde_json::Value) {
    let sent = log_rows(log).iter().filter(|(_, sent)| *sent).count() as u64;
    let received = r["setpoints_received"].as_u64().unwrap();
    assert!(received <= sent && received + 1 >= sent, "fly logged {sent} setpoints sent, the vehicle got {received}");
    assert_eq!(r["sequence_gaps"], 0, "frames lost between fly and the vehicle");
}

/// In fly's own log, one setpoint per control period while in offboard: (at least 99 % of) the
/// offboard rows sent, and the median step of its clock between them is `TS` (a median: a loaded machine's stalls
/// do not move it).
fn assert_one_setpoint_per_period(log: &Path) {
    let text = std::fs::read_to_string(log).unwrap();
    let rows: Vec<(f64, bool)> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[1] == "offboard").then(|| (c[0].parse::<f64>().unwrap(), c[18] == "1"))
        })
        .collect();
    assert!(rows.len() > 100, "{} offboard rows", rows.len());
    let unsent = rows.iter().filter(|(_, sent)| !sent).count();
    assert!(unsent * 100 <= rows.len(), "{unsent} of {} offboard periods without a setpoint", rows.len());
    let mut dt: Vec<f64> = rows.windows(2).map(|w| w[1].0 - w[0].0).collect();
    dt.sort_by(f64::total_cmp);
    let median = dt[dt.len() / 2];
    assert!((median / TS - 1.0).abs() < 0.1, "median period {median} s, TS {TS} s");
}

/// Listens where the sitl sends its ground-station link (`--gcs udpout:...`): the PX4 modes its
/// heartbeats showed, in order, each once.
struct Observer {
    port: u16,
    modes: Arc<std::sync::Mutex<Vec<u32>>>,
    stop: Arc<AtomicBool>,
}

impl Observer {
    fn start() -> Observer {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
        let port = sock.local_addr().unwrap().port();
        let (modes, stop) = (Arc::new(std::sync::Mutex::new(Vec::new())), Arc::new(AtomicBool::new(false)));
        let (m, st) = (modes.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !st.load(Ordering::Relaxed) {
                let Ok(n) = sock.recv(&mut buf) else { continue };
                let mut rd = mavlink::MavlinkReader::new(&buf[..n]);
                while let Ok((_, msg)) = rd.read_any_message::<MavMessage>() {
                    if let MavMessage::HEARTBEAT(hb) = msg {
                        let mut v = m.lock().unwrap();
                        if v.last() != Some(&hb.custom_mode) {
                            v.push(hb.custom_mode);
                        }
                    }
                }
            }
        });
        Observer { port, modes, stop }
    }

    fn url(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }

    /// Waits (at most `timeout` s) until the heartbeats have shown `modes` in this order.
    fn wait_for(&self, modes: &[Px4Mode], timeout: f64) {
        let start = Instant::now();
        while start.elapsed().as_secs_f64() < timeout {
            let seen = self.modes.lock().unwrap().clone();
            let mut it = seen.iter();
            if modes.iter().all(|m| it.any(|c| *c == m.custom_mode())) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let seen: Vec<&str> = self.modes.lock().unwrap().iter().map(|c| Px4Mode::from_custom_mode(*c).name()).collect();
        panic!("the vehicle's heartbeats did not show {modes:?} within {timeout} s: {seen:?}");
    }
}

impl Drop for Observer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

#[test]
fn fan_gust_hover_over_mavlink_matches_the_in_process_simulation() {
    // fly flies the offset-free MPC by default: `aware+i` in process.
    use windmpc_sim::closed_loop::{ControllerKind, RunConfig, Site, run};
    use windmpc_sim::experiments::fields::{FieldSpec, build};
    use windmpc_sim::wind_field::FanSetting;
    let (port, seed) = (free_udp_port(), 3u64);
    let dir = scratch("fan");
    let (log, cfg) = (dir.join("fly.csv"), dir.join("fly.toml"));
    // The in-process experiments fly the indoor pitot profile. A loaded 2-core machine can stall
    // either process for a few hundred ms; this test is about the gust, not about a stale state
    // (that is `lost_telemetry_...`), so fly waits 0.5 s before it calls the state stale.
    std::fs::write(&cfg, "[telemetry]\npitot_profile = \"indoor\"\nstate_timeout = 0.5\n").unwrap();
    let (from, window) = (2.0, 20.0);
    let s = Sitl::start(
        port,
        &[
            "--wind",
            "fan:high",
            "--seed",
            &seed.to_string(),
            // Outlives fly (its duration and its hand-over, which waits for PX4's 1 Hz heartbeat).
            "--duration",
            &secs(START_SLACK + from + window + 8.0),
            "--eval-from",
            "2",
            "--eval-for",
            "20",
        ],
        &dir,
    );
    // In OFFBOARD through the window, whenever it is entered within START_SLACK.
    let f = fly(port, START_SLACK + from + window + 4.0, &log, Some(&cfg));
    let fly_out = f.finish();
    let (sitl_out, r) = s.finish();
    eprintln!("{sitl_out}\n{}", fly_out.lines().last().unwrap_or(""));

    assert_eq!(mode_events(&r)[0], ("AUTO.LOITER".into(), "OFFBOARD".into(), "command".into()), "{sitl_out}");
    assert_eq!(r["failsafes"], 0);
    assert_eq!(r["lost"], false);
    // 20 s of hover evaluated on the vehicle's sim clock, one sample per control period.
    let samples = r["eval_samples"].as_u64().unwrap();
    assert!((samples as f64 - window / TS).abs() <= 1.0, "{samples} samples, {} expected", window / TS);
    assert_every_setpoint_arrived(&log, &r);
    assert_one_setpoint_per_period(&log);

    let model = windmpc_model::Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let field = build(&FieldSpec::FanSetting { fan: FanSetting::High, seed, duration: 100.0 }).unwrap();
    let mut rc =
        RunConfig::new(ControllerKind::AwareI, windmpc_sim::BoomConfig::from_model(&model), window, seed, Site::Indoor);
    rc.settle = from;
    let in_process = run(&model, &*field.field, &rc).unwrap();
    let (e2e_x, sim_x) = (r["rmse"][0].as_f64().unwrap(), in_process.rmse[0]);
    eprintln!("x RMSE: over MAVLink {e2e_x:.4} m, in process {sim_x:.4} m (ratio {:.3})", e2e_x / sim_x);
    assert!(in_process.lost.is_none());
    assert!((e2e_x / sim_x - 1.0).abs() <= 0.25, "x RMSE over MAVLink {e2e_x} m vs in process {sim_x} m");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn killing_fly_triggers_the_failsafe_and_a_new_fly_resumes_offboard() {
    let port = free_udp_port();
    let dir = scratch("loss");
    let (log1, log2) = (dir.join("fly1.csv"), dir.join("fly2.csv"));
    let obs = Observer::start();
    // The sitl outlives the steps below with room to spare; each step waits on the event before.
    let cfg = loaded_config(&dir);
    let s = Sitl::start(port, &["--duration", &secs(2.0 * START_SLACK + 20.0), "--gcs", &obs.url()], &dir);
    let f1 = fly(port, 60.0, &log1, Some(&cfg));
    let f1 = wait_for_offboard(&log1, "the first fly", f1);
    obs.wait_for(&[Px4Mode::OFFBOARD], 10.0);
    f1.kill();
    // COM_OF_LOSS_T (1 s) later the vehicle fails safe; its next heartbeat shows it.
    obs.wait_for(&[Px4Mode::OFFBOARD, Px4Mode::HOLD], 10.0);
    let f2 = fly(port, START_SLACK + 4.0, &log2, Some(&cfg));
    let fly2 = f2.finish();
    let (sitl_out, r) = s.finish();
    assert_eq!(
        mode_events(&r),
        vec![
            ("AUTO.LOITER".into(), "OFFBOARD".into(), "command".into()),
            ("OFFBOARD".into(), "AUTO.LOITER".into(), "failsafe: offboard setpoints lost".into()),
            ("AUTO.LOITER".into(), "OFFBOARD".into(), "command".into()),
            // The second fly ran out of --duration and handed over politely.
            ("OFFBOARD".into(), "AUTO.LOITER".into(), "command".into()),
        ],
        "{sitl_out}"
    );
    assert_eq!(r["failsafes"], 1);
    assert_eq!(r["offboard_entries"], 2);
    assert!(fly2.contains("offboard entered"), "{fly2}");
    assert!(fly2.contains("stopping: handed over to PX4 AUTO.LOITER"), "{fly2}");
    // The second fly held the vehicle in offboard until it stopped: at least 3 s of its 8 at the
    // model's rate (s500 30 Hz, hexa 20 Hz).
    let rows = log_rows(&log2);
    let offboard = rows.iter().filter(|(p, sent)| p == "offboard" && *sent).count();
    assert!(offboard as f64 > 3.0 / mpc_generated::generated::TS, "{offboard} setpoints in offboard");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pilot_takeover_stops_the_setpoints_within_one_period() {
    let (port, gcs) = (free_udp_port(), free_udp_port());
    let dir = scratch("takeover");
    let log = dir.join("fly.csv");
    // A pilot: an RC (POSCTL needs one), the vehicle starts in POSCTL.
    let cfg = loaded_config(&dir);
    let s = Sitl::start(
        port,
        &["--duration", &secs(START_SLACK + 13.0), "--rc", "--gcs", &format!("udpin:127.0.0.1:{gcs}")],
        &dir,
    );
    let f = fly(port, START_SLACK + 10.0, &log, Some(&cfg));
    let f = wait_for_offboard(&log, "takeover", f);
    std::thread::sleep(Duration::from_secs(2));
    // The pilot's ground station: DO_SET_MODE POSCTL (param1 custom flag, param2 main mode 3).
    gcs_command(gcs, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 3.0);
    let fly_out = f.finish();
    let (sitl_out, r) = s.finish();
    let events = r["mode_events"].as_array().unwrap();
    assert_eq!(events.len(), 2, "{sitl_out}");
    assert_eq!((events[1]["from"].as_str(), events[1]["to"].as_str()), (Some("OFFBOARD"), Some("POSCTL")));
    // After the heartbeat that announced POSCTL (PX4's 1 Hz one), at most what one period had in
    // flight arrives.
    let after = events[1]["setpoints_after"].as_u64().unwrap();
    assert!(after <= 2, "{after} setpoints after the takeover");
    assert!(fly_out.contains("pilot took over (mode POSCTL)"), "{fly_out}");
    let rows = log_rows(&log);
    let first = rows.iter().position(|(p, _)| p == "pilot_took_over").expect("takeover logged");
    assert!(rows[first..].iter().all(|(_, sent)| !sent), "no setpoint after the takeover was seen");
    assert!(rows[..first].iter().any(|(p, sent)| p == "offboard" && *sent));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Sends, until `stop`, to fly's port: another system claiming POSCTL and an absurd position,
/// unsigned frames from the autopilot's own ids (when `spoof_autopilot`), random bytes,
/// truncated frames and frames with a wrong CRC.
fn stranger(port: u16, seconds: f64, spoof_autopilot: bool) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        let posctl = heartbeat(3 << 16);
        let far =
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA { time_boot_ms: 1, x: 50.0, ..Default::default() });
        let start = Instant::now();
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut sent = 0u64;
        while start.elapsed().as_secs_f64() < seconds {
            let mut datagrams = vec![frame(42, 1, &posctl), frame(42, 1, &far)];
            if spoof_autopilot {
                datagrams.push(frame(1, 1, &posctl));
                datagrams.push(frame(1, 1, &far));
            }
            let good = frame(1, 1, &posctl);
            datagrams.push(good[..good.len() / 2].to_vec());
            let mut bad = good.clone();
            let n = bad.len();
            bad[n - 2] ^= 0x5a;
            datagrams.push(bad);
            let random: Vec<u8> = (0..(x % 280) as usize)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    if x.is_multiple_of(7) { 0xfd } else { x as u8 }
                })
                .collect();
            datagrams.push(random);
            for d in &datagrams {
                let _ = sock.send_to(d, ("127.0.0.1", port));
                sent += 1;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        sent
    })
}

/// A counter from fly's closing line (`fly: done: ... key N ...`).
fn summary_count(fly_out: &str, key: &str) -> u64 {
    let line = fly_out.lines().find(|l| l.starts_with("fly: done")).expect("summary line");
    let tail = &line[line.find(&format!(" {key} ")).expect(key) + key.len() + 2..];
    tail.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

#[test]
fn strangers_and_garbage_change_nothing() {
    let port = free_udp_port();
    let dir = scratch("strangers");
    let log = dir.join("fly.csv");
    // The sitl outlives fly by 4 s: fly's start, its run and the hand-over at its end must fit
    // in it on a loaded machine.
    let cfg = loaded_config(&dir);
    let s = Sitl::start(port, &["--duration", &secs(START_SLACK + 15.0)], &dir);
    let f = fly(port, START_SLACK + 11.0, &log, Some(&cfg));
    // The noise while fly is in control.
    let f = wait_for_offboard(&log, "strangers", f);
    let noise = stranger(port, 5.0, false);
    let fly_out = f.finish();
    let sent = noise.join().unwrap();
    let (sitl_out, r) = s.finish();
    assert!(sent > 1000);
    // Entered once, left only when fly stopped and handed over (no takeover, no failsafe).
    assert_offboard_by_command_then_hold_by_command(&r, &sitl_out);
    assert!(summary_count(&fly_out, "other_system") > 200, "{fly_out}");
    assert!(!fly_out.contains("pilot took over"), "{fly_out}");
    // In offboard until the end, then the deliberate stop: hold requested, then seen.
    assert_log_ends_in_a_deliberate_stop(&log);
    // Setpoints kept flowing to the vehicle: all of them arrived, one per period.
    assert_every_setpoint_arrived(&log, &r);
    assert_one_setpoint_per_period(&log);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_signing_unsigned_frames_posing_as_the_autopilot_are_dropped() {
    let port = free_udp_port();
    let dir = scratch("signing");
    let (log, key, cfg) = (dir.join("fly.csv"), dir.join("key"), dir.join("fly.toml"));
    std::fs::write(&key, "8f2b9c6d0e1a4b3c5d7e9f0a1b2c3d4e5f60718293a4b5c6d7e8f90a1b2c3d4e\n").unwrap();
    // A key only its owner may read, as fly and the sitl require (ssh's rule).
    std::fs::set_permissions(&key, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
    std::fs::write(&cfg, format!("[telemetry]\nstate_timeout = 0.5\n[signing]\nkey_file = \"{}\"\n", key.display()))
        .unwrap();
    let s = Sitl::start(port, &["--duration", &secs(START_SLACK + 15.0), "--signing-key", key.to_str().unwrap()], &dir);
    let f = fly(port, START_SLACK + 11.0, &log, Some(&cfg));
    let f = wait_for_offboard(&log, "signing", f);
    let noise = stranger(port, 5.0, true);
    let fly_out = f.finish();
    noise.join().unwrap();
    let (sitl_out, r) = s.finish();
    // Signed traffic flew the vehicle; the spoofed unsigned POSCTL heartbeats did nothing.
    assert_eq!(r["offboard_entries"], 1, "{sitl_out}");
    // Entered once, left only when fly stopped and handed over (no takeover, no failsafe).
    assert_offboard_by_command_then_hold_by_command(&r, &sitl_out);
    assert!(summary_count(&fly_out, "unsigned") > 200, "{fly_out}");
    assert!(!fly_out.contains("pilot took over"), "{fly_out}");
    // In offboard until the end, then the deliberate stop: hold requested, then seen.
    assert_log_ends_in_a_deliberate_stop(&log);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lost_telemetry_flies_the_shifted_solution_then_hands_over_to_hold() {
    let (port, gcs) = (free_udp_port(), free_udp_port());
    let dir = scratch("stale");
    let log = dir.join("fly.csv");
    let s =
        Sitl::start(port, &["--duration", &secs(START_SLACK + 12.0), "--gcs", &format!("udpin:127.0.0.1:{gcs}")], &dir);
    let f = fly(port, START_SLACK + 10.0, &log, None);
    let f = wait_for_offboard(&log, "lost telemetry", f);
    std::thread::sleep(Duration::from_secs(3));
    // A ground station switches the state streams off: fly's estimate goes stale.
    for id in [32.0, 31.0, 331.0] {
        gcs_command(gcs, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id, -1.0);
    }
    let fly_out = f.finish();
    let (sitl_out, r) = s.finish();
    // fly handed over by command before PX4's offboard-loss timeout (no failsafe).
    assert_offboard_by_command_then_hold_by_command(&r, &sitl_out);
    assert!(fly_out.contains("handed over to PX4 AUTO.LOITER (its ack or heartbeat)"), "{fly_out}");
    assert!(!fly_out.contains("stopping: handed over"), "{fly_out}");
    let text = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (sent, setpoint, status) = (col("sent"), col("setpoint"), col("solver_status"));
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    // Stale ticks flew the shifted solution (sent, fallback counter rising) ...
    let stale = |r: &&Vec<&str>| r[status] == "stale_state" && r[sent] == "1";
    let shifted = rows.iter().filter(stale).filter(|r| r[setpoint] == "mpc").count();
    assert!((5..=10).contains(&shifted), "{shifted} shifted setpoints sent on a stale state");
    // ... then level attitude with hover thrust until PX4's heartbeat showed the hold (PX4 keeps
    // flying the last setpoint in OFFBOARD, so they never lapse; at most its 1 Hz heartbeat's
    // worth, a wide margin for a loaded machine).
    let level = rows.iter().filter(stale).filter(|r| r[setpoint] == "level").count();
    assert!((1..=90).contains(&level), "{level} level setpoints while PX4 was still in OFFBOARD");
    let first = rows.iter().position(|r| r[1] == "handed_over").expect("hand-over logged");
    assert!(rows[first..].iter().all(|r| r[sent] == "0"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn over_tcp_fly_connects_to_the_vehicle_flies_offboard_and_stops_in_hold() {
    // PX4 (here the sitl) listens on TCP, as mavlink-router and PX4's TCP port do; fly connects.
    let url = format!("127.0.0.1:{}", free_tcp_port());
    let dir = scratch("tcp");
    let log = dir.join("fly.csv");
    let cfg = loaded_config(&dir);
    let s = Sitl::start_on(&format!("tcpin:{url}"), &["--duration", &secs(START_SLACK + 11.0)], &dir);
    let fly_out = fly_on(&format!("tcpout:{url}"), START_SLACK + 7.0, &log, Some(&cfg)).finish();
    let (sitl_out, r) = s.finish();
    assert_offboard_by_command_then_hold_by_command(&r, &format!("{sitl_out}\n{fly_out}"));
    assert_eq!((summary_count(&fly_out, "connections"), summary_count(&fly_out, "io_errors")), (1, 0), "{fly_out}");
    assert_every_setpoint_arrived(&log, &r);
    assert_one_setpoint_per_period(&log);
    assert_log_ends_in_a_deliberate_stop(&log);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `fly --strict` against the sitl's parameters (PX4 SITL v1.12's): the pre-flight check passes
/// (printed, in the log's column and its companion file) and fly takes the vehicle; with
/// COM_OBL_ACT set to -1 (no offboard-loss action) it refuses: exit 4, no OFFBOARD ever.
#[test]
fn strict_flies_on_the_sitls_parameters_and_refuses_a_disabled_offboard_loss_action() {
    let dir = scratch("strict");
    let run = |name: &str, sitl_args: &[&str]| {
        let port = free_udp_port();
        let log = dir.join(format!("{name}.csv"));
        let mut args = vec!["--duration", "18"];
        args.extend_from_slice(sitl_args);
        let s = Sitl::start(port, &args, &dir);
        let mut c = Command::new(BIN);
        c.args(["fly", "--strict", "--connect", &format!("udpin:127.0.0.1:{port}"), "--duration", "14"]);
        c.arg("--log").arg(&log).arg("--config").arg(loaded_config(&dir));
        let (status, _, err) = support::Proc::spawn("fly --strict", &mut c).output();
        let (_, r) = s.finish();
        (status, err, r, log)
    };
    let (status, err, r, log) = run("pass", &[]);
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(err.contains("pre-flight check of PX4's parameters: 0 warnings"), "{err}");
    assert!(err.contains("fly: pre-flight: ok COM_OF_LOSS_T = "), "{err}");
    assert!(r["offboard_entries"].as_u64() >= Some(1), "--strict flew after the check: {r}");
    let file = std::fs::read_to_string(dir.join("pass.csv.preflight.txt")).unwrap();
    assert!(file.contains("note MAV_x_RATE") && file.contains("ok MAV_TYPE = 2"), "{file}");
    let text = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let offboard: Vec<&Vec<&str>> = rows.iter().filter(|c| c[col("phase")] == "offboard").collect();
    assert!(!offboard.is_empty() && offboard.iter().all(|c| c[col("preflight_warnings")] == "0"));
    // PX4's time on every row in control: the sitl's clock, one period apart.
    let ms: Vec<f64> = offboard.iter().map(|c| c[col("px4_time_boot_ms")].parse().unwrap()).collect();
    assert!(ms.windows(2).all(|w| w[1] > w[0]), "px4_time_boot_ms not increasing");

    let (status, err, r, _) = run("refused", &["--param", "COM_OBL_ACT=-1"]);
    assert_eq!(status.code(), Some(4), "{err}");
    assert!(err.contains("WARNING COM_OBL_ACT = -1"), "{err}");
    assert_eq!(r["offboard_entries"], 0, "{r}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A fly started on an armed vehicle with neither PX4's SENS_DPRES_OFF (not asked for:
/// `pitot_offset_from_px4 = false`) nor a configured offset never tares: no zero, so the preview
/// is refused, said loudly at start, and every row says `no_zero` with a zero preview; the
/// wind-unaware MPC still flies.
#[test]
fn an_armed_start_without_a_pitot_zero_flies_without_the_preview_and_says_so() {
    let port = free_udp_port();
    let dir = scratch("no-zero");
    let log = dir.join("fly.csv");
    let cfg = dir.join("fly.toml");
    std::fs::write(&cfg, "[telemetry]\nstate_timeout = 0.5\npitot_offset_from_px4 = false\n").unwrap();
    let s = Sitl::start(port, &["--duration", &secs(START_SLACK + 6.0), "--wind", "steady:4"], &dir);
    let err = fly(port, START_SLACK + 4.0, &log, Some(&cfg)).finish();
    let (_, r) = s.finish();
    assert!(err.contains("event: WARNING: the pitot has no zero offset"), "{err}");
    assert!(err.contains("fly flies the wind-unaware MPC"), "{err}");
    assert!(r["offboard_entries"].as_u64() >= Some(1), "{r}");
    let text = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let offboard: Vec<&Vec<&str>> = rows.iter().filter(|c| c[col("phase")] == "offboard").collect();
    assert!(offboard.len() > 30, "{} rows in offboard", offboard.len());
    assert!(offboard.iter().all(|c| c[col("preview_status")] == "no_zero" && c[col("preview_w0")] == "0.0000"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigint_requests_hold_streams_until_it_shows_and_closes_a_complete_log() {
    deliberate_stop(free_udp_port(), libc::SIGINT, "SIGINT", 130);
}

#[test]
fn sigterm_stops_the_same_way_and_exits_0() {
    deliberate_stop(free_udp_port(), libc::SIGTERM, "SIGTERM", 0);
}

/// Sends `signal` to a fly in offboard: it requests hold, streams setpoints until PX4 shows it,
/// closes a complete log and exits with `code`.
fn deliberate_stop(port: u16, signal: i32, name: &str, code: i32) {
    let dir = scratch(&name.to_lowercase());
    let log = dir.join("fly.csv");
    let cfg = loaded_config(&dir);
    let s = Sitl::start(port, &["--duration", &secs(START_SLACK + 10.0)], &dir);
    // Longer than the sitl runs: only the signal ends this fly.
    let f = fly(port, 60.0, &log, Some(&cfg));
    // The log is flushed on every event, so offboard entry shows in the file.
    let f = wait_for_offboard(&log, "deliberate stop", f);
    std::thread::sleep(Duration::from_secs(2));
    f.signal(signal);
    let (status, _, fly_err) = f.output();
    let (sitl_out, r) = s.finish();
    assert_eq!(status.code(), Some(code), "fly after {name}:\n{fly_err}");
    // The vehicle was asked for hold (a command, not the offboard-loss failsafe).
    assert_offboard_by_command_then_hold_by_command(&r, &sitl_out);
    // Setpoints stopped once the hold showed: at most what one period had in flight.
    let after = r["mode_events"][1]["setpoints_after"].as_u64().unwrap();
    assert!(after <= 2, "{after} setpoints after the hold");
    assert!(fly_err.contains("stopping: handed over to PX4 AUTO.LOITER"), "{fly_err}");
    assert!(fly_err.contains(&format!("fly: stopped: {name}; PX4 shows AUTO.LOITER")), "{fly_err}");
    // The log is complete: every row has the header's columns, the last one included, and it
    // ends on the hand-over after setpoints kept flowing while stopping.
    let text = std::fs::read_to_string(&log).unwrap();
    let columns = windmpc_runtime::mavlink::flight::log::HEADER.split(',').count();
    assert!(text.ends_with('\n'));
    assert!(text.lines().all(|l| l.split(',').count() == columns));
    let last: Vec<&str> = text.lines().last().unwrap().split(',').collect();
    assert!(last[0].parse::<f64>().is_ok_and(|t| t > 2.0), "{last:?}");
    assert_eq!(last[1], "handed_over", "{last:?}");
    let deadline_miss = windmpc_runtime::mavlink::flight::log::HEADER.split(',').position(|c| c == "deadline_miss");
    assert!(matches!(last[deadline_miss.unwrap()], "0" | "1"), "{last:?}");
    // The last row is the end row, naming the signal (the hand-over's phase kept beside it).
    let end_reason = windmpc_runtime::mavlink::flight::log::HEADER.split(',').position(|c| c == "end_reason").unwrap();
    assert_eq!(last[end_reason], name.to_lowercase(), "{last:?}");
    assert_log_ends_in_a_deliberate_stop(&log);
    let rows = log_rows(&log);
    let last_sent = rows.iter().rposition(|(_, sent)| *sent).unwrap();
    assert_eq!(rows[last_sent].0, "stopping", "the last setpoint went out while stopping");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Plays an autopilot already in OFFBOARD and armed that never answers a command: every period a
/// heartbeat, the position and the attitude of a vehicle hovering still, until `stop`; counts
/// the DO_SET_MODE requests it gets in `set_mode`.
fn deaf_autopilot(port: u16, stop: Arc<AtomicBool>, set_mode: Arc<AtomicU64>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_nonblocking(true).unwrap();
        let start = Instant::now();
        let mut buf = [0u8; 2048];
        while !stop.load(Ordering::Relaxed) {
            let time_boot_ms = start.elapsed().as_millis() as u32 + 1000;
            let pos = LOCAL_POSITION_NED_DATA { time_boot_ms, z: -1.0, ..Default::default() };
            let att = ATTITUDE_QUATERNION_DATA { time_boot_ms, q1: 1.0, ..Default::default() };
            for m in [heartbeat(6 << 16), MavMessage::LOCAL_POSITION_NED(pos), MavMessage::ATTITUDE_QUATERNION(att)] {
                let _ = sock.send_to(&frame(1, 1, &m), ("127.0.0.1", port));
            }
            while let Ok(n) = sock.recv(&mut buf) {
                let mut r = mavlink::MavlinkReader::new(&buf[..n]);
                while let Ok((_, m)) = r.read_any_message::<MavMessage>() {
                    if let MavMessage::COMMAND_LONG(c) = m {
                        set_mode.fetch_add(u64::from(c.command == MavCmd::MAV_CMD_DO_SET_MODE), Ordering::Relaxed);
                    }
                }
            }
            std::thread::sleep(Duration::from_secs_f64(TS));
        }
    })
}

#[test]
fn a_second_sigint_cuts_a_stop_the_autopilot_never_answers_short() {
    let port = free_udp_port();
    let dir = scratch("second-sigint");
    let (log, cfg) = (dir.join("fly.csv"), dir.join("fly.toml"));
    // Without the second signal this stop would stream for a minute.
    std::fs::write(&cfg, "[thrust]\nhover_throttle = 0.5\n[offboard]\nhandover_timeout = 60.0\n").unwrap();
    let (stop, requests) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
    let px4 = deaf_autopilot(port, stop.clone(), requests.clone());
    let f = fly(port, 120.0, &log, Some(&cfg));
    let f = wait_for_offboard(&log, "the vehicle already in offboard", f);
    std::thread::sleep(Duration::from_secs(1));
    f.signal(libc::SIGINT);
    // The second signal once the autopilot got the hold request (fly is stopping).
    let requested = (0..200).any(|_| {
        std::thread::sleep(Duration::from_millis(20));
        requests.load(Ordering::Relaxed) >= 1
    });
    assert!(requested, "no DO_SET_MODE after SIGINT");
    std::thread::sleep(Duration::from_millis(200));
    f.signal(libc::SIGINT);
    let (status, _, fly_err) = f.output();
    stop.store(true, Ordering::Relaxed);
    px4.join().unwrap();
    assert_eq!(status.code(), Some(130), "{fly_err}");
    assert!(fly_err.contains("stopping: requested PX4 AUTO.LOITER"), "{fly_err}");
    assert!(fly_err.contains("stopping: cut short by a second signal before PX4 showed AUTO.LOITER"), "{fly_err}");
    assert!(fly_err.contains("fly: stopped: SIGINT; cut short by a second signal"), "{fly_err}");
    // Streamed while stopping, then nothing: the last row is the hand-over, no setpoint in it.
    assert_log_ends_in_a_deliberate_stop(&log);
    let rows = log_rows(&log);
    let last_sent = rows.iter().rposition(|(_, sent)| *sent).unwrap();
    assert_eq!(rows[last_sent].0, "stopping");
    assert!(rows[last_sent + 1..].iter().all(|(p, _)| p == "handed_over"), "{:?}", &rows[last_sent..]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A TCP relay from `listen` to `upstream`, one client at a time, that can be cut: while cut it
/// closes both connections and listens nowhere (connections are refused), as a link that went
/// down. Each byte is copied as it comes.
struct Relay {
    cut: Arc<AtomicBool>,
    done: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Relay {
    fn start(listen: u16, upstream: u16) -> Relay {
        use std::io::{Read, Write};
        use std::net::{Shutdown, TcpListener, TcpStream};
        let (cut, done) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
        let (c, d) = (cut.clone(), done.clone());
        let thread = std::thread::spawn(move || {
            while !d.load(Ordering::Relaxed) {
                if c.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
                let listener = TcpListener::bind(("127.0.0.1", listen)).unwrap();
                listener.set_nonblocking(true).unwrap();
                let client = loop {
                    match listener.accept() {
                        Ok((s, _)) => break Some(s),
                        Err(_) if !d.load(Ordering::Relaxed) => std::thread::sleep(Duration::from_millis(10)),
                        Err(_) => break None,
                    }
                };
                drop(listener);
                let Some(client) = client else { return };
                client.set_nonblocking(false).unwrap();
                // The vehicle may not listen yet (a sitl still starting when fly connects): retry,
                // as a relay that gave up would leave fly connected to nothing.
                let server = loop {
                    match TcpStream::connect(("127.0.0.1", upstream)) {
                        Ok(s) => break Some(s),
                        Err(_) if !d.load(Ordering::Relaxed) => std::thread::sleep(Duration::from_millis(20)),
                        Err(_) => break None,
                    }
                };
                let Some(server) = server else { return };
                let pump = |mut from: TcpStream, mut to: TcpStream| {
                    std::thread::spawn(move || {
                        let mut buf = [0u8; 4096];
                        while let Ok(n @ 1..) = from.read(&mut buf) {
                            if to.write_all(&buf[..n]).is_err() {
                                break;
                            }
                        }
                    })
                };
                let up = pump(client.try_clone().unwrap(), server.try_clone().unwrap());
                let down = pump(server.try_clone().unwrap(), client.try_clone().unwrap());
                while !c.load(Ordering::Relaxed) && !d.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(10));
                }
                for s in [&client, &server] {
                    let _ = s.shutdown(Shutdown::Both);
                }
                let _ = (up.join(), down.join());
            }
        });
        Relay { cut, done, thread: Some(thread) }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[test]
fn a_tcp_outage_makes_fly_hand_over_then_it_reconnects_and_leaves_the_vehicle_in_hold() {
    let (vehicle, relay_port) = (free_tcp_port(), free_tcp_port());
    let dir = scratch("outage");
    let (log, cfg) = (dir.join("fly.csv"), dir.join("fly.toml"));
    // As the fan test: this file's tests run at once on 2 cores, and a stalled process must not
    // make fly call the state stale before the outage this test is about (4.5 s, still far
    // beyond 0.5 s).
    std::fs::write(&cfg, "[telemetry]\nstate_timeout = 0.5\n").unwrap();
    let s = Sitl::start_on(&format!("tcpin:127.0.0.1:{vehicle}"), &["--duration", &secs(START_SLACK + 16.0)], &dir);
    let relay = Relay::start(relay_port, vehicle);
    let f = fly_on(&format!("tcpout:127.0.0.1:{relay_port}"), START_SLACK + 12.0, &log, Some(&cfg));
    let f = wait_for_offboard(&log, "over the relay", f);
    std::thread::sleep(Duration::from_secs(2));
    // The link is down for 4.5 s: longer than fly's state timeout (0.5 s here) and fallback, than
    // PX4's offboard-loss timeout (1 s) and than fly's heartbeat timeout (3 s).
    relay.cut.store(true, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(4500));
    relay.cut.store(false, Ordering::Relaxed);
    let fly_out = f.finish();
    let (sitl_out, r) = s.finish();
    drop(relay);
    // The vehicle failed safe to hold during the outage (fly's hold request could not reach it)
    // and stayed there: fly, back on the link, did not switch it to OFFBOARD again.
    assert_eq!(
        mode_events(&r),
        vec![
            ("AUTO.LOITER".into(), "OFFBOARD".into(), "command".into()),
            ("OFFBOARD".into(), "AUTO.LOITER".into(), "failsafe: offboard setpoints lost".into()),
        ],
        "{sitl_out}\n{fly_out}"
    );
    assert_eq!(r["offboard_entries"], 1, "{sitl_out}");
    // fly's state went stale: the shifted solution, then the hand-over (passive from then on).
    // Its hold request could not reach PX4 over the dead link: fly says PX4 did not leave OFFBOARD
    // (never that it handed over), its setpoints stop after offboard.handover_timeout, and PX4's
    // offboard-loss failsafe decides (the hold above).
    assert!(
        fly_out.contains("the MPC cannot fly (solver failures, a stale or unusable state): requested PX4 AUTO.LOITER"),
        "{fly_out}"
    );
    assert!(fly_out.contains("PX4 did not leave OFFBOARD (asked for AUTO.LOITER)"), "{fly_out}");
    assert!(!fly_out.contains("handed over to PX4"), "{fly_out}");
    assert_eq!(fly_out.matches("offboard entered").count(), 1, "{fly_out}");
    // The link saw the loss and connected again.
    assert!(summary_count(&fly_out, "connections") >= 2, "{fly_out}");
    assert!(summary_count(&fly_out, "io_errors") >= 1, "{fly_out}");
    let rows = log_rows(&log);
    let first = rows.iter().position(|(p, _)| p == "handed_over").expect("the hand-over logged");
    assert!(rows[first..].iter().all(|(p, sent)| p == "handed_over" && !sent), "passive to the end");
    // ... with fresh telemetry again after reconnecting (the state column filled).
    let text = std::fs::read_to_string(&log).unwrap();
    let last: Vec<&str> = text.lines().last().unwrap().split(',').collect();
    assert!(last[4].parse::<f64>().is_ok_and(f64::is_finite), "no state after reconnecting: {last:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `fly` hovering in a steady 4 m/s wind on the sitl's plant (rotor drag, flapping and the
/// motors: forces the MPC's eq. (2) lacks), with `[control] integral` and `rotor_drag` on (the
/// default) and off (the paper's MPC): the model file's rotor drag and the disturbance estimate
/// remove the steady offset downwind.
#[test]
fn over_mavlink_integral_action_removes_the_steady_offset_of_a_steady_wind() {
    let mut mean_x = Vec::new();
    for integral in [false, true] {
        let port = free_udp_port();
        let dir = scratch(if integral { "steady-i" } else { "steady" });
        let (log, cfg) = (dir.join("fly.csv"), dir.join("fly.toml"));
        // Off: the paper's MPC, its eq. (2) without the model file's rotor drag too.
        std::fs::write(
            &cfg,
            format!("[telemetry]\nstate_timeout = 0.5\n[control]\nintegral = {integral}\nrotor_drag = {integral}\n"),
        )
        .unwrap();
        // The observer's time constant is 1 s: the window opens 6 s after the entry.
        let s = Sitl::start(
            port,
            &["--wind", "steady:4", "--duration", &secs(START_SLACK + 22.0), "--eval-from", "6", "--eval-for", "12"],
            &dir,
        );
        let f = fly(port, START_SLACK + 18.0, &log, Some(&cfg));
        let fly_out = f.finish();
        let (sitl_out, r) = s.finish();
        eprintln!(
            "integral = {integral}: {}\n{}",
            sitl_out.lines().last().unwrap_or(""),
            fly_out.lines().last().unwrap_or("")
        );
        assert_eq!(r["lost"], false);
        assert_eq!(r["failsafes"], 0);
        let samples = r["eval_samples"].as_u64().unwrap();
        assert!((samples as f64 - 12.0 / TS).abs() <= 1.0, "{samples} samples");
        mean_x.push(r["mean"][0].as_f64().unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }
    let (paper, offset_free) = (mean_x[0], mean_x[1]);
    eprintln!("mean x error: integral off {paper:.4} m, on {offset_free:.4} m");
    // Measured in process (runtime/sim/tests/sim_integral.rs): -0.14 m against a few mm.
    assert!(paper.abs() > 0.03, "the paper's MPC shows no offset to remove: {paper}");
    assert!(offset_free.abs() < 0.3 * paper.abs(), "integral on {offset_free} vs off {paper}");
}

/// `[control] heading_into_wind = true`: in a steady 4 m/s wind from 60 deg off the boom, `fly`
/// turns the vehicle into it (the tilt it needs to hold position says where the wind is from).
#[test]
fn over_mavlink_heading_control_turns_the_boom_into_a_crosswind() {
    let port = free_udp_port();
    let dir = scratch("heading");
    let (log, cfg) = (dir.join("fly.csv"), dir.join("fly.toml"));
    std::fs::write(&cfg, "[telemetry]\nstate_timeout = 0.5\n[control]\nheading_into_wind = true\n").unwrap();
    let s =
        Sitl::start(port, &["--wind", "steady:4", "--wind-dir", "60", "--duration", &secs(START_SLACK + 24.0)], &dir);
    // 5 s to read the push, 6 s for a 60 deg turn at 10 deg/s, with room for a loaded machine.
    let f = fly(port, START_SLACK + 20.0, &log, Some(&cfg));
    let fly_out = f.finish();
    let (sitl_out, r) = s.finish();
    eprintln!("{}\n{}", sitl_out.lines().last().unwrap_or(""), fly_out.lines().last().unwrap_or(""));
    assert_eq!(r["lost"], false);
    // The heading fly held last (its log's last row in control): after fly's stop the
    // vehicle's Hold turns to a heading of its own.
    let text = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (phase, psi, ref_psi) = (col("phase"), col("psi"), col("ref_psi"));
    let last = text.lines().skip(1).map(|l| l.split(',').collect::<Vec<_>>()).filter(|f| f[phase] == "offboard").last();
    let last = last.expect("fly was in control");
    let (yaw, reference) =
        (last[psi].parse::<f64>().unwrap().to_degrees(), last[ref_psi].parse::<f64>().unwrap().to_degrees());
    eprintln!("heading in control at the end {yaw:.1} deg (reference {reference:.1}), the wind from 60 deg");
    // The dead band is 10 deg.
    assert!((yaw - 60.0).abs() < 15.0, "heading {yaw} deg, the wind from 60 deg");
    assert!((reference - 60.0).abs() < 12.0, "reference {reference} deg, the wind from 60 deg");
    let _ = std::fs::remove_dir_all(&dir);
}
