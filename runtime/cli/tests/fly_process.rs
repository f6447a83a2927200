//! `windmpc fly` as a process on a host that goes away: a closed stderr (a dead `| tee`, a
//! hung-up ssh session) never stops it, and SIGHUP stops it as SIGTERM does (the log closed,
//! exit 0). No autopilot is needed: fly waits for one, ticking and printing its status line.
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[allow(dead_code)]
mod support;
use support::{BIN, Proc, scratch};
mod ports;

fn rows(log: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(log).unwrap().lines().map(str::to_string).collect()
}

#[test]
fn a_closed_stderr_never_stops_fly() {
    let dir = scratch("closed-stderr");
    let log = dir.join("flight.csv");
    let url = format!("udpin:127.0.0.1:{}", ports::free_udp_port());
    let mut child = Command::new(BIN)
        .args(["fly", "--connect", &url, "--duration", "3"])
        .arg("--log")
        .arg(&log)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away at once: every later write to stderr fails (EPIPE).
    drop(child.stderr.take());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("fly still running after 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "fly ended with {status} on a closed stderr");
    let rows = rows(&log);
    let last: f64 = rows.last().unwrap().split(',').next().unwrap().parse().unwrap();
    assert!(last > 2.5, "the log ends at {last} s of 3");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sighup_stops_fly_as_sigterm_does() {
    let dir = scratch("sighup");
    let log = dir.join("flight.csv");
    let url = format!("udpin:127.0.0.1:{}", ports::free_udp_port());
    let mut c = Command::new(BIN);
    c.args(["fly", "--connect", &url]).arg("--log").arg(&log);
    let fly = Proc::spawn("fly", &mut c);
    // Once it runs (the log exists; the handlers are set just after), hang up.
    let start = Instant::now();
    while !log.exists() {
        assert!(start.elapsed() < Duration::from_secs(30), "fly never created its log");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(1));
    fly.signal(libc::SIGHUP);
    let (status, _, err) = fly.output();
    assert!(status.success(), "{status}: {err}");
    assert!(err.contains("fly: stopped: SIGHUP"), "{err}");
    assert!(err.contains("closed; exit 0"), "{err}");
    assert!(rows(&log)[0].starts_with("t,phase,"), "the log closed complete");
    let _ = std::fs::remove_dir_all(&dir);
}
