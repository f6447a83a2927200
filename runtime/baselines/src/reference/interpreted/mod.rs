//! The interpreted baseline: the generated solver's algorithm without the generated code.
//!
//! What a CasADi user without code generation gets, written in Rust so that the ratio to the
//! generated solver is the gain of generation and nothing else:
//! - the model (the RK4 step and its symbolic Jacobians, from the same expression graph the
//!   generator emits code from) is evaluated at run time by a small virtual machine ([`Vm`])
//!   over instruction tapes (`mpc_generated::tape`: data written by the build over the
//!   instruction set of `windmpc_model::tape`, one instruction per graph operation, as a CasADi
//!   SX function is evaluated without codegen);
//! - the SQP-RTI step ([`InterpretedRti`]) is the generated solver's: shift, linearize, the
//!   sensitivities and state rows, the backward-Riccati Cholesky factor of the condensed
//!   Hessian, then the same warm-started dual active-set QP. Its matrices are runtime-sized
//!   (flat `Vec`s indexed with the horizon and sizes read from the [`OcpSpec`]), their products
//!   dense loops (no structural zeros skipped, nothing unrolled), and every buffer is allocated
//!   once by [`InterpretedRti::new`];
//! - the QP is the compiled [`mpc_generated::qp::DenseQp`] (its sizes fixed at build time), as a
//!   CasADi user links a compiled QP solver too; so the ratio measures the model evaluation and
//!   the condensing, not the QP.
//!
//! [`OcpSpec`]: crate::reference::OcpSpec
mod rti;
mod vm;

pub use rti::{InterpretedRti, InterpretedStep, StepError};
pub use vm::Vm;
