//! The dense building blocks of the set networks: the f32 matrix product (`matrixmultiply`'s
//! `sgemm`), bias rows, ReLU, column sums, and the initial weights of a layer.

use crate::model::Rng;

/// C (m x n) = beta C + A B with A m x k and B k x n, each given with its row and column strides.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_strides: (usize, usize),
    b: &[f32],
    b_strides: (usize, usize),
    beta: f32,
    c: &mut [f32],
) {
    let last =
        |rows: usize, cols: usize, (rs, cs): (usize, usize)| if rows == 0 || cols == 0 { 0 } else { (rows - 1) * rs + (cols - 1) * cs + 1 };
    assert!(a.len() >= last(m, k, a_strides) && b.len() >= last(k, n, b_strides) && c.len() >= m * n, "gemm operands too short");
    // SAFETY: the assertion above checks that every element the strides address lies inside
    // the three slices; `c` does not alias `a` or `b` (it is borrowed mutably).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            a_strides.0 as isize,
            a_strides.1 as isize,
            b.as_ptr(),
            b_strides.0 as isize,
            b_strides.1 as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Fills each of `rows` rows of `out` (width `bias.len()`) with `bias`.
pub(crate) fn fill_rows(out: &mut Vec<f32>, rows: usize, bias: &[f32]) {
    out.clear();
    for _ in 0..rows {
        out.extend_from_slice(bias);
    }
}

/// max(x, 0) of every element.
pub(crate) fn relu(v: &mut [f32]) {
    for x in v {
        *x = x.max(0.0);
    }
}

/// Adds the column sums of `m` (rows of width `g.len()`) to `g`.
pub(crate) fn column_sums(m: &[f32], g: &mut [f32]) {
    for row in m.chunks_exact(g.len()) {
        for (gi, x) in g.iter_mut().zip(row) {
            *gi += x;
        }
    }
}

/// He-normal weights of a layer with `fan_in` inputs, scaled by `gain`: `gain sqrt(2 / fan_in)`
/// times a standard normal draw each, in order.
pub(crate) fn he_fill(weights: &mut [f32], fan_in: usize, gain: f64, rng: &mut Rng) {
    let s = gain * (2.0 / fan_in as f64).sqrt();
    for x in weights {
        *x = (s * rng.normal()) as f32;
    }
}

/// The number type of a single forward pass: f32 as the networks run, f64 for the reference
/// that an exported network (numpy, float64) is checked against. The same operations in the
/// same order either way.
pub trait Real:
    Copy + PartialOrd + std::ops::Add<Output = Self> + std::ops::Mul<Output = Self> + std::ops::AddAssign + std::ops::MulAssign
{
    /// Zero.
    const ZERO: Self;
    /// `v` in this type.
    fn of_f64(v: f64) -> Self;
    /// A parameter (stored as f32) in this type.
    fn of_f32(v: f32) -> Self;
    /// This value as f64.
    fn to_f64(self) -> f64;
    /// The larger of the two (`f32::max`).
    fn maximum(self, other: Self) -> Self;
    /// 1 / n in this type.
    fn recip_count(n: usize) -> Self;
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    fn of_f64(v: f64) -> Self {
        v as f32
    }
    fn of_f32(v: f32) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn maximum(self, other: Self) -> Self {
        self.max(other)
    }
    fn recip_count(n: usize) -> Self {
        1.0 / n as f32
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    fn of_f64(v: f64) -> Self {
        v
    }
    fn of_f32(v: f32) -> Self {
        v as f64
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn maximum(self, other: Self) -> Self {
        self.max(other)
    }
    fn recip_count(n: usize) -> Self {
        1.0 / n as f64
    }
}
