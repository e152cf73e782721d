//! `swarm logs RUN [ROLE[:ID]] [--follow]`: the processes' logs of a run, merged by time.

use super::CliError;
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The arguments of `swarm logs`.
#[derive(Debug, Args)]
pub struct LogsArgs {
    /// The run: a run folder (running or not), or a running run's folder name or tag.
    pub run: String,
    /// Only these processes: `world`, `learner`, `recorder`, `leader`, `follower`, or one robot
    /// (`leader:0`, `follower:3`).
    pub who: Option<String>,
    /// Keep printing what the processes write until the run ends (or Ctrl-C).
    #[arg(long, short = 'f')]
    pub follow: bool,
}

/// A log file of the run and the name its lines are shown with.
#[derive(Debug, Clone, PartialEq)]
struct Log {
    who: String,
    path: PathBuf,
    /// Bytes read so far.
    read: u64,
    /// The time stamp of the last line that had one (a line without inherits it).
    last: String,
}

/// The `logs/` files of `dir` that `who` selects, by name.
fn logs_of(dir: &Path, who: Option<&str>) -> Result<Vec<Log>, CliError> {
    let logs = dir.join("logs");
    let entries = std::fs::read_dir(&logs).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", logs.display()))?;
    let mut out: Vec<Log> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().strip_suffix(".log")?.to_string();
            Some(Log { who: name, path: e.path(), read: 0, last: String::new() })
        })
        .filter(|l| who.is_none_or(|w| selects(w, &l.who)))
        .collect();
    out.sort_by(|a, b| a.who.cmp(&b.who));
    if out.is_empty() {
        anyhow::bail!("no log of {} in {}", who.unwrap_or("any process"), logs.display());
    }
    Ok(out)
}

/// True when the filter `w` (`role` or `role:id`) selects the log named `name` (`world`,
/// `leader0`, ...).
fn selects(w: &str, name: &str) -> bool {
    match w.split_once(':') {
        Some((role, id)) => name == format!("{role}{id}"),
        None => name.strip_prefix(w).is_some_and(|rest| rest.chars().all(|c| c.is_ascii_digit())),
    }
}

/// The UTC time stamp a log line starts with (`2026-12-16T17:50:50.578639Z`), if it has one.
fn stamp(line: &str) -> Option<&str> {
    let t = line.split_whitespace().next()?;
    (t.len() >= 20 && t.ends_with('Z') && t.as_bytes()[4] == b'-' && t.as_bytes()[10] == b'T').then_some(t)
}

/// The new complete lines of every log, merged by time stamp (a line without one keeps its
/// place after the line before it in its file), each prefixed with its process.
fn read_new(logs: &mut [Log]) -> Vec<String> {
    let mut lines: Vec<(String, usize, usize, String)> = vec![];
    for (k, log) in logs.iter_mut().enumerate() {
        let Ok(bytes) = std::fs::read(&log.path) else { continue };
        let Some(new) = bytes.get(log.read as usize..) else { continue };
        // only whole lines: a line being written is read on the next round
        let Some(end) = new.iter().rposition(|&b| b == b'\n') else { continue };
        log.read += end as u64 + 1;
        for (i, line) in String::from_utf8_lossy(&new[..end]).lines().enumerate() {
            if let Some(t) = stamp(line) {
                log.last = t.to_string();
            }
            lines.push((log.last.clone(), k, i, format!("{:<12} {line}", log.who)));
        }
    }
    lines.sort();
    lines.into_iter().map(|l| l.3).collect()
}

/// `swarm logs`.
pub fn logs(a: LogsArgs) -> Result<(), CliError> {
    let given = PathBuf::from(&a.run);
    let (dir, live) = if given.join("logs").is_dir() {
        (given, None)
    } else {
        let info = crate::live::find(&a.run).map_err(anyhow::Error::msg)?;
        (info.run_dir.clone(), Some(info))
    };
    let live = live.or_else(|| {
        let abs = std::path::absolute(&dir).ok()?;
        crate::live::running().into_iter().find(|r| r.run_dir == abs)
    });
    let mut logs = logs_of(&dir, a.who.as_deref())?;
    loop {
        for line in read_new(&mut logs) {
            println!("{line}");
        }
        if !a.follow || live.as_ref().is_none_or(|r| !crate::live::registry::alive(r)) {
            // a last read of what the processes wrote as the run ended
            if a.follow {
                for line in read_new(&mut logs) {
                    println!("{line}");
                }
            }
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(200));
        if a.who.is_none() {
            // processes started (restarted) meanwhile
            for l in logs_of(&dir, None)? {
                if !logs.iter().any(|k| k.path == l.path) {
                    logs.push(l);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_select_roles_and_single_robots() {
        assert!(selects("leader", "leader0") && selects("leader", "leader12") && !selects("leader", "learner"));
        assert!(selects("follower:3", "follower3") && !selects("follower:3", "follower31"));
        assert!(selects("world", "world") && !selects("world", "worlds"));
    }

    #[test]
    fn lines_merge_by_time_and_unstamped_lines_follow_their_file() {
        let dir = std::env::temp_dir().join(format!("swarm-logs-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        std::fs::write(
            dir.join("logs/world.log"),
            "2026-12-16T10:00:00.000001Z  INFO world: a\n2026-12-16T10:00:00.000003Z  INFO world: c\nno stamp\n",
        )
        .unwrap();
        std::fs::write(dir.join("logs/leader0.log"), "2026-12-16T10:00:00.000002Z  WARN robot 0: b\npartial").unwrap();
        let mut logs = logs_of(&dir, None).unwrap();
        let got: Vec<String> = read_new(&mut logs).iter().map(|l| l.split_whitespace().last().unwrap().to_string()).collect();
        assert_eq!(got, ["a", "b", "c", "stamp"]);
        assert!(read_new(&mut logs).is_empty(), "nothing new; the partial line waits for its end");
        std::fs::write(dir.join("logs/leader0.log"), "2026-12-16T10:00:00.000002Z  WARN robot 0: b\npartial line\n").unwrap();
        assert_eq!(read_new(&mut logs).len(), 1);
        assert!(logs_of(&dir, Some("learner")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
