//! End-to-end tests of `swarm train` through real processes: the learner process, the leaders'
//! transition streams, checkpoints and resume.

mod common;
use common::*;
use std::time::{Duration, Instant};

fn train_in_process(dir: &std::path::Path, sc: &std::path::Path, arenas: &str, name: &str) -> Vec<u8> {
    let q = dir.join(format!("{name}.json"));
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--arenas", arenas, "--out", q.to_str().unwrap(), "--no-eval"]);
    std::fs::read(q).unwrap()
}

const SHORT: &str =
    "name = \"short\"\nseed = 7\n[herding]\nhorizon = 40\n[train]\nepisodes = 24\narenas = 1\nfit_steps = 10\n[run]\ncheckpoint_every = 6\n";

/// [`SHORT`] in the rapier world of discs that collide, validated there too.
fn short_rapier() -> String {
    SHORT
        .replace("[run]\n", "[run]\ntrain_engine = \"rapier\"\ncollisions = true\n")
        .replace("fit_steps = 10", "fit_steps = 10\nvalidate_every = 12\nvalidation_episodes = 8")
}

/// `text` (a scenario with `[herding]`) with an anchor drawn per episode over the whole arena
/// and the leader starting behind the flock from it.
fn anywhere(text: &str) -> String {
    text.replace("[herding]\n", "[herding]\nanchor_region = { min = [0.0, 0.0], max = [3.0, 2.0] }\nleader_start_rule = \"behind\"\n")
}

/// [`SHORT`] with the paper's protocol instead of the learner's.
fn short_paper() -> String {
    let paper = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper.toml")).unwrap();
    let train =
        paper.split("[train]").nth(1).unwrap().replace("episodes = 4000", "episodes = 24").replace("fit_steps = 50", "fit_steps = 10");
    format!("name = \"short-paper\"\nseed = 7\n[herding]\nhorizon = 40\n[run]\ncheckpoint_every = 6\n[train]{train}")
}

#[test]
fn training_through_processes_equals_in_process_bit_for_bit() {
    let dir = temp_dir("train-equal");
    let paper = scenario_named(&dir, "paper.toml", &short_paper());
    let sc = scenario(&dir, SHORT);
    let rapier = scenario_named(&dir, "rapier.toml", &short_rapier());
    // an anchor per episode: the set network, and the paper's, whose input then ends with it
    // (the learner's validated there too)
    let goal = scenario_named(
        &dir,
        "anywhere.toml",
        &anywhere(SHORT).replace("fit_steps = 10", "fit_steps = 10\nvalidate_every = 12\nvalidation_episodes = 8"),
    );
    let goal_paper = scenario_named(&dir, "anywhere-paper.toml", &anywhere(&short_paper()));
    // the search bound's demonstrations, played by the learner process before its first fit,
    // and its advice on every fourth episode's states
    let demos = scenario_named(
        &dir,
        "demos.toml",
        &anywhere(SHORT).replace("fit_steps = 10", "fit_steps = 10\ndemonstrations = 3\ndemonstration_margin = 0.5\nadvice_every = 4"),
    );
    // expert iteration: the leader processes play the network with its lookahead, and the
    // learner validates it so
    let lookahead = scenario_named(
        &dir,
        "lookahead.toml",
        &anywhere(SHORT).replace("fit_steps = 10", "fit_steps = 10\nlookahead_hold = 3\nvalidate_every = 12\nvalidation_episodes = 8"),
    );
    for (sc, arenas) in [
        (&sc, "1"),
        (&sc, "3"),
        (&paper, "1"),
        (&paper, "3"),
        (&rapier, "3"),
        (&goal, "3"),
        (&goal_paper, "3"),
        (&demos, "3"),
        (&lookahead, "3"),
    ] {
        let name = sc.file_stem().unwrap().to_string_lossy().to_string();
        let run = dir.join(format!("run-{name}-b{arenas}"));
        let out = ok(&["train", sc.to_str().unwrap(), "--arenas", arenas, "--out", run.to_str().unwrap(), "--no-eval"]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("checkpoint"), "{stdout}");
        let through = std::fs::read(run.join("qnet.json")).unwrap();
        let inproc = train_in_process(&dir, sc, arenas, &format!("inproc-{name}-b{arenas}"));
        assert_eq!(through, inproc, "{name}, B = {arenas}: the weights differ");
        let s = summary(&run);
        assert_eq!(s["status"], "ok");
        assert_eq!(s["episodes_fitted"], 24);
        // 24 episodes of 40 ticks, one leader: every transition sent arrived, none twice
        assert_eq!(s["transitions_sent"], 24 * 40);
        assert_eq!(s["transitions_received"], 24 * 40);
        assert_eq!(s["transitions_refused"], 0);
        assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
    }
    // the demonstrations are part of the result
    let no_demos = train_in_process(&dir, &scenario_named(&dir, "no-demos.toml", &anywhere(SHORT)), "3", "no-demos");
    assert_ne!(std::fs::read(dir.join("inproc-demos-b3.json")).unwrap(), no_demos);
    // so is the lookahead
    assert_ne!(std::fs::read(dir.join("inproc-lookahead-b3.json")).unwrap(), std::fs::read(dir.join("inproc-anywhere-b3.json")).unwrap());
    // the world is part of the result: the same training in discs gives other weights
    assert_ne!(std::fs::read(dir.join("inproc-rapier-b3.json")).unwrap(), std::fs::read(dir.join("inproc-scenario-b3.json")).unwrap());
    // a different seed really gives different weights (the comparison above can fail)
    let other = dir.join("seed8.json");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--seed", "8", "--out", other.to_str().unwrap(), "--no-eval"]);
    assert_ne!(std::fs::read(other).unwrap(), std::fs::read(dir.join("inproc-scenario-b1.json")).unwrap());
}

#[test]
fn two_training_runs_give_the_same_checkpoint() {
    let dir = temp_dir("train-twice");
    let sc = scenario(&dir, SHORT);
    let (a, b) = (dir.join("a"), dir.join("b"));
    ok(&["train", sc.to_str().unwrap(), "--out", a.to_str().unwrap(), "--no-eval"]);
    ok(&["train", sc.to_str().unwrap(), "--out", b.to_str().unwrap(), "--no-eval"]);
    let ca = std::fs::read(a.join("checkpoint.bin")).unwrap();
    assert!(ca.len() > 24 * 40 * 12 * 8, "the checkpoint holds the training set");
    assert_eq!(ca, std::fs::read(b.join("checkpoint.bin")).unwrap());
    assert!(a.join("checkpoint-000012.bin").exists() && a.join("checkpoint-000018.bin").exists());
}

#[test]
fn a_killed_learner_resumes_from_its_checkpoint_and_finishes_the_same() {
    // in the rapier world: the resumed learner validates in the world it was trained in
    let dir = temp_dir("train-resume");
    let sc = scenario(&dir, &short_rapier());
    let run = dir.join("killed");
    let mut sup = swarm().args(["train", sc.to_str().unwrap(), "--out", run.to_str().unwrap(), "--no-eval"]).spawn().unwrap();
    // wait for the second checkpoint, then kill the learner
    let watchdog = Instant::now();
    while !run.join("checkpoint-000012.bin").exists() {
        assert!(watchdog.elapsed() < Duration::from_secs(120), "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    let pid = std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok())
        .find_map(|e| {
            let cmd = String::from_utf8_lossy(&std::fs::read(e.path().join("cmdline")).ok()?).replace('\0', " ");
            (cmd.contains(" learner ") && cmd.contains(run.to_str().unwrap()))
                .then(|| e.file_name().to_string_lossy().parse::<i32>().ok())
                .flatten()
        })
        .expect("the learner process");
    // SAFETY: kill(2) on a process of the run this test started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    assert!(!sup.wait().unwrap().success(), "a run whose learner died is not a success");
    let s = summary(&run);
    assert!(s["status"].as_str().unwrap().contains("learner"), "{}", s["status"]);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
    // the latest checkpoint the dead learner left
    let ckpt = run.join("checkpoint.bin");
    let resumed = dir.join("resumed");
    let out = ok(&["train", sc.to_str().unwrap(), "--resume", ckpt.to_str().unwrap(), "--out", resumed.to_str().unwrap(), "--no-eval"]);
    assert!(out.status.success());
    let r = summary(&resumed);
    assert_eq!(r["status"], "ok");
    assert_eq!(r["episodes_fitted"], 24);
    let from = std::fs::read_to_string(resumed.join("learner-stats.json")).unwrap();
    let from: serde_json::Value = serde_json::from_str(&from).unwrap();
    let start = from["resumed_from"].as_u64().unwrap();
    assert!(start >= 12 && start.is_multiple_of(6), "resumed from {start}");
    // the resumed run re-ran only the episodes after the checkpoint, each once
    assert_eq!(r["transitions_received"].as_u64().unwrap(), (24 - start) * 40);
    assert_eq!(r["transitions_sent"], r["transitions_received"]);
    // and it ends exactly where an uninterrupted run ends
    let inproc = train_in_process(&dir, &sc, "1", "uninterrupted");
    assert_eq!(std::fs::read(resumed.join("qnet.json")).unwrap(), inproc);
}

#[test]
fn a_checkpoint_of_another_scenario_is_refused() {
    let dir = temp_dir("train-mismatch");
    let sc = scenario(&dir, SHORT);
    let run = dir.join("a");
    ok(&["train", sc.to_str().unwrap(), "--out", run.to_str().unwrap(), "--no-eval"]);
    let out = swarm()
        .args([
            "train",
            sc.to_str().unwrap(),
            "--seed",
            "99",
            "--resume",
            run.join("checkpoint.bin").to_str().unwrap(),
            "--out",
            dir.join("b").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("seed 7") && err.contains("seed 99"), "{err}");
    assert!(!dir.join("b").exists());
    // a learner trained on points does not go on in discs
    let out = swarm()
        .args(["train", sc.to_str().unwrap(), "--engine", "rapier", "--resume", run.join("checkpoint.bin").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("trained in the world `points`") && err.contains("rapier"), "{err}");
    let junk = dir.join("junk.bin");
    std::fs::write(&junk, b"not a checkpoint").unwrap();
    let out = swarm().args(["train", sc.to_str().unwrap(), "--resume", junk.to_str().unwrap()]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not a swarm learner checkpoint"));
    // one flipped byte anywhere in the body: corrupted, not "another scenario"
    let mut bytes = std::fs::read(run.join("checkpoint.bin")).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x10;
    let flipped = dir.join("flipped.bin");
    std::fs::write(&flipped, &bytes).unwrap();
    let out = swarm().args(["train", sc.to_str().unwrap(), "--resume", flipped.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is corrupted: checksum") && !err.contains("settings"), "{err}");
}
