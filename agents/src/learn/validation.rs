//! Validation of a network during training ([`validate`]): greedy runs of it on a stream of
//! starts of its own (disjoint from training and evaluation), one batched forward pass per tick
//! over every episode and leader, and the order of two validations ([`Validation::beats`]).

use crate::model::{self, ArenaState, Frame, HerdingParams, Rng, Stream, TrainParams, World, Worlds, HEADINGS};
use crate::nets::BatchQNet;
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
pub fn validate<N: BatchQNet>(net: &N, h: &HerdingParams, t: &TrainParams, seed: u64, episodes_fitted: u64, worlds: &Worlds) -> Validation {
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
