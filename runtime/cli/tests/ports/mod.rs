//! Free ports from the OS for the tests that run `windmpc fly` on UDP: two test runs at once
//! (or two tests of one run) never collide on a fixed number.

use std::net::UdpSocket;

/// A UDP port on 127.0.0.1 that the OS reports free: bound to port 0, read, released. Another
/// process could take it between the release and fly's bind; the OS hands out ports in turn, so
/// the window is small and the number differs from run to run.
pub fn free_udp_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").expect("a free UDP port from the OS");
    s.local_addr().unwrap().port()
}
