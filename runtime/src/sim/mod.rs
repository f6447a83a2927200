//! The simulator: the plant around the prediction model, PX4-like inner loops, wind fields,
//! simulated sensors and the closed loops of the paper's experiments.
//!
//! # What this module owns
//!
//! - [`vehicle`]: drone + boom mass properties (boom inertia, switchable centre-of-mass
//!   shift) and the MPC's run-time parameters for a boom;
//! - [`plant`]: the 6-DOF rigid body (quaternion attitude), four first-order motors with
//!   per-motor limits, eq. (2) drag on the full 3-D relative wind, gravity; RK4 at
//!   `simulator.physics_rate`;
//! - [`rate_control`]: PX4's body-rate PID and the quad-X mixer;
//! - [`inner_loop`]: [`SimVehicle`], the plant under the rate loop, driven by a body-rate +
//!   thrust setpoint (what `windmpc sitl` and the closed loop drive);
//! - [`position_control`]: the `px4` baseline, PX4's position-mode cascade;
//! - [`pitot`]: the probe tip sampled through the independent DLVR sensor model, rotor
//!   downwash included, into frames for the real wind pipeline;
//! - [`estimate`]: the motion-capture-like or GPS-like state estimate;
//! - [`closed_loop`]: one run of one controller ([`ControllerKind`]) in one field;
//! - [`wind_field`]: the wind the plant flies in and the probe samples;
//! - [`nominal`]: the nominal-model loop (plant = prediction model), used by `windmpc bench`.
//!
//! # Data flow of a closed-loop run
//!
//! ```text
//!  WindField ──> Plant (1200 Hz) <── motor cmds <── RateController (400 Hz) <── rate setpoint
//!     │            │                                                         ▲ (command_latency)
//!     │            ├─> StateEstimator ─> estimate ─> Controller::step (30 Hz)┘ or Px4PositionControl (100 Hz)
//!     └─> SimPitot (100 Hz, tip position and velocity) ─> DLVR frame ─> Pipeline ─> preview (eq. 9)
//! ```
//!
//! # Invariants
//!
//! - Every vehicle number comes from the model file (`[simulator]`, `[vehicle]`, `[boom]`);
//!   the few modelling constants in code ([`pitot::DOWNWASH_FLUCTUATION`], the true probe's
//!   Cp table, [`closed_loop::LOSS_BOX`], [`closed_loop::LOSS_TILT_DEG`]) are named and
//!   documented as assumptions or as the experiment's definition.
//! - A run is a pure function of the model, the field and its [`RunConfig`] (seeded noise,
//!   integer step counters for every rate): the same inputs give bit-identical results.
//! - Everything except [`nominal`] and [`wind_field`] is behind the `simulator` feature.
#[cfg(feature = "simulator")]
pub mod closed_loop;
#[cfg(feature = "simulator")]
pub mod estimate;
#[cfg(feature = "simulator")]
pub mod inner_loop;
pub mod nominal;
#[cfg(feature = "simulator")]
pub mod pitot;
#[cfg(feature = "simulator")]
pub mod plant;
#[cfg(feature = "simulator")]
pub mod position_control;
#[cfg(feature = "simulator")]
pub mod rate_control;
#[cfg(feature = "simulator")]
pub mod vehicle;
pub mod wind_field;

#[cfg(feature = "simulator")]
pub use closed_loop::{ControllerKind, RunConfig, RunResult, Site};
#[cfg(feature = "simulator")]
pub use inner_loop::SimVehicle;
#[cfg(feature = "simulator")]
pub use plant::{Plant, RigidBodyState};
#[cfg(feature = "simulator")]
pub use rate_control::RateSetpoint;
#[cfg(feature = "simulator")]
pub use vehicle::BoomConfig;
