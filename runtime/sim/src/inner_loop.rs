//! The simulated vehicle as PX4 presents it to an offboard controller: the plant
//! ([`super::plant`]) under PX4's rate controller and mixer ([`super::rate_control`]), fed a body-rate
//! setpoint with normalized collective thrust.
//!
//! Time is counted in physics steps (`1 / simulator.physics_rate`); the rate controller runs
//! every `round(physics_rate / rate_control.loop_rate)` steps and its motor commands are held
//! in between (1200 Hz physics, 400 Hz rate loop on the S500 file). This is the type `windmpc
//! sitl` and the closed-loop runner both drive:
//!
//! ```text
//! let mut v = SimVehicle::new(&model, &BoomConfig::from_model(&model));
//! v.set_rate_setpoint(RateSetpoint { body_rates: [0.0; 3], thrust: v.hover_command() });
//! loop { v.step(&wind_field); let s = v.state(); ... }      // one physics step per call
//! ```
use super::plant::{Plant, RigidBodyState};
use super::rate_control::{RateController, RateSetpoint};
use super::vehicle::BoomConfig;
use super::wind_field::WindField;
use windmpc_model::Model;

/// See the module doc.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    plant: Plant,
    rate: RateController,
    setpoint: RateSetpoint,
    commands: [f64; 4],
    dt: f64,
    rate_every: u64,
    step: u64,
}

impl SimVehicle {
    /// The model file's vehicle with `boom`, at rest in hover trim at the origin, the setpoint
    /// at hover.
    pub fn new(model: &Model, boom: &BoomConfig) -> SimVehicle {
        let plant = Plant::new(model, boom);
        let s = &model.simulator;
        let rate_every = (s.physics_rate / s.rate_control.loop_rate).round().max(1.0) as u64;
        let hover = plant.hover_command();
        SimVehicle {
            rate: RateController::new(&s.rate_control),
            setpoint: RateSetpoint { body_rates: [0.0; 3], thrust: hover },
            commands: [hover; 4],
            dt: 1.0 / s.physics_rate,
            rate_every,
            step: 0,
            plant,
        }
    }

    /// s, one physics step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Physics steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// s, simulated time (`steps * dt`).
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }

    pub fn state(&self) -> &RigidBodyState {
        self.plant.state()
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// Normalized collective thrust that holds the weight in still air.
    pub fn hover_command(&self) -> f64 {
        self.plant.hover_command()
    }

    /// Normalized collective command for a total thrust in newtons (thrust is linear in the
    /// command, PX4's `THR_MDL_FAC = 0`).
    pub fn thrust_command(&self, thrust_n: f64) -> f64 {
        thrust_n / (4.0 * self.plant.motor_thrust_max())
    }

    pub fn setpoint(&self) -> &RateSetpoint {
        &self.setpoint
    }

    /// The setpoint the rate controller tracks from its next update on.
    pub fn set_rate_setpoint(&mut self, setpoint: RateSetpoint) {
        self.setpoint = setpoint;
    }

    /// The motor commands in force (0..1).
    pub fn motor_commands(&self) -> &[f64; 4] {
        &self.commands
    }

    /// One physics step in `field`.
    pub fn step(&mut self, field: &dyn WindField) {
        if self.step.is_multiple_of(self.rate_every) {
            let rates = self.plant.state().body_rates;
            let torque = self.rate.update(&self.setpoint.body_rates, &rates, self.dt * self.rate_every as f64);
            self.commands = self.rate.mix(self.setpoint.thrust, &torque);
        }
        let t = self.time();
        let wind = field.velocity(self.plant.state().position, t);
        self.plant.step_in_wind(self.dt, &self.commands, wind);
        self.step += 1;
    }
}
