//! Steps 1 and 2 of a tick: the inbox as the tick sees it (copied under its lock, the pitot
//! queue drained into the wind pipeline), and the refusals among the new acks.
use super::Flight;
use crate::mavlink::px4::estimate::{NoState, Px4Estimate};
use crate::mavlink::px4::inbox::{Arrivals, Inbox, PitotWire, Sequence};
use crate::mavlink::px4::offboard::{AutopilotView, Rejected};
use crate::wind::Attitude;
use ::mavlink::dialects::common::{MavCmd, MavResult};
use std::sync::Mutex;

/// The inbox as one tick sees it.
pub(super) struct Snapshot {
    pub(super) estimate: Result<Px4Estimate, NoState>,
    pub(super) autopilot: Option<AutopilotView>,
    pub(super) arrivals: Arrivals,
    /// The message the pitot readings come from, once chosen.
    pub(super) pitot_wire: Option<PitotWire>,
    pub(super) n_acks: usize,
    pub(super) hover_param: Option<f64>,
    /// The pitot's zero offsets as the inbox has them.
    pub(super) pitot_in: crate::mavlink::px4::inbox::PitotIn,
    /// PX4's parameters of the pre-flight check received so far.
    pub(super) px4_params: crate::mavlink::px4::preflight::Px4Params,
    /// The autopilot's clock in ours (the log's PX4 time).
    pub(super) clock: crate::mavlink::px4::clock::ClockMap,
    pub(super) sequence: Sequence,
    /// Restarts of the autopilot's clock the clock map has seen.
    pub(super) clock_resets: u64,
    /// What PX4 says of the vehicle (landed state, EKF2's flags).
    pub(super) px4: crate::mavlink::px4::state::Px4State,
    /// PX4's hover thrust, if its hold is steady now.
    pub(super) hover: Option<crate::mavlink::px4::hover::HoverMeasurement>,
}

impl Flight {
    /// Step 1: the inbox under its lock, copied; the pitot queue drained into the wind pipeline
    /// (with the estimate's attitude). `None` if the lock is poisoned.
    pub(super) fn snapshot(&mut self, now: f64, inbox: &Mutex<Inbox>) -> Option<Snapshot> {
        let mut ib = inbox.lock().ok()?;
        ib.pitot_in.px4_offset_wanted = self.cfg.telemetry.px4_offset_wanted();
        ib.pitot_in.configured_offset = self.cfg.telemetry.pitot_offset_pa;
        ib.pitot_in.wanted = self.cfg.telemetry.pitot.px4_wanted();
        ib.telemetry.max_position_std = self.cfg.telemetry.max_position_std;
        let mut est = ib.telemetry.estimate(self.cfg.telemetry.state_source, now, self.cfg.telemetry.state_timeout);
        // EKF2's own flags gate the estimate as its covariance does (PX4 in body-rate OFFBOARD
        // does not step in when its position goes bad).
        if ib.px4.estimate_bad(now).is_some() {
            self.stats.estimator_flag_ticks += 1;
            if est.is_ok() {
                est = Err(NoState::Uncertain);
            }
        }
        if let Ok(s) = &est {
            self.heading = s.x[8];
        }
        if let Some(p) = &mut self.pipeline {
            if let Ok(s) = &est {
                p.set_attitude(Attitude { phi: s.x[6], theta: s.x[7], psi: s.x[8] });
            }
            p.drain(&mut ib.pitot, now);
        } else {
            while !ib.pitot.is_empty() {
                let _ = crate::wind::PressureSource::poll(&mut ib.pitot, now);
            }
        }
        let (n, total) = ib.acks_since(self.acks_seen, &mut self.acks);
        self.acks_seen = total;
        self.round_trip.read(&ib.timesync);
        Some(Snapshot {
            estimate: est,
            autopilot: ib.autopilot,
            arrivals: ib.arrivals,
            pitot_wire: ib.pitot_in.wire,
            n_acks: n,
            hover_param: ib.hover_throttle,
            pitot_in: ib.pitot_in,
            px4_params: ib.px4_params,
            clock: ib.telemetry.clock,
            sequence: ib.sequence,
            clock_resets: ib.telemetry.clock.resets(),
            px4: ib.px4,
            hover: ib.hover.measure(now),
        })
    }

    /// Step 2: the new acks that answer our mode and arm requests (addressed to our system
    /// and component: PX4 sends every ack on every link, a ground station's refusal is not
    /// ours) and are refusals; an accepted DO_SET_MODE of ours is the mode from now on
    /// ([`crate::mavlink::px4::offboard::Offboard::mode_accepted`]).
    pub(super) fn read_acks(&mut self, now: f64, n_acks: usize) -> Rejected {
        let own = (self.cfg.companion.system_id, self.cfg.companion.component_id);
        let mut rejected = Rejected::default();
        for k in 0..n_acks {
            let a = self.acks[k];
            let ok =
                a.result == MavResult::MAV_RESULT_ACCEPTED as u8 || a.result == MavResult::MAV_RESULT_IN_PROGRESS as u8;
            if !a.is_for(own) {
                continue;
            }
            if a.result == MavResult::MAV_RESULT_ACCEPTED as u8 && a.command == MavCmd::MAV_CMD_DO_SET_MODE as u32 {
                // PX4 switched when it accepted: the mode is ours from now, not from its next
                // heartbeat up to a second later.
                self.offboard.mode_accepted(now);
            }
            if ok {
                continue;
            }
            if a.command == MavCmd::MAV_CMD_DO_SET_MODE as u32 {
                rejected.set_mode = true;
            } else if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM as u32 {
                rejected.arm = true;
            } else {
                continue;
            }
            self.stats.rejected_acks += 1;
        }
        rejected
    }
}
