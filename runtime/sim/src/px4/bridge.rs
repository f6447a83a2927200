//! The lockstep loop: the plant as PX4 SITL's simulator, on TCP 4560 + instance.
//!
//! ```text
//! accept PX4's connection (it retries until we listen)
//! loop, one sensor period (4 ms at 250 Hz) each:
//!   step the plant on PX4's last motor outputs      (HilVehicle::step, physics_rate or faster)
//!   send HIL_SENSOR, then HIL_GPS / VISION_POSITION_ESTIMATE and HIL_STATE_QUATERNION when due
//!   wait for PX4's HIL_ACTUATOR_CONTROLS of this time (once PX4 sends them; LOCKSTEP_TIMEOUT)
//!   pace to the wall clock times `speed`
//! ```
//!
//! PX4's clock is the plant's: each HIL_SENSOR sets it, and PX4 answers with the outputs it
//! computed for that time, so PX4 sees a fixed delay of one sensor period whatever the load.
//! The bridge owns the clock: it never sends the next period before PX4's answer (or the
//! timeout, counted in [`BridgeReport::late_outputs`]). Pacing: the plant runs `speed` times
//! the wall clock; behind by more than [`MAX_LAG`] it drops the lag instead of racing to catch
//! up (so a companion on the wall clock never sees time jump), counted in
//! [`BridgeReport::lag_resets`].
use super::hil::{FieldClock, HilVehicle};
use crate::pitot::PitotSample;
use crate::plant::RigidBodyState;
use crate::wind_field::WindField;
use mavlink::dialects::common::{MavMessage, MavModeFlag};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long the bridge waits for PX4's motor outputs of a period before it steps on without
/// them (PX4 stalled or exited).
pub const LOCKSTEP_TIMEOUT: Duration = Duration::from_millis(500);

/// How far (s of wall time) the plant may fall behind its pace before the lag is dropped.
pub const MAX_LAG: f64 = 0.1;

/// How long the bridge waits for PX4 to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(60);

/// Our ids on the simulator link.
const SIM_IDS: (u8, u8) = (1, 51);

/// One recorded instant of the truth.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// s, plant time.
    pub t: f64,
    /// The plant's state.
    pub state: RigidBodyState,
    /// m/s, NED, the air at the centre of mass.
    pub wind: [f64; 3],
    /// PX4's motor outputs in use.
    pub outputs: [f32; 4],
}

/// What the run and the bridge share.
#[derive(Debug, Default)]
pub struct Shared {
    /// Plant time at which the wind field's clock starts (see [`FieldClock`]).
    pub scenario_start: Option<f64>,
    /// Record a [`Sample`] every this many seconds (`None`: not recording).
    pub record_every: Option<f64>,
    /// The samples recorded.
    pub samples: Vec<Sample>,
    /// The probe's samples while recording.
    pub pitot: Vec<PitotSample>,
    /// Stop sending motion capture / GPS (a state loss).
    pub positioning_off: bool,
    /// Plant time now, and the state.
    pub time: f64,
    /// The plant's latest state.
    pub state: Option<RigidBodyState>,
    /// PX4 connected, and whether its outputs say armed.
    pub connected: bool,
    /// Whether PX4's actuators are armed.
    pub armed: bool,
    /// The loop should end.
    pub stop: bool,
}

/// What the loop measured of itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct BridgeReport {
    /// Sensor periods stepped.
    pub steps: u64,
    /// s of plant time.
    pub sim_time: f64,
    /// s of wall time in the loop.
    pub wall_time: f64,
    /// s of the loop thread's CPU time.
    pub cpu_time: f64,
    /// Periods stepped on without PX4's outputs (after [`LOCKSTEP_TIMEOUT`]).
    pub late_outputs: u64,
    /// Times the plant fell more than [`MAX_LAG`] behind its pace.
    pub lag_resets: u64,
}

impl BridgeReport {
    /// CPU seconds of the bridge per simulated second.
    pub fn cpu_per_sim_second(&self) -> f64 {
        if self.sim_time > 0.0 { self.cpu_time / self.sim_time } else { f64::NAN }
    }
}

/// The loop thread's CPU time (s).
fn thread_cpu_time() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0;
    if ok { ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9 } else { f64::NAN }
}

/// Accepts PX4 on `listener` and flies `vehicle` in `field` until `shared.stop`.
///
/// # Errors
///
/// PX4 never connects (or `stop` is set first), or the socket fails.
pub fn run(
    listener: TcpListener,
    mut vehicle: HilVehicle,
    field: &dyn WindField,
    speed: f64,
    shared: &Mutex<Shared>,
) -> anyhow::Result<BridgeReport> {
    let stream = accept(&listener, shared)?;
    stream.set_nodelay(true)?;
    if let Ok(mut s) = shared.lock() {
        s.connected = true;
    }
    let (tx, rx) = mpsc::channel::<(u64, [f32; 4], bool)>();
    let reader_stream = stream.try_clone()?;
    let reader = std::thread::Builder::new().name("px4-sim-rx".into()).spawn(move || {
        let mut r = MavlinkReader::new(reader_stream);
        while let Ok((_, msg)) = r.read_message::<MavMessage>(MavlinkVersion::V2) {
            if let MavMessage::HIL_ACTUATOR_CONTROLS(c) = msg {
                let armed = c.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                let out = [c.controls[0], c.controls[1], c.controls[2], c.controls[3]];
                if tx.send((c.time_usec, out, armed)).is_err() {
                    return;
                }
            }
        }
    })?;
    let result = lockstep(&stream, &rx, &mut vehicle, field, speed, shared);
    let _ = stream.shutdown(std::net::Shutdown::Both);
    let _ = reader.join();
    result
}

fn accept(listener: &TcpListener, shared: &Mutex<Shared>) -> anyhow::Result<TcpStream> {
    listener.set_nonblocking(true)?;
    let deadline = Instant::now() + CONNECT_TIMEOUT;
    loop {
        match listener.accept() {
            Ok((s, _)) => {
                s.set_nonblocking(false)?;
                return Ok(s);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(e.into()),
        }
        anyhow::ensure!(
            !shared.lock().map(|s| s.stop).unwrap_or(true),
            "stopped before PX4 connected to the simulator port"
        );
        anyhow::ensure!(
            Instant::now() < deadline,
            "PX4 did not connect to the simulator port {} in {} s",
            listener.local_addr().map(|a| a.port()).unwrap_or(0),
            CONNECT_TIMEOUT.as_secs()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn lockstep(
    mut stream: &TcpStream,
    rx: &mpsc::Receiver<(u64, [f32; 4], bool)>,
    vehicle: &mut HilVehicle,
    field: &dyn WindField,
    speed: f64,
    shared: &Mutex<Shared>,
) -> anyhow::Result<BridgeReport> {
    let mut report = BridgeReport::default();
    let cpu0 = thread_cpu_time();
    let wall0 = Instant::now();
    let mut anchor = (Instant::now(), vehicle.time());
    let mut outputs_seen = false;
    let mut outputs = [0.0f32; 4];
    let mut next_record = f64::NEG_INFINITY;
    let mut sequence: u8 = 0;
    let mut buf = Vec::with_capacity(1024);
    loop {
        let (start, record_every, positioning_off, stop) = match shared.lock() {
            Ok(s) => (s.scenario_start, s.record_every, s.positioning_off, s.stop),
            Err(_) => anyhow::bail!("the run's state was poisoned"),
        };
        if stop {
            break;
        }
        let clock = FieldClock { field, start };
        let step = vehicle.step(&clock);
        let t = vehicle.time();
        let t_usec = (t * 1e6).round() as u64;
        buf.clear();
        for m in &step.messages {
            if positioning_off && matches!(m, MavMessage::HIL_GPS(_) | MavMessage::VISION_POSITION_ESTIMATE(_)) {
                continue;
            }
            let header = MavHeader { system_id: u32::from(SIM_IDS.0), component_id: SIM_IDS.1, sequence };
            sequence = sequence.wrapping_add(1);
            mavlink::write_v2_msg(&mut buf, header, m)?;
        }
        stream.write_all(&buf)?;
        report.steps += 1;
        // PX4's answer for this time (older answers are drained).
        let deadline = Instant::now() + LOCKSTEP_TIMEOUT;
        let mut armed = None;
        loop {
            let wait = if outputs_seen { deadline.saturating_duration_since(Instant::now()) } else { Duration::ZERO };
            match rx.recv_timeout(wait) {
                Ok((time, out, a)) => {
                    outputs_seen = true;
                    outputs = out;
                    armed = Some(a);
                    if time + 1000 >= t_usec {
                        break;
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if outputs_seen {
                        report.late_outputs += 1;
                    }
                    break;
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    anyhow::bail!("PX4 closed the simulator connection at t = {t:.2} s")
                }
            }
        }
        let armed_now = armed.unwrap_or_else(|| shared.lock().map(|s| s.armed).unwrap_or(false));
        vehicle.set_outputs(outputs, armed_now);
        if let Ok(mut s) = shared.lock() {
            s.time = t;
            s.state = Some(*vehicle.state());
            s.armed = armed_now;
            if let Some(every) = record_every {
                if let Some(p) = step.pitot {
                    s.pitot.push(p);
                }
                if t + 1e-9 >= next_record {
                    next_record = if next_record.is_finite() { next_record + every } else { t + every };
                    let state = *vehicle.state();
                    s.samples.push(Sample { t, state, wind: clock.velocity(state.position, t), outputs });
                }
            } else {
                next_record = f64::NEG_INFINITY;
            }
        }
        if speed.is_finite() && speed > 0.0 {
            let due = anchor.0 + Duration::from_secs_f64(((t - anchor.1) / speed).max(0.0));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            } else if (now - due).as_secs_f64() > MAX_LAG {
                report.lag_resets += 1;
                anchor = (now, t);
            }
        }
    }
    report.sim_time = vehicle.time();
    report.wall_time = wall0.elapsed().as_secs_f64();
    report.cpu_time = thread_cpu_time() - cpu0;
    Ok(report)
}

/// A shared state for one run.
pub fn shared() -> Arc<Mutex<Shared>> {
    Arc::new(Mutex::new(Shared::default()))
}
