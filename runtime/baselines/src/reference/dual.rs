//! Forward-mode automatic differentiation: the [`Scalar`] trait the ODE is written against, and a
//! dual number carrying a value and `P` partial derivatives.
//!
//! Evaluating the ODE and RK4 in [`Dual<13>`] with the 9 states and 4 inputs seeded as unit
//! directions gives `A = dF/dx` and `B = dF/du` exact to rounding (no finite-difference step).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The arithmetic the model equations need: field operations, constants, and four functions.
pub trait Scalar:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// A constant (zero derivative).
    fn cst(v: f64) -> Self;
    /// The sine.
    fn sin(self) -> Self;
    /// The cosine.
    fn cos(self) -> Self;
    /// The tangent.
    fn tan(self) -> Self;
    /// The square root.
    fn sqrt(self) -> Self;
}

impl Scalar for f64 {
    fn cst(v: f64) -> Self {
        v
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn tan(self) -> Self {
        f64::tan(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
}

/// A dual number `v + sum_i d[i] eps_i` with `eps_i eps_j = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const P: usize> {
    /// The value.
    pub v: f64,
    /// The partial derivatives with respect to the `P` seeded directions.
    pub d: [f64; P],
}

impl<const P: usize> Dual<P> {
    /// The independent variable number `i` (partial `i` is one, the others zero).
    pub fn variable(v: f64, i: usize) -> Self {
        let mut d = [0.0; P];
        if let Some(di) = d.get_mut(i) {
            *di = 1.0;
        }
        Dual { v, d }
    }

    /// Chain rule for a scalar function with value `f` and derivative `df` at `self.v`.
    fn chain(self, f: f64, df: f64) -> Self {
        Dual { v: f, d: self.d.map(|di| df * di) }
    }
}

impl<const P: usize> Add for Dual<P> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Dual { v: self.v + o.v, d: std::array::from_fn(|i| self.d[i] + o.d[i]) }
    }
}

impl<const P: usize> Sub for Dual<P> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Dual { v: self.v - o.v, d: std::array::from_fn(|i| self.d[i] - o.d[i]) }
    }
}

// The product rule: clippy's `suspicious_arithmetic_impl` does not know it.
#[allow(clippy::suspicious_arithmetic_impl)]
impl<const P: usize> Mul for Dual<P> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Dual { v: self.v * o.v, d: std::array::from_fn(|i| self.d[i] * o.v + self.v * o.d[i]) }
    }
}

// The quotient rule.
#[allow(clippy::suspicious_arithmetic_impl)]
impl<const P: usize> Div for Dual<P> {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        let q = self.v / o.v;
        Dual { v: q, d: std::array::from_fn(|i| (self.d[i] - q * o.d[i]) / o.v) }
    }
}

impl<const P: usize> Neg for Dual<P> {
    type Output = Self;
    fn neg(self) -> Self {
        Dual { v: -self.v, d: self.d.map(|di| -di) }
    }
}

impl<const P: usize> Scalar for Dual<P> {
    fn cst(v: f64) -> Self {
        Dual { v, d: [0.0; P] }
    }
    fn sin(self) -> Self {
        self.chain(self.v.sin(), self.v.cos())
    }
    fn cos(self) -> Self {
        self.chain(self.v.cos(), -self.v.sin())
    }
    fn tan(self) -> Self {
        let t = self.v.tan();
        self.chain(t, 1.0 + t * t)
    }
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f(a, b) = sin(a) * sqrt(b) / (cos(a) + tan(b)) - a, against its hand-derived gradient.
    #[test]
    fn gradient_of_a_composite_matches_the_analytic_one() {
        let (a, b) = (0.3_f64, 1.7_f64);
        let f = |a: Dual<2>, b: Dual<2>| a.sin() * b.sqrt() / (a.cos() + b.tan()) - a;
        let r = f(Dual::variable(a, 0), Dual::variable(b, 1));
        let den = a.cos() + b.tan();
        let num = a.sin() * b.sqrt();
        let da = (a.cos() * b.sqrt() * den + num * a.sin()) / (den * den) - 1.0;
        let db = (a.sin() * 0.5 / b.sqrt() * den - num * (1.0 + b.tan().powi(2))) / (den * den);
        assert!((r.v - (num / den - a)).abs() < 1e-15);
        assert!((r.d[0] - da).abs() < 1e-13, "{} vs {da}", r.d[0]);
        assert!((r.d[1] - db).abs() < 1e-13, "{} vs {db}", r.d[1]);
    }

    #[test]
    fn out_of_range_seed_is_a_constant() {
        let c: Dual<2> = Dual::variable(3.0, 5);
        assert_eq!(c, Dual::cst(3.0));
    }
}
