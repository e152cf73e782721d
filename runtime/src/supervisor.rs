//! The supervisor: makes the run folder and the run's iceoryx2 namespace, spawns the world and
//! one process per robot from its own binary, watches them, stops them all at the end or on
//! Ctrl-C / SIGTERM, and writes `summary.json`.
//!
//! It never leaves a child or a shared-memory file behind: children that do not stop within
//! 2 s of SIGTERM are killed, and the namespace's files are removed once no node is alive. On
//! start it also removes what dead runs left.

use crate::ipc::{self, Namespace};
use crate::scenario::{RestartKind, Scenario};
use crate::world::{Percentiles, WorldStats};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// One child process in the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessRecord {
    /// `world`, `leader`, `follower`, `learner`.
    pub role: String,
    /// Robot id (0 for the world).
    pub id: usize,
    /// OS process id.
    pub pid: u32,
    /// How it ended: `exit 0`, `exit 3`, `signal 9`, or `running` when it had to be killed.
    pub exit: String,
}

/// The episode metrics of a run, as the evaluator reports them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// Arena-episodes.
    pub episodes: usize,
    /// Fraction with every follower within r at T.
    pub success: f64,
    /// 95 % Wilson interval.
    pub success_low: f64,
    /// 95 % Wilson interval.
    pub success_high: f64,
    /// Mean chi(T).
    pub chi: f64,
    /// Mean J(T)/J(0).
    pub j_ratio: f64,
}

/// `summary.json` of a run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `ok`, or what went wrong.
    pub status: String,
    /// The run folder.
    pub run_dir: PathBuf,
    /// The iceoryx2 service prefix of the run.
    pub service_prefix: String,
    /// The iceoryx2 namespace tag (files `/dev/shm/swarm_<tag>_*`).
    pub namespace: String,
    /// Every child.
    pub processes: Vec<ProcessRecord>,
    /// Ticks stepped.
    pub ticks: u64,
    /// Episode rounds completed.
    pub rounds: u64,
    /// Arenas per tick.
    pub arenas: usize,
    /// Commands that missed their deadline.
    pub deadline_misses: u64,
    /// Commands the world refused.
    pub rejected_commands: u64,
    /// Publish-to-last-command latency, microseconds.
    pub tick_latency_us: Percentiles,
    /// Whole tick, microseconds.
    pub tick_total_us: Percentiles,
    /// Episode metrics.
    pub metrics: Option<RunMetrics>,
    /// Wall time of the run, seconds.
    pub wall_s: f64,
    /// Files of the namespace left in /dev/shm after cleanup (should be empty).
    pub shm_left: Vec<String>,
    /// Transitions the leaders sent to the learner (training runs).
    pub transitions_sent: u64,
    /// Transitions the learner received (training runs).
    pub transitions_received: u64,
    /// Transitions the learner refused (duplicates, malformed).
    pub transitions_refused: u64,
    /// Episodes the learner had fitted at the end (training runs).
    pub episodes_fitted: u64,
    /// The trained Q-network (training runs).
    pub qnet: Option<PathBuf>,
    /// The last learner checkpoint (training runs).
    pub checkpoint: Option<PathBuf>,
    /// Processes restarted by their restart policy.
    pub restarts: u64,
    /// Supervisor events: restarts, injected kills.
    pub events: Vec<String>,
    /// Commands that arrived after their tick.
    pub stale_commands: u64,
    /// Mean resident set size per robot process, MiB (sampled while running).
    pub rss_mib: Option<f64>,
    /// Mean proportional set size per robot process, MiB (shared pages divided among sharers).
    pub pss_mib: Option<f64>,
    /// Transitions resent to a restarted learner.
    pub transitions_resent: u64,
    /// The rerun recording of the run, when one was written.
    pub recording: Option<PathBuf>,
    /// How to open the recording, or why there is none.
    pub recording_note: String,
    /// What the recorder counted (`recording.stats.json`): frames drawn and skipped, states
    /// and metrics lost.
    pub recorder: Option<serde_json::Value>,
}

/// Robot processes whose memory the supervisor samples each second while a run goes on.
const MEMORY_SAMPLES: usize = 8;

/// (RSS, PSS) of a process in KiB, from `/proc/<pid>/smaps_rollup`.
pub fn memory_kib(pid: u32) -> Option<(f64, f64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| {
        text.lines().find(|l| l.starts_with(name)).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse::<f64>().ok())
    };
    Some((field("Rss:")?, field("Pss:")?))
}

/// A supervisor failure.
#[derive(Debug, Clone, PartialEq)]
pub struct RunError {
    /// What happened.
    pub message: String,
    /// The run folder, when one was made (it holds what was recorded).
    pub run_dir: Option<PathBuf>,
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.message)?;
        if let Some(d) = &self.run_dir {
            write!(f, " (run folder {})", d.display())?;
        }
        Ok(())
    }
}

/// A callback that sees the learner's progress.
pub type ProgressFn = Box<dyn FnMut(&crate::msg::LearnerProgress)>;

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

/// The recorder binary of `launch`.
fn recorder_exe(launch: &Launch) -> PathBuf {
    launch.record.recorder.clone().unwrap_or_else(|| launch.exe.with_file_name("swarm-recorder"))
}

/// The supervisor's events: published on the run's `events` service (the recorder logs them),
/// and the warnings also kept for the summary.
struct Events {
    publisher: Option<ipc::EventPublisher>,
    summary: Vec<String>,
}

impl Events {
    fn emit(&mut self, level: u32, role: &str, id: usize, pid: u32, kind: &str, text: String) {
        use crate::msg::{SupervisorEvent, EVENT_INFO};
        if let Some(p) = &self.publisher {
            let _ = p.send_copy(SupervisorEvent::new(level, role, id, pid, kind, &text));
        }
        if level > EVENT_INFO {
            eprintln!("swarm: {text}");
            self.summary.push(text);
        }
    }
}

struct Proc {
    role: &'static str,
    id: usize,
    child: Child,
    status: Option<ExitStatus>,
}

/// The processes of `procs` that ended since the last call (index, status).
///
/// Asking each of a thousand children with `try_wait` every 20 ms is 50 000 system calls a
/// second; `waitid(WNOWAIT)` names a child that ended without reaping it, and only that one is
/// asked. A child that is not in `procs` (the recorder, reaped elsewhere) makes it ask them all.
fn reap(procs: &mut [Proc]) -> Vec<(usize, ExitStatus)> {
    let mut exited = vec![];
    let ask = |k: usize, procs: &mut [Proc], exited: &mut Vec<(usize, ExitStatus)>| {
        let p = &mut procs[k];
        if p.status.is_none() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                exited.push((k, st));
                return true;
            }
        }
        false
    };
    loop {
        // SAFETY: waitid writes only into `info`; WNOWAIT leaves the child to be reaped by try_wait.
        let pid = unsafe {
            let mut info: libc::siginfo_t = std::mem::zeroed();
            if libc::waitid(libc::P_ALL, 0, &mut info, libc::WEXITED | libc::WNOHANG | libc::WNOWAIT) != 0 {
                break;
            }
            info.si_pid()
        };
        if pid <= 0 {
            break;
        }
        match procs.iter().position(|p| p.status.is_none() && p.child.id() == pid as u32) {
            Some(k) if ask(k, procs, &mut exited) => {}
            _ => {
                for k in 0..procs.len() {
                    ask(k, procs, &mut exited);
                }
                break;
            }
        }
    }
    exited
}

/// A child that the supervisor starts gets SIGTERM when the supervisor dies, however it dies
/// (even SIGKILL): it then stops like on Ctrl-C, and nothing of a run outlives its supervisor.
/// (The robots no longer ask for their parent at every tick: a system call per robot and tick.)
trait DieWithParent {
    fn die_with_parent(&mut self) -> &mut Self;
}

impl DieWithParent for Command {
    fn die_with_parent(&mut self) -> &mut Self {
        use std::os::unix::process::CommandExt;
        // SAFETY: the closure runs in the forked child before exec and calls only prctl(2),
        // which is async-signal-safe; it allocates nothing and touches no lock.
        unsafe {
            self.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            })
        }
    }
}

fn describe(s: Option<ExitStatus>) -> String {
    use std::os::unix::process::ExitStatusExt;
    match s {
        None => "running".into(),
        Some(s) => match (s.code(), s.signal()) {
            (Some(c), _) => format!("exit {c}"),
            (None, Some(sig)) => format!("signal {sig}"),
            _ => "unknown".into(),
        },
    }
}

/// Seconds since the epoch as `YYYYmmdd-HHMMSS` (UTC).
pub fn timestamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // civil-from-days (H. Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, (rem % 3600) / 60, rem % 60)
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a pid we spawned and have not reaped yet; no memory is touched.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// Aggregates the world's episodes into the evaluator's metrics.
pub fn metrics_of(stats: &WorldStats) -> Option<RunMetrics> {
    let n = stats.episodes.len();
    if n == 0 {
        return None;
    }
    let k = stats.episodes.iter().filter(|e| e.success).count();
    let (lo, hi) = agents::eval::wilson(k, n);
    Some(RunMetrics {
        episodes: n,
        success: k as f64 / n as f64,
        success_low: lo,
        success_high: hi,
        chi: stats.episodes.iter().map(|e| e.chi).sum::<f64>() / n as f64,
        j_ratio: stats.episodes.iter().map(|e| e.j_end / e.j0).sum::<f64>() / n as f64,
    })
}

/// Launches the run and supervises it to the end; the summary is written either way.
pub fn run(mut launch: Launch) -> Result<Summary, RunError> {
    let started = Instant::now();
    let s = &launch.scenario;
    let fail = |m: String, d: Option<&Path>| RunError { message: m, run_dir: d.map(Path::to_path_buf) };
    s.validate().map_err(|e| fail(format!("scenario: {e}"), None))?;
    // a policy that cannot be built (a missing Q-file) fails before any process starts
    s.run.policy.build(&s.herding).map_err(|e| fail(format!("policy: {e}"), None))?;
    let start_round = match &launch.resume {
        Some(path) => {
            let c = crate::learner::Checkpoint::load(path).map_err(|e| fail(e, None))?;
            c.check(s).map_err(|e| fail(format!("cannot resume {}: {e}", path.display()), None))?;
            c.learner.episodes_fitted() / s.run.arenas as u64
        }
        None => 0,
    };
    let cleaned = ipc::remove_dead_runs();
    let tag = Namespace::fresh_tag();
    let ns = Namespace::new(&tag).map_err(|e| fail(e.to_string(), None))?;
    let dir = launch.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}-{tag}", s.name, timestamp())));
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| fail(format!("cannot create run folder {}: {e}", dir.display()), None))?;
    let d = Some(dir.as_path());
    std::fs::write(dir.join("scenario.toml"), s.to_toml()).map_err(|e| fail(format!("cannot write scenario.toml: {e}"), d))?;
    let prefix = format!("swarm/{}", dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| tag.clone()));
    let node = ns.node("supervisor").map_err(|e| fail(e.to_string(), d))?;
    let names = ipc::ServiceNames::new(prefix.clone());
    let mut events = Events { publisher: None, summary: vec![] };
    match ipc::event_publisher(&node, &names) {
        Ok(p) => events.publisher = Some(p),
        Err(e) => eprintln!("swarm: supervisor events will not be recorded: {e}"),
    }
    if !cleaned.is_empty() {
        eprintln!("swarm: removed the shared memory of {} dead run(s): {}", cleaned.len(), cleaned.join(", "));
    }

    let mut procs: Vec<Proc> = vec![];
    let spawn = |role: &'static str, id: usize, extra: &[String]| -> Result<Proc, String> {
        let log_name = if role == "world" || role == "learner" { format!("{role}.log") } else { format!("{role}{id}.log") };
        let log = std::fs::File::create(dir.join("logs").join(&log_name)).map_err(|e| format!("cannot create log {log_name}: {e}"))?;
        let log2 = log.try_clone().map_err(|e| e.to_string())?;
        let sub = match role {
            "world" | "learner" => role,
            _ => "robot",
        };
        let child = Command::new(&launch.exe)
            .arg(sub)
            .arg("--run-dir")
            .arg(&dir)
            .arg("--ns")
            .arg(&tag)
            .arg("--prefix")
            .arg(&prefix)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log2)
            .die_with_parent()
            .spawn()
            .map_err(|e| format!("cannot start the {role} process ({}): {e}", launch.exe.display()))?;
        Ok(Proc { role, id, child, status: None })
    };
    let world_args = vec![
        "--startup-timeout-ms".to_string(),
        launch.startup_timeout.as_millis().to_string(),
        "--start-round".into(),
        start_round.to_string(),
    ];
    let mut failure: Option<String> = None;
    let started_event = |events: &mut Events, p: &Proc| {
        events.emit(
            crate::msg::EVENT_INFO,
            p.role,
            p.id,
            p.child.id(),
            "started",
            format!("{} {} started as pid {}", p.role, p.id, p.child.id()),
        );
    };
    match spawn("world", 0, &world_args) {
        Ok(p) => {
            started_event(&mut events, &p);
            procs.push(p);
        }
        Err(e) => failure = Some(e),
    }
    if s.run.training && failure.is_none() {
        let mut args = vec![];
        if let Some(r) = &launch.resume {
            args.push("--resume".to_string());
            args.push(r.display().to_string());
        }
        match spawn("learner", 0, &args) {
            Ok(p) => {
                started_event(&mut events, &p);
                procs.push(p);
            }
            Err(e) => failure = Some(e),
        }
    }
    // robots start once the world has created the services: a thousand robots polling for
    // services that do not exist yet would only slow the world down
    let waiting = Instant::now();
    while failure.is_none() && !dir.join("world.ready").exists() {
        if let Some(w) = procs.iter_mut().find(|p| p.role == "world") {
            if let Ok(Some(st)) = w.child.try_wait() {
                w.status = Some(st);
                failure = Some(format!(
                    "the world process (pid {}) ended with {} while starting; see {}",
                    w.child.id(),
                    describe(Some(st)),
                    dir.join("logs/world.log").display()
                ));
                break;
            }
        }
        if waiting.elapsed() > launch.startup_timeout {
            failure = Some(format!("the world did not create its services within {:?}", launch.startup_timeout));
        } else if !ipc::pause(&node, Duration::from_millis(5)) {
            failure = Some("interrupted (SIGINT/SIGTERM): every process was stopped".into());
        }
    }
    // the recorder connects before the robots start: it sees the first tick
    let mut recorder: Option<Proc> = None;
    let mut recording_note = String::new();
    if failure.is_none() {
        if s.run.record {
            match start_recorder(&launch, &dir, &tag, &prefix, &node) {
                Ok(p) => {
                    started_event(&mut events, &p);
                    recorder = Some(p);
                }
                Err(why) => {
                    recording_note = format!("not recorded: {why}");
                    eprintln!("swarm: {recording_note}; the run goes on");
                }
            }
        } else {
            recording_note = "not recorded (run.record = false / --no-record)".into();
        }
    }
    let robots = s.herding.leaders + s.herding.followers;
    for id in 0..robots {
        if failure.is_some() {
            break;
        }
        let role = if id < s.herding.leaders { "leader" } else { "follower" };
        match spawn(role, id, &["--id".to_string(), id.to_string()]) {
            Ok(p) => {
                started_event(&mut events, &p);
                procs.push(p);
            }
            Err(e) => failure = Some(e),
        }
    }

    // watch
    let mut restarts: std::collections::HashMap<(&'static str, usize), Vec<Instant>> = std::collections::HashMap::new();
    let mut pending: Vec<(Instant, &'static str, usize, u32)> = vec![];
    let mut total_restarts = 0u64;
    let mut kill_rng = agents::rng::Rng::derive(agents::rng::Stream::Policy, s.seed, u64::MAX, 0);
    let mut next_kill = Instant::now() + Duration::from_millis(500);
    let mut next_memory = Instant::now() + Duration::from_millis(300);
    let mut memory: Option<(f64, f64)> = None;
    let mut memory_turn = 0usize;
    let mut progress_sub = None;
    let mut world_ended: Option<Instant> = None;
    while failure.is_none() {
        if s.run.training {
            if progress_sub.is_none() {
                progress_sub = ipc::progress_subscriber(&node, &names);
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
        if !ipc::pause(&node, Duration::from_millis(20)) {
            failure = Some("interrupted (SIGINT/SIGTERM): every process was stopped".into());
            break;
        }
        // reap, decide restarts
        let now = Instant::now();
        let exited = reap(&mut procs);
        if exited.iter().any(|(_, st)| !st.success()) {
            // a process that died holds places in the run's services with its ports: free them
            // (for its restart, and so that the recorder sees a dead world go). Not for the
            // processes that ended well: they removed their own, and a walk over every node
            // for each of a thousand robots stopping would be a million lookups.
            ns.remove_dead_nodes();
        }
        for (k, st) in exited {
            let (role, id, pid) = (procs[k].role, procs[k].id, procs[k].child.id());
            let level = if st.success() { crate::msg::EVENT_INFO } else { crate::msg::EVENT_WARN };
            events.emit(level, role, id, pid, "exited", format!("{role} {id} (pid {pid}) ended with {}", describe(Some(st))));
            if role == "world" {
                world_ended = Some(now);
                if !st.success() {
                    failure = Some(format!(
                        "the world process (pid {pid}) ended with {}; see {}",
                        describe(Some(st)),
                        dir.join("logs/world.log").display()
                    ));
                }
                continue;
            }
            // the run's normal end; a learner ends on its own once every episode is fitted,
            // which may be a moment before the world does
            if st.success() && (world_ended.is_some() || role == "learner") {
                continue;
            }
            let policy = if role == "learner" { s.restart.learner } else { s.restart.robot };
            // a training leader holds open transitions that a new process would not have
            let stateful_leader = s.run.training && role == "leader";
            let wants = !stateful_leader
                && match policy.policy {
                    RestartKind::Never => false,
                    RestartKind::OnFailure => !st.success(),
                    RestartKind::Always => true,
                };
            let history = restarts.entry((role, id)).or_default();
            history.retain(|t: &Instant| now.duration_since(*t) < Duration::from_secs(policy.window_s));
            let log = if role == "learner" { "logs/learner.log".to_string() } else { format!("logs/{role}{id}.log") };
            if wants && (history.len() as u32) < policy.max {
                let backoff = Duration::from_millis(policy.backoff_ms.saturating_mul(1 << history.len().min(16)));
                history.push(now);
                let text = format!("{role} {id} (pid {pid}) ended with {}; restarting in {backoff:?}", describe(Some(st)));
                events.emit(crate::msg::EVENT_WARN, role, id, pid, "restarting", text);
                pending.push((now + backoff, role, id, history.len() as u32));
            } else if role == "learner" || !st.success() {
                let why = if wants {
                    format!(" and was restarted {} times within {} s, the most allowed", history.len(), policy.window_s)
                } else {
                    String::new()
                };
                let what = if role == "learner" { "the learner process".to_string() } else { format!("{role} {id}") };
                failure = Some(format!(
                    "{what} (pid {pid}) ended with {}{why} before the run finished; see {}",
                    describe(Some(st)),
                    dir.join(log).display()
                ));
            }
        }
        // restarts that are due
        let mut k = 0;
        while k < pending.len() {
            if pending[k].0 <= now && failure.is_none() {
                let (_, role, id, incarnation) = pending.remove(k);
                let mut args = vec!["--incarnation".to_string(), incarnation.to_string()];
                if role != "learner" {
                    args.extend(["--id".to_string(), id.to_string()]);
                } else if let Some(r) = &launch.resume {
                    // used only when this run has written no checkpoint of its own yet
                    args.extend(["--resume".to_string(), r.display().to_string()]);
                }
                match spawn(role, id, &args) {
                    Ok(p) => {
                        let text = format!("{role} {id} restarted as pid {} (restart {incarnation})", p.child.id());
                        events.emit(crate::msg::EVENT_WARN, role, id, p.child.id(), "restarted", text);
                        procs.push(p);
                        total_restarts += 1;
                    }
                    Err(e) => failure = Some(e),
                }
            } else {
                k += 1;
            }
        }
        // random kills (fault injection): a Poisson process over wall time
        if s.run.kill_rate_hz > 0.0 && world_ended.is_none() && now >= next_kill {
            let live: Vec<usize> =
                (0..procs.len()).filter(|&k| procs[k].status.is_none() && procs[k].role != "world" && procs[k].role != "learner").collect();
            if !live.is_empty() {
                let victim = &procs[live[kill_rng.below(live.len())]];
                let (role, id, pid) = (victim.role, victim.id, victim.child.id());
                events.emit(crate::msg::EVENT_WARN, role, id, pid, "fault", format!("fault injection: SIGKILL to {role} {id} (pid {pid})"));
                signal(pid, libc::SIGKILL);
            }
            next_kill = now + Duration::from_secs_f64(-(1.0 - kill_rng.uniform()).ln() / s.run.kill_rate_hz);
        }
        // memory per robot process, sampled once a second on a few robots in turn: the kernel
        // walks every page table for smaps_rollup, and doing that for a thousand robots a
        // second took 7 % of the CPU the ticks need (the summary's figure is the robots' own,
        // taken at the stop; this is the fallback)
        if now >= next_memory {
            next_memory = now + Duration::from_secs(1);
            let live: Vec<u32> =
                procs.iter().filter(|p| p.status.is_none() && (p.role == "leader" || p.role == "follower")).map(|p| p.child.id()).collect();
            let picked: Vec<u32> = (0..live.len().min(MEMORY_SAMPLES)).map(|k| live[(memory_turn + k) % live.len()]).collect();
            memory_turn += MEMORY_SAMPLES;
            let samples: Vec<(f64, f64)> = picked.iter().filter_map(|&pid| memory_kib(pid)).collect();
            if !samples.is_empty() {
                let n = samples.len() as f64;
                memory =
                    Some((samples.iter().map(|m| m.0).sum::<f64>() / n / 1024.0, samples.iter().map(|m| m.1).sum::<f64>() / n / 1024.0));
            }
        }
        // the run is over once the world is done and (training) the learner wrote its files
        let learner_running = procs.iter().any(|p| p.role == "learner" && p.status.is_none());
        if let Some(t) = world_ended {
            if !learner_running {
                break;
            }
            if t.elapsed() > Duration::from_secs(120) {
                failure = Some("the learner did not finish within 120 s of the world's end".into());
            }
        }
    }
    match &failure {
        Some(f) => events.emit(crate::msg::EVENT_ERROR, "supervisor", 0, std::process::id(), "failed", format!("the run fails: {f}")),
        None => events.emit(crate::msg::EVENT_INFO, "supervisor", 0, std::process::id(), "finished", "the run finished".into()),
    }
    stop_all(&mut procs);
    let (recording, recorder_stats) = match recorder.as_mut() {
        Some(r) => {
            let (recording, stats, note) = finish_recorder(r, &dir, failure.is_some());
            recording_note = note;
            procs.push(recorder.take().expect("the recorder is there"));
            (recording, stats)
        }
        None => (None, None),
    };
    // every port of the supervisor goes before its node: only then is the namespace unused
    drop(progress_sub);
    let events_summary = std::mem::take(&mut events.summary);
    drop(events);
    drop(node);
    let stats: WorldStats =
        std::fs::read_to_string(dir.join("world-stats.json")).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
    let learner: crate::learner::LearnerStats =
        std::fs::read_to_string(dir.join("learner-stats.json")).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
    let robot_stats: Vec<crate::robot::RobotStats> = (0..s.herding.leaders + s.herding.followers)
        .filter_map(|i| std::fs::read_to_string(dir.join(format!("robot{i}-stats.json"))).ok())
        .filter_map(|t| serde_json::from_str::<crate::robot::RobotStats>(&t).ok())
        .collect();
    // memory as every robot measured it when the world said stop; else the live samples
    let at_stop: Vec<(f64, f64)> = robot_stats.iter().filter_map(|r| Some((r.rss_kib?, r.pss_kib?))).collect();
    if !at_stop.is_empty() {
        let n = at_stop.len() as f64;
        memory = Some((at_stop.iter().map(|m| m.0).sum::<f64>() / n / 1024.0, at_stop.iter().map(|m| m.1).sum::<f64>() / n / 1024.0));
    }
    // followers send no transitions: summing over every robot is summing over the leaders
    let transitions_sent: u64 = robot_stats.iter().map(|r| r.transitions_sent).sum();
    let transitions_resent: u64 = robot_stats.iter().map(|r| r.transitions_resent).sum();
    let transitions_received: u64 = learner.transitions_received.iter().sum();
    if s.run.training && failure.is_none() && transitions_sent != transitions_received {
        failure = Some(format!("TRANSITIONS LOST: leaders sent {transitions_sent}, the learner received {transitions_received}"));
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
    let summary = Summary {
        status: failure.clone().unwrap_or_else(|| "ok".into()),
        run_dir: dir.clone(),
        service_prefix: prefix,
        namespace: tag,
        processes: procs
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
        wall_s: started.elapsed().as_secs_f64(),
        shm_left,
        transitions_sent,
        transitions_received,
        transitions_refused: learner.refused,
        episodes_fitted: learner.episodes_fitted,
        qnet: learner.qnet.clone(),
        checkpoint: learner.checkpoints.last().cloned(),
        restarts: total_restarts,
        events: events_summary,
        stale_commands: stats.stale_commands,
        rss_mib: memory.map(|m| m.0),
        pss_mib: memory.map(|m| m.1),
        transitions_resent,
        recording,
        recording_note,
        recorder: recorder_stats,
    };
    let text = serde_json::to_string_pretty(&summary).map_err(|e| fail(format!("summary: {e}"), d))?;
    agents::write_atomic(&dir.join("summary.json"), text.as_bytes()).map_err(|e| fail(format!("cannot write summary.json: {e}"), d))?;
    match failure {
        None => Ok(summary),
        Some(m) => Err(fail(m, d)),
    }
}

/// Starts `swarm-recorder` for the run and waits until its ports are open (it writes
/// `recorder.ready`); its output goes to `logs/recorder.log`. An error says why there is no
/// recording (the run goes on without one).
fn start_recorder(launch: &Launch, dir: &Path, tag: &str, prefix: &str, node: &iceoryx2::prelude::Node<ipc::Svc>) -> Result<Proc, String> {
    let exe = recorder_exe(launch);
    if !exe.is_file() {
        return Err(format!(
            "no recorder binary at {} (build it with `cargo build --release --workspace`; the first build of rerun takes about 15 min)",
            exe.display()
        ));
    }
    let log = std::fs::File::create(dir.join("logs/recorder.log")).map_err(|e| format!("cannot create logs/recorder.log: {e}"))?;
    let log2 = log.try_clone().map_err(|e| e.to_string())?;
    let ready = dir.join("recorder.ready");
    let mut cmd = Command::new(&exe);
    cmd.arg("--run-dir")
        .arg(dir)
        .arg("--ns")
        .arg(tag)
        .arg("--prefix")
        .arg(prefix)
        .arg("--trajectory-every")
        .arg(launch.scenario.run.record_every.to_string())
        .arg("--ready-file")
        .arg(&ready);
    cmd.die_with_parent();
    if launch.record.viewer {
        cmd.arg("--viewer");
    }
    if let Some(url) = &launch.record.connect {
        cmd.arg("--connect").arg(url);
    }
    let child = cmd
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log2)
        .spawn()
        .map_err(|e| format!("cannot start the recorder ({}): {e}", exe.display()))?;
    let mut p = Proc { role: "recorder", id: 0, child, status: None };
    let started = Instant::now();
    while !ready.exists() {
        if let Ok(Some(st)) = p.child.try_wait() {
            p.status = Some(st);
            return Err(format!(
                "the recorder ended with {} while starting; see {}",
                describe(Some(st)),
                dir.join("logs/recorder.log").display()
            ));
        }
        if started.elapsed() > Duration::from_secs(60) || !ipc::pause(node, Duration::from_millis(5)) {
            signal(p.child.id(), libc::SIGKILL);
            let _ = p.child.wait();
            return Err(format!("the recorder did not connect within 60 s; see {}", dir.join("logs/recorder.log").display()));
        }
    }
    Ok(p)
}

/// Lets the recorder finish the recording once the run's processes are gone: it ends on the
/// world's stop state (and, training, on the learner's last progress); one that is still
/// running 10 s later (at once when the run `failed`) gets SIGTERM, on which it records what
/// it has and closes the file properly, and is killed only after another 60 s. Returns the
/// recording, the recorder's statistics and how to open it.
fn finish_recorder(r: &mut Proc, dir: &Path, failed: bool) -> (Option<PathBuf>, Option<serde_json::Value>, String) {
    let wait = |r: &mut Proc, d: Duration| {
        let until = Instant::now() + d;
        while Instant::now() < until {
            if let Ok(Some(st)) = r.child.try_wait() {
                r.status = Some(st);
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        false
    };
    let grace = if failed { Duration::ZERO } else { Duration::from_secs(10) };
    if r.status.is_none() && !wait(r, grace) {
        if !failed {
            eprintln!("swarm: the recorder is still writing 10 s after the run; asking it to close the recording");
        }
        signal(r.child.id(), libc::SIGTERM);
        if !wait(r, Duration::from_secs(60)) {
            let _ = r.child.kill();
            r.status = r.child.wait().ok();
        }
    }
    let file = crate::supervisor::recording_path(dir);
    let stats = std::fs::read_to_string(file.with_extension("stats.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    let ok = r.status.is_some_and(|s| s.success());
    if file.is_file() {
        let shown = std::path::absolute(&file).unwrap_or(file.clone());
        let mut note = format!(
            "open it with `rerun {}` (the viewer of rerun {RERUN_VERSION}: pip install rerun-sdk=={RERUN_VERSION}, or cargo install rerun-cli --version {RERUN_VERSION} --locked)",
            shown.display()
        );
        if !ok {
            note = format!("the recorder ended with {} (see logs/recorder.log); {note}", describe(r.status));
        }
        // a viewer that never came up or went away (`--viewer` where no window can open, a
        // closed viewer): the file is complete, the stream is not
        if let Some(e) = stats.as_ref().and_then(|s: &serde_json::Value| s["flush_error"].as_str()) {
            note = format!("{note}; the live stream to the viewer failed: {e}");
        }
        (Some(file), stats, note)
    } else {
        (None, stats, format!("the recorder wrote no file ({}); see {}", describe(r.status), dir.join("logs/recorder.log").display()))
    }
}

/// The recording of a run folder.
pub fn recording_path(dir: &Path) -> PathBuf {
    dir.join("recording.rrd")
}

/// SIGTERM to every live child, SIGKILL to those still running 2 s later, then reap all.
fn stop_all(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        if p.status.is_none() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
            } else {
                signal(p.child.id(), libc::SIGTERM);
            }
        }
    }
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let mut running = 0;
        for p in procs.iter_mut() {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(st)) => p.status = Some(st),
                    _ => running += 1,
                }
            }
        }
        if running == 0 {
            return;
        }
        if Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for p in procs.iter_mut() {
        if p.status.is_none() {
            let _ = p.child.kill();
            p.status = p.child.wait().ok();
        }
    }
}
