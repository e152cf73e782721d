//! The relays: one zenoh message per tick per direction per host.
//!
//! On the world's host ([`WorldRelay`]) one thread is a subscriber of `state` like any robot
//! and puts each state once on [`STATE_KEY`], which zenoh delivers to every robot host; another
//! takes the robot hosts' command batches and writes each command into the world's `cmd/<id>`
//! service, then notifies `cmd_ev` with the robot's id, as the robot would have.
//!
//! On a robot host ([`HostRelay`]) one thread has created the run's `state`, `state_ev`,
//! `cmd/<id>` and `cmd_ev` services as the world does on its host; it publishes each state
//! that comes into the local `state` and then notifies, collects the local robots' commands
//! until every one of them answered the tick (or the batch deadline passed) and sends them as
//! one batch. Before the first state and between ticks it forwards what comes (the robots'
//! greetings, late commands) in batches too.
//!
//! Every put is reliable (TCP), blocks rather than drops when the link is congested, and is
//! `express` (not held back to be batched with others), at the real-time priority.

use crate::session::{cmd_key, STATE_KEY};
use crate::wire::{self, Batch};
use iceoryx2::prelude::*;
use runtime::msg::{Pose, FLAG_EPISODE_END, FLAG_STOP};
use runtime::transport::{self as ipc, Capacity, Namespace, ServiceNames};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// What a relay counted (bytes and messages each way).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RelayStats {
    /// States sent (world host) or received (robot host).
    pub states: u64,
    /// Their bytes.
    pub state_bytes: u64,
    /// Command batches received (world host) or sent (robot host).
    pub batches: u64,
    /// Their bytes.
    pub batch_bytes: u64,
    /// Commands in them.
    pub commands: u64,
    /// Messages refused as malformed, or commands for a robot of another host.
    pub refused: u64,
    /// Ticks whose batch went out at the deadline, without every local robot's command.
    pub partial_batches: u64,
    /// CPU time of the relay's thread (world host: its state thread), seconds.
    pub cpu_s: f64,
    /// CPU time of the world host's command thread, seconds.
    pub cpu_commands_s: f64,
}

/// CPU time of the calling thread, seconds.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes only into `ts`.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Starts a thread that reports whether its set-up worked before it goes on; returns its
/// handle once it did.
fn start_thread(name: &str, body: impl FnOnce(mpsc::Sender<Result<(), String>>) + Send + 'static) -> Result<JoinHandle<()>, String> {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::Builder::new().name(name.into()).spawn(move || body(tx)).map_err(|e| format!("cannot start {name}: {e}"))?;
    match rx.recv_timeout(Duration::from_secs(120)) {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(e)
        }
        Err(_) => Err(format!("{name} did not start")),
    }
}

/// The world host's relay: its two threads.
pub struct WorldRelay {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// What it counted so far.
    pub stats: Arc<Mutex<RelayStats>>,
}

/// What the world host's relay needs to know of the run.
#[derive(Debug, Clone)]
pub struct WorldSide {
    /// The run's namespace on this host.
    pub tag: String,
    /// The run's service prefix.
    pub prefix: String,
    /// Robots of the run.
    pub robots: usize,
    /// Arenas per tick.
    pub arenas: usize,
    /// Where each robot runs (`Some(k)`: robot host k).
    pub placement: Vec<Option<usize>>,
    /// The robot hosts' names.
    pub hosts: Vec<String>,
}

impl WorldRelay {
    /// Opens the world's services (they exist: the world wrote `world.ready`) and starts both
    /// threads.
    pub fn start(session: &zenoh::Session, side: WorldSide) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(RelayStats::default()));
        let mut threads = vec![];
        {
            let (session, side, stop, stats) = (session.clone(), side.clone(), stop.clone(), stats.clone());
            threads.push(start_thread("relay-state", move |ready| states_out(session, side, stop, stats, ready))?);
        }
        {
            let (session, stop2, stats2) = (session.clone(), stop.clone(), stats.clone());
            match start_thread("relay-commands", move |ready| commands_in(session, side, stop2, stats2, ready)) {
                Ok(h) => threads.push(h),
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    for t in threads {
                        let _ = t.join();
                    }
                    return Err(e);
                }
            }
        }
        Ok(Self { stop, threads, stats })
    }

    /// Stops both threads; what they counted.
    pub fn stop(self) -> RelayStats {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads {
            let _ = t.join();
        }
        let s = self.stats.lock().map(|s| s.clone()).unwrap_or_default();
        s
    }
}

/// The world's states, each put once for every robot host.
fn states_out(
    session: zenoh::Session,
    side: WorldSide,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<RelayStats>>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let set_up = || -> Result<_, String> {
        let ns = Namespace::new(&side.tag).map_err(|e| e.to_string())?;
        let node = ns.node("relay-state").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(side.prefix.clone());
        let ports = ipc::world_relay_state_ports(&node, &names, Duration::from_secs(10)).map_err(|e| e.to_string())?;
        let publisher = session
            .declare_publisher(STATE_KEY)
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| format!("cannot declare the state publisher: {e}"))?;
        Ok((node, ports, publisher))
    };
    let (node, ports, publisher) = match set_up() {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let cpu0 = thread_cpu_s();
    let mut buf: Vec<u8> = vec![];
    let mut local = RelayStats::default();
    let mut poses: Vec<Pose> = vec![];
    while !stop.load(Ordering::Relaxed) {
        if ports.state_ev.timed_wait(|_| {}, Duration::from_millis(100)).is_err() {
            break;
        }
        while let Ok(Some(sample)) = ports.state.receive() {
            poses.clear();
            poses.extend_from_slice(sample.payload());
            let h = *sample.user_header();
            drop(sample);
            wire::encode_state(&mut buf, &h, &poses);
            if let Err(e) = publisher.put(buf.clone()).wait() {
                tracing::warn!("relay: cannot send a state: {e}");
            }
            local.states += 1;
            local.state_bytes += buf.len() as u64;
        }
        if let Ok(mut s) = stats.lock() {
            s.states = local.states;
            s.state_bytes = local.state_bytes;
            s.cpu_s = thread_cpu_s() - cpu0;
        }
    }
    drop(ports);
    drop(node);
}

/// The robot hosts' command batches, each command into the world's `cmd/<id>`.
fn commands_in(
    session: zenoh::Session,
    side: WorldSide,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<RelayStats>>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let remote: Vec<usize> = (0..side.robots).filter(|&r| side.placement.get(r).copied().flatten().is_some()).collect();
    let set_up = || -> Result<_, String> {
        let ns = Namespace::new(&side.tag).map_err(|e| e.to_string())?;
        let node = ns.node("relay-commands").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(side.prefix.clone());
        let ports = ipc::world_relay_command_ports(&node, &names, side.robots, &remote, side.arenas, Duration::from_secs(10))
            .map_err(|e| e.to_string())?;
        let sub = session.declare_subscriber("swarm/cmd/*").wait().map_err(|e| format!("cannot subscribe to the command batches: {e}"))?;
        Ok((node, ports, sub))
    };
    let (node, ports, sub) = match set_up() {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let cpu0 = thread_cpu_s();
    let arenas = side.arenas.clamp(1, runtime::msg::MAX_ARENAS);
    let mut local = RelayStats::default();
    while !stop.load(Ordering::Relaxed) {
        let sample = match sub.recv_timeout(Duration::from_millis(100)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(_) => break,
        };
        let from = sample.key_expr().as_str().strip_prefix("swarm/cmd/").and_then(|h| side.hosts.iter().position(|n| n == h));
        let Some(from) = from else {
            local.refused += 1;
            continue;
        };
        let bytes = sample.payload().to_bytes();
        local.batches += 1;
        local.batch_bytes += bytes.len() as u64;
        let mut refused = 0;
        let mut delivered = 0;
        let decoded = wire::decode_batch(&bytes, |h, cmds| {
            let r = h.robot as usize;
            // a host speaks for its own robots only
            let Some(p) = ports.cmd.get(r).and_then(|p| p.as_ref()).filter(|_| side.placement.get(r) == Some(&Some(from))) else {
                refused += 1;
                return;
            };
            let n = cmds.len().min(arenas);
            if n == 0 {
                refused += 1;
                return;
            }
            let sent = p.loan_slice_uninit(n).map_err(|e| format!("{e:?}")).and_then(|mut s| {
                *s.user_header_mut() = *h;
                s.write_from_fn(|a| cmds[a]).send().map_err(|e| format!("{e:?}"))
            });
            match sent {
                Ok(_) => {
                    let _ = ports.cmd_ev.notify_with_custom_event_id(EventId::new(r));
                    delivered += 1;
                }
                Err(e) => tracing::warn!("relay: cannot write robot {r}'s command: {e}"),
            }
        });
        if let Err(e) = decoded {
            tracing::warn!("relay: {e} from host {}", side.hosts[from]);
            refused += 1;
        }
        local.refused += refused;
        local.commands += delivered;
        if let Ok(mut s) = stats.lock() {
            s.batches = local.batches;
            s.batch_bytes = local.batch_bytes;
            s.commands = local.commands;
            s.refused = local.refused;
            s.cpu_commands_s = thread_cpu_s() - cpu0;
        }
    }
    drop(ports);
    drop(node);
}

/// What a robot host's relay needs to know of the run.
#[derive(Debug, Clone)]
pub struct HostSide {
    /// This host's name.
    pub host: String,
    /// The run's namespace on this host.
    pub tag: String,
    /// The run's service prefix.
    pub prefix: String,
    /// The run's capacities (all its robots).
    pub cap: Capacity,
    /// The robots on this host.
    pub robots: Vec<usize>,
    /// How long to wait for the local robots' commands.
    pub batch_deadline: Duration,
}

/// A robot host's relay: its thread.
pub struct HostRelay {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// What it counted so far.
    pub stats: Arc<Mutex<RelayStats>>,
}

impl HostRelay {
    /// Creates the run's services on this host and starts relaying.
    pub fn start(session: &zenoh::Session, side: HostSide) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(RelayStats::default()));
        let (s2, stop2, stats2) = (session.clone(), stop.clone(), stats.clone());
        let thread = start_thread("relay", move |ready| host_loop(s2, side, stop2, stats2, ready))?;
        Ok(Self { stop, thread: Some(thread), stats })
    }

    /// Stops it; what it counted.
    pub fn stop(mut self) -> RelayStats {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let s = self.stats.lock().map(|s| s.clone()).unwrap_or_default();
        s
    }
}

/// The robot host's relay loop.
fn host_loop(
    session: zenoh::Session,
    side: HostSide,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<RelayStats>>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let set_up = || -> Result<_, String> {
        let ns = Namespace::new(&side.tag).map_err(|e| e.to_string())?;
        let node = ns.node("relay").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(side.prefix.clone());
        let ports = ipc::host_relay_ports(&node, &names, side.cap, &side.robots).map_err(|e| e.to_string())?;
        let states = session.declare_subscriber(STATE_KEY).wait().map_err(|e| format!("cannot subscribe to the states: {e}"))?;
        let publisher = session
            .declare_publisher(cmd_key(&side.host))
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| format!("cannot declare the command publisher: {e}"))?;
        Ok((node, ports, states, publisher))
    };
    let (node, ports, states, publisher) = match set_up() {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let cpu0 = thread_cpu_s();
    let total = side.cap.robots;
    // robot id -> index in ports.cmd
    let mut slot: Vec<Option<usize>> = vec![None; total];
    for (k, (r, _)) in ports.cmd.iter().enumerate() {
        if let Some(s) = slot.get_mut(*r) {
            *s = Some(k);
        }
    }
    let mut c = Collector { ports: &ports, slot, answered: vec![false; ports.cmd.len()], ids: vec![], batch: Batch::new() };
    let mut local = RelayStats::default();
    let mut last_scan = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let sample = match states.recv_timeout(Duration::from_millis(20)) {
            Ok(s) => s,
            Err(_) => break,
        };
        let Some(sample) = sample else {
            // between ticks: greetings, late commands
            let all = last_scan.elapsed() >= Duration::from_millis(200);
            if all {
                last_scan = Instant::now();
            }
            c.batch.clear();
            c.drain_ready(all, None);
            c.send(&publisher, &mut local);
            continue;
        };
        let bytes = sample.payload().to_bytes();
        let (h, n) = match wire::decode_state_header(&bytes, side.cap.poses.max(1)) {
            Ok(v) => v,
            Err(e) => {
                tracing::warn!("relay: {e}");
                local.refused += 1;
                continue;
            }
        };
        local.states += 1;
        local.state_bytes += bytes.len() as u64;
        let published = ports.state.loan_slice_uninit(n.max(1)).map_err(|e| format!("{e:?}")).and_then(|mut s| {
            *s.user_header_mut() = h;
            s.write_from_fn(|i| if i < n { wire::state_pose(&bytes, i) } else { Pose::default() }).send().map_err(|e| format!("{e:?}"))
        });
        if let Err(e) = published {
            tracing::warn!("relay: cannot publish the state of tick {}: {e}", h.tick);
            continue;
        }
        // the state is in place before any robot wakes
        let _ = ports.state_ev.notify();
        if h.flags & (FLAG_EPISODE_END | FLAG_STOP) == 0 {
            let partial = !c.collect(h.tick, Instant::now() + side.batch_deadline);
            local.partial_batches += u64::from(partial);
            c.send(&publisher, &mut local);
        }
        if let Ok(mut s) = stats.lock() {
            *s = local.clone();
            s.cpu_s = thread_cpu_s() - cpu0;
        }
    }
    if let Ok(mut s) = stats.lock() {
        *s = local.clone();
        s.cpu_s = thread_cpu_s() - cpu0;
    }
    drop(c);
    drop(ports);
    drop(node);
}

/// Collects the local robots' commands into a batch.
struct Collector<'a> {
    ports: &'a ipc::HostRelayPorts,
    slot: Vec<Option<usize>>,
    answered: Vec<bool>,
    ids: Vec<usize>,
    batch: Batch,
}

impl Collector<'_> {
    /// Takes what waits in the subscribers of the robots whose event fired (all of them with
    /// `all`) into the batch; marks those that answered `tick`.
    fn drain_ready(&mut self, all: bool, tick: Option<u64>) -> usize {
        let mut newly = 0;
        if !all {
            self.ids.clear();
            let ids = &mut self.ids;
            let _ = self.ports.cmd_ev.try_wait(|e| ids.push(e.id.as_value()));
        }
        let ks: Vec<usize> = if all {
            (0..self.ports.cmd.len()).collect()
        } else {
            self.ids.iter().filter_map(|&r| self.slot.get(r).copied().flatten()).collect()
        };
        for k in ks {
            while let Ok(Some(s)) = self.ports.cmd[k].1.receive() {
                let h = *s.user_header();
                self.batch.push(&h, s.payload());
                if tick == Some(h.tick) && !self.answered[k] {
                    self.answered[k] = true;
                    newly += 1;
                }
            }
        }
        newly
    }

    /// Collects until every local robot answered `tick` or `until`; true when all did.
    fn collect(&mut self, tick: u64, until: Instant) -> bool {
        self.batch.clear();
        self.answered.iter_mut().for_each(|a| *a = false);
        let mut missing = self.answered.len();
        loop {
            if missing == 0 {
                return true;
            }
            let now = Instant::now();
            if now >= until {
                return false;
            }
            self.ids.clear();
            let ids = &mut self.ids;
            let timeout = (until - now).min(Duration::from_millis(100));
            let waited = Instant::now();
            if self.ports.cmd_ev.timed_wait(|e| ids.push(e.id.as_value()), timeout).is_err() {
                return false;
            }
            let all = self.ids.is_empty() && waited.elapsed() >= timeout;
            let ks: Vec<usize> = if all {
                (0..self.ports.cmd.len()).collect()
            } else {
                self.ids.iter().filter_map(|&r| self.slot.get(r).copied().flatten()).collect()
            };
            for k in ks {
                while let Ok(Some(s)) = self.ports.cmd[k].1.receive() {
                    let h = *s.user_header();
                    self.batch.push(&h, s.payload());
                    if h.tick == tick && !self.answered[k] {
                        self.answered[k] = true;
                        missing -= 1;
                    }
                }
            }
        }
    }

    /// Sends the batch, when it holds a command.
    fn send(&mut self, publisher: &zenoh::pubsub::Publisher<'_>, stats: &mut RelayStats) {
        if self.batch.is_empty() {
            return;
        }
        match publisher.put(self.batch.bytes().to_vec()).wait() {
            Ok(()) => {
                stats.batches += 1;
                stats.batch_bytes += self.batch.bytes().len() as u64;
                stats.commands += self.batch.len() as u64;
            }
            Err(e) => tracing::warn!("relay: cannot send the command batch: {e}"),
        }
        self.batch.clear();
    }
}
