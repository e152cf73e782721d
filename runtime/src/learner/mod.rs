//! The learner process: receives every leader's transitions, fits the Q-network with the core's
//! [`agents::learn::Learner`] after every episode (in episode order), publishes the new
//! weights, and writes checkpoints ([`checkpoint`]) every `checkpoint_every` episodes (at round
//! boundaries) and at the end, plus the trained `qnet.json`; a row per fitted episode goes to
//! `progress.csv` ([`crate::rundir::ProgressLog`]), the run's learning curve.

pub mod checkpoint;

pub use checkpoint::{Checkpoint, CheckpointError};

use crate::msg::{LearnerProgress, TransitionHeader, TransitionRecord, Weights, MAX_PARAMS, MSG_VERSION};
use crate::rundir::{LearnerStats, ProgressLog, ProgressRow, RunDir, RunDirError};
use crate::scenario::{FaultKind, Scenario};
use crate::transport::{self as ipc, IpcError, LearnerPorts, Namespace, ServiceNames};
use agents::learn::{FitReport as Fit, Learner, LearnerError as FitError, Transition};
use iceoryx2::port::update_connections::UpdateConnections;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Why the learner stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file of the run folder could not be written.
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    /// The checkpoint to resume from is unusable, or one could not be written.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The network does not fit the weights message.
    #[error("{0} parameters do not fit the weights message ({MAX_PARAMS})")]
    TooLarge(usize),
    /// The trained Q-network could not be written.
    #[error("cannot write the Q-network: {0}")]
    QFile(String),
    /// The network of `train.init` cannot start this training.
    #[error("train.init: {0}")]
    Init(String),
}

/// A learner of `s` before its first episode, validating in the world `s` plays in: random
/// weights, or the network of `train.init` (refused when it cannot start this training).
pub fn initial(s: &Scenario) -> Result<Learner, LearnerError> {
    let learner = match &s.train.init {
        None => Learner::new(s.herding.clone(), s.train.clone(), s.seed),
        Some(path) => {
            let model = agents::nets::QModel::load(std::path::Path::new(path)).map_err(|e| LearnerError::Init(e.to_string()))?;
            model.check_layout(&s.herding).map_err(LearnerError::Init)?;
            Learner::starting_from(s.herding.clone(), s.train.clone(), s.seed, model.net).map_err(LearnerError::Init)?
        }
    };
    Ok(learner.with_worlds(s.worlds()))
}

/// [`initial`], with the network of `train.init` validated as the first candidate to keep.
pub fn fresh(s: &Scenario) -> Result<Learner, LearnerError> {
    let mut learner = initial(s)?;
    if s.train.init.is_some() {
        learner.validate_start();
    }
    Ok(learner)
}

/// Runs the learner of `scenario` in run folder `dir`; `resume` continues a checkpoint.
///
/// A restarted learner (`incarnation` > 0) continues from the run's `checkpoint.bin`.
pub fn run(
    scenario: &Scenario,
    ns: &Namespace,
    names: &ServiceNames,
    dir: &RunDir,
    resume: Option<&Path>,
    incarnation: u64,
    stats: &mut LearnerStats,
) -> Result<(), LearnerError> {
    let own = dir.checkpoint();
    let resume = if incarnation > 0 && own.exists() { Some(own.as_path()) } else { resume };
    let learner = match resume {
        Some(path) => {
            let c = Checkpoint::load(path)?;
            c.check(scenario)?;
            // a checkpoint does not hold the world its validations run in: the run's
            c.learner.with_worlds(scenario.worlds())
        }
        None => fresh(scenario)?,
    };
    stats.resumed_from = learner.episodes_fitted();
    // what this run started from, kept across restarts of the learner within the run
    let base_received: Vec<u64> = match RunDir::read_json(&dir.learner_base()) {
        Ok(b) if incarnation > 0 => b,
        _ => {
            let b = learner.received().to_vec();
            RunDir::write(&dir.learner_base(), serde_json::to_string(&b).unwrap_or_default().as_bytes())?;
            b
        }
    };
    let node = ns.node("learner")?;
    // a learner that was killed left its ports registered: free them for this one
    ns.remove_dead_nodes();
    let h = &scenario.herding;
    let ports = ipc::learner_ports(&node, names, h.leaders, scenario.run.arenas, h.horizon)?;
    let mut session = Session::new(scenario, dir, learner, incarnation, base_received)?;
    session.publish_weights(&ports)?;
    let parent = std::os::unix::process::parent_id();
    let total = scenario.train.episodes as u64;
    while session.learner.episodes_fitted() < total {
        // A leader that connects after the weights were sent gets them from the service's
        // history, which iceoryx2 delivers when the publisher updates its connections.
        ports.weights.update_connections().map_err(ipc::err("connecting the leaders"))?;
        let wait = if session.progress.transitions == 0 { Duration::from_millis(20) } else { Duration::from_millis(200) };
        ports.transitions_ev.timed_wait(|_| {}, wait).map_err(ipc::err("waiting for transitions"))?;
        if ipc::terminated(&node) || std::os::unix::process::parent_id() != parent {
            return Ok(());
        }
        let mut fitted = false;
        while let Some(sample) = ports.transitions.receive().map_err(ipc::err("receiving transitions"))? {
            fitted |= session.receive(&ports, sample.user_header(), sample.payload(), stats)?;
            tap(&ports, sample.user_header(), sample.payload());
        }
        stats.transitions_received = session.learner.received().iter().zip(&session.base_received).map(|(a, b)| a - b).collect();
        stats.episodes_fitted = session.learner.episodes_fitted();
        if fitted {
            session.publish_weights(&ports)?;
        }
        session.progress_update(stats);
        let _ = ports.progress.send_copy(session.progress);
    }
    Checkpoint::of(&session.learner, scenario).save(&[&own])?;
    stats.checkpoints.push(own);
    let q = dir.qnet();
    session.learner.model().save(&q).map_err(|e| LearnerError::QFile(e.to_string()))?;
    stats.qnet = Some(q);
    session.progress.done = 1;
    let _ = ports.progress.send_copy(session.progress);
    Ok(())
}

/// Copies a transitions sample to the observers' tap; a failure (no room, no observer) is
/// nothing to the learner.
fn tap(ports: &LearnerPorts, head: &TransitionHeader, records: &[TransitionRecord]) {
    if let Ok(sample) = ports.transitions_tap.loan_slice_uninit(records.len().max(1)) {
        let mut sample = sample.write_from_fn(|i| records.get(i).copied().unwrap_or_default());
        *sample.user_header_mut() = *head;
        let _ = sample.send();
    }
}

/// The learner process at work: the learner, what it published, and when it checkpoints.
struct Session<'a> {
    scenario: &'a Scenario,
    dir: &'a RunDir,
    learner: Learner,
    incarnation: u64,
    base_received: Vec<u64>,
    /// Episodes in the last checkpoint.
    checkpointed: u64,
    /// Checkpoints fall every this many episodes, on round boundaries, so that a resumed world
    /// starts a whole round.
    every: u64,
    /// The injected kill of the learner: after this many episodes fitted (first incarnation only).
    kill_at: Option<u64>,
    recent: VecDeque<f64>,
    progress: LearnerProgress,
    /// `progress.csv`, continued at the episode this learner starts from.
    curve: ProgressLog,
    /// The run's start (when the supervisor wrote `scenario.toml`): `progress.csv`'s wall
    /// times count from it, across restarts of the learner.
    started: SystemTime,
}

impl<'a> Session<'a> {
    fn new(
        scenario: &'a Scenario,
        dir: &'a RunDir,
        learner: Learner,
        incarnation: u64,
        base_received: Vec<u64>,
    ) -> Result<Self, LearnerError> {
        let arenas = scenario.run.arenas as u64;
        let kill_at = if incarnation == 0 {
            scenario.faults.iter().find(|f| f.target == "learner" && f.kind == FaultKind::Kill).map(|f| f.at)
        } else {
            None
        };
        let progress = LearnerProgress { version: MSG_VERSION, episodes: learner.episodes_fitted(), ..Default::default() };
        let curve = ProgressLog::open(&dir.progress(), learner.episodes_fitted())?;
        let started = std::fs::metadata(dir.scenario()).and_then(|m| m.modified()).unwrap_or_else(|_| SystemTime::now());
        Ok(Self {
            scenario,
            dir,
            checkpointed: learner.episodes_fitted(),
            learner,
            incarnation,
            base_received,
            every: (scenario.run.checkpoint_every as u64).div_ceil(arenas) * arenas,
            kill_at,
            recent: VecDeque::new(),
            progress,
            curve,
            started,
        })
    }

    /// Takes one transitions sample of a leader; true when it completed an episode (fitted).
    fn receive(
        &mut self,
        ports: &LearnerPorts,
        head: &TransitionHeader,
        records: &[TransitionRecord],
        stats: &mut LearnerStats,
    ) -> Result<bool, LearnerError> {
        let resend = head.resend != 0;
        let mut fitted = false;
        for r in records {
            let n = (r.input_len as usize).min(r.input.len());
            let t = Transition {
                episode: r.episode,
                leader: head.leader as usize,
                tick: r.tick as usize,
                action: r.action as usize,
                input: r.input[..n].to_vec(),
                reward: r.reward,
            };
            if head.version != MSG_VERSION {
                stats.refused += 1;
                continue;
            }
            match self.learner.observe(t) {
                // a resend of what this learner already has (or has fitted): expected
                Err(FitError::Duplicate { .. } | FitError::Stale { .. }) if resend => {}
                Ok(fits) => {
                    for f in fits {
                        fitted = true;
                        self.on_fit(ports, &f, stats)?;
                    }
                }
                Err(e) => {
                    stats.refused += 1;
                    if stats.refusals.len() < 10 {
                        tracing::warn!("learner: refused: {e}");
                        stats.refusals.push(e.to_string());
                    }
                }
            }
        }
        Ok(fitted)
    }

    /// After a fitted episode: its progress message, a checkpoint when one is due, the
    /// injected kill.
    fn on_fit(&mut self, ports: &LearnerPorts, f: &Fit, stats: &mut LearnerStats) -> Result<(), LearnerError> {
        self.recent.push_back(f.episode_return);
        if self.recent.len() > 100 {
            self.recent.pop_front();
        }
        self.progress.last_return = f.episode_return;
        self.progress.loss = f.loss;
        self.progress.episodes = f.version;
        self.progress.mean_return = self.recent.iter().sum::<f64>() / self.recent.len() as f64;
        // one message per fitted episode: the recorder plots every one
        let _ = ports.progress.send_copy(self.progress);
        // its row before any checkpoint, so that the rows a checkpoint covers are on disk
        let wall = SystemTime::now().duration_since(self.started).unwrap_or_default();
        self.curve.push(&ProgressRow::of(f, wall.as_secs_f64()))?;
        if f.version.is_multiple_of(self.every) && f.version < self.scenario.train.episodes as u64 {
            // the run's own checkpoint.bin first, so that a numbered checkpoint is never newer
            // than it; both atomically (a learner killed mid-copy left a torn checkpoint.bin)
            let path: PathBuf = self.dir.path().join(format!("checkpoint-{:06}.bin", f.version));
            Checkpoint::of(&self.learner, self.scenario).save(&[&self.dir.checkpoint(), &path])?;
            // keep the newest two: a training set grows to tens of MB
            if stats.checkpoints.len() >= 2 {
                let old = stats.checkpoints.remove(0);
                let _ = std::fs::remove_file(&old);
            }
            stats.checkpoints.push(path);
            self.checkpointed = f.version;
        }
        if self.kill_at == Some(f.version) {
            tracing::warn!("learner: injected fault: killing myself after {} episodes", f.version);
            crate::os::signal(std::process::id(), libc::SIGKILL);
        }
        Ok(())
    }

    /// The progress message between samples.
    fn progress_update(&mut self, stats: &LearnerStats) {
        self.progress.episodes = self.learner.episodes_fitted();
        self.progress.transitions = stats.transitions_received.iter().sum();
        self.progress.refused = stats.refused;
        self.progress.mean_return = if self.recent.is_empty() { 0.0 } else { self.recent.iter().sum::<f64>() / self.recent.len() as f64 };
    }

    /// Publishes the learner's network to the leaders and wakes them.
    fn publish_weights(&self, ports: &LearnerPorts) -> Result<(), LearnerError> {
        let net = self.learner.net();
        let layout = net.layout();
        let flat = net.flat();
        if flat.len() > MAX_PARAMS {
            return Err(LearnerError::TooLarge(flat.len()));
        }
        let sample = ports.weights.loan_uninit().map_err(ipc::err("loaning weights"))?;
        let mut w = Weights {
            version: MSG_VERSION,
            network: Weights::network_code(layout.network),
            inputs: layout.inputs as u32,
            hidden: layout.hidden as u32,
            embed: layout.embed as u32,
            len: flat.len() as u32,
            weights_version: self.learner.episodes_fitted(),
            checkpointed: self.checkpointed,
            incarnation: self.incarnation,
            params: [0.0; MAX_PARAMS],
        };
        w.params[..flat.len()].copy_from_slice(&flat);
        sample.write_payload(w).send().map_err(ipc::err("sending weights"))?;
        ports.weights_ev.notify().map_err(ipc::err("notifying the leaders"))?;
        Ok(())
    }
}
