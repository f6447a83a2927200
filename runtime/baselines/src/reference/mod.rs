//! The generic reference solver: runtime-sized, no generated code.
//!
//! Tests and benchmarks hold the generated SQP-RTI solver against this hand-written one. It
//! solves the same problem with the same outer algorithm (Gauss-Newton SQP, full steps, the same
//! cold start and shift), written for clarity; its inner algorithms differ from the generated
//! solver's: dual-number Jacobians instead of generated derivative code, plain O(N^3) condensing
//! into runtime-sized matrices instead of a Riccati factor, and clarabel (interior point, 1e-12
//! tolerances, set up afresh for every subproblem) instead of the warm-started dual active-set QP.
//!
//! # The OCP
//!
//! State `x = [px, py, pz, vx, vy, vz, phi, theta, psi]` (NED, ZYX Euler), input
//! `u = [T, wx, wy, wz]` (collective thrust in N, body rates in rad/s), scalar along-boom wind
//! preview `w_0..w_N` (N+1 values; `w_N` is part of the contract but unused by the dynamics).
//!
//! ```text
//! p'   = v
//! v'   = g e3 - (T/m) R(eta) e3 + F_A/m,          R = Rz(psi) Ry(theta) Rx(phi)
//! F_A  = -1/2 rho CdA sqrt(|v - v^w|^2 + 1e-6) (v - v^w),   v^w = -w [cos psi, sin psi, 0]
//! eta' = W(eta)^{-1} omega:  phi'   = wx + sin(phi) tan(theta) wy + cos(phi) tan(theta) wz
//!                            theta' = cos(phi) wy - sin(phi) wz
//!                            psi'   = (sin(phi) wy + cos(phi) wz) / cos(theta)
//! ```
//!
//! `psi` is the state's own heading, so every RK4 stage evaluation rotates the wind by its own
//! `psi`. `F(x, u, w)` is `substeps` classical RK4 steps of `h = Ts / substeps` with `u`, `w` held.
//!
//! ```text
//! min  sum_{j<N} (x_j - xref)'Q(x_j - xref) + (u_j - u_hover)'R(u_j - u_hover)
//!      + (x_N - xref)'P(x_N - xref)                       (no 1/2; u_hover = (m g, 0, 0, 0))
//! s.t. x_0 = x0,  x_{j+1} = F(x_j, u_j, w_j)              j = 0..N-1
//!      u_lower <= u_j <= u_upper                          j = 0..N-1
//!      x_lower[s] <= x_j[s] <= x_upper[s]                 j = 1..N, s with a finite bound
//! ```
//!
//! with `T in [tow_0 m g, tow_1 m g]`, `|w_i| <= body_rate_max_i`, Q, R, P diagonal
//! ([`OcpSpec`], from the model file by [`OcpSpec::from_model`]).
//!
//! # The algorithm ([`ReferenceSqp`])
//!
//! Gauss-Newton SQP (the cost's exact Hessian, constraint curvature ignored), multiple shooting,
//! full steps. One iteration at the guess `(xbar_0..N, ubar_0..N-1)`:
//! 1. `A_j = dF/dx`, `B_j = dF/du` at `(xbar_j, ubar_j, w_j)` by forward-mode dual numbers
//!    ([`rk4_jacobians`], exact to rounding), defects `d_j = F(xbar_j, ubar_j, w_j) - xbar_{j+1}`;
//! 2. the QP in `(dx, du)`: `dx_0 = x0 - xbar_0`, `dx_{j+1} = A_j dx_j + B_j du_j + d_j`, the cost
//!    at `(xbar + dx, ubar + du)`, the bounds on `ubar + du` and on the bounded components of
//!    `xbar_j + dx_j`, `j >= 1`; condensed (`dx` eliminated, dense O(N^3)) and solved by clarabel
//!    ([`solve_dense_qp`]);
//! 3. `xbar += dx`, `ubar += du`.
//!
//! The same subproblem in sparse, uncondensed form (variables `dx_0..N`, `du_0..N-1`, the
//! linearized dynamics as equality rows, `P` diagonal and `A` block-banded) is solved by clarabel
//! in [`solve_sparse_subproblem`], for comparison with the condensed form
//! ([`solve_condensed_subproblem`]); [`ReferenceSqp::sparse_subproblem`] does it at the SQP's guess.
//!
//! A cold start (first call or after [`ReferenceSqp::reset`]) sets `xbar_j = x0`,
//! `ubar_j = u_hover`. [`ReferenceSqp::solve`] cold-starts and iterates until
//! `max(|du|_inf, |dx|_inf) < tol` ([`DEFAULT_TOL`] = 1e-10) or `max_iter`.
//! [`ReferenceSqp::rti_step`] does one iteration per call; before every call but the first after a
//! cold start it shifts the guess (`ubar_j = ubar_{j+1}` for `j < N-1`, `ubar_{N-1}` kept;
//! `xbar_j = xbar_{j+1}` for `j < N`; `xbar_N = F(xbar_{N-1}, ubar_{N-1}, w_{N-1})` with the new
//! call's wind), and the new `x0` enters through `dx_0` (initial-value embedding). `u0 = ubar_0`
//! after the step. After an error the guess is the last successful iterate.
//!
//! # The benchmark's baselines
//!
//! Beside this clarity reference, two runtime-sized solvers that `windmpc bench` holds the
//! generated one against, closer to it by design:
//! - [`interpreted`]: the generated solver's algorithm (Riccati factor, the compiled dense QP)
//!   over runtime-sized matrices, the model evaluated from instruction tapes by a small virtual
//!   machine: what a CasADi user without code generation gets;
//! - [`sparse_rti`]: RTI on the sparse QP ([`sparse_qp`]'s form) with one clarabel solver set up
//!   once and its data updated between steps, at clarabel's default tolerances.
//!
//! Each reports its time by phase ([`PhaseTimes`]), as [`ReferenceSqp::last_phases`] does.

pub mod clarabel_qp;
mod condense;
pub mod dual;
mod error;
pub mod interpreted;
pub mod ode;
mod phases;
pub mod sparse_qp;
pub mod sparse_rti;
pub mod sqp;

pub use clarabel_qp::{DenseQpSolution, solve_dense_qp};
pub use dual::{Dual, Scalar};
pub use error::ReferenceError;
pub use ode::{ode, rk4_jacobians, rk4_step};
pub use phases::PhaseTimes;
pub use sparse_qp::{SubproblemStep, solve_condensed_subproblem, solve_sparse_subproblem};
pub use sparse_rti::{SparseClarabelRti, SparseStep};
pub use sqp::{DEFAULT_TOL, Guess, OcpSpec, ReferenceSolution, ReferenceSqp};
