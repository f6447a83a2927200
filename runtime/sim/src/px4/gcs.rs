//! The ground station a PX4 run needs: PX4 returns home without one (its data-link-loss
//! failsafe, `COM_DL_LOSS_T`), and a user's takeoff comes from one.
//!
//! It talks to PX4's ground-station link (UDP 18570 + instance, from an ephemeral port: PX4
//! answers the address it hears from), sends a GCS HEARTBEAT at 1 Hz from a thread of its own,
//! and keeps what PX4 says: its mode and arming from HEARTBEAT, every STATUSTEXT, the
//! COMMAND_ACKs, the local position estimate and position target, EXTENDED_SYS_STATE's landed
//! state, HOME_POSITION and AUTOPILOT_VERSION. Commands are COMMAND_LONG, resent until PX4 acks
//! them (PX4 answers each one).
use mavlink::dialects::common::{
    AUTOPILOT_VERSION_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, MANUAL_CONTROL_DATA, MavAutopilot, MavCmd,
    MavLandedState, MavMessage, MavModeFlag, MavResult, MavState, MavType,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::Px4Mode;

/// Our ids on PX4's ground-station link (QGroundControl's).
pub const GCS_IDS: (u8, u8) = (255, 190);

/// What PX4 told the ground station.
#[derive(Debug, Clone, Default)]
pub struct GcsView {
    /// Seconds since the link opened of the last HEARTBEAT, and its mode and arming.
    pub heartbeat: Option<(f64, Px4Mode, bool)>,
    /// Every mode change the heartbeats showed: (s since the link opened, mode).
    pub modes: Vec<(f64, Px4Mode)>,
    /// (s, severity, text) of every STATUSTEXT.
    pub statustexts: Vec<(f64, u8, String)>,
    /// (s, command, result) of every COMMAND_ACK.
    pub acks: Vec<(f64, MavCmd, MavResult)>,
    /// PX4's LOCAL_POSITION_NED: (s, position, velocity).
    pub local_position: Option<(f64, [f64; 3], [f64; 3])>,
    /// POSITION_TARGET_LOCAL_NED's position (the Hold point in AUTO modes).
    pub position_target: Option<[f64; 3]>,
    /// PX4's landed state.
    pub landed: Option<MavLandedState>,
    /// Whether PX4 sent a home position.
    pub home: bool,
    /// AUTOPILOT_VERSION's `flight_sw_version` as `major.minor.patch`.
    pub version: Option<String>,
    /// ODOMETRY's position variances (m^2, x y z: `pose_covariance` 0, 6, 11), when asked for.
    pub position_variance: Option<[f64; 3]>,
    /// (name, value) of every PARAM_VALUE (integers decoded from their bytes).
    pub params: Vec<(String, f64)>,
    /// (s, system, component, text) of every STATUSTEXT PX4 forwarded from another component
    /// (a companion's, on its onboard link).
    pub forwarded_statustexts: Vec<(f64, u8, u8, String)>,
}

/// See the module doc.
pub struct Gcs {
    link: Arc<Link>,
    view: Arc<Mutex<GcsView>>,
    stop: Arc<AtomicBool>,
    heartbeat: Option<std::thread::JoinHandle<()>>,
    target: (u8, u8),
    /// The virtual joystick: MANUAL_CONTROL (x, y, z, r) sent at 10 Hz while set.
    sticks: Arc<Mutex<Option<[i16; 4]>>>,
}

impl Gcs {
    /// Opens the link to PX4's ground-station port of `instance` and starts the heartbeat.
    ///
    /// # Errors
    ///
    /// The UDP socket cannot be opened.
    pub fn open(instance: u16) -> anyhow::Result<Gcs> {
        let view = Arc::new(Mutex::new(GcsView::default()));
        let epoch = Instant::now();
        let opts = LinkOptions {
            url: format!("udpout:127.0.0.1:{}", 18570 + u32::from(instance)),
            own: GCS_IDS,
            // Every sender: PX4's own frames (its autopilot component) make the view; the
            // STATUSTEXTs it forwards from others are kept apart.
            accept: Accept::Any,
            signing: None,
        };
        let v = Arc::clone(&view);
        let link = Arc::new(Link::open(&opts, epoch, move |h, m, t| {
            if let Ok(mut view) = v.lock() {
                if h.component_id == 1 {
                    observe(&mut view, &m, t);
                } else if let MavMessage::STATUSTEXT(s) = &m {
                    let text = String::from_utf8_lossy(s.text.as_ref()).trim_end_matches('\0').to_string();
                    view.forwarded_statustexts.push((t, h.system_id as u8, h.component_id, text));
                }
            }
        })?);
        let stop = Arc::new(AtomicBool::new(false));
        let sticks: Arc<Mutex<Option<[i16; 4]>>> = Arc::new(Mutex::new(None));
        let target = (1 + instance as u8, 1);
        let (l, s, st) = (Arc::clone(&link), Arc::clone(&stop), Arc::clone(&sticks));
        let heartbeat = std::thread::Builder::new().name("gcs-heartbeat".into()).spawn(move || {
            while !s.load(Ordering::Relaxed) {
                let _ = l.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: MavType::MAV_TYPE_GCS,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                    base_mode: MavModeFlag::empty(),
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                }));
                for _ in 0..10 {
                    if s.load(Ordering::Relaxed) {
                        return;
                    }
                    if let Some([x, y, z, r]) = st.lock().ok().and_then(|g| *g) {
                        let _ = l.send(&MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
                            target: target.0,
                            x,
                            y,
                            z,
                            r,
                            ..Default::default()
                        }));
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        })?;
        Ok(Gcs { link, view, stop, heartbeat: Some(heartbeat), target, sticks })
    }

    /// The virtual joystick's sticks (MANUAL_CONTROL x pitch, y roll, r yaw in -1000..1000, z
    /// throttle 0..1000, 500 centred), sent at 10 Hz from now on; `None` stops it.
    pub fn set_sticks(&self, sticks: Option<[i16; 4]>) {
        if let Ok(mut g) = self.sticks.lock() {
            *g = sticks;
        }
    }

    /// A copy of what PX4 said so far.
    pub fn view(&self) -> GcsView {
        self.view.lock().map(|v| v.clone()).unwrap_or_default()
    }

    /// PX4's mode and arming now (`None` before its first heartbeat).
    pub fn mode(&self) -> Option<(Px4Mode, bool)> {
        self.view.lock().ok().and_then(|v| v.heartbeat.map(|(_, m, a)| (m, a)))
    }

    /// The last STATUSTEXT of at least `severity` (0 emergency .. 7 debug) and up to `n` more
    /// before it, for an error message.
    pub fn last_statustexts(&self, n: usize) -> String {
        let v = self.view();
        let texts: Vec<String> =
            v.statustexts.iter().rev().take(n).rev().map(|(t, _, s)| format!("[{t:.1} s] {s}")).collect();
        if texts.is_empty() { "PX4 said nothing (no STATUSTEXT)".into() } else { texts.join("; ") }
    }

    /// Sends `command` until PX4 acks it (at most `tries`, one a second); the result of the ack.
    ///
    /// # Errors
    ///
    /// No ack in `tries` seconds.
    pub fn command(&self, command: MavCmd, params: [f32; 7], tries: usize) -> anyhow::Result<MavResult> {
        let seen = self.view().acks.len();
        for confirmation in 0..tries {
            let [param1, param2, param3, param4, param5, param6, param7] = params;
            self.link.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                target_system: self.target.0,
                target_component: self.target.1,
                command,
                confirmation: confirmation.min(255) as u8,
                param1,
                param2,
                param3,
                param4,
                param5,
                param6,
                param7,
            }))?;
            let deadline = Instant::now() + Duration::from_secs(1);
            while Instant::now() < deadline {
                if let Some(&(_, _, r)) = self.view().acks[seen..].iter().find(|(_, c, _)| *c == command) {
                    return Ok(r);
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        anyhow::bail!("PX4 did not answer {command:?} in {tries} s; it said: {}", self.last_statustexts(3))
    }

    /// PARAM_SET `name` to `value` (an INT32 parameter's bytes when `int`, as PX4 reads them),
    /// resent until PX4 echoes the new value (at most `tries`, one a second).
    ///
    /// # Errors
    ///
    /// No echo with the value in `tries` seconds.
    pub fn set_param(&self, name: &str, value: f64, int: bool, tries: usize) -> anyhow::Result<()> {
        use mavlink::dialects::common::{MavParamType, PARAM_SET_DATA};
        let (param_value, param_type) = if int {
            (f32::from_bits(value as i32 as u32), MavParamType::MAV_PARAM_TYPE_INT32)
        } else {
            (value as f32, MavParamType::MAV_PARAM_TYPE_REAL32)
        };
        for _ in 0..tries {
            let seen = self.view().params.len();
            self.link.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value,
                target_system: self.target.0,
                target_component: self.target.1,
                param_id: name.into(),
                param_type,
            }))?;
            let deadline = Instant::now() + Duration::from_secs(1);
            while Instant::now() < deadline {
                if self.view().params[seen..].iter().any(|(n, v)| n == name && (*v - value).abs() < 1e-6) {
                    return Ok(());
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        anyhow::bail!("PX4 did not set {name} = {value} in {tries} s; it said: {}", self.last_statustexts(3))
    }

    /// Asks for AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE 148) and waits up to 3 s for it.
    pub fn version(&self) -> Option<String> {
        let _ = self.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3);
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            if let Some(v) = self.view().version {
                return Some(v);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Gcs {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.heartbeat.take() {
            let _ = h.join();
        }
    }
}

/// Folds one message from PX4 into the view.
fn observe(view: &mut GcsView, m: &MavMessage, t: f64) {
    match m {
        MavMessage::HEARTBEAT(h) => {
            let mode = Px4Mode::from_custom_mode(h.custom_mode);
            let armed = h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            if view.modes.last().is_none_or(|(_, last)| *last != mode) {
                view.modes.push((t, mode));
            }
            view.heartbeat = Some((t, mode, armed));
        }
        MavMessage::STATUSTEXT(s) => {
            let text = String::from_utf8_lossy(s.text.as_ref()).trim_end_matches('\0').to_string();
            view.statustexts.push((t, s.severity as u8, text));
        }
        MavMessage::COMMAND_ACK(a) => view.acks.push((t, a.command, a.result)),
        MavMessage::LOCAL_POSITION_NED(p) => {
            view.local_position = Some((
                t,
                [f64::from(p.x), f64::from(p.y), f64::from(p.z)],
                [f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)],
            ));
        }
        MavMessage::POSITION_TARGET_LOCAL_NED(p) => {
            view.position_target = Some([f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
        }
        MavMessage::EXTENDED_SYS_STATE(e) => view.landed = Some(e.landed_state),
        MavMessage::HOME_POSITION(_) => view.home = true,
        MavMessage::AUTOPILOT_VERSION(v) => view.version = Some(version_string(v)),
        MavMessage::PARAM_VALUE(p) => {
            let v = windmpc_runtime::mavlink::px4::preflight::decode(p.param_value, p.param_type);
            view.params.push((p.param_id.to_str().unwrap_or("").to_string(), v));
        }
        MavMessage::ODOMETRY(o) => {
            let c = o.pose_covariance;
            view.position_variance = Some([f64::from(c[0]), f64::from(c[6]), f64::from(c[11])]);
        }
        _ => {}
    }
}

/// `flight_sw_version` is `major << 24 | minor << 16 | patch << 8 | type` (type 255: a release).
fn version_string(v: &AUTOPILOT_VERSION_DATA) -> String {
    let s = v.flight_sw_version;
    let kind = match s & 0xff {
        255 => "",
        0 => " (dev)",
        64..=127 => " (alpha)",
        128..=191 => " (beta)",
        _ => " (rc)",
    };
    format!("{}.{}.{}{kind}", s >> 24, (s >> 16) & 0xff, (s >> 8) & 0xff)
}
