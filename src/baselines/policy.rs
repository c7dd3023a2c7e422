//! A [`Learner`] as a [`Policy`] of the one episode loop (`crate::episode::run_episodes`), so a
//! sweep trains and evaluates SAC-Lag and FNI-RL exactly as it does Brain-SAD: [`Baseline`]
//! maps `act` to the learner's exploring action (its mean once frozen) with its named signals
//! as `Decision::signals` (no Brain-SAD trace), `remember` to `observe`, the loop's
//! `UpdateSchedule` to [`Learner::loop_schedule`] (the learner runs its `updates_per_step`
//! gradient steps, and FNI-RL its model fit, inside one `update`), the update's named values
//! to `LossTrace::extra` (empty when the call ran nothing), and `save` to the checkpoint.

use std::path::Path;

use super::Learner;
use crate::agent::offline::LossTrace;
use crate::env::{Observation, Transition};
use crate::episode::{Decision, EgoLimits, Policy, UpdateSchedule};
use crate::error::Result;

/// A learning baseline driven by the episode loop.
pub struct Baseline<L: Learner> {
    pub learner: L,
    /// After [`Policy::freeze`]: the mean action, no exploration.
    pub frozen: bool,
    /// `update` calls so far (the `LossTrace::update` counter: one per loop update, however
    /// many gradient steps the learner ran inside it).
    pub updates: usize,
}

impl<L: Learner> Baseline<L> {
    pub fn new(learner: L) -> Self {
        Baseline { learner, frozen: false, updates: 0 }
    }
}

/// The loop's trace of one update: every named value in `extra`, and as `total` the sum of
/// those the learner names as losses ([`Learner::loss_names`]) that this update computed. A
/// non-finite loss makes `total` non-finite, which stops the run as a model error.
pub fn loss_trace(update: usize, named: &[(&'static str, f64)], losses: &[&str]) -> LossTrace {
    let mut trace = LossTrace::empty(update);
    trace.total = named.iter().filter(|(n, _)| losses.contains(n)).map(|(_, v)| v).sum();
    trace.extra = named.to_vec();
    trace
}

impl<L: Learner> Policy for Baseline<L> {
    fn start_episode(&mut self) {
        self.learner.start_episode();
    }
    fn act(&mut self, obs: &Observation, _limits: &EgoLimits) -> Result<Decision> {
        let (action, signals) = self.learner.act(obs, !self.frozen)?;
        Ok(Decision { action, trace: None, signals })
    }
    fn schedule(&self) -> Option<UpdateSchedule> {
        (!self.frozen).then(|| self.learner.loop_schedule())
    }
    fn remember(&mut self, prev: &Observation, d: &Decision, t: &Transition, _limits: &EgoLimits) -> Result<usize> {
        self.learner.observe(prev, d.action, t)?;
        Ok(self.learner.stored())
    }
    fn update(&mut self) -> Result<LossTrace> {
        let named = self.learner.update()?.unwrap_or_default();
        self.updates += 1;
        Ok(loss_trace(self.updates, &named, self.learner.loss_names()))
    }
    fn freeze(&mut self) {
        self.frozen = true;
    }
    fn save(&self, dir: &Path) -> Result<()> {
        self.learner.save(dir)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_total_sums_the_named_losses_only() {
        // SAC-Lag's update: critics 2.5 + 0.5, actor -1.25 are losses; alpha 0.2 and lambda 3 are
        // not: total = 2.5 + 0.5 - 1.25 = 1.75, and every value is kept in `extra`.
        let named = [("reward_critic", 2.5), ("cost_critic", 0.5), ("actor", -1.25), ("alpha", 0.2), ("lambda", 3.0)];
        let t = loss_trace(7, &named, &["reward_critic", "cost_critic", "actor"]);
        assert_eq!((t.update, t.total, t.extra.len()), (7, 1.75, 5));
        assert!(t.model_nll.is_nan());
        // A NaN loss makes the total NaN (the loop stops the run); an update that ran nothing
        // (FNI-RL before its first model fit) has total 0 and no values.
        assert!(loss_trace(1, &[("actor", f64::NAN)], &["actor"]).total.is_nan());
        let t = loss_trace(2, &[], &["actor"]);
        assert_eq!((t.total, t.extra.len()), (0.0, 0));
    }
}
