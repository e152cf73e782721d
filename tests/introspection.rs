//! `swarm ps`, `echo`, `hz`, `logs` and `stop` against real runs started by the tests.

mod common;
use common::*;
use std::time::{Duration, Instant};

/// A lock-step drive run of `episodes` episodes (unrecorded) in a fresh folder, its trace
/// started; the folder and the supervisor.
fn start(name: &str, episodes: &str, extra: &[&str]) -> (std::path::PathBuf, std::process::Child) {
    let run = temp_dir(name).join("run");
    let mut args = vec!["run", "--policy", "drive", "--episodes", episodes, "--no-record", "--out", run.to_str().unwrap()];
    args.extend_from_slice(extra);
    let sup = swarm().args(&args).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    wait_for_trace(&run, 10);
    (run, sup)
}

fn ps() -> Vec<serde_json::Value> {
    json_lines(&String::from_utf8(ok(&["ps", "--json"]).stdout).unwrap())
}

/// The processes whose command line names `run`.
fn children_of(run: &std::path::Path) -> Vec<i32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let cmd = String::from_utf8_lossy(&std::fs::read(e.path().join("cmdline")).ok()?).replace('\0', " ");
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            let zombie = stat.split_whitespace().nth(2) == Some("Z");
            (cmd.contains(" --run-dir ") && cmd.contains(run.to_str()?) && !zombie)
                .then(|| e.file_name().to_string_lossy().parse().ok())
                .flatten()
        })
        .collect()
}

#[test]
fn ps_lists_a_running_swarm_and_not_a_finished_one_and_stop_ends_it() {
    let done = temp_dir("ps-done").join("run");
    ok(&["run", "--episodes", "1", "--no-record", "--out", done.to_str().unwrap()]);
    let (run, mut sup) = start("ps-live", "5000", &[]);
    let abs = std::path::absolute(&run).unwrap();
    let rows = ps();
    let me = rows.iter().find(|r| r["run_dir"] == abs.to_str().unwrap()).unwrap_or_else(|| panic!("{rows:?}"));
    assert_eq!(
        (me["scenario"].as_str(), me["command"].as_str(), me["pid"].as_u64()),
        (Some("herding"), Some("run"), Some(sup.id() as u64))
    );
    assert_eq!((me["alive"].as_u64(), me["processes"].as_u64(), me["restarts"].as_u64()), (Some(7), Some(7), Some(0)));
    assert!(me["tick"].as_u64().is_some_and(|t| t > 0), "{me}");
    assert!(!rows.iter().any(|r| r["run_dir"] == std::path::absolute(&done).unwrap().to_str().unwrap()), "a finished run is not listed");
    // stop: as Ctrl-C would, every child gone within 2 s, nothing left in /dev/shm
    let namespace = me["namespace"].as_str().unwrap().to_string();
    assert!(!children_of(&run).is_empty());
    let t0 = Instant::now();
    ok(&["stop", run.to_str().unwrap()]);
    assert!(children_of(&run).is_empty() && t0.elapsed() < Duration::from_secs(2), "children left: {:?}", children_of(&run));
    assert!(!sup.wait().unwrap().success(), "an interrupted run exits with an error");
    assert!(shm_of(&namespace).is_empty());
    assert!(summary(&run)["status"].as_str().unwrap().contains("interrupted"));
    assert!(!ps().iter().any(|r| r["namespace"] == namespace.as_str()));
    let err = swarm().args(["stop", run.to_str().unwrap()]).output().unwrap();
    let said = String::from_utf8_lossy(&err.stderr);
    assert!(!err.status.success() && (said.contains("no running swarm is") || said.contains("no swarm runs")), "{said}");
}

#[test]
fn echo_of_state_gives_the_poses_the_trace_has_and_a_stopped_echo_costs_no_deadline() {
    let (run, mut sup) = start("echo-state", "3000", &[]);
    let states = json_lines(&String::from_utf8(ok(&["echo", run.to_str().unwrap(), "state", "-n", "20"]).stdout).unwrap());
    assert_eq!(states.len(), 20);
    // a stopped echo: the run goes on without a miss
    let mut stopped = swarm().args(["echo", run.to_str().unwrap(), "state"]).stdout(std::process::Stdio::null()).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let pid = stopped.id() as i32;
    // SAFETY: signals to a child of this test
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_secs(1));
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let _ = stopped.kill();
    let _ = stopped.wait();
    ok(&["stop", run.to_str().unwrap()]);
    let _ = sup.wait();
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    let mut matched = 0;
    for s in &states {
        let (round, t) = (s["round"].as_u64().unwrap(), s["episode_tick"].as_u64().unwrap());
        if t == 100 {
            continue; // an episode's end state is not a trace line
        }
        let line = trace.iter().find(|l| l["episode"] == round && l["tick"] == t).expect("the trace has that tick");
        assert_eq!(s["arenas"][0]["leaders"], line["leaders"]);
        assert_eq!(s["arenas"][0]["followers"], line["followers"]);
        matched += 1;
    }
    assert!(matched >= 19, "{matched}");
    assert_eq!(summary(&run)["deadline_misses"], 0, "a stopped observer cost the run a deadline");
}

#[test]
fn hz_of_a_real_time_run_is_its_rate_and_logs_merge_by_time() {
    let dir = temp_dir("hz");
    let sc = scenario(&dir, "[run]\nmode = \"real-time\"\nrate_hz = 50.0\n");
    let (run, mut sup) = start("hz-run", "100", &[sc.to_str().unwrap()]);
    let out = String::from_utf8(ok(&["hz", run.to_str().unwrap(), "metrics", "-n", "3"]).stdout).unwrap();
    let last: f64 = out.lines().last().unwrap().split_whitespace().next().unwrap().parse().unwrap();
    // 50 states a second, and an episode's end every 100 ticks
    assert!((last - 50.5).abs() < 0.2 * 50.5, "{out}");
    let logs = String::from_utf8(ok(&["logs", run.to_str().unwrap()]).stdout).unwrap();
    assert!(logs.lines().any(|l| l.starts_with("world") && l.contains("created the run's services")), "{logs}");
    let stamps: Vec<&str> = logs.lines().filter_map(|l| l.split_whitespace().nth(1)).filter(|t| t.ends_with('Z')).collect();
    assert!(stamps.len() >= 2 && stamps.windows(2).all(|w| w[0] <= w[1]), "merged by time: {logs}");
    let world_only = String::from_utf8(ok(&["logs", run.to_str().unwrap(), "world"]).stdout).unwrap();
    assert!(!world_only.is_empty() && world_only.lines().all(|l| l.starts_with("world ")), "{world_only}");
    ok(&["stop", run.to_str().unwrap()]);
    let _ = sup.wait();
}
