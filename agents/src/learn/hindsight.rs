//! Hindsight relabelling (Andrychowicz et al. 2017, "Hindsight Experience Replay"): an episode
//! that herded the flock somewhere else is also an episode that herded it *there*. Each copy
//! of a goal-conditioned episode takes as its anchor the followers' centre at one of its ticks
//! (the last for the first copy, a tick drawn from the learner's stream for the others), with
//! every tick's input carrying that anchor and every reward recomputed for it.

use super::reward;
use crate::model::{ArenaState, HerdingParams, Rng, TrainParams};

/// One relabelled copy of an episode: its inputs (the original states with another anchor) and
/// the rewards of that anchor.
#[derive(Debug, Clone, PartialEq)]
pub struct Relabelled {
    /// The anchor it was relabelled with.
    pub anchor: [f64; 2],
    /// The Q inputs, one per tick.
    pub inputs: Vec<Vec<f64>>,
    /// The rewards, one per tick; the last tick's is 0 (its successor state is not in the
    /// episode, so no label uses it).
    pub rewards: Vec<f64>,
}

/// `t.hindsight` copies of the episode whose Q inputs are `inputs` (raw state then anchor, as
/// [`ArenaState::write_q_input`] writes them for a goal-conditioned world `h`). Ticks are drawn
/// from `rng`, so the learner's stream decides them wherever it runs. None when `h` is not
/// goal-conditioned or the episode has fewer than two ticks.
pub fn relabel(inputs: &[Vec<f64>], h: &HerdingParams, t: &TrainParams, rng: &mut Rng) -> Vec<Relabelled> {
    let n = inputs.len();
    if t.hindsight == 0 || !h.goal_conditioned() || n < 2 {
        return vec![];
    }
    let states: Vec<ArenaState> = inputs.iter().map(|v| ArenaState::from_input(v, h.followers, h.leaders)).collect();
    (0..t.hindsight)
        .map(|copy| {
            let tick = if copy == 0 { n - 1 } else { 1 + rng.below(n - 1) };
            let anchor = centre(&states[tick].followers);
            let goal = HerdingParams { anchor, ..h.clone() };
            let inputs = inputs
                .iter()
                .map(|v| {
                    let mut v = v.clone();
                    let k = v.len() - 2;
                    v[k..].copy_from_slice(&anchor);
                    v
                })
                .collect();
            let mut rewards: Vec<f64> = states.windows(2).map(|w| reward::reward(&w[0], &w[1], &goal, t)).collect();
            rewards.push(0.0);
            Relabelled { anchor, inputs, rewards }
        })
        .collect()
}

/// The mean of `points`.
fn centre(points: &[[f64; 2]]) -> [f64; 2] {
    let n = points.len().max(1) as f64;
    let (x, y) = points.iter().fold((0.0, 0.0), |(x, y), p| (x + p[0], y + p[1]));
    [x / n, y / n]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{step, Region};

    fn goal_world() -> HerdingParams {
        HerdingParams { anchor_region: Some(Region { min: [0.0, 0.0], max: [3.0, 2.0] }), anchor: [0.0, 0.0], ..HerdingParams::default() }
    }

    /// An episode of `ticks` ticks of heading 4 from a fixed start: its states' Q inputs.
    fn episode(h: &HerdingParams, ticks: usize) -> Vec<ArenaState> {
        let mut s =
            ArenaState { leaders: vec![[2.6, 1.2]], followers: vec![[2.0, 1.0], [2.1, 0.9], [1.9, 1.1], [2.05, 1.05], [1.95, 0.95]] };
        let mut out = vec![s.clone()];
        for _ in 1..ticks {
            s = step(&s, &[4], h);
            out.push(s.clone());
        }
        out
    }

    fn inputs(h: &HerdingParams, states: &[ArenaState]) -> Vec<Vec<f64>> {
        states
            .iter()
            .map(|s| {
                let mut v = vec![];
                s.write_q_input(h, &mut v);
                v
            })
            .collect()
    }

    #[test]
    fn a_copy_herds_to_where_the_flock_went_with_the_rewards_of_that_anchor() {
        let h = goal_world();
        let t = TrainParams { hindsight: 3, ..TrainParams::default() };
        let states = episode(&h, 12);
        let original = inputs(&h, &states);
        let copies = relabel(&original, &h, &t, &mut Rng::new(5));
        assert_eq!(copies.len(), 3);
        // the first copy's anchor is the followers' centre at the last tick
        let last = &states[11].followers;
        let cx = last.iter().map(|f| f[0]).sum::<f64>() / 5.0;
        assert!((copies[0].anchor[0] - cx).abs() < 1e-12, "{:?}", copies[0].anchor);
        for c in &copies {
            let goal = HerdingParams { anchor: c.anchor, ..h.clone() };
            // every input is the state with the new anchor, as the robots would have written it
            assert_eq!(c.inputs, inputs(&goal, &states));
            for (k, r) in c.rewards[..11].iter().enumerate() {
                assert_eq!(*r, reward::reward(&states[k], &states[k + 1], &goal, &t));
            }
            assert_eq!(c.rewards.len(), 12);
        }
        // a flock of five within 0.16 m of its centre is herded there: the last tick pays the bonus
        let goal = HerdingParams { anchor: copies[0].anchor, ..h.clone() };
        assert_eq!(crate::model::herded_fraction(last, &goal), 1.0);
        let unpaid = TrainParams { success_bonus: 0.0, ..t.clone() };
        let bonus = copies[0].rewards[10] - reward::reward(&states[10], &states[11], &goal, &unpaid);
        assert!((bonus - t.success_bonus).abs() < 1e-12, "{bonus}");
        // the later copies draw their ticks from the stream: the same stream, the same copies
        assert_eq!(copies, relabel(&original, &h, &t, &mut Rng::new(5)));
    }

    #[test]
    fn nothing_is_relabelled_without_an_anchor_per_episode_or_when_off() {
        let h = goal_world();
        let states = episode(&h, 6);
        let on = TrainParams { hindsight: 1, ..TrainParams::default() };
        assert!(relabel(&inputs(&h, &states), &h, &TrainParams::default(), &mut Rng::new(1)).is_empty());
        let fixed = HerdingParams::default();
        assert!(relabel(&inputs(&fixed, &states), &fixed, &on, &mut Rng::new(1)).is_empty());
        assert_eq!(relabel(&inputs(&h, &states), &h, &on, &mut Rng::new(1)).len(), 1);
    }
}
