//! Dense QP solver for the condensed problem (placeholder during development: unconstrained
//! Cholesky only; replaced by the dual active-set solver).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus { Optimal, MaxIterations, Infeasible, NotConvex, NonFinite }
#[derive(Debug, Clone, Copy)]
pub struct QpOutcome { pub status: QpStatus, pub iterations: usize, pub active_constraints: usize }
pub struct DenseQp<const NV: usize, const NC: usize> { l: [[f64; NV]; NV], z: [f64; NV], yb: [f64; NV], yc: [f64; NC] }
unsafe impl<const NV: usize, const NC: usize> bytemuck::Zeroable for DenseQp<NV, NC> {}
impl<const NV: usize, const NC: usize> DenseQp<NV, NC> {
    pub fn new_boxed() -> Box<Self> { bytemuck::zeroed_box() }
    pub fn set_matrices(&mut self, h: &[[f64; NV]; NV], _c: &[[f64; NV]; NC]) -> Result<(), QpStatus> {
        self.l = *h;
        for j in 0..NV {
            let mut d = self.l[j][j];
            for k in 0..j { d -= self.l[j][k] * self.l[j][k]; }
            if !(d > 0.0) { return Err(QpStatus::NotConvex); }
            let d = d.sqrt(); self.l[j][j] = d;
            for i in j + 1..NV {
                let mut s = self.l[i][j];
                for k in 0..j { s -= self.l[i][k] * self.l[j][k]; }
                self.l[i][j] = s / d;
            }
        }
        Ok(())
    }
    pub fn solve(&mut self, g: &[f64; NV], _lb: &[f64; NV], _ub: &[f64; NV], _lc: &[f64; NC], _uc: &[f64; NC], _max_iter: usize) -> QpOutcome {
        let mut y = [0.0; NV];
        for i in 0..NV { let mut s = -g[i]; for k in 0..i { s -= self.l[i][k] * y[k]; } y[i] = s / self.l[i][i]; }
        for i in (0..NV).rev() { let mut s = y[i]; for k in i + 1..NV { s -= self.l[k][i] * self.z[k]; } self.z[i] = s / self.l[i][i]; }
        QpOutcome { status: QpStatus::Optimal, iterations: 0, active_constraints: 0 }
    }
    pub fn cold_start(&mut self) {}
    pub fn solution(&self) -> &[f64; NV] { &self.z }
    pub fn bound_multipliers(&self) -> &[f64; NV] { &self.yb }
    pub fn general_multipliers(&self) -> &[f64; NC] { &self.yc }
}
