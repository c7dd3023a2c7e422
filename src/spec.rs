//! Experiment specs: the YAML schema (unknown keys rejected), the error messages (file, line,
//! key path, the nearest valid key), and the expansion into runs: scenes x methods x variants x
//! rounds, minus `matrix.exclude`, plus `matrix.include`, plus the runs of `include`d specs.
//! Every run carries its fully resolved agent config and seeds; its id is a content hash of
//! all of that.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::agent_config::AgentConfig;
use crate::error::{Error, Result};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Other specs whose runs this one includes (paths relative to this file).
    #[serde(default)]
    pub include: Vec<PathBuf>,
    /// Built-in scene names, scene .yaml paths, or custom scenarios.
    #[serde(default)]
    pub scenes: Vec<SceneRef>,
    /// `combo-01-full` ... `combo-10-no-fear-boundary` (or `combo-NN`): Brain-SAD with that
    /// ablation; `scripted-idm`, `scripted-cautious`: the scripted drivers (no training).
    #[serde(default)]
    pub methods: Vec<String>,
    /// Independent rounds (seeds). Default 1.
    #[serde(default = "one")]
    pub rounds: u32,
    /// Episodes per round. Default 150 (the paper).
    #[serde(default = "default_episodes")]
    pub episodes: u32,
    /// Step cap per episode; default: the scene's (600, stress 3000).
    #[serde(default)]
    pub max_steps: Option<u32>,
    /// Evaluation episodes after training: the frozen policy (mean action, no learning) on
    /// seeds disjoint from the training seeds, recorded in their own tables (`eval/`).
    /// Default 20; 0 = none.
    #[serde(default = "default_eval_episodes")]
    pub eval_episodes: u32,
    /// Base seed; round r uses seed + r.
    #[serde(default = "one_u64")]
    pub seed: u64,
    /// Overrides of any agent config field, applied after the method's ablation overlay.
    #[serde(default)]
    pub agent: serde_yaml::Mapping,
    #[serde(default)]
    pub matrix: Matrix,
    /// Output directory (relative to the current directory). Default results/<name>.
    #[serde(default)]
    pub output: Option<PathBuf>,
    /// Which episodes each run's Rerun recording holds.
    #[serde(default)]
    pub trace: crate::trace::TraceConfig,
}

fn one() -> u32 {
    1
}
fn one_u64() -> u64 {
    1
}
fn default_episodes() -> u32 {
    150
}
fn default_eval_episodes() -> u32 {
    20
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum SceneRef {
    Name(String),
    Custom(CustomScene),
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CustomScene {
    /// A user's .sumocfg (or .net.xml), relative to the spec file.
    pub sumocfg: PathBuf,
    /// The ego's id in its routes...
    #[serde(default)]
    pub ego: Option<String>,
    /// ... or a route to insert it on.
    #[serde(default)]
    pub ego_route: Option<Vec<String>>,
    #[serde(default)]
    pub ego_depart: f64,
}

impl SceneRef {
    /// The name runs and reports use.
    pub fn label(&self) -> String {
        match self {
            SceneRef::Name(n) => Path::new(n).file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| n.clone()),
            SceneRef::Custom(c) => c.sumocfg.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Matrix {
    /// Cells removed from the product (every given field must match).
    #[serde(default)]
    pub exclude: Vec<Cell>,
    /// Cells added to the product (scene and method required).
    #[serde(default)]
    pub include: Vec<Cell>,
    /// Named agent-override sets; each cell runs once per variant (default: one, "default").
    #[serde(default)]
    pub variants: Vec<Variant>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    #[serde(default)]
    pub scene: Option<String>,
    #[serde(default)]
    pub method: Option<String>,
    #[serde(default)]
    pub variant: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub agent: serde_yaml::Mapping,
}

/// What drives a run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    BrainSad { combo: String },
    Scripted { policy: String },
}

impl Method {
    pub fn label(&self) -> String {
        match self {
            Method::BrainSad { combo } => combo.clone(),
            Method::Scripted { policy } => format!("scripted-{policy}"),
        }
    }
}

/// One fully resolved run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunSpec {
    pub spec: String,
    pub scene: SceneRef,
    /// Scene paths resolved against the spec's directory.
    pub scene_arg: String,
    pub method: Method,
    pub variant: String,
    pub round: u32,
    pub seed: u64,
    pub episodes: u32,
    pub eval_episodes: u32,
    pub max_steps: Option<u32>,
    pub agent: AgentConfig,
    pub trace: crate::trace::TraceConfig,
}

/// The ablation overlays of ablations/, embedded.
pub const COMBO_OVERLAYS: &[(&str, &str)] = &[
    ("combo-01-full", include_str!("../ablations/combo-01-full.yaml")),
    ("combo-02-fear-deviation-only", include_str!("../ablations/combo-02-fear-deviation-only.yaml")),
    ("combo-03-fear-collision-only", include_str!("../ablations/combo-03-fear-collision-only.yaml")),
    ("combo-04-no-imagination", include_str!("../ablations/combo-04-no-imagination.yaml")),
    ("combo-05-long-only", include_str!("../ablations/combo-05-long-only.yaml")),
    ("combo-06-long-no-fear-cost", include_str!("../ablations/combo-06-long-no-fear-cost.yaml")),
    ("combo-07-long-no-trust-region", include_str!("../ablations/combo-07-long-no-trust-region.yaml")),
    ("combo-08-short-only", include_str!("../ablations/combo-08-short-only.yaml")),
    ("combo-09-short-no-brake-bound", include_str!("../ablations/combo-09-short-no-brake-bound.yaml")),
    ("combo-10-no-fear-boundary", include_str!("../ablations/combo-10-no-fear-boundary.yaml")),
];
pub const SCRIPTED: &[&str] = &["scripted-idm", "scripted-cautious"];

/// Levenshtein distance, for "did you mean".
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            cur.push((prev[j] + (ca != *cb) as usize).min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The candidate nearest to `word`, if it is near enough to be a typo.
pub fn nearest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|c| (distance(word, c), c))
        .filter(|(d, c)| *d <= (c.len().max(word.len()) / 2).max(2))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// serde_yaml's error with a "did you mean" for unknown fields and variants.
pub fn explain_yaml_error(file: &Path, e: &serde_yaml::Error) -> Error {
    let msg = e.to_string();
    let at = e.location().map(|l| format!("line {}, column {}: ", l.line(), l.column())).unwrap_or_default();
    let ticks: Vec<&str> = msg.split('`').skip(1).step_by(2).collect();
    let hint = if (msg.contains("unknown field") || msg.contains("unknown variant")) && ticks.len() > 1 {
        nearest(ticks[0], ticks[1..].iter().copied()).map(|n| format!(" (did you mean `{n}`?)")).unwrap_or_default()
    } else {
        String::new()
    };
    let msg = msg.split(" at line ").next().unwrap_or(&msg).to_string();
    Error::scene(file, format!("{at}{msg}{hint}"))
}

/// The agent config of a combo with the spec's and the variant's overrides.
fn resolve_agent(file: &Path, combo: &str, overrides: &[(&str, &serde_yaml::Mapping)]) -> Result<AgentConfig> {
    let overlay = COMBO_OVERLAYS.iter().find(|(n, _)| *n == combo).map(|(_, t)| *t).unwrap_or("{}");
    let mut value = serde_yaml::to_value(AgentConfig::default()).expect("config serialises");
    let overlay: serde_yaml::Value = serde_yaml::from_str(overlay).expect("overlays are valid YAML");
    merge(&mut value, &overlay);
    for (_, m) in overrides {
        merge(&mut value, &serde_yaml::Value::Mapping((*m).clone()));
    }
    serde_yaml::from_value(value).map_err(|e| {
        let keys: Vec<String> = overrides.iter().map(|(k, _)| k.to_string()).collect();
        let inner = explain_yaml_error(file, &e).to_string();
        let inner = inner.split_once(": ").map(|(_, m)| m.to_string()).unwrap_or(inner);
        Error::scene(file, format!("{}: {inner}", keys.join(" / ")))
    })
}

fn merge(base: &mut serde_yaml::Value, over: &serde_yaml::Value) {
    match (base, over) {
        (serde_yaml::Value::Mapping(b), serde_yaml::Value::Mapping(o)) => {
            for (k, v) in o {
                match b.get_mut(k) {
                    Some(slot) if slot.is_mapping() && v.is_mapping() => merge(slot, v),
                    _ => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, o) => *b = o.clone(),
    }
}

/// A method name to a method: `combo-08`, `combo-08-short-only`, `scripted-idm`.
pub fn parse_method(name: &str) -> Option<Method> {
    if let Some(p) = name.strip_prefix("scripted-") {
        return matches!(p, "idm" | "cautious").then(|| Method::Scripted { policy: p.to_string() });
    }
    COMBO_OVERLAYS
        .iter()
        .find(|(n, _)| *n == name || n.starts_with(&format!("{name}-")))
        .map(|(n, _)| Method::BrainSad { combo: n.to_string() })
}

/// Reads, checks and expands a spec file.
pub fn load(path: &Path) -> Result<(Spec, Vec<RunSpec>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let spec: Spec = serde_yaml::from_str(&text).map_err(|e| explain_yaml_error(path, &e))?;
    let runs = expand(&spec, path)?;
    Ok((spec, runs))
}

fn expand(spec: &Spec, path: &Path) -> Result<Vec<RunSpec>> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let bad = |key: String, msg: String| Err(Error::scene(path, format!("{key}: {msg}")));
    let mut runs = Vec::new();
    for (i, inc) in spec.include.iter().enumerate() {
        let p = dir.join(inc);
        if !p.is_file() {
            return bad(format!("include[{i}]"), format!("no spec file {}", p.display()));
        }
        runs.extend(load(&p)?.1);
    }
    if spec.rounds == 0 || spec.episodes == 0 {
        return bad("rounds / episodes".into(), "must be at least 1".into());
    }
    let builtin: Vec<&str> = crate::scene::BUILTIN.iter().map(|(n, _)| *n).collect();
    let mut scenes = Vec::new();
    for (i, s) in spec.scenes.iter().enumerate() {
        let arg = match s {
            SceneRef::Name(n) if n.ends_with(".yaml") || n.ends_with(".yml") => {
                let p = dir.join(n);
                if !p.is_file() {
                    return bad(format!("scenes[{i}]"), format!("no scene file {}", p.display()));
                }
                p.display().to_string()
            }
            SceneRef::Name(n) => match builtin.iter().find(|b| b.eq_ignore_ascii_case(n)) {
                Some(b) => b.to_string(),
                None => {
                    let hint = nearest(n, builtin.iter().copied()).map(|b| format!(" (did you mean `{b}`?)")).unwrap_or_default();
                    return bad(format!("scenes[{i}]"), format!("unknown scene `{n}`; built-in scenes are {builtin:?}{hint}"));
                }
            },
            SceneRef::Custom(c) => {
                let p = dir.join(&c.sumocfg);
                if !p.is_file() {
                    return bad(format!("scenes[{i}].sumocfg"), format!("no file {}", p.display()));
                }
                if c.ego.is_none() && c.ego_route.is_none() {
                    return bad(format!("scenes[{i}]"), "a custom scenario needs `ego` (a vehicle id) or `ego_route`".into());
                }
                p.display().to_string()
            }
        };
        scenes.push((s.clone(), arg));
    }
    let all_methods: Vec<&str> = COMBO_OVERLAYS.iter().map(|(n, _)| *n).chain(SCRIPTED.iter().copied()).collect();
    let mut methods = Vec::new();
    for (i, m) in spec.methods.iter().enumerate() {
        match parse_method(m) {
            Some(x) => methods.push(x),
            None => {
                let hint = nearest(m, all_methods.iter().copied()).map(|b| format!(" (did you mean `{b}`?)")).unwrap_or_default();
                return bad(format!("methods[{i}]"), format!("unknown method `{m}`{hint}; one of {all_methods:?}"));
            }
        }
    }
    let default_variant = Variant { name: "default".into(), agent: serde_yaml::Mapping::new() };
    let variants: Vec<&Variant> =
        if spec.matrix.variants.is_empty() { vec![&default_variant] } else { spec.matrix.variants.iter().collect() };
    let matches = |c: &Cell, scene: &str, method: &Method, variant: &str| {
        c.scene.as_deref().is_none_or(|s| s.eq_ignore_ascii_case(scene))
            && c.method.as_deref().is_none_or(|m| parse_method(m).as_ref() == Some(method))
            && c.variant.as_deref().is_none_or(|v| v == variant)
    };
    let mut cells: Vec<((SceneRef, String), Method, &Variant)> = Vec::new();
    for sc in &scenes {
        for m in &methods {
            for v in &variants {
                if !spec.matrix.exclude.iter().any(|c| matches(c, &sc.0.label(), m, &v.name)) {
                    cells.push((sc.clone(), m.clone(), v));
                }
            }
        }
    }
    for (i, c) in spec.matrix.include.iter().enumerate() {
        let (Some(s), Some(m)) = (&c.scene, &c.method) else {
            return bad(format!("matrix.include[{i}]"), "needs both `scene` and `method`".into());
        };
        let Some(sc) = scenes.iter().find(|(r, _)| r.label().eq_ignore_ascii_case(s)).cloned().or_else(|| {
            builtin.iter().find(|b| b.eq_ignore_ascii_case(s)).map(|b| (SceneRef::Name(b.to_string()), b.to_string()))
        }) else {
            return bad(format!("matrix.include[{i}].scene"), format!("unknown scene `{s}`"));
        };
        let Some(method) = parse_method(m) else {
            return bad(format!("matrix.include[{i}].method"), format!("unknown method `{m}`"));
        };
        let v = match &c.variant {
            Some(name) => match variants.iter().find(|v| &v.name == name) {
                Some(v) => *v,
                None => return bad(format!("matrix.include[{i}].variant"), format!("no variant `{name}` in matrix.variants")),
            },
            None => variants[0],
        };
        cells.push((sc, method, v));
    }
    for ((scene, arg), method, variant) in cells {
        let combo = match &method {
            Method::BrainSad { combo } => combo.clone(),
            Method::Scripted { .. } => "combo-01-full".into(),
        };
        let agent = resolve_agent(path, &combo, &[("agent", &spec.agent), (&format!("matrix.variants[{}].agent", variant.name), &variant.agent)])?;
        for round in 0..spec.rounds {
            runs.push(RunSpec {
                spec: spec.name.clone(),
                scene: scene.clone(),
                scene_arg: arg.clone(),
                method: method.clone(),
                variant: variant.name.clone(),
                round,
                seed: spec.seed + round as u64,
                episodes: spec.episodes,
                eval_episodes: spec.eval_episodes,
                max_steps: spec.max_steps,
                agent: agent.clone(),
                trace: spec.trace.clone(),
            });
        }
    }
    Ok(runs)
}

impl RunSpec {
    /// Content hash of everything that decides the run's results (the scene's definition
    /// included), 12 hex digits.
    pub fn id(&self) -> String {
        let mut h = Sha256::new();
        let mut me = self.clone();
        me.spec = String::new(); // the same run in two specs is the same run
        h.update(serde_yaml::to_string(&me).expect("run serialises").as_bytes());
        let scene_text = match &self.scene {
            SceneRef::Name(n) => crate::scene::BUILTIN.iter().find(|(b, _)| b == n).map(|(_, t)| t.to_string()).unwrap_or_else(|| std::fs::read_to_string(&self.scene_arg).unwrap_or_default()),
            SceneRef::Custom(_) => std::fs::read_to_string(&self.scene_arg).unwrap_or_default(),
        };
        h.update(scene_text.as_bytes());
        h.finalize().iter().take(6).map(|b| format!("{b:02x}")).collect()
    }
    /// `<scene>-<method>[-<variant>]-r<round>`
    pub fn slug(&self) -> String {
        let v = if self.variant == "default" { String::new() } else { format!("-{}", self.variant) };
        format!("{}-{}{v}-r{}", self.scene.label(), self.method.label(), self.round)
    }
    pub fn dir_name(&self) -> String {
        format!("{}-{}", self.slug(), self.id())
    }
}

/// Where a spec's results go.
pub fn output_dir(spec: &Spec) -> PathBuf {
    spec.output.clone().unwrap_or_else(|| PathBuf::from("results").join(&spec.name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_equal_the_code_presets() {
        for (i, (name, _)) in COMBO_OVERLAYS.iter().enumerate() {
            let from_file = resolve_agent(Path::new("x"), name, &[]).unwrap();
            assert_eq!(from_file, AgentConfig::combo(i + 1).unwrap(), "{name}");
            assert_eq!(*name, crate::agent_config::COMBOS[i]);
        }
    }

    #[test]
    fn nearest_key_suggestions() {
        assert_eq!(nearest("scenez", ["name", "scenes", "methods"]), Some("scenes"));
        assert_eq!(nearest("zzzzzzzz", ["name", "scenes"]), None);
        assert_eq!(parse_method("combo-08"), Some(Method::BrainSad { combo: "combo-08-short-only".into() }));
        assert_eq!(parse_method("scripted-idm"), Some(Method::Scripted { policy: "idm".into() }));
        assert_eq!(parse_method("combo-11"), None);
    }
}
