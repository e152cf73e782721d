//! The iceoryx2 side of a run: service names under the run's prefix, the ports of each role,
//! and the cleanup of what dead runs left behind.
//!
//! The world creates every service with capacities sized for the run; robots open them (and
//! retry while the world is still starting). Waiting is always blocking on an iceoryx2 event
//! listener, never a spin.

use crate::msg::{
    ArenaCommand, ArenaMetrics, Command, CommandHeader, LeaderHeading, LearnerProgress, MetricsHeader, Pose, StateHeader, SupervisorEvent,
    TransitionHeader, TransitionRecord, Weights, EVENTS_DEPTH, EVENTS_HISTORY, METRICS_DEPTH,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// The iceoryx2 service type of every port of the swarm.
pub type Svc = crate::doorbell::SwarmService;
/// The world's state publisher.
pub type StatePublisher = Publisher<Svc, [Pose], StateHeader>;
/// A robot's state subscriber.
pub type StateSubscriber = Subscriber<Svc, [Pose], StateHeader>;
/// A robot's command publisher.
pub type CommandPublisher = Publisher<Svc, [ArenaCommand], CommandHeader>;
/// The world's command subscriber.
pub type CommandSubscriber = Subscriber<Svc, [ArenaCommand], CommandHeader>;
/// The world's frames publisher (a copy of every state, for the recorder).
pub type FramesPublisher = Publisher<Svc, [Pose], StateHeader>;
/// The recorder's frames subscriber.
pub type FramesSubscriber = Subscriber<Svc, [Pose], StateHeader>;
/// The frames service (its publisher count tells whether the world is alive).
pub type FramesService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [Pose], StateHeader>;
/// The world's headings publisher (the leaders' accepted commands, for the recorder).
pub type HeadingsPublisher = Publisher<Svc, [LeaderHeading], StateHeader>;
/// The recorder's headings subscriber.
pub type HeadingsSubscriber = Subscriber<Svc, [LeaderHeading], StateHeader>;
/// The world's metrics publisher.
pub type MetricsPublisher = Publisher<Svc, [ArenaMetrics], MetricsHeader>;
/// The recorder's metrics subscriber.
pub type MetricsSubscriber = Subscriber<Svc, [ArenaMetrics], MetricsHeader>;
/// The supervisor's event publisher.
pub type EventPublisher = Publisher<Svc, SupervisorEvent, ()>;
/// The recorder's event subscriber.
pub type EventSubscriber = Subscriber<Svc, SupervisorEvent, ()>;
/// The learner's progress subscriber (supervisor, recorder).
pub type ProgressSubscriber = Subscriber<Svc, LearnerProgress, ()>;

/// An IPC failure, with what was being done.
#[derive(Debug, Clone, PartialEq)]
pub struct IpcError(pub String);

impl std::fmt::Display for IpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IpcError {}

/// Wraps an iceoryx2 error with context.
pub fn err<E: std::fmt::Debug>(what: impl std::fmt::Display) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError(format!("{what}: {e:?}"))
}

/// The service names of one run, all under `prefix` (e.g. `swarm/paper-1234-5678`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// The run's prefix.
    pub prefix: String,
}

impl ServiceNames {
    /// The names under `prefix`.
    pub fn new(prefix: impl Into<String>) -> Self {
        Self { prefix: prefix.into() }
    }

    /// `<prefix>/<leaf>` as an iceoryx2 service name.
    pub fn name(&self, leaf: &str) -> Result<ServiceName, IpcError> {
        let full = format!("{}/{leaf}", self.prefix);
        ServiceName::new(&full).map_err(err(format!("invalid service name {full:?}")))
    }
}

/// The start of every file name a swarm run makes in `/dev/shm` and iceoryx2's root folder.
pub const NAMESPACE_PREFIX: &str = "swarm_";

/// A run's own iceoryx2 namespace: every file the run's processes create is named
/// `swarm_<tag>_...`, so that two runs never share a resource and a run's leftovers can be
/// found and removed by name.
#[derive(Debug, Clone)]
pub struct Namespace {
    /// The run's tag (letters and digits).
    pub tag: String,
    config: Config,
}

impl Namespace {
    /// The namespace of tag `tag` (letters and digits only).
    pub fn new(tag: &str) -> Result<Self, IpcError> {
        if tag.is_empty() || !tag.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(IpcError(format!("namespace tag {tag:?} must be letters and digits")));
        }
        let mut config = Config::default();
        let prefix = format!("{NAMESPACE_PREFIX}{tag}_");
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(err(format!("invalid namespace prefix {prefix:?}")))?;
        // iceoryx2 by default looks for dead nodes whenever a node is created or dropped and
        // whenever a service is opened: each a walk over every node of the namespace (a thousand
        // robots: a million node lookups to start and as many to stop, minutes of CPU). A run
        // cleans up itself instead: the supervisor removes dead nodes before it restarts a
        // process, the learner when it starts, and everything at the end (`remove_all`).
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        Ok(Self { tag: tag.into(), config })
    }

    /// A fresh tag for a new run: unique per host and time.
    pub fn fresh_tag() -> String {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        format!("{:x}{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
    }

    /// The iceoryx2 configuration of this namespace.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Creates this process's node in the namespace, named after its role.
    pub fn node(&self, name: &str) -> Result<Node<Svc>, IpcError> {
        let nn = NodeName::new(name).map_err(err(format!("invalid node name {name:?}")))?;
        install_termination_handler();
        // the swarm handles SIGINT/SIGTERM itself (`terminated`); `Node::wait` only sleeps
        NodeBuilder::new()
            .name(&nn)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(err(format!("cannot create iceoryx2 node {name:?}")))
    }

    /// Removes the resources of the dead nodes of this namespace; returns (dead nodes cleaned,
    /// nodes still alive).
    pub fn remove_dead_nodes(&self) -> (usize, usize) {
        let (mut cleaned, mut alive) = (0, 0);
        let _ = Node::<Svc>::list(&self.config, |state| {
            match state {
                NodeState::<Svc>::Dead(view) => cleaned += usize::from(view.try_remove_stale_resources().is_ok()),
                NodeState::<Svc>::Alive(_) => alive += 1,
                _ => {}
            }
            CallbackProgression::Continue
        });
        (cleaned, alive)
    }

    /// The files of this namespace in `/dev/shm`.
    pub fn shm_files(&self) -> Vec<String> {
        let prefix = format!("{NAMESPACE_PREFIX}{}_", self.tag);
        shm_names().into_iter().filter(|n| n.starts_with(&prefix)).collect()
    }

    /// Once no node of the namespace is alive: removes its dead nodes' resources, then every
    /// file left under its prefix (iceoryx2 keeps one management file per prefix by design).
    /// Returns the number of files removed, or the number of live nodes that kept it.
    pub fn remove_all(&self) -> Result<usize, usize> {
        let (_, alive) = self.remove_dead_nodes();
        if alive > 0 {
            return Err(alive);
        }
        let prefix = format!("{NAMESPACE_PREFIX}{}_", self.tag);
        let mut removed = 0;
        for name in self.shm_files() {
            if std::fs::remove_file(format!("/dev/shm/{name}")).is_ok() {
                removed += 1;
            }
        }
        // iceoryx2's root folder holds the node and service descriptions of the namespace
        let root = self.config.global.root_path().to_string();
        remove_prefixed(std::path::Path::new(&root), &prefix, &mut removed);
        Ok(removed)
    }
}

fn remove_prefixed(dir: &std::path::Path, prefix: &str, removed: &mut usize) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(prefix) {
            let ok = if path.is_dir() { std::fs::remove_dir_all(&path).is_ok() } else { std::fs::remove_file(&path).is_ok() };
            if ok {
                *removed += 1;
            }
        } else if path.is_dir() {
            remove_prefixed(&path, prefix, removed);
        }
    }
}

/// The tags of every swarm namespace that has files in `/dev/shm`.
pub fn namespaces_on_host() -> Vec<String> {
    let mut tags: Vec<String> = shm_names()
        .into_iter()
        .filter_map(|n| n.strip_prefix(NAMESPACE_PREFIX).and_then(|r| r.split('_').next()).map(str::to_string))
        .filter(|t| !t.is_empty() && t.chars().all(|c| c.is_ascii_alphanumeric()))
        .collect();
    tags.sort();
    tags.dedup();
    tags
}

/// Removes what dead runs left: every namespace on this host with no live node is emptied.
/// Returns the tags removed.
pub fn remove_dead_runs() -> Vec<String> {
    let mut removed = vec![];
    for tag in namespaces_on_host() {
        // A run that is starting has files before its first node is registered alive: only
        // namespaces untouched for a while are candidates.
        let prefix = format!("{NAMESPACE_PREFIX}{tag}_");
        let young = shm_names().iter().filter(|n| n.starts_with(&prefix)).any(|n| {
            std::fs::metadata(format!("/dev/shm/{n}"))
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_none_or(|age| age < Duration::from_secs(10))
        });
        if young {
            continue;
        }
        if let Ok(ns) = Namespace::new(&tag) {
            if ns.remove_all().is_ok() {
                removed.push(tag);
            }
        }
    }
    removed
}

/// The first termination signal (SIGINT, SIGTERM) this process got, 0 before one came. Sticky:
/// reading it does not reset it.
static TERMINATION: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_termination(signal: libc::c_int) {
    // async-signal-safe: one atomic operation
    let _ = TERMINATION.compare_exchange(0, signal, std::sync::atomic::Ordering::SeqCst, std::sync::atomic::Ordering::SeqCst);
}

/// Installs the swarm's own handler for SIGINT and SIGTERM (once per process; every node is
/// created after it). iceoryx2's handler keeps only the last signal of any kind, and reading its
/// flag clears it: a SIGCONT that came after a SIGTERM, before anything read the flag, overwrote
/// the request, and `Node::wait` consumed a request that came while the process was not asleep,
/// so the caller that asked next saw none. iceoryx2 installs
/// its handler for every non-fatal signal the first time anything asks it for one; that is done
/// first here, so that it cannot replace this one later.
fn install_termination_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = iceoryx2_bb_posix::signal::SignalHandler::last_signal();
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction is a valid value; the handler is async-signal-safe. No
            // SA_RESTART: a blocking wait (the futex doorbell, a sleep) returns EINTR, so a
            // sleeping process sees the request at once.
            unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_termination as extern "C" fn(libc::c_int) as libc::sighandler_t;
                libc::sigemptyset(&mut action.sa_mask);
                if libc::sigaction(signal, &action, std::ptr::null_mut()) != 0 {
                    eprintln!("warning: cannot install the handler of signal {signal}: {}", std::io::Error::last_os_error());
                }
            }
        }
    });
}

/// True once the process got SIGINT or SIGTERM (the swarm's handler sets a flag that stays set;
/// reading it costs no system call and takes no lock, so hot loops may ask every tick).
pub fn terminated(_node: &Node<Svc>) -> bool {
    TERMINATION.load(std::sync::atomic::Ordering::Relaxed) != 0
}

/// Sleeps `d` (less when a signal arrives); false when the process was asked to terminate
/// (SIGINT, SIGTERM). Other signals (SIGCONT after a `kill -STOP`, a debugger's) cut the sleep
/// short and nothing else.
pub fn pause(node: &Node<Svc>, d: Duration) -> bool {
    if !terminated(node) {
        let _ = node.wait(d);
    }
    !terminated(node)
}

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
}

/// Creates the run's services and the world's ports.
pub fn world_ports(node: &Node<Svc>, names: &ServiceNames, cap: Capacity) -> Result<WorldPorts, IpcError> {
    let n = cap.nodes();
    let state_svc = node
        .service_builder(&names.name("state")?)
        .publish_subscribe::<[Pose]>()
        .user_header::<StateHeader>()
        .max_publishers(1)
        .max_subscribers(cap.robots + 4)
        .max_nodes(n)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .enable_safe_overflow(true)
        .create()
        .map_err(err("cannot create the state service (is another run using this prefix?)"))?;
    let state =
        state_svc.publisher_builder().initial_max_slice_len(cap.poses.max(1)).create().map_err(err("cannot create the state publisher"))?;
    let state_ev_svc = node
        .service_builder(&names.name("state_ev")?)
        .event()
        .max_notifiers(2)
        .max_listeners(cap.robots + 4)
        .max_nodes(n)
        // one event id: each listener's wake-up resets every id of its bit set (255 by default)
        .event_id_max_value(1)
        .create()
        .map_err(err("cannot create the state event service"))?;
    let state_ev = state_ev_svc.notifier_builder().create().map_err(err("cannot create the state notifier"))?;
    // One command service per robot: a subscriber scans all of its publishers on every
    // receive, so one shared service would cost O(robots^2) per tick; per robot, the world
    // drains exactly the robots whose event id fired.
    let mut cmd = Vec::with_capacity(cap.robots);
    for r in 0..cap.robots {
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
        cmd.push(svc.subscriber_builder().create().map_err(err("cannot create a command subscriber"))?);
    }
    let cmd_ev_svc = node
        .service_builder(&names.name("cmd_ev")?)
        .event()
        .max_notifiers(cap.robots + 4)
        .max_listeners(4)
        .max_nodes(n)
        .event_id_max_value(cap.robots.max(1))
        .create()
        .map_err(err("cannot create the command event service"))?;
    let cmd_ev = cmd_ev_svc.listener_builder().create().map_err(err("cannot create the command listener"))?;
    // deep, and overflowing rather than blocking: a recorder that falls behind never slows the
    // tick; it loses metrics only after METRICS_DEPTH ticks, frames after frames_depth
    let metrics = recorder_publisher(node, names, "metrics", n, METRICS_DEPTH, cap.arenas)?;
    let depth = crate::msg::frames_depth(cap.poses);
    let frames = recorder_publisher(node, names, "frames", n, depth, cap.poses)?;
    let headings = recorder_publisher(node, names, "headings", n, depth, cap.leaders * cap.arenas)?;
    Ok(WorldPorts { state, state_ev, cmd, cmd_ev, metrics, frames, headings })
}

/// Creates one of the services the world publishes for the recorder (`leaf`: a slice of `P`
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
        .max_subscribers(4)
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
pub fn retry<T, E: std::fmt::Debug>(
    node: &Node<Svc>,
    timeout: Duration,
    what: &str,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<T, IpcError> {
    let start = Instant::now();
    let mut pause = Duration::from_millis(5);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= timeout => return Err(IpcError(format!("{what} (gave up after {timeout:?}): {e:?}"))),
            Err(_) => {
                // The services do not exist yet: the world is still starting. The pause notices
                // SIGTERM, and grows so that a thousand waiting robots do not starve the world
                // that is creating the services.
                if !self::pause(node, pause) {
                    return Err(IpcError(format!("{what}: terminated while waiting")));
                }
                pause = (pause * 2).min(Duration::from_millis(250));
            }
        }
    }
}

/// Opens the run's services (waiting up to `timeout` for the world) and makes a robot's ports.
pub fn robot_ports(node: &Node<Svc>, names: &ServiceNames, id: usize, arenas: usize, timeout: Duration) -> Result<RobotPorts, IpcError> {
    let state_name = names.name("state")?;
    let state_svc = retry(node, timeout, "cannot open the state service", || {
        node.service_builder(&state_name).publish_subscribe::<[Pose]>().user_header::<StateHeader>().open()
    })?;
    let state = state_svc.subscriber_builder().create().map_err(err("cannot create the state subscriber"))?;
    let ev_name = names.name("state_ev")?;
    let state_ev_svc = retry(node, timeout, "cannot open the state event service", || node.service_builder(&ev_name).event().open())?;
    let state_ev = state_ev_svc.listener_builder().create().map_err(err("cannot create the state listener"))?;
    let cmd_name = names.name(&format!("cmd/{id}"))?;
    let cmd_svc = retry(node, timeout, "cannot open the command service", || {
        node.service_builder(&cmd_name).publish_subscribe::<[ArenaCommand]>().user_header::<CommandHeader>().open()
    })?;
    let arenas = arenas.clamp(1, crate::msg::MAX_ARENAS);
    let cmd = cmd_svc.publisher_builder().initial_max_slice_len(arenas).create().map_err(err("cannot create the command publisher"))?;
    let cev_name = names.name("cmd_ev")?;
    let cmd_ev_svc = retry(node, timeout, "cannot open the command event service", || node.service_builder(&cev_name).event().open())?;
    let cmd_ev = cmd_ev_svc.notifier_builder().create().map_err(err("cannot create the command notifier"))?;
    Ok(RobotPorts { state, state_ev, cmd, cmd_ev, id, arenas })
}

/// The names of the entries of `/dev/shm`.
pub fn shm_names() -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default()
}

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
}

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
    let _ = arenas;
    Ok(LearnerPorts { transitions, transitions_ev, weights, weights_ev, progress })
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Signals sent to this test's own process would reach every test of the binary: the test
    /// runs in a child process of the test binary, which runs only this test.
    #[test]
    fn a_termination_request_stays_seen_whatever_comes_before_or_after_it() {
        const NAME: &str = "ipc::tests::a_termination_request_stays_seen_whatever_comes_before_or_after_it";
        if std::env::var_os("SWARM_SIGNAL_TEST_CHILD").is_none() {
            let exe = std::env::current_exe().expect("the test binary's path");
            let out = std::process::Command::new(exe)
                .args(["--exact", NAME, "--nocapture", "--test-threads", "1"])
                .env("SWARM_SIGNAL_TEST_CHILD", "1")
                .output()
                .expect("the test binary runs");
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success() && stdout.contains("1 passed"), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
            return;
        }
        let ns = Namespace::new(&format!("sigtest{}", std::process::id())).unwrap();
        let node = ns.node("signals").unwrap();
        let raise = |s| {
            // SAFETY: raise(3) on this process, whose handlers for these signals only store a flag
            assert_eq!(unsafe { libc::raise(s) }, 0);
        };
        assert!(pause(&node, Duration::from_millis(1)) && !terminated(&node));
        raise(libc::SIGCONT);
        assert!(pause(&node, Duration::from_millis(1)), "SIGCONT is not a termination request");
        // a request that comes while the process is awake: iceoryx2's `Node::wait` took it
        // from its flag and the caller that asked next saw none
        raise(libc::SIGTERM);
        assert!(!pause(&node, Duration::from_millis(1)));
        assert!(!pause(&node, Duration::from_millis(1)), "asking again still sees it");
        // a signal after it (SIGCONT when a stopped process is continued) does not overwrite it
        raise(libc::SIGCONT);
        assert!(terminated(&node));
        drop(node);
        ns.remove_all().unwrap();
        assert!(ns.shm_files().is_empty());
    }
}
