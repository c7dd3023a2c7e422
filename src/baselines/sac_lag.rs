//! SAC-Lagrangian, the standard safe-RL baseline (OmniSafe's SACLag, Safety-Gymnasium's
//! benchmarks): soft actor-critic (Haarnoja et al. 2018 v2) with twin reward critics and their
//! Polyak targets, a cost critic and its target, a tanh-Gaussian actor, a learned entropy
//! temperature alpha against the target entropy, and a Lagrange multiplier lambda >= 0 on the
//! expected discounted cost E[Q_C(s, pi(s))] against the budget d = c_step / (1 - gamma_C).
//!
//! One update ([`SacLag::update_once`]) reads top to bottom: critics on the soft and cost TD
//! targets; the actor on (alpha log pi - min Q_R + lambda Q_C) / (1 + lambda); alpha; lambda;
//! the targets. Per step it traces alpha, lambda, the critics' values at the chosen action and
//! log pi.

use std::path::Path;

use candle_core::{Device, Result as CResult, Tensor, Var};
use candle_nn::Optimizer;

use crate::agent::adam::Adam;
use serde::{Deserialize, Serialize};

use super::config::SacLagConfig;
use super::losses::{alpha_loss, discounted_budget, lambda_loss, sac_lag_actor_loss, soft_td_targets};
use super::nets::{rows, GaussianPolicy, Squash};
use super::replay::{Replay, Step};
use super::{adam, normals, store, value, values, Learner, Named};
use crate::agent::losses::{ensemble_mse, td_targets};
use crate::agent::nets::{Critics, Params};
use crate::env::observation::OBS_DIM;
use crate::env::{Action, Ending, Observation, Transition};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub const METHOD: &str = "sac-lag";
/// The per-step signals [`Learner::act`] returns, in order.
pub const SIGNALS: &[&str] = &["sac_alpha", "sac_lambda", "sac_q_reward", "sac_q_cost", "sac_log_prob"];
const A: usize = 2;

pub struct SacLag {
    pub cfg: SacLagConfig,
    pub dev: Device,
    pub rng: Rng,
    pub actor_params: Params,
    pub actor: GaussianPolicy,
    pub critic_params: Params,
    pub reward_critics: Critics,
    pub cost_critic: Critics,
    pub target_params: Params,
    pub reward_target: Critics,
    pub cost_target: Critics,
    /// log alpha and lambda.
    pub dual_params: Params,
    pub log_alpha: Var,
    pub lambda: Var,
    opt_actor: Adam,
    opt_critics: Adam,
    opt_alpha: Adam,
    opt_lambda: Adam,
    pub replay: Replay,
    /// Transitions stored, updates run, episodes begun.
    pub steps: usize,
    pub updates: usize,
    pub episode: u32,
}

/// The non-network state of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacLagState {
    pub config: SacLagConfig,
    pub steps: usize,
    pub updates: usize,
    pub episode: u32,
    pub rng: Rng,
}

impl SacLag {
    pub fn new(cfg: SacLagConfig, seed: u64) -> Result<Self> {
        cfg.validate().map_err(|e| Error::Usage(format!("{METHOD} config: {e}")))?;
        let dev = Device::Cpu;
        let mut rng = Rng::new(seed);
        let (s, h) = (OBS_DIM, cfg.hidden);
        let mut actor_params = Params::default();
        let actor = GaussianPolicy::new(
            &mut actor_params,
            "sac.actor",
            s,
            A,
            h,
            Squash::Sample,
            1.0,
            (cfg.log_std_min, cfg.log_std_max),
            &mut rng,
            &dev,
        )?;
        let mut critic_params = Params::default();
        let reward_critics =
            crate::baselines::nets::critics(&mut critic_params, "sac.reward_critics", 2, s, A, h, &mut rng, &dev)?;
        let cost_critic =
            crate::baselines::nets::critics(&mut critic_params, "sac.cost_critic", 1, s, A, h, &mut rng, &dev)?;
        let mut target_params = Params::default();
        let reward_target =
            crate::baselines::nets::critics(&mut target_params, "sac.reward_target", 2, s, A, h, &mut rng, &dev)?;
        let cost_target =
            crate::baselines::nets::critics(&mut target_params, "sac.cost_target", 1, s, A, h, &mut rng, &dev)?;
        reward_target.net.copy_from(&reward_critics.net)?;
        cost_target.net.copy_from(&cost_critic.net)?;
        let mut dual_params = Params::default();
        let log_alpha = Var::new(&[cfg.alpha_init.ln() as f32], &dev)?;
        let lambda = Var::new(&[cfg.lambda_init as f32], &dev)?;
        dual_params.named.push(("sac.log_alpha".into(), log_alpha.clone()));
        dual_params.named.push(("sac.lambda".into(), lambda.clone()));
        Ok(SacLag {
            opt_actor: adam(actor_params.vars(), cfg.lr_actor)?,
            opt_critics: adam(critic_params.vars(), cfg.lr_critic)?,
            opt_alpha: adam(vec![log_alpha.clone()], cfg.lr_alpha)?,
            opt_lambda: adam(vec![lambda.clone()], cfg.lr_lambda)?,
            replay: Replay::new(cfg.buffer_capacity),
            cfg,
            dev,
            rng,
            actor_params,
            actor,
            critic_params,
            reward_critics,
            cost_critic,
            target_params,
            reward_target,
            cost_target,
            dual_params,
            log_alpha,
            lambda,
            steps: 0,
            updates: 0,
            episode: 0,
        })
    }

    pub fn alpha(&self) -> CResult<f64> {
        Ok(value(self.log_alpha.as_tensor())?.exp())
    }
    pub fn lambda_value(&self) -> CResult<f64> {
        value(self.lambda.as_tensor())
    }
    /// The budget on E[Q_C].
    pub fn budget(&self) -> f64 {
        discounted_budget(self.cfg.cost_limit_per_step, self.cfg.cost_gamma)
    }

    /// min over the twin critics [B] and the cost critic [B] at (s, a), the critics held fixed:
    /// no critic gradient is computed (only the actor's optimiser steps with the actor's loss;
    /// the recorded signals are values).
    fn values_at(&self, s: &Tensor, a: &Tensor) -> CResult<(Tensor, Tensor)> {
        Ok((self.reward_critics.q_fixed(s, a)?.min(0)?, self.cost_critic.q_fixed(s, a)?.squeeze(0)?))
    }

    /// One gradient update of every part on one sampled batch; its named losses.
    pub fn update_once(&mut self) -> Result<Named> {
        let b = self.replay.sample(self.cfg.batch_size, &mut self.rng);
        let n = b.len;
        let (s, a, s2) = (rows(&b.s, OBS_DIM)?, rows(&b.a, A)?, rows(&b.s_next, OBS_DIM)?);
        let (alpha, lambda) = (self.alpha()?, self.lambda_value()?);
        // --- critics: soft target for the twin reward critics, plain TD for the cost critic ---
        let next = self.actor.rsample(&s2, &normals(&mut self.rng, &[n, A])?)?;
        let a2 = next.action.detach();
        let log_pi2 = values(&next.log_prob.expect("tanh-Gaussian"))?;
        let q2 = values(&self.reward_target.q(&s2, &a2)?.min(0)?)?;
        let qc2 = values(&self.cost_target.q(&s2, &a2)?.squeeze(0)?)?;
        let y = soft_td_targets(&b.r, &b.done, &q2, &log_pi2, alpha, self.cfg.gamma);
        let yc = td_targets(&b.c, &b.done, &qc2, self.cfg.cost_gamma);
        let (y, yc) = (Tensor::from_vec(y, n, &self.dev)?, Tensor::from_vec(yc, n, &self.dev)?);
        let reward_loss = (ensemble_mse(&self.reward_critics.q(&s, &a)?, &y)? * 2.0)?;
        let cost_loss = ensemble_mse(&self.cost_critic.q(&s, &a)?, &yc)?;
        self.opt_critics.backward_step(&(&reward_loss + &cost_loss)?)?;
        // --- actor: the Lagrangian of the soft return and the expected cost ---
        let cur = self.actor.rsample(&s, &normals(&mut self.rng, &[n, A])?)?;
        let log_pi = cur.log_prob.expect("tanh-Gaussian");
        let (q, qc) = self.values_at(&s, &cur.action)?;
        let actor_loss = sac_lag_actor_loss(&log_pi, &q, &qc, alpha, lambda)?;
        self.opt_actor.step(&actor_loss.backward()?)?;
        // --- temperature and multiplier ---
        let temp_loss = alpha_loss(self.log_alpha.as_tensor(), &log_pi, self.cfg.target_entropy)?;
        self.opt_alpha.backward_step(&temp_loss)?;
        let expected_cost = value(&qc.mean_all()?)?;
        self.opt_lambda.backward_step(&lambda_loss(self.lambda.as_tensor(), expected_cost, self.budget())?)?;
        self.lambda.set(&self.lambda.as_tensor().relu()?)?;
        // --- targets ---
        self.reward_target.net.polyak(&self.reward_critics.net, self.cfg.tau)?;
        self.cost_target.net.polyak(&self.cost_critic.net, self.cfg.tau)?;
        self.updates += 1;
        Ok(vec![
            ("reward_critic", value(&reward_loss)?),
            ("cost_critic", value(&cost_loss)?),
            ("actor", value(&actor_loss)?),
            ("alpha", self.alpha()?),
            ("lambda", self.lambda_value()?),
            ("expected_cost", expected_cost),
            ("entropy", -value(&log_pi.mean_all()?)?),
        ])
    }

    /// Rebuilds a learner from a checkpoint directory written by [`Learner::save`].
    pub fn load(dir: &Path) -> Result<Self> {
        let st: SacLagState = store::read_state(dir, METHOD)?;
        let mut me = SacLag::new(st.config, 0)?;
        store::load_params(dir, &[&me.actor_params, &me.critic_params, &me.target_params, &me.dual_params])?;
        (me.steps, me.updates, me.episode, me.rng) = (st.steps, st.updates, st.episode, st.rng);
        Ok(me)
    }
}

impl Learner for SacLag {
    fn method(&self) -> &'static str {
        METHOD
    }
    fn signal_names(&self) -> &'static [&'static str] {
        SIGNALS
    }
    fn loss_names(&self) -> &'static [&'static str] {
        &["reward_critic", "cost_critic", "actor"]
    }
    fn loop_schedule(&self) -> crate::episode::UpdateSchedule {
        let s = &self.cfg.schedule;
        crate::episode::UpdateSchedule { warmup_steps: s.warmup_steps.max(1), every: s.update_every.max(1) }
    }
    fn start_episode(&mut self) {
        self.episode += 1;
    }
    fn act(&mut self, obs: &Observation, explore: bool) -> Result<(Action, Named)> {
        let s = Tensor::from_slice(&obs.state, (1, OBS_DIM), &self.dev)?;
        let (action, log_prob) = if explore && self.cfg.schedule.random(self.steps) {
            let a = [self.rng.symmetric(), self.rng.symmetric()];
            (Tensor::from_slice(&a, (1, A), &self.dev)?, f64::NAN)
        } else if explore {
            let out = self.actor.rsample(&s, &normals(&mut self.rng, &[1, A])?)?;
            (out.action.detach(), value(&out.log_prob.expect("tanh-Gaussian"))?)
        } else {
            (self.actor.mean_action(&s)?, f64::NAN)
        };
        let (q, qc) = self.values_at(&s, &action)?;
        let a = values(&action)?;
        let signals = SIGNALS
            .iter()
            .copied()
            .zip([self.alpha()?, self.lambda_value()?, value(&q)?, value(&qc)?, log_prob])
            .collect();
        Ok(([a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)], signals))
    }
    fn stored(&self) -> usize {
        self.steps
    }
    fn observe(&mut self, obs: &Observation, action: Action, t: &Transition) -> Result<()> {
        self.replay.push(Step {
            s: obs.state,
            a: action,
            r: t.reward as f32,
            c: t.cost as f32,
            s_next: t.obs.state,
            done: t.ending.is_some_and(|e| e != Ending::Timeout),
            violation: t.ending.is_some_and(|e| e.is_crash()),
        });
        self.steps += 1;
        Ok(())
    }
    fn update(&mut self) -> Result<Option<Named>> {
        let mut last = None;
        for _ in 0..self.cfg.schedule.due(self.steps) {
            last = Some(self.update_once()?);
        }
        Ok(last)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        store::save_params(dir, &[&self.actor_params, &self.critic_params, &self.target_params, &self.dual_params])?;
        let state = SacLagState {
            config: self.cfg.clone(),
            steps: self.steps,
            updates: self.updates,
            episode: self.episode,
            rng: self.rng.clone(),
        };
        store::write_state(dir, METHOD, state)
    }
}
