//! The whole chain for one pitot sample, and the preview of eq. (9) for one control step.
//!
//! ```text
//! push_frame / push_dp (t, dp)
//!   reject: NaN/inf, time not increasing, |dp| > full scale, stuck, attitude NaN, Cp out of table
//!   -> V_p = sign(dp) sqrt(2|dp|/rho) -> v_raw = V_p / sqrt(Cp(alpha)) [- tip velocity along boom]
//!   -> EMA -> rolling max (T_RM) -> sigmoid (V_th, width) = v_filtered
//!   -> buffer B at t [- EMA group delay]      -> moving average (T_MA) -> tau = D / max(MA, V_th)
//! preview(t_k, Ts, out[0..=N])
//!   -> out[j] = interp(B, t_k + j Ts - tau) for j Ts < tau (and always for j = 0), else out[j-1]
//!   -> Good, or Degraded(reason) with out all zeros (the wind-unaware fallback)
//! ```
//!
//! Nothing on the step path allocates: all storage is sized in [`Pipeline::new`].
//! Nothing panics on any input; every bad input has a defined answer, see [`RejectReason`] and
//! [`DegradedReason`] and the module doc of [`crate::wind`].

use super::airspeed::{Attitude, Motion, airspeed_from_dp, boom_wind_angle, tip_velocity_along_boom};
use super::buffer::{Lookup, PreviewBuffer};
use super::cp::CpTable;
use super::delay::DelayEstimator;
use super::dlvr::{Dlvr, DlvrError};
use super::ema::Ema;
use super::kalman::KalmanWind;
use super::rolling_max::RollingMax;
use super::sigmoid::SigmoidWeight;
use super::source::PressureSource;
use windmpc_model::{Model, Pitot, WindEstimator};

/// A raw reading bit-identical for `pitot.stuck_window` and at least this many consecutive
/// samples means the sensor is stuck.
pub const STUCK_MIN_SAMPLES: u32 = 20;
/// This many consecutive samples with non-increasing time mean the sender's clock restarted:
/// the pipeline resets and accepts the new time base.
pub const CLOCK_RESET_SAMPLES: u32 = 50;
/// At most this many readings are taken from a source per [`Pipeline::drain`] call.
pub const DRAIN_LIMIT: usize = 1024;

/// The pipeline's parameters: the model file's `[pitot]` table, `boom.length`,
/// `environment.air_density`, and the few settings that are not in the model file yet.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineConfig {
    /// The model file's `[pitot]` table.
    pub pitot: Pitot,
    /// m, D.
    pub boom_length: f64,
    /// kg/m^3.
    pub air_density: f64,
    /// m, body FRD position of the probe relative to the centre of mass (default `[D, 0, 0]`).
    pub tip_position_body: [f64; 3],
    /// rad, heading the wind comes from; `None` (the paper): the boom is aligned with the wind.
    pub wind_from_heading: Option<f64>,
}

impl PipelineConfig {
    /// The parameters of a validated model file, the rest at their documented defaults.
    pub fn from_model(model: &Model) -> PipelineConfig {
        PipelineConfig {
            pitot: model.pitot.clone(),
            boom_length: model.boom.length,
            air_density: model.environment.air_density,
            tip_position_body: [model.boom.length, 0.0, 0.0],
            wind_from_heading: None,
        }
    }
}

/// A configuration the pipeline refused: which field and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("wind pipeline: `{field}` = {value}: {reason}")]
pub struct ConfigError {
    /// The field's name.
    pub field: String,
    /// The value as given.
    pub value: String,
    /// Why it was refused.
    pub reason: String,
}

/// Why a sample was not used. The filters do not see it and hold their state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// Time or pressure NaN or infinite.
    NonFinite,
    /// Time equal to or before the previous sample's.
    TimeNotIncreasing,
    /// `|dp|` beyond the sensor's calibrated range.
    OutOfRange,
    /// DLVR status `10`: no new conversion.
    SensorStale,
    /// DLVR status `11`.
    SensorFault,
    /// DLVR status `01` (reserved).
    SensorReserved,
    /// Frame shorter than two bytes.
    ShortFrame,
    /// The reading has not changed for `pitot.stuck_window`.
    Stuck,
    /// Attitude (or, with motion compensation, velocity or rates) NaN or infinite, or the
    /// motion beyond any vehicle's ([`Motion::is_plausible`]).
    VehicleStateNonFinite,
    /// The boom-to-wind angle lies outside the `Cp` table.
    CpOutOfRange,
    /// The source could not be read (I/O error).
    SourceError,
}

impl RejectReason {
    /// Number of reasons (for counters).
    pub const COUNT: usize = 11;
    /// Every reason, in declaration order (the index of the counters).
    pub const ALL: [RejectReason; RejectReason::COUNT] = [
        RejectReason::NonFinite,
        RejectReason::TimeNotIncreasing,
        RejectReason::OutOfRange,
        RejectReason::SensorStale,
        RejectReason::SensorFault,
        RejectReason::SensorReserved,
        RejectReason::ShortFrame,
        RejectReason::Stuck,
        RejectReason::VehicleStateNonFinite,
        RejectReason::CpOutOfRange,
        RejectReason::SourceError,
    ];

    /// Position in [`RejectReason::ALL`] (the declaration order).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short name for summaries.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::NonFinite => "non-finite",
            RejectReason::TimeNotIncreasing => "time-not-increasing",
            RejectReason::OutOfRange => "out-of-range",
            RejectReason::SensorStale => "stale",
            RejectReason::SensorFault => "fault",
            RejectReason::SensorReserved => "reserved-status",
            RejectReason::ShortFrame => "short-frame",
            RejectReason::Stuck => "stuck",
            RejectReason::VehicleStateNonFinite => "vehicle-state-non-finite",
            RejectReason::CpOutOfRange => "cp-out-of-range",
            RejectReason::SourceError => "source-error",
        }
    }
}

impl From<DlvrError> for RejectReason {
    fn from(e: DlvrError) -> RejectReason {
        match e {
            DlvrError::ShortFrame => RejectReason::ShortFrame,
            DlvrError::Stale => RejectReason::SensorStale,
            DlvrError::Fault => RejectReason::SensorFault,
            DlvrError::Reserved => RejectReason::SensorReserved,
            DlvrError::OutOfRange => RejectReason::OutOfRange,
        }
    }
}

/// Why the preview is degraded (and zero).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DegradedReason {
    /// No usable sample since start-up (or since the last reset).
    NoData,
    /// The buffer does not reach back to `t_k - tau` yet (start-up, or after a reset or a gap).
    Warmup,
    /// The newest used sample is older than `max_gap` at `t_k` and no sample was rejected since.
    Stale,
    /// As `Stale`, but samples keep arriving and are rejected (the last one for this reason).
    Rejecting(RejectReason),
    /// The preview window spans a hole in the data longer than `max_gap`.
    Gap,
    /// The sensor is stuck at one value.
    Stuck,
    /// `t_k` or `Ts` NaN/infinite/non-positive, or an empty output slice.
    InvalidRequest,
}

/// The state of a preview.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PreviewStatus {
    /// The preview holds the measured wind.
    Good,
    /// The preview is all zeros (the wind-unaware fallback).
    Degraded(DegradedReason),
}

impl PreviewStatus {
    /// Whether the preview is the pipeline's (not degraded).
    pub fn is_good(&self) -> bool {
        matches!(self, PreviewStatus::Good)
    }
}

/// The pipeline's output for one used sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// s, the sample's time.
    pub t: f64,
    /// m/s, the corrected, unfiltered along-boom wind (the filters' input).
    pub v_raw: f64,
    /// m/s, after EMA, rolling max and sigmoid (what enters B).
    pub v_filtered: f64,
    /// m/s, `max(MA, V_th)`.
    pub v_safe: f64,
    /// s, `D / V_safe`.
    pub tau: f64,
}

/// Counters since creation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PipelineStats {
    /// Samples used.
    pub accepted: u64,
    /// Samples rejected, by reason ([`RejectReason::ALL`]'s order).
    pub rejected: [u64; RejectReason::COUNT],
    /// Full resets (gap longer than the buffer, recovery from stuck, clock restart).
    pub resets: u64,
}

impl PipelineStats {
    /// Samples rejected for any reason.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }
    /// Samples rejected for `r`.
    pub fn rejected_for(&self, r: RejectReason) -> u64 {
        self.rejected[r.index()]
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum StuckEvent {
    Normal,
    Stuck,
    Recovered,
}

/// Detects a reading that stays bit-identical for `window` seconds and `STUCK_MIN_SAMPLES`.
#[derive(Debug, Clone, PartialEq)]
struct StuckDetector {
    value_bits: u64,
    since: f64,
    count: u32,
    stuck: bool,
}

impl StuckDetector {
    fn new() -> StuckDetector {
        StuckDetector { value_bits: 0, since: 0.0, count: 0, stuck: false }
    }

    fn observe(&mut self, t: f64, value: f64, window: f64) -> StuckEvent {
        if self.count > 0 && value.to_bits() == self.value_bits {
            self.count = self.count.saturating_add(1);
            if !self.stuck && self.count >= STUCK_MIN_SAMPLES && t - self.since >= window {
                self.stuck = true;
            }
            if self.stuck { StuckEvent::Stuck } else { StuckEvent::Normal }
        } else {
            let was = self.stuck;
            *self = StuckDetector { value_bits: value.to_bits(), since: t, count: 1, stuck: false };
            if was { StuckEvent::Recovered } else { StuckEvent::Normal }
        }
    }
}

/// The wind pipeline: see the module doc.
#[derive(Debug, Clone)]
pub struct Pipeline {
    cfg: PipelineConfig,
    dlvr: Dlvr,
    cp: CpTable,
    first: FirstStage,
    rolling_max: RollingMax,
    sigmoid: SigmoidWeight,
    delay: DelayEstimator,
    buffer: PreviewBuffer,
    attitude: Attitude,
    motion: Motion,
    /// Time of the last sample that passed the time-order check.
    last_seen_t: Option<f64>,
    /// Time of the last used sample (raw, not shifted).
    last_used_t: Option<f64>,
    backward_run: u32,
    stuck: StuckDetector,
    last_rejection: Option<RejectReason>,
    last_estimate: Option<Estimate>,
    stats: PipelineStats,
}

impl Pipeline {
    /// Validates `cfg` and allocates all storage (the only allocation of the pipeline).
    pub fn new(cfg: PipelineConfig) -> Result<Pipeline, ConfigError> {
        let bad = |field: &str, value: f64, reason: &str| ConfigError {
            field: field.to_string(),
            value: format!("{value}"),
            reason: reason.to_string(),
        };
        let positive = |field, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(bad(field, v, "must be finite and > 0")) }
        };
        let non_negative = |field, v: f64| {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(bad(field, v, "must be finite and >= 0")) }
        };
        cfg.pitot.check().map_err(|issue| ConfigError {
            field: issue.field,
            value: issue.value,
            reason: issue.reason,
        })?;
        non_negative("boom_length", cfg.boom_length)?;
        positive("air_density", cfg.air_density)?;
        if !cfg.tip_position_body.iter().all(|v| v.is_finite()) {
            return Err(ConfigError {
                field: "tip_position_body".into(),
                value: format!("{:?}", cfg.tip_position_body),
                reason: "must be finite".into(),
            });
        }
        if let Some(h) = cfg.wind_from_heading
            && !h.is_finite()
        {
            return Err(bad("wind_from_heading", h, "must be finite"));
        }
        let cp = CpTable::new(&cfg.pitot.cp_alpha_deg, &cfg.pitot.cp_value).map_err(|e| ConfigError {
            field: "cp_alpha_deg/cp_value".into(),
            value: format!("{:?} / {:?}", cfg.pitot.cp_alpha_deg, cfg.pitot.cp_value),
            reason: e.0.into(),
        })?;
        Ok(Pipeline {
            dlvr: Dlvr::new(cfg.pitot.full_scale),
            cp,
            first: FirstStage::new(&cfg),
            rolling_max: RollingMax::new(cfg.pitot.rolling_max_window, cfg.pitot.sample_rate),
            sigmoid: SigmoidWeight::new(cfg.pitot.v_threshold, cfg.pitot.sigmoid_width),
            delay: DelayEstimator::new(
                cfg.boom_length,
                cfg.pitot.v_threshold,
                cfg.pitot.moving_average_window,
                cfg.pitot.sample_rate,
            ),
            buffer: PreviewBuffer::for_duration(cfg.pitot.buffer_duration, cfg.pitot.sample_rate),
            attitude: Attitude::default(),
            motion: Motion::default(),
            last_seen_t: None,
            last_used_t: None,
            backward_run: 0,
            stuck: StuckDetector::new(),
            last_rejection: None,
            last_estimate: None,
            stats: PipelineStats::default(),
            cfg,
        })
    }

    /// A pipeline with the model file's parameters.
    pub fn from_model(model: &Model) -> Result<Pipeline, ConfigError> {
        Pipeline::new(PipelineConfig::from_model(model))
    }

    /// The configuration it runs.
    pub fn config(&self) -> &PipelineConfig {
        &self.cfg
    }

    /// The sensor's transfer function.
    pub fn dlvr(&self) -> &Dlvr {
        &self.dlvr
    }

    /// Its counters.
    pub fn stats(&self) -> &PipelineStats {
        &self.stats
    }

    /// The buffer B (read-only).
    pub fn buffer(&self) -> &PreviewBuffer {
        &self.buffer
    }

    /// The output for the last used sample.
    pub fn last_estimate(&self) -> Option<Estimate> {
        self.last_estimate
    }

    /// `tau = D / V_safe` now (s).
    pub fn tau(&self) -> f64 {
        self.delay.tau()
    }

    /// `V_safe = max(MA, V_th)` now (m/s).
    pub fn v_safe(&self) -> f64 {
        self.delay.v_safe()
    }

    /// The shift applied to the buffer's timestamps (s): the EMA's group delay with delay
    /// compensation, zero without (the paper).
    pub fn timestamp_shift(&self) -> f64 {
        if self.cfg.pitot.delay_compensation { self.first.group_delay() } else { 0.0 }
    }

    /// Whether the stuck detector currently holds the sensor for stuck.
    pub fn is_stuck(&self) -> bool {
        self.stuck.stuck
    }

    /// The latest attitude estimate; used for the samples pushed after it. Defaults to level.
    pub fn set_attitude(&mut self, attitude: Attitude) {
        self.attitude = attitude;
    }

    /// The latest velocity and body rates (for the motion compensation). Defaults to rest.
    pub fn set_motion(&mut self, motion: Motion) {
        self.motion = motion;
    }

    /// Forgets all data (filters, moving average, buffer); keeps the statistics.
    pub fn reset(&mut self) {
        self.first.reset();
        self.rolling_max.reset();
        self.delay.reset();
        self.buffer.clear();
        self.last_used_t = None;
        self.last_estimate = None;
        self.stats.resets += 1;
    }

    /// Counts a sample rejected before it reached the pipeline (by a source).
    pub fn note_rejected(&mut self, reason: RejectReason) {
        self.stats.rejected[reason.index()] += 1;
        self.last_rejection = Some(reason);
    }

    fn reject(&mut self, reason: RejectReason) -> Result<Estimate, RejectReason> {
        self.note_rejected(reason);
        Err(reason)
    }

    /// Decodes a DLVR frame read at time `t` and pushes it.
    pub fn push_frame(&mut self, t: f64, frame: &[u8]) -> Result<Estimate, RejectReason> {
        match self.dlvr.decode(frame) {
            Ok(r) => self.push_dp(t, r.dp_pa),
            Err(e) => self.reject(e.into()),
        }
    }

    /// Pushes a MAVLink `SCALED_PRESSURE.press_diff` (hPa) received at time `t`.
    pub fn push_press_diff_hpa(&mut self, t: f64, press_diff_hpa: f64) -> Result<Estimate, RejectReason> {
        self.push_dp(t, press_diff_hpa * 100.0)
    }

    /// Takes every reading a source has now (at most [`DRAIN_LIMIT`]); returns how many.
    pub fn drain<S: PressureSource + ?Sized>(&mut self, source: &mut S, now: f64) -> usize {
        let mut n = 0;
        while n < DRAIN_LIMIT {
            let Some(r) = source.poll(now) else { break };
            n += 1;
            match r {
                Ok(reading) => {
                    let _ = self.push_dp(reading.t, reading.dp_pa);
                }
                Err(reason) => self.note_rejected(reason),
            }
        }
        n
    }

    /// Pushes one differential pressure (Pa) measured at time `t` (s).
    pub fn push_dp(&mut self, t: f64, dp_pa: f64) -> Result<Estimate, RejectReason> {
        if !t.is_finite() || !dp_pa.is_finite() {
            return self.reject(RejectReason::NonFinite);
        }
        // Times are finite here, so `<=` is the negation of `>`.
        if let Some(last) = self.last_seen_t
            && t <= last
        {
            self.backward_run += 1;
            if self.backward_run < CLOCK_RESET_SAMPLES {
                return self.reject(RejectReason::TimeNotIncreasing);
            }
            // The sender's clock restarted: start over on the new time base.
            self.reset();
            self.stuck = StuckDetector::new();
        }
        self.backward_run = 0;
        self.last_seen_t = Some(t);
        if dp_pa.abs() > self.dlvr.full_scale_pa() * (1.0 + 1e-12) {
            return self.reject(RejectReason::OutOfRange);
        }
        match self.stuck.observe(t, dp_pa, self.cfg.pitot.stuck_window) {
            StuckEvent::Stuck => return self.reject(RejectReason::Stuck),
            // The buffered data since the value froze cannot be trusted: start over.
            StuckEvent::Recovered => self.reset(),
            StuckEvent::Normal => {}
        }
        if !self.attitude.is_finite() {
            return self.reject(RejectReason::VehicleStateNonFinite);
        }
        let alpha = boom_wind_angle(&self.attitude, self.cfg.wind_from_heading);
        let Some(cp) = self.cp.cp(alpha) else {
            return self.reject(RejectReason::CpOutOfRange);
        };
        let mut v_raw = airspeed_from_dp(dp_pa, self.cfg.air_density) / cp.sqrt();
        if self.cfg.pitot.motion_compensation {
            if !self.motion.is_plausible() {
                return self.reject(RejectReason::VehicleStateNonFinite);
            }
            v_raw -= tip_velocity_along_boom(&self.attitude, &self.motion, self.cfg.tip_position_body);
        }
        if let Some(last_used) = self.last_used_t {
            let gap = t - last_used;
            if gap > self.cfg.pitot.buffer_duration {
                self.reset();
            } else if gap > self.cfg.pitot.max_gap {
                // Restart the short filters on fresh data; the buffer keeps the hole, which the
                // preview then refuses to interpolate across.
                self.first.reset();
                self.rolling_max.reset();
            }
        }
        let t_buffer = t - self.timestamp_shift();
        if let Some((t_newest, _)) = self.buffer.newest()
            && t_buffer <= t_newest
        {
            return self.reject(RejectReason::TimeNotIncreasing);
        }
        let y = self.first.update(t, v_raw);
        let y = self.rolling_max.update(t, y);
        let v_filtered = self.sigmoid.apply(y);
        if self.buffer.push(t_buffer, v_filtered).is_err() {
            // Unreachable with the checks above (finite, increasing); kept as a value, not a panic.
            return self.reject(RejectReason::NonFinite);
        }
        self.delay.update(t, v_filtered);
        self.last_used_t = Some(t);
        self.last_rejection = None;
        self.stats.accepted += 1;
        let e = Estimate { t, v_raw, v_filtered, v_safe: self.delay.v_safe(), tau: self.delay.tau() };
        self.last_estimate = Some(e);
        Ok(e)
    }

    /// Writes the preview of eq. (9) for the control step at `t_k` with stage interval `ts`
    /// into `out` (`N + 1` values, `out[j]` for stage `j`). On `Degraded`, `out` is all zeros.
    pub fn preview(&self, t_k: f64, ts: f64, out: &mut [f64]) -> PreviewStatus {
        match self.preview_values(t_k, ts, out) {
            Ok(()) => PreviewStatus::Good,
            Err(reason) => {
                out.fill(0.0);
                PreviewStatus::Degraded(reason)
            }
        }
    }

    fn preview_values(&self, t_k: f64, ts: f64, out: &mut [f64]) -> Result<(), DegradedReason> {
        if out.is_empty() || !t_k.is_finite() || !(ts.is_finite() && ts > 0.0) {
            return Err(DegradedReason::InvalidRequest);
        }
        if self.stuck.stuck {
            return Err(DegradedReason::Stuck);
        }
        let Some(last_used) = self.last_used_t else { return Err(DegradedReason::NoData) };
        if t_k - last_used > self.cfg.pitot.max_gap {
            return Err(self.last_rejection.map_or(DegradedReason::Stale, DegradedReason::Rejecting));
        }
        let tau = self.delay.tau();
        for j in 0..out.len() {
            let jts = j as f64 * ts;
            out[j] = if j == 0 || jts < tau {
                match self.buffer.interp(t_k + jts - tau, self.cfg.pitot.max_gap) {
                    Lookup::Value(v) => v,
                    // Later than the newest sample (at most max_gap plus the delay shift):
                    // the newest value is held, as eq. (9) holds beyond the preview.
                    Lookup::AfterEnd { v_newest, .. } => v_newest,
                    Lookup::BeforeStart => return Err(DegradedReason::Warmup),
                    Lookup::Gap { .. } => return Err(DegradedReason::Gap),
                    Lookup::Empty => return Err(DegradedReason::NoData),
                }
            } else {
                self.first.beyond_preview(out[j - 1], jts - tau, ts)
            };
        }
        Ok(())
    }
}

/// The first filtering stage: the paper's EMA or the Kalman estimator (`pitot.estimator`).
#[derive(Debug, Clone, PartialEq)]
enum FirstStage {
    Ema(Ema),
    Kalman(KalmanWind),
}

impl FirstStage {
    fn new(cfg: &PipelineConfig) -> FirstStage {
        match cfg.pitot.estimator {
            WindEstimator::Ema => FirstStage::Ema(Ema::new(cfg.pitot.ema_alpha, cfg.pitot.sample_rate)),
            WindEstimator::Kalman => {
                FirstStage::Kalman(KalmanWind::new(cfg.pitot.kalman, cfg.air_density, cfg.pitot.sample_rate))
            }
        }
    }

    fn update(&mut self, t: f64, x: f64) -> f64 {
        match self {
            FirstStage::Ema(e) => e.update(t, x),
            FirstStage::Kalman(k) => k.update(t, x),
        }
    }

    fn reset(&mut self) {
        match self {
            FirstStage::Ema(e) => e.reset(),
            FirstStage::Kalman(k) => k.reset(),
        }
    }

    /// s, the lag the delay compensation removes: the EMA's group delay; none for the Kalman
    /// estimate, the conditional mean of the wind now.
    fn group_delay(&self) -> f64 {
        match self {
            FirstStage::Ema(e) => e.group_delay(),
            FirstStage::Kalman(_) => 0.0,
        }
    }

    /// A stage `beyond` s past the probe's reach, after the stage that held `previous`: eq. (9)
    /// holds it (the paper, with the EMA); the Kalman estimator lets the gust decay toward its
    /// mean wind over the stage interval `ts` (the model's conditional mean).
    fn beyond_preview(&self, previous: f64, beyond: f64, ts: f64) -> f64 {
        match self {
            FirstStage::Ema(_) => previous,
            FirstStage::Kalman(k) => match k.mean() {
                Some(mean) if beyond >= 0.0 => mean + (previous - mean) * k.decay(ts),
                _ => previous,
            },
        }
    }
}
