//! Where pitot readings come from: a [`PressureSource`] hands the pipeline timestamped
//! differential pressures (or the reason a reading was unusable), polled with the caller's
//! monotonic time so the math never reads a clock.
//!
//! Two implementations:
//! - [`PushSource`]: the seam for MAVLink (`SCALED_PRESSURE.press_diff`, hPa, when the flight
//!   controller reads the sensor). The link code pushes `(time, press_diff)` as messages arrive;
//!   the control loop drains them. A fixed-capacity queue, no mavlink dependency here.
//! - [`DlvrSource`]: the sensor read directly over I2C by the companion computer, through a
//!   [`FrameReader`]. With the `i2c` feature, `LinuxI2CDevice` (i2cdev, `/dev/i2c-*`) is one;
//!   `open_linux_i2c` (feature `i2c`) opens it at the DLVR's address. Without the feature the default build
//!   needs no hardware, and tests use an in-memory reader.

use super::dlvr::Dlvr;
use super::pipeline::RejectReason;

/// One differential-pressure reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureReading {
    /// s, monotonic.
    pub t: f64,
    /// Pa.
    pub dp_pa: f64,
}

/// A non-blocking source of readings.
pub trait PressureSource {
    /// The next reading available at time `now`, `None` if there is none yet.
    fn poll(&mut self, now: f64) -> Option<Result<PressureReading, RejectReason>>;
}

/// The MAVLink seam: readings pushed by the link, drained by the loop (FIFO, fixed capacity;
/// when full, the oldest reading is dropped and counted).
#[derive(Debug, Clone)]
pub struct PushSource {
    t: Box<[f64]>,
    dp: Box<[f64]>,
    head: usize,
    len: usize,
    dropped: u64,
}

impl PushSource {
    /// A source holding at most `capacity` frames.
    pub fn with_capacity(capacity: usize) -> PushSource {
        let cap = capacity.max(1);
        PushSource {
            t: vec![0.0; cap].into_boxed_slice(),
            dp: vec![0.0; cap].into_boxed_slice(),
            head: 0,
            len: 0,
            dropped: 0,
        }
    }

    /// Queues a differential pressure in Pa. Returns false if the oldest reading was dropped.
    pub fn push_pa(&mut self, t: f64, dp_pa: f64) -> bool {
        let cap = self.t.len();
        let mut kept = true;
        if self.len == cap {
            self.head = (self.head + 1) % cap;
            self.len -= 1;
            self.dropped += 1;
            kept = false;
        }
        let i = (self.head + self.len) % cap;
        self.t[i] = t;
        self.dp[i] = dp_pa;
        self.len += 1;
        kept
    }

    /// Queues `SCALED_PRESSURE.press_diff` (hPa; 1 hPa = 100 Pa).
    pub fn push_press_diff_hpa(&mut self, t: f64, press_diff_hpa: f64) -> bool {
        self.push_pa(t, press_diff_hpa * 100.0)
    }

    /// Frames waiting.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no frame is waiting.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Readings dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl PressureSource for PushSource {
    fn poll(&mut self, _now: f64) -> Option<Result<PressureReading, RejectReason>> {
        if self.len == 0 {
            return None;
        }
        let r = PressureReading { t: self.t[self.head], dp_pa: self.dp[self.head] };
        self.head = (self.head + 1) % self.t.len();
        self.len -= 1;
        Some(Ok(r))
    }
}

/// Reads one raw 4-byte DLVR frame.
pub trait FrameReader {
    /// A failed read.
    type Error;
    /// Reads one 4-byte DLVR frame.
    ///
    /// # Errors
    ///
    /// The bus's error; the pipeline counts it as a rejected sample.
    fn read_frame(&mut self, frame: &mut [u8; 4]) -> Result<(), Self::Error>;
}

/// The DLVR polled through a [`FrameReader`] at most once per sample period; each frame is
/// decoded (stale, fault and out-of-range frames come back as the reason) and stamped `now`.
#[derive(Debug)]
pub struct DlvrSource<R> {
    reader: R,
    dlvr: Dlvr,
    period: f64,
    last_read: Option<f64>,
}

impl<R: FrameReader> DlvrSource<R> {
    /// Reads at most `sample_rate` times per second (the DLVR needs >= 7 ms per conversion;
    /// reading faster returns stale frames).
    pub fn new(reader: R, dlvr: Dlvr, sample_rate: f64) -> DlvrSource<R> {
        DlvrSource { reader, dlvr, period: 1.0 / sample_rate, last_read: None }
    }

    /// The reader, to configure it.
    pub fn reader_mut(&mut self) -> &mut R {
        &mut self.reader
    }
}

impl<R: FrameReader> PressureSource for DlvrSource<R> {
    fn poll(&mut self, now: f64) -> Option<Result<PressureReading, RejectReason>> {
        if let Some(last) = self.last_read {
            // A small tolerance so a loop running exactly at the sample rate is not skipped.
            if now - last < self.period * (1.0 - 1e-3) {
                return None;
            }
        }
        self.last_read = Some(now);
        let mut frame = [0u8; 4];
        if self.reader.read_frame(&mut frame).is_err() {
            return Some(Err(RejectReason::SourceError));
        }
        Some(self.dlvr.decode(&frame).map(|r| PressureReading { t: now, dp_pa: r.dp_pa }).map_err(RejectReason::from))
    }
}

#[cfg(feature = "i2c")]
impl FrameReader for i2cdev::linux::LinuxI2CDevice {
    type Error = i2cdev::linux::LinuxI2CError;
    fn read_frame(&mut self, frame: &mut [u8; 4]) -> Result<(), Self::Error> {
        i2cdev::core::I2CDevice::read(self, frame)
    }
}

/// Opens the DLVR on a Linux I2C bus (`/dev/i2c-1` on a Raspberry Pi) at its address 0x28.
#[cfg(feature = "i2c")]
pub fn open_linux_i2c(
    bus: impl AsRef<std::path::Path>,
    dlvr: Dlvr,
    sample_rate: f64,
) -> Result<DlvrSource<i2cdev::linux::LinuxI2CDevice>, i2cdev::linux::LinuxI2CError> {
    let dev = i2cdev::linux::LinuxI2CDevice::new(bus, super::dlvr::I2C_ADDRESS)?;
    Ok(DlvrSource::new(dev, dlvr, sample_rate))
}

#[cfg(test)]
mod tests {
    use super::super::dlvr::DlvrStatus;
    use super::*;

    #[test]
    fn push_source_is_fifo_converts_hpa_and_drops_oldest_when_full() {
        let mut s = PushSource::with_capacity(2);
        assert!(s.poll(0.0).is_none());
        assert!(s.push_press_diff_hpa(0.1, 0.098));
        assert!(s.push_pa(0.2, 5.0));
        assert!(!s.push_pa(0.3, 6.0));
        assert_eq!(s.dropped(), 1);
        let r = s.poll(1.0).unwrap().unwrap();
        assert_eq!(r, PressureReading { t: 0.2, dp_pa: 5.0 });
        assert_eq!(s.poll(1.0).unwrap().unwrap().t, 0.3);
        assert!(s.is_empty());
        let mut h = PushSource::with_capacity(1);
        h.push_press_diff_hpa(0.0, 0.098);
        assert!((h.poll(0.0).unwrap().unwrap().dp_pa - 9.8).abs() < 1e-12);
    }

    struct Frames(Vec<Result<[u8; 4], ()>>);
    impl FrameReader for Frames {
        type Error = ();
        fn read_frame(&mut self, frame: &mut [u8; 4]) -> Result<(), ()> {
            let f = if self.0.is_empty() { Err(()) } else { self.0.remove(0) }?;
            *frame = f;
            Ok(())
        }
    }

    #[test]
    fn dlvr_source_rate_limits_decodes_and_reports_bad_frames() {
        let d = Dlvr::L10D;
        let good = d.encode(DlvrStatus::Ok, 8200, 20.0);
        let stale = d.encode(DlvrStatus::Stale, 8200, 20.0);
        let fault = d.encode(DlvrStatus::Fault, 8200, 20.0);
        let mut s = DlvrSource::new(Frames(vec![Ok(good), Ok(stale), Ok(fault), Err(())]), d, 100.0);
        let r = s.poll(1.0).unwrap().unwrap();
        assert_eq!(r.t, 1.0);
        assert!((r.dp_pa - 8.0 * d.pa_per_count()).abs() < 1e-12);
        assert!(s.poll(1.005).is_none());
        assert_eq!(s.poll(1.01), Some(Err(RejectReason::SensorStale)));
        assert_eq!(s.poll(1.02), Some(Err(RejectReason::SensorFault)));
        assert_eq!(s.poll(1.03), Some(Err(RejectReason::SourceError)));
    }
}
