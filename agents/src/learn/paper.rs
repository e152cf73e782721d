//! The paper's method: lambda-step Monte Carlo labels (or bootstrapped ones) on the 2F+2L
//! network, every sample kept up to `replay_capacity`, minibatches fitted with the f32 batch
//! kernel and an f64 optimiser.

use super::optim::Optimiser;
use crate::model::{self, HerdingParams, Rng, TargetKind, TrainParams};
use crate::nets::{Grads, QNet};
use serde::{Deserialize, Serialize};

/// A training sample: input, the partial label, and the input to bootstrap from (if any).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Q input at t.
    pub input: Vec<f64>,
    /// Sum of rewards over the label window.
    pub partial: f64,
    /// The input at t + n whose target-network value completes the label (bootstrapped only).
    pub bootstrap: Option<Vec<f64>>,
}

/// The input at a tick, its reward and the heading taken.
pub(super) type Step = (Vec<f64>, f64, usize);

/// The paper's method's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Paper {
    #[serde(with = "net_serde")]
    pub(super) net: QNet,
    #[serde(with = "opt_net_serde")]
    target: Option<QNet>,
    opt: Optimiser,
    pub(super) samples: Vec<Sample>,
    next_slot: usize,
}

mod net_serde {
    use crate::nets::QNet;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer>(n: &QNet, s: S) -> Result<S::Ok, S::Error> {
        (n.inputs(), n.hidden(), n.flat()).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<QNet, D::Error> {
        let (i, h, v): (usize, usize, Vec<f64>) = Deserialize::deserialize(d)?;
        QNet::from_flat(i, h, &v).ok_or_else(|| serde::de::Error::custom("network parameter count does not match its layout"))
    }
}

mod opt_net_serde {
    use crate::nets::QNet;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer>(n: &Option<QNet>, s: S) -> Result<S::Ok, S::Error> {
        n.as_ref().map(|n| (n.inputs(), n.hidden(), n.flat())).serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<QNet>, D::Error> {
        let v: Option<(usize, usize, Vec<f64>)> = Deserialize::deserialize(d)?;
        v.map(|(i, h, v)| {
            QNet::from_flat(i, h, &v).ok_or_else(|| serde::de::Error::custom("target network parameter count does not match its layout"))
        })
        .transpose()
    }
}

impl Paper {
    /// A fresh method state around `net`.
    pub(super) fn new(net: QNet, t: &TrainParams) -> Self {
        let opt = Optimiser::new(t.optimiser, t.learning_rate, net.param_count());
        let target = (t.target == TargetKind::Bootstrapped).then(|| net.clone());
        Self { net, target, opt, samples: vec![], next_slot: 0 }
    }

    /// One whole episode (every leader's steps) into the training set, then a fit and the
    /// target network's sync when `episode` ends a period; returns (loss, summed return).
    pub(super) fn fit_episode(
        &mut self,
        steps: Vec<Vec<Option<Step>>>,
        h: &HerdingParams,
        t: &TrainParams,
        episode: u64,
        rng: &mut Rng,
    ) -> (f64, f64) {
        let mut returns = 0.0;
        for steps in steps {
            let steps: Vec<Step> = steps.into_iter().flatten().collect();
            returns += steps.iter().map(|s| s.1).sum::<f64>();
            self.add_episode(steps, h.lambda, t);
        }
        let loss = self.fit(t, rng);
        if let Some(target) = &mut self.target {
            if (episode + 1).is_multiple_of(t.target_sync_episodes as u64) {
                *target = self.net.clone();
            }
        }
        (loss, returns)
    }

    fn push_sample(&mut self, s: Sample, cap: usize) {
        if cap == 0 || self.samples.len() < cap {
            self.samples.push(s);
        } else {
            self.samples[self.next_slot] = s;
            self.next_slot = (self.next_slot + 1) % cap;
        }
    }

    /// The lambda-step labels of one leader's episode into the training set.
    fn add_episode(&mut self, steps: Vec<Step>, lambda: usize, t: &TrainParams) {
        let rewards: Vec<f64> = steps.iter().map(|s| s.1).collect();
        let labels = model::lambda_labels(&rewards, lambda);
        let t_end = steps.len();
        let bootstrapped = t.target == TargetKind::Bootstrapped;
        let inputs: Vec<Vec<f64>> = steps.into_iter().map(|s| s.0).collect();
        for (tick, (input, partial)) in inputs.iter().zip(labels).enumerate() {
            let bootstrap = (bootstrapped && tick + lambda < t_end).then(|| inputs[tick + lambda].clone());
            self.push_sample(Sample { input: input.clone(), partial, bootstrap }, t.replay_capacity);
        }
    }

    /// `fit_steps` minibatch updates. The loss and gradient of each minibatch come from the f32
    /// batch kernel ([`crate::kernels::mlp32`]); the parameters and Adam's moments stay f64.
    fn fit(&mut self, t: &TrainParams, rng: &mut Rng) -> f64 {
        let n = self.samples.len();
        let inputs = self.net.inputs();
        let batch = t.batch;
        let mut xs = vec![0.0f32; inputs * batch];
        let mut ys = vec![0.0f32; batch];
        let mut fast = self.net.to_mlp32();
        let mut total = 0.0;
        for _ in 0..t.fit_steps {
            for (j, y) in ys.iter_mut().enumerate() {
                let s = &self.samples[rng.below(n)];
                for (i, x) in s.input.iter().enumerate() {
                    xs[i * batch + j] = *x as f32;
                }
                *y = (s.partial
                    + match (&s.bootstrap, &self.target) {
                        (Some(b), Some(target)) => target.forward(b),
                        _ => 0.0,
                    }) as f32;
            }
            self.net.load_into_mlp32(&mut fast);
            let (loss, _) = fast.loss_and_grads(&xs, &ys);
            self.opt.step(&mut self.net, &Grads::from_mlp32(&fast));
            total += loss;
        }
        total / t.fit_steps.max(1) as f64
    }
}
