//! `windmpc fly` with MAVLink signing keeps its signing timestamp increasing across restarts:
//! the last one used is persisted beside the key (`KEY.timestamp`, once a second from the
//! status thread and at exit) and a new run signs above it even with the system clock an hour
//! behind (as the MAVLink signing spec asks). No autopilot: fly's 1 Hz heartbeats on a
//! `udpout` link to a socket of this test are the signed frames read back.
use std::net::UdpSocket;
use std::time::{Duration, Instant};

#[allow(dead_code)]
mod support;
use support::{fly_on, scratch};

/// An hour in the spec's 10 us units (since 2015-01-01).
const HOUR: u64 = 3600 * 100_000;

fn now_ts() -> u64 {
    let us = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_micros() as u64;
    (us - 1_420_070_400 * 1_000_000) / 10
}

/// The signature timestamps of the signed frames arriving on `socket` within `wait`.
fn signed_timestamps(socket: &UdpSocket, wait: Duration, mut during: impl FnMut()) -> Vec<u64> {
    socket.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    let start = Instant::now();
    let mut out = Vec::new();
    let mut buf = [0u8; 600];
    while start.elapsed() < wait {
        during();
        let Ok(len) = socket.recv(&mut buf) else { continue };
        assert!(buf[0] == 0xFD && buf[2] & 1 == 1, "a signed MAVLink 2 frame");
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&buf[len - 12..len - 6]);
        out.push(u64::from_le_bytes(ts));
    }
    out
}

fn read_ts(path: &std::path::Path) -> u64 {
    std::fs::read_to_string(path).unwrap().trim().parse().unwrap()
}

#[test]
fn the_signing_timestamp_is_persisted_and_a_restart_signs_above_it() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("signing-ts");
    let key = dir.join("mavlink.key");
    std::fs::write(&key, "3c".repeat(32)).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let ts_file = dir.join("mavlink.key.timestamp");
    let ahead = now_ts() + HOUR;
    std::fs::write(&ts_file, format!("{ahead}\n")).unwrap();
    let cfg = dir.join("fly.toml");
    std::fs::write(&cfg, format!("[signing]\nkey_file = \"{}\"\nlink_id = 1\n", key.display())).unwrap();

    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udpout:{}", socket.local_addr().unwrap());
    let run1 = fly_on(&url, 3.0, &dir.join("f1.csv"), Some(&cfg));
    // Written once a second while flying (from the status thread), ahead of what is sent.
    let mut during_run = Vec::new();
    let t1 = signed_timestamps(&socket, Duration::from_secs(6), || {
        if let Ok(s) = std::fs::read_to_string(&ts_file)
            && let Ok(v) = s.trim().parse::<u64>()
        {
            during_run.push(v);
        }
    });
    let err1 = run1.finish();
    assert!(t1.len() >= 2, "{} signed frames: {err1}", t1.len());
    assert!(t1[0] > ahead, "run 1 signed {} with {ahead} persisted: {err1}", t1[0]);
    assert!(t1.windows(2).all(|w| w[1] > w[0]));
    assert!(err1.contains("the persisted one: the clock is behind it"), "{err1}");
    assert!(during_run.iter().any(|&v| v > ahead), "never written while flying: {during_run:?}");
    let saved = read_ts(&ts_file);
    assert!(saved >= *t1.last().unwrap(), "saved {saved}, last sent {}", t1.last().unwrap());
    assert!(err1.contains("signing timestamp") && err1.contains("saved to"), "{err1}");
    assert_eq!(std::fs::metadata(&ts_file).unwrap().permissions().mode() & 0o777, 0o600);

    let run2 = fly_on(&url, 2.0, &dir.join("f2.csv"), Some(&cfg));
    let t2 = signed_timestamps(&socket, Duration::from_secs(5), || {});
    let err2 = run2.finish();
    assert!(!t2.is_empty(), "{err2}");
    assert!(t2[0] > *t1.last().unwrap(), "run 2 signed {} after run 1's {}: {err2}", t2[0], t1.last().unwrap());
    eprintln!(
        "persisted {ahead} (clock + 1 h); run 1 signed {}..{} ({} frames), saved {saved}; run 2 from {}",
        t1[0],
        t1.last().unwrap(),
        t1.len(),
        t2[0]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
