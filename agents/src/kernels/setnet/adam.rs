//! The set kernels' Adam update, element by element the operations of the scalar loop,
//! written once over the instruction set in safe code.

use super::on_v4;
use pulp::Simd;

on_v4!(Adam => adam);

/// Adam's constants for one step.
#[derive(Clone, Copy)]
pub(super) struct Rates {
    pub b1: f32,
    pub b2: f32,
    pub eps: f32,
    pub lr: f32,
}

/// The operands of [`super::adam()`]: four slices of the same length.
pub(super) struct Adam<'a> {
    pub params: &'a mut [f32],
    pub grad: &'a [f32],
    pub m: &'a mut [f32],
    pub v: &'a mut [f32],
    pub rates: Rates,
}

/// One Adam update of `params` (see [`super::adam()`]).
#[inline(always)]
pub(super) fn adam<S: Simd>(s: S, op: Adam) {
    let Adam { params, grad, m, v, rates: r } = op;
    let (pv, pt) = S::as_mut_simd_f32s(params);
    let (gv, gt) = S::as_simd_f32s(grad);
    let (mv, mt) = S::as_mut_simd_f32s(m);
    let (vv, vt) = S::as_mut_simd_f32s(v);
    for (((p, &g), m), v) in pv.iter_mut().zip(gv).zip(mv.iter_mut()).zip(vv.iter_mut()) {
        (*p, *m, *v) = step(s, r, *p, g, *m, *v);
    }
    if !pt.is_empty() {
        let load = |x: &[f32]| s.partial_load_f32s(x);
        let (p, m, v) = step(s, r, load(pt), load(gt), load(mt), load(vt));
        s.partial_store_f32s(pt, p);
        s.partial_store_f32s(mt, m);
        s.partial_store_f32s(vt, v);
    }
}

/// The new parameter and moments of one vector: `b1 m + (1 - b1) g`, `b2 v + (1 - b2) g g`,
/// each flushed below 1e-30, and `p - lr m / (sqrt v + eps)`, in separate roundings.
#[inline(always)]
fn step<S: Simd>(s: S, r: Rates, p: S::f32s, g: S::f32s, m: S::f32s, v: S::f32s) -> (S::f32s, S::f32s, S::f32s) {
    let c = |x: f32| s.splat_f32s(x);
    let tiny = c(1e-30);
    let m = flush(s, s.add_f32s(s.mul_f32s(c(r.b1), m), s.mul_f32s(c(1.0 - r.b1), g)), tiny);
    let v = flush(s, s.add_f32s(s.mul_f32s(c(r.b2), v), s.mul_f32s(s.mul_f32s(c(1.0 - r.b2), g), g)), tiny);
    let step = s.div_f32s(s.mul_f32s(c(r.lr), m), s.add_f32s(s.sqrt_f32s(v), c(r.eps)));
    (s.sub_f32s(p, step), m, v)
}

/// x, or +0 where |x| < `tiny` (a NaN stays).
#[inline(always)]
fn flush<S: Simd>(s: S, x: S::f32s, tiny: S::f32s) -> S::f32s {
    s.select_f32s(s.less_than_f32s(s.abs_f32s(x), tiny), s.splat_f32s(0.0), x)
}
