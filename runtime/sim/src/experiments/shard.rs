//! Sweeps on a cluster: a scenario's runs split into N disjoint parts (`--shard K/N`), each
//! written as `DIR/part.json`, and the parts merged back into the one run (`windmpc sim merge`).
//!
//! # What this module owns
//!
//! - [`Shard`] (`K/N`, 1-based) and which jobs are its own ([`Shard::owns`]);
//! - [`Exec`], how [`run_jobs`](super::run_jobs) treats the jobs a scenario hands it: fly all
//!   (the default), fly one shard's and stop with [`ShardDone`], or fly none and return the
//!   merged parts' results;
//! - the part file's format ([`Part`]), reading it back, and the checks that refuse parts
//!   that do not belong together ([`merge`]).
//!
//! # How a shard and a merge stay one run
//!
//! A scenario builds its whole job list (every cell, controller and seed) and flies it with
//! one call of `run_jobs`. Shard `K/N` flies the jobs whose index `i` has `i % N == K - 1`
//! (round-robin, so the long booms, the lost runs and the controllers spread evenly over the
//! shards) and stops there: `run_jobs` returns the [`ShardDone`] error carrying the part, and
//! the scenario writes nothing else. The merge runs the scenario again with the same flags; its
//! `run_jobs` flies nothing and returns every part's results in job order, after checking that
//! the job list is the one the parts flew (a fingerprint of the model and every job's
//! configuration). Everything after `run_jobs` (pooling, `summary.json`, report, traces, plots)
//! is the unsharded code on the same numbers: `summary.json` is byte-identical to the unsharded
//! run's. Floats are stored as their bit patterns (hex), so nothing is lost in the round trip.
//! A shard still builds every wind field of the scenario (they are shared by many jobs and cost
//! a small fraction of the runs); the merge builds them again (the fan scenarios read their
//! onsets).
//!
//! # What a part carries, and what the merge refuses
//!
//! `part.json`: `format`, the simulator's `version` and the solver's model hash, `scenario`,
//! `args` (the command line without `--shard`, `--out`, `--quiet`: the merge runs it), `flags`
//! (those arguments as parsed: what parts are compared on), `seed`, `shard` (`k`, `n`), `grid`
//! (`jobs`, `fingerprint`), and `runs` (each job index with its result). The merge refuses, with
//! the folders named: a folder without a part; parts of different scenarios, flags, seeds,
//! builds or shard counts; a shard given twice; a missing shard; a part whose jobs are not its
//! shard's; and a job list that is not the parts' grid. Scenarios that fly more than one job
//! list (`ablation`: one per physics row) are refused at `--shard` by the command line.
use crate::closed_loop::{ControllerKind, Loss, RunResult, TraceRow};
use anyhow::Context;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The part file's format number.
pub const FORMAT: u64 = 1;
/// The part file in a shard's folder.
pub const PART_FILE: &str = "part.json";

/// The `K`-th of `N` disjoint parts of a scenario's jobs (`1 <= K <= N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This part, 1..=n.
    pub k: usize,
    /// The number of parts.
    pub n: usize,
}

impl Shard {
    /// Whether job `i` is this shard's.
    pub fn owns(self, i: usize) -> bool {
        i % self.n == self.k - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = |why: &str| format!("`{s}`: {why} (expected K/N with 1 <= K <= N, e.g. 2/8)");
        let (k, n) = s.split_once('/').ok_or_else(|| bad("no `/`"))?;
        let k: usize = k.trim().parse().map_err(|_| bad("K is not a whole number"))?;
        let n: usize = n.trim().parse().map_err(|_| bad("N is not a whole number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(bad("K out of range"));
        }
        Ok(Shard { k, n })
    }
}

/// Who the part is: what the command line knows (the simulator only adds the jobs).
#[derive(Debug, Clone, PartialEq)]
pub struct PartMeta {
    /// The scenario's name.
    pub scenario: String,
    /// The command line after `sim`, without `--shard`, `--out` and `--quiet`.
    pub args: Vec<String>,
    /// Those arguments as parsed (a canonical form: parts are compared on it).
    pub flags: String,
    /// The seed.
    pub seed: u64,
    /// Which part this is.
    pub shard: Shard,
}

/// How `run_jobs` treats a scenario's jobs.
#[derive(Clone, Default)]
pub enum Exec {
    /// Fly every job.
    #[default]
    All,
    /// Fly this shard's jobs and stop with [`ShardDone`].
    Shard(Box<PartMeta>),
    /// Fly nothing: the merged parts' results.
    Merge(Arc<Merged>),
}

impl std::fmt::Debug for Exec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exec::All => f.write_str("All"),
            Exec::Shard(m) => write!(f, "Shard({})", m.shard),
            Exec::Merge(m) => write!(f, "Merge({} parts, {} jobs)", m.parts.len(), m.results.len()),
        }
    }
}

/// One shard's runs: the error a shard's `run_jobs` stops the scenario with.
#[derive(Debug)]
pub struct ShardDone {
    /// The part as read.
    pub part: Part,
}

impl std::fmt::Display for ShardDone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "shard {} flew {} of {} runs", self.part.meta.shard, self.part.runs.len(), self.part.jobs)
    }
}

impl std::error::Error for ShardDone {}

/// A part: its metadata, the grid it belongs to, and its jobs' results.
#[derive(Debug, Clone)]
pub struct Part {
    /// What the part was flown with.
    pub meta: PartMeta,
    /// The binary's version.
    pub version: String,
    /// The hash of the model the solver was generated from.
    pub model_hash: String,
    /// Jobs in the whole grid.
    pub jobs: usize,
    /// A fingerprint of the model and every run's configuration.
    pub fingerprint: String,
    /// `(job index, result)`, in job order.
    pub runs: Vec<(usize, RunResult)>,
}

/// The parts of one run, checked, and their results in job order.
#[derive(Debug)]
pub struct Merged {
    /// What the parts were flown with.
    pub meta: PartMeta,
    /// The parts merged.
    pub parts: Vec<PathBuf>,
    /// The grid's fingerprint.
    pub fingerprint: String,
    /// Every run's result, in the unsharded run's order.
    pub results: Vec<RunResult>,
    /// Set once `run_jobs` has handed the results out (a second job list is refused).
    pub used: AtomicBool,
}

/// The fingerprint of a job list: FNV-1a over the model and every job's field and configuration.
pub fn fingerprint(model: &windmpc_model::Model, jobs: &[super::Job]) -> String {
    let mut text = format!("{model:?}\n");
    for j in jobs {
        text += &format!("{} {:?}\n", j.field, j.cfg);
    }
    format!("{:016x}", windmpc_model::fnv1a64(&text))
}

/// What `run_jobs` does under [`Exec::Shard`] once it has flown `runs`: the part, as an error.
pub fn done(meta: &PartMeta, jobs: usize, fingerprint: String, runs: Vec<(usize, RunResult)>) -> anyhow::Error {
    anyhow::Error::new(ShardDone {
        part: Part {
            meta: meta.clone(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            model_hash: mpc_generated::generated::MODEL_HASH.to_string(),
            jobs,
            fingerprint,
            runs,
        },
    })
}

/// What `run_jobs` returns under [`Exec::Merge`]: the parts' results, if `jobs` are their grid.
pub fn replay(merged: &Merged, model: &windmpc_model::Model, jobs: &[super::Job]) -> anyhow::Result<Vec<RunResult>> {
    anyhow::ensure!(
        !merged.used.swap(true, Ordering::SeqCst),
        "the parts hold one list of runs and the scenario flew a second: it cannot be merged"
    );
    let now = fingerprint(model, jobs);
    anyhow::ensure!(
        jobs.len() == merged.results.len() && now == merged.fingerprint,
        "the parts' grid ({} jobs, fingerprint {}) is not what their flags give here ({} jobs, fingerprint {}): \
         were they written with another model file or build?",
        merged.results.len(),
        merged.fingerprint,
        jobs.len(),
        now
    );
    Ok(merged.results.clone())
}

fn bits(x: f64) -> Value {
    Value::String(format!("{:016x}", x.to_bits()))
}

fn unbits(v: &Value) -> anyhow::Result<f64> {
    let s = v.as_str().ok_or_else(|| anyhow::anyhow!("a float is not a hex string: {v}"))?;
    Ok(f64::from_bits(u64::from_str_radix(s, 16).with_context(|| format!("a float is not 16 hex digits: {s}"))?))
}

fn bits3(x: &[f64; 3]) -> Value {
    Value::Array(x.iter().map(|&v| bits(v)).collect())
}

fn unbits3(v: &Value) -> anyhow::Result<[f64; 3]> {
    let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(|| anyhow::anyhow!("not 3 floats: {v}"))?;
    Ok([unbits(&a[0])?, unbits(&a[1])?, unbits(&a[2])?])
}

/// One result as JSON, floats as bit patterns (every field: a new one must be added here).
pub fn result_json(r: &RunResult) -> Value {
    let RunResult {
        controller,
        lost,
        rmse,
        std,
        mean,
        rmse_estimate,
        samples,
        fallbacks,
        degraded_previews,
        trace,
        faults,
        probe,
    } = r;
    let crate::pitot::ProbeExposure { readings, beyond, q, q_beyond } = probe;
    let crate::faults::FaultReport { pitot_samples, held_states, stale_states, reanchors, overruns, handed_over } =
        faults;
    let rows: Vec<Value> = trace
        .iter()
        .map(|row| {
            let TraceRow { t, position, euler, thrust, wind_vehicle, wind_probe, wind_filtered, preview0, tau } = row;
            let v = [
                *t,
                position[0],
                position[1],
                position[2],
                euler[0],
                euler[1],
                euler[2],
                *thrust,
                *wind_vehicle,
                *wind_probe,
                *wind_filtered,
                *preview0,
                *tau,
            ];
            Value::Array(v.iter().map(|&x| bits(x)).collect())
        })
        .collect();
    json!({
        "controller": controller.name(),
        "lost": lost.map(|l| json!({"t": bits(l.t), "reason": l.reason})),
        "rmse": bits3(rmse), "std": bits3(std), "mean": bits3(mean), "rmse_estimate": bits3(rmse_estimate),
        "samples": samples, "fallbacks": fallbacks, "degraded_previews": degraded_previews,
        "faults": {
            "pitot_samples": pitot_samples, "held_states": held_states, "stale_states": stale_states,
            "reanchors": reanchors, "overruns": overruns, "handed_over": handed_over.map(bits),
        },
        "probe": {"readings": readings, "beyond": beyond, "q": bits(*q), "q_beyond": bits(*q_beyond)},
        "trace": rows,
    })
}

/// The count `key` of a run's sub-table `table` (`faults`, `probe`).
fn sub_count(v: &Value, table: &str, key: &str) -> anyhow::Result<usize> {
    let n = v.get(key).and_then(Value::as_u64).ok_or_else(|| anyhow::anyhow!("`{table}.{key}` is not a count"))?;
    Ok(usize::try_from(n)?)
}

/// A result back from [`result_json`].
pub fn result_from_json(v: &Value) -> anyhow::Result<RunResult> {
    let field = |k: &str| v.get(k).ok_or_else(|| anyhow::anyhow!("a run has no `{k}`"));
    let count = |k: &str| -> anyhow::Result<usize> {
        let n = field(k)?.as_u64().ok_or_else(|| anyhow::anyhow!("`{k}` is not a count"))?;
        Ok(usize::try_from(n)?)
    };
    let name = field("controller")?.as_str().ok_or_else(|| anyhow::anyhow!("`controller` is not a name"))?;
    let controller: ControllerKind = name.parse().map_err(|e: String| anyhow::anyhow!(e))?;
    let lost = match field("lost")? {
        Value::Null => None,
        l => {
            let reason = l["reason"].as_str().ok_or_else(|| anyhow::anyhow!("a loss has no reason"))?;
            // `Loss::reason` is a `&'static str`: the merge reads each part once per process.
            Some(Loss { t: unbits(&l["t"])?, reason: Box::leak(reason.to_string().into_boxed_str()) })
        }
    };
    let mut trace = Vec::new();
    for row in field("trace")?.as_array().ok_or_else(|| anyhow::anyhow!("`trace` is not a list"))? {
        let x: Vec<f64> = row
            .as_array()
            .filter(|a| a.len() == 13)
            .ok_or_else(|| anyhow::anyhow!("a trace row is not 13 floats"))?
            .iter()
            .map(unbits)
            .collect::<anyhow::Result<_>>()?;
        trace.push(TraceRow {
            t: x[0],
            position: [x[1], x[2], x[3]],
            euler: [x[4], x[5], x[6]],
            thrust: x[7],
            wind_vehicle: x[8],
            wind_probe: x[9],
            wind_filtered: x[10],
            preview0: x[11],
            tau: x[12],
        });
    }
    Ok(RunResult {
        controller,
        lost,
        rmse: unbits3(field("rmse")?)?,
        std: unbits3(field("std")?)?,
        mean: unbits3(field("mean")?)?,
        rmse_estimate: unbits3(field("rmse_estimate")?)?,
        samples: count("samples")?,
        fallbacks: count("fallbacks")?,
        degraded_previews: count("degraded_previews")?,
        probe: {
            let p = field("probe")?;
            let n = |k: &str| sub_count(p, "probe", k);
            crate::pitot::ProbeExposure {
                readings: n("readings")?,
                beyond: n("beyond")?,
                q: unbits(&p["q"])?,
                q_beyond: unbits(&p["q_beyond"])?,
            }
        },
        faults: {
            let f = field("faults")?;
            let n = |k: &str| sub_count(f, "faults", k);
            crate::faults::FaultReport {
                pitot_samples: n("pitot_samples")?,
                held_states: n("held_states")?,
                stale_states: n("stale_states")?,
                reanchors: n("reanchors")?,
                overruns: n("overruns")?,
                handed_over: match f.get("handed_over") {
                    None | Some(Value::Null) => None,
                    Some(t) => Some(unbits(t)?),
                },
            }
        },
        trace,
    })
}

impl Part {
    /// Writes `dir/part.json` (compact: a part can hold many traces).
    pub fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        super::output::ensure_dir(dir)?;
        let path = dir.join(PART_FILE);
        let runs: Vec<Value> = self.runs.iter().map(|(i, r)| json!({"job": i, "result": result_json(r)})).collect();
        let v = json!({
            "format": FORMAT,
            "version": self.version,
            "model_hash": self.model_hash,
            "scenario": self.meta.scenario,
            "args": self.meta.args,
            "flags": self.meta.flags,
            "seed": self.meta.seed,
            "shard": {"k": self.meta.shard.k, "n": self.meta.shard.n},
            "grid": {"jobs": self.jobs, "fingerprint": self.fingerprint},
            "runs": runs,
        });
        std::fs::write(&path, serde_json::to_string(&v)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }

    /// Reads a part from `path`: a folder holding `part.json`, or the file itself.
    pub fn read(path: &Path) -> anyhow::Result<(PathBuf, Part)> {
        let file = if path.is_dir() { path.join(PART_FILE) } else { path.to_path_buf() };
        let text = std::fs::read_to_string(&file).with_context(|| {
            format!(
                "{}: no part here (`windmpc sim SCENARIO --shard K/N --out DIR` writes DIR/{PART_FILE})",
                file.display()
            )
        })?;
        let v: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", file.display()))?;
        let part = Part::from_json(&v).with_context(|| format!("{}: not a windmpc part", file.display()))?;
        Ok((file, part))
    }

    fn from_json(v: &Value) -> anyhow::Result<Part> {
        let field = |k: &str| v.get(k).ok_or_else(|| anyhow::anyhow!("no `{k}`"));
        let text = |k: &str| -> anyhow::Result<String> {
            Ok(field(k)?.as_str().ok_or_else(|| anyhow::anyhow!("`{k}` is not text"))?.to_string())
        };
        let num = |x: &Value, k: &str| -> anyhow::Result<u64> {
            x.get(k).and_then(Value::as_u64).ok_or_else(|| anyhow::anyhow!("`{k}` is not a whole number"))
        };
        let format = num(v, "format")?;
        anyhow::ensure!(format == FORMAT, "part format {format}, this build reads {FORMAT}");
        let shard = field("shard")?;
        let grid = field("grid")?;
        let args = field("args")?
            .as_array()
            .ok_or_else(|| anyhow::anyhow!("`args` is not a list"))?
            .iter()
            .map(|a| a.as_str().map(str::to_string).ok_or_else(|| anyhow::anyhow!("`args` holds a non-text value")))
            .collect::<anyhow::Result<Vec<String>>>()?;
        let mut runs = Vec::new();
        for r in field("runs")?.as_array().ok_or_else(|| anyhow::anyhow!("`runs` is not a list"))? {
            let job = usize::try_from(num(r, "job")?)?;
            runs.push((job, result_from_json(&r["result"]).with_context(|| format!("job {job}"))?));
        }
        Ok(Part {
            meta: PartMeta {
                scenario: text("scenario")?,
                args,
                flags: text("flags")?,
                seed: num(v, "seed")?,
                shard: Shard { k: usize::try_from(num(shard, "k")?)?, n: usize::try_from(num(shard, "n")?)? },
            },
            version: text("version")?,
            model_hash: text("model_hash")?,
            jobs: usize::try_from(num(grid, "jobs")?)?,
            fingerprint: grid.get("fingerprint").and_then(Value::as_str).unwrap_or_default().to_string(),
            runs,
        })
    }
}

/// Reads and checks the parts at `paths` (folders or `part.json` files): one scenario, flags,
/// seed, build and grid; every shard `1..=N` exactly once; each holding exactly its shard's jobs.
pub fn merge(paths: &[PathBuf]) -> anyhow::Result<Merged> {
    anyhow::ensure!(!paths.is_empty(), "no part to merge");
    let mut parts: Vec<(PathBuf, Part)> = Vec::new();
    for p in paths {
        parts.push(Part::read(p)?);
    }
    let (first_path, first) = &parts[0];
    for (path, p) in &parts[1..] {
        let differ = |what: &str, a: &dyn std::fmt::Display, b: &dyn std::fmt::Display| {
            anyhow::anyhow!(
                "{} and {} are not parts of one run: their {what} differ ({a} against {b})",
                first_path.display(),
                path.display()
            )
        };
        let (a, b) = (&first.meta, &p.meta);
        if a.scenario != b.scenario {
            return Err(differ("scenarios", &a.scenario, &b.scenario));
        }
        if a.seed != b.seed {
            return Err(differ("seeds", &a.seed, &b.seed));
        }
        if a.flags != b.flags {
            return Err(differ("flags", &format!("`{}`", a.args.join(" ")), &format!("`{}`", b.args.join(" "))));
        }
        if (&first.version, &first.model_hash) != (&p.version, &p.model_hash) {
            return Err(differ(
                "builds (version, solver model)",
                &format!("{} {}", first.version, first.model_hash),
                &format!("{} {}", p.version, p.model_hash),
            ));
        }
        if a.shard.n != b.shard.n {
            return Err(differ("shard counts", &a.shard, &b.shard));
        }
        if (first.jobs, &first.fingerprint) != (p.jobs, &p.fingerprint) {
            return Err(differ(
                "grids (jobs, fingerprint)",
                &format!("{} {}", first.jobs, first.fingerprint),
                &format!("{} {}", p.jobs, p.fingerprint),
            ));
        }
    }
    let n = first.meta.shard.n;
    let mut by_k: Vec<Option<&PathBuf>> = vec![None; n];
    for (path, p) in &parts {
        let k = p.meta.shard.k;
        anyhow::ensure!((1..=n).contains(&k), "{}: shard {} is out of range", path.display(), p.meta.shard);
        if let Some(other) = by_k[k - 1] {
            anyhow::bail!("shard {k}/{n} is given twice: {} and {}", other.display(), path.display());
        }
        by_k[k - 1] = Some(path);
        let want: Vec<usize> = (0..p.jobs).filter(|&i| p.meta.shard.owns(i)).collect();
        let have: Vec<usize> = p.runs.iter().map(|(i, _)| *i).collect();
        anyhow::ensure!(
            have == want,
            "{}: shard {} should hold jobs {:?} of {} and holds {:?}",
            path.display(),
            p.meta.shard,
            want,
            p.jobs,
            have
        );
    }
    let missing: Vec<String> =
        by_k.iter().enumerate().filter(|(_, p)| p.is_none()).map(|(k, _)| format!("{}/{n}", k + 1)).collect();
    anyhow::ensure!(
        missing.is_empty(),
        "shard{} {} missing (given: {})",
        if missing.len() > 1 { "s" } else { "" },
        missing.join(", "),
        parts
            .iter()
            .map(|(path, p)| format!("{} from {}", p.meta.shard, path.display()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let jobs = first.jobs;
    let meta = first.meta.clone();
    let fingerprint = first.fingerprint.clone();
    let mut slots: Vec<Option<RunResult>> = vec![None; jobs];
    let mut files = Vec::new();
    for (path, p) in parts {
        for (i, r) in p.runs {
            slots[i] = Some(r);
        }
        files.push(path);
    }
    let results = slots.into_iter().collect::<Option<Vec<RunResult>>>().context("a job is in no part")?;
    Ok(Merged { meta, parts: files, fingerprint, results, used: AtomicBool::new(false) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_the_jobs_disjointly() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { k: 2, n: 3 }));
        for bad in ["0/3", "4/3", "1/0", "3", "a/b", "-1/2"] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains(bad), "{e}");
        }
        let n = 3;
        for i in 0..20 {
            let owners: Vec<usize> = (1..=n).filter(|&k| Shard { k, n }.owns(i)).collect();
            assert_eq!(owners.len(), 1, "job {i}: {owners:?}");
        }
    }

    #[test]
    fn a_result_survives_the_part_file_to_the_bit() {
        let r = RunResult {
            controller: ControllerKind::Aware,
            lost: Some(Loss { t: 12.345_678_901_234_567, reason: "tilted beyond 60 deg" }),
            rmse: [0.1 + 0.2, f64::NAN, -0.0],
            std: [1e-300, f64::INFINITY, 5e-324],
            mean: [std::f64::consts::PI, -1.5, 0.0],
            rmse_estimate: [0.123_456_789_012_345_67, 2.0, 3.0],
            samples: 900,
            fallbacks: 2,
            degraded_previews: 1,
            faults: crate::faults::FaultReport {
                pitot_samples: 3,
                held_states: 4,
                stale_states: 5,
                reanchors: 1,
                overruns: 2,
                handed_over: Some(20.125),
            },
            probe: crate::pitot::ProbeExposure { readings: 10, beyond: 3, q: 0.1 + 0.2, q_beyond: 1e-17 },
            trace: vec![TraceRow {
                t: 0.1,
                position: [1.0 / 3.0, 2.0, 3.0],
                euler: [0.01, -0.02, 0.03],
                thrust: 0.58,
                wind_vehicle: 4.1,
                wind_probe: 4.2,
                wind_filtered: 4.3,
                preview0: 4.4,
                tau: 0.25,
            }],
        };
        let text = serde_json::to_string(&result_json(&r)).unwrap();
        let back = result_from_json(&serde_json::from_str(&text).unwrap()).unwrap();
        // NaN != NaN: compare the bits through the JSON again.
        assert_eq!(text, serde_json::to_string(&result_json(&back)).unwrap());
        assert_eq!(back.rmse[0].to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(back.lost.unwrap().reason, "tilted beyond 60 deg");
        assert_eq!(back.trace, r.trace);
    }
}
