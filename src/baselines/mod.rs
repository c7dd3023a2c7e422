//! The paper's comparators, trained in the same harness as Brain-SAD: SAC-Lagrangian
//! ([`sac_lag`], the standard safe-RL baseline of OmniSafe / Safety-Gymnasium) and FNI-RL
//! ([`fni_rl`], He et al., TPAMI 2024, the predecessor whose ensemble world model Brain-SAD builds
//! on). Each is a self-contained learner on our observation (`OBS_DIM` = 29 values: eq 1's 26,
//! the lateral offset, the speed limit and the distance to the next junction or the route's end)
//! and 2-D action, behind the narrow [`Learner`] interface the episode loop drives:
//!
//! - [`Learner::start_episode`] at each reset;
//! - [`Learner::act`] every step: the action and the learner's own per-step trace signals
//!   (named by [`Learner::signal_names`]: SAC-Lag's `sac_alpha` and `sac_lambda`, FNI-RL's
//!   `fni_fear` and `fni_beta`, ...);
//! - [`Learner::observe`] after the environment stepped (training only): store the transition;
//! - [`Learner::update`] right after: the gradient updates its [`Schedule`] says are due now,
//!   with their named losses;
//! - [`Learner::save`] / `load`: a checkpoint directory (safetensors + JSON, as `checkpoint`).
//!
//! [`policy::Baseline`] makes a learner a `crate::episode::Policy`, which is how a sweep's run
//! (`method: sac-lag` / `fni-rl`, built in `crate::experiment::run`) drives it.
//!
//! Shared pieces: the [`Schedule`] (warm-up, update cadence), the replay ring ([`replay`]), the
//! networks ([`nets`]), the pure losses with hand-worked tests ([`losses`]), the configs
//! ([`config`]) and the checkpoint helpers ([`store`]).

pub mod config;
pub mod fni_rl;
pub(crate) mod losses;
pub(crate) mod nets;
pub mod policy;
pub(crate) mod replay;
pub mod sac_lag;
pub(crate) mod store;

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::env::{Action, Observation, Transition};
use crate::error::Result;

/// Named values of one update (losses, multipliers), in a fixed order per learner.
pub type Named = Vec<(&'static str, f64)>;

/// A learning baseline as the episode loop sees it (maps one-to-one onto a `Policy`).
pub trait Learner {
    /// The method's name in specs: "sac-lag" or "fni-rl".
    fn method(&self) -> &'static str;
    /// The names of the values [`Learner::act`] returns next to the action, in order.
    fn signal_names(&self) -> &'static [&'static str];
    /// The names, among an update's values, of the losses (what a run's `LossTrace::total`
    /// sums; the others are multipliers and diagnostics).
    fn loss_names(&self) -> &'static [&'static str];
    /// When the episode loop calls [`Learner::update`] (`crate::episode::UpdateSchedule`):
    /// SAC-Lag's warm-up and cadence; every step for FNI-RL, whose model fit at an episode's
    /// first step does not wait for the solver's warm-up (an update that runs nothing returns
    /// None).
    fn loop_schedule(&self) -> crate::episode::UpdateSchedule;
    /// A new episode begins.
    fn start_episode(&mut self);
    /// The action at `obs`: sampled when `explore` (training), the policy's mean otherwise
    /// (evaluation); and the per-step signals, named as [`Learner::signal_names`] (prefixed
    /// `sac_` / `fni_` so they never clash with the steps table's own columns).
    fn act(&mut self, obs: &Observation, explore: bool) -> Result<(Action, Named)>;
    /// Transitions stored in the learner's life.
    fn stored(&self) -> usize;
    /// Stores the transition from `obs` under `action` to `t` (training only).
    fn observe(&mut self, obs: &Observation, action: Action, t: &Transition) -> Result<()>;
    /// Runs the updates the schedule makes due at the current step count; their losses (the
    /// last update's, None when none ran).
    fn update(&mut self) -> Result<Option<Named>>;
    /// Writes a checkpoint into `dir`.
    fn save(&self, dir: &Path) -> Result<()>;
}

/// When the gradient updates run, in environment steps: none before `warmup_steps` stored
/// transitions; then `updates_per_step` updates every `update_every` steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Schedule {
    /// Transitions stored before the first update (the actions are uniform random until then
    /// when `random_warmup`).
    pub warmup_steps: usize,
    /// Uniform random actions during the warm-up (SAC's start_steps) instead of the policy's.
    pub random_warmup: bool,
    pub update_every: usize,
    pub updates_per_step: usize,
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule { warmup_steps: 1000, random_warmup: true, update_every: 1, updates_per_step: 1 }
    }
}

impl Schedule {
    /// Updates due after the `steps`-th stored transition.
    pub fn due(&self, steps: usize) -> usize {
        if steps < self.warmup_steps.max(1) || !steps.is_multiple_of(self.update_every.max(1)) {
            0
        } else {
            self.updates_per_step
        }
    }
    /// Is step `steps` (0-based, before storing) still in the random warm-up?
    pub fn random(&self, steps: usize) -> bool {
        self.random_warmup && steps < self.warmup_steps
    }
}

/// The baselines' method names, as specs name them.
pub fn method_names() -> [&'static str; 2] {
    [sac_lag::METHOD, fni_rl::METHOD]
}

/// Adam (AdamW without weight decay), as the agent's optimisers.
pub(crate) fn adam(vars: Vec<candle_core::Var>, lr: f64) -> candle_core::Result<crate::agent::adam::Adam> {
    use candle_nn::Optimizer;
    crate::agent::adam::Adam::new(vars, candle_nn::ParamsAdamW { lr, weight_decay: 0.0, ..Default::default() })
}

/// `n` standard normals from brainsad's generator as a tensor of `shape`.
pub(crate) fn normals(rng: &mut crate::rng::Rng, shape: &[usize]) -> candle_core::Result<candle_core::Tensor> {
    let n = shape.iter().product();
    candle_core::Tensor::from_vec(rng.normals(n), shape, &candle_core::Device::Cpu)
}

/// A tensor's values, flat.
pub(crate) fn values(t: &candle_core::Tensor) -> candle_core::Result<Vec<f32>> {
    t.flatten_all()?.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>()
}

/// A scalar tensor's value.
pub(crate) fn value(t: &candle_core::Tensor) -> candle_core::Result<f64> {
    Ok(t.to_dtype(candle_core::DType::F32)?.sum_all()?.to_scalar::<f32>()? as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_waits_then_updates_every_k_steps() {
        // Warm-up 4, every 2 steps, 3 updates: none at steps 1-3; 3 at 4, 0 at 5, 3 at 6.
        let s = Schedule { warmup_steps: 4, random_warmup: true, update_every: 2, updates_per_step: 3 };
        assert_eq!((1..=7).map(|t| s.due(t)).collect::<Vec<_>>(), [0, 0, 0, 3, 0, 3, 0]);
        // Random actions on steps 0-3 (before the 4th transition is stored), the policy after.
        assert!(s.random(3) && !s.random(4));
        assert!(!Schedule { random_warmup: false, ..s }.random(0));
    }
}
