//! The wind fields of the scenarios, one realization per (setting, run seed), built once and
//! shared by every controller and boom of that run (common random numbers). The fields
//! themselves are [`crate::wind_field`]'s: [`IecTurbulence`] (class A, hover height 2 m,
//! the coherence model named on the command line) and [`FanGust`] (its defaults: the fan
//! 2.5 m upstream, the sheet opened at 3 s +- 0.5 s).
use crate::wind_field::{Coherence, FanGust, FanGustConfig, FanSetting, IecConfig, IecTurbulence, WindField};

/// The fan setting's key in outputs.
pub fn fan_name(setting: FanSetting) -> &'static str {
    match setting {
        FanSetting::Low => "low",
        FanSetting::High => "high",
    }
}

/// One field realization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldSpec {
    /// IEC 61400-1 class A normal turbulence at `mean` m/s, covering `duration` s, with `height`
    /// (m) as its hub height (the length scales follow it).
    /// `uw` and `local` are the physics' `uw-correlation` and `local-advection`.
    /// The IEC 61400-1 field.
    Iec {
        /// m/s, the mean wind.
        mean: f64,
        /// The wind-evolution model.
        coherence: Coherence,
        /// The realization's seed.
        seed: u64,
        /// s, the record's length.
        duration: f64,
        /// m, the hub height of the length scales.
        height: f64,
        /// The u-w correlation on.
        uw: bool,
        /// Advection at the local speed on.
        local: bool,
    },
    /// The indoor fan gust (the physical jet), covering `duration` s.
    /// The indoor fan gust.
    FanSetting {
        /// The fan setting.
        fan: FanSetting,
        /// The realization's seed.
        seed: u64,
        /// s, the record's length.
        duration: f64,
    },
    /// The simple gust ([`FanGustConfig::step`]: `Physics::fan_jet` off).
    /// The simple gust.
    FanStep {
        /// The fan setting.
        fan: FanSetting,
        /// The realization's seed.
        seed: u64,
        /// s, the record's length.
        duration: f64,
    },
}

/// A built field and, for the fan, its gust onset at the vehicle (s).
pub struct BuiltField {
    /// The field.
    pub field: Box<dyn WindField>,
    /// s, the gust's onset at the vehicle (the fan only).
    pub onset: Option<f64>,
}

/// Builds a field; an error names the configuration field out of range.
pub fn build(spec: &FieldSpec) -> anyhow::Result<BuiltField> {
    match *spec {
        FieldSpec::Iec { mean, coherence, seed, duration, height, uw, local } => {
            let field = IecTurbulence::new(&IecConfig {
                mean_speed: mean,
                coherence,
                duration,
                seed,
                height,
                uw_correlation: uw,
                local_advection: local,
                ..IecConfig::default()
            })?;
            Ok(BuiltField { field: Box::new(field), onset: None })
        }
        FieldSpec::FanSetting { fan, seed, duration } => {
            let gust = FanGust::new(&FanGustConfig { setting: fan, seed, duration, ..FanGustConfig::default() })?;
            let onset = gust.onset_at(0.0);
            Ok(BuiltField { field: Box::new(gust), onset: Some(onset) })
        }
        FieldSpec::FanStep { fan, seed, duration } => {
            let gust = FanGust::new(&FanGustConfig { setting: fan, seed, duration, ..FanGustConfig::step() })?;
            let onset = gust.onset_at(0.0);
            Ok(BuiltField { field: Box::new(gust), onset: Some(onset) })
        }
    }
}
