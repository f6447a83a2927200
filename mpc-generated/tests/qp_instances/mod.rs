//! Random dense QP instances shaped like the condensed MPC problem, built backwards from a
//! chosen solution (see `qp_kkt.rs`), shared by the KKT tests and the QP benchmarks
//! (`benches/qp.rs`).
#![allow(dead_code)]

use mpc_generated::qp::{DenseQp, QpOutcome};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// The iteration cap of every solve here.
pub const MAX_ITER: usize = 1000;

pub fn boxed_matrix<const R: usize, const C: usize>() -> Box<[[f64; C]; R]> {
    vec![[0.0; C]; R].into_boxed_slice().try_into().expect("R rows")
}

#[derive(Clone, Copy, Debug)]
pub enum Hessian {
    /// `M M^T / NV + 0.1 I`, `M` uniform in [-1, 1].
    Random,
    /// `U diag(logspace(0, -6)) U^T`, `U` orthogonal: condition number 1e6.
    IllConditioned,
}

#[derive(Clone, Copy, Debug)]
pub enum Rows {
    Dense,
    /// Row `j` depends on the first `ceil((j + 1) NV / NC)` variables only, like the condensed
    /// state constraint of stage `j` on the inputs of earlier stages.
    LowerBlockTriangular,
}

#[derive(Clone, Copy, Debug)]
pub struct Shape {
    pub hessian: Hessian,
    pub rows: Rows,
    /// Probability that a bound / a general row is active at the solution.
    pub box_active: f64,
    pub general_active: f64,
    /// Probability that an active constraint has a zero multiplier (weakly active: a degenerate
    /// QP, on which an interior point method only reaches about the square root of its
    /// tolerance in `z`, so clarabel is not compared there).
    pub weakly_active: f64,
}

pub struct Instance<const NV: usize, const NC: usize> {
    pub h: Box<[[f64; NV]; NV]>,
    pub c: Box<[[f64; NV]; NC]>,
    pub g: [f64; NV],
    pub lb: [f64; NV],
    pub ub: [f64; NV],
    pub lc: [f64; NC],
    pub uc: [f64; NC],
    pub solution: [f64; NV],
    /// Constraints active at `solution` by construction.
    pub active: usize,
}

pub fn uniform(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// An orthogonal matrix (rows), by modified Gram-Schmidt (twice) of a random matrix.
pub fn random_orthogonal<const N: usize>(rng: &mut StdRng) -> Box<[[f64; N]; N]> {
    let mut q = boxed_matrix::<N, N>();
    for row in q.iter_mut() {
        row.iter_mut().for_each(|v| *v = uniform(rng, -1.0, 1.0));
    }
    for i in 0..N {
        for _ in 0..2 {
            for k in 0..i {
                let projection: f64 = (0..N).map(|l| q[i][l] * q[k][l]).sum();
                for l in 0..N {
                    q[i][l] -= projection * q[k][l];
                }
            }
        }
        let norm = q[i].iter().map(|v| v * v).sum::<f64>().sqrt();
        q[i].iter_mut().for_each(|v| *v /= norm);
    }
    q
}

pub fn random_hessian<const NV: usize>(rng: &mut StdRng, kind: Hessian) -> Box<[[f64; NV]; NV]> {
    let mut h = boxed_matrix::<NV, NV>();
    match kind {
        Hessian::Random => {
            let mut m = boxed_matrix::<NV, NV>();
            for row in m.iter_mut() {
                row.iter_mut().for_each(|v| *v = uniform(rng, -1.0, 1.0));
            }
            for i in 0..NV {
                for j in 0..NV {
                    let mmt: f64 = (0..NV).map(|k| m[i][k] * m[j][k]).sum();
                    h[i][j] = mmt / NV as f64 + if i == j { 0.1 } else { 0.0 };
                }
            }
        }
        Hessian::IllConditioned => {
            let u = random_orthogonal::<NV>(rng);
            let denominator = (NV.max(2) - 1) as f64;
            let eigenvalues: Vec<f64> = (0..NV).map(|k| 10f64.powf(-6.0 * k as f64 / denominator)).collect();
            for i in 0..NV {
                for j in 0..NV {
                    h[i][j] = (0..NV).map(|k| u[k][i] * eigenvalues[k] * u[k][j]).sum();
                }
            }
        }
    }
    h
}

pub fn random_rows<const NV: usize, const NC: usize>(rng: &mut StdRng, kind: Rows) -> Box<[[f64; NV]; NC]> {
    let mut c = boxed_matrix::<NC, NV>();
    for (j, row) in c.iter_mut().enumerate() {
        let width = match kind {
            Rows::Dense => NV,
            Rows::LowerBlockTriangular => ((j + 1) * NV).div_ceil(NC).min(NV),
        };
        row[..width].iter_mut().for_each(|v| *v = uniform(rng, -1.0, 1.0));
    }
    c
}

/// SolverBounds around `value` for one row: `(lower, upper, multiplier)`. Active with the shape's
/// probability (at a random side, multiplier of the right sign or zero); an inactive or the
/// other side is strictly away from `value` or absent.
pub fn bounds_around(rng: &mut StdRng, value: f64, active_probability: f64, weakly_active: f64) -> (f64, f64, f64) {
    let mut away = |sign: f64| {
        if rng.random_bool(0.2) { sign * f64::INFINITY } else { value + sign * uniform(rng, 0.05, 2.0) }
    };
    let (lower, upper) = (away(-1.0), away(1.0));
    if !rng.random_bool(active_probability) {
        return (lower, upper, 0.0);
    }
    let multiplier = if rng.random_bool(weakly_active) { 0.0 } else { uniform(rng, 0.05, 2.0) };
    if rng.random_bool(0.5) { (lower, value, multiplier) } else { (value, upper, -multiplier) }
}

pub fn random_instance<const NV: usize, const NC: usize>(rng: &mut StdRng, shape: Shape) -> Instance<NV, NC> {
    let h = random_hessian::<NV>(rng, shape.hessian);
    let c = random_rows::<NV, NC>(rng, shape.rows);
    let mut solution = [0.0; NV];
    solution.iter_mut().for_each(|v| *v = uniform(rng, -1.0, 1.0));
    let (mut lb, mut ub, mut lambda_box) = ([0.0; NV], [0.0; NV], [0.0; NV]);
    let mut active = 0;
    for i in 0..NV {
        (lb[i], ub[i], lambda_box[i]) = bounds_around(rng, solution[i], shape.box_active, shape.weakly_active);
        active += usize::from(lb[i] == solution[i] || ub[i] == solution[i]);
    }
    let (mut lc, mut uc, mut lambda_general) = ([0.0; NC], [0.0; NC], [0.0; NC]);
    for j in 0..NC {
        let value = dot(&c[j], &solution);
        (lc[j], uc[j], lambda_general[j]) = bounds_around(rng, value, shape.general_active, shape.weakly_active);
        active += usize::from(lc[j] == value || uc[j] == value);
    }
    let mut g = [0.0; NV];
    for i in 0..NV {
        let general: f64 = (0..NC).map(|j| c[j][i] * lambda_general[j]).sum();
        g[i] = -dot(&h[i], &solution) - lambda_box[i] - general;
    }
    Instance { h, c, g, lb, ub, lc, uc, solution, active }
}

pub fn solve<const NV: usize, const NC: usize>(solver: &mut DenseQp<NV, NC>, instance: &Instance<NV, NC>) -> QpOutcome {
    solver.solve(&instance.g, &instance.lb, &instance.ub, &instance.lc, &instance.uc, MAX_ITER)
}

/// The instance with `g` and the finite bounds moved by up to `scale` (relative to `1 + |value|`).
pub fn perturbed_vectors<const NV: usize, const NC: usize>(
    rng: &mut StdRng,
    instance: &Instance<NV, NC>,
    scale: f64,
) -> Instance<NV, NC> {
    let mut nudge = |v: &mut f64| {
        if v.is_finite() {
            *v += scale * (1.0 + v.abs()) * uniform(rng, -1.0, 1.0);
        }
    };
    let (mut g, mut lb, mut ub, mut lc, mut uc) = (instance.g, instance.lb, instance.ub, instance.lc, instance.uc);
    g.iter_mut().chain(&mut lb).chain(&mut ub).chain(&mut lc).chain(&mut uc).for_each(&mut nudge);
    Instance {
        h: instance.h.clone(),
        c: instance.c.clone(),
        g,
        lb,
        ub,
        lc,
        uc,
        solution: instance.solution,
        active: instance.active,
    }
}

/// Also `H` and `C` moved, as between two RTI steps: `H <- (1 + s) H + scale w w^T` with
/// `|s| <= scale` and `w` uniform in [-1, 1] (positive definite stays so), `C` entrywise by up to
/// `scale`.
pub fn perturbed_matrices<const NV: usize, const NC: usize>(
    rng: &mut StdRng,
    instance: &Instance<NV, NC>,
    scale: f64,
) -> Instance<NV, NC> {
    let mut next = perturbed_vectors(rng, instance, scale);
    let factor = 1.0 + scale * uniform(rng, -1.0, 1.0);
    let w: Vec<f64> = (0..NV).map(|_| uniform(rng, -1.0, 1.0)).collect();
    for i in 0..NV {
        for j in 0..NV {
            next.h[i][j] = factor * next.h[i][j] + scale * w[i] * w[j];
        }
    }
    for row in next.c.iter_mut() {
        row.iter_mut().filter(|v| **v != 0.0).for_each(|v| *v += scale * uniform(rng, -1.0, 1.0));
    }
    next
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A random positive definite Hessian of the benchmark's kind, seeded.
pub fn seeded_hessian<const NV: usize>(seed: u64) -> Box<[[f64; NV]; NV]> {
    random_hessian::<NV>(&mut StdRng::seed_from_u64(seed), Hessian::Random)
}
