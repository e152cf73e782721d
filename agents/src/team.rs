//! Several leaders, each deciding from what it sees: a leader's view (the followers and the other
//! leaders within delta of it), the team network that every leader shares (one set per kind of
//! robot, permutation-invariant, any number in each), and the policies that act from a view.
//!
//! A leader's view is [`leader_view`] of the whole state; everything that decides for a leader in
//! a team scenario takes only that view ([`ViewPolicy`]), so it cannot depend on a robot it does
//! not see. [`Decentralised`] turns a [`ViewPolicy`] into a [`Policy`] of the whole state (the
//! evaluator's interface) by building each leader's view first.
//!
//! ```
//! use agents::model::ArenaState;
//! use agents::params::HerdingParams;
//! use agents::rng::Rng;
//! use agents::team::{leader_view, TeamNet};
//! let p = HerdingParams { leaders: 2, followers: 3, ..Default::default() };
//! let s = ArenaState { leaders: vec![[2.8, 1.8], [0.2, 0.2]], followers: vec![[1.6, 1.0], [2.5, 1.5], [0.1, 1.9]] };
//! let v = leader_view(&s, 0, &p);
//! assert_eq!(v.followers, vec![[1.6, 1.0], [2.5, 1.5]]); // (0.1, 1.9) is 2.7 m away
//! assert!(v.leaders.is_empty()); // the other leader is 3.1 m away
//! let net = TeamNet::random(8, 16, &mut Rng::new(1));
//! // the values from the view alone are those from the whole state, bit for bit
//! assert_eq!(net.view_values(&v, &p), net.heading_values(&s, 0, &p));
//! ```

use crate::model::{ArenaState, Vec2, HEADINGS};
use crate::params::HerdingParams;
use crate::policy::{argmax, heading_towards, Drive, Policy};
use crate::rng::Rng;
use crate::setnet::{column_sums, fill_rows, gemm, relu, Frame};
use serde::{Deserialize, Serialize};

/// Numbers per visible follower: f - l (2), |f - l|, f - anchor (2), |f - anchor|, outside the
/// success radius (0/1); in the mirrored frame.
pub const TEAM_FOLLOWER_FEATURES: usize = 7;
/// Numbers per other visible leader: l' - l (2), |l' - l|, l' - anchor (2), |l' - anchor|.
pub const TEAM_LEADER_FEATURES: usize = 6;
/// Numbers about the leader itself: l - anchor (2), |l - anchor|, its distances to the four
/// walls, the anchor's distances to its two nearest walls, a tenth of the followers it sees,
/// half the leaders it sees.
pub const TEAM_GLOBAL_FEATURES: usize = 11;

/// What one leader sees: itself, and the followers and other leaders within delta of it (the
/// distance rule of eq. 7: |r - l| <= delta), in their order in the state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaderView {
    /// The leader's own position.
    pub me: Vec2,
    /// Followers within delta.
    pub followers: Vec<Vec2>,
    /// Other leaders within delta.
    pub leaders: Vec<Vec2>,
}

/// True when `r` is within delta of `l` (the rule of eq. 7).
pub fn within_delta(l: Vec2, r: Vec2, p: &HerdingParams) -> bool {
    let d = [r[0] - l[0], r[1] - l[1]];
    d[0] * d[0] + d[1] * d[1] <= p.delta * p.delta
}

/// Leader `leader`'s view of `s`. Panics when `leader` is not a leader of `s`.
pub fn leader_view(s: &ArenaState, leader: usize, p: &HerdingParams) -> LeaderView {
    let me = s.leaders[leader];
    let followers = s.followers.iter().copied().filter(|&f| within_delta(me, f, p)).collect();
    let leaders = s.leaders.iter().enumerate().filter(|&(i, &o)| i != leader && within_delta(me, o, p)).map(|(_, &o)| o).collect();
    LeaderView { me, followers, leaders }
}

impl LeaderView {
    /// The view as a state of its own: the leader first (index 0), then the other leaders it
    /// sees, and the followers it sees. A policy of whole states run on it for leader 0 sees
    /// only what the leader sees.
    pub fn to_state(&self) -> ArenaState {
        let mut leaders = Vec::with_capacity(1 + self.leaders.len());
        leaders.push(self.me);
        leaders.extend_from_slice(&self.leaders);
        ArenaState { leaders, followers: self.followers.clone() }
    }
}

fn norm(v: Vec2) -> f64 {
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

/// Appends the encoding of `view` (in the mirrored `frame`) to the three row buffers.
fn encode_view(
    view: &LeaderView,
    p: &HerdingParams,
    frame: Frame,
    followers: &mut Vec<f32>,
    leaders: &mut Vec<f32>,
    global: &mut Vec<f32>,
) {
    let a = frame.point(p.anchor);
    let l = frame.point(view.me);
    for &f in &view.followers {
        let f = frame.point(f);
        let d = [f[0] - l[0], f[1] - l[1]];
        let g = [f[0] - a[0], f[1] - a[1]];
        let gn = norm(g);
        let out = if gn > p.success_radius { 1.0 } else { 0.0 };
        followers.extend([d[0], d[1], norm(d), g[0], g[1], gn, out].map(|v| v as f32));
    }
    for &o in &view.leaders {
        let o = frame.point(o);
        let d = [o[0] - l[0], o[1] - l[1]];
        let g = [o[0] - a[0], o[1] - a[1]];
        leaders.extend([d[0], d[1], norm(d), g[0], g[1], norm(g)].map(|v| v as f32));
    }
    let la = [l[0] - a[0], l[1] - a[1]];
    let counts = [0.1 * view.followers.len() as f64, 0.5 * view.leaders.len() as f64];
    let values = [la[0], la[1], norm(la), l[0], p.width - l[0], l[1], p.height - l[1], a[0], a[1], counts[0], counts[1]];
    global.extend(values.map(|v| v as f32));
}

/// A batch of encoded views, each with its own number of followers and leaders.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TeamViews {
    /// Views in the batch.
    pub n: usize,
    /// Every view's follower rows, one after the other ([`TEAM_FOLLOWER_FEATURES`] each).
    pub follower_rows: Vec<f32>,
    /// Where view b's followers start (in rows): view b has rows follower_start[b]..follower_start[b + 1].
    pub follower_start: Vec<usize>,
    /// Every view's leader rows ([`TEAM_LEADER_FEATURES`] each).
    pub leader_rows: Vec<f32>,
    /// Where view b's leaders start (in rows).
    pub leader_start: Vec<usize>,
    /// n x [`TEAM_GLOBAL_FEATURES`].
    pub global_rows: Vec<f32>,
}

impl TeamViews {
    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.n = 0;
        self.follower_rows.clear();
        self.leader_rows.clear();
        self.global_rows.clear();
        self.follower_start.clear();
        self.leader_start.clear();
    }

    fn open(&mut self) {
        if self.follower_start.is_empty() {
            self.follower_start.push(0);
            self.leader_start.push(0);
        }
    }

    /// Appends `view` (`frame` being `Frame::of(p)`).
    pub fn push_view(&mut self, view: &LeaderView, p: &HerdingParams, frame: Frame) {
        self.open();
        encode_view(view, p, frame, &mut self.follower_rows, &mut self.leader_rows, &mut self.global_rows);
        self.follower_start.push(self.follower_rows.len() / TEAM_FOLLOWER_FEATURES);
        self.leader_start.push(self.leader_rows.len() / TEAM_LEADER_FEATURES);
        self.n += 1;
    }

    /// Appends leader `leader`'s view of `s`.
    pub fn push(&mut self, s: &ArenaState, leader: usize, p: &HerdingParams, frame: Frame) {
        self.push_view(&leader_view(s, leader, p), p, frame);
    }

    /// Appends leader `leader`'s view of the raw state `raw` (F followers then the leaders, x
    /// and y, as the learner's replay keeps them).
    pub fn push_raw(&mut self, raw: &[f32], followers: usize, leader: usize, p: &HerdingParams, frame: Frame) {
        let point = |c: &[f32]| [c[0] as f64, c[1] as f64];
        let (f, l) = raw.split_at(2 * followers);
        let s = ArenaState { followers: f.chunks_exact(2).map(point).collect(), leaders: l.chunks_exact(2).map(point).collect() };
        self.push(&s, leader, p, frame);
    }

    fn followers_of(&self, b: usize) -> std::ops::Range<usize> {
        self.follower_start[b]..self.follower_start[b + 1]
    }

    fn leaders_of(&self, b: usize) -> std::ops::Range<usize> {
        self.leader_start[b]..self.leader_start[b + 1]
    }
}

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
/// hidden) and eight outputs, one per heading (in the mirrored frame, as [`crate::setnet`]).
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
    d_hidden: Vec<f32>,
    d_pooled: Vec<f32>,
    d_followers: Vec<f32>,
    d_leaders: Vec<f32>,
}

/// Mean and max of the rows `range` of `emb` (width `e`) into `mean` and `max` (0 when empty).
fn pool_rows(emb: &[f32], e: usize, range: std::ops::Range<usize>, mean: &mut [f32], max: &mut [f32]) {
    mean.fill(0.0);
    max.fill(0.0);
    let count = range.len();
    for row in emb[range.start * e..range.end * e].chunks_exact(e) {
        for ((m, x), r) in mean.iter_mut().zip(max.iter_mut()).zip(row) {
            *m += r;
            *x = x.max(*r); // embeddings are >= 0: a max from 0 is the max
        }
    }
    let inv = 1.0 / count.max(1) as f32;
    for m in mean.iter_mut() {
        *m *= inv;
    }
}

/// The gradient at the embeddings (rows `range` of `emb`, width `e`) of their mean (`d_mean`)
/// and max (`d_max`, to the first row holding it), through the ReLU, into `d` (same rows).
fn pool_rows_backward(emb: &[f32], e: usize, range: std::ops::Range<usize>, d_mean: &[f32], d_max: &[f32], d: &mut [f32]) {
    let count = range.len();
    if count == 0 {
        return;
    }
    let inv = 1.0 / count as f32;
    let a = &emb[range.start * e..range.end * e];
    let dd = &mut d[range.start * e..range.end * e];
    for (ar, dr) in a.chunks_exact(e).zip(dd.chunks_exact_mut(e)) {
        for ((x, g), dm) in ar.iter().zip(dr.iter_mut()).zip(d_mean) {
            *g = if *x > 0.0 { dm * inv } else { 0.0 };
        }
    }
    for k in 0..e {
        let mut best = 0;
        for j in 1..count {
            if a[j * e + k] > a[best * e + k] {
                best = j;
            }
        }
        if a[best * e + k] > 0.0 {
            dd[best * e + k] += d_max[k];
        }
    }
}

/// The embeddings of `rows` rows of `x` (width `features`): ReLU(x W + b) into `out`.
fn embed_rows(rows: usize, features: usize, x: &[f32], w: &[f32], b: &[f32], out: &mut Vec<f32>) {
    let e = b.len();
    fill_rows(out, rows, b);
    if rows > 0 && e > 0 {
        gemm(rows, features, e, x, (features, 1), w, (e, 1), 1.0, out);
    }
    relu(out);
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
        let mut params = vec![0.0f32; o.end];
        let mut fill = |from: usize, to: usize, fan_in: usize, gain: f64| {
            let s = gain * (2.0 / fan_in as f64).sqrt();
            for x in &mut params[from..to] {
                *x = (s * rng.normal()) as f32;
            }
        };
        fill(o.wf, o.bf, TEAM_FOLLOWER_FEATURES, 1.0);
        fill(o.wl, o.bl, TEAM_LEADER_FEATURES, 1.0);
        fill(o.wh, o.bh, 4 * embed + TEAM_GLOBAL_FEATURES, 1.0);
        fill(o.wo, o.bo, hidden, 0.1);
        Self { embed, hidden, params }
    }

    /// The network of this size with these parameters; `None` when the count is wrong.
    pub fn from_params(embed: usize, hidden: usize, params: Vec<f32>) -> Option<Self> {
        (params.len() == Self::param_count(embed, hidden)).then_some(Self { embed, hidden, params })
    }

    fn offsets(&self) -> Offsets {
        offsets(self.embed, self.hidden)
    }

    fn pooled_width(&self) -> usize {
        4 * self.embed + TEAM_GLOBAL_FEATURES
    }

    /// The eight outputs (mirrored frame) of one encoded view (plain loops).
    fn forward_one(&self, followers: &[f32], leaders: &[f32], global: &[f32]) -> [f32; HEADINGS] {
        let (e, h, o) = (self.embed, self.hidden, self.offsets());
        let p = &self.params;
        let mut pooled = vec![0.0f32; self.pooled_width()];
        let mut z = vec![0.0f32; e];
        let sets = [(followers, TEAM_FOLLOWER_FEATURES, o.wf, o.bf, 0), (leaders, TEAM_LEADER_FEATURES, o.wl, o.bl, 2 * e)];
        for (rows, features, w, b, at) in sets {
            let count = rows.len() / features;
            for row in rows.chunks_exact(features) {
                z.copy_from_slice(&p[b..b + e]);
                for (i, &x) in row.iter().enumerate() {
                    for (zk, wk) in z.iter_mut().zip(&p[w + i * e..w + (i + 1) * e]) {
                        *zk += x * wk;
                    }
                }
                for (k, &zk) in z.iter().enumerate() {
                    let a = zk.max(0.0);
                    pooled[at + k] += a;
                    pooled[at + e + k] = pooled[at + e + k].max(a);
                }
            }
            let inv = 1.0 / count.max(1) as f32;
            for x in &mut pooled[at..at + e] {
                *x *= inv;
            }
        }
        pooled[4 * e..].copy_from_slice(global);
        let mut hid = p[o.bh..o.bh + h].to_vec();
        for (i, &x) in pooled.iter().enumerate() {
            for (hk, w) in hid.iter_mut().zip(&p[o.wh + i * h..o.wh + (i + 1) * h]) {
                *hk += x * w;
            }
        }
        let mut q = [0.0f32; HEADINGS];
        q.copy_from_slice(&p[o.bo..o.bo + HEADINGS]);
        for (i, &x) in hid.iter().enumerate() {
            let x = x.max(0.0);
            for (qk, w) in q.iter_mut().zip(&p[o.wo + i * HEADINGS..o.wo + (i + 1) * HEADINGS]) {
                *qk += x * w;
            }
        }
        q
    }

    /// Q of each heading (in the world's heading order) of the leader whose view is `view`.
    pub fn view_values(&self, view: &LeaderView, p: &HerdingParams) -> [f64; HEADINGS] {
        let frame = Frame::of(p);
        let (mut f, mut l, mut g) = (vec![], vec![], vec![]);
        encode_view(view, p, frame, &mut f, &mut l, &mut g);
        let q = self.forward_one(&f, &l, &g);
        std::array::from_fn(|k| q[frame.heading(k)] as f64)
    }

    /// Q of each heading of leader `leader` in `s`: [`TeamNet::view_values`] of its view.
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams) -> [f64; HEADINGS] {
        self.view_values(&leader_view(s, leader, p), p)
    }

    /// The forward pass over a batch; the outputs are in `act.q` (n x 8, mirrored frame).
    pub fn forward(&self, v: &TeamViews, act: &mut TeamActivations) {
        let (e, h, o, w) = (self.embed, self.hidden, self.offsets(), self.pooled_width());
        let p = &self.params;
        let n = v.n;
        let rows_f = v.follower_rows.len() / TEAM_FOLLOWER_FEATURES;
        let rows_l = v.leader_rows.len() / TEAM_LEADER_FEATURES;
        embed_rows(rows_f, TEAM_FOLLOWER_FEATURES, &v.follower_rows, &p[o.wf..o.bf], &p[o.bf..o.wl], &mut act.followers);
        embed_rows(rows_l, TEAM_LEADER_FEATURES, &v.leader_rows, &p[o.wl..o.bl], &p[o.bl..o.wh], &mut act.leaders);
        act.pooled.clear();
        act.pooled.resize(n * w, 0.0);
        for (b, (out, global)) in act.pooled.chunks_exact_mut(w).zip(v.global_rows.chunks_exact(TEAM_GLOBAL_FEATURES)).enumerate() {
            let (mean_f, rest) = out.split_at_mut(e);
            let (max_f, rest) = rest.split_at_mut(e);
            let (mean_l, rest) = rest.split_at_mut(e);
            let (max_l, glob) = rest.split_at_mut(e);
            pool_rows(&act.followers, e, v.followers_of(b), mean_f, max_f);
            pool_rows(&act.leaders, e, v.leaders_of(b), mean_l, max_l);
            glob.copy_from_slice(global);
        }
        fill_rows(&mut act.hidden, n, &p[o.bh..o.wo]);
        gemm(n, w, h, &act.pooled, (w, 1), &p[o.wh..o.bh], (h, 1), 1.0, &mut act.hidden);
        relu(&mut act.hidden);
        fill_rows(&mut act.q, n, &p[o.bo..o.end]);
        gemm(n, h, HEADINGS, &act.hidden, (h, 1), &p[o.wo..o.bo], (HEADINGS, 1), 1.0, &mut act.q);
    }

    /// The gradient of sum over the batch of dq . q with respect to every parameter, given the
    /// forward pass `act` of the same batch; written (not added) into `grad`.
    pub fn backward(&self, v: &TeamViews, act: &TeamActivations, dq: &[f32], grad: &mut [f32], scratch: &mut TeamScratch) {
        let (e, h, o, w) = (self.embed, self.hidden, self.offsets(), self.pooled_width());
        let p = &self.params;
        let n = v.n;
        grad.fill(0.0);
        // output layer
        gemm(h, n, HEADINGS, &act.hidden, (1, h), dq, (HEADINGS, 1), 0.0, &mut grad[o.wo..o.bo]);
        column_sums(dq, &mut grad[o.bo..o.end]);
        scratch.d_hidden.clear();
        scratch.d_hidden.resize(n * h, 0.0);
        gemm(n, HEADINGS, h, dq, (HEADINGS, 1), &p[o.wo..o.bo], (1, HEADINGS), 0.0, &mut scratch.d_hidden);
        for (d, a) in scratch.d_hidden.iter_mut().zip(&act.hidden) {
            if *a <= 0.0 {
                *d = 0.0;
            }
        }
        // pooled layer
        gemm(w, n, h, &act.pooled, (1, w), &scratch.d_hidden, (h, 1), 0.0, &mut grad[o.wh..o.bh]);
        column_sums(&scratch.d_hidden, &mut grad[o.bh..o.wo]);
        scratch.d_pooled.clear();
        scratch.d_pooled.resize(n * w, 0.0);
        gemm(n, h, w, &scratch.d_hidden, (h, 1), &p[o.wh..o.bh], (1, h), 0.0, &mut scratch.d_pooled);
        // through the pooling to every robot's embedding
        scratch.d_followers.clear();
        scratch.d_followers.resize(act.followers.len(), 0.0);
        scratch.d_leaders.clear();
        scratch.d_leaders.resize(act.leaders.len(), 0.0);
        for (b, dp) in scratch.d_pooled.chunks_exact(w).enumerate() {
            pool_rows_backward(&act.followers, e, v.followers_of(b), &dp[..e], &dp[e..2 * e], &mut scratch.d_followers);
            pool_rows_backward(&act.leaders, e, v.leaders_of(b), &dp[2 * e..3 * e], &dp[3 * e..4 * e], &mut scratch.d_leaders);
        }
        let rows_f = scratch.d_followers.len() / e.max(1);
        let rows_l = scratch.d_leaders.len() / e.max(1);
        let ff = TEAM_FOLLOWER_FEATURES;
        if rows_f > 0 {
            gemm(ff, rows_f, e, &v.follower_rows, (1, ff), &scratch.d_followers, (e, 1), 0.0, &mut grad[o.wf..o.bf]);
            column_sums(&scratch.d_followers, &mut grad[o.bf..o.wl]);
        }
        let lf = TEAM_LEADER_FEATURES;
        if rows_l > 0 {
            gemm(lf, rows_l, e, &v.leader_rows, (1, lf), &scratch.d_leaders, (e, 1), 0.0, &mut grad[o.wl..o.bl]);
            column_sums(&scratch.d_leaders, &mut grad[o.bl..o.wh]);
        }
    }
}

/// A leader's decision rule that sees only its own view.
pub trait ViewPolicy {
    /// Short name for tables and traces.
    fn name(&self) -> String;
    /// The heading index in 0..8 of the leader whose view is `view`.
    fn heading_from_view(&mut self, view: &LeaderView, rng: &mut Rng) -> usize;
    /// The values the policy gave each heading at its last decision, if it scores headings.
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        None
    }
}

/// A [`ViewPolicy`] as a [`Policy`] of whole states: each leader's view is built first, and the
/// view is all the policy is given.
#[derive(Debug, Clone)]
pub struct Decentralised<P> {
    /// The policy of views.
    pub policy: P,
    p: HerdingParams,
}

impl<P: ViewPolicy> Decentralised<P> {
    /// `policy` for every leader of the world `p`, each on its own view.
    pub fn new(policy: P, p: HerdingParams) -> Self {
        Self { policy, p }
    }
}

impl<P: ViewPolicy> Policy for Decentralised<P> {
    fn name(&self) -> String {
        self.policy.name()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize {
        let view = leader_view(s, leader, &self.p);
        self.policy.heading_from_view(&view, rng)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        self.policy.last_values()
    }
}

/// Greedy on the team network, from a view.
#[derive(Debug, Clone)]
pub struct TeamGreedy {
    net: TeamNet,
    p: HerdingParams,
    last: [f64; HEADINGS],
}

impl TeamGreedy {
    /// Greedy on `net` in the world `p`.
    pub fn new(net: TeamNet, p: HerdingParams) -> Self {
        Self { net, p, last: [0.0; HEADINGS] }
    }
}

impl ViewPolicy for TeamGreedy {
    fn name(&self) -> String {
        "team".into()
    }
    fn heading_from_view(&mut self, view: &LeaderView, _rng: &mut Rng) -> usize {
        self.last = self.net.view_values(view, &self.p);
        argmax(&self.last)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

/// A policy of whole states run on a leader's view ([`LeaderView::to_state`], the leader as
/// leader 0): `greedy` or `drive` restricted to what the leader sees. With no follower in sight
/// the leader heads for the arena's centre (from there delta reaches most of the arena).
#[derive(Debug, Clone)]
pub struct InView<P> {
    /// The policy of states.
    pub policy: P,
    p: HerdingParams,
}

impl<P: Policy> InView<P> {
    /// `policy` on the views of the world `p`.
    pub fn new(policy: P, p: HerdingParams) -> Self {
        Self { policy, p }
    }
}

impl<P: Policy> ViewPolicy for InView<P> {
    fn name(&self) -> String {
        format!("{}@view", self.policy.name())
    }
    fn heading_from_view(&mut self, view: &LeaderView, rng: &mut Rng) -> usize {
        if view.followers.is_empty() {
            let c = [0.5 * self.p.width, 0.5 * self.p.height];
            return heading_towards([c[0] - view.me[0], c[1] - view.me[1]]);
        }
        self.policy.heading(&view.to_state(), 0, rng)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        self.policy.last_values()
    }
}

/// A coordinated hand-made baseline with full sight: the followers are sorted by their angle
/// around the anchor and cut into as many contiguous groups (of sizes as equal as can be) as
/// there are leaders; the leaders, sorted by their own angle around the anchor, take the groups
/// in the same order, and each drives its group as [`Drive`] drives the whole flock.
#[derive(Debug, Clone)]
pub struct Split {
    drive: Drive,
    p: HerdingParams,
}

impl Split {
    /// The baseline for the world `p`.
    pub fn new(p: HerdingParams) -> Self {
        Self { drive: Drive::new(p.clone()), p }
    }

    /// The followers (indices) of leader `leader`'s group in `s`.
    pub fn group(&self, s: &ArenaState, leader: usize) -> Vec<usize> {
        let a = self.p.anchor;
        let angle = |q: Vec2| (q[1] - a[1]).atan2(q[0] - a[0]);
        let mut fs: Vec<usize> = (0..s.followers.len()).collect();
        fs.sort_by(|&i, &j| angle(s.followers[i]).total_cmp(&angle(s.followers[j])).then(i.cmp(&j)));
        let mut ls: Vec<usize> = (0..s.leaders.len()).collect();
        ls.sort_by(|&i, &j| angle(s.leaders[i]).total_cmp(&angle(s.leaders[j])).then(i.cmp(&j)));
        let rank = ls.iter().position(|&i| i == leader).unwrap_or(0);
        let (nf, nl) = (fs.len(), ls.len().max(1));
        let (from, to) = (rank * nf / nl, (rank + 1) * nf / nl);
        fs[from..to].to_vec()
    }
}

impl Policy for Split {
    fn name(&self) -> String {
        "split".into()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize {
        let group = self.group(s, leader);
        if group.is_empty() {
            // more leaders than followers: this one drives the whole flock
            return self.drive.heading(s, leader, rng);
        }
        let mine = ArenaState { leaders: vec![s.leaders[leader]], followers: group.iter().map(|&i| s.followers[i]).collect() };
        self.drive.heading(&mine, 0, rng)
    }
}

/// The reward the team shares, the same for every leader: the learner's shaped reward
/// ([`crate::dqn::shaped_reward`]) over all followers, seen or not.
pub fn team_reward(before: &ArenaState, after: &ArenaState, h: &HerdingParams, t: &crate::params::TrainParams) -> f64 {
    crate::dqn::shaped_reward(before, after, h, t)
}

/// The policy of `spec` with every leader deciding from its own view only: the view is built
/// first ([`leader_view`]) and it is all the policy is given ([`Decentralised`]). A team
/// Q-network acts on the view as it is ([`TeamGreedy`], an empty view included); any other
/// policy of whole states acts on the view as a state of its own, and heads for the arena's
/// centre while it sees no follower ([`InView`]). A Q-network of another kind needs every
/// follower and is refused.
pub fn decentralised(spec: &crate::policy::PolicySpec, p: &HerdingParams) -> Result<Box<dyn Policy + Send>, String> {
    use crate::policy::PolicySpec;
    match spec {
        // already a leader's view, inside
        PolicySpec::GreedyView | PolicySpec::DriveView => spec.build(p),
        PolicySpec::QFile(path) => {
            let model = crate::qnet::QModel::load(path).map_err(|e| e.to_string())?;
            match model.net {
                crate::qnet::QFunction::Team(net) => Ok(Box::new(Decentralised::new(TeamGreedy::new(net, p.clone()), p.clone()))),
                other => Err(format!(
                    "{}: a Q-network of kind {:?} acts on every follower; a leader that sees only what is within delta needs a team network (network = \"team\")",
                    path.display(),
                    other.layout().network
                )),
            }
        }
        _ => Ok(Box::new(Decentralised::new(InView::new(spec.build(p)?, p.clone()), p.clone()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::OneStep;

    fn team(leaders: usize, followers: usize) -> HerdingParams {
        HerdingParams { leaders, followers, ..Default::default() }
    }

    #[test]
    fn a_view_holds_what_is_within_delta_only() {
        let p = team(3, 4);
        let s = ArenaState {
            leaders: vec![[1.0, 1.0], [2.4, 1.0], [2.6, 1.0]],
            followers: vec![[1.0, 2.0], [2.5, 1.0], [2.6, 1.9], [0.0, 0.0]],
        };
        let v = leader_view(&s, 0, &p);
        assert_eq!(v.me, [1.0, 1.0]);
        // (2.5, 1) is exactly delta away: inside, as eq. 7 counts it
        assert_eq!(v.followers, vec![[1.0, 2.0], [2.5, 1.0], [0.0, 0.0]]);
        assert_eq!(v.leaders, vec![[2.4, 1.0]]);
        let v = leader_view(&s, 2, &p);
        assert_eq!(v.leaders, vec![[2.4, 1.0]]);
        assert_eq!(v.followers, vec![[2.5, 1.0], [2.6, 1.9]]);
        let st = v.to_state();
        assert_eq!(st.leaders, vec![[2.6, 1.0], [2.4, 1.0]]);
        assert_eq!(leader_view(&st, 0, &p), v, "the view of a view is itself");
    }

    #[test]
    fn a_view_with_nothing_in_sight() {
        let p = team(2, 2);
        let s = ArenaState { leaders: vec![[0.1, 0.1], [2.9, 1.9]], followers: vec![[2.9, 0.1], [0.1, 1.95]] };
        let v = leader_view(&s, 0, &p);
        assert!(v.followers.is_empty() && v.leaders.is_empty());
        let mut rng = Rng::new(1);
        let net = TeamNet::random(8, 16, &mut rng);
        let q = net.view_values(&v, &p);
        assert!(q.iter().all(|x| x.is_finite()), "{q:?}");
        // the batched pass takes empty sets too, and agrees with the single one
        let mut views = TeamViews::default();
        views.push(&s, 0, &p, Frame::of(&p));
        views.push(&s, 1, &p, Frame::of(&p));
        assert_eq!((views.follower_start.clone(), views.leader_start.clone()), (vec![0, 0, 0], vec![0, 0, 0]));
        let mut act = TeamActivations::default();
        net.forward(&views, &mut act);
        for (k, qk) in q.iter().enumerate() {
            assert!((act.q[k] as f64 - qk).abs() < 1e-5);
        }
        // the baselines restricted to the view head for the centre
        let mut g = InView::new(OneStep::new(p.clone()), p.clone());
        assert_eq!(g.heading_from_view(&v, &mut rng), 1);
        let mut t = TeamGreedy::new(net, p.clone());
        assert!(t.heading_from_view(&v, &mut rng) < HEADINGS);
    }

    /// The command and the input of a leader do not change when a follower outside its delta
    /// moves, and change when one inside does.
    #[test]
    fn a_leader_ignores_what_it_cannot_see() {
        let p = team(2, 6);
        let mut rng = Rng::new(7);
        let net = TeamNet::random(16, 32, &mut rng);
        let s = ArenaState {
            leaders: vec![[2.0, 1.2], [0.6, 0.4]],
            followers: vec![[1.5, 1.0], [1.8, 0.7], [2.4, 1.5], [0.2, 0.3], [0.1, 1.9], [1.0, 0.9]],
        };
        let v0 = leader_view(&s, 0, &p);
        let q0 = net.heading_values(&s, 0, &p);
        let k0 = argmax(&q0);
        let mut pol = Decentralised::new(TeamGreedy::new(net.clone(), p.clone()), p.clone());
        assert_eq!(pol.heading(&s, 0, &mut rng), k0);
        // follower 3 at (0.2, 0.3) is 2.0 m from leader 0: moving it anywhere outside delta
        // changes nothing for leader 0 (it is in leader 1's view, whose values do change)
        let q1_before = net.heading_values(&s, 1, &p);
        for to in [[0.0, 0.0], [0.3, 1.9], [0.45, 0.1]] {
            let mut t = s.clone();
            t.followers[3] = to;
            assert!(!within_delta(t.leaders[0], to, &p));
            assert_eq!(leader_view(&t, 0, &p), v0);
            assert_eq!(net.heading_values(&t, 0, &p), q0);
            assert_eq!(pol.heading(&t, 0, &mut rng), k0);
            assert_ne!(net.heading_values(&t, 1, &p), q1_before);
        }
        // the other leader moving within its own part of the arena, unseen, changes nothing
        let mut t = s.clone();
        t.leaders[1] = [0.3, 0.3];
        assert_eq!(net.heading_values(&t, 0, &p), q0);
        // a follower inside delta moving changes the view and the values, and the heading
        let mut changed_heading = false;
        for to in [[1.9, 1.1], [2.1, 1.3], [1.2, 1.4], [2.5, 0.5], [2.0, 0.2], [1.6, 1.9]] {
            let mut t = s.clone();
            t.followers[0] = to;
            assert!(within_delta(t.leaders[0], to, &p));
            assert_ne!(leader_view(&t, 0, &p), v0);
            assert_ne!(net.heading_values(&t, 0, &p), q0);
            changed_heading |= pol.heading(&t, 0, &mut rng) != k0;
        }
        assert!(changed_heading, "no move of a visible follower changed the heading");
        // and the restricted baseline likewise
        let mut g = Decentralised::new(InView::new(OneStep::new(p.clone()), p.clone()), p.clone());
        let k = g.heading(&s, 0, &mut rng);
        let vals = g.last_values();
        let mut t = s.clone();
        t.followers[3] = [0.0, 0.0];
        assert_eq!((g.heading(&t, 0, &mut rng), g.last_values()), (k, vals));
    }

    #[test]
    fn values_depend_neither_on_order_nor_on_the_source_of_the_view() {
        let p = HerdingParams {
            leaders: 4,
            followers: 12,
            follower_start: crate::params::Region { min: [0.5, 0.3], max: [2.5, 1.7] },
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

    #[test]
    fn the_team_baselines_are_policy_specs() {
        use crate::policy::PolicySpec;
        let p = team(2, 10);
        let s = ArenaState::random(&p, &mut Rng::new(4));
        for name in ["split", "greedy-view", "drive-view"] {
            let spec: PolicySpec = name.parse().unwrap();
            assert_eq!(spec.to_string(), name);
            let mut pol = spec.build(&p).unwrap();
            assert!(pol.heading(&s, 1, &mut Rng::new(0)) < HEADINGS);
        }
        // greedy on each view is greedy of the view as a state of its own
        let mut pol = PolicySpec::GreedyView.build(&p).unwrap();
        let v = leader_view(&s, 1, &p);
        assert_eq!(pol.heading(&s, 1, &mut Rng::new(0)), OneStep::new(p.clone()).heading(&v.to_state(), 0, &mut Rng::new(0)));
    }

    #[test]
    fn split_gives_every_follower_to_one_leader() {
        let p = team(3, 10);
        let mut rng = Rng::new(2);
        let s = ArenaState::random(&p, &mut rng);
        let split = Split::new(p.clone());
        let mut all: Vec<usize> = (0..3).flat_map(|l| split.group(&s, l)).collect();
        all.sort();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert!((0..3).all(|l| (3..=4).contains(&split.group(&s, l).len())));
    }
}
