//! The generic reference solver: runtime-sized, no generated code.

pub mod clarabel_qp;
pub mod dual;
mod error;
pub mod ode;

pub use clarabel_qp::{DenseQpSolution, solve_dense_qp};
pub use dual::{Dual, Scalar};
pub use error::ReferenceError;
pub use ode::{PhysicalParams, ode, rk4_jacobians, rk4_step};
