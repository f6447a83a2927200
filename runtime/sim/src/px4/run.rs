//! One run of one controller through the real PX4, and the experiments' jobs flown that way.
//!
//! ```text
//! fresh folder OUT/px4/<what>_<controller>_seed<S>/: PX4's working folder (its ULog stays)
//! bridge listens (TCP 4560 + i) -> PX4 starts (instance i) and connects -> lockstep
//! ground station (UDP 18570 + i): heartbeat; arm, then takeoff to MIS_TAKEOFF_ALT (the hover
//!   point, 2 m), as QGroundControl does; wait for Hold there
//! Hold 3 s: the estimate's offset from the truth (GPS's error at the EKF's origin is not the
//!   controller's)
//! px4:  the field starts; PX4's Hold flies the evaluation
//! MPCs: `windmpc fly` on PX4's onboard link (UDP 14540 + i) with the controller's config;
//!       the field starts when PX4 shows OFFBOARD
//! after settle + duration: SIGINT to fly (it hands back to Hold), PX4 stopped (SIGINT: log closed)
//! ```
//!
//! The error is the truth's, from the reference in the truth's frame: Hold's target
//! (POSITION_TARGET_LOCAL_NED) for `px4`, fly's `ref_p*` (its flight log) for the MPCs, each
//! moved into the simulation's frame by the estimate's offset measured in the Hold before.
//! The probe, the wind, the seeds and the trace are the in-process run's; the trace's pipeline
//! columns come from fly's flight log (NaN for `px4`).
use super::bridge::{self, BridgeReport, Shared};
use super::gcs::Gcs;
use super::hil::{HilVehicle, Positioning};
use super::install::{ParamValue, Px4Install, Px4Process};
use crate::closed_loop::{ControllerKind, ErrorSums, RunConfig, RunResult, Site, TraceRow, headwind, loss};
use crate::experiments::fields::BuiltField;
use crate::experiments::{Common, Job};
use crate::sitl::HOVER_ALTITUDE;
use crate::wind_field::WindField;
use anyhow::Context;
use mavlink::dialects::common::{MavCmd, MavResult};
use mpc_generated::generated::TS;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use windmpc_model::Model;
use windmpc_runtime::mavlink::px4::Px4Mode;

/// s, the Hold after the takeoff before the controller starts.
pub const HOLD_BEFORE: f64 = 3.0;

/// How the experiments reach PX4.
#[derive(Debug)]
pub struct Px4Setup {
    /// The PX4 SITL build.
    pub install: Px4Install,
    /// The `windmpc` executable whose `fly` flies the MPCs.
    pub fly: PathBuf,
    /// PX4 instance (ports shifted by it).
    pub instance: u16,
    /// Plant time per wall time for the `px4` runs (the MPC runs fly at 1: `fly` is on the wall clock).
    pub speed: f64,
    /// What the runs measured beyond [`RunResult`], in job order.
    pub runs: Mutex<Vec<Px4Run>>,
    /// PX4's version as it reports it (AUTOPILOT_VERSION).
    pub version: Mutex<Option<String>>,
    /// The same jobs flown in process, for the report's comparison.
    pub in_process: Mutex<Vec<RunResult>>,
    /// PX4 parameters set after the vehicle's ([`vehicle_params`]), replacing any of the same
    /// name: a test's wrong `MPC_THR_HOVER`, say.
    pub param_overrides: Vec<(&'static str, ParamOverride)>,
}

/// A parameter of [`Px4Setup::param_overrides`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamOverride {
    /// This value.
    Set(ParamValue),
    /// The vehicle's own (float) value times this factor.
    Scale(f64),
}

/// What one PX4 run measured beyond the experiment's [`RunResult`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Px4Run {
    /// The controller flown.
    pub controller: String,
    /// The seed.
    pub seed: u64,
    /// The run's folder (PX4's working folder: its ULog, console, parameters; fly's log).
    pub folder: String,
    /// The ULog PX4 wrote, if any.
    pub ulog: Option<String>,
    /// s from the takeoff command to Hold at the hover point.
    pub takeoff_s: f64,
    /// s from starting `fly` to its first row in OFFBOARD (fly's own log).
    pub to_offboard_s: Option<f64>,
    /// s from fly's stop to PX4 out of OFFBOARD (fly's log: first `stopping` row to its end row).
    pub handover_s: Option<f64>,
    /// PX4's mode after the run.
    pub final_mode: String,
    /// Any STATUSTEXT of PX4 that names a failsafe during the run.
    pub failsafes: Vec<String>,
    /// m, the estimate's offset from the truth in the Hold before (truth - estimate).
    pub estimate_offset: [f64; 3],
    /// The bridge's counters.
    pub bridge: BridgeReport,
}

/// Flies `jobs` one after another through PX4 (each needs the wall clock), with a progress line.
///
/// # Errors
///
/// A run that cannot reach its start state (PX4's words in the error), or a controller `fly`
/// cannot fly.
pub fn run_jobs(
    common: &Common,
    setup: &Px4Setup,
    fields: &[BuiltField],
    jobs: &[&Job],
    what: &str,
) -> anyhow::Result<Vec<RunResult>> {
    let (model, out, quiet) = (&common.model, &common.out, common.quiet);
    {
        use rayon::prelude::*;
        let flown: anyhow::Result<Vec<RunResult>> = jobs
            .par_iter()
            .map(|job| {
                let field = fields.get(job.field).ok_or_else(|| anyhow::anyhow!("job names field {}", job.field))?;
                crate::closed_loop::run(model, field.field.as_ref(), &job.cfg)
            })
            .collect();
        if let Ok(mut v) = setup.in_process.lock() {
            *v = flown?;
        }
    }
    let mut results = Vec::with_capacity(jobs.len());
    for (i, job) in jobs.iter().enumerate() {
        let field = fields.get(job.field).ok_or_else(|| anyhow::anyhow!("job names field {}", job.field))?;
        let name =
            format!("{what}_{}_seed{}", crate::experiments::output::file_key(job.cfg.controller.name()), job.cfg.seed);
        if !quiet {
            log::info!("px4 run {}/{}: {name}", i + 1, jobs.len());
        }
        let dir = out.join("px4").join(&name);
        if dir.exists() {
            std::fs::remove_dir_all(&dir)
                .with_context(|| format!("{}: cannot clear the last run's folder", dir.display()))?;
        }
        let (result, run) = fly_job(model, &common.model_path, setup, field.field.as_ref(), &job.cfg, &dir, quiet)
            .with_context(|| format!("{name} through PX4 (its folder: {})", dir.display()))?;
        if let Ok(mut runs) = setup.runs.lock() {
            runs.push(run);
        }
        results.push(result);
    }
    Ok(results)
}

/// The positioning and its errors at `site`.
fn positioning(model: &Model, site: Site) -> (Positioning, windmpc_model::EstimateNoise) {
    match site {
        Site::Indoor => (Positioning::MotionCapture, model.simulator.estimate_indoor.clone()),
        Site::Simulation => (Positioning::Gps, model.simulator.estimate_indoor.clone()),
        Site::Outdoor => (Positioning::Gps, model.simulator.estimate_outdoor.clone()),
    }
}

/// PX4's parameters for the model's vehicle: every gain, limit and filter from the model file
/// (the in-process `px4` baseline's numbers), the thrust model and hover thrust of the plant,
/// the takeoff to the hover point, and EKF2 for the site's positioning.
pub fn vehicle_params(
    model: &Model,
    vehicle: &HilVehicle,
    positioning: Positioning,
    latency: f64,
) -> Vec<(&'static str, ParamValue)> {
    let s = &model.simulator;
    let (rc, pc) = (&s.rate_control, &s.position_control);
    let f = ParamValue::Float;
    let mut p = vec![
        ("THR_MDL_FAC", f(s.aero.thrust_model_factor)),
        ("MPC_THR_HOVER", f(vehicle.hover_setpoint().clamp(0.1, 0.8))),
        ("MC_ROLLRATE_P", f(rc.p[0])),
        ("MC_PITCHRATE_P", f(rc.p[1])),
        ("MC_YAWRATE_P", f(rc.p[2])),
        ("MC_ROLLRATE_I", f(rc.i[0])),
        ("MC_PITCHRATE_I", f(rc.i[1])),
        ("MC_YAWRATE_I", f(rc.i[2])),
        ("MC_ROLLRATE_D", f(rc.d[0])),
        ("MC_PITCHRATE_D", f(rc.d[1])),
        ("MC_YAWRATE_D", f(rc.d[2])),
        ("MC_RR_INT_LIM", f(rc.integrator_limit[0])),
        ("MC_PR_INT_LIM", f(rc.integrator_limit[1])),
        ("MC_YR_INT_LIM", f(rc.integrator_limit[2])),
        ("IMU_DGYRO_CUTOFF", f(rc.d_cutoff)),
        ("IMU_GYRO_CUTOFF", f(s.sensing.gyro_cutoff)),
        ("MC_ROLL_P", f(pc.attitude_p[0])),
        ("MC_PITCH_P", f(pc.attitude_p[1])),
        ("MC_YAW_P", f(pc.attitude_p[2])),
        ("MC_ROLLRATE_MAX", f(pc.rate_max_deg[0])),
        ("MC_PITCHRATE_MAX", f(pc.rate_max_deg[1])),
        ("MC_YAWRATE_MAX", f(pc.rate_max_deg[2])),
        ("MPC_XY_P", f(pc.position_p[0])),
        ("MPC_Z_P", f(pc.position_p[2])),
        ("MPC_XY_VEL_P_ACC", f(pc.velocity_p[0])),
        ("MPC_Z_VEL_P_ACC", f(pc.velocity_p[2])),
        ("MPC_XY_VEL_I_ACC", f(pc.velocity_i[0])),
        ("MPC_Z_VEL_I_ACC", f(pc.velocity_i[2])),
        ("MPC_XY_VEL_D_ACC", f(pc.velocity_d[0])),
        ("MPC_Z_VEL_D_ACC", f(pc.velocity_d[2])),
        ("MPC_VELD_LP", f(pc.velocity_d_cutoff)),
        ("MPC_XY_VEL_MAX", f(pc.velocity_max[0])),
        ("MPC_Z_VEL_MAX_UP", f(pc.velocity_max[1])),
        ("MPC_Z_VEL_MAX_DN", f(pc.velocity_max[2])),
        ("MPC_TILTMAX_AIR", f(pc.tilt_max_deg)),
        ("MPC_THR_MIN", f(pc.thrust_min)),
        ("MIS_TAKEOFF_ALT", f(HOVER_ALTITUDE)),
        // One EKF2 on one IMU and magnetometer (PX4 SITL's startup script runs three, one per
        // simulated IMU, and its selector then picks; the simulated IMUs are one sensor here).
        // One instance also takes the ground station's EKF origin (SET_GPS_GLOBAL_ORIGIN) for
        // the estimate the vehicle flies on, and costs a third of the CPU.
        ("EKF2_MULTI_IMU", ParamValue::Int(0)),
        ("SENS_IMU_MODE", ParamValue::Int(1)),
        ("EKF2_MULTI_MAG", ParamValue::Int(0)),
        ("SENS_MAG_MODE", ParamValue::Int(1)),
    ];
    match positioning {
        Positioning::Gps => p.push(("EKF2_GPS_DELAY", f((latency * 1000.0).max(0.0)))),
        Positioning::MotionCapture => {
            // Vision position and yaw, vision height, no magnetometer, no GPS: EKF2's
            // motion-capture set-up (PX4 user guide, "Using Vision or Motion Capture Systems").
            p.push(("EKF2_AID_MASK", ParamValue::Int(24)));
            p.push(("EKF2_HGT_MODE", ParamValue::Int(3)));
            p.push(("EKF2_MAG_TYPE", ParamValue::Int(5)));
            p.push(("EKF2_EV_DELAY", f((latency * 1000.0).max(0.0))));
        }
    }
    p
}

/// The state's error from `reference` (both in the simulation's frame).
fn relative(s: &crate::plant::RigidBodyState, reference: [f64; 3]) -> crate::plant::RigidBodyState {
    let mut r = *s;
    r.position = std::array::from_fn(|i| s.position[i] - reference[i]);
    r
}

/// One PX4 instance with the vehicle behind it, its bridge running, a ground station on its
/// link: what a run (or a test) drives. Made by [`with_session`].
pub struct Session<'a> {
    /// The PX4 process.
    pub px4: &'a mut Px4Process,
    /// The ground station.
    pub gcs: Gcs,
    /// What the bridge thread shares.
    pub shared: &'a Mutex<Shared>,
    /// The run's folder (PX4's working folder).
    pub dir: PathBuf,
    /// The model file `fly` loads.
    pub model_path: PathBuf,
    /// The `windmpc` executable.
    pub fly_exe: PathBuf,
    /// No progress lines.
    pub quiet: bool,
    /// GPS or motion capture.
    pub positioning: Positioning,
    /// PX4's position estimate (LOCAL_POSITION_NED) while [`Session::fly_until`] flies: (plant
    /// time, position in PX4's local frame), one a message.
    pub estimates: Vec<(f64, [f64; 3])>,
}

/// Starts PX4 (instance `setup.instance`) in `dir` with the vehicle of `model` and `cfg` (boom,
/// physics, seed, site) behind it in `field`, runs `script` on the session, then stops the
/// bridge and PX4 (every path: no process outlives the call). Returns what `script` returned,
/// the bridge's report and PX4's ULog.
///
/// # Errors
///
/// The simulator port is taken, PX4 cannot start or never connects, or `script` fails.
#[allow(clippy::too_many_arguments)]
pub fn with_session<T>(
    model: &Model,
    model_path: &Path,
    setup: &Px4Setup,
    field: &dyn WindField,
    cfg: &RunConfig,
    dir: &Path,
    quiet: bool,
    script: impl FnOnce(&mut Session) -> anyhow::Result<T>,
) -> anyhow::Result<(T, BridgeReport, Option<PathBuf>)> {
    let (pos, noise) = positioning(model, cfg.site);
    let vehicle = HilVehicle::new(model, &cfg.boom, cfg.physics, cfg.seed, pos, &noise, HOVER_ALTITUDE);
    let mut params = vehicle_params(model, &vehicle, pos, noise.latency);
    for &(name, o) in &setup.param_overrides {
        let own = params.iter().find(|(n, _)| *n == name).map(|(_, v)| *v);
        let value = match (o, own) {
            (ParamOverride::Set(v), _) => v,
            (ParamOverride::Scale(k), Some(ParamValue::Float(v))) => ParamValue::Float(v * k),
            (ParamOverride::Scale(_), _) => anyhow::bail!("{name}: not a float parameter of the vehicle's to scale"),
        };
        params.retain(|(n, _)| *n != name);
        params.push((name, value));
    }
    let port = 4560 + setup.instance;
    let listener = TcpListener::bind(("127.0.0.1", port)).with_context(|| {
        format!(
            "TCP {port} (PX4's simulator port for instance {}) is in use: another simulator or PX4 run",
            setup.instance
        )
    })?;
    let speed = if cfg.controller == ControllerKind::Px4 { setup.speed } else { 1.0 };
    let mut px4 = Px4Process::start(&setup.install, dir, setup.instance, &params, speed)?;
    let shared = bridge::shared();
    let outcome = std::thread::scope(|scope| {
        let sh = &shared;
        let bridge = scope.spawn(move || bridge::run(listener, vehicle, field, speed, sh));
        // The bridge stops on every way out of the script, a panic included (the scope joins it).
        let _stop = StopBridge(&shared);
        let result =
            Session::open(&mut px4, &shared, dir, model_path, setup, quiet, pos).and_then(|mut s| script(&mut s));
        if let Ok(mut s) = shared.lock() {
            s.stop = true;
        }
        let report = bridge.join().map_err(|_| anyhow::anyhow!("the bridge thread panicked"))?;
        match (result, report) {
            (Ok(s), Ok(r)) => Ok((s, r)),
            (Err(e), _) => Err(e),
            (Ok(_), Err(e)) => Err(e),
        }
    });
    px4.stop();
    let (value, report) = outcome?;
    Ok((value, report, px4.ulogs().last().cloned()))
}

/// Sets the bridge's stop flag when dropped.
struct StopBridge<'a>(&'a Mutex<Shared>);

impl Drop for StopBridge<'_> {
    fn drop(&mut self) {
        match self.0.lock() {
            Ok(mut s) => s.stop = true,
            Err(p) => p.into_inner().stop = true,
        }
    }
}

/// Flies one job through PX4 in `dir`.
fn fly_job(
    model: &Model,
    model_path: &Path,
    setup: &Px4Setup,
    field: &dyn WindField,
    cfg: &RunConfig,
    dir: &Path,
    quiet: bool,
) -> anyhow::Result<(RunResult, Px4Run)> {
    anyhow::ensure!(
        flies(cfg.controller),
        "controller {} has no `fly` configuration (PX4 runs fly px4, unaware, aware, unaware+i, aware+i)",
        cfg.controller.name()
    );
    let (script, report, ulog) =
        with_session(model, model_path, setup, field, cfg, dir, quiet, |s| experiment_run(model, cfg, s))?;
    let mut run = script.run;
    run.bridge = report;
    run.ulog = ulog.map(|p| p.display().to_string());
    Ok((script.result, run))
}

/// Whether a run through PX4 can fly controller `c` (PX4's own Hold, or an MPC `fly` flies).
pub fn flies(c: ControllerKind) -> bool {
    c == ControllerKind::Px4 || fly_controls(c).is_some()
}

/// fly's `[control]` for an MPC controller: (wind_preview, integral).
pub fn fly_controls(c: ControllerKind) -> Option<(bool, bool)> {
    match c {
        ControllerKind::Unaware => Some((false, false)),
        ControllerKind::Aware => Some((true, false)),
        ControllerKind::UnawareI => Some((false, true)),
        ControllerKind::AwareI => Some((true, true)),
        _ => None,
    }
}

struct Script {
    result: RunResult,
    run: Px4Run,
}

impl<'a> Session<'a> {
    fn open(
        px4: &'a mut Px4Process,
        shared: &'a Mutex<Shared>,
        dir: &Path,
        model_path: &Path,
        setup: &Px4Setup,
        quiet: bool,
        positioning: Positioning,
    ) -> anyhow::Result<Session<'a>> {
        let connected = wait_alive(px4, bridge::CONNECT_TIMEOUT, || shared.lock().is_ok_and(|s| s.connected))?;
        anyhow::ensure!(connected, "PX4 did not connect to its simulator port; its output:\n{}", px4.console_tail(15));
        let gcs = Gcs::open(px4.instance)?;
        let mut s = Session {
            px4,
            gcs,
            shared,
            dir: dir.to_path_buf(),
            model_path: std::fs::canonicalize(model_path)
                .with_context(|| format!("model file {}", model_path.display()))?,
            fly_exe: setup.fly.clone(),
            quiet,
            positioning,
            estimates: Vec::new(),
        };
        s.say("PX4 connected to the simulator; waiting for its heartbeat on the ground-station link");
        let instance = s.px4.instance;
        anyhow::ensure!(
            s.wait(Duration::from_secs(30), |s| s.gcs.mode().is_some())?,
            "PX4 sent no heartbeat on its ground-station link (UDP {}) in 30 s; its output:\n{}",
            18570 + u32::from(instance),
            s.px4.console_tail(15)
        );
        if let Ok(mut v) = setup.version.lock()
            && v.is_none()
        {
            *v = s.gcs.version();
        }
        // ODOMETRY on the ground station's link too (10 Hz): its covariance says how sure EKF2 is.
        let _ = s.gcs.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [331.0, 1e5, 0.0, 0.0, 0.0, 0.0, 0.0], 2);
        Ok(s)
    }

    /// A progress event (none with `quiet`); the binary prints it.
    pub fn say(&self, text: &str) {
        if !self.quiet {
            log::info!("  {text}");
        }
    }

    /// Plant time now (s since PX4's boot).
    pub fn now(&self) -> f64 {
        self.shared.lock().map(|s| s.time).unwrap_or(f64::NAN)
    }

    /// The plant's state now.
    pub fn truth(&self) -> Option<crate::plant::RigidBodyState> {
        self.shared.lock().ok().and_then(|s| s.state)
    }

    /// Waits (wall clock) until `done`, checking that PX4 runs; `false` at the timeout.
    ///
    /// # Errors
    ///
    /// PX4 exited.
    pub fn wait(&mut self, timeout: Duration, mut done: impl FnMut(&Session) -> bool) -> anyhow::Result<bool> {
        let deadline = Instant::now() + timeout;
        loop {
            if done(self) {
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            self.px4.check_running()?;
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// As a ground station: Hold, arm, take off to `MIS_TAKEOFF_ALT` (the hover point), and
    /// wait for Hold there. Returns the plant-time seconds from the takeoff command to Hold.
    ///
    /// # Errors
    ///
    /// PX4 refuses (its STATUSTEXT in the message) or does not get there in time.
    pub fn take_off(&mut self) -> anyhow::Result<f64> {
        if self.positioning == Positioning::MotionCapture {
            return self.take_off_in_position_mode();
        }
        // Hold before arming, as a ground station does: armed in a manual mode with no stick,
        // PX4 enters its manual-control-loss failsafe and refuses the takeoff.
        self.say("waiting for PX4 to accept Hold and arming (its estimator converging)");
        let deadline = Instant::now() + Duration::from_secs(90);
        self.request_mode(Px4Mode::HOLD, deadline)?;
        self.arm(deadline)?;
        let t_takeoff = self.now();
        let r = self.gcs.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
            3,
        )?;
        anyhow::ensure!(
            r == MavResult::MAV_RESULT_ACCEPTED,
            "PX4 refused the takeoff ({r:?}); it said: {}",
            self.gcs.last_statustexts(4)
        );
        self.say("took off; waiting for Hold at the hover point");
        let reached = self.wait(Duration::from_secs(60), |s| {
            s.gcs.mode().is_some_and(|(m, _)| m == Px4Mode::HOLD)
                && s.truth().is_some_and(|st| {
                    st.position[2].abs() < 0.15 && st.velocity.iter().map(|v| v * v).sum::<f64>().sqrt() < 0.2
                })
        })?;
        anyhow::ensure!(
            reached,
            "the takeoff did not reach Hold at the hover point in 60 s (mode {}, height {:.2} m); PX4 said: {}",
            self.gcs.mode().map_or("none", |(m, _)| m.name()),
            self.truth().map_or(f64::NAN, |s| HOVER_ALTITUDE - s.position[2]),
            self.gcs.last_statustexts(4)
        );
        Ok(self.now() - t_takeoff)
    }

    /// DO_SET_MODE `mode` until PX4 accepts it (its words in the error at `deadline`).
    pub fn request_mode(&mut self, mode: Px4Mode, deadline: Instant) -> anyhow::Result<()> {
        let (p1, p2, p3) = windmpc_runtime::mavlink::px4::set_mode_params(mode);
        loop {
            self.px4.check_running()?;
            let r = self.gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [p1, p2, p3, 0.0, 0.0, 0.0, 0.0], 3)?;
            if r == MavResult::MAV_RESULT_ACCEPTED {
                return Ok(());
            }
            anyhow::ensure!(
                Instant::now() < deadline,
                "PX4 refused {} ({r:?}): no position estimate; it said: {}",
                mode.name(),
                self.gcs.last_statustexts(4)
            );
            std::thread::sleep(Duration::from_secs(1));
        }
    }

    /// Arms until PX4 accepts (its words in the error at `deadline`).
    pub fn arm(&mut self, deadline: Instant) -> anyhow::Result<()> {
        loop {
            self.px4.check_running()?;
            let r = self.gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3)?;
            if r == MavResult::MAV_RESULT_ACCEPTED {
                return Ok(());
            }
            anyhow::ensure!(
                Instant::now() < deadline,
                "PX4 refused to arm ({r:?}); it said: {}",
                self.gcs.last_statustexts(4)
            );
            std::thread::sleep(Duration::from_secs(2));
        }
    }

    /// Indoors: PX4 v1.12 takes no EKF origin without GPS (it prints the new origin but keeps
    /// none), so it has no global position and grants neither Takeoff nor Hold; a ground
    /// station's virtual joystick flies the takeoff in Position mode (throttle up to the hover
    /// point, then centred), and keeps sending centred sticks so that Position mode holds with
    /// no manual-control-loss failsafe.
    fn take_off_in_position_mode(&mut self) -> anyhow::Result<f64> {
        self.say("waiting for PX4 to accept Position mode and arming (its estimator converging)");
        self.gcs.set_sticks(Some([0, 0, 500, 0]));
        let deadline = Instant::now() + Duration::from_secs(90);
        self.request_mode(Px4Mode::POSITION, deadline)?;
        self.arm(deadline)?;
        let t_takeoff = self.now();
        self.gcs.set_sticks(Some([0, 0, 800, 0]));
        self.say("climbing on the virtual joystick to the hover point");
        let up = self.wait(Duration::from_secs(30), |s| s.truth().is_some_and(|st| st.position[2] < 0.1))?;
        self.gcs.set_sticks(Some([0, 0, 500, 0]));
        anyhow::ensure!(
            up,
            "Position mode did not climb to the hover point in 30 s; PX4 said: {}",
            self.gcs.last_statustexts(4)
        );
        let settled = self.wait(Duration::from_secs(30), |s| {
            s.truth().is_some_and(|st| {
                st.position[2].abs() < 0.3 && st.velocity.iter().map(|v| v * v).sum::<f64>().sqrt() < 0.2
            })
        })?;
        anyhow::ensure!(
            settled,
            "Position mode did not settle at the hover point in 30 s; PX4 said: {}",
            self.gcs.last_statustexts(4)
        );
        Ok(self.now() - t_takeoff)
    }

    /// The estimate's mean offset from the truth over `seconds` (truth - estimate, PX4's local
    /// frame): what moves a reference from PX4's frame into the truth's.
    ///
    /// # Errors
    ///
    /// PX4 sends no LOCAL_POSITION_NED.
    pub fn estimate_offset(&mut self, seconds: f64) -> anyhow::Result<[f64; 3]> {
        let mut offset = [0.0; 3];
        let mut n = 0.0;
        let end = Instant::now() + Duration::from_secs_f64(seconds);
        while Instant::now() < end {
            self.px4.check_running()?;
            if let (Some((_, est, _)), Some(truth)) = (self.gcs.view().local_position, self.truth()) {
                let truth_local = [truth.position[0], truth.position[1], truth.position[2] - HOVER_ALTITUDE];
                for i in 0..3 {
                    offset[i] += truth_local[i] - est[i];
                }
                n += 1.0;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        anyhow::ensure!(n > 0.0, "PX4 sent no LOCAL_POSITION_NED on its ground-station link");
        Ok(offset.map(|o| o / n))
    }

    /// Starts `windmpc fly` on PX4's onboard link with a config of the model file, the site's
    /// pitot profile, `[control]` of `controls` (wind_preview, integral), and `extra` (TOML
    /// appended, e.g. a `[telemetry]` line); its log `NAME.csv` and output `NAME.out` in the folder.
    ///
    /// # Errors
    ///
    /// The config cannot be written or fly not started.
    pub fn start_fly(
        &mut self,
        name: &str,
        site: Site,
        controls: (bool, bool),
        extra: &str,
    ) -> anyhow::Result<FlyChild> {
        let config = self.dir.join(format!("{name}.toml"));
        let mut text = format!("model = {:?}\n", self.model_path.display().to_string());
        text += extra;
        if let Some(profile) = site.pitot_profile()
            && !extra.contains("[telemetry]")
        {
            text += &format!("\n[telemetry]\npitot_profile = {profile:?}\n");
        }
        // The paper's controllers (no integral action here) fly its eq. (2): no rotor drag.
        text += &format!(
            "\n[control]\nwind_preview = {}\nintegral = {}\nrotor_drag = {}\n",
            controls.0, controls.1, controls.1
        );
        std::fs::write(&config, text).with_context(|| format!("{}: cannot write", config.display()))?;
        let out_path = self.dir.join(format!("{name}.out"));
        let out = std::fs::File::create(&out_path)?;
        let child = Command::new(&self.fly_exe)
            .arg("fly")
            .arg("--connect")
            .arg(format!("udpin:127.0.0.1:{}", 14540 + u32::from(self.px4.instance)))
            .arg("--config")
            .arg(&config)
            .arg("--log")
            .arg(self.dir.join(format!("{name}.csv")))
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out)
            .spawn()
            .with_context(|| format!("cannot start {} fly", self.fly_exe.display()))?;
        Ok(FlyChild { child, out: out_path, log: self.dir.join(format!("{name}.csv")) })
    }

    /// Waits for PX4 to show OFFBOARD (fly took it), at most `timeout`.
    ///
    /// # Errors
    ///
    /// fly exited or PX4 is not in OFFBOARD by then (PX4's and fly's words in the message).
    pub fn wait_offboard(&mut self, fly: &mut FlyChild, timeout: Duration) -> anyhow::Result<()> {
        let entered = self.wait(timeout, |s| s.gcs.mode().is_some_and(|(m, _)| m.is_offboard()))?;
        anyhow::ensure!(
            entered,
            "fly did not take PX4 into OFFBOARD in {} s (mode {}); PX4 said: {}; fly said:\n{}",
            timeout.as_secs(),
            self.gcs.mode().map_or("none", |(m, _)| m.name()),
            self.gcs.last_statustexts(4),
            fly.said(10)
        );
        Ok(())
    }

    /// Starts the wind field's clock and the truth's recording (every control period) now.
    pub fn start_scenario(&mut self) -> f64 {
        let start = self.now();
        if let Ok(mut s) = self.shared.lock() {
            s.scenario_start = Some(start);
            s.record_every = Some(TS);
        }
        start
    }

    /// Flies until plant time `end`; with `fly`, stops early when PX4 leaves OFFBOARD (then
    /// the time and PX4's mode) and fails when fly exits.
    ///
    /// # Errors
    ///
    /// PX4 or fly exited.
    pub fn fly_until(
        &mut self,
        end: f64,
        mut fly: Option<&mut FlyChild>,
    ) -> anyhow::Result<Option<(f64, &'static str)>> {
        let mut last = None;
        while self.now() < end {
            self.px4.check_running()?;
            if let Some((t, p, _)) = self.gcs.view().local_position
                && last != Some(t)
            {
                last = Some(t);
                self.estimates.push((self.now(), p));
            }
            if let Some(f) = fly.as_mut() {
                if let Ok(Some(status)) = f.child.try_wait() {
                    anyhow::bail!("fly exited ({status}) during the run; fly said:\n{}", f.said(10));
                }
                if let Some((m, _)) = self.gcs.mode()
                    && !m.is_offboard()
                {
                    return Ok(Some((self.now(), m.name())));
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(None)
    }

    /// Stops the recording; the truth and probe samples since [`Session::start_scenario`].
    pub fn take_samples(&mut self) -> (Vec<bridge::Sample>, Vec<crate::pitot::PitotSample>) {
        match self.shared.lock() {
            Ok(mut s) => {
                s.record_every = None;
                (std::mem::take(&mut s.samples), std::mem::take(&mut s.pitot))
            }
            Err(_) => (Vec::new(), Vec::new()),
        }
    }

    /// SIGINT to fly (it hands back to PX4), then waits for it to exit and for PX4's heartbeat
    /// to show a mode other than OFFBOARD. Returns fly's exit status.
    ///
    /// # Errors
    ///
    /// fly does not exit within 15 s.
    pub fn stop_fly(&mut self, fly: &mut FlyChild) -> anyhow::Result<std::process::ExitStatus> {
        // SAFETY: kill(2) on our child's pid.
        unsafe {
            libc::kill(fly.child.id() as i32, libc::SIGINT);
        }
        let mut status = None;
        let deadline = Instant::now() + Duration::from_secs(15);
        while Instant::now() < deadline {
            if let Ok(Some(s)) = fly.child.try_wait() {
                status = Some(s);
                break;
            }
            self.px4.check_running()?;
            std::thread::sleep(Duration::from_millis(20));
        }
        let status =
            status.with_context(|| format!("fly did not exit 15 s after SIGINT; fly said:\n{}", fly.said(10)))?;
        // PX4 shows the hand-over in its next heartbeat.
        self.wait(Duration::from_secs(3), |s| s.gcs.mode().is_some_and(|(m, _)| !m.is_offboard()))?;
        Ok(status)
    }

    /// Stops (or resumes) the GPS or motion capture the vehicle gives PX4: a state loss.
    pub fn set_positioning(&mut self, on: bool) {
        if let Ok(mut s) = self.shared.lock() {
            s.positioning_off = !on;
        }
    }

    /// PX4's STATUSTEXTs from index `from` on that name a failsafe.
    pub fn failsafes_since(&self, from: usize) -> Vec<String> {
        let v = self.gcs.view();
        v.statustexts[from.min(v.statustexts.len())..]
            .iter()
            .filter(|(_, _, s)| s.to_lowercase().contains("failsafe"))
            .map(|(_, _, s)| s.clone())
            .collect()
    }
}

/// Waits for `done` while PX4 runs (before a [`Session`] exists).
fn wait_alive(px4: &mut Px4Process, timeout: Duration, mut done: impl FnMut() -> bool) -> anyhow::Result<bool> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if done() {
            return Ok(true);
        }
        px4.check_running()?;
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(done())
}

/// The experiment's run in a session: take off, hold, the controller, the window, the hand-back.
fn experiment_run(model: &Model, cfg: &RunConfig, s: &mut Session) -> anyhow::Result<Script> {
    let takeoff_s = s.take_off()?;
    let offset = s.estimate_offset(HOLD_BEFORE)?;
    let mut run = Px4Run {
        controller: cfg.controller.name().into(),
        seed: cfg.seed,
        folder: s.dir.display().to_string(),
        ulog: None,
        takeoff_s,
        to_offboard_s: None,
        handover_s: None,
        final_mode: String::new(),
        failsafes: Vec::new(),
        estimate_offset: offset,
        bridge: BridgeReport::default(),
    };
    let hold_target = s.gcs.view().position_target;
    let mut fly = match fly_controls(cfg.controller) {
        Some(controls) => {
            let mut f = s.start_fly("fly", cfg.site, controls, "")?;
            s.say("fly started; waiting for PX4 to show OFFBOARD");
            s.wait_offboard(&mut f, Duration::from_secs(30))?;
            Some(f)
        }
        None => None,
    };
    let start = s.start_scenario();
    s.say(&format!("{} in control; flying {:.0} s", cfg.controller.name(), cfg.settle + cfg.duration));
    let statustexts_before = s.gcs.view().statustexts.len();
    let left_offboard = s.fly_until(start + cfg.settle + cfg.duration, fly.as_mut())?;
    let (samples, pitot) = s.take_samples();
    if let Some(f) = fly.as_mut() {
        s.stop_fly(f)?;
    }
    run.final_mode = s.gcs.mode().map_or("none".into(), |(m, _)| m.name().to_string());
    run.failsafes = s.failsafes_since(statustexts_before);
    let fly_rows = match &fly {
        Some(f) => FlyLog::read(&f.log)?,
        None => FlyLog::default(),
    };
    let reference_local = match &fly {
        None => hold_target.context("PX4 sent no POSITION_TARGET_LOCAL_NED in Hold")?,
        Some(_) => fly_rows.reference.context("fly's log has no row in OFFBOARD")?,
    };
    run.to_offboard_s = fly_rows.to_offboard;
    run.handover_s = fly_rows.handover;
    let reference: [f64; 3] =
        std::array::from_fn(|i| reference_local[i] + offset[i] + if i == 2 { HOVER_ALTITUDE } else { 0.0 });
    let mut result = evaluate(model, cfg, &samples, &pitot, start, reference, &fly_rows, left_offboard);
    // The estimate's error from the reference, in PX4's frame (what the vehicle itself shows).
    let window: Vec<[f64; 3]> = s
        .estimates
        .iter()
        .filter(|(t, _)| *t >= start + cfg.settle)
        .map(|(_, p)| std::array::from_fn(|i| p[i] - reference_local[i]))
        .collect();
    if !window.is_empty() {
        let n = window.len() as f64;
        result.rmse_estimate = std::array::from_fn(|i| (window.iter().map(|e| e[i] * e[i]).sum::<f64>() / n).sqrt());
    }
    Ok(Script { result, run })
}

/// A `fly` process of a session; killed if the session ends while it runs.
pub struct FlyChild {
    /// The process.
    pub child: Child,
    /// Its stdout and stderr.
    pub out: PathBuf,
    /// Its flight log.
    pub log: PathBuf,
}

impl FlyChild {
    /// fly's last `n` lines of output.
    pub fn said(&self, n: usize) -> String {
        tail(&self.out, n)
    }
}

impl Drop for FlyChild {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The last `n` lines of a file.
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// What the run takes from fly's flight log.
#[derive(Debug, Default)]
struct FlyLog {
    /// fly's reference (PX4's local frame) on its first OFFBOARD row.
    reference: Option<[f64; 3]>,
    to_offboard: Option<f64>,
    handover: Option<f64>,
    /// (t since the first OFFBOARD row, pitot_filtered, preview_w0, tau).
    rows: Vec<(f64, f64, f64, f64)>,
}

impl FlyLog {
    fn read(path: &Path) -> anyhow::Result<FlyLog> {
        let text = std::fs::read_to_string(path).with_context(|| format!("fly's log {}", path.display()))?;
        let table = crate::csv_table::CsvTable::parse(path, &text)?;
        let col = |name: &str| table.column(name);
        let (t, phase, rx, ry, rz) = (col("t")?, col("phase")?, col("ref_px")?, col("ref_py")?, col("ref_pz")?);
        let (pf, w0, tau) = (col("pitot_filtered")?, col("preview_w0")?, col("tau")?);
        let mut log = FlyLog::default();
        let mut t_in = None;
        let mut t_stop = None;
        let mut t_last = f64::NAN;
        for row in table.rows() {
            let num = |i: usize| row.num(i);
            let ph = row.text(phase);
            t_last = num(t);
            if ph == "offboard" && t_in.is_none() {
                t_in = Some(num(t));
                log.reference = Some([num(rx), num(ry), num(rz)]);
            }
            if ph == "stopping" && t_stop.is_none() {
                t_stop = Some(num(t));
            }
            if let Some(t0) = t_in {
                log.rows.push((num(t) - t0, num(pf), num(w0), num(tau)));
            }
        }
        log.to_offboard = t_in;
        log.handover = t_stop.map(|s| t_last - s);
        Ok(log)
    }

    /// The row at `t` s after the first OFFBOARD row (the last one before it).
    fn at(&self, t: f64) -> Option<(f64, f64, f64)> {
        let k = self.rows.partition_point(|r| r.0 <= t);
        k.checked_sub(1).map(|k| (self.rows[k].1, self.rows[k].2, self.rows[k].3))
    }
}

/// The run's result from the recorded truth: the error from `reference` over the window after
/// `settle`, a loss as the in-process run counts it, the trace.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    model: &Model,
    cfg: &RunConfig,
    samples: &[bridge::Sample],
    pitot: &[crate::pitot::PitotSample],
    start: f64,
    reference: [f64; 3],
    fly: &FlyLog,
    left_offboard: Option<(f64, &'static str)>,
) -> RunResult {
    let mut errors = ErrorSums::default();
    let mut trace = Vec::new();
    let mut lost = None;
    let measured_to = model.simulator.probe.measured_to_deg;
    let mut probe = crate::pitot::ProbeExposure::default();
    for p in pitot.iter().filter(|p| p.t >= start + cfg.settle) {
        probe.add(p, measured_to);
    }
    let mut k_pitot = 0;
    for s in samples {
        let t = s.t - start;
        let rel = relative(&s.state, reference);
        while k_pitot + 1 < pitot.len() && pitot[k_pitot + 1].t <= s.t {
            k_pitot += 1;
        }
        if t >= cfg.settle {
            errors.add(&rel.position, None);
        }
        let euler = s.state.euler();
        let (filtered, w0, tau) = fly.at(t).unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        if cfg.trace {
            trace.push(TraceRow {
                t,
                position: rel.position,
                euler,
                thrust: s.outputs.iter().map(|&u| f64::from(u)).sum::<f64>() / 4.0,
                wind_vehicle: headwind(s.wind, euler[2]),
                wind_probe: pitot.get(k_pitot).map_or(f64::NAN, |p| p.true_headwind),
                wind_filtered: filtered,
                preview0: w0,
                tau,
            });
        }
        if let Some(l) = loss(&rel, t) {
            lost = Some(l);
            break;
        }
    }
    if lost.is_none()
        && let Some((t, _)) = left_offboard
    {
        lost = Some(crate::closed_loop::Loss { t: t - start, reason: "PX4 left OFFBOARD" });
    }
    let (rmse, std, mean, _) = errors.stats();
    RunResult {
        controller: cfg.controller,
        lost,
        rmse,
        std,
        mean,
        rmse_estimate: [f64::NAN; 3],
        samples: errors.samples(),
        fallbacks: 0,
        degraded_previews: 0,
        faults: crate::faults::FaultReport::default(),
        probe,
        trace,
    }
}
