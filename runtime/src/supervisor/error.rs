//! How a run fails: [`Failure`] says what happened, [`RunError`] where (the run folder) and
//! what was recorded until then (the summary).

use super::spawn::SpawnError;
use crate::learner::CheckpointError;
use crate::rundir::{RunDirError, Summary};
use crate::transport::IpcError;
use std::path::PathBuf;
use std::time::Duration;

/// What made a run fail.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// The scenario is invalid.
    #[error("scenario: {0}")]
    Scenario(String),
    /// The leaders' policy cannot be built (a missing Q-file).
    #[error("policy: {0}")]
    Policy(String),
    /// The checkpoint to resume from cannot be read.
    #[error(transparent)]
    Checkpoint(CheckpointError),
    /// The checkpoint to resume from is of another run.
    #[error("cannot resume {}: {source}", .path.display())]
    Resume {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        source: CheckpointError,
    },
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file of the run folder could not be written.
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    /// A child could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// The robot hosts could not be joined (none installed, one that does not answer).
    #[error("hosts: {0}")]
    Hosts(String),
    /// The world did not create the run's services in time.
    #[error("the world did not create its services within {0:?}")]
    StartupTimeout(Duration),
    /// SIGINT or SIGTERM to the supervisor.
    #[error("interrupted (SIGINT/SIGTERM): every process was stopped")]
    Interrupted,
    /// A process ended before the run did, and is not restarted.
    #[error("{what} (pid {pid}) ended with {status}{why}; see {}", .log.display())]
    Ended {
        /// `the world process`, `follower 3`, `the learner process`.
        what: String,
        /// Its pid.
        pid: u32,
        /// `exit 1`, `signal 9`.
        status: String,
        /// When, and why it was not restarted.
        why: String,
        /// Its log.
        log: PathBuf,
    },
    /// The learner kept running long after the world's end.
    #[error("the learner did not finish within 120 s of the world's end")]
    LearnerLate,
    /// The leaders sent transitions that the learner never received.
    #[error("TRANSITIONS LOST: {}sent {sent}, the learner received {received}", if *.leader == usize::MAX { "the leaders ".to_string() } else { format!("leader {} ", .leader) })]
    TransitionsLost {
        /// The leader whose count differs (`usize::MAX`: the totals).
        leader: usize,
        /// Sent by the leaders.
        sent: u64,
        /// Received by the learner.
        received: u64,
    },
}

/// A supervisor failure.
#[derive(Debug)]
pub struct RunError {
    /// What happened.
    pub failure: Box<Failure>,
    /// The run folder, when one was made (it holds what was recorded).
    pub run_dir: Option<PathBuf>,
    /// The summary written for the failed run, when it got that far.
    pub summary: Option<Box<Summary>>,
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.failure)?;
        if let Some(d) = &self.run_dir {
            write!(f, " (run folder {})", d.display())?;
        }
        Ok(())
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.failure)
    }
}

impl RunError {
    pub(super) fn before_start(failure: Failure) -> Self {
        Self { failure: Box::new(failure), run_dir: None, summary: None }
    }
}
