//! The set kernels' pooling: the embedding layer fused with its ReLU and the pooling of every
//! view's followers (mean and maximum), the pooling alone, its gradient back to the followers,
//! and column sums; written once over the instruction set, the same IEEE operations lane by
//! lane as the scalar loops.

use super::lanes::{by_panels, get, load, parts, store, Part};
use super::{on_v4, FEATURES as NF};
use pulp::Simd;

on_v4!(EmbedPool => embed_pool, Pool => pool, PoolBackward => pool_backward, ColumnSums => column_sums);

/// The operands of [`super::embed_pool()`], as it checks them.
#[derive(Clone, Copy)]
pub(super) struct Embed<'a> {
    /// Views.
    pub n: usize,
    /// Embedding width.
    pub e: usize,
    pub x: &'a [f32],
    pub we: &'a [f32],
    pub be: &'a [f32],
    pub inv: f32,
    /// Row stride of the pooled rows.
    pub ldp: usize,
}

/// [`Embed`] for views of `nf` followers, into `embedded` (E) and `pooled`.
pub(super) struct EmbedPool<'a> {
    pub nf: usize,
    pub op: Embed<'a>,
    pub embedded: &'a mut [f32],
    pub pooled: &'a mut [f32],
}

/// E = relu(b_e + X W_e) into `embedded` and its pooling into `pooled`, for views of `nf`
/// followers: panels of up to two vectors of columns, each view's rows in registers.
///
/// # Safety
/// 1 <= nf <= 8 and the operands as [`super::embed_pool()`] checks them.
#[inline(always)]
pub(super) unsafe fn embed_pool<S: Simd>(s: S, call: EmbedPool) {
    let EmbedPool { nf, op, embedded, pooled } = call;
    let (e, lanes) = (op.e, S::F32_LANES);
    let mut j0 = 0;
    while j0 < e {
        let cols = (e - j0).min(2 * lanes);
        macro_rules! go {
            ($($r:literal)*) => {
                match (nf, cols > lanes, cols % lanes == 0) {
                    $(
                        ($r, false, false) => embed_pool_panel::<S, $r, 1, false>(s, j0, parts::<S, 1>(s, j0, e), op, embedded, pooled),
                        ($r, false, true) => embed_pool_panel::<S, $r, 1, true>(s, j0, parts::<S, 1>(s, j0, e), op, embedded, pooled),
                        ($r, true, false) => embed_pool_panel::<S, $r, 2, false>(s, j0, parts::<S, 2>(s, j0, e), op, embedded, pooled),
                        ($r, true, true) => embed_pool_panel::<S, $r, 2, true>(s, j0, parts::<S, 2>(s, j0, e), op, embedded, pooled),
                    )*
                    _ => unreachable!("1 <= nf <= 8"),
                }
            };
        }
        // SAFETY: the caller's promise, passed on
        unsafe { go!(1 2 3 4 5 6 7 8) };
        j0 += 2 * lanes;
    }
}

/// Columns j0 .. of [`embed_pool`] for views of R followers: each view's R rows in
/// registers, then their ReLU, their stores and their pooling.
///
/// # Safety
/// As for [`embed_pool`], with R = nf.
#[inline(always)]
unsafe fn embed_pool_panel<S: Simd, const R: usize, const NV: usize, const FULL: bool>(
    s: S,
    j0: usize,
    parts: [Part<S>; NV],
    op: Embed,
    out: &mut [f32],
    pool: &mut [f32],
) {
    let (zero, inv, lanes, e) = (s.splat_f32s(0.0), s.splat_f32s(op.inv), S::F32_LANES, op.e);
    let mut bias = [zero; NV];
    for v in 0..NV {
        // SAFETY: columns of b_e inside e (the caller's promise)
        bias[v] = unsafe { load::<S, false>(s, parts[v], op.be, j0 + lanes * v) };
    }
    for b in 0..op.n {
        let mut acc = [[zero; NV]; R];
        for p in 0..NF {
            let mut w = [zero; NV];
            for v in 0..NV {
                // SAFETY: row p of W_e, columns inside e (the caller's promise)
                w[v] = unsafe { load::<S, FULL>(s, parts[v], op.we, p * e + j0 + lanes * v) };
            }
            for (r, acc) in acc.iter_mut().enumerate() {
                // SAFETY: feature p of follower r of view b (the caller's promise)
                let a = s.splat_f32s(unsafe { get(op.x, (b * R + r) * NF + p) });
                for v in 0..NV {
                    acc[v] = s.mul_add_f32s(a, w[v], acc[v]);
                }
            }
        }
        let (mut mean, mut max) = ([zero; NV], [zero; NV]);
        for (r, acc) in acc.iter().enumerate() {
            for v in 0..NV {
                let y = s.max_f32s(s.add_f32s(acc[v], bias[v]), zero);
                // SAFETY: row b R + r of E, columns inside e (the caller's promise)
                unsafe { store::<S, FULL>(s, parts[v], out, (b * R + r) * e + j0 + lanes * v, y) };
                mean[v] = s.add_f32s(mean[v], y);
                max[v] = s.max_f32s(max[v], y); // no NaN and no -0 after the ReLU: the max
            }
        }
        for v in 0..NV {
            let to = b * op.ldp + j0 + lanes * v;
            // SAFETY: the first 2 e entries of row b of the pooled rows (the caller's promise)
            unsafe {
                store::<S, false>(s, parts[v], pool, to, s.mul_f32s(mean[v], inv));
                store::<S, false>(s, parts[v], pool, to + e, max[v]);
            }
        }
    }
}

/// The operands of [`super::pool()`], as it checks them: per view of `nf` rows of E
/// (`embedded`, rows of `e`), the mean (summed from +0 in row order, times `inv`) and the
/// maximum (from +0) into the first 2 e entries of its row of `pooled` (stride `ldp`).
pub(super) struct Pool<'a> {
    pub n: usize,
    pub nf: usize,
    pub e: usize,
    pub embedded: &'a [f32],
    pub inv: f32,
    pub pooled: &'a mut [f32],
    pub ldp: usize,
}

/// # Safety
/// nf >= 1 and the operands as [`super::pool()`] checks them.
#[inline(always)]
pub(super) unsafe fn pool<S: Simd>(s: S, mut op: Pool) {
    // SAFETY: the caller's promise, passed on
    unsafe { by_panels!(s, op.e, pool_panel(&mut op)) }
}

/// # Safety
/// As for [`pool`].
#[inline(always)]
unsafe fn pool_panel<S: Simd, const NV: usize, const FULL: bool>(s: S, j0: usize, parts: [Part<S>; NV], op: &mut Pool) {
    let (zero, invv, lanes, e) = (s.splat_f32s(0.0), s.splat_f32s(op.inv), S::F32_LANES, op.e);
    let (mut mean, mut max) = ([zero; NV], [zero; NV]);
    let (mut b, mut f) = (0, 0);
    for r in 0..op.n * op.nf {
        for v in 0..NV {
            // SAFETY: row r of E, columns inside e (the caller's promise)
            let y = unsafe { load::<S, FULL>(s, parts[v], op.embedded, r * e + j0 + lanes * v) };
            mean[v] = s.add_f32s(mean[v], y);
            max[v] = s.max_f32s(max[v], y); // no NaN and no -0 after the ReLU: the max
        }
        f += 1;
        if f == op.nf {
            for v in 0..NV {
                let to = b * op.ldp + j0 + lanes * v;
                // SAFETY: the first 2 e entries of row b of the pooled rows (the caller's promise)
                unsafe {
                    store::<S, FULL>(s, parts[v], op.pooled, to, s.mul_f32s(mean[v], invv));
                    store::<S, FULL>(s, parts[v], op.pooled, to + e, max[v]);
                }
            }
            (mean, max) = ([zero; NV], [zero; NV]);
            (b, f) = (b + 1, 0);
        }
    }
}

/// The operands of [`super::pool_backward()`], as it checks them: views of `nf` followers, E
/// (`embedded`) and the pooled rows' gradient (`d_pooled`, stride `ldp`) to E's (`d_embedded`).
pub(super) struct PoolBackward<'a> {
    pub n: usize,
    pub nf: usize,
    pub e: usize,
    pub embedded: &'a [f32],
    pub d_pooled: &'a [f32],
    pub ldp: usize,
    pub inv: f32,
    pub d_embedded: &'a mut [f32],
}

/// The gradient through the pooling to every follower's embedding (see
/// [`super::pool_backward()`]).
///
/// # Safety
/// nf >= 1 and the operands as [`super::pool_backward()`] checks them.
#[inline(always)]
pub(super) unsafe fn pool_backward<S: Simd>(s: S, mut op: PoolBackward) {
    // SAFETY: the caller's promise, passed on
    unsafe { by_panels!(s, op.e, pool_backward_panel(&mut op)) }
}

/// # Safety
/// As for [`pool_backward`].
#[inline(always)]
unsafe fn pool_backward_panel<S: Simd, const NV: usize, const FULL: bool>(s: S, j0: usize, parts: [Part<S>; NV], op: &mut PoolBackward) {
    let PoolBackward { n, nf, e, embedded: a, d_pooled: dp, ldp, inv, .. } = *op;
    let d = &mut *op.d_embedded;
    let (zero, invv, lanes) = (s.splat_f32s(0.0), s.splat_f32s(inv), S::F32_LANES);
    for b in 0..n {
        let rows = b * nf * e + j0;
        let (mut share, mut d_max, mut best, mut at) = ([zero; NV], [zero; NV], [zero; NV], [s.splat_u32s(0); NV]);
        for v in 0..NV {
            let c = j0 + lanes * v;
            // SAFETY: the first 2 e entries of row b of d pooled and the first follower's row
            // of E, columns inside e (the caller's promise)
            unsafe {
                share[v] = s.mul_f32s(load::<S, FULL>(s, parts[v], dp, b * ldp + c), invv);
                d_max[v] = load::<S, FULL>(s, parts[v], dp, b * ldp + e + c);
                best[v] = load::<S, FULL>(s, parts[v], a, rows + lanes * v);
            }
        }
        // the first follower holding the maximum, lane by lane
        for f in 1..nf {
            let fv = s.splat_u32s(f as u32);
            for v in 0..NV {
                // SAFETY: follower f's row of E, columns inside e (the caller's promise)
                let y = unsafe { load::<S, FULL>(s, parts[v], a, rows + f * e + lanes * v) };
                let above = s.greater_than_f32s(y, best[v]);
                best[v] = s.select_f32s(above, y, best[v]);
                at[v] = s.select_u32s(above, fv, at[v]);
            }
        }
        let positive: [_; NV] = std::array::from_fn(|v| s.greater_than_f32s(best[v], zero));
        for f in 0..nf {
            let fv = s.splat_u32s(f as u32);
            let to = (b * nf + f) * e + j0;
            for v in 0..NV {
                // SAFETY: as above
                let y = unsafe { load::<S, FULL>(s, parts[v], a, rows + f * e + lanes * v) };
                let g = s.select_f32s(s.greater_than_f32s(y, zero), share[v], zero);
                let here = s.and_m32s(positive[v], s.equal_u32s(at[v], fv));
                let x = s.select_f32s(here, s.add_f32s(g, d_max[v]), g);
                // SAFETY: follower f's row of d E, columns inside e (the caller's promise)
                unsafe { store::<S, FULL>(s, parts[v], d, to + lanes * v, x) };
            }
        }
    }
}

/// The operands of [`super::column_sums()`]: `out[j] = 0 + m[0][j] + m[1][j] + ...` over the
/// rows of `m` (width `out.len()`), in row order.
pub(super) struct ColumnSums<'a> {
    pub m: &'a [f32],
    pub out: &'a mut [f32],
}

/// The sums of [`ColumnSums`].
#[inline(always)]
pub(super) fn column_sums<S: Simd>(s: S, mut op: ColumnSums) {
    let w = op.out.len();
    // SAFETY: the panels' columns are inside rows of w, the width of `out` and of the rows
    unsafe { by_panels!(s, w, column_sums_panel(&mut op)) }
}

/// # Safety
/// The lanes of `parts` from `j0` are inside rows of `op.out.len()`.
#[inline(always)]
unsafe fn column_sums_panel<S: Simd, const NV: usize, const FULL: bool>(s: S, j0: usize, parts: [Part<S>; NV], op: &mut ColumnSums) {
    let lanes = S::F32_LANES;
    let mut acc = [s.splat_f32s(0.0); NV];
    for row in op.m.chunks_exact(op.out.len()) {
        for v in 0..NV {
            // SAFETY: columns inside the row (the caller's promise)
            acc[v] = s.add_f32s(acc[v], unsafe { load::<S, FULL>(s, parts[v], row, j0 + lanes * v) });
        }
    }
    for v in 0..NV {
        // SAFETY: columns inside `out` (the caller's promise)
        unsafe { store::<S, FULL>(s, parts[v], op.out, j0 + lanes * v, acc[v]) };
    }
}
