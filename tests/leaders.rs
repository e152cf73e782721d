//! End-to-end tests of several leaders, each a process that decides from its own view
//! (`visibility = "delta"`, the team network of `scenarios/leaders-2.toml`).

mod common;
use common::*;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `scenarios/leaders-2.toml`, shortened: 30 episodes of 40 ticks, 10 fit steps.
fn short_team(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(format!("{ROOT}/scenarios/leaders-2.toml")).unwrap();
    let text = text
        .replace("[herding]\n", "[herding]\nhorizon = 40\n")
        .replace("[train]\n", "[train]\nepisodes = 30\narenas = 3\nfit_steps = 10\nvalidate_every = 15\nvalidation_episodes = 20\n")
        .replace("[run]\n", "[run]\ncheckpoint_every = 15\n");
    scenario_named(dir, "team.toml", &text)
}

#[test]
fn two_leaders_train_through_processes_as_in_process_and_every_leaders_stream_arrives() {
    let dir = temp_dir("team-train");
    let sc = short_team(&dir);
    let run = dir.join("run");
    ok(&["train", sc.to_str().unwrap(), "--out", run.to_str().unwrap(), "--no-eval", "--no-record"]);
    let q = dir.join("inproc.json");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--out", q.to_str().unwrap(), "--no-eval"]);
    let through = std::fs::read(run.join("qnet.json")).unwrap();
    assert!(String::from_utf8_lossy(&through).contains("\"team\""), "a team network");
    assert_eq!(through, std::fs::read(&q).unwrap(), "through processes equals in process, bit for bit");
    let s = summary(&run);
    assert_eq!(s["status"], "ok");
    // 30 episodes of 40 ticks, from each of the two leaders: none lost, none twice
    assert_eq!(s["transitions_sent_per_leader"], serde_json::json!([1200, 1200]));
    assert_eq!(s["transitions_received_per_leader"], serde_json::json!([1200, 1200]));
    assert_eq!(s["transitions_refused"], 0);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}

#[test]
fn a_team_of_leader_processes_plays_what_the_in_process_rollout_plays() {
    let dir = temp_dir("team-run");
    let sc = format!("{ROOT}/scenarios/leaders-2.toml");
    let policy = format!("{ROOT}/models/leaders-2-seed0.json");
    let run = dir.join("run");
    ok(&["run", &sc, "--policy", &policy, "--engine", "ideal", "--episodes", "2", "--out", run.to_str().unwrap(), "--no-record"]);
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    assert_eq!(trace.len(), 200);
    for episode in 0..2u64 {
        let e = episode.to_string();
        let rollout = json_lines(
            &String::from_utf8(ok(&["rollout", &sc, "--policy", &policy, "--episode", &e, "--engine", "ideal"]).stdout).unwrap(),
        );
        let ran: Vec<_> = trace.iter().filter(|l| l["episode"] == episode).collect();
        assert_eq!(ran.len(), rollout.len());
        for (a, b) in ran.iter().zip(&rollout) {
            assert_eq!(
                (&a["tick"], &a["actions"], &a["leaders"], &a["followers"]),
                (&b["tick"], &b["actions"], &b["leaders"], &b["followers"])
            );
        }
    }
    let s = summary(&run);
    assert_eq!((s["status"].as_str(), s["deadline_misses"].as_u64()), (Some("ok"), Some(0)));
    // the two leaders act differently: each decides from what it sees
    assert!(trace.iter().any(|l| l["actions"][0] != l["actions"][1]));
}
