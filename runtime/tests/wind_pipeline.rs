//! The wind pipeline end to end: the paper's chain value for value, each bad input's defined
//! answer, the preview's start-up behaviour, and the two switchable extensions.

use windmpc_model::Model;
use windmpc_runtime::wind::dlvr::{Dlvr, DlvrStatus};
use windmpc_runtime::wind::pipeline::CLOCK_RESET_SAMPLES;
use windmpc_runtime::wind::{
    Attitude, DegradedReason, Motion, Pipeline, PipelineConfig, PreviewStatus, PushSource, RejectReason,
};

const RATE: f64 = 100.0;
/// The preview horizon these tests ask for (the pipeline takes any; not the solver's).
const TS: f64 = 1.0 / 30.0;
const N: usize = 30;

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn config() -> PipelineConfig {
    PipelineConfig::from_model(&model())
}

fn t_of(i: usize) -> f64 {
    i as f64 / RATE
}

/// dp (Pa) of a along-boom wind v at Cp = 1.
fn dp(v: f64) -> f64 {
    0.5 * 1.225 * v * v.abs()
}

/// A deterministic, never-repeating test wind around `mean`.
fn wind(mean: f64, t: f64) -> f64 {
    mean + 0.8 * (1.3 * t).sin() + 0.3 * (4.1 * t + 0.5).sin() + 0.1 * (17.0 * t).cos()
}

fn feed(p: &mut Pipeline, from: usize, to: usize, mean: f64) {
    for i in from..to {
        let t = t_of(i);
        p.push_dp(t, dp(wind(mean, t))).unwrap();
    }
}

/// The paper's chain written out directly (fixed-rate samples, brute-force windows), to hold
/// the pipeline with both switches off against.
struct PaperReference {
    ema: Option<f64>,
    history: Vec<f64>, // EMA outputs
    filtered: Vec<(f64, f64)>,
}

impl PaperReference {
    fn push(&mut self, cfg: &PipelineConfig, t: f64, dp: f64, theta: f64) -> f64 {
        let vp = (2.0 * dp.abs() / cfg.air_density).sqrt() * dp.signum();
        let cp = {
            let a = theta.abs().to_degrees();
            let i = cfg.pitot.cp_alpha_deg.iter().rposition(|&x| x <= a).unwrap().min(cfg.pitot.cp_alpha_deg.len() - 2);
            let f = (a - cfg.pitot.cp_alpha_deg[i]) / (cfg.pitot.cp_alpha_deg[i + 1] - cfg.pitot.cp_alpha_deg[i]);
            cfg.pitot.cp_value[i] + f * (cfg.pitot.cp_value[i + 1] - cfg.pitot.cp_value[i])
        };
        let v = vp / cp.sqrt();
        let e = match self.ema {
            None => v,
            Some(y) => cfg.pitot.ema_alpha * v + (1.0 - cfg.pitot.ema_alpha) * y,
        };
        self.ema = Some(e);
        self.history.push(e);
        let n_rm = (cfg.pitot.rolling_max_window * RATE).round() as usize;
        let lo = self.history.len().saturating_sub(n_rm.max(1));
        let rm = self.history[lo..].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let s = rm / (1.0 + (-(rm - cfg.pitot.v_threshold) / cfg.pitot.sigmoid_width).exp());
        self.filtered.push((t, s));
        s
    }

    fn tau(&self, cfg: &PipelineConfig) -> f64 {
        let n_ma = (cfg.pitot.moving_average_window * RATE).round() as usize;
        let lo = self.filtered.len().saturating_sub(n_ma);
        let w = &self.filtered[lo..];
        let ma = w.iter().map(|x| x.1).sum::<f64>() / w.len() as f64;
        cfg.boom_length / ma.max(cfg.pitot.v_threshold)
    }

    fn interp(&self, t: f64) -> f64 {
        let i = self.filtered.iter().rposition(|x| x.0 <= t).unwrap();
        if i + 1 == self.filtered.len() {
            return self.filtered[i].1;
        }
        let ((t0, v0), (t1, v1)) = (self.filtered[i], self.filtered[i + 1]);
        v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    }
}

#[test]
fn wind_switches_off_reproduce_the_paper_chain() {
    let mut cfg = config();
    cfg.pitot.moving_average_window = 2.0; // keep the brute-force reference quick
    cfg.pitot.stuck_window = f64::INFINITY;
    assert!(!cfg.pitot.motion_compensation && !cfg.pitot.delay_compensation);
    let mut p = Pipeline::new(cfg.clone()).unwrap();
    let mut r = PaperReference { ema: None, history: vec![], filtered: vec![] };
    let mut out = [0.0; N + 1];
    for i in 0..1500 {
        let t = t_of(i);
        let theta = 0.45 * (0.7 * t).sin(); // up to 26 deg: inside the Cp fall-off
        let d = dp(wind(3.0, t)) + 0.4 * (97.0 * t).sin();
        p.set_attitude(Attitude { phi: 0.1, theta, psi: 0.3 });
        let e = p.push_dp(t, d).unwrap();
        let want = r.push(&cfg, t, d, theta);
        assert!((e.v_filtered - want).abs() < 1e-9, "sample {i}: {} vs {want}", e.v_filtered);
        assert!((e.tau - r.tau(&cfg)).abs() < 1e-9, "sample {i}");
        if i > 300 && i % 3 == 0 {
            let t_k = t + 0.004;
            assert_eq!(p.preview(t_k, TS, &mut out), PreviewStatus::Good);
            let tau = r.tau(&cfg);
            let mut prev = f64::NAN;
            for (j, &w) in out.iter().enumerate() {
                let want = if j == 0 || (j as f64) * TS < tau { r.interp(t_k + j as f64 * TS - tau) } else { prev };
                assert!((w - want).abs() < 1e-9, "sample {i} stage {j}: {w} vs {want}");
                prev = want;
            }
        }
    }
    assert_eq!(p.stats().rejected_total(), 0);
}

#[test]
fn wind_empty_buffer_at_start_up_is_degraded_with_zeros() {
    let cfg = config();
    let tau = cfg.boom_length / cfg.pitot.v_threshold; // D / V_th before any sample
    let p = Pipeline::new(cfg).unwrap();
    let mut out = [7.0; N + 1];
    assert_eq!(p.preview(0.0, TS, &mut out), PreviewStatus::Degraded(DegradedReason::NoData));
    assert!(out.iter().all(|&w| w == 0.0));
    assert_eq!(p.tau(), tau);
}

#[test]
fn wind_preview_is_degraded_until_the_buffer_covers_t_k_minus_tau() {
    let mut cfg = config();
    cfg.pitot.moving_average_window = 0.1; // the paper's indoor setting: tau follows the wind fast
    // 4 m/s: tau = D / 4 once the average has settled.
    let settled_tau = cfg.boom_length / 4.0;
    let mut p = Pipeline::new(cfg).unwrap();
    let mut out = [0.0; N + 1];
    let mut first_good = None;
    for i in 0..100 {
        let t = t_of(i);
        p.push_dp(t, dp(4.0 + 0.01 * (i % 7) as f64)).unwrap();
        let s = p.preview(t, TS, &mut out);
        let covered = t - p.tau() >= 0.0;
        if covered {
            assert_eq!(s, PreviewStatus::Good, "t = {t}, tau = {}", p.tau());
            first_good.get_or_insert(t);
        } else {
            assert_eq!(s, PreviewStatus::Degraded(DegradedReason::Warmup), "t = {t}");
            assert!(out.iter().all(|&w| w == 0.0));
        }
    }
    let t0 = first_good.unwrap();
    assert!((t0 - settled_tau).abs() < 0.02, "first good preview at {t0}, tau {settled_tau}");
}

#[test]
fn wind_nan_and_infinite_samples_are_rejected_and_filters_hold() {
    let mut p = Pipeline::new(config()).unwrap();
    feed(&mut p, 0, 300, 4.0);
    let before = p.last_estimate().unwrap();
    assert_eq!(p.push_dp(3.0, f64::NAN), Err(RejectReason::NonFinite));
    assert_eq!(p.push_dp(3.0, f64::INFINITY), Err(RejectReason::NonFinite));
    assert_eq!(p.push_dp(f64::NAN, 5.0), Err(RejectReason::NonFinite));
    assert_eq!(p.push_dp(f64::NEG_INFINITY, 5.0), Err(RejectReason::NonFinite));
    p.set_attitude(Attitude { phi: 0.0, theta: f64::NAN, psi: 0.0 });
    assert_eq!(p.push_dp(3.0, 5.0), Err(RejectReason::VehicleStateNonFinite));
    p.set_attitude(Attitude::default());
    assert_eq!(p.last_estimate(), Some(before), "rejected samples must not move the filters");
    assert_eq!(p.stats().rejected_for(RejectReason::NonFinite), 4);
    // A short hole (below max_gap) leaves the preview good.
    let mut out = [0.0; N + 1];
    assert_eq!(p.preview(3.0, TS, &mut out), PreviewStatus::Good);
    feed(&mut p, 301, 310, 4.0);
    assert_eq!(p.preview(3.1, TS, &mut out), PreviewStatus::Good);
}

#[test]
fn wind_backward_and_repeated_timestamps_are_rejected() {
    let mut p = Pipeline::new(config()).unwrap();
    feed(&mut p, 0, 200, 4.0);
    let last = p.last_estimate().unwrap();
    assert_eq!(p.push_dp(last.t, 10.0), Err(RejectReason::TimeNotIncreasing));
    assert_eq!(p.push_dp(last.t - 0.5, 10.0), Err(RejectReason::TimeNotIncreasing));
    assert_eq!(p.last_estimate(), Some(last));
    assert!(p.push_dp(last.t + 0.01, 10.0).is_ok());
    assert_eq!(p.stats().rejected_for(RejectReason::TimeNotIncreasing), 2);
    // A clock that restarted: after CLOCK_RESET_SAMPLES samples in the past, a fresh start.
    let resets = p.stats().resets;
    for i in 0..CLOCK_RESET_SAMPLES as usize {
        let r = p.push_dp(t_of(i), dp(4.0) + i as f64 * 0.01);
        if i + 1 < CLOCK_RESET_SAMPLES as usize {
            assert_eq!(r, Err(RejectReason::TimeNotIncreasing));
        } else {
            assert!(r.is_ok(), "{r:?}");
        }
    }
    assert_eq!(p.stats().resets, resets + 1);
    assert_eq!(p.buffer().len(), 1);
}

#[test]
fn wind_gap_longer_than_max_gap_degrades_until_fresh_data_covers_the_preview() {
    let mut cfg = config();
    cfg.pitot.moving_average_window = 0.1;
    let mut p = Pipeline::new(cfg).unwrap();
    let mut out = [0.0; N + 1];
    feed(&mut p, 0, 300, 4.0);
    assert_eq!(p.preview(2.99, TS, &mut out), PreviewStatus::Good);
    // Silence for 0.5 s: stale during it.
    assert_eq!(p.preview(3.2, TS, &mut out), PreviewStatus::Degraded(DegradedReason::Stale));
    // Data again from 3.5 s: the preview would interpolate across the hole, so it is a gap...
    feed(&mut p, 350, 360, 4.0);
    assert_eq!(p.preview(3.59, TS, &mut out), PreviewStatus::Degraded(DegradedReason::Gap));
    assert!(out.iter().all(|&w| w == 0.0));
    // ... until t_k - tau is past the hole.
    feed(&mut p, 360, 400, 4.0);
    let tau = p.tau();
    assert!(3.99 - tau > 3.5, "tau = {tau}");
    assert_eq!(p.preview(3.99, TS, &mut out), PreviewStatus::Good);
    // The EMA restarted on the fresh data instead of blending with the old state.
    assert_eq!(p.stats().resets, 0);
}

#[test]
fn wind_gap_longer_than_the_buffer_resets_everything() {
    let mut cfg = config();
    cfg.pitot.buffer_duration = 5.0;
    let mut p = Pipeline::new(cfg).unwrap();
    feed(&mut p, 0, 300, 6.0);
    assert!(p.tau() < 0.2);
    let t = 3.0 + 6.0;
    let e = p.push_dp(t, dp(2.0)).unwrap();
    assert_eq!(p.stats().resets, 1);
    assert_eq!(p.buffer().len(), 1);
    // The EMA restarted on the new sample: the output is the sigmoid of the input itself.
    assert!((e.v_filtered - 2.0 / (1.0 + (-(2.0 - 1.0) / 0.2f64).exp())).abs() < 1e-12);
    assert!((p.last_estimate().unwrap().v_safe - e.v_filtered.max(1.0)).abs() < 1e-12);
    let mut out = [0.0; N + 1];
    assert_eq!(p.preview(t, TS, &mut out), PreviewStatus::Degraded(DegradedReason::Warmup));
}

#[test]
fn wind_stuck_sensor_degrades_then_recovers_through_a_reset() {
    let mut p = Pipeline::new(config()).unwrap();
    let mut out = [0.0; N + 1];
    feed(&mut p, 0, 300, 4.0);
    let stuck_dp = dp(4.0);
    let stuck_samples = (config().pitot.stuck_window * RATE) as usize;
    for i in 300..300 + stuck_samples {
        assert!(p.push_dp(t_of(i), stuck_dp).is_ok(), "sample {i} before the stuck window");
    }
    assert_eq!(p.push_dp(t_of(300 + stuck_samples), stuck_dp), Err(RejectReason::Stuck));
    assert!(p.is_stuck());
    assert_eq!(p.preview(t_of(300 + stuck_samples), TS, &mut out), PreviewStatus::Degraded(DegradedReason::Stuck));
    for i in 301 + stuck_samples..500 {
        assert_eq!(p.push_dp(t_of(i), stuck_dp), Err(RejectReason::Stuck));
    }
    // The value moves again: the frozen stretch is dropped and the pipeline starts over.
    let resets = p.stats().resets;
    feed(&mut p, 500, 700, 4.0);
    assert!(!p.is_stuck());
    assert_eq!(p.stats().resets, resets + 1);
    assert_eq!(p.preview(t_of(699), TS, &mut out), PreviewStatus::Good);
    assert!(p.buffer().oldest().unwrap().0 >= t_of(500));
}

#[test]
fn wind_values_beyond_the_sensor_range_are_rejected() {
    let mut p = Pipeline::new(config()).unwrap();
    let fs = Dlvr::L10D.full_scale_pa();
    assert_eq!(p.push_dp(0.0, fs * 1.01), Err(RejectReason::OutOfRange));
    assert_eq!(p.push_dp(0.01, -fs * 1.01), Err(RejectReason::OutOfRange));
    assert!(p.push_dp(0.02, fs * 0.99).is_ok());
    let d = Dlvr::L10D;
    assert_eq!(p.push_frame(0.03, &d.encode(DlvrStatus::Ok, 0, 20.0)), Err(RejectReason::OutOfRange));
    assert_eq!(p.push_frame(0.04, &d.encode(DlvrStatus::Ok, 16383, 20.0)), Err(RejectReason::OutOfRange));
    assert_eq!(p.stats().rejected_for(RejectReason::OutOfRange), 4);
}

#[test]
fn wind_stale_and_fault_frames_are_not_used() {
    let mut p = Pipeline::new(config()).unwrap();
    let d = Dlvr::L10D;
    let c = d.pa_to_count(dp(4.0));
    assert!(p.push_frame(0.0, &d.encode(DlvrStatus::Ok, c, 20.0)).is_ok());
    let before = p.last_estimate();
    assert_eq!(p.push_frame(0.01, &d.encode(DlvrStatus::Stale, c + 500, 20.0)), Err(RejectReason::SensorStale));
    assert_eq!(p.push_frame(0.02, &d.encode(DlvrStatus::Fault, c + 500, 20.0)), Err(RejectReason::SensorFault));
    assert_eq!(p.push_frame(0.03, &[0x20]), Err(RejectReason::ShortFrame));
    assert_eq!(p.last_estimate(), before);
    // A flood of bad frames: the preview reports why it is degraded.
    for i in 4..40 {
        let _ = p.push_frame(t_of(i), &d.encode(DlvrStatus::Fault, c, 20.0));
    }
    let mut out = [0.0; N + 1];
    assert_eq!(
        p.preview(0.4, TS, &mut out),
        PreviewStatus::Degraded(DegradedReason::Rejecting(RejectReason::SensorFault))
    );
}

#[test]
fn wind_angle_outside_the_cp_table_is_unusable_not_amplified() {
    let mut p = Pipeline::new(config()).unwrap();
    feed(&mut p, 0, 100, 4.0);
    p.set_attitude(Attitude { phi: 0.0, theta: -45f64.to_radians(), psi: 0.0 });
    assert_eq!(p.push_dp(t_of(100), dp(3.0)), Err(RejectReason::CpOutOfRange));
    // Inside the fall-off the reading is scaled up by 1/sqrt(Cp).
    p.set_attitude(Attitude { phi: 0.0, theta: 30f64.to_radians(), psi: 0.0 });
    let e = p.push_dp(t_of(101), dp(3.0)).unwrap();
    assert!((e.v_raw - 3.0 / 0.85f64.sqrt()).abs() < 1e-12);
}

#[test]
fn wind_negative_dp_is_reported_negative() {
    let mut p = Pipeline::new(config()).unwrap();
    let e = p.push_dp(0.0, -dp(3.0)).unwrap();
    assert!((e.v_raw + 3.0).abs() < 1e-12);
    assert!(e.v_filtered <= 0.0);
}

#[test]
fn wind_invalid_preview_requests_are_degraded() {
    let mut p = Pipeline::new(config()).unwrap();
    feed(&mut p, 0, 300, 4.0);
    let mut out = [1.0; N + 1];
    let bad = PreviewStatus::Degraded(DegradedReason::InvalidRequest);
    assert_eq!(p.preview(f64::NAN, TS, &mut out), bad);
    assert!(out.iter().all(|&w| w == 0.0));
    assert_eq!(p.preview(2.99, 0.0, &mut out), bad);
    assert_eq!(p.preview(2.99, f64::INFINITY, &mut out), bad);
    assert_eq!(p.preview(2.99, TS, &mut []), bad);
}

#[test]
fn wind_hold_beyond_tau_and_short_horizons() {
    let mut cfg = config();
    cfg.pitot.moving_average_window = 0.1;
    let mut p = Pipeline::new(cfg).unwrap();
    feed(&mut p, 0, 400, 5.0);
    let mut out = [0.0; N + 1];
    assert!(p.preview(3.995, TS, &mut out).is_good());
    let tau = p.tau();
    let held = (tau / TS).ceil() as usize; // first stage with j Ts >= tau
    assert!((1..N).contains(&held));
    for j in held..=N {
        assert_eq!(out[j], out[held - 1], "stage {j}");
    }
    // N = 0 works too.
    let mut one = [0.0];
    assert!(p.preview(3.995, TS, &mut one).is_good());
    assert_eq!(one[0], out[0]);
}

#[test]
fn wind_motion_compensation_removes_the_tip_velocity() {
    let mut cfg = config();
    cfg.pitot.stuck_window = f64::INFINITY;
    cfg.pitot.motion_compensation = true;
    let mut on = Pipeline::new(cfg.clone()).unwrap();
    cfg.pitot.motion_compensation = false;
    let mut off = Pipeline::new(cfg).unwrap();
    // Flying forward (north, heading north) at 2 m/s into a 3 m/s wind: the probe sees 5 m/s.
    let m = Motion { velocity_ned: [2.0, 0.0, 0.0], body_rates: [0.0, 0.0, 0.0] };
    for p in [&mut on, &mut off] {
        p.set_motion(m);
        for i in 0..1000 {
            p.push_dp(t_of(i), dp(5.0)).unwrap();
        }
    }
    assert!((on.last_estimate().unwrap().v_raw - 3.0).abs() < 1e-12);
    assert!((on.last_estimate().unwrap().v_filtered - 3.0).abs() < 1e-3); // sigmoid weight 1 - 5e-5
    assert!((off.last_estimate().unwrap().v_raw - 5.0).abs() < 1e-12);
    on.set_motion(Motion { velocity_ned: [f64::NAN, 0.0, 0.0], body_rates: [0.0; 3] });
    assert_eq!(on.push_dp(t_of(1000), dp(5.0)), Err(RejectReason::VehicleStateNonFinite));
}

#[test]
fn wind_delay_compensation_removes_the_ema_lag_on_a_ramp() {
    let mut cfg = config();
    cfg.pitot.moving_average_window = 0.5;
    cfg.pitot.sigmoid_width = 0.01; // the sigmoid passes 2.5 m/s unchanged (weight 1 - e^-150)
    cfg.pitot.delay_compensation = true;
    let mut on = Pipeline::new(cfg.clone()).unwrap();
    cfg.pitot.delay_compensation = false;
    let mut off = Pipeline::new(cfg).unwrap();
    // A slow ramp: tau = 1 m / 2.5 m/s = 0.4 s, longer than the EMA lag.
    let ramp = |t: f64| 2.5 + 0.05 * t;
    for i in 0..1000 {
        let t = t_of(i);
        on.push_dp(t, dp(ramp(t))).unwrap();
        off.push_dp(t, dp(ramp(t))).unwrap();
    }
    let lag = 0.19; // (1 - 0.05) / 0.05 samples at 100 Hz
    assert!((on.timestamp_shift() - lag).abs() < 1e-12);
    assert_eq!(off.timestamp_shift(), 0.0);
    let t_k = t_of(999);
    let (mut a, mut b) = ([0.0; N + 1], [0.0; N + 1]);
    assert!(on.preview(t_k, TS, &mut a).is_good());
    assert!(off.preview(t_k, TS, &mut b).is_good());
    let tau = on.tau();
    assert!((tau - off.tau()).abs() < 1e-12 && tau > lag + 0.1, "tau = {tau}");
    let mut checked = 0;
    for j in 0..=N {
        let q = t_k + j as f64 * TS - tau;
        if q > t_k - lag || j as f64 * TS >= tau {
            break; // beyond the newest compensated sample: held
        }
        // With compensation the preview is the true wind at the query time; without, it is
        // late by the EMA's lag.
        assert!((a[j] - ramp(q)).abs() < 1e-9, "stage {j}: {} vs {}", a[j], ramp(q));
        assert!((b[j] - ramp(q - lag)).abs() < 1e-9, "stage {j}: {} vs {}", b[j], ramp(q - lag));
        checked += 1;
    }
    assert!(checked >= 3, "{checked}");
}

#[test]
fn wind_push_source_is_the_mavlink_seam() {
    let mut p = Pipeline::new(config()).unwrap();
    let mut src = PushSource::with_capacity(64);
    for i in 0..50 {
        src.push_press_diff_hpa(t_of(i), dp(wind(4.0, t_of(i))) / 100.0);
    }
    assert_eq!(p.drain(&mut src, 0.5), 50);
    assert_eq!(p.stats().accepted, 50);
    assert!(src.is_empty());
    let e = p.last_estimate().unwrap();
    assert!((e.v_raw - wind(4.0, t_of(49))).abs() < 1e-9);
}

#[test]
fn wind_bad_configs_are_refused_with_the_field_named() {
    let mut cfg = config();
    cfg.pitot.ema_alpha = 0.0;
    let e = Pipeline::new(cfg).unwrap_err();
    assert_eq!(e.field, "ema_alpha");
    let mut cfg = config();
    cfg.pitot.cp_value.pop();
    assert!(Pipeline::new(cfg).unwrap_err().to_string().contains("cp"));
    let mut cfg = config();
    cfg.pitot.max_gap = f64::NAN;
    assert_eq!(Pipeline::new(cfg).unwrap_err().field, "max_gap");
}

#[test]
fn wind_reject_reason_indices_follow_all() {
    for (i, r) in RejectReason::ALL.iter().enumerate() {
        assert_eq!(r.index(), i, "{r:?}");
    }
}
