//! Shared helpers of the workspace-level integration tests and benchmarks (the root package's
//! library, so that `tests/` and `benches/` sit at the top level of the workspace).
//!
//! A test that depends on the vehicle loads the model the solver was built from:
//! `windmpc_model::Model::load(mpc_generated::generated::MODEL_PATH)` (`WINDMPC_MODEL`, default
//! `models/s500.toml`); only tests of a model file itself name the file.

#![warn(missing_docs)]
use mpc_generated::generated::{BODY_RATE_MAX, GRAVITY};
use mpc_generated::{NU, NX, Params};
use rand::RngExt;
use rand::rngs::StdRng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The states that the model file the solver was built from bounds (a finite lower or upper
/// bound), in order: what the generated `BOUNDED_STATES` must be. A check that applies only to
/// a bounded state asserts against this, so a model without the bound skips it visibly
/// ([`not_applicable`]) and a solver that lost a bound the file has fails.
pub fn model_bounded_states() -> Vec<usize> {
    let model = windmpc_model::Model::load(mpc_generated::generated::MODEL_PATH).expect("the solver's model loads");
    (0..NX).filter(|&s| model.bounds.state_lower[s].is_finite() || model.bounds.state_upper[s].is_finite()).collect()
}

/// Says on stderr (shown with `--nocapture`, and in the log of a failing run) that the part
/// `what` of a test does not apply to the model the solver was built from, and why.
pub fn not_applicable(what: &str, why: &str) {
    eprintln!("not applicable to {}: {what}: {why}", mpc_generated::generated::MODEL_PATH);
}

/// A global allocator that counts allocations, for the zero-allocation tests of the hot paths.
///
/// A test binary installs it with
/// `#[global_allocator] static A: windmpc_suite::CountingAllocator = windmpc_suite::CountingAllocator::new();`
/// and reads [`CountingAllocator::allocations`] around the code under test. The count is the
/// calling thread's: the test harness's main thread allocates its own bookkeeping while a test's
/// thread runs (on a loaded machine that landed inside the measured window, 4 allocations that were
/// not the code's), and the code under test is single-threaded.
pub struct CountingAllocator {
    allocations: AtomicUsize,
}

thread_local! {
    /// Allocations made by this thread (const-initialized and without a destructor, so reading it
    /// from inside the allocator never allocates).
    static THREAD_ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

impl CountingAllocator {
    /// A counter at zero.
    pub const fn new() -> Self {
        CountingAllocator { allocations: AtomicUsize::new(0) }
    }

    /// Allocations (including reallocations) made by the calling thread since it started.
    pub fn allocations(&self) -> usize {
        THREAD_ALLOCATIONS.with(Cell::get)
    }

    /// Allocations made by every thread of the process since it started.
    pub fn process_allocations(&self) -> usize {
        self.allocations.load(Ordering::SeqCst)
    }

    fn count(&self) {
        self.allocations.fetch_add(1, Ordering::SeqCst);
        let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
    }
}

impl Default for CountingAllocator {
    fn default() -> Self {
        Self::new()
    }
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        self.count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        self.count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// A random point of the flight envelope of the built model, for the numeric checks of the
/// generated model: |phi|, |theta| < 0.6 rad, any heading, |p| < 5 m, |v| < 10 m/s, wind
/// 0..12 m/s, thrust 0.3..2 m g, rates within the model's bounds, mass from 0.7 to 1.4 times the
/// model's, Cd*A from 0.4 to 2 times, rho from 1.0 to 1.3 kg/m^3, a disturbance of up to
/// 2 m/s^2 per axis, rotor drag from 0 to 0.6 kg/s in x and y and 0 to 2 kg/s in z.
pub fn random_flight_point(rng: &mut StdRng) -> ([f64; NX], [f64; NU], f64, Params) {
    let nominal = mpc_generated::DEFAULT_PARAMS;
    let p = Params {
        mass: nominal.mass * rng.random_range(0.7..1.4),
        drag_area: nominal.drag_area * rng.random_range(0.4..2.0),
        air_density: rng.random_range(1.0..1.3),
        disturbance: std::array::from_fn(|_| rng.random_range(-2.0..2.0)),
        rotor_drag: [rng.random_range(0.0..0.6), rng.random_range(0.0..0.6), rng.random_range(0.0..2.0)],
    };
    let mut x = [0.0; NX];
    for i in 0..3 {
        x[i] = rng.random_range(-5.0..5.0);
        x[i + 3] = rng.random_range(-10.0..10.0);
    }
    x[6] = rng.random_range(-0.6..0.6);
    x[7] = rng.random_range(-0.6..0.6);
    x[8] = rng.random_range(-3.1..3.1);
    let weight = p.mass * GRAVITY;
    let [rx, ry, rz] = BODY_RATE_MAX;
    let u = [
        rng.random_range(0.3 * weight..2.0 * weight),
        rng.random_range(-rx..rx),
        rng.random_range(-ry..ry),
        rng.random_range(-rz..rz),
    ];
    (x, u, rng.random_range(0.0..12.0), p)
}
