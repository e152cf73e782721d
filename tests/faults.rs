//! End-to-end tests of fault handling: restarts, injected faults, real-time mode, a learner
//! restarted mid-run. Real processes throughout.

mod common;
use common::*;
use std::time::Duration;

fn run_json(args: &[&str]) -> serde_json::Value {
    last_json(&swarm().args(args).output().unwrap())
}

#[test]
fn a_killed_robot_is_restarted_and_the_run_completes_every_tick() {
    let dir = temp_dir("fault-kill");
    let run = dir.join("run");
    let r = run_json(&[
        "stress",
        "--ticks",
        "120",
        "--kill",
        "robot:3@40",
        "--kill",
        "robot:0@80",
        "--deadline-ms",
        "300",
        "--out",
        run.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(r["status"], "ok", "{r}");
    assert_eq!(r["ticks"], 120, "every tick ran");
    assert_eq!(r["restarts"], 2);
    // each killed robot missed the tick it died in (and perhaps the next while restarting)
    let misses = r["deadline_misses"].as_u64().unwrap();
    assert!((2..=6).contains(&misses), "{misses} misses");
    let s = summary(&run);
    let procs = s["processes"].as_array().unwrap();
    assert_eq!(procs.iter().filter(|p| p["id"] == 3 && p["role"] == "follower").count(), 2, "follower 3 ran twice");
    assert!(procs.iter().any(|p| p["id"] == 3 && p["exit"] == "signal 9"));
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    assert_eq!(trace.len(), 120);
    // the leader was held still at the tick it died: action -1
    assert_eq!(trace[80]["actions"][0], -1);
    assert_ne!(trace[81]["actions"][0], -1, "the restarted leader rejoined");
    assert!(std::fs::read_to_string(run.join("stress-report.json")).unwrap().contains("\"restarts\": 2"));
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn a_robot_publishing_nan_or_huge_velocities_never_moves_a_disc_to_nan() {
    let dir = temp_dir("fault-nan");
    let sc = scenario(
        &dir,
        "[herding]\nhorizon = 60\n[run]\npolicy = \"drive\"\n[[faults]]\ntarget = \"robot:0\"\nkind = \"nan\"\nat = 10\nticks = 20\n[[faults]]\ntarget = \"robot:4\"\nkind = \"huge\"\nat = 5\nticks = 30\n",
    );
    let run = dir.join("run");
    ok(&["run", sc.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    let mut step_max: f64 = 0.0;
    for w in trace.windows(2) {
        let ((l0, f0), (l1, f1)) = (positions(&w[0]), positions(&w[1]));
        for (a, b) in l0.iter().chain(&f0).zip(l1.iter().chain(&f1)) {
            assert!(b[0].is_finite() && b[1].is_finite(), "a NaN position at tick {}", w[1]["tick"]);
            step_max = step_max.max(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt());
        }
        // the NaN leader is held still
        let t = w[0]["tick"].as_u64().unwrap();
        if (10..30).contains(&t) {
            assert_eq!(l0[0], l1[0], "the NaN leader moved at tick {t}");
        }
    }
    // 1e6 m/s is clamped to the follower cap (0.05 m per tick), contacts may add a little
    assert!(step_max <= 0.1 + 1e-6, "a disc moved {step_max} m in one tick");
    let s = summary(&run);
    assert_eq!(s["rejected_commands"], 20, "every NaN command was refused and counted");
    let log = std::fs::read_to_string(run.join("logs/world.log")).unwrap();
    assert!(log.contains("non-finite velocity"), "refusals are logged: {log}");
}

#[test]
fn a_stalled_robot_in_real_time_costs_deadline_misses_not_a_stalled_swarm() {
    let dir = temp_dir("fault-stall");
    let sc = scenario(&dir, "[[faults]]\ntarget = \"robot:2\"\nkind = \"stall\"\nat = 20\nduration_ms = 500\n");
    let run = dir.join("run");
    let r = run_json(&["stress", sc.to_str().unwrap(), "--ticks", "100", "--rate", "50", "--out", run.to_str().unwrap(), "--json"]);
    assert_eq!(r["status"], "ok", "{r}");
    assert_eq!(r["ticks"], 100);
    let misses = r["deadline_misses"].as_u64().unwrap();
    // 500 ms at 50 Hz is about 25 ticks of the stalled robot; the others never miss
    assert!((15..=40).contains(&misses), "{misses} misses");
    let s = summary(&run);
    // the swarm kept its rate: 100 ticks at 50 Hz is 2 s, far from 100 x the stall
    assert!(s["wall_s"].as_f64().unwrap() < 30.0);
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    // the other followers kept moving during the stall while follower 2 (index 1) stood still
    let (_, f25) = positions(&trace[25]);
    let (_, f35) = positions(&trace[35]);
    assert_eq!(f25[1], f35[1], "the stalled follower was held still");
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn a_learner_killed_mid_run_restarts_from_its_checkpoint_with_nothing_counted_twice() {
    let dir = temp_dir("fault-learner");
    let sc = scenario(
        &dir,
        "name = \"relearn\"\nseed = 3\n[herding]\nhorizon = 30\n[train]\nepisodes = 20\narenas = 1\nfit_steps = 5\n[run]\ncheckpoint_every = 5\n[restart.learner]\npolicy = \"on-failure\"\n[[faults]]\ntarget = \"learner\"\nkind = \"kill\"\nat = 13\n",
    );
    let run = dir.join("run");
    ok(&["train", sc.to_str().unwrap(), "--out", run.to_str().unwrap(), "--no-eval"]);
    let s = summary(&run);
    assert_eq!(s["status"], "ok");
    assert_eq!(s["restarts"], 1);
    assert_eq!(s["episodes_fitted"], 20);
    assert_eq!(s["transitions_sent"], 20 * 30);
    assert_eq!(s["transitions_received"], 20 * 30, "each transition counted once");
    // the leader resent what the dead learner had not checkpointed (episodes 10..)
    assert!(s["transitions_resent"].as_u64().unwrap() >= 3 * 30, "{}", s["transitions_resent"]);
    // and the weights are those of an uninterrupted run
    let q = dir.join("inproc.json");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--out", q.to_str().unwrap(), "--no-eval"]);
    assert_eq!(std::fs::read(run.join("qnet.json")).unwrap(), std::fs::read(q).unwrap());
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

/// Starts a 1 + 4 robot stress run of `ticks` ticks at 100 Hz in a fresh folder `name`, waits
/// for its 20th tick, sends the supervisor `signals` (`gap_ms` apart) and waits for it to end.
/// Returns the run folder, the supervisor's output and the time from the first signal to its end.
fn signalled_stress(name: &str, ticks: u32, signals: &[libc::c_int], gap_ms: u64) -> (std::path::PathBuf, std::process::Output, Duration) {
    let run = temp_dir(name).join("run");
    let sup = swarm()
        .args([
            "stress",
            "--leaders",
            "1",
            "--followers",
            "4",
            "--ticks",
            &ticks.to_string(),
            "--rate",
            "100",
            "--out",
            run.to_str().unwrap(),
            "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_trace(&run, 20);
    let pid = sup.id() as i32;
    let t0 = std::time::Instant::now();
    for &sig in signals {
        // SAFETY: kill(2) on the child we spawned.
        unsafe { libc::kill(pid, sig) };
        std::thread::sleep(Duration::from_millis(gap_ms));
    }
    let out = sup.wait_with_output().unwrap();
    (run, out, t0.elapsed())
}

#[test]
fn a_supervisor_terminated_while_stopped_stops_its_run_when_continued() {
    // SIGTERM sent to a stopped process stays pending; SIGCONT resumes it, and both handlers
    // run: the request must survive the SIGCONT that comes with it (iceoryx2's handler keeps
    // only the last signal of any kind; the swarm's keeps the request, see ipc::terminated)
    let (run, out, took) = signalled_stress("fault-sigterm-stopped", 3000, &[libc::SIGSTOP, libc::SIGTERM, libc::SIGCONT], 100);
    let s = summary(&run);
    assert!(s["status"].as_str().unwrap().starts_with("interrupted"), "{s}");
    let ticks = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap()).len();
    // 3000 ticks at 100 Hz take 30 s; the run stopped within moments of the signal
    assert!(ticks < 3000 && ticks > 0, "{ticks} ticks");
    assert!(took < Duration::from_secs(25), "the run went on for {took:?} after SIGTERM");
    assert!(!out.status.success());
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn a_supervisor_stopped_and_continued_finishes_its_run() {
    // iceoryx2's signal handler catches SIGCONT (and SIGTSTP, SIGUSR1, ...): the supervisor's
    // sleeps end early then, which once read as SIGINT and stopped the whole run
    let signals = [libc::SIGSTOP, libc::SIGCONT, libc::SIGCONT, libc::SIGSTOP, libc::SIGCONT];
    let (run, out, _) = signalled_stress("fault-sigcont", 300, &signals, 150);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let r = last_json(&out);
    assert_eq!(r["status"], "ok", "{r}");
    assert_eq!(r["ticks"], 300);
    let s = summary(&run);
    assert_eq!(s["status"], "ok");
    assert_eq!(json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap()).len(), 300);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}
