//! What crosses the network: a state (the world's header and poses, once per robot host per
//! tick), a batch of commands (one per robot host per tick), and the control messages between
//! the supervisor and the agents. The state and the batch are little-endian fields in the
//! order of their `#[repr(C)]` types; every length is checked against the bytes that came, so
//! that nothing a peer sends can make a reader index out of bounds.

use runtime::msg::{
    ArenaCommand, CommandHeader, Pose, StateHeader, TransitionHeader, TransitionRecord, Weights, MAX_ARENAS, MAX_INPUT, MAX_PARAMS,
    MAX_ROBOTS,
};
use serde::{Deserialize, Serialize};

/// The first byte of a state message.
const STATE_TAG: u8 = 0x53;
/// The first byte of a command batch.
const BATCH_TAG: u8 = 0x43;
/// The first byte of a robot host's leaders' transitions.
const TRANSITIONS_TAG: u8 = 0x54;
/// The first byte of the learner's weights.
const WEIGHTS_TAG: u8 = 0x57;
/// Bytes of an encoded [`StateHeader`].
pub const STATE_HEADER_BYTES: usize = 40;
/// Bytes of an encoded [`CommandHeader`].
pub const COMMAND_HEADER_BYTES: usize = 24;
/// Bytes of an encoded [`ArenaCommand`].
pub const ARENA_COMMAND_BYTES: usize = 56;

/// The bytes of a state message of `poses` poses.
pub fn state_bytes(poses: usize) -> usize {
    1 + STATE_HEADER_BYTES + 4 + poses * 16
}

/// The bytes of a command batch of `commands` commands of `arenas` arenas each.
pub fn batch_bytes(commands: usize, arenas: usize) -> usize {
    5 + commands * (COMMAND_HEADER_BYTES + 4 + arenas * ARENA_COMMAND_BYTES)
}

/// A message that is not what its writer writes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("malformed {what}: {why}")]
pub struct Malformed {
    /// state, command batch, control message.
    pub what: &'static str,
    /// What was wrong.
    pub why: String,
}

fn malformed(what: &'static str, why: impl Into<String>) -> Malformed {
    Malformed { what, why: why.into() }
}

/// Reads little-endian fields from a byte slice, refusing to read past its end.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], Malformed> {
        let end = self.at.checked_add(N).filter(|&e| e <= self.bytes.len()).ok_or_else(|| malformed(self.what, "too short"))?;
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[self.at..end]);
        self.at = end;
        Ok(out)
    }
    fn u8(&mut self) -> Result<u8, Malformed> {
        Ok(self.take::<1>()?[0])
    }
    fn u32(&mut self) -> Result<u32, Malformed> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn i32(&mut self) -> Result<i32, Malformed> {
        Ok(i32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64, Malformed> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, Malformed> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> Result<f32, Malformed> {
        Ok(f32::from_le_bytes(self.take()?))
    }
    fn rest(&self) -> usize {
        self.bytes.len() - self.at
    }
}

/// Appends a state: its header, then its poses.
pub fn encode_state(out: &mut Vec<u8>, h: &StateHeader, poses: &[Pose]) {
    out.clear();
    out.reserve(state_bytes(poses.len()));
    out.push(STATE_TAG);
    out.extend_from_slice(&h.version.to_le_bytes());
    out.extend_from_slice(&h.flags.to_le_bytes());
    out.extend_from_slice(&h.tick.to_le_bytes());
    out.extend_from_slice(&h.round.to_le_bytes());
    out.extend_from_slice(&h.episode_tick.to_le_bytes());
    out.extend_from_slice(&h.arenas.to_le_bytes());
    out.extend_from_slice(&h.leaders.to_le_bytes());
    out.extend_from_slice(&h.followers.to_le_bytes());
    out.extend_from_slice(&(poses.len() as u32).to_le_bytes());
    for p in poses {
        out.extend_from_slice(&p.x.to_le_bytes());
        out.extend_from_slice(&p.y.to_le_bytes());
    }
}

/// A state's header and the number of its poses, checked; its poses follow through
/// [`state_poses`]. At most `max_poses` poses are accepted.
pub fn decode_state_header(bytes: &[u8], max_poses: usize) -> Result<(StateHeader, usize), Malformed> {
    let mut r = Reader { bytes, at: 0, what: "state" };
    if r.u8()? != STATE_TAG {
        return Err(malformed("state", "not a state"));
    }
    let h = StateHeader {
        version: r.u32()?,
        flags: r.u32()?,
        tick: r.u64()?,
        round: r.u64()?,
        episode_tick: r.u32()?,
        arenas: r.u32()?,
        leaders: r.u32()?,
        followers: r.u32()?,
    };
    let n = r.u32()? as usize;
    if n > max_poses {
        return Err(malformed("state", format!("{n} poses, at most {max_poses} fit")));
    }
    if r.rest() != n * 16 {
        return Err(malformed("state", format!("{n} poses announced, {} bytes follow", r.rest())));
    }
    Ok((h, n))
}

/// Pose `i` of a state whose header [`decode_state_header`] accepted (so every index below
/// its count is within the bytes).
pub fn state_pose(bytes: &[u8], i: usize) -> Pose {
    let at = 1 + STATE_HEADER_BYTES + 4 + i * 16;
    let f = |k: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[k..k + 8]);
        f64::from_le_bytes(b)
    };
    Pose { x: f(at), y: f(at + 8) }
}

/// A batch of commands as it is built: the robots' commands one after another.
#[derive(Debug, Default, Clone)]
pub struct Batch {
    bytes: Vec<u8>,
    count: u32,
}

impl Batch {
    /// An empty batch.
    pub fn new() -> Self {
        let mut b = Self { bytes: Vec::with_capacity(256), count: 0 };
        b.clear();
        b
    }

    /// Empties it.
    pub fn clear(&mut self) {
        self.bytes.clear();
        self.bytes.push(BATCH_TAG);
        self.bytes.extend_from_slice(&0u32.to_le_bytes());
        self.count = 0;
    }

    /// Commands in it.
    pub fn len(&self) -> usize {
        self.count as usize
    }

    /// True when it has no command.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Adds one command: its header and its arenas.
    pub fn push(&mut self, h: &CommandHeader, arenas: &[ArenaCommand]) {
        let b = &mut self.bytes;
        b.extend_from_slice(&h.version.to_le_bytes());
        b.extend_from_slice(&h.robot.to_le_bytes());
        b.extend_from_slice(&h.tick.to_le_bytes());
        b.extend_from_slice(&h.arenas.to_le_bytes());
        b.extend_from_slice(&h.reserved.to_le_bytes());
        b.extend_from_slice(&(arenas.len() as u32).to_le_bytes());
        for a in arenas {
            b.extend_from_slice(&a.heading.to_le_bytes());
            b.extend_from_slice(&a.reserved.to_le_bytes());
            b.extend_from_slice(&a.velocity[0].to_le_bytes());
            b.extend_from_slice(&a.velocity[1].to_le_bytes());
            for v in a.values {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        self.count += 1;
        self.bytes[1..5].copy_from_slice(&self.count.to_le_bytes());
    }

    /// The bytes to send.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
}

/// Calls `each` with every command of a batch (its header and arenas, at most [`MAX_ARENAS`]);
/// the batch is checked whole first, so that a malformed one delivers nothing.
pub fn decode_batch(bytes: &[u8], mut each: impl FnMut(&CommandHeader, &[ArenaCommand])) -> Result<usize, Malformed> {
    let what = "command batch";
    let check = |each: &mut dyn FnMut(&CommandHeader, &[ArenaCommand])| -> Result<usize, Malformed> {
        let mut r = Reader { bytes, at: 0, what };
        if r.u8()? != BATCH_TAG {
            return Err(malformed(what, "not a command batch"));
        }
        let count = r.u32()? as usize;
        if count > MAX_ROBOTS * 4 {
            return Err(malformed(what, format!("{count} commands")));
        }
        let mut arenas = [ArenaCommand::default(); MAX_ARENAS];
        for _ in 0..count {
            let h = CommandHeader { version: r.u32()?, robot: r.u32()?, tick: r.u64()?, arenas: r.u32()?, reserved: r.u32()? };
            let n = r.u32()? as usize;
            if n > MAX_ARENAS {
                return Err(malformed(what, format!("{n} arenas in a command")));
            }
            for a in arenas.iter_mut().take(n) {
                a.heading = r.i32()?;
                a.reserved = r.u32()?;
                a.velocity = [r.f64()?, r.f64()?];
                for v in a.values.iter_mut() {
                    *v = r.f32()?;
                }
            }
            each(&h, &arenas[..n]);
        }
        if r.rest() != 0 {
            return Err(malformed(what, format!("{} bytes after the last command", r.rest())));
        }
        Ok(count)
    };
    check(&mut |_, _| {})?;
    check(&mut each)
}

/// A robot host's leaders' transitions as they are collected: each sample a leader sent (its
/// header and records), one after another; a record carries only the inputs in use.
#[derive(Debug, Clone)]
pub struct Transitions {
    bytes: Vec<u8>,
    count: u32,
}

impl Default for Transitions {
    fn default() -> Self {
        Self::new()
    }
}

impl Transitions {
    /// An empty message.
    pub fn new() -> Self {
        let mut t = Self { bytes: Vec::with_capacity(4096), count: 0 };
        t.clear();
        t
    }

    /// Empties it.
    pub fn clear(&mut self) {
        self.bytes.clear();
        self.bytes.push(TRANSITIONS_TAG);
        self.bytes.extend_from_slice(&0u32.to_le_bytes());
        self.count = 0;
    }

    /// Samples in it.
    pub fn len(&self) -> usize {
        self.count as usize
    }

    /// True when it has no sample.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Adds one sample of a leader.
    pub fn push(&mut self, h: &TransitionHeader, records: &[TransitionRecord]) {
        let b = &mut self.bytes;
        for v in [h.version, h.leader] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&h.tick.to_le_bytes());
        for v in [h.resend, h.reserved, records.len() as u32] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        for r in records {
            let n = (r.input_len as usize).min(MAX_INPUT);
            b.extend_from_slice(&r.episode.to_le_bytes());
            for v in [r.arena, r.tick, r.action, n as u32] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&r.reward.to_le_bytes());
            for x in &r.input[..n] {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        self.count += 1;
        self.bytes[1..5].copy_from_slice(&self.count.to_le_bytes());
    }

    /// The bytes to send.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
}

/// Calls `each` with every sample of a transitions message (at most `max_records` records a
/// sample); the message is checked whole first, so that a malformed one delivers nothing.
pub fn decode_transitions(
    bytes: &[u8],
    max_records: usize,
    mut each: impl FnMut(&TransitionHeader, &[TransitionRecord]),
) -> Result<usize, Malformed> {
    let what = "transitions";
    let mut records: Vec<TransitionRecord> = Vec::new();
    let mut pass = |deliver: bool, each: &mut dyn FnMut(&TransitionHeader, &[TransitionRecord])| -> Result<usize, Malformed> {
        let mut r = Reader { bytes, at: 0, what };
        if r.u8()? != TRANSITIONS_TAG {
            return Err(malformed(what, "not transitions"));
        }
        let count = r.u32()? as usize;
        for _ in 0..count {
            let h = TransitionHeader { version: r.u32()?, leader: r.u32()?, tick: r.u64()?, resend: r.u32()?, reserved: r.u32()? };
            let n = r.u32()? as usize;
            if n > max_records {
                return Err(malformed(what, format!("{n} records in a sample, at most {max_records}")));
            }
            records.clear();
            for _ in 0..n {
                let mut t = TransitionRecord { episode: r.u64()?, arena: r.u32()?, tick: r.u32()?, action: r.u32()?, ..Default::default() };
                let k = r.u32()? as usize;
                if k > MAX_INPUT {
                    return Err(malformed(what, format!("{k} inputs, at most {MAX_INPUT}")));
                }
                t.input_len = k as u32;
                t.reward = r.f64()?;
                for x in t.input.iter_mut().take(k) {
                    *x = r.f64()?;
                }
                records.push(t);
            }
            if deliver {
                each(&h, &records);
            }
        }
        if r.rest() != 0 {
            return Err(malformed(what, format!("{} bytes after the last sample", r.rest())));
        }
        Ok(count)
    };
    pass(false, &mut |_, _| {})?;
    pass(true, &mut each)
}

/// The learner's weights: the header's fields, then the parameters in use.
pub fn encode_weights(out: &mut Vec<u8>, w: &Weights) {
    let n = (w.len as usize).min(MAX_PARAMS);
    out.clear();
    out.push(WEIGHTS_TAG);
    for v in [w.version, w.network, w.inputs, w.hidden, w.embed, n as u32] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in [w.weights_version, w.checkpointed, w.incarnation] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for p in &w.params[..n] {
        out.extend_from_slice(&p.to_le_bytes());
    }
}

/// Weights as [`encode_weights`] wrote them, into `w` (parameters beyond `len` zero).
pub fn decode_weights(bytes: &[u8], w: &mut Weights) -> Result<(), Malformed> {
    let what = "weights";
    let mut r = Reader { bytes, at: 0, what };
    if r.u8()? != WEIGHTS_TAG {
        return Err(malformed(what, "not weights"));
    }
    let (version, network, inputs, hidden, embed, len) = (r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()? as usize);
    if len > MAX_PARAMS || r.rest() != 24 + 8 * len {
        return Err(malformed(what, format!("{len} parameters announced, {} bytes follow", r.rest())));
    }
    let (weights_version, checkpointed, incarnation) = (r.u64()?, r.u64()?, r.u64()?);
    *w = Weights { version, network, inputs, hidden, embed, len: len as u32, weights_version, checkpointed, incarnation, params: w.params };
    for k in 0..MAX_PARAMS {
        w.params[k] = if k < len { r.f64()? } else { 0.0 };
    }
    Ok(())
}

/// The supervisor to an agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToHost {
    /// Join the run: make its folder and namespace here, create the services of `robots`,
    /// start the relay.
    Join {
        /// The run's folder name (the agent's folder is `<work>/<run>-<host>`).
        run: String,
        /// The namespace tag this host uses.
        tag: String,
        /// The run's service prefix.
        prefix: String,
        /// `scenario.toml` as the supervisor wrote it.
        scenario: String,
        /// The robot ids placed on this host.
        robots: Vec<usize>,
        /// How long the relay waits for its robots' commands, ms.
        batch_deadline_ms: u64,
    },
    /// Another agent of this host's name is in the run: leave.
    Duplicate {
        /// The pid of the agent that is.
        of_pid: u32,
    },
    /// Start a robot.
    Spawn {
        /// Answered with this number.
        seq: u64,
        /// `leader` or `follower`.
        role: String,
        /// Robot id.
        id: usize,
        /// Its restarts so far.
        incarnation: u32,
        /// How long it waits for the world's services.
        startup_timeout_ms: u64,
    },
    /// Send `sig` to the process `pid` of this host's run.
    Signal {
        /// The pid.
        pid: u32,
        /// The signal.
        sig: i32,
    },
    /// The supervisor is alive (every 200 ms).
    Alive,
    /// The run is over: stop every robot, hand over the files, leave.
    End,
}

/// An agent to the supervisor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FromHost {
    /// Waiting for a run (every 200 ms until joined), or alive (every 200 ms after).
    /// (Every message of an agent goes as `(instance, message)`: a random number the agent
    /// drew when it started, which the supervisor's messages to it carry back, so that a
    /// second agent of the same name is never taken for it.)
    Hello {
        /// The agent's pid.
        pid: u32,
        /// Joined a run already.
        joined: bool,
    },
    /// The run's services exist here; the relay runs.
    Ready,
    /// Could not join.
    Refused {
        /// Why.
        why: String,
    },
    /// A robot started (`pid`) or could not (`why`).
    Spawned {
        /// The request's number.
        seq: u64,
        /// Its pid.
        pid: Option<u32>,
        /// Why it did not start.
        why: Option<String>,
    },
    /// A robot ended with the raw wait status `status`.
    Exited {
        /// The number of the request that started it.
        seq: u64,
        /// Robot id.
        id: usize,
        /// Its pid.
        pid: u32,
        /// The wait status (`ExitStatusExt::into_raw`).
        status: i32,
    },
    /// A part of a file of the host's run folder, relative to it (robot statistics, logs): the
    /// parts of a file come in order, each at most [`crate::session::FILE_CHUNK`] bytes.
    File {
        /// `robot3-stats.json`, `logs/follower3.log`.
        name: String,
        /// Where in the file this part starts.
        at: u64,
        /// Its bytes.
        bytes: Vec<u8>,
    },
    /// Every file was sent; the agent leaves.
    Bye,
}

/// The version of the control messages: the first four bytes of each, so that a supervisor and
/// an agent of different versions tell each other so instead of misreading each other.
pub const PROTOCOL: u32 = 2;

/// The most bytes a control message decodes to.
const CONTROL_LIMIT: u64 = 2 << 20;

/// Encodes a control message after the protocol version.
pub fn encode<T: Serialize>(m: &T) -> Vec<u8> {
    let mut out = PROTOCOL.to_le_bytes().to_vec();
    out.extend(bincode::serialize(m).unwrap_or_default());
    out
}

/// The protocol version a control message was written in.
pub fn protocol_of(bytes: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(..4)?.try_into().ok()?))
}

/// Decodes a control message of this [`PROTOCOL`] (at most 2 MiB of it).
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, Malformed> {
    use bincode::Options;
    match protocol_of(bytes) {
        Some(PROTOCOL) => {}
        Some(v) => return Err(malformed("control message", format!("protocol {v}, this swarm speaks protocol {PROTOCOL}"))),
        None => return Err(malformed("control message", "too short")),
    }
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .reject_trailing_bytes()
        .with_limit(CONTROL_LIMIT)
        .deserialize(&bytes[4..])
        .map_err(|e| malformed("control message", e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_comes_back_as_it_went() {
        let h = StateHeader { version: 3, flags: 2, tick: 77, round: 4, episode_tick: 9, arenas: 2, leaders: 1, followers: 2 };
        let poses: Vec<Pose> = (0..6).map(|i| Pose { x: i as f64 * 0.1, y: -(i as f64) }).collect();
        let mut out = vec![];
        encode_state(&mut out, &h, &poses);
        assert_eq!(out.len(), state_bytes(6));
        let (back, n) = decode_state_header(&out, 6).unwrap();
        assert_eq!((back, n), (h, 6));
        assert_eq!((0..n).map(|i| state_pose(&out, i)).collect::<Vec<_>>(), poses);
        assert!(decode_state_header(&out, 5).is_err(), "more poses than fit");
        assert!(decode_state_header(&out[..out.len() - 1], 6).is_err(), "cut short");
        assert!(decode_state_header(&[], 6).is_err());
        assert!(decode_state_header(&[STATE_TAG, 1, 2], 6).is_err());
    }

    #[test]
    fn a_batch_comes_back_as_it_went_and_a_broken_one_delivers_nothing() {
        let mut b = Batch::new();
        let a = ArenaCommand { heading: 3, reserved: 0, velocity: [0.1, -0.2], values: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, f32::NAN] };
        b.push(&CommandHeader::new(4, 10, 2), &[a, ArenaCommand::default()]);
        b.push(&CommandHeader::new(5, 10, 1), &[a]);
        // two commands: one of two arenas, one of one
        assert_eq!(b.bytes().len(), batch_bytes(2, 1) + ARENA_COMMAND_BYTES);
        let mut got = vec![];
        assert_eq!(decode_batch(b.bytes(), |h, c| got.push((*h, c.to_vec()))).unwrap(), 2);
        assert_eq!(got[0].0, CommandHeader::new(4, 10, 2));
        assert_eq!(got[0].1[0].velocity, [0.1, -0.2]);
        assert!(got[0].1[0].values[7].is_nan());
        assert_eq!(got[1].1.len(), 1);
        let bytes = b.bytes();
        let mut n = 0;
        assert!(decode_batch(&bytes[..bytes.len() - 3], |_, _| n += 1).is_err());
        assert_eq!(n, 0, "nothing of a broken batch is delivered");
        let mut huge = bytes.to_vec();
        huge[1..5].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_batch(&huge, |_, _| n += 1).is_err());
        assert_eq!(n, 0);
    }

    #[test]
    fn transitions_and_weights_come_back_as_they_went_and_broken_ones_deliver_nothing() {
        let mut t = Transitions::new();
        let h = TransitionHeader { version: 3, leader: 1, tick: 40, resend: 0, reserved: 0 };
        let mut r = TransitionRecord { episode: 7, arena: 1, tick: 39, action: 5, input_len: 3, reward: -0.25, ..Default::default() };
        r.input[..3].copy_from_slice(&[0.5, -1.0, 2.0]);
        t.push(&h, &[r, r]);
        t.push(&TransitionHeader { leader: 0, ..h }, &[r]);
        let mut got = vec![];
        assert_eq!(decode_transitions(t.bytes(), 4, |h, rs| got.push((*h, rs.to_vec()))).unwrap(), 2);
        assert_eq!(got[0], (h, vec![r, r]));
        assert_eq!(got[1].0.leader, 0);
        let mut n = 0;
        assert!(decode_transitions(&t.bytes()[..t.bytes().len() - 1], 4, |_, _| n += 1).is_err());
        assert!(decode_transitions(t.bytes(), 1, |_, _| n += 1).is_err(), "more records than an arena count allows");
        assert_eq!(n, 0);
        let mut w = Weights {
            version: 3,
            network: 1,
            inputs: 12,
            hidden: 8,
            embed: 4,
            len: 3,
            weights_version: 9,
            checkpointed: 5,
            incarnation: 2,
            params: [0.0; MAX_PARAMS],
        };
        w.params[..3].copy_from_slice(&[1.0, -2.0, 3.5]);
        let mut out = vec![];
        encode_weights(&mut out, &w);
        assert_eq!(out.len(), 1 + 24 + 24 + 24);
        let mut back = Weights { params: [7.0; MAX_PARAMS], ..w };
        decode_weights(&out, &mut back).unwrap();
        assert_eq!(back, w);
        assert!(decode_weights(&out[..out.len() - 8], &mut back).is_err());
    }

    /// A small deterministic generator of test bytes (xorshift64*).
    struct Bytes(u64);

    impl Bytes {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
        fn fill(&mut self, n: usize) -> Vec<u8> {
            (0..n).map(|_| self.next() as u8).collect()
        }
    }

    /// Every decoder on `bytes`: whether each accepted them (none may panic).
    fn decode_all(bytes: &[u8]) -> [bool; 6] {
        let state = decode_state_header(bytes, 64).map(|(_, n)| (0..n).map(|i| state_pose(bytes, i).x).sum::<f64>()).is_ok();
        let batch = decode_batch(bytes, |_, _| {}).is_ok();
        let learn = decode_transitions(bytes, 8, |_, _| {}).is_ok();
        let mut w = Box::new(Weights {
            version: 0,
            network: 0,
            inputs: 0,
            hidden: 0,
            embed: 0,
            len: 0,
            weights_version: 0,
            checkpointed: 0,
            incarnation: 0,
            params: [0.0; MAX_PARAMS],
        });
        let weights = decode_weights(bytes, &mut w).is_ok();
        let from = decode::<FromHost>(bytes).is_ok();
        let to = decode::<(u64, ToHost)>(bytes).is_ok();
        [state, batch, learn, weights, from, to]
    }

    #[test]
    fn every_decoder_refuses_random_and_cut_bytes_without_a_panic() {
        let mut g = Bytes(0x9e37_79b9_7f4a_7c15);
        // random bytes of every length up to 300, with and without each message's first byte
        let tags = [STATE_TAG, BATCH_TAG, TRANSITIONS_TAG, WEIGHTS_TAG];
        let mut accepted = 0;
        for k in 0..4000 {
            let mut b = g.fill(k % 300);
            if !b.is_empty() && k % 2 == 0 {
                b[0] = tags[k % 4];
            }
            accepted += decode_all(&b).iter().filter(|&&ok| ok).count();
        }
        // a random message is a valid one only by a fluke: an empty batch or list of samples
        // (tag and a zero count) and nothing else
        assert!(accepted <= 8, "{accepted} random inputs accepted");
        // every valid message cut short anywhere, and with one byte flipped
        let mut valid: Vec<Vec<u8>> = vec![];
        let mut st = vec![];
        encode_state(
            &mut st,
            &StateHeader { version: 3, flags: 0, tick: 9, round: 1, episode_tick: 2, arenas: 1, leaders: 1, followers: 2 },
            &[Pose { x: 1.0, y: 2.0 }; 3],
        );
        valid.push(st);
        let mut b = Batch::new();
        b.push(&CommandHeader::new(4, 10, 1), &[ArenaCommand::default()]);
        valid.push(b.bytes().to_vec());
        let mut t = Transitions::new();
        t.push(
            &TransitionHeader { version: 3, leader: 0, tick: 4, resend: 0, reserved: 0 },
            &[TransitionRecord { input_len: 4, ..Default::default() }],
        );
        valid.push(t.bytes().to_vec());
        let mut w = vec![];
        encode_weights(
            &mut w,
            &Weights {
                version: 3,
                network: 1,
                inputs: 4,
                hidden: 2,
                embed: 2,
                len: 5,
                weights_version: 1,
                checkpointed: 0,
                incarnation: 1,
                params: [0.5; MAX_PARAMS],
            },
        );
        valid.push(w);
        valid.push(encode(&FromHost::File { name: "logs/leader0.log".into(), at: 0, bytes: vec![1, 2, 3] }));
        valid.push(encode(&(7u64, ToHost::Spawn { seq: 1, role: "leader".into(), id: 0, incarnation: 0, startup_timeout_ms: 10 })));
        for (kind, v) in valid.iter().enumerate() {
            assert!(decode_all(v)[kind], "message {kind} is not accepted whole");
            for cut in 0..v.len() {
                assert!(!decode_all(&v[..cut])[kind], "message {kind} cut at {cut} of {} was accepted", v.len());
            }
            for i in 0..v.len() {
                let mut m = v.clone();
                m[i] ^= 1 << (g.next() % 8);
                decode_all(&m);
            }
        }
    }

    #[test]
    fn control_messages_round_trip_and_garbage_is_refused() {
        let m = (9u64, ToHost::Spawn { seq: 3, role: "follower".into(), id: 7, incarnation: 1, startup_timeout_ms: 60_000 });
        assert_eq!(decode::<(u64, ToHost)>(&encode(&m)).unwrap(), m);
        assert!(decode::<ToHost>(&[0xff; 3]).is_err());
        assert!(decode::<FromHost>(&[]).is_err());
        // another version says which
        let mut old = encode(&FromHost::Bye);
        old[..4].copy_from_slice(&1u32.to_le_bytes());
        assert_eq!(protocol_of(&old), Some(1));
        let e = decode::<FromHost>(&old).unwrap_err().to_string();
        assert!(e.contains("protocol 1, this swarm speaks protocol 2"), "{e}");
        // a length beyond the limit is refused before anything is allocated
        let mut huge = encode(&FromHost::File { name: "x".into(), at: 0, bytes: vec![] });
        let n = huge.len();
        huge[n - 8..].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(decode::<FromHost>(&huge).is_err());
    }
}
