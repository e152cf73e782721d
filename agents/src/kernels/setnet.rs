//! AVX-512 kernels of the set network's minibatch passes ([`crate::setnet`]), bit for bit the
//! results of the `matrixmultiply::sgemm` calls and loops they replace: the checked entry
//! points, each of which runs its kernel on pulp's AVX-512 token (`pulp::x86::V4`).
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
//! They are used only where [`available`] says so: AVX-512 detected (x86-64-v4, which includes
//! avx512f, the condition on which `matrixmultiply` picks that kernel) and a probe against
//! `sgemm` on shapes with partial tiles and two k-blocks agreeing to the bit; else the callers
//! keep `sgemm`. The tests of [`crate::setnet`] compare every pass with the `sgemm` path bit
//! for bit.
//!
//! The kernels are written once over pulp's generic SIMD token where the operations have a
//! generic form (the product's tiles: `gemm.rs`; the pooling: `pool.rs`; Adam: `adam.rs`),
//! and for AVX-512 alone where they are permutes (`pairs.rs`). Nothing in them is fused that
//! the width would change: an element's arithmetic is the same at any lane count. The entry
//! points below check every operand's extent; the kernels read and write through pointers
//! only inside it (`lanes.rs`, which checks each offset again in debug builds).

#[cfg(target_arch = "x86_64")]
mod adam;
#[cfg(target_arch = "x86_64")]
mod gemm;
#[cfg(target_arch = "x86_64")]
mod lanes;
#[cfg(target_arch = "x86_64")]
mod pairs;
#[cfg(target_arch = "x86_64")]
mod pool;
#[cfg(target_arch = "x86_64")]
mod probe;

#[cfg(target_arch = "x86_64")]
use pulp::x86::V4;

/// Rows of B (columns of A) in one of `matrixmultiply`'s k-blocks for f32 (`S_KC`).
pub(crate) const KC: usize = 256;

/// Numbers per row of the embedding's input (the set network's follower features): the
/// inner dimension [`gemm()`] and [`embed_pool()`] are specialised for.
pub(crate) const FEATURES: usize = 8;

/// Width of the output layer's rows (one value per heading): two rows fill a 16-lane vector.
pub(crate) const OUTPUTS: usize = 8;

/// Whether the kernels run here and reproduce `sgemm` (checked once).
pub(crate) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static OK: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *OK.get_or_init(|| V4::try_new().is_some_and(probe::probe))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The AVX-512 token; panics unless [`available`].
#[cfg(target_arch = "x86_64")]
fn token() -> V4 {
    assert!(available(), "the AVX-512 kernels are not available");
    V4::try_new().expect("available() found AVX-512")
}

/// A kernel call on operands that its entry point has checked, for [`run`].
#[cfg(target_arch = "x86_64")]
trait OnV4 {
    /// The call.
    ///
    /// # Safety
    /// The operands are as the entry point that made `self` checks them.
    unsafe fn run(self, s: V4);
}

/// Runs `kernel` with the AVX-512 token `s`, compiled with its features: pulp's `vectorize`
/// enables them for `Call::call`, and everything below it is `#[inline(always)]` (a closure
/// would be inlined only at the compiler's discretion, and compiled without the features if
/// not).
///
/// # Safety
/// As for [`OnV4::run`].
#[cfg(target_arch = "x86_64")]
unsafe fn run<K: OnV4>(s: V4, kernel: K) {
    struct Call<K>(V4, K);
    impl<K: OnV4> pulp::NullaryFnOnce for Call<K> {
        type Output = ();
        #[inline(always)]
        fn call(self) {
            // SAFETY: a `Call` is made only by `run`, whose caller vouches for the operands
            unsafe { self.1.run(self.0) }
        }
    }
    s.vectorize(Call(s, kernel))
}

/// Implements [`OnV4`] for each `$operands => $kernel`: the call `$kernel(token, operands)`.
#[cfg(target_arch = "x86_64")]
macro_rules! on_v4 {
    ($($operands:ident => $kernel:ident),* $(,)?) => {$(
        impl super::OnV4 for $operands<'_> {
            #[inline(always)]
            #[allow(unused_unsafe)]
            unsafe fn run(self, s: pulp::x86::V4) {
                // SAFETY: the promise of the caller of `run`
                unsafe { $kernel(s, self) }
            }
        }
    )*};
}
#[cfg(target_arch = "x86_64")]
use on_v4;

/// How the first k-block's chain `ab` of an element (row i, column j) becomes C.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Init<'a> {
    /// C = ab (`sgemm` with beta 0).
    Zero,
    /// C = `bias[j]` + ab (`sgemm` with beta 1 on rows filled with `bias`).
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
    // SAFETY: the assertions above bound every element the strides address inside the slices
    unsafe {
        run(token(), gemm::Gemm { m, k, n, a, b, ldb, c, ldc, init, finish })
    }
}

/// The embedding layer, its ReLU and the pooling of a batch of `n` views of `nf` followers
/// (`x`: (n nf) x 8): E = relu(b_e + X W_e) ((n nf) x e, written to `embedded`: the chains of
/// `sgemm` with beta 1 on rows of b_e, then the ReLU) and [`pool()`] of E into `pooled`.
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
    // SAFETY: 1 <= nf <= 8; the assertions bound every access
    unsafe {
        run(token(), pool::EmbedPool { nf, op: pool::Embed { n, e, x, we, be, inv, ldp }, embedded, pooled })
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
    // SAFETY: nf >= 1; the assertions bound every access
    unsafe {
        run(token(), pool::Pool { n, nf, e, embedded, inv, pooled, ldp })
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
    // SAFETY: the assertions and the resizes bound every access
    unsafe {
        run(token(), pairs::OutputLayer { n, h, hidden, wo, bo, q, pairs, wd })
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
    // SAFETY: the assertions bound every access
    unsafe {
        run(token(), pairs::OutputGradient { n, h, hidden, dq, g })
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
    // SAFETY: the assertions bound every access
    unsafe {
        run(token(), pairs::Transpose { rows, cols, src, lds, dst, ldd })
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
    // SAFETY: nf >= 1; the assertions bound every access
    unsafe {
        run(token(), pool::PoolBackward { n, nf, e, embedded, d_pooled, ldp, inv, d_embedded })
    }
}

/// `out[j] = 0 + m[0][j] + m[1][j] + ...` over the rows of `m` (width `out.len()`), in row
/// order: the scalar loop's sums.
pub(crate) fn column_sums(m: &[f32], out: &mut [f32]) {
    assert!(available(), "the AVX-512 kernels are not available");
    if out.is_empty() {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a safe kernel
    unsafe {
        run(token(), pool::ColumnSums { m, out })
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
    // SAFETY: a safe kernel
    unsafe {
        run(token(), adam::Adam { params, grad, m, v, rates: adam::Rates { b1, b2, eps, lr } })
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

    /// The product's tiles at `s`'s width against `sgemm`, bit for bit.
    #[cfg(target_arch = "x86_64")]
    fn product_bits<S: pulp::Simd>(s: S, name: &str) {
        // partial tiles and vectors, k = 8 (the specialised one), two k-blocks, strided A
        for (m, k, n) in [(37, KC + 44, 21), (5, FEATURES, 70), (19, 3, 33), (64, 2 * KC + 1, 64)] {
            let a = probe::probe_values(m * k, 4);
            let b = probe::probe_values(k * n, 5);
            let bias = probe::probe_values(n, 6);
            for (rsa, csa, with_bias) in [(k, 1, false), (1, m, true)] {
                let reference = probe::sgemm(m, k, n, &a, rsa, csa, &b, with_bias.then_some(&bias[..]));
                let mut mine = vec![0.0f32; m * n];
                let init = if with_bias { Init::Bias(&bias) } else { Init::Zero };
                let op = gemm::Gemm {
                    m,
                    n,
                    k,
                    a: Strided { data: &a, rs: rsa, cs: csa },
                    b: &b,
                    ldb: n,
                    c: &mut mine,
                    ldc: n,
                    init,
                    finish: Finish::Keep,
                };
                // SAFETY: A is m x k with strides (rsa, csa) inside `a`, B k x n inside `b`, C
                // m x n inside `mine`, the bias n long
                unsafe { gemm::gemm(s, op) };
                assert!(reference.iter().zip(&mine).all(|(x, y)| x.to_bits() == y.to_bits()), "{name}: {m} x {k} x {n}");
            }
        }
    }

    /// An element's arithmetic does not depend on the lane count: the generic product gives
    /// `sgemm`'s bits at 16 lanes, at 8 and at 1 (there with fused multiply-adds in software).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_product_has_the_bits_of_sgemm_at_every_width() {
        if !available() {
            return;
        }
        // outside `vectorize` the intrinsics are not inlined: slow, but the same operations
        product_bits(pulp::x86::V4::try_new().unwrap(), "V4");
        product_bits(pulp::x86::V3::try_new().unwrap(), "V3");
        product_bits(pulp::Scalar, "scalar");
    }
}
