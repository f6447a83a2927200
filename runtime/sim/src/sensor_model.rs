//! A model of the boom-mounted DLVR pitot, for tests and the simulator: the air's velocity
//! relative to the probe tip and the boom's orientation in, the sensor's I2C frame bytes out.
//!
//! It shares no angle or Cp code with the pipeline it tests, so a wrong convention in either
//! cannot cancel out: its own rotation from Euler angles, its own flow angle from the 3-D
//! relative velocity, its own `Cp` table (the plant's probe, `[simulator.probe]`), not the
//! calibration table that the pipeline inverts (`[pitot] cp_*`). Only the DLVR transfer function (counts,
//! range) is shared, because the frame format is what the two must agree on.
//!
//! What it models:
//! - the relative flow at the tip: `a` = air velocity minus tip velocity (NED), in body axes
//!   `a_b = R^T a`; the probe reads the flow coming at it along `-x_b`;
//! - the flow angle `alpha = atan2(|(a_b,y, a_b,z)|, -a_b,x)` in `[0, pi]` and the dynamic
//!   pressure `dp = 1/2 rho Cp(alpha) |a|^2`, with `Cp` from the true probe's table, the model
//!   file's `[simulator.probe]` (flow from behind, `alpha > 90 deg`, reads minus the mirrored
//!   value);
//! - vibration noise: additive Gaussian pressure noise of `noise_pa` rms (the caller supplies a
//!   standard normal draw, see [`standard_normal`]);
//! - a constant pressure offset (zero by default) and the DLVR's quantization to 14-bit counts
//!   (0.38 Pa per count on the L10D), saturating at the count range like the real part.

use windmpc_model::{Model, Probe};
use windmpc_runtime::wind::airspeed::{Attitude, Motion};
use windmpc_runtime::wind::dlvr::{Dlvr, DlvrStatus};

/// See the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct DlvrSensorModel {
    /// The DLVR's decoder, for its counts.
    pub dlvr: Dlvr,
    /// kg/m^3.
    pub air_density: f64,
    /// Pa rms of the vibration noise.
    pub noise_pa: f64,
    /// Pa, constant zero error.
    pub offset_pa: f64,
    /// degC, reported in the frame's temperature bytes.
    pub temperature_c: f64,
    /// m, body FRD position of the probe (for [`DlvrSensorModel::frame_for_wind`]).
    pub tip_position_body: [f64; 3],
    /// rad, heading the wind comes from (`None`: the vehicle's heading).
    pub wind_from_heading: Option<f64>,
    /// The true probe's response (`[simulator.probe]`).
    pub probe: Probe,
}

impl DlvrSensorModel {
    /// The model file's sensor range, boom and air density with `noise_pa` rms noise.
    pub fn from_model(model: &Model, noise_pa: f64) -> DlvrSensorModel {
        DlvrSensorModel {
            dlvr: Dlvr::new(model.pitot.full_scale),
            air_density: model.environment.air_density,
            noise_pa,
            offset_pa: 0.0,
            temperature_c: 20.0,
            tip_position_body: [model.boom.length, 0.0, 0.0],
            wind_from_heading: None,
            probe: model.simulator.probe.clone(),
        }
    }

    /// The true `Cp` at the flow angle `alpha` (rad, any sign): the table, linear in degrees;
    /// beyond 90 deg (flow from behind) minus the mirrored value.
    pub fn true_cp(&self, alpha: f64) -> f64 {
        let a = alpha.abs().to_degrees().min(180.0);
        if a > 90.0 {
            return -self.probe.cp(180.0 - a);
        }
        self.probe.cp(a)
    }

    /// The differential pressure (Pa, before quantization) for a relative `airspeed` along the
    /// probe (m/s, positive into the probe) at flow angle `alpha`, with noise `normal * noise_pa`.
    pub fn dp(&self, airspeed: f64, alpha: f64, normal: f64) -> f64 {
        0.5 * self.air_density * self.true_cp(alpha) * airspeed * airspeed.abs()
            + self.offset_pa
            + self.noise_pa * normal
    }

    /// The frame for a relative airspeed and angle (see [`DlvrSensorModel::dp`]).
    pub fn frame(&self, airspeed: f64, alpha: f64, normal: f64) -> [u8; 4] {
        self.encode(self.dp(airspeed, alpha, normal))
    }

    /// The flow angle (rad, `[0, pi]`) and speed (m/s) of the air relative to the probe,
    /// `relative_air_ned` (air velocity minus tip velocity, NED), for a boom along body x of
    /// the rotation `body_to_ned`.
    pub fn flow_angle(relative_air_ned: [f64; 3], body_to_ned: &[[f64; 3]; 3]) -> (f64, f64) {
        let r = body_to_ned;
        let a = relative_air_ned;
        // Body components: a_b = R^T a.
        let ab: [f64; 3] = std::array::from_fn(|j| r[0][j] * a[0] + r[1][j] * a[1] + r[2][j] * a[2]);
        let into_probe = -ab[0];
        let cross = (ab[1] * ab[1] + ab[2] * ab[2]).sqrt();
        (cross.atan2(into_probe), (ab[0] * ab[0] + cross * cross).sqrt())
    }

    /// The frame for the air moving at `relative_air_ned` relative to the tip (see
    /// [`DlvrSensorModel::flow_angle`]).
    pub fn frame_for_flow(&self, relative_air_ned: [f64; 3], body_to_ned: &[[f64; 3]; 3], normal: f64) -> [u8; 4] {
        self.frame_for_flow_with(relative_air_ned, body_to_ned, normal, 0.0)
    }

    /// As [`DlvrSensorModel::frame_for_flow`] with `extra_pa` added to the differential pressure
    /// (the rotors' blade-passage pulsation at the ports).
    pub fn frame_for_flow_with(
        &self,
        relative_air_ned: [f64; 3],
        body_to_ned: &[[f64; 3]; 3],
        normal: f64,
        extra_pa: f64,
    ) -> [u8; 4] {
        let (alpha, speed) = Self::flow_angle(relative_air_ned, body_to_ned);
        let dp = 0.5 * self.air_density * self.true_cp(alpha) * speed * speed
            + self.offset_pa
            + self.noise_pa * normal
            + extra_pa;
        self.encode(dp)
    }

    /// The frame for a horizontal wind of `wind` m/s (positive: blowing from
    /// `wind_from_heading`, by default from ahead of the vehicle) seen from a vehicle with this
    /// attitude and motion: the tip's velocity (translation plus rotation about the centre)
    /// enters the relative flow.
    pub fn frame_for_wind(&self, wind: f64, attitude: &Attitude, motion: &Motion, normal: f64) -> [u8; 4] {
        let r = rotation_zyx(attitude.phi, attitude.theta, attitude.psi);
        let from = self.wind_from_heading.unwrap_or(attitude.psi);
        let air = [-wind * from.cos(), -wind * from.sin(), 0.0];
        let w = motion.body_rates;
        let p = self.tip_position_body;
        let wxp = [w[1] * p[2] - w[2] * p[1], w[2] * p[0] - w[0] * p[2], w[0] * p[1] - w[1] * p[0]];
        let tip: [f64; 3] =
            std::array::from_fn(|i| motion.velocity_ned[i] + r[i][0] * wxp[0] + r[i][1] * wxp[1] + r[i][2] * wxp[2]);
        self.frame_for_flow([air[0] - tip[0], air[1] - tip[1], air[2] - tip[2]], &r, normal)
    }

    /// The same frame with status "stale" (what a too-early read returns).
    pub fn stale(frame: [u8; 4]) -> [u8; 4] {
        [(frame[0] & 0x3F) | 0x80, frame[1], frame[2], frame[3]]
    }

    /// The same frame with status "fault".
    pub fn fault(frame: [u8; 4]) -> [u8; 4] {
        [frame[0] | 0xC0, frame[1], frame[2], frame[3]]
    }

    fn encode(&self, dp: f64) -> [u8; 4] {
        self.dlvr.encode(DlvrStatus::Ok, self.dlvr.pa_to_count(dp), self.temperature_c)
    }
}

/// Body-to-NED rotation of ZYX Euler angles, `Rz(psi) Ry(theta) Rx(phi)` (the sensor model's
/// own, written out from the three elementary rotations).
pub fn rotation_zyx(phi: f64, theta: f64, psi: f64) -> [[f64; 3]; 3] {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    let rz = [[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]];
    let ry = [[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]];
    let rx = [[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]];
    let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| -> [[f64; 3]; 3] {
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
    };
    mul(mul(rz, ry), rx)
}

/// A standard normal draw from two independent uniforms in (0, 1] and [0, 1) (Box-Muller).
pub fn standard_normal(u1: f64, u2: f64) -> f64 {
    let u1 = if u1 > 0.0 { u1 } else { f64::MIN_POSITIVE };
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use windmpc_runtime::wind::airspeed::{airspeed_from_dp, dp_from_airspeed};

    fn model() -> Model {
        Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/s500.toml")).unwrap()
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
        let (deg, cp) = (&s.probe.cp_alpha_deg, &s.probe.cp_value);
        for (&d, &c) in deg.iter().zip(cp) {
            assert!((s.true_cp(d.to_radians()) - c).abs() < 1e-12, "{d} deg");
            assert!((s.true_cp(-d.to_radians()) - c).abs() < 1e-12, "-{d} deg");
            // Flow from behind reads minus the mirrored value.
            if d < 90.0 {
                assert!((s.true_cp((180.0 - d).to_radians()) + c).abs() < 1e-12, "{} deg", 180.0 - d);
            }
        }
        for k in 0..deg.len() - 1 {
            let mid = 0.5 * (deg[k] + deg[k + 1]);
            assert!((s.true_cp(mid.to_radians()) - 0.5 * (cp[k] + cp[k + 1])).abs() < 1e-12, "{mid} deg");
        }
        assert_eq!(s.true_cp(0.0), 1.0, "the probe reads the full flow on its axis");
        // A 4 m/s wind at 30 deg reads 4 sqrt(Cp(30 deg)).
        let dp = s.dp(4.0, 30f64.to_radians(), 0.0);
        assert!((airspeed_from_dp(dp, s.air_density) - 4.0 * s.true_cp(30f64.to_radians()).sqrt()).abs() < 1e-12);
        assert!(s.dp(-4.0, 0.0, 0.0) < 0.0);
    }

    #[test]
    fn flow_angle_from_the_geometry() {
        // Nose-up by 0.3 rad in a horizontal headwind: the flow meets the boom at 0.3 rad.
        let r = rotation_zyx(0.0, 0.3, 0.0);
        let (a, v) = DlvrSensorModel::flow_angle([-4.0, 0.0, 0.0], &r);
        assert!((a - 0.3).abs() < 1e-12 && (v - 4.0).abs() < 1e-12);
        // Roll does not move the boom axis; a crosswind does.
        let (a, _) = DlvrSensorModel::flow_angle([-4.0, 4.0, 0.0], &rotation_zyx(0.5, 0.0, 0.0));
        assert!((a - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        // Flow from behind.
        let (a, _) = DlvrSensorModel::flow_angle([4.0, 0.0, 0.0], &rotation_zyx(0.0, 0.0, 0.0));
        assert!((a - std::f64::consts::PI).abs() < 1e-12);
        // Heading 90 deg: the boom points east; a wind from the east is a headwind.
        let (a, _) =
            DlvrSensorModel::flow_angle([0.0, -3.0, 0.0], &rotation_zyx(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!(a.abs() < 1e-12);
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
