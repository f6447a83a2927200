//! The subcommands of `windmpc`: argument types and what each command prints or writes.
pub mod bench;
pub mod fly;
pub mod pitot;
#[cfg(feature = "simulator")]
pub mod sim;
#[cfg(feature = "simulator")]
pub mod sitl;
pub mod solve;
