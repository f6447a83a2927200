//! The controller's deadline hooks: a feedback whose QP needs more active-set iterations than
//! the time left allows stops at that cap and the fallback flies (nothing of the cut QP
//! applied); a skipped feedback is a failed step too; the next full step recovers.
use windmpc_runtime::control::Controller;

const NX: usize = mpc_generated::NX;
const N: usize = mpc_generated::N;

/// Hover at the reference for a few steps (a plan to fall back on), then a state 6 m off and
/// falling, which saturates thrust and rates (many working-set changes).
fn controller_with_a_plan() -> (Controller, [f64; NX]) {
    let mut c = Controller::new(mpc_generated::DEFAULT_PARAMS, [0.0; NX]);
    let wind = [0.0; N + 1];
    for _ in 0..5 {
        let out = c.step(&[0.0; NX], &wind);
        assert!(!out.fallback);
        c.prepare(&wind).unwrap();
    }
    let mut far = [0.0; NX];
    far[0] = 6.0;
    far[1] = -6.0;
    far[2] = 3.0;
    far[5] = 4.0;
    (c, far)
}

#[test]
fn a_qp_capped_by_the_time_left_is_cut_and_the_shifted_plan_flown() {
    let (mut c, far) = controller_with_a_plan();
    let full = {
        let (mut c2, _) = controller_with_a_plan();
        c2.feedback_bounded(&far, 200)
    };
    assert!(!full.fallback, "uncapped: {:?}", full.report.status);
    assert!(full.report.qp_iterations > 1, "the far state needs {} iterations", full.report.qp_iterations);
    let cut = c.feedback_bounded(&far, 1);
    assert_eq!(cut.report.status, mpc_generated::Status::QpMaxIterations);
    assert!(cut.fallback && !cut.hand_over && cut.consecutive_failures == 1);
    let skipped = {
        c.prepare(&[0.0; N + 1]).unwrap();
        c.skip()
    };
    assert!(skipped.fallback && !skipped.hand_over && skipped.consecutive_failures == 2);
    c.prepare(&[0.0; N + 1]).unwrap();
    let again = c.feedback_bounded(&far, 200);
    assert!(!again.fallback && again.consecutive_failures == 0, "{:?}", again.report.status);
    eprintln!("far state: {} QP iterations uncapped; capped at 1: cut", full.report.qp_iterations);
}
