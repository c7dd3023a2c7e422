//! Baseline checkpoints, laid out as the agent's (`checkpoint`): every network's variables in
//! `weights.safetensors`, the non-network state (config, counters, the random generator, the
//! normaliser) in `baseline_state.json` with the method's name, so loading one baseline's
//! checkpoint as the other says so. The replay and Adam's moments are not saved.

use std::collections::HashMap;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::agent::checkpoint::WEIGHTS_FILE;
use crate::agent::nets::Params;
use crate::error::{Error, Result};

pub const STATE_FILE: &str = "baseline_state.json";

/// Writes every variable of `params` (names are unique across them) to `dir/weights.safetensors`.
pub fn save_params(dir: &Path, params: &[&Params]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut tensors = HashMap::new();
    for p in params {
        for (name, v) in &p.named {
            tensors.insert(name.clone(), v.as_tensor().clone());
        }
    }
    let path = dir.join(WEIGHTS_FILE);
    candle_core::safetensors::save(&tensors, &path).map_err(|e| Error::checkpoint(&path, e.to_string()))
}

/// Sets every variable of `params` from `dir/weights.safetensors`; a missing or misshapen
/// tensor names itself and the file.
pub fn load_params(dir: &Path, params: &[&Params]) -> Result<()> {
    let path = dir.join(WEIGHTS_FILE);
    let tensors = candle_core::safetensors::load(&path, &candle_core::Device::Cpu)
        .map_err(|e| Error::checkpoint(&path, e.to_string()))?;
    for p in params {
        for (name, v) in &p.named {
            let t = tensors.get(name).ok_or_else(|| {
                Error::checkpoint(&path, format!("no tensor '{name}' (a checkpoint of another method or config?)"))
            })?;
            v.set(t).map_err(|e| Error::checkpoint(&path, format!("'{name}': {e}")))?;
        }
    }
    Ok(())
}

#[derive(Serialize, serde::Deserialize)]
struct Tagged<T> {
    method: String,
    #[serde(flatten)]
    state: T,
}

/// Writes `dir/baseline_state.json`: `state` tagged with `method`.
pub fn write_state<T: Serialize>(dir: &Path, method: &str, state: T) -> Result<()> {
    let path = dir.join(STATE_FILE);
    let text = serde_json::to_string_pretty(&Tagged { method: method.to_string(), state }).expect("state serialises");
    std::fs::write(&path, text).map_err(|e| Error::io(&path, e))
}

/// Reads `dir/baseline_state.json`, refusing another method's.
pub fn read_state<T: DeserializeOwned>(dir: &Path, method: &str) -> Result<T> {
    let path = dir.join(STATE_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let bad = |e: String| Error::checkpoint(&path, format!("not a {method} checkpoint state: {e}"));
    // The method first, so another method's checkpoint says so rather than listing its keys.
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let found = json.get("method").and_then(|m| m.as_str()).ok_or_else(|| bad("no \"method\" key".into()))?;
    if found != method {
        return Err(Error::checkpoint(
            &path,
            format!("a '{found}' checkpoint, not '{method}': load it as that method"),
        ));
    }
    let tagged: Tagged<T> = serde_json::from_value(json).map_err(|e| bad(e.to_string()))?;
    Ok(tagged.state)
}
