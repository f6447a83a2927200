//! Dense QP solver for the condensed problem.
