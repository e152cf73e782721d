//! The series and text lines: the task metrics of every arena, the episodes' outcomes, the
//! runtime's tick latency and counters (from the world's metrics), the learner's progress and
//! the supervisor's events.

use super::{Metrics, Recorder};
use crate::columns::{self, At};
use crate::entities::paths;
use crate::rr;
use rr::RecordingStream;
use runtime::msg::{
    ArenaMetrics, LearnerProgress, MetricsHeader, StateHeader, SupervisorEvent, EVENT_ERROR, EVENT_WARN, FLAG_EPISODE_END,
    FLAG_EPISODE_START, FLAG_STOP, MSG_VERSION,
};

/// The series of the whole run (not per arena).
#[derive(Default)]
pub(super) struct RunColumns {
    latency: columns::Series,
    total: columns::Series,
    misses: columns::Series,
    rejected: columns::Series,
    j_ratio: columns::Series,
    chi_end: columns::Series,
    success: columns::Series,
    round_max: columns::Series,
    round_misses: columns::Series,
}

impl RunColumns {
    /// Sends every buffered row.
    pub(super) fn flush(&mut self, rec: &RecordingStream) -> rr::RecordingStreamResult<()> {
        self.latency.flush(rec, "runtime/tick_latency_us")?;
        self.total.flush(rec, "runtime/tick_total_us")?;
        self.misses.flush(rec, "runtime/deadline_misses")?;
        self.rejected.flush(rec, "runtime/rejected_commands")?;
        self.round_max.flush(rec, "runtime/round_max_latency_us")?;
        self.round_misses.flush(rec, "runtime/round_deadline_misses")?;
        self.j_ratio.flush(rec, "episodes/J_ratio")?;
        self.chi_end.flush(rec, "episodes/chi")?;
        self.success.flush(rec, "episodes/success")
    }
}

impl Recorder {
    /// Records a batch of metrics samples, oldest first: J, chi and the reward of every arena
    /// (per tick in traced episodes), the episode starts and ends, the tick latency and the
    /// runtime's counters. Metrics are never skipped; samples that never arrived are counted
    /// as `metrics_lost`.
    pub fn on_metrics(&mut self, batch: &[Metrics]) -> rr::RecordingStreamResult<()> {
        for m in batch {
            self.on_metrics_sample(m)?;
        }
        Ok(())
    }

    /// Records one metrics sample (a stop's is counted and nothing else).
    fn on_metrics_sample(&mut self, m: &Metrics) -> rr::RecordingStreamResult<()> {
        self.stats.metrics += 1;
        let h = &m.header.state;
        if h.version != MSG_VERSION {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        if h.flags & FLAG_STOP != 0 {
            return Ok(());
        }
        if h.arenas as usize != self.arenas || m.arenas.len() < self.arenas {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        self.stats.metrics_lost += self.missed_since(self.last_metrics, h);
        self.last_metrics = Some((h.round, h.episode_tick));
        let first =
            At { tick: h.tick, step: self.step(h.round, h.episode_tick), episode: self.episode(h.round, 0), wall_ns: m.received_ns };
        self.record_runtime(&m.header, first);
        for (a, v) in m.arenas.iter().enumerate().take(self.arenas) {
            self.record_arena_metrics(h, a, *v, At { episode: self.episode(h.round, a), ..first })?;
        }
        if h.flags & FLAG_EPISODE_END != 0 {
            self.episode_ended = true;
        }
        self.buffered_one();
        Ok(())
    }

    /// Buffers the runtime's figures of the tick before `first` (an episode's start repeats
    /// the end's: no tick between): every tick of a round with a traced episode; of the other
    /// rounds, the round's largest latency and its misses at the round's end.
    fn record_runtime(&mut self, runtime: &MetricsHeader, first: At) {
        let h = &runtime.state;
        let traced_round = (0..self.arenas).any(|a| self.traced(h.round, a));
        if h.flags & FLAG_EPISODE_START == 0 && h.tick > 0 {
            let at = At { tick: h.tick - 1, step: first.step.saturating_sub(1), ..first };
            let rc = &mut self.run_columns;
            if runtime.prev_latency_us.is_finite() {
                self.round_max_latency = self.round_max_latency.max(runtime.prev_latency_us);
                if traced_round {
                    rc.latency.push(at, runtime.prev_latency_us);
                    rc.total.push(at, runtime.prev_total_us);
                }
            }
            if traced_round {
                rc.misses.push(at, runtime.deadline_misses as f64);
                rc.rejected.push(at, runtime.rejected_commands as f64);
            }
        }
        if h.flags & FLAG_EPISODE_END != 0 {
            let rc = &mut self.run_columns;
            rc.round_max.push(first, self.round_max_latency);
            rc.round_misses.push(first, runtime.deadline_misses as f64);
            self.round_max_latency = 0.0;
        }
    }

    /// Records arena `a`'s metrics `v` of the state `h` at `at`: the episode's start (a log
    /// line), J, chi and the reward when the episode is traced, the episode's outcome at its
    /// end (J(T)/J(0), chi(T), success, a log line).
    fn record_arena_metrics(&mut self, h: &StateHeader, a: usize, v: ArenaMetrics, at: At) -> rr::RecordingStreamResult<()> {
        if h.flags & FLAG_EPISODE_START != 0 {
            self.stats.episodes_started += 1;
            self.j0[a] = v.j;
            let line = format!(
                "episode {} (round {}, arena {a}) starts at tick {}: J(0) = {:.4}, chi(0) = {:.2}",
                at.episode, h.round, h.tick, v.j, v.chi
            );
            self.text(at, rr::TextLogLevel::INFO, line)?;
        }
        // per tick in traced episodes; every episode gets its outcome below
        if self.traced(h.round, a) {
            let cols = &mut self.columns[a];
            cols.j.push(at, v.j);
            cols.chi.push(at, v.chi);
            if v.reward.is_finite() {
                cols.reward.push(at, v.reward);
            }
        }
        if h.flags & FLAG_EPISODE_END != 0 {
            let herded = v.chi == 1.0;
            let rc = &mut self.run_columns;
            rc.j_ratio.push(at, v.j / self.j0[a]);
            rc.chi_end.push(at, v.chi);
            rc.success.push(at, if herded { 1.0 } else { 0.0 });
            let line = format!(
                "episode {} (round {}, arena {a}) ends at tick {}: J(T) = {:.4}, chi(T) = {:.2}{}",
                at.episode,
                h.round,
                h.tick,
                v.j,
                v.chi,
                if herded { ", herded" } else { "" }
            );
            self.text(at, rr::TextLogLevel::INFO, line)?;
        }
        Ok(())
    }

    /// Records the learner's progress: its loss, the return of the episode it fitted, the mean
    /// return of the last 100 and the weights version, on the `episode` (episodes fitted) and
    /// `wall_time` timelines. Progress of no fitted episode, or of no more episodes than the
    /// last recorded, is skipped (it still tells whether training is complete).
    pub fn on_progress(&mut self, p: &LearnerProgress, wall_ns: i64) -> rr::RecordingStreamResult<()> {
        if p.version != MSG_VERSION {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        self.learner_done |= p.done != 0;
        if p.episodes == 0 || self.learner_episodes.is_some_and(|e| e >= p.episodes) {
            return Ok(());
        }
        self.learner_episodes = Some(p.episodes);
        self.stats.learner_updates += 1;
        let rec = &self.rec;
        rec.reset_time();
        rec.set_time_sequence("episode", p.episodes as i64);
        rec.set_timestamp_nanos_since_epoch("wall_time", wall_ns);
        rec.log("learner/loss", &rr::Scalars::single(p.loss))?;
        rec.log("learner/return", &rr::Scalars::single(p.last_return))?;
        rec.log("learner/mean_return", &rr::Scalars::single(p.mean_return))?;
        rec.log("learner/weights_version", &rr::Scalars::single(p.episodes as f64))?;
        rec.reset_time();
        Ok(())
    }

    /// Records a supervisor event as a text line on the `wall_time` timeline.
    pub fn on_event(&mut self, e: &SupervisorEvent) -> rr::RecordingStreamResult<()> {
        if e.version != MSG_VERSION {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        self.stats.events += 1;
        let level = match e.level {
            EVENT_ERROR => rr::TextLogLevel::ERROR,
            EVENT_WARN => rr::TextLogLevel::WARN,
            _ => rr::TextLogLevel::INFO,
        };
        let rec = &self.rec;
        rec.reset_time();
        rec.set_timestamp_nanos_since_epoch("wall_time", e.wall_ns);
        let line = format!("[{} {} pid {}] {}: {}", e.role(), e.id, e.pid, e.kind(), e.text());
        rec.log(paths::SUPERVISOR, &rr::TextLog::new(line).with_level(level))?;
        rec.reset_time();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::record::testing::*;
    use crate::record::Metrics;
    use runtime::msg::{LearnerProgress, SupervisorEvent, EVENT_WARN, FLAG_EPISODE_END, FLAG_EPISODE_START, FLAG_STOP, MSG_VERSION};

    #[test]
    fn metrics_are_all_recorded_and_gaps_counted() {
        let s = scenario(2, 2); // horizon 5: 6 samples a round
        let mut r = recorder(&s, 1);
        let mut batch: Vec<Metrics> =
            (0..5).map(|t| metrics(&s, t, 0, t as u32, if t == 0 { FLAG_EPISODE_START } else { 0 }, 1.0)).collect();
        batch.push(metrics(&s, 5, 0, 5, FLAG_EPISODE_END, 0.5));
        batch.push(metrics(&s, 5, 1, 0, FLAG_EPISODE_START, 1.0));
        r.on_metrics(&batch).unwrap();
        assert_eq!((r.stats().metrics, r.stats().metrics_lost, r.stats().episodes_started), (7, 0, 4));
        // per arena: J every sample, the reward everywhere but the starts
        assert_eq!((r.columns[0].j.len(), r.columns[1].chi.len(), r.columns[0].reward.len()), (7, 7, 5));
        // the tick latency of ticks 0..4 (the starts repeat the end's), one episode end per arena
        assert_eq!((r.run_columns.latency.len(), r.run_columns.misses.len(), r.run_columns.j_ratio.len()), (5, 5, 2));
        // ticks 1 and 2 of round 1 never arrived
        r.on_metrics(&[metrics(&s, 8, 1, 3, 0, 1.0)]).unwrap();
        assert_eq!(r.stats().metrics_lost, 2);
        // another version is refused and counted
        let mut bad = metrics(&s, 9, 1, 4, 0, 1.0);
        bad.header.state.version += 1;
        r.on_metrics(&[bad]).unwrap();
        assert_eq!((r.stats().bad_messages, r.stats().metrics), (1, 9));
    }

    #[test]
    fn untraced_episodes_get_their_outcome_and_the_round_its_largest_latency() {
        let s = scenario(2, 3); // every 4th episode: round 0 traces arena 0, round 1 nothing
        let mut r = recorder(&s, 4);
        let round = |r0: u64, t0: u64| -> Vec<Metrics> {
            let mut b: Vec<Metrics> =
                (0..5).map(|t| metrics(&s, t0 + t, r0, t as u32, if t == 0 { FLAG_EPISODE_START } else { 0 }, 1.0)).collect();
            b.push(metrics(&s, t0 + 5, r0, 5, FLAG_EPISODE_END, 0.25));
            b
        };
        r.on_metrics(&round(1, 5)).unwrap();
        assert_eq!((r.columns[0].j.len(), r.columns[1].j.len()), (0, 0));
        assert_eq!((r.run_columns.latency.len(), r.run_columns.round_max.len(), r.run_columns.j_ratio.len()), (0, 1, 2));
        assert_eq!(r.round_max_latency, 0.0, "reset at the round's end");
        assert!(r.episode_ended);
        assert_eq!(r.j0, [1.0, 1.0]);
        // a stop's metrics are counted, nothing else
        r.on_metrics(&[metrics(&s, 11, 0, 0, FLAG_STOP, 1.0)]).unwrap();
        assert_eq!((r.stats().metrics, r.stats().bad_messages, r.stats().metrics_lost), (7, 0, 0));
    }

    #[test]
    fn learner_progress_is_recorded_once_per_version() {
        let s = scenario(1, 1);
        let mut r = recorder(&s, 1);
        let p = |episodes, done| LearnerProgress { version: MSG_VERSION, episodes, done, loss: 0.1, ..Default::default() };
        for (e, d) in [(0, 0), (1, 0), (2, 0), (2, 0), (3, 1)] {
            r.on_progress(&p(e, d), 0).unwrap();
        }
        assert_eq!(r.stats().learner_updates, 3);
        assert!(r.learner_done);
        r.on_event(&SupervisorEvent::new(EVENT_WARN, "follower", 3, 99, "exited", "follower 3 (pid 99) ended with signal 9")).unwrap();
        assert_eq!(r.stats().events, 1);
        let mut bad = SupervisorEvent::new(EVENT_WARN, "world", 0, 1, "exited", "");
        bad.version += 1;
        r.on_event(&bad).unwrap();
        assert_eq!((r.stats().events, r.stats().bad_messages), (1, 1));
    }
}
