//! How training runs: [`TrainParams`] (the paper's protocol and this project's learner) and the
//! choices it names: the network, the target, the optimiser.
//!
//! ```
//! let t = agents::model::TrainParams::paper();
//! assert_eq!(t.network, agents::model::NetworkKind::Paper);
//! t.validate().unwrap();
//! ```

use super::params::{bad, positive, InvalidParam};
use serde::{Deserialize, Serialize};

/// The optimiser that fits the Q-network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimiserKind {
    /// Plain stochastic gradient descent.
    Sgd,
    /// Adam (Kingma & Ba) with beta1 0.9, beta2 0.999, eps 1e-8.
    Adam,
}

/// The regression target of a training sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TargetKind {
    /// The paper's: the lambda-step sum of rewards (a Monte Carlo label).
    LambdaReturn,
    /// Beyond the paper: the n-step sum plus the target network's value at t+n (bootstrapped).
    Bootstrapped,
    /// Off-policy n-step Q-learning: the discounted sum of `n_step` rewards plus the target
    /// network's value of the heading the online network prefers at t+n (double DQN), through
    /// the time limit. Needs `network = "sets"` or `"team"`.
    GreedyNStep,
}

/// The Q-function's architecture and input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NetworkKind {
    /// The paper's: 2F + 2L raw coordinates, one tanh hidden layer, one output evaluated at each
    /// candidate leader position (eq. 5).
    Paper,
    /// A permutation-invariant, leader-centric encoder (a shared layer per follower, mean and
    /// max pooling; the arena mirrored so that the anchor lies in its lower-left quarter) and one
    /// output per heading.
    Sets,
    /// Several leaders, one network shared by all (parameter sharing), each leader deciding
    /// from its own view: the followers and the other leaders within delta of it, each as a
    /// permutation-invariant set ([`crate::nets`]); the team's reward; one output per heading.
    Team,
}

/// How the training protocol runs (paper section 2.3 and the model's choices (docs/model.md)).
///
/// The defaults are this project's learner (`network = "sets"`, `target = "greedy-n-step"`);
/// [`TrainParams::paper`] is the paper's protocol exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainParams {
    /// Number of training episodes.
    pub episodes: usize,
    /// Episodes played side by side per round (`swarm train` runs this many arenas; `run.arenas`
    /// is what `swarm run` and `swarm stress` use). The leaders of a round act on the network
    /// fitted after every episode of the rounds before.
    pub arenas: usize,
    /// Probability that every action of an episode is random.
    pub random_episode_prob: f64,
    /// Probability that a training episode starts with every robot uniform over the arena
    /// instead of in the start regions ([`crate::learn::train_start`]).
    pub wide_start_prob: f64,
    /// Per-tick exploration probability of the epsilon-greedy episodes (after the decay).
    pub epsilon: f64,
    /// Exploration probability of episode 0; it falls linearly to `epsilon` over
    /// `epsilon_decay_episodes` episodes (0: `epsilon` throughout, the paper).
    pub epsilon_start: f64,
    /// Episodes over which the exploration falls from `epsilon_start` to `epsilon`.
    pub epsilon_decay_episodes: usize,
    /// Longest run of an exploring tick: 1 is epsilon-greedy; N > 1 holds each random heading
    /// for a duration drawn with P(n) proportional to n^-2 on 1..=N (epsilon-z-greedy,
    /// [`crate::learn::Explorer`]).
    pub explore_hold: usize,
    /// With H > 0 the greedy choice of a training leader, and the policy its validations play,
    /// is the network with a lookahead: each heading held H ticks in the ideal model and valued
    /// by its shaped rewards and the network's value at the end, or the network's own value if
    /// larger ([`crate::policy::Lookahead`]; expert iteration, the network learning the values of
    /// the policy it is played with, `lookahead:Q.json`). 0: the network's own greedy heading.
    /// One leader.
    pub lookahead_hold: usize,
    /// Minibatch updates after every episode.
    pub fit_steps: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Optimiser step size.
    pub learning_rate: f64,
    /// Step size of the last episode (`greedy-n-step`): it falls linearly from `learning_rate`.
    pub learning_rate_end: f64,
    /// Which optimiser.
    pub optimiser: OptimiserKind,
    /// The Q-function's architecture.
    pub network: NetworkKind,
    /// Hidden units: the paper's tanh layer, or the layer after the pooling of `sets`.
    pub hidden: usize,
    /// Units of the per-follower layer of `sets`.
    pub embed: usize,
    /// Regression target (the paper: `lambda-return`).
    pub target: TargetKind,
    /// Episodes between target-network refreshes (bootstrapped targets only).
    pub target_sync_episodes: usize,
    /// Bound on the training set; 0 keeps every sample (the paper).
    pub replay_capacity: usize,
    /// Feed followers to the paper's Q-network sorted by distance to the anchor (beyond the paper).
    pub sort_followers: bool,
    /// Rewards summed before bootstrapping (`greedy-n-step`).
    pub n_step: usize,
    /// Discount per tick (`greedy-n-step`).
    pub discount: f64,
    /// Width of the Huber loss's quadratic part (`greedy-n-step`; the paper: squared error).
    pub huber: f64,
    /// Weight of the farthest follower's squared distance in the potential of the shaped reward
    /// (`greedy-n-step`): r = Phi(s) - discount Phi(s') + bonus, Phi = J + w max_j C(f_j).
    pub shaping_max: f64,
    /// Reward for every tick that ends with every follower within the success radius.
    pub success_bonus: f64,
    /// Penalty per tick for the followers left against a wall away from the anchor
    /// (`greedy-n-step`; the paper's suggestion for anchors off the edges): `wall_penalty` times
    /// the fraction of followers that end the tick within `wall_margin` of a wall and outside the
    /// success radius (0: none).
    pub wall_penalty: f64,
    /// Distance from a wall within which a follower counts for `wall_penalty`, metres.
    pub wall_margin: f64,
    /// Relabelled copies of every training episode (hindsight experience replay; a
    /// goal-conditioned `sets` network only): each copy takes the followers' centre at one of
    /// its ticks as its anchor, the last tick's for the first copy (0: none).
    pub hindsight: usize,
    /// Episodes of the search bound ([`crate::policy::SearchBound`], one leader, the known
    /// model) that the learner plays before its first fit and keeps in its replay for good
    /// (learning from demonstrations, after Hester et al. 2018, "Deep Q-learning from
    /// Demonstrations"; a `sets` network only; 0: none).
    pub demonstrations: usize,
    /// Share of every minibatch drawn from the demonstrations (when there are any).
    pub demonstration_share: f64,
    /// Margin of the large-margin loss on the samples the search bound demonstrated or advised:
    /// the bound's heading's value is pushed above every other's plus this margin (0: the
    /// temporal-difference loss alone).
    pub demonstration_margin: f64,
    /// Every `advice_every`-th training episode the learner asks the search bound for its
    /// heading at each state its leader visited, and the large-margin loss lifts that heading on
    /// those samples (DAgger-style imitation on the learner's own states; a `sets` network, one
    /// leader, `demonstration_margin` > 0; 0: none).
    pub advice_every: usize,
    /// Step of the exponential moving average of the online network's parameters, per update
    /// (`greedy-n-step`; 0: none). The averaged network is validated beside the online one
    /// and may be the one kept.
    pub average_rate: f64,
    /// Episodes between validations of the online network (0: none; the last network is kept).
    /// The learner keeps the network that validated best and writes it as the Q-network.
    pub validate_every: usize,
    /// Validation episodes, from a stream disjoint from training and evaluation starts.
    pub validation_episodes: usize,
    /// Ticks of each validation episode (success is counted at `herding.horizon` and here).
    pub validation_horizon: usize,
    /// A Q-file whose network the training starts from instead of random weights (fine-tuning,
    /// e.g. in rapier discs a network trained in the ideal model); none: random weights.
    pub init: Option<String>,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            episodes: 4000,
            arenas: 4,
            random_episode_prob: 0.0,
            wide_start_prob: 0.0,
            epsilon: 0.05,
            epsilon_start: 1.0,
            explore_hold: 1,
            lookahead_hold: 0,
            epsilon_decay_episodes: 1000,
            fit_steps: 25,
            batch: 64,
            learning_rate: 5e-4,
            learning_rate_end: 5e-5,
            optimiser: OptimiserKind::Adam,
            network: NetworkKind::Sets,
            hidden: 64,
            embed: 32,
            target: TargetKind::GreedyNStep,
            target_sync_episodes: 10,
            replay_capacity: 100_000,
            sort_followers: false,
            n_step: 5,
            discount: 0.97,
            huber: 1.0,
            shaping_max: 1.0,
            success_bonus: 0.05,
            wall_penalty: 0.0,
            wall_margin: 0.2,
            hindsight: 0,
            demonstrations: 0,
            demonstration_share: 0.25,
            demonstration_margin: 0.0,
            advice_every: 0,
            average_rate: 0.002,
            validate_every: 100,
            validation_episodes: 200,
            validation_horizon: 300,
            init: None,
        }
    }
}

impl TrainParams {
    /// The paper's protocol (section 2.3 and docs/model.md): Monte Carlo lambda-return labels of the
    /// exploring behaviour, every sample kept, the 2F+2L-10-1 network.
    pub fn paper() -> Self {
        Self {
            arenas: 1,
            random_episode_prob: 0.25,
            epsilon: 0.25,
            epsilon_start: 0.25,
            epsilon_decay_episodes: 0,
            fit_steps: 50,
            learning_rate: 1e-3,
            learning_rate_end: 1e-3,
            network: NetworkKind::Paper,
            hidden: 10,
            target: TargetKind::LambdaReturn,
            target_sync_episodes: 50,
            replay_capacity: 0,
            validate_every: 0,
            ..Self::default()
        }
    }

    /// The exploration probability of training episode `episode`.
    pub fn epsilon_at(&self, episode: u64) -> f64 {
        if self.epsilon_decay_episodes == 0 {
            return self.epsilon;
        }
        let f = (episode as f64 / self.epsilon_decay_episodes as f64).min(1.0);
        self.epsilon_start + (self.epsilon - self.epsilon_start) * f
    }

    /// The step size of training episode `episode` (`greedy-n-step`).
    pub fn learning_rate_at(&self, episode: u64) -> f64 {
        let f = (episode as f64 / self.episodes.max(1) as f64).min(1.0);
        self.learning_rate + (self.learning_rate_end - self.learning_rate) * f
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        for (name, p) in [
            ("random_episode_prob", self.random_episode_prob),
            ("epsilon", self.epsilon),
            ("epsilon_start", self.epsilon_start),
            ("wide_start_prob", self.wide_start_prob),
            ("discount", self.discount),
            ("average_rate", self.average_rate),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(bad(name, p, "a probability in [0, 1]"));
            }
        }
        if self.arenas == 0 {
            return Err(bad("arenas", self.arenas, "at least 1"));
        }
        if self.explore_hold == 0 {
            return Err(bad("explore_hold", self.explore_hold, "at least 1 (1: epsilon-greedy, one tick per exploring choice)"));
        }
        positive("learning_rate", self.learning_rate)?;
        positive("learning_rate_end", self.learning_rate_end)?;
        if self.batch == 0 {
            return Err(bad("batch", self.batch, "at least 1"));
        }
        if self.hidden == 0 {
            return Err(bad("hidden", self.hidden, "at least 1"));
        }
        if self.target != TargetKind::LambdaReturn && self.target_sync_episodes == 0 {
            return Err(bad("target_sync_episodes", self.target_sync_episodes, "at least 1"));
        }
        let deep = self.network != NetworkKind::Paper;
        if deep != (self.target == TargetKind::GreedyNStep) {
            return Err(bad(
                "target",
                self.target,
                "network = \"sets\" or \"team\" learns with target = \"greedy-n-step\", the paper's network with lambda-return or bootstrapped",
            ));
        }
        if deep {
            if self.embed == 0 {
                return Err(bad("embed", self.embed, "at least 1"));
            }
            if self.n_step == 0 {
                return Err(bad("n_step", self.n_step, "at least 1"));
            }
            positive("huber", self.huber)?;
            for (name, v) in [
                ("shaping_max", self.shaping_max),
                ("success_bonus", self.success_bonus),
                ("wall_penalty", self.wall_penalty),
                ("wall_margin", self.wall_margin),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(bad(name, v, "must be a finite number >= 0"));
                }
            }
            if self.replay_capacity == 0 {
                return Err(bad("replay_capacity", self.replay_capacity, "greedy-n-step needs a bounded replay (>= 1)"));
            }
        }
        if self.hindsight > 0 && self.network != NetworkKind::Sets {
            return Err(bad("hindsight", self.hindsight, "0: relabelling needs network = \"sets\""));
        }
        if self.demonstrations > 0 && self.network != NetworkKind::Sets {
            return Err(bad("demonstrations", self.demonstrations, "0: demonstrations need network = \"sets\""));
        }
        if !(0.0..=1.0).contains(&self.demonstration_share) {
            return Err(bad("demonstration_share", self.demonstration_share, "a share of the minibatch in [0, 1]"));
        }
        if !(self.demonstration_margin.is_finite() && self.demonstration_margin >= 0.0) {
            return Err(bad("demonstration_margin", self.demonstration_margin, "must be a finite number >= 0"));
        }
        if self.advice_every > 0 && (self.network != NetworkKind::Sets || self.demonstration_margin <= 0.0) {
            return Err(bad(
                "advice_every",
                self.advice_every,
                "0: the bound's advice needs network = \"sets\" and demonstration_margin > 0",
            ));
        }
        if self.validate_every > 0 && (self.validation_episodes == 0 || self.validation_horizon == 0) {
            return Err(bad("validation_episodes", self.validation_episodes, "validation needs episodes >= 1 and validation_horizon >= 1"));
        }
        Ok(())
    }
}
