//! Errors of the reference solver: every one names the offending input.

/// Why a reference computation refused its input or failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// An input slice or matrix has the wrong size.
    #[error("`{input}` has length {got}, expected {expected}")]
    WrongLength { input: &'static str, expected: usize, got: usize },
    /// An input holds NaN or an infinity where a finite number is required.
    #[error("`{input}[{index}]` = {value} is not finite")]
    NonFinite { input: &'static str, index: usize, value: f64 },
    /// A lower bound above its upper bound (or a NaN bound).
    #[error("bounds `{input}[{index}]`: lower {lower} > upper {upper} (or NaN)")]
    CrossedBounds { input: &'static str, index: usize, lower: f64, upper: f64 },
    /// An [`OcpSpec`](super::OcpSpec) field outside its domain.
    #[error("OCP spec field `{field}`: {reason}")]
    InvalidSpec { field: &'static str, reason: String },
    /// Clarabel refused the problem data.
    #[error("clarabel setup failed: {0}")]
    QpSetup(String),
    /// Clarabel ended without a solution (its status is kept verbatim).
    #[error("QP not solved: clarabel status {status} after {iterations} iterations")]
    QpFailed { status: String, iterations: u32 },
}
