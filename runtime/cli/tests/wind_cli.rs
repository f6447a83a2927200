//! `windmpc pitot`: replay of a recorded log, its output contract and its error messages.

use std::path::PathBuf;
use std::process::Command;

/// The model the solver was built from.
fn model() -> String {
    mpc_generated::generated::MODEL_PATH.to_string()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("windmpc-wind-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pitot(input: &PathBuf, out: &PathBuf) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_windmpc"))
        .args(["pitot", "--in"])
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(["--model", &model()])
        .output()
        .unwrap()
}

#[test]
fn wind_cli_replays_a_log_and_writes_the_contract_columns() {
    let d = scratch("ok");
    let input = d.join("raw.csv");
    let mut text = String::from("t,dp,theta,extra\n");
    for i in 0..300 {
        let t = i as f64 * 0.01;
        let v = 4.0 + (1.7 * t).sin();
        text.push_str(&format!("{t},{},{},x\n", 0.5 * 1.225 * v * v, 0.1 * (0.5 * t).sin()));
    }
    text.push_str("3.0,nan,0.0,x\n"); // a missing value: rejected
    text.push_str("2.5,10.0,0.0,x\n"); // backwards: rejected
    text.push_str("3.01,,0.0,x\n"); // empty: rejected
    std::fs::write(&input, text).unwrap();
    let out = d.join("est.csv");
    let o = pitot(&input, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let est = std::fs::read_to_string(&out).unwrap();
    let mut lines = est.lines();
    assert_eq!(lines.next(), Some("t,v_raw,v_filtered,tau"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 300);
    assert!(rows.iter().all(|r| r.len() == 4 && r.iter().all(|x| x.is_finite())));
    // v_raw is the logged airspeed: dp = 1/2 rho v^2 with the model's rho, and the boom's tilt
    // (under 6 deg) inside the flat part of the Cp table.
    for r in &rows {
        let v = 4.0 + (1.7 * r[0]).sin();
        assert!((r[1] - v).abs() < 1e-9, "t {}: v_raw {} for {v} m/s", r[0], r[1]);
    }
    // tau = D / V_safe, V_safe = max(moving average of v_filtered, V_th): over this 3 s log the
    // average is over every sample so far (the window is the model file's T_MA, 60 s).
    let m = windmpc_model::Model::load(model()).unwrap();
    assert!(m.pitot.moving_average_window >= 3.0, "the check below assumes a window longer than the log");
    let mut sum = 0.0;
    for (k, r) in rows.iter().enumerate() {
        sum += r[2];
        let v_safe = (sum / (k + 1) as f64).max(m.pitot.v_threshold);
        let tau = m.boom.length / v_safe;
        assert!((r[3] - tau).abs() < 0.02 * tau, "row {k}: tau {} for D / V_safe = {tau}", r[3]);
    }
    // The summary line.
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("303 samples") && stderr.contains("300 used") && stderr.contains("3 rejected"), "{stderr}");
    assert!(stderr.contains("non-finite 2") && stderr.contains("time-not-increasing 1"), "{stderr}");
    assert!(stderr.contains("degraded at"), "{stderr}");
}

#[test]
fn wind_cli_names_missing_columns() {
    let d = scratch("missing");
    let input = d.join("raw.csv");
    std::fs::write(&input, "time,pressure\n0.0,1.0\n").unwrap();
    let o = pitot(&input, &d.join("est.csv"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(stderr.contains("raw.csv") && stderr.contains("missing columns `t`, `dp`"), "{stderr}");
}

#[test]
fn wind_cli_names_file_line_and_column_of_a_bad_value() {
    let d = scratch("bad");
    let input = d.join("raw.csv");
    std::fs::write(&input, "t,dp,theta\n0.0,9.8,0\n0.01,9.8,0\n0.02,9.8,abc\n").unwrap();
    let o = pitot(&input, &d.join("est.csv"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(stderr.contains("raw.csv: line 4: column `theta`") && stderr.contains("`abc` is not a number"), "{stderr}");
    // A row with the wrong number of fields.
    std::fs::write(&input, "t,dp\n0.0,9.8\n0.01\n").unwrap();
    let o = pitot(&input, &d.join("est.csv"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("raw.csv: line 3: 1 fields where the header has 2"), "{stderr}");
    // A file that does not exist.
    let o = pitot(&d.join("nope.csv"), &d.join("est.csv"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.csv: cannot open"));
}
