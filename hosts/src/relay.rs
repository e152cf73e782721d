//! The relays: one zenoh message per tick per direction per host.
//!
//! On the world's host ([`WorldRelay`]) one thread is a subscriber of `state` like any robot
//! and puts each state once on [`STATE_KEY`], which zenoh delivers to every robot host. The
//! robot hosts' command batches are written by zenoh's receiving thread itself (a subscriber
//! callback) into the world's `cmd/<id>` services, which then notifies `cmd_ev` with each
//! robot's id, as the robot would have: no thread of ours is woken between zenoh and the world.
//!
//! On a robot host ([`HostRelay`]) the relay has created the run's `state`, `state_ev`,
//! `cmd/<id>` and `cmd_ev` services as the world does on its host. Zenoh's receiving thread
//! publishes each state that comes into the local `state`, notes the tick and wakes the robots;
//! the relay's own thread, woken by the robots' commands, collects them until every local robot
//! answered the tick (or the batch deadline passed) and sends them as one batch. Before the first state and between ticks it
//! forwards what comes (the robots' greetings, late commands) in batches too.
//!
//! The ports written from zenoh's threads are of the service type [`SvcSync`] (their shared
//! state behind a mutex), the same services as everyone else's.
//!
//! Every put is reliable (TCP), blocks rather than drops when the link is congested, and is
//! `express` (not held back to be batched with others), at the real-time priority. Nothing
//! is put from inside a zenoh callback (a blocking put there waits on zenoh's own threads).

use crate::learning::{world_learning, HostLearning, Training};
use crate::session::{self, cmd_key, STATE_KEY};
use crate::wire::{self, Batch};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use runtime::msg::{Pose, FLAG_EPISODE_END, FLAG_STOP, HELLO_TICK};
use runtime::transport::{self as ipc, Capacity, Namespace, ServiceNames, SvcSync};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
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
    /// Ticks answered by a batch (robot host; the other batches carry greetings and late
    /// commands, or the first parts of a tick too big for one message).
    #[serde(default)]
    pub tick_batches: u64,
    /// Commands that answered a tick, in whatever parts they went.
    #[serde(default)]
    pub tick_commands: u64,
    /// CPU time of the relay's work, seconds: its threads and its callbacks on zenoh's
    /// threads (not zenoh's own work).
    pub cpu_s: f64,
    /// Training: leaders' transitions samples passed on (sent by a robot host, delivered to the
    /// learner on the world's host).
    #[serde(default)]
    pub transition_samples: u64,
    /// Training: new weights passed on (sent on the world's host, published on a robot host).
    #[serde(default)]
    pub weights: u64,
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

/// Tells [`start_thread`] how a thread's set-up went; what it made, or None when the thread
/// is to end.
pub(crate) fn set_up_done<T>(ready: &mpsc::Sender<Result<(), String>>, set_up: Result<T, String>) -> Option<T> {
    let _ = ready.send(set_up.as_ref().map(|_| ()).map_err(|e| e.clone()));
    set_up.ok()
}

/// The world host's relay: its threads (states out, batches in, and in training the learner's side).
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
    /// The run's training, when leaders run on robot hosts.
    pub training: Option<Training>,
}

impl WorldRelay {
    /// Opens the world's services (they exist: the world wrote `world.ready`) and starts both
    /// threads.
    pub fn start(session: &zenoh::Session, side: WorldSide) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(RelayStats::default()));
        let mut threads = vec![];
        let started = (|| -> Result<(), String> {
            let (s1, side1, stop1, stats1) = (session.clone(), side.clone(), stop.clone(), stats.clone());
            threads.push(start_thread("relay-state", move |ready| states_out(s1, side1, stop1, stats1, ready))?);
            let (s2, side2, stop2, stats2) = (session.clone(), side.clone(), stop.clone(), stats.clone());
            threads.push(start_thread("relay-commands", move |ready| commands_in(s2, side2, stop2, stats2, ready))?);
            if let Some(t) = side.training {
                let (s3, side3, stop3, stats3) = (session.clone(), side.clone(), stop.clone(), stats.clone());
                threads.push(start_thread("relay-learning", move |ready| world_learning(s3, side3, t, stop3, stats3, ready))?);
            }
            Ok(())
        })();
        if let Err(e) = started {
            stop.store(true, Ordering::Relaxed);
            for t in threads {
                let _ = t.join();
            }
            return Err(e);
        }
        Ok(Self { stop, threads, stats })
    }

    /// Stops its threads; what they counted.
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
        let publisher = session::tick_publisher(&session, STATE_KEY.into())?;
        Ok((node, ports, publisher))
    };
    let Some((node, ports, publisher)) = set_up_done(&ready, set_up()) else { return };
    let mut cpu0 = thread_cpu_s();
    let mut local = RelayStats::default();
    while !stop.load(Ordering::Relaxed) {
        if ports.state_ev.timed_wait(|_| {}, Duration::from_millis(100)).is_err() {
            break;
        }
        while let Ok(Some(sample)) = ports.state.receive() {
            // encoded straight from shared memory, which is given back before the put
            let mut buf = vec![];
            wire::encode_state(&mut buf, sample.user_header(), sample.payload());
            drop(sample);
            local.states += 1;
            local.state_bytes += buf.len() as u64;
            if let Err(e) = publisher.put(buf).wait() {
                tracing::warn!("relay: cannot send a state: {e}");
            }
        }
        if let Ok(mut s) = stats.lock() {
            s.states = local.states;
            s.state_bytes = local.state_bytes;
            let now = thread_cpu_s();
            s.cpu_s += now - cpu0;
            cpu0 = now;
        }
    }
    drop(ports);
    drop(node);
}

/// What the world host's command callback holds.
struct CommandsIn {
    ports: ipc::WorldRelayCommandPorts<SvcSync>,
    side: WorldSide,
    arenas: usize,
    /// The robots whose command of the batch is written.
    delivered: Vec<usize>,
    stats: Arc<Mutex<RelayStats>>,
}

impl CommandsIn {
    /// Writes the commands of one batch into the world's services, then wakes the world.
    fn deliver(&mut self, sample: &zenoh::sample::Sample) {
        let cpu0 = thread_cpu_s();
        let from = sample.key_expr().as_str().strip_prefix("swarm/cmd/").and_then(|h| self.side.hosts.iter().position(|n| n == h));
        let bytes = sample.payload().to_bytes();
        let mut refused = 0;
        self.delivered.clear();
        if let Some(from) = from {
            let (ports, side, arenas, delivered) = (&self.ports, &self.side, self.arenas, &mut self.delivered);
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
                    Ok(_) => delivered.push(r),
                    Err(e) => tracing::warn!("relay: cannot write robot {r}'s command: {e}"),
                }
            });
            if let Err(e) = decoded {
                tracing::warn!("relay: {e} from host {}", side.hosts[from]);
                refused += 1;
            }
            // every command of the batch is in place before the world is woken: it wakes once
            // and finds them all, rather than once per command while the next is being written
            for &r in &self.delivered {
                let _ = self.ports.cmd_ev.notify_with_custom_event_id(EventId::new(r));
            }
        } else {
            refused += 1;
        }
        if let Ok(mut s) = self.stats.lock() {
            if from.is_some() {
                s.batches += 1;
                s.batch_bytes += bytes.len() as u64;
            }
            s.commands += self.delivered.len() as u64;
            s.refused += refused;
            s.cpu_s += thread_cpu_s() - cpu0;
        }
    }
}

/// The robot hosts' command batches, each command into the world's `cmd/<id>`, written by
/// zenoh's receiving thread; this thread holds the subscription until the relay stops.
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
        let node = ns.node_of::<SvcSync>("relay-commands").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(side.prefix.clone());
        let ports = ipc::world_relay_command_ports(&node, &names, side.robots, &remote, side.arenas, Duration::from_secs(10))
            .map_err(|e| e.to_string())?;
        let arenas = side.arenas.clamp(1, runtime::msg::MAX_ARENAS);
        let handler = Arc::new(Mutex::new(Some(CommandsIn { ports, side: side.clone(), arenas, delivered: vec![], stats: stats.clone() })));
        let h2 = handler.clone();
        let sub = session
            .declare_subscriber("swarm/cmd/*")
            .callback(move |sample| {
                if let Ok(mut h) = h2.lock() {
                    if let Some(h) = h.as_mut() {
                        h.deliver(&sample);
                    }
                }
            })
            .wait()
            .map_err(|e| format!("cannot subscribe to the command batches: {e}"))?;
        Ok((node, sub, handler))
    };
    let Some((node, sub, handler)) = set_up_done(&ready, set_up()) else { return };
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = sub.undeclare().wait();
    // a callback still running holds the lock: taking the ports waits for it, and one called
    // later finds none; the ports go before the node
    drop(handler.lock().map(|mut h| h.take()));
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
    /// The run's training, when leaders run here.
    pub training: Option<Training>,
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

/// A tick's state as it came to a robot host.
#[derive(Debug, Clone, Copy)]
struct TickStart {
    /// The how-manieth state this host received: a new one is a new tick whatever its number.
    seq: u64,
    tick: u64,
    /// Not an episode's end or the stop: the robots answer it.
    answered: bool,
    at: Instant,
}

/// What a robot host's state callback holds.
struct StatesIn {
    state: ipc::StatePublisher<SvcSync>,
    state_ev: Notifier<SvcSync>,
    max_poses: usize,
    tick: Arc<Mutex<Option<TickStart>>>,
    seq: u64,
    stats: Arc<Mutex<RelayStats>>,
}

impl StatesIn {
    /// Publishes one state into the host's `state`, notes its tick for the relay's thread, then
    /// wakes the robots.
    fn publish(&mut self, sample: &zenoh::sample::Sample) {
        let cpu0 = thread_cpu_s();
        let bytes = sample.payload().to_bytes();
        let mut refused = 0;
        let mut received = 0;
        match wire::decode_state_header(&bytes, self.max_poses) {
            Err(e) => {
                tracing::warn!("relay: {e}");
                refused = 1;
            }
            Ok((h, n)) => {
                let (seq, tick) = (&mut self.seq, &self.tick);
                let published = self.state.loan_slice_uninit(n.max(1)).map_err(|e| format!("{e:?}")).and_then(|mut s| {
                    *s.user_header_mut() = h;
                    let s = s.write_from_fn(|i| if i < n { wire::state_pose(&bytes, i) } else { Pose::default() });
                    // the tick is known before any robot can see the state, even one awake already
                    *seq += 1;
                    let answered = h.flags & (FLAG_EPISODE_END | FLAG_STOP) == 0;
                    if let Ok(mut t) = tick.lock() {
                        *t = Some(TickStart { seq: *seq, tick: h.tick, answered, at: Instant::now() });
                    }
                    s.send().map_err(|e| format!("{e:?}"))
                });
                match published {
                    Err(e) => tracing::warn!("relay: cannot publish the state of tick {}: {e}", h.tick),
                    Ok(_) => {
                        received = bytes.len() as u64;
                        let _ = self.state_ev.notify();
                    }
                }
            }
        }
        if let Ok(mut s) = self.stats.lock() {
            s.states += u64::from(received > 0);
            s.state_bytes += received;
            s.refused += refused;
            s.cpu_s += thread_cpu_s() - cpu0;
        }
    }
}

/// The robot host's relay loop: its thread collects the local robots' commands.
fn host_loop(
    session: zenoh::Session,
    side: HostSide,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<RelayStats>>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let tick: Arc<Mutex<Option<TickStart>>> = Arc::new(Mutex::new(None));
    let set_up = || -> Result<_, String> {
        let ns = Namespace::new(&side.tag).map_err(|e| e.to_string())?;
        let node = ns.node_of::<SvcSync>("relay").map_err(|e| e.to_string())?;
        let names = ServiceNames::new(side.prefix.clone());
        let ports = ipc::host_relay_ports(&node, &names, side.cap, &side.robots).map_err(|e| e.to_string())?;
        let publisher = session::tick_publisher(&session, cmd_key(&side.host))?;
        let ipc::HostRelayPorts { state, state_ev, cmd, cmd_ev } = ports;
        let handler = Arc::new(Mutex::new(Some(StatesIn {
            state,
            state_ev,
            max_poses: side.cap.poses.max(1),
            tick: tick.clone(),
            seq: 0,
            stats: stats.clone(),
        })));
        let h2 = handler.clone();
        let states = session
            .declare_subscriber(STATE_KEY)
            .callback(move |sample| {
                if let Ok(mut h) = h2.lock() {
                    if let Some(h) = h.as_mut() {
                        h.publish(&sample);
                    }
                }
            })
            .wait()
            .map_err(|e| format!("cannot subscribe to the states: {e}"))?;
        let learning = match side.training {
            Some(t) => Some(HostLearning::start(&session, &ns, &side.prefix, &side.host, t)?),
            None => None,
        };
        Ok((node, cmd, cmd_ev, states, handler, publisher, learning))
    };
    let Some((node, cmd, cmd_ev, states, handler, publisher, mut learning)) = set_up_done(&ready, set_up()) else { return };
    let limit = if session::low_latency() { session::LOW_LATENCY_MAX_MESSAGE } else { usize::MAX };
    let mut c = Collector::new(&cmd, side.cap.robots, limit);
    let mut cpu0 = thread_cpu_s();
    let mut last_scan = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let timeout =
            c.until.map_or(Duration::from_millis(20), |u| u.saturating_duration_since(Instant::now()).min(Duration::from_millis(100)));
        c.ids.clear();
        let ids = &mut c.ids;
        if cmd_ev.timed_wait(|e| ids.push(e.id.as_value()), timeout).is_err() {
            break;
        }
        // an event lost is caught by a look at every subscriber now and then
        let all = c.ids.is_empty() && last_scan.elapsed() >= Duration::from_millis(200);
        if all {
            last_scan = Instant::now();
        }
        c.drain(all, &publisher, &stats);
        // a tick's first command (or, when none comes, the timeout) shows that it began; read
        // after the drain, so that no command drained is of a tick not yet seen
        if let Some(t) = tick.lock().ok().and_then(|t| *t) {
            c.begin(t, side.batch_deadline, &publisher, &stats);
        }
        c.finish(&publisher, &stats);
        if let Some(l) = learning.as_mut() {
            l.pump(&stats);
        }
        if let Ok(mut s) = stats.lock() {
            let now = thread_cpu_s();
            s.cpu_s += now - cpu0;
            cpu0 = now;
        }
    }
    let _ = states.undeclare().wait();
    // as on the world's host: the callback's ports go (after any call still running) before the node
    drop(handler.lock().map(|mut h| h.take()));
    drop(learning);
    drop(c);
    drop(cmd_ev);
    drop(cmd);
    drop(node);
}

/// Collects the local robots' commands into a batch.
struct Collector<'a> {
    cmd: &'a [(usize, ipc::CommandSubscriber<SvcSync>)],
    /// Robot id -> index in `cmd`.
    slot: Vec<Option<usize>>,
    /// The tick of each robot's last command.
    last: Vec<Option<u64>>,
    /// The most bytes a batch may have.
    limit: usize,
    /// The last state seen (`TickStart::seq`), the tick being collected and its deadline.
    seq: u64,
    tick: Option<u64>,
    until: Option<Instant>,
    ids: Vec<usize>,
    batch: Batch,
}

impl<'a> Collector<'a> {
    fn new(cmd: &'a [(usize, ipc::CommandSubscriber<SvcSync>)], robots: usize, limit: usize) -> Self {
        let mut slot: Vec<Option<usize>> = vec![None; robots];
        for (k, (r, _)) in cmd.iter().enumerate() {
            if let Some(s) = slot.get_mut(*r) {
                *s = Some(k);
            }
        }
        Collector { cmd, slot, last: vec![None; cmd.len()], limit, seq: 0, tick: None, until: None, ids: vec![], batch: Batch::new() }
    }

    /// A new tick came: what is left of the last one goes (short), then its commands are awaited.
    fn begin(&mut self, t: TickStart, deadline: Duration, publisher: &zenoh::pubsub::Publisher<'_>, stats: &Mutex<RelayStats>) {
        if t.seq == self.seq {
            return;
        }
        self.seq = t.seq;
        if self.until.is_some() {
            self.send(publisher, stats, true);
        }
        if !t.answered {
            return;
        }
        self.tick = Some(t.tick);
        self.until = Some(t.at + deadline);
    }

    /// Takes what waits in the subscribers of the robots whose event fired (all of them with
    /// `all`) into the batch, noting each robot's last tick.
    fn drain(&mut self, all: bool, publisher: &zenoh::pubsub::Publisher<'_>, stats: &Mutex<RelayStats>) {
        let ks: Vec<usize> = if all {
            (0..self.cmd.len()).collect()
        } else {
            self.ids.iter().filter_map(|&r| self.slot.get(r).copied().flatten()).collect()
        };
        for k in ks {
            while let Ok(Some(s)) = self.cmd[k].1.receive() {
                let h = *s.user_header();
                // a batch never grows past one message of the transport: what is there goes first
                if !self.batch.is_empty() && self.batch.bytes().len() + wire::batch_bytes(1, s.payload().len()) > self.limit {
                    let collecting = self.until.is_some();
                    self.put(publisher, stats, collecting, false);
                }
                self.batch.push(&h, s.payload());
                // the greetings carry HELLO_TICK, above every tick
                if h.tick != HELLO_TICK {
                    self.last[k] = Some(h.tick);
                }
            }
        }
    }

    /// Sends the batch when every local robot answered the tick or its deadline passed, or
    /// when no tick is being collected (greetings, late commands).
    fn finish(&mut self, publisher: &zenoh::pubsub::Publisher<'_>, stats: &Mutex<RelayStats>) {
        let all_answered = self.last.iter().all(|&t| t.is_some() && t >= self.tick);
        match self.until {
            Some(_) if all_answered => self.send(publisher, stats, false),
            Some(u) if Instant::now() >= u => self.send(publisher, stats, true),
            Some(_) => {}
            None => self.send(publisher, stats, false),
        }
    }

    /// Sends the batch, when it holds a command; the tick is then done.
    fn send(&mut self, publisher: &zenoh::pubsub::Publisher<'_>, stats: &Mutex<RelayStats>, short: bool) {
        let for_tick = self.until.take().is_some();
        if for_tick && short {
            if let Ok(mut s) = stats.lock() {
                s.partial_batches += 1;
            }
        }
        self.put(publisher, stats, for_tick, for_tick);
    }

    /// Puts the batch on zenoh, when it holds a command (`for_tick`: commands that answer the
    /// tick; `last`: the tick's last part).
    fn put(&mut self, publisher: &zenoh::pubsub::Publisher<'_>, stats: &Mutex<RelayStats>, for_tick: bool, last: bool) {
        if self.batch.is_empty() {
            return;
        }
        let sent = publisher.put(self.batch.bytes().to_vec()).wait();
        if let Ok(mut s) = stats.lock() {
            match sent {
                Ok(()) => {
                    s.batches += 1;
                    s.batch_bytes += self.batch.bytes().len() as u64;
                    s.commands += self.batch.len() as u64;
                    s.tick_batches += u64::from(for_tick && last);
                    s.tick_commands += if for_tick { self.batch.len() as u64 } else { 0 };
                }
                Err(e) => tracing::warn!("relay: cannot send the command batch: {e}"),
            }
        }
        self.batch.clear();
    }
}
