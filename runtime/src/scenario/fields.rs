//! Every field of a scenario in one table: its type, unit, range and meaning. It is the one
//! place a field's range is written: [`check`] (part of [`Scenario::validate`]) enforces every
//! range from it, the command line parses its number flags against it
//! ([`Field::parse_flag`]), and the scenario reference (`swarm scenario --reference`,
//! docs/scenario-reference.md) is written from it. Rules between fields (the anchor inside the
//! arena, a robot id below the number of robots, ...) are checked in code and named in `note`.

use super::{Mode, Scenario};
use agents::model::{NetworkKind, TargetKind};
use std::fmt;

/// What a field holds, as written in TOML.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ty {
    /// A whole number.
    Int,
    /// A number.
    Float,
    /// `true` or `false`.
    Bool,
    /// A string.
    Text,
    /// One of these strings.
    Choice(&'static [&'static str]),
    /// `[x, y]`.
    Point,
    /// `{ min = [x, y], max = [x, y] }`.
    Region,
    /// A policy (`PolicySpec::FORMS`).
    Policy,
    /// A list of whole numbers.
    Ints,
    /// A list of strings.
    Texts,
    /// A file's path.
    File,
}

/// The values a number may take (every bound finite; NaN is in no range).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// Any value of its type.
    Any,
    /// `x >= a`.
    AtLeast(f64),
    /// `x > a`.
    Above(f64),
    /// `a <= x <= b`.
    Within(f64, f64),
    /// `a < x <= b`.
    AboveUpTo(f64, f64),
    /// `x == 0` or `x >= a`.
    ZeroOrAtLeast(f64),
}

impl Range {
    /// True when `x` is in the range (no range but `Any` holds infinities).
    pub fn holds(&self, x: f64) -> bool {
        match *self {
            Self::Any => true,
            Self::AtLeast(a) => x >= a && x.is_finite(),
            Self::Above(a) => x > a && x.is_finite(),
            Self::Within(a, b) => (a..=b).contains(&x),
            Self::AboveUpTo(a, b) => x > a && x <= b,
            Self::ZeroOrAtLeast(a) => x == 0.0 || (x >= a && x.is_finite()),
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Any => write!(f, "any"),
            Self::AtLeast(a) => write!(f, "at least {a}"),
            Self::Above(a) => write!(f, "above {a}"),
            Self::Within(a, b) => write!(f, "{a} to {b}"),
            Self::AboveUpTo(a, b) => write!(f, "above {a}, at most {b}"),
            Self::ZeroOrAtLeast(a) => write!(f, "0, or at least {a}"),
        }
    }
}

/// A condition a field's range applies under.
#[derive(Debug, Clone, Copy)]
pub struct When {
    /// The condition, for a person.
    pub text: &'static str,
    /// The condition, for the check.
    pub holds: fn(&Scenario) -> bool,
}

/// One field of a scenario.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    /// Its dotted path as written in a file (`run.arenas`); `[]` marks an array of tables
    /// (`faults[].at`).
    pub path: &'static str,
    /// What it holds.
    pub ty: Ty,
    /// Its unit (empty: none).
    pub unit: &'static str,
    /// Its range.
    pub range: Range,
    /// The range applies only under this condition.
    pub when: Option<When>,
    /// Rules with other fields (checked in code), for a person.
    pub note: &'static str,
    /// Its default for a person when the default scenario does not show it (`required`).
    pub default: Option<&'static str>,
    /// What it means.
    pub doc: &'static str,
}

const fn f(path: &'static str, ty: Ty, unit: &'static str, range: Range, doc: &'static str) -> Field {
    Field { path, ty, unit, range, when: None, note: "", default: None, doc }
}

impl Field {
    const fn when(self, text: &'static str, holds: fn(&Scenario) -> bool) -> Self {
        Self { when: Some(When { text, holds }), ..self }
    }

    const fn note(self, note: &'static str) -> Self {
        Self { note, ..self }
    }

    const fn default(self, default: &'static str) -> Self {
        Self { default: Some(default), ..self }
    }

    /// What a value of the field must be, for an error message.
    pub fn expected(&self) -> String {
        match &self.when {
            Some(w) => format!("{} (when {})", self.range, w.text),
            None => self.range.to_string(),
        }
    }

    /// Parses a command-line value for this field and checks it against the field's range
    /// (whatever its condition: a flag sets the field for the run it starts).
    pub fn parse_flag<T: Number>(&self, text: &str) -> Result<T, String> {
        let v: T = text.trim().parse().map_err(|e| format!("{e}"))?;
        if self.range.holds(v.as_f64()) {
            Ok(v)
        } else {
            Err(format!("{} (the scenario's `{}`)", self.range, self.path))
        }
    }
}

/// A number a flag takes.
pub trait Number: std::str::FromStr<Err: fmt::Display> + Copy {
    /// The value, compared with a range.
    fn as_f64(self) -> f64;
}

macro_rules! number {
    ($($t:ty),*) => {$(impl Number for $t {
        fn as_f64(self) -> f64 {
            self as f64
        }
    })*};
}
number!(usize, u64, u32, f64);

/// The field at `path`; a path not in the table is a bug of the caller.
pub fn field(path: &str) -> &'static Field {
    FIELDS.iter().find(|f| f.path == path).unwrap_or_else(|| panic!("no scenario field `{path}` in the table"))
}

/// A field of a scenario with a value it may not take.
#[derive(Debug, Clone, PartialEq)]
pub struct InvalidField {
    /// The field's dotted path (`run.arenas`, `faults[2].at`).
    pub field: String,
    /// The value, as written in TOML.
    pub value: String,
    /// What it must be instead.
    pub expected: String,
}

impl fmt::Display for InvalidField {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}` = {}: {}", self.field, self.value, self.expected)
    }
}

impl std::error::Error for InvalidField {}

impl From<agents::model::InvalidParam> for InvalidField {
    fn from(e: agents::model::InvalidParam) -> Self {
        Self { field: e.field, value: e.value, expected: e.expected.to_string() }
    }
}

/// The values at `path` in `v` with their names (`faults[].at` gives `faults[0].at`, ...).
pub(super) fn values<'a>(v: &'a toml::Value, path: &str) -> Vec<(String, &'a toml::Value)> {
    fn walk<'a>(v: &'a toml::Value, parts: &[&str], name: String, out: &mut Vec<(String, &'a toml::Value)>) {
        let Some((first, rest)) = parts.split_first() else {
            out.push((name, v));
            return;
        };
        let dot = if name.is_empty() { String::new() } else { format!("{name}.") };
        match first.strip_suffix("[]") {
            Some(key) => {
                for (i, item) in v.get(key).and_then(|a| a.as_array()).into_iter().flatten().enumerate() {
                    walk(item, rest, format!("{dot}{key}[{i}]"), out);
                }
            }
            None => {
                if let Some(x) = v.get(*first) {
                    walk(x, rest, format!("{dot}{first}"), out);
                }
            }
        }
    }
    let mut out = vec![];
    walk(v, &path.split('.').collect::<Vec<_>>(), String::new(), &mut out);
    out
}

/// Checks every number of `s` against its field's range; the error names the first field out
/// of range, in the table's order.
pub fn check(s: &Scenario) -> Result<(), InvalidField> {
    if s.seed > i64::MAX as u64 {
        // TOML's integers are i64: the run folder's scenario.toml could not hold it
        return Err(InvalidField { field: "seed".into(), value: s.seed.to_string(), expected: SEED_RANGE.into() });
    }
    let v = toml::Value::try_from(s).map_err(|e| InvalidField {
        field: "(scenario)".into(),
        value: String::new(),
        expected: format!("a scenario TOML can hold: {e}"),
    })?;
    for f in FIELDS.iter().filter(|f| f.range != Range::Any && f.when.is_none_or(|w| (w.holds)(s))) {
        for (name, x) in values(&v, f.path) {
            let n = match x {
                toml::Value::Integer(i) => *i as f64,
                toml::Value::Float(x) => *x,
                _ => continue,
            };
            if !f.range.holds(n) {
                return Err(InvalidField { field: name, value: x.to_string(), expected: f.expected() });
            }
        }
    }
    Ok(())
}

/// The range of `seed` (TOML's integers).
pub const SEED_RANGE: &str = "0 to 9223372036854775807 (TOML's largest integer)";

fn deep(s: &Scenario) -> bool {
    s.train.network != NetworkKind::Paper
}
fn bootstrapping(s: &Scenario) -> bool {
    s.train.target != TargetKind::LambdaReturn
}
fn validating(s: &Scenario) -> bool {
    s.train.validate_every > 0
}
fn real_time(s: &Scenario) -> bool {
    s.run.mode == Mode::RealTime
}

const DEEP: &str = "network = \"sets\" or \"team\"";
const VALIDATING: &str = "validate_every > 0";
const ARENAS: Range = Range::Within(1.0, crate::msg::MAX_ARENAS as f64);
const PROBABILITY: Range = Range::Within(0.0, 1.0);
const ONE: Range = Range::AtLeast(1.0);
const POSITIVE: Range = Range::Above(0.0);
const NON_NEGATIVE: Range = Range::AtLeast(0.0);
const SOLVER: Range = Range::Within(0.0, 64.0);
const RESTART: &[&str] = &["never", "on-failure", "always"];
const LEADER_START_RULES: &[&str] = &["fixed", "behind"];
const INSIDE: &str = "inside the arena [0, width] x [0, height]";
const START: &str = "min <= max, inside the arena [0, width] x [0, height]";
const SILENCE: Range = Range::ZeroOrAtLeast(400.0);

use Range::Any;
use Ty::{Bool, Choice, Float, Int, Ints, Point, Region, Text, Texts};

/// Every field of a scenario, section by section (`[]`: an array of tables).
pub static FIELDS: &[Field] = &[
    f("name", Text, "", Any, "A name for run folders and logs."),
    f("seed", Int, "", Any, "The one seed all randomness derives from.").note(SEED_RANGE),
    // [herding]
    f("herding.width", Float, "m", POSITIVE, "Arena width W (x runs over [0, W])."),
    f("herding.height", Float, "m", POSITIVE, "Arena height H (y runs over [0, H])."),
    f("herding.anchor", Point, "m", Any, "The anchor point f* the followers are driven to.").note(INSIDE),
    f("herding.anchor_region", Region, "m", Any, "When set, every episode draws its own anchor uniformly in this rectangle and the networks are given it (a goal-conditioned Q); unset: `anchor` for every episode.")
        .note(START),
    f("herding.anchor_edge_prob", Float, "", PROBABILITY, "Probability that each coordinate of a drawn anchor snaps to the nearer edge of `anchor_region` (0.5: a quarter of the anchors in a corner, half on a wall)."),
    f("herding.dt", Float, "s", POSITIVE, "Length of one tick."),
    f("herding.followers", Int, "", ONE, "Number of followers F, each its own process.")
        .note("leaders + followers at most 1024; training: 2 (followers + leaders) at most 64"),
    f("herding.leaders", Int, "", ONE, "Number of leaders L, each its own process."),
    f("herding.follower_start", Region, "m", Any, "Where followers start, uniformly.").note(START),
    f("herding.leader_start", Region, "m", Any, "Where leaders start, uniformly.").note(START),
    f("herding.leader_start_rule", Choice(LEADER_START_RULES), "", Any, "`fixed`: in `leader_start`; `behind`: a rectangle of `leader_start`'s size on the far side of the arena from each episode's anchor."),
    f("herding.delta", Float, "m", POSITIVE, "Visibility radius delta of the delta-disk graph."),
    f("herding.leader_speed", Float, "m/s", POSITIVE, "Leader speed u_l."),
    f("herding.follower_speed_factor", Float, "x leader_speed", POSITIVE, "Follower speed cap as a fraction of u_l."),
    f("herding.lambda", Int, "ticks", ONE, "Label horizon lambda."),
    f("herding.horizon", Int, "ticks", ONE, "Episode length T."),
    f("herding.success_radius", Float, "m", POSITIVE, "A follower within this distance of the anchor counts as herded (r).")
        .note("under the `density` rule: r for five followers"),
    f(
        "herding.success_radius_rule",
        Choice(&["fixed", "density"]),
        "",
        Any,
        "r = success_radius, or r x sqrt(F / 5): the paper's density.",
    ),
    f("herding.robot_radius", Float, "m", NON_NEGATIVE, "Disc radius of every robot in the physical world."),
    // [train]
    f("train.episodes", Int, "episodes", ONE, "Training episodes, all arenas together (`swarm train --episodes`)."),
    f("train.arenas", Int, "arenas", ARENAS, "Episodes side by side per round of `swarm train`, on the network fitted before it."),
    f("train.random_episode_prob", Float, "", PROBABILITY, "Probability that every action of an episode is random."),
    f("train.wide_start_prob", Float, "", PROBABILITY, "Probability that an episode starts with every robot anywhere in the arena."),
    f("train.epsilon", Float, "", PROBABILITY, "Per-tick exploration probability of the epsilon-greedy episodes (after the decay)."),
    f("train.epsilon_start", Float, "", PROBABILITY, "Exploration probability of episode 0, falling linearly to `epsilon`."),
    f("train.epsilon_decay_episodes", Int, "episodes", Any, "Episodes over which exploration falls to `epsilon` (0: no fall)."),
    f("train.explore_hold", Int, "ticks", ONE, "Longest run of an exploring choice: 1 is epsilon-greedy; N holds each random heading n ticks, P(n) ~ n^-2 on 1..=N."),
    f(
        "train.lookahead_hold",
        Int,
        "ticks",
        Range::Within(0.0, 100.0),
        "The training leaders' greedy choice, and the validations' policy, looks ahead: each heading held this long in the ideal model, valued by its rewards and the network (expert iteration, for `lookahead:Q.json`; 0: the network alone).",
    )
    .note("one leader"),
    f("train.fit_steps", Int, "", Any, "Minibatch updates after every episode."),
    f("train.batch", Int, "samples", ONE, "Minibatch size."),
    f("train.learning_rate", Float, "", POSITIVE, "Optimiser step size."),
    f("train.learning_rate_end", Float, "", POSITIVE, "Step size of the last episode (`greedy-n-step`), reached linearly."),
    f("train.optimiser", Choice(&["sgd", "adam"]), "", Any, "The optimiser."),
    f("train.network", Choice(&["paper", "sets", "team"]), "", Any, "The Q-function's architecture.")
        .note("\"sets\" and \"team\" learn with target = \"greedy-n-step\", \"paper\" with the other targets"),
    f("train.hidden", Int, "units", ONE, "Hidden units: the paper's tanh layer, or the layer after the pooling."),
    f("train.embed", Int, "units", ONE, "Units of the per-follower layer.").when(DEEP, deep),
    f("train.target", Choice(&["lambda-return", "bootstrapped", "greedy-n-step"]), "", Any, "The regression target."),
    f("train.target_sync_episodes", Int, "episodes", ONE, "Episodes between target-network refreshes.")
        .when("target is not \"lambda-return\"", bootstrapping),
    f("train.replay_capacity", Int, "samples", ONE, "Bound on the training set; 0 keeps every sample (the paper).").when(DEEP, deep),
    f("train.sort_followers", Bool, "", Any, "Feed followers to the paper's network sorted by distance to the anchor."),
    f("train.n_step", Int, "ticks", ONE, "Rewards summed before bootstrapping.").when(DEEP, deep),
    f("train.discount", Float, "per tick", PROBABILITY, "Discount per tick (`greedy-n-step`)."),
    f("train.huber", Float, "", POSITIVE, "Width of the Huber loss's quadratic part.").when(DEEP, deep),
    f("train.shaping_max", Float, "", NON_NEGATIVE, "Weight of the farthest follower in the shaped reward's potential.").when(DEEP, deep),
    f("train.success_bonus", Float, "", NON_NEGATIVE, "Reward for every tick that ends with every follower herded.").when(DEEP, deep),
    f("train.wall_penalty", Float, "", NON_NEGATIVE, "Penalty per tick times the fraction of followers within wall_margin of a wall, not herded (0: none).")
        .when(DEEP, deep),
    f("train.wall_margin", Float, "m", NON_NEGATIVE, "Distance from a wall within which a follower counts for wall_penalty.").when(DEEP, deep),
    f(
        "train.hindsight",
        Int,
        "copies per episode",
        Range::Within(0.0, 16.0),
        "Relabelled copies of each episode, anchored where its followers went (hindsight experience replay; 0: none).",
    )
    .note("network = \"sets\" and herding.anchor_region"),
    f(
        "train.demonstrations",
        Int,
        "episodes",
        Range::Within(0.0, 100_000.0),
        "Episodes of the search bound kept in the replay for good, played before the first fit (learning from demonstrations; 0: none).",
    )
    .note("network = \"sets\" and one leader"),
    f("train.demonstration_share", Float, "", PROBABILITY, "Share of every minibatch drawn from the demonstrations."),
    f(
        "train.demonstration_margin",
        Float,
        "",
        NON_NEGATIVE,
        "Margin of the large-margin loss that lifts the search bound's heading (demonstrated or advised) above the others' (0: none).",
    ),
    f(
        "train.advice_every",
        Int,
        "episodes",
        Any,
        "Every so many training episodes the search bound's heading at each visited state is learned with the margin loss (DAgger-style; 0: none).",
    )
    .note("network = \"sets\", one leader and demonstration_margin > 0"),
    f("train.average_rate", Float, "per update", PROBABILITY, "Step of the moving average of the network's parameters (0: none)."),
    f("train.validate_every", Int, "episodes", Any, "Episodes between validations; the best network is kept (0: none, the last is kept)."),
    f("train.validation_episodes", Int, "episodes", ONE, "Validation episodes, from a stream of their own.").when(VALIDATING, validating),
    f("train.validation_horizon", Int, "ticks", ONE, "Ticks of each validation episode.").when(VALIDATING, validating),
    f("train.init", Ty::File, "", Any, "A Q-file the training starts from (fine-tuning); none: random weights.").default("none"),
    // [run]
    f("run.policy", Ty::Policy, "", Any, "The leaders' policy."),
    f("run.episodes", Int, "episodes per arena", ONE, "Rounds of `swarm run`, each arena once a round (`--episodes` gives the total)."),
    f("run.arenas", Int, "arenas", ARENAS, "Arenas B served by the same processes (`swarm run`, `swarm stress`)."),
    f("run.collisions", Bool, "", Any, "Robot discs collide with each other (walls always stop them)."),
    f("run.substeps", Int, "per tick", ONE, "Physics substeps per tick."),
    f("run.solver_iterations", Int, "per substep", SOLVER, "Rapier's solver iterations per substep for discs (0: rapier's own, 4; points take 1)."),
    f("run.tick_deadline_ms", Int, "ms", ONE, "How long the world waits for a tick's commands before it holds the late robots still."),
    f("run.checkpoint_every", Int, "episodes", ONE, "Episodes between learner checkpoints."),
    f("run.engine", Choice(&["rapier", "ideal"]), "", Any, "The world's integrator: rapier2d discs, or the paper's point masses."),
    f(
        "run.kinematics",
        Choice(&["holonomic", "unicycle"]),
        "",
        Any,
        "How a robot moves: holonomic (points or discs, as `engine` says) or as the Robotarium's GRITSbot.",
    ),
    f(
        "run.safety_radius",
        Float,
        "m",
        Range::Within(0.17, 0.5),
        "How far apart the barrier certificate keeps the GRITSbots' controlled points (unicycle world, exported script).",
    )
    .note("0.17: the Robotarium's; 0.21 keeps centres 0.11 m apart"),
    f(
        "run.certificate",
        Choice(&["rps", "exact"]),
        "",
        Any,
        "How the unicycle world solves the barrier certificate: as the Robotarium's simulator does (loosely, every iteration), or exactly.",
    ),
    f(
        "run.train_engine",
        Choice(&["ideal", "rapier"]),
        "",
        Any,
        "The integrator `swarm train` plays and validates in (`--engine` overrides it).",
    ),
    f("run.train_substeps", Int, "per tick", NON_NEGATIVE, "Substeps per tick `swarm train` plays and validates at in rapier (0: substeps)."),
    f(
        "run.train_solver_iterations",
        Int,
        "per substep",
        SOLVER,
        "Solver iterations per substep `swarm train` plays and validates at in rapier (0: solver_iterations).",
    ),
    f("run.mode", Choice(&["lock-step", "real-time"]), "", Any, "Every tick waits for every command, or a fixed tick rate."),
    f("run.rate_hz", Float, "Hz", Range::AboveUpTo(0.0, 10_000.0), "Ticks per second in real-time mode.")
        .when("mode = \"real-time\"", real_time),
    f("run.visibility", Choice(&["full", "delta"]), "", Any, "What leaders see: every robot, or the followers within delta.")
        .note("\"delta\" in training needs train.network = \"team\""),
    f("run.kill_rate_hz", Float, "per s", NON_NEGATIVE, "Random robot kills per second of wall time."),
    f("run.trace_every", Int, "rounds", ONE, "Write the trace of every K-th round and of the last (`swarm train`: 100 when 1)."),
    f("run.training", Bool, "", Any, "Set by `swarm train`: leaders explore and stream transitions to a learner."),
    f("run.record", Bool, "", Any, "Record the run to recording.rrd in the run folder."),
    f("run.record_every", Int, "episodes", ONE, "Full trajectories in the recording for every K-th episode (`swarm train`: 100 when 1)."),
    // [restart.robot], [restart.learner]
    f("restart.robot.policy", Choice(RESTART), "", Any, "When a robot process is restarted."),
    f("restart.robot.max", Int, "restarts", Any, "Most restarts within `window_s`."),
    f("restart.robot.backoff_ms", Int, "ms", Any, "Wait before a restart, doubled after each restart in the window."),
    f("restart.robot.window_s", Int, "s", Any, "The window over which `max` counts."),
    f("restart.learner.policy", Choice(RESTART), "", Any, "When the learner is restarted (from its last checkpoint)."),
    f("restart.learner.max", Int, "restarts", Any, "Most restarts within `window_s`."),
    f("restart.learner.backoff_ms", Int, "ms", Any, "Wait before a restart, doubled after each restart in the window."),
    f("restart.learner.window_s", Int, "s", Any, "The window over which `max` counts."),
    // [[faults]]
    f("faults[].target", Text, "", Any, "`robot:ID` or `learner`.").note("ID below leaders + followers").default("required"),
    f("faults[].kind", Choice(&["kill", "stall", "nan", "huge"]), "", Any, "What happens: SIGKILL, no answer, NaN or 1e6 m/s commands.")
        .default("required"),
    f("faults[].at", Int, "ticks or episodes", Any, "The run tick (robots) or the episodes fitted (learner) at which it happens.")
        .default("required"),
    f("faults[].duration_ms", Int, "ms", Any, "Stall length."),
    f("faults[].ticks", Int, "ticks", Any, "Ticks of bad commands (nan, huge)."),
    // [hosts]
    f("hosts.listen", Texts, "", Any, "Zenoh endpoints this host listens on for agents started with `swarm host --connect`.")
        .note("each quic/ADDRESS:PORT (tls/ or tcp/ADDRESS:PORT when transport says so)"),
    f(
        "hosts.transport",
        Choice(&["quic", "tls", "tcp"]),
        "",
        Any,
        "Between hosts: QUIC or TLS with the run's own certificates, or plain TCP.",
    )
    .note("tcp: hosts connect to `listen`, none listens"),
    f(
        "hosts.credentials",
        Ty::File,
        "",
        Any,
        "A folder made by `swarm credentials` for agents started first (none: a new set in the run folder).",
    )
    .default("none"),
    f("hosts.batch_deadline_ms", Int, "ms", Any, "A robot host's wait for its robots' commands (0: 9/10 of the world's deadline)."),
    f("hosts.join_timeout_ms", Int, "ms", Any, "How long the supervisor waits for every host to join (0: the start-up timeout)."),
    f("hosts.host_silence_ms", Int, "ms", SILENCE, "A robot host is lost after this long without a word (0: 2000)."),
    f("hosts.supervisor_silence_ms", Int, "ms", SILENCE, "An agent stops its robots after this long without the supervisor (0: 5000)."),
    // [[hosts.remote]]
    f("hosts.remote[].name", Text, "", Any, "Its name, as its agent is started with (`swarm host --name`).")
        .note("letters, digits, - and _, at most 64; each name once")
        .default("required"),
    f("hosts.remote[].robots", Ints, "", Any, "The robot ids it runs.").note("ids below leaders + followers, each on one host"),
    f("hosts.remote[].count", Int, "robots", Any, "Or how many robots it runs: the highest ids no host has taken, hosts in order.")
        .note("no more robots than the scenario has"),
    f("hosts.remote[].endpoint", Text, "", Any, "Where its agent listens (`swarm host --listen`); none: it connects to `listen`.")
        .note("quic/ADDRESS:PORT (as `listen`); needed when `listen` is empty")
        .default("none"),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Fault, FaultKind, HostsParams, RemoteHost};

    /// The default scenario with every optional part present: one fault, `[hosts]` with a
    /// credentials folder and one remote host with an endpoint.
    fn full() -> Scenario {
        Scenario {
            faults: vec![Fault { target: "learner".into(), kind: FaultKind::Stall, at: 3, duration_ms: 5, ticks: 1 }],
            hosts: Some(HostsParams {
                listen: vec!["quic/127.0.0.1:7447".into()],
                credentials: Some("credentials".into()),
                remote: vec![RemoteHost { name: "b".into(), robots: vec![1], count: 0, endpoint: Some("quic/127.0.0.2:7447".into()) }],
                ..HostsParams::default()
            }),
            train: agents::model::TrainParams { init: Some("models/default-seed0.json".into()), ..Default::default() },
            herding: agents::model::HerdingParams {
                anchor_region: Some(agents::model::Region { min: [0.3, 0.3], max: [2.7, 1.7] }),
                anchor_edge_prob: 0.5,
                ..Default::default()
            },
            ..Scenario::default()
        }
    }

    /// Every leaf path of a TOML value (`[]` for arrays of tables).
    fn leaves(v: &toml::Value, name: &str, out: &mut Vec<String>) {
        let join = |k: &str| if name.is_empty() { k.to_string() } else { format!("{name}.{k}") };
        match v {
            toml::Value::Table(t) => t.iter().for_each(|(k, x)| leaves(x, &join(k), out)),
            toml::Value::Array(a) if a.first().is_some_and(|x| x.is_table()) => leaves(&a[0], &format!("{name}[]"), out),
            _ => out.push(name.to_string()),
        }
    }

    #[test]
    fn the_table_has_every_field_of_a_scenario_once_with_its_type() {
        let v = toml::Value::try_from(full()).unwrap();
        let mut paths = vec![];
        leaves(&v, "", &mut paths);
        let covers = |f: &Field, p: &str| p == f.path || p.starts_with(&format!("{}.", f.path));
        for p in &paths {
            assert_eq!(FIELDS.iter().filter(|f| covers(f, p)).count(), 1, "`{p}` is in the table once");
        }
        for f in FIELDS {
            let got = values(&v, f.path);
            assert_eq!(got.len(), 1, "`{}` is a field of a scenario", f.path);
            let x = got[0].1;
            let ok = match f.ty {
                Ty::Int => x.is_integer(),
                Ty::Float => x.is_float(),
                Ty::Bool => x.is_bool(),
                Ty::Text | Ty::Choice(_) | Ty::Policy | Ty::File => x.is_str(),
                Ty::Point => x.as_array().is_some_and(|a| a.len() == 2 && a.iter().all(|c| c.is_float())),
                Ty::Region => x.is_table(),
                Ty::Ints => x.as_array().is_some_and(|a| a.iter().all(|c| c.is_integer())),
                Ty::Texts => x.as_array().is_some_and(|a| a.iter().all(|c| c.is_str())),
            };
            assert!(ok, "`{}` is declared {:?} but holds {x}", f.path, f.ty);
        }
    }

    /// `base` with the field at `path` set to `x`, validated: the field of the error, if any.
    fn refused_field(base: &toml::Value, path: &str, x: toml::Value) -> Option<String> {
        let mut v = base.clone();
        let (section, key) = path.rsplit_once('.').unwrap_or(("", path));
        let table = section.split('.').filter(|s| !s.is_empty()).fold(&mut v, |t, s| t.get_mut(s).unwrap());
        table.as_table_mut().unwrap().insert(key.into(), x);
        match v.try_into::<Scenario>() {
            Ok(s) => s.validate().err().map(|e| e.field),
            Err(e) => Some(format!("(parse: {e})")),
        }
    }

    #[test]
    fn every_range_is_what_validation_enforces() {
        // a scenario where every condition holds: real-time ticks, hosts
        let mut s = full();
        s.run.mode = Mode::RealTime;
        s.faults.clear();
        let base = toml::Value::try_from(&s).unwrap();
        for f in FIELDS.iter().filter(|f| f.range != Range::Any) {
            assert!(f.when.is_none_or(|w| (w.holds)(&s)), "{}: the condition holds in the probe", f.path);
            let (inside, outside): (Vec<f64>, Vec<f64>) = match f.range {
                Range::Any => unreachable!(),
                Range::AtLeast(a) => (vec![a], vec![a - if f.ty == Ty::Int { 1.0 } else { 1e-9 }]),
                Range::Above(a) => (vec![a + 1e-6], vec![a]),
                Range::Within(a, b) => {
                    (vec![a, b], vec![a - if f.ty == Ty::Int { 1.0 } else { 1e-9 }, b + if f.ty == Ty::Int { 1.0 } else { 1e-9 }])
                }
                Range::AboveUpTo(a, b) => (vec![a + 1e-6, b], vec![a, b + 1e-6]),
                Range::ZeroOrAtLeast(a) => (vec![0.0, a], vec![1.0, a - 1.0]),
            };
            let value = |x: f64| if f.ty == Ty::Int { toml::Value::Integer(x as i64) } else { toml::Value::Float(x) };
            for x in inside {
                let field = refused_field(&base, f.path, value(x));
                assert!(field.as_deref() != Some(f.path), "{} = {x} is in {} but refused", f.path, f.range);
            }
            // integers are never negative: an unsigned field's 0 - 1 is no value to try
            for x in outside.into_iter().filter(|&x| f.ty != Ty::Int || x >= 0.0) {
                assert_eq!(refused_field(&base, f.path, value(x)).as_deref(), Some(f.path), "{} = {x} is outside {}", f.path, f.range);
            }
        }
    }

    #[test]
    fn flags_are_parsed_against_the_table() {
        assert_eq!(field("run.arenas").parse_flag::<usize>("64"), Ok(64));
        assert_eq!(field("run.arenas").parse_flag::<usize>("65").unwrap_err(), "1 to 64 (the scenario's `run.arenas`)");
        assert!(field("run.rate_hz").parse_flag::<f64>("NaN").is_err());
        assert!(field("run.kill_rate_hz").parse_flag::<f64>("inf").is_err());
        assert!(field("train.episodes").parse_flag::<usize>("-3").is_err());
        assert!(field("run.tick_deadline_ms").parse_flag::<u64>("0").unwrap_err().contains("at least 1"));
    }
}
