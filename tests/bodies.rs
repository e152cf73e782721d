//! The learned leaders in the world with bodies: `swarm eval` and `swarm rollout` in process in
//! the rapier world of discs give what `swarm run` gives through the processes, episode by
//! episode, and that world is not the point world.

mod common;
use common::*;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The per-episode outcomes `swarm run` wrote to world-stats.json, in episode order.
fn run_outcomes(run: &std::path::Path) -> Vec<serde_json::Value> {
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("world-stats.json")).unwrap()).unwrap();
    let mut episodes = stats["episodes"].as_array().unwrap().clone();
    episodes.sort_by_key(|e| e["episode"].as_u64());
    episodes
}

/// `swarm eval --episodes-out` of `args`, its lines.
fn eval_outcomes(dir: &std::path::Path, name: &str, args: &[&str]) -> Vec<serde_json::Value> {
    let out = dir.join(format!("{name}.jsonl"));
    let mut all = vec!["eval"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--episodes-out", out.to_str().unwrap(), "--json"]);
    let printed = last_json(&ok(&all));
    let lines = json_lines(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(printed["episodes"].as_u64(), Some(lines.len() as u64));
    lines
}

#[test]
fn eval_in_the_rapier_world_gives_what_the_processes_give_episode_by_episode() {
    let dir = temp_dir("bodies-eval");
    let sc = format!("{ROOT}/scenarios/leaders-2.toml");
    let policy = format!("{ROOT}/models/leaders-2-seed0.json");
    let run = dir.join("run");
    let common = ["--policy", policy.as_str(), "--seed", "3", "--engine", "rapier", "--collisions", "on"];
    let mut args = vec!["run", &sc, "--episodes", "8", "--arenas", "4", "--out", run.to_str().unwrap(), "--no-record"];
    args.extend_from_slice(&common);
    ok(&args);
    let ran = run_outcomes(&run);
    assert_eq!(summary(&run)["status"], "ok");
    let mut args = vec![sc.as_str(), "--episodes", "8"];
    args.extend_from_slice(&common);
    let evaluated = eval_outcomes(&dir, "rapier", &args);
    assert_eq!(ran.len(), 8);
    for (r, e) in ran.iter().zip(&evaluated) {
        assert_eq!(r["episode"], e["episode"]);
        // the same f64 bits: the same arena code, the same commands, in the same order
        for k in ["j0", "j_end", "chi", "success"] {
            assert_eq!(r[k], e[k], "episode {}: {k}", r["episode"]);
        }
    }
    // the discs are not the points: the same starts end elsewhere in the ideal model
    let points = eval_outcomes(&dir, "ideal", &[&sc, "--episodes", "8", "--policy", &policy, "--seed", "3", "--engine", "ideal"]);
    assert!(points.iter().zip(&evaluated).any(|(p, e)| p["j_end"] != e["j_end"]), "the rapier world played as the point world");
    // and the rollout of one of them, in process in the rapier world, is the run's trace
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    let rollout = ok(&["rollout", &sc, "--episode", "5", "--policy", &policy, "--seed", "3", "--engine", "rapier", "--collisions", "on"]);
    let rollout = json_lines(&String::from_utf8(rollout.stdout).unwrap());
    let mine: Vec<_> = trace.iter().filter(|l| l["episode"] == 5).collect();
    assert_eq!(mine.len(), rollout.len());
    for (a, b) in mine.iter().zip(&rollout) {
        assert_eq!(
            (&a["tick"], &a["actions"], &a["leaders"], &a["followers"]),
            (&b["tick"], &b["actions"], &b["leaders"], &b["followers"])
        );
    }
}

#[test]
fn the_density_rule_widens_the_success_radius_with_the_flock() {
    let sc = format!("{ROOT}/scenarios/leaders-4.toml");
    let common = ["--policy", "drive", "--episodes", "20", "--engine", "ideal", "--json"];
    let with_rule = |rule: &str| last_json(&ok(&[["eval", sc.as_str()].as_slice(), &common, &["--radius-rule", rule]].concat()));
    let (fixed, density) = (with_rule("fixed"), with_rule("density"));
    assert_eq!(fixed["radius"].as_f64(), Some(0.5));
    // twenty followers: 0.5 m x sqrt(20 / 5)
    assert_eq!(density["radius"].as_f64(), Some(1.0));
    // the same trajectories (drive does not look at r): the wider circle holds the flock sooner
    let first = |r: &serde_json::Value| r["median_first_success"].as_f64().unwrap();
    assert!(first(&density) < first(&fixed), "{fixed} {density}");
}

/// `scenario` fine-tuned from `init` through the processes and in process (into `dir`, files
/// named after `name`): the two networks' bytes.
fn fine_tuned_both_ways(dir: &std::path::Path, scenario: &std::path::Path, init: &str, name: &str) -> (Vec<u8>, Vec<u8>) {
    let (run, q) = (dir.join(format!("{name}-run")), dir.join(format!("{name}-inproc.json")));
    ok(&["train", scenario.to_str().unwrap(), "--init", init, "--out", run.to_str().unwrap(), "--no-eval", "--no-record"]);
    ok(&["train", scenario.to_str().unwrap(), "--init", init, "--in-process", "--out", q.to_str().unwrap(), "--no-eval"]);
    (std::fs::read(run.join("qnet.json")).unwrap(), std::fs::read(&q).unwrap())
}

#[test]
fn a_fine_tuning_in_the_discs_starts_from_its_network_through_the_processes_as_in_process() {
    let dir = temp_dir("bodies-init");
    let text = "seed = 3\n[herding]\nhorizon = 20\n[train]\nepisodes = 4\narenas = 2\nfit_steps = 4\nvalidate_every = 2\nvalidation_episodes = 4\nvalidation_horizon = 20\n[run]\ntrain_engine = \"rapier\"\n";
    let sc = scenario(&dir, text);
    let init = format!("{ROOT}/models/default-seed0.json");
    let (through, inproc) = fine_tuned_both_ways(&dir, &sc, &init, "run");
    assert_eq!(through, inproc, "through processes equals in process, bit for bit");
    // it started from the network: not what the same training from random weights gives
    let fresh = dir.join("fresh.json");
    ok(&["train", sc.to_str().unwrap(), "--in-process", "--out", fresh.to_str().unwrap(), "--no-eval"]);
    assert_ne!(through, std::fs::read(&fresh).unwrap());
    // a training at coarser substeps than the run's plays them in the world process as in
    // process, and it is not the training at the run's substeps
    let coarse = scenario_named(&dir, "coarse.toml", &text.replace("[run]\n", "[run]\ntrain_substeps = 4\ntrain_solver_iterations = 1\n"));
    let (coarse_through, coarse_inproc) = fine_tuned_both_ways(&dir, &coarse, &init, "coarse");
    assert_eq!(coarse_through, coarse_inproc, "coarse: through processes equals in process");
    assert_ne!(coarse_through, through, "the training's substeps changed the world it played in");
    // a network of another architecture is refused before any process starts
    let team = format!("{ROOT}/models/leaders-2-seed0.json");
    let out = swarm().args(["train", sc.to_str().unwrap(), "--init", &team, "--out", dir.join("bad").to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--init") && !dir.join("bad").exists(), "{err}");
}
