//! Gusty outdoor wind: the IEC 61400-1 (Ed. 3) normal turbulence model with Kaimal spectra,
//! known along the mean-wind line by Taylor's hypothesis plus wind evolution.
//!
//! Parameters (IEC 61400-1 Ed. 3: the normal turbulence model and the Kaimal model of its
//! turbulence annex; as evoTurb's `CalcCohx.m` and TurbSim's `Spec_IECKAI` implement them):
//! - `sigma_1 = I_ref (0.75 V_hub + b)`, `b = 5.6 m/s`, `I_ref` = 0.16 (class A), 0.14 (B),
//!   0.12 (C); `sigma_2 = 0.8 sigma_1` (lateral), `sigma_3 = 0.5 sigma_1` (vertical);
//! - turbulence scale parameter `Lambda_1 = 0.7 z` for `z < 60 m` (42 m above);
//! - integral scales `L_1 = 8.1 Lambda_1`, `L_2 = 2.7 Lambda_1`, `L_3 = 0.66 Lambda_1`;
//! - Kaimal spectra `S_k(f) = 4 sigma_k^2 (L_k / V) / (1 + 6 f L_k / V)^(5/3)` ([`Kaimal`]).
//!
//! Height: the vehicle hovers at `z` = 2 m (the paper's simulations), far below the hub heights
//! the standard was written for (the paper does not say which hub height its TurbSim fields
//! used). The field takes `z` as the hub height as it stands: `Lambda_1 = 1.4 m`,
//! `L_u = 11.3 m`, `L_v = 3.8 m`, `L_w = 0.92 m`. That is the natural reading rather than a
//! stretch: with `L_1 = 8.1 * 0.7 z`, `6 f L_1 / V = 34 f z / V`, so the IEC form is Kaimal's
//! (1972) surface-layer spectrum, `(1 + 33 f z / U)^(-5/3)`, whose scaling with `z` is
//! surface-layer similarity (measured at a few to tens of metres; 2 m is at its lower edge,
//! where roughness and the ground start to matter). The standard deviations are not scaled
//! with height (the standard's are not, and surface-layer `sigma_u ~ 2.5 u_*` is nearly
//! height-independent); `I_ref (0.75 V + 5.6)` is the 90 % quantile at `V`, so the field is
//! gustier than a median site, as the paper's class A fields were. The small scales make the
//! spectra broad: at 10 m/s `L_w / V = 0.09 s`.
//!
//! Two effects of the full plant are switchable (`IecConfig::uw_correlation`,
//! `IecConfig::local_advection`; the simulator's `uw-correlation` and `local-advection`
//! physics, off under `--physics paper`): the surface layer's u-w correlation (Kaimal's 1972
//! cospectrum, `r = -0.32`, see [`UwCospectrum`]) and advection at the local speed `V + u`
//! (the local Taylor hypothesis), both described in [`super::line`].
//!
//! The field is [`LineTurbulence`] with those spectra, advected at `V_hub` toward `-x`. Air
//! velocity (NED) at `p` and `t`: `[-(V + u), v, -w]`, with `u, v, w` the fluctuation of
//! [`LineTurbulence::fluctuation`] at `x = p[0]` (`w` is up, NED z is down). `p[1]` and `p[2]`
//! are not read: the field is taken as the same at every lateral and vertical offset from the
//! line. A hovering vehicle and its probe stay within decimetres of it, small against
//! `L_u` and `L_v`; against `L_w = 0.92 m` a decimetre drift is not negligible, so `w` at the
//! vehicle and at the probe is, if anything, too well correlated.
//!
//! The record's period is the smallest FFT size at `dt` that covers `duration` plus the Taylor
//! delay across the grid (`(x_max - x_min) / V`): within the run the field does not repeat.
//! What the record does not hold, and what the measured standard deviations show
//! (`tests/wind_field.rs`, 70 s, class A): frequencies below `1 / period` (a drift of the mean
//! wind over the run; `sigma_u` 3 to 5 % below `sigma_1` at 4 m/s) and above the Nyquist
//! frequency `1 / (2 dt)` (11 % of `sigma_w^2` at 10 m/s with `dt = 0.01 s`: `sigma_w` 5 to 8 %
//! low, with interpolation). Both are outside what a hovering multirotor responds to.

use super::coherence::Coherence;
use super::line::{Kaimal, LineGrid, LineTurbulence, UwCospectrum};
use super::{WindField, WindFieldError, check_range};

/// IEC 61400-1 turbulence class (the reference turbulence intensity `I_ref`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum IecClass {
    /// `I_ref = 0.16` (the paper's fields).
    #[default]
    A,
    /// `I_ref = 0.14`.
    B,
    /// `I_ref = 0.12`.
    C,
}

impl IecClass {
    /// Reference turbulence intensity at 15 m/s.
    pub fn i_ref(self) -> f64 {
        match self {
            IecClass::A => 0.16,
            IecClass::B => 0.14,
            IecClass::C => 0.12,
        }
    }
}

/// m/s, the mean wind speeds an [`IecTurbulence`] field accepts (`IecConfig::mean_speed`).
pub const MEAN_SPEED_RANGE: (f64, f64) = (0.5, 50.0);

/// How to build an [`IecTurbulence`] field. `Default` is the paper's hover case: class A,
/// 4 m/s, 2 m height, Kristensen evolution, 70 s, seed 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IecConfig {
    /// Mean (hub) wind speed `V_hub` (m/s, 0.5 to 50).
    pub mean_speed: f64,
    /// Turbulence class.
    pub class: IecClass,
    /// Height above ground used as the hub height (m, 0.5 to 200).
    pub height: f64,
    /// Longitudinal coherence (wind evolution) model.
    pub coherence: Coherence,
    /// Simulated time the field must cover without repeating (s, 0.01 to 3600).
    pub duration: f64,
    /// Random seed; the same seed gives a bit-identical field.
    pub seed: u64,
    /// Nearest point known along +x (m; negative: downstream of the vehicle, for drift).
    pub x_min: f64,
    /// Farthest point known upstream (m; the longest boom plus drift).
    pub x_max: f64,
    /// Plane spacing along x (m, 0.005 to 1).
    pub dx: f64,
    /// Sample interval in time (s, 1e-4 to 0.1).
    pub dt: f64,
    /// `w` correlated with `u` by the surface layer's Reynolds stress ([`UwCospectrum`] at
    /// `height`: `<u w> = -0.32 sigma_u sigma_w`); off: independent components.
    pub uw_correlation: bool,
    /// Eddies advected at the local speed `V + u` rather than the mean `V`
    /// ([`LineTurbulence::with_local_advection`]).
    pub local_advection: bool,
}

impl Default for IecConfig {
    fn default() -> IecConfig {
        IecConfig {
            mean_speed: 4.0,
            class: IecClass::A,
            height: 2.0,
            coherence: Coherence::Kristensen,
            duration: 70.0,
            seed: 0,
            x_min: -1.0,
            x_max: 3.5,
            dx: 0.05,
            dt: 0.01,
            uw_correlation: false,
            local_advection: false,
        }
    }
}

/// IEC normal-turbulence wind on the mean-wind line (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct IecTurbulence {
    config: IecConfig,
    spectra: Kaimal,
    line: LineTurbulence,
}

impl IecTurbulence {
    /// Synthesizes the field; an error names the field of `config` that is out of range.
    pub fn new(config: &IecConfig) -> Result<IecTurbulence, WindFieldError> {
        check_range("mean_speed", config.mean_speed, MEAN_SPEED_RANGE.0, MEAN_SPEED_RANGE.1)?;
        check_range("height", config.height, 0.5, 200.0)?;
        check_range("duration", config.duration, 0.01, 3600.0)?;
        check_range("dx", config.dx, 0.005, 1.0)?;
        check_range("dt", config.dt, 1e-4, 0.1)?;
        check_range("x_min", config.x_min, -100.0, 100.0)?;
        check_range("x_max", config.x_max, config.x_min, 100.0)?;
        let spectra = iec_kaimal(config.mean_speed, config.class, config.height);
        let grid = LineGrid {
            x_min: config.x_min,
            x_max: config.x_max,
            dx: config.dx,
            dt: config.dt,
            min_period: config.duration + (config.x_max - config.x_min) / config.mean_speed,
        };
        let uw = config.uw_correlation.then_some(UwCospectrum { height: config.height });
        // The record is the same with and without local advection (common random numbers):
        // where a lull slows the local speed toward LOCAL_SPEED_FLOOR V, the delay across the
        // grid can exceed the mean one that the period covers, and the query wraps onto the
        // record's start (still a valid realization; up to 3 (x_max - x_min) / V more).
        let line = LineTurbulence::synthesize_correlated(&spectra, config.coherence, &grid, config.seed, uw.as_ref())
            .with_local_advection(config.local_advection);
        Ok(IecTurbulence { config: *config, spectra, line })
    }

    /// The configuration the field was built from.
    pub fn config(&self) -> &IecConfig {
        &self.config
    }

    /// The target spectra: `sigma_1..3`, `L_1..3` and `S_k(f)`.
    pub fn spectra(&self) -> &Kaimal {
        &self.spectra
    }

    /// The synthesized record (period, sample interval, fluctuations).
    pub fn line(&self) -> &LineTurbulence {
        &self.line
    }

    /// Headwind speed along +x at upstream distance `x` (m) and time `t` (s): `V + u`.
    pub fn headwind(&self, x: f64, t: f64) -> f64 {
        self.config.mean_speed + self.line.fluctuation(x, t)[0]
    }
}

/// The IEC NTM standard deviations and Kaimal integral scales at `mean_speed` and `height`.
pub fn iec_kaimal(mean_speed: f64, class: IecClass, height: f64) -> Kaimal {
    let sigma_1 = class.i_ref() * (0.75 * mean_speed + 5.6);
    let lambda_1 = if height < 60.0 { 0.7 * height } else { 42.0 };
    Kaimal {
        mean_speed,
        sigma: [sigma_1, 0.8 * sigma_1, 0.5 * sigma_1],
        length: [8.1 * lambda_1, 2.7 * lambda_1, 0.66 * lambda_1],
    }
}

impl WindField for IecTurbulence {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        let [u, v, w] = self.line.fluctuation(p[0], t);
        [-(self.config.mean_speed + u), v, -w]
    }
}
