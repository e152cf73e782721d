//! How the world runs on the machine: pinned to one CPU, and raised to SCHED_FIFO while it
//! wakes the robots. None of it changes what a run computes.

/// Pins the world to one CPU: `SWARM_WORLD_CPU=N` that one, `none` none, unset the first CPU
/// this process may run on (when it may run on more than one). The robots stay free. Why: a
/// robot the world wakes goes back to the CPU it last ran on unless that CPU is busy and the
/// waker runs elsewhere, and with a world that wanders across the cores the robots that last
/// ran beside it queue up behind it while the other core idles; a world that stays on one core
/// wakes half of them from the other one, where the kernel places them by load (A/B at 1000
/// robots, one binary with and without: 1.040, 1.049, 1.127, 1.032 ticks/s). Returns the CPU.
pub fn pin_world() -> Option<usize> {
    let cpus = match allowed_cpus() {
        Ok(c) => c,
        Err(e) => {
            tracing::warn!("world: not pinned: sched_getaffinity failed: {e}");
            return None;
        }
    };
    let cpu = match std::env::var("SWARM_WORLD_CPU").ok().as_deref() {
        Some("none") => {
            tracing::warn!("world: not pinned (SWARM_WORLD_CPU=none)");
            return None;
        }
        Some(v) => match v.parse::<usize>() {
            Ok(c) if cpus.contains(&c) => c,
            _ => {
                tracing::warn!("world: not pinned: SWARM_WORLD_CPU={v:?} is not one of the CPUs this process may use ({cpus:?})");
                return None;
            }
        },
        None if cpus.len() < 2 => return None,
        None => cpus[0],
    };
    // SAFETY: as above: the set with the one CPU, passed with its size.
    let mut one: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `cpu` is below CPU_SETSIZE (it came from the set).
    unsafe { libc::CPU_SET(cpu, &mut one) };
    // SAFETY: sched_setaffinity(2) on this process with a valid set.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &one) } != 0 {
        tracing::warn!("world: not pinned to CPU {cpu}: {}", std::io::Error::last_os_error());
        return None;
    }
    tracing::info!("world: pinned to CPU {cpu} of {cpus:?}");
    Some(cpu)
}

/// The CPUs this process may run on (sched_getaffinity(2)), in ascending order.
pub fn allowed_cpus() -> Result<Vec<usize>, std::io::Error> {
    // SAFETY: a zeroed cpu_set_t is the empty set; sched_getaffinity(2) fills it for this process.
    let mut allowed: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: as above, with the set's true size.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut allowed) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: CPU_ISSET reads the set for an index below CPU_SETSIZE.
    Ok((0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &allowed) }).collect())
}

/// The world's scheduling while it wakes the robots. A lock-step tick starts with the world
/// waking every robot, one `futex(WAKE)` each; at the normal priority the robots it has woken on
/// its own core preempt it, and it wakes the rest a few at a time between them while the other
/// core idles (`perf sched timehist` of a 1000-robot tick: 5 wake-ups, then 20-50 us off the
/// CPU, again and again). For the wake-up only, the world raises itself to SCHED_FIFO 1, and
/// returns to its own policy for everything else: at SCHED_FIFO throughout, every command's
/// notification would preempt a robot to wake the world (measured 0.69x the ticks/s), while
/// at its normal priority the world wakes a few times per tick to collect commands.
///
/// SCHED_FIFO needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of 1 or more; without, the world
/// stays at its normal priority (and says so in its log). `SWARM_WORLD_FIFO=0` turns it off.
/// Only when processes run changes, never what they compute: lock-step traces are the same.
pub struct FanOut {
    /// The policy to return to after the wake-up; None when not raising.
    normal: Option<libc::c_int>,
}

impl FanOut {
    /// Decides once, at the world's start, whether the wake-ups run at SCHED_FIFO; the reason
    /// goes to the world's log.
    pub fn probe() -> Self {
        let off = std::env::var("SWARM_WORLD_FIFO").is_ok_and(|v| v == "0");
        // SAFETY: sched_getscheduler(2) on this process.
        let policy = unsafe { libc::sched_getscheduler(0) };
        let normal = if off {
            tracing::info!("world: the robots' wake-up runs at the normal priority (SWARM_WORLD_FIFO=0)");
            None
        } else if ![libc::SCHED_OTHER, libc::SCHED_BATCH, libc::SCHED_IDLE].contains(&policy) {
            tracing::info!("world: already real-time (policy {policy}); the robots' wake-up runs as the rest");
            None
        } else if let Err(e) = set_policy(libc::SCHED_FIFO, 1) {
            tracing::info!("world: the robots' wake-up runs at the normal priority (SCHED_FIFO: {e})");
            None
        } else {
            let _ = set_policy(policy, 0);
            tracing::info!("world: the robots' wake-up runs at SCHED_FIFO 1");
            Some(policy)
        };
        Self { normal }
    }

    /// True when the wake-ups run at SCHED_FIFO.
    pub fn fifo(&self) -> bool {
        self.normal.is_some()
    }

    /// Runs `wake` at SCHED_FIFO (if this world may), then returns to the normal policy.
    pub fn run<T>(&self, wake: impl FnOnce() -> T) -> T {
        let Some(policy) = self.normal else { return wake() };
        let _ = set_policy(libc::SCHED_FIFO, 1);
        let out = wake();
        let _ = set_policy(policy, 0);
        out
    }
}

/// sched_setscheduler(2) of this process.
fn set_policy(policy: libc::c_int, priority: libc::c_int) -> Result<(), std::io::Error> {
    // SAFETY: sched_setscheduler(2) on this process with a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, policy, &libc::sched_param { sched_priority: priority }) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}
