//! `udpin`: replies go to the autopilot's address, not to whatever address sent the last
//! admitted datagram. Without signing, a stranger that claims the autopilot's ids from another
//! port is admitted (nothing tells it apart) but cannot redirect what the link sends while the
//! autopilot keeps sending; the refusals are counted.

use mavlink::dialects::common::{HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use std::net::UdpSocket;
use std::time::{Duration, Instant};
use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};

fn heartbeat_frame(sequence: u8) -> Vec<u8> {
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader { system_id: 1, component_id: 1, sequence }, &msg);
    raw.raw_bytes().to_vec()
}

fn received(s: &UdpSocket) -> usize {
    let mut buf = [0u8; 512];
    let mut n = 0;
    while s.recv(&mut buf).is_ok() {
        n += 1;
    }
    n
}

#[test]
fn a_stranger_posing_as_the_autopilot_cannot_redirect_the_replies() {
    let opts =
        LinkOptions { url: "udpin:127.0.0.1:0".into(), own: (1, 191), accept: Accept::FirstAutopilot, signing: None };
    let link = Link::open(&opts, Instant::now(), |_, _, _| {}).unwrap();
    let addr = link.local_addr().unwrap();
    let autopilot = UdpSocket::bind("127.0.0.1:0").unwrap();
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    for s in [&autopilot, &stranger] {
        s.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    }
    autopilot.send_to(&heartbeat_frame(0), addr).unwrap();
    let start = Instant::now();
    while !link.has_peer() {
        assert!(start.elapsed() < Duration::from_secs(5), "the autopilot never heard");
        std::thread::sleep(Duration::from_millis(5));
    }
    for k in 1..20u8 {
        // The autopilot, then the stranger last before each send: replies still go to the
        // autopilot (to the last sender before the fix).
        autopilot.send_to(&heartbeat_frame(k), addr).unwrap();
        std::thread::sleep(Duration::from_millis(5));
        stranger.send_to(&heartbeat_frame(k), addr).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())).unwrap();
    }
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(received(&stranger), 0, "replies went to the stranger");
    assert_eq!(received(&autopilot), 19);
    assert!(link.stats().peer_moves_refused >= 19, "{:?}", link.stats());
}
