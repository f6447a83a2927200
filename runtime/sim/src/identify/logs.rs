//! The flight logs `windmpc identify` reads, each into one [`Flight`].
//!
//! | log | recognised by | state | thrust | wind at the vehicle |
//! | --- | --- | --- | --- | --- |
//! | `fly`'s CSV | its header ([`windmpc_runtime::mavlink::flight::log::HEADER`]'s `px`, `thrust_norm`) | the estimate (`px..psi`, velocity included) | `thrust_norm` on rows with `sent` = 1, armed | `pitot_filtered` `tau` earlier |
//! | the simulator's trace | its header ([`crate::closed_loop::TraceRow::HEADER`]) | `x, y, z` (velocity by differences), `phi, theta, psi` | `thrust` | `wind_filtered` `tau` earlier |
//! | PX4's ULog | its magic bytes `ULog` | `vehicle_local_position` (its rate sets the samples), `vehicle_attitude` | `vehicle_thrust_setpoint.xyz[2]` (negated), else `actuator_controls_0.control[3]` | `differential_pressure` as a signed airspeed (no pipeline delay); none logged: still air |
//!
//! Rows without a finite state, thrust or wind are dropped; a ULog's samples count only while
//! armed and not landed (`actuator_armed`, `vehicle_land_detected` where logged).
use crate::csv_table::CsvTable;
use std::path::{Path, PathBuf};

/// Which reader read a log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogKind {
    /// `windmpc fly`'s CSV flight log.
    Fly,
    /// A trace of `windmpc sim`.
    SimTrace,
    /// A PX4 ULog.
    Ulog,
}

impl LogKind {
    /// The kind's name in the output.
    pub fn name(self) -> &'static str {
        match self {
            LogKind::Fly => "fly",
            LogKind::SimTrace => "sim trace",
            LogKind::Ulog => "ulog",
        }
    }
}

/// One instant of a flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// s.
    pub t: f64,
    /// m, NED.
    pub position: [f64; 3],
    /// m/s, NED (`None`: the log has none; differences of the position are used).
    pub velocity: Option<[f64; 3]>,
    /// rad, ZYX Euler angles.
    pub euler: [f64; 3],
    /// The normalized collective thrust command (0..1).
    pub thrust: f64,
    /// m/s, the headwind at the vehicle as the pipeline read it (positive into the probe).
    pub wind: f64,
}

/// One log.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// The file read.
    pub path: PathBuf,
    /// What kind of log it is.
    pub kind: LogKind,
    /// In time order, at least 2 s apart from none (see [`read_log`]).
    pub samples: Vec<Sample>,
    /// What the reader assumed (printed with the fit).
    pub notes: Vec<String>,
}

/// Reads a log of any of the three kinds. Errors name the file and what is missing.
pub fn read_log(path: &Path, air_density: f64) -> anyhow::Result<Flight> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let flight = if bytes.starts_with(b"ULog") {
        ulog::read(path, &bytes, air_density)?
    } else {
        let text = String::from_utf8(bytes).map_err(|_| {
            anyhow::anyhow!("{}: neither a ULog nor a text CSV (fly's log or a sim trace)", path.display())
        })?;
        read_csv(path, &text)?
    };
    anyhow::ensure!(
        flight.samples.len() >= 10,
        "{}: {} usable samples ({} log); at least 10 are needed",
        path.display(),
        flight.samples.len(),
        flight.kind.name()
    );
    Ok(flight)
}

/// The value at `t` of a series sampled at `ts` (linear between samples, held beyond the ends).
pub(crate) fn interp(ts: &[f64], vs: &[f64], t: f64) -> f64 {
    if ts.is_empty() {
        return f64::NAN;
    }
    let i = ts.partition_point(|&x| x <= t);
    if i == 0 {
        return vs[0];
    }
    if i == ts.len() {
        return vs[ts.len() - 1];
    }
    let (t0, t1) = (ts[i - 1], ts[i]);
    let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    vs[i - 1] + f * (vs[i] - vs[i - 1])
}

fn read_csv(path: &Path, text: &str) -> anyhow::Result<Flight> {
    let table = CsvTable::parse(path, text)?;
    let has = |name: &str| table.optional(name).is_some();
    let kind = if has("thrust_norm") && has("px") {
        LogKind::Fly
    } else if has("wind_filtered") && has("thrust") {
        LogKind::SimTrace
    } else {
        anyhow::bail!(
            "{}: a CSV that is neither fly's flight log (no `px`, `thrust_norm`) nor a sim trace (no `thrust`, `wind_filtered`)",
            path.display()
        );
    };
    let need = |name: &str| table.column(name);
    let (pos, vel, eul, thrust, wind, tau) = match kind {
        LogKind::Fly => (
            [need("px")?, need("py")?, need("pz")?],
            Some([need("vx")?, need("vy")?, need("vz")?]),
            [need("phi")?, need("theta")?, need("psi")?],
            need("thrust_norm")?,
            need("pitot_filtered")?,
            need("tau")?,
        ),
        _ => (
            [need("x")?, need("y")?, need("z")?],
            None,
            [need("phi")?, need("theta")?, need("psi")?],
            need("thrust")?,
            need("wind_filtered")?,
            need("tau")?,
        ),
    };
    let t_col = need("t")?;
    let (sent, armed) = (table.optional("sent"), table.optional("armed"));
    let mut rows = Vec::new();
    let (mut wt, mut wv) = (Vec::new(), Vec::new());
    for row in table.rows() {
        let num = |i: usize| row.num(i);
        let flag = |i: Option<usize>| i.is_none_or(|i| row.flag(i));
        let t = num(t_col);
        anyhow::ensure!(t.is_finite(), "{}: row {}: `t` is not a number", path.display(), row.line);
        let w = num(wind);
        if w.is_finite() {
            wt.push(t);
            wv.push(w);
        }
        if !flag(sent) || !flag(armed) {
            continue;
        }
        rows.push((t, pos.map(num), vel.map(|v| v.map(num)), eul.map(num), num(thrust), num(tau)));
    }
    let mut samples = Vec::with_capacity(rows.len());
    for (t, position, velocity, euler, s, tau) in rows {
        let tau = if tau.is_finite() { tau } else { 0.0 };
        let wind = interp(&wt, &wv, t - tau);
        let finite = position.iter().chain(&euler).all(|v| v.is_finite())
            && velocity.is_none_or(|v| v.iter().all(|x| x.is_finite()))
            && s.is_finite()
            && wind.is_finite();
        if finite && samples.last().is_none_or(|p: &Sample| t > p.t) {
            samples.push(Sample { t, position, velocity, euler, thrust: s, wind });
        }
    }
    let notes = vec![format!("wind at the vehicle: the pipeline's filtered reading `tau` earlier ({})", kind.name())];
    Ok(Flight { path: path.to_path_buf(), kind, samples, notes })
}

pub mod ulog {
    //! PX4's ULog through `yule_log` (a streaming parser of every ULog message type).
    use super::{Flight, LogKind, Sample, interp};
    use std::collections::HashMap;
    use std::path::Path;
    use yule_log::builder::ULogParserBuilder;
    use yule_log::model::inst::{FieldValue, Format};
    use yule_log::model::msg::UlogMessage;

    const TOPICS: [&str; 7] = [
        "vehicle_local_position",
        "vehicle_attitude",
        "vehicle_thrust_setpoint",
        "actuator_controls_0",
        "differential_pressure",
        "actuator_armed",
        "vehicle_land_detected",
    ];

    fn scalar(v: &FieldValue) -> Option<f64> {
        Some(match *v {
            FieldValue::ScalarF32(x) => f64::from(x),
            FieldValue::ScalarF64(x) => x,
            FieldValue::ScalarU8(x) => f64::from(x),
            FieldValue::ScalarBool(x) => f64::from(u8::from(x)),
            FieldValue::ScalarI32(x) => f64::from(x),
            FieldValue::ScalarU32(x) => f64::from(x),
            FieldValue::ScalarU64(x) => x as f64,
            _ => return None,
        })
    }

    fn field(f: &Format, name: &str) -> Option<f64> {
        f.fields.iter().find(|x| &*x.name == name).and_then(|x| scalar(&x.value))
    }

    fn element(f: &Format, name: &str, i: usize) -> Option<f64> {
        let v = &f.fields.iter().find(|x| &*x.name == name)?.value;
        match v {
            FieldValue::ArrayF32(a) => a.get(i).map(|&x| f64::from(x)),
            FieldValue::ArrayF64(a) => a.get(i).copied(),
            _ => None,
        }
    }

    /// `(t, values)` of one topic's first instance.
    #[derive(Default)]
    struct Series {
        t: Vec<f64>,
        v: Vec<Vec<f64>>,
    }

    impl Series {
        fn column(&self, k: usize) -> Vec<f64> {
            self.v.iter().map(|r| r[k]).collect()
        }
        fn held(&self, k: usize, t: f64) -> Option<f64> {
            let i = self.t.partition_point(|&x| x <= t);
            (i > 0).then(|| self.v[i - 1][k])
        }
    }

    /// Reads a ULog's samples (`bytes`, named `path` in errors).
    ///
    /// # Errors
    ///
    /// A file that is not a ULog, or lacks the topics the fit needs.
    pub fn read(path: &Path, bytes: &[u8], air_density: f64) -> anyhow::Result<Flight> {
        let parser = ULogParserBuilder::new(bytes)
            .set_subscription_allow_list(TOPICS)
            .build()
            .map_err(|e| anyhow::anyhow!("{}: not a readable ULog: {e}", path.display()))?;
        let mut series: HashMap<String, Series> = HashMap::new();
        for msg in parser {
            let msg = msg.map_err(|e| anyhow::anyhow!("{}: ULog: {e}", path.display()))?;
            let UlogMessage::LoggedData(d) = msg else { continue };
            let f = &d.data;
            if f.multi_id_index.is_some_and(|i| i != 0) {
                continue;
            }
            let t = d.timestamp as f64 * 1e-6;
            let row: Option<Vec<f64>> = match &*f.name {
                "vehicle_local_position" => ["x", "y", "z", "vx", "vy", "vz"].iter().map(|n| field(f, n)).collect(),
                "vehicle_attitude" => (0..4).map(|i| element(f, "q", i)).collect(),
                "vehicle_thrust_setpoint" => element(f, "xyz", 2).map(|z| vec![-z]),
                "actuator_controls_0" => element(f, "control", 3).map(|c| vec![c]),
                "differential_pressure" => field(f, "differential_pressure_pa")
                    .or_else(|| field(f, "differential_pressure_filtered_pa"))
                    .or_else(|| field(f, "differential_pressure_raw_pa"))
                    .map(|p| vec![p]),
                "actuator_armed" => field(f, "armed").map(|a| vec![a]),
                "vehicle_land_detected" => field(f, "landed").map(|a| vec![a]),
                _ => None,
            };
            if let Some(row) = row {
                let s = series.entry(f.name.to_string()).or_default();
                s.t.push(t);
                s.v.push(row);
            }
        }
        let lp = series
            .get("vehicle_local_position")
            .ok_or_else(|| anyhow::anyhow!("{}: no vehicle_local_position in the ULog", path.display()))?;
        let att = series
            .get("vehicle_attitude")
            .ok_or_else(|| anyhow::anyhow!("{}: no vehicle_attitude in the ULog", path.display()))?;
        let (thrust, thrust_topic) = match series.get("vehicle_thrust_setpoint") {
            Some(s) => (s, "vehicle_thrust_setpoint.xyz[2]"),
            None => (
                series.get("actuator_controls_0").ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: no vehicle_thrust_setpoint nor actuator_controls_0 in the ULog",
                        path.display()
                    )
                })?,
                "actuator_controls_0.control[3]",
            ),
        };
        let mut notes = vec![format!("thrust: {thrust_topic}")];
        let dp = series.get("differential_pressure");
        notes.push(match dp {
            Some(_) => "wind at the vehicle: differential_pressure as a signed airspeed, no delay".into(),
            None => "no differential_pressure logged: still air assumed".into(),
        });
        let (dp_t, dp_v) = dp.map_or((Vec::new(), Vec::new()), |s| (s.t.clone(), s.column(0)));
        let att_t = &att.t;
        let q: Vec<Vec<f64>> = (0..4).map(|k| att.column(k)).collect();
        let th = thrust.column(0);
        let armed = series.get("actuator_armed");
        let landed = series.get("vehicle_land_detected");
        let mut samples = Vec::new();
        for (i, &t) in lp.t.iter().enumerate() {
            if armed.is_some_and(|a| a.held(0, t) != Some(1.0)) || landed.is_some_and(|l| l.held(0, t) == Some(1.0)) {
                continue;
            }
            if t < att_t[0] || t < thrust.t[0] {
                continue;
            }
            let qi: [f64; 4] = std::array::from_fn(|k| interp(att_t, &q[k], t));
            let n = qi.iter().map(|x| x * x).sum::<f64>().sqrt();
            let euler = crate::plant::euler_from_quaternion(&qi.map(|x| x / n));
            let s = interp(&thrust.t, &th, t);
            let wind = if dp_t.is_empty() {
                0.0
            } else {
                let p = interp(&dp_t, &dp_v, t);
                p.signum() * (2.0 * p.abs() / air_density).sqrt()
            };
            let r = &lp.v[i];
            let sample =
                Sample { t, position: [r[0], r[1], r[2]], velocity: Some([r[3], r[4], r[5]]), euler, thrust: s, wind };
            let finite = r.iter().all(|x| x.is_finite()) && euler.iter().all(|x| x.is_finite()) && s.is_finite();
            if finite && s > 0.05 && samples.last().is_none_or(|p: &Sample| t > p.t) {
                samples.push(sample);
            }
        }
        Ok(Flight { path: path.to_path_buf(), kind: LogKind::Ulog, samples, notes })
    }
}
