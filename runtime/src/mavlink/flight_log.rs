//! The flight log: one CSV row per control period, time first so PlotJuggler opens it as is.
//!
//! Columns ([`HEADER`]): `t` (s since start), the offboard phase and PX4 mode, the state
//! estimate and its age, the reference, what was sent (`sent` = 1 when a setpoint went out:
//! thrust in N, body rates, normalized thrust), the pitot (raw and filtered along-boom wind), the
//! first preview value, its status and `tau`, the feedback and preparation times, the solver status, the fallback
//! counter and the deadline flag, then `setpoint` (what went out: `mpc`, `level` = the
//! hand-over's level attitude at hover thrust, `none`) and `link_loss` (the autopilot's frames
//! lost so far, from their MAVLink sequence numbers, 0..1). Rows are written after the setpoint is sent, into a 64 KiB
//! buffer (formatting writes straight into it: no allocation per row).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

pub const HEADER: &str = "t,phase,mode,armed,px,py,pz,vx,vy,vz,phi,theta,psi,state_age,ref_px,ref_py,ref_pz,ref_psi,\
sent,thrust_n,wx,wy,wz,thrust_norm,pitot_raw,pitot_filtered,preview_w0,preview_status,tau,solve_us,prepare_us,solver_status,\
fallback_steps,deadline_miss,setpoint,link_loss";

/// One row.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    pub t: f64,
    pub phase: &'a str,
    pub mode: &'a str,
    pub armed: bool,
    pub x: [f64; 9],
    pub state_age: f64,
    pub xref: [f64; 4],
    pub sent: bool,
    pub u: [f64; 4],
    pub thrust_norm: f64,
    pub pitot_raw: f64,
    pub pitot_filtered: f64,
    pub preview_w0: f64,
    pub preview_status: &'a str,
    pub tau: f64,
    pub solve_us: f64,
    pub prepare_us: f64,
    pub solver_status: &'a str,
    pub fallback_steps: u32,
    pub deadline_miss: bool,
    pub setpoint: &'a str,
    pub link_loss: f64,
}

/// The CSV writer.
pub struct FlightLog {
    out: BufWriter<File>,
}

impl FlightLog {
    pub fn create(path: &Path) -> std::io::Result<FlightLog> {
        let mut out = BufWriter::with_capacity(1 << 16, File::create(path)?);
        writeln!(out, "{HEADER}")?;
        Ok(FlightLog { out })
    }

    pub fn write(&mut self, r: &Row<'_>) -> std::io::Result<()> {
        let o = &mut self.out;
        write!(o, "{:.4},{},{},{}", r.t, r.phase, r.mode, u8::from(r.armed))?;
        for v in r.x {
            write!(o, ",{v:.5}")?;
        }
        write!(o, ",{:.4}", r.state_age)?;
        for v in r.xref {
            write!(o, ",{v:.4}")?;
        }
        write!(o, ",{}", u8::from(r.sent))?;
        for v in r.u {
            write!(o, ",{v:.5}")?;
        }
        writeln!(
            o,
            ",{:.5},{:.4},{:.4},{:.4},{},{:.4},{:.1},{:.1},{},{},{},{},{:.4}",
            r.thrust_norm,
            r.pitot_raw,
            r.pitot_filtered,
            r.preview_w0,
            r.preview_status,
            r.tau,
            r.solve_us,
            r.prepare_us,
            r.solver_status,
            r.fallback_steps,
            u8::from(r.deadline_miss),
            r.setpoint,
            r.link_loss
        )
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// Flushes the buffer, syncs the file to the disk and closes it.
    pub fn close(self) -> std::io::Result<()> {
        self.out.into_inner().map_err(std::io::IntoInnerError::into_error)?.sync_all()
    }
}
