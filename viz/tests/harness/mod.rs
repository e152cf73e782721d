//! A small run harness for the recorder's tests: it starts a world and its robots from the real
//! `swarm` binary exactly as the supervisor does (same subcommands and arguments), with a
//! namespace tag of its own, plus any number of real `swarm-recorder` processes; and it reads
//! `.rrd` files back through the real `rerun` command line.
#![allow(dead_code)]

use runtime::scenario::Scenario;
use runtime::transport::Namespace;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A new empty folder under the target dir's tmp.
pub fn temp_dir(name: &str) -> PathBuf {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("viz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(base.join("logs")).unwrap();
    base
}

/// The `swarm` binary: next to `swarm-recorder` in the same target dir, built there when missing.
pub fn swarm_exe() -> PathBuf {
    let recorder = PathBuf::from(env!("CARGO_BIN_EXE_swarm-recorder"));
    let dir = recorder.parent().expect("the recorder binary has a folder").to_path_buf();
    let exe = dir.join("swarm");
    if exe.is_file() {
        return exe;
    }
    // `cargo test` may still hold the lock of this target dir: build into a folder of its own
    let release = dir.file_name().is_some_and(|n| n == "release");
    let target = dir.parent().expect("the profile folder has a parent").join("viz-test-swarm");
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    eprintln!("the swarm binary is not at {}: building it into {}", exe.display(), target.display());
    let mut cargo = Command::new(option_env!("CARGO").unwrap_or("cargo"));
    cargo.args(["build", "--bin", "swarm", "--manifest-path"]).arg(&manifest).arg("--target-dir").arg(&target);
    if release {
        cargo.arg("--release");
    }
    let status = cargo.status().expect("cannot run cargo");
    assert!(status.success(), "cargo build --bin swarm failed");
    let built = target.join(if release { "release" } else { "debug" }).join("swarm");
    assert!(built.is_file(), "cargo built no {}", built.display());
    built
}

/// The real rerun command line: the CI venv's, or `rerun` on PATH. None (the test is skipped,
/// loudly) when there is none, unless `SWARM_REQUIRE_RERUN` is set (CI sets it): then the test
/// fails.
pub fn rerun_cli() -> Option<PathBuf> {
    let venv = PathBuf::from("/root/.cache/swarm-ci/venv/bin/rerun");
    let found = if venv.is_file() {
        Some(venv)
    } else {
        std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).map(|d| d.join("rerun")).find(|p| p.is_file()))
    };
    assert!(
        found.is_some() || std::env::var_os("SWARM_REQUIRE_RERUN").is_none(),
        "SWARM_REQUIRE_RERUN is set but there is no rerun command line (pip install rerun-sdk==0.36.3)"
    );
    found
}

/// The `rerun` command line for a test that needs it; without one, prints the SKIPPED banner
/// (the caller returns).
pub fn rerun_cli_or_skip() -> Option<PathBuf> {
    let found = rerun_cli();
    if found.is_none() {
        eprintln!("\n\n!!!!! SKIPPED: no rerun command line (install: python3 -m venv /root/.cache/swarm-ci/venv && /root/.cache/swarm-ci/venv/bin/pip install rerun-sdk==0.36.3) !!!!!\n\n");
    }
    found
}

/// A process of the run, killed if the test ends early.
pub struct Proc {
    /// Role and id, for messages.
    pub name: String,
    /// The process.
    pub child: Child,
    /// Its stdout lines, when piped (the recorders').
    pub lines: Option<mpsc::Receiver<String>>,
    /// What was read of them so far.
    pub seen: Vec<String>,
}

impl Proc {
    /// Waits for the process to exit, at most `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                self.drain_to_end();
                return st;
            }
            assert!(start.elapsed() < timeout, "{} did not exit within {timeout:?}", self.name);
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Reads the piped stdout lines up to the end of the pipe, once the process has exited: its
    /// last lines can still be on their way through the reader thread when it exits (at most 5 s).
    fn drain_to_end(&mut self) {
        if let Some(rx) = &self.lines {
            let until = Instant::now() + Duration::from_secs(5);
            while let Ok(l) = rx.recv_timeout(until.saturating_duration_since(Instant::now())) {
                self.seen.push(l);
            }
        }
    }

    /// Waits for a stdout line starting with `prefix`.
    pub fn wait_line(&mut self, prefix: &str, timeout: Duration) -> String {
        let rx = self.lines.as_ref().expect("stdout is piped");
        let until = Instant::now() + timeout;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(l) => {
                    self.seen.push(l.clone());
                    if l.starts_with(prefix) {
                        return l;
                    }
                }
                Err(_) => panic!("{}: no line {prefix:?} within {timeout:?}; got {:?}", self.name, self.seen),
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One run: its folder, namespace and processes.
pub struct Run {
    /// The run folder.
    pub dir: PathBuf,
    /// The scenario written to it.
    pub scenario: Scenario,
    /// The namespace.
    pub ns: Namespace,
    /// The service prefix.
    pub prefix: String,
    swarm: PathBuf,
}

impl Run {
    /// A run of `scenario` in `dir` (written to `dir/scenario.toml`) with a fresh namespace.
    pub fn new(dir: &Path, scenario: Scenario) -> Self {
        std::fs::write(dir.join("scenario.toml"), scenario.to_toml()).unwrap();
        let tag = Namespace::fresh_tag();
        let ns = Namespace::new(&tag).unwrap();
        let prefix = format!("swarm/{}", dir.file_name().unwrap().to_string_lossy());
        Self { dir: dir.to_path_buf(), scenario, ns, prefix, swarm: swarm_exe() }
    }

    fn child_args(&self, cmd: &mut Command) {
        cmd.arg("--run-dir").arg(&self.dir).arg("--ns").arg(&self.ns.tag).arg("--prefix").arg(&self.prefix);
    }

    fn log(&self, name: &str) -> (Stdio, Stdio) {
        let f = std::fs::File::create(self.dir.join("logs").join(format!("{name}.log"))).unwrap();
        (Stdio::from(f.try_clone().unwrap()), Stdio::from(f))
    }

    /// Starts the world (`swarm world`), as the supervisor does.
    pub fn world(&self) -> Proc {
        let mut cmd = Command::new(&self.swarm);
        cmd.arg("world");
        self.child_args(&mut cmd);
        cmd.args(["--startup-timeout-ms", "60000"]);
        let (o, e) = self.log("world");
        let child = cmd.stdin(Stdio::null()).stdout(o).stderr(e).spawn().unwrap();
        Proc { name: "world".into(), child, lines: None, seen: vec![] }
    }

    /// Starts every robot (`swarm robot --id i`), as the supervisor does.
    pub fn robots(&self) -> Vec<Proc> {
        let robots = self.scenario.herding.leaders + self.scenario.herding.followers;
        (0..robots)
            .map(|id| {
                let mut cmd = Command::new(&self.swarm);
                cmd.arg("robot");
                self.child_args(&mut cmd);
                cmd.args(["--id", &id.to_string()]);
                let (o, e) = self.log(&format!("robot{id}"));
                let child = cmd.stdin(Stdio::null()).stdout(o).stderr(e).spawn().unwrap();
                Proc { name: format!("robot {id}"), child, lines: None, seen: vec![] }
            })
            .collect()
    }

    /// Starts a recorder with `extra` arguments and waits until its ports are open.
    pub fn recorder(&self, name: &str, extra: &[&str]) -> Proc {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_swarm-recorder"));
        self.child_args(&mut cmd);
        cmd.args(extra);
        let (_, e) = self.log(name);
        let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(e).spawn().unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        let mut p = Proc { name: name.into(), child, lines: Some(rx), seen: vec![] };
        p.wait_line(viz::READY_LINE, Duration::from_secs(60));
        p
    }

    /// The world's statistics.
    pub fn world_stats(&self) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(self.dir.join("world-stats.json")).unwrap()).unwrap()
    }

    /// Every line of `trace.jsonl`, keyed by (episode, tick of the episode).
    pub fn trace(&self) -> HashMap<(u64, u64), serde_json::Value> {
        std::fs::read_to_string(self.dir.join("trace.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .map(|v| ((v["episode"].as_u64().unwrap(), v["tick"].as_u64().unwrap()), v))
            .collect()
    }

    /// Empties the namespace and checks that nothing of it is left in /dev/shm.
    pub fn clean_up(&self) {
        let removed = self.ns.remove_all();
        assert!(removed.is_ok(), "nodes of namespace {} are still alive: {removed:?}", self.ns.tag);
        let prefix = format!("swarm_{}_", self.ns.tag);
        let left: Vec<String> = runtime::transport::shm_names().into_iter().filter(|n| n.starts_with(&prefix)).collect();
        assert!(left.is_empty(), "files of the run left in /dev/shm: {left:?}");
    }

    /// Runs world, robots and the given recorders (`(name, args)`) to the end; returns the
    /// recorders' stdout lines.
    pub fn run_all(&self, recorders: &[(&str, Vec<String>)]) -> Vec<Vec<String>> {
        let mut world = self.world();
        let mut recs: Vec<Proc> = recorders
            .iter()
            .map(|(name, args)| {
                let a: Vec<&str> = args.iter().map(String::as_str).collect();
                self.recorder(name, &a)
            })
            .collect();
        // the robots last: the world starts ticking once they have all greeted, and every
        // recorder is connected by then
        let mut robots = self.robots();
        let st = world.wait(Duration::from_secs(300));
        assert!(st.success(), "the world failed ({st}); see {}", self.dir.join("logs/world.log").display());
        for r in robots.iter_mut() {
            let st = r.wait(Duration::from_secs(30));
            assert!(st.success(), "{} failed ({st})", r.name);
        }
        recs.iter_mut()
            .map(|r| {
                let st = r.wait(Duration::from_secs(60));
                assert!(st.success(), "{} failed ({st}); see {}", r.name, self.dir.join("logs").join(format!("{}.log", r.name)).display());
                std::mem::take(&mut r.seen)
            })
            .collect()
    }
}

impl Drop for Run {
    /// A failed test leaves nothing in /dev/shm either (its processes are killed first: they are
    /// dropped before the run).
    fn drop(&mut self) {
        let _ = self.ns.remove_all();
    }
}

/// One data row of a chunk printed by `rerun rrd print -vvv`: column name -> cell text.
pub type Row = HashMap<String, String>;

/// Runs the rerun command line with `args`, panicking with its output on failure.
pub fn rerun(cli: &Path, args: &[&str]) -> String {
    let out = Command::new(cli).args(args).env("RERUN_ANALYTICS", "false").output().unwrap();
    assert!(
        out.status.success(),
        "rerun {args:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn cells(line: &str) -> Vec<String> {
    line.trim_matches(|c: char| c == '│' || c.is_whitespace()).split('┆').map(|c| c.trim().to_string()).collect()
}

/// Every data row of every chunk of `rerun rrd print -vvv` output, by entity path.
pub fn rows_by_entity(printed: &str) -> HashMap<String, Vec<Row>> {
    let mut out: HashMap<String, Vec<Row>> = HashMap::new();
    let mut entity = String::new();
    let mut columns: Vec<String> = vec![];
    for line in printed.lines() {
        if line.starts_with("Chunk(") {
            // Chunk(chunk_...) with N rows (size) - /entity/path - ...
            entity = line.split(" - ").nth(1).unwrap_or("").trim().to_string();
            columns.clear();
        } else if line.contains("RowId") && line.contains('┆') {
            columns = cells(line);
        } else if line.contains('┆') && cells(line).first().is_some_and(|c| c.starts_with("row_")) {
            let row: Row = columns.iter().cloned().zip(cells(line)).collect();
            out.entry(entity.clone()).or_default().push(row);
        }
    }
    out
}

/// The rows per entity of the summary lines of `rerun rrd print` (no -v).
pub fn row_counts(printed: &str) -> HashMap<String, usize> {
    let mut out = HashMap::new();
    for line in printed.lines().filter(|l| l.starts_with("Chunk(")) {
        let n: usize = line.split(" with ").nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or(0);
        let entity = line.split(" - ").nth(1).unwrap_or("").trim().to_string();
        *out.entry(entity).or_default() += n;
    }
    out
}

/// The numbers of a printed list cell, e.g. `[[1.0, 2.0], [3.0, 4.0]]`; panics on a cell rerun
/// shortened.
pub fn numbers(cell: &str) -> Vec<f64> {
    assert!(!cell.contains('…'), "rerun shortened the cell {cell:?}: too many instances for this test");
    cell.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e' || c == 'E' || c == '+'))
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f64>().unwrap_or_else(|e| panic!("not a number {t:?} in {cell:?}: {e}")))
        .collect()
}

/// The integer of a timeline cell.
pub fn int(row: &Row, column: &str) -> u64 {
    row.get(column).unwrap_or_else(|| panic!("no column {column} in {row:?}")).parse().unwrap()
}

/// The value of `key` in the `rerun rrd stats` output (`key = value`).
pub fn stat(printed: &str, key: &str) -> Option<String> {
    printed.lines().find_map(|l| l.trim().strip_prefix(key).and_then(|r| r.trim().strip_prefix('=')).map(|v| v.trim().to_string()))
}
