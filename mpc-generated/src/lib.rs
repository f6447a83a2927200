//! mpc-generated: the SQP-RTI solver generated from the model file.
//!
//! `build.rs` runs `mpc-codegen` on `WINDMPC_MODEL` (default `models/s500.toml`); the generated
//! file ([`generated`]) holds the sizes, weights, the RK4 step `F` and its Jacobians. The rest is
//! hand-written over those compile-time sizes:
//!
//! - [`Solver`] (`solver.rs`): the API, the workspace, Gauss-Newton SQP and its real-time
//!   iteration split into `prepare` and `feedback`, statuses, rollback of failed calls;
//! - `condense.rs`: the linearized problem condensed into a dense QP in the inputs, and the
//!   step expanded back;
//! - [`qp`]: the dense dual active-set QP (Goldfarb-Idnani, warm-started);
//! - `elastic.rs`: the same QP with softened state rows, for the steps where the hard one is
//!   infeasible;
//! - [`flops`]: the operation count of one step.
//!
//! # Generate and solve
//!
//! `cargo build` generates the solver for `WINDMPC_MODEL` (default `models/s500.toml`); a
//! program then solves with the model's sizes and parameters as constants:
//!
//! ```
//! use mpc_generated::{DEFAULT_PARAMS, N, NX, Solver, SqpOptions, Status};
//!
//! let mut solver = Solver::new(DEFAULT_PARAMS);
//! let mut x0 = [0.0; NX];
//! x0[0] = 1.0; // 1 m north of the reference (NED)
//! let wind = [4.0; N + 1]; // m/s of headwind on the probe, each stage
//! let report = solver.solve(&x0, &wind, &[0.0; NX], &SqpOptions::default());
//! assert_eq!(report.status, Status::Converged);
//! let [thrust, _wx, wy, _wz] = solver.u0();
//! assert!(thrust > 0.0);
//! assert!(wy > 0.0, "pitches nose up (FRD) to fly back south: {wy}");
//!
//! // Onboard, one real-time iteration per period, warm-started from the last one.
//! let report = solver.rti_step(&x0, &wind, &[0.0; NX]);
//! assert!(report.status.is_usable());
//! ```
//!
//! `examples/solve_one_step.rs` is the same as a program.
//!
//! # The optimal control problem
//!
//! With `x = [px, py, pz, vx, vy, vz, phi, theta, psi]`, `u = [T, wx, wy, wz]`, the wind preview
//! `w_0..w_N` (stage `j` uses `w_j`), `u_hover = (m g, 0, 0, 0)`:
//!
//! ```text
//! min  sum_{j=0}^{N-1} |x_j - x_ref|_Q^2 + |u_j - u_hover|_R^2  +  |x_N - x_ref|_P^2
//!        + sum_{j=1}^{N} sum_b  SLACK_L1 s_jb + SLACK_L2 s_jb^2
//! s.t. x_0 = x0,   x_{j+1} = F(x_j, u_j, w_j)            (RK4 of the paper's eqs. 1-3)
//!      u_lo <= u_j <= u_hi                     j = 0..N-1            (hard)
//!      x_lo[b] - s_jb <= x_j[b] <= x_hi[b] + s_jb,  s_jb >= 0,  j = 1..N, b in BOUNDED_STATES
//! ```
//!
//! The state bounds are soft with an exact L1 penalty (`slack_l1`, `slack_l2` of the model
//! file): the problem is feasible from any state, and the bounds hold exactly whenever they
//! can (the L1 weight exceeds their multipliers).
//!
//! # One SQP iteration (multiple shooting, Gauss-Newton)
//!
//! Linearize at the guess `(xbar, ubar)`: `A_j = dF/dx`, `B_j = dF/du`, defects
//! `d_j = F(xbar_j, ubar_j, w_j) - xbar_{j+1}`. With `dx_0 = x0 - xbar_0` and
//! `dx_{j+1} = A_j dx_j + B_j du_j + d_j`, eliminating `dx` (condensing) gives a dense QP in
//! `du` (`NV = N NU` variables, `NC = N NB` general rows from the state bounds):
//!
//! ```text
//! min 1/2 du' H du + g' du   s.t.  u_lo - ubar <= du <= u_hi - ubar,  lc <= C du <= uc
//! H_ik = sum_{s > max(i,k)} G_si' W_s G_sk + R delta_ik,   G_si = d x_s / d u_i
//! ```
//!
//! `H` and `C` depend on the linearization only: the RTI *prepare* phase computes `C` from the
//! sensitivities and the Cholesky factor of `H` directly by a backward Riccati recursion
//! (eliminating `du_{N-1}` first; the QP's variables are ordered from the last stage to the
//! first, [`qp_index`], so the factor comes out lower triangular), without forming `H`. The
//! gradient and the bounds depend on `x0` (the *feedback* phase: one forward sweep for the
//! free response, one backward sweep for `g`, then the QP solve), so the latency from a new
//! state estimate to `u0` is the feedback phase alone.
//!
//! The feedback solves this QP with the state rows hard. When it is infeasible (e.g. a tilt
//! beyond the bound that the rate bounds cannot bring back within one interval), it solves the
//! elastic QP instead, with a slack per state row (`elastic.rs`); both give the same step
//! whenever the hard QP is feasible, and the hard one is cheaper.
//!
//! # Without the standard library
//!
//! `default-features = false` (no feature `std`) builds the crate `#![no_std]` with no
//! allocator, for a flight controller (CI builds it for `thumbv7em-none-eabihf`, an STM32H7-class
//! Cortex-M7): the workspace and the QPs are held inside the [`Solver`] value instead of on the
//! heap (`held.rs`), the maths comes from `libm` (`windmpc_model::float`), and the QP takes its
//! portable path. The allocating helpers (`Solver::hessian`, `DenseQp::new_boxed`) need `std`.
//! The tests need `std`. The build script still runs on the host, as before.
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

/// The generated code (`$OUT_DIR/solver_generated.rs`; `cargo run -p mpc-codegen --features cli`
/// writes the same file for reading). Linted like hand-written code.
pub mod generated {
    #[cfg(not(feature = "std"))]
    use windmpc_model::float::Float;
    include!(concat!(env!("OUT_DIR"), "/solver_generated.rs"));

    /// Absolute path of the model file this solver was generated from (`WINDMPC_MODEL`, default
    /// `models/s500.toml`): what tests and tools load to describe the same vehicle.
    pub const MODEL_PATH: &str = env!("WINDMPC_MODEL_PATH");
}

/// The model's RK4 step and its Jacobians as instruction tapes (`static` data lowered by
/// `mpc_codegen::tape` from the graphs the generated code comes from, over the instruction set
/// of [`windmpc_model::tape`]), for the interpreted baseline that evaluates them at run time.
pub mod tape {
    include!(concat!(env!("OUT_DIR"), "/model_tape.rs"));
}

mod condense;
mod elastic;
pub mod flops;
mod held;
pub mod qp;
mod solver;

pub use condense::qp_index;
pub use generated::{N, NB, NC, NU, NV, NX};
pub use solver::{CondensedQp, Solver, SolverBounds, SqpOptions, Status, StepReport};

/// Physical parameters that can change at run time without regenerating (the model crate's
/// type, shared with the baselines and the simulator).
pub use windmpc_model::Params;

/// The physical parameters of the model file the solver was generated from.
pub use generated::DEFAULT_PARAMS;

/// The hover input `(m g, 0, 0, 0)` of `params` under the model's gravity.
pub fn u_hover(params: &Params) -> [f64; NU] {
    params.u_hover(generated::GRAVITY)
}
