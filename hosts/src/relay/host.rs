//! A robot host's relay: each state that comes published into the host's `state`, the local
//! robots' commands collected into one batch a tick ([`super::collector`]), and in training the
//! learner's services for the local leaders.

use super::collector::{Collector, Commands, TickStart};
use super::{set_up_done, start_thread, thread_cpu_s, RelayStats};
use crate::learning::{HostLearning, Training};
use crate::session::{self, cmd_key, STATE_KEY};
use crate::wire;
use iceoryx2::port::notifier::Notifier;
use runtime::msg::{Pose, FLAG_EPISODE_END, FLAG_STOP};
use runtime::transport::{self as ipc, Capacity, Namespace, ServiceNames, SvcSync};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use zenoh::Wait;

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

/// The local robots' command subscribers, as the collector takes them.
struct Subscribers<'a>(&'a [(usize, ipc::CommandSubscriber<SvcSync>)]);

impl Commands for Subscribers<'_> {
    fn ids(&self) -> Vec<usize> {
        self.0.iter().map(|(r, _)| *r).collect()
    }
    fn take(&mut self, k: usize, each: &mut dyn FnMut(&runtime::msg::CommandHeader, &[runtime::msg::ArenaCommand])) {
        while let Ok(Some(s)) = self.0[k].1.receive() {
            each(s.user_header(), s.payload());
        }
    }
}

/// What a robot host's state callback holds.
struct StatesIn {
    state: ipc::StatePublisher<SvcSync>,
    state_ev: Notifier<SvcSync>,
    max_poses: usize,
    tick: Arc<Mutex<Option<TickStart>>>,
    seq: u64,
    /// The last state published: the same again is the world's host asking for this host's
    /// answer (it did not come), not a new tick.
    last: Option<runtime::msg::StateHeader>,
    /// The tick whose answer the world's host asked for again, for the relay's thread.
    again: Arc<Mutex<Option<u64>>>,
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
            Ok((h, _)) if self.last == Some(h) => {
                tracing::debug!("relay: the state of tick {} again", h.tick);
                if let Ok(mut a) = self.again.lock() {
                    *a = Some(h.tick);
                }
            }
            Ok((h, n)) => {
                let (seq, tick) = (&mut self.seq, &self.tick);
                let published = self.state.loan_slice_uninit(n.max(1)).map_err(|e| format!("{e:?}")).and_then(|mut s| {
                    *s.user_header_mut() = h;
                    let s = s.write_from_fn(|i| if i < n { wire::state_pose(&bytes, i) } else { Pose::default() });
                    // the tick is known before any robot can see the state, even one awake already
                    *seq += 1;
                    let answered = h.flags & (FLAG_EPISODE_END | FLAG_STOP) == 0;
                    tracing::trace!("relay: state {} of tick {} (flags {:#x}) in", *seq, h.tick, h.flags);
                    if let Ok(mut t) = tick.lock() {
                        *t = Some(TickStart { seq: *seq, tick: h.tick, answered, at: Instant::now() });
                    }
                    s.send().map_err(|e| format!("{e:?}"))
                });
                match published {
                    Err(e) => tracing::warn!("relay: cannot publish the state of tick {}: {e}", h.tick),
                    Ok(_) => {
                        // (a state that could not be published is not one seen: its repeat is)
                        self.last = Some(h);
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
    let again: Arc<Mutex<Option<u64>>> = Arc::new(Mutex::new(None));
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
            last: None,
            again: again.clone(),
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
    let mut c = Collector::new(Subscribers(&cmd), publisher, side.cap.robots, limit);
    let mut ids: Vec<usize> = vec![];
    let mut cpu0 = thread_cpu_s();
    let mut last_scan = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let timeout =
            c.until().map_or(Duration::from_millis(20), |u| u.saturating_duration_since(Instant::now()).min(Duration::from_millis(100)));
        ids.clear();
        if cmd_ev.timed_wait(|e| ids.push(e.id.as_value()), timeout).is_err() {
            break;
        }
        // an event lost is caught by a look at every subscriber now and then
        let all = ids.is_empty() && last_scan.elapsed() >= Duration::from_millis(200);
        if all {
            last_scan = Instant::now();
        }
        c.drain(all, &ids, &stats);
        // a tick's first command (or, when none comes, the timeout) shows that it began; read
        // after the drain, so that no command drained is of a tick not yet seen
        if let Some(t) = tick.lock().ok().and_then(|t| *t) {
            c.begin(t, side.batch_deadline, &stats);
        }
        c.finish(Instant::now(), &stats);
        if let Some(t) = again.lock().ok().and_then(|mut a| a.take()) {
            c.resend(t, &stats);
        }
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
