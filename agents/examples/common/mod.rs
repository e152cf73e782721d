//! What the measurement examples share: a scenario file's `[herding]` and `[train]` tables, a
//! whole-number argument, an anchor given as `X,Y`, and two policies' successes on the same episodes compared. Each
//! example uses part of it.
#![allow(dead_code)]

use agents::eval::wilson;
use agents::model::{HerdingParams, TrainParams, Vec2};

/// The `[herding]` and `[train]` tables of the scenario file at `path` (the rest is ignored),
/// `[train]` extended by the TOML text `extra`; both checked.
pub fn scenario(path: &str, extra: &str) -> Result<(HerdingParams, TrainParams), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let v: toml::Table = toml::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
    let table = |name: &str| v.get(name).cloned().unwrap_or(toml::Value::Table(toml::Table::new()));
    let h: HerdingParams = table("herding").try_into().map_err(|e| format!("{path} [herding]: {e}"))?;
    let mut train = match table("train") {
        toml::Value::Table(t) => t,
        _ => return Err(format!("{path}: [train] is not a table")),
    };
    let more: toml::Table = toml::from_str(extra).map_err(|e| format!("train options: {e}"))?;
    train.extend(more);
    let t: TrainParams = toml::Value::Table(train).try_into().map_err(|e| format!("{path} [train]: {e}"))?;
    h.validate().map_err(|e| format!("{path}: {e}"))?;
    t.validate().map_err(|e| format!("{path}: {e}"))?;
    Ok((h, t))
}

/// The whole number `v` of the argument `what`, refused below `min`.
pub fn number<T: std::str::FromStr + PartialOrd + std::fmt::Display>(what: &str, v: &str, min: T) -> Result<T, String> {
    v.parse::<T>().ok().filter(|n| *n >= min).ok_or(format!("{what} {v}: a whole number >= {min}"))
}

/// The anchor `X,Y`, refused outside the arena of `h`.
pub fn anchor(xy: &str, h: &HerdingParams) -> Result<Vec2, String> {
    let a: Vec<f64> = xy.split(',').map(|c| c.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| format!("anchor {xy}: X,Y"))?;
    let [x, y] = a[..] else { return Err(format!("anchor {xy}: X,Y")) };
    if !(0.0..=h.width).contains(&x) || !(0.0..=h.height).contains(&y) {
        return Err(format!("anchor {xy}: outside the arena"));
    }
    Ok([x, y])
}

/// JSON fields comparing two policies on the same episodes: each one's success rate with its
/// 95 % Wilson interval (`A`, `A_low`, `A_high`, then `B`'s), and the episodes `B` herds that
/// `A` does not (`gained`) and the other way round (`lost`).
pub fn versus(a: &str, base: &[bool], b: &str, other: &[bool]) -> String {
    let n = base.len();
    let rate = |v: &[bool]| v.iter().filter(|&&x| x).count();
    let (k0, k1) = (rate(base), rate(other));
    let (lo0, hi0) = wilson(k0, n);
    let (lo1, hi1) = wilson(k1, n);
    let gained = other.iter().zip(base).filter(|(o, b)| **o && !**b).count();
    let lost = other.iter().zip(base).filter(|(o, b)| !**o && **b).count();
    format!(
        "\"{a}\":{},\"{a}_low\":{lo0},\"{a}_high\":{hi0},\"{b}\":{},\"{b}_low\":{lo1},\"{b}_high\":{hi1},\"gained\":{gained},\"lost\":{lost}",
        k0 as f64 / n as f64,
        k1 as f64 / n as f64
    )
}
