//! End-to-end tests of `swarm run`: real processes, real shared memory, real rapier2d.

mod common;
use common::*;
use std::time::{Duration, Instant};

fn max_diff(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).flat_map(|(p, q)| [(p[0] - q[0]).abs(), (p[1] - q[1]).abs()]).fold(0.0, f64::max)
}

/// Runs through processes with collisions off and compares with the in-process rollout.
fn assert_run_matches_rollout(policy: &str, seed: &str, tag: &str) {
    let dir = temp_dir(tag);
    let run = dir.join("run");
    ok(&["run", "--policy", policy, "--seed", seed, "--collisions", "off", "--out", run.to_str().unwrap()]);
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    let rollout = json_lines(&String::from_utf8(ok(&["rollout", "--policy", policy, "--seed", seed, "--engine", "ideal"]).stdout).unwrap());
    assert_eq!(trace.len(), 100);
    assert_eq!(rollout.len(), 100);
    let mut worst: f64 = 0.0;
    for (t, (a, b)) in trace.iter().zip(&rollout).enumerate() {
        assert_eq!(a["tick"], b["tick"]);
        assert_eq!(a["arena"], 0);
        assert_eq!(a["actions"], b["actions"], "policy {policy}: actions differ at tick {t}");
        let (la, fa) = positions(a);
        let (lb, fb) = positions(b);
        let d = max_diff(&la, &lb).max(max_diff(&fa, &fb));
        // f32 rounding inside rapier: 1e-5 m per tick, accumulated over t ticks at most
        assert!(d <= 1e-5 * (t as f64 + 1.0), "policy {policy}: tick {t} differs by {d} m");
        worst = worst.max(d);
        assert!((a["reward"].as_f64().unwrap() - b["reward"].as_f64().unwrap()).abs() < 1e-4);
    }
    assert!(worst > 0.0 || policy == "random", "the physics world should differ from f64 by rounding, not be the same code");
    let s = summary(&run);
    assert_eq!(s["status"], "ok");
    assert_eq!(s["ticks"], 100);
    assert_eq!(s["deadline_misses"], 0);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn collisions_off_trace_equals_in_process_rollout_drive() {
    assert_run_matches_rollout("drive", "3", "match-drive");
}

#[test]
fn collisions_off_trace_equals_in_process_rollout_random() {
    assert_run_matches_rollout("random", "5", "match-random");
}

#[test]
fn collisions_on_no_overlap_no_escape_own_pids_no_shm_left() {
    let dir = temp_dir("collide");
    // a crowded arena: 2 random leaders and 24 followers in a small start box
    let sc = scenario(
        &dir,
        "name = \"crowd\"\nseed = 4\n[herding]\nfollowers = 24\nleaders = 2\nhorizon = 60\nfollower_start = { min = [0.8, 0.6], max = [1.4, 1.2] }\n[run]\npolicy = \"random\"\narenas = 2\n",
    );
    let run = dir.join("run");
    ok(&["run", sc.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    assert_eq!(trace.len(), 2 * 60);
    let r = 0.055;
    let mut closest = f64::INFINITY;
    for line in &trace {
        let (l, f) = positions(line);
        let all: Vec<[f64; 2]> = l.into_iter().chain(f).collect();
        for (i, p) in all.iter().enumerate() {
            assert!(
                p[0] >= r - 1e-9 && p[0] <= 3.0 - r + 1e-9 && p[1] >= r - 1e-9 && p[1] <= 2.0 - r + 1e-9,
                "disc {i} outside the arena at {p:?}"
            );
            for q in &all[i + 1..] {
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                closest = closest.min(d);
                assert!(d >= 2.0 * r - 1e-6, "discs overlap: distance {d}");
            }
        }
    }
    // the crowd really pressed discs together
    assert!(closest < 2.0 * r + 0.01, "closest approach {closest} never tested the contacts");
    let s = summary(&run);
    let all = s["processes"].as_array().unwrap();
    // the world and the robots (a recorder, when built, is there too)
    let procs: Vec<&serde_json::Value> = all.iter().filter(|p| p["role"] != "recorder").collect();
    assert_eq!(procs.len(), 1 + 26);
    let mut pids: Vec<u64> = procs.iter().map(|p| p["pid"].as_u64().unwrap()).collect();
    pids.sort();
    pids.dedup();
    assert_eq!(pids.len(), 27, "every robot has its own process");
    assert!(pids.iter().all(|&p| p != std::process::id() as u64));
    assert!(procs.iter().all(|p| p["exit"] == "exit 0"), "{procs:?}");
    assert_eq!(procs.iter().filter(|p| p["role"] == "leader").count(), 2);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty(), "shared memory left behind");
    assert_eq!(s["shm_left"].as_array().unwrap().len(), 0);
}

#[test]
fn batched_arenas_are_independent_episodes() {
    let dir = temp_dir("batched");
    let run = dir.join("run");
    ok(&[
        "run",
        "--policy",
        "drive",
        "--arenas",
        "3",
        "--episodes",
        "6",
        "--collisions",
        "off",
        "--seed",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]);
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    assert_eq!(trace.len(), 3 * 2 * 100);
    // arena a of round r is evaluation episode 3r + a: compare two of them with the rollout
    for episode in [1u64, 5] {
        let rollout = json_lines(
            &String::from_utf8(
                ok(&["rollout", "--policy", "drive", "--seed", "1", "--episode", &episode.to_string(), "--engine", "ideal"]).stdout,
            )
            .unwrap(),
        );
        let mine: Vec<_> = trace.iter().filter(|l| l["episode"] == episode).collect();
        assert_eq!(mine.len(), 100);
        assert_eq!(mine[0]["arena"], episode % 3);
        for (a, b) in mine.iter().zip(&rollout) {
            assert_eq!(a["actions"], b["actions"]);
            let ((la, fa), (lb, fb)) = (positions(a), positions(b));
            assert!(max_diff(&la, &lb).max(max_diff(&fa, &fb)) < 1e-3);
        }
    }
    let s = summary(&run);
    assert_eq!(s["metrics"]["episodes"], 6);
    assert_eq!(s["ticks"], 200);
}

#[test]
fn two_runs_at_once_do_not_see_each_other() {
    let dir = temp_dir("twins");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let mut ca =
        swarm().args(["run", "--policy", "drive", "--seed", "10", "--collisions", "off", "--out", a.to_str().unwrap()]).spawn().unwrap();
    let mut cb =
        swarm().args(["run", "--policy", "drive", "--seed", "11", "--collisions", "off", "--out", b.to_str().unwrap()]).spawn().unwrap();
    assert!(ca.wait().unwrap().success());
    assert!(cb.wait().unwrap().success());
    for (run, seed) in [(&a, "10"), (&b, "11")] {
        let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
        let rollout =
            json_lines(&String::from_utf8(ok(&["rollout", "--policy", "drive", "--seed", seed, "--engine", "ideal"]).stdout).unwrap());
        assert_eq!(trace.len(), 100, "each run has exactly its own ticks");
        assert_eq!(trace[0]["followers"], rollout[0]["followers"]);
        let s = summary(run);
        assert_eq!(s["status"], "ok");
        assert_eq!(s["rejected_commands"], 0, "a run received commands of the other");
    }
    assert_ne!(summary(&a)["namespace"], summary(&b)["namespace"]);
}

#[test]
fn a_bad_scenario_gives_a_clear_error_and_starts_nothing() {
    let dir = temp_dir("bad");
    let cases = [
        ("[herding]\nfollowers = 0\n", "herding.followers"),
        ("[herding]\ndelta = -1.5\n", "herding.delta"),
        ("[herding]\nleader_start = { min = [2.5, 1.5], max = [3.5, 2.0] }\n", "herding.leader_start"),
        ("[run]\nbogus = 1\n", "unknown field `bogus`"),
        ("[run]\npolicy = \"missing-file.json\"\n", "missing-file.json"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let sc = dir.join(format!("bad{i}.toml"));
        std::fs::write(&sc, text).unwrap();
        let run = dir.join(format!("run{i}"));
        let out = swarm().args(["run", sc.to_str().unwrap(), "--out", run.to_str().unwrap()]).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{text:?}: stderr {err}");
        assert!(!run.exists(), "a run folder was made for a bad scenario");
    }
}

fn alive(pid: u64) -> bool {
    // a zombie still has /proc/<pid>; its state is Z
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => s.split_whitespace().nth(2).is_none_or(|st| st != "Z"),
        Err(_) => false,
    }
}

/// The processes whose command line names `run` (the world, robots, recorder of that run), with
/// their command lines.
fn children_of_run(run: &std::path::Path) -> Vec<(i32, String)> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            let child = cmd.contains(" --run-dir ") && cmd.contains(run.to_str()?);
            child.then(|| Some((e.file_name().to_string_lossy().parse::<i32>().ok()?, cmd))).flatten()
        })
        .collect()
}

/// Starts a 200-episode drive run in a fresh folder `name` and waits until its trace has
/// `lines` lines; the run's folder and its supervisor.
fn start_long_run(name: &str, lines: usize) -> (std::path::PathBuf, std::process::Child) {
    let run = temp_dir(name).join("run");
    let sup = swarm().args(["run", "--policy", "drive", "--episodes", "200", "--out", run.to_str().unwrap()]).spawn().unwrap();
    wait_for_trace(&run, lines);
    (run, sup)
}

#[test]
fn ctrl_c_mid_run_stops_every_child_and_keeps_the_trace() {
    let (run, mut sup) = start_long_run("sigint", 50);
    let trace_path = run.join("trace.jsonl");
    // SAFETY: kill(2) on the child we spawned.
    unsafe { libc::kill(sup.id() as i32, libc::SIGINT) };
    let signalled = Instant::now();
    let status = loop {
        if let Some(st) = sup.try_wait().unwrap() {
            break st;
        }
        assert!(signalled.elapsed() < Duration::from_secs(30), "the supervisor did not stop");
        std::thread::sleep(Duration::from_millis(10));
    };
    let stopped_in = signalled.elapsed();
    assert!(!status.success(), "an interrupted run is not a success");
    let s = summary(&run);
    assert!(s["status"].as_str().unwrap().contains("interrupted"), "{}", s["status"]);
    for p in s["processes"].as_array().unwrap() {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{p} still alive");
        assert_ne!(p["exit"], "running");
    }
    // the supervisor escalates to SIGKILL 2 s after SIGTERM; allow for process start-up noise
    assert!(stopped_in < Duration::from_secs(5), "stopping took {stopped_in:?}");
    let trace = std::fs::read_to_string(&trace_path).unwrap();
    let lines = json_lines(&trace);
    assert!(lines.len() >= 50 && lines.len() < 200 * 100, "{} lines", lines.len());
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn a_robot_that_dies_is_reported_and_the_run_fails_cleanly() {
    let (run, mut sup) = start_long_run("robotdeath", 21);
    // find follower 3's pid from its command line
    let pid = children_of_run(&run)
        .into_iter()
        .find_map(|(pid, cmd)| (cmd.contains(" robot ") && cmd.ends_with("--id 3 ")).then_some(pid))
        .expect("no follower 3 process");
    // SAFETY: kill(2) on a process of the run we started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let status = sup.wait().unwrap();
    assert!(!status.success());
    let s = summary(&run);
    let st = s["status"].as_str().unwrap();
    assert!(st.contains("follower 3") && st.contains(&format!("pid {pid}")) && st.contains("signal 9"), "{st}");
    for p in s["processes"].as_array().unwrap() {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{p} still alive");
    }
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty(), "the dead robot's shared memory was not cleaned");
}

#[test]
fn without_a_recorder_the_run_goes_on_and_says_why() {
    let dir = temp_dir("norecorder");
    let missing = dir.join("no-such-recorder");
    for (args, why) in [
        (vec!["--recorder", missing.to_str().unwrap()], format!("no recorder binary at {}", missing.display())),
        (vec!["--no-record"], "not recorded".to_string()),
    ] {
        let run = dir.join(if why.starts_with("no recorder") { "missing" } else { "off" });
        let mut all = vec!["run", "--episodes", "1", "--out", run.to_str().unwrap()];
        all.extend(args);
        let out = ok(&all);
        let s = summary(&run);
        assert_eq!(s["status"], "ok");
        assert!(s["recording"].is_null(), "{s}");
        assert!(s["recording_note"].as_str().unwrap().contains(&why), "{s}");
        assert!(String::from_utf8_lossy(&out.stdout).contains(&why));
        assert!(!run.join("recording.rrd").exists());
        assert!(s["processes"].as_array().unwrap().iter().all(|p| p["role"] != "recorder"));
        assert_eq!(s["ticks"], 100);
    }
}

#[test]
fn a_supervisor_killed_outright_takes_every_child_with_it() {
    let (run, mut sup) = start_long_run("supkill", 20);
    let children = children_of_run(&run);
    // the world and six robots at least
    assert!(children.len() >= 7, "found {children:?}");
    let tag = children[0].1.split_whitespace().skip_while(|w| *w != "--ns").nth(1).expect("--ns in the command line").to_string();
    let pids: Vec<i32> = children.iter().map(|c| c.0).collect();
    // SIGKILL: the supervisor gets no chance to stop anybody
    // SAFETY: kill(2) on the child we spawned.
    unsafe { libc::kill(sup.id() as i32, libc::SIGKILL) };
    sup.wait().unwrap();
    let killed = Instant::now();
    while pids.iter().any(|&p| alive(p as u64)) {
        let left: Vec<i32> = pids.iter().copied().filter(|&p| alive(p as u64)).collect();
        assert!(killed.elapsed() < Duration::from_secs(20), "still running 20 s after their supervisor died: {left:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    // what the world wrote so far stays
    assert!(json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap()).len() >= 20);
    // nobody is left to clean the run's shared memory (the next run would, after 10 s): do it
    let ns = runtime::transport::Namespace::new(&tag).unwrap();
    assert!(ns.remove_all().is_ok(), "a node of the killed run is still alive");
    assert!(shm_of(&tag).is_empty());
}

/// Whether this process may run a thread at SCHED_FIFO (asked on a thread of its own, which
/// ends with the answer).
fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        // SAFETY: sched_setscheduler(2) on this short-lived thread.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &libc::sched_param { sched_priority: 1 }) == 0 }
    })
    .join()
    .unwrap()
}

#[test]
fn the_worlds_scheduling_follows_what_it_may_and_is_told_and_the_trace_is_the_same_either_way() {
    let base = temp_dir("world-sched");
    let run = |name: &str, fifo: &str, cpu: Option<&str>| {
        let dir = base.join(name);
        let mut cmd = swarm();
        cmd.args([
            "stress",
            "--leaders",
            "2",
            "--followers",
            "30",
            "--ticks",
            "120",
            "--no-record",
            "--json",
            "--out",
            dir.to_str().unwrap(),
        ])
        .env("SWARM_WORLD_FIFO", fifo);
        match cpu {
            Some(c) => cmd.env("SWARM_WORLD_CPU", c),
            None => cmd.env_remove("SWARM_WORLD_CPU"),
        };
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("world-stats.json")).unwrap()).unwrap();
        let log = std::fs::read_to_string(dir.join("logs/world.log")).unwrap();
        (std::fs::read(dir.join("trace.jsonl")).unwrap(), stats, log)
    };
    let cpus = runtime::world::allowed_cpus().expect("sched_getaffinity");
    let (trace_on, on, log_on) = run("on", "1", None);
    assert_eq!(on["fanout_fifo"].as_bool().unwrap(), fifo_permitted(), "{log_on}");
    let fifo_line = if fifo_permitted() { "wake-up runs at SCHED_FIFO 1" } else { "SCHED_FIFO: " };
    assert!(log_on.contains(fifo_line), "{log_on}");
    // unset: the first CPU this process may use, when it may use more than one
    let expected = if cpus.len() > 1 { serde_json::json!(cpus[0]) } else { serde_json::Value::Null };
    assert_eq!(on["world_cpu"], expected, "{log_on}");
    let (trace_off, off, log_off) = run("off", "0", Some("none"));
    assert_eq!(off["fanout_fifo"], false);
    assert!(
        off["world_cpu"].is_null() && log_off.contains("SWARM_WORLD_FIFO=0") && log_off.contains("not pinned (SWARM_WORLD_CPU=none)"),
        "{log_off}"
    );
    let last = *cpus.last().unwrap();
    let (_, chosen, _) = run("last", "1", Some(&last.to_string()));
    assert_eq!(chosen["world_cpu"], serde_json::json!(last));
    let (_, bad, log_bad) = run("bad", "1", Some("99999"));
    assert!(bad["world_cpu"].is_null() && log_bad.contains("SWARM_WORLD_CPU=\"99999\" is not one of the CPUs"), "{log_bad}");
    assert_eq!(trace_on.iter().filter(|&&b| b == b'\n').count(), 120);
    assert!(trace_on == trace_off, "lock-step traces differ with the world's scheduling");
}

#[test]
fn stress_help_names_the_worlds_scheduling_variables() {
    let out = ok(&["stress", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for var in ["SWARM_WORLD_CPU=N|none", "SWARM_WORLD_FIFO=0"] {
        assert!(help.contains(var), "swarm stress --help does not name {var}:\n{help}");
    }
}
