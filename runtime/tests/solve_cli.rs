//! `windmpc solve --case F.json`: the JSON contract and its errors (exit code 2, field named).
use std::path::PathBuf;
use std::process::Command;

fn case_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("windmpc-solve-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn solve(path: &PathBuf) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_windmpc")).arg("solve").arg("--case").arg(path).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn wind_json(n: usize, v: f64) -> String {
    format!("[{}]", vec![v.to_string(); n].join(","))
}

const N1: usize = mpc_generated::N + 1;

#[test]
fn sqp_and_rti_cases_print_the_contract() {
    for mode in ["", r#", "mode": "sqp""#, r#", "mode": "rti""#] {
        let text = format!(
            r#"{{"x0": [0.5,0,0,0,0,0,0,0,0], "wind": {}, "xref": [0,0,0,0,0,0,0,0,0]{mode}}}"#,
            wind_json(N1, 4.0)
        );
        let (code, stdout, stderr) = solve(&case_file("ok.json", &text));
        assert_eq!(code, 0, "{stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(v["u0"].as_array().unwrap().len(), 4);
        assert_eq!(v["status"], "converged", "{stdout}");
        assert!(v["iterations"].as_u64().unwrap() >= 1);
        assert!(v["solve_us"].as_f64().unwrap() > 0.0);
        assert!(v["cost"].as_f64().unwrap() > 0.0);
        if mode.contains("rti") {
            assert_eq!(v["iterations"], 1);
        }
        // Thrust near hover weight, pitching back against the offset and the wind.
        let t = v["u0"][0].as_f64().unwrap();
        assert!(t > 10.0 && t < 40.0, "{stdout}");
    }
}

#[test]
fn bad_cases_exit_2_naming_the_problem() {
    let cases = [
        (
            "short_x0.json",
            format!(r#"{{"x0": [1, 2], "wind": {}}}"#, wind_json(N1, 1.0)),
            "`x0` has 2 values, expected 9",
        ),
        ("short_wind.json", r#"{"x0": [0,0,0,0,0,0,0,0,0], "wind": [1, 2, 3]}"#.to_string(), "`wind` has 3 values"),
        (
            "bad_xref.json",
            format!(r#"{{"x0": [0,0,0,0,0,0,0,0,0], "wind": {}, "xref": [0]}}"#, wind_json(N1, 1.0)),
            "`xref` has 1 values",
        ),
        ("malformed.json", r#"{"x0": [0,0,"#.to_string(), "malformed case"),
        (
            "overflow.json",
            format!(r#"{{"x0": [1e999,0,0,0,0,0,0,0,0], "wind": {}}}"#, wind_json(N1, 1.0)),
            "malformed case",
        ),
        (
            "bad_mode.json",
            format!(r#"{{"x0": [0,0,0,0,0,0,0,0,0], "wind": {}, "mode": "fast"}}"#, wind_json(N1, 1.0)),
            "unknown variant `fast`",
        ),
        (
            "unknown_field.json",
            format!(r#"{{"x0": [0,0,0,0,0,0,0,0,0], "wind": {}, "x_0": []}}"#, wind_json(N1, 1.0)),
            "unknown field `x_0`",
        ),
    ];
    for (name, text, expect) in cases {
        let path = case_file(name, &text);
        let (code, _, stderr) = solve(&path);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert!(stderr.contains(expect), "{name}: expected `{expect}` in: {stderr}");
        assert!(stderr.contains(name), "{name}: the file is named: {stderr}");
    }
    let (code, _, stderr) = solve(&PathBuf::from("/nonexistent/case.json"));
    assert_eq!(code, 2);
    assert!(stderr.contains("cannot read case file /nonexistent/case.json"), "{stderr}");
}
