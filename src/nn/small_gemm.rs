//! The matrix product of the small `f32` networks, without packing.
//!
//! `matrixmultiply`'s `sgemm` copies ("packs") both operands into its kernel's layout on every
//! call. For the products of a 64-64 network (a 64 × 64 weight matrix times 4 to 128 columns)
//! the copy costs a third of the arithmetic, and the 1- and 2-row output layers run in kernels
//! 8 or 16 rows tall. Here `C = α A B + β C` is computed straight from the column-major
//! operands: a tile of 16 rows × 4 columns of `C` is held in eight AVX registers while the inner
//! index `p` runs, each step loading `A[i..i+16, p]` (contiguous) and broadcasting `B[p, j..j+4]`;
//! a shorter last tile masks its loads and stores. A transposed `A` (the backward pass's `Wᵀ Z̄`)
//! is first copied once into column-major order.
//!
//! Each entry `C[i, j]` is the fused multiply-add chain `Σ_p A[i, p] B[p, j]` in the order
//! `p = 0, 1, …`, whatever the tile it falls in, so a column of `C` depends on its own column of
//! `B` alone, bitwise: splitting a batch by columns over threads changes no result, and an
//! acting batch of 4 columns gives the same outputs as the same columns in a batch of 128.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// The largest `m` and `k` taken here: a network's layer widths. Larger products go to `sgemm`,
/// whose blocking keeps big operands in cache. The choice never depends on `n`, the batch, so
/// that a column's result does not depend on how many columns come with it.
const MAX_DIM: usize = 256;

/// `C ← α A B + β C` (with `β = 0`, `C` is not read) if this kernel takes the product: an
/// x86-64 CPU with AVX2 and FMA, `C` column-major, `m, k ≤ 256`. Returns false, having done
/// nothing, otherwise.
///
/// # Safety
///
/// As [`super::Real::gemm_raw`]: the pointers and strides describe an `m × k` matrix `A`, a
/// `k × n` matrix `B` and an `m × n` matrix `C` inside live allocations, `C` not overlapping
/// them.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn try_gemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: (*const f32, isize, isize),
    b: (*const f32, isize, isize),
    beta: f32,
    c: (*mut f32, isize, isize),
) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        let takes = c.1 == 1
            && m <= MAX_DIM
            && k <= MAX_DIM
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma");
        if !takes {
            return false;
        }
        if m == 0 || n == 0 {
            return true;
        }
        // A with unit row stride is read in place; otherwise (a transpose) it is copied into
        // column-major order first, `m · k` values against the `m · k · n` multiply-adds.
        let copied: Vec<f32>;
        let (a_ptr, lda) = if a.1 == 1 {
            (a.0, a.2)
        } else {
            let mut column_major = vec![0.0f32; m * k];
            for (p, column) in column_major.chunks_exact_mut(m).enumerate() {
                // SAFETY: row 0 of column p lies inside A, and each step below moves down a
                // row of it (the caller vouches for A's strides).
                let start = unsafe { a.0.offset(p as isize * a.2) };
                for (i, x) in column.iter_mut().enumerate() {
                    *x = unsafe { *start.offset(i as isize * a.1) };
                }
            }
            copied = column_major;
            (copied.as_ptr(), m as isize)
        };
        // SAFETY: the CPU has AVX2 and FMA (checked above); A is column-major with leading
        // dimension `lda`, B and C as the caller describes them, C with unit row stride.
        unsafe { kernel(m, k, n, alpha, (a_ptr, lda), b, beta, (c.0, c.2)) };
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (m, k, n, alpha, a, b, beta, c);
        false
    }
}

/// Every tile of `C`, column blocks of 4 outside, row blocks of 16 inside.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn kernel(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    (a, lda): (*const f32, isize),
    (b, rsb, csb): (*const f32, isize, isize),
    beta: f32,
    (c, ldc): (*mut f32, isize),
) {
    let mut j = 0;
    while j < n {
        let cols = (n - j).min(4);
        let mut i = 0;
        while i < m {
            let rows = (m - i).min(16);
            // SAFETY: the tile's rows i..i+rows and columns j..j+cols lie inside C, its A rows
            // inside A and its B columns inside B.
            unsafe {
                let t = Tile {
                    rows,
                    k,
                    a: a.add(i),
                    lda,
                    b: b.offset(j as isize * csb),
                    rsb,
                    csb,
                    c: c.offset(i as isize + j as isize * ldc),
                    ldc,
                    alpha,
                    beta,
                };
                match (rows > 8, cols) {
                    (true, 4) => t.run::<2, 4>(),
                    (true, 3) => t.run::<2, 3>(),
                    (true, 2) => t.run::<2, 2>(),
                    (true, _) => t.run::<2, 1>(),
                    (false, 4) => t.run::<1, 4>(),
                    (false, 3) => t.run::<1, 3>(),
                    (false, 2) => t.run::<1, 2>(),
                    (false, _) => t.run::<1, 1>(),
                }
            }
            i += rows;
        }
        j += cols;
    }
}

/// One tile of `C`: `rows ≤ 8 · V` rows (in `V` vectors of 8 lanes) and `N` columns.
#[cfg(target_arch = "x86_64")]
struct Tile {
    rows: usize,
    k: usize,
    a: *const f32,
    lda: isize,
    b: *const f32,
    rsb: isize,
    csb: isize,
    c: *mut f32,
    ldc: isize,
    alpha: f32,
    beta: f32,
}

#[cfg(target_arch = "x86_64")]
impl Tile {
    /// `C_tile ← α Σ_p A[:, p] B[p, :] + β C_tile`, the sum over `p` in order, one fused
    /// multiply-add per entry and step.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn run<const V: usize, const N: usize>(&self) {
        // SAFETY (whole body): the caller's tile lies inside A, B and C; the last vector's
        // lanes past `rows` are masked out of every load and store.
        unsafe {
            let mut masks = [_mm256_setzero_si256(); V];
            for (v, mask) in masks.iter_mut().enumerate() {
                *mask = lane_mask(self.rows, v);
            }
            let full = self.rows == 8 * V;
            let mut acc = [[_mm256_setzero_ps(); V]; N];
            let mut av = [_mm256_setzero_ps(); V];
            for p in 0..self.k {
                let col = self.a.offset(p as isize * self.lda);
                for (v, a_v) in av.iter_mut().enumerate() {
                    *a_v = if full || v + 1 < V {
                        _mm256_loadu_ps(col.add(8 * v))
                    } else {
                        _mm256_maskload_ps(col.add(8 * v), masks[v])
                    };
                }
                let row = self.b.offset(p as isize * self.rsb);
                for (jj, acc_j) in acc.iter_mut().enumerate() {
                    let bv = _mm256_set1_ps(*row.offset(jj as isize * self.csb));
                    for (acc_jv, a_v) in acc_j.iter_mut().zip(&av) {
                        *acc_jv = _mm256_fmadd_ps(*a_v, bv, *acc_jv);
                    }
                }
            }
            let (alpha, beta) = (_mm256_set1_ps(self.alpha), _mm256_set1_ps(self.beta));
            for (jj, acc_j) in acc.iter().enumerate() {
                let out = self.c.offset(jj as isize * self.ldc);
                for (v, acc_jv) in acc_j.iter().enumerate() {
                    let dst = out.add(8 * v);
                    let whole = full || v + 1 < V;
                    let mut r = _mm256_mul_ps(alpha, *acc_jv);
                    if self.beta != 0.0 {
                        let old = if whole {
                            _mm256_loadu_ps(dst)
                        } else {
                            _mm256_maskload_ps(dst, masks[v])
                        };
                        r = _mm256_fmadd_ps(beta, old, r);
                    }
                    if whole {
                        _mm256_storeu_ps(dst, r);
                    } else {
                        _mm256_maskstore_ps(dst, masks[v], r);
                    }
                }
            }
        }
    }
}

/// The lanes of vector `v` (rows `8v .. 8v + 8`) that lie below `rows`: all ones where they do.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn lane_mask(rows: usize, v: usize) -> __m256i {
    let valid = rows.saturating_sub(8 * v).min(8) as i32;
    let mut lanes = [0i32; 8];
    for (l, lane) in lanes.iter_mut().enumerate() {
        if (l as i32) < valid {
            *lane = -1;
        }
    }
    // SAFETY: an unaligned load of eight i32 from a local array.
    unsafe { _mm256_loadu_si256(lanes.as_ptr().cast()) }
}
