//! The agent's configuration: every hyper-parameter with its documented default, and the
//! ablation switches of the paper's combos 1-10 (READING-GUIDE.md, "ablation combos"), each a
//! documented field read at exactly one place in the code, `agent::Switches::of`.

use serde::{Deserialize, Serialize};

/// How the policy is selected each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GateMode {
    /// Eq (4): g_PFC from the NE and 5-HT signals, long-term when g > 0.5 (combos 1-3).
    Learned,
    /// g_PFC ~ U(0, 1) (combo 4: no scene imagination).
    Random,
    /// Always the long-term policy, g = 1 (combos 5-7).
    LongOnly,
    /// Always the short-term policy, g = 0 (combos 8-10).
    ShortOnly,
}

/// What the short-term policy's action is projected onto.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProjectionMode {
    /// Eq (13-15): the box [-1, 1]^2 and the dynamic braking bound b_req (combos 1-8).
    FearBoundary,
    /// The box only, no b_req (combo 9).
    BoxOnly,
    /// No fear boundary: the raw action, clamped only by the vehicle's physical limits (the
    /// environment's [-1, 1] scaling) (combo 10).
    None,
}

/// The ablation switches. Defaults = combo 1 (FULL).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ablation {
    /// Policy selection (`gate::Gate::select`; eq 17 trains only a learned gate).
    pub gate: GateMode,
    /// Psi = phi * Q_cost + (1 - phi) * Fear (true) or Psi = Q_cost (false, combo 4).
    pub fear_in_cost: bool,
    /// The dynamic fear cost multiplier lambda (true) or lambda = 0 (false, combos 6-7).
    pub fear_cost_multiplier: bool,
    /// The KL trust region: eta fitted by the dual and the KL term of eq (11) (true), or a
    /// fixed eta and no KL term (false, combo 7).
    pub trust_region: bool,
    /// Projection of the short-term action (online and in eq 19's next action).
    pub projection: ProjectionMode,
}

impl Default for Ablation {
    fn default() -> Self {
        Ablation {
            gate: GateMode::Learned,
            fear_in_cost: true,
            fear_cost_multiplier: true,
            trust_region: true,
            projection: ProjectionMode::FearBoundary,
        }
    }
}

fn is_false(v: &bool) -> bool {
    !*v
}

/// Every hyper-parameter of Brain-SAD. Field docs give the default and its source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// K: ensemble environment models. Default 5.
    pub ensemble_size: usize,
    /// L: imagination horizon, steps. Default 5.
    pub horizon: usize,
    /// N_c: candidate actions sampled from the long-term policy. Default 32.
    pub candidates: usize,
    /// N_q: critics in each critic ensemble. Default 2.
    pub critics: usize,
    /// Hidden width of every MLP (two hidden layers). Default 256.
    pub hidden: usize,
    /// Learning rates (Adam): ensemble model, critics, long-term actor (online M-step),
    /// short-term actor, gate parameters. Defaults 1e-3, 3e-4, 1e-4, 3e-4, 1e-2.
    pub lr_model: f64,
    pub lr_critic: f64,
    pub lr_actor: f64,
    pub lr_short_actor: f64,
    pub lr_gate: f64,
    /// gamma: discount. Default 0.99.
    pub gamma: f64,
    /// tau: target-network Polyak rate. Default 0.005.
    pub tau: f64,
    /// beta (eq 3): weight of collision risk against state deviation in Fear. Default 0.5.
    /// Combo 2 sets 0, combo 3 sets 1. Read in `fear::fear_signal`'s caller `WorldModel::imagine`.
    pub beta: f64,
    /// Eq (2)'s imagined states: true samples s_hat ~ N(mu, sigma^2) at every imagined step
    /// (the reading guide); false follows the members' mean (s + delta) and keeps sigma for
    /// Fear's deviation term only. On scene B (FULL, seed 1) the predicted sigma averaged 1.3 in
    /// the model's normalised units, so a sampled step leaves the states the model was trained
    /// on and the later steps' p_col falls back to the base rate (docs/learning.md). Read in
    /// `WorldModel::imagine`. Default true.
    pub imagination_noise: bool,
    /// phi (eq 6): weight of Q_cost against Fear in Psi. Default 0.5.
    pub phi: f64,
    /// eps_F (eq 7): bound on E_q[Psi]. Default 0.2.
    pub eps_fear: f64,
    /// eps_KL (eq 7): KL trust region of the E-step. Default 0.1.
    pub eps_kl: f64,
    /// beta_KL (eq 11): weight of KL(pi_theta || pi_old) in the M-step. Default 10 (with 1,
    /// Adam's per-step moves drag the policy into tanh saturation before the critics learn).
    pub kl_weight: f64,
    /// Floor of the long-term actor's log std, a soft bound (`nets::soft_bound`; keeps
    /// exploration alive: the weighted maximum-likelihood M-step on finite candidate sets
    /// shrinks the std). Default -1.5.
    pub actor_log_std_min: f64,
    /// Weight of the quadratic penalty on the actor's pre-tanh mean beyond +-2 in the M-step
    /// (`nets::mean_penalty`); 0 turns it off. Default 1.0.
    pub actor_mean_penalty: f64,
    /// eta's start (and its fixed value when the trust region is ablated). Default 1.0.
    pub eta_init: f64,
    /// lambda's start. Default 0.0.
    pub lambda_init: f64,
    /// lambda's projected dual-ascent rate. Default 0.01.
    pub lambda_lr: f64,
    /// How eq (7)'s fear constraint E_q[Psi] <= eps_F sets lambda. false (the reading guide):
    /// one lambda shared by every state, moved by projected dual ascent on E_q[Psi] averaged
    /// over the E-step's states (`lambda_lr`). true: eq (7) solved at each state, as eq (7)
    /// states it (a constraint at s_t): the smallest lambda >= 0 whose weights meet the bound
    /// there (`posterior::solve_lambda`), so lambda is 0 where the candidates' Psi is low and
    /// grows the moment Fear or Q_cost rises (eta is then fitted to Q_R alone, so one state's
    /// large lambda does not flatten the others' weights); `lambda_init` and `lambda_lr` are
    /// then unused.
    /// With the defaults the shared lambda never left 0 on scenes A-C (E_q[Psi] stayed under
    /// eps_F 0.2, docs/learning.md). Read in `LongTermPolicy::step`. Default false.
    pub lambda_per_state: bool,
    /// How eq (7)'s KL bound eps_KL sets eta over the E-step's states (the current one and
    /// `online_batch` buffer states). false (MPO's batch E-step): one eta minimising the dual
    /// averaged over the states, so the states with the widest spread of Q_R spend the KL
    /// budget and a state whose candidates differ by little (at the top speed, review 18's
    /// finding 2) gets nearly uniform weights. true: each state's own dual, so every state's
    /// weights sit at KL eps_KL from its prior, however narrow its spread
    /// (`posterior::tests::a_per_state_eta_gives_every_state_the_trust_regions_kl`); the
    /// recorded eta is the current state's. Read in `LongTermPolicy::fit_etas`. Default false
    /// (left out of a run's config and id when false, so runs from before the key keep theirs).
    #[serde(skip_serializing_if = "is_false")]
    pub eta_per_state: bool,
    /// dist_r (eq 12): risk-neighbour distance, m. Default 30.
    pub dist_risk: f64,
    /// TTC_r (eq 12): risk-neighbour TTC, s. Default 3.
    pub ttc_risk: f64,
    /// dist_min (eq 12): the gap to keep when braking, m. Default 2.
    pub dist_min: f64,
    /// beta of eq (19): weight of the imitation term against the critic term. Default 0.5.
    pub imitation_weight: f64,
    /// Exploration noise std of the short-term actor. Default 0.1.
    pub short_noise: f64,
    /// An offline update (eq 20) every this many environment steps. Default 5 (the paper).
    pub offline_every: usize,
    /// Eq (18)'s rows: false (the paper) trains the long-term reward and cost critics on
    /// long-term rows only; true on every row. Both are off-policy TD for the long-term policy
    /// (the target action comes from its target actor), so the short-term policy's braking rows
    /// can show the long-term critics what braking near a conflict is worth. Default false.
    pub long_critics_on_all_rows: bool,
    /// Offline batch size. Default 64.
    pub batch_size: usize,
    /// Buffer states, drawn uniformly, that join the current state in the online E-step and
    /// M-step (eq 11's s_t ~ Buff): each gets N_c fresh candidates from the old policy, their
    /// Fear stored with its row, weights by the shared eta. 0: the current state alone. Default 16.
    pub online_batch: usize,
    /// Of each state's N_c candidates in the E-step (the current state's and each buffer
    /// state's), this many are drawn uniformly from [-1, 1]^2 instead of from the old policy
    /// (the last ones; candidate 0 stays the prior's). Eq (5) draws them all from
    /// pi_{theta_{t-1}}: a policy whose acceleration mean sits at tanh 0.85 proposes a braking
    /// candidate in about one E-step in ten, so the weights cannot find a slow-down
    /// (docs/learning.md, review 9's F1). Weighted like the others (no density-ratio
    /// correction). Read in `LongTermPolicy::sample_candidates`. Default 0 (the paper).
    pub explore_candidates: usize,
    /// The first this many environment steps of a run act uniformly at random in [-1, 1]^2
    /// whichever policy the gate selects (the paper is silent on the warm-up's actions; SAC's
    /// 1000 random steps are the common choice), so the buffer holds slow approaches and
    /// braking. Read in `Agent::act`. Default 0 (the policies act from the first step).
    pub uniform_warmup_steps: usize,
    /// Episode segment length for the gate's eq (17). Default 32.
    pub gate_segment: usize,
    /// Environment steps before offline updates start. Default 256.
    pub warmup_steps: usize,
    /// Section 3.4's training order, in offline updates since the first: the ensemble model
    /// trains from the first update; the gate (eq 17) once the model has had
    /// `gate_from_update` updates ("after the model becomes reliable"); the long- and
    /// short-term critics and the short-term actor (eq 18-19) from `critics_from_update`
    /// ("when policy selection becomes reliable"); the online M-step (eq 11) from
    /// `m_step_from_update`, once the critics it reads have trained (before that their
    /// arbitrary ranking would drag the policy). Defaults 50, 100, 200. Read in
    /// `Agent::training_stage`.
    pub gate_from_update: usize,
    pub critics_from_update: usize,
    pub m_step_from_update: usize,
    /// The world model's state normaliser is fitted once, at the first offline update, and then
    /// frozen (refitting would silently move the model's coordinates); each dimension's std is
    /// floored here (state units, where the observation is scaled to about [-1, 1]) so a
    /// dimension that was nearly constant during the warm-up is not inflated in Fear's sigma.
    /// Default 0.1.
    pub normaliser_std_floor: f64,
    /// Replay capacity, rows. Default 1_000_000 (the paper).
    pub buffer_capacity: usize,
    /// lambda_1..4 of eq (20). Defaults 1.
    pub w_model: f64,
    pub w_gate: f64,
    pub w_long_critic: f64,
    pub w_short: f64,
    /// eq (16)'s p_col target is 1 on the rows within this many steps before a collision or
    /// leaving the road (a per-step label would be 1 on one row in hundreds, leaving p_col ~ 0).
    /// Default 30 (3 s, eq 12's TTC_r: a warning 1 s ahead comes too late for any braking to
    /// help, so Fear and the gate could only react once a crash is certain).
    pub collision_horizon: usize,
    /// Eq (17)'s y_t ("whether the trajectory ended with a collision") is 1 on the rows within
    /// this many steps before a crash; 0 puts it on every row of a crashed episode (the reading
    /// guide's literal reading). Default 0. 30 (the crash's last 3 s, p_col's horizon) was
    /// measured on scene A (FULL, 3 seeds, docs/learning.md): SR and the short-term share did
    /// not move beyond the seeds' spread, so the literal reading stays.
    pub gate_crash_horizon: usize,
    /// eq (16)'s lambda: weight of the collision BCE. Default 1.0.
    pub col_weight: f64,
    /// eq (17)'s lambda_safe, lambda_Reward, lambda_NE, lambda_5HT. Defaults 1.
    pub gate_w_safe: f64,
    pub gate_w_reward: f64,
    pub gate_w_ne: f64,
    pub gate_w_5ht: f64,
    /// Gate parameters' start: eta_NE = eta_5HT, gamma_NE = gamma_5HT, W_5HT = W_NE, bias.
    /// Defaults 0.9, 0.1, 4, -4/3. With eta + gamma = 1 a steady Fear f gives NE = f and
    /// 5HT = 1 - f, so g = sigmoid(W (1 - 2f) + bias): the bias puts the switch at f = 1/3
    /// (READING-GUIDE's fixed-point arithmetic of eq 17: NE > 5HT exactly when Fear > 1/3) and
    /// W = 4 makes it a switch (g 0.87 at Fear 0.1, 0.21 at Fear 0.5). The paper's literal
    /// W = 1, bias 0 (g in (0.27, 0.73), switch at Fear 0.5) never switched on scene A: Fear
    /// stayed in 0.07-0.24 (docs/learning.md). All seven are trained by eq (17)
    /// (`fear::GateParams`).
    pub gate_eta_init: f64,
    pub gate_gamma_init: f64,
    pub gate_w_init: f64,
    pub gate_bias_init: f64,
    /// After a step of the short-term policy, the next this many steps stay with it whatever
    /// g_PFC says (a hold; eq 4 has none). On the released scene C (FULL, 3 seeds), 33 of the
    /// 80 collisions of episodes 100-149 came after the gate had handed back within the last
    /// 5 s: the short-term policy brakes, Fear falls with the speed, g rises above 0.5 and the
    /// long-term policy accelerates into the crossing vehicle. A hold of 20 steps removes those
    /// (3 of 72 left) but not the collisions (results/reproduction/gate-hold/). Only eq (4)'s
    /// learned gate (combos 1-3) holds. Read in `Gate::select`. Default 0 (the paper).
    pub gate_hold_steps: usize,
    /// Newton steps of the eta dual per online step. Default 5.
    pub eta_steps: usize,
    /// The ablation switches (combo 1 = FULL by default).
    pub ablation: Ablation,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            ensemble_size: 5,
            horizon: 5,
            candidates: 32,
            critics: 2,
            hidden: 256,
            lr_model: 1e-3,
            lr_critic: 3e-4,
            lr_actor: 1e-4,
            lr_short_actor: 3e-4,
            lr_gate: 1e-2,
            gamma: 0.99,
            tau: 0.005,
            beta: 0.5,
            imagination_noise: true,
            phi: 0.5,
            eps_fear: 0.2,
            eps_kl: 0.1,
            kl_weight: 10.0,
            actor_log_std_min: -1.5,
            actor_mean_penalty: 1.0,
            eta_init: 1.0,
            lambda_init: 0.0,
            lambda_lr: 0.01,
            lambda_per_state: false,
            eta_per_state: false,
            dist_risk: 30.0,
            ttc_risk: 3.0,
            dist_min: 2.0,
            imitation_weight: 0.5,
            short_noise: 0.1,
            offline_every: 5,
            batch_size: 64,
            online_batch: 16,
            gate_segment: 32,
            explore_candidates: 0,
            uniform_warmup_steps: 0,
            warmup_steps: 256,
            gate_from_update: 50,
            critics_from_update: 100,
            m_step_from_update: 200,
            normaliser_std_floor: 0.1,
            buffer_capacity: 1_000_000,
            w_model: 1.0,
            w_gate: 1.0,
            w_long_critic: 1.0,
            w_short: 1.0,
            collision_horizon: 30,
            long_critics_on_all_rows: false,
            gate_crash_horizon: 0,
            col_weight: 1.0,
            gate_w_safe: 1.0,
            gate_w_reward: 1.0,
            gate_w_ne: 1.0,
            gate_w_5ht: 1.0,
            gate_eta_init: 0.9,
            gate_gamma_init: 0.1,
            gate_w_init: 4.0,
            gate_bias_init: -4.0 / 3.0,
            gate_hold_steps: 0,
            eta_steps: 5,
            ablation: Ablation::default(),
        }
    }
}

/// The combos of Tables 1-2, in order (combo n at n - 1): each name and its overlay on the
/// default config, the file `ablations/<name>.yaml` (the one combo table: specs, presets and
/// reports read it).
pub const COMBOS: [(&str, &str); 10] = [
    ("combo-01-full", include_str!("../../ablations/combo-01-full.yaml")),
    ("combo-02-fear-deviation-only", include_str!("../../ablations/combo-02-fear-deviation-only.yaml")),
    ("combo-03-fear-collision-only", include_str!("../../ablations/combo-03-fear-collision-only.yaml")),
    ("combo-04-no-imagination", include_str!("../../ablations/combo-04-no-imagination.yaml")),
    ("combo-05-long-only", include_str!("../../ablations/combo-05-long-only.yaml")),
    ("combo-06-long-no-fear-cost", include_str!("../../ablations/combo-06-long-no-fear-cost.yaml")),
    ("combo-07-long-no-trust-region", include_str!("../../ablations/combo-07-long-no-trust-region.yaml")),
    ("combo-08-short-only", include_str!("../../ablations/combo-08-short-only.yaml")),
    ("combo-09-short-no-brake-bound", include_str!("../../ablations/combo-09-short-no-brake-bound.yaml")),
    ("combo-10-no-fear-boundary", include_str!("../../ablations/combo-10-no-fear-boundary.yaml")),
];

/// Merges the YAML mapping `over` into `base`, mapping by mapping (a scalar or a list replaces).
pub fn merge_yaml(base: &mut serde_yaml::Value, over: &serde_yaml::Value) {
    match (base, over) {
        (serde_yaml::Value::Mapping(b), serde_yaml::Value::Mapping(o)) => {
            for (k, v) in o {
                match b.get_mut(k) {
                    Some(slot) if slot.is_mapping() && v.is_mapping() => merge_yaml(slot, v),
                    _ => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, o) => *b = o.clone(),
    }
}

impl AgentConfig {
    /// The default config with combo `n` (1-10) applied: its overlay from [`COMBOS`].
    pub fn combo(n: usize) -> Option<Self> {
        let (_, overlay) = COMBOS.get(n.checked_sub(1)?)?;
        let mut value = serde_yaml::to_value(AgentConfig::default()).expect("config serialises");
        merge_yaml(&mut value, &serde_yaml::from_str(overlay).expect("the combos' overlays are YAML"));
        Some(serde_yaml::from_value(value).expect("the combos' overlays are configs"))
    }

    /// A preset by name (`combo-08-short-only`, or just `combo-08`).
    pub fn preset(name: &str) -> Option<Self> {
        let n = COMBOS.iter().position(|(c, _)| *c == name || c.starts_with(&format!("{name}-")))?;
        Self::combo(n + 1)
    }

    /// Is scene imagination needed at all? Not when neither the gate nor Psi reads Fear.
    pub fn needs_imagination(&self) -> bool {
        crate::agent::Switches::of(self).imagination
    }
}

/// A section of the config: the fields one part of the agent reads, copied out of the flat
/// [`AgentConfig`] (the spec YAML, run ids and snapshots keep the flat keys; each field here
/// keeps its key's name, so a key greps to every use). Built by `AgentConfig::world_model`,
/// `long_term`, `short_term` and `gate`.
macro_rules! config_section {
    ($(#[$doc:meta])* $section:ident, $method:ident { $($field:ident: $ty:ty,)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $section {
            $(pub $field: $ty,)*
        }

        impl AgentConfig {
            $(#[$doc])*
            pub fn $method(&self) -> $section {
                $section { $($field: self.$field,)* }
            }
        }
    };
}

config_section!(
    /// The world model's section: the ensemble's size, width and learning rate.
    WorldModelConfig, world_model {
        ensemble_size: usize,
        hidden: usize,
        lr_model: f64,
    }
);

config_section!(
    /// The long-term policy's section: its networks, the E-step (eq 5-10) and M-step (eq 11),
    /// the duals lambda and eta, the critics' targets.
    LongTermConfig, long_term {
        hidden: usize,
        critics: usize,
        candidates: usize,
        lr_actor: f64,
        lr_critic: f64,
        actor_log_std_min: f64,
        actor_mean_penalty: f64,
        eta_init: f64,
        lambda_init: f64,
        lambda_lr: f64,
        lambda_per_state: bool,
        eta_per_state: bool,
        phi: f64,
        gamma: f64,
        tau: f64,
        eps_fear: f64,
        eps_kl: f64,
        eta_steps: usize,
        online_batch: usize,
        explore_candidates: usize,
    }
);

config_section!(
    /// The short-term policy's section: its networks, exploration, the risk set and braking
    /// bound of eq (12-15), eq (19)'s weights.
    ShortTermConfig, short_term {
        hidden: usize,
        critics: usize,
        lr_short_actor: f64,
        lr_critic: f64,
        short_noise: f64,
        dist_risk: f64,
        ttc_risk: f64,
        dist_min: f64,
        imitation_weight: f64,
        gamma: f64,
    }
);

config_section!(
    /// The gate's section: eq (4)'s starting parameters, its learning rate and eq (17)'s weights.
    GateConfig, gate {
        gate_eta_init: f64,
        gate_gamma_init: f64,
        gate_w_init: f64,
        gate_bias_init: f64,
        gate_hold_steps: usize,
        lr_gate: f64,
        gate_w_safe: f64,
        gate_w_reward: f64,
        gate_w_ne: f64,
        gate_w_5ht: f64,
    }
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_by_name_and_number() {
        assert_eq!(AgentConfig::preset("combo-08").unwrap().ablation.gate, GateMode::ShortOnly);
        assert_eq!(AgentConfig::preset("combo-10-no-fear-boundary").unwrap().ablation.projection, ProjectionMode::None);
        assert_eq!(AgentConfig::preset("combo-02").unwrap().beta, 0.0);
        assert!(AgentConfig::preset("combo-11").is_none());
        assert_eq!(AgentConfig::combo(1).unwrap(), AgentConfig::default());
        assert!(!AgentConfig::combo(4).unwrap().needs_imagination());
    }

    #[test]
    fn sections_copy_their_fields_from_the_flat_config() {
        let c: AgentConfig = serde_yaml::from_str("hidden: 48\nlr_gate: 0.5\ndist_min: 3.0\n").unwrap();
        assert_eq!(c.world_model().hidden, 48);
        assert_eq!(c.long_term().hidden, 48);
        assert_eq!(c.short_term().dist_min, 3.0);
        assert_eq!(c.gate().lr_gate, 0.5);
        assert_eq!(c.gate().gate_bias_init, -4.0 / 3.0);
    }

    #[test]
    fn yaml_overrides_reject_unknown_keys() {
        let c: AgentConfig = serde_yaml::from_str("horizon: 3\nablation: {gate: long_only}\n").unwrap();
        assert_eq!(c.horizon, 3);
        assert_eq!(c.ablation.gate, GateMode::LongOnly);
        assert_eq!(c.candidates, 32);
        let e = serde_yaml::from_str::<AgentConfig>("horizonn: 3\n").unwrap_err().to_string();
        assert!(e.contains("horizonn"), "{e}");
    }
}
