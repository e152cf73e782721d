//! The one helper of the end-to-end tests: a fresh folder, the real `swarm` binary, parsed outputs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `swarm` binary cargo built for these tests.
pub fn swarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarm"))
}

/// A new empty folder under the target dir's tmp, unique per test.
pub fn temp_dir(name: &str) -> PathBuf {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    base
}

/// Runs `swarm` with `args`, panicking with its output when it fails.
pub fn ok(args: &[&str]) -> Output {
    let out = swarm().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "swarm {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Every JSON line of a file or an output.
pub fn json_lines(text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad JSON line {l:?}: {e}")))
        .collect()
}

/// Waits (up to 60 s) until the run's trace has at least `lines` lines.
pub fn wait_for_trace(run: &Path, lines: usize) {
    let watchdog = std::time::Instant::now();
    while std::fs::read_to_string(run.join("trace.jsonl")).map(|t| t.lines().count()).unwrap_or(0) < lines {
        assert!(watchdog.elapsed() < std::time::Duration::from_secs(60), "the run never got going");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// The last JSON object line of a command's standard output (`--json` prints one).
pub fn last_json(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .unwrap_or_else(|| panic!("no JSON in {text}\n{}", String::from_utf8_lossy(&out.stderr)));
    serde_json::from_str(last).unwrap()
}

/// The parsed `summary.json` of a run folder.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The files of a run's iceoryx2 namespace still in /dev/shm.
pub fn shm_of(namespace: &str) -> Vec<String> {
    let prefix = format!("swarm_{namespace}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// Positions of a trace line as (leaders, followers).
pub fn positions(v: &serde_json::Value) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let pts = |k: &str| v[k].as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect();
    (pts("leaders"), pts("followers"))
}

/// Writes a scenario file and returns its path.
pub fn scenario(dir: &Path, text: &str) -> PathBuf {
    scenario_named(dir, "scenario.toml", text)
}

/// Writes a scenario file `name` into `dir`.
pub fn scenario_named(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
