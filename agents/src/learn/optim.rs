//! The optimisers: the paper network's SGD or Adam in f64 ([`Optimiser`]), and Adam over the
//! set and team networks' flat f32 parameters ([`Adam`], on the AVX-512 kernel where there is
//! one, bit for bit its loop).

use crate::kernels::setnet as kernels;
use crate::model::OptimiserKind;
use crate::nets::{Grads, QNet};
use serde::{Deserialize, Serialize};

/// SGD or Adam, with its state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimiser {
    /// Which rule.
    pub kind: OptimiserKind,
    /// Step size.
    pub learning_rate: f64,
    /// Steps taken.
    pub t: u64,
    /// Adam's first moments, flat in [`QNet::flat`] order.
    pub m: Vec<f64>,
    /// Adam's second moments.
    pub v: Vec<f64>,
}

impl Optimiser {
    /// A fresh optimiser for a network of `params` parameters.
    pub fn new(kind: OptimiserKind, learning_rate: f64, params: usize) -> Self {
        let (m, v) = match kind {
            OptimiserKind::Adam => (vec![0.0; params], vec![0.0; params]),
            OptimiserKind::Sgd => (vec![], vec![]),
        };
        Self { kind, learning_rate, t: 0, m, v }
    }

    /// Applies one update of `g` to `net`.
    pub fn step(&mut self, net: &mut QNet, g: &Grads) {
        self.t += 1;
        let lr = self.learning_rate;
        match self.kind {
            OptimiserKind::Sgd => {
                for (p, g) in net.params_mut().into_iter().zip(g.slices()) {
                    for (pi, gi) in p.iter_mut().zip(g) {
                        *pi -= lr * gi;
                    }
                }
            }
            OptimiserKind::Adam => {
                const B1: f64 = 0.9;
                const B2: f64 = 0.999;
                const EPS: f64 = 1e-8;
                let c1 = 1.0 - B1.powi(self.t as i32);
                let c2 = 1.0 - B2.powi(self.t as i32);
                let mut k = 0;
                for (p, g) in net.params_mut().into_iter().zip(g.slices()) {
                    for (pi, &gi) in p.iter_mut().zip(g) {
                        let m = &mut self.m[k];
                        let v = &mut self.v[k];
                        *m = B1 * *m + (1.0 - B1) * gi;
                        *v = B2 * *v + (1.0 - B2) * gi * gi;
                        *pi -= lr * (*m / c1) / ((*v / c2).sqrt() + EPS);
                        k += 1;
                    }
                }
            }
        }
    }
}

/// Adam (Kingma & Ba; beta1 0.9, beta2 0.999, eps 1e-8) over a flat f32 parameter vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Step size.
    pub learning_rate: f64,
    /// Steps taken.
    pub t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    /// A fresh optimiser for `params` parameters.
    pub fn new(learning_rate: f64, params: usize) -> Self {
        Self { learning_rate, t: 0, m: vec![0.0; params], v: vec![0.0; params] }
    }

    /// One update of `params` along `grad`.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        self.t += 1;
        let c1 = 1.0 - 0.9f64.powi(self.t.min(i32::MAX as u64) as i32);
        let c2 = 1.0 - 0.999f64.powi(self.t.min(i32::MAX as u64) as i32);
        let lr = (self.learning_rate * c2.sqrt() / c1) as f32;
        let same = params.len() == grad.len() && params.len() == self.m.len() && params.len() == self.v.len();
        if same && kernels::available() {
            kernels::adam(params, grad, &mut self.m, &mut self.v, ADAM_B1, ADAM_B2, ADAM_EPS, lr);
        } else {
            self.update(params, grad, lr);
        }
    }

    /// The update at step size `lr`, in plain loops: the reference of [`kernels::adam`].
    fn update(&mut self, params: &mut [f32], grad: &[f32], lr: f32) {
        const B1: f32 = ADAM_B1;
        const B2: f32 = ADAM_B2;
        const EPS: f32 = ADAM_EPS;
        // moments of a parameter whose gradient stays 0 (a dead unit) decay towards the
        // subnormal range, where every operation on them is a hundred times slower: they are
        // flushed to 0 below 1e-30 instead
        let flush = |x: f32| if x.abs() < 1e-30 { 0.0 } else { x };
        for (((p, &g), m), v) in params.iter_mut().zip(grad).zip(&mut self.m).zip(&mut self.v) {
            *m = flush(B1 * *m + (1.0 - B1) * g);
            *v = flush(B2 * *v + (1.0 - B2) * g * g);
            *p -= lr * *m / (v.sqrt() + EPS);
        }
    }
}

/// Adam's beta1, beta2 and epsilon.
const ADAM_B1: f32 = 0.9;
const ADAM_B2: f32 = 0.999;
const ADAM_EPS: f32 = 1e-8;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Rng;
    use nalgebra::DMatrix;

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn both_optimisers_reduce_the_loss() {
        for kind in [OptimiserKind::Sgd, OptimiserKind::Adam] {
            let mut rng = Rng::new(9);
            let mut net = QNet::random(4, 6, &mut rng);
            let xs = DMatrix::from_fn(4, 64, |_, _| rng.range(-1.0, 1.0));
            let ys: Vec<f64> = (0..64).map(|j| xs[(0, j)] - 0.5 * xs[(2, j)]).collect();
            let mut opt = Optimiser::new(kind, 0.01, net.param_count());
            let first = net.loss_and_grads(&xs, &ys).0;
            for _ in 0..500 {
                let (_, g) = net.loss_and_grads(&xs, &ys);
                opt.step(&mut net, &g);
            }
            let last = net.loss_and_grads(&xs, &ys).0;
            assert!(last < 0.1 * first, "{kind:?}: {first} -> {last}");
        }
    }

    /// Adam on the kernels against its loop, bit for bit, moments flushed to 0 included.
    #[test]
    fn the_adam_kernel_gives_the_bits_of_the_loop() {
        if !kernels::available() {
            return;
        }
        let mut rng = Rng::new(9);
        let len = 1000 + 7;
        let mut params: Vec<f32> = (0..len).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let mut adam = Adam::new(1e-3, len);
        let (mut p2, mut adam2) = (params.clone(), adam.clone());
        for step in 0..20 {
            // exact zeros, tiny gradients (whose moments are flushed) and ordinary ones
            let grad: Vec<f32> = (0..len)
                .map(|i| match (i % 5, (i + step) % 3) {
                    (0, _) => 0.0,
                    (1, _) => rng.range(-1e-32, 1e-32) as f32,
                    (_, 0) => rng.range(-1e-16, 1e-16) as f32,
                    _ => rng.range(-2.0, 2.0) as f32,
                })
                .collect();
            let lr = 1e-3 * (1.0 + step as f32);
            kernels::adam(&mut params, &grad, &mut adam.m, &mut adam.v, ADAM_B1, ADAM_B2, ADAM_EPS, lr);
            adam2.update(&mut p2, &grad, lr);
            assert_eq!(bits(&params), bits(&p2), "step {step}");
            assert_eq!((bits(&adam.m), bits(&adam.v)), (bits(&adam2.m), bits(&adam2.v)), "step {step}");
        }
        // the moments of the tiny gradients were flushed (unflushed they would be ~1e-33)
        assert!(adam.m.iter().skip(1).step_by(5).all(|&m| m == 0.0) && adam.m.iter().skip(2).step_by(5).all(|&m| m != 0.0));
    }
}
