//! The learner's Q-network: a leader-centric, permutation-invariant encoder of what a leader
//! sees and one value per heading.
//!
//! Each follower becomes [`FOLLOWER_FEATURES`] numbers relative to the leader and the anchor;
//! one shared ReLU layer embeds every follower, the embeddings are pooled by mean and by max
//! (so the value does not depend on the followers' order or number), the pooled vector and
//! [`GLOBAL_FEATURES`] numbers about the leader go through a ReLU layer to eight outputs, one
//! per heading. The arena is mirrored first so that the anchor lies in its lower-left quarter;
//! the headings are mirrored back ([`Frame`]): a network trained for one corner herds to all four.
//!
//! Minibatches are matrix products: `matrixmultiply`'s f32 GEMM and plain loops, or where the
//! CPU has AVX-512 the kernels of `kernels/setnet.rs`, which give the same bits (the same
//! operations in the same order per element) several times faster; a single decision is a few
//! thousand multiply-adds in plain loops.
//!
//! ```
//! use agents::setnet::SetNet;
//! use agents::model::ArenaState;
//! use agents::params::HerdingParams;
//! use agents::rng::Rng;
//! let p = HerdingParams::default();
//! let net = SetNet::random(32, 64, &mut Rng::new(1));
//! let s = ArenaState { leaders: vec![[2.8, 1.8]], followers: vec![[1.5, 1.0], [1.2, 0.7]] };
//! let q = net.heading_values(&s, 0, &p);
//! let mut t = s.clone();
//! t.followers.reverse();
//! assert_eq!(q, net.heading_values(&t, 0, &p)); // the followers' order does not matter
//! ```

use crate::kernels::setnet::{self as kernels, Finish, Init, Strided};
use crate::model::{ArenaState, Vec2, HEADINGS};
use crate::params::HerdingParams;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Numbers per follower: f - l (2), |f - l|, f - anchor (2), |f - anchor|, within delta of the
/// leader (0/1), outside the success radius (0/1); all in the mirrored frame.
pub const FOLLOWER_FEATURES: usize = 8;
/// Numbers about the leader: l - anchor (2), |l - anchor|, its distances to the four walls,
/// the anchor's distances to its two nearest walls.
pub const GLOBAL_FEATURES: usize = 9;

// the kernels are specialised for these widths
const _: () = assert!(FOLLOWER_FEATURES == kernels::FEATURES && HEADINGS == kernels::OUTPUTS);

/// The mirroring that brings the anchor into the arena's lower-left quarter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    flip_x: bool,
    flip_y: bool,
    width: f64,
    height: f64,
}

impl Frame {
    /// The frame of the world `p`.
    pub fn of(p: &HerdingParams) -> Self {
        Self { flip_x: p.anchor[0] > 0.5 * p.width, flip_y: p.anchor[1] > 0.5 * p.height, width: p.width, height: p.height }
    }

    /// A point in the mirrored frame (the map is its own inverse).
    pub fn point(&self, q: Vec2) -> Vec2 {
        [if self.flip_x { self.width - q[0] } else { q[0] }, if self.flip_y { self.height - q[1] } else { q[1] }]
    }

    /// Heading `k` in the other frame (its own inverse): a flip of x maps phi to pi - phi, a
    /// flip of y maps phi to -phi.
    pub fn heading(&self, k: usize) -> usize {
        let mut k = k % HEADINGS;
        if self.flip_x {
            k = (HEADINGS + 4 - k) % HEADINGS;
        }
        if self.flip_y {
            k = (HEADINGS - k) % HEADINGS;
        }
        k
    }
}

fn norm(v: Vec2) -> f64 {
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

/// Writes leader `leader`'s view of `s` into `followers` (F rows of [`FOLLOWER_FEATURES`]) and
/// `global` ([`GLOBAL_FEATURES`]).
pub fn encode(s: &ArenaState, leader: usize, p: &HerdingParams, followers: &mut [f32], global: &mut [f32]) {
    encode_points(s.followers.iter().copied(), s.leaders[leader], p, Frame::of(p), followers, global);
}

/// [`encode`] of the leader at `leader` and the followers at `points`, `frame` being
/// `Frame::of(p)`.
fn encode_points(
    points: impl Iterator<Item = Vec2>,
    leader: Vec2,
    p: &HerdingParams,
    frame: Frame,
    followers: &mut [f32],
    global: &mut [f32],
) {
    let a = frame.point(p.anchor);
    let l = frame.point(leader);
    for (f, row) in points.zip(followers.chunks_exact_mut(FOLLOWER_FEATURES)) {
        let f = frame.point(f);
        let d = [f[0] - l[0], f[1] - l[1]];
        let g = [f[0] - a[0], f[1] - a[1]];
        let (dn, gn) = (norm(d), norm(g));
        let inside = if dn <= p.delta { 1.0 } else { 0.0 };
        let out = if gn > p.success_radius { 1.0 } else { 0.0 };
        for (x, v) in row.iter_mut().zip([d[0], d[1], dn, g[0], g[1], gn, inside, out]) {
            *x = v as f32;
        }
    }
    let la = [l[0] - a[0], l[1] - a[1]];
    let values = [la[0], la[1], norm(la), l[0], p.width - l[0], l[1], p.height - l[1], a[0], a[1]];
    for (x, v) in global.iter_mut().zip(values) {
        *x = v as f32;
    }
}

/// A batch of encoded views: `n` views of `followers` followers each.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Views {
    /// Views in the batch.
    pub n: usize,
    /// Followers per view.
    pub followers: usize,
    /// n x F x [`FOLLOWER_FEATURES`], row-major.
    pub follower_rows: Vec<f32>,
    /// n x [`GLOBAL_FEATURES`], row-major.
    pub global_rows: Vec<f32>,
}

impl Views {
    /// An empty batch for views of `followers` followers.
    pub fn new(followers: usize) -> Self {
        Self { n: 0, followers, follower_rows: vec![], global_rows: vec![] }
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.n = 0;
        self.follower_rows.clear();
        self.global_rows.clear();
    }

    /// Appends leader `leader`'s view of `s`.
    pub fn push(&mut self, s: &ArenaState, leader: usize, p: &HerdingParams) {
        debug_assert_eq!(s.followers.len(), self.followers);
        let (fo, go) = (self.follower_rows.len(), self.global_rows.len());
        self.follower_rows.resize(fo + self.followers * FOLLOWER_FEATURES, 0.0);
        self.global_rows.resize(go + GLOBAL_FEATURES, 0.0);
        encode(s, leader, p, &mut self.follower_rows[fo..], &mut self.global_rows[go..]);
        self.n += 1;
    }

    /// Appends leader `leader`'s view of the raw state `raw` (followers then leaders, x and y,
    /// as the learner's replay keeps them), `frame` being `Frame::of(p)`: the same numbers as
    /// [`Views::push`] of that state, without building it.
    pub fn push_raw(&mut self, raw: &[f32], leader: usize, p: &HerdingParams, frame: Frame) {
        let point = |c: &[f32]| [c[0] as f64, c[1] as f64];
        let (followers, leaders) = raw.split_at(2 * self.followers);
        let (fo, go) = (self.follower_rows.len(), self.global_rows.len());
        self.follower_rows.resize(fo + self.followers * FOLLOWER_FEATURES, 0.0);
        self.global_rows.resize(go + GLOBAL_FEATURES, 0.0);
        let points = followers.chunks_exact(2).map(point);
        encode_points(points, point(&leaders[2 * leader..]), p, frame, &mut self.follower_rows[fo..], &mut self.global_rows[go..]);
        self.n += 1;
    }
}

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
    /// Scratch space of the kernels' output layer: the hidden rows in pairs, W_o doubled.
    pairs: Vec<f32>,
    wo_pairs: Vec<f32>,
}

/// C (m x n) = beta C + A B with A m x k and B k x n, each given with its row and column strides.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_strides: (usize, usize),
    b: &[f32],
    b_strides: (usize, usize),
    beta: f32,
    c: &mut [f32],
) {
    let last =
        |rows: usize, cols: usize, (rs, cs): (usize, usize)| if rows == 0 || cols == 0 { 0 } else { (rows - 1) * rs + (cols - 1) * cs + 1 };
    assert!(a.len() >= last(m, k, a_strides) && b.len() >= last(k, n, b_strides) && c.len() >= m * n, "gemm operands too short");
    // SAFETY: the assertion above checks that every element the strides address lies inside
    // the three slices; `c` does not alias `a` or `b` (it is borrowed mutably).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            a_strides.0 as isize,
            a_strides.1 as isize,
            b.as_ptr(),
            b_strides.0 as isize,
            b_strides.1 as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// Fills each of `rows` rows of `out` (width `bias.len()`) with `bias`.
pub(crate) fn fill_rows(out: &mut Vec<f32>, rows: usize, bias: &[f32]) {
    out.clear();
    for _ in 0..rows {
        out.extend_from_slice(bias);
    }
}

pub(crate) fn relu(v: &mut [f32]) {
    for x in v {
        *x = x.max(0.0);
    }
}

/// Adds the column sums of `m` (rows of width `g.len()`) to `g`.
pub(crate) fn column_sums(m: &[f32], g: &mut [f32]) {
    for row in m.chunks_exact(g.len()) {
        for (gi, x) in g.iter_mut().zip(row) {
            *gi += x;
        }
    }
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
        let mut params = vec![0.0f32; o.end];
        let mut fill = |from: usize, to: usize, fan_in: usize, gain: f64| {
            let s = gain * (2.0 / fan_in as f64).sqrt();
            for x in &mut params[from..to] {
                *x = (s * rng.normal()) as f32;
            }
        };
        fill(o.we, o.be, FOLLOWER_FEATURES, 1.0);
        fill(o.wh, o.bh, 2 * embed + GLOBAL_FEATURES, 1.0);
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

    /// Floating-point operations (a multiply-add is two) of one forward pass over one view of
    /// `followers` followers.
    pub fn forward_flops(&self, followers: usize) -> f64 {
        let (e, h) = (self.embed as f64, self.hidden as f64);
        2.0 * (followers as f64 * FOLLOWER_FEATURES as f64 * e + (2.0 * e + GLOBAL_FEATURES as f64) * h + h * HEADINGS as f64)
    }

    /// Floating-point operations per sample of one training update of the learner
    /// ([`crate::dqn`]): three forward passes (online and target network at the bootstrap
    /// state, online at the state) and one backward pass (the weight gradients of every layer,
    /// the input gradients of all but the first).
    pub fn update_flops(&self, followers: usize) -> f64 {
        let first = 2.0 * followers as f64 * FOLLOWER_FEATURES as f64 * self.embed as f64;
        3.0 * self.forward_flops(followers) + 2.0 * self.forward_flops(followers) - first
    }

    fn pooled_width(&self) -> usize {
        2 * self.embed + GLOBAL_FEATURES
    }

    /// The eight outputs for one encoded view, in the mirrored frame (plain loops: no batch).
    pub fn forward_one(&self, followers: &[f32], global: &[f32]) -> [f32; HEADINGS] {
        let (e, h, o) = (self.embed, self.hidden, self.offsets());
        let p = &self.params;
        let nf = followers.len() / FOLLOWER_FEATURES;
        let mut pooled = vec![0.0f32; self.pooled_width()];
        let mut z = vec![0.0f32; e];
        for (j, row) in followers.chunks_exact(FOLLOWER_FEATURES).enumerate() {
            z.copy_from_slice(&p[o.be..o.be + e]);
            for (i, &x) in row.iter().enumerate() {
                for (zk, w) in z.iter_mut().zip(&p[o.we + i * e..o.we + (i + 1) * e]) {
                    *zk += x * w;
                }
            }
            for (k, &zk) in z.iter().enumerate() {
                let a = zk.max(0.0);
                pooled[k] += a;
                if j == 0 || a > pooled[e + k] {
                    pooled[e + k] = a;
                }
            }
        }
        let inv = 1.0 / nf.max(1) as f32;
        for x in &mut pooled[..e] {
            *x *= inv;
        }
        pooled[2 * e..].copy_from_slice(global);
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

    /// Q of each heading of leader `leader` in `s`, in the world's heading order.
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams) -> [f64; HEADINGS] {
        let mut followers = vec![0.0f32; s.followers.len() * FOLLOWER_FEATURES];
        let mut global = [0.0f32; GLOBAL_FEATURES];
        encode(s, leader, p, &mut followers, &mut global);
        let q = self.forward_one(&followers, &global);
        let frame = Frame::of(p);
        std::array::from_fn(|k| q[frame.heading(k)] as f64)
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
        let (e, h, o, w) = (self.embed, self.hidden, self.offsets(), self.pooled_width());
        let p = &self.params;
        let (n, nf) = (v.n, v.followers);
        let rows = n * nf;
        act.embedded.resize(rows * e, 0.0);
        act.pooled.resize(n * w, 0.0);
        let inv = 1.0 / nf.max(1) as f32;
        kernels::embed_pool(n, nf, &v.follower_rows, &p[o.we..o.be], &p[o.be..o.wh], inv, &mut act.embedded, &mut act.pooled, w);
        for (out, global) in act.pooled.chunks_exact_mut(w).zip(v.global_rows.chunks_exact(GLOBAL_FEATURES)) {
            out[2 * e..].copy_from_slice(global);
        }
        act.hidden.resize(n * h, 0.0);
        let pooled = Strided { data: &act.pooled, rs: w, cs: 1 };
        kernels::gemm(n, w, h, pooled, &p[o.wh..o.bh], h, &mut act.hidden, h, Init::Bias(&p[o.bh..o.wo]), Finish::Relu);
        act.q.resize(n * HEADINGS, 0.0);
        kernels::output_layer(n, h, &act.hidden, &p[o.wo..o.bo], &p[o.bo..o.end], &mut act.q, &mut act.pairs, &mut act.wo_pairs);
    }

    /// [`SetNet::forward`] on `matrixmultiply::sgemm` and scalar loops: the reference.
    fn forward_sgemm(&self, v: &Views, act: &mut Activations) {
        let (e, h, o, w) = (self.embed, self.hidden, self.offsets(), self.pooled_width());
        let p = &self.params;
        let (n, nf) = (v.n, v.followers);
        let rows = n * nf;
        fill_rows(&mut act.embedded, rows, &p[o.be..o.wh]);
        gemm(rows, FOLLOWER_FEATURES, e, &v.follower_rows, (FOLLOWER_FEATURES, 1), &p[o.we..o.be], (e, 1), 1.0, &mut act.embedded);
        relu(&mut act.embedded);
        act.pooled.clear();
        act.pooled.resize(n * w, 0.0);
        let inv = 1.0 / nf.max(1) as f32;
        for (b, (out, global)) in act.pooled.chunks_exact_mut(w).zip(v.global_rows.chunks_exact(GLOBAL_FEATURES)).enumerate() {
            let rows = &act.embedded[b * nf * e..(b + 1) * nf * e];
            let (mean, rest) = out.split_at_mut(e);
            let (max, glob) = rest.split_at_mut(e);
            for row in rows.chunks_exact(e) {
                for ((m, x), r) in mean.iter_mut().zip(max.iter_mut()).zip(row) {
                    *m += r;
                    *x = x.max(*r); // embeddings are >= 0: a max from 0 is the max
                }
            }
            for m in mean.iter_mut() {
                *m *= inv;
            }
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
    pub fn backward(&self, v: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        if self.kernels_for(v) {
            self.backward_kernels(v, act, dq, grad, scratch);
        } else {
            self.backward_sgemm(v, act, dq, grad, scratch);
        }
    }

    /// [`SetNet::backward`] on [`kernels`].
    fn backward_kernels(&self, v: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        let (e, h, o, w) = (self.embed, self.hidden, self.offsets(), self.pooled_width());
        let p = &self.params;
        let (n, nf) = (v.n, v.followers);
        let rows = n * nf;
        grad[o.end..].fill(0.0);
        // output layer
        kernels::output_gradient(n, h, &act.hidden, dq, &mut grad[o.wo..o.bo]);
        kernels::column_sums(dq, &mut grad[o.bo..o.end]);
        scratch.wo_t.resize(HEADINGS * h, 0.0);
        kernels::transpose(h, HEADINGS, &p[o.wo..o.bo], HEADINGS, &mut scratch.wo_t, h);
        scratch.d_hidden.resize(n * h, 0.0);
        let mask = Finish::ZeroWhereNotPositive(&act.hidden, h);
        kernels::gemm(
            n,
            HEADINGS,
            h,
            Strided { data: dq, rs: HEADINGS, cs: 1 },
            &scratch.wo_t,
            h,
            &mut scratch.d_hidden,
            h,
            Init::Zero,
            mask,
        );
        // pooled layer
        let pooled_t = Strided { data: &act.pooled, rs: 1, cs: w };
        kernels::gemm(w, n, h, pooled_t, &scratch.d_hidden, h, &mut grad[o.wh..o.bh], h, Init::Zero, Finish::Keep);
        kernels::column_sums(&scratch.d_hidden, &mut grad[o.bh..o.wo]);
        // the gradient of the pooled mean and max only (not of the globals)
        let pw = 2 * e;
        scratch.wh_t.resize(h * pw, 0.0);
        kernels::transpose(pw, h, &p[o.wh..o.bh], h, &mut scratch.wh_t, pw);
        scratch.d_pooled.resize(n * pw, 0.0);
        let d_hidden = Strided { data: &scratch.d_hidden, rs: h, cs: 1 };
        kernels::gemm(n, h, pw, d_hidden, &scratch.wh_t, pw, &mut scratch.d_pooled, pw, Init::Zero, Finish::Keep);
        // through the pooling to every follower's embedding
        scratch.d_embedded.resize(rows * e, 0.0);
        let inv = 1.0 / nf.max(1) as f32;
        kernels::pool_backward(n, nf, e, &act.embedded, &scratch.d_pooled, pw, inv, &mut scratch.d_embedded);
        let x_t = Strided { data: &v.follower_rows, rs: 1, cs: FOLLOWER_FEATURES };
        kernels::gemm(FOLLOWER_FEATURES, rows, e, x_t, &scratch.d_embedded, e, &mut grad[o.we..o.be], e, Init::Zero, Finish::Keep);
        kernels::column_sums(&scratch.d_embedded, &mut grad[o.be..o.wh]);
    }

    /// [`SetNet::backward`] on `matrixmultiply::sgemm` and scalar loops: the reference.
    fn backward_sgemm(&self, v: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        let (e, h, o, w) = (self.embed, self.hidden, self.offsets(), self.pooled_width());
        let p = &self.params;
        let (n, nf) = (v.n, v.followers);
        let rows = n * nf;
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
        // through the pooling to every follower's embedding: the mean's share to all, the max's
        // to the first follower that holds it (as the forward pass of one view takes it)
        scratch.d_embedded.clear();
        scratch.d_embedded.resize(rows * e, 0.0);
        let inv = 1.0 / nf.max(1) as f32;
        let block = nf.max(1) * e;
        for ((dp, a), d) in
            scratch.d_pooled.chunks_exact(w).zip(act.embedded.chunks_exact(block)).zip(scratch.d_embedded.chunks_exact_mut(block))
        {
            for (ar, dr) in a.chunks_exact(e).zip(d.chunks_exact_mut(e)) {
                for ((x, g), dm) in ar.iter().zip(dr.iter_mut()).zip(&dp[..e]) {
                    *g = if *x > 0.0 { dm * inv } else { 0.0 };
                }
            }
            for k in 0..e {
                let mut best = 0;
                for j in 1..nf {
                    if a[j * e + k] > a[best * e + k] {
                        best = j;
                    }
                }
                if a[best * e + k] > 0.0 {
                    d[best * e + k] += dp[e + k];
                }
            }
        }
        gemm(FOLLOWER_FEATURES, rows, e, &v.follower_rows, (1, FOLLOWER_FEATURES), &scratch.d_embedded, (e, 1), 0.0, &mut grad[o.we..o.be]);
        column_sums(&scratch.d_embedded, &mut grad[o.be..o.wh]);
    }
}

/// Buffers of the backward pass, kept between calls.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    d_hidden: Vec<f32>,
    d_pooled: Vec<f32>,
    d_embedded: Vec<f32>,
    /// W_o transposed (8 x hidden), for the kernels.
    wo_t: Vec<f32>,
    /// The pooled mean's and max's rows of W_h transposed (hidden x 2 embed), for the kernels.
    wh_t: Vec<f32>,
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

    fn random_state(p: &HerdingParams, rng: &mut Rng) -> ArenaState {
        ArenaState::random(p, rng)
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

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|x| x.to_bits()).collect()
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

    /// A view pushed from the replay's raw f32 state is the view of that state.
    #[test]
    fn raw_views_are_the_views_of_their_states() {
        let mut rng = Rng::new(4);
        for anchor in [[0.0, 0.0], [3.0, 0.0], [0.0, 2.0], [3.0, 2.0]] {
            for followers in [1, 5, 8, 11] {
                // followers over the whole arena: inside and outside delta and the success radius
                let region = crate::params::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
                let p = HerdingParams { followers, leaders: 3, anchor, follower_start: region, ..Default::default() };
                let (mut a, mut b) = (Views::new(followers), Views::new(followers));
                for leader in 0..3 {
                    let mut raw = vec![];
                    random_state(&p, &mut rng).write_input(&mut raw);
                    let raw: Vec<f32> = raw.iter().map(|&x| x as f32).collect();
                    let point = |c: &[f32]| [c[0] as f64, c[1] as f64];
                    let (f, l) = raw.split_at(2 * followers);
                    let s = ArenaState { followers: f.chunks(2).map(point).collect(), leaders: l.chunks(2).map(point).collect() };
                    a.push(&s, leader, &p);
                    b.push_raw(&raw, leader, &p, Frame::of(&p));
                }
                assert_eq!((bits(&a.follower_rows), bits(&a.global_rows), a.n), (bits(&b.follower_rows), bits(&b.global_rows), b.n));
                let flags: Vec<f32> = a.follower_rows.iter().skip(6).step_by(FOLLOWER_FEATURES).copied().collect();
                assert!(followers < 5 || (flags.contains(&0.0) && flags.contains(&1.0)), "{flags:?}");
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
