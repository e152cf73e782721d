//! A fast f32 minibatch fit of the paper's network (one tanh layer, one output: the crate's
//! `QNet`): loss and gradient of a batch, batch-major (the parameters and Adam stay in `QNet`
//! and its f64 optimiser, which convert to and from this kernel's flat f32 parameters).
//!
//! The kernel keeps the batch in the vector lanes: inputs come input-major (`x[i * n + j]` is
//! input `i` of sample `j`), every hidden unit's pre-activation, activation and back-propagated
//! error is a row over the batch, and each weight gradient is a dot product of two such rows.
//! It runs in three passes over a batch, one vector of samples (8 or 16) at a time:
//!
//! 1. the pre-activations of a block of up to [`MAX_BLOCK`] hidden units, held in registers
//!    while the inputs stream past (one broadcast weight and one FMA per input and unit);
//! 2. tanh ([`tanh_in_place`]), the output, the error, d loss / d q, d loss / d pre-activation;
//! 3. the gradients: d W1 (one dot product per input and unit), d b1, d w2 and d b2, each
//!    first a vector of partial sums; then the lanes of a vector's worth of those vectors are
//!    summed at once by butterflies (a blend, a two-source permute and an add per step).
//!
//! Scratch rows start on cache lines, so that 512-bit loads never straddle two.
//!
//! One generic kernel is compiled three times ([`Kernel`]): for AVX-512 (16 lanes) and for AVX2
//! with FMA (8 lanes), chosen at run time by what the CPU has, and in plain Rust for the
//! baseline target (8 lanes, no fused multiply-add). Results are deterministic: no threads and
//! a fixed summation order, so the bits depend only on the inputs and on the kernel (which
//! fixes the lane count and whether multiply-adds are fused).
//!
//! ```
//! use agents::mlp32::Mlp32Batch;
//! // 12 inputs, 10 hidden units: W1 (120), b1 (10), w2 (10), b2 (1)
//! let params: Vec<f32> = (0..141).map(|k| ((k * 7919) % 200) as f32 / 1000.0 - 0.1).collect();
//! let mut fit = Mlp32Batch::from_flat(12, 10, params).unwrap();
//! let xs = vec![0.5f32; 12 * 64]; // 12 inputs x 64 samples, input-major
//! let ys = vec![0.25f32; 64];
//! let (loss, grads) = fit.loss_and_grads(&xs, &ys);
//! assert!(loss.is_finite() && grads.len() == 141);
//! ```

/// Hidden units whose pre-activations or dot products are held in registers at once: twelve
/// accumulators, an input vector and a broadcast weight fit the sixteen AVX2 registers.
pub const MAX_BLOCK: usize = 12;

/// Which compiled version of the kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// AVX-512 (with AVX2 and FMA), 16 lanes.
    Avx512,
    /// AVX2 with fused multiply-add, 8 lanes.
    Avx2Fma,
    /// Plain Rust for the baseline target: 8 lanes, no fused multiply-add.
    Portable,
}

impl Kernel {
    /// Every kernel, fastest first.
    pub const ALL: [Kernel; 3] = [Kernel::Avx512, Kernel::Avx2Fma, Kernel::Portable];

    /// The fastest kernel this CPU runs.
    pub fn detect() -> Self {
        Self::ALL.into_iter().find(|k| k.available()).unwrap_or(Self::Portable)
    }

    /// Whether this CPU runs the kernel.
    pub fn available(self) -> bool {
        match self {
            Self::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Self::Avx2Fma => x86::Avx2::detect().is_some(),
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => x86::Avx512::detect().is_some(),
            #[cfg(not(target_arch = "x86_64"))]
            Self::Avx2Fma | Self::Avx512 => false,
        }
    }

    /// Samples per vector.
    pub fn lanes(self) -> usize {
        match self {
            Self::Avx512 => 16,
            Self::Avx2Fma | Self::Portable => 8,
        }
    }
}

/// The parameters of a paper network in f32, with the scratch of the batch kernel.
///
/// Parameters and gradients are flat in `QNet::flat` order: W1 column-major (for each input,
/// all hidden units: exactly the order in which the forward pass broadcasts them), b1, w2, b2.
#[derive(Debug, Clone)]
pub struct Mlp32Batch {
    inputs: usize,
    hidden: usize,
    /// The hidden units split into blocks of at most [`MAX_BLOCK`]: (first unit, units).
    blocks: Vec<(usize, usize)>,
    params: Vec<f32>,
    grads: Vec<f32>,
    kernel: Kernel,
    /// The batch size and lane count the scratch below is laid out for.
    layout: (usize, usize),
    /// Hidden pre-activations, then activations, vector-major: for each vector of samples,
    /// every hidden unit's vector, so that a block of units is one short run.
    act: Vec<f32>,
    /// d loss / d pre-activation, same layout.
    dpre: Vec<f32>,
    /// d loss / d q per sample (zero in the padding).
    dq: Vec<f32>,
    /// 1 for a sample of the batch, 0 for the padding up to whole vectors.
    mask: Vec<f32>,
    /// A vector per gradient entry, zeros to a whole number of vectors of them.
    partials: Vec<f32>,
    /// Inputs and labels copied with zero padding when the batch is not whole vectors.
    xpad: Vec<f32>,
    ypad: Vec<f32>,
}

impl Mlp32Batch {
    /// A network from its parameters in `QNet::flat` order, with the fastest kernel of this
    /// CPU; `None` if the length is wrong or a layer is empty.
    pub fn from_flat(inputs: usize, hidden: usize, params: Vec<f32>) -> Option<Self> {
        if inputs == 0 || hidden == 0 || params.len() != inputs * hidden + 2 * hidden + 1 {
            return None;
        }
        let count = hidden.div_ceil(MAX_BLOCK);
        let mut blocks = Vec::with_capacity(count);
        let mut h0 = 0;
        for b in 0..count {
            // as even as possible: 10 -> [10], 24 -> [12, 12], 13 -> [7, 6]
            let nh = hidden / count + usize::from(b < hidden % count);
            blocks.push((h0, nh));
            h0 += nh;
        }
        let grads = vec![0.0; params.len()];
        Some(Self {
            inputs,
            hidden,
            blocks,
            params,
            grads,
            kernel: Kernel::detect(),
            layout: (0, 0),
            act: vec![],
            dpre: vec![],
            dq: vec![],
            mask: vec![],
            partials: vec![],
            xpad: vec![],
            ypad: vec![],
        })
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Number of hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// The kernel in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Selects a kernel (to compare them); refuses one this CPU cannot run and returns false.
    pub fn set_kernel(&mut self, kernel: Kernel) -> bool {
        if kernel.available() {
            self.kernel = kernel;
        }
        self.kernel == kernel
    }

    /// The parameters, in `QNet::flat` order.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The parameters, mutable (same order).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The gradient of the last [`Mlp32Batch::loss_and_grads`], in `QNet::flat` order.
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    /// Mean squared error of the batch and its gradient, as `QNet::loss_and_grads` (eq. 3).
    ///
    /// `xs` is input-major, `xs[i * n + j]` input `i` of sample `j`, with `n = ys.len()` the
    /// batch size. The gradient is flat in `QNet::flat` order. An empty batch has a NaN loss
    /// and a zero gradient, as in f64.
    pub fn loss_and_grads(&mut self, xs: &[f32], ys: &[f32]) -> (f64, &[f32]) {
        let n = ys.len();
        assert_eq!(xs.len(), self.inputs * n, "xs holds inputs x batch values, input-major");
        if n == 0 {
            self.grads.fill(0.0);
            return (f64::NAN, &self.grads);
        }
        let lanes = self.kernel.lanes();
        let bp = n.div_ceil(lanes) * lanes;
        let partials = self.params.len().div_ceil(lanes) * lanes * lanes;
        if self.layout != (n, lanes) {
            self.layout = (n, lanes);
            for (v, len) in
                [(&mut self.act, self.hidden * bp), (&mut self.dpre, self.hidden * bp), (&mut self.dq, bp), (&mut self.mask, bp)]
            {
                v.clear();
                v.resize(len + ALIGN_SLACK, 0.0);
            }
            for (j, m) in aligned(&mut self.mask, bp).iter_mut().enumerate() {
                *m = if j < n { 1.0 } else { 0.0 };
            }
            // the entries past the gradient's are never written: they stay zero
            self.partials.clear();
            self.partials.resize(partials + ALIGN_SLACK, 0.0);
        }
        // a batch of whole vectors is read in place; any other is copied with zero padding
        let (x, ld, y) = if n == bp {
            (xs, n, ys)
        } else {
            self.xpad.resize(self.inputs * bp + ALIGN_SLACK, 0.0);
            let xpad = aligned(&mut self.xpad, self.inputs * bp);
            for (row, pad) in xs.chunks_exact(n).zip(xpad.chunks_exact_mut(bp)) {
                pad[..n].copy_from_slice(row);
                pad[n..].fill(0.0);
            }
            self.ypad.resize(bp + ALIGN_SLACK, 0.0);
            let ypad = aligned(&mut self.ypad, bp);
            ypad[..n].copy_from_slice(ys);
            ypad[n..].fill(0.0);
            (&*xpad, bp, &*ypad)
        };
        let args = Args {
            g: Geom { inputs: self.inputs, n, hidden: self.hidden, bp, ld },
            blocks: &self.blocks,
            params: &self.params,
            x,
            y,
            mask: aligned(&mut self.mask, bp),
            act: aligned(&mut self.act, self.hidden * bp),
            dpre: aligned(&mut self.dpre, self.hidden * bp),
            dq: aligned(&mut self.dq, bp),
            partials: aligned(&mut self.partials, partials),
            grads: &mut self.grads,
        };
        let loss = dispatch(self.kernel, args);
        (loss / n as f64, &self.grads)
    }
}

/// Extra f32 a scratch vector holds, so that a run of it can start on a cache line.
const ALIGN_SLACK: usize = 15;

/// `len` values of `v` (which holds `len + ALIGN_SLACK`) from a 64-byte boundary, so that no
/// 512-bit vector of the scratch straddles two cache lines (a split load costs two). The same
/// run every call, as long as `v` is not reallocated.
fn aligned(v: &mut [f32], len: usize) -> &mut [f32] {
    // align_offset may give up (usize::MAX): then any start is correct, only slower
    let at = v.as_ptr().align_offset(64).min(ALIGN_SLACK);
    &mut v[at..at + len]
}

/// tanh of every value of `v`, with `kernel` (or the portable one if this CPU cannot run it):
/// the batch kernel's tanh, for other uses and for tests.
///
/// Plain arithmetic, no table and no branch, so that it runs a vector at a time; within 1e-7
/// absolute of the true tanh over the whole line (the worst measured is 8.9e-8; rounding the
/// exact value to f32 alone costs up to 3e-8):
///
/// tanh |x| = A / (A + 2) with A = e^(2|x|) - 1, computed without cancellation: 2|x| (clamped
/// to 20: tanh 10 is 1 in f32) = n ln 2 + r with n an integer and |r| <= ln 2 / 2; e^r - 1 =
/// r + r^2 P(r) with P of degree 4, fitted by weighted least squares on Chebyshev nodes to the
/// relative error of e^r - 1; A = 2^n (e^r - 1) + 2^n - 1 with 2^n built in the exponent bits.
/// A's relative error of a few ulps shrinks by 2 / (A + 2) in the quotient, so the result is
/// within about two roundings of tanh at any x, near 0 included; the sign of x is put back
/// last.
///
/// Odd; a NaN stays NaN; +-inf give +-1.
pub fn tanh_in_place(kernel: Kernel, v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    match kernel {
        Kernel::Avx512 => {
            if let Some(s) = x86::Avx512::detect() {
                // SAFETY: `tanh_avx512` needs avx512f, avx2 and fma; the token exists only
                // once all three are detected on the running CPU.
                return unsafe { x86::tanh_avx512(s, v) };
            }
        }
        Kernel::Avx2Fma => {
            if let Some(s) = x86::Avx2::detect() {
                // SAFETY: `tanh_avx2` needs avx2 and fma; the token exists only once both are
                // detected on the running CPU.
                return unsafe { x86::tanh_avx2(s, v) };
            }
        }
        Kernel::Portable => {}
    }
    let _ = kernel;
    tanh_slice(Portable, v);
}

#[inline(always)]
fn tanh_slice<S: Simd>(s: S, v: &mut [f32]) {
    let whole = v.len() / S::N * S::N;
    let (whole, rest) = v.split_at_mut(whole);
    for c in s.chunks_mut(whole) {
        s.store(tanh_v(s, s.load(c)), c);
    }
    let mut pad = S::A::default();
    pad.as_mut()[..rest.len()].copy_from_slice(rest);
    s.store(tanh_v(s, s.load(&pad)), &mut pad);
    rest.copy_from_slice(&pad.as_ref()[..rest.len()]);
}

/// The vector tanh of [`tanh_in_place`].
#[inline(always)]
fn tanh_v<S: Simd>(s: S, x: S::V) -> S::V {
    /// e^r - 1 - r = r^2 (P[4] + P[3] r + .. + P[0] r^4) on |r| <= ln 2 / 2.
    const P: [f32; 5] = [1.385_815_8e-3, 8.366_682e-3, 4.166_759_6e-2, 1.666_654_2e-1, 4.999_999_7e-1];
    let c = |v: f32| s.splat(v);
    let ax = s.abs(x);
    let y = s.min_or_nan(s.add(ax, ax), c(20.0));
    // adding ROUND rounds y / ln 2 to an integer n, which then sits in the low mantissa bits
    let t = s.mul_add(y, c(std::f32::consts::LOG2_E), c(ROUND));
    let n = s.sub(t, c(ROUND));
    // ln 2 in one f32 (2e-9 off): r is off by n 2e-9 at most, which A / (A + 2) damps away
    let r = s.mul_add(n, c(-std::f32::consts::LN_2), y);
    let mut p = c(P[0]);
    for &k in &P[1..] {
        p = s.mul_add(p, r, c(k));
    }
    let em1_r = s.mul_add(p, s.mul(r, r), r);
    let two_n = s.exp2_of_rounded(t);
    let a = s.mul_add(two_n, em1_r, s.sub(two_n, c(1.0)));
    s.with_sign_of(s.div(a, s.add(a, c(2.0))), x)
}

/// 1.5 * 2^23: x + ROUND is x rounded to an integer, in the low bits of the mantissa.
const ROUND: f32 = 12_582_912.0;

/// The vector operations of the kernel, `N` f32 lanes at a time. Implemented by a token type
/// per instruction set: holding one proves that the CPU runs its instructions.
trait Simd: Copy {
    /// Lanes.
    const N: usize;
    /// `N` f32 in memory: `[f32; N]`.
    type A: Copy + Default + AsRef<[f32]> + AsMut<[f32]>;
    /// `N` f32 in a register.
    type V: Copy;
    /// `v` (a multiple of `N` long) as vectors.
    fn chunks(self, v: &[f32]) -> &[Self::A];
    /// `v` (a multiple of `N` long) as vectors, mutable.
    fn chunks_mut(self, v: &mut [f32]) -> &mut [Self::A];
    fn load(self, a: &Self::A) -> Self::V;
    fn store(self, v: Self::V, out: &mut Self::A);
    #[inline(always)]
    fn to_array(self, v: Self::V) -> Self::A {
        let mut out = Self::A::default();
        self.store(v, &mut out);
        out
    }
    fn splat(self, v: f32) -> Self::V;
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    fn div(self, a: Self::V, b: Self::V) -> Self::V;
    /// a b + c, fused where the instruction set has it.
    fn mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// c - a b, fused where the instruction set has it.
    fn neg_mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    fn abs(self, a: Self::V) -> Self::V;
    /// `a` (not negative) with the sign of `b`.
    fn with_sign_of(self, a: Self::V, b: Self::V) -> Self::V;
    /// `b` where b < a, else `a` (so a NaN `a` stays).
    fn min_or_nan(self, a: Self::V, b: Self::V) -> Self::V;
    /// 2^n for t = n + [`ROUND`], 0 <= n < 128.
    fn exp2_of_rounded(self, t: Self::V) -> Self::V;
    /// Lane k of `out`: the sum of the lanes of `a[k]` (`a` is `N` vectors), by butterflies:
    /// lanes l and l + N/2 first, then l and l + N/4 of those, and so on.
    fn sums(self, a: &[Self::A], out: &mut Self::A);
}

/// Plain Rust on arrays, for any target: 8 lanes, no fused multiply-add.
#[derive(Clone, Copy)]
struct Portable;

#[inline(always)]
fn map2(a: [f32; 8], b: [f32; 8], f: impl Fn(f32, f32) -> f32) -> [f32; 8] {
    let mut out = a;
    for (o, &bl) in out.iter_mut().zip(&b) {
        *o = f(*o, bl);
    }
    out
}

impl Simd for Portable {
    const N: usize = 8;
    type A = [f32; 8];
    type V = [f32; 8];
    #[inline(always)]
    fn chunks(self, v: &[f32]) -> &[[f32; 8]] {
        v.as_chunks().0
    }
    #[inline(always)]
    fn chunks_mut(self, v: &mut [f32]) -> &mut [[f32; 8]] {
        v.as_chunks_mut().0
    }
    #[inline(always)]
    fn load(self, a: &[f32; 8]) -> [f32; 8] {
        *a
    }
    #[inline(always)]
    fn store(self, v: [f32; 8], out: &mut [f32; 8]) {
        *out = v;
    }
    #[inline(always)]
    fn splat(self, v: f32) -> [f32; 8] {
        [v; 8]
    }
    #[inline(always)]
    fn add(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        map2(a, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        map2(a, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        map2(a, b, |x, y| x * y)
    }
    #[inline(always)]
    fn div(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        map2(a, b, |x, y| x / y)
    }
    #[inline(always)]
    fn mul_add(self, a: [f32; 8], b: [f32; 8], c: [f32; 8]) -> [f32; 8] {
        self.add(self.mul(a, b), c)
    }
    #[inline(always)]
    fn neg_mul_add(self, a: [f32; 8], b: [f32; 8], c: [f32; 8]) -> [f32; 8] {
        self.sub(c, self.mul(a, b))
    }
    #[inline(always)]
    fn abs(self, a: [f32; 8]) -> [f32; 8] {
        map2(a, a, |x, _| x.abs())
    }
    #[inline(always)]
    fn with_sign_of(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        map2(a, b, |x, y| f32::from_bits(x.to_bits() | (y.to_bits() & 0x8000_0000)))
    }
    #[inline(always)]
    fn min_or_nan(self, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        map2(a, b, |x, y| if y < x { y } else { x })
    }
    #[inline(always)]
    fn exp2_of_rounded(self, t: [f32; 8]) -> [f32; 8] {
        map2(t, t, |x, _| f32::from_bits(x.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(127) << 23))
    }
    /// ((0 + 4) + (2 + 6)) + ((1 + 5) + (3 + 7)), as the AVX2 kernel.
    #[inline(always)]
    fn sums(self, a: &[[f32; 8]], out: &mut [f32; 8]) {
        for (o, v) in out.iter_mut().zip(a) {
            *o = ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]));
        }
    }
}

/// The AVX2 and AVX-512 kernels.
///
/// The intrinsics are `#[target_feature]` functions: each token method calls them in an
/// `unsafe` block whose soundness rests on the token (an [`x86::Avx2`] exists only once
/// [`x86::Avx2::detect`] found avx2 and fma on the running CPU, an [`x86::Avx512`] once
/// avx512f, avx2 and fma), and on the pointer arguments of loads and stores being references
/// to whole vectors. The methods are `#[inline(always)]`, so they are compiled into the
/// `#[target_feature]` kernels that call them, where the intrinsics inline.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{kernel, tanh_slice, Args, Simd, ROUND};
    use std::arch::x86_64::*;

    /// AVX2 and FMA on 256-bit registers. Only [`Avx2::detect`] makes one.
    #[derive(Clone, Copy)]
    pub(super) struct Avx2(());

    impl Avx2 {
        /// The token, if this CPU has avx2 and fma.
        pub(super) fn detect() -> Option<Self> {
            (is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")).then_some(Self(()))
        }
    }

    /// AVX-512 on 512-bit registers. Only [`Avx512::detect`] makes one.
    #[derive(Clone, Copy)]
    pub(super) struct Avx512(());

    impl Avx512 {
        /// The token, if this CPU has avx512f, avx2 and fma.
        pub(super) fn detect() -> Option<Self> {
            (is_x86_feature_detected!("avx512f") && Avx2::detect().is_some()).then_some(Self(()))
        }
    }

    /// The kernel compiled for AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn kernel_avx2(s: Avx2, a: Args<'_>) -> f64 {
        kernel(s, a)
    }

    /// The kernel compiled for AVX-512.
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) fn kernel_avx512(s: Avx512, a: Args<'_>) -> f64 {
        kernel(s, a)
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn tanh_avx2(s: Avx2, v: &mut [f32]) {
        tanh_slice(s, v)
    }

    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) fn tanh_avx512(s: Avx512, v: &mut [f32]) {
        tanh_slice(s, v)
    }

    impl Simd for Avx2 {
        const N: usize = 8;
        type A = [f32; 8];
        type V = __m256;
        #[inline(always)]
        fn chunks(self, v: &[f32]) -> &[[f32; 8]] {
            v.as_chunks().0
        }
        #[inline(always)]
        fn chunks_mut(self, v: &mut [f32]) -> &mut [[f32; 8]] {
            v.as_chunks_mut().0
        }
        #[inline(always)]
        fn load(self, a: &[f32; 8]) -> __m256 {
            // SAFETY: avx is present (the token); `a` is valid for reading 8 f32, and loadu
            // needs no alignment.
            unsafe { _mm256_loadu_ps(a.as_ptr()) }
        }
        #[inline(always)]
        fn store(self, v: __m256, out: &mut [f32; 8]) {
            // SAFETY: avx is present (the token); `out` is valid for writing 8 f32, and storeu
            // needs no alignment.
            unsafe { _mm256_storeu_ps(out.as_mut_ptr(), v) }
        }
        #[inline(always)]
        fn splat(self, v: f32) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_set1_ps(v) }
        }
        #[inline(always)]
        fn add(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_div_ps(a, b) }
        }
        #[inline(always)]
        fn mul_add(self, a: __m256, b: __m256, c: __m256) -> __m256 {
            // SAFETY: fma is present (the token).
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn neg_mul_add(self, a: __m256, b: __m256, c: __m256) -> __m256 {
            // SAFETY: fma is present (the token).
            unsafe { _mm256_fnmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn abs(self, a: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), a) }
        }
        #[inline(always)]
        fn with_sign_of(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_or_ps(a, _mm256_and_ps(_mm256_set1_ps(-0.0), b)) }
        }
        #[inline(always)]
        fn min_or_nan(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token). min_ps(b, a) is b < a ? b : a.
            unsafe { _mm256_min_ps(b, a) }
        }
        #[inline(always)]
        fn exp2_of_rounded(self, t: __m256) -> __m256 {
            // SAFETY: avx2 is present (the token).
            unsafe {
                let bits = _mm256_add_epi32(_mm256_castps_si256(t), _mm256_set1_epi32(127 - ROUND.to_bits() as i32));
                _mm256_castsi256_ps(_mm256_slli_epi32::<23>(bits))
            }
        }
        /// ((0 + 4) + (2 + 6)) + ((1 + 5) + (3 + 7)), as the portable kernel.
        #[inline(always)]
        fn sums(self, a: &[[f32; 8]], out: &mut [f32; 8]) {
            let a: &[[f32; 8]; 8] = a.try_into().expect("eight vectors");
            let v = |k: usize| self.load(&a[k]);
            // lanes 0-3 of s[k] sum a[k], lanes 4-7 a[k + 4]; then t[k] has a[k], a[k + 2],
            // a[k + 4], a[k + 6] in lane pairs; then lane k has a[k]
            let s = [self.butterfly4(v(0), v(4)), self.butterfly4(v(1), v(5)), self.butterfly4(v(2), v(6)), self.butterfly4(v(3), v(7))];
            let t = [self.butterfly2(s[0], s[2]), self.butterfly2(s[1], s[3])];
            self.store(self.butterfly1(t[0], t[1]), out);
        }
    }

    impl Avx2 {
        /// [a.lo + a.hi | b.hi + b.lo] (in 128-bit halves).
        #[inline(always)]
        fn butterfly4(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_add_ps(_mm256_blend_ps::<0xF0>(a, b), _mm256_permute2f128_ps::<0x21>(a, b)) }
        }

        /// Lanes 0, 1 of each 128-bit half: a's pairs (0 + 2, 1 + 3); lanes 2, 3: b's.
        #[inline(always)]
        fn butterfly2(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_add_ps(_mm256_blend_ps::<0xCC>(a, b), _mm256_shuffle_ps::<0x4E>(a, b)) }
        }

        /// Even lanes: a's pairs (l + l + 1); odd lanes: b's.
        #[inline(always)]
        fn butterfly1(self, a: __m256, b: __m256) -> __m256 {
            // SAFETY: avx is present (the token).
            unsafe { _mm256_add_ps(_mm256_blend_ps::<0xAA>(a, b), _mm256_permute_ps::<0xB1>(_mm256_blend_ps::<0x55>(a, b))) }
        }
    }

    impl Avx512 {
        /// Lanes l of a and l + D of a added where l has bit D clear, lanes l of b and l - D
        /// of b where it is set.
        #[inline(always)]
        fn butterfly<const D: usize>(self, a: __m512, b: __m512) -> __m512 {
            let idx: [i32; 16] = const {
                let mut idx = [0; 16];
                let mut l = 0;
                while l < 16 {
                    // 0..16 pick from a, 16..32 from b
                    idx[l] = if l & D == 0 { l + D } else { 16 + l - D } as i32;
                    l += 1;
                }
                idx
            };
            let mask: u16 = const {
                let mut m = 0;
                let mut l = 0;
                while l < 16 {
                    if l & D != 0 {
                        m |= 1 << l;
                    }
                    l += 1;
                }
                m
            };
            // SAFETY: avx512f is present (the token); `idx` is valid for reading 16 i32, and
            // loadu needs no alignment.
            unsafe {
                let idx = _mm512_loadu_epi32(idx.as_ptr());
                _mm512_add_ps(_mm512_mask_blend_ps(mask, a, b), _mm512_permutex2var_ps(a, idx, b))
            }
        }

        #[inline(always)]
        fn cast_int(self, a: __m512) -> __m512i {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_castps_si512(a) }
        }

        #[inline(always)]
        fn cast_float(self, a: __m512i) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_castsi512_ps(a) }
        }
    }

    impl Simd for Avx512 {
        const N: usize = 16;
        type A = [f32; 16];
        type V = __m512;
        #[inline(always)]
        fn chunks(self, v: &[f32]) -> &[[f32; 16]] {
            v.as_chunks().0
        }
        #[inline(always)]
        fn chunks_mut(self, v: &mut [f32]) -> &mut [[f32; 16]] {
            v.as_chunks_mut().0
        }
        #[inline(always)]
        fn load(self, a: &[f32; 16]) -> __m512 {
            // SAFETY: avx512f is present (the token); `a` is valid for reading 16 f32, and
            // loadu needs no alignment.
            unsafe { _mm512_loadu_ps(a.as_ptr()) }
        }
        #[inline(always)]
        fn store(self, v: __m512, out: &mut [f32; 16]) {
            // SAFETY: avx512f is present (the token); `out` is valid for writing 16 f32, and
            // storeu needs no alignment.
            unsafe { _mm512_storeu_ps(out.as_mut_ptr(), v) }
        }
        #[inline(always)]
        fn splat(self, v: f32) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_set1_ps(v) }
        }
        #[inline(always)]
        fn add(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_div_ps(a, b) }
        }
        #[inline(always)]
        fn mul_add(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn neg_mul_add(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_fnmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn abs(self, a: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            unsafe { _mm512_abs_ps(a) }
        }
        #[inline(always)]
        fn with_sign_of(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            let sign = unsafe { _mm512_and_si512(self.cast_int(b), _mm512_set1_epi32(i32::MIN)) };
            // SAFETY: as above.
            self.cast_float(unsafe { _mm512_or_si512(self.cast_int(a), sign) })
        }
        #[inline(always)]
        fn min_or_nan(self, a: __m512, b: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token). min_ps(b, a) is b < a ? b : a.
            unsafe { _mm512_min_ps(b, a) }
        }
        #[inline(always)]
        fn exp2_of_rounded(self, t: __m512) -> __m512 {
            // SAFETY: avx512f is present (the token).
            let bits =
                unsafe { _mm512_slli_epi32::<23>(_mm512_add_epi32(self.cast_int(t), _mm512_set1_epi32(127 - ROUND.to_bits() as i32))) };
            self.cast_float(bits)
        }
        #[inline(always)]
        fn sums(self, a: &[[f32; 16]], out: &mut [f32; 16]) {
            let a: &[[f32; 16]; 16] = a.try_into().expect("sixteen vectors");
            let v = |k: usize| self.load(&a[k]);
            let b8 = |k: usize| self.butterfly::<8>(v(k), v(k + 8));
            let s = [b8(0), b8(1), b8(2), b8(3), b8(4), b8(5), b8(6), b8(7)];
            let b4 = |k: usize| self.butterfly::<4>(s[k], s[k + 4]);
            let t = [b4(0), b4(1), b4(2), b4(3)];
            let u = [self.butterfly::<2>(t[0], t[2]), self.butterfly::<2>(t[1], t[3])];
            self.store(self.butterfly::<1>(u[0], u[1]), out);
        }
    }
}

/// Sizes of one batch as the kernel lays it out.
#[derive(Clone, Copy)]
struct Geom {
    inputs: usize,
    /// The batch size.
    n: usize,
    hidden: usize,
    /// The batch size rounded up to whole vectors.
    bp: usize,
    /// Row length of the inputs (the batch size, or `bp` when padded).
    ld: usize,
}

/// Everything one call of the kernel reads and writes.
struct Args<'a> {
    g: Geom,
    blocks: &'a [(usize, usize)],
    params: &'a [f32],
    /// Inputs, input-major, rows of `g.ld`.
    x: &'a [f32],
    /// Labels, `g.bp` of them.
    y: &'a [f32],
    mask: &'a [f32],
    act: &'a mut [f32],
    dpre: &'a mut [f32],
    dq: &'a mut [f32],
    /// One vector per gradient entry (and zeros to whole groups of lanes): its lanes' sum.
    partials: &'a mut [f32],
    grads: &'a mut [f32],
}

/// Runs `kernel` if this CPU can, else the portable one. The scratch of `a` is laid out for
/// `kernel`'s lanes, which are a multiple of the portable kernel's.
fn dispatch(kernel: Kernel, a: Args<'_>) -> f64 {
    #[cfg(target_arch = "x86_64")]
    match kernel {
        Kernel::Avx512 => {
            if let Some(s) = x86::Avx512::detect() {
                // SAFETY: `kernel_avx512` needs avx512f, avx2 and fma; the token exists only
                // once all three are detected on the running CPU.
                return unsafe { x86::kernel_avx512(s, a) };
            }
        }
        Kernel::Avx2Fma => {
            if let Some(s) = x86::Avx2::detect() {
                // SAFETY: `kernel_avx2` needs avx2 and fma; the token exists only once both
                // are detected on the running CPU.
                return unsafe { x86::kernel_avx2(s, a) };
            }
        }
        Kernel::Portable => {}
    }
    let _ = kernel;
    kernel_portable(a)
}

/// The kernel for the baseline target.
fn kernel_portable(a: Args<'_>) -> f64 {
    kernel(Portable, a)
}

/// Runs `$body` with `$c` a constant equal to `$nh`, 1 ..= [`MAX_BLOCK`].
macro_rules! with_block {
    ($nh:expr, $c:ident => $body:expr) => {
        with_block!(@arms $nh, $c, $body, 1 2 3 4 5 6 7 8 9 10 11 12)
    };
    (@arms $nh:expr, $c:ident, $body:expr, $($k:literal)*) => {
        match $nh {
            $($k => {
                const $c: usize = $k;
                $body
            })*
            _ => unreachable!("hidden blocks have 1 ..= MAX_BLOCK units"),
        }
    };
}

/// Loss sum and gradient of a batch (the caller divides the loss by the batch size).
#[inline(always)]
fn kernel<S: Simd>(s: S, a: Args<'_>) -> f64 {
    let Args { g, blocks, params, x, y, mask, act, dpre, dq, partials, grads } = a;
    let hidden = g.hidden;
    let n1 = g.inputs * hidden;
    let (w1, rest) = params.split_at(n1);
    let (b1, rest) = rest.split_at(hidden);
    let (w2, b2) = (&rest[..hidden], rest[hidden]);
    let (act, dpre, dq) = (s.chunks_mut(act), s.chunks_mut(dpre), s.chunks_mut(dq));
    let (y, mask) = (s.chunks(y), s.chunks(mask));

    // 1. pre-activations
    for &(h0, nh) in blocks {
        with_block!(nh, NH => forward_block::<S, NH>(s, g, h0, w1, b1, x, act));
    }

    // 2. activations, output, error, d loss / d q, d loss / d pre-activation
    let scale = s.splat(2.0 / g.n as f32);
    let one = s.splat(1.0);
    let mut loss = [0.0f64; 16];
    let mut gb2 = s.splat(0.0);
    let steps = act.chunks_exact_mut(hidden).zip(dpre.chunks_exact_mut(hidden)).zip(y).zip(mask).zip(dq.iter_mut());
    for ((((a, dp), yv), mv), dqv) in steps {
        let mut q = s.splat(b2);
        for (ah, &w) in a.iter_mut().zip(w2) {
            let t = tanh_v(s, s.load(ah));
            s.store(t, ah);
            q = s.mul_add(s.splat(w), t, q);
        }
        let e = s.mul(s.sub(q, s.load(yv)), s.load(mv));
        for (l, &v) in loss.iter_mut().zip(s.to_array(e).as_ref()) {
            *l += v as f64 * v as f64;
        }
        let d = s.mul(scale, e);
        gb2 = s.add(gb2, d);
        s.store(d, dqv);
        for ((dph, ah), &w) in dp.iter_mut().zip(a.iter()).zip(w2) {
            let av = s.load(ah);
            s.store(s.mul(s.mul(s.splat(w), d), s.neg_mul_add(av, av, one)), dph);
        }
    }

    // 3. gradients: dot products over the batch, in the lanes of one vector per gradient entry
    // (entry o of d W1 is unit o % hidden against input o / hidden, then d b1 against the mask,
    // d w2 against d loss / d q, d b2: the QNet::flat order), then the lanes summed
    let partials = s.chunks_mut(partials);
    for &(h0, nh) in blocks {
        with_block!(nh, NH => {
            for (i, xrow) in x.chunks_exact(g.ld).enumerate() {
                dot_block::<S, NH>(s, dpre, hidden, h0, s.chunks(&xrow[..g.bp]), &mut partials[i * hidden + h0..]);
            }
            dot_block::<S, NH>(s, dpre, hidden, h0, mask, &mut partials[n1 + h0..]);
            dot_block::<S, NH>(s, act, hidden, h0, dq, &mut partials[n1 + hidden + h0..]);
        });
    }
    s.store(gb2, &mut partials[n1 + 2 * hidden]);
    let (whole, rest) = grads.split_at_mut(grads.len() / S::N * S::N);
    let mut groups = partials.chunks_exact(S::N);
    for (out, group) in s.chunks_mut(whole).iter_mut().zip(&mut groups) {
        s.sums(group, out);
    }
    if !rest.is_empty() {
        let mut sums = S::A::default();
        s.sums(groups.next().expect("partials padded to whole groups"), &mut sums);
        rest.copy_from_slice(&sums.as_ref()[..rest.len()]);
    }
    loss.iter().sum()
}

/// Pre-activations b1 + W1 x of hidden units `h0 .. h0 + NH` into `act`.
#[inline(always)]
fn forward_block<S: Simd, const NH: usize>(s: S, g: Geom, h0: usize, w1: &[f32], b1: &[f32], x: &[f32], act: &mut [S::A]) {
    let bias: &[f32; NH] = b1[h0..h0 + NH].try_into().expect("a block inside the hidden layer");
    for (c, step) in act.chunks_exact_mut(g.hidden).enumerate() {
        let out: &mut [S::A; NH] = (&mut step[h0..h0 + NH]).try_into().expect("NH units");
        let mut acc = [s.splat(0.0); NH];
        for (a, &b) in acc.iter_mut().zip(bias) {
            *a = s.splat(b);
        }
        for (wcol, xrow) in w1.chunks_exact(g.hidden).zip(x.chunks_exact(g.ld)) {
            let xv = s.load(&s.chunks(xrow)[c]);
            let w: &[f32; NH] = wcol[h0..h0 + NH].try_into().expect("NH weights");
            for (a, &wk) in acc.iter_mut().zip(w) {
                *a = s.mul_add(s.splat(wk), xv, *a);
            }
        }
        for (o, &a) in out.iter_mut().zip(&acc) {
            s.store(a, o);
        }
    }
}

/// out[k]: the products over the batch of unit h0 + k of `rows` (vector-major, `hidden` units a
/// vector) with `v`, summed to one vector.
#[inline(always)]
fn dot_block<S: Simd, const NH: usize>(s: S, rows: &[S::A], hidden: usize, h0: usize, v: &[S::A], out: &mut [S::A]) {
    let mut acc = [s.splat(0.0); NH];
    for (step, vv) in rows.chunks_exact(hidden).zip(v) {
        let r: &[S::A; NH] = step[h0..h0 + NH].try_into().expect("NH units");
        let vv = s.load(vv);
        for (a, rk) in acc.iter_mut().zip(r) {
            *a = s.mul_add(s.load(rk), vv, *a);
        }
    }
    let out: &mut [S::A; NH] = (&mut out[..NH]).try_into().expect("NH entries");
    for (o, &a) in out.iter_mut().zip(&acc) {
        s.store(a, o);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Rng;

    /// A random batch, input-major in f32.
    fn batch(rng: &mut Rng, inputs: usize, n: usize) -> (Vec<f32>, Vec<f32>) {
        let xs: Vec<f32> = (0..inputs * n).map(|_| rng.range(0.0, 3.0) as f32).collect();
        let ys: Vec<f32> = (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        (xs, ys)
    }

    /// Random parameters as a paper network starts (W1 ~ N(0, 1/inputs), w2 ~ N(0, 1/hidden),
    /// zero biases), in `QNet::flat` order.
    fn random_params(rng: &mut Rng, inputs: usize, hidden: usize) -> Vec<f32> {
        let (s1, s2) = (1.0 / (inputs as f64).sqrt(), 1.0 / (hidden as f64).sqrt());
        let mut p: Vec<f64> = (0..inputs * hidden).map(|_| s1 * rng.normal()).collect();
        p.extend(std::iter::repeat_n(0.0, hidden));
        p.extend((0..hidden).map(|_| s2 * rng.normal()));
        p.push(0.0);
        p.iter().map(|&v| v as f32).collect()
    }

    /// The loss and gradient in f64 sample by sample, as `QNet::loss_and_grads` defines them:
    /// e = w2 . tanh(W1 x + b1) + b2 - y, loss = mean e^2.
    fn reference(inputs: usize, hidden: usize, params: &[f32], xs: &[f32], ys: &[f32]) -> (f64, Vec<f64>) {
        let p: Vec<f64> = params.iter().map(|&v| v as f64).collect();
        let (n, n1) = (ys.len(), inputs * hidden);
        let (w1, b1, w2, b2) = (&p[..n1], &p[n1..n1 + hidden], &p[n1 + hidden..n1 + 2 * hidden], p[n1 + 2 * hidden]);
        let (mut loss, mut g) = (0.0, vec![0.0; p.len()]);
        for (j, &y) in ys.iter().enumerate() {
            let x = |i: usize| xs[i * n + j] as f64;
            let act: Vec<f64> = (0..hidden).map(|h| (b1[h] + (0..inputs).map(|i| w1[i * hidden + h] * x(i)).sum::<f64>()).tanh()).collect();
            let e = b2 + act.iter().zip(w2).map(|(a, w)| a * w).sum::<f64>() - y as f64;
            loss += e * e;
            let dq = 2.0 * e / n as f64;
            for h in 0..hidden {
                let dpre = w2[h] * dq * (1.0 - act[h] * act[h]);
                for i in 0..inputs {
                    g[i * hidden + h] += dpre * x(i);
                }
                g[n1 + h] += dpre;
                g[n1 + hidden + h] += act[h] * dq;
            }
            g[n1 + 2 * hidden] += dq;
        }
        (loss / n as f64, g)
    }

    /// The kernels this CPU runs.
    fn kernels() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.available()).collect()
    }

    /// Worst error of the f32 gradient per block (W1, b1, w2, b2) relative to the largest f64
    /// gradient of that block, and the relative error of the loss.
    fn errors(inputs: usize, hidden: usize, n: usize, seed: u64, kernel: Kernel) -> ([f64; 4], f64) {
        let mut rng = Rng::new(seed);
        // non-zero biases, so that b1 and b2 are exercised too
        let params: Vec<f32> = random_params(&mut rng, inputs, hidden).iter().map(|&v| (v as f64 + 0.1 * rng.normal()) as f32).collect();
        let (xs, ys) = batch(&mut rng, inputs, n);
        // the reference sees the same f32 weights, so that only the kernel's error counts
        let (l64, g64) = reference(inputs, hidden, &params, &xs, &ys);
        let mut fit = Mlp32Batch::from_flat(inputs, hidden, params).unwrap();
        assert!(fit.set_kernel(kernel));
        let (l32, g32) = fit.loss_and_grads(&xs, &ys);
        let n1 = inputs * hidden;
        let reference = [&g64[..n1], &g64[n1..n1 + hidden], &g64[n1 + hidden..n1 + 2 * hidden], &g64[n1 + 2 * hidden..]];
        let mut at = 0;
        let mut worst = [0.0; 4];
        for (w, r) in worst.iter_mut().zip(reference) {
            let scale = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            for (k, &v) in r.iter().enumerate() {
                *w = f64::max(*w, (g32[at + k] as f64 - v).abs() / scale);
            }
            at += r.len();
        }
        assert_eq!(at, g32.len());
        (worst, (l32 - l64).abs() / l64)
    }

    #[test]
    fn gradients_match_f64() {
        // the paper's shape, then hidden and batch sizes that leave partial blocks and vectors
        for (inputs, hidden, n) in [(12, 10, 64), (16, 24, 37), (3, 13, 5), (12, 30, 64), (7, 1, 9)] {
            for kernel in kernels() {
                let (mut worst_g, mut worst_l) = ([0.0f64; 4], 0.0f64);
                for seed in 0..5 {
                    let (g, l) = errors(inputs, hidden, n, 100 + seed, kernel);
                    assert!(g.iter().all(|&e| e < 1e-5), "{inputs}-{hidden} batch {n} {kernel:?} seed {seed}: {g:?}");
                    assert!(l < 1e-6, "{inputs}-{hidden} batch {n} {kernel:?} seed {seed}: loss {l}");
                    worst_g.iter_mut().zip(g).for_each(|(w, e)| *w = w.max(e));
                    worst_l = worst_l.max(l);
                }
                let [w1, b1, w2, b2] = worst_g;
                eprintln!("{inputs}-{hidden} batch {n} {kernel:?}: W1 {w1:.1e} b1 {b1:.1e} w2 {w2:.1e} b2 {b2:.1e} loss {worst_l:.1e}");
            }
        }
    }

    #[test]
    fn deterministic_and_reusable() {
        let mut rng = Rng::new(7);
        let params = random_params(&mut rng, 12, 10);
        let (xs, ys) = batch(&mut rng, 12, 64);
        let (xs2, ys2) = batch(&mut rng, 12, 37);
        for kernel in kernels() {
            let mut a = Mlp32Batch::from_flat(12, 10, params.clone()).unwrap();
            assert!(a.set_kernel(kernel));
            let (la, ga) = a.loss_and_grads(&xs, &ys);
            let ga = ga.to_vec();
            // another batch size in between must not leave anything behind
            a.loss_and_grads(&xs2, &ys2);
            let (lb, gb) = a.loss_and_grads(&xs, &ys);
            assert_eq!(la.to_bits(), lb.to_bits());
            assert!(ga.iter().zip(gb).all(|(x, y)| x.to_bits() == y.to_bits()));
            let mut fresh = Mlp32Batch::from_flat(12, 10, params.clone()).unwrap();
            assert!(fresh.set_kernel(kernel));
            let (lc, gc) = fresh.loss_and_grads(&xs, &ys);
            assert_eq!(la.to_bits(), lc.to_bits());
            assert!(ga.iter().zip(gc).all(|(x, y)| x.to_bits() == y.to_bits()));
            // nor does a kernel of another lane count in between
            for other in kernels() {
                assert!(a.set_kernel(other));
                a.loss_and_grads(&xs2, &ys2);
            }
            assert!(a.set_kernel(kernel));
            let (ld, gd) = a.loss_and_grads(&xs, &ys);
            assert_eq!(la.to_bits(), ld.to_bits());
            assert!(ga.iter().zip(gd).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }

    #[test]
    fn tanh_within_1e7_of_f64() {
        for kernel in kernels() {
            let f = |x: f32| -> f32 {
                let mut v = [x];
                tanh_in_place(kernel, &mut v);
                v[0]
            };
            // an odd count: the last values take the padded path
            let xs: Vec<f32> = (0..=2_000_000).map(|k| (-10.0 + 20.0 * k as f64 / 2e6) as f32).collect();
            let mut ts = xs.clone();
            tanh_in_place(kernel, &mut ts);
            let worst = xs.iter().zip(&ts).map(|(&x, &t)| ((t as f64 - (x as f64).tanh()).abs(), x)).fold((0.0, 0.0), |w, e| {
                if e.0 > w.0 {
                    e
                } else {
                    w
                }
            });
            eprintln!("tanh {kernel:?}: worst {:.2e} at {}", worst.0, worst.1);
            assert!(worst.0 < 1e-7, "{kernel:?}: {worst:?}");
            // odd, exact at 0, saturating, NaN stays NaN
            assert_eq!(f(0.0).to_bits(), 0.0f32.to_bits());
            assert_eq!(f(-0.0).to_bits(), (-0.0f32).to_bits());
            assert_eq!(f(0.3), -f(-0.3));
            assert_eq!(f(2.0), -f(-2.0));
            assert_eq!((f(f32::INFINITY), f(f32::NEG_INFINITY), f(50.0)), (1.0, -1.0, 1.0));
            assert!(f(f32::NAN).is_nan());
            assert_eq!(f(1e-30), 1e-30);
        }
    }

    #[test]
    fn empty_batch_and_bad_lengths() {
        let mut fit = Mlp32Batch::from_flat(4, 3, random_params(&mut Rng::new(1), 4, 3)).unwrap();
        let (loss, g) = fit.loss_and_grads(&[], &[]);
        assert!(loss.is_nan() && g.iter().all(|&v| v == 0.0));
        assert!(Mlp32Batch::from_flat(4, 3, vec![0.0; 21]).is_none());
        assert!(Mlp32Batch::from_flat(0, 3, vec![0.0; 7]).is_none());
        assert!(Mlp32Batch::from_flat(4, 3, vec![0.0; 19]).is_some());
    }

    #[test]
    #[should_panic(expected = "xs holds inputs x batch values")]
    fn inputs_must_fill_the_batch() {
        let mut fit = Mlp32Batch::from_flat(4, 3, random_params(&mut Rng::new(1), 4, 3)).unwrap();
        fit.loss_and_grads(&[0.0; 7], &[0.0; 2]);
    }
}
