//! `summary.json`: what the supervisor writes at the end of every run, whatever happened.

use super::{Percentiles, RecordingStats, WorldStats};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// One child process in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessRecord {
    /// `world`, `leader`, `follower`, `learner`.
    pub role: String,
    /// Robot id (0 for the world).
    pub id: usize,
    /// OS process id (on its host).
    pub pid: u32,
    /// The robot host it ran on (`[[hosts.remote]]`'s name); absent: the supervisor's host.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// How it ended: `exit 0`, `exit 3`, `signal 9`, or `running` when it had to be killed.
    pub exit: String,
}

/// The episode metrics of a run, as the evaluator reports them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// Arena-episodes.
    pub episodes: usize,
    /// Fraction with every follower within r at T.
    pub success: f64,
    /// 95 % Wilson interval.
    pub success_low: f64,
    /// 95 % Wilson interval.
    pub success_high: f64,
    /// Mean chi(T).
    pub chi: f64,
    /// Mean J(T)/J(0).
    pub j_ratio: f64,
}

/// `summary.json` of a run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `ok`, or what went wrong.
    pub status: String,
    /// The run folder.
    pub run_dir: PathBuf,
    /// The iceoryx2 service prefix of the run.
    pub service_prefix: String,
    /// The iceoryx2 namespace tag (files `/dev/shm/swarm_<tag>_*`).
    pub namespace: String,
    /// Every child.
    pub processes: Vec<ProcessRecord>,
    /// Ticks stepped.
    pub ticks: u64,
    /// Episode rounds completed.
    pub rounds: u64,
    /// Arenas per tick.
    pub arenas: usize,
    /// Commands that missed their deadline.
    pub deadline_misses: u64,
    /// Commands the world refused.
    pub rejected_commands: u64,
    /// Publish-to-last-command latency, microseconds.
    pub tick_latency_us: Percentiles,
    /// Whole tick, microseconds.
    pub tick_total_us: Percentiles,
    /// Episode metrics.
    pub metrics: Option<RunMetrics>,
    /// Wall time of the run, seconds.
    pub wall_s: f64,
    /// Files of the namespace left in /dev/shm after cleanup (should be empty).
    pub shm_left: Vec<String>,
    /// Transitions the leaders sent to the learner (training runs).
    pub transitions_sent: u64,
    /// Transitions the learner received (training runs).
    pub transitions_received: u64,
    /// Transitions each leader sent, by leader id (training runs).
    #[serde(default)]
    pub transitions_sent_per_leader: Vec<u64>,
    /// Transitions the learner received from each leader, by leader id (training runs).
    #[serde(default)]
    pub transitions_received_per_leader: Vec<u64>,
    /// Transitions the learner refused (duplicates, malformed).
    pub transitions_refused: u64,
    /// Episodes the learner had fitted at the end (training runs).
    pub episodes_fitted: u64,
    /// The trained Q-network (training runs).
    pub qnet: Option<PathBuf>,
    /// The last learner checkpoint (training runs).
    pub checkpoint: Option<PathBuf>,
    /// Processes restarted by their restart policy.
    pub restarts: u64,
    /// Supervisor events: restarts, injected kills.
    pub events: Vec<String>,
    /// Commands that arrived after their tick.
    pub stale_commands: u64,
    /// Mean resident set size per robot process, MiB (sampled while running).
    pub rss_mib: Option<f64>,
    /// Mean proportional set size per robot process, MiB (shared pages divided among sharers).
    pub pss_mib: Option<f64>,
    /// Transitions resent to a restarted learner.
    pub transitions_resent: u64,
    /// The rerun recording of the run, when one was written.
    pub recording: Option<PathBuf>,
    /// How to open the recording, or why there is none.
    pub recording_note: String,
    /// What the recorder counted (`recording.stats.json`): frames drawn and skipped, states
    /// and metrics lost.
    pub recorder: Option<RecordingStats>,
}

/// Aggregates the world's episodes into the evaluator's metrics.
pub fn metrics_of(stats: &WorldStats) -> Option<RunMetrics> {
    let n = stats.episodes.len();
    if n == 0 {
        return None;
    }
    let k = stats.episodes.iter().filter(|e| e.success).count();
    let (lo, hi) = agents::eval::wilson(k, n);
    Some(RunMetrics {
        episodes: n,
        success: k as f64 / n as f64,
        success_low: lo,
        success_high: hi,
        chi: stats.episodes.iter().map(|e| e.chi).sum::<f64>() / n as f64,
        j_ratio: stats.episodes.iter().map(|e| e.j_end / e.j0).sum::<f64>() / n as f64,
    })
}
