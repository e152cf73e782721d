//! Which robot is what: pure decisions from the scenario and the robot's id.

use crate::scenario::{Fault, FaultKind, Scenario};

/// What robot `id` of a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A leader acting on the scenario's policy.
    Leader,
    /// A leader of a training run: exploration around greedy on the learner's newest weights,
    /// its transitions streamed to the learner.
    Trainee,
    /// A follower: the repulsion of eq. 7 from the leaders.
    Follower,
}

impl Role {
    /// The role of robot `id` under `scenario`: a leader when `id < leaders`, a trainee when
    /// that leader is in a training run; `None` for an id the scenario does not have.
    pub fn of(scenario: &Scenario, id: usize) -> Option<Role> {
        let p = &scenario.herding;
        match id {
            _ if id >= p.leaders + p.followers => None,
            _ if id >= p.leaders => Some(Role::Follower),
            _ if scenario.run.training => Some(Role::Trainee),
            _ => Some(Role::Leader),
        }
    }

    /// `leader` or `follower`: the name in logs, the summary and the recorder.
    pub fn name(self) -> &'static str {
        match self {
            Role::Leader | Role::Trainee => "leader",
            Role::Follower => "follower",
        }
    }
}

/// The role name of robot `id` (`leader` or `follower`), for ids the scenario has.
pub fn role_name(scenario: &Scenario, id: usize) -> &'static str {
    Role::of(scenario, id).map_or("follower", Role::name)
}

/// The faults of the scenario that hit robot `id` in its `incarnation`: only the first (a
/// restarted robot is not killed again).
pub fn faults_of(scenario: &Scenario, id: usize, incarnation: u32) -> Vec<Fault> {
    if incarnation > 0 {
        return vec![];
    }
    scenario.faults.iter().filter(|f| f.robot() == Some(id)).cloned().collect()
}

/// What a fault does to a robot at `tick` (`end`: the episode's end state, which gets no command).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultAction {
    /// Nothing this tick.
    None,
    /// The robot kills itself (SIGKILL).
    Kill,
    /// The robot sleeps this long before it answers.
    Stall(u64),
    /// Every velocity of the command becomes this.
    Velocity([f64; 2]),
}

/// What fault `f` does at `tick`: a kill or a stall at its tick, a NaN or huge command for
/// `ticks` ticks from it.
pub fn fault_action(f: &Fault, tick: u64, end: bool) -> FaultAction {
    let active = tick >= f.at && tick < f.at + f.ticks.max(1);
    match f.kind {
        FaultKind::Kill if tick == f.at && !end => FaultAction::Kill,
        FaultKind::Stall if tick == f.at && !end => FaultAction::Stall(f.duration_ms),
        FaultKind::Nan if active => FaultAction::Velocity([f64::NAN, f64::NAN]),
        FaultKind::Huge if active => FaultAction::Velocity([1e6, -1e6]),
        _ => FaultAction::None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(leaders: usize, followers: usize, training: bool) -> Scenario {
        let mut s = Scenario::default();
        s.herding.leaders = leaders;
        s.herding.followers = followers;
        s.run.training = training;
        s
    }

    #[test]
    fn leaders_come_first_and_train_only_in_a_training_run() {
        let s = scenario(2, 3, false);
        let roles: Vec<_> = (0..6).map(|id| Role::of(&s, id)).collect();
        assert_eq!(roles, [Some(Role::Leader), Some(Role::Leader), Some(Role::Follower), Some(Role::Follower), Some(Role::Follower), None]);
        let t = scenario(2, 3, true);
        assert_eq!(Role::of(&t, 1), Some(Role::Trainee));
        assert_eq!(Role::of(&t, 2), Some(Role::Follower));
        assert_eq!(role_name(&t, 1), "leader");
        assert_eq!(role_name(&t, 4), "follower");
    }

    #[test]
    fn faults_hit_their_robot_at_their_tick_and_only_the_first_incarnation() {
        let mut s = scenario(1, 5, false);
        s.faults.push(Fault::parse_kill("robot:3@10").unwrap());
        s.faults.push(Fault { kind: FaultKind::Nan, ticks: 3, ..Fault::parse_kill("robot:2@5").unwrap() });
        assert_eq!(faults_of(&s, 3, 0).len(), 1);
        assert!(faults_of(&s, 3, 1).is_empty());
        assert!(faults_of(&s, 4, 0).is_empty());
        let kill = &faults_of(&s, 3, 0)[0];
        assert_eq!(fault_action(kill, 9, false), FaultAction::None);
        assert_eq!(fault_action(kill, 10, false), FaultAction::Kill);
        assert_eq!(fault_action(kill, 10, true), FaultAction::None, "an episode's end gets no command");
        let nan = &faults_of(&s, 2, 0)[0];
        let hit: Vec<u64> = (0..10).filter(|&t| matches!(fault_action(nan, t, false), FaultAction::Velocity(_))).collect();
        assert_eq!(hit, [5, 6, 7]);
    }
}
