//! The paper's prediction model on the expression graph: the quadrotor with drag, eqs. (1)-(3),
//! and its RK4 discretization, eq. (4).
//!
//! ```text
//! p'   = v
//! v'   = g e3 - (T/m) R(eta) e3 + (F_A + F_R) / m + d
//! eta' = W(eta)^-1 omega
//! F_A  = -1/2 rho CdA sqrt(|v - v^w|^2 + 1e-6) (v - v^w),   v^w = -w Rz(psi) e1
//! F_R  = -R(eta) diag(d_x, d_y, d_z) R(eta)^T (v - v^w)
//! ```
//! NED inertial frame, FRD body frame, ZYX Euler angles `R = Rz(psi) Ry(theta) Rx(phi)`. The wind
//! `w` is the scalar along-boom preview of one stage (the headwind, positive when air flows into
//! the probe, so it pushes the vehicle away from the probe), held over the interval; each RK4 stage
//! rotates it with its own `psi`. Mass, Cd*A, rho, the rotor drag `d_x, d_y, d_z` and `d` are
//! run-time parameters (symbols); g, Ts and the number of RK4 substeps are baked. `F_R` is the
//! rotor drag of the rotor-drag literature (the H-force and the induced-inflow damping, linear in
//! the air-relative velocity in body axes; `Params::rotor_drag`, kg/s); the paper's eq. (2) is
//! its zero case. `d` (NED, m/s^2) is the offset-free MPC's estimate of the acceleration the
//! model lacks, held over the horizon; the paper's MPC has `d = 0`.

use crate::expr::{Graph, Id};
use crate::model::{Model, NU, NX};

/// Smoothing of the drag norm, `sqrt(|v_rel|^2 + DRAG_NORM_EPS)` (m^2/s^2).
pub const DRAG_NORM_EPS: f64 = 1e-6;

/// The generated code's names of `Params::disturbance[0..3]`.
pub const DISTURBANCE_NAMES: [&str; 3] = ["disturbance_n", "disturbance_e", "disturbance_d"];

/// The generated code's names of `Params::rotor_drag[0..3]` (body x, y, z).
pub const ROTOR_DRAG_NAMES: [&str; 3] = ["rotor_drag_x", "rotor_drag_y", "rotor_drag_z"];

/// The symbols of one stage: state, input, wind and physical parameters.
#[derive(Debug, Clone, Copy)]
pub struct StageSymbols {
    /// The state's symbols.
    pub x: [Id; NX],
    /// The input's symbols.
    pub u: [Id; NU],
    /// The stage's headwind along the boom.
    pub wind: Id,
    /// The MPC's mass (a run-time parameter).
    pub mass: Id,
    /// Cd*A (a run-time parameter).
    pub drag_area: Id,
    /// rho (a run-time parameter).
    pub air_density: Id,
    /// `d` in NED (`Params::disturbance`).
    pub disturbance: [Id; 3],
    /// `d_x, d_y, d_z` (`Params::rotor_drag`).
    pub rotor_drag: [Id; 3],
}

/// The discrete model of one shooting interval on a graph.
#[derive(Debug, Clone)]
pub struct DiscreteModel {
    /// The expression graph.
    pub graph: Graph,
    /// The stage's symbols in it.
    pub sym: StageSymbols,
    /// `x_{j+1} = F(x_j, u_j, w_j)`.
    pub next: [Id; NX],
}

impl StageSymbols {
    /// Declares the stage's variables; their names are the generated code's identifiers.
    pub fn declare(g: &mut Graph) -> StageSymbols {
        let x = crate::model::STATE_NAMES.map(|n| g.var(&format!("x_{n}")));
        let u = crate::model::INPUT_NAMES.map(|n| g.var(&format!("u_{n}")));
        StageSymbols {
            x,
            u,
            wind: g.var("wind"),
            mass: g.var("mass"),
            drag_area: g.var("drag_area"),
            air_density: g.var("air_density"),
            disturbance: DISTURBANCE_NAMES.map(|n| g.var(n)),
            rotor_drag: ROTOR_DRAG_NAMES.map(|n| g.var(n)),
        }
    }
}

/// The continuous-time right-hand side `x' = f(x, u, w)` at the state `x`.
pub fn ode(g: &mut Graph, s: &StageSymbols, x: &[Id; NX], gravity: f64) -> [Id; NX] {
    let [_, _, _, vx, vy, vz, phi, theta, psi] = *x;
    let [thrust, wx, wy, wz] = s.u;
    let (sphi, cphi) = (g.sin(phi), g.cos(phi));
    let (sth, cth) = (g.sin(theta), g.cos(theta));
    let (spsi, cpsi) = (g.sin(psi), g.cos(psi));
    let tth = g.tan(theta);

    // R(eta) e3, the body z axis in NED.
    let cphi_sth = g.mul(cphi, sth);
    let a = g.mul(cphi_sth, cpsi);
    let b = g.mul(sphi, spsi);
    let r13 = g.add(a, b);
    let a = g.mul(cphi_sth, spsi);
    let b = g.mul(sphi, cpsi);
    let r23 = g.sub(a, b);
    let r33 = g.mul(cphi, cth);

    // Air-relative velocity `v - v^w` with `v^w = -w Rz(psi) e1` (w is the headwind into the
    // probe, which faces along +x body), and the smooth-norm drag.
    let wxi = g.mul(s.wind, cpsi);
    let wyi = g.mul(s.wind, spsi);
    let rel = [g.add(vx, wxi), g.add(vy, wyi), vz];
    let sq: Vec<Id> = rel.iter().map(|&r| g.powi(r, 2)).collect();
    let eps = g.constant(DRAG_NORM_EPS);
    let norm2 = g.sum(&[sq[0], sq[1], sq[2], eps]);
    let norm = g.sqrt(norm2);
    let half = g.constant(0.5);
    let rho_cda = g.mul(s.air_density, s.drag_area);
    let k = g.mul(half, rho_cda);
    let k_over_m = g.div(k, s.mass);
    let drag_gain = g.mul(k_over_m, norm);
    let t_over_m = g.div(thrust, s.mass);

    // The rest of R(eta): its first two columns.
    let r11 = g.mul(cpsi, cth);
    let r21 = g.mul(spsi, cth);
    let r31 = g.neg(sth);
    let sphi_sth = g.mul(sphi, sth);
    let a = g.mul(sphi_sth, cpsi);
    let b = g.mul(cphi, spsi);
    let r12 = g.sub(a, b);
    let a = g.mul(sphi_sth, spsi);
    let b = g.mul(cphi, cpsi);
    let r22 = g.add(a, b);
    let r32 = g.mul(sphi, cth);
    let rot = [[r11, r12, r13], [r21, r22, r23], [r31, r32, r33]];

    // Rotor drag: the body-axis air velocity R^T (v - v^w), scaled by d_i / m, back to NED.
    let body: [Id; 3] = std::array::from_fn(|c| {
        let terms: Vec<Id> = (0..3).map(|r| g.mul(rot[r][c], rel[r])).collect();
        let v = g.sum(&terms);
        let d_over_m = g.div(s.rotor_drag[c], s.mass);
        g.mul(d_over_m, v)
    });

    let mut accel = [Id(0); 3];
    for (i, r) in [r13, r23, r33].into_iter().enumerate() {
        let thrust_term = g.mul(t_over_m, r);
        let drag_term = g.mul(drag_gain, rel[i]);
        let terms: Vec<Id> = (0..3).map(|c| g.mul(rot[i][c], body[c])).collect();
        let rotor_term = g.sum(&terms);
        let a = g.sum(&[thrust_term, drag_term, rotor_term]);
        accel[i] = g.neg(a);
    }
    let grav = g.constant(gravity);
    accel[2] = g.add(grav, accel[2]);
    for (a, &d) in accel.iter_mut().zip(&s.disturbance) {
        *a = g.add(*a, d);
    }

    // W(eta)^-1 omega for ZYX Euler angles.
    let sphi_tth = g.mul(sphi, tth);
    let cphi_tth = g.mul(cphi, tth);
    let t1 = g.mul(sphi_tth, wy);
    let t2 = g.mul(cphi_tth, wz);
    let phi_dot = g.sum(&[wx, t1, t2]);
    let t1 = g.mul(cphi, wy);
    let t2 = g.mul(sphi, wz);
    let theta_dot = g.sub(t1, t2);
    let t1 = g.mul(sphi, wy);
    let t2 = g.mul(cphi, wz);
    let num = g.add(t1, t2);
    let psi_dot = g.div(num, cth);

    [vx, vy, vz, accel[0], accel[1], accel[2], phi_dot, theta_dot, psi_dot]
}

/// One interval of `substeps` classical RK4 steps of length `ts / substeps` (eq. 4).
pub fn rk4(g: &mut Graph, s: &StageSymbols, ts: f64, substeps: usize, gravity: f64) -> [Id; NX] {
    let h = ts / substeps as f64;
    let (ch, ch2, ch6) = (g.constant(h), g.constant(h / 2.0), g.constant(h / 6.0));
    let two = g.constant(2.0);
    let mut x = s.x;
    for _ in 0..substeps {
        let k1 = ode(g, s, &x, gravity);
        let x2 = axpy(g, &x, ch2, &k1);
        let k2 = ode(g, s, &x2, gravity);
        let x3 = axpy(g, &x, ch2, &k2);
        let k3 = ode(g, s, &x3, gravity);
        let x4 = axpy(g, &x, ch, &k3);
        let k4 = ode(g, s, &x4, gravity);
        for i in 0..NX {
            let k23 = g.add(k2[i], k3[i]);
            let k23 = g.mul(two, k23);
            let sum = g.sum(&[k1[i], k23, k4[i]]);
            let step = g.mul(ch6, sum);
            x[i] = g.add(x[i], step);
        }
    }
    x
}

fn axpy(g: &mut Graph, x: &[Id; NX], a: Id, k: &[Id; NX]) -> [Id; NX] {
    std::array::from_fn(|i| {
        let ak = g.mul(a, k[i]);
        g.add(x[i], ak)
    })
}

impl DiscreteModel {
    /// Builds the model of `model`'s horizon (Ts, substeps, g) on a fresh graph.
    pub fn build(model: &Model) -> DiscreteModel {
        let mut graph = Graph::new();
        let sym = StageSymbols::declare(&mut graph);
        let next =
            rk4(&mut graph, &sym, model.horizon.sample_time, model.horizon.rk4_substeps, model.environment.gravity);
        DiscreteModel { graph, sym, next }
    }

    /// Variable values in declaration order, for the interpreter.
    pub fn var_values(x: &[f64; NX], u: &[f64; NU], wind: f64, p: &windmpc_model::Params) -> Vec<f64> {
        let mut v = Vec::with_capacity(NX + NU + 10);
        v.extend_from_slice(x);
        v.extend_from_slice(u);
        v.push(wind);
        v.extend_from_slice(&[p.mass, p.drag_area, p.air_density]);
        v.extend_from_slice(&p.disturbance);
        v.extend_from_slice(&p.rotor_drag);
        v
    }
}
