//! `swarm bench hosts`: on this machine, in one run, four emulated hosts (network namespaces,
//! the world's host joined to each of the others by a veth pair, each host with its own
//! `/dev/shm` and `/tmp/iceoryx2`): zenoh's raw round trip between two of them with the sizes
//! of this project's messages; the lock-step tick of 1 leader + 5 followers with every robot on
//! one host and with the followers on another, at B = 1 and B = 32; the tick of 200 robots on 1,
//! 2 and 4 hosts; bytes and messages per second each way, the relays' CPU per tick.

use crate::credentials::{self, Link, SUPERVISOR};
use crate::session::{self, Endpoints, Role};
use anyhow::{anyhow, Context};
use runtime::rundir::{Percentiles, Summary};
use runtime::supervisor::remote::HostsBench;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// The bench's subnets: robot host k (1, 2, ...) is linked to the world's host by a veth pair
/// in 10.231.(199 + k).0/24, the world's host at .1, the robot host at .2.
fn subnet(k: usize) -> String {
    format!("10.231.{}", 199 + k)
}

/// The world host's address on its link to robot host `k`.
fn world_addr(k: usize) -> String {
    format!("{}.1", subnet(k))
}

fn sh(cmd: &str) -> bool {
    Command::new("sh").arg("-c").arg(cmd).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// Emulated hosts: network namespace 0 (the world's host) linked to each other one by its
/// own veth pair; removed (with every process started in them) on drop.
struct Emulated {
    ns: Vec<String>,
    procs: Vec<Child>,
    /// Every process on zenoh's low-latency transport (`SWARM_ZENOH_LOWLATENCY=1`).
    low_latency: bool,
    /// What carries the bytes between the emulated hosts.
    link: Link,
}

impl Emulated {
    fn new(hosts: usize) -> anyhow::Result<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err(anyhow!("swarm bench hosts needs root (it makes network namespaces)"));
        }
        let tag = std::process::id() % 100_000;
        let e =
            Emulated { ns: (0..hosts).map(|k| format!("swbench{tag}h{k}")).collect(), procs: vec![], low_latency: false, link: Link::Quic };
        let mut steps = vec![];
        for n in &e.ns {
            steps.push(format!("ip netns add {n}"));
            steps.push(format!("ip -n {n} link set lo up"));
        }
        let w = &e.ns[0];
        for (k, n) in e.ns.iter().enumerate().skip(1) {
            let (va, vb) = (format!("swb{tag}w{k}"), format!("swb{tag}r{k}"));
            steps.extend([
                format!("ip link add {va} type veth peer name {vb}"),
                format!("ip link set {va} netns {w}"),
                format!("ip link set {vb} netns {n}"),
                format!("ip -n {w} addr add {}/24 dev {va}", world_addr(k)),
                format!("ip -n {n} addr add {}.2/24 dev {vb}", subnet(k)),
                format!("ip -n {w} link set {va} up"),
                format!("ip -n {n} link set {vb} up"),
            ]);
        }
        for s in steps {
            if !sh(&s) {
                return Err(anyhow!("`{s}` failed"));
            }
        }
        Ok(e)
    }

    /// `swarm ARGS` on host `host` (its namespace, a private /dev/shm and /tmp/iceoryx2).
    fn start(&mut self, host: usize, exe: &Path, args: &[String], log: &Path) -> anyhow::Result<usize> {
        let _ = std::fs::create_dir_all("/tmp/iceoryx2");
        let out = std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
        let err = out.try_clone()?;
        let mut cmd = Command::new("ip");
        if self.low_latency {
            cmd.env("SWARM_ZENOH_LOWLATENCY", "1");
        } else {
            cmd.env_remove("SWARM_ZENOH_LOWLATENCY");
        }
        let child = cmd
            .args(["netns", "exec", &self.ns[host], "unshare", "-m", "--propagation", "private", "sh", "-c"])
            .arg("mount -t tmpfs swarm-shm /dev/shm && mount -t tmpfs swarm-iox /tmp/iceoryx2 && exec \"$0\" \"$@\"")
            .arg(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .context("cannot start a process in a namespace")?;
        self.procs.push(child);
        Ok(self.procs.len() - 1)
    }

    fn wait(&mut self, k: usize, d: Duration) -> anyhow::Result<()> {
        let until = Instant::now() + d;
        while Instant::now() < until {
            if let Some(st) = self.procs[k].try_wait()? {
                return if st.success() { Ok(()) } else { Err(anyhow!("a bench process ended with {st}")) };
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(anyhow!("a bench process did not end within {d:?}"))
    }
}

impl Drop for Emulated {
    fn drop(&mut self) {
        for c in &mut self.procs {
            let _ = c.kill();
            let _ = c.wait();
        }
        for n in &self.ns {
            sh(&format!("ip netns del {n}"));
        }
    }
}

/// `swarm bench hosts`, or one side of its raw round trip.
pub fn bench(a: HostsBench) -> anyhow::Result<()> {
    if let Some(ep) = &a.ping {
        return ping(ep, a.secret.as_deref().ok_or_else(|| anyhow!("--secret"))?, a.ticks, a.sizes.as_deref().unwrap_or("141:425"));
    }
    if let Some(ep) = &a.pong {
        return pong(ep, a.secret.as_deref().ok_or_else(|| anyhow!("--secret"))?, a.sizes.as_deref().unwrap_or("141:425"));
    }
    run(a.ticks, a.repeats.max(1))
}

fn sizes(s: &str) -> anyhow::Result<(usize, usize)> {
    let (o, b) = s.split_once(':').ok_or_else(|| anyhow!("sizes OUT:BACK"))?;
    Ok((o.parse()?, b.parse()?))
}

/// The ping side: `rounds` round trips of OUT bytes out and BACK bytes back, one at a time;
/// prints the percentiles as JSON.
fn ping(ep: &str, secret: &Path, rounds: usize, sz: &str) -> anyhow::Result<()> {
    let (out, _) = sizes(sz)?;
    let creds = credentials::read(&credentials::file_of(secret, SUPERVISOR)).map_err(|e| anyhow!(e))?;
    let s =
        session::open_as(&Endpoints { listen: vec![ep.into()], ..Default::default() }, &creds, Role::Supervisor).map_err(|e| anyhow!(e))?;
    // the keys a run's state and a robot host's batches go on, under the run's access control
    let publisher = session::tick_publisher(&s, session::STATE_KEY.into()).map_err(|e| anyhow!(e))?;
    let sub = s.declare_subscriber(session::cmd_key(PONG)).wait().map_err(|e| anyhow!("{e}"))?;
    // the pong side is up once it answers
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        publisher.put(vec![0u8; out]).wait().map_err(|e| anyhow!("{e}"))?;
        if sub.recv_timeout(Duration::from_millis(100)).map_err(|e| anyhow!("{e}"))?.is_some() {
            break;
        }
        if Instant::now() > until {
            return Err(anyhow!("the pong side did not answer"));
        }
    }
    while sub.try_recv().map_err(|e| anyhow!("{e}"))?.is_some() {}
    let mut samples = Vec::with_capacity(rounds);
    let payload = vec![1u8; out];
    for k in 0..rounds + 100 {
        let t0 = Instant::now();
        publisher.put(payload.clone()).wait().map_err(|e| anyhow!("{e}"))?;
        sub.recv_timeout(Duration::from_secs(5)).map_err(|e| anyhow!("{e}"))?.ok_or_else(|| anyhow!("a pong was lost"))?;
        if k >= 100 {
            samples.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    publisher.put(Vec::<u8>::new()).wait().map_err(|e| anyhow!("{e}"))?;
    let p = Percentiles::of(&mut samples);
    println!("{}", serde_json::to_string(&p)?);
    std::thread::sleep(Duration::from_millis(100));
    let _ = s.close().wait();
    Ok(())
}

/// The pong side: answers each ping with BACK bytes until an empty one.
fn pong(ep: &str, secret: &Path, sz: &str) -> anyhow::Result<()> {
    let (_, back) = sizes(sz)?;
    let creds = credentials::read(&credentials::file_of(secret, PONG)).map_err(|e| anyhow!(e))?;
    let ends = Endpoints { connect: vec![ep.into()], connect_timeout_ms: 30_000, ..Default::default() };
    let s = session::open_as(&ends, &creds, Role::Host).map_err(|e| anyhow!(e))?;
    let publisher = session::tick_publisher(&s, session::cmd_key(PONG)).map_err(|e| anyhow!(e))?;
    let sub = s.declare_subscriber(session::STATE_KEY).wait().map_err(|e| anyhow!("{e}"))?;
    let reply = vec![2u8; back];
    loop {
        let Some(m) = sub.recv_timeout(Duration::from_secs(60)).map_err(|e| anyhow!("{e}"))? else {
            return Err(anyhow!("no ping for 60 s"));
        };
        if m.payload().is_empty() {
            break;
        }
        publisher.put(reply.clone()).wait().map_err(|e| anyhow!("{e}"))?;
    }
    let _ = s.close().wait();
    Ok(())
}

/// The robot host of the raw round trip.
const PONG: &str = "pong";

/// The bytes of a state and of a command batch of `remote` robots at `arenas` arenas.
fn message_sizes(robots: usize, remote: usize, arenas: usize) -> (usize, usize) {
    (crate::wire::state_bytes(robots * arenas), crate::wire::batch_bytes(remote, arenas))
}

/// One measured configuration: `1 + followers` robots over `hosts` hosts (the world's and
/// `hosts - 1` robot hosts, each running `per_host` robots, the highest ids).
#[derive(Debug, Clone, Copy)]
struct Config {
    followers: usize,
    arenas: usize,
    hosts: usize,
    per_host: usize,
}

/// What a configuration's run gave: its summary, the world host's relay statistics and each
/// robot host's.
struct Measured {
    summary: Summary,
    world: Option<serde_json::Value>,
    robot_hosts: Vec<Option<serde_json::Value>>,
}

/// The robot host `k`'s name (1, 2, ...: b, c, ...).
fn host_name(k: usize) -> String {
    char::from(b'a' + k as u8).to_string()
}

/// One supervised lock-step run of `c` as host 0 and its robot hosts.
fn tick_run(em: &mut Emulated, exe: &Path, dir: &Path, c: Config, ticks: usize) -> anyhow::Result<Measured> {
    let name = format!("r{}-h{}-b{}{}", c.followers + 1, c.hosts, c.arenas, if em.low_latency { "-ll" } else { "" });
    let run = dir.join(&name);
    // a round before this one left its folder, and its credentials would be taken for this run's
    let _ = std::fs::remove_dir_all(&run);
    let port = 7447;
    let episodes = ticks.div_ceil(100).max(1);
    let mut text = format!(
        "name = \"bench\"\n[herding]\nleaders = 1\nfollowers = {}\n[run]\npolicy = \"drive\"\narenas = {}\nepisodes = {episodes}\nrecord = false\n",
        c.followers, c.arenas
    );
    if c.hosts > 1 {
        let listen: Vec<String> = (1..c.hosts).map(|k| format!("\"{}/{}:{port}\"", em.link.scheme(), world_addr(k))).collect();
        text += &format!("[hosts]\ntransport = \"{}\"\nlisten = [{}]\n", em.link.scheme(), listen.join(", "));
        for k in 1..c.hosts {
            text += &format!("[[hosts.remote]]\nname = \"{}\"\ncount = {}\n", host_name(k), c.per_host);
        }
    }
    let sc = dir.join(format!("{name}.toml"));
    std::fs::write(&sc, text)?;
    let args: Vec<String> = ["run", &sc.to_string_lossy(), "--out", &run.to_string_lossy()].iter().map(|s| s.to_string()).collect();
    let sup = em.start(0, exe, &args, &dir.join(format!("{name}-supervisor.log")))?;
    let mut agents = vec![];
    if c.hosts > 1 {
        let until = Instant::now() + Duration::from_secs(30);
        while !credentials::file_of(&run.join("hosts"), &host_name(c.hosts - 1)).exists() {
            if Instant::now() > until {
                return Err(anyhow!("the supervisor wrote no credentials"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        for k in 1..c.hosts {
            let work = dir.join(format!("{name}-work-{}", host_name(k)));
            let ep = format!("{}/{}:{port}", em.link.scheme(), world_addr(k));
            let secret = credentials::file_of(&run.join("hosts"), &host_name(k));
            let args: Vec<String> = ["host", "--connect", &ep, "--secret", &secret.to_string_lossy()]
                .iter()
                .map(|s| s.to_string())
                .chain(["--work".to_string(), work.to_string_lossy().to_string()])
                .collect();
            agents.push(em.start(k, exe, &args, &dir.join(format!("{name}-agent-{}.log", host_name(k))))?);
        }
    }
    let tail = |log: &str| {
        let text = std::fs::read_to_string(dir.join(format!("{name}-{log}.log"))).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(5)..].join("\n")
    };
    em.wait(sup, Duration::from_secs(900))
        .with_context(|| format!("the supervisor: {}\nthe agent of b: {}", tail("supervisor"), tail("agent-b")))?;
    for (k, a) in agents.into_iter().enumerate() {
        let log = format!("agent-{}", host_name(k + 1));
        em.wait(a, Duration::from_secs(60)).with_context(|| format!("the agent: {}", tail(&log)))?;
    }
    let json = |f: String| std::fs::read_to_string(run.join(f)).ok().and_then(|t| serde_json::from_str(&t).ok());
    Ok(Measured {
        summary: runtime::rundir::RunDir::read_json(&run.join("summary.json"))?,
        world: json("relay-stats.json".into()),
        robot_hosts: (1..c.hosts).map(|k| json(format!("relay-{}-stats.json", host_name(k)))).collect(),
    })
}

fn raw(em: &mut Emulated, exe: &Path, dir: &Path, rounds: usize, out: usize, back: usize) -> anyhow::Result<Percentiles> {
    let secret = dir.join("raw-credentials");
    let (sup, hosts) =
        credentials::make("bench", &[credentials::HostSpec { name: PONG.into(), listens: false }], em.link).map_err(|e| anyhow!(e))?;
    credentials::write_all(&secret, &sup, &hosts).map_err(|e| anyhow!(e))?;
    let ep = format!("{}/{}:7550", em.link.scheme(), world_addr(1));
    let sz = format!("{out}:{back}");
    let s = secret.to_string_lossy().to_string();
    let log = dir.join(format!("ping-{out}.log"));
    let ping = em.start(
        0,
        exe,
        &["bench", "hosts", "--ticks", &rounds.to_string(), "--zenoh-ping", &ep, "--secret", &s, "--sizes", &sz].map(String::from),
        &log,
    )?;
    let pong = em.start(
        1,
        exe,
        &["bench", "hosts", "--zenoh-pong", &ep, "--secret", &s, "--sizes", &sz].map(String::from),
        &dir.join("pong.log"),
    )?;
    em.wait(ping, Duration::from_secs(300))?;
    em.wait(pong, Duration::from_secs(30))?;
    let text = std::fs::read_to_string(&log)?;
    let line = text.lines().rev().find(|l| l.starts_with('{')).ok_or_else(|| anyhow!("the ping printed nothing: {text}"))?;
    Ok(serde_json::from_str(line)?)
}

fn num(v: &Option<serde_json::Value>, k: &str) -> f64 {
    v.as_ref().and_then(|v| v[k].as_f64()).unwrap_or(0.0)
}

/// Per second of the run's wall time.
fn per_s(v: f64, m: &Measured) -> f64 {
    v / m.summary.wall_s.max(1e-9)
}

/// Per tick of the run, in microseconds.
fn per_tick_us(v: f64, m: &Measured) -> f64 {
    v / m.summary.ticks.max(1) as f64 * 1e6
}

/// The median of `v`.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// The table of 1 leader + 5 followers on one host and on two, with the raw round trip: at each
/// B, `repeats` rounds of (raw round trip, one host, two hosts) back to back, each round's excess
/// of the two-host tick over the one-host tick + the raw round trip, and their median.
fn small_table(em: &mut Emulated, exe: &Path, dir: &Path, ticks: usize, repeats: usize) -> anyhow::Result<()> {
    println!("| 1 leader + 5 followers, lock-step | B | round | zenoh raw round trip p50 / p99 (us) | one host: tick p50 / p99 (us) | followers on host b: tick p50 / p99 (us) | excess over one host + raw, p50 (us) | whole tick p50, one / two hosts (us) | state B/s, msg/s (to b) | batch B/s, msg/s (from b) | commands per batch | relays' CPU per tick (us): world host, robot host |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for arenas in [1usize, 32] {
        let (out, back) = message_sizes(6, 5, arenas);
        let mut excess = vec![];
        for round in 1..=repeats {
            let p = raw(em, exe, dir, ticks, out, back)?;
            let one = tick_run(em, exe, dir, Config { followers: 5, arenas, hosts: 1, per_host: 0 }, ticks)?;
            let two = tick_run(em, exe, dir, Config { followers: 5, arenas, hosts: 2, per_host: 5 }, ticks)?;
            let (o, t, wr) = (&one.summary, &two.summary, &two.world);
            let e = t.tick_latency_us.p50 - o.tick_latency_us.p50 - p.p50;
            excess.push(e);
            let batches = num(wr, "batches");
            println!(
                "| | {arenas} | {round} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {e:.1} | {:.1} / {:.1} | {:.0}, {:.0} | {:.0}, {:.0} | {:.2} | {:.1}, {:.1} |",
                p.p50,
                p.p99,
                o.tick_latency_us.p50,
                o.tick_latency_us.p99,
                t.tick_latency_us.p50,
                t.tick_latency_us.p99,
                o.tick_total_us.p50,
                t.tick_total_us.p50,
                per_s(num(wr, "state_bytes"), &two),
                per_s(num(wr, "states"), &two),
                per_s(num(wr, "batch_bytes"), &two),
                per_s(batches, &two),
                num(wr, "commands") / batches.max(1.0),
                per_tick_us(num(wr, "cpu_s"), &two),
                per_tick_us(num(&two.robot_hosts[0], "cpu_s"), &two),
            );
            if t.deadline_misses > 0 {
                println!("(the two-host run at B = {arenas} missed {} deadlines)", t.deadline_misses);
            }
        }
        let lo = excess.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = excess.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        println!("| | {arenas} | median of {repeats} | | | | {:.1} (range {lo:.1} to {hi:.1}) | | | | | |", median(&mut excess));
    }
    Ok(())
}

/// The table of 200 robots on 1, 2 and 4 hosts (the robots split evenly, the world's host
/// keeping the leader and the rest).
fn large_table(em: &mut Emulated, exe: &Path, dir: &Path, ticks: usize, arenas_set: &[usize]) -> anyhow::Result<()> {
    println!("| lock-step tick, 200 robots | hosts (robots each: world's host, robot hosts) | B | tick p50 (us) | tick p99 (us) | whole tick p50 (us) | p50 / 1 host | per robot host: state B/s, msg/s in | batch B/s, msg/s out | batches per tick, commands per tick batch | batches short at the deadline | relays' CPU per tick (us): world host, each robot host |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &arenas in arenas_set {
        let mut base = None;
        for hosts in [1usize, 2, 4] {
            let per_host = if hosts == 1 { 0 } else { 200 / hosts };
            // the world steps 32 arenas of 200 discs in about 0.2 s a tick here
            let n = if arenas > 1 { (ticks / 10).max(100) } else { ticks };
            let m = tick_run(em, exe, dir, Config { followers: 199, arenas, hosts, per_host }, n)?;
            let t = &m.summary;
            let b = *base.get_or_insert(t.tick_latency_us.p50);
            let place =
                if hosts == 1 { "1 (200)".to_string() } else { format!("{hosts} ({}, {per_host} each)", 200 - per_host * (hosts - 1)) };
            let mean = |k: &str| m.robot_hosts.iter().map(|h| num(h, k)).sum::<f64>() / m.robot_hosts.len().max(1) as f64;
            let (states, sbytes, batches, bbytes) = (mean("states"), mean("state_bytes"), mean("batches"), mean("batch_bytes"));
            // the batches that answered a tick (the others: greetings at the start, late commands)
            let (tick_batches, tick_commands) = (mean("tick_batches"), mean("tick_commands"));
            let short: f64 = m.robot_hosts.iter().map(|h| num(h, "partial_batches")).sum();
            let cpu_world = per_tick_us(num(&m.world, "cpu_s"), &m);
            let cpu_host = per_tick_us(mean("cpu_s"), &m);
            if hosts == 1 {
                println!(
                    "| | {place} | {arenas} | {:.1} | {:.1} | {:.1} | 1.00 | | | | | |",
                    t.tick_latency_us.p50, t.tick_latency_us.p99, t.tick_total_us.p50
                );
            } else {
                println!(
                    "| | {place} | {arenas} | {:.1} | {:.1} | {:.1} | {:.2} | {:.0}, {:.0} | {:.0}, {:.0} | {:.3}, {:.1} | {short:.0} | {cpu_world:.1}, {cpu_host:.1} |",
                    t.tick_latency_us.p50,
                    t.tick_latency_us.p99,
                    t.tick_total_us.p50,
                    t.tick_latency_us.p50 / b.max(1e-9),
                    per_s(sbytes, &m),
                    per_s(states, &m),
                    per_s(bbytes, &m),
                    per_s(batches, &m),
                    tick_batches / t.ticks.max(1) as f64,
                    tick_commands / tick_batches.max(1.0),
                );
            }
            if t.deadline_misses > 0 {
                println!("(200 robots on {hosts} hosts at B = {arenas} missed {} deadlines)", t.deadline_misses);
            }
        }
    }
    Ok(())
}

/// The whole bench.
fn run(ticks: usize, repeats: usize) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let dir: PathBuf = std::env::temp_dir().join(format!("swarm-bench-hosts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let result = (|| -> anyhow::Result<()> {
        let mut em = Emulated::new(4)?;
        println!("emulated hosts: network namespaces, the world's host joined to each robot host by its own veth pair (10.231.200-202.0/24), a private /dev/shm each; 2 cores shared by all");
        // QUIC (the default), TLS, plain TCP, and zenoh's low-latency transport (plain TCP only)
        for (link, low_latency) in [(Link::Quic, false), (Link::Tls, false), (Link::Tcp, false), (Link::Tcp, true)] {
            em.low_latency = low_latency;
            em.link = link;
            let transport = match (link, low_latency) {
                (_, true) => "zenoh's low-latency transport (SWARM_ZENOH_LOWLATENCY=1), plain TCP",
                (Link::Quic, false) => "zenoh's default transport, QUIC (the default)",
                (Link::Tls, false) => "zenoh's default transport, TLS ([hosts] transport = \"tls\")",
                (Link::Tcp, false) => "zenoh's default transport, plain TCP ([hosts] transport = \"tcp\")",
            };
            println!();
            println!("{transport}:");
            small_table(&mut em, &exe, &dir, ticks, repeats)?;
            println!();
            if link == Link::Tls {
                // 200 robots over TLS on 4 emulated hosts did not all start: zenoh 1.10.2's TLS
                // link fails under load (docs/hosts.md) and the messages on it are lost
                println!("(200 robots: over QUIC and plain TCP only)");
                continue;
            }
            // a state of 200 robots at B = 32 (102 KiB) is more than the low-latency
            // transport's one 64 KiB batch
            large_table(&mut em, &exe, &dir, ticks, if low_latency { &[1] } else { &[1, 32] })?;
        }
        println!();
        println!(
            "(rates are over the whole run's wall time, start-up included; {ticks} ticks per configuration, {} for 200 robots at B = 32)",
            (ticks / 10).max(100)
        );
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}
