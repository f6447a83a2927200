//! The wind pipeline's step path allocates nothing: samples (good, bad, stale, stuck, out of
//! range, backwards, after gaps), source draining and previews, counted by a global allocator.

use mpc_generated::generated::MODEL_PATH;
use std::hint::black_box;
use windmpc_model::{Model, WindEstimator};
use windmpc_runtime::wind::{Attitude, Motion, Pipeline, PipelineConfig, PushSource};
use windmpc_sim::sensor_model::DlvrSensorModel;

#[global_allocator]
static ALLOC: windmpc_suite::CountingAllocator = windmpc_suite::CountingAllocator::new();

#[test]
fn wind_step_path_allocates_nothing() {
    for estimator in [WindEstimator::Ema, WindEstimator::Kalman] {
        step_path_allocates_nothing(estimator);
    }
}

fn step_path_allocates_nothing(estimator: WindEstimator) {
    let model = Model::load(MODEL_PATH).unwrap();
    let mut cfg = PipelineConfig::from_model(&model);
    cfg.pitot.estimator = estimator;
    cfg.pitot.motion_compensation = true;
    cfg.pitot.delay_compensation = true;
    cfg.pitot.buffer_duration = 10.0; // so the run wraps the ring buffer and crosses a reset gap
    cfg.pitot.moving_average_window = 5.0;
    let mut p = Pipeline::new(cfg).unwrap();
    let sensor = DlvrSensorModel::from_model(&model, 1.5);
    let mut src = PushSource::with_capacity(16);
    let mut out = vec![0.0; model.horizon.steps + 1];
    let ts = model.horizon.sample_time;

    let before = ALLOC.allocations();
    assert!(before > 0, "the counting allocator is not installed");
    let mut good = 0usize;
    let mut t = 0.0;
    for i in 0..40_000usize {
        t += 0.01;
        if i == 20_000 {
            t += 30.0; // a gap longer than the buffer: full reset
        }
        let noise = ((i * 7919) % 1000) as f64 / 500.0 - 1.0;
        let att = Attitude { phi: 0.01, theta: 0.3 * (i as f64 * 0.003).sin(), psi: 0.2 };
        p.set_attitude(att);
        p.set_motion(Motion { velocity_ned: [0.3, 0.0, 0.0], body_rates: [0.0, 0.1, 0.0] });
        let r = match i % 500 {
            0 => p.push_dp(t, f64::NAN),
            1 => p.push_dp(t - 1.0, 5.0),
            2 => p.push_dp(t, 1e6),
            3 => p.push_frame(t, &DlvrSensorModel::stale(sensor.frame(4.0, 0.0, noise))),
            4 => p.push_frame(t, &DlvrSensorModel::fault(sensor.frame(4.0, 0.0, noise))),
            5 => {
                src.push_press_diff_hpa(t, 0.098 + noise * 0.01);
                p.drain(&mut src, t);
                Err(windmpc_runtime::wind::RejectReason::SourceError)
            }
            _ if (30_000..30_200).contains(&i) => p.push_dp(t, 9.8), // stuck, then recovers
            _ => {
                p.push_frame(t, &sensor.frame_for_wind(4.0 + (i as f64 * 0.01).sin(), &att, &Motion::default(), noise))
            }
        };
        if r.is_ok() {
            good += 1;
        }
        if i % 3 == 0 {
            black_box(p.preview(t + 0.002, ts, &mut out));
        }
    }
    let allocations = ALLOC.allocations() - before;
    assert_eq!(allocations, 0, "{estimator:?}: the step path allocated {allocations} times");
    assert!(good > 30_000, "{good}");
    assert!(p.stats().resets >= 2, "{:?}", p.stats());
}
