//! The plant's physics against closed-form answers: free fall with drag, hover trim, a known
//! rotation, the boom's inertia, and the integrator's measured error and order. The closed forms
//! are of the paper's plant (`Physics::paper()`: eq. (2) drag, thrust linear in the command);
//! the effects beyond it have their own checks here (hover trim, rotor drag, motor time
//! constants) and against RotorPy (`rotorpy_check.rs`).
use windmpc_model::Model;
use windmpc_sim::plant::{Physics, Plant, RigidBodyState, VehicleSpread};
use windmpc_sim::vehicle::{BoomConfig, MassProperties};

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn boom(length: f64) -> BoomConfig {
    BoomConfig { length, counterweighted: true }
}

/// The paper's plant (no effect beyond eq. (2)).
fn paper(m: &Model, boom: &BoomConfig) -> Plant {
    Plant::with_physics(m, boom, Physics::paper(), VehicleSpread::default())
}

#[test]
fn free_fall_with_drag_matches_the_closed_form() {
    let m = model();
    let mut plant = paper(&m, &boom(1.0));
    plant.set_state(RigidBodyState::at_rest([0.0; 3], 0.0));
    let dt = 1.0 / m.simulator.physics_rate;
    let steps = (2.0 / dt).round() as usize;
    for _ in 0..steps {
        plant.step_in_wind(dt, &[0.0; 4], [0.0; 3]);
    }
    let t = steps as f64 * dt;
    let g = m.environment.gravity;
    let k = 0.5 * m.environment.air_density * m.drag_area();
    let vt = (plant.mass_properties().mass * g / k).sqrt();
    let z = vt * vt / g * (g * t / vt).cosh().ln();
    let v = vt * (g * t / vt).tanh();
    let s = plant.state();
    assert!((s.position[2] - z).abs() < 1e-9, "z {} vs {z}", s.position[2]);
    assert!((s.velocity[2] - v).abs() < 1e-9, "v {} vs {v}", s.velocity[2]);
    assert!(s.position[0].abs() < 1e-15 && s.position[1].abs() < 1e-15);
}

#[test]
fn hover_trim_holds_still() {
    let m = model();
    for l in [0.0, 1.0, 2.5] {
        let mut plant = paper(&m, &boom(l));
        let c = plant.hover_command();
        // The trim is m g / (4 T_max), all from the model file.
        let mass = m.vehicle.mass + m.boom.linear_density * l + m.boom.sensor_mass;
        let expected = mass * m.environment.gravity / (4.0 * m.simulator.motor_thrust_max);
        assert!((c - expected).abs() < 1e-12, "hover command {c} vs m g / (4 T_max) = {expected}");
        assert!(c > 0.3 && c < 0.8, "hover command {c}");
        let dt = 1.0 / m.simulator.physics_rate;
        for _ in 0..(5.0 / dt) as usize {
            plant.step_in_wind(dt, &[c; 4], [0.0; 3]);
        }
        let s = plant.state();
        assert!(s.position.iter().chain(&s.velocity).chain(&s.body_rates).all(|v| v.abs() < 1e-9), "{s:?}");
    }
}

/// Roll (or pitch) angle after `t` seconds of a differential command `delta` from hover, the
/// motors already at their new thrust (no lag): a constant torque about one principal axis.
fn angle_after(plant: &mut Plant, axis: usize, delta: f64, t: f64, dt: f64) -> f64 {
    let c = plant.hover_command();
    // Quad-X order: front-right, rear-left, front-left, rear-right.
    let sign = if axis == 0 { [-1.0, 1.0, 1.0, -1.0] } else { [1.0, -1.0, 1.0, -1.0] };
    let cmd: [f64; 4] = std::array::from_fn(|k| c + sign[k] * delta);
    let mut s = *plant.state();
    s.motor_thrust = cmd.map(|x| x * plant.motor_thrust_max());
    plant.set_state(s);
    for _ in 0..(t / dt).round() as usize {
        plant.step_in_wind(dt, &cmd, [0.0; 3]);
    }
    plant.state().euler()[axis]
}

#[test]
fn a_known_torque_gives_the_known_rotation() {
    let m = model();
    let dt = 1.0 / m.simulator.physics_rate;
    let (delta, t) = (0.02, 0.2);
    let mut plant = paper(&m, &boom(0.0));
    let phi = angle_after(&mut plant, 0, delta, t, dt);
    let a = m.simulator.arm_length / 2f64.sqrt();
    let torque = 4.0 * a * delta * m.simulator.motor_thrust_max;
    let expected = 0.5 * torque / m.simulator.inertia_drone[0] * t * t;
    assert!(phi > 0.0, "a left-motors-up command rolls right (FRD positive)");
    assert!((phi - expected).abs() < 1e-9 * expected.max(1.0), "phi {phi} vs {expected}");
}

#[test]
fn the_boom_slows_pitch_by_its_inertia() {
    let m = model();
    let dt = 1.0 / m.simulator.physics_rate;
    let (delta, t) = (0.02, 0.2);
    let bare = angle_after(&mut paper(&m, &boom(0.0)), 1, delta, t, dt);
    for l in [1.0, 2.0] {
        let with = angle_after(&mut paper(&m, &boom(l)), 1, delta, t, dt);
        let (mu, ms) = (m.boom.linear_density, m.boom.sensor_mass);
        let iyy0 = m.simulator.inertia_drone[1];
        let iyy = iyy0 + mu * l * l * l / 3.0 + ms * l * l;
        // The sensor's own mass (m_s at L=0) changes the bare inertia by nothing.
        let expected_ratio = iyy0 / iyy;
        assert!(((with / bare) - expected_ratio).abs() < 1e-9, "L = {l}: {} vs {expected_ratio}", with / bare);
        assert!((MassProperties::new(&m, boom(l)).inertia[1] - iyy).abs() < 1e-15);
    }
}

#[test]
fn an_unbalanced_boom_pitches_the_nose_down_at_hover() {
    let m = model();
    let mut plant = paper(&m, &BoomConfig { length: 1.0, counterweighted: false });
    let c = plant.hover_command();
    let dt = 1.0 / m.simulator.physics_rate;
    for _ in 0..(0.2 / dt) as usize {
        plant.step_in_wind(dt, &[c; 4], [0.0; 3]);
    }
    let theta = plant.state().euler()[1];
    assert!(theta < -1e-3, "theta {theta}");
    // The weight acts d behind the thrust's centre, a torque m g d nose-down
    // about the centre of mass: theta = -1/2 (m g d / I_yy) t^2 while the motors hold hover thrust.
    let p = plant.mass_properties();
    let t = plant.time();
    let expected = -0.5 * p.mass * m.environment.gravity * p.com_offset / p.inertia[1] * t * t;
    assert!((theta - expected).abs() < 1e-3 * expected.abs(), "theta {theta} vs 1/2 (torque / I) t^2 = {expected}");
}

/// The full plant: with the rotor-speed motors the hover command is PX4's gz_x500 map inverted,
/// `c = (sqrt(m g / (4 k_f)) - Omega_min) / (Omega_max - Omega_min)`, and it holds still in still air.
#[test]
fn full_plant_hover_trim_is_the_rotor_speed_closed_form_and_holds_still() {
    let m = model();
    let a = &m.simulator.aero;
    for l in [0.0, 1.0] {
        let mut plant = Plant::new(&m, &boom(l));
        let c = plant.hover_command();
        let mass = m.vehicle.mass + m.boom.linear_density * l + m.boom.sensor_mass;
        let omega = (mass * m.environment.gravity / (4.0 * a.thrust_coefficient)).sqrt();
        let expected = (omega - a.rotor_speed_min) / (a.rotor_speed_max - a.rotor_speed_min);
        assert!((c - expected).abs() < 1e-12, "hover command {c} vs {expected}");
        let dt = 1.0 / m.simulator.physics_rate;
        for _ in 0..(5.0 / dt) as usize {
            plant.step_in_wind(dt, &[c; 4], [0.0; 3]);
        }
        let s = plant.state();
        assert!(s.position.iter().chain(&s.velocity).chain(&s.body_rates).all(|v| v.abs() < 1e-9), "{s:?}");
    }
}

/// The full plant in a steady headwind at hover: the rotors' H-force adds 4 Omega k_d U to
/// eq. (2)'s drag (the body's Cd A along x is eq. (2)'s), and the motors reach 63 % of a step in
/// their spin-up and spin-down time constants.
#[test]
fn full_plant_rotor_drag_and_motor_time_constants() {
    let m = model();
    let a = &m.simulator.aero;
    let plant = Plant::with_physics(&m, &boom(0.0), Physics::only("rotor-drag").unwrap(), VehicleSpread::default());
    let u = 4.0;
    let (f, _) = plant.force_and_torque([-u, 0.0, 0.0]);
    let omega = plant.rotor_speed(plant.hover_thrust_per_motor());
    let eq2 = 0.5 * m.environment.air_density * m.drag_area() * u * u;
    let expected = -(eq2 + 4.0 * omega * a.rotor_drag_coefficient * u);
    assert!((f[0] - expected).abs() < 1e-9, "drag {} vs {expected}", f[0]);
    let mut plant = Plant::with_physics(&m, &boom(0.0), Physics::only("motors").unwrap(), VehicleSpread::default());
    let dt = 1.0 / m.simulator.physics_rate;
    for (c, tau) in [(1.0, a.time_constant_up), (0.0, a.time_constant_down)] {
        let start = plant.rotor_speed(plant.state().motor_thrust[0]);
        let target = plant.commanded_rotor_speed(c);
        let steps = (tau / dt).round() as usize;
        for _ in 0..steps {
            plant.step_in_wind(dt, &[c; 4], [0.0; 3]);
        }
        let now = plant.rotor_speed(plant.state().motor_thrust[0]);
        let frac = (now - start) / (target - start);
        let expected = 1.0 - (-(steps as f64 * dt) / tau).exp();
        assert!((frac - expected).abs() < 1e-6, "c {c}: {frac} of the step after tau, expected {expected}");
        for _ in 0..(10.0 * tau / dt) as usize {
            plant.step_in_wind(dt, &[c; 4], [0.0; 3]);
        }
    }
}

/// Position after 2 s of a manoeuvre (commands piecewise constant on the 1/1200 s grid, a
/// steady crosswind) integrated with `sub` RK4 steps per grid interval.
fn manoeuvre(m: &Model, sub: usize) -> RigidBodyState {
    let mut plant = paper(m, &boom(1.0));
    let grid = 1.0 / m.simulator.physics_rate;
    let c = plant.hover_command();
    for k in 0..(2.0 / grid).round() as usize {
        let t = k as f64 * grid;
        let cmd = [
            c + 0.05 * (7.0 * t).sin(),
            c + 0.05 * (5.0 * t).cos(),
            c - 0.04 * (3.0 * t).sin(),
            c + 0.03 * (11.0 * t).sin(),
        ];
        for _ in 0..sub {
            plant.step_in_wind(grid / sub as f64, &cmd, [-4.0, 1.5, 0.3]);
        }
    }
    *plant.state()
}

#[test]
fn integration_error_is_fourth_order_and_below_a_nanometre() {
    let m = model();
    let reference = manoeuvre(&m, 16);
    let err = |s: &RigidBodyState| {
        let d: Vec<f64> = (0..3).map(|i| s.position[i] - reference.position[i]).collect();
        d.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    let e1 = err(&manoeuvre(&m, 1));
    let e2 = err(&manoeuvre(&m, 2));
    println!("position error after 2 s at 1200 Hz: {e1:.2e} m; at 2400 Hz: {e2:.2e} m; ratio {:.1}", e1 / e2);
    // The measured error at the model's rate is ~3e-12 m; the bound leaves a factor ~300.
    assert!(e1 < 1e-9, "{e1}");
    // Fourth order: halving the step divides the error by ~16 (accept 8..32).
    assert!(e1 / e2 > 8.0 && e1 / e2 < 32.0, "{e1} / {e2}");
    let moved = reference.position.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(moved > 0.1, "the manoeuvre must move the vehicle ({moved} m)");
}

/// The second model file (models/hexa.toml) loads with its `[simulator.aero]` table and its full
/// plant holds its hover trim, a command inside (0, 1).
#[test]
fn the_hexa_model_file_hovers_in_trim_under_the_full_plant() {
    let m = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/hexa.toml")).unwrap();
    let mut plant = Plant::new(&m, &boom(m.boom.length));
    let c = plant.hover_command();
    assert!(c > 0.3 && c < 0.9, "hover command {c}");
    let tmax = plant.motor_thrust_max();
    assert!((tmax - m.simulator.motor_thrust_max).abs() < 0.05 * tmax, "k_f omega_max^2 {tmax} vs the file's T_max");
    let dt = 1.0 / m.simulator.physics_rate;
    for _ in 0..(2.0 / dt) as usize {
        plant.step_in_wind(dt, &[c; 4], [0.0; 3]);
    }
    let s = plant.state();
    assert!(s.position.iter().chain(&s.velocity).all(|v| v.abs() < 1e-9), "{s:?}");
}
