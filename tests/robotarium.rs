//! The Robotarium's GRITSbots: the unicycle world (`--kinematics unicycle`) gives the same
//! episodes in process (`swarm eval`, `swarm rollout`) as through the processes (`swarm run`),
//! and `swarm export robotarium` writes a script that runs clean in the Robotarium's own
//! simulator (`rps`), with a network equal to the Rust one on states recorded in that world.
//! The `rps` parts say SKIPPED without a Python that imports `rps`, unless `SWARM_REQUIRE_RPS`
//! is set (CI sets it): then they fail.

mod common;
use common::*;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The Python that imports `rps` (`SWARM_PYTHON`, else `python3`), or `None` and a SKIPPED line.
fn python(test: &str) -> Option<String> {
    let py = std::env::var("SWARM_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = std::process::Command::new(&py).args(["-c", "import rps.robotarium"]).output().is_ok_and(|o| o.status.success());
    assert!(ok || std::env::var_os("SWARM_REQUIRE_RPS").is_none(), "SWARM_REQUIRE_RPS is set but `{py}` cannot import rps");
    if !ok {
        eprintln!("SKIPPED {test}: `{py}` cannot import rps (pip install robotarium-python-simulator)");
    }
    ok.then_some(py)
}

fn episodes(run: &Path) -> Vec<serde_json::Value> {
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("world-stats.json")).unwrap()).unwrap();
    let mut e = stats["episodes"].as_array().unwrap().clone();
    e.sort_by_key(|e| e["episode"].as_u64());
    e
}

/// The lines `script --forward` prints for `states` (each `{"leaders", "followers", "leader"}`),
/// with `extra` arguments (`--leader drive`).
fn forward_lines(py: &str, script: &Path, dir: &Path, states: &[serde_json::Value], extra: &[&str]) -> Vec<serde_json::Value> {
    let file = dir.join("states.json");
    std::fs::write(&file, serde_json::to_string(states).unwrap()).unwrap();
    let q =
        std::process::Command::new(py).args([script.to_str().unwrap(), "--forward", file.to_str().unwrap()]).args(extra).output().unwrap();
    assert!(q.status.success(), "{}", String::from_utf8_lossy(&q.stderr));
    json_lines(&String::from_utf8(q.stdout).unwrap())
}

/// The Q values `script --forward` prints for `states`.
fn forward(py: &str, script: &Path, dir: &Path, states: &[serde_json::Value]) -> Vec<Vec<f64>> {
    forward_lines(py, script, dir, states, &[]).iter().map(|l| serde_json::from_value(l["q"].clone()).unwrap()).collect()
}

/// The `--forward` inputs of rollout lines: each line's state once per leader 0..`leaders`.
fn leader_states(lines: &[serde_json::Value], leaders: usize) -> Vec<serde_json::Value> {
    lines
        .iter()
        .flat_map(|l| (0..leaders).map(move |i| serde_json::json!({"leaders": l["leaders"], "followers": l["followers"], "leader": i})))
        .collect()
}

/// The robots' positions of a state as JSON.
fn state_of(v: &serde_json::Value) -> agents::model::ArenaState {
    serde_json::from_value(serde_json::json!({"leaders": v["leaders"], "followers": v["followers"]})).unwrap()
}

/// The first of the largest values, as the leaders pick their heading.
fn argmax(v: &[f64]) -> i64 {
    (0..v.len()).fold(0, |m, k| if v[k] > v[m] { k } else { m }) as i64
}

/// The first episode `script --starts starts` prints (with `extra` arguments), checked to run
/// clean: "No errors" from the simulator, no error of `rps`, no collision by the current
/// Robotarium's check.
fn clean_episode(py: &str, script: &Path, starts: &Path, extra: &[&str]) -> serde_json::Value {
    let run =
        std::process::Command::new(py).args([script.to_str().unwrap(), "--starts", starts.to_str().unwrap()]).args(extra).output().unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(err.contains("No errors in your simulation!"), "{err}");
    let ep = json_lines(&String::from_utf8(run.stdout).unwrap())[0].clone();
    assert_eq!(ep["errors"], serde_json::json!({"boundary": 0, "collision": 0, "actuator": 0}), "{ep}");
    assert_eq!(ep["strict_collisions"], 0, "{ep}");
    ep
}

#[test]
fn the_unicycle_world_gives_in_process_what_the_processes_give() {
    let dir = temp_dir("robotarium-run");
    let policy = format!("{ROOT}/models/default-seed0.json");
    let run = dir.join("run");
    let sc = scenario(&dir, "[herding]\nhorizon = 30\n[run]\nkinematics = \"unicycle\"\n");
    let sc = sc.to_str().unwrap();
    let common = [sc, "--policy", policy.as_str(), "--seed", "5"];
    let mut args = vec!["run", "--episodes", "4", "--arenas", "2", "--out", run.to_str().unwrap(), "--no-record"];
    args.extend_from_slice(&common);
    ok(&args);
    assert_eq!(summary(&run)["status"], "ok");
    let ran = episodes(&run);
    let out = dir.join("eval.jsonl");
    let mut args = vec!["eval", "--episodes", "4", "--episodes-out", out.to_str().unwrap(), "--json"];
    args.extend_from_slice(&common);
    let report = last_json(&ok(&args));
    assert!(report["world"].as_str().unwrap().contains("unicycles"), "{report}");
    let evaluated = json_lines(&std::fs::read_to_string(&out).unwrap());
    assert_eq!((ran.len(), evaluated.len()), (4, 4));
    for (r, e) in ran.iter().zip(&evaluated) {
        for k in ["episode", "j0", "j_end", "chi", "success"] {
            assert_eq!(r[k], e[k], "episode {}: {k}", r["episode"]);
        }
    }
    // GRITSbots are not points: the same starts end elsewhere in the ideal model
    let ideal = dir.join("ideal.jsonl");
    ok(&[
        "eval",
        sc,
        "--episodes",
        "4",
        "--policy",
        &policy,
        "--seed",
        "5",
        "--kinematics",
        "holonomic",
        "--engine",
        "ideal",
        "--episodes-out",
        ideal.to_str().unwrap(),
    ]);
    let ideal = json_lines(&std::fs::read_to_string(&ideal).unwrap());
    assert!(
        ideal.iter().zip(&evaluated).all(|(a, b)| a["j0"] != b["j0"] && a["j_end"] != b["j_end"]),
        "the waypoint phase ends near, not at, the start"
    );
    // the rollout of one episode is the run's trace
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    let rollout = ok(&["rollout", sc, "--episode", "3", "--policy", &policy, "--seed", "5"]);
    let rollout = json_lines(&String::from_utf8(rollout.stdout).unwrap());
    let mine: Vec<_> = trace.iter().filter(|l| l["episode"] == 3).collect();
    assert_eq!(mine.len(), 30);
    for (a, b) in mine.iter().zip(&rollout) {
        assert_eq!((&a["actions"], &a["leaders"], &a["followers"]), (&b["actions"], &b["leaders"], &b["followers"]));
        // the trace has every robot's heading: six of them, not all facing the same way
        assert_eq!(a["headings"], b["headings"]);
        let h: Vec<f64> = serde_json::from_value(a["headings"].clone()).unwrap();
        assert!(h.len() == 6 && h.iter().any(|&x| (x - h[0]).abs() > 0.1), "{h:?}");
    }
}

#[test]
fn the_exported_script_runs_clean_in_the_robotarium_simulator_with_the_rust_network() {
    let dir = temp_dir("robotarium-export");
    let policy = format!("{ROOT}/models/default-seed0.json");
    let out = dir.join("exp");
    ok(&["export", "robotarium", "--policy", &policy, "--out", out.to_str().unwrap(), "--starts", "3", "--horizon", "8"]);
    for f in ["main.py", "starts.json", "README.md"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let starts: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(out.join("starts.json")).unwrap()).unwrap();
    assert_eq!(starts.len(), 3);
    // the states of a rollout in the unicycle world, the inputs the network is checked on
    let rollout = ok(&["rollout", "--policy", &policy, "--kinematics", "unicycle", "--horizon", "8"]);
    let lines = json_lines(&String::from_utf8(rollout.stdout).unwrap());
    let states = leader_states(&lines, 1);
    let Some(py) = python("the_exported_script_runs_clean_in_the_robotarium_simulator_with_the_rust_network") else { return };
    let script = out.join("main.py");
    let q = forward(&py, &script, &dir, &states);
    let model = agents::nets::QModel::load(Path::new(&policy)).unwrap();
    let agents::nets::QFunction::Sets(net) = &model.net else { panic!("a set network") };
    let p = agents::model::HerdingParams::default();
    assert_eq!(q.len(), lines.len());
    let mut worst: f64 = 0.0;
    for ((qpy, line), l) in q.iter().zip(&lines).zip(&states) {
        let reference = net.heading_values_f64(&state_of(l), 0, &p);
        for (a, b) in qpy.iter().zip(reference) {
            worst = worst.max((a - b).abs());
        }
        // and it picks the heading the swarm's leader picked in that state
        assert_eq!(argmax(qpy), line["actions"][0].as_i64().unwrap(), "state {l}");
    }
    assert!(worst <= 1e-9, "numpy differs from the Rust f64 forward by {worst}");
    // one short episode in rps: no Robotarium error, the current simulator's check passes too
    let one = dir.join("one.json");
    std::fs::write(&one, serde_json::to_string(&starts[..1]).unwrap()).unwrap();
    let ep = clean_episode(&py, &script, &one, &[]);
    assert!(ep["min_wall_margin"].as_f64().unwrap() > 0.0 && ep["min_centre_distance"].as_f64().unwrap() > 0.11, "{ep}");
    // a bad starts file is one line and exit code 2
    std::fs::write(&one, "[{\"leaders\": []}]").unwrap();
    let bad = std::process::Command::new(&py).args([script.to_str().unwrap(), "--starts", one.to_str().unwrap()]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2), "{}", String::from_utf8_lossy(&bad.stderr));
    assert_eq!(String::from_utf8_lossy(&bad.stderr).trim().lines().count(), 1);
}

/// The exported script's leaders on the swarm's baselines (`--leader drive`, `--leader one-step`)
/// pick, on every state of a unicycle-world rollout, the heading the swarm's `drive` and
/// `greedy` picked there; and a short episode of each runs clean in `rps`.
#[test]
fn the_exported_script_runs_the_baselines_as_the_swarm_does() {
    let dir = temp_dir("robotarium-baselines");
    let out = dir.join("exp");
    ok(&[
        "export",
        "robotarium",
        "--policy",
        &format!("{ROOT}/models/default-seed0.json"),
        "--out",
        out.to_str().unwrap(),
        "--starts",
        "1",
        "--horizon",
        "6",
    ]);
    let script = out.join("main.py");
    let mut rollouts = vec![];
    for (swarm, leader) in [("drive", "drive"), ("greedy", "one-step")] {
        let r = ok(&["rollout", "--policy", swarm, "--kinematics", "unicycle", "--horizon", "60", "--episode", "2"]);
        rollouts.push((leader, json_lines(&String::from_utf8(r.stdout).unwrap())));
    }
    let Some(py) = python("the_exported_script_runs_the_baselines_as_the_swarm_does") else { return };
    for (leader, lines) in &rollouts {
        let states = leader_states(lines, 1);
        let theirs: Vec<i64> =
            forward_lines(&py, &script, &dir, &states, &["--leader", leader]).iter().map(|l| l["heading"].as_i64().unwrap()).collect();
        let ours: Vec<i64> = lines.iter().map(|l| l["actions"][0].as_i64().unwrap()).collect();
        assert_eq!(theirs, ours, "{leader}: the script's headings differ from the swarm's");
        // the baseline changes its heading during the rollout: the comparison is not of a constant
        assert!(ours.iter().any(|&k| k != ours[0]), "{leader}: {ours:?}");
        clean_episode(&py, &script, &out.join("starts.json"), &["--leader", leader]);
    }
    // an unknown baseline is one line and exit code 2
    let bad = std::process::Command::new(&py).args([script.to_str().unwrap(), "--leader", "wait"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--leader must be network, drive, one-step"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

#[test]
fn export_refuses_what_the_robotarium_cannot_run() {
    let dir = temp_dir("robotarium-refuse");
    // a team network where every leader sees everything: not what the swarm would run
    let team = format!("{ROOT}/models/leaders-2-seed0.json");
    let out = dir.join("team");
    let o = swarm().args(["export", "robotarium", "--policy", &team, "--out", out.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("visibility") && !out.exists(), "{err}");
    let wide = scenario(&dir, "[herding]\nwidth = 4.0\n");
    let o = swarm()
        .args([
            "export",
            "robotarium",
            wide.to_str().unwrap(),
            "--policy",
            &format!("{ROOT}/models/default-seed0.json"),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("3.2 m x 2 m"), "{err}");
    // a unicycle world of more robots than the Robotarium holds is refused by the scenario
    let many = scenario(&dir, "[herding]\nfollowers = 60\n[run]\nkinematics = \"unicycle\"\n");
    let o = swarm().args(["eval", many.to_str().unwrap(), "--policy", "drive", "--episodes", "1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("run.kinematics") && err.contains("50"), "{err}");
}

#[test]
fn a_team_exported_runs_each_leader_on_its_own_view_as_the_swarm_does() {
    let dir = temp_dir("robotarium-team");
    let sc = format!("{ROOT}/scenarios/bodies/leaders-2.toml");
    let policy = format!("{ROOT}/models/bodies-leaders-2-seed0.json");
    let out = dir.join("exp");
    ok(&["export", "robotarium", &sc, "--policy", &policy, "--out", out.to_str().unwrap(), "--starts", "1", "--horizon", "6"]);
    // the states of a rollout of the team on GRITSbots, each leader's heading from its own view
    let rollout = ok(&["rollout", &sc, "--policy", &policy, "--kinematics", "unicycle", "--horizon", "6"]);
    let lines = json_lines(&String::from_utf8(rollout.stdout).unwrap());
    let states = leader_states(&lines, 2);
    let Some(py) = python("a_team_exported_runs_each_leader_on_its_own_view_as_the_swarm_does") else { return };
    let script = out.join("main.py");
    let q = forward(&py, &script, &dir, &states);
    let model = agents::nets::QModel::load(Path::new(&policy)).unwrap();
    let agents::nets::QFunction::Team(net) = &model.net else { panic!("a team network") };
    let p = agents::model::HerdingParams { leaders: 2, followers: 10, ..Default::default() };
    assert_eq!(q.len(), 2 * lines.len());
    let mut worst: f64 = 0.0;
    for (k, (qpy, st)) in q.iter().zip(&states).enumerate() {
        let leader = k % 2;
        let reference = net.view_values_f64(&agents::model::leader_view(&state_of(st), leader, &p), &p);
        for (a, b) in qpy.iter().zip(reference) {
            worst = worst.max((a - b).abs());
        }
        assert_eq!(argmax(qpy), lines[k / 2]["actions"][leader].as_i64().unwrap(), "state {k}");
    }
    assert!(worst <= 1e-9, "numpy differs from the Rust f64 forward by {worst}");
    clean_episode(&py, &script, &out.join("starts.json"), &[]);
}
