//! A vectorizable `tanh` for whole activation matrices.
//!
//! libm's `tanh` is a scalar call with branches, and was half of PPO's run time (`perf`). Here
//! `tanh(x) = sign(x) · (1 − 2 / (e^{2|x|} + 1))`, with `e^y` computed branch-free: `y = n ln 2 + r`
//! (Cody–Waite, `|r| ≤ ln 2 / 2`), `e^r` by its Taylor polynomial to degree 13 (truncation
//! `< 5·10⁻¹⁸` relative), and `2ⁿ` assembled from the exponent bits. Near 0 the odd Taylor series
//! `x − x³/3 + 2x⁵/15 − 17x⁷/315` keeps full relative accuracy. Measured against libm over
//! `[−25, 25]`: absolute error ≤ 2.3·10⁻¹⁶ (see `tests/numerics.rs`). NaN propagates.
//!
//! The single-precision `tanh` (PPO's fast path) takes `tanh |x| = m / (m + 2)` with
//! `m = e^{2|x|} − 1` instead, which needs no separate series near 0, and fuses its multiply-adds:
//! about half the operations.
//!
//! The loops have no branches or calls, so the compiler vectorizes them, for the widest vectors
//! the CPU has (`crate::simd`). Every lane does the same IEEE operations in the same order —
//! `f64` with no fused multiply-add, `f32` with explicit ones (`mul_add`, exactly rounded
//! everywhere) — so the result is bitwise the same on every CPU.

use crate::simd::simd_dispatch;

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

/// Above this, `tanh` rounds to exactly 1 in `f32`.
const SATURATION_F32: f32 = 9.5;

/// `e^y − 1` for `0 ≤ y ≤ 19` in `f32`, with full relative accuracy near 0: `y = n ln 2 + r`
/// as in `exp_nonnegative`, `q = e^r − 1` by its Taylor polynomial `r + r²/2! + … + r⁷/7!`
/// (truncation `< 2·10⁻⁸` relative), then `e^y − 1 = 2ⁿ q + (2ⁿ − 1)`. The multiply-adds are
/// fused (`mul_add`: one rounding each, the same on every CPU).
#[inline(always)]
fn exp_m1_nonnegative_f32(y: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4; // ln 2 rounded to 12 significant bits
    const LN2_LO: f32 = -2.121_944_4e-4; // ln 2 − LN2_HI
    const ROUND: f32 = 12_582_912.0; // 1.5 · 2²³: adding it rounds to an integer
    let shifted = y.mul_add(std::f32::consts::LOG2_E, ROUND);
    let n = shifted - ROUND;
    let r = n.mul_add(-LN2_LO, n.mul_add(-LN2_HI, y));
    let mut p: f32 = 1.0 / 5_040.0;
    for inv_factorial in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0] {
        p = p.mul_add(r, inv_factorial);
    }
    let q = p * r;
    // The low bits of `shifted` hold n; 2ⁿ has biased exponent n + 127 (0 ≤ n ≤ 28 here).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let two_n = f32::from_bits(n_bits.wrapping_add(127) << 23);
    two_n.mul_add(q, two_n - 1.0)
}

/// `tanh(x)` in `f32` (one value; [`tanh_in_place_f32`] for slices): `tanh |x| = m / (m + 2)`
/// with `m = e^{2|x|} − 1`, which cancels nowhere, so one formula serves the whole range, with no
/// branch for small `x`. Measured against `f64`'s `tanh` over `[−12, 12]`: error ≤ 8.8·10⁻⁸
/// absolute and 1.8·10⁻⁷ relative (see `tests/numerics.rs`).
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let ax = x.abs();
    let capped = if ax > SATURATION_F32 {
        SATURATION_F32
    } else {
        ax
    };
    let m = exp_m1_nonnegative_f32(2.0 * capped);
    (m / (m + 2.0)).copysign(x)
}

simd_dispatch! {
    /// `x ← tanh(x)` for every element.
    pub fn tanh_in_place(xs: &mut [f64]) = for x in xs.iter_mut() {
        *x = tanh(*x);
    };
}

simd_dispatch! {
    /// `x ← tanh(x)` for every element of an `f32` slice.
    pub fn tanh_in_place_f32(xs: &mut [f32]) = for x in xs.iter_mut() {
        *x = tanh_f32(*x);
    };
}
