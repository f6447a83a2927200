//! Shared helpers of the workspace-level integration tests and benchmarks (the root package's
//! library, so that `tests/` and `benches/` sit at the top level of the design card's layout).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A global allocator that counts allocations, for the zero-allocation tests of the hot paths.
///
/// A test binary installs it with
/// `#[global_allocator] static A: windmpc_suite::CountingAllocator = windmpc_suite::CountingAllocator::new();`
/// and reads [`CountingAllocator::allocations`] around the code under test. Counts are global to
/// the process, so such a binary should hold one test (or run its tests single-threaded).
pub struct CountingAllocator {
    allocations: AtomicUsize,
}

impl CountingAllocator {
    pub const fn new() -> Self {
        CountingAllocator { allocations: AtomicUsize::new(0) }
    }

    /// Allocations (including reallocations) since the process started.
    pub fn allocations(&self) -> usize {
        self.allocations.load(Ordering::SeqCst)
    }
}

impl Default for CountingAllocator {
    fn default() -> Self {
        Self::new()
    }
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.allocations.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        self.allocations.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        self.allocations.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}
