//! A model of the boom-mounted DLVR pitot, for tests and the simulator: the true along-boom wind
//! and the vehicle's attitude and motion in, the sensor's I2C frame bytes out.
//!
//! What it models:
//! - the relative airspeed at the tip: the wind plus the tip's own velocity along the boom axis;
//! - the probe's angle fall-off: `dp = 1/2 rho Cp(alpha) v^2` (sign kept), with the model
//!   file's `Cp` table as the true probe inside its range and, beyond the last tabulated angle,
//!   a linear fall-off to zero at 90 deg (the pipeline refuses those angles; the sensor still
//!   reads something);
//! - vibration noise: additive Gaussian pressure noise of `noise_pa` rms (the caller supplies a
//!   standard normal draw, so any random generator or a fixed sequence can drive it; see
//!   [`standard_normal`]);
//! - a constant pressure offset (zero by default) and the DLVR's quantization to 14-bit counts
//!   (0.38 Pa per count on the L10D), saturating at the count range like the real part.

use super::airspeed::{Attitude, Motion, boom_wind_angle, tip_velocity_along_boom};
use super::cp::CpTable;
use super::dlvr::{Dlvr, DlvrStatus};
use windmpc_model::Model;

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct DlvrSensorModel {
    pub dlvr: Dlvr,
    /// kg/m^3.
    pub air_density: f64,
    /// The true probe's `Cp(alpha)` inside the table's range.
    pub cp: CpTable,
    /// Pa rms of the vibration noise.
    pub noise_pa: f64,
    /// Pa, constant zero error.
    pub offset_pa: f64,
    /// degC, reported in the frame's temperature bytes.
    pub temperature_c: f64,
    /// m, body FRD position of the probe.
    pub tip_position_body: [f64; 3],
    /// rad, heading the wind comes from (`None`: aligned with the vehicle's heading).
    pub wind_from_heading: Option<f64>,
}

impl DlvrSensorModel {
    /// The model file's sensor (range, Cp table, boom, air density) with `noise_pa` rms noise.
    pub fn from_model(model: &Model, noise_pa: f64) -> DlvrSensorModel {
        let p = &model.pitot;
        DlvrSensorModel {
            dlvr: Dlvr::new(p.full_scale),
            air_density: model.environment.air_density,
            cp: CpTable::new(&p.cp_alpha_deg, &p.cp_value)
                .unwrap_or_else(|_| CpTable::new(&[0.0, 90.0], &[1.0, 1.0]).expect("constant table is valid")),
            noise_pa,
            offset_pa: 0.0,
            temperature_c: 20.0,
            tip_position_body: [model.boom.length, 0.0, 0.0],
            wind_from_heading: None,
        }
    }

    /// The true `Cp` at `alpha` (rad, any sign): the table inside, a linear fall-off to zero at
    /// 90 deg beyond it, and for flow from behind (`|alpha| > 90 deg`) minus the mirrored value.
    pub fn true_cp(&self, alpha: f64) -> f64 {
        let a = alpha.abs();
        if a > std::f64::consts::FRAC_PI_2 {
            return -self.true_cp(std::f64::consts::PI - a.min(std::f64::consts::PI));
        }
        if let Some(c) = self.cp.cp(a) {
            return c;
        }
        let a_max = self.cp.max_alpha();
        if a < a_max {
            // Below the table's first angle: use its first value.
            return self.cp.cp(self.cp.min_alpha()).unwrap_or(1.0);
        }
        let c_max = self.cp.cp(a_max).unwrap_or(1.0);
        let frac = ((std::f64::consts::FRAC_PI_2 - a) / (std::f64::consts::FRAC_PI_2 - a_max)).clamp(0.0, 1.0);
        c_max * frac
    }

    /// The differential pressure (Pa, before quantization) for a relative `airspeed` along the
    /// probe (m/s, positive into the probe) at angle `alpha`, with noise `normal * noise_pa`.
    pub fn dp(&self, airspeed: f64, alpha: f64, normal: f64) -> f64 {
        0.5 * self.air_density * self.true_cp(alpha) * airspeed * airspeed.abs()
            + self.offset_pa
            + self.noise_pa * normal
    }

    /// The frame for a relative airspeed and angle (see [`DlvrSensorModel::dp`]).
    pub fn frame(&self, airspeed: f64, alpha: f64, normal: f64) -> [u8; 4] {
        let count = self.dlvr.pa_to_count(self.dp(airspeed, alpha, normal));
        self.dlvr.encode(DlvrStatus::Ok, count, self.temperature_c)
    }

    /// The frame for the true along-boom wind `wind` (m/s, positive coming from ahead of the
    /// boom) seen from a vehicle with this attitude and motion.
    pub fn frame_for_wind(&self, wind: f64, attitude: &Attitude, motion: &Motion, normal: f64) -> [u8; 4] {
        let airspeed = wind + tip_velocity_along_boom(attitude, motion, self.tip_position_body);
        self.frame(airspeed, boom_wind_angle(attitude, self.wind_from_heading), normal)
    }

    /// The same frame with status "stale" (what a too-early read returns).
    pub fn stale(frame: [u8; 4]) -> [u8; 4] {
        [(frame[0] & 0x3F) | 0x80, frame[1], frame[2], frame[3]]
    }

    /// The same frame with status "fault".
    pub fn fault(frame: [u8; 4]) -> [u8; 4] {
        [frame[0] | 0xC0, frame[1], frame[2], frame[3]]
    }
}

/// A standard normal draw from two independent uniforms in (0, 1] and [0, 1) (Box-Muller).
pub fn standard_normal(u1: f64, u2: f64) -> f64 {
    let u1 = if u1 > 0.0 { u1 } else { f64::MIN_POSITIVE };
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::super::airspeed::{airspeed_from_dp, dp_from_airspeed};
    use super::*;

    fn model() -> Model {
        Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/s500.toml")).unwrap()
    }

    #[test]
    fn noiseless_frames_quantize_to_within_half_a_count() {
        let s = DlvrSensorModel::from_model(&model(), 0.0);
        for v in [-5.0, 0.0, 1.0, 4.0, 7.0, 20.0] {
            let r = s.dlvr.decode(&s.frame(v, 0.0, 0.0)).unwrap();
            let dp = dp_from_airspeed(v, s.air_density, 1.0);
            assert!((r.dp_pa - dp).abs() <= 0.5 * s.dlvr.pa_per_count() + 1e-12, "{v}");
            assert!(r.dp_pa * dp >= 0.0);
        }
    }

    #[test]
    fn cp_fall_off_and_reverse_flow() {
        let s = DlvrSensorModel::from_model(&model(), 0.0);
        assert_eq!(s.true_cp(0.0), 1.0);
        assert!((s.true_cp(30f64.to_radians()) - 0.85).abs() < 1e-12);
        assert!((s.true_cp(65f64.to_radians()) - 0.31).abs() < 1e-12);
        assert_eq!(s.true_cp(std::f64::consts::FRAC_PI_2), 0.0);
        assert_eq!(s.true_cp(std::f64::consts::PI), -1.0);
        // A 4 m/s wind at 30 deg reads 4 sqrt(0.85).
        let dp = s.dp(4.0, 30f64.to_radians(), 0.0);
        assert!((airspeed_from_dp(dp, s.air_density) - 4.0 * 0.85f64.sqrt()).abs() < 1e-12);
        assert!(s.dp(-4.0, 0.0, 0.0) < 0.0);
    }

    #[test]
    fn motion_adds_to_the_airspeed_and_status_helpers_set_bits() {
        let s = DlvrSensorModel::from_model(&model(), 0.0);
        let level = Attitude::default();
        let moving = Motion { velocity_ned: [2.0, 0.0, 0.0], body_rates: [0.0; 3] };
        let a = s.dlvr.decode(&s.frame_for_wind(2.0, &level, &moving, 0.0)).unwrap();
        let b = s.dlvr.decode(&s.frame(4.0, 0.0, 0.0)).unwrap();
        assert_eq!(a, b);
        let f = s.frame(4.0, 0.0, 0.0);
        assert!(s.dlvr.decode(&DlvrSensorModel::stale(f)).is_err());
        assert!(s.dlvr.decode(&DlvrSensorModel::fault(f)).is_err());
        assert!((standard_normal(0.5, 0.0) - (2.0 * 2f64.ln()).sqrt()).abs() < 1e-15);
        assert!(standard_normal(0.0, 0.0).is_finite());
    }
}
