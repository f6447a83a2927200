//! The link: everything between our MAVLink messages and the wire, and nothing about PX4 or the
//! flight.
//!
//! # What this tree owns
//!
//! - this module: the transports (`udpin:`, `udpout:`, `tcpin:`, `tcpout:`, `serial:`, `mem:`),
//!   the receive thread, the admission [`Gate`] (autopilot identity, MAVLink 2 signing),
//!   sending, and the counters of both ([`LinkStats`]);
//! - [`stream`]: the TCP and serial byte streams (timeouts, reconnection after a loss);
//! - [`signing`]: signing key files, the signing timestamp and its file.
//!
//! The MAVLink link: transports, the receive thread, the admission gate, and sending.
//!
//! ```text
//! datagram / stream bytes
//!   -> frame decoder (mavlink crate: STX, length, CRC with CRC_EXTRA; garbage is skipped)
//!   -> Gate: signature (when signing is on: unsigned, MAVLink 1 and wrongly signed dropped)
//!          -> decode (unknown id or bad enum: dropped) -> identity (see Accept)
//!   -> handler(header, message, t_rx)            t_rx: our monotonic receive stamp
//! ```
//!
//! Transports: `udpin:HOST:PORT` (bind, reply to the autopilot's address: the one its first
//! admitted datagram came from; without signing a frame that only claims the autopilot's ids
//! from elsewhere cannot move it while the autopilot keeps sending, see [`PEER_SILENCE`]),
//! `udpout:HOST:PORT` (send to it from an ephemeral port) are this module's own UDP, so
//! that a datagram from a stranger (another port, wrong system id, garbage) can never redirect
//! our replies; `tcpout:HOST:PORT`, `tcpin:HOST:PORT` and `serial:PATH:BAUD` are byte streams
//! with one peer each ([`crate::mavlink::link::stream`]: timeouts, reconnection); `mem:NAME` is an in-memory
//! endpoint for lockstep tests: no socket and no receive thread, what it sends waits in a
//! bounded queue allocated once ([`Link::take_sent`]), and what it receives is handed to it with
//! the caller's receive time ([`Link::receive`]), so a test clocks both sides itself and decides
//! what the wire between them does. Every dropped frame is counted
//! in [`LinkStats`]; nothing in the receive path panics on any input, and the thread lives until
//! the [`Link`] is dropped.

pub mod signing;
pub mod stream;

use ::mavlink::dialects::common::{MavAutopilot, MavMessage};
use ::mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message};
use std::io;
use std::net::{SocketAddr, TcpListener, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::mavlink::link::signing::SigningKey;
use crate::mavlink::link::stream::{Endpoint, Reader, Received, Stream};

/// s: on `udpin` without signing, replies move to another address only after the autopilot's
/// address has sent no admitted datagram for this long (it restarted on a new port); with
/// signing every admitted frame is authenticated, and the address follows the last one.
pub const PEER_SILENCE: f64 = 3.0;

/// Which senders the gate admits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accept {
    /// Lock onto the first autopilot whose HEARTBEAT is heard (`autopilot` field not
    /// `MAV_AUTOPILOT_INVALID`), and admit only its system and component id.
    FirstAutopilot,
    /// Admit only this system id, and this component id if given (else the first component of
    /// that system whose heartbeat is an autopilot's).
    Only {
        /// The system id admitted.
        system: u8,
        /// The component id admitted (`None`: the first autopilot component of that system).
        component: Option<u8>,
    },
    /// Admit every sender (the simulated vehicle's side, like PX4 itself).
    Any,
}

/// How to open a link.
#[derive(Debug, Clone)]
pub struct LinkOptions {
    /// The address (`udpin:HOST:PORT`, `tcpout:`, `tcpin:`, `serial:DEVICE:BAUD`, `mem:`).
    pub url: String,
    /// Our system and component id.
    pub own: (u8, u8),
    /// Whose frames are admitted.
    pub accept: Accept,
    /// MAVLink 2 signing (`None`: off).
    pub signing: Option<SigningKey>,
}

/// Counters of the receive path.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// CRC-valid frames seen.
    pub frames: u64,
    /// Frames admitted to the handler.
    pub accepted: u64,
    /// From another system or component than the autopilot's.
    pub other_system: u64,
    /// Before an autopilot was heard (with `FirstAutopilot`).
    pub before_autopilot: u64,
    /// Signing on: unsigned MAVLink 2 or MAVLink 1 frames.
    pub unsigned: u64,
    /// Signing on: bad signature or replayed timestamp.
    pub bad_signature: u64,
    /// Unknown message id or a field the dialect cannot decode.
    pub unparsable: u64,
    /// Datagrams or reads that failed at the socket, stream connections lost or not made, and
    /// failed sends.
    pub io_errors: u64,
    /// Stream transports: connections established (the first one included).
    pub connections: u64,
    /// Frames sent.
    pub sent: u64,
    /// Signing on: a signature with a link id not in `signing.accept_link_ids`.
    pub other_link_id: u64,
    /// `udpin` without signing: admitted datagrams from another address than the autopilot's
    /// while it kept sending (replies stayed with the autopilot).
    pub peer_moves_refused: u64,
}

/// A link that could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The address is not one of the transports'.
    #[error("--connect `{url}`: {reason}")]
    Url {
        /// The address.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The transport could not be opened.
    #[error("--connect `{url}`: {source}")]
    Io {
        /// The address.
        url: String,
        /// Why.
        source: io::Error,
    },
}

/// The admission rules and their counters (no I/O: tested on bytes).
pub struct Gate {
    accept: Accept,
    locked: Option<(u8, u8)>,
    signing: Option<::mavlink::SigningData>,
    /// The accepted incoming link ids (a 256-bit set).
    link_ids: [u64; 4],
    /// What the gate admitted and dropped.
    pub stats: LinkStats,
}

impl Gate {
    /// A gate admitting by `accept`, and with `signing` only validly signed MAVLink 2 frames.
    pub fn new(accept: Accept, signing: Option<&SigningKey>) -> Gate {
        let locked = match accept {
            Accept::Only { system, component: Some(c) } => Some((system, c)),
            _ => None,
        };
        Gate {
            accept,
            locked,
            signing: signing.map(SigningKey::signing_data),
            link_ids: signing.map_or(crate::mavlink::link::signing::ANY_LINK_ID, |k| k.accepted_link_ids),
            stats: LinkStats::default(),
        }
    }

    /// The autopilot's `(system, component)` once known.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.locked
    }

    /// Frames must be signed.
    pub fn signing_on(&self) -> bool {
        self.signing.is_some()
    }

    /// Decides on one CRC-valid frame.
    pub fn admit(&mut self, raw: &MAVLinkMessageRaw) -> Option<(MavHeader, MavMessage)> {
        self.stats.frames += 1;
        if let Some(signing) = &self.signing {
            match raw {
                MAVLinkMessageRaw::V1(_) => {
                    self.stats.unsigned += 1;
                    return None;
                }
                MAVLinkMessageRaw::V2(m) => {
                    if m.incompatibility_flags() & ::mavlink::consts::v2::IFLAG_SIGNED == 0 {
                        self.stats.unsigned += 1;
                        return None;
                    }
                    let id = m.signature_link_id();
                    if self.link_ids[usize::from(id / 64)] & (1 << (id % 64)) == 0 {
                        self.stats.other_link_id += 1;
                        return None;
                    }
                    if !signing.verify_signature(m) {
                        self.stats.bad_signature += 1;
                        return None;
                    }
                }
            }
        }
        let Ok(msg) = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) else {
            self.stats.unparsable += 1;
            return None;
        };
        let Ok(sys) = u8::try_from(raw.system_id()) else {
            self.stats.other_system += 1;
            return None;
        };
        let comp = raw.component_id();
        let header = MavHeader { system_id: u32::from(sys), component_id: comp, sequence: raw.sequence() };
        let is_autopilot_heartbeat =
            matches!(&msg, MavMessage::HEARTBEAT(h) if h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID);
        match (self.accept, self.locked) {
            (Accept::Any, _) => {}
            (_, Some(id)) if id == (sys, comp) => {}
            (_, Some(_)) => {
                self.stats.other_system += 1;
                return None;
            }
            (Accept::Only { system, .. }, None) if system != sys => {
                self.stats.other_system += 1;
                return None;
            }
            (_, None) if is_autopilot_heartbeat => self.locked = Some((sys, comp)),
            (_, None) => {
                self.stats.before_autopilot += 1;
                return None;
            }
        }
        self.stats.accepted += 1;
        Some((header, msg))
    }

    /// Decodes every frame in `bytes` (one datagram) and admits them, in order.
    pub fn admit_datagram(&mut self, bytes: &[u8], mut f: impl FnMut(&mut Gate, MavHeader, MavMessage)) -> usize {
        let mut reader = ::mavlink::MavlinkReader::new(bytes);
        let mut n = 0;
        while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
            if let Some((h, m)) = self.admit(&raw) {
                n += 1;
                f(self, h, m);
            }
        }
        n
    }
}

enum Transport {
    /// `peer_seen`: when the peer last sent an admitted datagram (s since the epoch).
    Udp {
        socket: UdpSocket,
        peer: Mutex<Option<SocketAddr>>,
        learn_peer: bool,
        peer_seen: Mutex<f64>,
    },
    Stream(Stream),
    /// `mem:NAME`: frames sent wait here (each as a 2-byte length and its bytes) until the
    /// caller takes them; the handler runs on the caller's thread in [`Link::receive`].
    Memory {
        outbox: Mutex<std::collections::VecDeque<u8>>,
        handler: Mutex<Box<MemoryHandler>>,
    },
}

type MemoryHandler = dyn FnMut(MavHeader, MavMessage, f64) + Send;

/// Bytes of frames an in-memory link holds before it drops what it sends (a socket's buffer).
pub const MEMORY_OUTBOX: usize = 1 << 16;

/// An open link: send from any thread; received messages go to the handler on the link's
/// receive thread.
pub struct Link {
    transport: Arc<Transport>,
    gate: Arc<Mutex<Gate>>,
    signing: Option<Arc<::mavlink::SigningData>>,
    own: (u8, u8),
    sequence: AtomicU8,
    stop: Arc<AtomicBool>,
    sent: std::sync::atomic::AtomicU64,
    send_errors: std::sync::atomic::AtomicU64,
    signing_key: Option<SigningKey>,
    /// The largest signing timestamp sent (or seeded); 0 without signing.
    signed_timestamp: std::sync::atomic::AtomicU64,
}

fn resolve(url: &str, rest: &str) -> Result<SocketAddr, LinkError> {
    rest.to_socket_addrs()
        .map_err(|e| LinkError::Url { url: url.to_string(), reason: format!("address `{rest}`: {e}") })?
        .next()
        .ok_or_else(|| LinkError::Url { url: url.to_string(), reason: format!("address `{rest}` resolves to nothing") })
}

impl Link {
    /// Opens the link and starts its receive thread; `handler` gets every admitted message with
    /// its receive time (s since `epoch`).
    pub fn open(
        opts: &LinkOptions,
        epoch: Instant,
        mut handler: impl FnMut(MavHeader, MavMessage, f64) + Send + 'static,
    ) -> Result<Link, LinkError> {
        let url = opts.url.as_str();
        let (scheme, rest) = url.split_once(':').ok_or_else(|| LinkError::Url {
            url: url.to_string(),
            reason: "expected SCHEME:ADDRESS (udpin:, udpout:, tcpin:, tcpout:, serial:, mem:)".into(),
        })?;
        let io_err = |source| LinkError::Io { url: url.to_string(), source };
        let mut first_reader = None;
        if scheme == "mem" {
            let transport = Transport::Memory {
                outbox: Mutex::new(std::collections::VecDeque::with_capacity(MEMORY_OUTBOX)),
                handler: Mutex::new(Box::new(handler)),
            };
            return Ok(Link::with_transport(opts, Arc::new(transport), Arc::new(AtomicBool::new(false))));
        }
        let transport = match scheme {
            "udpin" | "udp" => {
                let addr = resolve(url, rest)?;
                let socket = UdpSocket::bind(addr).map_err(io_err)?;
                Transport::Udp { socket, peer: Mutex::new(None), learn_peer: true, peer_seen: Mutex::new(0.0) }
            }
            "udpout" => {
                let addr = resolve(url, rest)?;
                let bind: SocketAddr = if addr.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse().expect("literal");
                let socket = UdpSocket::bind(bind).map_err(io_err)?;
                Transport::Udp { socket, peer: Mutex::new(Some(addr)), learn_peer: false, peer_seen: Mutex::new(0.0) }
            }
            "tcpin" | "tcpout" | "serial" => {
                let endpoint = match scheme {
                    "tcpout" => Endpoint::TcpOut(resolve(url, rest)?),
                    "tcpin" => Endpoint::TcpIn(TcpListener::bind(resolve(url, rest)?).map_err(io_err)?),
                    _ => {
                        let bad = |reason: String| LinkError::Url { url: url.to_string(), reason };
                        let (path, baud) =
                            rest.rsplit_once(':').ok_or_else(|| bad("expected serial:PATH:BAUD".into()))?;
                        let baud = baud
                            .parse::<u32>()
                            .ok()
                            .filter(|b| *b > 0)
                            .ok_or_else(|| bad(format!("baud rate `{baud}` is not a positive integer")))?;
                        if path.is_empty() {
                            return Err(bad("empty device path".into()));
                        }
                        Endpoint::Serial { path: path.to_string(), baud }
                    }
                };
                let (stream, reader) = Stream::open(endpoint).map_err(io_err)?;
                first_reader = reader;
                Transport::Stream(stream)
            }
            other => {
                return Err(LinkError::Url {
                    url: url.to_string(),
                    reason: format!("unknown scheme `{other}` (udpin, udpout, tcpin, tcpout, serial, mem)"),
                });
            }
        };
        if let Transport::Udp { socket, .. } = &transport {
            socket.set_read_timeout(Some(Duration::from_millis(100))).map_err(io_err)?;
        }
        let transport = Arc::new(transport);
        let gate = Arc::new(Mutex::new(Gate::new(opts.accept, opts.signing.as_ref())));
        let stop = Arc::new(AtomicBool::new(false));
        {
            let (transport, gate, stop) = (transport.clone(), gate.clone(), stop.clone());
            std::thread::Builder::new()
                .name("mavlink-rx".into())
                .spawn(move || receive_loop(&transport, first_reader, &gate, &stop, epoch, &mut handler))
                .map_err(io_err)?;
        }
        let mut link = Link::with_transport(opts, transport, stop);
        link.gate = gate;
        Ok(link)
    }

    fn with_transport(opts: &LinkOptions, transport: Arc<Transport>, stop: Arc<AtomicBool>) -> Link {
        Link {
            transport,
            gate: Arc::new(Mutex::new(Gate::new(opts.accept, opts.signing.as_ref()))),
            signing: opts.signing.as_ref().map(|k| Arc::new(k.signing_data())),
            own: opts.own,
            sequence: AtomicU8::new(0),
            stop,
            sent: 0.into(),
            send_errors: 0.into(),
            signing_key: opts.signing.clone(),
            signed_timestamp: 0.into(),
        }
    }

    /// An in-memory link (`mem:`): the frames sent since the last call, oldest first, each one
    /// datagram (appended to `out`); nothing for other transports.
    pub fn take_sent(&self, out: &mut Vec<Vec<u8>>) {
        let Transport::Memory { outbox, .. } = &*self.transport else { return };
        let Ok(mut q) = outbox.lock() else { return };
        while q.len() >= 2 {
            let n = usize::from(u16::from_le_bytes([q[0], q[1]]));
            q.drain(..2);
            let n = n.min(q.len());
            out.push(q.drain(..n).collect());
        }
    }

    /// An in-memory link (`mem:`): one datagram arrives at `t_rx` (s, the caller's clock); its
    /// frames go through the gate to the handler, on this thread. The number admitted (0 for
    /// other transports, whose receive thread does this).
    pub fn receive(&self, datagram: &[u8], t_rx: f64) -> usize {
        let Transport::Memory { handler, .. } = &*self.transport else { return 0 };
        let (Ok(mut g), Ok(mut h)) = (self.gate.lock(), handler.lock()) else { return 0 };
        g.admit_datagram(datagram, |_, hd, m| h(hd, m, t_rx))
    }

    /// The receive counters (and frames sent).
    pub fn stats(&self) -> LinkStats {
        let mut s = self.gate.lock().map(|g| g.stats).unwrap_or_default();
        s.sent = self.sent.load(Ordering::Relaxed);
        s.io_errors += self.send_errors.load(Ordering::Relaxed);
        if let Transport::Stream(st) = &*self.transport {
            s.connections = st.connections.load(Ordering::Relaxed);
        }
        s
    }

    /// The autopilot's ids once the gate has locked onto it.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.gate.lock().ok().and_then(|g| g.autopilot())
    }

    /// Whether the link knows where to send: a `udpin` link once a peer was heard, a stream
    /// while it is connected; `udpout` always.
    pub fn has_peer(&self) -> bool {
        match &*self.transport {
            Transport::Udp { peer, .. } => peer.lock().map(|p| p.is_some()).unwrap_or(false),
            Transport::Stream(s) => s.connected(),
            Transport::Memory { .. } => true,
        }
    }

    /// Signing on: our signatures' timestamps start above `persisted` (the last one used by a
    /// previous run, [`crate::mavlink::link::signing::TimestampFile`]) even when the system clock is behind it.
    /// Call before the first send. `false` without signing.
    pub fn resume_signing_after(&self, persisted: u64) -> bool {
        let (Some(data), Some(key)) = (&self.signing, &self.signing_key) else {
            return false;
        };
        let start = persisted.saturating_add(1).max(crate::mavlink::link::signing::now_timestamp());
        let ok = crate::mavlink::link::signing::seed_timestamp(data, key, self.own, start);
        if ok {
            self.signed_timestamp.fetch_max(start, Ordering::Relaxed);
        }
        ok
    }

    /// The largest signing timestamp used so far (or resumed from); `None` without signing.
    pub fn signing_timestamp(&self) -> Option<u64> {
        self.signing.as_ref().map(|_| self.signed_timestamp.load(Ordering::Relaxed))
    }

    /// Sends one message as MAVLink 2 (signed when signing is on). A link with no peer yet
    /// drops it and returns `Ok(false)`.
    pub fn send(&self, msg: &MavMessage) -> io::Result<bool> {
        let header = MavHeader {
            system_id: u32::from(self.own.0),
            component_id: self.own.1,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign_message(&mut raw);
                self.signed_timestamp.fetch_max(raw.signature_timestamp(), Ordering::Relaxed);
            }
            None => raw.serialize_message(header, msg),
        }
        let result = match &*self.transport {
            Transport::Udp { socket, peer, .. } => {
                let dest = peer.lock().ok().and_then(|p| *p);
                match dest {
                    Some(d) => socket.send_to(raw.raw_bytes(), d).map(|_| true),
                    None => Ok(false),
                }
            }
            Transport::Stream(s) => s.send(raw.raw_bytes()),
            Transport::Memory { outbox, .. } => {
                let bytes = raw.raw_bytes();
                match outbox.lock() {
                    Ok(mut q) if q.len() + 2 + bytes.len() <= MEMORY_OUTBOX => {
                        q.extend((bytes.len() as u16).to_le_bytes());
                        q.extend(bytes.iter().copied());
                        Ok(true)
                    }
                    _ => Err(io::Error::new(io::ErrorKind::WouldBlock, "in-memory link: outbox full")),
                }
            }
        };
        match &result {
            Ok(true) => {
                self.sent.fetch_add(1, Ordering::Relaxed);
            }
            Ok(false) => {}
            Err(_) => {
                self.send_errors.fetch_add(1, Ordering::Relaxed);
            }
        }
        result
    }

    /// The local address of a UDP link (for tests and logs).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &*self.transport {
            Transport::Udp { socket, .. } => socket.local_addr().ok(),
            Transport::Stream(_) | Transport::Memory { .. } => None,
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn receive_loop(
    transport: &Transport,
    mut reader: Option<Reader>,
    gate: &Mutex<Gate>,
    stop: &AtomicBool,
    epoch: Instant,
    handler: &mut dyn FnMut(MavHeader, MavMessage, f64),
) {
    let mut buf = vec![0u8; 65536];
    while !stop.load(Ordering::Relaxed) {
        match transport {
            Transport::Udp { socket, peer, learn_peer, peer_seen } => {
                let (n, from) = match socket.recv_from(&mut buf) {
                    Ok(r) => r,
                    Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => continue,
                    Err(_) => {
                        if let Ok(mut g) = gate.lock() {
                            g.stats.io_errors += 1;
                        }
                        std::thread::sleep(Duration::from_millis(10));
                        continue;
                    }
                };
                let t_rx = epoch.elapsed().as_secs_f64();
                let Ok(mut g) = gate.lock() else { return };
                let admitted = g.admit_datagram(&buf[..n], |_, h, m| handler(h, m, t_rx));
                // Replies go to the autopilot's address: the first admitted datagram's; another
                // address takes over only when signed (authenticated) or after the first one fell
                // silent for PEER_SILENCE.
                let signed = g.signing_on();
                drop(g);
                if *learn_peer
                    && admitted > 0
                    && let (Ok(mut p), Ok(mut seen)) = (peer.lock(), peer_seen.lock())
                {
                    match *p {
                        Some(a) if a == from => *seen = t_rx,
                        Some(_) if !signed && t_rx - *seen < PEER_SILENCE => {
                            if let Ok(mut g) = gate.lock() {
                                g.stats.peer_moves_refused += 1;
                            }
                        }
                        _ => {
                            *p = Some(from);
                            *seen = t_rx;
                        }
                    }
                }
            }
            // No receive thread: the caller hands datagrams over (`Link::receive`).
            Transport::Memory { .. } => return,
            Transport::Stream(s) => {
                let received = s.receive(&mut reader, stop, |raw| {
                    let t_rx = epoch.elapsed().as_secs_f64();
                    if let Ok(mut g) = gate.lock()
                        && let Some((h, m)) = g.admit(raw)
                    {
                        handler(h, m, t_rx);
                    }
                });
                if let Received::Lost = received
                    && let Ok(mut g) = gate.lock()
                {
                    g.stats.io_errors += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ::mavlink::dialects::common::{HEARTBEAT_DATA, MavModeFlag, MavState, MavType, SCALED_PRESSURE_DATA};

    fn frame(sys: u8, comp: u8, msg: &MavMessage, signer: Option<&::mavlink::SigningData>) -> Vec<u8> {
        let header = MavHeader { system_id: u32::from(sys), component_id: comp, sequence: 0 };
        let mut raw = MAVLinkV2MessageRaw::new();
        match signer {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        raw.raw_bytes().to_vec()
    }

    fn heartbeat(autopilot: MavAutopilot) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn pressure() -> MavMessage {
        MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA { time_boot_ms: 1, ..Default::default() })
    }

    fn count(g: &mut Gate, bytes: &[u8]) -> usize {
        g.admit_datagram(bytes, |_, _, _| {})
    }

    #[test]
    fn an_in_memory_link_queues_what_it_sends_and_hands_what_it_receives_to_its_handler() {
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        let opts = |own| LinkOptions { url: "mem:test".into(), own, accept: Accept::FirstAutopilot, signing: None };
        let fly =
            Link::open(&opts((1, 191)), Instant::now(), move |h, m, t| g.lock().unwrap().push((h, m, t))).unwrap();
        let px4 = Link::open(&opts((1, 1)), Instant::now(), |_, _, _| {}).unwrap();
        assert!(fly.has_peer() && fly.local_addr().is_none());
        px4.send(&heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4)).unwrap();
        px4.send(&pressure()).unwrap();
        let mut frames = Vec::new();
        px4.take_sent(&mut frames);
        assert_eq!(frames.len(), 2, "one datagram per frame, in order");
        px4.take_sent(&mut frames);
        assert_eq!(frames.len(), 2, "taken once");
        assert_eq!(fly.receive(&frames[1], 0.5), 0, "before the autopilot's heartbeat");
        assert_eq!(fly.receive(&frames[0], 1.0) + fly.receive(&frames[1], 1.5), 2);
        let got = got.lock().unwrap();
        assert_eq!(got.iter().map(|(h, _, t)| (h.sequence, *t)).collect::<Vec<_>>(), [(0, 1.0), (1, 1.5)]);
        assert!(matches!(got[1].1, MavMessage::SCALED_PRESSURE(_)));
        assert_eq!(fly.autopilot(), Some((1, 1)));
        assert_eq!((px4.stats().sent, fly.stats().accepted, fly.stats().before_autopilot), (2, 2, 1));
        // A full outbox drops what is sent and counts it, as a socket's full buffer does.
        let n = (0..MEMORY_OUTBOX).take_while(|_| px4.send(&pressure()).is_ok()).count();
        assert!(n > 100 && px4.stats().io_errors == 1, "{n} frames queued, {:?}", px4.stats());
    }

    #[test]
    fn locks_onto_the_first_autopilot_and_ignores_other_systems() {
        let mut g = Gate::new(Accept::FirstAutopilot, None);
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        assert_eq!(count(&mut g, &frame(1, 1, &pressure(), None)), 0);
        assert_eq!(g.stats.before_autopilot, 1);
        // A GCS-like heartbeat (autopilot INVALID) does not lock.
        assert_eq!(count(&mut g, &frame(255, 190, &heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID), None)), 0);
        assert_eq!(count(&mut g, &frame(1, 1, &heartbeat(px4), None)), 1);
        assert_eq!(g.autopilot(), Some((1, 1)));
        assert_eq!(count(&mut g, &frame(1, 1, &pressure(), None)), 1);
        assert_eq!(count(&mut g, &frame(42, 1, &heartbeat(px4), None)), 0);
        assert_eq!(count(&mut g, &frame(1, 2, &pressure(), None)), 0);
        assert_eq!(g.stats.other_system, 2);

        let mut only = Gate::new(Accept::Only { system: 7, component: None }, None);
        assert_eq!(count(&mut only, &frame(1, 1, &heartbeat(px4), None)), 0);
        assert_eq!(count(&mut only, &frame(7, 1, &heartbeat(px4), None)), 1);
        assert_eq!(only.autopilot(), Some((7, 1)));
    }

    #[test]
    fn with_signing_unsigned_and_wrongly_signed_frames_are_dropped_and_counted() {
        let any = crate::mavlink::link::signing::ANY_LINK_ID;
        let key = SigningKey { secret: [9; 32], link_id: 0, accepted_link_ids: any };
        let signer = key.signing_data();
        let wrong = SigningKey { secret: [8; 32], link_id: 0, accepted_link_ids: any }.signing_data();
        let mut g = Gate::new(Accept::FirstAutopilot, Some(&key));
        let hb = heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4);
        assert_eq!(count(&mut g, &frame(1, 1, &hb, None)), 0);
        assert_eq!(count(&mut g, &frame(1, 1, &hb, Some(&wrong))), 0);
        assert_eq!((g.stats.unsigned, g.stats.bad_signature), (1, 1));
        assert_eq!(count(&mut g, &frame(1, 1, &hb, Some(&signer))), 1);
        // A replay of a signed frame (same timestamp) is refused.
        let signed = frame(1, 1, &pressure(), Some(&signer));
        assert_eq!(count(&mut g, &signed), 1);
        assert_eq!(count(&mut g, &signed), 0);
        assert_eq!(g.stats.bad_signature, 2);
        // Restricted to link ids 0 and 200: a valid signature on link 7 is a stranger's stream.
        let key = key.accepting_link_ids(&[0, 200]);
        let mut g = Gate::new(Accept::FirstAutopilot, Some(&key));
        let on7 = SigningKey { link_id: 7, ..key.clone() }.signing_data();
        let on200 = SigningKey { link_id: 200, ..key.clone() }.signing_data();
        assert_eq!(count(&mut g, &frame(1, 1, &hb, Some(&on7))), 0);
        assert_eq!(g.stats.other_link_id, 1);
        assert_eq!(count(&mut g, &frame(1, 1, &hb, Some(&on200))), 1);
        assert!(key.accepts_link_id(0) && !key.accepts_link_id(1));
    }

    #[test]
    fn garbage_truncated_and_corrupted_frames_never_reach_the_handler() {
        let mut g = Gate::new(Accept::Any, None);
        let good = frame(1, 1, &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4), None);
        assert_eq!(count(&mut g, &good[..good.len() - 3]), 0);
        let mut bad_crc = good.clone();
        let last = bad_crc.len() - 1;
        bad_crc[last] ^= 0xff;
        assert_eq!(count(&mut g, &bad_crc), 0);
        // 2000 datagrams of noise, one byte in five a MAVLink 2 start byte (so the decoder tries
        // a frame there): none reaches the handler. (A random frame passes the CRC and a known
        // message id with odds of about 1 in 3e9; the sequence is fixed, so this is not luck
        // that can change.)
        let mut x: u64 = 0x9e3779b97f4a7c15;
        let mut starts = 0usize;
        for len in 0..2000 {
            let bytes: Vec<u8> = (0..len % 300)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    if x.is_multiple_of(5) { 0xfd } else { x as u8 }
                })
                .collect();
            starts += bytes.iter().filter(|b| **b == 0xfd).count();
            assert_eq!(count(&mut g, &bytes), 0, "noise datagram {len} reached the handler: {bytes:02x?}");
        }
        assert!(starts > 50_000, "the noise holds {starts} start bytes");
        // Two good frames back to back in one datagram, after garbage, are both found.
        let mut two = vec![0xfd, 0x09, 0x00];
        two.extend_from_slice(&good);
        two.extend_from_slice(&good);
        assert_eq!(count(&mut g, &two), 2);
    }
}
