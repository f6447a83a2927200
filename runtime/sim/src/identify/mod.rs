//! System identification of the prediction model from flight logs (`windmpc identify`): Cd*A,
//! the linear rotor drag, the thrust gain and the hover throttle, fitted against the wind the
//! pipeline read.
//!
//! # What this module owns
//!
//! - [`logs`]: the readers. `fly`'s CSV flight log (`runtime/src/mavlink/flight/log.rs`), the
//!   simulator's traces (the CSVs `windmpc sim --out` writes, [`crate::closed_loop::TraceRow`])
//!   and PX4's ULog (through `yule_log`), each into one [`Flight`]: time, position, velocity,
//!   attitude, the normalized thrust command, and the headwind at the vehicle as the pipeline
//!   gave it (the filtered probe reading `tau` earlier, eq. 9's `w_0`), never the truth the
//!   simulator knows;
//! - [`mod@fit`]: the regression and its statistics;
//! - [`report`]: the printed table, the model-file fragment and the force plot.
//!
//! # The regression
//!
//! The prediction model (`mpc-codegen/src/quadrotor.rs`) with its unknowns made explicit:
//!
//! ```text
//! m (a - g e3) = -k_T s R e3 - 1/2 rho CdA |v_rel| v_rel - d_xy R P_xy R^T v_rel - d_z R e3 e3^T R^T v_rel
//! v_rel = v - v^w,  v^w = -w Rz(psi) e1  (w the pipeline's headwind at the vehicle)
//! ```
//!
//! linear in `theta = (k_T, CdA, d_xy, d_z)` (`d_x`, `d_y` apart with `anisotropic`): three rows a
//! sample, solved by least squares with the drag terms kept non-negative (every subset of them
//! held at zero is tried, the best feasible one kept). `m` and `rho` are the model file's (the
//! MPC mass for the log's boom), `s` the normalized collective thrust command, `k_T` its gain in
//! N, so the hover throttle is `m g / k_T`. The acceleration is the velocity's difference over a
//! centred window of `2h` samples (h = [`FitOptions::window`] / 2), and every regressor is
//! averaged over the same window, so both sides see the same filter. The command reaches the
//! rotors late (the link, the motors): the thrust column is taken `delay` earlier, the delay
//! searched on a 5 ms grid up to [`FitOptions::max_delay`] for the smallest residual.
//!
//! The uncertainty is the least-squares covariance `sigma^2 (X^T X)^-1` with the residual's
//! `sigma`, inflated by the window's `2h + 1` samples (neighbouring rows share their data, so the
//! independent rows are fewer): one sigma, an estimate, not a bound. A coefficient the flight
//! does not excite (no lateral airspeed for `d_y`, no vertical for `d_z`) shows a large one.
//!
//! # Segments
//!
//! Each log is cut into [`FitOptions::segment`]-second pieces, each *steady* or *gusty* by the
//! standard deviation of its pipeline wind against [`FitOptions::gust_threshold`]; the fit uses
//! both and reports its residual in each. A single steady wind cannot tell Cd*A from the rotor
//! drag (both are one force at one airspeed): the fit needs several airspeeds (steady segments at
//! different winds, or gusts).
pub mod fit;
pub mod logs;
pub mod report;

pub use fit::{Estimate, Fit, FitOptions, Parameter, fit};
pub use logs::{Flight, LogKind, Sample, read_log};

/// The plant's coefficients that the fit estimates, at hover (the simulator's truth, for the
/// tests and the report): `(k_T, CdA, [d_x, d_y, d_z])`.
///
/// `k_T` is the thrust per unit of the normalized command the MPC's thrust normalization gives
/// (`SimVehicle::thrust_command`: `s = T / (m g) * hover_command`); Cd*A the body's along x
/// (`[simulator.aero] body_drag_area[0]`); the rotor drag the rotors' H-force (`4 k_d omega_h`)
/// in x and y and their inflow damping (`4 k_z omega_h`) in z, `omega_h` the rotor speed of
/// hover, `k_d` and `k_z` `[simulator.aero]`'s.
pub fn plant_truth(model: &windmpc_model::Model, boom_length: f64) -> (f64, f64, [f64; 3]) {
    let boom = crate::BoomConfig { length: boom_length, ..crate::BoomConfig::from_model(model) };
    let plant = crate::Plant::new(model, &boom);
    let a = &model.simulator.aero;
    let omega = plant.rotor_speed(plant.hover_thrust_per_motor());
    let weight = plant.nominal_mass() * plant.gravity();
    let k_t = weight / plant.hover_command();
    let rotors = 4.0 * omega;
    (
        k_t,
        a.body_drag_area[0],
        [rotors * a.rotor_drag_coefficient, rotors * a.rotor_drag_coefficient, rotors * a.inflow_coefficient],
    )
}
