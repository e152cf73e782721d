//! Helpers shared by the integration tests.
#![allow(dead_code)]

use agents::model::{ArenaState, HerdingParams, Vec2};

/// Every position of `s`, leaders first.
pub fn all(s: &ArenaState) -> Vec<Vec2> {
    s.leaders.iter().chain(&s.followers).copied().collect()
}

pub fn dist(a: Vec2, b: Vec2) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The largest coordinate difference between two states of the same shape.
pub fn max_diff(a: &ArenaState, b: &ArenaState) -> f64 {
    all(a).iter().zip(all(b)).flat_map(|(x, y)| [(x[0] - y[0]).abs(), (x[1] - y[1]).abs()]).fold(0.0, f64::max)
}

/// Panics unless no two discs overlap and every centre lies in `[r, W-r] x [r, H-r]`.
pub fn assert_valid_discs(s: &ArenaState, p: &HerdingParams, what: &str) {
    let r = p.robot_radius;
    let q = all(s);
    for (i, a) in q.iter().enumerate() {
        assert!(a[0].is_finite() && a[1].is_finite(), "{what}: robot {i} at {a:?}");
        assert!(a[0] >= r && a[0] <= p.width - r && a[1] >= r && a[1] <= p.height - r, "{what}: robot {i} outside at {a:?}");
        for (j, b) in q.iter().enumerate().skip(i + 1) {
            let d = dist(*a, *b);
            assert!(d >= 2.0 * r - 1e-9, "{what}: robots {i} and {j} overlap: distance {d} at {a:?} {b:?}");
        }
    }
}
