//! The paper's experiments (Section V) on the simulator: scenarios, statistics, outputs.
//!
//! # What this module owns
//!
//! - [`fields`]: the wind fields of the scenarios (IEC turbulence, the fan gust), built once
//!   per realization and shared by every controller and boom (common random numbers);
//! - [`stats`]: per-run figures pooled into the numbers of the summary (lost runs counted,
//!   never averaged in);
//! - [`plot`]: PNG figures in the spirit of the paper's (plotters, embedded DejaVu Sans: no
//!   system font needed);
//! - [`output`]: `summary.json`, CSV traces and `report.md` writers;
//! - [`progress`]: how far the fields and runs are, drawn by the binary;
//! - one module per scenario: [`hover`], [`gust`], [`booms`], [`sweep`], [`rates`],
//!   [`outdoor`], [`ablation`], [`heading`];
//! - [`faults`]: each fault alone on the hover, and the fault table the hover's report gets
//!   with `--fault`;
//! - [`advise`]: `windmpc advise-boom`, the sweep of one vehicle and wind as a recommendation;
//! - [`shard`]: a scenario's runs split over machines (`--shard K/N`) and merged back
//!   (`windmpc sim merge`) into the same outputs as one run.
//!
//! # Contract (what scripts rely on)
//!
//! `DIR/summary.json` holds `scenario`, the inputs, and either `controllers` (an object keyed
//! by controller: `rmse_x`, `rmse_y`, `rmse_z`, `std_x`, `runs`, `lost`, ...) or `cells` (a
//! list: `controller`, `wind`, `boom`, `rate_limit_deg_s` where it applies, `std_x`, `rmse_x`,
//! `runs`, `lost`, ...). A figure over zero surviving runs is `null`. Nothing in it depends on
//! the wall clock or the thread count: the same seed gives a byte-identical file, and so do
//! the merged parts of a sharded run ([`shard`]).
pub mod ablation;
pub mod advise;
pub mod booms;
pub mod faults;
pub mod fields;
pub mod gust;
pub mod heading;
pub mod hover;
pub mod outdoor;
pub mod output;
pub mod plot;
pub mod progress;
pub mod rates;
pub mod shard;
pub mod stats;
pub mod sweep;

use crate::closed_loop::{self, ControllerKind, RunConfig, RunResult};
use rayon::prelude::*;
use std::path::PathBuf;
use windmpc_model::Model;

/// The settings every scenario shares (the common flags).
#[derive(Debug, Clone)]
pub struct Common {
    /// The model file, loaded.
    pub model: Model,
    /// Its path (recorded in the outputs).
    pub model_path: PathBuf,
    /// Runs (seeds) per setting (`None`: the scenario's default).
    pub runs: Option<usize>,
    /// The first seed; run `k` draws seed `seed + k`.
    pub seed: u64,
    /// The output folder.
    pub out: PathBuf,
    /// s of evaluation per run (`None`: the scenario's default).
    pub duration: Option<f64>,
    /// `None`: the scenario's default set.
    pub controllers: Option<Vec<ControllerKind>>,
    /// IEC field coherence models (`None`: the scenario's default).
    pub coherence: Option<Vec<crate::wind_field::Coherence>>,
    /// Whether the boom's centre-of-mass shift is left unbalanced.
    pub com_shift: bool,
    /// No progress and no progress events (`--quiet`).
    pub quiet: bool,
    /// Where the fields' and runs' progress goes (the binary's bar; hidden by default).
    pub progress: progress::Progress,
    /// The plant's effects beyond eq. (2) (`--physics`, `--without`, `--only`).
    pub physics: crate::plant::Physics,
    /// m, the height the IEC field takes as its hub height (`--height`; the paper's 2 m hover:
    /// its TurbSim hub height is not given).
    pub height: f64,
    /// deg, the mean wind off the boom in the hover scenarios (`--wind-dir`; 0: head-on).
    pub wind_dir_deg: f64,
    /// Heading control on for the MPCs in the hover scenarios (`--heading`).
    pub heading: bool,
    /// The pipeline's first stage for every run (`--estimator`; `None`: the model file's).
    pub estimator: Option<windmpc_model::WindEstimator>,
    /// Fly every job, one shard's, or none (a merge): see [`shard`].
    pub exec: shard::Exec,
    /// Faults injected into every run (`--fault`; [`crate::faults`]).
    pub faults: Vec<crate::faults::Fault>,
    /// Fly through the real PX4 (`--autopilot px4`); `None`: in process.
    pub autopilot: Option<std::sync::Arc<crate::px4::Px4Setup>>,
}

impl Common {
    /// A progress task of `len` items of `what` (nothing drawn under `--quiet`).
    pub fn progress(&self, what: &str, unit: &str, len: usize) -> progress::Task {
        if self.quiet { progress::Progress::hidden() } else { self.progress.clone() }.start(what, unit, len as u64)
    }

    /// `--runs`, or the scenario's `default`.
    pub fn runs_or(&self, default: usize) -> usize {
        self.runs.unwrap_or(default).max(1)
    }

    /// `--duration`, or the scenario's `default`.
    pub fn duration_or(&self, default: f64) -> f64 {
        self.duration.unwrap_or(default)
    }

    /// `--coherence`, or the scenario's `default`.
    pub fn coherence_or(&self, default: &[crate::wind_field::Coherence]) -> Vec<crate::wind_field::Coherence> {
        self.coherence.clone().unwrap_or_else(|| default.to_vec())
    }

    /// The controllers given, else `default` (through PX4: those of it that PX4 and `fly` fly).
    pub fn controllers_or(&self, default: &[ControllerKind]) -> Vec<ControllerKind> {
        self.controllers.clone().unwrap_or_else(|| match &self.autopilot {
            None => default.to_vec(),
            Some(_) => default.iter().copied().filter(|&c| crate::px4::run::flies(c)).collect(),
        })
    }

    /// The seed of run `r` (fields and sensor noise): one per run, shared by every controller,
    /// boom and wind of that run.
    pub fn run_seed(&self, r: usize) -> u64 {
        splitmix(self.seed.wrapping_mul(0x9e37_79b9).wrapping_add(r as u64))
    }

    /// The wind pipeline's first stage the runs fly (`--estimator`, else the model file's).
    pub fn estimator_name(&self) -> &'static str {
        match self.estimator.unwrap_or(self.model.pitot.estimator) {
            windmpc_model::WindEstimator::Ema => "ema",
            windmpc_model::WindEstimator::Kalman => "kalman",
        }
    }

    /// The boom of `length` m, with the scenario's centre-of-mass setting.
    pub fn boom(&self, length: f64) -> crate::BoomConfig {
        crate::BoomConfig { length, counterweighted: !self.com_shift }
    }
}

/// Builds every field in parallel (results in spec order).
pub fn build_fields(common: &Common, specs: &[fields::FieldSpec]) -> anyhow::Result<Vec<fields::BuiltField>> {
    let bar = common.progress("fields", "fields", specs.len());
    let built: anyhow::Result<Vec<fields::BuiltField>> = specs
        .par_iter()
        .map(|s| {
            let f = fields::build(s);
            bar.inc();
            f
        })
        .collect();
    built
}

/// One closed-loop run to do: which field (index into the scenario's fields) and how.
#[derive(Debug, Clone)]
pub struct Job {
    /// The index of the wind field it flies in.
    pub field: usize,
    /// The run's configuration.
    pub cfg: RunConfig,
}

/// The hover scenarios (`hover`, `outdoor`): every controller of `controllers` on each of `runs`
/// IEC class A fields at `mean` m/s (one realization per run, shared by every controller), after
/// `settle` s, with traces. Results in run-major, controller-minor order.
pub struct IecHover {
    /// m/s, the mean wind.
    pub mean: f64,
    /// The wind-evolution model.
    pub coherence: crate::wind_field::Coherence,
    /// m, the boom.
    pub boom: f64,
    /// Runs per controller.
    pub runs: usize,
    /// s, the evaluation window.
    pub duration: f64,
    /// s, flown before the window.
    pub settle: f64,
    /// Indoor or outdoor: the estimate and the pitot profile.
    pub site: closed_loop::Site,
}

/// Builds the fields of an [`IecHover`] and flies every controller on them.
pub fn run_iec_hover(
    common: &Common,
    h: &IecHover,
    controllers: &[ControllerKind],
    what: &str,
) -> anyhow::Result<Vec<RunResult>> {
    let specs: Vec<fields::FieldSpec> = (0..h.runs)
        .map(|r| fields::FieldSpec::Iec {
            mean: h.mean,
            coherence: h.coherence,
            seed: common.run_seed(r),
            duration: h.settle + h.duration + 2.0,
            height: common.height,
            uw: common.physics.uw_correlation,
            local: common.physics.local_advection,
        })
        .collect();
    let built = build_fields(common, &specs)?;
    let mut jobs = Vec::new();
    for r in 0..h.runs {
        for &c in controllers {
            let mut cfg = RunConfig::new(c, common.boom(h.boom), h.duration, common.run_seed(r), h.site);
            cfg.physics = common.physics;
            cfg.settle = h.settle;
            cfg.trace = true;
            cfg.wind_dir_deg = common.wind_dir_deg;
            cfg.heading = common.heading && c.is_mpc();
            cfg.faults = common.faults.clone();
            jobs.push(Job { field: r, cfg });
        }
    }
    run_jobs(common, &built, &jobs, what)
}

/// Runs every job in parallel (rayon) with a progress bar; results in job order. Under
/// [`shard::Exec::Shard`] it flies that shard's jobs and returns the [`shard::ShardDone`] error
/// carrying them; under [`shard::Exec::Merge`] it flies nothing and returns the parts' results.
pub fn run_jobs(
    common: &Common,
    fields: &[fields::BuiltField],
    jobs: &[Job],
    what: &str,
) -> anyhow::Result<Vec<RunResult>> {
    match &common.exec {
        shard::Exec::All => fly(common, fields, &jobs.iter().collect::<Vec<_>>(), what),
        shard::Exec::Merge(merged) => shard::replay(merged, &common.model, jobs),
        shard::Exec::Shard(meta) => {
            let mine: Vec<usize> = (0..jobs.len()).filter(|&i| meta.shard.owns(i)).collect();
            let flown = fly(common, fields, &mine.iter().map(|&i| &jobs[i]).collect::<Vec<_>>(), what)?;
            let fingerprint = shard::fingerprint(&common.model, jobs);
            Err(shard::done(meta, jobs.len(), fingerprint, mine.into_iter().zip(flown).collect()))
        }
    }
}

/// Flies `jobs` in parallel (rayon) with a progress bar; results in their order.
fn fly(common: &Common, fields: &[fields::BuiltField], jobs: &[&Job], what: &str) -> anyhow::Result<Vec<RunResult>> {
    if let Some(setup) = &common.autopilot {
        return crate::px4::run::run_jobs(common, setup, fields, jobs, what);
    }
    let bar = common.progress(what, "runs", jobs.len());
    let results: anyhow::Result<Vec<RunResult>> = jobs
        .par_iter()
        .map(|job| {
            let field = fields.get(job.field).ok_or_else(|| anyhow::anyhow!("job names field {}", job.field))?;
            let r = match common.estimator {
                None => closed_loop::run(&common.model, field.field.as_ref(), &job.cfg),
                Some(e) => {
                    let cfg = RunConfig { estimator: Some(e), ..job.cfg.clone() };
                    closed_loop::run(&common.model, field.field.as_ref(), &cfg)
                }
            };
            bar.inc();
            r
        })
        .collect();
    results
}

/// A 64-bit mix (splitmix64 finalizer): decorrelates consecutive seeds.
pub fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Parses `a:b:step` (inclusive) or a comma list into values.
pub fn parse_range(text: &str) -> Result<Vec<f64>, String> {
    let bad = |why: &str| format!("`{text}`: {why} (expected `start:end:step` or `a,b,c`)");
    if text.contains(':') {
        let parts: Vec<&str> = text.split(':').collect();
        if parts.len() != 3 {
            return Err(bad("three fields needed"));
        }
        let v: Vec<f64> =
            parts.iter().map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad("not a number"))?;
        let (a, b, s) = (v[0], v[1], v[2]);
        if !(s > 0.0 && a.is_finite() && b.is_finite() && b >= a) {
            return Err(bad("needs start <= end and step > 0"));
        }
        let n = ((b - a) / s + 1e-9).floor() as usize;
        if n > 10_000 {
            return Err(bad("too many values"));
        }
        Ok((0..=n).map(|i| a + i as f64 * s).map(|x| (x * 1e9).round() / 1e9).collect())
    } else {
        let v: Vec<f64> = text
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("not a number"))?;
        if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
            return Err(bad("empty or not finite"));
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_inclusive_and_lists() {
        assert_eq!(parse_range("0:2.5:0.25").unwrap().len(), 11);
        assert_eq!(parse_range("0:2.5:0.25").unwrap()[10], 2.5);
        assert_eq!(parse_range("2,4,7,10").unwrap(), vec![2.0, 4.0, 7.0, 10.0]);
        assert!(parse_range("1:0:0.5").is_err());
        assert!(parse_range("a,b").is_err());
    }
}
