//! mpc-codegen: the build-time generator of windmpc.
pub mod diff;
pub mod expr;
pub mod model;
pub mod quadrotor;
