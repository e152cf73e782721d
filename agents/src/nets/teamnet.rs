//! The team network (`network = "team"`): one network shared by every leader, each deciding from
//! its own view. The visible followers and the other visible leaders are each a set: a ReLU
//! layer per kind of robot, each set pooled by mean and max (0 for an empty set), then with the
//! leader's own numbers the pooled head (head.rs) to eight outputs, one per heading, in the
//! mirrored frame as the set network's.
//!
//! ```
//! use agents::model::{leader_view, ArenaState, HerdingParams, Rng};
//! use agents::nets::TeamNet;
//! let p = HerdingParams { leaders: 2, followers: 3, ..Default::default() };
//! let s = ArenaState { leaders: vec![[2.8, 1.8], [0.2, 0.2]], followers: vec![[1.6, 1.0], [2.5, 1.5], [0.1, 1.9]] };
//! let net = TeamNet::random(8, 16, &mut Rng::new(1));
//! // the values from the view alone are those from the whole state, bit for bit
//! assert_eq!(net.view_values(&leader_view(&s, 0, &p), &p), net.heading_values(&s, 0, &p));
//! ```

use super::dense::{he_fill, Real};
use super::head::{Head, HeadScratch};
use super::sets::{embed_rows, embed_rows_backward, pool_rows, pool_rows_backward};
use super::team_views::{encode_view, TeamViews, TEAM_FOLLOWER_FEATURES, TEAM_GLOBAL_FEATURES, TEAM_LEADER_FEATURES};
use crate::model::{leader_view, ArenaState, Frame, HerdingParams, LeaderView, Rng, HEADINGS};
use serde::{Deserialize, Serialize};

/// Where each parameter block starts in [`TeamNet::params`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Offsets {
    wf: usize,
    bf: usize,
    wl: usize,
    bl: usize,
    wh: usize,
    bh: usize,
    wo: usize,
    bo: usize,
    end: usize,
}

fn offsets(embed: usize, hidden: usize) -> Offsets {
    let wf = 0;
    let bf = wf + TEAM_FOLLOWER_FEATURES * embed;
    let wl = bf + embed;
    let bl = wl + TEAM_LEADER_FEATURES * embed;
    let wh = bl + embed;
    let bh = wh + (4 * embed + TEAM_GLOBAL_FEATURES) * hidden;
    let wo = bh + hidden;
    let bo = wo + hidden * HEADINGS;
    Offsets { wf, bf, wl, bl, wh, bh, wo, bo, end: bo + HEADINGS }
}

/// The team network: a ReLU layer shared by the visible followers (features x embed) and one
/// shared by the other visible leaders (features x embed), each pooled by mean and max (0 for
/// an empty set), then with the leader's own numbers a ReLU layer ((4 embed + globals) x
/// hidden) and eight outputs, one per heading (in the mirrored frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeamNet {
    /// Units of each per-robot layer.
    pub embed: usize,
    /// Units of the layer after the pooling.
    pub hidden: usize,
    /// Every parameter: W_f, b_f, W_l, b_l, W_h, b_h, W_o, b_o; matrices row-major, inputs
    /// along the rows.
    pub params: Vec<f32>,
}

/// What a forward pass over a batch keeps for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct TeamActivations {
    followers: Vec<f32>,
    leaders: Vec<f32>,
    pooled: Vec<f32>,
    hidden: Vec<f32>,
    /// The outputs, n x 8, in the mirrored frame.
    pub q: Vec<f32>,
}

/// Buffers of the backward pass.
#[derive(Debug, Clone, Default)]
pub struct TeamScratch {
    head: HeadScratch,
    d_followers: Vec<f32>,
    d_leaders: Vec<f32>,
}

impl TeamNet {
    /// Parameters of a network of this size.
    pub fn param_count(embed: usize, hidden: usize) -> usize {
        offsets(embed, hidden).end
    }

    /// Random initial weights (He normal for the ReLU layers, a tenth of that for the outputs),
    /// zero biases.
    pub fn random(embed: usize, hidden: usize, rng: &mut Rng) -> Self {
        let o = offsets(embed, hidden);
        let mut net = Self { embed, hidden, params: vec![0.0f32; o.end] };
        he_fill(&mut net.params[o.wf..o.bf], TEAM_FOLLOWER_FEATURES, 1.0, rng);
        he_fill(&mut net.params[o.wl..o.bl], TEAM_LEADER_FEATURES, 1.0, rng);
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
        Head { at: self.offsets().wh, sets: 4 * self.embed, globals: TEAM_GLOBAL_FEATURES, hidden: self.hidden }
    }

    /// The eight outputs (mirrored frame) of one encoded view (plain loops), in f32 as the
    /// network runs or in f64 (the reference of an exported network).
    fn forward_one<T: Real>(&self, followers: &[T], leaders: &[T], global: &[T]) -> [T; HEADINGS] {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let p = &self.params;
        let mut pooled = vec![T::ZERO; head.width()];
        let mut z = vec![T::ZERO; e];
        let sets = [(followers, TEAM_FOLLOWER_FEATURES, o.wf, o.bf, 0), (leaders, TEAM_LEADER_FEATURES, o.wl, o.bl, 2 * e)];
        for (rows, features, w, b, at) in sets {
            let count = rows.len() / features;
            for row in rows.chunks_exact(features) {
                for (zk, &bk) in z.iter_mut().zip(&p[b..b + e]) {
                    *zk = T::of_f32(bk);
                }
                for (i, &x) in row.iter().enumerate() {
                    for (zk, &wk) in z.iter_mut().zip(&p[w + i * e..w + (i + 1) * e]) {
                        *zk += x * T::of_f32(wk);
                    }
                }
                for (k, &zk) in z.iter().enumerate() {
                    let a = zk.maximum(T::ZERO);
                    pooled[at + k] += a;
                    pooled[at + e + k] = pooled[at + e + k].maximum(a);
                }
            }
            let inv = T::recip_count(count.max(1));
            for x in &mut pooled[at..at + e] {
                *x *= inv;
            }
        }
        pooled[4 * e..].copy_from_slice(global);
        head.forward_one(p, &pooled)
    }

    /// Q of each heading (in the world's heading order) of the leader whose view is `view`.
    pub fn view_values(&self, view: &LeaderView, p: &HerdingParams) -> [f64; HEADINGS] {
        self.view_values_in::<f32>(view, p)
    }

    /// [`TeamNet::view_values`] computed in f64 from the same f32 parameters: the reference an
    /// exported network (numpy, float64) is checked against.
    pub fn view_values_f64(&self, view: &LeaderView, p: &HerdingParams) -> [f64; HEADINGS] {
        self.view_values_in::<f64>(view, p)
    }

    fn view_values_in<T: Real>(&self, view: &LeaderView, p: &HerdingParams) -> [f64; HEADINGS] {
        let frame = Frame::of(p);
        let (mut f, mut l, mut g) = (vec![], vec![], vec![]);
        encode_view::<T>(view, p, frame, &mut f, &mut l, &mut g);
        let q = self.forward_one(&f, &l, &g);
        std::array::from_fn(|k| q[frame.heading(k)].to_f64())
    }

    /// Q of each heading of leader `leader` in `s`: [`TeamNet::view_values`] of its view.
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams) -> [f64; HEADINGS] {
        self.view_values(&leader_view(s, leader, p), p)
    }

    /// The forward pass over a batch; the outputs are in `act.q` (n x 8, mirrored frame).
    pub fn forward(&self, v: &TeamViews, act: &mut TeamActivations) {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let (p, w) = (&self.params, head.width());
        let rows_f = v.follower_rows.len() / TEAM_FOLLOWER_FEATURES;
        let rows_l = v.leader_rows.len() / TEAM_LEADER_FEATURES;
        embed_rows(rows_f, TEAM_FOLLOWER_FEATURES, &v.follower_rows, &p[o.wf..o.bf], &p[o.bf..o.wl], &mut act.followers);
        embed_rows(rows_l, TEAM_LEADER_FEATURES, &v.leader_rows, &p[o.wl..o.bl], &p[o.bl..o.wh], &mut act.leaders);
        act.pooled.clear();
        act.pooled.resize(v.n * w, 0.0);
        for (b, (out, global)) in act.pooled.chunks_exact_mut(w).zip(v.global_rows.chunks_exact(TEAM_GLOBAL_FEATURES)).enumerate() {
            let (mean_f, rest) = out.split_at_mut(e);
            let (max_f, rest) = rest.split_at_mut(e);
            let (mean_l, rest) = rest.split_at_mut(e);
            let (max_l, glob) = rest.split_at_mut(e);
            pool_rows(&act.followers, e, v.followers_of(b), mean_f, max_f);
            pool_rows(&act.leaders, e, v.leaders_of(b), mean_l, max_l);
            glob.copy_from_slice(global);
        }
        head.forward(p, &act.pooled, &mut act.hidden, &mut act.q);
    }

    /// The gradient of sum over the batch of dq . q with respect to every parameter, given the
    /// forward pass `act` of the same batch; written (not added) into `grad`.
    pub fn backward(&self, v: &TeamViews, act: &TeamActivations, dq: &[f32], grad: &mut [f32], scratch: &mut TeamScratch) {
        let (e, o, head) = (self.embed, self.offsets(), self.head());
        let w = head.width();
        grad.fill(0.0);
        head.backward(&self.params, &act.pooled, &act.hidden, dq, grad, &mut scratch.head);
        // through the pooling to every robot's embedding
        scratch.d_followers.clear();
        scratch.d_followers.resize(act.followers.len(), 0.0);
        scratch.d_leaders.clear();
        scratch.d_leaders.resize(act.leaders.len(), 0.0);
        for (b, dp) in scratch.head.d_pooled.chunks_exact(w).enumerate() {
            pool_rows_backward(&act.followers, e, v.followers_of(b), &dp[..e], &dp[e..2 * e], &mut scratch.d_followers);
            pool_rows_backward(&act.leaders, e, v.leaders_of(b), &dp[2 * e..3 * e], &dp[3 * e..4 * e], &mut scratch.d_leaders);
        }
        let rows_f = scratch.d_followers.len() / e.max(1);
        let rows_l = scratch.d_leaders.len() / e.max(1);
        let (wf, bf) = grad[o.wf..o.wl].split_at_mut(o.bf - o.wf);
        embed_rows_backward(rows_f, TEAM_FOLLOWER_FEATURES, &v.follower_rows, &scratch.d_followers, wf, bf);
        let (wl, bl) = grad[o.wl..o.wh].split_at_mut(o.bl - o.wl);
        embed_rows_backward(rows_l, TEAM_LEADER_FEATURES, &v.leader_rows, &scratch.d_leaders, wl, bl);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_depend_neither_on_order_nor_on_the_source_of_the_view() {
        let p = HerdingParams {
            leaders: 4,
            followers: 12,
            follower_start: crate::model::Region { min: [0.5, 0.3], max: [2.5, 1.7] },
            ..Default::default()
        };
        let mut rng = Rng::new(3);
        let net = TeamNet::random(12, 20, &mut rng);
        for _ in 0..30 {
            let s = ArenaState::random(&p, &mut rng);
            for leader in 0..4 {
                let v = leader_view(&s, leader, &p);
                let a = net.heading_values(&s, leader, &p);
                assert_eq!(a, net.heading_values(&v.to_state(), 0, &p));
                let mut w = v.clone();
                w.followers.reverse();
                w.leaders.reverse();
                let b = net.view_values(&w, &p);
                for k in 0..HEADINGS {
                    assert!((a[k] - b[k]).abs() < 1e-5, "{a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn the_batched_forward_matches_the_single_one() {
        let p = HerdingParams { leaders: 3, followers: 9, ..Default::default() };
        let mut rng = Rng::new(5);
        let net = TeamNet::random(16, 24, &mut rng);
        let mut views = TeamViews::default();
        let mut singles = vec![];
        for _ in 0..20 {
            let s = ArenaState::random(&p, &mut rng);
            for leader in 0..3 {
                views.push(&s, leader, &p, Frame::of(&p));
                let v = leader_view(&s, leader, &p);
                singles.push(net.view_values(&v, &p));
            }
        }
        let mut act = TeamActivations::default();
        net.forward(&views, &mut act);
        for (b, one) in singles.iter().enumerate() {
            for k in 0..HEADINGS {
                // world order vs mirrored order: the anchor is at the origin, no mirroring
                assert!((one[k] - act.q[b * HEADINGS + k] as f64).abs() < 1e-4, "{one:?}");
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let p = HerdingParams { leaders: 3, followers: 5, ..Default::default() };
        let mut rng = Rng::new(11);
        let net = TeamNet::random(6, 10, &mut rng);
        let mut views = TeamViews::default();
        let s = ArenaState {
            leaders: vec![[1.0, 1.0], [1.5, 1.2], [2.9, 0.1]],
            followers: vec![[1.2, 0.8], [0.5, 0.5], [2.0, 1.5], [0.1, 1.9], [2.5, 0.3]],
        };
        for leader in 0..3 {
            views.push(&s, leader, &p, Frame::of(&p));
        }
        for _ in 0..3 {
            views.push(&ArenaState::random(&p, &mut rng), 0, &p, Frame::of(&p));
        }
        let n = views.n;
        let dq: Vec<f32> = (0..n * HEADINGS).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let mut act = TeamActivations::default();
        net.forward(&views, &mut act);
        let mut grad = vec![0.0; net.params.len()];
        net.backward(&views, &act, &dq, &mut grad, &mut TeamScratch::default());
        let objective = |n: &TeamNet| -> f64 {
            let mut a = TeamActivations::default();
            n.forward(&views, &mut a);
            a.q.iter().zip(&dq).map(|(q, d)| *q as f64 * *d as f64).sum()
        };
        let h = 1e-2f32;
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
        // the leader branch received a gradient (leader 1 sees leader 0 and vice versa)
        let o = net.offsets();
        assert!(grad[o.wl..o.bl].iter().any(|&g| g != 0.0));
    }
}
