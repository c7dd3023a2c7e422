//! The [`Policy`] trait: what drives the ego in the one episode loop ([`super::run_episodes`]).
//! Brain-SAD's agent, the scripted drivers and every baseline implement it. A policy acts on an
//! observation; a learning policy also remembers each transition and, when its
//! [`UpdateSchedule`] says so, runs one offline update. Scripted drivers keep the defaults
//! (nothing remembered, no schedule, nothing to save).

use std::path::Path;

use crate::agent::offline::LossTrace;
use crate::agent::StepTrace;
use crate::env::{Action, Environment, Observation, Transition};
use crate::error::Result;
use crate::profile::Profile;

/// What the environment tells a policy about the ego's limits (eq 15's bound is normalised
/// by `max_brake`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoLimits {
    /// Maximum braking, m/s^2 (positive).
    pub max_brake: f64,
    /// Maximum acceleration, m/s^2.
    pub max_accel: f64,
}

impl EgoLimits {
    pub fn of(env: &dyn Environment) -> Self {
        EgoLimits { max_brake: env.max_brake(), max_accel: env.max_accel() }
    }
}

/// One decision: the action to execute and what the policy computed on the way.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub action: Action,
    /// Brain-SAD's online step (Fear, the gate, the selected policy, ...); None for any other
    /// policy. The steps table's Brain-SAD columns read it.
    pub trace: Option<StepTrace>,
    /// Any policy's own per-step signals by name (a baseline's fear, beta, lambda, ...):
    /// each becomes a steps-table column of that name and a series `signals/<name>` of the
    /// recording. Names must differ from the steps table's own columns (`crate::experiment::tables`).
    pub signals: Vec<(&'static str, f64)>,
}

impl Decision {
    /// A decision with nothing to report beyond the action (the scripted drivers).
    pub fn action(action: Action) -> Self {
        Decision { action, trace: None, signals: Vec::new() }
    }
}

/// When a learning policy updates offline, read like cleanrl's `learning_starts` /
/// `train_frequency`: once `warmup_steps` transitions are stored, every `every`-th one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UpdateSchedule {
    pub warmup_steps: usize,
    pub every: usize,
}

impl UpdateSchedule {
    /// Is an update due after the `stored`-th transition (1-based, counted over the policy's
    /// whole life, checkpoints included)?
    pub fn due(&self, stored: usize) -> bool {
        stored >= self.warmup_steps && stored.is_multiple_of(self.every.max(1))
    }
}

/// Anything that drives the ego in [`super::run_episodes`].
pub trait Policy {
    /// A new episode starts (internal signals back to their initial values).
    fn start_episode(&mut self) {}
    /// The action for `obs`, with what was computed on the way.
    fn act(&mut self, obs: &Observation, limits: &EgoLimits) -> Result<Decision>;
    /// When offline updates run; None = never (scripted drivers, frozen policies too).
    fn schedule(&self) -> Option<UpdateSchedule> {
        None
    }
    /// Stores the transition `decision` led to (`prev` -> `t`); returns how many transitions
    /// the policy has stored in its life (what [`UpdateSchedule::due`] reads). Scripted: 0.
    fn remember(
        &mut self,
        _prev: &Observation,
        _decision: &Decision,
        _t: &Transition,
        _limits: &EgoLimits,
    ) -> Result<usize> {
        Ok(0)
    }
    /// One offline update on the stored transitions, with its losses. Only called when
    /// [`Policy::schedule`] is Some and due.
    fn update(&mut self) -> Result<LossTrace> {
        Err(crate::error::Error::Model("this policy does not learn offline".into()))
    }
    /// Stops learning: evaluation episodes act with the frozen policy.
    fn freeze(&mut self) {}
    /// Time the policy spent in its own phases (`crate::profile`), if it measures them.
    fn profile(&self) -> Option<&Profile> {
        None
    }
    /// Writes a checkpoint into `dir` (created by the policy); scripted drivers write nothing.
    fn save(&self, _dir: &Path) -> Result<()> {
        Ok(())
    }
}
