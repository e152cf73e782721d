//! The flags that say which world a command plays in (`--engine`, `--kinematics`, `--collisions`) and what
//! counts as herded there (`--anchor`, `--radius`, `--radius-rule`), shared by every command that has them.
//! A flag not given leaves the scenario's field as it is.

use super::flags::{self, Build};
use super::EngineArg;
use crate::scenario::Kinematics;
use agents::model::RadiusRule;
use clap::Args;

/// Which world, and the success radius in it.
#[derive(Debug, Clone, Args)]
pub struct WorldArgs {
    /// The world's integrator: `rapier` (discs and walls) or `ideal` (the paper's point masses)
    /// (default: the scenario's run.engine).
    #[arg(long, value_enum)]
    pub engine: Option<EngineArg>,
    /// How a robot moves: `holonomic` (points or discs, as the engine says) or `unicycle` (the
    /// Robotarium's GRITSbot with barrier certificates) (default: the scenario's run.kinematics).
    #[arg(long, value_parser = ["holonomic", "unicycle"])]
    pub kinematics: Option<String>,
    /// Robot discs collide (on) or are points (off); walls always hold (default: the
    /// scenario's run.collisions).
    #[arg(long, value_parser = ["on", "off"])]
    pub collisions: Option<String>,
    /// The anchor the followers are driven to, `X,Y` in metres inside the arena, for every
    /// episode (also in a scenario that draws one per episode); the leaders start by the
    /// scenario's herding.leader_start_rule (default: the scenario's anchor or anchor region).
    #[arg(long, value_name = "X,Y")]
    pub anchor: Option<flags::Point>,
    /// The success radius r, metres (default: the scenario's herding.success_radius).
    #[arg(long, value_name = "M", value_parser = flags::field::<f64>("herding.success_radius"))]
    pub radius: Option<f64>,
    /// `fixed` (r = radius) or `density` (r = radius x sqrt(followers / 5), the paper's
    /// density for any flock) (default: the scenario's herding.success_radius_rule).
    #[arg(long, value_parser = ["fixed", "density"])]
    pub radius_rule: Option<String>,
}

impl WorldArgs {
    /// Applies the flags given to `b`'s scenario.
    pub fn apply(&self, b: &mut Build) {
        b.set("engine", "run.engine", self.engine, |s, e| s.run.engine = e.into());
        b.set("kinematics", "run.kinematics", self.kinematics.as_deref(), |s, k| {
            s.run.kinematics = if k == "unicycle" { Kinematics::Unicycle } else { Kinematics::Holonomic }
        });
        b.set("collisions", "run.collisions", self.collisions.as_deref(), |s, c| s.run.collisions = c == "on");
        b.set("anchor", "herding.anchor", self.anchor, |s, a| s.herding.fix_anchor(a.0));
        b.set("radius", "herding.success_radius", self.radius, |s, r| s.herding.success_radius = r);
        b.set("radius-rule", "herding.success_radius_rule", self.radius_rule.as_deref(), |s, r| {
            s.herding.success_radius_rule = if r == "density" { RadiusRule::Density } else { RadiusRule::Fixed }
        });
    }
}
