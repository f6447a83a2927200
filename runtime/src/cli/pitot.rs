//! `windmpc pitot --in raw.csv --out est.csv`: replays a recorded pitot log through the pipeline.
use std::path::PathBuf;

/// Arguments of `windmpc pitot`.
#[derive(Debug, clap::Args)]
pub struct PitotArgs {
    /// Recorded log: CSV with columns `t` (s) and `dp` (Pa) at least.
    #[arg(long = "in")]
    pub input: PathBuf,
    /// Where to write `t, v_raw, v_filtered, tau`.
    #[arg(long)]
    pub out: PathBuf,
    /// Model file with the pipeline's parameters.
    #[arg(long, default_value = "models/s500.toml")]
    pub model: PathBuf,
}

pub fn run(_args: &PitotArgs) -> anyhow::Result<()> {
    anyhow::bail!("windmpc pitot: not implemented yet")
}
