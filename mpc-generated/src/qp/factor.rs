//! Matrix phase: the Cholesky factor of `H` (stored as `U = L^T`), the triangular solves with
//! it, and the unit-norm scaling of the rows of `C`.
//!
//! The cubic kernel ([`cholesky`]) is contiguous vector updates without long dependency chains,
//! which LLVM vectorizes at the target's baseline (SSE2 on x86-64, NEON on aarch64); no target
//! features are assumed. The triangular solves and [`dot`] are `inline(always)`, so that
//! `DenseQp::solve` compiles them into its AVX2 variant too (chosen at run time, see `qp.rs`). The Riccati recursion of the solver hands the QP its factor directly
//! ([`Factor::set_cholesky`]), so the RTI step runs only the quadratic solves.

use bytemuck::Zeroable;
#[cfg(not(feature = "std"))]
use windmpc_model::float::Float;

use super::QpStatus;

/// The Cholesky factorization `H = L L^T`, stored as `U = L^T`. Everything the working set
/// needs is a triangular solve with it (see the working set's module documentation).
#[derive(Zeroable)]
pub(super) struct Factor<const NV: usize> {
    /// `U = L^T`, row-major (`u[k][i] = L_ik` for `i >= k`), zero below the diagonal: row `k`
    /// is column `k` of `L`, which makes the right-looking factorization contiguous.
    u: [[f64; NV]; NV],
    /// `1 / L_kk`: the triangular solves multiply by it instead of dividing (a division's
    /// latency is on their chain of dependent operations).
    inverse_diagonal: [f64; NV],
}

impl<const NV: usize> Factor<NV> {
    /// Factors `sym(H)` (see [`cholesky`]).
    pub(super) fn factor(&mut self, h: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        cholesky(h, &mut self.u)?;
        self.invert_diagonal();
        Ok(())
    }

    fn invert_diagonal(&mut self) {
        for (k, (inverse, row)) in self.inverse_diagonal.iter_mut().zip(&self.u).enumerate() {
            *inverse = 1.0 / row[k];
        }
    }

    /// Takes `L` from the caller: its lower triangle (entries above the diagonal are ignored),
    /// transposed into `U`.
    ///
    /// `Err(NotConvex)` when an entry of the lower triangle is not finite, or a diagonal entry
    /// is not above `sqrt(NV eps) * max_k L_kk` (the pivot test of [`cholesky`], in `L`'s
    /// scale): `L L^T` would not be numerically positive definite.
    pub(super) fn set_cholesky(&mut self, l: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        if !l.iter().enumerate().fold(true, |ok, (i, row)| ok & all_finite(&row[..=i])) {
            return Err(QpStatus::NotConvex);
        }
        check_diagonal::<NV>(|i| l[i][i])?;
        for (k, row) in self.u.iter_mut().enumerate() {
            row[..k].fill(0.0);
            for (i, value) in row.iter_mut().enumerate().skip(k) {
                *value = l[i][k];
            }
        }
        self.invert_diagonal();
        Ok(())
    }

    /// Takes `U = L^T` from the caller, in the layout it is stored in: the upper triangle of
    /// each row is copied as it is (entries below the diagonal are ignored; those of `U` stay
    /// zero: they are written only as zeros, by [`cholesky`] and [`Self::set_cholesky`], and
    /// read by nothing). The same checks as [`Self::set_cholesky`], on `U`'s upper triangle.
    pub(super) fn set_cholesky_transposed(&mut self, lt: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        if !lt.iter().enumerate().fold(true, |ok, (k, row)| ok & all_finite(&row[k..])) {
            return Err(QpStatus::NotConvex);
        }
        check_diagonal::<NV>(|i| lt[i][i])?;
        for (k, (row, given)) in self.u.iter_mut().zip(lt).enumerate() {
            row[k..].copy_from_slice(&given[k..]);
        }
        self.invert_diagonal();
        Ok(())
    }

    /// `z = -H^{-1} g`, the unconstrained minimizer: `L w = g`, then `L^T z = -w`. Cost `NV^2`.
    #[inline(always)]
    pub(super) fn solve_unconstrained(&self, g: &[f64; NV], z: &mut [f64; NV]) {
        for (zi, &gi) in z.iter_mut().zip(g) {
            *zi = -gi;
        }
        self.forward_substitute(z, 0);
        self.back_substitute(z, NV);
    }

    /// `x <- L^{-1} x` for an `x` that is zero before index `first`. Column-oriented (row `k`
    /// of `U` is column `k` of `L`): contiguous updates, [`BLOCK`] columns at a time (the
    /// small triangle of the block first, then one pass of `BLOCK` updates over the rest), so
    /// that the chain of dependent divisions and updates is `NV / BLOCK` long instead of `NV`.
    /// A block whose entries are all zero is skipped (it stays zero and updates nothing), so a
    /// vector costs what its nonzero range costs. Cost at most `(NV - first)^2 / 2`.
    #[inline(always)]
    pub(super) fn forward_substitute(&self, x: &mut [f64; NV], first: usize) {
        self.forward_substitute_columns(core::slice::from_mut(x), first);
    }

    /// [`Self::forward_substitute`] of several vectors at once, each zero before `first`: every
    /// block of `U`'s rows is applied to all of them before the next, so that it is read once
    /// and the vectors' independent chains overlap. Each vector's result is the one of
    /// `forward_substitute` with its own `first`, to the bit.
    #[inline(always)]
    pub(super) fn forward_substitute_columns(&self, xs: &mut [[f64; NV]], first: usize) {
        // Blocks on a fixed grid (multiples of `BLOCK`), whatever `first`: the rounding of a
        // vector's result does not depend on the others' `first`.
        let mut k = first - first % BLOCK;
        while let (Some(rows), Some(inverse)) = (self.u.get(k..k + BLOCK), self.inverse_diagonal.get(k..k + BLOCK)) {
            for x in xs.iter_mut() {
                let Some((head, rest)) = x.get_mut(k..).and_then(|t| t.split_at_mut_checked(BLOCK)) else {
                    continue;
                };
                if head.iter().all(|v| *v == 0.0) {
                    continue; // A zero block stays zero and updates nothing.
                }
                let mut xb = [0.0; BLOCK];
                for j in 0..BLOCK {
                    let partial: f64 = (0..j).map(|p| rows[p][k + j] * xb[p]).sum();
                    xb[j] = (head[j] - partial) * inverse[j];
                }
                head.copy_from_slice(&xb);
                let tail = k + BLOCK;
                let (r0, r1, r2, r3) = (&rows[0][tail..], &rows[1][tail..], &rows[2][tail..], &rows[3][tail..]);
                for ((((xi, &a), &b), &c), &d) in rest.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
                    *xi -= (a * xb[0] + b * xb[1]) + (c * xb[2] + d * xb[3]);
                }
            }
            k += BLOCK;
        }
        for (k, (row, &inverse)) in self.u.iter().zip(&self.inverse_diagonal).enumerate().skip(k) {
            for x in xs.iter_mut() {
                let xk = x[k] * inverse;
                x[k] = xk;
                if xk != 0.0 {
                    for (xi, &lik) in x[k + 1..].iter_mut().zip(&row[k + 1..]) {
                        *xi -= xk * lik;
                    }
                }
            }
        }
    }

    /// `x <- L^{-T} x` for an `x` that is zero from index `end` on (so is the result: `L^{-T}`
    /// is upper triangular), back substitution with the rows of `U = L^T`, [`BLOCK`] rows at a
    /// time from the bottom: their products with the part already solved are formed together
    /// ([`dot_block`]), then the small triangle of the block is solved. Cost `end^2 / 2`.
    #[inline(always)]
    pub(super) fn back_substitute(&self, x: &mut [f64; NV], end: usize) {
        let end = end.min(NV);
        let mut solved = end;
        while let Some(i0) = solved.checked_sub(BLOCK) {
            let (rows, inverse) = (&self.u[i0..solved], &self.inverse_diagonal[i0..solved]);
            let products = dot_block([&rows[0], &rows[1], &rows[2], &rows[3]], solved..end, x);
            for j in (0..BLOCK).rev() {
                let i = i0 + j;
                let partial: f64 = (j + 1..BLOCK).map(|p| rows[j][i0 + p] * x[i0 + p]).sum();
                x[i] = (x[i] - products[j] - partial) * inverse[j];
            }
            solved = i0;
        }
        for (i, (row, &inverse)) in self.u.iter().zip(&self.inverse_diagonal).enumerate().take(solved).rev() {
            x[i] = (x[i] - dot(&row[i + 1..end], &x[i + 1..end])) * inverse;
        }
    }
}

/// `Err(NotConvex)` when a diagonal entry of the factor is not above `sqrt(NV eps)` times the
/// largest: the pivot test of [`cholesky`] in the factor's scale.
fn check_diagonal<const NV: usize>(diagonal: impl Fn(usize) -> f64) -> Result<(), QpStatus> {
    let max_diagonal = (0..NV).map(&diagonal).fold(0.0, f64::max);
    let min_diagonal = (NV as f64 * f64::EPSILON).sqrt() * max_diagonal;
    if (0..NV).any(|i| diagonal(i) <= min_diagonal) { Err(QpStatus::NotConvex) } else { Ok(()) }
}

/// Columns (rows of `U`) per block of the triangular solves.
const BLOCK: usize = 4;

/// `rows[j][range]^T x[range]` for the four rows at once: four independent sums, each over
/// four lanes, in one pass over `x`.
#[inline(always)]
fn dot_block<const NV: usize>(
    rows: [&[f64; NV]; BLOCK],
    range: core::ops::Range<usize>,
    x: &[f64; NV],
) -> [f64; BLOCK] {
    let (Some(x), Some(r0), Some(r1), Some(r2), Some(r3)) = (
        x.get(range.clone()),
        rows[0].get(range.clone()),
        rows[1].get(range.clone()),
        rows[2].get(range.clone()),
        rows[3].get(range),
    ) else {
        return [0.0; BLOCK];
    };
    const LANES: usize = 4;
    let mut lanes = [[0.0; LANES]; BLOCK];
    let chunks = x.chunks_exact(LANES).zip(r0.chunks_exact(LANES)).zip(r1.chunks_exact(LANES));
    let chunks = chunks.zip(r2.chunks_exact(LANES)).zip(r3.chunks_exact(LANES));
    for ((((xc, a), b), c), d) in chunks {
        for l in 0..LANES {
            lanes[0][l] += a[l] * xc[l];
            lanes[1][l] += b[l] * xc[l];
            lanes[2][l] += c[l] * xc[l];
            lanes[3][l] += d[l] * xc[l];
        }
    }
    let tail = x.len() - x.len() % LANES;
    let mut sums = [0.0; BLOCK];
    for (j, (row, sum)) in [r0, r1, r2, r3].iter().zip(sums.iter_mut()).enumerate() {
        let rest: f64 = row[tail..].iter().zip(&x[tail..]).map(|(a, b)| a * b).sum();
        *sum = (lanes[j][0] + lanes[j][1]) + (lanes[j][2] + lanes[j][3]) + rest;
    }
    sums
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
        subtract_outer_product(v, core::slice::from_mut(w), k + 1);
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

/// Whether every entry is finite: `0 x` is 0 for a finite `x` and NaN for an infinite or NaN
/// one, summed in [`DOT_LANES`] independent lanes, one pass without early exit that the
/// compiler vectorizes (`iter().all(..)` stops at the first failure and runs one entry at a
/// time).
#[inline]
pub(crate) fn all_finite(v: &[f64]) -> bool {
    let chunks = v.chunks_exact(DOT_LANES);
    let tail: f64 = chunks.remainder().iter().map(|x| x * 0.0).sum();
    let mut lanes = [0.0; DOT_LANES];
    for chunk in chunks {
        for (lane, x) in lanes.iter_mut().zip(chunk) {
            *lane += x * 0.0;
        }
    }
    lanes.iter().sum::<f64>() + tail == 0.0
}

/// Independent partial sums in [`dot`]: a sequential sum waits for each addition's latency;
/// eight chains keep the vector units busy.
const DOT_LANES: usize = 8;

/// `a^T b` over the common length.
#[inline(always)]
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
    fn factor_and_solves_reproduce_h() {
        check_factor_and_solves::<NV>();
        check_factor_and_solves::<7>();
    }

    fn check_factor_and_solves<const NV: usize>() {
        let mut rng = StdRng::seed_from_u64(3);
        let h = random_hessian::<NV>(&mut rng);
        let mut factor = bytemuck::zeroed_box::<Factor<NV>>();
        factor.factor(&h).expect("PD");
        let scale = h.iter().flatten().fold(0.0, |m: f64, v| m.max(v.abs()));
        for i in 0..NV {
            for j in 0..NV {
                let llt: f64 = (0..NV).map(|k| factor.u[k][i] * factor.u[k][j]).sum();
                assert!((llt - h[i][j]).abs() < 1e-12 * scale, "L L^T [{i}][{j}]");
            }
        }
        // H (L^{-T} L^{-1} b) = b, also for a b that starts late (the `first` shortcut).
        for first in [0, NV / 2, NV - 1] {
            let mut b = [0.0; NV];
            b[first..].iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
            let mut x = b;
            factor.forward_substitute(&mut x, first);
            factor.back_substitute(&mut x, NV);
            for i in 0..NV {
                assert!((dot(&h[i], &x) - b[i]).abs() < 1e-10, "H H^-1 b [{i}], first {first}");
            }
            // A vector that ends early: the short back substitution is the full one (to
            // rounding: the dot products group their terms differently).
            let end = NV - first;
            let mut short = [0.0; NV];
            short[..end].iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
            let mut full = short;
            factor.back_substitute(&mut short, end);
            factor.back_substitute(&mut full, NV);
            let difference = short.iter().zip(&full).fold(0.0, |m: f64, (a, b)| m.max((a - b).abs()));
            assert!(difference < 1e-13, "back substitution ending at {end}: {difference:e}");
            assert!(short[end..].iter().all(|v| *v == 0.0));
            let mut z = [0.0; NV];
            factor.solve_unconstrained(&b, &mut z);
            for i in 0..NV {
                assert!((dot(&h[i], &z) + b[i]).abs() < 1e-10, "H z = -g [{i}]");
            }
        }
    }
}
