//! The simulator's wind fields against their definitions: IEC/Kaimal standard deviations and
//! spectra, the frozen-turbulence delay and the coherence of wind evolution, the fan gust's
//! front, determinism. Release mode: `cargo test --release -p windmpc-sim --test wind_field`.
//!
//! Statistics are taken over one full period of the record (the FFT bins then are the
//! synthesized frequencies: no leakage) and averaged over seeds and frequency bands, so each
//! estimate has a stated spread well inside its margin.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use windmpc_sim::wind_field::{
    Coherence, FanGust, FanGustConfig, FanSetting, IecConfig, IecTurbulence, Kaimal, WindField,
};

/// Fluctuation `[u, v, w]` read through the public `velocity` (NED air velocity).
fn fluctuation(field: &IecTurbulence, x: f64, t: f64) -> [f64; 3] {
    let a = field.velocity([x, 0.0, -2.0], t);
    [-a[0] - field.config().mean_speed, a[1], -a[2]]
}

/// One full period of the three components at `x`, sampled at the record's `dt` at times
/// `m dt - shift` (a `shift` of `x / U` samples the evolving part on its own grid).
fn record(field: &IecTurbulence, x: f64, shift: f64) -> [Vec<f64>; 3] {
    let line = field.line();
    let n = (line.period() / line.sample_interval()).round() as usize;
    let dt = line.sample_interval();
    let mut out: [Vec<f64>; 3] = Default::default();
    for m in 0..n {
        let u = fluctuation(field, x, m as f64 * dt - shift);
        for c in 0..3 {
            out[c].push(u[c]);
        }
    }
    out
}

/// DFT bins `X_k`, `k = 0 .. n/2`.
fn dft(x: &[f64]) -> Vec<Complex<f64>> {
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
    FftPlanner::<f64>::new().plan_fft_forward(buf.len()).process(&mut buf);
    buf.truncate(x.len() / 2);
    buf
}

fn variance(x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64
}

fn field(mean_speed: f64, coherence: Coherence, seed: u64) -> IecTurbulence {
    IecTurbulence::new(&IecConfig { mean_speed, coherence, seed, ..IecConfig::default() }).unwrap()
}

/// Points at the vehicle, between planes (1.025 m is midway on the 0.05 m grid) and at the
/// longest boom.
const XS: [f64; 3] = [0.0, 1.025, 2.5];
const SEEDS: [u64; 4] = [1, 2, 3, 4];

#[test]
fn iec_standard_deviations_match_the_ntm_targets() {
    // Target sigma_1 = I_ref (0.75 V + 5.6), sigma_2 = 0.8 sigma_1, sigma_3 = 0.5 sigma_1; the
    // measured std is the root of the variance pooled over 4 seeds and 3 points, each over a
    // full 72 s period. Margin 10 %. Expected below target: the variance below 1 / period is
    // not synthesized (u at 4 m/s: about -3 % in std), nor above the 50 Hz Nyquist frequency
    // (w at 10 m/s, L_w / U = 0.09 s: 11 % of its variance, -5 % in std), and interpolation
    // between samples and planes loses a little more.
    for mean_speed in [4.0, 10.0] {
        let mut var = [0.0; 3];
        let mut sigma = [0.0; 3];
        for seed in SEEDS {
            let f = field(mean_speed, Coherence::SimleyPao, seed);
            sigma = f.spectra().sigma;
            for x in XS {
                let r = record(&f, x, 0.0);
                for c in 0..3 {
                    var[c] += variance(&r[c]) / (SEEDS.len() * XS.len()) as f64;
                }
            }
        }
        let expected_sigma_1 = 0.16 * (0.75 * mean_speed + 5.6);
        assert!((sigma[0] - expected_sigma_1).abs() < 1e-12);
        assert!((sigma[1] - 0.8 * expected_sigma_1).abs() < 1e-12 && (sigma[2] - 0.5 * expected_sigma_1).abs() < 1e-12);
        for c in 0..3 {
            let ratio = var[c].sqrt() / sigma[c];
            println!(
                "V = {mean_speed} m/s, component {c}: std {:.4} target {:.4} ratio {ratio:.4}",
                var[c].sqrt(),
                sigma[c]
            );
            assert!((0.9..=1.1).contains(&ratio), "V {mean_speed} component {c}: std/target {ratio}");
        }
    }
}

/// Band-averaged periodograms against the band-averaged Kaimal spectrum, on a 300 s record
/// (bounded grid: 0 to 2.5 m) so that the low bands hold enough bins.
fn check_spectra(mean_speed: f64, coherence: Coherence) {
    // Bands log-spaced from 0.03 to 3 Hz (above ~3 Hz linear interpolation in time lowers the
    // content by more than 2 %: module doc of `line`). Each band sums >= 9 bins x 8 seeds x 3
    // points. Under evolution a bin's power at one point is random (its relative spread is
    // at most 1, the chi-square with 2 degrees of freedom, and about 0.5 in the lowest bands,
    // where the planes are nearly coherent and the spread small); the lowest band's estimate
    // has a relative spread of about 4 %, the upper bands' below 1 %. Margin 10 %.
    let edges = [0.03, 0.06, 0.12, 0.25, 0.5, 1.0, 2.0, 3.0];
    let mut measured = [[0.0; 7]; 3];
    let mut target = [[0.0; 7]; 3];
    let mut spec: Option<Kaimal> = None;
    for seed in 1..=8 {
        let config =
            IecConfig { mean_speed, coherence, seed, duration: 300.0, x_min: 0.0, x_max: 2.5, ..IecConfig::default() };
        let f = IecTurbulence::new(&config).unwrap();
        let period = f.line().period();
        let df = 1.0 / period;
        let n = (period / f.line().sample_interval()).round() as usize;
        spec = Some(*f.spectra());
        for x in XS {
            let r = record(&f, x, 0.0);
            for c in 0..3 {
                let bins = dft(&r[c]);
                for (k, z) in bins.iter().enumerate().skip(1) {
                    let fk = k as f64 * df;
                    if let Some(b) = edges.windows(2).position(|e| fk >= e[0] && fk < e[1]) {
                        measured[c][b] += 2.0 * z.norm_sqr() / (n as f64 * n as f64 * df);
                        target[c][b] += f.spectra().psd(c, fk);
                    }
                }
            }
        }
    }
    let spec = spec.unwrap();
    for c in 0..3 {
        for b in 0..7 {
            let ratio = measured[c][b] / target[c][b];
            println!(
                "{coherence} V = {mean_speed}: component {c} band {:.2}-{:.2} Hz: S/S_kaimal {ratio:.4} (L = {:.2} m)",
                edges[b],
                edges[b + 1],
                spec.length[c]
            );
            assert!((0.9..=1.1).contains(&ratio), "{coherence} component {c} band {b}: {ratio}");
        }
    }
}

#[test]
fn iec_spectra_match_kaimal_under_every_coherence_model() {
    for coherence in Coherence::ALL {
        check_spectra(4.0, coherence);
    }
    check_spectra(10.0, Coherence::SimleyPao);
}

/// The lag (s) that maximizes the correlation of `u(d, t)` with `u(0, t + lag)`, and that
/// correlation, over lags 0 to 1 s in 5 ms steps.
fn best_lag(field: &IecTurbulence, d: f64) -> (f64, f64) {
    let dt = 0.01;
    let n = 6000;
    let up: Vec<f64> = (0..n).map(|m| fluctuation(field, d, m as f64 * dt)[0]).collect();
    let mut best = (0.0, f64::MIN);
    for l in 0..=200 {
        let lag = l as f64 * 0.005;
        let down: Vec<f64> = (0..n).map(|m| fluctuation(field, 0.0, m as f64 * dt + lag)[0]).collect();
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for m in 0..n {
            sab += up[m] * down[m];
            saa += up[m] * up[m];
            sbb += down[m] * down[m];
        }
        let rho = sab / (saa * sbb).sqrt();
        if rho > best.1 {
            best = (lag, rho);
        }
    }
    best
}

#[test]
fn frozen_turbulence_delay_between_two_planes_is_d_over_u() {
    // Under `taylor` the air at d upstream reaches the vehicle d / U later, unchanged: the
    // cross-correlation peaks at d / U (within one 5 ms lag step) at 1 (within 5e-3: f32
    // storage, and linear interpolation in time where d / U is not a multiple of dt). Under
    // `simley-pao` it peaks near d / U at the height its coherence predicts, lower the farther
    // apart the planes.
    for (mean_speed, d) in [(4.0, 1.0), (4.0, 2.0), (7.0, 2.5), (2.0, 0.5)] {
        let frozen = field(mean_speed, Coherence::Taylor, 11);
        let (lag, rho) = best_lag(&frozen, d);
        println!("taylor V {mean_speed} d {d}: peak at {lag:.3} s (d/U {:.3}), rho {rho:.5}", d / mean_speed);
        assert!((lag - d / mean_speed).abs() <= 0.0051, "taylor V {mean_speed} d {d}: lag {lag}");
        assert!(rho > 0.995, "taylor V {mean_speed} d {d}: rho {rho}");
    }
    let evolving = field(4.0, Coherence::SimleyPao, 11);
    let spec = *evolving.spectra();
    let inputs = windmpc_sim::wind_field::coherence::CoherenceInputs {
        mean_speed: 4.0,
        sigma_total: spec.sigma.iter().map(|s| s * s).sum::<f64>().sqrt(),
        length_u: spec.length[0],
    };
    let df = 1.0 / evolving.line().period();
    let mut last = 1.0;
    for d in [0.5, 1.0, 2.5] {
        let (lag, rho) = best_lag(&evolving, d);
        // Expected correlation at the Taylor delay: sum gamma S / sum S over the record's bins.
        let (mut num, mut den) = (0.0, 0.0);
        for k in 1..(0.5 / evolving.line().sample_interval() / df) as usize {
            let f = k as f64 * df;
            num += Coherence::SimleyPao.magnitude(f, d, &inputs) * spec.psd(0, f);
            den += spec.psd(0, f);
        }
        let expected = num / den;
        println!("simley-pao V 4 d {d}: peak at {lag:.3} s (d/U {:.3}), rho {rho:.4}, expected {expected:.4}", d / 4.0);
        // One 60 s realization: the peak is broad (evolution has no phase, so it is centred on
        // d / U) and its height is a sample estimate; margins 0.05 s and 0.1.
        assert!((lag - d / 4.0).abs() <= 0.05, "simley-pao d {d}: lag {lag}");
        assert!((rho - expected).abs() < 0.1, "simley-pao d {d}: rho {rho}, expected {expected}");
        assert!(rho < last && rho < 0.99, "simley-pao d {d}: rho {rho} (previous {last})");
        last = rho;
    }
}

#[test]
fn evolution_coherence_follows_each_models_formula() {
    // Magnitude-squared coherence between the evolving parts at 0 and d (the Taylor delay
    // taken out), from cross-spectra summed over a band, 4 seeds, u, v and w; against the same
    // sums of the model (gamma S summed over the band, squared, over the summed S squared).
    // A band holds >= 4 x 3 x 20 bins: estimator bias (1 - gamma^2)^2 / M < 0.01 and spread
    // < 0.03. Margin 0.06 absolute; 0.1 for `kristensen` above 0.6 Hz, where its matrix is not
    // positive semi-definite and the synthesis realizes only its nonnegative part (module doc
    // of `line`), measured 0.02 to 0.05 below the formula there.
    let bands = [(0.05, 0.2), (0.2, 0.6), (0.6, 1.5), (1.5, 3.0)];
    for coherence in [Coherence::SimleyPao, Coherence::Kristensen, Coherence::Taylor] {
        for d in [0.5, 1.0, 2.5] {
            let mut sxy = [Complex::new(0.0, 0.0); 4];
            let mut sxx = [0.0; 4];
            let mut syy = [0.0; 4];
            let mut model_xy = [0.0; 4];
            let mut model_s = [0.0; 4];
            for seed in SEEDS {
                let f = field(4.0, coherence, seed);
                let df = 1.0 / f.line().period();
                let inputs = windmpc_sim::wind_field::coherence::CoherenceInputs {
                    mean_speed: 4.0,
                    sigma_total: f.spectra().sigma.iter().map(|s| s * s).sum::<f64>().sqrt(),
                    length_u: f.spectra().length[0],
                };
                let a = record(&f, 0.0, 0.0);
                let b = record(&f, d, d / 4.0);
                for c in 0..3 {
                    let (xa, xb) = (dft(&a[c]), dft(&b[c]));
                    for k in 1..xa.len() {
                        let fk = k as f64 * df;
                        if let Some(i) = bands.iter().position(|&(lo, hi)| fk >= lo && fk < hi) {
                            sxy[i] += xa[k] * xb[k].conj();
                            sxx[i] += xa[k].norm_sqr();
                            syy[i] += xb[k].norm_sqr();
                            let s = f.spectra().psd(c, fk);
                            model_xy[i] += coherence.magnitude(fk, d, &inputs) * s;
                            model_s[i] += s;
                        }
                    }
                }
            }
            for i in 0..4 {
                let measured = sxy[i].norm_sqr() / (sxx[i] * syy[i]);
                let model = (model_xy[i] / model_s[i]).powi(2);
                println!(
                    "{coherence} d {d} m band {:.2}-{:.2} Hz: coherence^2 {measured:.3} model {model:.3}",
                    bands[i].0, bands[i].1
                );
                let margin = if coherence == Coherence::Kristensen && bands[i].0 >= 0.6 { 0.1 } else { 0.06 };
                assert!((measured - model).abs() < margin, "{coherence} d {d} band {i}: {measured} vs {model}");
            }
        }
    }
}

#[test]
fn fan_gust_front_reaches_the_probe_before_the_vehicle() {
    // The first time the air moves at x (scanned in 1 ms steps through `velocity`) is the
    // front's arrival: at the probe (x = L) it comes L / c earlier than at the vehicle, c the
    // front speed (within 2.5 ms: two 1 ms scans), and `onset_at` says when (within one step).
    for setting in [FanSetting::Low, FanSetting::High] {
        for seed in 0..5 {
            let gust = FanGust::new(&FanGustConfig { setting, seed, ..FanGustConfig::step() }).unwrap();
            let first_motion = |x: f64| {
                (0..20_000).map(|i| i as f64 * 1e-3).find(|&t| gust.velocity([x, 0.0, 0.0], t) != [0.0; 3]).unwrap()
            };
            let c = gust.front_speed();
            for boom in [0.5, 1.0, 1.25] {
                let (at_probe, at_vehicle) = (first_motion(boom), first_motion(0.0));
                assert!(at_probe < at_vehicle, "{setting:?} seed {seed} L {boom}");
                let lead = at_vehicle - at_probe;
                assert!(
                    (lead - boom / c).abs() < 2.5e-3,
                    "{setting:?} seed {seed} L {boom}: lead {lead} vs {}",
                    boom / c
                );
                assert!(
                    (gust.onset_at(boom) - at_probe).abs() <= 1.01e-3
                        && (gust.onset_at(0.0) - at_vehicle).abs() <= 1.01e-3
                );
            }
            // After the ramp, the headwind on the jet axis is the plateau (within the 5 %
            // turbulence, 4 sigma) and lower off the axis (Gaussian profile, R = 0.6 m).
            let t = gust.onset_at(0.0) + gust.config().rise_time + 1.0;
            let axis = gust.axis_offset();
            let on_axis = -gust.velocity([0.0, axis[0], axis[1]], t)[0];
            let off_axis = -gust.velocity([0.0, axis[0] + 0.6, axis[1]], t)[0];
            let plateau = gust.plateau_speed();
            assert!(
                (on_axis - plateau).abs() < 4.0 * 0.05 * plateau,
                "{setting:?} seed {seed}: {on_axis} vs {plateau}"
            );
            assert!(off_axis < 0.5 * on_axis, "{setting:?} seed {seed}: off axis {off_axis}, on {on_axis}");
            let nominal = setting.nominal_speed();
            assert!((plateau - nominal).abs() <= 3.0 * 0.05 * nominal);
        }
    }
}

#[test]
fn fan_gust_runs_spread() {
    let gusts: Vec<FanGust> =
        (0..10).map(|seed| FanGust::new(&FanGustConfig { seed, ..FanGustConfig::default() }).unwrap()).collect();
    let onsets: Vec<f64> = gusts.iter().map(|g| g.onset_at(0.0)).collect();
    let plateaus: Vec<f64> = gusts.iter().map(|g| g.plateau_speed()).collect();
    let spread = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread(&onsets) > 0.1 && spread(&onsets) <= 1.0, "{onsets:?}");
    assert!(spread(&plateaus) > 0.05, "{plateaus:?}");
}

/// Samples of every component at points along the line and off it, in bits.
fn fingerprint(field: &dyn WindField) -> Vec<u64> {
    let mut out = Vec::new();
    for i in 0..400 {
        let t = i as f64 * 0.173;
        for x in [-0.7, 0.0, 0.33, 1.0, 2.5, 3.2] {
            out.extend(field.velocity([x, 0.05 * (i % 3) as f64, -1.0], t).map(f64::to_bits));
        }
    }
    out
}

#[test]
fn same_seed_gives_identical_fields_and_different_seeds_differ() {
    for coherence in Coherence::ALL {
        let a = fingerprint(&field(4.0, coherence, 5));
        let b = fingerprint(&field(4.0, coherence, 5));
        let c = fingerprint(&field(4.0, coherence, 6));
        assert_eq!(a, b, "{coherence}: same seed");
        let same = a.iter().zip(&c).filter(|(x, y)| x == y).count();
        assert!(same < a.len() / 100, "{coherence}: {same} of {} samples equal across seeds", a.len());
    }
    let gust =
        |seed| FanGust::new(&FanGustConfig { setting: FanSetting::Low, seed, ..FanGustConfig::default() }).unwrap();
    assert_eq!(fingerprint(&gust(9)), fingerprint(&gust(9)));
    assert_ne!(fingerprint(&gust(9)), fingerprint(&gust(10)));
}

#[test]
fn bad_configs_name_the_field() {
    let e = IecTurbulence::new(&IecConfig { mean_speed: -1.0, ..IecConfig::default() }).unwrap_err();
    assert_eq!((e.field, e.value), ("mean_speed", -1.0));
    let e = IecTurbulence::new(&IecConfig { x_max: -2.0, ..IecConfig::default() }).unwrap_err();
    assert_eq!(e.field, "x_max");
    assert!(e.to_string().contains("x_max = -2"), "{e}");
    let e = FanGust::new(&FanGustConfig { jet_radius: f64::NAN, ..FanGustConfig::default() }).unwrap_err();
    assert_eq!(e.field, "jet_radius");
}

#[test]
fn one_seed_shares_its_large_eddies_across_coherence_models() {
    // The phases of a seed are the same under every model, so `taylor` and `simley-pao` of one
    // seed share the mean-eigenvector part of the field: at the vehicle their u series are
    // correlated (measured 0.82 to 0.85 at 4 m/s, seeds 21-24; margin: > 0.65). Two independent 72 s records
    // dominated by a few slow eddies have a sample correlation of spread ~0.3 around 0, so a
    // single seed's 0.65 is not chance.
    let series = |coherence, seed| record(&field(4.0, coherence, seed), 0.0, 0.0)[0].clone();
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    for seed in [21, 22, 23, 24] {
        let (a, b) = (series(Coherence::Taylor, seed), series(Coherence::SimleyPao, seed));
        let rho = dot(&a, &b) / (dot(&a, &a) * dot(&b, &b)).sqrt();
        println!("seed {seed}: taylor vs simley-pao at the vehicle, rho {rho:.3}");
        assert!(rho > 0.65, "seed {seed}: {rho}");
    }
}

/// The IEC field's length scales and spectra against IEC 61400-1 Ed. 3's closed
/// forms, written out here from the standard (not from `iec.rs`): `Lambda_1 = 0.7 z` below 60 m
/// and 42 m above, `L_u, L_v, L_w = 8.1, 2.7, 0.66 Lambda_1`, `sigma_1 = I_ref (0.75 V + 5.6)`,
/// `sigma_2, sigma_3 = 0.8, 0.5 sigma_1`, and the Kaimal spectrum at a few frequencies.
#[test]
fn iec_length_scales_and_spectra_match_the_standards_closed_form() {
    use windmpc_sim::wind_field::IecClass;
    use windmpc_sim::wind_field::iec::iec_kaimal;
    // (height m, Lambda_1 m): the hover heights and one above the 60 m knee.
    for (z, lambda) in [(1.0, 0.7), (2.0, 1.4), (10.0, 7.0), (59.0, 41.3), (90.0, 42.0)] {
        let k = iec_kaimal(4.0, IecClass::A, z);
        for (i, factor) in [8.1, 2.7, 0.66].into_iter().enumerate() {
            let expected: f64 = factor * lambda;
            assert!((k.length[i] - expected).abs() < 1e-12 * expected, "z {z}: L[{i}] {} vs {expected}", k.length[i]);
        }
    }
    // Class A (I_ref = 0.16) at 4 m/s: sigma_1 = 0.16 x 8.6 = 1.376 m/s.
    let k = iec_kaimal(4.0, IecClass::A, 2.0);
    for (i, s) in [1.376, 1.1008, 0.688].into_iter().enumerate() {
        assert!((k.sigma[i] - s).abs() < 1e-12, "sigma[{i}] {} vs {s}", k.sigma[i]);
    }
    // The Kaimal spectrum S(f) = 4 sigma^2 (L / V) / (1 + 6 f L / V)^(5/3), and its integral is sigma^2.
    for f in [0.01, 0.1, 0.5, 1.0, 5.0] {
        for (i, (s, l)) in [(1.376, 11.34), (1.1008, 3.78), (0.688, 0.924)].into_iter().enumerate() {
            let tl: f64 = l / 4.0;
            let expected = 4.0 * s * s * tl / (1.0 + 6.0 * f * tl).powf(5.0 / 3.0);
            let got = k.psd(i, f);
            assert!((got - expected).abs() < 1e-9 * expected, "S[{i}]({f}) {got} vs {expected}");
        }
    }
    // Integral over f in (0, inf): substitute x = 6 f L / V, int_0^inf (1 + x)^(-5/3) dx = 3/2,
    // so int S = 4 sigma^2 / 6 * 3/2 = sigma^2. Checked numerically on a log grid.
    let (mut integral, mut f) = (0.0, 1e-5);
    while f < 1e4 {
        let df = f * 0.001;
        integral += k.psd(0, f + 0.5 * df) * df;
        f += df;
    }
    let tail = 4.0 * 1.376f64.powi(2) / 6.0 * 1.5 * (1.0 + 6.0 * 1e4 * 11.34 / 4.0f64).powf(-2.0 / 3.0);
    assert!(((integral + tail) / (1.376 * 1.376) - 1.0).abs() < 2e-3, "int S_u = {integral} + {tail}");
}

/// The physical fan jet (the default): the starting-jet front at half the local centreline
/// speed, the centreline inside its core from the fan to the vehicle (the free-jet law's
/// `s_c = B D`), the turbulence growing with the distance from the fan, and the gust's end.
#[test]
fn the_physical_fan_jet_front_decay_turbulence_and_end() {
    use windmpc_sim::wind_field::fan::{FAN_DIAMETER, JET_DECAY_CONSTANT};
    for seed in 0..3 {
        let gust = FanGust::new(&FanGustConfig { seed, ..FanGustConfig::default() }).unwrap();
        let c = *gust.config();
        assert_eq!(c.core_length, JET_DECAY_CONSTANT * FAN_DIAMETER);
        assert!(c.core_length > c.fan_distance, "the hover point is inside the core");
        let first_motion = |x: f64| {
            (0..20_000).map(|i| i as f64 * 1e-3).find(|&t| gust.velocity([x, 0.0, 0.0], t) != [0.0; 3]).unwrap()
        };
        // Inside the core the centreline speed is the plateau: at half of it the front needs
        // s / (k U_p) from the fan.
        let k = c.front_speed_ratio;
        let arrival = |x: f64| (c.fan_distance - x) / (k * gust.plateau_speed());
        for boom in [0.5, 1.0] {
            let lead = first_motion(0.0) - first_motion(boom);
            let expected = arrival(0.0) - arrival(boom);
            assert!((lead - expected).abs() < 2.5e-3, "seed {seed} L {boom}: lead {lead} vs {expected}");
            assert!(lead > 1.5 * boom / gust.plateau_speed(), "the front is slower than the preview's D / U");
        }
        // No decay between the probe and the vehicle: the mean headwind on the axis at a 1 m
        // boom's probe is the vehicle's (over 4 s of the jet's turbulence, within 10 %).
        let t0 = gust.onset_at(0.0) + c.rise_time + 0.2;
        let axis = gust.axis_offset();
        let series = |x: f64| -> Vec<f64> {
            (0..400).map(|i| -gust.velocity([x, axis[0], axis[1]], t0 + 0.01 * i as f64)[0]).collect()
        };
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let sd = |v: &[f64]| {
            let m = mean(v);
            (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
        };
        let (probe, vehicle) = (series(1.0), series(0.0));
        let ratio = mean(&probe) / mean(&vehicle);
        assert!((ratio - 1.0).abs() < 0.1, "seed {seed}: probe / vehicle {ratio}");
        assert_eq!(gust.decay(1.0), 1.0);
        // The turbulence grows toward the vehicle: 14.6 % there, 10.7 % at the probe.
        assert!((gust.intensity(0.0) - (0.05 + 0.2 * 2.5 / c.core_length)).abs() < 1e-12);
        assert!(gust.intensity(1.0) < gust.intensity(0.0) && gust.intensity(2.5) == c.turbulence_intensity);
        let measured = sd(&vehicle) / mean(&vehicle);
        assert!((measured / gust.intensity(0.0) - 1.0).abs() < 0.5, "seed {seed}: intensity {measured}");
        // The gust ends: still air at the vehicle once the tail and the ramp have passed.
        let after = gust.end_at(0.0) + c.rise_time + 1e-3;
        assert_eq!(gust.velocity([0.0, axis[0], axis[1]], after), [0.0; 3]);
        assert!(gust.end_at(0.0) - gust.onset_at(0.0) < c.gust_duration, "the tail outruns the front");
    }
}

/// Beyond its core the jet falls as `1 / s`: a small fan (0.3 m, `s_c` = 1.74 m) gives the
/// probe of a 1 m boom (1.5 m out, still in the core) `s_h / s_c` = 2.5 / 1.74 times the
/// vehicle's speed, and its turbulence its far-field level at the vehicle.
#[test]
fn beyond_its_core_the_fan_jet_decays_as_one_over_distance() {
    let c = FanGustConfig { core_length: 5.8 * 0.3, ..FanGustConfig::default() };
    let gust = FanGust::new(&c).unwrap();
    assert!((gust.decay(1.0) - 2.5 / c.core_length).abs() < 1e-12);
    assert!((gust.decay(0.25) - 2.5 / 2.25).abs() < 1e-12);
    assert_eq!(gust.decay(0.0), 1.0);
    assert_eq!(gust.intensity(0.0), c.turbulence_far);
}

/// A long, cheap record for correlation statistics: one frozen plane, 0.05 s steps.
fn long_field(seed: u64, uw_correlation: bool) -> IecTurbulence {
    IecTurbulence::new(&IecConfig {
        mean_speed: 4.0,
        coherence: Coherence::Taylor,
        duration: 3600.0,
        x_min: 0.0,
        x_max: 0.1,
        dt: 0.05,
        seed,
        uw_correlation,
        ..IecConfig::default()
    })
    .unwrap()
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum::<f64>() / n;
    cov / (variance(a) * variance(b)).sqrt()
}

#[test]
fn uw_correlation_matches_the_surface_layer_target_and_leaves_u_and_v_alone() {
    use windmpc_sim::wind_field::UwCospectrum;
    let target = UwCospectrum::correlation(0.5);
    assert!((target + 0.32).abs() < 1e-12);
    let seeds = 0..6u64;
    let mut on = Vec::new();
    let mut off = Vec::new();
    for seed in seeds.clone() {
        let (a, b) = (long_field(seed, true), long_field(seed, false));
        let (ra, rb) = (record(&a, 0.0, 0.0), record(&b, 0.0, 0.0));
        assert_eq!(ra[0], rb[0], "u unchanged");
        assert_eq!(ra[1], rb[1], "v unchanged");
        let w_ratio = variance(&ra[2]) / variance(&rb[2]);
        assert!((w_ratio - 1.0).abs() < 0.1, "sigma_w^2 kept: ratio {w_ratio}");
        on.push(correlation(&ra[0], &ra[2]));
        off.push(correlation(&rb[0], &rb[2]));
    }
    // The record holds f_k = k / T, k = 1 .. n/2 - 1: the correlation it should have is the
    // cospectrum's sum over those bins against the spectra's (the Nyquist cut at 10 Hz takes
    // about 9 % of sigma_w^2 at 4 m/s, so it is more negative than the full-band -0.32).
    let f0 = long_field(0, true);
    let (spec, line) = (f0.spectra(), f0.line());
    let n = (line.period() / line.sample_interval()).round() as usize;
    let co = UwCospectrum { height: f0.config().height };
    let (mut suw, mut su, mut sw) = (0.0, 0.0, 0.0);
    for k in 1..n / 2 {
        let f = k as f64 / line.period();
        suw += co.cospectrum(spec, f);
        su += spec.psd(0, f);
        sw += spec.psd(2, f);
    }
    let expected = suw / (su * sw).sqrt();
    assert!((expected - target).abs() < 0.04, "band-limited {expected} against {target}");
    let target = expected;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let sd = |v: &[f64]| (v.iter().map(|x| (x - mean(v)).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
    eprintln!(
        "r_uw on {on:?} (mean {:.4}, sd {:.4}, expected {target:.4}); off {off:?} (sd {:.4})",
        mean(&on),
        sd(&on),
        sd(&off)
    );
    // Six hours of record: the seeds' spread (about 0.01 each) puts the mean within 0.02 of the
    // target by more than 4 standard errors; uncorrelated, it stays near zero.
    assert!((mean(&on) - target).abs() < 0.02, "mean r_uw {} against {target}", mean(&on));
    assert!(on.iter().all(|r| (r - target).abs() < 0.08), "{on:?}");
    assert!(mean(&off).abs() < 0.03 && off.iter().all(|r| r.abs() < 0.08), "{off:?}");
}

#[test]
fn local_advection_shortens_the_probe_to_vehicle_delay_in_a_gust() {
    // Frozen turbulence, so the only difference between probe and vehicle is the delay. Split
    // the probe's samples by the gust over their transit (the vehicle's u averaged over the
    // L / U that follows) and find, per group, the lag at which the vehicle best repeats the
    // probe: at the mean speed both peak at L / U; at the local speed a gust arrives sooner
    // (L / (U + u_bar)) and a lull later.
    let (u_mean, l) = (4.0, 1.0);
    let make = |local_advection| {
        IecTurbulence::new(&IecConfig {
            coherence: Coherence::Taylor,
            duration: 200.0,
            seed: 5,
            local_advection,
            ..IecConfig::default()
        })
        .unwrap()
    };
    let sigma_u = make(false).spectra().sigma[0];
    let lags: Vec<f64> = (0..=80).map(|i| 0.10 + 0.005 * i as f64).collect();
    let best_lags = |field: &IecTurbulence| -> [f64; 2] {
        let mut out = [0.0; 2];
        for (g, sign) in [1.0f64, -1.0].into_iter().enumerate() {
            let mut times = Vec::new();
            let mut t = 10.0;
            while t < 180.0 {
                let transit: f64 = (0..25).map(|j| fluctuation(field, 0.0, t + j as f64 * 0.01)[0]).sum::<f64>() / 25.0;
                if sign * transit > 0.7 * sigma_u {
                    times.push(t);
                }
                t += 0.01;
            }
            let probe: Vec<f64> = times.iter().map(|&t| fluctuation(field, l, t)[0]).collect();
            let score = |lag: f64| {
                let veh: Vec<f64> = times.iter().map(|&t| fluctuation(field, 0.0, t + lag)[0]).collect();
                -probe.iter().zip(&veh).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
            };
            out[g] = *lags.iter().max_by(|a, b| score(**a).total_cmp(&score(**b))).unwrap();
        }
        out
    };
    let mean = best_lags(&make(false));
    let local = best_lags(&make(true));
    eprintln!("best lag (gust, lull): mean advection {mean:?} s, local {local:?} s; L/U = {} s", l / u_mean);
    assert!(mean.iter().all(|&lag| (lag - l / u_mean).abs() < 0.006), "{mean:?}");
    // sigma_u = 1.4 m/s at class A, 4 m/s: a transit gust of more than 1 m/s brings the air
    // about 0.05 s sooner, a lull of as much about 0.08 s later.
    assert!(local[0] < l / u_mean - 0.025, "gust {local:?}");
    assert!(local[1] > l / u_mean + 0.025, "lull {local:?}");
    // At the vehicle the two fields are the same.
    let (a, b) = (make(false), make(true));
    assert_eq!(fluctuation(&a, 0.0, 12.3), fluctuation(&b, 0.0, 12.3));
}
