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

/// The folders `runtime/deploy/windmpc.service` lets fly write under `ProtectSystem=strict`.
fn unit_writable() -> (Vec<std::path::PathBuf>, Option<String>) {
    let unit = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/windmpc.service")).unwrap();
    assert!(unit.lines().any(|l| l == "ProtectSystem=strict"), "the unit protects the system");
    let mut dirs = Vec::new();
    let mut state = None;
    for l in unit.lines() {
        if let Some(d) = l.strip_prefix("StateDirectory=") {
            dirs.push(Path::new("/var/lib").join(d));
            state = Some(format!("/var/lib/{d}"));
        } else if let Some(d) = l.strip_prefix("LogsDirectory=") {
            dirs.push(Path::new("/var/log").join(d));
        } else if let Some(d) = l.strip_prefix("ReadWritePaths=") {
            dirs.extend(d.split_whitespace().map(|p| Path::new(p.trim_start_matches('-')).to_path_buf()));
        }
    }
    (dirs, state)
}

/// With the example's `[signing]` block switched on, the signing timestamp (and the in-control
/// marker) land where the service may write: the unit's StateDirectory, not `/etc` beside the
/// key, which `ProtectSystem=strict` makes read-only (the timestamp could not be stored there,
/// and a restart would sign backwards).
#[test]
fn the_signing_timestamp_and_the_marker_are_written_where_the_unit_allows() {
    let (writable, state) = unit_writable();
    let signed: String = example()
        .lines()
        .map(|l| match l.strip_prefix("# ") {
            Some(r) if r.starts_with("[signing]") || r.starts_with("key_file") || r.starts_with("timestamp_file") => {
                r.split("  #").next().unwrap().to_string()
            }
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let cfg = FlyConfig::parse(&signed, Path::new("windmpc.toml (signing on)")).unwrap_or_else(|e| panic!("{e}"));
    let s = cfg.signing.as_ref().expect("the example's [signing] block");
    let ts = windmpc_runtime::mavlink::link::signing::TimestampFile::for_key(
        &s.key_file,
        s.timestamp_file.as_deref(),
        state.as_deref().map(std::ffi::OsStr::new),
    );
    let marker = cfg.in_control_marker.clone().unwrap();
    for path in [&ts.path, &marker] {
        assert!(
            writable.iter().any(|w| path.starts_with(w)),
            "{} is not writable by the service (it may write {writable:?})",
            path.display()
        );
    }
    // Without timestamp_file the service's STATE_DIRECTORY is used, still not /etc.
    let ts = windmpc_runtime::mavlink::link::signing::TimestampFile::for_key(
        &s.key_file,
        None,
        state.as_deref().map(std::ffi::OsStr::new),
    );
    assert!(writable.iter().any(|w| ts.path.starts_with(w)), "{}", ts.path.display());
}

/// The checklist's kill test kills a fly in control: after the pilot's takeover (fly then
/// stays passive), a new fly must take the vehicle into OFFBOARD before the SIGKILL.
#[test]
fn the_checklists_kill_test_kills_a_fly_in_control() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/CHECKLIST.md")).unwrap();
    let kill = text.find("kill -s KILL").expect("the kill test");
    let takeover = text[..kill].rfind("took over").expect("the pilot's takeover before the kill");
    let between = &text[takeover..kill];
    assert!(
        between.contains("start a new one") && between.contains("OFFBOARD again"),
        "after the takeover fly is passive; the kill test must first put a new fly in control:\n{between}"
    );
    assert!(!text.contains("`THR_MDL_FAC` matches `thrust.curve`"), "THR_MDL_FAC is never copied into thrust.curve");
}

/// The unit restarts `fly` on an error, never after an exit that a restart would repeat: the
/// in-control marker's refusal and `--strict`'s.
#[test]
fn the_unit_does_not_restart_a_fly_that_refused_on_purpose() {
    use windmpc_runtime::mavlink::flight::lifecycle::{EXIT_IN_CONTROL_MARKER, EXIT_STRICT_REFUSED};
    let unit = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/windmpc.service")).unwrap();
    let prevent: Vec<u8> = unit
        .lines()
        .filter_map(|l| l.strip_prefix("RestartPreventExitStatus="))
        .flat_map(|v| v.split_whitespace().map(|c| c.parse::<u8>().unwrap_or_else(|e| panic!("{c}: {e}"))))
        .collect();
    for code in [EXIT_IN_CONTROL_MARKER, EXIT_STRICT_REFUSED] {
        assert!(prevent.contains(&code), "RestartPreventExitStatus {prevent:?} lacks fly's exit {code}");
    }
    assert!(unit.contains("Restart=on-failure"), "the unit restarts fly on an error");
}
