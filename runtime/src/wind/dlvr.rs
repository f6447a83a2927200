//! The All Sensors DLVR-L10D frame (Mateksys ASPD-DLVR / AS-DLVR-I2C): decoding and encoding.
//!
//! The sensor answers an I2C read (address [`I2C_ADDRESS`]) with up to four bytes:
//!
//! ```text
//! byte 0: S1 S0 P13..P8     status (2 bits) and the 6 MSBs of the 14-bit pressure count
//! byte 1: P7..P0            the 8 LSBs of the pressure count
//! byte 2: T10..T3           the 8 MSBs of the 11-bit temperature count
//! byte 3: T2 T1 T0 x x x x x  the 3 LSBs of the temperature and 5 filler bits
//! ```
//!
//! Transfer function (datasheet DS-0300; PX4, ArduPilot and INAV agree), for a differential
//! ("D") part of span `FSS = 2 * full_scale` (20 inH2O for the +-10 inH2O L10D):
//! `P[inH2O] = 1.25 * (P_cnt - 8192) / 2^14 * FSS` and `T[degC] = T_cnt * 200 / 2047 - 50`.
//! One count is `1.25 * 20 / 16384 inH2O = 0.38 Pa` on the L10D.
//!
//! Status `00` is a new reading; `10` (stale: read again before a new conversion finished),
//! `11` (fault) and the reserved `01` are rejected: the frame is not used. A pressure beyond the
//! part's calibrated range (`|P| > full_scale`, counts outside 10 %..90 %) is rejected as well,
//! since the output is not specified there. Decoding is pure: no I/O, no allocation.

/// Preconfigured 7-bit I2C address of the DLVR.
pub const I2C_ADDRESS: u16 = 0x28;
/// One inch of water column in pascals (conventional, 4 degC; PX4's `M_INH_TO_PA`).
pub const PA_PER_INH2O: f64 = 249.088_91;
/// The pressure count at zero differential pressure ("D" parts: mid-scale).
pub const ZERO_COUNT: u16 = 8192;
/// Full 14-bit count range.
pub const COUNT_MAX: u16 = 0x3FFF;

/// The two status bits of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DlvrStatus {
    /// `00`: a new conversion.
    Ok,
    /// `01`: reserved by the datasheet.
    Reserved,
    /// `10`: stale, the same conversion was already read.
    Stale,
    /// `11`: fault (diagnostic condition in the sensor).
    Fault,
}

impl DlvrStatus {
    fn from_bits(bits: u8) -> DlvrStatus {
        match bits & 0b11 {
            0b00 => DlvrStatus::Ok,
            0b01 => DlvrStatus::Reserved,
            0b10 => DlvrStatus::Stale,
            _ => DlvrStatus::Fault,
        }
    }
    fn bits(self) -> u8 {
        match self {
            DlvrStatus::Ok => 0b00,
            DlvrStatus::Reserved => 0b01,
            DlvrStatus::Stale => 0b10,
            DlvrStatus::Fault => 0b11,
        }
    }
}

/// Why a frame was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DlvrError {
    /// Fewer than the two pressure bytes.
    ShortFrame,
    /// Status `10`: no new conversion since the last read.
    Stale,
    /// Status `11`.
    Fault,
    /// Status `01` (reserved).
    Reserved,
    /// Pressure beyond the calibrated range `+-full_scale`.
    OutOfRange,
}

/// A decoded, usable reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlvrReading {
    /// The raw 14-bit pressure count.
    pub pressure_count: u16,
    /// Differential pressure (Pa), positive when the total port sees the higher pressure.
    pub dp_pa: f64,
    /// Temperature (degC), present when the frame holds the temperature bytes.
    pub temperature_c: Option<f64>,
}

/// The transfer function of one DLVR part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dlvr {
    /// The part's +- range (inH2O): 10 for the L10D.
    pub full_scale_inh2o: f64,
}

impl Dlvr {
    /// The DLVR-L10D (+-10 inH2O).
    pub const L10D: Dlvr = Dlvr { full_scale_inh2o: 10.0 };

    /// A decoder for a sensor of +- `full_scale_inh2o` inH2O.
    pub fn new(full_scale_inh2o: f64) -> Dlvr {
        Dlvr { full_scale_inh2o }
    }

    /// Pascals per pressure count (0.380 Pa on the L10D).
    pub fn pa_per_count(&self) -> f64 {
        1.25 * 2.0 * self.full_scale_inh2o / 16384.0 * PA_PER_INH2O
    }

    /// The calibrated range, +- this many pascals.
    pub fn full_scale_pa(&self) -> f64 {
        self.full_scale_inh2o * PA_PER_INH2O
    }

    /// Differential pressure (Pa) of a pressure count.
    pub fn count_to_pa(&self, count: u16) -> f64 {
        (f64::from(count) - f64::from(ZERO_COUNT)) * self.pa_per_count()
    }

    /// The count a pressure quantizes to (rounded, saturated to the 14-bit range).
    pub fn pa_to_count(&self, dp_pa: f64) -> u16 {
        let c = f64::from(ZERO_COUNT) + dp_pa / self.pa_per_count();
        if c.is_nan() {
            return ZERO_COUNT;
        }
        c.round().clamp(0.0, f64::from(COUNT_MAX)) as u16
    }

    /// Decodes a 2-, 3- or 4-byte frame. Extra bytes are ignored.
    pub fn decode(&self, frame: &[u8]) -> Result<DlvrReading, DlvrError> {
        if frame.len() < 2 {
            return Err(DlvrError::ShortFrame);
        }
        match DlvrStatus::from_bits(frame[0] >> 6) {
            DlvrStatus::Ok => {}
            DlvrStatus::Stale => return Err(DlvrError::Stale),
            DlvrStatus::Fault => return Err(DlvrError::Fault),
            DlvrStatus::Reserved => return Err(DlvrError::Reserved),
        }
        let count = (u16::from(frame[0] & 0x3F) << 8) | u16::from(frame[1]);
        let dp_pa = self.count_to_pa(count);
        // A relative tolerance keeps the range edge (count 1638.4 / 14745.6 in exact arithmetic)
        // from depending on rounding.
        if dp_pa.abs() > self.full_scale_pa() * (1.0 + 1e-12) {
            return Err(DlvrError::OutOfRange);
        }
        let temperature_c = match frame.len() {
            2 => None,
            3 => Some(temperature_from_count(u16::from(frame[2]) << 3)),
            _ => Some(temperature_from_count((u16::from(frame[2]) << 3) | u16::from(frame[3] >> 5))),
        };
        Ok(DlvrReading { pressure_count: count, dp_pa, temperature_c })
    }

    /// Encodes a frame (the inverse of [`Dlvr::decode`]), for the sensor model and tests.
    pub fn encode(&self, status: DlvrStatus, pressure_count: u16, temperature_c: f64) -> [u8; 4] {
        let p = pressure_count.min(COUNT_MAX);
        let t = temperature_to_count(temperature_c);
        [(status.bits() << 6) | (p >> 8) as u8, (p & 0xFF) as u8, (t >> 3) as u8, ((t & 0x7) << 5) as u8]
    }
}

/// Temperature (degC) of an 11-bit count: `T = count * 200 / 2047 - 50`.
pub fn temperature_from_count(count: u16) -> f64 {
    f64::from(count & 0x7FF) * 200.0 / 2047.0 - 50.0
}

/// The 11-bit count of a temperature (rounded, saturated to -50..150 degC).
pub fn temperature_to_count(temperature_c: f64) -> u16 {
    let c = (temperature_c + 50.0) * 2047.0 / 200.0;
    if c.is_nan() { 0 } else { c.round().clamp(0.0, 2047.0) as u16 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_is_0_38_pa_per_count() {
        let d = Dlvr::L10D;
        assert!((d.pa_per_count() - 0.380_0).abs() < 1e-3, "{}", d.pa_per_count());
        assert!((d.full_scale_pa() - 2490.8891).abs() < 1e-9);
    }

    #[test]
    fn decodes_the_datasheet_layout() {
        let d = Dlvr::L10D;
        // Status 00, count 0x2100 = 8448 (256 counts above zero), temperature count 0x3FF = 1023.
        let r = d.decode(&[0x21, 0x00, 0x7F, 0xE0]).unwrap();
        assert_eq!(r.pressure_count, 0x2100);
        assert!((r.dp_pa - 256.0 * d.pa_per_count()).abs() < 1e-12);
        let t = r.temperature_c.unwrap();
        assert!((t - (1023.0 * 200.0 / 2047.0 - 50.0)).abs() < 1e-12);
        // Mid-scale reads zero; below mid-scale is negative (flow from behind), not folded.
        assert_eq!(d.decode(&[0x20, 0x00]).unwrap().dp_pa, 0.0);
        assert!(d.decode(&[0x1F, 0x00]).unwrap().dp_pa < 0.0);
        assert_eq!(d.decode(&[0x20, 0x00]).unwrap().temperature_c, None);
    }

    #[test]
    fn stale_fault_reserved_and_short_frames_are_rejected() {
        let d = Dlvr::L10D;
        assert_eq!(d.decode(&[0x80 | 0x20, 0x00, 0, 0]), Err(DlvrError::Stale));
        assert_eq!(d.decode(&[0xC0 | 0x20, 0x00, 0, 0]), Err(DlvrError::Fault));
        assert_eq!(d.decode(&[0x40 | 0x20, 0x00, 0, 0]), Err(DlvrError::Reserved));
        assert_eq!(d.decode(&[0x20]), Err(DlvrError::ShortFrame));
        assert_eq!(d.decode(&[]), Err(DlvrError::ShortFrame));
    }

    #[test]
    fn beyond_range_is_rejected_at_the_10_and_90_percent_points() {
        let d = Dlvr::L10D;
        let frame = |c: u16| d.encode(DlvrStatus::Ok, c, 20.0);
        assert!(d.decode(&frame(1639)).is_ok());
        assert!(d.decode(&frame(14745)).is_ok());
        assert_eq!(d.decode(&frame(1638)), Err(DlvrError::OutOfRange));
        assert_eq!(d.decode(&frame(14746)), Err(DlvrError::OutOfRange));
        assert_eq!(d.decode(&frame(0)), Err(DlvrError::OutOfRange));
        assert_eq!(d.decode(&frame(COUNT_MAX)), Err(DlvrError::OutOfRange));
    }

    #[test]
    fn encode_decode_round_trip() {
        let d = Dlvr::L10D;
        for dp in [-2400.0, -10.0, -0.2, 0.0, 0.19, 0.2, 3.7, 9.8, 1000.0, 2490.0] {
            let c = d.pa_to_count(dp);
            let r = d.decode(&d.encode(DlvrStatus::Ok, c, 21.5)).unwrap();
            assert!((r.dp_pa - dp).abs() <= 0.5 * d.pa_per_count() + 1e-12, "{dp} -> {}", r.dp_pa);
            assert!((r.temperature_c.unwrap() - 21.5).abs() <= 0.5 * 200.0 / 2047.0 + 1e-12);
        }
        assert_eq!(d.pa_to_count(f64::NAN), ZERO_COUNT);
        assert_eq!(d.pa_to_count(1e9), COUNT_MAX);
        assert_eq!(d.pa_to_count(-1e9), 0);
    }
}
