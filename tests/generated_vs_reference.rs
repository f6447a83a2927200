//! The generated solver against the hand-written, runtime-sized reference (`windmpc_baselines::reference`)
//! on the built model (`generated::MODEL_PATH`): the RK4 step, the Jacobians, and the full SQP's u0.
use mpc_generated::generated::{BOUNDED_STATES, GRAVITY, MODEL_PATH, RK4_SUBSTEPS, TS, dynamics, dynamics_jac};
use mpc_generated::{N, NU, NX, Solver, SqpOptions, Status};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use windmpc_baselines::reference::{OcpSpec, ReferenceSqp, rk4_jacobians, rk4_step};
use windmpc_model::Model;
use windmpc_suite::random_flight_point;

#[test]
fn generated_rk4_equals_the_hand_written_rk4() {
    let mut rng = StdRng::seed_from_u64(5);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let (x, u, w, p) = random_flight_point(&mut rng);
        let got = dynamics(&x, &u, w, &p);
        let want = rk4_step(&x, &u, w, &p, GRAVITY, TS, RK4_SUBSTEPS);
        for i in 0..NX {
            let err = (got[i] - want[i]).abs() / want[i].abs().max(1.0);
            worst = worst.max(err);
            assert!(err < 1e-12, "state {i}: generated {} vs reference {} at x {x:?} u {u:?} w {w}", got[i], want[i]);
        }
    }
    eprintln!("worst relative difference of the RK4 step: {worst:.1e} (asserted < 1e-12 at every point)");
}

#[test]
fn generated_jacobians_equal_dual_number_jacobians() {
    let mut rng = StdRng::seed_from_u64(6);
    for _ in 0..300 {
        let (x, u, w, p) = random_flight_point(&mut rng);
        let (mut a, mut b) = ([[0.0; NX]; NX], [[0.0; NU]; NX]);
        dynamics_jac(&x, &u, w, &p, &mut a, &mut b);
        let (_, ra, rb) = rk4_jacobians(&x, &u, w, &p, GRAVITY, TS, RK4_SUBSTEPS);
        for i in 0..NX {
            for j in 0..NX {
                assert!(
                    (a[i][j] - ra[i][j]).abs() < 1e-11 * ra[i][j].abs().max(1.0),
                    "A[{i}][{j}]: {} vs {}",
                    a[i][j],
                    ra[i][j]
                );
            }
            for j in 0..NU {
                assert!(
                    (b[i][j] - rb[i][j]).abs() < 1e-11 * rb[i][j].abs().max(1.0),
                    "B[{i}][{j}]: {} vs {}",
                    b[i][j],
                    rb[i][j]
                );
            }
        }
    }
}

fn default_spec() -> OcpSpec {
    let model = Model::load(MODEL_PATH).unwrap();
    OcpSpec::from_model(&model)
}

/// Varied states and previews, from gentle to ones where rate and tilt bounds are active.
fn cases() -> Vec<([f64; NX], [f64; N + 1])> {
    let mut rng = StdRng::seed_from_u64(9);
    let mut out = Vec::new();
    for k in 0..12 {
        let severity = k as f64 / 11.0;
        let mut x0 = [0.0; NX];
        x0[0] = rng.random_range(-2.0..2.0) * severity;
        x0[1] = rng.random_range(-1.0..1.0) * severity;
        x0[2] = rng.random_range(-0.5..0.5);
        x0[3] = rng.random_range(-1.0..1.0);
        x0[6] = rng.random_range(-0.2..0.2);
        x0[7] = rng.random_range(-0.2..0.2);
        x0[8] = rng.random_range(-0.3..0.3);
        let mean = 1.0 + 9.0 * severity;
        let (amp, freq) = (rng.random_range(0.0..3.0), rng.random_range(0.3..3.0));
        let wind = std::array::from_fn(|j| mean + amp * (freq * j as f64 * TS).sin());
        out.push((x0, wind));
    }
    // Hard cases: far off the reference in strong wind, near the tilt bound, yawed.
    let strong: [f64; N + 1] = std::array::from_fn(|j| 11.0 + 2.0 * (2.0 * j as f64 * TS).sin());
    out.push(([-3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], strong));
    out.push(([2.5, 1.5, 0.5, -2.0, -1.0, 0.0, 0.5, -0.5, 0.2], strong));
    out.push(([0.0, 0.0, 0.0, -3.0, 3.0, 1.0, 0.55, 0.55, -0.4], [2.0; N + 1]));
    out
}

#[test]
fn full_sqp_matches_the_reference_sqp() {
    let spec = default_spec();
    let mut reference = ReferenceSqp::new(spec);
    let mut solver = Solver::new(mpc_generated::DEFAULT_PARAMS);
    let xref = [0.0; NX];
    let (mut active_cases, mut worst_u0) = (0, 0.0f64);
    for (x0, wind) in cases() {
        let ours = solver.solve(&x0, &wind, &xref, &SqpOptions::default());
        assert_eq!(ours.status, Status::Converged, "x0 {x0:?}: {ours:?}");
        let theirs = reference.solve(&x0, &wind, &xref, 1e-10, 50).unwrap();
        assert!(theirs.converged);
        let u0 = solver.u0();
        for r in 0..NU {
            worst_u0 = worst_u0.max((u0[r] - theirs.u0[r]).abs());
            assert!((u0[r] - theirs.u0[r]).abs() < 1e-6, "x0 {x0:?}: u0 {u0:?} vs reference {:?}", theirs.u0);
        }
        assert!((ours.cost - theirs.cost).abs() < 1e-6 * theirs.cost.max(1.0), "cost {} vs {}", ours.cost, theirs.cost);
        let bounds = solver.bounds();
        let at_bound = solver.inputs().iter().any(|u| {
            (0..NU).any(|r| (u[r] - bounds.u_upper[r]).abs() < 1e-7 || (u[r] - bounds.u_lower[r]).abs() < 1e-7)
        }) || solver.states()[1..].iter().any(|x| {
            BOUNDED_STATES
                .iter()
                .enumerate()
                .any(|(b, &s)| (x[s] - bounds.x_upper[b]).abs() < 1e-7 || (x[s] - bounds.x_lower[b]).abs() < 1e-7)
        });
        active_cases += usize::from(at_bound);
    }
    assert!(active_cases >= 2, "the cases must exercise active bounds ({active_cases} did)");
    eprintln!(
        "{MODEL_PATH}: worst |u0 - reference u0| = {worst_u0:.1e} (asserted < 1e-6), {active_cases} cases at a bound"
    );
}
