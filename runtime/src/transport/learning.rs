//! The ports of training: the leaders' transitions to the learner, its weights and progress back.

use super::{err, retry, IpcError, ServiceNames, Svc, PROGRESS_DEPTH};
use crate::msg::{LearnerProgress, TransitionHeader, TransitionRecord, Weights};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

/// The learner's ports.
pub struct LearnerPorts {
    /// Receives transitions from every leader.
    pub transitions: Subscriber<Svc, [TransitionRecord], TransitionHeader>,
    /// Woken by leaders.
    pub transitions_ev: Listener<Svc>,
    /// Publishes weights.
    pub weights: Publisher<Svc, Weights, ()>,
    /// Wakes leaders.
    pub weights_ev: Notifier<Svc>,
    /// Publishes progress.
    pub progress: Publisher<Svc, LearnerProgress, ()>,
    /// Publishes a copy of every transitions sample it received, for observers (`swarm echo
    /// RUN transitions`): the leaders' own service never overflows and would make a stopped
    /// observer stall them; this one overflows.
    pub transitions_tap: Publisher<Svc, [TransitionRecord], TransitionHeader>,
}

/// Transitions samples an observer of `transitions_tap` may fall behind.
pub const TAP_DEPTH: usize = 256;

/// Buffered transition samples per leader: a leader sends one per tick, the learner drains
/// them between fits; an episode (T + 1 samples) always fits, twice over.
pub fn transition_buffer(horizon: usize) -> usize {
    2 * (horizon + 1) + 8
}

/// Creates the learner's services and ports.
pub fn learner_ports(
    node: &Node<Svc>,
    names: &ServiceNames,
    leaders: usize,
    arenas: usize,
    horizon: usize,
) -> Result<LearnerPorts, IpcError> {
    let n = leaders + 8;
    let tsvc = node
        .service_builder(&names.name("transitions")?)
        .publish_subscribe::<[TransitionRecord]>()
        .user_header::<TransitionHeader>()
        .max_publishers(leaders + 2)
        .max_subscribers(4)
        .max_nodes(n)
        .history_size(0)
        .subscriber_max_buffer_size(transition_buffer(horizon))
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(err("cannot open or create the transitions service"))?;
    let transitions = tsvc.subscriber_builder().create().map_err(err("cannot create the transitions subscriber"))?;
    let tev = node
        .service_builder(&names.name("transitions_ev")?)
        .event()
        .max_notifiers(leaders + 2)
        .max_listeners(4)
        .max_nodes(n)
        .open_or_create()
        .map_err(err("cannot open or create the transitions event"))?;
    let transitions_ev = tev.listener_builder().create().map_err(err("cannot create the transitions listener"))?;
    let wsvc = node
        .service_builder(&names.name("weights")?)
        .publish_subscribe::<Weights>()
        .max_publishers(1)
        .max_subscribers(leaders + 4)
        .max_nodes(n)
        .history_size(1)
        .subscriber_max_buffer_size(2)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(err("cannot open or create the weights service"))?;
    let weights = wsvc.publisher_builder().create().map_err(err("cannot create the weights publisher"))?;
    let wev = node
        .service_builder(&names.name("weights_ev")?)
        .event()
        .max_notifiers(2)
        .max_listeners(leaders + 4)
        .max_nodes(n)
        .open_or_create()
        .map_err(err("cannot open or create the weights event"))?;
    let weights_ev = wev.notifier_builder().create().map_err(err("cannot create the weights notifier"))?;
    let psvc = node
        .service_builder(&names.name("progress")?)
        .publish_subscribe::<LearnerProgress>()
        .max_publishers(1)
        .max_subscribers(4)
        .max_nodes(n)
        .history_size(1)
        .subscriber_max_buffer_size(PROGRESS_DEPTH)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(err("cannot open or create the progress service"))?;
    let progress = psvc.publisher_builder().create().map_err(err("cannot create the progress publisher"))?;
    let tap = node
        .service_builder(&names.name("transitions_tap")?)
        .publish_subscribe::<[TransitionRecord]>()
        .user_header::<TransitionHeader>()
        .max_publishers(1)
        .max_subscribers(4)
        .max_nodes(n)
        .history_size(0)
        .subscriber_max_buffer_size(TAP_DEPTH)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(err("cannot open or create the transitions tap"))?;
    // a leader's sample holds one record per arena (a resend too: it goes in such chunks)
    let transitions_tap = tap
        .publisher_builder()
        .initial_max_slice_len(arenas.max(1))
        .create()
        .map_err(err("cannot create the transitions tap publisher"))?;
    Ok(LearnerPorts { transitions, transitions_ev, weights, weights_ev, progress, transitions_tap })
}

/// A training leader's extra ports.
pub struct LeaderLearningPorts {
    /// Sends transitions.
    pub transitions: Publisher<Svc, [TransitionRecord], TransitionHeader>,
    /// Wakes the learner.
    pub transitions_ev: Notifier<Svc>,
    /// Receives weights.
    pub weights: Subscriber<Svc, Weights, ()>,
    /// Woken by the learner.
    pub weights_ev: Listener<Svc>,
}

/// Opens the learner's services (waiting up to `timeout`) for a leader.
pub fn leader_learning_ports(
    node: &Node<Svc>,
    names: &ServiceNames,
    arenas: usize,
    timeout: Duration,
) -> Result<LeaderLearningPorts, IpcError> {
    let tname = names.name("transitions")?;
    let tsvc = retry(node, timeout, "cannot open the transitions service", || {
        node.service_builder(&tname).publish_subscribe::<[TransitionRecord]>().user_header::<TransitionHeader>().open()
    })?;
    let transitions = tsvc
        .publisher_builder()
        .initial_max_slice_len(arenas.max(1))
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .create()
        .map_err(err("cannot create the transitions publisher"))?;
    let tev_name = names.name("transitions_ev")?;
    let tev = retry(node, timeout, "cannot open the transitions event", || node.service_builder(&tev_name).event().open())?;
    let transitions_ev = tev.notifier_builder().create().map_err(err("cannot create the transitions notifier"))?;
    let wname = names.name("weights")?;
    let wsvc =
        retry(node, timeout, "cannot open the weights service", || node.service_builder(&wname).publish_subscribe::<Weights>().open())?;
    let weights = wsvc.subscriber_builder().create().map_err(err("cannot create the weights subscriber"))?;
    let wev_name = names.name("weights_ev")?;
    let wev = retry(node, timeout, "cannot open the weights event", || node.service_builder(&wev_name).event().open())?;
    let weights_ev = wev.listener_builder().create().map_err(err("cannot create the weights listener"))?;
    Ok(LeaderLearningPorts { transitions, transitions_ev, weights, weights_ev })
}
