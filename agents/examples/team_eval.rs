//! Trains and evaluates leaders that herd together, each from its own view, in process, on the
//! held-out protocol (1000 episodes of the evaluation stream, ideal model):
//!
//!     team_eval train SCENARIO.toml SEED [TRAIN-TOML]   # prints one JSON line, TEAM_EVAL_SAVE=FILE keeps the network
//!     team_eval eval SCENARIO.toml POLICY [T ...]       # prints one JSON line per horizon (100 and 300 by default)
//!
//! SCENARIO is a scenario file (its `[herding]` and `[train]` tables; the rest is ignored);
//! TRAIN-TOML is the body of a `[train]` table on top of the scenario's. POLICY: `drive` (each
//! leader drives the whole flock, full sight), `split` (the followers split by angle around the
//! anchor, each leader drives its share, full sight), `greedy` (one-step with the known model,
//! full sight), `greedy-view` and `drive-view` (the same on each leader's view), `random`, or a
//! Q-file (a team network: every leader on its own view; another network: greedy on it);
//! `FILE.json:blind` is the team network with the other leaders taken out of every view.
//! `scripts/leaders-table.py` runs it over team sizes, seeds and baselines.
use agents::eval::{evaluate, EvalConfig, EvalReport};
use agents::model::{HerdingParams, LeaderView, Rng};
use agents::nets::{QFunction, QModel};
use agents::policy::{Decentralised, Drive, Greedy, InView, OneStep, Policy, RandomPolicy, Split, TeamGreedy, ViewPolicy};
use std::time::Instant;

mod common;

fn policy(name: &str, h: &HerdingParams) -> Result<Box<dyn Policy>, String> {
    Ok(match name {
        "random" => Box::new(RandomPolicy),
        "drive" => Box::new(Drive::new(h.clone())),
        "split" => Box::new(Split::new(h.clone())),
        "greedy" => Box::new(OneStep::new(h.clone())),
        "greedy-view" => Box::new(Decentralised::new(InView::new(OneStep::new(h.clone()), h.clone()), h.clone())),
        "drive-view" => Box::new(Decentralised::new(InView::new(Drive::new(h.clone()), h.clone()), h.clone())),
        path if path.ends_with(":blind") => {
            // the team network with every view's other leaders taken out: what the leader set adds
            let file = &path[..path.len() - ":blind".len()];
            let model = QModel::load(std::path::Path::new(file)).map_err(|e| e.to_string())?;
            let QFunction::Team(net) = model.net else { return Err(format!("{file}: not a team network")) };
            Box::new(Decentralised::new(Blind(TeamGreedy::new(net, h.clone())), h.clone()))
        }
        path => {
            let model = QModel::load(std::path::Path::new(path)).map_err(|e| e.to_string())?;
            model_policy(model, h)?
        }
    })
}

/// A policy of views that is not shown the other leaders.
struct Blind<P>(P);

impl<P: ViewPolicy> ViewPolicy for Blind<P> {
    fn name(&self) -> String {
        format!("{}:blind", self.0.name())
    }
    fn heading_from_view(&mut self, view: &LeaderView, rng: &mut Rng) -> usize {
        let alone = LeaderView { leaders: vec![], ..view.clone() };
        self.0.heading_from_view(&alone, rng)
    }
    fn set_anchor(&mut self, anchor: agents::model::Vec2) {
        self.0.set_anchor(anchor)
    }
}

/// A team network with every leader on its own view; any other network greedy on the whole state.
fn model_policy(model: QModel, h: &HerdingParams) -> Result<Box<dyn Policy>, String> {
    Ok(match model.net {
        QFunction::Team(net) => Box::new(Decentralised::new(TeamGreedy::new(net, h.clone()), h.clone())),
        _ => Box::new(Greedy::new(model, h.clone(), "q")?),
    })
}

fn eval(h: &HerdingParams, p: &mut dyn Policy, horizon: usize) -> EvalReport {
    evaluate(h, p, &EvalConfig { episodes: 1000, horizon, seed: 0 })
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: team_eval train SCENARIO SEED [TRAIN-TOML] | team_eval eval SCENARIO POLICY [T ...]";
    match (args.get(1).map(String::as_str), args.get(2)) {
        (Some("train"), Some(path)) => {
            let seed: u64 = args.get(3).ok_or(usage)?.parse().map_err(|e| format!("seed: {e}"))?;
            let (h, t) = common::scenario(path, args.get(4).map(String::as_str).unwrap_or(""))?;
            let started = Instant::now();
            let learner = agents::learn::train_in_process(&h, &t, seed, t.arenas, |_| {});
            let train_s = started.elapsed().as_secs_f64();
            let mut out = serde_json::json!({ "scenario": path, "seed": seed, "train_s": train_s, "best": learner.best_validation() });
            let last = QModel { net: learner.net(), ..learner.model() };
            for (name, model) in [("selected", learner.model()), ("last", last)] {
                for horizon in [100, 300] {
                    let mut g = model_policy(model.clone(), &h)?;
                    out[format!("{name}_T{horizon}")] = serde_json::to_value(eval(&h, g.as_mut(), horizon)).map_err(|e| e.to_string())?;
                }
            }
            if let Ok(file) = std::env::var("TEAM_EVAL_SAVE") {
                learner.model().save(std::path::Path::new(&file)).map_err(|e| e.to_string())?;
            }
            let curve: Vec<(u64, f64, f64)> = learner.validations().iter().map(|v| (v.episodes, v.success, v.success_long)).collect();
            let avg: Vec<(u64, f64, f64)> = learner.average_validations().iter().map(|v| (v.episodes, v.success, v.success_long)).collect();
            out["curve"] = serde_json::to_value(curve).map_err(|e| e.to_string())?;
            out["average_curve"] = serde_json::to_value(avg).map_err(|e| e.to_string())?;
            println!("{out}");
        }
        (Some("eval"), Some(path)) => {
            let (h, _) = common::scenario(path, "")?;
            let name = args.get(3).ok_or(usage)?;
            let horizons: Vec<usize> = if args.len() > 4 {
                args[4..].iter().map(|a| a.parse().map_err(|e| format!("horizon {a}: {e}"))).collect::<Result<_, _>>()?
            } else {
                vec![100, 300]
            };
            for horizon in horizons {
                let mut p = policy(name, &h)?;
                let started = Instant::now();
                let r = eval(&h, p.as_mut(), horizon);
                let mut out = serde_json::to_value(&r).map_err(|e| e.to_string())?;
                out["policy"] = name.clone().into();
                out["scenario"] = path.clone().into();
                out["eval_s"] = started.elapsed().as_secs_f64().into();
                println!("{out}");
            }
        }
        _ => return Err(usage.into()),
    }
    Ok(())
}
