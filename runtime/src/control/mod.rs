//! The control loop around the generated solver: one RTI step per control period, and the
//! fallback when a step fails.
//!
//! A failed step (infeasible QP, non-finite input) never reaches the vehicle as garbage: the
//! controller resets the solver (the next step starts cold) and commands hover thrust with zero
//! body rates for that period, and counts the failure.
use mpc_generated::{N, NU, NX, Params, Solver, StepReport};

/// What one control step commands and how it got there.
#[derive(Debug, Clone, Copy)]
pub struct ControlOutput {
    /// `[T (N), wx, wy, wz (rad/s)]`.
    pub u: [f64; NU],
    pub report: StepReport,
    /// The solver failed and `u` is the hover fallback.
    pub fallback: bool,
}

/// The MPC controller: the generated solver, the reference and failure bookkeeping.
pub struct Controller {
    solver: Solver,
    xref: [f64; NX],
    failures: usize,
}

impl Controller {
    pub fn new(params: Params, xref: [f64; NX]) -> Controller {
        Controller { solver: Solver::new(params), xref, failures: 0 }
    }

    pub fn solver(&self) -> &Solver {
        &self.solver
    }

    /// Changes the reference the next steps track (the warm start is kept).
    pub fn set_reference(&mut self, xref: [f64; NX]) {
        self.xref = xref;
    }

    /// The solver, for its run-time setters (`set_params`, `set_bounds`).
    pub fn solver_mut(&mut self) -> &mut Solver {
        &mut self.solver
    }

    /// Steps that fell back to hover so far.
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// One control period: RTI step from state `x` with the wind preview `wind` (N+1 values;
    /// zeros for the wind-unaware controller).
    pub fn step(&mut self, x: &[f64; NX], wind: &[f64; N + 1]) -> ControlOutput {
        let report = self.solver.rti_step(x, wind, &self.xref);
        if report.status.is_usable() {
            return ControlOutput { u: self.solver.u0(), report, fallback: false };
        }
        self.failures += 1;
        self.solver.reset();
        ControlOutput { u: self.solver.params().u_hover(), report, fallback: true }
    }
}
