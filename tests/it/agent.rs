//! The agent: learning on the toy environment, combo 8's braking bound, determinism per seed,
//! every network's loss falling on a fixed batch, and a short run against real SUMO.

use brainsad::agent::Agent;
use brainsad::agent_config::AgentConfig;
use brainsad::env::{Ending, Environment};
use brainsad::rng::Rng;
use brainsad::train::{train, Observer, Quiet};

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

fn success_rate(stats: &[brainsad::train::EpisodeStats]) -> f64 {
    stats.iter().filter(|s| s.ending == Ending::Success).count() as f64 / stats.len() as f64
}

#[test]
fn the_full_agent_learns_the_toy_task_better_than_random() {
    // Random policy over 60 episodes.
    let mut env = ToyEnv::new();
    let mut rng = Rng::new(9);
    let mut random_ok = 0;
    for e in 0..60 {
        env.reset(1000 + e).unwrap();
        loop {
            let t = env.step([rng.symmetric(), rng.symmetric()]).unwrap();
            if let Some(end) = t.ending {
                random_ok += (end == Ending::Success) as u32;
                break;
            }
        }
    }
    let random_sr = random_ok as f64 / 60.0;
    let mut agent = Agent::new(small(AgentConfig::default()), 3).unwrap();
    let stats = train(&mut agent, &mut env, 60, 1000, &mut Quiet).unwrap();
    let late = success_rate(&stats[40..]);
    assert!(late >= random_sr + 0.25, "agent {late:.2} vs random {random_sr:.2}");
    assert!(agent.updates > 100);
    assert!(random_sr < 0.1, "the toy task is not trivial: random {random_sr}");
}

struct BoundCheck {
    violations: usize,
    checked: usize,
}

impl Observer for BoundCheck {
    fn step(&mut self, _: u32, _: u32, obs: &brainsad::env::Observation, trace: &brainsad::agent::StepTrace, _: &brainsad::env::Transition) -> brainsad::Result<()> {
        assert!(!trace.long, "combo 8 never selects the long-term policy");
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
    for p in [&agent.model_params, &agent.actor_params, &agent.critic_params, &agent.short_params, &agent.gate_params] {
        for (_, v) in &p.named {
            out.push(v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap());
        }
    }
    out
}

struct Actions(Vec<[f32; 2]>);
impl Observer for Actions {
    fn step(&mut self, _: u32, _: u32, _: &brainsad::env::Observation, trace: &brainsad::agent::StepTrace, _: &brainsad::env::Transition) -> brainsad::Result<()> {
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
    cfg.ablation.gate = brainsad::agent_config::GateMode::Random; // both policies' rows
    let mut agent = Agent::new(cfg, 8).unwrap();
    train(&mut agent, &mut env, 6, 3000, &mut Quiet).unwrap();
    agent.cfg.ablation.gate = brainsad::agent_config::GateMode::Learned;
    agent.normaliser = brainsad::nets::Normaliser::fit(agent.buffer.states(), brainsad::observation::OBS_DIM);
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
    let s = batches.all.s[..brainsad::observation::OBS_DIM].to_vec();
    let cands = candle_core::Tensor::from_vec(vec![0.5f32, 0.2, -0.3, 0.4, 0.1, -0.6], (3, 2), &candle_core::Device::Cpu).unwrap();
    let w = [0.7, 0.2, 0.1];
    let l0 = agent.m_step(&s, &cands, &w, 0.0).unwrap();
    let mut l = l0;
    for _ in 0..50 {
        l = agent.m_step(&s, &cands, &w, 0.0).unwrap();
    }
    assert!(l < l0, "M-step: {l0} -> {l}");
}

#[test]
fn the_agent_drives_real_sumo() {
    let mut env = crate::common::env("B");
    let mut cfg = small(AgentConfig::default());
    cfg.warmup_steps = 32;
    let mut agent = Agent::new(cfg, 1).unwrap();
    let stats = train(&mut agent, &mut env, 2, 1, &mut Quiet).unwrap();
    assert_eq!(stats.len(), 2);
    assert!(stats.iter().all(|s| s.steps > 0 && s.mean_fear >= 0.0 && s.mean_fear <= 1.0));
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
    assert_eq!((agent.lambda, agent.eta, agent.steps, agent.updates), (loaded.lambda, loaded.eta, loaded.steps, loaded.updates));
    assert_eq!(agent.normaliser, loaded.normaliser);
    assert_eq!(agent.cfg, loaded.cfg);
    // Same state, same generator: the same imagination, Fear and gate on the next step.
    let obs = env.reset(99).unwrap();
    agent.start_episode();
    loaded.start_episode();
    let (_, t1) = agent.act(&obs, 6.0).unwrap();
    let (_, t2) = loaded.act(&obs, 6.0).unwrap();
    assert_eq!((t1.fear, t1.gate, t1.long), (t2.fear, t2.gate, t2.long));
    // A damaged checkpoint names the file.
    std::fs::write(dir.join("agent_state.json"), "{}").unwrap();
    let err = Agent::load(&dir).err().unwrap().to_string();
    assert!(err.contains("agent_state.json"), "{err}");
}
