//! Validation of a network during training ([`validate`]): greedy runs of it on a stream of
//! starts of its own (disjoint from training and evaluation), one batched forward pass per tick
//! over every episode and leader (or the network with its lookahead when the training leaders
//! play one), and the order of two validations ([`Validation::beats`]).

use crate::model::{self, ArenaState, Frame, HerdingParams, Rng, Stream, TrainParams, World, Worlds, HEADINGS};
use crate::nets::{BatchQNet, QFunction};
use crate::policy::Lookahead;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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

/// The start of validation episode `episode` of the training run seeded `seed`, in that
/// episode's world ([`HerdingParams::episode`]).
pub fn validation_start(h: &HerdingParams, seed: u64, episode: u64) -> ArenaState {
    ArenaState::random(&h.episode(Stream::Validation, seed, episode), &mut Rng::derive(Stream::Validation, seed, episode, 0))
}

/// Runs `net` greedily, every leader on its own view of the state (one batched forward pass per
/// tick over every episode and leader), from `validation_episodes` validation starts of `seed`,
/// each in a world of `worlds`: the network is chosen in the world it trains in.
///
/// With `t.lookahead_hold` > 0 the leader plays the network with its lookahead instead
/// ([`Lookahead`], one leader, episode by episode): the policy the training leaders play is the
/// one chosen.
pub fn validate<N: BatchQNet>(net: &N, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64, worlds: &Worlds) -> Validation {
    if t.lookahead_hold > 0 {
        return validate_lookahead(&net.to_q_function(), h, t, seed, episodes_fitted, worlds);
    }
    let n = t.validation_episodes;
    // each episode's world: its own anchor when the scenario draws one per episode
    let worlds_of: Vec<HerdingParams> = (0..n as u64).map(|e| h.episode(Stream::Validation, seed, e).into_owned()).collect();
    let mut arenas: Vec<Box<dyn World>> = (0..n as u64)
        .map(|e| {
            let mut w = worlds.make(h);
            w.reset(&validation_start(h, seed, e));
            w
        })
        .collect();
    let mut states: Vec<ArenaState> = arenas.iter().map(|w| w.state()).collect();
    let j0: Vec<f64> = states.iter().zip(&worlds_of).map(|(s, p)| model::mean_cost(&s.followers, p.anchor)).collect();
    let frames: Vec<Frame> = worlds_of.iter().map(Frame::of).collect();
    let mut views = N::Views::default();
    let mut act = N::Activations::default();
    let ticks = t.validation_horizon.max(h.horizon);
    let all_in = |states: &[ArenaState]| {
        states.iter().zip(&worlds_of).filter(|(s, p)| model::herded_fraction(&s.followers, p) == 1.0).count() as f64 / n as f64
    };
    let (mut success, mut success_long, mut j_ratio) = (0.0, 0.0, 0.0);
    for tick in 1..=ticks {
        N::reset(&mut views, h.followers);
        for ((s, p), &frame) in states.iter().zip(&worlds_of).zip(&frames) {
            for leader in 0..h.leaders {
                N::push(&mut views, s, leader, p, frame);
            }
        }
        net.forward(&views, &mut act);
        let q = N::q(&act);
        // every episode's tick on threads: the arenas are independent
        states.par_iter_mut().zip(arenas.par_iter_mut()).enumerate().for_each_init(
            || vec![0; h.leaders],
            |headings, (e, (s, w))| {
                for (leader, k) in headings.iter_mut().enumerate() {
                    let row = &q[(e * h.leaders + leader) * HEADINGS..][..HEADINGS];
                    let best = (0..HEADINGS).fold(0, |b, c| if row[c] > row[b] { c } else { b });
                    *k = frames[e].heading(best);
                }
                w.step_headings(headings, h);
                w.write_state(s);
            },
        );
        if tick == h.horizon {
            success = all_in(&states);
        }
        if tick == t.validation_horizon {
            success_long = all_in(&states);
            j_ratio = states.iter().zip(&j0).zip(&worlds_of).map(|((s, j), p)| model::mean_cost(&s.followers, p.anchor) / j).sum::<f64>()
                / n as f64;
        }
    }
    Validation { episodes: episodes_fitted, success, success_long, j_ratio }
}

/// [`validate`] of the network with its lookahead: each episode on its own (on threads), one
/// leader.
fn validate_lookahead(net: &QFunction, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64, worlds: &Worlds) -> Validation {
    let n = t.validation_episodes;
    let look = Lookahead::trained(t.lookahead_hold);
    let ticks = t.validation_horizon.max(h.horizon);
    // per episode: herded at T, herded at the validation horizon, J there / J(0)
    let runs: Vec<(bool, bool, f64)> = (0..n as u64)
        .into_par_iter()
        .map(|e| {
            let p = h.episode(Stream::Validation, seed, e);
            let mut w = worlds.make(h);
            w.reset(&validation_start(h, seed, e));
            let mut s = w.state();
            let j0 = model::mean_cost(&s.followers, p.anchor);
            let (mut at_t, mut long, mut ratio, mut buf) = (false, false, 0.0, vec![]);
            for tick in 1..=ticks {
                let k = look.heading(net, &s, &p, t, &mut buf);
                w.step_headings(&[k], h);
                w.write_state(&mut s);
                if tick == h.horizon {
                    at_t = model::herded_fraction(&s.followers, &p) == 1.0;
                }
                if tick == t.validation_horizon {
                    long = model::herded_fraction(&s.followers, &p) == 1.0;
                    ratio = model::mean_cost(&s.followers, p.anchor) / j0;
                }
            }
            (at_t, long, ratio)
        })
        .collect();
    let share = |f: fn(&(bool, bool, f64)) -> bool| runs.iter().filter(|r| f(r)).count() as f64 / n as f64;
    Validation {
        episodes: episodes_fitted,
        success: share(|r| r.0),
        success_long: share(|r| r.1),
        j_ratio: runs.iter().map(|r| r.2).sum::<f64>() / n as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Region;

    #[test]
    fn with_a_lookahead_the_validation_plays_the_lookahead() {
        let region = Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let h = HerdingParams { horizon: 30, anchor_region: Some(region), ..Default::default() };
        let t = TrainParams { validation_episodes: 12, validation_horizon: 60, lookahead_hold: 4, ..TrainParams::default() };
        let net = crate::nets::SetNet::random(t.embed, t.hidden, &mut Rng::new(8));
        let worlds = Worlds::points();
        let v = validate(&net, &h, &t, 3, 5, &worlds);
        // the same episodes played by hand, one decision at a time
        let look = Lookahead { hold: 4, depth: 1, gpi: true, margin: 0.0 };
        let q = QFunction::Sets(net.clone());
        let (mut at_t, mut long) = (0, 0);
        for e in 0..12 {
            let p = h.episode(Stream::Validation, 3, e);
            let mut s = validation_start(&h, 3, e);
            for tick in 1..=60 {
                s = model::step(&s, &[look.heading(&q, &s, &p, &t, &mut vec![])], &p);
                at_t += usize::from(tick == 30 && model::herded_fraction(&s.followers, &p) == 1.0);
                long += usize::from(tick == 60 && model::herded_fraction(&s.followers, &p) == 1.0);
            }
        }
        assert_eq!((v.success, v.success_long), (at_t as f64 / 12.0, long as f64 / 12.0));
        assert_eq!(v.episodes, 5);
        // and differs from the network's own greedy validation on some figure
        let greedy = validate(&net, &h, &TrainParams { lookahead_hold: 0, ..t.clone() }, 3, 5, &worlds);
        assert_ne!(greedy, v);
    }
}
