//! Does the network herd better when it looks ahead with the known model (`policy::Lookahead`)?
//! At each tick every sequence of DEPTH macro-steps of HOLD ticks (8^DEPTH of them) is played in
//! the ideal model and valued as the n-step backup the learner is trained on: the discounted sum
//! of the shaped rewards along it (the scenario's `[train]`) plus discount^n times the network's
//! largest value at its end; the first heading of the best is taken. With DEPTH 0 it is the
//! network's greedy policy. Measured on the held-out starts, in the ideal model, at fixed
//! anchors of a scenario with an anchor per episode:
//!
//!     lookahead SCENARIO.toml Q.json EPISODES HORIZON DEPTH HOLD MODE X,Y [X,Y ...]
//!
//! MODE `plain` values each first heading by its lookahead alone; `gpi` by the larger of that
//! and the network's own value of the heading (generalised policy improvement, Barreto et al.
//! 2017: both estimate the value of a policy that starts with that heading, holding it or
//! following the network, and acting on the larger is at least as good as either). `MODE:M`
//! keeps the network's own heading unless the best is valued more than M above it (the max
//! over the network's values at the sequences' ends is biased upwards).
//!
//! prints one JSON line per anchor: success@HORIZON of the greedy network and of the lookahead,
//! the episodes where they differ and the seconds per decision. A measurement, not a policy of
//! the runtime.
use agents::eval::eval_start;
use agents::model::{self, HerdingParams, TrainParams};
use agents::nets::QModel;
use agents::policy::Lookahead;

mod common;

fn success(look: &Lookahead, model: &QModel, p: &HerdingParams, t: &TrainParams, episodes: u64, horizon: usize) -> (Vec<bool>, f64) {
    let t0 = std::time::Instant::now();
    // the network's input as the Q-file's sorting says
    let t = TrainParams { sort_followers: model.sort_followers, ..t.clone() };
    let mut buf = vec![];
    let out = (0..episodes)
        .map(|e| {
            let mut s = eval_start(p, 0, e);
            for _ in 0..horizon {
                let k = look.heading(&model.net, &s, p, &t, &mut buf);
                s = model::step(&s, &[k], p);
            }
            model::herded_fraction(&s.followers, p) == 1.0
        })
        .collect();
    (out, t0.elapsed().as_secs_f64() / (episodes as f64 * horizon as f64))
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 8 {
        return Err("usage: lookahead SCENARIO.toml Q.json EPISODES HORIZON DEPTH HOLD plain|gpi[:MARGIN] X,Y [X,Y ...]".into());
    }
    let (base, t) = common::scenario(&args[0], "")?;
    if base.leaders != 1 {
        return Err(format!("{}: {} leaders; the lookahead plays one (herding.leaders = 1)", args[0], base.leaders));
    }
    let model = QModel::load(std::path::Path::new(&args[1])).map_err(|e| format!("{}: {e}", args[1]))?;
    let episodes: u64 = common::number("EPISODES", &args[2], 1)?;
    let horizon: usize = common::number("HORIZON", &args[3], 1)?;
    let depth: usize = common::number("DEPTH", &args[4], 0)?;
    let hold: usize = common::number("HOLD", &args[5], 1)?;
    let (mode, margin) = args[6].split_once(':').unwrap_or((&args[6], "0"));
    let margin: f64 =
        margin.parse().ok().filter(|m: &f64| m.is_finite()).ok_or(format!("MODE {}: the margin after `:` is a number", args[6]))?;
    let gpi = match mode {
        "plain" => false,
        "gpi" => true,
        m => return Err(format!("MODE {m}: plain (each heading valued by its lookahead) or gpi (the larger of that and the network's value), each with an optional :MARGIN")),
    };
    if depth > 4 {
        return Err(format!("DEPTH {depth}: at most 4 (8^DEPTH sequences a decision)"));
    }
    for xy in &args[7..] {
        let [x, y] = common::anchor(xy, &base)?;
        let mut p = base.clone();
        p.fix_anchor([x, y]);
        model.check_layout(&p)?;
        let look = Lookahead { hold, depth, gpi, margin };
        let (greedy, s0) = success(&Lookahead { depth: 0, ..look }, &model, &p, &t, episodes, horizon);
        let (ahead, s1) = success(&look, &model, &p, &t, episodes, horizon);
        println!(
            "{{\"anchor\":[{x},{y}],\"episodes\":{episodes},\"horizon\":{horizon},\"depth\":{depth},\"hold\":{hold},\"gpi\":{gpi},\"margin\":{margin},{},\"s_per_decision\":{s1:.2e},\"greedy_s_per_decision\":{s0:.2e}}}",
            common::versus("greedy", &greedy, "lookahead", &ahead),
        );
    }
    Ok(())
}
