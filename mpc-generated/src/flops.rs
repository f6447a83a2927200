//! The cost floor: floating-point operations of one RTI step, counted from what the generator
//! emitted (the `OPS_*` constants of the generated kernels, exact) and from the loop bounds of the
//! hand-written condensing and sweeps (counted here, one multiply or add = one operation).
//!
//! The QP's active-set work depends on the working set; [`rti_step`] counts the unconstrained
//! solve (two triangular solves with the Riccati factor) and leaves the adds and drops out, so
//! the count is a floor for steps with active constraints.
use crate::generated::{
    OPS_DYNAMICS, OPS_DYNAMICS_JAC, OPS_JAC_U_MUL_VEC, OPS_JAC_U_T_MUL_VEC, OPS_JAC_X_MUL_VEC, OPS_JAC_X_T_MUL_VEC,
};
use crate::{N, NC, NU, NV, NX};

/// Operation counts of the two RTI phases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepOps {
    /// Shift, linearization, sensitivities, Riccati factor of the condensed Hessian.
    pub prepare: usize,
    /// Free response, gradient, bounds, unconstrained QP solve, full step.
    pub feedback: usize,
}

impl StepOps {
    /// All floating-point operations of the step.
    pub fn total(&self) -> usize {
        self.prepare + self.feedback
    }
}

/// Operations of one RTI step at the generated sizes.
pub const fn rti_step() -> StepOps {
    let shift = OPS_DYNAMICS;
    let linearize = N * (OPS_DYNAMICS_JAC + NX);
    // sens[s][i] = A_s sens[s-1][i]: N (N - 1) / 2 products, NU columns each.
    let sensitivities = N * (N - 1) / 2 * NU * OPS_JAC_X_MUL_VEC;
    let riccati_stage = NX * OPS_JAC_U_T_MUL_VEC          // B' P
        + NU * (NU + 1) / 2 * 2 * NX                       // M = R + B' P B (lower triangle)
        + NU * NU * NU / 3 + NU                            // 4x4 Cholesky
        + NU * OPS_JAC_X_T_MUL_VEC                         // S' = A' P B
        + NU * NX * (NU + 1)                               // K = D^-1 S
        + 2 * NX * OPS_JAC_X_T_MUL_VEC                     // A' P A
        + NX * (NX + 1) / 2 * (2 * NU + 2); //               P = Q + A'PA - K'K
    // Off-diagonal factor blocks K_k G_ki for i < k.
    let off_diagonal = N * (N - 1) / 2 * NU * NU * 2 * NX;
    let prepare = shift + linearize + sensitivities + N * riccati_stage + off_diagonal;

    let free_response = N * (OPS_JAC_X_MUL_VEC + NX) + NX;
    let gradient = N * (OPS_JAC_X_T_MUL_VEC + 4 * NX + OPS_JAC_U_T_MUL_VEC + 3 * NU);
    let bounds = 2 * NV + 3 * NC;
    let qp_unconstrained = 2 * NV * NV;
    let step = N * (OPS_JAC_X_MUL_VEC + OPS_JAC_U_MUL_VEC + 2 * NX + NU) + NX;
    StepOps { prepare, feedback: free_response + gradient + bounds + qp_unconstrained + step }
}
