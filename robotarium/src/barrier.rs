//! Single-integrator barrier certificates with a rectangular boundary, as the Robotarium's
//! `create_single_integrator_barrier_certificate_with_boundary` states them: the velocities
//! closest to the wanted ones (least squares) such that every pair of points keeps
//! `h_ij = |x_i - x_j|^2 - r_s^2` from falling faster than `gain h_ij^3`, and every point keeps
//! its distance to each wall (less r_s / 2) from falling faster than `0.4 gain d^3`. The QP is
//! solved by `clarabel`, in one of two ways ([`Precision`]):
//!
//! - [`Precision::Rps`], the default: as `rps` solves it on the testbed. `rps` hands the whole
//!   QP to cvxopt every iteration and stops its interior-point method at a relative gap of
//!   1e-2. That answer is not the QP's optimum: it sits inside every constraint, so a robot near
//!   a wall or a neighbour is pushed gently away from it (up to 2 mm/s for a still follower in a
//!   packed corner while the leader drives). Here clarabel solves the whole QP every iteration
//!   and stops at the same gap, 1e-2 of the objective's size.
//! - [`Precision::Exact`]: the QP's optimum to clarabel's default tolerances (1e-8); when the
//!   wanted velocities already satisfy every constraint they are the answer and no solve runs.
//!
//! ```
//! use robotarium::barrier::{Barrier, Boundary};
//! let b = Barrier::robotarium(Boundary { x_min: -1.5, x_max: 1.5, y_min: -1.0, y_max: 1.0 });
//! // two robots 0.2 m apart driving into each other slow down
//! let x = [[0.0, 0.0], [0.2, 0.0]];
//! let u = b.filter(&[[0.1, 0.0], [-0.1, 0.0]], &x).unwrap();
//! assert!(u.velocities[0][0] < 0.1 && u.solved);
//! // far apart, nothing changes (to the loose solve's tolerance)
//! let x = [[-1.0, 0.0], [1.0, 0.0]];
//! let u = b.filter(&[[0.1, 0.0], [-0.1, 0.0]], &x).unwrap();
//! assert!((u.velocities[0][0] - 0.1).abs() < 1e-3 && (u.velocities[1][0] + 0.1).abs() < 1e-3);
//! ```

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use std::fmt;

/// The walls the points must stay within (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Boundary {
    /// The left wall.
    pub x_min: f64,
    /// The right wall.
    pub x_max: f64,
    /// The bottom wall.
    pub y_min: f64,
    /// The top wall.
    pub y_max: f64,
}

/// The certificate's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    /// How fast a pair or a wall may be approached (larger: later, harder braking).
    pub gain: f64,
    /// How far apart the points stay (m).
    pub safety_radius: f64,
    /// Wanted velocities above this magnitude are scaled down to it first (m/s).
    pub magnitude_limit: f64,
    /// The walls.
    pub boundary: Boundary,
    /// How the QP is solved.
    pub precision: Precision,
}

/// How the certificate's QP is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// As `rps` solves it: the whole QP every iteration, the interior-point method stopped where
    /// cvxopt stops it under `rps`'s options (a duality gap of at most 1e-2 of the objective's
    /// size |u|^2 or 1e-7, whichever is larger; feasibility 1e-2; at most 50 iterations). Its
    /// answer is what the solver holds when it stops, as `rps` takes it.
    #[default]
    Rps,
    /// The QP's optimum to clarabel's default tolerances (1e-8), solved only when the wanted
    /// velocities break a constraint, over the constraints that can bind.
    Exact,
}

/// The tolerances cvxopt runs with in `rps` (`rps/utilities/barrier_certificates.py`): a
/// relative gap of 1e-2, an absolute gap of 1e-7 (cvxopt's default), feasibility 1e-2, 50
/// iterations.
const RPS_RELATIVE_GAP: f64 = 1e-2;
const RPS_ABSOLUTE_GAP: f64 = 1e-7;
const RPS_FEASIBILITY: f64 = 1e-2;
const RPS_ITERATIONS: u32 = 50;

/// The certificate's answer for one iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct Filtered {
    /// One velocity per point.
    pub velocities: Vec<[f64; 2]>,
    /// True when the QP was solved (false: the wanted velocities satisfied every constraint).
    pub solved: bool,
}

/// Why the QP gave no answer.
#[derive(Debug, Clone, PartialEq)]
pub enum BarrierError {
    /// The solver could not be set up (its message).
    Setup(String),
    /// The solver stopped without a solution (its status).
    Unsolved(String),
    /// A position or a wanted velocity is NaN or infinite.
    NonFinite,
}

impl fmt::Display for BarrierError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Setup(e) => write!(f, "barrier certificate: the QP could not be set up: {e}"),
            Self::Unsolved(s) => write!(f, "barrier certificate: the QP was not solved ({s})"),
            Self::NonFinite => write!(f, "barrier certificate: a position or velocity is not finite"),
        }
    }
}

impl std::error::Error for BarrierError {}

impl Barrier {
    /// The Robotarium's defaults (gain 100, safety radius 0.17 m, magnitude limit 0.2 m/s)
    /// inside `boundary`, solved as `rps` solves it.
    pub fn robotarium(boundary: Boundary) -> Self {
        Self { gain: 100.0, safety_radius: 0.17, magnitude_limit: 0.2, boundary, precision: Precision::Rps }
    }

    /// The constraints `A u <= b` at the points `x`: one row per pair, then four per point
    /// (top, bottom, right, left wall), as `(row, [(column, value)], b)`.
    fn constraints(&self, x: &[[f64; 2]]) -> Vec<(Vec<(usize, f64)>, f64)> {
        let n = x.len();
        let (g, r) = (self.gain, self.safety_radius);
        let mut rows = Vec::with_capacity(n * (n - 1) / 2 + 4 * n);
        for i in 0..n {
            for j in i + 1..n {
                let e = [x[i][0] - x[j][0], x[i][1] - x[j][1]];
                let h = e[0] * e[0] + e[1] * e[1] - r * r;
                let coeffs = vec![(2 * i, -2.0 * e[0]), (2 * i + 1, -2.0 * e[1]), (2 * j, 2.0 * e[0]), (2 * j + 1, 2.0 * e[1])];
                rows.push((coeffs, g * h.powi(3)));
            }
        }
        let bd = self.boundary;
        let wall = |d: f64| 0.4 * g * d.powi(3);
        for (k, p) in x.iter().enumerate() {
            rows.push((vec![(2 * k + 1, 1.0)], wall(bd.y_max - r / 2.0 - p[1])));
            rows.push((vec![(2 * k + 1, -1.0)], wall(-bd.y_min - r / 2.0 + p[1])));
            rows.push((vec![(2 * k, 1.0)], wall(bd.x_max - r / 2.0 - p[0])));
            rows.push((vec![(2 * k, -1.0)], wall(-bd.x_min - r / 2.0 + p[0])));
        }
        rows
    }

    /// The velocities closest to `wanted` that keep the points at `x` apart and inside.
    pub fn filter(&self, wanted: &[[f64; 2]], x: &[[f64; 2]]) -> Result<Filtered, BarrierError> {
        self.filter_with(wanted, x, false)
    }

    /// [`Barrier::filter`]; with `always_solve` an exact certificate solves the QP even when the
    /// wanted velocities satisfy every constraint (for tests of the solver itself). A
    /// certificate of [`Precision::Rps`] always solves it.
    pub fn filter_with(&self, wanted: &[[f64; 2]], x: &[[f64; 2]], always_solve: bool) -> Result<Filtered, BarrierError> {
        assert_eq!(wanted.len(), x.len(), "one wanted velocity per point");
        if wanted.iter().chain(x).flatten().any(|v| !v.is_finite()) {
            return Err(BarrierError::NonFinite);
        }
        let n = x.len();
        // wanted velocities above the magnitude limit are scaled to it, as rps does before its QP
        let u: Vec<[f64; 2]> = wanted
            .iter()
            .map(|&v| {
                let m = (v[0] * v[0] + v[1] * v[1]).sqrt();
                if m > self.magnitude_limit {
                    [v[0] * self.magnitude_limit / m, v[1] * self.magnitude_limit / m]
                } else {
                    v
                }
            })
            .collect();
        let rows = self.constraints(x);
        if self.precision == Precision::Rps {
            let all: Vec<usize> = (0..n).collect();
            let uu: f64 = u.iter().flatten().map(|v| v * v).sum();
            let tol = Tolerances::Rps { gap: (RPS_RELATIVE_GAP * uu).max(RPS_ABSOLUTE_GAP) };
            let velocities = solve(&all, &u, &rows.iter().collect::<Vec<_>>(), tol)?;
            return Ok(Filtered { velocities, solved: true });
        }
        let slack = |v: &[[f64; 2]], (c, b): &(Vec<(usize, f64)>, f64)| b - c.iter().map(|&(j, a)| a * v[j / 2][j % 2]).sum::<f64>();
        let at_wanted: Vec<f64> = rows.iter().map(|r| slack(&u, r)).collect();
        if at_wanted.iter().all(|&s| s >= 0.0) && !always_solve {
            return Ok(Filtered { velocities: u, solved: false });
        }
        // The QP only over the constraints that can bind: those within NEAR of binding at the
        // wanted velocities. A constraint left out that the answer violates is added and the QP
        // solved again, so the answer is the whole QP's (a constraint that does not bind at the
        // optimum does not move it). The QP splits into the groups of robots its pair
        // constraints link: each group is solved alone.
        let mut keep: Vec<bool> = at_wanted.iter().map(|&s| always_solve || s < NEAR).collect();
        loop {
            let mut v = u.clone();
            for group in groups(n, &rows, &keep) {
                let kept: Vec<&(Vec<(usize, f64)>, f64)> =
                    rows.iter().zip(&keep).filter(|((c, _), &k)| k && group.contains(&(c[0].0 / 2))).map(|(r, _)| r).collect();
                let x = solve(&group, &u, &kept, Tolerances::Exact)?;
                for (&i, xi) in group.iter().zip(x) {
                    v[i] = xi;
                }
            }
            let mut added = false;
            for (r, k) in rows.iter().zip(keep.iter_mut()) {
                if !*k && slack(&v, r) < 0.0 {
                    *k = true;
                    added = true;
                }
            }
            if !added {
                return Ok(Filtered { velocities: v, solved: true });
            }
        }
    }
}

/// A constraint whose slack at the wanted velocities is below this may bind (m^2/s).
const NEAR: f64 = 0.05;

/// The groups of robots that the kept constraints link (a pair constraint links its two
/// robots); robots under no kept constraint are in no group.
fn groups(n: usize, rows: &[(Vec<(usize, f64)>, f64)], keep: &[bool]) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut involved = vec![false; n];
    for ((c, _), _) in rows.iter().zip(keep).filter(|(_, &k)| k) {
        let robots: Vec<usize> = c.iter().map(|&(j, _)| j / 2).collect();
        for &r in &robots {
            involved[r] = true;
        }
        let a = root(&mut parent, robots[0]);
        for &r in &robots[1..] {
            let b = root(&mut parent, r);
            parent[b] = a;
        }
    }
    let mut by_root: Vec<Vec<usize>> = vec![vec![]; n];
    for i in (0..n).filter(|&i| involved[i]) {
        let r = root(&mut parent, i);
        by_root[r].push(i);
    }
    by_root.into_iter().filter(|g| !g.is_empty()).collect()
}

/// Where the solver stops.
#[derive(Debug, Clone, Copy)]
enum Tolerances {
    /// clarabel's defaults; only a solved (or almost solved) QP is an answer.
    Exact,
    /// `rps`'s: at this absolute duality gap (the relative test off), feasibility
    /// [`RPS_FEASIBILITY`], [`RPS_ITERATIONS`]; whatever the solver holds when it stops is the
    /// answer, as `rps` takes cvxopt's.
    Rps { gap: f64 },
}

/// The QP over the robots of `group` (ascending) and the constraints `rows` on them: minimise
/// |v - u|^2 = v' v - 2 u' v + const, so P = 2 I and q = -2 u; A v + s = b with s >= 0.
fn solve(group: &[usize], u: &[[f64; 2]], rows: &[&(Vec<(usize, f64)>, f64)], tol: Tolerances) -> Result<Vec<[f64; 2]>, BarrierError> {
    let n = group.len();
    let col = |j: usize| -> usize {
        let at = group.binary_search(&(j / 2)).unwrap_or(0);
        2 * at + j % 2
    };
    let m = rows.len();
    let p = CscMatrix::new(2 * n, 2 * n, (0..=2 * n).collect(), (0..2 * n).collect(), vec![2.0; 2 * n]);
    let q: Vec<f64> = group.iter().flat_map(|&i| [-2.0 * u[i][0], -2.0 * u[i][1]]).collect();
    let mut by_col: Vec<Vec<(usize, f64)>> = vec![vec![]; 2 * n];
    for (row, (coeffs, _)) in rows.iter().enumerate() {
        for &(j, a) in coeffs {
            by_col[col(j)].push((row, a));
        }
    }
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (vec![], vec![]);
    for c in &by_col {
        for &(r, a) in c {
            rowval.push(r);
            nzval.push(a);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, 2 * n, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|(_, b)| *b).collect();
    let mut settings = DefaultSettingsBuilder::default();
    settings.verbose(false);
    if let Tolerances::Rps { gap } = tol {
        settings.tol_gap_abs(gap).tol_gap_rel(0.0).tol_feas(RPS_FEASIBILITY).max_iter(RPS_ITERATIONS);
    }
    let settings = settings.build().map_err(|e| BarrierError::Setup(e.to_string()))?;
    let cones = [NonnegativeConeT(m)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| BarrierError::Setup(format!("{e:?}")))?;
    solver.solve();
    let v = &solver.solution.x;
    match (solver.solution.status, tol) {
        (SolverStatus::Solved | SolverStatus::AlmostSolved, _) => {}
        // rps takes cvxopt's last iterate whatever its status
        (SolverStatus::MaxIterations | SolverStatus::InsufficientProgress, Tolerances::Rps { .. }) if v.iter().all(|x| x.is_finite()) => {}
        (s, _) => return Err(BarrierError::Unsolved(format!("{s:?}"))),
    }
    Ok((0..n).map(|i| [v[2 * i], v[2 * i + 1]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Robotarium's certificate solved exactly.
    fn arena() -> Barrier {
        Barrier { precision: Precision::Exact, ..Barrier::robotarium(Boundary { x_min: -1.5, x_max: 1.5, y_min: -1.0, y_max: 1.0 }) }
    }

    /// Far from each other and the walls, the QP itself answers the wanted velocities.
    #[test]
    fn the_qp_answers_the_wanted_velocities_when_nothing_is_near() {
        let x = [[-1.0, -0.5], [0.0, 0.5], [1.0, -0.5]];
        let want = [[0.1, 0.05], [-0.05, 0.0], [0.0, -0.1]];
        let f = arena().filter_with(&want, &x, true).unwrap();
        assert!(f.solved);
        for (v, w) in f.velocities.iter().zip(want) {
            assert!((v[0] - w[0]).abs() < 1e-6 && (v[1] - w[1]).abs() < 1e-6, "{v:?} vs {w:?}");
        }
    }

    /// Two points driving head on: the answer satisfies the pair's constraint (to the solver's
    /// tolerance) and is the least change: symmetric.
    #[test]
    fn a_head_on_pair_brakes_symmetrically() {
        let x = [[0.0, 0.0], [0.19, 0.0]];
        let f = arena().filter(&[[0.2, 0.0], [-0.2, 0.0]], &x).unwrap();
        assert!(f.solved);
        let (a, b) = (f.velocities[0], f.velocities[1]);
        assert!((a[0] + b[0]).abs() < 1e-6, "{a:?} {b:?}");
        let e = [x[0][0] - x[1][0], 0.0];
        let h = e[0] * e[0] - 0.17f64.powi(2);
        let lhs = -2.0 * e[0] * (a[0] - b[0]);
        assert!(lhs <= 100.0 * h.powi(3) + 1e-6, "{lhs} > {}", 100.0 * h.powi(3));
    }

    #[test]
    fn a_point_at_a_wall_may_not_leave() {
        let f = arena().filter(&[[0.2, 0.0]], &[[1.5 - 0.085, 0.0]]).unwrap();
        assert!(f.velocities[0][0] < 1e-6, "{:?}", f.velocities);
    }

    #[test]
    fn non_finite_input_is_refused() {
        assert_eq!(arena().filter(&[[f64::NAN, 0.0]], &[[0.0, 0.0]]), Err(BarrierError::NonFinite));
    }
}
