//! The three passes of the paper network's batch kernel ([`super::Mlp32Batch`]), written once
//! over the instruction set ([`Isa`]): pre-activations, then activations, error and d loss /
//! d pre-activation, then the gradients as dot products over the batch and their lane sums.

use super::tanh::tanh_v;
use crate::kernels::isa::{Isa, IsaOp};

/// Hidden units whose pre-activations or dot products are held in registers at once: twelve
/// accumulators, an input vector and a broadcast weight fit the sixteen AVX2 registers.
pub const MAX_BLOCK: usize = 12;

/// Sizes of one batch as the kernel lays it out.
#[derive(Clone, Copy)]
pub(super) struct Geom {
    pub inputs: usize,
    /// The batch size.
    pub n: usize,
    pub hidden: usize,
    /// The batch size rounded up to whole vectors.
    pub bp: usize,
    /// Row length of the inputs (the batch size, or `bp` when padded).
    pub ld: usize,
}

/// Everything one call of the kernel reads and writes; [`IsaOp::run`] returns the loss sum
/// (the caller divides it by the batch size).
pub(super) struct Args<'a> {
    pub g: Geom,
    pub blocks: &'a [(usize, usize)],
    pub params: &'a [f32],
    /// Inputs, input-major, rows of `g.ld`.
    pub x: &'a [f32],
    /// Labels, `g.bp` of them.
    pub y: &'a [f32],
    pub mask: &'a [f32],
    pub act: &'a mut [f32],
    pub dpre: &'a mut [f32],
    pub dq: &'a mut [f32],
    /// One vector per gradient entry (and zeros to whole groups of lanes): its lanes' sum.
    pub partials: &'a mut [f32],
    pub grads: &'a mut [f32],
}

impl IsaOp for Args<'_> {
    type Output = f64;

    #[inline(always)]
    fn run<S: Isa>(self, s: S) -> f64 {
        kernel(s, self)
    }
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

/// The lanes of `v`.
#[inline(always)]
fn lanes<S: Isa>(v: &S::f32s) -> &[f32] {
    pulp::bytemuck::cast_slice(std::slice::from_ref(v))
}

/// Loss sum and gradient of a batch.
#[inline(always)]
fn kernel<S: Isa>(s: S, a: Args<'_>) -> f64 {
    let Args { g, blocks, params, x, y, mask, act, dpre, dq, partials, grads } = a;
    let hidden = g.hidden;
    let n1 = g.inputs * hidden;
    let (w1, rest) = params.split_at(n1);
    let (b1, rest) = rest.split_at(hidden);
    let (w2, b2) = (&rest[..hidden], rest[hidden]);
    let (act, dpre, dq) = (S::as_mut_simd_f32s(act).0, S::as_mut_simd_f32s(dpre).0, S::as_mut_simd_f32s(dq).0);
    let (y, mask) = (S::as_simd_f32s(y).0, S::as_simd_f32s(mask).0);

    // 1. pre-activations
    for &(h0, nh) in blocks {
        with_block!(nh, NH => forward_block::<S, NH>(s, g, h0, w1, b1, x, act));
    }

    // 2. activations, output, error, d loss / d q, d loss / d pre-activation
    let loss = output_and_errors(s, g, w2, b2, y, mask, act, dpre, dq);

    // 3. gradients: dot products over the batch, in the lanes of one vector per gradient entry
    // (entry o of d W1 is unit o % hidden against input o / hidden, then d b1 against the mask,
    // d w2 against d loss / d q, d b2: the QNet::flat order), then the lanes summed
    let (partials, dq) = (S::as_mut_simd_f32s(partials).0, &*dq);
    for &(h0, nh) in blocks {
        with_block!(nh, NH => {
            for (i, xrow) in x.chunks_exact(g.ld).enumerate() {
                dot_block::<S, NH>(s, dpre, hidden, h0, S::as_simd_f32s(&xrow[..g.bp]).0, &mut partials[i * hidden + h0..]);
            }
            dot_block::<S, NH>(s, dpre, hidden, h0, mask, &mut partials[n1 + h0..]);
            dot_block::<S, NH>(s, act, hidden, h0, dq, &mut partials[n1 + hidden + h0..]);
        });
    }
    partials[n1 + 2 * hidden] = loss.1;
    let (whole, rest) = S::as_mut_simd_f32s(grads);
    let mut groups = partials.chunks_exact(S::F32_LANES);
    for (out, group) in whole.iter_mut().zip(&mut groups) {
        *out = s.lane_sums(group);
    }
    if !rest.is_empty() {
        let sums = s.lane_sums(groups.next().expect("partials padded to whole groups"));
        rest.copy_from_slice(&lanes::<S>(&sums)[..rest.len()]);
    }
    loss.0
}

/// Pre-activations b1 + W1 x of hidden units `h0 .. h0 + NH` into `act`.
#[inline(always)]
fn forward_block<S: Isa, const NH: usize>(s: S, g: Geom, h0: usize, w1: &[f32], b1: &[f32], x: &[f32], act: &mut [S::f32s]) {
    let bias: &[f32; NH] = b1[h0..h0 + NH].try_into().expect("a block inside the hidden layer");
    for (c, step) in act.chunks_exact_mut(g.hidden).enumerate() {
        let out: &mut [S::f32s; NH] = (&mut step[h0..h0 + NH]).try_into().expect("NH units");
        let mut acc = [s.splat_f32s(0.0); NH];
        for (a, &b) in acc.iter_mut().zip(bias) {
            *a = s.splat_f32s(b);
        }
        for (wcol, xrow) in w1.chunks_exact(g.hidden).zip(x.chunks_exact(g.ld)) {
            let xv = S::as_simd_f32s(xrow).0[c];
            let w: &[f32; NH] = wcol[h0..h0 + NH].try_into().expect("NH weights");
            for (a, &wk) in acc.iter_mut().zip(w) {
                *a = s.mul_add(s.splat_f32s(wk), xv, *a);
            }
        }
        *out = acc;
    }
}

/// Pass 2 over every vector of samples: tanh of the pre-activations in `act`, the output, the
/// error, d loss / d q into `dq` and d loss / d pre-activation into `dpre`. Returns the loss
/// sum and d b2 as a vector of partial sums.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn output_and_errors<S: Isa>(
    s: S,
    g: Geom,
    w2: &[f32],
    b2: f32,
    y: &[S::f32s],
    mask: &[S::f32s],
    act: &mut [S::f32s],
    dpre: &mut [S::f32s],
    dq: &mut [S::f32s],
) -> (f64, S::f32s) {
    let scale = s.splat_f32s(2.0 / g.n as f32);
    let one = s.splat_f32s(1.0);
    let mut loss = [0.0f64; 16];
    let mut gb2 = s.splat_f32s(0.0);
    let steps = act.chunks_exact_mut(g.hidden).zip(dpre.chunks_exact_mut(g.hidden)).zip(y).zip(mask).zip(dq.iter_mut());
    for ((((a, dp), &yv), &mv), dqv) in steps {
        let mut q = s.splat_f32s(b2);
        for (ah, &w) in a.iter_mut().zip(w2) {
            let t = tanh_v(s, *ah);
            *ah = t;
            q = s.mul_add(s.splat_f32s(w), t, q);
        }
        let e = s.mul_f32s(s.sub_f32s(q, yv), mv);
        for (l, &v) in loss.iter_mut().zip(lanes::<S>(&e)) {
            *l += v as f64 * v as f64;
        }
        let d = s.mul_f32s(scale, e);
        gb2 = s.add_f32s(gb2, d);
        *dqv = d;
        for ((dph, &av), &w) in dp.iter_mut().zip(a.iter()).zip(w2) {
            *dph = s.mul_f32s(s.mul_f32s(s.splat_f32s(w), d), s.neg_mul_add(av, av, one));
        }
    }
    (loss.iter().sum(), gb2)
}

/// `out[k]`: the products over the batch of unit h0 + k of `rows` (vector-major, `hidden` units a
/// vector) with `v`, summed to one vector.
#[inline(always)]
fn dot_block<S: Isa, const NH: usize>(s: S, rows: &[S::f32s], hidden: usize, h0: usize, v: &[S::f32s], out: &mut [S::f32s]) {
    let mut acc = [s.splat_f32s(0.0); NH];
    for (step, &vv) in rows.chunks_exact(hidden).zip(v) {
        let r: &[S::f32s; NH] = step[h0..h0 + NH].try_into().expect("NH units");
        for (a, &rk) in acc.iter_mut().zip(r) {
            *a = s.mul_add(rk, vv, *a);
        }
    }
    let out: &mut [S::f32s; NH] = (&mut out[..NH]).try_into().expect("NH entries");
    *out = acc;
}
