//! windmpc runtime: the `windmpc` binary's library.
//!
//! One folder a concern; a module knows only the modules below it:
//! - [`wind`]: pitot decoding, filters, delay estimate and the preview buffer (no I/O in the math);
//! - [`mod@reference`]: the generic, runtime-sized reference SQP (nalgebra + clarabel, no
//!   generated code) that tests and benchmarks hold the generated solver against;
//! - [`control`]: the loop around the generated solver;
//! - [`mod@mavlink`]: the PX4 offboard link (`fly`);
//! - [`sim`]: the simulated plant, PX4-like inner loops, sensors and wind fields (all but the
//!   nominal loop and the wind-field trait behind the `simulator` feature);
//! - [`experiments`]: the paper's scenarios on the simulator, their statistics, plots and
//!   reports (feature `simulator`);
//! - [`sitl`]: the simulated vehicle as a PX4-SITL-like MAVLink vehicle (feature `simulator`);
//! - [`bench`]: the generated solver against the generic reference, side by side;
//! - [`cli`]: the subcommands of `windmpc`.
pub mod bench;
pub mod cli;
pub mod control;
#[cfg(feature = "simulator")]
pub mod experiments;
pub mod mavlink;
pub mod reference;
pub mod sim;
#[cfg(feature = "simulator")]
pub mod sitl;
pub mod wind;
