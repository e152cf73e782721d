//! The restart rules, as plain decisions: given how a process ended, its role, the run's
//! state and its restart history, restart it (after a backoff), let it be, or fail the run.

use crate::scenario::{RestartKind, RestartPolicy, Restarts};
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// What the supervisor does about a process that ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    /// The run's normal end for this process: nothing to do.
    Done,
    /// Start it again at `at`, as restart number `incarnation`.
    Restart {
        /// When.
        at: Instant,
        /// Its restarts so far within the window, this one included.
        incarnation: u32,
        /// The wait before it.
        backoff: Duration,
    },
    /// The run fails; `exhausted` when it was restarted `max` times within the window already.
    Fail {
        /// Restarts within the window when it gave up (0 when no restart was wanted).
        exhausted: Option<(u32, u64)>,
    },
}

/// A process that ended: its role, its id, and whether it exited with 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exit {
    /// `leader`, `follower`, `learner`.
    pub role: &'static str,
    /// Robot id (0 for the learner).
    pub id: usize,
    /// It exited with 0.
    pub success: bool,
}

/// Every process's restarts within its policy's window.
#[derive(Debug, Default)]
pub struct RestartBook {
    history: HashMap<(&'static str, usize), Vec<Instant>>,
}

impl RestartBook {
    /// Decides about a process that ended at `now`. `world_ended`: the
    /// world is done (robots that end well then are the run's end); `training`: a training
    /// run, whose leaders hold open transitions that a new process would not have, so they
    /// are never restarted.
    pub fn decide(&mut self, policies: &Restarts, exit: Exit, now: Instant, world_ended: bool, training: bool) -> Decision {
        let Exit { role, id, success } = exit;
        // the run's normal end; a learner ends on its own once every episode is fitted, which
        // may be a moment before the world does
        if success && (world_ended || role == "learner") {
            return Decision::Done;
        }
        let policy: RestartPolicy = if role == "learner" { policies.learner } else { policies.robot };
        let stateful_leader = training && role == "leader";
        let wants = !stateful_leader
            && match policy.policy {
                RestartKind::Never => false,
                RestartKind::OnFailure => !success,
                RestartKind::Always => true,
            };
        let history = self.history.entry((role, id)).or_default();
        history.retain(|t| now.duration_since(*t) < Duration::from_secs(policy.window_s));
        if wants && (history.len() as u32) < policy.max {
            let backoff = Duration::from_millis(policy.backoff_ms.saturating_mul(1 << history.len().min(16)));
            history.push(now);
            return Decision::Restart { at: now + backoff, incarnation: history.len() as u32, backoff };
        }
        if role == "learner" || !success {
            return Decision::Fail { exhausted: wants.then_some((history.len() as u32, policy.window_s)) };
        }
        // a robot that ended well before the world did, with no restart wanted
        Decision::Done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policies(kind: RestartKind, max: u32) -> Restarts {
        let p = RestartPolicy { policy: kind, max, backoff_ms: 50, window_s: 60 };
        Restarts { robot: p, learner: p }
    }

    #[test]
    fn a_failed_robot_restarts_with_a_doubling_backoff_until_max_then_the_run_fails() {
        let mut book = RestartBook::default();
        let p = policies(RestartKind::OnFailure, 3);
        let t0 = Instant::now();
        let mut backoffs = vec![];
        for k in 0..3 {
            match book.decide(&p, Exit { role: "follower", id: 4, success: false }, t0 + Duration::from_secs(k), false, false) {
                Decision::Restart { backoff, incarnation, at } => {
                    assert_eq!(incarnation, k as u32 + 1);
                    assert_eq!(at, t0 + Duration::from_secs(k) + backoff);
                    backoffs.push(backoff.as_millis());
                }
                d => panic!("restart {k}: {d:?}"),
            }
        }
        assert_eq!(backoffs, [50, 100, 200]);
        assert_eq!(
            book.decide(&p, Exit { role: "follower", id: 4, success: false }, t0 + Duration::from_secs(3), false, false),
            Decision::Fail { exhausted: Some((3, 60)) }
        );
        // another robot has its own history; the window forgets
        assert!(matches!(
            book.decide(&p, Exit { role: "follower", id: 5, success: false }, t0, false, false),
            Decision::Restart { incarnation: 1, .. }
        ));
        assert!(matches!(
            book.decide(&p, Exit { role: "follower", id: 4, success: false }, t0 + Duration::from_secs(200), false, false),
            Decision::Restart { incarnation: 1, .. }
        ));
    }

    #[test]
    fn the_runs_end_never_restarts_and_training_leaders_never_restart() {
        let mut book = RestartBook::default();
        let always = policies(RestartKind::Always, 3);
        let t = Instant::now();
        assert_eq!(
            book.decide(&always, Exit { role: "leader", id: 0, success: true }, t, true, false),
            Decision::Done,
            "ended well after the world"
        );
        assert_eq!(
            book.decide(&always, Exit { role: "learner", id: 0, success: true }, t, false, true),
            Decision::Done,
            "a learner that fitted everything"
        );
        assert!(
            matches!(book.decide(&always, Exit { role: "leader", id: 0, success: true }, t, false, false), Decision::Restart { .. }),
            "always: even exit 0"
        );
        assert_eq!(
            book.decide(&always, Exit { role: "leader", id: 1, success: false }, t, false, true),
            Decision::Fail { exhausted: None },
            "a training leader"
        );
        let never = policies(RestartKind::Never, 3);
        assert_eq!(
            book.decide(&never, Exit { role: "follower", id: 2, success: false }, t, false, false),
            Decision::Fail { exhausted: None }
        );
        assert_eq!(book.decide(&never, Exit { role: "follower", id: 2, success: true }, t, false, false), Decision::Done);
        assert_eq!(
            book.decide(&never, Exit { role: "learner", id: 0, success: false }, t, false, true),
            Decision::Fail { exhausted: None }
        );
    }
}
