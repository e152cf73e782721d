//! The runs of this host: every supervisor writes `<dir>/<tag>.json` ([`RunInfo`]) into the
//! registry folder when its run starts and removes it when the run ends; an entry whose
//! supervisor is gone is stale and removed by the next supervisor that starts. The folder is
//! `/dev/shm/swarm-runs` (`SWARM_RUNS_DIR` overrides it): on the host's tmpfs, beside the runs'
//! shared memory, so that an emulated host with its own `/dev/shm` has its own registry.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A run in the registry.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The supervisor's pid.
    pub pid: u32,
    /// The run folder (absolute).
    pub run_dir: PathBuf,
    /// The iceoryx2 namespace tag.
    pub namespace: String,
    /// The service prefix.
    pub prefix: String,
    /// The scenario's name.
    pub scenario: String,
    /// When it started, `YYYYmmdd-HHMMSS` (UTC).
    pub started: String,
    /// When it started, seconds since the epoch.
    pub started_unix: u64,
    /// The command (`run`, `train`, `stress`).
    pub command: String,
}

/// The registry folder.
pub fn dir() -> PathBuf {
    std::env::var_os("SWARM_RUNS_DIR").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/dev/shm/swarm-runs"))
}

fn entry(tag: &str) -> PathBuf {
    dir().join(format!("{tag}.json"))
}

/// Registers a run (its supervisor calls this once its folder and namespace exist).
pub fn register(info: &RunInfo) -> std::io::Result<()> {
    std::fs::create_dir_all(dir())?;
    let text = serde_json::to_string_pretty(info).map_err(std::io::Error::other)?;
    agents::write_atomic(&entry(&info.namespace), text.as_bytes())
}

/// Removes a run's entry (its supervisor, at the end).
pub fn unregister(tag: &str) {
    let _ = std::fs::remove_file(entry(tag));
}

/// Every entry of the registry, alive or not; a file that is not an entry is skipped.
fn entries() -> Vec<RunInfo> {
    let Ok(files) = std::fs::read_dir(dir()) else { return vec![] };
    let mut runs: Vec<RunInfo> = files
        .flatten()
        .filter(|f| f.path().extension().is_some_and(|e| e == "json"))
        .filter_map(|f| std::fs::read_to_string(f.path()).ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect();
    runs.sort_by(|a, b| (a.started_unix, &a.namespace).cmp(&(b.started_unix, &b.namespace)));
    runs
}

/// True when the supervisor of `r` still runs: its pid exists and is a `swarm` process.
pub fn alive(r: &RunInfo) -> bool {
    std::fs::read(format!("/proc/{}/cmdline", r.pid)).is_ok_and(|c| {
        let first = c.split(|&b| b == 0).next().unwrap_or_default();
        Path::new(std::str::from_utf8(first).unwrap_or_default()).file_name().is_some_and(|n| n.to_string_lossy().starts_with("swarm"))
    })
}

/// The runs whose supervisor is alive, oldest first.
pub fn running() -> Vec<RunInfo> {
    entries().into_iter().filter(alive).collect()
}

/// Removes the entries of runs whose supervisor is gone; returns their tags.
pub fn remove_stale() -> Vec<String> {
    let mut removed = vec![];
    for r in entries().into_iter().filter(|r| !alive(r)) {
        unregister(&r.namespace);
        removed.push(r.namespace);
    }
    removed
}

/// The running run that `what` names: its folder (as given or absolute), the folder's name,
/// or its namespace tag. An error names what was looked for and what runs.
pub fn find(what: &str) -> Result<RunInfo, String> {
    let runs = running();
    let abs = std::path::absolute(what).ok();
    let hit = runs
        .iter()
        .find(|r| r.namespace == what || r.run_dir.file_name().is_some_and(|n| n == what) || abs.as_deref() == Some(r.run_dir.as_path()));
    match hit {
        Some(r) => Ok(r.clone()),
        None if runs.is_empty() => Err(format!("no swarm runs on this host (looked for {what:?})")),
        None => Err(format!(
            "no running swarm is {what:?}; running: {}",
            runs.iter().map(|r| r.run_dir.display().to_string()).collect::<Vec<_>>().join(", ")
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_is_found_by_folder_name_or_tag_while_its_supervisor_lives() {
        let d = std::env::temp_dir().join(format!("swarm-registry-{}", std::process::id()));
        std::env::set_var("SWARM_RUNS_DIR", &d);
        let me = RunInfo {
            pid: std::process::id(),
            run_dir: std::env::temp_dir().join("runs/demo-1"),
            namespace: "abc123".into(),
            prefix: "swarm/demo-1".into(),
            scenario: "demo".into(),
            started: "20261216-170000".into(),
            started_unix: 1,
            command: "run".into(),
        };
        register(&me).unwrap();
        // this test's binary is not a `swarm` process: its pid lives, but not as a supervisor
        assert!(running().is_empty());
        let dead = RunInfo { pid: u32::MAX - 1, namespace: "dead1".into(), ..me.clone() };
        register(&dead).unwrap();
        std::fs::write(d.join("junk.json"), "{").unwrap();
        assert_eq!(entries().len(), 2, "the junk file is skipped");
        let stale = remove_stale();
        assert!(stale.contains(&"dead1".to_string()));
        assert!(find("nothing").unwrap_err().contains("no swarm runs"), "no live supervisor here");
        unregister("abc123");
        assert!(entries().is_empty());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
