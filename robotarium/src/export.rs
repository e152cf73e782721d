//! A learned leader as a Robotarium experiment: a folder holding `main.py` (the Robotarium
//! script, written against `rps` and `numpy` only, with the network's weights and everything
//! the world needs embedded), `starts.json` (held-out starts in the script's `--starts` form)
//! and a README saying how to run and submit it.
//!
//! The script does what [`crate::UnicycleWorld`] does, with the Robotarium's own barrier
//! certificates (cvxopt, loose tolerances) in place of clarabel: the same staging poses,
//! waypoint phase, model step of 30 iterations, map to (v, omega) and wheel limit; its network
//! is the set network's forward pass in float64 ([`agents::nets::SetNet::heading_values_f64`]),
//! each leader on the whole state, or the team network's
//! ([`agents::nets::TeamNet::view_values_f64`]), each leader on its own view.

use crate::gritsbot::{ANGULAR_VELOCITY_LIMIT, CURRENT_BASE_LENGTH, DT, MAX_WHEEL_VELOCITY, PROJECTION_DISTANCE, WHEEL_RADIUS};
use crate::{staging, UnicycleConfig};
use agents::model::{ArenaState, HerdingParams};
use agents::nets::QFunction;
use serde_json::json;
use std::fmt;
use std::path::{Path, PathBuf};

/// The script, with its one `EXPORT = None  # __SWARM_EXPORT__` line to fill.
pub const SCRIPT: &str = include_str!("../python/main.py");
/// The line of [`SCRIPT`] that the export replaces.
pub const MARKER: &str = "EXPORT = None  # __SWARM_EXPORT__";
/// The Robotarium's arena: 3.2 m x 2 m.
pub const ROBOTARIUM_ARENA: [f64; 2] = [3.2, 2.0];

/// What is exported.
#[derive(Debug, Clone)]
pub struct Experiment<'a> {
    /// The leaders' network: a set network (each leader on the whole state) or a team network
    /// (each leader on its own view).
    pub net: &'a QFunction,
    /// The herding world (its arena must fit in the Robotarium's).
    pub p: &'a HerdingParams,
    /// The GRITSbot world's constants.
    pub cfg: UnicycleConfig,
    /// The experiment's own episode (`python3 main.py`).
    pub start: ArenaState,
    /// The held-out starts written to `starts.json`.
    pub held_out: Vec<ArenaState>,
}

/// Why nothing was exported.
#[derive(Debug)]
pub enum ExportError {
    /// The world does not fit the Robotarium.
    World(String),
    /// The network is of a kind the script does not run.
    Network(String),
    /// A file could not be written.
    Io(PathBuf, std::io::Error),
}

impl fmt::Display for ExportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::World(why) => write!(f, "cannot export to the Robotarium: {why}"),
            Self::Network(why) => write!(f, "cannot export to the Robotarium: {why}"),
            Self::Io(path, e) => write!(f, "cannot write {}: {e}", path.display()),
        }
    }
}

impl std::error::Error for ExportError {}

/// A start in the script's form: `{"leaders": [[x, y], ...], "followers": [...]}`.
pub fn start_json(s: &ArenaState) -> serde_json::Value {
    json!({ "leaders": s.leaders, "followers": s.followers })
}

/// The `EXPORT` dictionary of `e` (JSON): the network (its f32 parameters as the f64 numbers
/// they are, so that Python reads them exactly), the herding world, the robot's constants,
/// the staging poses and the experiment's start.
pub fn export_json(e: &Experiment) -> Result<serde_json::Value, ExportError> {
    let p = e.p;
    let c = e.cfg;
    let (kind, embed, hidden, params) = match e.net {
        QFunction::Sets(n) => ("sets", n.embed, n.hidden, &n.params),
        QFunction::Team(n) => ("team", n.embed, n.hidden, &n.params),
        QFunction::Paper(_) => {
            return Err(ExportError::Network(
                "the paper's network; the script runs set and team networks (network = \"sets\" or \"team\")".into(),
            ))
        }
    };
    let params: Vec<f64> = params.iter().map(|&x| x as f64).collect();
    Ok(json!({
        "network": { "kind": kind, "embed": embed, "hidden": hidden, "params": params },
        "herding": {
            "width": p.width, "height": p.height, "dt": p.dt, "anchor": p.anchor, "delta": p.delta,
            "leader_speed": p.leader_speed, "follower_speed_cap": p.follower_speed_cap(),
            "herd_radius": p.herd_radius(), "horizon": p.horizon, "leaders": p.leaders, "followers": p.followers,
        },
        "robot": {
            "dt": DT, "iterations_per_step": c.iterations_per_step, "projection_distance": PROJECTION_DISTANCE,
            "barrier_gain": c.barrier_gain, "safety_radius": c.safety_radius, "magnitude_limit": c.magnitude_limit,
            "waypoint_gain": c.waypoint_gain, "waypoint_speed": c.waypoint_speed, "arrival_error": c.arrival_error,
            "waypoint_iterations": c.waypoint_iterations, "max_wheel_velocity": MAX_WHEEL_VELOCITY,
            "wheel_radius": WHEEL_RADIUS, "base_length": CURRENT_BASE_LENGTH, "angular_velocity_limit": ANGULAR_VELOCITY_LIMIT,
        },
        "staging": staging(p.leaders + p.followers, p),
        "start": start_json(&e.start),
    }))
}

/// `main.py` of `e`: [`SCRIPT`] with its export line filled.
pub fn script(e: &Experiment) -> Result<String, ExportError> {
    let line = format!("EXPORT = json.loads(r\"\"\"{}\"\"\")", export_json(e)?);
    Ok(SCRIPT.replacen(MARKER, &line, 1))
}

/// Checks that `p` can run on the Robotarium: its arena fits and its robots are at most
/// [`crate::MAX_ROBOTS`].
pub fn check_world(p: &HerdingParams) -> Result<(), ExportError> {
    let [w, h] = ROBOTARIUM_ARENA;
    if p.width > w || p.height > h {
        return Err(ExportError::World(format!("the arena is {} m x {} m, the Robotarium's {w} m x {h} m", p.width, p.height)));
    }
    let n = p.leaders + p.followers;
    if n > crate::MAX_ROBOTS {
        return Err(ExportError::World(format!("{n} robots, the Robotarium holds at most {}", crate::MAX_ROBOTS)));
    }
    Ok(())
}

/// Writes the experiment into `dir` (created if need be): `main.py`, `starts.json`, `README.md`;
/// the paths written.
pub fn write(dir: &Path, e: &Experiment) -> Result<Vec<PathBuf>, ExportError> {
    check_world(e.p)?;
    std::fs::create_dir_all(dir).map_err(|err| ExportError::Io(dir.to_path_buf(), err))?;
    let starts: Vec<serde_json::Value> = e.held_out.iter().map(start_json).collect();
    let files = [("main.py", script(e)?), ("starts.json", serde_json::Value::Array(starts).to_string()), ("README.md", readme(e))];
    let mut out = vec![];
    for (name, text) in files {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|err| ExportError::Io(path.clone(), err))?;
        out.push(path);
    }
    Ok(out)
}

fn readme(e: &Experiment) -> String {
    let p = e.p;
    format!(
        "# A learned herding leader on the Robotarium\n\n\
         Written by `swarm export robotarium`: {l} leader(s) drive {f} followers into the corner at \
         ({ax}, {ay}) of a {w} m x {h} m arena, mapped into the Robotarium's (x - {cx}, y - {cy}).\n\n\
         - `python3 main.py`: the experiment as the testbed runs it: the robots drive to their \
         start (the waypoint phase), then {t} model steps of {n} iterations each; the learned Q \
         picks the leader's heading every step, the followers flee by eq. 7, the Robotarium's \
         barrier certificates keep everyone apart and inside.\n\
         - `python3 main.py --starts starts.json [--horizon T]`: headless, one episode per start \
         ({k} held-out starts of the evaluation stream are in `starts.json`), one JSON line per \
         episode: final positions, success, chi, the Robotarium's error counts.\n\n\
         It needs `numpy` and the Robotarium simulator (`pip install robotarium-python-simulator`). \
         To run it on the real robots, submit `main.py` at https://www.robotarium.gatech.edu \
         (an account, then \"Create experiment\", {r} robots, the file as the main file); a \
         script that ends with \"No errors in your simulation!\" in the simulator is what the \
         testbed accepts.\n",
        l = p.leaders,
        f = p.followers,
        ax = p.anchor[0],
        ay = p.anchor[1],
        w = p.width,
        h = p.height,
        cx = p.width / 2.0,
        cy = p.height / 2.0,
        t = p.horizon,
        n = e.cfg.iterations_per_step,
        k = e.held_out.len(),
        r = p.leaders + p.followers,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use agents::model::Rng;

    #[test]
    fn the_script_has_one_export_line_and_exact_weights() {
        let p = HerdingParams::default();
        let net = QFunction::Sets(agents::nets::SetNet::random(4, 6, &mut Rng::new(3)));
        let s = ArenaState::random(&p, &mut Rng::new(4));
        let e = Experiment { net: &net, p: &p, cfg: UnicycleConfig::default(), start: s.clone(), held_out: vec![s] };
        assert_eq!(SCRIPT.matches(MARKER).count(), 1);
        let text = script(&e).unwrap();
        assert!(!text.contains(MARKER));
        let v = export_json(&e).unwrap();
        let back: Vec<f64> = serde_json::from_value(v["network"]["params"].clone()).unwrap();
        let QFunction::Sets(n) = &net else { unreachable!() };
        assert!(
            back.len() == n.params.len() && back.iter().zip(&n.params).all(|(&a, &b)| a == b as f64),
            "the weights are the f32 values exactly"
        );
    }

    #[test]
    fn an_arena_larger_than_the_robotariums_is_refused() {
        let p = HerdingParams { width: 4.0, ..Default::default() };
        let err = check_world(&p).unwrap_err().to_string();
        assert!(err.contains("4 m x 2 m") && err.contains("3.2"), "{err}");
    }
}
