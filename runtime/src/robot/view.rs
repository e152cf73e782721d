//! What a leader sees with `visibility = "delta"`: the leader discards what lies beyond delta
//! of it before its policy sees the state.

use agents::model::ArenaState;
use agents::params::HerdingParams;

/// The view of leader `id` of `state` into `seen`: every leader, and the followers within
/// delta of it; with none in sight, one stand-in follower at the arena's centre, so that the
/// leader heads there to find the flock.
pub fn delta_view(state: &ArenaState, id: usize, p: &HerdingParams, seen: &mut ArenaState) {
    let me = state.leaders[id];
    seen.leaders.clone_from(&state.leaders);
    seen.followers.clear();
    seen.followers.extend(state.followers.iter().filter(|f| ((f[0] - me[0]).powi(2) + (f[1] - me[1]).powi(2)).sqrt() <= p.delta));
    if seen.followers.is_empty() {
        seen.followers.push([p.width / 2.0, p.height / 2.0]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(s: &ArenaState) -> ArenaState {
        let mut seen = ArenaState { leaders: vec![], followers: vec![] };
        delta_view(s, 0, &HerdingParams::default(), &mut seen);
        seen
    }

    #[test]
    fn a_follower_beyond_delta_is_not_seen_and_one_within_is() {
        // delta = 1.5: the leader at (2.8, 1.8) sees (2.0, 1.0) (1.13 away), not (0.5, 0.5)
        let s = ArenaState { leaders: vec![[2.8, 1.8]], followers: vec![[2.0, 1.0], [0.5, 0.5]] };
        assert_eq!(view(&s).followers, [[2.0, 1.0]]);
        let mut moved = s.clone();
        moved.followers[1] = [0.2, 0.9];
        assert_eq!(view(&moved), view(&s), "a follower moving outside delta changes nothing");
        moved.followers[0] = [2.1, 1.0];
        assert_ne!(view(&moved), view(&s), "one moving inside does");
        let alone = ArenaState { leaders: vec![[2.8, 1.8]], followers: vec![[0.1, 0.1]] };
        assert_eq!(view(&alone).followers, [[1.5, 1.0]], "with no follower in sight, the arena's centre");
    }
}
