//! The link's byte-stream transports: `tcpout:HOST:PORT` (connect to a server, such as
//! mavlink-router or PX4's TCP port), `tcpin:HOST:PORT` (listen: one peer at a time) and
//! `serial:PATH:BAUD` (a telemetry radio or the autopilot's TELEM port).
//!
//! What a flight companion needs from them, and the crate's own connections do not give:
//! - a lost connection is seen and counted, then re-established (`tcpout` reconnects and
//!   `serial` reopens every [`RECONNECT_INTERVAL`]: a USB adapter plugged back shows the same
//!   path; `tcpin` serves the next peer), never a hot loop on a dead descriptor;
//! - reads wait at most [`READ_TIMEOUT`], so the receive thread sees its stop flag, and a
//!   silent peer is not an error; frames that arrive in pieces are reassembled by the crate's
//!   incremental [`MavlinkReader`];
//! - writes wait at most [`WRITE_TIMEOUT`], so a peer that stops reading cannot stall the
//!   control loop (the frame is counted as a send error instead), and TCP sends each frame at
//!   once (no Nagle delay on 30 Hz setpoints);
//! - opening `tcpin` does not block: until a peer connects, sends report no peer, as `udpin`.

use ::mavlink::MavlinkReader;
use ::mavlink::dialects::common::MavMessage;
use ::mavlink::error::MessageReadError;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// The longest a read waits before the receive thread looks at its stop flag again.
pub const READ_TIMEOUT: Duration = Duration::from_millis(100);
/// The longest a send waits for room in the operating system's buffer.
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(5);
/// Between attempts to re-establish a lost connection.
pub const RECONNECT_INTERVAL: Duration = Duration::from_secs(1);

/// Where a stream goes.
pub enum Endpoint {
    /// `tcpout:`: connect to this address (again after a loss).
    TcpOut(SocketAddr),
    /// `tcpin:`: accept one peer at a time on this listener.
    TcpIn(TcpListener),
    /// `serial:`: this device at this baud rate.
    Serial {
        /// The device (`/dev/ttyAMA0`).
        path: String,
        /// Its baud rate.
        baud: u32,
    },
}

/// The reading half of one connection.
pub type Reader = MavlinkReader<Box<dyn Read + Send>>;

/// One stream endpoint: the writing half of the current connection (if any) is shared with
/// senders; the reading half belongs to the receive thread ([`Stream::receive`]).
pub struct Stream {
    endpoint: Endpoint,
    writer: Mutex<Option<Box<dyn Write + Send>>>,
    /// Connections established so far (the first one included).
    pub connections: AtomicU64,
}

/// What one [`Stream::receive`] call produced.
pub enum Received {
    /// A frame, given to the callback.
    Frame,
    /// Nothing within the read timeout, or no connection yet (`tcpin` without a peer).
    Nothing,
    /// The connection failed or could not be made (counted by the caller as an I/O error).
    Lost,
}

impl Stream {
    /// Opens the endpoint: `tcpout` connects and `serial` opens now (an error names the
    /// problem: refused, no such device); `tcpin` is bound by the caller and waits for a peer.
    /// Returns the stream and the reading half of its first connection.
    pub fn open(endpoint: Endpoint) -> io::Result<(Stream, Option<Reader>)> {
        let stream = Stream { endpoint, writer: Mutex::new(None), connections: AtomicU64::new(0) };
        let reader = match &stream.endpoint {
            Endpoint::TcpIn(listener) => {
                listener.set_nonblocking(true)?;
                None
            }
            _ => stream.connect()?,
        };
        Ok((stream, reader))
    }

    /// Establishes a connection: its writer goes to the senders, its reader is returned.
    /// `Ok(None)`: `tcpin` has no peer waiting.
    fn connect(&self) -> io::Result<Option<Reader>> {
        let (read, write): (Box<dyn Read + Send>, Box<dyn Write + Send>) = match &self.endpoint {
            Endpoint::TcpOut(addr) => {
                let s = TcpStream::connect_timeout(addr, RECONNECT_INTERVAL)?;
                tcp_halves(s)?
            }
            Endpoint::TcpIn(listener) => match listener.accept() {
                Ok((s, _)) => {
                    s.set_nonblocking(false)?;
                    tcp_halves(s)?
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) => return Err(e),
            },
            Endpoint::Serial { path, baud } => {
                let read = serialport::new(path, *baud)
                    .timeout(READ_TIMEOUT)
                    .open_native()
                    .map_err(|e| io::Error::other(format!("{path}: {e}")))?;
                let mut write = read.try_clone_native().map_err(io::Error::other)?;
                serialport::SerialPort::set_timeout(&mut write, WRITE_TIMEOUT).map_err(io::Error::other)?;
                (Box::new(read), Box::new(write))
            }
        };
        if let Ok(mut w) = self.writer.lock() {
            *w = Some(write);
        }
        self.connections.fetch_add(1, Ordering::Relaxed);
        Ok(Some(MavlinkReader::new(read)))
    }

    /// Whether a connection is up (senders have somewhere to write).
    pub fn connected(&self) -> bool {
        self.writer.lock().map(|w| w.is_some()).unwrap_or(false)
    }

    /// Writes one whole frame; `Ok(false)`: no connection.
    pub fn send(&self, bytes: &[u8]) -> io::Result<bool> {
        let Ok(mut w) = self.writer.lock() else { return Err(io::Error::other("stream writer poisoned")) };
        match w.as_mut() {
            Some(w) => w.write_all(bytes).map(|_| true),
            None => Ok(false),
        }
    }

    /// The next frame from `reader` (the current connection), or the next connection when
    /// `reader` is `None`: a lost connection is dropped (`reader` becomes `None`) and the next
    /// attempt waits [`RECONNECT_INTERVAL`], checking `stop` meanwhile. A frame goes to
    /// `on_frame`.
    pub fn receive(
        &self,
        reader: &mut Option<Reader>,
        stop: &AtomicBool,
        on_frame: impl FnOnce(&::mavlink::MAVLinkMessageRaw),
    ) -> Received {
        let Some(r) = reader.as_mut() else {
            return match self.connect() {
                Ok(Some(r)) => {
                    *reader = Some(r);
                    Received::Nothing
                }
                Ok(None) => {
                    std::thread::sleep(READ_TIMEOUT);
                    Received::Nothing
                }
                Err(_) => {
                    pause(RECONNECT_INTERVAL, stop);
                    Received::Lost
                }
            };
        };
        match r.read_any_raw_message::<MavMessage>() {
            Ok(raw) => {
                on_frame(&raw);
                Received::Frame
            }
            Err(MessageReadError::Io(e)) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {
                Received::Nothing
            }
            // The raw reader does not decode payloads; anything else is the byte stream failing.
            Err(MessageReadError::Parse(_)) => Received::Nothing,
            Err(MessageReadError::Io(_)) => {
                *reader = None;
                if let Ok(mut w) = self.writer.lock() {
                    *w = None;
                }
                // A serial device that vanished fails at once: wait before reopening it.
                pause(RECONNECT_INTERVAL, stop);
                Received::Lost
            }
        }
    }
}

/// The halves of a TCP connection: reads bounded by [`READ_TIMEOUT`], writes by
/// [`WRITE_TIMEOUT`], each frame sent at once.
fn tcp_halves(s: TcpStream) -> io::Result<(Box<dyn Read + Send>, Box<dyn Write + Send>)> {
    s.set_nodelay(true)?;
    s.set_read_timeout(Some(READ_TIMEOUT))?;
    s.set_write_timeout(Some(WRITE_TIMEOUT))?;
    let w = s.try_clone()?;
    Ok((Box::new(s), Box::new(w)))
}

/// Sleeps `d` in steps of [`READ_TIMEOUT`], returning early once `stop` is set.
fn pause(d: Duration, stop: &AtomicBool) {
    let mut left = d;
    while !left.is_zero() && !stop.load(Ordering::Relaxed) {
        let step = left.min(READ_TIMEOUT);
        std::thread::sleep(step);
        left -= step;
    }
}
