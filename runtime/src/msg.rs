//! The messages of a run: every payload that crosses shared memory, with its layout.
//!
//! All payloads are `#[repr(C)]`, self-contained (no heap, no pointers) and carry
//! [`MSG_VERSION`], so that a process written by somebody else can subscribe by service name
//! alone (see `transport::ServiceNames` for the names):
//!
//! | service            | pattern        | payload                                  | publisher | subscribers |
//! |--------------------|----------------|------------------------------------------|-----------|-------------|
//! | `<prefix>/state`   | pub/sub, slice, 4 deep | header [`StateHeader`], payload `[Pose]` | world     | robots      |
//! | `<prefix>/state_ev`| event          | -                                        | world     | robots      |
//! | `<prefix>/cmd/<id>`| pub/sub, slice | header [`CommandHeader`], payload `[ArenaCommand]` (one per arena), one service per robot | robot `id`| world |
//! | `<prefix>/cmd_ev`  | event, id = robot id | -                                  | robots    | world       |
//! | `<prefix>/transitions` | pub/sub, slice, never overflows | header [`TransitionHeader`], payload `[TransitionRecord]` | leaders | learner |
//! | `<prefix>/transitions_ev` | event   | -                                        | leaders   | learner     |
//! | `<prefix>/weights` | pub/sub        | [`Weights`] (history 1)                  | learner   | leaders     |
//! | `<prefix>/weights_ev` | event       | -                                        | learner   | leaders     |
//! | `<prefix>/progress`| pub/sub        | [`LearnerProgress`] (history 1, `transport::PROGRESS_DEPTH` deep, one per fitted episode) | learner | supervisor, recorder |
//! | `<prefix>/frames`  | pub/sub, slice | header [`StateHeader`], payload `[FramePose]`: a copy of every state with each robot's heading, [`frames_depth`] deep | world | recorder |
//! | `<prefix>/headings`| pub/sub, slice | header [`StateHeader`], payload `[LeaderHeading]`: the leaders' accepted commands of a tick, as deep | world | recorder |
//! | `<prefix>/metrics` | pub/sub, slice | header [`MetricsHeader`], payload `[ArenaMetrics]`, [`METRICS_DEPTH`] deep | world | recorder |
//! | `<prefix>/arrivals` | pub/sub, slice | header [`StateHeader`], payload `[f32]`: per robot, us from the tick's start to its command (NaN: none), [`ARRIVALS_DEPTH`] deep | world | `swarm top` |
//! | `<prefix>/events`  | pub/sub        | [`SupervisorEvent`] (history [`EVENTS_HISTORY`], [`EVENTS_DEPTH`] deep) | supervisor | recorder |
//!
//! The `[Pose]` slice of a state holds `arenas * (leaders + followers)` poses, arena-major,
//! leaders first: robot `r` of arena `a` is at index `a * (leaders + followers) + r`, and robot
//! ids are `0..leaders` for leaders, `leaders..leaders + followers` for followers.
//!
//! A [`Command`] is the whole of a robot's command with room for [`MAX_ARENAS`] arenas, as the
//! robots and the recorder keep it; it goes out as its header and the arenas it fills in.
//!
//! ```
//! use runtime::msg::{Command, MSG_VERSION};
//! let c = Command::new(3, 17, 2);
//! assert_eq!(c.header.version, MSG_VERSION);
//! assert_eq!(c.heading[0], -1);
//! assert!(std::mem::size_of::<Command>() < 4096);
//! ```

use iceoryx2::prelude::ZeroCopySend;

/// The layout version of every payload below; a reader refuses other versions.
pub const MSG_VERSION: u32 = 3;
/// Most arenas one tick carries.
pub const MAX_ARENAS: usize = 64;
/// Most robots (leaders + followers) of one arena.
pub const MAX_ROBOTS: usize = 1024;
/// The `tick` of the greeting a robot sends once it is connected.
pub const HELLO_TICK: u64 = u64::MAX;

/// The world stops: robots exit when they see it.
pub const FLAG_STOP: u32 = 1;
/// This state is the first tick of a new episode in every arena.
pub const FLAG_EPISODE_START: u32 = 2;
/// This state is the end of the episode (tick T): no command is expected; leaders close their
/// last transition with it.
pub const FLAG_EPISODE_END: u32 = 4;
/// Most Q-network inputs a transition carries (2F + 2L).
pub const MAX_INPUT: usize = 64;
/// Most Q-network parameters a weights message carries.
pub const MAX_PARAMS: usize = 8192;
/// Metrics samples a subscriber of `metrics` may fall behind before it loses one: the
/// recorder's metrics survive a stall of this many ticks (its visual frames, from the `frames`
/// service, [`frames_depth`] deep, do not).
pub const METRICS_DEPTH: usize = 4096;
/// Frames (copies of the state) a recorder may fall behind: as many as fit in 4 MiB, between
/// 16 and 1024. The recorder polls them (it is not woken every tick); a state service with a
/// deep buffer would cost every robot's subscriber as much memory.
pub fn frames_depth(poses: usize) -> usize {
    ((4usize << 20) / (poses.max(1) * std::mem::size_of::<FramePose>())).clamp(16, 1024)
}

/// Arrivals samples (one per tick) a subscriber of `arrivals` may fall behind: `swarm top` wants
/// only the newest, and a few dozen ticks of 1000 robots are a few hundred KiB.
pub const ARRIVALS_DEPTH: usize = 32;

/// Supervisor events a subscriber that connects late still gets.
pub const EVENTS_HISTORY: usize = 64;
/// Supervisor events a subscriber may fall behind (a thousand robots' starts fit).
pub const EVENTS_DEPTH: usize = 4096;

/// A position in metres, arena frame (anchor at the origin).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Pose")]
pub struct Pose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
}

/// A robot in a frame for the recorder: where it is, as in the state, and which way its body
/// faces (rad, counter-clockwise from +x) where it has a heading (a unicycle's); NaN for points
/// and discs.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::FramePose")]
pub struct FramePose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// The body's heading, rad; NaN: none.
    pub theta: f64,
}

impl Default for FramePose {
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, theta: f64::NAN }
    }
}

/// The header of a state sample; the poses follow as the slice payload.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::StateHeader")]
pub struct StateHeader {
    /// [`MSG_VERSION`].
    pub version: u32,
    /// [`FLAG_STOP`], [`FLAG_EPISODE_START`], [`FLAG_EPISODE_END`].
    pub flags: u32,
    /// Tick counter of the run, from 0, over all episodes.
    pub tick: u64,
    /// Episode round: arena `a` runs episode `round * arenas + a`.
    pub round: u64,
    /// Tick within the episode.
    pub episode_tick: u32,
    /// Arenas B.
    pub arenas: u32,
    /// Leaders per arena.
    pub leaders: u32,
    /// Followers per arena.
    pub followers: u32,
}

/// One robot's command for one tick, with room for every arena: how robots and the recorder
/// keep it. It goes out as its header and the arenas it fills in ([`Command::arena`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Command {
    /// Version, robot, tick and the arenas filled in.
    pub header: CommandHeader,
    /// Heading index 0..8 a leader chose per arena; -1 for followers.
    pub heading: [i32; MAX_ARENAS],
    /// Commanded velocity per arena, m/s.
    pub velocity: [[f64; 2]; MAX_ARENAS],
    /// The values the leader's policy gave each heading per arena (NaN when it has none).
    pub values: [[f32; 8]; MAX_ARENAS],
}

impl Command {
    /// An all-still command of `robot` for `tick` over `arenas` arenas.
    pub fn new(robot: u32, tick: u64, arenas: u32) -> Self {
        Self {
            header: CommandHeader::new(robot, tick, arenas),
            heading: [-1; MAX_ARENAS],
            velocity: [[0.0; 2]; MAX_ARENAS],
            values: [[f32::NAN; 8]; MAX_ARENAS],
        }
    }

    /// Arena `a`'s part of this command as it goes out.
    pub fn arena(&self, a: usize) -> ArenaCommand {
        ArenaCommand { heading: self.heading[a], reserved: 0, velocity: self.velocity[a], values: self.values[a] }
    }

    /// Makes this command all-still for `robot`, `tick` and its first `arenas` arenas, in place
    /// (the others are left as they are): a robot reuses one command from tick to tick instead
    /// of writing a new one's few KiB every tick.
    pub fn restart(&mut self, robot: u32, tick: u64, arenas: u32) {
        let n = (arenas as usize).min(MAX_ARENAS);
        self.header = CommandHeader::new(robot, tick, arenas);
        self.heading[..n].fill(-1);
        self.velocity[..n].fill([0.0; 2]);
        self.values[..n].fill([f32::NAN; 8]);
    }
}

/// The header of a command as robots send it (`<prefix>/cmd/<id>`): one [`ArenaCommand`] per
/// arena follows, so that a tick writes a few dozen bytes to shared memory, not a [`Command`]'s
/// room for [`MAX_ARENAS`] arenas.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::CommandHeader")]
pub struct CommandHeader {
    /// [`MSG_VERSION`].
    pub version: u32,
    /// Robot id (leaders first).
    pub robot: u32,
    /// The run tick this command answers ([`HELLO_TICK`] for the greeting).
    pub tick: u64,
    /// Arenas filled in.
    pub arenas: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

impl CommandHeader {
    /// The header of `robot`'s command for `tick` over `arenas` arenas.
    pub fn new(robot: u32, tick: u64, arenas: u32) -> Self {
        Self { version: MSG_VERSION, robot, tick, arenas, reserved: 0 }
    }
}

/// One arena's part of a command as robots send it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::ArenaCommand")]
pub struct ArenaCommand {
    /// Heading index 0..8 a leader chose; -1 for followers.
    pub heading: i32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Commanded velocity, m/s.
    pub velocity: [f64; 2],
    /// The values the leader's policy gave each heading (NaN when it has none).
    pub values: [f32; 8],
}

/// The header of a leader's transitions closed by one state (one record per arena follows; a
/// resend to a restarted learner carries up to as many records of earlier ticks).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::TransitionHeader")]
pub struct TransitionHeader {
    /// [`MSG_VERSION`].
    pub version: u32,
    /// The leader that sent them.
    pub leader: u32,
    /// The run tick of the state that closed these transitions (they started a tick earlier);
    /// 0 in a resend.
    pub tick: u64,
    /// 1 when these are resent to a restarted learner (duplicates are then expected and dropped).
    pub resend: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// One transition of one leader in one arena: the Q input at the start of tick `tick`, the
/// heading taken, and the reward R_t of the tick (`agents::learn::reward`: J(t) - J(t+1) for the
/// paper's targets, the shaped reward for `target = "greedy-n-step"`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::TransitionRecord")]
pub struct TransitionRecord {
    /// Global training-episode index (round * arenas + arena).
    pub episode: u64,
    /// Arena.
    pub arena: u32,
    /// Tick within the episode.
    pub tick: u32,
    /// Heading taken, 0..8.
    pub action: u32,
    /// Numbers of `input` in use (2F + 2L).
    pub input_len: u32,
    /// R_t (`agents::learn::reward`).
    pub reward: f64,
    /// The Q input at the start of the tick.
    pub input: [f64; MAX_INPUT],
}

impl Weights {
    /// The layout these weights say they have; `None` for an unknown architecture.
    pub fn layout(&self) -> Option<agents::nets::Layout> {
        let network = match self.network {
            0 => agents::model::NetworkKind::Paper,
            1 => agents::model::NetworkKind::Sets,
            2 => agents::model::NetworkKind::Team,
            _ => return None,
        };
        Some(agents::nets::Layout { network, inputs: self.inputs as usize, hidden: self.hidden as usize, embed: self.embed as usize })
    }

    /// The wire code of an architecture.
    pub fn network_code(n: agents::model::NetworkKind) -> u32 {
        match n {
            agents::model::NetworkKind::Paper => 0,
            agents::model::NetworkKind::Sets => 1,
            agents::model::NetworkKind::Team => 2,
        }
    }
}

impl Default for TransitionRecord {
    fn default() -> Self {
        Self { episode: 0, arena: 0, tick: 0, action: 0, input_len: 0, reward: 0.0, input: [0.0; MAX_INPUT] }
    }
}

/// The learner's newest weights: `weights_version` = episodes fitted.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::Weights")]
pub struct Weights {
    /// [`MSG_VERSION`].
    pub version: u32,
    /// The architecture: 0 the paper's network, 1 the set network, 2 the team network.
    pub network: u32,
    /// Network inputs (`agents::nets::Layout::inputs`).
    pub inputs: u32,
    /// Hidden units.
    pub hidden: u32,
    /// Units of the set network's per-follower layer (0 for the paper's).
    pub embed: u32,
    /// Parameters in use, in `agents::nets::QFunction::flat` order.
    pub len: u32,
    /// Episodes fitted when these weights were made.
    pub weights_version: u64,
    /// Episodes covered by the learner's newest checkpoint: leaders may forget older transitions.
    pub checkpointed: u64,
    /// Which start of the learner process this is (a restarted learner has a new one; leaders
    /// then resend every transition it has not checkpointed).
    pub incarnation: u64,
    /// The parameters.
    pub params: [f64; MAX_PARAMS],
}

/// What the learner has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::LearnerProgress")]
pub struct LearnerProgress {
    /// [`MSG_VERSION`].
    pub version: u32,
    /// 1 once training is complete.
    pub done: u32,
    /// Episodes fitted.
    pub episodes: u64,
    /// Transitions received.
    pub transitions: u64,
    /// Return of the last fitted episode.
    pub last_return: f64,
    /// Mean return of the last 100 fitted episodes.
    pub mean_return: f64,
    /// Loss of the last fit.
    pub loss: f64,
    /// Transitions refused (of another version, duplicates, stale, malformed).
    pub refused: u64,
}

/// The header of a metrics sample. The world publishes one per state (before the state's frame
/// and the state, with the state's header), into a [`METRICS_DEPTH`]-deep buffer: the recorder
/// records every one, even when it falls behind on the frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::MetricsHeader")]
pub struct MetricsHeader {
    /// The header of the state these metrics are of ([`MSG_VERSION`], flags, tick, round,
    /// episode tick, arenas, layout); the payload has one [`ArenaMetrics`] per arena.
    pub state: StateHeader,
    /// The previous tick's exchange latency (state published to last command in), us; NaN when
    /// there was none.
    pub prev_latency_us: f64,
    /// The previous tick's whole duration (exchange, physics, trace), us; NaN when none.
    pub prev_total_us: f64,
    /// Commands that missed their deadline so far.
    pub deadline_misses: u64,
    /// Commands refused so far.
    pub rejected_commands: u64,
    /// Commands that came after their tick so far.
    pub stale_commands: u64,
}

/// The task metrics of one arena at one state.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::ArenaMetrics")]
pub struct ArenaMetrics {
    /// J(t): mean squared follower distance to the anchor.
    pub j: f64,
    /// chi(t): fraction of followers within the success radius.
    pub chi: f64,
    /// R = J(t-1) - J(t), the reward of the tick that led here; NaN at an episode's first state
    /// and at the stop.
    pub reward: f64,
}

/// One leader's accepted command of one tick in one arena, for the recorder: the heading it
/// took and the values its policy gave the eight headings.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::LeaderHeading")]
pub struct LeaderHeading {
    /// The leader's robot id.
    pub robot: u32,
    /// The arena.
    pub arena: u32,
    /// The heading taken, 0..8 (-1: none).
    pub heading: i32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The policy's values of the eight headings (NaN when it has none).
    pub values: [f32; 8],
}

/// How much a supervisor event matters.
pub const EVENT_INFO: u32 = 0;
/// Something went wrong but the run goes on (a restart, an injected fault).
pub const EVENT_WARN: u32 = 1;
/// The run fails.
pub const EVENT_ERROR: u32 = 2;
/// Bytes of an event's text.
pub const EVENT_TEXT: usize = 232;

/// Something the supervisor did or saw: a process started, exited, restarted; a fault injected.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("swarm::SupervisorEvent")]
pub struct SupervisorEvent {
    /// [`MSG_VERSION`].
    pub version: u32,
    /// [`EVENT_INFO`], [`EVENT_WARN`], [`EVENT_ERROR`].
    pub level: u32,
    /// The process's id (robot id; 0 for world, learner, recorder, supervisor).
    pub id: u32,
    /// The OS process id (0 when none).
    pub pid: u32,
    /// Wall time, nanoseconds since the epoch.
    pub wall_ns: i64,
    /// `world`, `leader`, `follower`, `learner`, `recorder`, `supervisor` (NUL-padded UTF-8).
    pub role: [u8; 16],
    /// `started`, `exited`, `restarting`, `restarted`, `fault`, `failed`, `finished` (NUL-padded).
    pub kind: [u8; 16],
    /// The line a person reads (NUL-padded UTF-8, cut at a character boundary).
    pub text: [u8; EVENT_TEXT],
}

fn padded<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

fn unpadded(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

impl SupervisorEvent {
    /// An event of `role` `id` (pid `pid`) of `kind` at `level`, told by `text` (cut to fit).
    pub fn new(level: u32, role: &str, id: usize, pid: u32, kind: &str, text: &str) -> Self {
        let wall_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i64).unwrap_or(0);
        Self { version: MSG_VERSION, level, id: id as u32, pid, wall_ns, role: padded(role), kind: padded(kind), text: padded(text) }
    }

    /// The role.
    pub fn role(&self) -> String {
        unpadded(&self.role)
    }

    /// The kind.
    pub fn kind(&self) -> String {
        unpadded(&self.kind)
    }

    /// The text.
    pub fn text(&self) -> String {
        unpadded(&self.text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_goes_out_as_its_header_and_arenas() {
        let mut c = Command::new(7, 42, 3);
        c.heading[1] = 5;
        c.velocity[2] = [0.25, -1.5];
        c.values[0] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        assert_eq!(c.header, CommandHeader { version: MSG_VERSION, robot: 7, tick: 42, arenas: 3, reserved: 0 });
        assert_eq!((c.arena(1).heading, c.arena(0).heading, c.arena(2).velocity), (5, -1, [0.25, -1.5]));
        assert_eq!(c.arena(0).values, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        assert!(c.arena(1).values.iter().all(|v| v.is_nan()));
        assert_eq!(std::mem::size_of::<ArenaCommand>(), 56);
    }

    #[test]
    fn event_text_is_cut_at_a_character_boundary() {
        let long = "é".repeat(200); // 400 bytes
        let e = SupervisorEvent::new(EVENT_WARN, "follower", 3, 42, "exited", &long);
        assert_eq!(e.text().chars().count(), EVENT_TEXT / 2);
        assert_eq!((e.role(), e.kind(), e.id, e.pid, e.level), ("follower".to_string(), "exited".to_string(), 3, 42, EVENT_WARN));
        let short = SupervisorEvent::new(EVENT_INFO, "world", 0, 1, "started", "world started");
        assert_eq!(short.text(), "world started");
    }
}
