//! Brain-SAD's training and evaluation rounds: the one episode loop
//! ([`crate::episode::run_episodes`]) with the agent learning, then frozen. The loop's own
//! phases (reset, environment step) join the agent's profile.

use crate::agent::Agent;
use crate::env::Environment;
use crate::episode::{run_episodes, EpisodeStats, Episodes, Mode, Observer};
use crate::error::Result;
use crate::profile::Profile;

/// Trains `agent` for `episodes` episodes; episode e is reset with seed `seed + e`.
pub fn train(
    agent: &mut Agent,
    env: &mut dyn Environment,
    episodes: u32,
    seed: u64,
    observer: &mut dyn Observer,
) -> Result<Vec<EpisodeStats>> {
    with_profile(agent, |agent, profile| {
        run_episodes(agent, env, Episodes { count: episodes, seed, mode: Mode::Learn }, observer, profile)
    })
}

/// Evaluates the frozen agent for `episodes` episodes from seed `seed`: the mean action of the
/// long-term policy, the short-term policy without noise, the gate as trained; nothing is
/// stored and nothing learns. The agent stays frozen afterwards.
pub fn evaluate(
    agent: &mut Agent,
    env: &mut dyn Environment,
    episodes: u32,
    seed: u64,
    observer: &mut dyn Observer,
) -> Result<Vec<EpisodeStats>> {
    agent.freeze();
    with_profile(agent, |agent, profile| {
        run_episodes(agent, env, Episodes { count: episodes, seed, mode: Mode::Act }, observer, profile)
    })
}

fn with_profile<T>(agent: &mut Agent, f: impl FnOnce(&mut Agent, &mut Profile) -> Result<T>) -> Result<T> {
    let mut profile = Profile::new();
    let out = f(agent, &mut profile);
    agent.profile.merge(&profile);
    out
}
