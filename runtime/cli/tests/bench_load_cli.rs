//! `windmpc bench --load`: the command runs its four conditions and prints and writes every
//! field (the values are this machine's timings: not asserted, only that they are numbers and
//! the counts add up; the targets' verdicts are the benchmark's, `--check`, and their logic is
//! unit-tested in `bench_load`).
use std::process::Command;

#[test]
fn bench_load_prints_every_condition_and_writes_its_fields() {
    let dir = std::env::temp_dir().join(format!("windmpc-bench-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("load.json");
    let out = Command::new(env!("CARGO_BIN_EXE_windmpc"))
        .args(["bench", "--load", "--load-seconds", "1", "--model", mpc_generated::generated::MODEL_PATH])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    for header in ["condition", "p50", "p99", "max", "misses", "misses/h", "log drops"] {
        assert!(stdout.contains(header), "no `{header}` in:\n{stdout}");
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = v["load"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["condition"].as_str().unwrap()).collect();
    assert_eq!(names, ["idle", "cpu", "slow-log", "cpu+slow-log"]);
    for r in rows {
        let name = r["condition"].as_str().unwrap();
        assert!(stdout.lines().any(|l| l.starts_with(name)), "no row for {name}:\n{stdout}");
        for f in ["p50_us", "p99_us", "max_us", "deadline_us", "misses_per_hour", "late_per_hour"] {
            assert!(r[f].as_f64().is_some_and(f64::is_finite), "{name}: {f} = {}", r[f]);
        }
        let (p50, p99, max) =
            (r["p50_us"].as_f64().unwrap(), r["p99_us"].as_f64().unwrap(), r["max_us"].as_f64().unwrap());
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{name}: quantiles out of order: {r}");
        assert!(
            r["ticks"].as_u64().unwrap() > 0 && r["deadline_misses"].as_u64().unwrap() <= r["ticks"].as_u64().unwrap()
        );
        assert_eq!(r["spinners"].as_u64().unwrap() > 0, name.starts_with("cpu"), "{name}");
    }
    // Every target is reported, with its ratio recomputed from the rows it names.
    let targets = v["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 6, "{targets:?}");
    let row = |name: &str| rows.iter().find(|r| r["condition"] == name).unwrap();
    for t in targets {
        let name = t["name"].as_str().unwrap();
        assert!(stdout.contains(name), "target `{name}` not printed:\n{stdout}");
        let words: Vec<&str> = name.split_whitespace().collect();
        let expect = match words.as_slice() {
            ["p99", a, "/", "p99", b] => row(a)["p99_us"].as_f64().unwrap() / row(b)["p99_us"].as_f64().unwrap(),
            ["max", a, "/", "deadline"] => row(a)["max_us"].as_f64().unwrap() / row(a)["deadline_us"].as_f64().unwrap(),
            _ => panic!("unknown target {name}"),
        };
        assert!((t["ratio"].as_f64().unwrap() - expect).abs() <= 1e-12 * expect.abs(), "{t}");
        assert_eq!(t["pass"].as_bool().unwrap(), expect < t["bound"].as_f64().unwrap(), "{t}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
