//! `windmpc solve --case F.json`: one OCP solve with the generated solver, JSON in and out.
//!
//! Input: `x0` (9 numbers), `wind` (N+1 along-boom headwind values, m/s, positive
//! when air flows into the probe), optional `xref` (9, default
//! the origin, level, psi = 0), optional `mode`: `"sqp"` (full SQP to convergence, default) or
//! `"rti"` (one real-time iteration from a cold start). Output on stdout:
//! `{"u0": [4], "status": "...", "iterations": n, "solve_us": t, "cost": c}`.
use anyhow::{Context, bail};
use mpc_generated::{N, NX, Solver, SqpOptions};
use serde::Deserialize;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `windmpc solve`.
#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Case file: JSON with `x0` (9), `wind` (N+1), optional `xref` (9) and `mode` ("sqp" | "rti").
    #[arg(long)]
    pub case: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    x0: Vec<f64>,
    wind: Vec<f64>,
    xref: Option<Vec<f64>>,
    #[serde(default)]
    mode: Mode,
}

#[derive(Debug, Default, Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum Mode {
    #[default]
    Sqp,
    Rti,
}

/// Copies a JSON vector into a fixed-size array, naming the field on a wrong length or a
/// non-finite entry.
fn fixed<const K: usize>(file: &str, field: &str, v: &[f64]) -> anyhow::Result<[f64; K]> {
    if v.len() != K {
        bail!("{file}: field `{field}` has {} values, expected {K}", v.len());
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        bail!("{file}: field `{field}[{i}]` = {} is not a finite number", v[i]);
    }
    let mut out = [0.0; K];
    out.copy_from_slice(v);
    Ok(out)
}

pub fn run(args: &SolveArgs) -> anyhow::Result<()> {
    let file = args.case.display().to_string();
    let text = std::fs::read_to_string(&args.case).with_context(|| format!("cannot read case file {file}"))?;
    let case: Case = serde_json::from_str(&text).with_context(|| format!("{file}: malformed case"))?;
    let x0: [f64; NX] = fixed(&file, "x0", &case.x0)?;
    let wind: [f64; N + 1] = fixed(&file, "wind", &case.wind)?;
    let xref: [f64; NX] = match &case.xref {
        Some(v) => fixed(&file, "xref", v)?,
        None => [0.0; NX],
    };
    let mut solver = Solver::new(mpc_generated::DEFAULT_PARAMS);
    let start = Instant::now();
    let report = match case.mode {
        Mode::Sqp => solver.solve(&x0, &wind, &xref, &SqpOptions::default()),
        Mode::Rti => solver.rti_step(&x0, &wind, &xref),
    };
    let solve_us = start.elapsed().as_secs_f64() * 1e6;
    let out = serde_json::json!({
        "u0": solver.u0(),
        "status": report.status.as_str(),
        "iterations": report.sqp_iterations,
        "solve_us": solve_us,
        "cost": if report.cost.is_finite() { serde_json::json!(report.cost) } else { serde_json::Value::Null },
    });
    println!("{out}");
    Ok(())
}
