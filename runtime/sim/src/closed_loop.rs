//! One closed-loop run: the plant under PX4's rate loop, the simulated pitot feeding the real wind
//! pipeline, the state estimate, and one controller, in one wind field.
//!
//! ```text
//! every physics step (1/1200 s):   commands due (after command_latency) -> rate setpoint
//!                                  SimVehicle::step (rate loop every 3rd step) -> estimator.record
//!                                  lost? |p - p_ref|_inf > LOSS_BOX or tilt > LOSS_TILT -> stop
//! every pitot period (1/100 s):    SimPitot::sample -> Pipeline::push_frame (attitude, motion: latest estimate)
//! every control period (Ts):       estimate -> preview (by controller) -> Controller::step -> queue
//!   (px4: its cascade at position_control.loop_rate instead, no offboard latency)
//! ```
//!
//! The controllers ([`ControllerKind`]) differ only in what they read; the plant, the field, the
//! sensor and estimate noise (seeded from the run's seed alone: common random numbers) and
//! every gain are the same. The plant, its probe and its estimate are the [`SimRig`] the SITL
//! vehicle flies too. The MPC's mass follows the configured boom at run time
//! ([`Model::params_for_boom`]); nothing is tuned per scenario, boom or controller.
//!
//! Faults ([`crate::faults`], [`RunConfig::faults`]) act on the pitot frame before the pipeline,
//! on the estimate the MPC reads and on its step; an MPC that hands over gives the vehicle to the
//! `px4` cascade for the rest of the run. Without faults the run is unchanged.
use crate::estimate::StateEstimate;
use crate::position_control::PoseEstimate;
use crate::rate_control::RateSetpoint;
use crate::rig::SimRig;
use crate::vehicle::BoomConfig;
use crate::wind_field::{Rotated, WindField};
use mpc_generated::generated::TS;
use mpc_generated::{N, NX, SolverBounds};
use std::collections::VecDeque;
use windmpc_model::{EstimateNoise, Model};
use windmpc_runtime::control::Controller;
use windmpc_runtime::control::disturbance::DisturbanceSettings;
use windmpc_runtime::control::supervisor::{Rti, Sample, Supervisor, SupervisorSettings, TickMode};
use windmpc_runtime::wind::{Attitude, Motion, Pipeline, PipelineConfig, PreviewStatus};

/// A run is lost when the vehicle leaves this box (m, any axis, about the reference).
pub const LOSS_BOX: f64 = 3.0;
/// ... or tilts beyond this (deg).
pub const LOSS_TILT_DEG: f64 = 60.0;

/// The controllers compared in every experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ControllerKind {
    /// PX4's position mode with default gains (the baseline).
    Px4,
    /// The MPC with a zero preview.
    Unaware,
    /// The MPC with the pipeline's eq. (9) preview (the paper's system).
    Aware,
    /// The MPC with the wind now at the vehicle (eq. 9's `w_0`) held over the horizon.
    Hold,
    /// The MPC with the true future wind at the vehicle: an upper bound, not a controller.
    Oracle,
    /// `aware` with the pipeline's motion and filter-delay compensation on.
    AwareComp,
    /// `unaware` made offset-free: the disturbance observer's estimate in the model
    /// (`windmpc_runtime::control::disturbance`, default settings).
    UnawareI,
    /// `aware` made offset-free (the default of `windmpc fly`), on the model file's model.
    AwareI,
    /// `aware` on the model file's model (its rotor drag, `[vehicle] rotor_drag`), no integral.
    AwareDrag,
}

impl ControllerKind {
    /// Every controller, in the order the tables list them.
    pub const ALL: [ControllerKind; 9] = [
        ControllerKind::Px4,
        ControllerKind::Unaware,
        ControllerKind::Aware,
        ControllerKind::Hold,
        ControllerKind::Oracle,
        ControllerKind::AwareComp,
        ControllerKind::UnawareI,
        ControllerKind::AwareI,
        ControllerKind::AwareDrag,
    ];

    /// The key in every output.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Px4 => "px4",
            ControllerKind::Unaware => "unaware",
            ControllerKind::Aware => "aware",
            ControllerKind::Hold => "hold",
            ControllerKind::Oracle => "oracle",
            ControllerKind::AwareComp => "aware+comp",
            ControllerKind::UnawareI => "unaware+i",
            ControllerKind::AwareI => "aware+i",
            ControllerKind::AwareDrag => "aware+drag",
        }
    }

    /// An MPC (every controller but `px4`, PX4's own cascade).
    pub fn is_mpc(self) -> bool {
        self != ControllerKind::Px4
    }

    /// The offset-free MPC (integral action: the disturbance observer on).
    pub fn is_integral(self) -> bool {
        matches!(self, ControllerKind::UnawareI | ControllerKind::AwareI)
    }

    /// The MPC flies the paper's eq. (2) (no rotor drag, whatever the model file gives): the
    /// paper's controllers and their bounds. The others (`unaware+i`, `aware+i`, `aware+drag`)
    /// fly the model file's model, its identified rotor drag included.
    pub fn flies_paper_model(self) -> bool {
        matches!(
            self,
            ControllerKind::Unaware
                | ControllerKind::Aware
                | ControllerKind::Hold
                | ControllerKind::Oracle
                | ControllerKind::AwareComp
        )
    }

    /// Which prediction model the MPC flew, for the reports: `eq. (2)` or `eq. (2) + rotor drag
    /// [dx, dy, dz] kg/s` (the model file's); `-` for `px4`.
    pub fn model_flown(self, model: &Model) -> String {
        let d = model.vehicle.rotor_drag;
        if !self.is_mpc() {
            "-".into()
        } else if self.flies_paper_model() || d == [0.0; 3] {
            "eq. (2)".into()
        } else {
            format!("eq. (2) + rotor drag [{:.3}, {:.3}, {:.3}] kg/s", d[0], d[1], d[2])
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ControllerKind::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| {
            let names: Vec<&str> = ControllerKind::ALL.iter().map(|c| c.name()).collect();
            format!("unknown controller `{s}` (known: {})", names.join(", "))
        })
    }
}

/// Where the run is flown: which state estimate and which pipeline profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Site {
    /// The paper's simulation study (Gazebo + PX4 SITL): a clean, motion-capture-like
    /// estimate and the model file's pipeline as written (`T_MA` = 60 s).
    Simulation,
    /// The indoor fan experiments: motion capture, the `indoor` pipeline profile (`T_MA` = 0.1 s).
    Indoor,
    /// The outdoor flight: a GPS-like estimate, the pipeline as written.
    Outdoor,
}

impl Site {
    /// The state estimate's noise at the site: the model file's `[simulator.estimate_indoor]`
    /// (simulation and indoors) or `[simulator.estimate_outdoor]`.
    pub fn estimate_noise(self, model: &Model) -> EstimateNoise {
        match self {
            Site::Simulation | Site::Indoor => model.simulator.estimate_indoor.clone(),
            Site::Outdoor => model.simulator.estimate_outdoor.clone(),
        }
    }

    /// The pipeline profile of the site (`[pitot_profiles.indoor]` indoors).
    pub fn pitot_profile(self) -> Option<&'static str> {
        match self {
            Site::Indoor => Some("indoor"),
            Site::Simulation | Site::Outdoor => None,
        }
    }
}

/// What one run does.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// The controller flown.
    pub controller: ControllerKind,
    /// The probe's boom (length, mount).
    pub boom: BoomConfig,
    /// s simulated before the evaluation window (start-up, pipeline warm-up).
    pub settle: f64,
    /// s of the evaluation window.
    pub duration: f64,
    /// Seeds the sensor and estimate noise (the same for every controller of a run).
    pub seed: u64,
    /// Where it is flown: the estimate and the pipeline profile.
    pub site: Site,
    /// Pitot profile override (`None`: the site's).
    pub pitot_profile: Option<String>,
    /// rad/s, a tighter bound on the MPC's roll and pitch rates (`rates` scenario).
    pub body_rate_limit: Option<f64>,
    /// Keep a trace row per control period.
    pub trace: bool,
    /// The plant's effects beyond eq. (2) (all on by default).
    pub physics: crate::plant::Physics,
    /// deg, the mean wind comes from this far off the boom (the field turned about the
    /// vertical, positive toward east; 0: head-on, as the paper flew).
    pub wind_dir_deg: f64,
    /// The MPCs turn their yaw reference into the wind (`windmpc_runtime::control::heading`).
    pub heading: bool,
    /// The wind pipeline's first stage (`None`: the model file's `pitot.estimator`).
    pub estimator: Option<windmpc_model::WindEstimator>,
    /// Faults injected into the run ([`crate::faults`]; none by default).
    pub faults: Vec<crate::faults::Fault>,
    /// The plant's motors this many times slower (every motor time constant; 1: the model
    /// file's): the platform's agility (`rates`).
    pub motor_time_scale: f64,
}

impl RunConfig {
    /// A run of `controller` with `boom` for `duration` s after 5 s of settling, seeded by
    /// `seed`, at `site`; everything else as the paper flew (full physics, head-on wind, no
    /// heading control, no faults, no trace).
    pub fn new(controller: ControllerKind, boom: BoomConfig, duration: f64, seed: u64, site: Site) -> RunConfig {
        RunConfig {
            controller,
            boom,
            settle: 5.0,
            duration,
            seed,
            site,
            pitot_profile: None,
            body_rate_limit: None,
            trace: false,
            physics: crate::plant::Physics::full(),
            wind_dir_deg: 0.0,
            heading: false,
            estimator: None,
            faults: Vec::new(),
            motor_time_scale: 1.0,
        }
    }
}

/// Why a run was lost, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loss {
    /// s.
    pub t: f64,
    /// What lost it (`left the 3 m box`, `tilted beyond 60 deg`), as the reports print it.
    pub reason: &'static str,
}

/// One row per control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// s since the run's start.
    pub t: f64,
    /// m, true position error.
    pub position: [f64; 3],
    /// rad, true ZYX Euler angles.
    pub euler: [f64; 3],
    /// Normalized collective thrust commanded.
    pub thrust: f64,
    /// m/s, the true headwind at the vehicle.
    pub wind_vehicle: f64,
    /// m/s, the true headwind at the probe tip at the last pitot sample.
    pub wind_probe: f64,
    /// m/s, the pipeline's filtered value at the last sample.
    pub wind_filtered: f64,
    /// m/s, stage 0 of the preview the controller used.
    pub preview0: f64,
    /// s, the pipeline's delay estimate.
    pub tau: f64,
}

impl TraceRow {
    /// The CSV header of [`TraceRow::csv`]'s rows (the traces' columns).
    pub const HEADER: &'static str = "t,x,y,z,phi,theta,psi,thrust,wind_vehicle,wind_probe,wind_filtered,preview0,tau";

    /// The row as CSV, six decimals, in [`TraceRow::HEADER`]'s order.
    pub fn csv(&self) -> String {
        let v = [
            self.t,
            self.position[0],
            self.position[1],
            self.position[2],
            self.euler[0],
            self.euler[1],
            self.euler[2],
            self.thrust,
            self.wind_vehicle,
            self.wind_probe,
            self.wind_filtered,
            self.preview0,
            self.tau,
        ];
        v.iter().map(|x| format!("{x:.6}")).collect::<Vec<_>>().join(",")
    }
}

/// What one run measured (over the evaluation window).
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// The controller flown.
    pub controller: ControllerKind,
    /// Why and when the run was lost (`None`: it was not).
    pub lost: Option<Loss>,
    /// m, per axis.
    pub rmse: [f64; 3],
    /// m, standard deviation of the error per axis.
    pub std: [f64; 3],
    /// m, mean error per axis.
    pub mean: [f64; 3],
    /// m, RMSE of the estimated position's error (what the vehicle itself could measure).
    pub rmse_estimate: [f64; 3],
    /// Control periods evaluated.
    pub samples: usize,
    /// MPC steps that fell back to hover.
    pub fallbacks: usize,
    /// Control periods whose pipeline preview was degraded (zero preview flown).
    pub degraded_previews: usize,
    /// What the run's faults made happen (all zero without faults).
    pub faults: crate::faults::FaultReport,
    /// The readings the probe took beyond its `Cp` table's measured range (evaluation window).
    pub probe: crate::pitot::ProbeExposure,
    /// One row per control period when [`RunConfig::trace`] asked for it, else empty.
    pub trace: Vec<TraceRow>,
}

/// The true headwind (m/s, positive into a probe facing `psi`) of an air velocity.
pub fn headwind(air: [f64; 3], psi: f64) -> f64 {
    -(air[0] * psi.cos() + air[1] * psi.sin())
}

/// The wind pipeline of a run: the site's profile (or the run's override), the run's boom, the
/// compensations on for `aware+comp`.
fn pipeline_config(model: &Model, cfg: &RunConfig, tip_position_body: [f64; 3]) -> anyhow::Result<PipelineConfig> {
    let profile = cfg.pitot_profile.as_deref().or(cfg.site.pitot_profile());
    let mut pcfg = PipelineConfig::from_model(model);
    pcfg.pitot = model
        .pitot_profile(profile)
        .map_err(|i| anyhow::anyhow!("{}: {} = {}: {}", "model", i.field, i.value, i.reason))?;
    pcfg.boom_length = cfg.boom.length;
    if let Some(e) = cfg.estimator {
        pcfg.pitot.estimator = e;
    }
    pcfg.tip_position_body = tip_position_body;
    if cfg.controller == ControllerKind::AwareComp {
        pcfg.pitot.motion_compensation = true;
        pcfg.pitot.delay_compensation = true;
    }
    Ok(pcfg)
}

/// The MPC of a run: the boom's mass, the controller's model (the paper's eq. (2) or the model
/// file's, [`ControllerKind::flies_paper_model`]), the run's rate limit.
fn mpc(model: &Model, cfg: &RunConfig) -> anyhow::Result<Controller> {
    let mut params = model.params_for_boom(cfg.boom.length);
    if cfg.controller.flies_paper_model() {
        params = params.without_rotor_drag();
    }
    let mut mpc = Controller::new(params, [0.0; NX]);
    if cfg.controller.is_integral() {
        mpc.set_integral(Some(DisturbanceSettings::DEFAULT));
    }
    if let Some(limit) = cfg.body_rate_limit {
        let mut b = SolverBounds::from_model(&params);
        for i in 1..3 {
            b.u_lower[i] = b.u_lower[i].max(-limit);
            b.u_upper[i] = b.u_upper[i].min(limit);
        }
        mpc.solver_mut().set_bounds(b).map_err(|s| anyhow::anyhow!("body rate limit {limit}: {}", s.as_str()))?;
    }
    Ok(mpc)
}

/// The preview controller `c` flies at `t` from the estimate `est` (eq. 9 from the pipeline, a
/// zero one, the wind now held, or the true future wind), and the pipeline's status where the
/// pipeline gave it.
fn preview_for(
    c: ControllerKind,
    pipeline: &mut Pipeline,
    field: &dyn WindField,
    est: &StateEstimate,
    t: f64,
    preview: &mut [f64; N + 1],
) -> Option<PreviewStatus> {
    match c {
        ControllerKind::Unaware | ControllerKind::UnawareI | ControllerKind::Px4 => {
            *preview = [0.0; N + 1];
            None
        }
        ControllerKind::Aware | ControllerKind::AwareComp | ControllerKind::AwareI | ControllerKind::AwareDrag => {
            Some(pipeline.preview(t, TS, preview))
        }
        ControllerKind::Hold => {
            let s = pipeline.preview(t, TS, preview);
            *preview = [preview[0]; N + 1];
            Some(s)
        }
        ControllerKind::Oracle => {
            for (j, w) in preview.iter_mut().enumerate() {
                *w = headwind(field.velocity(est.position, t + j as f64 * TS), est.euler[2]);
            }
            None
        }
    }
}

/// Running sums of the true (and estimated) position error over the evaluation window.
#[derive(Default)]
pub(crate) struct ErrorSums {
    sum: [f64; 3],
    sq: [f64; 3],
    sq_est: [f64; 3],
    samples: usize,
}

impl ErrorSums {
    /// Per axis over the samples so far: (RMSE, standard deviation, mean, RMSE of the estimate).
    pub(crate) fn stats(&self) -> ([f64; 3], [f64; 3], [f64; 3], [f64; 3]) {
        let n = self.samples.max(1) as f64;
        let mean = self.sum.map(|s| s / n);
        (
            self.sq.map(|s| (s / n).sqrt()),
            std::array::from_fn(|i| (self.sq[i] / n - mean[i] * mean[i]).max(0.0).sqrt()),
            mean,
            self.sq_est.map(|s| (s / n).sqrt()),
        )
    }

    pub(crate) fn samples(&self) -> usize {
        self.samples
    }

    pub(crate) fn add(&mut self, position: &[f64; 3], estimate: Option<&StateEstimate>) {
        for i in 0..3 {
            self.sum[i] += position[i];
            self.sq[i] += position[i] * position[i];
            if let Some(est) = estimate {
                self.sq_est[i] += est.position[i] * est.position[i];
            }
        }
        self.samples += 1;
    }
}

/// Why the vehicle at `s` is lost, if it is.
pub(crate) fn loss(s: &crate::plant::RigidBodyState, t: f64) -> Option<Loss> {
    if s.position.iter().any(|p| p.abs() > LOSS_BOX || !p.is_finite()) {
        return Some(Loss { t, reason: "left the 3 m box" });
    }
    if s.tilt() > LOSS_TILT_DEG.to_radians() || !s.tilt().is_finite() {
        return Some(Loss { t, reason: "tilted beyond 60 deg" });
    }
    None
}

/// Runs one closed loop. Errors only for a configuration the pipeline refuses.
pub fn run(model: &Model, field: &dyn WindField, cfg: &RunConfig) -> anyhow::Result<RunResult> {
    let slowed;
    let model = if cfg.motor_time_scale == 1.0 {
        model
    } else {
        anyhow::ensure!(
            cfg.motor_time_scale.is_finite() && cfg.motor_time_scale > 0.0,
            "motor_time_scale = {}: must be a finite factor > 0",
            cfg.motor_time_scale
        );
        slowed = slowed_motors(model, cfg.motor_time_scale);
        &slowed
    };
    let rotated = Rotated { inner: field, angle: cfg.wind_dir_deg.to_radians() };
    let field: &dyn WindField = if cfg.wind_dir_deg != 0.0 { &rotated } else { field };
    // `fly`'s per-tick rules at their defaults, in control from the start, the reference at the
    // origin; the heading turned into the wind with `cfg.heading`.
    let mut supervisor =
        Supervisor::new(SupervisorSettings { heading_into_wind: cfg.heading, ..SupervisorSettings::DEFAULT });
    let mut rig = SimRig::with_physics(model, &cfg.boom, cfg.site, cfg.seed, None, cfg.physics);
    let dt = rig.dt();
    let latency_steps = (model.simulator.command_latency / dt).round() as u64;
    let settle_steps = (cfg.settle / dt).round() as u64;
    let total_steps = settle_steps + (cfg.duration / dt).round() as u64;
    let tip = rig.vehicle().plant().mass_properties().probe_position;
    let mut pipeline = Pipeline::new(pipeline_config(model, cfg, tip)?)?;
    let mut mpc = mpc(model, cfg)?;
    let mut px4 = rig.position_control(model);
    let mut faults = crate::faults::FaultSchedule::new(&cfg.faults, model.pitot.full_scale);
    let mut hold_point = None;

    let mut pending: VecDeque<(u64, RateSetpoint)> = VecDeque::new();
    // The offboard link's jitter (Physics::jitter): each command's latency `command_latency +
    // sigma N` (N clipped to +-3, never before the previous command: the link keeps order).
    let link_jitter = if cfg.physics.jitter { model.simulator.sensing.link_jitter } else { 0.0 };
    let mut link_rng = {
        use rand::SeedableRng;
        rand::rngs::StdRng::seed_from_u64(cfg.seed.wrapping_mul(13) ^ 0x11_4c)
    };
    let mut last_due = 0u64;
    let mut last_est: Option<StateEstimate> = None;
    let mut preview = [0.0; N + 1];
    let mut last_sample = None;
    let mut errors = ErrorSums::default();
    let mut degraded = 0usize;
    let mut probe = crate::pitot::ProbeExposure::default();
    let measured_to = model.simulator.probe.measured_to_deg.to_radians();
    let mut trace = Vec::new();
    let mut lost = None;

    for k in 0..total_steps {
        let t = rig.time();
        if rig.pitot_due() {
            if let Some(e) = &last_est {
                pipeline.set_attitude(Attitude { phi: e.euler[0], theta: e.euler[1], psi: e.euler[2] });
                pipeline.set_motion(Motion { velocity_ned: e.velocity, body_rates: e.body_rates });
            }
            let s = rig.sample_pitot(field);
            if k >= settle_steps {
                probe.add(&s, measured_to);
            }
            faults.push_pitot(&mut pipeline, t, &s.frame);
            last_sample = Some(s);
        }
        let control_tick = rig.control_due();
        if cfg.controller.is_mpc() && control_tick && !faults.handed_over() {
            let read = faults.read_state(t, rig.estimate());
            let est = read.estimate;
            last_est = Some(est);
            if preview_for(cfg.controller, &mut pipeline, field, &est, t, &mut preview).is_some_and(|s| !s.is_good()) {
                degraded += 1;
            }
            // No clock here: an overrun is a step with no time left (cut), and a deadline miss.
            let overrun = faults.overrun(t);
            let sample = (!read.stale).then(|| Sample {
                t: est.t,
                x: est.mpc_state(),
                reset_counter: Some(read.resets as u8),
                rates: est.body_rates,
            });
            let mode = TickMode::IN_CONTROL;
            let (x, state) = supervisor.state(&mut mpc, sample.as_ref(), mode, Rti::Whole(&preview));
            let x = x.unwrap_or([f64::NAN; NX]);
            let left = if overrun { 0.0 } else { f64::INFINITY };
            let step = supervisor.solve(&mut mpc, &x, sample.is_some(), left, mode, Rti::Whole(&preview));
            supervisor.record_deadline(overrun);
            let out = step.out;
            faults.record(t, &state, supervisor.hand_over(!out.hand_over, None).is_some());
            let thrust = rig.vehicle().thrust_command(out.u[0]);
            let n = if link_jitter > 0.0 {
                use rand_distr::Distribution;
                rand_distr::StandardNormal.sample(&mut link_rng)
            } else {
                0.0
            };
            let due = command_due(k, latency_steps, link_jitter, n, dt, last_due);
            last_due = due;
            pending.push_back((due, RateSetpoint { body_rates: [out.u[1], out.u[2], out.u[3]], thrust }));
        }
        if (cfg.controller == ControllerKind::Px4 || faults.handed_over()) && rig.position_due() {
            let est = rig.estimate();
            last_est = Some(est);
            let pose = PoseEstimate { position: est.position, velocity: est.velocity, attitude: est.attitude };
            // After a hand-over PX4 holds where its own estimate was at the switch, and the
            // offboard setpoints still in flight are dropped.
            if faults.handed_over() {
                pending.clear();
            }
            let sp =
                if cfg.controller == ControllerKind::Px4 { [0.0; 3] } else { *hold_point.get_or_insert(est.position) };
            let sp = px4.update(&pose, &sp, rig.position_period());
            rig.vehicle_mut().set_rate_setpoint(sp);
        }
        while pending.front().is_some_and(|(due, _)| *due <= k) {
            if let Some((_, sp)) = pending.pop_front() {
                rig.vehicle_mut().set_rate_setpoint(sp);
            }
        }
        if control_tick {
            let s = rig.state();
            if k >= settle_steps {
                errors.add(&s.position, last_est.as_ref());
            }
            if cfg.trace {
                let est = pipeline.last_estimate();
                trace.push(TraceRow {
                    t,
                    position: s.position,
                    euler: s.euler(),
                    thrust: rig.vehicle().setpoint().thrust,
                    wind_vehicle: headwind(field.velocity(s.position, t), s.euler()[2]),
                    wind_probe: last_sample.map_or(f64::NAN, |p| p.true_headwind),
                    wind_filtered: est.map_or(f64::NAN, |e| e.v_filtered),
                    preview0: if cfg.controller.is_mpc() { preview[0] } else { f64::NAN },
                    tau: pipeline.tau(),
                });
            }
        }
        rig.step(field, None);
        lost = loss(rig.state(), t + dt);
        if lost.is_some() {
            break;
        }
    }
    let (rmse, std, mean, rmse_estimate) = errors.stats();
    Ok(RunResult {
        controller: cfg.controller,
        lost,
        rmse,
        std,
        mean,
        rmse_estimate,
        samples: errors.samples,
        fallbacks: mpc.failures(),
        degraded_previews: degraded,
        faults: faults.report(),
        probe,
        trace,
    })
}

/// `model` with every motor time constant (the first-order lag, spin-up and spin-down)
/// multiplied by `scale`.
pub fn slowed_motors(model: &Model, scale: f64) -> Model {
    let mut m = model.clone();
    m.simulator.motor_time_constant *= scale;
    m.simulator.aero.time_constant_up *= scale;
    m.simulator.aero.time_constant_down *= scale;
    m
}

/// The physics step at which a command sent at step `k` reaches the rate loop: `latency_steps`
/// later plus the offboard link's jitter `link_jitter * n` s (`n` a standard normal draw,
/// clipped to +-3) in whole steps of `dt`, never before it was sent and never before the
/// previous command's `last_due` (the link keeps order).
pub fn command_due(k: u64, latency_steps: u64, link_jitter: f64, n: f64, dt: f64, last_due: u64) -> u64 {
    let mut due = k + latency_steps;
    if link_jitter > 0.0 {
        let extra = (link_jitter * n.clamp(-3.0, 3.0) / dt).round() as i64;
        due = (due as i64 + extra).max(k as i64) as u64;
    }
    due.max(last_due)
}
