//! `swarm bench hosts`: on this machine, in one run, two emulated hosts (network namespaces
//! joined by a veth pair, each with its own `/dev/shm` and `/tmp/iceoryx2`): zenoh's raw round
//! trip between them with the sizes of this project's messages, then the lock-step tick of
//! 1 leader + 5 followers with every robot on one host and with the followers on the other,
//! at B = 1 and B = 32; bytes and messages per second each way, the relays' CPU per tick.

use crate::session::{self, Endpoints};
use anyhow::{anyhow, Context};
use runtime::rundir::{Percentiles, Summary};
use runtime::supervisor::remote::HostsBench;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// The veth subnet of the bench: 10.231.200.0/24.
const SUBNET: &str = "10.231.200";

fn sh(cmd: &str) -> bool {
    Command::new("sh").arg("-c").arg(cmd).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// Two namespaces and their link, removed (with every process started in them) on drop.
struct Emulated {
    ns: [String; 2],
    dev_b: String,
    procs: Vec<Child>,
    /// Every process on zenoh's low-latency transport (`SWARM_ZENOH_LOWLATENCY=1`).
    low_latency: bool,
}

impl Emulated {
    fn new() -> anyhow::Result<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err(anyhow!("swarm bench hosts needs root (it makes two network namespaces)"));
        }
        let tag = std::process::id() % 100_000;
        let e = Emulated {
            ns: [format!("swbench{tag}a"), format!("swbench{tag}b")],
            dev_b: format!("swbb{tag}"),
            procs: vec![],
            low_latency: false,
        };
        let va = format!("swba{tag}");
        let [a, b] = &e.ns;
        let vb = &e.dev_b;
        for s in [
            format!("ip netns add {a}"),
            format!("ip netns add {b}"),
            format!("ip link add {va} type veth peer name {vb}"),
            format!("ip link set {va} netns {a}"),
            format!("ip link set {vb} netns {b}"),
            format!("ip -n {a} addr add {SUBNET}.1/24 dev {va}"),
            format!("ip -n {b} addr add {SUBNET}.2/24 dev {vb}"),
            format!("ip -n {a} link set {va} up"),
            format!("ip -n {b} link set {vb} up"),
            format!("ip -n {a} link set lo up"),
            format!("ip -n {b} link set lo up"),
        ] {
            if !sh(&s) {
                return Err(anyhow!("`{s}` failed"));
            }
        }
        Ok(e)
    }

    /// `swarm ARGS` as host 0 or 1 (its namespace, a private /dev/shm and /tmp/iceoryx2).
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
    run(a.ticks)
}

fn sizes(s: &str) -> anyhow::Result<(usize, usize)> {
    let (o, b) = s.split_once(':').ok_or_else(|| anyhow!("sizes OUT:BACK"))?;
    Ok((o.parse()?, b.parse()?))
}

/// The ping side: `rounds` round trips of OUT bytes out and BACK bytes back, one at a time;
/// prints the percentiles as JSON.
fn ping(ep: &str, secret: &Path, rounds: usize, sz: &str) -> anyhow::Result<()> {
    let (out, _) = sizes(sz)?;
    let s = session::open(session::config(&Endpoints { listen: vec![ep.into()], ..Default::default() }, secret).map_err(|e| anyhow!(e))?)
        .map_err(|e| anyhow!(e))?;
    let publisher = s
        .declare_publisher("swarm/bench/ping")
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let sub = s.declare_subscriber("swarm/bench/pong").wait().map_err(|e| anyhow!("{e}"))?;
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
    let s = session::open(
        session::config(&Endpoints { connect: vec![ep.into()], connect_timeout_ms: 30_000, ..Default::default() }, secret)
            .map_err(|e| anyhow!(e))?,
    )
    .map_err(|e| anyhow!(e))?;
    let publisher = s
        .declare_publisher("swarm/bench/pong")
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let sub = s.declare_subscriber("swarm/bench/ping").wait().map_err(|e| anyhow!("{e}"))?;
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

/// The bytes of a state and of a command batch of `remote` robots at `arenas` arenas.
fn message_sizes(robots: usize, remote: usize, arenas: usize) -> (usize, usize) {
    let state = 1 + crate::wire::STATE_HEADER_BYTES + 4 + robots * arenas * 16;
    let batch = 5 + remote * (crate::wire::COMMAND_HEADER_BYTES + 4 + arenas * crate::wire::ARENA_COMMAND_BYTES);
    (state, batch)
}

/// One supervised run of 1 leader + 5 followers as host 0, the followers on host 1 when
/// `two`; its summary and the relay statistics (world host's, robot host's).
fn tick_run(
    em: &mut Emulated,
    exe: &Path,
    dir: &Path,
    arenas: usize,
    ticks: usize,
    two: bool,
) -> anyhow::Result<(Summary, Option<serde_json::Value>, Option<serde_json::Value>)> {
    let name = format!("b{arenas}-{}{}", if two { "two" } else { "one" }, if em.low_latency { "-ll" } else { "" });
    let run = dir.join(&name);
    let ep = format!("tcp/{SUBNET}.1:7447");
    let episodes = ticks.div_ceil(100).max(1);
    let mut text = format!("name = \"bench\"\n[run]\npolicy = \"drive\"\narenas = {arenas}\nepisodes = {episodes}\nrecord = false\n");
    if two {
        text += &format!("[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 5\n");
    }
    let sc = dir.join(format!("{name}.toml"));
    std::fs::write(&sc, text)?;
    let args: Vec<String> = ["run", &sc.to_string_lossy(), "--out", &run.to_string_lossy()].iter().map(|s| s.to_string()).collect();
    let sup = em.start(0, exe, &args, &dir.join(format!("{name}-supervisor.log")))?;
    let agent = if two {
        let until = Instant::now() + Duration::from_secs(30);
        while !run.join("secret").exists() {
            if Instant::now() > until {
                return Err(anyhow!("the supervisor wrote no secret"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let work = dir.join(format!("{name}-work"));
        let args: Vec<String> =
            ["host", "--connect", &ep, "--secret", &run.join("secret").to_string_lossy(), "--name", "b", "--work", &work.to_string_lossy()]
                .iter()
                .map(|s| s.to_string())
                .collect();
        Some(em.start(1, exe, &args, &dir.join(format!("{name}-agent.log")))?)
    } else {
        None
    };
    let tail = |log: &str| {
        let text = std::fs::read_to_string(dir.join(format!("{name}-{log}.log"))).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(5)..].join("\n")
    };
    em.wait(sup, Duration::from_secs(600))
        .with_context(|| format!("the supervisor: {}\nthe agent: {}", tail("supervisor"), tail("agent")))?;
    if let Some(k) = agent {
        em.wait(k, Duration::from_secs(30)).with_context(|| format!("the agent: {}", tail("agent")))?;
    }
    let summary: Summary = runtime::rundir::RunDir::read_json(&run.join("summary.json"))?;
    let world_relay = std::fs::read_to_string(run.join("relay-stats.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    let host_relay = std::fs::read_to_string(run.join("relay-b-stats.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    Ok((summary, world_relay, host_relay))
}

fn raw(em: &mut Emulated, exe: &Path, dir: &Path, rounds: usize, out: usize, back: usize) -> anyhow::Result<Percentiles> {
    let secret = dir.join("secret");
    std::fs::write(&secret, "swarm:bench0123456789\n")?;
    let ep = format!("tcp/{SUBNET}.1:7550");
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

/// The whole bench.
fn run(ticks: usize) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let dir: PathBuf = std::env::temp_dir().join(format!("swarm-bench-hosts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let result = (|| -> anyhow::Result<()> {
        let mut em = Emulated::new()?;
        println!("two emulated hosts: network namespaces joined by a veth pair ({SUBNET}.1, .2), a private /dev/shm each; 2 cores shared by both");
        for low_latency in [false, true] {
            em.low_latency = low_latency;
            let transport =
                if low_latency { "zenoh's low-latency transport (SWARM_ZENOH_LOWLATENCY=1)" } else { "zenoh's default transport" };
            println!();
            println!("{transport}:");
            println!("| zenoh raw round trip, one at a time | bytes out / back | p50 (us) | p99 (us) |");
            println!("|---|---|---|---|");
            let mut raws = vec![];
            for arenas in [1usize, 32] {
                let (out, back) = message_sizes(6, 5, arenas);
                let p = raw(&mut em, &exe, &dir, ticks, out, back)?;
                println!("| a state out, 5 robots' command batch back, B = {arenas} | {out} / {back} | {:.1} | {:.1} |", p.p50, p.p99);
                raws.push(p);
            }
            println!();
            println!("| lock-step tick, 1 leader + 5 followers | B | tick p50 (us) | tick p99 (us) | whole tick p50 (us) | 2 hosts - 1 host, p50 (us) | zenoh raw p50 (us) | excess over 1 host + raw (us) | state B/s, msg/s (to host b) | batch B/s, msg/s (from b) | commands per batch | relays' CPU per tick (us): world host, robot host |");
            println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
            for (i, arenas) in [1usize, 32].into_iter().enumerate() {
                let (one, _, _) = tick_run(&mut em, &exe, &dir, arenas, ticks, false)?;
                println!(
                    "| all on one host | {arenas} | {:.1} | {:.1} | {:.1} | | | | | | | |",
                    one.tick_latency_us.p50, one.tick_latency_us.p99, one.tick_total_us.p50
                );
                let (two, wr, hr) = tick_run(&mut em, &exe, &dir, arenas, ticks, true)?;
                let wall = two.wall_s.max(1e-9);
                let states = num(&wr, "states");
                let batches = num(&wr, "batches");
                let cpu_world = (num(&wr, "cpu_s") + num(&wr, "cpu_commands_s")) / two.ticks.max(1) as f64 * 1e6;
                let cpu_host = num(&hr, "cpu_s") / two.ticks.max(1) as f64 * 1e6;
                let excess = two.tick_latency_us.p50 - one.tick_latency_us.p50 - raws[i].p50;
                println!(
                    "| followers on host b | {arenas} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0}, {:.0} | {:.0}, {:.0} | {:.2} | {cpu_world:.1}, {cpu_host:.1} |",
                    two.tick_latency_us.p50,
                    two.tick_latency_us.p99,
                    two.tick_total_us.p50,
                    two.tick_latency_us.p50 - one.tick_latency_us.p50,
                    raws[i].p50,
                    excess,
                    num(&wr, "state_bytes") / wall,
                    states / wall,
                    num(&wr, "batch_bytes") / wall,
                    batches / wall,
                    num(&wr, "commands") / batches.max(1.0),
                );
                if two.deadline_misses > 0 {
                    println!("(the two-host run at B = {arenas} missed {} deadlines)", two.deadline_misses);
                }
            }
        }
        println!();
        println!("(rates are over the whole run's wall time, start-up included; {ticks} ticks per configuration)");
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}
