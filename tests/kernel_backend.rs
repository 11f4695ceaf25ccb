//! The kernel-backend contract for the CPU f64 reference backend (the GPU
//! backend runs the same suite in tests/gpu.rs).

mod common;

use common::backend_suite::suite;
use lpvsid::kernel::CpuBackend;

#[test]
fn cpu_backend_contract() {
    // The CPU backend evaluates the entry formula itself: only the summation
    // order inside α·G differs (faer's blocked product), ~1e-16 relative.
    suite(&CpuBackend, 1e-14);
}
