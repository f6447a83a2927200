//! mpc-codegen: the build-time generator of windmpc.
//!
//! It reads a model file (`models/*.toml`, through the `windmpc-model` crate), builds the paper's prediction model
//! (quadrotor with drag, eqs. 1-3, RK4-discretized, eq. 4) on a hash-consed expression graph
//! ([`expr`]), differentiates it symbolically ([`diff`]) and emits formatted Rust ([`emit`],
//! [`generate`]): the sizes and weights as constants, the discrete dynamics and its Jacobians
//! `A = dF/dx`, `B = dF/du` as straight-line code, and the Jacobian products of the condensing
//! unrolled over their structural nonzeros.
//!
//! Stages: validate model -> build graph -> differentiate -> lower and schedule (negations
//! absorbed, only what the outputs read) -> emit over reused registers -> format -> write if
//! changed. The emitted code is linted like hand-written code (no blanket `allow`), its reported
//! operation counts are checked against its text (`tests/op_counts.rs`), and a toy model's output
//! is kept as a golden file (`tests/golden/`).
//!
//! Use from a `build.rs` (this is what `mpc-generated` does):
//!
//! ```no_run
//! let model = windmpc_model::Model::load("models/s500.toml").unwrap();
//! let text = std::fs::read_to_string("models/s500.toml").unwrap();
//! let generated = mpc_codegen::generate::generate(&model, "models/s500.toml", &text);
//! mpc_codegen::write_if_changed("solver_generated.rs".as_ref(), &generated.source).unwrap();
//! ```
//!
//! To read the generated code:
//! `cargo run -p mpc-codegen --features cli -- --model models/s500.toml --out out/generated`.
#![warn(missing_docs)]
pub mod diff;
pub mod emit;
pub mod expr;
pub mod generate;
pub mod quadrotor;
pub mod tape;

/// The model file schema lives in its own crate (`models/`), shared with the runtime.
pub use windmpc_model as model;

use std::path::{Path, PathBuf};

/// The model file built when `WINDMPC_MODEL` is not set, relative to the workspace root.
pub const DEFAULT_MODEL: &str = "models/s500.toml";

/// The model file a build uses: `WINDMPC_MODEL` as `given` (a relative path is taken from the
/// workspace root), else [`DEFAULT_MODEL`]. `mpc-generated/build.rs` and this crate's tests
/// resolve it the same way, so both read the file the solver is generated from.
pub fn model_path(workspace_root: &Path, given: Option<&str>) -> PathBuf {
    let given = given.filter(|g| !g.is_empty()).unwrap_or(DEFAULT_MODEL);
    if Path::new(given).is_absolute() { PathBuf::from(given) } else { workspace_root.join(given) }
}

/// Writes `contents` to `path` unless the file already holds exactly that (so an unchanged
/// model does not trigger a rebuild of the generated crate). Returns whether it wrote.
pub fn write_if_changed(path: &Path, contents: &str) -> std::io::Result<bool> {
    if std::fs::read_to_string(path).is_ok_and(|old| old == contents) {
        return Ok(false);
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    // Write a sibling file and rename it, so a crash never leaves a half-written source.
    let tmp = path.with_extension("rs.tmp");
    std::fs::write(&tmp, contents)?;
    std::fs::rename(&tmp, path)?;
    Ok(true)
}
