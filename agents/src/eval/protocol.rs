//! The evaluation protocol of docs/model.md: held-out starts, greedy policies, success@T with a
//! Wilson interval, chi(T), J(T)/J(0) and the first tick at which every follower is herded.
//!
//! ```
//! use agents::eval::{evaluate, EvalConfig};
//! use agents::model::HerdingParams;
//! use agents::policy::RandomPolicy;
//! let p = HerdingParams::default();
//! let r = evaluate(&p, &mut RandomPolicy, &EvalConfig { episodes: 5, horizon: 20, seed: 0 });
//! assert_eq!(r.episodes, 5);
//! assert!(r.success_low <= r.success && r.success <= r.success_high);
//! ```

use crate::model::{self, ArenaState, HerdingParams, Rng, Stream, World, Worlds};
use crate::policy::Policy;
use serde::{Deserialize, Serialize};

/// Which episodes to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// Number of episodes.
    pub episodes: usize,
    /// Horizon T of each.
    pub horizon: usize,
    /// Seed of the evaluation stream (disjoint from every training stream).
    pub seed: u64,
}

/// The metrics of one evaluation, as `swarm eval --json` prints them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Fraction of episodes with every follower within r of the anchor at tick T.
    pub success: f64,
    /// Lower end of the 95 % Wilson interval of `success`.
    pub success_low: f64,
    /// Upper end of that interval.
    pub success_high: f64,
    /// Mean over episodes of chi(T), the fraction of followers within r.
    pub chi: f64,
    /// Mean over episodes of J(T) / J(0).
    pub j_ratio: f64,
    /// Median first tick at which all followers were within r, over the episodes that got there.
    pub median_first_success: Option<f64>,
    /// Episodes that ever had every follower within r.
    pub ever_success: usize,
    /// Episodes run.
    pub episodes: usize,
    /// Horizon T.
    pub horizon: usize,
    /// The world the episodes were played in ([`Worlds::name`]).
    #[serde(default)]
    pub world: String,
    /// The success radius r, metres.
    #[serde(default)]
    pub radius: f64,
}

/// The 95 % Wilson score interval of `k` successes in `n` trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let n = n as f64;
    let phat = k as f64 / n;
    let denom = 1.0 + z * z / n;
    let centre = (phat + z * z / (2.0 * n)) / denom;
    let half = z * (phat * (1.0 - phat) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The start state of evaluation episode `episode` of the stream `seed`, in that episode's
/// world ([`eval_world`]).
pub fn eval_start(p: &HerdingParams, seed: u64, episode: u64) -> ArenaState {
    ArenaState::random(&eval_world(p, seed, episode), &mut Rng::derive(Stream::EvalInit, seed, episode, 0))
}

/// The world of evaluation episode `episode` of the stream `seed`: `p`, with that episode's
/// anchor when `p` draws one per episode ([`HerdingParams::episode`]).
pub fn eval_world(p: &HerdingParams, seed: u64, episode: u64) -> std::borrow::Cow<'_, HerdingParams> {
    p.episode(Stream::EvalInit, seed, episode)
}

/// Median of a non-empty list.
fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// The outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// J(0).
    pub j0: f64,
    /// J(T).
    pub j_end: f64,
    /// chi(T).
    pub chi_end: f64,
    /// First tick with every follower within r.
    pub first_success: Option<usize>,
}

/// Runs one episode of `horizon` ticks in `world` from `start` (where the world puts it: a
/// world of discs separates overlapping ones) with `policy` for every leader.
pub fn run_episode(
    p: &HerdingParams,
    policy: &mut dyn Policy,
    world: &mut dyn World,
    start: &ArenaState,
    horizon: usize,
    rng: &mut Rng,
) -> EpisodeOutcome {
    world.reset(start);
    let mut s = world.state();
    let j0 = model::mean_cost(&s.followers, p.anchor);
    let mut first_success = (model::herded_fraction(&s.followers, p) == 1.0).then_some(0);
    let mut headings = vec![0; s.leaders.len()];
    for t in 0..horizon {
        for (i, h) in headings.iter_mut().enumerate() {
            *h = policy.heading(&s, i, rng);
        }
        world.step_headings(&headings, p);
        world.write_state(&mut s);
        if first_success.is_none() && model::herded_fraction(&s.followers, p) == 1.0 {
            first_success = Some(t + 1);
        }
    }
    EpisodeOutcome { j0, j_end: model::mean_cost(&s.followers, p.anchor), chi_end: model::herded_fraction(&s.followers, p), first_success }
}

/// Runs the protocol with `policy` in the herding model's point world and returns its metrics.
pub fn evaluate(p: &HerdingParams, policy: &mut dyn Policy, cfg: &EvalConfig) -> EvalReport {
    evaluate_with(p, policy, cfg, &Worlds::points(), |_, _| {})
}

/// The protocol in the worlds `worlds` builds (one, reset for every episode), calling `done`
/// with each episode's index and outcome as it ends (a progress display, a per-episode file).
pub fn evaluate_with(
    p: &HerdingParams,
    policy: &mut dyn Policy,
    cfg: &EvalConfig,
    worlds: &Worlds,
    mut done: impl FnMut(usize, &EpisodeOutcome),
) -> EvalReport {
    let mut world = worlds.make(p);
    let mut successes = 0;
    let (mut chi, mut ratio) = (0.0, 0.0);
    let mut firsts = vec![];
    for e in 0..cfg.episodes as u64 {
        let pe = eval_world(p, cfg.seed, e);
        let start = eval_start(p, cfg.seed, e);
        let mut rng = Rng::derive(Stream::Policy, cfg.seed, e, 0);
        policy.set_anchor(pe.anchor);
        let o = run_episode(&pe, policy, world.as_mut(), &start, cfg.horizon, &mut rng);
        if o.chi_end == 1.0 {
            successes += 1;
        }
        chi += o.chi_end;
        ratio += o.j_end / o.j0;
        if let Some(t) = o.first_success {
            firsts.push(t as f64);
        }
        done(e as usize, &o);
    }
    let n = cfg.episodes.max(1) as f64;
    let (lo, hi) = wilson(successes, cfg.episodes);
    EvalReport {
        success: successes as f64 / n,
        success_low: lo,
        success_high: hi,
        chi: chi / n,
        j_ratio: ratio / n,
        ever_success: firsts.len(),
        median_first_success: median(firsts),
        episodes: cfg.episodes,
        horizon: cfg.horizon,
        world: worlds.name().into(),
        radius: p.herd_radius(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::{train_in_process, train_start};
    use crate::model::TrainParams;
    use crate::policy::{Greedy, RandomPolicy};

    #[test]
    fn wilson_matches_known_values() {
        // 50 of 100: 0.4038 .. 0.5962
        let (lo, hi) = wilson(50, 100);
        assert!((lo - 0.4038).abs() < 1e-4 && (hi - 0.5962).abs() < 1e-4, "{lo} {hi}");
        let (lo, hi) = wilson(0, 1000);
        assert!(lo.abs() < 1e-12, "{lo}");
        assert!((hi - 0.003826).abs() < 1e-5, "{hi}");
        let (lo, hi) = wilson(1000, 1000);
        assert!((lo - 0.996174).abs() < 1e-5 && hi == 1.0, "{lo}");
    }

    #[test]
    fn eval_starts_are_disjoint_from_training_starts() {
        let p = HerdingParams::default();
        let train: Vec<ArenaState> = (0..200).map(|e| ArenaState::random(&p, &mut Rng::derive(Stream::TrainInit, 0, e, 0))).collect();
        for e in 0..200 {
            let s = eval_start(&p, 0, e);
            assert!(!train.contains(&s));
        }
    }

    #[test]
    fn a_leader_far_away_leaves_the_flock_where_it_is() {
        // followers already herded and the leader out of reach: success at tick 0 and at T
        let p = HerdingParams::default();
        let start = ArenaState { leaders: vec![[2.9, 1.9]], followers: vec![[0.1, 0.1], [0.2, 0.2]] };
        struct Stay;
        impl Policy for Stay {
            fn name(&self) -> String {
                "stay".into()
            }
            fn heading(&mut self, _: &ArenaState, _: usize, _: &mut Rng) -> usize {
                1 // up-right, into the corner: the wall rule holds it there
            }
            fn set_anchor(&mut self, _: model::Vec2) {}
        }
        let o = run_episode(&p, &mut Stay, &mut model::PointWorld::new(&p), &start, 50, &mut Rng::new(0));
        assert_eq!(o.first_success, Some(0));
        assert_eq!(o.chi_end, 1.0);
        assert_eq!(o.j_end, o.j0);
        let r = evaluate(&p, &mut RandomPolicy, &EvalConfig { episodes: 20, horizon: 100, seed: 1 });
        assert!(r.j_ratio > 0.0 && r.chi >= 0.0 && r.chi <= 1.0);
    }

    #[test]
    fn an_anchor_per_episode_is_each_episode_with_that_anchor_fixed() {
        // a policy that reads the anchor (`drive`) follows each episode's: the protocol over a
        // region equals, episode by episode, the protocol with that episode's anchor fixed
        use crate::model::{LeaderStartRule, Region};
        use crate::policy::Drive;
        let region = Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let p = HerdingParams { anchor_region: Some(region), leader_start_rule: LeaderStartRule::Behind, ..Default::default() };
        let cfg = EvalConfig { episodes: 12, horizon: 150, seed: 4 };
        let mut outcomes = vec![];
        evaluate_with(&p, &mut Drive::new(p.clone()), &cfg, &Worlds::points(), |_, o| outcomes.push(*o));
        let mut anchors = vec![];
        for (e, o) in outcomes.iter().enumerate() {
            let a = eval_world(&p, cfg.seed, e as u64).anchor;
            anchors.push(a);
            let mut fixed = p.clone();
            fixed.fix_anchor(a);
            let start = eval_start(&fixed, cfg.seed, e as u64);
            assert_eq!(start, eval_start(&p, cfg.seed, e as u64), "episode {e}: the start follows the anchor only");
            let mut rng = Rng::derive(Stream::Policy, cfg.seed, e as u64, 0);
            let alone =
                run_episode(&fixed, &mut Drive::new(fixed.clone()), &mut model::PointWorld::new(&fixed), &start, cfg.horizon, &mut rng);
            assert_eq!(*o, alone, "episode {e} at {a:?}");
        }
        // the episodes did herd to different places, and the policy was not left at the first
        assert!(anchors.windows(2).all(|w| w[0] != w[1]), "{anchors:?}");
        let mut stale = vec![];
        let mut drive = Drive::new(p.with_anchor(anchors[0]));
        for e in 0..cfg.episodes as u64 {
            let pe = eval_world(&p, cfg.seed, e);
            let mut rng = Rng::derive(Stream::Policy, cfg.seed, e, 0);
            stale.push(run_episode(&pe, &mut drive, &mut model::PointWorld::new(&pe), &eval_start(&p, cfg.seed, e), cfg.horizon, &mut rng));
        }
        assert_ne!(stale, outcomes, "a policy herding to the first anchor gives other outcomes");
    }

    #[test]
    fn validation_starts_are_neither_training_nor_evaluation_starts() {
        let h = HerdingParams::default();
        for e in 0..300 {
            let v = crate::learn::validation_start(&h, 0, e);
            for other in 0..300 {
                assert_ne!(v, train_start(&h, &TrainParams::default(), 0, other));
                assert_ne!(v, eval_start(&h, 0, other));
            }
        }
    }

    #[test]
    fn two_hundred_episodes_of_training_beat_random() {
        let h = HerdingParams::default();
        let t =
            TrainParams { episodes: 200, validate_every: 100, validation_episodes: 20, epsilon_decay_episodes: 150, ..Default::default() };
        let learner = train_in_process(&h, &t, 0, 1, |_| {});
        let cfg = EvalConfig { episodes: 100, horizon: 100, seed: 0 };
        let trained = evaluate(&h, &mut Greedy::new(learner.model(), h.clone(), "q").unwrap(), &cfg);
        let random = evaluate(&h, &mut RandomPolicy, &cfg);
        // more followers brought in at T (chi), and no fewer episodes with all of them in
        assert!(trained.chi > random.chi && trained.success >= random.success, "trained {trained:?} random {random:?}");
    }

    #[test]
    fn a_goal_conditioned_training_beats_random_at_anchors_it_never_saw() {
        // anchors drawn over the whole arena (half the coordinates on a wall); evaluated at a
        // two corners, each fixed, on the held-out starts (a wall takes many more episodes)
        let region = crate::model::Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams {
            anchor_region: Some(region),
            anchor_edge_prob: 0.5,
            leader_start_rule: crate::model::LeaderStartRule::Behind,
            ..Default::default()
        };
        let t =
            TrainParams { episodes: 800, validate_every: 200, validation_episodes: 20, epsilon_decay_episodes: 500, ..Default::default() };
        let learner = train_in_process(&h, &t, 0, 4, |_| {});
        let cfg = EvalConfig { episodes: 100, horizon: 100, seed: 0 };
        for a in [[3.0, 0.0], [0.0, 2.0]] {
            let mut at = h.clone();
            at.fix_anchor(a);
            let trained = evaluate(&at, &mut Greedy::new(learner.model(), at.clone(), "q").unwrap(), &cfg);
            let random = evaluate(&at, &mut RandomPolicy, &cfg);
            assert!(trained.chi > random.chi && trained.success >= random.success, "anchor {a:?}: trained {trained:?} random {random:?}");
        }
    }
}
