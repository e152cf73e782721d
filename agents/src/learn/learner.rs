//! The learner: it consumes transitions one at a time, in any interleaving of episodes and
//! leaders, builds the labels when an episode is complete, and fits the Q-network after every
//! episode, in episode order. It knows nothing of where transitions come from.
//!
//! Two methods share this bookkeeping: the paper's (lambda-step Monte Carlo labels on the
//! 2F+2L network, every sample kept) and the double DQN of the set and team networks
//! ([`crate::learn::DoubleQ`]: n-step double Q-learning, a bounded replay, validation and
//! selection of the best network).
//!
//! ```
//! use agents::learn::{Learner, Transition};
//! use agents::model::{HerdingParams, TrainParams};
//! let h = HerdingParams { horizon: 3, ..Default::default() };
//! let mut l = Learner::new(h.clone(), TrainParams::default(), 1);
//! for tick in 0..3 {
//!     let t = Transition { episode: 0, leader: 0, tick, action: 0, input: vec![1.0; h.input_len()], reward: 0.1 };
//!     let fits = l.observe(t).unwrap();
//!     assert_eq!(fits.len(), usize::from(tick == 2)); // the fit happens once the episode is whole
//! }
//! assert_eq!(l.episodes_fitted(), 1);
//! ```

use super::doubleq::{DeepQ, DoubleQ, TeamQ};
use super::paper::{Paper, Step};
use super::validation::Validation;
use crate::model::{HerdingParams, Rng, Stream, TrainParams, Worlds, HEADINGS};
use crate::nets::{BatchQNet, QFunction, QModel};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// One leader's step in one episode: the Q input at the start of tick `tick` and R_tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// Global training-episode index (0, 1, ...).
    pub episode: u64,
    /// Which leader sent it.
    pub leader: usize,
    /// Tick within the episode, 0..T.
    pub tick: usize,
    /// The heading taken.
    #[serde(default)]
    pub action: usize,
    /// The Q input at the start of the tick (2F + 2L numbers): the paper's network's input,
    /// also the raw state the set network encodes.
    pub input: Vec<f64>,
    /// The tick's reward ([`crate::learn::reward`]): R_t = J(t) - J(t+1) for the paper.
    pub reward: f64,
}

/// What fitting one episode did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The episode fitted.
    pub episode: u64,
    /// Its return, J(0) - J(T) (mean over leaders' streams, which agree).
    pub episode_return: f64,
    /// Mean minibatch loss of the fit.
    pub loss: f64,
    /// Samples in the training set after it.
    pub samples: usize,
    /// Weight version after it (= episodes fitted).
    pub version: u64,
    /// The validation taken after this fit, if one was due.
    #[serde(default)]
    pub validation: Option<Validation>,
}

/// A transition the learner cannot take.
#[derive(Debug, Clone, PartialEq)]
pub enum LearnerError {
    /// The same (episode, leader, tick) arrived twice.
    Duplicate {
        /// Episode.
        episode: u64,
        /// Leader.
        leader: usize,
        /// Tick.
        tick: usize,
    },
    /// A field is out of range (leader id, tick, input length, non-finite numbers).
    Malformed(String),
    /// The transition belongs to an episode that was already fitted.
    Stale {
        /// Episode.
        episode: u64,
    },
}

impl fmt::Display for LearnerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Duplicate { episode, leader, tick } => {
                write!(f, "transition (episode {episode}, leader {leader}, tick {tick}) received twice")
            }
            Self::Malformed(why) => write!(f, "malformed transition: {why}"),
            Self::Stale { episode } => write!(f, "transition for episode {episode}, which was already fitted"),
        }
    }
}

impl std::error::Error for LearnerError {}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct EpisodeBuffer {
    // per leader, per tick
    steps: Vec<Vec<Option<Step>>>,
    received: usize,
}

/// Which method, with its state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum Method {
    Paper(Box<Paper>),
    Deep(Box<DeepQ>),
    Team(Box<TeamQ>),
}

/// The learner's whole state: it can be saved and resumed exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Learner {
    herding: HerdingParams,
    train: TrainParams,
    method: Method,
    seed: u64,
    rng: Rng,
    pending: BTreeMap<u64, EpisodeBuffer>,
    next_episode: u64,
    received: Vec<u64>,
    /// The world its validations run in (not saved: whoever restores a learner says which).
    #[serde(skip)]
    worlds: Worlds,
}

impl Learner {
    /// A learner with random initial weights drawn from `seed`.
    pub fn new(herding: HerdingParams, train: TrainParams, seed: u64) -> Self {
        let q = QFunction::random(&herding, &train, &mut Rng::derive(Stream::Weights, seed, 0, 0));
        let method = match q {
            QFunction::Paper(net) => Method::Paper(Box::new(Paper::new(net, &train))),
            QFunction::Sets(net) => Method::Deep(Box::new(DeepQ::new(net, &herding, &train))),
            QFunction::Team(net) => Method::Team(Box::new(TeamQ::new(net, &herding, &train))),
        };
        let received = vec![0; herding.leaders];
        Self {
            herding,
            train,
            method,
            seed,
            rng: Rng::derive(Stream::Learner, seed, 0, 0),
            pending: BTreeMap::new(),
            next_episode: 0,
            received,
            worlds: Worlds::points(),
        }
    }

    /// A learner whose networks start from `net` instead of random weights (fine-tuning a
    /// network trained elsewhere, e.g. in another world); its optimiser, replay and
    /// validations start afresh. Errs when `net` is not of the architecture `train` names.
    pub fn starting_from(herding: HerdingParams, train: TrainParams, seed: u64, net: QFunction) -> Result<Self, String> {
        let mut learner = Self::new(herding, train, seed);
        let want = learner.net().layout();
        if net.layout() != want {
            return Err(format!("the network to start from is a {:?}; this training fits a {want:?}", net.layout()));
        }
        let (h, t) = (&learner.herding, &learner.train);
        learner.method = match net {
            QFunction::Paper(net) => Method::Paper(Box::new(Paper::new(net, t))),
            QFunction::Sets(net) => Method::Deep(Box::new(DeepQ::new(net, h, t))),
            QFunction::Team(net) => Method::Team(Box::new(TeamQ::new(net, h, t))),
        };
        Ok(learner)
    }

    /// Validates the network it starts from (a learner made by [`Learner::starting_from`],
    /// before its first episode), so that a fine-tuning keeps the network it started from
    /// unless training finds a better one.
    pub fn validate_start(&mut self) {
        if self.next_episode > 0 || self.train.validate_every == 0 {
            return;
        }
        let (h, t, seed, worlds) = (&self.herding, &self.train, self.seed, &self.worlds);
        match &mut self.method {
            Method::Paper(_) => {}
            Method::Deep(d) => {
                d.validate(h, t, seed, 0, worlds);
            }
            Method::Team(d) => {
                d.validate(h, t, seed, 0, worlds);
            }
        }
    }

    /// The learner validating in the worlds of `worlds` (the point world by default): the
    /// world it is trained in.
    pub fn with_worlds(mut self, worlds: Worlds) -> Self {
        self.worlds = worlds;
        self
    }

    /// The worlds its validations run in.
    pub fn worlds(&self) -> &Worlds {
        &self.worlds
    }

    /// The network to keep, with its layout, as a Q-file holds it: the paper's last network,
    /// or the learner's best validated one (its last when it validates nothing).
    pub fn model(&self) -> QModel {
        let net = match &self.method {
            Method::Paper(m) => QFunction::Paper(m.net.clone()),
            Method::Deep(d) => QFunction::Sets(d.chosen().clone()),
            Method::Team(d) => QFunction::Team(d.chosen().clone()),
        };
        QModel { net, followers: self.herding.followers, leaders: self.herding.leaders, sort_followers: self.train.sort_followers }
    }

    /// The online network: what the leaders act on while training.
    pub fn net(&self) -> QFunction {
        match &self.method {
            Method::Paper(m) => QFunction::Paper(m.net.clone()),
            Method::Deep(d) => QFunction::Sets(d.net.clone()),
            Method::Team(d) => QFunction::Team(d.net.clone()),
        }
    }

    /// Every validation so far (the learner's method only).
    pub fn validations(&self) -> &[Validation] {
        match &self.method {
            Method::Paper(_) => &[],
            Method::Deep(d) => &d.history,
            Method::Team(d) => &d.history,
        }
    }

    /// Every validation of the averaged network so far (the learner's method only).
    pub fn average_validations(&self) -> &[Validation] {
        match &self.method {
            Method::Paper(_) => &[],
            Method::Deep(d) => &d.average_history,
            Method::Team(d) => &d.average_history,
        }
    }

    /// The best validation so far, that of the network [`Learner::model`] returns.
    pub fn best_validation(&self) -> Option<Validation> {
        match &self.method {
            Method::Paper(_) => None,
            Method::Deep(d) => d.best_validation(),
            Method::Team(d) => d.best_validation(),
        }
    }

    /// Episodes fitted so far; also the weight version.
    pub fn episodes_fitted(&self) -> u64 {
        self.next_episode
    }

    /// Transitions received so far from each leader.
    pub fn received(&self) -> &[u64] {
        &self.received
    }

    /// Samples in the training set.
    pub fn samples(&self) -> usize {
        match &self.method {
            Method::Paper(m) => m.samples.len(),
            Method::Deep(d) => d.samples(),
            Method::Team(d) => d.samples(),
        }
    }

    /// Episodes with some but not all transitions in.
    pub fn pending_episodes(&self) -> usize {
        self.pending.len()
    }

    /// The herding parameters it was made for.
    pub fn herding(&self) -> &HerdingParams {
        &self.herding
    }

    /// The training parameters it was made for.
    pub fn train_params(&self) -> &TrainParams {
        &self.train
    }

    /// Takes one transition. Returns the fits it made possible: an episode is fitted once all its
    /// transitions are in and every earlier episode was fitted, so the result does not depend on
    /// the order in which the transitions of different episodes arrive.
    pub fn observe(&mut self, t: Transition) -> Result<Vec<FitReport>, LearnerError> {
        let (horizon, leaders) = (self.herding.horizon, self.herding.leaders);
        if t.leader >= leaders {
            return Err(LearnerError::Malformed(format!("leader {} but the scenario has {leaders} leaders", t.leader)));
        }
        if t.tick >= horizon {
            return Err(LearnerError::Malformed(format!("tick {} but episodes last {horizon} ticks", t.tick)));
        }
        if t.input.len() != self.herding.input_len() {
            return Err(LearnerError::Malformed(format!("input of {} numbers, expected {}", t.input.len(), self.herding.input_len())));
        }
        if !t.reward.is_finite() || t.input.iter().any(|v| !v.is_finite()) {
            return Err(LearnerError::Malformed(format!("non-finite number in episode {} tick {}", t.episode, t.tick)));
        }
        if t.episode < self.next_episode {
            return Err(LearnerError::Stale { episode: t.episode });
        }
        let buf = self.pending.entry(t.episode).or_insert_with(|| EpisodeBuffer { steps: vec![vec![None; horizon]; leaders], received: 0 });
        let slot = &mut buf.steps[t.leader][t.tick];
        if slot.is_some() {
            return Err(LearnerError::Duplicate { episode: t.episode, leader: t.leader, tick: t.tick });
        }
        if t.action >= HEADINGS {
            return Err(LearnerError::Malformed(format!("heading {} in episode {} tick {}", t.action, t.episode, t.tick)));
        }
        *slot = Some((t.input, t.reward, t.action));
        buf.received += 1;
        self.received[t.leader] += 1;
        let mut fits = vec![];
        while let Some(buf) = self.pending.get(&self.next_episode) {
            if buf.received < horizon * leaders {
                break;
            }
            let buf = self.pending.remove(&self.next_episode).unwrap_or_default();
            fits.push(self.fit_episode(buf));
        }
        Ok(fits)
    }

    fn fit_episode(&mut self, buf: EpisodeBuffer) -> FitReport {
        let leaders = buf.steps.len();
        let (h, t, episode) = (&self.herding, &self.train, self.next_episode);
        let (loss, returns, validation) = match &mut self.method {
            Method::Paper(m) => {
                let (loss, returns) = m.fit_episode(buf.steps, h, t, episode, &mut self.rng);
                (loss, returns, None)
            }
            Method::Deep(d) => {
                if episode == 0 && t.demonstrations > 0 && h.leaders == 1 {
                    d.add_demonstrations(&super::demonstrations(h, t, self.seed), t);
                }
                fit_double_q(d, buf.steps, h, t, episode, &mut self.rng, (self.seed, &self.worlds), true)
            }
            Method::Team(d) => fit_double_q(d, buf.steps, h, t, episode, &mut self.rng, (self.seed, &self.worlds), false),
        };
        self.next_episode += 1;
        FitReport {
            episode: self.next_episode - 1,
            episode_return: returns / leaders as f64,
            loss,
            samples: self.samples(),
            version: self.next_episode,
            validation,
        }
    }
}

/// One whole episode (every leader's steps) into a double-DQN learner, with the search bound's
/// advice and the hindsight copies when `set_network` (the set network's raw-state inputs, which
/// both read) and `t.advice_every` and `t.hindsight` ask for them,
/// then a fit, the target network's sync and a validation when `episode` ends their periods;
/// returns (loss, summed return, validation). A validation runs on the stream of the run's
/// seed in its worlds.
#[allow(clippy::too_many_arguments)]
fn fit_double_q<N: BatchQNet>(
    d: &mut DoubleQ<N>,
    steps: Vec<Vec<Option<Step>>>,
    h: &HerdingParams,
    t: &TrainParams,
    episode: u64,
    rng: &mut Rng,
    (seed, worlds): (u64, &Worlds),
    set_network: bool,
) -> (f64, f64, Option<Validation>) {
    let mut returns = 0.0;
    for (leader, steps) in steps.into_iter().enumerate() {
        let steps: Vec<Step> = steps.into_iter().flatten().collect();
        let rewards: Vec<f64> = steps.iter().map(|s| s.1).collect();
        let actions: Vec<usize> = steps.iter().map(|s| s.2).collect();
        let inputs: Vec<Vec<f64>> = steps.into_iter().map(|s| s.0).collect();
        returns += rewards.iter().sum::<f64>();
        // the bound's advice on the states of every `advice_every`-th episode (one leader)
        let advised = set_network && leader == 0 && h.leaders == 1 && t.advice_every > 0 && episode.is_multiple_of(t.advice_every as u64);
        let advice = advised.then(|| super::advise(&inputs, h));
        d.add_advised_episode(leader, &inputs, &actions, advice.as_deref(), &rewards, t);
        if set_network {
            for copy in super::hindsight::relabel(&inputs, h, t, rng) {
                d.add_episode(leader, &copy.inputs, &actions, &copy.rewards, t);
            }
        }
    }
    let loss = d.fit(h, t, episode, rng);
    let done = episode + 1;
    if done.is_multiple_of(t.target_sync_episodes as u64) {
        d.sync_target();
    }
    let due = t.validate_every > 0 && (done.is_multiple_of(t.validate_every as u64) || done == t.episodes as u64);
    (loss, returns, due.then(|| d.validate(h, t, seed, done, worlds)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TargetKind;

    fn small() -> (HerdingParams, TrainParams) {
        (HerdingParams { horizon: 12, ..Default::default() }, TrainParams { fit_steps: 5, batch: 8, ..TrainParams::paper() })
    }

    fn episode(h: &HerdingParams, e: u64, leader: usize) -> Vec<Transition> {
        (0..h.horizon)
            .map(|tick| Transition {
                episode: e,
                leader,
                tick,
                action: tick % 8,
                input: vec![e as f64 + tick as f64 * 0.01; h.input_len()],
                reward: 0.01 * tick as f64,
            })
            .collect()
    }

    #[test]
    fn hindsight_adds_a_relabelled_copy_of_every_episode_to_the_replay() {
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams { horizon: 12, anchor_region: Some(region), ..Default::default() };
        let t = TrainParams { fit_steps: 2, batch: 8, validate_every: 0, ..TrainParams::default() };
        let fitted = |t: &TrainParams| {
            let mut l = Learner::new(h.clone(), t.clone(), 1);
            for e in 0..2 {
                for tr in episode(&h, e, 0) {
                    l.observe(tr).unwrap();
                }
            }
            (l.samples(), l.net())
        };
        let (plain, plain_net) = fitted(&t);
        let (relabelled, relabelled_net) = fitted(&TrainParams { hindsight: 1, ..t.clone() });
        assert_eq!((plain, relabelled), (2 * 11, 4 * 11), "11 labelled ticks an episode, twice with a copy");
        assert_ne!(plain_net, relabelled_net);
    }

    #[test]
    fn demonstrations_stay_in_the_replay_and_the_margin_teaches_their_headings() {
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams {
            horizon: 30,
            anchor_region: Some(region),
            leader_start_rule: crate::model::LeaderStartRule::Behind,
            ..Default::default()
        };
        let t = TrainParams {
            episodes: 12,
            fit_steps: 40,
            batch: 32,
            validate_every: 0,
            replay_capacity: 50,
            demonstrations: 6,
            demonstration_share: 1.0,
            ..TrainParams::default()
        };
        let demos = crate::learn::demonstrations(&h, &t, 2);
        // the share of the demonstrated headings the trained network takes greedily
        let agreement = |t: &TrainParams| {
            let l = crate::learn::train_in_process(&h, t, 2, 1, |_| {});
            let Method::Deep(d) = &l.method else { panic!("a set network") };
            // 6 demonstrations of 29 labelled ticks kept, beside a full replay of 50
            assert_eq!((d.demonstration_samples(), l.samples()), (6 * 29, 6 * 29 + 50));
            let (net, mut buf) = (l.net(), vec![]);
            let (mut same, mut all) = (0, 0);
            for demo in &demos {
                let hd = HerdingParams { anchor: demo.anchor, ..h.clone() };
                for (input, &a) in demo.inputs.iter().zip(&demo.actions) {
                    let s = crate::model::ArenaState::from_input(input, h.followers, h.leaders);
                    let view = crate::nets::q_view(&s, false, hd.anchor);
                    same += usize::from(crate::model::argmax(&net.heading_values(&view, 0, &hd, &mut buf)) == a);
                    all += 1;
                }
            }
            (same as f64 / all as f64, net)
        };
        let (td, td_net) = agreement(&t);
        let (margin, _) = agreement(&TrainParams { demonstration_margin: 0.5, ..t.clone() });
        let (_, none_net) = agreement(&TrainParams { demonstration_share: 0.0, ..t.clone() });
        // drawn from, the demonstrations change the fit; the margin makes their headings the
        // network's own
        assert_ne!(td_net, none_net);
        assert!(margin > 0.6 && margin > td + 0.3, "margin {margin}, temporal differences alone {td}");
    }

    #[test]
    fn every_advice_every_th_episode_is_advised() {
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams { horizon: 30, anchor_region: Some(region), ..Default::default() };
        let t = TrainParams {
            episodes: 12,
            fit_steps: 4,
            batch: 16,
            validate_every: 0,
            demonstration_margin: 0.5,
            advice_every: 3,
            ..TrainParams::default()
        };
        let trained = |t: &TrainParams| {
            let l = crate::learn::train_in_process(&h, t, 2, 1, |_| {});
            let Method::Deep(d) = &l.method else { panic!("a set network") };
            (d.advised_samples(), l.samples(), l.net())
        };
        let (advised, samples, net) = trained(&t);
        // episodes 0, 3, 6 and 9, 29 labelled ticks each
        assert_eq!((advised, samples), (4 * 29, 12 * 29));
        let (none, _, alone) = trained(&TrainParams { advice_every: 0, ..t.clone() });
        assert_eq!(none, 0);
        assert_ne!(net, alone);
    }

    #[test]
    fn interleaved_arrival_gives_the_same_weights_as_in_order() {
        let (h, t) = small();
        let mut a = Learner::new(h.clone(), t.clone(), 3);
        let mut b = Learner::new(h.clone(), t.clone(), 3);
        for e in 0..3 {
            for tr in episode(&h, e, 0) {
                a.observe(tr).unwrap();
            }
        }
        // b receives episode 2 first, then 1 and 0 interleaved
        let (e0, e1, e2) = (episode(&h, 0, 0), episode(&h, 1, 0), episode(&h, 2, 0));
        for tr in e2 {
            assert!(b.observe(tr).unwrap().is_empty());
        }
        let mut fits = vec![];
        for (x, y) in e1.into_iter().zip(e0) {
            fits.extend(b.observe(x).unwrap());
            fits.extend(b.observe(y).unwrap());
        }
        assert_eq!(fits.iter().map(|f| f.episode).collect::<Vec<_>>(), vec![0, 1, 2]);
        assert_eq!(a, b);
    }

    #[test]
    fn duplicates_and_malformed_transitions_are_refused() {
        let (h, t) = small();
        let mut l = Learner::new(h.clone(), t, 1);
        let tr = episode(&h, 0, 0).remove(3);
        l.observe(tr.clone()).unwrap();
        assert_eq!(l.observe(tr.clone()), Err(LearnerError::Duplicate { episode: 0, leader: 0, tick: 3 }));
        let mut bad = tr.clone();
        bad.leader = 1;
        assert!(matches!(l.observe(bad), Err(LearnerError::Malformed(m)) if m.contains("leader 1")));
        let mut bad = tr.clone();
        bad.tick = 4;
        bad.reward = f64::NAN;
        assert!(matches!(l.observe(bad), Err(LearnerError::Malformed(_))));
        assert_eq!(l.received(), &[1]);
    }

    #[test]
    fn labels_are_lambda_sums() {
        let (h, t) = small();
        let mut l = Learner::new(h.clone(), t, 1);
        for tr in episode(&h, 0, 0) {
            l.observe(tr).unwrap();
        }
        // rewards 0.00, 0.01, ... 0.11; lambda 10
        let want: f64 = (0..10).map(|k| 0.01 * k as f64).sum();
        let Method::Paper(m) = &l.method else { panic!("the paper's method") };
        assert!((m.samples[0].partial - want).abs() < 1e-12);
        let want_last: f64 = 0.11;
        assert!((m.samples[11].partial - want_last).abs() < 1e-12);
        assert!(m.samples.iter().all(|s| s.bootstrap.is_none()));
        assert!(matches!(l.observe(episode(&h, 0, 0).remove(0)), Err(LearnerError::Stale { episode: 0 })));
    }

    #[test]
    fn bounded_replay_keeps_capacity_and_bootstrap_targets_exist() {
        let (h, mut t) = small();
        t.replay_capacity = 20;
        t.target = TargetKind::Bootstrapped;
        let mut l = Learner::new(h.clone(), t, 1);
        for e in 0..4 {
            for tr in episode(&h, e, 0) {
                l.observe(tr).unwrap();
            }
        }
        assert_eq!(l.samples(), 20);
        let Method::Paper(m) = &l.method else { panic!("the paper's method") };
        assert!(m.samples.iter().any(|s| s.bootstrap.is_some()));
    }

    #[test]
    fn state_round_trips_through_json() {
        let (h, t) = small();
        let mut l = Learner::new(h.clone(), t, 1);
        for tr in episode(&h, 0, 0).into_iter().chain(episode(&h, 1, 0).into_iter().take(4)) {
            l.observe(tr).unwrap();
        }
        let text = serde_json::to_string(&l).unwrap();
        let back: Learner = serde_json::from_str(&text).unwrap();
        assert_eq!(back, l);
    }
}
