//! The deterministic position-correction pass: centres into their box, discs apart.
//!
//! Rapier's contacts are soft, so discs may end a tick slightly inside each other or a wall;
//! this pass makes the invariants exact in f64, visiting pairs in index order so that the same
//! input always gives the same output.

use agents::model::Vec2;

/// How far beyond touching a separated pair is placed, metres: keeps the next check's rounding
/// on the safe side without moving anything measurably.
const SEPARATION_SLACK: f64 = 1e-10;

/// Sweeps over all pairs before giving up on an arena too crowded to hold every disc.
const MAX_SWEEPS: usize = 256;

/// The golden angle, radians: spreads the fallback directions of coincident centres.
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;

/// The box every centre must lie in: `[lo[0], hi[0]] x [lo[1], hi[1]]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bounds {
    pub lo: Vec2,
    pub hi: Vec2,
}

impl Bounds {
    /// The box of disc centres of radius `r` in `[0, w] x [0, h]`; a side too short for the disc
    /// collapses to its midpoint.
    pub fn for_discs(w: f64, h: f64, r: f64) -> Self {
        let side = |len: f64| if len >= 2.0 * r { (r, len - r) } else { (0.5 * len, 0.5 * len) };
        let (x0, x1) = side(w);
        let (y0, y1) = side(h);
        Self { lo: [x0, y0], hi: [x1, y1] }
    }

    /// Moves `q` into the box; NaN goes to the lower bound, infinities to the nearer bound.
    fn clamp(&self, q: &mut Vec2) -> bool {
        let before = *q;
        for a in 0..2 {
            // `max` then `min` (not `clamp`) so that NaN becomes a bound instead of staying NaN.
            q[a] = q[a].max(self.lo[a]).min(self.hi[a]);
        }
        before != *q
    }
}

/// Clamps every centre into `bounds` and, when `radius > 0`, separates every pair closer than
/// `2 * radius`. Stops early when nothing overlaps; an arena too crowded for its discs keeps
/// the best configuration found after [`MAX_SWEEPS`] sweeps (centres always inside `bounds`).
pub(crate) fn settle(pos: &mut [Vec2], radius: f64, bounds: Bounds) {
    for q in pos.iter_mut() {
        bounds.clamp(q);
    }
    if radius <= 0.0 {
        return;
    }
    for sweep in 0..MAX_SWEEPS {
        let mut moved = false;
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                moved |= separate_pair(pos, i, j, 2.0 * radius, bounds, sweep);
            }
        }
        if !moved {
            return;
        }
    }
}

/// Pushes discs `i` and `j` apart along their centre line to distance `min_d` (plus slack),
/// half each; when a wall stops one of them, the other takes the rest of the push.
fn separate_pair(pos: &mut [Vec2], i: usize, j: usize, min_d: f64, bounds: Bounds, sweep: usize) -> bool {
    let mut moved = false;
    let (mut i_stuck, mut j_stuck) = (false, false);
    for attempt in 0..2 {
        let d = [pos[j][0] - pos[i][0], pos[j][1] - pos[i][1]];
        let dist2 = d[0] * d[0] + d[1] * d[1];
        if dist2 >= min_d * min_d {
            break;
        }
        moved = true;
        let dist = dist2.sqrt();
        let u = if dist > 1e-12 {
            [d[0] / dist, d[1] / dist]
        } else {
            // Coincident centres have no line between them: pick a direction from the indices.
            let angle = GOLDEN_ANGLE * (i * 31 + j * 7 + sweep) as f64;
            [angle.cos(), angle.sin()]
        };
        let deficit = min_d + SEPARATION_SLACK - dist;
        let (share_i, share_j) = match (attempt, i_stuck, j_stuck) {
            (1, true, false) => (0.0, deficit),
            (1, false, true) => (deficit, 0.0),
            _ => (0.5 * deficit, 0.5 * deficit),
        };
        pos[i] = [pos[i][0] - u[0] * share_i, pos[i][1] - u[1] * share_i];
        pos[j] = [pos[j][0] + u[0] * share_j, pos[j][1] + u[1] * share_j];
        i_stuck = bounds.clamp(&mut pos[i]);
        j_stuck = bounds.clamp(&mut pos[j]);
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dist(a: Vec2, b: Vec2) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    #[test]
    fn coincident_discs_in_a_corner_end_apart_and_inside() {
        let r = 0.055;
        let b = Bounds::for_discs(3.0, 2.0, r);
        let mut pos = vec![[0.0, 0.0]; 12];
        settle(&mut pos, r, b);
        for (i, a) in pos.iter().enumerate() {
            assert!(a[0] >= r && a[0] <= 3.0 - r && a[1] >= r && a[1] <= 2.0 - r, "{a:?}");
            for c in &pos[i + 1..] {
                assert!(dist(*a, *c) >= 2.0 * r - 1e-9, "{a:?} {c:?}");
            }
        }
    }

    #[test]
    fn a_disc_against_a_wall_is_not_pushed_through_it() {
        let r = 0.05;
        let b = Bounds::for_discs(3.0, 2.0, r);
        let mut pos = vec![[0.05, 1.0], [0.09, 1.0]];
        settle(&mut pos, r, b);
        assert_eq!(pos[0], [0.05, 1.0]);
        assert!((pos[1][0] - 0.15).abs() < 1e-9 && pos[1][1] == 1.0, "{:?}", pos[1]);
    }

    #[test]
    fn non_finite_centres_are_clamped_to_bounds() {
        let b = Bounds::for_discs(3.0, 2.0, 0.0);
        let mut pos = vec![[f64::NAN, f64::INFINITY], [f64::NEG_INFINITY, 1.0]];
        settle(&mut pos, 0.0, b);
        assert_eq!(pos, vec![[0.0, 2.0], [0.0, 1.0]]);
    }
}
