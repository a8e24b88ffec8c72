//! Run-time choice of AVX-512 or AVX2 for the element-wise loops.
//!
//! The crate is compiled for the x86-64 baseline (SSE2: 4 lanes, no vector rounding), so that one
//! binary runs on every x86-64 CPU; `gemm` picks its own kernels at run time. The element-wise
//! loops (batch norm, ELU, SSIM, grid sampling, the Winograd transforms) are plain Rust that
//! the compiler vectorises; [`with_simd`] compiles such a loop twice more, inside
//! `#[target_feature]` functions for AVX-512F (16 lanes) and for AVX2 (8 lanes), and takes the
//! widest the CPU has. (A closure handed to a target-feature function is not reliably inlined
//! into it: the large ones stayed baseline code, seen in the disassembly; a named
//! `#[inline(always)]` function always is.) `avx512f` also enables FMA, but Rust never
//! contracts `a * b + c` into one rounding and no such loop calls `mul_add`, so every version
//! gives the same bits (checked per kernel in `norm_cpu`'s, `ssim_cpu`'s, `grid_cpu`'s and
//! `winograd`'s tests).

/// `with_simd! { fn name(args) -> R { body } }` defines `name`, which runs `body` compiled inside
/// a `#[target_feature(enable = "avx512f,avx2")]` function when the CPU has AVX-512F, inside an
/// `avx2` one when it has AVX2, and the baseline `body` otherwise. The body becomes an
/// `#[inline(always)]` function, so all of it (and the `#[inline(always)]` helpers it calls) is
/// compiled for that extension; it must be safe to call.
macro_rules! with_simd {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($a:ident: $t:ty),* $(,)?) $(-> $r:ty)? $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($a: $t),*) $(-> $r)? {
            #[allow(clippy::too_many_arguments)]
            #[inline(always)]
            fn body($($a: $t),*) $(-> $r)? $body
            #[cfg(target_arch = "x86_64")]
            if $crate::simd::has_avx512() {
                #[allow(clippy::too_many_arguments)]
                #[target_feature(enable = "avx512f,avx2")]
                unsafe fn wider($($a: $t),*) $(-> $r)? {
                    body($($a),*)
                }
                // SAFETY: the CPU has AVX-512F and AVX2 (checked just above).
                return unsafe { wider($($a),*) };
            }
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
pub(crate) use with_simd;

/// Whether the CPU has AVX-512F and AVX2 (detected once).
pub(crate) fn has_avx512() -> bool {
    #[cfg(test)]
    if tests::BASELINE_ONLY.load(std::sync::atomic::Ordering::SeqCst)
        || tests::NO_AVX512.load(std::sync::atomic::Ordering::SeqCst)
    {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static ON: OnceLock<bool> = OnceLock::new();
        *ON.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx2")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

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

    /// Set while [`baseline`] runs: every [`super::with_simd`] function takes the baseline.
    pub(crate) static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);
    /// Set while [`avx2_only`] runs: no [`super::with_simd`] function takes AVX-512.
    pub(crate) static NO_AVX512: AtomicBool = AtomicBool::new(false);
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

    /// Runs `f` (rayon tasks included) with every [`super::with_simd`] function in its baseline.
    /// Another test running meanwhile may take the baseline too, which changes its speed, never
    /// its bits.
    pub(crate) fn baseline<R>(f: impl FnOnce() -> R) -> R {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        BASELINE_ONLY.store(true, Ordering::SeqCst);
        let out = f();
        BASELINE_ONLY.store(false, Ordering::SeqCst);
        out
    }

    /// Runs `f` with AVX-512 switched off (AVX2 where the CPU has it, else the baseline), so
    /// that a CPU with AVX-512 checks its AVX2 version too.
    pub(crate) fn avx2_only<R>(f: impl FnOnce() -> R) -> R {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        NO_AVX512.store(true, Ordering::SeqCst);
        let out = f();
        NO_AVX512.store(false, Ordering::SeqCst);
        out
    }

    /// Runs `f` with the run-time choice (the widest extension the CPU has), never during a
    /// [`baseline`] or [`avx2_only`] run: the other side of a comparison with them.
    pub(crate) fn dispatched<R>(f: impl FnOnce() -> R) -> R {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        f()
    }

    /// The bits of a float slice, for exact comparisons.
    pub(crate) fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }
}
