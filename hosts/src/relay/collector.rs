//! The batch collector of a robot host's relay: the local robots' commands of a tick into one
//! batch, sent when every local robot answered the tick or its deadline passed; greetings and
//! late commands between ticks in batches of their own; never a batch larger than the
//! transport's message. The clock is the caller's (`now`), so that the rules are tested without
//! waiting.

use super::RelayStats;
use crate::wire::{self, Batch};
use runtime::msg::{ArenaCommand, CommandHeader, HELLO_TICK};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A tick's state as it came to a robot host.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TickStart {
    /// The how-manieth state this host received: a new one is a new tick whatever its number.
    pub seq: u64,
    pub tick: u64,
    /// Not an episode's end or the stop: the robots answer it.
    pub answered: bool,
    pub at: Instant,
}

/// Where the commands come from: one queue per local robot.
pub(crate) trait Commands {
    /// The local robots, in the order of their queues.
    fn ids(&self) -> Vec<usize>;
    /// Every command waiting in queue `k`, in order.
    fn take(&mut self, k: usize, each: &mut dyn FnMut(&CommandHeader, &[ArenaCommand]));
}

/// Where a batch goes.
pub(crate) trait Sink {
    /// Sends one batch.
    fn put(&mut self, bytes: &[u8]) -> Result<(), String>;
}

impl Sink for zenoh::pubsub::Publisher<'_> {
    fn put(&mut self, bytes: &[u8]) -> Result<(), String> {
        use zenoh::Wait;
        zenoh::pubsub::Publisher::put(self, bytes.to_vec()).wait().map_err(|e| e.to_string())
    }
}

/// Collects the local robots' commands into a batch.
pub(crate) struct Collector<C: Commands, S: Sink> {
    cmd: C,
    sink: S,
    /// Queues.
    queues: usize,
    /// Robot id -> its queue.
    slot: Vec<Option<usize>>,
    /// The tick of each queue's last command.
    last: Vec<Option<u64>>,
    /// The most bytes a batch may have.
    limit: usize,
    /// The last state seen (`TickStart::seq`), the tick being collected and its deadline.
    seq: u64,
    tick: Option<u64>,
    until: Option<Instant>,
    batch: Batch,
    /// The last tick answered and the parts its commands went in, kept to be sent again when
    /// the world's host asks (its state came a second time: the batch was lost on the way).
    answered: Option<(u64, Vec<Vec<u8>>)>,
}

impl<C: Commands, S: Sink> Collector<C, S> {
    /// A collector of the queues of `cmd` (robot ids below `robots`) into batches of at most
    /// `limit` bytes for `sink`.
    pub fn new(cmd: C, sink: S, robots: usize, limit: usize) -> Self {
        let ids = cmd.ids();
        let mut slot: Vec<Option<usize>> = vec![None; robots];
        for (k, r) in ids.iter().enumerate() {
            if let Some(s) = slot.get_mut(*r) {
                *s = Some(k);
            }
        }
        Collector {
            cmd,
            sink,
            queues: ids.len(),
            slot,
            last: vec![None; ids.len()],
            limit,
            seq: 0,
            tick: None,
            until: None,
            batch: Batch::new(),
            answered: None,
        }
    }

    /// The deadline of the tick being collected.
    pub fn until(&self) -> Option<Instant> {
        self.until
    }

    /// A state came: what is left of the last tick goes (short), then the commands of this
    /// one are awaited until `deadline` after it came.
    pub fn begin(&mut self, t: TickStart, deadline: Duration, stats: &Mutex<RelayStats>) {
        if t.seq == self.seq {
            return;
        }
        self.seq = t.seq;
        tracing::trace!(
            "relay: tick {} begins (state {}, answered {}, collecting {:?})",
            t.tick,
            t.seq,
            t.answered,
            self.until.map(|_| self.tick)
        );
        if self.until.is_some() {
            self.send(stats, true);
        }
        if !t.answered {
            return;
        }
        self.tick = Some(t.tick);
        self.until = Some(t.at + deadline);
        self.answered = Some((t.tick, vec![]));
    }

    /// The state of `tick` came again: the world's host has not had this host's answer. The
    /// parts of it that went are sent again (the world's host drops a command it already has);
    /// a tick still being collected goes when it is done, as ever.
    pub fn resend(&mut self, tick: u64, stats: &Mutex<RelayStats>) {
        if self.until.is_some() {
            return;
        }
        let Some((t, parts)) = &self.answered else { return };
        if *t != tick || parts.is_empty() {
            return;
        }
        tracing::debug!("relay: the batch of tick {tick} again ({} parts)", parts.len());
        let mut again = 0;
        for p in parts {
            match self.sink.put(p) {
                Ok(()) => again += 1,
                Err(e) => tracing::warn!("relay: cannot send the command batch again: {e}"),
            }
        }
        if let Ok(mut s) = stats.lock() {
            s.resent += again;
        }
    }

    /// Takes what waits in the queues of the robots `ids` (every queue with `all`) into the
    /// batch, noting each robot's last tick.
    pub fn drain(&mut self, all: bool, ids: &[usize], stats: &Mutex<RelayStats>) {
        let ks: Vec<usize> =
            if all { (0..self.queues).collect() } else { ids.iter().filter_map(|&r| self.slot.get(r).copied().flatten()).collect() };
        for k in ks {
            let mut got: Vec<(CommandHeader, Vec<ArenaCommand>)> = vec![];
            self.cmd.take(k, &mut |h, a| got.push((*h, a.to_vec())));
            for (h, a) in got {
                // a batch never grows past one message of the transport: what is there goes first
                let more = wire::batch_bytes(1, a.len()) - wire::batch_bytes(0, 0);
                if !self.batch.is_empty() && self.batch.bytes().len() + more > self.limit {
                    let collecting = self.until.is_some();
                    self.put(stats, collecting, false);
                }
                tracing::trace!("relay: robot {}'s command of tick {} taken", h.robot, h.tick);
                self.batch.push(&h, &a);
                // the greetings carry HELLO_TICK, above every tick
                if h.tick != HELLO_TICK {
                    self.last[k] = Some(h.tick);
                }
            }
        }
    }

    /// Sends the batch when every local robot answered the tick or its deadline passed by
    /// `now`, or when no tick is being collected (greetings, late commands).
    pub fn finish(&mut self, now: Instant, stats: &Mutex<RelayStats>) {
        let all_answered = self.last.iter().all(|&t| t.is_some() && t >= self.tick);
        match self.until {
            Some(_) if all_answered => self.send(stats, false),
            Some(u) if now >= u => self.send(stats, true),
            Some(_) => {}
            None => self.send(stats, false),
        }
    }

    /// Sends the batch, when it holds a command; the tick is then done.
    fn send(&mut self, stats: &Mutex<RelayStats>, short: bool) {
        let for_tick = self.until.take().is_some();
        if for_tick && short {
            if let Ok(mut s) = stats.lock() {
                s.partial_batches += 1;
            }
        }
        self.put(stats, for_tick, for_tick);
    }

    /// Puts the batch, when it holds a command (`for_tick`: commands that answer the tick;
    /// `last`: the tick's last part).
    fn put(&mut self, stats: &Mutex<RelayStats>, for_tick: bool, last: bool) {
        if self.batch.is_empty() {
            return;
        }
        tracing::trace!("relay: batch of {} commands out (for tick {:?}: {for_tick}, last {last})", self.batch.len(), self.tick);
        let sent = self.sink.put(self.batch.bytes());
        if let (true, Ok(()), Some((_, parts))) = (for_tick, &sent, self.answered.as_mut()) {
            parts.push(self.batch.bytes().to_vec());
        }
        if let Ok(mut s) = stats.lock() {
            match sent {
                Ok(()) => {
                    s.batches += 1;
                    s.batch_bytes += self.batch.bytes().len() as u64;
                    s.commands += self.batch.len() as u64;
                    s.tick_batches += u64::from(for_tick && last);
                    s.tick_commands += if for_tick { self.batch.len() as u64 } else { 0 };
                }
                Err(e) => tracing::warn!("relay: cannot send the command batch: {e}"),
            }
        }
        self.batch.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// Queues of commands by robot, filled by the test.
    struct Queues(Vec<(usize, VecDeque<CommandHeader>)>);

    impl Commands for Queues {
        fn ids(&self) -> Vec<usize> {
            self.0.iter().map(|(r, _)| *r).collect()
        }
        fn take(&mut self, k: usize, each: &mut dyn FnMut(&CommandHeader, &[ArenaCommand])) {
            while let Some(h) = self.0[k].1.pop_front() {
                each(&h, &[ArenaCommand::default()]);
            }
        }
    }

    /// The batches sent, each as the (robot, tick) of its commands.
    #[derive(Default)]
    struct Sent(Vec<Vec<(u32, u64)>>);

    impl Sink for &mut Sent {
        fn put(&mut self, bytes: &[u8]) -> Result<(), String> {
            let mut got = vec![];
            wire::decode_batch(bytes, |h, _| got.push((h.robot, h.tick))).map_err(|e| e.to_string())?;
            self.0.push(got);
            Ok(())
        }
    }

    fn tick(seq: u64, tick: u64, at: Instant) -> TickStart {
        TickStart { seq, tick, answered: true, at }
    }

    fn command(robot: u32, tick: u64) -> CommandHeader {
        CommandHeader::new(robot, tick, 1)
    }

    #[test]
    fn a_tick_goes_in_one_batch_once_every_robot_answered_and_a_late_one_at_the_deadline() {
        let t0 = Instant::now();
        let deadline = Duration::from_millis(90);
        let stats = Mutex::new(RelayStats::default());
        let mut sent = Sent::default();
        let mut c = Collector::new(Queues(vec![(3, VecDeque::new()), (4, VecDeque::new())]), &mut sent, 6, usize::MAX);
        // tick 7: robot 3 answers, robot 4 not yet: nothing goes before the deadline
        c.begin(tick(1, 7, t0), deadline, &stats);
        c.cmd.0[0].1.push_back(command(3, 7));
        c.drain(false, &[3], &stats);
        c.finish(t0 + Duration::from_millis(50), &stats);
        assert_eq!(c.until(), Some(t0 + deadline));
        // robot 4 answers: the batch of both goes at once
        c.cmd.0[1].1.push_back(command(4, 7));
        c.drain(false, &[4], &stats);
        c.finish(t0 + Duration::from_millis(60), &stats);
        assert_eq!(c.until(), None);
        // tick 8: only robot 3 answers; at the deadline its command goes alone, short
        let t1 = t0 + Duration::from_millis(100);
        c.begin(tick(2, 8, t1), deadline, &stats);
        c.cmd.0[0].1.push_back(command(3, 8));
        c.drain(false, &[3], &stats);
        c.finish(t1 + deadline - Duration::from_millis(1), &stats);
        c.finish(t1 + deadline, &stats);
        // robot 4's late command goes on its own, not as the tick's
        c.cmd.0[1].1.push_back(command(4, 8));
        c.drain(true, &[], &stats);
        c.finish(t1 + deadline + Duration::from_millis(5), &stats);
        drop(c);
        assert_eq!(sent.0, vec![vec![(3, 7), (4, 7)], vec![(3, 8)], vec![(4, 8)]]);
        let s = stats.lock().unwrap().clone();
        assert_eq!((s.batches, s.tick_batches, s.partial_batches, s.commands, s.tick_commands), (3, 2, 1, 4, 3));
    }

    #[test]
    fn a_new_tick_sends_what_is_left_of_the_last_and_greetings_go_between_ticks() {
        let t0 = Instant::now();
        let stats = Mutex::new(RelayStats::default());
        let mut sent = Sent::default();
        let mut c = Collector::new(Queues(vec![(1, VecDeque::new()), (2, VecDeque::new())]), &mut sent, 3, usize::MAX);
        // greetings before the first state go as they come
        c.cmd.0[0].1.push_back(command(1, HELLO_TICK));
        c.drain(true, &[], &stats);
        c.finish(t0, &stats);
        // tick 1 with one answer, then the next state comes before the deadline
        c.begin(tick(1, 1, t0), Duration::from_secs(10), &stats);
        c.cmd.0[1].1.push_back(command(2, 1));
        c.drain(false, &[2], &stats);
        c.finish(t0, &stats);
        c.begin(tick(2, 2, t0 + Duration::from_millis(5)), Duration::from_secs(10), &stats);
        // the same state seen twice is one tick
        c.begin(tick(2, 2, t0 + Duration::from_millis(5)), Duration::from_secs(10), &stats);
        drop(c);
        assert_eq!(sent.0, vec![vec![(1, HELLO_TICK)], vec![(2, 1)]]);
        assert_eq!(stats.lock().unwrap().partial_batches, 1);
    }

    #[test]
    fn a_state_that_comes_again_sends_its_tick_again_once_it_went() {
        let t0 = Instant::now();
        let stats = Mutex::new(RelayStats::default());
        let mut sent = Sent::default();
        let mut c = Collector::new(Queues(vec![(1, VecDeque::new()), (2, VecDeque::new())]), &mut sent, 3, usize::MAX);
        c.begin(tick(1, 5, t0), Duration::from_secs(10), &stats);
        c.cmd.0[0].1.push_back(command(1, 5));
        c.drain(false, &[1], &stats);
        // asked again while robot 2 has not answered: nothing yet
        c.resend(5, &stats);
        c.cmd.0[1].1.push_back(command(2, 5));
        c.drain(false, &[2], &stats);
        c.finish(t0, &stats);
        // asked again for this tick: the same batch; for another tick: nothing
        c.resend(5, &stats);
        c.resend(4, &stats);
        // a late command between ticks is not part of the tick's answer
        c.cmd.0[0].1.push_back(command(1, HELLO_TICK));
        c.drain(true, &[], &stats);
        c.finish(t0, &stats);
        c.resend(5, &stats);
        drop(c);
        let tick5 = vec![(1, 5), (2, 5)];
        assert_eq!(sent.0, vec![tick5.clone(), tick5.clone(), vec![(1, HELLO_TICK)], tick5]);
        let s = stats.lock().unwrap().clone();
        assert_eq!((s.tick_batches, s.resent), (1, 2));
    }

    #[test]
    fn a_tick_too_big_for_one_message_goes_in_parts_and_counts_once() {
        let t0 = Instant::now();
        let stats = Mutex::new(RelayStats::default());
        let mut sent = Sent::default();
        let queues = (0..5).map(|r| (r, VecDeque::from([command(r as u32, 3)]))).collect();
        // room for two commands a message
        let mut c = Collector::new(Queues(queues), &mut sent, 5, wire::batch_bytes(2, 1));
        c.begin(tick(1, 3, t0), Duration::from_secs(1), &stats);
        c.drain(true, &[], &stats);
        c.finish(t0, &stats);
        drop(c);
        assert_eq!(sent.0.iter().map(Vec::len).collect::<Vec<_>>(), vec![2, 2, 1]);
        let s = stats.lock().unwrap().clone();
        assert_eq!((s.batches, s.tick_batches, s.tick_commands, s.partial_batches), (3, 1, 5, 0));
    }
}
