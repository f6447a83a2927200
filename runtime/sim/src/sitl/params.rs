//! The vehicle's parameters as PX4's parameter protocol serves them: `PARAM_REQUEST_LIST` gets
//! every parameter (index, count, type), `PARAM_REQUEST_READ` one by name or index, `PARAM_SET`
//! a new value echoed back as `PARAM_VALUE`. Integers travel bytewise in the float field, as
//! PX4 sends them (`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE` in AUTOPILOT_VERSION).
//!
//! Only parameters the sitl acts on (or that clients read at connection, e.g. MAVSDK's
//! calibration check `CAL_*0_ID`) are listed; a name not listed gets PX4's answer, the
//! STATUSTEXT `[pm] unknown param: NAME` and no PARAM_VALUE.

/// A parameter's value: PX4 has INT32 and REAL32 parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// An INT32 parameter.
    Int(i32),
    /// A REAL32 parameter.
    Float(f32),
}

impl Value {
    /// The PARAM_VALUE float field: a float as is, an int's bytes.
    pub fn wire(self) -> f32 {
        match self {
            Value::Int(i) => f32::from_bits(i as u32),
            Value::Float(f) => f,
        }
    }

    /// The value as a number.
    pub fn as_f64(self) -> f64 {
        match self {
            Value::Int(i) => f64::from(i),
            Value::Float(f) => f64::from(f),
        }
    }

    /// Whether it is an INT32 parameter.
    pub fn is_int(self) -> bool {
        matches!(self, Value::Int(_))
    }
}

/// The parameter table, in a fixed order (the indices a ground station sees).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    entries: Vec<(&'static str, Value)>,
}

/// PX4's defaults (v1.12-v1.16; those of fly's pre-flight check as PX4 SITL v1.12 shows them:
/// no SENS_EN_DLVR, no MAV_x_CONFIG) for what the sitl models; `hover` is the plant's hover
/// command (PX4's `MPC_THR_HOVER` once its hover-thrust estimate converged), `rc` whether an RC
/// is configured (`COM_RC_IN_MODE` 0: RC, 4: none).
pub fn px4_defaults(hover: f64, rc: bool, offboard_loss_timeout: f64) -> Params {
    use Value::{Float, Int};
    Params {
        entries: vec![
            ("CAL_ACC0_ID", Int(1_310_988)),
            ("CAL_GYRO0_ID", Int(1_310_988)),
            ("CAL_MAG0_ID", Int(197_388)),
            ("COM_DISARM_LAND", Float(2.0)),
            ("COM_DL_LOSS_T", Int(10)),
            ("COM_OBL_ACT", Int(0)),
            ("COM_OBL_RC_ACT", Int(0)),
            ("COM_OF_LOSS_T", Float(offboard_loss_timeout as f32)),
            ("COM_RCL_EXCEPT", Int(0)),
            ("COM_RC_IN_MODE", Int(if rc { 0 } else { 4 })),
            ("COM_RC_LOSS_T", Float(0.5)),
            ("COM_RC_OVERRIDE", Int(1)),
            // The MAVLink instances as PX4 SITL has them: no MAV_x_CONFIG (its startup script
            // starts the links), MAV_1 the onboard one.
            ("MAV_0_FORWARD", Int(1)),
            ("MAV_0_MODE", Int(0)),
            ("MAV_0_RATE", Int(1200)),
            ("MAV_1_FORWARD", Int(0)),
            ("MAV_1_MODE", Int(2)),
            ("MAV_1_RATE", Int(0)),
            ("MAV_2_FORWARD", Int(0)),
            ("MAV_2_MODE", Int(0)),
            ("MAV_2_RATE", Int(0)),
            ("MAV_SYS_ID", Int(1)),
            ("MAV_TYPE", Int(2)),
            ("MIS_TAKEOFF_ALT", Float(2.5)),
            ("MPC_LAND_SPEED", Float(0.7)),
            ("MPC_THR_HOVER", Float(hover as f32)),
            ("MPC_USE_HTE", Int(1)),
            ("NAV_DLL_ACT", Int(0)),
            ("NAV_RCL_ACT", Int(2)),
            ("SENS_DPRES_OFF", Float(0.0)),
            ("SYS_AUTOSTART", Int(4001)),
            ("THR_MDL_FAC", Float(0.0)),
        ],
    }
}

/// What PARAM_SET did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetResult {
    /// Stored; echo this (index, value).
    Set(usize, Value),
    /// No such parameter.
    Unknown,
}

impl Params {
    /// The number of parameters (PARAM_VALUE's `param_count`).
    pub fn count(&self) -> usize {
        self.entries.len()
    }

    /// `(name, value)` at `index`.
    pub fn at(&self, index: usize) -> Option<(&'static str, Value)> {
        self.entries.get(index).copied()
    }

    /// The index of `name` (PARAM_VALUE's `param_index`).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.entries.iter().position(|(n, _)| *n == name)
    }

    /// The value of `name`.
    pub fn get(&self, name: &str) -> Option<Value> {
        self.index_of(name).map(|i| self.entries[i].1)
    }

    /// The value of `name` as a number (panics on a name not in the table: a bug).
    pub fn num(&self, name: &str) -> f64 {
        self.get(name).unwrap_or_else(|| panic!("parameter {name} not in the table")).as_f64()
    }

    /// PARAM_SET: `wire` decoded by the parameter's own type (an int's bytes, as PX4 reads them).
    pub fn set(&mut self, name: &str, wire: f32) -> SetResult {
        let Some(i) = self.index_of(name) else { return SetResult::Unknown };
        let v = match self.entries[i].1 {
            Value::Int(_) => Value::Int(wire.to_bits() as i32),
            Value::Float(_) => Value::Float(wire),
        };
        self.entries[i].1 = v;
        SetResult::Set(i, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ints_travel_bytewise_and_unknown_names_are_refused() {
        let mut p = px4_defaults(0.4, false, 1.0);
        let i = p.index_of("COM_OBL_RC_ACT").unwrap();
        assert_eq!(p.at(i).unwrap().1.wire().to_bits(), 0);
        assert_eq!(p.set("COM_OBL_RC_ACT", f32::from_bits(5)), SetResult::Set(i, Value::Int(5)));
        assert_eq!(p.num("COM_OBL_RC_ACT"), 5.0);
        // 5.0 as a float would be 0x40a00000 bytewise: read back as that integer, as PX4 does.
        p.set("COM_OBL_RC_ACT", 5.0);
        assert_eq!(p.num("COM_OBL_RC_ACT"), f64::from(0x40a0_0000));
        assert_eq!(
            p.set("COM_OF_LOSS_T", 0.5),
            SetResult::Set(p.index_of("COM_OF_LOSS_T").unwrap(), Value::Float(0.5))
        );
        assert_eq!(p.set("NO_SUCH_PARAM", 1.0), SetResult::Unknown);
        assert_eq!(p.num("COM_RC_IN_MODE"), 4.0);
        assert!(p.count() >= 15);
    }
}
