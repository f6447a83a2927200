//! The best generic QP route: SQP-RTI on the sparse (multiple-shooting, uncondensed) QP, solved
//! by clarabel at its default tolerances, with the solver set up once and its data updated
//! between steps (`DefaultSolver::update_q`, `update_A`, `update_b`) instead of rebuilt.
//!
//! The QP is [`super::sparse_qp`]'s (variables `dx_0..N`, `du_0..N-1`; the linearized dynamics
//! as equality rows; the bounds as inequality rows), with one change that updating requires: the
//! sparsity of `A` is fixed once, so every entry of the blocks `A_j`, `B_j` is kept even when it
//! is zero at the current point (clarabel's `update_A` overwrites values, never the pattern).
//! `P` is constant (the weights) and set once. Presolve is off (clarabel refuses data updates
//! after presolving); every other setting is clarabel's default.
//!
//! The model is evaluated by the interpreted tapes ([`super::interpreted::Vm`]), so nothing here
//! is generated code. The guess is shifted and the step taken as in the other RTI solvers.

use super::error::ReferenceError;
use super::interpreted::Vm;
use super::sparse_qp::Layout;
use super::{OcpSpec, PhaseTimes};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use mpc_generated::{NU, NX, Params};
use std::time::Instant;

/// What one [`SparseClarabelRti::rti_step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparseStep {
    /// The first input.
    pub u0: [f64; NU],
    /// Interior-point iterations.
    pub iterations: u32,
    /// The step's phases.
    pub phases: PhaseTimes,
}

/// One bound row: `sign * z[col] <= rhs` (or `= rhs` for an equality).
#[derive(Debug, Clone, Copy)]
struct BoundRow {
    col: usize,
    sign: f64,
    /// Stage and component of the bound, to take the guess off it.
    stage: usize,
    component: usize,
    on_state: bool,
    bound: f64,
}

/// The sparse-QP RTI solver with clarabel kept between steps.
pub struct SparseClarabelRti {
    spec: OcpSpec,
    params: Params,
    layout: Layout,
    dynamics: Vm,
    dynamics_jac: Vm,
    xbar: Vec<[f64; NX]>,
    ubar: Vec<[f64; NU]>,
    a: Vec<[[f64; NX]; NX]>,
    b: Vec<[[f64; NU]; NX]>,
    defect: Vec<[f64; NX]>,
    /// Equality bound rows, then inequality bound rows.
    equalities: Vec<BoundRow>,
    inequalities: Vec<BoundRow>,
    /// `A`'s values in the walk's order, and the walk position of each stored nonzero.
    entries: Vec<f64>,
    nz_source: Vec<usize>,
    nz: Vec<f64>,
    p: CscMatrix<f64>,
    q: Vec<f64>,
    rhs: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: Option<DefaultSolver<f64>>,
    cold: bool,
}

impl SparseClarabelRti {
    /// The solver for `spec`, clarabel set up once.
    ///
    /// # Errors
    ///
    /// [`ReferenceError`] when `spec` is not valid or clarabel refuses the problem.
    pub fn new(spec: &OcpSpec) -> Result<SparseClarabelRti, ReferenceError> {
        spec.validate()?;
        let n = spec.n;
        let layout = Layout { n };
        let (u_lower, u_upper) = (spec.u_lower(), spec.u_upper());
        let (mut equalities, mut inequalities) = (Vec::new(), Vec::new());
        let mut add = |col, stage, component, on_state, lower: f64, upper: f64| {
            let row = |sign, bound| BoundRow { col, sign, stage, component, on_state, bound };
            if lower == upper {
                equalities.push(row(1.0, upper));
                return;
            }
            if upper.is_finite() {
                inequalities.push(row(1.0, upper));
            }
            if lower.is_finite() {
                inequalities.push(row(-1.0, lower));
            }
        };
        for j in 0..n {
            for k in 0..NU {
                add(layout.u(j, k), j, k, false, u_lower[k], u_upper[k]);
            }
        }
        for j in 1..=n {
            for s in spec.bounded_states() {
                add(layout.x(j, s), j, s, true, spec.x_lower[s], spec.x_upper[s]);
            }
        }
        let mut weight = vec![0.0; layout.len()];
        for j in 0..=n {
            let w = if j == n { &spec.p } else { &spec.q };
            for s in 0..NX {
                weight[layout.x(j, s)] = 2.0 * w[s];
            }
        }
        for j in 0..n {
            for k in 0..NU {
                weight[layout.u(j, k)] = 2.0 * spec.r[k];
            }
        }
        let dim = layout.len();
        let p = CscMatrix::new(dim, dim, (0..=dim).collect(), (0..dim).collect(), weight);
        let n_eq = NX * (n + 1) + equalities.len();
        let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
        if !inequalities.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(inequalities.len()));
        }
        let mut solver = SparseClarabelRti {
            spec: spec.clone(),
            params: spec.params,
            layout,
            dynamics: Vm::new(&mpc_generated::tape::DYNAMICS),
            dynamics_jac: Vm::new(&mpc_generated::tape::DYNAMICS_JAC),
            xbar: vec![[0.0; NX]; n + 1],
            ubar: vec![spec.u_hover(); n],
            a: vec![[[0.0; NX]; NX]; n],
            b: vec![[[0.0; NU]; NX]; n],
            defect: vec![[0.0; NX]; n],
            equalities,
            inequalities,
            entries: Vec::new(),
            nz_source: Vec::new(),
            nz: Vec::new(),
            p,
            q: vec![0.0; dim],
            rhs: Vec::new(),
            cones,
            solver: None,
            cold: true,
        };
        // The pattern: the walk's positions as values, so the sorted matrix tells where each went.
        let (mut rows, mut cols) = (Vec::new(), Vec::new());
        solver.walk(|r, c, _| {
            rows.push(r);
            cols.push(c);
        });
        let marks: Vec<f64> = (0..rows.len()).map(|k| k as f64).collect();
        let sorted = CscMatrix::new_from_triplets(n_eq + solver.inequalities.len(), dim, rows, cols, marks);
        solver.nz_source = sorted.nzval.iter().map(|&v| v as usize).collect();
        solver.entries = vec![0.0; solver.nz_source.len()];
        solver.nz = vec![0.0; solver.nz_source.len()];
        solver.rhs = vec![0.0; n_eq + solver.inequalities.len()];
        Ok(solver)
    }

    /// Forgets the guess and the solver: the next step cold-starts.
    pub fn reset(&mut self) {
        self.cold = true;
    }

    /// Calls `entry(row, column, value)` for every stored entry of `A` (the current
    /// linearization; identity and bound entries are constants), in one fixed order.
    fn walk(&self, mut entry: impl FnMut(usize, usize, f64)) {
        let (n, layout) = (self.spec.n, self.layout);
        for s in 0..NX {
            entry(s, layout.x(0, s), 1.0);
        }
        for j in 0..n {
            for r in 0..NX {
                let row = NX * (j + 1) + r;
                entry(row, layout.x(j + 1, r), 1.0);
                for c in 0..NX {
                    entry(row, layout.x(j, c), -self.a[j][r][c]);
                }
                for c in 0..NU {
                    entry(row, layout.u(j, c), -self.b[j][r][c]);
                }
            }
        }
        let first = NX * (n + 1);
        for (k, bound) in self.equalities.iter().chain(&self.inequalities).enumerate() {
            entry(first + k, bound.col, bound.sign);
        }
    }

    /// One real-time iteration.
    pub fn rti_step(&mut self, x0: &[f64; NX], wind: &[f64], xref: &[f64; NX]) -> Result<SparseStep, ReferenceError> {
        let n = self.spec.n;
        if wind.len() != n + 1 {
            return Err(ReferenceError::WrongLength { input: "wind", expected: n + 1, got: wind.len() });
        }
        for (input, v) in [("x0", &x0[..]), ("wind", wind), ("xref", &xref[..])] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(ReferenceError::NonFinite { input, index, value: v[index] });
            }
        }
        let t0 = Instant::now();
        if self.cold {
            self.xbar.fill(*x0);
            self.ubar.fill(self.spec.u_hover());
            self.cold = false;
        } else {
            self.ubar.copy_within(1.., 0);
            self.xbar.copy_within(1.., 0);
            self.dynamics.run(&self.xbar[n - 1], &self.ubar[n - 1], wind[n - 1], &self.params);
            self.xbar[n] = std::array::from_fn(|i| self.dynamics.output(i));
        }
        for j in 0..n {
            self.dynamics_jac.run(&self.xbar[j], &self.ubar[j], wind[j], &self.params);
            let vm = &self.dynamics_jac;
            for i in 0..NX {
                self.defect[j][i] = vm.output(i) - self.xbar[j + 1][i];
                for c in 0..NX {
                    self.a[j][i][c] = vm.output(NX + i * NX + c);
                }
                for c in 0..NU {
                    self.b[j][i][c] = vm.output(NX + NX * NX + i * NU + c);
                }
            }
        }
        let t1 = Instant::now();
        self.assemble(x0, xref);
        if let Err(e) = self.load() {
            self.reset();
            return Err(e);
        }
        let t2 = Instant::now();
        let result = self.solve_and_step();
        let t3 = Instant::now();
        let iterations = match result {
            Ok(iterations) => iterations,
            Err(e) => {
                self.reset();
                return Err(e);
            }
        };
        let phases = PhaseTimes {
            linearize_us: (t1 - t0).as_secs_f64() * 1e6,
            condense_us: (t2 - t1).as_secs_f64() * 1e6,
            qp_us: (t3 - t2).as_secs_f64() * 1e6,
        };
        Ok(SparseStep { u0: self.ubar[0], iterations, phases })
    }

    /// `q`, `A`'s values and `b` at the current guess.
    fn assemble(&mut self, x0: &[f64; NX], xref: &[f64; NX]) {
        let (n, layout, spec) = (self.spec.n, self.layout, &self.spec);
        for (j, x) in self.xbar.iter().enumerate() {
            let w = if j == n { &spec.p } else { &spec.q };
            for s in 0..NX {
                self.q[layout.x(j, s)] = 2.0 * w[s] * (x[s] - xref[s]);
            }
        }
        let hover = spec.u_hover();
        for (j, u) in self.ubar.iter().enumerate() {
            for k in 0..NU {
                self.q[layout.u(j, k)] = 2.0 * spec.r[k] * (u[k] - hover[k]);
            }
        }
        let mut entries = std::mem::take(&mut self.entries);
        let mut k = 0;
        self.walk(|_, _, v| {
            entries[k] = v;
            k += 1;
        });
        for (dst, &src) in self.nz.iter_mut().zip(&self.nz_source) {
            *dst = entries[src];
        }
        self.entries = entries;
        for s in 0..NX {
            self.rhs[s] = x0[s] - self.xbar[0][s];
        }
        for j in 0..n {
            for r in 0..NX {
                self.rhs[NX * (j + 1) + r] = self.defect[j][r];
            }
        }
        let first = NX * (n + 1);
        for (k, bound) in self.equalities.iter().chain(&self.inequalities).enumerate() {
            let guess = if bound.on_state {
                self.xbar[bound.stage][bound.component]
            } else {
                self.ubar[bound.stage][bound.component]
            };
            self.rhs[first + k] = bound.sign * (bound.bound - guess);
        }
    }

    /// Hands the data to clarabel: set up on the first step, updated after.
    fn load(&mut self) -> Result<(), ReferenceError> {
        match &mut self.solver {
            Some(solver) => {
                let update = |e: clarabel::solver::DataUpdateError| ReferenceError::QpSetup(e.to_string());
                solver.update_q(&self.q).map_err(update)?;
                solver.update_A(&self.nz).map_err(update)?;
                solver.update_b(&self.rhs).map_err(update)
            }
            None => {
                let (rows, dim) = (self.rhs.len(), self.layout.len());
                let a = self.pattern(rows, dim);
                let settings = DefaultSettings { verbose: false, presolve_enable: false, ..DefaultSettings::default() };
                let solver = DefaultSolver::new(&self.p, &self.q, &a, &self.rhs, &self.cones, settings)
                    .map_err(|e| ReferenceError::QpSetup(e.to_string()))?;
                self.solver = Some(solver);
                Ok(())
            }
        }
    }

    /// `A` with the current values in the fixed pattern.
    fn pattern(&self, rows: usize, cols: usize) -> CscMatrix<f64> {
        let (mut r, mut c) = (Vec::new(), Vec::new());
        self.walk(|row, col, _| {
            r.push(row);
            c.push(col);
        });
        let mut m = CscMatrix::new_from_triplets(rows, cols, r, c, vec![0.0; self.nz.len()]);
        m.nzval.copy_from_slice(&self.nz);
        m
    }

    /// Solves and takes the full step; returns clarabel's iterations.
    fn solve_and_step(&mut self) -> Result<u32, ReferenceError> {
        let Some(solver) = &mut self.solver else {
            return Err(ReferenceError::QpSetup("no solver".into()));
        };
        solver.solve();
        let s = &solver.solution;
        if !matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return Err(ReferenceError::QpFailed { status: s.status.to_string(), iterations: s.iterations });
        }
        let layout = self.layout;
        for (j, x) in self.xbar.iter_mut().enumerate() {
            for (i, xi) in x.iter_mut().enumerate() {
                *xi += s.x[layout.x(j, i)];
            }
        }
        for (j, u) in self.ubar.iter_mut().enumerate() {
            for (k, uk) in u.iter_mut().enumerate() {
                *uk += s.x[layout.u(j, k)];
            }
        }
        Ok(s.iterations)
    }
}
