//! `advise-boom`: the boom sweep of one vehicle at one mean wind turned into a recommendation.
//!
//! # What this module owns
//!
//! The analysis behind `windmpc advise-boom`: it flies [`sweep::grid`] (the `aware` controller
//! over the booms, one IEC class A field per coherence model and seed, shared by every boom) and
//! the vehicle without a probe (`unaware`, no boom) on the same fields, then per coherence model:
//!
//! - **the recommendation**: the boom of the lowest mean `std_x` among the booms that lost no
//!   run ([`sweep::optimum`], the `sweep` scenario's optimum);
//! - **its uncertainty across seeds**: a bootstrap over the seeds ([`BOOTSTRAP_RESAMPLES`]
//!   resamples with replacement, the argmin of each resample's mean curve): the standard deviation
//!   of those argmins (`uncertainty_m`), their 5-95 % interval and the share that picked the
//!   recommendation; beside it each seed's own argmin. With few seeds the bootstrap understates
//!   the spread (it can only reshuffle the seeds it has): `--full` flies ten;
//! - **whether any boom beats none**: the recommended boom against the vehicle without a probe,
//!   paired over seeds (common random numbers): `boom_helps` is true only for a boom longer than
//!   0 m whose mean `std_x` is below the no-probe vehicle's; `significant` when that paired gain
//!   exceeds twice its standard error. The gain over the curve's 0 m point (the probe at the
//!   vehicle: the wind now, held over the horizon) is reported beside it.
//!
//! The primary answer is the one under the simulator's default coherence model
//! ([`Coherence::default`]) when it was flown, else the first flown; the others show how the
//! answer moves with the wind-evolution model. Outputs: `DIR/advice.json` (the answer, every
//! curve, the inputs) and `DIR/advice.png` (one panel per coherence model). Nothing depends on
//! the wall clock or the thread count: the same seed gives a byte-identical `advice.json`.
use super::output::{ensure_dir, write_summary_as};
use super::plot::{Line, Panel, draw};
use super::stats::fmt_m;
use super::sweep::{self, Cell};
use super::{Common, splitmix};
use crate::closed_loop::ControllerKind;
use crate::wind_field::Coherence;
use serde_json::json;

/// Bootstrap resamples of the seeds.
pub const BOOTSTRAP_RESAMPLES: usize = 1000;
/// s of settling before the evaluation window (as `sweep`).
pub const SETTLE: f64 = 5.0;

/// What to fly.
#[derive(Debug, Clone)]
pub struct AdviceConfig {
    /// m/s, the mean wind.
    pub wind: f64,
    /// m, the boom lengths of the curve.
    pub booms: Vec<f64>,
    /// Seeds per boom.
    pub runs: usize,
    /// s evaluated per run (after [`SETTLE`]).
    pub duration: f64,
    /// The wind-evolution models to fly.
    pub coherences: Vec<Coherence>,
    /// Whether the full grid was asked for (recorded in the inputs).
    pub full: bool,
}

/// The answer under one coherence model.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The wind-evolution model of this answer.
    pub coherence: Coherence,
    /// m, one of the grid's booms (`None`: every boom lost a run).
    pub boom: Option<f64>,
    /// m, the standard deviation of the bootstrap argmins.
    pub uncertainty: Option<f64>,
    /// m, the bootstrap argmins' 5 and 95 % quantiles.
    pub interval: Option<(f64, f64)>,
    /// Share of the resamples whose argmin is `boom`.
    pub share: Option<f64>,
    /// m, each seed's own argmin (`None`: that seed was lost at every eligible boom).
    pub per_seed: Vec<Option<f64>>,
    /// m, mean `std_x` at `boom` and without a probe.
    pub std_x: Option<f64>,
    /// m, the std of the x error of the vehicle without a probe.
    pub std_x_no_probe: Option<f64>,
    /// m, mean over seeds of `std_x(boom) - std_x(no probe)` (negative: the boom helps) and its
    /// standard error.
    pub paired_gain: Option<(f64, f64)>,
    /// m, the same against the curve's 0 m boom (the probe at the vehicle), if flown.
    pub gain_over_zero: Option<(f64, f64)>,
    /// Whether a boom longer than 0 m beats no probe.
    pub boom_helps: bool,
    /// Whether that gain is beyond two standard errors.
    pub significant: bool,
    /// The answer in words.
    pub verdict: String,
}

/// The per-seed `std_x` of a cell (`None` for a lost run).
fn per_seed(cell: &Cell) -> Vec<Option<f64>> {
    cell.per_run.iter().map(|r| if r.lost.is_some() { None } else { Some(r.std[0]) }).collect()
}

/// The argmin boom of the mean over `seeds` of each eligible curve (ties: the shorter boom).
fn argmin_of(booms: &[f64], curves: &[Vec<Option<f64>>], seeds: &[usize]) -> Option<f64> {
    let mut best: Option<(f64, f64)> = None;
    for (b, curve) in booms.iter().zip(curves) {
        let v: Vec<f64> = seeds.iter().filter_map(|&r| curve.get(r).copied().flatten()).collect();
        if v.is_empty() {
            continue;
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        if best.is_none_or(|(_, bm)| m < bm) {
            best = Some((*b, m));
        }
    }
    best.map(|(b, _)| b)
}

/// Mean over seeds of `std_x(a) - std_x(b)` (both runs kept) and its standard error.
fn paired(a: &Cell, b: &Cell) -> Option<(f64, f64)> {
    let d: Vec<f64> = per_seed(a).iter().zip(&per_seed(b)).filter_map(|(x, y)| Some((*x)? - (*y)?)).collect();
    (!d.is_empty()).then(|| {
        let (m, sd) = mean_sd(&d);
        (m, sd / (d.len() as f64).sqrt())
    })
}

/// The `q` quantile of sorted values (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, sd)
}

/// The answer of one coherence model from its curve (cells in boom order) and its no-probe cell.
pub fn answer(coherence: Coherence, curve: &[&Cell], none: &Cell, seed: u64) -> Answer {
    let eligible: Vec<&Cell> = curve.iter().copied().filter(|c| c.stats.lost == 0 && c.stats.std_x.is_some()).collect();
    let booms: Vec<f64> = eligible.iter().map(|c| c.boom).collect();
    let curves: Vec<Vec<Option<f64>>> = eligible.iter().map(|c| per_seed(c)).collect();
    let runs = curves.first().map_or(0, Vec::len);
    let best = sweep::optimum(curve.iter().copied());
    let per_seed_argmin: Vec<Option<f64>> = (0..runs).map(|r| argmin_of(&booms, &curves, &[r])).collect();
    let (mut uncertainty, mut interval, mut share) = (None, None, None);
    if let (Some(best), true) = (best, runs > 0) {
        let mut picks: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
            .filter_map(|i| {
                let seeds: Vec<usize> = (0..runs)
                    .map(|j| {
                        (splitmix(seed ^ ((i * runs + j) as u64).wrapping_mul(0x2545_f491)) % runs as u64) as usize
                    })
                    .collect();
                argmin_of(&booms, &curves, &seeds)
            })
            .collect();
        picks.sort_by(f64::total_cmp);
        if !picks.is_empty() {
            uncertainty = Some(mean_sd(&picks).1);
            interval = Some((quantile(&picks, 0.05), quantile(&picks, 0.95)));
            share = Some(picks.iter().filter(|&&p| p == best.boom).count() as f64 / picks.len() as f64);
        }
    }
    let paired_gain = best.and_then(|b| paired(b, none));
    let gain_over_zero = best.and_then(|b| curve.iter().find(|c| c.boom == 0.0).and_then(|z| paired(b, z)));
    let std_x = best.and_then(|b| b.stats.std_x);
    let std_x_no_probe = if none.stats.lost == 0 { none.stats.std_x } else { None };
    let beats = match (std_x, std_x_no_probe) {
        (Some(a), Some(n)) => a < n,
        // The vehicle without a probe lost a run and the boom did not.
        (Some(_), None) => true,
        _ => false,
    };
    let boom_helps = best.is_some_and(|b| b.boom > 0.0) && beats;
    let significant = boom_helps
        && (std_x_no_probe.is_none() || paired_gain.is_some_and(|(m, se)| m < 0.0 && -m > 2.0 * se && se > 0.0));
    let verdict = match best {
        None => "every boom lost a run: no recommendation (the vehicle does not hold this wind with any boom flown)"
            .to_string(),
        Some(b) if boom_helps => {
            let against = match (std_x_no_probe, paired_gain) {
                (Some(n), Some((m, se))) => format!(
                    "against {} m without a probe ({:.0} % lower; paired over seeds {:+.4} +- {:.4} m{})",
                    fmt_m(Some(n)),
                    100.0 * (n - b.stats.std_x.unwrap_or(n)) / n,
                    m,
                    se,
                    if significant { "" } else { ", within the seeds' noise: fly more seeds (--full)" }
                ),
                _ => "; without a probe the vehicle lost a run".to_string(),
            };
            let zero = gain_over_zero.map_or(String::new(), |(m, se)| {
                format!("; against the probe at the vehicle (0 m boom) {m:+.4} +- {se:.4} m")
            });
            format!("a {:.2} m boom: std_x {} m {against}{zero}", b.boom, fmt_m(b.stats.std_x))
        }
        Some(b) => format!(
            "no boom beats none: the best curve point is {:.2} m at std_x {} m, without a probe {} m",
            b.boom,
            fmt_m(b.stats.std_x),
            fmt_m(std_x_no_probe)
        ),
    };
    Answer {
        coherence,
        boom: best.map(|b| b.boom),
        uncertainty,
        interval,
        share,
        per_seed: per_seed_argmin,
        std_x,
        std_x_no_probe,
        paired_gain,
        gain_over_zero,
        boom_helps,
        significant,
        verdict,
    }
}

impl Answer {
    /// The answer as `advice.json`'s `by_coherence` entry.
    pub fn json(&self, curve: &[&Cell], none: &Cell) -> serde_json::Value {
        json!({
            "coherence": self.coherence.name(),
            "recommended_boom_m": self.boom,
            "uncertainty_m": self.uncertainty,
            "interval_90_m": self.interval.map(|(a, b)| [a, b]),
            "share_of_resamples": self.share,
            "per_seed_argmin_m": self.per_seed,
            "std_x_m": self.std_x,
            "no_probe_std_x_m": self.std_x_no_probe,
            "no_probe_lost": none.stats.lost,
            "paired_gain_m": self.paired_gain.map(|g| g.0),
            "paired_gain_se_m": self.paired_gain.map(|g| g.1),
            "gain_over_0m_m": self.gain_over_zero.map(|g| g.0),
            "gain_over_0m_se_m": self.gain_over_zero.map(|g| g.1),
            "boom_helps": self.boom_helps,
            "significant": self.significant,
            "verdict": self.verdict,
            "curve": curve.iter().map(|c| json!({
                "boom_m": c.boom, "std_x_m": c.stats.std_x, "std_x_sd_m": c.stats.std_x_sd,
                "rmse_x_m": c.stats.rmse_x, "runs": c.stats.runs, "lost": c.stats.lost,
            })).collect::<Vec<_>>(),
        })
    }
}

/// The primary answer's coherence: the simulator's default if flown, else the first.
pub fn primary(coherences: &[Coherence]) -> Option<Coherence> {
    coherences.iter().copied().find(|&c| c == Coherence::default()).or_else(|| coherences.first().copied())
}

/// Flies the curve and the no-probe vehicle, writes `advice.json` and `advice.png`, returns the
/// table printed on stdout and the JSON written.
pub fn run(common: &Common, cfg: &AdviceConfig) -> anyhow::Result<(String, serde_json::Value)> {
    anyhow::ensure!(!cfg.booms.is_empty(), "no boom length to fly");
    anyhow::ensure!(!cfg.coherences.is_empty(), "no coherence model to fly");
    let (winds, limits) = ([cfg.wind], [None]);
    let curve = sweep::grid(
        common,
        &cfg.coherences,
        &winds,
        &limits,
        &cfg.booms,
        &[ControllerKind::Aware],
        cfg.runs,
        cfg.duration,
        "booms",
    )?;
    let none = sweep::grid(
        common,
        &cfg.coherences,
        &winds,
        &limits,
        &[0.0],
        &[ControllerKind::Unaware],
        cfg.runs,
        cfg.duration,
        "no probe",
    )?;
    ensure_dir(&common.out)?;
    let mut table = format!(
        "advise-boom: {} m/s mean wind, IEC class A, {} seeds x {:.0} s per boom; std_x (m), `L` = a run was lost\n{:<11} {:>8}",
        cfg.wind, cfg.runs, cfg.duration, "coherence", "no probe"
    );
    for b in &cfg.booms {
        table += &format!(" {b:>7.2}");
    }
    table += "  recommended (bootstrap sd, 90 %)\n";
    let mut by_coherence = Vec::new();
    let mut answers = Vec::new();
    let mut panels = Vec::new();
    for &coh in &cfg.coherences {
        let row: Vec<&Cell> = curve.iter().filter(|c| c.coherence == coh).collect();
        let none = none.iter().find(|c| c.coherence == coh).ok_or_else(|| anyhow::anyhow!("no no-probe cell"))?;
        let a = answer(coh, &row, none, common.seed);
        let mark = |c: &Cell| if c.stats.lost > 0 { "L" } else { " " };
        table += &format!("{:<11} {:>7}{}", coh.name(), fmt_m(none.stats.std_x).trim_start_matches('0'), mark(none));
        for c in &row {
            table += &format!(" {:>6}{}", fmt_m(c.stats.std_x).trim_start_matches('0'), mark(c));
        }
        table += &match (a.boom, a.uncertainty, a.interval) {
            (Some(b), Some(u), Some((lo, hi))) => format!("  {b:.2} m ({u:.2}, {lo:.2}-{hi:.2})\n"),
            _ => "  none\n".to_string(),
        };
        let mut line = Line { label: format!("aware, {} m/s (mean, one sd over seeds)", cfg.wind), ..Line::default() };
        for c in &row {
            if let (Some(m), Some(sd)) = (c.stats.std_x, c.stats.std_x_sd) {
                line.points.push((c.boom, m));
                line.band.push((c.boom, m - sd, m + sd));
                if c.stats.lost > 0 {
                    line.marks.push((c.boom, m));
                }
            }
        }
        let (lo, hi) =
            (cfg.booms.iter().copied().fold(f64::INFINITY, f64::min), cfg.booms.iter().copied().fold(0.0, f64::max));
        let mut lines = vec![line];
        if let Some(n) = none.stats.std_x {
            lines.push(Line {
                label: "no probe (unaware, no boom)".into(),
                points: vec![(lo, n), (hi, n)],
                ..Line::default()
            });
        }
        if let (Some(b), Some(s)) = (a.boom, a.std_x) {
            lines.push(Line {
                label: format!("recommended {b:.2} m (bootstrap sd {:.2} m)", a.uncertainty.unwrap_or(0.0)),
                marks: vec![(b, s)],
                ..Line::default()
            });
        }
        panels.push(Panel {
            title: format!(
                "std of the x error against boom length, {} coherence; x on the curve = a lost run",
                coh.name()
            ),
            x_label: "boom length [m]".into(),
            y_label: "std x error [m]".into(),
            lines,
        });
        by_coherence.push(a.json(&row, none));
        answers.push(a);
    }
    draw(&common.out.join("advice.png"), &panels)?;
    let main = primary(&cfg.coherences).and_then(|p| answers.iter().find(|a| a.coherence == p));
    let recommended: Vec<f64> = answers.iter().filter_map(|a| a.boom).collect();
    let moves = if recommended.is_empty() {
        "no coherence model gave a recommendation".to_string()
    } else {
        let (lo, hi) = (
            recommended.iter().copied().fold(f64::INFINITY, f64::min),
            recommended.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let each: Vec<String> = answers
            .iter()
            .map(|a| format!("{} {}", a.coherence.name(), a.boom.map_or("none".into(), |b| format!("{b:.2} m"))))
            .collect();
        format!("{}: from {lo:.2} to {hi:.2} m across the wind-evolution models", each.join(", "))
    };
    let advice = json!({
        "tool": "advise-boom",
        "inputs": {
            "model": common.model_path.display().to_string(), "wind_m_s": cfg.wind, "booms_m": cfg.booms,
            "runs": cfg.runs, "seed": common.seed, "duration_s": cfg.duration, "settle_s": SETTLE, "full": cfg.full,
            "coherence": cfg.coherences.iter().map(|c| c.name()).collect::<Vec<_>>(),
            "physics": common.physics.on(), "estimator": common.estimator_name(), "iec_height_m": common.height, "com_shift": common.com_shift,
            "turbulence": "IEC 61400-1 class A (NTM, Kaimal)",
            "curve_controller": ControllerKind::Aware.name(), "no_probe_controller": ControllerKind::Unaware.name(),
            "uncertainty": format!("standard deviation of the argmin boom over {BOOTSTRAP_RESAMPLES} bootstrap resamples of the seeds"),
            "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
        },
        "primary_coherence": main.map(|a| a.coherence.name()),
        "recommended_boom_m": main.and_then(|a| a.boom),
        "uncertainty_m": main.and_then(|a| a.uncertainty),
        "boom_helps": main.is_some_and(|a| a.boom_helps),
        "verdict": main.map(|a| a.verdict.clone()),
        "moves_with_coherence": moves,
        "by_coherence": by_coherence,
    });
    write_summary_as(&common.out.join("advice.json"), &advice)?;
    if let Some(a) = main {
        table += &format!("\n{} ({} coherence)\n", a.verdict, a.coherence.name());
    }
    table += &format!("with the wind-evolution model: {moves}\n");
    Ok((table, advice))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmin_takes_the_lowest_mean_and_skips_lost_seeds() {
        let booms = [0.0, 0.5, 1.0];
        let curves = vec![vec![Some(3.0), Some(3.0)], vec![Some(1.0), Some(4.0)], vec![Some(2.0), None]];
        assert_eq!(argmin_of(&booms, &curves, &[0]), Some(0.5));
        // Seed 1: boom 1.0 lost, 0.0 (3.0) beats 0.5 (4.0).
        assert_eq!(argmin_of(&booms, &curves, &[1]), Some(0.0));
        // Means: 3.0, 2.5, 2.0 (only seed 0 at 1.0).
        assert_eq!(argmin_of(&booms, &curves, &[0, 1]), Some(1.0));
        assert_eq!(argmin_of(&booms, &[vec![None], vec![None], vec![None]], &[0]), None);
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let v = [0.0, 0.25, 0.5, 0.75, 1.0];
        assert_eq!(quantile(&v, 0.05), 0.0);
        assert_eq!(quantile(&v, 0.95), 1.0);
        assert_eq!(quantile(&v, 0.5), 0.5);
    }

    /// A cell of the curve whose seeds measured `std_x` (`None`: lost).
    fn cell(controller: ControllerKind, boom: f64, seeds: &[Option<f64>]) -> Cell {
        use crate::closed_loop::{Loss, RunResult};
        let per_run: Vec<RunResult> = seeds
            .iter()
            .map(|s| RunResult {
                controller,
                lost: if s.is_none() { Some(Loss { t: 1.0, reason: "left the 3 m box" }) } else { None },
                rmse: [s.unwrap_or(0.0); 3],
                std: [s.unwrap_or(0.0); 3],
                mean: [0.0; 3],
                rmse_estimate: [0.0; 3],
                samples: 1,
                fallbacks: 0,
                degraded_previews: 0,
                trace: Vec::new(),
                faults: Default::default(),
                probe: Default::default(),
            })
            .collect();
        Cell {
            controller,
            coherence: Coherence::Taylor,
            wind: 4.0,
            boom,
            rate_limit_deg_s: None,
            stats: super::super::stats::pool(&per_run),
            per_run,
        }
    }

    #[test]
    fn a_boom_that_beats_the_bare_vehicle_is_recommended_with_its_spread() {
        let curve = [
            cell(ControllerKind::Aware, 0.0, &[Some(0.05), Some(0.05), Some(0.05)]),
            cell(ControllerKind::Aware, 1.0, &[Some(0.02), Some(0.03), Some(0.09)]),
            cell(ControllerKind::Aware, 2.0, &[Some(0.01), None, Some(0.01)]),
        ];
        let none = cell(ControllerKind::Unaware, 0.0, &[Some(0.06), Some(0.06), Some(0.07)]);
        let a = answer(Coherence::Taylor, &curve.iter().collect::<Vec<_>>(), &none, 7);
        // 2.0 m lost a run: not eligible; 1.0 m has the lowest mean (0.0467 < 0.05).
        assert_eq!(a.boom, Some(1.0));
        assert!(a.boom_helps, "{}", a.verdict);
        // Seed 2 alone prefers 0 m (0.05 < 0.09): the per-seed argmins disagree, and the resamples
        // with two or three draws of seed 2 (7 in 27) pick 0 m.
        assert_eq!(a.per_seed, vec![Some(1.0), Some(1.0), Some(0.0)]);
        let u = a.uncertainty.unwrap();
        assert!(u.is_finite() && u > 0.0, "{u}");
        let (lo, hi) = a.interval.unwrap();
        assert!(lo == 0.0 && hi == 1.0, "{lo} {hi}");
        let share = a.share.unwrap();
        assert!((share - 20.0 / 27.0).abs() < 0.05, "{share}");
        assert!(a.verdict.starts_with("a 1.00 m boom"), "{}", a.verdict);
    }

    #[test]
    fn no_boom_beats_none_is_said_so() {
        let curve = [
            cell(ControllerKind::Aware, 0.0, &[Some(0.05), Some(0.05)]),
            cell(ControllerKind::Aware, 1.0, &[Some(0.04), Some(0.05)]),
        ];
        let none = cell(ControllerKind::Unaware, 0.0, &[Some(0.03), Some(0.04)]);
        let a = answer(Coherence::Taylor, &curve.iter().collect::<Vec<_>>(), &none, 7);
        assert_eq!(a.boom, Some(1.0));
        assert!(!a.boom_helps && !a.significant);
        assert!(a.verdict.starts_with("no boom beats none"), "{}", a.verdict);
        // The best point at 0 m is no boom either, even when it beats the bare vehicle.
        let none = cell(ControllerKind::Unaware, 0.0, &[Some(0.09), Some(0.09)]);
        let curve = [
            cell(ControllerKind::Aware, 0.0, &[Some(0.03), Some(0.03)]),
            cell(ControllerKind::Aware, 1.0, &[Some(0.04), Some(0.05)]),
        ];
        let a = answer(Coherence::Taylor, &curve.iter().collect::<Vec<_>>(), &none, 7);
        assert_eq!(a.boom, Some(0.0));
        assert!(!a.boom_helps, "{}", a.verdict);
        assert_eq!(a.uncertainty, Some(0.0));
    }

    #[test]
    fn every_boom_lost_gives_no_recommendation() {
        let curve = [cell(ControllerKind::Aware, 1.0, &[None, Some(0.1)])];
        let none = cell(ControllerKind::Unaware, 0.0, &[Some(0.03), Some(0.04)]);
        let a = answer(Coherence::Taylor, &curve.iter().collect::<Vec<_>>(), &none, 7);
        assert_eq!((a.boom, a.uncertainty), (None, None));
        assert!(!a.boom_helps && a.verdict.starts_with("every boom lost a run"), "{}", a.verdict);
    }

    #[test]
    fn primary_is_the_default_model_when_flown() {
        assert_eq!(primary(&Coherence::ALL), Some(Coherence::default()));
        assert_eq!(primary(&[Coherence::Taylor]), Some(Coherence::Taylor));
        assert_eq!(primary(&[]), None);
    }
}
