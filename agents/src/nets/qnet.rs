//! The Q-network of the paper: 2F+2L inputs, one hidden layer of tanh units, one linear output;
//! the value of one input, of every heading of a leader (eq. 5), and the mean squared error of a
//! batch with its gradient; and the network in the f32 batch kernel the learner fits with.
//!
//! ```
//! use agents::model::Rng;
//! use agents::nets::QNet;
//! let net = QNet::random(12, 10, &mut Rng::new(1));
//! let q = net.forward(&[0.5; 12]);
//! assert!(q.is_finite());
//! ```

use crate::kernels::mlp32::Mlp32Batch;
use crate::model::{self, ArenaState, HerdingParams, Rng, HEADINGS};
use nalgebra::{DMatrix, DVector};

/// Hidden layers up to this size are evaluated in a stack buffer (no allocation per call).
const STACK_HIDDEN: usize = 64;

/// A working copy of `init`: in `stack` when it fits, else in `heap`.
fn scratch<'a>(stack: &'a mut [f64; STACK_HIDDEN], heap: &'a mut Vec<f64>, init: &[f64]) -> &'a mut [f64] {
    if init.len() <= STACK_HIDDEN {
        let s = &mut stack[..init.len()];
        s.copy_from_slice(init);
        s
    } else {
        heap.clear();
        heap.extend_from_slice(init);
        heap.as_mut_slice()
    }
}

/// A 2-layer perceptron: q(x) = w2 . tanh(W1 x + b1) + b2.
#[derive(Debug, Clone, PartialEq)]
pub struct QNet {
    /// Hidden weights, hidden x inputs.
    pub w1: DMatrix<f64>,
    /// Hidden biases.
    pub b1: DVector<f64>,
    /// Output weights.
    pub w2: DVector<f64>,
    /// Output bias.
    pub b2: f64,
}

/// Gradients of a loss with respect to every parameter of a [`QNet`], same shapes.
#[derive(Debug, Clone, PartialEq)]
pub struct Grads {
    /// d loss / d W1.
    pub w1: DMatrix<f64>,
    /// d loss / d b1.
    pub b1: DVector<f64>,
    /// d loss / d w2.
    pub w2: DVector<f64>,
    /// d loss / d b2.
    pub b2: f64,
}

impl QNet {
    /// Random initial weights: W1 ~ N(0, 1/inputs), w2 ~ N(0, 1/hidden), zero biases.
    pub fn random(inputs: usize, hidden: usize, rng: &mut Rng) -> Self {
        let s1 = 1.0 / (inputs as f64).sqrt();
        let s2 = 1.0 / (hidden as f64).sqrt();
        let w1 = DMatrix::from_fn(hidden, inputs, |_, _| s1 * rng.normal());
        let w2 = DVector::from_fn(hidden, |_, _| s2 * rng.normal());
        Self { w1, b1: DVector::zeros(hidden), w2, b2: 0.0 }
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.w1.ncols()
    }

    /// Number of hidden units.
    pub fn hidden(&self) -> usize {
        self.w1.nrows()
    }

    /// Number of parameters.
    pub fn param_count(&self) -> usize {
        self.w1.len() + self.b1.len() + self.w2.len() + 1
    }

    /// q(x) for one input.
    pub fn forward(&self, x: &[f64]) -> f64 {
        debug_assert_eq!(x.len(), self.inputs());
        let hidden = self.hidden();
        let w1 = self.w1.as_slice();
        let mut stack = [0.0; STACK_HIDDEN];
        let mut heap = vec![];
        let pre = scratch(&mut stack, &mut heap, self.b1.as_slice());
        for (i, &xi) in x.iter().enumerate() {
            for (a, w) in pre.iter_mut().zip(&w1[i * hidden..(i + 1) * hidden]) {
                *a += w * xi;
            }
        }
        pre.iter().zip(self.w2.iter()).fold(self.b2, |q, (a, w)| q + w * a.tanh())
    }

    /// Q of each heading of leader `leader` (eq. 5): the network at the candidate position
    /// a_phi (after the wall rule) of that leader, everybody else where they are now.
    ///
    /// The hidden pre-activation of everybody but the moving leader is computed once.
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams, input: &mut Vec<f64>) -> [f64; HEADINGS] {
        s.write_q_input(p, input);
        let lx = 2 * (s.followers.len() + leader);
        let hidden = self.hidden();
        let w1 = self.w1.as_slice();
        let mut stack = [0.0; STACK_HIDDEN];
        let mut heap = vec![];
        let base = scratch(&mut stack, &mut heap, self.b1.as_slice());
        for (i, &xi) in input.iter().enumerate() {
            if i != lx && i != lx + 1 {
                for (a, w) in base.iter_mut().zip(&w1[i * hidden..(i + 1) * hidden]) {
                    *a += w * xi;
                }
            }
        }
        let (wx, wy) = (&w1[lx * hidden..(lx + 1) * hidden], &w1[(lx + 1) * hidden..(lx + 2) * hidden]);
        let mut out = [0.0; HEADINGS];
        for (k, o) in out.iter_mut().enumerate() {
            let c = model::candidate(s.leaders[leader], k, p);
            let mut q = self.b2;
            for h in 0..hidden {
                q += self.w2[h] * (base[h] + wx[h] * c[0] + wy[h] * c[1]).tanh();
            }
            *o = q;
        }
        out
    }

    /// Mean squared error over a batch and its gradient (eq. 3).
    ///
    /// `xs` holds one input per column; `ys` the labels.
    pub fn loss_and_grads(&self, xs: &DMatrix<f64>, ys: &[f64]) -> (f64, Grads) {
        let n = xs.ncols();
        assert_eq!(n, ys.len(), "one label per input column");
        let mut pre = &self.w1 * xs;
        for mut col in pre.column_iter_mut() {
            col += &self.b1;
        }
        let act = pre.map(f64::tanh);
        let q = act.tr_mul(&self.w2); // n x 1
        let scale = 2.0 / n as f64;
        let mut loss = 0.0;
        let mut dq = DVector::zeros(n);
        for j in 0..n {
            let e = q[j] + self.b2 - ys[j];
            loss += e * e;
            dq[j] = scale * e;
        }
        loss /= n as f64;
        let gw2 = &act * &dq;
        let gb2 = dq.sum();
        // d pre = (w2 dq^T) .* (1 - act^2)
        let mut dpre = &self.w2 * dq.transpose();
        dpre.zip_apply(&act, |d, a| *d *= 1.0 - a * a);
        let gw1 = &dpre * xs.transpose();
        let gb1 = dpre.column_sum();
        (loss, Grads { w1: gw1, b1: gb1, w2: gw2, b2: gb2 })
    }

    pub(crate) fn params_mut(&mut self) -> [&mut [f64]; 4] {
        [self.w1.as_mut_slice(), self.b1.as_mut_slice(), self.w2.as_mut_slice(), std::slice::from_mut(&mut self.b2)]
    }

    /// Every parameter in one vector (W1 column-major, b1, w2, b2): the wire layout of weights.
    pub fn flat(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.param_count());
        v.extend_from_slice(self.w1.as_slice());
        v.extend_from_slice(self.b1.as_slice());
        v.extend_from_slice(self.w2.as_slice());
        v.push(self.b2);
        v
    }

    /// The inverse of [`QNet::flat`]; `None` when `v` has the wrong length.
    pub fn from_flat(inputs: usize, hidden: usize, v: &[f64]) -> Option<Self> {
        let n1 = inputs * hidden;
        if v.len() != n1 + 2 * hidden + 1 {
            return None;
        }
        Some(Self {
            w1: DMatrix::from_column_slice(hidden, inputs, &v[..n1]),
            b1: DVector::from_column_slice(&v[n1..n1 + hidden]),
            w2: DVector::from_column_slice(&v[n1 + hidden..n1 + 2 * hidden]),
            b2: v[n1 + 2 * hidden],
        })
    }
}

impl Grads {
    pub(crate) fn slices(&self) -> [&[f64]; 4] {
        [self.w1.as_slice(), self.b1.as_slice(), self.w2.as_slice(), std::slice::from_ref(&self.b2)]
    }

    /// The last gradient of the f32 batch kernel `fit`, in f64 for the optimiser.
    pub fn from_mlp32(fit: &Mlp32Batch) -> Self {
        let (h, n1) = (fit.hidden(), fit.inputs() * fit.hidden());
        let g: Vec<f64> = fit.grads().iter().map(|&v| v as f64).collect();
        Grads {
            w1: DMatrix::from_column_slice(h, fit.inputs(), &g[..n1]),
            b1: DVector::from_column_slice(&g[n1..n1 + h]),
            w2: DVector::from_column_slice(&g[n1 + h..n1 + 2 * h]),
            b2: g[n1 + 2 * h],
        }
    }
}

/// The network in the f32 batch kernel the learner fits with ([`Mlp32Batch`]), and back.
impl QNet {
    /// This network rounded to f32, with the fastest kernel of this CPU.
    pub fn to_mlp32(&self) -> Mlp32Batch {
        let params: Vec<f32> = self.flat().iter().map(|&v| v as f32).collect();
        Mlp32Batch::from_flat(self.inputs(), self.hidden(), params).expect("a network with inputs and hidden units")
    }

    /// Copies this network's parameters into `fit` (of the same shape), rounded to f32.
    pub fn load_into_mlp32(&self, fit: &mut Mlp32Batch) {
        assert_eq!((self.inputs(), self.hidden()), (fit.inputs(), fit.hidden()), "network shape");
        for (p, v) in fit.params_mut().iter_mut().zip(self.flat()) {
            *p = v as f32;
        }
    }

    /// The parameters of `fit` as a network (exact: every f32 is an f64).
    pub fn from_mlp32(fit: &Mlp32Batch) -> Self {
        let flat: Vec<f64> = fit.params().iter().map(|&v| v as f64).collect();
        Self::from_flat(fit.inputs(), fit.hidden(), &flat).expect("the kernel holds param_count parameters")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(rng: &mut Rng, inputs: usize, n: usize) -> (DMatrix<f64>, Vec<f64>) {
        let xs = DMatrix::from_fn(inputs, n, |_, _| rng.range(0.0, 3.0));
        let ys = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        (xs, ys)
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = Rng::new(5);
        let net = QNet::random(12, 10, &mut rng);
        let (xs, ys) = batch(&mut rng, 12, 7);
        let (_, g) = net.loss_and_grads(&xs, &ys);
        let analytic: Vec<f64> = g.slices().iter().flat_map(|s| s.iter().copied()).collect();
        let base = net.flat();
        let h = 1e-6;
        for k in 0..base.len() {
            let mut plus = base.clone();
            plus[k] += h;
            let mut minus = base.clone();
            minus[k] -= h;
            let lp = QNet::from_flat(12, 10, &plus).unwrap().loss_and_grads(&xs, &ys).0;
            let lm = QNet::from_flat(12, 10, &minus).unwrap().loss_and_grads(&xs, &ys).0;
            let numeric = (lp - lm) / (2.0 * h);
            let err = (numeric - analytic[k]).abs() / (1e-6 + numeric.abs().max(analytic[k].abs()));
            assert!(err < 1e-5, "param {k}: numeric {numeric} analytic {}", analytic[k]);
        }
    }

    #[test]
    fn batch_loss_matches_forward() {
        let mut rng = Rng::new(6);
        let net = QNet::random(8, 4, &mut rng);
        let (xs, ys) = batch(&mut rng, 8, 5);
        let (loss, _) = net.loss_and_grads(&xs, &ys);
        let direct: f64 = (0..5).map(|j| (net.forward(xs.column(j).as_slice()) - ys[j]).powi(2)).sum::<f64>() / 5.0;
        assert!((loss - direct).abs() < 1e-12);
    }

    #[test]
    fn heading_values_match_forward_at_candidates() {
        let p = HerdingParams::default();
        let mut rng = Rng::new(8);
        let net = QNet::random(p.input_len(), 10, &mut rng);
        let s = ArenaState::random(&p, &mut rng);
        let mut buf = vec![];
        let vals = net.heading_values(&s, 0, &p, &mut buf);
        for (k, v) in vals.iter().enumerate() {
            let mut moved = s.clone();
            moved.leaders[0] = model::candidate(s.leaders[0], k, &p);
            let mut x = vec![];
            moved.write_input(&mut x);
            assert!((net.forward(&x) - v).abs() < 1e-12, "heading {k}");
        }
    }

    #[test]
    fn round_trips_to_mlp32() {
        let net = QNet::random(12, 10, &mut Rng::new(3));
        let fit = net.to_mlp32();
        let back = QNet::from_mlp32(&fit);
        assert!(net.flat().iter().zip(back.flat()).all(|(a, b)| (a - b).abs() <= 1e-7 * a.abs()));
        let mut again = QNet::random(12, 10, &mut Rng::new(5)).to_mlp32();
        back.load_into_mlp32(&mut again);
        assert_eq!(again.params(), fit.params());
    }

    #[test]
    fn mlp32_gradient_is_loss_and_grads() {
        let mut rng = Rng::new(9);
        let net = QNet::random(12, 10, &mut rng);
        let (xs, ys) = batch(&mut rng, 12, 37);
        let mut fit = net.to_mlp32();
        let xs32: Vec<f32> = (0..12 * 37).map(|k| xs[(k / 37, k % 37)] as f32).collect();
        let ys32: Vec<f32> = ys.iter().map(|&y| y as f32).collect();
        let (l32, _) = fit.loss_and_grads(&xs32, &ys32);
        let xm = DMatrix::from_fn(12, 37, |i, j| xs32[i * 37 + j] as f64);
        let y64: Vec<f64> = ys32.iter().map(|&y| y as f64).collect();
        let (l64, g64) = QNet::from_mlp32(&fit).loss_and_grads(&xm, &y64);
        assert!((l32 - l64).abs() < 1e-6 * l64, "{l32} {l64}");
        let g32 = Grads::from_mlp32(&fit);
        for (a, b) in g32.slices().iter().zip(g64.slices()) {
            let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= 1e-5 * scale));
        }
    }
}
