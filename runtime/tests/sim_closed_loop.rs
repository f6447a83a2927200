//! The closed loop on the indoor fan gust: the gust front reaches the probe before the vehicle,
//! the wind-aware MPC leans into it earlier than the wind-unaware one, and beats the wind-unaware MPC and the
//! PX4 baseline; and the same seed gives a byte-identical `summary.json`, whose figures are the
//! ones `windmpc sim gust` prints.
use windmpc::experiments::fields::{BuiltField, FieldSpec, build};
use windmpc::sim::closed_loop::{ControllerKind, RunConfig, RunResult, Site, run};
use windmpc::sim::vehicle::BoomConfig;
use windmpc::sim::wind_field::FanSetting;
use windmpc_model::Model;

const BOOM: f64 = 1.0;

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn fan(seed: u64) -> BuiltField {
    build(&FieldSpec::FanSetting { fan: FanSetting::High, seed, duration: 20.0 }).unwrap()
}

fn gust_run(model: &Model, field: &BuiltField, c: ControllerKind, seed: u64) -> RunResult {
    let onset = field.onset.unwrap();
    let mut cfg = RunConfig::new(c, BoomConfig { length: BOOM, counterweighted: true }, 8.0, seed, Site::Indoor);
    cfg.settle = onset - 2.0;
    cfg.trace = true;
    run(model, field.field.as_ref(), &cfg).unwrap()
}

/// First trace time at which `f` exceeds `level`.
fn first_above(r: &RunResult, level: f64, f: impl Fn(&windmpc::sim::closed_loop::TraceRow) -> f64) -> f64 {
    r.trace.iter().find(|row| f(row) > level).map_or(f64::INFINITY, |row| row.t)
}

#[test]
fn the_gust_reaches_the_probe_first_and_the_aware_mpc_leans_into_it_earlier() {
    let m = model();
    let field = fan(3);
    let aware = gust_run(&m, &field, ControllerKind::Aware, 3);
    let unaware = gust_run(&m, &field, ControllerKind::Unaware, 3);
    assert!(aware.lost.is_none() && unaware.lost.is_none());
    let half = 0.5 * FanSetting::High.nominal_speed();
    let at_probe = first_above(&aware, half, |r| r.wind_probe);
    let at_vehicle = first_above(&aware, half, |r| r.wind_vehicle);
    let lead = at_vehicle - at_probe;
    // Taylor: the front travels the boom in L / U = 0.25 s (the trace is sampled at 30 Hz,
    // the probe at 100 Hz: allow two control periods either way).
    println!("front at the probe {at_probe:.3} s, at the vehicle {at_vehicle:.3} s, lead {lead:.3} s");
    assert!((lead - BOOM / FanSetting::High.nominal_speed()).abs() < 0.07, "lead {lead}");
    // Leaning into a headwind is pitching nose-down. Measured: the aware MPC starts 0.07-0.1 s
    // before the unaware one (the 0.25 s preview minus the EMA's 0.19 s group delay at 100 Hz,
    // plus what the rolling max wins back on a rising edge); require one control period.
    let lean = 0.006;
    let aware_lean = first_above(&aware, lean, |r| -r.euler[1]);
    let unaware_lean = first_above(&unaware, lean, |r| -r.euler[1]);
    println!("pitch nose-down beyond {lean} rad: aware at {aware_lean:.3} s, unaware at {unaware_lean:.3} s");
    assert!(aware_lean + mpc_generated::generated::TS < unaware_lean, "aware {aware_lean} vs unaware {unaware_lean}");
}

#[test]
fn on_a_short_gust_run_aware_beats_unaware_and_px4() {
    let m = model();
    let mut rmse = [0.0; 3];
    let runs = 3;
    for seed in 0..runs {
        let field = fan(seed);
        for (i, c) in [ControllerKind::Px4, ControllerKind::Unaware, ControllerKind::Aware].into_iter().enumerate() {
            let r = gust_run(&m, &field, c, seed);
            assert!(r.lost.is_none(), "{c} lost on seed {seed}");
            rmse[i] += r.rmse[0] / runs as f64;
        }
    }
    println!(
        "x RMSE over 8 s from 2 s before onset: px4 {:.4} m, unaware {:.4} m, aware {:.4} m",
        rmse[0], rmse[1], rmse[2]
    );
    // A margin of 20 % on each comparison (measured: aware several times lower).
    assert!(rmse[2] < 0.8 * rmse[1], "aware {} vs unaware {}", rmse[2], rmse[1]);
    assert!(rmse[2] < 0.8 * rmse[0], "aware {} vs px4 {}", rmse[2], rmse[0]);
}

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
    use windmpc::experiments::gust::PAPER_FIG8;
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
