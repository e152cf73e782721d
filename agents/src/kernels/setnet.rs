//! AVX-512 kernels of the set network's minibatch passes ([`crate::setnet`]), bit for bit the
//! results of the `matrixmultiply::sgemm` calls and loops they replace.
//!
//! Why the bits are the same: on a CPU with avx512f, `matrixmultiply` 0.3 (its default
//! features) computes C = beta C + alpha A B with its 16 x 16 AVX-512 micro-kernel. For every
//! element, the products a(i, p) b(p, j) of one block of KC = 256 consecutive p are accumulated
//! by fused multiply-adds into a register that starts at +0, in the order of p; the first
//! block's chain `ab` then gives C = alpha ab (beta 0) or C = fma(alpha, ab, beta C), each later
//! block's C = fma(alpha, ab, C) (partial tiles go through a buffer: C = ab, or beta C + ab with
//! separate operations). With alpha = 1 and beta 0 or 1, as here, every one of these is C = ab
//! or C = C + ab, one rounding. The packing, the tiling and the order in which elements are
//! visited do not enter an element's arithmetic. The kernels below compute the same chains (the
//! same operands, the same order, the same fused operation from +0, the same KC blocks) and the
//! same combination with C, in other tiles; their ReLUs, masks, pooling sums and maxima are the
//! same IEEE operations as the scalar loops, lane by lane (no operation is fused that was not
//! fused). The one thing not reproduced is which NaN comes out where two NaNs meet (x86 passes
//! on the first operand's payload): a network with a NaN is lost anyway.
//!
//! They are used only where [`available`] says so: avx512f detected (the condition on which
//! `matrixmultiply` picks that kernel) and a probe against `sgemm` on shapes with partial tiles
//! and two k-blocks agreeing to the bit; else the callers keep `sgemm`. The tests of
//! [`crate::setnet`] compare every pass with the `sgemm` path bit for bit.

/// Rows of B (columns of A) in one of `matrixmultiply`'s k-blocks for f32 (`S_KC`).
pub(crate) const KC: usize = 256;

/// Numbers per row of the embedding's input (the set network's follower features): the
/// inner dimension [`gemm`] and [`embed_pool`] are specialised for.
pub(crate) const FEATURES: usize = 8;

/// Width of the output layer's rows (one value per heading): two rows fill a 16-lane vector.
pub(crate) const OUTPUTS: usize = 8;

/// Whether the kernels run here and reproduce `sgemm` (checked once).
pub(crate) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static OK: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *OK.get_or_init(|| is_x86_feature_detected!("avx512f") && x86::probe())
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// How the first k-block's chain `ab` of an element (row i, column j) becomes C.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Init<'a> {
    /// C = ab (`sgemm` with beta 0).
    Zero,
    /// C = bias[j] + ab (`sgemm` with beta 1 on rows filled with `bias`).
    Bias(&'a [f32]),
}

/// What is done to C once its last k-block is in.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Finish<'a> {
    /// Nothing.
    Keep,
    /// C = max(C, 0) as `f32::max(C, 0.0)` compiles (`maxss C, 0`: C if C > 0, else +0).
    Relu,
    /// C = +0 where `mask[i * stride + j] <= 0` (the ReLU's derivative).
    ZeroWhereNotPositive(&'a [f32], usize),
}

/// A matrix operand: element (i, p) at `data[i * rs + p * cs]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Strided<'a> {
    pub data: &'a [f32],
    pub rs: usize,
    pub cs: usize,
}

/// The index one past the last element of a rows x cols operand with these strides.
fn extent(rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * rs + (cols - 1) * cs + 1
    }
}

/// C (m x n, row stride `ldc`) from A (m x k) and B (k x n, rows contiguous, row stride `ldb`):
/// the chains of `sgemm`, then `init` and `finish`. Panics when an operand is too short or
/// `available()` is false.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(m: usize, k: usize, n: usize, a: Strided, b: &[f32], ldb: usize, c: &mut [f32], ldc: usize, init: Init, finish: Finish) {
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(k > 0, "a product over nothing is sgemm's C <- beta C");
    assert!(a.data.len() >= extent(m, k, a.rs, a.cs), "A too short");
    assert!(b.len() >= extent(k, n, ldb, 1) && c.len() >= extent(m, n, ldc, 1), "B or C too short");
    if let Init::Bias(bias) = init {
        assert!(bias.len() >= n, "bias too short");
    }
    if let Finish::ZeroWhereNotPositive(mask, stride) = finish {
        assert!(mask.len() >= extent(m, n, stride, 1), "mask too short");
    }
    if m == 0 || n == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `available()` checked avx512f; the assertions above bound every element the
    // strides address inside the slices; `c` is borrowed mutably, so it aliases nothing.
    unsafe {
        x86::gemm(m, k, n, a, b, ldb, c, ldc, init, finish)
    }
}

/// The embedding layer, its ReLU and the pooling of a batch of `n` views of `nf` followers
/// (`x`: (n nf) x 8): E = relu(b_e + X W_e) ((n nf) x e, written to `embedded`: the chains of
/// `sgemm` with beta 1 on rows of b_e, then the ReLU) and [`pool`] of E into `pooled`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn embed_pool(
    n: usize,
    nf: usize,
    x: &[f32],
    we: &[f32],
    be: &[f32],
    inv: f32,
    embedded: &mut [f32],
    pooled: &mut [f32],
    ldp: usize,
) {
    const NF: usize = FEATURES;
    let e = be.len();
    if nf == 0 || nf > 8 || e == 0 {
        // the general path: the product, then the pooling
        let xs = Strided { data: x, rs: NF, cs: 1 };
        gemm(n * nf, NF, e, xs, we, e, embedded, e, Init::Bias(be), Finish::Relu);
        return pool(n, nf, e, embedded, inv, pooled, ldp);
    }
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(x.len() >= n * nf * NF && we.len() >= NF * e && embedded.len() >= n * nf * e, "operands too short");
    assert!(2 * e <= ldp && pooled.len() >= extent(n, 2 * e, ldp, 1), "pooled too short");
    if n == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); 1 <= nf <= 8; the assertions bound every
    // access.
    unsafe {
        x86::embed_pool(n, nf, e, x, we, be, inv, embedded, pooled, ldp)
    }
}

/// The pooling of a batch of `n` views of `nf` followers from their embeddings E ((n nf) x e):
/// per view, the mean of its rows (summed from +0 in row order, then times `inv`) and their
/// maximum (from +0) into the first 2 e entries of its row of `pooled` (row stride `ldp`); the
/// rest of the row is left alone.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pool(n: usize, nf: usize, e: usize, embedded: &[f32], inv: f32, pooled: &mut [f32], ldp: usize) {
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(nf > 0 && embedded.len() >= n * nf * e, "no followers, or embeddings too short");
    assert!(2 * e <= ldp && pooled.len() >= extent(n, 2 * e, ldp, 1), "pooled too short");
    if n == 0 || e == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the assertions bound every access.
    unsafe {
        x86::pool(n, nf, e, embedded, inv, pooled, ldp)
    }
}

/// The output layer: q (n x 8) = b_o + H W_o with H n x h (`hidden`, row-major) and W_o h x 8,
/// the chains of `sgemm` (beta 1 on rows of b_o), two rows of q per vector. `pairs` and `wd`
/// are scratch space.
#[allow(clippy::too_many_arguments)]
pub(crate) fn output_layer(
    n: usize,
    h: usize,
    hidden: &[f32],
    wo: &[f32],
    bo: &[f32],
    q: &mut [f32],
    pairs: &mut Vec<f32>,
    wd: &mut Vec<f32>,
) {
    const HEADINGS: usize = OUTPUTS;
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(
        h > 0 && hidden.len() >= n * h && wo.len() >= h * HEADINGS && bo.len() >= HEADINGS && q.len() >= n * HEADINGS,
        "operands too short"
    );
    if n == 0 {
        return;
    }
    pairs.resize(n.div_ceil(2) * 2 * h, 0.0);
    wd.resize(h * 2 * HEADINGS, 0.0);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the assertions and the resizes bound every
    // access.
    unsafe {
        x86::output_layer(n, h, hidden, wo, bo, q, pairs, wd)
    }
}

/// The output layer's weight gradient: g (h x 8) = H^T dq with H n x h (`hidden`) and dq n x 8,
/// the chains of `sgemm` (beta 0), two rows of g per vector.
pub(crate) fn output_gradient(n: usize, h: usize, hidden: &[f32], dq: &[f32], g: &mut [f32]) {
    const HEADINGS: usize = OUTPUTS;
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(n > 0 && hidden.len() >= n * h && dq.len() >= n * HEADINGS && g.len() >= h * HEADINGS, "operands too short");
    if h == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the assertions bound every access.
    unsafe {
        x86::output_gradient(n, h, hidden, dq, g)
    }
}

/// dst[c * ldd + r] = src[r * lds + c] for r < rows, c < cols.
pub(crate) fn transpose(rows: usize, cols: usize, src: &[f32], lds: usize, dst: &mut [f32], ldd: usize) {
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(src.len() >= extent(rows, cols, lds, 1) && dst.len() >= extent(cols, rows, ldd, 1), "operands too short");
    if rows == 0 || cols == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the assertions bound every access.
    unsafe {
        x86::transpose(rows, cols, src, lds, dst, ldd)
    }
}

/// The gradient through the pooling to every follower's embedding, per view: the mean's share
/// `d_mean * inv` where E > 0 (else +0), plus `d_max` at the first follower holding the
/// maximum when it is > 0. `d_pooled` rows (stride `ldp`) hold d_mean then d_max (2 e).
#[allow(clippy::too_many_arguments)]
pub(crate) fn pool_backward(
    n: usize,
    nf: usize,
    e: usize,
    embedded: &[f32],
    d_pooled: &[f32],
    ldp: usize,
    inv: f32,
    d_embedded: &mut [f32],
) {
    assert!(available(), "the AVX-512 kernels are not available");
    assert!(embedded.len() >= n * nf * e && d_embedded.len() >= n * nf * e, "operands too short");
    assert!(2 * e <= ldp && d_pooled.len() >= extent(n, 2 * e, ldp, 1), "d_pooled too short");
    if n == 0 || nf == 0 || e == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the assertions bound every access.
    unsafe {
        x86::pool_backward(n, nf, e, embedded, d_pooled, ldp, inv, d_embedded)
    }
}

/// `out[j] = 0 + m[0][j] + m[1][j] + ...` over the rows of `m` (width `out.len()`), in row
/// order: the scalar loop's sums.
pub(crate) fn column_sums(m: &[f32], out: &mut [f32]) {
    assert!(available(), "the AVX-512 kernels are not available");
    let w = out.len();
    if w == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the rows are whole chunks of `m`.
    unsafe {
        x86::column_sums(m, w, out)
    }
}

/// One Adam update, element by element the operations of [`crate::setnet::Adam::step`]
/// (`b1 m + (1 - b1) g`, `b2 v + (1 - b2) g g`, flushed below 1e-30, `p - lr m / (sqrt v + eps)`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn adam(params: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32], b1: f32, b2: f32, eps: f32, lr: f32) {
    assert!(available(), "the AVX-512 kernels are not available");
    let len = params.len();
    assert!(grad.len() == len && m.len() == len && v.len() == len, "Adam operands of different lengths");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: avx512f is there (`available()`); the four slices have the same length.
    unsafe {
        x86::adam(params, grad, m, v, b1, b2, eps, lr)
    }
}

/// Asks for the cache lines of the first and the last element of `x`: a hint, which changes
/// no value.
pub(crate) fn prefetch<T>(x: &[T]) {
    #[cfg(target_arch = "x86_64")]
    if let (Some(first), Some(last)) = (x.first(), x.last()) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch reads nothing architecturally and cannot fault (SSE is part of
        // x86-64); the addresses are those of live elements.
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>((first as *const T).cast());
            _mm_prefetch::<_MM_HINT_T0>((last as *const T).cast());
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Finish, Init, Strided, FEATURES as NF, KC};
    use std::arch::x86_64::*;

    /// The lanes of the 16-wide vector starting at column `j` of a row of `n` columns.
    fn lanes(j: usize, n: usize) -> __mmask16 {
        let left = n.saturating_sub(j);
        if left >= 16 {
            0xffff
        } else {
            ((1u32 << left) - 1) as __mmask16
        }
    }

    /// The operands of one product.
    struct Op<'a> {
        k: usize,
        a: *const f32,
        rsa: usize,
        csa: usize,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        init: Init<'a>,
        finish: Finish<'a>,
    }

    /// # Safety
    /// avx512f must be there and the operands as `super::gemm` checks them.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gemm(
        m: usize,
        k: usize,
        n: usize,
        a: Strided,
        b: &[f32],
        ldb: usize,
        c: &mut [f32],
        ldc: usize,
        init: Init,
        finish: Finish,
    ) {
        let op = Op { k, a: a.data.as_ptr(), rsa: a.rs, csa: a.cs, b: b.as_ptr(), ldb, c: c.as_mut_ptr(), ldc, init, finish };
        let mut j0 = 0;
        while j0 < n {
            let cols = (n - j0).min(64);
            match (cols.div_ceil(16), k == NF) {
                (1, false) => panel::<16, 1, 0>(&op, m, j0, n),
                (2, false) => panel::<8, 2, 0>(&op, m, j0, n),
                (3, false) => panel::<4, 3, 0>(&op, m, j0, n),
                (_, false) => panel::<4, 4, 0>(&op, m, j0, n),
                (1, true) => panel::<16, 1, NF>(&op, m, j0, n),
                (2, true) => panel::<8, 2, NF>(&op, m, j0, n),
                (3, true) => panel::<4, 3, NF>(&op, m, j0, n),
                (_, true) => panel::<4, 4, NF>(&op, m, j0, n),
            }
            j0 += 64;
        }
    }

    /// Columns j0 .. j0 + 16 NV (within n) of every row, MR rows per tile, the rest by four
    /// and by one; K > 0 when k is that constant.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn panel<const MR: usize, const NV: usize, const K: usize>(op: &Op, m: usize, j0: usize, n: usize) {
        let mut masks = [0; NV];
        for (v, mask) in masks.iter_mut().enumerate() {
            *mask = lanes(j0 + 16 * v, n);
        }
        let full = masks.iter().all(|&k| k == 0xffff);
        let mut i = 0;
        while i + MR <= m {
            if full {
                tile::<MR, NV, true, K>(op, i, j0, masks);
            } else {
                tile::<MR, NV, false, K>(op, i, j0, masks);
            }
            i += MR;
        }
        while i + 4 <= m && MR > 4 {
            tile::<4, NV, false, K>(op, i, j0, masks);
            i += 4;
        }
        while i < m {
            tile::<1, NV, false, K>(op, i, j0, masks);
            i += 1;
        }
    }

    /// Rows i0 .. i0 + MR, columns j0 .. j0 + 16 NV (the lanes in `masks`, all of them when
    /// FULL): per k-block, each element's chain of fused multiply-adds from +0 in the order of
    /// p, then C.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn tile<const MR: usize, const NV: usize, const FULL: bool, const K: usize>(
        op: &Op,
        i0: usize,
        j0: usize,
        masks: [__mmask16; NV],
    ) {
        let zero = _mm512_setzero_ps();
        let k = if K > 0 { K } else { op.k };
        let mut p0 = 0;
        while p0 < k {
            let kc = if K > 0 { K } else { (k - p0).min(KC) };
            let mut acc = [[zero; NV]; MR];
            for p in p0..p0 + kc {
                let row = op.b.add(p * op.ldb + j0);
                let mut bv = [zero; NV];
                for v in 0..NV {
                    bv[v] = load::<FULL>(masks[v], row.add(16 * v));
                }
                for (r, acc) in acc.iter_mut().enumerate() {
                    let av = _mm512_set1_ps(*op.a.add((i0 + r) * op.rsa + p * op.csa));
                    for v in 0..NV {
                        acc[v] = _mm512_fmadd_ps(av, bv[v], acc[v]);
                    }
                }
            }
            let (first, last) = (p0 == 0, p0 + kc == k);
            for (r, acc) in acc.iter().enumerate() {
                for v in 0..NV {
                    let j = j0 + 16 * v;
                    let cp = op.c.add((i0 + r) * op.ldc + j);
                    let mut x = if first {
                        match op.init {
                            Init::Zero => acc[v],
                            Init::Bias(bias) => _mm512_add_ps(acc[v], load::<FULL>(masks[v], bias.as_ptr().add(j))),
                        }
                    } else {
                        _mm512_add_ps(acc[v], load::<FULL>(masks[v], cp))
                    };
                    if last {
                        match op.finish {
                            Finish::Keep => {}
                            Finish::Relu => x = _mm512_max_ps(x, zero),
                            Finish::ZeroWhereNotPositive(mask, stride) => {
                                let g = load::<FULL>(masks[v], mask.as_ptr().add((i0 + r) * stride + j));
                                x = _mm512_mask_mov_ps(x, _mm512_cmp_ps_mask::<_CMP_LE_OQ>(g, zero), zero);
                            }
                        }
                    }
                    store::<FULL>(masks[v], cp, x);
                }
            }
            p0 += kc;
        }
    }

    /// The lanes of the NV vectors from column j0 of a row of n columns.
    #[inline]
    fn masks<const NV: usize>(j0: usize, n: usize) -> [__mmask16; NV] {
        let mut masks = [0; NV];
        for (v, mask) in masks.iter_mut().enumerate() {
            *mask = lanes(j0 + 16 * v, n);
        }
        masks
    }

    /// Runs `$f::<NV, FULL>(j0, masks, args..)` over the panels of up to 64 columns of rows of
    /// `$n` (FULL: every lane of the NV vectors is in the row).
    macro_rules! by_panels {
        ($n:expr, $f:ident($($arg:expr),*)) => {{
            let n = $n;
            let mut j0 = 0;
            while j0 < n {
                let cols = (n - j0).min(64);
                match (cols.div_ceil(16), cols % 16 == 0) {
                    (1, false) => $f::<1, false>(j0, masks::<1>(j0, n), $($arg),*),
                    (1, true) => $f::<1, true>(j0, masks::<1>(j0, n), $($arg),*),
                    (2, false) => $f::<2, false>(j0, masks::<2>(j0, n), $($arg),*),
                    (2, true) => $f::<2, true>(j0, masks::<2>(j0, n), $($arg),*),
                    (3, false) => $f::<3, false>(j0, masks::<3>(j0, n), $($arg),*),
                    (3, true) => $f::<3, true>(j0, masks::<3>(j0, n), $($arg),*),
                    (_, false) => $f::<4, false>(j0, masks::<4>(j0, n), $($arg),*),
                    (_, true) => $f::<4, true>(j0, masks::<4>(j0, n), $($arg),*),
                }
                j0 += 64;
            }
        }};
    }

    /// The lanes `mask` of the 16 floats at `p` (all of them when FULL, by a plain load: the
    /// masked one is slower where it crosses a cache line), the others 0.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn load<const FULL: bool>(mask: __mmask16, p: *const f32) -> __m512 {
        if FULL {
            _mm512_loadu_ps(p)
        } else {
            _mm512_maskz_loadu_ps(mask, p)
        }
    }

    /// Stores the lanes `mask` of `x` at `p` (all of them when FULL).
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn store<const FULL: bool>(mask: __mmask16, p: *mut f32, x: __m512) {
        if FULL {
            _mm512_storeu_ps(p, x)
        } else {
            _mm512_mask_storeu_ps(p, mask, x)
        }
    }

    /// # Safety
    /// avx512f must be there and the operands as `super::pool` checks them.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn pool(n: usize, nf: usize, e: usize, embedded: &[f32], inv: f32, pooled: &mut [f32], ldp: usize) {
        by_panels!(e, pool_panel(n, nf, e, embedded.as_ptr(), inv, pooled.as_mut_ptr(), ldp));
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn pool_panel<const NV: usize, const FULL: bool>(
        j0: usize,
        masks: [__mmask16; NV],
        n: usize,
        nf: usize,
        e: usize,
        a: *const f32,
        inv: f32,
        out: *mut f32,
        ldp: usize,
    ) {
        let zero = _mm512_setzero_ps();
        let invv = _mm512_set1_ps(inv);
        let (mut mean, mut max) = ([zero; NV], [zero; NV]);
        let (mut b, mut f) = (0, 0);
        for r in 0..n * nf {
            let row = a.add(r * e + j0);
            for v in 0..NV {
                let y = load::<FULL>(masks[v], row.add(16 * v));
                mean[v] = _mm512_add_ps(mean[v], y);
                max[v] = _mm512_max_ps(max[v], y); // no NaN and no -0 after the ReLU: the max
            }
            f += 1;
            if f == nf {
                let to = out.add(b * ldp + j0);
                for v in 0..NV {
                    store::<FULL>(masks[v], to.add(16 * v), _mm512_mul_ps(mean[v], invv));
                    store::<FULL>(masks[v], to.add(e + 16 * v), max[v]);
                }
                (mean, max) = ([zero; NV], [zero; NV]);
                (b, f) = (b + 1, 0);
            }
        }
    }

    /// # Safety
    /// avx512f must be there, 1 <= nf <= 8 and the operands as `super::embed_pool` checks them.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn embed_pool(
        n: usize,
        nf: usize,
        e: usize,
        x: &[f32],
        we: &[f32],
        be: &[f32],
        inv: f32,
        embedded: &mut [f32],
        pooled: &mut [f32],
        ldp: usize,
    ) {
        let args = (n, e, x.as_ptr(), we.as_ptr(), be.as_ptr(), inv, embedded.as_mut_ptr(), pooled.as_mut_ptr(), ldp);
        let mut j0 = 0;
        while j0 < e {
            let cols = (e - j0).min(32);
            macro_rules! go {
                ($($r:literal)*) => {
                    match (nf, cols > 16, cols % 16 == 0) {
                        $(
                            ($r, false, false) => embed_pool_panel::<$r, 1, false>(j0, masks::<1>(j0, e), args),
                            ($r, false, true) => embed_pool_panel::<$r, 1, true>(j0, masks::<1>(j0, e), args),
                            ($r, true, false) => embed_pool_panel::<$r, 2, false>(j0, masks::<2>(j0, e), args),
                            ($r, true, true) => embed_pool_panel::<$r, 2, true>(j0, masks::<2>(j0, e), args),
                        )*
                        _ => unreachable!("1 <= nf <= 8"),
                    }
                };
            }
            go!(1 2 3 4 5 6 7 8);
            j0 += 32;
        }
    }

    /// Columns j0 .. j0 + 16 NV of [`embed_pool`] for views of R followers: each view's R rows
    /// in registers, then their ReLU, their stores and their pooling.
    #[allow(clippy::type_complexity)]
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn embed_pool_panel<const R: usize, const NV: usize, const FULL: bool>(
        j0: usize,
        masks: [__mmask16; NV],
        (n, e, x, we, be, inv, out, pool, ldp): (usize, usize, *const f32, *const f32, *const f32, f32, *mut f32, *mut f32, usize),
    ) {
        let zero = _mm512_setzero_ps();
        let invv = _mm512_set1_ps(inv);
        let mut bias = [zero; NV];
        for v in 0..NV {
            bias[v] = _mm512_maskz_loadu_ps(masks[v], be.add(j0 + 16 * v));
        }
        for b in 0..n {
            let xs = x.add(b * R * NF);
            let mut acc = [[zero; NV]; R];
            for p in 0..NF {
                let mut w = [zero; NV];
                for v in 0..NV {
                    w[v] = load::<FULL>(masks[v], we.add(p * e + j0 + 16 * v));
                }
                for (r, acc) in acc.iter_mut().enumerate() {
                    let a = _mm512_set1_ps(*xs.add(r * NF + p));
                    for v in 0..NV {
                        acc[v] = _mm512_fmadd_ps(a, w[v], acc[v]);
                    }
                }
            }
            let (mut mean, mut max) = ([zero; NV], [zero; NV]);
            for (r, acc) in acc.iter().enumerate() {
                let row = out.add((b * R + r) * e + j0);
                for v in 0..NV {
                    let y = _mm512_max_ps(_mm512_add_ps(acc[v], bias[v]), zero);
                    store::<FULL>(masks[v], row.add(16 * v), y);
                    mean[v] = _mm512_add_ps(mean[v], y);
                    max[v] = _mm512_max_ps(max[v], y); // no NaN and no -0 after the ReLU: the max
                }
            }
            let to = pool.add(b * ldp + j0);
            for v in 0..NV {
                _mm512_mask_storeu_ps(to.add(16 * v), masks[v], _mm512_mul_ps(mean[v], invv));
                _mm512_mask_storeu_ps(to.add(e + 16 * v), masks[v], max[v]);
            }
        }
    }

    /// Lane 2 t + s of a pair vector holds column t of row s of a pair of 8-wide rows; this
    /// brings it to lane 8 s + t, the two rows one after the other.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn unpair(x: __m512) -> __m512 {
        _mm512_permutexvar_ps(_mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5, 7, 9, 11, 13, 15), x)
    }

    /// The 8 floats at `p` in lanes 2 t and 2 t + 1.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn doubled(p: *const f32) -> __m512 {
        _mm512_permutexvar_ps(_mm512_setr_epi32(0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7), _mm512_maskz_loadu_ps(0xff, p))
    }

    /// The two floats at `p` in every pair of lanes.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn pair(p: *const f32) -> __m512 {
        _mm512_castpd_ps(_mm512_set1_pd(p.cast::<f64>().read_unaligned()))
    }

    /// # Safety
    /// avx512f must be there and the operands as `super::output_layer` checks and sizes them.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn output_layer(
        n: usize,
        h: usize,
        hidden: &[f32],
        wo: &[f32],
        bo: &[f32],
        q: &mut [f32],
        pairs: &mut [f32],
        wd: &mut [f32],
    ) {
        // rows 2 t and 2 t + 1 of H interleaved (a missing last row as zeros)
        let (lo, hi) = (
            _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23),
            _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31),
        );
        let (src, dst) = (hidden.as_ptr(), pairs.as_mut_ptr());
        for t in 0..n.div_ceil(2) {
            for i in (0..h).step_by(16) {
                let mask = lanes(i, h);
                let a = _mm512_maskz_loadu_ps(mask, src.add(2 * t * h + i));
                let b = if 2 * t + 1 < n { _mm512_maskz_loadu_ps(mask, src.add((2 * t + 1) * h + i)) } else { _mm512_setzero_ps() };
                let (to, both) = (dst.add(2 * t * h + 2 * i), 2 * (h - i).min(16));
                _mm512_mask_storeu_ps(to, lanes(0, both), _mm512_permutex2var_ps(a, lo, b));
                if both > 16 {
                    _mm512_mask_storeu_ps(to.add(16), lanes(16, both), _mm512_permutex2var_ps(a, hi, b));
                }
            }
        }
        for i in 0..h {
            _mm512_storeu_ps(wd.as_mut_ptr().add(16 * i), doubled(wo.as_ptr().add(8 * i)));
        }
        let bias = doubled(bo.as_ptr());
        let op = PairOp { k: h, a: pairs.as_ptr(), ld: 2 * h, step: 2, b: wd.as_ptr(), c: q.as_mut_ptr(), bias: Some(bias) };
        pair_tiles::<false>(&op, n);
    }

    /// # Safety
    /// avx512f must be there and the operands as `super::output_gradient` checks them.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn output_gradient(n: usize, h: usize, hidden: &[f32], dq: &[f32], g: &mut [f32]) {
        let op = PairOp { k: n, a: hidden.as_ptr(), ld: 2, step: h, b: dq.as_ptr(), c: g.as_mut_ptr(), bias: None };
        pair_tiles::<true>(&op, h);
    }

    /// Every output row of a pair product with `rows` output rows: 16 pairs per tile, then one
    /// by one, then a single last row.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn pair_tiles<const B_RAW: bool>(op: &PairOp, rows: usize) {
        let np = rows / 2;
        let mut u = 0;
        while u + 16 <= np {
            pair_tile::<16, B_RAW, false>(op, u);
            u += 16;
        }
        while u < np {
            pair_tile::<1, B_RAW, false>(op, u);
            u += 1;
        }
        if rows % 2 == 1 {
            pair_tile::<1, B_RAW, true>(op, np);
        }
    }

    /// A product whose output rows are 8 wide, two rows per vector (lanes 2 t + s): out rows
    /// 2 u and 2 u + 1 = sum over p of (the pair of A for u at step p) x (row p of B doubled).
    struct PairOp {
        /// Steps p.
        k: usize,
        /// The pair of A for u at step p is at `a + u * ld + p * step`.
        a: *const f32,
        ld: usize,
        step: usize,
        /// Row p of B: 16 floats already doubled at `b + 16 p` (`bias` given), else 8 at `b + 8 p`.
        b: *const f32,
        /// Output rows of 8, row-major.
        c: *mut f32,
        /// C = ab + bias (doubled), else C = ab.
        bias: Option<__m512>,
    }

    /// Output row pairs u0 .. u0 + R: per k-block each element's chain of fused multiply-adds
    /// from +0 in the order of p, then C. B_RAW: B rows of 8 to be doubled (else already
    /// doubled); SINGLE: the pair is one last row alone.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn pair_tile<const R: usize, const B_RAW: bool, const SINGLE: bool>(op: &PairOp, u0: usize) {
        let zero = _mm512_setzero_ps();
        let mut partial = [zero; R];
        let mut p0 = 0;
        while p0 < op.k {
            let kc = (op.k - p0).min(KC);
            let mut acc = [zero; R];
            for p in p0..p0 + kc {
                let bv = if B_RAW { doubled(op.b.add(8 * p)) } else { _mm512_loadu_ps(op.b.add(16 * p)) };
                for (u, acc) in acc.iter_mut().enumerate() {
                    let at = op.a.add((u0 + u) * op.ld + p * op.step);
                    // a single last row: its value in every lane, the other row's lanes are
                    // not stored
                    let av = if SINGLE { _mm512_set1_ps(*at) } else { pair(at) };
                    *acc = _mm512_fmadd_ps(av, bv, *acc);
                }
            }
            let (first, last) = (p0 == 0, p0 + kc == op.k);
            for u in 0..R {
                let x = if first {
                    match op.bias {
                        Some(bias) => _mm512_add_ps(acc[u], bias),
                        None => acc[u],
                    }
                } else {
                    _mm512_add_ps(acc[u], partial[u])
                };
                if last {
                    let mask = if SINGLE { 0x00ff } else { 0xffff };
                    _mm512_mask_storeu_ps(op.c.add(16 * (u0 + u)), mask, unpair(x));
                } else {
                    partial[u] = x;
                }
            }
            p0 += kc;
        }
    }

    /// # Safety
    /// avx512f must be there and the operands as `super::transpose` checks them.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn transpose(rows: usize, cols: usize, src: &[f32], lds: usize, dst: &mut [f32], ldd: usize) {
        let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
        for r0 in (0..rows).step_by(16) {
            for c0 in (0..cols).step_by(16) {
                let (nr, nc) = ((rows - r0).min(16), (cols - c0).min(16));
                let mut x = [_mm512_setzero_ps(); 16];
                if nr == 16 && nc == 16 {
                    for (r, x) in x.iter_mut().enumerate() {
                        *x = _mm512_loadu_ps(s.add((r0 + r) * lds + c0));
                    }
                    for (c, y) in transpose16(x).iter().enumerate() {
                        _mm512_storeu_ps(d.add((c0 + c) * ldd + r0), *y);
                    }
                    continue;
                }
                for (r, x) in x.iter_mut().enumerate().take(nr) {
                    *x = _mm512_maskz_loadu_ps(lanes(0, nc), s.add((r0 + r) * lds + c0));
                }
                for (c, y) in transpose16(x).iter().enumerate().take(nc) {
                    _mm512_mask_storeu_ps(d.add((c0 + c) * ldd + r0), lanes(0, nr), *y);
                }
            }
        }
    }

    /// The transpose of a 16 x 16 block held as 16 rows.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn transpose16(r: [__m512; 16]) -> [__m512; 16] {
        // t: pairs of rows interleaved by element; u[4 g + c], lane L: column 4 L + c of rows
        // 4 g .. 4 g + 3
        let mut t = [_mm512_setzero_ps(); 16];
        for g in 0..8 {
            t[2 * g] = _mm512_unpacklo_ps(r[2 * g], r[2 * g + 1]);
            t[2 * g + 1] = _mm512_unpackhi_ps(r[2 * g], r[2 * g + 1]);
        }
        let mut u = [_mm512_setzero_ps(); 16];
        for g in 0..4 {
            let (a, b, c, d) = (t[4 * g], t[4 * g + 1], t[4 * g + 2], t[4 * g + 3]);
            let (a, b, c, d) = (_mm512_castps_pd(a), _mm512_castps_pd(b), _mm512_castps_pd(c), _mm512_castps_pd(d));
            u[4 * g] = _mm512_castpd_ps(_mm512_unpacklo_pd(a, c));
            u[4 * g + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(a, c));
            u[4 * g + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(b, d));
            u[4 * g + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(b, d));
        }
        let mut out = [_mm512_setzero_ps(); 16];
        for c in 0..4 {
            let v = _mm512_shuffle_f32x4::<0x88>(u[c], u[4 + c]);
            let w = _mm512_shuffle_f32x4::<0xdd>(u[c], u[4 + c]);
            let v2 = _mm512_shuffle_f32x4::<0x88>(u[8 + c], u[12 + c]);
            let w2 = _mm512_shuffle_f32x4::<0xdd>(u[8 + c], u[12 + c]);
            out[c] = _mm512_shuffle_f32x4::<0x88>(v, v2);
            out[8 + c] = _mm512_shuffle_f32x4::<0xdd>(v, v2);
            out[4 + c] = _mm512_shuffle_f32x4::<0x88>(w, w2);
            out[12 + c] = _mm512_shuffle_f32x4::<0xdd>(w, w2);
        }
        out
    }

    /// # Safety
    /// avx512f must be there and the operands as `super::pool_backward` checks them (nf >= 1).
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn pool_backward(
        n: usize,
        nf: usize,
        e: usize,
        embedded: &[f32],
        d_pooled: &[f32],
        ldp: usize,
        inv: f32,
        d_embedded: &mut [f32],
    ) {
        by_panels!(e, pool_backward_panel(n, nf, e, embedded.as_ptr(), d_pooled.as_ptr(), ldp, inv, d_embedded.as_mut_ptr()));
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn pool_backward_panel<const NV: usize, const FULL: bool>(
        j0: usize,
        masks: [__mmask16; NV],
        n: usize,
        nf: usize,
        e: usize,
        a: *const f32,
        dp: *const f32,
        ldp: usize,
        inv: f32,
        d: *mut f32,
    ) {
        let zero = _mm512_setzero_ps();
        let invv = _mm512_set1_ps(inv);
        for b in 0..n {
            let rows = a.add(b * nf * e + j0);
            let (mut share, mut d_max, mut best, mut at) = ([zero; NV], [zero; NV], [zero; NV], [_mm512_setzero_si512(); NV]);
            for v in 0..NV {
                share[v] = _mm512_mul_ps(load::<FULL>(masks[v], dp.add(b * ldp + j0 + 16 * v)), invv);
                d_max[v] = load::<FULL>(masks[v], dp.add(b * ldp + e + j0 + 16 * v));
                best[v] = load::<FULL>(masks[v], rows.add(16 * v));
            }
            // the first follower holding the maximum, lane by lane
            for f in 1..nf {
                let fv = _mm512_set1_epi32(f as i32);
                for v in 0..NV {
                    let y = load::<FULL>(masks[v], rows.add(f * e + 16 * v));
                    let above = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(y, best[v]);
                    best[v] = _mm512_mask_mov_ps(best[v], above, y);
                    at[v] = _mm512_mask_mov_epi32(at[v], above, fv);
                }
            }
            let mut positive = [0; NV];
            for v in 0..NV {
                positive[v] = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(best[v], zero);
            }
            for f in 0..nf {
                let fv = _mm512_set1_epi32(f as i32);
                let to = d.add((b * nf + f) * e + j0);
                for v in 0..NV {
                    let y = load::<FULL>(masks[v], rows.add(f * e + 16 * v));
                    let g = _mm512_mask_mov_ps(zero, _mm512_cmp_ps_mask::<_CMP_GT_OQ>(y, zero), share[v]);
                    let here = positive[v] & _mm512_cmpeq_epi32_mask(at[v], fv);
                    store::<FULL>(masks[v], to.add(16 * v), _mm512_mask_add_ps(g, here, g, d_max[v]));
                }
            }
        }
    }

    /// # Safety
    /// avx512f must be there; `out.len() == w > 0`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn column_sums(m: &[f32], w: usize, out: &mut [f32]) {
        by_panels!(w, column_sums_panel(m, w, out.as_mut_ptr()));
    }

    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn column_sums_panel<const NV: usize, const FULL: bool>(j0: usize, masks: [__mmask16; NV], m: &[f32], w: usize, out: *mut f32) {
        let mut acc = [_mm512_setzero_ps(); NV];
        for row in m.chunks_exact(w) {
            let row = row.as_ptr().add(j0);
            for v in 0..NV {
                acc[v] = _mm512_add_ps(acc[v], load::<FULL>(masks[v], row.add(16 * v)));
            }
        }
        for v in 0..NV {
            store::<FULL>(masks[v], out.add(j0 + 16 * v), acc[v]);
        }
    }

    /// # Safety
    /// avx512f must be there; the four slices have the same length.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn adam(params: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32], b1: f32, b2: f32, eps: f32, lr: f32) {
        let (b1v, c1v, b2v, c2v) = (_mm512_set1_ps(b1), _mm512_set1_ps(1.0 - b1), _mm512_set1_ps(b2), _mm512_set1_ps(1.0 - b2));
        let (epsv, lrv, tiny) = (_mm512_set1_ps(eps), _mm512_set1_ps(lr), _mm512_set1_ps(1e-30));
        let len = params.len();
        for i in (0..len).step_by(16) {
            let mask = lanes(i, len);
            let (pp, mp, vp) = (params.as_mut_ptr().add(i), m.as_mut_ptr().add(i), v.as_mut_ptr().add(i));
            let g = _mm512_maskz_loadu_ps(mask, grad.as_ptr().add(i));
            let mm = flush(_mm512_add_ps(_mm512_mul_ps(b1v, _mm512_maskz_loadu_ps(mask, mp)), _mm512_mul_ps(c1v, g)), tiny);
            let vv =
                flush(_mm512_add_ps(_mm512_mul_ps(b2v, _mm512_maskz_loadu_ps(mask, vp)), _mm512_mul_ps(_mm512_mul_ps(c2v, g), g)), tiny);
            let step = _mm512_div_ps(_mm512_mul_ps(lrv, mm), _mm512_add_ps(_mm512_sqrt_ps(vv), epsv));
            _mm512_mask_storeu_ps(mp, mask, mm);
            _mm512_mask_storeu_ps(vp, mask, vv);
            _mm512_mask_storeu_ps(pp, mask, _mm512_sub_ps(_mm512_maskz_loadu_ps(mask, pp), step));
        }
    }

    /// x, or +0 where |x| < `tiny` (a NaN stays).
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn flush(x: __m512, tiny: __m512) -> __m512 {
        _mm512_mask_mov_ps(x, _mm512_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_abs_ps(x), tiny), _mm512_setzero_ps())
    }

    /// A deterministic spread of values: both signs, zeros, magnitudes over many binades.
    fn probe_values(len: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..len)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let u = (s >> 40) as u32;
                if u.is_multiple_of(11) {
                    0.0
                } else {
                    let mag = (u & 0xffff) as f32 / 65536.0 + 0.5;
                    let exp = ((u >> 16) % 24) as i32 - 12;
                    let x = mag * 2f32.powi(exp);
                    if u & 0x80_0000 != 0 {
                        -x
                    } else {
                        x
                    }
                }
            })
            .collect()
    }

    /// `gemm` against `matrixmultiply::sgemm` on partial tiles, two k-blocks and strided A,
    /// with beta 0 and 1: true when every bit agrees.
    pub(super) fn probe() -> bool {
        let (m, k, n) = (37, KC + 44, 21);
        let a = probe_values(m * k, 1);
        let b = probe_values(k * n, 2);
        let bias = probe_values(n, 3);
        let mut ok = true;
        for (rsa, csa, with_bias) in [(k, 1, false), (1, m, true), (k, 1, true)] {
            let mut reference: Vec<f32> = if with_bias { (0..m).flat_map(|_| bias.iter().copied()).collect() } else { vec![0.0; m * n] };
            let mut mine = vec![0.0f32; m * n];
            // SAFETY: A is m x k with strides (rsa, csa) inside `a` (both layouts fit exactly),
            // B k x n row-major inside `b`, C m x n row-major inside `reference`.
            unsafe {
                matrixmultiply::sgemm(
                    m,
                    k,
                    n,
                    1.0,
                    a.as_ptr(),
                    rsa as isize,
                    csa as isize,
                    b.as_ptr(),
                    n as isize,
                    1,
                    if with_bias { 1.0 } else { 0.0 },
                    reference.as_mut_ptr(),
                    n as isize,
                    1,
                );
            }
            let init = if with_bias { Init::Bias(&bias) } else { Init::Zero };
            // SAFETY: avx512f was detected by the caller; the operands are those above.
            unsafe { gemm(m, k, n, Strided { data: &a, rs: rsa, cs: csa }, &b, n, &mut mine, n, init, Finish::Keep) };
            ok &= reference.iter().zip(&mine).all(|(x, y)| x.to_bits() == y.to_bits());
        }
        ok
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transposes_of_odd_shapes() {
        if !available() {
            return;
        }
        for (rows, cols) in [(1, 1), (16, 16), (19, 37), (64, 8), (8, 64), (33, 17)] {
            let (lds, ldd) = (cols + 3, rows + 5);
            let src: Vec<f32> = (0..rows * lds).map(|i| i as f32).collect();
            let mut dst = vec![-1.0; cols * ldd];
            transpose(rows, cols, &src, lds, &mut dst, ldd);
            for c in 0..cols {
                for r in 0..ldd {
                    let want = if r < rows { src[r * lds + c] } else { -1.0 };
                    assert_eq!(dst[c * ldd + r], want, "{rows} x {cols} at {r}, {c}");
                }
            }
        }
    }
}
