//! The ports of the tick: the world creates the run's services with capacities sized for the
//! run; robots open them (and retry while the world is still starting). Waiting is always
//! blocking on an iceoryx2 event listener, never a spin.

use super::{err, pause, IpcError, ServiceNames, Svc};
use crate::msg::{
    ArenaCommand, ArenaMetrics, Command, CommandHeader, FramePose, LeaderHeading, LearnerProgress, MetricsHeader, Pose, StateHeader,
    SupervisorEvent, ARRIVALS_DEPTH, METRICS_DEPTH,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use std::time::{Duration, Instant};

/// The world's state publisher.
pub type StatePublisher<S = Svc> = Publisher<S, [Pose], StateHeader>;
/// A robot's state subscriber.
pub type StateSubscriber<S = Svc> = Subscriber<S, [Pose], StateHeader>;
/// A robot's command publisher.
pub type CommandPublisher<S = Svc> = Publisher<S, [ArenaCommand], CommandHeader>;
/// The world's command subscriber.
pub type CommandSubscriber<S = Svc> = Subscriber<S, [ArenaCommand], CommandHeader>;
/// The world's frames publisher (a copy of every state with the robots' headings, for the recorder).
pub type FramesPublisher = Publisher<Svc, [FramePose], StateHeader>;
/// The recorder's frames subscriber.
pub type FramesSubscriber = Subscriber<Svc, [FramePose], StateHeader>;
/// The frames service (its publisher count tells whether the world is alive).
pub type FramesService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [FramePose], StateHeader>;
/// The world's headings publisher (the leaders' accepted commands, for the recorder).
pub type HeadingsPublisher = Publisher<Svc, [LeaderHeading], StateHeader>;
/// The recorder's headings subscriber.
pub type HeadingsSubscriber = Subscriber<Svc, [LeaderHeading], StateHeader>;
/// The world's metrics publisher.
pub type MetricsPublisher = Publisher<Svc, [ArenaMetrics], MetricsHeader>;
/// The recorder's metrics subscriber.
pub type MetricsSubscriber = Subscriber<Svc, [ArenaMetrics], MetricsHeader>;
/// The world's arrivals publisher (per robot, when its command of the tick came).
pub type ArrivalsPublisher = Publisher<Svc, [f32], StateHeader>;
/// An observer's arrivals subscriber (`swarm top`).
pub type ArrivalsSubscriber = Subscriber<Svc, [f32], StateHeader>;
/// The supervisor's event publisher.
pub type EventPublisher = Publisher<Svc, SupervisorEvent, ()>;
/// The recorder's event subscriber.
pub type EventSubscriber = Subscriber<Svc, SupervisorEvent, ()>;
/// The learner's progress subscriber (supervisor, recorder).
pub type ProgressSubscriber = Subscriber<Svc, LearnerProgress, ()>;

impl WorldPorts {
    /// Waits up to `timeout` for command notifications; returns the robots that sent some, or
    /// after a timeout every robot (to be looked at once, in case a notification was lost). A
    /// wake-up without an event before the timeout (a signal, a late wake of an earlier wait)
    /// returns no robot.
    pub fn wait_commands(&self, timeout: Duration, ready: &mut Vec<usize>) -> Result<(), IpcError> {
        ready.clear();
        let start = Instant::now();
        self.cmd_ev.timed_wait(|e| ready.push(e.id.as_value()), timeout).map_err(err("waiting for commands"))?;
        ready.sort_unstable();
        ready.dedup();
        ready.retain(|&r| r < self.cmd.len());
        if ready.is_empty() && start.elapsed() >= timeout {
            ready.extend(0..self.cmd.len());
        }
        Ok(())
    }

    /// Every command waiting in the subscribers of `robots`, read in place in shared memory (its
    /// header and one `ArenaCommand` per arena). A receive error ends a robot's commands; the
    /// caller's deadline counts it as missing.
    pub fn commands<'a>(
        &'a self,
        robots: &'a [usize],
    ) -> impl Iterator<Item = iceoryx2::sample::Sample<Svc, [ArenaCommand], CommandHeader>> + 'a {
        robots.iter().flat_map(move |&r| std::iter::from_fn(move || self.cmd[r].receive().ok().flatten()))
    }
}

/// Capacities of a run's services.
#[derive(Debug, Clone, Copy)]
pub struct Capacity {
    /// Robot processes.
    pub robots: usize,
    /// Poses per state sample (arenas x robots per arena).
    pub poses: usize,
    /// Arenas per tick.
    pub arenas: usize,
    /// Leaders per arena.
    pub leaders: usize,
}

impl Capacity {
    fn nodes(&self) -> usize {
        self.robots + 8
    }
}

/// The world's ports.
pub struct WorldPorts {
    /// Publishes the state of every arena.
    pub state: StatePublisher,
    /// Wakes the robots.
    pub state_ev: Notifier<Svc>,
    /// Receives commands: one subscriber per robot (`<prefix>/cmd/<id>`).
    pub cmd: Vec<CommandSubscriber>,
    /// Wakes the world when commands arrive; the event id is the robot's id.
    pub cmd_ev: Listener<Svc>,
    /// Publishes the task and runtime metrics of every state (for the recorder).
    pub metrics: MetricsPublisher,
    /// Publishes a copy of every state (for the recorder, which polls it).
    pub frames: FramesPublisher,
    /// Publishes the leaders' accepted commands of every tick (for the recorder).
    pub headings: HeadingsPublisher,
    /// Publishes when each robot's command of every tick came (for `swarm top`).
    pub arrivals: ArrivalsPublisher,
}

/// The `state` service, as the world (or a robot host's relay) creates it.
fn create_state_service<S: Service>(
    node: &Node<S>,
    names: &ServiceNames,
    cap: Capacity,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, [Pose], StateHeader>, IpcError> {
    node.service_builder(&names.name("state")?)
        .publish_subscribe::<[Pose]>()
        .user_header::<StateHeader>()
        .max_publishers(1)
        .max_subscribers(cap.robots + 4)
        .max_nodes(cap.nodes())
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .enable_safe_overflow(true)
        .create()
        .map_err(err("cannot create the state service (is another run using this prefix?)"))
}

/// The `state_ev` service and its notifier.
fn create_state_event<S: Service>(node: &Node<S>, names: &ServiceNames, cap: Capacity) -> Result<Notifier<S>, IpcError> {
    let state_ev_svc = node
        .service_builder(&names.name("state_ev")?)
        .event()
        .max_notifiers(2)
        .max_listeners(cap.robots + 4)
        .max_nodes(cap.nodes())
        // one event id: each listener's wake-up resets every id of its bit set (255 by default)
        .event_id_max_value(1)
        .create()
        .map_err(err("cannot create the state event service"))?;
    state_ev_svc.notifier_builder().create().map_err(err("cannot create the state notifier"))
}

/// The `cmd/<r>` service of robot `r` and its subscriber.
fn create_command_service<S: Service>(node: &Node<S>, names: &ServiceNames, r: usize) -> Result<CommandSubscriber<S>, IpcError> {
    let svc = node
        .service_builder(&names.name(&format!("cmd/{r}"))?)
        .publish_subscribe::<[ArenaCommand]>()
        .user_header::<CommandHeader>()
        .max_publishers(4)
        .max_subscribers(4)
        .max_nodes(8)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .enable_safe_overflow(true)
        .create()
        .map_err(err(format!("cannot create the command service of robot {r}")))?;
    svc.subscriber_builder().create().map_err(err("cannot create a command subscriber"))
}

/// The `cmd_ev` service (event ids up to the run's robot count) and its listener.
fn create_command_event<S: Service>(node: &Node<S>, names: &ServiceNames, cap: Capacity) -> Result<Listener<S>, IpcError> {
    let cmd_ev_svc = node
        .service_builder(&names.name("cmd_ev")?)
        .event()
        .max_notifiers(cap.robots + 4)
        .max_listeners(4)
        .max_nodes(cap.nodes())
        .event_id_max_value(cap.robots.max(1))
        .create()
        .map_err(err("cannot create the command event service"))?;
    cmd_ev_svc.listener_builder().create().map_err(err("cannot create the command listener"))
}

/// Creates the run's services and the world's ports.
pub fn world_ports(node: &Node<Svc>, names: &ServiceNames, cap: Capacity) -> Result<WorldPorts, IpcError> {
    let n = cap.nodes();
    let state_svc = create_state_service(node, names, cap)?;
    let state =
        state_svc.publisher_builder().initial_max_slice_len(cap.poses.max(1)).create().map_err(err("cannot create the state publisher"))?;
    let state_ev = create_state_event(node, names, cap)?;
    // One command service per robot: a subscriber scans all of its publishers on every
    // receive, so one shared service would cost O(robots^2) per tick; per robot, the world
    // drains exactly the robots whose event id fired.
    let cmd = (0..cap.robots).map(|r| create_command_service(node, names, r)).collect::<Result<Vec<_>, _>>()?;
    let cmd_ev = create_command_event(node, names, cap)?;
    // deep, and overflowing rather than blocking: a recorder that falls behind never slows the
    // tick; it loses metrics only after METRICS_DEPTH ticks, frames after frames_depth
    let metrics = recorder_publisher(node, names, "metrics", n, METRICS_DEPTH, cap.arenas)?;
    let depth = crate::msg::frames_depth(cap.poses);
    let frames = recorder_publisher(node, names, "frames", n, depth, cap.poses)?;
    let headings = recorder_publisher(node, names, "headings", n, depth, cap.leaders * cap.arenas)?;
    let arrivals = recorder_publisher(node, names, "arrivals", n, ARRIVALS_DEPTH, cap.robots)?;
    Ok(WorldPorts { state, state_ev, cmd, cmd_ev, metrics, frames, headings, arrivals })
}

/// The ports of a robot host's relay: it creates the services its robots open, as the world
/// does on its host, for the robots placed on it. `S`: [`super::SvcSync`] when zenoh's thread
/// publishes the states.
pub struct HostRelayPorts<S: Service = Svc> {
    /// Publishes each state that came from the world's host.
    pub state: StatePublisher<S>,
    /// Wakes the local robots.
    pub state_ev: Notifier<S>,
    /// The local robots' command subscribers, with their ids.
    pub cmd: Vec<(usize, CommandSubscriber<S>)>,
    /// Woken by the local robots' commands (event id = robot id).
    pub cmd_ev: Listener<S>,
}

/// Creates, on a robot host, the `state`, `state_ev`, `cmd/<id>` (for `robots`) and `cmd_ev`
/// services with the world's capacities (`cap` is the whole run's).
pub fn host_relay_ports<S: Service>(
    node: &Node<S>,
    names: &ServiceNames,
    cap: Capacity,
    robots: &[usize],
) -> Result<HostRelayPorts<S>, IpcError> {
    let state_svc = create_state_service(node, names, cap)?;
    let state =
        state_svc.publisher_builder().initial_max_slice_len(cap.poses.max(1)).create().map_err(err("cannot create the state publisher"))?;
    let state_ev = create_state_event(node, names, cap)?;
    let cmd = robots.iter().map(|&r| Ok((r, create_command_service(node, names, r)?))).collect::<Result<Vec<_>, IpcError>>()?;
    let cmd_ev = create_command_event(node, names, cap)?;
    Ok(HostRelayPorts { state, state_ev, cmd, cmd_ev })
}

/// The world host's relay's side of the states: a subscriber of the world's states like a
/// robot's, woken like one.
pub struct WorldRelayStatePorts {
    /// Receives the world's states.
    pub state: StateSubscriber,
    /// Woken by the world.
    pub state_ev: Listener<Svc>,
}

/// Opens `state` and `state_ev` for the world host's relay (waiting up to `timeout`).
pub fn world_relay_state_ports(node: &Node<Svc>, names: &ServiceNames, timeout: Duration) -> Result<WorldRelayStatePorts, IpcError> {
    let (state, state_ev) = open_state(node, names, timeout)?;
    Ok(WorldRelayStatePorts { state, state_ev })
}

/// Opens the world's `state` and `state_ev` (waiting up to `timeout`): a subscriber and a
/// listener, as every robot has.
fn open_state<S: Service>(node: &Node<S>, names: &ServiceNames, timeout: Duration) -> Result<(StateSubscriber<S>, Listener<S>), IpcError> {
    let state_name = names.name("state")?;
    let state_svc = retry(node, timeout, "cannot open the state service", || {
        node.service_builder(&state_name).publish_subscribe::<[Pose]>().user_header::<StateHeader>().open()
    })?;
    let state = state_svc.subscriber_builder().create().map_err(err("cannot create the state subscriber"))?;
    let ev_name = names.name("state_ev")?;
    let state_ev_svc = retry(node, timeout, "cannot open the state event service", || node.service_builder(&ev_name).event().open())?;
    let state_ev = state_ev_svc.listener_builder().create().map_err(err("cannot create the state listener"))?;
    Ok((state, state_ev))
}

/// Opens robot `r`'s `cmd/<r>` (waiting up to `timeout`) and a publisher of up to `arenas`
/// arena commands into it.
fn open_command<S: Service>(
    node: &Node<S>,
    names: &ServiceNames,
    r: usize,
    arenas: usize,
    timeout: Duration,
) -> Result<CommandPublisher<S>, IpcError> {
    let name = names.name(&format!("cmd/{r}"))?;
    let svc = retry(node, timeout, "cannot open the command service", || {
        node.service_builder(&name).publish_subscribe::<[ArenaCommand]>().user_header::<CommandHeader>().open()
    })?;
    svc.publisher_builder().initial_max_slice_len(arenas).create().map_err(err("cannot create the command publisher"))
}

/// Opens `cmd_ev` (waiting up to `timeout`) and a notifier of it.
fn open_command_event<S: Service>(node: &Node<S>, names: &ServiceNames, timeout: Duration) -> Result<Notifier<S>, IpcError> {
    let name = names.name("cmd_ev")?;
    let svc = retry(node, timeout, "cannot open the command event service", || node.service_builder(&name).event().open())?;
    svc.notifier_builder().create().map_err(err("cannot create the command notifier"))
}

/// The world host's relay's side of the commands: a publisher into the command service of
/// each robot placed on another host, and the world's command event.
pub struct WorldRelayCommandPorts<S: Service = Svc> {
    /// Writes the remote robots' commands (indexed by robot id; `None` for local robots).
    pub cmd: Vec<Option<CommandPublisher<S>>>,
    /// Wakes the world with a robot's id.
    pub cmd_ev: Notifier<S>,
}

/// Opens `cmd/<id>` of each robot of `remote` (of `robots`) and `cmd_ev` for the world host's
/// relay (waiting up to `timeout`).
pub fn world_relay_command_ports<S: Service>(
    node: &Node<S>,
    names: &ServiceNames,
    robots: usize,
    remote: &[usize],
    arenas: usize,
    timeout: Duration,
) -> Result<WorldRelayCommandPorts<S>, IpcError> {
    let arenas = arenas.clamp(1, crate::msg::MAX_ARENAS);
    let mut cmd: Vec<Option<CommandPublisher<S>>> = (0..robots).map(|_| None).collect();
    for &r in remote {
        let p = open_command(node, names, r, arenas, timeout)?;
        if let Some(slot) = cmd.get_mut(r) {
            *slot = Some(p);
        }
    }
    let cmd_ev = open_command_event(node, names, timeout)?;
    Ok(WorldRelayCommandPorts { cmd, cmd_ev })
}

/// Creates one of the services the world publishes for the observers (`leaf`: a slice of `P`
/// with header `H`, `depth` samples deep per subscriber, overflowing rather than blocking) and
/// its publisher for slices of up to `len`.
fn recorder_publisher<P, H>(
    node: &Node<Svc>,
    names: &ServiceNames,
    leaf: &str,
    nodes: usize,
    depth: usize,
    len: usize,
) -> Result<Publisher<Svc, [P], H>, IpcError>
where
    P: std::fmt::Debug + ZeroCopySend + 'static,
    H: std::fmt::Debug + ZeroCopySend + 'static,
{
    let svc = node
        .service_builder(&names.name(leaf)?)
        .publish_subscribe::<[P]>()
        .user_header::<H>()
        .max_publishers(1)
        .max_subscribers(8)
        .max_nodes(nodes)
        .history_size(0)
        .subscriber_max_buffer_size(depth)
        .enable_safe_overflow(true)
        .create()
        .map_err(err(format!("cannot create the {leaf} service")))?;
    svc.publisher_builder().initial_max_slice_len(len.max(1)).create().map_err(err(format!("cannot create the {leaf} publisher")))
}

/// A robot's ports.
pub struct RobotPorts {
    /// Receives the state.
    pub state: StateSubscriber,
    /// Woken by the world.
    pub state_ev: Listener<Svc>,
    /// Sends commands.
    pub cmd: CommandPublisher,
    /// Wakes the world.
    pub cmd_ev: Notifier<Svc>,
    /// This robot's id: the event id of its notifications.
    pub id: usize,
    /// Arenas per command (the run's).
    pub arenas: usize,
}

impl RobotPorts {
    /// Sends a command and wakes the world with this robot's event id.
    pub fn send(&self, c: &Command) -> Result<(), IpcError> {
        // the arenas filled in (at least one: a greeting fills in none)
        let n = (c.header.arenas as usize).clamp(1, self.arenas);
        let mut sample = self.cmd.loan_slice_uninit(n).map_err(err("loaning a command"))?;
        *sample.user_header_mut() = c.header;
        sample.write_from_fn(|a| c.arena(a)).send().map_err(err("sending a command"))?;
        self.cmd_ev.notify_with_custom_event_id(EventId::new(self.id)).map_err(err("notifying the world"))?;
        Ok(())
    }
}

/// Retries `f` until it succeeds or `timeout` passes (services appear when the world is up).
pub fn retry<S: Service, T, E: std::fmt::Debug>(
    node: &Node<S>,
    timeout: Duration,
    what: &str,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<T, IpcError> {
    let start = Instant::now();
    let mut pause = Duration::from_millis(5);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= timeout => {
                return Err(IpcError::Timeout { what: what.into(), waited: timeout, detail: format!("{e:?}") })
            }
            Err(_) => {
                // The services do not exist yet: the world is still starting. The pause notices
                // SIGTERM, and grows so that a thousand waiting robots do not starve the world
                // that is creating the services.
                if !self::pause(node, pause) {
                    return Err(IpcError::Interrupted { what: what.into() });
                }
                pause = (pause * 2).min(Duration::from_millis(250));
            }
        }
    }
}

/// Opens the run's services (waiting up to `timeout` for the world) and makes a robot's ports.
pub fn robot_ports(node: &Node<Svc>, names: &ServiceNames, id: usize, arenas: usize, timeout: Duration) -> Result<RobotPorts, IpcError> {
    let (state, state_ev) = open_state(node, names, timeout)?;
    let arenas = arenas.clamp(1, crate::msg::MAX_ARENAS);
    let cmd = open_command(node, names, id, arenas, timeout)?;
    let cmd_ev = open_command_event(node, names, timeout)?;
    Ok(RobotPorts { state, state_ev, cmd, cmd_ev, id, arenas })
}
