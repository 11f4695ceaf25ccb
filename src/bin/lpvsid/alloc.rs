//! The binary's allocator: the system allocator, counting the bytes held
//! while `lpvsid bench` measures a row (one relaxed load per allocation
//! otherwise), so the bench's peak column is the identification's own
//! heap peak rather than the growth of the process's resident memory.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};

pub(crate) struct Counting;

static ON: AtomicBool = AtomicBool::new(false);
/// Bytes allocated less bytes freed since `start` (negative where memory
/// from before is freed).
static LIVE: AtomicI64 = AtomicI64::new(0);
static PEAK: AtomicI64 = AtomicI64::new(0);

fn grow(by: usize) {
    let now = LIVE.fetch_add(by as i64, Ordering::Relaxed) + by as i64;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

fn shrink(by: usize) {
    LIVE.fetch_sub(by as i64, Ordering::Relaxed);
}

// SAFETY: every call is forwarded to `System` unchanged; the counters only
// observe the sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() && ON.load(Ordering::Relaxed) {
            grow(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() && ON.load(Ordering::Relaxed) {
            grow(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        if ON.load(Ordering::Relaxed) {
            shrink(layout.size());
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() && ON.load(Ordering::Relaxed) {
            if new_size >= layout.size() {
                grow(new_size - layout.size());
            } else {
                shrink(layout.size() - new_size);
            }
        }
        p
    }
}

/// Starts counting from zero.
fn start() {
    LIVE.store(0, Ordering::Relaxed);
    PEAK.store(0, Ordering::Relaxed);
    ON.store(true, Ordering::SeqCst);
}

/// The most bytes held at once since `start`; stops counting.
fn peak() -> u64 {
    ON.store(false, Ordering::SeqCst);
    PEAK.load(Ordering::Relaxed).max(0) as u64
}

/// The meter `lpvsid::bench` measures with.
pub(crate) const METER: lpvsid::bench::AllocationMeter = lpvsid::bench::AllocationMeter { start, peak };

/// Keeps freed memory in the process for the next allocation instead of
/// handing it back to the kernel (glibc on Linux; a no-op elsewhere).
///
/// By default glibc maps every block above 128 kB–32 MB afresh and unmaps
/// it when freed, and trims the heap's free top: the next buffer of that
/// size comes back zeroed, one page fault per 4 kB. On the 2-core
/// benchmark machine a fresh megabyte costs 0.5–0.6 ms to touch and a
/// reused one 0.1 ms (measured), and an identification at N = 10⁶
/// allocates and frees hundreds of megabytes. With blocks up to 1 GiB
/// taken from the heap and up to 2 GiB of its free top kept, the process
/// holds its peak until it exits: the price of a command-line run.
pub(crate) fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // glibc's <malloc.h>: M_TRIM_THRESHOLD = -1, M_MMAP_THRESHOLD = -3.
        unsafe extern "C" {
            fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
        }
        // SAFETY: mallopt only changes the allocator's thresholds; it is
        // called before any other thread exists. A refused setting
        // (return 0) leaves glibc's default, which is only slower.
        unsafe {
            mallopt(-3, 1 << 30);
            mallopt(-1, i32::MAX);
        }
    }
}
