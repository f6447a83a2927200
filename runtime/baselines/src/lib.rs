//! windmpc-baselines: what the generated solver is measured against.
//!
//! - [`mod@reference`]: the generic, runtime-sized reference SQP (dual-number Jacobians, dense
//!   condensing, clarabel), the interpreted solver (the model's tapes evaluated by a small
//!   virtual machine) and SQP-RTI on the sparse QP with clarabel;
//! - [`nominal`]: the nominal-model closed loop (plant = the prediction model, by the
//!   hand-written RK4 of [`mod@reference::ode`]);
//! - [`mod@bench`]: every solver flying the nominal loops side by side (`windmpc bench`);
//! - [`stats`]: the order statistics the loops and the bench report (median, percentiles).
//!
//! It builds on the onboard crate (`windmpc_runtime::control` is the loop the generated solver
//! runs in); neither the onboard crate nor the simulator depends on it.
#![warn(missing_docs)]
pub mod bench;
pub mod nominal;
pub mod reference;
pub mod stats;
