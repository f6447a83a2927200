//! `windmpc fly --connect URL [--config FILE]`: flies the wind-preview MPC on PX4 in offboard
//! mode (see [`windmpc_runtime::mavlink`] for the protocol and [`windmpc_runtime::mavlink::flight::config`] for the file).
//!
//! With no config file the defaults fly PX4 SITL: the model the solver was generated from, the
//! pitot from `SCALED_PRESSURE.press_diff`, no arming (the vehicle must be armed and hovering;
//! `fly` switches it to OFFBOARD), the reference is where offboard is entered. Prints one live
//! status line (refreshed in place on a terminal, one line a second otherwise) and event lines;
//! writes the CSV flight log. SIGINT (Ctrl-C) and SIGTERM set a flag the loop reads once per
//! period: the flight stops as at the end of `--duration` (see `--help`).
use anyhow::Context;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicUsize;
use windmpc_runtime::mavlink::flight::config::{FlyConfig, PitotSource};
use windmpc_runtime::mavlink::flight::lifecycle::{EXIT_IN_CONTROL_MARKER, InControlMarker, SigningClock};
use windmpc_runtime::mavlink::flight::log::{FlightLog, LogQueue};
use windmpc_runtime::mavlink::flight::{self, Flight, FlightStats, TickReport, text};
use windmpc_runtime::mavlink::link::signing::{SigningKey, TimestampFile};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions, LinkStats};
use windmpc_runtime::mavlink::px4::Px4Mode;
use windmpc_runtime::mavlink::px4::inbox::PitotWire;
use windmpc_runtime::mavlink::px4::offboard::Event;
use windmpc_runtime::wind::{Pipeline, PipelineConfig};

/// Arguments of `windmpc fly`.
#[derive(Debug, clap::Args)]
#[command(after_help = "\
Stopping: at the end of --duration, on SIGINT (Ctrl-C), SIGTERM or SIGHUP, fly requests PX4's
offboard.handover_mode with DO_SET_MODE (default auto: Hold, then Position if PX4 refuses it,
then Land), keeps streaming setpoints until a heartbeat shows PX4 has left OFFBOARD or
offboard.handover_timeout (default 3 s) passes, closes the flight log and prints one line
saying what PX4 shows. A second signal while it waits stops the setpoints at once (PX4's
offboard-loss failsafe then covers a lost request).

Exit status: 0 (--duration reached, SIGTERM: a requested stop, as systemd sends it, or SIGHUP),
130 after SIGINT (the shell's convention for an interrupted command), 2 on an error, 3 when the
config's in_control_marker file exists (the last fly died in control of the vehicle: delete
it once the vehicle is safe), 4 when --strict refused the flight after the pre-flight check.

The pre-flight check: at connection fly reads PX4's parameters (COM_OF_LOSS_T, COM_OBL_ACT,
COM_OBL_RC_ACT, COM_RC_OVERRIDE, MAV_TYPE, THR_MDL_FAC, MPC_USE_HTE, SENS_EN_DLVR, SENS_DPRES_OFF
and the onboard link's MAV_x_CONFIG/MODE/RATE/FORWARD), prints one line per finding (ok, note,
WARNING), writes them beside the flight log (LOG.preflight.txt) and counts the warnings in the
log's preflight_warnings column. Without --strict the warnings are said and fly flies.")]
pub struct FlyArgs {
    /// MAVLink address: udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT (connect),
    /// tcpin:HOST:PORT (listen), serial:DEVICE:BAUD. A lost TCP or serial connection is
    /// re-established (once a second).
    #[arg(long, default_value = "udpin:0.0.0.0:14540")]
    pub connect: String,
    /// TOML config file (every field optional; see the module doc of windmpc_runtime::mavlink::flight::config).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// CSV flight log (default: `windmpc-flight-<unix seconds>.csv` in the current folder).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Stop after this many seconds (default: run until SIGINT or SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Refuse to fly when the pre-flight check of PX4's parameters warns (an offboard-loss
    /// action that is disabled or terminates, COM_OF_LOSS_T above 1 s, no stick override of
    /// OFFBOARD with an RC, not a multirotor, THR_MDL_FAC with thrust.curve, the DLVR driver
    /// off, the requested streams over the link's MAV_x_RATE): fly waits for the check
    /// before it streams a setpoint and exits 4, never taking the vehicle, if it warns.
    #[arg(long)]
    pub strict: bool,
}

/// The model file: the config's, else the one the solver was generated from (by its workspace
/// path in the current folder, as on a deployed companion computer, then where it was built,
/// `MODEL_PATH`). It must be that model.
pub fn model_path(configured: Option<&Path>) -> PathBuf {
    if let Some(p) = configured {
        return p.to_path_buf();
    }
    let rel = Path::new(mpc_generated::generated::MODEL_FILE);
    if rel.is_absolute() || rel.exists() {
        return rel.to_path_buf();
    }
    PathBuf::from(mpc_generated::generated::MODEL_PATH)
}

/// Loads the model and checks it is the one the solver was generated from.
pub fn load_model(path: &Path) -> anyhow::Result<windmpc_model::Model> {
    let text = std::fs::read_to_string(path).with_context(|| format!("model file {}: cannot read", path.display()))?;
    let model = windmpc_model::Model::parse(&text, path)?;
    anyhow::ensure!(
        format!("{:016x}", windmpc_model::fnv1a64(&text)) == mpc_generated::generated::MODEL_HASH,
        "model file {} is not the model the solver was generated from ({}); rebuild with WINDMPC_MODEL={}",
        path.display(),
        mpc_generated::generated::MODEL_FILE,
        path.display()
    );
    Ok(model)
}

/// Writes one line to stderr; a closed stderr (a dead `| tee`, a hung-up ssh) is ignored:
/// `say!` would panic, and the flight must go on.
macro_rules! say {
    ($($arg:tt)*) => {{
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// The same without the newline.
macro_rules! say_partial {
    ($($arg:tt)*) => {{
        let _ = write!(std::io::stderr(), $($arg)*);
    }};
}

/// SIGINT, SIGTERM and SIGHUP (the terminal or ssh session went away) store their number in the
/// returned flag (no thread, nothing else done in the handler); the control loop reads it once
/// per period.
fn stop_flag() -> anyhow::Result<Arc<AtomicUsize>> {
    use windmpc_runtime::mavlink::flight::lifecycle as l;
    // The stop causes' words and exit statuses are the library's, by these numbers.
    const _: () = assert!(
        l::SIGINT == signal_hook::consts::SIGINT as usize
            && l::SIGTERM == signal_hook::consts::SIGTERM as usize
            && l::SIGHUP == signal_hook::consts::SIGHUP as usize
    );
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let flag = Arc::new(AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM, SIGHUP] {
        signal_hook::flag::register_usize(sig, Arc::clone(&flag), sig as usize)
            .with_context(|| format!("cannot catch signal {sig}"))?;
    }
    Ok(flag)
}

pub fn run(args: &FlyArgs) -> anyhow::Result<ExitCode> {
    let cfg = match &args.config {
        Some(f) => FlyConfig::load(f)?,
        None => FlyConfig::default(),
    };
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration must be > 0 s, got {d}");
    }
    let config_name = args.config.as_deref().unwrap_or(Path::new("<defaults>"));
    let marker = cfg.in_control_marker.as_deref().map(InControlMarker::new);
    if let Some(marker) = &marker
        && marker.exists()
    {
        say!(
            "fly: {} exists: the last fly ended while in control of the vehicle (it crashed or was killed); \
             not flying, so that a restart never takes an armed vehicle back from the pilot or PX4's failsafe. \
             Delete the file once the vehicle is safe (on the ground, or flown by the pilot) to fly again; exit {}",
            marker.path.display(),
            EXIT_IN_CONTROL_MARKER
        );
        return Ok(ExitCode::from(EXIT_IN_CONTROL_MARKER));
    }
    let model_file = model_path(cfg.model.as_deref());
    let model = load_model(&model_file)?;
    let pipeline = match cfg.telemetry.pitot {
        PitotSource::None => None,
        _ => {
            let mut pcfg = PipelineConfig::from_model(&model);
            pcfg.pitot = model.pitot_profile(cfg.telemetry.pitot_profile.as_deref()).map_err(|i| {
                anyhow::anyhow!("{}: `telemetry.pitot_profile` = {}: {}", config_name.display(), i.value, i.reason)
            })?;
            Some(Pipeline::new(pcfg).with_context(|| format!("model file {}", model_file.display()))?)
        }
    };
    let signing = match &cfg.signing {
        Some(s) => Some(SigningKey::load(&s.key_file, s.link_id)?.accepting_link_ids(&s.accept_link_ids)),
        None => None,
    };
    let accept = match (cfg.autopilot.system_id, cfg.autopilot.component_id) {
        (0, _) => Accept::FirstAutopilot,
        (s, 0) => Accept::Only { system: s, component: None },
        (s, c) => Accept::Only { system: s, component: Some(c) },
    };
    let log_path = args.log.clone().unwrap_or_else(|| {
        let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        PathBuf::from(format!("windmpc-flight-{secs}.csv"))
    });
    let epoch = std::time::Instant::now();
    let (inbox, handler) = flight::inbox_handler(4096);
    let opts = LinkOptions {
        url: args.connect.clone(),
        own: (cfg.companion.system_id, cfg.companion.component_id),
        accept,
        signing: signing.clone(),
    };
    let link = Link::open(&opts, epoch, handler)?;
    // The signing timestamp resumes above the last one used (persisted beside the key).
    let signing_clock = match cfg.signing.as_ref().map(|s| {
        TimestampFile::for_key(&s.key_file, s.timestamp_file.as_deref(), std::env::var_os("STATE_DIRECTORY").as_deref())
    }) {
        Some(f) => {
            let (clock, resumed) = SigningClock::resume(f, &link)?;
            say!(
                "fly: signing timestamp from {} ({}, {})",
                resumed.timestamp,
                clock.file.path.display(),
                if resumed.from_file { "the persisted one: the clock is behind it" } else { "the clock" }
            );
            Some(clock)
        }
        None => None,
    };
    let exposed = exposed_without_signing(&args.connect, signing.is_some());
    if let Some(w) = &exposed {
        say!("fly: WARNING: {w}");
    }
    if cfg.telemetry.pitot == PitotSource::I2c {
        start_i2c_pitot(&cfg, &model, &inbox, epoch)?;
    }
    let log =
        FlightLog::create(&log_path).with_context(|| format!("flight log {}: cannot create", log_path.display()))?;
    // About 30 s of rows at 30 Hz: a stalled card for that long costs rows (counted), no setpoint.
    let log = LogQueue::spawn(log, 1024).context("flight log: cannot start its writer thread")?;
    say!(
        "fly: {} ({}), model {}, log {}, signing {}, thrust hover {} curve {:.2}, {} Hz",
        args.connect,
        config_name.display(),
        model_file.display(),
        log_path.display(),
        if signing.is_some() { "on" } else { "off" },
        cfg.thrust.hover_throttle.map_or("from MPC_THR_HOVER".to_string(), |h| format!("{h:.3}")),
        cfg.thrust.curve,
        (1.0 / mpc_generated::generated::TS).round()
    );
    let handover_timeout = cfg.offboard.handover_timeout;
    let cfg_pitot = cfg.telemetry.pitot;
    let cfg_pitot_autopilot = cfg_pitot.from_px4();
    let pitot_zero_first = if cfg_pitot_autopilot {
        Some(match (cfg.telemetry.pitot_offset_pa, cfg.telemetry.px4_offset_wanted()) {
            (Some(o), _) => format!("{o:.2} Pa (telemetry.pitot_offset_pa)"),
            (None, true) => "PX4's SENS_DPRES_OFF (asked now; else the tare while disarmed; else no preview)".into(),
            (None, false) => {
                "the tare while disarmed (telemetry.pitot_offset_from_px4 = false; else no preview)".into()
            }
        })
    } else {
        None
    };
    if let Some(z) = &pitot_zero_first {
        say!("fly: pitot zero offset: {z}");
    }
    let mut flight = Flight::new(cfg, mpc_generated::DEFAULT_PARAMS, pipeline, Some(log));
    flight.set_preflight(args.strict, serial_baud(&args.connect));
    if args.strict {
        say!("fly: --strict: no setpoint before the pre-flight check, no flight if it warns");
    }
    let tty = std::io::stderr().is_terminal();
    let mut next_status = 0.0;
    let signal = stop_flag()?;
    // The status and event lines are formatted and written on a thread of their own (a stalled
    // terminal or pipe never holds the loop up); a full queue drops the line and counts it.
    let (tx, rx) = std::sync::mpsc::sync_channel::<StatusMsg>(256);
    let printer_ts = signing_clock.clone();
    let printer_log = log_path.clone();
    let printer = std::thread::Builder::new()
        .name("status".into())
        .spawn(move || print_status(rx, tty, printer_ts, printer_log))
        .context("cannot start the status thread")?;
    let mut status_drops = 0u64;
    let mut pitot_said = !cfg_pitot_autopilot;
    let cause = flight::run(&mut flight, &link, &inbox, epoch, args.duration, &signal, |r, f, s| {
        // The in-control marker is written here, on the loop's thread, synced before the next
        // tick: a status queue that is full (a stalled terminal) must not lose it.
        if r.event == Some(Event::OffboardEntered)
            && let Some(m) = &marker
            && let Err(err) = m.write(r.t)
        {
            say!("fly: WARNING: in-control marker {} not written: {err}", m.path.display());
        }
        let line = r.t >= next_status;
        if line {
            next_status = r.t + if tty { 0.2 } else { 1.0 };
        }
        let pitot_wire = if pitot_said { None } else { inbox.lock().ok().and_then(|i| i.pitot_in.wire) };
        let msg = StatusMsg {
            report: *r,
            stats: f.stats,
            link: *s,
            line,
            signing_timestamp: link.signing_timestamp(),
            pitot_wire,
            preflight: if matches!(r.event, Some(Event::Preflight { .. })) { f.preflight().copied() } else { None },
        };
        if (line || r.event.is_some() || pitot_wire.is_some()) && tx.try_send(msg).is_err() {
            status_drops += 1;
        } else if pitot_wire.is_some() {
            pitot_said = true;
        }
    });
    drop(tx);
    let ending = printer.join().unwrap_or(None);
    // Every exit this far (a stop, a hand-over, a lost autopilot) leaves nothing in control.
    if let Some(m) = &marker
        && let Err(e) = m.remove()
    {
        say!("fly: WARNING: in-control marker {} not removed: {e}", m.path.display());
    }
    let end_reason = cause.end_reason();
    // A log that could not be written (a full disk) does not skip the rest of the shutdown (the
    // signing timestamp, the summary): it is reported, and the exit status is 2.
    let log_error = flight.finish_because(end_reason).err();
    if let Some(e) = &log_error {
        say!("fly: ERROR: flight log {}: cannot write: {e}", log_path.display());
    }
    if let (Some(c), Some(ts)) = (&signing_clock, link.signing_timestamp()) {
        match c.store(ts) {
            Ok(()) => say!("fly: signing timestamp {ts} saved to {}", c.file.path.display()),
            Err(e) => say!("fly: WARNING: signing timestamp {ts} not saved to {}: {e}", c.file.path.display()),
        }
    }
    let s = link.stats();
    let pitot_rejects = inbox.lock().map_or(0, |i| i.pitot_source_rejects);
    let (loss, pitot) = inbox.lock().map_or((0.0, Default::default()), |i| (i.sequence.loss(), i.pitot_in));
    if cfg_pitot_autopilot {
        let zero = match windmpc_runtime::mavlink::px4::pitot_zero::PitotZero::of(&pitot, true, Some(true)) {
            Some(z) => z.describe(),
            None => "no zero offset decided: no preview was flown".to_string(),
        };
        match pitot.wire {
            Some(w) => say!(
                "fly: pitot from {}: {} readings, {} repeats dropped, {zero}",
                w.name(),
                pitot.readings,
                pitot.repeats
            ),
            None => say!(
                "fly: pitot: the autopilot sent neither SCALED_PRESSURE nor HIGHRES_IMU with a differential pressure \
                 (telemetry.pitot = {:?}): no preview was flown",
                cfg_pitot
            ),
        }
    }
    say!(
        "fly: done: {}, autopilot frames lost {:.1} %, log rows dropped {}, log rows not written {}, status lines dropped {status_drops}",
        text::summary(&flight.stats, &s, pitot_rejects),
        100.0 * loss,
        flight.stats.log_drops,
        flight.stats.log_lost
    );
    let (why, code) = cause.outcome(args.duration);
    let outcome = match ending {
        Some(Event::HandedOver { granted, asked, .. }) => match asked {
            Some(m) if m != granted => format!("PX4 shows {} (fly asked for {})", granted.name(), m.name()),
            _ => format!("PX4 shows {}", granted.name()),
        },
        Some(Event::HandoverUnconfirmed(_, m)) => format!(
            "PX4 did not leave OFFBOARD within {handover_timeout} s ({}; its offboard-loss failsafe takes over)",
            m.map_or("nothing requested".to_string(), |m| format!("asked for {}", m.name()))
        ),
        Some(Event::StopCutShort(m)) => format!(
            "cut short by a second signal before PX4 showed {} (its offboard-loss failsafe takes over if the request was lost)",
            m.map_or("a mode of its own", Px4Mode::name)
        ),
        _ => format!("not in control ({})", flight.phase().name()),
    };
    if let Some(w) = &exposed {
        say!("fly: WARNING (repeated): {w}");
    }
    if let Some(e) = log_error {
        say!("fly: stopped: {why}; {outcome}; log {} incomplete; exit 2", log_path.display());
        return Err(anyhow::Error::new(e).context(format!("flight log {}: cannot write", log_path.display())));
    }
    say!("fly: stopped: {why}; {outcome}; log {} closed; exit {code}", log_path.display());
    Ok(ExitCode::from(code))
}

/// A warning when `fly` listens on UDP beyond the loopback without signing: anyone on the
/// network can then send frames with the autopilot's ids (they are admitted) and read the link.
pub fn exposed_without_signing(url: &str, signing: bool) -> Option<String> {
    let rest = url.strip_prefix("udpin:")?;
    let host = rest.rsplit_once(':').map_or(rest, |(h, _)| h).trim_matches(['[', ']']);
    let loopback = host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback());
    (!loopback && !signing).then(|| {
        format!(
            "{url} listens beyond the loopback without MAVLink signing: any host on that network can pose as the autopilot; set [signing] key_file, or bind 127.0.0.1"
        )
    })
}

/// One tick's report for the status thread.
struct StatusMsg {
    report: TickReport,
    stats: FlightStats,
    link: LinkStats,
    /// Print the status line (else only the event).
    line: bool,
    /// The largest signing timestamp used so far (signing on).
    signing_timestamp: Option<u64>,
    /// The pitot's message, the tick `telemetry.pitot` chose it (said once).
    pitot_wire: Option<PitotWire>,
    /// The pre-flight check, the tick it was done.
    preflight: Option<windmpc_runtime::mavlink::px4::preflight::Check>,
}

/// The status thread: event lines and the status line, until the loop closes the queue; the
/// event that ended the flight, if any.
fn print_status(
    rx: std::sync::mpsc::Receiver<StatusMsg>,
    tty: bool,
    mut signing_clock: Option<SigningClock>,
    log_path: PathBuf,
) -> Option<Event> {
    let mut ending = None;
    while let Ok(m) = rx.recv() {
        let r = &m.report;
        if let Some(w) = m.pitot_wire {
            say!("fly: t={:.2} pitot: reading {} from the autopilot", r.t, w.name());
        }
        if let Some(c) = &mut signing_clock
            && let Some(e) = c.keep_ahead(m.signing_timestamp)
        {
            say!("fly: WARNING: signing timestamp not saved to {}: {e}", c.file.path.display());
        }
        if let Some(e) = r.event {
            if matches!(e, Event::HandedOver { .. } | Event::HandoverUnconfirmed(..) | Event::StopCutShort(_)) {
                ending = Some(e);
            }
            if tty {
                say!();
            }
            say!("fly: t={:.2} event: {}", r.t, text::event_text(e, r));
            if let Some(c) = &m.preflight {
                write_preflight(c, &log_path);
            }
        }
        if m.line {
            let line = text::status_line(r, &m.stats, &m.link);
            if tty {
                say_partial!("\r\x1b[2K{line}");
            } else {
                say!("{line}");
            }
            let _ = std::io::stderr().flush();
        }
    }
    if tty {
        say!();
    }
    ending
}

/// Reads the DLVR on the companion's I2C bus on its own thread at `telemetry.pitot_rate_hz`
/// and queues the readings where SCALED_PRESSURE would go (stamped with our clock at the read).
#[cfg(feature = "i2c")]
fn start_i2c_pitot(
    cfg: &FlyConfig,
    model: &windmpc_model::Model,
    inbox: &std::sync::Arc<std::sync::Mutex<windmpc_runtime::mavlink::px4::inbox::Inbox>>,
    epoch: std::time::Instant,
) -> anyhow::Result<()> {
    let dlvr = windmpc_runtime::wind::dlvr::Dlvr::new(model.pitot.full_scale);
    let rate = cfg.telemetry.pitot_rate_hz;
    let source = windmpc_runtime::wind::source::open_linux_i2c(&cfg.telemetry.i2c_bus, dlvr, rate)
        .with_context(|| format!("I2C pitot on {}", cfg.telemetry.i2c_bus.display()))?;
    flight::spawn_pitot_reader(source, rate, inbox, epoch)?;
    Ok(())
}

#[cfg(not(feature = "i2c"))]
fn start_i2c_pitot(
    _cfg: &FlyConfig,
    _model: &windmpc_model::Model,
    _inbox: &std::sync::Arc<std::sync::Mutex<windmpc_runtime::mavlink::px4::inbox::Inbox>>,
    _epoch: std::time::Instant,
) -> anyhow::Result<()> {
    anyhow::bail!("`telemetry.pitot` = \"i2c\": this build has no I2C support (build with --features i2c)")
}

/// The pre-flight check: one line per finding on stderr, and the same lines in
/// `LOG.preflight.txt` beside the flight log.
fn write_preflight(c: &windmpc_runtime::mavlink::px4::preflight::Check, log_path: &Path) {
    use windmpc_runtime::mavlink::px4::preflight::line;
    let lines: Vec<String> = c.findings().map(line).collect();
    for l in &lines {
        say!("fly: pre-flight: {l}");
    }
    let mut name = log_path.as_os_str().to_owned();
    name.push(".preflight.txt");
    let path = PathBuf::from(name);
    if let Err(e) = std::fs::write(&path, lines.join("\n") + "\n") {
        say!("fly: WARNING: pre-flight check not written to {}: {e}", path.display());
    }
}

/// The baud of a `serial:DEVICE:BAUD` address.
pub fn serial_baud(url: &str) -> Option<u32> {
    url.strip_prefix("serial:")?.rsplit_once(':')?.1.parse().ok()
}

#[cfg(test)]
mod tests {
    #[test]
    fn listening_beyond_the_loopback_without_signing_is_warned_about() {
        use super::exposed_without_signing as w;
        assert!(w("udpin:0.0.0.0:14540", false).is_some());
        assert!(w("udpin:192.168.1.5:14540", false).is_some());
        assert!(w("udpin:0.0.0.0:14540", true).is_none());
        assert!(w("udpin:127.0.0.1:14540", false).is_none());
        assert!(w("udpin:[::1]:14540", false).is_none());
        assert!(w("udpout:10.0.0.2:14540", false).is_none());
    }

    #[test]
    fn the_serial_baud_comes_from_the_address() {
        assert_eq!(super::serial_baud("serial:/dev/ttyAMA0:921600"), Some(921_600));
        assert_eq!(super::serial_baud("udpin:0.0.0.0:14540"), None);
    }
}
