//! Does a leader allowed to wait herd better? The search bound with and without a ninth
//! macro-step that stands still (`SearchBound::wait`), on the same held-out starts in the ideal
//! model, at fixed anchors of a scenario with an anchor per episode:
//!
//!     wait_bound SCENARIO.toml EPISODES HORIZON X,Y [X,Y ...]
//!
//! prints one JSON line per anchor: success@HORIZON of both, the episodes where they differ and
//! the waits taken. Neither is a policy a world can play: the ninth move exists only here.
use agents::eval::{eval_start, wilson};
use agents::model::{self, HerdingParams};
use agents::policy::{step_move, SearchBound, WAIT};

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
    let text = std::fs::read_to_string(&args[0]).map_err(|e| format!("{}: {e}", args[0]))?;
    let v: toml::Table = toml::from_str(&text).map_err(|e| format!("{}: {e}", args[0]))?;
    let herding = v.get("herding").cloned().unwrap_or(toml::Value::Table(toml::Table::new()));
    let base: HerdingParams = herding.try_into().map_err(|e| format!("{} [herding]: {e}", args[0]))?;
    base.validate().map_err(|e| format!("{}: {e}", args[0]))?;
    if base.leaders != 1 {
        return Err(format!("{}: {} leaders; the bound searches one (herding.leaders = 1)", args[0], base.leaders));
    }
    let episodes: u64 = args[1].parse().ok().filter(|&n| n > 0).ok_or(format!("EPISODES {}: a number >= 1", args[1]))?;
    let horizon: usize = args[2].parse().ok().filter(|&n| n > 0).ok_or(format!("HORIZON {}: a number >= 1", args[2]))?;
    for xy in &args[3..] {
        let a: Vec<f64> =
            xy.split(',').map(|c| c.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| format!("anchor {xy}: X,Y"))?;
        let [x, y] = a[..] else { return Err(format!("anchor {xy}: X,Y")) };
        if !(0.0..=base.width).contains(&x) || !(0.0..=base.height).contains(&y) {
            return Err(format!("anchor {xy}: outside the arena"));
        }
        let mut p = base.clone();
        p.fix_anchor([x, y]);
        let (without, _) = success(&p, episodes, horizon, false);
        let (with, waits) = success(&p, episodes, horizon, true);
        let rate = |v: &[bool]| v.iter().filter(|&&b| b).count();
        let (k0, k1) = (rate(&without), rate(&with));
        let (lo0, hi0) = wilson(k0, episodes as usize);
        let (lo1, hi1) = wilson(k1, episodes as usize);
        let gained = with.iter().zip(&without).filter(|(w, o)| **w && !**o).count();
        let lost = with.iter().zip(&without).filter(|(w, o)| !**w && **o).count();
        println!(
            "{{\"anchor\":[{x},{y}],\"episodes\":{episodes},\"horizon\":{horizon},\"search\":{},\"search_low\":{lo0},\"search_high\":{hi0},\"search_wait\":{},\"search_wait_low\":{lo1},\"search_wait_high\":{hi1},\"gained\":{gained},\"lost\":{lost},\"wait_share\":{}}}",
            k0 as f64 / episodes as f64,
            k1 as f64 / episodes as f64,
            waits as f64 / (episodes as f64 * horizon as f64)
        );
    }
    Ok(())
}
