//! windmpc-runtime: the onboard library, what runs on the companion computer.
//!
//! It links the generated solver (`mpc-generated`) with the pitot pipeline and the PX4 MAVLink
//! offboard interface, and nothing else: no simulator, no baseline solver, no generator, no
//! plotting or parallelism (CI checks its dependency tree). The simulator (`windmpc-sim`) and
//! the baselines (`windmpc-baselines`) build on it; it knows neither.
//!
//! One folder a concern; a module knows only the modules below it:
//! - [`wind`]: pitot decoding, filters, delay estimate and the preview buffer (no I/O in the
//!   math; the I2C reader behind the `i2c` feature);
//! - [`control`]: the loop around the generated solver (fallbacks, recovery, run-time setters);
//! - [`mod@mavlink`]: the PX4 offboard link and the flight loop behind `windmpc fly`.
#![warn(missing_docs)]
pub mod control;
pub mod mavlink;
pub mod wind;
