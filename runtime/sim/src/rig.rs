//! The simulated rig: the vehicle under PX4's rate loop with its probe and its state estimate,
//! stepped on one physics clock. The in-process closed loop ([`crate::closed_loop`]) and the
//! SITL vehicle ([`crate::sitl`]) both fly this one rig, so `windmpc sitl` + `windmpc fly`
//! and `windmpc sim` see the same plant, the same sensors and the same noise for a seed.
//!
//! ```text
//! physics step k (1 / simulator.physics_rate):
//!   pitot_due(k)?    -> sample_pitot: the probe tip through the DLVR model (pitot.sample_rate)
//!   position_due(k)? -> the PX4 position cascade's period (position_control.loop_rate)
//!   control_due(k)?  -> the MPC's period (Ts of the generated solver)
//!   step: SimVehicle::step (rate loop inside), the ground if any, estimator.record(t + dt)
//! ```
//!
//! Seeds: the estimate's noise is drawn from `seed * 3 ^ 0xe571`, the probe's from
//! `seed * 7 ^ 0x9170` and the vehicle's spread ([`Physics::spread`]) from `seed * 11 ^ 0x5b4e`,
//! here and nowhere else.
//!
//! The spread: mass, drag areas, rotor coefficients and motor time constants each multiplied by
//! `1 + sigma N` (N standard normal, clipped to +-2), the sigmas the model file's
//! `[simulator.sensing]` `spread_*`. It is drawn per seed, so every controller of a run flies the
//! same vehicle, and the MPC keeps the nominal one.
use crate::closed_loop::Site;
use crate::estimate::{StateEstimate, StateEstimator};
use crate::inner_loop::SimVehicle;
use crate::pitot::{PitotSample, SimPitot};
use crate::plant::{Physics, RigidBodyState, VehicleSpread};
use crate::position_control::Px4PositionControl;
use crate::vehicle::BoomConfig;
use crate::wind_field::WindField;
use mpc_generated::generated::TS;
use windmpc_model::Model;

/// The vehicle, its probe and its estimate on one physics clock.
pub struct SimRig {
    vehicle: SimVehicle,
    estimator: StateEstimator,
    pitot: SimPitot,
    /// The physics step about to be taken.
    k: u64,
    pitot_every: u64,
    position_every: u64,
    control_every: u64,
}

impl SimRig {
    /// The model's vehicle with `boom`, at `start` (`None`: hovering at the hover point), its
    /// estimate with `site`'s noise; every noise stream drawn from `seed`.
    pub fn new(model: &Model, boom: &BoomConfig, site: Site, seed: u64, start: Option<RigidBodyState>) -> SimRig {
        SimRig::with_physics(model, boom, site, seed, start, Physics::full())
    }

    /// The spread of the vehicle of `seed` (no spread when `physics.spread` is off).
    pub fn spread(model: &Model, seed: u64, physics: &Physics) -> VehicleSpread {
        if !physics.spread {
            return VehicleSpread::default();
        }
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed.wrapping_mul(11) ^ 0x5b4e);
        let g = &model.simulator.sensing;
        let mut draw = |sigma: f64| {
            let n: f64 = StandardNormal.sample(&mut rng);
            1.0 + sigma * n.clamp(-2.0, 2.0)
        };
        VehicleSpread {
            mass: draw(g.spread_mass),
            drag: draw(g.spread_drag),
            thrust: draw(g.spread_thrust),
            motor_time: draw(g.spread_motor_time),
        }
    }

    /// As [`SimRig::new`] with the plant's effects `physics`.
    pub fn with_physics(
        model: &Model,
        boom: &BoomConfig,
        site: Site,
        seed: u64,
        start: Option<RigidBodyState>,
        physics: Physics,
    ) -> SimRig {
        let spread = SimRig::spread(model, seed, &physics);
        let mut vehicle = SimVehicle::with_physics(model, boom, physics, spread);
        if let Some(state) = start {
            vehicle.plant_mut().set_state(state);
        }
        let dt = vehicle.dt();
        let props = vehicle.plant().mass_properties().clone();
        let physics_rate = model.simulator.physics_rate;
        let every = |rate: f64| ((physics_rate / rate).round() as u64).max(1);
        let jitter = if physics.jitter { model.simulator.sensing.estimate_jitter } else { 0.0 };
        let mut estimator =
            StateEstimator::with_jitter(&site.estimate_noise(model), dt, seed.wrapping_mul(3) ^ 0xe571, jitter);
        estimator.record(0.0, vehicle.state());
        SimRig {
            pitot: SimPitot::with_flow(model, &props, seed.wrapping_mul(7) ^ 0x9170, physics.probe_flow),
            estimator,
            k: 0,
            pitot_every: every(model.pitot.sample_rate),
            position_every: every(model.simulator.position_control.loop_rate),
            control_every: ((TS / dt).round() as u64).max(1),
            vehicle,
        }
    }

    /// s, the physics step.
    pub fn dt(&self) -> f64 {
        self.vehicle.dt()
    }

    /// The physics step about to be taken (steps taken so far).
    pub fn step_index(&self) -> u64 {
        self.k
    }

    /// s, the time of the step about to be taken.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.vehicle.dt()
    }

    /// Is a pitot sample due at this step?
    pub fn pitot_due(&self) -> bool {
        self.k.is_multiple_of(self.pitot_every)
    }

    /// Is the PX4 position cascade's period due at this step?
    pub fn position_due(&self) -> bool {
        self.k.is_multiple_of(self.position_every)
    }

    /// s, the PX4 position cascade's period.
    pub fn position_period(&self) -> f64 {
        self.vehicle.dt() * self.position_every as f64
    }

    /// Is the MPC's period due at this step?
    pub fn control_due(&self) -> bool {
        self.k.is_multiple_of(self.control_every)
    }

    /// Samples the probe tip now, in `field`.
    pub fn sample_pitot(&mut self, field: &dyn WindField) -> PitotSample {
        let t = self.time();
        self.pitot.sample(t, self.vehicle.state(), field)
    }

    /// The state estimate now (the latest record after the estimate's latency; the true state
    /// should the estimator have none, which the record at start rules out).
    pub fn estimate(&mut self) -> StateEstimate {
        self.estimator.estimate().unwrap_or_else(|| true_estimate(self.vehicle.state()))
    }

    /// The estimate now, `None` before its latency has passed.
    pub fn try_estimate(&mut self) -> Option<StateEstimate> {
        self.estimator.estimate()
    }

    /// One physics step in `field`. With `ground = Some(z)` (NED, m) the ground stops a vehicle
    /// sinking below `z`: it comes to rest there, its motors' thrust kept; the result says
    /// whether it did. The estimate records the state after the step.
    pub fn step(&mut self, field: &dyn WindField, ground: Option<f64>) -> bool {
        let t = self.time();
        self.vehicle.step(field);
        let mut grounded = false;
        if let Some(z) = ground {
            let s = *self.vehicle.state();
            if s.position[2] > z && s.velocity[2] >= 0.0 {
                let mut g = RigidBodyState::at_rest([s.position[0], s.position[1], z], 0.0);
                g.motor_thrust = s.motor_thrust;
                self.vehicle.plant_mut().set_state(g);
                grounded = true;
            }
        }
        self.estimator.record(t + self.vehicle.dt(), self.vehicle.state());
        self.k += 1;
        grounded
    }

    /// PX4's position cascade for this vehicle, at its hover command.
    pub fn position_control(&self, model: &Model) -> Px4PositionControl {
        Px4PositionControl::new(
            &model.simulator.position_control,
            model.environment.gravity,
            self.vehicle.hover_command(),
        )
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &SimVehicle {
        &self.vehicle
    }

    /// The vehicle, to change it.
    pub fn vehicle_mut(&mut self) -> &mut SimVehicle {
        &mut self.vehicle
    }

    /// The plant's state.
    pub fn state(&self) -> &RigidBodyState {
        self.vehicle.state()
    }
}

/// The true state as an estimate (no noise, no latency).
fn true_estimate(s: &RigidBodyState) -> StateEstimate {
    StateEstimate {
        t: 0.0,
        position: s.position,
        velocity: s.velocity,
        euler: s.euler(),
        attitude: s.attitude,
        body_rates: s.body_rates,
    }
}
