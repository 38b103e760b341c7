//! Loops compiled for the CPU they run on.
//!
//! The numeric loops over long slices (`tanh` over an activation matrix, Adam's update) have no
//! branches, so the compiler vectorizes them — but only as wide as the target allows, and the
//! default x86-64 target stops at SSE2's two `f64` lanes. [`simd_dispatch`] compiles such a loop
//! also for AVX-512 and for AVX2 (each with FMA) and picks the widest the CPU has at run time.
//! Rust fuses no multiply-add it is not asked to (`mul_add`), and an IEEE operation gives the
//! same result in any lane of any width, so the three versions are bitwise the same.

/// `fn name(args) = body;` defines `name`, which runs `body` (an expression over `args`)
/// compiled for AVX-512 + FMA, AVX2 + FMA or the baseline, the widest the CPU has.
macro_rules! simd_dispatch {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) = $body:expr;) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,fma")]
                fn avx512($($arg: $ty),*) {
                    $body
                }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) {
                    $body
                }
                if std::arch::is_x86_feature_detected!("fma") {
                    if std::arch::is_x86_feature_detected!("avx512f") {
                        // SAFETY: the CPU has just been checked for the features `avx512` needs.
                        return unsafe { avx512($($arg),*) };
                    }
                    if std::arch::is_x86_feature_detected!("avx2") {
                        // SAFETY: as above, for `avx2`.
                        return unsafe { avx2($($arg),*) };
                    }
                }
            }
            $body
        }
    };
}

pub(crate) use simd_dispatch;
