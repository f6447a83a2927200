//! windmpc-sim: the simulator. The plant around the prediction model, PX4-like inner loops,
//! wind fields, the simulated probe, the closed loops, the paper's experiments with their
//! reports and plots, and the SITL vehicle.
//!
//! It drives the onboard crate (`windmpc_runtime`: the wind pipeline and the controller) as the
//! flight loop does, and the onboard crate knows nothing of it.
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
//! - [`rig`]: [`SimRig`], the vehicle with its probe and estimate on one physics clock, what
//!   the closed loop and the SITL vehicle both fly;
//! - [`closed_loop`]: one run of one controller ([`ControllerKind`]) in one field;
//! - [`csv_table`]: a CSV read back by column name (fly's flight log, the traces);
//! - [`faults`]: faults injected into a run (pitot, state estimate, solver deadline), their
//!   parameters, parser and schedule, and the behaviour each must produce;
//! - [`wind_field`]: the wind the plant flies in and the probe samples;
//! - [`sensor_model`]: the DLVR probe as the pipeline sees it (frames from the relative flow),
//!   sharing no angle or Cp code with the pipeline it feeds;
//! - [`experiments`]: the paper's scenarios on the simulator, their statistics, plots and reports;
//! - [`identify`]: the model's drag and thrust fitted from flight logs (`windmpc identify`);
//! - [`sitl`]: the simulated vehicle as a PX4-SITL-like MAVLink vehicle (`windmpc sitl`);
//! - [`px4`]: the vehicle behind the real PX4 SITL (its simulator protocol), and the experiments
//!   flown through it (`--autopilot px4`).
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
//! # A closed-loop run
//!
//! One controller, one wind field, one seed: the model file's vehicle with its probe, the
//! pipeline and the MPC in the loop, scored on the true position.
//!
//! ```
//! use mpc_generated::generated::MODEL_PATH;
//! use windmpc_model::Model;
//! use windmpc_sim::{BoomConfig, ControllerKind, RunConfig, Site, closed_loop, wind_field::Steady};
//!
//! let model = Model::load(MODEL_PATH).unwrap();
//! let cfg = RunConfig::new(ControllerKind::AwareI, BoomConfig::from_model(&model), 5.0, 1, Site::Simulation);
//! let result = closed_loop::run(&model, &Steady::headwind(3.0), &cfg).unwrap();
//! assert!(result.lost.is_none());
//! assert!(result.rmse[0] < 0.2, "x RMSE {} m", result.rmse[0]);
//! ```
//!
//! `examples/custom_controller.rs` flies a controller of your own on the same rig.
//!
//! # Invariants
//!
//! - Every vehicle number comes from the model file (`[simulator]`, `[vehicle]`, `[boom]`; the
//!   true probe's Cp table is `[simulator.probe]`); the few modelling constants in code
//!   ([`pitot::DOWNWASH_FLUCTUATION`], [`closed_loop::LOSS_BOX`], [`closed_loop::LOSS_TILT_DEG`])
//!   are named and documented as assumptions or as the experiment's definition.
//! - A run is a pure function of the model, the field and its [`RunConfig`] (seeded noise,
//!   integer step counters for every rate): the same inputs give bit-identical results.
#![warn(missing_docs)]
pub mod closed_loop;
pub mod csv_table;
pub mod estimate;
pub mod experiments;
pub mod faults;
pub mod identify;
pub mod inner_loop;
pub mod pitot;
pub mod plant;
pub mod position_control;
pub mod px4;
pub mod rate_control;
pub mod rig;
pub mod sensor_model;
pub mod sitl;
pub mod vehicle;
pub mod wind_field;

pub use closed_loop::{ControllerKind, RunConfig, RunResult, Site};
pub use inner_loop::SimVehicle;
pub use plant::{Plant, RigidBodyState};
pub use rate_control::RateSetpoint;
pub use rig::SimRig;
pub use vehicle::BoomConfig;
