//! The pitot on the companion itself (the DLVR on I2C): read on a thread of its own, its
//! readings queued in the inbox where `SCALED_PRESSURE`'s would go.
use crate::mavlink::px4::inbox::Inbox;
use crate::wind::PressureSource;
use std::sync::{Arc, Mutex};

/// Polls a pressure source on the companion itself (the DLVR on I2C) on a thread of its own,
/// `rate` times per second on a fixed schedule, and queues its readings where SCALED_PRESSURE
/// would go, stamped with our clock (s since `epoch`) at the read; rejected readings are
/// counted (`Inbox::pitot_source_rejects`). The thread ends once the inbox is dropped.
pub fn spawn_pitot_reader<S: PressureSource + Send + 'static>(
    mut source: S,
    rate: f64,
    inbox: &Arc<Mutex<Inbox>>,
    epoch: std::time::Instant,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let inbox = Arc::downgrade(inbox);
    let period = std::time::Duration::from_secs_f64(1.0 / rate);
    std::thread::Builder::new().name("pitot-reader".into()).spawn(move || {
        let mut next = std::time::Instant::now();
        while let Some(inbox) = inbox.upgrade() {
            let reading = source.poll(epoch.elapsed().as_secs_f64());
            if let Ok(mut ib) = inbox.lock() {
                match reading {
                    Some(Ok(r)) => {
                        ib.pitot.push_pa(r.t, r.dp_pa);
                    }
                    Some(Err(_)) => ib.pitot_source_rejects += 1,
                    None => {}
                }
            }
            drop(inbox);
            next += period;
            let now = std::time::Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                next = now;
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pitot_reader_queues_readings_counts_rejects_and_ends_with_the_inbox() {
        use crate::wind::dlvr::{Dlvr, DlvrStatus};
        use crate::wind::source::{DlvrSource, FrameReader};
        // A bus that gives: good, good, stale, failed read, over and over.
        struct Bus(u32, [u8; 4], [u8; 4]);
        impl FrameReader for Bus {
            type Error = ();
            fn read_frame(&mut self, frame: &mut [u8; 4]) -> Result<(), ()> {
                self.0 += 1;
                *frame = match self.0 % 4 {
                    0 => return Err(()),
                    3 => self.2,
                    _ => self.1,
                };
                Ok(())
            }
        }
        let d = Dlvr::L10D;
        let bus = Bus(0, d.encode(DlvrStatus::Ok, 8200, 20.0), d.encode(DlvrStatus::Stale, 8200, 20.0));
        let inbox = Arc::new(Mutex::new(Inbox::new(4096)));
        let epoch = std::time::Instant::now();
        let reader = spawn_pitot_reader(DlvrSource::new(bus, d, 200.0), 200.0, &inbox, epoch).unwrap();
        let start = std::time::Instant::now();
        let (good, rejects, readings) = loop {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let mut ib = inbox.lock().unwrap();
            if ib.pitot.len() >= 20 {
                let (n, rejects) = (ib.pitot.len(), ib.pitot_source_rejects);
                let readings: Vec<_> = std::iter::from_fn(|| ib.pitot.poll(0.0)).collect();
                break (n, rejects, readings);
            }
            assert!(start.elapsed().as_secs() < 10, "the reader queued {} readings", ib.pitot.len());
        };
        // Two good frames for every stale frame and failed read, in that order.
        assert!(good.abs_diff(rejects as usize) <= 2, "{good} readings, {rejects} rejects");
        let dp = 8.0 * d.pa_per_count();
        assert!(readings.iter().all(|r| r.as_ref().is_ok_and(|r| (r.dp_pa - dp).abs() < 1e-12)));
        let t: Vec<f64> = readings.iter().map(|r| r.as_ref().unwrap().t).collect();
        assert!(t.windows(2).all(|w| w[1] > w[0]) && t[0] >= 0.0, "stamped with our clock at the read");
        // The flight ends (its inbox dropped): the thread ends too.
        drop(inbox);
        reader.join().unwrap();
    }
}
