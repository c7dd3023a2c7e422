//! The baselines' hyper-parameters: [`SacLagConfig`] and [`FniRlConfig`], each read from a
//! spec's config block (unknown keys refused) with every default documented next to its source:
//! SAC v2 (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications", table 1),
//! OmniSafe's SACLag.yaml and Safety-Gymnasium's cost budget for SAC-Lag; FNI-RL's public code
//! (../shared/notes/fnirl-facts.md) for FNI-RL. [`SacLagConfig::validate`] and
//! [`FniRlConfig::validate`] name the bad key and the range it must lie in.

use serde::{Deserialize, Serialize};

use super::Schedule;

/// SAC-Lagrangian's hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacLagConfig {
    /// Width of the two hidden layers of the actor and every critic. Default 256 (SAC v2).
    pub hidden: usize,
    /// Adam learning rates of the actor, the critics and log alpha. Defaults 3e-4 (SAC v2).
    pub lr_actor: f64,
    pub lr_critic: f64,
    pub lr_alpha: f64,
    /// Adam learning rate of lambda. Default 0.0035 (OmniSafe SACLag.yaml `lambda_lr`).
    pub lr_lambda: f64,
    /// lambda's start. Default 0.001 (OmniSafe `lagrangian_multiplier_init`).
    pub lambda_init: f64,
    /// alpha's start. Default 1.0 (log alpha 0, as SAC v2's reference code).
    pub alpha_init: f64,
    /// Target entropy, nats. Default -2 (SAC v2: -|A|, our action is 2-D).
    pub target_entropy: f64,
    /// Discounts of the reward and the cost critics. Defaults 0.99 (SAC v2; OmniSafe).
    pub gamma: f64,
    pub cost_gamma: f64,
    /// Polyak rate of the target critics. Default 0.005 (SAC v2).
    pub tau: f64,
    /// Batch size. Default 256 (SAC v2; OmniSafe).
    pub batch_size: usize,
    /// Per-step cost budget: E[Q_C] <= cost_limit_per_step / (1 - cost_gamma). Default 0.025
    /// (Safety-Gymnasium's and OmniSafe's standard cost limit, 25 per 1000-step episode).
    pub cost_limit_per_step: f64,
    /// Bounds of the actor's log std. Defaults -20, 2 (SAC v2's reference code).
    pub log_std_min: f64,
    pub log_std_max: f64,
    /// Replay capacity, transitions. Default 1_000_000 (SAC v2).
    pub buffer_capacity: usize,
    /// Warm-up and update cadence. Defaults: 1000 uniform random steps (SAC's start_steps,
    /// scaled from 10_000 to our 150-episode budget), then one update per step (SAC v2).
    pub schedule: Schedule,
}

impl Default for SacLagConfig {
    fn default() -> Self {
        SacLagConfig {
            hidden: 256,
            lr_actor: 3e-4,
            lr_critic: 3e-4,
            lr_alpha: 3e-4,
            lr_lambda: 0.0035,
            lambda_init: 0.001,
            alpha_init: 1.0,
            target_entropy: -2.0,
            gamma: 0.99,
            cost_gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            cost_limit_per_step: 0.025,
            log_std_min: -20.0,
            log_std_max: 2.0,
            buffer_capacity: 1_000_000,
            schedule: Schedule::default(),
        }
    }
}

/// Which stored rewards give SMBPO's reward range (`FniRlConfig::penalty_reward_range`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenaltyRewardRange {
    /// Every stored step's reward (the code).
    All,
    /// The rewards of the steps that do not end the episode.
    Running,
}

/// What H of SMBPO's penalty C counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenaltyHorizon {
    /// The model rollout's horizon (SMBPO's definition: violations are seen H steps ahead).
    Rollout,
    /// The safe steps of the last episode, 10 before the first (FNI-RL's public code; on our
    /// 200-step episodes gamma^-H makes C about 7 times SMBPO's).
    LastEpisode,
}

/// FNI-RL's hyper-parameters (defaults from its public code unless said otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FniRlConfig {
    /// K: world-model members. Default 5.
    pub ensemble_size: usize,
    /// Hidden width of the world model (trunk and heads). Default 256.
    pub model_hidden: usize,
    /// Hidden width of the actors and critics (two layers). Default 256.
    pub hidden: usize,
    /// World model: Adam rate, batch per member, gradient steps at each episode's start, and
    /// the episodes before the first fit. Defaults 1e-3, 64, 500, 10.
    pub lr_model: f64,
    pub model_batch: usize,
    pub model_fit_steps: usize,
    pub model_warmup_episodes: u32,
    /// H: model rollout steps for fear. Default 5.
    pub horizon: usize,
    /// Buffer start states rolled out per real step (their imagined states fill the virtual
    /// buffer). Default 64.
    pub rollout_batch: usize,
    /// Model particles of the per-step fear at the current state (the traced signal; the
    /// public code logs the buffer rollout's fear instead). Default 16.
    pub fear_particles: usize,
    /// fear = w P(violation within H) + (1 - w) clamp(sigma, 0, 1). Default w = 0.9.
    pub violation_weight: f64,
    /// The executed (and imagined) action is (1 - m) a_protagonist + m a_adversary. Default 0.1.
    pub adversary_weight: f64,
    /// Adam rates of the critics, the protagonist, the adversary and log beta.
    /// Defaults 3e-4, 3e-4, 1e-4, 1e-4.
    pub lr_critic: f64,
    pub lr_actor: f64,
    pub lr_adversary: f64,
    pub lr_beta: f64,
    /// beta's start. Default 1.0 (log beta 0).
    pub beta_init: f64,
    /// The fear beta holds the protagonist to. Default 0.5.
    pub fear_target: f64,
    /// Discount and Polyak rate. Defaults 0.99, 0.005.
    pub gamma: f64,
    pub tau: f64,
    /// Solver batch size. Default 64.
    pub batch_size: usize,
    /// The extra protagonist step's states: real and virtual. Defaults 6 and 58.
    pub extra_real_states: usize,
    pub extra_virtual_states: usize,
    /// The stored reward is r x reward_scale (critic targets and SMBPO's reward range alike).
    /// Default 1.
    pub reward_scale: f64,
    /// Capacities of the replay and the virtual state ring. Defaults 1_000_000 and 100_000
    /// (ours: the code's virtual buffer size is not in the facts).
    pub buffer_capacity: usize,
    pub virtual_capacity: usize,
    /// H of the SMBPO penalty. Default `rollout` (SMBPO's; see [`PenaltyHorizon`]).
    pub penalty_horizon: PenaltyHorizon,
    /// The rewards whose range sets SMBPO's C: `all` (every stored step, as the code) or
    /// `running` (the steps that do not end the episode). The code's reward v / 10 - cost has no
    /// terminal terms, so its C (about 1.1, a violation's value -113) sits at the scale of its
    /// returns; ours has +20 on success and -30 on a crash, which make C about 33 and a
    /// violation's value about -3300, 30 times a successful episode's return; over the running
    /// steps C is about 1.1 again. With `all` (and the entropy term) the toy task's
    /// protagonist learnt to stand still (docs/baselines.md). Default `running`.
    pub penalty_reward_range: PenaltyRewardRange,
    /// The protagonist's entropy term, which the code does not have: None (the code: a
    /// Gaussian around tanh(mean), loss mean(beta fear - Q)), or SAC's (the code's base,
    /// pytorch_sac): a tanh-squashed Gaussian protagonist whose loss adds alpha log pi, alpha
    /// tuned by SAC's temperature loss against this target entropy in nats (SAC's -|A| = -2),
    /// Adam at `lr_actor`, from 1. On our 2-D action the code's protagonist saturates the steer
    /// on the toy task with or without the fear term (docs/baselines.md); `null` is the code's.
    /// Default -2.
    pub entropy_target: Option<f64>,
    /// Warm-up and cadence of the solver updates. Defaults: 1000 steps acting with the
    /// untrained policy (no random warm-up), then 8 solver updates per real step (the code).
    /// The solver also waits for the world model's first fit.
    pub schedule: Schedule,
}

impl Default for FniRlConfig {
    fn default() -> Self {
        FniRlConfig {
            ensemble_size: 5,
            model_hidden: 256,
            hidden: 256,
            lr_model: 1e-3,
            model_batch: 64,
            model_fit_steps: 500,
            model_warmup_episodes: 10,
            horizon: 5,
            rollout_batch: 64,
            fear_particles: 16,
            violation_weight: 0.9,
            adversary_weight: 0.1,
            lr_critic: 3e-4,
            lr_actor: 3e-4,
            lr_adversary: 1e-4,
            lr_beta: 1e-4,
            beta_init: 1.0,
            fear_target: 0.5,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 64,
            extra_real_states: 6,
            extra_virtual_states: 58,
            reward_scale: 1.0,
            buffer_capacity: 1_000_000,
            virtual_capacity: 100_000,
            penalty_horizon: PenaltyHorizon::Rollout,
            entropy_target: Some(-2.0),
            penalty_reward_range: PenaltyRewardRange::Running,
            schedule: Schedule { warmup_steps: 1000, random_warmup: false, update_every: 1, updates_per_step: 8 },
        }
    }
}

/// Checks: each (key, value, lo, hi, lo_open) must lie in its range.
fn check(ranges: &[(&str, f64, f64, f64, bool)]) -> Result<(), String> {
    for (key, v, lo, hi, lo_open) in ranges {
        let ok = v.is_finite() && (if *lo_open { v > lo } else { v >= lo }) && v <= hi;
        if !ok {
            let open = if *lo_open { "(" } else { "[" };
            return Err(format!("{key}: {v} is out of range; expected a value in {open}{lo}, {hi}]"));
        }
    }
    Ok(())
}

impl SacLagConfig {
    /// The first bad value, named by its key.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.schedule;
        check(&[
            ("hidden", self.hidden as f64, 0.0, 1e5, true),
            ("batch_size", self.batch_size as f64, 0.0, 1e6, true),
            ("buffer_capacity", self.buffer_capacity as f64, 0.0, 1e9, true),
            ("lr_actor", self.lr_actor, 0.0, 1.0, true),
            ("lr_critic", self.lr_critic, 0.0, 1.0, true),
            ("lr_alpha", self.lr_alpha, 0.0, 1.0, false),
            ("lr_lambda", self.lr_lambda, 0.0, 1.0, false),
            ("lambda_init", self.lambda_init, 0.0, 1e6, false),
            ("alpha_init", self.alpha_init, 0.0, 1e6, true),
            ("target_entropy", self.target_entropy, -1e3, 1e3, false),
            ("gamma", self.gamma, 0.0, 0.9999, false),
            ("cost_gamma", self.cost_gamma, 0.0, 0.9999, false),
            ("tau", self.tau, 0.0, 1.0, true),
            ("cost_limit_per_step", self.cost_limit_per_step, 0.0, 1.0, false),
            ("log_std_min", self.log_std_min, -100.0, self.log_std_max, false),
            ("log_std_max", self.log_std_max, self.log_std_min, 10.0, false),
            ("schedule.update_every", s.update_every as f64, 0.0, 1e6, true),
        ])
    }
}

impl FniRlConfig {
    /// The first bad value, named by its key.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.schedule;
        check(&[
            ("ensemble_size", self.ensemble_size as f64, 0.0, 100.0, true),
            ("model_hidden", self.model_hidden as f64, 0.0, 1e5, true),
            ("hidden", self.hidden as f64, 0.0, 1e5, true),
            ("model_batch", self.model_batch as f64, 0.0, 1e6, true),
            ("horizon", self.horizon as f64, 0.0, 1000.0, true),
            ("rollout_batch", self.rollout_batch as f64, 0.0, 1e6, true),
            ("fear_particles", self.fear_particles as f64, 0.0, 1e5, true),
            ("batch_size", self.batch_size as f64, 0.0, 1e6, true),
            ("buffer_capacity", self.buffer_capacity as f64, 0.0, 1e9, true),
            ("virtual_capacity", self.virtual_capacity as f64, 0.0, 1e9, true),
            ("violation_weight", self.violation_weight, 0.0, 1.0, false),
            ("adversary_weight", self.adversary_weight, 0.0, 1.0, false),
            ("lr_model", self.lr_model, 0.0, 1.0, true),
            ("lr_critic", self.lr_critic, 0.0, 1.0, true),
            ("lr_actor", self.lr_actor, 0.0, 1.0, true),
            ("lr_adversary", self.lr_adversary, 0.0, 1.0, false),
            ("lr_beta", self.lr_beta, 0.0, 1.0, false),
            ("beta_init", self.beta_init, 0.0, 1e6, true),
            ("fear_target", self.fear_target, 0.0, 1.0, false),
            ("gamma", self.gamma, 0.0, 0.9999, false),
            ("tau", self.tau, 0.0, 1.0, true),
            ("reward_scale", self.reward_scale, 0.0, 1e3, true),
            ("entropy_target", self.entropy_target.unwrap_or(0.0), -1e3, 1e3, false),
            ("schedule.update_every", s.update_every as f64, 0.0, 1e6, true),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_unknown_keys_are_refused() {
        assert_eq!(SacLagConfig::default().validate(), Ok(()));
        assert_eq!(FniRlConfig::default().validate(), Ok(()));
        let c: SacLagConfig = serde_yaml::from_str("hidden: 64\nschedule:\n  warmup_steps: 10\n").unwrap();
        assert_eq!((c.hidden, c.schedule.warmup_steps, c.schedule.updates_per_step), (64, 10, 1));
        let e = serde_yaml::from_str::<SacLagConfig>("hiden: 64\n").unwrap_err().to_string();
        assert!(e.contains("unknown field `hiden`"), "{e}");
        let e = serde_yaml::from_str::<FniRlConfig>("schedule:\n  warmup: 3\n").unwrap_err().to_string();
        assert!(e.contains("unknown field `warmup`"), "{e}");
        let f: FniRlConfig = serde_yaml::from_str("penalty_horizon: last_episode\n").unwrap();
        assert_eq!(f.penalty_horizon, PenaltyHorizon::LastEpisode);
        // The released code's: SMBPO's range over every step, no entropy term.
        let f: FniRlConfig = serde_yaml::from_str("penalty_reward_range: all\nentropy_target: null\n").unwrap();
        assert_eq!((f.penalty_reward_range, f.entropy_target), (PenaltyRewardRange::All, None));
    }

    #[test]
    fn a_bad_value_is_named_with_its_range() {
        let c = SacLagConfig { gamma: 1.0, ..SacLagConfig::default() };
        assert_eq!(c.validate().unwrap_err(), "gamma: 1 is out of range; expected a value in [0, 0.9999]");
        let f = FniRlConfig { adversary_weight: -0.1, ..FniRlConfig::default() };
        assert!(f.validate().unwrap_err().starts_with("adversary_weight: -0.1"));
        let f = FniRlConfig { horizon: 0, ..FniRlConfig::default() };
        assert!(f.validate().unwrap_err().starts_with("horizon: 0 is out of range; expected a value in (0"));
        let f = FniRlConfig { entropy_target: Some(f64::NAN), ..FniRlConfig::default() };
        assert!(f.validate().unwrap_err().starts_with("entropy_target: NaN"));
    }
}
