//! The state estimate `x = [px, py, pz, vx, vy, vz, phi, theta, psi]` from the autopilot's
//! telemetry, with each part's sample time in our clock and a staleness check.
//!
//! Sources, by [`StateSource`]:
//! - `ODOMETRY` (#331): position and quaternion in `frame_id` (`MAV_FRAME_LOCAL_NED` or
//!   `MAV_FRAME_LOCAL_FRD`), velocity in `child_frame_id`: `MAV_FRAME_LOCAL_NED`/`LOCAL_FRD`
//!   as is, `MAV_FRAME_BODY_FRD` rotated into the local frame with the message's own
//!   quaternion. Covariances are not read (PX4 sends NaN for unknown entries, which is normal).
//! - `LOCAL_POSITION_NED` (#32) + `ATTITUDE_QUATERNION` (#31): position/velocity and attitude,
//!   with their own sample times; the state's time is the older of the two.
//!
//! `Auto` uses ODOMETRY while it keeps arriving (newer than the staleness limit) and the pair
//! otherwise. Every sample time comes from the shared [`ClockMap`] (see [`crate::mavlink::px4::clock`]). A
//! message with a non-finite field, an unknown frame or a degenerate quaternion is rejected and
//! counted; it never reaches the state. The attitude is returned as ZYX Euler angles (the
//! model's `phi, theta, psi`).

use crate::mavlink::px4::clock::ClockMap;

/// Which telemetry builds the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StateSource {
    /// ODOMETRY while it arrives, else LOCAL_POSITION_NED + ATTITUDE_QUATERNION.
    Auto,
    /// ODOMETRY only.
    Odometry,
    /// LOCAL_POSITION_NED + ATTITUDE_QUATERNION only.
    LocalPosition,
}

/// `MAV_FRAME_LOCAL_NED`.
pub const FRAME_LOCAL_NED: u8 = 1;
/// `MAV_FRAME_BODY_FRD`.
pub const FRAME_BODY_FRD: u8 = 12;
/// `MAV_FRAME_LOCAL_FRD`.
pub const FRAME_LOCAL_FRD: u8 = 20;

/// One timestamped part of the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// The value.
    pub value: T,
    /// s, the sample time in our clock.
    pub t: f64,
}

/// Position and velocity (NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosVel {
    /// m NED, the position.
    pub p: [f64; 3],
    /// m/s NED, the velocity.
    pub v: [f64; 3],
}

/// ZYX Euler angles and body rates (FRD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeRates {
    /// rad, ZYX Euler angles.
    pub euler: [f64; 3],
    /// rad/s, body rates (FRD).
    pub rates: [f64; 3],
}

/// Why a telemetry message was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TelemetryReject {
    /// A NaN or infinite value.
    NonFinite,
    /// A quaternion far from unit length.
    BadQuaternion,
    /// A frame other than local NED or FRD (and, for ODOMETRY's velocity, body FRD).
    UnsupportedFrame,
    /// Not newer than the stream's last sample (a duplicate, or reordered on the link): the
    /// newer sample is kept.
    OutOfOrder,
}

/// The streams whose sample times must increase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stream {
    Odometry = 0,
    LocalPosition = 1,
    Attitude = 2,
}

/// The latest usable telemetry, as the link thread stores it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StateStreams {
    /// The autopilot-to-our-clock map of the stamps.
    pub clock: ClockMap,
    /// The last ODOMETRY: its position and velocity, its attitude and rates.
    pub odometry: Option<(Stamped<PosVel>, Stamped<AttitudeRates>)>,
    /// The last `ODOMETRY.reset_counter`.
    pub odometry_resets: u8,
    /// m^2, the largest position variance of the last `ODOMETRY` (`pose_covariance` x, y, z;
    /// NaN when the autopilot gives none).
    pub odometry_variance: f64,
    /// m, an `ODOMETRY` position standard deviation above this makes the estimate
    /// [`NoState::Uncertain`] (`telemetry.max_position_std`; 0: not checked).
    pub max_position_std: f64,
    /// The last LOCAL_POSITION_NED.
    pub local_position: Option<Stamped<PosVel>>,
    /// The last ATTITUDE_QUATERNION.
    pub attitude: Option<Stamped<AttitudeRates>>,
    /// Samples rejected ([`TelemetryReject`]).
    pub rejected: u64,
    /// Samples dropped as duplicates or reordered ([`TelemetryReject::OutOfOrder`]).
    pub out_of_order: u64,
    /// The autopilot time (s) of each stream's last sample.
    last_remote: [Option<f64>; 3],
}

/// A state estimate ready for the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Px4Estimate {
    /// The MPC's state `[p, v, phi, theta, psi]`.
    pub x: [f64; 9],
    /// Body rates (FRD), for the pitot motion compensation and the log.
    pub rates: [f64; 3],
    /// s, the oldest part's sample time (our clock).
    pub t: f64,
    /// From ODOMETRY (else the pair).
    pub from_odometry: bool,
    /// `ODOMETRY.reset_counter` (the estimator's resets; `None` from the pair).
    pub reset_counter: Option<u8>,
}

impl Px4Estimate {
    /// The estimate as the per-tick rules read it (`control::supervisor`).
    pub fn sample(&self) -> crate::control::supervisor::Sample {
        crate::control::supervisor::Sample {
            t: self.t,
            x: self.x,
            reset_counter: self.reset_counter,
            rates: self.rates,
        }
    }
}

/// Why there is no usable state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoState {
    /// Nothing received yet.
    NoData,
    /// The newest data is older than the limit.
    Stale,
    /// The estimator says its position is no better than `telemetry.max_position_std`
    /// (ODOMETRY's covariance: it lost its GPS or motion capture and dead-reckons).
    Uncertain,
}

impl StateStreams {
    /// `ODOMETRY` fields, `time_usec` as sent; `t_rx` our receive time.
    #[allow(clippy::too_many_arguments)]
    pub fn on_odometry(
        &mut self,
        time_usec: u64,
        frame_id: u8,
        child_frame_id: u8,
        p: [f32; 3],
        q: [f32; 4],
        v: [f32; 3],
        rates: [f32; 3],
        reset_counter: u8,
        position_variance: f32,
        t_rx: f64,
    ) -> Result<(), TelemetryReject> {
        let remote = time_usec as f64 * 1e-6;
        let r = (|| {
            self.in_order(Stream::Odometry, remote)?;
            if !(frame_id == FRAME_LOCAL_NED || frame_id == FRAME_LOCAL_FRD) {
                return Err(TelemetryReject::UnsupportedFrame);
            }
            let p = finite3(p)?;
            let v = finite3(v)?;
            let rates = finite3(rates)?;
            let q = unit_quaternion(q)?;
            let v = match child_frame_id {
                FRAME_LOCAL_NED | FRAME_LOCAL_FRD => v,
                FRAME_BODY_FRD => rotate(&q, v),
                _ => return Err(TelemetryReject::UnsupportedFrame),
            };
            let t = self.clock.observe(remote, t_rx);
            Ok((
                Stamped { value: PosVel { p, v }, t },
                Stamped { value: AttitudeRates { euler: euler_zyx(&q), rates }, t },
            ))
        })();
        let r = r.map(|o| {
            self.odometry = Some(o);
            self.odometry_resets = reset_counter;
            self.odometry_variance = f64::from(position_variance);
            self.last_remote[Stream::Odometry as usize] = Some(remote);
        });
        self.store(r)
    }

    /// `LOCAL_POSITION_NED` fields.
    pub fn on_local_position(
        &mut self,
        time_boot_ms: u32,
        p: [f32; 3],
        v: [f32; 3],
        t_rx: f64,
    ) -> Result<(), TelemetryReject> {
        let remote = f64::from(time_boot_ms) * 1e-3;
        let r = self.in_order(Stream::LocalPosition, remote);
        let r = r.and_then(|()| finite3(p)).and_then(|p| Ok((p, finite3(v)?)));
        let r = r.map(|(p, v)| {
            let t = self.clock.observe(remote, t_rx);
            self.local_position = Some(Stamped { value: PosVel { p, v }, t });
            self.last_remote[Stream::LocalPosition as usize] = Some(remote);
        });
        self.store(r)
    }

    /// `ATTITUDE_QUATERNION` fields (`q1..q4` = w, x, y, z).
    pub fn on_attitude_quaternion(
        &mut self,
        time_boot_ms: u32,
        q: [f32; 4],
        rates: [f32; 3],
        t_rx: f64,
    ) -> Result<(), TelemetryReject> {
        let remote = f64::from(time_boot_ms) * 1e-3;
        let r = self.in_order(Stream::Attitude, remote);
        let r = r.and_then(|()| unit_quaternion(q)).and_then(|q| Ok((q, finite3(rates)?)));
        let r = r.map(|(q, rates)| {
            let t = self.clock.observe(remote, t_rx);
            self.attitude = Some(Stamped { value: AttitudeRates { euler: euler_zyx(&q), rates }, t });
            self.last_remote[Stream::Attitude as usize] = Some(remote);
        });
        self.store(r)
    }

    /// A sample at autopilot time `remote` is newer than the stream's last one, or the
    /// autopilot's clock went back by more than [`crate::mavlink::px4::clock::RESET_JUMP`] (it restarted).
    fn in_order(&self, stream: Stream, remote: f64) -> Result<(), TelemetryReject> {
        match self.last_remote[stream as usize] {
            Some(last) if remote <= last && remote >= last - crate::mavlink::px4::clock::RESET_JUMP => {
                Err(TelemetryReject::OutOfOrder)
            }
            _ => Ok(()),
        }
    }

    fn store(&mut self, r: Result<(), TelemetryReject>) -> Result<(), TelemetryReject> {
        match r {
            Err(TelemetryReject::OutOfOrder) => self.out_of_order += 1,
            Err(_) => self.rejected += 1,
            Ok(()) => {}
        }
        r
    }

    /// The state at `now` from `source`, if its parts are at most `max_age` old.
    pub fn estimate(&self, source: StateSource, now: f64, max_age: f64) -> Result<Px4Estimate, NoState> {
        let fresh = |t: f64| now - t <= max_age;
        let resets = self.odometry_resets;
        let from_odometry = |(pv, att): (Stamped<PosVel>, Stamped<AttitudeRates>)| Px4Estimate {
            reset_counter: Some(resets),
            ..compose(pv, att, true)
        };
        let pair = match (self.local_position, self.attitude) {
            (Some(pv), Some(att)) => Some(compose(pv, att, false)),
            _ => None,
        };
        // An estimator that says it no longer knows where it is: not the pair either (the same
        // estimator's LOCAL_POSITION_NED, which carries no covariance).
        let limit = self.max_position_std;
        if limit > 0.0
            && source != StateSource::LocalPosition
            && self.odometry.is_some_and(|(pv, _)| fresh(pv.t))
            && self.odometry_variance > limit * limit
        {
            return Err(NoState::Uncertain);
        }
        let candidate = match source {
            StateSource::Odometry => self.odometry.map(from_odometry),
            StateSource::LocalPosition => pair,
            StateSource::Auto => match self.odometry.map(from_odometry) {
                Some(o) if fresh(o.t) => Some(o),
                o => pair.or(o),
            },
        };
        match candidate {
            None => Err(NoState::NoData),
            Some(s) if fresh(s.t) => Ok(s),
            Some(_) => Err(NoState::Stale),
        }
    }
}

fn compose(pv: Stamped<PosVel>, att: Stamped<AttitudeRates>, from_odometry: bool) -> Px4Estimate {
    let [px, py, pz] = pv.value.p;
    let [vx, vy, vz] = pv.value.v;
    let [phi, theta, psi] = att.value.euler;
    Px4Estimate {
        x: [px, py, pz, vx, vy, vz, phi, theta, psi],
        rates: att.value.rates,
        t: pv.t.min(att.t),
        from_odometry,
        reset_counter: None,
    }
}

fn finite3(v: [f32; 3]) -> Result<[f64; 3], TelemetryReject> {
    let v = v.map(f64::from);
    if v.iter().all(|x| x.is_finite()) { Ok(v) } else { Err(TelemetryReject::NonFinite) }
}

/// `q = [w, x, y, z]` normalized; rejects non-finite or far-from-unit quaternions.
fn unit_quaternion(q: [f32; 4]) -> Result<[f64; 4], TelemetryReject> {
    let q = q.map(f64::from);
    if !q.iter().all(|x| x.is_finite()) {
        return Err(TelemetryReject::NonFinite);
    }
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(0.5..=1.5).contains(&n) {
        return Err(TelemetryReject::BadQuaternion);
    }
    Ok(q.map(|x| x / n))
}

/// ZYX Euler angles `[phi, theta, psi]` of the rotation body -> local given by `q`.
pub fn euler_zyx(q: &[f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    let phi = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let theta = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let psi = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [phi, theta, psi]
}

/// The quaternion `[w, x, y, z]` of ZYX Euler angles (the inverse of [`euler_zyx`]).
pub fn quaternion_zyx(euler: &[f64; 3]) -> [f64; 4] {
    let (sr, cr) = (0.5 * euler[0]).sin_cos();
    let (sp, cp) = (0.5 * euler[1]).sin_cos();
    let (sy, cy) = (0.5 * euler[2]).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

/// `v` rotated by `q` (body -> local).
fn rotate(q: &[f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    let r = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ];
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q32(e: [f64; 3]) -> [f32; 4] {
        quaternion_zyx(&e).map(|v| v as f32)
    }

    #[test]
    fn euler_round_trips_and_body_velocity_is_rotated() {
        let e = [0.1, -0.2, 2.5];
        let back = euler_zyx(&quaternion_zyx(&e));
        for i in 0..3 {
            assert!((back[i] - e[i]).abs() < 1e-12);
        }
        // Heading 90 deg: body forward velocity is NED east.
        let mut t = StateStreams::default();
        let yaw90 = q32([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        t.on_odometry(
            1_000_000,
            FRAME_LOCAL_NED,
            FRAME_BODY_FRD,
            [1.0, 2.0, -3.0],
            yaw90,
            [1.0, 0.0, 0.0],
            [0.0; 3],
            0,
            f32::NAN,
            5.0,
        )
        .unwrap();
        let s = t.estimate(StateSource::Auto, 5.0, 0.1).unwrap();
        assert!(s.from_odometry);
        assert!((s.x[3]).abs() < 1e-6 && (s.x[4] - 1.0).abs() < 1e-6);
        assert_eq!(s.x[2], -3.0);
    }

    #[test]
    fn an_estimator_that_lost_its_position_is_uncertain_and_its_pair_is_not_taken() {
        let mut t = StateStreams { max_position_std: 0.5, ..StateStreams::default() };
        let q = q32([0.0; 3]);
        let odo = |t: &mut StateStreams, us: u64, var: f32, rx: f64| {
            t.on_odometry(us, FRAME_LOCAL_NED, FRAME_LOCAL_NED, [0.0; 3], q, [0.0; 3], [0.0; 3], 0, var, rx).unwrap()
        };
        t.on_local_position(900, [0.0; 3], [0.0; 3], 0.9).unwrap();
        t.on_attitude_quaternion(900, q, [0.0; 3], 0.9).unwrap();
        odo(&mut t, 1_000_000, 0.01, 1.0);
        assert!(t.estimate(StateSource::Auto, 1.0, 0.1).is_ok(), "0.1 m std: certain");
        odo(&mut t, 1_100_000, 0.5 * 0.5 + 0.01, 1.1);
        assert_eq!(t.estimate(StateSource::Auto, 1.1, 0.1), Err(NoState::Uncertain));
        assert_eq!(t.estimate(StateSource::Odometry, 1.1, 0.1), Err(NoState::Uncertain));
        // The pair alone has no covariance to judge.
        assert!(t.estimate(StateSource::LocalPosition, 0.95, 0.1).is_ok());
        // Unknown covariance (NaN) is not a loss; the gate off (0) checks nothing.
        odo(&mut t, 1_200_000, f32::NAN, 1.2);
        assert!(t.estimate(StateSource::Auto, 1.2, 0.1).is_ok());
        odo(&mut t, 1_300_000, 100.0, 1.3);
        t.max_position_std = 0.0;
        assert!(t.estimate(StateSource::Auto, 1.3, 0.1).is_ok());
    }

    #[test]
    fn pair_is_as_old_as_its_older_part_and_goes_stale() {
        let mut t = StateStreams::default();
        assert_eq!(t.estimate(StateSource::Auto, 0.0, 0.1), Err(NoState::NoData));
        t.on_local_position(1000, [1.0, 0.0, -2.0], [0.0; 3], 10.0).unwrap();
        t.on_attitude_quaternion(1020, q32([0.0, 0.0, 0.3]), [0.0; 3], 10.02).unwrap();
        let s = t.estimate(StateSource::Auto, 10.05, 0.1).unwrap();
        assert!(!s.from_odometry);
        assert!((s.t - 10.0).abs() < 1e-9);
        assert!((s.x[8] - 0.3).abs() < 1e-6);
        assert_eq!(t.estimate(StateSource::Auto, 10.2, 0.1), Err(NoState::Stale));
        assert_eq!(t.estimate(StateSource::Odometry, 10.05, 0.1), Err(NoState::NoData));
    }

    #[test]
    fn bad_telemetry_is_rejected_and_counted() {
        let mut t = StateStreams::default();
        assert_eq!(t.on_local_position(1, [f32::NAN, 0.0, 0.0], [0.0; 3], 1.0), Err(TelemetryReject::NonFinite));
        assert_eq!(t.on_attitude_quaternion(1, [0.0; 4], [0.0; 3], 1.0), Err(TelemetryReject::BadQuaternion));
        assert_eq!(
            t.on_odometry(1, 0, FRAME_LOCAL_NED, [0.0; 3], [1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0; 3], 0, f32::NAN, 1.0),
            Err(TelemetryReject::UnsupportedFrame)
        );
        assert_eq!(t.rejected, 3);
        assert!(t.local_position.is_none() && t.attitude.is_none() && t.odometry.is_none());
    }
}
