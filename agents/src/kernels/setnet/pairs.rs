//! The set kernels whose rows are 8 wide, two rows to a 16-lane vector, and the transpose: the
//! output layer and its weight gradient as pair products (each element `sgemm`'s chain, see
//! [`super`]), and a 16 x 16 block transpose. Written for AVX-512 alone (their permutes have
//! no generic form), on pulp's `V4` token, whose intrinsics are safe to call; only the loads
//! and stores through pointers are `unsafe`.

use super::{on_v4, KC, OUTPUTS};
use pulp::x86::V4;
use std::arch::x86_64::{__m512, __m512i, __mmask16};

on_v4!(OutputLayer => output_layer, OutputGradient => output_gradient, Transpose => transpose);

/// The lanes of the 16-wide vector starting at column `j` of a row of `n` columns.
fn lanes(j: usize, n: usize) -> __mmask16 {
    let left = n.saturating_sub(j);
    if left >= 16 {
        0xffff
    } else {
        ((1u32 << left) - 1) as __mmask16
    }
}

/// The lanes `mask` of the 16 floats at `data[at..]`, the others 0.
///
/// # Safety
/// The masked lanes are inside `data` (checked in debug builds up to the highest lane).
#[inline(always)]
unsafe fn load(s: V4, mask: __mmask16, data: &[f32], at: usize) -> __m512 {
    debug_assert!(mask == 0 || at + 16 - mask.leading_zeros() as usize <= data.len(), "load at {at} of {}", data.len());
    // SAFETY: the masked lanes are inside `data` (the caller's promise)
    unsafe { s.avx512f._mm512_maskz_loadu_ps(mask, data.as_ptr().wrapping_add(at)) }
}

/// Stores the lanes `mask` of `x` at `data[at..]`.
///
/// # Safety
/// As for [`load`].
#[inline(always)]
unsafe fn store(s: V4, mask: __mmask16, data: &mut [f32], at: usize, x: __m512) {
    debug_assert!(mask == 0 || at + 16 - mask.leading_zeros() as usize <= data.len(), "store at {at} of {}", data.len());
    // SAFETY: the masked lanes are inside `data` (the caller's promise), borrowed mutably
    unsafe { s.avx512f._mm512_mask_storeu_ps(data.as_mut_ptr().wrapping_add(at), mask, x) }
}

/// The 16 floats at `data[at..]`, by a plain load (the masked one is slower where it crosses
/// a cache line).
///
/// # Safety
/// `data[at..at + 16]` is inside `data`.
#[inline(always)]
unsafe fn load_all(s: V4, data: &[f32], at: usize) -> __m512 {
    debug_assert!(at + 16 <= data.len(), "load at {at} of {}", data.len());
    // SAFETY: the caller's promise
    unsafe { s.avx512f._mm512_loadu_ps(data.as_ptr().wrapping_add(at)) }
}

/// Stores the 16 floats of `x` at `data[at..]`.
///
/// # Safety
/// As for [`load_all`].
#[inline(always)]
unsafe fn store_all(s: V4, data: &mut [f32], at: usize, x: __m512) {
    debug_assert!(at + 16 <= data.len(), "store at {at} of {}", data.len());
    // SAFETY: the caller's promise; `data` is borrowed mutably
    unsafe { s.avx512f._mm512_storeu_ps(data.as_mut_ptr().wrapping_add(at), x) }
}

/// The index vector of 16 lanes.
fn index(i: [i32; 16]) -> __m512i {
    pulp::cast(i)
}

/// Lane 2 t + s of a pair vector holds column t of row s of a pair of 8-wide rows; this brings
/// it to lane 8 s + t, the two rows one after the other.
#[inline(always)]
fn unpair(s: V4, x: __m512) -> __m512 {
    s.avx512f._mm512_permutexvar_ps(index([0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5, 7, 9, 11, 13, 15]), x)
}

/// The 8 floats at `data[at..]` in lanes 2 t and 2 t + 1.
///
/// # Safety
/// `data[at..at + 8]` is inside `data`.
#[inline(always)]
unsafe fn doubled(s: V4, data: &[f32], at: usize) -> __m512 {
    // SAFETY: the caller's promise
    let x = unsafe { load(s, 0xff, data, at) };
    s.avx512f._mm512_permutexvar_ps(index([0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7]), x)
}

/// The two floats at `data[at..]` in every pair of lanes.
///
/// # Safety
/// `data[at..at + 2]` is inside `data`.
#[inline(always)]
unsafe fn pair(s: V4, data: &[f32], at: usize) -> __m512 {
    debug_assert!(at + 2 <= data.len(), "pair at {at} of {}", data.len());
    // SAFETY: the caller's promise; an unaligned read
    let two = unsafe { data.as_ptr().wrapping_add(at).cast::<f64>().read_unaligned() };
    s.avx512f._mm512_castpd_ps(s.avx512f._mm512_set1_pd(two))
}

/// The operands of [`super::output_layer()`], as it checks and sizes them: q (n x 8) = b_o +
/// H W_o with H n x h (`hidden`), `pairs` (for H's rows interleaved in pairs) and `wd` (for
/// W_o's rows doubled).
pub(super) struct OutputLayer<'a> {
    pub n: usize,
    pub h: usize,
    pub hidden: &'a [f32],
    pub wo: &'a [f32],
    pub bo: &'a [f32],
    pub q: &'a mut [f32],
    pub pairs: &'a mut [f32],
    pub wd: &'a mut [f32],
}

/// The output layer as pair products.
///
/// # Safety
/// The operands as [`super::output_layer()`] checks and sizes them.
#[inline(always)]
unsafe fn output_layer(s: V4, op: OutputLayer) {
    let OutputLayer { n, h, hidden, wo, bo, q, pairs, wd } = op;
    let f = s.avx512f;
    // rows 2 t and 2 t + 1 of H interleaved (a missing last row as zeros)
    let (lo, hi) = (
        index([0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23]),
        index([8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31]),
    );
    for t in 0..n.div_ceil(2) {
        for i in (0..h).step_by(16) {
            let mask = lanes(i, h);
            // SAFETY: rows 2 t and 2 t + 1 (when there is one) of H, columns inside h; the
            // interleaved pair inside `pairs` (n rounded up to pairs, times h)
            unsafe {
                let a = load(s, mask, hidden, 2 * t * h + i);
                let b = if 2 * t + 1 < n { load(s, mask, hidden, (2 * t + 1) * h + i) } else { f._mm512_setzero_ps() };
                let (to, both) = (2 * t * h + 2 * i, 2 * (h - i).min(16));
                store(s, lanes(0, both), pairs, to, f._mm512_permutex2var_ps(a, lo, b));
                if both > 16 {
                    store(s, lanes(16, both), pairs, to + 16, f._mm512_permutex2var_ps(a, hi, b));
                }
            }
        }
    }
    for i in 0..h {
        // SAFETY: row i of W_o (h x 8) and of `wd` (h x 16)
        unsafe { store_all(s, wd, 16 * i, doubled(s, wo, OUTPUTS * i)) };
    }
    // SAFETY: b_o has 8 entries
    let bias = unsafe { doubled(s, bo, 0) };
    let op = PairOp { k: h, a: pairs, ld: 2 * h, step: 2, b: wd, bias: Some(bias) };
    // SAFETY: n rows of q of 8; the pairs of A and the rows of B as laid out above
    unsafe { pair_tiles::<false>(s, &op, q, n) };
}

/// The operands of [`super::output_gradient()`], as it checks them: g (h x 8) = H^T dq with H
/// n x h (`hidden`) and dq n x 8.
pub(super) struct OutputGradient<'a> {
    pub n: usize,
    pub h: usize,
    pub hidden: &'a [f32],
    pub dq: &'a [f32],
    pub g: &'a mut [f32],
}

/// The output layer's weight gradient as a pair product.
///
/// # Safety
/// The operands as [`super::output_gradient()`] checks them.
#[inline(always)]
unsafe fn output_gradient(s: V4, op: OutputGradient) {
    let OutputGradient { n, h, hidden, dq, g } = op;
    let op = PairOp { k: n, a: hidden, ld: 2, step: h, b: dq, bias: None };
    // SAFETY: the caller's promise: H is n x h, dq n x 8, g h x 8
    unsafe { pair_tiles::<true>(s, &op, g, h) };
}

/// A product whose output rows are 8 wide, two rows per vector (lanes 2 t + s): out rows 2 u
/// and 2 u + 1 = sum over p of (the pair of A for u at step p) x (row p of B doubled).
struct PairOp<'a> {
    /// Steps p.
    k: usize,
    /// The pair of A for u at step p is at `a[u * ld + p * step..]`.
    a: &'a [f32],
    ld: usize,
    step: usize,
    /// Row p of B: 16 floats already doubled at `b[16 p..]` (`bias` given), else 8 at `b[8 p..]`.
    b: &'a [f32],
    /// C = ab + bias (doubled), else C = ab.
    bias: Option<__m512>,
}

/// Every output row of a pair product into `c` (rows of 8) with `rows` output rows: 16 pairs
/// per tile, then one by one, then a single last row.
///
/// # Safety
/// The operands of `op` hold every pair and row the product reads; `c` holds `rows` rows.
#[inline(always)]
unsafe fn pair_tiles<const B_RAW: bool>(s: V4, op: &PairOp, c: &mut [f32], rows: usize) {
    let np = rows / 2;
    let mut u = 0;
    // SAFETY: the caller's promise, for output rows below `rows`
    unsafe {
        while u + 16 <= np {
            pair_tile::<16, B_RAW, false>(s, op, c, u);
            u += 16;
        }
        while u < np {
            pair_tile::<1, B_RAW, false>(s, op, c, u);
            u += 1;
        }
        if rows % 2 == 1 {
            pair_tile::<1, B_RAW, true>(s, op, c, np);
        }
    }
}

/// Output row pairs u0 .. u0 + R: per k-block each element's chain of fused multiply-adds from
/// +0 in the order of p, then C. B_RAW: B rows of 8 to be doubled (else already doubled);
/// SINGLE: the pair is one last row alone.
///
/// # Safety
/// As for [`pair_tiles`], for the rows of these pairs.
#[inline(always)]
unsafe fn pair_tile<const R: usize, const B_RAW: bool, const SINGLE: bool>(s: V4, op: &PairOp, c: &mut [f32], u0: usize) {
    let f = s.avx512f;
    let zero = f._mm512_setzero_ps();
    let mut partial = [zero; R];
    let mut p0 = 0;
    while p0 < op.k {
        let kc = (op.k - p0).min(KC);
        let mut acc = [zero; R];
        for p in p0..p0 + kc {
            // SAFETY: row p of B (the caller's promise)
            let bv = unsafe {
                if B_RAW {
                    doubled(s, op.b, 8 * p)
                } else {
                    load_all(s, op.b, 16 * p)
                }
            };
            for (u, acc) in acc.iter_mut().enumerate() {
                let at = (u0 + u) * op.ld + p * op.step;
                // a single last row: its value in every lane, the other row's lanes are not
                // stored
                // SAFETY: the pair (or the single value) of A for u0 + u at step p (the
                // caller's promise)
                let av = unsafe {
                    if SINGLE {
                        f._mm512_set1_ps(super::lanes::get(op.a, at))
                    } else {
                        pair(s, op.a, at)
                    }
                };
                *acc = f._mm512_fmadd_ps(av, bv, *acc);
            }
        }
        let (first, last) = (p0 == 0, p0 + kc == op.k);
        for u in 0..R {
            let x = if first {
                match op.bias {
                    Some(bias) => f._mm512_add_ps(acc[u], bias),
                    None => acc[u],
                }
            } else {
                f._mm512_add_ps(acc[u], partial[u])
            };
            if last {
                let mask = if SINGLE { 0x00ff } else { 0xffff };
                // SAFETY: output rows 2 (u0 + u) and the next (the caller's promise; only the
                // first when SINGLE)
                unsafe { store(s, mask, c, 16 * (u0 + u), unpair(s, x)) };
            } else {
                partial[u] = x;
            }
        }
        p0 += kc;
    }
}

/// The operands of [`super::transpose()`], as it checks them: dst[c * ldd + r] = src[r * lds +
/// c] for r < rows, c < cols.
pub(super) struct Transpose<'a> {
    pub rows: usize,
    pub cols: usize,
    pub src: &'a [f32],
    pub lds: usize,
    pub dst: &'a mut [f32],
    pub ldd: usize,
}

/// The transpose by 16 x 16 blocks.
///
/// # Safety
/// The operands as [`super::transpose()`] checks them.
#[inline(always)]
unsafe fn transpose(s: V4, op: Transpose) {
    let Transpose { rows, cols, src, lds, dst, ldd } = op;
    for r0 in (0..rows).step_by(16) {
        for c0 in (0..cols).step_by(16) {
            let (nr, nc) = ((rows - r0).min(16), (cols - c0).min(16));
            let mut x = [s.avx512f._mm512_setzero_ps(); 16];
            if nr == 16 && nc == 16 {
                for (r, x) in x.iter_mut().enumerate() {
                    // SAFETY: row r0 + r of src, columns c0 .. c0 + 16 (the caller's promise)
                    *x = unsafe { load_all(s, src, (r0 + r) * lds + c0) };
                }
                for (c, y) in transpose16(s, x).iter().enumerate() {
                    // SAFETY: row c0 + c of dst, columns r0 .. r0 + 16 (the caller's promise)
                    unsafe { store_all(s, dst, (c0 + c) * ldd + r0, *y) };
                }
                continue;
            }
            for (r, x) in x.iter_mut().enumerate().take(nr) {
                // SAFETY: row r0 + r of src, columns c0 .. c0 + nc (the caller's promise)
                *x = unsafe { load(s, lanes(0, nc), src, (r0 + r) * lds + c0) };
            }
            for (c, y) in transpose16(s, x).iter().enumerate().take(nc) {
                // SAFETY: row c0 + c of dst, columns r0 .. r0 + nr (the caller's promise)
                unsafe { store(s, lanes(0, nr), dst, (c0 + c) * ldd + r0, *y) };
            }
        }
    }
}

/// The transpose of a 16 x 16 block held as 16 rows.
#[inline(always)]
fn transpose16(s: V4, r: [__m512; 16]) -> [__m512; 16] {
    let f = s.avx512f;
    // t: pairs of rows interleaved by element; u[4 g + c], lane L: column 4 L + c of rows
    // 4 g .. 4 g + 3
    let mut t = [f._mm512_setzero_ps(); 16];
    for g in 0..8 {
        t[2 * g] = f._mm512_unpacklo_ps(r[2 * g], r[2 * g + 1]);
        t[2 * g + 1] = f._mm512_unpackhi_ps(r[2 * g], r[2 * g + 1]);
    }
    let mut u = [f._mm512_setzero_ps(); 16];
    for g in 0..4 {
        let pd = |x: __m512| f._mm512_castps_pd(x);
        let (a, b, c, d) = (pd(t[4 * g]), pd(t[4 * g + 1]), pd(t[4 * g + 2]), pd(t[4 * g + 3]));
        u[4 * g] = f._mm512_castpd_ps(f._mm512_unpacklo_pd(a, c));
        u[4 * g + 1] = f._mm512_castpd_ps(f._mm512_unpackhi_pd(a, c));
        u[4 * g + 2] = f._mm512_castpd_ps(f._mm512_unpacklo_pd(b, d));
        u[4 * g + 3] = f._mm512_castpd_ps(f._mm512_unpackhi_pd(b, d));
    }
    let mut out = [f._mm512_setzero_ps(); 16];
    for c in 0..4 {
        let v = f._mm512_shuffle_f32x4::<0x88>(u[c], u[4 + c]);
        let w = f._mm512_shuffle_f32x4::<0xdd>(u[c], u[4 + c]);
        let v2 = f._mm512_shuffle_f32x4::<0x88>(u[8 + c], u[12 + c]);
        let w2 = f._mm512_shuffle_f32x4::<0xdd>(u[8 + c], u[12 + c]);
        out[c] = f._mm512_shuffle_f32x4::<0x88>(v, v2);
        out[8 + c] = f._mm512_shuffle_f32x4::<0xdd>(v, v2);
        out[4 + c] = f._mm512_shuffle_f32x4::<0x88>(w, w2);
        out[12 + c] = f._mm512_shuffle_f32x4::<0xdd>(w, w2);
    }
    out
}
