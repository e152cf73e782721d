//! The learner's bounded replay ([`Replay`]): raw states as f32, the heading taken, the n-step
//! label and its discount ([`n_step_label`]), the oldest overwritten when full. Its first
//! samples may be kept for good ([`Replay::keep`]: the demonstrations).
//!
//! ```
//! use agents::learn::n_step_label;
//! // rewards 1, 2, 4 then bootstrap: 1 + 0.5 * 2 + 0.25 * 4 = 3, and 0.125 on the value at t+3
//! assert_eq!(n_step_label(&[1.0, 2.0, 4.0, 8.0], 0, 3, 0.5), (3.0, 0.125, 3));
//! ```

use crate::kernels::setnet::prefetch;
use serde::{Deserialize, Serialize};

/// The label of the sample at tick `t` of an episode with `rewards` (one per tick, the last
/// tick's successor state unknown): (discounted sum of the next k rewards, discount^k, k),
/// k = min(n, T - 1 - t). The sample of the last tick has k = 0: it has nothing to bootstrap
/// from and is not kept.
pub fn n_step_label(rewards: &[f64], t: usize, n: usize, discount: f64) -> (f64, f64, usize) {
    let k = n.min(rewards.len().saturating_sub(1 + t));
    let mut sum = 0.0;
    let mut g = 1.0;
    for r in &rewards[t..t + k] {
        sum += g * r;
        g *= discount;
    }
    (sum, g, k)
}

/// The advice of a sample without one.
pub const NO_ADVICE: u8 = u8::MAX;

/// The bounded replay: raw states (the transitions' inputs, followers then leaders), as f32.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    pub(crate) stride: usize,
    capacity: usize,
    next: usize,
    len: usize,
    /// The first `kept` samples are never overwritten.
    #[serde(default)]
    pub(crate) kept: usize,
    /// Per sample, the search bound's heading at its state, or [`NO_ADVICE`].
    #[serde(default)]
    pub(crate) advice: Vec<u8>,
    pub(crate) state: Vec<f32>,
    pub(crate) next_state: Vec<f32>,
    pub(crate) leader: Vec<u16>,
    pub(crate) action: Vec<u8>,
    pub(crate) label: Vec<f32>,
    pub(crate) discount: Vec<f32>,
}

impl Replay {
    /// An empty replay for states of `stride` numbers, holding at most `capacity` samples.
    pub fn new(stride: usize, capacity: usize) -> Self {
        Self { stride, capacity: capacity.max(1), ..Default::default() }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Samples kept for good (the first ones, never overwritten).
    pub fn kept(&self) -> usize {
        self.kept
    }

    /// Keeps every sample held now for good, and `capacity` more samples besides, the oldest
    /// of those overwritten when full.
    pub fn keep(&mut self, capacity: usize) {
        self.kept = self.len;
        self.next = self.len;
        self.capacity = self.len + capacity.max(1);
    }

    /// Adds a sample, overwriting the oldest that is not kept when full.
    pub fn push(&mut self, state: &[f64], leader: usize, action: usize, label: f64, discount: f64, next_state: &[f64]) {
        self.push_advised(state, leader, action, None, label, discount, next_state);
    }

    /// [`Replay::push`], with the search bound's heading at `state` when it was asked.
    #[allow(clippy::too_many_arguments)]
    pub fn push_advised(
        &mut self,
        state: &[f64],
        leader: usize,
        action: usize,
        advice: Option<usize>,
        label: f64,
        discount: f64,
        next_state: &[f64],
    ) {
        let i = self.next;
        let (lo, hi) = (i * self.stride, (i + 1) * self.stride);
        if self.len < self.capacity {
            self.state.resize(hi, 0.0);
            self.next_state.resize(hi, 0.0);
            self.leader.push(0);
            self.action.push(0);
            self.label.push(0.0);
            self.discount.push(0.0);
            self.advice.push(NO_ADVICE);
            self.len += 1;
        }
        for (d, s) in self.state[lo..hi].iter_mut().zip(state) {
            *d = *s as f32;
        }
        for (d, s) in self.next_state[lo..hi].iter_mut().zip(next_state) {
            *d = *s as f32;
        }
        self.leader[i] = leader as u16;
        self.action[i] = action as u8;
        self.label[i] = label as f32;
        self.discount[i] = discount as f32;
        self.advice[i] = advice.map_or(NO_ADVICE, |k| k as u8);
        self.next = if i + 1 >= self.capacity { self.kept } else { i + 1 };
    }

    /// Fetches sample `i`'s entries into the cache (a hint: nothing changes).
    pub(crate) fn prefetch(&self, i: usize) {
        let stride = self.stride;
        prefetch(&self.state[i * stride..(i + 1) * stride]);
        prefetch(&self.next_state[i * stride..(i + 1) * stride]);
        prefetch(&self.leader[i..=i]);
        prefetch(&self.action[i..=i]);
        prefetch(&self.label[i..=i]);
        prefetch(&self.discount[i..=i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_step_labels_by_hand() {
        let r = [0.5, -0.25, 1.0, 2.0, 0.125];
        // t = 0, n = 2, discount 0.9: 0.5 + 0.9 * -0.25 = 0.275, bootstrap 0.81 at t = 2
        let (g, d, k) = n_step_label(&r, 0, 2, 0.9);
        assert!((g - 0.275).abs() < 1e-12 && (d - 0.81).abs() < 1e-12 && k == 2);
        // near the end the window shrinks to the last state seen (t = 4 is the last tick)
        let (g, d, k) = n_step_label(&r, 2, 5, 0.9);
        assert!((g - (1.0 + 0.9 * 2.0)).abs() < 1e-12 && (d - 0.81).abs() < 1e-12 && k == 2);
        assert_eq!(n_step_label(&r, 4, 3, 0.9).2, 0);
    }

    #[test]
    fn replay_overwrites_the_oldest() {
        let mut r = Replay::new(2, 3);
        for i in 0..5 {
            r.push(&[i as f64, 0.0], 0, i, i as f64, 0.5, &[0.0, 0.0]);
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.label, vec![3.0, 4.0, 2.0]);
    }

    #[test]
    fn kept_samples_are_never_overwritten() {
        let mut r = Replay::new(1, 10);
        for i in 0..2 {
            r.push(&[i as f64], 0, 0, i as f64, 0.5, &[0.0]);
        }
        r.keep(3);
        assert_eq!((r.kept(), r.len()), (2, 2));
        for i in 2..9 {
            r.push(&[i as f64], 0, 0, i as f64, 0.5, &[0.0]);
        }
        // 0 and 1 kept; 2..9 through three slots: 8, 6, 7 are the last three
        assert_eq!(r.len(), 5);
        assert_eq!(r.label, vec![0.0, 1.0, 8.0, 6.0, 7.0]);
    }
}
