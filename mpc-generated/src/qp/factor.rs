//! Matrix phase: the Cholesky factor of `H` (stored as `U = L^T`), its inverse transpose
//! `J0 = L^{-T}` formed on first demand, and the unit-norm scaling of the rows of `C`.
//!
//! The cubic kernels ([`cholesky`], [`invert_upper`]) are contiguous vector updates without
//! long dependency chains, which LLVM vectorizes at the target's baseline (SSE2 on x86-64, NEON
//! on aarch64); no target features are assumed. `factor_timing` below measures them (NV = 120,
//! Xeon 2.6 GHz shared with other jobs, fastest of 200): Cholesky 62 us against 75 us for the
//! previous row-by-row dot-product form; `L^{-T}` 70 us (88 us one row at a time).
//!
//! (An AVX2 copy chosen at run time made the Cholesky 45 us, but the solve that followed it was
//! slower by more than that on this Xeon, presumably its AVX frequency license, and it needed
//! `unsafe`; left out.)

use bytemuck::Zeroable;

use super::QpStatus;

/// The Cholesky factorization `H = L L^T`, stored as `U = L^T`.
///
/// A solve with an empty working set needs only `L` (two triangular solves,
/// [`Self::solve_unconstrained`]); the first constraint added after new matrices has
/// `J0 = L^{-T}` written into the working set's `J` ([`Self::write_inverse_transpose`],
/// `NV^3 / 6` multiply-adds), once per matrices in the SQP's use (a later cold start with the
/// same matrices forms it again).
#[derive(Zeroable)]
pub(super) struct Factor<const NV: usize> {
    /// `U = L^T`, row-major (`u[k][i] = L_ik` for `i >= k`), zero below the diagonal: row `k`
    /// is column `k` of `L`, which makes the right-looking factorization contiguous.
    u: [[f64; NV]; NV],
}

impl<const NV: usize> Factor<NV> {
    /// Factors `sym(H)` (see [`cholesky`]).
    pub(super) fn factor(&mut self, h: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        cholesky(h, &mut self.u)
    }

    /// Takes `L` from the caller: its lower triangle (entries above the diagonal are ignored).
    ///
    /// `Err(NotConvex)` when an entry of the lower triangle is not finite, or a diagonal entry
    /// is not above `sqrt(NV eps) * max_k L_kk` (the pivot test of [`cholesky`], in `L`'s
    /// scale): `L L^T` would not be numerically positive definite.
    pub(super) fn set_cholesky(&mut self, l: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        let lower = || l.iter().enumerate().flat_map(|(i, row)| &row[..=i]);
        if !lower().all(|v| v.is_finite()) {
            return Err(QpStatus::NotConvex);
        }
        let max_diagonal = (0..NV).map(|i| l[i][i]).fold(0.0, f64::max);
        let min_diagonal = (NV as f64 * f64::EPSILON).sqrt() * max_diagonal;
        if (0..NV).any(|i| l[i][i] <= min_diagonal) {
            return Err(QpStatus::NotConvex);
        }
        for (k, row) in self.u.iter_mut().enumerate() {
            row[..k].fill(0.0);
            for (i, value) in row.iter_mut().enumerate().skip(k) {
                *value = l[i][k];
            }
        }
        Ok(())
    }

    /// `z = -H^{-1} g`, the unconstrained minimizer: `L w = g`, then `L^T z = -w`. Cost `NV^2`.
    pub(super) fn solve_unconstrained(&self, g: &[f64; NV], z: &mut [f64; NV]) {
        // Column-oriented forward substitution: row `k` of `U` is column `k` of `L`.
        z.copy_from_slice(g);
        for (k, row) in self.u.iter().enumerate() {
            let wk = z[k] / row[k];
            z[k] = wk;
            for (zi, &lik) in z[k + 1..].iter_mut().zip(&row[k + 1..]) {
                *zi -= wk * lik;
            }
        }
        // Back substitution with the rows of `U = L^T`.
        for (i, row) in self.u.iter().enumerate().rev() {
            z[i] = (-z[i] - dot(&row[i + 1..], &z[i + 1..])) / row[i];
        }
    }

    /// Writes `J0 = L^{-T}` into `out`, column-major (`out[col][row]`, upper triangular).
    /// Cost `NV^3 / 6`.
    pub(super) fn write_inverse_transpose(&self, out: &mut [[f64; NV]; NV]) {
        invert_upper(&self.u, out);
    }
}

/// Writes `U^{-1}` column-major into `out` (`out[col][row]`, zero below the diagonal). Row `r`
/// of `U^{-1}` solves `L y = e_r` (`U^T = L`), nonzero in `y[r..]` only, by column-oriented
/// forward substitution: contiguous updates with the rows of `U` (the columns of `L`), without
/// the dependency chain of dot products. Cost `NV^3 / 6`.
fn invert_upper<const NV: usize>(u: &[[f64; NV]; NV], out: &mut [[f64; NV]; NV]) {
    // Rows `r` and `r + 1` of `U^{-1}` together: two independent substitution chains share the
    // loads of `U`'s rows. For `r + 1 = NV` the second is all zeros and is not written.
    let mut pair = [[0.0; NV]; 2];
    for r in (0..NV).step_by(2) {
        pair.iter_mut().for_each(|y| y.fill(0.0));
        let [y0, y1] = &mut pair;
        y0[r] = 1.0;
        if let Some(v) = y1.get_mut(r + 1) {
            *v = 1.0;
        }
        for (k, row) in u.iter().enumerate().skip(r) {
            let (a, b) = (y0[k] / row[k], y1[k] / row[k]);
            (y0[k], y1[k]) = (a, b);
            out[k][r] = a;
            if let Some(v) = out[k].get_mut(r + 1) {
                *v = b;
            }
            let updates = y0[k + 1..].iter_mut().zip(&mut y1[k + 1..]);
            for ((p, q), &lik) in updates.zip(&row[k + 1..]) {
                *p -= a * lik;
                *q -= b * lik;
            }
        }
        for column in &mut out[..r] {
            column[r..(r + 2).min(NV)].fill(0.0);
        }
    }
}

/// Overwrites `u` with `U = L^T`, `L` the lower Cholesky factor of `sym(H) = (H + H^T) / 2`,
/// row-major (`u[k][i] = L_ik` for `i >= k`, zero below the diagonal).
///
/// The symmetric part is exactly what the objective `1/2 z^T H z` sees. `Err(NotConvex)` when a
/// pivot is not above `NV * eps * max_i H_ii`, i.e. `H` is not numerically positive definite.
///
/// Right-looking: step `k` scales row `k` by `1 / sqrt(pivot)` and subtracts its outer product
/// from the trailing rows, `u[i][i..] -= u[k][i] * u[k][i..]`: contiguous, independent updates
/// (no dependency chain through divisions and reductions, unlike the row-by-row dot form),
/// which LLVM vectorizes at the baseline (SSE2).
fn cholesky<const NV: usize>(h: &[[f64; NV]; NV], u: &mut [[f64; NV]; NV]) -> Result<(), QpStatus> {
    let max_diagonal = (0..NV).map(|i| h[i][i]).fold(0.0, f64::max);
    let min_pivot = NV as f64 * f64::EPSILON * max_diagonal;
    for (i, row) in u.iter_mut().enumerate() {
        row[..i].fill(0.0);
        for (j, value) in row.iter_mut().enumerate().skip(i) {
            *value = 0.5 * (h[i][j] + h[j][i]);
        }
    }
    // Two rows a step: the trailing rows are read and written once per pair.
    for k in (0..NV).step_by(2) {
        let (done, trailing) = u.split_at_mut((k + 2).min(NV));
        let (first, second) = done.split_at_mut(k + 1);
        let Some(v) = first.last_mut() else {
            break;
        };
        finish_row(v, k, min_pivot)?;
        let Some(w) = second.first_mut() else {
            break;
        };
        subtract_outer_product(v, std::slice::from_mut(w), k + 1);
        finish_row(w, k + 1, min_pivot)?;
        subtract_two_outer_products(v, w, trailing, k + 2);
    }
    Ok(())
}

/// Turns row `k` of the updated matrix into row `k` of `U`: checks the pivot, then divides the
/// row by its square root.
fn finish_row<const NV: usize>(row: &mut [f64; NV], k: usize, min_pivot: f64) -> Result<(), QpStatus> {
    let pivot = row[k];
    if pivot.is_nan() || pivot <= min_pivot {
        return Err(QpStatus::NotConvex);
    }
    let diagonal = pivot.sqrt();
    let scale = 1.0 / diagonal;
    row[k] = diagonal;
    row[k + 1..].iter_mut().for_each(|x| *x *= scale);
    Ok(())
}

/// `rows[t][i..] -= v[i] * v[i..] + w[i] * w[i..]` for row `t`, `i = first + t`: two rank-one
/// updates of the trailing upper triangle in one pass.
fn subtract_two_outer_products<const NV: usize>(v: &[f64; NV], w: &[f64; NV], rows: &mut [[f64; NV]], first: usize) {
    for (i, row) in rows.iter_mut().enumerate().map(|(t, row)| (first + t, row)) {
        let (fv, fw) = (v[i], w[i]);
        for ((a, &b), &c) in row[i..].iter_mut().zip(&v[i..]).zip(&w[i..]) {
            *a -= fv * b + fw * c;
        }
    }
}

/// `rows[t][i..] -= v[i] * v[i..]` for row `t`, `i = first + t`: the rank-one update of the
/// upper triangle of the trailing rows.
fn subtract_outer_product<const NV: usize>(v: &[f64; NV], rows: &mut [[f64; NV]], first: usize) {
    for (i, row) in rows.iter_mut().enumerate().map(|(t, row)| (first + t, row)) {
        let factor = v[i];
        for (a, &b) in row[i..].iter_mut().zip(&v[i..]) {
            *a -= factor * b;
        }
    }
}

/// Scales each row of `c` to unit Euclidean norm into `unit`, its norm into `norm`; an all-zero
/// row stays zero with norm 0.
pub(super) fn normalize_rows<const NV: usize, const NC: usize>(
    c: &[[f64; NV]; NC],
    unit: &mut [[f64; NV]; NC],
    norm: &mut [f64; NC],
) {
    for ((row, unit_row), row_norm) in c.iter().zip(unit.iter_mut()).zip(norm.iter_mut()) {
        *row_norm = dot(row, row).sqrt();
        let scale = if *row_norm > 0.0 { 1.0 / *row_norm } else { 0.0 };
        for (u, &v) in unit_row.iter_mut().zip(row) {
            *u = v * scale;
        }
    }
}

/// Independent partial sums in [`dot`]: a sequential sum waits for each addition's latency;
/// eight chains keep the vector units busy.
const DOT_LANES: usize = 8;

/// `a^T b` over the common length.
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (a_chunks, b_chunks) = (a.chunks_exact(DOT_LANES), b.chunks_exact(DOT_LANES));
    let tail: f64 = (a_chunks.remainder().iter().zip(b_chunks.remainder())).map(|(x, y)| x * y).sum();
    let mut lanes = [0.0; DOT_LANES];
    for (x, y) in a_chunks.zip(b_chunks) {
        for ((lane, xk), yk) in lanes.iter_mut().zip(x).zip(y) {
            *lane += xk * yk;
        }
    }
    lanes.iter().sum::<f64>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    const NV: usize = 120;

    /// `M M^T + I` for a random `M`: well conditioned, positive definite.
    fn random_hessian<const NV: usize>(rng: &mut StdRng) -> Box<[[f64; NV]; NV]> {
        let mut m = bytemuck::zeroed_box::<[[f64; NV]; NV]>();
        m.iter_mut().flatten().for_each(|v| *v = rng.random_range(-1.0..1.0));
        let mut h = bytemuck::zeroed_box::<[[f64; NV]; NV]>();
        for i in 0..NV {
            for j in 0..NV {
                h[i][j] = dot(&m[i], &m[j]) + if i == j { 1.0 } else { 0.0 };
            }
        }
        h
    }

    #[test]
    fn factor_and_inverse_reproduce_h() {
        check_factor_and_inverse::<NV>();
        // Odd: the last row of `L^{-T}` is computed alone.
        check_factor_and_inverse::<7>();
    }

    fn check_factor_and_inverse<const NV: usize>() {
        let h = random_hessian::<NV>(&mut StdRng::seed_from_u64(3));
        let mut factor = bytemuck::zeroed_box::<Factor<NV>>();
        factor.factor(&h).expect("PD");
        let scale = h.iter().flatten().fold(0.0, |m: f64, v| m.max(v.abs()));
        for i in 0..NV {
            for j in 0..NV {
                let llt: f64 = (0..NV).map(|k| factor.u[k][i] * factor.u[k][j]).sum();
                assert!((llt - h[i][j]).abs() < 1e-12 * scale, "L L^T [{i}][{j}]");
            }
        }
        let u = factor.u;
        let mut l_inv_t = bytemuck::zeroed_box::<[[f64; NV]; NV]>();
        factor.write_inverse_transpose(&mut l_inv_t);
        for i in 0..NV {
            for j in 0..NV {
                // (L^T L^{-T})_ij = sum_k U_ik (U^{-1})_kj.
                let product: f64 = (0..NV).map(|k| u[i][k] * l_inv_t[j][k]).sum();
                let identity = if i == j { 1.0 } else { 0.0 };
                assert!((product - identity).abs() < 1e-12, "L^T L^(-T) [{i}][{j}]");
            }
        }
    }

    /// The row-by-row Cholesky of `L` with a dot product per entry (the code before the
    /// right-looking form), the reference of [`factor_timing`].
    fn cholesky_previous(h: &[[f64; NV]; NV], l: &mut [[f64; NV]; NV]) {
        for i in 0..NV {
            for j in 0..=i {
                let s = 0.5 * (h[i][j] + h[j][i]) - dot(&l[i][..j], &l[j][..j]);
                l[i][j] = if i == j { s.sqrt() } else { s / l[j][j] };
            }
        }
    }

    /// The fastest of `runs` calls of `f`, in microseconds.
    fn fastest(runs: usize, mut f: impl FnMut()) -> f64 {
        (0..runs)
            .map(|_| {
                let start = std::time::Instant::now();
                f();
                start.elapsed().as_secs_f64() * 1e6
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Timing of the matrix phase kernels (release, never asserted), interleaved so that the
    /// load of a shared machine affects all alike:
    /// `cargo test -p mpc-generated --release --lib factor_timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn factor_timing() {
        let h = random_hessian::<NV>(&mut StdRng::seed_from_u64(5));
        let mut factor = bytemuck::zeroed_box::<Factor<NV>>();
        let mut reference = bytemuck::zeroed_box::<[[f64; NV]; NV]>();
        let mut out = bytemuck::zeroed_box::<[[f64; NV]; NV]>();
        let mut z = [0.0; NV];
        let mut best = [f64::INFINITY; 4];
        for _ in 0..20 {
            let times = [
                fastest(10, || cholesky_previous(std::hint::black_box(&h), &mut reference)),
                fastest(10, || factor.factor(std::hint::black_box(&h)).expect("PD")),
                fastest(10, || factor.write_inverse_transpose(std::hint::black_box(&mut out))),
                fastest(10, || factor.solve_unconstrained(std::hint::black_box(&h[0]), &mut z)),
            ];
            best.iter_mut().zip(times).for_each(|(b, t)| *b = b.min(t));
        }
        println!(
            "NV = {NV}, fastest: cholesky previous {:.1} us, right-looking {:.1} us; L^-T {:.1} us; \
             unconstrained solve {:.2} us",
            best[0], best[1], best[2], best[3]
        );
    }
}
