//! The preview against Taylor's frozen-turbulence hypothesis: a synthetic field moving at a
//! known mean speed U past a probe D upstream of the drone. The drone sees what the probe saw
//! D / U earlier, so the preview (eq. 9) must equal that delayed signal to within the linear
//! interpolation error, for booms of 0.5-2 m and mean winds of 1-10 m/s.
//!
//! The filters are set to the identity (alpha_EMA = 1, T_RM = 0, a sigmoid far below the
//! signal), so what is tested is the buffer, the delay estimate and the interpolation. The
//! field's components have whole numbers of periods in T_MA, so the moving average is U itself.

use std::f64::consts::PI;
use windmpc_model::Model;
use windmpc_runtime::wind::{Pipeline, PipelineConfig};

const RATE: f64 = 100.0;
const T_MA: f64 = 10.0;
const TS: f64 = 1.0 / 30.0;
const N: usize = 30;

/// Field components: (cycles per T_MA, amplitude relative to U, phase).
const MODES: [(f64, f64, f64); 4] = [(3.0, 0.20, 0.3), (7.0, 0.10, 1.9), (13.0, 0.05, 4.0), (29.0, 0.02, 0.7)];

/// The frozen field: along-wind speed at position x (m, along the wind) and time t.
fn field(u: f64, x: f64, t: f64) -> f64 {
    u + MODES
        .iter()
        .map(|&(m, a, ph)| {
            let k = 2.0 * PI * m / (T_MA * u); // wavenumber: temporal frequency m / T_MA at speed U
            a * u * (k * (x - u * t) + ph).sin()
        })
        .sum::<f64>()
}

/// Bound on the linear interpolation error at sample interval h: max|w''| h^2 / 8.
fn interp_bound(u: f64, h: f64) -> f64 {
    let w2: f64 = MODES.iter().map(|&(m, a, _)| a * u * (2.0 * PI * m / T_MA).powi(2)).sum();
    w2 * h * h / 8.0
}

fn config(boom: f64) -> PipelineConfig {
    let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let mut cfg = PipelineConfig::from_model(&model);
    cfg.pitot.sample_rate = RATE;
    cfg.pitot.ema_alpha = 1.0;
    cfg.pitot.rolling_max_window = 0.0;
    cfg.pitot.v_threshold = 0.1;
    cfg.pitot.sigmoid_width = 0.01;
    cfg.pitot.moving_average_window = T_MA;
    cfg.pitot.buffer_duration = 20.0;
    cfg.boom_length = boom;
    cfg.tip_position_body = [boom, 0.0, 0.0];
    cfg
}

#[test]
fn wind_frozen_turbulence_preview_equals_the_delayed_signal() {
    let h = 1.0 / RATE;
    let mut report = String::new();
    for boom in [0.5, 1.0, 1.5, 2.0] {
        for u in [1.0, 2.0, 4.0, 7.0, 10.0] {
            let mut p = Pipeline::new(config(boom)).unwrap();
            // The probe is `boom` upstream of the drone (x = 0); the wind blows along +x.
            let probe = |t: f64| field(u, -boom, t);
            let drone = |t: f64| field(u, 0.0, t);
            let mut out = [0.0; N + 1];
            let (mut max_err, mut compared) = (0.0f64, 0);
            for i in 0..1500 {
                let t = i as f64 * h;
                let v = probe(t);
                p.push_dp(t, 0.5 * 1.225 * v * v).unwrap();
                // Control steps at 30 Hz, off the sensor grid, once the average covers T_MA.
                if i >= 1100 && i % 3 == 0 {
                    let t_k = t + 0.0037;
                    assert!(p.preview(t_k, TS, &mut out).is_good());
                    assert!((p.tau() - boom / u).abs() < 1e-9, "tau {} vs {}", p.tau(), boom / u);
                    for (j, &w) in out.iter().enumerate() {
                        let tj = t_k + j as f64 * TS;
                        if j as f64 * TS >= boom / u || tj - boom / u > t {
                            break; // beyond the preview, or later than the newest sample (held)
                        }
                        max_err = max_err.max((w - drone(tj)).abs());
                        compared += 1;
                    }
                }
            }
            let bound = interp_bound(u, h);
            report.push_str(&format!(
                "D = {boom:.1} m, U = {u:4.1} m/s: tau = {:.3} s, max |preview - delayed| = {max_err:.2e} m/s (bound {bound:.2e}, {compared} stages)\n",
                boom / u
            ));
            assert!(compared > 0);
            assert!(max_err <= bound + 1e-9, "D = {boom}, U = {u}: {max_err} > {bound}");
        }
    }
    println!("{report}");
}

/// Beyond the probe's reach (stages past tau) eq. (9) holds the last preview value; the Kalman
/// estimator lets a gust decay toward its estimated mean instead, by exp(-Ts / T) a stage.
#[test]
fn beyond_the_probe_the_kalman_preview_decays_to_the_mean_and_the_ema_holds() {
    let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let mut previews = Vec::new();
    for estimator in [windmpc_model::WindEstimator::Ema, windmpc_model::WindEstimator::Kalman] {
        let mut cfg = PipelineConfig::from_model(&model);
        cfg.pitot.estimator = estimator;
        cfg.pitot.rolling_max_window = 0.0;
        // A steady reading here is the test's, not a stuck sensor.
        cfg.pitot.stuck_window = f64::INFINITY;
        let mut p = Pipeline::new(cfg).unwrap();
        // 6 s of 4 m/s, then a 6 m/s gust for the last second.
        let n = (6.0 * RATE) as usize;
        for i in 0..n {
            let t = i as f64 / RATE;
            let v: f64 = if t < 5.0 { 4.0 } else { 6.0 };
            p.push_dp(t, 0.5 * model.environment.air_density * v * v).unwrap();
        }
        let t_k = (n - 1) as f64 / RATE;
        let mut out = [0.0; N + 1];
        assert!(p.preview(t_k, TS, &mut out).is_good());
        let reach = out.iter().enumerate().position(|(j, _)| j as f64 * TS >= p.tau()).expect("tau inside the horizon");
        previews.push((out, reach));
    }
    let (ema, reach) = previews[0];
    assert!(ema[reach..].iter().all(|&w| w == ema[reach - 1]), "eq. (9) holds: {ema:?}");
    let (kalman, reach) = previews[1];
    let decay = (-TS / model.pitot.kalman.integral_time).exp();
    for j in reach..=N {
        let (prev, now) = (kalman[j - 1], kalman[j]);
        // The gust (above the ~4 m/s mean) shrinks by the model's decay each stage.
        assert!(now < prev && now > 4.0, "stage {j}: {now} after {prev}");
        let mean = (now - decay * prev) / (1.0 - decay);
        assert!((3.5..6.0).contains(&mean), "stage {j}: implied mean {mean}");
    }
}
