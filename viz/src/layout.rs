//! Where each arena is drawn in the viewer's one 2D view: the arenas on a grid whose pitch holds
//! everything drawn of an arena, so that no arena's drawings run into another's. A leader at a
//! wall has its delta-disk (the circle of radius delta around it) reach delta past that wall,
//! so each cell is the arena widened by [`reach`] on every side (the largest of delta, the
//! headings' length u_l dt and the robots' radius, plus the widest line), and the cells are a
//! tenth of the arena's larger side apart. All of it follows from the scenario's parameters.

use agents::model::HerdingParams;

/// Wider than the radius of any line the recorder draws (the walls' 12 mm).
const LINE_MARGIN: f64 = 0.02;
/// The space between two cells, as a share of the arena's larger side.
const GAP_SHARE: f64 = 0.1;

/// How far an arena's drawings reach past its walls, metres: the largest of delta (a leader's
/// delta-disk), u_l dt (its candidate headings) and the robots' radius (a disc at a wall), and
/// the widest line on top.
pub fn reach(p: &HerdingParams) -> f64 {
    p.delta.max(p.leader_speed * p.dt).max(p.robot_radius) + LINE_MARGIN
}

/// A box of the view: its least and its greatest corner.
pub type Bounds = ([f64; 2], [f64; 2]);

/// The arenas' grid: `columns` cells a row (the square root of the arenas, rounded up), rows
/// downwards in the view; arena `a` in row `a / columns`, column `a % columns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// Cells a row.
    pub columns: usize,
    /// From one cell to the next, metres: along x and along y.
    pub pitch: [f64; 2],
    /// How far the arena's drawings reach past its walls ([`reach`]).
    pub reach: f64,
    /// The arena's size, metres.
    size: [f64; 2],
}

impl Layout {
    /// The layout of `arenas` arenas of `p`.
    pub fn new(p: &HerdingParams, arenas: usize) -> Self {
        let columns = (1..=arenas.max(1)).find(|c| c * c >= arenas).unwrap_or(1);
        let reach = reach(p);
        let gap = GAP_SHARE * p.width.max(p.height);
        let pitch = [p.width + 2.0 * reach + gap, p.height + 2.0 * reach + gap];
        Self { columns, pitch, reach, size: [p.width, p.height] }
    }

    /// The translation of arena `a`'s frame in the view (the frame is flipped: y up in the
    /// arena, y down in rerun's 2D views), as its `Transform3D` takes it; the arena's corner
    /// (0, H) lands `reach` inside its cell's least corner.
    pub fn translation(&self, a: usize) -> [f64; 2] {
        let (row, col) = (a / self.columns, a % self.columns);
        [col as f64 * self.pitch[0] + self.reach, row as f64 * self.pitch[1] + self.reach + self.size[1]]
    }

    /// Arena `a`'s point `q` in the view: what its `Transform3D` (translation, scale (1, -1))
    /// makes of it.
    pub fn to_view(&self, a: usize, q: [f64; 2]) -> [f64; 2] {
        let t = self.translation(a);
        [t[0] + q[0], t[1] - q[1]]
    }

    /// Arena `a`'s cell in the view: its walls widened by `reach` on every side.
    pub fn cell(&self, a: usize) -> Bounds {
        let lo = self.to_view(a, [0.0, self.size[1]]);
        let hi = self.to_view(a, [self.size[0], 0.0]);
        ([lo[0] - self.reach, lo[1] - self.reach], [hi[0] + self.reach, hi[1] + self.reach])
    }
}

/// The bounds of `points`; None without any.
pub fn bounds_of(points: impl IntoIterator<Item = [f64; 2]>) -> Option<Bounds> {
    points.into_iter().fold(None, |b, q| {
        let (lo, hi) = b.unwrap_or((q, q));
        Some(([lo[0].min(q[0]), lo[1].min(q[1])], [hi[0].max(q[0]), hi[1].max(q[1])]))
    })
}

/// True when `b` lies inside `outer` (edges included).
pub fn inside(b: Bounds, outer: Bounds) -> bool {
    (0..2).all(|k| b.0[k] >= outer.0[k] && b.1[k] <= outer.1[k])
}

/// The first two boxes of `boxes` that overlap (touching edges included), by index.
pub fn first_overlap(boxes: &[Bounds]) -> Option<(usize, usize)> {
    let meet = |x: &Bounds, y: &Bounds| (0..2).all(|k| x.0[k] <= y.1[k] && y.0[k] <= x.1[k]);
    (0..boxes.len()).flat_map(|i| (i + 1..boxes.len()).map(move |j| (i, j))).find(|&(i, j)| meet(&boxes[i], &boxes[j]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pitch_is_the_arena_and_its_reach_on_both_sides() {
        let p = HerdingParams::default();
        let l = Layout::new(&p, 2);
        // delta 1.5 m around a leader at a wall, the widest line, a tenth of 3 m between the cells
        assert!((l.reach - 1.52).abs() < 1e-12, "{}", l.reach);
        assert!((l.pitch[0] - (3.0 + 3.04 + 0.3)).abs() < 1e-12 && (l.pitch[1] - (2.0 + 3.04 + 0.3)).abs() < 1e-12, "{:?}", l.pitch);
        // the headings' length u_l dt counts when it is the longer
        let fast = HerdingParams { leader_speed: 2.0, dt: 1.0, delta: 0.5, ..p.clone() };
        assert!((reach(&fast) - 2.02).abs() < 1e-12);
        // arena 0's corner (0, H) is `reach` inside the cell's corner; y runs downwards
        let near = |q: [f64; 2], want: [f64; 2]| (q[0] - want[0]).abs() < 1e-12 && (q[1] - want[1]).abs() < 1e-12;
        assert!(near(l.to_view(0, [0.0, 2.0]), [l.reach, l.reach]));
        assert!(near(l.to_view(0, [0.0, 0.0]), [l.reach, l.reach + 2.0]));
        assert!(near(l.to_view(1, [3.0, 2.0]), [l.reach + l.pitch[0] + 3.0, l.reach]));
        assert!(near(l.cell(1).0, [l.pitch[0], 0.0]) && near(l.cell(1).1, [2.0 * l.pitch[0] - 0.3, 2.0 + 2.0 * l.reach]));
    }

    #[test]
    fn the_grid_is_about_square() {
        let p = HerdingParams::default();
        let cols: Vec<usize> = [1, 2, 3, 4, 5, 9, 10, 64].iter().map(|&b| Layout::new(&p, b).columns).collect();
        assert_eq!(cols, [1, 2, 2, 2, 3, 3, 4, 8]);
        let l = Layout::new(&p, 5);
        let t = l.translation(4);
        assert_eq!(t, [l.pitch[0] + l.reach, l.pitch[1] + l.reach + 2.0]);
        assert_eq!(Layout::new(&p, 0).columns, 1);
    }

    #[test]
    fn cells_do_not_overlap() {
        let p = HerdingParams::default();
        for b in 1..=10 {
            let l = Layout::new(&p, b);
            let cells: Vec<Bounds> = (0..b).map(|a| l.cell(a)).collect();
            assert_eq!(first_overlap(&cells), None, "{b} arenas");
        }
        assert_eq!(first_overlap(&[([0.0, 0.0], [1.0, 1.0]), ([2.0, 0.0], [3.0, 1.0]), ([0.5, 0.5], [0.6, 2.0])]), Some((0, 2)));
        assert_eq!(first_overlap(&[([0.0, 0.0], [1.0, 1.0]), ([1.0, 0.0], [2.0, 1.0])]), Some((0, 1)), "touching");
    }

    #[test]
    fn bounds_of_points() {
        assert_eq!(bounds_of([[1.0, 2.0], [-1.0, 5.0], [0.0, 3.0]]), Some(([-1.0, 2.0], [1.0, 5.0])));
        assert_eq!(bounds_of([]), None);
        assert!(inside(([0.0, 0.0], [1.0, 1.0]), ([0.0, -1.0], [1.0, 1.0])));
        assert!(!inside(([0.0, 0.0], [1.1, 1.0]), ([0.0, -1.0], [1.0, 1.0])));
    }
}
