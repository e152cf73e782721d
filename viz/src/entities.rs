//! What the recording holds besides its rows: the entity paths, the colours and the geometry
//! helpers of the drawings, the static scene (the scenario text, each arena's placement on the
//! grid of [`Layout`], walls, anchor, success circle and start regions, the robots' looks) and
//! the viewer layout.

use crate::layout::Layout;
use crate::rr;
use agents::model::{HerdingParams, Region};
use rr::RecordingStream;

/// The entity paths the recorder logs to.
pub mod paths {
    /// The run's `scenario.toml`.
    pub const SCENARIO: &str = "scenario";
    /// The arena's root (its transform).
    pub fn arena(a: usize) -> String {
        format!("arena/{a}")
    }
    /// The arena's cell of the grid: the space its drawings may take.
    pub fn cell(a: usize) -> String {
        format!("arena/{a}/cell")
    }
    /// The arena's walls.
    pub fn walls(a: usize) -> String {
        format!("arena/{a}/walls")
    }
    /// The anchor the followers are herded to.
    pub fn anchor(a: usize) -> String {
        format!("arena/{a}/anchor")
    }
    /// The circle of the success radius around the anchor.
    pub fn success_radius(a: usize) -> String {
        format!("arena/{a}/success_radius")
    }
    /// The start region of `who` (`leaders`, `followers`).
    pub fn start(a: usize, who: &str) -> String {
        format!("arena/{a}/start/{who}")
    }
    /// The leaders' discs.
    pub fn leaders(a: usize) -> String {
        format!("arena/{a}/leaders")
    }
    /// The followers' discs.
    pub fn followers(a: usize) -> String {
        format!("arena/{a}/followers")
    }
    /// The delta-disk graph.
    pub fn graph(a: usize) -> String {
        format!("arena/{a}/graph")
    }
    /// Every leader's delta-disk (the circle of radius delta around it: what it sees and repels).
    pub fn delta(a: usize) -> String {
        format!("arena/{a}/delta")
    }
    /// Which way each robot's body faces (robots with a heading: unicycles).
    pub fn bodies(a: usize) -> String {
        format!("arena/{a}/bodies")
    }
    /// Leader `id`'s candidate headings.
    pub fn headings(a: usize, id: usize) -> String {
        format!("arena/{a}/headings/{id}")
    }
    /// A metric (`J`, `reward`, `chi`) of an arena.
    pub fn metric(name: &str, a: usize) -> String {
        format!("metrics/{name}/{a}")
    }
    /// The event log.
    pub const LOG: &str = "log";
    /// The supervisor's events.
    pub const SUPERVISOR: &str = "supervisor";
    /// Visual frames skipped so far.
    pub const FRAMES_SKIPPED: &str = "recorder/frames_skipped";
    /// States lost so far.
    pub const STATES_LOST: &str = "recorder/states_lost";
}

/// The leaders' colour.
pub(crate) const LEADER: [u8; 3] = [240, 130, 20];
/// The followers' colour.
pub(crate) const FOLLOWER: [u8; 3] = [50, 120, 220];
const EDGE: [u8; 4] = [120, 120, 120, 150];
/// The leaders' delta-disks: the leaders' colour, faint.
const DELTA: [u8; 4] = [240, 130, 20, 90];
/// Segments of a drawn delta-disk.
pub(crate) const DELTA_SEGMENTS: usize = 48;
const WALL: [u8; 3] = [60, 60, 60];
const ANCHOR: [u8; 3] = [30, 160, 70];
const SUCCESS: [u8; 4] = [30, 160, 70, 160];
/// The alpha of the start regions (in their robots' colour).
const START_ALPHA: u8 = 90;
/// The candidate headings of a policy that gives them no values.
pub(crate) const NO_VALUE: [u8; 3] = [150, 150, 150];
/// The walls' line radius, metres (the widest line drawn).
const WALL_RADIUS: f32 = 0.012;
/// The outline of an arena's cell: faint and thin.
const CELL: [u8; 4] = [90, 90, 90, 70];
const CELL_RADIUS: f32 = 0.004;
/// Points of the success circle (before the parts outside the arena are cut).
const CIRCLE_POINTS: usize = 96;

fn rgb(c: [u8; 3]) -> rr::Color {
    rr::Color::from_rgb(c[0], c[1], c[2])
}

fn rgba(c: [u8; 4]) -> rr::Color {
    rr::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])
}

/// A point as rerun takes it.
pub(crate) fn pt(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

/// A colour for `t` in [0, 1] (low: dark violet, middle: teal, high: yellow); outside [0, 1]
/// the nearest end, not a number the middle.
pub fn value_colour(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 3] = [[68.0, 1.0, 84.0], [33.0, 145.0, 140.0], [253.0, 231.0, 37.0]];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.5 };
    let (i, f) = if t < 0.5 { (0, t * 2.0) } else { (1, (t - 0.5) * 2.0) };
    let mix = |k: usize| (STOPS[i][k] + (STOPS[i + 1][k] - STOPS[i][k]) * f).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// The delta-disk graph of one arena: (follower index, leader index) for every pair within delta.
pub fn graph_edges(leaders: &[[f64; 2]], followers: &[[f64; 2]], delta: f64) -> Vec<(usize, usize)> {
    let mut edges = vec![];
    for (j, f) in followers.iter().enumerate() {
        for (i, l) in leaders.iter().enumerate() {
            let (dx, dy) = (f[0] - l[0], f[1] - l[1]);
            if dx * dx + dy * dy <= delta * delta {
                edges.push((j, i));
            }
        }
    }
    edges
}

/// The drawn radius of a graph edge: proportional to the repulsion 1/|f - l| the follower feels
/// from that leader (eq. 7), in whole millimetres from 1 to 10.
pub fn edge_radius(f: [f64; 2], l: [f64; 2]) -> f32 {
    let d = ((f[0] - l[0]).powi(2) + (f[1] - l[1]).powi(2)).sqrt().max(1e-9);
    ((1.5 / d).round().clamp(1.0, 10.0) / 1000.0) as f32
}

/// The circle of radius `delta` around `l`: a closed strip of [`DELTA_SEGMENTS`] segments.
pub(crate) fn delta_circle(l: [f64; 2], delta: f64) -> Vec<[f32; 2]> {
    (0..=DELTA_SEGMENTS)
        .map(|i| {
            let phi = i as f64 / DELTA_SEGMENTS as f64 * std::f64::consts::TAU;
            pt([l[0] + delta * phi.cos(), l[1] + delta * phi.sin()])
        })
        .collect()
}

/// The walls: the arena's rectangle as a closed strip.
pub(crate) fn walls(p: &HerdingParams) -> [[f32; 2]; 5] {
    let (w, h) = (p.width, p.height);
    [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [0.0, 0.0]].map(pt)
}

/// The outline of the arena's cell of `layout`, in the arena's frame: its walls `layout.reach`
/// further out on every side.
pub(crate) fn cell_outline(p: &HerdingParams, layout: &Layout) -> [[f32; 2]; 5] {
    let (r, w, h) = (layout.reach, p.width, p.height);
    [[-r, -r], [w + r, -r], [w + r, h + r], [-r, h + r], [-r, -r]].map(pt)
}

/// The success circle around the anchor, as a closed strip of [`CIRCLE_POINTS`] segments
/// without the points outside the arena.
pub(crate) fn success_circle(p: &HerdingParams) -> Vec<[f32; 2]> {
    (0..=CIRCLE_POINTS)
        .map(|i| {
            let phi = i as f64 / CIRCLE_POINTS as f64 * std::f64::consts::TAU;
            pt([p.anchor[0] + p.herd_radius() * phi.cos(), p.anchor[1] + p.herd_radius() * phi.sin()])
        })
        .filter(|q| q[0] >= 0.0 && q[1] >= 0.0 && f64::from(q[0]) <= p.width && f64::from(q[1]) <= p.height)
        .collect()
}

/// Logs the recording's name, the static scene of `arenas` arenas of `p` and the viewer layout.
pub(crate) fn log_static(
    rec: &RecordingStream,
    p: &HerdingParams,
    arenas: usize,
    name: &str,
    scenario_toml: &str,
) -> rr::RecordingStreamResult<()> {
    rec.send_recording_name(name)?;
    rec.log_static(paths::SCENARIO, &rr::TextDocument::new(scenario_toml))?;
    let layout = Layout::new(p, arenas);
    for a in 0..arenas {
        log_arena(rec, p, &layout, a)?;
    }
    send_blueprint(rec)
}

/// Logs arena `a`'s placement, walls, anchor, success circle and start regions, and the looks
/// of its robots, graph and headings that never change (their positions follow as columns).
fn log_arena(rec: &RecordingStream, p: &HerdingParams, layout: &Layout, a: usize) -> rr::RecordingStreamResult<()> {
    // arena frame -> view: its cell of the grid, y up (rerun's 2D views have y down)
    let t = layout.translation(a);
    rec.log_static(paths::arena(a), &rr::Transform3D::from_translation_scale([t[0] as f32, t[1] as f32, 0.0], [1.0, -1.0, 1.0]))?;
    // the cell's outline also makes the viewer frame every cell whole, whatever is drawn at the time
    rec.log_static(paths::cell(a), &rr::LineStrips2D::new([cell_outline(p, layout)]).with_colors([rgba(CELL)]).with_radii([CELL_RADIUS]))?;
    rec.log_static(paths::walls(a), &rr::LineStrips2D::new([walls(p)]).with_colors([rgb(WALL)]).with_radii([WALL_RADIUS]))?;
    // an anchor drawn per episode is logged at each episode's start instead ([`log_goal`])
    if !p.goal_conditioned() {
        log_goal(rec, p, a, true)?;
    }
    rec.log_static(paths::start(a, "followers"), &start_box("followers", &p.follower_start, FOLLOWER))?;
    let r = p.robot_radius as f32;
    rec.log_static(paths::leaders(a), &rr::Points2D::update_fields().with_radii([r]).with_colors([rgb(LEADER)]))?;
    rec.log_static(paths::followers(a), &rr::Points2D::update_fields().with_radii([r]).with_colors([rgb(FOLLOWER)]))?;
    rec.log_static(paths::graph(a), &rr::LineStrips2D::update_fields().with_colors([rgba(EDGE)]))?;
    rec.log_static(paths::delta(a), &rr::LineStrips2D::update_fields().with_colors([rgba(DELTA)]).with_radii([0.003f32]))?;
    for id in 0..p.leaders {
        rec.log_static(paths::headings(a, id), &rr::Arrows2D::update_fields().with_show_labels(false))?;
    }
    rec.log_static(paths::bodies(a), &rr::Arrows2D::update_fields().with_show_labels(false))?;
    Ok(())
}

/// A start region as a labelled box.
fn start_box(who: &str, region: &Region, c: [u8; 3]) -> rr::Boxes2D {
    let size = [region.max[0] - region.min[0], region.max[1] - region.min[1]];
    rr::Boxes2D::from_mins_and_sizes([pt(region.min)], [pt(size)])
        .with_colors([rgba([c[0], c[1], c[2], START_ALPHA])])
        .with_radii([0.004f32])
        .with_labels([format!("{who} start")])
}

/// Logs arena `a`'s anchor, success circle and leader start region of the world `p`: static
/// (the scenario's, for the whole recording) or at the recording stream's current time (an
/// episode's own, when the scenario draws one per episode).
pub(crate) fn log_goal(rec: &RecordingStream, p: &HerdingParams, a: usize, fixed: bool) -> rr::RecordingStreamResult<()> {
    let anchor = rr::Points2D::new([pt(p.anchor)]).with_colors([rgb(ANCHOR)]).with_radii([0.035f32]);
    let circle = rr::LineStrips2D::new([success_circle(p)]).with_colors([rgba(SUCCESS)]).with_radii([0.005f32]);
    let leaders = start_box("leaders", &p.leader_start, LEADER);
    if fixed {
        rec.log_static(paths::anchor(a), &anchor)?;
        rec.log_static(paths::success_radius(a), &circle)?;
        rec.log_static(paths::start(a, "leaders"), &leaders)
    } else {
        rec.log(paths::anchor(a), &anchor)?;
        rec.log(paths::success_radius(a), &circle)?;
        rec.log(paths::start(a, "leaders"), &leaders)
    }
}

/// Sends the viewer layout (active and default): the arenas on the left; on the right J, chi,
/// tabs of the other series and tabs of the two text logs; the time panel on `step`.
fn send_blueprint(rec: &RecordingStream) -> rr::RecordingStreamResult<()> {
    use rr::blueprint::components::PanelState;
    use rr::blueprint::{
        Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, Tabs, TextLogView, TimePanel,
        TimeSeriesView, Vertical,
    };
    let plots = Vertical::new([
        TimeSeriesView::new("J(t): mean squared distance to the anchor").with_origin("metrics/J").into(),
        TimeSeriesView::new("chi(t): herded fraction").with_origin("metrics/chi").into(),
        Tabs::new([
            TimeSeriesView::new("reward J(t-1) - J(t)").with_origin("metrics/reward").into(),
            TimeSeriesView::new("tick latency (us), misses").with_origin("runtime").into(),
            TimeSeriesView::new("learner: loss, return").with_origin("learner").into(),
            TimeSeriesView::new("episodes: J(T)/J(0), chi(T), success").with_origin("episodes").into(),
        ])
        .into(),
        Tabs::new([
            TextLogView::new("log").with_origin(paths::LOG).into(),
            TextLogView::new("supervisor").with_origin(paths::SUPERVISOR).into(),
        ])
        .into(),
    ]);
    let layout = Horizontal::new([Spatial2DView::new("arenas").with_origin("arena").into(), plots.into()]).with_column_shares([0.62, 0.38]);
    Blueprint::new(layout)
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_timeline("step"))
        .send(rec, BlueprintActivation { make_active: true, make_default: true })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::{bounds_of, Bounds};

    #[test]
    fn entity_paths() {
        assert_eq!(
            [paths::arena(2), paths::cell(2), paths::walls(2), paths::anchor(2), paths::success_radius(2)],
            ["arena/2", "arena/2/cell", "arena/2/walls", "arena/2/anchor", "arena/2/success_radius"]
        );
        assert_eq!([paths::start(0, "leaders"), paths::start(1, "followers")], ["arena/0/start/leaders", "arena/1/start/followers"]);
        assert_eq!([paths::leaders(3), paths::followers(3), paths::graph(3)], ["arena/3/leaders", "arena/3/followers", "arena/3/graph"]);
        assert_eq!(paths::headings(1, 4), "arena/1/headings/4");
        assert_eq!(
            [paths::metric("J", 0), paths::metric("reward", 5), paths::metric("chi", 12)],
            ["metrics/J/0", "metrics/reward/5", "metrics/chi/12"]
        );
        assert_eq!([paths::SCENARIO, paths::LOG, paths::SUPERVISOR], ["scenario", "log", "supervisor"]);
        assert_eq!([paths::FRAMES_SKIPPED, paths::STATES_LOST], ["recorder/frames_skipped", "recorder/states_lost"]);
    }

    #[test]
    fn colours_run_from_low_to_high() {
        assert_eq!(value_colour(0.0), [68, 1, 84]);
        assert_eq!(value_colour(0.25), [51, 73, 112]);
        assert_eq!(value_colour(0.5), [33, 145, 140]);
        assert_eq!(value_colour(0.75), [143, 188, 89]);
        assert_eq!(value_colour(1.0), [253, 231, 37]);
        assert_eq!(value_colour(f32::NAN), value_colour(0.5));
        assert_eq!(value_colour(f32::INFINITY), value_colour(0.5));
        assert_eq!((value_colour(-3.0), value_colour(7.0)), (value_colour(0.0), value_colour(1.0)));
    }

    #[test]
    fn a_delta_disk_is_a_closed_circle_of_radius_delta_around_its_leader() {
        let strip = delta_circle([2.0, 1.0], 1.5);
        assert_eq!(strip.len(), DELTA_SEGMENTS + 1);
        for q in &strip {
            let r = ((f64::from(q[0]) - 2.0).powi(2) + (f64::from(q[1]) - 1.0).powi(2)).sqrt();
            assert!((r - 1.5).abs() < 1e-5, "{r}");
        }
        assert!((strip[0][0] - strip[DELTA_SEGMENTS][0]).abs() < 1e-6 && (strip[0][1] - strip[DELTA_SEGMENTS][1]).abs() < 1e-6, "closed");
        assert_eq!(paths::delta(2), "arena/2/delta");
    }

    #[test]
    fn graph_links_pairs_within_delta() {
        let e = graph_edges(&[[0.0, 0.0], [3.0, 0.0]], &[[1.0, 0.0], [2.9, 0.0]], 1.5);
        assert_eq!(e, vec![(0, 0), (1, 1)]);
        assert_eq!(graph_edges(&[[0.0, 0.0]], &[[1.5, 0.0], [1.5, 0.1]], 1.5), vec![(0, 0)]);
        assert_eq!(edge_radius([0.0, 0.0], [1.5, 0.0]), 0.001);
        assert_eq!(edge_radius([0.0, 0.0], [0.1, 0.0]), 0.01);
        assert_eq!(edge_radius([0.0, 0.0], [0.3, 0.0]), 0.005);
        assert_eq!(edge_radius([1.0, 1.0], [1.0, 1.0]), 0.01);
    }

    /// Everything drawn of an arena of `p`, in its own frame: the walls, the success circle, the
    /// start regions, and a leader at each corner, at the middle of each wall and in the centre
    /// with its disc, its delta-disk and its eight candidate headings (u_l dt long).
    fn drawn(p: &HerdingParams) -> Vec<[f64; 2]> {
        let wide = |q: [f32; 2]| [f64::from(q[0]), f64::from(q[1])];
        let mut out: Vec<[f64; 2]> = walls(p).into_iter().chain(success_circle(p)).map(wide).collect();
        out.extend([p.leader_start.min, p.leader_start.max, p.follower_start.min, p.follower_start.max]);
        let (w, h, len, r) = (p.width, p.height, p.leader_speed * p.dt, p.robot_radius);
        for l in [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [w / 2.0, 0.0], [w / 2.0, h], [0.0, h / 2.0], [w, h / 2.0], [w / 2.0, h / 2.0]] {
            out.extend(delta_circle(l, p.delta).into_iter().map(wide));
            out.extend((0..8).map(agents::model::heading_dir).map(|d| [l[0] + d[0] * len, l[1] + d[1] * len]));
            out.extend([[-r, 0.0], [r, 0.0], [0.0, -r], [0.0, r]].map(|d| [l[0] + d[0], l[1] + d[1]]));
        }
        out
    }

    /// The view bounds of the drawings of arena `a` placed by `to_view`, widened by the widest line.
    fn drawn_bounds(p: &HerdingParams, a: usize, to_view: impl Fn(usize, [f64; 2]) -> [f64; 2]) -> Bounds {
        let (lo, hi) = bounds_of(drawn(p).into_iter().map(|q| to_view(a, q))).expect("something is drawn");
        let line = f64::from(WALL_RADIUS);
        ([lo[0] - line, lo[1] - line], [hi[0] + line, hi[1] + line])
    }

    #[test]
    fn no_arenas_drawings_run_into_another_arena() {
        use crate::layout::{first_overlap, inside};
        let paper = HerdingParams::default();
        let inner = agents::model::Region { min: [0.2, 0.1], max: [0.8, 0.4] };
        let cases = [
            paper.clone(),
            // a delta larger than the arena, a tall thin arena, leaders faster than delta per tick
            HerdingParams { width: 1.0, height: 0.5, delta: 2.0, follower_start: inner, leader_start: inner, ..paper.clone() },
            HerdingParams {
                width: 1.0,
                height: 6.0,
                delta: 0.3,
                anchor: [0.5, 3.0],
                follower_start: inner,
                leader_start: inner,
                ..paper.clone()
            },
            HerdingParams { leader_speed: 3.0, delta: 0.5, ..paper.clone() },
        ];
        for p in &cases {
            for arenas in 1..=7 {
                let layout = Layout::new(p, arenas);
                let drawn: Vec<Bounds> = (0..arenas).map(|a| drawn_bounds(p, a, |a, q| layout.to_view(a, q))).collect();
                for (a, b) in drawn.iter().enumerate() {
                    assert!(inside(*b, layout.cell(a)), "{arenas} arenas of {p:?}: arena {a} draws {b:?} outside {:?}", layout.cell(a));
                }
                assert_eq!(first_overlap(&drawn), None, "{arenas} arenas of {p:?}");
                // each cell's outline is the cell, and two outlines do not meet
                let line = f64::from(CELL_RADIUS);
                let outlines: Vec<Bounds> = (0..arenas)
                    .map(|a| {
                        let (lo, hi) =
                            bounds_of(cell_outline(p, &layout).map(|q| layout.to_view(a, [f64::from(q[0]), f64::from(q[1])]))).unwrap();
                        let cell = layout.cell(a);
                        assert!(
                            (0..2).all(|k| (lo[k] - cell.0[k]).abs() < 1e-5 && (hi[k] - cell.1[k]).abs() < 1e-5),
                            "{lo:?} {hi:?} {cell:?}"
                        );
                        ([lo[0] - line, lo[1] - line], [hi[0] + line, hi[1] + line])
                    })
                    .collect();
                assert_eq!(first_overlap(&outlines), None, "{arenas} arenas of {p:?}");
            }
        }
        // the arenas side by side 0.4 m apart, as they were: a delta-disk crosses into the next
        let row = |a: usize, q: [f64; 2]| [a as f64 * (paper.width + 0.4) + q[0], paper.height - q[1]];
        assert_eq!(first_overlap(&[drawn_bounds(&paper, 0, row), drawn_bounds(&paper, 1, row)]), Some((0, 1)));
    }

    #[test]
    fn the_success_circle_is_cut_at_the_walls() {
        let mut p = HerdingParams { width: 4.0, height: 4.0, anchor: [2.0, 2.0], success_radius: 1.0, ..HerdingParams::default() };
        let whole = success_circle(&p);
        assert_eq!(whole.len(), CIRCLE_POINTS + 1);
        assert_eq!((whole[0], whole[CIRCLE_POINTS / 4]), ([3.0, 2.0], [2.0, 3.0]));
        // in a corner only the quarter inside the arena is left
        p.anchor = [0.0, 0.0];
        let corner = success_circle(&p);
        assert_eq!(corner.len(), CIRCLE_POINTS / 4 + 1);
        assert!(corner.iter().all(|q| q[0] >= 0.0 && q[1] >= 0.0));
    }
}
