//! The recorder's iceoryx2 ports: opening the subscriptions and taking out of shared memory
//! everything waiting in them, into a [`Wake`] (what the draining thread hands over).

use crate::error::RecorderError;
use crate::record::{wall_ns, Metrics, State};
use iceoryx2::prelude::*;
use runtime::msg::{Command, LeaderHeading, LearnerProgress, StateHeader, SupervisorEvent, MAX_ARENAS};
use runtime::transport::{
    self as ipc, EventSubscriber, FramesSubscriber, HeadingsSubscriber, IpcError, MetricsSubscriber, ProgressSubscriber, ServiceNames, Svc,
};
use std::time::Duration;

/// The recorder's ports: subscribers only, to services the world (and the learner and the
/// supervisor) publish for it and that it polls; nothing of the tick's own exchange, so the
/// world never waits for it and its wake-ups do not follow the ticks.
pub struct Ports {
    /// A copy of every state.
    pub frames: FramesSubscriber,
    /// The leaders' accepted commands of every tick.
    pub headings: HeadingsSubscriber,
    /// The world's metrics of every state.
    pub metrics: MetricsSubscriber,
    /// The learner's progress (training runs).
    pub progress: Option<ProgressSubscriber>,
    /// The supervisor's events (when a supervisor started the run).
    pub events: Option<EventSubscriber>,
    /// The frames service, to see whether the world is still there.
    frames_service: ipc::FramesService,
}

impl Ports {
    /// True while the world's frames publisher exists.
    pub fn world_alive(&self) -> bool {
        self.frames_service.dynamic_config().number_of_publishers() > 0
    }

    /// Takes every sample waiting in shared memory into `out`, copied: the headings first (the
    /// world publishes a tick's headings after its frame, so the frame of every heading taken
    /// is taken too), then the frames, the metrics (published before their state, so a frame's
    /// metrics are taken too), the learner's progress and the supervisor's events. States and
    /// metrics carry the time they were taken. Returns true when a progress taken says training
    /// is complete.
    pub(crate) fn take_waiting(&self, out: &mut Wake) -> Result<bool, RecorderError> {
        let failed = |what| move |source| RecorderError::Receive { what, source };
        while let Some(sample) = self.headings.receive().map_err(failed("the headings"))? {
            let cmds = commands_of(sample.user_header(), sample.payload());
            out.bytes += cmds.len() * std::mem::size_of::<Command>();
            out.commands.extend(cmds);
        }
        while let Some(sample) = self.frames.receive().map_err(failed("the frames"))? {
            out.bytes += std::mem::size_of::<State>() + std::mem::size_of_val(sample.payload());
            out.states.push(State { header: *sample.user_header(), poses: sample.payload().to_vec(), received_ns: wall_ns() });
        }
        while let Some(sample) = self.metrics.receive().map_err(failed("the metrics"))? {
            out.metrics.push(Metrics { header: *sample.user_header(), arenas: sample.payload().to_vec(), received_ns: wall_ns() });
        }
        let mut learner_done = false;
        if let Some(sub) = &self.progress {
            while let Some(sample) = sub.receive().map_err(failed("the learner's progress"))? {
                learner_done |= sample.payload().done != 0;
                out.progress.push((*sample.payload(), wall_ns()));
            }
        }
        if let Some(sub) = &self.events {
            while let Some(sample) = sub.receive().map_err(failed("supervisor events"))? {
                out.events.push(*sample.payload());
            }
        }
        Ok(learner_done)
    }
}

/// What the draining thread takes out of shared memory and hands over: the states, leader commands, metrics, learner progress
/// (with the time it was taken) and supervisor events of one or more passes over shared memory.
#[derive(Default)]
pub(crate) struct Wake {
    pub(crate) states: Vec<State>,
    pub(crate) commands: Vec<Command>,
    pub(crate) metrics: Vec<Metrics>,
    pub(crate) progress: Vec<(LearnerProgress, i64)>,
    pub(crate) events: Vec<SupervisorEvent>,
    /// The size of the states and commands.
    pub(crate) bytes: usize,
}

impl Wake {
    pub(crate) fn is_empty(&self) -> bool {
        self.states.is_empty() && self.commands.is_empty() && self.metrics.is_empty() && self.progress.is_empty() && self.events.is_empty()
    }
}

/// Opens the world's `frames`, `headings` and `metrics` services (waiting up to `timeout` for
/// the world to create them), in a training run the learner's `progress` (waiting as long), and
/// the supervisor's `events` when there is one.
pub fn open_ports(node: &Node<Svc>, names: &ServiceNames, training: bool, timeout: Duration) -> Result<Ports, IpcError> {
    let (frames, frames_service) = ipc::frames_subscriber(node, names, timeout)?;
    let headings = ipc::headings_subscriber(node, names, timeout)?;
    let metrics = ipc::metrics_subscriber(node, names, timeout)?;
    let progress = if training { Some(ipc::progress_subscriber_wait(node, names, timeout)?) } else { None };
    // the supervisor creates its events before it starts any process: there or never
    let events = ipc::event_subscriber(node, names, Duration::ZERO).ok();
    Ok(Ports { frames, headings, metrics, progress, events, frames_service })
}

/// The leaders' commands of one headings sample, as the commands they were: one per leader
/// with an entry, its arenas filled in. A leader whose command missed the tick (no heading and
/// no value) has none; entries of an arena beyond [`MAX_ARENAS`] are ignored.
pub fn commands_of(h: &StateHeader, headings: &[LeaderHeading]) -> Vec<Command> {
    let mut out: Vec<Command> = vec![];
    for l in headings {
        if l.heading < 0 && l.values.iter().all(|v| !v.is_finite()) {
            continue;
        }
        let a = l.arena as usize;
        if a >= MAX_ARENAS {
            continue;
        }
        let k = match out.iter().position(|c| c.header.robot == l.robot) {
            Some(k) => k,
            None => {
                out.push(Command::new(l.robot, h.tick, h.arenas));
                out.len() - 1
            }
        };
        out[k].heading[a] = l.heading;
        out[k].values[a] = l.values;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heading(robot: u32, arena: u32, heading: i32, value: f32) -> LeaderHeading {
        LeaderHeading { robot, arena, heading, values: [value; 8], ..Default::default() }
    }

    #[test]
    fn headings_become_one_command_per_leader() {
        let h = StateHeader { tick: 7, arenas: 2, ..Default::default() };
        let cmds =
            commands_of(&h, &[heading(0, 0, 3, 1.0), heading(1, 0, -1, f32::NAN), heading(0, 1, 5, 2.0), heading(1, 1, 2, f32::NAN)]);
        assert_eq!(cmds.len(), 2);
        let (c0, c1) = (&cmds[0], &cmds[1]);
        assert_eq!((c0.header.robot, c0.header.tick, c0.header.arenas), (0, 7, 2));
        assert_eq!((c0.heading[0], c0.heading[1], c0.values[1][0]), (3, 5, 2.0));
        // leader 1 missed the tick in arena 0: that arena keeps Command::new's
        assert_eq!((c1.header.robot, c1.heading[0], c1.heading[1]), (1, -1, 2));
        // an arena out of range is ignored
        assert!(commands_of(&h, &[heading(0, MAX_ARENAS as u32, 1, 1.0)]).is_empty());
    }

    #[test]
    fn an_empty_wake_is_empty() {
        assert!(Wake::default().is_empty());
        let event = SupervisorEvent::new(runtime::msg::EVENT_INFO, "world", 0, 1, "started", "");
        assert!(!Wake { events: vec![event], ..Wake::default() }.is_empty());
    }
}
