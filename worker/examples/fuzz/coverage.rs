//! SanitizerCoverage callbacks (edge counters when the binary is built with
//! `-Cpasses=sancov-module … -sanitizer-coverage-trace-pc-guard`; never
//! called otherwise) and an allocator that fails the run on any single
//! request over [`MAX_ALLOCATION`] — the "unbounded allocation" check.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};

static TOTAL: AtomicU64 = AtomicU64::new(0);
static HIT: AtomicU64 = AtomicU64::new(0);
static INSTRUMENTED: AtomicBool = AtomicBool::new(false);
/// One flag per edge guard (guards are numbered 1..=TOTAL).
static SEEN: [AtomicU8; 1 << 20] = [const { AtomicU8::new(0) }; 1 << 20];

/// # Safety
/// Called by the instrumentation with the bounds of a guard array.
#[no_mangle]
pub unsafe extern "C" fn __sanitizer_cov_trace_pc_guard_init(start: *mut u32, stop: *mut u32) {
    if start == stop || unsafe { *start } != 0 {
        return;
    }
    INSTRUMENTED.store(true, Ordering::Relaxed);
    let mut p = start;
    while p < stop {
        let n = TOTAL.fetch_add(1, Ordering::Relaxed) + 1;
        unsafe { *p = n.min(SEEN.len() as u64 - 1) as u32 };
        p = unsafe { p.add(1) };
    }
}

/// # Safety
/// Called by the instrumentation on every edge with that edge's guard.
#[no_mangle]
pub unsafe extern "C" fn __sanitizer_cov_trace_pc_guard(guard: *mut u32) {
    let g = unsafe { *guard } as usize;
    if g != 0 && SEEN[g].swap(1, Ordering::Relaxed) == 0 {
        HIT.fetch_add(1, Ordering::Relaxed);
    }
}

pub fn edges() -> u64 {
    HIT.load(Ordering::Relaxed)
}

pub fn total_edges() -> u64 {
    TOTAL.load(Ordering::Relaxed)
}

pub fn instrumented() -> bool {
    INSTRUMENTED.load(Ordering::Relaxed)
}

/// No single allocation may exceed this: inputs of a few kilobytes that
/// ask for more are an unbounded allocation.
pub const MAX_ALLOCATION: usize = 4 << 30;

pub struct BoundedAlloc;

unsafe impl GlobalAlloc for BoundedAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        check(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        check(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        check(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

fn check(size: usize) {
    if size > MAX_ALLOCATION {
        // no allocation (and no panic machinery) from inside the allocator
        let msg = b"FAILED: an input asked for one allocation over 4 GiB (unbounded allocation)\n";
        unsafe { libc_write(msg) };
        std::process::abort();
    }
}

unsafe fn libc_write(msg: &[u8]) {
    use std::io::Write;
    let _ = std::io::stderr().write_all(msg);
}
