//! A set's layers, shared by the set and team networks: one ReLU layer applied to every member
//! of a set (a follower, a leader), the members' embeddings pooled by mean and by max, and the
//! gradients of both. The pooled vector does not depend on the members' order or number.

use super::dense::{column_sums, fill_rows, gemm, relu};
use std::ops::Range;

/// Mean and max of the rows `range` of `emb` (width `e`) into `mean` and `max` (0 when empty).
pub(crate) fn pool_rows(emb: &[f32], e: usize, range: Range<usize>, mean: &mut [f32], max: &mut [f32]) {
    mean.fill(0.0);
    max.fill(0.0);
    let count = range.len();
    for row in emb[range.start * e..range.end * e].chunks_exact(e) {
        for ((m, x), r) in mean.iter_mut().zip(max.iter_mut()).zip(row) {
            *m += r;
            *x = x.max(*r); // embeddings are >= 0: a max from 0 is the max
        }
    }
    let inv = 1.0 / count.max(1) as f32;
    for m in mean.iter_mut() {
        *m *= inv;
    }
}

/// The gradient at the embeddings (rows `range` of `emb`, width `e`) of their mean (`d_mean`)
/// and max (`d_max`, to the first row holding it), through the ReLU, into `d` (same rows).
pub(crate) fn pool_rows_backward(emb: &[f32], e: usize, range: Range<usize>, d_mean: &[f32], d_max: &[f32], d: &mut [f32]) {
    let count = range.len();
    if count == 0 {
        return;
    }
    let inv = 1.0 / count as f32;
    let a = &emb[range.start * e..range.end * e];
    let dd = &mut d[range.start * e..range.end * e];
    for (ar, dr) in a.chunks_exact(e).zip(dd.chunks_exact_mut(e)) {
        for ((x, g), dm) in ar.iter().zip(dr.iter_mut()).zip(d_mean) {
            *g = if *x > 0.0 { dm * inv } else { 0.0 };
        }
    }
    for k in 0..e {
        let mut best = 0;
        for j in 1..count {
            if a[j * e + k] > a[best * e + k] {
                best = j;
            }
        }
        if a[best * e + k] > 0.0 {
            dd[best * e + k] += d_max[k];
        }
    }
}

/// The embeddings of `rows` rows of `x` (width `features`): ReLU(x W + b) into `out`.
pub(crate) fn embed_rows(rows: usize, features: usize, x: &[f32], w: &[f32], b: &[f32], out: &mut Vec<f32>) {
    let e = b.len();
    fill_rows(out, rows, b);
    if rows > 0 && e > 0 {
        gemm(rows, features, e, x, (features, 1), w, (e, 1), 1.0, out);
    }
    relu(out);
}

/// The gradients of [`embed_rows`] with respect to its weights (`grad_w`, written) and biases
/// (`grad_b`, added to), from the gradient `d` at its `rows` outputs (width `grad_b.len()`).
pub(crate) fn embed_rows_backward(rows: usize, features: usize, x: &[f32], d: &[f32], grad_w: &mut [f32], grad_b: &mut [f32]) {
    if rows > 0 {
        let e = grad_b.len();
        gemm(features, rows, e, x, (1, features), d, (e, 1), 0.0, grad_w);
        column_sums(d, grad_b);
    }
}
