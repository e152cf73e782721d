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
//! From the top down; each module uses only modules below it (the test `layers` checks it):
//!
//! - [`threads`]: the draining and the recording thread, the recording thread's CPU priority;
//! - [`ports`]: the iceoryx2 subscriptions, taking what waits in them into what the draining
//!   thread hands over;
//! - [`viewer`]: the recording's sinks (the file, a spawned or a running viewer);
//! - [`record`]: the [`Recorder`], turning states, commands, metrics, progress and events into rows;
//! - [`error`]: why it fails;
//! - [`columns`]: the rows of one entity buffered and sent as one chunk;
//! - [`entities`]: the entity paths, colours and geometry, the static scene, the viewer layout;
//! - [`layout`]: where each arena is drawn, so that no arena's drawings reach into another's;
//! - [`args`]: the command line; [`stats`]: what the recorder counts, and the statistics file;
//!   [`rr`]: the rerun API it uses, under one name.
//!
//! # Entities
//!
//! | path | archetype | when |
//! |---|---|---|
//! | `scenario` | `TextDocument` (the run's `scenario.toml`) | static |
//! | `arena/<a>` | `Transform3D`: the arenas on a grid ([`Layout`]: a cell holds the arena and its leaders' delta-disks at the walls), y up | static |
//! | `arena/<a>/cell` | `LineStrips2D`, faint: the arena's cell of the grid | static |
//! | `arena/<a>/walls` | `LineStrips2D`, the arena rectangle | static |
//! | `arena/<a>/anchor` | `Points2D` | static |
//! | `arena/<a>/success_radius` | `LineStrips2D`, the circle of radius r (inside the arena) | static |
//! | `arena/<a>/start/leaders`, `arena/<a>/start/followers` | `Boxes2D`, the start regions | static |
//! | `arena/<a>/leaders`, `arena/<a>/followers` | `Points2D`: positions per frame; radius (the robot's) and colour static | traced episodes |
//! | `arena/<a>/bodies` | `Arrows2D`: from each robot's disc (its position in the state), which way it faces (1.5 robot radii long, in its role's colour), robots with a heading only (unicycles) | traced episodes of a unicycle world |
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
pub mod layout;
pub mod ports;
pub mod record;
pub mod rr;
pub mod stats;
pub mod threads;
pub mod viewer;

pub use args::{default_recording, Args, Priority, DEFAULT_CONNECT_URL};
pub use entities::{edge_radius, graph_edges, paths, value_colour};
pub use error::RecorderError;
pub use layout::Layout;
pub use ports::{commands_of, open_ports, Ports};
pub use record::{Metrics, Recorder, State, FLUSH_AFTER, FLUSH_ROWS, RUN_FLUSH_AFTER};
pub use stats::{cpu_ms, Ending, RecorderStats, StatsFile};
pub use threads::{set_priority, POLL};
pub use viewer::{open_stream, viewer_url};

use clap::Parser;
use runtime::scenario::Scenario;
use runtime::transport::{Namespace, ServiceNames};
use std::sync::Arc;
use std::time::Duration;

/// The line the recorder prints on stdout once its ports and the recording are open: states
/// published from then on reach it.
pub const READY_LINE: &str = "swarm-recorder: connected";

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

#[cfg(test)]
mod layers {
    //! The modules' imports: each may use only the modules below it, so that no import circle
    //! can come back.

    use std::path::{Path, PathBuf};

    /// The modules a module may import (`crate::<module>`), its own aside; from the bottom up.
    const ALLOWED: &[(&str, &[&str])] = &[
        ("rr", &[]),
        ("args", &[]),
        ("stats", &[]),
        ("layout", &[]),
        ("entities", &["layout", "rr"]),
        ("columns", &["entities", "rr"]),
        ("error", &["args", "rr"]),
        ("record", &["columns", "entities", "rr", "stats"]),
        ("viewer", &["args", "error", "rr"]),
        ("ports", &["error", "record"]),
        ("threads", &["args", "error", "ports", "record", "rr", "stats", "viewer"]),
    ];

    /// Every `crate::<module>` a source file names outside comments.
    fn imports(text: &str) -> Vec<String> {
        let mut out = vec![];
        // a trailing comment ends the code of a line (a `//` inside a string would too: none
        // of this crate's strings that hold one also name a module)
        for line in text.lines().filter_map(|l| l.split("//").next()) {
            for (at, _) in line.match_indices("crate::") {
                let name: String = line[at + 7..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                out.push(name);
            }
        }
        out
    }

    /// The files of module `m`: `src/m.rs` and whatever is in `src/m/`.
    fn files(src: &Path, m: &str) -> Vec<PathBuf> {
        let mut out = vec![src.join(format!("{m}.rs"))];
        if let Ok(dir) = std::fs::read_dir(src.join(m)) {
            out.extend(dir.map(|e| e.unwrap().path()));
        }
        out
    }

    #[test]
    fn no_module_imports_one_above_it() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut wrong = vec![];
        let mut seen = vec![src.join("lib.rs"), src.join("main.rs")];
        for (k, (module, allowed)) in ALLOWED.iter().enumerate() {
            // a module may name only modules listed before it
            assert!(allowed.iter().all(|m| ALLOWED[..k].iter().any(|(below, _)| below == m)), "{module}: {allowed:?}");
            for f in files(&src, module) {
                let text = std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
                for m in imports(&text) {
                    if m != *module && !allowed.contains(&m.as_str()) {
                        wrong.push(format!("{} uses crate::{m}", f.display()));
                    }
                }
                seen.push(f);
            }
        }
        assert!(wrong.is_empty(), "{wrong:#?}");
        // every source file belongs to a module of the list
        let all: Vec<PathBuf> = std::fs::read_dir(&src).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
        let unlisted: Vec<&PathBuf> = all.iter().filter(|f| !seen.contains(f)).collect();
        assert!(unlisted.is_empty(), "not in ALLOWED: {unlisted:?}");
        assert_eq!(imports("use crate::record::State; // crate::threads\n// crate::ports"), ["record"]);
    }
}
