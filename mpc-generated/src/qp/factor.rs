//! Matrix phase: the Cholesky factor of `H` and its inverse transpose `J0 = L^{-T}`, and the
//! unit-norm scaling of the rows of `C`.

use super::QpStatus;

/// Overwrites `l` with the lower Cholesky factor of `sym(H) = (H + H^T) / 2`, row-major
/// (`l[i][k] = L_ik` for `k <= i`, zero above the diagonal).
///
/// The symmetric part is exactly what the objective `1/2 z^T H z` sees. `Err(NotConvex)` when a
/// pivot is not above `NV * eps * max_i H_ii`, i.e. `H` is not numerically positive definite.
pub(super) fn cholesky<const NV: usize>(
    h: &[[f64; NV]; NV],
    l: &mut [[f64; NV]; NV],
) -> Result<(), QpStatus> {
    let max_diagonal = (0..NV).map(|i| h[i][i]).fold(0.0, f64::max);
    let min_pivot = NV as f64 * f64::EPSILON * max_diagonal;
    for i in 0..NV {
        for j in 0..=i {
            let symmetric = 0.5 * (h[i][j] + h[j][i]);
            let s = symmetric - dot(&l[i][..j], &l[j][..j]);
            l[i][j] = if i == j {
                if s.is_nan() || s <= min_pivot {
                    return Err(QpStatus::NotConvex);
                }
                s.sqrt()
            } else {
                s / l[j][j]
            };
        }
        l[i][i + 1..].fill(0.0);
    }
    Ok(())
}

/// Overwrites the lower triangular `L` (row-major, as left by [`cholesky`]) with `L^{-1}`,
/// row-major. Read column-major (`m[col][row]`), the same array is `L^{-T}`, upper triangular.
///
/// Column `k` of `L^{-1}` solves `L m = e_k` by forward substitution into `column`; it only needs
/// columns `>= k` of `L`, which are still intact when it is written back.
pub(super) fn invert_lower_in_place<const NV: usize>(
    l: &mut [[f64; NV]; NV],
    column: &mut [f64; NV],
) {
    for k in 0..NV {
        for i in k..NV {
            let unit = if i == k { 1.0 } else { 0.0 };
            column[i] = (unit - dot(&l[i][k..i], &column[k..i])) / l[i][i];
        }
        for (row, &value) in l.iter_mut().zip(column.iter()).skip(k) {
            row[k] = value;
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
