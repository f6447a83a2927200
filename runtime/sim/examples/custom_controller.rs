//! Fly a controller of your own in the simulator: a PD position loop over PX4's rate loop, on
//! the model file's full plant (rotor drag, motors, the probe in the rotors' flow), in a steady
//! 3 m/s headwind, with the estimate's noise and latency.
//!
//!     cargo run --release -p windmpc-sim --example custom_controller
//!
//! The simulator is the `SimRig`: the vehicle under PX4's rate loop, its probe and its state
//! estimate on one physics clock. A controller reads the estimate when `control_due()` and sets a
//! body-rate and thrust setpoint, as `windmpc fly` does over MAVLink. Replace `pd_step` with yours.
use windmpc_model::Model;
use windmpc_sim::estimate::StateEstimate;
use windmpc_sim::wind_field::Steady;
use windmpc_sim::{BoomConfig, RateSetpoint, SimRig, Site};

/// Position PD to a tilt, a tilt P to body rates: `(body rates rad/s, thrust N)`.
fn pd_step(e: &StateEstimate, mass: f64, g: f64) -> ([f64; 3], f64) {
    let (kp, kd, k_att) = (1.2, 1.8, 6.0);
    let a: Vec<f64> = (0..3).map(|i| -kp * e.position[i] - kd * e.velocity[i]).collect();
    // Small-angle NED/FRD: north acceleration needs nose down (negative pitch), east needs roll right.
    let (pitch, roll) = ((-a[0] / g).clamp(-0.4, 0.4), (a[1] / g).clamp(-0.4, 0.4));
    let [phi, theta, psi] = e.euler;
    let rates = [k_att * (roll - phi), k_att * (pitch - theta), -k_att * psi];
    let thrust = mass * (g - a[2]) / (phi.cos() * theta.cos());
    (rates, thrust)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = Model::load(mpc_generated::generated::MODEL_PATH)?;
    let boom = BoomConfig::from_model(&model);
    let mut rig = SimRig::new(&model, &boom, Site::Simulation, 1, None);
    let wind = Steady::headwind(3.0);
    let (mass, g) = (
        model.vehicle.mass + model.boom.linear_density * boom.length + model.boom.sensor_mass,
        model.environment.gravity,
    );

    let (mut sum_sq, mut n, mut mean_x) = (0.0, 0usize, 0.0);
    while rig.time() < 30.0 {
        if rig.control_due() {
            let e = rig.estimate();
            let (body_rates, thrust_n) = pd_step(&e, mass, g);
            let thrust = rig.vehicle().thrust_command(thrust_n).clamp(0.0, 1.0);
            rig.vehicle_mut().set_rate_setpoint(RateSetpoint { body_rates, thrust });
        }
        rig.step(&wind, None);
        if rig.time() > 10.0 {
            let p = rig.state().position;
            sum_sq += p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
            mean_x += p[0];
            n += 1;
        }
    }
    println!(
        "PD in a 3 m/s headwind, 20 s after 10 s of settling: 3-D RMSE {:.3} m, mean x {:.3} m (no integral action: the wind pushes it downwind)",
        (sum_sq / n as f64).sqrt(),
        mean_x / n as f64
    );
    Ok(())
}
