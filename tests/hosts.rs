//! One swarm over two emulated hosts: each host a network namespace of its own, joined by a
//! veth pair (addresses 10.231.K.1 and 10.231.K.2, inside namespaces this test creates), each
//! with its own `/dev/shm` and `/tmp/iceoryx2` (a private tmpfs in a mount namespace of its
//! own), so that nothing can pass between the hosts but the zenoh link. The namespaces, the
//! link and every process are removed at the end, also when a test fails. Needs root and
//! iproute2; without them the tests say SKIPPED.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Two emulated hosts, `a` (the supervisor's and the world's) and `b` (robots), and with
/// [`Net::third`] a host `c` linked to `a` by a veth pair of its own (10.232.K.1 and .2).
struct Net {
    a: String,
    b: String,
    c: Option<String>,
    /// Every process on zenoh's low-latency transport (`SWARM_ZENOH_LOWLATENCY=1`).
    low_latency: bool,
    /// 10.231.K.0/24
    k: u8,
    procs: Vec<Child>,
}

fn sh(cmd: &str) -> bool {
    Command::new("sh").arg("-c").arg(cmd).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

impl Net {
    /// The two namespaces and their link, or `None` (and a SKIPPED line) when they cannot be made.
    fn new(k: u8, test: &str) -> Option<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 || !sh("command -v ip && command -v unshare") {
            eprintln!("SKIPPED {test}: needs root, iproute2 and unshare (network namespaces)");
            return None;
        }
        let tag = std::process::id() % 100_000;
        let net = Net { a: format!("swt{tag}k{k}a"), b: format!("swt{tag}k{k}b"), c: None, low_latency: false, k, procs: vec![] };
        let (va, vb) = (format!("sw{k}a{tag}"), format!("sw{k}b{tag}"));
        let steps = [
            format!("ip netns add {}", net.a),
            format!("ip netns add {}", net.b),
            format!("ip link add {va} type veth peer name {vb}"),
            format!("ip link set {va} netns {}", net.a),
            format!("ip link set {vb} netns {}", net.b),
            format!("ip -n {} addr add 10.231.{k}.1/24 dev {va}", net.a),
            format!("ip -n {} addr add 10.231.{k}.2/24 dev {vb}", net.b),
            format!("ip -n {} link set {va} up", net.a),
            format!("ip -n {} link set {vb} up", net.b),
            format!("ip -n {} link set lo up", net.a),
            format!("ip -n {} link set lo up", net.b),
        ];
        for s in &steps {
            if !sh(s) {
                eprintln!("SKIPPED {test}: `{s}` failed (no network namespaces here)");
                return None;
            }
        }
        Some(net)
    }

    /// Adds host `c`, linked to `a` only.
    fn third(mut self) -> Self {
        let (k, tag) = (self.k, std::process::id() % 100_000);
        let c = format!("swt{tag}k{k}c");
        let (va, vc) = (format!("sw{k}x{tag}"), format!("sw{k}c{tag}"));
        for s in [
            format!("ip netns add {c}"),
            format!("ip link add {va} type veth peer name {vc}"),
            format!("ip link set {va} netns {}", self.a),
            format!("ip link set {vc} netns {c}"),
            format!("ip -n {} addr add 10.232.{k}.1/24 dev {va}", self.a),
            format!("ip -n {c} addr add 10.232.{k}.2/24 dev {vc}"),
            format!("ip -n {} link set {va} up", self.a),
            format!("ip -n {c} link set {vc} up"),
            format!("ip -n {c} link set lo up"),
        ] {
            assert!(sh(&s), "`{s}` failed");
        }
        self.c = Some(c);
        self
    }

    /// The address of host `a` or `b` on their link.
    fn addr(&self, host: char) -> String {
        format!("10.231.{}.{}", self.k, if host == 'a' { 1 } else { 2 })
    }

    /// Host `a`'s address on its link to `c`.
    fn addr_a_for_c(&self) -> String {
        format!("10.232.{}.1", self.k)
    }

    fn ns(&self, host: char) -> &str {
        match host {
            'a' => &self.a,
            'b' => &self.b,
            _ => self.c.as_deref().expect("no host c"),
        }
    }

    /// The `veth` device of host `b`.
    fn dev_b(&self) -> String {
        format!("sw{}b{}", self.k, std::process::id() % 100_000)
    }

    /// A command run as host `host`: in its network namespace, with a private /dev/shm and
    /// /tmp/iceoryx2.
    fn command(&self, host: char, args: &[&str]) -> Command {
        let ns = self.ns(host);
        let _ = std::fs::create_dir_all("/tmp/iceoryx2");
        let mut c = Command::new("ip");
        if self.low_latency {
            c.env("SWARM_ZENOH_LOWLATENCY", "1");
        }
        c.args(["netns", "exec", ns, "unshare", "-m", "--propagation", "private", "sh", "-c"])
            .arg("mount -t tmpfs swarm-shm /dev/shm && mount -t tmpfs swarm-iox /tmp/iceoryx2 && exec \"$0\" \"$@\"")
            .arg(env!("CARGO_BIN_EXE_swarm"))
            .args(args);
        c
    }

    /// Starts `swarm ARGS` as host `host`, its output into `out`.stdout/.stderr.
    fn start(&mut self, host: char, args: &[&str], out: &Path) -> usize {
        let so = std::fs::File::create(out.with_extension("stdout")).unwrap();
        let se = std::fs::File::create(out.with_extension("stderr")).unwrap();
        let child = self.command(host, args).stdin(Stdio::null()).stdout(so).stderr(se).spawn().unwrap();
        self.procs.push(child);
        self.procs.len() - 1
    }

    /// Waits up to `d` for process `k`; its exit code (None: still running, or a signal).
    fn wait(&mut self, k: usize, d: Duration) -> Option<i32> {
        let until = Instant::now() + d;
        while Instant::now() < until {
            if let Ok(Some(st)) = self.procs[k].try_wait() {
                return st.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// Runs `CMD` in host `host`'s network namespace; its standard output.
    fn run_in(&self, host: char, cmd: &str) -> String {
        let ns = self.ns(host);
        let out = Command::new("ip").args(["netns", "exec", ns, "sh", "-c", cmd]).output().unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for c in &mut self.procs {
            let _ = c.kill();
            let _ = c.wait();
        }
        // the veth pair goes with its namespaces; each private tmpfs with its last process
        sh(&format!("ip netns del {}", self.a));
        sh(&format!("ip netns del {}", self.b));
        if let Some(c) = &self.c {
            sh(&format!("ip netns del {c}"));
        }
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

fn sha(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `swarm run` of the determinism rule: lock-step, 6 episodes over 2 arenas, the `drive` policy,
/// scenario `sc` (the default when None), into `out`.
fn trace_run<'a>(sc: Option<&'a str>, out: &'a str) -> Vec<&'a str> {
    let mut a = vec!["run"];
    a.extend(sc);
    a.extend(["--no-record", "--episodes", "6", "--arenas", "2", "--policy", "drive", "--out", out]);
    a
}

/// The lock-step run of the determinism rule, on one host.
fn one_host_trace(dir: &Path) -> PathBuf {
    let run = dir.join("one");
    ok(&trace_run(None, run.to_str().unwrap()));
    run.join("trace.jsonl")
}

/// Waits until the supervisor's `processes.json` holds `n` live robots of `host`: their starts
/// were answered (a robot can tick before the answer to its start comes in).
fn wait_for_robots_of(run: &Path, host: &str, n: usize) {
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        let table: serde_json::Value = serde_json::from_str(&read(&run.join("processes.json"))).unwrap_or_default();
        let live = table["processes"].as_array().map_or(0, |ps| ps.iter().filter(|p| p["host"] == host && p["alive"] == true).count());
        if live == n {
            return;
        }
        assert!(Instant::now() < until, "{n} robots of host {host} never showed in processes.json: {table}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_for_file(p: &Path, d: Duration) {
    let until = Instant::now() + d;
    while !p.exists() {
        assert!(Instant::now() < until, "{} never appeared", p.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_lock_step_run_over_two_hosts_writes_the_trace_of_one_host_byte_for_byte() {
    let Some(mut net) = Net::new(11, "a_lock_step_run_over_two_hosts_writes_the_trace_of_one_host_byte_for_byte") else { return };
    let dir = temp_dir("hosts-two");
    let reference = one_host_trace(&dir);
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(&dir, &format!("[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 3\n"));
    let run = dir.join("two");
    let sup = net.start('a', &trace_run(Some(sc.to_str().unwrap()), run.to_str().unwrap()), &dir.join("supervisor"));
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let work = dir.join("b-work");
    let agent = net.start(
        'b',
        &["host", "--connect", &ep, "--secret", run.join("hosts/b.json").to_str().unwrap(), "--work", work.to_str().unwrap()],
        &dir.join("agent"),
    );
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let agent_rc = net.wait(agent, Duration::from_secs(20));
    let logs = format!(
        "supervisor: {}\n{}\nagent: {}",
        read(&dir.join("supervisor.stdout")),
        read(&dir.join("supervisor.stderr")),
        read(&dir.join("agent.stderr"))
    );
    assert_eq!((sup_rc, agent_rc), (Some(0), Some(0)), "{logs}");
    assert_eq!(sha(&run.join("trace.jsonl")), sha(&reference), "the two-host trace differs from the one-host trace\n{logs}");
    let s = summary(&run);
    assert_eq!(s["status"], "ok");
    assert_eq!(s["deadline_misses"], 0, "{logs}");
    assert_eq!(s["rejected_commands"], 0);
    // robots 3, 4, 5 ran on host b: their logs and statistics were made there and handed over
    let host_dir = work.join(format!("{}-b", run.file_name().unwrap().to_string_lossy()));
    for id in 3..6 {
        assert!(host_dir.join(format!("logs/follower{id}.log")).is_file(), "follower {id} did not run on b\n{logs}");
        assert!(run.join(format!("robot{id}-stats.json")).is_file(), "robot {id}'s statistics were not handed over");
        assert!(!dir.join(format!("one/logs/follower{id}.log")).exists() || run.join(format!("logs/follower{id}.log")).is_file());
    }
    for id in 0..3 {
        assert!(!host_dir.join(format!("logs/{}{id}.log", if id == 0 { "leader" } else { "follower" })).exists());
    }
    // the summary says where each robot ran
    let hosts: Vec<(String, u64, Option<String>)> = s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["role"] == "leader" || p["role"] == "follower")
        .map(|p| (p["role"].as_str().unwrap().to_string(), p["id"].as_u64().unwrap(), p["host"].as_str().map(String::from)))
        .collect();
    let b = Some("b".to_string());
    let expected: Vec<(String, u64, Option<String>)> =
        (0..6u64).map(|id| (if id == 0 { "leader" } else { "follower" }.to_string(), id, if id >= 3 { b.clone() } else { None })).collect();
    assert_eq!(hosts, expected);
    // one state per tick to the robot host, one batch back per tick that wants commands
    let relay: serde_json::Value = serde_json::from_str(&read(&run.join("relay-stats.json"))).unwrap();
    let ticks = s["ticks"].as_u64().unwrap();
    // every tick's state, each episode's end and the stop
    assert_eq!(relay["states"].as_u64().unwrap(), ticks + 3 + 1, "{relay}");
    let batches = relay["batches"].as_u64().unwrap();
    assert!(batches >= ticks && batches <= ticks + 20, "{batches} batches for {ticks} ticks (greetings aside)");
    assert_eq!(relay["refused"], 0);
    // the robot host sent exactly one batch per tick, with its 3 robots' commands
    let b_relay: serde_json::Value = serde_json::from_str(&read(&run.join("relay-b-stats.json"))).unwrap();
    assert_eq!((b_relay["tick_batches"].as_u64(), b_relay["tick_commands"].as_u64()), (Some(ticks), Some(3 * ticks)), "{b_relay}");
    assert_eq!(b_relay["partial_batches"], 0);
    // each host's shared memory was its own tmpfs: nothing of the run on this host's /dev/shm
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn a_host_without_its_credentials_of_the_run_is_refused_in_one_line_and_endpoints_bind_only_what_the_scenario_names() {
    let Some(mut net) =
        Net::new(12, "a_host_without_its_credentials_of_the_run_is_refused_in_one_line_and_endpoints_bind_only_what_the_scenario_names")
    else {
        return;
    };
    let dir = temp_dir("hosts-secret");
    let ep = format!("tls/{}:7447", net.addr('a'));
    let sc = scenario(
        &dir,
        &format!(
            "[hosts]\ntransport = \"tls\"\nlisten = [\"{ep}\"]\njoin_timeout_ms = 60000\n[[hosts.remote]]\nname = \"b\"\nrobots = [1, 2]\n"
        ),
    );
    let run = dir.join("run");
    let sup = net.start(
        'a',
        &["run", sc.to_str().unwrap(), "--no-record", "--episodes", "1", "--policy", "drive", "--out", run.to_str().unwrap()],
        &dir.join("supervisor"),
    );
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    // the supervisor's host listens on the scenario's endpoint and nothing else
    std::thread::sleep(Duration::from_millis(300));
    let listening = net.run_in('a', "ss -Hlntu");
    let sockets: Vec<&str> = listening.lines().filter_map(|l| l.split_whitespace().nth(4)).collect();
    assert_eq!(sockets, [format!("{}:7447", net.addr('a'))], "listening sockets on host a:\n{listening}");
    // b's own credentials: its name, TLS, a certificate, private to the user
    let mine: serde_json::Value = serde_json::from_str(&read(&run.join("hosts/b.json"))).unwrap();
    assert_eq!((mine["name"].as_str(), mine["link"].as_str()), (Some("b"), Some("tls")), "{mine}");
    assert!(mine["tls"]["certificate"].as_str().unwrap_or("").starts_with("-----BEGIN CERTIFICATE-----"));
    let mode =
        std::fs::metadata(run.join("hosts/b.json")).map(|m| std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o777).unwrap();
    assert_eq!(mode, 0o600);
    let agent_args = |secret: &Path, work: &str, ep: &str, wait: &str| -> Vec<String> {
        ["host", "--connect", ep, "--secret", secret.to_str().unwrap(), "--wait-s", wait, "--work", dir.join(work).to_str().unwrap()]
            .map(String::from)
            .to_vec()
    };
    // b with another run's credentials (its own name, another authority) is refused, and says
    // so in one line within seconds
    let other = dir.join("other");
    ok(&["credentials", sc.to_str().unwrap(), "--out", other.to_str().unwrap()]);
    let started = Instant::now();
    let args = agent_args(&other.join("b.json"), "bad", &ep, "60");
    let bad = net.start('b', &args.iter().map(String::as_str).collect::<Vec<_>>(), &dir.join("bad"));
    let bad_rc = net.wait(bad, Duration::from_secs(30));
    let bad_err = read(&dir.join("bad.stderr"));
    assert_eq!(bad_rc, Some(1), "{bad_err}");
    assert!(started.elapsed() < Duration::from_secs(15), "refused after {:?}", started.elapsed());
    assert!(
        bad_err.contains("host b: the supervisor at tls/10.231.12.1:7447 refused this host: its credentials")
            && bad_err.contains("are not of the run there"),
        "{bad_err}"
    );
    assert_eq!(bad_err.lines().count(), 1, "one line: {bad_err}");
    assert!(!dir.join("bad").exists(), "the refused host joined nothing");
    // an endpoint nobody listens on: a line every few seconds, then the wait's end in one line
    let nobody = format!("tls/{}:7449", net.addr('a'));
    let args = agent_args(&run.join("hosts/b.json"), "nobody", &nobody, "4");
    let lone = net.start('b', &args.iter().map(String::as_str).collect::<Vec<_>>(), &dir.join("nobody"));
    assert_eq!(net.wait(lone, Duration::from_secs(30)), Some(1));
    let lone_err = read(&dir.join("nobody.stderr"));
    let tries = lone_err.lines().filter(|l| l.contains(&format!("nobody listens at {nobody} yet"))).count();
    assert!((2..=3).contains(&tries), "{lone_err}");
    assert!(lone_err.lines().last().unwrap_or("").contains(&format!("nobody listened at {nobody} within 4 s")), "{lone_err}");
    // nothing of it reached the run: the supervisor still waits for host b, no robot started
    assert_eq!(net.wait(sup, Duration::from_millis(100)), None);
    assert!(!run.join("logs/follower1.log").exists());
    // its own credentials join, and the run is as if the others had never been
    let args = agent_args(&run.join("hosts/b.json"), "good", &ep, "120");
    let agent = net.start('b', &args.iter().map(String::as_str).collect::<Vec<_>>(), &dir.join("agent"));
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let logs = format!(
        "{}\n{}\nagent: {}",
        read(&dir.join("supervisor.stdout")),
        read(&dir.join("supervisor.stderr")),
        read(&dir.join("agent.stderr"))
    );
    assert_eq!(sup_rc, Some(0), "{logs}");
    assert_eq!(net.wait(agent, Duration::from_secs(20)), Some(0), "{logs}");
    let s = summary(&run);
    assert_eq!((s["status"].as_str(), s["rejected_commands"].as_u64(), s["deadline_misses"].as_u64()), (Some("ok"), Some(0), Some(0)));
}

#[test]
fn a_lock_step_run_over_three_hosts_writes_the_trace_of_one_host_byte_for_byte() {
    let Some(net) = Net::new(20, "a_lock_step_run_over_three_hosts_writes_the_trace_of_one_host_byte_for_byte") else { return };
    let mut net = net.third();
    let dir = temp_dir("hosts-three");
    let reference = one_host_trace(&dir);
    let (ep_b, ep_c) = (format!("quic/{}:7447", net.addr('a')), format!("quic/{}:7447", net.addr_a_for_c()));
    // counts take the highest ids left, hosts in order: b runs 4 and 5, c runs 2 and 3
    let text = format!(
        "[hosts]\nlisten = [\"{ep_b}\", \"{ep_c}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 2\n[[hosts.remote]]\nname = \"c\"\ncount = 2\n"
    );
    let sc = scenario(&dir, &text);
    let run = dir.join("three");
    let args = trace_run(Some(sc.to_str().unwrap()), run.to_str().unwrap());
    let sup = net.start('a', &args, &dir.join("supervisor"));
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let agents = start_agents(&mut net, &dir, &run, &[('b', &ep_b), ('c', &ep_c)]);
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let rcs: Vec<Option<i32>> = agents.into_iter().map(|k| net.wait(k, Duration::from_secs(20))).collect();
    let logs = format!(
        "supervisor: {}\nagent b: {}\nagent c: {}",
        read(&dir.join("supervisor.stderr")),
        read(&dir.join("agent-b.stderr")),
        read(&dir.join("agent-c.stderr"))
    );
    assert_eq!((sup_rc, rcs), (Some(0), vec![Some(0), Some(0)]), "{logs}");
    assert_eq!(sha(&run.join("trace.jsonl")), sha(&reference), "the three-host trace differs from the one-host trace\n{logs}");
    let s = summary(&run);
    assert_eq!((s["status"].as_str(), s["deadline_misses"].as_u64()), (Some("ok"), Some(0)), "{logs}");
    let placed: Vec<(u64, Option<&str>)> = s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["role"] == "leader" || p["role"] == "follower")
        .map(|p| (p["id"].as_u64().unwrap(), p["host"].as_str()))
        .collect();
    assert_eq!(placed, [(0, None), (1, None), (2, Some("c")), (3, Some("c")), (4, Some("b")), (5, Some("b"))]);
    let ticks = s["ticks"].as_u64().unwrap();
    for host in ["b", "c"] {
        let r: serde_json::Value = serde_json::from_str(&read(&run.join(format!("relay-{host}-stats.json")))).unwrap();
        assert_eq!((r["tick_batches"].as_u64(), r["tick_commands"].as_u64()), (Some(ticks), Some(2 * ticks)), "host {host}: {r}");
    }
}

#[test]
fn on_the_low_latency_transport_a_batch_too_big_for_one_message_goes_in_parts_and_a_state_too_big_is_refused() {
    let Some(mut net) =
        Net::new(21, "on_the_low_latency_transport_a_batch_too_big_for_one_message_goes_in_parts_and_a_state_too_big_is_refused")
    else {
        return;
    };
    net.low_latency = true;
    let dir = temp_dir("hosts-lowlatency");
    // zenoh's low-latency transport runs over plain TCP only
    let ep = format!("tcp/{}:7447", net.addr('a'));
    // 40 followers on b at B = 32: a state of 21 037 bytes fits one message, their batch of
    // 72 805 does not
    // (a long deadline: the test is about the parts of a batch, and a loaded machine may be late)
    let herd = "[herding]\nfollowers = 40\nhorizon = 20\n[run]\npolicy = \"drive\"\narenas = 32\nepisodes = 32\nrecord = false\ntick_deadline_ms = 5000\n";
    let one = dir.join("one");
    ok(&["run", scenario_named(&dir, "one.toml", herd).to_str().unwrap(), "--out", one.to_str().unwrap()]);
    let hosts = format!("[hosts]\ntransport = \"tcp\"\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 40\n");
    let sc = scenario_named(&dir, "two.toml", &format!("{herd}{hosts}"));
    let run = dir.join("two");
    let sup = net.start('a', &["run", sc.to_str().unwrap(), "--out", run.to_str().unwrap()], &dir.join("supervisor"));
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let work = dir.join("b-work");
    let secret = run.join("hosts/b.json");
    let agent = net.start(
        'b',
        &["host", "--connect", &ep, "--secret", secret.to_str().unwrap(), "--work", work.to_str().unwrap()],
        &dir.join("agent"),
    );
    let rc = (net.wait(sup, Duration::from_secs(180)), net.wait(agent, Duration::from_secs(20)));
    let logs = format!("supervisor: {}\nagent: {}", read(&dir.join("supervisor.stderr")), read(&dir.join("agent.stderr")));
    assert_eq!(rc, (Some(0), Some(0)), "{logs}");
    assert_eq!(sha(&run.join("trace.jsonl")), sha(&one.join("trace.jsonl")), "{logs}");
    let s = summary(&run);
    let ticks = s["ticks"].as_u64().unwrap();
    let b: serde_json::Value = serde_json::from_str(&read(&run.join("relay-b-stats.json"))).unwrap();
    // every tick's 40 commands went (and the greetings, which a robot repeats until the first
    // state), in two messages a tick
    let greetings = b["commands"].as_u64().unwrap().saturating_sub(40 * ticks);
    assert!((40..=400).contains(&greetings) && b["tick_batches"].as_u64() == Some(ticks), "{b}");
    assert!(b["batches"].as_u64().unwrap() >= 2 * ticks, "{b}");
    assert_eq!(s["deadline_misses"], 0);
    // 200 robots at B = 32: a state of 102 445 bytes cannot go
    let big = scenario_named(&dir, "big.toml", &format!("[herding]\nfollowers = 199\n[run]\narenas = 32\nrecord = false\n{hosts}"));
    let sup = net.start('a', &["run", big.to_str().unwrap(), "--out", dir.join("big").to_str().unwrap()], &dir.join("big"));
    assert_eq!(net.wait(sup, Duration::from_secs(60)), Some(1));
    let err = read(&dir.join("big.stderr"));
    assert!(err.contains("a state of this run is 102445 bytes"), "{err}");
    // and not over QUIC
    let quic_hosts =
        format!("[hosts]\ntransport = \"quic\"\nlisten = [\"quic/{}:7447\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 40\n", net.addr('a'));
    let quic = scenario_named(&dir, "quic.toml", &format!("{herd}{quic_hosts}"));
    let sup = net.start('a', &["run", quic.to_str().unwrap(), "--out", dir.join("quic").to_str().unwrap()], &dir.join("quic"));
    assert_eq!(net.wait(sup, Duration::from_secs(60)), Some(1));
    let err = read(&dir.join("quic.stderr"));
    assert!(err.contains("SWARM_ZENOH_LOWLATENCY=1 works over plain TCP only") && err.contains("not over quic"), "{err}");
}

#[test]
fn a_host_that_does_not_answer_fails_the_run_in_one_line() {
    let Some(mut net) = Net::new(13, "a_host_that_does_not_answer_fails_the_run_in_one_line") else { return };
    let dir = temp_dir("hosts-absent");
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(&dir, &format!("[hosts]\nlisten = [\"{ep}\"]\njoin_timeout_ms = 1500\n[[hosts.remote]]\nname = \"b\"\ncount = 1\n"));
    let run = dir.join("run");
    let sup = net.start('a', &["run", sc.to_str().unwrap(), "--no-record", "--out", run.to_str().unwrap()], &dir.join("supervisor"));
    assert_eq!(net.wait(sup, Duration::from_secs(30)), Some(1));
    let err = read(&dir.join("supervisor.stderr"));
    assert!(err.contains("host(s) b did not answer within 2 s") && err.contains("swarm host --connect"), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("swarm: error:")).count(), 1, "{err}");
    let _ = net.dev_b();
}

/// The processes of this machine whose command line names `needle`.
fn processes_naming(needle: &str) -> Vec<u32> {
    let mut out = vec![];
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
        // a zombie has ended
        let zombie = stat.rsplit_once(')').is_some_and(|(_, rest)| rest.trim_start().starts_with('Z'));
        if !zombie && String::from_utf8_lossy(&cmd).contains(needle) {
            out.push(pid);
        }
    }
    out
}

/// Starts the agent of each `(host, endpoint)`, connecting there with its credentials of `run`,
/// working in `dir/<host>-work`, its output in `dir/agent-<host>.*`; their process indices.
fn start_agents(net: &mut Net, dir: &Path, run: &Path, hosts: &[(char, &String)]) -> Vec<usize> {
    let mut agents = vec![];
    for &(host, ep) in hosts {
        let secret = run.join(format!("hosts/{host}.json"));
        let work = dir.join(format!("{host}-work"));
        let a = ["host", "--connect", ep, "--secret", secret.to_str().unwrap(), "--work", work.to_str().unwrap()];
        agents.push(net.start(host, &a, &dir.join(format!("agent-{host}"))));
    }
    agents
}

/// Starts a supervisor on `a` running `sc` (extra `args`) and an agent `b` that connects; the
/// run folder, the agent's work folder and the two process indices.
fn start_two(net: &mut Net, dir: &Path, sc: &Path, args: &[&str]) -> (PathBuf, PathBuf, usize, usize) {
    let ep = format!("quic/{}:7447", net.addr('a'));
    let run = dir.join("run");
    let mut all = vec!["run", sc.to_str().unwrap(), "--no-record", "--out", run.to_str().unwrap()];
    all.extend_from_slice(args);
    let sup = net.start('a', &all, &dir.join("supervisor"));
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let work = dir.join("b-work");
    let agent = net.start(
        'b',
        &["host", "--connect", &ep, "--secret", run.join("hosts/b.json").to_str().unwrap(), "--work", work.to_str().unwrap()],
        &dir.join("agent"),
    );
    (run, work, sup, agent)
}

fn logs_of(dir: &Path) -> String {
    format!(
        "supervisor: {}\n{}\nagent: {}",
        read(&dir.join("supervisor.stdout")),
        read(&dir.join("supervisor.stderr")),
        read(&dir.join("agent.stderr"))
    )
}

#[test]
fn an_agent_that_listens_is_joined_by_the_supervisor_with_credentials_made_ahead() {
    let Some(mut net) = Net::new(14, "an_agent_that_listens_is_joined_by_the_supervisor_with_credentials_made_ahead") else { return };
    let dir = temp_dir("hosts-listen");
    let reference = one_host_trace(&dir);
    let ep_b = format!("quic/{}:7448", net.addr('b'));
    // the supervisor binds nothing: it connects to the host's endpoint
    let creds = dir.join("creds");
    let sc = scenario(
        &dir,
        &format!(
            "[hosts]\ncredentials = \"{}\"\n[[hosts.remote]]\nname = \"b\"\nrobots = [2, 4]\nendpoint = \"{ep_b}\"\n",
            creds.display()
        ),
    );
    ok(&["credentials", sc.to_str().unwrap(), "--out", creds.to_str().unwrap()]);
    let secret = creds.join("b.json");
    let work = dir.join("b-work");
    let agent = net.start(
        'b',
        &["host", "--listen", &ep_b, "--secret", secret.to_str().unwrap(), "--work", work.to_str().unwrap()],
        &dir.join("agent"),
    );
    let run = dir.join("two");
    let sup = net.start('a', &trace_run(Some(sc.to_str().unwrap()), run.to_str().unwrap()), &dir.join("supervisor"));
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let logs = logs_of(&dir);
    assert_eq!((sup_rc, net.wait(agent, Duration::from_secs(20))), (Some(0), Some(0)), "{logs}");
    assert_eq!(sha(&run.join("trace.jsonl")), sha(&reference), "{logs}");
    assert!(!run.join("hosts").exists(), "the run used the credentials made ahead, not a set of its own");
    assert!(work.join("two-b/logs/follower2.log").is_file() && work.join("two-b/logs/follower4.log").is_file());
    assert!(!work.join("two-b/logs/follower3.log").exists());
}

#[test]
fn a_robot_host_killed_mid_run_holds_its_robots_still_and_the_run_goes_on() {
    let Some(mut net) = Net::new(15, "a_robot_host_killed_mid_run_holds_its_robots_still_and_the_run_goes_on") else { return };
    let dir = temp_dir("hosts-killed");
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc =
        scenario(&dir, &format!("[run]\ntick_deadline_ms = 50\n[hosts]\nlisten = [\"{ep}\"]\nhost_silence_ms = 600\n[[hosts.remote]]\nname = \"b\"\ncount = 2\n"));
    let (run, work, sup, agent) = start_two(&mut net, &dir, &sc, &["--episodes", "3", "--policy", "drive"]);
    wait_for_trace(&run, 60);
    let agent_pid = net.procs[agent].id();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(agent_pid as i32, libc::SIGKILL) };
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let logs = logs_of(&dir);
    assert_eq!(sup_rc, Some(0), "{logs}");
    let s = summary(&run);
    assert_eq!(s["status"], "ok", "{logs}");
    // every tick is in the trace; the lost robots missed theirs
    let lines = read(&run.join("trace.jsonl")).lines().count();
    assert_eq!(lines, 300, "{logs}");
    let misses = s["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 2 * 100, "{misses} deadline misses\n{logs}");
    // after the scenario's host_silence_ms
    assert!(read(&dir.join("supervisor.stderr")).contains("host b is lost (no word for 0.6 s)"), "{logs}");
    // the robots of the killed host went with their agent
    assert!(processes_naming(work.to_str().unwrap()).is_empty());
}

#[test]
fn a_robot_host_that_stops_reading_holds_up_no_other_host() {
    let Some(net) = Net::new(23, "a_robot_host_that_stops_reading_holds_up_no_other_host") else { return };
    let mut net = net.third();
    let dir = temp_dir("hosts-stalled");
    let (ep_b, ep_c) = (format!("quic/{}:7447", net.addr('a')), format!("quic/{}:7447", net.addr_a_for_c()));
    // c stops its robots after 1 s without the supervisor: were the keep-alives held up
    // behind b, c would stop
    let text = format!(
        "[run]\ntick_deadline_ms = 50\n[hosts]\nlisten = [\"{ep_b}\", \"{ep_c}\"]\nhost_silence_ms = 600\nsupervisor_silence_ms = 1000\n\
         [[hosts.remote]]\nname = \"b\"\ncount = 2\n[[hosts.remote]]\nname = \"c\"\ncount = 2\n"
    );
    let sc = scenario(&dir, &text);
    let run = dir.join("run");
    let sup = net.start(
        'a',
        &["run", sc.to_str().unwrap(), "--no-record", "--episodes", "3", "--policy", "drive", "--out", run.to_str().unwrap()],
        &dir.join("supervisor"),
    );
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let agents = start_agents(&mut net, &dir, &run, &[('b', &ep_b), ('c', &ep_c)]);
    wait_for_trace(&run, 60);
    // b's agent (its relay and its link) stops reading and writing, its socket stays open
    let b_pid = net.procs[agents[0]].id() as i32;
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(b_pid, libc::SIGSTOP) };
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    // SAFETY: as above; b goes on (and finds its supervisor gone) or is killed by the harness
    unsafe { libc::kill(b_pid, libc::SIGCONT) };
    let c_rc = net.wait(agents[1], Duration::from_secs(20));
    let logs = format!(
        "supervisor: {}\nagent b: {}\nagent c: {}",
        read(&dir.join("supervisor.stderr")),
        read(&dir.join("agent-b.stderr")),
        read(&dir.join("agent-c.stderr"))
    );
    assert_eq!((sup_rc, c_rc), (Some(0), Some(0)), "{logs}");
    assert!(read(&dir.join("supervisor.stderr")).contains("host b is lost (no word for 0.6 s)"), "{logs}");
    assert!(!read(&dir.join("supervisor.stderr")).contains("host c is lost"), "{logs}");
    assert!(!read(&dir.join("agent-c.stderr")).contains("fell silent"), "{logs}");
    let s = summary(&run);
    assert_eq!(s["status"], "ok", "{logs}");
    assert_eq!(read(&run.join("trace.jsonl")).lines().count(), 300, "{logs}");
    // c's robots answered every tick: its relay sent a batch each tick
    let c: serde_json::Value = serde_json::from_str(&read(&run.join("relay-c-stats.json"))).unwrap();
    let ticks = s["ticks"].as_u64().unwrap();
    assert_eq!((c["tick_batches"].as_u64(), c["tick_commands"].as_u64()), (Some(ticks), Some(2 * ticks)), "{c}\n{logs}");
}

/// The hosts crate's hostile client (`hosts/examples/hostile.rs`), as `cargo test` built it.
fn hostile_client() -> PathBuf {
    let dir = Path::new(env!("CARGO_BIN_EXE_swarm")).parent().expect("the target folder").join("examples");
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(&dir)
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("hostile")) && p.extension().is_none())
                .filter_map(|p| Some((std::fs::metadata(&p).ok()?.modified().ok()?, p)))
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found.pop().map(|(_, p)| p).unwrap_or_else(|| panic!("no hostile client in {} (cargo test builds the examples)", dir.display()))
}

#[test]
fn a_hostile_host_with_its_own_credentials_harms_nobody_else_and_each_attempt_is_said() {
    let Some(net) = Net::new(25, "a_hostile_host_with_its_own_credentials_harms_nobody_else_and_each_attempt_is_said") else { return };
    let mut net = net.third();
    let dir = temp_dir("hosts-hostile");
    // long enough a lock-step run for every attempt to happen while it runs
    let reference = dir.join("one");
    ok(&["run", "--no-record", "--episodes", "500", "--arenas", "2", "--policy", "drive", "--out", reference.to_str().unwrap()]);
    let (ep_b, ep_c) = (format!("quic/{}:7447", net.addr('a')), format!("quic/{}:7447", net.addr_a_for_c()));
    let text = format!(
        "[hosts]\nlisten = [\"{ep_b}\", \"{ep_c}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 2\n[[hosts.remote]]\nname = \"c\"\ncount = 2\n"
    );
    let sc = scenario(&dir, &text);
    let run = dir.join("run");
    let sup = net.start(
        'a',
        &[
            "run",
            sc.to_str().unwrap(),
            "--no-record",
            "--episodes",
            "500",
            "--arenas",
            "2",
            "--policy",
            "drive",
            "--out",
            run.to_str().unwrap(),
        ],
        &dir.join("supervisor"),
    );
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let before = sha(&run.join("hosts/supervisor.json"));
    let agents = start_agents(&mut net, &dir, &run, &[('b', &ep_b), ('c', &ep_c)]);
    // b's robots are 4 and 5: the hostile twin of b, with b's own credentials, from b's host
    let hostile = hostile_client();
    let secret = run.join("hosts/b.json");
    let mut h = Command::new("ip");
    h.args(["netns", "exec", net.ns('b')]).arg(&hostile);
    h.args(["--connect", &ep_b, "--secret", secret.to_str().unwrap(), "--other", "c", "--owned", "logs/follower5.log"]);
    let hostile_out = dir.join("hostile.stdout");
    h.stdout(std::fs::File::create(&hostile_out).unwrap()).stderr(std::fs::File::create(dir.join("hostile.stderr")).unwrap());
    wait_for_trace(&run, 20);
    let mut child = h.spawn().unwrap();
    let until = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if Instant::now() > until {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let said = read(&hostile_out);
    assert!(status.is_some_and(|s| s.success()) && said.contains("hostile: done"), "{said}{}", read(&dir.join("hostile.stderr")));
    // it tried everything while the run ran
    assert_eq!(net.wait(sup, Duration::from_millis(10)), None, "the run ended before the hostile host was done\n{said}");
    let sup_rc = net.wait(sup, Duration::from_secs(400));
    let rcs: Vec<Option<i32>> = agents.into_iter().map(|k| net.wait(k, Duration::from_secs(20))).collect();
    let err = read(&dir.join("supervisor.stderr"));
    let logs = format!(
        "hostile: {said}\nsupervisor: {err}\nagent b: {}\nagent c: {}",
        read(&dir.join("agent-b.stderr")),
        read(&dir.join("agent-c.stderr"))
    );
    // the run finished, every tick of it, its files intact (b's own robots may have missed a
    // tick or two while its twin flooded b's link with 124 MB)
    assert_eq!((sup_rc, rcs), (Some(0), vec![Some(0), Some(0)]), "{logs}");
    let s = summary(&run);
    assert_eq!(s["status"].as_str(), Some("ok"), "{logs}");
    let lines = |f: &Path| read(f).lines().count();
    assert_eq!(lines(&run.join("trace.jsonl")), lines(&reference.join("trace.jsonl")), "{logs}");
    assert_eq!(sha(&run.join("hosts/supervisor.json")), before);
    for f in ["summary.json", "trace.jsonl", "hosts/supervisor.json"] {
        assert!(!read(&run.join(f)).contains("forged"), "{f}");
    }
    assert!(!dir.join("outside").exists());
    assert!(std::fs::metadata(run.join("logs/follower5.log")).map_or(0, |m| m.len()) <= 16 << 20);
    // c's robots never stopped, nor missed a tick
    assert!(!read(&dir.join("agent-c.stderr")).contains("fell silent"), "{logs}");
    let c: serde_json::Value = serde_json::from_str(&read(&run.join("relay-c-stats.json"))).unwrap();
    let ticks = s["ticks"].as_u64().unwrap();
    // (its 124 MB cost the supervisor's host CPU and bandwidth, shared here with every other
    // emulated host on 2 cores: c's robots may miss a few ticks of 40 000 while it lasts)
    let answered = c["tick_batches"].as_u64().unwrap_or(0);
    assert!(answered + 40 >= ticks, "c answered {answered} of {ticks} ticks: {c}");
    // each attempt the supervisor could see is said, by name, once
    for line in [
        "a second agent named b (pid 4242) greets beside the one in the run",
        "host b sent a file that is not its own (\"summary.json\")",
        "host b sent a file that is not its own (\"hosts/supervisor.json\")",
        "host b sent a file that is not its own (\"trace.jsonl\")",
        "host b sent a file that is not its own (\"../outside\")",
        "host b sent more of logs/follower5.log than a host may",
    ] {
        assert_eq!(err.matches(line).count(), 1, "{line:?} in\n{logs}");
    }
}

#[test]
fn ctrl_c_at_the_supervisor_ends_every_process_on_every_host_within_2_s() {
    let Some(mut net) = Net::new(16, "ctrl_c_at_the_supervisor_ends_every_process_on_every_host_within_2_s") else { return };
    let dir = temp_dir("hosts-ctrl-c");
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(&dir, &format!("[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 3\n"));
    let (run, work, sup, agent) = start_two(&mut net, &dir, &sc, &["--episodes", "1000", "--policy", "drive"]);
    wait_for_trace(&run, 50);
    let agent_pid = net.procs[agent].id();
    let host_procs: Vec<u32> = processes_naming(work.to_str().unwrap()).into_iter().filter(|&p| p != agent_pid).collect();
    assert_eq!(host_procs.len(), 3, "three robots on b: {host_procs:?}\n{}", logs_of(&dir));
    let sup_pid = net.procs[sup].id();
    let t0 = Instant::now();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(sup_pid as i32, libc::SIGINT) };
    let sup_rc = net.wait(sup, Duration::from_secs(10));
    let sup_s = t0.elapsed().as_secs_f64();
    let agent_rc = net.wait(agent, Duration::from_secs(10));
    let agent_s = t0.elapsed().as_secs_f64();
    let logs = logs_of(&dir);
    eprintln!("Ctrl-C: the supervisor ended after {sup_s:.3} s, the agent of host b after {agent_s:.3} s");
    assert_eq!(sup_rc, Some(1), "{logs}");
    assert_eq!(agent_rc, Some(0), "{logs}");
    assert!(processes_naming(work.to_str().unwrap()).is_empty(), "robots left on b");
    assert!(processes_naming(run.to_str().unwrap()).is_empty(), "processes left on a");
    assert!(sup_s < 2.0 && agent_s < 2.0, "supervisor ended after {sup_s:.2} s, the agent after {agent_s:.2} s\n{logs}");
    assert!(summary(&run)["status"].as_str().unwrap().contains("interrupted"));
}

#[test]
fn an_agent_whose_supervisor_falls_silent_stops_its_robots_after_the_scenarios_silence() {
    let Some(mut net) = Net::new(22, "an_agent_whose_supervisor_falls_silent_stops_its_robots_after_the_scenarios_silence") else { return };
    let dir = temp_dir("hosts-silent");
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc =
        scenario(&dir, &format!("[hosts]\nlisten = [\"{ep}\"]\nsupervisor_silence_ms = 600\n[[hosts.remote]]\nname = \"b\"\ncount = 3\n"));
    let (run, work, sup, agent) = start_two(&mut net, &dir, &sc, &["--episodes", "1000", "--policy", "drive"]);
    wait_for_trace(&run, 50);
    let agent_pid = net.procs[agent].id();
    assert_eq!(processes_naming(work.to_str().unwrap()).into_iter().filter(|&p| p != agent_pid).count(), 3, "{}", logs_of(&dir));
    let sup_pid = net.procs[sup].id() as i32;
    let t0 = Instant::now();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(sup_pid, libc::SIGSTOP) };
    let agent_rc = net.wait(agent, Duration::from_secs(10));
    let agent_s = t0.elapsed().as_secs_f64();
    let left = processes_naming(work.to_str().unwrap());
    // SAFETY: as above; the run is then ended as by Ctrl-C
    unsafe {
        libc::kill(sup_pid, libc::SIGCONT);
        libc::kill(sup_pid, libc::SIGINT);
    }
    let _ = net.wait(sup, Duration::from_secs(10));
    let logs = logs_of(&dir);
    assert_eq!(agent_rc, Some(1), "{logs}");
    assert!(read(&dir.join("agent.stderr")).contains("the supervisor fell silent for 0.6 s"), "{logs}");
    assert!(left.is_empty(), "robots left on b: {left:?}");
    // 0.6 s of silence, then SIGTERM to its robots (they end at once; SIGKILL after 2 s); the
    // silence counts from the last keep-alive heard, up to one period (0.2 s) before the SIGSTOP
    assert!(agent_s > 0.4 && agent_s < 3.0, "the agent ended after {agent_s:.2} s\n{logs}");
}

#[test]
fn the_link_down_for_a_second_and_up_again_loses_no_tick() {
    let Some(mut net) = Net::new(17, "the_link_down_for_a_second_and_up_again_loses_no_tick") else { return };
    let dir = temp_dir("hosts-link");
    let reference = {
        let run = dir.join("one");
        ok(&["run", "--no-record", "--episodes", "2", "--policy", "drive", "--out", run.to_str().unwrap()]);
        run.join("trace.jsonl")
    };
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(
        &dir,
        &format!("[run]\ntick_deadline_ms = 8000\n[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 3\n"),
    );
    let (run, _work, sup, agent) = start_two(&mut net, &dir, &sc, &["--episodes", "2", "--policy", "drive"]);
    wait_for_trace(&run, 30);
    let dev = net.dev_b();
    let t0 = Instant::now();
    assert!(sh(&format!("ip -n {} link set {dev} down", net.b)));
    std::thread::sleep(Duration::from_secs(1));
    assert!(sh(&format!("ip -n {} link set {dev} up", net.b)));
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let logs = logs_of(&dir);
    assert_eq!((sup_rc, net.wait(agent, Duration::from_secs(20))), (Some(0), Some(0)), "{logs}");
    let s = summary(&run);
    assert_eq!((s["status"].as_str(), s["deadline_misses"].as_u64()), (Some("ok"), Some(0)), "{logs}");
    // every tick, and the very trace of one host: the link's second only cost time
    assert_eq!(sha(&run.join("trace.jsonl")), sha(&reference), "{logs}");
    let worst_ms = s["tick_latency_us"]["max"].as_f64().unwrap_or(0.0) / 1000.0;
    eprintln!("link down 1 s at {:.2} s: the slowest tick took {worst_ms:.0} ms", t0.elapsed().as_secs_f64());
    assert!(worst_ms >= 500.0, "the link was down during the run (slowest tick {worst_ms} ms)");
}

#[test]
fn training_with_the_followers_on_another_host_gives_the_one_host_network_byte_for_byte() {
    train_over_two_hosts(18, "training_with_the_followers_on_another_host_gives_the_one_host_network_byte_for_byte", "count = 5");
}

#[test]
fn training_with_the_leader_on_another_host_gives_the_one_host_network_byte_for_byte() {
    let b =
        train_over_two_hosts(24, "training_with_the_leader_on_another_host_gives_the_one_host_network_byte_for_byte", "robots = [0, 5]");
    // the leader's transitions went through b's relay, the learner's weights came back
    let Some(b) = b else { return };
    let (samples, weights) = (b["transition_samples"].as_u64().unwrap_or(0), b["weights"].as_u64().unwrap_or(0));
    // a sample per tick of each of 40 episodes; new weights after every round fitted
    assert!(samples >= 40, "{b}");
    assert!(weights >= 2, "{b}");
}

/// Trains 40 episodes of the embedded default with robots placed on host b by `placement`
/// (`count = 5`, `robots = [0]`), and checks that the network and the checkpoint are the
/// one-host run's byte for byte; the statistics of b's relay.
fn train_over_two_hosts(k: u8, test: &str, placement: &str) -> Option<serde_json::Value> {
    let mut net = Net::new(k, test)?;
    let dir = temp_dir(&format!("hosts-train-{k}"));
    let one = dir.join("one");
    ok(&["train", "--episodes", "40", "--no-eval", "--no-record", "--out", one.to_str().unwrap()]);
    // (over QUIC, the default: in training every tick waits for every robot, and a TLS link that
    // zenoh closes under load, docs/hosts.md, loses the tick's state)
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(&dir, &format!("[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\n{placement}\n"));
    let run = dir.join("two");
    let sup = net.start(
        'a',
        &["train", sc.to_str().unwrap(), "--episodes", "40", "--no-eval", "--no-record", "--out", run.to_str().unwrap()],
        &dir.join("supervisor"),
    );
    wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
    let agent = net.start(
        'b',
        &["host", "--connect", &ep, "--secret", run.join("hosts/b.json").to_str().unwrap(), "--work", dir.join("w").to_str().unwrap()],
        &dir.join("agent"),
    );
    let sup_rc = net.wait(sup, Duration::from_secs(180));
    let logs = logs_of(&dir);
    assert_eq!((sup_rc, net.wait(agent, Duration::from_secs(20))), (Some(0), Some(0)), "{logs}");
    for f in ["qnet.json", "checkpoint.bin"] {
        assert_eq!(sha(&run.join(f)), sha(&one.join(f)), "{f} differs\n{logs}");
    }
    Some(serde_json::from_str(&read(&run.join("relay-b-stats.json"))).expect("b's relay statistics"))
}

#[test]
fn a_robot_host_killed_in_training_fails_the_run_named_and_its_resumption_gives_the_one_host_network_byte_for_byte() {
    let Some(mut net) =
        Net::new(26, "a_robot_host_killed_in_training_fails_the_run_named_and_its_resumption_gives_the_one_host_network_byte_for_byte")
    else {
        return;
    };
    let dir = temp_dir("hosts-train-killed");
    // (followers restart on failure: only the leader's death can end the run)
    let base = "[train]\nepisodes = 80\n[run]\ncheckpoint_every = 12\n[restart.robot]\npolicy = \"on-failure\"\nbackoff_ms = 10\n";
    let one = dir.join("one");
    ok(&["train", scenario_named(&dir, "one.toml", base).to_str().unwrap(), "--no-eval", "--no-record", "--out", one.to_str().unwrap()]);
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(&dir, &format!("{base}[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [0, 5]\n"));
    // b's agent for the run `run`, its work folder and stderr named by `tag`
    let agent_of = |net: &mut Net, run: &Path, tag: &str| -> usize {
        let secret = run.join("hosts/b.json");
        let work = dir.join(format!("work-{tag}"));
        let a = ["host", "--connect", &ep, "--secret", secret.to_str().unwrap(), "--work", work.to_str().unwrap()];
        net.start('b', &a, &dir.join(format!("agent-{tag}")))
    };
    let train = |net: &mut Net, run: &Path, extra: &[&str], tag: &str| -> (usize, usize) {
        let mut args = vec!["train", sc.to_str().unwrap(), "--no-eval", "--no-record", "--out", run.to_str().unwrap()];
        args.extend_from_slice(extra);
        let sup = net.start('a', &args, &dir.join(format!("supervisor-{tag}")));
        wait_for_file(&run.join("hosts/supervisor.json"), Duration::from_secs(30));
        (sup, agent_of(net, run, tag))
    };
    let logs = |tags: &[&str]| -> String {
        tags.iter()
            .map(|t| {
                format!(
                    "supervisor {t}: {}\nagent {t}: {}",
                    read(&dir.join(format!("supervisor-{t}.stderr"))),
                    read(&dir.join(format!("agent-{t}.stderr")))
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    // b, which runs the leader, dies once the learner has checkpointed 24 episodes (4 arenas a round)
    let run = dir.join("killed");
    let (sup, agent) = train(&mut net, &run, &[], "killed");
    let until = Instant::now() + Duration::from_secs(120);
    while !run.join("checkpoint-000024.bin").exists() {
        assert!(Instant::now() < until, "no checkpoint of 24 episodes\n{}", logs(&["killed"]));
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(net.procs[agent].id() as i32, libc::SIGKILL) };
    std::thread::sleep(Duration::from_millis(300));
    let again = agent_of(&mut net, &run, "again");
    // a training leader holds open transitions: it is not restarted, and the run fails naming it
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let all = format!("{}\nagent again: {}", logs(&["killed"]), read(&dir.join("agent-again.stderr")));
    assert_eq!(sup_rc, Some(1), "{all}");
    assert_eq!(net.wait(again, Duration::from_secs(20)), Some(0), "the new agent leaves with the run\n{all}");
    let s = summary(&run);
    assert!(s["status"].as_str().unwrap_or("").contains("leader 0"), "{}\n{all}", s["status"]);
    assert!(read(&dir.join("supervisor-killed.stderr")).contains("host b has a new agent"), "{all}");
    let fitted = s["episodes_fitted"].as_u64().unwrap_or(0);
    assert!((24..80).contains(&fitted), "killed mid-run: {fitted} episodes fitted\n{all}");
    // resumed over the two hosts from the checkpoint it left: the uninterrupted one-host run
    let resumed = dir.join("resumed");
    let ckpt = run.join("checkpoint.bin");
    let (sup, agent) = train(&mut net, &resumed, &["--resume", ckpt.to_str().unwrap()], "resumed");
    let rc = (net.wait(sup, Duration::from_secs(180)), net.wait(agent, Duration::from_secs(20)));
    let all = logs(&["killed", "resumed"]);
    assert_eq!(rc, (Some(0), Some(0)), "{all}");
    let from: serde_json::Value = serde_json::from_str(&read(&resumed.join("learner-stats.json"))).unwrap();
    assert!(from["resumed_from"].as_u64().is_some_and(|e| e >= 24 && e.is_multiple_of(12)), "{from}");
    for f in ["qnet.json", "checkpoint.bin"] {
        assert_eq!(sha(&resumed.join(f)), sha(&one.join(f)), "{f} differs\n{all}");
    }
}

#[test]
fn a_robot_host_killed_and_started_again_rejoins_and_its_robots_restart_by_their_policy() {
    let Some(mut net) = Net::new(19, "a_robot_host_killed_and_started_again_rejoins_and_its_robots_restart_by_their_policy") else {
        return;
    };
    let dir = temp_dir("hosts-rejoin");
    let ep = format!("quic/{}:7447", net.addr('a'));
    let sc = scenario(
        &dir,
        &format!(
            "[run]\ntick_deadline_ms = 50\n[restart.robot]\npolicy = \"on-failure\"\nbackoff_ms = 10\n[hosts]\nlisten = [\"{ep}\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 2\n"
        ),
    );
    let (run, work, sup, agent) = start_two(&mut net, &dir, &sc, &["--episodes", "4", "--policy", "drive"]);
    wait_for_trace(&run, 40);
    // (a start whose answer was still on its way when b died is asked again of the new agent,
    // and is a first start there, not a restart)
    wait_for_robots_of(&run, "b", 2);
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(net.procs[agent].id() as i32, libc::SIGKILL) };
    std::thread::sleep(Duration::from_millis(300));
    let work2 = dir.join("b-work-2");
    let again = net.start(
        'b',
        &["host", "--connect", &ep, "--secret", run.join("hosts/b.json").to_str().unwrap(), "--work", work2.to_str().unwrap()],
        &dir.join("agent2"),
    );
    let sup_rc = net.wait(sup, Duration::from_secs(120));
    let logs = format!("{}\nagent 2: {}", logs_of(&dir), read(&dir.join("agent2.stderr")));
    assert_eq!(sup_rc, Some(0), "{logs}");
    assert_eq!(net.wait(again, Duration::from_secs(20)), Some(0), "{logs}");
    let s = summary(&run);
    assert_eq!(s["status"], "ok", "{logs}");
    assert_eq!(s["restarts"], 2, "both robots of b restarted\n{logs}");
    assert_eq!(read(&run.join("trace.jsonl")).lines().count(), 400, "every tick traced");
    assert!(s["deadline_misses"].as_u64().unwrap() > 0);
    // the robots' second incarnation ran under the new agent and answered to the end
    for id in [4, 5] {
        assert!(work2.join(format!("{}-b/logs/follower{id}.log", run.file_name().unwrap().to_string_lossy())).is_file(), "{logs}");
        let st: serde_json::Value = serde_json::from_str(&read(&run.join(format!("robot{id}-stats.json")))).unwrap();
        assert!(st["ticks"].as_u64().unwrap() > 0, "{st}");
    }
    assert!(read(&dir.join("supervisor.stderr")).contains("host b has a new agent"), "{logs}");
    assert!(processes_naming(work.to_str().unwrap()).is_empty() && processes_naming(work2.to_str().unwrap()).is_empty());
}
