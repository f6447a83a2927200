//! Wind sensing: from pitot samples to the MPC's preview horizon (paper Sections III, IV-B).
//!
//! # What this module owns
//!
//! Everything between the pitot sensor and the `N + 1` preview values the controller reads:
//! decoding the DLVR frame ([`dlvr`]), the reading sources ([`source`]: the MAVLink push seam
//! and the I2C reader), the airspeed and its angle and motion corrections ([`airspeed`],
//! [`cp`]), the filters (one small type each: [`ema`] or [`kalman`], [`rolling_max`], [`sigmoid`],
//! [`moving_average`]), the delay estimate ([`delay`]), the buffer B ([`buffer`]) and the chain
//! that ties them together ([`pipeline`]). The sensor model the tests and the simulator read it through
//! is the simulator's (`windmpc_sim::sensor_model`). There is no I/O in the math: only [`source`] touches hardware, and only
//! behind the `i2c` feature; time always comes from the caller.
//!
//! # Data flow
//!
//! ```text
//! pitot samples (I2C DLVR frame, or MAVLink SCALED_PRESSURE.press_diff), ~100 Hz
//!   -> decode dp (status stale/fault rejected, range checked)
//!   -> V_p = sign(dp) sqrt(2 |dp| / rho)                      (sign kept: flow from behind < 0)
//!   -> v = V_p / sqrt(Cp(alpha)), alpha from the attitude     (outside the table: unusable)
//!   -> [motion compensation: v -= tip velocity along the boom]                (switch, off)
//!   -> EMA (alpha_EMA) [or the Kalman estimate]
//!   -> rolling max (T_RM) -> sigmoid around V_th                              = v_filtered
//!   -> buffer B at t [- EMA group delay: delay compensation]                  (switch, off)
//!   -> moving average (T_MA) -> V_safe = max(MA, V_th) -> tau = D / V_safe          (eq. 8)
//! control step at t_k (30 Hz):
//!   w_j = interp(B, t_k + j Ts - tau) for j Ts < tau (always for j = 0), else w_{j-1} (eq. 9)
//!   [Kalman: else the gust decays toward the estimated mean, exp(-Ts / T) a stage]
//! ```
//!
//! [`Pipeline`] is the entry point: `push_frame` / `push_dp` / `push_press_diff_hpa` per
//! sample (after `set_attitude` / `set_motion` with the latest state estimate), `preview` per
//! control step. `Ts` and `N` come from the caller (the generated solver knows them).
//!
//! ```
//! use mpc_generated::{N, generated::{MODEL_PATH, TS}};
//! use windmpc_model::Model;
//! use windmpc_runtime::wind::{PreviewStatus, pipeline::Pipeline};
//!
//! let model = Model::load(MODEL_PATH).unwrap();
//! let mut pipeline = Pipeline::from_model(&model).unwrap();
//! let rho = model.environment.air_density;
//! // 3 s of a 4 m/s headwind on the probe at the sensor's rate, as dp = rho v^2 / 2, with a
//! // little turbulence (a reading bit-identical for `pitot.stuck_window` is a stuck sensor).
//! let rate = model.pitot.sample_rate;
//! for k in 0..(3.0 * rate) as usize {
//!     let v = 4.0 + 0.05 * (k as f64).sin();
//!     pipeline.push_dp(k as f64 / rate, 0.5 * rho * v * v).unwrap();
//! }
//! let mut preview = [0.0; N + 1];
//! assert_eq!(pipeline.preview(3.0, TS, &mut preview), PreviewStatus::Good);
//! assert!(preview.iter().all(|w| (w - 4.0).abs() < 0.3), "{preview:?}");
//! ```
//!
//! `examples/pitot_csv.rs` feeds a pitot CSV log through it.
//!
//! # Invariants
//!
//! - No allocation after [`Pipeline::new`]; no panic on any input.
//! - Only finite, in-range, time-increasing, usable samples reach the filters; a sample flagged
//!   unusable (NaN, stale or fault frame, out of range, stuck, attitude NaN, `Cp` out of table)
//!   is counted ([`PipelineStats`]) and skipped, and every filter then holds its last state.
//! - B's timestamps strictly increase and its values are finite. Nothing is extrapolated: a
//!   query before B's oldest entry, or across a hole longer than `max_gap`, degrades the
//!   preview; a query after the newest entry holds the newest value (the same hold eq. 9 uses
//!   beyond the preview), which the staleness rule bounds to `max_gap` (plus the delay shift).
//! - A degraded preview is all zeros with a [`DegradedReason`]: the controller falls back to the
//!   wind-unaware MPC until the data is good again.
//! - With `motion_compensation = false` and `delay_compensation = false` the chain is the
//!   paper's, value for value.
//!
//! # Bad input, and the answer to each
//!
//! | input | answer |
//! | --- | --- |
//! | NaN / infinite time or pressure | rejected (`NonFinite`), filters hold |
//! | time equal to or before the previous sample | rejected (`TimeNotIncreasing`); after [`pipeline::CLOCK_RESET_SAMPLES`] such samples in a row the sender's clock is taken to have restarted: full reset |
//! | DLVR status stale / fault / reserved | rejected, never decoded into a value |
//! | `\|dp\|` beyond the sensor's range (`full_scale`) | rejected (`OutOfRange`) |
//! | reading bit-identical for `pitot.stuck_window` (and >= 20 samples) | stuck: rejected, preview `Stuck`; when the value changes, full reset (the frozen stretch in B is not trusted) |
//! | hole between used samples `> max_gap` (10 sample periods) | EMA and rolling max restart on the new data; the preview will not interpolate across the hole (`Gap`), so it is degraded until fresh data covers `t_k - tau` |
//! | hole longer than `buffer_duration` | full reset (filters, moving average, B) |
//! | no sample used for `max_gap` at `t_k` | preview `Stale` (or `Rejecting(reason)` if samples arrive but are rejected) |
//! | empty buffer at start-up | preview `NoData`; `tau` starts at `D / V_th` |
//! | B does not reach back to `t_k - tau` (start-up, after a reset or a gap) | preview `Warmup`: no backward extrapolation; at most `D / V_th` (1 s on the S500) |
//!
//! Settings derived rather than read from the model file (in [`PipelineConfig::from_model`]):
//! the probe's body position (`[D, 0, 0]`, the boom along body x) and the wind heading (`None`:
//! the boom is aligned with the wind, the paper's setup).

pub mod airspeed;
pub mod buffer;
pub mod cp;
pub mod delay;
pub mod dlvr;
pub mod ema;
pub mod kalman;
pub mod moving_average;
pub mod pipeline;
pub mod rolling_max;
pub mod sigmoid;
pub mod source;

pub use airspeed::{Attitude, Motion};
pub use pipeline::{
    ConfigError, DegradedReason, Estimate, Pipeline, PipelineConfig, PipelineStats, PreviewStatus, RejectReason,
};
pub use source::{PressureReading, PressureSource, PushSource};
