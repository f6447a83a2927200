//! `windmpc sim gust` as a user runs it: the same seed gives a byte-identical `summary.json`
//! whatever the number of threads, and the tables it prints are that summary's figures.

/// `windmpc sim gust` with `threads` rayon threads: its `summary.json` and its stdout (captured:
/// the tables it prints are checked against the summary, not shown).
fn gust_cli(out: &std::path::Path, threads: &str) -> (Vec<u8>, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_windmpc"))
        .args(["sim", "gust", "--runs", "2", "--duration", "4", "--seed", "11", "--quiet", "--controllers"])
        .arg("px4,aware,hold")
        .arg("--out")
        .arg(out)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (std::fs::read(out.join("summary.json")).unwrap(), String::from_utf8(o.stdout).unwrap())
}

/// The printed tables without the last line (where it wrote, and the wall-clock time it took).
fn tables(stdout: &str) -> &str {
    let end = stdout.trim_end().rfind('\n').expect("a table and the closing line");
    assert!(stdout[end + 1..].starts_with("wrote "), "{stdout}");
    &stdout[..end + 1]
}

/// Every figure of the printed gust tables against `summary.json`: rmse_x and its sd within the
/// printing's rounding (0.5e-4 m), runs and lost exactly, the paper column from `PAPER_FIG8`.
/// Returns the rows checked.
fn check_tables(table: &str, summary: &serde_json::Value) -> usize {
    use windmpc_sim::experiments::gust::PAPER_FIG8;
    let mut fan = None;
    let mut rows = 0;
    for line in table.lines() {
        if let Some(rest) = line.strip_prefix("gust, fan ") {
            fan = Some(rest.split_whitespace().next().unwrap().to_string());
            continue;
        }
        let cells: Vec<&str> = line.split_whitespace().collect();
        if cells.first() == Some(&"controller") {
            assert_eq!(cells, ["controller", "rmse_x", "m", "(sd)", "paper", "m", "runs", "lost"], "{line}");
            continue;
        }
        let fan = fan.as_deref().expect("a row under a fan header");
        let [name, rmse, sd, paper, runs, lost] = cells[..] else { panic!("table row: {line}") };
        let s = &summary["fans"][fan][name];
        assert!(s.is_object(), "{fan} {name} is not in summary.json");
        for (printed, key) in [(rmse, "rmse_x"), (sd, "rmse_x_sd")] {
            let (p, v) = (printed.parse::<f64>().unwrap(), s[key].as_f64().unwrap());
            assert!((p - v).abs() <= 0.5e-4 + 1e-12, "{fan} {name} {key}: printed {printed}, summary {v}");
        }
        assert_eq!(runs.parse::<u64>().ok(), s["runs"].as_u64(), "{line}");
        assert_eq!(lost.parse::<u64>().ok(), s["lost"].as_u64(), "{line}");
        let expected = PAPER_FIG8
            .iter()
            .find(|(k, _)| k.name() == name && fan == "high")
            .map_or("-".to_string(), |(_, v)| format!("{v:.3}"));
        assert_eq!(paper, expected, "{line}");
        rows += 1;
    }
    rows
}

#[test]
fn the_same_seed_gives_a_byte_identical_summary_and_the_printed_tables_are_its_figures() {
    let dir = std::env::temp_dir().join(format!("windmpc-determinism-{}", std::process::id()));
    let (a, out_a) = gust_cli(&dir.join("a"), "1");
    let (b, out_b) = gust_cli(&dir.join("b"), "2");
    assert!(!a.is_empty());
    assert_eq!(a, b, "summary.json differs between two runs with the same seed");
    assert_eq!(tables(&out_a), tables(&out_b), "the printed tables differ between two runs with the same seed");
    let text = String::from_utf8(a).unwrap();
    assert!(text.contains("\"controllers\"") && text.contains("\"aware\"") && text.contains("\"rmse_x\""));
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    // Two fans (high, low) x three controllers.
    assert_eq!(check_tables(tables(&out_a), &summary), 6, "{out_a}");
    let _ = std::fs::remove_dir_all(&dir);
}
