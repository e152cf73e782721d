//! The supervisor: makes the run folder and the run's iceoryx2 namespace, spawns the world and
//! one process per robot from its own binary ([`spawn`]), watches them, restarts them by their
//! policy ([`restarts`]), injects random kills ([`faults`]), samples their memory ([`memory`]),
//! starts the recorder ([`recorder`]), publishes what it does ([`events`]), stops them all at
//! the end or on Ctrl-C / SIGTERM, and writes `summary.json`.
//!
//! It never leaves a child or a shared-memory file behind: children that do not stop within
//! 2 s of SIGTERM are killed, and the namespace's files are removed once no node is alive. On
//! start it also removes what dead runs left.

mod error;
pub mod events;
pub mod faults;
pub mod memory;
pub mod recorder;
pub mod remote;
pub mod restarts;
mod running;
pub mod spawn;
mod summary;

pub use error::{Failure, RunError};

use crate::child::ChildArgs;
use crate::msg::{LearnerProgress, EVENT_ERROR, EVENT_INFO};
use crate::rundir::{RunDir, Summary};
use crate::scenario::Scenario;
use crate::transport::{self as ipc, Namespace, ServiceNames};
use events::Events;
use memory::MemorySampler;
use running::{Running, TableWriter};
use spawn::{stop_all, Spawner};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A callback that sees the learner's progress.
pub type ProgressFn = Box<dyn FnMut(&LearnerProgress)>;
/// A callback that sees the world's newest tick.
pub type TickFn = Box<dyn FnMut(u64)>;

/// How to launch a run.
pub struct Launch {
    /// The scenario (validated).
    pub scenario: Scenario,
    /// The run folder to create; `runs/<name>-<time>-<tag>` when `None`.
    pub out: Option<PathBuf>,
    /// The `swarm` binary whose hidden subcommands run the children.
    pub exe: PathBuf,
    /// How long the world waits for the robots to connect.
    pub startup_timeout: Duration,
    /// A training run resumed from this learner checkpoint (its episodes are not re-run).
    pub resume: Option<PathBuf>,
    /// Called with the learner's progress (training runs).
    pub on_progress: Option<ProgressFn>,
    /// Called with the newest tick the world published, a few times a second.
    pub on_tick: Option<TickFn>,
    /// How the run is recorded (when the scenario's `run.record` is on).
    pub record: RecordOptions,
    /// The command that launched it (`run`, `train`, `stress`, `bench`), for `swarm ps`.
    pub command: String,
}

/// How the supervisor starts the recorder.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordOptions {
    /// The `swarm-recorder` binary; next to the `swarm` binary when `None`.
    pub recorder: Option<PathBuf>,
    /// Also stream to a viewer the recorder spawns (`rerun` on PATH; the file only without one).
    pub viewer: bool,
    /// Also stream to a running viewer at this URL.
    pub connect: Option<String>,
}

/// The version of the `rerun` crate the recorder is built with: open its files with the viewer
/// of the same version.
pub const RERUN_VERSION: &str = "0.36.3";

/// Launches the run and supervises it to the end; the summary is written either way.
pub fn run(mut launch: Launch) -> Result<Summary, RunError> {
    let started = Instant::now();
    let start_round = preflight(&launch).map_err(RunError::before_start)?;
    let s = launch.scenario.clone();
    let cleaned = ipc::remove_dead_runs();
    crate::live::registry::remove_stale();
    let tag = Namespace::fresh_tag();
    let ns = Namespace::new(&tag).map_err(|e| RunError::before_start(e.into()))?;
    let root = launch.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}-{tag}", s.name, crate::os::timestamp())));
    let dir = RunDir::create(&root).map_err(|e| RunError::before_start(e.into()))?;
    let in_dir = |failure: Failure| RunError { failure: Box::new(failure), run_dir: Some(root.clone()), summary: None };
    RunDir::write(&dir.scenario(), s.to_toml().as_bytes()).map_err(|e| in_dir(e.into()))?;
    let prefix = format!("swarm/{}", dir.name().unwrap_or_else(|| tag.clone()));
    let node = ns.node("supervisor").map_err(|e| in_dir(e.into()))?;
    let names = ServiceNames::new(prefix.clone());
    let mut events = Events { publisher: None, summary: vec![] };
    match ipc::event_publisher(&node, &names) {
        Ok(p) => events.publisher = Some(p),
        Err(e) => eprintln!("swarm: supervisor events will not be recorded: {e}"),
    }
    if !cleaned.is_empty() {
        eprintln!("swarm: removed the shared memory of {} dead run(s): {}", cleaned.len(), cleaned.join(", "));
    }
    let info = crate::live::RunInfo {
        pid: std::process::id(),
        run_dir: std::path::absolute(dir.path()).unwrap_or_else(|_| dir.path().to_path_buf()),
        namespace: tag.clone(),
        prefix: prefix.clone(),
        scenario: s.name.clone(),
        started: crate::os::timestamp(),
        started_unix: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()),
        command: launch.command.clone(),
    };
    if let Err(e) = crate::live::registry::register(&info) {
        eprintln!("swarm: `swarm ps` will not list this run: {e}");
    }
    let hosts = match connect_hosts(&s, &dir, &tag, &prefix, launch.startup_timeout) {
        Ok(h) => h,
        Err(f) => {
            crate::live::registry::unregister(&tag);
            drop(events);
            drop(node);
            let _ = ns.remove_all();
            return Err(in_dir(f));
        }
    };
    let spawner = Spawner {
        exe: launch.exe.clone(),
        dir: dir.clone(),
        base: ChildArgs::new(dir.path(), tag.clone(), prefix.clone()),
        hosts: hosts.clone(),
    };
    let mut r = Running {
        procs: vec![],
        events,
        failure: None,
        recorder: None,
        recording_note: String::new(),
        restarts: 0,
        memory: MemorySampler::default(),
        table: TableWriter::default(),
    };
    r.start(&launch, &spawner, start_round, &node);
    let progress = r.watch(&mut launch, &spawner, &ns, &node, &names);
    match &r.failure {
        Some(f) => r.events.emit(EVENT_ERROR, "supervisor", 0, std::process::id(), "failed", format!("the run fails: {f}")),
        None => r.events.emit(EVENT_INFO, "supervisor", 0, std::process::id(), "finished", "the run finished".into()),
    }
    stop_all(&mut r.procs);
    if let Some(h) = &hosts {
        h.finish(&dir);
    }
    r.write_table(&dir);
    let (recording, recorder_stats) = r.finish_recorder(&dir);
    // every port of the supervisor goes before its node: only then is the namespace unused
    drop(progress);
    let events_summary = std::mem::take(&mut r.events.summary);
    drop(r.events.publisher.take());
    drop(node);
    let mut summary = r.summarize(&s, &dir, &ns, recording, recorder_stats);
    summary.service_prefix = prefix;
    summary.namespace = tag;
    summary.events = events_summary;
    summary.wall_s = started.elapsed().as_secs_f64();
    let written = RunDir::write_json(&dir.summary(), &summary);
    crate::live::registry::unregister(&summary.namespace);
    written.map_err(|e| in_dir(e.into()))?;
    match r.failure {
        None => Ok(summary),
        Some(failure) => Err(RunError { failure: Box::new(failure), run_dir: Some(root), summary: Some(Box::new(summary)) }),
    }
}

/// The run's robot hosts, when `[hosts]` places robots elsewhere: every host joined (or the
/// reason why not).
fn connect_hosts(
    s: &Scenario,
    dir: &RunDir,
    tag: &str,
    prefix: &str,
    startup: Duration,
) -> Result<Option<std::rc::Rc<dyn remote::Hosts>>, Failure> {
    let Some(h) = s.hosts.as_ref().filter(|h| !h.remote.is_empty()) else { return Ok(None) };
    let plugin = remote::plugin().ok_or_else(|| {
        Failure::Hosts("this swarm binary is built without hosts (the cargo feature `hosts` of the swarm package)".into())
    })?;
    let robots = s.herding.leaders + s.herding.followers;
    let placement = h.placement(robots).map_err(|e| Failure::Scenario(e.to_string()))?;
    let join_timeout = if h.join_timeout_ms > 0 { Duration::from_millis(h.join_timeout_ms) } else { startup };
    let run = remote::RemoteRun {
        scenario: s.clone(),
        dir: dir.clone(),
        tag: tag.into(),
        prefix: prefix.into(),
        credentials: h.credentials.clone(),
        join_timeout,
        placement,
    };
    let hosts = plugin.connect(&run).map_err(Failure::Hosts)?;
    Ok(Some(std::rc::Rc::from(hosts)))
}

/// What fails before any process starts: the scenario, the policy, the checkpoint to resume
/// from. Returns the world's first round.
fn preflight(launch: &Launch) -> Result<u64, Failure> {
    let s = &launch.scenario;
    s.validate().map_err(|e| Failure::Scenario(e.to_string()))?;
    // a policy that cannot be built (a missing Q-file) fails before any process starts
    s.leader_policy().map_err(Failure::Policy)?;
    match &launch.resume {
        Some(path) => {
            let c = crate::learner::Checkpoint::load(path).map_err(Failure::Checkpoint)?;
            c.check(s).map_err(|source| Failure::Resume { path: path.clone(), source })?;
            Ok(c.learner.episodes_fitted() / s.run.arenas as u64)
        }
        None => Ok(0),
    }
}
