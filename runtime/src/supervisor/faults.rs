//! Random kills (`run.kill_rate_hz`): a Poisson process over wall time that picks a live robot
//! from the run's seed.

use agents::model::{Rng, Stream};
use std::time::{Duration, Instant};

/// When the next random kill falls and whom it hits.
#[derive(Debug, Clone)]
pub struct KillSchedule {
    rate_hz: f64,
    rng: Rng,
    next: Instant,
}

impl KillSchedule {
    /// Kills at `rate_hz` (none at 0) from `start`, the first half a second in.
    pub fn new(rate_hz: f64, seed: u64, start: Instant) -> Self {
        Self { rate_hz, rng: Rng::derive(Stream::Policy, seed, u64::MAX, 0), next: start + Duration::from_millis(500) }
    }

    /// At `now`, with `live` candidates: the index of the one to kill when a kill is due (and
    /// there is one to kill), and schedules the next.
    pub fn due(&mut self, now: Instant, live: usize) -> Option<usize> {
        if self.rate_hz <= 0.0 || now < self.next {
            return None;
        }
        let victim = (live > 0).then(|| self.rng.below(live));
        self.next = now + Duration::from_secs_f64(-(1.0 - self.rng.uniform()).ln() / self.rate_hz);
        victim
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kills_come_at_the_rate_asked_and_the_same_seed_picks_the_same_victims() {
        let t0 = Instant::now();
        let run = |seed| {
            let mut k = KillSchedule::new(20.0, seed, t0);
            let mut victims = vec![];
            // 100 s of wall time in 1 ms steps
            for ms in 0..100_000u64 {
                if let Some(v) = k.due(t0 + Duration::from_millis(ms), 10) {
                    victims.push(v);
                }
            }
            victims
        };
        let a = run(1);
        assert_eq!(a, run(1));
        assert_ne!(a, run(2));
        // 20 per second over 99.5 s: 1990, Poisson sd 45
        assert!((1800..2180).contains(&a.len()), "{}", a.len());
        assert!(a.iter().all(|&v| v < 10));
        let mut none = KillSchedule::new(0.0, 1, t0);
        assert_eq!(none.due(t0 + Duration::from_secs(5), 10), None);
    }
}
