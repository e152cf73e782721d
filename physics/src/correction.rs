//! The deterministic position-correction pass: centres into their box, discs apart.
//!
//! Rapier's contacts are soft, so discs may end a tick slightly inside each other or a wall;
//! this pass makes the invariants exact in f64. Pairs are visited in an order fixed by the
//! positions and indices alone, so the same input always gives the same output.

use agents::model::Vec2;

/// How far beyond touching a separated pair is placed, metres. Far below anything a robot can
/// notice, yet it lets the pass converge in a jammed pile: pairs placed exactly at contact get
/// pushed back into overlap by their neighbours' pushes. In piles of 64 driven discs 1e-5 m
/// needed up to 119 sweeps, 3e-5 m at most 43; more slack adds up through a pile into larger
/// corrections.
const SEPARATION_SLACK: f64 = 3e-5;

/// Pairwise sweeps before the pass falls back to moving discs to free spots: several times what
/// the overlaps rapier leaves need, too few to untangle a heap of coincident discs.
const MAX_SWEEPS: usize = 128;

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
        let side = |len: f64| {
            if len >= 2.0 * r {
                (r, len - r)
            } else {
                (0.5 * len, 0.5 * len)
            }
        };
        let (x0, x1) = side(w);
        let (y0, y1) = side(h);
        Self { lo: [x0, y0], hi: [x1, y1] }
    }

    /// Moves `q` into the box; NaN goes to the lower bound, infinities to the nearer bound.
    fn clamp(&self, q: &mut Vec2) -> bool {
        let before = *q;
        for (x, (lo, hi)) in q.iter_mut().zip(self.lo.into_iter().zip(self.hi)) {
            // `max` then `min` (not `clamp`) so that NaN becomes a bound instead of staying NaN.
            *x = x.max(lo).min(hi);
        }
        before != *q
    }
}

/// Clamps every centre into `bounds` and, when `radius > 0`, separates every pair closer than
/// `2 * radius`: first by pushing pairs apart along their centre lines (the least motion for the
/// slight overlaps of soft contacts), then, if a pile is left, by moving each disc that still
/// overlaps to the nearest free spot. Only an arena too crowded to hold every disc keeps an
/// overlap; centres always end inside `bounds`.
pub(crate) fn settle(pos: &mut [Vec2], radius: f64, bounds: Bounds) {
    for q in pos.iter_mut() {
        bounds.clamp(q);
    }
    if radius <= 0.0 {
        return;
    }
    let min_d = 2.0 * radius;
    // Pairs are visited along x so that each disc meets only its near neighbours; ties go to
    // the lower index, so the order is a function of the positions alone.
    let mut order: Vec<usize> = (0..pos.len()).collect();
    for sweep in 0..MAX_SWEEPS {
        order.sort_by(|&a, &b| pos[a][0].total_cmp(&pos[b][0]).then(a.cmp(&b)));
        let mut moved = false;
        for (k, &i) in order.iter().enumerate() {
            for &j in &order[k + 1..] {
                // Stale within a sweep once discs move, but a sweep that moves nothing checks
                // every close pair, and only such a sweep ends the loop.
                if pos[j][0] - pos[i][0] >= min_d {
                    break;
                }
                moved |= separate_pair(pos, i.min(j), i.max(j), min_d, bounds, sweep);
            }
        }
        if !moved {
            return;
        }
    }
    // Each relocated disc lands clear of every other, so one pass in index order leaves no
    // overlap wherever a free spot exists.
    for i in 0..pos.len() {
        if !is_free(pos, i, pos[i], min_d) {
            relocate(pos, i, min_d, bounds);
        }
    }
}

/// True when a disc of index `i` centred at `c` overlaps no other disc.
fn is_free(pos: &[Vec2], i: usize, c: Vec2, min_d: f64) -> bool {
    pos.iter().enumerate().all(|(j, q)| {
        let d = [q[0] - c[0], q[1] - c[1]];
        j == i || d[0] * d[0] + d[1] * d[1] >= min_d * min_d
    })
}

/// Moves disc `i` to the first free spot on rings of growing radius around it (a quarter
/// diameter apart), searching the whole box; leaves it where it is when the box is full.
fn relocate(pos: &mut [Vec2], i: usize, min_d: f64, bounds: Bounds) {
    let origin = pos[i];
    let step = 0.25 * min_d;
    let reach = (bounds.hi[0] - bounds.lo[0]).hypot(bounds.hi[1] - bounds.lo[1]) + min_d;
    let rings = (reach / step).ceil() as usize;
    for m in 1..=rings {
        let rho = m as f64 * step;
        let around = ((std::f64::consts::TAU * rho / step).ceil() as usize).max(6);
        let free = with_ring(around, |dirs| {
            dirs.iter().find_map(|u| {
                let mut c = [origin[0] + rho * u[0], origin[1] + rho * u[1]];
                bounds.clamp(&mut c);
                is_free(pos, i, c, min_d).then_some(c)
            })
        });
        if let Some(c) = free {
            pos[i] = c;
            return;
        }
    }
}

/// Calls `f` with the unit directions of a ring of `around` spots, `(cos a, sin a)` for
/// `a = TAU k / around`, computed once per ring size and thread: a crowded arena relocates discs
/// every tick, and the sines and cosines of its rings were half of the world's time at 200
/// robots. The same expressions as computing them in place, so the same bits.
fn with_ring<R>(around: usize, f: impl FnOnce(&[Vec2]) -> R) -> R {
    thread_local! {
        static RINGS: std::cell::RefCell<Vec<Vec<Vec2>>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    RINGS.with(|rings| {
        let mut rings = rings.borrow_mut();
        if rings.len() <= around {
            rings.resize_with(around + 1, Vec::new);
        }
        if rings[around].len() != around {
            rings[around] = (0..around)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / around as f64;
                    [a.cos(), a.sin()]
                })
                .collect();
        }
        f(&rings[around])
    })
}

/// `(cos a, sin a)` for `a = GOLDEN_ANGLE * n`, computed once per `n` and thread. Discs driven
/// into a corner are clamped onto the same point, and every sweep of the pass then asks for the
/// direction of each coincident pair: at 200 robots these sines and cosines of large angles
/// were half of the world's time. The same expression as computing it in place, so the same bits.
fn golden_direction(n: usize) -> Vec2 {
    thread_local! {
        static DIRS: std::cell::RefCell<Vec<Vec2>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    DIRS.with(|dirs| {
        let mut dirs = dirs.borrow_mut();
        while dirs.len() <= n {
            let angle = GOLDEN_ANGLE * dirs.len() as f64;
            dirs.push([angle.cos(), angle.sin()]);
        }
        dirs[n]
    })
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
            golden_direction(i * 31 + j * 7 + sweep)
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

    fn assert_valid(pos: &[Vec2], r: f64, w: f64, h: f64) {
        for (i, a) in pos.iter().enumerate() {
            assert!(a[0] >= r && a[0] <= w - r && a[1] >= r && a[1] <= h - r, "{a:?}");
            for c in &pos[i + 1..] {
                assert!(dist(*a, *c) >= 2.0 * r - 1e-9, "{a:?} {c:?}");
            }
        }
    }

    /// `relocate` as it was before the ring tables: sines and cosines computed in place.
    fn relocate_in_place(pos: &mut [Vec2], i: usize, min_d: f64, bounds: Bounds) {
        let origin = pos[i];
        let step = 0.25 * min_d;
        let reach = (bounds.hi[0] - bounds.lo[0]).hypot(bounds.hi[1] - bounds.lo[1]) + min_d;
        for m in 1..=(reach / step).ceil() as usize {
            let rho = m as f64 * step;
            let around = ((std::f64::consts::TAU * rho / step).ceil() as usize).max(6);
            for k in 0..around {
                let a = std::f64::consts::TAU * k as f64 / around as f64;
                let mut c = [origin[0] + rho * a.cos(), origin[1] + rho * a.sin()];
                bounds.clamp(&mut c);
                if is_free(pos, i, c, min_d) {
                    pos[i] = c;
                    return;
                }
            }
        }
    }

    #[test]
    fn relocating_with_ring_tables_gives_the_same_bits_as_computing_in_place() {
        // a pile in a corner: every disc of it needs rings further out
        let (r, w, h) = (0.05, 3.0, 2.0);
        let bounds = Bounds::for_discs(w, h, r);
        let mut pos: Vec<Vec2> = (0..150).map(|k| [0.06 + 0.013 * (k % 13) as f64, 0.06 + 0.011 * (k / 13) as f64]).collect();
        let mut reference = pos.clone();
        let mut farthest: f64 = 0.0;
        for i in 0..pos.len() {
            let before = pos[i];
            relocate(&mut pos, i, 2.0 * r, bounds);
            relocate_in_place(&mut reference, i, 2.0 * r, bounds);
            assert_eq!(pos[i].map(f64::to_bits), reference[i].map(f64::to_bits), "disc {i}");
            farthest = farthest.max(dist(before, pos[i]));
        }
        // rings far out, so tables of many sizes were used
        assert!(farthest > 0.3, "the farthest move was {farthest} m: the pile was not crowded");
        assert_valid(&pos, r, w, h);
    }

    #[test]
    fn golden_directions_from_the_table_are_the_bits_computed_in_place() {
        // out of order, so that the table grows in jumps and is read back below its end
        for n in [7000, 3, 0, 6999, 128, 31 * 199 + 7 * 198 + 127] {
            let angle = GOLDEN_ANGLE * n as f64;
            assert_eq!(golden_direction(n).map(f64::to_bits), [angle.cos().to_bits(), angle.sin().to_bits()], "n = {n}");
        }
    }

    #[test]
    fn sixty_four_coincident_discs_spread_from_any_start() {
        let r = 0.055;
        let b = Bounds::for_discs(3.0, 2.0, r);
        for start in [[3.0, 2.0], [1.5, 1.0], [1.5, 0.0], [0.0, 1.0]] {
            let mut pos = vec![start; 64];
            settle(&mut pos, r, b);
            assert_valid(&pos, r, 3.0, 2.0);
        }
    }

    #[test]
    fn a_slight_overlap_is_split_evenly() {
        let r = 0.05;
        let mut pos = vec![[1.0, 1.0], [1.09, 1.0]];
        settle(&mut pos, r, Bounds::for_discs(3.0, 2.0, r));
        let half = 0.5 * SEPARATION_SLACK;
        assert!((pos[0][0] - (0.995 - half)).abs() < 1e-12 && (pos[1][0] - (1.095 + half)).abs() < 1e-12, "{pos:?}");
        assert_eq!((pos[0][1], pos[1][1]), (1.0, 1.0));
    }

    #[test]
    fn a_disc_against_a_wall_is_not_pushed_through_it() {
        let r = 0.05;
        let b = Bounds::for_discs(3.0, 2.0, r);
        let mut pos = vec![[0.05, 1.0], [0.09, 1.0]];
        settle(&mut pos, r, b);
        assert_eq!(pos[0], [0.05, 1.0]);
        assert!((pos[1][0] - (0.15 + SEPARATION_SLACK)).abs() < 1e-12 && pos[1][1] == 1.0, "{:?}", pos[1]);
    }

    #[test]
    fn non_finite_centres_are_clamped_to_bounds() {
        let b = Bounds::for_discs(3.0, 2.0, 0.0);
        let mut pos = vec![[f64::NAN, f64::INFINITY], [f64::NEG_INFINITY, 1.0]];
        settle(&mut pos, 0.0, b);
        assert_eq!(pos, vec![[0.0, 2.0], [0.0, 1.0]]);
    }
}
