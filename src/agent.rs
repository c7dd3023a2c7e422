//! The Brain-SAD agent: its networks and state, and the online step of Section 3.1-3.3.
//!
//! One call of [`Agent::act`] reads top to bottom like the paper:
//! 1. sample N_c candidates from the old long-term policy (eq 2, 5);
//! 2. imagine L steps from each with the K-member ensemble: Fear per candidate (eq 2-3, 6);
//! 3. update NE / 5-HT from the first candidate's Fear (the "one prior action") and gate (eq 4);
//! 4. long-term: Psi, posterior weights, eta and lambda, one M-step, then sample the executed
//!    action from the updated policy (eq 6-11); short-term: the risk action projected onto the
//!    dynamic fear boundary (eq 12-15).
//!
//! Storing the transition and the offline update (eq 16-20) are in `agent_offline`.

use std::time::Instant;

use candle_core::{DType, Device, Result, Tensor, Var, D};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};

use crate::agent_config::{AgentConfig, GateMode};
use crate::buffer::{ReplayBuffer, Rows};
use crate::env::{Action, Observation};
use crate::fear::{fear_signal, gate_step, GateParams, Signals};
use crate::losses::GateTensors;
use crate::nets::{gaussian_kl, mean_penalty, tanh_gaussian_log_prob, Actor, Critics, EnvModel, Normaliser, Params, ShortActor};
use crate::observation::OBS_DIM;
use crate::posterior::{advantages, fear_cost, fit_eta_batch, posterior_weights, update_lambda, weight_entropy};
use crate::observation::LATERAL;
use crate::projection::{brake_bound, keep_on_road, project, risk_brake_demands, RiskInput};
use crate::profile::{Phase, Profile};
use crate::rng::Rng;

pub const ACTION_DIM: usize = 2;

/// What one online step computed: the per-step values for metrics and traces.
#[derive(Debug, Clone, PartialEq)]
pub struct StepTrace {
    /// Fear of the prior action (eq 3), and its two parts.
    pub fear: f64,
    pub p_col: f64,
    pub deviation: f64,
    pub ne: f64,
    pub serotonin: f64,
    pub gate: f64,
    /// Selected policy: true = long-term.
    pub long: bool,
    /// Long-term: the candidates' posterior weights and their entropy.
    pub weights: Vec<f64>,
    pub weight_entropy: f64,
    /// Short-term: the risk action and its projection; the bound used.
    pub risk_action: Option<Action>,
    pub safe_action: Option<Action>,
    pub brake_bound: Option<f64>,
    pub lambda: f64,
    pub eta: f64,
    /// The M-step's loss (long-term steps).
    pub actor_loss: Option<f64>,
    /// The executed action.
    pub action: Action,
}

fn adamw(vars: Vec<Var>, lr: f64) -> Result<AdamW> {
    AdamW::new(vars, ParamsAdamW { lr, weight_decay: 0.0, ..ParamsAdamW::default() })
}

/// Each row of `t` [M, D] repeated `per` times in a row: [M * per, D] (state-major, as the
/// batched E-step and M-step lay out a state's candidates).
fn repeat_rows(t: &Tensor, per: usize) -> Result<Tensor> {
    let (m, d) = t.dims2()?;
    t.unsqueeze(1)?.broadcast_as((m, per, d))?.reshape((m * per, d))
}

fn vec_of(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()
}

/// Every network, its optimiser, and the agent's non-network state.
pub struct Agent {
    pub cfg: AgentConfig,
    pub dev: Device,
    pub rng: Rng,
    pub model_params: Params,
    pub model: EnvModel,
    pub actor_params: Params,
    pub actor: Actor,
    /// pi_old of eq (11)'s KL: a Polyak-averaged copy of the actor (with one M-step per
    /// environment step, the KL to theta_{t-1} itself would have zero gradient).
    pub actor_target_params: Params,
    pub actor_target: Actor,
    pub critic_params: Params,
    pub reward_critics: Critics,
    pub cost_critics: Critics,
    pub short_critic: Critics,
    pub target_params: Params,
    pub reward_target: Critics,
    pub cost_target: Critics,
    pub short_target: Critics,
    pub short_params: Params,
    pub short_actor: ShortActor,
    /// eq (4)'s trainable parameters: raw eta_NE, gamma_NE, eta_5HT, gamma_5HT (each through a
    /// sigmoid), then W_5HT, W_NE and bias as they are.
    pub gate_params: Params,
    pub gate_raw: [Var; 7],
    pub gate: GateParams,
    pub opt_model: AdamW,
    pub opt_actor: AdamW,
    pub opt_critics: AdamW,
    pub opt_short: AdamW,
    pub opt_gate: AdamW,
    pub normaliser: Normaliser,
    pub fitted_at: usize,
    pub buffer: ReplayBuffer,
    pub signals: Signals,
    pub lambda: f64,
    pub eta: f64,
    /// Environment steps taken and offline updates made.
    pub steps: usize,
    pub updates: usize,
    pub episode: u32,
    pub episode_step: u32,
    /// Learning on (training) or off (evaluation: the frozen policy's mean action, no M-step,
    /// no dual updates, no short-term exploration noise). See [`Agent::freeze`].
    pub learning: bool,
    /// Time per phase of the online step and the offline update (src/profile.rs).
    pub profile: Profile,
}

/// Which parts of the offline update (eq 20) and the online M-step are trained yet, in
/// Section 3.4's order (`AgentConfig::gate_from_update` and after).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrainingStage {
    pub gate: bool,
    pub critics: bool,
    pub m_step: bool,
}

fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

impl Agent {
    pub fn new(cfg: AgentConfig, seed: u64) -> Result<Self> {
        let dev = Device::Cpu;
        let mut rng = Rng::new(seed);
        let (s, a, h) = (OBS_DIM, ACTION_DIM, cfg.hidden);
        let mut model_params = Params::default();
        let model = EnvModel::new(&mut model_params, cfg.ensemble_size, s, a, h, &mut rng, &dev)?;
        let mut actor_params = Params::default();
        let actor = Actor::new(&mut actor_params, "actor", s, a, h, cfg.actor_log_std_min, &mut rng, &dev)?;
        let mut actor_target_params = Params::default();
        let actor_target = Actor::new(&mut actor_target_params, "actor_target", s, a, h, cfg.actor_log_std_min, &mut rng, &dev)?;
        actor_target.net.copy_from(&actor.net)?;
        let n = cfg.critics;
        let mut critic_params = Params::default();
        let reward_critics = Critics::new(&mut critic_params, "reward_critics", n, s, a, h, &mut rng, &dev)?;
        let cost_critics = Critics::new(&mut critic_params, "cost_critics", n, s, a, h, &mut rng, &dev)?;
        let short_critic = Critics::new(&mut critic_params, "short_critics", n, s, a, h, &mut rng, &dev)?;
        let mut target_params = Params::default();
        let reward_target = Critics::new(&mut target_params, "reward_target", n, s, a, h, &mut rng, &dev)?;
        let cost_target = Critics::new(&mut target_params, "cost_target", n, s, a, h, &mut rng, &dev)?;
        let short_target = Critics::new(&mut target_params, "short_target", n, s, a, h, &mut rng, &dev)?;
        reward_target.net.copy_from(&reward_critics.net)?;
        cost_target.net.copy_from(&cost_critics.net)?;
        short_target.net.copy_from(&short_critic.net)?;
        let mut short_params = Params::default();
        let short_actor = ShortActor::new(&mut short_params, s, a, h, &mut rng, &dev)?;
        let mut gate_params = Params::default();
        let (e0, g0) = (logit(cfg.gate_eta_init), logit(cfg.gate_gamma_init));
        let (w0, b0) = (cfg.gate_w_init as f32, cfg.gate_bias_init as f32);
        let mut raw = Vec::new();
        for (name, v) in [
            ("gate.eta_ne", e0),
            ("gate.gamma_ne", g0),
            ("gate.eta_5ht", e0),
            ("gate.gamma_5ht", g0),
            ("gate.w_5ht", w0),
            ("gate.w_ne", w0),
            ("gate.bias", b0),
        ] {
            let var = Var::from_tensor(&Tensor::new(v, &dev)?)?;
            gate_params.named.push((name.into(), var.clone()));
            raw.push(var);
        }
        let gate_raw: [Var; 7] = raw.try_into().map_err(|_| candle_core::Error::Msg("gate".into()))?;
        let opt_model = adamw(model_params.vars(), cfg.lr_model)?;
        let opt_actor = adamw(actor_params.vars(), cfg.lr_actor)?;
        let opt_critics = adamw(critic_params.vars(), cfg.lr_critic)?;
        let opt_short = adamw(short_params.vars(), cfg.lr_short_actor)?;
        let opt_gate = adamw(gate_params.vars(), cfg.lr_gate)?;
        let mut agent = Agent {
            buffer: ReplayBuffer::new(cfg.buffer_capacity),
            lambda: cfg.lambda_init,
            eta: cfg.eta_init,
            cfg,
            dev,
            rng,
            model_params,
            model,
            actor_params,
            actor,
            actor_target_params,
            actor_target,
            critic_params,
            reward_critics,
            cost_critics,
            short_critic,
            target_params,
            reward_target,
            cost_target,
            short_target,
            short_params,
            short_actor,
            gate_params,
            gate_raw,
            gate: GateParams { eta_ne: 0.0, gamma_ne: 0.0, eta_5ht: 0.0, gamma_5ht: 0.0, w_5ht: 1.0, w_ne: 1.0, bias: 0.0 },
            opt_model,
            opt_actor,
            opt_critics,
            opt_short,
            opt_gate,
            normaliser: Normaliser::identity(OBS_DIM),
            fitted_at: 0,
            signals: Signals::default(),
            steps: 0,
            updates: 0,
            episode: 0,
            episode_step: 0,
            learning: true,
            profile: Profile::new(),
        };
        agent.refresh_gate()?;
        Ok(agent)
    }

    /// Reads eq (4)'s parameters out of their raw variables.
    pub fn refresh_gate(&mut self) -> Result<()> {
        let v: Vec<f64> = self.gate_raw.iter().map(|r| r.as_tensor().to_scalar::<f32>().map(|x| x as f64)).collect::<Result<_>>()?;
        let sig = crate::fear::sigmoid;
        self.gate = GateParams { eta_ne: sig(v[0]), gamma_ne: sig(v[1]), eta_5ht: sig(v[2]), gamma_5ht: sig(v[3]), w_5ht: v[4], w_ne: v[5], bias: v[6] };
        Ok(())
    }

    /// The gate's variables as eq (17)'s loss takes them.
    pub fn gate_tensors(&self) -> GateTensors<'_> {
        let r = &self.gate_raw;
        GateTensors {
            raw_eta_ne: r[0].as_tensor(),
            raw_gamma_ne: r[1].as_tensor(),
            raw_eta_5ht: r[2].as_tensor(),
            raw_gamma_5ht: r[3].as_tensor(),
            w_5ht: r[4].as_tensor(),
            w_ne: r[5].as_tensor(),
            bias: r[6].as_tensor(),
        }
    }

    /// Section 3.4's training order: what trains at the current offline-update count.
    pub fn training_stage(&self) -> TrainingStage {
        let u = self.updates;
        TrainingStage { gate: u >= self.cfg.gate_from_update, critics: u >= self.cfg.critics_from_update, m_step: u >= self.cfg.m_step_from_update }
    }

    /// Stops learning: from now on the agent acts with its frozen policy (evaluation episodes).
    pub fn freeze(&mut self) {
        self.learning = false;
    }

    /// Signals back to 0.5 at an episode's start.
    pub fn start_episode(&mut self) {
        self.signals = Signals::default();
        self.episode_step = 0;
    }

    fn state_tensor(&self, s: &[f32]) -> Result<Tensor> {
        Tensor::from_slice(s, (s.len() / OBS_DIM, OBS_DIM), &self.dev)
    }

    fn normal_tensor(&mut self, shape: &[usize]) -> Result<Tensor> {
        let n = shape.iter().product();
        Tensor::from_vec(self.rng.normals(n), shape, &self.dev)
    }

    /// Samples tanh(mu + sigma eps): mu, log_std [B, A] -> [B, A], detached: a sampled action
    /// is data, not a function of the policy's parameters (eq 11 differentiates log pi(a_i | s)
    /// in theta at fixed a_i; through a_i the loss would push |a| towards 1 and always shrink
    /// the std).
    fn sample_actions(&mut self, mu: &Tensor, log_std: &Tensor) -> Result<Tensor> {
        let eps = self.normal_tensor(mu.dims())?;
        Ok((mu + (log_std.exp()? * eps)?)?.tanh()?.detach())
    }

    /// Step 1 of the online step: N_c candidates from the old long-term policy at `s`
    /// (candidate 0 is the prior action), [N_c, A], detached.
    pub fn sample_candidates(&mut self, s: &[f32]) -> Result<Tensor> {
        let (mu, ls) = self.actor.dist(&self.state_tensor(s)?)?;
        let nc = self.cfg.candidates;
        self.sample_actions(&mu.broadcast_as((nc, ACTION_DIM))?.contiguous()?, &ls.broadcast_as((nc, ACTION_DIM))?.contiguous()?)
    }

    /// Eq (2)-(3): L-step imagination from (s, a_i) for every candidate with all K members
    /// batched: returns per candidate (Fear, mean p_col, mean sigma).
    pub fn imagine(&mut self, s: &[f32], candidates: &Tensor) -> Result<Vec<(f64, f64, f64)>> {
        let (k, n, l) = (self.cfg.ensemble_size, candidates.dim(0)?, self.cfg.horizon);
        let (mean, std) = self.normaliser.tensors(&self.dev)?;
        let z0 = self.state_tensor(s)?.broadcast_sub(&mean)?.broadcast_div(&std)?;
        let mut z = z0.unsqueeze(0)?.broadcast_as((k, n, OBS_DIM))?.contiguous()?;
        let mut a = candidates.unsqueeze(0)?.broadcast_as((k, n, ACTION_DIM))?.contiguous()?;
        let mut p_sum = Tensor::zeros((k, n), DType::F32, &self.dev)?;
        let mut sigma_sum = Tensor::zeros((k, n), DType::F32, &self.dev)?;
        for step in 0..l {
            let out = self.model.forward(&z, &a)?;
            let sigma = out.log_std.exp()?;
            p_sum = (p_sum + candle_nn::ops::sigmoid(&out.col_logit)?.squeeze(D::Minus1)?)?;
            // The state deviation in state units (sigma_z times the normaliser's std), so a
            // dimension the warm-up saw nearly constant does not dominate Fear.
            sigma_sum = (sigma_sum + sigma.mean(D::Minus1)?)?;
            let eps = self.normal_tensor(&[k, n, OBS_DIM])?;
            z = ((z + out.delta)? + (sigma * eps)?)?;
            if step + 1 < l {
                // The old policy acts at the imagined state (back in state units).
                let s_hat = z.broadcast_mul(&std)?.broadcast_add(&mean)?.reshape((k * n, OBS_DIM))?;
                let (mu, ls) = self.actor.dist(&s_hat)?;
                a = self.sample_actions(&mu, &ls)?.reshape((k, n, ACTION_DIM))?;
            }
        }
        let norm = (k * l) as f64;
        let p = vec_of(&p_sum.sum(0)?)?;
        let sg = vec_of(&sigma_sum.sum(0)?)?;
        let beta = self.cfg.beta;
        Ok(p.iter().zip(&sg).map(|(p, s)| {
            let (p, s) = (*p as f64 / norm, *s as f64 / norm);
            (fear_signal(p, s, beta), p, s)
        }).collect())
    }

    /// Eq (4) and the ablations' alternatives: (g_PFC, long-term selected?).
    fn select_policy(&mut self, fear: f64) -> (f64, bool) {
        let (signals, g) = gate_step(&self.gate, self.signals, fear);
        self.signals = signals;
        let g = match self.cfg.ablation.gate {
            GateMode::Learned => g,
            GateMode::Random => self.rng.uniform() as f64,
            GateMode::LongOnly => 1.0,
            GateMode::ShortOnly => 0.0,
        };
        (g, g > 0.5)
    }

    /// (fit eta by the dual?, KL weight of eq 11): the trust-region ablation, read here only.
    fn trust_region(&self) -> (bool, f64) {
        if self.cfg.ablation.trust_region {
            (true, self.cfg.kl_weight)
        } else {
            (false, 0.0)
        }
    }

    /// Eq (5)-(6) and the advantages of eq (9) for M states' candidates (M x N_c rows,
    /// state-major): (Psi, Q_R - lambda Psi) per candidate.
    pub fn advantages_of(&mut self, states: &[f32], candidates: &Tensor, fears: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        let n = candidates.dim(0)?;
        let m = states.len() / OBS_DIM;
        let s_rep = repeat_rows(&self.state_tensor(states)?, n / m)?;
        let q_r: Vec<f64> = vec_of(&self.reward_critics.mean_q(&s_rep, candidates)?)?.into_iter().map(f64::from).collect();
        let q_c: Vec<f64> = vec_of(&self.cost_critics.mean_q(&s_rep, candidates)?)?.into_iter().map(f64::from).collect();
        let with_fear = self.cfg.ablation.fear_in_cost;
        let psi: Vec<f64> = q_c.iter().zip(fears).map(|(c, f)| fear_cost(*c, *f, self.cfg.phi, self.cfg.gamma, with_fear)).collect();
        let lambda = if self.cfg.ablation.fear_cost_multiplier { self.lambda } else { 0.0 };
        let adv = advantages(&q_r, &psi, lambda);
        Ok((psi, adv))
    }

    /// Eq (11)'s s_t ~ Buff: `online_batch` buffer states drawn uniformly, each with N_c fresh
    /// candidates from the old policy, joining the current state. Their Fear is the one the
    /// online step imagined at that state when it was visited (stored in the row), the same for
    /// every candidate: imagining 16 x N_c more candidates a step cost 17 times the current
    /// state's imagination (100 ms a step at the default sizes, `brainsad bench train`), and a
    /// Fear shared by a state's candidates cancels in its weights (eq 9's softmax), so it moves
    /// only lambda's E_q[Psi]. Returns (the states, their candidates, their Fear), the current
    /// state's first.
    fn e_step_batch(&mut self, s: &[f32], candidates: &Tensor, fears: &[f64]) -> Result<(Vec<f32>, Tensor, Vec<f64>)> {
        let batch = self.buffer.sample(self.cfg.online_batch, Rows::All, &mut self.rng);
        if batch.len == 0 {
            return Ok((s.to_vec(), candidates.clone(), fears.to_vec()));
        }
        let nc = self.cfg.candidates;
        let (mu, ls) = self.actor.dist(&self.state_tensor(&batch.s)?)?;
        let drawn_cands = self.sample_actions(&repeat_rows(&mu, nc)?, &repeat_rows(&ls, nc)?)?;
        let mut states = s.to_vec();
        states.extend(batch.s);
        let mut all_fears = fears.to_vec();
        all_fears.extend(batch.fear.iter().flat_map(|f| std::iter::repeat_n(*f as f64, nc)));
        Ok((states, Tensor::cat(&[candidates, &drawn_cands], 0)?, all_fears))
    }

    /// Eq (6)-(11) for the current state and candidates; returns the executed action.
    fn long_term_step(&mut self, s: &[f32], candidates: &Tensor, fears: &[f64], trace: &mut StepTrace) -> Result<Action> {
        let nc = candidates.dim(0)?;
        let t = Instant::now();
        let (fit, kl_weight) = self.trust_region();
        // The duals (eta, lambda) move with the M-step: not before the critics they read have
        // trained (Section 3.4's order), and never in evaluation.
        let learn = self.learning && self.training_stage().m_step;
        // The E-step's states: the current one, and while learning buffer states too (eq 11).
        let (states, cands, all_fears) = if learn { self.e_step_batch(s, candidates, fears)? } else { (s.to_vec(), candidates.clone(), fears.to_vec()) };
        let (psi, adv) = self.advantages_of(&states, &cands, &all_fears)?;
        let per_state: Vec<&[f64]> = adv.chunks(nc).collect();
        if fit && learn {
            self.eta = fit_eta_batch(&per_state, self.eta, self.cfg.eps_kl, self.cfg.eta_steps);
        }
        let w: Vec<f64> = per_state.iter().flat_map(|a| posterior_weights(a, self.eta)).collect();
        if self.cfg.ablation.fear_cost_multiplier && learn {
            // E_q[Psi], the mean over the states.
            let expected: f64 = w.iter().zip(&psi).map(|(w, p)| w * p).sum::<f64>() / per_state.len() as f64;
            self.lambda = update_lambda(self.lambda, expected, self.cfg.eps_fear, self.cfg.lambda_lr);
        }
        let t = self.profile.lap(Phase::EStep, t);
        // The M-step waits for the critics it reads (Section 3.4's order, `training_stage`).
        if learn {
            trace.actor_loss = Some(self.m_step(&states, &cands, &w, kl_weight)?);
        }
        let t = self.profile.lap(Phase::MStep, t);
        trace.weight_entropy = weight_entropy(&w[..nc]);
        trace.weights = w[..nc].to_vec();
        // The executed action: sampled from the updated policy theta_t (its mean when frozen).
        let st = self.state_tensor(s)?;
        let (mu, ls) = self.actor.dist(&st)?;
        let a = if self.learning { vec_of(&self.sample_actions(&mu, &ls)?)? } else { vec_of(&mu.tanh()?)? };
        self.profile.lap(Phase::LongAction, t);
        Ok([a[0], a[1]])
    }

    /// Eq (11), one gradient step: -(1/M) sum_s sum_i w_si log pi_theta(a_si | s) + beta_KL
    /// KL(pi_theta || pi_old) at the M states `s` (back to back; `candidates` and `w` are M x N_c,
    /// state-major, each state's weights summing to 1). Returns the loss before the step.
    pub fn m_step(&mut self, s: &[f32], candidates: &Tensor, w: &[f64], kl_weight: f64) -> Result<f64> {
        let n = candidates.dim(0)?;
        let m = s.len() / OBS_DIM;
        let st = self.state_tensor(s)?;
        let (mu, ls) = self.actor.dist(&st)?;

        let wt = Tensor::from_vec(w.iter().map(|x| *x as f32).collect::<Vec<_>>(), n, &self.dev)?;
        let logp = tanh_gaussian_log_prob(&repeat_rows(&mu, n / m)?, &repeat_rows(&ls, n / m)?, candidates)?;
        let mut loss = (((logp * wt)?.sum_all()? / m as f64)?.neg()? + (mean_penalty(&mu)? * self.cfg.actor_mean_penalty)?)?;
        if kl_weight > 0.0 {
            let (mu_o, ls_o) = self.actor_target.dist(&st)?;
            let kl = gaussian_kl(&mu, &ls, &mu_o.detach(), &ls_o.detach())?.mean_all()?;
            loss = (loss + (kl * kl_weight)?)?;
        }
        let value = loss.to_scalar::<f32>()? as f64;
        self.opt_actor.backward_step(&loss)?;
        self.actor_target.net.polyak(&self.actor.net, self.cfg.tau)?;
        Ok(value)
    }

    /// Eq (12)-(15)'s normalised braking bound for an observation.
    pub fn bound_of(&self, obs: &Observation, max_brake: f64) -> Option<f64> {
        let n: Vec<RiskInput> =
            obs.neighbours.iter().filter(|n| n.id.is_some()).map(|n| RiskInput { dist: n.dist, closing: n.closing_speed, bearing: n.bearing }).collect();
        brake_bound(&risk_brake_demands(&n, self.cfg.dist_risk, self.cfg.ttc_risk, self.cfg.dist_min), max_brake)
    }

    /// Eq (12)-(15): risk action + exploration noise, projected (per the projection ablation).
    fn short_term_step(&mut self, obs: &Observation, max_brake: f64, trace: &mut StepTrace) -> Result<Action> {
        let a = vec_of(&self.short_actor.forward(&self.state_tensor(&obs.state)?)?)?;
        let noise = if self.learning { self.cfg.short_noise as f32 } else { 0.0 };
        let risk = [a[0] + noise * self.rng.normal(), a[1] + noise * self.rng.normal()];
        let bound = self.bound_of(obs, max_brake);
        let mode = self.cfg.ablation.projection;
        let safe = keep_on_road(project(risk, bound, mode), obs.state[LATERAL] as f64, mode);
        trace.risk_action = Some(risk);
        trace.safe_action = Some(safe);
        trace.brake_bound = bound;
        Ok(safe)
    }

    /// The online step: the action to execute in `obs`, and what was computed on the way.
    pub fn act(&mut self, obs: &Observation, max_brake: f64) -> Result<(Action, StepTrace)> {
        let s = obs.state;
        // 1. Candidates from the old long-term policy (candidate 0 is the prior action).
        let nc = self.cfg.candidates;
        let t = Instant::now();
        let candidates = self.sample_candidates(&s)?;
        let t = self.profile.lap(Phase::Candidates, t);
        // 2. Scene imagination: Fear per candidate.
        let imagined = if self.cfg.needs_imagination() { self.imagine(&s, &candidates)? } else { vec![(0.0, 0.0, 0.0); nc] };
        let fears: Vec<f64> = imagined.iter().map(|x| x.0).collect();
        let t = self.profile.lap(Phase::Imagination, t);
        // 3. Policy selection.
        let (gate, long) = self.select_policy(fears[0]);
        let t = self.profile.lap(Phase::Gate, t);
        let mut trace = StepTrace {
            fear: fears[0],
            p_col: imagined[0].1,
            deviation: imagined[0].2,
            ne: self.signals.ne,
            serotonin: self.signals.serotonin,
            gate,
            long,
            weights: Vec::new(),
            weight_entropy: 0.0,
            risk_action: None,
            safe_action: None,
            brake_bound: None,
            lambda: self.lambda,
            eta: self.eta,
            actor_loss: None,
            action: [0.0; 2],
        };
        // 4. The selected policy acts.
        let action = if long {
            self.long_term_step(&s, &candidates, &fears, &mut trace)?
        } else {
            let a = self.short_term_step(obs, max_brake, &mut trace)?;
            self.profile.lap(Phase::ShortTerm, t);
            a
        };
        trace.lambda = self.lambda;
        trace.eta = self.eta;
        trace.action = action;
        Ok((action, trace))
    }
}

/// Brain-SAD in the episode loop: the online step acts, every transition is stored, and the
/// offline update runs on [`Agent::schedule`].
impl crate::episode::Policy for Agent {
    fn start_episode(&mut self) {
        Agent::start_episode(self);
    }
    fn act(&mut self, obs: &Observation, limits: &crate::episode::EgoLimits) -> crate::Result<crate::episode::Decision> {
        let (action, trace) = Agent::act(self, obs, limits.max_brake)?;
        Ok(crate::episode::Decision { action, trace: Some(trace), signals: Vec::new() })
    }
    fn schedule(&self) -> Option<crate::episode::UpdateSchedule> {
        Some(Agent::schedule(self))
    }
    fn remember(&mut self, prev: &Observation, d: &crate::episode::Decision, t: &crate::env::Transition, limits: &crate::episode::EgoLimits) -> crate::Result<usize> {
        let trace = d.trace.as_ref().ok_or_else(|| crate::Error::Model("Brain-SAD remembers only its own decisions".into()))?;
        Ok(Agent::remember(self, prev, trace, t, limits.max_brake)?)
    }
    fn update(&mut self) -> crate::Result<crate::agent_offline::LossTrace> {
        Ok(self.timed_update()?)
    }
    fn freeze(&mut self) {
        Agent::freeze(self);
    }
    fn profile(&self) -> Option<&Profile> {
        Some(&self.profile)
    }
    fn save(&self, dir: &std::path::Path) -> crate::Result<()> {
        Agent::save(self, dir)
    }
}
