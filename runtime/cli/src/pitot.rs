//! `windmpc pitot --in raw.csv --out est.csv`: replays a recorded pitot log through the wind
//! pipeline, so filter parameters can be tuned offline against a log.
//!
//! Input: CSV with a header. Required columns `t` (s, monotonic) and `dp` (Pa); optional
//! attitude `phi`, `theta`, `psi` (rad; absent ones are 0, i.e. level and aligned), optional
//! velocity `vx`, `vy`, `vz` (m/s, NED) and body rates `wx`, `wy`, `wz` (rad/s) for the motion
//! compensation. Other columns are ignored. An empty field or `nan` is a missing value: the
//! sample goes to the pipeline as NaN and is rejected there, as on the vehicle. Text that is not
//! a number is an error naming the file, the line and the column.
//!
//! Output: CSV `t, v_raw, v_filtered, tau`, one row per sample the pipeline used (rejected
//! samples have no row; they are counted in the summary). `v_raw` is the corrected, unfiltered
//! along-boom wind (the filters' input), `v_filtered` what enters the preview buffer, `tau` the
//! transport delay D / V_safe at that sample.
//!
//! At the end one line goes to stderr: samples, used, rejected (by reason), and the fraction of
//! samples at which the preview (queried with the model's Ts and N at the sample's time) was
//! degraded.
use std::fmt::Write as _;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use windmpc_model::Model;

use windmpc_runtime::wind::{Attitude, Motion, Pipeline, PipelineStats, RejectReason};

/// Arguments of `windmpc pitot`.
#[derive(Debug, clap::Args)]
pub struct PitotArgs {
    /// Recorded log: CSV with columns `t` (s) and `dp` (Pa) at least; optional `phi`, `theta`,
    /// `psi` (rad), `vx`, `vy`, `vz` (m/s NED), `wx`, `wy`, `wz` (rad/s).
    #[arg(long = "in")]
    pub input: PathBuf,
    /// Where to write `t, v_raw, v_filtered, tau`.
    #[arg(long)]
    pub out: PathBuf,
    /// Model file with the pipeline's parameters.
    #[arg(long, default_value = "models/s500.toml")]
    pub model: PathBuf,
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySummary {
    /// Data rows read.
    pub samples: u64,
    pub stats: PipelineStats,
    /// Rows at which the preview was degraded.
    pub degraded: u64,
}

impl ReplaySummary {
    pub fn degraded_fraction(&self) -> f64 {
        if self.samples == 0 { 0.0 } else { self.degraded as f64 / self.samples as f64 }
    }

    /// The one-line summary.
    pub fn line(&self) -> String {
        let mut reasons = String::new();
        for r in RejectReason::ALL {
            let n = self.stats.rejected_for(r);
            if n > 0 {
                let sep = if reasons.is_empty() { "" } else { ", " };
                let _ = write!(reasons, "{sep}{} {n}", r.name());
            }
        }
        let reasons = if reasons.is_empty() { String::new() } else { format!(" ({reasons})") };
        format!(
            "{} samples, {} used, {} rejected{reasons}, {} resets, preview degraded at {:.1} % of samples",
            self.samples,
            self.stats.accepted,
            self.stats.rejected_total(),
            self.stats.resets,
            100.0 * self.degraded_fraction()
        )
    }
}

pub fn run(args: &PitotArgs) -> anyhow::Result<()> {
    let model = Model::load(&args.model)?;
    let input = std::fs::File::open(&args.input).with_context(|| format!("{}: cannot open", args.input.display()))?;
    let output = std::fs::File::create(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let mut writer = BufWriter::new(output);
    let summary = replay(input, &args.input, &mut writer, &model)?;
    writer.flush().with_context(|| format!("{}: cannot write", args.out.display()))?;
    eprintln!("windmpc pitot: {}; wrote {}", summary.line(), args.out.display());
    Ok(())
}

/// The input's columns, by index.
struct Columns {
    t: usize,
    dp: usize,
    attitude: [Option<usize>; 3],
    velocity: [Option<usize>; 3],
    rates: [Option<usize>; 3],
}

impl Columns {
    fn find(headers: &csv::StringRecord, file: &Path) -> anyhow::Result<Columns> {
        let find = |name: &str| headers.iter().position(|h| h.trim() == name);
        let missing: Vec<&str> = ["t", "dp"].into_iter().filter(|c| find(c).is_none()).collect();
        if !missing.is_empty() {
            let found: Vec<&str> = headers.iter().collect();
            bail!(
                "{}: line 1: missing column{} {} (header has: {})",
                file.display(),
                if missing.len() > 1 { "s" } else { "" },
                missing.iter().map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", "),
                found.join(", ")
            );
        }
        let three = |names: [&str; 3]| names.map(find);
        Ok(Columns {
            t: find("t").unwrap_or(0),
            dp: find("dp").unwrap_or(0),
            attitude: three(["phi", "theta", "psi"]),
            velocity: three(["vx", "vy", "vz"]),
            rates: three(["wx", "wy", "wz"]),
        })
    }
}

const COLUMN_NAMES: [[&str; 3]; 3] = [["phi", "theta", "psi"], ["vx", "vy", "vz"], ["wx", "wy", "wz"]];

/// Replays a log read from `input` (named `file` in errors) and writes the estimates.
pub fn replay<R: Read, W: Write>(input: R, file: &Path, out: &mut W, model: &Model) -> anyhow::Result<ReplaySummary> {
    let mut pipeline = Pipeline::from_model(model)?;
    let n = model.horizon.steps;
    let ts = model.horizon.sample_time;
    let mut preview = vec![0.0; n + 1];
    let mut reader = csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).from_reader(input);
    let headers = reader.headers().map_err(|e| csv_error(file, &e))?.clone();
    if headers.is_empty() || (headers.len() == 1 && headers[0].is_empty()) {
        bail!("{}: line 1: no header (expected at least columns `t` and `dp`)", file.display());
    }
    let cols = Columns::find(&headers, file)?;
    let write_err = |e: std::io::Error| anyhow!("cannot write the estimates: {e}");
    writeln!(out, "t,v_raw,v_filtered,tau").map_err(write_err)?;
    let (mut samples, mut degraded) = (0u64, 0u64);
    let mut record = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(csv_error(file, &e)),
        }
        let line = record.position().map_or(0, |p| p.line());
        let value = |idx: usize, name: &str| parse_field(&record, idx, name, line, file);
        let opt3 = |idx: [Option<usize>; 3], names: [&str; 3]| -> anyhow::Result<[f64; 3]> {
            let mut v = [0.0; 3];
            for k in 0..3 {
                if let Some(i) = idx[k] {
                    v[k] = parse_field(&record, i, names[k], line, file)?;
                }
            }
            Ok(v)
        };
        let t = value(cols.t, "t")?;
        let dp = value(cols.dp, "dp")?;
        let [phi, theta, psi] = opt3(cols.attitude, COLUMN_NAMES[0])?;
        let velocity_ned = opt3(cols.velocity, COLUMN_NAMES[1])?;
        let body_rates = opt3(cols.rates, COLUMN_NAMES[2])?;
        pipeline.set_attitude(Attitude { phi, theta, psi });
        pipeline.set_motion(Motion { velocity_ned, body_rates });
        samples += 1;
        if let Ok(e) = pipeline.push_dp(t, dp) {
            writeln!(out, "{},{},{},{}", e.t, e.v_raw, e.v_filtered, e.tau).map_err(write_err)?;
        }
        if !pipeline.preview(t, ts, &mut preview).is_good() {
            degraded += 1;
        }
    }
    Ok(ReplaySummary { samples, stats: *pipeline.stats(), degraded })
}

fn parse_field(record: &csv::StringRecord, idx: usize, name: &str, line: u64, file: &Path) -> anyhow::Result<f64> {
    let text = record.get(idx).unwrap_or("");
    if text.is_empty() {
        return Ok(f64::NAN);
    }
    text.parse::<f64>().map_err(|_| {
        anyhow!("{}: line {line}: column `{name}` (column {}): `{text}` is not a number", file.display(), idx + 1)
    })
}

fn csv_error(file: &Path, e: &csv::Error) -> anyhow::Error {
    let line = e.position().map(|p| p.line());
    match (e.kind(), line) {
        (csv::ErrorKind::UnequalLengths { expected_len, len, .. }, Some(l)) => {
            anyhow!("{}: line {l}: {len} fields where the header has {expected_len}", file.display())
        }
        (_, Some(l)) => anyhow!("{}: line {l}: {e}", file.display()),
        (_, None) => anyhow!("{}: {e}", file.display()),
    }
}
