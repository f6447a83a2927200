//! The controller's fallback and recovery, the split RTI and the setters, on the nominal closed
//! loop (plant: the reference RK4 of the model the solver was generated from).
use mpc_generated::generated::{GRAVITY, RK4_SUBSTEPS, TS};
use mpc_generated::{N, NU, NX, Params, Status};
use windmpc_baselines::reference::rk4_step;
use windmpc_runtime::control::*;

const WIND: [f64; N + 1] = [4.0; N + 1];

fn plant(x: &[f64; NX], u: &[f64; NU], params: &Params) -> [f64; NX] {
    rk4_step(x, u, WIND[0], params, GRAVITY, TS, RK4_SUBSTEPS)
}

/// A controller flown `steps` good steps from 1 m off the reference; the state reached.
fn flown(steps: usize) -> (Controller, [f64; NX]) {
    let params = mpc_generated::DEFAULT_PARAMS;
    let mut controller = Controller::new(params, [0.0; NX]);
    let mut x = [0.0; NX];
    x[0] = 1.0;
    for _ in 0..steps {
        let out = controller.step(&x, &WIND);
        assert!(!out.fallback, "{out:?}");
        x = plant(&x, &out.u, &params);
    }
    (controller, x)
}

#[test]
fn failed_steps_fly_the_shifted_plan_then_hand_over_and_a_good_step_recovers() {
    let (mut controller, mut x) = flown(20);
    controller.set_max_fallback_steps(4);
    let params = *controller.solver().params();
    let plan = *controller.solver().inputs();
    let mut nan = x;
    nan[2] = f64::NAN;
    for k in 1..=4 {
        let out = controller.step(&nan, &WIND);
        assert!(out.fallback && !out.hand_over, "failure {k}: {out:?}");
        assert_eq!(out.report.status, Status::NonFiniteInput);
        assert_eq!(out.u, plan[k], "failure {k} flies the plan's input for now");
        assert_eq!(out.consecutive_failures, k);
        x = plant(&x, &out.u, &params);
    }
    let out = controller.step(&nan, &WIND);
    assert!(out.fallback && out.hand_over, "the fifth failure in a row hands over: {out:?}");
    assert_eq!(out.u, mpc_generated::u_hover(&params));
    // The estimate is back: the MPC recovers at once, from where the plan flew the vehicle.
    let out = controller.step(&x, &WIND);
    assert!(!out.fallback && !out.hand_over && out.consecutive_failures == 0, "{out:?}");
    assert_eq!(controller.failures(), 5);
    for _ in 0..60 {
        let out = controller.step(&x, &WIND);
        assert!(!out.fallback);
        x = plant(&x, &out.u, &params);
    }
    assert!(x[0].abs() < 0.2 && x[2].abs() < 0.2, "holds the reference after recovering: {x:?}");
}

#[test]
fn a_failure_before_any_good_step_hands_over() {
    let mut controller = Controller::new(mpc_generated::DEFAULT_PARAMS, [0.0; NX]);
    let out = controller.step(&[f64::NAN; NX], &WIND);
    assert!(out.fallback && out.hand_over, "{out:?}");
}

#[test]
fn a_qp_iteration_cap_is_a_failure_that_the_plan_covers() {
    let (mut controller, x) = flown(5);
    let plan = *controller.solver().inputs();
    // Far off the reference, one working-set change cannot finish the QP.
    let mut far = x;
    far[0] = 6.0;
    far[6] = 0.5;
    controller.solver_mut().set_max_qp_iterations(1);
    let out = controller.step(&far, &WIND);
    assert_eq!(out.report.status, Status::QpMaxIterations, "{out:?}");
    assert_eq!(out.u, plan[1]);
    controller.solver_mut().set_max_qp_iterations(200);
    assert!(!controller.step(&far, &WIND).fallback);
}

#[test]
fn feedback_then_prepare_equals_step() {
    let params = mpc_generated::DEFAULT_PARAMS;
    let (mut split, mut whole) = (Controller::new(params, [0.0; NX]), Controller::new(params, [0.0; NX]));
    let mut x = [0.0; NX];
    x[0] = 1.0;
    split.prepare(&WIND).expect("finite preview");
    for k in 0..60 {
        let a = split.feedback(&x);
        let b = whole.step(&x, &WIND);
        assert_eq!(a.u, b.u, "step {k}");
        split.prepare(&WIND).expect("finite preview");
        x = plant(&x, &a.u, &params);
    }
    // A NaN preview is refused and the next feedback uses the last good one.
    let mut bad = WIND;
    bad[3] = f64::NAN;
    assert_eq!(split.prepare(&bad), Err(Status::NonFiniteInput));
    assert_eq!(split.feedback(&x).u, whole.step(&x, &WIND).u);
}

#[test]
fn setters_change_the_mass_and_the_rate_limits_at_run_time() {
    let (mut controller, x) = flown(10);
    let old = *controller.solver().bounds();
    let mut heavier = *controller.solver().params();
    heavier.mass += 0.041; // one more metre of boom
    controller.set_params(heavier).expect("valid");
    let ratio = heavier.mass / mpc_generated::DEFAULT_PARAMS.mass;
    assert_eq!(controller.solver().params().mass, heavier.mass);
    assert!((controller.solver().bounds().u_upper[0] - old.u_upper[0] * ratio).abs() < 1e-12);
    assert_eq!(controller.solver().bounds().u_upper[1], old.u_upper[1]);
    controller.set_body_rate_limits([0.5, 0.5, 0.2]).expect("valid");
    let mut far = x;
    far[0] = 5.0;
    let out = controller.step(&far, &WIND);
    assert!(!out.fallback);
    assert!(
        controller
            .solver()
            .inputs()
            .iter()
            .all(|u| u[1].abs().max(u[2].abs()) <= 0.5 + 1e-12 && u[3].abs() <= 0.2 + 1e-12)
    );
    assert!(out.u[2].abs() > 0.49, "the new pitch-rate limit is active far off the reference: {:?}", out.u);
    // Invalid values are refused and change nothing.
    let bounds = *controller.solver().bounds();
    assert_eq!(controller.set_body_rate_limits([-1.0, 0.5, 0.2]), Err(Status::InvalidBounds));
    assert_eq!(controller.set_body_rate_limits([f64::NAN, 0.5, 0.2]), Err(Status::NonFiniteInput));
    let mut bad = heavier;
    bad.mass = -1.0;
    assert_eq!(controller.set_params(bad), Err(Status::NonFiniteInput));
    assert_eq!(*controller.solver().bounds(), bounds);
    assert_eq!(controller.solver().params().mass, heavier.mass);
}
