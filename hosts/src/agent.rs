//! `swarm host`: the agent of a robot host. It opens a zenoh session (listening on, or
//! connecting to, the one endpoint it is given, with its own credentials of the run), greets the supervisor
//! until a run is handed to it, then makes the run's folder and namespace on this host, starts
//! the relay (which creates the services the robots open), starts, signals and reaps the
//! robots the supervisor asks for and reports their exits. At the run's end (or when the
//! supervisor falls silent, or on SIGINT/SIGTERM) it stops its robots, hands their statistics
//! and logs over, removes the run's shared memory and exits.

use crate::credentials::{self, Credentials};
use crate::relay::{HostRelay, HostSide};
use crate::session::{self, ctl_key, report_key, Endpoints, Role, FILE_CHUNK};
use crate::wire::{self, FromHost, ToHost};
use anyhow::{anyhow, Context};
use runtime::child::{ChildArgs, HostArgs};
use runtime::rundir::RunDir;
use runtime::scenario::Scenario;
use runtime::supervisor::spawn::{reap, stop_all, Proc, Spawner};
use runtime::transport::{termination_requested, Capacity, Namespace};
use std::os::unix::process::ExitStatusExt;
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// This host's credentials and name: the name they prove, which `--name` (if given) must be.
fn identity(a: &HostArgs) -> anyhow::Result<(Credentials, String)> {
    let c = credentials::read(&a.secret).map_err(|e| anyhow!(e))?;
    if c.name == credentials::SUPERVISOR {
        return Err(anyhow!("{} are the supervisor's credentials: give this host its own, hosts/<name>.json", a.secret.display()));
    }
    if let Some(n) = a.name.as_ref().filter(|n| **n != c.name) {
        return Err(anyhow!("--name {n}, but {} are the credentials of host {}", a.secret.display(), c.name));
    }
    let name = c.name.clone();
    Ok((c, name))
}

/// A random number of this agent's own.
fn instance() -> u64 {
    use std::io::Read;
    let mut b = [0u8; 8];
    if std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut b)).is_err() {
        // the pid and the time are unique enough to tell two agents of one host apart
        let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        return t ^ (u64::from(std::process::id()) << 32);
    }
    u64::from_le_bytes(b)
}

/// The address of a `quic/HOST:PORT`, `tls/HOST:PORT` or `tcp/HOST:PORT` endpoint.
fn address(ep: &str) -> Option<&str> {
    ep.split_once('/').map(|(_, a)| a).filter(|a| a.rsplit_once(':').is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok()))
}

/// Waits until something listens at `ep`, saying so every few seconds; gives up after `wait_s`
/// (0: never).
fn wait_for_listener(name: &str, ep: &str, wait_s: u64) -> anyhow::Result<()> {
    use std::net::ToSocketAddrs;
    let addr = address(ep).ok_or_else(|| anyhow!("the endpoint {ep} is not quic/, tls/ or tcp/ADDRESS:PORT"))?;
    let quic = ep.starts_with("quic/");
    let started = Instant::now();
    let mut said: Option<Instant> = None;
    loop {
        let addrs: Vec<std::net::SocketAddr> = addr.to_socket_addrs().map(|a| a.collect()).unwrap_or_default();
        let why = match addrs.first() {
            None => format!("{addr} does not resolve"),
            Some(sa) if quic => match udp_listens(sa) {
                Ok(()) => return Ok(()),
                Err(e) => e,
            },
            Some(sa) => match std::net::TcpStream::connect_timeout(sa, Duration::from_secs(2)) {
                Ok(_) => return Ok(()),
                Err(e) => e.to_string(),
            },
        };
        if termination_requested() {
            return Err(anyhow!("interrupted (SIGINT/SIGTERM) while waiting for the supervisor at {ep}"));
        }
        if wait_s > 0 && started.elapsed() > Duration::from_secs(wait_s) {
            return Err(anyhow!("host {name}: nobody listened at {ep} within {wait_s} s ({why})"));
        }
        if said.is_none_or(|t| t.elapsed() >= Duration::from_secs(3)) {
            said = Some(Instant::now());
            eprintln!("swarm host {name}: nobody listens at {ep} yet ({why}); trying again every second");
        }
        std::thread::sleep(Duration::from_millis(1000));
    }
}

/// Whether something takes UDP datagrams at `sa` (a QUIC endpoint): one byte is sent, which
/// no QUIC listener answers; a port where nothing listens answers with ICMP "port unreachable",
/// which the connected socket reports as refused. A network that drops datagrams silently
/// looks like a listener: the session's open then says refused.
fn udp_listens(sa: &std::net::SocketAddr) -> Result<(), String> {
    let local = if sa.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
    let s = std::net::UdpSocket::bind(local).map_err(|e| e.to_string())?;
    s.connect(sa).map_err(|e| e.to_string())?;
    s.set_read_timeout(Some(Duration::from_millis(300))).map_err(|e| e.to_string())?;
    let refused = |e: &std::io::Error| e.kind() == std::io::ErrorKind::ConnectionRefused;
    let nobody = "nothing takes UDP datagrams there (ICMP port unreachable)".to_string();
    match s.send(&[0]) {
        Err(e) if refused(&e) => return Err(nobody),
        Err(e) => return Err(e.to_string()),
        Ok(_) => {}
    }
    let mut b = [0u8; 64];
    match s.recv(&mut b) {
        Err(e) if refused(&e) => Err(nobody),
        // an answer, or none in time: something took it
        _ => Ok(()),
    }
}

/// A run this host has joined.
struct Joined {
    host: String,
    run: String,
    dir: RunDir,
    ns: Namespace,
    spawner: Spawner,
    relay: Option<HostRelay>,
    procs: Vec<Proc>,
    /// The request that started each of `procs`.
    seqs: Vec<u64>,
    robots: Vec<usize>,
    /// The scenario's `[hosts] supervisor_silence_ms`.
    silence: Duration,
}

/// How long a session to an endpoint where something listens may take to open before the
/// agent takes it as refused.
const REFUSED_WITHIN: Duration = Duration::from_secs(5);

/// The agent's session: at its endpoint, once something listens at the supervisor's.
fn open_session(a: &HostArgs, creds: &Credentials, name: &str) -> anyhow::Result<zenoh::Session> {
    if let Some(ep) = &a.connect {
        wait_for_listener(name, ep, a.wait_s)?;
    }
    // something listens at the endpoint: a session that does not open now was refused
    let ends = Endpoints {
        listen: a.listen.iter().cloned().collect(),
        connect: a.connect.iter().cloned().collect(),
        connect_timeout_ms: REFUSED_WITHIN.as_millis() as u64,
        ..Default::default()
    };
    session::open_as(&ends, creds, Role::Host).map_err(|e| match &a.connect {
        Some(ep) if !e.contains("is not QUIC") && !e.contains("is not TLS") && !e.contains("is not plain TCP") => {
            tracing::debug!("zenoh: {e}");
            anyhow!(
                "host {name}: the supervisor at {ep} refused this host: its credentials {} are not of the run there \
                 (another run's, or its certificate is not of the run's authority)",
                a.secret.display()
            )
        }
        _ => anyhow!("host {name}: {e}"),
    })
}

/// `swarm host`.
pub fn agent(a: HostArgs) -> anyhow::Result<()> {
    let (creds, name) = identity(&a)?;
    let exe = std::env::current_exe().context("cannot find the swarm binary")?;
    let sess = open_session(&a, &creds, &name)?;
    let me = instance();
    let ctl = sess.declare_subscriber(ctl_key(&name)).wait().map_err(|e| anyhow!("cannot subscribe to the supervisor: {e}"))?;
    let report = |m: &FromHost| {
        // at the tick's own priority: behind a flood of its robots' batches (their greetings
        // while the others start, over TLS) an answer at a lower one waited more than 10 s
        let put = sess.put(report_key(&name), wire::encode(&(me, m))).congestion_control(CongestionControl::Block);
        if let Err(e) = put.priority(zenoh::qos::Priority::RealTime).express(true).wait() {
            tracing::warn!("host: cannot report to the supervisor: {e}");
        }
    };
    eprintln!(
        "swarm host {name}: {} (pid {}); waiting for a supervisor",
        match (&a.listen, &a.connect) {
            (Some(l), _) => format!("listening on {l}"),
            (_, Some(c)) => format!("connected to {c}"),
            _ => String::new(),
        },
        std::process::id()
    );
    let started = Instant::now();
    let mut joined: Option<Joined> = None;
    let mut last_hello: Option<Instant> = None;
    let mut heard = Instant::now();
    let outcome: anyhow::Result<()> = loop {
        if termination_requested() {
            break Ok(());
        }
        if last_hello.is_none_or(|t| t.elapsed() >= Duration::from_millis(200)) {
            last_hello = Some(Instant::now());
            report(&FromHost::Hello { pid: std::process::id(), joined: joined.is_some() });
        }
        match joined.as_mut() {
            None if a.wait_s > 0 && started.elapsed() > Duration::from_secs(a.wait_s) => {
                break Err(anyhow!("no supervisor handed this host a run within {} s", a.wait_s));
            }
            Some(j) if heard.elapsed() > j.silence => {
                break Err(anyhow!("the supervisor fell silent for {:.1} s; its robots here were stopped", j.silence.as_secs_f64()));
            }
            Some(j) => {
                for (k, st) in reap(&mut j.procs) {
                    let p = &j.procs[k];
                    report(&FromHost::Exited { seq: j.seqs[k], id: p.id, pid: p.child.id(), status: st.into_raw() });
                }
            }
            None => {}
        }
        let sample = match ctl.recv_timeout(Duration::from_millis(20)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => break Err(anyhow!("the zenoh session ended: {e}")),
        };
        let m = match for_me(&sample.payload().to_bytes(), me) {
            Ok(Some(m)) => m,
            Ok(None) => continue,
            Err(e) => break Err(e),
        };
        heard = Instant::now();
        if let Some(end) = on_message(&a, &name, &exe, &sess, &mut joined, &report, m) {
            break end;
        }
    };
    if let Some(j) = joined.take() {
        leave(j, &report);
    }
    // the last reports reach the supervisor before the session goes
    std::thread::sleep(Duration::from_millis(100));
    session::close_within(&sess, Duration::from_millis(500));
    outcome
}

/// A control message for this agent (`me`); `None` for one to another agent of the name or one
/// malformed (said); an error for a supervisor of another protocol.
fn for_me(bytes: &[u8], me: u64) -> anyhow::Result<Option<ToHost>> {
    match wire::decode::<(u64, ToHost)>(bytes) {
        // what the supervisor says to another agent of this name is not for this one
        Ok((to, m)) => Ok((to == me).then_some(m)),
        Err(e) => {
            if let Some(v) = wire::protocol_of(bytes).filter(|&v| v != wire::PROTOCOL) {
                return Err(anyhow!(
                    "the supervisor speaks protocol {v}, this agent protocol {} (a swarm binary of another version)",
                    wire::PROTOCOL
                ));
            }
            tracing::warn!("host: {e}");
            Ok(None)
        }
    }
}

/// Does what the supervisor's message `m` says; `Some` ends the agent with it.
fn on_message(
    a: &HostArgs,
    name: &str,
    exe: &std::path::Path,
    sess: &zenoh::Session,
    joined: &mut Option<Joined>,
    report: &dyn Fn(&FromHost),
    m: ToHost,
) -> Option<anyhow::Result<()>> {
    match m {
        ToHost::Duplicate { of_pid } => {
            return Some(Err(anyhow!("another agent named {name} (pid {of_pid}) is in the run already; this one leaves")));
        }
        ToHost::Alive => {}
        ToHost::Join { run, tag, prefix, scenario, robots, batch_deadline_ms } => match joined {
            Some(j) if j.run == run => report(&FromHost::Ready),
            Some(j) => report(&FromHost::Refused { why: format!("this host runs {} already", j.run) }),
            None => match join(a, name, exe, sess, run, tag, prefix, &scenario, robots, batch_deadline_ms) {
                Ok(j) => {
                    eprintln!("swarm host {name}: joined {} with robots {:?} ({})", j.run, j.robots, j.dir.path().display());
                    *joined = Some(j);
                    report(&FromHost::Ready);
                }
                Err(e) => report(&FromHost::Refused { why: format!("{e:#}") }),
            },
        },
        ToHost::Spawn { seq, role, id, incarnation, startup_timeout_ms } => {
            if let Some(j) = joined.as_mut() {
                // a request asked again (its answer was lost on the way) is answered again,
                // not started twice
                match j.seqs.iter().position(|&q| q == seq) {
                    Some(k) => {
                        let p = &j.procs[k];
                        report(&FromHost::Spawned { seq, pid: Some(p.child.id()), why: None });
                        // its exit, if it came before the answer did, is said again after it
                        if let Some(st) = p.status {
                            report(&FromHost::Exited { seq, id: p.id, pid: p.child.id(), status: st.into_raw() });
                        }
                    }
                    None => report(&spawn(j, seq, &role, id, incarnation, startup_timeout_ms)),
                }
            }
        }
        ToHost::Signal { pid, sig } => {
            if let Some(p) = joined.as_ref().and_then(|j| j.procs.iter().find(|p| p.child.id() == pid && p.status.is_none())) {
                p.child.signal(sig);
            }
        }
        ToHost::End => {
            if let Some(j) = joined.take() {
                leave(j, report);
            }
            report(&FromHost::Bye);
            eprintln!("swarm host {name}: the run ended");
            return Some(Ok(()));
        }
    }
    None
}

/// Starts robot `id` as `role` for the request `seq`; the answer to report.
fn spawn(j: &mut Joined, seq: u64, role: &str, id: usize, incarnation: u32, startup_timeout_ms: u64) -> FromHost {
    let refused = |why: String| FromHost::Spawned { seq, pid: None, why: Some(why) };
    let role: &'static str = match role {
        "leader" => "leader",
        "follower" => "follower",
        _ => return refused(format!("unknown role {role:?}")),
    };
    if !j.robots.contains(&id) {
        return refused(format!("robot {id} is not placed on this host"));
    }
    match j.spawner.spawn(role, id, |c| {
        c.id = Some(id);
        c.incarnation = incarnation;
        c.startup_timeout_ms = startup_timeout_ms;
    }) {
        Ok(p) => {
            let pid = p.child.id();
            j.procs.push(p);
            j.seqs.push(seq);
            FromHost::Spawned { seq, pid: Some(pid), why: None }
        }
        Err(e) => refused(e.to_string()),
    }
}

/// Joins a run: its folder `<work>/<run>-<host>` with the scenario, its namespace here, the
/// relay (which creates the services of `robots`).
#[allow(clippy::too_many_arguments)]
fn join(
    a: &HostArgs,
    name: &str,
    exe: &std::path::Path,
    sess: &zenoh::Session,
    run: String,
    tag: String,
    prefix: String,
    scenario: &str,
    robots: Vec<usize>,
    batch_deadline_ms: u64,
) -> anyhow::Result<Joined> {
    let plain = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) && !s.starts_with('.');
    if !plain(&run) {
        return Err(anyhow!("run name {run:?} is not a plain folder name"));
    }
    let s = Scenario::from_toml(scenario, "the supervisor's scenario.toml")?;
    let total = s.herding.leaders + s.herding.followers;
    if let Some(&r) = robots.iter().find(|&&r| r >= total) {
        return Err(anyhow!("robot {r} is not in the scenario ({total} robots)"));
    }
    let ns = Namespace::new(&tag)?;
    // what an agent killed before this one left of the run here (its robots end with it)
    let until = Instant::now() + Duration::from_secs(5);
    while !ns.shm_files().is_empty() && ns.remove_all().is_err() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    let dir = RunDir::create(a.work.join(format!("{run}-{name}")))?;
    RunDir::write(&dir.scenario(), scenario.as_bytes())?;
    let cap = Capacity { robots: total, poses: s.run.arenas * total, arenas: s.run.arenas, leaders: s.herding.leaders };
    let side = HostSide {
        host: name.into(),
        tag: tag.clone(),
        prefix: prefix.clone(),
        cap,
        robots: robots.clone(),
        batch_deadline: Duration::from_millis(batch_deadline_ms.max(1)),
        // the learner's services here when this host runs leaders of a training run
        training: (s.run.training && robots.iter().any(|&r| r < s.herding.leaders)).then_some(crate::learning::Training {
            leaders: s.herding.leaders,
            arenas: s.run.arenas,
            horizon: s.herding.horizon,
        }),
    };
    let relay = HostRelay::start(sess, side).map_err(|e| anyhow!(e))?;
    let spawner = Spawner { exe: exe.to_path_buf(), dir: dir.clone(), base: ChildArgs::new(dir.path(), tag, prefix), hosts: None };
    let silence = s.hosts.as_ref().map_or(Duration::from_secs(5), |h| h.supervisor_silence());
    Ok(Joined { host: name.into(), run, dir, ns, spawner, relay: Some(relay), procs: vec![], seqs: vec![], robots, silence })
}

/// Leaves a run: every robot stopped (SIGTERM, SIGKILL 2 s later) and its exit reported, the
/// relay stopped, the robots' statistics and logs handed over, the namespace removed.
fn leave(mut j: Joined, report: &dyn Fn(&FromHost)) {
    let live: Vec<usize> = (0..j.procs.len()).filter(|&k| j.procs[k].status.is_none()).collect();
    stop_all(&mut j.procs);
    for k in live {
        let p = &j.procs[k];
        if let Some(st) = p.status {
            report(&FromHost::Exited { seq: j.seqs[k], id: p.id, pid: p.child.id(), status: st.into_raw() });
        }
    }
    if let Some(r) = j.relay.take() {
        let stats = r.stop();
        let _ = RunDir::write_json(&j.dir.path().join("relay-stats.json"), &stats);
    }
    let mut files: Vec<String> = vec![];
    for &id in &j.robots {
        files.push(format!("robot{id}-stats.json"));
    }
    let mut logs: Vec<String> = j.procs.iter().map(|p| format!("logs/{}{}.log", p.role, p.id)).collect();
    logs.sort();
    logs.dedup();
    files.extend(logs);
    let host_stats = format!("relay-{}-stats.json", j.host);
    let hand_over = |name: &str, bytes: Vec<u8>| {
        // in parts, each one message of its own (a file at most as large as the supervisor takes)
        let bytes = &bytes[..bytes.len().min(crate::supervisor::MAX_FILE)];
        // an empty file is one empty part
        let mut at = 0;
        loop {
            let part = &bytes[at..bytes.len().min(at + FILE_CHUNK)];
            report(&FromHost::File { name: name.to_string(), at: at as u64, bytes: part.to_vec() });
            at += part.len();
            if at >= bytes.len() {
                break;
            }
        }
    };
    for f in files {
        if let Ok(bytes) = std::fs::read(j.dir.path().join(&f)) {
            hand_over(&f, bytes);
        }
    }
    if let Ok(bytes) = std::fs::read(j.dir.path().join("relay-stats.json")) {
        hand_over(&host_stats, bytes);
    }
    drop(j.spawner);
    if let Err(alive) = j.ns.remove_all() {
        eprintln!("swarm host: {alive} nodes of the run still alive; its shared memory stays");
    }
}
