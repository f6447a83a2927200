//! `windmpc fly` as a process against `tests/interop/px4_commander.py`, a pymavlink autopilot
//! that plays PX4's commander rules (Hold needs a global position, Position needs RC, Land is
//! always granted, refusals TEMPORARILY_REJECTED, heartbeat at 1 Hz, the offboard-loss failsafe
//! after COM_OF_LOSS_T = 1 s without a setpoint), over UDP loopback on ports the OS picks.
//!
//! Wall-clock runs: every bound below keeps a wide margin against a loaded 2-core machine (the
//! exact figures are checked in lockstep by `runtime/tests/fly_px4_rules.rs`); the measured
//! figures are printed. pymavlink comes from the pinned virtual environment the tests install
//! under `target/python-peers/` (one that cannot be installed fails the test).
use std::process::Command;

#[allow(dead_code)]
mod support;
use support::{Proc, fly, scratch};
mod ports;

fn script() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/interop/px4_commander.py")
}

struct Run {
    rep: serde_json::Value,
    fly_err: String,
    log: Vec<Vec<String>>,
}

/// fly for `fly_s` s against the commander for `ap_s` s with `args`.
fn run(name: &str, fly_s: f64, ap_s: f64, args: &[&str]) -> Run {
    // The peers are installed (once) before fly starts its clock.
    let python = support::python_peers::python();
    let port = ports::free_udp_port();
    let dir = scratch(name);
    let log = dir.join("flight.csv");
    let f = fly(port, fly_s, &log, None);
    let ap = Proc::spawn(
        "px4_commander.py",
        Command::new(&python)
            .arg(script())
            .args(["--port", &port.to_string(), "--duration", &ap_s.to_string()])
            .args(args),
    );
    let (status, out, err) = ap.output();
    assert!(status.success(), "px4_commander.py failed: {err}");
    let fly_err = f.finish();
    let rep: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    eprintln!("{name}: report {rep}");
    let text = std::fs::read_to_string(&log).unwrap();
    let log = text.lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect();
    let _ = std::fs::remove_dir_all(&dir);
    Run { rep, fly_err, log }
}

/// The index of a flight-log column.
fn column(name: &str) -> usize {
    windmpc_runtime::mavlink::flight::log::HEADER.split(',').position(|c| c == name).unwrap()
}

fn modes_asked(rep: &serde_json::Value) -> Vec<(f64, String, bool)> {
    rep["set_modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| (m["t"].as_f64().unwrap(), m["mode"].as_str().unwrap().to_string(), m["granted"].as_bool().unwrap()))
        .filter(|m| m.1 != "OFFBOARD")
        .collect()
}

fn change_to(rep: &serde_json::Value, mode: &str) -> Option<f64> {
    rep["changes"].as_array().unwrap().iter().find(|c| c["mode"] == mode).and_then(|c| c["t"].as_f64())
}

/// Indoors (no GPS, no RC), the state lost in OFFBOARD (the report's case): fly flies the
/// shifted plan, then asks Hold (refused), Position (refused), Land (granted), streaming all
/// along; PX4's offboard-loss failsafe never fires; fly says PX4 shows AUTO.LAND.
#[test]
fn indoors_the_lost_state_is_handed_over_to_land_without_a_failsafe() {
    let r = run("rules-indoors", 11.0, 10.0, &["--telemetry-until", "6"]);
    assert!(r.rep["offboard_t"].is_number(), "offboard entered");
    assert_eq!(r.rep["failsafe_t"], serde_json::Value::Null, "PX4's offboard-loss failsafe fired");
    let asked = modes_asked(&r.rep);
    let names: Vec<&str> = asked.iter().map(|m| m.1.as_str()).collect();
    assert_eq!(names, ["AUTO.LOITER", "POSCTL", "AUTO.LAND"], "{asked:?}");
    assert_eq!(r.rep["final_mode"], "AUTO.LAND");
    let gap = r.rep["max_gap_in_offboard"].as_f64().unwrap();
    assert!(gap < 0.5, "a {gap} s setpoint gap while PX4 was in OFFBOARD (COM_OF_LOSS_T is 1 s)");
    assert!(r.rep["setpoints_by_mask"]["7"].as_u64().unwrap_or(0) > 0, "level setpoints after the plan ran out");
    assert!(r.fly_err.contains("handed over to PX4 AUTO.LAND (its ack or heartbeat)"), "{}", r.fly_err);
    assert!(!r.fly_err.contains("handed over to PX4 AUTO.LOITER"), "{}", r.fly_err);
    let granted = change_to(&r.rep, "AUTO.LAND").unwrap();
    eprintln!(
        "indoors: first hand-over request to Land granted {:.3} s, max setpoint gap in OFFBOARD {:.1} ms",
        granted - asked[0].0,
        gap * 1e3
    );
    assert!(granted - asked[0].0 < 1.0, "Land granted {} s after the first request", granted - asked[0].0);
    // fly's log: handing over, then handed over (passive, nothing sent).
    let first = r.log.iter().position(|row| row[1] == "handed_over").expect("handed_over logged");
    assert!(r.log[first..].iter().all(|row| row[1] == "handed_over" && row[column("sent")] == "0"));
    let setpoint = |row: &Vec<String>| row[column("setpoint")].clone();
    assert!(r.log[..first].iter().any(|row| row[1] == "handing_over" && setpoint(row) == "level"));
}

/// Outdoors with RC, the state lost: Hold granted; then the pilot selects Position while fly
/// still runs. fly asks for nothing more (the old machine asked Hold again).
#[test]
fn outdoors_the_pilots_position_after_the_hold_is_left_alone() {
    let r = run(
        "rules-outdoors",
        12.0,
        11.0,
        &["--gps", "--rc", "--telemetry-until", "5", "--pilot", "POSCTL", "--pilot-at", "8"],
    );
    assert_eq!(r.rep["failsafe_t"], serde_json::Value::Null);
    let asked = modes_asked(&r.rep);
    assert_eq!(asked.len(), 1, "one request, Hold, granted: {asked:?}");
    assert_eq!((asked[0].1.as_str(), asked[0].2), ("AUTO.LOITER", true));
    assert_eq!(r.rep["final_mode"], "POSCTL", "the pilot's mode stands");
    assert!(r.fly_err.contains("handed over to PX4 AUTO.LOITER (its ack or heartbeat)"), "{}", r.fly_err);
    let gap = r.rep["max_gap_in_offboard"].as_f64().unwrap();
    let granted = change_to(&r.rep, "AUTO.LOITER").unwrap();
    eprintln!(
        "outdoors: Hold granted {:.3} s after the request, max gap in OFFBOARD {:.1} ms",
        granted - asked[0].0,
        gap * 1e3
    );
    assert!(gap < 0.5);
}

/// 10 % and 30 % of the autopilot's frames lost at random: fly stays in OFFBOARD for the whole
/// run (alive from any frame), and its log's loss (from sequence numbers) matches.
#[test]
fn at_10_and_30_percent_frame_loss_fly_keeps_control() {
    let runs: Vec<_> = [("0.1", 0.1), ("0.3", 0.3)]
        .into_iter()
        .map(|(arg, p)| {
            let name = format!("rules-loss-{arg}");
            std::thread::spawn(move || (p, run(&name, 29.0, 31.0, &["--gps", "--rc", "--loss", arg, "--seed", "3"])))
        })
        .collect();
    for h in runs {
        let (p, r) = h.join().unwrap();
        assert_eq!(r.rep["failsafe_t"], serde_json::Value::Null, "at {p}");
        assert!(!r.fly_err.contains("autopilot lost"), "at {p}: {}", r.fly_err);
        assert!(!r.fly_err.contains("pilot took over") && !r.fly_err.contains("cannot fly"), "at {p}: {}", r.fly_err);
        let entered = r.log.iter().position(|row| row[1] == "offboard").expect("offboard entered");
        // In control from entry to fly's deliberate stop at 29 s (then Hold, granted).
        let rows = &r.log[entered..];
        let before_stop = rows.iter().take_while(|row| row[0].parse::<f64>().unwrap() < 28.9);
        let lost_control = before_stop.filter(|row| row[1] != "offboard").count();
        let loss: f64 = r.log.last().unwrap()[column("link_loss")].parse().unwrap();
        eprintln!("loss {p}: fly measured {:.1} %, ticks out of offboard before the end: {lost_control}", loss * 100.0);
        assert_eq!(lost_control, 0, "at {p}");
        assert!((loss - p).abs() < 0.05, "fly measured {loss}, {p} dropped");
    }
}

/// The service's in-control marker (`in_control_marker`): written when PX4 enters OFFBOARD on
/// fly's account, removed at fly's exit; a fly that finds it at start (the last one died in
/// control) refuses to fly with exit 3, so a restarted service never takes the armed vehicle
/// back.
#[test]
fn the_in_control_marker_is_held_while_in_control_and_a_left_marker_refuses_the_flight() {
    // The peers are installed (once) before fly starts its clock.
    let python = support::python_peers::python();
    let port = ports::free_udp_port();
    let dir = scratch("marker");
    let (log, cfg, marker) = (dir.join("flight.csv"), dir.join("fly.toml"), dir.join("in-control"));
    std::fs::write(&cfg, format!("in_control_marker = \"{}\"\n", marker.display())).unwrap();
    let f = fly(port, 8.0, &log, Some(&cfg));
    let ap = Proc::spawn(
        "px4_commander.py",
        Command::new(&python).arg(script()).args(["--port", &port.to_string(), "--duration", "9", "--gps"]),
    );
    // In OFFBOARD (the log says so), the marker is there.
    let start = std::time::Instant::now();
    let mut seen = false;
    while start.elapsed() < std::time::Duration::from_secs(8) && !seen {
        seen = marker.exists();
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(seen, "no in-control marker while fly was in control");
    let text = std::fs::read_to_string(&marker).unwrap();
    assert!(text.starts_with("fly pid "), "{text}");
    let fly_err = f.finish();
    let _ = ap.output();
    assert!(!marker.exists(), "the marker outlived a deliberate stop:\n{fly_err}");
    // A marker left behind (the last fly died in control): refused before touching the link.
    std::fs::write(&marker, "fly pid 1 in control since t = 5.00 s\n").unwrap();
    let out = std::process::Command::new(support::BIN)
        .args(["fly", "--connect", &format!("udpin:127.0.0.1:{}", ports::free_udp_port()), "--duration", "5"])
        .arg("--config")
        .arg(&cfg)
        .arg("--log")
        .arg(dir.join("refused.csv"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("exists: the last fly ended while in control") && stderr.contains("Delete the file"),
        "{stderr}"
    );
    assert!(!dir.join("refused.csv").exists(), "a refused fly created a flight log");
    assert!(marker.exists(), "the refusal must leave the marker for the operator");
    let _ = std::fs::remove_dir_all(&dir);
}
