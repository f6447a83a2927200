//! windmpc-model: the model file (`models/*.toml`), its one schema: the types, TOML loading,
//! validation and the content hash, shared by the generator (build time) and the runtime.
//!
//! One file describes one vehicle. The generator reads the prediction model, the horizon and the
//! weights from it at build time; the runtime reads the same file for the physical parameters,
//! the wind-sensing pipeline and the simulator. Every error names the file, the field and the
//! value, so a bad edit surfaces as a one-line build error, not a backtrace.
//!
//! [`tape`] holds the instruction set in which the generator hands the model's equations to
//! interpreters (the tapes of the interpreted baseline).
//!
//! Without the default feature `std` (a `no_std` build, for the generated solver on a flight
//! controller) the crate holds [`Params`], the sizes and names, and the [`tape`] types; the model
//! file schema and its TOML loading ([`Model`] and its tables, `serde` and `toml`) need `std`.
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]
// The tests use the standard library (the harness needs it) with or without the feature.
#[cfg(all(test, not(feature = "std")))]
extern crate std;

pub mod float;
pub mod tape;

mod params;
pub use params::Params;

#[cfg(feature = "std")]
mod model;
#[cfg(feature = "std")]
pub use model::*;

/// Number of states, `x = [px, py, pz, vx, vy, vz, phi, theta, psi]`.
pub const NX: usize = 9;
/// Number of inputs, `u = [T, wx, wy, wz]`.
pub const NU: usize = 4;
/// State names, in order, as they appear in generated code and reports.
pub const STATE_NAMES: [&str; NX] = ["px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi"];
/// Input names, in order.
pub const INPUT_NAMES: [&str; NU] = ["thrust", "wx", "wy", "wz"];
