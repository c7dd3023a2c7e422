//! The Brain-SAD agent, made of four parts, and its online step (Section 3.1-3.3):
//! - [`world_model::WorldModel`]: the ensemble environment model, its normaliser and optimiser;
//!   scene imagination (eq 2-3) and eq (16);
//! - [`long_term::LongTermPolicy`]: actor, target actor, reward and cost critics, lambda and
//!   eta; the E-step and M-step (eq 5-11) and eq (18);
//! - [`short_term::ShortTermPolicy`]: the short-term actor and critic; the projection onto the
//!   fear boundary (eq 12-15) and eq (19);
//! - [`gate::Gate`]: the NE / 5-HT signals and eq (4)'s parameters; eq (17).
//!
//! Each part is built from the config and a view of the seeded initial weights
//! ([`params::Vb`]). One call of [`Agent::act`] reads top to bottom like the paper:
//! 1. sample N_c candidates from the old long-term policy (eq 2, 5);
//! 2. imagine L steps from each with the K-member ensemble: Fear per candidate (eq 2-3, 6);
//! 3. update NE / 5-HT from the first candidate's Fear (the "one prior action") and gate (eq 4);
//! 4. the selected policy acts: long-term (Psi, posterior weights, eta and lambda, one
//!    M-step, then the executed action from the updated policy, eq 6-11) or short-term (the
//!    risk action projected onto the dynamic fear boundary, eq 12-15).
//!
//! Storing the transition and the offline update (eq 16-20) are in [`offline`].

pub(crate) mod adam;
pub(crate) mod buffer;
pub(crate) mod checkpoint;
pub mod config;
pub(crate) mod fear;
pub(crate) mod gate;
pub(crate) mod kernels;
pub(crate) mod long_term;
pub(crate) mod losses;
pub mod nets;
pub mod offline;
pub(crate) mod params;
pub(crate) mod posterior;
pub(crate) mod projection;
pub(crate) mod short_term;
#[cfg(test)]
mod test_tensors;
pub mod train;
pub(crate) mod world_model;

use std::time::Instant;

use adam::Adam;
use candle_core::{Device, Result, Tensor, Var};
use candle_nn::{Optimizer, ParamsAdamW};

use crate::env::{Action, Observation};
use crate::profile::{Phase, Profile};
use crate::rng::Rng;
use buffer::ReplayBuffer;
use config::{AgentConfig, GateMode, LongTermConfig, ProjectionMode, ShortTermConfig};
use gate::Gate;
use long_term::LongTermPolicy;
use params::{InitialWeights, Params};
pub use posterior::EStepSignal;
use short_term::ShortTermPolicy;
use world_model::WorldModel;

pub const ACTION_DIM: usize = 2;

/// One candidate's imagination (eq 2-3): its Fear and the two means it is made of.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Imagined {
    pub fear: f64,
    /// Mean collision probability over the K members and L steps.
    pub p_col: f64,
    /// Mean predicted state deviation sigma.
    pub deviation: f64,
}

/// What the selected policy computed on one step.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyStep {
    /// Eq (6)-(11): the candidates' posterior weights and their entropy; the M-step's loss
    /// (None before the M-step trains and in evaluation); what the E-step saw at the state.
    Long { weights: Vec<f64>, weight_entropy: f64, actor_loss: Option<f64>, e_step: EStepSignal },
    /// Eq (12)-(15): the risk action, its projection (the executed action) and the bound used.
    Short { risk_action: Action, safe_action: Action, brake_bound: Option<f64> },
}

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
    /// The selected policy's step.
    pub policy: PolicyStep,
    /// The duals after the step.
    pub lambda: f64,
    pub eta: f64,
    /// The executed action.
    pub action: Action,
}

impl StepTrace {
    /// Did the long-term policy act?
    pub fn is_long(&self) -> bool {
        matches!(self.policy, PolicyStep::Long { .. })
    }
    pub fn actor_loss(&self) -> Option<f64> {
        match &self.policy {
            PolicyStep::Long { actor_loss, .. } => *actor_loss,
            PolicyStep::Short { .. } => None,
        }
    }
    pub fn risk_action(&self) -> Option<Action> {
        match &self.policy {
            PolicyStep::Short { risk_action, .. } => Some(*risk_action),
            PolicyStep::Long { .. } => None,
        }
    }
    /// The E-step's signal at the state (long-term steps only).
    pub fn e_step(&self) -> Option<EStepSignal> {
        match &self.policy {
            PolicyStep::Long { e_step, .. } => Some(*e_step),
            PolicyStep::Short { .. } => None,
        }
    }
    pub fn brake_bound(&self) -> Option<f64> {
        match &self.policy {
            PolicyStep::Short { brake_bound, .. } => *brake_bound,
            PolicyStep::Long { .. } => None,
        }
    }
}

/// The ablation switches of combos 1-10 as the agent uses them, each read from the config
/// here and nowhere else (`config::Ablation` documents them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switches {
    /// Policy selection (eq 4 or an ablation's alternative).
    pub gate: GateMode,
    /// Is the gate eq (4) itself, trained by eq (17)?
    pub learned_gate: bool,
    /// Psi = phi Q_cost + (1 - phi) Fear (true) or Q_cost (false).
    pub fear_in_cost: bool,
    /// Is there any reader of Fear (the gate or Psi)? If not, no imagination runs.
    pub imagination: bool,
    /// lambda moves and weighs Psi (true) or stays 0 (false).
    pub fear_cost_multiplier: bool,
    /// The trust region: eta fitted by the dual and eq (11)'s KL with this weight, or a fixed
    /// eta and no KL (None).
    pub kl_weight: Option<f64>,
    /// What the short-term action is projected onto.
    pub projection: ProjectionMode,
}

impl Switches {
    pub fn of(cfg: &AgentConfig) -> Self {
        let a = &cfg.ablation;
        let learned_gate = a.gate == GateMode::Learned;
        Switches {
            gate: a.gate,
            learned_gate,
            fear_in_cost: a.fear_in_cost,
            imagination: learned_gate || a.fear_in_cost,
            fear_cost_multiplier: a.fear_cost_multiplier,
            kl_weight: a.trust_region.then_some(cfg.kl_weight),
            projection: a.projection,
        }
    }
}

/// Which parts of the offline update (eq 20) and the online M-step are trained yet, in
/// Section 3.4's order (`AgentConfig::gate_from_update` and after).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrainingStage {
    pub gate: bool,
    pub critics: bool,
    pub m_step: bool,
}

/// What a part's online step reads from the agent besides its own networks.
pub struct Online<'a> {
    /// The long- and short-term policies' config sections.
    pub long: LongTermConfig,
    pub short: ShortTermConfig,
    pub switches: &'a Switches,
    pub stage: TrainingStage,
    /// Learning (training) or frozen (evaluation).
    pub learning: bool,
    pub buffer: &'a ReplayBuffer,
    pub rng: &'a mut Rng,
    pub profile: &'a mut Profile,
}

fn adamw(vars: Vec<Var>, lr: f64) -> Result<Adam> {
    Adam::new(vars, ParamsAdamW { lr, weight_decay: 0.0, ..ParamsAdamW::default() })
}

/// The four parts and the agent's own state.
pub struct Agent {
    pub cfg: AgentConfig,
    pub rng: Rng,
    pub world: WorldModel,
    pub long: LongTermPolicy,
    pub short: ShortTermPolicy,
    pub gate: Gate,
    pub buffer: ReplayBuffer,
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

impl Agent {
    /// Draws every network's first weights from `seed` ([`params::DRAW_ORDER`]) and builds
    /// the parts from them.
    pub fn new(cfg: AgentConfig, seed: u64) -> Result<Self> {
        let dev = Device::Cpu;
        let mut rng = Rng::new(seed);
        let nets = [
            WorldModel::nets(&cfg.world_model()),
            LongTermPolicy::nets(&cfg.long_term()),
            ShortTermPolicy::nets(&cfg.short_term()),
        ]
        .concat();
        let init = InitialWeights::draw(&nets, &mut rng, &dev)?;
        let vb = init.vb();
        Ok(Agent {
            world: WorldModel::new(&cfg.world_model(), vb.clone())?,
            long: LongTermPolicy::new(&cfg.long_term(), vb.clone())?,
            short: ShortTermPolicy::new(&cfg.short_term(), vb.clone())?,
            gate: Gate::new(&cfg.gate(), vb.pp("gate"))?,
            buffer: ReplayBuffer::new(cfg.buffer_capacity),
            cfg,
            rng,
            steps: 0,
            updates: 0,
            episode: 0,
            episode_step: 0,
            learning: true,
            profile: Profile::new(),
        })
    }

    /// Every parameter store (the checkpoint's contents), parts in order.
    pub fn params(&self) -> [&Params; 9] {
        [
            &self.world.params,
            &self.long.actor_params,
            &self.long.actor_target_params,
            &self.long.critic_params,
            &self.short.critic_params,
            &self.long.target_params,
            &self.short.target_params,
            &self.short.actor_params,
            &self.gate.params,
        ]
    }

    /// Section 3.4's training order: what trains at the current offline-update count.
    pub fn training_stage(&self) -> TrainingStage {
        let u = self.updates;
        TrainingStage {
            gate: u >= self.cfg.gate_from_update,
            critics: u >= self.cfg.critics_from_update,
            m_step: u >= self.cfg.m_step_from_update,
        }
    }

    /// Stops learning: from now on the agent acts with its frozen policy (evaluation episodes).
    pub fn freeze(&mut self) {
        self.learning = false;
    }

    /// Signals back to 0.5 at an episode's start.
    pub fn start_episode(&mut self) {
        self.gate.start_episode();
        self.episode_step = 0;
    }

    /// Step 1 of the online step: N_c candidates from the old long-term policy at `s`.
    pub fn sample_candidates(&mut self, s: &[f32]) -> Result<Tensor> {
        self.long.sample_candidates(s, self.cfg.candidates, self.cfg.explore_candidates, &mut self.rng)
    }

    /// Eq (2)-(3) for every candidate at `s`.
    pub fn imagine(&mut self, s: &[f32], candidates: &Tensor) -> Result<Vec<Imagined>> {
        self.world.imagine(
            s,
            candidates,
            &self.long.actor,
            self.cfg.horizon,
            self.cfg.beta,
            self.cfg.imagination_noise,
            &mut self.rng,
        )
    }

    /// Eq (5)-(6) and eq (9)'s advantages for M states' candidates: (Psi, advantage).
    pub fn advantages_of(
        &mut self,
        states: &[f32],
        candidates: &Tensor,
        fears: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        self.long.advantages_of(states, candidates, fears, &self.cfg.long_term(), &Switches::of(&self.cfg))
    }

    /// Eq (11), one gradient step of the long-term actor (see [`LongTermPolicy::m_step`]).
    pub fn m_step(&mut self, s: &[f32], candidates: &Tensor, w: &[f64], kl_weight: f64) -> Result<f64> {
        self.long.m_step(s, candidates, w, kl_weight, &self.cfg.long_term())
    }

    /// The online step: the action to execute in `obs`, and what was computed on the way.
    pub fn act(&mut self, obs: &Observation, max_brake: f64) -> Result<(Action, StepTrace)> {
        let s = obs.state;
        let sw = Switches::of(&self.cfg);
        // 1. Candidates from the old long-term policy (candidate 0 is the prior action).
        let t = Instant::now();
        let candidates = self.sample_candidates(&s)?;
        let t = self.profile.lap(Phase::Candidates, t);
        // 2. Scene imagination: Fear per candidate.
        let imagined = if sw.imagination {
            self.imagine(&s, &candidates)?
        } else {
            vec![Imagined::default(); self.cfg.candidates]
        };
        let fears: Vec<f64> = imagined.iter().map(|x| x.fear).collect();
        let t = self.profile.lap(Phase::Imagination, t);
        // 3. Policy selection.
        let (gate, long) = self.gate.select(fears[0], sw.gate, &mut self.rng);
        let t = self.profile.lap(Phase::Gate, t);
        let (ne, serotonin) = (self.gate.signals.ne, self.gate.signals.serotonin);
        // 4. The selected policy acts.
        let stage = self.training_stage();
        let mut on = Online {
            long: self.cfg.long_term(),
            short: self.cfg.short_term(),
            switches: &sw,
            stage,
            learning: self.learning,
            buffer: &self.buffer,
            rng: &mut self.rng,
            profile: &mut self.profile,
        };
        let (mut action, policy) = if long {
            self.long.step(&s, &candidates, &fears, &mut on)?
        } else {
            let step = self.short.step(obs, max_brake, &mut on)?;
            on.profile.lap(Phase::ShortTerm, t);
            step
        };
        // A uniform warm-up (`AgentConfig::uniform_warmup_steps`): the selected policy stepped,
        // but a random action acts and is stored.
        if self.learning && self.steps < self.cfg.uniform_warmup_steps {
            action = [self.rng.symmetric(), self.rng.symmetric()];
        }
        let first = imagined[0];
        let trace = StepTrace {
            fear: first.fear,
            p_col: first.p_col,
            deviation: first.deviation,
            ne,
            serotonin,
            gate,
            policy,
            lambda: self.long.lambda,
            eta: self.long.eta,
            action,
        };
        Ok((action, trace))
    }
}

/// Brain-SAD in the episode loop: the online step acts, every transition is stored, and the
/// offline update runs on [`Agent::schedule`].
impl crate::episode::Policy for Agent {
    fn start_episode(&mut self) {
        Agent::start_episode(self);
    }
    fn act(
        &mut self,
        obs: &Observation,
        limits: &crate::episode::EgoLimits,
    ) -> crate::Result<crate::episode::Decision> {
        let (action, trace) = Agent::act(self, obs, limits.max_brake)?;
        Ok(crate::episode::Decision { action, trace: Some(trace), signals: Vec::new() })
    }
    fn schedule(&self) -> Option<crate::episode::UpdateSchedule> {
        Some(Agent::schedule(self))
    }
    fn remember(
        &mut self,
        prev: &Observation,
        d: &crate::episode::Decision,
        t: &crate::env::Transition,
        limits: &crate::episode::EgoLimits,
    ) -> crate::Result<usize> {
        let trace =
            d.trace.as_ref().ok_or_else(|| crate::Error::Model("Brain-SAD remembers only its own decisions".into()))?;
        Ok(Agent::remember(self, prev, trace, t, limits.max_brake)?)
    }
    fn update(&mut self) -> crate::Result<crate::agent::offline::LossTrace> {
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
