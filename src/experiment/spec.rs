//! Experiment specs: the YAML schema (unknown keys rejected), the error messages (file, line,
//! key path, the nearest valid key), and the expansion into runs: scenes x methods x variants x
//! rounds, minus `matrix.exclude`, plus `matrix.include`, plus the runs of `include`d specs.
//! Every run carries its fully resolved agent config and seeds; its id is a content hash of
//! all of that. Spec errors (`Error::Spec`, exit code 2) name the file, the line or key path
//! and what is expected; the checks beyond the schema live in `spec_check`, the include chain
//! (cycles, depth) here.

/// The variant of a spec without `matrix.variants`: no agent overrides, and no suffix in run
/// names, labels or reports.
pub const DEFAULT_VARIANT: &str = "default";

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::agent::config::{merge_yaml, AgentConfig, COMBOS};
use crate::env::scripted::Scripted;
use crate::error::{Error, Result};
use crate::experiment::spec_check;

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
    /// ablation; `scripted-idm`, `scripted-cautious`, `scripted-full-throttle`: the scripted
    /// drivers (no training);
    /// `sac-lag`, `fni-rl`: the learning baselines (docs/baselines.md).
    #[serde(default)]
    pub methods: Vec<String>,
    /// Independent rounds (seeds). Default 1.
    #[serde(default = "one")]
    pub rounds: u32,
    /// Episodes per round. Default 150 (the paper).
    #[serde(default = "default_episodes")]
    pub episodes: u32,
    /// Step cap per episode; default: the scene's (600, stress 3000). In 0.1 s simulation
    /// steps, whatever `action_repeat`.
    #[serde(default)]
    pub max_steps: Option<u32>,
    /// Simulation steps of 0.1 s each action is held for: every policy then decides every
    /// `action_repeat` x 0.1 s, and one step's reward and cost are the sums over them (the
    /// agent's gamma is per decision). Default 1 (the paper's 0.1 s steps).
    #[serde(default = "one")]
    pub action_repeat: u32,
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
    /// SAC-Lag's hyper-parameters for the `sac-lag` runs (`baseline_spec`; defaults for the rest).
    #[serde(default, rename = "sac-lag", skip_serializing_if = "serde_yaml::Mapping::is_empty")]
    pub sac_lag: serde_yaml::Mapping,
    /// FNI-RL's hyper-parameters for the `fni-rl` runs.
    #[serde(default, rename = "fni-rl", skip_serializing_if = "serde_yaml::Mapping::is_empty")]
    pub fni_rl: serde_yaml::Mapping,
    #[serde(default)]
    pub matrix: Matrix,
    /// Output directory (relative to the current directory). Default results/<name>.
    #[serde(default)]
    pub output: Option<PathBuf>,
    /// Which episodes each run's Rerun recording holds.
    #[serde(default)]
    pub trace: crate::experiment::trace::TraceConfig,
}

fn is_one(v: &u32) -> bool {
    *v == 1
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
            SceneRef::Name(n) => {
                Path::new(n).file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| n.clone())
            }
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

/// What drives a run: Brain-SAD with an ablation combo, a scripted driver, or a learning
/// baseline (`crate::baselines`: SAC-Lagrangian, FNI-RL, each configured by the spec's
/// `sac-lag` / `fni-rl` block).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    BrainSad { combo: String },
    Scripted { policy: String },
    SacLag,
    FniRl,
}

impl Method {
    pub fn label(&self) -> String {
        match self {
            Method::BrainSad { combo } => combo.clone(),
            Method::Scripted { policy } => format!("scripted-{policy}"),
            Method::SacLag => crate::baselines::sac_lag::METHOD.into(),
            Method::FniRl => crate::baselines::fni_rl::METHOD.into(),
        }
    }
}

/// Every method name a spec may list.
fn method_names() -> Vec<&'static str> {
    COMBOS.iter().map(|(n, _)| *n).chain(Scripted::METHODS).chain(crate::baselines::method_names()).collect()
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
    /// The spec's `action_repeat` (absent from the config and id at 1, so runs of the 0.1 s
    /// steps keep their ids).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub action_repeat: u32,
    pub agent: AgentConfig,
    pub trace: crate::experiment::trace::TraceConfig,
    /// The baseline's config, on its own method's runs only (absent from other runs' config
    /// and id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sac_lag: Option<crate::baselines::config::SacLagConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fni_rl: Option<crate::baselines::config::FniRlConfig>,
}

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

/// The agent config of a combo with the spec's and the variant's overrides (`(key path of the
/// block, block)`, applied in order). Each block is checked on its own first, so an unknown
/// key or a bad value is reported with the block's key path; then the merged config's values
/// are checked against their ranges (`spec_check::out_of_range`). `text` is the spec's text,
/// for the line of the key.
fn resolve_agent(
    file: &Path,
    text: &str,
    combo: &str,
    overrides: &[(&str, &serde_yaml::Mapping)],
) -> Result<AgentConfig> {
    let at = |key: &str| spec_check::line_of_key(text, key).map(|l| format!("line {l}: ")).unwrap_or_default();
    for (block, m) in overrides {
        if let Err(e) = serde_yaml::from_value::<AgentConfig>(serde_yaml::Value::Mapping((*m).clone())) {
            let inner = explain_yaml_error(file, &e).to_string();
            let inner = inner.split_once(": ").map(|(_, m)| m.to_string()).unwrap_or(inner);
            // serde names the offending key in backticks (unknown field) or as a path prefix.
            // serde names an unknown key in backticks; for a bad value, the key is the one
            // that fails on its own.
            let key =
                inner.split('`').nth(1).filter(|_| inner.starts_with("unknown")).map(str::to_string).or_else(|| {
                    m.iter().find_map(|(k, v)| {
                        let single = serde_yaml::Mapping::from_iter([(k.clone(), v.clone())]);
                        serde_yaml::from_value::<AgentConfig>(serde_yaml::Value::Mapping(single))
                            .is_err()
                            .then(|| k.as_str().map(str::to_string))
                            .flatten()
                    })
                });
            let inner = match inner.split_once(", expected one of") {
                Some((head, rest)) if rest.contains("(did you mean") => {
                    format!("{head}{}", &rest[rest.find(" (did you mean").unwrap_or(rest.len())..])
                }
                _ => inner,
            };
            return Err(match key {
                Some(k) => Error::spec(file, format!("{}{}: {inner}", at(&k), spec_check::key_path(block, m, &k))),
                None => Error::spec(file, format!("{block}: {inner}")),
            });
        }
    }
    let overlay = COMBOS.iter().find(|(n, _)| *n == combo).map(|(_, t)| *t).unwrap_or("{}");
    let mut value = serde_yaml::to_value(AgentConfig::default()).expect("config serialises");
    let overlay: serde_yaml::Value = serde_yaml::from_str(overlay).expect("overlays are valid YAML");
    merge_yaml(&mut value, &overlay);
    for (_, m) in overrides {
        merge_yaml(&mut value, &serde_yaml::Value::Mapping((*m).clone()));
    }
    let config: AgentConfig = serde_yaml::from_value(value).map_err(|e| {
        let keys: Vec<String> = overrides.iter().map(|(k, _)| k.to_string()).collect();
        Error::spec(file, format!("{}: {e}", keys.join(" / ")))
    })?;
    if let Some((field, shown, expected)) = spec_check::out_of_range(&config) {
        let path = match overrides.iter().rev().find(|(_, m)| m.contains_key(field.as_str())) {
            Some((block, m)) => spec_check::key_path(block, m, &field),
            None => format!("agent.{field} (from {combo})"),
        };
        return Err(Error::spec(file, format!("{}{path}: {shown} is out of range; expected {expected}", at(&field))));
    }
    Ok(config)
}

/// A method name to a method: `combo-08`, `combo-08-short-only`, `scripted-idm`, `sac-lag`.
pub fn parse_method(name: &str) -> Option<Method> {
    match name {
        crate::baselines::sac_lag::METHOD => return Some(Method::SacLag),
        crate::baselines::fni_rl::METHOD => return Some(Method::FniRl),
        _ => {}
    }
    if Scripted::METHODS.contains(&name) {
        return name.strip_prefix("scripted-").map(|p| Method::Scripted { policy: p.to_string() });
    }
    COMBOS
        .iter()
        .find(|(n, _)| *n == name || n.starts_with(&format!("{name}-")))
        .map(|(n, _)| Method::BrainSad { combo: n.to_string() })
}

/// Reads, checks and expands a spec file.
pub fn load(path: &Path) -> Result<(Spec, Vec<RunSpec>)> {
    load_nested(path, &mut Vec::new())
}

/// Turns the shared YAML explanation (a scene error) into a spec error.
fn as_spec_error(e: Error) -> Error {
    match e {
        Error::Scene { file, message } => Error::Spec { file, message },
        other => other,
    }
}

/// A spec file's text, refused beyond `spec_check::MAX_SPEC_BYTES`.
fn read_spec(path: &Path) -> Result<String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut bytes = Vec::new();
    file.take(spec_check::MAX_SPEC_BYTES + 1).read_to_end(&mut bytes).map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > spec_check::MAX_SPEC_BYTES {
        return Err(Error::spec(
            path,
            format!("larger than {} bytes (1 MiB), the bound on spec files: a spec lists scenes, methods and overrides; is this the right file?", spec_check::MAX_SPEC_BYTES),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        Error::spec(path, format!("not UTF-8 text (byte {}): a spec is a YAML text file", e.utf8_error().valid_up_to()))
    })
}

/// [`load`] inside a chain of includes (the files including this one, outermost first).
fn load_nested(path: &Path, chain: &mut Vec<PathBuf>) -> Result<(Spec, Vec<RunSpec>)> {
    let text = read_spec(path)?;
    let spec: Spec = serde_yaml::from_str(&text).map_err(|e| as_spec_error(explain_yaml_error(path, &e)))?;
    check(&spec, &text, path)?;
    chain.push(path.canonicalize().unwrap_or_else(|_| path.to_path_buf()));
    let runs = expand(&spec, path, &text, chain);
    chain.pop();
    let runs = runs?;
    if runs.is_empty() && chain.is_empty() {
        return Err(Error::spec(
            path,
            "expands into no runs (matrix.exclude removes every cell): give `scenes` and `methods`, or `include` specs that have runs",
        ));
    }
    Ok((spec, runs))
}

/// The checks that need no expansion: names, the agent blocks, and scenes with methods.
fn check(spec: &Spec, text: &str, path: &Path) -> Result<()> {
    let at = |key: &str| spec_check::line_of_key(text, key).map(|l| format!("line {l}: ")).unwrap_or_default();
    spec_check::check_name(&spec.name).map_err(|m| Error::spec(path, format!("{}name: {m}", at("name"))))?;
    for (i, v) in spec.matrix.variants.iter().enumerate() {
        spec_check::check_name(&v.name).map_err(|m| Error::spec(path, format!("matrix.variants[{i}].name: {m}")))?;
        if spec.matrix.variants[..i].iter().any(|w| w.name == v.name) {
            return Err(Error::spec(
                path,
                format!("matrix.variants[{i}].name: `{}` is listed twice; variant names must differ", v.name),
            ));
        }
    }
    // The agent blocks, checked even when no method would use them.
    let default_variant = Variant { name: DEFAULT_VARIANT.into(), agent: serde_yaml::Mapping::new() };
    let variants: Vec<(usize, &Variant)> = if spec.matrix.variants.is_empty() {
        vec![(0, &default_variant)]
    } else {
        spec.matrix.variants.iter().enumerate().collect()
    };
    for (i, v) in variants {
        resolve_agent(
            path,
            text,
            "combo-01-full",
            &[("agent", &spec.agent), (&format!("matrix.variants[{i}].agent"), &v.agent)],
        )?;
    }
    // The baselines' blocks, also checked when no method uses them.
    crate::experiment::baseline_spec::sac_lag(path, text, &spec.sac_lag)?;
    crate::experiment::baseline_spec::fni_rl(path, text, &spec.fni_rl)?;
    let all_methods = method_names();
    let builtin: Vec<&str> = crate::scene::BUILTIN.iter().map(|(n, _)| *n).collect();
    let missing = |key: &str, expected: String| {
        let state = if text.lines().any(|l| l.starts_with(&format!("{key}:"))) { "is empty" } else { "is missing" };
        Err(Error::spec(path, format!("{}{key}: {state}; expected {expected}", at(key))))
    };
    match (spec.scenes.is_empty(), spec.methods.is_empty()) {
        (true, true) if spec.include.is_empty() && spec.matrix.include.is_empty() => {
            missing("scenes", format!("a list of scenes (built-in {builtin:?}, scene .yaml files or custom scenarios) and `methods`, or `include` other specs"))
        }
        (true, false) => missing("scenes", format!("at least one scene for the {} method(s): built-in {builtin:?}, a scene .yaml, or a custom scenario", spec.methods.len())),
        (false, true) => missing("methods", format!("at least one method for the {} scene(s), of {all_methods:?}", spec.scenes.len())),
        _ => Ok(()),
    }
}

fn expand(spec: &Spec, path: &Path, text: &str, chain: &mut Vec<PathBuf>) -> Result<Vec<RunSpec>> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let bad = |key: String, msg: String| Err(Error::spec(path, format!("{key}: {msg}")));
    let mut runs = Vec::new();
    for (i, inc) in spec.include.iter().enumerate() {
        let p = dir.join(inc);
        if !p.is_file() {
            return bad(format!("include[{i}]"), format!("no spec file {}", p.display()));
        }
        let canon = p.canonicalize().unwrap_or_else(|_| p.clone());
        if let Some(start) = chain.iter().position(|c| *c == canon) {
            let names: Vec<String> =
                chain[start..].iter().chain(std::iter::once(&canon)).map(|c| c.display().to_string()).collect();
            return bad(
                format!("include[{i}]"),
                format!("include cycle: {}; remove one of these includes", names.join(" -> ")),
            );
        }
        if chain.len() >= spec_check::MAX_INCLUDE_DEPTH {
            return bad(
                format!("include[{i}]"),
                format!("includes nested deeper than {}: flatten the chain", spec_check::MAX_INCLUDE_DEPTH),
            );
        }
        runs.extend(load_nested(&p, chain)?.1);
    }
    if spec.rounds == 0 {
        return bad("rounds".into(), "0; expected at least 1 (independent rounds, one seed each)".into());
    }
    if spec.episodes == 0 {
        return bad("episodes".into(), "0; expected at least 1 training episode per round".into());
    }
    if spec.action_repeat == 0 {
        return bad(
            "action_repeat".into(),
            "0; expected at least 1 (simulation steps of 0.1 s per action; 1 = the paper)".into(),
        );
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
                    let hint = nearest(n, builtin.iter().copied())
                        .map(|b| format!(" (did you mean `{b}`?)"))
                        .unwrap_or_default();
                    return bad(
                        format!("scenes[{i}]"),
                        format!("unknown scene `{n}`; built-in scenes are {builtin:?}{hint}"),
                    );
                }
            },
            SceneRef::Custom(c) => {
                let p = dir.join(&c.sumocfg);
                if !p.is_file() {
                    return bad(format!("scenes[{i}].sumocfg"), format!("no file {}", p.display()));
                }
                if c.ego.is_none() && c.ego_route.is_none() {
                    return bad(
                        format!("scenes[{i}]"),
                        "a custom scenario needs `ego` (a vehicle id) or `ego_route`".into(),
                    );
                }
                p.display().to_string()
            }
        };
        scenes.push((s.clone(), arg));
    }
    let all_methods = method_names();
    let mut methods = Vec::new();
    for (i, m) in spec.methods.iter().enumerate() {
        match parse_method(m) {
            Some(x) => methods.push(x),
            None => {
                let hint = nearest(m, all_methods.iter().copied())
                    .map(|b| format!(" (did you mean `{b}`?)"))
                    .unwrap_or_default();
                return bad(format!("methods[{i}]"), format!("unknown method `{m}`{hint}; one of {all_methods:?}"));
            }
        }
    }
    let default_variant = Variant { name: DEFAULT_VARIANT.into(), agent: serde_yaml::Mapping::new() };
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
                None => {
                    return bad(
                        format!("matrix.include[{i}].variant"),
                        format!("no variant `{name}` in matrix.variants"),
                    )
                }
            },
            None => variants[0],
        };
        cells.push((sc, method, v));
    }
    let sac_lag = crate::experiment::baseline_spec::sac_lag(path, text, &spec.sac_lag)?;
    let fni_rl = crate::experiment::baseline_spec::fni_rl(path, text, &spec.fni_rl)?;
    for ((scene, arg), method, variant) in cells {
        let combo = match &method {
            Method::BrainSad { combo } => combo.clone(),
            Method::Scripted { .. } | Method::SacLag | Method::FniRl => "combo-01-full".into(),
        };
        let vi = spec.matrix.variants.iter().position(|v| v.name == variant.name).unwrap_or(0);
        let variant_key = format!("matrix.variants[{vi}].agent");
        let blocks = [("agent", &spec.agent), (variant_key.as_str(), &variant.agent)];
        let mut agent = resolve_agent(path, text, &combo, &blocks)?;
        if matches!(method, Method::SacLag | Method::FniRl) {
            // A baseline learner reads its own block, never the agent's; of the agent's keys
            // its run uses only the recording's risk thresholds (`run::execute`). So it
            // carries the default agent config with those two, and a spec's `agent` block
            // sized for Brain-SAD's runs beside it leaves the baseline run's id as it is.
            let (dist_risk, ttc_risk) = (agent.dist_risk, agent.ttc_risk);
            agent = AgentConfig { dist_risk, ttc_risk, ..resolve_agent(path, text, &combo, &[])? };
        }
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
                action_repeat: spec.action_repeat,
                agent: agent.clone(),
                trace: spec.trace.clone(),
                sac_lag: (method == Method::SacLag).then(|| sac_lag.clone()),
                fni_rl: (method == Method::FniRl).then(|| fni_rl.clone()),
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
            SceneRef::Name(n) => crate::scene::BUILTIN
                .iter()
                .find(|(b, _)| b == n)
                .map(|(_, t)| t.to_string())
                .unwrap_or_else(|| std::fs::read_to_string(&self.scene_arg).unwrap_or_default()),
            SceneRef::Custom(_) => std::fs::read_to_string(&self.scene_arg).unwrap_or_default(),
        };
        h.update(scene_text.as_bytes());
        h.finalize().iter().take(6).map(|b| format!("{b:02x}")).collect()
    }
    /// `<scene>-<method>[-<variant>]-r<round>`
    pub fn slug(&self) -> String {
        let v = if self.variant == DEFAULT_VARIANT { String::new() } else { format!("-{}", self.variant) };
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
#[path = "spec_tests.rs"]
mod tests;
