//! The training loop: Brain-SAD against any [`Environment`], episode by episode, read top to
//! bottom. Every step: act (the online step), step the environment, store and maybe run the
//! offline update; observers see every step, update and episode as it happens. Evaluation
//! episodes run the same loop with the agent frozen and nothing stored.

use crate::agent::{Agent, StepTrace};
use crate::agent_offline::LossTrace;
use crate::env::{Ending, Environment, Observation, Transition};
use crate::error::{Error, Result};
use crate::profile::Phase;
use std::time::Instant;

/// One finished training episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeStats {
    pub episode: u32,
    pub seed: u64,
    pub steps: u32,
    pub ending: Ending,
    pub total_reward: f64,
    pub total_cost: f64,
    /// Steps on which the long-term policy acted.
    pub long_steps: u32,
    /// Share of the steps on which the short-term policy acted (None for scripted drivers).
    pub short_share: Option<f64>,
    pub mean_fear: f64,
    /// Sim time at the first and the last step, s.
    pub start_time: f64,
    pub end_time: f64,
}

/// Sees the run as it goes (metrics tables, traces, progress bars).
pub trait Observer {
    fn step(&mut self, _episode: u32, _step: u32, _obs: &Observation, _trace: &StepTrace, _t: &Transition) -> Result<()> {
        Ok(())
    }
    fn offline(&mut self, _loss: &LossTrace) -> Result<()> {
        Ok(())
    }
    fn episode(&mut self, _stats: &EpisodeStats) -> Result<()> {
        Ok(())
    }
}

/// An observer that sees nothing.
pub struct Quiet;
impl Observer for Quiet {}

/// Trains `agent` for `episodes` episodes; episode e is reset with seed `seed + e`.
pub fn train(agent: &mut Agent, env: &mut dyn Environment, episodes: u32, seed: u64, observer: &mut dyn Observer) -> Result<Vec<EpisodeStats>> {
    run_episodes(agent, env, episodes, seed, observer, true)
}

/// Evaluates the frozen agent for `episodes` episodes from seed `seed`: the mean action of the
/// long-term policy, the short-term policy without noise, the gate as trained; nothing is
/// stored and nothing learns. The agent stays frozen afterwards.
pub fn evaluate(agent: &mut Agent, env: &mut dyn Environment, episodes: u32, seed: u64, observer: &mut dyn Observer) -> Result<Vec<EpisodeStats>> {
    agent.freeze();
    run_episodes(agent, env, episodes, seed, observer, false)
}

/// The episode loop shared by training and evaluation; `learn` = store and update.
fn run_episodes(agent: &mut Agent, env: &mut dyn Environment, episodes: u32, seed: u64, observer: &mut dyn Observer, learn: bool) -> Result<Vec<EpisodeStats>> {
    let max_brake = env.max_brake();
    let mut all = Vec::with_capacity(episodes as usize);
    for e in 0..episodes {
        // --- episode start: new scene, signals back to 0.5 ---
        let ep_seed = seed + e as u64;
        let t0 = Instant::now();
        let mut obs = env.reset(ep_seed)?;
        agent.profile.lap(Phase::Reset, t0);
        agent.start_episode();
        let (mut total_reward, mut total_cost, mut fear_sum) = (0.0, 0.0, 0.0);
        let (mut steps, mut long_steps) = (0u32, 0u32);
        let mut start_time = None;
        loop {
            // --- online step: imagination, gate, long- or short-term action (eq 2-15) ---
            let (action, trace) = agent.act(&obs, max_brake)?;
            // --- environment step ---
            let t0 = Instant::now();
            let t = env.step(action)?;
            agent.profile.lap(Phase::Environment, t0);
            steps += 1;
            long_steps += trace.long as u32;
            total_reward += t.reward;
            total_cost += t.cost;
            fear_sum += trace.fear;
            start_time.get_or_insert(t.info.time);
            observer.step(e, steps, &obs, &trace, &t)?;
            // --- store; offline update every `offline_every` steps (eq 16-20); not in evaluation ---
            let loss = if learn { agent.observe(&obs, &trace, &t, max_brake)? } else { None };
            if let Some(loss) = loss {
                if !loss.total.is_finite() {
                    return Err(Error::Model(format!("offline update {} gave a non-finite loss: {loss:?}", loss.update)));
                }
                observer.offline(&loss)?;
            }
            if let Some(ending) = t.ending {
                // --- episode end ---
                let stats = EpisodeStats {
                    episode: e,
                    seed: ep_seed,
                    steps,
                    ending,
                    total_reward,
                    total_cost,
                    long_steps,
                    short_share: Some(1.0 - long_steps as f64 / steps as f64),
                    mean_fear: fear_sum / steps as f64,
                    start_time: start_time.unwrap_or(0.0),
                    end_time: t.info.time,
                };
                observer.episode(&stats)?;
                all.push(stats);
                break;
            }
            obs = t.obs;
        }
    }
    Ok(all)
}
