//! The vector tanh of the paper network's batch kernel ([`super`]), written once over
//! the instruction set ([`Isa`]).

use crate::kernels::isa::{Isa, IsaOp, Kernel};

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
    kernel.run(TanhSlice(v))
}

/// [`tanh_in_place`] as an [`IsaOp`].
struct TanhSlice<'a>(&'a mut [f32]);

impl IsaOp for TanhSlice<'_> {
    type Output = ();

    #[inline(always)]
    fn run<S: Isa>(self, s: S) {
        let (whole, rest) = S::as_mut_simd_f32s(self.0);
        for x in whole {
            *x = tanh_v(s, *x);
        }
        if !rest.is_empty() {
            let t = tanh_v(s, s.partial_load_f32s(rest));
            s.partial_store_f32s(rest, t);
        }
    }
}

/// 1.5 * 2^23: x + ROUND is x rounded to an integer, in the low bits of the mantissa.
const ROUND: f32 = 12_582_912.0;

/// The vector tanh of [`tanh_in_place`].
#[inline(always)]
pub(super) fn tanh_v<S: Isa>(s: S, x: S::f32s) -> S::f32s {
    /// e^r - 1 - r = r^2 (P[4] + P[3] r + .. + P[0] r^4) on |r| <= ln 2 / 2.
    const P: [f32; 5] = [1.385_815_8e-3, 8.366_682e-3, 4.166_759_6e-2, 1.666_654_2e-1, 4.999_999_7e-1];
    let c = |v: f32| s.splat_f32s(v);
    let ax = s.abs_f32s(x);
    let y = s.min_or_nan(s.add_f32s(ax, ax), c(20.0));
    // adding ROUND rounds y / ln 2 to an integer n, which then sits in the low mantissa bits
    let t = s.mul_add(y, c(std::f32::consts::LOG2_E), c(ROUND));
    let n = s.sub_f32s(t, c(ROUND));
    // ln 2 in one f32 (2e-9 off): r is off by n 2e-9 at most, which A / (A + 2) damps away
    let r = s.mul_add(n, c(-std::f32::consts::LN_2), y);
    let mut p = c(P[0]);
    for &k in &P[1..] {
        p = s.mul_add(p, r, c(k));
    }
    let em1_r = s.mul_add(p, s.mul_f32s(r, r), r);
    let two_n = exp2_of_rounded(s, t);
    let a = s.mul_add(two_n, em1_r, s.sub_f32s(two_n, c(1.0)));
    with_sign_of(s, s.div_f32s(a, s.add_f32s(a, c(2.0))), x)
}

/// 2^n for t = n + [`ROUND`], 0 <= n < 128: n + 127 shifted into the exponent bits.
#[inline(always)]
fn exp2_of_rounded<S: Isa>(s: S, t: S::f32s) -> S::f32s {
    let bits = s.add_u32s(s.transmute_u32s_f32s(t), s.splat_u32s(127u32.wrapping_sub(ROUND.to_bits())));
    s.transmute_f32s_u32s(s.wrapping_dyn_shl_u32s(bits, s.splat_u32s(23)))
}

/// `a` (not negative) with the sign of `b`.
#[inline(always)]
fn with_sign_of<S: Isa>(s: S, a: S::f32s, b: S::f32s) -> S::f32s {
    s.or_f32s(a, s.and_f32s(s.splat_f32s(-0.0), b))
}
