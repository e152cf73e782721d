//! The supervisor's side of the hosts: one zenoh session bound to what `[hosts]` names, the
//! agents joined and handed the run, robots started and signalled through them, their exits as
//! the agents report them, the world host's relay, and at the end the robots' files.

use crate::relay::{RelayStats, WorldRelay, WorldSide};
use crate::session::{self, ctl_key, Endpoints, REPORT_KEYS};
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

/// Files a host handed over: (name in the run folder, contents).
type Files = Vec<(String, Vec<u8>)>;

/// One robot host as the supervisor knows it.
#[derive(Debug, Default)]
struct HostState {
    name: String,
    last_heard: Option<Instant>,
    agent_pid: u32,
    ready: Option<Result<(), String>>,
    spawned: HashMap<u64, Result<u32, String>>,
    exits: HashMap<u32, i32>,
    files: Files,
    bye: bool,
    lost: bool,
    /// What it is sent to join the run (again, when a new agent comes up in its place).
    join: Option<ToHost>,
    /// The pids of the robots started there.
    pids: Vec<u32>,
}

#[derive(Debug, Default)]
struct Shared {
    hosts: Vec<HostState>,
    news: Vec<String>,
}

type Board = Arc<(Mutex<Shared>, Condvar)>;

/// The robot hosts of a run.
pub struct RemoteHosts {
    session: zenoh::Session,
    board: Board,
    run: RemoteRun,
    seq: Mutex<u64>,
    relay: Mutex<Option<WorldRelay>>,
    stop: Arc<AtomicBool>,
    alive: Mutex<Option<std::thread::JoinHandle<()>>>,
    _reports: zenoh::pubsub::Subscriber<()>,
}

fn send(session: &zenoh::Session, host: &str, m: &ToHost) {
    if let Err(e) = session.put(ctl_key(host), wire::encode(m)).congestion_control(CongestionControl::Block).wait() {
        tracing::warn!("hosts: cannot send to {host}: {e}");
    }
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

/// Connects the run's hosts: binds the scenario's `listen` endpoints, connects to the hosts
/// that listen, waits for every agent's greeting, hands each the run and waits until its
/// services exist.
pub fn connect(run: &RemoteRun) -> Result<RemoteHosts, String> {
    let hosts_params = run.scenario.hosts.clone().unwrap_or_default();
    let names: Vec<String> = hosts_params.remote.iter().map(|h| h.name.clone()).collect();
    let ends = Endpoints {
        listen: hosts_params.listen.clone(),
        connect: hosts_params.remote.iter().filter_map(|h| h.endpoint.clone()).collect(),
        connect_timeout_ms: run.join_timeout.as_millis() as u64,
    };
    if session::low_latency() {
        let poses = run.placement.len() * run.scenario.run.arenas.clamp(1, runtime::msg::MAX_ARENAS);
        session::fits_low_latency(wire::state_bytes(poses))?;
    }
    let config = session::config(&ends, &run.secret)?;
    let session = session::open(config).map_err(|e| {
        if ends.connect.is_empty() {
            e
        } else {
            format!("{e} (connecting to {})", ends.connect.join(", "))
        }
    })?;
    let board: Board = Arc::new((
        Mutex::new(Shared { hosts: names.iter().map(|n| HostState { name: n.clone(), ..Default::default() }).collect(), news: vec![] }),
        Condvar::new(),
    ));
    let b2 = board.clone();
    let reports = session
        .declare_subscriber(REPORT_KEYS)
        .callback(move |sample| on_report(&b2, sample.key_expr().as_str(), &sample.payload().to_bytes()))
        .wait()
        .map_err(|e| format!("cannot subscribe to the hosts' reports: {e}"))?;
    // every host greets (its agent repeats its greeting every 200 ms)
    let joined = wait_on(&board, run.join_timeout, |s| s.hosts.iter().all(|h| h.last_heard.is_some()).then_some(()));
    if joined.is_none() && runtime::transport::termination_requested() {
        return Err("interrupted (SIGINT/SIGTERM) while waiting for the hosts".into());
    }
    if joined.is_none() {
        let missing: Vec<String> = board
            .0
            .lock()
            .map_or_else(|_| names.clone(), |s| s.hosts.iter().filter(|h| h.last_heard.is_none()).map(|h| h.name.clone()).collect());
        let how = match hosts_params.listen.first() {
            Some(ep) => format!("`swarm host --connect {ep} --secret {} --name NAME`", run.secret.display()),
            None => "`swarm host --listen ENDPOINT --secret FILE --name NAME` at the host's endpoint".into(),
        };
        return Err(format!(
            "host(s) {} did not answer within {:.0} s (start each with {how}; a host with another secret is refused)",
            missing.join(", "),
            run.join_timeout.as_secs_f64()
        ));
    }
    let deadline_ms = match hosts_params.batch_deadline_ms {
        0 => {
            let world = match run.scenario.run.mode {
                runtime::scenario::Mode::LockStep => run.scenario.run.tick_deadline_ms as f64,
                runtime::scenario::Mode::RealTime => 1000.0 / run.scenario.run.rate_hz,
            };
            ((world * 0.9) as u64).max(1)
        }
        ms => ms,
    };
    let scenario_text = std::fs::read_to_string(run.dir.scenario()).map_err(|e| format!("cannot read the run's scenario.toml: {e}"))?;
    let run_name = run.dir.name().unwrap_or_else(|| run.tag.clone());
    let join = |k: usize| ToHost::Join {
        run: run_name.clone(),
        tag: format!("{}h{k}", run.tag),
        prefix: run.prefix.clone(),
        scenario: scenario_text.clone(),
        robots: (0..run.placement.len()).filter(|&r| run.placement[r] == Some(k)).collect(),
        batch_deadline_ms: deadline_ms,
    };
    if let Ok(mut s) = board.0.lock() {
        for (k, h) in s.hosts.iter_mut().enumerate() {
            h.join = Some(join(k));
        }
    }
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
            send(&session, &names[k], &join(k));
        }
        wait_on(&board, Duration::from_millis(500), |s| pending.iter().all(|&k| s.hosts[k].ready.is_some()).then_some(()));
    }
    if let Ok(s) = board.0.lock() {
        for h in &s.hosts {
            if let Some(Err(why)) = &h.ready {
                return Err(format!("host {} refused the run: {why}", h.name));
            }
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    let alive = {
        let (session, board, stop, names) = (session.clone(), board.clone(), stop.clone(), names.clone());
        let silence = hosts_params.host_silence();
        std::thread::Builder::new()
            .name("hosts-alive".into())
            .spawn(move || keep_alive(&session, &board, &stop, &names, silence))
            .map_err(|e| format!("cannot start the hosts' watch: {e}"))?
    };
    Ok(RemoteHosts {
        session,
        board,
        run: run.clone(),
        seq: Mutex::new(0),
        relay: Mutex::new(None),
        stop,
        alive: Mutex::new(Some(alive)),
        _reports: reports,
    })
}

/// An agent's message.
fn on_report(board: &Board, key: &str, bytes: &[u8]) {
    let Some(name) = key.strip_prefix("swarm/report/") else { return };
    let Ok(m) = wire::decode::<FromHost>(bytes) else {
        tracing::warn!("hosts: a malformed report from {name}");
        return;
    };
    let (lock, cv) = &**board;
    let Ok(mut s) = lock.lock() else { return };
    let Some(k) = s.hosts.iter().position(|h| h.name == name) else { return };
    let back = s.hosts[k].lost;
    let h = &mut s.hosts[k];
    h.last_heard = Some(Instant::now());
    h.lost = false;
    let mut renewed = false;
    match m {
        FromHost::Hello { pid, joined } => {
            // a new agent in the place of one that had joined (the host was restarted): its
            // robots are gone, the run is handed to it again, its robots restart by their policy
            if h.ready.is_some() && !joined && pid != h.agent_pid {
                renewed = true;
                h.ready = None;
                for &p in &h.pids {
                    h.exits.entry(p).or_insert(libc::SIGKILL);
                }
            }
            h.agent_pid = pid;
        }
        FromHost::Ready => h.ready = Some(Ok(())),
        FromHost::Refused { why } => h.ready = Some(Err(why)),
        FromHost::Spawned { seq, pid, why } => {
            let r = match (pid, why) {
                (Some(p), _) => Ok(p),
                (None, w) => Err(w.unwrap_or_else(|| "no reason given".into())),
            };
            h.spawned.insert(seq, r);
        }
        FromHost::Exited { pid, status, .. } => {
            h.exits.insert(pid, status);
        }
        FromHost::File { name, bytes } => h.files.push((name, bytes)),
        FromHost::Bye => h.bye = true,
    }
    if back {
        let text = format!("host {name} answers again");
        s.news.push(text);
    }
    if renewed {
        s.news.push(format!("host {name} has a new agent: its robots count as killed and restart by the robots' policy"));
    }
    cv.notify_all();
}

/// Tells every host the supervisor is alive, and marks the silent ones lost.
fn keep_alive(session: &zenoh::Session, board: &Board, stop: &AtomicBool, names: &[String], silence: Duration) {
    while !stop.load(Ordering::Relaxed) {
        for n in names {
            send(session, n, &ToHost::Alive);
        }
        // a host whose new agent has not joined yet is asked again
        let rejoin: Vec<(String, ToHost)> = board.0.lock().map_or(vec![], |s| {
            s.hosts
                .iter()
                .filter(|h| h.ready.is_none() && h.last_heard.is_some())
                .filter_map(|h| Some((h.name.clone(), h.join.clone()?)))
                .collect()
        });
        for (n, m) in rejoin {
            send(session, &n, &m);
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
            s.news.extend(news);
        }
        board.1.notify_all();
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// A robot on a robot host.
struct Remote {
    session: zenoh::Session,
    board: Board,
    host: usize,
    name: String,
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
        s.hosts.get(self.host)?.exits.get(&self.pid).map(|&st| ExitStatus::from_raw(st))
    }
    fn signal(&self, sig: i32) {
        send(&self.session, &self.name, &ToHost::Signal { pid: self.pid, sig });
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
        send(&self.session, &name, &m);
        let got = wait_on(&self.board, Duration::from_secs(10), |s| {
            let h = &mut s.hosts[host];
            if h.lost {
                return Some(Err(format!("host {name} is lost")));
            }
            let r = h.spawned.remove(&seq)?;
            if let Ok(pid) = r {
                h.pids.push(pid);
            }
            Some(r)
        });
        let pid = match got {
            Some(r) => r?,
            None => return Err(format!("host {name} did not answer within 10 s")),
        };
        Ok(Box::new(Remote { session: self.session.clone(), board: self.board.clone(), host, name, pid }))
    }

    fn news(&self) -> Vec<String> {
        self.board.0.lock().map_or(vec![], |mut s| std::mem::take(&mut s.news))
    }

    fn finish(&self, dir: &RunDir) {
        let names: Vec<(usize, String, bool)> =
            self.board.0.lock().map_or(vec![], |s| s.hosts.iter().enumerate().map(|(k, h)| (k, h.name.clone(), h.lost)).collect());
        for (_, n, lost) in &names {
            if !lost {
                send(&self.session, n, &ToHost::End);
            }
        }
        let live: Vec<usize> = names.iter().filter(|(_, _, lost)| !lost).map(|(k, _, _)| *k).collect();
        if wait_on(&self.board, Duration::from_secs(10), |s| live.iter().all(|&k| s.hosts[k].bye || s.hosts[k].lost).then_some(()))
            .is_none()
        {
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
        let files: Vec<(String, Files)> = self
            .board
            .0
            .lock()
            .map_or(vec![], |mut s| s.hosts.iter_mut().map(|h| (h.name.clone(), std::mem::take(&mut h.files))).collect());
        for (host, fs) in files {
            for (name, bytes) in fs {
                // only plain names inside the run folder
                let rel = std::path::Path::new(&name);
                let plain = rel.components().all(|c| matches!(c, std::path::Component::Normal(_)));
                if !plain {
                    eprintln!("swarm: host {host} sent a file outside the run folder ({name}); not written");
                    continue;
                }
                let path = dir.path().join(rel);
                if let Some(parent) = path.parent() {
                    let _ = std::fs::create_dir_all(parent);
                }
                if let Err(e) = RunDir::write(&path, &bytes) {
                    eprintln!("swarm: {e}");
                }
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
        let _ = self.session.close().wait();
    }
}
