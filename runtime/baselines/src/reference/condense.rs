//! One Gauss-Newton SQP subproblem: linearize the shooting constraints at the guess, eliminate the
//! state steps (plain O(N^3) condensing into runtime-sized dense matrices), and map a QP solution
//! back to the full step.
//!
//! With `dx_0 = x0 - xbar_0` and `dx_{j+1} = A_j dx_j + B_j du_j + d_j`, the state steps are
//! `dx_j = c_j + Gamma_j du` (`c` the free response, `Gamma` block lower triangular), and the cost
//! at `(xbar + dx, ubar + du)` is `1/2 du'H du + g'du + const`.

use super::ode::rk4_jacobians;
use super::sqp::OcpSpec;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

const NX: usize = 9;
const NU: usize = 4;

type Mx = SMatrix<f64, NX, NX>;
type Mu = SMatrix<f64, NX, NU>;
type Vx = SVector<f64, NX>;

/// The shooting constraints linearized at the guess: `A_j`, `B_j` and the defects `d_j`.
pub(super) struct Linearization {
    pub a: Vec<Mx>,
    pub b: Vec<Mu>,
    pub d: Vec<Vx>,
}

/// `A_j = dF/dx`, `B_j = dF/du` at `(xbar_j, ubar_j, w_j)` and `d_j = F(..) - xbar_{j+1}`.
pub(super) fn linearize(spec: &OcpSpec, xbar: &[[f64; NX]], ubar: &[[f64; NU]], wind: &[f64]) -> Linearization {
    let mut lin =
        Linearization { a: Vec::with_capacity(spec.n), b: Vec::with_capacity(spec.n), d: Vec::with_capacity(spec.n) };
    for j in 0..spec.n {
        let (next, a, b) =
            rk4_jacobians(&xbar[j], &ubar[j], wind[j], &spec.params, spec.gravity, spec.ts, spec.substeps);
        lin.a.push(Mx::from_fn(|r, c| a[r][c]));
        lin.b.push(Mu::from_fn(|r, c| b[r][c]));
        lin.d.push(Vx::from(next) - Vx::from(xbar[j + 1]));
    }
    lin
}

/// The condensed QP in the input steps `du` (stacked, `4N`), in [`solve_dense_qp`] form.
///
/// [`solve_dense_qp`]: super::clarabel_qp::solve_dense_qp
pub(super) struct CondensedQp {
    pub h: DMatrix<f64>,
    pub g: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
    /// One row per bounded state component and stage `1..=N`.
    pub c: DMatrix<f64>,
    pub lc: Vec<f64>,
    pub uc: Vec<f64>,
    /// `dx_j = free_j + Gamma_j du`, `Gamma_j` the rows `9(j-1)..9j` of `gamma` (`Gamma_0 = 0`).
    gamma: DMatrix<f64>,
    free: Vec<Vx>,
}

impl CondensedQp {
    pub(super) fn build(
        spec: &OcpSpec,
        xbar: &[[f64; NX]],
        ubar: &[[f64; NU]],
        x0: &[f64; NX],
        xref: &[f64; NX],
        lin: &Linearization,
    ) -> CondensedQp {
        let n = spec.n;
        let gamma = sensitivity(lin, n);
        let free = free_response(lin, Vx::from(*x0) - Vx::from(xbar[0]));

        // Stage weights and state errors at du = 0 for stages 1..=N, stacked.
        let w = DVector::from_fn(NX * n, |r, _| if r / NX + 1 == n { spec.p[r % NX] } else { spec.q[r % NX] });
        let e = DVector::from_fn(NX * n, |r, _| xbar[r / NX + 1][r % NX] + free[r / NX + 1][r % NX] - xref[r % NX]);
        let u_hover = spec.u_hover();
        let r_diag = DVector::from_fn(NU * n, |r, _| spec.r[r % NU]);
        let u_err = DVector::from_fn(NU * n, |r, _| ubar[r / NU][r % NU] - u_hover[r % NU]);

        let w_gamma = DMatrix::from_fn(NX * n, NU * n, |r, c| w[r] * gamma[(r, c)]);
        let h = (gamma.transpose() * &w_gamma + DMatrix::from_diagonal(&r_diag)) * 2.0;
        let g = (gamma.transpose() * w.component_mul(&e) + r_diag.component_mul(&u_err)) * 2.0;

        let (u_lower, u_upper) = (spec.u_lower(), spec.u_upper());
        let lb = (0..NU * n).map(|r| u_lower[r % NU] - ubar[r / NU][r % NU]).collect();
        let ub = (0..NU * n).map(|r| u_upper[r % NU] - ubar[r / NU][r % NU]).collect();

        let rows: Vec<(usize, usize)> =
            (1..=n).flat_map(|j| spec.bounded_states().into_iter().map(move |s| (j, s))).collect();
        let c = DMatrix::from_fn(rows.len(), NU * n, |k, col| gamma[((rows[k].0 - 1) * NX + rows[k].1, col)]);
        let offset = |j: usize, s: usize| xbar[j][s] + free[j][s];
        let lc = rows.iter().map(|&(j, s)| spec.x_lower[s] - offset(j, s)).collect();
        let uc = rows.iter().map(|&(j, s)| spec.x_upper[s] - offset(j, s)).collect();

        CondensedQp { h, g: g.as_slice().to_vec(), lb, ub, c, lc, uc, gamma, free }
    }

    /// The full step `(dx_0..N, du_0..N-1)` for the QP solution `z = du`.
    pub(super) fn expand(&self, z: &[f64]) -> (Vec<[f64; NX]>, Vec<[f64; NU]>) {
        let dx_stacked = &self.gamma * DVector::from_column_slice(z);
        let dx = self
            .free
            .iter()
            .enumerate()
            .map(|(j, f)| std::array::from_fn(|s| if j == 0 { f[s] } else { f[s] + dx_stacked[(j - 1) * NX + s] }))
            .collect();
        let du = z.chunks_exact(NU).map(|c| std::array::from_fn(|k| c[k])).collect();
        (dx, du)
    }
}

/// `Gamma`: the block of stage `i` (rows) and input `k` (columns) is `A_{i-1} .. A_{k+1} B_k` for
/// `k < i`, zero otherwise; stages `1..=N` stacked.
fn sensitivity(lin: &Linearization, n: usize) -> DMatrix<f64> {
    let mut gamma = DMatrix::zeros(NX * n, NU * n);
    for k in 0..n {
        let mut block = lin.b[k];
        for i in k + 1..=n {
            gamma.view_mut(((i - 1) * NX, k * NU), (NX, NU)).copy_from(&block);
            if i < n {
                block = lin.a[i] * block;
            }
        }
    }
    gamma
}

/// `c_0 = dx0`, `c_{j+1} = A_j c_j + d_j`: the state steps for `du = 0`.
fn free_response(lin: &Linearization, dx0: Vx) -> Vec<Vx> {
    let mut free = vec![dx0];
    let mut c = dx0;
    for (a, d) in lin.a.iter().zip(&lin.d) {
        c = a * c + d;
        free.push(c);
    }
    free
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};
    use windmpc_model::Model;

    fn small_spec() -> OcpSpec {
        let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/s500.toml")).unwrap();
        OcpSpec { n: 5, substeps: 2, ..OcpSpec::from_model(&model) }
    }

    fn jitter<const K: usize>(rng: &mut StdRng, base: [f64; K], scale: f64) -> [f64; K] {
        base.map(|b| b + rng.random_range(-scale..scale))
    }

    /// For a random guess and step: the expanded step satisfies the linearized dynamics, the
    /// condensed objective equals the exact cost change, and the rows of `C` are the bounded states.
    #[test]
    fn condensed_qp_reproduces_dynamics_cost_and_state_rows() {
        let spec = small_spec();
        let n = spec.n;
        let mut rng = StdRng::seed_from_u64(3);
        let xbar: Vec<[f64; NX]> = (0..=n).map(|_| jitter(&mut rng, [0.0; NX], 0.4)).collect();
        let ubar: Vec<[f64; NU]> = (0..n).map(|_| jitter(&mut rng, spec.u_hover(), 0.8)).collect();
        let wind: Vec<f64> = (0..=n).map(|_| rng.random_range(0.0..10.0)).collect();
        let (x0, xref) = (jitter(&mut rng, [0.0; NX], 0.5), jitter(&mut rng, [0.0; NX], 1.0));
        let lin = linearize(&spec, &xbar, &ubar, &wind);
        let qp = CondensedQp::build(&spec, &xbar, &ubar, &x0, &xref, &lin);
        let z: Vec<f64> = (0..NU * n).map(|_| rng.random_range(-0.5..0.5)).collect();
        let (dx, du) = qp.expand(&z);

        for k in 0..NX {
            assert_eq!(dx[0][k], x0[k] - xbar[0][k]);
        }
        for j in 0..n {
            let (next, a, b) =
                rk4_jacobians(&xbar[j], &ubar[j], wind[j], &spec.params, spec.gravity, spec.ts, spec.substeps);
            for r in 0..NX {
                let lin_next = (0..NX).map(|c| a[r][c] * dx[j][c]).sum::<f64>()
                    + (0..NU).map(|c| b[r][c] * du[j][c]).sum::<f64>()
                    + next[r]
                    - xbar[j + 1][r];
                assert!((dx[j + 1][r] - lin_next).abs() < 1e-12, "stage {j} row {r}");
            }
        }

        let add = |a: &[[f64; NX]], b: &[[f64; NX]]| -> Vec<[f64; NX]> {
            a.iter().zip(b).map(|(a, b)| std::array::from_fn(|k| a[k] + b[k])).collect()
        };
        let ustep: Vec<[f64; NU]> = ubar.iter().zip(&du).map(|(u, d)| std::array::from_fn(|k| u[k] + d[k])).collect();
        let free: Vec<[f64; NX]> = qp.free.iter().map(|f| (*f).into()).collect();
        let exact = spec.cost(&add(&xbar, &dx), &ustep, &xref) - spec.cost(&add(&xbar, &free), &ubar, &xref);
        let zv = DVector::from_column_slice(&z);
        let model = 0.5 * zv.dot(&(&qp.h * &zv)) + DVector::from_column_slice(&qp.g).dot(&zv);
        assert!((exact - model).abs() < 1e-9 * exact.abs().max(1.0), "exact {exact} vs condensed {model}");

        let cz = &qp.c * &zv;
        let rows: Vec<(usize, usize)> = (1..=n).flat_map(|j| [(j, 6), (j, 7)]).collect();
        assert_eq!(cz.len(), rows.len());
        for (k, &(j, s)) in rows.iter().enumerate() {
            let state = spec.x_lower[s] - qp.lc[k] + cz[k];
            assert!((state - (xbar[j][s] + dx[j][s])).abs() < 1e-12, "row {k}");
            assert!((spec.x_upper[s] - qp.uc[k] + cz[k] - state).abs() < 1e-12, "row {k}");
        }
    }
}
