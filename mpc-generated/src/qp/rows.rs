//! Constraint rows as the solver sees them: unit normals, one side active at a time, and the
//! bounds of one `solve` call, validated once.
//!
//! Every row is scaled to a unit normal: a box row is `e_i` already, a general row `c_j` is
//! divided by `|c_j|` (in `set_matrices`), and its bounds are divided by the same norm here. An
//! active side is written in the Goldfarb-Idnani orientation `n^T z >= b`: `n = a, b = lower` for a
//! lower side and `n = -a, b = -upper` for an upper side.

use bytemuck::Zeroable;

use super::{FEASIBILITY_TOL, QpStatus};

/// Whether a row bounds one variable (normal `e_i`) or is a row of `C`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Zeroable)]
#[repr(u8)]
pub(super) enum RowKind {
    Bound = 0,
    General = 1,
}

/// The side of a two-sided row that is active.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Zeroable)]
#[repr(u8)]
pub(super) enum Side {
    Lower = 0,
    Upper = 1,
}

impl Side {
    /// The sign `s` with `n = s a`: the active side as the inequality `s a^T z >= s bound`.
    pub(super) fn orientation(self) -> f64 {
        match self {
            Side::Lower => 1.0,
            Side::Upper => -1.0,
        }
    }
}

/// One side of one row: an element of the working set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Zeroable)]
#[repr(C)]
pub(super) struct Constraint {
    pub(super) kind: RowKind,
    pub(super) side: Side,
    /// Variable index for a bound, row index of `C` for a general row.
    pub(super) index: usize,
}

/// The bounds of one `solve` call, checked, with general rows in unit-normal scaling.
pub(super) struct QpBounds<'a, const NV: usize, const NC: usize> {
    lb: &'a [f64; NV],
    ub: &'a [f64; NV],
    /// `lc / |c_j|`, or `-inf` for an all-zero row.
    lower_unit: [f64; NC],
    /// `uc / |c_j|`, or `+inf` for an all-zero row.
    upper_unit: [f64; NC],
}

/// The tolerance on the violation of a unit-normal row with bound `bound`.
pub(super) fn violation_tolerance(bound: f64) -> f64 {
    FEASIBILITY_TOL * bound.abs().max(1.0)
}

/// `NonFinite` if any value is NaN, `Infeasible` if a row has `lower > upper` or a bound that
/// can never hold (`lower = +inf` or `upper = -inf`).
fn check_pairs(lower: &[f64], upper: &[f64]) -> Result<(), QpStatus> {
    let pairs = lower.iter().zip(upper);
    if pairs.clone().any(|(l, u)| l.is_nan() || u.is_nan()) {
        return Err(QpStatus::NonFinite);
    }
    if pairs.clone().any(|(&l, &u)| l > u || l == f64::INFINITY || u == f64::NEG_INFINITY) {
        return Err(QpStatus::Infeasible);
    }
    Ok(())
}

impl<'a, const NV: usize, const NC: usize> QpBounds<'a, NV, NC> {
    /// Validates the bounds; `c_norm` are the row norms of `C` (0 for an all-zero row).
    ///
    /// An all-zero row of `C` reads `lc <= 0 <= uc`: it is checked here (to the feasibility
    /// tolerance) and is absent from the iteration.
    pub(super) fn checked(
        lb: &'a [f64; NV],
        ub: &'a [f64; NV],
        lc: &[f64; NC],
        uc: &[f64; NC],
        c_norm: &[f64; NC],
    ) -> Result<Self, QpStatus> {
        check_pairs(lb, ub)?;
        check_pairs(lc, uc)?;
        let mut lower_unit = [f64::NEG_INFINITY; NC];
        let mut upper_unit = [f64::INFINITY; NC];
        for (j, &norm) in c_norm.iter().enumerate() {
            if norm > 0.0 {
                lower_unit[j] = lc[j] / norm;
                upper_unit[j] = uc[j] / norm;
            } else if lc[j] > FEASIBILITY_TOL || uc[j] < -FEASIBILITY_TOL {
                return Err(QpStatus::Infeasible);
            }
        }
        Ok(Self { lb, ub, lower_unit, upper_unit })
    }

    /// The bound of `side` of the row in unit-normal scaling; infinite when absent.
    pub(super) fn value(&self, kind: RowKind, index: usize, side: Side) -> f64 {
        let (lower, upper) = match kind {
            RowKind::Bound => (self.lb.get(index), self.ub.get(index)),
            RowKind::General => (self.lower_unit.get(index), self.upper_unit.get(index)),
        };
        match side {
            Side::Lower => lower.copied().unwrap_or(f64::NEG_INFINITY),
            Side::Upper => upper.copied().unwrap_or(f64::INFINITY),
        }
    }

    /// The right-hand side `b` of the oriented constraint `n^T z >= b`.
    pub(super) fn oriented_value(&self, constraint: Constraint) -> f64 {
        constraint.side.orientation() * self.value(constraint.kind, constraint.index, constraint.side)
    }

    /// Whether both sides of the row coincide (`lower == upper`): an equality, whose multiplier
    /// may take either sign and which is never dropped.
    pub(super) fn is_equality(&self, constraint: Constraint) -> bool {
        let (kind, index) = (constraint.kind, constraint.index);
        self.value(kind, index, Side::Lower) == self.value(kind, index, Side::Upper)
    }

    /// Moves `z` into the box `[lb, ub]`.
    pub(super) fn clip_to_box(&self, z: &mut [f64; NV]) {
        for ((zi, &l), &u) in z.iter_mut().zip(self.lb).zip(self.ub) {
            *zi = zi.max(l).min(u);
        }
    }
}
