//! What `swarm top` shows, as plain data made from what it received: the tick over the last
//! second of wall time (from the world's `metrics`), each process's CPU share and memory (two
//! samples of `/proc/<pid>/stat`, [`super::procstat`]), each robot's last command's arrival
//! (from `arrivals`) and the learner's progress. Nothing here reads a file or a port:
//! [`super::watch`] feeds it.

pub use super::procstat::{cpu_percent, parse_stat, ProcStat, Usage};
use super::{LiveProcess, ProcessTable};
use crate::msg::{LearnerProgress, MetricsHeader, FLAG_EPISODE_START, FLAG_STOP, MSG_VERSION};
use crate::rundir::Percentiles;
use std::collections::{HashMap, VecDeque};

/// The run's tick over a sliding window of wall time, from the world's metrics samples.
#[derive(Debug, Clone)]
pub struct TickWindow {
    /// The window, seconds.
    window: f64,
    /// Each tick seen in the window: (received at, s; exchange latency, us; whole tick, us).
    ticks: VecDeque<(f64, f64, f64)>,
    /// When the first sample came, s.
    first_at: Option<f64>,
    /// The newest sample.
    last: Option<MetricsHeader>,
}

/// What a [`TickWindow`] tells now.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickStats {
    /// The newest state's tick, round and tick within the episode (0 before any sample).
    pub tick: u64,
    /// Round of the newest state.
    pub round: u64,
    /// Tick within its episode.
    pub episode_tick: u32,
    /// Robots per arena (leaders + followers) and arenas.
    pub robots: u32,
    /// Arenas per tick.
    pub arenas: u32,
    /// Ticks per second over the window (NaN before a tenth of a second of samples).
    pub rate_hz: f64,
    /// The exchange latency (state out to last command in) of the window's ticks, us.
    pub latency: Percentiles,
    /// The whole tick (exchange, physics, trace) of the window's ticks, us.
    pub total: Percentiles,
    /// Running counts: commands that missed their deadline, refused, late.
    pub deadline_misses: u64,
    /// Commands refused so far.
    pub rejected: u64,
    /// Commands that came after their tick so far.
    pub stale: u64,
    /// The world published its stop.
    pub stopped: bool,
}

impl TickWindow {
    /// An empty window of `window_s` seconds.
    pub fn new(window_s: f64) -> Self {
        Self { window: window_s, ticks: VecDeque::new(), first_at: None, last: None }
    }

    /// A metrics sample received at `at` seconds (any monotonic origin). A sample carries the
    /// previous tick's latency: an episode's first state repeats what its end carried and the
    /// stop what the last end carried, so those two add no tick. Samples of another message
    /// version are ignored.
    pub fn push(&mut self, at: f64, h: &MetricsHeader) {
        if h.state.version != MSG_VERSION {
            return;
        }
        self.first_at.get_or_insert(at);
        let repeats = h.state.flags & (FLAG_EPISODE_START | FLAG_STOP) != 0;
        if !repeats && h.prev_latency_us.is_finite() {
            self.ticks.push_back((at, h.prev_latency_us, h.prev_total_us));
        }
        self.last = Some(*h);
        self.forget(at);
    }

    fn forget(&mut self, now: f64) {
        while self.ticks.front().is_some_and(|&(t, _, _)| t <= now - self.window) {
            self.ticks.pop_front();
        }
    }

    /// The newest state's tick (0 before any).
    pub fn tick(&self) -> u64 {
        self.last.map_or(0, |h| h.state.tick)
    }

    /// The world published its stop.
    pub fn stopped(&self) -> bool {
        self.last.is_some_and(|h| h.state.flags & FLAG_STOP != 0)
    }

    /// The figures at `now` seconds (on the clock of [`TickWindow::push`]).
    pub fn stats(&mut self, now: f64) -> TickStats {
        self.forget(now);
        let Some(h) = self.last else { return TickStats { rate_hz: f64::NAN, ..TickStats::default() } };
        // a window that began less than a second ago counts over what it saw
        let span = self.first_at.map_or(0.0, |f| (now - f).min(self.window));
        let rate_hz = if span >= 0.1 { self.ticks.len() as f64 / span } else { f64::NAN };
        let mut lat: Vec<f64> = self.ticks.iter().map(|t| t.1).collect();
        let mut total: Vec<f64> = self.ticks.iter().map(|t| t.2).filter(|v| v.is_finite()).collect();
        TickStats {
            tick: h.state.tick,
            round: h.state.round,
            episode_tick: h.state.episode_tick,
            robots: h.state.leaders + h.state.followers,
            arenas: h.state.arenas,
            rate_hz,
            latency: Percentiles::of(&mut lat),
            total: Percentiles::of(&mut total),
            deadline_misses: h.deadline_misses,
            rejected: h.rejected_commands,
            stale: h.stale_commands,
            stopped: h.state.flags & FLAG_STOP != 0,
        }
    }
}

/// When a robot's command of the newest tick came.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LastCommand {
    /// Not a robot, or nothing heard of it yet.
    Unknown,
    /// It missed the tick.
    Missed,
    /// It came this many us after the tick's start.
    Us(f32),
}

/// The newest `arrivals` sample: per robot id, us from the tick's start to its command.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Arrivals {
    /// Its tick.
    pub tick: u64,
    /// Per robot id (NaN: missed).
    pub us: Vec<f32>,
}

impl Arrivals {
    /// Robot `id`'s last command.
    pub fn of(&self, id: usize) -> LastCommand {
        match self.us.get(id) {
            None => LastCommand::Unknown,
            Some(v) if v.is_nan() => LastCommand::Missed,
            Some(&v) => LastCommand::Us(v),
        }
    }
}

/// How the process table is sorted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SortBy {
    /// World, learner, recorder, then the robots by id.
    #[default]
    Id,
    /// Most CPU first.
    Cpu,
    /// Slowest last command first (a missed one before all).
    Latency,
}

impl SortBy {
    /// The next order (the `s` key).
    pub fn next(self) -> Self {
        match self {
            SortBy::Id => SortBy::Cpu,
            SortBy::Cpu => SortBy::Latency,
            SortBy::Latency => SortBy::Id,
        }
    }

    /// Its name on screen.
    pub fn name(self) -> &'static str {
        match self {
            SortBy::Id => "id",
            SortBy::Cpu => "CPU",
            SortBy::Latency => "last command",
        }
    }
}

/// One line of the process table.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `world`, `learner`, `recorder`, `leader`, `follower`.
    pub role: String,
    /// Robot id (0 for the others).
    pub id: usize,
    /// OS process id (on its host).
    pub pid: u32,
    /// The robot host it runs on (None: the supervisor's).
    pub host: Option<String>,
    /// Its CPU and memory (None before its first sample; always for another host's).
    pub usage: Option<Usage>,
    /// Its last command (robots only).
    pub last: LastCommand,
}

fn is_robot(p: &LiveProcess) -> bool {
    p.role == "leader" || p.role == "follower"
}

fn rank(role: &str) -> u8 {
    match role {
        "world" => 0,
        "learner" => 1,
        "recorder" => 2,
        _ => 3,
    }
}

/// The live processes of `table` (a restarted robot's earlier incarnations left out) in the
/// order `by`.
pub fn rows(table: &ProcessTable, usage: &HashMap<u32, Usage>, arrivals: &Arrivals, by: SortBy) -> Vec<Row> {
    let mut rows: Vec<Row> = table
        .processes
        .iter()
        .filter(|p| p.alive)
        .map(|p| Row {
            role: p.role.clone(),
            id: p.id,
            pid: p.pid,
            host: p.host.clone(),
            // a pid of another host says nothing of this host's processes
            usage: if p.host.is_none() { usage.get(&p.pid).copied() } else { None },
            last: if is_robot(p) { arrivals.of(p.id) } else { LastCommand::Unknown },
        })
        .collect();
    let key_id = |r: &Row| (rank(&r.role), r.id, r.pid);
    let lateness = |r: &Row| match r.last {
        LastCommand::Missed => f64::INFINITY,
        LastCommand::Us(v) => f64::from(v),
        LastCommand::Unknown => f64::NEG_INFINITY,
    };
    match by {
        SortBy::Id => rows.sort_by_key(key_id),
        SortBy::Cpu => rows.sort_by(|a, b| {
            let cpu = |r: &Row| r.usage.and_then(|u| u.cpu).unwrap_or(-1.0);
            cpu(b).total_cmp(&cpu(a)).then(key_id(a).cmp(&key_id(b)))
        }),
        SortBy::Latency => rows.sort_by(|a, b| lateness(b).total_cmp(&lateness(a)).then(key_id(a).cmp(&key_id(b)))),
    }
    rows
}

/// Everything `swarm top` shows of a run.
#[derive(Debug, Clone)]
pub struct TopModel {
    /// The tick over the last second.
    pub ticks: TickWindow,
    /// The newest arrivals.
    pub arrivals: Arrivals,
    /// The learner's newest progress (training runs).
    pub learner: Option<LearnerProgress>,
    /// The run's children (`processes.json`).
    pub table: ProcessTable,
    /// Per pid, its last CPU and memory sample.
    pub usage: HashMap<u32, Usage>,
}

impl Default for TopModel {
    fn default() -> Self {
        Self {
            ticks: TickWindow::new(1.0),
            arrivals: Arrivals::default(),
            learner: None,
            table: ProcessTable::default(),
            usage: HashMap::new(),
        }
    }
}

impl TopModel {
    /// A new `/proc` sample of every live process of this host at `at` seconds (`stat` of pid,
    /// None when it could not be read); the usage of processes gone is forgotten.
    pub fn sample(&mut self, at: f64, ticks_per_s: f64, page_kib: u64, stat: impl Fn(u32) -> Option<ProcStat>) {
        let mut next = HashMap::new();
        for p in self.table.processes.iter().filter(|p| p.alive && p.host.is_none()) {
            if let Some(s) = stat(p.pid) {
                next.insert(p.pid, Usage::next(self.usage.get(&p.pid), s, at, ticks_per_s, page_kib));
            }
        }
        self.usage = next;
    }

    /// The learner's process is in the table and alive.
    pub fn learner_alive(&self) -> bool {
        self.table.processes.iter().any(|p| p.role == "learner" && p.alive)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{StateHeader, FLAG_EPISODE_END};

    fn metrics(tick: u64, flags: u32, latency: f64, misses: u64) -> MetricsHeader {
        MetricsHeader {
            state: StateHeader {
                version: MSG_VERSION,
                flags,
                tick,
                round: tick / 10,
                episode_tick: (tick % 10) as u32,
                arenas: 2,
                leaders: 1,
                followers: 5,
            },
            prev_latency_us: latency,
            prev_total_us: latency * 2.0,
            deadline_misses: misses,
            rejected_commands: 1,
            stale_commands: 2,
        }
    }

    #[test]
    fn the_tick_window_counts_each_tick_once_over_the_last_second() {
        let mut w = TickWindow::new(1.0);
        assert!(w.stats(0.0).rate_hz.is_nan(), "nothing yet");
        // 2 s of 100 ticks/s, episodes of 10 ticks: latency = tick number, us
        w.push(0.0, &metrics(0, FLAG_EPISODE_START, f64::NAN, 0));
        for tick in 1..=200u64 {
            let at = tick as f64 / 100.0;
            w.push(at, &metrics(tick, 0, tick as f64, 0));
            if tick % 10 == 0 {
                // the end and the next start carry the same previous tick: counted once
                w.push(at, &metrics(tick, FLAG_EPISODE_END, tick as f64, 0));
                w.push(at, &metrics(tick, FLAG_EPISODE_START, tick as f64, 0));
            }
        }
        let s = w.stats(2.0);
        // the ticks received in (1.0, 2.0]: 101..=200, plus the ends 110..=200 once more
        assert_eq!(s.latency.count, 110);
        assert!((s.rate_hz - 110.0).abs() < 1e-9, "{}", s.rate_hz);
        assert_eq!((s.latency.p50, s.latency.max), (151.0, 200.0));
        assert_eq!(s.total.max, 400.0);
        assert_eq!((s.tick, s.round, s.episode_tick, s.robots, s.arenas), (200, 20, 0, 6, 2));
        assert_eq!((s.deadline_misses, s.rejected, s.stale, s.stopped), (0, 1, 2, false));
        // nothing more for half a second: half the window is left
        assert_eq!(w.stats(2.5).latency.count, 50 + 5);
        w.push(2.6, &metrics(200, FLAG_STOP, 200.0, 3));
        let s = w.stats(2.6);
        assert!(s.stopped && s.deadline_misses == 3 && s.latency.count == 40 + 4, "{s:?}");
        // another version is not read
        let mut other = metrics(300, 0, 1.0, 0);
        other.state.version = MSG_VERSION + 1;
        w.push(2.7, &other);
        assert_eq!(w.stats(2.7).tick, 200);
    }

    #[test]
    fn a_young_window_counts_its_rate_over_what_it_saw() {
        let mut w = TickWindow::new(1.0);
        for tick in 0..50u64 {
            w.push(10.0 + tick as f64 / 100.0, &metrics(tick, 0, 5.0, 0));
        }
        let s = w.stats(10.5);
        assert!((s.rate_hz - 100.0).abs() < 1e-9 && s.latency.p99 == 5.0, "{s:?}");
    }

    #[test]
    fn every_live_process_is_sampled_and_its_cpu_share_comes_with_the_second_sample() {
        let processes = vec![proc("world", 0, 10, true), proc("follower", 1, 11, true), proc("follower", 2, 12, false)];
        let mut m = TopModel { table: ProcessTable { processes, restarts: 0 }, ..TopModel::default() };
        m.sample(1.0, 100.0, 4, |pid| Some(ProcStat { cpu_ticks: u64::from(pid) * 10, rss_pages: 1000 }));
        assert_eq!(m.usage[&10].cpu, None);
        assert_eq!(m.usage[&10].rss_kib, 4000);
        assert!(!m.usage.contains_key(&12), "a dead process is not sampled");
        m.sample(1.5, 100.0, 4, |pid| (pid == 10).then_some(ProcStat { cpu_ticks: 100 + 25, rss_pages: 1000 }));
        assert_eq!(m.usage[&10].cpu, Some(50.0));
        assert!(!m.usage.contains_key(&11), "one that could not be read is forgotten");
    }

    #[test]
    fn a_process_of_another_host_is_not_sampled_from_this_hosts_proc() {
        // pid 11 on host b; this host's pid 11 is some other process
        let mut remote = proc("follower", 1, 11, true);
        remote.host = Some("b".into());
        let mut m =
            TopModel { table: ProcessTable { processes: vec![proc("world", 0, 10, true), remote], restarts: 0 }, ..TopModel::default() };
        m.sample(1.0, 100.0, 4, |pid| Some(ProcStat { cpu_ticks: u64::from(pid), rss_pages: 1 }));
        assert!(m.usage.contains_key(&10) && !m.usage.contains_key(&11), "{:?}", m.usage);
        // and a local sample of the same pid is not shown for it
        m.usage.insert(11, Usage { cpu: Some(99.0), ..Usage::default() });
        let r = rows(&m.table, &m.usage, &Arrivals::default(), SortBy::Id);
        assert_eq!((r[1].host.as_deref(), r[1].usage), (Some("b"), None));
        assert_eq!((r[0].host.as_deref(), r[0].usage.map(|u| u.rss_kib)), (None, Some(4)));
    }

    fn proc(role: &str, id: usize, pid: u32, alive: bool) -> LiveProcess {
        LiveProcess { role: role.into(), id, pid, host: None, alive }
    }

    #[test]
    fn the_table_shows_live_processes_in_the_order_asked() {
        let table = ProcessTable {
            processes: vec![
                proc("follower", 2, 30, false),
                proc("follower", 2, 31, true),
                proc("leader", 0, 20, true),
                proc("follower", 1, 21, true),
                proc("recorder", 0, 40, true),
                proc("world", 0, 10, true),
            ],
            restarts: 1,
        };
        let usage: HashMap<u32, Usage> =
            [(10, 90.0), (20, 5.0), (21, 30.0)].into_iter().map(|(pid, cpu)| (pid, Usage { cpu: Some(cpu), ..Usage::default() })).collect();
        let arrivals = Arrivals { tick: 7, us: vec![40.0, f32::NAN, 80.0] };
        let order = |by| rows(&table, &usage, &arrivals, by).iter().map(|r| r.pid).collect::<Vec<_>>();
        assert_eq!(order(SortBy::Id), [10, 40, 20, 21, 31]);
        assert_eq!(order(SortBy::Cpu), [10, 21, 20, 40, 31]);
        assert_eq!(order(SortBy::Latency), [21, 31, 20, 10, 40], "the missed one first, then the slowest");
        let r = rows(&table, &usage, &arrivals, SortBy::Id);
        assert_eq!(
            (r[0].last, r[2].last, r[3].last, r[4].last),
            (LastCommand::Unknown, LastCommand::Us(40.0), LastCommand::Missed, LastCommand::Us(80.0))
        );
        assert_eq!(Arrivals::default().of(3), LastCommand::Unknown);
        assert_eq!(SortBy::Id.next().next().next(), SortBy::Id);
    }
}
