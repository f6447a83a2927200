//! The flight log after every way a flight can end, on writers that fail: a disk that fills
//! after K bytes (and can be cut back, as a file can), a writer that errors after K bytes and
//! cannot be cut back, one that stalls past the close's wait, and a panic with the log open.
//!
//! Asserted: nothing panics; the output is the header and whole rows (each with the header's
//! columns), the rows a prefix of those pushed, in order; its last row is the end row with the
//! reason given (or `log_write_error` after a failed write) whenever the header and the end row
//! fit in the bytes the disk took; a writer that cannot be cut back leaves at most one torn line,
//! the last; the rows written and the rows lost add up to the rows pushed.
//!
//! The budget is proptest's default case count (`PROPTEST_CASES` raises it for a long run:
//! `PROPTEST_CASES=5000 cargo test --release -p windmpc-runtime --test prop_flight_log`; the
//! seed is fixed unless `PROPTEST_RNG_SEED` is given).
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use std::io::Write;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;
use windmpc_runtime::mavlink::flight::log::{FlightLog, HEADER, LogQueue, LogSink, Px4Columns, Record, Row, end};

fn config() -> ProptestConfig {
    let mut c = ProptestConfig::default();
    if c.rng_seed == RngSeed::Random {
        c.rng_seed = RngSeed::Fixed(0x106_e2d5);
    }
    c
}

fn column(name: &str) -> usize {
    HEADER.split(',').position(|c| c == name).unwrap()
}

fn row(k: usize) -> Record {
    Row {
        t: k as f64 * 0.0333,
        phase: if k % 7 == 3 { "stopping" } else { "offboard" },
        mode: "OFFBOARD",
        armed: true,
        x: [0.1 * k as f64, -2.0, 1e3, 0.0, 0.0, 0.0, 0.01, -0.02, 3.1],
        state_age: 0.004,
        xref: [0.0, 0.0, -2.0, 0.0],
        sent: true,
        u: [14.7, 0.01, -0.2, 0.0],
        thrust_norm: 0.52,
        pitot_raw: if k.is_multiple_of(5) { f64::NAN } else { 3.2 },
        pitot_filtered: 3.1,
        preview_w0: 3.0,
        preview_status: "good",
        tau: 0.31,
        solve_us: 812.0 + k as f64,
        prepare_us: 1430.0,
        solver_status: "converged",
        fallback_steps: (k % 3) as u32,
        deadline_miss: k.is_multiple_of(11),
        setpoint: "mpc",
        link_loss: 0.0,
        end_reason: "",
        px4: Px4Columns {
            px4_time_boot_ms: 1000.0 + k as f64,
            clock_offset: 0.25,
            preflight_warnings: 0,
            hover_thrust: 0.5,
            hover_disagreement: f64::NAN,
        },
    }
}

/// A disk with room for `capacity` bytes: a write takes what fits and the next one fails with
/// ENOSPC; cutting back frees the bytes (as `set_len` on a file does).
#[derive(Clone)]
struct Disk {
    bytes: Arc<Mutex<Vec<u8>>>,
    capacity: usize,
}

impl Write for Disk {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut b = self.bytes.lock().unwrap();
        let room = self.capacity - b.len();
        if room == 0 && !buf.is_empty() {
            return Err(std::io::Error::from_raw_os_error(28));
        }
        let n = room.min(buf.len());
        b.extend_from_slice(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl LogSink for Disk {
    fn truncate(&mut self, len: u64) -> std::io::Result<()> {
        let mut b = self.bytes.lock().unwrap();
        assert!(len as usize <= b.len(), "cut back to {len} beyond the {} bytes written", b.len());
        b.truncate(len as usize);
        Ok(())
    }
}

/// Checks the whole rows of `text`: the header first, then rows `0, 1, 2, ...` in order
/// (their `t`), then possibly the end row; returns (rows, the end row's reason if present, a
/// torn last line).
fn rows_of(text: &str) -> (usize, Option<String>, bool) {
    let columns = HEADER.split(',').count();
    let torn = !text.is_empty() && !text.ends_with('\n');
    let mut lines: Vec<&str> = text.lines().collect();
    if torn {
        lines.pop();
    }
    if lines.is_empty() {
        return (0, None, torn);
    }
    assert_eq!(lines[0], HEADER);
    let mut n = 0;
    let mut reason = None;
    for (i, l) in lines[1..].iter().enumerate() {
        let c: Vec<&str> = l.split(',').collect();
        assert_eq!(c.len(), columns, "line {}: {l}", i + 2);
        assert!(reason.is_none(), "a row after the end row: {l}");
        let t: f64 = c[0].parse().unwrap_or_else(|_| panic!("t of line {}: {l}", i + 2));
        if c[column("end_reason")].is_empty() {
            assert_eq!(format!("{t:.4}"), format!("{:.4}", n as f64 * 0.0333), "rows in order, none skipped");
            n += 1;
        } else {
            // The end row repeats the last row's time and state, with nothing sent.
            assert_eq!(c[column("sent")], "0");
            assert_eq!(c[column("setpoint")], "none");
            reason = Some(c[column("end_reason")].to_string());
        }
    }
    (n, reason, torn)
}

/// Pushes `n` rows (a flush after those in `flushes`) and closes with `reason`.
fn fly(log: FlightLog, n: usize, flushes: &[bool], reason: &'static str) -> (std::io::Result<()>, u64, u64) {
    let mut q = LogQueue::spawn(log, n + 1).unwrap();
    for k in 0..n {
        q.push(row(k), flushes.get(k).copied().unwrap_or(false));
    }
    let drops = q.drops();
    let (r, lost) = q.close_within(reason, Duration::from_secs(60));
    (r, lost, drops)
}

const REASONS: [&str; 5] = [end::DURATION, end::SIGINT, end::SIGTERM, end::SIGHUP, end::CLOSED];

proptest! {
    #![proptest_config(config())]

    #[test]
    fn a_full_disk_leaves_whole_rows_and_the_end_row_where_it_fits(
        capacity in prop_oneof![0usize..1200, 0usize..40_000, Just(usize::MAX / 2)],
        n in 0usize..150,
        flushes in proptest::collection::vec(proptest::bool::weighted(0.1), 150),
        reason in 0usize..REASONS.len(),
    ) {
        let disk = Disk { bytes: Arc::new(Mutex::new(Vec::new())), capacity };
        let (result, lost, drops) = fly(FlightLog::from_sink(disk.clone()).unwrap(), n, &flushes, REASONS[reason]);
        prop_assert_eq!(drops, 0);
        let text = String::from_utf8(disk.bytes.lock().unwrap().clone()).unwrap();
        let (written, end_reason, torn) = rows_of(&text);
        prop_assert!(!torn, "a file is cut back to whole rows: {:?}", &text[text.len().saturating_sub(80)..]);
        prop_assert_eq!(written as u64 + lost, n as u64, "rows written and lost ({:?})", result);
        match &result {
            Ok(()) => {
                prop_assert_eq!(lost, 0);
                prop_assert_eq!(end_reason.as_deref(), Some(REASONS[reason]));
            }
            Err(e) => {
                prop_assert_eq!(e.raw_os_error(), Some(28), "{}", e);
                // Room for the header and an end row: the end row is there, saying so.
                if capacity >= HEADER.len() + 1 + 400 {
                    prop_assert_eq!(end_reason.as_deref(), Some(end::LOG_WRITE_ERROR));
                } else if let Some(r) = &end_reason {
                    prop_assert_eq!(r.as_str(), end::LOG_WRITE_ERROR);
                }
                prop_assert!(text.len() <= capacity);
            }
        }
    }

    #[test]
    fn a_writer_that_fails_and_cannot_be_cut_back_leaves_at_most_one_torn_line(
        capacity in 0usize..30_000,
        n in 0usize..120,
        flushes in proptest::collection::vec(proptest::bool::weighted(0.2), 120),
    ) {
        let disk = Disk { bytes: Arc::new(Mutex::new(Vec::new())), capacity };
        // `Write` only: the log sees a writer it cannot cut back.
        struct Plain(Disk);
        impl Write for Plain {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> { self.0.write(b) }
            fn flush(&mut self) -> std::io::Result<()> { Ok(()) }
        }
        let (result, lost, _) = fly(FlightLog::from_writer(Plain(disk.clone())).unwrap(), n, &flushes, end::DURATION);
        let text = String::from_utf8_lossy(&disk.bytes.lock().unwrap()).into_owned();
        let (written, end_reason, torn) = rows_of(&text);
        if result.is_ok() {
            prop_assert_eq!((written, end_reason.as_deref(), torn), (n, Some(end::DURATION), false));
        } else {
            prop_assert_eq!(end_reason, None, "no end row after bytes were refused");
            prop_assert!(written as u64 + lost <= n as u64 + 1);
            prop_assert!(written as u64 + lost >= n as u64);
        }
    }
}

/// A writer that blocks until released (a device that stalls), into a shared buffer.
struct Stall {
    out: Arc<Mutex<Vec<u8>>>,
    gate: Arc<(Mutex<bool>, Condvar)>,
}

impl Write for Stall {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let (open, cv) = &*self.gate;
        let mut g = open.lock().unwrap();
        while !*g {
            g = cv.wait(g).unwrap();
        }
        self.out.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_stalled_writer_never_keeps_the_close_waiting_past_its_limit_and_the_end_row_follows_when_it_recovers() {
    let out = Arc::new(Mutex::new(Vec::new()));
    let gate = Arc::new((Mutex::new(false), Condvar::new()));
    let log = FlightLog::from_writer(Stall { out: out.clone(), gate: gate.clone() }).unwrap();
    let mut q = LogQueue::spawn(log, 64).unwrap();
    for k in 0..40 {
        q.push(row(k), k == 0);
    }
    let (r, _) = q.close_within(end::SIGTERM, Duration::from_millis(300));
    let e = r.unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::TimedOut, "{e}");
    assert!(e.to_string().contains("stalled"), "{e}");
    // The device comes back before the process ends: everything queued and the end row land.
    *gate.0.lock().unwrap() = true;
    gate.1.notify_all();
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        let text = String::from_utf8(out.lock().unwrap().clone()).unwrap();
        let (n, reason, torn) = rows_of(&text);
        if reason.is_some() {
            assert_eq!((n, reason.as_deref(), torn), (40, Some(end::SIGTERM), false));
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the writer never finished: {n} rows");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_panic_with_the_log_open_ends_it_with_a_panic_row_and_an_error_with_an_error_row() {
    for panics in [true, false] {
        let disk = Disk { bytes: Arc::new(Mutex::new(Vec::new())), capacity: usize::MAX / 2 };
        let log = FlightLog::from_sink(disk.clone()).unwrap();
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<(), String> {
            let mut q = LogQueue::spawn(log, 16).unwrap();
            for k in 0..5 {
                q.push(row(k), false);
            }
            if panics {
                panic!("a bug in the loop");
            }
            Err("an error the caller returns with `?`".into())
        }));
        assert_eq!(result.is_err(), panics);
        let text = String::from_utf8(disk.bytes.lock().unwrap().clone()).unwrap();
        let want = if panics { end::PANIC } else { end::ERROR };
        assert_eq!(rows_of(&text), (5, Some(want.to_string()), false));
    }
}

#[test]
fn the_end_row_of_a_log_without_ticks_is_parseable() {
    let disk = Disk { bytes: Arc::new(Mutex::new(Vec::new())), capacity: usize::MAX / 2 };
    let q = LogQueue::spawn(FlightLog::from_sink(disk.clone()).unwrap(), 4).unwrap();
    q.close(end::SIGINT).unwrap();
    let text = String::from_utf8(disk.bytes.lock().unwrap().clone()).unwrap();
    assert_eq!(rows_of(&text), (0, Some(end::SIGINT.to_string()), false));
}
