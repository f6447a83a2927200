//! The reference SQP solved to convergence: optimality, bounds, and errors as values.

// Inside `mod reference` so that `cargo test -p windmpc-baselines reference` selects these tests.
mod reference {
    use windmpc_baselines::reference::{
        DEFAULT_TOL, OcpSpec, ReferenceError, ReferenceSolution, ReferenceSqp, rk4_step,
    };
    use windmpc_model::Model;

    const HOVER: [f64; 9] = [0.0; 9];

    fn default_spec() -> OcpSpec {
        let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
        OcpSpec::from_model(&model)
    }

    /// Largest violation of the input bounds and of the finite state bounds on stages 1..N
    /// (negative when strictly inside), and the largest ratio |value| / bound of the rates and tilts.
    fn bound_margins(spec: &OcpSpec, sol: &ReferenceSolution) -> (f64, f64) {
        let (lo, hi) = (spec.u_lower(), spec.u_upper());
        let mut violation = f64::NEG_INFINITY;
        let mut activity: f64 = 0.0;
        for u in &sol.u {
            for k in 0..4 {
                violation = violation.max(lo[k] - u[k]).max(u[k] - hi[k]);
            }
            for k in 1..4 {
                activity = activity.max(u[k].abs() / hi[k]);
            }
        }
        for x in &sol.x[1..] {
            for s in spec.bounded_states() {
                violation = violation.max(spec.x_lower[s] - x[s]).max(x[s] - spec.x_upper[s]);
                activity = activity.max(x[s] / spec.x_upper[s]).max(x[s] / spec.x_lower[s]);
            }
        }
        (violation, activity)
    }

    /// The solution is a trajectory of the nonlinear model from x0.
    fn assert_dynamically_feasible(spec: &OcpSpec, sol: &ReferenceSolution, x0: &[f64; 9], wind: &[f64]) {
        assert_eq!(sol.x.len(), spec.n + 1);
        assert_eq!(sol.u.len(), spec.n);
        assert_eq!(&sol.x[0], x0);
        for (j, (pair, (u, w))) in sol.x.windows(2).zip(sol.u.iter().zip(wind)).enumerate() {
            let next = rk4_step(&pair[0], u, *w, &spec.params, spec.gravity, spec.ts, spec.substeps);
            let defect = next.iter().zip(&pair[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(defect < 1e-9, "defect {defect:e} at stage {j}");
        }
    }

    /// The single-shooting cost `J(u) = cost(simulate(x0, u), u)`.
    fn shooting_cost(spec: &OcpSpec, x0: &[f64; 9], u: &[[f64; 4]], wind: &[f64]) -> f64 {
        let mut x = vec![*x0];
        for (j, uj) in u.iter().enumerate() {
            x.push(rk4_step(&x[j], uj, wind[j], &spec.params, spec.gravity, spec.ts, spec.substeps));
        }
        spec.cost(&x, u, &HOVER)
    }

    #[test]
    fn hover_with_4_ms_wind_converges_to_a_kkt_point() {
        let spec = default_spec();
        let wind = vec![4.0; spec.n + 1];
        let mut sqp = ReferenceSqp::new(spec.clone());
        let sol = sqp.solve(&HOVER, &wind, &HOVER, DEFAULT_TOL, 20).unwrap();
        assert!(sol.converged && sol.iterations <= 20, "{} iterations", sol.iterations);
        assert_eq!(sol.u0, sol.u[0]);
        assert_dynamically_feasible(&spec, &sol, &HOVER, &wind);
        assert!((sol.cost - shooting_cost(&spec, &HOVER, &sol.u, &wind)).abs() < 1e-9);

        let (violation, activity) = bound_margins(&spec, &sol);
        assert!(violation <= 1e-9, "bound violated by {violation:e}");
        assert!(activity < 0.5, "no bound is near active here ({activity})");
        // No active bound: the gradient of the single-shooting cost vanishes (central differences).
        let h = 1e-6;
        let last = spec.n - 1;
        for (j, k) in [(0, 0), (0, 2), (3, 1), (10, 2), (last, 0), (last, 3)] {
            let (mut up, mut um) = (sol.u.clone(), sol.u.clone());
            up[j][k] += h;
            um[j][k] -= h;
            let grad =
                (shooting_cost(&spec, &HOVER, &up, &wind) - shooting_cost(&spec, &HOVER, &um, &wind)) / (2.0 * h);
            assert!(grad.abs() < 1e-5, "dJ/du[{j}][{k}] = {grad:e}");
        }

        let again = sqp.solve_warm(&HOVER, &wind, &HOVER, DEFAULT_TOL, 20).unwrap();
        assert!(
            again.converged && again.iterations <= 2,
            "re-solve from the solution: {} iterations",
            again.iterations
        );
        assert!(again.u0.iter().zip(&sol.u0).all(|(a, b)| (a - b).abs() < 1e-9));
    }

    #[test]
    fn strong_wind_and_offset_activate_a_bound_that_is_respected() {
        let spec = default_spec();
        let wind = vec![10.0; spec.n + 1];
        let x0 = [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut sqp = ReferenceSqp::new(spec.clone());
        let sol = sqp.solve(&x0, &wind, &HOVER, DEFAULT_TOL, 40).unwrap();
        assert!(sol.converged, "{} iterations", sol.iterations);
        assert_dynamically_feasible(&spec, &sol, &x0, &wind);
        let (violation, activity) = bound_margins(&spec, &sol);
        assert!(violation <= 1e-7, "bound violated by {violation:e}");
        assert!(activity > 1.0 - 1e-6, "no rate or tilt bound is active (largest ratio {activity})");

        let again = sqp.solve_warm(&x0, &wind, &HOVER, DEFAULT_TOL, 40).unwrap();
        assert!(
            again.converged && again.iterations <= 2,
            "re-solve from the solution: {} iterations",
            again.iterations
        );
    }

    #[test]
    fn from_model_reads_the_built_model_file() {
        let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
        let spec = OcpSpec::from_model(&model);
        assert_eq!(
            (spec.n, spec.substeps, spec.ts),
            (model.horizon.steps, model.horizon.rk4_substeps, model.horizon.sample_time)
        );
        assert_eq!(spec.params.mass, model.mpc_mass());
        assert_eq!(spec.params.drag_area, model.drag_area());
        let weight = spec.params.mass * model.environment.gravity;
        let [lo, hi] = model.bounds.thrust_over_weight;
        let [rx, ry, rz] = model.bounds.body_rate_max;
        let close = |a: [f64; 4], b: [f64; 4]| a.iter().zip(&b).all(|(a, b)| (a - b).abs() <= 1e-14 * b.abs().max(1.0));
        assert!(close(spec.u_hover(), [weight, 0.0, 0.0, 0.0]), "{:?}", spec.u_hover());
        assert!(close(spec.u_lower(), [lo * weight, -rx, -ry, -rz]), "{:?}", spec.u_lower());
        assert!(close(spec.u_upper(), [hi * weight, rx, ry, rz]), "{:?}", spec.u_upper());
        assert_eq!(spec.bounded_states(), model.bounded_states());
        assert_eq!((spec.q, spec.r, spec.p), (model.weights.state, model.weights.input, model.weights.terminal));
    }

    #[test]
    fn bad_inputs_are_named_errors() {
        let spec = default_spec();
        let n = spec.n;
        let mut sqp = ReferenceSqp::new(spec.clone());
        let wind = vec![4.0; n + 1];
        let e = sqp.solve(&HOVER, &wind[..n], &HOVER, DEFAULT_TOL, 5).unwrap_err();
        assert_eq!(e, ReferenceError::WrongLength { input: "wind", expected: n + 1, got: n });
        let mut x0 = HOVER;
        x0[4] = f64::NAN;
        let e = sqp.rti_step(&x0, &wind, &HOVER).unwrap_err();
        assert!(matches!(e, ReferenceError::NonFinite { input: "x0", index: 4, .. }), "{e}");
        let mut bad_wind = wind.clone();
        bad_wind[n] = f64::INFINITY;
        let e = sqp.solve(&HOVER, &bad_wind, &HOVER, DEFAULT_TOL, 5).unwrap_err();
        assert!(matches!(e, ReferenceError::NonFinite { input: "wind", index, .. } if index == n), "{e}");
        let e = sqp.solve(&HOVER, &wind, &[f64::NEG_INFINITY; 9], DEFAULT_TOL, 5).unwrap_err();
        assert!(matches!(e, ReferenceError::NonFinite { input: "xref", index: 0, .. }), "{e}");
        let e = sqp.solve(&HOVER, &wind, &HOVER, f64::NAN, 5).unwrap_err();
        assert!(matches!(e, ReferenceError::NonFinite { input: "tol", .. }), "{e}");
        assert!(e.to_string().contains("tol"), "{e}");

        for (broken, field) in [
            (OcpSpec { n: 0, ..spec.clone() }, "n"),
            (OcpSpec { ts: -1.0, ..spec.clone() }, "ts"),
            (OcpSpec { r: [0.1, 0.0, 1.0, 1.0], ..spec.clone() }, "r"),
            (OcpSpec { thrust_over_weight: [2.0, 0.2], ..spec.clone() }, "thrust_over_weight"),
            (OcpSpec { x_lower: [f64::NAN; 9], ..spec.clone() }, "x_lower/x_upper"),
        ] {
            let e = ReferenceSqp::new(broken).solve(&HOVER, &wind[..1], &HOVER, DEFAULT_TOL, 5).unwrap_err();
            assert!(matches!(e, ReferenceError::InvalidSpec { field: f, .. } if f == field), "{field}: {e}");
        }
    }

    #[test]
    fn zero_iterations_return_the_cold_start() {
        let spec = default_spec();
        let wind = vec![4.0; spec.n + 1];
        let x0 = [1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0];
        let sol = ReferenceSqp::new(spec.clone()).solve(&x0, &wind, &HOVER, DEFAULT_TOL, 0).unwrap();
        assert!(!sol.converged && sol.iterations == 0);
        assert!(sol.x.iter().all(|x| x == &x0));
        assert!(sol.u.iter().all(|u| u == &spec.u_hover()));
    }
}
