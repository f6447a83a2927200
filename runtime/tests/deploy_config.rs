//! The deployment's example config (`runtime/deploy/windmpc.toml`, installed as
//! `/etc/windmpc/windmpc.toml`) parses with the fly config schema, differs from the defaults
//! only where it says so, and explains every field the schema documents.
use std::path::Path;
use windmpc_runtime::mavlink::flight::config::{FlyConfig, PitotSource};

fn example() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/windmpc.toml")).unwrap()
}

#[test]
fn the_example_config_parses_with_the_fly_schema() {
    let path = Path::new("runtime/deploy/windmpc.toml");
    let cfg = FlyConfig::parse(&example(), path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg.model.as_deref(), Some(Path::new("/etc/windmpc/model.toml")));
    assert_eq!(cfg.telemetry.pitot, PitotSource::Auto);
    assert!(!cfg.offboard.arm, "the example must never arm the vehicle by itself");
    assert!(cfg.signing.is_none() && cfg.thrust.hover_throttle.is_none());
    // The service's in-control marker (outliving a crash and a reboot: /var/lib, the unit's
    // StateDirectory).
    assert_eq!(cfg.in_control_marker.as_deref(), Some(Path::new("/var/lib/windmpc/in-control")));
    // Apart from the model path and the marker, the example writes out the defaults.
    assert_eq!(FlyConfig { model: None, in_control_marker: None, ..cfg }, FlyConfig::default());
}

/// Every `key =` of the schema's documented example (the module doc of `config.rs`) appears in
/// the deployment example, set or commented out: a field added to the schema and its doc but
/// not explained to the user fails here.
#[test]
fn the_example_config_explains_every_documented_field() {
    let schema = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/mavlink/flight/config.rs")).unwrap();
    let example = example();
    let keys: Vec<&str> = schema
        .lines()
        .filter_map(|l| l.strip_prefix("//! "))
        .filter_map(|l| l.split_once(" = ").map(|(k, _)| k.trim()))
        .filter(|k| k.chars().all(|c| c.is_ascii_lowercase() || c == '_'))
        .collect();
    assert!(keys.len() >= 25, "found only {keys:?} in the schema's doc");
    for key in keys {
        let explained = example.lines().any(|l| {
            let l = l.trim_start_matches('#').trim_start();
            l.starts_with(&format!("{key} ="))
        });
        assert!(explained, "`{key}` is in the fly config schema but not in runtime/deploy/windmpc.toml");
    }
}
