//! The rigid-body plant: 6-DOF with quaternion attitude, four first-order motors, eq. (2) drag on
//! the full 3-D relative wind, gravity.
//!
//! State (NED inertial, body FRD, origin at the centre of mass): position `p`, velocity `v`,
//! attitude `q` (unit quaternion, body to NED), body rates `omega`, motor thrusts `T_i`.
//!
//! ```text
//! p'     = v
//! M v'   = M g e3 + R(q) (0, 0, -sum T_i) - 1/2 rho Cd A |v - v_w| (v - v_w)
//! I w'   = sum r_i x (0, 0, -T_i) + sum s_i k_m T_i e3 - w x I w
//! q'     = 1/2 q (0, w)
//! T_i'   = (c_i T_max - T_i) / tau_m,     c_i in [0, 1] the motor command (per-motor limits)
//! ```
//!
//! `r_i` are the motor positions about the centre of mass (so an unbalanced boom's offset makes
//! the thrust pitch the nose down), `s_i` the spin directions, `k_m` the torque coefficient; all
//! numbers come from the model file's `[simulator]` table and the boom ([`super::vehicle`]).
//! The drag acts at the centre of mass with the wind there, sampled once per step and held
//! over it (the wind changes on scales of 0.1 s, a step is 1/1200 s). Integration: classic RK4
//! with the quaternion renormalized after each step; its error is measured in
//! `runtime/tests/sim_plant.rs` (fourth order; about 3e-12 m of position error over 2 s of
//! manoeuvring at 1200 Hz).
//!
//! # Beyond eq. (2): the physics the MPC does not model
//!
//! With [`Physics`] effects on (all of them by default, `--physics paper` for none), the plant
//! gains, per rotor `i` at its hub `r_i` (the rotor plane `hub_height` above the centre of mass)
//! with its own airspeed `v_i = R^T (v - v_w) + omega x r_i` (body FRD) and rotor speed
//! `Omega_i = sqrt(T_i / k_f)`:
//!
//! ```text
//! F_i = -(T_i + k_h |v_i,xy|^2) e_z - Omega_i (k_d v_i,x, k_d v_i,y, k_z v_i,z)   thrust, translational lift, H-force, induced inflow
//! M_i = r_i x F_i + s_i k_m T_i e_z + k_flap Omega_i (e_z x v_i)                   lever arm, reaction torque, flap-back
//! D   = -1/2 rho |v_b| diag(CdA_x, CdA_y, CdA_z) v_b                             anisotropic body drag (body axes)
//! B   = -int_0^L 1/2 rho Cd_b d |v_n(s)| v_n(s) ds,  v_n the velocity normal to the boom   boom drag (3-point Gauss), and its moment
//! Omega_i' = (Omega_c - Omega_i) / tau_up|down,   Omega_c = Omega_min + u (Omega_max - Omega_min),   c = (1 - f) u + f u^2
//! ```
//!
//! which is RotorPy's `Multirotor.compute_body_wrench` (the cross-check in
//! `runtime/sim/tests/rotorpy_check.rs`, flapping's sign aside: see [`Physics::flapping`]) with
//! Gazebo's x500 motor model (asymmetric time constants, PX4's SITL command-to-speed map). The
//! motor state stays the static thrust `T_i = k_f Omega_i^2` (the rotor speed is its square root).
//! Every coefficient is the model file's `[simulator.aero]`, each with its source.
use super::vehicle::{BoomConfig, MassProperties};
use super::wind_field::WindField;
use windmpc_model::Model;

/// Number of values in the integrated state.
const NS: usize = 17;

/// The plant's state, see the module doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// m, NED, of the centre of mass.
    pub position: [f64; 3],
    /// m/s, NED.
    pub velocity: [f64; 3],
    /// Unit quaternion `[w, x, y, z]`, body FRD to NED.
    pub attitude: [f64; 4],
    /// rad/s, body FRD.
    pub body_rates: [f64; 3],
    /// N, per motor (PX4 quad-X order).
    pub motor_thrust: [f64; 4],
}

impl RigidBodyState {
    /// At rest at `position`, level, facing +x, motors at `thrust` each.
    pub fn at_rest(position: [f64; 3], thrust: f64) -> RigidBodyState {
        RigidBodyState {
            position,
            velocity: [0.0; 3],
            attitude: [1.0, 0.0, 0.0, 0.0],
            body_rates: [0.0; 3],
            motor_thrust: [thrust; 4],
        }
    }

    /// Rotation matrix body to NED.
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        rotation(&self.attitude)
    }

    /// ZYX Euler angles `[phi, theta, psi]` (rad), the MPC's attitude.
    pub fn euler(&self) -> [f64; 3] {
        euler_from_quaternion(&self.attitude)
    }

    /// Angle between the body z axis and the vertical (rad).
    pub fn tilt(&self) -> f64 {
        self.rotation()[2][2].clamp(-1.0, 1.0).acos()
    }

    /// A point fixed in the body at `r` (m, FRD from the centre of mass): its NED position and
    /// velocity.
    pub fn body_point(&self, r: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let rot = self.rotation();
        let w = self.body_rates;
        let wxr = cross(w, r);
        let p = add(self.position, mat_vec(&rot, r));
        let v = add(self.velocity, mat_vec(&rot, wxr));
        (p, v)
    }

    fn to_array(self) -> [f64; NS] {
        let mut s = [0.0; NS];
        s[0..3].copy_from_slice(&self.position);
        s[3..6].copy_from_slice(&self.velocity);
        s[6..10].copy_from_slice(&self.attitude);
        s[10..13].copy_from_slice(&self.body_rates);
        s[13..17].copy_from_slice(&self.motor_thrust);
        s
    }

    fn from_array(s: &[f64; NS]) -> RigidBodyState {
        RigidBodyState {
            position: [s[0], s[1], s[2]],
            velocity: [s[3], s[4], s[5]],
            attitude: [s[6], s[7], s[8], s[9]],
            body_rates: [s[10], s[11], s[12]],
            motor_thrust: [s[13], s[14], s[15], s[16]],
        }
    }
}

/// Which of the plant's effects beyond eq. (2) are on. Each can be switched off alone
/// (`windmpc sim --without NAME` or `--only NAME`), so its share of a result can be shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Physics {
    /// Rotor drag (H-force), `-Omega k_d v_inplane` at each hub.
    pub rotor_drag: bool,
    /// Induced inflow: thrust changes by `-Omega k_z v_axial` in climb and descent.
    pub inflow: bool,
    /// Translational lift `k_h |v_inplane|^2`.
    pub lift: bool,
    /// Blade flapping's hub moment `k_flap Omega (e_z x v)`, flap-back: the disk tilts away from
    /// the relative wind, so a headwind pitches the nose up. (RotorPy's `M_flap` has the
    /// opposite sign; its own parameter sets all have `k_flap = 0`.)
    pub flapping: bool,
    /// The rotor plane above the centre of mass: the in-plane forces' pitching moment.
    pub hub_offset: bool,
    /// Body drag per body axis instead of eq. (2)'s isotropic `Cd A`.
    pub body_drag: bool,
    /// Cross-flow drag on the boom, and its moment.
    pub boom_drag: bool,
    /// Rotor-speed motors (asymmetric time constants, speed range, PX4's command map) instead of a
    /// first-order thrust lag linear in the command.
    pub motors: bool,
    /// The rotor's flow at the probe: inflow toward the disks, the skewed wake, blade-passage
    /// pressure; off: the assumed downwash profile of before.
    pub probe_flow: bool,
    /// The physical fan jet (slower front, decay, evolving turbulence, a gust that ends).
    pub fan_jet: bool,
    /// PX4's gyro low-pass (and notch) in front of the rate loop.
    pub gyro_filter: bool,
    /// Jitter of the estimate's latency and of the offboard link.
    pub jitter: bool,
    /// A run-to-run spread of mass, drag, rotor coefficients and motor time constants.
    pub spread: bool,
    /// The IEC field's `w` correlated with `u` (the surface layer's Reynolds stress).
    pub uw_correlation: bool,
    /// The IEC field advected at the local speed `V + u` rather than the mean.
    pub local_advection: bool,
}

impl Default for Physics {
    fn default() -> Physics {
        Physics::full()
    }
}

/// An effect name that is not one of [`Physics::NAMES`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown physics effect `{0}` (known: {names})", names = Physics::NAMES.join(", "))]
pub struct UnknownEffect(pub String);

impl Physics {
    /// The effects' names, as `--without` / `--only` take them, in report order.
    pub const NAMES: [&'static str; 15] = [
        "rotor-drag",
        "inflow",
        "lift",
        "flapping",
        "hub-offset",
        "body-drag",
        "boom-drag",
        "motors",
        "probe-flow",
        "fan-jet",
        "gyro-filter",
        "jitter",
        "spread",
        "uw-correlation",
        "local-advection",
    ];

    /// Every effect on.
    pub fn full() -> Physics {
        Physics::paper().with_all(true)
    }

    /// None: eq. (2) and first-order thrust (`--physics paper`).
    pub fn paper() -> Physics {
        Physics {
            rotor_drag: false,
            inflow: false,
            lift: false,
            flapping: false,
            hub_offset: false,
            body_drag: false,
            boom_drag: false,
            motors: false,
            probe_flow: false,
            fan_jet: false,
            gyro_filter: false,
            jitter: false,
            spread: false,
            uw_correlation: false,
            local_advection: false,
        }
    }

    fn with_all(mut self, on: bool) -> Physics {
        for n in Physics::NAMES {
            *self.flag_mut(n).expect("known name") = on;
        }
        self
    }

    fn flag_mut(&mut self, name: &str) -> Option<&mut bool> {
        Some(match name {
            "rotor-drag" => &mut self.rotor_drag,
            "inflow" => &mut self.inflow,
            "lift" => &mut self.lift,
            "flapping" => &mut self.flapping,
            "hub-offset" => &mut self.hub_offset,
            "body-drag" => &mut self.body_drag,
            "boom-drag" => &mut self.boom_drag,
            "motors" => &mut self.motors,
            "probe-flow" => &mut self.probe_flow,
            "fan-jet" => &mut self.fan_jet,
            "gyro-filter" => &mut self.gyro_filter,
            "jitter" => &mut self.jitter,
            "spread" => &mut self.spread,
            "uw-correlation" => &mut self.uw_correlation,
            "local-advection" => &mut self.local_advection,
            _ => return None,
        })
    }

    /// Whether the effect `name` is on.
    pub fn get(&self, name: &str) -> Result<bool, UnknownEffect> {
        let mut p = *self;
        p.flag_mut(name).map(|f| *f).ok_or_else(|| UnknownEffect(name.to_string()))
    }

    /// This set with `name` switched `on`.
    pub fn set(mut self, name: &str, on: bool) -> Result<Physics, UnknownEffect> {
        *self.flag_mut(name).ok_or_else(|| UnknownEffect(name.to_string()))? = on;
        Ok(self)
    }

    /// Only the effect `name` on (for the ablation).
    pub fn only(name: &str) -> Result<Physics, UnknownEffect> {
        Physics::paper().set(name, true)
    }

    /// The names of the effects that are on.
    pub fn on(&self) -> Vec<&'static str> {
        Physics::NAMES.into_iter().filter(|n| self.get(n).unwrap_or(false)).collect()
    }

    /// Any rotor-aerodynamic or airframe-drag effect (the plant's wrench differs from eq. (2)).
    pub fn any_wrench(&self) -> bool {
        self.rotor_drag
            || self.inflow
            || self.lift
            || self.flapping
            || self.hub_offset
            || self.body_drag
            || self.boom_drag
    }
}

/// Multipliers of one run's vehicle on the model file's nominal values (1 without spread).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSpread {
    /// Relative factor on the mass.
    pub mass: f64,
    /// Relative factor on the drag areas.
    pub drag: f64,
    /// Relative factor on the rotor coefficients.
    pub thrust: f64,
    /// Relative factor on the motor time constants.
    pub motor_time: f64,
}

impl Default for VehicleSpread {
    fn default() -> VehicleSpread {
        VehicleSpread { mass: 1.0, drag: 1.0, thrust: 1.0, motor_time: 1.0 }
    }
}

/// The coefficients of [`Physics`]' effects (the model file's `[simulator.aero]`, with the run's
/// spread applied).
#[derive(Debug, Clone, PartialEq)]
struct Aero {
    k_f: f64,
    speed_min: f64,
    speed_max: f64,
    tau_up: f64,
    tau_down: f64,
    thrust_model: f64,
    k_d: f64,
    k_z: f64,
    k_h: f64,
    k_flap: f64,
    /// 1/2 rho Cd A per body axis.
    body: [f64; 3],
    /// 1/2 rho Cd d of the boom.
    boom: f64,
}

/// The rigid-body plant. See the module doc.
#[derive(Debug, Clone)]
pub struct Plant {
    props: MassProperties,
    /// kg, the model file's drone + boom (the MPC's mass; `props.mass` differs under spread).
    nominal_mass: f64,
    gravity: f64,
    /// 1/2 rho Cd A.
    drag: f64,
    thrust_max: f64,
    torque_coefficient: f64,
    motor_time_constant: f64,
    physics: Physics,
    aero: Aero,
    /// Hub positions about the centre of mass (the motor positions, raised by the hub height).
    hubs: [[f64; 3]; 4],
    state: RigidBodyState,
    t: f64,
}

/// Three-point Gauss-Legendre nodes and weights on [0, 1].
const GAUSS3: [(f64, f64); 3] =
    [(0.112_701_665_379_258_3, 5.0 / 18.0), (0.5, 8.0 / 18.0), (0.887_298_334_620_741_7, 5.0 / 18.0)];

impl Plant {
    /// The model file's vehicle with `boom` and every effect of [`Physics`] on, at rest in hover
    /// trim at the origin at `t = 0`.
    pub fn new(model: &Model, boom: &BoomConfig) -> Plant {
        Plant::with_physics(model, boom, Physics::full(), VehicleSpread::default())
    }

    /// As [`Plant::new`] with the effects `physics` and the vehicle's `spread`.
    pub fn with_physics(model: &Model, boom: &BoomConfig, physics: Physics, spread: VehicleSpread) -> Plant {
        let mut props = MassProperties::new(model, *boom);
        let nominal_mass = props.mass;
        props.mass *= spread.mass;
        let s = &model.simulator;
        let a = &s.aero;
        let rho = model.environment.air_density;
        let aero = Aero {
            k_f: a.thrust_coefficient * spread.thrust,
            speed_min: a.rotor_speed_min,
            speed_max: a.rotor_speed_max,
            tau_up: a.time_constant_up * spread.motor_time,
            tau_down: a.time_constant_down * spread.motor_time,
            thrust_model: a.thrust_model_factor,
            k_d: a.rotor_drag_coefficient * spread.thrust,
            k_z: a.inflow_coefficient * spread.thrust,
            k_h: a.translational_lift_coefficient * spread.thrust,
            k_flap: a.flapping_coefficient * spread.thrust,
            body: a.body_drag_area.map(|cda| 0.5 * rho * cda * spread.drag),
            boom: 0.5 * rho * a.boom_drag_coefficient * a.boom_diameter * spread.drag,
        };
        let h = if physics.hub_offset { a.hub_height } else { 0.0 };
        let hubs = props.motor_positions.map(|r| [r[0], r[1], r[2] - h]);
        let mut plant = Plant {
            gravity: model.environment.gravity,
            drag: 0.5 * rho * model.drag_area() * spread.drag,
            thrust_max: s.motor_thrust_max,
            torque_coefficient: s.motor_torque_coefficient,
            motor_time_constant: s.motor_time_constant * spread.motor_time,
            physics,
            aero,
            hubs,
            state: RigidBodyState::at_rest([0.0; 3], 0.0),
            t: 0.0,
            nominal_mass,
            props,
        };
        plant.state = RigidBodyState::at_rest([0.0; 3], plant.hover_thrust_per_motor());
        plant
    }

    /// The rigid body's state.
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    /// Sets the rigid body's state.
    pub fn set_state(&mut self, state: RigidBodyState) {
        self.state = state;
    }

    /// s, simulated time.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The mass properties flown.
    pub fn mass_properties(&self) -> &MassProperties {
        &self.props
    }

    /// kg, the model file's mass of drone + boom (what the MPC assumes; the plant's own mass
    /// differs by the run's spread).
    pub fn nominal_mass(&self) -> f64 {
        self.nominal_mass
    }

    /// m/s^2.
    pub fn gravity(&self) -> f64 {
        self.gravity
    }

    /// The physics that are on.
    pub fn physics(&self) -> &Physics {
        &self.physics
    }

    /// N, one motor's thrust at full command.
    pub fn motor_thrust_max(&self) -> f64 {
        if self.physics.motors { self.aero.k_f * self.aero.speed_max * self.aero.speed_max } else { self.thrust_max }
    }

    /// rad/s, the rotor speed of a static thrust `thrust` (N) under the rotor-speed motors.
    pub fn rotor_speed(&self, thrust: f64) -> f64 {
        (thrust.max(0.0) / self.aero.k_f).sqrt()
    }

    /// N per motor that holds the vehicle's weight (still air, level).
    pub fn hover_thrust_per_motor(&self) -> f64 {
        self.props.mass * self.gravity / 4.0
    }

    /// The motor command (0..1) whose steady thrust is `thrust` N.
    pub fn command_for_thrust(&self, thrust: f64) -> f64 {
        if !self.physics.motors {
            return thrust / self.thrust_max;
        }
        let a = &self.aero;
        let u = ((self.rotor_speed(thrust) - a.speed_min) / (a.speed_max - a.speed_min)).clamp(0.0, 1.0);
        (1.0 - a.thrust_model) * u + a.thrust_model * u * u
    }

    /// The normalized collective command (0..1) of hover: what PX4's hover-thrust estimate
    /// converges to.
    pub fn hover_command(&self) -> f64 {
        self.command_for_thrust(self.hover_thrust_per_motor())
    }

    /// rad/s, the rotor speed a motor command `c` (0..1) settles at: PX4's thrust model
    /// (`c = (1 - f) u + f u^2` solved for the output `u`) and the ESC's linear map from `u` to speed.
    pub fn commanded_rotor_speed(&self, c: f64) -> f64 {
        let a = &self.aero;
        let f = a.thrust_model;
        let u = if f > 1e-9 { (-(1.0 - f) + ((1.0 - f).powi(2) + 4.0 * f * c).sqrt()) / (2.0 * f) } else { c };
        a.speed_min + u.clamp(0.0, 1.0) * (a.speed_max - a.speed_min)
    }

    /// Advances `dt` seconds with motor commands `commands` (each clamped to [0, 1]) in the wind
    /// `field` (sampled at the centre of mass at the start of the step).
    pub fn step(&mut self, dt: f64, commands: &[f64; 4], field: &dyn WindField) {
        let wind = field.velocity(self.state.position, self.t);
        self.step_in_wind(dt, commands, wind);
    }

    /// As [`Plant::step`] with the air velocity at the vehicle given (m/s, NED).
    pub fn step_in_wind(&mut self, dt: f64, commands: &[f64; 4], wind: [f64; 3]) {
        let c = commands.map(|c| if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) });
        // The motors' targets: thrust (first-order lag) or rotor speed.
        let target =
            if self.physics.motors { c.map(|c| self.commanded_rotor_speed(c)) } else { c.map(|c| c * self.thrust_max) };
        let s0 = self.state.to_array();
        let k1 = self.derivative(&s0, &target, wind);
        let k2 = self.derivative(&axpy(&s0, 0.5 * dt, &k1), &target, wind);
        let k3 = self.derivative(&axpy(&s0, 0.5 * dt, &k2), &target, wind);
        let k4 = self.derivative(&axpy(&s0, dt, &k3), &target, wind);
        let mut s = s0;
        for i in 0..NS {
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        let n = (s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]).sqrt();
        for v in &mut s[6..10] {
            *v /= n;
        }
        self.state = RigidBodyState::from_array(&s);
        self.t += dt;
    }

    /// The force (N, NED) and body torque (N m) acting now with wind `wind`, for tests.
    pub fn force_and_torque(&self, wind: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let s = self.state.to_array();
        let (acc, wdot) = self.accelerations(&s, wind);
        let i = self.props.inertia;
        let w = self.state.body_rates;
        let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
        let gyro = cross(w, iw);
        (
            acc.map(|a| a * self.props.mass),
            [i[0] * wdot[0] + gyro[0], i[1] * wdot[1] + gyro[1], i[2] * wdot[2] + gyro[2]],
        )
    }

    /// The aerodynamic and rotor wrench in body axes (N, N m about the centre of mass), gravity
    /// and eq. (2) drag excluded, at the current state with wind `wind` (NED): what the RotorPy
    /// cross-check compares with `Multirotor.compute_body_wrench`.
    pub fn body_wrench(&self, wind: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let s = self.state.to_array();
        self.wrench(&s, wind)
    }

    /// The body wrench of the rotors, body drag and boom (see [`Plant::body_wrench`]).
    fn wrench(&self, s: &[f64; NS], wind: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let p = &self.physics;
        let a = &self.aero;
        let rot = rotation(&[s[6], s[7], s[8], s[9]]);
        let w = [s[10], s[11], s[12]];
        let rel = sub([s[3], s[4], s[5]], wind);
        // Airspeed in body axes: R^T (v - v_w).
        let vb: [f64; 3] = std::array::from_fn(|j| rot[0][j] * rel[0] + rot[1][j] * rel[1] + rot[2][j] * rel[2]);
        let mut f = [0.0; 3];
        let mut m = [0.0; 3];
        for k in 0..4 {
            let r = self.hubs[k];
            let t = s[13 + k];
            let mut fk = [0.0, 0.0, -t];
            let omega = self.rotor_speed(t);
            let vl = add(vb, cross(w, r));
            if p.rotor_drag {
                fk[0] -= omega * a.k_d * vl[0];
                fk[1] -= omega * a.k_d * vl[1];
            }
            if p.inflow {
                fk[2] -= omega * a.k_z * vl[2];
            }
            if p.lift {
                fk[2] -= a.k_h * (vl[0] * vl[0] + vl[1] * vl[1]);
            }
            let arm = cross(r, fk);
            for j in 0..3 {
                f[j] += fk[j];
                m[j] += arm[j];
            }
            m[2] += self.props.motor_spin[k] * self.torque_coefficient * t;
            if p.flapping {
                // k_flap Omega (e_z x v) = k_flap Omega (-v_y, v_x, 0).
                m[0] -= a.k_flap * omega * vl[1];
                m[1] += a.k_flap * omega * vl[0];
            }
        }
        if p.body_drag {
            let speed = norm(vb);
            for j in 0..3 {
                f[j] -= a.body[j] * speed * vb[j];
            }
        }
        let l = self.props.boom.length;
        if p.boom_drag && l > 0.0 {
            for (node, weight) in GAUSS3 {
                let r = [node * l - self.props.com_offset, 0.0, 0.0];
                let vp = add(vb, cross(w, r));
                let vn = [0.0, vp[1], vp[2]];
                let q = a.boom * norm(vn) * weight * l;
                let df = [0.0, -q * vn[1], -q * vn[2]];
                let dm = cross(r, df);
                for j in 0..3 {
                    f[j] += df[j];
                    m[j] += dm[j];
                }
            }
        }
        (f, m)
    }

    fn accelerations(&self, s: &[f64; NS], wind: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let q = [s[6], s[7], s[8], s[9]];
        let rot = rotation(&q);
        let v = [s[3], s[4], s[5]];
        let w = [s[10], s[11], s[12]];
        let rel = sub(v, wind);
        let speed = norm(rel);
        let m = self.props.mass;
        let mut acc = [0.0; 3];
        let mut torque = [0.0; 3];
        if self.physics.any_wrench() {
            let (f, tq) = self.wrench(s, wind);
            let fn_ = mat_vec(&rot, f);
            let eq2 = if self.physics.body_drag { 0.0 } else { self.drag };
            for i in 0..3 {
                acc[i] = fn_[i] / m - eq2 * speed * rel[i] / m;
            }
            torque = tq;
        } else {
            let thrust = [s[13], s[14], s[15], s[16]];
            let total: f64 = thrust.iter().sum();
            for i in 0..3 {
                acc[i] = -rot[i][2] * total / m - self.drag * speed * rel[i] / m;
            }
            for k in 0..4 {
                let r = self.props.motor_positions[k];
                let t = thrust[k];
                // r x (0, 0, -T)
                torque[0] += -r[1] * t;
                torque[1] += r[0] * t;
                torque[2] += self.props.motor_spin[k] * self.torque_coefficient * t;
            }
        }
        acc[2] += self.gravity;
        let i = self.props.inertia;
        let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
        let gyro = cross(w, iw);
        let wdot = [(torque[0] - gyro[0]) / i[0], (torque[1] - gyro[1]) / i[1], (torque[2] - gyro[2]) / i[2]];
        (acc, wdot)
    }

    /// The motors' rate of thrust change toward `target` (a thrust, or a rotor speed with the
    /// rotor-speed motors).
    fn motor_rate(&self, thrust: f64, target: f64) -> f64 {
        if !self.physics.motors {
            return (target - thrust) / self.motor_time_constant;
        }
        let a = &self.aero;
        let omega = self.rotor_speed(thrust);
        let tau = if target > omega { a.tau_up } else { a.tau_down };
        // T = k_f Omega^2: T' = 2 k_f Omega Omega' (Omega floored at 1 rad/s so a stopped rotor
        // can start).
        2.0 * a.k_f * omega.max(1.0) * (target - omega) / tau
    }

    fn derivative(&self, s: &[f64; NS], targets: &[f64; 4], wind: [f64; 3]) -> [f64; NS] {
        let (acc, wdot) = self.accelerations(s, wind);
        let q = [s[6], s[7], s[8], s[9]];
        let w = [s[10], s[11], s[12]];
        let mut d = [0.0; NS];
        d[0..3].copy_from_slice(&s[3..6]);
        d[3..6].copy_from_slice(&acc);
        // q' = 1/2 q (0, w)
        d[6] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2]);
        d[7] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]);
        d[8] = 0.5 * (q[0] * w[1] - q[1] * w[2] + q[3] * w[0]);
        d[9] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]);
        d[10..13].copy_from_slice(&wdot);
        for k in 0..4 {
            d[13 + k] = self.motor_rate(s[13 + k], targets[k]);
        }
        d
    }
}

/// Rotation matrix (body to NED) of a unit quaternion `[w, x, y, z]`.
pub fn rotation(q: &[f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = *q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// ZYX Euler angles `[phi, theta, psi]` of a unit quaternion (body to NED).
pub fn euler_from_quaternion(q: &[f64; 4]) -> [f64; 3] {
    let r = rotation(q);
    let phi = r[2][1].atan2(r[2][2]);
    let theta = (-r[2][0]).clamp(-1.0, 1.0).asin();
    let psi = r[1][0].atan2(r[0][0]);
    [phi, theta, psi]
}

/// The unit quaternion of ZYX Euler angles.
pub fn quaternion_from_euler(e: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (0.5 * e[0]).sin_cos();
    let (sp, cp) = (0.5 * e[1]).sin_cos();
    let (sy, cy) = (0.5 * e[2]).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

pub(crate) fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn axpy(s: &[f64; NS], h: f64, k: &[f64; NS]) -> [f64; NS] {
    let mut out = *s;
    for i in 0..NS {
        out[i] += h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        for e in [[0.1, -0.2, 0.3], [-0.5, 0.4, -2.0], [0.0, 0.0, 3.0]] {
            let back = euler_from_quaternion(&quaternion_from_euler(e));
            for i in 0..3 {
                assert!((back[i] - e[i]).abs() < 1e-12, "{e:?} -> {back:?}");
            }
        }
        // Pitch nose-up tilts the body x axis up (NED z negative).
        let r = rotation(&quaternion_from_euler([0.0, 0.3, 0.0]));
        assert!(r[2][0] < 0.0);
    }
}
