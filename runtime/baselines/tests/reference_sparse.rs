//! The sparse (uncondensed) subproblem against the condensed one: same step, same cost.

// Inside `mod reference` so that `cargo test -p windmpc-baselines reference` selects these tests.
mod reference {
    use windmpc_baselines::reference::{OcpSpec, ReferenceSqp, SubproblemStep, rk4_jacobians, solve_sparse_subproblem};
    use windmpc_model::Model;

    const HOVER: [f64; 9] = [0.0; 9];

    fn default_spec() -> OcpSpec {
        let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
        OcpSpec::from_model(&model)
    }

    /// A state, a wind profile and how many SQP iterations to take before the compared one.
    struct Case {
        name: &'static str,
        x0: [f64; 9],
        wind: fn(usize) -> f64,
        iterations_before: usize,
        /// A rate or tilt bound must be active at the sparse step's new iterate.
        bound_active: bool,
    }

    fn cases() -> Vec<Case> {
        vec![
            Case { name: "hover, 4 m/s, cold", x0: HOVER, wind: |_| 4.0, iterations_before: 0, bound_active: false },
            Case {
                name: "0.5 m off, yawed, 2..8 m/s ramp, after 2 iterations",
                x0: [0.5, -0.3, 0.2, 0.4, 0.0, -0.2, 0.05, -0.1, 0.7],
                wind: |j| 2.0 + 0.2 * j as f64,
                iterations_before: 2,
                bound_active: false,
            },
            Case {
                name: "2.5 m off, 10 m/s, cold",
                x0: [-2.5, -2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                wind: |_| 10.0,
                iterations_before: 0,
                bound_active: true,
            },
            Case {
                name: "2 m off, 10 m/s gusts, after 3 iterations",
                x0: [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                wind: |j| 10.0 + 2.0 * (0.7 * j as f64).sin(),
                iterations_before: 3,
                bound_active: true,
            },
        ]
    }

    fn max_abs_diff<const K: usize>(a: &[[f64; K]], b: &[[f64; K]]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).abs())).fold(0.0, f64::max)
    }

    fn add<const K: usize>(a: &[[f64; K]], b: &[[f64; K]]) -> Vec<[f64; K]> {
        a.iter().zip(b).map(|(a, b)| std::array::from_fn(|k| a[k] + b[k])).collect()
    }

    /// Largest residual of `dx_0 = x0 - xbar_0`, `dx_{j+1} = A_j dx_j + B_j du_j + d_j`.
    fn dynamics_residual(
        spec: &OcpSpec,
        (xbar, ubar): (&[[f64; 9]], &[[f64; 4]]),
        wind: &[f64],
        x0: &[f64; 9],
        step: &SubproblemStep,
    ) -> f64 {
        let (dx, du) = (&step.dx, &step.du);
        assert_eq!((dx.len(), du.len()), (spec.n + 1, spec.n));
        let mut residual = (0..9).map(|s| (dx[0][s] - (x0[s] - xbar[0][s])).abs()).fold(0.0, f64::max);
        for j in 0..spec.n {
            let (next, a, b) =
                rk4_jacobians(&xbar[j], &ubar[j], wind[j], &spec.params, spec.gravity, spec.ts, spec.substeps);
            for r in 0..9 {
                let lin = (0..9).map(|c| a[r][c] * dx[j][c]).sum::<f64>()
                    + (0..4).map(|c| b[r][c] * du[j][c]).sum::<f64>()
                    + next[r]
                    - xbar[j + 1][r];
                residual = residual.max((dx[j + 1][r] - lin).abs());
            }
        }
        residual
    }

    /// Largest bound violation at `(xbar + dx, ubar + du)` and the largest |value| / bound of the
    /// rates and tilts there.
    fn bound_margins(spec: &OcpSpec, x: &[[f64; 9]], u: &[[f64; 4]]) -> (f64, f64) {
        let (lo, hi) = (spec.u_lower(), spec.u_upper());
        let (mut violation, mut activity) = (f64::NEG_INFINITY, 0.0_f64);
        for u in u {
            for k in 0..4 {
                violation = violation.max(lo[k] - u[k]).max(u[k] - hi[k]);
            }
            for k in 1..4 {
                activity = activity.max(u[k].abs() / hi[k]);
            }
        }
        for x in &x[1..] {
            for s in spec.bounded_states() {
                violation = violation.max(spec.x_lower[s] - x[s]).max(x[s] - spec.x_upper[s]);
                activity = activity.max(x[s] / spec.x_upper[s]).max(x[s] / spec.x_lower[s]);
            }
        }
        (violation, activity)
    }

    #[test]
    fn sparse_step_equals_the_condensed_step() {
        let spec = default_spec();
        for case in cases() {
            let wind: Vec<f64> = (0..=spec.n).map(case.wind).collect();
            let mut sqp = ReferenceSqp::new(spec.clone());
            if case.iterations_before > 0 {
                sqp.solve(&case.x0, &wind, &HOVER, 0.0, case.iterations_before).unwrap();
            }
            let sparse = sqp.sparse_subproblem(&case.x0, &wind, &HOVER).unwrap();
            let condensed = sqp.condensed_subproblem(&case.x0, &wind, &HOVER).unwrap();
            let (xbar, ubar) = sqp.guess().map(|g| (g.x.to_vec(), g.u.to_vec())).unwrap();

            // The SQP's own iteration (condense.rs + clarabel_qp) from the same guess.
            let next = sqp.solve_warm(&case.x0, &wind, &HOVER, 0.0, 1).unwrap();
            let du_sqp: Vec<[f64; 4]> =
                next.u.iter().zip(&ubar).map(|(a, b)| std::array::from_fn(|k| a[k] - b[k])).collect();

            let du_diff = max_abs_diff(&sparse.du, &condensed.du);
            let sqp_diff = max_abs_diff(&sparse.du, &du_sqp);
            let dx_diff = max_abs_diff(&sparse.dx, &condensed.dx);
            let residual = dynamics_residual(&spec, (&xbar, &ubar), &wind, &case.x0, &sparse);
            let x_new = add(&xbar, &sparse.dx);
            let u_new = add(&ubar, &sparse.du);
            let exact_cost = spec.cost(&x_new, &u_new, &HOVER);
            let (violation, activity) = bound_margins(&spec, &x_new, &u_new);
            assert!(du_diff < 1e-6, "{}: du differs by {du_diff:e}", case.name);
            assert!(dx_diff < 1e-5, "{}: dx differs by {dx_diff:e}", case.name);
            assert!(sqp_diff < 1e-6, "{}: du differs from the SQP's by {sqp_diff:e}", case.name);
            assert!(residual < 1e-8, "{}: linearized dynamics residual {residual:e}", case.name);
            let scale = exact_cost.abs().max(1.0);
            assert!((sparse.cost - exact_cost).abs() < 1e-7 * scale, "{}: sparse cost", case.name);
            assert!((condensed.cost - exact_cost).abs() < 1e-6 * scale, "{}: condensed cost", case.name);
            assert!(violation <= 1e-7, "{}: bound violated by {violation:e}", case.name);
            if case.bound_active {
                assert!(activity > 1.0 - 1e-6, "{}: no rate or tilt bound active ({activity})", case.name);
            }
        }
    }

    #[test]
    fn bad_guess_lengths_and_values_are_errors() {
        let spec = default_spec();
        let n = spec.n;
        let (xbar, ubar, wind) = (vec![HOVER; n + 1], vec![spec.u_hover(); n], vec![3.0; n + 1]);
        assert!(solve_sparse_subproblem(&spec, &xbar, &ubar[1..], &wind, &HOVER, &HOVER).is_err());
        let mut x0 = HOVER;
        x0[4] = f64::INFINITY;
        assert!(solve_sparse_subproblem(&spec, &xbar, &ubar, &wind, &x0, &HOVER).is_err());
        let mut sqp = ReferenceSqp::new(spec);
        assert!(sqp.sparse_subproblem(&HOVER, &wind[1..], &HOVER).is_err());
        assert!(sqp.guess().is_none(), "a refused call does not cold-start");
        assert!(solve_sparse_subproblem(&sqp.spec().clone(), &xbar, &ubar, &wind, &HOVER, &HOVER).is_ok());
    }
}
