//! A vectorizable `tanh` for whole activation matrices.
//!
//! libm's `tanh` is a scalar call with branches, and was half of PPO's run time (`perf`). Here
//! `tanh(x) = sign(x) · (1 − 2 / (e^{2|x|} + 1))`, with `e^y` computed branch-free: `y = n ln 2 + r`
//! (Cody–Waite, `|r| ≤ ln 2 / 2`), `e^r` by its Taylor polynomial to degree 13 (truncation
//! `< 5·10⁻¹⁸` relative), and `2ⁿ` assembled from the exponent bits. Near 0 the odd Taylor series
//! `x − x³/3 + 2x⁵/15 − 17x⁷/315` keeps full relative accuracy. Measured against libm over
//! `[−25, 25]`: absolute error ≤ 2.3·10⁻¹⁶ (see `tests/numerics.rs`). NaN propagates.
//!
//! The loop has no branches or calls, so the compiler vectorizes it; it is compiled for AVX-512,
//! AVX2 and the baseline and picked at run time. Every lane does the same IEEE operations in the
//! same order (no fused multiply-add), so the result is bitwise the same on all three.

/// Above this, `1 − 2/(e^{2x} + 1)` rounds to exactly 1.
const SATURATION: f64 = 20.0;
/// Below this, the odd Taylor series is used (its first omitted term is `< 10⁻¹⁸` relative).
const SMALL: f64 = 0.01;

#[inline(always)]
fn exp_nonnegative(y: f64) -> f64 {
    const LN2_HI: f64 = 0.693_147_180_369_123_8; // ln 2 rounded to 32 significant bits
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10; // ln 2 − LN2_HI
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 · 2⁵²: adding it rounds to an integer
    let shifted = y * std::f64::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    // e^r = Σ r^k / k!, Horner from degree 13.
    let mut p = 1.0 / 6_227_020_800.0;
    for inv_factorial in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * r + inv_factorial;
    }
    // The low bits of `shifted` hold n; 2ⁿ has biased exponent n + 1023 (0 ≤ n ≤ 58 here).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let two_n = f64::from_bits(n_bits.wrapping_add(1023) << 52);
    p * two_n
}

/// `tanh(x)` by the scheme above (one value; [`tanh_in_place`] for slices).
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let ax = x.abs();
    let capped = if ax > SATURATION { SATURATION } else { ax };
    let e = exp_nonnegative(2.0 * capped);
    let large = 1.0 - 2.0 / (e + 1.0);
    let x2 = capped * capped;
    let small = capped * (1.0 + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0))));
    let t = if capped < SMALL { small } else { large };
    t.copysign(x)
}

#[inline(always)]
fn tanh_loop(xs: &mut [f64]) {
    for x in xs {
        *x = tanh(*x);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn tanh_avx512(xs: &mut [f64]) {
    tanh_loop(xs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tanh_avx2(xs: &mut [f64]) {
    tanh_loop(xs)
}

/// `x ← tanh(x)` for every element.
pub fn tanh_in_place(xs: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has just been checked for the feature the function needs.
            return unsafe { tanh_avx512(xs) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { tanh_avx2(xs) };
        }
    }
    tanh_loop(xs)
}

/// Above this, `1 − 2/(e^{2x} + 1)` rounds to exactly 1 in `f32`.
const SATURATION_F32: f32 = 9.5;
/// Below this, the odd Taylor series to `x⁹` is used in `f32` (its first omitted term is
/// `< 10⁻⁸` relative at the boundary), which keeps full relative accuracy where `1 − 2/(e^{2x}+1)`
/// would cancel.
const SMALL_F32: f32 = 0.25;

/// `e^y` for `0 ≤ y ≤ 19` in `f32`: the scheme of `exp_nonnegative` with Taylor degree 7
/// (truncation `< 6·10⁻⁹` relative, under half an `f32` ulp).
#[inline(always)]
fn exp_nonnegative_f32(y: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4; // ln 2 rounded to 12 significant bits
    const LN2_LO: f32 = -2.121_944_4e-4; // ln 2 − LN2_HI
    const ROUND: f32 = 12_582_912.0; // 1.5 · 2²³: adding it rounds to an integer
    let shifted = y * std::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    let mut p = 1.0 / 5_040.0;
    for inv_factorial in [
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * r + inv_factorial;
    }
    // The low bits of `shifted` hold n; 2ⁿ has biased exponent n + 127 (0 ≤ n ≤ 28 here).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let two_n = f32::from_bits(n_bits.wrapping_add(127) << 23);
    p * two_n
}

/// `tanh(x)` in `f32` by the same scheme as [`tanh`] (one value; [`tanh_in_place_f32`] for
/// slices). Measured against `f64`'s `tanh` over `[−12, 12]`: error ≤ 2.5·10⁻⁷ absolute and
/// 5·10⁻⁷ relative (see `tests/numerics.rs`).
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let ax = x.abs();
    let capped = if ax > SATURATION_F32 {
        SATURATION_F32
    } else {
        ax
    };
    let e = exp_nonnegative_f32(2.0 * capped);
    let large = 1.0 - 2.0 / (e + 1.0);
    let x2 = capped * capped;
    let small = capped
        * (1.0
            + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0 + x2 * (62.0 / 2835.0)))));
    let t = if capped < SMALL_F32 { small } else { large };
    t.copysign(x)
}

#[inline(always)]
fn tanh_loop_f32(xs: &mut [f32]) {
    for x in xs {
        *x = tanh_f32(*x);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn tanh_f32_avx512(xs: &mut [f32]) {
    tanh_loop_f32(xs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tanh_f32_avx2(xs: &mut [f32]) {
    tanh_loop_f32(xs)
}

/// `x ← tanh(x)` for every element of an `f32` slice.
pub fn tanh_in_place_f32(xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has just been checked for the feature the function needs.
            return unsafe { tanh_f32_avx512(xs) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { tanh_f32_avx2(xs) };
        }
    }
    tanh_loop_f32(xs)
}
