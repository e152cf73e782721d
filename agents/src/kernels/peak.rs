//! The f32 fused multiply-add peak of one core, measured: a yardstick for the FLOP/s of a
//! kernel such as [`crate::kernels::mlp32`].
//!
//! Independent FMA chains (more than FMA latency x FMA ports, so that a new FMA can issue on
//! every port every cycle) run in short timed blocks on the calling thread; the best block
//! counts, so that time slices lost to other processes on a shared machine do not.
//!
//! ```
//! let (avx2, avx512) = agents::peak::fma_peak_gflops(0.01);
//! assert!(avx2 >= 0.0 && avx512.is_none_or(|g| g > 0.0));
//! ```

/// The single-core f32 FMA peak in GFLOP/s (2 FLOPs per lane per FMA): with 256-bit AVX2
/// FMAs, and with 512-bit AVX-512 FMAs when the CPU has avx512f. Each measurement runs for
/// about `seconds` and reports its best block. (0.0, None) where neither can run.
pub fn fma_peak_gflops(seconds: f64) -> (f64, Option<f64>) {
    #[cfg(target_arch = "x86_64")]
    {
        x86::peaks(seconds)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = seconds;
        (0.0, None)
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;
    use std::hint::black_box;
    use std::time::Instant;

    /// Independent chains: FMA latency is 4 cycles on 2 ports on recent Intel and AMD cores,
    /// so 8 are the least that keep both busy; 12 leave slack.
    const CHAINS_256: usize = 12;
    /// AVX-512 has 32 registers: 16 chains.
    const CHAINS_512: usize = 16;
    /// FMAs per chain per timed block (a fraction of a millisecond).
    const ITERS: usize = 1 << 16;

    pub(super) fn peaks(seconds: f64) -> (f64, Option<f64>) {
        let avx2 = if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            best_rate(seconds, (ITERS * CHAINS_256 * 8 * 2) as f64, |s| {
                // SAFETY: avx2 and fma were detected on this CPU just above.
                unsafe { block_256(s) }
            })
        } else {
            0.0
        };
        let avx512 = is_x86_feature_detected!("avx512f").then(|| {
            best_rate(seconds, (ITERS * CHAINS_512 * 16 * 2) as f64, |s| {
                // SAFETY: avx512f was detected on this CPU (the `then` guard).
                unsafe { block_512(s) }
            })
        });
        (avx2, avx512)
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

    /// `ITERS` rounds of `CHAINS_256` independent 8-lane FMAs, acc = acc * m + c: a contraction
    /// towards c / (1 - m), so the values stay normal however long it runs.
    #[target_feature(enable = "avx2,fma")]
    fn block_256(seed: f32) -> f32 {
        let m = _mm256_set1_ps(black_box(0.999_999));
        let c = _mm256_set1_ps(black_box(1e-6));
        let mut acc = [_mm256_set1_ps(seed); CHAINS_256];
        for (k, a) in acc.iter_mut().enumerate() {
            *a = _mm256_add_ps(*a, _mm256_set1_ps(k as f32));
        }
        for _ in 0..ITERS {
            for a in acc.iter_mut() {
                *a = _mm256_fmadd_ps(*a, m, c);
            }
        }
        let sum = acc.iter().fold(_mm256_setzero_ps(), |s, &a| _mm256_add_ps(s, a));
        _mm256_cvtss_f32(sum)
    }

    /// As [`block_256`] with 16-lane AVX-512 FMAs.
    #[target_feature(enable = "avx512f")]
    fn block_512(seed: f32) -> f32 {
        let m = _mm512_set1_ps(black_box(0.999_999));
        let c = _mm512_set1_ps(black_box(1e-6));
        let mut acc = [_mm512_set1_ps(seed); CHAINS_512];
        for (k, a) in acc.iter_mut().enumerate() {
            *a = _mm512_add_ps(*a, _mm512_set1_ps(k as f32));
        }
        for _ in 0..ITERS {
            for a in acc.iter_mut() {
                *a = _mm512_fmadd_ps(*a, m, c);
            }
        }
        _mm512_reduce_add_ps(acc.iter().fold(_mm512_setzero_ps(), |s, &a| _mm512_add_ps(s, a)))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn peaks_are_positive_where_measured() {
        let (avx2, avx512) = super::fma_peak_gflops(0.02);
        eprintln!("fma peak: avx2 {avx2:.1} GFLOP/s, avx512 {avx512:?}");
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            assert!(avx2 > 1.0, "{avx2}");
        }
        assert!(avx512.is_none_or(|g| g > 1.0), "{avx512:?}");
    }
}
