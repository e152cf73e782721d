//! Greedy on a Q-network (eq. 5): the heading of the largest value the network of a Q-file
//! gives the state.

use super::rule::Policy;
use crate::model::{argmax, ArenaState, HerdingParams, Rng, Vec2, HEADINGS};
use crate::nets::{q_view, QModel};

/// Greedy on a Q-network (eq. 5).
#[derive(Debug, Clone)]
pub struct Greedy {
    model: QModel,
    p: HerdingParams,
    buf: Vec<f64>,
    last: [f64; HEADINGS],
    label: String,
}

impl Greedy {
    /// Greedy on `model`; errs when the model's layout does not fit `p`.
    pub fn new(model: QModel, p: HerdingParams, label: impl Into<String>) -> Result<Self, String> {
        model.check_layout(&p)?;
        Ok(Self { model, p, buf: vec![], last: [0.0; HEADINGS], label: label.into() })
    }

    /// The values of every heading of `leader` in `s`.
    pub fn values(&mut self, s: &ArenaState, leader: usize) -> [f64; HEADINGS] {
        let view = q_view(s, self.model.sort_followers, self.p.anchor);
        self.model.net.heading_values(&view, leader, &self.p, &mut self.buf)
    }

    /// Replaces the network (new weights from the learner).
    pub fn set_model(&mut self, model: QModel) {
        self.model = model;
    }

    /// The network in use.
    pub fn model(&self) -> &QModel {
        &self.model
    }
}

impl Policy for Greedy {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        self.last = self.values(s, leader);
        argmax(&self.last)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}
