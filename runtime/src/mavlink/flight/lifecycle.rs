//! A flight's life around its ticks: the inbox the link fills, the loop at the model's rate
//! and why it stopped ([`run`], [`StopCause`]), the in-control marker ([`InControlMarker`]) and
//! the signing timestamp kept across restarts ([`SigningClock`]).
use super::Flight;
use super::report::TickReport;
use crate::mavlink::link::signing::{KeyFileError, TimestampFile, now_timestamp};
use crate::mavlink::link::{Link, LinkStats};
use crate::mavlink::px4::inbox::Inbox;
use crate::mavlink::px4::offboard::{Event, Phase};
use crate::mavlink::px4::requests;
use ::mavlink::dialects::common::MavMessage;
use mpc_generated::generated::TS;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// The shared inbox and a handler for [`Link::open`] that fills it.
pub fn inbox_handler(
    pitot_capacity: usize,
) -> (Arc<Mutex<Inbox>>, impl FnMut(::mavlink::MavHeader, MavMessage, f64) + Send + 'static) {
    let inbox = Arc::new(Mutex::new(Inbox::new(pitot_capacity)));
    let shared = inbox.clone();
    let handler = move |h: ::mavlink::MavHeader, m: MavMessage, t: f64| {
        if let Ok(mut ib) = shared.lock() {
            ib.on_message(&h, &m, t);
        }
    };
    (inbox, handler)
}

impl Flight {
    /// Ends the flight deliberately: while in control (or switching), requests `handover_mode`
    /// so that PX4 holds instead of waiting for the offboard-loss failsafe; the next ticks keep
    /// streaming until PX4 shows the switch ([`Flight::stopping`]). Decides on the inbox's view
    /// of the autopilot now (a mode the pilot switched to since the last tick is seen: no request
    /// over it).
    pub fn stop(&mut self, now: f64, link: &Link, inbox: &Mutex<Inbox>) -> Option<TickReport> {
        let view = inbox.lock().ok().and_then(|ib| ib.autopilot);
        let d = self.offboard.stop(now, view);
        d.event?;
        self.stats.handovers += u64::from(matches!(d.event, Some(Event::HandoverStarted(..))));
        if let Some(r) = d.request {
            requests::mode_request(link, link.autopilot().unwrap_or((1, 1)), r);
        }
        let mut report = self.idle_report(now);
        report.event = d.event;
        Some(report)
    }

    /// Cuts a deliberate stop short (the user signalled again): setpoints stop now, without
    /// waiting for PX4 to show the mode; the tick after logs it.
    pub fn cut_stop_short(&mut self, now: f64) -> Option<TickReport> {
        let d = self.offboard.cut_short(now);
        let mut report = self.idle_report(now);
        report.event = Some(d.event?);
        Some(report)
    }

    /// A deliberate stop is under way (setpoints still flow until PX4 shows the switch).
    pub fn stopping(&self) -> bool {
        matches!(self.offboard.phase(), Phase::HandingOver { .. })
    }

    /// Closes the log queue: the writer thread writes what is queued, flushes, syncs and closes
    /// the file (rows dropped while it stalled are counted in `stats.log_drops`); its end row
    /// says `closed` ([`Flight::finish_because`] gives the cause).
    pub fn finish(&mut self) -> std::io::Result<()> {
        self.finish_because(crate::mavlink::flight::log::end::CLOSED)
    }

    /// [`Flight::finish`] with the end row's reason (one of [`crate::mavlink::flight::log::end`]'s words).
    pub fn finish_because(&mut self, reason: &'static str) -> std::io::Result<()> {
        let Some(log) = self.log.take() else {
            return Ok(());
        };
        let (result, lost) = log.close_within(reason, crate::mavlink::flight::log::CLOSE_TIMEOUT);
        self.stats.log_lost = lost;
        result
    }
}

/// Why [`run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCause {
    /// `duration` passed.
    Duration,
    /// The stop flag was set to this signal number.
    Signal(usize),
    /// `--strict` and the pre-flight check warned: the vehicle was never taken.
    Refused,
}

/// Runs ticks every `Ts` from `epoch` until `duration` (s) has passed (forever with `None`) or
/// `signal` is non-zero (a signal handler stores the signal's number; read and cleared once per
/// period), then stops deliberately ([`Flight::stop`]) and returns once the stop is done; a
/// second signal while stopping cuts the stop short ([`Flight::cut_stop_short`]); `status` is
/// called after every tick. The caller closes the log ([`Flight::finish`]).
///
/// Returns with a tick logged after the stop ended (its phase `handed_over`, or where the
/// flight already was).
pub fn run(
    flight: &mut Flight,
    link: &Link,
    inbox: &Mutex<Inbox>,
    epoch: std::time::Instant,
    duration: Option<f64>,
    signal: &AtomicUsize,
    mut status: impl FnMut(&TickReport, &Flight, &LinkStats),
) -> StopCause {
    let period = std::time::Duration::from_secs_f64(TS);
    let mut next = std::time::Instant::now();
    let mut cause = None;
    loop {
        let now_i = std::time::Instant::now();
        if now_i < next {
            std::thread::sleep(next - now_i);
        } else if now_i - next > period {
            // A whole period late: skip ahead rather than burst.
            flight.stats.late_ticks += 1;
            next = now_i;
        }
        let now = epoch.elapsed().as_secs_f64();
        let raised = signal.swap(0, Ordering::Relaxed);
        let mut last_tick = false;
        match cause {
            None => {
                cause = match raised {
                    0 if duration.is_some_and(|d| now >= d) => Some(StopCause::Duration),
                    0 => None,
                    s => Some(StopCause::Signal(s)),
                };
                if cause.is_some()
                    && let Some(r) = flight.stop(now, link, inbox)
                {
                    status(&r, flight, &link.stats());
                }
            }
            Some(_) if raised != 0 => {
                if let Some(r) = flight.cut_stop_short(now) {
                    status(&r, flight, &link.stats());
                    last_tick = true;
                }
            }
            Some(_) => {}
        }
        if let Some(c) = cause
            && !flight.stopping()
            && !last_tick
        {
            return c;
        }
        if cause.is_none() && flight.refused() {
            return StopCause::Refused;
        }
        let report = flight.tick(now, link, inbox);
        status(&report, flight, &link.stats());
        next += period;
    }
}

/// SIGHUP's number (POSIX; the terminal or ssh session went away).
pub const SIGHUP: usize = 1;
/// SIGINT's number (POSIX; Ctrl-C).
pub const SIGINT: usize = 2;
/// SIGTERM's number (POSIX; a requested stop, as systemd sends it).
pub const SIGTERM: usize = 15;

/// `fly`'s exit status when the in-control marker exists: the last `fly` died in control, and
/// this one refuses to start (the service unit must not restart it: `RestartPreventExitStatus`).
pub const EXIT_IN_CONTROL_MARKER: u8 = 3;
/// `fly`'s exit status when `--strict` refused the flight after the pre-flight check (a restart
/// would read the same parameters: the unit's `RestartPreventExitStatus` lists it too).
pub const EXIT_STRICT_REFUSED: u8 = 4;

impl StopCause {
    /// The flight log's end word (one of [`super::log::end`]'s).
    pub fn end_reason(self) -> &'static str {
        use super::log::end;
        match self {
            StopCause::Duration => end::DURATION,
            StopCause::Signal(SIGINT) => end::SIGINT,
            StopCause::Signal(SIGTERM) => end::SIGTERM,
            StopCause::Signal(SIGHUP) => end::SIGHUP,
            StopCause::Signal(_) => end::SIGNAL,
            StopCause::Refused => end::CLOSED,
        }
    }

    /// Why the flight stopped, said (`duration`: the `--duration` flown), and the exit status:
    /// 130 after SIGINT (the shell's convention for an interrupted command), 4 after `--strict`
    /// refused the flight, else 0.
    pub fn outcome(self, duration: Option<f64>) -> (String, u8) {
        match self {
            StopCause::Duration => (format!("--duration {} s reached", duration.unwrap_or(0.0)), 0),
            StopCause::Signal(SIGINT) => ("SIGINT".to_string(), 130),
            StopCause::Signal(SIGTERM) => ("SIGTERM".to_string(), 0),
            StopCause::Signal(SIGHUP) => ("SIGHUP".to_string(), 0),
            StopCause::Signal(n) => (format!("signal {n}"), 0),
            StopCause::Refused => {
                ("--strict: the pre-flight check warned (the vehicle was not taken)".to_string(), EXIT_STRICT_REFUSED)
            }
        }
    }
}

/// The in-control marker (`in_control_marker`): a file that exists while `fly` is in control of
/// the vehicle, so that a `fly` that died in control is known to the next one, which refuses to
/// start (a restart must never take an armed vehicle back from the pilot or PX4's failsafe).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InControlMarker {
    /// The file.
    pub path: PathBuf,
}

impl InControlMarker {
    /// The marker at `path`.
    pub fn new(path: &Path) -> InControlMarker {
        InControlMarker { path: path.to_path_buf() }
    }

    /// The last `fly` ended in control (the file is there).
    pub fn exists(&self) -> bool {
        self.path.exists()
    }

    /// In control since `t` (s): the file written, naming this process, and synced with its
    /// folder before returning, so a power cut or SIGKILL right after OFFBOARD entry leaves it.
    /// Called on the loop's thread, never through a queue that may drop it.
    pub fn write(&self, t: f64) -> std::io::Result<()> {
        use std::io::Write;
        let mut f = std::fs::File::create(&self.path)?;
        f.write_all(format!("fly pid {} in control since t = {t:.2} s\n", std::process::id()).as_bytes())?;
        f.sync_all()?;
        let dir = self.path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::File::open(dir)?.sync_all()
    }

    /// Nothing in control any more: the file removed, if it is there.
    pub fn remove(&self) -> std::io::Result<()> {
        if self.path.exists() { std::fs::remove_file(&self.path) } else { Ok(()) }
    }
}

/// Written once a second while flying: ahead of the last timestamp used by this much (2 s in
/// the spec's 10 us units), so a crash before the next write never lets a restart sign below
/// what was sent.
pub const SIGNING_TIMESTAMP_MARGIN: u64 = 200_000;

/// The MAVLink 2 signing timestamp kept across restarts (in its file beside the key): the link
/// resumes above the last one used, the file is kept ahead of it while flying and gets the last
/// one at the end.
#[derive(Debug, Clone)]
pub struct SigningClock {
    /// The timestamp's file.
    pub file: TimestampFile,
    next_store: std::time::Instant,
}

/// Where [`SigningClock::resume`] resumed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resumed {
    /// The link's signing timestamp now.
    pub timestamp: u64,
    /// The persisted one was ahead of the clock (the clock is behind it).
    pub from_file: bool,
}

impl SigningClock {
    /// `link` resumed above the timestamp persisted in `file`.
    pub fn resume(file: TimestampFile, link: &Link) -> Result<(SigningClock, Resumed), KeyFileError> {
        let persisted = file.load()?;
        link.resume_signing_after(persisted);
        let now = now_timestamp();
        let resumed = Resumed { timestamp: link.signing_timestamp().unwrap_or(0), from_file: persisted >= now };
        Ok((SigningClock { file, next_store: std::time::Instant::now() }, resumed))
    }

    /// While flying: `ts` (the largest used so far) plus [`SIGNING_TIMESTAMP_MARGIN`] stored,
    /// at most once a second; the store's error, if it failed.
    pub fn keep_ahead(&mut self, ts: Option<u64>) -> Option<std::io::Error> {
        let ts = ts?;
        if std::time::Instant::now() < self.next_store {
            return None;
        }
        self.next_store = std::time::Instant::now() + std::time::Duration::from_secs(1);
        self.file.store(ts.saturating_add(SIGNING_TIMESTAMP_MARGIN)).err()
    }

    /// At the end: the last timestamp used, `ts`, stored.
    pub fn store(&self, ts: u64) -> std::io::Result<()> {
        self.file.store(ts)
    }
}
