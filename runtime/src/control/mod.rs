//! The control loop around the generated solver.
