//! Link faults for testing a client (`--fault frame-loss`, `frame-bursts`, `frame-reorder`,
//! `frame-latency` on their schedule, [`super::link_faults`]): a UDP relay
//! between the vehicle's link and the client that drops, delays and reorders whole datagrams in
//! both directions, so a loss shows as a gap in the MAVLink sequence numbers and a reordering as
//! a frame out of sequence, as on a real radio link.
//!
//! ```text
//! vehicle Link (udpout:127.0.0.1:R) <-> [A bound at R | FaultQueue | B] <-> client
//!   client udpout:HOST:PORT (the vehicle sends there): B bound anywhere, sends to HOST:PORT
//!   client udpin:ADDR (the vehicle listens):           B bound at ADDR, replies to who spoke
//! ```
//!
//! [`FaultQueue`] is the pure part (seeded, clocked by its caller), unit-tested; the relay thread
//! is a loop over two sockets, its clock the vehicle's sim time (`speed` x its wall time), the
//! faults of each arriving datagram the schedule's at that time.

use std::collections::VecDeque;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The faults of one direction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Probability a datagram is dropped.
    pub loss: f64,
    /// s each datagram is held.
    pub latency: f64,
    /// Probability a datagram is held back behind the next one.
    pub reorder: f64,
}

impl Faults {
    /// Whether any fault is set (else datagrams pass unchanged).
    pub fn any(&self) -> bool {
        self.loss > 0.0 || self.latency > 0.0 || self.reorder > 0.0
    }
}

/// Datagrams in flight: dropped, held for the latency, swapped with the next.
#[derive(Debug)]
pub struct FaultQueue {
    faults: Faults,
    rng: u64,
    queue: VecDeque<(f64, Vec<u8>)>,
    /// A datagram held back until the next one has gone.
    held: Option<Vec<u8>>,
    /// Datagrams dropped so far.
    pub dropped: u64,
    /// Datagrams held back behind the next one so far.
    pub reordered: u64,
}

impl FaultQueue {
    /// An empty queue with `faults`, its random draws seeded by `seed`.
    pub fn new(faults: Faults, seed: u64) -> FaultQueue {
        FaultQueue {
            faults,
            rng: seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1,
            queue: VecDeque::new(),
            held: None,
            dropped: 0,
            reordered: 0,
        }
    }

    /// Switches the faults for what arrives from now on (what is in flight keeps its due time).
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
    }

    /// Datagrams in flight (held back for a reordering included).
    pub fn in_flight(&self) -> usize {
        self.queue.len() + usize::from(self.held.is_some())
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        (self.rng >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A datagram arrives at `now` (s).
    pub fn push(&mut self, datagram: Vec<u8>, now: f64) {
        if self.uniform() < self.faults.loss {
            self.dropped += 1;
            return;
        }
        let due = now + self.faults.latency;
        if self.held.is_none() && self.uniform() < self.faults.reorder {
            self.held = Some(datagram);
            self.reordered += 1;
            return;
        }
        self.queue.push_back((due, datagram));
        if let Some(h) = self.held.take() {
            self.queue.push_back((due, h));
        }
    }

    /// The datagrams due at `now`, in order.
    pub fn pop_due(&mut self, now: f64) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        while self.queue.front().is_some_and(|(due, _)| *due <= now) {
            out.push(self.queue.pop_front().expect("front").1);
        }
        out
    }
}

/// A running relay; stops when dropped.
pub struct Relay {
    /// The URL the vehicle's link opens instead of the client's.
    pub vehicle_url: String,
    stop: Arc<AtomicBool>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl Relay {
    /// A relay for the client link `url` (`udpout:` or `udpin:`) with the frame faults of
    /// `schedule` both ways, on the vehicle's clock: `speed` times the wall time since `epoch`.
    pub fn start(
        url: &str,
        schedule: super::link_faults::LinkSchedule,
        seed: u64,
        speed: f64,
        epoch: Instant,
    ) -> anyhow::Result<Relay> {
        let (scheme, rest) = url.split_once(':').ok_or_else(|| anyhow::anyhow!("`{url}`: expected SCHEME:ADDRESS"))?;
        let addr: SocketAddr = rest.to_socket_addrs()?.next().ok_or_else(|| anyhow::anyhow!("`{url}`: no address"))?;
        let (b, mut client) = match scheme {
            "udpout" => (UdpSocket::bind("0.0.0.0:0")?, Some(addr)),
            "udpin" | "udp" => (UdpSocket::bind(addr)?, None),
            _ => anyhow::bail!(
                "frame faults (--fault frame-*, --loss, --latency, --reorder) need a UDP link, not `{url}`"
            ),
        };
        let a = UdpSocket::bind("127.0.0.1:0")?;
        let vehicle_url = format!("udpout:{}", a.local_addr()?);
        for s in [&a, &b] {
            s.set_nonblocking(true)?;
        }
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        std::thread::Builder::new().name("sitl-relay".into()).spawn(move || {
            let none = Faults::default();
            let (mut up, mut down) = (FaultQueue::new(none, seed), FaultQueue::new(none, seed ^ 0x5a5a));
            let mut vehicle: Option<SocketAddr> = None;
            let mut buf = [0u8; 2048];
            while !st.load(Ordering::Relaxed) {
                let now = epoch.elapsed().as_secs_f64() * speed;
                let faults = schedule.at(now);
                up.set_faults(faults);
                down.set_faults(faults);
                while let Ok((n, from)) = a.recv_from(&mut buf) {
                    vehicle = Some(from);
                    down.push(buf[..n].to_vec(), now);
                }
                while let Ok((n, from)) = b.recv_from(&mut buf) {
                    client = Some(from);
                    up.push(buf[..n].to_vec(), now);
                }
                if let Some(c) = client {
                    for d in down.pop_due(now) {
                        let _ = b.send_to(&d, c);
                    }
                }
                if let Some(v) = vehicle {
                    for d in up.pop_due(now) {
                        let _ = a.send_to(&d, v);
                    }
                }
                std::thread::sleep(Duration::from_micros(300));
            }
        })?;
        Ok(Relay { vehicle_url, stop })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_delays_and_reorderings_are_as_configured() {
        let mut q = FaultQueue::new(Faults { loss: 0.25, ..Faults::default() }, 7);
        for k in 0..4000u32 {
            q.push(k.to_le_bytes().to_vec(), 0.0);
        }
        let passed = q.pop_due(0.0).len();
        assert!((passed as f64 / 4000.0 - 0.75).abs() < 0.03, "{passed} of 4000 passed");
        assert_eq!(q.dropped as usize + passed, 4000);

        let mut q = FaultQueue::new(Faults { latency: 0.2, ..Faults::default() }, 7);
        q.push(vec![1], 1.0);
        assert!(q.pop_due(1.19).is_empty());
        assert_eq!(q.pop_due(1.2), vec![vec![1]]);

        let mut q = FaultQueue::new(Faults { reorder: 0.3, ..Faults::default() }, 7);
        for k in 0..1000u16 {
            q.push(k.to_le_bytes().to_vec(), 0.0);
        }
        let out: Vec<u16> = q.pop_due(0.0).iter().map(|d| u16::from_le_bytes([d[0], d[1]])).collect();
        let swaps = out.windows(2).filter(|w| w[1] < w[0]).count();
        assert_eq!(swaps as u64, q.reordered - u64::from(q.held.is_some()));
        assert!((200..=320).contains(&swaps), "{swaps} reorderings in 1000");
        let mut sorted = out.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), out.len(), "nothing duplicated");
    }
}
