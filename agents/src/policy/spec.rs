//! A policy named on a command line or in a scenario ([`PolicySpec`]): a baseline's name or a
//! Q-file's path, built for a world; and the same policy with every leader deciding from its
//! own view ([`decentralised`]).

use super::baselines::{Drive, OneStep, Planner, Split};
use super::greedy::Greedy;
use super::lookahead::LookaheadPolicy;
use super::rule::{Policy, RandomPolicy};
use super::search::SearchBound;
use super::views::{Decentralised, InView, TeamGreedy};
use crate::model::{HerdingParams, TrainParams};
use crate::nets::{QFunction, QModel};
use serde::{Deserialize, Serialize};

/// A policy named on a command line or in a scenario: a baseline's name or a Q-file's path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum PolicySpec {
    /// Uniformly random headings.
    Random,
    /// One-step greedy with the known model (`greedy` or `one-step`).
    OneStep,
    /// Drive from behind the flock's centre.
    Drive,
    /// The planner with the known model.
    Plan {
        /// Macro-steps.
        depth: usize,
        /// Ticks per macro-step.
        hold: usize,
    },
    /// Greedy on the Q-network in this file.
    QFile(std::path::PathBuf),
    /// The Q-network in this file with a lookahead of `hold` ticks in the known model
    /// ([`LookaheadPolicy`], one leader).
    Lookahead {
        /// Ticks each heading is held in the lookahead.
        hold: usize,
        /// The Q-file.
        path: std::path::PathBuf,
    },
    /// Several leaders: the followers split by angle around the anchor, each leader drives its
    /// share ([`Split`], full sight).
    Split,
    /// The search upper bound with the known model ([`SearchBound`]): a measurement tool.
    Search {
        /// Sequences kept at every depth.
        width: usize,
        /// Macro-steps per sequence.
        depth: usize,
        /// Ticks per macro-step.
        hold: usize,
    },
    /// One-step greedy on each leader's own view ([`InView`]).
    GreedyView,
    /// Drive on each leader's own view.
    DriveView,
}

/// The planner's default search: 3 macro-steps of 3 ticks.
pub const PLAN_DEFAULT: (usize, usize) = (3, 3);

/// The lookahead's default: each heading held 5 ticks.
pub const LOOKAHEAD_DEFAULT: usize = 5;

/// The search bound's default: a beam of 64 sequences of 8 macro-steps of 5 ticks.
pub const SEARCH_DEFAULT: (usize, usize, usize) = (64, 8, 5);

impl PolicySpec {
    /// Every form [`PolicySpec::from_str`](std::str::FromStr) accepts, as (form, an example of it,
    /// what it is): help texts and references are written from this list.
    pub const FORMS: &[(&str, &str, &str)] = &[
        ("random", "random", "uniformly random headings"),
        ("greedy", "greedy", "one-step greedy with the known model (the same as one-step)"),
        ("one-step", "one-step", "one-step greedy with the known model"),
        ("drive", "drive", "drive from behind the flock's centre"),
        ("split", "split", "several leaders: the followers split by angle around the anchor, each leader drives its share"),
        ("greedy-view", "greedy-view", "one-step greedy on each leader's own view"),
        ("drive-view", "drive-view", "drive on each leader's own view"),
        ("plan", "plan", "the planner with the known model, 3 macro-steps of 3 ticks"),
        ("plan:DEPTHxHOLD", "plan:4x2", "the planner, DEPTH (1 ..= 6) macro-steps of HOLD ticks"),
        ("search", "search", "the search upper bound, a measurement tool (one leader, about a millisecond a decision): beam search with the known model, 64 sequences of 8 macro-steps of 5 ticks"),
        ("search:WIDTHxDEPTHxHOLD", "search:16x4x4", "the search bound, WIDTH (1 ..= 4096) sequences of DEPTH (1 ..= 32) macro-steps of HOLD (1 ..= 50) ticks"),
        ("FILE.json", "models/qnet.json", "greedy on the Q-network in this file (any path ending in .json or holding a /)"),
        ("lookahead:FILE.json", "lookahead:models/anywhere-lookahead-seed0.json", "the Q-network in this file with a lookahead (one leader): each heading held 5 ticks in the known model, valued by the scenario's shaped rewards and the network's value at the end, or the network's own value if larger"),
        ("lookahead:HOLD:FILE.json", "lookahead:3:models/anywhere-lookahead-seed0.json", "the same, each heading held HOLD (1 ..= 50) ticks"),
    ];
}

impl std::str::FromStr for PolicySpec {
    type Err = String;
    /// `random`, `greedy` / `one-step`, `drive`, `split`, `greedy-view`, `drive-view`, `plan`, `plan:DEPTHxHOLD` (e.g. `plan:4x2`), or a path.
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "random" => Self::Random,
            "greedy" | "one-step" => Self::OneStep,
            "drive" => Self::Drive,
            "split" => Self::Split,
            "greedy-view" => Self::GreedyView,
            "drive-view" => Self::DriveView,
            "plan" => Self::Plan { depth: PLAN_DEFAULT.0, hold: PLAN_DEFAULT.1 },
            _ if s.starts_with("plan:") => {
                let rest = &s[5..];
                let (d, h) = rest.split_once('x').ok_or_else(|| format!("policy `{s}`: expected plan:DEPTHxHOLD, e.g. plan:3x3"))?;
                let depth = d.parse::<usize>().map_err(|e| format!("policy `{s}`: depth `{d}`: {e}"))?;
                let hold = h.parse::<usize>().map_err(|e| format!("policy `{s}`: hold `{h}`: {e}"))?;
                if depth == 0 || hold == 0 || depth > 6 {
                    return Err(format!("policy `{s}`: depth must be 1..=6 and hold >= 1"));
                }
                Self::Plan { depth, hold }
            }
            "search" => Self::Search { width: SEARCH_DEFAULT.0, depth: SEARCH_DEFAULT.1, hold: SEARCH_DEFAULT.2 },
            _ if s.starts_with("search:") => {
                let parts: Vec<&str> = s[7..].split('x').collect();
                let [w, d, h] = parts[..] else {
                    return Err(format!("policy `{s}`: expected search:WIDTHxDEPTHxHOLD, e.g. search:64x8x5"));
                };
                let num = |name, v, max| whole(s, name, v, max);
                Self::Search { width: num("width", w, 4096)?, depth: num("depth", d, 32)?, hold: num("hold", h, 50)? }
            }
            _ if s.starts_with("lookahead:") => {
                let rest = &s[10..];
                let (hold, path) = match rest.split_once(':') {
                    Some((h, path)) if !h.is_empty() && h.bytes().all(|b| b.is_ascii_digit()) => (whole(s, "hold", h, 50)?, path),
                    _ => (LOOKAHEAD_DEFAULT, rest),
                };
                if path.is_empty() {
                    return Err(format!("policy `{s}`: expected lookahead:FILE.json or lookahead:HOLD:FILE.json"));
                }
                Self::Lookahead { hold, path: path.into() }
            }
            _ if s.ends_with(".json") || s.contains('/') => Self::QFile(s.into()),
            _ => return Err(format!("unknown policy `{s}`: expected random, greedy, one-step, drive, split, greedy-view, drive-view, plan, plan:DEPTHxHOLD, search, search:WIDTHxDEPTHxHOLD, lookahead:FILE.json, lookahead:HOLD:FILE.json or the path of a Q-network .json file")),
        })
    }
}

/// `v`, the field `name` of the policy `s`, as a whole number in 1..=`max`.
fn whole(s: &str, name: &str, v: &str, max: usize) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("policy `{s}`: {name} `{v}` must be a whole number in 1..={max}")),
    }
}

impl TryFrom<String> for PolicySpec {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<PolicySpec> for String {
    fn from(p: PolicySpec) -> String {
        p.to_string()
    }
}

impl std::fmt::Display for PolicySpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Random => write!(f, "random"),
            Self::OneStep => write!(f, "one-step"),
            Self::Drive => write!(f, "drive"),
            Self::Plan { depth, hold } => write!(f, "plan:{depth}x{hold}"),
            Self::QFile(p) => write!(f, "{}", p.display()),
            Self::Lookahead { hold, path } => write!(f, "lookahead:{hold}:{}", path.display()),
            Self::Split => write!(f, "split"),
            Self::Search { width, depth, hold } => write!(f, "search:{width}x{depth}x{hold}"),
            Self::GreedyView => write!(f, "greedy-view"),
            Self::DriveView => write!(f, "drive-view"),
        }
    }
}

impl PolicySpec {
    /// Builds the policy for the world `p`, the rewards of `t` valuing a lookahead; a Q-file is
    /// loaded and its layout checked.
    pub fn build(&self, p: &HerdingParams, t: &TrainParams) -> Result<Box<dyn Policy + Send>, String> {
        Ok(match self {
            Self::Random => Box::new(RandomPolicy),
            Self::OneStep => Box::new(OneStep::new(p.clone())),
            Self::Drive => Box::new(Drive::new(p.clone())),
            Self::Plan { depth, hold } => Box::new(Planner::new(p.clone(), *depth, *hold)),
            Self::Split => Box::new(Split::new(p.clone())),
            Self::Search { width, depth, hold } => Box::new(SearchBound::with(p.clone(), *width, *depth, *hold)),
            Self::GreedyView => {
                let view = InView::new(OneStep::new(p.clone()), p.clone());
                Box::new(Decentralised::new(view, p.clone()))
            }
            Self::DriveView => {
                let view = InView::new(Drive::new(p.clone()), p.clone());
                Box::new(Decentralised::new(view, p.clone()))
            }
            Self::QFile(path) => {
                let model = QModel::load(path).map_err(|e| e.to_string())?;
                Box::new(Greedy::new(model, p.clone(), format!("q:{}", path.display()))?)
            }
            Self::Lookahead { hold, path } => {
                let model = QModel::load(path).map_err(|e| e.to_string())?;
                let label = format!("lookahead:{hold}:{}", path.display());
                Box::new(LookaheadPolicy::new(model, p.clone(), t, *hold, label).map_err(|e| format!("{}: {e}", path.display()))?)
            }
        })
    }
}

/// The policy of `spec` with every leader deciding from its own view only: the view is built
/// first ([`crate::model::leader_view`]) and it is all the policy is given ([`Decentralised`]). A team
/// Q-network acts on the view as it is ([`TeamGreedy`], an empty view included); any other
/// policy of whole states acts on the view as a state of its own, and heads for the arena's
/// centre while it sees no follower ([`InView`]). A Q-network of another kind needs every
/// follower and is refused.
pub fn decentralised(spec: &PolicySpec, p: &HerdingParams, t: &TrainParams) -> Result<Box<dyn Policy + Send>, String> {
    match spec {
        // already a leader's view, inside
        PolicySpec::GreedyView | PolicySpec::DriveView => spec.build(p, t),
        PolicySpec::Lookahead { path, .. } => Err(format!(
            "{}: the lookahead plays a leader that sees every follower; with visibility = \"delta\" use a team network",
            path.display()
        )),
        PolicySpec::QFile(path) => {
            let model = crate::nets::QModel::load(path).map_err(|e| e.to_string())?;
            match model.net {
                QFunction::Team(net) => Ok(Box::new(Decentralised::new(TeamGreedy::new(net, p.clone()), p.clone()))),
                other => Err(format!(
                    "{}: a Q-network of kind {:?} acts on every follower; a leader that sees only what is within delta needs a team network (network = \"team\")",
                    path.display(),
                    other.layout().network
                )),
            }
        }
        _ => Ok(Box::new(Decentralised::new(InView::new(spec.build(p, t)?, p.clone()), p.clone()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{leader_view, ArenaState, Rng, HEADINGS};

    #[test]
    fn the_team_baselines_are_policy_specs() {
        let p = HerdingParams { leaders: 2, followers: 10, ..Default::default() };
        let s = ArenaState::random(&p, &mut Rng::new(4));
        for name in ["split", "greedy-view", "drive-view"] {
            let spec: PolicySpec = name.parse().unwrap();
            assert_eq!(spec.to_string(), name);
            let mut pol = spec.build(&p, &TrainParams::default()).unwrap();
            assert!(pol.heading(&s, 1, &mut Rng::new(0)) < HEADINGS);
        }
        // greedy on each view is greedy of the view as a state of its own
        let mut pol = PolicySpec::GreedyView.build(&p, &TrainParams::default()).unwrap();
        let v = leader_view(&s, 1, &p);
        assert_eq!(pol.heading(&s, 1, &mut Rng::new(0)), OneStep::new(p.clone()).heading(&v.to_state(), 0, &mut Rng::new(0)));
    }

    #[test]
    fn a_lookahead_names_its_hold_and_network_and_plays_the_learners_lookahead() {
        let dir = std::env::temp_dir().join(format!("swarm-lookahead-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (p, t) = (HerdingParams::default(), TrainParams { success_bonus: 0.2, ..TrainParams::default() });
        let net = QFunction::random(&p, &t, &mut Rng::new(5));
        let file = dir.join("q.json");
        QModel { net: net.clone(), followers: p.followers, leaders: 1, sort_followers: false }.save(&file).unwrap();
        let path = file.display().to_string();
        let spec: PolicySpec = format!("lookahead:{path}").parse().unwrap();
        assert_eq!(spec, PolicySpec::Lookahead { hold: LOOKAHEAD_DEFAULT, path: file.clone() });
        let three: PolicySpec = format!("lookahead:3:{path}").parse().unwrap();
        assert_eq!(three.to_string(), format!("lookahead:3:{path}"));
        assert_eq!(three.to_string().parse::<PolicySpec>().unwrap(), three);
        for bad in ["lookahead:", "lookahead:0:q.json", "lookahead:51:q.json", "lookahead:3:"] {
            assert!(bad.parse::<PolicySpec>().is_err(), "{bad}");
        }
        // the policy is the learner's lookahead, valued with the scenario's rewards
        let mut pol = three.build(&p, &t).unwrap();
        let look = crate::policy::Lookahead::trained(3);
        let mut rng = Rng::new(6);
        let mut not_greedy = 0;
        for _ in 0..40 {
            let s = ArenaState::random(&p, &mut rng);
            let k = pol.heading(&s, 0, &mut Rng::new(0));
            assert_eq!(k, look.heading(&net, &s, &p, &t, &mut vec![]));
            // the values it shows are the network's own
            let own = net.heading_values(&crate::nets::q_view(&s, false, p.anchor), 0, &p, &mut vec![]);
            assert_eq!(pol.last_values(), Some(own));
            not_greedy += usize::from(k != crate::model::argmax(&own));
        }
        assert!(not_greedy > 0, "the lookahead changes some of the network's headings");
        // one leader, and a leader that sees every follower
        let two = HerdingParams { leaders: 2, ..p.clone() };
        assert!(three.build(&two, &t).err().unwrap().contains("one leader"));
        assert!(decentralised(&three, &p, &t).err().unwrap().contains("every follower"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
