//! Demonstrations for the learner (learning from demonstrations, after Hester et al. 2018,
//! "Deep Q-learning from Demonstrations"): episodes of the search bound
//! ([`crate::policy::SearchBound`], the known model) drawn as training episodes are, on a
//! stream of their own, that the learner keeps in its replay for good. Where the bound herds
//! and the network does not (an anchor near the centre, the middle of a long wall), the
//! replay then holds episodes that herd there.

use super::reward::reward;
use super::train::{q_input, start_on};
use crate::model::{step, ArenaState, HerdingParams, Rng, Stream, TrainParams};
use crate::policy::{Policy, SearchBound};
use rayon::prelude::*;

/// One demonstration: per tick, the Q input (raw state, then the anchor when every episode has
/// its own), the heading the bound took and the reward.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    /// Its anchor.
    pub anchor: [f64; 2],
    /// The Q inputs, one per tick.
    pub inputs: Vec<Vec<f64>>,
    /// The headings taken.
    pub actions: Vec<usize>,
    /// The rewards ([`crate::learn::reward`]).
    pub rewards: Vec<f64>,
}

impl Demonstration {
    /// True when every follower began its last tick within the success radius of its anchor.
    pub fn herded(&self, h: &HerdingParams) -> bool {
        let Some(last) = self.inputs.last() else { return false };
        let followers = ArenaState::from_input(last, h.followers, h.leaders).followers;
        crate::model::herded_fraction(&followers, &HerdingParams { anchor: self.anchor, ..h.clone() }) == 1.0
    }
}

/// Demonstration `episode` of the run seeded `seed`: the bound's episode of `h.horizon` ticks in
/// the point world, from the start and with the anchor of that episode of
/// [`Stream::Demonstration`]. One leader: the bound searches leader 0.
pub fn demonstrate(h: &HerdingParams, t: &TrainParams, seed: u64, episode: u64) -> Demonstration {
    let h = &*h.episode(Stream::Demonstration, seed, episode);
    let mut bound = SearchBound::new(h.clone());
    let mut s = start_on(Stream::Demonstration, h, t, seed, episode);
    // the bound's choices are a function of the states alone: this stream is never drawn from
    let mut unused = Rng::derive(Stream::Demonstration, seed, episode, 2);
    let mut d = Demonstration { anchor: h.anchor, inputs: vec![], actions: vec![], rewards: vec![] };
    for _ in 0..h.horizon {
        let k = bound.heading(&s, 0, &mut unused);
        let next = step(&s, &[k], h);
        d.rewards.push(reward(&s, &next, h, t));
        d.inputs.push(q_input(&s, t.sort_followers, h));
        d.actions.push(k);
        s = next;
    }
    d
}

/// The search bound's heading at each state of an episode whose Q inputs are `inputs` (raw
/// state, then the anchor when `h` draws one per episode), for leader 0: its advice on the
/// states the learner's own leader visited (DAgger-style, Ross et al. 2011). One bound follows
/// the episode, so its choices depend on the states alone.
pub fn advise(inputs: &[Vec<f64>], h: &HerdingParams) -> Vec<usize> {
    let Some(first) = inputs.first() else { return vec![] };
    let mut bound = SearchBound::new(HerdingParams { anchor: h.input_anchor(first), ..h.clone() });
    let mut unused = Rng::new(0);
    inputs.iter().map(|v| bound.heading(&ArenaState::from_input(v, h.followers, h.leaders), 0, &mut unused)).collect()
}

/// The `t.demonstrations` demonstrations of the run seeded `seed`, played on threads and
/// returned in order (they do not depend on the number of threads).
pub fn demonstrations(h: &HerdingParams, t: &TrainParams, seed: u64) -> Vec<Demonstration> {
    (0..t.demonstrations as u64).into_par_iter().map(|e| demonstrate(h, t, seed, e)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Region;

    fn goal_world() -> HerdingParams {
        HerdingParams {
            anchor_region: Some(Region { min: [0.0, 0.0], max: [3.0, 2.0] }),
            leader_start_rule: crate::model::LeaderStartRule::Behind,
            ..HerdingParams::default()
        }
    }

    #[test]
    fn a_demonstration_is_the_bounds_episode_with_its_rewards() {
        let h = goal_world();
        let t = TrainParams { demonstrations: 3, ..TrainParams::default() };
        let d = demonstrate(&h, &t, 5, 1);
        let hd = h.episode(Stream::Demonstration, 5, 1);
        assert_eq!(d.anchor, hd.anchor);
        assert_eq!((d.inputs.len(), d.actions.len(), d.rewards.len()), (h.horizon, h.horizon, h.horizon));
        // replaying its headings in the model gives its inputs and rewards again
        let mut s = start_on(Stream::Demonstration, &hd, &t, 5, 1);
        for tick in 0..h.horizon {
            assert_eq!(d.inputs[tick], q_input(&s, false, &hd));
            let next = step(&s, &[d.actions[tick]], &hd);
            assert_eq!(d.rewards[tick], reward(&s, &next, &hd, &t));
            s = next;
        }
        // each input ends with the episode's anchor
        assert_eq!(d.inputs[0][d.inputs[0].len() - 2..], d.anchor);
        // in order, whatever the threads, and not the training stream's episodes
        let all = demonstrations(&h, &t, 5);
        assert_eq!(all.len(), 3);
        assert_eq!(all[1], d);
        assert_ne!(ArenaState::from_input(&all[0].inputs[0], h.followers, h.leaders), crate::learn::train_start(&h, &t, 5, 0));
    }

    #[test]
    fn the_advice_on_the_bounds_own_episode_is_its_headings() {
        let h = goal_world();
        let t = TrainParams { demonstrations: 1, ..TrainParams::default() };
        let d = demonstrate(&h, &t, 4, 0);
        assert_eq!(advise(&d.inputs, &h), d.actions);
        // on another episode's states it is the bound's heading there, not the episode's
        let mut other = d.clone();
        other.inputs.reverse();
        let advice = advise(&other.inputs, &h);
        assert_eq!(advice.len(), h.horizon);
        assert_ne!(advice, d.actions.iter().rev().copied().collect::<Vec<_>>());
    }

    #[test]
    fn the_bound_herds_most_of_its_demonstrations_at_a_corner() {
        // the paper's corner anchor: the bound herds there from nearly every start within 100 ticks
        let h = HerdingParams::default();
        let t = TrainParams { demonstrations: 8, ..TrainParams::default() };
        let herded = demonstrations(&h, &t, 3).iter().filter(|d| d.herded(&h)).count();
        assert!(herded >= 6, "{herded} of 8");
    }
}
