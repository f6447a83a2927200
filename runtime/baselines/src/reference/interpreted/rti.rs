//! [`InterpretedRti`]: the generated solver's SQP-RTI algorithm over runtime-sized matrices, with
//! the model evaluated by the tape machine ([`super::Vm`]).

use super::vm::Vm;
use crate::reference::{OcpSpec, PhaseTimes, ReferenceError};
use mpc_generated::qp::{DenseQp, QpStatus};
use mpc_generated::{NC, NU, NV, NX, Params};
use std::time::Instant;

/// What one [`InterpretedRti::rti_step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterpretedStep {
    /// The first input.
    pub u0: [f64; NU],
    /// The QP ended at its iteration cap (its best point was applied).
    pub max_iterations: bool,
    /// Working-set changes of the QP.
    pub qp_iterations: usize,
    /// Constraints in the QP's final working set.
    pub active_constraints: usize,
    /// Wall-clock time of each phase.
    pub phases: PhaseTimes,
}

/// Why a step failed; the solver cold-starts on the next call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepError {
    /// NaN or infinity in `x0`, the wind, the reference, or the linearization.
    NonFinite,
    /// A Riccati pivot was not positive definite.
    NotConvex,
    /// The QP ended with this status.
    Qp(QpStatus),
}

/// Row-major `rows x cols` block at `offset` of a flat buffer.
fn at(offset: usize, cols: usize, r: usize, c: usize) -> usize {
    offset + r * cols + c
}

/// The interpreted SQP-RTI solver. [`InterpretedRti::new`] allocates every buffer; a step
/// allocates nothing.
pub struct InterpretedRti {
    n: usize,
    nb: usize,
    /// Indices of the bounded states.
    bounded: Vec<usize>,
    q: Vec<f64>,
    r: Vec<f64>,
    p_terminal: Vec<f64>,
    params: Params,
    u_lower: Vec<f64>,
    u_upper: Vec<f64>,
    x_lower: Vec<f64>,
    x_upper: Vec<f64>,
    max_qp_iterations: usize,
    dynamics: Vm,
    dynamics_jac: Vm,
    /// `xbar` (n+1) x nx, `ubar` n x nu, `wind` n+1.
    xbar: Vec<f64>,
    ubar: Vec<f64>,
    wind: Vec<f64>,
    /// `a` n blocks nx x nx, `b` n blocks nx x nu, `defect` n x nx.
    a: Vec<f64>,
    b: Vec<f64>,
    defect: Vec<f64>,
    /// `sens[s][i] = d x_{s+1} / d u_i`, n x n blocks nx x nu.
    sens: Vec<f64>,
    dx: Vec<f64>,
    grad: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    lc: Vec<f64>,
    uc: Vec<f64>,
    /// Riccati scratch: `p` nx x nx, `bt_p` nu x nx, `kt` nu x nx, `st`, `pb` nx x nu, `at_p`,
    /// `pa`, `at_p_a` nx x nx, `m`, `d` nu x nu, `l` (the costate) nx.
    scratch_p: Vec<f64>,
    scratch_bt_p: Vec<f64>,
    scratch_kt: Vec<f64>,
    scratch_st: Vec<f64>,
    scratch_pb: Vec<f64>,
    scratch_at_p: Vec<f64>,
    scratch_pa: Vec<f64>,
    scratch_at_p_a: Vec<f64>,
    scratch_m: Vec<f64>,
    scratch_d: Vec<f64>,
    scratch_l: Vec<f64>,
    /// The QP's factor (`L^T`, as the generated solver holds it) and rows, in the compiled QP's
    /// storage (read as flat runtime-sized matrices here).
    lt: Box<[[f64; NV]; NV]>,
    c: Box<[[f64; NV]; NC]>,
    qp: Box<DenseQp<NV, NC>>,
    initialized: bool,
    shift_pending: bool,
}

impl InterpretedRti {
    /// The solver of `spec`. The QP is the compiled [`DenseQp`], so `spec`'s horizon and
    /// bounded states must give its sizes (`n nu = NV`, `n nb = NC`); the model itself is the
    /// tapes' (the model file the solver crate was built from).
    pub fn new(spec: &OcpSpec) -> Result<InterpretedRti, ReferenceError> {
        spec.validate()?;
        let (n, bounded) = (spec.n, spec.bounded_states());
        let nb = bounded.len();
        if n * NU != NV {
            return Err(ReferenceError::WrongLength { input: "spec.n * NU (QP variables)", expected: NV, got: n * NU });
        }
        if n * nb != NC {
            return Err(ReferenceError::WrongLength {
                input: "spec.n * bounded states (QP rows)",
                expected: NC,
                got: n * nb,
            });
        }
        let square = |k: usize| vec![0.0; k * k];
        let lt: Box<[[f64; NV]]> = vec![[0.0; NV]; NV].into_boxed_slice();
        let c: Box<[[f64; NV]]> = vec![[0.0; NV]; NC].into_boxed_slice();
        let too_short = |input| ReferenceError::WrongLength { input, expected: NV, got: 0 };
        Ok(InterpretedRti {
            n,
            nb,
            x_lower: bounded.iter().map(|&s| spec.x_lower[s]).collect(),
            x_upper: bounded.iter().map(|&s| spec.x_upper[s]).collect(),
            bounded,
            q: spec.q.to_vec(),
            r: spec.r.to_vec(),
            p_terminal: spec.p.to_vec(),
            params: spec.params,
            u_lower: spec.u_lower().to_vec(),
            u_upper: spec.u_upper().to_vec(),
            max_qp_iterations: mpc_generated::SqpOptions::default().max_qp_iterations,
            dynamics: Vm::new(&mpc_generated::tape::DYNAMICS),
            dynamics_jac: Vm::new(&mpc_generated::tape::DYNAMICS_JAC),
            xbar: vec![0.0; (n + 1) * NX],
            ubar: vec![0.0; n * NU],
            wind: vec![0.0; n + 1],
            a: vec![0.0; n * NX * NX],
            b: vec![0.0; n * NX * NU],
            defect: vec![0.0; n * NX],
            sens: vec![0.0; n * n * NX * NU],
            dx: vec![0.0; (n + 1) * NX],
            grad: vec![0.0; NV],
            lb: vec![0.0; NV],
            ub: vec![0.0; NV],
            lc: vec![0.0; NC],
            uc: vec![0.0; NC],
            scratch_p: square(NX),
            scratch_bt_p: vec![0.0; NU * NX],
            scratch_kt: vec![0.0; NU * NX],
            scratch_st: vec![0.0; NX * NU],
            scratch_pb: vec![0.0; NX * NU],
            scratch_at_p: square(NX),
            scratch_pa: square(NX),
            scratch_at_p_a: square(NX),
            scratch_m: square(NU),
            scratch_d: square(NU),
            scratch_l: vec![0.0; NX],
            lt: lt.try_into().map_err(|_| too_short("lt"))?,
            c: c.try_into().map_err(|_| too_short("c"))?,
            qp: DenseQp::new_boxed(),
            initialized: false,
            shift_pending: false,
        })
    }

    /// Forgets the trajectory: the next step starts cold.
    pub fn reset(&mut self) {
        self.initialized = false;
        self.shift_pending = false;
        self.qp.cold_start();
    }

    /// The first input of the current iterate.
    pub fn u0(&self) -> [f64; NU] {
        std::array::from_fn(|r| self.ubar[r])
    }

    /// Position of `du_stage[r]` among the QP's variables (stages reversed, as the generated
    /// solver orders them so that the Riccati factor is lower triangular).
    fn qp_index(&self, stage: usize, r: usize) -> usize {
        (self.n - 1 - stage) * NU + r
    }

    /// One real-time iteration: shift, linearize (tape), condense (sensitivities, the state
    /// rows and the Riccati factor of the condensed Hessian), then the QP and the full step.
    pub fn rti_step(&mut self, x0: &[f64; NX], wind: &[f64], xref: &[f64; NX]) -> Result<InterpretedStep, StepError> {
        let n = self.n;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if wind.len() != n + 1 || !finite(x0) || !finite(wind) || !finite(xref) {
            return Err(StepError::NonFinite);
        }
        let t0 = Instant::now();
        if !self.initialized {
            let hover = mpc_generated::u_hover(&self.params);
            for j in 0..=n {
                self.xbar[j * NX..(j + 1) * NX].copy_from_slice(x0);
            }
            for j in 0..n {
                self.ubar[j * NU..(j + 1) * NU].copy_from_slice(&hover);
            }
            self.initialized = true;
            self.shift_pending = false;
            self.qp.cold_start();
        }
        self.wind.copy_from_slice(wind);
        if self.shift_pending {
            self.shift();
        }
        self.linearize();
        if !finite(&self.a) || !finite(&self.b) || !finite(&self.defect) {
            self.reset();
            return Err(StepError::NonFinite);
        }
        let t1 = Instant::now();
        self.sensitivities_and_rows();
        if !self.factor_hessian() {
            self.reset();
            return Err(StepError::NotConvex);
        }
        let t2 = Instant::now();
        let outcome = self.feedback(x0, xref);
        let t3 = Instant::now();
        let phases = PhaseTimes {
            linearize_us: (t1 - t0).as_secs_f64() * 1e6,
            condense_us: (t2 - t1).as_secs_f64() * 1e6,
            qp_us: (t3 - t2).as_secs_f64() * 1e6,
        };
        match outcome {
            Ok((max_iterations, qp_iterations, active_constraints)) => {
                self.shift_pending = true;
                Ok(InterpretedStep { u0: self.u0(), max_iterations, qp_iterations, active_constraints, phases })
            }
            Err(e) => {
                self.shift_pending = false;
                Err(e)
            }
        }
    }

    /// Shifts the iterate one interval; the new last state is `F(x_{N-1}, u_{N-1}, w_{N-1})`.
    fn shift(&mut self) {
        let n = self.n;
        self.ubar.copy_within(NU.., 0);
        self.xbar.copy_within(NX.., 0);
        let x: [f64; NX] = std::array::from_fn(|i| self.xbar[(n - 1) * NX + i]);
        let u: [f64; NU] = std::array::from_fn(|r| self.ubar[(n - 1) * NU + r]);
        self.dynamics.run(&x, &u, self.wind[n - 1], &self.params);
        for i in 0..NX {
            self.xbar[n * NX + i] = self.dynamics.output(i);
        }
        self.shift_pending = false;
    }

    /// `A_j`, `B_j` and the defects from the Jacobian tape.
    fn linearize(&mut self) {
        for j in 0..self.n {
            let x: [f64; NX] = std::array::from_fn(|i| self.xbar[j * NX + i]);
            let u: [f64; NU] = std::array::from_fn(|r| self.ubar[j * NU + r]);
            self.dynamics_jac.run(&x, &u, self.wind[j], &self.params);
            let vm = &self.dynamics_jac;
            for i in 0..NX {
                self.defect[j * NX + i] = vm.output(i) - self.xbar[(j + 1) * NX + i];
            }
            for k in 0..NX * NX {
                self.a[j * NX * NX + k] = vm.output(NX + k);
            }
            for k in 0..NX * NU {
                self.b[j * NX * NU + k] = vm.output(NX + NX * NX + k);
            }
        }
    }

    /// `sens[s][i] = A_s .. A_{i+1} B_i` and the rows of `C` (the bounded states of stages
    /// 1..N in the QP's variables).
    fn sensitivities_and_rows(&mut self) {
        let n = self.n;
        let blk = NX * NU;
        for i in 0..n {
            let diag = (i * n + i) * blk;
            self.sens[diag..diag + blk].copy_from_slice(&self.b[i * blk..(i + 1) * blk]);
            for s in i + 1..n {
                let (prev, next, a) = (((s - 1) * n + i) * blk, (s * n + i) * blk, s * NX * NX);
                for row in 0..NX {
                    for col in 0..NU {
                        let mut v = 0.0;
                        for k in 0..NX {
                            v += self.a[at(a, NX, row, k)] * self.sens[at(prev, NU, k, col)];
                        }
                        self.sens[at(next, NU, row, col)] = v;
                    }
                }
            }
        }
        let c = self.c.as_flattened_mut();
        for s in 1..=n {
            for (bi, &state) in self.bounded.iter().enumerate() {
                let row = ((s - 1) * self.nb + bi) * NV;
                c[row..row + NV].fill(0.0);
                for i in 0..s {
                    for r in 0..NU {
                        c[row + (n - 1 - i) * NU + r] = self.sens[at(((s - 1) * n + i) * blk, NU, state, r)];
                    }
                }
            }
        }
    }

    /// The lower Cholesky factor of the condensed Hessian by the backward Riccati recursion (the
    /// generated solver's `riccati_factor`, with dense runtime-sized products), written
    /// transposed as it does and handed to the QP. `false` when a pivot is not positive definite or the QP refuses the factor.
    fn factor_hessian(&mut self) -> bool {
        let n = self.n;
        let blk = NX * NU;
        let p = &mut self.scratch_p;
        p.fill(0.0);
        for i in 0..NX {
            p[i * NX + i] = self.p_terminal[i];
        }
        let lt = self.lt.as_flattened_mut();
        for k in (0..n).rev() {
            let (a, b) = (k * NX * NX, k * blk);
            // B' P (nu x nx), then M = B' P B + R.
            for r in 0..NU {
                for j in 0..NX {
                    let mut v = 0.0;
                    for i in 0..NX {
                        v += self.b[at(b, NU, i, r)] * p[i * NX + j];
                    }
                    self.scratch_bt_p[r * NX + j] = v;
                }
            }
            let m = &mut self.scratch_m;
            for r in 0..NU {
                for c in 0..=r {
                    let mut v = 0.0;
                    for j in 0..NX {
                        v += self.scratch_bt_p[r * NX + j] * self.b[at(b, NU, j, c)];
                    }
                    m[r * NU + c] = v + if r == c { self.r[r] } else { 0.0 };
                }
            }
            let d = &mut self.scratch_d;
            if !cholesky_in_place(m, d, NU) {
                return false;
            }
            let base = (n - 1 - k) * NU;
            for r in 0..NU {
                for c in 0..=r {
                    lt[(base + c) * NV + base + r] = d[r * NU + c];
                }
            }
            if k == 0 {
                break;
            }
            // S' = A' P B (nx x nu), then K' by forward substitution with D.
            for i in 0..NX {
                for r in 0..NU {
                    self.scratch_pb[i * NU + r] = self.scratch_bt_p[r * NX + i];
                }
            }
            for i in 0..NX {
                for r in 0..NU {
                    let mut v = 0.0;
                    for j in 0..NX {
                        v += self.a[at(a, NX, j, i)] * self.scratch_pb[j * NU + r];
                    }
                    self.scratch_st[i * NU + r] = v;
                }
            }
            let kt = &mut self.scratch_kt;
            for r in 0..NU {
                for j in 0..NX {
                    let mut partial = 0.0;
                    for q in 0..r {
                        partial += d[r * NU + q] * kt[q * NX + j];
                    }
                    kt[r * NX + j] = (self.scratch_st[j * NU + r] - partial) / d[r * NU + r];
                }
            }
            // L[du_i rows][du_k columns] = (K_k G_ki)', stored transposed.
            for i in 0..k {
                let g = ((k - 1) * n + i) * blk;
                let row_base = (n - 1 - i) * NU;
                for r in 0..NU {
                    for c in 0..NU {
                        let mut e = 0.0;
                        for j in 0..NX {
                            e += kt[r * NX + j] * self.sens[at(g, NU, j, c)];
                        }
                        lt[(base + r) * NV + row_base + c] = e;
                    }
                }
            }
            // P_k = Q + A' P A - K' K.
            for i in 0..NX {
                for j in 0..NX {
                    let mut v = 0.0;
                    for q in 0..NX {
                        v += self.a[at(a, NX, q, i)] * p[q * NX + j];
                    }
                    self.scratch_at_p[i * NX + j] = v;
                }
            }
            for i in 0..NX {
                for j in 0..NX {
                    self.scratch_pa[i * NX + j] = self.scratch_at_p[j * NX + i];
                }
            }
            for i in 0..NX {
                for j in 0..NX {
                    let mut v = 0.0;
                    for q in 0..NX {
                        v += self.a[at(a, NX, q, i)] * self.scratch_pa[q * NX + j];
                    }
                    self.scratch_at_p_a[i * NX + j] = v;
                }
            }
            for i in 0..NX {
                for j in 0..=i {
                    let mut kk = 0.0;
                    for r in 0..NU {
                        kk += kt[r * NX + i] * kt[r * NX + j];
                    }
                    let v = self.scratch_at_p_a[i * NX + j] - kk + if i == j { self.q[i] } else { 0.0 };
                    p[i * NX + j] = v;
                    p[j * NX + i] = v;
                }
            }
        }
        self.qp.set_cholesky_transposed(&self.lt, &self.c).is_ok()
    }

    /// Free response, gradient, bounds, the QP and the full step. Returns (hit the cap,
    /// QP iterations, active constraints).
    fn feedback(&mut self, x0: &[f64; NX], xref: &[f64; NX]) -> Result<(bool, usize, usize), StepError> {
        let n = self.n;
        let hover = mpc_generated::u_hover(&self.params);
        for i in 0..NX {
            self.dx[i] = x0[i] - self.xbar[i];
        }
        for s in 0..n {
            for i in 0..NX {
                let mut v = self.defect[s * NX + i];
                for k in 0..NX {
                    v += self.a[at(s * NX * NX, NX, i, k)] * self.dx[s * NX + k];
                }
                self.dx[(s + 1) * NX + i] = v;
            }
        }
        // l_N = P e_N, l_s = Q e_s + A_s' l_{s+1}, g_i = B_i' l_{i+1} + R (ubar_i - u_hover).
        for s in (1..=n).rev() {
            let w = if s == n { &self.p_terminal } else { &self.q };
            let mut carried = [0.0; NX];
            if s < n {
                for i in 0..NX {
                    for k in 0..NX {
                        carried[i] += self.a[at(s * NX * NX, NX, k, i)] * self.scratch_l[k];
                    }
                }
            }
            for i in 0..NX {
                self.scratch_l[i] = w[i] * (self.xbar[s * NX + i] + self.dx[s * NX + i] - xref[i]) + carried[i];
            }
            for r in 0..NU {
                let mut gi = 0.0;
                for k in 0..NX {
                    gi += self.b[at((s - 1) * NX * NU, NU, k, r)] * self.scratch_l[k];
                }
                let idx = self.qp_index(s - 1, r);
                self.grad[idx] = gi + self.r[r] * (self.ubar[(s - 1) * NU + r] - hover[r]);
            }
        }
        for i in 0..n {
            for r in 0..NU {
                let idx = self.qp_index(i, r);
                self.lb[idx] = self.u_lower[r] - self.ubar[i * NU + r];
                self.ub[idx] = self.u_upper[r] - self.ubar[i * NU + r];
            }
        }
        for s in 1..=n {
            for (bi, &state) in self.bounded.iter().enumerate() {
                let free = self.xbar[s * NX + state] + self.dx[s * NX + state];
                self.lc[(s - 1) * self.nb + bi] = self.x_lower[bi] - free;
                self.uc[(s - 1) * self.nb + bi] = self.x_upper[bi] - free;
            }
        }
        let (Some(g), Some(lb), Some(ub), Some(lc), Some(uc)) =
            (as_array(&self.grad), as_array(&self.lb), as_array(&self.ub), as_array(&self.lc), as_array(&self.uc))
        else {
            return Err(StepError::NonFinite);
        };
        let outcome = self.qp.solve(g, lb, ub, lc, uc, self.max_qp_iterations);
        let max_iterations = match outcome.status {
            QpStatus::Optimal => false,
            QpStatus::MaxIterations => true,
            other => return Err(StepError::Qp(other)),
        };
        let du = *self.qp.solution();
        let mut dxs = [0.0; NX];
        dxs.copy_from_slice(&self.dx[..NX]);
        let mut finite = true;
        for s in 0..n {
            for i in 0..NX {
                self.xbar[s * NX + i] += dxs[i];
            }
            let mut du_s = [0.0; NU];
            for r in 0..NU {
                du_s[r] = du[self.qp_index(s, r)];
                self.ubar[s * NU + r] += du_s[r];
            }
            let mut next = [0.0; NX];
            for i in 0..NX {
                let mut v = self.defect[s * NX + i];
                for k in 0..NX {
                    v += self.a[at(s * NX * NX, NX, i, k)] * dxs[k];
                }
                for r in 0..NU {
                    v += self.b[at(s * NX * NU, NU, i, r)] * du_s[r];
                }
                next[i] = v;
            }
            dxs = next;
        }
        for i in 0..NX {
            self.xbar[n * NX + i] += dxs[i];
            finite &= self.xbar[n * NX + i].is_finite();
        }
        if !finite {
            self.reset();
            return Err(StepError::NonFinite);
        }
        Ok((max_iterations, outcome.iterations, outcome.active_constraints))
    }
}

/// A runtime-sized vector as the compiled QP's array (its length is checked by `new`).
fn as_array<const K: usize>(v: &[f64]) -> Option<&[f64; K]> {
    v.try_into().ok()
}

/// Lower Cholesky factor `d` of the `k x k` matrix `m` (lower triangle read), row-major;
/// `false` when a pivot is not positive.
fn cholesky_in_place(m: &[f64], d: &mut [f64], k: usize) -> bool {
    d.fill(0.0);
    for j in 0..k {
        let mut s = m[j * k + j];
        for q in 0..j {
            s -= d[j * k + q] * d[j * k + q];
        }
        if !(s.is_finite() && s > 0.0) {
            return false;
        }
        d[j * k + j] = s.sqrt();
        for i in j + 1..k {
            let mut v = m[i * k + j];
            for q in 0..j {
                v -= d[i * k + q] * d[j * k + q];
            }
            d[i * k + j] = v / d[j * k + j];
        }
    }
    true
}
