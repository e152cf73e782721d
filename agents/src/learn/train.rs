//! The in-process training driver: runs the model's training episodes, B arenas at a time, and
//! feeds every transition to a [`Learner`]. The robot and learner processes reproduce exactly
//! what this driver does, so a run through processes can be checked against it.
//!
//! Round r runs episodes rB .. rB + B - 1 (arena a runs episode rB + a), every leader acting on
//! the weights fitted after round r - 1; then the learner fits those episodes in order.
//!
//! ```
//! use agents::model::{HerdingParams, TrainParams};
//! use agents::learn::train_in_process;
//! let h = HerdingParams { horizon: 20, ..Default::default() };
//! let t = TrainParams { episodes: 4, fit_steps: 2, validation_episodes: 4, ..Default::default() };
//! let a = train_in_process(&h, &t, 9, 2, |_| {});
//! let b = train_in_process(&h, &t, 9, 2, |_| {});
//! assert_eq!(a.net(), b.net());
//! assert_eq!(a.episodes_fitted(), 4);
//! ```

use super::explore::Explorer;
use super::learner::{FitReport, Learner, Transition};
use super::reward::reward;
use crate::model::{argmax, ArenaState, HerdingParams, Region, Rng, Stream, TrainParams, World};
use crate::nets::{q_view, QFunction};
use crate::policy::Lookahead;
use rayon::prelude::*;

/// The start state of training episode `episode` of the run seeded `seed`: from the start
/// regions, or with probability `wide_start_prob` with every robot uniform over the whole arena
/// (a curriculum of the states the start regions never give: a leader away from the flock,
/// stragglers along the walls). The coin has a stream of its own, so without it the starts are
/// those of the paper's protocol.
pub fn train_start(h: &HerdingParams, t: &TrainParams, seed: u64, episode: u64) -> ArenaState {
    start_on(Stream::TrainInit, h, t, seed, episode)
}

/// The start of episode `episode` of the stream `starts` drawn as training starts are
/// ([`train_start`] is the training stream's).
pub(crate) fn start_on(starts: Stream, h: &HerdingParams, t: &TrainParams, seed: u64, episode: u64) -> ArenaState {
    let h = &*h.episode(starts, seed, episode);
    let mut rng = Rng::derive(starts, seed, episode, 0);
    if t.wide_start_prob > 0.0 && Rng::derive(starts, seed, episode, 1).chance(t.wide_start_prob) {
        let m = h.robot_radius.min(0.25 * h.width.min(h.height));
        let arena = Region { min: [m, m], max: [h.width - m, h.height - m] };
        let wide = HerdingParams { follower_start: arena, leader_start: arena, ..h.clone() };
        return ArenaState::random(&wide, &mut rng);
    }
    ArenaState::random(h, &mut rng)
}

/// The heading a training leader takes: the exploration around greedy-on-`net`, or around
/// the network with a lookahead when `t.lookahead_hold` > 0 (one leader, [`Lookahead`]).
pub fn training_heading(
    explorer: &mut Explorer,
    learner_net: &QFunction,
    s: &ArenaState,
    leader: usize,
    p: &HerdingParams,
    t: &TrainParams,
    buf: &mut Vec<f64>,
) -> usize {
    explorer.choose(|| {
        if t.lookahead_hold > 0 {
            return Lookahead::trained(t.lookahead_hold).heading(learner_net, s, p, t, buf);
        }
        let view = q_view(s, t.sort_followers, p.anchor);
        argmax(&learner_net.heading_values(&view, leader, p, buf))
    })
}

/// The Q input of `s` under the training options (followers sorted or not).
pub fn q_input(s: &ArenaState, sort: bool, p: &HerdingParams) -> Vec<f64> {
    let mut v = vec![];
    q_view(s, sort, p.anchor).write_q_input(p, &mut v);
    v
}

/// Trains with the scenario's protocol in this process, in the herding model's point world;
/// `progress` sees every fit.
pub fn train_in_process(h: &HerdingParams, t: &TrainParams, seed: u64, arenas: usize, progress: impl FnMut(&FitReport)) -> Learner {
    let learner = Learner::new(h.clone(), t.clone(), seed);
    continue_in_process(learner, t.episodes as u64, seed, arenas, progress)
}

/// Continues `learner` until `episodes` episodes are fitted, its episodes played in the worlds
/// it validates in ([`Learner::with_worlds`]).
///
/// A round's episodes are played on threads (each in a world of its own, every leader on the
/// round's weights) and fitted in episode order, so the network does not depend on how many
/// threads played them.
pub fn continue_in_process(mut learner: Learner, episodes: u64, seed: u64, arenas: usize, mut progress: impl FnMut(&FitReport)) -> Learner {
    let h = learner.herding().clone();
    let t = learner.train_params().clone();
    let arenas = arenas.max(1) as u64;
    // the world the learner validates in is the world its episodes are played in
    let mut worlds: Vec<Box<dyn World>> = (0..arenas).map(|_| learner.worlds().make(&h)).collect();
    let mut played: Vec<Vec<Transition>> = vec![Vec::new(); arenas as usize];
    while learner.episodes_fitted() < episodes {
        let first = learner.episodes_fitted();
        let net = learner.net();
        let round = (first + arenas).min(episodes) - first;
        worlds.par_iter_mut().zip(played.par_iter_mut()).take(round as usize).enumerate().for_each(|(a, (world, out))| {
            play_training_episode(world.as_mut(), &net, &h, &t, seed, first + a as u64, out);
        });
        for transitions in &mut played[..round as usize] {
            for tr in transitions.drain(..) {
                // The driver builds its transitions itself: they are well-formed by construction.
                for fit in learner.observe(tr).expect("the in-process driver sends valid transitions") {
                    progress(&fit);
                }
            }
        }
    }
    learner
}

/// Plays training episode `episode` of the run seeded `seed` in `world`, every leader exploring
/// around `net`; its transitions, tick by tick and leader by leader, into `out`.
fn play_training_episode(
    world: &mut dyn World,
    net: &QFunction,
    h: &HerdingParams,
    t: &TrainParams,
    seed: u64,
    episode: u64,
    out: &mut Vec<Transition>,
) {
    // the episode's world: its own anchor when the scenario draws one per episode
    let h = h.episode(Stream::TrainInit, seed, episode);
    let h = &*h;
    let mut buf = vec![];
    let mut headings = vec![0; h.leaders];
    let mut next = ArenaState { leaders: vec![], followers: vec![] };
    world.reset(&train_start(h, t, seed, episode));
    let mut s = world.state();
    let mut explorers: Vec<Explorer> = (0..h.leaders).map(|i| Explorer::new(t, seed, episode, i)).collect();
    out.clear();
    for tick in 0..h.horizon {
        for (i, hd) in headings.iter_mut().enumerate() {
            *hd = training_heading(&mut explorers[i], net, &s, i, h, t, &mut buf);
        }
        world.step_headings(&headings, h);
        world.write_state(&mut next);
        let reward = reward(&s, &next, h, t);
        let input = q_input(&s, t.sort_followers, h);
        for (leader, &action) in headings.iter().enumerate() {
            out.push(Transition { episode, leader, tick, action, input: input.clone(), reward });
        }
        std::mem::swap(&mut s, &mut next);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kept_network_is_the_best_on_the_validation_stream() {
        let h = HerdingParams { horizon: 30, ..Default::default() };
        let t = TrainParams {
            episodes: 12,
            fit_steps: 4,
            validate_every: 3,
            validation_episodes: 8,
            validation_horizon: 40,
            epsilon_decay_episodes: 6,
            average_rate: 0.0,
            ..Default::default()
        };
        let mut nets = vec![];
        let mut learner = Learner::new(h.clone(), t.clone(), 4);
        let mut s_buf = vec![];
        for episode in 0..t.episodes as u64 {
            let net = learner.net();
            let mut s = train_start(&h, &t, 4, episode);
            let mut x = Explorer::new(&t, 4, episode, 0);
            for tick in 0..h.horizon {
                let k = training_heading(&mut x, &net, &s, 0, &h, &t, &mut s_buf);
                let next = crate::model::step(&s, &[k], &h);
                let tr =
                    Transition { episode, leader: 0, tick, action: k, input: q_input(&s, false, &h), reward: reward(&s, &next, &h, &t) };
                for fit in learner.observe(tr).unwrap() {
                    if let Some(v) = fit.validation {
                        nets.push((v, learner.net()));
                    }
                }
                s = next;
            }
        }
        // a validation after every third episode and after the last
        assert_eq!(nets.iter().map(|(v, _)| v.episodes).collect::<Vec<_>>(), vec![3, 6, 9, 12]);
        let mut best = 0;
        for (i, (v, _)) in nets.iter().enumerate() {
            if v.beats(&nets[best].0) {
                best = i;
            }
        }
        assert_eq!(learner.best_validation(), Some(nets[best].0));
        assert_eq!(learner.model().net, nets[best].1);
        // each validation is the network's own greedy run on the validation stream, recomputed
        let QFunction::Sets(kept) = &nets[best].1 else { panic!("the learner's network") };
        assert_eq!(crate::learn::validate(kept, &h, &t, 4, nets[best].0.episodes, &crate::model::Worlds::points()), nets[best].0);
        // with the moving average as a candidate too, the kept one is the best of both histories
        let t = TrainParams { average_rate: 0.05, ..t };
        let learner = train_in_process(&h, &t, 4, 1, |_| {});
        let all: Vec<_> = learner.validations().iter().chain(learner.average_validations()).copied().collect();
        assert_eq!(all.len(), 8);
        let best = all.iter().skip(1).fold(all[0], |b, v| if v.beats(&b) { *v } else { b });
        assert_eq!(learner.best_validation(), Some(best));
    }

    #[test]
    fn rounds_and_validations_played_on_threads_give_the_network_of_one_thread() {
        let h = HerdingParams { horizon: 25, leaders: 2, followers: 4, ..Default::default() };
        let t = TrainParams {
            episodes: 10,
            fit_steps: 3,
            network: crate::model::NetworkKind::Team,
            validate_every: 4,
            validation_episodes: 7,
            validation_horizon: 30,
            epsilon_decay_episodes: 5,
            ..Default::default()
        };
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
            pool.install(|| train_in_process(&h, &t, 11, 4, |_| {}))
        };
        let (one, three) = (on(1), on(3));
        assert_eq!(one.episodes_fitted(), 10);
        // validations after episodes 4 and 8 and the last, of the online and the averaged network
        assert_eq!(one.validations().len(), 3);
        assert_eq!(one.validations(), three.validations());
        assert_eq!(one.average_validations(), three.average_validations());
        assert_eq!(one.net(), three.net());
        assert_eq!(one.model().net, three.model().net);
    }
}
