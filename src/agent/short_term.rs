//! The short-term policy part (Section 3.3): the deterministic tanh actor, its critic and the
//! critic's target, and their optimisers. Its online step is the risk action projected onto
//! the dynamic fear boundary (eq 12-15); its offline loss is eq (19).

use candle_core::{Result, Tensor};
use candle_nn::Optimizer;

use crate::agent::adam::Adam;

use super::config::{ProjectionMode, ShortTermConfig};
use super::nets::{vec_of, Critics, ShortActor};
use super::params::{NetSpec, Params, Vb};
use super::{adamw, Online, PolicyStep, ACTION_DIM};
use crate::agent::buffer::{Batch, NO_BOUND};
use crate::agent::losses::{ensemble_mse, mean_sq_dist, td_targets};
use crate::agent::projection::{brake_bound, keep_on_road, project, risk_brake_demands, RiskInput};
use crate::env::observation::{LATERAL, OBS_DIM};
use crate::env::{Action, Observation};

pub struct ShortTermPolicy {
    pub actor: ShortActor,
    pub critic: Critics,
    pub target: Critics,
    pub actor_params: Params,
    pub critic_params: Params,
    pub target_params: Params,
    pub opt_actor: Adam,
    pub opt_critic: Adam,
}

/// Eq (19)'s two losses.
pub struct ShortLoss {
    pub critic: Tensor,
    /// -(1 - beta) Q(s, pi(s)) + beta ||pi(s) - a_safe||^2.
    pub actor: Tensor,
}

/// Eq (12)-(15)'s normalised braking bound for an observation.
pub fn bound_of(obs: &Observation, max_brake: f64, cfg: &ShortTermConfig) -> Option<f64> {
    let n: Vec<RiskInput> = obs
        .neighbours
        .iter()
        .filter(|n| n.id.is_some())
        .map(|n| RiskInput { dist: n.dist, closing: n.closing_speed, bearing: n.bearing })
        .collect();
    brake_bound(&risk_brake_demands(&n, cfg.dist_risk, cfg.ttc_risk, cfg.dist_min), max_brake)
}

/// The safe action: `risk` projected onto the bound (per the projection ablation), then kept
/// on the road at lateral offset `lateral`.
pub fn safe_action(risk: Action, bound: Option<f64>, lateral: f64, mode: ProjectionMode) -> Action {
    keep_on_road(project(risk, bound, mode), lateral, mode)
}

impl ShortTermPolicy {
    /// The networks this part draws.
    pub fn nets(cfg: &ShortTermConfig) -> Vec<NetSpec> {
        let (s, a, h, n) = (OBS_DIM, ACTION_DIM, cfg.hidden, cfg.critics);
        vec![
            Critics::spec("short_critics", n, s, a, h),
            Critics::spec("short_target", n, s, a, h),
            ShortActor::spec(s, a, h),
        ]
    }

    /// From `vb` = the root (parameters `short_actor.*`, `short_critics.*`, `short_target.*`).
    pub fn new(cfg: &ShortTermConfig, vb: Vb) -> Result<Self> {
        let (mut actor_params, mut critic_params, mut target_params) =
            (Params::default(), Params::default(), Params::default());
        let critic = Critics::new(&vb.pp("short_critics"), &mut critic_params)?;
        let target = Critics::new(&vb.pp("short_target"), &mut target_params)?;
        target.net.copy_from(&critic.net)?;
        let actor = ShortActor::new(&vb.pp("short_actor"), &mut actor_params)?;
        let opt_actor = adamw(actor_params.vars(), cfg.lr_short_actor)?;
        let opt_critic = adamw(critic_params.vars(), cfg.lr_critic)?;
        Ok(ShortTermPolicy { actor, critic, target, actor_params, critic_params, target_params, opt_actor, opt_critic })
    }

    /// Eq (12)-(15): the risk action plus exploration noise (none when frozen), projected.
    pub fn step(&self, obs: &Observation, max_brake: f64, on: &mut Online) -> Result<(Action, PolicyStep)> {
        let s = Tensor::from_slice(&obs.state, (1, OBS_DIM), &candle_core::Device::Cpu)?;
        let a = vec_of(&self.actor.infer(&s)?)?;
        let noise = if on.learning { on.short.short_noise as f32 } else { 0.0 };
        let risk = [a[0] + noise * on.rng.normal(), a[1] + noise * on.rng.normal()];
        let bound = bound_of(obs, max_brake, &on.short);
        let safe = safe_action(risk, bound, obs.state[LATERAL] as f64, on.switches.projection);
        Ok((safe, PolicyStep::Short { risk_action: risk, safe_action: safe, brake_bound: bound }))
    }

    /// Eq (19) on short-term rows `sb`: the critic's TD error, the next safe action being the
    /// actor's, projected with s' 's stored bound; and the actor's loss.
    pub fn loss(&self, sb: &Batch, cfg: &ShortTermConfig, projection: ProjectionMode) -> Result<ShortLoss> {
        let dev = &candle_core::Device::Cpu;
        let rows = |v: &[f32], cols: usize| Tensor::from_slice(v, (v.len() / cols, cols), dev);
        let (s, a, s2) = (rows(&sb.s, OBS_DIM)?, rows(&sb.a, ACTION_DIM)?, rows(&sb.s_next, OBS_DIM)?);
        let raw_next = self.actor.infer(&s2)?.flatten_all()?.to_vec1::<f32>()?;
        let mut safe_next = Vec::with_capacity(raw_next.len());
        for (i, a) in raw_next.chunks(ACTION_DIM).enumerate() {
            let bound = (sb.bound_next[i] < NO_BOUND).then_some(sb.bound_next[i] as f64);
            let lateral = sb.s_next[i * OBS_DIM + LATERAL] as f64;
            safe_next.extend(safe_action([a[0], a[1]], bound, lateral, projection));
        }
        let a2 = rows(&safe_next, ACTION_DIM)?;
        let q_next: Vec<f32> = self.target.mean_q_infer(&s2, &a2)?.to_vec1()?;
        let y = Tensor::from_vec(td_targets(&sb.r, &sb.done, &q_next, cfg.gamma), sb.len, dev)?;
        let critic = ensemble_mse(&self.critic.q(&s, &a)?, &y)?;
        let a_hat = self.actor.forward(&s)?;
        let q = self.critic.mean_q_fixed(&s, &a_hat)?.mean_all()?;
        let imitation = mean_sq_dist(&a_hat, &a)?;
        let actor = ((q * -(1.0 - cfg.imitation_weight))? + (imitation * cfg.imitation_weight)?)?;
        Ok(ShortLoss { critic, actor })
    }

    pub fn step_critic(&mut self, grads: &candle_core::backprop::GradStore) -> Result<()> {
        self.opt_critic.step(grads)
    }

    pub fn step_actor(&mut self, grads: &candle_core::backprop::GradStore) -> Result<()> {
        self.opt_actor.step(grads)
    }

    pub fn polyak_target(&self, tau: f64) -> Result<()> {
        self.target.net.polyak(&self.critic.net, tau)
    }
}
