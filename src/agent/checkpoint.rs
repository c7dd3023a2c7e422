//! Agent checkpoints: every network's variables in one safetensors file, the non-network state
//! (lambda, eta, the normaliser, counters, the random generator) and the config as JSON.
//! Loading restores a run to continue from; the replay buffer and the optimisers' moment
//! estimates are not saved (the buffer refills, Adam restarts its moments).

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::agent::config::AgentConfig;
use crate::agent::nets::Normaliser;
use crate::agent::Agent;
use crate::env::observation::OBS_DIM;
use crate::error::{Error, Result};
use crate::rng::Rng;

pub const WEIGHTS_FILE: &str = "weights.safetensors";
pub const STATE_FILE: &str = "agent_state.json";

/// The non-network state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    pub config: AgentConfig,
    pub lambda: f64,
    pub eta: f64,
    pub normaliser: Normaliser,
    pub fitted_at: usize,
    pub steps: usize,
    pub updates: usize,
    pub episode: u32,
    pub rng: Rng,
}

impl Agent {
    /// Writes `dir/weights.safetensors` and `dir/agent_state.json`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let mut tensors = HashMap::new();
        for p in self.params() {
            for (name, v) in &p.named {
                tensors.insert(name.clone(), v.as_tensor().clone());
            }
        }
        let weights = dir.join(WEIGHTS_FILE);
        candle_core::safetensors::save(&tensors, &weights).map_err(|e| Error::checkpoint(&weights, e.to_string()))?;
        let state = AgentState {
            config: self.cfg.clone(),
            lambda: self.long.lambda,
            eta: self.long.eta,
            normaliser: self.world.normaliser.clone(),
            fitted_at: self.world.fitted_at,
            steps: self.steps,
            updates: self.updates,
            episode: self.episode,
            rng: self.rng.clone(),
        };
        let path = dir.join(STATE_FILE);
        let text = serde_json::to_string_pretty(&state).expect("state serialises");
        std::fs::write(&path, text).map_err(|e| Error::io(&path, e))
    }

    /// Rebuilds an agent from a checkpoint directory written by [`Agent::save`].
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(STATE_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let state: AgentState =
            serde_json::from_str(&text).map_err(|e| Error::checkpoint(&path, format!("not an agent state: {e}")))?;
        // The state's size changed (27 -> 29 numbers, docs/environment.md): an older agent's
        // networks cannot read today's observations, and candle would only say "shape mismatch".
        let dim = state.normaliser.mean.len();
        if dim != OBS_DIM {
            return Err(Error::checkpoint(
                &path,
                format!(
                    "written for a {dim}-number state; this brainsad's state has {OBS_DIM} numbers \
                     (docs/environment.md): train a new agent, or load this one with the binary that wrote it \
                     (the run's provenance.json names its commit)"
                ),
            ));
        }
        let mut agent = Agent::new(state.config.clone(), 0)?;
        let weights = dir.join(WEIGHTS_FILE);
        let tensors = candle_core::safetensors::load(&weights, &candle_core::Device::Cpu)
            .map_err(|e| Error::checkpoint(&weights, e.to_string()))?;
        for p in agent.params() {
            for (name, v) in &p.named {
                let t = tensors.get(name).ok_or_else(|| {
                    Error::checkpoint(&weights, format!("no tensor '{name}' (a checkpoint of another config?)"))
                })?;
                v.set(t).map_err(|e| Error::checkpoint(&weights, format!("'{name}': {e}")))?;
            }
        }
        agent.long.lambda = state.lambda;
        agent.long.eta = state.eta;
        agent.world.normaliser = state.normaliser;
        agent.world.fitted_at = state.fitted_at;
        agent.steps = state.steps;
        agent.updates = state.updates;
        agent.episode = state.episode;
        agent.rng = state.rng;
        agent.gate.refresh()?;
        Ok(agent)
    }
}
