//! The link faults of `windmpc sitl --fault NAME[:k=v,...]`: their kinds, parameters and defined
//! behaviour ([`LinkFaultKind`], parsed by the simulator's fault parser,
//! [`crate::faults::Fault`]), and the schedule that says which faults the `--mavlink` link has at
//! a time ([`LinkSchedule::at`]), read by the UDP relay ([`super::relay`]) and by lockstep tests
//! that move a `mem:` link's frames themselves.
//!
//! Times are the vehicle's sim time in s since `sitl` started (its `--speed` applies; a reboot
//! does not restart them). The frame faults act on whole datagrams, both ways; several active at
//! once combine (losses as independent draws, the longest latency, the largest reordering).
//!
//! | fault | does | `fly`'s defined behaviour |
//! | --- | --- | --- |
//! | `frame-loss` | each datagram lost with probability `p` | alive from any frame; loss measured from sequence numbers; a state older than `state_timeout` (0.1 s) is stale: the shifted solution |
//! | `frame-bursts` | every datagram lost for `length` s every `every` s | each outage past `state_timeout` flies the shifted solution (stale, fallback ticks), then recovers; one longer than `state_timeout` + `max_fallback_steps` periods hands over, one past `heartbeat_timeout` (3 s) loses the autopilot |
//! | `frame-reorder` | a datagram held back behind the next with probability `p` | a late heartbeat is dropped (its mode may be old), a late state never replaces a newer one: in control |
//! | `frame-latency` | each datagram held `delay` s | the vehicle answers TIMESYNC as PX4 does: fly measures the round trip (about twice `delay`); over `max_round_trip` (0.07 s) it never enters offboard, or hands over in control (`LinkTooSlow`); under it the state is flown late (the clock map cannot see a constant delay), over `state_timeout` stale, as a loss |
//! | `autopilot-reboot` | the autopilot restarts at `at`: its clock and sequence numbers from zero, disarmed | `AutopilotRebooted`: passive (no setpoints, no mode requests) |
//!
//! `--loss P`, `--latency MS`, `--reorder P` and `--reboot-at T` are the same faults for the
//! whole run ([`LinkSchedule::with_flags`]).

use super::relay::Faults;
use crate::faults::{Fault, Kind, Param, param, probability};

/// The link faults of `sitl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LinkFaultKind {
    /// `frame-loss`: each datagram lost with probability `p`.
    FrameLoss,
    /// `frame-bursts`: every datagram lost for `length` s every `every` s.
    FrameBursts,
    /// `frame-reorder`: a datagram held back behind the next with probability `p`.
    FrameReorder,
    /// `frame-latency`: each datagram held `delay` s.
    FrameLatency,
    /// `autopilot-reboot`: the autopilot restarts at `at`, disarmed, its clock and sequence numbers
    /// from zero.
    AutopilotReboot,
}

/// A link fault with its parameters.
pub type LinkFault = Fault<LinkFaultKind>;

const START: Param = param("start", 0.0, "s", 0.0);
const FOR_EVER: Param = param("duration", f64::INFINITY, "s", 0.0);

impl LinkFaultKind {
    /// Every kind, in the order the fault parser lists them.
    pub const ALL: [LinkFaultKind; 5] = [
        LinkFaultKind::FrameLoss,
        LinkFaultKind::FrameBursts,
        LinkFaultKind::FrameReorder,
        LinkFaultKind::FrameLatency,
        LinkFaultKind::AutopilotReboot,
    ];
}

impl Kind for LinkFaultKind {
    fn all() -> &'static [LinkFaultKind] {
        &LinkFaultKind::ALL
    }

    fn name(self) -> &'static str {
        match self {
            LinkFaultKind::FrameLoss => "frame-loss",
            LinkFaultKind::FrameBursts => "frame-bursts",
            LinkFaultKind::FrameReorder => "frame-reorder",
            LinkFaultKind::FrameLatency => "frame-latency",
            LinkFaultKind::AutopilotReboot => "autopilot-reboot",
        }
    }

    fn params(self) -> &'static [Param] {
        const LOSS: &[Param] = &[START, FOR_EVER, probability("p", 0.2)];
        const BURSTS: &[Param] = &[START, FOR_EVER, param("every", 5.0, "s", 0.001), param("length", 0.25, "s", 0.0)];
        const REORDER: &[Param] = &[START, FOR_EVER, probability("p", 0.2)];
        const LATENCY: &[Param] = &[START, FOR_EVER, param("delay", 0.05, "s", 0.0)];
        const REBOOT: &[Param] = &[param("at", 30.0, "s", 0.0)];
        match self {
            LinkFaultKind::FrameLoss => LOSS,
            LinkFaultKind::FrameBursts => BURSTS,
            LinkFaultKind::FrameReorder => REORDER,
            LinkFaultKind::FrameLatency => LATENCY,
            LinkFaultKind::AutopilotReboot => REBOOT,
        }
    }

    fn behaviour(self) -> &'static str {
        match self {
            LinkFaultKind::FrameLoss => {
                "fly stays in control (alive from any frame); a state older than state_timeout is stale: shifted solution"
            }
            LinkFaultKind::FrameBursts => {
                "outages past state_timeout fly the shifted solution (stale, fallback), then recover; past the fallback: hand-over"
            }
            LinkFaultKind::FrameReorder => {
                "late heartbeats dropped, a late state never replaces a newer one: in control"
            }
            LinkFaultKind::FrameLatency => {
                "round trip (TIMESYNC) over max_round_trip: never into offboard, or handed over (LinkTooSlow); under it flown late"
            }
            LinkFaultKind::AutopilotReboot => {
                "clock and sequence restart, disarmed: fly logs AutopilotRebooted, passive (no setpoints, no requests)"
            }
        }
    }
}

impl std::fmt::Display for LinkFaultKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The link faults of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkSchedule {
    faults: Vec<LinkFault>,
}

impl LinkSchedule {
    /// The schedule of `faults`; at most one `autopilot-reboot`.
    pub fn new(faults: &[LinkFault]) -> Result<LinkSchedule, String> {
        let reboots = faults.iter().filter(|f| f.kind == LinkFaultKind::AutopilotReboot).count();
        if reboots > 1 {
            return Err(format!("autopilot-reboot given {reboots} times: at most one reboot a run"));
        }
        Ok(LinkSchedule { faults: faults.to_vec() })
    }

    /// `faults` and the old flags as whole-run faults: `--loss P`, `--latency MS` (ms),
    /// `--reorder P` (0: none) and `--reboot-at T`.
    pub fn with_flags(
        faults: &[LinkFault],
        loss: f64,
        latency_ms: f64,
        reorder: f64,
        reboot_at: Option<f64>,
    ) -> Result<LinkSchedule, String> {
        let mut all = faults.to_vec();
        let flag = |spec: String, flag: &str| spec.parse::<LinkFault>().map_err(|e| format!("{flag}: {e}"));
        if loss != 0.0 {
            all.push(flag(format!("frame-loss:p={loss}"), "--loss")?);
        }
        if latency_ms != 0.0 {
            all.push(flag(format!("frame-latency:delay={}", latency_ms * 1e-3), "--latency")?);
        }
        if reorder != 0.0 {
            all.push(flag(format!("frame-reorder:p={reorder}"), "--reorder")?);
        }
        if let Some(t) = reboot_at {
            all.push(flag(format!("autopilot-reboot:at={t}"), "--reboot-at")?);
        }
        LinkSchedule::new(&all)
    }

    /// The faults of the schedule, as given.
    pub fn faults(&self) -> &[LinkFault] {
        &self.faults
    }

    /// Some fault on the frames (the relay is needed).
    pub fn any_frame_fault(&self) -> bool {
        self.faults.iter().any(|f| f.kind != LinkFaultKind::AutopilotReboot)
    }

    /// s of sim time, when the autopilot restarts.
    pub fn reboot_at(&self) -> Option<f64> {
        self.faults.iter().find(|f| f.kind == LinkFaultKind::AutopilotReboot).map(|f| f.get("at"))
    }

    /// The faults on the frames arriving at `t` (s of sim time). Allocation-free.
    pub fn at(&self, t: f64) -> Faults {
        let mut out = Faults::default();
        let mut pass = 1.0;
        for f in self.faults.iter().filter(|f| f.active(t)) {
            match f.kind {
                LinkFaultKind::FrameLoss => pass *= 1.0 - f.get("p"),
                LinkFaultKind::FrameBursts => {
                    if (t - f.start()) % f.get("every") < f.get("length") {
                        pass = 0.0;
                    }
                }
                LinkFaultKind::FrameReorder => out.reorder = out.reorder.max(f.get("p")),
                LinkFaultKind::FrameLatency => out.latency = out.latency.max(f.get("delay")),
                LinkFaultKind::AutopilotReboot => {}
            }
        }
        out.loss = 1.0 - pass;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_link_fault_parses_with_defaults_prints_back_and_schedules() {
        for &k in LinkFaultKind::all() {
            let f: LinkFault = k.name().parse().unwrap();
            assert_eq!(f, Fault::new(k));
            assert_eq!(f.spec().parse::<LinkFault>().unwrap(), f, "{}", f.spec());
        }
        let bursts: LinkFault = "frame-bursts:start=10,duration=20,every=2,length=0.5".parse().unwrap();
        let s = LinkSchedule::new(&[bursts, "frame-latency:delay=0.03".parse().unwrap()]).unwrap();
        assert_eq!(s.at(9.9).loss, 0.0);
        assert_eq!(s.at(10.2).loss, 1.0);
        assert_eq!(s.at(10.6).loss, 0.0);
        assert_eq!(s.at(12.4).loss, 1.0);
        assert_eq!(s.at(30.1).loss, 0.0, "after the window");
        assert_eq!(s.at(1e6).latency, 0.03, "for ever by default");
        assert!(s.reboot_at().is_none() && s.any_frame_fault());
        let s = LinkSchedule::with_flags(&[], 0.5, 0.0, 0.0, Some(3.0)).unwrap();
        let s2 = LinkSchedule::new(&["frame-loss:p=0.5".parse().unwrap()]).unwrap();
        assert_eq!(s.at(1.0), s2.at(1.0));
        assert_eq!(s.reboot_at(), Some(3.0));
        let both = LinkSchedule::new(&[s.faults()[0], s2.faults()[0]]).unwrap();
        assert!((both.at(0.0).loss - 0.75).abs() < 1e-12, "independent draws");
        let e = LinkSchedule::with_flags(&["autopilot-reboot".parse().unwrap()], 0.0, 0.0, 0.0, Some(3.0));
        assert!(e.unwrap_err().contains("autopilot-reboot given 2 times"));
    }

    #[test]
    fn bad_specs_name_the_fault_and_the_parameter() {
        let err = |s: &str| s.parse::<LinkFault>().unwrap_err();
        assert_eq!(err("frame-loss:p=2"), "frame-loss: p = 2 must be in [0, 1]");
        assert!(err("frame-bursts:every=0").starts_with("frame-bursts: every = 0 must be finite and at least 0.001 s"));
        assert!(err("frame-latency:dealy=1").starts_with("frame-latency has no parameter `dealy`"));
        assert!(err("frame-reorder:p=x").starts_with("frame-reorder: p = `x` is not a number"));
        assert!(err("autopilot-reboot:at=inf").starts_with("autopilot-reboot: at = inf must be finite"));
        assert!(err("frame-lost").starts_with("unknown fault `frame-lost` (known: frame-loss, frame-bursts"));
        assert!(err("pitot-dropout").starts_with("unknown fault"), "the simulator's faults are not the link's");
        assert_eq!("frame-loss:duration=inf".parse::<LinkFault>().unwrap().end(), f64::INFINITY);
        let sim = "state-delay:duration=inf".parse::<Fault>().unwrap_err();
        assert!(sim.starts_with("state-delay: duration = inf must be finite"), "{sim}");
    }
}
