//! The wind fields of the scenarios, one realization per (setting, run seed), built once and
//! shared by every controller and boom of that run (common random numbers).
use crate::sim::wind_field::WindField;

/// Longitudinal coherence (wind evolution) model of the IEC field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CoherenceChoice {
    Taylor,
    SimleyPao,
    Kristensen,
}

impl CoherenceChoice {
    pub const ALL: [CoherenceChoice; 3] =
        [CoherenceChoice::Taylor, CoherenceChoice::SimleyPao, CoherenceChoice::Kristensen];

    pub fn name(self) -> &'static str {
        match self {
            CoherenceChoice::Taylor => "taylor",
            CoherenceChoice::SimleyPao => "simley-pao",
            CoherenceChoice::Kristensen => "kristensen",
        }
    }
}

impl CoherenceChoice {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "taylor" => Ok(CoherenceChoice::Taylor),
            "simley-pao" => Ok(CoherenceChoice::SimleyPao),
            "kristensen" => Ok(CoherenceChoice::Kristensen),
            _ => Err(format!("unknown coherence `{s}` (known: taylor, simley-pao, kristensen)")),
        }
    }
}

/// The indoor fan's setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Fan {
    Low,
    High,
}

impl Fan {
    pub fn name(self) -> &'static str {
        match self {
            Fan::Low => "low",
            Fan::High => "high",
        }
    }

    /// m/s, the nominal plateau speed.
    pub fn speed(self) -> f64 {
        match self {
            Fan::Low => 2.0,
            Fan::High => 4.0,
        }
    }
}

/// One field realization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldSpec {
    /// IEC 61400-1 class A normal turbulence at `mean` m/s, covering `duration` s.
    Iec { mean: f64, coherence: CoherenceChoice, seed: u64, duration: f64 },
    /// The indoor fan gust.
    Fan { fan: Fan, seed: u64, duration: f64 },
}

/// A built field and, for the fan, its gust onset at the vehicle (s).
pub struct BuiltField {
    pub field: Box<dyn WindField>,
    pub onset: Option<f64>,
}

/// Builds a field.
pub fn build(spec: &FieldSpec) -> anyhow::Result<BuiltField> {
    match *spec {
        FieldSpec::Iec { mean, coherence, seed, duration } => {
            Ok(BuiltField { field: Box::new(PendingIec::new(mean, coherence, seed, duration)), onset: None })
        }
        FieldSpec::Fan { fan, seed, .. } => {
            let onset = 3.0 + ((splitmix_unit(seed) - 0.5) * 1.0);
            Ok(BuiltField {
                field: Box::new(PendingFan { speed: fan.speed(), open: onset - 2.5 / fan.speed() }),
                onset: Some(onset),
            })
        }
    }
}

fn splitmix_unit(seed: u64) -> f64 {
    (super::splitmix(seed) >> 11) as f64 / (1u64 << 53) as f64
}

/// TEMPORARY until `windfield` is merged: a frozen sum of sinusoids near the IEC class A
/// standard deviation. Replaced by `IecTurbulence` at the merge.
struct PendingIec {
    mean: f64,
    comps: Vec<(f64, f64, f64)>,
}

impl PendingIec {
    fn new(mean: f64, _c: CoherenceChoice, seed: u64, _d: f64) -> PendingIec {
        let sigma = 0.16 * (0.75 * mean + 5.6);
        let n = 20;
        let comps = (0..n)
            .map(|k| {
                let f = 0.02 * 1.3f64.powi(k);
                let ph = 6.283 * splitmix_unit(seed.wrapping_add(k as u64));
                let a = sigma * (2.0 / n as f64).sqrt() / (1.0 + 6.0 * f * 11.3 / mean).powf(5.0 / 6.0) * 3.0;
                (f, a, ph)
            })
            .collect();
        PendingIec { mean, comps }
    }
}

impl WindField for PendingIec {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        let tt = t + p[0] / self.mean;
        let u: f64 = self.comps.iter().map(|(f, a, ph)| a * (6.283 * f * tt + ph).sin()).sum();
        [-(self.mean + u), 0.3 * u, 0.0]
    }
}

struct PendingFan {
    speed: f64,
    open: f64,
}

impl WindField for PendingFan {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        let on = self.open + (2.5 - p[0].min(2.5)) / self.speed;
        let s = ((t - on) / 0.5).clamp(0.0, 1.0);
        [-self.speed * 0.5 * (1.0 - (std::f64::consts::PI * s).cos()), 0.0, 0.0]
    }
}
