//! The learner's Q-network: a leader-centric, permutation-invariant encoder of what a leader
//! sees and one value per heading.
//!
//! Each follower becomes [`FOLLOWER_FEATURES`] numbers relative to the leader and the anchor
//! (set_views.rs); one shared ReLU layer embeds every follower, the embeddings are pooled by mean
//! and by max (so the value does not depend on the followers' order or number), the pooled
//! vector and [`GLOBAL_FEATURES`] numbers about the leader go through the pooled head (head.rs)
//! to eight outputs, one per heading. The arena is mirrored first so that the anchor lies in its
//! lower-left quarter; the headings are mirrored back ([`Frame`]): a network trained for one
//! corner herds to all four.
//!
//! Minibatches are matrix products: `matrixmultiply`'s f32 GEMM and plain loops, or where the
//! CPU has AVX-512 the kernels of `kernels/setnet.rs`, which give the same bits (the same
//! operations in the same order per element) several times faster; a single decision is a few
//! thousand multiply-adds in plain loops.
//!
//! ```
//! use agents::model::{ArenaState, HerdingParams, Rng};
//! use agents::nets::SetNet;
//! let p = HerdingParams::default();
//! let net = SetNet::random(32, 64, &mut Rng::new(1));
//! let s = ArenaState { leaders: vec![[2.8, 1.8]], followers: vec![[1.5, 1.0], [1.2, 0.7]] };
//! let q = net.heading_values(&s, 0, &p);
//! let mut t = s.clone();
//! t.followers.reverse();
//! assert_eq!(q, net.heading_values(&t, 0, &p)); // the followers' order does not matter
//! ```

use super::dense::{he_fill, Real};
use super::head::{Head, HeadScratch, OutputPairs};
use super::set_views::{encode, Views, FOLLOWER_FEATURES, GLOBAL_FEATURES};
use super::sets::{embed_rows, embed_rows_backward, pool_rows, pool_rows_backward};
use crate::kernels::setnet as kernels;
use crate::model::{ArenaState, Frame, HerdingParams, Rng, HEADINGS};
use serde::{Deserialize, Serialize};

// the kernels are specialised for these widths
const _: () = assert!(FOLLOWER_FEATURES == kernels::FEATURES && HEADINGS == kernels::OUTPUTS);

/// Where each parameter block starts in [`SetNet::params`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Offsets {
    we: usize,
    be: usize,
    wh: usize,
    bh: usize,
    wo: usize,
    bo: usize,
    end: usize,
}

fn offsets(embed: usize, hidden: usize) -> Offsets {
    let we = 0;
    let be = we + FOLLOWER_FEATURES * embed;
    let wh = be + embed;
    let bh = wh + (2 * embed + GLOBAL_FEATURES) * hidden;
    let wo = bh + hidden;
    let bo = wo + hidden * HEADINGS;
    Offsets { we, be, wh, bh, wo, bo, end: bo + HEADINGS }
}

/// The network: embedding layer (features x embed), pooled layer ((2 embed + globals) x
/// hidden), output layer (hidden x 8); every matrix row-major, inputs along the rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetNet {
    /// Units of the per-follower layer.
    pub embed: usize,
    /// Units of the layer after the pooling.
    pub hidden: usize,
    /// Every parameter: W_e, b_e, W_h, b_h, W_o, b_o.
    pub params: Vec<f32>,
}

/// What a forward pass over a batch keeps for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct Activations {
    /// Per-follower embeddings after the ReLU, (n F) x embed.
    embedded: Vec<f32>,
    /// Pooled mean, pooled max and globals, n x (2 embed + globals).
    pooled: Vec<f32>,
    /// The hidden layer after the ReLU, n x hidden.
    hidden: Vec<f32>,
    /// The outputs, n x 8, in the mirrored frame.
    pub q: Vec<f32>,
    /// Scratch space of the kernels' output layer.
    pairs: OutputPairs,
}

/// Buffers of the backward pass, kept between calls.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    head: HeadScratch,
    d_embedded: Vec<f32>,
}

impl SetNet {
    /// Parameters of a network of this size.
    pub fn param_count(embed: usize, hidden: usize) -> usize {
        offsets(embed, hidden).end
    }

    /// Random initial weights (He normal for the ReLU layers, a tenth of that for the outputs),
    /// zero biases.
    pub fn random(embed: usize, hidden: usize, rng: &mut Rng) -> Self {
        let o = offsets(embed, hidden);
        let mut net = Self { embed, hidden, params: vec![0.0f32; o.end] };
        he_fill(&mut net.params[o.we..o.be], FOLLOWER_FEATURES, 1.0, rng);
        net.head().init(&mut net.params, rng);
        net
    }

    /// The network of this size with these parameters; `None` when the count is wrong.
    pub fn from_params(embed: usize, hidden: usize, params: Vec<f32>) -> Option<Self> {
        (params.len() == Self::param_count(embed, hidden)).then_some(Self { embed, hidden, params })
    }

    fn offsets(&self) -> Offsets {
        offsets(self.embed, self.hidden)
    }

    fn head(&self) -> Head {
        Head { at: self.offsets().wh, sets: 2 * self.embed, globals: GLOBAL_FEATURES, hidden: self.hidden }
    }

    /// Floating-point operations (a multiply-add is two) of one forward pass over one view of
    /// `followers` followers.
    pub fn forward_flops(&self, followers: usize) -> f64 {
        let (e, h) = (self.embed as f64, self.hidden as f64);
        2.0 * (followers as f64 * FOLLOWER_FEATURES as f64 * e + (2.0 * e + GLOBAL_FEATURES as f64) * h + h * HEADINGS as f64)
    }

    /// Floating-point operations per sample of one training update of the learner
    /// ([`crate::learn::DeepQ`]): three forward passes (online and target network at the
    /// bootstrap state, online at the state) and one backward pass (the weight gradients of
    /// every layer, the input gradients of all but the first).
    pub fn update_flops(&self, followers: usize) -> f64 {
        let first = 2.0 * followers as f64 * FOLLOWER_FEATURES as f64 * self.embed as f64;
        3.0 * self.forward_flops(followers) + 2.0 * self.forward_flops(followers) - first
    }

    /// The eight outputs for one encoded view, in the mirrored frame (plain loops: no batch),
    /// in f32 as the network runs or in f64 (the reference of an exported network).
    pub fn forward_one<T: Real>(&self, followers: &[T], global: &[T]) -> [T; HEADINGS] {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let p = &self.params;
        let nf = followers.len() / FOLLOWER_FEATURES;
        let mut pooled = vec![T::ZERO; head.width()];
        let mut z = vec![T::ZERO; e];
        for (j, row) in followers.chunks_exact(FOLLOWER_FEATURES).enumerate() {
            for (zk, &b) in z.iter_mut().zip(&p[o.be..o.be + e]) {
                *zk = T::of_f32(b);
            }
            for (i, &x) in row.iter().enumerate() {
                for (zk, &w) in z.iter_mut().zip(&p[o.we + i * e..o.we + (i + 1) * e]) {
                    *zk += x * T::of_f32(w);
                }
            }
            for (k, &zk) in z.iter().enumerate() {
                let a = zk.maximum(T::ZERO);
                pooled[k] += a;
                if j == 0 || a > pooled[e + k] {
                    pooled[e + k] = a;
                }
            }
        }
        let inv = T::recip_count(nf.max(1));
        for x in &mut pooled[..e] {
            *x *= inv;
        }
        pooled[2 * e..].copy_from_slice(global);
        head.forward_one(p, &pooled)
    }

    /// Q of each heading of leader `leader` in `s`, in the world's heading order.
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams) -> [f64; HEADINGS] {
        self.heading_values_in::<f32>(s, leader, p)
    }

    /// [`SetNet::heading_values`] computed in f64 from the same f32 parameters: the reference an
    /// exported network (numpy, float64) is checked against. Within f32 rounding of the other.
    pub fn heading_values_f64(&self, s: &ArenaState, leader: usize, p: &HerdingParams) -> [f64; HEADINGS] {
        self.heading_values_in::<f64>(s, leader, p)
    }

    fn heading_values_in<T: Real>(&self, s: &ArenaState, leader: usize, p: &HerdingParams) -> [f64; HEADINGS] {
        let mut followers = vec![T::ZERO; s.followers.len() * FOLLOWER_FEATURES];
        let mut global = [T::ZERO; GLOBAL_FEATURES];
        encode(s, leader, p, &mut followers, &mut global);
        let q = self.forward_one(&followers, &global);
        let frame = Frame::of(p);
        std::array::from_fn(|k| q[frame.heading(k)].to_f64())
    }

    /// True when the batch passes can run on [`kernels`] (bit for bit the `sgemm` ones).
    fn kernels_for(&self, v: &Views) -> bool {
        let consistent = v.follower_rows.len() == v.n * v.followers * FOLLOWER_FEATURES && v.global_rows.len() == v.n * GLOBAL_FEATURES;
        consistent && v.n > 0 && v.followers > 0 && self.embed > 0 && self.hidden > 0 && kernels::available()
    }

    /// The forward pass over a batch; the outputs are in `act.q` (n x 8, mirrored frame).
    pub fn forward(&self, v: &Views, act: &mut Activations) {
        if self.kernels_for(v) {
            self.forward_kernels(v, act);
        } else {
            self.forward_sgemm(v, act);
        }
    }

    /// [`SetNet::forward`] on [`kernels`].
    fn forward_kernels(&self, v: &Views, act: &mut Activations) {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let (p, w) = (&self.params, head.width());
        let (n, nf) = (v.n, v.followers);
        act.embedded.resize(n * nf * e, 0.0);
        act.pooled.resize(n * w, 0.0);
        let inv = 1.0 / nf.max(1) as f32;
        kernels::embed_pool(n, nf, &v.follower_rows, &p[o.we..o.be], &p[o.be..o.wh], inv, &mut act.embedded, &mut act.pooled, w);
        for (out, global) in act.pooled.chunks_exact_mut(w).zip(v.global_rows.chunks_exact(GLOBAL_FEATURES)) {
            out[2 * e..].copy_from_slice(global);
        }
        head.forward_kernels(p, &act.pooled, &mut act.hidden, &mut act.q, &mut act.pairs);
    }

    /// [`SetNet::forward`] on `matrixmultiply::sgemm` and scalar loops: the reference.
    fn forward_sgemm(&self, v: &Views, act: &mut Activations) {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let (p, w) = (&self.params, head.width());
        let (n, nf) = (v.n, v.followers);
        embed_rows(n * nf, FOLLOWER_FEATURES, &v.follower_rows, &p[o.we..o.be], &p[o.be..o.wh], &mut act.embedded);
        act.pooled.clear();
        act.pooled.resize(n * w, 0.0);
        for (b, (out, global)) in act.pooled.chunks_exact_mut(w).zip(v.global_rows.chunks_exact(GLOBAL_FEATURES)).enumerate() {
            let (mean, rest) = out.split_at_mut(e);
            let (max, glob) = rest.split_at_mut(e);
            pool_rows(&act.embedded, e, b * nf..(b + 1) * nf, mean, max);
            glob.copy_from_slice(global);
        }
        head.forward(p, &act.pooled, &mut act.hidden, &mut act.q);
    }

    /// The gradient of sum over the batch of dq . q with respect to every parameter, given the
    /// forward pass `act` of the same batch; written (not added) into `grad`.
    pub fn backward(&self, v: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        if self.kernels_for(v) {
            self.backward_kernels(v, act, dq, grad, scratch);
        } else {
            self.backward_sgemm(v, act, dq, grad, scratch);
        }
    }

    /// [`SetNet::backward`] on [`kernels`].
    fn backward_kernels(&self, v: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let (n, nf) = (v.n, v.followers);
        let rows = n * nf;
        grad[o.end..].fill(0.0);
        head.backward_kernels(&self.params, &act.pooled, &act.hidden, dq, grad, &mut scratch.head);
        // through the pooling to every follower's embedding
        scratch.d_embedded.resize(rows * e, 0.0);
        let inv = 1.0 / nf.max(1) as f32;
        kernels::pool_backward(n, nf, e, &act.embedded, &scratch.head.d_pooled, 2 * e, inv, &mut scratch.d_embedded);
        let x_t = kernels::Strided { data: &v.follower_rows, rs: 1, cs: FOLLOWER_FEATURES };
        let (init, keep) = (kernels::Init::Zero, kernels::Finish::Keep);
        kernels::gemm(FOLLOWER_FEATURES, rows, e, x_t, &scratch.d_embedded, e, &mut grad[o.we..o.be], e, init, keep);
        kernels::column_sums(&scratch.d_embedded, &mut grad[o.be..o.wh]);
    }

    /// [`SetNet::backward`] on `matrixmultiply::sgemm` and scalar loops: the reference.
    fn backward_sgemm(&self, v: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let (n, nf, w) = (v.n, v.followers, head.width());
        let rows = n * nf;
        grad.fill(0.0);
        head.backward(&self.params, &act.pooled, &act.hidden, dq, grad, &mut scratch.head);
        // through the pooling to every follower's embedding: the mean's share to all, the max's
        // to the first follower that holds it (as the forward pass of one view takes it)
        scratch.d_embedded.clear();
        scratch.d_embedded.resize(rows * e, 0.0);
        for (b, dp) in scratch.head.d_pooled.chunks_exact(w).enumerate() {
            pool_rows_backward(&act.embedded, e, b * nf..(b + 1) * nf, &dp[..e], &dp[e..2 * e], &mut scratch.d_embedded);
        }
        let (we, be) = grad[o.we..o.wh].split_at_mut(o.be - o.we);
        embed_rows_backward(rows, FOLLOWER_FEATURES, &v.follower_rows, &scratch.d_embedded, we, be);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Vec2;

    fn random_state(p: &HerdingParams, rng: &mut Rng) -> ArenaState {
        ArenaState::random(p, rng)
    }

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn shuffled_followers_give_the_same_values() {
        let p = HerdingParams { followers: 7, ..Default::default() };
        let mut rng = Rng::new(3);
        let net = SetNet::random(16, 24, &mut rng);
        for _ in 0..50 {
            let s = random_state(&p, &mut rng);
            let mut t = s.clone();
            for i in (1..t.followers.len()).rev() {
                let j = rng.below(i + 1);
                t.followers.swap(i, j);
            }
            let (a, b) = (net.heading_values(&s, 0, &p), net.heading_values(&t, 0, &p));
            for k in 0..HEADINGS {
                assert!((a[k] - b[k]).abs() < 1e-6, "{a:?} {b:?}");
            }
        }
    }

    #[test]
    fn mirrored_worlds_give_mirrored_values() {
        // the anchor in the upper-right corner and every robot mirrored through the centre:
        // heading k there is heading k + 4 (pi further) here, with the same value
        let p = HerdingParams::default();
        let q = HerdingParams { anchor: [3.0, 2.0], ..Default::default() };
        let mut rng = Rng::new(8);
        let net = SetNet::random(8, 16, &mut rng);
        let s = random_state(&p, &mut rng);
        let m = |v: Vec2| [3.0 - v[0], 2.0 - v[1]];
        let t = ArenaState { leaders: s.leaders.iter().map(|&v| m(v)).collect(), followers: s.followers.iter().map(|&v| m(v)).collect() };
        let (a, b) = (net.heading_values(&s, 0, &p), net.heading_values(&t, 0, &q));
        for k in 0..HEADINGS {
            assert!((a[k] - b[(k + 4) % HEADINGS]).abs() < 1e-5, "{a:?} {b:?}");
        }
        let f = Frame::of(&HerdingParams { anchor: [3.0, 0.0], ..Default::default() });
        assert_eq!((0..8).map(|k| f.heading(k)).collect::<Vec<_>>(), vec![4, 3, 2, 1, 0, 7, 6, 5]);
        let f = Frame::of(&HerdingParams { anchor: [0.0, 2.0], ..Default::default() });
        assert_eq!((0..8).map(|k| f.heading(k)).collect::<Vec<_>>(), vec![0, 7, 6, 5, 4, 3, 2, 1]);
    }

    #[test]
    fn mirrored_worlds_give_mirrored_values_wherever_the_anchor_is() {
        // a goal-conditioned world: an anchor anywhere, mirrored with the robots (through the
        // vertical and horizontal centre lines), gives the mirrored headings the same values
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let p = HerdingParams { anchor_region: Some(region), ..Default::default() };
        let mut rng = Rng::new(12);
        let net = SetNet::random(8, 16, &mut rng);
        type Mirror = (fn(Vec2) -> Vec2, fn(usize) -> usize);
        let mirrors: [Mirror; 3] = [
            (|v| [3.0 - v[0], v[1]], |k| (HEADINGS + 4 - k) % HEADINGS),
            (|v| [v[0], 2.0 - v[1]], |k| (HEADINGS - k) % HEADINGS),
            (|v| [3.0 - v[0], 2.0 - v[1]], |k| (k + 4) % HEADINGS),
        ];
        for case in 0..40 {
            // off the centre lines, where the frame's choice of quarter is a tie
            let a = [
                rng.range(0.0, 1.45) + if case % 2 == 0 { 0.0 } else { 1.55 },
                rng.range(0.0, 0.95) + if case % 4 < 2 { 0.0 } else { 1.05 },
            ];
            let here = p.with_anchor(a);
            let s = random_state(&here, &mut rng);
            for (m, h) in mirrors {
                let there = p.with_anchor(m(a));
                let t = ArenaState {
                    leaders: s.leaders.iter().map(|&v| m(v)).collect(),
                    followers: s.followers.iter().map(|&v| m(v)).collect(),
                };
                let (x, y) = (net.heading_values(&s, 0, &here), net.heading_values(&t, 0, &there));
                for k in 0..HEADINGS {
                    assert!((x[k] - y[h(k)]).abs() < 1e-5, "anchor {a:?}: {x:?} {y:?}");
                }
            }
            // and the network does see the anchor: moving it changes the values
            let moved = p.with_anchor([a[0] + 0.3_f64.copysign(1.5 - a[0]), a[1]]);
            let (x, y) = (net.heading_values(&s, 0, &here), net.heading_values(&s, 0, &moved));
            assert!((0..HEADINGS).any(|k| (x[k] - y[k]).abs() > 1e-4), "{x:?} {y:?}");
        }
    }

    #[test]
    fn the_batched_forward_matches_the_single_one() {
        let p = HerdingParams::default();
        let mut rng = Rng::new(5);
        let net = SetNet::random(32, 64, &mut rng);
        let mut views = Views::new(p.followers);
        let states: Vec<ArenaState> = (0..37).map(|_| random_state(&p, &mut rng)).collect();
        for s in &states {
            views.push(s, 0, &p);
        }
        let mut act = Activations::default();
        net.forward(&views, &mut act);
        for (b, _) in states.iter().enumerate() {
            let one = net.forward_one(
                &views.follower_rows[b * 5 * FOLLOWER_FEATURES..(b + 1) * 5 * FOLLOWER_FEATURES],
                &views.global_rows[b * GLOBAL_FEATURES..(b + 1) * GLOBAL_FEATURES],
            );
            for k in 0..HEADINGS {
                assert!((one[k] - act.q[b * HEADINGS + k]).abs() < 1e-4, "{one:?}");
            }
        }
    }

    /// Every pass on the kernels against the one on `sgemm` and loops, bit for bit: shapes with
    /// partial vectors and tiles, odd counts of views and hidden units, and more than one
    /// k-block of `sgemm` (256) in each product.
    #[test]
    fn the_kernels_give_the_bits_of_sgemm() {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx512f") {
            assert!(kernels::available(), "avx512f but the probe against sgemm disagreed");
        }
        if !kernels::available() {
            eprintln!("no AVX-512 kernels here: nothing to compare");
            return;
        }
        // (embed, hidden, followers, views)
        for (case, (e, h, nf, n)) in [
            (32, 64, 5, 64),
            (20, 24, 7, 45),
            (7, 13, 3, 5),
            (130, 9, 2, 3),
            (16, 300, 1, 300),
            (33, 65, 4, 1),
            (24, 40, 11, 30),
            (48, 16, 8, 17),
        ]
        .into_iter()
        .enumerate()
        {
            let mut rng = Rng::new(100 + case as u64);
            let mut net = SetNet::random(e, h, &mut rng);
            let o = net.offsets();
            for range in [o.be..o.wh, o.bh..o.wo, o.bo..o.end] {
                for x in &mut net.params[range] {
                    *x = rng.range(-0.3, 0.3) as f32;
                }
            }
            let anchor = if case % 2 == 0 { [0.0, 0.0] } else { [3.0, 2.0] };
            let p = HerdingParams { followers: nf, anchor, ..Default::default() };
            let mut views = Views::new(nf);
            for _ in 0..n {
                views.push(&random_state(&p, &mut rng), 0, &p);
            }
            assert!(net.kernels_for(&views));
            let (mut fast, mut slow) = (Activations::default(), Activations::default());
            net.forward_kernels(&views, &mut fast);
            net.forward_sgemm(&views, &mut slow);
            assert_eq!(bits(&fast.embedded), bits(&slow.embedded), "case {case}: embeddings");
            assert_eq!(bits(&fast.pooled), bits(&slow.pooled), "case {case}: pooled");
            assert_eq!(bits(&fast.hidden), bits(&slow.hidden), "case {case}: hidden");
            assert_eq!(bits(&fast.q), bits(&slow.q), "case {case}: q");
            // dense and sparse output gradients, with exact zeros
            for dense in [true, false] {
                let dq: Vec<f32> = (0..n * HEADINGS)
                    .map(|i| if dense || i % HEADINGS == i / HEADINGS % HEADINGS { rng.range(-1.0, 1.0) as f32 } else { 0.0 })
                    .collect();
                let (mut g_fast, mut g_slow) = (vec![1.0; net.params.len()], vec![2.0; net.params.len()]);
                net.backward_kernels(&views, &fast, &dq, &mut g_fast, &mut Scratch::default());
                net.backward_sgemm(&views, &slow, &dq, &mut g_slow, &mut Scratch::default());
                assert_eq!(bits(&g_fast), bits(&g_slow), "case {case}: gradient (dense {dense})");
            }
        }
    }

    /// The gradient of the batched backward pass against per-sample finite differences of the
    /// single forward (in f64 around the f32 parameters).
    #[test]
    fn gradients_match_finite_differences() {
        let p = HerdingParams { followers: 3, ..Default::default() };
        let mut rng = Rng::new(11);
        let net = SetNet::random(6, 10, &mut rng);
        let mut views = Views::new(p.followers);
        for _ in 0..4 {
            views.push(&random_state(&p, &mut rng), 0, &p);
        }
        let dq: Vec<f32> = (0..4 * HEADINGS).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let mut act = Activations::default();
        net.forward(&views, &mut act);
        let mut grad = vec![0.0; net.params.len()];
        net.backward(&views, &act, &dq, &mut grad, &mut Scratch::default());
        let objective = |n: &SetNet| -> f64 {
            let mut a = Activations::default();
            n.forward(&views, &mut a);
            a.q.iter().zip(&dq).map(|(q, d)| *q as f64 * *d as f64).sum()
        };
        let h = 1e-2f32;
        // a ReLU that changes side within +-h spoils a difference quotient: allow a few of those,
        // a wrong block of the backward pass spoils dozens
        let mut checked = 0;
        for (k, &analytic) in grad.iter().enumerate() {
            let mut plus = net.clone();
            plus.params[k] += h;
            let mut minus = net.clone();
            minus.params[k] -= h;
            let numeric = (objective(&plus) - objective(&minus)) / (2.0 * h as f64);
            if (numeric - analytic as f64).abs() <= 1e-2 * (1.0 + numeric.abs()) {
                checked += 1;
            }
        }
        assert!(checked >= net.params.len() * 97 / 100, "{checked} of {}", net.params.len());
    }
}
