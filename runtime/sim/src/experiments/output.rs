//! Writing a scenario's outputs: `summary.json`, CSV traces, `report.md`.
use crate::closed_loop::{RunResult, TraceRow};
use anyhow::Context;
use std::io::Write;
use std::path::Path;

/// Creates `dir` (and parents).
pub fn ensure_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// Writes `DIR/summary.json` (pretty, keys sorted, trailing newline: byte-stable).
pub fn write_summary(dir: &Path, summary: &serde_json::Value) -> anyhow::Result<()> {
    write_summary_as(&dir.join("summary.json"), summary)
}

/// Writes a JSON value at `path` as [`write_summary`] does (pretty, keys sorted, trailing newline).
pub fn write_summary_as(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes one run's trace as CSV.
pub fn write_trace(path: &Path, run: &RunResult) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    writeln!(f, "{}", TraceRow::HEADER)?;
    for row in &run.trace {
        writeln!(f, "{}", row.csv())?;
    }
    f.flush()?;
    Ok(())
}

/// Writes a table of columns as CSV (`header` names them).
pub fn write_columns(path: &Path, header: &[&str], columns: &[Vec<f64>]) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    writeln!(f, "{}", header.join(","))?;
    let n = columns.iter().map(Vec::len).max().unwrap_or(0);
    for i in 0..n {
        let cells: Vec<String> =
            columns.iter().map(|c| c.get(i).map_or_else(String::new, |v| format!("{v:.6}"))).collect();
        writeln!(f, "{}", cells.join(","))?;
    }
    f.flush()?;
    Ok(())
}

/// Writes `DIR/report.md`: the scenario's text, then the assumptions behind it.
pub fn write_report(dir: &Path, model: &windmpc_model::Model, text: &str) -> anyhow::Result<()> {
    let path = dir.join("report.md");
    std::fs::write(&path, format!("{text}{}", assumptions(model)))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Which prediction model each controller's MPC flies, said in every report.
pub fn mpc_models(model: &windmpc_model::Model) -> String {
    let paper = crate::ControllerKind::ALL.iter().filter(|c| c.is_mpc() && c.flies_paper_model());
    let file = crate::ControllerKind::ALL.iter().filter(|c| c.is_mpc() && !c.flies_paper_model());
    let names = |it: &mut dyn Iterator<Item = &crate::ControllerKind>| {
        it.map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", ")
    };
    format!(
        "{} fly the paper's eq. (2) (no rotor drag); {} fly the model file's: {} (`[vehicle] rotor_drag`, fitted by \
         `windmpc identify`).",
        names(&mut paper.into_iter()),
        names(&mut file.into_iter()),
        crate::ControllerKind::AwareI.model_flown(model)
    )
}

/// A file-name-safe form of a controller key (`aware+comp` -> `aware_comp`).
pub fn file_key(name: &str) -> String {
    name.replace('+', "_")
}

/// The modelling choices behind every figure that are not from the paper, with their values
/// from the model file: appended to every `report.md`.
pub fn assumptions(model: &windmpc_model::Model) -> String {
    let s = &model.simulator;
    let p = &model.pitot;
    let ema_delay = (1.0 - p.ema_alpha) / p.ema_alpha / p.sample_rate;
    format!(
        "\n## Assumptions (not from the paper)\n\n\
         Every number below is read from the model file (`[simulator]`, `[pitot]`) or named in code; none is set per \
         scenario, boom or controller.\n\n\
         - Plant (`--physics paper`): the S500's inertia without boom {:?} kg m^2, arm {} m, motor lag {} s, {} N per \
           motor at full command (hover at about 0.58), yaw torque {} m per newton; RK4 at {} Hz; aerodynamics eq. (2) \
           alone, the MPC's own drag model (Cd A = {} m^2 at the centre of mass). The counterweight that removes the \
           boom's centre-of-mass shift is massless (`--com-shift` leaves the shift in).\n\
         - Plant (`--physics full`, the default; `sim::plant` and `[simulator.aero]`): per rotor its H-force \
           ({} N per rad/s per m/s, Gazebo's x500), induced inflow ({}) and translational lift ({} N/(m/s)^2, RotorPy's \
           Hummingbird scaled by R^3 and R^2), flap-back hub moment ({}), the rotor plane {} m above the centre of mass; \
           body drag Cd A {:?} m^2 along body x, y, z; cross-flow drag on a {} m boom tube (Cd {}); rotor-speed motors \
           (k_f {} N/(rad/s)^2, {}-{} rad/s, spin-up {} s, spin-down {} s, PX4's gz_x500 command map, THR_MDL_FAC {}); \
           the rotors' flow at the probe (a vortex-cylinder sink drawing air along the boom, the skewed wake, \
           blade-passage pulsation); the physical fan jet (`sim::wind_field::fan`); PX4's gyro low-pass at {} Hz; \
           estimate and link jitter ({} s, {} s); a spread of mass, drag, rotor coefficients and motor time constants \
           ({}, {}, {}, {} one sigma) drawn per seed.\n\
         - The MPC's model: {}\n\
         - PX4: the default rate PID (P {:?}, I {:?}, D {:?}) at {} Hz (exact gyro at `paper`), a {} Hz low-pass on the \
           D term, a quad-X mixer with roll/pitch kept before collective thrust; the position-mode baseline's \
           hover thrust is the true one (its estimator converged); the MPC's command reaches the rate loop {} s late.\n\
         - Pitot: read at {} Hz (so the EMA with alpha = {} delays the signal by {:.2} s: at 4 m/s that is {:.0} % \
           of a 1 m boom's 0.25 s preview), {} Pa rms of noise, 14-bit DLVR counts; the true probe's Cp is the model \
           file's `[simulator.probe]` (the paper's Fig. 2 to {} deg, an assumed fall-off to 0 at 90 deg beyond); at `paper` the rotor downwash at the tip \
           by momentum theory, fading over {} m beyond the rotor disks' front edge, +-30 % fluctuation.\n\
         - Estimates: indoor (motion capture) {} m / {} m/s / {} rad rms, {} s late; outdoor (GPS + EKF2) {} m white \
           plus a {} m wander of {} s, {} m/s, {} rad, {} s late.\n\
         - Wind: IEC 61400-1 class A at 2 m height as the hub height (`sim::wind_field::iec`), uniform across y and \
           z, Kristensen's eddy-lifetime evolution by default; the fan gust's ramp, jet and spread are \
           `FanGustConfig`'s documented defaults (`FanGustConfig::step` at `paper`).\n\
         - A run is lost when the vehicle leaves a box of +-3 m about the reference on any axis or tilts beyond \
           60 deg; lost runs are counted and excluded from the means.\n",
        s.inertia_drone,
        s.arm_length,
        s.motor_time_constant,
        s.motor_thrust_max,
        s.motor_torque_coefficient,
        s.physics_rate,
        model.drag_area(),
        s.aero.rotor_drag_coefficient,
        s.aero.inflow_coefficient,
        s.aero.translational_lift_coefficient,
        s.aero.flapping_coefficient,
        s.aero.hub_height,
        s.aero.body_drag_area,
        s.aero.boom_diameter,
        s.aero.boom_drag_coefficient,
        s.aero.thrust_coefficient,
        s.aero.rotor_speed_min,
        s.aero.rotor_speed_max,
        s.aero.time_constant_up,
        s.aero.time_constant_down,
        s.aero.thrust_model_factor,
        s.sensing.gyro_cutoff,
        s.sensing.estimate_jitter,
        s.sensing.link_jitter,
        s.sensing.spread_mass,
        s.sensing.spread_drag,
        s.sensing.spread_thrust,
        s.sensing.spread_motor_time,
        mpc_models(model),
        s.rate_control.p,
        s.rate_control.i,
        s.rate_control.d,
        s.rate_control.loop_rate,
        s.rate_control.d_cutoff,
        s.command_latency,
        p.sample_rate,
        p.ema_alpha,
        ema_delay,
        100.0 * ema_delay / (model.boom.length / 4.0),
        s.pitot_noise_pa,
        s.probe.measured_to_deg,
        s.downwash_decay_length,
        s.estimate_indoor.position_noise,
        s.estimate_indoor.velocity_noise,
        s.estimate_indoor.attitude_noise,
        s.estimate_indoor.latency,
        s.estimate_outdoor.position_noise,
        s.estimate_outdoor.position_drift,
        s.estimate_outdoor.drift_time,
        s.estimate_outdoor.velocity_noise,
        s.estimate_outdoor.attitude_noise,
        s.estimate_outdoor.latency,
    )
}
