//! Wall-clock time of one SQP-RTI step by phase, for the baselines that time their own phases.

use serde::Serialize;

/// Microseconds spent in each phase of one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    /// Shift and linearization (model and Jacobians along the guess, defects).
    pub linearize_us: f64,
    /// Building the QP from the linearization (condensing, or the sparse QP's data).
    pub condense_us: f64,
    /// The QP solve and the step.
    pub qp_us: f64,
}
