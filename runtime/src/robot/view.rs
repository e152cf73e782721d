//! What a leader sees with `visibility = "delta"`: the followers and the other leaders within
//! delta of it. The leader process receives the whole state and discards the rest before its
//! policy sees it: its policy is `Scenario::leader_policy`, which builds the leader's view
//! (`agents::model::leader_view`) and gives the policy that view alone. A trainee acts on
//! `leader_view(..).to_state()`, itself first.

#[cfg(test)]
mod tests {
    use crate::scenario::{Scenario, Visibility};
    use agents::model::{ArenaState, Rng};
    use agents::policy::PolicySpec;

    /// A leader's heading and values in `s` under the scenario's policy.
    fn decide(sc: &Scenario, s: &ArenaState, leader: usize) -> (usize, Option<[f64; 8]>) {
        let mut policy = sc.leader_policy().expect("the policy builds");
        let k = policy.heading(s, leader, &mut Rng::new(7));
        (k, policy.last_values())
    }

    fn team_scenario() -> Scenario {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut sc = Scenario::load(Some(&dir.join("scenarios/leaders-2.toml"))).expect("leaders-2.toml");
        sc.run.policy = PolicySpec::QFile(dir.join("models/leaders-2-seed0.json"));
        sc
    }

    // 2 leaders, 10 followers; leader 0 at (2.6, 1.6) sees within 1.5 m; leader 1 far left
    fn state() -> ArenaState {
        let followers =
            vec![[1.5, 1.0], [1.8, 1.2], [2.0, 0.8], [1.6, 1.4], [2.2, 1.1], [1.9, 0.6], [0.3, 0.2], [0.5, 0.4], [0.2, 1.8], [0.4, 1.5]];
        ArenaState { leaders: vec![[2.6, 1.6], [0.4, 0.9]], followers }
    }

    #[test]
    fn a_leaders_command_does_not_change_when_a_robot_outside_its_delta_moves() {
        let sc = team_scenario();
        assert_eq!(sc.run.visibility, Visibility::Delta);
        let s = state();
        let (k, values) = decide(&sc, &s, 0);
        assert!(values.is_some_and(|v| v.iter().all(|x| x.is_finite())), "{values:?}");
        // follower 6 (0.3, 0.2) and leader 1 are beyond 1.5 m of leader 0
        let mut far = s.clone();
        far.followers[6] = [0.1, 0.6];
        far.leaders[1] = [0.6, 1.1];
        assert_eq!(decide(&sc, &far, 0), (k, values), "robots beyond delta moved: nothing changes");
        // follower 0 (1.5, 1.0), 1.25 m away, moves within delta
        let mut near = s.clone();
        near.followers[0] = [1.7, 0.9];
        assert_ne!(decide(&sc, &near, 0).1, values, "a follower within delta moved: the values change");
        // leader 1 coming within delta changes them too
        let mut partner = s.clone();
        partner.leaders[1] = [1.6, 1.9];
        assert_ne!(decide(&sc, &partner, 0).1, values);
    }

    #[test]
    fn a_baseline_under_delta_visibility_sees_only_its_view_and_a_full_sight_network_is_refused() {
        let mut sc = team_scenario();
        sc.run.policy = PolicySpec::Drive;
        let s = state();
        let k = decide(&sc, &s, 0).0;
        let mut far = s.clone();
        far.followers[7] = [0.9, 0.1];
        assert_eq!(decide(&sc, &far, 0).0, k);
        // with nothing in sight, the arena's centre: from (0.1, 1.9) that is down and right
        let alone = ArenaState { leaders: vec![[0.1, 1.9], [2.9, 0.1]], followers: vec![[2.5, 0.2]; 10] };
        assert_eq!(decide(&sc, &alone, 0).0, 7, "heading 7pi/4");
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        sc.run.policy = PolicySpec::QFile(dir.join("models/default-seed0.json"));
        let e = sc.leader_policy().err().expect("a set network needs every follower");
        assert!(e.contains("needs a team network"), "{e}");
    }
}
