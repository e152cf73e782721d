//! The Q-network of the paper: 2F+2L inputs, one hidden layer of tanh units, one linear output;
//! forward, backward, SGD and Adam; [`QFunction`], either it or the learner's [`SetNet`]; and a
//! small self-describing, checksummed JSON file.
//!
//! ```
//! use agents::qnet::QNet;
//! use agents::rng::Rng;
//! let net = QNet::random(12, 10, &mut Rng::new(1));
//! let q = net.forward(&[0.5; 12]);
//! assert!(q.is_finite());
//! ```

use crate::kernels::mlp32::Mlp32Batch;
use crate::model::{self, ArenaState, HEADINGS};
use crate::params::{HerdingParams, NetworkKind, OptimiserKind, TrainParams};
use crate::rng::Rng;
use crate::setnet::{SetNet, FOLLOWER_FEATURES};
use crate::team::{LeaderView, TeamNet, TEAM_FOLLOWER_FEATURES};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// The file format tag of a saved network.
pub const FORMAT: &str = "swarm-qnet";
/// The version of that format.
pub const FORMAT_VERSION: u32 = 1;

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
        s.write_input(input);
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

    fn params_mut(&mut self) -> [&mut [f64]; 4] {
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
    fn slices(&self) -> [&[f64]; 4] {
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

/// A Q-function of either architecture: the paper's network evaluated at each candidate leader
/// position (eq. 5), or the learner's set network with one output per heading.
#[derive(Debug, Clone, PartialEq)]
pub enum QFunction {
    /// The paper's 2F+2L-hidden-1 network.
    Paper(QNet),
    /// The permutation-invariant, leader-centric network ([`crate::setnet`]).
    Sets(SetNet),
    /// The team network: each leader on its own view ([`crate::team`]).
    Team(TeamNet),
}

/// What it takes to rebuild a [`QFunction`] from its flat parameters (the weights message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    /// The architecture.
    pub network: NetworkKind,
    /// Inputs: 2F + 2L for the paper's network, numbers per follower for the set and team networks.
    pub inputs: usize,
    /// Hidden units.
    pub hidden: usize,
    /// Units of the per-follower layer (set network; each per-robot layer of the team network;
    /// 0 for the paper's).
    pub embed: usize,
}

impl Layout {
    /// The layout that `t` trains for the world `h`.
    pub fn of(h: &HerdingParams, t: &TrainParams) -> Self {
        match t.network {
            NetworkKind::Paper => Self { network: NetworkKind::Paper, inputs: h.input_len(), hidden: t.hidden, embed: 0 },
            NetworkKind::Sets => Self { network: NetworkKind::Sets, inputs: FOLLOWER_FEATURES, hidden: t.hidden, embed: t.embed },
            NetworkKind::Team => Self { network: NetworkKind::Team, inputs: TEAM_FOLLOWER_FEATURES, hidden: t.hidden, embed: t.embed },
        }
    }
}

impl QFunction {
    /// Random initial weights of the layout `t` trains for `h`.
    pub fn random(h: &HerdingParams, t: &TrainParams, rng: &mut Rng) -> Self {
        match t.network {
            NetworkKind::Paper => Self::Paper(QNet::random(h.input_len(), t.hidden, rng)),
            NetworkKind::Sets => Self::Sets(SetNet::random(t.embed, t.hidden, rng)),
            NetworkKind::Team => Self::Team(TeamNet::random(t.embed, t.hidden, rng)),
        }
    }

    /// Its layout.
    pub fn layout(&self) -> Layout {
        match self {
            Self::Paper(n) => Layout { network: NetworkKind::Paper, inputs: n.inputs(), hidden: n.hidden(), embed: 0 },
            Self::Sets(n) => Layout { network: NetworkKind::Sets, inputs: FOLLOWER_FEATURES, hidden: n.hidden, embed: n.embed },
            Self::Team(n) => Layout { network: NetworkKind::Team, inputs: TEAM_FOLLOWER_FEATURES, hidden: n.hidden, embed: n.embed },
        }
    }

    /// Every parameter as f64 (the set network's f32 are exact in f64).
    pub fn flat(&self) -> Vec<f64> {
        match self {
            Self::Paper(n) => n.flat(),
            Self::Sets(n) => n.params.iter().map(|&x| x as f64).collect(),
            Self::Team(n) => n.params.iter().map(|&x| x as f64).collect(),
        }
    }

    /// The inverse of [`QFunction::flat`]; `None` when `v` does not fit `layout`.
    pub fn from_flat(layout: Layout, v: &[f64]) -> Option<Self> {
        match layout.network {
            NetworkKind::Paper => QNet::from_flat(layout.inputs, layout.hidden, v).map(Self::Paper),
            NetworkKind::Sets if layout.inputs == FOLLOWER_FEATURES => {
                // f32 parameters travel as f64: anything else is not a set network's
                if v.iter().any(|&x| x as f32 as f64 != x && x.is_finite()) {
                    return None;
                }
                SetNet::from_params(layout.embed, layout.hidden, v.iter().map(|&x| x as f32).collect()).map(Self::Sets)
            }
            NetworkKind::Sets => None,
            NetworkKind::Team if layout.inputs == TEAM_FOLLOWER_FEATURES => {
                if v.iter().any(|&x| x as f32 as f64 != x && x.is_finite()) {
                    return None;
                }
                TeamNet::from_params(layout.embed, layout.hidden, v.iter().map(|&x| x as f32).collect()).map(Self::Team)
            }
            NetworkKind::Team => None,
        }
    }

    /// Q of each heading of leader `leader` in `s` (the input `s` as the network sees it).
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams, buf: &mut Vec<f64>) -> [f64; HEADINGS] {
        match self {
            Self::Paper(n) => n.heading_values(s, leader, p, buf),
            Self::Sets(n) => n.heading_values(s, leader, p),
            Self::Team(n) => n.heading_values(s, leader, p),
        }
    }

    /// Q of each heading of the leader whose view is `view`: the team network's values; `None`
    /// for the other architectures, which need the whole state.
    pub fn view_values(&self, view: &LeaderView, p: &HerdingParams) -> Option<[f64; HEADINGS]> {
        match self {
            Self::Team(n) => Some(n.view_values(view, p)),
            Self::Paper(_) | Self::Sets(_) => None,
        }
    }

    /// Number of parameters.
    pub fn param_count(&self) -> usize {
        match self {
            Self::Paper(n) => n.param_count(),
            Self::Sets(n) => n.params.len(),
            Self::Team(n) => n.params.len(),
        }
    }
}

/// The JSON form of a saved network: the layout it expects, its parameters and their checksum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`].
    pub version: u32,
    /// The architecture (files without it are the paper's).
    #[serde(default = "paper_network")]
    pub network: NetworkKind,
    /// Followers F the input was laid out for (the set network takes any number).
    pub followers: usize,
    /// Leaders L the input was laid out for.
    pub leaders: usize,
    /// Inputs: 2F + 2L (paper), numbers per follower (sets, team).
    pub inputs: usize,
    /// Hidden units.
    pub hidden: usize,
    /// Units of the per-follower layer (sets).
    #[serde(default)]
    pub embed: usize,
    /// Followers were sorted by distance to the anchor in the input.
    #[serde(default)]
    pub sort_followers: bool,
    /// Parameters in [`QFunction::flat`] order.
    pub params: Vec<f64>,
    /// FNV-1a of the layout and the parameters' bits ([`QFile::digest`]), in hex; files
    /// written before it existed have none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

fn paper_network() -> NetworkKind {
    NetworkKind::Paper
}

/// FNV-1a, 64 bits: a checksum of bytes (not a defence against tampering).
pub fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

impl QFile {
    /// The checksum of what the file says: its layout numbers and its parameters' bits.
    pub fn digest(&self) -> String {
        let head =
            [self.followers, self.leaders, self.inputs, self.hidden, self.embed, self.sort_followers as usize, self.network as usize];
        let bytes = head.iter().flat_map(|v| (*v as u64).to_le_bytes()).chain(self.params.iter().flat_map(|v| v.to_bits().to_le_bytes()));
        format!("{:016x}", fnv1a(bytes))
    }
}

/// Why a Q-file could not be used.
#[derive(Debug)]
pub enum QFileError {
    /// The file could not be read or written.
    Io(String, std::io::Error),
    /// The file is not valid JSON of a Q-file.
    Parse(String, serde_json::Error),
    /// The file's contents do not match its checksum: it was damaged after it was written.
    Corrupted(String, String),
    /// The file is a Q-file, but for another layout or format, or its values are unusable.
    Layout(String, String),
}

impl fmt::Display for QFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "Q-file {p}: {e}"),
            Self::Parse(p, e) => write!(f, "Q-file {p} is not a swarm Q-network file: {e}"),
            Self::Corrupted(p, why) => write!(f, "Q-file {p} is corrupted: {why}"),
            Self::Layout(p, why) => write!(f, "Q-file {p}: {why}"),
        }
    }
}

impl std::error::Error for QFileError {}

/// A network with the layout it was trained for.
#[derive(Debug, Clone, PartialEq)]
pub struct QModel {
    /// The network.
    pub net: QFunction,
    /// Followers F of the layout.
    pub followers: usize,
    /// Leaders L of the layout.
    pub leaders: usize,
    /// Followers sorted by distance to the anchor in the input.
    pub sort_followers: bool,
}

impl QModel {
    /// The file form.
    pub fn to_file(&self) -> QFile {
        let layout = self.net.layout();
        let mut f = QFile {
            format: FORMAT.into(),
            version: FORMAT_VERSION,
            network: layout.network,
            followers: self.followers,
            leaders: self.leaders,
            inputs: layout.inputs,
            hidden: layout.hidden,
            embed: layout.embed,
            sort_followers: self.sort_followers,
            params: self.net.flat(),
            checksum: None,
        };
        f.checksum = Some(f.digest());
        f
    }

    /// Writes the JSON file.
    pub fn save(&self, path: &Path) -> Result<(), QFileError> {
        let name = path.display().to_string();
        let text = serde_json::to_string_pretty(&self.to_file()).map_err(|e| QFileError::Parse(name.clone(), e))?;
        crate::write_atomic(path, text.as_bytes()).map_err(|e| QFileError::Io(name, e))
    }

    /// Reads a JSON file, checking it describes itself consistently.
    pub fn load(path: &Path) -> Result<Self, QFileError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| QFileError::Io(name.clone(), e))?;
        let f: QFile = serde_json::from_str(&text).map_err(|e| QFileError::Parse(name.clone(), e))?;
        Self::from_file(&name, f)
    }

    /// Checks a parsed file and builds the model.
    pub fn from_file(name: &str, f: QFile) -> Result<Self, QFileError> {
        let layout = |why: String| QFileError::Layout(name.to_string(), why);
        if f.format != FORMAT || f.version != FORMAT_VERSION {
            return Err(layout(format!("format {:?} version {}, expected {FORMAT:?} version {FORMAT_VERSION}", f.format, f.version)));
        }
        if let Some(sum) = &f.checksum {
            let actual = f.digest();
            if *sum != actual {
                return Err(QFileError::Corrupted(name.to_string(), format!("checksum {sum} written, {actual} read")));
            }
        }
        let expected = match f.network {
            NetworkKind::Paper => {
                if f.inputs != 2 * (f.followers + f.leaders) {
                    return Err(layout(format!("inputs = {} but 2F + 2L = {}", f.inputs, 2 * (f.followers + f.leaders))));
                }
                f.inputs * f.hidden + 2 * f.hidden + 1
            }
            NetworkKind::Sets => {
                if f.inputs != FOLLOWER_FEATURES {
                    return Err(layout(format!("inputs = {} but the set network takes {FOLLOWER_FEATURES} per follower", f.inputs)));
                }
                SetNet::param_count(f.embed, f.hidden)
            }
            NetworkKind::Team => {
                if f.inputs != TEAM_FOLLOWER_FEATURES {
                    return Err(layout(format!("inputs = {} but the team network takes {TEAM_FOLLOWER_FEATURES} per follower", f.inputs)));
                }
                TeamNet::param_count(f.embed, f.hidden)
            }
        };
        if f.params.iter().any(|v| !v.is_finite()) {
            return Err(layout("a parameter is not finite".into()));
        }
        let l = Layout { network: f.network, inputs: f.inputs, hidden: f.hidden, embed: f.embed };
        let net = QFunction::from_flat(l, &f.params).ok_or_else(|| {
            layout(format!("{} parameters, expected {expected} for {} inputs x {} hidden", f.params.len(), f.inputs, f.hidden))
        })?;
        let model = Self { net, followers: f.followers, leaders: f.leaders, sort_followers: f.sort_followers };
        // parameters each finite can still overflow: the values of a start state must be
        let p = HerdingParams { followers: f.followers.max(1), leaders: f.leaders.max(1), ..Default::default() };
        let probe = ArenaState::random(&p, &mut Rng::new(0));
        let q = model.net.heading_values(&probe, 0, &p, &mut vec![]);
        if q.iter().any(|v| !v.is_finite()) {
            return Err(layout(format!("its Q-values are not finite ({:?} for a start state)", q[0])));
        }
        Ok(model)
    }

    /// Errs when this model cannot drive the world `p`: the paper's network was laid out for one
    /// number of followers and leaders; the set network takes any.
    pub fn check_layout(&self, p: &HerdingParams) -> Result<(), String> {
        if matches!(self.net, QFunction::Paper(_)) && (self.followers != p.followers || self.leaders != p.leaders) {
            return Err(format!(
                "the Q-network was trained for {} followers and {} leaders, the scenario has {} followers and {} leaders",
                self.followers, self.leaders, p.followers, p.leaders
            ));
        }
        Ok(())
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

    #[test]
    fn save_load_round_trip_and_layout_errors() {
        let dir = std::env::temp_dir().join(format!("swarm-qnet-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("q.json");
        let m = QModel { net: QFunction::Paper(QNet::random(12, 10, &mut Rng::new(2))), followers: 5, leaders: 1, sort_followers: false };
        m.save(&path).unwrap();
        let back = QModel::load(&path).unwrap();
        assert_eq!(back, m);
        let mut p = HerdingParams::default();
        assert!(back.check_layout(&p).is_ok());
        p.followers = 6;
        let e = back.check_layout(&p).unwrap_err();
        assert!(e.contains("5 followers") && e.contains("6 followers"), "{e}");
        // a file whose inputs disagree with F and L
        let mut f = m.to_file();
        f.inputs = 14;
        f.checksum = Some(f.digest());
        let e = QModel::from_file("x", f).unwrap_err().to_string();
        assert!(e.contains("inputs = 14"), "{e}");
        let mut f = m.to_file();
        f.params.pop();
        f.checksum = None;
        let e = QModel::from_file("x", f).unwrap_err().to_string();
        assert!(e.contains("140 parameters, expected 141"), "{e}");
        // one parameter changed after writing: corrupted, not incompatible
        let mut f = m.to_file();
        f.params[7] = f64::from_bits(f.params[7].to_bits() ^ 1);
        assert!(matches!(QModel::from_file("x", f), Err(QFileError::Corrupted(..))));
        // every parameter 1e308, consistently written: finite numbers whose Q-values are not
        let mut f = m.to_file();
        f.params.iter_mut().for_each(|v| *v = 1e308);
        f.checksum = Some(f.digest());
        let e = QModel::from_file("x", f).unwrap_err().to_string();
        assert!(e.contains("Q-values are not finite"), "{e}");
        // a set network saves and loads too, and drives any number of followers
        let sets = QModel { net: QFunction::Sets(SetNet::random(4, 6, &mut Rng::new(3))), followers: 5, leaders: 1, sort_followers: false };
        sets.save(&path).unwrap();
        let back = QModel::load(&path).unwrap();
        assert_eq!(back, sets);
        assert!(back.check_layout(&HerdingParams { followers: 9, ..Default::default() }).is_ok());
        std::fs::write(&path, "{\"format\": 3}").unwrap();
        assert!(matches!(QModel::load(&path), Err(QFileError::Parse(..))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
