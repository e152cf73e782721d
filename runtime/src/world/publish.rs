//! What the world publishes each tick: the state for the robots (and its copy for the
//! recorder), the leaders' accepted headings, the metrics and the commands' arrivals.

use super::engine::poses_of;
use super::wake::FanOut;
use crate::msg::{
    ArenaCommand, ArenaMetrics, FramePose, LeaderHeading, MetricsHeader, StateHeader, FLAG_EPISODE_END, FLAG_EPISODE_START, FLAG_STOP,
};
use crate::rundir::WorldStats;
use crate::transport::{self as ipc, IpcError, WorldPorts};
use agents::model::{self, ArenaState, World};

/// What the world remembers between its metrics samples.
pub(super) struct Metrics {
    p: agents::model::HerdingParams,
    /// J of each arena's last published state (NaN after an episode's end).
    prev_j: Vec<f64>,
    /// The last tick's exchange and whole duration, us.
    pub(super) prev_tick: (f64, f64),
    /// Each arena's anchor this episode.
    pub(super) anchors: Vec<model::Vec2>,
}

impl Metrics {
    /// Nothing published yet, for `arenas` arenas.
    pub(super) fn new(p: &agents::model::HerdingParams, arenas: usize) -> Self {
        Self { p: p.clone(), prev_j: vec![f64::NAN; arenas], prev_tick: (f64::NAN, f64::NAN), anchors: vec![p.anchor; arenas] }
    }

    /// Publishes the metrics of the state `h` of `states` (before the state itself: a recorder
    /// that has the state has its metrics too). Never blocks: the service overflows.
    pub(super) fn publish(
        &mut self,
        ports: &WorldPorts,
        h: &StateHeader,
        states: &[ArenaState],
        stats: &WorldStats,
    ) -> Result<(), IpcError> {
        let header = MetricsHeader {
            state: *h,
            prev_latency_us: self.prev_tick.0,
            prev_total_us: self.prev_tick.1,
            deadline_misses: stats.deadline_misses,
            rejected_commands: stats.rejected_commands,
            stale_commands: stats.stale_commands,
        };
        let start = h.flags & FLAG_EPISODE_START != 0;
        let stop = h.flags & FLAG_STOP != 0;
        let mut values = Vec::with_capacity(states.len());
        for (a, s) in states.iter().enumerate() {
            if let Some(&anchor) = self.anchors.get(a) {
                self.p.anchor = anchor;
            }
            let j = model::mean_cost(&s.followers, self.p.anchor);
            let chi = model::herded_fraction(&s.followers, &self.p);
            let reward = if start || stop { f64::NAN } else { self.prev_j[a] - j };
            self.prev_j[a] = if h.flags & FLAG_EPISODE_END != 0 { f64::NAN } else { j };
            values.push(ArenaMetrics { j, chi, reward });
        }
        let mut sample = ports.metrics.loan_slice_uninit(values.len().max(1)).map_err(ipc::err("loaning a metrics sample"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(|a| values.get(a).copied().unwrap_or_default());
        sample.send().map_err(ipc::err("sending the metrics"))?;
        Ok(())
    }
}

/// What the world publishes for the recorder must never stop the run: a failure is logged
/// (the first ten) and the tick goes on.
pub(super) fn for_recorder(r: Result<(), IpcError>) {
    static FAILED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    if let Err(e) = r {
        if FAILED.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < 10 {
            tracing::warn!("world: publishing for the recorder: {e} (the run goes on)");
        }
    }
}

/// The recorder's copy of the state, each robot with its heading where its world has them.
fn publish_frame(
    ports: &WorldPorts,
    header: StateHeader,
    states: &[ArenaState],
    worlds: &[Box<dyn World>],
    n: usize,
) -> Result<(), IpcError> {
    let mut frame = ports.frames.loan_slice_uninit(n).map_err(ipc::err("loaning a frame"))?;
    *frame.user_header_mut() = header;
    let mut poses = states.iter().zip(worlds).flat_map(|(s, w)| {
        let headings = w.headings().unwrap_or_default();
        poses_of(s).enumerate().map(move |(k, p)| FramePose { x: p.x, y: p.y, theta: headings.get(k).copied().unwrap_or(f64::NAN) })
    });
    let frame = frame.write_from_fn(|_| poses.next().unwrap_or_default());
    frame.send().map_err(ipc::err("sending the frame"))?;
    Ok(())
}

/// Publishes the leaders' accepted commands of the tick (for the recorder; never blocks);
/// `cmds` holds each leader's arenas in turn.
pub(super) fn publish_headings(ports: &WorldPorts, header: &StateHeader, got: &[bool], cmds: &[ArenaCommand]) -> Result<(), IpcError> {
    let n = cmds.len().max(1);
    let arenas = (header.arenas as usize).max(1);
    let sample = ports.headings.loan_slice_uninit(n).map_err(ipc::err("loaning a headings sample"))?;
    let mut sample = sample.write_from_fn(|k| {
        let (r, a) = (k / arenas, k % arenas);
        match cmds.get(k) {
            Some(c) if got.get(r).copied().unwrap_or(false) => {
                LeaderHeading { robot: r as u32, arena: a as u32, heading: c.heading, reserved: 0, values: c.values }
            }
            _ => LeaderHeading { robot: r as u32, arena: a as u32, heading: -1, reserved: 0, values: [f32::NAN; 8] },
        }
    });
    *sample.user_header_mut() = *header;
    sample.send().map_err(ipc::err("sending the headings"))?;
    Ok(())
}

/// Publishes when each robot's command of the tick `header` came, us after the tick's start
/// (NaN: none came), for `swarm top`; never blocks.
pub(super) fn publish_arrivals(ports: &WorldPorts, header: &StateHeader, arrived: &[f32]) -> Result<(), IpcError> {
    let sample = ports.arrivals.loan_slice_uninit(arrived.len().max(1)).map_err(ipc::err("loaning an arrivals sample"))?;
    let mut sample = sample.write_from_fn(|r| arrived.get(r).copied().unwrap_or(f32::NAN));
    *sample.user_header_mut() = *header;
    sample.send().map_err(ipc::err("sending the arrivals"))?;
    Ok(())
}

/// Publishes the states of `worlds` for the robots (after their copy for the recorder) and
/// wakes them.
pub(super) fn publish(
    ports: &WorldPorts,
    fan: &FanOut,
    header: StateHeader,
    states: &[ArenaState],
    worlds: &[Box<dyn World>],
) -> Result<(), IpcError> {
    let n = states.iter().map(|s| s.leaders.len() + s.followers.len()).sum::<usize>().max(1);
    // the recorder's copy first: a recorder that has a tick's headings has its frame
    for_recorder(publish_frame(ports, header, states, worlds, n));
    let mut sample = ports.state.loan_slice_uninit(n).map_err(ipc::err("loaning a state sample"))?;
    *sample.user_header_mut() = header;
    let mut poses = states.iter().flat_map(poses_of);
    let sample = sample.write_from_fn(|_| poses.next().unwrap_or_default());
    sample.send().map_err(ipc::err("sending the state"))?;
    fan.run(|| ports.state_ev.notify()).map_err(ipc::err("notifying the robots"))?;
    Ok(())
}
