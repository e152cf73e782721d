//! The instruction sets the kernels are compiled for, and the run-time choice among them.
//!
//! A kernel is written once, generic over a `pulp` SIMD token ([`Isa`], a [`pulp::Simd`] with
//! the little the batch kernels need beyond it), and [`Kernel::run`] compiles and calls it for
//! the instruction set asked for: AVX-512 (`pulp::x86::V4`, 16 lanes), AVX2 with FMA
//! (`pulp::x86::V3`, 8 lanes) or plain Rust for the baseline target (`pulp::Scalar256b`, 8
//! lanes). A token exists only once its features are detected on the running CPU, so the
//! generic code is safe; `vectorize` compiles it with those features enabled.
//!
//! Bits depend on the instruction set through two things only, both fixed here: the lane
//! count (which samples share a lane, and how lanes are summed) and whether a multiply-add is
//! fused (one rounding on V3 and V4, two in the portable code, as on the baseline target a
//! fused one would be a slow library call).

use pulp::{Scalar256b, Simd};

#[cfg(target_arch = "x86_64")]
use pulp::x86::{V3, V4};

/// Which compiled version of a kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// AVX-512 (x86-64-v4: avx512f, bw, cd, dq, vl, with AVX2 and FMA), 16 lanes.
    Avx512,
    /// AVX2 with fused multiply-add (x86-64-v3), 8 lanes.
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
            Self::Avx2Fma => V3::is_available(),
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => V4::is_available(),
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

    /// Runs `op` compiled for this kernel's instruction set, or the portable one where this
    /// CPU has not got it.
    #[inline]
    pub(crate) fn run<Op: IsaOp>(self, op: Op) -> Op::Output {
        #[cfg(target_arch = "x86_64")]
        match self {
            Self::Avx512 => {
                if let Some(s) = V4::try_new() {
                    return s.vectorize(Vectorized(s, op));
                }
            }
            Self::Avx2Fma => {
                if let Some(s) = V3::try_new() {
                    return s.vectorize(Vectorized(s, op));
                }
            }
            Self::Portable => {}
        }
        op.run(Scalar256b)
    }
}

/// `op` with its token, for pulp's `vectorize`, which compiles `call` with the token's
/// features enabled. Everything below `call` is `#[inline(always)]` (a closure would be
/// inlined only at the compiler's discretion, and compiled without the features if not).
#[cfg(target_arch = "x86_64")]
struct Vectorized<S, Op>(S, Op);

#[cfg(target_arch = "x86_64")]
impl<S: Isa, Op: IsaOp> pulp::NullaryFnOnce for Vectorized<S, Op> {
    type Output = Op::Output;

    #[inline(always)]
    fn call(self) -> Op::Output {
        self.1.run(self.0)
    }
}

/// A computation generic over the instruction set, for [`Kernel::run`]. Its `run` must be
/// `#[inline(always)]`, so that it is compiled inside the function that enables the features.
pub(crate) trait IsaOp {
    /// What it returns.
    type Output;
    /// The computation with the token `s`.
    fn run<S: Isa>(self, s: S) -> Self::Output;
}

/// A [`pulp::Simd`] token with what the batch kernels need beyond pulp's generic operations.
pub(crate) trait Isa: Simd {
    /// x86's vector instructions (V3, V4): [`Isa::mul_add`] rounds once, and pulp's minimum is
    /// `minps`; else the portable code's separate operations.
    const NATIVE: bool;

    /// a b + c: fused on V3 and V4 (`vfmadd`), a product and a sum in the portable code.
    #[inline(always)]
    fn mul_add(self, a: Self::f32s, b: Self::f32s, c: Self::f32s) -> Self::f32s {
        if Self::NATIVE {
            self.mul_add_f32s(a, b, c)
        } else {
            self.add_f32s(self.mul_f32s(a, b), c)
        }
    }

    /// c - a b, fused as [`Isa::mul_add`] is (`vfnmadd`).
    #[inline(always)]
    fn neg_mul_add(self, a: Self::f32s, b: Self::f32s, c: Self::f32s) -> Self::f32s {
        if Self::NATIVE {
            self.negate_mul_add_f32s(a, b, c)
        } else {
            self.sub_f32s(c, self.mul_f32s(a, b))
        }
    }

    /// `b` where b < a, else `a` (so a NaN `a` stays): x86's `minps b, a`.
    #[inline(always)]
    fn min_or_nan(self, a: Self::f32s, b: Self::f32s) -> Self::f32s {
        if Self::NATIVE {
            self.min_f32s(b, a)
        } else {
            self.select_f32s(self.less_than_f32s(b, a), b, a)
        }
    }

    /// Lane k of the result: the sum of the lanes of `a[k]` (`a` is one vector per lane), by
    /// halving: lanes l and l + N/2 first, then l and l + N/4 of those, and so on.
    fn lane_sums(self, a: &[Self::f32s]) -> Self::f32s;
}

impl Isa for Scalar256b {
    const NATIVE: bool = false;

    /// ((0 + 4) + (2 + 6)) + ((1 + 5) + (3 + 7)), as the AVX2 kernel.
    #[inline(always)]
    fn lane_sums(self, a: &[Self::f32s]) -> Self::f32s {
        let mut out = [0.0f32; 8];
        for (o, v) in out.iter_mut().zip(a) {
            let v: [f32; 8] = pulp::cast(*v);
            *o = ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]));
        }
        pulp::cast(out)
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The lane sums by butterflies: a blend, a two-source permute and an add per step, so
    //! that a vector's worth of sums costs a few instructions per sum.
    use super::Isa;
    use pulp::cast;
    use pulp::x86::{V3, V4};
    use std::arch::x86_64::{__m256, __m512, __m512i};

    impl Isa for V3 {
        const NATIVE: bool = true;

        /// ((0 + 4) + (2 + 6)) + ((1 + 5) + (3 + 7)), as the portable kernel.
        #[inline(always)]
        fn lane_sums(self, a: &[Self::f32s]) -> Self::f32s {
            let a: &[Self::f32s; 8] = a.try_into().expect("eight vectors");
            let v = |k: usize| -> __m256 { cast(a[k]) };
            // lanes 0-3 of s[k] sum a[k], lanes 4-7 a[k + 4]; then t[k] has a[k], a[k + 2],
            // a[k + 4], a[k + 6] in lane pairs; then lane k has a[k]
            let b4 = |x: __m256, y: __m256| {
                // [x.lo + x.hi | y.hi + y.lo] (in 128-bit halves)
                self.avx._mm256_add_ps(self.avx._mm256_blend_ps::<0xF0>(x, y), self.avx._mm256_permute2f128_ps::<0x21>(x, y))
            };
            let b2 = |x: __m256, y: __m256| {
                // lanes 0, 1 of each half: x's pairs (0 + 2, 1 + 3); lanes 2, 3: y's
                self.avx._mm256_add_ps(self.avx._mm256_blend_ps::<0xCC>(x, y), self.avx._mm256_shuffle_ps::<0x4E>(x, y))
            };
            let b1 = |x: __m256, y: __m256| {
                // even lanes: x's pairs (l + l + 1); odd lanes: y's
                let swapped = self.avx._mm256_permute_ps::<0xB1>(self.avx._mm256_blend_ps::<0x55>(x, y));
                self.avx._mm256_add_ps(self.avx._mm256_blend_ps::<0xAA>(x, y), swapped)
            };
            let s = [b4(v(0), v(4)), b4(v(1), v(5)), b4(v(2), v(6)), b4(v(3), v(7))];
            let t = [b2(s[0], s[2]), b2(s[1], s[3])];
            cast(b1(t[0], t[1]))
        }
    }

    impl Isa for V4 {
        const NATIVE: bool = true;

        #[inline(always)]
        fn lane_sums(self, a: &[Self::f32s]) -> Self::f32s {
            let a: &[Self::f32s; 16] = a.try_into().expect("sixteen vectors");
            let b8 = |k: usize| butterfly::<8>(self, cast(a[k]), cast(a[k + 8]));
            let s = [b8(0), b8(1), b8(2), b8(3), b8(4), b8(5), b8(6), b8(7)];
            let b4 = |k: usize| butterfly::<4>(self, s[k], s[k + 4]);
            let t = [b4(0), b4(1), b4(2), b4(3)];
            let u = [butterfly::<2>(self, t[0], t[2]), butterfly::<2>(self, t[1], t[3])];
            cast(butterfly::<1>(self, u[0], u[1]))
        }
    }

    /// Lanes l of a and l + D of a added where l has bit D clear, lanes l of b and l - D of b
    /// where it is set.
    #[inline(always)]
    fn butterfly<const D: usize>(s: V4, a: __m512, b: __m512) -> __m512 {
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
        let idx: __m512i = cast(idx);
        s.avx512f._mm512_add_ps(s.avx512f._mm512_mask_blend_ps(mask, a, b), s.avx512f._mm512_permutex2var_ps(a, idx, b))
    }
}
