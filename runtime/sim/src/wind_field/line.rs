//! Turbulence known along the mean-wind line: spectral synthesis on a grid of planes
//! (upstream distance `x`) by time, then O(1) interpolated queries.
//!
//! The field is `u_c(x, t) = q_c(x, t + x / U)`: the Taylor delay `x / U` carries the flow from
//! upstream (`x > 0`) to the vehicle (`x = 0`), and `q_c(x, s)` is what changes on the way (wind
//! evolution). At every plane `x_p = x_min + p dx`, `q_c(x_p, .)` is a stationary Gaussian series
//! with the one-sided spectrum `S_c(f)`; two planes `d` apart have the coherence magnitude
//! `gamma(f, d)` of the chosen [`Coherence`] model and no phase difference.
//!
//! Synthesis (the spectral method of Veers (1988) that TurbSim and evoTurb use, along one line,
//! with the Cholesky factor replaced by a circulant eigen-factorization):
//! - the record has period `T = n dt`, frequencies `f_k = k / T`, `k = 1 .. n/2 - 1`
//!   (no mean, no Nyquist term), amplitudes `a_k = sqrt(2 S_c(f_k) / T)`;
//! - the unit phasors `e^{i theta}`, `theta` uniform on `[0, 2 pi)` (a point uniform on the unit
//!   disk, normalized), come from one `Xoshiro256PlusPlus` stream per component seeded by
//!   `(seed, component)`, drawn in a fixed order (frequency, then
//!   eigenvector), the same on every platform;
//! - at each `f_k` the planes are correlated through the circulant embedding of their
//!   coherence (Dietrich and Newsam 1997): the sequence `gamma(f_k, j dx)`, `j = 0 .. P - 1`,
//!   wrapped onto a circle of `M = 2 (P - 1)` planes, has eigenvalues `lambda_m` (its FFT);
//!   plane `p` gets `X_p = a_k sum_m sqrt(lambda_m / M) e^{i theta_m} e^{2 pi i m p / M}`, one
//!   unit phasor per eigenvector, so `E[X_p X_q^*] = a_k^2 gamma(f_k, |p - q| dx)` exactly when
//!   every `lambda_m >= 0`. That holds for a coherence that is convex and decreasing in `d`,
//!   such as the exponential `simley-pao`. Kristensen's is not convex in `d`: on a
//!   0.05 m grid its matrix has negative eigenvalues above about 1 to 3 Hz (the smallest about
//!   -0.4 of 91 planes at 4 m/s), so no field has exactly that coherence; the synthesis keeps
//!   the nonnegative part (`lambda_m < 0` set to 0, then all scaled so each plane keeps unit
//!   variance), and its realized coherence falls below the formula there (`tests/wind_field.rs`
//!   measures by how much). Cost: four FFTs of `M` points per frequency, O(P log P);
//! - one inverse FFT (rustfft) per plane and component gives the series at `s = m dt`.
//!
//! Under [`Coherence::Taylor`] every plane would be the same series, so one plane is stored
//! and the field is exactly frozen at every `x`. The phases drawn for a seed do not depend on
//! the model (the embedding's size is the grid's), so the Taylor field of a seed is the
//! mean-eigenvector part of the evolving fields of that seed: common random numbers across
//! coherence models too, and at low frequency, where the energy is, that part carries most
//! of the variance.
//!
//! Queries wrap `s = t + x / U` onto the period (the record is periodic by construction, so any
//! time is valid and the field repeats after `T`), interpolate linearly in `s` between samples
//! and in `x` between planes, and clamp `x` to the grid, which covers `[x_min, x_max]` (beyond
//! it the field is the end plane's, still a valid realization, no longer evolving). Lateral and
//! vertical position is not read: the field is the line's. Linear interpolation lowers the variance of content that
//! changes within one step: by `cos^2(pi f dt)` at mid-sample in time, and by
//! `(1 + gamma(f, dx)) / 2` midway between planes.
//!
//! # u-w correlation ([`UwCospectrum`])
//!
//! Optionally (`synthesize_correlated`), the vertical component carries the surface layer's
//! Reynolds stress: at each frequency and eigenvector, `w`'s phasor is `r e_u + sqrt(1 - r^2) e_w`
//! with `e_u` the phasor `u` drew there (its stream replayed), `e_w` `w`'s own, and `r(f)` the
//! coherence `Co_uw / sqrt(S_u S_w)` of Kaimal's cospectrum. So `E[X_u X_w^*] = Co_uw(f) df`
//! at every plane, `S_w` is unchanged in expectation, and `u`, `v` are bit-identical to the
//! uncorrelated field's. The realized correlation over a long record is `-0.32` less what lies
//! below the record's lowest frequency (`tests/wind_field.rs` measures it).
//!
//! # Advection at the local speed ([`LineTurbulence::with_local_advection`])
//!
//! Taylor's delay `x / U` carries every eddy at the mean speed. With local advection on, the
//! delay is `x / (U + u_bar)`, `u_bar` the longitudinal fluctuation averaged over the transit
//! (the record's `u` at the plane nearest `x`, over the `|x| / U` of record time that ends where
//! the air reaches the vehicle): the local Taylor hypothesis (Pinton and Labbe, *Correction to
//! the Taylor hypothesis in swirling flows*, J. Phys. II France 4, 1994), in which small eddies
//! ride on the large-scale flow around them. The pointwise `u` would not do: its small-scale
//! gradient makes the delay's fixed point unstable at a 0.01 s record. Found by two fixed-point
//! steps from the mean-speed delay (window means from a running sum: O(1)), floored at
//! [`LOCAL_SPEED_FLOOR`] `U`: a gust reaches the vehicle sooner than the mean flow would bring
//! it, a lull later. At `x = 0` nothing changes.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

use super::coherence::{Coherence, CoherenceInputs};

/// Kaimal spectra of the three components (IEC 61400-1 Annex C form, one-sided, Hz):
/// `S_c(f) = 4 sigma_c^2 (L_c / U) / (1 + 6 f L_c / U)^(5/3)`, which integrates to `sigma_c^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kaimal {
    /// Mean speed `U` (m/s).
    pub mean_speed: f64,
    /// Standard deviations of `u, v, w` (m/s).
    pub sigma: [f64; 3],
    /// Integral scales `L_u, L_v, L_w` (m).
    pub length: [f64; 3],
}

impl Kaimal {
    /// One-sided power spectral density of component `c` at `f` Hz ((m/s)^2/Hz).
    pub fn psd(&self, c: usize, f: f64) -> f64 {
        let tl = self.length[c] / self.mean_speed;
        4.0 * self.sigma[c] * self.sigma[c] * tl / (1.0 + 6.0 * f * tl).powf(5.0 / 3.0)
    }

    fn coherence_inputs(&self) -> CoherenceInputs {
        CoherenceInputs {
            mean_speed: self.mean_speed,
            sigma_total: self.sigma.iter().map(|s| s * s).sum::<f64>().sqrt(),
            length_u: self.length[0],
        }
    }
}

/// The lowest local advection speed, as a fraction of the mean `U` (a gust cannot stop or
/// reverse the flow's transport in this model; at class A and 4 m/s `U + u` falls below
/// `0.25 U` in about 2 % of the record).
pub const LOCAL_SPEED_FLOOR: f64 = 0.25;

/// The u-w cospectrum of the neutral surface layer (Kaimal, Wyngaard, Izumi and Cote, 1972,
/// *Spectral characteristics of surface-layer turbulence*, QJRMS 98, eq. for `-f Co_uw / u*^2`):
/// `-Co_uw(f) = u*^2 c (z / U) / (1 + 9.6 f z / U)^2.4`. Kaimal's `c = 14` integrates to
/// `1.04 u*^2`; `c = 13.44` makes it exactly `u*^2`, the Reynolds stress `-<u w> = u*^2`.
/// The friction velocity is `u* = sigma_u / 2.5`, the neutral surface-layer ratio (Panofsky and
/// Dutton, *Atmospheric Turbulence*, 1984, ch. 7; Kaimal and Finnigan, *Atmospheric Boundary
/// Layer Flows*, 1994, ch. 1: `sigma_u : sigma_v : sigma_w = 2.5 : 2.0 : 1.25` in `u*`, the
/// ratios IEC 61400-1's `1 : 0.8 : 0.5` restate), so the correlation coefficient is
/// `<u w> / (sigma_u sigma_w) = -1 / (2.5 * 1.25) = -0.32`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UwCospectrum {
    /// Height `z` (m) of the cospectrum's similarity scaling.
    pub height: f64,
}

impl UwCospectrum {
    /// `sigma_u / u*` in the neutral surface layer.
    pub const SIGMA_U_OVER_USTAR: f64 = 2.5;
    /// Kaimal's constant, normalized so the cospectrum integrates to `u*^2`.
    pub const C: f64 = 13.44;

    /// The target correlation coefficient of `u` and `w` (up) for spectra whose `sigma_w` is
    /// `ratio` times `sigma_u`: `-1 / (2.5^2 ratio)`.
    pub fn correlation(ratio: f64) -> f64 {
        -1.0 / (Self::SIGMA_U_OVER_USTAR * Self::SIGMA_U_OVER_USTAR * ratio)
    }

    /// `-Co_uw(f)` ((m/s)^2/Hz, one-sided) for the spectra `spec`.
    pub fn cospectrum(&self, spec: &Kaimal, f: f64) -> f64 {
        let u_star = spec.sigma[0] / Self::SIGMA_U_OVER_USTAR;
        let tz = self.height / spec.mean_speed;
        -u_star * u_star * Self::C * tz / (1.0 + 9.6 * f * tz).powf(2.4)
    }

    /// The coherence `Co_uw / sqrt(S_u S_w)` at `f` (negative; at most 1 in magnitude: it is
    /// about 0.70 at its largest for the IEC spectra below 60 m, so the clip only acts above).
    pub fn coherence(&self, spec: &Kaimal, f: f64) -> f64 {
        let denom = (spec.psd(0, f) * spec.psd(2, f)).sqrt();
        if denom > 0.0 { (self.cospectrum(spec, f) / denom).max(-1.0) } else { 0.0 }
    }
}

/// Where and how finely the field is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineGrid {
    /// Nearest plane (m along +x; negative is downstream of the vehicle).
    pub x_min: f64,
    /// Farthest plane upstream (m).
    pub x_max: f64,
    /// Plane spacing (m).
    pub dx: f64,
    /// Sample interval in time (s).
    pub dt: f64,
    /// The shortest period the record may have (s); the synthesis rounds it up to an FFT size.
    pub min_period: f64,
}

/// A synthesized turbulence record on the line (fluctuations only, zero mean).
#[derive(Debug, Clone, PartialEq)]
pub struct LineTurbulence {
    advection: f64,
    /// Advect at the local speed `U + u` instead of `U` ([`LineTurbulence::with_local_advection`]).
    local_advection: bool,
    x_min: f64,
    dx: f64,
    planes: usize,
    dt: f64,
    samples: usize,
    /// `[plane][sample][component]`, so one query reads two short runs of memory.
    data: Vec<f32>,
    /// Under local advection: per plane, the running sum of `u` over the record's samples
    /// (`samples + 1` each), for O(1) window means. Empty otherwise.
    cum_u: Vec<f64>,
}

/// `e^{i theta}` with `theta` uniform on `[0, 2 pi)`: a point uniform on the unit disk
/// (rejection from the square), normalized. Exact, and cheaper than a `sin_cos`.
fn unit_phasor(rng: &mut Xoshiro256PlusPlus) -> Complex<f64> {
    loop {
        let x = 2.0 * rng.random::<f64>() - 1.0;
        let y = 2.0 * rng.random::<f64>() - 1.0;
        let r2 = x * x + y * y;
        if r2 > 1e-12 && r2 <= 1.0 {
            let inv = 1.0 / r2.sqrt();
            return Complex::new(x * inv, y * inv);
        }
    }
}

/// The smallest even `n >= target` whose prime factors are 2, 3 and 5 (a fast FFT size).
fn fft_size(target: usize) -> usize {
    let mut n = target.max(2);
    loop {
        let mut m = n;
        for p in [2, 3, 5] {
            while m.is_multiple_of(p) {
                m /= p;
            }
        }
        if m == 1 && n.is_multiple_of(2) {
            return n;
        }
        n += 1;
    }
}

impl LineTurbulence {
    /// Synthesizes one realization. The caller has checked the inputs (finite, positive
    /// spacing and speed, `x_max >= x_min`).
    pub fn synthesize(spec: &Kaimal, coherence: Coherence, grid: &LineGrid, seed: u64) -> LineTurbulence {
        LineTurbulence::synthesize_correlated(spec, coherence, grid, seed, None)
    }

    /// As [`LineTurbulence::synthesize`]; with `uw` the vertical component is correlated with
    /// the longitudinal one by that cospectrum (module doc, "u-w correlation"). `u` and `v` are
    /// the same as without it; `w` draws the same phasors, mixed with `u`'s.
    pub fn synthesize_correlated(
        spec: &Kaimal,
        coherence: Coherence,
        grid: &LineGrid,
        seed: u64,
        uw: Option<&UwCospectrum>,
    ) -> LineTurbulence {
        let n = fft_size((grid.min_period / grid.dt).ceil() as usize);
        let df = 1.0 / (n as f64 * grid.dt);
        let grid_planes = (((grid.x_max - grid.x_min) / grid.dx - 1e-9).ceil().max(1.0) as usize + 1).max(2);
        // Circulant embedding of the planes' coherence: period `embed` planes along x. Its size
        // is the grid's under every model, so the phases drawn for a seed are the same.
        let embed = 2 * (grid_planes - 1);
        let planes = if coherence == Coherence::Taylor { 1 } else { grid_planes };
        let nf = n / 2; // frequencies 1 .. nf - 1
        let inputs = spec.coherence_inputs();
        let mut planner = FftPlanner::<f64>::new();
        let fft_x = planner.plan_fft_forward(embed);
        let ifft_x = planner.plan_fft_inverse(embed);
        let ifft_t = planner.plan_fft_inverse(n);

        // Per frequency: sqrt(lambda_m / embed), lambda the circulant's eigenvalues (clipped at
        // 0, renormalized to unit variance per plane). Under Taylor (coherence 1) exactly the
        // mean eigenvector: every plane is the same series.
        let mut weights = vec![0.0; nf * embed];
        let mut buf_x = vec![Complex::new(0.0, 0.0); embed];
        for k in 1..nf {
            let w = &mut weights[k * embed..(k + 1) * embed];
            if coherence == Coherence::Taylor {
                w[0] = 1.0;
                continue;
            }
            let f = k as f64 * df;
            for j in 0..planes {
                let r = Complex::new(coherence.magnitude(f, j as f64 * grid.dx, &inputs), 0.0);
                buf_x[j] = r;
                buf_x[(embed - j) % embed] = r;
            }
            fft_x.process(&mut buf_x);
            let mut trace = 0.0;
            for (wm, z) in w.iter_mut().zip(&buf_x) {
                *wm = z.re.max(0.0);
                trace += *wm;
            }
            for wm in w.iter_mut() {
                *wm = (*wm / trace).sqrt();
            }
        }

        let mut data = vec![0.0f32; planes * n * 3];
        let mut series = vec![Complex::new(0.0, 0.0); planes * n];
        // Frequencies in blocks, so the scatter into plane-major `series` writes whole lines.
        const BLOCK: usize = 16;
        let mut block = vec![Complex::new(0.0, 0.0); BLOCK * embed];
        let stream =
            |c: usize| Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15u64.wrapping_mul(c as u64 + 1));
        for c in 0..3 {
            let mut rng = stream(c);
            // For a correlated w: u's phasors again, drawn in the same order from u's stream.
            let mut rng_u = (c == 2 && uw.is_some()).then(|| stream(0));
            series.fill(Complex::new(0.0, 0.0));
            for k0 in (1..nf).step_by(BLOCK) {
                let kn = BLOCK.min(nf - k0);
                for (b, row) in block.chunks_exact_mut(embed).take(kn).enumerate() {
                    let k = k0 + b;
                    let f = k as f64 * df;
                    let amp = (2.0 * spec.psd(c, f) * df).sqrt();
                    let weights_k = &weights[k * embed..(k + 1) * embed];
                    match (&mut rng_u, uw) {
                        (Some(ru), Some(co)) => {
                            let r = co.coherence(spec, f);
                            let s = (1.0 - r * r).sqrt();
                            for (z, wm) in row.iter_mut().zip(weights_k) {
                                let e_u = unit_phasor(ru);
                                *z = (e_u * r + unit_phasor(&mut rng) * s) * (amp * wm);
                            }
                        }
                        _ => {
                            for (z, wm) in row.iter_mut().zip(weights_k) {
                                *z = unit_phasor(&mut rng) * (amp * wm);
                            }
                        }
                    }
                    if planes == 1 {
                        row[0] = row.iter().sum(); // plane 0 of the inverse FFT
                    } else {
                        ifft_x.process(row);
                    }
                }
                for p in 0..planes {
                    for b in 0..kn {
                        series[p * n + k0 + b] = block[b * embed + p];
                    }
                }
            }
            ifft_t.process(&mut series);
            for (i, z) in series.iter().enumerate() {
                data[i * 3 + c] = z.re as f32;
            }
        }
        LineTurbulence {
            advection: spec.mean_speed,
            local_advection: false,
            x_min: grid.x_min,
            dx: grid.dx,
            planes,
            dt: grid.dt,
            samples: n,
            data,
            cum_u: Vec::new(),
        }
    }

    /// The record's period `T` (s): the field repeats after it.
    pub fn period(&self) -> f64 {
        self.samples as f64 * self.dt
    }

    /// Sample interval `dt` (s).
    pub fn sample_interval(&self) -> f64 {
        self.dt
    }

    /// Number of planes stored (1 under Taylor's frozen turbulence).
    pub fn planes(&self) -> usize {
        self.planes
    }

    /// Fluctuation `[u, v, w]` (m/s) at upstream distance `x` (m) and time `t` (s): `u` along
    /// the mean wind, `v` lateral, `w` up. O(1): two planes, two samples, no allocation.
    pub fn fluctuation(&self, x: f64, t: f64) -> [f64; 3] {
        if !self.local_advection || x == 0.0 {
            return self.frozen_at(x, t + x / self.advection);
        }
        // The local Taylor hypothesis (module doc): the delay x / (U + u_bar), u_bar the
        // longitudinal fluctuation averaged over the transit, by two fixed-point steps.
        let transit = x.abs() / self.advection;
        let floor = LOCAL_SPEED_FLOOR * self.advection;
        let mut s = t + x / self.advection;
        for _ in 0..2 {
            let u_bar = self.transit_mean_u(x, s, transit);
            s = t + x / (self.advection + u_bar).max(floor);
        }
        self.frozen_at(x, s)
    }

    /// This record advected at the local speed `U + u_bar` (`true`) or at the mean `U` (module
    /// doc).
    pub fn with_local_advection(mut self, on: bool) -> LineTurbulence {
        self.local_advection = on;
        self.cum_u = Vec::new();
        if on {
            let n = self.samples;
            self.cum_u.reserve(self.planes * (n + 1));
            for p in 0..self.planes {
                let mut acc = 0.0;
                self.cum_u.push(0.0);
                for i in 0..n {
                    acc += self.data[(p * n + i) * 3] as f64;
                    self.cum_u.push(acc);
                }
            }
        }
        self
    }

    /// The mean of `u` at the plane nearest `x` over the record times `[s - window, s]`
    /// (whole samples, wrapped onto the period). NaN in, NaN out; never panics.
    fn transit_mean_u(&self, x: f64, s: f64, window: f64) -> f64 {
        let n = self.samples;
        if !(s.is_finite() && window.is_finite()) || self.cum_u.is_empty() {
            return f64::NAN;
        }
        let p = if self.planes == 1 {
            0
        } else {
            (((x - self.x_min) / self.dx).round().max(0.0) as usize).min(self.planes - 1)
        };
        let m = ((window / self.dt).round() as usize).clamp(1, n);
        let raw = (s / self.dt).floor();
        let end = (raw - (raw / n as f64).floor() * n as f64) as usize % n; // inclusive
        let cum = &self.cum_u[p * (n + 1)..(p + 1) * (n + 1)];
        let sum =
            if end + 1 >= m { cum[end + 1] - cum[end + 1 - m] } else { cum[end + 1] + (cum[n] - cum[n + end + 1 - m]) };
        sum / m as f64
    }

    /// `q_c(x, s)`: the record at plane `x` and record time `s` (interpolated, wrapped).
    fn frozen_at(&self, x: f64, s_time: f64) -> [f64; 3] {
        let n = self.samples;
        let raw = s_time / self.dt;
        let s = raw - (raw / n as f64).floor() * n as f64; // wrapped onto [0, n]
        let i0 = (s as usize).min(n - 1); // NaN casts to 0: a NaN query returns NaN, never panics
        let a = s - i0 as f64;
        let i1 = if i0 + 1 == n { 0 } else { i0 + 1 };
        let (p0, b) = if self.planes == 1 {
            (0, 0.0)
        } else {
            let q = ((x - self.x_min) / self.dx).clamp(0.0, (self.planes - 1) as f64);
            let p0 = (q as usize).min(self.planes - 2);
            (p0, q - p0 as f64)
        };
        let at = |p: usize, i: usize, c: usize| self.data[(p * n + i) * 3 + c] as f64;
        std::array::from_fn(|c| {
            let lo = at(p0, i0, c) + a * (at(p0, i1, c) - at(p0, i0, c));
            if b == 0.0 {
                return lo;
            }
            let hi = at(p0 + 1, i0, c) + a * (at(p0 + 1, i1, c) - at(p0 + 1, i0, c));
            lo + b * (hi - lo)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(coherence: Coherence) -> LineTurbulence {
        let spec = Kaimal { mean_speed: 4.0, sigma: [1.0, 0.8, 0.5], length: [11.0, 3.8, 0.9] };
        let grid = LineGrid { x_min: -0.5, x_max: 1.0, dx: 0.1, dt: 0.01, min_period: 10.0 };
        LineTurbulence::synthesize(&spec, coherence, &grid, 3)
    }

    #[test]
    fn queries_wrap_in_time_clamp_in_x_and_never_panic() {
        let line = small(Coherence::SimleyPao);
        let period = line.period();
        let a = line.fluctuation(0.3, 1.234);
        let b = line.fluctuation(0.3, 1.234 + 3.0 * period);
        let c = line.fluctuation(0.3, 1.234 - period);
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-9 && (a[i] - c[i]).abs() < 1e-9, "{a:?} {b:?} {c:?}");
        }
        // Beyond the grid, the end plane (at its own Taylor time).
        let far = line.fluctuation(5.0, 2.0 - 5.0 / 4.0);
        let end = line.fluctuation(1.0, 2.0 - 1.0 / 4.0);
        assert_eq!(far, end);
        assert!(line.fluctuation(f64::NAN, 1.0).iter().all(|v| v.is_nan()));
        assert!(line.fluctuation(0.0, f64::NAN).iter().all(|v| v.is_nan()));
        assert!(line.fluctuation(0.0, f64::INFINITY).iter().all(|v| v.is_nan()));
        assert!(line.fluctuation(0.0, 1e300).iter().all(|v| v.is_finite()));
    }

    #[test]
    fn taylor_stores_one_plane_and_is_frozen() {
        let line = small(Coherence::Taylor);
        assert_eq!(line.planes(), 1);
        assert_eq!(small(Coherence::Kristensen).planes(), 16);
        assert_eq!(line.fluctuation(0.8, 3.0), line.fluctuation(0.0, 3.0 + 0.8 / 4.0));
    }

    #[test]
    fn fft_sizes_are_smooth_and_even() {
        assert_eq!(fft_size(7000), 7200);
        assert_eq!(fft_size(1), 2);
        assert_eq!(fft_size(8192), 8192);
        assert_eq!(fft_size(7291), 7500);
    }
}
