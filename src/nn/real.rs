//! The floating-point types a network computes in.
//!
//! `f64` is the default everywhere: the chapters that check gradients against finite differences
//! or exact values need its precision. `f32` has twice the SIMD width — twice the multiply-adds
//! per instruction in a matrix product, twice the `tanh`s per loop iteration — and is the
//! precision CleanRL and Stable-Baselines3 train in; PPO can run its networks in it
//! (`PpoConfig::precision`).

use nalgebra::RealField;

/// A scalar type the networks compute in (`f64` or `f32`).
pub trait Real:
    RealField + Copy + serde::Serialize + serde::de::DeserializeOwned + Send + Sync + 'static
{
    /// `x` rounded to the nearest value of this type.
    fn cast_from_f64(x: f64) -> Self;

    /// This value as an `f64` (exact for both types).
    fn cast_to_f64(self) -> f64;

    /// `C ← α A B + β C` on strided column- or row-major storage: `matrixmultiply`'s packed
    /// `dgemm` for `f64`; for `f32`, a kernel without packing for the networks' small products
    /// (`m, k ≤ 256`, AVX2 and FMA), `sgemm` otherwise.
    ///
    /// # Safety
    ///
    /// The pointers and strides must describe an `m × k` matrix `A`, a `k × n` matrix `B` and an
    /// `m × n` matrix `C` inside live allocations, and `C` must not overlap `A` or `B`.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: Self,
        a: (*const Self, isize, isize),
        b: (*const Self, isize, isize),
        beta: Self,
        c: (*mut Self, isize, isize),
    );

    /// `x ← tanh(x)` for every element, vectorized ([`super::tanh_in_place`] for `f64`,
    /// [`super::tanh_in_place_f32`] for `f32`).
    fn tanh_in_place(xs: &mut [Self]);
}

impl Real for f64 {
    #[inline]
    fn cast_from_f64(x: f64) -> Self {
        x
    }

    #[inline]
    fn cast_to_f64(self) -> f64 {
        self
    }

    #[inline]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: f64,
        a: (*const f64, isize, isize),
        b: (*const f64, isize, isize),
        beta: f64,
        c: (*mut f64, isize, isize),
    ) {
        // SAFETY: the caller's contract is dgemm's.
        unsafe {
            matrixmultiply::dgemm(
                m, k, n, alpha, a.0, a.1, a.2, b.0, b.1, b.2, beta, c.0, c.1, c.2,
            )
        }
    }

    fn tanh_in_place(xs: &mut [f64]) {
        super::tanh_in_place(xs)
    }
}

impl Real for f32 {
    #[inline]
    fn cast_from_f64(x: f64) -> Self {
        x as f32
    }

    #[inline]
    fn cast_to_f64(self) -> f64 {
        f64::from(self)
    }

    #[inline]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: f32,
        a: (*const f32, isize, isize),
        b: (*const f32, isize, isize),
        beta: f32,
        c: (*mut f32, isize, isize),
    ) {
        // SAFETY: the caller's contract is the kernel's and sgemm's.
        unsafe {
            if super::small_gemm::try_gemm(m, k, n, alpha, a, b, beta, c) {
                return;
            }
            matrixmultiply::sgemm(
                m, k, n, alpha, a.0, a.1, a.2, b.0, b.1, b.2, beta, c.0, c.1, c.2,
            )
        }
    }

    fn tanh_in_place(xs: &mut [f32]) {
        super::tanh_in_place_f32(xs)
    }
}

/// The precision a network computes in, as a run's configuration names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Precision {
    /// Double precision, `f64` (53-bit significand): the default.
    #[default]
    F64,
    /// Single precision, `f32` (24-bit significand), as CleanRL and Stable-Baselines3 train.
    F32,
}

impl Precision {
    /// Both precisions.
    pub const ALL: [Precision; 2] = [Precision::F64, Precision::F32];

    /// Short name (CLI and logs).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}

crate::error::named_choice!(Precision, "precision");
