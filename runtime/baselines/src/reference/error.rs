//! Errors of the reference solver: every one names the offending input.

/// Why a reference computation refused its input or failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// An input slice or matrix has the wrong size.
    /// An input of the wrong length.
    #[error("`{input}` has length {got}, expected {expected}")]
    WrongLength {
        /// Which input.
        input: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        got: usize,
    },
    /// An input holds NaN or an infinity where a finite number is required.
    /// An input that is NaN or infinite.
    #[error("`{input}[{index}]` = {value} is not finite")]
    NonFinite {
        /// Which input.
        input: &'static str,
        /// The offending element.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A lower bound above its upper bound (or a NaN bound).
    /// A lower bound above its upper bound.
    #[error("bounds `{input}[{index}]`: lower {lower} > upper {upper} (or NaN)")]
    CrossedBounds {
        /// Which input.
        input: &'static str,
        /// The offending element.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// An [`OcpSpec`](super::OcpSpec) field outside its domain.
    /// A specification that cannot be solved.
    #[error("OCP spec field `{field}`: {reason}")]
    InvalidSpec {
        /// Which field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// Clarabel refused the problem data.
    #[error("clarabel setup failed: {0}")]
    QpSetup(String),
    /// Clarabel ended without a solution (its status is kept verbatim).
    /// clarabel did not solve the QP.
    #[error("QP not solved: clarabel status {status} after {iterations} iterations")]
    QpFailed {
        /// clarabel's status.
        status: String,
        /// Its iterations.
        iterations: u32,
    },
}
