//! A process's CPU share and memory from `/proc/<pid>/stat`: one file read per process and
//! sample (its resident set is `statm`'s second field, so `statm` is not read as well).

/// What `/proc/<pid>/stat` says of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcStat {
    /// CPU time in user and kernel mode, clock ticks.
    pub cpu_ticks: u64,
    /// Resident pages (the same number as `statm`'s second field).
    pub rss_pages: u64,
}

/// Parses `/proc/<pid>/stat` (the command name in parentheses may hold spaces and parentheses:
/// the fields start after the last `)`); `None` for anything else.
pub fn parse_stat(text: &str) -> Option<ProcStat> {
    let rest = &text[text.rfind(')')? + 1..];
    // fields from the third (state) on: utime is the 14th field, stime the 15th, rss the 24th
    let f: Vec<&str> = rest.split_whitespace().collect();
    let num = |i: usize| f.get(i - 3).and_then(|v| v.parse::<u64>().ok());
    Some(ProcStat { cpu_ticks: num(14)? + num(15)?, rss_pages: num(24)? })
}

/// CPU share, percent of one core, between two samples `(cpu ticks, at seconds)`; `None` when
/// no time passed or the counter went back (another process with the same pid).
pub fn cpu_percent(before: (u64, f64), after: (u64, f64), ticks_per_s: f64) -> Option<f64> {
    let dt = after.1 - before.1;
    (dt > 0.0 && after.0 >= before.0).then(|| (after.0 - before.0) as f64 / ticks_per_s / dt * 100.0)
}

/// A process's use of the machine, from its last two samples.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Usage {
    /// Percent of one core since the previous sample (None after the first).
    pub cpu: Option<f64>,
    /// Resident memory, KiB.
    pub rss_kib: u64,
    /// The sample's CPU ticks and time, for the next.
    pub(super) sample: (u64, f64),
}

impl Usage {
    /// The usage after sample `s` at `at` seconds, given the previous one of the same pid.
    pub fn next(prev: Option<&Usage>, s: ProcStat, at: f64, ticks_per_s: f64, page_kib: u64) -> Self {
        let sample = (s.cpu_ticks, at);
        Self { cpu: prev.and_then(|p| cpu_percent(p.sample, sample, ticks_per_s)), rss_kib: s.rss_pages * page_kib, sample }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_stat_fields_are_read_after_the_command_name() {
        let text = "4242 (swarm (robot) 1) S 1 4242 4242 0 -1 4194560 300 0 0 0 150 25 0 0 20 0 3 0 12345 123456789 2500 18446744073709551615 1 1 0 0 0 0 0 4096 0 0 0 0 17 1 0 0 0 0 0";
        assert_eq!(parse_stat(text), Some(ProcStat { cpu_ticks: 175, rss_pages: 2500 }));
        assert_eq!(parse_stat("4242 (swarm) S 1 2"), None, "too few fields");
        assert_eq!(parse_stat("no parenthesis"), None);
        let me = std::fs::read_to_string("/proc/self/stat").unwrap();
        assert!(parse_stat(&me).is_some_and(|s| s.rss_pages > 0), "{me}");
    }

    #[test]
    fn cpu_share_is_the_ticks_spent_over_the_time_between_two_samples() {
        assert_eq!(cpu_percent((100, 1.0), (150, 2.0), 100.0), Some(50.0));
        assert_eq!(cpu_percent((100, 1.0), (400, 2.0), 100.0), Some(300.0), "several threads on several cores");
        assert_eq!(cpu_percent((100, 1.0), (150, 1.0), 100.0), None, "no time passed");
        assert_eq!(cpu_percent((100, 1.0), (50, 2.0), 100.0), None, "a new process with the same pid");
        let first = Usage::next(None, ProcStat { cpu_ticks: 100, rss_pages: 10 }, 1.0, 100.0, 4);
        assert_eq!((first.cpu, first.rss_kib), (None, 40));
        let second = Usage::next(Some(&first), ProcStat { cpu_ticks: 125, rss_pages: 20 }, 1.5, 100.0, 4);
        assert_eq!((second.cpu, second.rss_kib), (Some(50.0), 80));
    }
}
