//! The learner's potential-shaped reward of a tick ([`shaped_reward`]) and the share of
//! followers pinned against a wall away from the anchor ([`pinned_fraction`]): the reward a
//! learner is trained on, and that a lookahead with its network values headings by.

use super::herding::{cost, herded_fraction, mean_cost, ArenaState, Vec2};
use super::params::HerdingParams;
use super::train_params::TrainParams;

/// The reward of a tick from `before` to `after` under the learner's shaping: the potential
/// Phi = J + w max_j C(f_j) falls (Phi(s) - discount Phi(s'), Ng et al. 1999), plus
/// `success_bonus` when every follower ends the tick within the success radius, less
/// `wall_penalty` times the fraction of followers against a wall away from the anchor
/// ([`pinned_fraction`]).
pub fn shaped_reward(before: &ArenaState, after: &ArenaState, h: &HerdingParams, t: &TrainParams) -> f64 {
    let phi = |s: &ArenaState| {
        let far = s.followers.iter().map(|&f| cost(f, h.anchor)).fold(0.0, f64::max);
        mean_cost(&s.followers, h.anchor) + t.shaping_max * far
    };
    let done = herded_fraction(&after.followers, h) == 1.0;
    let penalty = if t.wall_penalty > 0.0 { t.wall_penalty * pinned_fraction(&after.followers, h, t.wall_margin) } else { 0.0 };
    phi(before) - t.discount * phi(after) + if done { t.success_bonus } else { 0.0 } - penalty
}

/// The fraction of `followers` within `margin` of a wall and outside the success radius: the
/// ones a leader cannot get behind, pinned where they do not belong.
pub fn pinned_fraction(followers: &[Vec2], h: &HerdingParams, margin: f64) -> f64 {
    if followers.is_empty() {
        return 0.0;
    }
    let r = h.herd_radius();
    let r2 = r * r;
    let pinned = followers
        .iter()
        .filter(|&&f| {
            let wall = f[0].min(h.width - f[0]).min(f[1]).min(h.height - f[1]);
            wall < margin && cost(f, h.anchor) > r2
        })
        .count();
    pinned as f64 / followers.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaping_rewards_bringing_the_straggler_in() {
        let h = HerdingParams::default();
        let t = TrainParams { discount: 1.0, success_bonus: 0.0, ..Default::default() };
        let s = ArenaState { leaders: vec![[2.0, 2.0]], followers: vec![[0.1, 0.1], [1.0, 0.0]] };
        let mut after = s.clone();
        after.followers[1] = [0.9, 0.0];
        // J falls by (1 - 0.81) / 2, the farthest by 1 - 0.81
        let r = shaped_reward(&s, &after, &h, &t);
        assert!((r - (0.095 + 0.19)).abs() < 1e-12, "{r}");
        after.followers[1] = [0.4, 0.0];
        let bonus = TrainParams { success_bonus: 0.5, ..t.clone() };
        assert!((shaped_reward(&s, &after, &h, &bonus) - shaped_reward(&s, &after, &h, &t) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn the_wall_penalty_counts_the_followers_pinned_away_from_the_anchor() {
        // anchor at (1.5, 0), the middle of the bottom wall; margin 0.2 m
        let h = HerdingParams { anchor: [1.5, 0.0], ..HerdingParams::default() };
        let t = TrainParams { discount: 1.0, success_bonus: 0.0, wall_penalty: 0.4, wall_margin: 0.2, ..Default::default() };
        // against the bottom wall but herded; against the left wall far away; against the top
        // wall far away; in the open
        let followers = vec![[1.5, 0.05], [0.1, 1.0], [2.0, 1.9], [1.5, 1.0]];
        assert_eq!(pinned_fraction(&followers, &h, 0.2), 0.5);
        assert_eq!(pinned_fraction(&followers, &h, 0.05), 0.0);
        let s = ArenaState { leaders: vec![[2.5, 1.0]], followers };
        let free = TrainParams { wall_penalty: 0.0, ..t.clone() };
        let d = shaped_reward(&s, &s, &h, &free) - shaped_reward(&s, &s, &h, &t);
        assert!((d - 0.2).abs() < 1e-12, "{d}");
    }
}
