//! `windmpc identify` reads `fly`'s own flight log: a log written by fly's writer
//! (`FlightLog`, its real header and formatting) reads back as a `fly` flight, with the rows fly
//! sent on while armed, the state and thrust of each, and the wind `tau` earlier from
//! `pitot_filtered`.
use windmpc_runtime::mavlink::flight::log::{FlightLog, Row, end};
use windmpc_sim::identify::{LogKind, read_log};

#[test]
fn fly_s_own_log_reads_back_as_a_fly_flight() {
    let path = std::env::temp_dir().join(format!("windmpc-identify-{}.csv", std::process::id()));
    let mut log = FlightLog::create(&path).unwrap();
    let mut last = None;
    for k in 0..30 {
        let mut r = Row::end(None, "");
        r.t = 0.1 * k as f64;
        r.armed = true;
        r.sent = k >= 5; // five rows before the first setpoint
        r.x = [1.0, 2.0, -3.0 - 0.01 * k as f64, 0.0, 0.0, 0.1, 0.01, 0.02, 0.03];
        r.thrust_norm = 0.5;
        r.pitot_filtered = k as f64;
        r.tau = 0.2;
        log.write(&r).unwrap();
        last = Some(r);
    }
    log.write_end(&Row::end(last.as_ref(), end::DURATION)).unwrap();
    log.close().unwrap();
    let f = read_log(&path, 1.2).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(f.kind, LogKind::Fly);
    assert_eq!(f.samples.len(), 25, "the sent rows only (the end row sends nothing)");
    let s = f.samples[10];
    assert!((s.t - 1.5).abs() < 1e-12 && s.position[2] == -3.0 - 0.15);
    assert_eq!((s.velocity, s.euler, s.thrust), (Some([0.0, 0.0, 0.1]), [0.01, 0.02, 0.03], 0.5));
    assert!((s.wind - 13.0).abs() < 1e-9, "the filtered reading tau = 0.2 s earlier: {}", s.wind);
}
