//! An anchor drawn per episode (`scenarios/anchors/anywhere.toml`): every robot process herds to
//! each episode's own anchor, the trace carries it, and a run through the processes gives what
//! `swarm eval` and `swarm rollout` give in process, episode by episode.

mod common;
use common::*;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

#[test]
fn a_run_with_an_anchor_per_episode_is_what_eval_and_rollout_give() {
    let dir = temp_dir("anchors-run");
    let text = std::fs::read_to_string(format!("{ROOT}/scenarios/anchors/anywhere.toml")).unwrap();
    let sc = scenario_named(&dir, "anywhere.toml", &text.replace("[herding]\n", "[herding]\nhorizon = 60\n"));
    let sc = sc.to_str().unwrap().to_string();
    let policy = format!("{ROOT}/models/default-seed0.json");
    let run = dir.join("run");
    let common = ["--policy", policy.as_str(), "--seed", "3", "--engine", "ideal"];
    let mut args = vec!["run", &sc, "--episodes", "8", "--arenas", "4", "--out", run.to_str().unwrap(), "--no-record"];
    args.extend_from_slice(&common);
    ok(&args);
    assert_eq!(summary(&run)["status"], "ok");
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("world-stats.json")).unwrap()).unwrap();
    let mut ran = stats["episodes"].as_array().unwrap().clone();
    ran.sort_by_key(|e| e["episode"].as_u64());
    let out = dir.join("eval.jsonl");
    let mut args = vec!["eval", sc.as_str(), "--episodes", "8", "--episodes-out", out.to_str().unwrap(), "--json"];
    args.extend_from_slice(&common);
    ok(&args);
    let evaluated = json_lines(&std::fs::read_to_string(&out).unwrap());
    assert_eq!((ran.len(), evaluated.len()), (8, 8));
    for (r, e) in ran.iter().zip(&evaluated) {
        assert_eq!(r["episode"], e["episode"]);
        for k in ["j0", "j_end", "chi", "success"] {
            assert_eq!(r[k], e[k], "episode {}: {k}", r["episode"]);
        }
    }
    // the trace carries each episode's anchor: one per episode, inside the arena, all different
    let trace = json_lines(&std::fs::read_to_string(run.join("trace.jsonl")).unwrap());
    let mut anchors = std::collections::BTreeMap::new();
    for l in &trace {
        let a = [l["anchor"][0].as_f64().unwrap(), l["anchor"][1].as_f64().unwrap()];
        assert!((0.0..=3.0).contains(&a[0]) && (0.0..=2.0).contains(&a[1]), "{a:?}");
        let first = *anchors.entry(l["episode"].as_u64().unwrap()).or_insert(a);
        assert_eq!(first, a, "an episode keeps its anchor");
    }
    let distinct: std::collections::BTreeSet<String> = anchors.values().map(|a| format!("{a:?}")).collect();
    assert_eq!((anchors.len(), distinct.len()), (8, 8), "{anchors:?}");
    // J(0) is measured to each episode's own anchor
    for r in &ran {
        let a = anchors[&r["episode"].as_u64().unwrap()];
        let first = trace.iter().find(|l| l["episode"] == r["episode"] && l["tick"] == 0).unwrap();
        let (_, followers) = positions(first);
        let j0 = followers.iter().map(|f| (f[0] - a[0]).powi(2) + (f[1] - a[1]).powi(2)).sum::<f64>() / followers.len() as f64;
        assert!((j0 - r["j0"].as_f64().unwrap()).abs() < 1e-12, "episode {}: {j0} vs {}", r["episode"], r["j0"]);
    }
    // the rollout of one episode in process is the run's trace of it, anchor and all
    let rollout = ok(&["rollout", &sc, "--episode", "5", "--policy", &policy, "--seed", "3", "--engine", "ideal"]);
    let rollout = json_lines(&String::from_utf8(rollout.stdout).unwrap());
    let mine: Vec<_> = trace.iter().filter(|l| l["episode"] == 5).collect();
    assert_eq!(mine.len(), rollout.len());
    for (a, b) in mine.iter().zip(&rollout) {
        assert_eq!(
            (&a["tick"], &a["actions"], &a["leaders"], &a["followers"], &a["anchor"], &a["reward"]),
            (&b["tick"], &b["actions"], &b["leaders"], &b["followers"], &b["anchor"], &b["reward"])
        );
    }
    // the network with a lookahead drives the processes as `swarm eval` plays it in process,
    // and is not the network alone
    let look = format!("lookahead:{ROOT}/models/anywhere-seed0.json");
    let per_episode = |cmd: &str, policy: &str| {
        let out = dir.join(format!("{cmd}-{}.jsonl", policy.len()));
        let run = dir.join(format!("run-{}", policy.len()));
        let mut args = vec![cmd, sc.as_str(), "--episodes", "8", "--policy", policy, "--seed", "3", "--engine", "ideal"];
        if cmd == "run" {
            args.extend_from_slice(&["--arenas", "4", "--out", run.to_str().unwrap(), "--no-record"]);
            ok(&args);
            let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("world-stats.json")).unwrap()).unwrap();
            let mut e = stats["episodes"].as_array().unwrap().clone();
            e.sort_by_key(|e| e["episode"].as_u64());
            return e;
        }
        args.extend_from_slice(&["--episodes-out", out.to_str().unwrap(), "--json"]);
        ok(&args);
        json_lines(&std::fs::read_to_string(&out).unwrap())
    };
    let (ran, evaluated) = (per_episode("run", &look), per_episode("eval", &look));
    let alone = per_episode("eval", &format!("{ROOT}/models/anywhere-seed0.json"));
    assert_eq!((ran.len(), evaluated.len(), alone.len()), (8, 8, 8));
    for (r, e) in ran.iter().zip(&evaluated) {
        for k in ["episode", "j0", "j_end", "chi", "success"] {
            assert_eq!(r[k], e[k], "lookahead, episode {}: {k}", r["episode"]);
        }
    }
    assert!(evaluated.iter().zip(&alone).any(|(e, a)| e["j_end"] != a["j_end"]), "the lookahead changes some episode");
    // --anchor puts every episode's anchor at one point
    let fixed = dir.join("fixed.jsonl");
    let mut args = vec!["eval", sc.as_str(), "--episodes", "8", "--anchor", "0,0", "--episodes-out", fixed.to_str().unwrap(), "--json"];
    args.extend_from_slice(&common);
    ok(&args);
    let corner = json_lines(&std::fs::read_to_string(&fixed).unwrap());
    assert!(corner.iter().zip(&evaluated).any(|(c, e)| c["j0"] != e["j0"]));
}
