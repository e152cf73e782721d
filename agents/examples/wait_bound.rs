//! Does a leader allowed to wait herd better? The search bound with and without a ninth
//! macro-step that stands still (`SearchBound::wait`), on the same held-out starts in the ideal
//! model, at fixed anchors of a scenario with an anchor per episode:
//!
//!     wait_bound SCENARIO.toml EPISODES HORIZON X,Y [X,Y ...]
//!
//! prints one JSON line per anchor: success@HORIZON of both, the episodes where they differ and
//! the waits taken. Neither is a policy a world can play: the ninth move exists only here.
use agents::eval::eval_start;
use agents::model::{self, HerdingParams};
use agents::policy::{step_move, SearchBound, WAIT};

mod common;

fn success(p: &HerdingParams, episodes: u64, horizon: usize, wait: bool) -> (Vec<bool>, usize) {
    let (mut out, mut waits) = (vec![], 0);
    for e in 0..episodes {
        let mut s = eval_start(p, 0, e);
        let mut bound = SearchBound::new(p.clone());
        bound.wait = wait;
        for _ in 0..horizon {
            let k = bound.next_move(&s, 0);
            waits += usize::from(k == WAIT);
            s = step_move(&s, k, p);
        }
        out.push(model::herded_fraction(&s.followers, p) == 1.0);
    }
    (out, waits)
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        return Err("usage: wait_bound SCENARIO.toml EPISODES HORIZON X,Y [X,Y ...]".into());
    }
    let (base, _) = common::scenario(&args[0], "")?;
    if base.leaders != 1 {
        return Err(format!("{}: {} leaders; the bound searches one (herding.leaders = 1)", args[0], base.leaders));
    }
    let episodes: u64 = common::number("EPISODES", &args[1], 1)?;
    let horizon: usize = common::number("HORIZON", &args[2], 1)?;
    for xy in &args[3..] {
        let [x, y] = common::anchor(xy, &base)?;
        let mut p = base.clone();
        p.fix_anchor([x, y]);
        let (without, _) = success(&p, episodes, horizon, false);
        let (with, waits) = success(&p, episodes, horizon, true);
        println!(
            "{{\"anchor\":[{x},{y}],\"episodes\":{episodes},\"horizon\":{horizon},{},\"wait_share\":{}}}",
            common::versus("search", &without, "search_wait", &with),
            waits as f64 / (episodes as f64 * horizon as f64)
        );
    }
    Ok(())
}
