//! The MAVLink signing timestamp never goes backwards across restarts (the signing spec: store
//! it, restore it on start): a run signs from `max(persisted + 1, now)`, even with the system
//! clock an hour behind the last run's timestamps, and what it used is what the next run
//! resumes above. Real UDP links to a socket of this test; the signatures' timestamps read
//! back from the datagrams.

use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};
use std::net::UdpSocket;
use std::time::{Duration, Instant};
use windmpc_runtime::mavlink::link::signing::{SigningKey, TimestampFile, now_timestamp};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};

/// An hour in the spec's 10 us units.
const HOUR: u64 = 3600 * 100_000;

fn key() -> SigningKey {
    SigningKey::parse("5a".repeat(32).as_bytes(), 2).unwrap()
}

fn open(socket: &UdpSocket) -> Link {
    let url = format!("udpout:{}", socket.local_addr().unwrap());
    let opts = LinkOptions { url, own: (1, 191), accept: Accept::FirstAutopilot, signing: Some(key()) };
    Link::open(&opts, Instant::now(), |_, _, _| {}).unwrap()
}

/// Sends `n` heartbeats and returns their signature timestamps (a signed MAVLink 2 frame ends
/// in link id (1 byte), timestamp (6, little-endian) and signature (6)).
fn send_and_read(link: &Link, socket: &UdpSocket, n: usize) -> Vec<u64> {
    let mut out = Vec::new();
    for _ in 0..n {
        assert!(link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())).unwrap());
        let mut buf = [0u8; 300];
        let len = socket.recv(&mut buf).unwrap();
        assert_eq!(buf[0], 0xFD, "MAVLink 2");
        assert_eq!(buf[2] & 1, 1, "signed");
        assert_eq!(buf[len - 13], 2, "our link id");
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&buf[len - 12..len - 6]);
        out.push(u64::from_le_bytes(ts));
    }
    out
}

fn socket() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    s
}

#[test]
fn the_signing_timestamp_resumes_above_the_persisted_one_with_the_clock_an_hour_behind() {
    let dir = std::env::temp_dir().join(format!("windmpc-signing-ts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = TimestampFile::beside(&dir.join("mavlink.key"));
    assert!(file.path.ends_with("mavlink.key.timestamp"));
    let _ = std::fs::remove_file(&file.path);
    assert_eq!(file.load().unwrap(), 0, "no file yet: from the clock");

    // A previous run's timestamps are an hour ahead of this clock (the clock was set back).
    let ahead = now_timestamp() + HOUR;
    file.store(ahead).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(std::fs::metadata(&file.path).unwrap().permissions().mode() & 0o777, 0o600);
    }
    let s1 = socket();
    let run1 = open(&s1);
    assert!(run1.resume_signing_after(file.load().unwrap()));
    let t1 = send_and_read(&run1, &s1, 5);
    eprintln!("run 1: persisted {ahead}, clock {}, first signed {}", now_timestamp(), t1[0]);
    assert!(t1[0] > ahead, "signed at {} after {ahead} was persisted", t1[0]);
    assert!(t1.windows(2).all(|w| w[1] > w[0]), "increasing: {t1:?}");
    assert_eq!(run1.signing_timestamp(), Some(*t1.last().unwrap()));
    // Written back at exit: the next run starts above all of these.
    file.store(run1.signing_timestamp().unwrap()).unwrap();
    drop(run1);

    let s2 = socket();
    let run2 = open(&s2);
    assert!(run2.resume_signing_after(file.load().unwrap()));
    let t2 = send_and_read(&run2, &s2, 3);
    assert!(t2[0] > *t1.last().unwrap(), "run 2 signed {} after run 1's {}", t2[0], t1.last().unwrap());

    // A persisted timestamp behind the clock: the clock wins.
    let s3 = socket();
    let run3 = open(&s3);
    let before = now_timestamp();
    assert!(run3.resume_signing_after(1000));
    assert!(send_and_read(&run3, &s3, 1)[0] >= before);

    std::fs::write(&file.path, "not a number").unwrap();
    assert!(file.load().unwrap_err().to_string().contains("decimal"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_signing_there_is_no_timestamp_to_resume() {
    let s = socket();
    let url = format!("udpout:{}", s.local_addr().unwrap());
    let opts = LinkOptions { url, own: (1, 191), accept: Accept::FirstAutopilot, signing: None };
    let link = Link::open(&opts, Instant::now(), |_, _, _| {}).unwrap();
    assert!(!link.resume_signing_after(now_timestamp() + HOUR));
    assert_eq!(link.signing_timestamp(), None);
}
