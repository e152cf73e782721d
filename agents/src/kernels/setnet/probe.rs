//! The probe behind [`super::available`]: the set kernels' product against
//! `matrixmultiply::sgemm` on shapes with partial tiles, two k-blocks and strided A.

use super::gemm::Gemm;
use super::{Finish, Init, Strided, KC};
use pulp::x86::V4;

/// A deterministic spread of values: both signs, zeros, magnitudes over many binades.
pub(super) fn probe_values(len: usize, seed: u64) -> Vec<f32> {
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

/// C = A B (m x k, k x n, A with strides (rsa, csa)) by `sgemm`, with beta 1 on rows of
/// `bias` or beta 0.
#[allow(clippy::too_many_arguments)]
pub(super) fn sgemm(m: usize, k: usize, n: usize, a: &[f32], rsa: usize, csa: usize, b: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    assert!(a.len() >= super::extent(m, k, rsa, csa) && b.len() >= k * n, "operands too short");
    let mut c: Vec<f32> = match bias {
        Some(bias) => (0..m).flat_map(|_| bias[..n].iter().copied()).collect(),
        None => vec![0.0; m * n],
    };
    // SAFETY: A is m x k with strides (rsa, csa) inside `a`, B k x n row-major inside `b`
    // (both asserted), C m x n row-major inside `c`.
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
            if bias.is_some() { 1.0 } else { 0.0 },
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
    c
}

/// The kernels' product against `sgemm` with beta 0 and 1: true when every bit agrees.
pub(super) fn probe(s: V4) -> bool {
    let (m, k, n) = (37, KC + 44, 21);
    let a = probe_values(m * k, 1);
    let b = probe_values(k * n, 2);
    let bias = probe_values(n, 3);
    let mut ok = true;
    for (rsa, csa, with_bias) in [(k, 1, false), (1, m, true), (k, 1, true)] {
        let reference = sgemm(m, k, n, &a, rsa, csa, &b, with_bias.then_some(&bias[..]));
        let mut mine = vec![0.0f32; m * n];
        let init = if with_bias { Init::Bias(&bias) } else { Init::Zero };
        let a = Strided { data: &a, rs: rsa, cs: csa };
        let op = Gemm { m, k, n, a, b: &b, ldb: n, c: &mut mine, ldc: n, init, finish: Finish::Keep };
        // SAFETY: A is m x k with strides (rsa, csa) inside `a` (both layouts fit exactly), B
        // k x n row-major inside `b`, C m x n inside `mine`, the bias n long
        unsafe { super::run(s, op) };
        ok &= reference.iter().zip(&mine).all(|(x, y)| x.to_bits() == y.to_bits());
    }
    ok
}
