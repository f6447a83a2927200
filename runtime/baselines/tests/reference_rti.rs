//! Real-time iterations of the reference SQP: cold start, closed loop, tracking of the optimum.

// Inside `mod reference` so that `cargo test -p windmpc-baselines reference` selects these tests.
mod reference {
    use windmpc_baselines::reference::{DEFAULT_TOL, OcpSpec, ReferenceSqp, rk4_step};
    use windmpc_model::Model;

    const HOVER: [f64; 9] = [0.0; 9];

    fn default_spec() -> OcpSpec {
        let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
        OcpSpec::from_model(&model)
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    }

    /// The first RTI step after a cold start (first call or `reset`) is one SQP iteration, unshifted.
    #[test]
    fn first_step_after_a_cold_start_is_one_unshifted_iteration() {
        let spec = default_spec();
        let wind: Vec<f64> = (0..=spec.n).map(|j| 3.0 + 0.1 * j as f64).collect();
        let x0 = [0.5, -0.2, 0.1, 0.0, 0.3, 0.0, 0.05, -0.02, 0.1];
        let one = ReferenceSqp::new(spec.clone()).solve(&x0, &wind, &HOVER, DEFAULT_TOL, 1).unwrap();
        let mut rti = ReferenceSqp::new(spec);
        let first = rti.rti_step(&x0, &wind, &HOVER).unwrap();
        assert_eq!(first.iterations, 1);
        assert_eq!(first.u, one.u);
        let shifted = rti.rti_step(&x0, &wind, &HOVER).unwrap();
        assert!(max_diff(&shifted.u0, &one.u0) > 1e-6, "the second call must shift the guess");
        rti.reset();
        assert_eq!(rti.rti_step(&x0, &wind, &HOVER).unwrap().u, one.u);
    }

    /// Closed loop with the model itself as the plant, constant 4 m/s wind, from hover.
    #[test]
    fn closed_loop_rti_regulates_and_tracks_the_optimum() {
        let spec = default_spec();
        let wind = vec![4.0; spec.n + 1];
        let mut rti = ReferenceSqp::new(spec.clone());
        let mut x = HOVER;
        let mut peak: f64 = 0.0;
        let mut last_u0 = [0.0; 4];
        for _ in 0..60 {
            let step = rti.rti_step(&x, &wind, &HOVER).unwrap();
            last_u0 = step.u0;
            x = rk4_step(&x, &step.u0, wind[0], &spec.params, spec.gravity, spec.ts, spec.substeps);
            peak = peak.max(x[0].abs());
        }
        assert!(peak > 1e-3, "the wind must push the vehicle (peak {peak})");
        assert!(x[0].abs() < 0.5 * peak, "|px| end {} vs peak {peak}", x[0].abs());
        assert!(last_u0.iter().all(|u| u.is_finite()));

        let tracked = rti.rti_step(&x, &wind, &HOVER).unwrap();
        let optimum = ReferenceSqp::new(spec).solve(&x, &wind, &HOVER, DEFAULT_TOL, 30).unwrap();
        assert!(optimum.converged);
        let d = max_diff(&tracked.u0, &optimum.u0);
        assert!(d < 1e-2, "RTI u0 {:?} vs optimum {:?}", tracked.u0, optimum.u0);
    }
}
