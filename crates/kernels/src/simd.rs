//! Run-time choice of AVX2 for the element-wise loops.
//!
//! The crate is compiled for the x86-64 baseline (SSE2: 4 lanes, no vector rounding), so that one
//! binary runs on every x86-64 CPU; `gemm` picks its own kernels at run time. The element-wise
//! loops (batch norm, ELU, SSIM, Winograd's input and gradient transforms) are plain Rust that
//! the compiler vectorises; [`with_avx2`]
//! compiles such a loop a second time inside a `#[target_feature(enable = "avx2")]` function and
//! takes that one when the CPU has AVX2, so it runs 8 lanes wide. (A closure handed to a
//! target-feature function is not reliably inlined into it: the large ones stayed baseline code,
//! seen in the disassembly; a named `#[inline(always)]` function always is.) FMA is not
//! enabled: Rust never contracts `a * b + c` into one rounding, so both versions give the same
//! bits (checked per kernel in
//! `norm_cpu`'s and `ssim_cpu`'s tests).

/// `with_avx2! { fn name(args) -> R { body } }` defines `name`, which runs `body` compiled inside
/// a `#[target_feature(enable = "avx2")]` function when the CPU has AVX2, and the baseline
/// `body` otherwise. The body becomes an `#[inline(always)]` function, so all of it (and the
/// `#[inline(always)]` helpers it calls) is compiled for AVX2; it must be safe to call.
macro_rules! with_avx2 {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($a:ident: $t:ty),* $(,)?) $(-> $r:ty)? $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($a: $t),*) $(-> $r)? {
            #[allow(clippy::too_many_arguments)]
            #[inline(always)]
            fn body($($a: $t),*) $(-> $r)? $body
            #[cfg(target_arch = "x86_64")]
            if $crate::simd::has_avx2() {
                #[allow(clippy::too_many_arguments)]
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($a: $t),*) $(-> $r)? {
                    body($($a),*)
                }
                // SAFETY: the CPU has AVX2 (checked just above).
                return unsafe { wide($($a),*) };
            }
            body($($a),*)
        }
    };
}
pub(crate) use with_avx2;

/// Whether the CPU has AVX2 (detected once).
pub(crate) fn has_avx2() -> bool {
    #[cfg(test)]
    if tests::BASELINE_ONLY.load(std::sync::atomic::Ordering::SeqCst) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static ON: OnceLock<bool> = OnceLock::new();
        *ON.get_or_init(|| std::arch::is_x86_feature_detected!("avx2"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[cfg(test)]
pub(crate) mod tests {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, Ordering};

    /// Set while [`baseline`] runs: every [`super::with_avx2`] function takes the baseline.
    pub(crate) static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

    /// Runs `f` (rayon tasks included) with every [`super::with_avx2`] function in its baseline.
    /// Another test running meanwhile may take the baseline too, which changes its speed, never
    /// its bits.
    pub(crate) fn baseline<R>(f: impl FnOnce() -> R) -> R {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        BASELINE_ONLY.store(true, Ordering::SeqCst);
        let out = f();
        BASELINE_ONLY.store(false, Ordering::SeqCst);
        out
    }

    /// Runs `f` with the run-time choice (AVX2 where the CPU has it), never during a
    /// [`baseline`] run: the other side of a comparison with it.
    pub(crate) fn dispatched<R>(f: impl FnOnce() -> R) -> R {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        f()
    }

    /// The bits of a float slice, for exact comparisons.
    pub(crate) fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }
}
