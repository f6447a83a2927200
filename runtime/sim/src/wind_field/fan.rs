//! The indoor fan gust of the paper's hardware experiments: an industrial fan (13 000 CFM)
//! 2.5 m upstream of the hover position (+x), run up behind a sheet that is pulled away at
//! `t_open`; a jet front then travels downstream (toward -x), reaching the probe tip at `x = L`
//! before the vehicle at `x = 0`.
//!
//! The field at `p = (x, y, z)` (NED, experiment frame, hover point at the origin), `t`:
//! ```text
//! t_on(x)  = t_open + (x_fan - min(x, x_fan)) / c          front arrival (onset_at)
//! r(t, x)  = ramp((t - t_on(x)) / T_rise)                   0 before, 1 after, raised cosine
//! g(y, z)  = exp(-((y - y_a)^2 + (z - z_a)^2) / R^2)        jet profile about its axis (y_a, z_a)
//! air      = -r g (U_p + u') e1 + r g (v' e2 - w' e3)        u', v', w': the jet's turbulence
//! ```
//! with `U_p` the plateau speed on the axis and `c = k_front U_p` the speed of the front. The
//! turbulence is Kaimal-shaped, frozen, advected at `U_p` ([`LineTurbulence`] under
//! [`Coherence::Taylor`]), present only inside the jet (scaled by `r g`). Before the sheet opens
//! the room is still (zero air velocity); after the front passes the fan keeps blowing to the
//! end of the run (the paper's isolated gust: a step, no return).
//!
//! Run-to-run spread (one seed a run, [`FanGustConfig::seed`]): the sheet opens at
//! `t_open + U(-open_jitter, +open_jitter)`, the plateau is `U_nominal (1 + speed_spread N)`
//! (`N` standard normal, clipped to +-3), the jet axis is off the hover point by
//! `axis_spread N` laterally and vertically, and the turbulence has its own phases. So the
//! non-uniform profile adds to the spread, as the paper says it did.
//!
//! # Numbers
//!
//! Two come from the paper (marked); every other one is an assumption, named here and set by
//! a field of [`FanGustConfig`].
//!
//! | number | default | why |
//! | --- | --- | --- |
//! | plateau speed on the axis at the hover point, low / high | 2.0 / 4.0 m/s | paper: "approximately 2" and "approximately 4 m/s" |
//! | fan distance | 2.5 m | paper |
//! | jet axis through the hover point (up to the offset spread) | | the fan is aimed at the drone |
//! | centreline speed the same from fan to vehicle | | a round free jet keeps it for about 4 to 6 diameters (its potential core) and a 13 000 CFM fan is about 1 m across; a fan's swirling jet keeps it less far, so this is optimistic |
//! | front speed ratio `k_front` | 1.0 | the front is carried at the speed of the flow behind it, the Taylor assumption the preview itself makes (`tau = D / V`); a starting jet's head may travel slower: lower it to give the preview an arrival that comes later than it predicts |
//! | rise time `T_rise` (0 to 100 %) | 0.5 s | a sheet pulled away by hand in a few tenths of a second, plus mixing at the jet head |
//! | nominal `t_open`, jitter | 3.0 s, +-0.5 s | time to settle in hover first; the runs are aligned on onset anyway |
//! | plateau spread `speed_spread` | 5 % (1 sigma) | fan speed and room repeatability |
//! | jet radius `R` (Gaussian e-folding) | 0.6 m | the fan's radius plus the spreading of its jet over 2.5 m |
//! | axis offset `axis_spread` | 0.1 m (1 sigma, y and z each) | the drone is placed by hand in front of the fan |
//! | turbulence intensity | 5 % of `U_p` in each component | "small turbulence" in the jet a few diameters out |
//! | turbulence integral scale | 0.5 m, all components | about half the fan diameter |
//! | turbulence record period | `duration` = 30 s | longer than a gust run; the record repeats after it |

//!
//! # The physical jet (the default, [`FanGustConfig::default`])
//!
//! [`FanGustConfig::step`] is the gust above: a front at the flow's own speed, no decay, frozen
//! 5 % turbulence, no end. The default is a physical fan jet instead:
//!
//! | effect | model | numbers |
//! | --- | --- | --- |
//! | centreline decay | round free jet: its centreline speed `U_0` within the potential core, `U(s) = U_0 s_c / s` beyond it (the self-similar far field, Hussein, Capp and George, J. Fluid Mech. 258, 1994: `U_0 / U(s) = (s - s_0) / (B D)`, `B` = 5.8, the virtual origin `s_0` taken at the fan) | `s_c = B D` = 5.22 m for a 0.9 m fan (36 inch, the usual size of a 13 000 CFM rating: assumption). The fan's actual outflow follows from the flow the paper reports, not from its free-air rating: the hover point, 2.5 m out, is inside the core, so `U_0` is the paper's ~4 m/s (a face flow of 2.5 m^3/s, 42 % of the rating, which is measured in free air, without the sheet's frame and at full speed). The probe of any boom up to 2.5 m is in the core too: it reads the centreline speed that reaches the vehicle (probe / vehicle 1.0 on the axis) |
//! | turbulence growing with distance | the jet's shear layer reaches the axis at the core's end: the centreline intensity grows linearly from `turbulence_intensity` at the face (the blades' wakes, 5 %, assumption) to `turbulence_far` at `s_c` and stays there beyond (about a quarter of the local speed in the self-similar far field, Hussein, Capp and George 1994) | at the vehicle (2.5 m) 14.6 %, at a 1 m boom's probe (1.5 m) 10.7 % |
//! | starting-jet front | the head of a starting jet advances at about half the centreline speed behind it (Witze, AIAA J. 18, 1980; Sangras, Kwon and Faeth, 2002) | `k_front` = 0.5: the front takes twice the `D / U` the preview assumes |
//! | evolving turbulence | [`Coherence::Kristensen`] between planes 0.25 m apart (eddies decay as they travel) | |
//! | a gust that ends | the sheet is closed `gust_duration` after it opened; the tail travels at the local flow speed | 6 s (assumption: the gust runs through the paper's Fig. 8 window and ends before its 12 s) |
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

use super::coherence::Coherence;
use super::line::{Kaimal, LineGrid, LineTurbulence};
use super::{WindField, WindFieldError, check_positive, check_range};

/// `B` of the round free jet's centreline law `U_0 / U(s) = s / (B D)` (Hussein, Capp and
/// George, J. Fluid Mech. 258, 1994: 5.8 from their laser-Doppler data).
pub const JET_DECAY_CONSTANT: f64 = 5.8;

/// m, the fan's diameter (assumption: 36 inch, the usual size of a 13 000 CFM fan).
pub const FAN_DIAMETER: f64 = 0.9;

/// The fan's two settings in the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FanSetting {
    /// About 2 m/s at the hover point.
    Low,
    /// About 4 m/s at the hover point.
    #[default]
    High,
}

impl FanSetting {
    /// Nominal plateau speed on the jet axis at the hover point (m/s).
    pub fn nominal_speed(self) -> f64 {
        match self {
            FanSetting::Low => 2.0,
            FanSetting::High => 4.0,
        }
    }
}

/// How to build a [`FanGust`]. Every number not from the paper is an assumption (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FanGustConfig {
    /// Fan setting (nominal plateau speed).
    pub setting: FanSetting,
    /// Random seed of this run's spread; the same seed gives a bit-identical field.
    pub seed: u64,
    /// Fan distance upstream of the hover point (m, > 0).
    pub fan_distance: f64,
    /// Nominal time the sheet is pulled away (s, >= 0).
    pub open_time: f64,
    /// Half-width of the uniform spread of the opening time (s, >= 0).
    pub open_jitter: f64,
    /// Rise time of the ramp, 0 to 100 % (s, > 0).
    pub rise_time: f64,
    /// Front speed over plateau speed (> 0).
    pub front_speed_ratio: f64,
    /// Relative standard deviation of the plateau speed between runs (>= 0).
    pub speed_spread: f64,
    /// Gaussian e-folding radius of the jet profile (m, > 0).
    pub jet_radius: f64,
    /// Standard deviation of the jet axis offset from the hover point, lateral and vertical (m, >= 0).
    pub axis_spread: f64,
    /// Turbulence standard deviation over the local centreline speed, each component, at the
    /// fan's face (>= 0).
    pub turbulence_intensity: f64,
    /// The same at the end of the core and beyond (>= 0); linear in between (module doc).
    pub turbulence_far: f64,
    /// Turbulence integral scale (m, > 0).
    pub turbulence_length: f64,
    /// Simulated time the turbulence record covers without repeating (s, > 0).
    pub duration: f64,
    /// Sample interval of the turbulence record (s).
    pub dt: f64,
    /// Distance from the fan where the jet's core ends and its centreline speed starts to fall
    /// as `1 / s` (m, > 0; infinite: no decay): `B D` of the free-jet law, [`JET_DECAY_CONSTANT`]
    /// times the fan's diameter.
    pub core_length: f64,
    /// Time from the sheet opening to its closing (s, > 0; infinite: the gust never ends).
    pub gust_duration: f64,
    /// Wind evolution of the jet's turbulence between planes `turbulence_dx` apart.
    pub coherence: Coherence,
    /// Spacing of the turbulence planes (m).
    pub turbulence_dx: f64,
}

impl FanGustConfig {
    /// The simple gust (`--physics paper`): a front at the flow's speed, no decay, frozen turbulence, no end.
    pub fn step() -> FanGustConfig {
        FanGustConfig {
            front_speed_ratio: 1.0,
            turbulence_intensity: 0.05,
            turbulence_far: 0.05,
            core_length: f64::INFINITY,
            gust_duration: f64::INFINITY,
            coherence: Coherence::Taylor,
            turbulence_dx: 2.5,
            ..FanGustConfig::default()
        }
    }
}

impl Default for FanGustConfig {
    fn default() -> FanGustConfig {
        FanGustConfig {
            setting: FanSetting::High,
            seed: 0,
            fan_distance: 2.5,
            open_time: 3.0,
            open_jitter: 0.5,
            rise_time: 0.5,
            front_speed_ratio: 0.5,
            speed_spread: 0.05,
            jet_radius: 0.6,
            axis_spread: 0.1,
            turbulence_intensity: 0.05,
            turbulence_far: 0.25,
            turbulence_length: 0.5,
            duration: 30.0,
            dt: 0.01,
            core_length: JET_DECAY_CONSTANT * FAN_DIAMETER,
            gust_duration: 6.0,
            coherence: Coherence::Kristensen,
            turbulence_dx: 0.25,
        }
    }
}

/// One run's fan gust (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct FanGust {
    config: FanGustConfig,
    open_time: f64,
    plateau: f64,
    front_speed: f64,
    axis: [f64; 2],
    turbulence: LineTurbulence,
}

impl FanGust {
    /// Draws this run's spread and synthesizes its turbulence; an error names the bad field.
    pub fn new(config: &FanGustConfig) -> Result<FanGust, WindFieldError> {
        check_positive("fan_distance", config.fan_distance)?;
        check_range("open_time", config.open_time, 0.0, 1e6)?;
        check_range("open_jitter", config.open_jitter, 0.0, config.open_time)?;
        check_positive("rise_time", config.rise_time)?;
        check_range("front_speed_ratio", config.front_speed_ratio, 0.05, 10.0)?;
        check_range("speed_spread", config.speed_spread, 0.0, 0.3)?;
        check_positive("jet_radius", config.jet_radius)?;
        check_range("axis_spread", config.axis_spread, 0.0, 10.0)?;
        check_range("turbulence_intensity", config.turbulence_intensity, 0.0, 0.5)?;
        check_range("turbulence_far", config.turbulence_far, 0.0, 0.5)?;
        check_positive("turbulence_length", config.turbulence_length)?;
        check_positive("duration", config.duration)?;
        check_range("dt", config.dt, 1e-4, 0.1)?;
        for (field, value) in [("core_length", config.core_length), ("gust_duration", config.gust_duration)] {
            if value.is_nan() || value <= 0.0 {
                return Err(WindFieldError { field, value, expected: "> 0 (infinite allowed)".to_string() });
            }
        }
        check_range("turbulence_dx", config.turbulence_dx, 0.05, 10.0)?;

        let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
        let jitter = config.open_jitter * (2.0 * rng.random::<f64>() - 1.0);
        let mut normal = || rng.sample::<f64, _>(StandardNormal).clamp(-3.0, 3.0);
        let plateau = config.setting.nominal_speed() * (1.0 + config.speed_spread * normal());
        let axis = [config.axis_spread * normal(), config.axis_spread * normal()];
        let turbulence_seed = rng.random::<u64>();

        // Unit intensity: [`FanGust::intensity`] scales it along the jet.
        let sigma = plateau;
        let spectra = Kaimal { mean_speed: plateau, sigma: [sigma; 3], length: [config.turbulence_length; 3] };
        let grid = LineGrid {
            x_min: 0.0,
            x_max: config.fan_distance,
            dx: config.turbulence_dx.min(config.fan_distance),
            dt: config.dt,
            min_period: config.duration + config.fan_distance / plateau,
        };
        let turbulence = LineTurbulence::synthesize(&spectra, config.coherence, &grid, turbulence_seed);
        Ok(FanGust {
            config: *config,
            open_time: config.open_time + jitter,
            plateau,
            front_speed: config.front_speed_ratio * plateau,
            axis,
            turbulence,
        })
    }

    /// The configuration the gust was built from.
    pub fn config(&self) -> &FanGustConfig {
        &self.config
    }

    /// This run's plateau speed on the jet axis (m/s).
    pub fn plateau_speed(&self) -> f64 {
        self.plateau
    }

    /// Speed of the front (m/s, toward -x).
    pub fn front_speed(&self) -> f64 {
        self.front_speed
    }

    /// This run's time the sheet is pulled away (s): the front leaves the fan.
    pub fn open_time(&self) -> f64 {
        self.open_time
    }

    /// This run's jet axis offset from the hover point, `[y, z]` (m, NED).
    pub fn axis_offset(&self) -> [f64; 2] {
        self.axis
    }

    /// Gust onset at upstream distance `x` (m): the time the front reaches it and the ramp
    /// starts there (the ramp ends [`FanGustConfig::rise_time`] later). Align runs on
    /// `onset_at(0.0)` (the vehicle) or `onset_at(L)` (the probe).
    pub fn onset_at(&self, x: f64) -> f64 {
        self.open_time + self.travel_time(x, self.config.front_speed_ratio)
    }

    /// The centreline speed over the plateau (its value at the hover point) at upstream
    /// distance `x` (m): 1 within the core, falling as `1 / s` beyond it (module doc).
    pub fn decay(&self, x: f64) -> f64 {
        let c = &self.config;
        if c.core_length.is_infinite() {
            return 1.0;
        }
        let s = (c.fan_distance - x.min(c.fan_distance)).max(0.0);
        c.fan_distance.max(c.core_length) / s.max(c.core_length)
    }

    /// The turbulence intensity on the centreline at upstream distance `x` (m): from
    /// `turbulence_intensity` at the fan's face to `turbulence_far` at the core's end, linear in
    /// the distance from the fan, constant beyond (module doc).
    pub fn intensity(&self, x: f64) -> f64 {
        let c = &self.config;
        let s = (c.fan_distance - x.min(c.fan_distance)).max(0.0);
        let f = if c.core_length.is_infinite() { 0.0 } else { (s / c.core_length).min(1.0) };
        c.turbulence_intensity + (c.turbulence_far - c.turbulence_intensity) * f
    }

    /// Time for something moving at `ratio` times the local centreline speed to travel from the
    /// fan to `x` (s).
    fn travel_time(&self, x: f64, ratio: f64) -> f64 {
        let c = &self.config;
        let s = (c.fan_distance - x.min(c.fan_distance)).max(0.0);
        if c.core_length.is_infinite() {
            return s / (ratio * self.plateau);
        }
        // Speed U_0 in the core, U_0 s_c / s beyond it.
        let u0 = self.plateau * c.fan_distance.max(c.core_length) / c.core_length;
        let core = s.min(c.core_length) / (ratio * u0);
        let beyond = (s * s - c.core_length * c.core_length).max(0.0) / (2.0 * ratio * u0 * c.core_length);
        core + beyond
    }

    /// The time the gust's tail (the sheet closed again) reaches `x` (s; infinite if it never ends).
    pub fn end_at(&self, x: f64) -> f64 {
        self.open_time + self.config.gust_duration + self.travel_time(x, 1.0)
    }

    /// The gust's envelope `r g` in `[0, 1]` at `p` and `t`: ramp times jet profile.
    pub fn envelope(&self, p: [f64; 3], t: f64) -> f64 {
        let ramp = |s: f64| {
            if s <= 0.0 {
                0.0
            } else if s >= 1.0 {
                1.0
            } else {
                0.5 * (1.0 - (std::f64::consts::PI * s).cos())
            }
        };
        let mut ramp = ramp((t - self.onset_at(p[0])) / self.config.rise_time);
        if self.config.gust_duration.is_finite() {
            let s = (t - self.end_at(p[0])) / self.config.rise_time;
            if s > 0.0 {
                ramp *= 1.0 - if s >= 1.0 { 1.0 } else { 0.5 * (1.0 - (std::f64::consts::PI * s).cos()) };
            }
        }
        let dy = p[1] - self.axis[0];
        let dz = p[2] - self.axis[1];
        ramp * (-(dy * dy + dz * dz) / (self.config.jet_radius * self.config.jet_radius)).exp()
    }
}

impl WindField for FanGust {
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3] {
        let e = self.envelope(p, t);
        if e == 0.0 {
            return [0.0; 3];
        }
        let x = p[0].min(self.config.fan_distance);
        let i = self.intensity(x);
        let [u, v, w] = self.turbulence.fluctuation(x, t).map(|f| i * f);
        let k = self.decay(x);
        [-e * k * (self.plateau + u), e * k * v, -e * k * w]
    }
}
