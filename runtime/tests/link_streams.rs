//! The link's byte-stream transports against real peers on this machine: a TCP server and
//! client played by the test, and a serial line played by a pseudo-terminal. Frames that arrive
//! in pieces, silences longer than the read timeout, a lost connection (seen, counted, then
//! re-established) and what the link sends.

use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, SCALED_PRESSURE_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkReader, Message};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};

type Seen = Arc<Mutex<Vec<(u8, u32)>>>;

/// A link on `url` whose handler records (system id, message id) of every admitted frame.
fn open(url: &str) -> (Link, Seen) {
    let seen: Seen = Arc::default();
    let s = seen.clone();
    let opts = LinkOptions { url: url.into(), own: (1, 191), accept: Accept::FirstAutopilot, signing: None };
    let link = Link::open(&opts, Instant::now(), move |h, m, _| {
        s.lock().unwrap().push((h.system_id as u8, m.message_id()));
    })
    .unwrap_or_else(|e| panic!("{e}"));
    (link, seen)
}

fn frame(sys: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader { system_id: u32::from(sys), component_id: 1, sequence: 0 }, msg);
    raw.raw_bytes().to_vec()
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn pressure() -> MavMessage {
    MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA { time_boot_ms: 7, ..Default::default() })
}

/// Waits up to 5 s for `cond` (the receive thread runs on its own).
fn eventually(what: &str, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < Duration::from_secs(3), "timed out waiting for: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Writes garbage (with a false start: a MAVLink 2 marker and a length that reaches into the
/// real frame), then a heartbeat one byte at a time over longer than the link's read timeout,
/// then a pressure frame whole.
fn send_in_pieces(w: &mut impl Write) {
    w.write_all(&[0x00, 0x55, 0xfd, 0x05, 0x00]).unwrap();
    let hb = frame(1, &heartbeat());
    let gap = windmpc_runtime::mavlink::link::stream::READ_TIMEOUT.mul_f64(1.5) / hb.len() as u32;
    for b in &hb {
        w.write_all(&[*b]).unwrap();
        w.flush().unwrap();
        std::thread::sleep(gap);
    }
    w.write_all(&frame(1, &pressure())).unwrap();
    w.flush().unwrap();
}

/// Reads frames from `r` until one decodes; its message.
fn next_message(r: &mut MavlinkReader<impl Read>) -> MavMessage {
    r.read_any_message::<MavMessage>().map(|(_, m)| m).expect("a frame from the link")
}

#[test]
fn tcpout_reassembles_frames_sent_in_pieces_and_reconnects_after_the_peer_closes() {
    let server = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("tcpout:{}", server.local_addr().unwrap());
    let (link, seen) = open(&url);
    let (mut peer, _) = server.accept().unwrap();
    send_in_pieces(&mut peer);
    eventually("both frames", || seen.lock().unwrap().len() == 2);
    assert_eq!(*seen.lock().unwrap(), vec![(1, 0), (1, 29)]);
    // Silence longer than the read timeout is not an error.
    std::thread::sleep(Duration::from_millis(350));
    assert_eq!((link.stats().io_errors, link.stats().connections), (0, 1));
    // What the link sends arrives whole.
    assert!(link.send(&heartbeat()).unwrap());
    peer.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut from_link = MavlinkReader::new(peer.try_clone().unwrap());
    assert_eq!(next_message(&mut from_link).message_id(), 0);

    // The peer goes away: the loss is counted, then the link connects again.
    drop((peer, from_link));
    eventually("the loss seen", || link.stats().io_errors >= 1);
    let (mut peer, _) = server.accept().unwrap();
    eventually("connected again", || link.has_peer() && link.stats().connections == 2);
    peer.write_all(&frame(1, &pressure())).unwrap();
    eventually("a frame after reconnecting", || seen.lock().unwrap().len() == 3);
    assert!(link.send(&pressure()).unwrap());
    peer.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    assert_eq!(next_message(&mut MavlinkReader::new(peer)).message_id(), 29);
}

#[test]
fn tcpout_to_a_closed_port_fails_at_open_naming_the_address() {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let opts =
        LinkOptions { url: format!("tcpout:127.0.0.1:{port}"), own: (1, 191), accept: Accept::Any, signing: None };
    let err = Link::open(&opts, Instant::now(), |_, _, _| {}).err().expect("nothing listens there");
    assert!(err.to_string().contains(&format!("tcpout:127.0.0.1:{port}")), "{err}");
}

#[test]
fn tcpin_opens_at_once_and_serves_one_peer_then_the_next() {
    // A free port (bound and released: nothing else on this machine binds it in between).
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (link, seen) = open(&format!("tcpin:127.0.0.1:{port}"));
    // No peer yet: sends go nowhere, and say so.
    assert!(!link.has_peer());
    assert!(!link.send(&heartbeat()).unwrap());
    for round in 1..=2u64 {
        let mut peer = TcpStream::connect(("127.0.0.1", port)).unwrap();
        send_in_pieces(&mut peer);
        eventually("both frames", || seen.lock().unwrap().len() == 2 * round as usize);
        eventually("the peer known", || link.has_peer());
        assert_eq!(link.stats().connections, round);
        assert!(link.send(&pressure()).unwrap());
        peer.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        assert_eq!(next_message(&mut MavlinkReader::new(peer)).message_id(), 29);
        // The peer leaves; the next round is a new one.
        eventually("the loss seen", || !link.has_peer() && link.stats().io_errors == round);
    }
}

/// A pseudo-terminal pair: the master end (the test plays the autopilot on it) and the slave's
/// path (the link opens it as its serial port).
fn pty() -> (std::fs::File, String) {
    use std::os::fd::FromRawFd;
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two descriptors; the name, termios and winsize are not requested.
    let rc =
        unsafe { libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    let path = std::fs::read_link(format!("/proc/self/fd/{slave}")).unwrap().to_string_lossy().into_owned();
    // SAFETY: both descriptors were just opened by openpty and are owned here alone.
    let (master, slave) = unsafe { (std::fs::File::from_raw_fd(master), std::fs::File::from_raw_fd(slave)) };
    drop(slave);
    (master, path)
}

#[test]
fn serial_reassembles_frames_sends_whole_ones_and_survives_the_device_vanishing() {
    let (mut master, path) = pty();
    let (link, seen) = open(&format!("serial:{path}:921600"));
    assert_eq!(link.stats().connections, 1);
    send_in_pieces(&mut master);
    eventually("both frames", || seen.lock().unwrap().len() == 2);
    assert_eq!(*seen.lock().unwrap(), vec![(1, 0), (1, 29)]);
    assert!(link.send(&heartbeat()).unwrap());
    assert_eq!(next_message(&mut MavlinkReader::new(master.try_clone().unwrap())).message_id(), 0);
    std::thread::sleep(Duration::from_millis(350));
    assert_eq!(link.stats().io_errors, 0, "silence is not an error");

    // The device goes away (the master end closes: the adapter was unplugged). The loss is
    // seen, and the link retries about once per reconnect interval instead of spinning.
    drop(master);
    eventually("the loss seen", || link.stats().io_errors >= 1);
    assert!(!link.has_peer());
    let first = link.stats().io_errors;
    let wait = windmpc_runtime::mavlink::link::stream::RECONNECT_INTERVAL * 3;
    std::thread::sleep(wait);
    let retries = link.stats().io_errors - first;
    assert!((1..=4).contains(&retries), "{retries} failed reopenings in {wait:?}");
    assert!(!link.send(&heartbeat()).unwrap(), "no device: nothing sent");
}

#[test]
fn serial_urls_are_checked_before_anything_opens() {
    for (url, says) in [
        ("serial:/dev/ttyUSB0", "expected serial:PATH:BAUD"),
        ("serial:/dev/ttyUSB0:fast", "baud rate `fast`"),
        ("serial:/dev/ttyUSB0:0", "baud rate `0`"),
        ("serial::57600", "empty device path"),
        ("serial:/dev/windmpc-no-such-port:57600", "windmpc-no-such-port"),
    ] {
        let opts = LinkOptions { url: url.into(), own: (1, 191), accept: Accept::Any, signing: None };
        let err = Link::open(&opts, Instant::now(), |_, _, _| {}).err().unwrap_or_else(|| panic!("{url} opened"));
        assert!(err.to_string().contains(says), "{url}: {err}");
        assert!(err.to_string().contains(url), "{url}: {err}");
    }
}
