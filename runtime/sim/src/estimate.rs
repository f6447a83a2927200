//! The state estimate the controllers see: the true state `latency` ago, plus errors.
//!
//! Indoors this stands for motion capture fused by PX4 (tiny white noise, ~10 ms); outdoors for
//! GPS + IMU through EKF2 (white noise, a slow first-order Gauss-Markov wander of the position,
//! ~100 ms), with the model file's `[simulator.estimate_indoor]` / `[simulator.estimate_outdoor]`
//! numbers. The rate controller does not use it (PX4 reads the gyro directly).
//!
//! The estimator records the true state every physics step ([`StateEstimator::record`]) and
//! draws its noise from its own seeded generator, so every controller of a run sees the same
//! error sequence when queried at the same times (common random numbers).
//!
//! With a latency jitter `sigma_j` (the model file's `sensing.estimate_jitter`, on with
//! [`crate::plant::Physics::jitter`]) each estimate is `latency + sigma_j N` old (N standard
//! normal clipped to +-3, never negative), drawn from a generator of its own so that the noise
//! sequence is the same with and without it.
use super::plant::{RigidBodyState, euler_from_quaternion, quaternion_from_euler};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;
use windmpc_model::EstimateNoise;

/// One estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimate {
    /// s, the time the estimate describes (`now - latency`).
    pub t: f64,
    /// m, NED.
    pub position: [f64; 3],
    /// m/s, NED.
    pub velocity: [f64; 3],
    /// ZYX Euler angles (rad).
    pub euler: [f64; 3],
    /// `[w, x, y, z]`, body to NED.
    pub attitude: [f64; 4],
    /// rad/s, body FRD.
    pub body_rates: [f64; 3],
}

impl StateEstimate {
    /// The MPC's state `[p, v, phi, theta, psi]`.
    pub fn mpc_state(&self) -> [f64; 9] {
        let (p, v, e) = (self.position, self.velocity, self.euler);
        [p[0], p[1], p[2], v[0], v[1], v[2], e[0], e[1], e[2]]
    }
}

/// See the module doc.
#[derive(Debug)]
pub struct StateEstimator {
    noise: EstimateNoise,
    dt: f64,
    delay_steps: usize,
    history: VecDeque<(f64, RigidBodyState)>,
    drift: [f64; 3],
    drift_rng: StdRng,
    rng: StdRng,
    jitter: f64,
    jitter_rng: StdRng,
}

impl StateEstimator {
    /// An estimator for a plant stepped every `dt` seconds, errors seeded by `seed`.
    pub fn new(noise: &EstimateNoise, dt: f64, seed: u64) -> StateEstimator {
        StateEstimator::with_jitter(noise, dt, seed, 0.0)
    }

    /// As [`StateEstimator::new`] with a latency jitter of `jitter` s (one sigma).
    pub fn with_jitter(noise: &EstimateNoise, dt: f64, seed: u64, jitter: f64) -> StateEstimator {
        let delay_steps = ((noise.latency + 3.0 * jitter) / dt).round() as usize;
        StateEstimator {
            noise: noise.clone(),
            dt,
            delay_steps,
            history: VecDeque::with_capacity(delay_steps + 2),
            drift: [0.0; 3],
            drift_rng: StdRng::seed_from_u64(seed ^ 0x5eed_d81f),
            rng: StdRng::seed_from_u64(seed),
            jitter,
            jitter_rng: StdRng::seed_from_u64(seed ^ 0x0717_7e12),
        }
    }

    /// Records the true state at time `t` (call once per physics step, in order).
    pub fn record(&mut self, t: f64, state: &RigidBodyState) {
        if self.noise.position_drift > 0.0 {
            let phi = (-self.dt / self.noise.drift_time).exp();
            let s = self.noise.position_drift * (1.0 - phi * phi).sqrt();
            for d in &mut self.drift {
                let n: f64 = StandardNormal.sample(&mut self.drift_rng);
                *d = phi * *d + s * n;
            }
        }
        self.history.push_back((t, *state));
        while self.history.len() > self.delay_steps + 1 {
            self.history.pop_front();
        }
    }

    /// The estimate now (the oldest recorded state within the latency, with errors); `None`
    /// before the first record.
    pub fn estimate(&mut self) -> Option<StateEstimate> {
        let (t, s) = if self.jitter > 0.0 {
            let n: f64 = StandardNormal.sample(&mut self.jitter_rng);
            let age = (self.noise.latency + self.jitter * n.clamp(-3.0, 3.0)).max(0.0);
            let back = ((age / self.dt).round() as usize).min(self.history.len().checked_sub(1)?);
            *self.history.get(self.history.len() - 1 - back)?
        } else {
            *self.history.front()?
        };
        let mut n3 = |sigma: f64| -> [f64; 3] {
            std::array::from_fn(|_| {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                sigma * n
            })
        };
        let np = n3(self.noise.position_noise);
        let nv = n3(self.noise.velocity_noise);
        let na = n3(self.noise.attitude_noise);
        let e = euler_from_quaternion(&s.attitude);
        let euler = [e[0] + na[0], e[1] + na[1], e[2] + na[2]];
        Some(StateEstimate {
            t,
            position: std::array::from_fn(|i| s.position[i] + self.drift[i] + np[i]),
            velocity: std::array::from_fn(|i| s.velocity[i] + nv[i]),
            euler,
            attitude: quaternion_from_euler(euler),
            body_rates: s.body_rates,
        })
    }
}
