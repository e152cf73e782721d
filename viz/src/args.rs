//! The command line of `swarm-recorder`, the CPU priorities its recording thread may take among
//! them. It uses no other module of the crate.

use clap::{Parser, ValueEnum};
use std::path::{Path, PathBuf};

pub use runtime::child::DEFAULT_CONNECT_URL;

/// swarm-recorder: logs a running swarm to rerun (a `.rrd` file, a spawned viewer, or a running one).
#[derive(Debug, Clone, Parser)]
#[command(name = "swarm-recorder", version)]
pub struct Args {
    /// The run, as the supervisor gives it (runtime::child::RecorderArgs).
    #[command(flatten)]
    pub run: runtime::child::RecorderArgs,
    /// The recording file (default: RUN_DIR/recording.rrd).
    #[arg(long, value_name = "FILE.rrd")]
    pub out: Option<PathBuf>,
    /// How long to wait for the world to create the run's services.
    #[arg(long, default_value_t = 60_000)]
    pub startup_timeout_ms: u64,
    /// The CPU priority of the recording thread (and of rerun's threads; the thread that drains
    /// shared memory keeps the process's): `idle` runs it only when no process of the run wants
    /// a core (SCHED_IDLE), `low` is nice 19, `normal` leaves it as started.
    #[arg(long, value_enum, default_value_t = Priority::Idle)]
    pub priority: Priority,
}

impl Args {
    /// The recording file.
    pub fn out_path(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| default_recording(&self.run.run_dir))
    }

    /// The statistics file next to the recording: `<recording>.stats.json`.
    pub fn stats_path(&self) -> PathBuf {
        self.out_path().with_extension("stats.json")
    }
}

/// The default recording file of a run folder.
pub fn default_recording(run_dir: &Path) -> PathBuf {
    run_dir.join("recording.rrd")
}

/// How the recorder shares the CPU with the run's processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Priority {
    /// As started.
    Normal,
    /// Nice 19.
    Low,
    /// Linux SCHED_IDLE: only when a core would otherwise idle.
    Idle,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(extra: &[&str]) -> Args {
        let base = ["swarm-recorder", "--run-dir", "/runs/r", "--ns", "tag", "--prefix", "swarm/r"];
        Args::try_parse_from(base.iter().chain(extra)).expect("valid arguments")
    }

    #[test]
    fn defaults_and_file_names() {
        let a = parse(&[]);
        assert_eq!((a.run.viewer, a.run.connect.as_deref(), a.run.trajectory_every), (false, None, 1));
        assert_eq!((a.startup_timeout_ms, a.priority, a.run.ready_file.as_deref()), (60_000, Priority::Idle, None));
        assert_eq!(a.out_path(), PathBuf::from("/runs/r/recording.rrd"));
        assert_eq!(a.stats_path(), PathBuf::from("/runs/r/recording.stats.json"));
        let a = parse(&["--out", "/tmp/x.rrd", "--priority", "low", "--trajectory-every", "5"]);
        assert_eq!((a.stats_path(), a.priority, a.run.trajectory_every), (PathBuf::from("/tmp/x.stats.json"), Priority::Low, 5));
    }

    #[test]
    fn connect_without_a_url_takes_the_default() {
        assert_eq!(parse(&["--connect"]).run.connect.as_deref(), Some(DEFAULT_CONNECT_URL));
        assert_eq!(parse(&["--connect", "rerun+http://h:1/proxy"]).run.connect.as_deref(), Some("rerun+http://h:1/proxy"));
    }

    #[test]
    fn trajectory_every_is_at_least_one() {
        let base = ["swarm-recorder", "--run-dir", "d", "--ns", "t", "--prefix", "p", "--trajectory-every", "0"];
        assert!(Args::try_parse_from(base).is_err());
    }
}
