//! `windmpc bench --counts`: what one RTI step of the generated solver costs, counted rather
//! than timed, and what that means on the Raspberry Pi 4's Cortex-A72.
//!
//! The step is the acados-comparable loop's (the first of [`super::SCENARIOS`]): the generated
//! solver's `prepare` and `feedback` on the nominal closed loop, one step per control period.
//! Two counts:
//!
//! - floating-point operations, from what the generator emitted ([`mpc_generated::flops`]):
//!   exact for the unconstrained step, a floor for steps with active constraints;
//! - retired user-space instructions and cycles of each step, from the CPU's own counters
//!   (Linux `perf_event_open`, [`Counters`]). On the Pi 4 these are the Cortex-A72's PMU
//!   counters and the step's IPC is measured. Where the kernel offers no hardware counters (a
//!   virtual machine, qemu-user) the report says so and gives the operation count alone; the
//!   instructions are then counted by running the aarch64 binary under qemu-user with one guest
//!   instruction per translation block and every executed block traced
//!   (`runtime/deploy/count-a72.sh`): exact, deterministic, for the Pi's own instruction set, at
//!   the price of a slow run.
//!
//! The step time on the A72 is then `instructions / (IPC x clock)`, see [`a72_estimate`].
use super::SCENARIOS;
use super::loops::generated_bounds;
use crate::nominal::{Preview, gusts_around, run_with};
use crate::reference::OcpSpec;
use crate::stats::{median, percentile};
use mpc_generated::flops::{self, StepOps};
use mpc_generated::{NX, Params, Solver};
use serde::Serialize;

/// The Raspberry Pi 4's clocks (GHz): 1.5 on the first boards, 1.8 with the firmware of
/// late 2020 on boards of revision 1.4 (and the Pi 400 and CM4 at their own 1.8 and 1.5).
pub const PI4_CLOCKS_GHZ: [f64; 2] = [1.5, 1.8];

/// The instructions per cycle assumed for the A72 when they are not measured: 1.0, with 0.7
/// and 1.5 as the range. The A72 decodes three instructions a cycle and has two FP/NEON pipes,
/// but an RTI step is mostly short dependent chains of double-precision multiply-adds (the
/// Riccati recursion's 9x9 and 4x4 blocks, the triangular solves of the QP, the RK4 Jacobian's
/// products) whose FMUL/FADD latencies of 3-4 cycles, not the issue width, set the pace; Arm's
/// published A72 figures and SPECfp-like codes sit at 1-1.5, pointer-chasing and latency-bound
/// code below 1. `windmpc bench --counts` on the Pi measures it (cycles / instructions).
pub const A72_IPC: [f64; 3] = [0.7, 1.0, 1.5];

/// The paper's step on the Pi 4 (Python + acados, SQP-RTI, same horizon): "a solve time on the
/// order of 10 ms on hardware against approximately 4 ms in simulation (Intel i7-11800H)".
pub const PAPER_PI4_STEP_MS: f64 = 10.0;

/// Estimated step time (us) of `instructions` at `ipc` and `clock_ghz`.
pub fn a72_estimate(instructions: f64, ipc: f64, clock_ghz: f64) -> f64 {
    instructions / (ipc * clock_ghz * 1e3)
}

/// Per-step distribution of a count.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PerStep {
    /// The median.
    pub median: f64,
    /// The 99th percentile.
    pub p99: f64,
    /// The largest.
    pub max: f64,
    /// The mean.
    pub mean: f64,
}

impl PerStep {
    fn of(v: &[f64]) -> PerStep {
        PerStep {
            median: median(v),
            p99: percentile(v, 0.99),
            max: v.iter().copied().fold(f64::NAN, f64::max),
            mean: v.iter().sum::<f64>() / v.len().max(1) as f64,
        }
    }
}

/// What `bench --counts` found.
#[derive(Debug, Clone, Serialize)]
pub struct CountsReport {
    /// The loop's name.
    pub scenario: &'static str,
    /// Steps counted.
    pub steps: usize,
    /// Operations of one unconstrained RTI step.
    pub ops_prepare: usize,
    /// Floating-point operations of the feedback phase.
    pub ops_feedback: usize,
    /// Why there are no hardware counts (`None`: counted).
    pub counters_unavailable: Option<String>,
    /// Retired user-space instructions per step.
    pub instructions: Option<PerStep>,
    /// Cycles per step.
    pub cycles: Option<PerStep>,
    /// Instructions / cycles over all steps.
    pub ipc: Option<f64>,
    /// Instructions per operation of the median step.
    pub instructions_per_op: Option<f64>,
    /// Steps whose QP ended with a non-empty working set.
    pub constrained_steps: usize,
}

/// Runs the loop for `duration` s, counting each step where the counters exist.
pub fn run(params: Params, spec: &OcpSpec, duration: f64) -> CountsReport {
    let sc = &SCENARIOS[0];
    let spec = sc.spec(spec);
    let ops: StepOps = flops::rti_step();
    let mut counters = Counters::open();
    let mut solver = Solver::new(params);
    let bounds_ok = solver.set_bounds(generated_bounds(&params, &spec)).is_ok();
    let (mut instructions, mut cycles, mut constrained) = (Vec::new(), Vec::new(), 0);
    run_with(params, duration, sc.x0, gusts_around(sc.mean_wind), Preview::Perfect, |x, w| {
        let start = counters.as_mut().ok().map(|c| c.read());
        let outcome = if bounds_ok && solver.prepare(w, &[0.0; NX]).is_ok() {
            let report = solver.feedback(x);
            constrained += usize::from(report.active_constraints > 0);
            report.status.is_usable()
        } else {
            false
        };
        if let (Some(s), Ok(c)) = (start, counters.as_mut()) {
            let e = c.read();
            instructions.push((e.instructions - s.instructions) as f64);
            cycles.push((e.cycles - s.cycles) as f64);
        }
        if outcome {
            (solver.u0(), false)
        } else {
            solver.reset();
            (mpc_generated::u_hover(&params), true)
        }
    });
    let steps = (duration / mpc_generated::generated::TS).round() as usize;
    let counted = counters.is_ok() && !instructions.is_empty();
    let instructions_ps = counted.then(|| PerStep::of(&instructions));
    CountsReport {
        scenario: sc.name,
        steps,
        ops_prepare: ops.prepare,
        ops_feedback: ops.feedback,
        counters_unavailable: counters.err(),
        instructions: instructions_ps,
        cycles: counted.then(|| PerStep::of(&cycles)),
        ipc: counted.then(|| instructions.iter().sum::<f64>() / cycles.iter().sum::<f64>()),
        instructions_per_op: instructions_ps.map(|i| i.median / ops.total() as f64),
        constrained_steps: constrained,
    }
}

/// A reading of the two counters.
#[derive(Debug, Clone, Copy)]
pub struct Reading {
    /// Instructions retired.
    pub instructions: u64,
    /// CPU cycles.
    pub cycles: u64,
}

/// The calling thread's retired-instruction and cycle counters (user space only), opened with
/// `perf_event_open`. Needs hardware counters and `kernel.perf_event_paranoid <= 2` (the
/// default of Raspberry Pi OS and Debian), no privileges.
pub struct Counters {
    instructions: std::fs::File,
    cycles: std::fs::File,
}

/// `struct perf_event_attr` up to `config2` (`PERF_ATTR_SIZE_VER1`, 72 bytes), the part a
/// counting event needs; the kernel takes the size from `size`.
#[repr(C)]
#[derive(Default)]
struct PerfEventAttr {
    kind: u32,
    size: u32,
    config: u64,
    sample_period: u64,
    sample_type: u64,
    read_format: u64,
    /// The bit fields: disabled (bit 0), exclude_kernel (5), exclude_hv (6).
    flags: u64,
    wakeup_events: u32,
    bp_type: u32,
    config1: u64,
    config2: u64,
}

const PERF_TYPE_HARDWARE: u32 = 0;
#[cfg(test)]
const PERF_TYPE_SOFTWARE: u32 = 1;
#[cfg(test)]
const PERF_COUNT_SW_TASK_CLOCK: u64 = 1;
const PERF_COUNT_HW_CPU_CYCLES: u64 = 0;
const PERF_COUNT_HW_INSTRUCTIONS: u64 = 1;

impl Counters {
    /// Both counters, running; `Err` says why not (no hardware counters in this virtual
    /// machine, or not permitted).
    pub fn open() -> Result<Counters, String> {
        Ok(Counters {
            instructions: open_counter(PERF_TYPE_HARDWARE, PERF_COUNT_HW_INSTRUCTIONS)?,
            cycles: open_counter(PERF_TYPE_HARDWARE, PERF_COUNT_HW_CPU_CYCLES)?,
        })
    }

    /// The counters' values now.
    pub fn read(&mut self) -> Reading {
        Reading { instructions: read_counter(&mut self.instructions), cycles: read_counter(&mut self.cycles) }
    }
}

fn open_counter(kind: u32, config: u64) -> Result<std::fs::File, String> {
    use std::os::fd::FromRawFd;
    let attr = PerfEventAttr {
        kind,
        size: std::mem::size_of::<PerfEventAttr>() as u32,
        config,
        flags: (1 << 5) | (1 << 6),
        ..PerfEventAttr::default()
    };
    // SAFETY: perf_event_open reads `size` bytes of the attribute struct, which is that long;
    // pid 0 and cpu -1 count the calling thread on any CPU; no group, no flags.
    let fd = unsafe {
        libc::syscall(libc::SYS_perf_event_open, &attr as *const PerfEventAttr, 0, -1, -1, libc::c_ulong::from(0u8))
    };
    if fd < 0 {
        return Err(format!("perf_event_open: {}", std::io::Error::last_os_error()));
    }
    // SAFETY: the descriptor was just returned by the kernel and is owned here alone.
    Ok(unsafe { std::fs::File::from_raw_fd(fd as i32) })
}

fn read_counter(file: &mut std::fs::File) -> u64 {
    use std::io::Read;
    let mut bytes = [0u8; 8];
    match file.read_exact(&mut bytes) {
        Ok(()) => u64::from_ne_bytes(bytes),
        Err(_) => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimate_is_instructions_over_ipc_times_clock() {
        // 1.8 million instructions at IPC 1 and 1.8 GHz: 1 ms.
        assert!((a72_estimate(1.8e6, 1.0, 1.8) - 1000.0).abs() < 1e-9);
        assert!((a72_estimate(1.5e6, 1.5, 1.5) - 666.666_666_666_666_6).abs() < 1e-6);
    }

    /// The attribute struct, the syscall and the read, on the software task clock (ns of the
    /// thread's CPU time), which the kernel has even where the CPU's counters are hidden: a
    /// wrong layout or size is refused (EINVAL) or counts nothing.
    #[test]
    fn the_perf_event_interface_counts_the_task_clock() {
        let mut clock = open_counter(PERF_TYPE_SOFTWARE, PERF_COUNT_SW_TASK_CLOCK).expect("the task clock opens");
        let before = read_counter(&mut clock);
        let mut x = 0.0f64;
        for i in 0..2_000_000 {
            x += std::hint::black_box(i as f64).sqrt();
        }
        std::hint::black_box(x);
        let ns = read_counter(&mut clock) - before;
        assert!(ns > 100_000 && ns < 10_000_000_000, "{ns} ns for two million square roots");
    }

    /// Where the counters exist they count work (more instructions for more work, at a
    /// plausible IPC); where they do not, `open` says why instead of failing later.
    #[test]
    fn counters_count_work_or_say_why_not() {
        let mut c = match Counters::open() {
            Ok(c) => c,
            Err(why) => {
                assert!(why.starts_with("perf_event_open: "), "{why}");
                return;
            }
        };
        let work = |n: u64| {
            let mut x = 0u64;
            for i in 0..n {
                x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
            }
            x
        };
        let a = c.read();
        work(100_000);
        let b = c.read();
        work(1_000_000);
        let d = c.read();
        let (small, large) = (b.instructions - a.instructions, d.instructions - b.instructions);
        assert!(small >= 100_000 && large >= 1_000_000 && large > 5 * small, "{small} then {large}");
        let ipc = large as f64 / (d.cycles - b.cycles) as f64;
        assert!(ipc > 0.1 && ipc < 8.0, "ipc {ipc}");
    }

    /// A short loop, counted or not: the operation count is the generator's, and every step is
    /// counted where the counters are.
    #[test]
    fn a_short_loop_reports_the_operation_count_and_one_count_per_step() {
        let model = windmpc_model::Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
        let spec = OcpSpec::from_model(&model);
        let r = run(mpc_generated::DEFAULT_PARAMS, &spec, 0.5);
        // 15 steps at the S500's 30 Hz, 10 at the hexacopter's 20 Hz.
        assert_eq!(r.steps, (0.5 / mpc_generated::generated::TS).round() as usize);
        assert_eq!(r.ops_prepare + r.ops_feedback, flops::rti_step().total());
        match (&r.counters_unavailable, &r.instructions) {
            (None, Some(i)) => assert!(i.median > r.ops_feedback as f64, "{i:?}"),
            (Some(_), None) => {}
            other => panic!("counted and unavailable at once: {other:?}"),
        }
    }
}
