//! What each process of a run measured, as it writes it into the run folder.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Latency percentiles in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Samples.
    pub count: usize,
}

impl Percentiles {
    /// Percentiles of `samples` (sorted in place).
    pub fn of(samples: &mut [f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Self { p50: at(0.5), p90: at(0.9), p99: at(0.99), max: at(1.0), count: samples.len() }
    }
}

/// The outcome of one arena-episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Episode index (round * arenas + arena).
    pub episode: u64,
    /// Arena.
    pub arena: usize,
    /// J(0).
    pub j0: f64,
    /// J(T).
    pub j_end: f64,
    /// chi(T).
    pub chi: f64,
    /// Every follower within r at T.
    pub success: bool,
}

/// What the world measured, written to `world-stats.json` in the run folder.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WorldStats {
    /// Ticks stepped.
    pub ticks: u64,
    /// Episode rounds completed (each runs every arena).
    pub rounds: u64,
    /// Commands that missed their tick's deadline (robot held still).
    pub deadline_misses: u64,
    /// Commands refused: wrong version, unknown robot, stale tick, non-finite numbers.
    pub rejected_commands: u64,
    /// Publish-to-last-command latency per tick, microseconds.
    pub tick_latency_us: Percentiles,
    /// Whole tick (exchange + physics + trace), microseconds.
    pub tick_total_us: Percentiles,
    /// Every arena-episode.
    pub episodes: Vec<EpisodeMetrics>,
    /// Why the world stopped early, if it did.
    pub stopped_early: Option<String>,
    /// Commands that arrived after their tick (dropped).
    pub stale_commands: u64,
    /// Real-time ticks that took longer than their period.
    pub overruns: u64,
    /// Refusals written to the world's log (the first 1000).
    #[serde(skip)]
    pub logged: u64,
    /// Times the world woke up to collect commands, over all ticks.
    #[serde(default)]
    pub exchange_wakes: u64,
    /// Whether the world woke the robots at SCHED_FIFO (the world's `FanOut`).
    #[serde(default)]
    pub fanout_fifo: bool,
    /// The CPU the world ran on when it pinned itself (the world's `pin_world`).
    #[serde(default)]
    pub world_cpu: Option<usize>,
}

/// What a robot did, written to `robot<id>-stats.json` at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotStats {
    /// Ticks answered.
    pub ticks: u64,
    /// States with another layout or version, ignored.
    pub bad_states: u64,
    /// Transitions sent to the learner (training leaders), each counted once.
    pub transitions_sent: u64,
    /// Transitions sent again to a restarted learner.
    pub transitions_resent: u64,
    /// Resident set size when the world said stop, KiB.
    pub rss_kib: Option<f64>,
    /// Proportional set size when the world said stop, KiB.
    pub pss_kib: Option<f64>,
}

/// What the learner measured, written to `learner-stats.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerStats {
    /// Transitions received from each leader in this run.
    pub transitions_received: Vec<u64>,
    /// Transitions refused (duplicates, malformed, stale), with the first reasons.
    pub refused: u64,
    /// The first few refusal reasons.
    pub refusals: Vec<String>,
    /// Episodes fitted in total (including those of a resumed checkpoint).
    pub episodes_fitted: u64,
    /// Episodes the run started from (0 unless resumed).
    pub resumed_from: u64,
    /// Checkpoints written.
    pub checkpoints: Vec<PathBuf>,
    /// The final Q-network file.
    pub qnet: Option<PathBuf>,
}

/// One line of a trace: the state at the start of tick `tick`, the headings taken, R_t.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TraceLine {
    /// Arena index (runs only; absent in a rollout).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arena: Option<usize>,
    /// Episode.
    pub episode: u64,
    /// Tick within the episode.
    pub tick: usize,
    /// Leader positions.
    pub leaders: Vec<[f64; 2]>,
    /// Follower positions.
    pub followers: Vec<[f64; 2]>,
    /// Heading index of each leader (-1: no command arrived, held still).
    pub actions: Vec<i64>,
    /// J(t) - J(t+1).
    pub reward: f64,
    /// Every robot's heading (rad; leaders, then followers) where the world's robots have one
    /// (GRITSbots); absent for points and discs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub headings: Option<Vec<f64>>,
    /// The episode's anchor, in a scenario that draws one per episode (absent otherwise: the
    /// scenario's `herding.anchor`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor: Option<[f64; 2]>,
}

/// What the recorder saw and did, written to `recording.stats.json` when it closes the
/// recording.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingStats {
    /// States received (including the stop).
    pub states: u64,
    /// Visual frames logged (one per arena and state of a traced episode).
    pub frames: u64,
    /// Visual frames of traced episodes not drawn because newer states were already pending.
    pub frames_skipped: u64,
    /// States that never reached the recorder (its buffer overflowed), from gaps in the ticks.
    pub states_lost: u64,
    /// States the recorder received but dropped: its backlog was full (the recording thread,
    /// at its low priority, got too little CPU).
    pub states_dropped: u64,
    /// Leader commands drawn as heading arrows (one per leader, arena and tick).
    pub heading_sets: u64,
    /// Heading sets of drawn frames never drawn: the leader's command did not reach the
    /// recorder (its buffer overflowed) or came too late.
    pub heading_sets_missing: u64,
    /// States or commands of another version or layout, ignored.
    pub bad_messages: u64,
    /// Arena-episodes that started (from the metrics).
    pub episodes_started: u64,
    /// A stop state was seen.
    pub stopped: bool,
    /// Metrics samples received (one per state).
    pub metrics: u64,
    /// Metrics samples that never reached the recorder (gaps in the ticks): 0 unless it fell
    /// [`crate::msg::METRICS_DEPTH`] ticks behind.
    pub metrics_lost: u64,
    /// Learner progress messages recorded (one per fitted episode).
    pub learner_updates: u64,
    /// Supervisor events recorded.
    pub events: u64,
    /// rerun's error when the last flush did not reach every sink: a viewer (`--viewer`,
    /// `--connect`) that is gone or never listened. The file is written all the same.
    pub flush_error: Option<String>,
    /// Why the recorder stopped: `Stop` (the world's stop state), `Terminated` (a signal),
    /// `WorldGone`, `Orphaned` (its parent died).
    #[serde(default)]
    pub ending: String,
    /// CPU time the recorder used, milliseconds; `null` when the system did not tell.
    #[serde(default)]
    pub cpu_ms: Option<f64>,
}
