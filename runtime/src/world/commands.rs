//! The checks a robot's command passes before the world applies it.

use crate::msg::{CommandHeader, HELLO_TICK, MSG_VERSION};

/// Logs one refusal to the world's log (stderr), the first 1000 of a run.
pub(super) fn log_refusal(logged: &mut u64, line: impl FnOnce() -> String) {
    *logged += 1;
    if *logged <= 1000 {
        tracing::info!("world: {}", line());
    } else if *logged == 1001 {
        tracing::warn!("world: further refusals are counted, not logged");
    }
}

#[derive(Debug, PartialEq)]
pub(super) enum Verdict {
    /// A command of this robot for this tick.
    Accept(usize),
    /// A late answer to an earlier tick, or a greeting: dropped quietly (the miss was counted).
    Stale,
    /// Wrong version, unknown robot, a tick from the future, too few arenas.
    Reject,
}

/// Checks a command (its header and the number of arenas that came with it) against the tick.
pub(super) fn check_command(c: &CommandHeader, sent: usize, tick: u64, robots: usize, arenas: usize) -> Verdict {
    if c.tick == HELLO_TICK || c.tick < tick {
        return Verdict::Stale;
    }
    if c.version != MSG_VERSION || c.robot as usize >= robots || c.tick != tick || (c.arenas as usize) < arenas || sent < arenas {
        return Verdict::Reject;
    }
    Verdict::Accept(c.robot as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_checked_against_the_tick_the_robots_and_the_arenas() {
        let h = |robot, tick, arenas| CommandHeader { version: MSG_VERSION, robot, tick, arenas, reserved: 0 };
        // robot 3 of 10, tick 5, 2 arenas
        assert_eq!(check_command(&h(3, 5, 2), 2, 5, 10, 2), Verdict::Accept(3));
        assert_eq!(check_command(&h(3, 4, 2), 2, 5, 10, 2), Verdict::Stale);
        assert_eq!(check_command(&h(3, HELLO_TICK, 0), 1, 5, 10, 2), Verdict::Stale);
        assert_eq!(check_command(&h(3, 6, 2), 2, 5, 10, 2), Verdict::Reject);
        assert_eq!(check_command(&h(10, 5, 2), 2, 5, 10, 2), Verdict::Reject);
        assert_eq!(check_command(&CommandHeader { version: MSG_VERSION + 1, ..h(3, 5, 2) }, 2, 5, 10, 2), Verdict::Reject);
        // a header that claims more arenas than came with it, or too few of either
        assert_eq!(check_command(&h(3, 5, 2), 1, 5, 10, 2), Verdict::Reject);
        assert_eq!(check_command(&h(3, 5, 1), 2, 5, 10, 2), Verdict::Reject);
    }
}
