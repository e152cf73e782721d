//! Leader policies: greedy on a Q-network (eq. 5), the training exploration of the spec, and the
//! baselines: random, one-step greedy with the known model, "drive", and a planner.
//!
//! ```
//! use agents::policy::{Policy, Drive};
//! use agents::model::ArenaState;
//! use agents::params::HerdingParams;
//! use agents::rng::Rng;
//! let p = HerdingParams::default();
//! let s = ArenaState { leaders: vec![[2.8, 1.8]], followers: vec![[1.5, 1.0]] };
//! let mut d = Drive::new(p.clone());
//! let k = d.heading(&s, 0, &mut Rng::new(0));
//! assert_eq!(k, 5); // down-left, towards the point behind the flock
//! ```

use crate::model::{self, ArenaState, Vec2, HEADINGS};
use crate::params::{HerdingParams, TrainParams};
use crate::qnet::QModel;
use crate::rng::{Rng, Stream};
use serde::{Deserialize, Serialize};

/// A leader's decision rule: which heading leader `leader` takes in state `s`.
pub trait Policy {
    /// Short name for tables and traces.
    fn name(&self) -> String;
    /// The heading index in 0..8; `rng` is the only randomness it may use.
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize;
    /// The values the policy gave each heading at its last decision, if it scores headings.
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        None
    }
}

/// A boxed policy is a policy (so that the wrappers of [`crate::team`] take any built policy).
impl<P: Policy + ?Sized> Policy for Box<P> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize {
        (**self).heading(s, leader, rng)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        (**self).last_values()
    }
}

/// Index of the largest value; ties go to the lowest index.
pub fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (k, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = k;
        }
    }
    best
}

/// Index of the smallest value; ties go to the lowest index.
pub fn argmin(v: &[f64]) -> usize {
    let mut best = 0;
    for (k, &x) in v.iter().enumerate() {
        if x < v[best] {
            best = k;
        }
    }
    best
}

/// Uniformly random headings.
#[derive(Debug, Clone, Default)]
pub struct RandomPolicy;

impl Policy for RandomPolicy {
    fn name(&self) -> String {
        "random".into()
    }
    fn heading(&mut self, _s: &ArenaState, _leader: usize, rng: &mut Rng) -> usize {
        rng.below(HEADINGS)
    }
}

/// The state as the Q-network of `sort` sees it: followers ordered by distance to the anchor
/// when `sort` is set (beyond the paper), unchanged otherwise.
pub fn q_view(s: &ArenaState, sort: bool, anchor: Vec2) -> std::borrow::Cow<'_, ArenaState> {
    if !sort {
        return std::borrow::Cow::Borrowed(s);
    }
    let mut t = s.clone();
    t.followers.sort_by(|a, b| model::cost(*a, anchor).total_cmp(&model::cost(*b, anchor)));
    std::borrow::Cow::Owned(t)
}

/// Greedy on a Q-network (eq. 5).
#[derive(Debug, Clone)]
pub struct Greedy {
    model: QModel,
    p: HerdingParams,
    buf: Vec<f64>,
    last: [f64; HEADINGS],
    label: String,
}

impl Greedy {
    /// Greedy on `model`; errs when the model's layout does not fit `p`.
    pub fn new(model: QModel, p: HerdingParams, label: impl Into<String>) -> Result<Self, String> {
        model.check_layout(&p)?;
        Ok(Self { model, p, buf: vec![], last: [0.0; HEADINGS], label: label.into() })
    }

    /// The values of every heading of `leader` in `s`.
    pub fn values(&mut self, s: &ArenaState, leader: usize) -> [f64; HEADINGS] {
        let view = q_view(s, self.model.sort_followers, self.p.anchor);
        self.model.net.heading_values(&view, leader, &self.p, &mut self.buf)
    }

    /// Replaces the network (new weights from the learner).
    pub fn set_model(&mut self, model: QModel) {
        self.model = model;
    }

    /// The network in use.
    pub fn model(&self) -> &QModel {
        &self.model
    }
}

impl Policy for Greedy {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        self.last = self.values(s, leader);
        argmax(&self.last)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

/// The training exploration for one leader in one episode: with probability
/// `random_episode_prob` the whole episode is random, otherwise epsilon-greedy per tick with the
/// episode's epsilon ([`TrainParams::epsilon_at`]).
///
/// Its randomness is a pure function of (seed, episode, leader), so a leader process and the
/// in-process driver make the same choices.
#[derive(Debug, Clone)]
pub struct Explorer {
    rng: Rng,
    random_episode: bool,
    epsilon: f64,
}

impl Explorer {
    /// The explorer of `leader` in training episode `episode` of the run seeded `seed`.
    pub fn new(t: &TrainParams, seed: u64, episode: u64, leader: usize) -> Self {
        let mut rng = Rng::derive(Stream::Explore, seed, episode, leader as u64);
        let random_episode = rng.chance(t.random_episode_prob);
        Self { rng, random_episode, epsilon: t.epsilon_at(episode) }
    }

    /// True when every action of this episode is random.
    pub fn random_episode(&self) -> bool {
        self.random_episode
    }

    /// The heading for this tick: random, or what `greedy` says (called only when needed).
    pub fn choose(&mut self, greedy: impl FnOnce() -> usize) -> usize {
        if self.random_episode || self.rng.chance(self.epsilon) {
            self.rng.below(HEADINGS)
        } else {
            greedy()
        }
    }
}

/// The one-step greedy baseline with the known model: the heading that gives the lowest
/// J(t+2) (followers answer a leader's move a tick later), other leaders assumed to stand still.
#[derive(Debug, Clone)]
pub struct OneStep {
    p: HerdingParams,
    last: [f64; HEADINGS],
}

impl OneStep {
    /// The baseline for the world `p`.
    pub fn new(p: HerdingParams) -> Self {
        Self { p, last: [0.0; HEADINGS] }
    }
}

/// Followers after one tick of the known model with the leaders at `leaders`.
fn followers_after(followers: &[Vec2], leaders: &[Vec2], p: &HerdingParams, out: &mut Vec<Vec2>) {
    out.clear();
    out.extend(followers.iter().map(|&f| model::advance(f, model::follower_velocity(f, leaders, p), p)));
}

impl Policy for OneStep {
    fn name(&self) -> String {
        "one-step".into()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        let p = &self.p;
        let mut f1 = vec![];
        followers_after(&s.followers, &s.leaders, p, &mut f1);
        let mut leaders = s.leaders.clone();
        let mut f2 = vec![];
        let mut j = [0.0; HEADINGS];
        for (k, jk) in j.iter_mut().enumerate() {
            leaders[leader] = model::candidate(s.leaders[leader], k, p);
            followers_after(&f1, &leaders, p, &mut f2);
            *jk = model::mean_cost(&f2, p.anchor);
        }
        self.last = j.map(|v| -v);
        argmin(&j)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

/// "Drive": head for the point `offset` metres behind the followers' centre of mass, on the
/// far side from the anchor; once within two steps of it, head towards the anchor.
#[derive(Debug, Clone)]
pub struct Drive {
    p: HerdingParams,
    /// Distance behind the centre of mass, metres.
    pub offset: f64,
}

impl Drive {
    /// The baseline standing just inside delta behind the flock (offset delta - 0.05 m): the
    /// followers flee radially at their capped speed, so the further behind the leader stands,
    /// the more parallel to the anchor they run (measured: 1.45 m herds 10x better than 0.3 m).
    pub fn new(p: HerdingParams) -> Self {
        Self { offset: p.delta - 0.05, p }
    }
}

/// The heading whose direction is closest to `d` (largest dot product; ties to the lowest).
pub fn heading_towards(d: Vec2) -> usize {
    let dots: Vec<f64> = (0..HEADINGS)
        .map(|k| {
            let h = model::heading_dir(k);
            h[0] * d[0] + h[1] * d[1]
        })
        .collect();
    argmax(&dots)
}

impl Policy for Drive {
    fn name(&self) -> String {
        "drive".into()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        let n = s.followers.len() as f64;
        let c = s.followers.iter().fold([0.0, 0.0], |a, f| [a[0] + f[0] / n, a[1] + f[1] / n]);
        let a = self.p.anchor;
        let away = [c[0] - a[0], c[1] - a[1]];
        let norm = (away[0] * away[0] + away[1] * away[1]).sqrt().max(1e-12);
        let target = [c[0] + self.offset * away[0] / norm, c[1] + self.offset * away[1] / norm];
        let l = s.leaders[leader];
        let to_target = [target[0] - l[0], target[1] - l[1]];
        // Within two steps of the driving point the leader pushes towards the anchor; the
        // margin keeps it from turning back every other tick as the flock moves off.
        if (to_target[0].powi(2) + to_target[1].powi(2)).sqrt() <= 2.0 * self.p.leader_speed * self.p.dt {
            heading_towards([-away[0], -away[1]])
        } else {
            heading_towards(to_target)
        }
    }
}

/// A planner with the known model: exhaustive search over `depth` macro-steps, each holding one
/// of the 8 headings for `hold` ticks, scoring J one tick after the sequence (followers lag a
/// tick); the first heading of the best sequence is taken. Other leaders are assumed to stand
/// still. An estimate of what is achievable, not a learned policy.
#[derive(Debug, Clone)]
pub struct Planner {
    p: HerdingParams,
    /// Macro-steps searched (8^depth sequences).
    pub depth: usize,
    /// Ticks each macro-step holds its heading.
    pub hold: usize,
    last: [f64; HEADINGS],
}

impl Planner {
    /// A planner of `depth` macro-steps of `hold` ticks each.
    pub fn new(p: HerdingParams, depth: usize, hold: usize) -> Self {
        Self { p, depth: depth.max(1), hold: hold.max(1), last: [0.0; HEADINGS] }
    }

    fn search(&self, leaders: &mut Vec<Vec2>, followers: &[Vec2], leader: usize, level: usize) -> f64 {
        let p = &self.p;
        if level == self.depth {
            let mut f = vec![];
            followers_after(followers, leaders, p, &mut f);
            return model::mean_cost(&f, p.anchor);
        }
        let mut best = f64::INFINITY;
        let saved = leaders[leader];
        let mut f = followers.to_vec();
        let mut next = vec![];
        for k in 0..HEADINGS {
            leaders[leader] = saved;
            f.clear();
            f.extend_from_slice(followers);
            for _ in 0..self.hold {
                followers_after(&f, leaders, p, &mut next);
                std::mem::swap(&mut f, &mut next);
                leaders[leader] = model::candidate(leaders[leader], k, p);
            }
            best = best.min(self.search(leaders, &f, leader, level + 1));
        }
        leaders[leader] = saved;
        best
    }
}

impl Policy for Planner {
    fn name(&self) -> String {
        format!("plan(depth={},hold={})", self.depth, self.hold)
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        let p = &self.p;
        let mut j = [0.0; HEADINGS];
        let mut leaders = s.leaders.clone();
        let mut f = vec![];
        for (k, jk) in j.iter_mut().enumerate() {
            // the first tick of the first macro-step is the heading k decided now
            leaders.copy_from_slice(&s.leaders);
            f.clear();
            f.extend_from_slice(&s.followers);
            let mut next = vec![];
            for _ in 0..self.hold {
                followers_after(&f, &leaders, p, &mut next);
                std::mem::swap(&mut f, &mut next);
                leaders[leader] = model::candidate(leaders[leader], k, p);
            }
            *jk = self.search(&mut leaders, &f, leader, 1);
        }
        self.last = j.map(|v| -v);
        argmin(&j)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_go_to_the_lowest_index() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), 1);
        assert_eq!(argmin(&[2.0, 1.0, 5.0, 1.0]), 1);
        assert_eq!(argmax(&[0.0; 8]), 0);
    }

    #[test]
    fn one_step_picks_lowest_j_after_two_ticks() {
        let p = HerdingParams::default();
        let s = ArenaState { leaders: vec![[1.2, 0.8]], followers: vec![[0.8, 0.6]] };
        let mut pol = OneStep::new(p.clone());
        let k = pol.heading(&s, 0, &mut Rng::new(0));
        // brute force
        let s1 = model::step(&s, &[0], &p); // any heading: followers at t+1 do not depend on it
        let mut best = (f64::INFINITY, 9);
        for h in 0..8 {
            let mut s1h = s1.clone();
            s1h.leaders[0] = model::candidate(s.leaders[0], h, &p);
            let s2 = model::step(&s1h, &[0], &p);
            let j = model::mean_cost(&s2.followers, p.anchor);
            if j < best.0 {
                best = (j, h);
            }
        }
        assert_eq!(k, best.1);
    }

    #[test]
    fn explorer_is_a_function_of_its_key() {
        let t = TrainParams::paper();
        let mut a = Explorer::new(&t, 1, 7, 0);
        let mut b = Explorer::new(&t, 1, 7, 0);
        let xs: Vec<usize> = (0..50).map(|_| a.choose(|| 99)).collect();
        let ys: Vec<usize> = (0..50).map(|_| b.choose(|| 99)).collect();
        assert_eq!(xs, ys);
        // over many episodes about a quarter are fully random, and epsilon ~ 0.25 otherwise
        let random = (0..4000).filter(|&e| Explorer::new(&t, 1, e, 0).random_episode()).count();
        assert!((850..1150).contains(&random), "{random}");
        let mut greedy_calls = 0;
        let mut n = 0;
        for e in 0..400 {
            let mut x = Explorer::new(&t, 2, e, 0);
            if x.random_episode() {
                continue;
            }
            for _ in 0..100 {
                x.choose(|| {
                    greedy_calls += 1;
                    0
                });
                n += 1;
            }
        }
        let frac = greedy_calls as f64 / n as f64;
        assert!((0.72..0.78).contains(&frac), "{frac}");
    }

    #[test]
    fn planner_of_depth_one_hold_one_is_one_step() {
        let p = HerdingParams::default();
        let mut rng = Rng::new(4);
        for _ in 0..50 {
            let s = ArenaState::random(&p, &mut rng);
            let a = OneStep::new(p.clone()).heading(&s, 0, &mut rng);
            let b = Planner::new(p.clone(), 1, 1).heading(&s, 0, &mut rng);
            assert_eq!(a, b);
        }
    }
}

/// A policy named on a command line or in a scenario: a baseline's name or a Q-file's path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum PolicySpec {
    /// Uniformly random headings.
    Random,
    /// One-step greedy with the known model (`greedy` or `one-step`).
    OneStep,
    /// Drive from behind the flock's centre.
    Drive,
    /// The planner with the known model.
    Plan {
        /// Macro-steps.
        depth: usize,
        /// Ticks per macro-step.
        hold: usize,
    },
    /// Greedy on the Q-network in this file.
    QFile(std::path::PathBuf),
    /// Several leaders: the followers split by angle around the anchor, each leader drives its
    /// share ([`crate::team::Split`], full sight).
    Split,
    /// One-step greedy on each leader's own view ([`crate::team::InView`]).
    GreedyView,
    /// Drive on each leader's own view.
    DriveView,
}

/// The planner's default search: 3 macro-steps of 3 ticks.
pub const PLAN_DEFAULT: (usize, usize) = (3, 3);

impl PolicySpec {
    /// Every form [`PolicySpec::from_str`](std::str::FromStr) accepts, as (form, an example of it,
    /// what it is): help texts and references are written from this list.
    pub const FORMS: &[(&str, &str, &str)] = &[
        ("random", "random", "uniformly random headings"),
        ("greedy", "greedy", "one-step greedy with the known model (the same as one-step)"),
        ("one-step", "one-step", "one-step greedy with the known model"),
        ("drive", "drive", "drive from behind the flock's centre"),
        ("split", "split", "several leaders: the followers split by angle around the anchor, each leader drives its share"),
        ("greedy-view", "greedy-view", "one-step greedy on each leader's own view"),
        ("drive-view", "drive-view", "drive on each leader's own view"),
        ("plan", "plan", "the planner with the known model, 3 macro-steps of 3 ticks"),
        ("plan:DEPTHxHOLD", "plan:4x2", "the planner, DEPTH (1 ..= 6) macro-steps of HOLD ticks"),
        ("FILE.json", "models/qnet.json", "greedy on the Q-network in this file (any path ending in .json or holding a /)"),
    ];
}

impl std::str::FromStr for PolicySpec {
    type Err = String;
    /// `random`, `greedy` / `one-step`, `drive`, `split`, `greedy-view`, `drive-view`, `plan`, `plan:DEPTHxHOLD` (e.g. `plan:4x2`), or a path.
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "random" => Self::Random,
            "greedy" | "one-step" => Self::OneStep,
            "drive" => Self::Drive,
            "split" => Self::Split,
            "greedy-view" => Self::GreedyView,
            "drive-view" => Self::DriveView,
            "plan" => Self::Plan { depth: PLAN_DEFAULT.0, hold: PLAN_DEFAULT.1 },
            _ if s.starts_with("plan:") => {
                let rest = &s[5..];
                let (d, h) = rest.split_once('x').ok_or_else(|| format!("policy `{s}`: expected plan:DEPTHxHOLD, e.g. plan:3x3"))?;
                let depth = d.parse::<usize>().map_err(|e| format!("policy `{s}`: depth `{d}`: {e}"))?;
                let hold = h.parse::<usize>().map_err(|e| format!("policy `{s}`: hold `{h}`: {e}"))?;
                if depth == 0 || hold == 0 || depth > 6 {
                    return Err(format!("policy `{s}`: depth must be 1..=6 and hold >= 1"));
                }
                Self::Plan { depth, hold }
            }
            _ if s.ends_with(".json") || s.contains('/') => Self::QFile(s.into()),
            _ => return Err(format!("unknown policy `{s}`: expected random, greedy, one-step, drive, split, greedy-view, drive-view, plan, plan:DEPTHxHOLD or the path of a Q-network .json file")),
        })
    }
}

impl TryFrom<String> for PolicySpec {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<PolicySpec> for String {
    fn from(p: PolicySpec) -> String {
        p.to_string()
    }
}

impl std::fmt::Display for PolicySpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Random => write!(f, "random"),
            Self::OneStep => write!(f, "one-step"),
            Self::Drive => write!(f, "drive"),
            Self::Plan { depth, hold } => write!(f, "plan:{depth}x{hold}"),
            Self::QFile(p) => write!(f, "{}", p.display()),
            Self::Split => write!(f, "split"),
            Self::GreedyView => write!(f, "greedy-view"),
            Self::DriveView => write!(f, "drive-view"),
        }
    }
}

impl PolicySpec {
    /// Builds the policy for the world `p`; a Q-file is loaded and its layout checked.
    pub fn build(&self, p: &HerdingParams) -> Result<Box<dyn Policy + Send>, String> {
        Ok(match self {
            Self::Random => Box::new(RandomPolicy),
            Self::OneStep => Box::new(OneStep::new(p.clone())),
            Self::Drive => Box::new(Drive::new(p.clone())),
            Self::Plan { depth, hold } => Box::new(Planner::new(p.clone(), *depth, *hold)),
            Self::Split => Box::new(crate::team::Split::new(p.clone())),
            Self::GreedyView => {
                let view = crate::team::InView::new(OneStep::new(p.clone()), p.clone());
                Box::new(crate::team::Decentralised::new(view, p.clone()))
            }
            Self::DriveView => {
                let view = crate::team::InView::new(Drive::new(p.clone()), p.clone());
                Box::new(crate::team::Decentralised::new(view, p.clone()))
            }
            Self::QFile(path) => {
                let model = QModel::load(path).map_err(|e| e.to_string())?;
                Box::new(Greedy::new(model, p.clone(), format!("q:{}", path.display()))?)
            }
        })
    }
}
