//! Longitudinal coherence: how the turbulence seen at two points on the mean-wind line, a
//! distance `d` apart, decorrelates as it travels from one to the other (wind evolution).
//!
//! Every model gives the magnitude-squared coherence `gamma^2(f, d)` of the fluctuation at two
//! planes `d` metres apart along the mean wind, once the Taylor delay `d / U` is taken out
//! (`gamma^2 = 1` for every `f` is Taylor's frozen turbulence). The synthesis
//! ([`super::line`]) uses the magnitude `gamma = sqrt(gamma^2)` in the cross-spectral matrix, as
//! evoTurb does (`Cohx = sqrt(Cohx_squared)` in its `CalcCohx.m`).
//!
//! The models, by the name `--coherence` takes:
//! - `taylor`: `gamma^2 = 1`. Taylor (1938), frozen turbulence: no evolution.
//! - `simley-pao`: `gamma^2 = exp(-a sqrt((f d / U)^2 + (b d)^2))` with
//!   `a = 8.4 sigma_total / U + 0.05` and `b = 0.25 L_u^-1.24` (1/m). Simley and Pao (2015),
//!   "A longitudinal spatial coherence model for wind evolution based on large-eddy
//!   simulation", ACC, doi 10.1109/ACC.2015.7171906, eqs. 4 and 7; evoTurb's `Exp-Simley`.
//! - `kristensen` (the default): `gamma^2 = exp(-2 alpha G(xi)) (1 - exp(-1 / (2 alpha^m xi^2)))^2` with
//!   `xi = f L_u / U`, `alpha = (sigma_total / U)(d / L_u)`, `m = 2` if `alpha <= 1` else 1,
//!   `G(xi) = 33^(-2/3) (33 xi)^2 (33 xi + 3/11)^(1/2) / (33 xi + 1)^(11/6)`. Kristensen
//!   (1979), "On longitudinal spectral coherence", Boundary-Layer Meteorology 16, 145-153,
//!   eqs. 20 and 29; evoTurb's `Kristensen`.
//!
//! `sigma_total = sqrt(sigma_u^2 + sigma_v^2 + sigma_w^2)`, `L_u` the longitudinal integral
//! scale (`8.1 Lambda_1` in the IEC field), `U` the mean speed.
//!
//! Range of validity: Simley and Pao fitted large-eddy simulations of turbine-scale flow at
//! separations of tens of metres; Kristensen's model comes from an argument on the lifetime of
//! eddies (evoTurb: "based on physical deduction") and is applied at those separations too. A
//! boom is 0.25-2.5 m. At these separations both are extrapolations, and they disagree: for
//! class A at 4 m/s and `d = 1 m`, `gamma^2` over 0.6-1.5 Hz is 0.39 under `simley-pao` and 0.85
//! under `kristensen` (`tests/wind_field.rs`). This is why the choice is named and the sweep
//! reports it. Both are written for the longitudinal component `u`; the field applies the same
//! coherence to `v` and `w`.
//!
//! The default is `kristensen`, on the evidence of each model's limit at boom scale:
//! an eddy of scale `L` lives about `L / sigma`, so over `d / U` it has aged `alpha = (sigma / U)
//! (d / L)` of its life, and Kristensen's coherence goes to 1 as `alpha` goes to 0 (0.02-0.2 for
//! a 0.25-2.5 m boom in these fields, frequency by frequency as `xi` says); this is Taylor's
//! hypothesis holding for `d << L`, as it does in measurements at such separations. Simley and
//! Pao's `b d` term decorrelates even the slowest eddies at 1 m (`gamma^2 = exp(-a b d)` at
//! `f = 0`), a fit to 10-100 m separations that does not have that limit, and it alone moved the
//! Fig. 6 optimum to 0 m. `simley-pao` and `taylor` stay available by name.

use std::fmt;
use std::str::FromStr;

/// A longitudinal coherence model (wind evolution along the mean wind).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Coherence {
    /// Frozen turbulence: the flow at a downstream point is the upstream flow, delayed.
    Taylor,
    /// The exponential fit of Simley and Pao (2015) to large-eddy simulations.
    SimleyPao,
    /// Kristensen's (1979) model from the decay of eddies along the mean wind (the default).
    #[default]
    Kristensen,
}

/// The flow statistics a coherence model reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoherenceInputs {
    /// Mean wind speed `U` (m/s, > 0).
    pub mean_speed: f64,
    /// `sqrt(sigma_u^2 + sigma_v^2 + sigma_w^2)` (m/s).
    pub sigma_total: f64,
    /// Longitudinal integral scale `L_u` (m, > 0).
    pub length_u: f64,
}

impl Coherence {
    /// Every model, in the order of the table above.
    pub const ALL: [Coherence; 3] = [Coherence::Taylor, Coherence::SimleyPao, Coherence::Kristensen];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Coherence::Taylor => "taylor",
            Coherence::SimleyPao => "simley-pao",
            Coherence::Kristensen => "kristensen",
        }
    }

    /// Magnitude-squared coherence `gamma^2` at frequency `f` (Hz) and separation `d` (m).
    pub fn squared(self, f: f64, d: f64, inputs: &CoherenceInputs) -> f64 {
        let d = d.abs();
        if d == 0.0 {
            return 1.0;
        }
        let u = inputs.mean_speed;
        match self {
            Coherence::Taylor => 1.0,
            Coherence::SimleyPao => {
                let a = 8.4 * inputs.sigma_total / u + 0.05;
                let b = 0.25 * inputs.length_u.powf(-1.24);
                (-a * ((f * d / u).powi(2) + (b * d).powi(2)).sqrt()).exp()
            }
            Coherence::Kristensen => {
                let xi = f * inputs.length_u / u;
                let alpha = inputs.sigma_total / u * d / inputs.length_u;
                let g = 33f64.powf(-2.0 / 3.0) * (33.0 * xi).powi(2) * (33.0 * xi + 3.0 / 11.0).sqrt()
                    / (33.0 * xi + 1.0).powf(11.0 / 6.0);
                let m = if alpha <= 1.0 { 2 } else { 1 };
                // At xi = 0 the exponent is -inf and the bracket is 1.
                let bracket = 1.0 - (-1.0 / (2.0 * alpha.powi(m) * xi * xi)).exp();
                (-2.0 * alpha * g).exp() * bracket * bracket
            }
        }
    }

    /// Coherence magnitude `gamma = sqrt(gamma^2)`, what the cross-spectral matrix holds.
    pub fn magnitude(self, f: f64, d: f64, inputs: &CoherenceInputs) -> f64 {
        self.squared(f, d, inputs).sqrt()
    }
}

impl fmt::Display for Coherence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A coherence name that is none of [`Coherence::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("coherence: unknown model {0:?} (expected taylor, simley-pao or kristensen)")]
pub struct UnknownCoherence(pub String);

impl FromStr for Coherence {
    type Err = UnknownCoherence;

    fn from_str(s: &str) -> Result<Coherence, UnknownCoherence> {
        Coherence::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| UnknownCoherence(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INPUTS: CoherenceInputs = CoherenceInputs { mean_speed: 5.0, sigma_total: 2.06, length_u: 11.34 };

    #[test]
    fn names_round_trip() {
        for c in Coherence::ALL {
            assert_eq!(c.name().parse::<Coherence>(), Ok(c));
        }
        assert!("frozen".parse::<Coherence>().is_err());
        assert_eq!(Coherence::default(), Coherence::Kristensen);
    }

    #[test]
    fn one_at_zero_separation_and_falling_with_distance() {
        for c in Coherence::ALL {
            for f in [0.0, 0.1, 1.0, 5.0] {
                assert_eq!(c.squared(f, 0.0, &INPUTS), 1.0);
                let mut last = 1.0;
                for d in [0.25, 0.5, 1.0, 2.5, 10.0] {
                    let g = c.squared(f, d, &INPUTS);
                    assert!(g.is_finite() && (0.0..=1.0).contains(&g), "{c} f {f} d {d}: {g}");
                    assert!(g <= last + 1e-15, "{c} f {f} d {d}: {g} > {last}");
                    last = g;
                }
            }
        }
    }

    #[test]
    fn simley_pao_matches_the_worked_example_of_facts() {
        // IEC class A, U = 5 m/s: a = 3.51, gamma^2(1 Hz, 1 m) ~ exp(-3.51 * 0.2).
        let a: f64 = 8.4 * 2.06 / 5.0 + 0.05;
        assert!((a - 3.51).abs() < 0.01);
        let g = Coherence::SimleyPao.squared(1.0, 1.0, &INPUTS);
        assert!((g - (-a * 0.2f64).exp()).abs() < 1e-3, "{g}");
    }
}
