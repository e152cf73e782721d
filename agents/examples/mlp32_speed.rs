//! Speed of the f32 batch fit ([`agents::kernels::mlp32`]) against the f64 [`QNet::loss_and_grads`], for
//! the paper's 12-10-1 network at batch 64, and the single-core FMA peak:
//! `cargo run --release -p agents --example mlp32_speed -- [SECONDS-PER-PATH]` (default 1.5).
//!
//! The paths are timed in one process, interleaved in rounds (a quarter of a second for f64 and
//! for the fastest f32 kernel of the CPU, less for the other kernels), so that a load change on
//! a shared machine hits all of them. Samples/s are over all rounds ("mean") and of the best
//! round ("best"); the ratios are to f64's.
//!
//! FLOPs per sample: forward 2 (in hid + hid) (the multiply-adds of W1 x and w2 . a), backward
//! twice that; 6 (in hid + hid) = 780 for 12-10-1. tanh, biases and the loss are not counted.
//! (The multiply-adds a minimal backward pass needs are fewer, 2 in hid + 4 hid: d W1 and d w2,
//! the error through w2 and tanh'.)
use agents::kernels::mlp32::{Kernel, Mlp32Batch};
use agents::model::Rng;
use agents::nets::QNet;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Instant;

const INPUTS: usize = 12;
const HIDDEN: usize = 10;
const BATCH: usize = 64;
const ROUND_S: f64 = 0.25;

/// Calls `f` for about `seconds`; returns (calls, seconds).
fn time(seconds: f64, mut f: impl FnMut()) -> (u64, f64) {
    let start = Instant::now();
    let mut calls = 0u64;
    loop {
        for _ in 0..64 {
            f();
        }
        calls += 64;
        let t = start.elapsed().as_secs_f64();
        if t >= seconds {
            return (calls, t);
        }
    }
}

#[derive(Default)]
struct Tally {
    calls: u64,
    seconds: f64,
    best: f64,
}

impl Tally {
    fn add(&mut self, (calls, seconds): (u64, f64)) {
        self.calls += calls;
        self.seconds += seconds;
        self.best = self.best.max((calls * BATCH as u64) as f64 / seconds);
    }

    fn mean(&self) -> f64 {
        (self.calls * BATCH as u64) as f64 / self.seconds
    }
}

fn main() -> Result<(), String> {
    let per_path: f64 = std::env::args().nth(1).map_or(Ok(1.5), |s| s.parse().map_err(|e| format!("seconds: {e}")))?;
    let rounds = ((per_path / ROUND_S).ceil() as usize).max(1);
    let mut rng = Rng::new(1);
    let net = QNet::random(INPUTS, HIDDEN, &mut rng);
    let xm = DMatrix::from_fn(INPUTS, BATCH, |_, _| rng.range(0.0, 3.0));
    let ys: Vec<f64> = (0..BATCH).map(|_| rng.range(-1.0, 1.0)).collect();
    let xs32: Vec<f32> = (0..INPUTS * BATCH).map(|k| xm[(k / BATCH, k % BATCH)] as f32).collect();
    let ys32: Vec<f32> = ys.iter().map(|&v| v as f32).collect();

    // the fastest kernel of this CPU, then the others it runs, each timed for less
    let mut fits: Vec<(Mlp32Batch, Tally, f64)> = Vec::new();
    for (k, kernel) in Kernel::ALL.into_iter().filter(|k| k.available()).enumerate() {
        let mut fit = net.to_mlp32();
        fit.set_kernel(kernel);
        fits.push((fit, Tally::default(), ROUND_S / (1 << k) as f64));
    }
    let mut t64 = Tally::default();
    for _ in 0..rounds {
        t64.add(time(ROUND_S, || {
            black_box(net.loss_and_grads(black_box(&xm), black_box(&ys)));
        }));
        for (fit, tally, seconds) in &mut fits {
            tally.add(time(*seconds, || {
                black_box(fit.loss_and_grads(black_box(&xs32), black_box(&ys32)));
            }));
        }
    }
    let flops = 6.0 * (INPUTS * HIDDEN + HIDDEN) as f64;
    println!("{INPUTS}-{HIDDEN}-1, batch {BATCH}, {rounds} rounds; M samples/s mean over the rounds, then the best round");
    println!("{:<26} {:8.2} {:8.2}", "f64 QNet::loss_and_grads", t64.mean() / 1e6, t64.best / 1e6);
    for (fit, t, _) in &fits {
        println!(
            "{:<26} {:8.2} {:8.2}   x{:.1} mean, x{:.1} best; {:.1} GFLOP/s mean at {flops} FLOP/sample",
            format!("f32 Mlp32Batch {:?}", fit.kernel()),
            t.mean() / 1e6,
            t.best / 1e6,
            t.mean() / t64.mean(),
            t.best / t64.best,
            t.mean() * flops / 1e9
        );
    }
    let (avx2, avx512) = agents::kernels::peak::fma_peak_gflops(0.3);
    println!("fma peak, one core: {avx2:.1} GFLOP/s avx2, {}", avx512.map_or("no avx512f".into(), |g| format!("{g:.1} GFLOP/s avx512")));
    if let Some((fit, t, _)) = fits.first() {
        let peak = if fit.kernel() == Kernel::Avx512 { avx512.unwrap_or(avx2) } else { avx2 };
        println!("f32 {:?}: {:.0} % of that peak (mean)", fit.kernel(), 100.0 * t.mean() * flops / 1e9 / peak);
    }
    Ok(())
}
