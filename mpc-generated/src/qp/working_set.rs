//! The working set and its factorization, updated by orthogonal transformations when a
//! constraint is added or dropped.
//!
//! `N` holds the unit normals of the `len` working constraints (oriented, `n^T z >= b`), in
//! order. With `H = L L^T`, the factorization is the thin `Q1 R` of `L^{-1} N`: `Q1`
//! (`NV x len`, orthonormal columns) and `R` (`len x len`, upper triangular). Goldfarb and
//! Idnani's `J = L^{-T} Q` is never stored: its first `len` columns `J1 = L^{-T} Q1` enter
//! only through products (`J1^T g = Q1^T L^{-1} g`, `J1 w = L^{-T} (Q1 w)`), each one
//! triangular solve with `L`, and the complement `J2` reduces to `L` and `J1`
//! (`J2 J2^T = H^{-1} - J1 J1^T`). So nothing cubic is ever computed, and re-factoring the
//! working set after new matrices costs one forward substitution and a Gram-Schmidt
//! projection per member, with no back substitution.
//!
//! The *candidate* is the constraint being added. Loading it computes `w = L^{-1} n` (one
//! forward substitution, from the first nonzero of `n`), its coordinates `d1 = Q1^T w` and the
//! remainder `w - Q1 d1` by Gram-Schmidt with one re-orthogonalization (twice is enough), whose
//! norm is the pivot `d[len]`. The normalized remainder is stored as column `len` of `Q`; its
//! `L^{-T}` image (one back substitution, [`WorkingSet::step_direction`]) is the primal step
//! direction. The coordinates are kept up to date under every later rotation, so they are
//! computed once per added constraint. The projections and the back substitution run over the
//! nonzero range of the vectors, so a bound whose `L^{-1} e_i` is short costs what its nonzeros
//! cost.

use bytemuck::Zeroable;
#[cfg(not(feature = "std"))]
use windmpc_model::float::Float;

use super::factor::{Factor, dot};
use super::rows::{Constraint, RowKind};
use super::{DEPENDENCE_TOL, DUAL_STEP_TOL, MULTIPLIER_TOL};

/// The plane rotation `x' = c x + s y, y' = c y - s x`.
#[derive(Clone, Copy)]
struct Rotation {
    c: f64,
    s: f64,
}

impl Rotation {
    /// The rotation that maps `(x, y)` to `(rho, 0)`, `rho = sqrt(x^2 + y^2)`, and `rho`.
    /// (Not `hypot`: its overflow guard costs more than the rest of the rotation, and the
    /// entries here are bounded by `|L^{-1} n|`, far from overflow.)
    #[inline(always)]
    fn zeroing(x: f64, y: f64) -> (Self, f64) {
        let rho = (x * x + y * y).sqrt();
        if rho == 0.0 { (Self { c: 1.0, s: 0.0 }, 0.0) } else { (Self { c: x / rho, s: y / rho }, rho) }
    }

    #[inline(always)]
    fn apply(self, x: &mut f64, y: &mut f64) {
        let rotated_x = self.c * *x + self.s * *y;
        *y = self.c * *y - self.s * *x;
        *x = rotated_x;
    }

    #[inline(always)]
    fn apply_to_slices(self, xs: &mut [f64], ys: &mut [f64]) {
        for (x, y) in xs.iter_mut().zip(ys.iter_mut()) {
            self.apply(x, y);
        }
    }
}

/// The index range outside which `x` is zero (empty when `x` is).
#[inline(always)]
fn support(x: &[f64]) -> core::ops::Range<usize> {
    let start = x.iter().position(|v| *v != 0.0).unwrap_or(x.len());
    let end = x.iter().rposition(|v| *v != 0.0).map_or(start, |i| i + 1);
    start..end
}

/// Classical Gram-Schmidt of `w` against the orthonormal columns `q1`, twice (twice is
/// enough): each pass forms all the coordinates `e = Q1^T w` against the same `w`, adds them
/// to `d`, and subtracts `Q1 e`, four columns at a time; `w` is left as the remainder.
/// The products run over the nonzero range of `w` only, and a column whose coordinate is zero
/// is not subtracted: a bound whose `L^{-1} e_i` is short (a late variable, or a block of `L`
/// that is diagonal, like the elastic QP's slacks) costs what its nonzeros cost.
#[inline(always)]
fn orthogonalize<const NV: usize>(q1: &[[f64; NV]], w: &mut [f64; NV], d: &mut [f64; NV]) {
    for _ in 0..2 {
        let range = support(w);
        let mut e = [0.0; NV];
        for (ek, column) in e.iter_mut().zip(q1) {
            *ek = dot(&column[range.clone()], &w[range.clone()]);
        }
        let (blocks, rest) = q1.as_chunks::<4>();
        let (e_blocks, e_rest) = e[..q1.len()].as_chunks::<4>();
        for (columns, e4) in blocks.iter().zip(e_blocks) {
            if *e4 == [0.0; 4] {
                continue;
            }
            let [c0, c1, c2, c3] = columns;
            for ((((wi, &a), &b), &c), &f) in w.iter_mut().zip(c0).zip(c1).zip(c2).zip(c3) {
                *wi -= (e4[0] * a + e4[1] * b) + (e4[2] * c + e4[3] * f);
            }
        }
        for (column, &ek) in rest.iter().zip(e_rest) {
            if ek != 0.0 {
                for (wi, &qi) in w.iter_mut().zip(column) {
                    *wi -= ek * qi;
                }
            }
        }
        for (dk, ek) in d.iter_mut().zip(&e[..q1.len()]) {
            *dk += ek;
        }
    }
}

/// Mutable access to two distinct entries `lo < hi` of a slice.
fn pair_mut<T>(items: &mut [T], lo: usize, hi: usize) -> Option<(&mut T, &mut T)> {
    let (head, tail) = items.split_at_mut_checked(hi)?;
    Some((head.get_mut(lo)?, tail.first_mut()?))
}

/// How a candidate constraint's normal is given.
#[derive(Clone, Copy)]
pub(super) enum Normal<'a, const NV: usize> {
    /// `sign * e_index`.
    Unit { index: usize, sign: f64 },
    /// `sign * row`.
    Dense { row: &'a [f64; NV], sign: f64 },
}

impl<const NV: usize> Normal<'_, NV> {
    /// `n^T z`.
    pub(super) fn dot(&self, z: &[f64; NV]) -> f64 {
        match *self {
            Normal::Unit { index, sign } => sign * z.get(index).copied().unwrap_or(0.0),
            Normal::Dense { row, sign } => sign * dot(row, z),
        }
    }
}

/// The constraint whose multiplier limits a dual step first, and that step length.
pub(super) struct Blocking {
    pub(super) position: usize,
    pub(super) step: f64,
}

/// The working constraints, their multipliers, the factorization `Q1`, `J1`, `R`, and the
/// candidate.
#[derive(Zeroable)]
pub(super) struct WorkingSet<const NV: usize, const NC: usize> {
    /// `Q`, column-major: columns `0..len` are `Q1`; column `len` (and, after a drop while a
    /// candidate is loaded, `len + 1`) holds the candidate's remainder direction.
    q: [[f64; NV]; NV],
    /// The candidate's primal step direction `L^{-T} Q[:, len]`, computed by
    /// [`Self::step_direction`].
    direction: [f64; NV],
    /// `R`, column-major: `r[k][i] = R_ik` for `i <= k < len`.
    r: [[f64; NV]; NV],
    /// The working constraints, in the order of `R`'s columns.
    members: [Constraint; NV],
    /// Their multipliers `u` (oriented: `H z + g = N u`, `u >= 0` for inequalities).
    multipliers: [f64; NV],
    /// Coordinates `d = Q^T L^{-1} n` of the candidate normal; zero beyond `candidate_extent`.
    candidate: [f64; NV],
    /// The last index at which `candidate` may be nonzero (stored columns `0..=extent`).
    candidate_extent: usize,
    /// Euclidean norm of `candidate` (`|L^{-1} n|`, invariant under rotations).
    candidate_norm: f64,
    /// Scratch: `L^{-1} n`; `J1^T g` in [`Self::minimize_on_working_set`].
    scratch: [f64; NV],
    len: usize,
    is_bound_member: [bool; NV],
    is_general_member: [bool; NC],
    /// The members a solve started from, for [`Self::restore_saved`].
    saved_members: [Constraint; NV],
    saved_len: usize,
}

impl<const NV: usize, const NC: usize> WorkingSet<NV, NC> {
    pub(super) fn len(&self) -> usize {
        self.len
    }

    /// The working constraints with their (oriented) multipliers.
    pub(super) fn members(&self) -> impl Iterator<Item = (Constraint, f64)> + '_ {
        self.members.iter().copied().zip(self.multipliers.iter().copied()).take(self.len)
    }

    pub(super) fn contains(&self, kind: RowKind, index: usize) -> bool {
        let flags: &[bool] = match kind {
            RowKind::Bound => &self.is_bound_member,
            RowKind::General => &self.is_general_member,
        };
        flags.get(index).copied().unwrap_or(false)
    }

    fn set_membership(&mut self, constraint: Constraint, is_member: bool) {
        let flags: &mut [bool] = match constraint.kind {
            RowKind::Bound => &mut self.is_bound_member,
            RowKind::General => &mut self.is_general_member,
        };
        if let Some(flag) = flags.get_mut(constraint.index) {
            *flag = is_member;
        }
    }

    /// Empties the working set.
    pub(super) fn reset(&mut self) {
        self.len = 0;
        self.candidate_extent = 0;
        self.is_bound_member.fill(false);
        self.is_general_member.fill(false);
    }

    /// Replaces the members by `constraints` (at most `NV`), without factorizing them: the
    /// caller must [`Self::refactor`] before using them.
    pub(super) fn seed(&mut self, constraints: impl Iterator<Item = Constraint>) {
        self.reset();
        for (member, constraint) in self.members.iter_mut().zip(constraints) {
            *member = constraint;
            self.len += 1;
        }
    }

    /// Remembers the current members (not their factorization): what [`Self::restore_saved`]
    /// goes back to. Cost `O(len)`.
    pub(super) fn save(&mut self) {
        let len = self.len;
        self.saved_members[..len].copy_from_slice(&self.members[..len]);
        self.saved_len = len;
    }

    /// Goes back to the members of the last [`Self::save`]. Their factorization is stale: the
    /// caller must [`Self::refactor`] before using it.
    pub(super) fn restore_saved(&mut self) {
        let len = self.saved_len;
        self.members[..len].copy_from_slice(&self.saved_members[..len]);
        self.len = len;
    }

    /// Re-adds the constraints of the current working set, in order, to a fresh factorization
    /// (used after new matrices). Only the factorization is built: no primal or dual step.
    /// Constraints that `keep` rejects or that are linearly dependent on the ones before are
    /// left out. `normal` gives each constraint's normal.
    ///
    /// Blocked: the kept normals are written into the columns of `Q` and all forward-substituted
    /// at once ([`Factor::forward_substitute_columns`]); then each is orthogonalized against the
    /// ones accepted before it, as [`Self::load_candidate`] does. The result is the one of
    /// loading and appending them one by one.
    #[inline(always)]
    pub(super) fn refactor<'n>(
        &mut self,
        factor: &Factor<NV>,
        keep: impl Fn(Constraint) -> bool,
        normal: impl Fn(Constraint) -> Normal<'n, NV>,
    ) {
        let previous_len = self.len;
        self.reset();
        // Kept members in order at the front (position `kept <= i`), their normals as columns.
        let (mut kept, mut first) = (0, NV);
        for i in 0..previous_len {
            let (Some(&constraint), true) = (self.members.get(i), kept < NV) else {
                break;
            };
            if !keep(constraint) {
                continue;
            }
            let (Some(member), Some(column)) = (self.members.get_mut(kept), self.q.get_mut(kept)) else {
                break;
            };
            *member = constraint;
            match normal(constraint) {
                Normal::Unit { index, sign } => {
                    column.fill(0.0);
                    if let Some(entry) = column.get_mut(index) {
                        *entry = sign;
                    }
                    first = first.min(index);
                }
                Normal::Dense { row, sign } => {
                    for (entry, &value) in column.iter_mut().zip(row) {
                        *entry = sign * value;
                    }
                    first = 0;
                }
            }
            kept += 1;
        }
        factor.forward_substitute_columns(&mut self.q[..kept], first);
        // Column `j` moves to position `len <= j` and is accepted there if independent; the
        // append writes `members[len]`, which was read already.
        for j in 0..kept {
            let len = self.len;
            let constraint = self.members[j];
            if j != len {
                self.q.copy_within(j..j + 1, len);
            }
            let (q1, rest) = self.q.split_at_mut(len);
            let Some(w) = rest.first_mut() else {
                break;
            };
            self.candidate_norm = dot(w, w).sqrt();
            self.candidate.fill(0.0);
            orthogonalize(q1, w, &mut self.candidate);
            let remainder = dot(w, w).sqrt();
            if Self::independent(len, remainder, self.candidate_norm) {
                let scale = 1.0 / remainder;
                w.iter_mut().for_each(|v| *v *= scale);
                self.candidate[len] = remainder;
                self.candidate_extent = len;
                self.append_candidate(constraint, 0.0);
            }
        }
    }

    /// Drops the members that `keep` rejects (factorization kept up to date).
    #[inline(always)]
    pub(super) fn retain(&mut self, keep: impl Fn(Constraint) -> bool) {
        for position in (0..self.len).rev() {
            if !keep(self.members[position]) {
                self.remove(position);
            }
        }
    }

    /// The inequality member with the most negative multiplier below
    /// `-MULTIPLIER_TOL * max(1, |u|_inf)`, if any: the one to drop to regain dual feasibility.
    #[inline(always)]
    pub(super) fn most_negative_multiplier(&self, is_equality: impl Fn(Constraint) -> bool) -> Option<usize> {
        let scale = self.members().fold(1.0, |m: f64, (_, u)| m.max(u.abs()));
        self.members()
            .enumerate()
            .filter(|&(_, (constraint, u))| u < -MULTIPLIER_TOL * scale && !is_equality(constraint))
            .min_by(|(_, (_, a)), (_, (_, b))| a.total_cmp(b))
            .map(|(position, _)| position)
    }

    /// Loads the constraint about to be added: `w = L^{-1} n`, `d1 = Q1^T w`, the remainder
    /// `w - Q1 d1` (re-orthogonalized once, [`orthogonalize`]) as column `len` of `Q` with its
    /// norm as `d[len]`.
    /// Cost `NV^2 / 2` (the forward substitution, less for a bound on a late variable) +
    /// `4 len NV`.
    #[inline(always)]
    pub(super) fn load_candidate(&mut self, normal: Normal<'_, NV>, factor: &Factor<NV>) {
        let len = self.len;
        let w = &mut self.scratch;
        match normal {
            Normal::Unit { index, sign } => {
                w.fill(0.0);
                if let Some(wi) = w.get_mut(index) {
                    *wi = sign;
                }
                factor.forward_substitute(w, index);
            }
            Normal::Dense { row, sign } => {
                for (wi, &ri) in w.iter_mut().zip(row) {
                    *wi = sign * ri;
                }
                factor.forward_substitute(w, 0);
            }
        }
        self.candidate_norm = dot(w, w).sqrt();
        self.candidate.fill(0.0);
        orthogonalize(&self.q[..len], w, &mut self.candidate);
        self.candidate_extent = len;
        let (Some(q_column), Some(pivot)) = (self.q.get_mut(len), self.candidate.get_mut(len)) else {
            return; // `len == NV`: every normal is dependent, there is no remainder.
        };
        let remainder = dot(w, w).sqrt();
        *pivot = remainder;
        let scale = if remainder > 0.0 { 1.0 / remainder } else { 0.0 };
        for (qi, &wi) in q_column.iter_mut().zip(w.iter()) {
            *qi = wi * scale;
        }
    }

    /// Rotates the stored columns `len..=extent` of `Q` so that `d_k = 0` for `k > len` and
    /// returns the pivot `d_len` (0 when the working set already has `NV` members). Then the
    /// primal step direction is `pivot * p` with `p = L^{-T} Q[:, len]`
    /// ([`Self::step_direction`]), and `n^T (pivot * p) = pivot^2`.
    /// Right after [`Self::load_candidate`] there is nothing to rotate; after a drop, one
    /// rotation merges the freed column with the candidate's.
    #[inline(always)]
    pub(super) fn reduce_candidate(&mut self) -> f64 {
        for hi in (self.len + 1..=self.candidate_extent.min(NV - 1)).rev() {
            let lo = hi - 1;
            let Some((d_lo, d_hi)) = pair_mut(&mut self.candidate, lo, hi) else {
                continue;
            };
            if *d_hi == 0.0 {
                continue;
            }
            let (rotation, rho) = Rotation::zeroing(*d_lo, *d_hi);
            (*d_lo, *d_hi) = (rho, 0.0);
            if let Some((column_lo, column_hi)) = pair_mut(&mut self.q, lo, hi) {
                rotation.apply_to_slices(column_lo, column_hi);
            }
        }
        self.candidate_extent = self.len;
        self.candidate.get(self.len).copied().unwrap_or(0.0)
    }

    /// Whether the candidate is numerically independent of the working normals: its component
    /// outside their span, `|pivot|`, exceeds `DEPENDENCE_TOL * |d|` (in the `H^{-1}` metric).
    pub(super) fn is_independent(&self, pivot: f64) -> bool {
        Self::independent(self.len, pivot, self.candidate_norm)
    }

    /// [`Self::is_independent`] for a working set of `len` members and a candidate of norm
    /// `norm`.
    fn independent(len: usize, pivot: f64, norm: f64) -> bool {
        len < NV && pivot.abs() > DEPENDENCE_TOL * norm
    }

    /// `L^{-T} Q[:, len]`: the primal step direction, up to the factor `pivot` (after
    /// [`Self::reduce_candidate`]). One back substitution over the nonzero range of the column,
    /// cost at most `NV^2 / 2`; `None` when the working set has `NV` members.
    #[inline(always)]
    pub(super) fn step_direction(&mut self, factor: &Factor<NV>) -> Option<&[f64; NV]> {
        let column = self.q.get(self.len)?;
        self.direction.copy_from_slice(column);
        factor.back_substitute(&mut self.direction, support(column).end);
        Some(&self.direction)
    }

    /// Solves `R r = d[0..len]` into `dual_step`: the candidate normal's projection onto the
    /// working normals, `n ~ N r`. Adding `t` to the candidate multiplier changes `u` by `-t r`.
    #[inline(always)]
    pub(super) fn dual_step(&self, dual_step: &mut [f64; NV]) {
        let len = self.len;
        dual_step.copy_from_slice(&self.candidate);
        for k in (0..len).rev() {
            let column = &self.r[k];
            let rk = dual_step[k] / column[k];
            dual_step[k] = rk;
            for (d, &rik) in dual_step[..k].iter_mut().zip(&column[..k]) {
                *d -= rk * rik;
            }
        }
        dual_step[len..].fill(0.0);
    }

    /// The inequality member whose multiplier reaches zero first along `u - t r`, if any
    /// (`is_equality` members are never dropped and not tested).
    #[inline(always)]
    pub(super) fn blocking(&self, dual_step: &[f64; NV], is_equality: impl Fn(Constraint) -> bool) -> Option<Blocking> {
        let scale = dual_step.iter().fold(1.0, |m: f64, r| m.max(r.abs()));
        let mut blocking: Option<Blocking> = None;
        for (position, ((constraint, u), &r)) in self.members().zip(dual_step).enumerate() {
            if r <= DUAL_STEP_TOL * scale || is_equality(constraint) {
                continue;
            }
            let step = u.max(0.0) / r;
            if blocking.as_ref().is_none_or(|b| step < b.step) {
                blocking = Some(Blocking { position, step });
            }
        }
        blocking
    }

    /// Applies the dual step `u <- u - t r`.
    pub(super) fn step_multipliers(&mut self, t: f64, dual_step: &[f64; NV]) {
        for (u, r) in self.multipliers.iter_mut().zip(dual_step).take(self.len) {
            *u -= t * r;
        }
    }

    /// Appends the candidate (after [`Self::reduce_candidate`]) with multiplier `multiplier`:
    /// `R` gains the column `d[0..=len]`, `Q1` the candidate's column.
    #[inline(always)]
    pub(super) fn append_candidate(&mut self, constraint: Constraint, multiplier: f64) {
        let len = self.len;
        let (Some(column), Some(member), Some(u)) =
            (self.r.get_mut(len), self.members.get_mut(len), self.multipliers.get_mut(len))
        else {
            return;
        };
        column[..=len].copy_from_slice(&self.candidate[..=len]);
        *member = constraint;
        *u = multiplier;
        self.len += 1;
        self.candidate_extent = self.len;
        self.set_membership(constraint, true);
    }

    /// Drops the member at `position`: its column leaves `R`, and rotations of rows `k, k+1` of
    /// `R` (with the same rotations of columns `k, k+1` of `Q` and entries of `d`)
    /// restore the triangular form; the freed column ends at `len - 1`, outside the new span.
    /// Cost `O(NV (len - position))`.
    #[inline(always)]
    pub(super) fn remove(&mut self, position: usize) {
        let len = self.len;
        if position >= len {
            return;
        }
        self.set_membership(self.members[position], false);
        self.r.copy_within(position + 1..len, position);
        self.members.copy_within(position + 1..len, position);
        self.multipliers.copy_within(position + 1..len, position);
        for k in position..len - 1 {
            let (rotation, rho) = Rotation::zeroing(self.r[k][k], self.r[k][k + 1]);
            (self.r[k][k], self.r[k][k + 1]) = (rho, 0.0);
            for column in &mut self.r[k + 1..len - 1] {
                let (x, y) = column.split_at_mut(k + 1);
                if let (Some(x), Some(y)) = (x.last_mut(), y.first_mut()) {
                    rotation.apply(x, y);
                }
            }
            if let Some((column_lo, column_hi)) = pair_mut(&mut self.q, k, k + 1) {
                rotation.apply_to_slices(column_lo, column_hi);
            }
            if let Some((d_lo, d_hi)) = pair_mut(&mut self.candidate, k, k + 1) {
                rotation.apply(d_lo, d_hi);
            }
        }
        self.len -= 1;
    }

    /// The minimizer of `1/2 z^T H z + g^T z` subject to `n_k^T z = b_k` for all members, and
    /// its multipliers (stored): with `v = L^{-1} g`, `y1 = R^{-T} b` and `w = y1 + Q1^T v`,
    /// `z = L^{-T} (Q1 w - v)` and `u = R^{-1} w` (Goldfarb-Idnani's `z = J [y1; -J2^T g]`
    /// with `J1 = L^{-T} Q1`, `J2 J2^T = H^{-1} - J1 J1^T`). One refinement step follows: the
    /// members' residuals `b - N^T z` are removed by `z += L^{-T} Q1 R^{-T} (b - N^T z)`
    /// (`N^T L^{-T} Q1 = R^T`), which keeps them at rounding level on ill-conditioned `H`,
    /// where `-H^{-1} g` and the correction cancel. Cost `NV^2` (the triangular solves with
    /// `L`) `+ 3 len NV`, and `NV^2 / 2` more for the refinement.
    #[inline(always)]
    pub(super) fn minimize_on_working_set<'n>(
        &mut self,
        g: &[f64; NV],
        rhs: impl Fn(Constraint) -> f64,
        normal: impl Fn(Constraint) -> Normal<'n, NV>,
        factor: &Factor<NV>,
        z: &mut [f64; NV],
    ) {
        let len = self.len;
        if len == 0 {
            factor.solve_unconstrained(g, z);
            return;
        }
        // z <- -v = -L^{-1} g.
        for (zi, &gi) in z.iter_mut().zip(g) {
            *zi = -gi;
        }
        factor.forward_substitute(z, 0);
        // y1 = R^{-T} b by forward substitution, then w = y1 + Q1^T v (R^{-1} applied below).
        let mut y = [0.0; NV];
        for k in 0..len {
            let column = &self.r[k];
            y[k] = (rhs(self.members[k]) - dot(&column[..k], &y[..k])) / column[k];
        }
        for ((u, &yk), column) in self.multipliers.iter_mut().zip(&y).zip(&self.q).take(len) {
            *u = yk - dot(column, z);
        }
        for (column, &uk) in self.q.iter().zip(&self.multipliers).take(len) {
            for (zi, &qik) in z.iter_mut().zip(column) {
                *zi += uk * qik;
            }
        }
        factor.back_substitute(z, NV);
        for k in (0..len).rev() {
            let column = &self.r[k];
            let uk = self.multipliers[k] / column[k];
            self.multipliers[k] = uk;
            for (u, &rik) in self.multipliers[..k].iter_mut().zip(&column[..k]) {
                *u -= uk * rik;
            }
        }
        // Refinement: t = R^{-T} (b - N^T z), z += L^{-T} Q1 t.
        for k in 0..len {
            let column = &self.r[k];
            let residual = rhs(self.members[k]) - normal(self.members[k]).dot(z);
            y[k] = (residual - dot(&column[..k], &y[..k])) / column[k];
        }
        let correction = &mut self.scratch;
        correction.fill(0.0);
        for (column, &tk) in self.q.iter().zip(&y).take(len) {
            for (ci, &qik) in correction.iter_mut().zip(column) {
                *ci += tk * qik;
            }
        }
        factor.back_substitute(correction, NV);
        for (zi, &ci) in z.iter_mut().zip(correction.iter()) {
            *zi += ci;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::rows::Side;
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    const NV: usize = 6;

    fn member(index: usize, kind: RowKind) -> Constraint {
        Constraint { kind, side: Side::Lower, index }
    }

    /// A random positive definite `H = M M^T + I / 2` and its factor.
    fn random_factor<const NV: usize>(rng: &mut StdRng) -> ([[f64; NV]; NV], Box<Factor<NV>>) {
        let mut m = [[0.0; NV]; NV];
        m.iter_mut().flatten().for_each(|v| *v = rng.random_range(-1.0..1.0));
        let mut h = [[0.0; NV]; NV];
        for i in 0..NV {
            for j in 0..NV {
                h[i][j] = dot(&m[i], &m[j]) + if i == j { 0.5 } else { 0.0 };
            }
        }
        let mut factor = bytemuck::zeroed_box::<Factor<NV>>();
        factor.factor(&h).expect("PD");
        (h, factor)
    }

    /// Checks `J1^T H J1 = I` and `J1^T N = R` for `J1 = L^{-T} Q1` and the current members.
    fn assert_invariants(
        ws: &WorkingSet<NV, 1>,
        h: &[[f64; NV]; NV],
        factor: &Factor<NV>,
        normals: &[(Constraint, [f64; NV])],
    ) {
        let len = ws.len();
        let mut j = ws.q;
        for column in &mut j {
            factor.back_substitute(column, NV);
        }
        for a in 0..len {
            for b in 0..len {
                let jhj: f64 = (0..NV).map(|i| j[a][i] * dot(&h[i], &j[b])).sum();
                let identity = if a == b { 1.0 } else { 0.0 };
                assert!((jhj - identity).abs() < 1e-12, "J^T H J [{a}][{b}] = {jhj}");
            }
        }
        for (k, (constraint, _)) in ws.members().enumerate() {
            let normal = &normals.iter().find(|(c, _)| *c == constraint).expect("known").1;
            for i in 0..len {
                let expected = if i <= k { ws.r[k][i] } else { 0.0 };
                let actual = dot(&j[i], normal);
                assert!((actual - expected).abs() < 1e-12, "member {k}, row {i}");
            }
        }
    }

    #[test]
    fn adds_and_drops_keep_the_factorization_invariants() {
        let mut rng = StdRng::seed_from_u64(11);
        let (h, factor) = random_factor::<NV>(&mut rng);
        let mut dense = [0.0; NV];
        dense.iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
        let unit = |i: usize| {
            let mut e = [0.0; NV];
            e[i] = 1.0;
            e
        };
        let normals = [
            (member(0, RowKind::General), dense),
            (member(3, RowKind::Bound), unit(3)),
            (member(1, RowKind::Bound), unit(1)),
            (member(5, RowKind::Bound), unit(5)),
        ];
        let mut ws = bytemuck::zeroed_box::<WorkingSet<NV, 1>>();
        ws.reset();
        let add = |ws: &mut WorkingSet<NV, 1>, (constraint, normal): &(Constraint, [f64; NV])| {
            let loaded = match constraint.kind {
                RowKind::Bound => Normal::Unit { index: constraint.index, sign: 1.0 },
                RowKind::General => Normal::Dense { row: normal, sign: 1.0 },
            };
            ws.load_candidate(loaded, &factor);
            let pivot = ws.reduce_candidate();
            assert!(ws.is_independent(pivot));
            ws.append_candidate(*constraint, 1.0);
        };
        for normal in &normals[..3] {
            add(&mut ws, normal);
        }
        assert_invariants(&ws, &h, &factor, &normals);
        ws.remove(1);
        assert!(!ws.contains(RowKind::Bound, 3) && ws.contains(RowKind::Bound, 1));
        assert_invariants(&ws, &h, &factor, &normals);
        add(&mut ws, &normals[3]);
        ws.remove(0);
        assert_invariants(&ws, &h, &factor, &normals);
        assert_eq!(ws.len(), 2);
        // A normal in the span of the members is dependent.
        ws.load_candidate(Normal::Unit { index: 5, sign: -1.0 }, &factor);
        let pivot = ws.reduce_candidate();
        assert!(!ws.is_independent(pivot));
    }

    /// The blocked re-factorization is loading and appending the members one by one, to the
    /// bit, dependent and rejected members left out alike.
    #[test]
    fn blocked_refactor_is_loading_one_by_one() {
        const NV: usize = 13;
        let mut rng = StdRng::seed_from_u64(12);
        let (_, factor) = random_factor::<NV>(&mut rng);
        let mut rows = [[0.0; NV]; 3];
        // Dense rows with leading zeros (the condensed state rows' shape), the third one the
        // sum of the first two: dependent.
        for (k, row) in rows.iter_mut().take(2).enumerate() {
            row[3 + 4 * k..].iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
        }
        rows[2] = std::array::from_fn(|i| rows[0][i] + rows[1][i]);
        let members = [
            Constraint { kind: RowKind::Bound, side: Side::Upper, index: 9 },
            Constraint { kind: RowKind::General, side: Side::Lower, index: 0 },
            Constraint { kind: RowKind::Bound, side: Side::Lower, index: 2 },
            Constraint { kind: RowKind::General, side: Side::Upper, index: 1 },
            Constraint { kind: RowKind::General, side: Side::Lower, index: 2 },
            Constraint { kind: RowKind::Bound, side: Side::Lower, index: 5 },
        ];
        let normal = |c: Constraint| match c.kind {
            RowKind::Bound => Normal::Unit { index: c.index, sign: c.side.orientation() },
            RowKind::General => Normal::Dense { row: &rows[c.index], sign: c.side.orientation() },
        };
        let keep = |c: Constraint| c.index != 5;
        let mut blocked = bytemuck::zeroed_box::<WorkingSet<NV, 3>>();
        blocked.seed(members.iter().copied());
        blocked.refactor(&factor, keep, normal);
        let mut one_by_one = bytemuck::zeroed_box::<WorkingSet<NV, 3>>();
        one_by_one.reset();
        for &c in members.iter().filter(|&&c| keep(c)) {
            one_by_one.load_candidate(normal(c), &factor);
            let pivot = one_by_one.reduce_candidate();
            if one_by_one.is_independent(pivot) {
                one_by_one.append_candidate(c, 0.0);
            }
        }
        assert_eq!(blocked.len(), 4, "the dependent row and the rejected bound are left out");
        assert_eq!(blocked.len(), one_by_one.len());
        for k in 0..blocked.len() {
            assert_eq!(blocked.members[k], one_by_one.members[k]);
            assert_eq!(blocked.q[k], one_by_one.q[k], "column {k} of Q");
            assert_eq!(blocked.r[k], one_by_one.r[k], "column {k} of R");
        }
        assert!(blocked.contains(RowKind::General, 1) && !blocked.contains(RowKind::General, 2));
    }
}
