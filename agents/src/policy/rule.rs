//! The policy trait: a leader's decision rule ([`Policy`]), what every baseline, Q-greedy policy
//! and view policy implements and what the evaluator runs; and the uniformly random baseline.
//!
//! ```
//! use agents::policy::{Policy, Drive};
//! use agents::model::{ArenaState, HerdingParams, Rng};
//! let p = HerdingParams::default();
//! let s = ArenaState { leaders: vec![[2.8, 1.8]], followers: vec![[1.5, 1.0]] };
//! let mut d = Drive::new(p.clone());
//! let k = d.heading(&s, 0, &mut Rng::new(0));
//! assert_eq!(k, 5); // down-left, towards the point behind the flock
//! ```

use crate::model::{ArenaState, Rng, Vec2, HEADINGS};

/// A leader's decision rule: which heading leader `leader` takes in state `s`.
pub trait Policy {
    /// Short name for tables and traces.
    fn name(&self) -> String;
    /// The heading index in 0..8; `rng` is the only randomness it may use.
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize;
    /// Moves the anchor the policy herds to (each episode's, when the scenario draws one per
    /// episode). Every policy that reads the anchor must follow it: no default.
    fn set_anchor(&mut self, anchor: Vec2);
    /// The values the policy gave each heading at its last decision, if it scores headings.
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        None
    }
}

/// A boxed policy is a policy (so that the view wrappers take any built policy).
impl<P: Policy + ?Sized> Policy for Box<P> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize {
        (**self).heading(s, leader, rng)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        (**self).set_anchor(anchor)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        (**self).last_values()
    }
}

/// Uniformly random headings.
#[derive(Debug, Clone, Default)]
pub struct RandomPolicy;

impl Policy for RandomPolicy {
    fn name(&self) -> String {
        "random".into()
    }
    fn heading(&mut self, _s: &ArenaState, _leader: usize, rng: &mut Rng) -> usize {
        rng.below(HEADINGS)
    }
    fn set_anchor(&mut self, _anchor: Vec2) {}
}
