//! `mpc-codegen --model models/s500.toml --out DIR`: writes the generated solver source to
//! `DIR/solver_generated.rs` for inspection, and prints its size.
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Generates the windmpc solver source from a model file, for reading (the build does the same
/// in `mpc-generated/build.rs`).
#[derive(Parser)]
#[command(name = "mpc-codegen", version)]
struct Args {
    /// Model file (TOML).
    #[arg(long, default_value = mpc_codegen::DEFAULT_MODEL)]
    model: PathBuf,
    /// Folder to write `solver_generated.rs` into.
    #[arg(long, default_value = "out/generated")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let model = match mpc_codegen::model::Model::load(&args.model) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("mpc-codegen: {e}");
            return ExitCode::from(2);
        }
    };
    let text = std::fs::read_to_string(&args.model).unwrap_or_default();
    let label = args.model.display().to_string();
    let generated = mpc_codegen::generate::generate(&model, &label, &text);
    let path = args.out.join("solver_generated.rs");
    if let Err(e) = mpc_codegen::write_if_changed(&path, &generated.source) {
        eprintln!("mpc-codegen: cannot write {}: {e}", path.display());
        return ExitCode::from(2);
    }
    let s = generated.stats;
    println!(
        "{}: {} lines, {} graph nodes, dynamics {} ops, dynamics_jac {} ops, varying nonzeros A {} / B {}",
        path.display(),
        s.lines,
        s.graph_nodes,
        s.ops_dynamics.total(),
        s.ops_jacobian.total(),
        s.nnz_jac_x,
        s.nnz_jac_u
    );
    ExitCode::SUCCESS
}
