//! The ports of the observers (the recorder, the supervisor, `swarm top`): subscriptions to what the world,
//! the learner and the supervisor publish for them, and the supervisor's event publisher.

use super::{
    err, retry, ArrivalsSubscriber, EventPublisher, EventSubscriber, FramesService, FramesSubscriber, HeadingsSubscriber, IpcError,
    MetricsSubscriber, ProgressSubscriber, ServiceNames, Svc,
};
use crate::msg::{ArenaMetrics, LeaderHeading, MetricsHeader, StateHeader, SupervisorEvent, EVENTS_DEPTH, EVENTS_HISTORY};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Progress messages (one per fitted episode) a subscriber may fall behind.
pub const PROGRESS_DEPTH: usize = 1024;

/// Opens the publish-subscribe service `leaf` of slices of `P` with header `H`, waiting up to
/// `timeout` for its publisher to create it.
fn open_slice_service<P, H>(
    node: &Node<Svc>,
    names: &ServiceNames,
    leaf: &str,
    timeout: Duration,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [P], H>, IpcError>
where
    P: std::fmt::Debug + ZeroCopySend + 'static,
    H: std::fmt::Debug + ZeroCopySend + 'static,
{
    let name = names.name(leaf)?;
    retry(node, timeout, &format!("cannot open the {leaf} service"), || {
        node.service_builder(&name).publish_subscribe::<[P]>().user_header::<H>().open()
    })
}

/// Opens the publish-subscribe service `leaf` of single `P`s (no header), waiting up to
/// `timeout`, and subscribes to it.
fn subscribe<P>(node: &Node<Svc>, names: &ServiceNames, leaf: &str, timeout: Duration) -> Result<Subscriber<Svc, P, ()>, IpcError>
where
    P: std::fmt::Debug + ZeroCopySend + 'static,
{
    let name = names.name(leaf)?;
    let svc =
        retry(node, timeout, &format!("cannot open the {leaf} service"), || node.service_builder(&name).publish_subscribe::<P>().open())?;
    svc.subscriber_builder().create().map_err(err(format!("cannot create the {leaf} subscriber")))
}

/// Opens the learner's progress service without waiting (the supervisor polls it).
pub fn progress_subscriber(node: &Node<Svc>, names: &ServiceNames) -> Option<ProgressSubscriber> {
    progress_subscriber_wait(node, names, Duration::ZERO).ok()
}

/// Opens the learner's progress service, waiting up to `timeout` for the learner to create it.
pub fn progress_subscriber_wait(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<ProgressSubscriber, IpcError> {
    subscribe(node, names, "progress", timeout)
}

/// Opens the world's frames service (waiting up to `timeout`).
pub fn frames_subscriber(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<(FramesSubscriber, FramesService), IpcError> {
    let svc = open_slice_service(node, names, "frames", timeout)?;
    let sub = svc.subscriber_builder().create().map_err(err("cannot create the frames subscriber"))?;
    Ok((sub, svc))
}

/// Opens the world's headings service (waiting up to `timeout`).
pub fn headings_subscriber(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<HeadingsSubscriber, IpcError> {
    let svc = open_slice_service::<LeaderHeading, StateHeader>(node, names, "headings", timeout)?;
    svc.subscriber_builder().create().map_err(err("cannot create the headings subscriber"))
}

/// Opens the world's metrics service (waiting up to `timeout`).
pub fn metrics_subscriber(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<MetricsSubscriber, IpcError> {
    let svc = open_slice_service::<ArenaMetrics, MetricsHeader>(node, names, "metrics", timeout)?;
    svc.subscriber_builder().create().map_err(err("cannot create the metrics subscriber"))
}

/// Opens the world's arrivals service (waiting up to `timeout`).
pub fn arrivals_subscriber(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<ArrivalsSubscriber, IpcError> {
    let svc = open_slice_service::<f32, StateHeader>(node, names, "arrivals", timeout)?;
    svc.subscriber_builder().create().map_err(err("cannot create the arrivals subscriber"))
}

/// Creates the supervisor's event service and its publisher (before any child starts).
pub fn event_publisher(node: &Node<Svc>, names: &ServiceNames) -> Result<EventPublisher, IpcError> {
    let svc = node
        .service_builder(&names.name("events")?)
        .publish_subscribe::<SupervisorEvent>()
        .max_publishers(1)
        .max_subscribers(4)
        .max_nodes(8)
        .history_size(EVENTS_HISTORY)
        .subscriber_max_buffer_size(EVENTS_DEPTH)
        .enable_safe_overflow(true)
        .create()
        .map_err(err("cannot create the events service"))?;
    svc.publisher_builder().create().map_err(err("cannot create the event publisher"))
}

/// Opens the supervisor's event service (waiting up to `timeout`).
pub fn event_subscriber(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<EventSubscriber, IpcError> {
    subscribe(node, names, "events", timeout)
}
