//! Feed a pitot log through the wind pipeline, as `windmpc pitot` does.
//!
//!     cargo run --release -p windmpc-runtime --example pitot_csv -- raw.csv
//!     cargo run --release -p windmpc-runtime --example pitot_csv      # a made-up 4 m/s gust
//!
//! `raw.csv` has a header and the columns `t` (s) and `dp` (Pa, the differential pressure) first.
//! It prints `t, v_raw, v_filtered, tau` every 0.5 s and, at the end, the preview the MPC would
//! get: the headwind along the boom for each stage of the horizon.
use windmpc_model::Model;
use windmpc_runtime::wind::pipeline::Pipeline;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = Model::load(mpc_generated::generated::MODEL_PATH)?;
    let mut pipeline = Pipeline::from_model(&model)?;
    let rows = match std::env::args().nth(1) {
        Some(path) => read_csv(&path)?,
        None => made_up_gust(model.environment.air_density, model.pitot.sample_rate),
    };
    let mut next_print = 0.0;
    for (t, dp) in &rows {
        match pipeline.push_dp(*t, *dp) {
            Ok(e) if e.t >= next_print => {
                println!(
                    "{:7.2} s  v_raw {:6.3}  v_filtered {:6.3} m/s  tau {:5.3} s",
                    e.t, e.v_raw, e.v_filtered, e.tau
                );
                next_print += 0.5;
            }
            Ok(_) => {}
            Err(reason) => println!("{t:7.2} s  rejected: {}", reason.name()),
        }
    }
    let t_end = rows.last().map_or(0.0, |r| r.0);
    let ts = mpc_generated::generated::TS;
    let mut preview = [0.0; mpc_generated::N + 1];
    let status = pipeline.preview(t_end, ts, &mut preview);
    println!("preview at {t_end:.2} s ({status:?}): {preview:.2?}");
    Ok(())
}

/// `(t, dp)` from a CSV file with a header row.
fn read_csv(path: &str) -> Result<Vec<(f64, f64)>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path)?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let mut cols = line.split(',').map(str::trim);
        let mut next = |name: &str| -> Result<f64, Box<dyn std::error::Error>> {
            let cell = cols.next().ok_or_else(|| format!("{path}:{}: no `{name}` column", i + 1))?;
            Ok(cell.parse().map_err(|e| format!("{path}:{}: `{name}` = {cell}: {e}", i + 1))?)
        };
        rows.push((next("t")?, next("dp")?));
    }
    Ok(rows)
}

/// 10 s at the sensor's rate: 2 m/s, then a gust to 4 m/s from 4 s, as `dp = rho v^2 / 2`, with
/// a little turbulence (a reading bit-identical for `pitot.stuck_window` is a stuck sensor).
fn made_up_gust(rho: f64, rate: f64) -> Vec<(f64, f64)> {
    (0..(10.0 * rate) as usize)
        .map(|k| {
            let t = k as f64 / rate;
            let v = if t < 4.0 { 2.0 } else { 4.0 } + 0.05 * (k as f64).sin();
            (t, 0.5 * rho * v * v)
        })
        .collect()
}
