//! `windmpc fly`'s flight log on every exit path a test can drive without a vehicle: the end of
//! `--duration`, SIGINT, SIGTERM, and a log device that fills up (the file size limited with
//! `RLIMIT_FSIZE`, as a full disk refuses bytes: the write takes what fits, then fails). Each
//! log is whole rows with the header's columns, and its last row is the end row naming the
//! reason (`end_reason`, see `windmpc_runtime::mavlink::flight::log`). The hand-over paths with
//! a vehicle are in `sitl_fly.rs` (its stop tests check the same end row), the error and panic
//! paths and writers that stall or fail in `runtime/tests/prop_flight_log.rs`.
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

#[allow(dead_code)]
mod support;
use support::{BIN, Proc, scratch};
mod ports;
use windmpc_runtime::mavlink::flight::log::{HEADER, end};

/// The log's rows (header checked, every row whole with the header's columns) and the last
/// row's `end_reason`.
fn check_log(log: &Path) -> (Vec<Vec<String>>, String) {
    let text = std::fs::read_to_string(log).unwrap();
    assert!(text.ends_with('\n'), "a torn last line: {:?}", &text[text.len().saturating_sub(200)..]);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let columns = HEADER.split(',').count();
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), columns, "row {}: {r:?}", i + 1);
        assert!(r[0].parse::<f64>().is_ok(), "row {}: t = {}", i + 1, r[0]);
    }
    let end_col = HEADER.split(',').position(|c| c == "end_reason").unwrap();
    let last = rows.last().expect("at least the end row");
    // Only the last row is an end row.
    assert!(rows[..rows.len() - 1].iter().all(|r| r[end_col].is_empty()));
    (rows.clone(), last[end_col].clone())
}

/// fly without a vehicle on a free port, logging to `log`; `duration` if given.
fn fly(log: &Path, duration: Option<f64>, cmd: impl FnOnce(&mut Command)) -> Proc {
    let url = format!("udpin:127.0.0.1:{}", ports::free_udp_port());
    let mut c = Command::new(BIN);
    c.args(["fly", "--connect", &url]).arg("--log").arg(log);
    if let Some(d) = duration {
        c.args(["--duration", &d.to_string()]);
    }
    cmd(&mut c);
    Proc::spawn("fly", &mut c)
}

/// Waits for the log to exist and fly to tick a while, then sends `signal`.
fn signal_when_running(fly: &Proc, log: &Path, signal: i32) {
    let start = Instant::now();
    while !log.exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "fly never created its log");
        std::thread::sleep(Duration::from_millis(50));
    }
    // The handlers are set just after the log is created.
    std::thread::sleep(Duration::from_secs(1));
    fly.signal(signal);
}

#[test]
fn the_end_of_duration_is_the_logs_last_row() {
    let dir = scratch("log-end-duration");
    let log = dir.join("flight.csv");
    let (status, _, err) = fly(&log, Some(1.5), |_| {}).output();
    assert!(status.success(), "{status}: {err}");
    let (rows, reason) = check_log(&log);
    assert_eq!(reason, end::DURATION);
    assert!(rows.len() > 2, "{} rows", rows.len());
    // The end row repeats the last tick's time and phase.
    let (last, before) = (&rows[rows.len() - 1], &rows[rows.len() - 2]);
    assert_eq!((&last[0], &last[1]), (&before[0], &before[1]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigint_and_sigterm_are_the_logs_last_row() {
    for (signal, word, code) in [(libc::SIGINT, end::SIGINT, 130), (libc::SIGTERM, end::SIGTERM, 0)] {
        let dir = scratch(&format!("log-end-{word}"));
        let log = dir.join("flight.csv");
        let f = fly(&log, None, |_| {});
        signal_when_running(&f, &log, signal);
        let (status, _, err) = f.output();
        assert_eq!(status.code(), Some(code), "{err}");
        assert_eq!(check_log(&log).1, word, "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The log's file limited to `LIMIT` bytes (SIGXFSZ ignored, so the write fails with EFBIG as
/// a full disk's does with ENOSPC): the rows that fit, whole, and the end row
/// `log_write_error` in the space the file already had; fly reports it and exits 2 after the
/// rest of its shutdown.
#[test]
fn a_log_device_that_fills_up_leaves_whole_rows_and_the_end_row() {
    const LIMIT: u64 = 6000;
    let dir = scratch("log-end-full");
    let log = dir.join("flight.csv");
    let f = fly(&log, Some(2.0), |c| {
        // SAFETY: between fork and exec only async-signal-safe calls (setrlimit, signal).
        unsafe {
            c.pre_exec(|| {
                let lim = libc::rlimit { rlim_cur: LIMIT, rlim_max: LIMIT };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                Ok(())
            });
        }
    });
    let (status, _, err) = f.output();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("flight log") && err.contains("cannot write"), "{err}");
    assert!(err.contains("fly: done:"), "the summary still printed: {err}");
    let size = std::fs::metadata(&log).unwrap().len();
    assert!(size <= LIMIT, "{size} bytes");
    let (rows, reason) = check_log(&log);
    assert_eq!(reason, end::LOG_WRITE_ERROR, "{err}");
    assert!(rows.len() >= 2, "rows that fit were kept: {}", rows.len());
    let _ = std::fs::remove_dir_all(&dir);
}
