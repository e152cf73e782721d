//! Work stealing of robots between CPUs, by the world.
//!
//! Many robot processes on few CPUs: each tick every robot runs once, and the tick ends when the
//! last has. The kernel places a woken robot on a CPU and moves queued ones only when it
//! balances, which on an idle CPU of this VM waits for the busy CPU's scheduler tick: `perf
//! sched` of a 1000-robot tick showed one CPU idle for 3 to 9 ms while the other had 60 to 200
//! robots queued (6.5 % of both CPUs idle over the run). So the world balances itself: every
//! robot is pinned to one CPU (the one with the fewest, when the world first hears of it), and
//! on each CPU a helper thread of the world at `SCHED_IDLE` (it runs only when nothing else on
//! its CPU can) waits for each exchange; when it gets its CPU while robots pinned elsewhere have
//! not answered, it moves some of them to its CPU (`sched_setaffinity`: a queued process moves
//! at once) and yields to them. Robots stay where they were moved, so a CPU that the world
//! shares keeps fewer of them and a tick's steals are few once the split has settled.
//!
//! Placement only: what a run computes is the same with it or without (the lock-step traces are
//! byte-identical). Off with `SWARM_WORLD_BALANCE=0`, on with `1`; by default on for
//! [`AUTO_ROBOTS`] robots or more on two CPUs or more.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering::*};
use std::sync::Arc;
use std::time::Duration;

/// The smallest swarm balanced by default.
pub const AUTO_ROBOTS: usize = 100;

/// The most robots a helper takes in one go (it takes half of what it finds waiting elsewhere).
const BATCH: usize = 16;

/// `cpu` of a robot the world has not placed.
const UNPLACED: u32 = u32::MAX;

/// What the world and its helpers share.
struct Shared {
    /// The helpers' futex word: odd while an exchange waits for commands.
    phase: AtomicU32,
    /// Set when the world ends.
    stop: AtomicBool,
    /// Per robot: the phase in which its command was collected.
    answered: Vec<AtomicU32>,
    /// Per robot: its process id (0: unknown).
    pid: Vec<AtomicU32>,
    /// Per robot: the index into `cpus` it is pinned to, or [`UNPLACED`].
    cpu: Vec<AtomicU32>,
    /// Per robot: the phase in which a helper last moved it (once per exchange at most: two
    /// helpers would otherwise hand a robot back and forth).
    moved: Vec<AtomicU32>,
    /// Robot ids in the order the world collected their commands, this tick's first and the
    /// rest from earlier ticks: the last are the likeliest to be still waiting for a CPU.
    order: Vec<AtomicU32>,
    /// Robots moved by a helper.
    steals: AtomicU64,
    /// The CPUs robots and helpers go to.
    cpus: Vec<usize>,
}

/// The world's side of the balancing.
pub struct Balancer {
    shared: Arc<Shared>,
    helpers: Vec<std::thread::JoinHandle<()>>,
    /// The world's own view of each robot's pid (what the world last placed).
    known: Vec<u32>,
    /// Robots pinned to each CPU.
    load: Vec<usize>,
    /// Commands collected in this exchange.
    collected: usize,
    /// This process's parent: robots are its children too.
    supervisor: u32,
}

impl Balancer {
    /// Starts the helpers for `robots` robots over the CPUs this process may use, or says in the
    /// world's log why not and returns None.
    pub fn start(robots: usize, cpus: Vec<usize>) -> Option<Self> {
        let on = match std::env::var("SWARM_WORLD_BALANCE").ok().as_deref() {
            Some("0") => {
                eprintln!("world: no balancing of the robots across CPUs (SWARM_WORLD_BALANCE=0)");
                return None;
            }
            Some("1") => true,
            _ => robots >= AUTO_ROBOTS,
        };
        if !on || cpus.len() < 2 {
            eprintln!("world: no balancing of the robots across CPUs ({robots} robots on CPUs {cpus:?})");
            return None;
        }
        let shared = Arc::new(Shared {
            phase: AtomicU32::new(0),
            stop: AtomicBool::new(false),
            answered: (0..robots).map(|_| AtomicU32::new(0)).collect(),
            pid: (0..robots).map(|_| AtomicU32::new(0)).collect(),
            cpu: (0..robots).map(|_| AtomicU32::new(UNPLACED)).collect(),
            moved: (0..robots).map(|_| AtomicU32::new(0)).collect(),
            order: (0..robots as u32).map(AtomicU32::new).collect(),
            steals: AtomicU64::new(0),
            cpus: cpus.clone(),
        });
        let mut helpers = vec![];
        for (c, &cpu) in cpus.iter().enumerate() {
            let s = shared.clone();
            match std::thread::Builder::new().name(format!("balance{cpu}")).spawn(move || helper(&s, c)) {
                Ok(h) => helpers.push(h),
                Err(e) => eprintln!("world: no balancing helper on CPU {cpu}: {e}"),
            }
        }
        eprintln!("world: balancing {robots} robots across CPUs {cpus:?}");
        // SAFETY: getppid(2) cannot fail.
        let supervisor = unsafe { libc::getppid() } as u32;
        Some(Self { shared, helpers, known: vec![0; robots], load: vec![0; cpus.len()], collected: 0, supervisor })
    }

    /// Called for every accepted command of robot `r` from process `pid`: a robot not seen
    /// before (or restarted) is pinned to the CPU with the fewest robots, once its process is
    /// known to be a child of this world's supervisor.
    pub fn seen(&mut self, r: usize, pid: u32) {
        if r >= self.known.len() || self.known[r] == pid {
            return;
        }
        self.known[r] = pid;
        let s = &self.shared;
        let old = s.cpu[r].swap(UNPLACED, AcqRel);
        // (a helper may have moved it since the loads were counted at the exchange's start)
        if let Some(l) = self.load.get_mut(old as usize) {
            *l = l.saturating_sub(1);
        }
        s.pid[r].store(0, Release);
        if pid == 0 || parent_of(pid) != Some(self.supervisor) {
            return;
        }
        let c = (0..self.load.len()).min_by_key(|&c| self.load[c]).unwrap_or(0);
        if pin(pid, s.cpus[c]).is_ok() {
            self.load[c] += 1;
            // the CPU before the pid: a helper takes a robot only once it sees its pid
            s.cpu[r].store(c as u32, Release);
            s.pid[r].store(pid, Release);
        }
    }

    /// The exchange of a tick begins (its state is out): wakes the helpers.
    pub fn begin(&mut self) {
        self.collected = 0;
        self.recount();
        self.shared.phase.fetch_add(1, AcqRel);
        futex_wake(&self.shared.phase);
    }

    /// Robot `r`'s command of this exchange came in.
    pub fn answered(&mut self, r: usize) {
        let s = &self.shared;
        if r < s.answered.len() {
            s.answered[r].store(s.phase.load(Relaxed), Release);
            if let Some(o) = s.order.get(self.collected) {
                o.store(r as u32, Relaxed);
            }
            self.collected += 1;
        }
    }

    /// The exchange is over (every command in, or the deadline).
    pub fn end(&mut self) {
        self.shared.phase.fetch_add(1, AcqRel);
    }

    /// Robots the helpers moved so far.
    pub fn steals(&self) -> u64 {
        self.shared.steals.load(Relaxed)
    }

    /// The robots pinned to each CPU (as the world placed them and the helpers moved them).
    fn recount(&mut self) {
        self.load.iter_mut().for_each(|l| *l = 0);
        for c in &self.shared.cpu {
            if let Some(l) = self.load.get_mut(c.load(Relaxed) as usize) {
                *l += 1;
            }
        }
    }
}

impl Drop for Balancer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Release);
        self.shared.phase.fetch_add(2, AcqRel);
        futex_wake(&self.shared.phase);
        for h in self.helpers.drain(..) {
            let _ = h.join();
        }
    }
}

/// A helper on CPU `cpus[c]`: at `SCHED_IDLE`, so that it runs only when its CPU has nothing
/// else to do; then it moves robots still waiting elsewhere to its CPU.
fn helper(s: &Shared, c: usize) {
    if let Err(e) = pin(0, s.cpus[c]) {
        eprintln!("world: balancing helper not pinned to CPU {}: {e}", s.cpus[c]);
        return;
    }
    // SAFETY: sched_setscheduler(2) on this thread with a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &libc::sched_param { sched_priority: 0 }) } != 0 {
        eprintln!("world: balancing helper on CPU {} not at SCHED_IDLE: {}", s.cpus[c], std::io::Error::last_os_error());
        return;
    }
    let robots = s.order.len();
    // the exchange in which nothing was left to take
    let mut done = u32::MAX;
    let mut victims = [0usize; BATCH];
    while !s.stop.load(Acquire) {
        let phase = s.phase.load(Acquire);
        if phase.is_multiple_of(2) || phase == done {
            futex_wait(&s.phase, phase, Duration::from_millis(200));
            continue;
        }
        // This CPU has nothing else to run while the exchange waits: take robots pinned
        // elsewhere that have not answered, the last of the collection order first.
        let (mut found, mut waiting) = (0usize, 0usize);
        for k in (0..robots).rev() {
            let r = s.order[k].load(Relaxed) as usize;
            if r >= robots || s.answered[r].load(Acquire) == phase || s.moved[r].load(Acquire) == phase {
                continue;
            }
            let (cpu, pid) = (s.cpu[r].load(Acquire), s.pid[r].load(Acquire));
            if cpu == UNPLACED || cpu as usize == c || pid == 0 {
                continue;
            }
            if found < BATCH && !victims[..found].contains(&r) {
                victims[found] = r;
                found += 1;
            }
            waiting += 1;
        }
        if found == 0 {
            done = phase;
            continue;
        }
        for &r in &victims[..found.min(waiting.div_ceil(2))] {
            let pid = s.pid[r].load(Acquire);
            // the world may have re-placed the robot meanwhile (a restart): then it keeps it
            if s.moved[r].swap(phase, AcqRel) != phase && pid != 0 && pin(pid, s.cpus[c]).is_ok() && s.pid[r].load(Acquire) == pid {
                s.cpu[r].store(c as u32, Release);
                s.steals.fetch_add(1, Relaxed);
            }
        }
        // the robots moved here preempt this thread; it runs again when they are done
    }
}

/// Pins process (or thread, 0 = this one) `pid` to `cpu`.
pub(crate) fn pin(pid: u32, cpu: usize) -> Result<(), std::io::Error> {
    // SAFETY: a zeroed cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: callers pass CPUs this process may use, below CPU_SETSIZE.
    unsafe { libc::CPU_SET(cpu, &mut set) };
    // SAFETY: sched_setaffinity(2) with a valid set and its size.
    if unsafe { libc::sched_setaffinity(pid as libc::pid_t, std::mem::size_of::<libc::cpu_set_t>(), &set) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The parent of process `pid`, from `/proc/<pid>/stat`.
fn parent_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid ...": comm may hold spaces and parentheses, the last ')' ends it
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(1)?.parse().ok()
}

/// The CPUs this process may run on (none when the kernel does not say).
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is the empty set; sched_getaffinity(2) fills it for this process.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: as above, with the set's true size.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0 {
        return vec![];
    }
    // SAFETY: CPU_ISSET reads the set for an index below CPU_SETSIZE.
    (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
}

fn futex_wait(word: &AtomicU32, expected: u32, timeout: Duration) {
    let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: futex(2) WAIT on a live aligned u32 of this process with a relative timeout; it
    // returns at a wake, a signal, the timeout, or at once when the word is not `expected`.
    unsafe {
        libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAIT | libc::FUTEX_PRIVATE_FLAG, expected, &ts as *const libc::timespec)
    };
}

fn futex_wake(word: &AtomicU32) {
    // SAFETY: futex(2) WAKE of every waiter on a live aligned u32 of this process.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE | libc::FUTEX_PRIVATE_FLAG, i32::MAX) };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_parent_of_a_process_is_read_from_its_stat_even_with_parentheses_in_its_name() {
        // SAFETY: getppid(2) cannot fail.
        let parent = unsafe { libc::getppid() } as u32;
        assert_eq!(parent_of(std::process::id()), Some(parent));
        // a command name with ") " in it, as a process may call itself
        let dir = std::env::temp_dir().join(format!("swarm-balance-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let odd = dir.join("a) b (c");
        let _ = std::fs::remove_file(&odd);
        std::os::unix::fs::symlink("/bin/sleep", &odd).unwrap();
        let mut child = std::process::Command::new(&odd).arg("5").spawn().unwrap();
        std::thread::sleep(Duration::from_millis(200));
        assert!(std::fs::read_to_string(format!("/proc/{}/stat", child.id())).unwrap().contains("(a) b (c)"));
        assert_eq!(parent_of(child.id()), Some(std::process::id()));
        std::fs::remove_dir_all(&dir).unwrap();
        child.kill().unwrap();
        child.wait().unwrap();
        assert_eq!(parent_of(child.id()), None);
    }
}
