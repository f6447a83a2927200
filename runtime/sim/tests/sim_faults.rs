//! Faults in the simulated closed loop (`windmpc_sim::faults`): the spec parser's answers, and
//! that each fault has its defined effect on a short hover in a steady 4 m/s headwind (the
//! controller degrades to the zero preview, flies the shifted solution, re-anchors or hands
//! over to PX4's cascade), with the same seed giving the same run.
use mpc_generated::generated::TS;
use windmpc_model::Model;
use windmpc_runtime::control::fallback::DEFAULT_MAX_FALLBACK_STEPS;
use windmpc_runtime::mavlink::flight::config::{Control, Telemetry};
use windmpc_sim::closed_loop::{ControllerKind, RunConfig, RunResult, Site, run};
use windmpc_sim::faults::{Fault, FaultKind};
use windmpc_sim::vehicle::BoomConfig;
use windmpc_sim::wind_field::Steady;

/// s, the run's settle and evaluation window; the faults start at `START`.
const SETTLE: f64 = 4.0;
const WINDOW: f64 = 5.0;
const START: f64 = 5.0;

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn fly(model: &Model, c: ControllerKind, faults: &[&str]) -> RunResult {
    let mut cfg = RunConfig::new(c, BoomConfig { length: 1.0, counterweighted: true }, WINDOW, 7, Site::Simulation);
    cfg.settle = SETTLE;
    cfg.trace = true;
    cfg.faults = faults.iter().map(|s| s.parse().unwrap()).collect();
    run(model, &Steady { velocity: [-4.0, 0.0, 0.0] }, &cfg).unwrap()
}

fn err(spec: &str) -> String {
    spec.parse::<Fault>().unwrap_err()
}

#[test]
fn specs_parse_and_bad_ones_name_the_fault_and_the_parameter() {
    let f: Fault = "solver-overrun:start=3,every=1".parse().unwrap();
    assert_eq!((f.kind, f.start(), f.get("every"), f.get("duration")), (FaultKind::SolverOverrun, 3.0, 1.0, 5.0));
    assert_eq!(f.spec(), "solver-overrun:start=3,duration=5,every=1");
    let f: Fault = " ekf-reset : dyaw = -10 , dx=0.25 ".parse().unwrap();
    assert_eq!((f.get("dx"), f.get("dyaw")), (0.25, -10.0));

    let e = err("pitot-drop");
    assert!(e.contains("unknown fault `pitot-drop`") && e.contains("pitot-dropout"), "{e}");
    let e = err("pitot-dropout:dp=3");
    assert!(e.contains("pitot-dropout has no parameter `dp`") && e.contains("start, duration"), "{e}");
    let e = err("state-delay:delay=abc");
    assert!(e.contains("state-delay: delay = `abc` is not a number"), "{e}");
    let e = err("state-loss:duration=-1");
    assert!(e.contains("state-loss: duration = -1 must be finite and at least 0 s"), "{e}");
    let e = err("solver-overrun:every=1.5");
    assert!(e.contains("solver-overrun: every = 1.5 must be a whole number"), "{e}");
    let e = err("pitot-nan:start");
    assert!(e.contains("pitot-nan: parameter `start` needs a value"), "{e}");
    let e = err("pitot-stuck:start=1,start=2");
    assert!(e.contains("pitot-stuck: parameter `start` given twice"), "{e}");
    let e = err("pitot-spikes:every=inf");
    assert!(e.contains("pitot-spikes: every = inf must be finite"), "{e}");
}

#[test]
fn pitot_faults_degrade_the_aware_preview_to_zero_and_fly_on() {
    let m = model();
    let none = fly(&m, ControllerKind::Aware, &[]);
    assert!(none.lost.is_none());
    // Long enough for the stuck detector (stuck_window) and the staleness rule (max_gap).
    let duration = m.pitot.stuck_window + 2.0;
    for name in ["pitot-dropout", "pitot-stuck", "pitot-nan"] {
        let r = fly(&m, ControllerKind::Aware, &[&format!("{name}:start={START},duration={duration}")]);
        assert!(r.lost.is_none(), "{name}");
        assert!(r.faults.pitot_samples > 0, "{name}");
        // The preview is degraded (zero) for most of the fault: more than the periods of the
        // fault less the stuck window.
        let periods = ((duration - m.pitot.stuck_window) / TS) as usize;
        assert!(r.degraded_previews >= none.degraded_previews + periods, "{name}: {} degraded", r.degraded_previews);
        assert_eq!(r.fallbacks, 0, "{name}: a pitot fault is not a solver failure");
        let zero = r
            .trace
            .iter()
            .filter(|row| row.t > START + duration - 1.0 && row.t < START + duration)
            .all(|row| row.preview0 == 0.0);
        assert!(zero, "{name}: the zero preview is flown");
    }
    // The wind-unaware MPC reads no pipeline: the same run.
    let unaware = fly(&m, ControllerKind::Unaware, &[]);
    let faulted = fly(&m, ControllerKind::Unaware, &["pitot-dropout:start=5,duration=2"]);
    assert_eq!((faulted.rmse, faulted.degraded_previews), (unaware.rmse, unaware.degraded_previews));
}

#[test]
fn pitot_spikes_in_range_reach_the_preview_and_out_of_range_ones_do_not() {
    let m = model();
    let none = fly(&m, ControllerKind::Aware, &[]);
    let max_w0 = |r: &RunResult| r.trace.iter().map(|row| row.preview0).fold(f64::MIN, f64::max);
    let spiked = fly(&m, ControllerKind::Aware, &["pitot-spikes:start=5,duration=2,every=0.5,dp=300"]);
    assert!(spiked.faults.pitot_samples >= 4, "{:?}", spiked.faults);
    assert!(max_w0(&spiked) > max_w0(&none) + 0.5, "{} vs {}", max_w0(&spiked), max_w0(&none));
    assert_eq!(spiked.degraded_previews, none.degraded_previews, "accepted, not degraded");
    // Beyond the sensor's range (the count saturates): rejected, the preview never sees it.
    let beyond = fly(&m, ControllerKind::Aware, &["pitot-spikes:start=5,duration=2,every=0.5,dp=10000"]);
    assert!(max_w0(&beyond) < max_w0(&none) + 0.1, "{} vs {}", max_w0(&beyond), max_w0(&none));
}

#[test]
fn a_lost_state_is_never_stepped_on_stale_and_hands_over_to_px4() {
    let m = model();
    let timeout = Telemetry::default().state_timeout;
    let r = fly(&m, ControllerKind::Aware, &["state-loss:start=5,duration=3"]);
    let f = r.faults;
    assert!(f.held_states > 0 && f.stale_states > 0, "{f:?}");
    // Every stale period is a failed step (a NaN state: the shifted solution, then hand-over).
    assert!(r.fallbacks >= f.stale_states, "{} fallbacks, {} stale", r.fallbacks, f.stale_states);
    assert_eq!(f.stale_states, DEFAULT_MAX_FALLBACK_STEPS + 1, "stale until the hand-over, then the MPC stops");
    let t = f.handed_over.expect("a hand-over");
    let earliest = START + timeout;
    let latest = earliest + (DEFAULT_MAX_FALLBACK_STEPS as f64 + 2.0) * TS;
    assert!(t > earliest && t < latest, "hand-over at {t}, expected in ({earliest}, {latest})");
    // PX4 holds: the run is not lost, and the vehicle stays near where it was.
    assert!(r.lost.is_none(), "{:?}", r.lost);
    let last = r.trace.last().unwrap();
    assert!(last.position.iter().all(|p| p.abs() < 1.0), "{:?}", last.position);
}

#[test]
fn a_delayed_state_is_flown_late_under_the_timeout_and_is_stale_over_it() {
    let m = model();
    let timeout = Telemetry::default().state_timeout;
    let late = fly(&m, ControllerKind::Aware, &[&format!("state-delay:start=5,duration=2,delay={}", 0.5 * timeout)]);
    assert!(late.faults.held_states > 0 && late.faults.stale_states == 0, "{:?}", late.faults);
    assert_eq!((late.fallbacks, late.faults.handed_over), (0, None));
    let stale = fly(&m, ControllerKind::Aware, &[&format!("state-delay:start=5,duration=2,delay={}", 2.0 * timeout)]);
    assert!(stale.faults.stale_states > 0 && stale.fallbacks >= stale.faults.stale_states, "{:?}", stale.faults);
    assert!(stale.faults.handed_over.is_some());
}

#[test]
fn a_counted_ekf_reset_is_re_anchored_and_an_uncounted_one_only_over_the_jump_threshold() {
    let m = model();
    let none = fly(&m, ControllerKind::Aware, &[]);
    let final_x = |r: &RunResult| r.trace.last().unwrap().position[0];
    let big = fly(&m, ControllerKind::Aware, &["ekf-reset:start=5,dx=1"]);
    assert_eq!(big.faults.reanchors, 1);
    assert!((final_x(&big) - final_x(&none)).abs() < 0.1, "re-anchored: {} vs {}", final_x(&big), final_x(&none));
    assert_eq!((big.fallbacks, big.faults.handed_over), (0, None));
    // A small reset that the estimator counts (PX4's ODOMETRY) is re-anchored too.
    let counted = fly(&m, ControllerKind::Aware, &["ekf-reset:start=5,dx=0.3"]);
    assert_eq!(counted.faults.reanchors, 1);
    assert!((final_x(&counted) - final_x(&none)).abs() < 0.1, "{} vs {}", final_x(&counted), final_x(&none));
    // Without a counter, under RESET_JUMP_M the jump is not a reset: the MPC flies the vehicle
    // 0.3 m the other way.
    let small = fly(&m, ControllerKind::Aware, &["ekf-reset:start=5,dx=0.3,counted=0"]);
    assert_eq!(small.faults.reanchors, 0);
    assert!(final_x(&small) < final_x(&none) - 0.2, "{} vs {}", final_x(&small), final_x(&none));
    let big = fly(&m, ControllerKind::Aware, &["ekf-reset:start=5,dx=1,counted=0"]);
    assert_eq!(big.faults.reanchors, 1, "an uncounted jump over RESET_JUMP_M is a reset");
}

#[test]
fn a_solver_overrun_flies_the_shifted_solution_and_cuts_in_a_row_hand_over() {
    let m = model();
    let r = fly(&m, ControllerKind::Aware, &["solver-overrun:start=5,duration=2,every=2"]);
    assert!(r.faults.overruns > 0);
    assert_eq!(r.fallbacks, r.faults.overruns, "every cut step is a fallback, no other step fails");
    assert_eq!(r.faults.handed_over, None, "one cut in a row never hands over");
    assert!(r.lost.is_none());
    let r = fly(&m, ControllerKind::Aware, &["solver-overrun:start=5,duration=2,every=1"]);
    let misses = Control::default().max_deadline_misses as usize;
    assert_eq!(r.faults.overruns, misses, "cut until the deadline rule hands over");
    let t = r.faults.handed_over.expect("a hand-over");
    assert!(t >= START && t < START + (misses as f64 + 1.0) * TS, "{t}");
    assert!(r.lost.is_none());
}

#[test]
fn the_same_seed_and_faults_give_the_same_run_and_no_fault_is_the_plain_run() {
    let m = model();
    let faults = ["pitot-stuck:start=5,duration=2", "solver-overrun:start=6,duration=1", "ekf-reset:start=7,dy=-1"];
    let a = fly(&m, ControllerKind::Aware, &faults);
    let b = fly(&m, ControllerKind::Aware, &faults);
    assert_eq!(a, b);
    assert_ne!(a.rmse, fly(&m, ControllerKind::Aware, &[]).rmse);
    // State faults change nothing for PX4's own cascade (it reads its own estimate).
    assert_eq!(
        fly(&m, ControllerKind::Px4, &["state-loss:start=5,duration=2"]).rmse,
        fly(&m, ControllerKind::Px4, &[]).rmse
    );
}
