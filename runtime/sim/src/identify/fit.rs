//! The regression of [`super`]: rows from the flights, a non-negative least-squares solve, its
//! statistics.
use super::logs::{Flight, Sample};

/// How the fit treats the logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// kg, the vehicle's mass (the MPC mass: drone + boom + sensor).
    pub mass: f64,
    /// kg/m^3.
    pub air_density: f64,
    /// m/s^2.
    pub gravity: f64,
    /// s, the centred window of the acceleration's difference (and of every regressor's mean).
    pub window: f64,
    /// s, the longest thrust delay searched.
    pub max_delay: f64,
    /// Fit `d_x` and `d_y` apart (default: one in-plane coefficient, the rotors being alike).
    pub anisotropic: bool,
    /// s, the length of a segment.
    pub segment: f64,
    /// m/s, a segment whose pipeline wind varies more (standard deviation) is gusty.
    pub gust_threshold: f64,
}

impl FitOptions {
    /// The defaults for a model file's vehicle with a boom of `boom_length` m.
    pub fn for_model(model: &windmpc_model::Model, boom_length: f64) -> FitOptions {
        FitOptions {
            mass: model.params_for_boom(boom_length).mass,
            air_density: model.environment.air_density,
            gravity: model.environment.gravity,
            window: 0.2,
            max_delay: 0.2,
            anisotropic: false,
            segment: 4.0,
            gust_threshold: 0.3,
        }
    }
}

/// What the fit estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Parameter {
    /// N per unit of normalized thrust.
    ThrustGain,
    /// m^2.
    DragArea,
    /// kg/s, in-plane rotor drag (`d_x = d_y`).
    RotorDragXy,
    /// kg/s, the rotor drag along body x (with `--anisotropic`).
    RotorDragX,
    /// kg/s, the rotor drag along body y (with `--anisotropic`).
    RotorDragY,
    /// kg/s.
    RotorDragZ,
}

impl Parameter {
    /// The parameter's name in the output.
    pub fn name(self) -> &'static str {
        match self {
            Parameter::ThrustGain => "thrust gain k_T",
            Parameter::DragArea => "Cd*A",
            Parameter::RotorDragXy => "rotor drag d_x = d_y",
            Parameter::RotorDragX => "rotor drag d_x",
            Parameter::RotorDragY => "rotor drag d_y",
            Parameter::RotorDragZ => "rotor drag d_z",
        }
    }

    /// Its unit.
    pub fn unit(self) -> &'static str {
        match self {
            Parameter::ThrustGain => "N",
            Parameter::DragArea => "m^2",
            _ => "kg/s",
        }
    }
}

/// One fitted value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Which parameter.
    pub parameter: Parameter,
    /// Its fitted value.
    pub value: f64,
    /// One sigma (see the module doc of [`super`]); 0 for a value held at its bound.
    pub sigma: f64,
    /// Held at zero by the non-negativity of the drag terms.
    pub at_bound: bool,
}

/// One row of the regression: a sample's force along one NED axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Which flight, which sample time, which axis (0 N, 1 E, 2 D).
    pub flight: usize,
    /// s, the sample's time.
    pub t: f64,
    /// The axis (0, 1, 2: north, east, down).
    pub axis: usize,
    /// N, `m (a - g e3)` along the axis.
    pub measured: f64,
    /// N, the fitted model's force.
    pub predicted: f64,
    /// The segment is gusty.
    pub gusty: bool,
}

/// The fit over all the flights.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// Every fitted parameter with its uncertainty.
    pub estimates: Vec<Estimate>,
    /// s, the thrust delay of the smallest residual.
    pub delay: f64,
    /// N, rms of the residual over every row; over the steady and the gusty segments' rows.
    pub residual: f64,
    /// N rms, the residual in the steady segments.
    pub residual_steady: f64,
    /// N rms, the residual in the gusty segments.
    pub residual_gusty: f64,
    /// N, rms of the measured force about its mean per axis (what the residual compares with).
    pub spread: f64,
    /// Samples used (steady, gusty).
    pub samples: (usize, usize),
    /// The rows fitted.
    pub rows: Vec<Row>,
    /// The options it was fitted with.
    pub options: FitOptions,
}

impl Fit {
    /// The estimate of `p`, if it was fitted.
    pub fn get(&self, p: Parameter) -> Option<&Estimate> {
        self.estimates.iter().find(|e| e.parameter == p)
    }

    /// `[d_x, d_y, d_z]` (kg/s).
    pub fn rotor_drag(&self) -> [f64; 3] {
        let v = |p| self.get(p).map_or(0.0, |e| e.value);
        if self.options.anisotropic {
            [v(Parameter::RotorDragX), v(Parameter::RotorDragY), v(Parameter::RotorDragZ)]
        } else {
            let d = v(Parameter::RotorDragXy);
            [d, d, v(Parameter::RotorDragZ)]
        }
    }

    /// The normalized thrust of hover, `m g / k_T`.
    pub fn hover_throttle(&self) -> f64 {
        let k = self.get(Parameter::ThrustGain).map_or(f64::NAN, |e| e.value);
        self.options.mass * self.options.gravity / k
    }
}

fn rotation(e: [f64; 3]) -> [[f64; 3]; 3] {
    let (sf, cf) = e[0].sin_cos();
    let (st, ct) = e[1].sin_cos();
    let (sp, cp) = e[2].sin_cos();
    [
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ]
}

/// The regressors of one instant (3 axes x the parameters, thrust column apart): `(thrust
/// column, drag columns)`, the drag columns in [`drag_parameters`]' order.
fn columns(s: &Sample, v: [f64; 3], thrust: f64, o: &FitOptions) -> ([f64; 3], Vec<[f64; 3]>) {
    let r = rotation(s.euler);
    let psi = s.euler[2];
    let rel = [v[0] + s.wind * psi.cos(), v[1] + s.wind * psi.sin(), v[2]];
    let speed = (rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2] + 1e-6).sqrt();
    let body: [f64; 3] = std::array::from_fn(|c| r[0][c] * rel[0] + r[1][c] * rel[1] + r[2][c] * rel[2]);
    let axis = |c: usize| -> [f64; 3] { std::array::from_fn(|i| -r[i][c] * body[c]) };
    let thrust_col = std::array::from_fn(|i| -thrust * r[i][2]);
    let mut drag = vec![std::array::from_fn(|i| -0.5 * o.air_density * speed * rel[i])];
    if o.anisotropic {
        drag.push(axis(0));
        drag.push(axis(1));
    } else {
        let (a, b) = (axis(0), axis(1));
        drag.push(std::array::from_fn(|i| a[i] + b[i]));
    }
    drag.push(axis(2));
    (thrust_col, drag)
}

fn drag_parameters(o: &FitOptions) -> Vec<Parameter> {
    if o.anisotropic {
        vec![Parameter::DragArea, Parameter::RotorDragX, Parameter::RotorDragY, Parameter::RotorDragZ]
    } else {
        vec![Parameter::DragArea, Parameter::RotorDragXy, Parameter::RotorDragZ]
    }
}

/// The windowed data of one flight at one thrust delay: per usable sample `(t, gusty, y[3],
/// X[3][p])`.
struct Windowed {
    t: f64,
    gusty: bool,
    y: [f64; 3],
    x: [Vec<f64>; 3],
}

fn window_flight(f: &Flight, delay: f64, o: &FitOptions) -> Vec<Windowed> {
    let s = &f.samples;
    let n = s.len();
    if n < 3 {
        return Vec::new();
    }
    let dt = (s[n - 1].t - s[0].t) / (n - 1) as f64;
    let h = ((o.window / 2.0 / dt).round() as usize).max(1);
    // Velocity: the log's, else central differences of the position.
    let vel: Vec<[f64; 3]> = (0..n)
        .map(|k| {
            s[k].velocity.unwrap_or_else(|| {
                let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
                std::array::from_fn(|i| (s[b].position[i] - s[a].position[i]) / (s[b].t - s[a].t))
            })
        })
        .collect();
    let ts: Vec<f64> = s.iter().map(|x| x.t).collect();
    let th: Vec<f64> = s.iter().map(|x| x.thrust).collect();
    // Segments: gusty when the pipeline's wind varies beyond the threshold.
    let gusty: Vec<bool> = {
        let mut out = vec![false; n];
        let mut start = 0;
        while start < n {
            let end = (start..n).find(|&k| s[k].t >= s[start].t + o.segment).unwrap_or(n);
            let w: Vec<f64> = s[start..end].iter().map(|x| x.wind).collect();
            let mean = w.iter().sum::<f64>() / w.len() as f64;
            let sd = (w.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / w.len() as f64).sqrt();
            out[start..end].iter_mut().for_each(|g| *g = sd > o.gust_threshold);
            start = end;
        }
        out
    };
    let cols: Vec<([f64; 3], Vec<[f64; 3]>)> = (0..n)
        .map(|k| {
            let thrust = super::logs::interp(&ts, &th, s[k].t - delay);
            columns(&s[k], vel[k], thrust, o)
        })
        .collect();
    let np = 1 + cols[0].1.len();
    let mut out = Vec::new();
    for k in h..n.saturating_sub(h) {
        let (a, b) = (k - h, k + h);
        let span = s[b].t - s[a].t;
        // A hole in the log (a dropout, or two logs' seam) is not differenced across.
        if span > 2.5 * h as f64 * dt || span <= 0.0 || s[k].t - delay < s[0].t {
            continue;
        }
        let acc: [f64; 3] = std::array::from_fn(|i| (vel[b][i] - vel[a][i]) / span);
        let mut y = [0.0; 3];
        for i in 0..3 {
            y[i] = o.mass * (acc[i] - if i == 2 { o.gravity } else { 0.0 });
        }
        let m = (b - a + 1) as f64;
        let x: [Vec<f64>; 3] = std::array::from_fn(|i| {
            let mut row = vec![0.0; np];
            for j in a..=b {
                row[0] += cols[j].0[i];
                for (c, d) in cols[j].1.iter().enumerate() {
                    row[1 + c] += d[i];
                }
            }
            row.iter_mut().for_each(|v| *v /= m);
            row
        });
        out.push(Windowed { t: s[k].t, gusty: gusty[k], y, x });
    }
    out
}

/// Least squares on the columns `free` of `X`: `(theta over all columns, rss)`; `None` when the
/// normal equations are singular.
fn solve(rows: &[(f64, &[f64])], np: usize, free: &[usize]) -> Option<(Vec<f64>, f64, Vec<Vec<f64>>)> {
    let k = free.len();
    let mut a = vec![vec![0.0; k]; k];
    let mut b = vec![0.0; k];
    for &(y, x) in rows {
        for (i, &fi) in free.iter().enumerate() {
            b[i] += x[fi] * y;
            for (j, &fj) in free.iter().enumerate() {
                a[i][j] += x[fi] * x[fj];
            }
        }
    }
    let inv = invert(&a)?;
    let th: Vec<f64> = (0..k).map(|i| (0..k).map(|j| inv[i][j] * b[j]).sum()).collect();
    let mut theta = vec![0.0; np];
    for (i, &fi) in free.iter().enumerate() {
        theta[fi] = th[i];
    }
    let rss = rows.iter().map(|&(y, x)| (y - (0..np).map(|c| x[c] * theta[c]).sum::<f64>()).powi(2)).sum();
    Some((theta, rss, inv))
}

/// The inverse of a small symmetric positive definite matrix (Gauss-Jordan with scaling).
fn invert(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let scale: Vec<f64> = (0..n).map(|i| a[i][i].abs().sqrt().max(1e-300)).collect();
    let mut m: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut row: Vec<f64> = (0..n).map(|j| a[i][j] / (scale[i] * scale[j])).collect();
            row.extend((0..n).map(|j| f64::from(u8::from(i == j))));
            row
        })
        .collect();
    for c in 0..n {
        let p = (c..n).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
        if m[p][c].abs() < 1e-12 {
            return None;
        }
        m.swap(c, p);
        let d = m[c][c];
        m[c].iter_mut().for_each(|v| *v /= d);
        for r in 0..n {
            if r != c {
                let f = m[r][c];
                if f != 0.0 {
                    for j in 0..2 * n {
                        m[r][j] -= f * m[c][j];
                    }
                }
            }
        }
    }
    Some((0..n).map(|i| (0..n).map(|j| m[i][n + j] / (scale[i] * scale[j])).collect()).collect())
}

/// The best solve so far: `(rss, delay, theta, (X^T X)^-1 of the free columns, free columns)`.
type Best = (f64, f64, Vec<f64>, Vec<Vec<f64>>, Vec<usize>);

/// Fits the model to `flights` (see [`super`]). Errors when the flights give too few rows or
/// cannot determine the thrust gain.
pub fn fit(flights: &[Flight], o: &FitOptions) -> anyhow::Result<Fit> {
    let drag = drag_parameters(o);
    let np = 1 + drag.len();
    let mut best: Option<Best> = None;
    let steps = (o.max_delay / 0.005).round() as usize;
    for step in 0..=steps {
        let delay = step as f64 * 0.005;
        let data: Vec<Vec<Windowed>> = flights.iter().map(|f| window_flight(f, delay, o)).collect();
        let rows: Vec<(f64, &[f64])> =
            data.iter().flatten().flat_map(|w| (0..3).map(move |i| (w.y[i], &w.x[i][..]))).collect();
        anyhow::ensure!(rows.len() >= 3 * 20, "{} samples after windowing: at least 20 are needed", rows.len() / 3);
        // Every subset of the drag terms held at zero; the best with the others non-negative.
        for mask in 0..(1usize << drag.len()) {
            let free: Vec<usize> =
                std::iter::once(0).chain((0..drag.len()).filter(|c| mask & (1 << c) == 0).map(|c| c + 1)).collect();
            let Some((theta, rss, inv)) = solve(&rows, np, &free) else { continue };
            if theta[1..].iter().any(|&v| v < 0.0) {
                continue;
            }
            if best.as_ref().is_none_or(|b| rss < b.0) {
                best = Some((rss, delay, theta, inv, free));
            }
        }
    }
    let (rss, delay, theta, inv, free) =
        best.ok_or_else(|| anyhow::anyhow!("the logs cannot determine the thrust gain (no thrust variation)"))?;
    let data: Vec<Vec<Windowed>> = flights.iter().map(|f| window_flight(f, delay, o)).collect();
    let n_rows: usize = data.iter().map(|d| 3 * d.len()).sum();
    let h = {
        let f = &flights[0].samples;
        let dt = (f[f.len() - 1].t - f[0].t) / (f.len() - 1) as f64;
        ((o.window / 2.0 / dt).round()).max(1.0)
    };
    let sigma2 = rss / (n_rows.saturating_sub(free.len()).max(1)) as f64 * (2.0 * h + 1.0);
    let params: Vec<Parameter> = std::iter::once(Parameter::ThrustGain).chain(drag).collect();
    let estimates = params
        .iter()
        .enumerate()
        .map(|(c, &p)| match free.iter().position(|&f| f == c) {
            Some(i) => {
                Estimate { parameter: p, value: theta[c], sigma: (sigma2 * inv[i][i]).max(0.0).sqrt(), at_bound: false }
            }
            None => Estimate { parameter: p, value: 0.0, sigma: 0.0, at_bound: true },
        })
        .collect();
    let mut rows = Vec::with_capacity(n_rows);
    let (mut steady, mut gusty) = (0, 0);
    for (fi, d) in data.iter().enumerate() {
        for w in d {
            if w.gusty {
                gusty += 1;
            } else {
                steady += 1;
            }
            for i in 0..3 {
                let predicted = (0..np).map(|c| w.x[i][c] * theta[c]).sum();
                rows.push(Row { flight: fi, t: w.t, axis: i, measured: w.y[i], predicted, gusty: w.gusty });
            }
        }
    }
    let rms = |f: &dyn Fn(&Row) -> bool| {
        let sel: Vec<&Row> = rows.iter().filter(|r| f(r)).collect();
        if sel.is_empty() {
            return f64::NAN;
        }
        (sel.iter().map(|r| (r.measured - r.predicted).powi(2)).sum::<f64>() / sel.len() as f64).sqrt()
    };
    let spread = {
        let mut sum = 0.0;
        for axis in 0..3 {
            let v: Vec<f64> = rows.iter().filter(|r| r.axis == axis).map(|r| r.measured).collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            sum += v.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
        }
        (sum / rows.len() as f64).sqrt()
    };
    Ok(Fit {
        estimates,
        delay,
        residual: rms(&|_| true),
        residual_steady: rms(&|r| !r.gusty),
        residual_gusty: rms(&|r| r.gusty),
        spread,
        samples: (steady, gusty),
        rows,
        options: *o,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::logs::LogKind;

    /// A synthetic flight of the fit's own model: its coefficients come back.
    #[test]
    fn the_fit_recovers_its_own_model() {
        let o = FitOptions {
            mass: 2.1,
            air_density: 1.225,
            gravity: 9.81,
            window: 0.1,
            max_delay: 0.0,
            anisotropic: false,
            segment: 4.0,
            gust_threshold: 0.3,
        };
        let (k_t, cda, dxy, dz) = (35.0, 0.05, 0.25, 1.4);
        // Integrate the model forward with an excitation in thrust, attitude and wind.
        let dt = 1.0 / 100.0;
        let mut v = [0.0; 3];
        let mut p = [0.0; 3];
        let mut samples = Vec::new();
        for k in 0..3000 {
            let t = k as f64 * dt;
            let euler = [0.1 * (1.3 * t).sin(), 0.15 * (0.7 * t).cos() - 0.05, 0.3 * (0.2 * t).sin()];
            let wind = 3.0 + 2.0 * (0.5 * t).sin() + (1.7 * t).sin();
            let s0 = 2.1 * 9.81 / k_t / (euler[0].cos() * euler[1].cos());
            let thrust = s0 * (1.0 + 0.05 * (2.1 * t).sin());
            let smp = Sample { t, position: p, velocity: Some(v), euler, thrust, wind };
            samples.push(smp);
            let (tc, dc) = columns(&smp, v, thrust, &o);
            for i in 0..3 {
                let f = k_t * tc[i] + cda * dc[0][i] + dxy * dc[1][i] + dz * dc[2][i];
                let a = f / o.mass + if i == 2 { o.gravity } else { 0.0 };
                p[i] += v[i] * dt;
                v[i] += a * dt;
            }
        }
        let flight = Flight { path: "synthetic".into(), kind: LogKind::SimTrace, samples, notes: vec![] };
        let fit = fit(std::slice::from_ref(&flight), &o).unwrap();
        let got = |p| fit.get(p).unwrap().value;
        assert!((got(Parameter::ThrustGain) / k_t - 1.0).abs() < 2e-3, "{:?}", fit.estimates);
        assert!((got(Parameter::DragArea) / cda - 1.0).abs() < 0.05, "{:?}", fit.estimates);
        assert!((got(Parameter::RotorDragXy) / dxy - 1.0).abs() < 0.05, "{:?}", fit.estimates);
        assert!((got(Parameter::RotorDragZ) / dz - 1.0).abs() < 0.05, "{:?}", fit.estimates);
        assert!(fit.residual < 0.02 * fit.spread.max(1e-9) + 1e-3, "{} vs {}", fit.residual, fit.spread);
    }
}
