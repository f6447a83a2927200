//! `windmpc sitl --fault NAME[:k=v,...]`, the link faults (`sitl::link_faults`):
//!
//! - in lockstep, `fly`'s flight loop ([`Flight::tick`]) against the simulated vehicle over
//!   in-memory links (`mem:`), the frames passed through the relay's [`FaultQueue`] with the
//!   faults the parsed schedule gives at each time (what the relay thread does on UDP):
//!   `frame-bursts` makes fly's stale and fallback counters rise in its window, only there, and
//!   fly stays in control and recovers; `autopilot-reboot` is seen as a reboot
//!   (`AutopilotRebooted`, not a pilot takeover), after which nothing is sent; the vehicle
//!   answers TIMESYNC and fly measures the round trip: a clean link is flown, a link slower
//!   than `max_round_trip` is never taken into offboard, and one that slows in control is
//!   handed over (`LinkTooSlow`);
//! - the command line: a bad spec is refused naming the fault and the parameter; `--help`
//!   lists every link fault with its defaults and fly's behaviour.
#![cfg(feature = "simulator")]

use std::time::Instant;
use windmpc_runtime::mavlink::flight::config::{FlyConfig, PitotSource};
use windmpc_runtime::mavlink::flight::{self, Flight, FlightStats};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
use windmpc_runtime::mavlink::px4::offboard::{Event, Phase};
use windmpc_sim::sitl::link_faults::{LinkFault, LinkSchedule};
use windmpc_sim::sitl::relay::FaultQueue;
use windmpc_sim::sitl::{SitlOptions, SitlVehicle};

#[allow(dead_code)]
mod support;

const TS: f64 = mpc_generated::generated::TS;

/// One tick's record.
struct Tick {
    t: f64,
    phase: &'static str,
    sent: bool,
    stats: FlightStats,
    /// s, fly's typical TIMESYNC round trip (NaN until measured).
    round_trip: f64,
}

/// fly against the vehicle with the link faults `specs` (as `--fault` takes them) for
/// `end` s of sim time: every tick, and fly's events.
fn fly_with_faults(specs: &[&str], end: f64) -> (Vec<Tick>, Vec<(f64, Event)>) {
    let faults: Vec<LinkFault> = specs.iter().map(|s| s.parse().unwrap()).collect();
    let model = windmpc_model::Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let mut opts = SitlOptions::new("mem:vehicle");
    opts.quiet = true;
    // What `windmpc sitl` does with its flags (no old flags here).
    opts.faults = LinkSchedule::with_flags(&faults, 0.0, 0.0, 0.0, None).unwrap();
    let mut vehicle = SitlVehicle::new(&model, &opts, Instant::now()).unwrap();
    let mut cfg = FlyConfig::default();
    cfg.telemetry.pitot = PitotSource::None;
    let (inbox, handler) = flight::inbox_handler(64);
    let lo = LinkOptions { url: "mem:fly".into(), own: (1, 191), accept: Accept::FirstAutopilot, signing: None };
    let link = Link::open(&lo, Instant::now(), handler).unwrap();
    let mut flight = Flight::new(cfg, mpc_generated::DEFAULT_PARAMS, None, None);
    let none = windmpc_sim::sitl::relay::Faults::default();
    let (mut down, mut up) = (FaultQueue::new(none, 3), FaultQueue::new(none, 4));
    let mut frames = Vec::new();
    let (mut ticks, mut events) = (Vec::new(), Vec::new());
    for k in 1..=(end / TS).ceil() as u64 {
        let t = k as f64 * TS;
        assert!(vehicle.pass(t, t), "the vehicle's inbox failed at {t} s");
        let f = opts.faults.at(t);
        down.set_faults(f);
        up.set_faults(f);
        vehicle.links()[0].take_sent(&mut frames);
        for d in frames.drain(..) {
            down.push(d, t);
        }
        for d in down.pop_due(t) {
            link.receive(&d, t);
        }
        let r = flight.tick(t, &link, &inbox);
        if let Some(e) = r.event {
            events.push((t, e));
        }
        link.take_sent(&mut frames);
        for d in frames.drain(..) {
            up.push(d, t);
        }
        for d in up.pop_due(t) {
            vehicle.links()[0].receive(&d, t);
        }
        ticks.push(Tick {
            t,
            phase: r.phase.name(),
            sent: r.setpoint.is_some(),
            stats: flight.stats,
            round_trip: r.round_trip,
        });
    }
    (ticks, events)
}

/// The counters' growth over `[from, to)` s: (stale ticks, fallback ticks).
fn growth(ticks: &[Tick], from: f64, to: f64) -> (u64, u64) {
    let at = |t: f64| ticks.iter().rev().find(|k| k.t < t).map_or(FlightStats::default(), |k| k.stats);
    let (a, b) = (at(from), at(to));
    (b.stale_ticks - a.stale_ticks, b.fallback_ticks - a.fallback_ticks)
}

#[test]
fn frame_bursts_make_the_stale_and_fallback_counts_rise_in_the_window_and_fly_recovers() {
    // Four outages of 0.3 s (longer than the 0.1 s state timeout, shorter than the fallback's
    // 10 periods after it), at 10, 12.5, 15 and 17.5 s.
    let (from, len, every, outage) = (10.0, 10.0, 2.5, 0.3);
    let spec = format!("frame-bursts:start={from},duration={len},every={every},length={outage}");
    let end = from + len + 5.0;
    let (ticks, events) = fly_with_faults(&[&spec], end);
    let entered = events.iter().find(|(_, e)| *e == Event::OffboardEntered).map(|(t, _)| *t);
    assert!(entered.is_some_and(|t| t < from - 2.0), "offboard entered at {entered:?}: {events:?}");
    let before = growth(&ticks, entered.unwrap() + 1.0, from);
    let during = growth(&ticks, from, from + len + 1.0);
    let after = growth(&ticks, from + len + 1.0, end);
    eprintln!(
        "frame-bursts {spec}: (stale, fallback) ticks before {before:?}, in the window {during:?}, after {after:?}"
    );
    assert_eq!(before, (0, 0), "stale or fallback ticks before the bursts");
    // Each outage: the state goes stale 0.1 s in, and stays stale until the first state after
    // it; the shifted solution flies every stale tick.
    let per = ((outage - 0.1) / TS).floor() as u64;
    assert!(during.0 >= 4 * (per - 1), "{} stale ticks in four outages (at least {} each)", during.0, per - 1);
    let most = ((outage - 0.1) / TS).ceil() as u64 + 3;
    assert!(during.0 <= 4 * most, "{} stale ticks in four outages (at most {most} each)", during.0);
    assert!(during.1 >= during.0 - 4, "{during:?}: stale ticks not flown on the fallback");
    assert_eq!(after, (0, 0), "fly did not recover after the bursts");
    // In control throughout: no hand-over, no loss of the autopilot.
    let out: Vec<_> = ticks.iter().filter(|k| k.t > entered.unwrap() && k.phase != "offboard").map(|k| k.t).collect();
    assert!(out.is_empty(), "out of offboard at {:?}", &out[..out.len().min(5)]);
    assert!(ticks.last().unwrap().sent);
}

#[test]
fn an_autopilot_reboot_is_seen_as_a_reboot_and_fly_goes_passive() {
    let at = 8.0;
    let (ticks, events) = fly_with_faults(&[&format!("autopilot-reboot:at={at}")], at + 6.0);
    let entered = events.iter().find(|(_, e)| *e == Event::OffboardEntered).map(|(t, _)| *t);
    assert!(entered.is_some_and(|t| t < at), "{events:?}");
    let after: Vec<_> = events.iter().filter(|(t, _)| *t >= at).collect();
    eprintln!("autopilot-reboot at {at} s: fly's events after it: {after:?}");
    let (t_seen, e) = **after.first().expect("nothing seen after the reboot");
    assert_eq!(e, Event::AutopilotRebooted(true), "{after:?}");
    assert!(t_seen < at + 0.5, "the reboot seen at {t_seen} s");
    assert!(!after.iter().any(|(_, e)| matches!(e, Event::PilotTookOver(_))), "{after:?}");
    let last = ticks.last().unwrap();
    assert_eq!(last.phase, Phase::AutopilotRebooted { at: 0.0 }.name());
    let sent_after: Vec<f64> = ticks.iter().filter(|k| k.t > t_seen && k.sent).map(|k| k.t).collect();
    assert!(sent_after.is_empty(), "setpoints after the reboot at {sent_after:?}");
    assert_eq!(last.stats.handovers, 0, "a reboot is not a hand-over");
}

/// The link's round trip (`mavlink::px4::round_trip`): the vehicle answers TIMESYNC as PX4 does, and
/// fly measures it. In this lockstep a frame comes out at the first tick after its due time, so
/// a clean link's round trip is one period; `frame-latency` holds every frame both ways.
#[test]
fn on_a_clean_link_fly_measures_a_short_round_trip_and_flies() {
    let (ticks, events) = fly_with_faults(&[], 8.0);
    let last = ticks.last().unwrap();
    eprintln!("clean link: round trip {:.3} s, events {events:?}", last.round_trip);
    assert!((last.round_trip - TS).abs() < 1e-6, "round trip {} s, one period is {TS} s", last.round_trip);
    assert!(events.iter().any(|(_, e)| *e == Event::OffboardEntered), "{events:?}");
    assert_eq!(last.phase, "offboard");
    assert_eq!(last.stats.latency_handovers, 0);
}

#[test]
fn a_link_slower_than_max_round_trip_is_never_taken_into_offboard() {
    let delay = 0.05;
    let (ticks, events) = fly_with_faults(&[&format!("frame-latency:delay={delay}")], 8.0);
    let last = ticks.last().unwrap();
    eprintln!("frame-latency {delay} s both ways: round trip {:.3} s, events {events:?}", last.round_trip);
    // Each way the delay, rounded up to the tick, and a tick for the answer.
    assert!(last.round_trip >= 2.0 * delay, "round trip {} s", last.round_trip);
    let slow = events.iter().find_map(|(t, e)| if let Event::LinkTooSlow(r) = e { Some((*t, *r)) } else { None });
    let (t_slow, r) = slow.unwrap_or_else(|| panic!("no LinkTooSlow: {events:?}"));
    assert!(r > windmpc_runtime::mavlink::flight::config::Telemetry::default().max_round_trip, "{r}");
    assert!(t_slow < 3.0, "refused only at {t_slow} s");
    assert!(!events.iter().any(|(_, e)| *e == Event::OffboardEntered), "entered offboard: {events:?}");
    assert_eq!(last.stats.in_control_ticks, 0);
    assert_eq!(last.stats.latency_handovers, 1);
    assert!(!last.sent, "still streaming at the end");
}

#[test]
fn a_link_that_slows_down_in_control_is_handed_over() {
    let (from, delay) = (5.0, 0.05);
    let (ticks, events) = fly_with_faults(&[&format!("frame-latency:start={from},delay={delay}")], from + 8.0);
    let entered = events.iter().find(|(_, e)| *e == Event::OffboardEntered).map(|(t, _)| *t);
    assert!(entered.is_some_and(|t| t < from), "{events:?}");
    let slow = events.iter().find_map(|(t, e)| matches!(e, Event::LinkTooSlow(_)).then_some(*t));
    eprintln!("frame-latency from {from} s: offboard at {entered:?}, LinkTooSlow at {slow:?}; {events:?}");
    // One answer a second: the median of five turns after the third slow one.
    let t = slow.unwrap_or_else(|| panic!("no LinkTooSlow: {events:?}"));
    assert!(t > from && t < from + 4.5, "handed over at {t} s");
    assert_eq!(ticks.last().unwrap().stats.latency_handovers, 1);
    assert!(events.iter().any(|(_, e)| matches!(e, Event::HandedOver { .. })), "{events:?}");
}

/// `windmpc sitl` with `args`: (exit code, stderr).
fn sitl(args: &[&str]) -> (Option<i32>, String) {
    let out = std::process::Command::new(support::BIN).arg("sitl").args(args).output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_bad_fault_spec_is_refused_naming_the_fault_and_the_parameter() {
    for (spec, want) in [
        ("frame-loss:p=1.5", "frame-loss: p = 1.5 must be in [0, 1]"),
        ("frame-bursts:length=-1", "frame-bursts: length = -1 must be finite and at least 0 s"),
        ("frame-latency:lag=0.1", "frame-latency has no parameter `lag` (its parameters: start, duration, delay)"),
        ("frame-reorder:p", "frame-reorder: parameter `p` needs a value"),
        ("autopilot-reboot:at=soon", "autopilot-reboot: at = `soon` is not a number"),
        ("frame-burst", "unknown fault `frame-burst` (known: frame-loss, frame-bursts, frame-reorder"),
    ] {
        let (code, err) = sitl(&["--fault", spec, "--duration", "0.1"]);
        assert_eq!(code, Some(2), "{spec}: {err}");
        assert!(err.contains(want), "{spec}: {err}");
    }
    // The old flags are the same faults, and are refused the same way.
    let (code, err) = sitl(&["--loss", "2", "--duration", "0.1"]);
    assert!(code != Some(0) && err.contains("--loss: frame-loss: p = 2 must be in [0, 1]"), "{err}");
    let (code, err) = sitl(&["--reboot-at", "3", "--fault", "autopilot-reboot:at=5", "--duration", "0.1"]);
    assert!(code != Some(0) && err.contains("autopilot-reboot given 2 times"), "{err}");
}

#[test]
fn help_lists_every_link_fault_with_its_defaults_and_flys_behaviour() {
    let out = std::process::Command::new(support::BIN).args(["sitl", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for line in [
        "frame-loss [start=0 s, duration=inf s, p=0.2]: fly stays in control",
        "frame-bursts [start=0 s, duration=inf s, every=5 s, length=0.25 s]: outages past state_timeout",
        "frame-reorder [start=0 s, duration=inf s, p=0.2]:",
        "frame-latency [start=0 s, duration=inf s, delay=0.05 s]:",
        "autopilot-reboot [at=30 s]: clock and sequence restart, disarmed: fly logs AutopilotRebooted",
    ] {
        assert!(help.contains(line), "missing `{line}` in:\n{help}");
    }
}
