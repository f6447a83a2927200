//! The floating-point functions the model's equations use (`sin`, `cos`, `tan`, `sqrt`, `powi`),
//! as a trait that works with and without the standard library.
//!
//! With `std` each method is the standard library's own (the platform's libm), so code that
//! imports the trait computes exactly what it computes without it: inherent methods win over
//! trait methods, and the trait only fills in where `core` has no such method. Without `std`
//! (a `no_std` build: `f64` has no `sin` in `core`) the methods are the `libm` crate's, a port of
//! musl's: correctly rounded in most cases like glibc's, but not promised to the bit, so a
//! `no_std` solver may differ from the `std` one in the last bits of its results.
//!
//! `use windmpc_model::float::Float;` in a `no_std` crate makes `x.sin()` resolve as it does
//! with `std`; the generated solver does that when it is built without `std`.

/// `f64`'s elementary functions where `core` has none.
pub trait Float: Copy {
    /// The sine.
    fn sin(self) -> Self;
    /// The cosine.
    fn cos(self) -> Self;
    /// The tangent.
    fn tan(self) -> Self;
    /// The square root.
    fn sqrt(self) -> Self;
    /// `self^n` by repeated squaring (as LLVM's `powi` evaluates it).
    fn powi(self, n: i32) -> Self;
}

#[cfg(feature = "std")]
impl Float for f64 {
    #[inline]
    fn sin(self) -> f64 {
        f64::sin(self)
    }
    #[inline]
    fn cos(self) -> f64 {
        f64::cos(self)
    }
    #[inline]
    fn tan(self) -> f64 {
        f64::tan(self)
    }
    #[inline]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline]
    fn powi(self, n: i32) -> f64 {
        f64::powi(self, n)
    }
}

#[cfg(not(feature = "std"))]
impl Float for f64 {
    #[inline]
    fn sin(self) -> f64 {
        libm::sin(self)
    }
    #[inline]
    fn cos(self) -> f64 {
        libm::cos(self)
    }
    #[inline]
    fn tan(self) -> f64 {
        libm::tan(self)
    }
    #[inline]
    fn sqrt(self) -> f64 {
        libm::sqrt(self)
    }
    #[inline]
    fn powi(self, n: i32) -> f64 {
        let mut base = if n < 0 { 1.0 / self } else { self };
        let mut e = n.unsigned_abs();
        let mut acc = 1.0;
        while e > 0 {
            if e & 1 == 1 {
                acc *= base;
            }
            base *= base;
            e >>= 1;
        }
        acc
    }
}

#[cfg(test)]
mod tests {
    use super::Float;

    /// Through the trait, the functions agree with `f64`'s own: to the bit with `std` (they are
    /// the same functions), and within a few ulps with `libm` (`cargo test -p windmpc-model
    /// --no-default-features`).
    #[test]
    fn trait_methods_agree_with_the_standard_library() {
        for i in -40..=40 {
            let x = i as f64 * 0.137 + 0.01;
            let pairs = [
                (Float::sin(x), x.sin()),
                (Float::cos(x), x.cos()),
                (Float::tan(x), x.tan()),
                (Float::sqrt(x.abs()), x.abs().sqrt()),
                (Float::powi(x, 3), x.powi(3)),
                (Float::powi(x, -2), x.powi(-2)),
            ];
            for (a, b) in pairs {
                let tolerance = if cfg!(feature = "std") { 0.0 } else { 4.0 * f64::EPSILON * b.abs().max(1.0) };
                assert!((a - b).abs() <= tolerance, "x = {x}: {a} vs {b}");
            }
        }
    }
}
