//! A training leader: the learner's newest weights, the exploration around greedy, the open
//! transition of every arena and the stream of transitions to the learner (resent, unchecked
//! by the learner's last checkpoint, when it restarts).

use super::RobotError;
use crate::msg::{TransitionHeader, TransitionRecord, MSG_VERSION};
use crate::rundir::RobotStats;
use crate::transport::{self as ipc, IpcError, LeaderLearningPorts};
use agents::learn::Explorer;
use agents::model::ArenaState;
use agents::nets::{Layout, QFunction};
use std::time::{Duration, Instant};

/// A transition whose reward is known only once the next state arrives.
#[derive(Debug, Clone)]
pub(super) struct OpenTransition {
    pub(super) episode: u64,
    pub(super) tick: u32,
    pub(super) input: Vec<f64>,
    pub(super) action: u32,
    /// The state at the start of the tick (the reward needs it and the next).
    pub(super) before: ArenaState,
}

/// A training leader's state: the learner's weights, and the open transition of every arena.
pub(super) struct Trainee {
    ports: LeaderLearningPorts,
    pub(super) net: Option<QFunction>,
    version: u64,
    pub(super) explorers: Vec<Explorer>,
    /// Per arena: the transition of the current tick, closed when the next state arrives.
    pub(super) open: Vec<Option<OpenTransition>>,
    pub(super) buf: Vec<f64>,
    /// Every transition sent that the learner has not checkpointed yet, in order.
    unacked: Vec<TransitionRecord>,
    /// The learner incarnation the leader last heard from.
    incarnation: Option<u64>,
    /// A new learner incarnation appeared: resend `unacked`.
    resend_due: bool,
}

impl Trainee {
    /// A leader of `arenas` arenas that has no weights yet.
    pub(super) fn new(ports: LeaderLearningPorts, arenas: usize) -> Self {
        Self {
            ports,
            net: None,
            version: 0,
            explorers: vec![],
            open: vec![None; arenas],
            buf: vec![],
            unacked: vec![],
            incarnation: None,
            resend_due: false,
        }
    }

    /// Takes every weights sample waiting; keeps the newest.
    pub(super) fn drain_weights(&mut self, layout: Layout) -> Result<(), RobotError> {
        while let Some(w) = self.ports.weights.receive().map_err(ipc::err("receiving weights"))? {
            let w = w.payload();
            if w.version != MSG_VERSION || w.layout() != Some(layout) {
                return Err(RobotError::Weights(format!(
                    "weights of layout {} {}x{}x{} (message version {}), expected {layout:?}",
                    w.network, w.inputs, w.embed, w.hidden, w.version
                )));
            }
            // forget what the learner has safely checkpointed
            let cp = w.checkpointed;
            self.unacked.retain(|r| r.episode >= cp);
            if self.incarnation.is_some_and(|i| i != w.incarnation) {
                self.resend_due = true;
            }
            self.incarnation = Some(w.incarnation);
            if self.net.is_none() || w.weights_version > self.version {
                let len = (w.len as usize).min(w.params.len());
                self.net = QFunction::from_flat(layout, &w.params[..len]);
                self.version = w.weights_version;
            }
        }
        Ok(())
    }

    /// Blocks until weights of at least `version` arrived (the learner fitted every earlier
    /// round); false when the process was asked to stop meanwhile.
    pub(super) fn wait_for(
        &mut self,
        node: &iceoryx2::prelude::Node<ipc::Svc>,
        id: usize,
        version: u64,
        layout: Layout,
        stats: &mut RobotStats,
    ) -> Result<bool, RobotError> {
        let start = Instant::now();
        loop {
            self.drain_weights(layout)?;
            self.resend(id, stats)?;
            if self.net.is_some() && self.version >= version {
                return Ok(true);
            }
            if ipc::terminated(node) {
                return Ok(false);
            }
            if start.elapsed() > Duration::from_secs(600) {
                return Err(RobotError::Weights(format!(
                    "no weights of version {version} from the learner within 600 s (have {})",
                    self.version
                )));
            }
            self.ports.weights_ev.timed_wait(|_| {}, Duration::from_millis(200)).map_err(ipc::err("waiting for weights"))?;
        }
    }

    /// Resends every unacknowledged transition to a restarted learner, in chunks.
    pub(super) fn resend(&mut self, id: usize, stats: &mut RobotStats) -> Result<(), IpcError> {
        if !self.resend_due {
            return Ok(());
        }
        self.resend_due = false;
        tracing::warn!("robot {id}: the learner restarted; resending {} transitions it had not checkpointed", self.unacked.len());
        // in samples no longer than the publisher was made for: one record per arena
        for chunk in self.unacked.chunks(self.open.len().max(1)) {
            self.send(id, 0, chunk, true)?;
            stats.transitions_resent += chunk.len() as u64;
        }
        Ok(())
    }

    /// Sends the transitions closed at `tick` and keeps them until the learner checkpoints them.
    pub(super) fn stream(&mut self, id: usize, tick: u64, records: &[TransitionRecord], stats: &mut RobotStats) -> Result<(), IpcError> {
        self.send(id, tick, records, false)?;
        stats.transitions_sent += records.len() as u64;
        self.unacked.extend_from_slice(records);
        Ok(())
    }

    fn send(&self, id: usize, tick: u64, records: &[TransitionRecord], resend: bool) -> Result<(), IpcError> {
        let mut sample = self.ports.transitions.loan_slice_uninit(records.len()).map_err(ipc::err("loaning a transitions sample"))?;
        *sample.user_header_mut() =
            TransitionHeader { version: MSG_VERSION, leader: id as u32, tick, resend: u32::from(resend), reserved: 0 };
        let sample = sample.write_from_fn(|i| records[i]);
        sample.send().map_err(ipc::err("sending transitions"))?;
        self.ports.transitions_ev.notify().map_err(ipc::err("notifying the learner"))?;
        Ok(())
    }
}
