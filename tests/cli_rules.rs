//! End-to-end tests of the command line's rules through the `swarm` binary: numbers out of
//! range refused before anything starts, flags not given leaving the scenario file's fields in
//! the run, `swarm train --json`, the generated scenario reference and completions.

mod common;
use common::*;
use runtime::scenario::{Engine, Scenario};
use std::path::Path;

/// `swarm args` in `cwd`, expected to fail: its standard error.
fn refused(cwd: &Path, args: &[&str]) -> String {
    let out = swarm().args(args).current_dir(cwd).output().unwrap();
    assert!(!out.status.success(), "swarm {args:?} ran:\n{}", String::from_utf8_lossy(&out.stdout));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_number_out_of_range_is_refused_in_one_line_before_any_process_starts() {
    let dir = temp_dir("cli-refused");
    let out = dir.join("run");
    let o = out.to_str().unwrap();
    let crowd = scenario(&dir, "[hosts]\nlisten = [\"quic/127.0.0.1:7447\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 40\n");
    let crowd = crowd.to_str().unwrap();
    for (args, says) in [
        (vec!["train", "--episodes", "0", "--out", o], "invalid value '0' for '--episodes <EPISODES>': at least 1"),
        (vec!["stress", "--ticks", "0", "--out", o], "invalid value '0' for '--ticks <TICKS>': at least 1"),
        (vec!["stress", "--kill-rate", "-2", "--out", o], "invalid value '-2' for '--kill-rate <KILL_RATE>': at least 0"),
        (vec!["run", "--arenas", "65", "--out", o], "invalid value '65' for '--arenas <ARENAS>': 1 to 64"),
        (vec!["eval", "--policy", "drive", "--horizon", "0"], "invalid value '0' for '--horizon <HORIZON>'"),
        (vec!["run", "--episodes", "5", "--arenas", "2", "--out", o], "--episodes 5: each round plays every one of the 2 arenas once"),
        (vec!["stress", "--leaders", "30", "--followers", "1000", "--out", o], "with --followers 1000: invalid `herding.followers` = 1030"),
        (vec!["stress", crowd, "--followers", "10", "--out", o], "with --followers 10: invalid `hosts.remote[0].count` = 40"),
    ] {
        let err = refused(&dir, &args);
        assert_eq!(err.lines().count(), 1, "swarm {args:?}: one line\n{err}");
        assert!(err.starts_with("swarm: error: ") && err.contains(says), "swarm {args:?}: {err}");
        assert!(!out.exists(), "swarm {args:?} made its run folder");
        assert!(!dir.join("runs").exists(), "swarm {args:?} made a run folder");
    }
}

#[test]
fn flags_not_given_leave_the_scenario_files_fields_in_the_run() {
    let dir = temp_dir("cli-kept");
    let sc = scenario(
        &dir,
        "[herding]\nfollowers = 2\n[run]\nengine = \"ideal\"\ntick_deadline_ms = 1500\nkill_rate_hz = 0.001\n[restart.robot]\npolicy = \"on-failure\"\n",
    );
    let run = dir.join("stress");
    ok(&["stress", sc.to_str().unwrap(), "--ticks", "3", "--no-record", "--out", run.to_str().unwrap()]);
    let written = Scenario::load(Some(&run.join("scenario.toml"))).unwrap();
    assert_eq!((written.run.engine, written.run.tick_deadline_ms, written.run.kill_rate_hz), (Engine::Ideal, 1500, 0.001));
    assert_eq!(written.herding.horizon, 3, "--ticks sets the episode's length");
}

/// `--anchor` is where a run herds to: the run's scenario has it, and the world's J of every
/// episode's start is the followers' mean squared distance to it; outside the arena it is refused.
#[test]
fn an_anchor_given_on_the_command_line_is_where_the_run_herds() {
    let dir = temp_dir("cli-anchor");
    let run = dir.join("run");
    let o = run.to_str().unwrap();
    ok(&["run", "--anchor", "3,2", "--episodes", "2", "--policy", "drive", "--engine", "ideal", "--no-record", "--out", o]);
    let written = Scenario::load(Some(&run.join("scenario.toml"))).unwrap();
    assert_eq!(written.herding.anchor, [3.0, 2.0]);
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("world-stats.json")).unwrap()).unwrap();
    let trace = std::fs::read_to_string(run.join("trace.jsonl")).unwrap();
    let starts: Vec<serde_json::Value> =
        trace.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()).filter(|l| l["tick"] == 0).collect();
    assert_eq!(starts.len(), 2, "{trace}");
    for st in &starts {
        let f = st["followers"].as_array().unwrap();
        let j0 =
            f.iter().map(|p| (p[0].as_f64().unwrap() - 3.0).powi(2) + (p[1].as_f64().unwrap() - 2.0).powi(2)).sum::<f64>() / f.len() as f64;
        let e = stats["episodes"].as_array().unwrap().iter().find(|e| e["episode"] == st["episode"]).unwrap();
        assert!((e["j0"].as_f64().unwrap() - j0).abs() < 1e-12, "J(0) of episode {}: {} against {j0}", st["episode"], e["j0"]);
    }
    let out = swarm().args(["eval", "--policy", "drive", "--anchor", "3.5,1"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--anchor 3.5,1") && err.contains("inside the arena"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// A scenario that trains in a moment: 2 episodes of 5 ticks, 2 fit steps.
const TINY: &str =
    "[herding]\nfollowers = 2\nhorizon = 5\n[train]\nepisodes = 2\narenas = 1\nfit_steps = 2\nbatch = 4\nvalidate_every = 0\n";

#[test]
fn train_keeps_the_files_engine_and_prints_its_summary_as_one_json_object() {
    let dir = temp_dir("cli-train");
    let sc = scenario(&dir, &format!("{TINY}[run]\ntrain_engine = \"rapier\"\n"));
    let run = dir.join("run");
    let out = ok(&["train", sc.to_str().unwrap(), "--no-eval", "--no-record", "--json", "--out", run.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!((j["through"].as_str(), j["episodes"].as_u64(), j["arenas"].as_u64()), (Some("processes"), Some(2), Some(1)));
    assert_eq!(j["run"]["status"], "ok");
    assert!(j["eval"].is_null());
    assert!(Path::new(j["qnet"].as_str().unwrap()).is_file());
    let written = Scenario::load(Some(&run.join("scenario.toml"))).unwrap();
    assert_eq!(written.run.engine, Engine::Rapier, "the file's training engine, not --engine's default");
    // in process, evaluated: the same object, with the evaluation
    let q = dir.join("q.json");
    let out = ok(&["train", sc.to_str().unwrap(), "--in-process", "--json", "--out", q.to_str().unwrap()]);
    let j: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    assert_eq!((j["through"].as_str(), j["episodes"].as_u64()), (Some("in-process"), Some(2)));
    assert!(j["run"].is_null());
    assert_eq!((j["eval"]["episodes"].as_u64(), j["eval"]["horizon"].as_u64()), (Some(1000), Some(5)));
}

#[test]
fn the_committed_scenario_reference_is_what_swarm_scenario_reference_prints() {
    let out = ok(&["scenario", "--reference"]);
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scenario-reference.md")).unwrap();
    assert!(
        String::from_utf8_lossy(&out.stdout) == committed,
        "docs/scenario-reference.md is stale: swarm scenario --reference > docs/scenario-reference.md"
    );
    let bash = String::from_utf8(ok(&["completions", "bash"]).stdout).unwrap();
    assert!(bash.contains("_swarm") && bash.contains("--deadline-ms"), "{bash}");
}
