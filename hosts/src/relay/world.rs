//! The world host's relay: the states out to every robot host, the robot hosts' command batches
//! in, and in training the learner's side of the leaders elsewhere.

use super::{set_up_done, start_thread, thread_cpu_s, RelayStats};
use crate::learning::{world_learning, Training};
use crate::session::{self, STATE_KEY};
use crate::wire;
use iceoryx2::prelude::*;
use runtime::msg::{FLAG_EPISODE_END, FLAG_STOP, HELLO_TICK};
use runtime::transport::{self as ipc, Namespace, ServiceNames, SvcSync};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How long a state waits for every robot host's answer before it is put again: a link that
/// zenoh closed and opened again lost what was on it (its TLS link does so under load), and a
/// lock-step tick would wait for ever. A host whose answer was only slow sends it twice; the
/// second is dropped.
const RESEND: Duration = Duration::from_millis(500);

/// What the world host's relay has seen of the ticks, shared by its two threads.
struct Ticks {
    /// Per robot: its last tick whose command reached the world, plus one (0: none yet).
    delivered: Vec<AtomicU64>,
    /// The newest tick whose state went out, plus one: a command of a later tick (a host that
    /// lies) is the world's to refuse, and moves nothing here.
    sent: AtomicU64,
}

type Delivered = Arc<Ticks>;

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
        let delivered: Delivered =
            Arc::new(Ticks { delivered: (0..side.robots).map(|_| AtomicU64::new(0)).collect(), sent: AtomicU64::new(0) });
        let started = (|| -> Result<(), String> {
            let (s1, side1, stop1, stats1, d1) = (session.clone(), side.clone(), stop.clone(), stats.clone(), delivered.clone());
            threads.push(start_thread("relay-state", move |ready| states_out(s1, side1, stop1, stats1, d1, ready))?);
            let (s2, side2, stop2, stats2, d2) = (session.clone(), side.clone(), stop.clone(), stats.clone(), delivered.clone());
            threads.push(start_thread("relay-commands", move |ready| commands_in(s2, side2, stop2, stats2, d2, ready))?);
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

/// The world's states, each put once for every robot host (again after [`RESEND`] while a
/// robot host's answer to it has not come).
fn states_out(
    session: zenoh::Session,
    side: WorldSide,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<RelayStats>>,
    delivered: Delivered,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let remote: Vec<usize> = (0..side.robots).filter(|&r| side.placement.get(r).copied().flatten().is_some()).collect();
    // the last state the robot hosts answer, until they all did: its tick, bytes, when put
    let mut waiting: Option<(u64, zenoh::bytes::ZBytes, Instant)> = None;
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
            let h = *sample.user_header();
            tracing::trace!("relay: state of tick {} (flags {:#x}) out", h.tick, h.flags);
            drop(sample);
            local.states += 1;
            local.state_bytes += buf.len() as u64;
            let bytes = zenoh::bytes::ZBytes::from(buf);
            let answered = h.flags & (FLAG_EPISODE_END | FLAG_STOP) == 0;
            waiting = (answered && !remote.is_empty()).then(|| (h.tick, bytes.clone(), Instant::now()));
            delivered.sent.fetch_max(h.tick.saturating_add(1), Ordering::Relaxed);
            if let Err(e) = publisher.put(bytes).wait() {
                tracing::warn!("relay: cannot send a state: {e}");
            }
        }
        if let Some((tick, bytes, at)) = &mut waiting {
            if remote.iter().all(|&r| delivered.delivered[r].load(Ordering::Relaxed) > *tick) {
                waiting = None;
            } else if at.elapsed() >= RESEND {
                tracing::debug!("relay: the state of tick {tick} again (a robot host's answer is {:?} late)", at.elapsed());
                local.resent += 1;
                *at = Instant::now();
                if let Err(e) = publisher.put(bytes.clone()).wait() {
                    tracing::warn!("relay: cannot send a state: {e}");
                }
            }
        }
        if let Ok(mut s) = stats.lock() {
            s.states = local.states;
            s.state_bytes = local.state_bytes;
            s.resent = local.resent;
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
    /// Each robot's last tick written, shared with the states' thread.
    ticks: Delivered,
    stats: Arc<Mutex<RelayStats>>,
}

impl CommandsIn {
    /// Writes the commands of one batch into the world's services, then wakes the world.
    fn deliver(&mut self, sample: &zenoh::sample::Sample) {
        let cpu0 = thread_cpu_s();
        let from = sample.key_expr().as_str().strip_prefix("swarm/cmd/").and_then(|h| self.side.hosts.iter().position(|n| n == h));
        let bytes = sample.payload().to_bytes();
        let (mut refused, mut duplicates) = (0, 0);
        self.delivered.clear();
        if let Some(from) = from {
            let (ports, side, arenas, delivered, ticks) = (&self.ports, &self.side, self.arenas, &mut self.delivered, &self.ticks);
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
                // a batch sent again (its state came twice): what the world has, it keeps
                let tick = ticks.delivered.get(r);
                if h.tick != HELLO_TICK && tick.is_some_and(|t| h.tick < t.load(Ordering::Relaxed)) {
                    duplicates += 1;
                    return;
                }
                let sent = p.loan_slice_uninit(n).map_err(|e| format!("{e:?}")).and_then(|mut s| {
                    *s.user_header_mut() = *h;
                    s.write_from_fn(|a| cmds[a]).send().map_err(|e| format!("{e:?}"))
                });
                tracing::trace!("relay: robot {r}'s command of tick {} in from host {}", h.tick, side.hosts[from]);
                match sent {
                    Ok(_) => {
                        delivered.push(r);
                        if let (Some(t), true) = (tick, h.tick < ticks.sent.load(Ordering::Relaxed)) {
                            t.fetch_max(h.tick + 1, Ordering::Relaxed);
                        }
                    }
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
            s.duplicates += duplicates;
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
    ticks: Delivered,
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
        let handler =
            Arc::new(Mutex::new(Some(CommandsIn { ports, side: side.clone(), arenas, delivered: vec![], ticks, stats: stats.clone() })));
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
