//! Regenerates the solver from the model file: `WINDMPC_MODEL` (relative paths are taken from
//! the workspace root), default `models/s500.toml`. A bad model file fails the build with one
//! line naming the file, the field and the value. The model file's absolute path is passed to
//! the crate as `WINDMPC_MODEL_PATH` (`generated::MODEL_PATH`), so tests and tools load the
//! file the solver was generated from.
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=WINDMPC_MODEL");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let root = manifest.parent().unwrap_or(&manifest).to_path_buf();
    let given = std::env::var("WINDMPC_MODEL").ok();
    let path = mpc_codegen::model_path(&root, given.as_deref());
    println!("cargo::rerun-if-changed={}", path.display());
    println!("cargo::rustc-env=WINDMPC_MODEL_PATH={}", path.display());
    // The header names the model as given (relative to the workspace), so output is reproducible.
    let label = path.strip_prefix(&root).map_or_else(|_| path.display().to_string(), |p| p.display().to_string());

    let model = match windmpc_model::Model::load(&path) {
        Ok(m) => m,
        Err(e) => fail(&format!("{e}").replace(&format!("{}/", root.display()), "")),
    };
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let generated = mpc_codegen::generate::generate(&model, &label, &text);
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("solver_generated.rs");
    if let Err(e) = mpc_codegen::write_if_changed(&out, &generated.source) {
        fail(&format!("cannot write {}: {e}", out.display()));
    }

    // The same model as instruction tapes (data, not code), for the interpreted baseline.
    let tape = mpc_codegen::tape::emit(&mpc_codegen::tape::model_tapes(&model), &label);
    let tape_out = out.with_file_name("model_tape.rs");
    if let Err(e) = mpc_codegen::write_if_changed(&tape_out, &tape) {
        fail(&format!("cannot write {}: {e}", tape_out.display()));
    }
}

fn fail(message: &str) -> ! {
    println!("cargo::error=model file rejected: {message}");
    // `cargo::error` fails the build by itself; exiting 0 keeps cargo from adding a
    // "process didn't exit successfully" dump around the one line that matters.
    std::process::exit(0)
}
