//! The subcommands of `windmpc`.
pub mod pitot;
