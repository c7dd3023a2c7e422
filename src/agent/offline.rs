//! The agent's side of Section 3.4: storing each transition, and every `offline_every` steps
//! the offline update of eq (20) = w_model eq(16) + w_gate eq(17) + w_long eq(18) +
//! w_short eq(19): one backward of the weighted sum for the model, the gate and all critics
//! (each group with its own Adam learning rate), and a separate backward for the short-term
//! actor's term (its critic-to-actor part must not move the critic). Both gradient sets are
//! taken before any optimiser steps, so the actor's gradient sees the critic it was computed
//! against. The parts join in Section 3.4's order (`Agent::training_stage`): the model first,
//! then the gate, then the critics and the short-term actor.

use std::time::Instant;

use candle_core::{Result, Tensor};
use candle_nn::Optimizer;

use super::buffer::{Batch, Row, Rows, NO_BOUND};
use super::{Agent, StepTrace, Switches};
use crate::env::{Ending, Observation, Transition};
use crate::episode::UpdateSchedule;
use crate::profile::Phase;

/// The losses of one offline update (NaN where a part had no rows yet).
#[derive(Debug, Clone, PartialEq)]
pub struct LossTrace {
    pub update: usize,
    /// Eq (16): Gaussian NLL and collision BCE.
    pub model_nll: f64,
    pub model_bce: f64,
    /// Eq (17).
    pub gate: f64,
    /// Eq (18): reward and cost critics.
    pub reward_critic: f64,
    pub cost_critic: f64,
    /// Eq (19): short-term critic and actor.
    pub short_critic: f64,
    pub short_actor: f64,
    /// Eq (20)'s weighted sum (without the actor term, stepped on its own); a baseline's
    /// total loss.
    pub total: f64,
    /// A baseline's own named losses (logged as `losses/<name>`); empty for Brain-SAD.
    pub extra: Vec<(&'static str, f64)>,
}

impl LossTrace {
    /// Update `update` with every Brain-SAD part NaN (what a baseline starts from).
    pub fn empty(update: usize) -> Self {
        let nan = f64::NAN;
        LossTrace {
            update,
            model_nll: nan,
            model_bce: nan,
            gate: nan,
            reward_critic: nan,
            cost_critic: nan,
            short_critic: nan,
            short_actor: nan,
            total: 0.0,
            extra: Vec::new(),
        }
    }
}

/// What one offline update trains on.
#[derive(Debug, Clone)]
pub struct OfflineBatches {
    pub all: Batch,
    pub long: Batch,
    pub short: Batch,
    /// A window of a stored episode (eq 17), and the Fear values of that episode's rows
    /// before it (to replay the signals from 0.5 up to the window).
    pub segment: Vec<Row>,
    pub segment_prefix: Vec<f32>,
}

fn value(t: &Tensor) -> Result<f64> {
    Ok(t.to_scalar::<f32>()? as f64)
}

impl Agent {
    /// Stores the transition made by `act`, then runs an offline update when the schedule
    /// says one is due (the episode loop's two learning steps, for callers outside it).
    pub fn observe(
        &mut self,
        prev: &Observation,
        trace: &StepTrace,
        t: &Transition,
        max_brake: f64,
    ) -> Result<Option<LossTrace>> {
        let stored = self.remember(prev, trace, t, max_brake)?;
        if self.schedule().due(stored) {
            return Ok(Some(self.timed_update()?));
        }
        Ok(None)
    }

    /// When the offline update runs (`offline_every` steps after `warmup_steps`).
    pub fn schedule(&self) -> UpdateSchedule {
        UpdateSchedule { warmup_steps: self.cfg.warmup_steps, every: self.cfg.offline_every }
    }

    /// Stores the transition made by `act`; returns the transitions stored in the agent's life.
    pub fn remember(&mut self, prev: &Observation, trace: &StepTrace, t: &Transition, max_brake: f64) -> Result<usize> {
        let start = std::time::Instant::now();
        let bound_next = super::short_term::bound_of(&t.obs, max_brake, &self.cfg.short_term())
            .map(|b| b as f32)
            .unwrap_or(NO_BOUND);
        self.buffer.push(Row {
            s: prev.state,
            a: trace.action,
            s_next: t.obs.state,
            r: t.reward as f32,
            c: t.cost as f32,
            fear: trace.fear as f32,
            long: trace.is_long(),
            y: false,
            col: t.info.collision,
            done: matches!(t.ending, Some(e) if e != Ending::Timeout),
            episode: self.episode,
            step: self.episode_step,
            bound_next,
        });
        self.steps += 1;
        self.episode_step += 1;
        if let Some(e) = t.ending {
            // Leaving the road is a crash for the labels too (y of eq 17, p_col of eq 16), as
            // it is for the reward.
            self.buffer.end_episode(e.is_crash(), self.cfg.collision_horizon, self.cfg.gate_crash_horizon);
            self.episode += 1;
        }
        self.profile.lap(crate::profile::Phase::Buffer, start);
        Ok(self.steps)
    }

    /// [`Agent::offline_update`], timed into the profile.
    pub fn timed_update(&mut self) -> Result<LossTrace> {
        let start = Instant::now();
        let loss = self.offline_update()?;
        self.profile.lap(Phase::Offline, start);
        Ok(loss)
    }

    /// Eq (20) once, on freshly sampled batches.
    pub fn offline_update(&mut self) -> Result<LossTrace> {
        // The model's normaliser: fitted once on the warm-up's rows, then frozen.
        let t = Instant::now();
        self.world.fit_normaliser_once(&self.buffer, self.cfg.normaliser_std_floor);
        let batches = self.sample_batches();
        self.profile.lap(Phase::OfflineBatches, t);
        self.update_on(&batches)
    }

    /// The rows eq (18)'s long-term critics train on (`AgentConfig::long_critics_on_all_rows`).
    fn long_critic_rows(&self) -> Rows {
        if self.cfg.long_critics_on_all_rows {
            Rows::All
        } else {
            Rows::Long
        }
    }

    /// The batches one offline update uses.
    pub fn sample_batches(&mut self) -> OfflineBatches {
        let n = self.cfg.batch_size;
        let (segment_prefix, window) = self.buffer.episode_window(self.cfg.gate_segment, &mut self.rng);
        let segment = window.into_iter().cloned().collect();
        OfflineBatches {
            segment_prefix,
            all: self.buffer.sample(n, Rows::All, &mut self.rng),
            long: self.buffer.sample(n, self.long_critic_rows(), &mut self.rng),
            short: self.buffer.sample(n, Rows::Short, &mut self.rng),
            segment,
        }
    }

    /// Eq (20) on given batches: each part's loss where it trains yet (Section 3.4's order),
    /// one weighted sum, the gradient steps.
    pub fn update_on(&mut self, batches: &OfflineBatches) -> Result<LossTrace> {
        let cfg = self.cfg.clone();
        let sw = Switches::of(&cfg);
        let stage = self.training_stage();
        let mut trace = LossTrace::empty(self.updates);
        if batches.all.len == 0 {
            return Ok(trace);
        }
        let t = Instant::now();
        // Eq (16): the world model on every row.
        let m = self.world.loss(&batches.all)?;
        (trace.model_nll, trace.model_bce) = (value(&m.nll)?, value(&m.bce)?);
        let model = (m.nll + (m.bce * cfg.col_weight)?)?;
        let t = self.profile.lap(Phase::OfflineModel, t);
        // Eq (17): the gate along a window of a stored episode (only when the gate is learned).
        let gate = if stage.gate && sw.learned_gate {
            self.gate.loss(&batches.segment, &batches.segment_prefix, &cfg.gate())?
        } else {
            None
        };
        trace.gate = gate.as_ref().map(value).transpose()?.unwrap_or(f64::NAN);
        let t = self.profile.lap(Phase::OfflineGate, t);
        // Eq (18): the reward and cost critics on long-term rows.
        let long = if stage.critics && batches.long.len > 0 {
            let l = self.long.critic_loss(&batches.long, cfg.gamma, &mut self.rng)?;
            (trace.reward_critic, trace.cost_critic) = (value(&l.reward)?, value(&l.cost)?);
            Some((l.reward + l.cost)?)
        } else {
            None
        };
        let t = self.profile.lap(Phase::OfflineLong, t);
        // Eq (19): the short-term critic and actor on short-term rows.
        let short = if stage.critics && batches.short.len > 0 {
            let l = self.short.loss(&batches.short, &cfg.short_term(), sw.projection)?;
            (trace.short_critic, trace.short_actor) = (value(&l.critic)?, value(&l.actor)?);
            Some(l)
        } else {
            None
        };
        let t = self.profile.lap(Phase::OfflineShort, t);
        let (short_critic, short_actor) = match short {
            Some(l) => (Some(l.critic), Some((l.actor * cfg.w_short)?)),
            None => (None, None),
        };
        // Eq (20): L = lambda_1 L_model + lambda_2 L_gate + lambda_3 L_long + lambda_4 L_short.
        let total = weighted_sum([
            (Some(model), cfg.w_model),
            (gate, cfg.w_gate),
            (long, cfg.w_long_critic),
            (short_critic, cfg.w_short),
        ])?;
        trace.total = value(&total)?;
        // Both gradient sets first, then the steps: the actor's critic-to-actor gradient is
        // taken against the critic as it was when the loss was computed.
        // Each optimiser steps only once its part trains (Adam counts its steps for the bias
        // correction: an idle part must not age).
        let grads = total.backward()?;
        let actor_grads = short_actor.map(|la| la.backward()).transpose()?;
        let t = self.profile.lap(Phase::OfflineBackward, t);
        self.world.opt.step(&grads)?;
        if trace.reward_critic.is_finite() || trace.short_critic.is_finite() {
            self.long.step_critics(&grads)?;
            self.short.step_critic(&grads)?;
        }
        if trace.gate.is_finite() {
            self.gate.step(&grads)?;
        }
        if let Some(g) = actor_grads {
            self.short.step_actor(&g)?;
        }
        self.long.polyak_targets(cfg.tau)?;
        self.short.polyak_target(cfg.tau)?;
        self.profile.lap(Phase::OfflineSteps, t);
        self.updates += 1;
        Ok(trace)
    }
}

/// sum_i w_i L_i over the losses present, added in the order given.
fn weighted_sum<const N: usize>(terms: [(Option<Tensor>, f64); N]) -> Result<Tensor> {
    let mut total: Option<Tensor> = None;
    for (loss, w) in terms {
        if let Some(l) = loss {
            let term = (l * w)?;
            total = Some(match total {
                Some(t) => (t + term)?,
                None => term,
            });
        }
    }
    total.ok_or_else(|| candle_core::Error::Msg("eq (20) with no loss".into()))
}
