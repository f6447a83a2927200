//! Condensing: the linearized multiple-shooting QP of one SQP iteration turned into the dense
//! QP in the input steps `du` (in QP order, [`qp_index`]), and the QP's solution expanded back
//! into the state and input trajectories.
//!
//! With `A_j = dF/dx`, `B_j = dF/du` and the defects `d_j` along the guess, `dx_0 = x0 - xbar_0`
//! and `dx_{j+1} = A_j dx_j + B_j du_j + d_j`:
//!
//! - matrices (prepare phase, no state needed): the sensitivities `G_si = d x_s / d u_i`, the
//!   rows `C` of the bounded states, and the Cholesky factor `L` of the condensed Hessian,
//!   stored transposed (`L^T`, the layout the QP keeps it in), by a backward Riccati recursion
//!   ([`riccati_factor`]), without forming the Hessian;
//! - vectors (feedback phase, from `x0`): the free response (`du = 0`), the gradient by one
//!   backward sweep, and the bounds of the QP;
//! - [`expand`]: the full step along the linearized dynamics.
//!
//! The QP's variables are ordered from the last stage to the first, so that the Riccati
//! recursion, which eliminates `du_{N-1}` first, yields a lower-triangular factor.

use crate::generated::{
    BOUNDED_STATES, P_DIAG, Q_DIAG, R_DIAG, jac_u_mul_vec, jac_u_t_mul, jac_u_t_mul_vec, jac_x_mul, jac_x_mul_vec,
    jac_x_t_mul, jac_x_t_mul_vec,
};
use crate::{N, NB, NC, NU, NV, NX, SolverBounds};
#[cfg(not(feature = "std"))]
use windmpc_model::float::Float;

/// `A_j` of every interval.
pub(crate) type StateJacobians = [[[f64; NX]; NX]; N];
/// `B_j` of every interval.
pub(crate) type InputJacobians = [[[f64; NU]; NX]; N];
/// `sens[s][i] = d x_{s+1} / d u_i` for `i <= s`.
pub(crate) type Sensitivities = [[[[f64; NU]; NX]; N]; N];

/// Position of `du_stage[r]` among the QP's variables: stages in reverse order, so that the
/// Riccati recursion, which eliminates the last stage first, yields a lower-triangular factor.
pub fn qp_index(stage: usize, r: usize) -> usize {
    (N - 1 - stage) * NU + r
}

/// Row of `C` (and of `lc`, `uc`) of bounded state `b` (index into `BOUNDED_STATES`) at stage
/// `s = 1..N`.
pub(crate) fn row_index(stage: usize, b: usize) -> usize {
    (stage - 1) * NB + b
}

/// Cholesky factor of a small symmetric positive definite matrix (lower triangle read).
fn cholesky_small<const K: usize>(m: &[[f64; K]; K]) -> Option<[[f64; K]; K]> {
    let mut l = [[0.0; K]; K];
    for j in 0..K {
        let d = m[j][j] - (0..j).map(|q| l[j][q] * l[j][q]).sum::<f64>();
        if !(d.is_finite() && d > 0.0) {
            return None;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..K {
            l[i][j] = (m[i][j] - (0..j).map(|q| l[i][q] * l[j][q]).sum::<f64>()) / l[j][j];
        }
    }
    Some(l)
}

/// `d x_{i+1} / d u_i = B_i`, then `d x_{s+1} / d u_i = A_s d x_s / d u_i`.
pub(crate) fn sensitivities(a: &StateJacobians, b: &InputJacobians, sens: &mut Sensitivities) {
    for i in 0..N {
        sens[i][i] = b[i];
        for s in i + 1..N {
            let (done, rest) = sens.split_at_mut(s);
            jac_x_mul::<NU>(&a[s], &done[s - 1][i], &mut rest[0][i]);
        }
    }
}

/// The rows of the bounded states: row [`row_index`]`(s, b)` holds `G_si[state][:]` for `i < s`.
pub(crate) fn state_rows(sens: &Sensitivities, c: &mut [[f64; NV]; NC]) {
    for s in 1..=N {
        for (bi, &state) in BOUNDED_STATES.iter().enumerate() {
            let row = &mut c[row_index(s, bi)];
            row.fill(0.0);
            for i in 0..s {
                for r in 0..NU {
                    row[qp_index(i, r)] = sens[s - 1][i][state][r];
                }
            }
        }
    }
}

/// The lower Cholesky factor `L` of the condensed Hessian in QP order, written transposed into
/// `lt` (`lt[j][i] = L_ij`: upper triangular, row `j` of `lt` is column `j` of `L`, the layout
/// of [`crate::qp::DenseQp::set_cholesky_transposed`]; entries below the diagonal are not
/// written), without forming the Hessian: eliminating `du_{N-1}` first is one step of the
/// backward Riccati recursion. With
/// `P_N = P` and, for `k = N-1 .. 0`,
///
/// ```text
/// M_k = R + B_k' P_{k+1} B_k = D_k D_k'        (diagonal block of L: D_k)
/// S_k = B_k' P_{k+1} A_k,   K_k = D_k^-1 S_k
/// L[du_i, du_k] = (K_k G_ki)'   for i < k      (G_ki = d x_k / d u_i)
/// P_k = Q + A_k' P_{k+1} A_k - K_k' K_k
/// ```
///
/// O(N nx^3 + N^2 nx nu^2) instead of forming `H` (O(N^2 nx^2 nu)) and factoring it
/// (O(N^3 nu^3)). Returns `false` when a pivot block `M_k` is not positive definite.
pub(crate) fn riccati_factor(
    a: &StateJacobians,
    b: &InputJacobians,
    sens: &Sensitivities,
    lt: &mut [[f64; NV]; NV],
) -> bool {
    let mut p = [[0.0; NX]; NX];
    for i in 0..NX {
        p[i][i] = P_DIAG[i];
    }
    for k in (0..N).rev() {
        let (a, b) = (&a[k], &b[k]);
        let mut bt_p = [[0.0; NX]; NU];
        jac_u_t_mul::<NX>(b, &p, &mut bt_p);
        let mut m = [[0.0; NU]; NU];
        for r in 0..NU {
            for c in 0..=r {
                let v: f64 = (0..NX).map(|j| bt_p[r][j] * b[j][c]).sum();
                m[r][c] = v + if r == c { R_DIAG[r] } else { 0.0 };
            }
        }
        let Some(d) = cholesky_small(&m) else { return false };
        for r in 0..NU {
            for c in 0..=r {
                lt[qp_index(k, c)][qp_index(k, r)] = d[r][c];
            }
        }
        if k == 0 {
            break;
        }
        // S' = A' (B' P)' = A' P B, then K = D^-1 S by forward substitution.
        let pb: [[f64; NU]; NX] = core::array::from_fn(|i| core::array::from_fn(|r| bt_p[r][i]));
        let mut st = [[0.0; NU]; NX];
        jac_x_t_mul::<NU>(a, &pb, &mut st);
        let mut kt = [[0.0; NX]; NU];
        for r in 0..NU {
            for j in 0..NX {
                let partial: f64 = (0..r).map(|q| d[r][q] * kt[q][j]).sum();
                kt[r][j] = (st[j][r] - partial) / d[r][r];
            }
        }
        // Off-diagonal blocks: L[du_i rows][du_k columns] = (K_k G_ki)', i.e. row `du_k[r]` of
        // `L^T` holds `(K_k G_ki)[r][..]` at the columns of `du_i`, contiguous.
        for i in 0..k {
            let g = &sens[k - 1][i];
            let mut e = [[0.0; NU]; NU];
            for (j, g_row) in g.iter().enumerate() {
                for (e_row, kt_row) in e.iter_mut().zip(&kt) {
                    for (e_rc, &g_jc) in e_row.iter_mut().zip(g_row) {
                        *e_rc += kt_row[j] * g_jc;
                    }
                }
            }
            for (r, e_row) in e.iter().enumerate() {
                lt[qp_index(k, r)][qp_index(i, 0)..qp_index(i, 0) + NU].copy_from_slice(e_row);
            }
        }
        // P_k = Q + A' P A - K' K.
        let mut at_p = [[0.0; NX]; NX];
        jac_x_t_mul::<NX>(a, &p, &mut at_p);
        let pa: [[f64; NX]; NX] = core::array::from_fn(|i| core::array::from_fn(|j| at_p[j][i]));
        let mut at_p_a = [[0.0; NX]; NX];
        jac_x_t_mul::<NX>(a, &pa, &mut at_p_a);
        for i in 0..NX {
            for j in 0..=i {
                let kk: f64 = (0..NU).map(|r| kt[r][i] * kt[r][j]).sum();
                let v = at_p_a[i][j] - kk + if i == j { Q_DIAG[i] } else { 0.0 };
                p[i][j] = v;
                p[j][i] = v;
            }
        }
    }
    true
}

/// The free response (`du = 0`): `dx_0 = x0 - xbar_0`, `dx_{s+1} = A_s dx_s + d_s`.
pub(crate) fn free_response(
    a: &StateJacobians,
    defect: &[[f64; NX]; N],
    x0: &[f64; NX],
    xbar0: &[f64; NX],
    dx: &mut [[f64; NX]; N + 1],
) {
    for i in 0..NX {
        dx[0][i] = x0[i] - xbar0[i];
    }
    for s in 0..N {
        let adx = jac_x_mul_vec(&a[s], &dx[s]);
        for i in 0..NX {
            dx[s + 1][i] = adx[i] + defect[s][i];
        }
    }
}

/// The state trajectory and the reference the vector condensing reads.
pub(crate) struct Trajectory<'a> {
    pub xbar: &'a [[f64; NX]; N + 1],
    pub ubar: &'a [[f64; NU]; N],
    /// The free response from [`free_response`].
    pub dx: &'a [[f64; NX]; N + 1],
    pub xref: &'a [f64; NX],
    pub u_hover: &'a [f64; NU],
}

/// The QP gradient: `l_N = P e_N`, `l_s = Q e_s + A_s' l_{s+1}`,
/// `g_i = B_i' l_{i+1} + R (ubar_i - u_hover)`, with `e_s = xbar_s + dx_s - xref` the predicted
/// error of the free response.
pub(crate) fn gradient(a: &StateJacobians, b: &InputJacobians, t: &Trajectory<'_>, grad: &mut [f64; NV]) {
    let mut l = [0.0; NX];
    for s in (1..=N).rev() {
        let carried = if s < N { jac_x_t_mul_vec(&a[s], &l) } else { [0.0; NX] };
        let w = if s == N { &P_DIAG } else { &Q_DIAG };
        for i in 0..NX {
            l[i] = w[i] * (t.xbar[s][i] + t.dx[s][i] - t.xref[i]) + carried[i];
        }
        let gi = jac_u_t_mul_vec(&b[s - 1], &l);
        for r in 0..NU {
            grad[qp_index(s - 1, r)] = gi[r] + R_DIAG[r] * (t.ubar[s - 1][r] - t.u_hover[r]);
        }
    }
}

/// The QP's bounds: the input box around `ubar`, the state rows around the free response.
pub(crate) struct QpBounds<'a> {
    pub lb: &'a mut [f64; NV],
    pub ub: &'a mut [f64; NV],
    pub lc: &'a mut [f64; NC],
    pub uc: &'a mut [f64; NC],
}

pub(crate) fn qp_bounds(bounds: &SolverBounds, t: &Trajectory<'_>, out: QpBounds<'_>) {
    for i in 0..N {
        for r in 0..NU {
            out.lb[qp_index(i, r)] = bounds.u_lower[r] - t.ubar[i][r];
            out.ub[qp_index(i, r)] = bounds.u_upper[r] - t.ubar[i][r];
        }
    }
    for s in 1..=N {
        for (bi, &state) in BOUNDED_STATES.iter().enumerate() {
            let free = t.xbar[s][state] + t.dx[s][state];
            out.lc[row_index(s, bi)] = bounds.x_lower[bi] - free;
            out.uc[row_index(s, bi)] = bounds.x_upper[bi] - free;
        }
    }
}

/// The full step: `ubar += du`, `xbar += dx` along the linearized dynamics from `dx_0`.
/// Returns the step's infinity norm (du and dx; not finite if the step overflowed).
pub(crate) fn expand(
    a: &StateJacobians,
    b: &InputJacobians,
    defect: &[[f64; NX]; N],
    dx0: &[f64; NX],
    du: &[f64],
    xbar: &mut [[f64; NX]; N + 1],
    ubar: &mut [[f64; NU]; N],
) -> f64 {
    let mut step_norm = 0.0f64;
    let mut dxs = *dx0;
    for s in 0..N {
        let du_s: [f64; NU] = core::array::from_fn(|r| du.get(qp_index(s, r)).copied().unwrap_or(f64::NAN));
        for i in 0..NX {
            xbar[s][i] += dxs[i];
            step_norm = step_norm.max(dxs[i].abs());
        }
        for r in 0..NU {
            ubar[s][r] += du_s[r];
            step_norm = step_norm.max(du_s[r].abs());
        }
        let adx = jac_x_mul_vec(&a[s], &dxs);
        let bdu = jac_u_mul_vec(&b[s], &du_s);
        for i in 0..NX {
            dxs[i] = adx[i] + bdu[i] + defect[s][i];
        }
    }
    for i in 0..NX {
        xbar[N][i] += dxs[i];
        step_norm = step_norm.max(dxs[i].abs());
    }
    // `f64::max` ignores NaN: the trajectories themselves tell whether the step overflowed.
    let finite = xbar.iter().flatten().chain(ubar.iter().flatten()).all(|v| v.is_finite());
    if finite { step_norm } else { f64::NAN }
}
