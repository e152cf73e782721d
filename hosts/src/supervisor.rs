//! The supervisor's side of the hosts: one zenoh session bound to what `[hosts]` names, the
//! agents joined and handed the run, robots started and signalled through them, their exits as
//! the agents report them, the world host's relay, and at the end the robots' files.
//!
//! Nothing a host says can grow what the supervisor holds without bound or reach beyond that
//! host: a report names its host by its key, which only that host may publish on (the
//! session's access control); answers are taken only to requests the supervisor made; files
//! only of the host's own robots and relay, each under [`MAX_FILE`]; a second agent of a name
//! already in the run is told to leave. Every message to a host goes through that host's own
//! queue ([`Outbox`]), so that one host that stops reading holds up no other.

use crate::credentials::{self, Credentials, HostSpec, SUPERVISOR};
use crate::relay::{RelayStats, WorldRelay, WorldSide};
use crate::session::{self, ctl_key, Endpoints, Role, REPORT_KEYS};
use crate::wire::{self, FromHost, ToHost};
use runtime::child::ChildArgs;
use runtime::rundir::RunDir;
use runtime::supervisor::remote::{Hosts, RemoteChild, RemoteRun};
use std::collections::HashMap;
use std::os::unix::process::ExitStatusExt;
use std::process::ExitStatus;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// The most bytes of one file a host may hand over.
pub const MAX_FILE: usize = 16 << 20;

/// The most bytes of files one host may hand over in all.
pub const MAX_FILES: usize = 64 << 20;

/// The shortest time a message to a host may wait for room before the host's link is closed.
const STALL: Duration = Duration::from_secs(5);

/// The most refusals of a host's files said.
const MAX_SAID: usize = 64;

/// The most news kept between two reads of them.
const MAX_NEWS: usize = 256;

/// How long an agent's greetings may stop before another of its name takes its place.
const TAKE_OVER: Duration = Duration::from_millis(1000);

/// How long a second agent of a name greets beside the first before it is told to leave.
const DUPLICATE: Duration = Duration::from_millis(2000);

/// The agent the supervisor speaks with for a host.
#[derive(Debug, Clone, Copy)]
struct Agent {
    instance: u64,
    pid: u32,
    last_hello: Instant,
}

/// One robot host as the supervisor knows it.
#[derive(Debug)]
struct HostState {
    name: String,
    last_heard: Option<Instant>,
    agent: Option<Agent>,
    /// Another agent of the same name that greets: since when, and told to leave already.
    rival: Option<(Agent, Instant, bool)>,
    ready: Option<Result<(), String>>,
    /// Spawn requests sent and not answered yet.
    pending: Vec<u64>,
    spawned: HashMap<u64, Result<u32, String>>,
    /// How the robots started there ended, by the number of the request that started them.
    exits: HashMap<u64, i32>,
    /// The files it may hand over (the statistics and logs of its robots, its relay's
    /// statistics) and what came of each (none: nothing yet).
    owned: HashMap<String, Option<Vec<u8>>>,
    /// Bytes of files taken from it.
    file_bytes: usize,
    /// The refusals of its files said already (each said once, at most [`MAX_SAID`]).
    said: std::collections::HashSet<String>,
    bye: bool,
    lost: bool,
    /// Why it cannot take part (another protocol).
    broken: Option<String>,
    /// What it is sent to join the run (again, when a new agent comes up in its place).
    join: Option<ToHost>,
    /// The requests that started robots there.
    started: Vec<u64>,
}

impl HostState {
    fn new(name: String, owned: Vec<String>) -> Self {
        Self {
            name,
            last_heard: None,
            agent: None,
            rival: None,
            ready: None,
            pending: vec![],
            spawned: HashMap::new(),
            exits: HashMap::new(),
            owned: owned.into_iter().map(|f| (f, None)).collect(),
            file_bytes: 0,
            said: std::collections::HashSet::new(),
            bye: false,
            lost: false,
            broken: None,
            join: None,
            started: vec![],
        }
    }
}

#[derive(Debug, Default)]
struct Shared {
    hosts: Vec<HostState>,
    news: Vec<String>,
    /// Messages for the agents, taken by [`on_report`]'s caller to its outboxes.
    replies: Vec<(usize, u64, ToHost)>,
}

impl Shared {
    fn news(&mut self, text: String) {
        if self.news.len() < MAX_NEWS {
            self.news.push(text);
        }
    }
}

/// The files robot host `robots` may hand over: its robots' statistics and logs, its relay's.
fn owned_files(host: &str, robots: &[usize], leaders: usize) -> Vec<String> {
    let mut f = vec![format!("relay-{host}-stats.json")];
    for &r in robots {
        f.push(format!("robot{r}-stats.json"));
        f.push(format!("logs/{}{r}.log", if r < leaders { "leader" } else { "follower" }));
    }
    f
}

/// One host's queue of messages: a thread of its own puts them, so that a host whose link is
/// congested holds up only its own messages; when its queue is full, what does not fit is
/// dropped (the host is then lost, and a lost host needs no more words).
struct Outbox {
    tx: Option<std::sync::mpsc::SyncSender<(Vec<u8>, CongestionControl)>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Outbox {
    fn new(session: &zenoh::Session, host: &str) -> Result<Self, String> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<u8>, CongestionControl)>(64);
        let (session, key, name) = (session.clone(), ctl_key(host), host.to_string());
        let thread = std::thread::Builder::new()
            .name(format!("hosts-to-{host}"))
            .spawn(move || {
                for (m, cc) in rx {
                    // at the tick's own priority, as the agents' reports
                    let put = session.put(key.clone(), m).congestion_control(cc);
                    if let Err(e) = put.priority(zenoh::qos::Priority::RealTime).express(true).wait() {
                        tracing::warn!("hosts: cannot send to {name}: {e}");
                    }
                }
            })
            .map_err(|e| format!("cannot start the queue of host {host}: {e}"))?;
        Ok(Self { tx: Some(tx), thread: Some(thread) })
    }

    fn send(&self, to: u64, m: &ToHost) {
        // a keep-alive is dropped where a link is congested, rather than wait: another comes in
        // 0.2 s, and a twin of the host that subscribed to its key and stopped reading holds up
        // only itself (everything else is asked again, or waits its turn)
        let cc = if matches!(m, ToHost::Alive) { CongestionControl::Drop } else { CongestionControl::Block };
        if let Some(tx) = &self.tx {
            let _ = tx.try_send((wire::encode(&(to, m)), cc));
        }
    }
}

impl Drop for Outbox {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Every host's outbox, in the order of `[[hosts.remote]]`.
type Outboxes = Arc<Vec<Outbox>>;

type Board = Arc<(Mutex<Shared>, Condvar)>;

/// How long a request to a host waits for its answer before it is sent again (and the end of a
/// run for the host's goodbye).
const SPAWN_AGAIN: Duration = Duration::from_secs(2);

/// The robot hosts of a run.
pub struct RemoteHosts {
    session: zenoh::Session,
    outboxes: Outboxes,
    board: Board,
    run: RemoteRun,
    seq: Mutex<u64>,
    relay: Mutex<Option<WorldRelay>>,
    stop: Arc<AtomicBool>,
    alive: Mutex<Option<std::thread::JoinHandle<()>>>,
    _reports: zenoh::pubsub::Subscriber<()>,
}

/// Sends `m` to the agent host `k` speaks with (nothing before it has one).
fn send(board: &Board, outboxes: &Outboxes, k: usize, m: &ToHost) {
    let to = board.0.lock().ok().and_then(|s| s.hosts.get(k).and_then(|h| h.agent.map(|a| a.instance)));
    if let (Some(to), Some(o)) = (to, outboxes.get(k)) {
        o.send(to, m);
    }
}

/// The messages [`on_report`] left for the agents, sent.
fn flush_replies(board: &Board, outboxes: &Outboxes) {
    let replies = board.0.lock().map_or(vec![], |mut s| std::mem::take(&mut s.replies));
    for (k, to, m) in replies {
        if let Some(o) = outboxes.get(k) {
            o.send(to, &m);
        }
    }
}

/// The credentials of the run: made ahead (`[hosts] credentials`, checked against the
/// scenario's hosts) or made now into the run folder's `hosts/`.
fn credentials(run: &RemoteRun) -> Result<(Credentials, std::path::PathBuf), String> {
    let h = run.scenario.hosts.clone().unwrap_or_default();
    let names: Vec<&str> = h.remote.iter().map(|r| r.name.as_str()).collect();
    let link = h.transport;
    match &run.credentials {
        Some(dir) => {
            let c = credentials::read(&credentials::file_of(dir, SUPERVISOR))?;
            let mut have = c.hosts();
            have.sort_unstable();
            let mut want = names.clone();
            want.sort_unstable();
            if c.name != SUPERVISOR || have != want {
                return Err(format!(
                    "the credentials in {} are for the hosts {have:?}, the scenario names {want:?}: make them again with `swarm credentials`",
                    dir.display()
                ));
            }
            if c.link != link {
                return Err(format!(
                    "the credentials in {} are for {}, the scenario's hosts.transport is {}",
                    dir.display(),
                    c.link.scheme(),
                    link.scheme()
                ));
            }
            Ok((c, dir.clone()))
        }
        None => {
            let specs: Vec<HostSpec> = h.remote.iter().map(|r| HostSpec { name: r.name.clone(), listens: r.endpoint.is_some() }).collect();
            let run_name = run.dir.name().unwrap_or_else(|| run.tag.clone());
            let (sup, hosts) = credentials::make(&run_name, &specs, link)?;
            let dir = run.dir.credentials();
            credentials::write_all(&dir, &sup, &hosts)?;
            Ok((sup, dir))
        }
    }
}

/// `swarm credentials`: the credentials of the scenario's hosts, made into `out`.
pub fn make_credentials(scenario: &runtime::scenario::Scenario, out: &std::path::Path) -> Result<(), String> {
    let h = scenario.hosts.clone().unwrap_or_default();
    let specs: Vec<HostSpec> = h.remote.iter().map(|r| HostSpec { name: r.name.clone(), listens: r.endpoint.is_some() }).collect();
    let set = out.file_name().map_or_else(|| "credentials".into(), |n| n.to_string_lossy().to_string());
    let (sup, hosts) = credentials::make(&set, &specs, h.transport)?;
    credentials::write_all(out, &sup, &hosts)?;
    for c in &hosts {
        eprintln!("host {}: swarm host --secret {} ...", c.name, credentials::file_of(out, &c.name).display());
    }
    eprintln!("the scenario's [hosts] credentials = {:?}", out.display().to_string());
    Ok(())
}

/// Waits on the board until `done` says so or `timeout` passes; what `done` returned last.
fn wait_on<T>(board: &Board, timeout: Duration, mut done: impl FnMut(&mut Shared) -> Option<T>) -> Option<T> {
    let (lock, cv) = &**board;
    let until = Instant::now() + timeout;
    let mut g = lock.lock().ok()?;
    loop {
        if let Some(v) = done(&mut g) {
            return Some(v);
        }
        let now = Instant::now();
        // SIGINT/SIGTERM to the supervisor ends every wait for the hosts
        if now >= until || runtime::transport::termination_requested() {
            return None;
        }
        g = cv.wait_timeout(g, (until - now).min(Duration::from_millis(50))).ok()?.0;
    }
}

/// Connects the run's hosts: makes (or takes) their credentials, binds the scenario's
/// `listen` endpoints, connects to the hosts that listen, waits for every agent's greeting,
/// hands each the run and waits until its services exist.
pub fn connect(run: &RemoteRun) -> Result<RemoteHosts, String> {
    let hosts_params = run.scenario.hosts.clone().unwrap_or_default();
    let names: Vec<String> = hosts_params.remote.iter().map(|h| h.name.clone()).collect();
    let ends = endpoints(run, &hosts_params);
    if session::low_latency() {
        let poses = run.placement.len() * run.scenario.run.arenas.clamp(1, runtime::msg::MAX_ARENAS);
        session::fits_low_latency(wire::state_bytes(poses))?;
    }
    let (creds, creds_dir) = credentials(run)?;
    let session = session::open_as(&ends, &creds, Role::Supervisor).map_err(|e| {
        if ends.connect.is_empty() {
            e
        } else {
            format!("{e} (connecting to {})", ends.connect.join(", "))
        }
    })?;
    let leaders = run.scenario.herding.leaders;
    let robots_of = |k: usize| -> Vec<usize> { (0..run.placement.len()).filter(|&r| run.placement[r] == Some(k)).collect() };
    let board: Board = Arc::new((
        Mutex::new(Shared {
            hosts: names.iter().enumerate().map(|(k, n)| HostState::new(n.clone(), owned_files(n, &robots_of(k), leaders))).collect(),
            ..Default::default()
        }),
        Condvar::new(),
    ));
    let outboxes: Outboxes = Arc::new(names.iter().map(|n| Outbox::new(&session, n)).collect::<Result<Vec<_>, _>>()?);
    let (b2, o2) = (board.clone(), outboxes.clone());
    let reports = session
        .declare_subscriber(REPORT_KEYS)
        .callback(move |sample| {
            on_report(&b2, sample.key_expr().as_str(), &sample.payload().to_bytes());
            flush_replies(&b2, &o2);
        })
        .wait()
        .map_err(|e| format!("cannot subscribe to the hosts' reports: {e}"))?;
    await_greetings(&board, run, &names, &creds_dir)?;
    let deadline_ms = batch_deadline_ms(run, &hosts_params);
    let scenario_text = std::fs::read_to_string(run.dir.scenario()).map_err(|e| format!("cannot read the run's scenario.toml: {e}"))?;
    let run_name = run.dir.name().unwrap_or_else(|| run.tag.clone());
    let join = |k: usize| ToHost::Join {
        run: run_name.clone(),
        tag: format!("{}h{k}", run.tag),
        prefix: run.prefix.clone(),
        scenario: scenario_text.clone(),
        robots: robots_of(k),
        batch_deadline_ms: deadline_ms,
    };
    if let Ok(mut s) = board.0.lock() {
        for (k, h) in s.hosts.iter_mut().enumerate() {
            h.join = Some(join(k));
        }
    }
    hand_over(&board, &outboxes, &names, &join)?;
    let stop = Arc::new(AtomicBool::new(false));
    let alive = {
        let (board, outboxes, stop) = (board.clone(), outboxes.clone(), stop.clone());
        let silence = hosts_params.host_silence();
        std::thread::Builder::new()
            .name("hosts-alive".into())
            .spawn(move || keep_alive(&board, &outboxes, &stop, silence))
            .map_err(|e| format!("cannot start the hosts' watch: {e}"))?
    };
    Ok(RemoteHosts {
        session,
        outboxes,
        board,
        run: run.clone(),
        seq: Mutex::new(0),
        relay: Mutex::new(None),
        stop,
        alive: Mutex::new(Some(alive)),
        _reports: reports,
    })
}

/// What the supervisor's session binds and connects to.
fn endpoints(run: &RemoteRun, hosts_params: &runtime::scenario::HostsParams) -> Endpoints {
    Endpoints {
        listen: hosts_params.listen.clone(),
        connect: hosts_params.remote.iter().filter_map(|h| h.endpoint.clone()).collect(),
        connect_timeout_ms: run.join_timeout.as_millis() as u64,
        // a link blocked this long is closed: no shorter than 5 s (zenoh's own), as a loaded
        // host may be slow to read for a second or two without being gone
        stall_ms: hosts_params.host_silence().max(STALL).as_millis() as u64,
    }
}

/// How long a robot host's relay waits for its robots' commands: the scenario's, or nine
/// tenths of the world's deadline (its period in real time).
fn batch_deadline_ms(run: &RemoteRun, hosts_params: &runtime::scenario::HostsParams) -> u64 {
    match hosts_params.batch_deadline_ms {
        0 => {
            let world = match run.scenario.run.mode {
                runtime::scenario::Mode::LockStep => run.scenario.run.tick_deadline_ms as f64,
                runtime::scenario::Mode::RealTime => 1000.0 / run.scenario.run.rate_hz,
            };
            ((world * 0.9) as u64).max(1)
        }
        ms => ms,
    }
}

/// Waits until every host's agent greeted (its agent repeats its greeting every 200 ms), or
/// says in one line which did not and how to start them.
fn await_greetings(board: &Board, run: &RemoteRun, names: &[String], creds_dir: &std::path::Path) -> Result<(), String> {
    let hosts_params = run.scenario.hosts.clone().unwrap_or_default();
    let joined = wait_on(board, run.join_timeout, |s| {
        if let Some(h) = s.hosts.iter().find(|h| h.broken.is_some()) {
            return Some(Err(format!("host {}: {}", h.name, h.broken.clone().unwrap_or_default())));
        }
        s.hosts.iter().all(|h| h.agent.is_some()).then_some(Ok(()))
    });
    if joined.is_none() && runtime::transport::termination_requested() {
        return Err("interrupted (SIGINT/SIGTERM) while waiting for the hosts".into());
    }
    if let Some(Err(e)) = joined {
        return Err(e);
    }
    if joined.is_none() {
        let missing: Vec<String> = board
            .0
            .lock()
            .map_or_else(|_| names.to_vec(), |s| s.hosts.iter().filter(|h| h.agent.is_none()).map(|h| h.name.clone()).collect());
        let file = credentials::file_of(creds_dir, "NAME");
        let how = match hosts_params.listen.first() {
            Some(ep) => format!("`swarm host --connect {ep} --secret {}`", file.display()),
            None => format!("`swarm host --listen ENDPOINT --secret {}` at the host's endpoint", file.display()),
        };
        return Err(format!(
            "host(s) {} did not answer within {:.0} s (start each with {how}; a host without its credentials of this run is refused)",
            missing.join(", "),
            run.join_timeout.as_secs_f64()
        ));
    }
    Ok(())
}

/// Hands every host the run (`join(k)` for host k), again until each answered, and fails in
/// one line for a host that refused it or did not answer within 60 s.
fn hand_over(board: &Board, outboxes: &Outboxes, names: &[String], join: &dyn Fn(usize) -> ToHost) -> Result<(), String> {
    // a host joins once its agent has seen the request: sent again until every host answered
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let pending: Vec<usize> = board.0.lock().map_or(vec![], |s| (0..names.len()).filter(|&k| s.hosts[k].ready.is_none()).collect());
        if pending.is_empty() {
            break;
        }
        if runtime::transport::termination_requested() {
            return Err("interrupted (SIGINT/SIGTERM) while the hosts joined".into());
        }
        if Instant::now() >= until {
            let who: Vec<&str> = pending.iter().map(|&k| names[k].as_str()).collect();
            return Err(format!("host(s) {} did not take the run within 60 s", who.join(", ")));
        }
        for &k in &pending {
            send(board, outboxes, k, &join(k));
        }
        wait_on(board, Duration::from_millis(500), |s| pending.iter().all(|&k| s.hosts[k].ready.is_some()).then_some(()));
    }
    if let Ok(s) = board.0.lock() {
        for h in &s.hosts {
            if let Some(Err(why)) = &h.ready {
                return Err(format!("host {} refused the run: {why}", h.name));
            }
        }
    }
    Ok(())
}

/// A greeting: the agent the host speaks with, a new one in its place, or a second of its name.
fn on_hello(s: &mut Shared, k: usize, instance: u64, pid: u32, joined: bool) {
    let now = Instant::now();
    let me = Agent { instance, pid, last_hello: now };
    let h = &mut s.hosts[k];
    let current = match h.agent.as_mut() {
        None => {
            h.agent = Some(me);
            return;
        }
        Some(a) if a.instance == instance => {
            a.last_hello = now;
            a.pid = pid;
            return;
        }
        Some(a) => *a,
    };
    // another agent of this name: it takes the place of one that fell silent (the host was
    // restarted), and is told to leave if the first goes on greeting beside it
    if current.last_hello.elapsed() >= TAKE_OVER {
        let had_joined = h.ready.is_some();
        h.agent = Some(me);
        h.rival = None;
        if had_joined && !joined {
            // its robots are gone; the run is handed to it again and its robots restart by
            // their policy
            h.ready = None;
            for &q in &h.started {
                h.exits.entry(q).or_insert(libc::SIGKILL);
            }
            let text = format!("host {} has a new agent: its robots count as killed and restart by the robots' policy", h.name);
            s.news(text);
        }
        return;
    }
    let first_seen = match &mut h.rival {
        Some((a, since, _)) if a.instance == instance => {
            a.last_hello = now;
            *since
        }
        _ => {
            h.rival = Some((me, now, false));
            now
        }
    };
    if first_seen.elapsed() >= DUPLICATE {
        if let Some((a, _, told)) = h.rival.as_mut() {
            if !*told {
                *told = true;
                let text = format!(
                    "a second agent named {} (pid {}) greets beside the one in the run (pid {}): it was told to leave",
                    h.name, a.pid, current.pid
                );
                s.replies.push((k, a.instance, ToHost::Duplicate { of_pid: current.pid }));
                s.news(text);
            }
        }
    }
}

/// A part of a file a host hands over: taken when the host owns the file, the parts come in
/// order and the file and the host's files stay under their caps.
fn on_file(s: &mut Shared, k: usize, name: String, at: u64, bytes: Vec<u8>) {
    let h = &mut s.hosts[k];
    let why = match h.owned.get_mut(&name).map(|f| f.get_or_insert_with(Vec::new)) {
        None => Some(("not its own", format!("host {} sent a file that is not its own ({name:?}); not written", h.name))),
        Some(f) if f.len() as u64 != at => {
            Some(("out of order", format!("host {} sent a part of {name} out of order; not written", h.name)))
        }
        Some(f) if f.len() + bytes.len() > MAX_FILE || h.file_bytes + bytes.len() > MAX_FILES => Some((
            "too much",
            format!(
                "host {} sent more of {name} than a host may ({} MiB a file, {} MiB in all); the rest is not written",
                h.name,
                MAX_FILE >> 20,
                MAX_FILES >> 20
            ),
        )),
        Some(f) => {
            h.file_bytes += bytes.len();
            f.extend_from_slice(&bytes);
            None
        }
    };
    // each refusal said once per file and kind
    if let Some((kind, w)) = why {
        if h.said.len() < MAX_SAID && h.said.insert(format!("{kind} {name}")) {
            eprintln!("swarm: {w}");
        }
    }
}

/// An agent's message: `key` names the host (only that host may publish on it).
fn on_report(board: &Board, key: &str, bytes: &[u8]) {
    let Some(name) = key.strip_prefix("swarm/report/") else { return };
    let (lock, cv) = &**board;
    let Ok(mut s) = lock.lock() else { return };
    let Some(k) = s.hosts.iter().position(|h| h.name == name) else { return };
    let (from, m) = match wire::decode::<(u64, FromHost)>(bytes) {
        Ok(m) => m,
        Err(e) => {
            match wire::protocol_of(bytes) {
                Some(v) if v != wire::PROTOCOL => {
                    s.hosts[k].broken = Some(format!(
                        "its agent speaks protocol {v}, this supervisor protocol {} (a swarm binary of another version)",
                        wire::PROTOCOL
                    ));
                    cv.notify_all();
                }
                _ => tracing::warn!("hosts: {e} from {name}"),
            }
            return;
        }
    };
    // every message carries its agent's instance: what an agent other than the one the run
    // speaks with says is heard only as a greeting
    if let FromHost::Hello { pid, joined, .. } = &m {
        on_hello(&mut s, k, from, *pid, *joined);
    }
    let from_agent = s.hosts[k].agent.is_some_and(|a| a.instance == from);
    if !from_agent {
        cv.notify_all();
        return;
    }
    let back = s.hosts[k].lost;
    s.hosts[k].last_heard = Some(Instant::now());
    s.hosts[k].lost = false;
    if let FromHost::File { name, at, bytes } = m {
        on_file(&mut s, k, name, at, bytes);
        cv.notify_all();
        return;
    }
    let h = &mut s.hosts[k];
    match m {
        FromHost::Hello { .. } | FromHost::File { .. } => {}
        FromHost::Ready => h.ready = Some(Ok(())),
        FromHost::Refused { why } => h.ready = Some(Err(why.chars().take(1000).collect())),
        FromHost::Spawned { seq, pid, why } => {
            // only the answer to a request made and not answered yet
            if let Some(i) = h.pending.iter().position(|&q| q == seq) {
                h.pending.swap_remove(i);
                let r = match (pid, why) {
                    (Some(p), _) => Ok(p),
                    (None, w) => Err(w.map_or_else(|| "no reason given".into(), |w| w.chars().take(1000).collect())),
                };
                // started from now: its exit may come before the spawn's thread reads the answer
                if r.is_ok() {
                    h.started.push(seq);
                }
                h.spawned.insert(seq, r);
            }
        }
        FromHost::Exited { seq, status, .. } => {
            // only of a robot started there
            if h.started.contains(&seq) {
                h.exits.insert(seq, status);
            }
        }
        FromHost::Bye => h.bye = true,
    }
    if back {
        s.news(format!("host {name} answers again"));
    }
    cv.notify_all();
}

/// Tells every host the supervisor is alive, and marks the silent ones lost.
fn keep_alive(board: &Board, outboxes: &Outboxes, stop: &AtomicBool, silence: Duration) {
    while !stop.load(Ordering::Relaxed) {
        for k in 0..outboxes.len() {
            send(board, outboxes, k, &ToHost::Alive);
        }
        // a host whose new agent has not joined yet is asked again
        let rejoin: Vec<(usize, ToHost)> = board.0.lock().map_or(vec![], |s| {
            s.hosts
                .iter()
                .enumerate()
                .filter(|(_, h)| h.ready.is_none() && h.agent.is_some())
                .filter_map(|(k, h)| Some((k, h.join.clone()?)))
                .collect()
        });
        for (k, m) in rejoin {
            send(board, outboxes, k, &m);
        }
        if let Ok(mut s) = board.0.lock() {
            let mut news = vec![];
            for h in s.hosts.iter_mut() {
                let silent = h.last_heard.is_some_and(|t| t.elapsed() > silence);
                if silent && !h.lost && !h.bye {
                    h.lost = true;
                    news.push(format!(
                        "host {} is lost (no word for {:.1} s): its robots miss their deadlines and are held still",
                        h.name,
                        silence.as_secs_f64()
                    ));
                }
            }
            for n in news {
                s.news(n);
            }
        }
        board.1.notify_all();
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// A robot on a robot host.
struct Remote {
    outboxes: Outboxes,
    board: Board,
    host: usize,
    name: String,
    seq: u64,
    pid: u32,
}

impl RemoteChild for Remote {
    fn id(&self) -> u32 {
        self.pid
    }
    fn host(&self) -> &str {
        &self.name
    }
    fn try_wait(&mut self) -> Option<ExitStatus> {
        let s = self.board.0.lock().ok()?;
        s.hosts.get(self.host)?.exits.get(&self.seq).map(|&st| ExitStatus::from_raw(st))
    }
    fn signal(&self, sig: i32) {
        send(&self.board, &self.outboxes, self.host, &ToHost::Signal { pid: self.pid, sig });
    }
    fn lost(&self) -> bool {
        self.board.0.lock().map_or(true, |s| s.hosts.get(self.host).is_none_or(|h| h.lost))
    }
}

impl Hosts for RemoteHosts {
    fn host_of(&self, id: usize) -> Option<usize> {
        self.run.placement.get(id).copied().flatten()
    }

    fn start_relay(&self) -> Result<(), String> {
        let names: Vec<String> = self.run.scenario.hosts.as_ref().map_or(vec![], |h| h.remote.iter().map(|r| r.name.clone()).collect());
        let p = &self.run.scenario.herding;
        let side = WorldSide {
            tag: self.run.tag.clone(),
            prefix: self.run.prefix.clone(),
            robots: p.leaders + p.followers,
            arenas: self.run.scenario.run.arenas,
            placement: self.run.placement.clone(),
            hosts: names,
            training: (self.run.scenario.run.training && self.run.placement.iter().take(p.leaders).any(Option::is_some))
                .then_some(crate::learning::Training { leaders: p.leaders, arenas: self.run.scenario.run.arenas, horizon: p.horizon }),
        };
        let relay = WorldRelay::start(&self.session, side)?;
        if let Ok(mut r) = self.relay.lock() {
            *r = Some(relay);
        }
        Ok(())
    }

    fn spawn(&self, role: &'static str, id: usize, args: &ChildArgs) -> Result<Box<dyn RemoteChild>, String> {
        let host = self.host_of(id).ok_or_else(|| format!("robot {id} is not placed on a host"))?;
        let name = self.board.0.lock().map_err(|_| "the hosts' board is poisoned".to_string())?.hosts[host].name.clone();
        let seq = {
            let mut s = self.seq.lock().map_err(|_| "poisoned".to_string())?;
            *s += 1;
            *s
        };
        let m = ToHost::Spawn { seq, role: role.into(), id, incarnation: args.incarnation, startup_timeout_ms: args.startup_timeout_ms };
        // a host that is joining the run again takes robots once it has
        let joined = wait_on(&self.board, Duration::from_secs(10), |s| match &s.hosts[host].ready {
            Some(Ok(())) => Some(Ok(())),
            Some(Err(e)) => Some(Err(format!("host {name} refused the run: {e}"))),
            None => None,
        });
        joined.unwrap_or_else(|| Err(format!("host {name} did not take the run again within 10 s")))?;
        if let Ok(mut s) = self.board.0.lock() {
            s.hosts[host].pending.push(seq);
        }
        // asked again every 2 s until 10 s: a link that zenoh closed and opened again lost
        // what was on it (the agent answers a request it has seen with the same robot)
        let asked = Instant::now();
        let got = loop {
            send(&self.board, &self.outboxes, host, &m);
            let got = wait_on(&self.board, SPAWN_AGAIN, |s| {
                let h = &mut s.hosts[host];
                if h.lost {
                    return Some(Err(format!("host {name} is lost")));
                }
                h.spawned.remove(&seq)
            });
            // (SIGINT/SIGTERM ends every wait at once, and the asking too)
            if got.is_some() || asked.elapsed() >= Duration::from_secs(10) || runtime::transport::termination_requested() {
                break got;
            }
            tracing::debug!("hosts: no answer from {name} to request {seq} in {SPAWN_AGAIN:?}; asked again");
        };
        if let Ok(mut s) = self.board.0.lock() {
            s.hosts[host].pending.retain(|&q| q != seq);
        }
        let pid = match got {
            Some(r) => r?,
            None => return Err(format!("host {name} did not answer within 10 s")),
        };
        Ok(Box::new(Remote { outboxes: self.outboxes.clone(), board: self.board.clone(), host, name, seq, pid }))
    }

    fn news(&self) -> Vec<String> {
        self.board.0.lock().map_or(vec![], |mut s| std::mem::take(&mut s.news))
    }

    fn finish(&self, dir: &RunDir) {
        let live: Vec<usize> =
            self.board.0.lock().map_or(vec![], |s| s.hosts.iter().enumerate().filter(|(_, h)| !h.lost).map(|(k, _)| k).collect());
        // the end is said again every 2 s to the hosts that have not said goodbye (a word lost
        // with a link zenoh closed); an agent that has left hears nothing more
        let ending = Instant::now();
        let mut sent = false;
        let done = loop {
            let waiting: Vec<usize> =
                self.board.0.lock().map_or(vec![], |s| live.iter().copied().filter(|&k| !s.hosts[k].bye && !s.hosts[k].lost).collect());
            if waiting.is_empty() {
                break true;
            }
            // (after SIGINT/SIGTERM the end is said once, and not waited for)
            if ending.elapsed() >= Duration::from_secs(10) || (sent && runtime::transport::termination_requested()) {
                break false;
            }
            for &k in &waiting {
                send(&self.board, &self.outboxes, k, &ToHost::End);
            }
            sent = true;
            let all_done = |s: &mut Shared| live.iter().all(|&k| s.hosts[k].bye || s.hosts[k].lost).then_some(());
            let _ = wait_on(&self.board, SPAWN_AGAIN.min(Duration::from_secs(10).saturating_sub(ending.elapsed())), all_done);
        };
        if !done {
            eprintln!("swarm: not every host handed over its files within 10 s");
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.alive.lock().ok().and_then(|mut a| a.take()) {
            let _ = t.join();
        }
        let relay: Option<RelayStats> = self.relay.lock().ok().and_then(|mut r| r.take()).map(WorldRelay::stop);
        if let Some(stats) = relay {
            let _ = RunDir::write_json(&dir.path().join("relay-stats.json"), &stats);
        }
        let files: Vec<(String, Vec<u8>)> = self.board.0.lock().map_or(vec![], |mut s| {
            s.hosts.iter_mut().flat_map(|h| std::mem::take(&mut h.owned)).filter_map(|(name, bytes)| Some((name, bytes?))).collect()
        });
        for (name, bytes) in files {
            // the names are the supervisor's own (owned_files): plain, inside the run folder
            let path = dir.path().join(&name);
            if let Some(parent) = path.parent() {
                let _ = std::fs::create_dir_all(parent);
            }
            if let Err(e) = RunDir::write(&path, &bytes) {
                eprintln!("swarm: {e}");
            }
        }
    }
}

impl Drop for RemoteHosts {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.alive.lock().ok().and_then(|mut a| a.take()) {
            let _ = t.join();
        }
        if let Some(r) = self.relay.lock().ok().and_then(|mut r| r.take()) {
            r.stop();
        }
        session::close_within(&self.session, Duration::from_secs(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board(owned: &[&str]) -> Shared {
        Shared { hosts: vec![HostState::new("b".into(), owned.iter().map(|s| s.to_string()).collect())], ..Default::default() }
    }

    #[test]
    fn a_host_hands_over_only_its_own_files_in_order_and_under_the_caps() {
        let mut s = board(&["robot2-stats.json", "logs/follower2.log"]);
        on_file(&mut s, 0, "robot2-stats.json".into(), 0, b"{}".to_vec());
        on_file(&mut s, 0, "secret".into(), 0, b"forged".to_vec());
        on_file(&mut s, 0, "hosts/supervisor.json".into(), 0, b"forged".to_vec());
        on_file(&mut s, 0, "../x".into(), 0, b"forged".to_vec());
        assert_eq!(s.hosts[0].owned.len(), 2, "nothing but what it owns");
        assert_eq!(s.hosts[0].owned["robot2-stats.json"].as_deref(), Some(&b"{}"[..]));
        // a part out of order is dropped, a second part in order is appended
        on_file(&mut s, 0, "logs/follower2.log".into(), 5, b"late".to_vec());
        on_file(&mut s, 0, "logs/follower2.log".into(), 0, b"first".to_vec());
        on_file(&mut s, 0, "logs/follower2.log".into(), 5, b" second".to_vec());
        assert_eq!(s.hosts[0].owned["logs/follower2.log"].as_deref(), Some(&b"first second"[..]));
        // beyond a file's cap nothing more is taken
        let big = vec![b'x'; FILE_PART];
        let mut at = 12u64;
        for _ in 0..(MAX_FILE / FILE_PART + 2) {
            on_file(&mut s, 0, "logs/follower2.log".into(), at, big.clone());
            at = s.hosts[0].owned["logs/follower2.log"].as_ref().map_or(0, Vec::len) as u64;
        }
        assert!(s.hosts[0].owned["logs/follower2.log"].as_ref().map_or(0, Vec::len) <= MAX_FILE);
        assert!(s.hosts[0].file_bytes <= MAX_FILES);
    }

    const FILE_PART: usize = crate::session::FILE_CHUNK;

    #[test]
    fn a_second_agent_of_a_name_is_told_to_leave_and_a_restarted_one_takes_over() {
        let mut s = board(&[]);
        on_hello(&mut s, 0, 1, 100, false);
        assert_eq!(s.hosts[0].agent.map(|a| a.instance), Some(1));
        s.hosts[0].ready = Some(Ok(()));
        s.hosts[0].started = vec![7];
        // a second agent while the first greets: not taken, and after a while told to leave
        on_hello(&mut s, 0, 2, 200, false);
        on_hello(&mut s, 0, 1, 100, true);
        assert_eq!(s.hosts[0].agent.map(|a| a.instance), Some(1));
        assert!(s.replies.is_empty());
        if let Some((_, since, _)) = s.hosts[0].rival.as_mut() {
            *since -= DUPLICATE;
        }
        on_hello(&mut s, 0, 2, 200, false);
        assert_eq!(s.replies.len(), 1);
        assert!(matches!(s.replies[0], (0, 2, ToHost::Duplicate { of_pid: 100 })));
        assert_eq!(s.hosts[0].ready, Some(Ok(())), "the run's agent keeps the run");
        assert!(s.hosts[0].exits.is_empty());
        // the first falls silent (its host restarted): the next one takes its place
        if let Some(a) = s.hosts[0].agent.as_mut() {
            a.last_hello -= TAKE_OVER;
        }
        on_hello(&mut s, 0, 3, 300, false);
        assert_eq!(s.hosts[0].agent.map(|a| a.instance), Some(3));
        assert_eq!(s.hosts[0].ready, None, "handed the run again");
        assert_eq!(s.hosts[0].exits.get(&7), Some(&libc::SIGKILL), "its robots count as killed");
    }

    #[test]
    fn answers_to_requests_never_made_and_exits_of_robots_never_started_are_not_kept() {
        let b: Board = Arc::new((Mutex::new(board(&[])), Condvar::new()));
        let say = |m: &FromHost| on_report(&b, "swarm/report/b", &wire::encode(&(1u64, m)));
        say(&FromHost::Hello { pid: 10, joined: false });
        for q in 0..1000 {
            say(&FromHost::Spawned { seq: q, pid: Some(5), why: None });
            say(&FromHost::Exited { seq: q, id: 0, pid: 5, status: 0 });
        }
        let s = b.0.lock().unwrap();
        assert!(s.hosts[0].spawned.is_empty() && s.hosts[0].exits.is_empty());
        drop(s);
        b.0.lock().unwrap().hosts[0].pending.push(4);
        say(&FromHost::Spawned { seq: 4, pid: Some(44), why: None });
        assert_eq!(b.0.lock().unwrap().hosts[0].spawned.get(&4), Some(&Ok(44)));
        // a robot that dies before the spawn's thread read its answer: its exit is kept
        say(&FromHost::Exited { seq: 4, id: 0, pid: 44, status: 9 });
        assert_eq!(b.0.lock().unwrap().hosts[0].exits.get(&4), Some(&9));
        // another agent of the name answers nothing for the one the run speaks with
        b.0.lock().unwrap().hosts[0].pending.push(5);
        on_report(&b, "swarm/report/b", &wire::encode(&(2u64, FromHost::Spawned { seq: 5, pid: Some(55), why: None })));
        assert!(!b.0.lock().unwrap().hosts[0].spawned.contains_key(&5));
        // another version of the protocol is named
        let mut old = wire::encode(&(1u64, FromHost::Bye));
        old[..4].copy_from_slice(&1u32.to_le_bytes());
        on_report(&b, "swarm/report/b", &old);
        assert!(b.0.lock().unwrap().hosts[0].broken.as_deref().unwrap_or("").contains("protocol 1"));
    }
}
