//! A bad model file fails `cargo build` (here `cargo check`, which runs the same build script) with one line naming the file, the field and the value,
//! not a panic backtrace. (Builds `mpc-generated` in a target folder of its own, so the main
//! build's generated solver is left alone.)
use std::process::Command;

#[test]
fn invalid_model_is_a_build_error_naming_file_field_and_value() {
    let root = env!("CARGO_MANIFEST_DIR");
    let text = std::fs::read_to_string(format!("{root}/models/s500.toml")).unwrap();
    let dir = std::env::temp_dir().join(format!("windmpc-bad-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("negative_mass.toml");
    std::fs::write(&bad, text.replacen("mass = 2.06", "mass = -1.0", 1)).unwrap();

    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["check", "--quiet", "-p", "mpc-generated"])
        .current_dir(root)
        .env("WINDMPC_MODEL", &bad)
        .env("CARGO_TARGET_DIR", format!("{root}/target/model-error-check"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the build should fail: {stderr}");
    let expect = format!("{}: field `vehicle.mass` = -1: must be a finite number > 0", bad.display());
    assert!(stderr.contains(&expect), "expected `{expect}` in:\n{stderr}");
    assert!(!stderr.contains("panicked"), "no panic backtrace:\n{stderr}");
}

/// The extreme of the schema's shapes, 8 RK4 substeps (and N = 7, no state bounds), generates
/// code that rustc compiles to machine code (`cargo build --release`, not only `check`: code
/// generation is where one `let` per graph node overflowed rustc's stack; same separate target
/// folder).
#[test]
fn eight_rk4_substeps_generate_code_that_builds() {
    let root = env!("CARGO_MANIFEST_DIR");
    let text = std::fs::read_to_string(format!("{root}/models/s500.toml")).unwrap();
    let edited = text
        .replace("steps = 30", "steps = 7")
        .replace("rk4_substeps = 1 ", "rk4_substeps = 8 ")
        .replace("-0.6, -0.6, -inf]", "-inf, -inf, -inf]")
        .replace("0.6, 0.6, inf]", "inf, inf, inf]");
    assert!(edited.contains("rk4_substeps = 8 ") && !edited.contains("0.6, 0.6"), "s500.toml edit targets moved");
    // A fixed path, written only when it changes: the generated header and `MODEL_PATH` name it,
    // so a second run (the CI's second model pass) finds the build up to date.
    let dir = std::env::temp_dir().join("windmpc-rk8-model");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("n7_rk8_unbounded.toml");
    if std::fs::read_to_string(&path).ok().as_deref() != Some(edited.as_str()) {
        std::fs::write(&path, &edited).unwrap();
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["build", "--release", "--quiet", "-p", "mpc-generated", "--lib"])
        .current_dir(root)
        .env("WINDMPC_MODEL", &path)
        .env("CARGO_TARGET_DIR", format!("{root}/target/model-error-check"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
