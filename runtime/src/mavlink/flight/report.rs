//! What `fly` reports: each tick's [`TickReport`] (the status line, the log row, the tests),
//! the flight's counters ([`FlightStats`]) and the log words of what was sent and of the
//! preview's status.
use super::log::{Px4Columns, Row};
use crate::mavlink::px4::Px4Mode;
use crate::mavlink::px4::estimate::Px4Estimate;
use crate::mavlink::px4::offboard::{Event, Phase};
use crate::mavlink::px4::setpoint::RateSetpoint;
use crate::wind::{Pipeline, PreviewStatus};
use mpc_generated::{NU, NX};

/// Counters over the flight.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlightStats {
    /// Ticks run.
    pub ticks: u64,
    /// Setpoints sent (the MPC's and level ones).
    pub setpoints_sent: u64,
    /// Ticks the MPC was in control (PX4 in OFFBOARD on our account).
    pub in_control_ticks: u64,
    /// Steps the solver failed on a fresh state (the fallback flew).
    pub solver_failures: u64,
    /// Ticks without a fresh state (stale, none or unusable).
    pub stale_ticks: u64,
    /// Ticks that flew the shifted previous solution.
    pub fallback_ticks: u64,
    /// Ticks whose preview was degraded (the zero preview flew).
    pub degraded_preview_ticks: u64,
    /// Ticks whose work, state to setpoint, took longer than `deadline` of the period.
    pub deadline_misses: u64,
    /// Feedback steps cut for the deadline: skipped (no time left for one QP iteration) or
    /// stopped at the iteration cap the time left allowed; the fallback flew instead.
    pub deadline_cuts: u64,
    /// Hand-overs after `max_deadline_misses` misses in a row.
    pub deadline_handovers: u64,
    /// Ticks that started a whole period late (the schedule skipped ahead).
    pub late_ticks: u64,
    /// Hand-overs to PX4 (every cause, a deliberate stop included).
    pub handovers: u64,
    /// Our mode and arm requests the autopilot refused (acks addressed to us).
    pub rejected_acks: u64,
    /// Level-attitude hover setpoints sent during a hand-over (the MPC's plan used up).
    pub level_setpoints: u64,
    /// Log rows dropped because the writer thread fell behind (the queue was full).
    pub log_drops: u64,
    /// Log rows the writer could not write (a failed write: a full disk), known at the close.
    pub log_lost: u64,
    /// Estimator resets followed by moving the reference.
    pub estimator_resets: u64,
    /// Hand-overs because the link's round trip exceeded `max_round_trip`.
    pub latency_handovers: u64,
    /// Estimator yaw resets followed by moving the heading reference.
    pub heading_resets: u64,
    /// Ticks whose estimate EKF2's flags (`ESTIMATOR_STATUS`) did not vouch for.
    pub estimator_flag_ticks: u64,
    /// STATUSTEXTs sent to the ground station.
    pub gcs_texts: u64,
    /// STATUSTEXTs dropped: more events than ticks to send them in (its queue was full).
    pub gcs_texts_dropped: u64,
}

/// What one tick sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointKind {
    /// Nothing.
    None,
    /// The MPC's rates and thrust (or its shifted previous solution).
    Mpc,
    /// Level attitude at the heading, hover thrust (a hand-over without a plan).
    Level,
}

impl SetpointKind {
    /// The log word.
    pub fn name(self) -> &'static str {
        match self {
            SetpointKind::None => "none",
            SetpointKind::Mpc => "mpc",
            SetpointKind::Level => "level",
        }
    }
}

/// The preview status of a tick that prepared none.
pub(super) const NO_PREVIEW: PreviewStatus = PreviewStatus::Degraded(crate::wind::DegradedReason::NoData);

/// What one tick did (for the status line and tests).
#[derive(Debug, Clone, Copy)]
pub struct TickReport {
    /// s, the tick's time (since the start).
    pub t: f64,
    /// The offboard sequence's phase after the tick.
    pub phase: Phase,
    /// PX4's mode as its heartbeat shows it (`None`: not heard).
    pub mode: Option<Px4Mode>,
    /// PX4 shows itself armed.
    pub armed: bool,
    /// The fresh state the tick stepped on (`None`: stale or none).
    pub state: Option<Px4Estimate>,
    /// The reference `[p, v, phi, theta, psi]`.
    pub xref: [f64; NX],
    /// What was sent (a level setpoint shows as zero rates and its thrust).
    pub setpoint: Option<RateSetpoint>,
    /// What kind of setpoint was sent.
    pub setpoint_kind: SetpointKind,
    /// The MPC's input `[T (N), wx, wy, wz (rad/s)]` (NaN: none).
    pub u: [f64; NU],
    /// The preview's status for the next period.
    pub preview: PreviewStatus,
    /// m/s, the preview's first value.
    pub preview_w0: f64,
    /// s, the pipeline's probe-to-vehicle delay (NaN without a pipeline).
    pub tau: f64,
    /// us, the feedback phase (state to command).
    pub solve_us: f64,
    /// us, the preparation phase (after the send).
    pub prepare_us: f64,
    /// What happened this tick, if anything (one event a tick).
    pub event: Option<Event>,
    /// The autopilot's frames lost so far (0..1, from sequence numbers).
    pub link_loss: f64,
    /// QP iterations of this tick's feedback step (0 when none ran): the solve's cost as a
    /// count, which a lockstep test can bound where wall time cannot be.
    pub qp_iterations: usize,
    /// s, the link's typical `TIMESYNC` round trip (NaN until measured; `round_trip`).
    pub round_trip: f64,
}

impl TickReport {
    /// A tick that did nothing (the inbox unreadable, a stop's own report) at `now`.
    pub(super) fn idle(now: f64, phase: Phase, xref: [f64; NX], round_trip: f64) -> TickReport {
        TickReport {
            t: now,
            phase,
            mode: None,
            armed: false,
            state: None,
            xref,
            setpoint: None,
            setpoint_kind: SetpointKind::None,
            u: [f64::NAN; NU],
            preview: NO_PREVIEW,
            preview_w0: 0.0,
            tau: f64::NAN,
            solve_us: f64::NAN,
            prepare_us: f64::NAN,
            event: None,
            link_loss: 0.0,
            qp_iterations: 0,
            round_trip,
        }
    }

    /// The log row of this tick: `xref` the reference, `pipeline` the wind pipeline (its last
    /// reading), `preview_w0` the preview's first value, and the feedback's solver status,
    /// fallback steps and deadline miss (the appended PX4 columns unset: the flight fills them).
    pub(super) fn row(
        &self,
        xref: &[f64; NX],
        pipeline: Option<&Pipeline>,
        preview_w0: f64,
        solver_status: &'static str,
        fallback_steps: usize,
        deadline_miss: bool,
    ) -> Row<'static> {
        let report = self;
        let (v_raw, v_filt) = match pipeline.and_then(Pipeline::last_estimate) {
            Some(e) => (e.v_raw, e.v_filtered),
            None => (f64::NAN, f64::NAN),
        };
        let now = report.t;
        Row {
            t: now,
            phase: report.phase.name(),
            mode: report.mode.map_or("none", Px4Mode::name),
            armed: report.armed,
            x: report.state.map_or([f64::NAN; NX], |s| s.x),
            state_age: report.state.map_or(f64::NAN, |s| now - s.t),
            xref: [xref[0], xref[1], xref[2], xref[8]],
            sent: report.setpoint.is_some(),
            u: report.u,
            thrust_norm: report.setpoint.map_or(f64::NAN, |s| s.thrust),
            pitot_raw: v_raw,
            pitot_filtered: v_filt,
            preview_w0,
            preview_status: preview_name(report.preview),
            tau: report.tau,
            solve_us: report.solve_us,
            prepare_us: report.prepare_us,
            solver_status,
            fallback_steps: fallback_steps as u32,
            deadline_miss,
            setpoint: report.setpoint_kind.name(),
            link_loss: report.link_loss,
            end_reason: "",
            px4: Px4Columns::UNSET,
        }
    }
}

/// The preview status as a log word.
pub fn preview_name(s: PreviewStatus) -> &'static str {
    use crate::wind::DegradedReason as D;
    match s {
        PreviewStatus::Good => "good",
        PreviewStatus::Degraded(D::NoData) => "no_data",
        PreviewStatus::Degraded(D::Warmup) => "warmup",
        PreviewStatus::Degraded(D::Stale) => "stale",
        PreviewStatus::Degraded(D::Rejecting(_)) => "rejecting",
        PreviewStatus::Degraded(D::Gap) => "gap",
        PreviewStatus::Degraded(D::Stuck) => "stuck",
        PreviewStatus::Degraded(D::InvalidRequest) => "invalid",
    }
}
