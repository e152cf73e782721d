//! The batch interface of the networks with one output per heading ([`BatchQNet`]): encoding
//! leaders' views into a batch, the forward pass and the gradient. It is all the double-DQN
//! learner and its validation ([`crate::learn::DoubleQ`]) know of a network, so that one
//! learner fits both the set network and the team network.

use super::qfunction::QFunction;
use super::set_views::Views;
use super::setnet::{Activations, Scratch, SetNet};
use super::team_views::TeamViews;
use super::teamnet::{TeamActivations, TeamNet, TeamScratch};
use crate::model::{ArenaState, Frame, HerdingParams};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::fmt::Debug;

/// A Q-network evaluated and differentiated over a batch of leaders' views, one output per
/// heading (in the mirrored frame), its parameters one flat f32 vector.
pub trait BatchQNet: Clone + PartialEq + Debug + Serialize + DeserializeOwned {
    /// A batch of encoded views.
    type Views: Clone + Debug + Default;
    /// What a forward pass keeps for the backward pass.
    type Activations: Clone + Debug + Default;
    /// Buffers of the backward pass.
    type Scratch: Clone + Debug + Default;

    /// Every parameter.
    fn params(&self) -> &[f32];
    /// Every parameter, to update.
    fn params_mut(&mut self) -> &mut [f32];
    /// Empties `views` (keeping its memory) for views of worlds of `followers` followers.
    fn reset(views: &mut Self::Views, followers: usize);
    /// Appends leader `leader`'s view of `s`, `frame` being `Frame::of(p)`.
    fn push(views: &mut Self::Views, s: &ArenaState, leader: usize, p: &HerdingParams, frame: Frame);
    /// Appends leader `leader`'s view of the raw state `raw` (followers then leaders, x and y,
    /// as the replay keeps them): the same numbers as [`BatchQNet::push`] of that state.
    fn push_raw(views: &mut Self::Views, raw: &[f32], leader: usize, p: &HerdingParams, frame: Frame);
    /// The forward pass over a batch.
    fn forward(&self, views: &Self::Views, act: &mut Self::Activations);
    /// The outputs of a forward pass, n x 8.
    fn q(act: &Self::Activations) -> &[f32];
    /// The gradient of sum over the batch of dq . q with respect to every parameter, given the
    /// forward pass `act` of the same batch; written (not added) into `grad`.
    fn backward(&self, views: &Self::Views, act: &Self::Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Self::Scratch);
    /// The network as a [`QFunction`], one state at a time.
    fn to_q_function(&self) -> QFunction;
}

impl BatchQNet for SetNet {
    type Views = Views;
    type Activations = Activations;
    type Scratch = Scratch;

    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    fn reset(views: &mut Views, followers: usize) {
        views.followers = followers;
        views.clear();
    }
    fn push(views: &mut Views, s: &ArenaState, leader: usize, p: &HerdingParams, _frame: Frame) {
        views.push(s, leader, p);
    }
    fn push_raw(views: &mut Views, raw: &[f32], leader: usize, p: &HerdingParams, frame: Frame) {
        views.push_raw(raw, leader, p, frame);
    }
    fn forward(&self, views: &Views, act: &mut Activations) {
        SetNet::forward(self, views, act);
    }
    fn q(act: &Activations) -> &[f32] {
        &act.q
    }
    fn backward(&self, views: &Views, act: &Activations, dq: &[f32], grad: &mut [f32], scratch: &mut Scratch) {
        SetNet::backward(self, views, act, dq, grad, scratch);
    }
    fn to_q_function(&self) -> QFunction {
        QFunction::Sets(self.clone())
    }
}

impl BatchQNet for TeamNet {
    type Views = TeamViews;
    type Activations = TeamActivations;
    type Scratch = TeamScratch;

    fn params(&self) -> &[f32] {
        &self.params
    }
    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    fn reset(views: &mut TeamViews, _followers: usize) {
        views.clear();
    }
    fn push(views: &mut TeamViews, s: &ArenaState, leader: usize, p: &HerdingParams, frame: Frame) {
        views.push(s, leader, p, frame);
    }
    fn push_raw(views: &mut TeamViews, raw: &[f32], leader: usize, p: &HerdingParams, frame: Frame) {
        views.push_raw(raw, p.followers, leader, p, frame);
    }
    fn forward(&self, views: &TeamViews, act: &mut TeamActivations) {
        TeamNet::forward(self, views, act);
    }
    fn q(act: &TeamActivations) -> &[f32] {
        &act.q
    }
    fn backward(&self, views: &TeamViews, act: &TeamActivations, dq: &[f32], grad: &mut [f32], scratch: &mut TeamScratch) {
        TeamNet::backward(self, views, act, dq, grad, scratch);
    }
    fn to_q_function(&self) -> QFunction {
        QFunction::Team(self.clone())
    }
}
