//! The team's learner (`network = "team"`): n-step double Q-learning of one [`TeamNet`] shared by
//! every leader (parameter sharing), each leader's samples labelled with the team's reward.
//!
//! Training is centralised, execution is not: the replay keeps the whole state of each tick (the
//! transitions carry it, as for one leader), and a sample of leader i is encoded as leader i's
//! view of that state ([`crate::team::leader_view`]) when it is drawn, so the network only ever
//! sees a leader's view, at t and at the state it bootstraps from. Everything else is
//! [`crate::dqn`]'s method: a bounded replay, Huber loss towards the target network's value of the
//! heading the online network prefers, a falling step size, a moving average of the parameters,
//! and validation of both networks on a stream of its own, keeping the best.

use crate::dqn::{n_step_label, validation_start, Replay, Validation};
use crate::model::{self, ArenaState, HEADINGS};
use crate::params::{HerdingParams, TrainParams};
use crate::rng::Rng;
use crate::setnet::{Adam, Frame};
use crate::team::{TeamActivations, TeamNet, TeamScratch, TeamViews};
use serde::{Deserialize, Serialize};

/// Runs `net` greedily, every leader on its own view, from `validation_episodes` validation
/// starts of `seed` with the ideal model (one batched forward pass per tick).
pub fn validate_team(net: &TeamNet, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64) -> Validation {
    let n = t.validation_episodes;
    let mut states: Vec<ArenaState> = (0..n as u64).map(|e| validation_start(h, seed, e)).collect();
    let j0: Vec<f64> = states.iter().map(|s| model::mean_cost(&s.followers, h.anchor)).collect();
    let frame = Frame::of(h);
    let mut views = TeamViews::default();
    let mut act = TeamActivations::default();
    let mut headings = vec![0; h.leaders];
    let ticks = t.validation_horizon.max(h.horizon);
    let all_in = |states: &[ArenaState]| states.iter().filter(|s| model::herded_fraction(&s.followers, h) == 1.0).count() as f64 / n as f64;
    let (mut success, mut success_long, mut j_ratio) = (0.0, 0.0, 0.0);
    for tick in 1..=ticks {
        views.clear();
        for s in &states {
            for leader in 0..h.leaders {
                views.push(s, leader, h, frame);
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

/// Buffers of a fit, kept between fits; not part of the learner's state.
#[derive(Debug, Clone, Default)]
struct Work {
    now: TeamViews,
    next: TeamViews,
    act: TeamActivations,
    act_next: TeamActivations,
    act_target: TeamActivations,
    scratch: TeamScratch,
    grad: Vec<f32>,
    dq: Vec<f32>,
}

impl PartialEq for Work {
    fn eq(&self, _: &Self) -> bool {
        true // scratch space: any two are alike
    }
}

/// The state of the team's learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeamQ {
    /// The online network (what the leaders act on while training).
    pub net: TeamNet,
    target: TeamNet,
    adam: Adam,
    replay: Replay,
    average: TeamNet,
    best: Option<(TeamNet, Validation)>,
    /// Every validation of the online network so far.
    pub history: Vec<Validation>,
    /// Every validation of the averaged network so far.
    pub average_history: Vec<Validation>,
    #[serde(skip)]
    work: Work,
}

impl TeamQ {
    /// A fresh learner state around `net`.
    pub fn new(net: TeamNet, h: &HerdingParams, t: &TrainParams) -> Self {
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
    pub fn chosen(&self) -> &TeamNet {
        self.best.as_ref().map(|b| &b.0).unwrap_or(&self.net)
    }

    /// The best validation so far.
    pub fn best_validation(&self) -> Option<Validation> {
        self.best.as_ref().map(|b| b.1)
    }

    /// Adds one leader's episode (per tick: the whole state, the heading taken, the team's reward).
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
        let stride = self.replay.stride;
        let mut total = 0.0;
        let mut picks = Vec::with_capacity(batch);
        for _ in 0..t.fit_steps {
            picks.clear();
            picks.extend((0..batch).map(|_| rng.below(n)));
            w.now.clear();
            w.next.clear();
            for &i in &picks {
                let leader = self.replay.leader[i] as usize;
                w.now.push_raw(&self.replay.state[i * stride..(i + 1) * stride], h.followers, leader, h, frame);
                w.next.push_raw(&self.replay.next_state[i * stride..(i + 1) * stride], h.followers, leader, h, frame);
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
        }
        total / t.fit_steps.max(1) as f64
    }

    /// Copies the online network into the target network.
    pub fn sync_target(&mut self) {
        self.target.clone_from(&self.net);
    }

    /// Validates the online network and the averaged one and keeps either if it is the best so
    /// far; returns the online network's validation.
    pub fn validate(&mut self, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64) -> Validation {
        let v = validate_team(&self.net, h, t, seed, episodes_fitted);
        self.history.push(v);
        if self.best.as_ref().is_none_or(|(_, b)| v.beats(b)) {
            self.best = Some((self.net.clone(), v));
        }
        if t.average_rate > 0.0 {
            let a = validate_team(&self.average, h, t, seed, episodes_fitted);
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
    fn fitting_moves_q_towards_the_labels_of_each_leader() {
        let h = HerdingParams { leaders: 2, followers: 6, ..Default::default() };
        let t = TrainParams { fit_steps: 300, batch: 8, discount: 0.0, network: crate::params::NetworkKind::Team, ..Default::default() };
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
        use crate::params::NetworkKind;
        use crate::qnet::{QFunction, QModel};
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
        let a = crate::train::train_in_process(&h, &t, 5, 2, |_| {});
        let b = crate::train::train_in_process(&h, &t, 5, 2, |_| {});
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
        assert!(matches!(QModel::from_file("x", f), Err(crate::qnet::QFileError::Corrupted(..))));
        // the layout round-trips through the weights' flat form
        let l = back.net.layout();
        assert_eq!(QFunction::from_flat(l, &back.net.flat()), Some(back.net.clone()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
