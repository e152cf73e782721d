//! A run's own iceoryx2 namespace: every file its processes make is named after the run's tag,
//! so that two runs never share a resource and what a dead run left can be found and removed.

use super::{err, IpcError, Svc};
use iceoryx2::prelude::*;
use std::time::Duration;

/// The start of every file name a swarm run makes in `/dev/shm` and iceoryx2's root folder.
pub const NAMESPACE_PREFIX: &str = "swarm_";

/// A run's own iceoryx2 namespace: every file the run's processes create is named
/// `swarm_<tag>_...`, so that two runs never share a resource and a run's leftovers can be
/// found and removed by name.
#[derive(Debug, Clone)]
pub struct Namespace {
    /// The run's tag (letters and digits).
    pub tag: String,
    config: Config,
}

impl Namespace {
    /// The namespace of tag `tag` (letters and digits only).
    pub fn new(tag: &str) -> Result<Self, IpcError> {
        if tag.is_empty() || !tag.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(IpcError::BadTag(tag.into()));
        }
        let mut config = Config::default();
        let prefix = format!("{NAMESPACE_PREFIX}{tag}_");
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(err(format!("invalid namespace prefix {prefix:?}")))?;
        // iceoryx2 by default looks for dead nodes whenever a node is created or dropped and
        // whenever a service is opened: each a walk over every node of the namespace (a thousand
        // robots: a million node lookups to start and as many to stop, minutes of CPU). A run
        // cleans up itself instead: the supervisor removes dead nodes before it restarts a
        // process, the learner when it starts, and everything at the end (`remove_all`).
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        Ok(Self { tag: tag.into(), config })
    }

    /// A fresh tag for a new run: unique per host and time.
    pub fn fresh_tag() -> String {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        format!("{:x}{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
    }

    /// The iceoryx2 configuration of this namespace.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Creates this process's node in the namespace, named after its role.
    pub fn node(&self, name: &str) -> Result<Node<Svc>, IpcError> {
        self.node_of::<Svc>(name)
    }

    /// A node of service type `S` (`Svc`, or [`super::SvcSync`] for ports used from several
    /// threads) in this namespace.
    pub fn node_of<S: iceoryx2::service::Service>(&self, name: &str) -> Result<Node<S>, IpcError> {
        let nn = NodeName::new(name).map_err(err(format!("invalid node name {name:?}")))?;
        super::signals::install_termination_handler();
        // the swarm handles SIGINT/SIGTERM itself (`terminated`); `Node::wait` only sleeps
        NodeBuilder::new()
            .name(&nn)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<S>()
            .map_err(err(format!("cannot create iceoryx2 node {name:?}")))
    }

    /// Removes the resources of the dead nodes of this namespace; returns (dead nodes cleaned,
    /// nodes still alive).
    pub fn remove_dead_nodes(&self) -> (usize, usize) {
        let (mut cleaned, mut alive) = (0, 0);
        let _ = Node::<Svc>::list(&self.config, |state| {
            match state {
                NodeState::<Svc>::Dead(view) => cleaned += usize::from(view.try_remove_stale_resources().is_ok()),
                NodeState::<Svc>::Alive(_) => alive += 1,
                _ => {}
            }
            CallbackProgression::Continue
        });
        (cleaned, alive)
    }

    /// The files of this namespace in `/dev/shm`.
    pub fn shm_files(&self) -> Vec<String> {
        let prefix = format!("{NAMESPACE_PREFIX}{}_", self.tag);
        shm_names().into_iter().filter(|n| n.starts_with(&prefix)).collect()
    }

    /// Once no node of the namespace is alive: removes its dead nodes' resources, then every
    /// file left under its prefix (iceoryx2 keeps one management file per prefix by design).
    /// Returns the number of files removed, or the number of live nodes that kept it.
    pub fn remove_all(&self) -> Result<usize, usize> {
        let (_, alive) = self.remove_dead_nodes();
        if alive > 0 {
            return Err(alive);
        }
        let prefix = format!("{NAMESPACE_PREFIX}{}_", self.tag);
        let mut removed = 0;
        for name in self.shm_files() {
            if std::fs::remove_file(format!("/dev/shm/{name}")).is_ok() {
                removed += 1;
            }
        }
        // iceoryx2's root folder holds the node and service descriptions of the namespace
        let root = self.config.global.root_path().to_string();
        remove_prefixed(std::path::Path::new(&root), &prefix, &mut removed);
        Ok(removed)
    }

    /// [`Namespace::remove_all`], waiting up to `patience` for the nodes still alive to go: at a
    /// run's end those are observers (`swarm top`), which leave once they see the run stop.
    pub fn remove_all_within(&self, patience: Duration) -> Result<usize, usize> {
        let start = std::time::Instant::now();
        loop {
            match self.remove_all() {
                Err(_) if start.elapsed() < patience => std::thread::sleep(Duration::from_millis(20)),
                done => return done,
            }
        }
    }
}

fn remove_prefixed(dir: &std::path::Path, prefix: &str, removed: &mut usize) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(prefix) {
            let ok = if path.is_dir() { std::fs::remove_dir_all(&path).is_ok() } else { std::fs::remove_file(&path).is_ok() };
            if ok {
                *removed += 1;
            }
        } else if path.is_dir() {
            remove_prefixed(&path, prefix, removed);
        }
    }
}

/// The tags of every swarm namespace that has files in `/dev/shm`.
pub fn namespaces_on_host() -> Vec<String> {
    let mut tags: Vec<String> = shm_names()
        .into_iter()
        .filter_map(|n| n.strip_prefix(NAMESPACE_PREFIX).and_then(|r| r.split('_').next()).map(str::to_string))
        .filter(|t| !t.is_empty() && t.chars().all(|c| c.is_ascii_alphanumeric()))
        .collect();
    tags.sort();
    tags.dedup();
    tags
}

/// Removes what dead runs left: every namespace on this host with no live node is emptied.
/// Returns the tags removed.
pub fn remove_dead_runs() -> Vec<String> {
    let mut removed = vec![];
    for tag in namespaces_on_host() {
        // A run that is starting has files before its first node is registered alive: only
        // namespaces untouched for a while are candidates.
        let prefix = format!("{NAMESPACE_PREFIX}{tag}_");
        let young = shm_names().iter().filter(|n| n.starts_with(&prefix)).any(|n| {
            std::fs::metadata(format!("/dev/shm/{n}"))
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_none_or(|age| age < Duration::from_secs(10))
        });
        if young {
            continue;
        }
        if let Ok(ns) = Namespace::new(&tag) {
            if ns.remove_all().is_ok() {
                removed.push(tag);
            }
        }
    }
    removed
}

/// The names of the entries of `/dev/shm`.
pub fn shm_names() -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default()
}
