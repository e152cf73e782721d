//! The rerun recorder of a swarm run: a process that subscribes to the run's services (the
//! world's `frames`, `headings` and `metrics`, the learner's `progress` and the supervisor's `events`)
//! and records the arenas, the robots, the delta-disk graph, the leaders' candidate headings,
//! the task metrics, the runtime's tick latency, the learner's loss and returns and the
//! supervisor's events in a rerun recording.
//!
//! The recorder is off the critical path: it only subscribes and polls, so the world never
//! waits for it. Two threads ([`threads`]):
//!
//! - the draining thread (the main thread, at the priority the process was started with) wakes
//!   every [`POLL`] (it is not woken by the ticks, so it does not compete with the robots for a
//!   core when a state goes out), copies every headings, frames, metrics, progress and events
//!   sample waiting in shared memory out of it ([`ports`]) and hands them over in batches; it
//!   does nothing else, so it keeps up with the world and the `frames` buffer
//!   ([`runtime::msg::frames_depth`] states deep) rarely overflows (states lost anyway are
//!   counted from the gaps in the episode ticks). The metrics come from a service of their
//!   own, [`runtime::msg::METRICS_DEPTH`] samples deep: they survive a stall of that many ticks
//!   (and any loss is counted as `metrics_lost`);
//! - the recording thread (and the threads rerun starts from it) runs at `--priority`, by
//!   default Linux `SCHED_IDLE`: it turns what was handed over into rerun rows ([`record`]),
//!   buffers the rows of the frames, the headings, the metrics and the runtime's series per
//!   entity and sends each entity's rows as one chunk ([`columns`]), which costs rerun a
//!   fraction of logging row by row (text lines, the learner's progress and the recorder's own
//!   counters go row by row).
//!
//! It stops on a state with [`FLAG_STOP`](runtime::msg::FLAG_STOP) (in a training run, once the
//! learner's last progress has come too, or two minutes after the stop at the latest), on
//! SIGINT/SIGTERM, when the world's frames publisher is gone without a stop state or when the process
//! that started it is gone; then it records what was handed over, flushes and closes the
//! recording so the `.rrd` file is complete, and writes `<recording>.stats.json`
//! ([`StatsFile`]).
//!
//! # Modules
//!
//! - [`args`]: the command line, the CPU priority;
//! - [`ports`]: the iceoryx2 subscriptions, and taking what waits in them;
//! - [`threads`]: the draining and the recording thread, what passes between them;
//! - [`record`]: the [`Recorder`], turning states, commands, metrics, progress and events into rows;
//! - [`columns`]: the rows of one entity buffered and sent as one chunk;
//! - [`entities`]: the entity paths, colours and geometry, the static scene, the viewer layout;
//! - [`viewer`]: the recording's sinks (the file, a spawned or a running viewer);
//! - [`stats`]: what the recorder counts, and the statistics file;
//! - [`error`]: why it fails.
//!
//! # Entities
//!
//! | path | archetype | when |
//! |---|---|---|
//! | `scenario` | `TextDocument` (the run's `scenario.toml`) | static |
//! | `arena/<a>` | `Transform3D`: arenas side by side, y up | static |
//! | `arena/<a>/walls` | `LineStrips2D`, the arena rectangle | static |
//! | `arena/<a>/anchor` | `Points2D` | static |
//! | `arena/<a>/success_radius` | `LineStrips2D`, the circle of radius r (inside the arena) | static |
//! | `arena/<a>/start/leaders`, `arena/<a>/start/followers` | `Boxes2D`, the start regions | static |
//! | `arena/<a>/leaders`, `arena/<a>/followers` | `Points2D`: positions per frame; radius (the robot's) and colour static | traced episodes |
//! | `arena/<a>/graph` | `LineStrips2D`: a segment per follower-leader pair within delta, its radius growing with 1/distance | traced episodes |
//! | `arena/<a>/delta` | `LineStrips2D`: every leader's delta-disk, the circle of radius delta around it | traced episodes |
//! | `arena/<a>/headings/<leader id>` | `Arrows2D`: the candidate headings (length u_l dt) the policy gave a value, coloured by it; all 8 in grey for a policy without values, the chosen one in the leaders' colour; the chosen one thick | traced episodes |
//! | `metrics/J/<a>`, `metrics/reward/<a>`, `metrics/chi/<a>` | `Scalars` (from `metrics`; no reward at an episode's start) | every state of a traced episode |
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
//! arenas + arena; the runtime's series are on the round's first) and `wall_time` (when the state
//! was taken out of shared memory).
#![warn(missing_docs)]

pub mod args;
pub mod columns;
pub mod entities;
pub mod error;
pub mod ports;
pub mod record;
pub mod rr;
pub mod stats;
pub mod threads;
pub mod viewer;

pub use args::{default_recording, set_priority, Args, Priority, DEFAULT_CONNECT_URL};
pub use entities::{edge_radius, graph_edges, paths, value_colour};
pub use error::RecorderError;
pub use ports::{commands_of, open_ports, Ports};
pub use record::{Metrics, Recorder, State, FLUSH_AFTER, FLUSH_ROWS, RUN_FLUSH_AFTER};
pub use stats::{cpu_ms, Ending, RecorderStats, StatsFile};
pub use threads::POLL;
pub use viewer::{open_stream, viewer_url};

use clap::Parser;
use runtime::scenario::Scenario;
use runtime::transport::{Namespace, ServiceNames};
use std::sync::Arc;
use std::time::Duration;

/// The line the recorder prints on stdout once its ports and the recording are open: states
/// published from then on reach it.
pub const READY_LINE: &str = "swarm-recorder: connected";

/// Now, nanoseconds since the epoch (0 before it).
pub(crate) fn wall_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i64).unwrap_or(0)
}

/// Runs the recorder of `args` to the end; returns how it ended and what it recorded.
pub fn run(args: &Args) -> Result<(Ending, RecorderStats), RecorderError> {
    let scenario_path = args.run.run_dir.join("scenario.toml");
    let scenario = Scenario::load(Some(&scenario_path))?;
    let scenario_toml = std::fs::read_to_string(&scenario_path).unwrap_or_default();
    let ns = Namespace::new(&args.run.ns)?;
    let node = ns.node("recorder")?;
    let names = ServiceNames::new(args.run.prefix.clone());
    let training = scenario.run.training;
    let ports = open_ports(&node, &names, training, Duration::from_millis(args.startup_timeout_ms))?;
    // the viewer is started from this thread: the recording thread's low priority would pass to it
    let url = viewer_url(args)?;
    let backlog = Arc::new(threads::Backlog::default());
    let job = threads::RecordingJob { args: args.clone(), url, scenario, scenario_toml };
    let (tx, worker) = threads::start_recording(job, backlog.clone())?;
    announce_ready(args);
    let ending = threads::drain(&node, &ports, training, &backlog, &tx);
    drop(tx);
    let stats = worker.join().map_err(|_| RecorderError::RecordingPanicked)?;
    let ending = ending?;
    let stats_path = args.stats_path();
    if let Err(e) = StatsFile::now(stats.clone(), ending).write(&stats_path) {
        eprintln!("swarm-recorder: cannot write {}: {e}", stats_path.display());
    }
    Ok((ending, stats))
}

/// Prints [`READY_LINE`] and creates `--ready-file`: the ports and the recording are open.
fn announce_ready(args: &Args) {
    {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{READY_LINE} to {} (recording {})", args.run.prefix, args.out_path().display());
        let _ = out.flush();
    }
    if let Some(f) = &args.run.ready_file {
        if let Err(e) = std::fs::write(f, b"") {
            eprintln!("swarm-recorder: cannot write {}: {e}", f.display());
        }
    }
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
