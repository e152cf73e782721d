//! Why the recorder cannot start or go on. Every message is what `swarm-recorder` prints after
//! its name when it fails.

use crate::args::{Priority, DEFAULT_CONNECT_URL};
use crate::rr;
use runtime::scenario::ScenarioError;
use runtime::transport::IpcError;
use std::path::PathBuf;

/// A failure of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The run's `scenario.toml` cannot be loaded.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The namespace, the node or a port cannot be opened.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// `--priority` cannot be applied to the recording thread.
    #[error("cannot set the {priority:?} CPU priority: {source}")]
    Priority {
        /// The priority asked for.
        priority: Priority,
        /// What the system call said.
        source: std::io::Error,
    },
    /// `--connect`'s URL is not a rerun proxy URL.
    #[error("--connect {url}: not a rerun proxy URL ({source}); expected e.g. {}", DEFAULT_CONNECT_URL)]
    ConnectUrl {
        /// The URL given.
        url: String,
        /// Why rerun refuses it.
        source: rr::external::re_uri::Error,
    },
    /// `--viewer`: the `rerun` on PATH cannot be started.
    #[error("cannot spawn the rerun viewer: {0}")]
    SpawnViewer(#[source] rr::SpawnError),
    /// The recording file cannot be created.
    #[error("cannot create {}: {source}", path.display())]
    CreateFile {
        /// The recording file.
        path: PathBuf,
        /// Why not.
        source: rr::sink::FileSinkError,
    },
    /// The recording stream cannot be started.
    #[error("cannot start the recording: {0}")]
    StartRecording(#[source] rr::RecordingStreamError),
    /// Logging the static scene failed.
    #[error(transparent)]
    Log(#[from] rr::RecordingStreamError),
    /// The recording thread cannot be started.
    #[error("cannot start the recording thread: {0}")]
    StartThread(#[source] std::io::Error),
    /// The recording thread ended before it said whether the recording is open.
    #[error(transparent)]
    NotReady(#[from] std::sync::mpsc::RecvError),
    /// The recording thread no longer takes hand-overs.
    #[error("the recording thread stopped")]
    RecordingStopped,
    /// The recording thread panicked.
    #[error("the recording thread panicked")]
    RecordingPanicked,
    /// Taking a sample out of shared memory failed.
    #[error("receiving {what}: {source:?}")]
    Receive {
        /// The service: `the headings`, `the frames`, `the metrics`, `the learner's progress`,
        /// `supervisor events`.
        what: &'static str,
        /// iceoryx2's error.
        source: iceoryx2::port::ReceiveError,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_what_failed() {
        let e = RecorderError::Receive { what: "the frames", source: iceoryx2::port::ReceiveError::ExceedsMaxBorrows };
        assert_eq!(e.to_string(), "receiving the frames: ExceedsMaxBorrows");
        assert_eq!(RecorderError::RecordingStopped.to_string(), "the recording thread stopped");
        assert_eq!(
            RecorderError::from(IpcError::Interrupted { what: "cannot open the frames service".into() }).to_string(),
            "cannot open the frames service: terminated while waiting"
        );
        let e = RecorderError::Priority { priority: Priority::Idle, source: std::io::Error::from_raw_os_error(libc::EPERM) };
        assert!(e.to_string().starts_with("cannot set the Idle CPU priority: "), "{e}");
    }
}
