//! Wind fields for the simulator: what the air does at any point near the vehicle and its probe.
//!
//! Convention: positions are NED (m) in the inertial frame of the experiment, with the vehicle's
//! reference at the origin facing +x (psi = 0), so its probe is upstream at `+L e1`. The mean wind
//! blows toward `-x`: a field of mean speed `U` has mean air velocity `-U e1`, which the probe
//! reads as a headwind of `+U` (the project's sign, `v^w = -w Rz(psi) e1`).
//!
//! Every field is deterministic given its seed: the phases and spreads come from
//! `Xoshiro256PlusPlus`, the same on every platform, and the same seed gives a bit-identical
//! field on one build and machine (rustfft picks its SIMD path from the CPU, so another CPU may
//! differ in the last bits). Fields are `Send + Sync` and cheap to query: the closed loop
//! asks for the wind at the vehicle and at the probe tip at every plant step, and a query is a
//! few loads and multiplies, no allocation, no panic (a NaN position or time gives NaN).
//!
//! | field | module | what it is |
//! | --- | --- | --- |
//! | [`Steady`] | here | uniform, constant |
//! | [`IecTurbulence`] | [`iec`] | outdoor: IEC 61400-1 normal turbulence, Kaimal spectra, Taylor delay plus a [`Coherence`] model of wind evolution along the mean wind |
//! | [`FanGust`] | [`fan`] | indoor: the paper's fan 2.5 m upstream behind a sheet that is pulled away: a travelling ramp, a jet profile, run-to-run spread |
//!
//! # Using it (the simulator's side)
//!
//! ```
//! use windmpc_sim::wind_field::{Coherence, FanGust, FanGustConfig, FanSetting, IecConfig, IecTurbulence, WindField};
//!
//! // One field per (mean wind, seed), shared by every boom and controller (common random numbers).
//! let field = IecTurbulence::new(&IecConfig {
//!     mean_speed: 4.0,
//!     coherence: "simley-pao".parse::<Coherence>()?,
//!     duration: 70.0,
//!     seed: 7,
//!     ..IecConfig::default()
//! })?;
//! let at_vehicle = field.velocity([0.0, 0.0, -2.0], 10.0); // air velocity, NED
//! let at_probe = field.velocity([1.0, 0.0, -2.0], 10.0); // 1 m boom: the same air, 0.25 s earlier
//! assert!(at_vehicle[0] < 0.0 && at_probe[0] < 0.0);
//!
//! let gust = FanGust::new(&FanGustConfig { setting: FanSetting::High, seed: 3, ..FanGustConfig::default() })?;
//! let onset_probe = gust.onset_at(1.0); // the front reaches the probe ...
//! let onset_vehicle = gust.onset_at(0.0); // ... before the vehicle
//! assert!(onset_probe < onset_vehicle);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Configs are plain structs with `Default`; [`IecTurbulence::new`] and [`FanGust::new`] check
//! every field and return [`WindFieldError`] naming the field and its value. Synthesis of the
//! IEC field is the only costly step (an FFT per plane and component, once per field: build it
//! once per mean wind and seed and share it by reference).

pub mod coherence;
pub mod fan;
pub mod iec;
pub mod line;

pub use coherence::{Coherence, UnknownCoherence};
pub use fan::{FanGust, FanGustConfig, FanSetting};
pub use iec::{IecClass, IecConfig, IecTurbulence};
pub use line::{Kaimal, LineTurbulence, UwCospectrum};

/// A wind field: the air's velocity at a point and time.
pub trait WindField: Send + Sync {
    /// Air velocity (m/s, NED) at position `p` (m, NED) and time `t` (s).
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3];
}

/// A uniform, constant wind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steady {
    /// Air velocity (m/s, NED).
    pub velocity: [f64; 3],
}

impl Steady {
    /// A steady headwind of `speed` m/s for a vehicle facing +x (air moving toward -x).
    pub fn headwind(speed: f64) -> Steady {
        Steady { velocity: [-speed, 0.0, 0.0] }
    }
}

impl WindField for Steady {
    fn velocity(&self, _p: [f64; 3], _t: f64) -> [f64; 3] {
        self.velocity
    }
}

/// A wind-field configuration value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("wind field config: {field} = {value} is out of range ({expected})")]
pub struct WindFieldError {
    /// The config field, as named in the struct.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub expected: String,
}

/// `value` finite and in `[lo, hi]`.
fn check_range(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), WindFieldError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(WindFieldError { field, value, expected: format!("{lo} to {hi}") })
    }
}

/// `value` finite and > 0.
fn check_positive(field: &'static str, value: f64) -> Result<(), WindFieldError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(WindFieldError { field, value, expected: "finite and > 0".to_string() })
    }
}

/// A field turned about the vertical by `angle` rad (positive toward east): its mean wind comes
/// from `angle` off the vehicle's initial heading, a wind `angle` off the boom (`--wind-dir`).
pub struct Rotated<F: WindField> {
    /// The field turned.
    pub inner: F,
    /// rad, the turn about the vertical.
    pub angle: f64,
}

impl<T: WindField + ?Sized> WindField for &T {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        (**self).velocity(p, t)
    }
}

impl<T: WindField + ?Sized> WindField for Box<T> {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        (**self).velocity(p, t)
    }
}

impl<F: WindField> WindField for Rotated<F> {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        let (s, c) = self.angle.sin_cos();
        let q = [c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2]];
        let v = self.inner.velocity(q, t);
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn fields_are_send_and_sync() {
        assert_send_sync::<Steady>();
        assert_send_sync::<IecTurbulence>();
        assert_send_sync::<FanGust>();
        assert_send_sync::<Box<dyn WindField>>();
    }

    #[test]
    fn a_turned_field_blows_from_its_angle_and_turns_space_with_it() {
        let f = Rotated { inner: Steady::headwind(4.0), angle: std::f64::consts::FRAC_PI_2 };
        // From 90 deg (east): the air moves toward -y.
        let v = f.velocity([0.0; 3], 0.0);
        assert!(v[0].abs() < 1e-12 && (v[1] + 4.0).abs() < 1e-12 && v[2] == 0.0, "{v:?}");
        let g = Rotated { inner: PositionField, angle: std::f64::consts::FRAC_PI_2 };
        // The inner field's +x is the turned field's +y.
        assert_eq!(g.velocity([0.0, 2.0, 0.0], 0.0)[1], 2.0);
    }

    /// A field whose velocity is its position's x (to see where a turned query lands).
    struct PositionField;
    impl WindField for PositionField {
        fn velocity(&self, p: [f64; 3], _t: f64) -> [f64; 3] {
            [p[0], 0.0, 0.0]
        }
    }
}
