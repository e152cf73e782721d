//! The recorder's two threads: the draining thread takes what the run publishes out of shared
//! memory and hands it over in batches (a `Wake` each); the recording thread, at `--priority`
//! ([`set_priority`]), turns them into rerun rows.

use crate::args::{Args, Priority};
use crate::error::RecorderError;
use crate::ports::{Ports, Wake};
use crate::record::{Recorder, FLUSH_AFTER};
use crate::rr;
use crate::stats::{Ending, RecorderStats};
use crate::viewer::open_stream;
use iceoryx2::prelude::*;
use runtime::msg::{FLAG_EPISODE_END, FLAG_STOP};
use runtime::scenario::Scenario;
use runtime::transport::{self as ipc, Svc};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often the draining thread takes what the run published.
pub const POLL: Duration = Duration::from_millis(10);

/// How long after the world's stop a training run's recorder waits for the learner's last
/// progress.
const LEARNER_GRACE: Duration = Duration::from_secs(120);

/// Most bytes of states and commands waiting for the recording thread; beyond it the draining
/// thread drops the states and commands of a hand-over (and counts the states), keeping its
/// metrics, progress and events. The last hand-over is never dropped.
const MAX_BACKLOG_BYTES: usize = 256 << 20;
/// With more states than this waiting, the recording thread draws only the newest frame of each
/// hand-over (and every episode end) to catch up; the metrics of every state are still recorded.
const SKIP_BACKLOG: usize = 1024;
/// The draining thread hands over once this many states are waiting...
const HANDOFF_STATES: usize = 32;
/// ...and at least this often while anything comes in (so the recording thread, and a live
/// viewer, lag little): one hand-over wakes the recording thread once, not once per tick.
const HANDOFF_AFTER: Duration = Duration::from_millis(20);

/// What was handed over and not yet recorded.
#[derive(Default)]
pub(crate) struct Backlog {
    states: AtomicUsize,
    bytes: AtomicUsize,
    /// States dropped because the backlog was full.
    dropped: AtomicU64,
}

/// Hands `wake` over to the recording thread; when the backlog is full and not `force`, its
/// states and commands are dropped (and the states counted).
fn hand_over(backlog: &Backlog, tx: &Sender<Wake>, wake: Wake, force: bool) -> Result<(), RecorderError> {
    if backlog.bytes.load(Ordering::Relaxed) + wake.bytes > MAX_BACKLOG_BYTES && !force {
        // visual frames only: the metrics, progress and events of the wake are kept
        backlog.dropped.fetch_add(wake.states.len() as u64, Ordering::Relaxed);
        let kept = Wake { metrics: wake.metrics, progress: wake.progress, events: wake.events, ..Wake::default() };
        return tx.send(kept).map_err(|_| RecorderError::RecordingStopped);
    }
    backlog.states.fetch_add(wake.states.len(), Ordering::Relaxed);
    backlog.bytes.fetch_add(wake.bytes, Ordering::Relaxed);
    tx.send(wake).map_err(|_| RecorderError::RecordingStopped)
}

/// The draining thread (the process's main thread, at its normal priority): every [`POLL`]
/// (not woken by the ticks, so it does not compete with the robots for a core at the moment a
/// state goes out) it copies everything waiting in shared memory out ([`Ports::take_waiting`])
/// and hands it over at every episode end, once [`HANDOFF_STATES`] states are waiting,
/// [`HANDOFF_AFTER`] after the last hand-over, and at the end. It does nothing else, so it keeps
/// up with the world and the frames buffer rarely overflows. It ends on the world's stop (in a
/// training run once the learner said it is done, or [`LEARNER_GRACE`] later), on SIGINT or
/// SIGTERM (after one last pass), when the world's frames publisher is gone without a stop, or
/// when the process that started it is gone.
pub(crate) fn drain(
    node: &Node<Svc>,
    ports: &Ports,
    training: bool,
    backlog: &Backlog,
    tx: &Sender<Wake>,
) -> Result<Ending, RecorderError> {
    let mut seen_world = false;
    let parent = std::os::unix::process::parent_id();
    let mut out = Wake::default();
    let mut since = Instant::now();
    let mut stopped_at: Option<Instant> = None;
    let mut learner_done = false;
    let ending = loop {
        // polled, not woken by the ticks: the recorder does not compete with the robots for a
        // core at the moment a state goes out; a signal ends the loop after one last pass over
        // what is waiting in shared memory
        let _ = node.wait(POLL);
        let terminated = ipc::terminated(node);
        let before = out.states.len();
        learner_done |= ports.take_waiting(&mut out)?;
        let new = &out.states[before..];
        let got_states = !new.is_empty();
        if new.iter().any(|s| s.header.flags & FLAG_STOP != 0) {
            stopped_at.get_or_insert_with(Instant::now);
        }
        // a training run's last episodes are fitted after the world's stop: wait for them
        let done = stopped_at.is_some_and(|t| !training || learner_done || t.elapsed() > LEARNER_GRACE);
        let episode_end = new.iter().any(|s| s.header.flags & FLAG_EPISODE_END != 0);
        if out.is_empty() {
            since = Instant::now();
        } else if done || terminated || episode_end || out.states.len() >= HANDOFF_STATES || since.elapsed() >= HANDOFF_AFTER {
            hand_over(backlog, tx, std::mem::take(&mut out), done || terminated)?;
            since = Instant::now();
        }
        if terminated {
            break Ending::Terminated;
        }
        if done {
            break Ending::Stop;
        }
        let alive = ports.world_alive();
        seen_world |= alive;
        if seen_world && !alive && !got_states && stopped_at.is_none() {
            break Ending::WorldGone;
        }
        if std::os::unix::process::parent_id() != parent {
            break Ending::Orphaned;
        }
    };
    if !out.is_empty() {
        hand_over(backlog, tx, out, true)?;
    }
    Ok(ending)
}

/// Lowers the calling thread's CPU priority (threads started later inherit it): call it before
/// the recording stream starts its threads.
pub fn set_priority(p: Priority) -> Result<(), RecorderError> {
    // SAFETY: plain system calls on the calling thread with valid arguments; no memory is shared.
    let rc = unsafe {
        match p {
            Priority::Normal => 0,
            Priority::Low => libc::setpriority(libc::PRIO_PROCESS, 0, 19),
            Priority::Idle => libc::sched_setscheduler(0, libc::SCHED_IDLE, &libc::sched_param { sched_priority: 0 }),
        }
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(RecorderError::Priority { priority: p, source: std::io::Error::last_os_error() })
    }
}

/// What the recording thread needs.
pub(crate) struct RecordingJob {
    /// The command line.
    pub(crate) args: Args,
    /// The viewer to stream to besides the file.
    pub(crate) url: Option<String>,
    /// The run's scenario.
    pub(crate) scenario: Scenario,
    /// Its text, recorded as is.
    pub(crate) scenario_toml: String,
}

/// Starts the recording thread and waits until it opened the recording; then the draining
/// thread hands over through the returned sender, and hangs up to end the recording thread,
/// whose handle returns the statistics.
pub(crate) fn start_recording(
    job: RecordingJob,
    backlog: Arc<Backlog>,
) -> Result<(Sender<Wake>, JoinHandle<RecorderStats>), RecorderError> {
    let (tx, rx) = std::sync::mpsc::channel::<Wake>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), RecorderError>>();
    let worker = std::thread::Builder::new()
        .name("recording".into())
        .spawn(move || recording_thread(&job, &backlog, &rx, &ready_tx))
        .map_err(RecorderError::StartThread)?;
    // the recording thread opened the stream (or failed to)
    if let Err(e) = ready_rx.recv().map_err(RecorderError::from).and_then(|opened| opened) {
        drop(tx);
        let _ = worker.join();
        return Err(e);
    }
    Ok((tx, worker))
}

/// Opens the recording stream of `job` and logs the static scene.
fn open_recorder(job: &RecordingJob) -> Result<Recorder, RecorderError> {
    let args = &job.args;
    let rec = open_stream(args, &args.run.prefix, job.url.as_deref())?;
    let recorder = Recorder::new(rec, &job.scenario, args.run.trajectory_every);
    let name = args.run.prefix.rsplit('/').next().unwrap_or(&args.run.prefix);
    recorder.log_static(name, &job.scenario_toml)?;
    Ok(recorder)
}

/// The recording thread (at `--priority`, and so are the threads rerun starts from it): opens
/// the stream (and says on `ready` whether it could), records every wake-up handed over, sends
/// the buffered rows when due, and closes the recording when the draining thread hangs up.
fn recording_thread(
    job: &RecordingJob,
    backlog: &Backlog,
    rx: &Receiver<Wake>,
    ready: &Sender<Result<(), RecorderError>>,
) -> RecorderStats {
    if let Err(e) = set_priority(job.args.priority) {
        eprintln!("swarm-recorder: {e}; recording at the priority it was started with");
    }
    let mut recorder = match open_recorder(job) {
        Ok(r) => {
            let _ = ready.send(Ok(()));
            r
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return RecorderStats::default();
        }
    };
    loop {
        match rx.recv_timeout(FLUSH_AFTER) {
            Ok(wake) => {
                let behind = backlog.states.fetch_sub(wake.states.len(), Ordering::Relaxed) > SKIP_BACKLOG;
                backlog.bytes.fetch_sub(wake.bytes, Ordering::Relaxed);
                if let Err(e) = record_wake(&mut recorder, &wake, behind) {
                    eprintln!("swarm-recorder: logging to rerun: {e}");
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if let Err(e) = recorder.maybe_flush() {
            eprintln!("swarm-recorder: logging to rerun: {e}");
        }
    }
    // the draining thread has hung up: its count is final
    recorder.set_states_dropped(backlog.dropped.load(Ordering::Relaxed));
    recorder.finish()
}

/// Records one hand-over: its metrics, its states (`behind`: see [`Recorder::on_states`]), its
/// commands, the learner's progress and the supervisor's events, in that order; stops at the
/// first error.
fn record_wake(recorder: &mut Recorder, wake: &Wake, behind: bool) -> rr::RecordingStreamResult<()> {
    recorder.on_metrics(&wake.metrics)?;
    recorder.on_states(&wake.states, behind)?;
    for c in &wake.commands {
        recorder.on_command(c)?;
    }
    for (p, wall) in &wake.progress {
        recorder.on_progress(p, *wall)?;
    }
    for e in &wake.events {
        recorder.on_event(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::State;
    use runtime::msg::{FramePose, LearnerProgress, StateHeader};

    fn wake(states: usize, bytes: usize) -> Wake {
        let s = State { header: StateHeader::default(), poses: vec![FramePose::default()], received_ns: 0 };
        Wake { states: vec![s; states], metrics: vec![], progress: vec![(LearnerProgress::default(), 1)], bytes, ..Wake::default() }
    }

    #[test]
    fn a_full_backlog_drops_the_states_but_not_the_rest() {
        let backlog = Backlog::default();
        let (tx, rx) = std::sync::mpsc::channel();
        hand_over(&backlog, &tx, wake(3, 100), false).expect("handed over");
        assert_eq!((backlog.states.load(Ordering::Relaxed), backlog.bytes.load(Ordering::Relaxed)), (3, 100));
        assert_eq!(rx.recv().expect("a wake").states.len(), 3);
        hand_over(&backlog, &tx, wake(2, MAX_BACKLOG_BYTES), false).expect("handed over");
        let kept = rx.recv().expect("a wake");
        assert_eq!((kept.states.len(), kept.progress.len(), kept.bytes), (0, 1, 0));
        assert_eq!((backlog.dropped.load(Ordering::Relaxed), backlog.states.load(Ordering::Relaxed)), (2, 3));
        // the last hand-over goes through whatever the backlog
        hand_over(&backlog, &tx, wake(2, MAX_BACKLOG_BYTES), true).expect("handed over");
        assert_eq!(rx.recv().expect("a wake").states.len(), 2);
        drop(rx);
        assert!(matches!(hand_over(&backlog, &tx, wake(1, 1), false), Err(RecorderError::RecordingStopped)));
    }
}
