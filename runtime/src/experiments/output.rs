//! Writing a scenario's outputs: `summary.json`, CSV traces, `report.md`.
use crate::sim::closed_loop::{RunResult, TraceRow};
use anyhow::Context;
use std::io::Write;
use std::path::Path;

/// Creates `dir` (and parents).
pub fn ensure_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// Writes `DIR/summary.json` (pretty, keys sorted, trailing newline: byte-stable).
pub fn write_summary(dir: &Path, summary: &serde_json::Value) -> anyhow::Result<()> {
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary)? + "\n";
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes one run's trace as CSV.
pub fn write_trace(path: &Path, run: &RunResult) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    writeln!(f, "{}", TraceRow::HEADER)?;
    for row in &run.trace {
        writeln!(f, "{}", row.csv())?;
    }
    f.flush()?;
    Ok(())
}

/// Writes a table of columns as CSV (`header` names them).
pub fn write_columns(path: &Path, header: &[&str], columns: &[Vec<f64>]) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    writeln!(f, "{}", header.join(","))?;
    let n = columns.iter().map(Vec::len).max().unwrap_or(0);
    for i in 0..n {
        let cells: Vec<String> =
            columns.iter().map(|c| c.get(i).map_or_else(String::new, |v| format!("{v:.6}"))).collect();
        writeln!(f, "{}", cells.join(","))?;
    }
    f.flush()?;
    Ok(())
}

/// Writes `DIR/report.md`.
pub fn write_report(dir: &Path, text: &str) -> anyhow::Result<()> {
    let path = dir.join("report.md");
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// A file-name-safe form of a controller key (`aware+comp` -> `aware_comp`).
pub fn file_key(name: &str) -> String {
    name.replace('+', "_")
}
