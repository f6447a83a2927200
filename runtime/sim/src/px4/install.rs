//! Finding a PX4 SITL build, and running one instance of it in a working folder of its own.
//!
//! A PX4 SITL build is a folder with `bin/px4` (the `px4_sitl_default` binary) and
//! `etc/init.d-posix/rcS` (its ROMFS). Each run gets a fresh working folder, because PX4 writes
//! its parameters (`eeprom/`), its mission store (`dataman`) and its ULog (`log/DATE/TIME.ulg`)
//! into the folder it runs in. The folder also gets:
//!
//! - `bin/`: `px4` and its `px4-<module>` commands as symbolic links to the build's binary (the
//!   startup script runs `px4-param`, `px4-commander`, ...; a copied build may have lost those
//!   links), first on PX4's `PATH`;
//! - `bin/px4-rc.params`: the vehicle's parameters (`param set NAME VALUE`), which the startup
//!   script sources after the airframe's defaults (it looks the file up on `PATH`), so every
//!   module starts with them.
//!
//! PX4 runs in a process group of its own; [`Px4Process`] stops it with SIGINT (PX4 closes its
//! log), then SIGKILL after [`STOP_GRACE`], and it does so on drop too, so no PX4 outlives its run.
use anyhow::Context;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The environment variable naming a PX4 SITL build (`--px4 DIR` wins over it).
pub const ENV: &str = "WINDMPC_PX4";

/// How long PX4 gets to exit after SIGINT before it is killed.
pub const STOP_GRACE: Duration = Duration::from_secs(5);

/// The airframe PX4 SITL starts (`PX4_SIM_MODEL`): 10016 3DR Iris, mixer `quad_w`, multicopter
/// defaults. Its motor order is the plant's (front-right, rear-left, front-left, rear-right);
/// every parameter of the vehicle is then set from the model file.
pub const SIM_MODEL: &str = "iris";

/// A PX4 SITL build.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Px4Install {
    /// The build's folder.
    pub root: PathBuf,
    /// `bin/px4`.
    pub binary: PathBuf,
    /// `etc/` (PX4's ROMFS: the startup scripts, airframes, mixers).
    pub etc: PathBuf,
    /// The module commands the build has (`px4-param`, ...), linked into each working folder.
    pub commands: Vec<String>,
}

impl Px4Install {
    /// The build at `dir`, else at `$WINDMPC_PX4`; an error names the flag or the variable and
    /// what is missing.
    ///
    /// # Errors
    ///
    /// Neither is given, or the folder holds no PX4 SITL build.
    pub fn find(dir: Option<&Path>) -> anyhow::Result<Px4Install> {
        let (root, origin) = match dir {
            Some(d) => (d.to_path_buf(), format!("--px4 {}", d.display())),
            None => match std::env::var_os(ENV) {
                Some(v) if !v.is_empty() => {
                    let p = PathBuf::from(&v);
                    let o = format!("{ENV}={}", p.display());
                    (p, o)
                }
                _ => anyhow::bail!(
                    "no PX4 SITL build: give --px4 DIR or set {ENV} to a PX4 SITL build (a folder with bin/px4 and \
                     etc/init.d-posix/rcS, PX4's px4_sitl_default target)"
                ),
            },
        };
        let root = std::fs::canonicalize(&root)
            .with_context(|| format!("{origin}: the folder does not exist (it must be a PX4 SITL build)"))?;
        let binary = root.join("bin/px4");
        let etc = root.join("etc");
        anyhow::ensure!(
            binary.is_file(),
            "{origin}: {} is missing: not a PX4 SITL build (expected bin/px4 and etc/init.d-posix/rcS)",
            binary.display()
        );
        anyhow::ensure!(
            etc.join("init.d-posix/rcS").is_file(),
            "{origin}: {} is missing: not a PX4 SITL build (expected bin/px4 and etc/init.d-posix/rcS)",
            etc.join("init.d-posix/rcS").display()
        );
        anyhow::ensure!(
            etc.join("init.d-posix/airframes")
                .read_dir()
                .is_ok_and(|mut d| d
                    .any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().ends_with(&format!("_{SIM_MODEL}"))))),
            "{origin}: the build has no `{SIM_MODEL}` airframe in etc/init.d-posix/airframes"
        );
        let mut commands: Vec<String> = std::fs::read_dir(root.join("bin"))
            .with_context(|| format!("{origin}: cannot list bin/"))?
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .filter(|n| n.starts_with("px4-") && !n.ends_with(".sh"))
            .collect();
        commands.sort();
        anyhow::ensure!(
            commands.iter().any(|c| c == "px4-param"),
            "{origin}: bin/px4-param is missing: the startup script cannot set parameters"
        );
        Ok(Px4Install { root, binary, etc, commands })
    }
}

/// A parameter value for `px4-rc.params`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// An INT32 parameter.
    Int(i32),
    /// A FLOAT parameter.
    Float(f64),
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Int(v) => write!(f, "{v}"),
            // PX4's `param set` parses with strtod; six decimals would round small gains.
            ParamValue::Float(v) => write!(f, "{v:.9}"),
        }
    }
}

/// One running PX4 SITL instance.
#[derive(Debug)]
pub struct Px4Process {
    child: Option<Child>,
    /// The working folder.
    pub dir: PathBuf,
    /// `-i N`: every port is shifted by it (simulator TCP 4560 + N, onboard UDP 14540 + N, ...).
    pub instance: u16,
    /// PX4's stdout and stderr.
    pub console: PathBuf,
    started: Instant,
}

impl Px4Process {
    /// Starts instance `instance` of `install` in `dir` (created; it must be empty or absent)
    /// with `params` set after the airframe's defaults. `speed` > 1 tells PX4's startup script to
    /// scale its link-loss timeouts (`PX4_SIM_SPEED_FACTOR`).
    ///
    /// # Errors
    ///
    /// The folder is not empty or cannot be written, or PX4 cannot be started.
    pub fn start(
        install: &Px4Install,
        dir: &Path,
        instance: u16,
        params: &[(&str, ParamValue)],
        speed: f64,
    ) -> anyhow::Result<Px4Process> {
        if dir.exists() {
            anyhow::ensure!(
                dir.read_dir().with_context(|| format!("{}: cannot list", dir.display()))?.next().is_none(),
                "{}: PX4's working folder must be empty (PX4 would load the parameters and mission of an \
                 earlier run)",
                dir.display()
            );
        }
        let bin = dir.join("bin");
        std::fs::create_dir_all(&bin).with_context(|| format!("{}: cannot create", bin.display()))?;
        std::os::unix::fs::symlink(&install.binary, bin.join("px4"))
            .with_context(|| format!("{}: cannot link px4", bin.display()))?;
        for c in &install.commands {
            std::os::unix::fs::symlink("px4", bin.join(c))
                .with_context(|| format!("{}: cannot link {c}", bin.display()))?;
        }
        let alias = install.root.join("bin/px4-alias.sh");
        if alias.is_file() {
            std::fs::copy(&alias, bin.join("px4-alias.sh"))
                .with_context(|| format!("cannot copy {}", alias.display()))?;
        }
        let mut text = String::from("#!/bin/sh\n# The vehicle's parameters, written by windmpc from the model file.\n");
        for (name, value) in params {
            text += &format!("param set {name} {value}\n");
        }
        std::fs::write(bin.join("px4-rc.params"), text).context("cannot write px4-rc.params")?;
        let console = dir.join("px4.out");
        let out = std::fs::File::create(&console).with_context(|| format!("{}: cannot create", console.display()))?;
        let path = match std::env::var_os("PATH") {
            Some(p) => {
                let mut v = vec![bin.clone()];
                v.extend(std::env::split_paths(&p));
                std::env::join_paths(v).context("PATH")?
            }
            None => bin.clone().into_os_string(),
        };
        let mut cmd = Command::new(bin.join("px4"));
        cmd.arg("-d")
            .arg(&install.etc)
            .args(["-s", "etc/init.d-posix/rcS", "-i", &instance.to_string()])
            .current_dir(dir)
            .env("PATH", path)
            .env("PX4_SIM_MODEL", SIM_MODEL)
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out);
        if speed != 1.0 {
            cmd.env("PX4_SIM_SPEED_FACTOR", format!("{speed}"));
        }
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let child = cmd.spawn().with_context(|| format!("cannot start {}", install.binary.display()))?;
        Ok(Px4Process { child: Some(child), dir: dir.to_path_buf(), instance, console, started: Instant::now() })
    }

    /// Whether PX4 is still running (`Err`: it exited, with its status and its console's tail).
    pub fn check_running(&mut self) -> anyhow::Result<()> {
        if let Some(c) = self.child.as_mut()
            && let Ok(Some(status)) = c.try_wait()
        {
            self.child = None;
            anyhow::bail!(
                "PX4 exited ({status}) after {:.1} s; the end of its output ({}):\n{}",
                self.started.elapsed().as_secs_f64(),
                self.console.display(),
                self.console_tail(15)
            );
        }
        Ok(())
    }

    /// The last `lines` lines PX4 printed.
    pub fn console_tail(&self, lines: usize) -> String {
        let mut text = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.console) {
            let _ = f.read_to_string(&mut text);
        }
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }

    /// The ULog files PX4 wrote so far (`log/DATE/TIME.ulg`), oldest first.
    pub fn ulogs(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        if let Ok(days) = std::fs::read_dir(self.dir.join("log")) {
            for day in days.flatten() {
                if let Ok(files) = std::fs::read_dir(day.path()) {
                    out.extend(files.flatten().map(|f| f.path()).filter(|p| p.extension().is_some_and(|e| e == "ulg")));
                }
            }
        }
        out.sort();
        out
    }

    /// Stops PX4: SIGINT to its process group (it closes its log), SIGKILL after
    /// [`STOP_GRACE`]. Then removes what the run does not keep: the links, the 11 MB mission
    /// store, the `etc` link (the ULog, the console and the parameters stay).
    pub fn stop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let pgid = child.id() as i32;
            // SAFETY: kill(2) with a process group id we created; no memory is touched.
            unsafe {
                libc::kill(-pgid, libc::SIGINT);
            }
            let deadline = Instant::now() + STOP_GRACE;
            loop {
                match child.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                    _ => {
                        // SAFETY: as above.
                        unsafe {
                            libc::kill(-pgid, libc::SIGKILL);
                        }
                        let _ = child.wait();
                        break;
                    }
                }
            }
            // The startup script's `px4-*` clients in the group, if any outlived PX4.
            // SAFETY: as above.
            unsafe {
                libc::kill(-pgid, libc::SIGKILL);
            }
        }
        let _ = std::fs::remove_dir_all(self.dir.join("bin"));
        let _ = std::fs::remove_file(self.dir.join("dataman"));
        let _ = std::fs::remove_file(self.dir.join("etc"));
    }
}

impl Drop for Px4Process {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_build_is_named_by_its_flag_or_variable() {
        let e = Px4Install::find(Some(Path::new("/nonexistent/px4"))).unwrap_err().to_string();
        assert!(e.contains("--px4 /nonexistent/px4"), "{e}");
        let tmp = std::env::temp_dir().join(format!("windmpc-px4-empty-{}", std::process::id()));
        std::fs::create_dir_all(&tmp).unwrap();
        let e = Px4Install::find(Some(&tmp)).unwrap_err().to_string();
        assert!(e.contains("bin/px4 is missing") && e.contains("not a PX4 SITL build"), "{e}");
        std::fs::remove_dir_all(&tmp).unwrap();
    }

    #[test]
    fn parameters_keep_their_digits() {
        assert_eq!(ParamValue::Float(0.003).to_string(), "0.003000000");
        assert_eq!(ParamValue::Int(24).to_string(), "24");
    }
}
