//! Training with leaders on robot hosts: their transitions to the learner and its weights back,
//! through the relays.
//!
//! On a robot host whose robots include leaders, the relay is the learner for them: it creates
//! the run's `transitions`, `transitions_ev`, `weights` and `weights_ev` services there as the
//! learner does on its host ([`HostLearning`]). Each turn of the relay's loop takes every
//! transitions sample the local leaders sent and puts them as one message on
//! [`session::learn_key`] (one message per loop turn, which is one per tick or fewer, never
//! one per transition), and publishes the newest weights that came on [`session::WEIGHTS_KEY`].
//!
//! On the world's host a thread of the relay is a leader for the learner ([`world_learning`]):
//! it publishes every sample that came from a robot host, after checking that its leader is
//! placed on that host, into the learner's `transitions`, and puts each weights sample the
//! learner publishes (again every half second, for a host that joins again) on
//! [`session::WEIGHTS_KEY`]. The learner fits on whole episodes of every leader, in episode and
//! leader order, so where the transitions came from and when does not change what it learns.
//! A sample the learner has no room for yet waits on the world's side until it has.

use crate::relay::RelayStats;
use crate::session::{self, learn_key, LEARN_KEYS, WEIGHTS_KEY};
use crate::wire::{self, Transitions};
use runtime::msg::{TransitionHeader, TransitionRecord, Weights, MAX_PARAMS};
use runtime::transport::{self as ipc, Namespace, ServiceNames};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// The run's training as a relay needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Training {
    /// Leaders of the run.
    pub leaders: usize,
    /// Arenas per tick.
    pub arenas: usize,
    /// Ticks per episode.
    pub horizon: usize,
}

/// The most samples from robot hosts that wait for room at the learner (a round of every
/// leader's is far fewer: the leaders wait for the learner after each).
const MAX_PENDING: usize = 1 << 16;

/// How often the world's side sends the newest weights again.
const WEIGHTS_AGAIN: Duration = Duration::from_millis(500);

/// Weights with nothing in them, to decode into.
fn empty_weights() -> Box<Weights> {
    Box::new(Weights {
        version: 0,
        network: 0,
        inputs: 0,
        hidden: 0,
        embed: 0,
        len: 0,
        weights_version: 0,
        checkpointed: 0,
        incarnation: 0,
        params: [0.0; MAX_PARAMS],
    })
}

/// The robot host's side: the learner's services here, the zenoh ends.
pub struct HostLearning {
    _node: iceoryx2::node::Node<ipc::Svc>,
    ports: ipc::LearnerPorts,
    publisher: zenoh::pubsub::Publisher<'static>,
    weights: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    out: Transitions,
    scratch: Box<Weights>,
}

impl HostLearning {
    /// Creates the learner's services on this host for the local leaders.
    pub fn start(session: &zenoh::Session, ns: &Namespace, prefix: &str, host: &str, t: Training) -> Result<Self, String> {
        let node = ns.node("relay-learning").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(prefix.to_string());
        let ports = ipc::learner_ports(&node, &names, t.leaders, t.arenas, t.horizon).map_err(|e| e.to_string())?;
        let publisher = session::tick_publisher(session, learn_key(host))?;
        let weights =
            session.declare_subscriber(WEIGHTS_KEY).wait().map_err(|e| format!("cannot subscribe to the learner's weights: {e}"))?;
        Ok(Self { _node: node, ports, publisher, weights, out: Transitions::new(), scratch: empty_weights() })
    }

    /// Sends what the local leaders sent since the last call, as one message, and publishes the
    /// newest weights that came.
    pub fn pump(&mut self, stats: &Mutex<RelayStats>) {
        self.out.clear();
        while let Ok(Some(sample)) = self.ports.transitions.receive() {
            self.out.push(sample.user_header(), sample.payload());
        }
        let (mut sent, mut weights) = (0, 0);
        if !self.out.is_empty() {
            sent = self.out.len() as u64;
            if let Err(e) = self.publisher.put(self.out.bytes().to_vec()).wait() {
                tracing::warn!("relay: cannot send the leaders' transitions: {e}");
            }
        }
        // only the newest weights matter to a leader
        let mut newest = None;
        while let Ok(Some(s)) = self.weights.try_recv() {
            newest = Some(s);
        }
        if let Some(s) = newest {
            match wire::decode_weights(&s.payload().to_bytes(), &mut self.scratch) {
                Err(e) => tracing::warn!("relay: {e}"),
                Ok(()) => {
                    let published = self
                        .ports
                        .weights
                        .loan_uninit()
                        .map_err(|e| format!("{e:?}"))
                        .and_then(|w| w.write_payload(*self.scratch).send().map_err(|e| format!("{e:?}")));
                    match published {
                        Ok(_) => {
                            weights = 1;
                            let _ = self.ports.weights_ev.notify();
                        }
                        Err(e) => tracing::warn!("relay: cannot publish the learner's weights: {e}"),
                    }
                }
            }
        }
        if sent + weights > 0 {
            if let Ok(mut s) = stats.lock() {
                s.transition_samples += sent;
                s.weights += weights;
            }
        }
    }
}

/// The world host's side of training: a leader for the learner, for every leader elsewhere.
pub fn world_learning(
    session: zenoh::Session,
    side: crate::relay::WorldSide,
    t: Training,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<RelayStats>>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let set_up = || -> Result<_, String> {
        let ns = Namespace::new(&side.tag).map_err(|e| e.to_string())?;
        let node = ns.node("relay-learning").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(side.prefix.clone());
        let ports = ipc::leader_learning_ports(&node, &names, t.arenas, Duration::from_secs(60)).map_err(|e| e.to_string())?;
        // zenoh's receiving thread never waits for this one: what comes goes into a channel
        // without bound (a round of every remote leader's at most: they wait for the learner),
        // so that a learner slow to take samples holds up no command batch of the same link
        let (tx, from_hosts) = mpsc::channel::<(String, Vec<u8>)>();
        let sub = session
            .declare_subscriber(LEARN_KEYS)
            .callback(move |s| {
                let _ = tx.send((s.key_expr().as_str().to_string(), s.payload().to_bytes().to_vec()));
            })
            .wait()
            .map_err(|e| format!("cannot subscribe to the leaders' transitions: {e}"))?;
        let publisher = session::tick_publisher(&session, WEIGHTS_KEY.into())?;
        Ok((node, ports, from_hosts, sub, publisher))
    };
    let Some((node, ports, from_hosts, sub, publisher)) = crate::relay::set_up_done(&ready, set_up()) else { return };
    let mut newest: Option<Vec<u8>> = None;
    let mut pending: std::collections::VecDeque<(TransitionHeader, Vec<TransitionRecord>)> = std::collections::VecDeque::new();
    let mut sent_at = Instant::now();
    let max_records = t.arenas.max(1) * (t.horizon + 2);
    while !stop.load(Ordering::Relaxed) {
        if ports.weights_ev.timed_wait(|_| {}, Duration::from_millis(10)).is_err() {
            break;
        }
        let mut fresh = false;
        while let Ok(Some(w)) = ports.weights.receive() {
            let mut buf = vec![];
            wire::encode_weights(&mut buf, w.payload());
            newest = Some(buf);
            fresh = true;
        }
        if let Some(buf) = newest.as_ref().filter(|_| fresh || sent_at.elapsed() >= WEIGHTS_AGAIN) {
            sent_at = Instant::now();
            if let Err(e) = publisher.put(buf.clone()).wait() {
                tracing::warn!("relay: cannot send the learner's weights: {e}");
            }
            if let Ok(mut s) = stats.lock() {
                s.weights += u64::from(fresh);
            }
        }
        // what came from the hosts, checked, in the order it came
        while let Ok((key, bytes)) = from_hosts.try_recv() {
            let from = key.strip_prefix("swarm/learn/").and_then(|h| side.hosts.iter().position(|n| n == h));
            let mut refused = 0;
            let decoded = wire::decode_transitions(&bytes, max_records, |h: &TransitionHeader, records: &[TransitionRecord]| {
                // a host speaks for its own leaders only
                let l = h.leader as usize;
                if from.is_none() || l >= t.leaders || side.placement.get(l).copied().flatten() != from || pending.len() >= MAX_PENDING {
                    refused += 1;
                    return;
                }
                pending.push_back((*h, records.to_vec()));
            });
            if let Err(e) = decoded {
                tracing::warn!("relay: {e}");
                refused += 1;
            }
            if refused > 0 {
                if let Ok(mut s) = stats.lock() {
                    s.refused += refused;
                }
            }
        }
        // passed on as the learner has room: a sample it has no room for yet waits here (the
        // learner drains its buffer between fits), none is dropped
        let mut samples = 0;
        while let Some((h, records)) = pending.front() {
            let Ok(mut s) = ports.transitions.loan_slice_uninit(records.len()) else { break };
            *s.user_header_mut() = *h;
            match s.write_from_fn(|k| records[k]).send() {
                Ok(_) => {
                    samples += 1;
                    pending.pop_front();
                }
                Err(e) => {
                    tracing::warn!("relay: cannot pass leader {}'s transitions on: {e:?}", h.leader);
                    break;
                }
            }
        }
        if samples > 0 || !pending.is_empty() {
            let _ = ports.transitions_ev.notify();
        }
        if samples > 0 {
            if let Ok(mut s) = stats.lock() {
                s.transition_samples += samples;
            }
        }
    }
    let _ = sub.undeclare().wait();
    drop(ports);
    drop(node);
}
