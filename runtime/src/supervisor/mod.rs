//! The supervisor: makes the run folder and the run's iceoryx2 namespace, spawns the world and
//! one process per robot from its own binary ([`spawn`]), watches them, restarts them by their
//! policy ([`restarts`]), injects random kills ([`faults`]), samples their memory ([`memory`]),
//! starts the recorder ([`recorder`]), publishes what it does ([`events`]), stops them all at
//! the end or on Ctrl-C / SIGTERM, and writes `summary.json`.
//!
//! It never leaves a child or a shared-memory file behind: children that do not stop within
//! 2 s of SIGTERM are killed, and the namespace's files are removed once no node is alive. On
//! start it also removes what dead runs left.

pub mod events;
pub mod faults;
pub mod memory;
pub mod recorder;
pub mod restarts;
pub mod spawn;

use crate::child::ChildArgs;
use crate::learner::CheckpointError;
use crate::msg::{LearnerProgress, EVENT_ERROR, EVENT_INFO, EVENT_WARN};
use crate::robot::role_name;
use crate::rundir::{metrics_of, LearnerStats, ProcessRecord, RecordingStats, RobotStats, RunDir, RunDirError, Summary, WorldStats};
use crate::scenario::Scenario;
use crate::transport::{self as ipc, IpcError, Namespace, ProgressSubscriber, ServiceNames, Svc};
use events::Events;
use faults::KillSchedule;
use memory::MemorySampler;
use restarts::{Decision, Exit, RestartBook};
use spawn::{describe, reap, stop_all, Proc, SpawnError, Spawner};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A callback that sees the learner's progress.
pub type ProgressFn = Box<dyn FnMut(&LearnerProgress)>;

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
    /// How the run is recorded (when the scenario's `run.record` is on).
    pub record: RecordOptions,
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

/// What made a run fail.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// The scenario is invalid.
    #[error("scenario: {0}")]
    Scenario(String),
    /// The leaders' policy cannot be built (a missing Q-file).
    #[error("policy: {0}")]
    Policy(String),
    /// The checkpoint to resume from cannot be read.
    #[error(transparent)]
    Checkpoint(CheckpointError),
    /// The checkpoint to resume from is of another run.
    #[error("cannot resume {}: {source}", .path.display())]
    Resume {
        /// The checkpoint.
        path: PathBuf,
        /// Why.
        source: CheckpointError,
    },
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file of the run folder could not be written.
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    /// A child could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// The world did not create the run's services in time.
    #[error("the world did not create its services within {0:?}")]
    StartupTimeout(Duration),
    /// SIGINT or SIGTERM to the supervisor.
    #[error("interrupted (SIGINT/SIGTERM): every process was stopped")]
    Interrupted,
    /// A process ended before the run did, and is not restarted.
    #[error("{what} (pid {pid}) ended with {status}{why}; see {}", .log.display())]
    Ended {
        /// `the world process`, `follower 3`, `the learner process`.
        what: String,
        /// Its pid.
        pid: u32,
        /// `exit 1`, `signal 9`.
        status: String,
        /// When, and why it was not restarted.
        why: String,
        /// Its log.
        log: PathBuf,
    },
    /// The learner kept running long after the world's end.
    #[error("the learner did not finish within 120 s of the world's end")]
    LearnerLate,
    /// The leaders sent transitions that the learner never received.
    #[error("TRANSITIONS LOST: leaders sent {sent}, the learner received {received}")]
    TransitionsLost {
        /// Sent by the leaders.
        sent: u64,
        /// Received by the learner.
        received: u64,
    },
}

/// A supervisor failure.
#[derive(Debug)]
pub struct RunError {
    /// What happened.
    pub failure: Box<Failure>,
    /// The run folder, when one was made (it holds what was recorded).
    pub run_dir: Option<PathBuf>,
    /// The summary written for the failed run, when it got that far.
    pub summary: Option<Box<Summary>>,
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.failure)?;
        if let Some(d) = &self.run_dir {
            write!(f, " (run folder {})", d.display())?;
        }
        Ok(())
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.failure)
    }
}

impl RunError {
    fn before_start(failure: Failure) -> Self {
        Self { failure: Box::new(failure), run_dir: None, summary: None }
    }
}

/// Launches the run and supervises it to the end; the summary is written either way.
pub fn run(mut launch: Launch) -> Result<Summary, RunError> {
    let started = Instant::now();
    let start_round = preflight(&launch).map_err(RunError::before_start)?;
    let s = launch.scenario.clone();
    let cleaned = ipc::remove_dead_runs();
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
    let spawner = Spawner { exe: launch.exe.clone(), dir: dir.clone(), base: ChildArgs::new(dir.path(), tag.clone(), prefix.clone()) };
    let mut r = Running {
        procs: vec![],
        events,
        failure: None,
        recorder: None,
        recording_note: String::new(),
        restarts: 0,
        memory: MemorySampler::default(),
    };
    r.start(&launch, &spawner, start_round, &node);
    let progress = r.watch(&mut launch, &spawner, &ns, &node, &names);
    match &r.failure {
        Some(f) => r.events.emit(EVENT_ERROR, "supervisor", 0, std::process::id(), "failed", format!("the run fails: {f}")),
        None => r.events.emit(EVENT_INFO, "supervisor", 0, std::process::id(), "finished", "the run finished".into()),
    }
    stop_all(&mut r.procs);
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
    RunDir::write_json(&dir.summary(), &summary).map_err(|e| in_dir(e.into()))?;
    match r.failure {
        None => Ok(summary),
        Some(failure) => Err(RunError { failure: Box::new(failure), run_dir: Some(root), summary: Some(Box::new(summary)) }),
    }
}

/// What fails before any process starts: the scenario, the policy, the checkpoint to resume
/// from. Returns the world's first round.
fn preflight(launch: &Launch) -> Result<u64, Failure> {
    let s = &launch.scenario;
    s.validate().map_err(|e| Failure::Scenario(e.to_string()))?;
    // a policy that cannot be built (a missing Q-file) fails before any process starts
    s.run.policy.build(&s.herding).map_err(Failure::Policy)?;
    match &launch.resume {
        Some(path) => {
            let c = crate::learner::Checkpoint::load(path).map_err(Failure::Checkpoint)?;
            c.check(s).map_err(|source| Failure::Resume { path: path.clone(), source })?;
            Ok(c.learner.episodes_fitted() / s.run.arenas as u64)
        }
        None => Ok(0),
    }
}

/// A run between its start and its end.
struct Running {
    procs: Vec<Proc>,
    events: Events,
    failure: Option<Failure>,
    recorder: Option<Proc>,
    recording_note: String,
    restarts: u64,
    memory: MemorySampler,
}

impl Running {
    fn started(&mut self, p: Proc) {
        let text = format!("{} {} started as pid {}", p.role, p.id, p.child.id());
        self.events.emit(EVENT_INFO, p.role, p.id, p.child.id(), "started", text);
        self.procs.push(p);
    }

    fn spawn(&mut self, spawner: &Spawner, role: &'static str, id: usize, edit: impl FnOnce(&mut ChildArgs)) {
        match spawner.spawn(role, id, edit) {
            Ok(p) => self.started(p),
            Err(e) => self.failure = Some(e.into()),
        }
    }

    /// Starts the world (and the learner), waits for the world's services, then the recorder
    /// and the robots.
    fn start(&mut self, launch: &Launch, spawner: &Spawner, start_round: u64, node: &iceoryx2::prelude::Node<Svc>) {
        let s = &launch.scenario;
        let timeout_ms = launch.startup_timeout.as_millis() as u64;
        self.spawn(spawner, "world", 0, |a| {
            a.startup_timeout_ms = timeout_ms;
            a.start_round = start_round;
        });
        if s.run.training && self.failure.is_none() {
            self.spawn(spawner, "learner", 0, |a| a.resume.clone_from(&launch.resume));
        }
        self.wait_for_world(launch, spawner, node);
        // the recorder connects before the robots start: it sees the first tick
        if self.failure.is_none() {
            if s.run.record {
                match recorder::start(launch, spawner, node) {
                    Ok(p) => {
                        self.events.emit(
                            EVENT_INFO,
                            p.role,
                            p.id,
                            p.child.id(),
                            "started",
                            format!("recorder 0 started as pid {}", p.child.id()),
                        );
                        self.recorder = Some(p);
                    }
                    Err(why) => {
                        self.recording_note = format!("not recorded: {why}");
                        eprintln!("swarm: {}; the run goes on", self.recording_note);
                    }
                }
            } else {
                self.recording_note = "not recorded (run.record = false / --no-record)".into();
            }
        }
        for id in 0..s.herding.leaders + s.herding.followers {
            if self.failure.is_some() {
                break;
            }
            self.spawn(spawner, role_name(s, id), id, |a| a.id = Some(id));
        }
    }

    /// Robots start once the world has created the services: a thousand robots polling for
    /// services that do not exist yet would only slow the world down.
    fn wait_for_world(&mut self, launch: &Launch, spawner: &Spawner, node: &iceoryx2::prelude::Node<Svc>) {
        let waiting = Instant::now();
        while self.failure.is_none() && !spawner.dir.world_ready().exists() {
            if let Some(w) = self.procs.iter_mut().find(|p| p.role == "world") {
                if let Ok(Some(st)) = w.child.try_wait() {
                    w.status = Some(st);
                    self.failure = Some(Failure::Ended {
                        what: "the world process".into(),
                        pid: w.child.id(),
                        status: describe(Some(st)),
                        why: " while starting".into(),
                        log: spawner.dir.log("world", 0),
                    });
                    break;
                }
            }
            if waiting.elapsed() > launch.startup_timeout {
                self.failure = Some(Failure::StartupTimeout(launch.startup_timeout));
            } else if !ipc::pause(node, Duration::from_millis(5)) {
                self.failure = Some(Failure::Interrupted);
            }
        }
    }

    /// Watches the run until it ends or fails: reaps, restarts, kills at random, samples
    /// memory, hands the learner's progress on. Returns the progress subscription (its port
    /// must go before the node).
    fn watch(
        &mut self,
        launch: &mut Launch,
        spawner: &Spawner,
        ns: &Namespace,
        node: &iceoryx2::prelude::Node<Svc>,
        names: &ServiceNames,
    ) -> Option<ProgressSubscriber> {
        let s = launch.scenario.clone();
        let mut book = RestartBook::default();
        let mut pending: Vec<(Instant, &'static str, usize, u32)> = vec![];
        let mut kills = KillSchedule::new(s.run.kill_rate_hz, s.seed, Instant::now());
        let mut next_memory = Instant::now() + Duration::from_millis(300);
        let mut progress_sub = None;
        let mut world_ended: Option<Instant> = None;
        while self.failure.is_none() {
            if s.run.training {
                if progress_sub.is_none() {
                    progress_sub = ipc::progress_subscriber(node, names);
                }
                if let (Some(sub), Some(cb)) = (progress_sub.as_ref(), launch.on_progress.as_mut()) {
                    let mut newest = None;
                    while let Ok(Some(p)) = sub.receive() {
                        newest = Some(*p.payload());
                    }
                    if let Some(p) = newest {
                        cb(&p);
                    }
                }
            }
            if !ipc::pause(node, Duration::from_millis(20)) {
                self.failure = Some(Failure::Interrupted);
                break;
            }
            let now = Instant::now();
            self.reap_and_decide(&s, spawner, ns, &mut book, &mut pending, &mut world_ended, now);
            self.restart_due(spawner, launch.resume.as_ref(), &mut pending, now);
            // random kills (fault injection): a Poisson process over wall time
            if world_ended.is_none() {
                let live: Vec<usize> = (0..self.procs.len())
                    .filter(|&k| self.procs[k].status.is_none() && self.procs[k].role != "world" && self.procs[k].role != "learner")
                    .collect();
                if let Some(v) = kills.due(now, live.len()) {
                    let victim = &self.procs[live[v]];
                    let (role, id, pid) = (victim.role, victim.id, victim.child.id());
                    self.events.emit(EVENT_WARN, role, id, pid, "fault", format!("fault injection: SIGKILL to {role} {id} (pid {pid})"));
                    crate::os::signal(pid, libc::SIGKILL);
                }
            }
            if now >= next_memory {
                next_memory = now + Duration::from_secs(1);
                let live: Vec<u32> = self
                    .procs
                    .iter()
                    .filter(|p| p.status.is_none() && (p.role == "leader" || p.role == "follower"))
                    .map(|p| p.child.id())
                    .collect();
                self.memory.sample(&live);
            }
            // the run is over once the world is done and (training) the learner wrote its files
            let learner_running = self.procs.iter().any(|p| p.role == "learner" && p.status.is_none());
            if let Some(t) = world_ended {
                if !learner_running {
                    break;
                }
                if t.elapsed() > Duration::from_secs(120) {
                    self.failure = Some(Failure::LearnerLate);
                }
            }
        }
        progress_sub
    }

    /// Reaps the children that ended and decides about each (by [`RestartBook::decide`]).
    #[allow(clippy::too_many_arguments)]
    fn reap_and_decide(
        &mut self,
        s: &Scenario,
        spawner: &Spawner,
        ns: &Namespace,
        book: &mut RestartBook,
        pending: &mut Vec<(Instant, &'static str, usize, u32)>,
        world_ended: &mut Option<Instant>,
        now: Instant,
    ) {
        let exited = reap(&mut self.procs);
        if exited.iter().any(|(_, st)| !st.success()) {
            // a process that died holds places in the run's services with its ports: free them
            // (for its restart, and so that the recorder sees a dead world go). Not for the
            // processes that ended well: they removed their own, and a walk over every node
            // for each of a thousand robots stopping would be a million lookups.
            ns.remove_dead_nodes();
        }
        for (k, st) in exited {
            let (role, id, pid) = (self.procs[k].role, self.procs[k].id, self.procs[k].child.id());
            let level = if st.success() { EVENT_INFO } else { EVENT_WARN };
            self.events.emit(level, role, id, pid, "exited", format!("{role} {id} (pid {pid}) ended with {}", describe(Some(st))));
            if role == "world" {
                *world_ended = Some(now);
                if !st.success() {
                    self.failure = Some(Failure::Ended {
                        what: "the world process".into(),
                        pid,
                        status: describe(Some(st)),
                        why: String::new(),
                        log: spawner.dir.log("world", 0),
                    });
                }
                continue;
            }
            match book.decide(&s.restart, Exit { role, id, success: st.success() }, now, world_ended.is_some(), s.run.training) {
                Decision::Done => {}
                Decision::Restart { at, incarnation, backoff } => {
                    let text = format!("{role} {id} (pid {pid}) ended with {}; restarting in {backoff:?}", describe(Some(st)));
                    self.events.emit(EVENT_WARN, role, id, pid, "restarting", text);
                    pending.push((at, role, id, incarnation));
                }
                Decision::Fail { exhausted } => {
                    let why = match exhausted {
                        Some((n, window)) => format!(" and was restarted {n} times within {window} s, the most allowed"),
                        None => String::new(),
                    };
                    let what = if role == "learner" { "the learner process".to_string() } else { format!("{role} {id}") };
                    self.failure = Some(Failure::Ended {
                        what,
                        pid,
                        status: describe(Some(st)),
                        why: format!("{why} before the run finished"),
                        log: spawner.dir.log(role, id),
                    });
                }
            }
        }
    }

    /// Starts the restarts that are due.
    fn restart_due(
        &mut self,
        spawner: &Spawner,
        resume: Option<&PathBuf>,
        pending: &mut Vec<(Instant, &'static str, usize, u32)>,
        now: Instant,
    ) {
        let mut k = 0;
        while k < pending.len() {
            if pending[k].0 > now || self.failure.is_some() {
                k += 1;
                continue;
            }
            let (_, role, id, incarnation) = pending.remove(k);
            let spawned = spawner.spawn(role, id, |a| {
                a.incarnation = incarnation;
                if role != "learner" {
                    a.id = Some(id);
                } else {
                    // a restarted learner continues from the run's own checkpoint, or from the
                    // one this run resumed while it has written none of its own
                    a.resume = resume.cloned();
                }
            });
            match spawned {
                Ok(p) => {
                    let text = format!("{role} {id} restarted as pid {} (restart {incarnation})", p.child.id());
                    self.events.emit(EVENT_WARN, role, id, p.child.id(), "restarted", text);
                    self.procs.push(p);
                    self.restarts += 1;
                }
                Err(e) => self.failure = Some(e.into()),
            }
        }
    }

    /// Lets the recorder close the recording; the recording and what the recorder counted.
    fn finish_recorder(&mut self, dir: &RunDir) -> (Option<PathBuf>, Option<RecordingStats>) {
        let Some(mut r) = self.recorder.take() else { return (None, None) };
        let (recording, stats, note) = recorder::finish(&mut r, dir, self.failure.is_some());
        self.recording_note = note;
        self.procs.push(r);
        (recording, stats)
    }

    /// The summary from what the processes wrote into the run folder; cleans the namespace up.
    fn summarize(
        &mut self,
        s: &Scenario,
        dir: &RunDir,
        ns: &Namespace,
        recording: Option<PathBuf>,
        recorder: Option<RecordingStats>,
    ) -> Summary {
        let stats: WorldStats = RunDir::read_or_default(&dir.world_stats());
        let learner: LearnerStats = RunDir::read_or_default(&dir.learner_stats());
        let robot_stats: Vec<RobotStats> =
            (0..s.herding.leaders + s.herding.followers).filter_map(|i| RunDir::read_json(&dir.robot_stats(i)).ok()).collect();
        // memory as every robot measured it when the world said stop; else the live samples
        let at_stop: Vec<(f64, f64)> = robot_stats.iter().filter_map(|r| Some((r.rss_kib?, r.pss_kib?))).collect();
        let memory = memory::mean_mib(&at_stop).or(self.memory.mean_mib);
        // followers send no transitions: summing over every robot is summing over the leaders
        let transitions_sent: u64 = robot_stats.iter().map(|r| r.transitions_sent).sum();
        let transitions_resent: u64 = robot_stats.iter().map(|r| r.transitions_resent).sum();
        let transitions_received: u64 = learner.transitions_received.iter().sum();
        if s.run.training && self.failure.is_none() && transitions_sent != transitions_received {
            self.failure = Some(Failure::TransitionsLost { sent: transitions_sent, received: transitions_received });
        }
        let shm_left = match ns.remove_all() {
            Ok(_) => ns.shm_files(),
            Err(alive) => {
                let mut v = ns.shm_files();
                v.push(format!("({alive} nodes still alive)"));
                v
            }
        };
        if !shm_left.is_empty() {
            eprintln!("swarm: WARNING: the run's shared memory could not be fully removed: {}", shm_left.join(", "));
        }
        Summary {
            status: self.failure.as_ref().map_or_else(|| "ok".into(), |f| f.to_string()),
            run_dir: dir.path().to_path_buf(),
            service_prefix: String::new(),
            namespace: String::new(),
            processes: self
                .procs
                .iter()
                .map(|p| ProcessRecord { role: p.role.into(), id: p.id, pid: p.child.id(), exit: describe(p.status) })
                .collect(),
            ticks: stats.ticks,
            rounds: stats.rounds,
            arenas: s.run.arenas,
            deadline_misses: stats.deadline_misses,
            rejected_commands: stats.rejected_commands,
            tick_latency_us: stats.tick_latency_us,
            tick_total_us: stats.tick_total_us,
            metrics: metrics_of(&stats),
            wall_s: 0.0,
            shm_left,
            transitions_sent,
            transitions_received,
            transitions_refused: learner.refused,
            episodes_fitted: learner.episodes_fitted,
            qnet: learner.qnet.clone(),
            checkpoint: learner.checkpoints.last().cloned(),
            restarts: self.restarts,
            events: vec![],
            stale_commands: stats.stale_commands,
            rss_mib: memory.map(|m| m.0),
            pss_mib: memory.map(|m| m.1),
            transitions_resent,
            recording,
            recording_note: std::mem::take(&mut self.recording_note),
            recorder,
        }
    }
}
