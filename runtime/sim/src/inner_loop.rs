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
//!
//! With [`Physics::gyro_filter`] the rate controller reads the gyro through PX4's filters: a
//! second-order Butterworth low-pass at `IMU_GYRO_CUTOFF` (PX4's `LowPassFilter2p`, run at the
//! physics rate as PX4 runs it at the gyro's rate) and, when `IMU_GYRO_NF0_FRQ` > 0, a notch
//! (`NotchFilter`, bandwidth `IMU_GYRO_NF0_BW`); without it the gyro is exact.
use super::plant::{Physics, Plant, RigidBodyState, VehicleSpread};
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
    gyro: Option<GyroFilter>,
}

/// A biquad (direct form II) per axis.
#[derive(Debug, Clone)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [[f64; 2]; 3],
    primed: bool,
}

impl Biquad {
    /// PX4's `LowPassFilter2p`: second-order Butterworth at `cutoff` Hz sampled at `rate` Hz.
    fn low_pass(rate: f64, cutoff: f64) -> Biquad {
        let fr = rate / cutoff;
        let ohm = (std::f64::consts::PI / fr).tan();
        let c = 1.0 + 2.0 * (std::f64::consts::PI / 4.0).cos() * ohm + ohm * ohm;
        let b0 = ohm * ohm / c;
        Biquad {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * (std::f64::consts::PI / 4.0).cos() * ohm + ohm * ohm) / c],
            z: [[0.0; 2]; 3],
            primed: false,
        }
    }

    /// PX4's `NotchFilter` at `freq` Hz with bandwidth `bw` Hz, sampled at `rate` Hz.
    fn notch(rate: f64, freq: f64, bw: f64) -> Biquad {
        let alpha = (std::f64::consts::PI * bw / rate).tan();
        let beta = -(2.0 * std::f64::consts::PI * freq / rate).cos();
        let a0 = alpha + 1.0;
        Biquad {
            b: [1.0 / a0, 2.0 * beta / a0, 1.0 / a0],
            a: [2.0 * beta / a0, (1.0 - alpha) / a0],
            z: [[0.0; 2]; 3],
            primed: false,
        }
    }

    fn apply(&mut self, x: &[f64; 3]) -> [f64; 3] {
        if !self.primed {
            // Start in steady state at the first sample (PX4 resets to the first value); both
            // filters have unit gain at DC.
            for i in 0..3 {
                let d = x[i] / (1.0 + self.a[0] + self.a[1]);
                self.z[i] = [d, d];
            }
            self.primed = true;
        }
        std::array::from_fn(|i| {
            let [z1, z2] = self.z[i];
            let d = x[i] - self.a[0] * z1 - self.a[1] * z2;
            let y = self.b[0] * d + self.b[1] * z1 + self.b[2] * z2;
            self.z[i] = [d, z1];
            y
        })
    }
}

/// The gyro's filter chain (low-pass, then notch if any).
#[derive(Debug, Clone)]
struct GyroFilter {
    low_pass: Biquad,
    notch: Option<Biquad>,
    out: [f64; 3],
}

impl SimVehicle {
    /// The model file's vehicle with `boom`, at rest in hover trim at the origin, the setpoint
    /// at hover.
    pub fn new(model: &Model, boom: &BoomConfig) -> SimVehicle {
        SimVehicle::with_physics(model, boom, Physics::full(), VehicleSpread::default())
    }

    /// As [`SimVehicle::new`] with the plant's effects `physics` and the vehicle's `spread`.
    pub fn with_physics(model: &Model, boom: &BoomConfig, physics: Physics, spread: VehicleSpread) -> SimVehicle {
        let plant = Plant::with_physics(model, boom, physics, spread);
        let s = &model.simulator;
        let g = &s.sensing;
        let gyro = physics.gyro_filter.then(|| GyroFilter {
            low_pass: Biquad::low_pass(s.physics_rate, g.gyro_cutoff),
            notch: (g.gyro_notch_frequency > 0.0)
                .then(|| Biquad::notch(s.physics_rate, g.gyro_notch_frequency, g.gyro_notch_bandwidth)),
            out: [0.0; 3],
        });
        let rate_every = (s.physics_rate / s.rate_control.loop_rate).round().max(1.0) as u64;
        let hover = plant.hover_command();
        SimVehicle {
            rate: RateController::new(&s.rate_control),
            setpoint: RateSetpoint { body_rates: [0.0; 3], thrust: hover },
            commands: [hover; 4],
            dt: 1.0 / s.physics_rate,
            rate_every,
            step: 0,
            gyro,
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

    /// The plant's state.
    pub fn state(&self) -> &RigidBodyState {
        self.plant.state()
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, to change it.
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// Normalized collective thrust that holds the weight in still air.
    pub fn hover_command(&self) -> f64 {
        self.plant.hover_command()
    }

    /// Normalized collective command for a total thrust in newtons, as PX4 and the companion
    /// normalize it: linear, scaled by the hover command (`T / (m g) * c_hover`, PX4's
    /// `a = g c / c_hover`, PX4's own assumption), with the model file's mass `m` (what the MPC assumes)
    /// and the vehicle's true hover command (what PX4's hover-thrust estimate converges to).
    /// Under the paper's plant this is `T / (4 T_max)` exactly; under the rotor-speed motors the
    /// true thrust is not linear in the command, and the difference is model mismatch.
    pub fn thrust_command(&self, thrust_n: f64) -> f64 {
        if self.plant.physics().motors {
            thrust_n / (self.plant.nominal_mass() * self.plant.gravity()) * self.hover_command()
        } else {
            thrust_n / (4.0 * self.plant.motor_thrust_max())
        }
    }

    /// The rate setpoint in force.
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
        let measured = self.plant.state().body_rates;
        let rates = match &mut self.gyro {
            Some(g) => {
                let y = g.low_pass.apply(&measured);
                g.out = match &mut g.notch {
                    Some(n) => n.apply(&y),
                    None => y,
                };
                g.out
            }
            None => measured,
        };
        if self.step.is_multiple_of(self.rate_every) {
            let torque = self.rate.update(&self.setpoint.body_rates, &rates, self.dt * self.rate_every as f64);
            self.commands = self.rate.mix(self.setpoint.thrust, &torque);
        }
        let t = self.time();
        let wind = field.velocity(self.plant.state().position, t);
        self.plant.step_in_wind(self.dt, &self.commands, wind);
        self.step += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::Biquad;
    use std::f64::consts::PI;

    /// The steady-state gain of `filter` for a sine of `f` Hz sampled at `rate` Hz (the first
    /// second discarded, the next whole second projected onto the sine and cosine).
    fn measured_gain(mut filter: Biquad, rate: f64, f: f64) -> f64 {
        let n = rate as usize;
        let (mut s, mut c) = (0.0, 0.0);
        for k in 0..2 * n {
            let t = k as f64 / rate;
            let y = filter.apply(&[(2.0 * PI * f * t).sin(), 0.0, 0.0])[0];
            if k >= n {
                s += y * (2.0 * PI * f * t).sin();
                c += y * (2.0 * PI * f * t).cos();
            }
        }
        2.0 / n as f64 * (s * s + c * c).sqrt()
    }

    #[test]
    fn gyro_low_pass_has_the_prewarped_butterworth_magnitude() {
        // PX4's LowPassFilter2p is the bilinear transform of the second-order Butterworth,
        // prewarped at the cutoff: |H| = 1 / sqrt(1 + (tan(pi f / fs) / tan(pi fc / fs))^4),
        // -3 dB at fc. At the S500 file's defaults: 1200 Hz, IMU_GYRO_CUTOFF 40 Hz.
        let (rate, cutoff) = (1200.0, 40.0);
        for f in [5.0, 20.0, 40.0, 80.0, 200.0] {
            let r = ((PI * f / rate).tan() / (PI * cutoff / rate).tan()).powi(4);
            let analytic = 1.0 / (1.0 + r).sqrt();
            let g = measured_gain(Biquad::low_pass(rate, cutoff), rate, f);
            assert!((g - analytic).abs() < 2e-3, "{f} Hz: {g} against {analytic}");
        }
        let at_cutoff = measured_gain(Biquad::low_pass(rate, cutoff), rate, cutoff);
        assert!((at_cutoff - std::f64::consts::FRAC_1_SQRT_2).abs() < 2e-3, "{at_cutoff}");
    }

    #[test]
    fn gyro_notch_has_the_closed_form_magnitude() {
        // PX4's NotchFilter (alpha = tan(pi bw / fs), beta = -cos(w0)):
        // |H(w)| = |cos w - cos w0| / sqrt((cos w - cos w0)^2 + alpha^2 sin^2 w), zero at w0.
        // A notch at 100 Hz with IMU_GYRO_NF0_BW's default 20 Hz, at 1200 Hz.
        let (rate, f0, bw) = (1200.0, 100.0, 20.0);
        let alpha = (PI * bw / rate).tan();
        let w0 = 2.0 * PI * f0 / rate;
        for f in [10.0, 80.0, 90.0, 100.0, 110.0, 150.0, 400.0] {
            let w = 2.0 * PI * f / rate;
            let num = (w.cos() - w0.cos()).abs();
            let analytic = num / (num * num + (alpha * w.sin()).powi(2)).sqrt();
            let g = measured_gain(Biquad::notch(rate, f0, bw), rate, f);
            assert!((g - analytic).abs() < 2e-3, "{f} Hz: {g} against {analytic}");
        }
        assert!(measured_gain(Biquad::notch(rate, f0, bw), rate, f0) < 2e-3);
        assert!(measured_gain(Biquad::notch(rate, f0, bw), rate, 10.0) > 0.99);
    }
}
