//! A run between its start and its end: starting the children in order, watching them,
//! restarting, killing at random, sampling memory.

use super::events::Events;
use super::faults::KillSchedule;
use super::memory::MemorySampler;
use super::restarts::{Decision, Exit, RestartBook};
use super::spawn::{describe, reap, Proc, Spawner};
use super::{recorder, Failure, Launch};
use crate::child::ChildArgs;
use crate::live::{LiveProcess, ProcessTable};
use crate::msg::{EVENT_INFO, EVENT_WARN};
use crate::robot::role_name;
use crate::rundir::{RecordingStats, RunDir};
use crate::scenario::Scenario;
use crate::transport::{self as ipc, Namespace, ProgressSubscriber, ServiceNames, Svc};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A run between its start and its end.
pub(super) struct Running {
    pub(super) procs: Vec<Proc>,
    pub(super) events: Events,
    pub(super) failure: Option<Failure>,
    pub(super) recorder: Option<Proc>,
    pub(super) recording_note: String,
    pub(super) restarts: u64,
    pub(super) memory: MemorySampler,
    /// When `processes.json` was last written, and whether it is behind.
    pub(super) table: TableWriter,
}

/// The world's metrics as the supervisor follows them for a progress display: subscribed once
/// the world created them, the newest tick handed on five times a second.
#[derive(Default)]
struct TickWatch {
    sub: Option<crate::transport::MetricsSubscriber>,
    shown: Option<Instant>,
}

impl TickWatch {
    fn poll(&mut self, node: &iceoryx2::prelude::Node<Svc>, names: &ServiceNames, cb: &mut super::TickFn) {
        if self.shown.is_some_and(|t| t.elapsed() < Duration::from_millis(200)) {
            return;
        }
        self.shown = Some(Instant::now());
        if self.sub.is_none() {
            self.sub = ipc::metrics_subscriber(node, names, Duration::ZERO).ok();
        }
        let Some(sub) = &self.sub else { return };
        let mut newest = None;
        while let Ok(Some(m)) = sub.receive() {
            newest = Some(m.user_header().state.tick);
        }
        if let Some(t) = newest {
            cb(t);
        }
    }
}

/// Rewrites `processes.json` when the children changed, at most twice a second.
#[derive(Debug, Default)]
pub(super) struct TableWriter {
    dirty: bool,
    written: Option<Instant>,
}

impl Running {
    /// The children as `processes.json` has them.
    fn table(&self) -> ProcessTable {
        let processes = self
            .procs
            .iter()
            .chain(self.recorder.iter())
            .map(|p| LiveProcess {
                role: p.role.into(),
                id: p.id,
                pid: p.child.id(),
                host: p.child.host().map(String::from),
                alive: p.status.is_none(),
            })
            .collect();
        ProcessTable { processes, restarts: self.restarts }
    }

    /// Writes `processes.json` now (a failure is only said: the table is for the observers).
    pub(super) fn write_table(&mut self, dir: &RunDir) {
        if let Err(e) = RunDir::write_json(&dir.processes(), &self.table()) {
            eprintln!("swarm: {e}");
        }
        self.table = TableWriter { dirty: false, written: Some(Instant::now()) };
    }

    /// Writes `processes.json` when the children changed and the last write is 500 ms old.
    fn refresh_table(&mut self, dir: &RunDir) {
        if self.table.dirty && self.table.written.is_none_or(|t| t.elapsed() >= Duration::from_millis(500)) {
            self.write_table(dir);
        }
    }

    fn started(&mut self, p: Proc) {
        self.table.dirty = true;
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
    pub(super) fn start(&mut self, launch: &Launch, spawner: &Spawner, start_round: u64, node: &iceoryx2::prelude::Node<Svc>) {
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
        // the robots of other hosts greet the world through the relay: it comes first
        if let (None, Some(h)) = (&self.failure, &spawner.hosts) {
            if let Err(why) = h.start_relay() {
                self.failure = Some(Failure::Hosts(why));
            }
        }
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
    pub(super) fn watch(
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
        let mut ticks = launch.on_tick.is_some().then(TickWatch::default);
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
            if let (Some(w), Some(cb)) = (ticks.as_mut(), launch.on_tick.as_mut()) {
                w.poll(node, names, cb);
            }
            if !ipc::pause(node, Duration::from_millis(20)) {
                self.failure = Some(Failure::Interrupted);
                break;
            }
            self.refresh_table(&spawner.dir);
            if let Some(h) = &spawner.hosts {
                for text in h.news() {
                    self.events.emit(EVENT_WARN, "supervisor", 0, std::process::id(), "host", text);
                }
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
                    victim.child.signal(libc::SIGKILL);
                }
            }
            if now >= next_memory {
                next_memory = now + Duration::from_secs(1);
                let live: Vec<u32> = self
                    .procs
                    .iter()
                    .filter(|p| p.status.is_none() && (p.role == "leader" || p.role == "follower") && p.child.host().is_none())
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
        self.table.dirty |= !exited.is_empty();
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
                // the first failure is the run's (two robots of a host that died end together)
                Decision::Fail { .. } if self.failure.is_some() => {}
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
                    self.table.dirty = true;
                }
                Err(e) => self.failure = Some(e.into()),
            }
        }
    }

    /// Lets the recorder close the recording; the recording and what the recorder counted.
    pub(super) fn finish_recorder(&mut self, dir: &RunDir) -> (Option<PathBuf>, Option<RecordingStats>) {
        let Some(mut r) = self.recorder.take() else { return (None, None) };
        let (recording, stats, note) = recorder::finish(&mut r, dir, self.failure.is_some());
        self.recording_note = note;
        self.procs.push(r);
        (recording, stats)
    }
}
