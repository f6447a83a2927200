//! The generated `Solver`'s statuses and guarantees, in closed loop on the nominal model (plant:
//! the hand-written RK4 of `windmpc_baselines::reference`, the model the solver was generated from):
//!
//! - recovery from a tilt beyond the bound (the soft state bounds make every QP feasible);
//! - every failing call (NaN state, NaN preview, crossed bounds, a QP iteration cap of 1)
//!   returns its status and leaves the solver as it was: a twin that never saw the failures
//!   stays bit-identical;
//! - `prepare` + `feedback` is `rti_step`;
//! - along both benchmark loops, and from 6 m off the reference, the hard input bounds hold
//!   exactly and the soft state bounds whenever the hard QP was feasible.
use mpc_generated::generated::{BOUNDED_STATES, GRAVITY, RK4_SUBSTEPS, TS};
use mpc_generated::{N, NB, NU, NX, Solver, Status, StepReport};
use windmpc_baselines::nominal::gusts_around;
use windmpc_baselines::reference::rk4_step;
use windmpc_suite::{model_bounded_states, not_applicable};

const PHI: usize = 6;

/// The preview `w(t + j Ts)`, j = 0..N.
fn preview(wind: &impl Fn(f64) -> f64, t: f64) -> [f64; N + 1] {
    std::array::from_fn(|j| wind(t + j as f64 * TS))
}

/// The benchmark loops: (name, x0, mean wind).
fn bench_loops() -> [(&'static str, [f64; NX], f64); 2] {
    let mut behind = [0.0; NX];
    behind[0] = -2.0;
    [("acados-comparable", [0.0; NX], 4.0), ("constrained", behind, 10.0)]
}

/// 6 m behind the reference (downwind).
fn far_behind() -> [f64; NX] {
    let mut x = [0.0; NX];
    x[0] = -6.0;
    x
}

/// The bound of the roll angle, if the model bounds it: (index into `BOUNDED_STATES`).
fn roll_bound() -> Option<usize> {
    BOUNDED_STATES.iter().position(|&s| s == PHI)
}

#[test]
fn recovers_from_a_tilt_beyond_the_bound() {
    let params = mpc_generated::DEFAULT_PARAMS;
    let mut solver = Solver::new(params);
    let bounds = *solver.bounds();
    let mut x = [0.0; NX];
    x[PHI] = 0.8;
    let wind = [4.0; N + 1];
    let mut reports = Vec::new();
    let mut roll = Vec::new();
    for _ in 0..90 {
        let report = solver.rti_step(&x, &wind, &[0.0; NX]);
        assert!(report.status.is_usable(), "step {}: {report:?} at x {x:?}", reports.len());
        reports.push(report);
        x = rk4_step(&x, &solver.u0(), wind[0], &params, GRAVITY, TS, RK4_SUBSTEPS);
        roll.push(x[PHI]);
    }
    eprintln!(
        "from phi = 0.8 rad: first slack {:.4} rad, phi after 1, 2, 3 steps {:.4} {:.4} {:.4}, after 3 s {:.4} rad, \
         |p| {:.3} m",
        reports[0].bound_slack,
        roll[0],
        roll[1],
        roll[2],
        roll[89],
        x[..3].iter().map(|v| v * v).sum::<f64>().sqrt()
    );
    let Some(b) = roll_bound() else {
        assert!(!model_bounded_states().contains(&PHI), "the model file bounds the roll; the solver does not");
        not_applicable("the elastic QP's slack and holding the roll bound", "the model does not bound the roll");
        assert!(roll[89].abs() < 0.1, "roll after 3 s: {}", roll[89]);
        return;
    };
    {
        // Stage 1 cannot come closer to the bound than the roll rate allows in one interval
        // (phi' = wx at theta = 0): the elastic QP relaxes it by about that much, no more.
        let reachable = 0.8 - bounds.u_upper[1] * TS;
        let least_violation = reachable - bounds.x_upper[b];
        assert!(least_violation > 0.0, "the test must start where the hard QP is infeasible");
        assert!(
            (reports[0].bound_slack - least_violation).abs() < 0.01,
            "first step: slack {} rad, least violation {least_violation} rad",
            reports[0].bound_slack
        );
        // The vehicle rolls back at the rate limit and holds the bound from then on.
        let inside = roll.iter().position(|&phi| phi <= bounds.x_upper[b] + 1e-3).expect("reaches the bound");
        assert!(inside <= 3, "roll within the bound after {inside} steps: {roll:?}");
        assert!(roll[inside..].iter().all(|&phi| phi.abs() <= bounds.x_upper[b] + 1e-3), "{roll:?}");
        assert!(reports[inside + 1..].iter().all(|r| r.bound_slack == 0.0), "hard QP feasible again");
    }
    assert!(roll[89].abs() < 0.1, "roll after 3 s: {}", roll[89]);
    assert!(x[..3].iter().all(|p| p.abs() < 0.3), "position after 3 s: {:?}", &x[..3]);
}

fn assert_same_state(failed: &Solver, twin: &Solver, what: &str) {
    assert_eq!(failed.states(), twin.states(), "{what}: the predicted states changed");
    assert_eq!(failed.inputs(), twin.inputs(), "{what}: the inputs changed");
    assert_eq!(failed.active_constraints(), twin.active_constraints(), "{what}: the working set changed");
}

/// Runs `steps` steps from `x0` with two solvers; before each step, `failing` is tried on the
/// first, which must return the expected status and leave it as the twin is. Returns how often
/// the QP iteration cap of 1 failed on a loop step, and how often on a probe far from a warm,
/// non-empty working set.
fn lockstep(x0: [f64; NX], mean_wind: f64, steps: usize) -> (usize, usize) {
    let params = mpc_generated::DEFAULT_PARAMS;
    let wind = gusts_around(mean_wind);
    let (mut failing, mut twin) = (Solver::new(params), Solver::new(params));
    let xref = [0.0; NX];
    let mut x = x0;
    let (mut capped, mut capped_with_members) = (0, 0);
    for k in 0..steps {
        let w = preview(&wind, k as f64 * TS);
        let mut nan_x = x;
        nan_x[3] = f64::NAN;
        let mut nan_w = w;
        nan_w[N / 2] = f64::NAN;
        assert_eq!(failing.rti_step(&nan_x, &w, &xref).status, Status::NonFiniteInput);
        assert_same_state(&failing, &twin, "NaN state");
        assert_eq!(failing.rti_step(&x, &nan_w, &xref).status, Status::NonFiniteInput);
        assert_same_state(&failing, &twin, "NaN preview");
        assert_eq!(failing.prepare(&nan_w, &xref), Err(Status::NonFiniteInput));
        assert_same_state(&failing, &twin, "NaN preview, prepare");
        let mut crossed = *failing.bounds();
        crossed.u_lower[0] = crossed.u_upper[0] + 1.0;
        assert_eq!(failing.set_bounds(crossed), Err(Status::InvalidBounds));
        assert_eq!(failing.bounds(), twin.bounds(), "crossed bounds were taken");

        failing.set_max_qp_iterations(1);
        let members_before = twin.active_constraints();
        if members_before > 0 {
            // A state far from the warm solution needs many working-set changes.
            let mut far = x;
            far[0] += 8.0;
            far[PHI] += 0.4;
            let report = failing.rti_step(&far, &w, &xref);
            if report.status == Status::QpMaxIterations {
                assert_same_state(&failing, &twin, "QP iteration cap, warm working set");
                capped_with_members += 1;
            } else {
                assert!(report.status.is_usable(), "{report:?}");
                failing.reset();
                twin.reset();
            }
        }
        let mut report = failing.rti_step(&x, &w, &xref);
        failing.set_max_qp_iterations(200);
        if report.status == Status::QpMaxIterations {
            assert_same_state(&failing, &twin, "QP iteration cap");
            capped += 1;
            // The split RTI, with a NaN state in between.
            failing.prepare(&w, &xref).expect("finite preview");
            assert_eq!(failing.feedback(&nan_x).status, Status::NonFiniteInput);
            report = failing.feedback(&x);
        }
        let twin_report = twin.rti_step(&x, &w, &xref);
        assert!(report.status.is_usable() && twin_report.status.is_usable(), "step {k}: {report:?} {twin_report:?}");
        assert_eq!(failing.u0(), twin.u0(), "step {k}: the failures changed the next step");
        x = rk4_step(&x, &twin.u0(), wind(k as f64 * TS), &params, GRAVITY, TS, RK4_SUBSTEPS);
    }
    (capped, capped_with_members)
}

#[test]
fn failing_calls_return_their_status_and_leave_the_solver_unchanged() {
    // Far behind the reference in strong wind: rate and thrust bounds are active for a while,
    // so warm working sets are not empty (on any model).
    let (capped, with_members) = lockstep(far_behind(), 10.0, 40);
    // From a tilt beyond the bound: the elastic QP's working set must be restored too.
    let mut tilted = [0.0; NX];
    tilted[PHI] = 0.8;
    let (capped_tilted, _) = lockstep(tilted, 4.0, 20);
    eprintln!(
        "QP iteration cap of 1: {capped} loop steps and {with_members} far-off probes from a warm working set failed, {capped_tilted} tilted"
    );
    assert!(capped >= 1 && with_members >= 1, "the cap must bite with a non-empty working set");
    assert!(capped_tilted >= 1);
}

#[test]
fn prepare_then_feedback_equals_rti_step() {
    let params = mpc_generated::DEFAULT_PARAMS;
    for (name, x0, mean) in bench_loops() {
        let wind = gusts_around(mean);
        let (mut split, mut whole) = (Solver::new(params), Solver::new(params));
        let mut x = x0;
        for k in 0..150 {
            let w = preview(&wind, k as f64 * TS);
            split.prepare(&w, &[0.0; NX]).expect("finite preview");
            let a = split.feedback(&x);
            let b = whole.rti_step(&x, &w, &[0.0; NX]);
            assert_eq!(a, b, "{name}, step {k}");
            assert_eq!(split.inputs(), whole.inputs(), "{name}, step {k}");
            x = rk4_step(&x, &whole.u0(), wind(k as f64 * TS), &params, GRAVITY, TS, RK4_SUBSTEPS);
        }
    }
}

/// Checks the iterate of one step against the bounds; returns whether a state bound was active.
fn check_bounds(solver: &Solver, report: &StepReport, what: &str) -> bool {
    let b = solver.bounds();
    for (j, u) in solver.inputs().iter().enumerate() {
        for r in 0..NU {
            // Exactly up to the rounding of `ubar + (bound - ubar)`.
            let slack = 4.0 * f64::EPSILON * b.u_upper[r].abs().max(b.u_lower[r].abs()).max(1.0);
            assert!(u[r] >= b.u_lower[r] - slack && u[r] <= b.u_upper[r] + slack, "{what}: u_{j}[{r}] = {}", u[r]);
        }
    }
    let mut active = false;
    if report.bound_slack == 0.0 {
        for (s, x) in solver.states().iter().enumerate().skip(1) {
            for bi in 0..NB {
                let v = x[BOUNDED_STATES[bi]];
                assert!(v >= b.x_lower[bi] - 1e-8 && v <= b.x_upper[bi] + 1e-8, "{what}: stage {s}, bound {bi}: {v}");
                active |= v >= b.x_upper[bi] - 1e-8 || v <= b.x_lower[bi] + 1e-8;
            }
        }
    }
    active
}

#[test]
fn bounds_hold_along_the_bench_loops_and_far_off_the_reference() {
    let params = mpc_generated::DEFAULT_PARAMS;
    let far = ("far behind", far_behind(), 10.0);
    for (name, x0, mean) in bench_loops().into_iter().chain([far]) {
        let wind = gusts_around(mean);
        let mut solver = Solver::new(params);
        let mut x = x0;
        let (mut constrained_steps, mut state_bound_steps) = (0, 0);
        for k in 0..600 {
            let w = preview(&wind, k as f64 * TS);
            let report = solver.rti_step(&x, &w, &[0.0; NX]);
            assert!(report.status.is_usable(), "{name}, step {k}: {report:?}");
            assert_eq!(report.bound_slack, 0.0, "{name}, step {k}: the bench loops stay feasible");
            state_bound_steps += usize::from(check_bounds(&solver, &report, &format!("{name}, step {k}")));
            constrained_steps += usize::from(report.active_constraints > 0);
            x = rk4_step(&x, &solver.u0(), wind(k as f64 * TS), &params, GRAVITY, TS, RK4_SUBSTEPS);
        }
        eprintln!("{name}: {constrained_steps} steps with active constraints, {state_bound_steps} at a state bound");
        if name == "far behind" {
            assert!(constrained_steps > 0, "6 m off the reference must activate bounds");
            if NB > 0 {
                assert!(state_bound_steps > 0, "6 m off the reference the tilt must reach its bound");
            } else {
                assert_eq!(state_bound_steps, 0);
                not_applicable("state bounds reached far off the reference", "the model bounds no state");
            }
        }
    }
}
