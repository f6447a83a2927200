//! Solve one step of the MPC for the model the solver was generated from.
//!
//!     cargo run --release -p mpc-generated --example solve_one_step
//!     WINDMPC_MODEL=models/hexa.toml cargo run --release -p mpc-generated --example solve_one_step
//!
//! The vehicle hovers 1 m north of the reference (NED), level, facing north, with a 4 m/s
//! headwind on the probe over the whole horizon. One full SQP solve (to convergence) and then
//! one real-time iteration from the same state; both print the first input `u0 = [T, wx, wy, wz]`.
use mpc_generated::{DEFAULT_PARAMS, N, NX, Solver, SqpOptions, generated::MODEL_PATH, u_hover};

fn main() {
    let mut solver = Solver::new(DEFAULT_PARAMS);
    let mut x0 = [0.0; NX];
    x0[0] = 1.0; // px: 1 m north of the reference
    let xref = [0.0; NX];
    let wind = [4.0; N + 1]; // m/s of headwind along the boom, each stage

    let report = solver.solve(&x0, &wind, &xref, &SqpOptions::default());
    println!("model {MODEL_PATH}: N = {N}, hover thrust {:.3} N", u_hover(&DEFAULT_PARAMS)[0]);
    println!(
        "SQP: {} after {} iterations, u0 = {:.4?}, cost {:.4}",
        report.status.as_str(),
        report.sqp_iterations,
        solver.u0(),
        report.cost
    );

    // What `windmpc fly` does each period: one RTI step, warm-started from the last solution.
    let mut rti = Solver::new(DEFAULT_PARAMS);
    let report = rti.rti_step(&x0, &wind, &xref);
    println!("RTI: {}, u0 = {:.4?}", report.status.as_str(), rti.u0());
    assert!(report.status.is_usable(), "the step failed: {}", report.status.as_str());
}
