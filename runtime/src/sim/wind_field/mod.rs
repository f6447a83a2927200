//! Wind fields for the simulator: what the air does at any point near the vehicle and its probe.
//!
//! Convention: positions are NED (m) in the inertial frame of the experiment, with the vehicle's
//! reference at the origin facing +x (psi = 0), so its probe is upstream at `+L e1`. The mean wind
//! blows toward `-x`: a field of mean speed `U` has mean air velocity `-U e1`, which the probe
//! reads as a headwind of `+U` (the project's sign, `v^w = -w Rz(psi) e1`).
//!
//! Every field is deterministic given its seed, and cheap to query (the closed loop asks for
//! the wind at the vehicle and at the probe tip at every plant step).

/// A wind field: the air's velocity at a point and time.
pub trait WindField: Send + Sync {
    /// Air velocity (m/s, NED) at position `p` (m, NED) and time `t` (s).
    fn velocity(&self, p: [f64; 3], t: f64) -> [f64; 3];
}

/// A uniform, constant wind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steady {
    /// Air velocity (m/s, NED).
    pub velocity: [f64; 3],
}

impl Steady {
    /// A steady headwind of `speed` m/s for a vehicle facing +x (air moving toward -x).
    pub fn headwind(speed: f64) -> Steady {
        Steady { velocity: [-speed, 0.0, 0.0] }
    }
}

impl WindField for Steady {
    fn velocity(&self, _p: [f64; 3], _t: f64) -> [f64; 3] {
        self.velocity
    }
}
