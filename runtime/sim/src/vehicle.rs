//! The simulated vehicle's physical description: the model file's drone plus the configured
//! boom, as the plant and the MPC each need it.
//!
//! The boom is a rod of linear density `mu` along body x from the geometric centre to `L`, with
//! the sensor (mass `m_s`) at its tip. About the geometric centre it adds `mu L^3 / 3 + m_s L^2`
//! to `Iyy` and `Izz` (nothing to `Ixx`: a thin rod on the x axis). Its mass
//! `m_b = mu L + m_s` sits at `x_b = (mu L^2 / 2 + m_s L) / m_b`, which moves the centre of mass
//! forward by `d = m_b x_b / M` unless the boom is counterweighted (the counterweight is taken as
//! massless: the paper's simulation adds inertia only). With the shift, the inertia about the
//! centre of mass is `I_o - M d^2` on `y` and `z` (parallel axes), and every lever arm (motors,
//! probe) is measured from the shifted centre.
use windmpc_model::Model;

/// The boom on the vehicle in one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoomConfig {
    /// m, centre to probe tip (the preview distance D).
    pub length: f64,
    /// Whether a counterweight keeps the centre of mass at the geometric centre.
    pub counterweighted: bool,
}

impl BoomConfig {
    /// The model file's boom and counterweight setting.
    pub fn from_model(model: &Model) -> BoomConfig {
        BoomConfig { length: model.boom.length, counterweighted: model.simulator.boom_counterweighted }
    }
}

/// Mass properties and geometry of drone + boom, about the centre of mass, body FRD.
#[derive(Debug, Clone, PartialEq)]
pub struct MassProperties {
    /// kg: drone + boom + sensor.
    pub mass: f64,
    /// kg m^2, diagonal, about the centre of mass.
    pub inertia: [f64; 3],
    /// m, body x of the centre of mass from the geometric centre (0 when counterweighted).
    pub com_offset: f64,
    /// m, motor positions relative to the centre of mass (PX4 quad-X order: front-right,
    /// rear-left, front-left, rear-right).
    pub motor_positions: [[f64; 3]; 4],
    /// Spin direction per motor: +1 for a counter-clockwise rotor (seen from above, its
    /// reaction yaws the body clockwise, a positive FRD yaw), -1 for clockwise.
    pub motor_spin: [f64; 4],
    /// m, probe tip relative to the centre of mass.
    pub probe_position: [f64; 3],
    /// The boom.
    pub boom: BoomConfig,
}

impl MassProperties {
    /// The mass properties of the model's vehicle with `boom`.
    pub fn new(model: &Model, boom: BoomConfig) -> MassProperties {
        let (mu, ms, l) = (model.boom.linear_density, model.boom.sensor_mass, boom.length);
        let boom_mass = mu * l + ms;
        let mass = model.vehicle.mass + boom_mass;
        let boom_moment = mu * l * l / 2.0 + ms * l;
        let com_offset = if boom.counterweighted { 0.0 } else { boom_moment / mass };
        let added = mu * l.powi(3) / 3.0 + ms * l * l;
        let [ixx, iyy, izz] = model.simulator.inertia_drone;
        let shift = mass * com_offset * com_offset;
        let inertia = [ixx, iyy + added - shift, izz + added - shift];
        let a = model.simulator.arm_length / std::f64::consts::SQRT_2;
        let d = com_offset;
        MassProperties {
            mass,
            inertia,
            com_offset,
            motor_positions: [[a - d, a, 0.0], [-a - d, -a, 0.0], [a - d, -a, 0.0], [-a - d, a, 0.0]],
            motor_spin: [1.0, 1.0, -1.0, -1.0],
            probe_position: [l - d, 0.0, 0.0],
            boom,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/s500.toml")).unwrap()
    }

    #[test]
    fn one_metre_boom_adds_its_rod_and_tip_inertia() {
        let m = model();
        let mp = MassProperties::new(&m, BoomConfig { length: 1.0, counterweighted: true });
        assert!((mp.mass - 2.106).abs() < 1e-12);
        let added = 0.041 / 3.0 + 0.005;
        assert!((mp.inertia[1] - (m.simulator.inertia_drone[1] + added)).abs() < 1e-12);
        assert!((mp.inertia[2] - (m.simulator.inertia_drone[2] + added)).abs() < 1e-12);
        assert_eq!(mp.inertia[0], m.simulator.inertia_drone[0]);
        assert_eq!(mp.probe_position, [1.0, 0.0, 0.0]);
        let shifted = MassProperties::new(&m, BoomConfig { length: 1.0, counterweighted: false });
        let d = (0.041 / 2.0 + 0.005) / 2.106;
        assert!((shifted.com_offset - d).abs() < 1e-12);
        assert!((shifted.probe_position[0] - (1.0 - d)).abs() < 1e-12);
        assert!((shifted.inertia[1] - (mp.inertia[1] - 2.106 * d * d)).abs() < 1e-12);
    }
}
