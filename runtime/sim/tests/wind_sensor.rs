//! The filtered estimate against the true wind, through the sensor model: DLVR quantization
//! (0.38 Pa/count), Gaussian vibration noise, the probe's Cp fall-off under attitude changes,
//! and occasional stale and fault frames. The RMSE at 2, 4 and 7 m/s is held against the
//! constant-mean and the lagged-truth predictors, and must be below 1 m/s at 4 m/s (the paper
//! measured 0.72 m/s on hardware, indoors).
//!
//! The true along-boom wind is an Ornstein-Uhlenbeck process around the mean U (turbulence
//! intensity 15 %, integral time scale 1 s), sampled exactly at the sensor rate. The attitude
//! tilts the boom by up to about 26 deg (inside the Cp fall-off), with one 0.3 s excursion to
//! 45 deg (outside the table: those samples are unusable and skipped).
//!
//! The sensor model shares no angle or Cp code with the pipeline (its own rotation, its own
//! 3-D flow angle, its own Cp table), so the tilt tests below hold the two conventions against
//! each other: a wrong sign or unit in either shows as a wrong corrected airspeed.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use windmpc_model::Model;
use windmpc_model::WindEstimator;
use windmpc_runtime::wind::{Attitude, Motion, Pipeline, PipelineConfig};
use windmpc_sim::sensor_model::{DlvrSensorModel, standard_normal};

const RATE: f64 = 100.0;
const DURATION: f64 = 120.0;
const WARMUP: f64 = 5.0;
const INTENSITY: f64 = 0.15;
const T_L: f64 = 1.0;
/// Pa rms: DLVR noise (1-3 counts) plus vibration, about 4 counts.
const NOISE_PA: f64 = 1.5;

struct Result {
    /// s, the delay of the truth that the estimate matches best (0 to 0.4 s in 10 ms steps).
    best_lag: f64,
    /// The pipeline's filtered value against the true wind now.
    rmse: f64,
    /// ... against the true wind `lag` earlier (the EMA's group delay).
    rmse_shifted: f64,
    /// The constant-mean predictor (the wind's mean over the record) against the true wind: the
    /// wind's own standard deviation, what a pipeline that outputs a constant would score.
    rmse_mean: f64,
    /// The true wind `lag` earlier against the true wind now: a noiseless predictor with the
    /// EMA's lag.
    rmse_delayed: f64,
    rejected: u64,
    samples: usize,
}

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn run(u: f64, noise_pa: f64, seed: u64) -> Result {
    run_with(u, noise_pa, seed, WindEstimator::Ema)
}

fn run_with(u: f64, noise_pa: f64, seed: u64, estimator: WindEstimator) -> Result {
    let model = model();
    let mut cfg = PipelineConfig::from_model(&model);
    cfg.pitot.estimator = estimator;
    let mut p = Pipeline::new(cfg).unwrap();
    let sensor = DlvrSensorModel::from_model(&model, noise_pa);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut normal = || standard_normal(1.0 - rng.random::<f64>(), rng.random::<f64>());
    let h = 1.0 / RATE;
    let phi = (-h / T_L).exp();
    let sigma = INTENSITY * u;
    let mut w = u;
    let n = (DURATION * RATE) as usize;
    let lag = p.timestamp_shift().max((1.0 - 0.05) / 0.05 / RATE);
    let lag_steps = (lag * RATE).round() as usize;
    let mut truth = Vec::with_capacity(n);
    let mut estimates = Vec::with_capacity(n);
    let (mut se, mut se_shift, mut count) = (0.0, 0.0, 0usize);
    let mut scored = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64 * h;
        w = u + phi * (w - u) + sigma * (1.0 - phi * phi).sqrt() * normal();
        truth.push(w);
        let mut theta = -0.01 * u
            + 0.25 * (2.0 * std::f64::consts::PI * 0.25 * t).sin()
            + 0.12 * (2.0 * std::f64::consts::PI * 0.9 * t + 1.0).sin()
            + 0.08 * (2.0 * std::f64::consts::PI * 2.3 * t + 2.0).sin();
        if (60.0..60.3).contains(&t) {
            theta = -45f64.to_radians();
        }
        let att = Attitude { phi: 0.02, theta, psi: 0.0 };
        let mut frame = sensor.frame_for_wind(w, &att, &Motion::default(), normal());
        let r = (i * 2654435761) % 1000;
        if r < 50 {
            frame = DlvrSensorModel::stale(frame);
        } else if r < 52 {
            frame = DlvrSensorModel::fault(frame);
        }
        p.set_attitude(att);
        if let Ok(e) = p.push_frame(t, &frame)
            && t >= WARMUP
        {
            se += (e.v_filtered - w).powi(2);
            se_shift += (e.v_filtered - truth[i - lag_steps]).powi(2);
            scored.push(i);
            estimates.push(e.v_filtered);
            count += 1;
        }
    }
    let mean = scored.iter().map(|&i| truth[i]).sum::<f64>() / count as f64;
    let rms = |f: &dyn Fn(usize) -> f64| (scored.iter().map(|&i| f(i).powi(2)).sum::<f64>() / count as f64).sqrt();
    let lagged_rmse = |l: usize| {
        let e: f64 = scored.iter().zip(&estimates).map(|(&i, v)| (v - truth[i.saturating_sub(l)]).powi(2)).sum();
        (e / count as f64).sqrt()
    };
    let best = (0..=40).min_by(|&a, &b| lagged_rmse(a).total_cmp(&lagged_rmse(b))).unwrap_or(0);
    Result {
        best_lag: best as f64 / RATE,
        rmse: (se / count as f64).sqrt(),
        rmse_shifted: (se_shift / count as f64).sqrt(),
        rmse_mean: rms(&|i| truth[i] - mean),
        rmse_delayed: rms(&|i| truth[i] - truth[i - lag_steps]),
        rejected: p.stats().rejected_total(),
        samples: n,
    }
}

/// The filtered estimate against two predictors that know the truth: the constant mean (the
/// wind's own standard deviation: what a pipeline stuck at the mean would score) and the truth
/// delayed by the EMA's group delay (a noiseless filter with the same lag). Measured (s500,
/// these seeds), RMSE m/s, estimate / constant mean / delayed truth:
///
/// | noise | 2 m/s | 4 m/s | 7 m/s |
/// | --- | --- | --- | --- |
/// | 1.5 Pa | 0.249 / 0.257 / 0.175 | 0.296 / 0.638 / 0.365 | 0.523 / 1.098 / 0.644 |
/// | 3 Pa | 0.583 / 0.257 / 0.175 | 0.312 / 0.638 / 0.365 | 0.526 / 1.098 / 0.644 |
///
/// From 4 m/s the estimate halves the constant predictor's error and beats the lagged truth
/// (the EMA smooths as it lags); at 2 m/s the dynamic pressure (2.5 Pa) is near the noise and
/// the DLVR's 0.38 Pa count, the estimate only matches the constant mean at 1.5 Pa and is worse
/// than it at 3 Pa: the sensor's floor, which the bands below hold.
#[test]
fn wind_filtered_estimate_rmse_against_the_true_wind() {
    let mut rmse4 = 0.0;
    for noise in [NOISE_PA, 2.0 * NOISE_PA] {
        for (u, seed) in [(2.0, 11), (4.0, 12), (7.0, 13)] {
            let r = run(u, noise, seed);
            println!(
                "noise {noise} Pa, U = {u} m/s: rmse {:.3}, lag-shifted {:.3}, constant mean {:.3}, delayed truth {:.3} m/s",
                r.rmse, r.rmse_shifted, r.rmse_mean, r.rmse_delayed
            );
            // 5 % stale and 0.2 % fault frames, and the 0.3 s at 45 deg outside the Cp table.
            let rejected = r.rejected as f64 / r.samples as f64;
            assert!(
                (0.04..0.08).contains(&rejected),
                "noise {noise} Pa, U = {u} m/s: {rejected:.3} of frames rejected"
            );
            let what = format!("noise {noise} Pa, U = {u} m/s");
            let vs_mean = r.rmse / r.rmse_mean;
            if u >= 4.0 {
                // The EMA's lag is a large part of the error in fast-changing wind.
                assert!(r.rmse_shifted < r.rmse, "{what}: {} vs {}", r.rmse_shifted, r.rmse);
                // Measured 0.46-0.49: a constant output scores 1.
                assert!(vs_mean < 0.6, "{what}: {vs_mean:.3} of the constant predictor's error");
                // Measured 0.81-0.85.
                let vs_delayed = r.rmse / r.rmse_delayed;
                assert!(vs_delayed < 0.95, "{what}: {vs_delayed:.3} of the lagged truth's error");
            } else if noise == NOISE_PA {
                // Measured 0.97: no better than the mean, no worse by more than 10 %.
                assert!(vs_mean < 1.1, "{what}: {vs_mean:.3} of the constant predictor's error");
            } else {
                // Measured 2.27: the noise floor at 2.5 Pa of dynamic pressure.
                assert!((1.8..3.0).contains(&vs_mean), "{what}: {vs_mean:.3} of the constant predictor's error");
            }
            if u == 4.0 && noise == NOISE_PA {
                rmse4 = r.rmse;
            }
        }
    }
    // The paper measured 0.72 m/s on hardware indoors.
    assert!(rmse4 < 1.0, "RMSE at 4 m/s = {rmse4}");
}

/// The Kalman estimator (`pitot.estimator = "kalman"`, its model the file's `[pitot.kalman]`:
/// 1.5 Pa of noise) beside the paper's EMA on the same probe, wind and noise: the delay of the
/// truth each matches best, and the RMSE against the truth now. Measured (s500, these seeds):
///
/// | noise | U m/s | lag EMA / Kalman s | RMSE EMA / Kalman m/s |
/// | --- | --- | --- | --- |
/// | 1.5 Pa | 2 | 0.18 / 0.16 | 0.249 / 0.222 |
/// | 1.5 Pa | 4 | 0.16 / 0.08 | 0.296 / 0.253 |
/// | 1.5 Pa | 7 | 0.17 / 0.05 | 0.523 / 0.397 |
/// | 3 Pa | 2 | 0.20 / 0.20 | 0.583 / 0.571 |
/// | 3 Pa | 4 | 0.16 / 0.08 | 0.312 / 0.329 |
/// | 3 Pa | 7 | 0.17 / 0.05 | 0.526 / 0.475 |
///
/// From 4 m/s the Kalman estimate lags half as much or less; with the noise it was told of it
/// is more accurate at every speed, and with twice that noise within 10 % of the EMA. At 2 m/s
/// the reading's noise (carried through dp = 1/2 rho v^2) makes it filter as hard as the EMA.
#[test]
fn the_kalman_estimate_lags_less_than_the_ema_chain() {
    for noise in [NOISE_PA, 2.0 * NOISE_PA] {
        for (u, seed) in [(2.0, 11), (4.0, 12), (7.0, 13)] {
            let ema = run_with(u, noise, seed, WindEstimator::Ema);
            let kalman = run_with(u, noise, seed, WindEstimator::Kalman);
            println!(
                "noise {noise} Pa, U = {u} m/s: lag EMA {:.2} s, Kalman {:.2} s; rmse EMA {:.3}, Kalman {:.3} m/s",
                ema.best_lag, kalman.best_lag, ema.rmse, kalman.rmse
            );
            let what = format!("noise {noise} Pa, U = {u} m/s");
            if u >= 4.0 {
                assert!(kalman.best_lag <= 0.6 * ema.best_lag, "{what}: lag {} vs {}", kalman.best_lag, ema.best_lag);
            } else {
                assert!(kalman.best_lag <= ema.best_lag + 0.011, "{what}: lag {} vs {}", kalman.best_lag, ema.best_lag);
            }
            let ratio = kalman.rmse / ema.rmse;
            if noise == NOISE_PA {
                assert!(ratio < 0.95, "{what}: Kalman RMSE {ratio:.3} of the EMA's");
            } else {
                assert!(ratio < 1.1, "{what}: Kalman RMSE {ratio:.3} of the EMA's");
            }
        }
    }
}

/// The corrected, unfiltered airspeed the pipeline computes for a noiseless frame.
fn corrected(p: &mut Pipeline, t: f64, sensor: &DlvrSensorModel, wind: f64, att: Attitude) -> f64 {
    p.set_attitude(att);
    p.push_frame(t, &sensor.frame_for_wind(wind, &att, &Motion::default(), 0.0)).unwrap().v_raw
}

#[test]
fn a_tilted_boom_reads_the_true_wind_after_the_cp_correction() {
    let model = model();
    let sensor = DlvrSensorModel::from_model(&model, 0.0);
    let mut p = Pipeline::new(PipelineConfig::from_model(&model)).unwrap();
    let u = 6.0;
    let mut t = 0.0;
    for deg in [-38.0, -30.0, -20.0, -10.0, 0.0, 10.0, 22.0, 30.0, 38.0] {
        for phi in [0.0, 0.3] {
            t += 0.01;
            let v = corrected(&mut p, t, &sensor, u, Attitude { phi, theta: f64::to_radians(deg), psi: 0.4 });
            // Quantization: half a count (0.19 Pa) of 22 Pa, over the Cp fall-off: < 1.5 %.
            assert!((v - u).abs() < 0.015 * u, "theta {deg} deg, phi {phi}: {v} m/s for {u} m/s");
        }
    }
}

#[test]
fn the_sensor_does_not_follow_the_pipelines_table() {
    let model = model();
    let sensor = DlvrSensorModel::from_model(&model, 0.0);
    let mut cfg = PipelineConfig::from_model(&model);
    // A pipeline calibrated as if the probe had no fall-off reads low at 30 deg, by sqrt(Cp).
    cfg.pitot.cp_value = vec![1.0; cfg.pitot.cp_value.len()];
    let mut p = Pipeline::new(cfg).unwrap();
    let u = 6.0;
    let v = corrected(&mut p, 0.01, &sensor, u, Attitude { phi: 0.0, theta: f64::to_radians(30.0), psi: 0.0 });
    let expected = u * sensor.true_cp(f64::to_radians(30.0)).sqrt();
    assert!((v - expected).abs() < 0.015 * u, "{v} vs {expected}");
    assert!(v < 0.95 * u);
}

/// The rotor's flow at the probe (`Physics::probe_flow`): the disks draw air along the
/// boom into the probe, so in a steady 3 m/s headwind at hover a 0.5 m boom reads high by more
/// than a 1.0 m one, and the 1.0 m boom reads within 0.25 m/s of the wind (mean of 2000 noisy
/// samples: the 1.5 Pa noise averages to 0.03 Pa).
#[test]
fn the_rotor_flow_makes_a_short_boom_read_high() {
    use windmpc_sim::pitot::SimPitot;
    use windmpc_sim::plant::{Physics, Plant, VehicleSpread};
    use windmpc_sim::vehicle::BoomConfig;
    use windmpc_sim::wind_field::Steady;
    let m = model();
    let field = Steady::headwind(3.0);
    let reading = |length: f64, flow: bool| {
        let plant = Plant::with_physics(
            &m,
            &BoomConfig { length, counterweighted: true },
            Physics::full(),
            VehicleSpread::default(),
        );
        let mut pitot = SimPitot::with_flow(&m, plant.mass_properties(), 5, flow);
        let dlvr = windmpc_runtime::wind::dlvr::Dlvr::new(m.pitot.full_scale);
        let n = 2000;
        let dp: f64 = (0..n)
            .map(|k| dlvr.decode(&pitot.sample(k as f64 * 0.01, plant.state(), &field).frame).unwrap().dp_pa)
            .sum::<f64>()
            / n as f64;
        windmpc_runtime::wind::airspeed::airspeed_from_dp(dp, m.environment.air_density)
    };
    let (short, long) = (reading(0.5, true), reading(1.0, true));
    let (short_before, long_before) = (reading(0.5, false), reading(1.0, false));
    println!(
        "3 m/s headwind at hover: 0.5 m boom reads {short:.3} m/s, 1.0 m {long:.3} m/s with the rotor flow; \
         {short_before:.3} and {long_before:.3} m/s with the downwash profile of before"
    );
    assert!(short > long + 0.2, "0.5 m {short} vs 1.0 m {long}");
    assert!((long - 3.0).abs() < 0.25, "1.0 m reads {long}");
    assert!(long > 3.0, "the inflow runs into the probe: {long}");
}

/// The boom's cross-flow drag (`Physics::boom_drag`) against its closed form: a level vehicle
/// sliding sideways at V in still air feels `-1/2 rho Cd d L V^2` on the boom along y, and a yaw
/// moment `-1/2 rho Cd d V^2 L^2 / 2` (the load is uniform; three Gauss points are exact).
#[test]
fn the_boom_drag_matches_its_closed_form() {
    use windmpc_sim::plant::{Physics, Plant, RigidBodyState, VehicleSpread};
    use windmpc_sim::vehicle::BoomConfig;
    let m = model();
    let a = &m.simulator.aero;
    for (l, v) in [(0.5, 2.0), (1.0, 4.0), (2.0, -3.0)] {
        let mut plant = Plant::with_physics(
            &m,
            &BoomConfig { length: l, counterweighted: true },
            Physics::only("boom-drag").unwrap(),
            VehicleSpread::default(),
        );
        let mut s = RigidBodyState::at_rest([0.0; 3], 0.0);
        s.velocity = [0.0, v, 0.0];
        plant.set_state(s);
        let (f, mo) = plant.body_wrench([0.0; 3]);
        let q = 0.5 * m.environment.air_density * a.boom_drag_coefficient * a.boom_diameter;
        let (fy, mz) = (-q * v * v.abs() * l, -q * v * v.abs() * l * l / 2.0);
        assert!((f[1] - fy).abs() < 1e-12 && f[0].abs() < 1e-15 && f[2].abs() < 1e-15, "L {l}: {f:?} vs {fy}");
        assert!((mo[2] - mz).abs() < 1e-12, "L {l}: {mo:?} vs {mz}");
    }
}
