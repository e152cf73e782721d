//! `swarm top`'s view of one running run: a node of its own in the run's namespace, subscribed
//! to what the world and the learner publish anyway (`metrics`, `arrivals`, `progress`: each
//! overflows rather than waits for a slow reader, so a stalled `top` never holds the run back),
//! plus the run folder's `processes.json` and `/proc` once a second. It feeds a [`TopModel`].

use super::registry::{self, RunInfo};
use super::top::{parse_stat, TopModel};
use super::ProcessTable;
use crate::rundir::RunDir;
use crate::transport::{self as ipc, ArrivalsSubscriber, IpcError, MetricsSubscriber, Namespace, ProgressSubscriber, ServiceNames, Svc};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant, SystemTime};

/// How a view of a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    /// The world published its stop (and the learner, if any, is done): the run is finishing.
    Finished {
        /// The run's last tick.
        tick: u64,
    },
    /// The run's supervisor is gone (it finished between two looks, or was killed).
    Gone,
}

/// Seconds between two attempts to open a service that is not there yet.
const REOPEN_S: f64 = 0.25;
/// Seconds between two `/proc` samples and two looks at `processes.json`.
const SAMPLE_S: f64 = 1.0;

/// The subscriptions of one `swarm top` to one run.
pub struct Watch {
    // the ports before the node: fields drop in this order, and a node must outlive its ports
    metrics: Option<MetricsSubscriber>,
    arrivals: Option<ArrivalsSubscriber>,
    progress: Option<ProgressSubscriber>,
    node: Node<Svc>,
    names: ServiceNames,
    info: RunInfo,
    dir: RunDir,
    clock: Instant,
    /// What is shown.
    pub model: TopModel,
    /// Why something is not shown yet (a service not there, a subscription refused).
    pub note: Option<String>,
    next_open: f64,
    next_sample: f64,
    table_modified: Option<SystemTime>,
    ticks_per_s: f64,
    page_kib: u64,
}

impl Watch {
    /// Opens a node `top<pid>` in the run's namespace; the services are opened by [`Watch::poll`]
    /// as they appear.
    pub fn open(info: RunInfo) -> Result<Self, IpcError> {
        let ns = Namespace::new(&info.namespace)?;
        let node = ns.node(&format!("top{}", std::process::id()))?;
        let mut w = Self {
            metrics: None,
            arrivals: None,
            progress: None,
            node,
            names: ServiceNames::new(info.prefix.clone()),
            dir: RunDir::new(&info.run_dir),
            info,
            clock: Instant::now(),
            model: TopModel::default(),
            note: None,
            next_open: 0.0,
            next_sample: 0.0,
            table_modified: None,
            ticks_per_s: crate::os::clock_ticks_per_s(),
            page_kib: crate::os::page_kib(),
        };
        w.poll();
        Ok(w)
    }

    /// The run watched.
    pub fn info(&self) -> &RunInfo {
        &self.info
    }

    /// Seconds since the watch opened (the model's clock).
    pub fn now(&self) -> f64 {
        self.clock.elapsed().as_secs_f64()
    }

    /// True once the process was asked to stop (SIGINT, SIGTERM).
    pub fn terminated(&self) -> bool {
        ipc::terminated(&self.node)
    }

    /// Takes everything waiting in the subscriptions, opens those not open yet, samples
    /// `/proc` and `processes.json` once a second; `Some` when the run has ended.
    pub fn poll(&mut self) -> Option<Ending> {
        let now = self.now();
        if now >= self.next_open {
            self.next_open = now + REOPEN_S;
            self.open_services();
        }
        self.drain(now);
        let stopped = self.model.ticks.stopped();
        if now >= self.next_sample || stopped {
            self.next_sample = now + SAMPLE_S;
            self.read_table();
            let (tps, kib) = (self.ticks_per_s, self.page_kib);
            self.model
                .sample(now, tps, kib, |pid| std::fs::read_to_string(format!("/proc/{pid}/stat")).ok().as_deref().and_then(parse_stat));
        }
        if !registry::alive(&self.info) {
            return Some(Ending::Gone);
        }
        let learner_done = self.model.learner.is_some_and(|p| p.done == 1) || !self.model.learner_alive();
        (stopped && learner_done).then(|| Ending::Finished { tick: self.model.ticks.tick() })
    }

    fn open_services(&mut self) {
        let mut waiting = vec![];
        if self.metrics.is_none() {
            match ipc::metrics_subscriber(&self.node, &self.names, Duration::ZERO) {
                Ok(s) => self.metrics = Some(s),
                Err(e) => waiting.push(format!("metrics ({})", short(&e))),
            }
        }
        if self.arrivals.is_none() {
            match ipc::arrivals_subscriber(&self.node, &self.names, Duration::ZERO) {
                Ok(s) => self.arrivals = Some(s),
                Err(e) => waiting.push(format!("arrivals ({})", short(&e))),
            }
        }
        if self.progress.is_none() && self.model.table.processes.iter().any(|p| p.role == "learner") {
            match ipc::progress_subscriber_wait(&self.node, &self.names, Duration::ZERO) {
                Ok(s) => self.progress = Some(s),
                Err(e) => waiting.push(format!("progress ({})", short(&e))),
            }
        }
        self.note = (!waiting.is_empty()).then(|| format!("not subscribed yet: {}", waiting.join(", ")));
    }

    fn drain(&mut self, now: f64) {
        if let Some(sub) = &self.metrics {
            while let Ok(Some(s)) = sub.receive() {
                self.model.ticks.push(now, s.user_header());
            }
        }
        if let Some(sub) = &self.arrivals {
            while let Ok(Some(s)) = sub.receive() {
                let a = &mut self.model.arrivals;
                a.tick = s.user_header().tick;
                a.us.clear();
                a.us.extend_from_slice(s.payload());
            }
        }
        if let Some(sub) = &self.progress {
            while let Ok(Some(s)) = sub.receive() {
                if s.payload().version == crate::msg::MSG_VERSION {
                    self.model.learner = Some(*s.payload());
                }
            }
        }
    }

    /// Re-reads `processes.json` when it changed; a file being replaced or not there yet keeps
    /// the table as it was.
    fn read_table(&mut self) {
        let path = self.dir.processes();
        let modified = std::fs::metadata(&path).and_then(|m| m.modified()).ok();
        if modified.is_none() || modified == self.table_modified {
            return;
        }
        if let Ok(t) = RunDir::read_json::<ProcessTable>(&path) {
            self.model.table = t;
            self.table_modified = modified;
        }
    }
}

/// An iceoryx2 error in a few words (its first line, cut).
fn short(e: &IpcError) -> String {
    let text = match e {
        IpcError::Timeout { .. } => "not there".to_string(),
        other => other.to_string(),
    };
    text.chars().take(60).collect()
}
