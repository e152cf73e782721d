//! A fast f32 minibatch fit of the paper's network (one tanh layer, one output: the crate's
//! `QNet`): loss and gradient of a batch, batch-major (the parameters and Adam stay in `QNet`
//! and its f64 optimiser, which convert to and from this kernel's flat f32 parameters).
//!
//! The kernel keeps the batch in the vector lanes: inputs come input-major (`x[i * n + j]` is
//! input `i` of sample `j`), every hidden unit's pre-activation, activation and back-propagated
//! error is a row over the batch, and each weight gradient is a dot product of two such rows.
//! It runs in three passes over a batch, one vector of samples (8 or 16) at a time:
//!
//! 1. the pre-activations of a block of up to [`MAX_BLOCK`] hidden units, held in registers
//!    while the inputs stream past (one broadcast weight and one FMA per input and unit);
//! 2. tanh ([`tanh_in_place`]), the output, the error, d loss / d q, d loss / d pre-activation;
//! 3. the gradients: d W1 (one dot product per input and unit), d b1, d w2 and d b2, each
//!    first a vector of partial sums; then the lanes of a vector's worth of those vectors are
//!    summed at once by butterflies (a blend, a two-source permute and an add per step).
//!
//! Scratch rows start on cache lines, so that 512-bit loads never straddle two.
//!
//! The kernel is written once over pulp's SIMD token (the passes in `mlp32/passes.rs`, tanh in
//! `mlp32/tanh.rs`) and compiled three times ([`Kernel`]): for AVX-512 (16 lanes) and for AVX2
//! with FMA (8 lanes), chosen at run time by what the CPU has, and in plain Rust for the
//! baseline target (8 lanes, no fused multiply-add). Results are deterministic: no threads and
//! a fixed summation order, so the bits depend only on the inputs and on the kernel (which
//! fixes the lane count and whether multiply-adds are fused).
//!
//! ```
//! use agents::mlp32::Mlp32Batch;
//! // 12 inputs, 10 hidden units: W1 (120), b1 (10), w2 (10), b2 (1)
//! let params: Vec<f32> = (0..141).map(|k| ((k * 7919) % 200) as f32 / 1000.0 - 0.1).collect();
//! let mut fit = Mlp32Batch::from_flat(12, 10, params).unwrap();
//! let xs = vec![0.5f32; 12 * 64]; // 12 inputs x 64 samples, input-major
//! let ys = vec![0.25f32; 64];
//! let (loss, grads) = fit.loss_and_grads(&xs, &ys);
//! assert!(loss.is_finite() && grads.len() == 141);
//! ```

mod passes;
mod tanh;

pub use super::isa::Kernel;
pub use passes::MAX_BLOCK;
pub use tanh::tanh_in_place;

use passes::{Args, Geom};

/// The parameters of a paper network in f32, with the scratch of the batch kernel.
///
/// Parameters and gradients are flat in `QNet::flat` order: W1 column-major (for each input,
/// all hidden units: exactly the order in which the forward pass broadcasts them), b1, w2, b2.
#[derive(Debug, Clone)]
pub struct Mlp32Batch {
    inputs: usize,
    hidden: usize,
    /// The hidden units split into blocks of at most [`MAX_BLOCK`]: (first unit, units).
    blocks: Vec<(usize, usize)>,
    params: Vec<f32>,
    grads: Vec<f32>,
    kernel: Kernel,
    /// The batch size and lane count the scratch below is laid out for.
    layout: (usize, usize),
    /// Hidden pre-activations, then activations, vector-major: for each vector of samples,
    /// every hidden unit's vector, so that a block of units is one short run.
    act: Vec<f32>,
    /// d loss / d pre-activation, same layout.
    dpre: Vec<f32>,
    /// d loss / d q per sample (zero in the padding).
    dq: Vec<f32>,
    /// 1 for a sample of the batch, 0 for the padding up to whole vectors.
    mask: Vec<f32>,
    /// A vector per gradient entry, zeros to a whole number of vectors of them.
    partials: Vec<f32>,
    /// Inputs and labels copied with zero padding when the batch is not whole vectors.
    xpad: Vec<f32>,
    ypad: Vec<f32>,
}

impl Mlp32Batch {
    /// A network from its parameters in `QNet::flat` order, with the fastest kernel of this
    /// CPU; `None` if the length is wrong or a layer is empty.
    pub fn from_flat(inputs: usize, hidden: usize, params: Vec<f32>) -> Option<Self> {
        if inputs == 0 || hidden == 0 || params.len() != inputs * hidden + 2 * hidden + 1 {
            return None;
        }
        let count = hidden.div_ceil(MAX_BLOCK);
        let mut blocks = Vec::with_capacity(count);
        let mut h0 = 0;
        for b in 0..count {
            // as even as possible: 10 -> [10], 24 -> [12, 12], 13 -> [7, 6]
            let nh = hidden / count + usize::from(b < hidden % count);
            blocks.push((h0, nh));
            h0 += nh;
        }
        let grads = vec![0.0; params.len()];
        Some(Self {
            inputs,
            hidden,
            blocks,
            params,
            grads,
            kernel: Kernel::detect(),
            layout: (0, 0),
            act: vec![],
            dpre: vec![],
            dq: vec![],
            mask: vec![],
            partials: vec![],
            xpad: vec![],
            ypad: vec![],
        })
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Number of hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// The kernel in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Selects a kernel (to compare them); refuses one this CPU cannot run and returns false.
    pub fn set_kernel(&mut self, kernel: Kernel) -> bool {
        if kernel.available() {
            self.kernel = kernel;
        }
        self.kernel == kernel
    }

    /// The parameters, in `QNet::flat` order.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The parameters, mutable (same order).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The gradient of the last [`Mlp32Batch::loss_and_grads`], in `QNet::flat` order.
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    /// Mean squared error of the batch and its gradient, as `QNet::loss_and_grads` (eq. 3).
    ///
    /// `xs` is input-major, `xs[i * n + j]` input `i` of sample `j`, with `n = ys.len()` the
    /// batch size. The gradient is flat in `QNet::flat` order. An empty batch has a NaN loss
    /// and a zero gradient, as in f64.
    pub fn loss_and_grads(&mut self, xs: &[f32], ys: &[f32]) -> (f64, &[f32]) {
        let n = ys.len();
        assert_eq!(xs.len(), self.inputs * n, "xs holds inputs x batch values, input-major");
        if n == 0 {
            self.grads.fill(0.0);
            return (f64::NAN, &self.grads);
        }
        let lanes = self.kernel.lanes();
        let bp = n.div_ceil(lanes) * lanes;
        let partials = self.params.len().div_ceil(lanes) * lanes * lanes;
        if self.layout != (n, lanes) {
            self.layout = (n, lanes);
            for (v, len) in
                [(&mut self.act, self.hidden * bp), (&mut self.dpre, self.hidden * bp), (&mut self.dq, bp), (&mut self.mask, bp)]
            {
                v.clear();
                v.resize(len + ALIGN_SLACK, 0.0);
            }
            for (j, m) in aligned(&mut self.mask, bp).iter_mut().enumerate() {
                *m = if j < n { 1.0 } else { 0.0 };
            }
            // the entries past the gradient's are never written: they stay zero
            self.partials.clear();
            self.partials.resize(partials + ALIGN_SLACK, 0.0);
        }
        // a batch of whole vectors is read in place; any other is copied with zero padding
        let (x, ld, y) = if n == bp {
            (xs, n, ys)
        } else {
            self.xpad.resize(self.inputs * bp + ALIGN_SLACK, 0.0);
            let xpad = aligned(&mut self.xpad, self.inputs * bp);
            for (row, pad) in xs.chunks_exact(n).zip(xpad.chunks_exact_mut(bp)) {
                pad[..n].copy_from_slice(row);
                pad[n..].fill(0.0);
            }
            self.ypad.resize(bp + ALIGN_SLACK, 0.0);
            let ypad = aligned(&mut self.ypad, bp);
            ypad[..n].copy_from_slice(ys);
            ypad[n..].fill(0.0);
            (&*xpad, bp, &*ypad)
        };
        let args = Args {
            g: Geom { inputs: self.inputs, n, hidden: self.hidden, bp, ld },
            blocks: &self.blocks,
            params: &self.params,
            x,
            y,
            mask: aligned(&mut self.mask, bp),
            act: aligned(&mut self.act, self.hidden * bp),
            dpre: aligned(&mut self.dpre, self.hidden * bp),
            dq: aligned(&mut self.dq, bp),
            partials: aligned(&mut self.partials, partials),
            grads: &mut self.grads,
        };
        let loss = self.kernel.run(args);
        (loss / n as f64, &self.grads)
    }
}

/// Extra f32 a scratch vector holds, so that a run of it can start on a cache line.
const ALIGN_SLACK: usize = 15;

/// `len` values of `v` (which holds `len + ALIGN_SLACK`) from a 64-byte boundary, so that no
/// 512-bit vector of the scratch straddles two cache lines (a split load costs two). The same
/// run every call, as long as `v` is not reallocated.
fn aligned(v: &mut [f32], len: usize) -> &mut [f32] {
    // align_offset may give up (usize::MAX): then any start is correct, only slower
    let at = v.as_ptr().align_offset(64).min(ALIGN_SLACK);
    &mut v[at..at + len]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Rng;

    /// A random batch, input-major in f32.
    fn batch(rng: &mut Rng, inputs: usize, n: usize) -> (Vec<f32>, Vec<f32>) {
        let xs: Vec<f32> = (0..inputs * n).map(|_| rng.range(0.0, 3.0) as f32).collect();
        let ys: Vec<f32> = (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        (xs, ys)
    }

    /// Random parameters as a paper network starts (W1 ~ N(0, 1/inputs), w2 ~ N(0, 1/hidden),
    /// zero biases), in `QNet::flat` order.
    fn random_params(rng: &mut Rng, inputs: usize, hidden: usize) -> Vec<f32> {
        let (s1, s2) = (1.0 / (inputs as f64).sqrt(), 1.0 / (hidden as f64).sqrt());
        let mut p: Vec<f64> = (0..inputs * hidden).map(|_| s1 * rng.normal()).collect();
        p.extend(std::iter::repeat_n(0.0, hidden));
        p.extend((0..hidden).map(|_| s2 * rng.normal()));
        p.push(0.0);
        p.iter().map(|&v| v as f32).collect()
    }

    /// The loss and gradient in f64 sample by sample, as `QNet::loss_and_grads` defines them:
    /// e = w2 . tanh(W1 x + b1) + b2 - y, loss = mean e^2.
    fn reference(inputs: usize, hidden: usize, params: &[f32], xs: &[f32], ys: &[f32]) -> (f64, Vec<f64>) {
        let p: Vec<f64> = params.iter().map(|&v| v as f64).collect();
        let (n, n1) = (ys.len(), inputs * hidden);
        let (w1, b1, w2, b2) = (&p[..n1], &p[n1..n1 + hidden], &p[n1 + hidden..n1 + 2 * hidden], p[n1 + 2 * hidden]);
        let (mut loss, mut g) = (0.0, vec![0.0; p.len()]);
        for (j, &y) in ys.iter().enumerate() {
            let x = |i: usize| xs[i * n + j] as f64;
            let act: Vec<f64> = (0..hidden).map(|h| (b1[h] + (0..inputs).map(|i| w1[i * hidden + h] * x(i)).sum::<f64>()).tanh()).collect();
            let e = b2 + act.iter().zip(w2).map(|(a, w)| a * w).sum::<f64>() - y as f64;
            loss += e * e;
            let dq = 2.0 * e / n as f64;
            for h in 0..hidden {
                let dpre = w2[h] * dq * (1.0 - act[h] * act[h]);
                for i in 0..inputs {
                    g[i * hidden + h] += dpre * x(i);
                }
                g[n1 + h] += dpre;
                g[n1 + hidden + h] += act[h] * dq;
            }
            g[n1 + 2 * hidden] += dq;
        }
        (loss / n as f64, g)
    }

    /// The kernels this CPU runs.
    fn kernels() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.available()).collect()
    }

    /// Worst error of the f32 gradient per block (W1, b1, w2, b2) relative to the largest f64
    /// gradient of that block, and the relative error of the loss.
    fn errors(inputs: usize, hidden: usize, n: usize, seed: u64, kernel: Kernel) -> ([f64; 4], f64) {
        let mut rng = Rng::new(seed);
        // non-zero biases, so that b1 and b2 are exercised too
        let params: Vec<f32> = random_params(&mut rng, inputs, hidden).iter().map(|&v| (v as f64 + 0.1 * rng.normal()) as f32).collect();
        let (xs, ys) = batch(&mut rng, inputs, n);
        // the reference sees the same f32 weights, so that only the kernel's error counts
        let (l64, g64) = reference(inputs, hidden, &params, &xs, &ys);
        let mut fit = Mlp32Batch::from_flat(inputs, hidden, params).unwrap();
        assert!(fit.set_kernel(kernel));
        let (l32, g32) = fit.loss_and_grads(&xs, &ys);
        let n1 = inputs * hidden;
        let reference = [&g64[..n1], &g64[n1..n1 + hidden], &g64[n1 + hidden..n1 + 2 * hidden], &g64[n1 + 2 * hidden..]];
        let mut at = 0;
        let mut worst = [0.0; 4];
        for (w, r) in worst.iter_mut().zip(reference) {
            let scale = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            for (k, &v) in r.iter().enumerate() {
                *w = f64::max(*w, (g32[at + k] as f64 - v).abs() / scale);
            }
            at += r.len();
        }
        assert_eq!(at, g32.len());
        (worst, (l32 - l64).abs() / l64)
    }

    #[test]
    fn gradients_match_f64() {
        // the paper's shape, then hidden and batch sizes that leave partial blocks and vectors
        for (inputs, hidden, n) in [(12, 10, 64), (16, 24, 37), (3, 13, 5), (12, 30, 64), (7, 1, 9)] {
            for kernel in kernels() {
                let (mut worst_g, mut worst_l) = ([0.0f64; 4], 0.0f64);
                for seed in 0..5 {
                    let (g, l) = errors(inputs, hidden, n, 100 + seed, kernel);
                    assert!(g.iter().all(|&e| e < 1e-5), "{inputs}-{hidden} batch {n} {kernel:?} seed {seed}: {g:?}");
                    assert!(l < 1e-6, "{inputs}-{hidden} batch {n} {kernel:?} seed {seed}: loss {l}");
                    worst_g.iter_mut().zip(g).for_each(|(w, e)| *w = w.max(e));
                    worst_l = worst_l.max(l);
                }
                let [w1, b1, w2, b2] = worst_g;
                eprintln!("{inputs}-{hidden} batch {n} {kernel:?}: W1 {w1:.1e} b1 {b1:.1e} w2 {w2:.1e} b2 {b2:.1e} loss {worst_l:.1e}");
            }
        }
    }

    #[test]
    fn deterministic_and_reusable() {
        let mut rng = Rng::new(7);
        let params = random_params(&mut rng, 12, 10);
        let (xs, ys) = batch(&mut rng, 12, 64);
        let (xs2, ys2) = batch(&mut rng, 12, 37);
        for kernel in kernels() {
            let mut a = Mlp32Batch::from_flat(12, 10, params.clone()).unwrap();
            assert!(a.set_kernel(kernel));
            let (la, ga) = a.loss_and_grads(&xs, &ys);
            let ga = ga.to_vec();
            // another batch size in between must not leave anything behind
            a.loss_and_grads(&xs2, &ys2);
            let (lb, gb) = a.loss_and_grads(&xs, &ys);
            assert_eq!(la.to_bits(), lb.to_bits());
            assert!(ga.iter().zip(gb).all(|(x, y)| x.to_bits() == y.to_bits()));
            let mut fresh = Mlp32Batch::from_flat(12, 10, params.clone()).unwrap();
            assert!(fresh.set_kernel(kernel));
            let (lc, gc) = fresh.loss_and_grads(&xs, &ys);
            assert_eq!(la.to_bits(), lc.to_bits());
            assert!(ga.iter().zip(gc).all(|(x, y)| x.to_bits() == y.to_bits()));
            // nor does a kernel of another lane count in between
            for other in kernels() {
                assert!(a.set_kernel(other));
                a.loss_and_grads(&xs2, &ys2);
            }
            assert!(a.set_kernel(kernel));
            let (ld, gd) = a.loss_and_grads(&xs, &ys);
            assert_eq!(la.to_bits(), ld.to_bits());
            assert!(ga.iter().zip(gd).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }

    #[test]
    fn tanh_within_1e7_of_f64() {
        for kernel in kernels() {
            let f = |x: f32| -> f32 {
                let mut v = [x];
                tanh_in_place(kernel, &mut v);
                v[0]
            };
            // an odd count: the last values take the padded path
            let xs: Vec<f32> = (0..=2_000_000).map(|k| (-10.0 + 20.0 * k as f64 / 2e6) as f32).collect();
            let mut ts = xs.clone();
            tanh_in_place(kernel, &mut ts);
            let worst = xs.iter().zip(&ts).map(|(&x, &t)| ((t as f64 - (x as f64).tanh()).abs(), x)).fold((0.0, 0.0), |w, e| {
                if e.0 > w.0 {
                    e
                } else {
                    w
                }
            });
            eprintln!("tanh {kernel:?}: worst {:.2e} at {}", worst.0, worst.1);
            assert!(worst.0 < 1e-7, "{kernel:?}: {worst:?}");
            // odd, exact at 0, saturating, NaN stays NaN
            assert_eq!(f(0.0).to_bits(), 0.0f32.to_bits());
            assert_eq!(f(-0.0).to_bits(), (-0.0f32).to_bits());
            assert_eq!(f(0.3), -f(-0.3));
            assert_eq!(f(2.0), -f(-2.0));
            assert_eq!((f(f32::INFINITY), f(f32::NEG_INFINITY), f(50.0)), (1.0, -1.0, 1.0));
            assert!(f(f32::NAN).is_nan());
            assert_eq!(f(1e-30), 1e-30);
        }
    }

    #[test]
    fn empty_batch_and_bad_lengths() {
        let mut fit = Mlp32Batch::from_flat(4, 3, random_params(&mut Rng::new(1), 4, 3)).unwrap();
        let (loss, g) = fit.loss_and_grads(&[], &[]);
        assert!(loss.is_nan() && g.iter().all(|&v| v == 0.0));
        assert!(Mlp32Batch::from_flat(4, 3, vec![0.0; 21]).is_none());
        assert!(Mlp32Batch::from_flat(0, 3, vec![0.0; 7]).is_none());
        assert!(Mlp32Batch::from_flat(4, 3, vec![0.0; 19]).is_some());
    }

    #[test]
    #[should_panic(expected = "xs holds inputs x batch values")]
    fn inputs_must_fill_the_batch() {
        let mut fit = Mlp32Batch::from_flat(4, 3, random_params(&mut Rng::new(1), 4, 3)).unwrap();
        fit.loss_and_grads(&[0.0; 7], &[0.0; 2]);
    }
}
