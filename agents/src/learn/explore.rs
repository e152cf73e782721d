//! The training exploration of docs/model.md ([`Explorer`]): whole random episodes, else
//! epsilon-greedy per tick, its randomness a pure function of (seed, episode, leader).

use crate::model::{Rng, Stream, TrainParams, HEADINGS};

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
