//! The simulator: plants, wind fields and the closed loops of the paper's experiments.
//!
//! - [`nominal`]: the nominal-model closed loop (the plant is the prediction model itself, RK4
//!   at Ts, wind held over each interval, perfect preview): the check that the solver uses the
//!   preview at all, before any sensor or model error enters.
//! - [`wind_field`]: the wind the plant flies in and the probe samples.
pub mod nominal;
pub mod wind_field;
