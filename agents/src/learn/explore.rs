//! The training exploration of docs/model.md ([`Explorer`]): whole random episodes, else
//! epsilon-greedy per tick, or with `explore_hold` > 1 temporally extended epsilon-greedy (a
//! random heading held for a duration drawn from a zeta distribution); its randomness a pure
//! function of (seed, episode, leader).

use crate::model::{Rng, Stream, TrainParams, HEADINGS};

/// The training exploration for one leader in one episode: with probability
/// `random_episode_prob` the whole episode is random, otherwise epsilon-greedy per tick with the
/// episode's epsilon ([`TrainParams::epsilon_at`]).
///
/// With `explore_hold` = N > 1 an exploring tick starts a run instead (epsilon-z-greedy, Dabney
/// et al. 2021, "Temporally-extended epsilon-greedy exploration"): its random heading is held
/// for n ticks, n drawn with P(n) proportional to n^-2 on 1..=N, and no new choice is made
/// until the run ends. A leader that must travel round a flock to reach its far side then
/// sometimes does so while exploring, which single random ticks almost never do.
///
/// Its randomness is a pure function of (seed, episode, leader), so a leader process and the
/// in-process driver make the same choices.
#[derive(Debug, Clone)]
pub struct Explorer {
    rng: Rng,
    random_episode: bool,
    epsilon: f64,
    /// P(n <= k + 1) of a run's duration n, k = 0..N (empty: single ticks).
    hold_cdf: Vec<f64>,
    /// The heading of the run under way and the ticks it still holds.
    run: (usize, usize),
}

/// The cumulative distribution of a run's duration: P(n) proportional to n^-2 on 1..=max
/// (empty for max <= 1).
fn zeta_cdf(max: usize) -> Vec<f64> {
    if max <= 1 {
        return vec![];
    }
    let w: Vec<f64> = (1..=max).map(|n| 1.0 / (n * n) as f64).collect();
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    w.iter()
        .map(|x| {
            acc += x / total;
            acc
        })
        .collect()
}

impl Explorer {
    /// The explorer of `leader` in training episode `episode` of the run seeded `seed`.
    pub fn new(t: &TrainParams, seed: u64, episode: u64, leader: usize) -> Self {
        let mut rng = Rng::derive(Stream::Explore, seed, episode, leader as u64);
        let random_episode = rng.chance(t.random_episode_prob);
        Self { rng, random_episode, epsilon: t.epsilon_at(episode), hold_cdf: zeta_cdf(t.explore_hold), run: (0, 0) }
    }

    /// True when every action of this episode is random.
    pub fn random_episode(&self) -> bool {
        self.random_episode
    }

    /// The heading for this tick: random, or what `greedy` says (called only when needed).
    pub fn choose(&mut self, greedy: impl FnOnce() -> usize) -> usize {
        if self.random_episode {
            return self.rng.below(HEADINGS);
        }
        if self.run.1 > 0 {
            self.run.1 -= 1;
            return self.run.0;
        }
        if !self.rng.chance(self.epsilon) {
            return greedy();
        }
        let k = self.rng.below(HEADINGS);
        if !self.hold_cdf.is_empty() {
            let u = self.rng.uniform();
            let n = 1 + self.hold_cdf.iter().take_while(|&&c| c <= u).count().min(self.hold_cdf.len() - 1);
            self.run = (k, n - 1);
        }
        k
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

    #[test]
    fn a_run_holds_its_heading_for_a_zeta_distributed_duration() {
        let t = TrainParams { epsilon: 0.1, epsilon_decay_episodes: 0, explore_hold: 50, ..Default::default() };
        let greedy = 99;
        let (mut runs, mut ones, mut long, mut explored, mut ticks) = (0usize, 0usize, 0usize, 0usize, 0usize);
        for e in 0..200 {
            let mut x = Explorer::new(&t, 3, e, 0);
            let mut last = greedy;
            let mut len = 0;
            let mut close = |len: usize| {
                if len > 0 {
                    runs += 1;
                    ones += usize::from(len == 1);
                    long += usize::from(len >= 10);
                    assert!(len <= 50 * 2, "a run of {len} ticks");
                }
            };
            for _ in 0..300 {
                let k = x.choose(|| greedy);
                ticks += 1;
                explored += usize::from(k != greedy);
                if k == greedy || k != last {
                    close(len);
                    len = usize::from(k != greedy);
                } else {
                    len += 1;
                }
                last = k;
            }
            close(len);
        }
        // P(n = 1) = 1 / H(50, 2) = 0.61, P(n >= 10) = 0.063 (two runs of one heading in a row
        // count as one here, so the observed shares are a little lower and higher)
        let (p1, p10) = (ones as f64 / runs as f64, long as f64 / runs as f64);
        assert!((0.45..0.65).contains(&p1), "{p1}");
        assert!((0.05..0.14).contains(&p10), "{p10}");
        // runs take far more ticks than the single ticks of plain epsilon-greedy
        let share = explored as f64 / ticks as f64;
        assert!(share > 0.18, "{share}");
        // hold 1 is plain epsilon-greedy, draw for draw
        let plain = TrainParams { explore_hold: 1, ..t.clone() };
        let mut a = Explorer::new(&plain, 5, 1, 0);
        let mut rng = Rng::derive(Stream::Explore, 5, 1, 0);
        assert!(!rng.chance(plain.random_episode_prob));
        let xs: Vec<usize> = (0..300).map(|_| a.choose(|| greedy)).collect();
        let ys: Vec<usize> = (0..300).map(|_| if rng.chance(plain.epsilon) { rng.below(HEADINGS) } else { greedy }).collect();
        assert_eq!(xs, ys);
        assert!(xs.windows(2).filter(|w| w[0] == w[1] && w[0] != greedy).count() < 10);
    }
}
