//! The children: starting them from the `swarm` binary with their command line
//! ([`crate::child::ChildArgs`]) and their log files, noticing which ended, and stopping them.

use super::remote::{Hosts, RemoteChild};
use crate::child::{ChildArgs, ChildRole};
use crate::rundir::RunDir;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A child process of the run.
pub struct Proc {
    /// `world`, `learner`, `leader`, `follower`, `recorder`.
    pub role: &'static str,
    /// Robot id (0 for the others).
    pub id: usize,
    /// The process.
    pub child: Handle,
    /// How it ended, once it did.
    pub status: Option<ExitStatus>,
}

/// A child on this host, or a robot on another host (through its host's agent).
pub enum Handle {
    /// A child of this process.
    Local(Child),
    /// A process of another host's agent.
    Remote(Box<dyn RemoteChild>),
}

impl From<Child> for Handle {
    fn from(c: Child) -> Self {
        Handle::Local(c)
    }
}

impl Handle {
    /// Its pid (on its host).
    pub fn id(&self) -> u32 {
        match self {
            Handle::Local(c) => c.id(),
            Handle::Remote(r) => r.id(),
        }
    }

    /// The host it runs on, when not this one.
    pub fn host(&self) -> Option<&str> {
        match self {
            Handle::Local(_) => None,
            Handle::Remote(r) => Some(r.host()),
        }
    }

    /// How it ended, if it did (reaps a local child).
    pub fn try_wait(&mut self) -> std::io::Result<Option<ExitStatus>> {
        match self {
            Handle::Local(c) => c.try_wait(),
            Handle::Remote(r) => Ok(r.try_wait()),
        }
    }

    /// A robot whose host does not answer.
    pub fn lost(&self) -> bool {
        matches!(self, Handle::Remote(r) if r.lost())
    }

    /// Sends it `sig`.
    pub fn signal(&self, sig: i32) {
        match self {
            Handle::Local(c) => crate::os::signal(c.id(), sig),
            Handle::Remote(r) => r.signal(sig),
        }
    }

    /// SIGKILL, then waits for it (a remote one: up to a second for its host to say it
    /// ended; else it counts as killed).
    pub fn kill_and_wait(&mut self) -> Option<ExitStatus> {
        match self {
            Handle::Local(c) => {
                let _ = c.kill();
                c.wait().ok()
            }
            Handle::Remote(r) => {
                r.signal(libc::SIGKILL);
                let wait = if r.lost() { Duration::ZERO } else { Duration::from_secs(1) };
                let until = Instant::now() + wait;
                while Instant::now() < until {
                    if let Some(st) = r.try_wait() {
                        return Some(st);
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                use std::os::unix::process::ExitStatusExt;
                Some(ExitStatus::from_raw(libc::SIGKILL))
            }
        }
    }
}

/// Why a child could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// Its log file could not be created.
    #[error("cannot create log {}: {source}", .path.display())]
    Log {
        /// The log.
        path: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
    /// A robot host could not start it.
    #[error("cannot start {role} {id} on its host: {why}")]
    Remote {
        /// Its role.
        role: &'static str,
        /// Its id.
        id: usize,
        /// What the host (or its absence) said.
        why: String,
    },
    /// The process could not be started.
    #[error("cannot start the {role} process ({}): {source}", .exe.display())]
    Exec {
        /// Its role.
        role: &'static str,
        /// The binary.
        exe: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
}

/// Starts the run's children.
pub struct Spawner {
    /// The `swarm` binary.
    pub exe: PathBuf,
    /// The run folder (the children's logs go to its `logs/`).
    pub dir: RunDir,
    /// What every child of the run gets: its folder, namespace and prefix.
    pub base: ChildArgs,
    /// The robot hosts, when the run has some.
    pub hosts: Option<std::rc::Rc<dyn Hosts>>,
}

impl Spawner {
    /// Starts `role` (`world`, `learner`, `leader`, `follower`) `id` with the run's arguments
    /// as `edit` leaves them, its stdout and stderr into its log.
    pub fn spawn(&self, role: &'static str, id: usize, edit: impl FnOnce(&mut ChildArgs)) -> Result<Proc, SpawnError> {
        let mut args = self.base.clone();
        edit(&mut args);
        if let (Some(hosts), Some(id)) = (&self.hosts, args.id) {
            if hosts.host_of(id).is_some() {
                let r = hosts.spawn(role, id, &args).map_err(|why| SpawnError::Remote { role, id, why })?;
                return Ok(Proc { role, id, child: Handle::Remote(r), status: None });
            }
        }
        let sub = match role {
            "world" => ChildRole::World,
            "learner" => ChildRole::Learner,
            _ => ChildRole::Robot,
        };
        let mut cmd = args.command(&self.exe, sub);
        let child = self.start(&mut cmd, role, id).map_err(|e| match e {
            SpawnError::Exec { role, source, .. } => SpawnError::Exec { role, exe: self.exe.clone(), source },
            e => e,
        })?;
        Ok(Proc { role, id, child: child.into(), status: None })
    }

    /// Starts `cmd` as the child `role` `id`: its output into its log, stdin closed, and SIGTERM
    /// when the supervisor dies.
    pub fn start(&self, cmd: &mut Command, role: &'static str, id: usize) -> Result<Child, SpawnError> {
        let path = self.dir.log(role, id);
        let log = std::fs::File::create(&path).map_err(|source| SpawnError::Log { path: path.clone(), source })?;
        let log2 = log.try_clone().map_err(|source| SpawnError::Log { path: path.clone(), source })?;
        cmd.stdin(Stdio::null()).stdout(log).stderr(log2);
        die_with_parent(cmd);
        cmd.spawn().map_err(|source| SpawnError::Exec { role, exe: PathBuf::from(cmd.get_program()), source })
    }
}

/// A child that the supervisor starts gets SIGTERM when the supervisor dies, however it dies
/// (even SIGKILL): it then stops like on Ctrl-C, and nothing of a run outlives its supervisor.
/// (So a robot asks for its parent only after a wait that brought no state, not every tick.)
fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and calls only prctl(2), which
    // is async-signal-safe; it allocates nothing and touches no lock.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// How a process ended, for people: `exit 0`, `signal 9`, `running`.
pub fn describe(s: Option<ExitStatus>) -> String {
    use std::os::unix::process::ExitStatusExt;
    match s {
        None => "running".into(),
        Some(s) => match (s.code(), s.signal()) {
            (Some(c), _) => format!("exit {c}"),
            (None, Some(sig)) => format!("signal {sig}"),
            _ => "unknown".into(),
        },
    }
}

/// The processes of `procs` that ended since the last call (index, status).
///
/// Asking each of a thousand children with `try_wait` every 20 ms is 50 000 system calls a
/// second; `waitid(WNOWAIT)` names a child that ended without reaping it, and only that one is
/// asked. A child that is not in `procs` (the recorder, reaped elsewhere) makes it ask them all.
pub fn reap(procs: &mut [Proc]) -> Vec<(usize, ExitStatus)> {
    let mut exited = vec![];
    let ask = |k: usize, procs: &mut [Proc], exited: &mut Vec<(usize, ExitStatus)>| {
        let p = &mut procs[k];
        if p.status.is_none() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
                exited.push((k, st));
                return true;
            }
        }
        false
    };
    loop {
        // SAFETY: waitid writes only into `info`; WNOWAIT leaves the child to be reaped by try_wait.
        let pid = unsafe {
            let mut info: libc::siginfo_t = std::mem::zeroed();
            if libc::waitid(libc::P_ALL, 0, &mut info, libc::WEXITED | libc::WNOHANG | libc::WNOWAIT) != 0 {
                break;
            }
            info.si_pid()
        };
        if pid <= 0 {
            break;
        }
        match procs.iter().position(|p| p.status.is_none() && matches!(p.child, Handle::Local(_)) && p.child.id() == pid as u32) {
            Some(k) if ask(k, procs, &mut exited) => {}
            _ => {
                for k in 0..procs.len() {
                    ask(k, procs, &mut exited);
                }
                break;
            }
        }
    }
    // the robots of other hosts: their hosts said (or did not)
    for k in 0..procs.len() {
        if matches!(procs[k].child, Handle::Remote(_)) {
            ask(k, procs, &mut exited);
        }
    }
    exited
}

/// Waits up to `d` for `p` to end; true when it did.
pub fn wait_for(p: &mut Proc, d: Duration) -> bool {
    let until = Instant::now() + d;
    while Instant::now() < until {
        if let Ok(Some(st)) = p.child.try_wait() {
            p.status = Some(st);
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// SIGTERM to every live child, SIGKILL to those still running 2 s later, then reap all.
pub fn stop_all(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        if p.status.is_none() {
            if let Ok(Some(st)) = p.child.try_wait() {
                p.status = Some(st);
            } else if p.child.lost() {
                // its host does not answer: nothing to wait for
                p.status = p.child.kill_and_wait();
            } else {
                p.child.signal(libc::SIGTERM);
            }
        }
    }
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let mut running = 0;
        for p in procs.iter_mut() {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(st)) => p.status = Some(st),
                    _ => running += 1,
                }
            }
        }
        if running == 0 {
            return;
        }
        if Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for p in procs.iter_mut() {
        if p.status.is_none() {
            p.status = p.child.kill_and_wait();
        }
    }
}
