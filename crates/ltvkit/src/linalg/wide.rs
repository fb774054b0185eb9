//! The per-step factorizations compiled a second time for AVX2, chosen at run time.
//!
//! The kernels spell out their sums lane by lane, and Rust never fuses a multiply and an add
//! on its own, so the AVX2 build does the same operations in the same order as the baseline
//! (SSE2) one: the same bits. The element-wise updates run four lanes to an instruction; the
//! four partial sums of the inner products stay two to a register (the auto-vectorizer's
//! choice), so these kernels gain from AVX2 less than the lane count suggests.

/// Runs `kernel`, compiled with AVX2 enabled where the CPU has it (the kernel and what it
/// inlines; mark its inner loops `#[inline(always)]`).
#[inline(always)]
pub(crate) fn with_avx2<R>(kernel: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        fn avx2<R>(kernel: impl FnOnce() -> R) -> R {
            kernel()
        }
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { avx2(kernel) };
    }
    kernel()
}
