//! Column buffers: the rows of one entity collected between flushes and sent to rerun as one
//! chunk (`send_columns`). Logging a row at a time costs rerun ~20 µs of CPU per call; a chunk of
//! a hundred rows costs about as much as one row.

use crate::rr;
use rr::{RecordingStream, RecordingStreamResult, TimeColumn};

/// Where a row goes on the timelines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct At {
    /// The run tick.
    pub tick: u64,
    /// Every published state its own position: round * (T + 1) + episode tick (an episode's end
    /// shares its run tick with the next episode's start, not its step).
    pub step: u64,
    /// round * arenas + arena.
    pub episode: u64,
    /// When the state arrived, nanoseconds since the epoch.
    pub wall_ns: i64,
}

/// The timeline values of buffered rows.
#[derive(Debug, Clone, Default)]
pub struct Times {
    tick: Vec<i64>,
    step: Vec<i64>,
    episode: Vec<i64>,
    wall: Vec<i64>,
}

impl Times {
    fn push(&mut self, at: At) {
        self.tick.push(at.tick as i64);
        self.step.push(at.step as i64);
        self.episode.push(at.episode as i64);
        self.wall.push(at.wall_ns);
    }

    /// Rows buffered.
    pub fn len(&self) -> usize {
        self.tick.len()
    }

    /// True when no row is buffered.
    pub fn is_empty(&self) -> bool {
        self.tick.is_empty()
    }

    fn take(&mut self) -> [TimeColumn; 4] {
        [
            TimeColumn::new_sequence("tick", std::mem::take(&mut self.tick)),
            TimeColumn::new_sequence("step", std::mem::take(&mut self.step)),
            TimeColumn::new_sequence("episode", std::mem::take(&mut self.episode)),
            TimeColumn::new_timestamp_nanos_since_epoch("wall_time", std::mem::take(&mut self.wall)),
        ]
    }
}

/// Discs (`Points2D` positions; radius and colour are static).
#[derive(Debug, Clone, Default)]
pub struct Discs {
    times: Times,
    positions: Vec<[f32; 2]>,
    lengths: Vec<usize>,
}

impl Discs {
    /// Buffers one row.
    pub fn push(&mut self, at: At, positions: impl IntoIterator<Item = [f32; 2]>) {
        let before = self.positions.len();
        self.positions.extend(positions);
        self.lengths.push(self.positions.len() - before);
        self.times.push(at);
    }

    /// Sends the buffered rows to `path`.
    pub fn flush(&mut self, rec: &RecordingStream, path: &str) -> RecordingStreamResult<()> {
        if self.times.is_empty() {
            return Ok(());
        }
        let lengths = std::mem::take(&mut self.lengths);
        let columns = rr::Points2D::update_fields().with_positions(std::mem::take(&mut self.positions)).columns(lengths)?;
        rec.send_columns(path, self.times.take(), columns)
    }
}

/// Line strips (`LineStrips2D`, one radius each; colour static), each strip an `S`: two points
/// for a segment ([`Segments`]), any number for a polyline ([`Polylines`]).
#[derive(Debug, Clone)]
pub struct Strips<S> {
    times: Times,
    strips: Vec<S>,
    radii: Vec<f32>,
    lengths: Vec<usize>,
}

impl<S> Default for Strips<S> {
    fn default() -> Self {
        Self { times: Times::default(), strips: vec![], radii: vec![], lengths: vec![] }
    }
}

/// Line segments: strips of two points.
pub type Segments = Strips<[[f32; 2]; 2]>;
/// Polylines: strips of any number of points.
pub type Polylines = Strips<Vec<[f32; 2]>>;

impl<S: Into<rr::components::LineStrip2D>> Strips<S> {
    /// Buffers one row (possibly empty: no strip at that time).
    pub fn push(&mut self, at: At, strips: impl IntoIterator<Item = (S, f32)>) {
        let before = self.strips.len();
        for (s, r) in strips {
            self.strips.push(s);
            self.radii.push(r);
        }
        self.lengths.push(self.strips.len() - before);
        self.times.push(at);
    }

    /// Sends the buffered rows to `path`.
    pub fn flush(&mut self, rec: &RecordingStream, path: &str) -> RecordingStreamResult<()> {
        if self.times.is_empty() {
            return Ok(());
        }
        let lengths = std::mem::take(&mut self.lengths);
        let columns = rr::LineStrips2D::update_fields()
            .with_strips(std::mem::take(&mut self.strips))
            .with_radii(std::mem::take(&mut self.radii))
            .columns(lengths)?;
        rec.send_columns(path, self.times.take(), columns)
    }
}

/// One arrow of a row.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrow {
    /// From.
    pub origin: [f32; 2],
    /// Direction and length.
    pub vector: [f32; 2],
    /// Colour.
    pub colour: [u8; 3],
    /// Radius of the shaft.
    pub radius: f32,
    /// Shown on hover.
    pub label: String,
}

/// Arrows (`Arrows2D`; labels hidden by a static `show_labels`).
#[derive(Debug, Clone, Default)]
pub struct Arrows {
    times: Times,
    arrows: Vec<Arrow>,
    lengths: Vec<usize>,
}

impl Arrows {
    /// Buffers one row.
    pub fn push(&mut self, at: At, arrows: impl IntoIterator<Item = Arrow>) {
        let before = self.arrows.len();
        self.arrows.extend(arrows);
        self.lengths.push(self.arrows.len() - before);
        self.times.push(at);
    }

    /// Sends the buffered rows to `path`.
    pub fn flush(&mut self, rec: &RecordingStream, path: &str) -> RecordingStreamResult<()> {
        if self.times.is_empty() {
            return Ok(());
        }
        let lengths = std::mem::take(&mut self.lengths);
        let arrows = std::mem::take(&mut self.arrows);
        let columns = rr::Arrows2D::update_fields()
            .with_vectors(arrows.iter().map(|a| a.vector))
            .with_origins(arrows.iter().map(|a| a.origin))
            .with_colors(arrows.iter().map(|a| rr::Color::from_rgb(a.colour[0], a.colour[1], a.colour[2])))
            .with_radii(arrows.iter().map(|a| a.radius))
            .with_labels(arrows.into_iter().map(|a| a.label))
            .columns(lengths)?;
        rec.send_columns(path, self.times.take(), columns)
    }
}

/// A time series (`Scalars`, one value a row).
#[derive(Debug, Clone, Default)]
pub struct Series {
    times: Times,
    values: Vec<f64>,
}

impl Series {
    /// Buffers one value.
    pub fn push(&mut self, at: At, value: f64) {
        self.values.push(value);
        self.times.push(at);
    }

    /// Rows buffered.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when no row is buffered.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Sends the buffered rows to `path`.
    pub fn flush(&mut self, rec: &RecordingStream, path: &str) -> RecordingStreamResult<()> {
        if self.times.is_empty() {
            return Ok(());
        }
        let columns = rr::Scalars::new(std::mem::take(&mut self.values)).columns_of_unit_batches()?;
        rec.send_columns(path, self.times.take(), columns)
    }
}

/// Everything buffered for one arena.
#[derive(Debug, Clone, Default)]
pub struct ArenaColumns {
    /// `arena/<a>/leaders`.
    pub leaders: Discs,
    /// `arena/<a>/followers`.
    pub followers: Discs,
    /// `arena/<a>/graph`.
    pub graph: Segments,
    /// `arena/<a>/delta`: every leader's delta-disk.
    pub delta: Polylines,
    /// `arena/<a>/headings/<id>`, per leader.
    pub headings: Vec<Arrows>,
    /// `arena/<a>/bodies`: which way each robot faces (unicycles only).
    pub bodies: Arrows,
    /// `metrics/J/<a>`.
    pub j: Series,
    /// `metrics/reward/<a>`.
    pub reward: Series,
    /// `metrics/chi/<a>`.
    pub chi: Series,
}

impl ArenaColumns {
    /// Buffers for an arena of `leaders` leaders.
    pub fn new(leaders: usize) -> Self {
        Self { headings: vec![Arrows::default(); leaders], ..Self::default() }
    }

    /// Sends every buffered row of arena `a`.
    pub fn flush(&mut self, rec: &RecordingStream, a: usize) -> RecordingStreamResult<()> {
        use crate::entities::paths;
        self.leaders.flush(rec, &paths::leaders(a))?;
        self.followers.flush(rec, &paths::followers(a))?;
        self.graph.flush(rec, &paths::graph(a))?;
        self.delta.flush(rec, &paths::delta(a))?;
        for (id, h) in self.headings.iter_mut().enumerate() {
            h.flush(rec, &paths::headings(a, id))?;
        }
        self.bodies.flush(rec, &paths::bodies(a))?;
        self.j.flush(rec, &paths::metric("J", a))?;
        self.reward.flush(rec, &paths::metric("reward", a))?;
        self.chi.flush(rec, &paths::metric("chi", a))
    }
}
