//! The PX4 offboard link: everything `windmpc fly` does on MAVLink.
//!
//! # What this module owns, by role
//!
//! - [`link`]: the link (transports, byte streams, signing, the admission gate);
//! - [`px4`]: PX4's side (the inbox, the estimate, the clock map, the round trip, the offboard
//!   state machine, setpoints, the requests);
//! - [`flight`]: the flight application ([`flight::Flight`], its config, the flight log, the
//!   pitot reader, the lifecycle: the loop, the stop, the in-control marker, the signing
//!   timestamp).
//!
//! The per-tick rules the flight flies by (reference, estimator resets, heading, QP time budget,
//! deadline misses, the too-slow link, the stale state) are the control layer's
//! ([`crate::control::supervisor`]), which the simulator flies too.
//!
//! # Data flow
//!
//! ```text
//! autopilot --MAVLink--> link rx thread: frame -> Gate (signature, identity) -> Inbox
//!    HEARTBEAT -> mode, armed      COMMAND_ACK -> acks      SCALED_PRESSURE -> pitot queue
//!    ODOMETRY | LOCAL_POSITION_NED + ATTITUDE_QUATERNION -> StateStreams (ClockMap times)
//! control thread, every Ts: Inbox -> state estimate (stale?) -> wind pipeline -> preview
//!    -> Offboard machine -> Supervisor + Controller (feedback) -> RateSetpoint -> SET_ATTITUDE_TARGET
//!    -> requests (DO_SET_MODE, ARM, SET_MESSAGE_INTERVAL), HEARTBEAT 1 Hz, log row
//! ```
//!
//! # Invariants
//!
//! - Only frames from the autopilot's system/component id (configured, or the first autopilot
//!   heard) reach the inbox; with signing on, only validly signed MAVLink 2 frames. Every other
//!   frame is dropped and counted ([`link::LinkStats`]). On `udpin`, replies go to the
//!   autopilot's address (its first admitted datagram's), so strangers cannot redirect our
//!   setpoints.
//! - Setpoints flow only while the [`px4::offboard::Offboard`] machine says so: never before the
//!   autopilot is heard, never after the pilot leaves OFFBOARD (stopped on the first tick that
//!   sees the heartbeat) or after a hand-over; during a hand-over they never lapse while PX4
//!   shows OFFBOARD (the MPC's, its shifted plan, then level attitude at hover thrust), up to
//!   `handover_timeout`. No mode request after PX4 or the pilot shows a mode of its own.
//! - The thrust sent is in `[thrust.min, thrust.max]` within `[0, 1]`; rates are finite.
//! - No tick allocates; no input on the link can make a tick panic.
//!
//! # Bad input, and the answer to each
//!
//! | input | answer |
//! | --- | --- |
//! | random bytes, truncated frame, wrong CRC | skipped by the frame decoder, never decoded |
//! | unknown message id, undecodable enum | `unparsable`, dropped |
//! | another system/component id | `other_system`, dropped |
//! | signing on: unsigned / MAVLink 1 / bad signature / replay | `unsigned` / `bad_signature`, dropped |
//! | telemetry with NaN, bad quaternion, unknown frame | rejected, the previous state is kept |
//! | state older than `telemetry.state_timeout` | stale: shifted previous solution, then hand-over |
//! | solver failure | shifted previous solution for `max_fallback_steps`, then hand-over |
//! | degraded preview | zero preview (the wind-unaware MPC) |
//! | no admitted frame for `heartbeat_timeout` | setpoints stop; the sequence restarts when it is back |
//! | DO_SET_MODE / ARM rejected (ack addressed to us) | retried every `retry_interval`, at most `max_requests`, then passive |
//! | hand-over mode refused | the next of Hold, Position, Land (`handover_mode = "auto"`) |
//! | reordered or duplicated telemetry / heartbeat | dropped (per-stream sample time, sequence number) |
//! | estimator reset (reset counter, position jump) | the reference moves by the jump |
//! | yaw reset (reset counter, heading jump beyond the yaw rate) | the heading reference moves by the jump |
//! | landed, taking off, landing, a mode not in `offboard.takeover`, EKF2's flags bad | OFFBOARD not requested; the reason said |
//! | ESTIMATOR_STATUS without the position flags (or CONST_POS_MODE) | an unusable state: the fallback, then the hand-over |

pub mod flight;
pub mod link;
pub mod px4;
