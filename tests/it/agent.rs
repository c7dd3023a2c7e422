//! The agent: learning on the toy environment, combo 8's braking bound, determinism per seed,
//! every network's loss falling on a fixed batch, and a short run against real SUMO.

use brainsad::agent::config::AgentConfig;
use brainsad::agent::train::train;
use brainsad::agent::Agent;
use brainsad::env::{Ending, Environment};
use brainsad::episode::{Observer, Quiet};

use crate::toy::ToyEnv;

/// Small sizes so a test trains in seconds.
pub fn small(mut c: AgentConfig) -> AgentConfig {
    c.ensemble_size = 3;
    c.horizon = 3;
    c.candidates = 16;
    c.hidden = 64;
    c.warmup_steps = 64;
    c.batch_size = 32;
    c
}

/// Per-episode outcome on the toy task: (obstacle?, ending, mean |steer|, short-term share).
struct ToyLog {
    episodes: Vec<(bool, Ending, f64, f64)>,
    steer: f64,
    steps: u32,
    obstacle: bool,
}

impl Observer for ToyLog {
    fn step(
        &mut self,
        _: u32,
        _: u32,
        obs: &brainsad::env::Observation,
        decision: &brainsad::episode::Decision,
        _: &brainsad::env::Transition,
    ) -> brainsad::Result<()> {
        let trace = decision.trace.as_ref().expect("Brain-SAD's trace");
        if self.steps == 0 {
            // An obstacle episode shows the obstacle in the front sector from the first step.
            self.obstacle = obs.neighbours[1].id.is_some();
        }
        self.steer += trace.action[0].abs() as f64;
        self.steps += 1;
        Ok(())
    }
    fn episode(&mut self, s: &brainsad::episode::EpisodeStats) -> brainsad::Result<()> {
        self.episodes.push((self.obstacle, s.ending, self.steer / self.steps as f64, s.short_share.unwrap_or(0.0)));
        self.steer = 0.0;
        self.steps = 0;
        Ok(())
    }
}

fn toy_log() -> ToyLog {
    ToyLog { episodes: Vec::new(), steer: 0.0, steps: 0, obstacle: false }
}

/// Trains FULL on the toy task with `seed` and checks its last 30 episodes against its first 30
/// and against the best obstacle-blind policy (always accelerate, wheel straight) on the same
/// seeds: it learned to reach the goal (late SR at least 20 points above early SR: no constant
/// policy does that), it hits the obstacle at least 20 points less often than the blind policy
/// (which hits it in every obstacle episode), and its steer did not collapse (a steer saturated
/// at +-1 leaves the road within 15 steps). A weaker claim than "beats the blind policy's SR",
/// which this learner misses on some seeds (docs/learning.md).
fn full_agent_learns_the_toy_task(seed: u64) {
    let mut env = ToyEnv::new();
    let (mut blind_ok, mut blind_crash) = (0, 0);
    for e in 0..TOY_EPISODES as u64 {
        env.reset(1000 + e).unwrap();
        loop {
            let t = env.step([0.0, 1.0]).unwrap();
            if let Some(end) = t.ending {
                blind_ok += (end == Ending::Success) as u32;
                blind_crash += (end == Ending::Collision) as u32;
                break;
            }
        }
    }
    let blind_sr = blind_ok as f64 / TOY_EPISODES as f64;
    let blind_cr = blind_crash as f64 / TOY_EPISODES as f64;
    assert!(
        blind_sr <= 0.6 && blind_cr >= 0.3,
        "the toy task is not trivial: always-accelerate SR {blind_sr}, CR {blind_cr}"
    );
    let mut agent = Agent::new(small(AgentConfig::default()), seed).unwrap();
    let mut log = toy_log();
    train(&mut agent, &mut env, TOY_EPISODES, 1000, &mut log).unwrap();
    let late = &log.episodes[(TOY_EPISODES - 30) as usize..];
    let early_sr = log.episodes[..30].iter().filter(|x| x.1 == Ending::Success).count() as f64 / 30.0;
    let rate = |e: Ending| late.iter().filter(|x| x.1 == e).count() as f64 / late.len() as f64;
    let steer = late.iter().map(|e| e.2).sum::<f64>() / late.len() as f64;
    let table: Vec<String> = log
        .episodes
        .chunks(10)
        .map(|c| {
            let n = |e: Ending| c.iter().filter(|x| x.1 == e).count();
            let short = c.iter().map(|x| x.3).sum::<f64>() / c.len() as f64;
            format!(
                "S{} C{} O{} T{} short {short:.2}",
                n(Ending::Success),
                n(Ending::Collision),
                n(Ending::OffRoad),
                n(Ending::Timeout)
            )
        })
        .collect();
    let (sr, cr) = (rate(Ending::Success), rate(Ending::Collision));
    assert!(sr >= early_sr + 0.2, "seed {seed}: late SR {sr:.2} vs early {early_sr:.2} (always-accelerate {blind_sr:.2}); per 10 episodes: {table:?}");
    assert!(
        cr <= blind_cr - 0.2,
        "seed {seed}: late collision rate {cr:.2} vs always-accelerate {blind_cr:.2}: {table:?}"
    );
    assert!(steer < 0.5, "seed {seed}: mean |steer| {steer:.2}: {table:?}");
}

// Two seeds (of those measured, 3 is among the best and 6 the worst; see docs/learning.md).
#[test]
fn the_full_agent_learns_the_toy_task_seed_3() {
    full_agent_learns_the_toy_task(3);
}

#[test]
fn the_full_agent_learns_the_toy_task_seed_6() {
    full_agent_learns_the_toy_task(6);
}

/// Episodes of the toy learning test.
const TOY_EPISODES: u32 = 100;

#[test]
fn the_m_step_treats_sampled_candidates_as_data() {
    // Two identical agents; one M-step on the candidates the online step samples, the other on
    // their values copied into a fresh tensor. Equal weights afterwards: no gradient flowed
    // into the candidates (through them the loss pushes |a| to 1 and shrinks the std).
    let cfg = small(AgentConfig::default());
    let (mut a, mut b) = (Agent::new(cfg.clone(), 21).unwrap(), Agent::new(cfg, 21).unwrap());
    let s = ToyEnv::new().reset(5).unwrap().state;
    let cands = a.sample_candidates(&s).unwrap();
    let values = cands.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let copy = candle_core::Tensor::from_vec(values, cands.dims(), &candle_core::Device::Cpu).unwrap();
    let n = cands.dim(0).unwrap();
    let w: Vec<f64> = (0..n).map(|i| (i as f64 + 1.0) / (n * (n + 1) / 2) as f64).collect();
    a.m_step(&s, &cands, &w, 0.0).unwrap();
    b.m_step(&s, &copy, &w, 0.0).unwrap();
    assert_eq!(weights(&a), weights(&b));
}

#[test]
fn the_batched_e_and_m_steps_keep_each_states_candidates_together() {
    // Eq 11 over M states: rows are state-major (state s's candidates are rows s*N_c ..).
    // Two states' advantages in one call are each state's own advantages; an M-step on one
    // state written twice (weights repeated) has the loss of the M-step on it once.
    let cfg = small(AgentConfig::default());
    let mut a = Agent::new(cfg.clone(), 23).unwrap();
    let (s1, s2) = (ToyEnv::new().reset(5).unwrap().state, ToyEnv::new().reset(9).unwrap().state);
    let (c1, c2) = (a.sample_candidates(&s1).unwrap(), a.sample_candidates(&s2).unwrap());
    let n = c1.dim(0).unwrap();
    let f1: Vec<f64> = (0..n).map(|i| 0.01 * i as f64).collect();
    let f2: Vec<f64> = (0..n).map(|i| 0.5 - 0.01 * i as f64).collect();
    let (_, a1) = a.advantages_of(&s1, &c1, &f1).unwrap();
    let (_, a2) = a.advantages_of(&s2, &c2, &f2).unwrap();
    let both = candle_core::Tensor::cat(&[&c1, &c2], 0).unwrap();
    let (_, a12) = a.advantages_of(&[s1, s2].concat(), &both, &[f1, f2].concat()).unwrap();
    let close = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-5);
    assert!(close(&a12[..n], &a1) && close(&a12[n..], &a2), "{a12:?} vs {a1:?} {a2:?}");
    let w: Vec<f64> = (0..n).map(|i| (i as f64 + 1.0) / (n * (n + 1) / 2) as f64).collect();
    let (mut x, mut y) = (Agent::new(cfg.clone(), 24).unwrap(), Agent::new(cfg, 24).unwrap());
    let once = x.m_step(&s1, &c1, &w, 10.0).unwrap();
    let twice = y
        .m_step(&[s1, s1].concat(), &candle_core::Tensor::cat(&[&c1, &c1], 0).unwrap(), &[w.clone(), w].concat(), 10.0)
        .unwrap();
    assert!((once - twice).abs() < 1e-5, "{once} vs {twice}");
}

/// 300 M-steps with uniform weights on fresh candidates at one state; returns the policy's
/// (tanh(mean), log std) per action dimension before and after. `attached` builds the
/// candidates with the graph attached (the pre-fix sampling), else as the online step does.
/// 300 M-steps with uniform weights at one toy state from an agent of seed `seed`: (tanh(mean),
/// log std) of both action dimensions before and after.
fn uniform_m_steps(attached: bool, seed: u64) -> ([f32; 4], [f32; 4]) {
    let mut cfg = small(AgentConfig::default());
    cfg.lr_actor = 1e-3;
    let mut agent = Agent::new(cfg, seed).unwrap();
    let s = ToyEnv::new().reset(5).unwrap().state;
    let dev = candle_core::Device::Cpu;
    let st = candle_core::Tensor::from_slice(&s, (1, s.len()), &dev).unwrap();
    let dist = |agent: &Agent| {
        let (mu, ls) = agent.long.actor.dist(&st).unwrap();
        let (m, l) = (
            mu.tanh().unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            ls.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        );
        [m[0], m[1], l[0], l[1]]
    };
    let before = dist(&agent);
    let n = agent.cfg.candidates;
    let w = vec![1.0 / n as f64; n];
    let mut rng = brainsad::rng::Rng::new(5);
    for _ in 0..300 {
        let c = if attached {
            let (mu, ls) = agent.long.actor.dist(&st).unwrap();
            let eps = candle_core::Tensor::from_vec(rng.normals(n * 2), (n, 2), &dev).unwrap();
            (mu.broadcast_as((n, 2)).unwrap() + (ls.exp().unwrap().broadcast_as((n, 2)).unwrap() * eps).unwrap())
                .unwrap()
                .tanh()
                .unwrap()
        } else {
            agent.sample_candidates(&s).unwrap()
        };
        agent.m_step(&s, &c, &w, 0.0).unwrap();
    }
    (before, dist(&agent))
}

#[test]
fn uniform_weights_leave_the_policy_where_it_is() {
    // With uniform posterior weights the M-step fits the policy to its own samples: no
    // systematic drift. Differentiating through the candidates (the pre-fix sampling) pushes
    // |a| towards 1 and shrinks the std to its floor; the online step's candidates must not.
    // At one state and lr 1e-3 the mean still walks at random (Adam moves every last-layer
    // weight by about lr in the same direction, so the mean moves about 0.03 a step on the
    // gradient's noise): over agents of seeds 20-35, measured 2026-12-22, detached tanh(mean)
    // ended 0.003-1.05 away from its start, in either direction, its log std at -0.77 to 0.48;
    // attached, every seed ended at |tanh(mean)| 0.995 on both dimensions and log std -1.50
    // (the floor). So the test reads the collapse's signature per seed and the drift's sign
    // over 8 seeds: their signed mean drifts were 0.04 and -0.11; a random walk of about 0.5 a
    // seed gives a mean of 8 with standard deviation 0.18, and the bound 0.5 is 2.8 of those.
    let seeds = 20..28u64;
    let mut drift = [0f32; 2];
    for seed in seeds.clone() {
        let (_, collapsed) = uniform_m_steps(true, seed);
        assert!(
            collapsed[..2].iter().all(|m| m.abs() > 0.95) && collapsed[2..].iter().all(|l| *l < -1.4),
            "the check can see the collapse (seed {seed}): {collapsed:?}"
        );
        let (before, after) = uniform_m_steps(false, seed);
        assert!(!after[..2].iter().all(|m| m.abs() > 0.95), "seed {seed}: tanh(mean) {before:?} -> {after:?}");
        for d in 0..2 {
            assert!(after[2 + d] > -1.0, "seed {seed}: log std {d}: {} -> {}", before[2 + d], after[2 + d]);
            drift[d] += (after[d] - before[d]) / seeds.clone().count() as f32;
        }
    }
    assert!(drift.iter().all(|d| d.abs() < 0.5), "a systematic drift of tanh(mean): {drift:?}");
}

#[test]
fn the_short_actor_gradient_is_taken_before_the_critic_moves() {
    // Two agents with the same buffer and weights, one with a critic learning rate 1000 times
    // the other's. One offline update on the same batches: the short-term actor's new weights
    // must be equal, since its gradient is taken against the critic before either steps.
    let make = |lr_critic| {
        let mut cfg = small(AgentConfig::default());
        cfg.warmup_steps = usize::MAX;
        cfg.ablation.gate = brainsad::agent::config::GateMode::Random;
        (cfg.gate_from_update, cfg.critics_from_update) = (0, 0);
        cfg.lr_critic = lr_critic;
        let mut agent = Agent::new(cfg, 31).unwrap();
        train(&mut agent, &mut ToyEnv::new(), 3, 400, &mut Quiet).unwrap();
        agent
    };
    let (mut a, mut b) = (make(1e-4), make(1e-1));
    let batches = a.sample_batches();
    assert!(batches.short.len > 0);
    a.update_on(&batches).unwrap();
    b.update_on(&batches).unwrap();
    let short = |x: &Agent| {
        x.short
            .actor_params
            .named
            .iter()
            .map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(short(&a), short(&b));
    let critic =
        |x: &Agent| x.long.critic_params.named[0].1.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_ne!(critic(&a), critic(&b), "the critics did move differently");
}

#[test]
fn leaving_the_road_labels_the_episode_as_a_crash() {
    // Steer hard left on the toy road: held at the edge from step 5, off the road at step 14. Every row gets y = 1 and the
    // last collision_horizon rows the p_col label, as for a collision.
    let mut cfg = small(AgentConfig::default());
    cfg.warmup_steps = usize::MAX;
    cfg.collision_horizon = 4;
    let mut agent = Agent::new(cfg, 41).unwrap();
    let mut env = ToyEnv::new();
    let mut obs = env.reset(2).unwrap();
    agent.start_episode();
    let ending = loop {
        let (_, mut trace) = agent.act(&obs, 6.0).unwrap();
        trace.action = [-1.0, 0.2];
        let t = env.step(trace.action).unwrap();
        agent.observe(&obs, &trace, &t, 6.0).unwrap();
        if let Some(e) = t.ending {
            break e;
        }
        obs = t.obs;
    };
    assert_eq!(ending, Ending::OffRoad);
    let n = agent.buffer.len() as u64;
    assert_eq!(n, 14);
    assert!((0..n).all(|g| agent.buffer.row(g).y));
    assert_eq!((0..n).filter(|g| agent.buffer.row(*g).col).count(), 4);
}

#[test]
fn the_normaliser_is_fitted_once_and_frozen() {
    let mut cfg = small(AgentConfig::default());
    cfg.warmup_steps = 50;
    let mut agent = Agent::new(cfg, 51).unwrap();
    let mut env = ToyEnv::new();
    train(&mut agent, &mut env, 2, 600, &mut Quiet).unwrap();
    let first = agent.world.normaliser.clone();
    assert_ne!(
        first,
        brainsad::agent::nets::Normaliser::identity(brainsad::env::observation::OBS_DIM),
        "fitted at the first update"
    );
    assert!(first.std.iter().all(|s| *s >= 0.1), "floored: {:?}", first.std);
    train(&mut agent, &mut env, 4, 700, &mut Quiet).unwrap();
    assert_eq!(agent.world.normaliser, first, "never refitted");
}

#[test]
fn the_parts_train_in_section_3_4s_order() {
    // Model first; the gate from update 2; the critics from 4; the M-step from 6.
    let mut cfg = small(AgentConfig::default());
    cfg.warmup_steps = 200; // a toy episode is at most 200 steps: eq 17 has a finished one
    (cfg.gate_from_update, cfg.critics_from_update, cfg.m_step_from_update) = (2, 4, 6);
    cfg.ablation.gate = brainsad::agent::config::GateMode::Random;
    let mut agent = Agent::new(cfg, 61).unwrap();
    struct Losses(Vec<brainsad::agent::offline::LossTrace>, Vec<bool>);
    impl Observer for Losses {
        fn step(
            &mut self,
            _: u32,
            _: u32,
            _: &brainsad::env::Observation,
            decision: &brainsad::episode::Decision,
            _: &brainsad::env::Transition,
        ) -> brainsad::Result<()> {
            let t = decision.trace.as_ref().expect("Brain-SAD's trace");
            if t.is_long() {
                self.1.push(t.actor_loss().is_some());
            }
            Ok(())
        }
        fn offline(&mut self, l: &brainsad::agent::offline::LossTrace) -> brainsad::Result<()> {
            self.0.push(l.clone());
            Ok(())
        }
    }
    agent.cfg.ablation.gate = brainsad::agent::config::GateMode::Learned;
    let mut obs = Losses(Vec::new(), Vec::new());
    train(&mut agent, &mut ToyEnv::new(), 3, 800, &mut obs).unwrap();
    let l = &obs.0;
    assert!(l.len() > 10);
    assert!(l[0].model_nll.is_finite() && l[0].gate.is_nan() && l[0].reward_critic.is_nan());
    assert!(l[2].gate.is_finite() && l[2].reward_critic.is_nan());
    // The critics from update 4 on: each critic trains once its policy's rows exist (a seed
    // whose first rows are all short-term trains the short-term critic first).
    assert!(l[..4].iter().all(|u| u.reward_critic.is_nan() && u.short_critic.is_nan()), "{:#?}", &l[..4]);
    assert!(l[4].reward_critic.is_finite() || l[4].short_critic.is_finite(), "{:#?}", l[4]);
    assert!(l[4..].iter().any(|u| u.reward_critic.is_finite() && u.cost_critic.is_finite()));
    // The M-step only once 6 updates have run: the first long-term steps have none, later ones do.
    assert!(!obs.1[0] && *obs.1.last().unwrap());
}

#[test]
fn evaluation_is_frozen_and_acts_with_the_mean() {
    use brainsad::agent::train::evaluate;
    struct Seen(Vec<([f32; brainsad::env::observation::OBS_DIM], [f32; 2], bool)>);
    impl Observer for Seen {
        fn step(
            &mut self,
            _: u32,
            _: u32,
            obs: &brainsad::env::Observation,
            decision: &brainsad::episode::Decision,
            _: &brainsad::env::Transition,
        ) -> brainsad::Result<()> {
            let t = decision.trace.as_ref().expect("Brain-SAD's trace");
            self.0.push((obs.state, t.action, t.is_long()));
            Ok(())
        }
    }
    let mut agent = Agent::new(small(AgentConfig::default()), 71).unwrap();
    let mut env = ToyEnv::new();
    train(&mut agent, &mut env, 3, 900, &mut Quiet).unwrap();
    let state = |a: &Agent| (weights(a), a.steps, a.buffer.len(), a.long.eta, a.long.lambda, a.updates);
    let before = state(&agent);
    let mut seen = Seen(Vec::new());
    evaluate(&mut agent, &mut env, 2, 50_000, &mut seen).unwrap();
    assert_eq!(state(&agent), before, "nothing learns, is stored, or moves a dual");
    // Wherever the long-term policy acted, the action is tanh of its mean at that state.
    let long: Vec<_> = seen.0.iter().filter(|x| x.2).collect();
    assert!(!long.is_empty());
    for (s, a, _) in long {
        let st = candle_core::Tensor::from_slice(&s[..], (1, s.len()), &candle_core::Device::Cpu).unwrap();
        let mu = agent.long.actor.dist(&st).unwrap().0.tanh().unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!((mu[0] - a[0]).abs() < 1e-6 && (mu[1] - a[1]).abs() < 1e-6, "{mu:?} vs {a:?}");
    }
}

struct BoundCheck {
    violations: usize,
    checked: usize,
}

impl Observer for BoundCheck {
    fn step(
        &mut self,
        _: u32,
        _: u32,
        obs: &brainsad::env::Observation,
        decision: &brainsad::episode::Decision,
        _: &brainsad::env::Transition,
    ) -> brainsad::Result<()> {
        let trace = decision.trace.as_ref().expect("Brain-SAD's trace");
        assert!(!trace.is_long(), "combo 8 never selects the long-term policy");
        // The bound recomputed from the physical neighbour data, independently of the agent.
        let n = &obs.neighbours[1];
        if n.id.is_some() && n.dist < 30.0 && n.closing_speed > 0.0 && n.dist / n.closing_speed < 3.0 {
            let demand = -(n.closing_speed.powi(2)) / (2.0 * (n.dist - 2.0).max(1e-3));
            let bound = (demand / 6.0).max(-1.0);
            self.checked += 1;
            if trace.action[1] as f64 > bound + 1e-6 {
                self.violations += 1;
            }
        }
        Ok(())
    }
}

#[test]
fn combo_8_never_exceeds_the_braking_bound() {
    let mut env = ToyEnv::new();
    let mut agent = Agent::new(small(AgentConfig::combo(8).unwrap()), 4).unwrap();
    let mut check = BoundCheck { violations: 0, checked: 0 };
    train(&mut agent, &mut env, 30, 2000, &mut check).unwrap();
    assert!(check.checked > 20, "the bound was active on {} steps only", check.checked);
    assert_eq!(check.violations, 0);
}

fn weights(agent: &Agent) -> Vec<Vec<f32>> {
    let mut out = Vec::new();
    for p in [
        &agent.world.params,
        &agent.long.actor_params,
        &agent.long.critic_params,
        &agent.short.critic_params,
        &agent.short.actor_params,
        &agent.gate.params,
    ] {
        for (_, v) in &p.named {
            out.push(v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap());
        }
    }
    out
}

struct Actions(Vec<[f32; 2]>);
impl Observer for Actions {
    fn step(
        &mut self,
        _: u32,
        _: u32,
        _: &brainsad::env::Observation,
        decision: &brainsad::episode::Decision,
        _: &brainsad::env::Transition,
    ) -> brainsad::Result<()> {
        let trace = decision.trace.as_ref().expect("Brain-SAD's trace");
        self.0.push(trace.action);
        Ok(())
    }
}

#[test]
fn the_same_seed_gives_identical_weights_and_actions() {
    let run = |seed| {
        let mut env = ToyEnv::new();
        let mut agent = Agent::new(small(AgentConfig::default()), seed).unwrap();
        let mut actions = Actions(Vec::new());
        train(&mut agent, &mut env, 4, 77, &mut actions).unwrap();
        assert!(agent.updates > 0);
        (weights(&agent), actions.0)
    };
    let (w1, a1) = run(5);
    let (w2, a2) = run(5);
    let (w3, a3) = run(6);
    assert_eq!(a1, a2);
    assert_eq!(w1, w2);
    assert_ne!(a1, a3);
    assert_ne!(w1, w3);
}

#[test]
fn every_network_loss_falls_on_a_fixed_batch() {
    let mut env = ToyEnv::new();
    let mut cfg = small(AgentConfig::default());
    cfg.warmup_steps = usize::MAX; // fill the buffer without training
    cfg.ablation.gate = brainsad::agent::config::GateMode::Random; // both policies' rows
    (cfg.gate_from_update, cfg.critics_from_update) = (0, 0); // every part from the first update
    let mut agent = Agent::new(cfg, 8).unwrap();
    train(&mut agent, &mut env, 6, 3000, &mut Quiet).unwrap();
    agent.cfg.ablation.gate = brainsad::agent::config::GateMode::Learned;
    agent.world.normaliser =
        brainsad::agent::nets::Normaliser::fit(agent.buffer.states(), brainsad::env::observation::OBS_DIM, 0.1);
    agent.world.fitted_at = agent.buffer.len();
    let batches = agent.sample_batches();
    assert!(batches.long.len > 0 && batches.short.len > 0 && !batches.segment.is_empty());
    let first = agent.update_on(&batches).unwrap();
    let mut last = first.clone();
    for _ in 0..150 {
        last = agent.update_on(&batches).unwrap();
    }
    for (name, a, b) in [
        ("model NLL", first.model_nll, last.model_nll),
        ("model BCE", first.model_bce, last.model_bce),
        ("gate", first.gate, last.gate),
        ("reward critic", first.reward_critic, last.reward_critic),
        ("cost critic", first.cost_critic, last.cost_critic),
        ("short critic", first.short_critic, last.short_critic),
        ("short actor", first.short_actor, last.short_actor),
    ] {
        assert!(b < a, "{name}: {a} -> {b}");
    }
    // The M-step's weighted log-likelihood on fixed candidates and weights.
    let s = batches.all.s[..brainsad::env::observation::OBS_DIM].to_vec();
    let cands =
        candle_core::Tensor::from_vec(vec![0.5f32, 0.2, -0.3, 0.4, 0.1, -0.6], (3, 2), &candle_core::Device::Cpu)
            .unwrap();
    let w = [0.7, 0.2, 0.1];
    let l0 = agent.m_step(&s, &cands, &w, 0.0).unwrap();
    let mut l = l0;
    for _ in 0..50 {
        l = agent.m_step(&s, &cands, &w, 0.0).unwrap();
    }
    assert!(l < l0, "M-step: {l0} -> {l}");
}

#[test]
fn the_agent_drives_real_sumo_without_saturating() {
    // FULL on scene A for 4 short episodes: every offline update's losses are finite, each
    // step's Fear is eq (3) of its own parts (beta 0.5: 0.5 p_col + 0.5 sigma / (1 + sigma)),
    // the episode table's short-term share counts the steps the short-term policy acted, and the
    // executed actions are not pinned at (+-1, +1) (the collapse).
    let mut env = crate::common::env("A");
    let mut cfg = small(AgentConfig::default());
    cfg.warmup_steps = 64;
    (cfg.gate_from_update, cfg.critics_from_update, cfg.m_step_from_update) = (5, 10, 20);
    let mut agent = Agent::new(cfg, 1).unwrap();
    struct Check {
        saturated: usize,
        steps: usize,
        fear_ok: bool,
        losses: usize,
        short: Vec<u32>,
    }
    impl Observer for Check {
        fn step(
            &mut self,
            _: u32,
            step: u32,
            _: &brainsad::env::Observation,
            decision: &brainsad::episode::Decision,
            _: &brainsad::env::Transition,
        ) -> brainsad::Result<()> {
            let t = decision.trace.as_ref().expect("Brain-SAD's trace");
            self.steps += 1;
            self.saturated += (t.action[0].abs() > 0.97 && t.action[1] > 0.97) as usize;
            self.fear_ok &= (t.fear - (0.5 * t.p_col + 0.5 * t.deviation / (1.0 + t.deviation))).abs() < 1e-9;
            if step == 1 {
                self.short.push(0);
            }
            *self.short.last_mut().unwrap() += !t.is_long() as u32;
            Ok(())
        }
        fn offline(&mut self, l: &brainsad::agent::offline::LossTrace) -> brainsad::Result<()> {
            assert!(l.total.is_finite() && l.model_nll.is_finite(), "{l:?}");
            self.losses += 1;
            Ok(())
        }
    }
    let mut check = Check { saturated: 0, steps: 0, fear_ok: true, losses: 0, short: Vec::new() };
    let stats = train(&mut agent, &mut env, 4, 1, &mut check).unwrap();
    assert_eq!(stats.len(), 4);
    assert!(check.losses > 20 && check.fear_ok);
    for (s, short) in stats.iter().zip(&check.short) {
        assert!(
            (s.short_share.unwrap() - *short as f64 / s.steps as f64).abs() < 1e-12,
            "{s:?} vs {short} short steps"
        );
    }
    assert!(
        (check.saturated as f64) < 0.2 * check.steps as f64,
        "{} of {} steps at (+-1, +1)",
        check.saturated,
        check.steps
    );
}

#[test]
fn a_checkpoint_restores_weights_and_state() {
    let mut env = ToyEnv::new();
    let mut agent = Agent::new(small(AgentConfig::default()), 11).unwrap();
    train(&mut agent, &mut env, 3, 50, &mut Quiet).unwrap();
    let dir = crate::common::tempdir("checkpoint");
    agent.save(&dir).unwrap();
    let mut loaded = Agent::load(&dir).unwrap();
    assert_eq!(weights(&agent), weights(&loaded));
    assert_eq!(
        (agent.long.lambda, agent.long.eta, agent.steps, agent.updates),
        (loaded.long.lambda, loaded.long.eta, loaded.steps, loaded.updates)
    );
    assert_eq!(agent.world.normaliser, loaded.world.normaliser);
    assert_eq!(agent.cfg, loaded.cfg);
    // Same state, same generator: the same imagination, Fear and gate on the next step.
    let obs = env.reset(99).unwrap();
    agent.start_episode();
    loaded.start_episode();
    let (_, t1) = agent.act(&obs, 6.0).unwrap();
    let (_, t2) = loaded.act(&obs, 6.0).unwrap();
    assert_eq!((t1.fear, t1.gate, t1.is_long()), (t2.fear, t2.gate, t2.is_long()));
    // A checkpoint of an older, smaller state is refused with the sizes and the fix.
    let state_file = dir.join("agent_state.json");
    let mut state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    state["normaliser"] = serde_json::json!({"mean": vec![0.0; 27], "std": vec![1.0; 27]});
    std::fs::write(&state_file, state.to_string()).unwrap();
    let err = Agent::load(&dir).err().unwrap().to_string();
    assert!(
        err.contains("agent_state.json") && err.contains("27-number state") && err.contains("train a new agent"),
        "{err}"
    );
    // A damaged checkpoint names the file.
    std::fs::write(dir.join("agent_state.json"), "{}").unwrap();
    let err = Agent::load(&dir).err().unwrap().to_string();
    assert!(err.contains("agent_state.json"), "{err}");
}
