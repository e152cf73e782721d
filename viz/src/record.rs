//! Turning what the run published into rerun rows: the [`Recorder`]. It knows nothing of
//! iceoryx2; the recording thread hands it states, commands, metrics, learner progress and
//! supervisor events. The visual frames and headings are in `record/frames.rs`, the series and
//! text lines of metrics, progress and events in `record/series.rs`.

mod frames;
mod series;

use crate::columns::{ArenaColumns, At};
use crate::entities::{self, paths};
use crate::rr;
use crate::stats::RecorderStats;
use agents::model::HerdingParams;
use frames::Frame;
use rr::RecordingStream;
use runtime::msg::{ArenaMetrics, Command, FramePose, MetricsHeader, StateHeader};
use runtime::scenario::Scenario;
use series::RunColumns;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Now, nanoseconds since the epoch (0 before it): the `wall_time` of what is taken out of
/// shared memory.
pub(crate) fn wall_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i64).unwrap_or(0)
}

/// One state as received: the header and a copy of the poses.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// The header.
    pub header: StateHeader,
    /// Every pose, arena-major, leaders first, with the robot's heading (NaN: none).
    pub poses: Vec<FramePose>,
    /// When it was taken out of shared memory, nanoseconds since the epoch (the `wall_time`
    /// timeline).
    pub received_ns: i64,
}

/// One metrics sample as received.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// The header.
    pub header: MetricsHeader,
    /// Per arena.
    pub arenas: Vec<ArenaMetrics>,
    /// When it was taken out of shared memory, nanoseconds since the epoch.
    pub received_ns: i64,
}

/// The run's series (a row per episode or tick) are sent at least this often.
pub const RUN_FLUSH_AFTER: Duration = Duration::from_secs(1);

/// States and metrics samples buffered before the buffered rows are sent as one chunk per
/// entity...
pub const FLUSH_ROWS: usize = 256;
/// ...or this long after the first of them arrived (a live viewer lags at most this much).
pub const FLUSH_AFTER: Duration = Duration::from_millis(200);

/// Turns states, commands, metrics, learner progress and supervisor events into rerun data;
/// knows nothing of iceoryx2.
///
/// The rows of frames, headings and per-arena metrics are buffered per entity and sent as
/// chunks by [`Recorder::maybe_flush`] (after an episode end, once [`FLUSH_ROWS`] states and
/// metrics samples are buffered, or [`FLUSH_AFTER`] after the oldest of them) and at the end;
/// the run's series (a row per tick or episode) at most every [`RUN_FLUSH_AFTER`] and at the
/// end. This costs rerun a small fraction of logging row by row. Text lines, the learner's
/// progress and the drop counters are logged row by row.
pub struct Recorder {
    rec: RecordingStream,
    p: HerdingParams,
    /// The scenario, for each episode's world (`Scenario::episode_world`).
    scenario: Scenario,
    arenas: usize,
    last_round: u64,
    every: u64,
    /// J(0) of each arena's current episode.
    j0: Vec<f64>,
    columns: Vec<ArenaColumns>,
    run_columns: RunColumns,
    /// (round, episode tick) of the last metrics sample.
    last_metrics: Option<(u64, u32)>,
    /// Episodes fitted at the last learner progress recorded.
    learner_episodes: Option<u64>,
    /// The learner reported that training is complete.
    pub learner_done: bool,
    /// The largest tick latency of the current round, us.
    round_max_latency: f64,
    /// When the run's series were last sent.
    run_flushed: Instant,
    /// States and metrics samples buffered since the last flush.
    buffered: usize,
    oldest_buffered: Option<Instant>,
    episode_ended: bool,
    /// The drawn frames of recent ticks, oldest first, for the commands of their tick.
    recent: VecDeque<Frame>,
    /// (round, episode tick) of the last state.
    last_seen: Option<(u64, u32)>,
    /// The tick of the newest state that expects commands (not an episode end).
    newest_commanded: Option<u64>,
    /// Leader commands that arrived before the state of their tick.
    pending: Vec<Command>,
    logged_skipped: u64,
    logged_lost: u64,
    stats: RecorderStats,
}

impl Recorder {
    /// A recorder of `scenario` logging to `rec`; full trajectories for every `every`-th episode
    /// and the last round.
    pub fn new(rec: RecordingStream, scenario: &Scenario, every: u64) -> Self {
        let arenas = scenario.run.arenas;
        let rounds = if scenario.run.training { scenario.train.episodes.div_ceil(arenas) } else { scenario.run.episodes };
        Self {
            rec,
            p: scenario.herding.clone(),
            scenario: scenario.clone(),
            arenas,
            last_round: rounds.saturating_sub(1) as u64,
            every: every.max(1),
            j0: vec![f64::NAN; arenas],
            columns: (0..arenas).map(|_| ArenaColumns::new(scenario.herding.leaders)).collect(),
            run_columns: RunColumns::default(),
            last_metrics: None,
            learner_episodes: None,
            learner_done: false,
            round_max_latency: 0.0,
            run_flushed: Instant::now(),
            buffered: 0,
            oldest_buffered: None,
            episode_ended: false,
            recent: VecDeque::new(),
            last_seen: None,
            newest_commanded: None,
            pending: vec![],
            logged_skipped: 0,
            logged_lost: 0,
            stats: RecorderStats::default(),
        }
    }

    /// What was recorded so far.
    pub fn stats(&self) -> RecorderStats {
        self.stats.clone()
    }

    /// Sets the count of states the draining thread dropped (its backlog was full).
    pub(crate) fn set_states_dropped(&mut self, dropped: u64) {
        self.stats.states_dropped = dropped;
    }

    /// The recording stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// True when the episode of arena `a` in `round` gets full trajectories.
    pub fn traced(&self, round: u64, a: usize) -> bool {
        let episode = round * self.arenas as u64 + a as u64;
        episode.is_multiple_of(self.every) || round >= self.last_round
    }

    /// Logs the recording's name, the static scene (the scenario text; per arena its placement,
    /// walls, anchor, success circle and start regions, and the static looks of the robots,
    /// graph and headings) and the viewer layout.
    pub fn log_static(&self, name: &str, scenario_toml: &str) -> rr::RecordingStreamResult<()> {
        entities::log_static(&self.rec, &self.p, self.arenas, name, scenario_toml)
    }

    /// Sets the stream's time for the row-by-row logs (text, counters).
    fn set_times(&self, at: At) {
        self.rec.set_time_sequence("tick", at.tick as i64);
        self.rec.set_time_sequence("step", at.step as i64);
        self.rec.set_time_sequence("episode", at.episode as i64);
        self.rec.set_timestamp_nanos_since_epoch("wall_time", at.wall_ns);
    }

    /// Logs a line to [`paths::LOG`] at `at`.
    fn text(&self, at: At, level: &str, line: String) -> rr::RecordingStreamResult<()> {
        self.set_times(at);
        self.rec.log(paths::LOG, &rr::TextLog::new(line).with_level(level))
    }

    /// The `step` of a state of `round` at `episode_tick`: each round has T + 1 states (ticks
    /// 0..T-1 and the episode's end), so an episode's end is one step before the next start.
    fn step(&self, round: u64, episode_tick: u32) -> u64 {
        round * (self.p.horizon as u64 + 1) + u64::from(episode_tick)
    }

    /// The `episode` of arena `a` in `round`.
    fn episode(&self, round: u64, a: usize) -> u64 {
        round * self.arenas as u64 + a as u64
    }

    /// The states missing between `last` (round, episode tick) and `h`: before the first one
    /// seen, those of its round before it.
    fn missed_since(&self, last: Option<(u64, u32)>, h: &StateHeader) -> u64 {
        match last {
            None => u64::from(h.episode_tick),
            Some((r, t)) => self.step(h.round, h.episode_tick).saturating_sub(self.step(r, t) + 1),
        }
    }

    /// Counts one more state or metrics sample buffered.
    fn buffered_one(&mut self) {
        self.buffered += 1;
        self.oldest_buffered.get_or_insert_with(Instant::now);
    }

    /// Sends the buffered rows when an episode ended, enough states and metrics samples are
    /// buffered, or the oldest has waited long enough.
    pub fn maybe_flush(&mut self) -> rr::RecordingStreamResult<()> {
        let due = self.episode_ended || self.buffered >= FLUSH_ROWS || self.oldest_buffered.is_some_and(|t| t.elapsed() >= FLUSH_AFTER);
        if due {
            self.flush()?;
        }
        Ok(())
    }

    /// Sends every buffered row of the arenas, and the run's series when they were last sent
    /// [`RUN_FLUSH_AFTER`] ago or longer.
    pub fn flush(&mut self) -> rr::RecordingStreamResult<()> {
        for (a, c) in self.columns.iter_mut().enumerate() {
            c.flush(&self.rec, a)?;
        }
        // the run's series get a row per episode: sent once a second, not at every episode's
        // end (a chunk per row would make a long training run's file ten times larger)
        if self.run_flushed.elapsed() >= RUN_FLUSH_AFTER {
            self.flush_run()?;
        }
        self.buffered = 0;
        self.oldest_buffered = None;
        self.episode_ended = false;
        Ok(())
    }

    /// Sends the run's buffered series.
    fn flush_run(&mut self) -> rr::RecordingStreamResult<()> {
        self.run_flushed = Instant::now();
        self.run_columns.flush(&self.rec)
    }

    /// Logs the counts of skipped frames and lost states at `wall` (on `wall_time`; the other
    /// timelines keep the stream's last time).
    fn log_drop_counts(&mut self, wall: i64) -> rr::RecordingStreamResult<()> {
        self.rec.set_timestamp_nanos_since_epoch("wall_time", wall);
        self.rec.log(paths::FRAMES_SKIPPED, &rr::Scalars::single(self.stats.frames_skipped as f64))?;
        self.rec.log(paths::STATES_LOST, &rr::Scalars::single(self.stats.states_lost as f64))?;
        self.logged_skipped = self.stats.frames_skipped;
        self.logged_lost = self.stats.states_lost;
        Ok(())
    }

    /// Sends what is buffered, logs the summary, flushes and closes the recording; returns the
    /// statistics.
    pub fn finish(mut self) -> RecorderStats {
        if let Err(e) = self.flush().and_then(|_| self.flush_run()) {
            eprintln!("swarm-recorder: sending the last rows: {e}");
        }
        self.stats.heading_sets_missing += self.recent.drain(..).map(|f| f.missing()).sum::<u64>();
        let mut s = self.stats.clone();
        let level = if s.incomplete() { rr::TextLogLevel::WARN } else { rr::TextLogLevel::INFO };
        let wall = wall_ns();
        let _ = self.log_drop_counts(wall);
        self.rec.set_timestamp_nanos_since_epoch("wall_time", wall);
        let _ = self.rec.log(paths::LOG, &rr::TextLog::new(s.summary()).with_level(level));
        if let Err(e) = self.rec.flush_with_timeout(Duration::from_secs(10)) {
            eprintln!("swarm-recorder: flushing the recording: {e}");
            s.flush_error = Some(e.to_string());
        }
        self.rec.disconnect();
        s
    }
}

/// Scenarios, states, metrics and recorders for the tests of the recorder.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;
    use runtime::msg::MSG_VERSION;

    /// A scenario of 1 leader and 2 followers, horizon 5.
    pub fn scenario(arenas: usize, episodes: usize) -> Scenario {
        let text = format!("[herding]\nleaders = 1\nfollowers = 2\nhorizon = 5\n[run]\narenas = {arenas}\nepisodes = {episodes}\n");
        Scenario::from_toml(&text, "test").expect("a valid scenario")
    }

    /// A state of `s`: robot `i` at (0.5 + 0.1 i, 0.5).
    pub fn state(s: &Scenario, tick: u64, round: u64, episode_tick: u32, flags: u32) -> State {
        let p = &s.herding;
        let n = s.run.arenas * (p.leaders + p.followers);
        let header = StateHeader {
            version: MSG_VERSION,
            flags,
            tick,
            round,
            episode_tick,
            arenas: s.run.arenas as u32,
            leaders: p.leaders as u32,
            followers: p.followers as u32,
        };
        State {
            header,
            poses: (0..n).map(|i| FramePose { x: 0.5 + 0.1 * i as f64, y: 0.5, theta: f64::NAN }).collect(),
            received_ns: tick as i64 * 1000,
        }
    }

    /// A metrics sample of `s`, every arena with `j`, chi 0.5 and a reward but at the start.
    pub fn metrics(s: &Scenario, tick: u64, round: u64, episode_tick: u32, flags: u32, j: f64) -> Metrics {
        let state =
            StateHeader { version: MSG_VERSION, flags, tick, round, episode_tick, arenas: s.run.arenas as u32, ..Default::default() };
        let header =
            MetricsHeader { state, prev_latency_us: if tick == 0 { f64::NAN } else { 100.0 }, prev_total_us: 150.0, ..Default::default() };
        let reward = if flags & runtime::msg::FLAG_EPISODE_START != 0 { f64::NAN } else { 0.01 };
        Metrics { header, arenas: vec![ArenaMetrics { j, chi: 0.5, reward }; s.run.arenas], received_ns: 0 }
    }

    /// A recorder of `s` logging to memory.
    pub fn recorder(s: &Scenario, every: u64) -> Recorder {
        let (rec, _storage) = rr::RecordingStreamBuilder::new("test").memory().expect("an in-memory recording");
        Recorder::new(rec, s, every)
    }
}

#[cfg(test)]
mod tests {
    use super::testing::*;
    use runtime::msg::MSG_VERSION;

    #[test]
    fn every_kth_episode_and_the_last_round_are_traced() {
        let s = scenario(2, 3);
        let r = recorder(&s, 2);
        // episodes 0 1 | 2 3 | 4 5 (last round)
        let traced: Vec<bool> = (0..3).flat_map(|round| (0..2).map(move |a| (round, a))).map(|(round, a)| r.traced(round, a)).collect();
        assert_eq!(traced, [true, false, true, false, true, true]);
    }

    #[test]
    fn steps_and_missed_states() {
        let s = scenario(2, 3); // horizon 5: 6 steps a round
        let r = recorder(&s, 1);
        assert_eq!((r.step(0, 0), r.step(0, 5), r.step(1, 0), r.step(2, 3)), (0, 5, 6, 15));
        assert_eq!((r.episode(0, 1), r.episode(2, 0)), (1, 4));
        let h = |round, episode_tick| runtime::msg::StateHeader { version: MSG_VERSION, round, episode_tick, ..Default::default() };
        assert_eq!(r.missed_since(None, &h(0, 0)), 0);
        assert_eq!(r.missed_since(None, &h(1, 3)), 3);
        assert_eq!(r.missed_since(Some((0, 4)), &h(0, 5)), 0);
        assert_eq!(r.missed_since(Some((0, 5)), &h(1, 2)), 2);
        // an older state (a restarted world) is no loss
        assert_eq!(r.missed_since(Some((2, 0)), &h(1, 0)), 0);
    }

    #[test]
    fn the_summary_counts_the_headings_never_drawn() {
        let s = scenario(1, 1);
        let mut r = recorder(&s, 1);
        r.on_states(&[state(&s, 0, 0, 0, runtime::msg::FLAG_EPISODE_START)], false).expect("recorded");
        r.set_states_dropped(2);
        let st = r.finish();
        assert_eq!((st.frames, st.heading_sets, st.heading_sets_missing, st.states_dropped), (1, 0, 1, 2));
        assert_eq!(st.flush_error, None);
    }
}
