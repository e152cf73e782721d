//! The f32 fused multiply-add peak of one core, measured: a yardstick for the FLOP/s of a
//! kernel such as [`crate::kernels::mlp32`].
//!
//! Independent FMA chains (more than FMA latency x FMA ports, so that a new FMA can issue on
//! every port every cycle) run in short timed blocks on the calling thread; the best block
//! counts, so that time slices lost to other processes on a shared machine do not. The block
//! is written once over pulp's SIMD token and run with the AVX2 and the AVX-512 one.
//!
//! ```
//! let (avx2, avx512) = agents::peak::fma_peak_gflops(0.01);
//! assert!(avx2 >= 0.0 && avx512.is_none_or(|g| g > 0.0));
//! ```

use pulp::{NullaryFnOnce, Simd};
use std::hint::black_box;
use std::time::Instant;

/// The single-core f32 FMA peak in GFLOP/s (2 FLOPs per lane per FMA): with 256-bit AVX2
/// FMAs (x86-64-v3), and with 512-bit AVX-512 FMAs when the CPU has AVX-512 (x86-64-v4). Each
/// measurement runs for about `seconds` and reports its best block. (0.0, None) where neither
/// can run.
pub fn fma_peak_gflops(seconds: f64) -> (f64, Option<f64>) {
    #[cfg(target_arch = "x86_64")]
    {
        use pulp::x86::{V3, V4};
        // AVX2 has 16 registers: 12 chains leave room for the constants; AVX-512 has 32
        let avx2 = V3::try_new().map_or(0.0, |s| best_rate(seconds, flops::<V3, 12>(), |seed| s.vectorize(Block::<V3, 12>(s, seed))));
        let avx512 = V4::try_new().map(|s| best_rate(seconds, flops::<V4, 16>(), |seed| s.vectorize(Block::<V4, 16>(s, seed))));
        (avx2, avx512)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = seconds;
        (0.0, None)
    }
}

/// FMAs per chain per timed block (a fraction of a millisecond).
const ITERS: usize = 1 << 16;

/// The FLOPs of one [`Block`].
fn flops<S: Simd, const CHAINS: usize>() -> f64 {
    (ITERS * CHAINS * S::F32_LANES * 2) as f64
}

/// `ITERS` rounds of `CHAINS` independent FMAs on whole vectors, acc = acc * m + c: a
/// contraction towards c / (1 - m), so the values stay normal however long it runs. FMA
/// latency is 4 cycles on 2 ports on recent Intel and AMD cores, so 8 chains are the least
/// that keep both busy. The seed and the result keep the compiler from folding it.
struct Block<S, const CHAINS: usize>(S, f32);

impl<S: Simd, const CHAINS: usize> NullaryFnOnce for Block<S, CHAINS> {
    type Output = f32;

    #[inline(always)]
    fn call(self) -> f32 {
        let Block(s, seed) = self;
        let m = s.splat_f32s(black_box(0.999_999));
        let c = s.splat_f32s(black_box(1e-6));
        let mut acc = [s.splat_f32s(seed); CHAINS];
        for (k, a) in acc.iter_mut().enumerate() {
            *a = s.add_f32s(*a, s.splat_f32s(k as f32));
        }
        for _ in 0..ITERS {
            for a in acc.iter_mut() {
                *a = s.mul_add_f32s(*a, m, c);
            }
        }
        s.reduce_sum_f32s(acc.iter().fold(s.splat_f32s(0.0), |t, &a| s.add_f32s(t, a)))
    }
}

/// The best GFLOP/s of timed calls of `block` (each `flops` FLOPs) over about `seconds`.
fn best_rate(seconds: f64, flops: f64, block: impl Fn(f32) -> f32) -> f64 {
    // one untimed block first: wide units may need a moment to power up
    black_box(block(black_box(1.0)));
    let start = Instant::now();
    let mut best = 0.0f64;
    loop {
        let t = Instant::now();
        black_box(block(black_box(1.0)));
        best = best.max(flops / t.elapsed().as_secs_f64() / 1e9);
        if start.elapsed().as_secs_f64() >= seconds {
            return best;
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn peaks_are_positive_where_measured() {
        let (avx2, avx512) = super::fma_peak_gflops(0.02);
        eprintln!("fma peak: avx2 {avx2:.1} GFLOP/s, avx512 {avx512:?}");
        #[cfg(target_arch = "x86_64")]
        if pulp::x86::V3::is_available() {
            assert!(avx2 > 1.0, "{avx2}");
        }
        assert!(avx512.is_none_or(|g| g > 1.0), "{avx512:?}");
    }
}
