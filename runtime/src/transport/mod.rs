//! The transport of a run: iceoryx2 on this host. The run's namespace ([`namespace`]), the
//! service names under the run's prefix, the ports of each role ([`ports`], [`learning`],
//! [`observe`]), the futex doorbell that wakes the robots ([`doorbell`]) and the termination
//! signals ([`signals`]). Nothing here knows what a robot does with a state.

pub mod doorbell;
pub mod learning;
pub mod namespace;
pub mod observe;
pub mod ports;
pub mod signals;

pub use learning::{leader_learning_ports, learner_ports, transition_buffer, LeaderLearningPorts, LearnerPorts};
pub use namespace::{namespaces_on_host, remove_dead_runs, shm_names, Namespace, NAMESPACE_PREFIX};
pub use observe::{
    arrivals_subscriber, event_publisher, event_subscriber, frames_subscriber, headings_subscriber, metrics_subscriber,
    progress_subscriber, progress_subscriber_wait, PROGRESS_DEPTH,
};
pub use ports::*;
pub use signals::{pause, terminated, termination_requested};

use iceoryx2::prelude::*;
use std::time::Duration;

/// The iceoryx2 service type of every port of the swarm.
pub type Svc = doorbell::SwarmService;

/// The same service type with ports usable from any thread (a relay's zenoh callbacks).
pub type SvcSync = doorbell::SwarmServiceSync;

/// A transport failure: what was being done and what iceoryx2 (or the wait) said.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IpcError {
    /// iceoryx2 refused an operation.
    #[error("{what}: {detail}")]
    Refused {
        /// What was being done.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A service or peer did not appear in time.
    #[error("{what} (gave up after {waited:?}): {detail}")]
    Timeout {
        /// What was being waited for.
        what: String,
        /// How long.
        waited: Duration,
        /// The last error while waiting.
        detail: String,
    },
    /// The process was asked to stop (SIGINT, SIGTERM) while it waited.
    #[error("{what}: terminated while waiting")]
    Interrupted {
        /// What was being waited for.
        what: String,
    },
    /// A namespace tag that is not letters and digits.
    #[error("namespace tag {0:?} must be letters and digits")]
    BadTag(String),
}

/// Wraps an iceoryx2 error with what was being done.
pub fn err<E: std::fmt::Debug>(what: impl std::fmt::Display) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError::Refused { what: what.to_string(), detail: format!("{e:?}") }
}

/// The service names of one run, all under `prefix` (e.g. `swarm/paper-1234-5678`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// The run's prefix.
    pub prefix: String,
}

impl ServiceNames {
    /// The names under `prefix`.
    pub fn new(prefix: impl Into<String>) -> Self {
        Self { prefix: prefix.into() }
    }

    /// `<prefix>/<leaf>` as an iceoryx2 service name.
    pub fn name(&self, leaf: &str) -> Result<ServiceName, IpcError> {
        let full = format!("{}/{leaf}", self.prefix);
        ServiceName::new(&full).map_err(err(format!("invalid service name {full:?}")))
    }
}
