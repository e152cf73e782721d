//! The one random number generator of the project: xoshiro256** seeded through SplitMix64.
//!
//! Written here rather than taken from a crate so that a seed means the same stream forever,
//! whatever crate versions move: runs are reproducible bit for bit.
//!
//! ```
//! use agents::model::Rng;
//! let mut a = Rng::new(7);
//! let mut b = Rng::new(7);
//! assert_eq!(a.next_u64(), b.next_u64());
//! assert!((0.0..1.0).contains(&a.uniform()));
//! ```

/// SplitMix64 step: a good 64-bit mixer, used to expand seeds.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Which purpose a derived stream serves; distinct purposes never share a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Initial conditions of training episodes.
    TrainInit = 1,
    /// Exploration choices of a leader in a training episode.
    Explore = 2,
    /// Initial conditions of evaluation episodes (disjoint from every training key).
    EvalInit = 3,
    /// Minibatch sampling of the learner.
    Learner = 4,
    /// Initial weights of the Q-network.
    Weights = 5,
    /// Random-policy choices.
    Policy = 6,
    /// Starts of the learner's validation episodes (disjoint from training and evaluation).
    Validation = 7,
    /// Each episode's anchor when the scenario draws one per episode (the start stream's
    /// number as the key's last part).
    Anchor = 8,
    /// Starts (and anchors) of the search bound's demonstrations to the learner (disjoint from
    /// training, validation and evaluation).
    Demonstration = 9,
}

/// xoshiro256** (Blackman & Vigna).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator from a 64-bit seed.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        Self { s }
    }

    /// The generator of `stream` for the run seed `seed` and index `index` (an episode, a leader...).
    ///
    /// The key (stream, seed, index, sub) is hashed injectively in its parts, so two different
    /// keys give unrelated generators: evaluation episodes never reuse a training episode's start.
    pub fn derive(stream: Stream, seed: u64, index: u64, sub: u64) -> Self {
        let mut h = stream as u64;
        let mut acc = splitmix64(&mut h);
        for part in [seed, index, sub] {
            let mut x = acc ^ part;
            acc = splitmix64(&mut x) ^ part.rotate_left(17);
        }
        let mut s = [0u64; 4];
        let mut st = acc;
        for v in &mut s {
            *v = splitmix64(&mut st);
        }
        // Record the key itself in the state so different keys never collide to one state.
        s[0] ^= stream as u64;
        s[1] ^= seed;
        s[2] ^= index;
        s[3] ^= sub;
        if s == [0; 4] {
            s[0] = 1;
        }
        Self { s }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n); `n` must be > 0.
    pub fn below(&mut self, n: usize) -> usize {
        // Lemire's multiply-shift; the tiny bias for huge n does not matter here.
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// A standard normal sample (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}
