//! The agent's side of Section 3.4: storing each transition, and every `offline_every` steps
//! the offline update of eq (20) = w_model eq(16) + w_gate eq(17) + w_long eq(18) +
//! w_short eq(19): one backward of the weighted sum for the model, the gate and all critics
//! (each group with its own Adam learning rate), and a separate backward for the short-term
//! actor's term (its critic-to-actor part must not move the critic). Both gradient sets are
//! taken before any optimiser steps, so the actor's gradient sees the critic it was computed
//! against. The parts join in Section 3.4's order (`Agent::training_stage`): the model first,
//! then the gate, then the critics and the short-term actor.

use candle_core::{Result, Tensor};
use candle_nn::Optimizer;

use crate::agent::{Agent, StepTrace, ACTION_DIM};
use crate::buffer::{Batch, Row, Rows, NO_BOUND};
use crate::env::{Ending, Observation, Transition};
use crate::episode::UpdateSchedule;
use crate::fear::signals_after;
use crate::losses::{bce_with_logits, ensemble_mse, gate_loss, gaussian_nll, mean_sq_dist, td_targets};
use crate::nets::Normaliser;
use crate::observation::OBS_DIM;
use crate::projection::project;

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
    pub fn observe(&mut self, prev: &Observation, trace: &StepTrace, t: &Transition, max_brake: f64) -> Result<Option<LossTrace>> {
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
        let bound_next = self.bound_of(&t.obs, max_brake).map(|b| b as f32).unwrap_or(NO_BOUND);
        self.buffer.push(Row {
            s: prev.state,
            a: trace.action,
            s_next: t.obs.state,
            r: t.reward as f32,
            c: t.cost as f32,
            fear: trace.fear as f32,
            long: trace.long,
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
            self.buffer.end_episode(e.is_crash(), self.cfg.collision_horizon);
            self.episode += 1;
        }
        self.profile.lap(crate::profile::Phase::Buffer, start);
        Ok(self.steps)
    }

    /// [`Agent::offline_update`], timed into the profile.
    pub fn timed_update(&mut self) -> Result<LossTrace> {
        let start = std::time::Instant::now();
        let loss = self.offline_update()?;
        self.profile.lap(crate::profile::Phase::Offline, start);
        Ok(loss)
    }

    fn tensor(&self, v: &[f32], cols: usize) -> Result<Tensor> {
        Tensor::from_slice(v, (v.len() / cols, cols), &self.dev)
    }

    /// Eq (20) once, on freshly sampled batches.
    pub fn offline_update(&mut self) -> Result<LossTrace> {
        // The model's normaliser: fitted once on the warm-up's rows, then frozen.
        if self.fitted_at == 0 {
            self.normaliser = Normaliser::fit(self.buffer.states(), OBS_DIM, self.cfg.normaliser_std_floor as f32);
            self.fitted_at = self.buffer.len().max(1);
        }
        let batches = self.sample_batches();
        self.update_on(&batches)
    }

    /// The batches one offline update uses.
    pub fn sample_batches(&mut self) -> OfflineBatches {
        let n = self.cfg.batch_size;
        let (segment_prefix, window) = self.buffer.episode_window(self.cfg.gate_segment, &mut self.rng);
        let segment = window.into_iter().cloned().collect();
        OfflineBatches {
            segment_prefix,
            all: self.buffer.sample(n, Rows::All, &mut self.rng),
            long: self.buffer.sample(n, Rows::Long, &mut self.rng),
            short: self.buffer.sample(n, Rows::Short, &mut self.rng),
            segment,
        }
    }

    /// Eq (20) on given batches.
    pub fn update_on(&mut self, batches: &OfflineBatches) -> Result<LossTrace> {
        let cfg = self.cfg.clone();
        let stage = self.training_stage();
        let mut trace = LossTrace::empty(self.updates);
        // Eq (16): every member on the same batch; targets in normalised units.
        let b = &batches.all;
        if b.len == 0 {
            return Ok(trace);
        }
        let (mean, std) = self.normaliser.tensors(&self.dev)?;
        let z = self.tensor(&b.s, OBS_DIM)?.broadcast_sub(&mean)?.broadcast_div(&std)?;
        let z_next = self.tensor(&b.s_next, OBS_DIM)?.broadcast_sub(&mean)?.broadcast_div(&std)?;
        let net = &self.model.net;
        let out = self.model.forward(&net.spread(&z)?, &net.spread(&self.tensor(&b.a, ACTION_DIM)?)?)?;
        let nll = gaussian_nll(&net.spread(&(z_next - &z)?)?, &out.delta, &out.log_std)?;
        let col = self.tensor(&b.col, 1)?;
        let bce = bce_with_logits(&out.col_logit, &col.unsqueeze(0)?)?;
        trace.model_nll = value(&nll)?;
        trace.model_bce = value(&bce)?;
        let mut total = ((nll + (bce * cfg.col_weight)?)? * cfg.w_model)?;

        // Eq (17): the gate along a window of a stored episode (only when the gate is learned),
        // its signals replayed from 0.5 over the episode's rows before the window.
        if stage.gate && cfg.ablation.gate == crate::agent_config::GateMode::Learned {
            let seg: Vec<&Row> = batches.segment.iter().collect();
            if !seg.is_empty() {
                let start = signals_after(&self.gate, batches.segment_prefix.iter().map(|f| *f as f64));
                let g = gate_loss(&self.gate_tensors(), start, &seg, [cfg.gate_w_safe, cfg.gate_w_reward, cfg.gate_w_ne, cfg.gate_w_5ht])?;
                trace.gate = value(&g)?;
                total = (total + (g * cfg.w_gate)?)?;
            }
        }

        // Eq (18): reward and cost critics on long-term rows, next actions from the policy.
        let lb = &batches.long;
        if stage.critics && lb.len > 0 {
            let (s, a, s2) = (self.tensor(&lb.s, OBS_DIM)?, self.tensor(&lb.a, ACTION_DIM)?, self.tensor(&lb.s_next, OBS_DIM)?);
            let (mu, ls) = self.actor.dist(&s2)?;
            let eps = Tensor::from_vec(self.rng.normals(lb.len * ACTION_DIM), (lb.len, ACTION_DIM), &self.dev)?;
            let a2 = (mu + (ls.exp()? * eps)?)?.tanh()?.detach();
            let qr_next: Vec<f32> = self.reward_target.mean_q(&s2, &a2)?.to_vec1()?;
            let qc_next: Vec<f32> = self.cost_target.mean_q(&s2, &a2)?.to_vec1()?;
            let yr = Tensor::from_vec(td_targets(&lb.r, &lb.done, &qr_next, cfg.gamma), lb.len, &self.dev)?;
            let yc = Tensor::from_vec(td_targets(&lb.c, &lb.done, &qc_next, cfg.gamma), lb.len, &self.dev)?;
            let lr = ensemble_mse(&self.reward_critics.q(&s, &a)?, &yr)?;
            let lc = ensemble_mse(&self.cost_critics.q(&s, &a)?, &yc)?;
            trace.reward_critic = value(&lr)?;
            trace.cost_critic = value(&lc)?;
            total = (total + ((lr + lc)? * cfg.w_long_critic)?)?;
        }

        // Eq (19): the short-term critic on short-term rows; the next safe action is the
        // short-term actor's, projected with s' 's stored bound.
        let sb = &batches.short;
        let mut actor_loss = None;
        if stage.critics && sb.len > 0 {
            let (s, a, s2) = (self.tensor(&sb.s, OBS_DIM)?, self.tensor(&sb.a, ACTION_DIM)?, self.tensor(&sb.s_next, OBS_DIM)?);
            let raw_next = self.short_actor.forward(&s2)?.flatten_all()?.to_vec1::<f32>()?;
            let mut safe_next = Vec::with_capacity(raw_next.len());
            for (i, a) in raw_next.chunks(ACTION_DIM).enumerate() {
                let bound = (sb.bound_next[i] < NO_BOUND).then_some(sb.bound_next[i] as f64);
                let lateral = sb.s_next[i * OBS_DIM + crate::observation::LATERAL] as f64;
                let mode = cfg.ablation.projection;
                safe_next.extend(crate::projection::keep_on_road(project([a[0], a[1]], bound, mode), lateral, mode));
            }
            let a2 = self.tensor(&safe_next, ACTION_DIM)?;
            let q_next: Vec<f32> = self.short_target.mean_q(&s2, &a2)?.to_vec1()?;
            let y = Tensor::from_vec(td_targets(&sb.r, &sb.done, &q_next, cfg.gamma), sb.len, &self.dev)?;
            let lq = ensemble_mse(&self.short_critic.q(&s, &a)?, &y)?;
            trace.short_critic = value(&lq)?;
            total = (total + (lq * cfg.w_short)?)?;
            // Actor: -(1 - beta) Q(s, pi(s)) + beta ||pi(s) - a_safe||^2.
            let a_hat = self.short_actor.forward(&s)?;
            let q = self.short_critic.mean_q(&s, &a_hat)?.mean_all()?;
            let imitation = mean_sq_dist(&a_hat, &a)?;
            let la = ((q * -(1.0 - cfg.imitation_weight))? + (imitation * cfg.imitation_weight)?)?;
            trace.short_actor = value(&la)?;
            actor_loss = Some((la * cfg.w_short)?);
        }

        trace.total = value(&total)?;
        // Both gradient sets first, then the steps: the actor's critic-to-actor gradient is
        // taken against the critic as it was when the loss was computed.
        // Each optimiser steps only once its part trains (Adam counts its steps for the bias
        // correction: an idle part must not age).
        let grads = total.backward()?;
        let actor_grads = actor_loss.map(|la| la.backward()).transpose()?;
        self.opt_model.step(&grads)?;
        if trace.reward_critic.is_finite() || trace.short_critic.is_finite() {
            self.opt_critics.step(&grads)?;
        }
        if trace.gate.is_finite() {
            self.opt_gate.step(&grads)?;
        }
        if let Some(g) = actor_grads {
            self.opt_short.step(&g)?;
        }
        for (t, s) in [(&self.reward_target, &self.reward_critics), (&self.cost_target, &self.cost_critics), (&self.short_target, &self.short_critic)] {
            t.net.polyak(&s.net, cfg.tau)?;
        }
        self.refresh_gate()?;
        self.updates += 1;
        Ok(trace)
    }
}
