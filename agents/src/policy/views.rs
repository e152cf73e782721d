//! Policies that see only a leader's own view ([`ViewPolicy`]), and the wrapper that makes one a
//! [`Policy`] of whole states by building each leader's view first ([`Decentralised`]): greedy on
//! the team network ([`TeamGreedy`]) and any policy of states run on the view as a state of its
//! own ([`InView`]).

use super::baselines::heading_towards;
use super::rule::Policy;
use crate::model::{argmax, leader_view, ArenaState, HerdingParams, LeaderView, Rng, Vec2, HEADINGS};
use crate::nets::TeamNet;

/// A leader's decision rule that sees only its own view.
pub trait ViewPolicy {
    /// Short name for tables and traces.
    fn name(&self) -> String;
    /// The heading index in 0..8 of the leader whose view is `view`.
    fn heading_from_view(&mut self, view: &LeaderView, rng: &mut Rng) -> usize;
    /// Moves the anchor the policy herds to ([`Policy::set_anchor`]).
    fn set_anchor(&mut self, anchor: Vec2);
    /// The values the policy gave each heading at its last decision, if it scores headings.
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        None
    }
}

/// A [`ViewPolicy`] as a [`Policy`] of whole states: each leader's view is built first, and the
/// view is all the policy is given.
#[derive(Debug, Clone)]
pub struct Decentralised<P> {
    /// The policy of views.
    pub policy: P,
    p: HerdingParams,
}

impl<P: ViewPolicy> Decentralised<P> {
    /// `policy` for every leader of the world `p`, each on its own view.
    pub fn new(policy: P, p: HerdingParams) -> Self {
        Self { policy, p }
    }
}

impl<P: ViewPolicy> Policy for Decentralised<P> {
    fn name(&self) -> String {
        self.policy.name()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize {
        let view = leader_view(s, leader, &self.p);
        self.policy.heading_from_view(&view, rng)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
        self.policy.set_anchor(anchor);
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        self.policy.last_values()
    }
}

/// Greedy on the team network, from a view.
#[derive(Debug, Clone)]
pub struct TeamGreedy {
    net: TeamNet,
    p: HerdingParams,
    last: [f64; HEADINGS],
}

impl TeamGreedy {
    /// Greedy on `net` in the world `p`.
    pub fn new(net: TeamNet, p: HerdingParams) -> Self {
        Self { net, p, last: [0.0; HEADINGS] }
    }
}

impl ViewPolicy for TeamGreedy {
    fn name(&self) -> String {
        "team".into()
    }
    fn heading_from_view(&mut self, view: &LeaderView, _rng: &mut Rng) -> usize {
        self.last = self.net.view_values(view, &self.p);
        argmax(&self.last)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

/// A policy of whole states run on a leader's view ([`LeaderView::to_state`], the leader as
/// leader 0): `greedy` or `drive` restricted to what the leader sees. With no follower in sight
/// the leader heads for the arena's centre (from there delta reaches most of the arena).
#[derive(Debug, Clone)]
pub struct InView<P> {
    /// The policy of states.
    pub policy: P,
    p: HerdingParams,
}

impl<P: Policy> InView<P> {
    /// `policy` on the views of the world `p`.
    pub fn new(policy: P, p: HerdingParams) -> Self {
        Self { policy, p }
    }
}

impl<P: Policy> ViewPolicy for InView<P> {
    fn name(&self) -> String {
        format!("{}@view", self.policy.name())
    }
    fn heading_from_view(&mut self, view: &LeaderView, rng: &mut Rng) -> usize {
        if view.followers.is_empty() {
            let c = [0.5 * self.p.width, 0.5 * self.p.height];
            return heading_towards([c[0] - view.me[0], c[1] - view.me[1]]);
        }
        self.policy.heading(&view.to_state(), 0, rng)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
        self.policy.set_anchor(anchor);
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        self.policy.last_values()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{within_delta, Frame};
    use crate::nets::{TeamActivations, TeamViews};
    use crate::policy::OneStep;

    #[test]
    fn a_view_with_nothing_in_sight() {
        let p = HerdingParams { leaders: 2, followers: 2, ..Default::default() };
        let s = ArenaState { leaders: vec![[0.1, 0.1], [2.9, 1.9]], followers: vec![[2.9, 0.1], [0.1, 1.95]] };
        let v = leader_view(&s, 0, &p);
        assert!(v.followers.is_empty() && v.leaders.is_empty());
        let mut rng = Rng::new(1);
        let net = TeamNet::random(8, 16, &mut rng);
        let q = net.view_values(&v, &p);
        assert!(q.iter().all(|x| x.is_finite()), "{q:?}");
        // the batched pass takes empty sets too, and agrees with the single one
        let mut views = TeamViews::default();
        views.push(&s, 0, &p, Frame::of(&p));
        views.push(&s, 1, &p, Frame::of(&p));
        assert_eq!((views.follower_start.clone(), views.leader_start.clone()), (vec![0, 0, 0], vec![0, 0, 0]));
        let mut act = TeamActivations::default();
        net.forward(&views, &mut act);
        for (k, qk) in q.iter().enumerate() {
            assert!((act.q[k] as f64 - qk).abs() < 1e-5);
        }
        // the baselines restricted to the view head for the centre
        let mut g = InView::new(OneStep::new(p.clone()), p.clone());
        assert_eq!(g.heading_from_view(&v, &mut rng), 1);
        let mut t = TeamGreedy::new(net, p.clone());
        assert!(t.heading_from_view(&v, &mut rng) < HEADINGS);
    }

    /// The command and the input of a leader do not change when a follower outside its delta
    /// moves, and change when one inside does.
    #[test]
    fn a_leader_ignores_what_it_cannot_see() {
        let p = HerdingParams { leaders: 2, followers: 6, ..Default::default() };
        let mut rng = Rng::new(7);
        let net = TeamNet::random(16, 32, &mut rng);
        let s = ArenaState {
            leaders: vec![[2.0, 1.2], [0.6, 0.4]],
            followers: vec![[1.5, 1.0], [1.8, 0.7], [2.4, 1.5], [0.2, 0.3], [0.1, 1.9], [1.0, 0.9]],
        };
        let v0 = leader_view(&s, 0, &p);
        let q0 = net.heading_values(&s, 0, &p);
        let k0 = argmax(&q0);
        let mut pol = Decentralised::new(TeamGreedy::new(net.clone(), p.clone()), p.clone());
        assert_eq!(pol.heading(&s, 0, &mut rng), k0);
        // follower 3 at (0.2, 0.3) is 2.0 m from leader 0: moving it anywhere outside delta
        // changes nothing for leader 0 (it is in leader 1's view, whose values do change)
        let q1_before = net.heading_values(&s, 1, &p);
        for to in [[0.0, 0.0], [0.3, 1.9], [0.45, 0.1]] {
            let mut t = s.clone();
            t.followers[3] = to;
            assert!(!within_delta(t.leaders[0], to, &p));
            assert_eq!(leader_view(&t, 0, &p), v0);
            assert_eq!(net.heading_values(&t, 0, &p), q0);
            assert_eq!(pol.heading(&t, 0, &mut rng), k0);
            assert_ne!(net.heading_values(&t, 1, &p), q1_before);
        }
        // the other leader moving within its own part of the arena, unseen, changes nothing
        let mut t = s.clone();
        t.leaders[1] = [0.3, 0.3];
        assert_eq!(net.heading_values(&t, 0, &p), q0);
        // a follower inside delta moving changes the view and the values, and the heading
        let mut changed_heading = false;
        for to in [[1.9, 1.1], [2.1, 1.3], [1.2, 1.4], [2.5, 0.5], [2.0, 0.2], [1.6, 1.9]] {
            let mut t = s.clone();
            t.followers[0] = to;
            assert!(within_delta(t.leaders[0], to, &p));
            assert_ne!(leader_view(&t, 0, &p), v0);
            assert_ne!(net.heading_values(&t, 0, &p), q0);
            changed_heading |= pol.heading(&t, 0, &mut rng) != k0;
        }
        assert!(changed_heading, "no move of a visible follower changed the heading");
        // and the restricted baseline likewise
        let mut g = Decentralised::new(InView::new(OneStep::new(p.clone()), p.clone()), p.clone());
        let k = g.heading(&s, 0, &mut rng);
        let vals = g.last_values();
        let mut t = s.clone();
        t.followers[3] = [0.0, 0.0];
        assert_eq!((g.heading(&t, 0, &mut rng), g.last_values()), (k, vals));
    }
}
