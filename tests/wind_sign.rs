//! One wind sign, end to end: `w` is the headwind along the boom (positive when air flows into
//! the probe, which faces body +x), and the model's wind vector is `v^w = -w Rz(psi) e1`. A
//! headwind pushes the vehicle away from its probe, so the MPC must lean into it: its thrust
//! gains a component toward the probe, which in FRD means pitching nose-down first. With the
//! old sign (`v^w = +w Rz(psi) e1`) every assertion here flips.
use mpc_generated::generated::dynamics;
use mpc_generated::{N, NX, Solver, SqpOptions};

fn solve_at_hover(wind: f64, psi: f64) -> Solver {
    let params = mpc_generated::DEFAULT_PARAMS;
    let mut solver = Solver::new(params);
    let mut x0 = [0.0; NX];
    x0[8] = psi;
    let mut xref = [0.0; NX];
    xref[8] = psi;
    let report = solver.solve(&x0, &[wind; N + 1], &xref, &SqpOptions::default());
    assert!(report.status.is_usable(), "{report:?}");
    solver
}

#[test]
fn a_headwind_pushes_the_vehicle_away_from_its_probe() {
    // The plant side of the sign: at rest, level, facing +x, a 4 m/s headwind accelerates the
    // vehicle toward -x (away from the probe), and by symmetry nothing else moves sideways.
    let p = mpc_generated::DEFAULT_PARAMS;
    let u = mpc_generated::u_hover(&p);
    let next = dynamics(&[0.0; NX], &u, 4.0, &p);
    assert!(next[3] < -1e-3, "vx after one interval: {} (expected < 0)", next[3]);
    assert!(next[4].abs() < 1e-12, "vy: {}", next[4]);
    // Heading +y (psi = pi/2): the probe faces +y, the headwind pushes toward -y.
    let mut x = [0.0; NX];
    x[8] = std::f64::consts::FRAC_PI_2;
    let next = dynamics(&x, &u, 4.0, &p);
    assert!(next[4] < -1e-3 && next[3].abs() < 1e-9, "v after one interval: {:?}", &next[3..5]);
}

#[test]
fn the_mpc_leans_into_a_headwind_preview() {
    let solver = solve_at_hover(4.0, 0.0);
    let u0 = solver.u0();
    // FRD: a nose-down pitch is a negative pitch rate, then a negative theta.
    assert!(u0[2] < -0.05, "first pitch rate {} rad/s: expected nose-down (< -0.05)", u0[2]);
    let theta_1 = solver.states()[1][7];
    assert!(theta_1 < 0.0, "theta at stage 1: {theta_1}");
    // The thrust vector -T R e3 gains a +x (toward the probe) component over the horizon.
    let x_mid = solver.states()[N / 2];
    let (phi, theta) = (x_mid[6], x_mid[7]);
    let thrust_x = -(phi.cos() * theta.sin());
    assert!(thrust_x > 0.0, "thrust direction x at stage N/2: {thrust_x}");
    // Roll stays level: the wind is along the boom.
    assert!(u0[1].abs() < 1e-9, "roll rate {}", u0[1]);
}

#[test]
fn a_tailwind_preview_leans_the_other_way() {
    let solver = solve_at_hover(-4.0, 0.0);
    assert!(solver.u0()[2] > 0.05, "first pitch rate {}: expected nose-up", solver.u0()[2]);
}
