//! The run folder: every file a run leaves, by name, and the typed contents that its processes
//! write and the supervisor, the recorder and the user read.
//!
//! | file | written by | type |
//! |---|---|---|
//! | `scenario.toml` | supervisor, before any child starts | [`crate::scenario::Scenario`] |
//! | `world.ready` | world, once its services exist | empty |
//! | `trace.jsonl` | world, a line per arena and tick of a traced round | [`TraceLine`] |
//! | `world-stats.json` | world, at its end | [`WorldStats`] |
//! | `robot<id>-stats.json` | each robot, at its end | [`RobotStats`] |
//! | `learner-stats.json`, `learner-base.json`, `checkpoint.bin`, `qnet.json` | learner | [`LearnerStats`], its start, `learner::Checkpoint`, `agents::nets::QFile` |
//! | `progress.csv` | learner, a row per fitted episode (`swarm plot` draws it) | [`ProgressRow`] |
//! | `recorder.ready`, `recording.rrd`, `recording.stats.json` | recorder | empty, rerun, [`RecordingStats`] |
//! | `summary.json` | supervisor, at the end, whatever happened | [`Summary`] |
//! | `stress-report.json` | `swarm stress` | its report |
//! | `hosts/<name>.json`, `hosts/supervisor.json` | supervisor, when robots run on other hosts | each host's credentials, mode 0600 |
//! | `logs/<role>[<id>].log` | every child's stdout and stderr | text |

mod progress;
mod stats;
mod summary;

pub use progress::{read_progress, ProgressLog, ProgressRow, PROGRESS_HEADER};
pub use stats::{EpisodeMetrics, LearnerStats, Percentiles, RecordingStats, RobotStats, TraceLine, WorldStats};
pub use summary::{metrics_of, ProcessRecord, RunMetrics, Summary};

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A failure to read or write a file of the run folder.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// The file is not there.
    #[error("{} is missing", .0.display())]
    Missing(PathBuf),
    /// It could not be read, written or created.
    #[error("cannot {what} {}: {source}", .path.display())]
    Io {
        /// read, write, create.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
    /// It is not what its writer writes.
    #[error("{} is malformed: {why}", .path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// serde's error.
        why: String,
    },
}

/// A run folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run folder at `root` (nothing is created).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// Creates the folder and its `logs/`.
    pub fn create(root: impl Into<PathBuf>) -> Result<Self, RunDirError> {
        let d = Self::new(root);
        std::fs::create_dir_all(d.logs()).map_err(|source| RunDirError::Io { what: "create", path: d.root.clone(), source })?;
        Ok(d)
    }

    /// The folder itself.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// The folder's last component (the run's name in service prefixes).
    pub fn name(&self) -> Option<String> {
        self.root.file_name().map(|n| n.to_string_lossy().into_owned())
    }

    /// `scenario.toml`: the run's scenario, as every child reads it.
    pub fn scenario(&self) -> PathBuf {
        self.root.join("scenario.toml")
    }
    /// `world.ready`: the world's services exist.
    pub fn world_ready(&self) -> PathBuf {
        self.root.join("world.ready")
    }
    /// `recorder.ready`: the recorder's ports are open.
    pub fn recorder_ready(&self) -> PathBuf {
        self.root.join("recorder.ready")
    }
    /// `trace.jsonl`.
    pub fn trace(&self) -> PathBuf {
        self.root.join("trace.jsonl")
    }
    /// `world-stats.json`.
    pub fn world_stats(&self) -> PathBuf {
        self.root.join("world-stats.json")
    }
    /// `robot<id>-stats.json`.
    pub fn robot_stats(&self, id: usize) -> PathBuf {
        self.root.join(format!("robot{id}-stats.json"))
    }
    /// `learner-stats.json`.
    pub fn learner_stats(&self) -> PathBuf {
        self.root.join("learner-stats.json")
    }
    /// `learner-base.json`: the episodes a (resumed) learner started from.
    pub fn learner_base(&self) -> PathBuf {
        self.root.join("learner-base.json")
    }
    /// `checkpoint.bin`: the learner's last checkpoint.
    pub fn checkpoint(&self) -> PathBuf {
        self.root.join("checkpoint.bin")
    }
    /// `progress.csv`: the learning curve, a row per fitted episode.
    pub fn progress(&self) -> PathBuf {
        self.root.join("progress.csv")
    }
    /// `qnet.json`: the trained Q-network.
    pub fn qnet(&self) -> PathBuf {
        self.root.join("qnet.json")
    }
    /// `recording.rrd`.
    pub fn recording(&self) -> PathBuf {
        self.root.join("recording.rrd")
    }
    /// `recording.stats.json`: what the recorder counted.
    pub fn recording_stats(&self) -> PathBuf {
        self.recording().with_extension("stats.json")
    }
    /// `processes.json`: the run's children while it runs (`live::ProcessTable`).
    pub fn processes(&self) -> PathBuf {
        self.root.join("processes.json")
    }
    /// `summary.json`.
    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }
    /// `hosts/`: every host's credentials (`<name>.json`, mode 0600), each robot host's to start
    /// its agent with, and the supervisor's own (`supervisor.json`).
    pub fn credentials(&self) -> PathBuf {
        self.root.join("hosts")
    }
    /// `stress-report.json`.
    pub fn stress_report(&self) -> PathBuf {
        self.root.join("stress-report.json")
    }
    /// `logs/`.
    pub fn logs(&self) -> PathBuf {
        self.root.join("logs")
    }
    /// The log of a child: `logs/world.log`, `logs/learner.log`, `logs/recorder.log`,
    /// `logs/leader0.log`, `logs/follower3.log`.
    pub fn log(&self, role: &str, id: usize) -> PathBuf {
        match role {
            "world" | "learner" | "recorder" | "supervisor" => self.logs().join(format!("{role}.log")),
            _ => self.logs().join(format!("{role}{id}.log")),
        }
    }

    /// Reads a JSON file of the folder.
    pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, RunDirError> {
        let text = std::fs::read_to_string(path).map_err(|source| match source.kind() {
            std::io::ErrorKind::NotFound => RunDirError::Missing(path.to_path_buf()),
            _ => RunDirError::Io { what: "read", path: path.to_path_buf(), source },
        })?;
        serde_json::from_str(&text).map_err(|e| RunDirError::Malformed { path: path.to_path_buf(), why: e.to_string() })
    }

    /// Reads a JSON file when it is there and well formed; else the default (a process that
    /// died before it wrote its statistics).
    pub fn read_or_default<T: DeserializeOwned + Default>(path: &Path) -> T {
        Self::read_json(path).unwrap_or_default()
    }

    /// Writes `value` as pretty JSON, atomically (a reader never sees half a file).
    pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), RunDirError> {
        let text =
            serde_json::to_string_pretty(value).map_err(|e| RunDirError::Malformed { path: path.to_path_buf(), why: e.to_string() })?;
        Self::write(path, text.as_bytes())
    }

    /// Writes `bytes` atomically.
    pub fn write(path: &Path, bytes: &[u8]) -> Result<(), RunDirError> {
        agents::write_atomic(path, bytes).map_err(|source| RunDirError::Io { what: "write", path: path.to_path_buf(), source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_are_the_ones_the_readers_expect() {
        let d = RunDir::new("runs/x");
        assert_eq!(d.robot_stats(7), Path::new("runs/x/robot7-stats.json"));
        assert_eq!(d.log("follower", 3), Path::new("runs/x/logs/follower3.log"));
        assert_eq!(d.log("learner", 0), Path::new("runs/x/logs/learner.log"));
        assert_eq!(d.recording_stats(), Path::new("runs/x/recording.stats.json"));
        assert_eq!(d.progress(), Path::new("runs/x/progress.csv"));
        assert_eq!(d.name().as_deref(), Some("x"));
    }

    #[test]
    fn a_missing_file_is_told_from_a_malformed_one() {
        let dir = std::env::temp_dir().join(format!("swarm-rundir-{}", std::process::id()));
        let d = RunDir::create(&dir).unwrap();
        assert!(matches!(RunDir::read_json::<WorldStats>(&d.world_stats()), Err(RunDirError::Missing(_))));
        std::fs::write(d.world_stats(), "{ not json").unwrap();
        let e = RunDir::read_json::<WorldStats>(&d.world_stats()).unwrap_err();
        assert!(matches!(e, RunDirError::Malformed { .. }), "{e}");
        assert!(e.to_string().contains("world-stats.json is malformed"), "{e}");
        let stats = WorldStats { ticks: 7, ..Default::default() };
        RunDir::write_json(&d.world_stats(), &stats).unwrap();
        assert_eq!(RunDir::read_json::<WorldStats>(&d.world_stats()).unwrap(), stats);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
