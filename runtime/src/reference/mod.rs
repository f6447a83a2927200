//! The generic reference solver: runtime-sized, no generated code.

pub mod dual;
pub mod ode;

pub use dual::{Dual, Scalar};
pub use ode::{PhysicalParams, ode, rk4_jacobians, rk4_step};
