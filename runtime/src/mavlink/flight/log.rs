//! The flight log: one CSV row per control period, time first so PlotJuggler opens it as is.
//!
//! Columns ([`HEADER`]): `t` (s since start), the offboard phase and PX4 mode, the state
//! estimate and its age, the reference, what was sent (`sent` = 1 when a setpoint went out:
//! thrust in N, body rates, normalized thrust), the pitot (raw and filtered along-boom wind), the
//! first preview value, its status and `tau`, the feedback and preparation times, `setpoint`
//! (what went out: `mpc`, `level` = the hand-over's level attitude at hover thrust, `none`),
//! `link_loss` (the autopilot's frames lost so far, from their MAVLink sequence numbers, 0..1),
//! `end_reason` (empty but on the end row, below), the solver status, the fallback counter and
//! the deadline flag; then, appended after those: `px4_time_boot_ms` (the row's `t` on PX4's
//! boot clock, ms: PX4's ULog timestamps are that clock in us, so `px4_time_boot_ms * 1000`
//! lines a row up with the ULog; empty until a timestamped message arrived), `clock_offset` (s,
//! our clock minus PX4's at the clock map's rate: `t = rate * px4_time + clock_offset`) and
//! `preflight_warnings` (the pre-flight check's warnings, `mavlink::px4::preflight`; empty until it
//! is done); then `hover_thrust` (the hover throttle flown: measured in PX4's hold,
//! configured, or `MPC_THR_HOVER`) and `hover_disagreement` (how far, relative, `MPC_THR_HOVER`
//! or the configured value is from the measured hover; NaN while none was measured).
//!
//! # The end row
//!
//! The last row of every log says why it ended: a copy of the last tick's row (the same `t`,
//! phase, mode and state, so a reader of the last row still sees where the flight ended) with
//! `sent` = 0, no input, `setpoint` = `none` and `end_reason` one of [`end`]'s words: `duration`,
//! `sigint`, `sigterm`, `sighup`, `signal` (another), `error` (the program stopped on an error
//! with the log open), `panic`, `closed` (closed without a stated cause) or `log_write_error`
//! (the log itself could not be written: a full disk; rows from the failure on are lost). Every
//! other row has `end_reason` empty, so a reader that ignores the column sees one more row at
//! the end, at the last tick's time, with nothing sent. A log without an end row was cut off
//! (the process was killed with SIGKILL, or the machine lost power).
//!
//! Nothing here blocks the control thread: [`LogQueue`] hands each row (a `Copy` record of
//! numbers and static names) to a writer thread through a bounded queue, allocated once; a full
//! queue drops the row and counts it ([`LogQueue::drops`]), so a write that stalls for seconds
//! (an SD card does) costs no setpoint. The writer formats whole rows into a 64 KiB buffer,
//! flushes after a row that carries an event, and at the close writes the end row, flushes,
//! syncs and closes the file ([`LogQueue::close`], or dropped: on every exit path, an error or a
//! panic included). The close waits for the writer at most [`CLOSE_TIMEOUT`]: a device stalled
//! for longer never keeps `fly` from exiting (the rows still queued are then lost, and the
//! close says so).
//!
//! A failed write (a full disk, `EFBIG`, an I/O error): the writer stops writing, cuts the file
//! back to its last whole row ([`LogSink::truncate`]; a file is, other writers may keep a torn
//! last line), counts the rows it could not write ([`FlightLog::lost_rows`]) and, at the close,
//! gives up as many of the last rows as the end row needs to fit where the refused bytes would
//! have gone, and writes the end row `log_write_error` there: the file is then whole rows and
//! its end row, in the space the disk had already given it.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

/// The CSV header, one column per [`Row`] field in this order.
pub const HEADER: &str = "t,phase,mode,armed,px,py,pz,vx,vy,vz,phi,theta,psi,state_age,ref_px,ref_py,ref_pz,ref_psi,\
sent,thrust_n,wx,wy,wz,thrust_norm,pitot_raw,pitot_filtered,preview_w0,preview_status,tau,solve_us,prepare_us,setpoint,link_loss,\
end_reason,solver_status,fallback_steps,deadline_miss,px4_time_boot_ms,clock_offset,preflight_warnings,hover_thrust,hover_disagreement";

/// The words of the end row's `end_reason` (see the module doc).
pub mod end {
    /// `--duration` passed.
    pub const DURATION: &str = "duration";
    /// SIGINT (Ctrl-C).
    pub const SIGINT: &str = "sigint";
    /// SIGTERM (a requested stop).
    pub const SIGTERM: &str = "sigterm";
    /// SIGHUP (the terminal went away).
    pub const SIGHUP: &str = "sighup";
    /// A stop signal other than those three.
    pub const SIGNAL: &str = "signal";
    /// The program stopped on an error while the log was open (the queue was dropped unclosed).
    pub const ERROR: &str = "error";
    /// The program panicked (the queue was dropped while unwinding).
    pub const PANIC: &str = "panic";
    /// Closed without a stated cause ([`super::LogQueue::close`] from a caller that gave none).
    pub const CLOSED: &str = "closed";
    /// The log could not be written (a full disk): rows from the failure on are lost.
    pub const LOG_WRITE_ERROR: &str = "log_write_error";
}

/// The longest [`LogQueue::close`] (and its drop) waits for the writer thread.
pub const CLOSE_TIMEOUT: Duration = Duration::from_secs(5);

/// One row.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    /// s, the tick's time.
    pub t: f64,
    /// The offboard phase's name.
    pub phase: &'a str,
    /// PX4's mode's name (`none`: not heard).
    pub mode: &'a str,
    /// PX4 shows itself armed.
    pub armed: bool,
    /// The state `[p, v, phi, theta, psi]` (NaN: none).
    pub x: [f64; 9],
    /// s, the state's age at the tick.
    pub state_age: f64,
    /// The reference's position and heading.
    pub xref: [f64; 4],
    /// A setpoint was sent.
    pub sent: bool,
    /// The MPC's input `[T (N), wx, wy, wz]`.
    pub u: [f64; 4],
    /// The normalized thrust sent.
    pub thrust_norm: f64,
    /// m/s, the pitot's last raw airspeed.
    pub pitot_raw: f64,
    /// m/s, its filtered value.
    pub pitot_filtered: f64,
    /// m/s, the preview's first value.
    pub preview_w0: f64,
    /// The preview's status word.
    pub preview_status: &'a str,
    /// s, the pipeline's delay estimate.
    pub tau: f64,
    /// us, the feedback phase.
    pub solve_us: f64,
    /// us, the preparation phase.
    pub prepare_us: f64,
    /// The solver's status word (`deadline_cut`, `stale_state`, ...).
    pub solver_status: &'a str,
    /// Failed steps in a row.
    pub fallback_steps: u32,
    /// The tick missed its deadline.
    pub deadline_miss: bool,
    /// What was sent (`none`, `mpc`, `level`).
    pub setpoint: &'a str,
    /// The autopilot's frames lost so far (0..1).
    pub link_loss: f64,
    /// Empty but on the end row (see the module doc).
    pub end_reason: &'a str,
    /// The columns appended after `deadline_miss`: PX4's clock and what `fly` learnt of PX4.
    pub px4: Px4Columns,
}

/// The flight log's appended columns (after `deadline_miss`, see the module doc): the row on
/// PX4's clock, and what the pre-flight check and the hover measurement found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Px4Columns {
    /// ms, the row's time on PX4's boot clock (NaN: not known yet, written empty).
    pub px4_time_boot_ms: f64,
    /// s, our clock minus PX4's (NaN: not known yet, written empty).
    pub clock_offset: f64,
    /// The pre-flight check's warnings (-1: not done yet, written empty).
    pub preflight_warnings: i32,
    /// The hover throttle flown (normalized; NaN: none yet).
    pub hover_thrust: f64,
    /// The measured hover's relative disagreement with `MPC_THR_HOVER` or the configured
    /// value (NaN while none was measured).
    pub hover_disagreement: f64,
}

impl Px4Columns {
    /// Nothing known yet: every column written empty (the hover columns as `NaN`).
    pub const UNSET: Px4Columns = Px4Columns {
        px4_time_boot_ms: f64::NAN,
        clock_offset: f64::NAN,
        preflight_warnings: -1,
        hover_thrust: f64::NAN,
        hover_disagreement: f64::NAN,
    };
}

impl<'a> Row<'a> {
    /// The end row after `last` (the last tick's row; `None`: no tick was logged).
    pub fn end(last: Option<&Row<'a>>, reason: &'a str) -> Row<'a> {
        let nan4 = [f64::NAN; 4];
        let base = last.copied().unwrap_or(Row {
            t: 0.0,
            phase: "none",
            mode: "none",
            armed: false,
            x: [f64::NAN; 9],
            state_age: f64::NAN,
            xref: nan4,
            sent: false,
            u: nan4,
            thrust_norm: f64::NAN,
            pitot_raw: f64::NAN,
            pitot_filtered: f64::NAN,
            preview_w0: f64::NAN,
            preview_status: "none",
            tau: f64::NAN,
            solve_us: f64::NAN,
            prepare_us: f64::NAN,
            solver_status: "none",
            fallback_steps: 0,
            deadline_miss: false,
            setpoint: "none",
            link_loss: 0.0,
            end_reason: "",
            px4: Px4Columns::UNSET,
        });
        Row {
            sent: false,
            u: nan4,
            thrust_norm: f64::NAN,
            solve_us: f64::NAN,
            prepare_us: f64::NAN,
            setpoint: "none",
            solver_status: "none",
            deadline_miss: false,
            end_reason: reason,
            ..base
        }
    }
}

/// Where the rows go: a file, or any writer (tests).
pub trait LogSink: Write + Send {
    /// Cuts the output to its first `len` bytes, the next write going there (a file:
    /// `set_len` and a seek). Writers that cannot say so.
    fn truncate(&mut self, _len: u64) -> std::io::Result<()> {
        Err(std::io::Error::new(std::io::ErrorKind::Unsupported, "this writer cannot be cut back"))
    }

    /// Flushes, and for a file syncs to the disk (at the close).
    fn sync(&mut self) -> std::io::Result<()> {
        self.flush()
    }
}

impl LogSink for File {
    fn truncate(&mut self, len: u64) -> std::io::Result<()> {
        self.set_len(len)?;
        self.seek(SeekFrom::Start(len)).map(|_| ())
    }

    fn sync(&mut self) -> std::io::Result<()> {
        self.flush()?;
        self.sync_all()
    }
}

/// Any writer, without truncation.
struct Plain<W>(W);

impl<W: Write> Write for Plain<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

impl<W: Write + Send> LogSink for Plain<W> {}

/// Bytes of whole rows buffered before they go to the sink.
const BUFFER: usize = 1 << 16;
/// Row ends remembered (the cut points after a failed write).
const ROW_ENDS: usize = 16;

/// The CSV writer.
pub struct FlightLog {
    sink: Box<dyn LogSink>,
    /// Whole rows not handed to the sink yet.
    buf: Vec<u8>,
    /// Bytes the sink has taken (its length, for a file).
    written: u64,
    /// The offsets just past the header and the last [`ROW_ENDS`] rows the sink took (a ring).
    header_end: u64,
    row_ends: [u64; ROW_ENDS],
    n_row_ends: usize,
    /// Whole rows the sink took.
    rows_in_sink: u64,
    /// The first write error, and the offset the sink refused bytes at.
    error: Option<(std::io::Error, u64)>,
    /// The output was cut back to whole rows after the error.
    cut: bool,
    lost_rows: u64,
}

impl FlightLog {
    /// A new log at `path`, its header written.
    pub fn create(path: &Path) -> std::io::Result<FlightLog> {
        FlightLog::from_sink(File::create(path)?)
    }

    /// A log on any writer (a test's stalling one, say); a failed write may leave a torn last
    /// line there (it cannot be cut back).
    pub fn from_writer(w: impl Write + Send + 'static) -> std::io::Result<FlightLog> {
        FlightLog::from_sink(Plain(w))
    }

    /// A log on a sink that can be cut back to whole rows after a failed write.
    pub fn from_sink(sink: impl LogSink + 'static) -> std::io::Result<FlightLog> {
        let mut buf = Vec::with_capacity(BUFFER + 1024);
        writeln!(buf, "{HEADER}")?;
        let header_end = buf.len() as u64;
        Ok(FlightLog {
            sink: Box::new(sink),
            buf,
            written: 0,
            header_end,
            row_ends: [0; ROW_ENDS],
            n_row_ends: 0,
            rows_in_sink: 0,
            error: None,
            cut: false,
            lost_rows: 0,
        })
    }

    /// Rows that could not be written (after a failed write, or given up for the end row).
    pub fn lost_rows(&self) -> u64 {
        self.lost_rows
    }

    /// Appends one row (written out when the buffer is full). After a failed write the row is
    /// counted as lost and `Ok` returned: [`FlightLog::close`] reports the failure.
    pub fn write(&mut self, r: &Row<'_>) -> std::io::Result<()> {
        if self.error.is_some() {
            self.lost_rows += 1;
            return Ok(());
        }
        format_row(&mut self.buf, r)?;
        if self.buf.len() >= BUFFER { self.flush() } else { Ok(()) }
    }

    /// Hands the buffered rows to the sink.
    pub fn flush(&mut self) -> std::io::Result<()> {
        if self.error.is_some() {
            return Ok(());
        }
        let start = self.written;
        let mut off = 0;
        let failure = loop {
            if off == self.buf.len() {
                break self.sink.flush().err();
            }
            match self.sink.write(&self.buf[off..]) {
                Ok(0) => {
                    break Some(std::io::Error::new(std::io::ErrorKind::WriteZero, "the log's writer took no bytes"));
                }
                Ok(n) => {
                    off += n;
                    self.written += n as u64;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => break Some(e),
            }
        };
        // The row ends the sink took (the header's is not a row's).
        let mut rows_in_buf = 0u64;
        for (i, b) in self.buf.iter().enumerate() {
            if *b != b'\n' {
                continue;
            }
            let row_end = start + i as u64 + 1;
            if row_end <= self.header_end {
                continue;
            }
            rows_in_buf += 1;
            if i < off {
                self.row_ends[self.n_row_ends % ROW_ENDS] = row_end;
                self.n_row_ends += 1;
                self.rows_in_sink += 1;
            }
        }
        let rows_taken = self.buf[..off]
            .iter()
            .enumerate()
            .filter(|(i, b)| **b == b'\n' && start + *i as u64 + 1 > self.header_end)
            .count() as u64;
        self.buf.clear();
        let Some(e) = failure else {
            return Ok(());
        };
        // Whole rows only from here: the torn row (if any) is cut off, later rows not written.
        let kind = e.kind();
        let message = e.to_string();
        self.lost_rows += rows_in_buf - rows_taken;
        let refused_at = self.written;
        self.error = Some((e, refused_at));
        let whole = self.whole_row_end(refused_at, 0);
        self.cut = whole == refused_at || self.sink.truncate(whole).is_ok();
        if self.cut {
            self.written = whole;
        }
        Err(std::io::Error::new(kind, message))
    }

    /// The last row end (or the header's, or 0) at or before `at - room`.
    fn whole_row_end(&self, at: u64, room: u64) -> u64 {
        let Some(limit) = at.checked_sub(room) else {
            return 0;
        };
        let n = self.n_row_ends.min(ROW_ENDS);
        (0..n)
            .map(|k| self.row_ends[(self.n_row_ends - 1 - k) % ROW_ENDS])
            .chain([self.header_end, 0])
            .find(|e| *e <= limit)
            .unwrap_or(0)
    }

    /// The end row, written out at once. After a failed write the rows are first cut back
    /// until the end row fits in the bytes the sink had taken (see the module doc).
    pub fn write_end(&mut self, r: &Row<'_>) -> std::io::Result<()> {
        if self.error.is_none() {
            // The rows before it are out (the caller flushed): the end row alone in the buffer.
            let (lost, rows) = (self.lost_rows, self.rows_in_sink);
            format_row(&mut self.buf, r)?;
            let flushed = self.flush();
            // The end row is not a data row, taken or lost.
            self.lost_rows = lost;
            if flushed.is_ok() || self.rows_in_sink > rows {
                self.rows_in_sink = rows;
                return flushed;
            }
        }
        let Some((_, refused_at)) = &self.error else {
            return Ok(());
        };
        if !self.cut {
            return Err(std::io::Error::other("the log could not be cut back to whole rows: no end row"));
        }
        // Rows were lost: the end row says so, whatever ended the flight.
        let mut row = Vec::with_capacity(1024);
        format_row(&mut row, &Row { end_reason: end::LOG_WRITE_ERROR, ..*r })?;
        let room = self.whole_row_end(*refused_at, row.len() as u64);
        if room < self.header_end {
            // Not even the header and the end row fit: the file keeps its whole rows.
            return Err(std::io::Error::other("no room for the end row"));
        }
        let given_up = if room <= self.header_end {
            self.rows_in_sink
        } else {
            (0..self.n_row_ends.min(ROW_ENDS))
                .filter(|k| self.row_ends[(self.n_row_ends - 1 - k) % ROW_ENDS] > room)
                .count() as u64
        };
        self.sink.truncate(room)?;
        self.written = room;
        self.lost_rows += given_up;
        self.rows_in_sink -= given_up;
        let result = self.sink.write_all(&row).and_then(|()| self.sink.flush());
        match result {
            Ok(()) => self.written += row.len() as u64,
            // No torn end row either.
            Err(_) => {
                let _ = self.sink.truncate(room);
            }
        }
        result
    }

    /// Flushes the buffer, syncs the file to the disk and closes it; the first write error.
    pub fn close(mut self) -> std::io::Result<()> {
        let flushed = self.flush();
        let synced = if self.error.is_none() { self.sink.sync() } else { Ok(()) };
        match self.error.take() {
            Some((e, _)) => Err(e),
            None => flushed.and(synced),
        }
    }
}

fn format_row(o: &mut Vec<u8>, r: &Row<'_>) -> std::io::Result<()> {
    write!(o, "{:.4},{},{},{}", r.t, r.phase, r.mode, u8::from(r.armed))?;
    for v in r.x {
        write!(o, ",{v:.5}")?;
    }
    write!(o, ",{:.4}", r.state_age)?;
    for v in r.xref {
        write!(o, ",{v:.4}")?;
    }
    write!(o, ",{}", u8::from(r.sent))?;
    for v in r.u {
        write!(o, ",{v:.5}")?;
    }
    write!(
        o,
        ",{:.5},{:.4},{:.4},{:.4},{},{:.4},{:.1},{:.1},{},{:.4},{},{},{},{}",
        r.thrust_norm,
        r.pitot_raw,
        r.pitot_filtered,
        r.preview_w0,
        r.preview_status,
        r.tau,
        r.solve_us,
        r.prepare_us,
        r.setpoint,
        r.link_loss,
        r.end_reason,
        r.solver_status,
        r.fallback_steps,
        u8::from(r.deadline_miss)
    )?;
    let p = &r.px4;
    if p.px4_time_boot_ms.is_finite() {
        write!(o, ",{:.0}", p.px4_time_boot_ms)?;
    } else {
        write!(o, ",")?;
    }
    if p.clock_offset.is_finite() {
        write!(o, ",{:.6}", p.clock_offset)?;
    } else {
        write!(o, ",")?;
    }
    if p.preflight_warnings >= 0 {
        write!(o, ",{}", p.preflight_warnings)?
    } else {
        write!(o, ",")?
    }
    writeln!(o, ",{:.4},{:.4}", p.hover_thrust, p.hover_disagreement)
}

/// One row as the control thread hands it over.
pub type Record = Row<'static>;

enum Msg {
    Row(Record),
    /// A row with an event: written, then the buffer flushed.
    RowAndFlush(Record),
    /// The end row with this reason, then the close.
    End(&'static str),
}

/// What the writer thread reports at its end: the first write error, rows lost.
type Outcome = (std::io::Result<()>, u64);

/// The log on a writer thread of its own, fed through a bounded queue.
pub struct LogQueue {
    tx: Option<SyncSender<Msg>>,
    done: Option<Receiver<Outcome>>,
    drops: u64,
    lost: u64,
}

impl LogQueue {
    /// Starts the writer thread with room for `capacity` rows in the queue.
    pub fn spawn(log: FlightLog, capacity: usize) -> std::io::Result<LogQueue> {
        let (tx, rx) = sync_channel(capacity.max(1));
        let (done_tx, done) = sync_channel(1);
        std::thread::Builder::new().name("flight-log".into()).spawn(move || {
            let _ = done_tx.send(write_all(log, rx));
        })?;
        Ok(LogQueue { tx: Some(tx), done: Some(done), drops: 0, lost: 0 })
    }

    /// Queues one row (never blocks, never allocates); `flush` writes the buffer out after it.
    /// A full queue drops the row and counts it.
    pub fn push(&mut self, row: Record, flush: bool) {
        let Some(tx) = &self.tx else {
            self.drops += 1;
            return;
        };
        let msg = if flush { Msg::RowAndFlush(row) } else { Msg::Row(row) };
        match tx.try_send(msg) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.drops += 1,
            Err(TrySendError::Disconnected(_)) => {
                self.drops += 1;
                self.tx = None;
            }
        }
    }

    /// Rows dropped because the queue was full (or the writer had stopped).
    pub fn drops(&self) -> u64 {
        self.drops
    }

    /// Rows the writer could not write (a failed write), known once closed.
    pub fn lost_rows(&self) -> u64 {
        self.lost
    }

    /// Closes the queue: the writer writes what is queued and the end row with `reason` (one
    /// of [`end`]'s words), flushes, syncs and closes the file, within [`CLOSE_TIMEOUT`]; the
    /// first write error, if any.
    pub fn close(mut self, reason: &'static str) -> std::io::Result<()> {
        self.shut(reason, CLOSE_TIMEOUT)
    }

    /// [`LogQueue::close`] waiting at most `timeout` for the writer; also says how many rows
    /// the writer could not write.
    pub fn close_within(mut self, reason: &'static str, timeout: Duration) -> (std::io::Result<()>, u64) {
        let r = self.shut(reason, timeout);
        (r, self.lost)
    }

    fn shut(&mut self, reason: &'static str, timeout: Duration) -> std::io::Result<()> {
        let deadline = Instant::now() + timeout;
        let stalled = || {
            std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                format!(
                    "the flight-log writer did not finish within {:.1} s (a stalled device): the rows still queued and the end row are lost",
                    timeout.as_secs_f64()
                ),
            )
        };
        if let Some(tx) = self.tx.take() {
            // The end row waits for room in the queue (off the control path), up to the deadline.
            let mut msg = Msg::End(reason);
            loop {
                match tx.try_send(msg) {
                    Ok(()) | Err(TrySendError::Disconnected(_)) => break,
                    Err(TrySendError::Full(m)) if Instant::now() < deadline => {
                        msg = m;
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    Err(TrySendError::Full(_)) => return Err(stalled()),
                }
            }
        }
        let Some(done) = self.done.take() else {
            return Ok(());
        };
        match done.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok((r, lost)) => {
                self.lost = lost;
                r
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Err(stalled()),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                Err(std::io::Error::other("the flight-log thread panicked"))
            }
        }
    }
}

impl Drop for LogQueue {
    /// Not closed: the program is leaving on an error or a panic; the end row says which.
    fn drop(&mut self) {
        let reason = if std::thread::panicking() { end::PANIC } else { end::ERROR };
        let _ = self.shut(reason, CLOSE_TIMEOUT);
    }
}

fn write_all(mut log: FlightLog, rx: Receiver<Msg>) -> Outcome {
    let mut last: Option<Record> = None;
    let mut reason = None;
    while let Ok(msg) = rx.recv() {
        // An error is kept by the log (and returned by its close); writing goes on counting.
        let _ = match msg {
            Msg::Row(row) => {
                last = Some(row);
                log.write(&row)
            }
            Msg::RowAndFlush(row) => {
                last = Some(row);
                log.write(&row).and_then(|()| log.flush())
            }
            Msg::End(r) => {
                reason = Some(r);
                break;
            }
        };
    }
    // The queue closed without an end message only if the sender vanished (it always sends one).
    let _ = log.flush();
    let reason = if log.error.is_some() { end::LOG_WRITE_ERROR } else { reason.unwrap_or(end::CLOSED) };
    let _ = log.write_end(&Row::end(last.as_ref(), reason));
    let lost = log.lost_rows();
    (log.close(), lost)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};
    use std::time::{Duration, Instant};

    /// A writer into a shared buffer that stalls `stall` on its first write (an SD card's pause).
    struct Stalling {
        out: Arc<Mutex<Vec<u8>>>,
        stall: Duration,
        stalled: bool,
    }

    impl Write for Stalling {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if !self.stalled {
                self.stalled = true;
                std::thread::sleep(self.stall);
            }
            self.out.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn row(t: f64) -> Record {
        Row {
            t,
            phase: "offboard",
            mode: "OFFBOARD",
            armed: true,
            x: [0.0; 9],
            state_age: 0.0,
            xref: [0.0; 4],
            sent: true,
            u: [0.0; 4],
            thrust_norm: 0.5,
            pitot_raw: 0.0,
            pitot_filtered: 0.0,
            preview_w0: 0.0,
            preview_status: "good",
            tau: 0.0,
            solve_us: 0.0,
            prepare_us: 0.0,
            solver_status: "converged",
            fallback_steps: 0,
            deadline_miss: false,
            setpoint: "mpc",
            link_loss: 0.0,
            end_reason: "",
            px4: Px4Columns {
                px4_time_boot_ms: 41_000.0,
                clock_offset: -40.0,
                preflight_warnings: 0,
                hover_thrust: 0.5,
                hover_disagreement: f64::NAN,
            },
        }
    }

    #[test]
    fn a_stalled_write_never_blocks_the_pusher_drops_are_counted_and_drop_closes_the_log() {
        let out = Arc::new(Mutex::new(Vec::new()));
        let w = Stalling { out: out.clone(), stall: Duration::from_secs(2), stalled: false };
        // The header is written (buffered) at creation; the first row's flush meets the stall.
        let mut q = LogQueue::spawn(FlightLog::from_writer(w).unwrap(), 8).unwrap();
        let start = Instant::now();
        q.push(row(0.0), true);
        std::thread::sleep(Duration::from_millis(100));
        for k in 1..60 {
            let t0 = Instant::now();
            q.push(row(k as f64), k % 10 == 0);
            assert!(t0.elapsed() < Duration::from_millis(50), "push {k} blocked {:?}", t0.elapsed());
        }
        let pushing = start.elapsed();
        assert!(pushing < Duration::from_secs(1), "60 pushes took {pushing:?} while the writer stalled 2 s");
        let drops = q.drops();
        assert!((50..=52).contains(&drops), "{drops} rows dropped with 8 queued behind the stall");
        // Dropped without close: still flushed and closed, everything queued written, and the
        // end row says the program left without closing it.
        drop(q);
        let text = String::from_utf8(out.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], HEADER);
        assert_eq!(lines.len() as u64, 1 + 60 - drops + 1, "header, every row not dropped, the end row");
        let end_column = HEADER.split(',').position(|c| c == "end_reason").unwrap();
        assert_eq!(lines.last().unwrap().split(',').nth(end_column), Some(end::ERROR));
        assert!(lines[1].starts_with("0.0000,offboard,OFFBOARD,1"), "{}", lines[1]);
    }
}
