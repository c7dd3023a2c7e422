//! The long-term policy part (Section 3.2): the tanh-Gaussian actor and its Polyak-averaged
//! copy (pi_old of eq 11), the reward and cost critics with their targets, the duals lambda
//! and eta, and their optimisers. Its online step is the E-step and M-step of eq (5)-(11); its
//! offline loss is eq (18).

use std::time::Instant;

use candle_core::{Result, Tensor};
use candle_nn::Optimizer;

use crate::agent::adam::Adam;

use super::config::LongTermConfig;
use super::nets::{
    gaussian_kl, mean_penalty, repeat_rows, sample_tanh_gaussian, tanh_gaussian_log_prob, vec_of, Actor, Critics,
};
use super::params::{NetSpec, Params, Vb};
use super::{adamw, Online, PolicyStep, Switches, ACTION_DIM};
use crate::agent::buffer::{Batch, ReplayBuffer, Rows};
use crate::agent::losses::{ensemble_mse, td_targets};
use crate::agent::posterior::{
    advantages, e_step_signal, eta_start, fear_cost, fit_eta, fit_eta_batch, posterior_weights, solve_lambda,
    update_lambda, weight_entropy,
};
use crate::env::observation::OBS_DIM;
use crate::env::Action;
use crate::profile::Phase;
use crate::rng::Rng;

pub struct LongTermPolicy {
    pub actor: Actor,
    /// pi_old of eq (11)'s KL: a Polyak-averaged copy of the actor (with one M-step per
    /// environment step, the KL to theta_{t-1} itself would have zero gradient).
    pub actor_target: Actor,
    pub reward_critics: Critics,
    pub cost_critics: Critics,
    pub reward_target: Critics,
    pub cost_target: Critics,
    pub actor_params: Params,
    pub actor_target_params: Params,
    /// The reward and cost critics (one optimiser).
    pub critic_params: Params,
    pub target_params: Params,
    pub opt_actor: Adam,
    pub opt_critics: Adam,
    /// Eq (7)'s duals: the fear cost multiplier and the KL temperature.
    pub lambda: f64,
    pub eta: f64,
}

/// Q_R and Psi of every E-step candidate (state-major), and each reward critic's Q_R of the
/// first state's candidates (`posterior::EStepSignal`).
type CandidateValues = (Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

/// Eq (18)'s two critic losses.
pub struct CriticLoss {
    pub reward: Tensor,
    pub cost: Tensor,
}

fn state_rows(s: &[f32]) -> Result<Tensor> {
    Tensor::from_slice(s, (s.len() / OBS_DIM, OBS_DIM), &candle_core::Device::Cpu)
}

impl LongTermPolicy {
    /// The networks this part draws.
    pub fn nets(cfg: &LongTermConfig) -> Vec<NetSpec> {
        let (s, a, h, n) = (OBS_DIM, ACTION_DIM, cfg.hidden, cfg.critics);
        vec![
            Actor::spec("actor", s, a, h),
            Actor::spec("actor_target", s, a, h),
            Critics::spec("reward_critics", n, s, a, h),
            Critics::spec("cost_critics", n, s, a, h),
            Critics::spec("reward_target", n, s, a, h),
            Critics::spec("cost_target", n, s, a, h),
        ]
    }

    /// From `vb` = the root (parameters `actor.*`, `actor_target.*`, `reward_critics.*`, ...);
    /// the targets start as copies of their sources.
    pub fn new(cfg: &LongTermConfig, vb: Vb) -> Result<Self> {
        let (mut actor_params, mut actor_target_params) = (Params::default(), Params::default());
        let actor = Actor::new(&vb.pp("actor"), &mut actor_params, cfg.actor_log_std_min)?;
        let actor_target = Actor::new(&vb.pp("actor_target"), &mut actor_target_params, cfg.actor_log_std_min)?;
        actor_target.net.copy_from(&actor.net)?;
        let (mut critic_params, mut target_params) = (Params::default(), Params::default());
        let reward_critics = Critics::new(&vb.pp("reward_critics"), &mut critic_params)?;
        let cost_critics = Critics::new(&vb.pp("cost_critics"), &mut critic_params)?;
        let reward_target = Critics::new(&vb.pp("reward_target"), &mut target_params)?;
        let cost_target = Critics::new(&vb.pp("cost_target"), &mut target_params)?;
        reward_target.net.copy_from(&reward_critics.net)?;
        cost_target.net.copy_from(&cost_critics.net)?;
        let opt_actor = adamw(actor_params.vars(), cfg.lr_actor)?;
        let opt_critics = adamw(critic_params.vars(), cfg.lr_critic)?;
        Ok(LongTermPolicy {
            actor,
            actor_target,
            reward_critics,
            cost_critics,
            reward_target,
            cost_target,
            actor_params,
            actor_target_params,
            critic_params,
            target_params,
            opt_actor,
            opt_critics,
            lambda: cfg.lambda_init,
            eta: cfg.eta_init,
        })
    }

    /// Step 1 of the online step: `nc` candidates from the old long-term policy at `s`
    /// (candidate 0 is the prior action), [N_c, A], detached.
    /// The last `explore` of them are uniform in [-1, 1]^2 instead
    /// (`AgentConfig::explore_candidates`).
    pub fn sample_candidates(&self, s: &[f32], nc: usize, explore: usize, rng: &mut Rng) -> Result<Tensor> {
        let (mu, ls) = self.actor.dist_infer(&state_rows(s)?)?;
        let drawn = sample_tanh_gaussian(
            &mu.broadcast_as((nc, ACTION_DIM))?.contiguous()?,
            &ls.broadcast_as((nc, ACTION_DIM))?.contiguous()?,
            rng,
        )?;
        with_uniform_tail(drawn, nc, explore, rng)
    }

    /// Eq (5)-(6) and the advantages of eq (9) for M states' candidates (M x N_c rows,
    /// state-major), at the shared lambda: (Psi, Q_R - lambda Psi) per candidate.
    pub fn advantages_of(
        &self,
        states: &[f32],
        candidates: &Tensor,
        fears: &[f64],
        cfg: &LongTermConfig,
        sw: &Switches,
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        let (q_r, psi, _) = self.reward_and_fear_cost(states, candidates, fears, cfg, sw)?;
        let lambda = if sw.fear_cost_multiplier { self.lambda } else { 0.0 };
        Ok((psi.clone(), advantages(&q_r, &psi, lambda)))
    }

    /// Eq (5)-(6) for M states' candidates (M x N_c rows, state-major): (Q_R, Psi) per
    /// candidate, and each reward critic's values of the first state's candidates.
    fn reward_and_fear_cost(
        &self,
        states: &[f32],
        candidates: &Tensor,
        fears: &[f64],
        cfg: &LongTermConfig,
        sw: &Switches,
    ) -> Result<CandidateValues> {
        let n = candidates.dim(0)?;
        let m = states.len() / OBS_DIM;
        // Candidates per state; `q_infer_at_states` refuses rows that are not m x per.
        let Some(per) = n.checked_div(m) else {
            candle_core::bail!("E-step: {n} candidate rows and no state (states of {} values)", states.len());
        };
        let st = state_rows(states)?;
        let members = self.reward_critics.q_infer_at_states(&st, candidates, per)?;
        let q_r: Vec<f64> = vec_of(&members.mean(0)?)?.into_iter().map(f64::from).collect();
        let first: Vec<Vec<f32>> = members.narrow(1, 0, per)?.to_vec2()?;
        let first = first.into_iter().map(|v| v.into_iter().map(f64::from).collect()).collect();
        let q_c: Vec<f64> = vec_of(&self.cost_critics.q_infer_at_states(&st, candidates, per)?.mean(0)?)?
            .into_iter()
            .map(f64::from)
            .collect();
        let psi: Vec<f64> =
            q_c.iter().zip(fears).map(|(c, f)| fear_cost(*c, *f, cfg.phi, cfg.gamma, sw.fear_in_cost)).collect();
        Ok((q_r, psi, first))
    }

    /// eta for each of the E-step's states (`adv`, one slice per state): eq (7)'s KL dual over
    /// the batch, one eta shared by the states; or with `AgentConfig::eta_per_state` each
    /// state's own dual, started at its small-KL solution (`posterior::eta_start`: the states'
    /// spreads differ by orders of magnitude, so no one warm start serves them all). Refitted
    /// only while learning with the trust region on; else the current eta for every state. The
    /// first (the current state's) becomes `self.eta`.
    fn fit_etas(&mut self, adv: &[&[f64]], fit: bool, cfg: &LongTermConfig) -> Vec<f64> {
        let etas = if !fit {
            vec![self.eta; adv.len()]
        } else if cfg.eta_per_state {
            adv.iter().map(|a| fit_eta(a, eta_start(a, cfg.eps_kl, self.eta), cfg.eps_kl, cfg.eta_steps)).collect()
        } else {
            vec![fit_eta_batch(adv, self.eta, cfg.eps_kl, cfg.eta_steps); adv.len()]
        };
        self.eta = etas[0];
        etas
    }

    /// The advantages Q_R - lambda_s Psi of every state's candidates with eq (7) solved at each
    /// state (`AgentConfig::lambda_per_state`, `posterior::solve_lambda`) at that state's
    /// temperature `etas[s]`; and the first state's lambda.
    fn per_state_advantages(q_r: &[f64], psi: &[f64], nc: usize, etas: &[f64], eps_fear: f64) -> (Vec<f64>, f64) {
        let mut adv = Vec::with_capacity(q_r.len());
        let mut first = 0.0;
        for (i, (q, p)) in q_r.chunks(nc).zip(psi.chunks(nc)).enumerate() {
            let lambda = solve_lambda(q, p, etas[i], eps_fear);
            if i == 0 {
                first = lambda;
            }
            adv.extend(advantages(q, p, lambda));
        }
        (adv, first)
    }

    /// Eq (11)'s s_t ~ Buff: `online_batch` buffer states drawn uniformly, each with N_c fresh
    /// candidates from the old policy, joining the current state. Their Fear is the one the
    /// online step imagined at that state when it was visited (stored in the row), the same for
    /// every candidate: imagining 16 x N_c more candidates a step cost 17 times the current
    /// state's imagination (100 ms a step at the default sizes, `brainsad bench train`), and a
    /// Fear shared by a state's candidates cancels in its weights (eq 9's softmax), so it moves
    /// only lambda's E_q[Psi]. Returns (the states, their candidates, their Fear), the current
    /// state's first.
    fn e_step_batch(
        &self,
        s: &[f32],
        candidates: &Tensor,
        fears: &[f64],
        cfg: &LongTermConfig,
        buffer: &ReplayBuffer,
        rng: &mut Rng,
    ) -> Result<(Vec<f32>, Tensor, Vec<f64>)> {
        let batch = buffer.sample(cfg.online_batch, Rows::All, rng);
        if batch.len == 0 {
            return Ok((s.to_vec(), candidates.clone(), fears.to_vec()));
        }
        let nc = cfg.candidates;
        let (mu, ls) = self.actor.dist_infer(&state_rows(&batch.s)?)?;
        let drawn_cands = with_uniform_tail(
            sample_tanh_gaussian(&repeat_rows(&mu, nc)?, &repeat_rows(&ls, nc)?, rng)?,
            nc,
            cfg.explore_candidates,
            rng,
        )?;
        let mut states = s.to_vec();
        states.extend(batch.s);
        let mut all_fears = fears.to_vec();
        all_fears.extend(batch.fear.iter().flat_map(|f| std::iter::repeat_n(*f as f64, nc)));
        Ok((states, Tensor::cat(&[candidates, &drawn_cands], 0)?, all_fears))
    }

    /// Eq (6)-(11) for the current state and candidates: the executed action and what the
    /// step computed.
    pub fn step(
        &mut self,
        s: &[f32],
        candidates: &Tensor,
        fears: &[f64],
        on: &mut Online,
    ) -> Result<(Action, PolicyStep)> {
        let (cfg, sw) = (&on.long, on.switches);
        let nc = candidates.dim(0)?;
        let t = Instant::now();
        // The duals (eta, lambda) move with the M-step: not before the critics they read have
        // trained (Section 3.4's order), and never in evaluation.
        let learn = on.learning && on.stage.m_step;
        // The E-step's states: the current one, and while learning buffer states too (eq 11).
        let (states, cands, all_fears) = if learn {
            self.e_step_batch(s, candidates, fears, cfg, on.buffer, on.rng)?
        } else {
            (s.to_vec(), candidates.clone(), fears.to_vec())
        };
        let (q_r, psi, first_members) = self.reward_and_fear_cost(&states, &cands, &all_fears, cfg, sw)?;
        let per_state_lambda = sw.fear_cost_multiplier && cfg.lambda_per_state;
        let fit_eta = sw.kl_weight.is_some() && learn;
        let (adv, etas) = if per_state_lambda {
            // Eq (7) at each state. eta is fitted to Q_R alone: a state whose bound needs a
            // large lambda would otherwise raise the shared eta and flatten every other
            // state's weights. The weights then meet the fear bound at their state, and the
            // trust region where lambda is 0.
            let etas = self.fit_etas(&q_r.chunks(nc).collect::<Vec<_>>(), fit_eta, cfg);
            let (adv, lambda) = Self::per_state_advantages(&q_r, &psi, nc, &etas, cfg.eps_fear);
            // The recorded lambda is the current state's, and like eta it moves only while
            // learning (in evaluation the weights do not reach the executed action).
            if learn {
                self.lambda = lambda;
            }
            (adv, etas)
        } else {
            let lambda = if sw.fear_cost_multiplier { self.lambda } else { 0.0 };
            let adv = advantages(&q_r, &psi, lambda);
            let etas = self.fit_etas(&adv.chunks(nc).collect::<Vec<_>>(), fit_eta, cfg);
            (adv, etas)
        };
        let per_state: Vec<&[f64]> = adv.chunks(nc).collect();
        let w: Vec<f64> = per_state.iter().zip(&etas).flat_map(|(a, eta)| posterior_weights(a, *eta)).collect();
        if sw.fear_cost_multiplier && !per_state_lambda && learn {
            // E_q[Psi], the mean over the states.
            let expected: f64 = w.iter().zip(&psi).map(|(w, p)| w * p).sum::<f64>() / per_state.len() as f64;
            self.lambda = update_lambda(self.lambda, expected, cfg.eps_fear, cfg.lambda_lr);
        }
        let t = on.profile.lap(Phase::EStep, t);
        // The M-step waits for the critics it reads (Section 3.4's order, `training_stage`).
        let actor_loss =
            if learn { Some(self.m_step(&states, &cands, &w, sw.kl_weight.unwrap_or(0.0), cfg)?) } else { None };
        let t = on.profile.lap(Phase::MStep, t);
        let accel: Vec<f64> = vec_of(&candidates.narrow(1, 1, 1)?.flatten_all()?)?.into_iter().map(f64::from).collect();
        let step = PolicyStep::Long {
            weight_entropy: weight_entropy(&w[..nc]),
            weights: w[..nc].to_vec(),
            actor_loss,
            e_step: e_step_signal(&first_members, &accel, &w[..nc]),
        };
        // The executed action: sampled from the updated policy theta_t (its mean when frozen).
        let (mu, ls) = self.actor.dist_infer(&state_rows(s)?)?;
        let a = if on.learning { vec_of(&sample_tanh_gaussian(&mu, &ls, on.rng)?)? } else { vec_of(&mu.tanh()?)? };
        on.profile.lap(Phase::LongAction, t);
        Ok(([a[0], a[1]], step))
    }

    /// Eq (11), one gradient step: -(1/M) sum_s sum_i w_si log pi_theta(a_si | s) + beta_KL
    /// KL(pi_theta || pi_old) at the M states `s` (back to back; `candidates` and `w` are M x N_c,
    /// state-major, each state's weights summing to 1). Returns the loss before the step.
    pub fn m_step(
        &mut self,
        s: &[f32],
        candidates: &Tensor,
        w: &[f64],
        kl_weight: f64,
        cfg: &LongTermConfig,
    ) -> Result<f64> {
        let n = candidates.dim(0)?;
        let m = s.len() / OBS_DIM;
        let st = state_rows(s)?;
        let (mu, ls) = self.actor.dist(&st)?;
        let wt = Tensor::from_vec(w.iter().map(|x| *x as f32).collect::<Vec<_>>(), n, st.device())?;
        let logp = tanh_gaussian_log_prob(&repeat_rows(&mu, n / m)?, &repeat_rows(&ls, n / m)?, candidates)?;
        let mut loss = (((logp * wt)?.sum_all()? / m as f64)?.neg()? + (mean_penalty(&mu)? * cfg.actor_mean_penalty)?)?;
        if kl_weight > 0.0 {
            let (mu_o, ls_o) = self.actor_target.dist_infer(&st)?;
            let kl = gaussian_kl(&mu, &ls, &mu_o.detach(), &ls_o.detach())?.mean_all()?;
            loss = (loss + (kl * kl_weight)?)?;
        }
        let value = loss.to_scalar::<f32>()? as f64;
        self.opt_actor.backward_step(&loss)?;
        self.actor_target.net.polyak(&self.actor.net, cfg.tau)?;
        Ok(value)
    }

    /// Eq (18) on long-term rows `lb`: TD errors of the reward and cost critics, the next
    /// actions sampled from the current policy.
    pub fn critic_loss(&self, lb: &Batch, gamma: f64, rng: &mut Rng) -> Result<CriticLoss> {
        let dev = &candle_core::Device::Cpu;
        let rows = |v: &[f32], cols: usize| Tensor::from_slice(v, (v.len() / cols, cols), dev);
        let (s, a, s2) = (rows(&lb.s, OBS_DIM)?, rows(&lb.a, ACTION_DIM)?, rows(&lb.s_next, OBS_DIM)?);
        let (mu, ls) = self.actor.dist_infer(&s2)?;
        let eps = Tensor::from_vec(rng.normals(lb.len * ACTION_DIM), (lb.len, ACTION_DIM), dev)?;
        let a2 = (mu + (ls.exp()? * eps)?)?.tanh()?.detach();
        let qr_next: Vec<f32> = self.reward_target.mean_q_infer(&s2, &a2)?.to_vec1()?;
        let qc_next: Vec<f32> = self.cost_target.mean_q_infer(&s2, &a2)?.to_vec1()?;
        let yr = Tensor::from_vec(td_targets(&lb.r, &lb.done, &qr_next, gamma), lb.len, dev)?;
        let yc = Tensor::from_vec(td_targets(&lb.c, &lb.done, &qc_next, gamma), lb.len, dev)?;
        Ok(CriticLoss {
            reward: ensemble_mse(&self.reward_critics.q(&s, &a)?, &yr)?,
            cost: ensemble_mse(&self.cost_critics.q(&s, &a)?, &yc)?,
        })
    }

    /// Steps the critics' optimiser on `grads` and moves the targets towards the critics.
    pub fn step_critics(&mut self, grads: &candle_core::backprop::GradStore) -> Result<()> {
        self.opt_critics.step(grads)
    }

    pub fn polyak_targets(&self, tau: f64) -> Result<()> {
        self.reward_target.net.polyak(&self.reward_critics.net, tau)?;
        self.cost_target.net.polyak(&self.cost_critics.net, tau)
    }
}

/// `candidates` (M states' blocks of `nc` rows, state-major) with the last `explore` rows of
/// every block replaced by actions uniform in [-1, 1]^2 (`AgentConfig::explore_candidates`);
/// unchanged when `explore` is 0. At most `nc - 1`: candidate 0 stays the policy's.
fn with_uniform_tail(candidates: Tensor, nc: usize, explore: usize, rng: &mut Rng) -> Result<Tensor> {
    let explore = explore.min(nc.saturating_sub(1));
    if explore == 0 {
        return Ok(candidates);
    }
    let mut rows = vec_of(&candidates.flatten_all()?)?;
    for block in rows.chunks_mut(nc * ACTION_DIM) {
        for v in &mut block[(nc - explore) * ACTION_DIM..] {
            *v = rng.symmetric();
        }
    }
    Tensor::from_vec(rows, candidates.shape(), candidates.device())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exploring_candidates_replace_each_blocks_tail_with_uniform_actions() {
        // Two states' blocks of 4 candidates, all at 0.5: with 2 exploring, rows 2-3 and 6-7 are
        // redrawn in [-1, 1], rows 0-1 and 4-5 stay the policy's.
        let dev = candle_core::Device::Cpu;
        let c = Tensor::from_vec(vec![0.5f32; 8 * ACTION_DIM], (8, ACTION_DIM), &dev).unwrap();
        let mut rng = Rng::new(7);
        let out = vec_of(&with_uniform_tail(c.clone(), 4, 2, &mut rng).unwrap().flatten_all().unwrap()).unwrap();
        let row = |i: usize| &out[i * ACTION_DIM..(i + 1) * ACTION_DIM];
        for i in [0, 1, 4, 5] {
            assert_eq!(row(i), [0.5, 0.5], "row {i}");
        }
        for i in [2, 3, 6, 7] {
            assert!(row(i).iter().all(|v| (-1.0..=1.0).contains(v) && *v != 0.5), "row {i}: {:?}", row(i));
        }
        // 0 leaves them alone; more than N_c - 1 keeps candidate 0 (the prior's).
        let same = with_uniform_tail(c.clone(), 4, 0, &mut rng).unwrap();
        assert_eq!(vec_of(&same.flatten_all().unwrap()).unwrap(), vec![0.5f32; 16]);
        let all = vec_of(&with_uniform_tail(c, 4, 9, &mut rng).unwrap().flatten_all().unwrap()).unwrap();
        assert_eq!(&all[..2], [0.5, 0.5]);
        assert!(all[2..8].iter().all(|v| *v != 0.5));
    }
}
