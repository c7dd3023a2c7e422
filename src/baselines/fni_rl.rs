//! FNI-RL (He et al., "Fear-Neuro-Inspired Reinforcement Learning for Safe Autonomous
//! Driving", IEEE TPAMI 46(1), 2024) on our observation (`OBS_DIM` = 29 values) and 2-D action,
//! after the facts read from its public code (../shared/notes/fnirl-facts.md):
//! - a K-member Gaussian world model over the normalised state with a violation head, fitted
//!   at each episode's start after a warm-up ([`FniRl::fit_model`]);
//! - state-level fear: H-step model rollouts from a state under the mixed action
//!   (1 - m) pi(s) + m pi_adv(s), fear = w P(violation within H) + (1 - w) clamp(sigma, 0, 1)
//!   ([`FniRl::rollout`], `losses::rollout_fear`);
//! - a protagonist minimising beta fear(s) - Q(s, a), an adversary maximising fear(s), a fear
//!   multiplier beta holding the fear to its target, twin critics whose target subtracts
//!   beta fear(s') and is SMBPO's -C / (1 - gamma) on a violation ([`FniRl::update_once`]);
//! - virtual states from buffer rollouts and an extra protagonist step on 6 real + 58 virtual
//!   states.
//!
//! Where this differs from the released code, on purpose (the paper's intent):
//! - The code computes fear without gradient and then marks it as requiring one, so the
//!   adversary never learns and beta fear never reaches the protagonist. Here fear is a
//!   differentiable function of the start state's rollout: the gradient flows through the
//!   mixed actions and the (frozen) model into both actors.
//! - The code's violation is a hard threshold (predicted cost > 0.1) on a regressed cost
//!   channel; here the model's violation head is a logit trained by cross-entropy on the
//!   crash label, and P(violation within H) = 1 - prod (1 - p_t) is the threshold's soft,
//!   differentiable form.
//! - The code's fear is one number per step (a mean over 64 buffer states); here fear is per
//!   state (the paper's "state-level fear"), and the traced fear is the current state's.
//! - Our steps are 0.1 s, the code's 1 s: H = 5 looks 0.5 s ahead, not 5 s (`horizon`).
//! - SMBPO's H defaults to the rollout horizon, not the last episode's safe steps
//!   (`PenaltyHorizon`).
//! - Evaluation acts with the protagonist's mean alone (the adversary perturbs training).
//! - The protagonist is SAC's tanh-squashed Gaussian with an entropy term alpha log pi, alpha
//!   tuned against a target entropy (`entropy_target`; the code has none): on our 2-D action
//!   the code's protagonist saturated the steer on the toy task, with or without the fear term.
//! - SMBPO's reward range is over the steps that do not end the episode
//!   (`penalty_reward_range`): our terminal +20 / -30 would make a violation's value about
//!   -3300, 30 times a successful return (the code's reward has no terminal terms).

use std::path::Path;

use candle_core::{Device, Result as CResult, Tensor, Var, D};
use candle_nn::Optimizer;

use crate::agent::adam::Adam;
use serde::{Deserialize, Serialize};

use super::config::{FniRlConfig, PenaltyHorizon, PenaltyRewardRange};
use super::losses::{
    alpha_loss, beta_loss, ensemble_gaussian_nll, fni_actor_loss, fni_td_targets, rollout_fear, smbpo_penalty,
};
use super::nets::{rows, FrozenMember, GaussianPolicy, Squash, WorldModel};
use super::replay::{Replay, StateRing, Step};
use super::{adam, normals, store, value, values, Learner, Named};
use crate::agent::losses::{bce_with_logits, ensemble_mse};
use crate::agent::nets::{Critics, Normaliser, Params};
use crate::env::observation::OBS_DIM;
use crate::env::{Action, Ending, Observation, Transition};
use crate::error::{Error, Result};
use crate::rng::Rng;

pub const METHOD: &str = "fni-rl";
/// The per-step signals [`Learner::act`] returns, in order: the current state's fear and its
/// violation probability and model sigma, beta, and min Q at the action.
pub const SIGNALS: &[&str] = &["fni_fear", "fni_p_violation", "fni_sigma", "fni_beta", "fni_q"];
const A: usize = 2;
/// The normaliser's std floor (as Brain-SAD's `normaliser_std_floor`): constant dimensions
/// (empty sectors) are not blown up.
const STD_FLOOR: f32 = 0.1;
/// Safe steps of "the last episode" before the first ends (the code's start value).
const FIRST_SAFE_STEPS: usize = 10;
/// Below this beta the adversary's gradient is not recovered from the protagonist's by dividing
/// by beta ([`FniRl::actor_and_adversary_grads`]).
const MIN_BETA_TO_DIVIDE: f64 = 1e-12;

pub struct FniRl {
    pub cfg: FniRlConfig,
    pub dev: Device,
    pub rng: Rng,
    pub model_params: Params,
    pub model: WorldModel,
    /// The model's members copied out of the graph at the last fit (or the start): every
    /// rollout goes through them ([`FrozenMember`]).
    frozen: Vec<FrozenMember>,
    pub normaliser: Normaliser,
    pub model_fits: usize,
    pub actor_params: Params,
    pub actor: GaussianPolicy,
    pub adversary_params: Params,
    pub adversary: GaussianPolicy,
    pub critic_params: Params,
    pub critics: Critics,
    pub target_params: Params,
    pub target: Critics,
    pub dual_params: Params,
    pub log_beta: Var,
    /// log alpha of the protagonist's entropy term (`FniRlConfig::entropy_target`; unused
    /// without it).
    pub log_alpha: Var,
    opt_model: Adam,
    opt_actor: Adam,
    opt_adversary: Adam,
    opt_critics: Adam,
    opt_beta: Adam,
    opt_alpha: Adam,
    pub replay: Replay,
    pub virtual_states: StateRing,
    pub steps: usize,
    pub updates: usize,
    pub episode: u32,
    /// A model fit is due at the next update (set at an episode's start after the warm-up).
    fit_due: bool,
    episode_steps: usize,
    pub last_safe_steps: usize,
}

/// One rollout's outcome per start state.
pub struct Rollout {
    /// fear [B] (differentiable in both actors), its violation probability [B] and sigma [B].
    pub fear: Tensor,
    pub p_violation: Tensor,
    pub sigma: Tensor,
    /// Imagined states of the rollouts still alive (survival above 1/2), flat, when collected.
    pub imagined: Vec<f32>,
}

/// The non-network state of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FniRlState {
    pub config: FniRlConfig,
    pub normaliser: Normaliser,
    pub model_fits: usize,
    pub steps: usize,
    pub updates: usize,
    pub episode: u32,
    pub last_safe_steps: usize,
    pub rng: Rng,
}

impl FniRl {
    pub fn new(cfg: FniRlConfig, seed: u64) -> Result<Self> {
        cfg.validate().map_err(|e| Error::Usage(format!("{METHOD} config: {e}")))?;
        let dev = Device::Cpu;
        let mut rng = Rng::new(seed);
        let (s, h) = (OBS_DIM, cfg.hidden);
        let mut model_params = Params::default();
        let model = WorldModel::new(&mut model_params, cfg.ensemble_size, s, A, cfg.model_hidden, &mut rng, &dev)?;
        // The code's actors output a log-variance clamped to (-10, 5), the adversary's to (-5, 10).
        let mut actor_params = Params::default();
        // With an entropy term (`entropy_target`), SAC's tanh-squashed protagonist.
        let squash = if cfg.entropy_target.is_some() { Squash::Sample } else { Squash::Mean };
        let actor =
            GaussianPolicy::new(&mut actor_params, "fni.actor", s, A, h, squash, 0.5, (-5.0, 2.5), &mut rng, &dev)?;
        let mut adversary_params = Params::default();
        let adversary = GaussianPolicy::new(
            &mut adversary_params,
            "fni.adversary",
            s,
            A,
            h,
            Squash::Mean,
            0.5,
            (-2.5, 5.0),
            &mut rng,
            &dev,
        )?;
        // Both start at mean 0 and std e^-1 = 0.37 (log-variance -2; see `start_centred`). A
        // random start steers off our road within the first episodes; a std of 1 clips a
        // third of the actions at +-1, where the world model then is most certain, so the
        // fear's gradient drives the steer into saturation and off the road (measured on the
        // toy task: every episode off the road), and without an entropy term nothing brings
        // it back. FNI-RL's own action is 1-D acceleration: it has no steer to lose.
        actor.start_centred(-2.0)?;
        adversary.start_centred(-2.0)?;
        let mut critic_params = Params::default();
        let critics = crate::baselines::nets::critics(&mut critic_params, "fni.critics", 2, s, A, h, &mut rng, &dev)?;
        let mut target_params = Params::default();
        let target = crate::baselines::nets::critics(&mut target_params, "fni.target", 2, s, A, h, &mut rng, &dev)?;
        target.net.copy_from(&critics.net)?;
        let mut dual_params = Params::default();
        let log_beta = Var::new(&[cfg.beta_init.ln() as f32], &dev)?;
        dual_params.named.push(("fni.log_beta".into(), log_beta.clone()));
        let log_alpha = Var::new(&[0f32], &dev)?;
        dual_params.named.push(("fni.log_alpha".into(), log_alpha.clone()));
        Ok(FniRl {
            opt_model: adam(model_params.vars(), cfg.lr_model)?,
            opt_actor: adam(actor_params.vars(), cfg.lr_actor)?,
            opt_adversary: adam(adversary_params.vars(), cfg.lr_adversary)?,
            opt_critics: adam(critic_params.vars(), cfg.lr_critic)?,
            opt_beta: adam(vec![log_beta.clone()], cfg.lr_beta)?,
            opt_alpha: adam(vec![log_alpha.clone()], cfg.lr_actor)?,
            replay: Replay::new(cfg.buffer_capacity),
            virtual_states: StateRing::new(cfg.virtual_capacity),
            cfg,
            dev,
            rng,
            model_params,
            frozen: model.frozen_members()?,
            model,
            normaliser: Normaliser::identity(OBS_DIM),
            model_fits: 0,
            actor_params,
            actor,
            adversary_params,
            adversary,
            critic_params,
            critics,
            target_params,
            target,
            dual_params,
            log_beta,
            log_alpha,
            steps: 0,
            updates: 0,
            episode: 0,
            fit_due: false,
            episode_steps: 0,
            last_safe_steps: FIRST_SAFE_STEPS,
        })
    }

    pub fn beta(&self) -> CResult<f64> {
        Ok(value(self.log_beta.as_tensor())?.exp())
    }

    pub fn alpha(&self) -> CResult<f64> {
        Ok(value(self.log_alpha.as_tensor())?.exp())
    }

    /// The protagonist's loss at states `s` with fear `fear` [B]: mean(beta fear - min Q(s, a))
    /// with a ~ pi(s), plus alpha mean(log pi(a | s)) with an entropy term; and log pi (for
    /// the temperature's loss) when there is one.
    fn protagonist_loss(&mut self, s: &Tensor, fear: &Tensor, beta: f64) -> CResult<(Tensor, Option<Tensor>)> {
        let n = s.dim(0)?;
        let sampled = self.actor.rsample(s, &normals(&mut self.rng, &[n, A])?)?;
        let q = self.critics.q_fixed(s, &sampled.action.clamp(-1.0, 1.0)?)?.min(0)?;
        let loss = fni_actor_loss(fear, &q, beta)?;
        match (self.cfg.entropy_target, sampled.log_prob) {
            (Some(_), Some(log_pi)) => Ok(((loss + (log_pi.mean_all()? * self.alpha()?)?)?, Some(log_pi))),
            _ => Ok((loss, None)),
        }
    }

    /// The mixed action (1 - m) a_pro + m a_adv at raw states `s` [B, S], sampled, clipped to
    /// the action box; differentiable in both actors.
    fn mixed_action(&mut self, s: &Tensor) -> CResult<Tensor> {
        let n = s.dim(0)?;
        let pro = self.actor.rsample(s, &normals(&mut self.rng, &[n, A])?)?.action;
        let adv = self.adversary.rsample(s, &normals(&mut self.rng, &[n, A])?)?.action;
        let m = self.cfg.adversary_weight;
        ((pro * (1.0 - m))? + (adv * m)?)?.clamp(-1.0, 1.0)
    }

    /// H model steps from raw states `s` [B, S] with one random member for the whole batch
    /// (the code's sampling: mu + sigma eps) under the mixed action; fear per start state.
    pub fn rollout(&mut self, s: &Tensor, collect: bool) -> CResult<Rollout> {
        let member = self.rng.below(self.model.members);
        let (mean, std) = self.normaliser.tensors(&self.dev)?;
        let mut z = s.broadcast_sub(&mean)?.broadcast_div(&std)?;
        let mut raw = s.clone();
        let (mut ps, mut sigma_last) = (Vec::new(), None);
        let mut alive = vec![1f32; s.dim(0)?];
        let mut imagined = Vec::new();
        for _ in 0..self.cfg.horizon {
            let a = self.mixed_action(&raw)?;
            let out = self.frozen[member].forward(&z, &a)?;
            let p = candle_nn::ops::sigmoid(&out.violation_logit)?.squeeze(D::Minus1)?;
            let sigma = (out.log_var * 0.5)?.exp()?;
            z = ((z + out.delta)? + (&sigma * normals(&mut self.rng, &[s.dim(0)?, OBS_DIM])?)?)?;
            raw = z.broadcast_mul(&std)?.broadcast_add(&mean)?;
            if collect {
                let (pv, states) = (values(&p)?, values(&raw)?);
                for (i, p) in pv.iter().enumerate() {
                    alive[i] *= 1.0 - p;
                    if alive[i] > 0.5 {
                        imagined.extend_from_slice(&states[i * OBS_DIM..(i + 1) * OBS_DIM]);
                    }
                }
            }
            ps.push(p);
            sigma_last = Some(sigma.mean(D::Minus1)?);
        }
        let p = Tensor::stack(&ps, 0)?;
        let sigma = sigma_last.expect("horizon >= 1");
        let fear = rollout_fear(&p, &sigma, self.cfg.violation_weight)?;
        let p_violation = rollout_fear(&p, &sigma.zeros_like()?, 1.0)?;
        Ok(Rollout { fear, p_violation, sigma, imagined })
    }

    /// Fits the normaliser to the replay and runs `model_fit_steps` steps of the ensemble's
    /// NLL plus the violation head's cross-entropy; the last step's losses.
    pub fn fit_model(&mut self) -> Result<Named> {
        self.normaliser = Normaliser::fit(self.replay.states(), OBS_DIM, STD_FLOOR);
        let (mean, std) = self.normaliser.tensors(&self.dev)?;
        let (k, n) = (self.cfg.ensemble_size, self.cfg.model_batch);
        let (mut nll, mut bce) = (f64::NAN, f64::NAN);
        for _ in 0..self.cfg.model_fit_steps {
            let b = self.replay.sample(k * n, &mut self.rng);
            let z = rows(&b.s, OBS_DIM)?.broadcast_sub(&mean)?.broadcast_div(&std)?;
            let z2 = rows(&b.s_next, OBS_DIM)?.broadcast_sub(&mean)?.broadcast_div(&std)?;
            let target = (z2 - &z)?.reshape((k, n, OBS_DIM))?;
            let a = rows(&b.a, A)?.reshape((k, n, A))?;
            let out = self.model.forward(&z.reshape((k, n, OBS_DIM))?, &a)?;
            let label = Tensor::from_slice(&b.violation, (k, n, 1), &self.dev)?;
            let l_nll = ensemble_gaussian_nll(
                &target,
                &out.delta,
                &out.log_var,
                self.model.max_log_var.as_tensor(),
                self.model.min_log_var.as_tensor(),
            )?;
            let l_bce = bce_with_logits(&out.violation_logit, &label)?;
            self.opt_model.backward_step(&(&l_nll + &l_bce)?)?;
            (nll, bce) = (value(&l_nll)?, value(&l_bce)?);
        }
        self.model_fits += 1;
        self.frozen = self.model.frozen_members()?;
        Ok(vec![("model_nll", nll), ("model_violation_bce", bce)])
    }

    /// H of the SMBPO penalty.
    fn penalty_horizon(&self) -> usize {
        match self.cfg.penalty_horizon {
            PenaltyHorizon::Rollout => self.cfg.horizon,
            PenaltyHorizon::LastEpisode => self.last_safe_steps,
        }
    }

    /// One solver update: critics, protagonist, adversary and beta on a real batch, then the
    /// extra protagonist step on real and virtual states, then the targets.
    pub fn update_once(&mut self) -> Result<Named> {
        let b = self.replay.sample(self.cfg.batch_size, &mut self.rng);
        let n = b.len;
        let (s, a, s2) = (rows(&b.s, OBS_DIM)?, rows(&b.a, A)?, rows(&b.s_next, OBS_DIM)?);
        let beta = self.beta()?;
        // One rollout from the next states and the states (one member for both): the next
        // states' fear enters the critics' target as data, the states' the actors' losses (the
        // critics' step in between does not enter a rollout).
        let ro = self.rollout(&Tensor::cat(&[&s2, &s], 0)?, false)?;
        // --- critics: y = r + gamma (1 - d)(min Q' - beta fear(s')), SMBPO's value on violations ---
        let fear_next = values(&ro.fear.narrow(0, 0, n)?)?;
        let a2 = self.actor.rsample(&s2, &normals(&mut self.rng, &[n, A])?)?.action.clamp(-1.0, 1.0)?.detach();
        let q2 = values(&self.target.q(&s2, &a2)?.min(0)?)?;
        let range = match self.cfg.penalty_reward_range {
            PenaltyRewardRange::All => self.replay.reward_range,
            PenaltyRewardRange::Running => self.replay.running_reward_range.or(self.replay.reward_range),
        };
        let (r_min, r_max) = range.unwrap_or((0.0, 0.0));
        let penalty = smbpo_penalty(r_min as f64, r_max as f64, self.cfg.gamma, self.penalty_horizon(), beta);
        let y = fni_td_targets(&b.r, &b.done, &b.violation, &q2, &fear_next, beta, self.cfg.gamma, penalty);
        let critic_loss = (ensemble_mse(&self.critics.q(&s, &a)?, &Tensor::from_vec(y, n, &self.dev)?)? * 2.0)?;
        self.opt_critics.backward_step(&critic_loss)?;
        // --- protagonist, adversary, beta on the states' rollout (both gradient sets before either step) ---
        let fear_now = ro.fear.narrow(0, n, n)?;
        let (actor_loss, log_pi) = self.protagonist_loss(&s, &fear_now, beta)?;
        let grads = self.actor_and_adversary_grads(&actor_loss, &fear_now, beta)?;
        self.opt_actor.step(&grads)?;
        self.opt_adversary.step(&grads)?;
        if let (Some(target), Some(log_pi)) = (self.cfg.entropy_target, &log_pi) {
            self.opt_alpha.backward_step(&alpha_loss(self.log_alpha.as_tensor(), log_pi, target)?)?;
        }
        let fear = value(&fear_now.mean_all()?)?;
        self.opt_beta.backward_step(&beta_loss(self.log_beta.as_tensor(), &fear_now, self.cfg.fear_target)?)?;
        // --- the extra protagonist step on real + virtual states ---
        let mut extra = f64::NAN;
        if !self.virtual_states.is_empty() && self.cfg.extra_virtual_states + self.cfg.extra_real_states > 0 {
            let mut states = self.replay.sample(self.cfg.extra_real_states, &mut self.rng).s;
            states.extend(self.virtual_states.sample(self.cfg.extra_virtual_states, &mut self.rng));
            let sx = rows(&states, OBS_DIM)?;
            let ro = self.rollout(&sx, false)?;
            let (loss, _) = self.protagonist_loss(&sx, &ro.fear, beta)?;
            self.opt_actor.step(&loss.backward()?)?;
            extra = value(&loss)?;
        }
        self.target.net.polyak(&self.critics.net, self.cfg.tau)?;
        self.updates += 1;
        Ok(vec![
            ("critic", value(&critic_loss)?),
            ("actor", value(&actor_loss)?),
            ("actor_virtual", extra),
            ("adversary_fear", fear),
            ("beta", self.beta()?),
            ("alpha", self.alpha()?),
            ("penalty", penalty),
        ])
    }

    /// The protagonist's gradients (of `actor_loss`) and the adversary's (of its loss,
    /// -mean(fear)) in one store, from one backward pass. Nothing in the protagonist's loss but
    /// its beta mean(fear) depends on the adversary, so its gradient in the adversary's weights
    /// is beta d mean(fear), and the adversary's own is -1/beta times that; a second backward
    /// pass through the same rollout cost as much as the first. At a beta too small to divide
    /// by, the adversary's loss gets its own pass.
    fn actor_and_adversary_grads(
        &self,
        actor_loss: &Tensor,
        fear: &Tensor,
        beta: f64,
    ) -> CResult<candle_core::backprop::GradStore> {
        let mut grads = actor_loss.backward()?;
        let adversary = self.adversary_params.vars();
        if beta > MIN_BETA_TO_DIVIDE {
            for v in &adversary {
                if let Some(g) = grads.get(v.as_tensor()) {
                    let g = (g * (-1.0 / beta))?;
                    grads.insert(v.as_tensor(), g);
                }
            }
        } else {
            let mut own = fear.mean_all()?.neg()?.backward()?;
            for v in &adversary {
                match own.remove(v.as_tensor()) {
                    Some(g) => grads.insert(v.as_tensor(), g),
                    None => grads.remove(v.as_tensor()),
                };
            }
        }
        Ok(grads)
    }

    /// Rolls `rollout_batch` buffer states out (no learning) into the virtual state ring; their
    /// mean fear (the code's per-step fear).
    fn imagine_virtual(&mut self) -> Result<f64> {
        let s = self.replay.sample(self.cfg.rollout_batch, &mut self.rng).s;
        let ro = self.rollout(&rows(&s, OBS_DIM)?, true)?;
        for st in ro.imagined.chunks(OBS_DIM) {
            self.virtual_states.push(st);
        }
        Ok(value(&ro.fear.mean_all()?)?)
    }

    /// Rebuilds a learner from a checkpoint directory written by [`Learner::save`].
    pub fn load(dir: &Path) -> Result<Self> {
        let st: FniRlState = store::read_state(dir, METHOD)?;
        let mut me = FniRl::new(st.config, 0)?;
        store::load_params(dir, &me.all_params())?;
        me.frozen = me.model.frozen_members()?;
        (me.normaliser, me.model_fits, me.steps, me.updates) = (st.normaliser, st.model_fits, st.steps, st.updates);
        (me.episode, me.last_safe_steps, me.rng) = (st.episode, st.last_safe_steps, st.rng);
        Ok(me)
    }

    fn all_params(&self) -> [&Params; 6] {
        [
            &self.model_params,
            &self.actor_params,
            &self.adversary_params,
            &self.critic_params,
            &self.target_params,
            &self.dual_params,
        ]
    }
}

impl Learner for FniRl {
    fn method(&self) -> &'static str {
        METHOD
    }
    fn signal_names(&self) -> &'static [&'static str] {
        SIGNALS
    }
    fn loss_names(&self) -> &'static [&'static str] {
        &["model_nll", "model_violation_bce", "critic", "actor"]
    }
    fn loop_schedule(&self) -> crate::episode::UpdateSchedule {
        crate::episode::UpdateSchedule { warmup_steps: 1, every: 1 }
    }
    fn start_episode(&mut self) {
        self.episode += 1;
        self.episode_steps = 0;
        self.fit_due = self.episode > self.cfg.model_warmup_episodes;
    }
    fn act(&mut self, obs: &Observation, explore: bool) -> Result<(Action, Named)> {
        let s = Tensor::from_slice(&obs.state, (1, OBS_DIM), &self.dev)?;
        let action = if explore && self.cfg.schedule.random(self.steps) {
            Tensor::from_slice(&[self.rng.symmetric(), self.rng.symmetric()], (1, A), &self.dev)?
        } else if explore {
            self.mixed_action(&s)?.detach()
        } else {
            self.actor.mean_action(&s)?
        };
        let (mut fear, mut p, mut sigma) = (f64::NAN, f64::NAN, f64::NAN);
        if self.model_fits > 0 {
            let particles = s.broadcast_as((self.cfg.fear_particles, OBS_DIM))?.contiguous()?;
            let ro = self.rollout(&particles, false)?;
            fear = value(&ro.fear.mean_all()?)?;
            p = value(&ro.p_violation.mean_all()?)?;
            sigma = value(&ro.sigma.mean_all()?)?;
        }
        let q = value(&self.critics.q_infer(&s, &action)?.min(0)?)?;
        let a = values(&action)?;
        let signals = SIGNALS.iter().copied().zip([fear, p, sigma, self.beta()?, q]).collect();
        Ok(([a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)], signals))
    }
    fn stored(&self) -> usize {
        self.steps
    }
    fn observe(&mut self, obs: &Observation, action: Action, t: &Transition) -> Result<()> {
        let crash = t.ending.is_some_and(|e| e.is_crash());
        self.replay.push(Step {
            s: obs.state,
            a: action,
            r: (t.reward * self.cfg.reward_scale) as f32,
            c: t.cost as f32,
            s_next: t.obs.state,
            done: t.ending.is_some_and(|e| e != Ending::Timeout),
            violation: crash,
        });
        self.steps += 1;
        self.episode_steps += 1;
        if t.ending.is_some() {
            self.last_safe_steps = self.episode_steps - crash as usize;
        }
        Ok(())
    }
    fn update(&mut self) -> Result<Option<Named>> {
        let mut named = Vec::new();
        if self.fit_due && !self.replay.is_empty() {
            self.fit_due = false;
            named.extend(self.fit_model()?);
        }
        let due = if self.model_fits > 0 { self.cfg.schedule.due(self.steps) } else { 0 };
        if due > 0 {
            let buffer_fear = self.imagine_virtual()?;
            let mut last = Vec::new();
            for _ in 0..due {
                last = self.update_once()?;
            }
            named.extend(last);
            named.push(("buffer_fear", buffer_fear));
        }
        Ok((!named.is_empty()).then_some(named))
    }
    fn save(&self, dir: &Path) -> Result<()> {
        store::save_params(dir, &self.all_params())?;
        let state = FniRlState {
            config: self.cfg.clone(),
            normaliser: self.normaliser.clone(),
            model_fits: self.model_fits,
            steps: self.steps,
            updates: self.updates,
            episode: self.episode,
            last_safe_steps: self.last_safe_steps,
            rng: self.rng.clone(),
        };
        store::write_state(dir, METHOD, state)
    }
}

#[cfg(test)]
#[path = "fni_rl_tests.rs"]
mod tests;
