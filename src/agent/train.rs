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
    a: &mut Agent,
    env: &mut dyn Environment,
    episodes: u32,
    seed: u64,
    o: &mut dyn Observer,
) -> Result<Vec<EpisodeStats>> {
    round(a, env, Episodes { count: episodes, seed, mode: Mode::Learn }, o)
}

/// Evaluates the frozen agent for `episodes` episodes from seed `seed`: the mean action of the
/// long-term policy, the short-term policy without noise, the gate as trained; nothing is
/// stored and nothing learns. The agent stays frozen afterwards.
pub fn evaluate(
    a: &mut Agent,
    env: &mut dyn Environment,
    episodes: u32,
    seed: u64,
    o: &mut dyn Observer,
) -> Result<Vec<EpisodeStats>> {
    a.freeze();
    round(a, env, Episodes { count: episodes, seed, mode: Mode::Act }, o)
}

/// One round of episodes, the loop's phases merged into the agent's profile.
fn round(
    agent: &mut Agent,
    env: &mut dyn Environment,
    plan: Episodes,
    observer: &mut dyn Observer,
) -> Result<Vec<EpisodeStats>> {
    let mut profile = Profile::new();
    let out = run_episodes(agent, env, plan, observer, &mut profile);
    agent.profile.merge(&profile);
    out
}
