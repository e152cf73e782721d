//! What one leader sees ([`LeaderView`]): itself, and the followers and other leaders within
//! delta of it (the distance rule of eq. 7). Everything that decides for a leader in a team
//! scenario is given only this view of the whole state.
//!
//! ```
//! use agents::model::{leader_view, ArenaState, HerdingParams};
//! let p = HerdingParams { leaders: 2, followers: 3, ..Default::default() };
//! let s = ArenaState { leaders: vec![[2.8, 1.8], [0.2, 0.2]], followers: vec![[1.6, 1.0], [2.5, 1.5], [0.1, 1.9]] };
//! let v = leader_view(&s, 0, &p);
//! assert_eq!(v.followers, vec![[1.6, 1.0], [2.5, 1.5]]); // (0.1, 1.9) is 2.7 m away
//! assert!(v.leaders.is_empty()); // the other leader is 3.1 m away
//! ```

use super::herding::{ArenaState, Vec2};
use super::params::HerdingParams;
use serde::{Deserialize, Serialize};

/// What one leader sees: itself, and the followers and other leaders within delta of it (the
/// distance rule of eq. 7: |r - l| <= delta), in their order in the state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaderView {
    /// The leader's own position.
    pub me: Vec2,
    /// Followers within delta.
    pub followers: Vec<Vec2>,
    /// Other leaders within delta.
    pub leaders: Vec<Vec2>,
}

/// True when `r` is within delta of `l` (the rule of eq. 7).
pub fn within_delta(l: Vec2, r: Vec2, p: &HerdingParams) -> bool {
    let d = [r[0] - l[0], r[1] - l[1]];
    d[0] * d[0] + d[1] * d[1] <= p.delta * p.delta
}

/// Leader `leader`'s view of `s`. Panics when `leader` is not a leader of `s`.
pub fn leader_view(s: &ArenaState, leader: usize, p: &HerdingParams) -> LeaderView {
    let me = s.leaders[leader];
    let followers = s.followers.iter().copied().filter(|&f| within_delta(me, f, p)).collect();
    let leaders = s.leaders.iter().enumerate().filter(|&(i, &o)| i != leader && within_delta(me, o, p)).map(|(_, &o)| o).collect();
    LeaderView { me, followers, leaders }
}

impl LeaderView {
    /// The view as a state of its own: the leader first (index 0), then the other leaders it
    /// sees, and the followers it sees. A policy of whole states run on it for leader 0 sees
    /// only what the leader sees.
    pub fn to_state(&self) -> ArenaState {
        let mut leaders = Vec::with_capacity(1 + self.leaders.len());
        leaders.push(self.me);
        leaders.extend_from_slice(&self.leaders);
        ArenaState { leaders, followers: self.followers.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_holds_what_is_within_delta_only() {
        let p = HerdingParams { leaders: 3, followers: 4, ..Default::default() };
        let s = ArenaState {
            leaders: vec![[1.0, 1.0], [2.4, 1.0], [2.6, 1.0]],
            followers: vec![[1.0, 2.0], [2.5, 1.0], [2.6, 1.9], [0.0, 0.0]],
        };
        let v = leader_view(&s, 0, &p);
        assert_eq!(v.me, [1.0, 1.0]);
        // (2.5, 1) is exactly delta away: inside, as eq. 7 counts it
        assert_eq!(v.followers, vec![[1.0, 2.0], [2.5, 1.0], [0.0, 0.0]]);
        assert_eq!(v.leaders, vec![[2.4, 1.0]]);
        let v = leader_view(&s, 2, &p);
        assert_eq!(v.leaders, vec![[2.4, 1.0]]);
        assert_eq!(v.followers, vec![[2.5, 1.0], [2.6, 1.9]]);
        let st = v.to_state();
        assert_eq!(st.leaders, vec![[2.6, 1.0], [2.4, 1.0]]);
        assert_eq!(leader_view(&st, 0, &p), v, "the view of a view is itself");
    }
}
