//! FNI-RL (placeholder while written).
pub const METHOD: &str = "fni-rl";
