//! `windmpc fly` against the real PX4 SITL, our plant behind it as PX4's simulator.
//!
//! Needs a PX4 SITL build in `WINDMPC_PX4` (CI: the PX4 SITL v1.12 build beside the checkout) and the feature
//! `px4-sitl`: `WINDMPC_PX4=/path/to/px4-sitl cargo test --release -p windmpc --features px4-sitl
//! --test px4_sitl`. Without the variable every test fails, naming it (never a silent skip).
//! Each test boots PX4 (instance 3: its ports 4563, 14543, 18573, so a PX4 of the user's on
//! instance 0 is left alone; `WINDMPC_PX4_INSTANCE` picks another, for two suites on one machine), flies in real time and stops PX4 on every path; the tests run one
//! at a time (a lock), each a few minutes.
#![cfg(feature = "px4-sitl")]

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;
use windmpc_sim::closed_loop::{ControllerKind, RunConfig, Site};
use windmpc_sim::px4::run::{ParamOverride, Px4Setup, Session, fly_controls, with_session};
use windmpc_sim::vehicle::BoomConfig;
use windmpc_sim::wind_field::Steady;

const BIN: &str = env!("CARGO_BIN_EXE_windmpc");
/// PX4's instance number: 3 unless `WINDMPC_PX4_INSTANCE` says otherwise.
static INSTANCE: std::sync::LazyLock<u16> = std::sync::LazyLock::new(|| match std::env::var("WINDMPC_PX4_INSTANCE") {
    Ok(v) => v.parse().unwrap_or_else(|_| panic!("WINDMPC_PX4_INSTANCE={v:?} is not an instance number (0-9)")),
    Err(_) => 3,
});

/// One PX4 at a time.
static PX4: Mutex<()> = Mutex::new(());

fn install() -> windmpc_sim::px4::Px4Install {
    windmpc_sim::px4::Px4Install::find(None).unwrap_or_else(|e| {
        panic!("{e}\n(the PX4-SITL suite flies the real PX4: set {} to a PX4 SITL build)", windmpc_sim::px4::ENV)
    })
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("windmpc-px4-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn model() -> (windmpc_model::Model, PathBuf) {
    let path = PathBuf::from(mpc_generated::generated::MODEL_PATH);
    (windmpc_model::Model::load(&path).unwrap(), path)
}

fn setup() -> Px4Setup {
    Px4Setup {
        install: install(),
        fly: PathBuf::from(BIN),
        instance: *INSTANCE,
        speed: 1.0,
        runs: Default::default(),
        version: Default::default(),
        in_process: Default::default(),
        param_overrides: Vec::new(),
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The hover in IEC turbulence at 4 m/s, GPS, flown by PX4 with `fly`'s default config: no
/// steady offset, the preview helps, and each run ends with SIGINT handing back to Hold.
#[test]
fn gps_hover_in_turbulence_has_no_offset_the_preview_helps_and_sigint_hands_back_to_hold() {
    let _one = PX4.lock().unwrap_or_else(|e| e.into_inner());
    let _ = install();
    let out = scratch("hover");
    let o = std::process::Command::new(BIN)
        .args(["sim", "hover", "--autopilot", "px4", "--controllers", "unaware+i,aware+i", "--runs", "1"])
        .args(["--duration", "40", "--quiet", "--px4-instance", &INSTANCE.to_string(), "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "sim hover --autopilot px4 failed:\n{text}");
    println!("{text}");
    let s = summary(&out);
    assert_eq!(s["inputs"]["autopilot"]["name"], "px4", "the inputs name the autopilot");
    assert!(s["inputs"]["autopilot"]["version"].as_str().is_some_and(|v| v.starts_with("1.12")), "{}", s["inputs"]);
    let c = &s["controllers"];
    for k in ["unaware+i", "aware+i"] {
        assert_eq!(c[k]["lost"], 0, "{k} lost the vehicle: {}", c[k]);
    }
    let mean = c["aware+i"]["mean_x"].as_f64().unwrap();
    let (aware, unaware) = (c["aware+i"]["rmse_x"].as_f64().unwrap(), c["unaware+i"]["rmse_x"].as_f64().unwrap());
    // Offset-free: the steady wind leaves no offset (5 cm: a tenth of the in-process unaware's).
    assert!(mean.abs() < 0.05, "aware+i's steady offset {mean:.3} m");
    // The preview helps on the same seed.
    assert!(aware < unaware, "aware+i x RMSE {aware:.3} m not below unaware+i's {unaware:.3} m");
    for r in s["px4_runs"].as_array().unwrap() {
        assert_eq!(r["final_mode"], "AUTO.LOITER", "SIGINT hands back to Hold: {r}");
        assert!(r["failsafes"].as_array().unwrap().is_empty(), "no failsafe: {r}");
        let h = r["handover_s"].as_f64().unwrap();
        assert!(h < 3.0, "hand-over took {h:.2} s (fly's handover_timeout is 3 s): {r}");
        let ulog = r["ulog"].as_str().expect("PX4's ULog kept");
        assert!(std::fs::metadata(ulog).unwrap().len() > 100_000, "{ulog} is PX4's log of the run");
    }
}

/// A session of the vehicle behind PX4 at `site`, taken off to Hold.
fn session<T>(name: &str, site: Site, script: impl FnOnce(&mut Session) -> anyhow::Result<T>) -> T {
    session_with(name, site, Vec::new(), true, script)
}

/// A session with PX4 parameters overridden, taken off to Hold or left on the ground.
fn session_with<T>(
    name: &str,
    site: Site,
    overrides: Vec<(&'static str, ParamOverride)>,
    take_off: bool,
    script: impl FnOnce(&mut Session) -> anyhow::Result<T>,
) -> T {
    let _one = PX4.lock().unwrap_or_else(|e| e.into_inner());
    let (model, path) = model();
    let mut setup = setup();
    setup.param_overrides = overrides;
    let calm = Steady { velocity: [-4.0, 0.0, 0.0] };
    let mut cfg = RunConfig::new(ControllerKind::AwareI, BoomConfig::from_model(&model), 10.0, 7, site);
    cfg.settle = 0.0;
    let dir = scratch(name);
    let (value, report, ulog) = with_session(&model, &path, &setup, &calm, &cfg, &dir, false, |s| {
        if take_off {
            s.take_off()?;
        }
        script(s)
    })
    .unwrap_or_else(|e| panic!("{name}: {e:#}"));
    println!("{name}: bridge {report:?}, ULog {ulog:?}");
    assert!(report.steps > 0 && report.cpu_per_sim_second().is_finite());
    value
}

/// Indoors (motion capture, no GPS): fly's hand-over ends in a mode PX4 grants there with no
/// failsafe; then a state loss (the motion capture stops) makes fly hand over.
#[test]
fn indoors_the_hand_over_is_granted_and_a_state_loss_hands_over() {
    session("indoor", Site::Indoor, |s| {
        let controls = fly_controls(ControllerKind::AwareI).unwrap();
        let mut fly = s.start_fly("fly-sigint", Site::Indoor, controls, "")?;
        s.wait_offboard(&mut fly, Duration::from_secs(30))?;
        let texts = s.gcs.view().statustexts.len();
        let t = s.now();
        assert!(s.fly_until(t + 8.0, Some(&mut fly))?.is_none(), "fly lost OFFBOARD; it said:\n{}", fly.said(10));
        s.stop_fly(&mut fly)?;
        let (mode, armed) = s.gcs.mode().unwrap();
        assert!(armed && !mode.is_offboard(), "after SIGINT: {} armed {armed}", mode.name());
        // PX4 v1.12 has no global position without GPS (it keeps no EKF origin from a ground
        // station), so it refuses Hold, and fly's `auto` hand-over asks for Position next.
        assert_eq!(mode.name(), "POSCTL", "indoors PX4 grants Position mode, not Hold");
        assert!(s.failsafes_since(texts).is_empty(), "no failsafe: {:?}", s.failsafes_since(texts));

        let mut fly = s.start_fly("fly-state-loss", Site::Indoor, controls, "")?;
        s.wait_offboard(&mut fly, Duration::from_secs(30))?;
        let t = s.now();
        assert!(s.fly_until(t + 4.0, Some(&mut fly))?.is_none(), "fly lost OFFBOARD; it said:\n{}", fly.said(10));
        s.set_positioning(false);
        let t = s.now();
        let left = s.fly_until(t + 15.0, Some(&mut fly))?;
        let (t_left, mode) = left.unwrap_or_else(|| {
            panic!(
                "15 s after the motion capture stopped fly still flies OFFBOARD (EKF2 position variance {:?}); it said:\n{}",
                s.gcs.view().position_variance,
                fly.said(10)
            )
        });
        println!("state loss: PX4 left OFFBOARD for {mode} {:.2} s after the motion capture stopped", t_left - t);
        s.stop_fly(&mut fly)?;
        Ok(())
    });
}

/// The pitot from SCALED_PRESSURE (the PX4 SITL build CI flies sends it) and from HIGHRES_IMU (what stock v1.12
/// sends, in Pa): both read the same probe, and `auto` says which it chose.
#[test]
fn the_pitot_reads_the_same_wind_from_scaled_pressure_and_highres_imu() {
    let read = |s: &mut Session, name: &str, extra: &str| -> anyhow::Result<(f64, String)> {
        let controls = fly_controls(ControllerKind::AwareI).unwrap();
        let mut fly = s.start_fly(name, Site::Simulation, controls, extra)?;
        s.wait_offboard(&mut fly, Duration::from_secs(30))?;
        let t = s.now();
        s.fly_until(t + 5.0, Some(&mut fly))?;
        s.stop_fly(&mut fly)?;
        let said = std::fs::read_to_string(&fly.out)?;
        // The median filtered wind of the log's OFFBOARD rows.
        let log = std::fs::read_to_string(&fly.log)?;
        let mut lines = log.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let (phase, w) = (
            header.iter().position(|h| *h == "phase").unwrap(),
            header.iter().position(|h| *h == "pitot_filtered").unwrap(),
        );
        let mut v: Vec<f64> = lines
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|c| c[phase] == "offboard")
            .filter_map(|c| c[w].parse().ok())
            .filter(|x: &f64| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        anyhow::ensure!(!v.is_empty(), "no pitot in {name}'s log; fly said:\n{said}");
        Ok((v[v.len() / 2], said))
    };
    let (scaled, highres, auto) = session("pitot", Site::Simulation, |s| {
        let scaled = read(s, "fly-scaled", "\n[telemetry]\npitot = \"scaled_pressure\"\n")?;
        let highres = read(s, "fly-highres", "\n[telemetry]\npitot = \"highres_imu\"\n")?;
        let auto = read(s, "fly-auto", "")?;
        Ok((scaled, highres, auto))
    });
    println!(
        "median filtered wind: scaled_pressure {:.2} m/s, highres_imu {:.2} m/s, auto {:.2} m/s",
        scaled.0, highres.0, auto.0
    );
    // The 4 m/s steady wind (the probe reads it through its calibration and the rotors' flow).
    for (name, w) in [("scaled_pressure", scaled.0), ("highres_imu", highres.0), ("auto", auto.0)] {
        assert!((w - 4.0).abs() < 0.6, "{name}: {w:.2} m/s for a 4 m/s wind");
    }
    assert!(
        (scaled.0 - highres.0).abs() < 0.3,
        "the two messages carry one probe: {:.2} vs {:.2}",
        scaled.0,
        highres.0
    );
    assert!(highres.1.contains("HIGHRES_IMU.diff_pressure"), "highres_imu said:\n{}", highres.1);
    assert!(auto.1.contains("pitot: reading SCALED_PRESSURE"), "auto says what it chose:\n{}", auto.1);
}

/// Messages per second on an onboard link, by name, heard for `seconds` on `url` (what the
/// vehicle streams to a companion that asked for nothing).
fn streams(url: &str, seconds: f64) -> std::collections::BTreeMap<String, f64> {
    use mavlink::Message;
    use windmpc_runtime::mavlink::link::{Accept, Link, LinkOptions};
    let counts = std::sync::Arc::new(Mutex::new(std::collections::BTreeMap::<String, f64>::new()));
    let c = std::sync::Arc::clone(&counts);
    let opts = LinkOptions { url: url.into(), own: (1, 191), accept: Accept::Any, signing: None };
    let link = Link::open(&opts, std::time::Instant::now(), move |h, m, _t| {
        if let Ok(mut c) = c.lock() {
            // Heartbeats by sender: PX4 relays other components' too.
            let name = match &m {
                mavlink::dialects::common::MavMessage::HEARTBEAT(b) => {
                    format!("HEARTBEAT {}.{} {:?}", h.system_id, h.component_id, b.mavtype)
                }
                _ => m.message_name().to_string(),
            };
            *c.entry(name).or_default() += 1.0;
        }
    })
    .unwrap();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    drop(link);
    counts.lock().unwrap().iter().map(|(k, v)| (k.clone(), v / seconds)).collect()
}

/// Our `windmpc sitl` against the real PX4 on the onboard link, side by side: what each
/// streams unasked, in Hold, and how PX4 answers the pitot's interval request. Written to
/// `target/px4-vs-sitl.txt` (the table of docs/src/fly/sitl-model.md comes from it); what fly needs is asserted.
#[test]
fn our_sitl_streams_what_px4_sitl_streams_to_a_companion() {
    let port = 14540 + *INSTANCE;
    let px4 = session("streams", Site::Simulation, |s| {
        let _ = s;
        Ok(streams(&format!("udpin:127.0.0.1:{port}"), 10.0))
    });
    let mut sitl = std::process::Command::new(BIN)
        .args(["sitl", "--mavlink", &format!("udpout:127.0.0.1:{}", port + 10), "--duration", "14"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let ours = streams(&format!("udpin:127.0.0.1:{}", port + 10), 10.0);
    let _ = sitl.kill();
    let _ = sitl.wait();
    let names: std::collections::BTreeSet<&String> = px4.keys().chain(ours.keys()).collect();
    let mut table = format!("{:<28} {:>10} {:>12}\n", "message (unasked, Hold)", "PX4 SITL Hz", "our sitl Hz");
    for n in &names {
        let f = |m: &std::collections::BTreeMap<String, f64>| m.get(*n).map_or("-".to_string(), |v| format!("{v:.1}"));
        table += &format!("{n:<28} {:>10} {:>12}\n", f(&px4), f(&ours));
    }
    println!("{table}");
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/px4-vs-sitl.txt");
    let _ = std::fs::write(&target, &table);
    // What fly flies on, from both: the autopilot's heartbeat at 1 Hz, the state it asks for
    // (ODOMETRY comes only when asked, on both), the landed state.
    for (who, m) in [("PX4 SITL", &px4), ("our sitl", &ours)] {
        let hz = |n: &str| m.get(n).copied().unwrap_or(0.0);
        let autopilot: f64 = m
            .iter()
            .filter(|(k, _)| k.starts_with("HEARTBEAT") && k.ends_with("MAV_TYPE_QUADROTOR"))
            .map(|(_, v)| v)
            .sum();
        assert!((0.7..1.5).contains(&autopilot), "{who}: the autopilot's HEARTBEAT at {autopilot:.1} Hz\n{table}");
        assert!(hz("ATTITUDE_QUATERNION") > 10.0 && hz("LOCAL_POSITION_NED") > 10.0, "{who}\n{table}");
        assert_eq!(hz("ODOMETRY"), 0.0, "{who}: ODOMETRY unasked\n{table}");
        assert!(hz("EXTENDED_SYS_STATE") > 0.5, "{who}: EXTENDED_SYS_STATE\n{table}");
        // The takeover rule, the estimate's gate and the hover measurement read these.
        assert!(hz("ATTITUDE_TARGET") > 5.0, "{who}: ATTITUDE_TARGET\n{table}");
        assert!(hz("ESTIMATOR_STATUS") > 0.5, "{who}: ESTIMATOR_STATUS\n{table}");
        // PX4 streams HIGHRES_IMU (the pitot's fallback) unasked at 50 Hz; our sitl does too.
        assert!(hz("HIGHRES_IMU") > 40.0, "{who}: HIGHRES_IMU\n{table}");
    }
}

/// The pre-flight check against the real PX4's parameters (the vehicle of the default model,
/// on the ground): `fly --strict` prints it, with no warning, and QGroundControl's link sees
/// its result as fly's STATUSTEXT (PX4 forwards it); with COM_OBL_RC_ACT set to 6 (terminate)
/// from the ground station, `--strict` refuses: exit 4, the warning named.
#[test]
fn the_preflight_check_passes_px4s_parameters_and_strict_refuses_a_terminating_offboard_loss() {
    let _one = PX4.lock().unwrap_or_else(|e| e.into_inner());
    let (model, path) = model();
    let setup = setup();
    let calm = Steady { velocity: [0.0, 0.0, 0.0] };
    let mut cfg = RunConfig::new(ControllerKind::AwareI, BoomConfig::from_model(&model), 10.0, 7, Site::Simulation);
    cfg.settle = 0.0;
    let dir = scratch("preflight");
    let port = 14540 + u32::from(*INSTANCE);
    let fly = |dir: &Path, name: &str, duration: &str| {
        let o = std::process::Command::new(BIN)
            .args(["fly", "--strict", "--connect", &format!("udpin:127.0.0.1:{port}"), "--duration", duration])
            .arg("--log")
            .arg(dir.join(format!("{name}.csv")))
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).to_string())
    };
    let ((pass, refused, texts), _, _) = with_session(&model, &path, &setup, &calm, &cfg, &dir, false, |s| {
        let pass = fly(&s.dir, "fly-pass", "9");
        let texts: Vec<String> = s.gcs.view().forwarded_statustexts.iter().map(|(_, _, _, t)| t.clone()).collect();
        s.gcs.set_param("COM_OBL_RC_ACT", 6.0, true, 3)?;
        let refused = fly(&s.dir, "fly-refused", "30");
        Ok((pass, refused, texts))
    })
    .unwrap_or_else(|e| panic!("preflight: {e:#}"));
    println!("fly --strict on PX4's parameters:\n{}", pass.1);
    assert_eq!(pass.0, Some(0), "{}", pass.1);
    assert!(pass.1.contains("pre-flight check of PX4's parameters: 0 warnings"), "{}", pass.1);
    assert!(!pass.1.contains("pre-flight: WARNING"), "{}", pass.1);
    assert!(pass.1.contains("pitot zero offset 0.001 Pa (PX4's SENS_DPRES_OFF)"), "{}", pass.1);
    // Every text fly sent reached QGroundControl's link (PX4 v1.12 forwards one message per
    // loop of that link's instance: fly sends at most one it forwards per tick).
    for start in [
        "windmpc: hover throttle",
        "windmpc: pre-flight check: 0 warnings",
        "windmpc: pitot zero",
        "windmpc: not in the air",
    ] {
        assert!(texts.iter().any(|t| t.starts_with(start)), "QGroundControl's link lacks `{start}`: {texts:?}");
    }
    let sent: usize =
        pass.1.split("ground station texts ").nth(1).and_then(|r| r.split(' ').next()?.parse().ok()).unwrap_or(0);
    assert_eq!(texts.len(), sent, "fly sent {sent} texts, QGroundControl's link got {texts:?}\n{}", pass.1);
    println!("fly --strict with COM_OBL_RC_ACT = 6:\n{}", refused.1);
    assert_eq!(refused.0, Some(4), "{}", refused.1);
    assert!(refused.1.contains("pre-flight: WARNING COM_OBL_RC_ACT = 6"), "{}", refused.1);
}
/// fly's flight log as (t, phase, z - ref_pz) rows.
fn height_errors(log: &Path) -> Vec<(f64, String, f64)> {
    let text = std::fs::read_to_string(log).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (t, phase, pz, rz) = (col("t"), col("phase"), col("pz"), col("ref_pz"));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter_map(|c| {
            let num = |i: usize| c.get(i).and_then(|v| v.parse::<f64>().ok());
            Some((num(t)?, c[phase].to_string(), num(pz)? - num(rz)?))
        })
        .collect()
}

/// Armed on the ground in Hold, fly never takes the vehicle (PX4's EXTENDED_SYS_STATE says it
/// is on the ground) and says why; PX4's takeoff is not taken either; in Hold at the hover
/// point it is, after measuring PX4's hover thrust.
#[test]
fn fly_never_takes_a_landed_vehicle_and_takes_it_in_hold_after_the_takeoff() {
    session_with("landed", Site::Simulation, Vec::new(), false, |s| {
        let deadline = std::time::Instant::now() + Duration::from_secs(90);
        s.request_mode(windmpc_runtime::mavlink::px4::Px4Mode::HOLD, deadline)?;
        s.arm(deadline)?;
        let controls = fly_controls(ControllerKind::AwareI).unwrap();
        let mut fly = s.start_fly("fly-ground", Site::Simulation, controls, "")?;
        let t = s.now();
        // 6 s armed on the ground (PX4 disarms after COM_DISARM_PRFLT, 10 s).
        s.fly_until(t + 6.0, None)?;
        let (mode, armed) = s.gcs.mode().unwrap();
        let said = std::fs::read_to_string(&fly.out)?;
        assert!(
            !mode.is_offboard(),
            "fly took the vehicle on the ground ({} armed {armed}); it said:\n{said}",
            mode.name()
        );
        assert!(said.contains("on the ground: not taking it"), "fly says why it waits:\n{said}");
        let t_takeoff = s.now();
        s.take_off()?;
        s.wait_offboard(&mut fly, Duration::from_secs(30))?;
        let t_in = s.now();
        let said = std::fs::read_to_string(&fly.out)?;
        println!("landed: takeoff at {t_takeoff:.1} s, OFFBOARD at {t_in:.1} s; fly said:\n{said}");
        assert!(said.contains("hover thrust") && said.contains("measured in PX4's hold"), "{said}");
        let modes: Vec<String> = s.gcs.view().modes.iter().map(|(_, m)| m.name().to_string()).collect();
        let first_offboard = modes.iter().position(|m| m == "OFFBOARD").unwrap();
        assert_eq!(modes[first_offboard - 1], "AUTO.LOITER", "taken over from Hold, not the takeoff: {modes:?}");
        let t = s.now();
        assert!(s.fly_until(t + 4.0, Some(&mut fly))?.is_none(), "fly lost OFFBOARD; it said:\n{}", fly.said(10));
        s.stop_fly(&mut fly)?;
        Ok(())
    });
}

/// MPC_THR_HOVER 30 % below the vehicle's hover thrust (PX4's own hover learns the right one,
/// MPC_USE_HTE): fly measures PX4's hover from ATTITUDE_TARGET, says the disagreement, and holds
/// its height; with the measurement off it flies MPC_THR_HOVER (the figure before). Then the GPS
/// stops: EKF2's flags (ESTIMATOR_STATUS) reject the estimate and fly hands the vehicle over.
#[test]
fn with_mpc_thr_hover_30_percent_off_the_hover_keeps_its_height_and_a_gps_loss_hands_over() {
    let overrides = vec![("MPC_THR_HOVER", ParamOverride::Scale(0.7))];
    let (measured, configured) = session_with("hover-thrust", Site::Simulation, overrides, true, |s| {
        let controls = fly_controls(ControllerKind::AwareI).unwrap();
        let fly_height = |s: &mut Session, name: &str, extra: &str| -> anyhow::Result<(f64, String, FlyChildKeep)> {
            let mut fly = s.start_fly(name, Site::Simulation, controls, extra)?;
            s.wait_offboard(&mut fly, Duration::from_secs(30))?;
            let t = s.now();
            anyhow::ensure!(s.fly_until(t + 20.0, Some(&mut fly))?.is_none(), "fly lost OFFBOARD:\n{}", fly.said(10));
            let rows = height_errors(&fly.log);
            let t_in = rows.iter().find(|r| r.1 == "offboard").map(|r| r.0).unwrap();
            let window: Vec<f64> =
                rows.iter().filter(|r| r.1 == "offboard" && r.0 >= t_in + 8.0).map(|r| r.2).collect();
            anyhow::ensure!(window.len() > 100, "{} rows in the window", window.len());
            let mean = window.iter().sum::<f64>() / window.len() as f64;
            Ok((mean, std::fs::read_to_string(&fly.out)?, FlyChildKeep(fly)))
        };
        let (before, _, mut f) = fly_height(s, "fly-param", "\n[thrust]\nmeasure_hover = false\n")?;
        s.stop_fly(&mut f.0)?;
        // The covariance gate off (max_position_std = 0): v1.12's EKF2 keeps its GPS flags for
        // 10 s after the last GPS sample (it dead-reckons meanwhile, "GPS data stopped" after),
        // and the covariance gate would hand over first (about 6 s in); here the flags must.
        let (after, said, mut f) = fly_height(s, "fly-measured", "\n[telemetry]\nmax_position_std = 0.0\n")?;
        println!(
            "mean z error (z - ref, NED, + is low) over 12 s: MPC_THR_HOVER flown {before:.3} m, measured flown {after:.3} m"
        );
        assert!(said.contains("WARNING: MPC_THR_HOVER is 30 % off"), "the disagreement is said at start:\n{said}");
        // ... and in the flight log, every row after the measurement.
        let log = std::fs::read_to_string(&f.0.log)?;
        let header: Vec<&str> = log.lines().next().unwrap().split(',').collect();
        let (h, d) = (
            header.iter().position(|c| *c == "hover_thrust").unwrap(),
            header.iter().position(|c| *c == "hover_disagreement").unwrap(),
        );
        let last: Vec<&str> = log.lines().last().unwrap().split(',').collect();
        let (flown, off) = (last[h].parse::<f64>()?, last[d].parse::<f64>()?);
        println!("flight log: hover_thrust {flown:.3}, hover_disagreement {off:.3}");
        assert!((off - 0.3).abs() < 0.03 && flown > 0.6, "hover_thrust {flown}, hover_disagreement {off}");
        // The GPS stops: EKF2 loses its horizontal aiding; fly hands over.
        s.set_positioning(false);
        let t = s.now();
        let left = s.fly_until(t + 25.0, Some(&mut f.0))?;
        let (t_left, mode) =
            left.unwrap_or_else(|| panic!("25 s after the GPS stopped fly still flies; it said:\n{}", f.0.said(10)));
        println!("GPS loss: PX4 left OFFBOARD for {mode} {:.2} s after the GPS stopped", t_left - t);
        s.stop_fly(&mut f.0)?;
        let said = std::fs::read_to_string(&f.0.out)?;
        let bad =
            said.split("EKF2 flags bad ").nth(1).and_then(|r| r.split(',').next()).and_then(|n| n.parse::<u64>().ok());
        assert!(bad.is_some_and(|n| n > 0), "EKF2's flags rejected the estimate; fly said:\n{said}");
        Ok((after, before))
    });
    // Today's fly (MPC_THR_HOVER flown) hangs 0.25 m low; the measured hover keeps it within 8 cm.
    assert!(measured.abs() < 0.08, "mean z error {measured:.3} m with the measured hover thrust");
    assert!(
        measured.abs() < configured.abs(),
        "measured {measured:.3} m not better than MPC_THR_HOVER's {configured:.3} m"
    );
}

/// Keeps a fly child (killed if the test ends while it runs) across closures.
struct FlyChildKeep(windmpc_sim::px4::run::FlyChild);
