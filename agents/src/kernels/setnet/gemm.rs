//! The set kernels' matrix product: C = A B in tiles of registers, each element the chain of
//! `sgemm` (fused multiply-adds from +0 in the order of p, per k-block of [`KC`]) and then the
//! same combination with C (see [`super`]), written once over the instruction set.

use super::lanes::{get, load, parts, store, Part};
use super::{on_v4, Finish, Init, Strided, FEATURES, KC};
use pulp::Simd;

/// The operands of one product, as [`super::gemm()`] checks them: C (m x n) from A (m x k) and
/// B (k x n).
pub(super) struct Gemm<'a> {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a: Strided<'a>,
    pub b: &'a [f32],
    pub ldb: usize,
    pub c: &'a mut [f32],
    pub ldc: usize,
    pub init: Init<'a>,
    pub finish: Finish<'a>,
}

on_v4!(Gemm => gemm);

/// C of `op`: panels of up to four vectors of columns.
///
/// # Safety
/// The operands of `op` are as [`super::gemm()`] checks them: every element the strides
/// address (m rows, k steps, n columns) inside its slice, k > 0.
#[inline(always)]
pub(super) unsafe fn gemm<S: Simd>(s: S, mut op: Gemm) {
    let (m, n, op) = (op.m, op.n, &mut op);
    let lanes = S::F32_LANES;
    let mut j0 = 0;
    while j0 < n {
        let cols = (n - j0).min(4 * lanes);
        // SAFETY: the caller's promise, passed on
        unsafe {
            match (cols.div_ceil(lanes), op.k == FEATURES) {
                (1, false) => panel::<S, 16, 1, 0>(s, op, m, j0, n),
                (2, false) => panel::<S, 8, 2, 0>(s, op, m, j0, n),
                (3, false) => panel::<S, 4, 3, 0>(s, op, m, j0, n),
                (_, false) => panel::<S, 4, 4, 0>(s, op, m, j0, n),
                (1, true) => panel::<S, 16, 1, FEATURES>(s, op, m, j0, n),
                (2, true) => panel::<S, 8, 2, FEATURES>(s, op, m, j0, n),
                (3, true) => panel::<S, 4, 3, FEATURES>(s, op, m, j0, n),
                (_, true) => panel::<S, 4, 4, FEATURES>(s, op, m, j0, n),
            }
        }
        j0 += 4 * lanes;
    }
}

/// Columns j0 .. j0 + NV vectors (within n) of every row, MR rows per tile, the rest by four
/// and by one; K > 0 when k is that constant.
///
/// # Safety
/// As for [`gemm`].
#[inline(always)]
unsafe fn panel<S: Simd, const MR: usize, const NV: usize, const K: usize>(s: S, op: &mut Gemm, m: usize, j0: usize, n: usize) {
    let parts = parts::<S, NV>(s, j0, n);
    let full = parts.iter().all(|p| p.count == S::F32_LANES);
    let mut i = 0;
    // SAFETY: the rows and columns of the tiles are inside the m x n of the caller's promise
    unsafe {
        while i + MR <= m {
            if full {
                tile::<S, MR, NV, true, K>(s, op, i, j0, parts);
            } else {
                tile::<S, MR, NV, false, K>(s, op, i, j0, parts);
            }
            i += MR;
        }
        while i + 4 <= m && MR > 4 {
            tile::<S, 4, NV, false, K>(s, op, i, j0, parts);
            i += 4;
        }
        while i < m {
            tile::<S, 1, NV, false, K>(s, op, i, j0, parts);
            i += 1;
        }
    }
}

/// Rows i0 .. i0 + MR, the columns of `parts` from j0 (all their lanes when FULL): per
/// k-block, each element's chain of fused multiply-adds from +0 in the order of p, then C.
///
/// # Safety
/// As for [`gemm`], with the tile inside m x n.
#[inline(always)]
unsafe fn tile<S: Simd, const MR: usize, const NV: usize, const FULL: bool, const K: usize>(
    s: S,
    op: &mut Gemm,
    i0: usize,
    j0: usize,
    parts: [Part<S>; NV],
) {
    let zero = s.splat_f32s(0.0);
    let lanes = S::F32_LANES;
    let k = if K > 0 { K } else { op.k };
    let mut p0 = 0;
    while p0 < k {
        let kc = if K > 0 { K } else { (k - p0).min(KC) };
        let mut acc = [[zero; NV]; MR];
        for p in p0..p0 + kc {
            let mut bv = [zero; NV];
            for v in 0..NV {
                // SAFETY: the lanes of row p of B inside the n columns (the caller's promise)
                bv[v] = unsafe { load::<S, FULL>(s, parts[v], op.b, p * op.ldb + j0 + lanes * v) };
            }
            for (r, acc) in acc.iter_mut().enumerate() {
                // SAFETY: element (i0 + r, p) of A (the caller's promise)
                let av = s.splat_f32s(unsafe { get(op.a.data, (i0 + r) * op.a.rs + p * op.a.cs) });
                for v in 0..NV {
                    acc[v] = s.mul_add_f32s(av, bv[v], acc[v]);
                }
            }
        }
        let (first, last) = (p0 == 0, p0 + kc == k);
        for (r, acc) in acc.iter().enumerate() {
            for v in 0..NV {
                // SAFETY: the lanes of row i0 + r of C, of the bias and of the mask inside the
                // n columns (the caller's promise)
                unsafe { combine::<S, FULL>(s, op, first, last, i0 + r, j0 + lanes * v, parts[v], acc[v]) };
            }
        }
        p0 += kc;
    }
}

/// C (row i, the lanes `part` from column j) from the chain `ab` of one k-block: `init` on the
/// first block, else C + ab; `finish` on the last.
///
/// # Safety
/// The lanes are inside C, the bias and the mask of `op`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn combine<S: Simd, const FULL: bool>(s: S, op: &mut Gemm, first: bool, last: bool, i: usize, j: usize, part: Part<S>, ab: S::f32s) {
    let zero = s.splat_f32s(0.0);
    let at = i * op.ldc + j;
    // SAFETY: the caller's promise
    unsafe {
        let mut x = if first {
            match op.init {
                Init::Zero => ab,
                Init::Bias(bias) => s.add_f32s(ab, load::<S, FULL>(s, part, bias, j)),
            }
        } else {
            s.add_f32s(ab, load::<S, FULL>(s, part, op.c, at))
        };
        if last {
            match op.finish {
                Finish::Keep => {}
                // max(x, 0): x where x > 0, else +0 (`maxps x, 0`)
                Finish::Relu => x = s.max_f32s(x, zero),
                Finish::ZeroWhereNotPositive(mask, stride) => {
                    let g = load::<S, FULL>(s, part, mask, i * stride + j);
                    x = s.select_f32s(s.less_than_or_equal_f32s(g, zero), zero, x);
                }
            }
        }
        store::<S, FULL>(s, part, op.c, at, x);
    }
}
