//! The generated solver behind a C ABI, for a PX4 module or any C flight stack: the header is
//! `include/windmpc.h` (generated from this file by cbindgen; `.ci/m7.sh` fails when it drifts).
//!
//! ```c
//! WindmpcDims d = windmpc_dims();                       /* sizes of this model's solver */
//! void *mem = aligned_alloc(d.solver_align, d.solver_bytes);   /* or a static buffer */
//! windmpc_init(mem, d.solver_bytes);
//! double x0[9], preview[31], u0[4];                     /* d.nx, d.preview_len, d.nu */
//! if (windmpc_step(mem, x0, preview, NULL, u0, NULL) == WINDMPC_STATUS_OK) { /* apply u0 */ }
//! ```
//!
//! - Memory: the caller's. `windmpc_dims().solver_bytes` bytes, aligned to `solver_align`, hold
//!   the whole solver; without the `std` feature (the flight controller's static library) that
//!   is all the memory it uses, and no call allocates. With `std` the solver's workspace is on
//!   the heap, allocated by `windmpc_init` and freed by `windmpc_release`.
//! - Arrays are plain `double` arrays of the lengths `windmpc_dims()` gives (`nx` states in the
//!   model's order `px py pz vx vy vz phi theta psi`, NED, rad; `nu` inputs `T wx wy wz`, N and
//!   rad/s; `preview_len = N + 1` along-boom headwind values, m/s, stage `j` at `t + j Ts`).
//!   They are copied in and out, so any alignment is fine.
//! - Every call returns a [`WindmpcStatus`]. A null pointer, memory too small or misaligned, or
//!   memory `windmpc_init` did not prepare is reported, not dereferenced. `u0` is written only
//!   when the status is `OK` or `MAX_ITERATIONS`; otherwise the solver is as before the call and
//!   the caller flies its fallback (`windmpc_hover_input`).
//! - No panic crosses the boundary: the step never panics, and with `std` every call is run
//!   under `catch_unwind` as well (`PANICKED`, after which the memory must be initialized again).
//! - One solver per memory block; calls on one block must not overlap (no locking inside).
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

use core::mem::MaybeUninit;
use mpc_generated::{N, NB, NU, NX, Solver, SolverBounds, SqpOptions, Status, StepReport};

/// Outcome of a call.
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindmpcStatus {
    /// The QP was solved (`windmpc_solve`: the SQP converged); `u0` was written.
    Ok = 0,
    /// `windmpc_solve` ran out of SQP iterations; its last iterate is applied and `u0` written.
    MaxIterations = 1,
    /// The QP hit its iteration cap; nothing was applied.
    QpMaxIterations = 2,
    /// The QP has no feasible point (not expected: the state bounds are soft); nothing applied.
    Infeasible = 3,
    /// A state, preview, reference or bound is NaN or infinite where it may not be.
    NonFiniteInput = 4,
    /// Bounds with a lower side above the upper side; rejected.
    InvalidBounds = 5,
    /// The condensed Hessian is not positive definite (a non-finite linearization).
    NotConvex = 6,
    /// A required pointer was null.
    NullPointer = 7,
    /// The memory block is smaller than `solver_bytes` or not aligned to `solver_align`.
    BadMemory = 8,
    /// The memory block was not prepared by `windmpc_init` (or was released, or poisoned by a
    /// panic).
    NotInitialized = 9,
    /// A panic was caught (a bug in the solver); the block must be initialized again.
    Panicked = 10,
}

impl From<Status> for WindmpcStatus {
    fn from(s: Status) -> WindmpcStatus {
        match s {
            Status::Converged => WindmpcStatus::Ok,
            Status::MaxIterations => WindmpcStatus::MaxIterations,
            Status::QpMaxIterations => WindmpcStatus::QpMaxIterations,
            Status::Infeasible => WindmpcStatus::Infeasible,
            Status::NonFiniteInput => WindmpcStatus::NonFiniteInput,
            Status::InvalidBounds => WindmpcStatus::InvalidBounds,
            Status::NotConvex => WindmpcStatus::NotConvex,
        }
    }
}

/// The sizes of this build's model and solver.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindmpcDims {
    /// States (9).
    pub nx: u32,
    /// Inputs (4).
    pub nu: u32,
    /// Horizon (stages).
    pub n: u32,
    /// Values of the wind preview: `n + 1`.
    pub preview_len: u32,
    /// Bounded states (the state-bound arrays of `windmpc_set_bounds`).
    pub nb: u32,
    /// Bytes of the memory block a solver needs.
    pub solver_bytes: usize,
    /// Its alignment.
    pub solver_align: usize,
    /// The controller's sample time (s): the rate at which `windmpc_step` is meant to run.
    pub sample_time: f64,
}

/// What a step did (optional out-parameter).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindmpcReport {
    /// How the call ended.
    pub status: WindmpcStatus,
    /// SQP iterations (1 for a step).
    pub sqp_iterations: u32,
    /// Active-set iterations of the QPs.
    pub qp_iterations: u32,
    /// Constraints in the QP's final working set.
    pub active_constraints: u32,
    /// Largest relaxation of a soft state bound (0 when the bounds held).
    pub bound_slack: f64,
    /// OCP cost of the new iterate (NaN when the call failed before it).
    pub cost: f64,
}

/// The memory block, opaque to C: a `WindmpcSolver *` is the caller's block of
/// `solver_bytes` bytes.
pub struct WindmpcSolver {
    _opaque: [u8; 0],
}

/// What the block holds: a marker written by `windmpc_init` and the solver.
struct Slot {
    magic: u64,
    solver: MaybeUninit<Solver>,
}

/// "windmpc" in ASCII, with a version byte.
const MAGIC: u64 = 0x0177_696e_646d_7063;

/// The sizes of this build's model and solver.
#[unsafe(no_mangle)]
pub extern "C" fn windmpc_dims() -> WindmpcDims {
    WindmpcDims {
        nx: NX as u32,
        nu: NU as u32,
        n: N as u32,
        preview_len: (N + 1) as u32,
        nb: NB as u32,
        solver_bytes: core::mem::size_of::<Slot>(),
        solver_align: core::mem::align_of::<Slot>(),
        sample_time: mpc_generated::generated::TS,
    }
}

/// The block as a slot, when it is large enough and aligned.
fn slot<'a>(mem: *mut WindmpcSolver, bytes: usize) -> Result<&'a mut MaybeUninit<Slot>, WindmpcStatus> {
    if mem.is_null() {
        return Err(WindmpcStatus::NullPointer);
    }
    if bytes < core::mem::size_of::<Slot>() || !(mem as usize).is_multiple_of(core::mem::align_of::<Slot>()) {
        return Err(WindmpcStatus::BadMemory);
    }
    // SAFETY: non-null, aligned, and the caller promises `bytes` writable bytes.
    Ok(unsafe { &mut *mem.cast::<MaybeUninit<Slot>>() })
}

/// The solver of a block `windmpc_init` prepared.
///
/// # Safety
/// `mem` is null or points to a block of at least `solver_bytes` bytes that `windmpc_init`
/// was given (or that holds anything, if it did not: the marker is read, nothing else).
unsafe fn solver<'a>(mem: *mut WindmpcSolver) -> Result<&'a mut Solver, WindmpcStatus> {
    let slot = slot(mem, usize::MAX)?;
    let p = slot.as_mut_ptr();
    // SAFETY: the block holds a `Slot`'s bytes; the marker is a plain u64 (any bytes are one)
    // and is `MAGIC` only after `windmpc_init` wrote the solver.
    unsafe {
        if (&raw const (*p).magic).read() != MAGIC {
            return Err(WindmpcStatus::NotInitialized);
        }
        Ok((*p).solver.assume_init_mut())
    }
}

/// Copies `K` doubles from `p` (any alignment); a null `p` is an error unless `K = 0`.
///
/// # Safety
/// `p` is null or valid for reads of `K` doubles.
unsafe fn read<const K: usize>(p: *const f64) -> Result<[f64; K], WindmpcStatus> {
    if K == 0 {
        return Ok([0.0; K]);
    }
    if p.is_null() {
        return Err(WindmpcStatus::NullPointer);
    }
    // SAFETY: the caller's promise.
    Ok(unsafe { p.cast::<[f64; K]>().read_unaligned() })
}

/// Runs `f`, with `std` under `catch_unwind` (a caught panic poisons the block at `mem`).
fn guarded(mem: *mut WindmpcSolver, f: impl FnOnce() -> WindmpcStatus) -> WindmpcStatus {
    #[cfg(feature = "std")]
    {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|_| {
            if let Ok(slot) = slot(mem, usize::MAX) {
                // SAFETY: the marker of a block that was initialized (the call got past it).
                unsafe { (&raw mut (*slot.as_mut_ptr()).magic).write(0) };
            }
            WindmpcStatus::Panicked
        })
    }
    #[cfg(not(feature = "std"))]
    {
        let _ = mem;
        f()
    }
}

/// Prepares a solver for the model file's parameters and bounds in the caller's block `mem`
/// of `bytes` bytes (at least `solver_bytes`, aligned to `solver_align`). Overwrites whatever
/// the block held: release an initialized block first (with `std` its heap parts would leak).
///
/// # Safety
/// `mem` is null or valid for writes of `bytes` bytes, and not used by another call meanwhile.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_init(mem: *mut WindmpcSolver, bytes: usize) -> WindmpcStatus {
    let slot = match slot(mem, bytes) {
        Ok(s) => s,
        Err(e) => return e,
    };
    guarded(mem, || {
        let p = slot.as_mut_ptr();
        let params = mpc_generated::DEFAULT_PARAMS;
        // SAFETY: `p` is the caller's aligned block of a `Slot`'s size: the solver is built in
        // it, then the marker written.
        unsafe {
            let place = &mut (*p).solver;
            #[cfg(feature = "std")]
            place.write(Solver::new(params));
            #[cfg(not(feature = "std"))]
            Solver::new_in(place, params);
            (&raw mut (*p).magic).write(MAGIC);
        }
        WindmpcStatus::Ok
    })
}

/// Frees what `windmpc_init` allocated (with `std`) and marks the block unprepared. A block
/// that was not prepared is left alone (`NOT_INITIALIZED`).
///
/// # Safety
/// As [`windmpc_init`]'s `mem`, of at least `solver_bytes` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_release(mem: *mut WindmpcSolver) -> WindmpcStatus {
    // SAFETY: the caller's promise.
    if let Err(e) = unsafe { solver(mem) } {
        return e;
    }
    guarded(mem, || {
        if let Ok(slot) = slot(mem, usize::MAX) {
            let p = slot.as_mut_ptr();
            // SAFETY: initialized (checked above); the marker is cleared first.
            unsafe {
                (&raw mut (*p).magic).write(0);
                (*p).solver.assume_init_drop();
            }
        }
        WindmpcStatus::Ok
    })
}

/// Writes the step's report to `report` if it is not null, and `u0` if the step is usable.
///
/// # Safety
/// `u0` valid for writes of `nu` doubles; `report` null or valid for one `WindmpcReport`.
unsafe fn finish(solver: &Solver, r: &StepReport, u0: *mut f64, report: *mut WindmpcReport) -> WindmpcStatus {
    let status = WindmpcStatus::from(r.status);
    if r.status.is_usable() {
        // SAFETY: the caller's promise (checked non-null).
        unsafe { u0.cast::<[f64; NU]>().write_unaligned(solver.u0()) };
    }
    if !report.is_null() {
        let out = WindmpcReport {
            status,
            sqp_iterations: r.sqp_iterations as u32,
            qp_iterations: r.qp_iterations as u32,
            active_constraints: r.active_constraints as u32,
            bound_slack: r.bound_slack,
            cost: r.cost,
        };
        // SAFETY: the caller's promise.
        unsafe { report.write_unaligned(out) };
    }
    status
}

/// A step's solver, `x0`, preview and reference.
type StepInputs<'a> = (&'a mut Solver, [f64; NX], [f64; N + 1], [f64; NX]);

/// The inputs of a step: the solver, `x0`, the preview and the reference (null: the origin,
/// level, heading 0).
///
/// # Safety
/// As [`windmpc_step`].
unsafe fn inputs<'a>(
    mem: *mut WindmpcSolver,
    x0: *const f64,
    preview: *const f64,
    xref: *const f64,
    u0: *mut f64,
) -> Result<StepInputs<'a>, WindmpcStatus> {
    if u0.is_null() {
        return Err(WindmpcStatus::NullPointer);
    }
    // SAFETY: the caller's promises.
    unsafe {
        let s = solver(mem)?;
        let x = read::<NX>(x0)?;
        let w = read::<{ N + 1 }>(preview)?;
        let r = if xref.is_null() { [0.0; NX] } else { read::<NX>(xref)? };
        Ok((s, x, w, r))
    }
}

/// One real-time iteration (SQP-RTI: prepare, then feedback on `x0`): the control step, once
/// per sample time. `x0` (`nx`), `preview` (`preview_len`), `xref` (`nx`, or null for the
/// origin), `u0` out (`nu`, written when the status is `OK`), `report` out (or null).
///
/// # Safety
/// `mem` as [`windmpc_init`]'s; each pointer null or valid for its length.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_step(
    mem: *mut WindmpcSolver,
    x0: *const f64,
    preview: *const f64,
    xref: *const f64,
    u0: *mut f64,
    report: *mut WindmpcReport,
) -> WindmpcStatus {
    // SAFETY: the caller's promises.
    let (solver, x, w, r) = match unsafe { inputs(mem, x0, preview, xref, u0) } {
        Ok(v) => v,
        Err(e) => return e,
    };
    guarded(mem, || {
        let step = solver.rti_step(&x, &w, &r);
        // SAFETY: `u0` checked non-null; the caller's promises.
        unsafe { finish(solver, &step, u0, report) }
    })
}

/// The full SQP to convergence (tolerance 1e-10, at most 50 iterations): for a start-up solve
/// before the first step, or as `windmpc solve --case` solves. Arguments as [`windmpc_step`].
///
/// # Safety
/// As [`windmpc_step`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_solve(
    mem: *mut WindmpcSolver,
    x0: *const f64,
    preview: *const f64,
    xref: *const f64,
    u0: *mut f64,
    report: *mut WindmpcReport,
) -> WindmpcStatus {
    // SAFETY: the caller's promises.
    let (solver, x, w, r) = match unsafe { inputs(mem, x0, preview, xref, u0) } {
        Ok(v) => v,
        Err(e) => return e,
    };
    guarded(mem, || {
        let step = solver.solve(&x, &w, &r, &SqpOptions::default());
        // SAFETY: `u0` checked non-null; the caller's promises.
        unsafe { finish(solver, &step, u0, report) }
    })
}

/// Replaces the bounds: inputs `u_lower`, `u_upper` (`nu`: T in N, body rates in rad/s; hard)
/// and the bounded states `x_lower`, `x_upper` (`nb`, soft; null allowed when `nb = 0`); an
/// infinite entry switches a bound off. Rejected (nothing changed): `NON_FINITE_INPUT` for a
/// NaN, `INVALID_BOUNDS` for a lower side above its upper side.
///
/// # Safety
/// `mem` as [`windmpc_init`]'s; each pointer null or valid for its length.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_set_bounds(
    mem: *mut WindmpcSolver,
    u_lower: *const f64,
    u_upper: *const f64,
    x_lower: *const f64,
    x_upper: *const f64,
) -> WindmpcStatus {
    // SAFETY: the caller's promises.
    let (solver, bounds) = match unsafe {
        (|| {
            Ok((
                solver(mem)?,
                SolverBounds {
                    u_lower: read::<NU>(u_lower)?,
                    u_upper: read::<NU>(u_upper)?,
                    x_lower: read::<NB>(x_lower)?,
                    x_upper: read::<NB>(x_upper)?,
                },
            ))
        })()
    } {
        Ok(v) => v,
        Err(e) => return e,
    };
    guarded(mem, || match solver.set_bounds(bounds) {
        Ok(()) => WindmpcStatus::Ok,
        Err(s) => s.into(),
    })
}

/// Forgets the trajectory: the next step starts cold, as after `windmpc_init` (after a
/// failed step, a mode switch or a large jump of the state estimate).
///
/// # Safety
/// `mem` as [`windmpc_init`]'s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_reset(mem: *mut WindmpcSolver) -> WindmpcStatus {
    // SAFETY: the caller's promise.
    match unsafe { solver(mem) } {
        Ok(s) => guarded(mem, || {
            s.reset();
            WindmpcStatus::Ok
        }),
        Err(e) => e,
    }
}

/// The hover input `(m g, 0, 0, 0)` of the solver's parameters into `u` (`nu`): the fallback
/// to fly when a step fails.
///
/// # Safety
/// `mem` as [`windmpc_init`]'s; `u` null or valid for `nu` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn windmpc_hover_input(mem: *mut WindmpcSolver, u: *mut f64) -> WindmpcStatus {
    if u.is_null() {
        return WindmpcStatus::NullPointer;
    }
    // SAFETY: the caller's promises.
    match unsafe { solver(mem) } {
        Ok(s) => {
            // SAFETY: `u` checked non-null.
            unsafe { u.cast::<[f64; NU]>().write_unaligned(mpc_generated::u_hover(s.params())) };
            WindmpcStatus::Ok
        }
        Err(e) => e,
    }
}

/// The `no_std` static library's panic handler (feature `panic-abort`): the C library's
/// `abort()`. Not reached: no call panics.
#[cfg(all(not(feature = "std"), feature = "panic-abort"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    unsafe extern "C" {
        fn abort() -> !;
    }
    // SAFETY: the C library's abort takes nothing and does not return.
    unsafe { abort() }
}
