//! Trains in process and evaluates on the held-out stream (1000 episodes, T = 100 and 300), for
//! sweeps of the learner's settings: `cargo run --release -p agents --example train_eval -- SEED
//! [TRAIN-TOML [ARENAS]]` (ARENAS: the `[train]` table's by default), where TRAIN-TOML is the body of a `[train]` table on top of the defaults (for
//! example `n_step = 10`). Prints one JSON line: the network the learner kept (`selected`) and
//! its last online network (`last`), each at both horizons, and the validation curve.
//! `scripts/learner-table.py` runs it over seeds and variants. With `TRAIN_EVAL_SAVE=FILE` it also
//! writes the kept network to FILE.
use agents::eval::{evaluate, EvalConfig};
use agents::model::{HerdingParams, TrainParams};
use agents::policy::Greedy;
use std::time::Instant;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).ok_or("usage: train_eval SEED [TRAIN-TOML]")?.parse().map_err(|e| format!("seed: {e}"))?;
    let t: TrainParams = toml::from_str(args.get(2).map(String::as_str).unwrap_or("")).map_err(|e| e.to_string())?;
    t.validate().map_err(|e| e.to_string())?;
    let arenas: usize = args.get(3).map(|a| a.parse()).transpose().map_err(|e| format!("arenas: {e}"))?.unwrap_or(t.arenas);
    let h = HerdingParams::default();
    let started = Instant::now();
    let learner = agents::learn::train_in_process(&h, &t, seed, arenas, |_| {});
    let train_s = started.elapsed().as_secs_f64();
    let mut out = serde_json::json!({ "seed": seed, "arenas": arenas, "train_s": train_s, "best": learner.best_validation() });
    let last = agents::nets::QModel { net: learner.net(), ..learner.model() };
    for (name, model) in [("selected", learner.model()), ("last", last)] {
        for horizon in [100, 300] {
            let mut g = Greedy::new(model.clone(), h.clone(), "q")?;
            let r = evaluate(&h, &mut g, &EvalConfig { episodes: 1000, horizon, seed: 0 });
            out[format!("{name}_T{horizon}")] = serde_json::to_value(&r).map_err(|e| e.to_string())?;
        }
    }
    if let Ok(path) = std::env::var("TRAIN_EVAL_SAVE") {
        learner.model().save(std::path::Path::new(&path)).map_err(|e| e.to_string())?;
    }
    let curve: Vec<(u64, f64, f64)> = learner.validations().iter().map(|v| (v.episodes, v.success, v.success_long)).collect();
    out["curve"] = serde_json::to_value(curve).map_err(|e| e.to_string())?;
    println!("{out}");
    Ok(())
}
