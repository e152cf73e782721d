//! The learner's own method, written once for any batch Q-network ([`DoubleQ`]): off-policy
//! n-step double Q-learning. [`DeepQ`] fits the set network, [`TeamQ`] the team network shared
//! by every leader (parameter sharing), each leader's samples labelled with the team's reward.
//!
//! Each tick t of a leader's stream becomes one sample: the state at t, the heading taken, the
//! discounted sum of the next k = min(n, T - 1 - t) rewards and the state at t + k to bootstrap
//! from, with the target network's value of the heading the online network prefers there
//! (double DQN). The episode's time limit is not an end: the world goes on, so the label
//! bootstraps through it. Samples live in a bounded replay of whole states; a sample of leader
//! i is encoded as leader i's view of its state when it is drawn (for the team network that
//! view holds only what is within delta: training is centralised, execution is not).
//! Minibatches are drawn uniformly; the loss is Huber. Every `validate_every` episodes the
//! online network and the moving average of its parameters are run greedily on a validation
//! stream of starts (disjoint from training and evaluation) and the best network seen is kept.

use super::optim::Adam;
use super::replay::{n_step_label, Replay, NO_ADVICE};
use super::validation::{validate, Validation};
use crate::model::{Frame, HerdingParams, Rng, TrainParams, Worlds, HEADINGS};
use crate::nets::{BatchQNet, SetNet, TeamNet};
use serde::{Deserialize, Serialize};

/// The learner's method on the set network.
pub type DeepQ = DoubleQ<SetNet>;
/// The team's learner (`network = "team"`) on the team network.
pub type TeamQ = DoubleQ<TeamNet>;

/// Buffers of a fit, kept between fits; not part of the learner's state.
#[derive(Debug, Clone)]
struct Work<N: BatchQNet> {
    now: N::Views,
    next: N::Views,
    act: N::Activations,
    act_next: N::Activations,
    act_target: N::Activations,
    scratch: N::Scratch,
    grad: Vec<f32>,
    dq: Vec<f32>,
    /// Replay entries of the current update and of the next one.
    picks: Vec<usize>,
    ahead: Vec<usize>,
    /// The mirroring of each row of the update (its episode's, when every episode has its anchor).
    frames: Vec<Frame>,
}

impl<N: BatchQNet> Default for Work<N> {
    fn default() -> Self {
        Self {
            now: Default::default(),
            next: Default::default(),
            act: Default::default(),
            act_next: Default::default(),
            act_target: Default::default(),
            scratch: Default::default(),
            grad: vec![],
            dq: vec![],
            picks: vec![],
            ahead: vec![],
            frames: vec![],
        }
    }
}

impl<N: BatchQNet> PartialEq for Work<N> {
    fn eq(&self, _: &Self) -> bool {
        true // scratch space: any two are alike
    }
}

/// Draws `batch` replay entries into `picks` and fetches them into the cache: uniformly, or,
/// when the replay keeps demonstrations beside other samples, each from the demonstrations
/// with probability `share` and uniformly from the rest otherwise.
fn draw(replay: &Replay, batch: usize, share: f64, picks: &mut Vec<usize>, rng: &mut Rng) {
    let (n, kept) = (replay.len(), replay.kept());
    picks.clear();
    if kept == 0 || kept == n {
        picks.extend((0..batch).map(|_| rng.below(n)));
    } else {
        picks.extend((0..batch).map(|_| if rng.chance(share) { rng.below(kept) } else { kept + rng.below(n - kept) }));
    }
    for &i in picks.iter() {
        replay.prefetch(i);
    }
}

/// The state of the double-DQN learner of the network `N`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct DoubleQ<N: BatchQNet> {
    /// The online network (what the leaders act on while training).
    pub net: N,
    target: N,
    adam: Adam,
    replay: Replay,
    /// The exponential moving average of the online network's parameters (`average_rate`).
    average: N,
    /// The network that validated best so far, and its validation.
    best: Option<(N, Validation)>,
    /// Every validation of the online network so far.
    pub history: Vec<Validation>,
    /// Every validation of the averaged network so far.
    pub average_history: Vec<Validation>,
    #[serde(skip)]
    work: Work<N>,
}

impl<N: BatchQNet> DoubleQ<N> {
    /// A fresh learner state around `net`.
    pub fn new(net: N, h: &HerdingParams, t: &TrainParams) -> Self {
        let adam = Adam::new(t.learning_rate, net.params().len());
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
    pub fn chosen(&self) -> &N {
        self.best.as_ref().map(|b| &b.0).unwrap_or(&self.net)
    }

    /// The best validation so far.
    pub fn best_validation(&self) -> Option<Validation> {
        self.best.as_ref().map(|b| b.1)
    }

    /// Adds one leader's episode (per tick: the whole state, the heading taken, the reward).
    pub fn add_episode(&mut self, leader: usize, inputs: &[Vec<f64>], actions: &[usize], rewards: &[f64], t: &TrainParams) {
        self.add_advised_episode(leader, inputs, actions, None, rewards, t);
    }

    /// [`DoubleQ::add_episode`], with the search bound's heading at each tick when it was asked
    /// (the large-margin loss then lifts it on those samples).
    pub fn add_advised_episode(
        &mut self,
        leader: usize,
        inputs: &[Vec<f64>],
        actions: &[usize],
        advice: Option<&[usize]>,
        rewards: &[f64],
        t: &TrainParams,
    ) {
        for tick in 0..inputs.len() {
            let (label, discount, k) = n_step_label(rewards, tick, t.n_step, t.discount);
            if k > 0 {
                let a = advice.map(|v| v[tick]);
                self.replay.push_advised(&inputs[tick], leader, actions[tick], a, label, discount, &inputs[tick + k]);
            }
        }
    }

    /// Keeps `demos` (leader 0's episodes) in the replay for good, with `t.replay_capacity`
    /// samples besides them; before the first episode only (the replay must be empty, else
    /// nothing changes and false is returned).
    pub fn add_demonstrations(&mut self, demos: &[super::Demonstration], t: &TrainParams) -> bool {
        if !self.replay.is_empty() {
            return false;
        }
        let samples = demos.iter().map(|d| d.inputs.len().saturating_sub(1)).sum::<usize>();
        self.replay = Replay::new(self.replay.stride, samples);
        for d in demos {
            // the bound's own episode: its heading is its advice at every tick
            self.add_advised_episode(0, &d.inputs, &d.actions, Some(&d.actions), &d.rewards, t);
        }
        self.replay.keep(t.replay_capacity);
        true
    }

    /// Samples of the replay with the search bound's heading (demonstrated or advised).
    pub fn advised_samples(&self) -> usize {
        self.replay.advice.iter().filter(|&&a| a != NO_ADVICE).count()
    }

    /// Samples of the replay kept for good (the demonstrations').
    pub fn demonstration_samples(&self) -> usize {
        self.replay.kept()
    }

    /// `fit_steps` minibatch updates after episode `episode`; returns the mean Huber loss.
    pub fn fit(&mut self, h: &HerdingParams, t: &TrainParams, episode: u64, rng: &mut Rng) -> f64 {
        let n = self.replay.len();
        if n == 0 {
            return 0.0;
        }
        self.adam.learning_rate = t.learning_rate_at(episode);
        let batch = t.batch;
        // the picks of each update are drawn (in the same order from `rng`) one update ahead, so
        // that their replay entries can be fetched into the cache while the update before runs
        let (mut picks, mut ahead) = (std::mem::take(&mut self.work.picks), std::mem::take(&mut self.work.ahead));
        if t.fit_steps > 0 {
            draw(&self.replay, batch, t.demonstration_share, &mut picks, rng);
        }
        let mut total = 0.0;
        for step in 0..t.fit_steps {
            if step + 1 < t.fit_steps {
                draw(&self.replay, batch, t.demonstration_share, &mut ahead, rng);
            }
            total += self.update(&picks, h, t) / batch as f64;
            std::mem::swap(&mut picks, &mut ahead);
        }
        (self.work.picks, self.work.ahead) = (picks, ahead);
        total / t.fit_steps.max(1) as f64
    }

    /// One minibatch update on the replay entries `picks`; returns the summed Huber loss.
    fn update(&mut self, picks: &[usize], h: &HerdingParams, t: &TrainParams) -> f64 {
        let (frame, batch) = (Frame::of(h), picks.len());
        let (w, replay) = (&mut self.work, &self.replay);
        let stride = replay.stride;
        N::reset(&mut w.now, h.followers);
        N::reset(&mut w.next, h.followers);
        // a goal-conditioned row ends with its episode's anchor: each row is seen in its world,
        // mirrored as its world is (the action too)
        let mut row_world = h.clone();
        w.frames.clear();
        for &i in picks {
            let leader = replay.leader[i] as usize;
            let (now, next) = (&replay.state[i * stride..(i + 1) * stride], &replay.next_state[i * stride..(i + 1) * stride]);
            let (world, frame) = if h.goal_conditioned() {
                row_world.anchor = h.input_anchor(now);
                (&row_world, Frame::of(&row_world))
            } else {
                (h, frame)
            };
            N::push_raw(&mut w.now, now, leader, world, frame);
            N::push_raw(&mut w.next, next, leader, world, frame);
            w.frames.push(frame);
        }
        self.net.forward(&w.next, &mut w.act_next);
        self.target.forward(&w.next, &mut w.act_target);
        self.net.forward(&w.now, &mut w.act);
        w.dq.clear();
        w.dq.resize(batch * HEADINGS, 0.0);
        let (q, q_next, q_target) = (N::q(&w.act), N::q(&w.act_next), N::q(&w.act_target));
        let mut loss = 0.0;
        for (b, &i) in picks.iter().enumerate() {
            let online = &q_next[b * HEADINGS..(b + 1) * HEADINGS];
            let best = (0..HEADINGS).fold(0, |m, c| if online[c] > online[m] { c } else { m });
            let y = replay.label[i] + replay.discount[i] * q_target[b * HEADINGS + best];
            let a = w.frames[b].heading(replay.action[i] as usize);
            let e = q[b * HEADINGS + a] - y;
            let delta = t.huber as f32;
            loss += if e.abs() <= delta { 0.5 * e * e } else { delta * (e.abs() - 0.5 * delta) } as f64;
            w.dq[b * HEADINGS + a] = e.clamp(-delta, delta) / batch as f32;
            if replay.advice[i] != NO_ADVICE && t.demonstration_margin > 0.0 {
                // the large-margin loss on the bound's heading a:
                // max_c (Q(s, c) + margin [c != a]) - Q(s, a)
                let a = w.frames[b].heading(replay.advice[i] as usize);
                let (row, m) = (&q[b * HEADINGS..(b + 1) * HEADINGS], t.demonstration_margin as f32);
                let over = |c: usize| row[c] + if c == a { 0.0 } else { m };
                let top = (0..HEADINGS).fold(a, |best, c| if over(c) > over(best) { c } else { best });
                if top != a {
                    loss += (over(top) - row[a]) as f64;
                    w.dq[b * HEADINGS + top] += 1.0 / batch as f32;
                    w.dq[b * HEADINGS + a] -= 1.0 / batch as f32;
                }
            }
        }
        w.grad.resize(self.net.params().len(), 0.0);
        self.net.backward(&w.now, &w.act, &w.dq, &mut w.grad, &mut w.scratch);
        self.adam.step(self.net.params_mut(), &w.grad);
        let rate = t.average_rate as f32;
        for (a, p) in self.average.params_mut().iter_mut().zip(self.net.params()) {
            *a += rate * (p - *a);
        }
        loss
    }

    /// Copies the online network into the target network.
    pub fn sync_target(&mut self) {
        self.target.clone_from(&self.net);
    }

    /// Validates the online network and the averaged one and keeps either if it is the best so
    /// far; returns the online network's validation.
    pub fn validate(&mut self, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64, worlds: &Worlds) -> Validation {
        let v = validate(&self.net, h, t, seed, episodes_fitted, worlds);
        self.history.push(v);
        if self.best.as_ref().is_none_or(|(_, b)| v.beats(b)) {
            self.best = Some((self.net.clone(), v));
        }
        if t.average_rate > 0.0 {
            let a = validate(&self.average, h, t, seed, episodes_fitted, worlds);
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
    use crate::learn::{shaped_reward, team_reward, train_in_process};
    use crate::model::{self, ArenaState, NetworkKind};
    use crate::nets::{fnv1a, QFileError, QFunction, QModel};

    #[test]
    fn the_margin_makes_the_advised_headings_the_networks_own() {
        // states of the bound's own episodes, taken with other headings but advised with its own
        let h =
            HerdingParams { anchor_region: Some(model::Region { min: [0.0, 0.0], max: [3.0, 2.0] }), horizon: 30, ..Default::default() };
        let t = TrainParams { fit_steps: 400, batch: 32, demonstrations: 4, ..Default::default() };
        let demos = crate::learn::demonstrations(&h, &t, 1);
        let agreement = |margin: f64| {
            let t = TrainParams { demonstration_margin: margin, ..t.clone() };
            let mut q = DeepQ::new(SetNet::random(16, 32, &mut Rng::new(2)), &h, &t);
            for d in &demos {
                let taken: Vec<usize> = d.actions.iter().map(|k| (k + 3) % HEADINGS).collect();
                q.add_advised_episode(0, &d.inputs, &taken, Some(&d.actions), &d.rewards, &t);
            }
            assert_eq!(q.advised_samples(), 4 * 29);
            q.fit(&h, &t, 0, &mut Rng::new(3));
            let (mut same, mut all) = (0, 0);
            for d in &demos {
                let hd = HerdingParams { anchor: d.anchor, ..h.clone() };
                for (v, &a) in d.inputs.iter().zip(&d.actions).take(29) {
                    let s = ArenaState::from_input(v, h.followers, h.leaders);
                    same += usize::from(model::argmax(&q.net.heading_values(&crate::nets::q_view(&s, false, d.anchor), 0, &hd)) == a);
                    all += 1;
                }
            }
            same as f64 / all as f64
        };
        let (with, without) = (agreement(0.5), agreement(0.0));
        assert!(with > 0.6 && with > without + 0.3, "with the margin {with}, without {without}");
    }

    #[test]
    fn fitting_moves_q_towards_the_labels() {
        // one sample, labels from one state: Q(s, a) must approach the label
        let h = HerdingParams::default();
        let t = TrainParams { fit_steps: 200, batch: 8, discount: 0.0, ..Default::default() };
        let s = ArenaState::random(&h, &mut Rng::new(1));
        let mut raw = vec![];
        s.write_input(&mut raw);
        let mut q = DeepQ::new(SetNet::random(8, 16, &mut Rng::new(2)), &h, &t);
        q.add_episode(0, &[raw.clone(), raw.clone()], &[3, 3], &[0.7, 0.0], &t);
        q.fit(&h, &t, 0, &mut Rng::new(3));
        let v = q.net.heading_values(&s, 0, &h)[3];
        assert!((v - 0.7).abs() < 0.02, "{v}");
    }

    #[test]
    fn a_goal_conditioned_fit_sees_each_row_with_its_own_anchor() {
        // one state under two anchors with two labels: each row is encoded in its episode's
        // world (the anchor at the end of the row), so Q learns both; one anchor for every row
        // would leave it at their mean
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams { anchor_region: Some(region), ..Default::default() };
        let t = TrainParams { fit_steps: 300, batch: 8, discount: 0.0, ..Default::default() };
        let s = ArenaState::random(&h, &mut Rng::new(1));
        let (near, far) = (h.with_anchor([0.2, 0.3]), h.with_anchor([1.2, 0.8]));
        let (mut a, mut b) = (vec![], vec![]);
        s.write_q_input(&near, &mut a);
        s.write_q_input(&far, &mut b);
        let mut q = DeepQ::new(SetNet::random(8, 16, &mut Rng::new(2)), &h, &t);
        q.add_episode(0, &[a.clone(), a.clone()], &[3, 3], &[0.7, 0.0], &t);
        q.add_episode(0, &[b.clone(), b.clone()], &[3, 3], &[-0.4, 0.0], &t);
        q.fit(&h, &t, 0, &mut Rng::new(3));
        let (vn, vf) = (q.net.heading_values(&s, 0, &near)[3], q.net.heading_values(&s, 0, &far)[3]);
        assert!((vn - 0.7).abs() < 0.05 && (vf + 0.4).abs() < 0.05, "{vn} {vf}");
    }

    #[test]
    fn a_goal_conditioned_fit_mirrors_each_rows_action_as_its_world_is_mirrored() {
        // an anchor in the upper-right quarter: the network sees that world mirrored through
        // the centre, so the world's heading 3 is the network's 7; the label must land on the
        // world's heading 3, whatever the anchor of the world the learner was built with
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams { anchor_region: Some(region), ..Default::default() };
        let t = TrainParams { fit_steps: 300, batch: 8, discount: 0.0, ..Default::default() };
        let s = ArenaState::random(&h, &mut Rng::new(1));
        let there = h.with_anchor([2.8, 1.7]);
        let mut row = vec![];
        s.write_q_input(&there, &mut row);
        let mut q = DeepQ::new(SetNet::random(8, 16, &mut Rng::new(2)), &h, &t);
        q.add_episode(0, &[row.clone(), row.clone()], &[3, 3], &[0.7, 0.0], &t);
        q.fit(&h, &t, 0, &mut Rng::new(3));
        let v = q.net.heading_values(&s, 0, &there);
        assert!((v[3] - 0.7).abs() < 0.05, "{v:?}");
    }

    #[test]
    fn fitting_moves_q_towards_the_labels_of_each_leader() {
        let h = HerdingParams { leaders: 2, followers: 6, ..Default::default() };
        let t = TrainParams { fit_steps: 300, batch: 8, discount: 0.0, network: NetworkKind::Team, ..Default::default() };
        let s = ArenaState::random(&h, &mut Rng::new(1));
        let mut raw = vec![];
        s.write_input(&mut raw);
        let mut q = TeamQ::new(TeamNet::random(8, 16, &mut Rng::new(2)), &h, &t);
        q.add_episode(0, &[raw.clone(), raw.clone()], &[3, 3], &[0.7, 0.0], &t);
        q.add_episode(1, &[raw.clone(), raw.clone()], &[5, 5], &[-0.4, 0.0], &t);
        q.fit(&h, &t, 0, &mut Rng::new(3));
        let v0 = q.net.heading_values(&s, 0, &h)[3];
        let v1 = q.net.heading_values(&s, 1, &h)[5];
        assert!((v0 - 0.7).abs() < 0.03 && (v1 + 0.4).abs() < 0.03, "{v0} {v1}");
    }

    /// A short training of two leaders: the same seed gives the same network bit for bit, the
    /// Q-file says it is a team network, loads back, and drives any team size.
    #[test]
    fn team_training_is_reproducible_and_its_file_loads() {
        let h = HerdingParams { leaders: 2, followers: 6, horizon: 20, ..Default::default() };
        let t = TrainParams {
            network: NetworkKind::Team,
            episodes: 8,
            fit_steps: 3,
            embed: 8,
            hidden: 12,
            validate_every: 4,
            validation_episodes: 3,
            validation_horizon: 25,
            ..Default::default()
        };
        t.validate().unwrap();
        let a = train_in_process(&h, &t, 5, 2, |_| {});
        let b = train_in_process(&h, &t, 5, 2, |_| {});
        assert_eq!(a.model(), b.model());
        assert_eq!(a.received(), &[160, 160]);
        assert_eq!(a.validations().len(), 2);
        let QFunction::Team(net) = &a.model().net else { panic!("a team network") };
        assert_eq!(net.params.len(), TeamNet::param_count(8, 12));
        let dir = std::env::temp_dir().join(format!("swarm-team-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("team.json");
        a.model().save(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"network\": \"team\""), "{text:.200}");
        let back = QModel::load(&path).unwrap();
        assert_eq!(back, a.model());
        for leaders in [1, 3] {
            assert!(back.check_layout(&HerdingParams { leaders, followers: 5 * leaders, ..Default::default() }).is_ok());
        }
        // a damaged team file is corrupted, not another layout
        let mut f = back.to_file();
        f.params[3] += 1.0;
        assert!(matches!(QModel::from_file("x", f), Err(QFileError::Corrupted(..))));
        // the layout round-trips through the weights' flat form
        let l = back.net.layout();
        assert_eq!(QFunction::from_flat(l, &back.net.flat()), Some(back.net.clone()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// FNV-1a over the bits of every parameter of the online and target networks, the fits'
    /// losses and Adam's state (its moments, through their exact JSON).
    fn fingerprint<N: BatchQNet>(q: &DoubleQ<N>, losses: &[f64]) -> Vec<u8> {
        let mut bytes: Vec<u8> = q.net.params().iter().chain(q.target.params()).flat_map(|x| x.to_bits().to_le_bytes()).collect();
        bytes.extend(losses.iter().flat_map(|l| l.to_bits().to_le_bytes()));
        bytes.extend(serde_json::to_vec(&q.adam).unwrap());
        bytes
    }

    /// A small training of `net` (drawn from the seed's stream first): a replay from a few
    /// random episodes (every leader's, rewarded by `reward`), then two fits of `t.fit_steps`
    /// updates with a target sync after each.
    fn trained<N: BatchQNet>(
        net: impl FnOnce(&mut Rng) -> N,
        reward: fn(&ArenaState, &ArenaState, &HerdingParams, &TrainParams) -> f64,
        h: &HerdingParams,
        t: &TrainParams,
        seed: u64,
    ) -> (DoubleQ<N>, Vec<f64>) {
        let mut rng = Rng::new(seed);
        let mut q = DoubleQ::new(net(&mut rng), h, t);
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
                rewards.push(reward(&s, &next, h, t));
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
        (q, losses)
    }

    /// The set network's [`trained`] fingerprint.
    fn trained_fingerprint(h: &HerdingParams, t: &TrainParams, seed: u64) -> u64 {
        let (q, losses) = trained(|rng| SetNet::random(t.embed, t.hidden, rng), shaped_reward, h, t, seed);
        fnv1a(fingerprint(&q, &losses))
    }

    /// The team network's [`trained`] fingerprint, with a validation after the fits.
    fn trained_team_fingerprint(h: &HerdingParams, t: &TrainParams, seed: u64) -> u64 {
        let (mut q, losses) = trained(|rng| TeamNet::random(t.embed, t.hidden, rng), team_reward, h, t, seed);
        let v = q.validate(h, t, seed, 2, &Worlds::points());
        let mut bytes = fingerprint(&q, &losses);
        bytes.extend([v.success, v.success_long, v.j_ratio].iter().flat_map(|x| x.to_bits().to_le_bytes()));
        fnv1a(bytes)
    }

    /// True where the reference bits were computed: x86-64 with FMA, where `matrixmultiply`
    /// runs a fused kernel whose order of operations defines the bits.
    fn reference_machine() -> bool {
        #[cfg(target_arch = "x86_64")]
        if !(is_x86_feature_detected!("fma") && is_x86_feature_detected!("avx2")) {
            eprintln!("no FMA: the reference bits are those of matrixmultiply's fused kernels, skipped");
            return false;
        }
        true
    }

    /// The learner's updates are bit for bit those the recorded trainings were run with: the
    /// constants were computed with the code before the fit was optimised (on x86-64 with FMA,
    /// where `matrixmultiply` runs a fused kernel: its order of operations defines the bits).
    #[test]
    fn fits_are_bit_for_bit_those_of_the_reference() {
        if !reference_machine() {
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

    /// The team learner's updates and validations are bit for bit those of the recorded
    /// reference (on x86-64 with FMA, as above).
    #[test]
    fn team_fits_are_bit_for_bit_those_of_the_reference() {
        if !reference_machine() {
            return;
        }
        let net = |t: TrainParams| TrainParams { network: NetworkKind::Team, validation_episodes: 6, validation_horizon: 60, ..t };
        // the shapes of scenarios/leaders-2.toml, 2 x 25 updates
        let h = HerdingParams { leaders: 2, followers: 10, ..Default::default() };
        let t = net(TrainParams { fit_steps: 25, embed: 32, hidden: 48, ..Default::default() });
        assert_eq!(trained_team_fingerprint(&h, &t, 1), 4125442005571601779, "two leaders");
        // odd shapes: 3 leaders, 7 followers, the anchor in the opposite corner, batch 45
        let h = HerdingParams { leaders: 3, followers: 7, anchor: [3.0, 2.0], ..Default::default() };
        let t = net(TrainParams { fit_steps: 25, batch: 45, embed: 20, hidden: 24, average_rate: 0.05, ..Default::default() });
        assert_eq!(trained_team_fingerprint(&h, &t, 2), 5372260943266640260, "odd shapes");
    }
}
