//! The one episode loop: any [`Policy`] against any [`Environment`], episode by episode, read
//! top to bottom like cleanrl. Every step: act, step the environment, and when learning
//! remember the transition and run an offline update when the policy's [`UpdateSchedule`] is
//! due. [`Observer`]s see every step, update and episode as it happens (the run's tables and
//! recording, the rollout CSV in [`csv`], progress). Training, evaluation, scripted drivers,
//! `scene rollout` and `bench env` all run through [`run_episodes`].

pub mod csv;
pub(crate) mod policy;

use std::time::Instant;

pub use policy::{Decision, EgoLimits, Policy, UpdateSchedule};

use crate::agent::offline::LossTrace;
use crate::env::{Ending, Environment, Observation, Transition};
use crate::error::{Error, Result};
use crate::profile::{Phase, Profile};

/// One finished episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeStats {
    pub episode: u32,
    pub seed: u64,
    pub steps: u32,
    pub ending: Ending,
    pub total_reward: f64,
    pub total_cost: f64,
    /// Steps on which Brain-SAD's long-term policy acted (0 for other policies).
    pub long_steps: u32,
    /// Share of the steps on which Brain-SAD's short-term policy acted (None for others).
    pub short_share: Option<f64>,
    /// Mean Fear of Brain-SAD's prior action (NaN for other policies).
    pub mean_fear: f64,
    /// Sim time when the first action was applied (the first step's time minus one step) and
    /// at the last step, s: `end_time - start_time = steps * step length` (0.1 s times the
    /// spec's `action_repeat`; the last step may be cut short by the episode's end, and an
    /// episode ending within its first step counts that step whole).
    pub start_time: f64,
    pub end_time: f64,
}

/// Sees the episodes as they go (metrics tables, traces, the rollout CSV, progress bars).
pub trait Observer {
    /// `step` counts from 1 within the episode; `obs` is what `decision` was taken on.
    fn step(
        &mut self,
        _episode: u32,
        _step: u32,
        _obs: &Observation,
        _decision: &Decision,
        _t: &Transition,
    ) -> Result<()> {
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

/// Learning (training episodes) or not (evaluation, scripted drivers, benchmarks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Remember every transition; offline updates on the policy's schedule.
    Learn,
    /// Act only.
    Act,
}

/// Which episodes to run: `count` of them, episode e reset with seed `seed + e`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Episodes {
    pub count: u32,
    pub seed: u64,
    pub mode: Mode,
}

/// Runs `plan`'s episodes of `policy` in `env`. The loop's own phases (reset, environment
/// step) are timed into `profile`; the policy times its own.
pub fn run_episodes(
    policy: &mut dyn Policy,
    env: &mut dyn Environment,
    plan: Episodes,
    observer: &mut dyn Observer,
    profile: &mut Profile,
) -> Result<Vec<EpisodeStats>> {
    let limits = EgoLimits::of(env);
    let schedule = match plan.mode {
        Mode::Learn => policy.schedule(),
        Mode::Act => None,
    };
    let mut all = Vec::with_capacity(plan.count as usize);
    for e in 0..plan.count {
        // --- episode start: new scene, the policy's signals back to their start ---
        let seed = plan.seed + e as u64;
        let t0 = Instant::now();
        let mut obs = env.reset(seed)?;
        profile.lap(Phase::Reset, t0);
        policy.start_episode();
        let mut tally = Tally { step_length: env.step_length(), ..Tally::default() };
        loop {
            // --- act (Brain-SAD: imagination, gate, long- or short-term step, eq 2-15) ---
            let decision = policy.act(&obs, &limits)?;
            // --- environment step ---
            let t0 = Instant::now();
            let t = env.step(decision.action)?;
            profile.lap(Phase::Environment, t0);
            tally.add(&decision, &t);
            observer.step(e, tally.steps, &obs, &decision, &t)?;
            // --- learn: remember the transition; an offline update when one is due ---
            if plan.mode == Mode::Learn {
                let stored = policy.remember(&obs, &decision, &t, &limits)?;
                if schedule.is_some_and(|s| s.due(stored)) {
                    let loss = policy.update()?;
                    if !loss.total.is_finite() {
                        return Err(Error::Model(format!(
                            "offline update {} gave a non-finite loss: {loss:?}",
                            loss.update
                        )));
                    }
                    observer.offline(&loss)?;
                }
            }
            if let Some(ending) = t.ending {
                // --- episode end ---
                let stats = tally.finish(e, seed, ending, t.info.time);
                observer.episode(&stats)?;
                all.push(stats);
                break;
            }
            obs = t.obs;
        }
    }
    Ok(all)
}

/// An episode's running sums.
#[derive(Default)]
struct Tally {
    steps: u32,
    reward: f64,
    cost: f64,
    start_time: Option<f64>,
    /// The environment's step, s.
    step_length: f64,
    /// Brain-SAD's steps: (seen, long-term, Fear sum).
    brain_sad: Option<(u32, u32, f64)>,
}

impl Tally {
    fn add(&mut self, d: &Decision, t: &Transition) {
        self.steps += 1;
        self.reward += t.reward;
        self.cost += t.cost;
        self.start_time.get_or_insert(t.info.time - self.step_length);
        if let Some(tr) = &d.trace {
            let b = self.brain_sad.get_or_insert((0, 0, 0.0));
            b.0 += 1;
            b.1 += tr.is_long() as u32;
            b.2 += tr.fear;
        }
    }

    fn finish(self, episode: u32, seed: u64, ending: Ending, end_time: f64) -> EpisodeStats {
        let (long_steps, short_share, mean_fear) = match self.brain_sad {
            Some((n, long, fear)) => (long, Some(1.0 - long as f64 / n as f64), fear / n as f64),
            None => (0, None, f64::NAN),
        };
        EpisodeStats {
            episode,
            seed,
            steps: self.steps,
            ending,
            total_reward: self.reward,
            total_cost: self.cost,
            long_steps,
            short_share,
            mean_fear,
            start_time: self.start_time.unwrap_or(end_time - self.step_length),
            end_time,
        }
    }
}
