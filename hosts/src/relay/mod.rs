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

mod collector;
mod host;
mod world;

pub use host::{HostRelay, HostSide};
pub use world::{WorldRelay, WorldSide};

use serde::{Deserialize, Serialize};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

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
    /// Sent again: states whose answer was late (world host), batches of a state that came
    /// again (robot host): what a link closed and opened again had lost on the way.
    #[serde(default)]
    pub resent: u64,
    /// Commands that came a second time (world host), not passed to the world again.
    #[serde(default)]
    pub duplicates: u64,
}

/// CPU time of the calling thread, seconds.
pub(crate) fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes only into `ts`.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Starts a thread that reports whether its set-up worked before it goes on; returns its
/// handle once it did.
pub(crate) fn start_thread(
    name: &str,
    body: impl FnOnce(mpsc::Sender<Result<(), String>>) + Send + 'static,
) -> Result<JoinHandle<()>, String> {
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
