//! Faults injected into a simulated closed-loop run (`windmpc sim SCENARIO --fault NAME[:k=v,...]`):
//! their definitions and parameters, the parser of the command line's spec, and the schedule that
//! applies them where they belong in [`crate::closed_loop::run`].
//!
//! # What this module owns
//!
//! - [`FaultKind`]: the faults, each with its parameters ([`Param`], defaults in
//!   [`FaultKind::params`]) and its defined behaviour ([`FaultKind::behaviour`]);
//! - [`Fault`]: one parsed spec (`pitot-dropout:start=20,duration=5`), printed back canonically
//!   ([`Fault::spec`]: every parameter, in table order: what `summary.json` records);
//! - [`FaultSchedule`]: the state of a run's faults, and the hooks the closed loop calls:
//!   [`FaultSchedule::push_pitot`] (the sampled frame before the pipeline),
//!   [`FaultSchedule::read_state`] (the estimate the controller reads),
//!   [`FaultSchedule::overrun`] (the control step misses its deadline) and
//!   [`FaultSchedule::record`] (what the step did: a stale state, a re-anchor, the hand-over to
//!   PX4's position cascade);
//! - [`FaultReport`]: what the run's faults made happen, counted.
//!
//! # Where each fault acts, and the behaviour it must produce
//!
//! Times are the run's (s from its start, the settle included: the evaluation window of a
//! scenario starts after its settle, 5 s).
//!
//! | fault | acts on | the controller's defined behaviour (the runtime's rule) |
//! | --- | --- | --- |
//! | `pitot-dropout` | no frame reaches the pipeline | preview `Stale`: the zero preview (the wind-unaware MPC) until fresh data covers `t - tau` |
//! | `pitot-stuck` | the frame before `start` repeats, bit-identical | the stuck value flies for `pitot.stuck_window`, then preview `Stuck`: zero preview; on release a full reset and `Warmup` |
//! | `pitot-spikes` | every `every` s one frame reads `dp` Pa more | in range: accepted (the rolling max holds a spike for `T_RM`); out of range: rejected, filters hold |
//! | `pitot-nan` | the reading is NaN (a MAVLink `press_diff` of NaN) | rejected (`NonFinite`); preview `Rejecting`: zero preview |
//! | `state-delay` | the estimate read is at least `delay` s old (rounded up to control periods) | under `telemetry.state_timeout`: flown late; over it: stale, as `state-loss` |
//! | `state-loss` | no new estimate: the last one is held | held until older than `state_timeout`, then stale: the shifted previous solution for `max_fallback_steps`, then hand-over |
//! | `ekf-reset` | from `start` on the estimate is offset by `dx, dy, dz` m and `dyaw` deg; with `counted=1` (the default) its reset counter steps, as PX4's `ODOMETRY.reset_counter` does on every EKF2 reset | a counted reset, or without a counter (`counted=0`, an estimate from `LOCAL_POSITION_NED`) a jump over `RESET_JUMP_M`: re-anchor (the reference moves by the jump); the heading is not re-anchored |
//! | `solver-overrun` | every `every`-th control step in the window misses its deadline | the step is cut (`Controller::skip`): the shifted solution; `max_deadline_misses` cuts in a row hand over |
//!
//! The rules are `fly`'s, from their one implementation: the control layer's supervisor
//! ([`windmpc_runtime::control::supervisor`]), which the closed loop steps the MPC through. The
//! staleness timeout and the deadline-miss limit are its defaults (`fly`'s config defaults),
//! the jump rule is [`estimator_jump`], the fallback is the controller's; an overrun is a step
//! with no time left (cut, and a deadline miss). The hand-over is final, as in the
//! flight loop: PX4's position cascade (the `px4` baseline's, [`crate::position_control`]) holds
//! the position its own estimate shows at the switch, for the rest of the run. PX4 reads its own
//! estimate, unfaulted: `state-delay` and `state-loss` are on the companion's link, and PX4
//! moves its own setpoints across its estimator's resets. The pitot faults change nothing for
//! the controllers that read no pipeline (`px4`, `unaware`, `oracle`), the state faults nothing
//! for `px4`.
//!
//! A run the fault makes the vehicle lose is lost ([`crate::closed_loop::Loss`]), as any other.
//! With no fault the run is exactly the run without this module.
use crate::estimate::StateEstimate;
use crate::plant::quaternion_from_euler;
use std::collections::VecDeque;
#[cfg(doc)]
use windmpc_runtime::control::supervisor::{RESET_JUMP_M, estimator_jump};
use windmpc_runtime::control::supervisor::{StateReport, SupervisorSettings};
use windmpc_runtime::wind::Pipeline;
use windmpc_runtime::wind::dlvr::{Dlvr, DlvrStatus};

/// The faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultKind {
    /// The pitot sends nothing (`pitot-dropout`).
    PitotDropout,
    /// The pitot repeats its last frame (`pitot-stuck`).
    PitotStuck,
    /// Pressure spikes on the pitot's readings (`pitot-spikes`).
    PitotSpikes,
    /// The pitot's readings decode as NaN (`pitot-nan`).
    PitotNan,
    /// The state estimate arrives late (`state-delay`).
    StateDelay,
    /// No state estimate arrives (`state-loss`).
    StateLoss,
    /// The estimator jumps its position and yaw (`ekf-reset`), counted or not.
    EkfReset,
    /// The MPC's step runs over its time budget (`solver-overrun`).
    SolverOverrun,
}

/// One parameter of a fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// Its name on the command line (`start`, `duration`, ...).
    pub name: &'static str,
    /// `inf` for "for ever" (then `inf` is accepted; otherwise a value must be finite).
    pub default: f64,
    /// Its unit as `--help` prints it (empty: none).
    pub unit: &'static str,
    /// The smallest value accepted.
    pub min: f64,
    /// The largest value accepted (`inf`: no bound).
    pub max: f64,
    /// Only whole numbers.
    pub integer: bool,
}

/// A parameter from `min` up.
pub const fn param(name: &'static str, default: f64, unit: &'static str, min: f64) -> Param {
    Param { name, default, unit, min, max: f64::INFINITY, integer: false }
}

/// A probability (in [0, 1]).
pub const fn probability(name: &'static str, default: f64) -> Param {
    Param { name, default, unit: "", min: 0.0, max: 1.0, integer: false }
}

/// A family of faults that `--fault NAME[:k=v,...]` names: [`FaultKind`] (the simulator's),
/// `sitl::link_faults::LinkFaultKind` (the link's, in `sitl`). One parser ([`Fault`]'s
/// `FromStr`) for all of them.
pub trait Kind: Copy + PartialEq + std::fmt::Debug + 'static {
    /// Every kind, in the order `--help` lists them.
    fn all() -> &'static [Self];
    /// The name on the command line and in every output.
    fn name(self) -> &'static str;
    /// Its parameters, in the order [`Fault::spec`] prints them, with their defaults.
    fn params(self) -> &'static [Param];
    /// What the controller is defined to do about it.
    fn behaviour(self) -> &'static str;
}

/// `--fault`'s long help for the kinds `K`: each with its parameters (`[defaults]`) and behaviour.
pub fn help_lines<K: Kind>() -> String {
    let mut t = String::new();
    for &k in K::all() {
        let params: Vec<String> = k
            .params()
            .iter()
            .map(|p| {
                if p.unit.is_empty() {
                    format!("{}={}", p.name, p.default)
                } else {
                    format!("{}={} {}", p.name, p.default, p.unit)
                }
            })
            .collect();
        t += &format!("  {} [{}]: {}\n", k.name(), params.join(", "), k.behaviour());
    }
    t
}

const START: Param = param("start", 20.0, "s", 0.0);
const DURATION: Param = param("duration", 5.0, "s", 0.0);
/// The most parameters a fault has.
pub const MAX_PARAMS: usize = 6;

impl FaultKind {
    /// Every fault, in the order `--help` and `sim faults` list them.
    pub const ALL: [FaultKind; 8] = [
        FaultKind::PitotDropout,
        FaultKind::PitotStuck,
        FaultKind::PitotSpikes,
        FaultKind::PitotNan,
        FaultKind::StateDelay,
        FaultKind::StateLoss,
        FaultKind::EkfReset,
        FaultKind::SolverOverrun,
    ];

    /// The name on the command line and in every output.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::PitotDropout => "pitot-dropout",
            FaultKind::PitotStuck => "pitot-stuck",
            FaultKind::PitotSpikes => "pitot-spikes",
            FaultKind::PitotNan => "pitot-nan",
            FaultKind::StateDelay => "state-delay",
            FaultKind::StateLoss => "state-loss",
            FaultKind::EkfReset => "ekf-reset",
            FaultKind::SolverOverrun => "solver-overrun",
        }
    }

    /// Its parameters, in the order [`Fault::spec`] prints them, with their defaults.
    pub fn params(self) -> &'static [Param] {
        const WINDOW: &[Param] = &[START, DURATION];
        const SPIKES: &[Param] = &[START, DURATION, param("every", 0.5, "s", 0.001), param("dp", 100.0, "Pa", -1e4)];
        const DELAY: &[Param] = &[START, DURATION, param("delay", 0.06, "s", 0.0)];
        const RESET: &[Param] = &[
            START,
            param("dx", 1.0, "m", -100.0),
            param("dy", 0.0, "m", -100.0),
            param("dz", 0.0, "m", -100.0),
            param("dyaw", 0.0, "deg", -180.0),
            Param { integer: true, max: 1.0, ..param("counted", 1.0, "", 0.0) },
        ];
        const OVERRUN: &[Param] = &[START, DURATION, Param { integer: true, ..param("every", 2.0, "steps", 1.0) }];
        match self {
            FaultKind::PitotDropout | FaultKind::PitotStuck | FaultKind::PitotNan | FaultKind::StateLoss => WINDOW,
            FaultKind::PitotSpikes => SPIKES,
            FaultKind::StateDelay => DELAY,
            FaultKind::EkfReset => RESET,
            FaultKind::SolverOverrun => OVERRUN,
        }
    }

    /// What the controller is defined to do about it (the module doc's table, short).
    pub fn behaviour(self) -> &'static str {
        match self {
            FaultKind::PitotDropout => "zero preview (stale)",
            FaultKind::PitotStuck => "zero preview once stuck (after stuck_window)",
            FaultKind::PitotSpikes => "in range: accepted and filtered; out of range: rejected",
            FaultKind::PitotNan => "rejected: zero preview",
            FaultKind::StateDelay => "flown late under state_timeout, stale (fallback) over it",
            FaultKind::StateLoss => "held, then stale: shifted solution, then hand-over",
            FaultKind::EkfReset => "re-anchor if counted (or, uncounted, over RESET_JUMP_M)",
            FaultKind::SolverOverrun => "cut step: shifted solution; cuts in a row hand over",
        }
    }
}

impl Kind for FaultKind {
    fn all() -> &'static [FaultKind] {
        &FaultKind::ALL
    }
    fn name(self) -> &'static str {
        FaultKind::name(self)
    }
    fn params(self) -> &'static [Param] {
        FaultKind::params(self)
    }
    fn behaviour(self) -> &'static str {
        FaultKind::behaviour(self)
    }
}

impl std::fmt::Display for FaultKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One fault with its parameters (of the simulator's kinds unless `K` says otherwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault<K: Kind = FaultKind> {
    /// Which fault.
    pub kind: K,
    /// In [`Kind::params`]'s order.
    values: [f64; MAX_PARAMS],
}

impl<K: Kind> Fault<K> {
    /// `kind` with its default parameters.
    pub fn new(kind: K) -> Fault<K> {
        let mut values = [0.0; MAX_PARAMS];
        for (v, p) in values.iter_mut().zip(kind.params()) {
            *v = p.default;
        }
        Fault { kind, values }
    }

    /// The value of parameter `name` (`NaN` for a parameter it does not have).
    pub fn get(&self, name: &str) -> f64 {
        self.kind.params().iter().position(|p| p.name == name).map_or(f64::NAN, |i| self.values[i])
    }

    /// s, when it starts.
    pub fn start(&self) -> f64 {
        self.get("start")
    }

    /// s, when it ends: `start + duration`; never for a fault without a duration (`ekf-reset`:
    /// the offset stays).
    pub fn end(&self) -> f64 {
        let d = self.get("duration");
        if d.is_nan() { f64::INFINITY } else { self.start() + d }
    }

    /// Is it on at `t`?
    pub fn active(&self, t: f64) -> bool {
        t >= self.start() && t < self.end()
    }

    /// The canonical spec: every parameter, in table order (`pitot-dropout:start=20,duration=5`).
    pub fn spec(&self) -> String {
        let params: Vec<String> =
            self.kind.params().iter().zip(&self.values).map(|(p, v)| format!("{}={v}", p.name)).collect();
        format!("{}:{}", self.kind.name(), params.join(","))
    }
}

impl<K: Kind> std::str::FromStr for Fault<K> {
    type Err = String;

    /// `NAME` or `NAME:k=v,k=v` (any subset of its parameters, the rest at their defaults).
    fn from_str(text: &str) -> Result<Fault<K>, String> {
        let (name, rest) = text.split_once(':').unwrap_or((text, ""));
        let name = name.trim();
        let kind = K::all().iter().copied().find(|k| k.name() == name).ok_or_else(|| {
            let names: Vec<&str> = K::all().iter().map(|k| k.name()).collect();
            format!("unknown fault `{name}` (known: {})", names.join(", "))
        })?;
        let mut fault = Fault::new(kind);
        let params = kind.params();
        let names = || params.iter().map(|p| p.name).collect::<Vec<_>>().join(", ");
        let mut seen = [false; MAX_PARAMS];
        for item in rest.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| format!("{name}: parameter `{item}` needs a value (`{item}=...`)"))?;
            let key = key.trim();
            let i = params
                .iter()
                .position(|p| p.name == key)
                .ok_or_else(|| format!("{name} has no parameter `{key}` (its parameters: {})", names()))?;
            if seen[i] {
                return Err(format!("{name}: parameter `{key}` given twice"));
            }
            seen[i] = true;
            let p = params[i];
            let v: f64 = value
                .trim()
                .parse()
                .map_err(|_| format!("{name}: {key} = `{}` is not a number ({})", value.trim(), p.unit))?;
            let for_ever = v == f64::INFINITY && p.default == f64::INFINITY;
            if !(v.is_finite() || for_ever) || v < p.min || v > p.max {
                let unit = if p.unit.is_empty() { String::new() } else { format!(" {}", p.unit) };
                return Err(if p.max == f64::INFINITY {
                    format!("{name}: {key} = {v} must be finite and at least {}{unit}", p.min)
                } else {
                    format!("{name}: {key} = {v} must be in [{}, {}]{unit}", p.min, p.max)
                });
            }
            if p.integer && v.fract() != 0.0 {
                return Err(format!("{name}: {key} = {v} must be a whole number of {}", p.unit));
            }
            fault.values[i] = v;
        }
        Ok(fault)
    }
}

/// What a run's faults made happen.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultReport {
    /// Pitot samples the faults dropped, froze, spiked or turned NaN.
    pub pitot_samples: usize,
    /// Control periods the controller read an estimate that was not new (held or delayed).
    pub held_states: usize,
    /// Control periods whose estimate was older than `state_timeout`: the step ran on a NaN
    /// state (a failed step: the fallback), never on the old estimate.
    pub stale_states: usize,
    /// Estimator resets the controller re-anchored on.
    pub reanchors: usize,
    /// Control steps cut by an overrun.
    pub overruns: usize,
    /// s, when the MPC handed over to PX4's position cascade (final).
    pub handed_over: Option<f64>,
}

/// The estimate the controller reads this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateRead {
    /// The estimate, as the rig made it at `stamp`.
    pub estimate: StateEstimate,
    /// s, its stamp: the control period the rig made it in (older than now under a delay or
    /// a loss).
    pub stamp: f64,
    /// Older than `state_timeout`: the controller must not step on it.
    pub stale: bool,
    /// The estimator's reset counter as it carries it: the counted resets begun by `stamp`.
    pub resets: usize,
}

/// The faults of one run and their state (see the module doc).
#[derive(Debug, Clone)]
pub struct FaultSchedule {
    faults: Vec<Fault>,
    dlvr: Dlvr,
    state_timeout: f64,
    /// The last frame pushed before any stuck fault began (what a stuck sensor repeats).
    last_frame: Option<[u8; 4]>,
    stuck_frame: Option<[u8; 4]>,
    /// Per fault: the next spike's time.
    next_spike: Vec<f64>,
    /// Per fault: control periods seen in the window (for `every`).
    periods: Vec<u64>,
    /// The estimates received, `(received, estimate)`, newest last (as long as the longest delay).
    history: VecDeque<(f64, StateEstimate)>,
    /// The estimate the controller has (`(received, estimate)`).
    held: Option<(f64, StateEstimate)>,
    report: FaultReport,
}

impl FaultSchedule {
    /// The schedule of `faults`, for a pitot of `full_scale_inh2o` (the model file's).
    pub fn new(faults: &[Fault], full_scale_inh2o: f64) -> FaultSchedule {
        FaultSchedule {
            faults: faults.to_vec(),
            dlvr: Dlvr::new(full_scale_inh2o),
            state_timeout: SupervisorSettings::DEFAULT.state_timeout,
            last_frame: None,
            stuck_frame: None,
            next_spike: faults.iter().map(Fault::start).collect(),
            periods: vec![0; faults.len()],
            history: VecDeque::new(),
            held: None,
            report: FaultReport::default(),
        }
    }

    /// What the faults made happen so far.
    pub fn report(&self) -> FaultReport {
        self.report
    }

    /// The MPC handed the vehicle over to PX4 (the run flies PX4's cascade from then on).
    pub fn handed_over(&self) -> bool {
        self.report.handed_over.is_some()
    }

    fn on(&self, kind: FaultKind, t: f64) -> bool {
        self.faults.iter().any(|f| f.kind == kind && f.active(t))
    }

    /// The sample `frame` taken at `t` into `pipeline`, through the pitot faults.
    pub fn push_pitot(&mut self, pipeline: &mut Pipeline, t: f64, frame: &[u8; 4]) {
        let stuck = self.on(FaultKind::PitotStuck, t);
        if !stuck {
            self.stuck_frame = None;
        }
        if self.on(FaultKind::PitotDropout, t) {
            self.report.pitot_samples += 1;
            return;
        }
        if self.on(FaultKind::PitotNan, t) {
            self.report.pitot_samples += 1;
            let _ = pipeline.push_press_diff_hpa(t, f64::NAN);
            return;
        }
        let mut out = *frame;
        if stuck {
            out = *self.stuck_frame.get_or_insert(self.last_frame.unwrap_or(*frame));
            self.report.pitot_samples += 1;
        } else {
            self.last_frame = Some(*frame);
        }
        for (i, f) in self.faults.iter().enumerate() {
            if f.kind == FaultKind::PitotSpikes && f.active(t) && t >= self.next_spike[i] {
                let dp = self.dlvr.decode(&out).map_or(0.0, |r| r.dp_pa) + f.get("dp");
                let temp = out;
                out = self.dlvr.encode(DlvrStatus::Ok, self.dlvr.pa_to_count(dp), 20.0);
                out[2..].copy_from_slice(&temp[2..]);
                self.next_spike[i] += f.get("every");
                while self.next_spike[i] <= t {
                    self.next_spike[i] += f.get("every");
                }
                self.report.pitot_samples += 1;
            }
        }
        let _ = pipeline.push_frame(t, &out);
    }

    /// The estimate the controller reads at `t`, given the rig's `fresh` one: held under a
    /// loss, an older one under a delay, offset after an EKF reset; stale past `state_timeout`.
    pub fn read_state(&mut self, t: f64, fresh: StateEstimate) -> StateRead {
        let mut fresh = fresh;
        for f in self.faults.iter().filter(|f| f.kind == FaultKind::EkfReset && t >= f.start()) {
            for (i, d) in ["dx", "dy", "dz"].iter().enumerate() {
                fresh.position[i] += f.get(d);
            }
            fresh.euler[2] += f.get("dyaw").to_radians();
            fresh.attitude = quaternion_from_euler(fresh.euler);
        }
        let delay = self
            .faults
            .iter()
            .filter(|f| f.kind == FaultKind::StateDelay && f.active(t))
            .map(|f| f.get("delay"))
            .fold(0.0, f64::max);
        let keep =
            self.faults.iter().filter(|f| f.kind == FaultKind::StateDelay).map(|f| f.get("delay")).fold(0.0, f64::max);
        if !self.on(FaultKind::StateLoss, t) {
            self.history.push_back((t, fresh));
            // Drop the oldest while the next one is old enough for the longest delay.
            while self.history.get(1).is_some_and(|(r, _)| *r <= t - keep + 1e-9) {
                self.history.pop_front();
            }
            // The newest estimate at least `delay` old (the oldest kept if none is).
            let pick = self.history.iter().rev().find(|(r, _)| *r <= t - delay + 1e-9).or(self.history.front());
            if let Some(&held) = pick {
                self.held = Some(held);
            }
        }
        let (stamp, estimate) = self.held.unwrap_or((t, fresh));
        if stamp < t - 1e-9 {
            self.report.held_states += 1;
        }
        let stale = t - stamp > self.state_timeout + 1e-9;
        StateRead { estimate, stamp, stale, resets: self.counted_resets(stamp) }
    }

    /// The reset counter of the estimate received at `stamp`: the counted resets begun by then
    /// (the offset of each is on every estimate from its `start`, [`Self::read_state`]).
    fn counted_resets(&self, stamp: f64) -> usize {
        self.faults
            .iter()
            .filter(|f| f.kind == FaultKind::EkfReset && f.get("counted") > 0.5 && stamp >= f.start())
            .count()
    }

    /// Does the control step at `t` overrun (every `every`-th period in a `solver-overrun`
    /// window)? Counted; the closed loop steps it with no time left: cut, a deadline miss.
    pub fn overrun(&mut self, t: f64) -> bool {
        let mut cut = false;
        for (i, f) in self.faults.iter().enumerate() {
            if f.kind == FaultKind::SolverOverrun && f.active(t) {
                let every = f.get("every").max(1.0) as u64;
                cut |= self.periods[i].is_multiple_of(every);
                self.periods[i] += 1;
            }
        }
        self.report.overruns += usize::from(cut);
        cut
    }

    /// What the control step at `t` did: its state (stale, re-anchored) and whether the MPC
    /// handed over (final).
    pub fn record(&mut self, t: f64, state: &StateReport, hand_over: bool) {
        self.report.stale_states += usize::from(state.stale);
        self.report.reanchors += usize::from(state.reanchored.is_some());
        if hand_over && self.report.handed_over.is_none() {
            self.report.handed_over = Some(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_parses_by_name_with_defaults_and_prints_back() {
        for k in FaultKind::ALL {
            let f: Fault = k.name().parse().unwrap();
            assert_eq!(f, Fault::new(k));
            assert_eq!(f.spec().parse::<Fault>().unwrap(), f, "{}", f.spec());
        }
        let f: Fault = "pitot-dropout:start=12.5,duration=2".parse().unwrap();
        assert_eq!((f.start(), f.end()), (12.5, 14.5));
        assert_eq!(f.spec(), "pitot-dropout:start=12.5,duration=2");
        let f: Fault = "pitot-spikes:dp=300".parse().unwrap();
        assert_eq!((f.get("dp"), f.get("every"), f.start()), (300.0, 0.5, 20.0));
        assert!(Fault::new(FaultKind::EkfReset).end().is_infinite());
    }
}
