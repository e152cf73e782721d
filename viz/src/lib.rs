//! The rerun recorder of a swarm run: a process that subscribes to the run's services (the
//! world's `frames`, `headings` and `metrics`, the learner's `progress` and the supervisor's `events`)
//! and records the arenas, the robots, the delta-disk graph, the leaders' candidate headings,
//! the task metrics, the runtime's tick latency, the learner's loss and returns and the
//! supervisor's events in a rerun recording.
//!
//! The recorder is off the critical path: it only subscribes and listens, so the world never
//! waits for it. Two threads:
//!
//! - the draining thread (the main thread, at the priority the process was started with) blocks
//!   on the `state_ev` listener (with a timeout, never spinning), copies every state and leader
//!   command out of shared memory and hands them over in batches; it does nothing else, so it
//!   keeps up with the world and the 4-deep state buffer rarely overflows (visual frames lost
//!   anyway are counted from the gaps in the ticks). The metrics come from a service of their
//!   own, [`runtime::msg::METRICS_DEPTH`] samples deep: they survive a stall of that many ticks
//!   (and any loss is counted as `metrics_lost`);
//! - the recording thread (and the threads rerun starts from it) runs at `--priority`, by
//!   default Linux `SCHED_IDLE`: it turns the states into rerun rows, buffers them per entity
//!   and sends each entity's rows as one chunk ([`columns`]), which costs rerun a fraction of
//!   logging row by row.
//!
//! It stops on a state with [`FLAG_STOP`] (in a training run, once the learner's last progress
//! has come too), on SIGINT/SIGTERM, when the world is gone or when the
//! process that started it is gone; then it records what was handed over, flushes and closes
//! the recording so the `.rrd` file is complete, and writes `<recording>.stats.json`.
//!
//! # Entities
//!
//! | path | archetype | when |
//! |---|---|---|
//! | `scenario` | `TextDocument` (the run's `scenario.toml`) | static |
//! | `arena/<a>` | `Transform3D`: arenas side by side, y up | static |
//! | `arena/<a>/walls` | `LineStrips2D`, the arena rectangle | static |
//! | `arena/<a>/anchor` | `Points2D` | static |
//! | `arena/<a>/success_radius` | `LineStrips2D`, the circle of radius r | static |
//! | `arena/<a>/start/leaders`, `arena/<a>/start/followers` | `Boxes2D`, the start regions | static |
//! | `arena/<a>/leaders`, `arena/<a>/followers` | `Points2D`: positions per frame; radius (the robot's) and colour static | traced episodes |
//! | `arena/<a>/graph` | `LineStrips2D`: a segment per follower-leader pair within delta, its radius growing with 1/distance | traced episodes |
//! | `arena/<a>/headings/<leader id>` | `Arrows2D`: the 8 candidate headings (length u_l dt) coloured by the policy's values, the chosen one thick | traced episodes |
//! | `metrics/J/<a>`, `metrics/reward/<a>`, `metrics/chi/<a>` | `Scalars` (from `metrics`) | every state of a traced episode |
//! | `episodes/J_ratio`, `episodes/chi`, `episodes/success` | `Scalars` | every episode's end |
//! | `runtime/tick_latency_us`, `runtime/tick_total_us`, `runtime/deadline_misses`, `runtime/rejected_commands` | `Scalars` | every tick of a round with a traced episode |
//! | `runtime/round_max_latency_us`, `runtime/round_deadline_misses` | `Scalars` | every round's end |
//! | `learner/loss`, `learner/return`, `learner/mean_return`, `learner/weights_version` | `Scalars`, timelines `episode` (episodes fitted) and `wall_time` | every fitted episode |
//! | `recorder/frames_skipped`, `recorder/states_lost` | `Scalars` | when they change, and at the end |
//! | `log` | `TextLog`: episode starts and ends, the stop, the summary | events |
//! | `supervisor` | `TextLog`, timeline `wall_time`: processes started, exited, restarted, faults | events |
//!
//! Timelines: `step` (the viewer's default: every state the world published has its own, round *
//! (T + 1) + episode tick, so an episode's end state is the step before the next episode's start),
//! `tick` (the header's run tick, as in the world's statistics; an episode's end and the next
//! episode's start share a tick, and on this timeline the start hides the end), `episode` (round *
//! arenas + arena) and `wall_time` (when the state was taken out of shared memory).
#![warn(missing_docs)]

pub mod columns;

use agents::model;
use agents::params::HerdingParams;
use clap::{Parser, ValueEnum};
use columns::{ArenaColumns, Arrow, At};
use iceoryx2::prelude::*;
use rerun::external::re_uri;
use rerun::RecordingStream;
use runtime::msg::{
    ArenaMetrics, Command, LeaderHeading, LearnerProgress, MetricsHeader, Pose, StateHeader, SupervisorEvent, EVENT_ERROR, EVENT_WARN,
    FLAG_EPISODE_END, FLAG_EPISODE_START, FLAG_STOP, HELLO_TICK, MAX_ARENAS, MSG_VERSION,
};
use runtime::scenario::Scenario;
use runtime::transport::{
    self as ipc, EventSubscriber, FramesSubscriber, HeadingsSubscriber, IpcError, MetricsSubscriber, Namespace, ProgressSubscriber,
    ServiceNames, Svc,
};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Where `--connect` streams to when no URL is given.
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The line the recorder prints on stdout once its ports are open: states published from then
/// on reach it.
pub const READY_LINE: &str = "swarm-recorder: connected";

/// swarm-recorder: logs a running swarm to rerun (a `.rrd` file, a spawned viewer, or a running one).
#[derive(Debug, Clone, Parser)]
#[command(name = "swarm-recorder", version)]
pub struct Args {
    /// The run folder (holds scenario.toml; the recording goes there by default).
    #[arg(long)]
    pub run_dir: PathBuf,
    /// The run's iceoryx2 namespace tag.
    #[arg(long)]
    pub ns: String,
    /// The run's service prefix (e.g. swarm/paper-20250101-120000-abc).
    #[arg(long)]
    pub prefix: String,
    /// Also stream to a viewer spawned from the `rerun` binary on PATH (file only if there is none).
    #[arg(long)]
    pub viewer: bool,
    /// Also stream to a running viewer at URL.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_CONNECT_URL)]
    pub connect: Option<String>,
    /// Full trajectories (discs, graph, headings) only for every K-th episode and the last round;
    /// metrics for every tick.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub trajectory_every: u64,
    /// The recording file (default: RUN_DIR/recording.rrd).
    #[arg(long, value_name = "FILE.rrd")]
    pub out: Option<PathBuf>,
    /// How long to wait for the world to create the run's services.
    #[arg(long, default_value_t = 60_000)]
    pub startup_timeout_ms: u64,
    /// The CPU priority of the recording thread (and of rerun's threads; the thread that drains
    /// shared memory keeps the process's): `idle` runs it only when no process of the run wants
    /// a core (SCHED_IDLE), `low` is nice 19, `normal` leaves it as started.
    #[arg(long, value_enum, default_value_t = Priority::Idle)]
    pub priority: Priority,
    /// Create this file once the ports are open (the supervisor waits for it before it starts
    /// the robots); the same moment the `connected` line is printed.
    #[arg(long, value_name = "FILE")]
    pub ready_file: Option<PathBuf>,
}

/// How the recorder shares the CPU with the run's processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Priority {
    /// As started.
    Normal,
    /// Nice 19.
    Low,
    /// Linux SCHED_IDLE: only when a core would otherwise idle.
    Idle,
}

/// Lowers the calling thread's CPU priority (threads started later inherit it): call it before
/// the recording stream starts its threads.
pub fn set_priority(p: Priority) -> Result<(), String> {
    // SAFETY: plain system calls on the calling thread with valid arguments; no memory is shared.
    let rc = unsafe {
        match p {
            Priority::Normal => 0,
            Priority::Low => libc::setpriority(libc::PRIO_PROCESS, 0, 19),
            Priority::Idle => libc::sched_setscheduler(0, libc::SCHED_IDLE, &libc::sched_param { sched_priority: 0 }),
        }
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!("cannot set the {p:?} CPU priority: {}", std::io::Error::last_os_error()))
    }
}

impl Args {
    /// The recording file.
    pub fn out_path(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| default_recording(&self.run_dir))
    }
}

/// What the recorder saw and did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// States received (including the stop).
    pub states: u64,
    /// Visual frames logged (one per arena and state of a traced episode).
    pub frames: u64,
    /// Visual frames of traced episodes not drawn because newer states were already pending.
    pub frames_skipped: u64,
    /// States that never reached the recorder (its buffer overflowed), from gaps in the ticks.
    pub states_lost: u64,
    /// States the recorder received but dropped: its backlog was full (the recording thread,
    /// at its low priority, got too little CPU).
    pub states_dropped: u64,
    /// Leader commands drawn as heading arrows (one per leader, arena and tick).
    pub heading_sets: u64,
    /// Heading sets of drawn frames never drawn: the leader's command did not reach the
    /// recorder (its buffer overflowed) or came too late.
    pub heading_sets_missing: u64,
    /// States or commands of another version or layout, ignored.
    pub bad_messages: u64,
    /// Arena-episodes that started (from the metrics).
    pub episodes_started: u64,
    /// A stop state was seen.
    pub stopped: bool,
    /// Metrics samples received (one per state).
    pub metrics: u64,
    /// Metrics samples that never reached the recorder (gaps in the ticks): 0 unless it fell
    /// [`runtime::msg::METRICS_DEPTH`] ticks behind.
    pub metrics_lost: u64,
    /// Learner progress messages recorded (one per fitted episode).
    pub learner_updates: u64,
    /// Supervisor events recorded.
    pub events: u64,
    /// rerun's error when the last flush did not reach every sink: a viewer (`--viewer`,
    /// `--connect`) that is gone or never listened. The file is written all the same.
    pub flush_error: Option<String>,
}

impl RecorderStats {
    /// The statistics as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "states": self.states,
            "frames": self.frames,
            "frames_skipped": self.frames_skipped,
            "states_lost": self.states_lost,
            "states_dropped": self.states_dropped,
            "heading_sets": self.heading_sets,
            "heading_sets_missing": self.heading_sets_missing,
            "bad_messages": self.bad_messages,
            "episodes_started": self.episodes_started,
            "stopped": self.stopped,
            "metrics": self.metrics,
            "metrics_lost": self.metrics_lost,
            "learner_updates": self.learner_updates,
            "events": self.events,
            "flush_error": self.flush_error,
        })
    }
}

/// One state as received: the header and a copy of the poses.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// The header.
    pub header: StateHeader,
    /// Every pose, arena-major, leaders first.
    pub poses: Vec<Pose>,
    /// When it was taken out of shared memory, nanoseconds since the epoch (the `wall_time`
    /// timeline).
    pub received_ns: i64,
}

/// One metrics sample as received.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// The header.
    pub header: MetricsHeader,
    /// Per arena.
    pub arenas: Vec<ArenaMetrics>,
    /// When it was taken out of shared memory, nanoseconds since the epoch.
    pub received_ns: i64,
}

/// The entity paths the recorder logs to.
pub mod paths {
    /// The arena's root (its transform).
    pub fn arena(a: usize) -> String {
        format!("arena/{a}")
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
}

const LEADER: [u8; 3] = [240, 130, 20];
const FOLLOWER: [u8; 3] = [50, 120, 220];
const EDGE: [u8; 4] = [120, 120, 120, 150];
const WALL: [u8; 3] = [60, 60, 60];
const ANCHOR: [u8; 3] = [30, 160, 70];
/// The candidate headings of a policy that gives them no values.
const NO_VALUE: [u8; 3] = [150, 150, 150];
/// Space between arenas drawn side by side, metres.
const ARENA_GAP: f64 = 0.4;
/// Frames of recent ticks kept for the commands that arrive after their state (every command
/// of a hand-over is recorded after its states).
const RECENT_FRAMES: usize = 4096;

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

fn rgba(c: [u8; 4]) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])
}

fn pt(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

/// A colour for `t` in [0, 1] (low: dark violet, middle: teal, high: yellow).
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

/// The series of the whole run (not per arena).
#[derive(Default)]
struct RunColumns {
    latency: columns::Series,
    total: columns::Series,
    misses: columns::Series,
    rejected: columns::Series,
    j_ratio: columns::Series,
    chi_end: columns::Series,
    success: columns::Series,
    round_max: columns::Series,
    round_misses: columns::Series,
}

impl RunColumns {
    fn flush(&mut self, rec: &RecordingStream) -> rerun::RecordingStreamResult<()> {
        self.latency.flush(rec, "runtime/tick_latency_us")?;
        self.total.flush(rec, "runtime/tick_total_us")?;
        self.misses.flush(rec, "runtime/deadline_misses")?;
        self.rejected.flush(rec, "runtime/rejected_commands")?;
        self.round_max.flush(rec, "runtime/round_max_latency_us")?;
        self.round_misses.flush(rec, "runtime/round_deadline_misses")?;
        self.j_ratio.flush(rec, "episodes/J_ratio")?;
        self.chi_end.flush(rec, "episodes/chi")?;
        self.success.flush(rec, "episodes/success")
    }
}

/// A drawn frame, kept for the commands of its tick.
#[derive(Debug, Clone)]
struct Frame {
    tick: u64,
    step: u64,
    wall_ns: i64,
    /// Per arena: the episode and the leaders' positions, when drawn.
    leaders: Vec<Option<(u64, Vec<[f64; 2]>)>>,
    /// Per leader: its command was drawn.
    got: Vec<bool>,
}

impl Frame {
    /// Heading sets this frame still lacks.
    fn missing(&self) -> u64 {
        let drawn = self.leaders.iter().filter(|l| l.is_some()).count() as u64;
        self.got.iter().filter(|g| !**g).count() as u64 * drawn
    }
}

/// The run's series (a row per episode or tick) are sent at least this often.
pub const RUN_FLUSH_AFTER: Duration = Duration::from_secs(1);

/// Rows buffered before they are sent as one chunk per entity...
pub const FLUSH_ROWS: usize = 256;
/// ...or this long after the first of them arrived (a live viewer lags at most this much).
pub const FLUSH_AFTER: Duration = Duration::from_millis(200);

fn wall_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i64).unwrap_or(0)
}

/// Turns states and commands into rerun data; knows nothing of iceoryx2.
///
/// Rows are buffered per entity and sent as chunks (at every episode end, every
/// [`FLUSH_ROWS`] states, [`FLUSH_AFTER`] after the oldest buffered row, and at the end), which
/// costs rerun a small fraction of logging row by row.
pub struct Recorder {
    rec: RecordingStream,
    p: HerdingParams,
    arenas: usize,
    last_round: u64,
    every: u64,
    /// J(0) of each arena's current episode.
    j0: Vec<f64>,
    columns: Vec<ArenaColumns>,
    run_columns: RunColumns,
    /// (round, episode tick) of the last metrics sample.
    last_metrics: Option<(u64, u32)>,
    /// Episodes fitted at the last learner progress recorded.
    learner_episodes: Option<u64>,
    /// The learner reported that training is complete.
    pub learner_done: bool,
    /// The largest tick latency of the current round, us.
    round_max_latency: f64,
    /// When the run's series were last sent.
    run_flushed: Instant,
    buffered: usize,
    oldest_buffered: Option<Instant>,
    episode_ended: bool,
    recent: VecDeque<Frame>,
    last_seen: Option<(u64, u32)>,
    /// The tick of the newest state that expects commands (not an episode end).
    newest_commanded: Option<u64>,
    /// Leader commands that arrived before the state of their tick.
    pending: Vec<Command>,
    logged_skipped: u64,
    logged_lost: u64,
    stats: RecorderStats,
}

impl Recorder {
    /// A recorder of `scenario` logging to `rec`; full trajectories for every `every`-th episode
    /// and the last round.
    pub fn new(rec: RecordingStream, scenario: &Scenario, every: u64) -> Self {
        let arenas = scenario.run.arenas;
        let rounds = if scenario.run.training { scenario.train.episodes.div_ceil(arenas) } else { scenario.run.episodes };
        Self {
            rec,
            p: scenario.herding.clone(),
            arenas,
            last_round: rounds.saturating_sub(1) as u64,
            every: every.max(1),
            j0: vec![f64::NAN; arenas],
            columns: (0..arenas).map(|_| ArenaColumns::new(scenario.herding.leaders)).collect(),
            run_columns: RunColumns::default(),
            last_metrics: None,
            learner_episodes: None,
            learner_done: false,
            round_max_latency: 0.0,
            run_flushed: Instant::now(),
            buffered: 0,
            oldest_buffered: None,
            episode_ended: false,
            recent: VecDeque::new(),
            last_seen: None,
            newest_commanded: None,
            pending: vec![],
            logged_skipped: 0,
            logged_lost: 0,
            stats: RecorderStats::default(),
        }
    }

    /// What was recorded so far.
    pub fn stats(&self) -> RecorderStats {
        self.stats.clone()
    }

    /// The recording stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// True when the episode of arena `a` in `round` gets full trajectories.
    pub fn traced(&self, round: u64, a: usize) -> bool {
        let episode = round * self.arenas as u64 + a as u64;
        episode.is_multiple_of(self.every) || round >= self.last_round
    }

    /// Logs the recording's name, the static scene (the scenario text; per arena its placement,
    /// walls, anchor, success circle and start regions, and the static looks of the robots,
    /// graph and headings) and the viewer layout.
    pub fn log_static(&self, name: &str, scenario_toml: &str) -> rerun::RecordingStreamResult<()> {
        let rec = &self.rec;
        let p = &self.p;
        rec.send_recording_name(name)?;
        rec.log_static("scenario", &rerun::TextDocument::new(scenario_toml))?;
        let (w, h) = (p.width, p.height);
        let r = p.robot_radius as f32;
        for a in 0..self.arenas {
            // arena frame -> view: side by side, y up (rerun's 2D views have y down)
            let dx = a as f64 * (w + ARENA_GAP);
            rec.log_static(paths::arena(a), &rerun::Transform3D::from_translation_scale([dx as f32, h as f32, 0.0], [1.0, -1.0, 1.0]))?;
            let rect = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [0.0, 0.0]].map(pt);
            rec.log_static(format!("arena/{a}/walls"), &rerun::LineStrips2D::new([rect]).with_colors([rgb(WALL)]).with_radii([0.012f32]))?;
            rec.log_static(
                format!("arena/{a}/anchor"),
                &rerun::Points2D::new([pt(p.anchor)]).with_colors([rgb(ANCHOR)]).with_radii([0.035f32]),
            )?;
            let circle: Vec<[f32; 2]> = (0..=96)
                .map(|i| {
                    let phi = i as f64 / 96.0 * std::f64::consts::TAU;
                    pt([p.anchor[0] + p.success_radius * phi.cos(), p.anchor[1] + p.success_radius * phi.sin()])
                })
                .filter(|q| q[0] >= 0.0 && q[1] >= 0.0 && f64::from(q[0]) <= w && f64::from(q[1]) <= h)
                .collect();
            rec.log_static(
                format!("arena/{a}/success_radius"),
                &rerun::LineStrips2D::new([circle]).with_colors([rgba([30, 160, 70, 160])]).with_radii([0.005f32]),
            )?;
            for (name, r, c) in [("leaders", &p.leader_start, LEADER), ("followers", &p.follower_start, FOLLOWER)] {
                let size = [r.max[0] - r.min[0], r.max[1] - r.min[1]];
                rec.log_static(
                    format!("arena/{a}/start/{name}"),
                    &rerun::Boxes2D::from_mins_and_sizes([pt(r.min)], [pt(size)])
                        .with_colors([rgba([c[0], c[1], c[2], 90])])
                        .with_radii([0.004f32])
                        .with_labels([format!("{name} start")]),
                )?;
            }
            // the looks that never change; the positions follow as columns
            rec.log_static(paths::leaders(a), &rerun::Points2D::update_fields().with_radii([r]).with_colors([rgb(LEADER)]))?;
            rec.log_static(paths::followers(a), &rerun::Points2D::update_fields().with_radii([r]).with_colors([rgb(FOLLOWER)]))?;
            rec.log_static(paths::graph(a), &rerun::LineStrips2D::update_fields().with_colors([rgba(EDGE)]))?;
            for id in 0..p.leaders {
                rec.log_static(paths::headings(a, id), &rerun::Arrows2D::update_fields().with_show_labels(false))?;
            }
        }
        self.send_blueprint()
    }

    fn send_blueprint(&self) -> rerun::RecordingStreamResult<()> {
        use rerun::blueprint::components::PanelState;
        use rerun::blueprint::{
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
        let layout =
            Horizontal::new([Spatial2DView::new("arenas").with_origin("arena").into(), plots.into()]).with_column_shares([0.62, 0.38]);
        Blueprint::new(layout)
            .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
            .with_time_panel(TimePanel::new().with_timeline("step"))
            .send(&self.rec, BlueprintActivation { make_active: true, make_default: true })
    }

    /// Sets the stream's time for the row-by-row logs (text, counters).
    fn set_times(&self, at: At) {
        self.rec.set_time_sequence("tick", at.tick as i64);
        self.rec.set_time_sequence("step", at.step as i64);
        self.rec.set_time_sequence("episode", at.episode as i64);
        self.rec.set_timestamp_nanos_since_epoch("wall_time", at.wall_ns);
    }

    fn text(&self, at: At, level: &str, line: String) -> rerun::RecordingStreamResult<()> {
        self.set_times(at);
        self.rec.log(paths::LOG, &rerun::TextLog::new(line).with_level(level))
    }

    /// The `step` of a state of `round` at `episode_tick`: each round has T + 1 states (ticks
    /// 0..T-1 and the episode's end), so an episode's end is one step before the next start.
    fn step(&self, round: u64, episode_tick: u32) -> u64 {
        round * (self.p.horizon as u64 + 1) + u64::from(episode_tick)
    }

    /// The states missing between `last` (round, episode tick) and `h`: before the first one
    /// seen, those of its round before it.
    fn missed_since(&self, last: Option<(u64, u32)>, h: &StateHeader) -> u64 {
        match last {
            None => u64::from(h.episode_tick),
            Some((r, t)) => self.step(h.round, h.episode_tick).saturating_sub(self.step(r, t) + 1),
        }
    }

    /// Counts the states missing between the last one seen and `h`.
    fn count_lost(&mut self, h: &StateHeader) {
        self.stats.states_lost += self.missed_since(self.last_seen, h);
        self.last_seen = Some((h.round, h.episode_tick));
    }

    /// Checks a state's version and layout against the scenario.
    fn valid(&self, s: &State) -> bool {
        let h = &s.header;
        h.version == MSG_VERSION
            && h.arenas as usize == self.arenas
            && h.leaders as usize == self.p.leaders
            && h.followers as usize == self.p.followers
            && s.poses.len() >= self.arenas * (self.p.leaders + self.p.followers)
    }

    /// Records a batch of states received at one wake-up, oldest first: the metrics of every
    /// state, and the visual frames of every state of a traced episode; when `behind`, only of
    /// the newest and of episode ends (the others are counted as skipped). Returns true once a
    /// stop state was seen.
    pub fn on_states(&mut self, batch: &[State], behind: bool) -> rerun::RecordingStreamResult<bool> {
        let mut stop = false;
        let newest = batch.len().saturating_sub(1);
        let mut wall = 0;
        for (i, s) in batch.iter().enumerate() {
            wall = s.received_ns;
            self.stats.states += 1;
            if !self.valid(s) {
                self.stats.bad_messages += 1;
                continue;
            }
            if s.header.flags & FLAG_STOP != 0 {
                self.on_stop(&s.header, wall)?;
                stop = true;
                continue;
            }
            self.count_lost(&s.header);
            if s.header.flags & FLAG_EPISODE_END == 0 {
                self.newest_commanded = Some(s.header.tick);
            } else {
                self.episode_ended = true;
            }
            self.record_frame(s, wall, !behind || i == newest || s.header.flags & FLAG_EPISODE_END != 0);
            self.buffered += 1;
            self.oldest_buffered.get_or_insert_with(Instant::now);
        }
        if self.stats.frames_skipped != self.logged_skipped || self.stats.states_lost != self.logged_lost {
            self.log_drop_counts(wall)?;
        }
        for c in std::mem::take(&mut self.pending) {
            self.on_command(&c)?;
        }
        Ok(stop)
    }

    /// Sends the buffered rows when an episode ended, enough rows are buffered, or the oldest
    /// has waited long enough.
    pub fn maybe_flush(&mut self) -> rerun::RecordingStreamResult<()> {
        let due = self.episode_ended || self.buffered >= FLUSH_ROWS || self.oldest_buffered.is_some_and(|t| t.elapsed() >= FLUSH_AFTER);
        if due {
            self.flush()?;
        }
        Ok(())
    }

    /// Sends every buffered row.
    pub fn flush(&mut self) -> rerun::RecordingStreamResult<()> {
        for (a, c) in self.columns.iter_mut().enumerate() {
            c.flush(&self.rec, a)?;
        }
        // the run's series get a row per episode: sent once a second, not at every episode's
        // end (a chunk per row would make a long training run's file ten times larger)
        if self.run_flushed.elapsed() >= RUN_FLUSH_AFTER {
            self.flush_run()?;
        }
        self.buffered = 0;
        self.oldest_buffered = None;
        self.episode_ended = false;
        Ok(())
    }

    /// Sends the run's buffered series.
    fn flush_run(&mut self) -> rerun::RecordingStreamResult<()> {
        self.run_flushed = Instant::now();
        self.run_columns.flush(&self.rec)
    }

    fn log_drop_counts(&mut self, wall: i64) -> rerun::RecordingStreamResult<()> {
        self.rec.set_timestamp_nanos_since_epoch("wall_time", wall);
        self.rec.log("recorder/frames_skipped", &rerun::Scalars::single(self.stats.frames_skipped as f64))?;
        self.rec.log("recorder/states_lost", &rerun::Scalars::single(self.stats.states_lost as f64))?;
        self.logged_skipped = self.stats.frames_skipped;
        self.logged_lost = self.stats.states_lost;
        Ok(())
    }

    fn arena_positions(&self, s: &State, a: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let (nl, nf) = (self.p.leaders, self.p.followers);
        let arena = &s.poses[a * (nl + nf)..(a + 1) * (nl + nf)];
        let leaders = arena[..nl].iter().map(|q| [q.x, q.y]).collect();
        let followers = arena[nl..].iter().map(|q| [q.x, q.y]).collect();
        (leaders, followers)
    }

    /// Records a batch of metrics samples, oldest first: J, chi and the reward of every arena,
    /// the episode starts and ends, the tick latency and the runtime's counters. Metrics are
    /// never skipped; samples that never arrived are counted as `metrics_lost`.
    pub fn on_metrics(&mut self, batch: &[Metrics]) -> rerun::RecordingStreamResult<()> {
        for m in batch {
            self.stats.metrics += 1;
            let (h, runtime) = (&m.header.state, &m.header);
            if h.version != MSG_VERSION {
                self.stats.bad_messages += 1;
                continue;
            }
            if h.flags & FLAG_STOP != 0 {
                continue;
            }
            if h.arenas as usize != self.arenas || m.arenas.len() < self.arenas {
                self.stats.bad_messages += 1;
                continue;
            }
            let pos = self.step(h.round, h.episode_tick);
            self.stats.metrics_lost += self.missed_since(self.last_metrics, h);
            self.last_metrics = Some((h.round, h.episode_tick));
            let wall_ns = m.received_ns;
            let first = At { tick: h.tick, step: pos, episode: h.round * self.arenas as u64, wall_ns };
            // the previous tick's figures; an episode's start repeats the end's (no tick between).
            // Every tick of a round with a traced episode; of the others, the round's largest.
            let traced_round = (0..self.arenas).any(|a| self.traced(h.round, a));
            if h.flags & FLAG_EPISODE_START == 0 && h.tick > 0 {
                let at = At { tick: h.tick - 1, step: pos.saturating_sub(1), ..first };
                let rc = &mut self.run_columns;
                if runtime.prev_latency_us.is_finite() {
                    self.round_max_latency = self.round_max_latency.max(runtime.prev_latency_us);
                    if traced_round {
                        rc.latency.push(at, runtime.prev_latency_us);
                        rc.total.push(at, runtime.prev_total_us);
                    }
                }
                if traced_round {
                    rc.misses.push(at, runtime.deadline_misses as f64);
                    rc.rejected.push(at, runtime.rejected_commands as f64);
                }
            }
            if h.flags & FLAG_EPISODE_END != 0 {
                let rc = &mut self.run_columns;
                rc.round_max.push(first, self.round_max_latency);
                rc.round_misses.push(first, runtime.deadline_misses as f64);
                self.round_max_latency = 0.0;
            }
            for a in 0..self.arenas {
                let at = At { episode: h.round * self.arenas as u64 + a as u64, ..first };
                let v = m.arenas[a];
                if h.flags & FLAG_EPISODE_START != 0 {
                    self.stats.episodes_started += 1;
                    self.j0[a] = v.j;
                    let line = format!(
                        "episode {} (round {}, arena {a}) starts at tick {}: J(0) = {:.4}, chi(0) = {:.2}",
                        at.episode, h.round, h.tick, v.j, v.chi
                    );
                    self.text(at, rerun::TextLogLevel::INFO, line)?;
                }
                // per tick in traced episodes; every episode gets its outcome below
                if self.traced(h.round, a) {
                    let cols = &mut self.columns[a];
                    cols.j.push(at, v.j);
                    cols.chi.push(at, v.chi);
                    if v.reward.is_finite() {
                        cols.reward.push(at, v.reward);
                    }
                }
                if h.flags & FLAG_EPISODE_END != 0 {
                    let rc = &mut self.run_columns;
                    rc.j_ratio.push(at, v.j / self.j0[a]);
                    rc.chi_end.push(at, v.chi);
                    rc.success.push(at, if v.chi == 1.0 { 1.0 } else { 0.0 });
                    let line = format!(
                        "episode {} (round {}, arena {a}) ends at tick {}: J(T) = {:.4}, chi(T) = {:.2}{}",
                        at.episode,
                        h.round,
                        h.tick,
                        v.j,
                        v.chi,
                        if v.chi == 1.0 { ", herded" } else { "" }
                    );
                    self.text(at, rerun::TextLogLevel::INFO, line)?;
                }
            }
            if h.flags & FLAG_EPISODE_END != 0 {
                self.episode_ended = true;
            }
            self.buffered += 1;
            self.oldest_buffered.get_or_insert_with(Instant::now);
        }
        Ok(())
    }

    /// Records the learner's progress: its loss, the return of the episode it fitted, the mean
    /// return of the last 100 and the weights version, on the `episode` timeline (episodes
    /// fitted). A repeat of the last version is skipped.
    pub fn on_progress(&mut self, p: &LearnerProgress, wall_ns: i64) -> rerun::RecordingStreamResult<()> {
        if p.version != MSG_VERSION {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        self.learner_done |= p.done != 0;
        if p.episodes == 0 || self.learner_episodes.is_some_and(|e| e >= p.episodes) {
            return Ok(());
        }
        self.learner_episodes = Some(p.episodes);
        self.stats.learner_updates += 1;
        let rec = &self.rec;
        rec.reset_time();
        rec.set_time_sequence("episode", p.episodes as i64);
        rec.set_timestamp_nanos_since_epoch("wall_time", wall_ns);
        rec.log("learner/loss", &rerun::Scalars::single(p.loss))?;
        rec.log("learner/return", &rerun::Scalars::single(p.last_return))?;
        rec.log("learner/mean_return", &rerun::Scalars::single(p.mean_return))?;
        rec.log("learner/weights_version", &rerun::Scalars::single(p.episodes as f64))?;
        rec.reset_time();
        Ok(())
    }

    /// Records a supervisor event as a text line on the `wall_time` timeline.
    pub fn on_event(&mut self, e: &SupervisorEvent) -> rerun::RecordingStreamResult<()> {
        if e.version != MSG_VERSION {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        self.stats.events += 1;
        let level = match e.level {
            EVENT_ERROR => rerun::TextLogLevel::ERROR,
            EVENT_WARN => rerun::TextLogLevel::WARN,
            _ => rerun::TextLogLevel::INFO,
        };
        let rec = &self.rec;
        rec.reset_time();
        rec.set_timestamp_nanos_since_epoch("wall_time", e.wall_ns);
        let line = format!("[{} {} pid {}] {}: {}", e.role(), e.id, e.pid, e.kind(), e.text());
        rec.log(paths::SUPERVISOR, &rerun::TextLog::new(line).with_level(level))?;
        rec.reset_time();
        Ok(())
    }

    fn record_frame(&mut self, s: &State, wall_ns: i64, draw: bool) {
        let h = &s.header;
        let step = self.step(h.round, h.episode_tick);
        let mut frame = Frame { tick: h.tick, step, wall_ns, leaders: vec![None; self.arenas], got: vec![false; self.p.leaders] };
        for a in 0..self.arenas {
            if !self.traced(h.round, a) {
                continue;
            }
            if !draw {
                self.stats.frames_skipped += 1;
                continue;
            }
            let at = At { tick: h.tick, step, episode: h.round * self.arenas as u64 + a as u64, wall_ns };
            let (leaders, followers) = self.arena_positions(s, a);
            let edges = graph_edges(&leaders, &followers, self.p.delta);
            let cols = &mut self.columns[a];
            cols.leaders.push(at, leaders.iter().copied().map(pt));
            cols.followers.push(at, followers.iter().copied().map(pt));
            cols.graph.push(at, edges.iter().map(|&(j, i)| ([pt(followers[j]), pt(leaders[i])], edge_radius(followers[j], leaders[i]))));
            self.stats.frames += 1;
            // the episode end expects no command: its tick belongs to the next round's start
            if h.flags & FLAG_EPISODE_END == 0 {
                frame.leaders[a] = Some((at.episode, leaders));
            }
        }
        if frame.leaders.iter().any(Option::is_some) {
            self.recent.retain(|f| f.tick != frame.tick);
            self.recent.push_back(frame);
            while self.recent.len() > RECENT_FRAMES {
                if let Some(old) = self.recent.pop_front() {
                    self.stats.heading_sets_missing += old.missing();
                }
            }
        }
    }

    /// Records a leader's candidate headings for the frame of the command's tick, coloured by
    /// the values its policy gave them. Followers' commands, greetings and commands of ticks
    /// whose frame was not drawn are ignored.
    pub fn on_command(&mut self, c: &Command) -> rerun::RecordingStreamResult<()> {
        if c.header.tick == HELLO_TICK || c.header.robot as usize >= self.p.leaders {
            return Ok(());
        }
        if c.header.version != MSG_VERSION || (c.header.arenas as usize) < self.arenas || self.arenas > MAX_ARENAS {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        let found = self.recent.binary_search_by_key(&c.header.tick, |f| f.tick).ok();
        let Some(frame) = found.and_then(|k| self.recent.get_mut(k)) else {
            // a command can overtake the state it answers (it arrived while the states were
            // being drained): keep it for the next batch; one whose frame was not drawn is dropped
            if self.newest_commanded.is_none_or(|t| c.header.tick > t) && self.pending.len() < 4 * self.p.leaders {
                self.pending.push(*c);
            }
            return Ok(());
        };
        let id = c.header.robot as usize;
        if std::mem::replace(&mut frame.got[id], true) {
            return Ok(()); // a second command of this leader for this tick
        }
        let len = self.p.leader_speed * self.p.dt;
        for (a, drawn) in frame.leaders.iter().enumerate() {
            let Some((episode, leaders)) = drawn else { continue };
            let l = pt(leaders[id]);
            let values = c.values[a];
            let (lo, hi) =
                values.iter().filter(|v| v.is_finite()).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            // a policy without values (drive, random, plan) still shows its eight choices and the one taken
            let valued = lo <= hi;
            let arrows = (0..8).filter(|&k| !valued || values[k].is_finite()).map(|k| {
                let d = model::heading_dir(k);
                let chosen = c.heading[a] == k as i32;
                let v = values[k];
                Arrow {
                    origin: l,
                    vector: pt([d[0] * len, d[1] * len]),
                    colour: match (valued, chosen) {
                        (true, _) => value_colour(if hi > lo { (v - lo) / (hi - lo) } else { 0.5 }),
                        (false, true) => LEADER,
                        (false, false) => NO_VALUE,
                    },
                    radius: if chosen { 0.011 } else { 0.005 },
                    label: if valued { format!("{k}: {v:.4}") } else { format!("{k}") },
                }
            });
            let arrows: Vec<Arrow> = arrows.collect();
            if !arrows.is_empty() {
                self.columns[a].headings[id]
                    .push(At { tick: c.header.tick, step: frame.step, episode: *episode, wall_ns: frame.wall_ns }, arrows);
                self.stats.heading_sets += 1;
            }
        }
        Ok(())
    }

    fn on_stop(&mut self, h: &StateHeader, wall_ns: i64) -> rerun::RecordingStreamResult<()> {
        self.stats.stopped = true;
        // the stop header carries no round: it follows the last episode seen
        let (round, step) = self.last_seen.map_or((0, 0), |(r, t)| (r, self.step(r, t) + 1));
        let at = At { tick: h.tick, step, episode: round * self.arenas as u64 + self.arenas as u64 - 1, wall_ns };
        self.text(at, rerun::TextLogLevel::INFO, format!("the world stops at tick {}", h.tick))
    }

    /// Sends what is buffered, logs the summary, flushes and closes the recording; returns the
    /// statistics.
    pub fn finish(mut self) -> RecorderStats {
        if let Err(e) = self.flush().and_then(|_| self.flush_run()) {
            eprintln!("swarm-recorder: sending the last rows: {e}");
        }
        self.stats.heading_sets_missing += self.recent.drain(..).map(|f| f.missing()).sum::<u64>();
        let mut s = self.stats.clone();
        let level = if s.frames_skipped + s.states_lost + s.states_dropped + s.metrics_lost > 0 {
            rerun::TextLogLevel::WARN
        } else {
            rerun::TextLogLevel::INFO
        };
        let wall = wall_ns();
        let _ = self.log_drop_counts(wall);
        let line = format!(
            "recorder summary: {} metrics samples, {} lost; {} states, {} frames drawn, {} frames skipped (recorder behind), {} states lost (buffer overflow), {} states dropped (backlog full), {} heading sets, {} missing, {} learner updates, {} supervisor events, {} bad messages{}",
            s.metrics,
            s.metrics_lost,
            s.states,
            s.frames,
            s.frames_skipped,
            s.states_lost,
            s.states_dropped,
            s.heading_sets,
            s.heading_sets_missing,
            s.learner_updates,
            s.events,
            s.bad_messages,
            if s.stopped { "" } else { "; no stop state seen" }
        );
        self.rec.set_timestamp_nanos_since_epoch("wall_time", wall);
        let _ = self.rec.log(paths::LOG, &rerun::TextLog::new(line).with_level(level));
        if let Err(e) = self.rec.flush_with_timeout(Duration::from_secs(10)) {
            eprintln!("swarm-recorder: flushing the recording: {e}");
            s.flush_error = Some(e.to_string());
        }
        self.rec.disconnect();
        s
    }
}

/// The recorder's ports: subscribers only, to services the world (and the learner and the
/// supervisor) publish for it and that it polls; nothing of the tick's own exchange, so the
/// world never waits for it and its wake-ups do not follow the ticks.
pub struct Ports {
    /// A copy of every state.
    pub frames: FramesSubscriber,
    /// The leaders' accepted commands of every tick.
    pub headings: HeadingsSubscriber,
    /// The world's metrics of every state.
    pub metrics: MetricsSubscriber,
    /// The learner's progress (training runs).
    pub progress: Option<ProgressSubscriber>,
    /// The supervisor's events (when a supervisor started the run).
    pub events: Option<EventSubscriber>,
    /// The frames service, to see whether the world is still there.
    frames_service: ipc::FramesService,
}

impl Ports {
    /// True while the world's frames publisher exists.
    pub fn world_alive(&self) -> bool {
        self.frames_service.dynamic_config().number_of_publishers() > 0
    }
}

/// Opens the world's `frames`, `headings` and `metrics` services (waiting up to `timeout` for
/// the world to create them), in a training run the learner's `progress` (waiting as long), and
/// the supervisor's `events` when there is one.
pub fn open_ports(node: &Node<Svc>, names: &ServiceNames, training: bool, timeout: Duration) -> Result<Ports, IpcError> {
    let (frames, frames_service) = ipc::frames_subscriber(node, names, timeout)?;
    let headings = ipc::headings_subscriber(node, names, timeout)?;
    let metrics = ipc::metrics_subscriber(node, names, timeout)?;
    let progress = if training { Some(ipc::progress_subscriber_wait(node, names, timeout)?) } else { None };
    // the supervisor creates its events before it starts any process: there or never
    let events = ipc::event_subscriber(node, names, Duration::ZERO).ok();
    Ok(Ports { frames, headings, metrics, progress, events, frames_service })
}

/// The leaders' commands of one headings sample, as the commands they were (a leader whose
/// command missed the tick has none).
pub fn commands_of(h: &StateHeader, headings: &[LeaderHeading]) -> Vec<Command> {
    let mut out: Vec<Command> = vec![];
    for l in headings {
        if l.heading < 0 && l.values.iter().all(|v| !v.is_finite()) {
            continue;
        }
        let a = l.arena as usize;
        if a >= MAX_ARENAS {
            continue;
        }
        let k = match out.iter().position(|c| c.header.robot == l.robot) {
            Some(k) => k,
            None => {
                out.push(Command::new(l.robot, h.tick, h.arenas));
                out.len() - 1
            }
        };
        out[k].heading[a] = l.heading;
        out[k].values[a] = l.values;
    }
    out
}

fn on_path(exe: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(exe)).find(|p| p.is_file()))
}

fn proxy_uri(url: &str) -> Result<re_uri::ProxyUri, String> {
    url.parse::<re_uri::ProxyUri>()
        .map_err(|e| format!("--connect {url}: not a rerun proxy URL ({e}); expected e.g. {DEFAULT_CONNECT_URL}"))
}

/// Where to stream besides the file: `--connect`'s URL, or the viewer `--viewer` spawns from
/// the `rerun` on PATH (none when there is none: the file only, and how to open it is printed).
pub fn viewer_url(args: &Args) -> Result<Option<String>, String> {
    if !args.viewer {
        return Ok(args.connect.clone());
    }
    if on_path("rerun").is_none() {
        eprintln!(
            "swarm-recorder: no `rerun` binary on PATH, recording to the file only; open it with: rerun {}",
            args.out_path().display()
        );
        return Ok(args.connect.clone());
    }
    let info = rerun::spawn(&rerun::SpawnOptions::default()).map_err(|e| format!("cannot spawn the rerun viewer: {e}"))?;
    Ok(Some(format!("rerun+http://127.0.0.1:{}/proxy", info.port)))
}

/// The recording stream of `args`: always the file, plus the viewer at `url`.
pub fn open_stream(args: &Args, recording_id: &str, url: Option<&str>) -> Result<RecordingStream, String> {
    let out = args.out_path();
    let builder = rerun::RecordingStreamBuilder::new("swarm").recording_id(recording_id);
    let file = rerun::sink::FileSink::new(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let rec = match url {
        Some(url) => builder.set_sinks((file, rerun::sink::GrpcSink::new(proxy_uri(url)?))),
        None => builder.set_sinks((file,)),
    };
    rec.map_err(|e| format!("cannot start the recording: {e}"))
}

/// Why the recorder loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The world sent its stop state.
    Stop,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The world's publisher is gone without a stop state.
    WorldGone,
    /// The process that started the recorder is gone.
    Orphaned,
}

/// Runs the recorder of `args` to the end; returns how it ended and what it recorded.
pub fn run(args: &Args) -> Result<(Ending, RecorderStats), String> {
    let scenario_path = args.run_dir.join("scenario.toml");
    let scenario = Scenario::load(Some(&scenario_path)).map_err(|e| e.to_string())?;
    let scenario_toml = std::fs::read_to_string(&scenario_path).unwrap_or_default();
    let ns = Namespace::new(&args.ns).map_err(|e| e.to_string())?;
    let node = ns.node("recorder").map_err(|e| e.to_string())?;
    let names = ServiceNames::new(args.prefix.clone());
    let training = scenario.run.training;
    let ports = open_ports(&node, &names, training, Duration::from_millis(args.startup_timeout_ms)).map_err(|e| e.to_string())?;
    // the viewer is started from this thread: the recording thread's low priority would pass to it
    let url = viewer_url(args)?;
    let backlog = std::sync::Arc::new(Backlog::default());
    let (tx, rx) = std::sync::mpsc::channel::<Wake>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let worker = {
        let (args, backlog) = (args.clone(), backlog.clone());
        std::thread::Builder::new()
            .name("recording".into())
            .spawn(move || recording_thread(&args, url.as_deref(), &scenario, &scenario_toml, &backlog, &rx, &ready_tx))
            .map_err(|e| format!("cannot start the recording thread: {e}"))?
    };
    // the recording thread opened the stream (or failed to)
    if let Ok(Err(e)) | Err(e) = ready_rx.recv().map_err(|e| e.to_string()) {
        drop(tx);
        let _ = worker.join();
        return Err(e);
    }
    {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{READY_LINE} to {} (recording {})", args.prefix, args.out_path().display());
        let _ = out.flush();
    }
    if let Some(f) = &args.ready_file {
        if let Err(e) = std::fs::write(f, b"") {
            eprintln!("swarm-recorder: cannot write {}: {e}", f.display());
        }
    }
    let ending = drain(&node, &ports, training, &backlog, &tx);
    drop(tx);
    let stats = worker.join().map_err(|_| "the recording thread panicked".to_string())?;
    let ending = ending?;
    let stats_path = args.out_path().with_extension("stats.json");
    let mut json = stats.to_json();
    json["ending"] = serde_json::Value::String(format!("{ending:?}"));
    json["cpu_ms"] = serde_json::json!((cpu_ms() * 10.0).round() / 10.0);
    if let Err(e) = std::fs::write(&stats_path, format!("{json:#}\n")) {
        eprintln!("swarm-recorder: cannot write {}: {e}", stats_path.display());
    }
    Ok((ending, stats))
}

/// CPU time this process used so far (every thread, user and system), milliseconds.
pub fn cpu_ms() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return f64::NAN;
    }
    let ms = |t: libc::timeval| t.tv_sec as f64 * 1e3 + t.tv_usec as f64 / 1e3;
    ms(u.ru_utime) + ms(u.ru_stime)
}

/// What the draining thread hands over: the states and commands of one or more wake-ups.
#[derive(Default)]
struct Wake {
    states: Vec<State>,
    commands: Vec<Command>,
    metrics: Vec<Metrics>,
    progress: Vec<(LearnerProgress, i64)>,
    events: Vec<SupervisorEvent>,
    bytes: usize,
}

impl Wake {
    fn is_empty(&self) -> bool {
        self.states.is_empty() && self.commands.is_empty() && self.metrics.is_empty() && self.progress.is_empty() && self.events.is_empty()
    }
}

/// What was handed over and not yet recorded.
#[derive(Default)]
struct Backlog {
    states: AtomicUsize,
    bytes: AtomicUsize,
    /// States dropped because the backlog was full.
    dropped: AtomicU64,
}

/// Most bytes of states and commands waiting for the recording thread; beyond it the draining
/// thread drops what it receives (and counts it).
const MAX_BACKLOG_BYTES: usize = 256 << 20;
/// With more states than this waiting, the recording thread draws only the newest frame of each
/// hand-over (and every episode end) to catch up; the metrics of every state are still recorded.
const SKIP_BACKLOG: usize = 1024;
/// The draining thread hands over at most this many states at once...
const HANDOFF_STATES: usize = 32;
/// ...and at least this often while states come in (so the recording thread, and a live viewer,
/// lag little): one hand-over wakes the recording thread once, not once per tick.
const HANDOFF_AFTER: Duration = Duration::from_millis(20);

/// The draining thread (the process's main thread, at its normal priority): blocks on the state
/// event, copies every state and leader command out of shared memory and hands them over. It
/// does nothing else, so it keeps up with the world and the subscriber buffers never overflow.
fn drain(node: &Node<Svc>, ports: &Ports, training: bool, backlog: &Backlog, tx: &std::sync::mpsc::Sender<Wake>) -> Result<Ending, String> {
    let hand_over = |wake: Wake, force: bool| -> Result<(), String> {
        if backlog.bytes.load(Ordering::Relaxed) + wake.bytes > MAX_BACKLOG_BYTES && !force {
            // visual frames only: the metrics, progress and events of the wake are kept
            backlog.dropped.fetch_add(wake.states.len() as u64, Ordering::Relaxed);
            let kept = Wake { metrics: wake.metrics, progress: wake.progress, events: wake.events, ..Wake::default() };
            return tx.send(kept).map_err(|_| "the recording thread stopped".to_string());
        }
        backlog.states.fetch_add(wake.states.len(), Ordering::Relaxed);
        backlog.bytes.fetch_add(wake.bytes, Ordering::Relaxed);
        tx.send(wake).map_err(|_| "the recording thread stopped".to_string())
    };
    let mut seen_world = false;
    let parent = std::os::unix::process::parent_id();
    let mut out = Wake::default();
    let mut since = Instant::now();
    let mut stopped_at: Option<Instant> = None;
    let mut learner_done = false;
    let ending = loop {
        // polled, not woken by the ticks: the recorder does not compete with the robots for a
        // core at the moment a state goes out; a signal ends the loop after one last pass over
        // what is waiting in shared memory
        let _ = node.wait(POLL);
        let terminated = ipc::terminated(node);
        let before = out.states.len();
        // the headings first: the world publishes a tick's headings after its frame, so the
        // frame of every heading taken is taken too; the metrics after the frames: the world
        // publishes a state's metrics before the state
        while let Some(sample) = ports.headings.receive().map_err(|e| format!("receiving the headings: {e:?}"))? {
            let cmds = commands_of(sample.user_header(), sample.payload());
            out.bytes += cmds.len() * std::mem::size_of::<Command>();
            out.commands.extend(cmds);
        }
        while let Some(sample) = ports.frames.receive().map_err(|e| format!("receiving the frames: {e:?}"))? {
            out.bytes += std::mem::size_of::<State>() + std::mem::size_of_val(sample.payload());
            out.states.push(State { header: *sample.user_header(), poses: sample.payload().to_vec(), received_ns: wall_ns() });
        }
        while let Some(sample) = ports.metrics.receive().map_err(|e| format!("receiving the metrics: {e:?}"))? {
            out.metrics.push(Metrics { header: *sample.user_header(), arenas: sample.payload().to_vec(), received_ns: wall_ns() });
        }
        if let Some(sub) = &ports.progress {
            while let Some(sample) = sub.receive().map_err(|e| format!("receiving the learner's progress: {e:?}"))? {
                learner_done |= sample.payload().done != 0;
                out.progress.push((*sample.payload(), wall_ns()));
            }
        }
        if let Some(sub) = &ports.events {
            while let Some(sample) = sub.receive().map_err(|e| format!("receiving supervisor events: {e:?}"))? {
                out.events.push(*sample.payload());
            }
        }
        let new = &out.states[before..];
        let got_states = !new.is_empty();
        if new.iter().any(|s| s.header.flags & FLAG_STOP != 0) {
            stopped_at.get_or_insert_with(Instant::now);
        }
        // a training run's last episodes are fitted after the world's stop: wait for them
        let done = stopped_at.is_some_and(|t| !training || learner_done || t.elapsed() > LEARNER_GRACE);
        let episode_end = new.iter().any(|s| s.header.flags & FLAG_EPISODE_END != 0);
        if out.is_empty() {
            since = Instant::now();
        } else if done || terminated || episode_end || out.states.len() >= HANDOFF_STATES || since.elapsed() >= HANDOFF_AFTER {
            hand_over(std::mem::take(&mut out), done || terminated)?;
            since = Instant::now();
        }
        if terminated {
            break Ending::Terminated;
        }
        if done {
            break Ending::Stop;
        }
        let alive = ports.world_alive();
        seen_world |= alive;
        if seen_world && !alive && !got_states && stopped_at.is_none() {
            break Ending::WorldGone;
        }
        if std::os::unix::process::parent_id() != parent {
            break Ending::Orphaned;
        }
    };
    if !out.is_empty() {
        hand_over(out, true)?;
    }
    Ok(ending)
}

/// How often the draining thread takes what the run published.
pub const POLL: Duration = Duration::from_millis(10);

/// How long after the world's stop a training run's recorder waits for the learner's last
/// progress.
const LEARNER_GRACE: Duration = Duration::from_secs(120);

/// The recording thread (at `--priority`, and so are the threads rerun starts from it): opens
/// the stream, records every wake-up handed over, and closes the recording when the draining
/// thread hangs up.
fn recording_thread(
    args: &Args,
    url: Option<&str>,
    scenario: &Scenario,
    scenario_toml: &str,
    backlog: &Backlog,
    rx: &std::sync::mpsc::Receiver<Wake>,
    ready: &std::sync::mpsc::Sender<Result<(), String>>,
) -> RecorderStats {
    if let Err(e) = set_priority(args.priority) {
        eprintln!("swarm-recorder: {e}; recording at the priority it was started with");
    }
    let opened = open_stream(args, &args.prefix, url).and_then(|rec| {
        let recorder = Recorder::new(rec, scenario, args.trajectory_every);
        let name = args.prefix.rsplit('/').next().unwrap_or(&args.prefix);
        recorder.log_static(name, scenario_toml).map_err(|e| e.to_string())?;
        Ok(recorder)
    });
    let mut recorder = match opened {
        Ok(r) => {
            let _ = ready.send(Ok(()));
            r
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return RecorderStats::default();
        }
    };
    loop {
        match rx.recv_timeout(FLUSH_AFTER) {
            Ok(wake) => {
                let behind = backlog.states.fetch_sub(wake.states.len(), Ordering::Relaxed) > SKIP_BACKLOG;
                backlog.bytes.fetch_sub(wake.bytes, Ordering::Relaxed);
                let logged = recorder.on_metrics(&wake.metrics).and_then(|_| recorder.on_states(&wake.states, behind)).and_then(|_| {
                    for c in &wake.commands {
                        recorder.on_command(c)?;
                    }
                    for (p, wall) in &wake.progress {
                        recorder.on_progress(p, *wall)?;
                    }
                    for e in &wake.events {
                        recorder.on_event(e)?;
                    }
                    Ok(())
                });
                if let Err(e) = logged {
                    eprintln!("swarm-recorder: logging to rerun: {e}");
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if let Err(e) = recorder.maybe_flush() {
            eprintln!("swarm-recorder: logging to rerun: {e}");
        }
    }
    // the draining thread has hung up: its count is final
    recorder.stats.states_dropped = backlog.dropped.load(Ordering::Relaxed);
    recorder.finish()
}

/// The entry point of `swarm-recorder`: parses the arguments and runs; the process exit code.
pub fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok((ending, stats)) => {
            println!("swarm-recorder: {ending:?}; {}", stats.to_json());
            if matches!(ending, Ending::WorldGone | Ending::Orphaned) {
                eprintln!("swarm-recorder: the run went away without a stop state ({ending:?}); the recording is complete up to then");
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("swarm-recorder: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The default recording file of a run folder.
pub fn default_recording(run_dir: &Path) -> PathBuf {
    run_dir.join("recording.rrd")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(arenas: usize, episodes: usize) -> Scenario {
        let text = format!("[herding]\nleaders = 1\nfollowers = 2\nhorizon = 5\n[run]\narenas = {arenas}\nepisodes = {episodes}\n");
        Scenario::from_toml(&text, "test").unwrap()
    }

    fn state(s: &Scenario, tick: u64, round: u64, episode_tick: u32, flags: u32) -> State {
        let p = &s.herding;
        let n = s.run.arenas * (p.leaders + p.followers);
        let header = StateHeader {
            version: MSG_VERSION,
            flags,
            tick,
            round,
            episode_tick,
            arenas: s.run.arenas as u32,
            leaders: p.leaders as u32,
            followers: p.followers as u32,
        };
        State { header, poses: (0..n).map(|i| Pose { x: 0.5 + 0.1 * i as f64, y: 0.5 }).collect(), received_ns: tick as i64 * 1000 }
    }

    fn recorder(s: &Scenario, every: u64) -> Recorder {
        let (rec, _storage) = rerun::RecordingStreamBuilder::new("test").memory().unwrap();
        Recorder::new(rec, s, every)
    }

    #[test]
    fn colours_run_from_low_to_high() {
        assert_eq!(value_colour(0.0), [68, 1, 84]);
        assert_eq!(value_colour(1.0), [253, 231, 37]);
        assert_eq!(value_colour(f32::NAN), value_colour(0.5));
    }

    #[test]
    fn graph_links_pairs_within_delta() {
        let e = graph_edges(&[[0.0, 0.0], [3.0, 0.0]], &[[1.0, 0.0], [2.9, 0.0]], 1.5);
        assert_eq!(e, vec![(0, 0), (1, 1)]);
        assert_eq!(edge_radius([0.0, 0.0], [1.5, 0.0]), 0.001);
        assert_eq!(edge_radius([0.0, 0.0], [0.1, 0.0]), 0.01);
    }

    #[test]
    fn every_kth_episode_and_the_last_round_are_traced() {
        let s = scenario(2, 3);
        let r = recorder(&s, 2);
        // episodes 0 1 | 2 3 | 4 5 (last round)
        let traced: Vec<bool> = (0..3).flat_map(|round| (0..2).map(move |a| (round, a))).map(|(round, a)| r.traced(round, a)).collect();
        assert_eq!(traced, [true, false, true, false, true, true]);
    }

    #[test]
    fn behind_it_logs_every_metric_but_draws_the_newest_and_the_episode_end() {
        let s = scenario(1, 2);
        let mut r = recorder(&s, 1);
        r.on_states(&[state(&s, 0, 0, 0, FLAG_EPISODE_START)], true).unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (1, 0));
        // three pending: 1 and 2 skipped, 3 (the newest) drawn
        r.on_states(&[state(&s, 1, 0, 1, 0), state(&s, 2, 0, 2, 0), state(&s, 3, 0, 3, 0)], true).unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (2, 2));
        // the episode end and the next start arrive together: both drawn
        r.on_states(&[state(&s, 4, 0, 4, 0), state(&s, 5, 0, 5, FLAG_EPISODE_END), state(&s, 5, 1, 0, FLAG_EPISODE_START)], true).unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (4, 3));
        assert_eq!(r.stats().states_lost, 0);
        // a gap: ticks 1..3 of round 1 never arrived
        r.on_states(&[state(&s, 9, 1, 4, 0)], true).unwrap();
        assert_eq!(r.stats().states_lost, 3);
        // not behind: every frame is drawn
        r.on_states(&[state(&s, 10, 1, 5, FLAG_EPISODE_END), state(&s, 10, 2, 0, FLAG_EPISODE_START), state(&s, 11, 2, 1, 0)], false)
            .unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (8, 3));
        let stop = r.on_states(&[state(&s, 12, 0, 0, FLAG_STOP)], false).unwrap();
        assert!(stop);
        assert_eq!(r.finish().states, 12);
    }

    fn metrics(s: &Scenario, tick: u64, round: u64, episode_tick: u32, flags: u32, j: f64) -> Metrics {
        let state =
            StateHeader { version: MSG_VERSION, flags, tick, round, episode_tick, arenas: s.run.arenas as u32, ..Default::default() };
        let header =
            MetricsHeader { state, prev_latency_us: if tick == 0 { f64::NAN } else { 100.0 }, prev_total_us: 150.0, ..Default::default() };
        let reward = if flags & FLAG_EPISODE_START != 0 { f64::NAN } else { 0.01 };
        Metrics { header, arenas: vec![ArenaMetrics { j, chi: 0.5, reward }; s.run.arenas], received_ns: 0 }
    }

    #[test]
    fn metrics_are_all_recorded_and_gaps_counted() {
        let s = scenario(2, 2); // horizon 5: 6 samples a round
        let mut r = recorder(&s, 1);
        let mut batch: Vec<Metrics> =
            (0..5).map(|t| metrics(&s, t, 0, t as u32, if t == 0 { FLAG_EPISODE_START } else { 0 }, 1.0)).collect();
        batch.push(metrics(&s, 5, 0, 5, FLAG_EPISODE_END, 0.5));
        batch.push(metrics(&s, 5, 1, 0, FLAG_EPISODE_START, 1.0));
        r.on_metrics(&batch).unwrap();
        assert_eq!((r.stats().metrics, r.stats().metrics_lost, r.stats().episodes_started), (7, 0, 4));
        // per arena: J every sample, the reward everywhere but the starts
        assert_eq!((r.columns[0].j.len(), r.columns[1].chi.len(), r.columns[0].reward.len()), (7, 7, 5));
        // the tick latency of ticks 0..4 (the starts repeat the end's), one episode end per arena
        assert_eq!((r.run_columns.latency.len(), r.run_columns.misses.len(), r.run_columns.j_ratio.len()), (5, 5, 2));
        // ticks 1 and 2 of round 1 never arrived
        r.on_metrics(&[metrics(&s, 8, 1, 3, 0, 1.0)]).unwrap();
        assert_eq!(r.stats().metrics_lost, 2);
        // another version is refused and counted
        let mut bad = metrics(&s, 9, 1, 4, 0, 1.0);
        bad.header.state.version += 1;
        r.on_metrics(&[bad]).unwrap();
        assert_eq!((r.stats().bad_messages, r.stats().metrics), (1, 9));
    }

    #[test]
    fn learner_progress_is_recorded_once_per_version() {
        let s = scenario(1, 1);
        let mut r = recorder(&s, 1);
        let p = |episodes, done| LearnerProgress { version: MSG_VERSION, episodes, done, loss: 0.1, ..Default::default() };
        for (e, d) in [(0, 0), (1, 0), (2, 0), (2, 0), (3, 1)] {
            r.on_progress(&p(e, d), 0).unwrap();
        }
        assert_eq!(r.stats().learner_updates, 3);
        assert!(r.learner_done);
        r.on_event(&SupervisorEvent::new(EVENT_WARN, "follower", 3, 99, "exited", "follower 3 (pid 99) ended with signal 9")).unwrap();
        assert_eq!(r.stats().events, 1);
    }

    #[test]
    fn commands_draw_headings_even_when_they_overtake_their_state() {
        let s = scenario(1, 1);
        let mut r = recorder(&s, 1);
        r.on_states(&[state(&s, 0, 0, 0, FLAG_EPISODE_START)], false).unwrap();
        let mut c = Command::new(0, 0, 1);
        c.values[0] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, f32::NAN];
        c.heading[0] = 6;
        r.on_command(&c).unwrap();
        assert_eq!(r.stats().heading_sets, 1);
        // the command of tick 1 before its state
        c.header.tick = 1;
        r.on_command(&c).unwrap();
        assert_eq!(r.stats().heading_sets, 1);
        r.on_states(&[state(&s, 1, 0, 1, 0)], false).unwrap();
        assert_eq!(r.stats().heading_sets, 2);
        // followers and greetings are not drawn
        r.on_command(&Command::new(1, 1, 1)).unwrap();
        r.on_command(&Command::new(0, HELLO_TICK, 0)).unwrap();
        assert_eq!(r.stats().heading_sets, 2);
        assert_eq!(r.stats().bad_messages, 0);
    }
}
