//! The closed loop on the indoor fan gust: the gust front reaches the probe before the vehicle,
//! the wind-aware MPC leans into it earlier than the wind-unaware one, and beats the wind-unaware
//! MPC and the PX4 baseline. (That the same seed gives a byte-identical `summary.json` whose
//! figures are the ones `windmpc sim gust` prints is the binary's test, `runtime/cli/tests/sim_cli.rs`.)
use windmpc_model::Model;
use windmpc_sim::closed_loop::{ControllerKind, RunConfig, RunResult, Site, run};
use windmpc_sim::experiments::fields::{BuiltField, FieldSpec, build};
use windmpc_sim::vehicle::BoomConfig;
use windmpc_sim::wind_field::{FanGust, FanGustConfig, FanSetting};

const BOOM: f64 = 1.0;

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn fan(seed: u64) -> BuiltField {
    build(&FieldSpec::FanSetting { fan: FanSetting::High, seed, duration: 20.0 }).unwrap()
}

fn gust_run(model: &Model, field: &BuiltField, c: ControllerKind, seed: u64) -> RunResult {
    let onset = field.onset.unwrap();
    let mut cfg = RunConfig::new(c, BoomConfig { length: BOOM, counterweighted: true }, 8.0, seed, Site::Indoor);
    cfg.settle = onset - 2.0;
    cfg.trace = true;
    run(model, field.field.as_ref(), &cfg).unwrap()
}

/// First trace time at which `f` exceeds `level`.
fn first_above(r: &RunResult, level: f64, f: impl Fn(&windmpc_sim::closed_loop::TraceRow) -> f64) -> f64 {
    r.trace.iter().find(|row| f(row) > level).map_or(f64::INFINITY, |row| row.t)
}

#[test]
fn the_gust_reaches_the_probe_first_and_the_aware_mpc_leans_into_it_earlier() {
    let m = model();
    let field = fan(3);
    let aware = gust_run(&m, &field, ControllerKind::Aware, 3);
    let unaware = gust_run(&m, &field, ControllerKind::Unaware, 3);
    assert!(aware.lost.is_none() && unaware.lost.is_none());
    // The same gust as `fan(3)` (the physical jet): its front, its decay.
    let gust =
        FanGust::new(&FanGustConfig { setting: FanSetting::High, seed: 3, duration: 20.0, ..Default::default() })
            .unwrap();
    let half = 0.5 * gust.plateau_speed();
    let at_probe = first_above(&aware, half * gust.decay(BOOM), |r| r.wind_probe);
    let at_vehicle = first_above(&aware, half, |r| r.wind_vehicle);
    let lead = at_vehicle - at_probe;
    // The starting jet's front travels at half the local centreline speed, which falls beyond
    // the core: it crosses the boom in onset_at(0) - onset_at(L) = 0.40 s, not the L / U =
    // 0.25 s the preview assumes (the trace is sampled at 30 Hz, the probe at 100 Hz: allow two
    // control periods either way; each location's half-plateau is reached at the same point
    // of its ramp).
    let expected = gust.onset_at(0.0) - gust.onset_at(BOOM);
    println!(
        "front at the probe {at_probe:.3} s, at the vehicle {at_vehicle:.3} s, lead {lead:.3} s (front: {expected:.3} s)"
    );
    assert!((lead - expected).abs() < 0.07, "lead {lead} vs {expected}");
    assert!(expected > 1.2 * BOOM / FanSetting::High.nominal_speed(), "the front is slower than the flow: {expected}");
    // Leaning into a headwind is pitching nose-down. Measured: the aware MPC starts 0.07-0.1 s
    // before the unaware one (the 0.25 s preview minus the EMA's 0.19 s group delay at 100 Hz,
    // plus what the rolling max wins back on a rising edge); require one control period.
    let lean = 0.006;
    let aware_lean = first_above(&aware, lean, |r| -r.euler[1]);
    let unaware_lean = first_above(&unaware, lean, |r| -r.euler[1]);
    println!("pitch nose-down beyond {lean} rad: aware at {aware_lean:.3} s, unaware at {unaware_lean:.3} s");
    assert!(aware_lean + mpc_generated::generated::TS < unaware_lean, "aware {aware_lean} vs unaware {unaware_lean}");
}

#[test]
fn on_a_short_gust_run_aware_beats_unaware_and_px4() {
    let m = model();
    let mut rmse = [0.0; 3];
    let runs = 3;
    for seed in 0..runs {
        let field = fan(seed);
        for (i, c) in [ControllerKind::Px4, ControllerKind::Unaware, ControllerKind::Aware].into_iter().enumerate() {
            let r = gust_run(&m, &field, c, seed);
            assert!(r.lost.is_none(), "{c} lost on seed {seed}");
            rmse[i] += r.rmse[0] / runs as f64;
        }
    }
    println!(
        "x RMSE over 8 s from 2 s before onset: px4 {:.4} m, unaware {:.4} m, aware {:.4} m",
        rmse[0], rmse[1], rmse[2]
    );
    // A margin of 20 % on each comparison (measured: aware several times lower).
    assert!(rmse[2] < 0.8 * rmse[1], "aware {} vs unaware {}", rmse[2], rmse[1]);
    assert!(rmse[2] < 0.8 * rmse[0], "aware {} vs px4 {}", rmse[2], rmse[0]);
}
