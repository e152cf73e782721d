//! The visual frames: each state of a traced episode becomes a row of the leaders' and the
//! followers' discs, of the delta-disk graph and (robots with a heading) of which way each
//! faces, and each leader's command of a drawn tick a row of its candidate headings.

use super::{Recorder, State};
use crate::columns::{Arrow, At};
use crate::entities::{delta_circle, edge_radius, graph_edges, pt, value_colour, FOLLOWER, LEADER, NO_VALUE};
use crate::rr;
use agents::model;
use runtime::msg::{Command, FramePose, StateHeader, FLAG_EPISODE_END, FLAG_STOP, HELLO_TICK, MAX_ARENAS, MSG_VERSION};

/// Frames of recent ticks kept for the commands that arrive after their state (every command
/// of a hand-over is recorded after its states).
const RECENT_FRAMES: usize = 4096;

/// Commands kept per leader for states not yet seen.
const PENDING_PER_LEADER: usize = 4;

/// A drawn frame, kept for the commands of its tick.
#[derive(Debug, Clone)]
pub(super) struct Frame {
    tick: u64,
    step: u64,
    wall_ns: i64,
    /// Per arena: the episode and the leaders' positions, when drawn.
    leaders: Vec<Option<(u64, Vec<[f64; 2]>)>>,
    /// Per leader: its command was drawn.
    got: Vec<bool>,
}

impl Frame {
    /// Heading sets this frame still lacks.
    pub(super) fn missing(&self) -> u64 {
        let drawn = self.leaders.iter().filter(|l| l.is_some()).count() as u64;
        self.got.iter().filter(|g| !**g).count() as u64 * drawn
    }
}

/// The arrows of one leader's candidate headings in one arena, from `origin`, `len` long.
/// With values (some finite): the headings with a value, coloured from the lowest to the
/// highest ([`value_colour`]), labelled with the value. Without (a policy that gives none:
/// drive, random, plan): all eight in grey, the chosen one in the leaders' colour. The chosen
/// one is thick.
pub(crate) fn heading_arrows(values: &[f32; 8], chosen: i32, origin: [f32; 2], len: f64) -> Vec<Arrow> {
    let (lo, hi) = values.iter().filter(|v| v.is_finite()).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let valued = lo <= hi;
    (0..8)
        .filter(|&k| !valued || values[k].is_finite())
        .map(|k| {
            let d = model::heading_dir(k);
            let is_chosen = chosen == k as i32;
            let v = values[k];
            Arrow {
                origin,
                vector: pt([d[0] * len, d[1] * len]),
                colour: match (valued, is_chosen) {
                    (true, _) => value_colour(if hi > lo { (v - lo) / (hi - lo) } else { 0.5 }),
                    (false, true) => LEADER,
                    (false, false) => NO_VALUE,
                },
                radius: if is_chosen { 0.011 } else { 0.005 },
                label: if valued { format!("{k}: {v:.4}") } else { format!("{k}") },
            }
        })
        .collect()
}

/// Which way each robot of one arena's `poses` (its `leaders` first) faces: an arrow from where
/// it is, 1.5 `radius` long, in its role's colour; robots without a heading get none.
pub(crate) fn body_arrows(poses: &[FramePose], leaders: usize, radius: f64) -> Vec<Arrow> {
    poses
        .iter()
        .enumerate()
        .filter(|(_, q)| q.theta.is_finite())
        .map(|(k, q)| {
            let len = 1.5 * radius;
            Arrow {
                origin: pt([q.x, q.y]),
                vector: pt([len * q.theta.cos(), len * q.theta.sin()]),
                colour: if k < leaders { LEADER } else { FOLLOWER },
                radius: 0.004,
                label: String::new(),
            }
        })
        .collect()
}

impl Recorder {
    /// Records a batch of states handed over at once, oldest first: the visual frames of every
    /// state of a traced episode; when `behind`, only of the newest and of episode ends (the
    /// others are counted as skipped). Counts the states lost before each, logs the drop
    /// counters when they changed, then records the commands that came before their state.
    /// Returns true when the batch holds a stop state.
    pub fn on_states(&mut self, batch: &[State], behind: bool) -> rr::RecordingStreamResult<bool> {
        let mut stop = false;
        let newest = batch.len().saturating_sub(1);
        let mut wall = 0;
        for (i, s) in batch.iter().enumerate() {
            wall = s.received_ns;
            self.stats.states += 1;
            if !self.valid(s) {
                self.stats.bad_messages += 1;
                continue;
            }
            if s.header.flags & FLAG_STOP != 0 {
                self.on_stop(&s.header, wall)?;
                stop = true;
                continue;
            }
            self.count_lost(&s.header);
            if s.header.flags & FLAG_EPISODE_END == 0 {
                self.newest_commanded = Some(s.header.tick);
            } else {
                self.episode_ended = true;
            }
            self.record_frame(s, wall, !behind || i == newest || s.header.flags & FLAG_EPISODE_END != 0)?;
            self.buffered_one();
        }
        if self.stats.frames_skipped != self.logged_skipped || self.stats.states_lost != self.logged_lost {
            self.log_drop_counts(wall)?;
        }
        for c in std::mem::take(&mut self.pending) {
            self.on_command(&c)?;
        }
        Ok(stop)
    }

    /// Counts the states missing between the last one seen and `h`.
    fn count_lost(&mut self, h: &StateHeader) {
        self.stats.states_lost += self.missed_since(self.last_seen, h);
        self.last_seen = Some((h.round, h.episode_tick));
    }

    /// Checks a state's version and layout against the scenario.
    fn valid(&self, s: &State) -> bool {
        let h = &s.header;
        h.version == MSG_VERSION
            && h.arenas as usize == self.arenas
            && h.leaders as usize == self.p.leaders
            && h.followers as usize == self.p.followers
            && s.poses.len() >= self.arenas * (self.p.leaders + self.p.followers)
    }

    /// The leaders' and the followers' positions in arena `a` of `s`.
    fn arena_positions(&self, s: &State, a: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let (nl, nf) = (self.p.leaders, self.p.followers);
        let arena = &s.poses[a * (nl + nf)..(a + 1) * (nl + nf)];
        let leaders = arena[..nl].iter().map(|q| [q.x, q.y]).collect();
        let followers = arena[nl..].iter().map(|q| [q.x, q.y]).collect();
        (leaders, followers)
    }

    /// Buffers the frame of `s` in every arena with a traced episode (when `draw`; otherwise
    /// counts them as skipped) and keeps it for the leaders' commands of its tick.
    fn record_frame(&mut self, s: &State, wall_ns: i64, draw: bool) -> rr::RecordingStreamResult<()> {
        let h = &s.header;
        let step = self.step(h.round, h.episode_tick);
        let mut frame = Frame { tick: h.tick, step, wall_ns, leaders: vec![None; self.arenas], got: vec![false; self.p.leaders] };
        for a in 0..self.arenas {
            if !self.traced(h.round, a) {
                continue;
            }
            if self.p.goal_conditioned() && h.episode_tick == 0 && h.flags & FLAG_EPISODE_END == 0 {
                // where this episode herds to, from its start on
                let at = At { tick: h.tick, step, episode: self.episode(h.round, a), wall_ns };
                self.set_times(at);
                crate::entities::log_goal(&self.rec, &self.scenario.episode_world(h.round, a), a, false)?;
            }
            if !draw {
                self.stats.frames_skipped += 1;
                continue;
            }
            let at = At { tick: h.tick, step, episode: self.episode(h.round, a), wall_ns };
            let (leaders, followers) = self.arena_positions(s, a);
            let edges = graph_edges(&leaders, &followers, self.p.delta);
            let cols = &mut self.columns[a];
            cols.leaders.push(at, leaders.iter().copied().map(pt));
            cols.followers.push(at, followers.iter().copied().map(pt));
            cols.graph.push(at, edges.iter().map(|&(j, i)| ([pt(followers[j]), pt(leaders[i])], edge_radius(followers[j], leaders[i]))));
            let delta = self.p.delta;
            cols.delta.push(at, leaders.iter().map(|&l| (delta_circle(l, delta), 0.003)));
            let (nl, n) = (self.p.leaders, self.p.leaders + self.p.followers);
            let bodies = body_arrows(&s.poses[a * n..(a + 1) * n], nl, self.p.robot_radius);
            if !bodies.is_empty() {
                cols.bodies.push(at, bodies);
            }
            self.stats.frames += 1;
            // the episode end expects no command: its tick belongs to the next round's start
            if h.flags & FLAG_EPISODE_END == 0 {
                frame.leaders[a] = Some((at.episode, leaders));
            }
        }
        if frame.leaders.iter().any(Option::is_some) {
            self.keep_frame(frame);
        }
        Ok(())
    }

    /// Keeps `frame` (in place of an earlier one of its tick) for the commands of its tick; a
    /// frame pushed out of [`RECENT_FRAMES`] counts the heading sets it never got as missing.
    fn keep_frame(&mut self, frame: Frame) {
        self.recent.retain(|f| f.tick != frame.tick);
        self.recent.push_back(frame);
        while self.recent.len() > RECENT_FRAMES {
            if let Some(old) = self.recent.pop_front() {
                self.stats.heading_sets_missing += old.missing();
            }
        }
    }

    /// Records a leader's candidate headings for the frame of the command's tick, coloured by
    /// the values its policy gave them (see `heading_arrows`). A command that comes before the
    /// state of its tick is kept for the next batch of states. Followers' commands, greetings,
    /// a leader's second command of a tick and commands of ticks whose frame was not drawn are
    /// ignored.
    pub fn on_command(&mut self, c: &Command) -> rr::RecordingStreamResult<()> {
        if c.header.tick == HELLO_TICK || c.header.robot as usize >= self.p.leaders {
            return Ok(());
        }
        if c.header.version != MSG_VERSION || (c.header.arenas as usize) < self.arenas || self.arenas > MAX_ARENAS {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        let found = self.recent.binary_search_by_key(&c.header.tick, |f| f.tick).ok();
        let Some(frame) = found.and_then(|k| self.recent.get_mut(k)) else {
            // a command can overtake the state it answers (it arrived while the states were
            // being drained): keep it for the next batch; one whose frame was not drawn is dropped
            if self.newest_commanded.is_none_or(|t| c.header.tick > t) && self.pending.len() < PENDING_PER_LEADER * self.p.leaders {
                self.pending.push(*c);
            }
            return Ok(());
        };
        let id = c.header.robot as usize;
        if std::mem::replace(&mut frame.got[id], true) {
            return Ok(()); // a second command of this leader for this tick
        }
        let len = self.p.leader_speed * self.p.dt;
        for (a, drawn) in frame.leaders.iter().enumerate() {
            let Some((episode, leaders)) = drawn else { continue };
            let arrows = heading_arrows(&c.values[a], c.heading[a], pt(leaders[id]), len);
            if !arrows.is_empty() {
                self.columns[a].headings[id]
                    .push(At { tick: c.header.tick, step: frame.step, episode: *episode, wall_ns: frame.wall_ns }, arrows);
                self.stats.heading_sets += 1;
            }
        }
        Ok(())
    }

    /// Records the stop: a line in the log one step after the last state seen.
    fn on_stop(&mut self, h: &StateHeader, wall_ns: i64) -> rr::RecordingStreamResult<()> {
        self.stats.stopped = true;
        // the stop header carries no round: it follows the last episode seen
        let (round, step) = self.last_seen.map_or((0, 0), |(r, t)| (r, self.step(r, t) + 1));
        let at = At { tick: h.tick, step, episode: self.episode(round, self.arenas - 1), wall_ns };
        self.text(at, rr::TextLogLevel::INFO, format!("the world stops at tick {}", h.tick))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::testing::*;
    use runtime::msg::FLAG_EPISODE_START;

    #[test]
    fn behind_it_logs_every_metric_but_draws_the_newest_and_the_episode_end() {
        let s = scenario(1, 2);
        let mut r = recorder(&s, 1);
        r.on_states(&[state(&s, 0, 0, 0, FLAG_EPISODE_START)], true).unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (1, 0));
        // three pending: 1 and 2 skipped, 3 (the newest) drawn
        r.on_states(&[state(&s, 1, 0, 1, 0), state(&s, 2, 0, 2, 0), state(&s, 3, 0, 3, 0)], true).unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (2, 2));
        // the episode end and the next start arrive together: both drawn
        r.on_states(&[state(&s, 4, 0, 4, 0), state(&s, 5, 0, 5, FLAG_EPISODE_END), state(&s, 5, 1, 0, FLAG_EPISODE_START)], true).unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (4, 3));
        assert_eq!(r.stats().states_lost, 0);
        // a gap: ticks 1..3 of round 1 never arrived
        r.on_states(&[state(&s, 9, 1, 4, 0)], true).unwrap();
        assert_eq!(r.stats().states_lost, 3);
        // not behind: every frame is drawn
        r.on_states(&[state(&s, 10, 1, 5, FLAG_EPISODE_END), state(&s, 10, 2, 0, FLAG_EPISODE_START), state(&s, 11, 2, 1, 0)], false)
            .unwrap();
        assert_eq!((r.stats().frames, r.stats().frames_skipped), (8, 3));
        let stop = r.on_states(&[state(&s, 12, 0, 0, FLAG_STOP)], false).unwrap();
        assert!(stop);
        assert_eq!(r.finish().states, 12);
    }

    #[test]
    fn commands_draw_headings_even_when_they_overtake_their_state() {
        let s = scenario(1, 1);
        let mut r = recorder(&s, 1);
        r.on_states(&[state(&s, 0, 0, 0, FLAG_EPISODE_START)], false).unwrap();
        let mut c = Command::new(0, 0, 1);
        c.values[0] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, f32::NAN];
        c.heading[0] = 6;
        r.on_command(&c).unwrap();
        assert_eq!(r.stats().heading_sets, 1);
        // the command of tick 1 before its state
        c.header.tick = 1;
        r.on_command(&c).unwrap();
        assert_eq!(r.stats().heading_sets, 1);
        r.on_states(&[state(&s, 1, 0, 1, 0)], false).unwrap();
        assert_eq!(r.stats().heading_sets, 2);
        // followers and greetings are not drawn
        r.on_command(&Command::new(1, 1, 1)).unwrap();
        r.on_command(&Command::new(0, HELLO_TICK, 0)).unwrap();
        assert_eq!(r.stats().heading_sets, 2);
        assert_eq!(r.stats().bad_messages, 0);
    }

    #[test]
    fn bad_states_and_untraced_episodes_draw_nothing() {
        let s = scenario(2, 3);
        let mut r = recorder(&s, 2);
        let mut bad = state(&s, 0, 0, 0, FLAG_EPISODE_START);
        bad.header.leaders += 1;
        // round 0: episode 0 traced, episode 1 (arena 1) not
        r.on_states(&[bad, state(&s, 0, 0, 0, FLAG_EPISODE_START)], false).unwrap();
        let st = r.stats();
        // one frame: arena 0's
        assert_eq!((st.states, st.bad_messages, st.frames), (2, 1, 1));
        assert_eq!(r.recent.len(), 1);
        assert!(r.recent[0].leaders[0].is_some() && r.recent[0].leaders[1].is_none());
    }

    #[test]
    fn valued_headings_are_coloured_from_the_lowest_to_the_highest() {
        let values = [0.0, 1.0, 2.0, 3.0, 4.0, f32::NAN, f32::NAN, f32::NAN];
        let arrows = heading_arrows(&values, 4, [1.0, 2.0], 0.5);
        assert_eq!(arrows.len(), 5, "only the headings with a value");
        assert_eq!(arrows[0].colour, value_colour(0.0));
        assert_eq!(arrows[2].colour, value_colour(0.5));
        assert_eq!(arrows[4].colour, value_colour(1.0));
        assert_eq!((arrows[4].radius, arrows[3].radius), (0.011, 0.005));
        assert_eq!((arrows[1].label.as_str(), arrows[1].origin), ("1: 1.0000", [1.0, 2.0]));
        let d = model::heading_dir(2);
        assert_eq!(arrows[2].vector, pt([d[0] * 0.5, d[1] * 0.5]));
        // equal values: all in the middle colour
        let flat = heading_arrows(&[2.0; 8], 0, [0.0, 0.0], 0.5);
        assert!(flat.iter().all(|a| a.colour == value_colour(0.5)));
    }

    #[test]
    fn a_robot_with_a_heading_gets_an_arrow_the_way_it_faces_and_one_without_none() {
        let poses = [
            FramePose { x: 1.0, y: 0.5, theta: std::f64::consts::FRAC_PI_2 },
            FramePose { x: 2.0, y: 1.0, theta: f64::NAN },
            FramePose { x: 0.5, y: 0.25, theta: std::f64::consts::PI },
        ];
        let arrows = body_arrows(&poses, 1, 0.1);
        assert_eq!(arrows.len(), 2, "the robot without a heading has no arrow");
        assert_eq!((arrows[0].origin, arrows[0].colour), (pt([1.0, 0.5]), LEADER));
        assert!((arrows[0].vector[0]).abs() < 1e-6 && (arrows[0].vector[1] - 0.15).abs() < 1e-6, "{:?}", arrows[0].vector);
        assert_eq!((arrows[1].origin, arrows[1].colour), (pt([0.5, 0.25]), FOLLOWER));
        assert!((arrows[1].vector[0] + 0.15).abs() < 1e-6 && arrows[1].vector[1].abs() < 1e-6, "{:?}", arrows[1].vector);
        assert!(body_arrows(&[FramePose::default(); 3], 1, 0.1).is_empty(), "points and discs: none");
    }

    #[test]
    fn headings_without_values_show_the_eight_and_the_choice() {
        let arrows = heading_arrows(&[f32::NAN; 8], 3, [0.0, 0.0], 0.5);
        assert_eq!(arrows.len(), 8);
        let colours: Vec<[u8; 3]> = arrows.iter().map(|a| a.colour).collect();
        assert_eq!(colours, [NO_VALUE, NO_VALUE, NO_VALUE, LEADER, NO_VALUE, NO_VALUE, NO_VALUE, NO_VALUE]);
        assert_eq!((arrows[3].label.as_str(), arrows[3].radius, arrows[0].radius), ("3", 0.011, 0.005));
    }
}
