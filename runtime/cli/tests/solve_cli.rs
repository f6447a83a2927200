//! `windmpc solve --case F.json`: the JSON contract, its `u0` against `Solver`, and its errors
//! (exit code 2, field named).
use mpc_generated::{NX, Solver, SqpOptions};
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

/// The CLI's `u0` is `Solver::solve` (or one `Solver::rti_step` from a cold start) on the same
/// case with the default parameters and options: the same code on the same inputs, and JSON
/// numbers round-trip exactly, so the two agree bit for bit.
#[test]
fn sqp_and_rti_cases_print_the_contract_and_the_solvers_u0() {
    let x0 = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (wind, xref) = ([4.0; N1], [0.0; NX]);
    for mode in ["", r#", "mode": "sqp""#, r#", "mode": "rti""#] {
        let text = format!(
            r#"{{"x0": [0.5,0,0,0,0,0,0,0,0], "wind": {}, "xref": [0,0,0,0,0,0,0,0,0]{mode}}}"#,
            wind_json(N1, 4.0)
        );
        let (code, stdout, stderr) = solve(&case_file("ok.json", &text));
        assert_eq!(code, 0, "{stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(v["status"], "converged", "{stdout}");
        assert!(v["iterations"].as_u64().unwrap() >= 1);
        assert!(v["solve_us"].as_f64().unwrap() > 0.0);
        assert!(v["cost"].as_f64().unwrap() > 0.0);

        let mut solver = Solver::new(mpc_generated::DEFAULT_PARAMS);
        let report = if mode.contains("rti") {
            assert_eq!(v["iterations"], 1);
            solver.rti_step(&x0, &wind, &xref)
        } else {
            solver.solve(&x0, &wind, &xref, &SqpOptions::default())
        };
        let cli: Vec<f64> = v["u0"].as_array().unwrap().iter().map(|u| u.as_f64().unwrap()).collect();
        assert_eq!(cli, solver.u0().to_vec(), "mode `{mode}`: CLI u0 against Solver on the same case");
        assert_eq!(v["iterations"].as_u64().unwrap(), report.sqp_iterations as u64, "{stdout}: {report:?}");
        assert!((v["cost"].as_f64().unwrap() - report.cost).abs() <= 1e-12 * report.cost, "{stdout}: {report:?}");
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
