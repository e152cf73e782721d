//! The supervisor's events: published on the run's `events` service (the recorder logs them),
//! and the warnings also kept for the summary.

use crate::msg::{SupervisorEvent, EVENT_INFO};
use crate::transport::EventPublisher;

/// Where the supervisor's events go.
pub struct Events {
    /// The `events` publisher, when it could be made.
    pub publisher: Option<EventPublisher>,
    /// The warnings and errors, for `summary.json`.
    pub summary: Vec<String>,
}

impl Events {
    /// Publishes an event of `role` `id` (pid `pid`) of `kind`; warnings and errors also go to
    /// stderr and the summary.
    pub fn emit(&mut self, level: u32, role: &str, id: usize, pid: u32, kind: &str, text: String) {
        if let Some(p) = &self.publisher {
            let _ = p.send_copy(SupervisorEvent::new(level, role, id, pid, kind, &text));
        }
        if level > EVENT_INFO {
            eprintln!("swarm: {text}");
            self.summary.push(text);
        }
    }
}
