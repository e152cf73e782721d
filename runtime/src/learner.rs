//! The learner process: receives every leader's transitions, fits the Q-network with the core's
//! [`agents::learner::Learner`] after every episode (in episode order), publishes the new
//! weights, and writes checkpoints every `checkpoint_every` episodes (at round boundaries) and at
//! the end, plus the trained `qnet.json`.
//!
//! A checkpoint is the learner's whole state (network, optimiser, training set, random stream,
//! counters); a learner started from it continues exactly where it stopped.

use crate::ipc::{self, IpcError, LearnerPorts, Namespace, ServiceNames};
use crate::msg::{LearnerProgress, Weights, MAX_PARAMS, MSG_VERSION};
use crate::scenario::Scenario;
use agents::learner::{Learner, Transition};
use iceoryx2::port::update_connections::UpdateConnections;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The checkpoint file's format tag.
pub const CHECKPOINT_FORMAT: &str = "swarm-learner-checkpoint";
/// The checkpoint file's version.
pub const CHECKPOINT_VERSION: u32 = 2;
/// The first bytes of a checkpoint file.
const MAGIC: &[u8; 8] = b"SWARMCKP";

/// A learner checkpoint, as written to disk: [`MAGIC`], the version (u32), the FNV-1a checksum
/// of the body (u64), then the body (bincode), so that a loader can tell a file that is not a
/// checkpoint, one of another version, a damaged one and one of another scenario apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// Format version.
    pub version: u32,
    /// The run seed the learner was made with.
    pub seed: u64,
    /// Arenas per round of the run that wrote it.
    pub arenas: usize,
    /// The learner's whole state.
    pub learner: Learner,
}

impl Checkpoint {
    /// Writes it atomically to each of `paths`, in order (encoded once).
    pub fn save(&self, paths: &[&Path]) -> Result<(), String> {
        let body = bincode::serialize(self).map_err(|e| format!("cannot encode the checkpoint: {e}"))?;
        let mut bytes = Vec::with_capacity(body.len() + 20);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&agents::qnet::fnv1a(body.iter().copied()).to_le_bytes());
        bytes.extend_from_slice(&body);
        for path in paths {
            agents::write_atomic(path, &bytes).map_err(|e| format!("cannot write checkpoint {}: {e}", path.display()))?;
        }
        Ok(())
    }

    /// Reads one, checking its format, version and checksum.
    pub fn load(path: &Path) -> Result<Self, String> {
        let name = path.display();
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read checkpoint {name}: {e}"))?;
        if bytes.len() < 20 || &bytes[..8] != MAGIC {
            return Err(format!("{name} is not a swarm learner checkpoint (it does not start with {:?})", String::from_utf8_lossy(MAGIC)));
        }
        let word = |at: usize, n: usize| bytes[at..at + n].iter().rev().fold(0u64, |v, &b| (v << 8) | b as u64);
        let version = word(8, 4) as u32;
        if version != CHECKPOINT_VERSION {
            return Err(format!("{name}: checkpoint version {version}, this swarm reads version {CHECKPOINT_VERSION}"));
        }
        let body = &bytes[20..];
        let (written, actual) = (word(12, 8), agents::qnet::fnv1a(body.iter().copied()));
        if written != actual {
            return Err(format!("{name} is corrupted: checksum {written:016x} written, {actual:016x} read"));
        }
        let c: Checkpoint =
            bincode::deserialize(body).map_err(|e| format!("{name} is corrupted: its checksum matches but it does not decode: {e}"))?;
        if c.format != CHECKPOINT_FORMAT || c.version != CHECKPOINT_VERSION {
            return Err(format!(
                "{name}: format {:?} version {}, expected {CHECKPOINT_FORMAT:?} version {CHECKPOINT_VERSION}",
                c.format, c.version
            ));
        }
        Ok(c)
    }

    /// Errs when the checkpoint was made for another world or protocol than `s`.
    pub fn check(&self, s: &Scenario) -> Result<(), String> {
        if self.learner.herding() != &s.herding || self.learner.train_params() != &s.train {
            return Err("the checkpoint was made with other [herding] or [train] settings than this scenario".into());
        }
        if self.seed != s.seed || self.arenas != s.run.arenas {
            return Err(format!(
                "the checkpoint was made with seed {} and {} arenas; this run has seed {} and {} arenas",
                self.seed, self.arenas, s.seed, s.run.arenas
            ));
        }
        if !self.learner.episodes_fitted().is_multiple_of(s.run.arenas as u64) {
            return Err(format!(
                "the checkpoint is at episode {}, not a round boundary of {} arenas",
                self.learner.episodes_fitted(),
                s.run.arenas
            ));
        }
        Ok(())
    }
}

/// What the learner measured, written to `learner-stats.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerStats {
    /// Transitions received from each leader in this run.
    pub transitions_received: Vec<u64>,
    /// Transitions refused (duplicates, malformed, stale), with the first reasons.
    pub refused: u64,
    /// The first few refusal reasons.
    pub refusals: Vec<String>,
    /// Episodes fitted in total (including those of a resumed checkpoint).
    pub episodes_fitted: u64,
    /// Episodes the run started from (0 unless resumed).
    pub resumed_from: u64,
    /// Checkpoints written.
    pub checkpoints: Vec<PathBuf>,
    /// The final Q-network file.
    pub qnet: Option<PathBuf>,
}

fn publish_weights(ports: &LearnerPorts, learner: &Learner, checkpointed: u64, incarnation: u64) -> Result<(), IpcError> {
    let net = learner.net();
    let layout = net.layout();
    let flat = net.flat();
    if flat.len() > MAX_PARAMS {
        return Err(IpcError(format!("{} parameters do not fit the weights message ({MAX_PARAMS})", flat.len())));
    }
    let sample = ports.weights.loan_uninit().map_err(ipc::err("loaning weights"))?;
    let mut w = Weights {
        version: MSG_VERSION,
        network: Weights::network_code(layout.network),
        inputs: layout.inputs as u32,
        hidden: layout.hidden as u32,
        embed: layout.embed as u32,
        len: flat.len() as u32,
        weights_version: learner.episodes_fitted(),
        checkpointed,
        incarnation,
        params: [0.0; MAX_PARAMS],
    };
    w.params[..flat.len()].copy_from_slice(&flat);
    sample.write_payload(w).send().map_err(ipc::err("sending weights"))?;
    ports.weights_ev.notify().map_err(ipc::err("notifying the leaders"))?;
    Ok(())
}

/// Runs the learner of `scenario` in run folder `dir`; `resume` continues a checkpoint.
///
/// A restarted learner (`incarnation` > 0) continues from the run's `checkpoint.bin`.
pub fn run(
    scenario: &Scenario,
    ns: &Namespace,
    names: &ServiceNames,
    dir: &Path,
    resume: Option<&Path>,
    incarnation: u64,
    stats: &mut LearnerStats,
) -> Result<(), IpcError> {
    let h = &scenario.herding;
    let own = dir.join("checkpoint.bin");
    let resume = if incarnation > 0 && own.exists() { Some(own.as_path()) } else { resume };
    let mut learner = match resume {
        Some(path) => {
            let c = Checkpoint::load(path).map_err(IpcError)?;
            c.check(scenario).map_err(IpcError)?;
            c.learner
        }
        None => Learner::new(h.clone(), scenario.train.clone(), scenario.seed),
    };
    stats.resumed_from = learner.episodes_fitted();
    let mut checkpointed = learner.episodes_fitted();
    // what this run started from, kept across restarts of the learner within the run
    let base_path = dir.join("learner-base.json");
    let base_received: Vec<u64> = match std::fs::read_to_string(&base_path).ok().and_then(|t| serde_json::from_str(&t).ok()) {
        Some(b) if incarnation > 0 => b,
        _ => {
            let b = learner.received().to_vec();
            let text = serde_json::to_string(&b).map_err(|e| IpcError(e.to_string()))?;
            agents::write_atomic(&base_path, text.as_bytes())
                .map_err(|e| IpcError(format!("cannot write {}: {e}", base_path.display())))?;
            b
        }
    };
    let kill_at = if incarnation == 0 {
        scenario.faults.iter().find(|f| f.target == "learner" && f.kind == crate::scenario::FaultKind::Kill).map(|f| f.at)
    } else {
        None
    };
    let total = scenario.train.episodes as u64;
    let arenas = scenario.run.arenas as u64;
    // checkpoints fall on round boundaries so that a resumed world starts a whole round
    let every = (scenario.run.checkpoint_every as u64).div_ceil(arenas) * arenas;
    let node = ns.node("learner")?;
    // a learner that was killed left its ports registered: free them for this one
    ns.remove_dead_nodes();
    let ports = ipc::learner_ports(&node, names, h.leaders, scenario.run.arenas, h.horizon)?;
    publish_weights(&ports, &learner, checkpointed, incarnation)?;
    let mut recent: VecDeque<f64> = VecDeque::new();
    let mut progress = LearnerProgress { version: MSG_VERSION, episodes: learner.episodes_fitted(), ..Default::default() };
    let parent = std::os::unix::process::parent_id();
    while learner.episodes_fitted() < total {
        // A leader that connects after the weights were sent gets them from the service's
        // history, which iceoryx2 delivers when the publisher updates its connections.
        ports.weights.update_connections().map_err(ipc::err("connecting the leaders"))?;
        let wait = if progress.transitions == 0 { Duration::from_millis(20) } else { Duration::from_millis(200) };
        ports.transitions_ev.timed_wait(|_| {}, wait).map_err(ipc::err("waiting for transitions"))?;
        if ipc::terminated(&node) || std::os::unix::process::parent_id() != parent {
            return Ok(());
        }
        let mut fitted = false;
        while let Some(sample) = ports.transitions.receive().map_err(ipc::err("receiving transitions"))? {
            let head = *sample.user_header();
            let resend = head.resend != 0;
            for r in sample.payload() {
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
                match learner.observe(t) {
                    // a resend of what this learner already has (or has fitted): expected
                    Err(agents::learner::LearnerError::Duplicate { .. } | agents::learner::LearnerError::Stale { .. }) if resend => {}
                    Ok(fits) => {
                        for f in fits {
                            fitted = true;
                            recent.push_back(f.episode_return);
                            if recent.len() > 100 {
                                recent.pop_front();
                            }
                            progress.last_return = f.episode_return;
                            progress.loss = f.loss;
                            progress.episodes = f.version;
                            progress.mean_return = recent.iter().sum::<f64>() / recent.len() as f64;
                            // one message per fitted episode: the recorder plots every one
                            let _ = ports.progress.send_copy(progress);
                            if f.version.is_multiple_of(every) && f.version < total {
                                // the run's own checkpoint.bin first, so that a numbered
                                // checkpoint is never newer than it; both atomically (a learner
                                // killed mid-copy left a torn checkpoint.bin to restart from)
                                let path = dir.join(format!("checkpoint-{:06}.bin", f.version));
                                save(&learner, scenario, &[&own, &path])?;
                                // keep the newest two: a training set grows to tens of MB
                                if stats.checkpoints.len() >= 2 {
                                    let old = stats.checkpoints.remove(0);
                                    let _ = std::fs::remove_file(&old);
                                }
                                stats.checkpoints.push(path);
                                checkpointed = f.version;
                            }
                            if kill_at == Some(f.version) {
                                eprintln!("learner: injected fault: killing myself after {} episodes", f.version);
                                // SAFETY: kill(2) on this very process; it does not return.
                                unsafe { libc::kill(std::process::id() as i32, libc::SIGKILL) };
                            }
                        }
                    }
                    Err(e) => {
                        stats.refused += 1;
                        if stats.refusals.len() < 10 {
                            eprintln!("learner: refused: {e}");
                            stats.refusals.push(e.to_string());
                        }
                    }
                }
            }
        }
        stats.transitions_received = learner.received().iter().zip(&base_received).map(|(a, b)| a - b).collect();
        stats.episodes_fitted = learner.episodes_fitted();
        if fitted {
            publish_weights(&ports, &learner, checkpointed, incarnation)?;
        }
        progress.episodes = learner.episodes_fitted();
        progress.transitions = stats.transitions_received.iter().sum();
        progress.refused = stats.refused;
        progress.mean_return = if recent.is_empty() { 0.0 } else { recent.iter().sum::<f64>() / recent.len() as f64 };
        let _ = ports.progress.send_copy(progress);
    }
    save(&learner, scenario, &[&own])?;
    stats.checkpoints.push(own);
    let q = dir.join("qnet.json");
    learner.model().save(&q).map_err(|e| IpcError(e.to_string()))?;
    stats.qnet = Some(q);
    progress.done = 1;
    let _ = ports.progress.send_copy(progress);
    Ok(())
}

fn save(learner: &Learner, s: &Scenario, paths: &[&Path]) -> Result<(), IpcError> {
    Checkpoint {
        format: CHECKPOINT_FORMAT.into(),
        version: CHECKPOINT_VERSION,
        seed: s.seed,
        arenas: s.run.arenas,
        learner: learner.clone(),
    }
    .save(paths)
    .map_err(IpcError)
}
