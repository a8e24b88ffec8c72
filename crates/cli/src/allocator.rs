//! The process's allocator policy: glibc's `malloc` keeps the memory it is given back for
//! reuse, instead of returning every large block to the kernel.
//!
//! Why: glibc serves blocks above its mmap threshold (at most 32 MB) with a fresh `mmap` and
//! unmaps them on `free`, so every large activation and gradient of a training step lands on
//! fresh pages, and each fresh page costs a fault on first touch: about 60 ms for a 47 MB buffer
//! written from two threads on the AVX-512 machine of 2026-12-24, against 2 ms to write it
//! again once mapped (docs/benchmarks.md). With mmap off and the heap never trimmed, the step's
//! buffers reuse the pages of the step before. The cost is that the process keeps its peak heap
//! until it exits, which a trainer or benchmark reaches every step anyway.
//!
//! `BASEBOOST_MALLOC=system` leaves glibc's defaults (how the benchmarks compare both).

/// Applies the policy (glibc on Linux only; elsewhere, or with `BASEBOOST_MALLOC=system`,
/// nothing changes). Call it first in `main`, before other threads allocate.
#[allow(unsafe_code)]
pub fn keep_freed_memory() {
    if std::env::var("BASEBOOST_MALLOC").as_deref() == Ok("system") {
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; it is called before any other thread
    // exists, and its failure (a 0 return) leaves glibc's defaults, which are also correct.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX);
    }
}
