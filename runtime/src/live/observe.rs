//! An observer of a running swarm: its own node in the run's namespace and subscriptions to
//! services that overflow rather than wait (`frames` for the states, `cmd/<id>`, `metrics`,
//! `transitions_tap`, `weights`, `events`), each message as a JSON value. An observer that
//! falls behind, or is stopped, loses messages; the run never waits for it.

use super::RunInfo;
use crate::msg::{
    ArenaCommand, ArenaMetrics, CommandHeader, FramePose, MetricsHeader, StateHeader, SupervisorEvent, TransitionHeader, TransitionRecord,
    Weights,
};
use crate::transport::{self as ipc, IpcError, Namespace, ServiceNames, Svc};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde_json::{json, Value};
use std::time::Duration;

/// A service an observer can follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    /// Every state the world publishes (read from its copy for observers, `frames`).
    State,
    /// Robot `id`'s commands.
    Cmd(usize),
    /// The world's metrics of every state.
    Metrics,
    /// The leaders' transitions, as the learner received them.
    Transitions,
    /// The learner's weights (their header; not the parameters).
    Weights,
    /// The supervisor's events.
    Events,
}

impl std::str::FromStr for Service {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "state" => Self::State,
            "metrics" => Self::Metrics,
            "transitions" => Self::Transitions,
            "weights" => Self::Weights,
            "events" => Self::Events,
            _ => match s.strip_prefix("cmd/").map(str::parse::<usize>) {
                Some(Ok(id)) => Self::Cmd(id),
                _ => return Err(format!("unknown service `{s}`: expected state, cmd/ID, metrics, transitions, weights or events")),
            },
        })
    }
}

enum Sub {
    Poses(Subscriber<Svc, [FramePose], StateHeader>),
    Cmd(Subscriber<Svc, [ArenaCommand], CommandHeader>),
    Metrics(Subscriber<Svc, [ArenaMetrics], MetricsHeader>),
    Transitions(Subscriber<Svc, [TransitionRecord], TransitionHeader>),
    Weights(Subscriber<Svc, Weights, ()>),
    Events(Subscriber<Svc, SupervisorEvent, ()>),
}

/// A subscription of an observer to one service of a run.
pub struct Observer {
    sub: Sub,
    node: Node<Svc>,
}

fn slice<P, H>(node: &Node<Svc>, names: &ServiceNames, leaf: &str, timeout: Duration) -> Result<Subscriber<Svc, [P], H>, IpcError>
where
    P: std::fmt::Debug + ZeroCopySend + 'static,
    H: std::fmt::Debug + ZeroCopySend + 'static,
{
    let name = names.name(leaf)?;
    let svc = ipc::retry(node, timeout, &format!("cannot open the {leaf} service"), || {
        node.service_builder(&name).publish_subscribe::<[P]>().user_header::<H>().open()
    })?;
    svc.subscriber_builder().create().map_err(ipc::err(format!("cannot subscribe to {leaf}")))
}

fn single<P>(node: &Node<Svc>, names: &ServiceNames, leaf: &str, timeout: Duration) -> Result<Subscriber<Svc, P, ()>, IpcError>
where
    P: std::fmt::Debug + ZeroCopySend + 'static,
{
    let name = names.name(leaf)?;
    let svc = ipc::retry(node, timeout, &format!("cannot open the {leaf} service"), || {
        node.service_builder(&name).publish_subscribe::<P>().open()
    })?;
    svc.subscriber_builder().create().map_err(ipc::err(format!("cannot subscribe to {leaf}")))
}

fn poses(p: &[FramePose]) -> Vec<[f64; 2]> {
    p.iter().map(|q| [q.x, q.y]).collect()
}

impl Observer {
    /// Subscribes to `service` of the run `info`, waiting up to `timeout` for it to exist.
    pub fn open(info: &RunInfo, service: Service, timeout: Duration) -> Result<Self, IpcError> {
        let ns = Namespace::new(&info.namespace)?;
        let node = ns.node(&format!("observer{}", std::process::id()))?;
        let names = ServiceNames::new(info.prefix.clone());
        let sub = match service {
            Service::State => Sub::Poses(slice(&node, &names, "frames", timeout)?),
            Service::Cmd(id) => Sub::Cmd(slice(&node, &names, &format!("cmd/{id}"), timeout)?),
            Service::Metrics => Sub::Metrics(slice(&node, &names, "metrics", timeout)?),
            Service::Transitions => Sub::Transitions(slice(&node, &names, "transitions_tap", timeout)?),
            Service::Weights => Sub::Weights(single(&node, &names, "weights", timeout)?),
            Service::Events => Sub::Events(single(&node, &names, "events", timeout)?),
        };
        Ok(Self { sub, node })
    }

    /// The observer's node (for its waits).
    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// Every message waiting, in order, each as JSON.
    pub fn drain(&self) -> Result<Vec<Value>, IpcError> {
        let mut out = vec![];
        let e = |what: &str| ipc::err(format!("receiving {what}"));
        match &self.sub {
            Sub::Poses(s) => {
                while let Some(m) = s.receive().map_err(e("the state"))? {
                    out.push(state_json(m.user_header(), m.payload()));
                }
            }
            Sub::Cmd(s) => {
                while let Some(m) = s.receive().map_err(e("commands"))? {
                    let h = m.user_header();
                    let arenas: Vec<Value> =
                        m.payload().iter().map(|c| json!({"heading": c.heading, "velocity": c.velocity, "values": c.values})).collect();
                    out.push(json!({"robot": h.robot, "tick": h.tick, "version": h.version, "arenas": arenas}));
                }
            }
            Sub::Metrics(s) => {
                while let Some(m) = s.receive().map_err(e("metrics"))? {
                    let h = m.user_header();
                    let arenas: Vec<Value> = m.payload().iter().map(|a| json!({"j": a.j, "chi": a.chi, "reward": a.reward})).collect();
                    out.push(json!({
                        "tick": h.state.tick, "round": h.state.round, "episode_tick": h.state.episode_tick, "flags": h.state.flags,
                        "prev_latency_us": h.prev_latency_us, "prev_total_us": h.prev_total_us, "deadline_misses": h.deadline_misses,
                        "rejected_commands": h.rejected_commands, "stale_commands": h.stale_commands, "arenas": arenas
                    }));
                }
            }
            Sub::Transitions(s) => {
                while let Some(m) = s.receive().map_err(e("transitions"))? {
                    let h = m.user_header();
                    for r in m.payload() {
                        let n = (r.input_len as usize).min(r.input.len());
                        out.push(json!({
                            "leader": h.leader, "resend": h.resend != 0, "episode": r.episode, "arena": r.arena, "tick": r.tick,
                            "action": r.action, "reward": r.reward, "input": &r.input[..n]
                        }));
                    }
                }
            }
            Sub::Weights(s) => {
                while let Some(m) = s.receive().map_err(e("weights"))? {
                    let w = m.payload();
                    out.push(json!({
                        "weights_version": w.weights_version, "network": w.network, "inputs": w.inputs, "hidden": w.hidden,
                        "embed": w.embed, "params": w.len, "checkpointed": w.checkpointed, "incarnation": w.incarnation
                    }));
                }
            }
            Sub::Events(s) => {
                while let Some(m) = s.receive().map_err(e("events"))? {
                    let v = m.payload();
                    out.push(json!({"level": v.level, "role": v.role(), "id": v.id, "pid": v.pid, "kind": v.kind(), "text": v.text(), "wall_ns": v.wall_ns}));
                }
            }
        }
        Ok(out)
    }

    /// Sleeps `d` (less on a signal); false once the process was asked to stop.
    pub fn pause(&self, d: Duration) -> bool {
        ipc::pause(&self.node, d)
    }
}

/// A state as JSON: its header, and per arena the leaders' and followers' positions and, where
/// the robots have them (GRITSbots), their headings (as in the trace).
pub fn state_json(h: &StateHeader, p: &[FramePose]) -> Value {
    let (nl, nf) = (h.leaders as usize, h.followers as usize);
    let per = nl + nf;
    let arenas: Vec<Value> = (0..h.arenas as usize)
        .filter(|a| (a + 1) * per <= p.len())
        .map(|a| {
            let arena = &p[a * per..(a + 1) * per];
            let mut v = json!({"arena": a, "leaders": poses(&arena[..nl]), "followers": poses(&arena[nl..])});
            if arena.iter().any(|q| q.theta.is_finite()) {
                v["headings"] = json!(arena.iter().map(|q| q.theta).collect::<Vec<f64>>());
            }
            v
        })
        .collect();
    json!({"tick": h.tick, "round": h.round, "episode_tick": h.episode_tick, "flags": h.flags, "arenas": arenas})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn services_are_named_as_on_the_command_line() {
        assert_eq!("state".parse::<Service>(), Ok(Service::State));
        assert_eq!("cmd/17".parse::<Service>(), Ok(Service::Cmd(17)));
        assert!("cmd/x".parse::<Service>().unwrap_err().contains("unknown service `cmd/x`"));
        assert!("frames".parse::<Service>().is_err());
    }

    #[test]
    fn a_state_is_its_arenas_leaders_first() {
        let h = StateHeader { tick: 9, arenas: 2, leaders: 1, followers: 2, ..Default::default() };
        let mut p: Vec<FramePose> = (0..6).map(|i| FramePose { x: i as f64, y: -(i as f64), theta: f64::NAN }).collect();
        let v = state_json(&h, &p);
        assert_eq!(v["tick"], 9);
        assert_eq!(v["arenas"][1]["leaders"], json!([[3.0, -3.0]]));
        assert_eq!(v["arenas"][1]["followers"], json!([[4.0, -4.0], [5.0, -5.0]]));
        assert!(v["arenas"][1].get("headings").is_none(), "points have none");
        // GRITSbots: every robot's heading, leaders first
        for (k, q) in p.iter_mut().enumerate() {
            q.theta = 0.5 * k as f64;
        }
        assert_eq!(state_json(&h, &p)["arenas"][1]["headings"], json!([1.5, 2.0, 2.5]));
    }
}
