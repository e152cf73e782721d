//! The network with a lookahead in the known model ([`Lookahead`]): every sequence of `depth`
//! macro-steps of `hold` ticks (8^depth of them) is played in the ideal model from the state and
//! valued as the n-step backup the learner is trained on, the discounted shaped rewards along it
//! ([`crate::model::shaped_reward`]) plus discount^n times the network's largest value at its
//! end; the first heading of the best is taken. With `gpi` each first heading is valued by the
//! larger of that and the network's own value of it (generalised policy improvement, Barreto et
//! al. 2017: both estimate the value of a policy that starts with that heading, holding it or
//! following the network, and acting on the larger is at least as good as either).
//!
//! It is one step of policy improvement on the network with the model, the expert of expert
//! iteration (Anthony et al. 2017): `[train] lookahead_hold` makes it the greedy part of the
//! training leaders' exploration, so the learner fits the episodes of the improved policy, and
//! [`LookaheadPolicy`] plays a network so (`--policy lookahead:Q.json`, tens of microseconds a
//! decision). One leader.
//!
//! ```
//! use agents::policy::Lookahead;
//! use agents::model::{ArenaState, HerdingParams, Rng, TrainParams};
//! use agents::nets::QFunction;
//! let (h, t) = (HerdingParams::default(), TrainParams::default());
//! let net = QFunction::random(&h, &t, &mut Rng::new(1));
//! let s = ArenaState::random(&h, &mut Rng::new(2));
//! let look = Lookahead { hold: 5, depth: 1, gpi: true, margin: 0.0 };
//! let k = look.heading(&net, &s, &h, &t, &mut vec![]);
//! assert!(k < 8);
//! // depth 0 is the network's own greedy heading
//! let own = Lookahead { depth: 0, ..look }.heading(&net, &s, &h, &t, &mut vec![]);
//! assert_eq!(own, agents::model::argmax(&net.heading_values(&agents::nets::q_view(&s, t.sort_followers, h.anchor), 0, &h, &mut vec![])));
//! ```

use super::rule::Policy;
use crate::model::{self, shaped_reward, ArenaState, HerdingParams, Rng, TrainParams, Vec2, HEADINGS};
use crate::nets::{q_view, QFunction, QModel};

/// The lookahead's shape: `depth` macro-steps of `hold` ticks each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lookahead {
    /// Ticks each heading of a sequence is held.
    pub hold: usize,
    /// Macro-steps of a sequence (0: the network's own greedy heading).
    pub depth: usize,
    /// Each first heading valued by the larger of its lookahead and the network's own value.
    pub gpi: bool,
    /// With a margin > 0 the network's own heading is kept unless the best is valued more than
    /// this above it (the max over the network's values at the sequences' ends is biased
    /// upwards); 0: the best is taken.
    pub margin: f64,
}

impl Lookahead {
    /// The lookahead a network is trained with (`[train] lookahead_hold`), validated with and
    /// played with (`lookahead:HOLD:Q.json`): one macro-step of `hold` ticks, each heading
    /// valued by the larger of its backup and the network's own value.
    pub fn trained(hold: usize) -> Self {
        Self { hold, depth: 1, gpi: true, margin: 0.0 }
    }

    /// The heading of leader 0 in `s`, `net` valuing the ends of the sequences (its input
    /// built with `t.sort_followers`), the rewards and discount those of `t`.
    pub fn heading(&self, net: &QFunction, s: &ArenaState, p: &HerdingParams, t: &TrainParams, buf: &mut Vec<f64>) -> usize {
        let q = values(net, s, p, t, buf);
        self.heading_given(q, net, s, p, t, buf)
    }

    /// [`Lookahead::heading`] given the network's own values `q` of the headings in `s`.
    #[allow(clippy::too_many_arguments)]
    pub fn heading_given(
        &self,
        q: [f64; HEADINGS],
        net: &QFunction,
        s: &ArenaState,
        p: &HerdingParams,
        t: &TrainParams,
        buf: &mut Vec<f64>,
    ) -> usize {
        if self.depth == 0 {
            return model::argmax(&q);
        }
        let mut v = [0.0; HEADINGS];
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = self.backup(net, s, k, self.depth, p, t, buf);
            if self.gpi {
                *vk = vk.max(q[k]);
            }
        }
        let (own, best) = (model::argmax(&q), model::argmax(&v));
        if self.margin > 0.0 && v[best] - q[own] <= self.margin {
            own
        } else {
            best
        }
    }

    /// Heading `k` held for `hold` ticks from `s`, then the best of the `left - 1` macro-steps
    /// that follow.
    #[allow(clippy::too_many_arguments)]
    fn backup(
        &self,
        net: &QFunction,
        s: &ArenaState,
        k: usize,
        left: usize,
        p: &HerdingParams,
        t: &TrainParams,
        buf: &mut Vec<f64>,
    ) -> f64 {
        let (mut s, mut sum, mut g) = (s.clone(), 0.0, 1.0);
        for _ in 0..self.hold {
            let next = model::step(&s, &[k], p);
            sum += g * shaped_reward(&s, &next, p, t);
            g *= t.discount;
            s = next;
        }
        let rest = if left <= 1 {
            values(net, &s, p, t, buf).into_iter().fold(f64::NEG_INFINITY, f64::max)
        } else {
            (0..HEADINGS).map(|c| self.backup(net, &s, c, left - 1, p, t, buf)).fold(f64::NEG_INFINITY, f64::max)
        };
        sum + g * rest
    }
}

/// The network's values of leader 0's headings in `s`.
fn values(net: &QFunction, s: &ArenaState, p: &HerdingParams, t: &TrainParams, buf: &mut Vec<f64>) -> [f64; HEADINGS] {
    net.heading_values(&q_view(s, t.sort_followers, p.anchor), 0, p, buf)
}

/// The network of a Q-file with a lookahead of one macro-step of `hold` ticks (one leader).
#[derive(Debug, Clone)]
pub struct LookaheadPolicy {
    model: QModel,
    p: HerdingParams,
    t: TrainParams,
    look: Lookahead,
    buf: Vec<f64>,
    last: [f64; HEADINGS],
    label: String,
}

impl LookaheadPolicy {
    /// `model` looking `hold` ticks ahead in the world `p`, valuing with the rewards and discount
    /// of `t` (those it was trained with); errs when the layout does not fit `p`, or `p` has
    /// more than one leader.
    pub fn new(model: QModel, p: HerdingParams, t: &TrainParams, hold: usize, label: impl Into<String>) -> Result<Self, String> {
        model.check_layout(&p)?;
        if p.leaders != 1 {
            return Err(format!("the lookahead plays one leader; the world has {}", p.leaders));
        }
        if hold == 0 {
            return Err("the lookahead holds each heading at least one tick".into());
        }
        let t = TrainParams { sort_followers: model.sort_followers, ..t.clone() };
        Ok(Self { model, p, t, look: Lookahead::trained(hold), buf: vec![], last: [0.0; HEADINGS], label: label.into() })
    }
}

impl Policy for LookaheadPolicy {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn heading(&mut self, s: &ArenaState, _leader: usize, _rng: &mut Rng) -> usize {
        self.last = values(&self.model.net, s, &self.p, &self.t, &mut self.buf);
        self.look.heading_given(self.last, &self.model.net, s, &self.p, &self.t, &mut self.buf)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Rng;

    #[test]
    fn the_lookahead_values_a_heading_by_its_rewards_and_the_network_at_the_end() {
        let h = HerdingParams::default();
        let t = TrainParams { discount: 0.9, ..TrainParams::default() };
        let net = QFunction::random(&h, &t, &mut Rng::new(3));
        let s = ArenaState::random(&h, &mut Rng::new(4));
        let look = Lookahead { hold: 3, depth: 1, gpi: false, margin: 0.0 };
        let mut buf = vec![];
        // the backup of each heading, written out
        let by_hand = |k: usize| {
            let s1 = model::step(&s, &[k], &h);
            let s2 = model::step(&s1, &[k], &h);
            let s3 = model::step(&s2, &[k], &h);
            let end = values(&net, &s3, &h, &t, &mut vec![]).into_iter().fold(f64::NEG_INFINITY, f64::max);
            shaped_reward(&s, &s1, &h, &t) + 0.9 * shaped_reward(&s1, &s2, &h, &t) + 0.81 * shaped_reward(&s2, &s3, &h, &t) + 0.729 * end
        };
        let want: Vec<f64> = (0..HEADINGS).map(by_hand).collect();
        let got: Vec<f64> = (0..HEADINGS).map(|k| look.backup(&net, &s, k, 1, &h, &t, &mut buf)).collect();
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-12, "{got:?} {want:?}");
        }
        let mut arr = [0.0; HEADINGS];
        arr.copy_from_slice(&want);
        assert_eq!(look.heading(&net, &s, &h, &t, &mut buf), model::argmax(&arr));
        // gpi takes the larger of the two per heading
        let q = values(&net, &s, &h, &t, &mut buf);
        let mut both = arr;
        for (b, qk) in both.iter_mut().zip(q) {
            *b = b.max(qk);
        }
        assert_eq!(Lookahead { gpi: true, ..look }.heading(&net, &s, &h, &t, &mut buf), model::argmax(&both));
        // an enormous margin keeps the network's own heading
        assert_eq!(Lookahead { margin: 1e9, ..look }.heading(&net, &s, &h, &t, &mut buf), model::argmax(&q));
    }
}
