//! The learner's own method: off-policy n-step double Q-learning on the set network.
//!
//! Each tick t of a leader's stream becomes one sample: the state at t, the heading taken, the
//! discounted sum of the next k = min(n, T - 1 - t) rewards and the state at t + k to bootstrap
//! from, with the target network's value of the heading the online network prefers there
//! (double DQN). The episode's time limit is not an end: the world goes on, so the label
//! bootstraps through it. Samples live in a bounded replay; minibatches are drawn uniformly;
//! the loss is Huber. Every `validate_every` episodes the online network and the moving average
//! of its parameters are run greedily on a validation stream of starts (disjoint from training
//! and evaluation) and the best network seen is kept.
//!
//! ```
//! use agents::dqn::n_step_label;
//! // rewards 1, 2, 4 then bootstrap: 1 + 0.5 * 2 + 0.25 * 4 = 3, and 0.125 on the value at t+3
//! assert_eq!(n_step_label(&[1.0, 2.0, 4.0, 8.0], 0, 3, 0.5), (3.0, 0.125, 3));
//! ```

use crate::model::{self, ArenaState, HEADINGS};
use crate::params::{HerdingParams, TrainParams};
use crate::rng::{Rng, Stream};
use crate::setnet::{Activations, Adam, Frame, Scratch, SetNet, Views};
use serde::{Deserialize, Serialize};

/// The label of the sample at tick `t` of an episode with `rewards` (one per tick, the last
/// tick's successor state unknown): (discounted sum of the next k rewards, discount^k, k),
/// k = min(n, T - 1 - t). The sample of the last tick has k = 0: it has nothing to bootstrap
/// from and is not kept.
pub fn n_step_label(rewards: &[f64], t: usize, n: usize, discount: f64) -> (f64, f64, usize) {
    let k = n.min(rewards.len().saturating_sub(1 + t));
    let mut sum = 0.0;
    let mut g = 1.0;
    for r in &rewards[t..t + k] {
        sum += g * r;
        g *= discount;
    }
    (sum, g, k)
}

/// The reward of a tick from `before` to `after` under the learner's shaping: the potential
/// Phi = J + w max_j C(f_j) falls (Phi(s) - discount Phi(s'), Ng et al. 1999), plus
/// `success_bonus` when every follower ends the tick within the success radius.
pub fn shaped_reward(before: &ArenaState, after: &ArenaState, h: &HerdingParams, t: &TrainParams) -> f64 {
    let phi = |s: &ArenaState| {
        let far = s.followers.iter().map(|&f| model::cost(f, h.anchor)).fold(0.0, f64::max);
        model::mean_cost(&s.followers, h.anchor) + t.shaping_max * far
    };
    let done = model::herded_fraction(&after.followers, h) == 1.0;
    phi(before) - t.discount * phi(after) + if done { t.success_bonus } else { 0.0 }
}

/// One greedy validation of a network.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// Episodes fitted when it was taken.
    pub episodes: u64,
    /// success at the training horizon T.
    pub success: f64,
    /// success at `validation_horizon`.
    pub success_long: f64,
    /// Mean J(T)/J(0) at `validation_horizon`.
    pub j_ratio: f64,
}

impl Validation {
    /// True when `self` is better than `other`: more successes over both horizons, then a
    /// lower J ratio.
    pub fn beats(&self, other: &Validation) -> bool {
        let (a, b) = (self.success + self.success_long, other.success + other.success_long);
        a > b || (a == b && self.j_ratio < other.j_ratio)
    }
}

/// The start of validation episode `episode` of the training run seeded `seed`.
pub fn validation_start(h: &HerdingParams, seed: u64, episode: u64) -> ArenaState {
    ArenaState::random(h, &mut Rng::derive(Stream::Validation, seed, episode, 0))
}

/// Runs `net` greedily (one batched forward pass per tick over every episode and leader) from
/// `episodes` validation starts of `seed` with the ideal model.
pub fn validate(net: &SetNet, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64) -> Validation {
    let n = t.validation_episodes;
    let mut states: Vec<ArenaState> = (0..n as u64).map(|e| validation_start(h, seed, e)).collect();
    let j0: Vec<f64> = states.iter().map(|s| model::mean_cost(&s.followers, h.anchor)).collect();
    let frame = Frame::of(h);
    let mut views = Views::new(h.followers);
    let mut act = Activations::default();
    let mut headings = vec![0; h.leaders];
    let ticks = t.validation_horizon.max(h.horizon);
    let all_in = |states: &[ArenaState]| states.iter().filter(|s| model::herded_fraction(&s.followers, h) == 1.0).count() as f64 / n as f64;
    let (mut success, mut success_long, mut j_ratio) = (0.0, 0.0, 0.0);
    for tick in 1..=ticks {
        views.clear();
        for s in &states {
            for leader in 0..h.leaders {
                views.push(s, leader, h);
            }
        }
        net.forward(&views, &mut act);
        for (e, s) in states.iter_mut().enumerate() {
            for (leader, k) in headings.iter_mut().enumerate() {
                let row = &act.q[(e * h.leaders + leader) * HEADINGS..][..HEADINGS];
                let best = (0..HEADINGS).fold(0, |b, c| if row[c] > row[b] { c } else { b });
                *k = frame.heading(best);
            }
            *s = model::step(s, &headings, h);
        }
        if tick == h.horizon {
            success = all_in(&states);
        }
        if tick == t.validation_horizon {
            success_long = all_in(&states);
            j_ratio = states.iter().zip(&j0).map(|(s, j)| model::mean_cost(&s.followers, h.anchor) / j).sum::<f64>() / n as f64;
        }
    }
    Validation { episodes: episodes_fitted, success, success_long, j_ratio }
}

/// The bounded replay: raw states (the transitions' inputs, followers then leaders), as f32.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    pub(crate) stride: usize,
    capacity: usize,
    next: usize,
    len: usize,
    pub(crate) state: Vec<f32>,
    pub(crate) next_state: Vec<f32>,
    pub(crate) leader: Vec<u16>,
    pub(crate) action: Vec<u8>,
    pub(crate) label: Vec<f32>,
    pub(crate) discount: Vec<f32>,
}

impl Replay {
    /// An empty replay for states of `stride` numbers, holding at most `capacity` samples.
    pub fn new(stride: usize, capacity: usize) -> Self {
        Self { stride, capacity: capacity.max(1), ..Default::default() }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds a sample, overwriting the oldest when full.
    pub fn push(&mut self, state: &[f64], leader: usize, action: usize, label: f64, discount: f64, next_state: &[f64]) {
        let i = self.next;
        let (lo, hi) = (i * self.stride, (i + 1) * self.stride);
        if self.len < self.capacity {
            self.state.resize(hi, 0.0);
            self.next_state.resize(hi, 0.0);
            self.leader.push(0);
            self.action.push(0);
            self.label.push(0.0);
            self.discount.push(0.0);
            self.len += 1;
        }
        for (d, s) in self.state[lo..hi].iter_mut().zip(state) {
            *d = *s as f32;
        }
        for (d, s) in self.next_state[lo..hi].iter_mut().zip(next_state) {
            *d = *s as f32;
        }
        self.leader[i] = leader as u16;
        self.action[i] = action as u8;
        self.label[i] = label as f32;
        self.discount[i] = discount as f32;
        self.next = (i + 1) % self.capacity;
    }
}

/// Buffers of a fit, kept between fits; not part of the learner's state.
#[derive(Debug, Clone, Default)]
struct Work {
    now: Views,
    next: Views,
    act: Activations,
    act_next: Activations,
    act_target: Activations,
    scratch: Scratch,
    grad: Vec<f32>,
    dq: Vec<f32>,
    /// Replay entries of the current update and of the next one.
    picks: Vec<usize>,
    ahead: Vec<usize>,
}

impl PartialEq for Work {
    fn eq(&self, _: &Self) -> bool {
        true // scratch space: any two are alike
    }
}

/// The state of the learner's own method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeepQ {
    /// The online network (what the leaders act on while training).
    pub net: SetNet,
    target: SetNet,
    adam: Adam,
    replay: Replay,
    /// The exponential moving average of the online network's parameters (`average_rate`).
    average: SetNet,
    /// The network that validated best so far, and its validation.
    best: Option<(SetNet, Validation)>,
    /// Every validation of the online network so far.
    pub history: Vec<Validation>,
    /// Every validation of the averaged network so far.
    pub average_history: Vec<Validation>,
    #[serde(skip)]
    work: Work,
}

impl DeepQ {
    /// A fresh learner state around `net`.
    pub fn new(net: SetNet, h: &HerdingParams, t: &TrainParams) -> Self {
        let adam = Adam::new(t.learning_rate, net.params.len());
        Self {
            target: net.clone(),
            average: net.clone(),
            net,
            adam,
            replay: Replay::new(h.input_len(), t.replay_capacity),
            best: None,
            history: vec![],
            average_history: vec![],
            work: Work::default(),
        }
    }

    /// Samples in the replay.
    pub fn samples(&self) -> usize {
        self.replay.len()
    }

    /// The network to hand out: the best validated one, else the online one.
    pub fn chosen(&self) -> &SetNet {
        self.best.as_ref().map(|b| &b.0).unwrap_or(&self.net)
    }

    /// The best validation so far.
    pub fn best_validation(&self) -> Option<Validation> {
        self.best.as_ref().map(|b| b.1)
    }

    /// Adds one leader's episode (per tick: the state, the heading taken, the reward).
    pub fn add_episode(&mut self, leader: usize, inputs: &[Vec<f64>], actions: &[usize], rewards: &[f64], t: &TrainParams) {
        for tick in 0..inputs.len() {
            let (label, discount, k) = n_step_label(rewards, tick, t.n_step, t.discount);
            if k > 0 {
                self.replay.push(&inputs[tick], leader, actions[tick], label, discount, &inputs[tick + k]);
            }
        }
    }

    /// `fit_steps` minibatch updates after episode `episode`; returns the mean Huber loss.
    pub fn fit(&mut self, h: &HerdingParams, t: &TrainParams, episode: u64, rng: &mut Rng) -> f64 {
        let n = self.replay.len();
        if n == 0 {
            return 0.0;
        }
        self.adam.learning_rate = t.learning_rate_at(episode);
        let frame = Frame::of(h);
        let batch = t.batch;
        let w = &mut self.work;
        // the picks of each update are drawn (in the same order from `rng`) one update ahead, so
        // that their replay entries can be fetched into the cache while the update before runs
        let replay = &self.replay;
        let draw = |picks: &mut Vec<usize>, rng: &mut Rng| {
            picks.clear();
            picks.extend((0..batch).map(|_| rng.below(n)));
            let stride = replay.stride;
            for &i in picks.iter() {
                crate::kernels::setnet::prefetch(&replay.state[i * stride..(i + 1) * stride]);
                crate::kernels::setnet::prefetch(&replay.next_state[i * stride..(i + 1) * stride]);
                crate::kernels::setnet::prefetch(&replay.leader[i..=i]);
                crate::kernels::setnet::prefetch(&replay.action[i..=i]);
                crate::kernels::setnet::prefetch(&replay.label[i..=i]);
                crate::kernels::setnet::prefetch(&replay.discount[i..=i]);
            }
        };
        let (mut picks, mut ahead) = (std::mem::take(&mut w.picks), std::mem::take(&mut w.ahead));
        if t.fit_steps > 0 {
            draw(&mut picks, rng);
        }
        let mut total = 0.0;
        for step in 0..t.fit_steps {
            if step + 1 < t.fit_steps {
                draw(&mut ahead, rng);
            }
            w.now.followers = h.followers;
            w.next.followers = h.followers;
            w.now.clear();
            w.next.clear();
            let stride = self.replay.stride;
            for &i in &picks {
                let leader = self.replay.leader[i] as usize;
                w.now.push_raw(&self.replay.state[i * stride..(i + 1) * stride], leader, h, frame);
                w.next.push_raw(&self.replay.next_state[i * stride..(i + 1) * stride], leader, h, frame);
            }
            self.net.forward(&w.next, &mut w.act_next);
            self.target.forward(&w.next, &mut w.act_target);
            self.net.forward(&w.now, &mut w.act);
            w.dq.clear();
            w.dq.resize(batch * HEADINGS, 0.0);
            let mut loss = 0.0;
            for (b, &i) in picks.iter().enumerate() {
                let online = &w.act_next.q[b * HEADINGS..(b + 1) * HEADINGS];
                let best = (0..HEADINGS).fold(0, |m, c| if online[c] > online[m] { c } else { m });
                let y = self.replay.label[i] + self.replay.discount[i] * w.act_target.q[b * HEADINGS + best];
                let a = frame.heading(self.replay.action[i] as usize);
                let e = w.act.q[b * HEADINGS + a] - y;
                let delta = t.huber as f32;
                loss += if e.abs() <= delta { 0.5 * e * e } else { delta * (e.abs() - 0.5 * delta) } as f64;
                w.dq[b * HEADINGS + a] = e.clamp(-delta, delta) / batch as f32;
            }
            w.grad.resize(self.net.params.len(), 0.0);
            self.net.backward(&w.now, &w.act, &w.dq, &mut w.grad, &mut w.scratch);
            self.adam.step(&mut self.net.params, &w.grad);
            let rate = t.average_rate as f32;
            for (a, p) in self.average.params.iter_mut().zip(&self.net.params) {
                *a += rate * (p - *a);
            }
            total += loss / batch as f64;
            std::mem::swap(&mut picks, &mut ahead);
        }
        (w.picks, w.ahead) = (picks, ahead);
        total / t.fit_steps.max(1) as f64
    }

    /// Copies the online network into the target network.
    pub fn sync_target(&mut self) {
        self.target.clone_from(&self.net);
    }

    /// Validates the online network and the averaged one and keeps either if it is the best so
    /// far; returns the online network's validation.
    pub fn validate(&mut self, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64) -> Validation {
        let v = validate(&self.net, h, t, seed, episodes_fitted);
        self.history.push(v);
        if self.best.as_ref().is_none_or(|(_, b)| v.beats(b)) {
            self.best = Some((self.net.clone(), v));
        }
        if t.average_rate > 0.0 {
            let a = validate(&self.average, h, t, seed, episodes_fitted);
            self.average_history.push(a);
            if self.best.as_ref().is_none_or(|(_, b)| a.beats(b)) {
                self.best = Some((self.average.clone(), a));
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_step_labels_by_hand() {
        let r = [0.5, -0.25, 1.0, 2.0, 0.125];
        // t = 0, n = 2, discount 0.9: 0.5 + 0.9 * -0.25 = 0.275, bootstrap 0.81 at t = 2
        let (g, d, k) = n_step_label(&r, 0, 2, 0.9);
        assert!((g - 0.275).abs() < 1e-12 && (d - 0.81).abs() < 1e-12 && k == 2);
        // near the end the window shrinks to the last state seen (t = 4 is the last tick)
        let (g, d, k) = n_step_label(&r, 2, 5, 0.9);
        assert!((g - (1.0 + 0.9 * 2.0)).abs() < 1e-12 && (d - 0.81).abs() < 1e-12 && k == 2);
        assert_eq!(n_step_label(&r, 4, 3, 0.9).2, 0);
    }

    #[test]
    fn shaping_rewards_bringing_the_straggler_in() {
        let h = HerdingParams::default();
        let t = TrainParams { discount: 1.0, success_bonus: 0.0, ..Default::default() };
        let s = ArenaState { leaders: vec![[2.0, 2.0]], followers: vec![[0.1, 0.1], [1.0, 0.0]] };
        let mut after = s.clone();
        after.followers[1] = [0.9, 0.0];
        // J falls by (1 - 0.81) / 2, the farthest by 1 - 0.81
        let r = shaped_reward(&s, &after, &h, &t);
        assert!((r - (0.095 + 0.19)).abs() < 1e-12, "{r}");
        after.followers[1] = [0.4, 0.0];
        let bonus = TrainParams { success_bonus: 0.5, ..t };
        assert!((shaped_reward(&s, &after, &h, &bonus) - shaped_reward(&s, &after, &h, &t) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn replay_overwrites_the_oldest() {
        let mut r = Replay::new(2, 3);
        for i in 0..5 {
            r.push(&[i as f64, 0.0], 0, i, i as f64, 0.5, &[0.0, 0.0]);
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.label, vec![3.0, 4.0, 2.0]);
    }

    #[test]
    fn fitting_moves_q_towards_the_labels() {
        // one sample, labels from one state: Q(s, a) must approach the label
        let h = HerdingParams::default();
        let t = TrainParams { fit_steps: 200, batch: 8, discount: 0.0, ..Default::default() };
        let s = crate::model::ArenaState::random(&h, &mut Rng::new(1));
        let mut raw = vec![];
        s.write_input(&mut raw);
        let mut q = DeepQ::new(SetNet::random(8, 16, &mut Rng::new(2)), &h, &t);
        q.add_episode(0, &[raw.clone(), raw.clone()], &[3, 3], &[0.7, 0.0], &t);
        q.fit(&h, &t, 0, &mut Rng::new(3));
        let v = q.net.heading_values(&s, 0, &h)[3];
        assert!((v - 0.7).abs() < 0.02, "{v}");
    }

    /// FNV-1a over the bits of every parameter of the online and target networks, the fits'
    /// losses and Adam's state (its moments, through their exact JSON).
    fn fingerprint(q: &DeepQ, losses: &[f64]) -> u64 {
        let mut bytes: Vec<u8> = q.net.params.iter().chain(&q.target.params).flat_map(|x| x.to_bits().to_le_bytes()).collect();
        bytes.extend(losses.iter().flat_map(|l| l.to_bits().to_le_bytes()));
        bytes.extend(serde_json::to_vec(&q.adam).unwrap());
        crate::qnet::fnv1a(bytes)
    }

    /// A small training: a replay from a few random episodes (every leader's), then two fits of
    /// `t.fit_steps` updates with a target sync after each.
    fn trained_fingerprint(h: &HerdingParams, t: &TrainParams, seed: u64) -> u64 {
        let mut rng = Rng::new(seed);
        let mut q = DeepQ::new(SetNet::random(t.embed, t.hidden, &mut rng), h, t);
        for _ in 0..8 {
            let mut s = ArenaState::random(h, &mut rng);
            let (mut inputs, mut actions, mut rewards) = (vec![], vec![], vec![]);
            for _ in 0..30 {
                let headings: Vec<usize> = (0..h.leaders).map(|_| rng.below(HEADINGS)).collect();
                let next = model::step(&s, &headings, h);
                let mut raw = vec![];
                s.write_input(&mut raw);
                inputs.push(raw);
                actions.push(headings);
                rewards.push(shaped_reward(&s, &next, h, t));
                s = next;
            }
            for leader in 0..h.leaders {
                let a: Vec<usize> = actions.iter().map(|k| k[leader]).collect();
                q.add_episode(leader, &inputs, &a, &rewards, t);
            }
        }
        let mut losses = vec![];
        for episode in 0..2 {
            losses.push(q.fit(h, t, episode, &mut rng));
            q.sync_target();
        }
        fingerprint(&q, &losses)
    }

    /// The learner's updates are bit for bit those the recorded trainings were run with: the
    /// constants were computed with the code before the fit was optimised (on x86-64 with FMA,
    /// where `matrixmultiply` runs a fused kernel: its order of operations defines the bits).
    #[test]
    fn fits_are_bit_for_bit_those_of_the_reference() {
        #[cfg(target_arch = "x86_64")]
        if !(is_x86_feature_detected!("fma") && is_x86_feature_detected!("avx2")) {
            eprintln!("no FMA: the reference bits are those of matrixmultiply's fused kernels, skipped");
            return;
        }
        // the default network and minibatch (5 followers: 320 rows, two of matrixmultiply's
        // k-blocks in the embedding's weight gradient), 2 x 25 updates
        let h = HerdingParams::default();
        let t = TrainParams { fit_steps: 25, ..Default::default() };
        assert_eq!(trained_fingerprint(&h, &t, 1), 17422571006650854973, "default shapes");
        // odd shapes: 7 followers and 2 leaders with the anchor in the opposite corner (both
        // mirrorings), batch 45 (315 rows), 20 embedding and 24 hidden units: partial tiles
        let h = HerdingParams { followers: 7, leaders: 2, anchor: [3.0, 2.0], ..Default::default() };
        let t = TrainParams { fit_steps: 25, batch: 45, embed: 20, hidden: 24, ..Default::default() };
        assert_eq!(trained_fingerprint(&h, &t, 2), 13269136489627370796, "odd shapes");
    }
}
