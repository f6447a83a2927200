//! The flight log: one CSV row per control period, time first so PlotJuggler opens it as is.
//!
//! Columns ([`HEADER`]): `t` (s since start), the offboard phase and PX4 mode, the state
//! estimate and its age, the reference, what was sent (`sent` = 1 when a setpoint went out:
//! thrust in N, body rates, normalized thrust), the pitot (raw and filtered along-boom wind), the
//! first preview value, its status and `tau`, the feedback and preparation times, `setpoint`
//! (what went out: `mpc`, `level` = the hand-over's level attitude at hover thrust, `none`),
//! `link_loss` (the autopilot's frames lost so far, from their MAVLink sequence numbers, 0..1),
//! the solver status, the fallback counter and the deadline flag (last, as before).

//!
//! Nothing here blocks the control thread: [`LogQueue`] hands each row (a `Copy` record of
//! numbers and static names) to a writer thread through a bounded queue, allocated once; a full
//! queue drops the row and counts it ([`LogQueue::drops`]), so a write that stalls for seconds
//! (an SD card does) costs no setpoint. The writer formats into a 64 KiB buffer, flushes after a
//! row that carries an event, and flushes, syncs and closes the file when the queue is closed
//! ([`LogQueue::close`], or dropped: on every exit path).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

pub const HEADER: &str = "t,phase,mode,armed,px,py,pz,vx,vy,vz,phi,theta,psi,state_age,ref_px,ref_py,ref_pz,ref_psi,\
sent,thrust_n,wx,wy,wz,thrust_norm,pitot_raw,pitot_filtered,preview_w0,preview_status,tau,solve_us,prepare_us,setpoint,link_loss,\
solver_status,fallback_steps,deadline_miss";

/// One row.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    pub t: f64,
    pub phase: &'a str,
    pub mode: &'a str,
    pub armed: bool,
    pub x: [f64; 9],
    pub state_age: f64,
    pub xref: [f64; 4],
    pub sent: bool,
    pub u: [f64; 4],
    pub thrust_norm: f64,
    pub pitot_raw: f64,
    pub pitot_filtered: f64,
    pub preview_w0: f64,
    pub preview_status: &'a str,
    pub tau: f64,
    pub solve_us: f64,
    pub prepare_us: f64,
    pub solver_status: &'a str,
    pub fallback_steps: u32,
    pub deadline_miss: bool,
    pub setpoint: &'a str,
    pub link_loss: f64,
}

/// Where the rows go: a file (synced at the close), or any writer (tests).
enum Sink {
    File(File),
    Other(Box<dyn Write + Send>),
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Sink::File(f) => f.write(buf),
            Sink::Other(w) => w.write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Sink::File(f) => f.flush(),
            Sink::Other(w) => w.flush(),
        }
    }
}

/// The CSV writer.
pub struct FlightLog {
    out: BufWriter<Sink>,
}

impl FlightLog {
    pub fn create(path: &Path) -> std::io::Result<FlightLog> {
        FlightLog::start(Sink::File(File::create(path)?))
    }

    /// A log on any writer (a test's stalling one, say).
    pub fn from_writer(w: impl Write + Send + 'static) -> std::io::Result<FlightLog> {
        FlightLog::start(Sink::Other(Box::new(w)))
    }

    fn start(sink: Sink) -> std::io::Result<FlightLog> {
        let mut out = BufWriter::with_capacity(1 << 16, sink);
        writeln!(out, "{HEADER}")?;
        Ok(FlightLog { out })
    }

    pub fn write(&mut self, r: &Row<'_>) -> std::io::Result<()> {
        let o = &mut self.out;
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
        writeln!(
            o,
            ",{:.5},{:.4},{:.4},{:.4},{},{:.4},{:.1},{:.1},{},{:.4},{},{},{}",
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
            r.solver_status,
            r.fallback_steps,
            u8::from(r.deadline_miss)
        )
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// Flushes the buffer, syncs the file to the disk and closes it.
    pub fn close(self) -> std::io::Result<()> {
        match self.out.into_inner().map_err(std::io::IntoInnerError::into_error)? {
            Sink::File(f) => f.sync_all(),
            Sink::Other(mut w) => w.flush(),
        }
    }
}

/// One row as the control thread hands it over.
pub type Record = Row<'static>;

enum Msg {
    Row(Record),
    /// A row with an event: written, then the buffer flushed.
    RowAndFlush(Record),
}

/// The log on a writer thread of its own, fed through a bounded queue.
pub struct LogQueue {
    tx: Option<SyncSender<Msg>>,
    thread: Option<JoinHandle<std::io::Result<()>>>,
    drops: u64,
}

impl LogQueue {
    /// Starts the writer thread with room for `capacity` rows in the queue.
    pub fn spawn(log: FlightLog, capacity: usize) -> std::io::Result<LogQueue> {
        let (tx, rx) = sync_channel(capacity.max(1));
        let thread = std::thread::Builder::new().name("flight-log".into()).spawn(move || write_all(log, rx))?;
        Ok(LogQueue { tx: Some(tx), thread: Some(thread), drops: 0 })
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

    /// Closes the queue: the writer writes what is queued, flushes, syncs and closes the file;
    /// the first write error, if any.
    pub fn close(mut self) -> std::io::Result<()> {
        self.shut()
    }

    fn shut(&mut self) -> std::io::Result<()> {
        self.tx = None;
        match self.thread.take() {
            Some(t) => t.join().unwrap_or_else(|_| Err(std::io::Error::other("the flight-log thread panicked"))),
            None => Ok(()),
        }
    }
}

impl Drop for LogQueue {
    fn drop(&mut self) {
        let _ = self.shut();
    }
}

fn write_all(mut log: FlightLog, rx: Receiver<Msg>) -> std::io::Result<()> {
    let mut first_error = None;
    while let Ok(msg) = rx.recv() {
        let r = match msg {
            Msg::Row(row) => log.write(&row),
            Msg::RowAndFlush(row) => log.write(&row).and_then(|()| log.flush()),
        };
        if let Err(e) = r {
            first_error.get_or_insert(e);
        }
    }
    let closed = log.close();
    match first_error {
        Some(e) => Err(e),
        None => closed,
    }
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
        // Dropped without close: still flushed and closed, everything queued written.
        drop(q);
        let text = String::from_utf8(out.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], HEADER);
        assert_eq!(lines.len() as u64, 1 + 60 - drops, "header and every row not dropped");
        assert!(lines[1].starts_with("0.0000,offboard,OFFBOARD,1"), "{}", lines[1]);
    }
}
