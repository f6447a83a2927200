//! The `px4` baseline against closed forms of PX4's own equations (mc_pos_control's
//! `PositionControl`, mc_att_control's `AttitudeControl`, mc_rate_control's `RateControl` and the
//! quad-X mixer), with the gains of the model the solver was built from: "aware beats px4" is
//! only as good as this baseline.
//!
//! Each check is one update from a state where PX4's cascade reduces to a formula: the velocity
//! setpoint `K_p e` (limited to `MPC_XY_VEL_MAX`), the acceleration `K_vp (v_sp - v) + I`, the
//! tilt `atan(a / g)` (limited to `MPC_TILTMAX_AIR`), the thrust `T_h / cos(tilt)` (PX4's tilt
//! compensation with the hover thrust `T_h`), the attitude P on the quaternion error
//! (`2 sin(angle / 2)`, yaw weighted by `MC_YAW_WEIGHT` = 0.4 and its gain divided by it), and the
//! rate P on the rate error.
use windmpc_model::Model;
use windmpc_sim::position_control::{PoseEstimate, Px4PositionControl, attitude_control};
use windmpc_sim::rate_control::{RateController, mix};

const HOVER: f64 = 0.5;
const DT: f64 = 0.01;

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn controller(m: &Model) -> Px4PositionControl {
    Px4PositionControl::new(&m.simulator.position_control, m.environment.gravity, HOVER)
}

/// Level, at rest, at `position`.
fn at(position: [f64; 3]) -> PoseEstimate {
    PoseEstimate { position, velocity: [0.0; 3], attitude: [1.0, 0.0, 0.0, 0.0] }
}

/// The quaternion `[w, x, y, z]` of a rotation by `angle` about body `axis` (0 x, 1 y, 2 z).
fn about(axis: usize, angle: f64) -> [f64; 4] {
    let mut q = [(angle / 2.0).cos(), 0.0, 0.0, 0.0];
    q[axis + 1] = (angle / 2.0).sin();
    q
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn at_the_setpoint_at_rest_it_commands_hover_thrust_and_no_rates() {
    let m = model();
    let mut c = controller(&m);
    let sp = c.update(&at([1.0, -2.0, 0.5]), &[1.0, -2.0, 0.5], DT);
    assert_eq!(sp.body_rates, [0.0; 3]);
    assert!(close(sp.thrust, HOVER, 1e-12), "thrust {}", sp.thrust);
}

#[test]
fn a_north_offset_pitches_nose_down_by_the_cascades_tilt_with_tilt_compensated_thrust() {
    let m = model();
    let g = &m.simulator.position_control;
    let gravity = m.environment.gravity;
    let e = 0.5; // m, the setpoint north of the vehicle: inside the velocity limit
    let v_sp = g.position_p[0] * e;
    assert!(v_sp < g.velocity_max[0]);
    let a = g.velocity_p[0] * v_sp;
    let tilt = (a / gravity).atan();
    assert!(tilt < g.tilt_max_deg.to_radians());
    let sp = controller(&m).update(&at([0.0; 3]), &[e, 0.0, 0.0], DT);
    // Forward (north, body +x at yaw 0) needs the nose down: a negative pitch about FRD y.
    let rate = (g.attitude_p[1] * 2.0 * (-tilt / 2.0).sin()).max(-g.rate_max_deg[1].to_radians());
    assert!(close(sp.body_rates[1], rate, 1e-9), "pitch rate {} for {rate}", sp.body_rates[1]);
    assert!(sp.body_rates[0].abs() < 1e-12 && sp.body_rates[2].abs() < 1e-12, "{:?}", sp.body_rates);
    assert!(close(sp.thrust, HOVER / tilt.cos(), 1e-9), "thrust {} for {}", sp.thrust, HOVER / tilt.cos());
    // East: the same tilt as a positive roll (right side down).
    let east = controller(&m).update(&at([0.0; 3]), &[0.0, e, 0.0], DT);
    let roll = g.attitude_p[0] * 2.0 * (tilt / 2.0).sin();
    assert!(close(east.body_rates[0], roll.min(g.rate_max_deg[0].to_radians()), 1e-9), "{:?}", east.body_rates);
}

#[test]
fn a_far_setpoint_is_flown_at_the_velocity_limit_and_the_tilt_limit() {
    let m = model();
    let g = &m.simulator.position_control;
    let gravity = m.environment.gravity;
    // 3 m: K_p e = 2.85 m/s, under MPC_XY_VEL_MAX; its acceleration 5.1 m/s^2, a 27.6 deg tilt.
    // 100 m: the velocity setpoint is the limit, and its acceleration needs more than the tilt
    // limit, which then holds.
    let far = controller(&m).update(&at([0.0; 3]), &[100.0, 0.0, 0.0], DT);
    let a = g.velocity_p[0] * g.velocity_max[0];
    let tilt = (a / gravity).atan().min(g.tilt_max_deg.to_radians());
    assert!(close(tilt, g.tilt_max_deg.to_radians(), 1e-12), "the test needs the tilt limit to bind");
    assert!(close(far.thrust, (HOVER / tilt.cos()).min(1.0), 1e-9), "thrust {}", far.thrust);
    let rate = (g.attitude_p[1] * 2.0 * (-tilt / 2.0).sin()).max(-g.rate_max_deg[1].to_radians());
    assert!(close(far.body_rates[1], rate, 1e-9), "pitch rate {} for {rate}", far.body_rates[1]);
}

#[test]
fn the_velocity_integrator_grows_by_k_vi_times_the_error_per_second() {
    let m = model();
    let g = &m.simulator.position_control;
    let gravity = m.environment.gravity;
    // At the setpoint but drifting south at 0.2 m/s: v_err = +0.2 north for every update.
    let est = PoseEstimate { velocity: [-0.2, 0.0, 0.0], ..at([0.0; 3]) };
    let mut c = controller(&m);
    let n = 100;
    for _ in 0..n {
        c.update(&est, &[0.0; 3], DT);
    }
    // After n updates the integral holds n K_vi v_err dt (the n-th update used n - 1 of them).
    let sp = c.update(&est, &[0.0; 3], DT);
    let a = g.velocity_p[0] * 0.2 + g.velocity_i[0] * 0.2 * DT * n as f64;
    let tilt = (a / gravity).atan();
    assert!(close(sp.thrust, HOVER / tilt.cos(), 1e-9), "thrust {} for {}", sp.thrust, HOVER / tilt.cos());
}

#[test]
fn a_thrust_saturated_climb_does_not_wind_the_vertical_integrator_up() {
    let m = model();
    let mut c = controller(&m);
    // 50 m below the setpoint (NED: setpoint z = -50): the climb saturates the thrust at 1.
    for _ in 0..200 {
        let sp = c.update(&at([0.0; 3]), &[0.0, 0.0, -50.0], DT);
        assert!(close(sp.thrust, 1.0, 1e-12), "thrust {}", sp.thrust);
    }
    // Back at the setpoint: no integral left to push on, hover thrust at once.
    let sp = c.update(&at([0.0, 0.0, -50.0]), &[0.0, 0.0, -50.0], DT);
    assert!(close(sp.thrust, HOVER, 1e-9), "thrust {} after the saturated climb", sp.thrust);
}

#[test]
fn attitude_control_is_p_on_the_quaternion_error_with_yaw_weighted() {
    let m = model();
    let g = &m.simulator.position_control;
    let rate_max = g.rate_max_deg.map(f64::to_radians);
    let up = [0.0, 0.0, 1.0];
    // Rolled by 0.1 rad, level wanted: roll rate -P 2 sin(0.05).
    let r = attitude_control(&about(0, 0.1), up, 0.0, g.attitude_p, rate_max);
    assert!(close(r[0], -g.attitude_p[0] * 2.0 * 0.05f64.sin(), 1e-9), "{r:?}");
    assert!(r[1].abs() < 1e-12 && r[2].abs() < 1e-12, "{r:?}");
    // Yawed by 0.3 rad, heading 0 wanted: PX4 turns only MC_YAW_WEIGHT of the yaw error into
    // the setpoint and divides the gain by it: -(P / 0.4) 2 sin(0.4 * 0.3 / 2).
    let r = attitude_control(&about(2, 0.3), up, 0.0, g.attitude_p, rate_max);
    let want = -(g.attitude_p[2] / 0.4) * 2.0 * (0.4f64 * 0.3 / 2.0).sin();
    assert!(close(r[2], want, 1e-9), "yaw rate {} for {want}", r[2]);
    assert!(r[0].abs() < 1e-12 && r[1].abs() < 1e-12, "{r:?}");
    // A large error is clamped to MC_*RATE_MAX.
    let r = attitude_control(&about(1, 1.2), up, 0.0, g.attitude_p, rate_max);
    assert_eq!(r[1], -rate_max[1], "{r:?}");
}

#[test]
fn the_rate_controller_is_p_on_the_rate_error_then_integrates_it() {
    let m = model();
    let g = &m.simulator.rate_control;
    let mut c = RateController::new(g);
    let setpoint = [0.5, -0.3, 0.2];
    // First update from rest: no derivative yet, no integral yet: P e.
    let tau = c.update(&setpoint, &[0.0; 3], 0.0025);
    for i in 0..3 {
        assert!(close(tau[i], g.p[i] * setpoint[i], 1e-12), "axis {i}: {} for {}", tau[i], g.p[i] * setpoint[i]);
    }
    // Second, same error: P e plus one step of I e dt (the anti-windup factor 1 - (e / 400
    // deg/s)^2 applied).
    let tau = c.update(&setpoint, &[0.0; 3], 0.0025);
    for i in 0..3 {
        let e: f64 = setpoint[i];
        let factor = 1.0 - (e / 400f64.to_radians()).powi(2);
        let want = g.p[i] * e + (factor * g.i[i] * e * 0.0025).clamp(-g.integrator_limit[i], g.integrator_limit[i]);
        assert!(close(tau[i], want, 1e-12), "axis {i}: {} for {want}", tau[i]);
    }
}

#[test]
fn the_mixer_spreads_torques_over_the_quad_x_motors_and_keeps_roll_and_pitch() {
    let m = model();
    let g = &m.simulator.rate_control;
    // Pure collective.
    assert_eq!(mix(g, 0.4, &[0.0; 3]), [0.4; 4]);
    // A positive roll torque (right wing down) raises the left motors (rear-left and front-left,
    // the second and third in PX4's order) and lowers the right ones.
    let c = mix(g, 0.5, &[0.1, 0.0, 0.0]);
    let d = g.mixer_roll_pitch * 0.1;
    assert!(close(c[1], 0.5 + d, 1e-12) && close(c[2], 0.5 + d, 1e-12), "{c:?}");
    assert!(close(c[0], 0.5 - d, 1e-12) && close(c[3], 0.5 - d, 1e-12), "{c:?}");
    // A positive pitch (nose up) raises the front motors (1 front-right, 3 front-left).
    let c = mix(g, 0.5, &[0.0, 0.1, 0.0]);
    assert!(c[0] > 0.5 && c[2] > 0.5 && c[1] < 0.5 && c[3] < 0.5, "{c:?}");
    // At full collective a roll torque is kept by lowering the collective: the difference
    // between the sides is the commanded one.
    let c = mix(g, 1.0, &[0.2, 0.0, 0.0]);
    assert!(close(c[1] - c[0], 2.0 * g.mixer_roll_pitch * 0.2, 1e-12), "{c:?}");
    assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "{c:?}");
}
