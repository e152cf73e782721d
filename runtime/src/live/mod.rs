//! What a terminal sees of the swarms running on this host: the runs' registry
//! ([`registry`]: one small file per running supervisor), each run's live process table
//! (`processes.json` in its folder, [`ProcessTable`]) and the observers' subscriptions, which
//! only ever read what the run publishes anyway (they never block it: every service they open
//! overflows rather than waits): `swarm top`'s ([`watch`]) and what it shows ([`top`],
//! [`procstat`]).

pub mod observe;
pub mod procstat;
pub mod registry;
pub mod top;
pub mod watch;

pub use registry::{find, running, RunInfo};

use serde::{Deserialize, Serialize};

/// One child of a run as the supervisor sees it now.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LiveProcess {
    /// `world`, `learner`, `leader`, `follower`, `recorder`.
    pub role: String,
    /// Robot id (0 for the others).
    pub id: usize,
    /// OS process id (on its host).
    pub pid: u32,
    /// The robot host it runs on; absent: the supervisor's host.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// Still running.
    pub alive: bool,
}

/// `processes.json`: the run's children, rewritten by the supervisor when one starts, ends or
/// is restarted (at most twice a second).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessTable {
    /// Every child, restarted ones with each incarnation.
    pub processes: Vec<LiveProcess>,
    /// Processes restarted so far.
    pub restarts: u64,
}

impl ProcessTable {
    /// Children alive.
    pub fn alive(&self) -> usize {
        self.processes.iter().filter(|p| p.alive).count()
    }

    /// The robot hosts its processes run on, by name, each once.
    pub fn hosts(&self) -> Vec<String> {
        let mut h: Vec<String> = self.processes.iter().filter_map(|p| p.host.clone()).collect();
        h.sort();
        h.dedup();
        h
    }
}

/// True when process `pid` exists (it may be a zombie not reaped yet).
pub fn pid_alive(pid: u32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}
