//! The clarabel-backed dense QP: analytic solutions, equality rows, and errors as values.

// Inside `mod reference` so that `cargo test -p windmpc-baselines reference` selects these tests.
mod reference {
    use nalgebra::DMatrix;
    use windmpc_baselines::reference::{ReferenceError, solve_dense_qp};

    const INF: f64 = f64::INFINITY;

    /// `min |z - a|^2` (H = 2I, g = -2a) with a = (2, 1, -1), `z0 <= 1` (active box),
    /// `z1 + z2 >= 1` (active row), `z0 - z2 <= 10` and `|z2| <= 5` (inactive).
    /// Solution: z0 = 1, (z1, z2) = projection of (1, -1) on z1 + z2 = 1 = (1.5, -0.5).
    #[test]
    fn active_box_and_active_row_give_the_analytic_solution() {
        let h = DMatrix::identity(3, 3) * 2.0;
        let g = [-4.0, -2.0, 2.0];
        let c = DMatrix::from_row_slice(2, 3, &[0.0, 1.0, 1.0, 1.0, 0.0, -1.0]);
        let sol =
            solve_dense_qp(&h, &g, &[-INF, -INF, -5.0], &[1.0, INF, 5.0], &c, &[1.0, -INF], &[INF, 10.0]).unwrap();
        let want = [1.0, 1.5, -0.5];
        for (z, w) in sol.z.iter().zip(want) {
            assert!((z - w).abs() < 1e-8, "{:?} vs {want:?}", sol.z);
        }
        assert_eq!(sol.status, "Solved");
        assert!(sol.iterations > 0);
    }

    /// Non-diagonal H, no rows: `min 1/2 z'Hz + g'z` with the unconstrained minimizer outside the box
    /// in z1 only. H = [[2, 1], [1, 2]], g = (-1, -8): z1 = 3 (active ub), z0 = (1 - 3)/2 = -1.
    #[test]
    fn coupled_hessian_with_one_active_bound_and_no_rows() {
        let h = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let none = DMatrix::zeros(0, 2);
        let sol = solve_dense_qp(&h, &[-1.0, -8.0], &[-INF, -INF], &[INF, 3.0], &none, &[], &[]).unwrap();
        assert!((sol.z[0] + 1.0).abs() < 1e-8 && (sol.z[1] - 3.0).abs() < 1e-8, "{:?}", sol.z);
    }

    /// Equal bounds become an equality row: z0 = 0.25 exactly, z1 free: z1 = -(0.25 + g1) / 2.
    #[test]
    fn equal_bounds_are_an_equality() {
        let h = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let sol = solve_dense_qp(&h, &[5.0, 1.0], &[-INF, -INF], &[INF, INF], &c, &[0.25], &[0.25]).unwrap();
        assert!((sol.z[0] - 0.25).abs() < 1e-8 && (sol.z[1] + 0.625).abs() < 1e-8, "{:?}", sol.z);
    }

    #[test]
    fn bad_inputs_are_named_errors() {
        let h = DMatrix::identity(2, 2);
        let none = DMatrix::zeros(0, 2);
        let free = [-INF, -INF];
        let open = [INF, INF];
        let e = solve_dense_qp(&h, &[0.0], &free, &open, &none, &[], &[]).unwrap_err();
        assert_eq!(e, ReferenceError::WrongLength { input: "h (rows)", expected: 1, got: 2 });
        let e = solve_dense_qp(&h, &[0.0, f64::NAN], &free, &open, &none, &[], &[]).unwrap_err();
        assert!(matches!(e, ReferenceError::NonFinite { input: "g", index: 1, .. }), "{e}");
        let e = solve_dense_qp(&h, &[0.0, 0.0], &[0.0, 2.0], &[1.0, 1.0], &none, &[], &[]).unwrap_err();
        assert!(matches!(e, ReferenceError::CrossedBounds { input: "lb/ub", index: 1, .. }), "{e}");
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let e = solve_dense_qp(&h, &[0.0, 0.0], &free, &open, &c, &[0.0], &[]).unwrap_err();
        assert_eq!(e, ReferenceError::WrongLength { input: "uc", expected: 1, got: 0 });
    }

    /// z0 <= 1 and z0 >= 2 (as a row): clarabel's infeasibility status comes back as an error.
    #[test]
    fn infeasible_qp_reports_the_clarabel_status() {
        let h = DMatrix::identity(1, 1);
        let c = DMatrix::from_row_slice(1, 1, &[1.0]);
        let e = solve_dense_qp(&h, &[0.0], &[-INF], &[1.0], &c, &[2.0], &[INF]).unwrap_err();
        match e {
            ReferenceError::QpFailed { status, .. } => assert!(status.contains("Infeasible"), "{status}"),
            other => panic!("expected QpFailed, got {other}"),
        }
    }
}
