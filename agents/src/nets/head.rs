//! The pooled head the set and team networks share: the pooled sets and the leader's own numbers
//! go through a ReLU layer to eight outputs, one per heading. Written once: its parameters'
//! layout, initial weights, the single forward pass, and the batch passes on `sgemm` (both
//! networks) and on the AVX-512 kernels (the set network).

use super::dense::{column_sums, fill_rows, gemm, he_fill, relu, Real};
use crate::kernels::setnet::{self as kernels, Finish, Init, Strided};
use crate::model::{Rng, HEADINGS};

/// The head's place in a network's parameters and its sizes: the input is `sets` pooled
/// numbers then `globals` numbers about the leader; `hidden` units; W_h, b_h, W_o, b_o from
/// `at` on, matrices row-major with the inputs along the rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Head {
    pub(crate) at: usize,
    pub(crate) sets: usize,
    pub(crate) globals: usize,
    pub(crate) hidden: usize,
}

/// Buffers of the head's backward pass, kept between calls.
#[derive(Debug, Clone, Default)]
pub(crate) struct HeadScratch {
    d_hidden: Vec<f32>,
    /// The gradient at the head's input, n x width (the kernels: n x sets).
    pub(crate) d_pooled: Vec<f32>,
    /// W_o transposed (8 x hidden), for the kernels.
    wo_t: Vec<f32>,
    /// The pooled sets' rows of W_h transposed (hidden x sets), for the kernels.
    wh_t: Vec<f32>,
}

/// Scratch space of the kernels' output layer: the hidden rows in pairs, W_o doubled.
#[derive(Debug, Clone, Default)]
pub(crate) struct OutputPairs {
    pairs: Vec<f32>,
    wo_pairs: Vec<f32>,
}

impl Head {
    /// Numbers in: the pooled sets and the globals.
    pub(crate) fn width(&self) -> usize {
        self.sets + self.globals
    }

    fn bh(&self) -> usize {
        self.at + self.width() * self.hidden
    }

    fn wo(&self) -> usize {
        self.bh() + self.hidden
    }

    fn bo(&self) -> usize {
        self.wo() + self.hidden * HEADINGS
    }

    /// One past the head's last parameter: the network's parameter count.
    pub(crate) fn end(&self) -> usize {
        self.bo() + HEADINGS
    }

    /// Random initial weights: He normal for the ReLU layer, a tenth of that for the outputs
    /// (the biases are left as they are: zero in a fresh network).
    pub(crate) fn init(&self, params: &mut [f32], rng: &mut Rng) {
        he_fill(&mut params[self.at..self.bh()], self.width(), 1.0, rng);
        he_fill(&mut params[self.wo()..self.bo()], self.hidden, 0.1, rng);
    }

    /// The eight outputs of one pooled input (plain loops: no batch), in f32 as the networks
    /// run or in f64 (the reference of an exported network).
    pub(crate) fn forward_one<T: Real>(&self, p: &[f32], pooled: &[T]) -> [T; HEADINGS] {
        let (h, wh, wo, bo) = (self.hidden, self.at, self.wo(), self.bo());
        let mut hid: Vec<T> = p[self.bh()..self.bh() + h].iter().map(|&w| T::of_f32(w)).collect();
        for (i, &x) in pooled.iter().enumerate() {
            for (hk, &w) in hid.iter_mut().zip(&p[wh + i * h..wh + (i + 1) * h]) {
                *hk += x * T::of_f32(w);
            }
        }
        let mut q: [T; HEADINGS] = std::array::from_fn(|k| T::of_f32(p[bo + k]));
        for (i, &x) in hid.iter().enumerate() {
            let x = x.maximum(T::ZERO);
            for (qk, &w) in q.iter_mut().zip(&p[wo + i * HEADINGS..wo + (i + 1) * HEADINGS]) {
                *qk += x * T::of_f32(w);
            }
        }
        q
    }

    /// The forward pass over a batch of pooled inputs (n x width) on `sgemm`: the hidden layer
    /// after the ReLU into `hidden` (n x hidden), the outputs into `q` (n x 8).
    pub(crate) fn forward(&self, p: &[f32], pooled: &[f32], hidden: &mut Vec<f32>, q: &mut Vec<f32>) {
        let (n, w, h) = (pooled.len() / self.width(), self.width(), self.hidden);
        let (wh, bh, wo, bo, end) = (self.at, self.bh(), self.wo(), self.bo(), self.end());
        fill_rows(hidden, n, &p[bh..wo]);
        gemm(n, w, h, pooled, (w, 1), &p[wh..bh], (h, 1), 1.0, hidden);
        relu(hidden);
        fill_rows(q, n, &p[bo..end]);
        gemm(n, h, HEADINGS, hidden, (h, 1), &p[wo..bo], (HEADINGS, 1), 1.0, q);
    }

    /// [`Head::forward`] on the kernels (bit for bit the same).
    pub(crate) fn forward_kernels(&self, p: &[f32], pooled: &[f32], hidden: &mut Vec<f32>, q: &mut Vec<f32>, pairs: &mut OutputPairs) {
        let (n, w, h) = (pooled.len() / self.width(), self.width(), self.hidden);
        let (wh, bh, wo, bo, end) = (self.at, self.bh(), self.wo(), self.bo(), self.end());
        hidden.resize(n * h, 0.0);
        let input = Strided { data: pooled, rs: w, cs: 1 };
        kernels::gemm(n, w, h, input, &p[wh..bh], h, hidden, h, Init::Bias(&p[bh..wo]), Finish::Relu);
        q.resize(n * HEADINGS, 0.0);
        kernels::output_layer(n, h, hidden, &p[wo..bo], &p[bo..end], q, &mut pairs.pairs, &mut pairs.wo_pairs);
    }

    /// The gradient of sum over the batch of dq . q with respect to the head's parameters (the
    /// weights written, the biases added to), given its forward pass (`pooled`, `hidden`), on
    /// `sgemm`; the gradient at its input into `s.d_pooled` (n x width).
    pub(crate) fn backward(&self, p: &[f32], pooled: &[f32], hidden: &[f32], dq: &[f32], grad: &mut [f32], s: &mut HeadScratch) {
        let (n, w, h) = (pooled.len() / self.width(), self.width(), self.hidden);
        let (wh, bh, wo, bo, end) = (self.at, self.bh(), self.wo(), self.bo(), self.end());
        // output layer
        gemm(h, n, HEADINGS, hidden, (1, h), dq, (HEADINGS, 1), 0.0, &mut grad[wo..bo]);
        column_sums(dq, &mut grad[bo..end]);
        s.d_hidden.clear();
        s.d_hidden.resize(n * h, 0.0);
        gemm(n, HEADINGS, h, dq, (HEADINGS, 1), &p[wo..bo], (1, HEADINGS), 0.0, &mut s.d_hidden);
        for (d, a) in s.d_hidden.iter_mut().zip(hidden) {
            if *a <= 0.0 {
                *d = 0.0;
            }
        }
        // pooled layer
        gemm(w, n, h, pooled, (1, w), &s.d_hidden, (h, 1), 0.0, &mut grad[wh..bh]);
        column_sums(&s.d_hidden, &mut grad[bh..wo]);
        s.d_pooled.clear();
        s.d_pooled.resize(n * w, 0.0);
        gemm(n, h, w, &s.d_hidden, (h, 1), &p[wh..bh], (1, h), 0.0, &mut s.d_pooled);
    }

    /// [`Head::backward`] on the kernels (bit for bit the same), the weights' gradients and the
    /// biases' written; the gradient at the pooled sets only (n x sets: not at the globals).
    pub(crate) fn backward_kernels(&self, p: &[f32], pooled: &[f32], hidden: &[f32], dq: &[f32], grad: &mut [f32], s: &mut HeadScratch) {
        let (n, w, h, pw) = (pooled.len() / self.width(), self.width(), self.hidden, self.sets);
        let (wh, bh, wo, bo, end) = (self.at, self.bh(), self.wo(), self.bo(), self.end());
        // output layer
        kernels::output_gradient(n, h, hidden, dq, &mut grad[wo..bo]);
        kernels::column_sums(dq, &mut grad[bo..end]);
        s.wo_t.resize(HEADINGS * h, 0.0);
        kernels::transpose(h, HEADINGS, &p[wo..bo], HEADINGS, &mut s.wo_t, h);
        s.d_hidden.resize(n * h, 0.0);
        let mask = Finish::ZeroWhereNotPositive(hidden, h);
        let dq = Strided { data: dq, rs: HEADINGS, cs: 1 };
        kernels::gemm(n, HEADINGS, h, dq, &s.wo_t, h, &mut s.d_hidden, h, Init::Zero, mask);
        // pooled layer
        let pooled_t = Strided { data: pooled, rs: 1, cs: w };
        kernels::gemm(w, n, h, pooled_t, &s.d_hidden, h, &mut grad[wh..bh], h, Init::Zero, Finish::Keep);
        kernels::column_sums(&s.d_hidden, &mut grad[bh..wo]);
        // the gradient of the pooled sets only (not of the globals)
        s.wh_t.resize(h * pw, 0.0);
        kernels::transpose(pw, h, &p[wh..bh], h, &mut s.wh_t, pw);
        s.d_pooled.resize(n * pw, 0.0);
        let d_hidden = Strided { data: &s.d_hidden, rs: h, cs: 1 };
        kernels::gemm(n, h, pw, d_hidden, &s.wh_t, pw, &mut s.d_pooled, pw, Init::Zero, Finish::Keep);
    }
}
