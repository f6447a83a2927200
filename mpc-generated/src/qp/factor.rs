//! Matrix phase: the Cholesky factor `L` of `H`, its inverse transpose `J0 = L^{-T}` formed on
//! first demand, and the unit-norm scaling of the rows of `C`.

use bytemuck::Zeroable;

use super::QpStatus;

/// The factorization of `H`: `L` with `H = L L^T` (always), and `J0 = L^{-T}` once some solve
/// has needed it for these matrices.
///
/// A solve with an empty working set needs only `L` (two triangular solves,
/// [`Self::solve_unconstrained`]); the first constraint added for a given `H` forms `J0`
/// (`NV^3 / 6` multiply-adds, [`Self::inverse_transpose`]), which later cold starts with the
/// same matrices reuse as it is.
#[derive(Zeroable)]
pub(super) struct Factor<const NV: usize> {
    /// `L`, row-major (`l[i][k] = L_ik` for `k <= i`), zero above the diagonal.
    l: [[f64; NV]; NV],
    /// `J0 = L^{-T}`, column-major (`l_inv_t[col][row]`, upper triangular); valid only when
    /// `inverse_ready`.
    l_inv_t: [[f64; NV]; NV],
    inverse_ready: bool,
}

impl<const NV: usize> Factor<NV> {
    /// Factors `sym(H)` (see [`cholesky`]); `J0` is formed on demand.
    pub(super) fn factor(&mut self, h: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        self.inverse_ready = false;
        cholesky(h, &mut self.l)
    }

    /// Takes `L` from the caller: its lower triangle (entries above the diagonal are ignored).
    ///
    /// `Err(NotConvex)` when an entry of the lower triangle is not finite, or a diagonal entry
    /// is not above `sqrt(NV eps) * max_k L_kk` (the pivot test of [`cholesky`], in `L`'s
    /// scale): `L L^T` would not be numerically positive definite.
    pub(super) fn set_cholesky(&mut self, l: &[[f64; NV]; NV]) -> Result<(), QpStatus> {
        self.inverse_ready = false;
        let lower = || l.iter().enumerate().flat_map(|(i, row)| &row[..=i]);
        if !lower().all(|v| v.is_finite()) {
            return Err(QpStatus::NotConvex);
        }
        let max_diagonal = (0..NV).map(|i| l[i][i]).fold(0.0, f64::max);
        let min_diagonal = (NV as f64 * f64::EPSILON).sqrt() * max_diagonal;
        if (0..NV).any(|i| l[i][i] <= min_diagonal) {
            return Err(QpStatus::NotConvex);
        }
        for (i, (row, given)) in self.l.iter_mut().zip(l).enumerate() {
            row[..=i].copy_from_slice(&given[..=i]);
            row[i + 1..].fill(0.0);
        }
        Ok(())
    }

    /// `z = -H^{-1} g`, the unconstrained minimizer: `L w = g`, then `L^T z = -w`. Cost `NV^2`.
    pub(super) fn solve_unconstrained(&self, g: &[f64; NV], z: &mut [f64; NV]) {
        for (i, row) in self.l.iter().enumerate() {
            z[i] = (g[i] - dot(&row[..i], &z[..i])) / row[i];
        }
        z.iter_mut().for_each(|v| *v = -*v);
        // Column-oriented back substitution: row `i` of `L` is column `i` of `L^T`.
        for (i, row) in self.l.iter().enumerate().rev() {
            let zi = z[i] / row[i];
            z[i] = zi;
            for (zk, &lik) in z[..i].iter_mut().zip(&row[..i]) {
                *zk -= zi * lik;
            }
        }
    }

    /// `J0 = L^{-T}`, column-major, formed the first time it is asked for after new matrices.
    pub(super) fn inverse_transpose(&mut self) -> &[[f64; NV]; NV] {
        if !self.inverse_ready {
            invert_transpose(&self.l, &mut self.l_inv_t);
            self.inverse_ready = true;
        }
        &self.l_inv_t
    }
}

/// Writes `L^{-T}` column-major into `out` (`out[col][row]`, zero below the diagonal), i.e. the
/// rows of `L^{-1}`: row `c` of `L^{-1}` solves `L^T x = e_c`, nonzero in `x[..=c]` only, by
/// column-oriented back substitution (contiguous updates with rows of `L`). Cost `NV^3 / 6`.
fn invert_transpose<const NV: usize>(l: &[[f64; NV]; NV], out: &mut [[f64; NV]; NV]) {
    for (c, x) in out.iter_mut().enumerate() {
        x.fill(0.0);
        x[c] = 1.0;
        for (i, row) in l.iter().enumerate().take(c + 1).rev() {
            let xi = x[i] / row[i];
            x[i] = xi;
            for (xk, &lik) in x[..i].iter_mut().zip(&row[..i]) {
                *xk -= xi * lik;
            }
        }
    }
}

/// Overwrites `l` with the lower Cholesky factor of `sym(H) = (H + H^T) / 2`, row-major
/// (`l[i][k] = L_ik` for `k <= i`, zero above the diagonal).
///
/// The symmetric part is exactly what the objective `1/2 z^T H z` sees. `Err(NotConvex)` when a
/// pivot is not above `NV * eps * max_i H_ii`, i.e. `H` is not numerically positive definite.
fn cholesky<const NV: usize>(h: &[[f64; NV]; NV], l: &mut [[f64; NV]; NV]) -> Result<(), QpStatus> {
    let max_diagonal = (0..NV).map(|i| h[i][i]).fold(0.0, f64::max);
    let min_pivot = NV as f64 * f64::EPSILON * max_diagonal;
    for i in 0..NV {
        let (above, rest) = l.split_at_mut(i);
        let Some(row) = rest.first_mut() else {
            break;
        };
        for (j, value) in row.iter_mut().enumerate().take(i) {
            *value = 0.5 * (h[i][j] + h[j][i]);
        }
        cholesky_row(above, &mut row[..i]);
        let pivot = h[i][i] - dot(&row[..i], &row[..i]);
        if pivot.is_nan() || pivot <= min_pivot {
            return Err(QpStatus::NotConvex);
        }
        row[i] = pivot.sqrt();
        row[i + 1..].fill(0.0);
    }
    Ok(())
}

/// Rows of `L` handled together by [`cholesky_row`].
const ROW_BLOCK: usize = 4;

/// Turns `row` (entries `0..i` of row `i` of `sym(H)`) into row `i` of `L` left of the
/// diagonal, given the rows `above` (`0..i`) of `L`: `L_ij = (H_ij - L_i[..j] . L_j[..j]) / L_jj`.
///
/// `ROW_BLOCK` rows `j..j + ROW_BLOCK` at a time: their products with the finished part
/// `L_i[..j]` ([`dot_block`], contiguous, four accumulators), then the small triangle inside
/// the block by short dot products.
fn cholesky_row<const NV: usize>(above: &[[f64; NV]], row: &mut [f64]) {
    let mut blocks = above.chunks_exact(ROW_BLOCK);
    let mut j = 0;
    for block in blocks.by_ref() {
        let (done, pending) = row.split_at_mut(j);
        let sums = dot_block(done, block);
        for (t, (l_j, sum)) in block.iter().zip(sums).enumerate() {
            let inside = dot(&pending[..t], &l_j[j..j + t]);
            pending[t] = (pending[t] - sum - inside) / l_j[j + t];
        }
        j += ROW_BLOCK;
    }
    for l_j in blocks.remainder() {
        row[j] = (row[j] - dot(&row[..j], &l_j[..j])) / l_j[j];
        j += 1;
    }
}

/// Lanes of each accumulator in [`dot_block`]: four independent sums per row (two SSE2
/// registers) hide the addition latency.
const DOT_BLOCK_LANES: usize = 4;

/// `a . b_t[..a.len()]` for the rows `b_t` of `block` (at most `ROW_BLOCK`).
fn dot_block<const NV: usize>(a: &[f64], block: &[[f64; NV]]) -> [f64; ROW_BLOCK] {
    let n = a.len();
    let split = n - n % DOT_BLOCK_LANES;
    let mut sums = [0.0; ROW_BLOCK];
    for (sum, b) in sums.iter_mut().zip(block) {
        let (b_main, b_tail) = b[..n].split_at(split);
        let mut lane = [0.0; DOT_BLOCK_LANES];
        for (x, y) in a[..split]
            .chunks_exact(DOT_BLOCK_LANES)
            .zip(b_main.chunks_exact(DOT_BLOCK_LANES))
        {
            for ((acc, xk), yk) in lane.iter_mut().zip(x).zip(y) {
                *acc += xk * yk;
            }
        }
        *sum = lane.iter().sum::<f64>() + dot(&a[split..], b_tail);
    }
    sums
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
        let scale = if *row_norm > 0.0 {
            1.0 / *row_norm
        } else {
            0.0
        };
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
    let tail: f64 = (a_chunks.remainder().iter().zip(b_chunks.remainder()))
        .map(|(x, y)| x * y)
        .sum();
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
    fn random_hessian(rng: &mut StdRng) -> Box<[[f64; NV]; NV]> {
        let mut m = bytemuck::zeroed_box::<[[f64; NV]; NV]>();
        m.iter_mut()
            .flatten()
            .for_each(|v| *v = rng.random_range(-1.0..1.0));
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
        let h = random_hessian(&mut StdRng::seed_from_u64(3));
        let mut factor = bytemuck::zeroed_box::<Factor<NV>>();
        factor.factor(&h).expect("PD");
        let scale = h.iter().flatten().fold(0.0, |m: f64, v| m.max(v.abs()));
        for i in 0..NV {
            for j in 0..NV {
                let llt = dot(&factor.l[i], &factor.l[j]);
                assert!((llt - h[i][j]).abs() < 1e-12 * scale, "L L^T [{i}][{j}]");
            }
        }
        let l = factor.l;
        let l_inv_t = factor.inverse_transpose();
        for i in 0..NV {
            for j in 0..NV {
                // (L^T L^{-T})_ij = sum_k L_ki (L^{-T})_kj.
                let product: f64 = (0..NV).map(|k| l[k][i] * l_inv_t[j][k]).sum();
                let identity = if i == j { 1.0 } else { 0.0 };
                assert!((product - identity).abs() < 1e-12, "L^T L^(-T) [{i}][{j}]");
            }
        }
    }

    /// Timing of the matrix phase kernels (release, never asserted):
    /// `cargo test -p mpc-generated --release --lib factor_timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn factor_timing() {
        let h = random_hessian(&mut StdRng::seed_from_u64(5));
        let mut factor = bytemuck::zeroed_box::<Factor<NV>>();
        let (mut cholesky, mut inverse) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..200 {
            let start = std::time::Instant::now();
            factor.factor(std::hint::black_box(&h)).expect("PD");
            cholesky = cholesky.min(start.elapsed().as_secs_f64());
            let start = std::time::Instant::now();
            std::hint::black_box(factor.inverse_transpose());
            inverse = inverse.min(start.elapsed().as_secs_f64());
        }
        println!(
            "NV = {NV}: cholesky {:.1} us, inverse {:.1} us (fastest of 200)",
            cholesky * 1e6,
            inverse * 1e6
        );
    }
}
