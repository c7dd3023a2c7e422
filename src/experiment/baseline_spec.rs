//! The baselines' config blocks of a spec: `sac-lag:` ([`SacLagConfig`]) and `fni-rl:`
//! ([`FniRlConfig`]), each applied to every run of that method (docs/baselines.md lists the
//! keys, their defaults and sources). A block is read on its own, whether or not a method uses
//! it, so a typo never waits for a sweep: an unknown key, a value of the wrong type or out of
//! range is a spec error naming the line, the key path (`fni-rl.horizon`,
//! `sac-lag.schedule.warmup_steps`), what is expected and, for a typo, the nearest key.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_yaml::{Mapping, Value};

use crate::agent::config::merge_yaml;
use crate::baselines::config::{FniRlConfig, SacLagConfig};
use crate::baselines::{fni_rl, sac_lag};
use crate::error::{Error, Result};
use crate::experiment::spec::nearest;
use crate::experiment::spec_check::line_of_key;

/// The `sac-lag:` block as SAC-Lag's config (defaults for what it leaves out).
pub fn sac_lag(file: &Path, text: &str, block: &Mapping) -> Result<SacLagConfig> {
    parse(file, text, sac_lag::METHOD, block, SacLagConfig::validate)
}

/// The `fni-rl:` block as FNI-RL's config (defaults for what it leaves out).
pub fn fni_rl(file: &Path, text: &str, block: &Mapping) -> Result<FniRlConfig> {
    parse(file, text, fni_rl::METHOD, block, FniRlConfig::validate)
}

/// `block` laid over the config's defaults (so a partial `schedule:` keeps the method's own
/// schedule defaults), checked, and validated.
fn parse<T: DeserializeOwned + Serialize + Default>(
    file: &Path,
    text: &str,
    name: &str,
    block: &Mapping,
    validate: fn(&T) -> std::result::Result<(), String>,
) -> Result<T> {
    let mut merged = serde_yaml::to_value(T::default()).expect("config serialises");
    merge_yaml(&mut merged, &Value::Mapping(block.clone()));
    let (path, what) = match serde_yaml::from_value::<T>(merged) {
        Ok(config) => match validate(&config) {
            Ok(()) => return Ok(config),
            // "horizon: 0 is out of range; expected a value in (0, 1000]"
            Err(m) => m.split_once(": ").map(|(k, w)| (k.to_string(), w.to_string())).unwrap_or((String::new(), m)),
        },
        Err(e) => explain::<T>(block, &e.to_string()),
    };
    let key = path.rsplit('.').next().unwrap_or(&path);
    let line = line_in_block(text, name, key).map(|l| format!("line {l}: ")).unwrap_or_default();
    let full = if path.is_empty() { name.to_string() } else { format!("{name}.{path}") };
    Err(Error::spec(file, format!("{line}{full}: {what} (the `{name}` keys: docs/baselines.md)")))
}

/// serde's message as (key path in the block, what is wrong): an unknown key's path is where
/// it sits (`schedule.warmup`), and a typo gets the nearest known key instead of the whole
/// list; any other error is the top-level key that fails on its own.
fn explain<T: DeserializeOwned>(block: &Mapping, msg: &str) -> (String, String) {
    let msg = msg.split(" at line ").next().unwrap_or(msg);
    let ticks: Vec<&str> = msg.split('`').skip(1).step_by(2).collect();
    if let (true, Some(field)) = (msg.contains("unknown field"), ticks.first()) {
        let path = path_of(block, field).unwrap_or_else(|| field.to_string());
        let what = match nearest(field, ticks[1..].iter().copied()) {
            Some(n) => format!("unknown key `{field}` (did you mean `{n}`?)"),
            None => format!("unknown key `{field}`; expected {}", msg.split_once("expected ").map_or("", |x| x.1)),
        };
        return (path, what);
    }
    let failing = block.iter().find_map(|(k, v)| {
        let single = Mapping::from_iter([(k.clone(), v.clone())]);
        serde_yaml::from_value::<T>(Value::Mapping(single)).is_err().then(|| k.as_str().map(str::to_string)).flatten()
    });
    (failing.unwrap_or_default(), msg.to_string())
}

/// The dotted path of the first key named `field` in `m` or the mappings below it.
fn path_of(m: &Mapping, field: &str) -> Option<String> {
    m.iter().find_map(|(k, v)| {
        let k = k.as_str()?;
        if k == field {
            return Some(k.to_string());
        }
        v.as_mapping().and_then(|inner| path_of(inner, field)).map(|p| format!("{k}.{p}"))
    })
}

/// The line of `key:` inside the top-level block `name:` (at or after the block's own line).
fn line_in_block(text: &str, name: &str, key: &str) -> Option<usize> {
    let start = text.lines().position(|l| l.starts_with(&format!("{name}:")))?;
    let rest: String = text.lines().skip(start).collect::<Vec<_>>().join("\n");
    line_of_key(&rest, key).map(|l| l + start)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error(text: &str) -> String {
        let spec: Mapping = serde_yaml::from_str(text).unwrap();
        let block = |k: &str| spec.get(k).and_then(Value::as_mapping).cloned().unwrap_or_default();
        let f = Path::new("s.yaml");
        match (sac_lag(f, text, &block("sac-lag")), fni_rl(f, text, &block("fni-rl"))) {
            (Err(e), _) | (_, Err(e)) => e.to_string(),
            _ => "ok".into(),
        }
    }

    #[test]
    fn each_bad_key_is_named_with_its_path_line_and_fix() {
        assert_eq!(error("name: x\nsac-lag: {hidden: 64}\nfni-rl:\n  horizon: 3\n"), "ok");
        // A partial `schedule` keeps FNI-RL's own defaults (no random warm-up, 8 updates a step),
        // not the shared `Schedule::default()` (random warm-up, 1 update).
        let block: Mapping = serde_yaml::from_str("schedule: {warmup_steps: 30}").unwrap();
        let s = fni_rl(Path::new("s.yaml"), "", &block).unwrap().schedule;
        assert_eq!((s.warmup_steps, s.random_warmup, s.updates_per_step), (30, false, 8));
        // `horizon` is also an agent key (line 2): the line is the fni-rl block's (4).
        let e = error("name: x\nagent: {horizon: 2}\nfni-rl:\n  horizn: 3\n");
        assert!(e.contains("line 4: fni-rl.horizn: unknown key `horizn` (did you mean `horizon`?)"), "{e}");
        let e = error("name: x\nsac-lag:\n  schedule:\n    warmup: 10\n");
        assert!(
            e.contains("line 4: sac-lag.schedule.warmup: unknown key `warmup` (did you mean `warmup_steps`?)"),
            "{e}"
        );
        let e = error("name: x\nfni-rl:\n  horizon: 0\n");
        assert!(e.contains("line 3: fni-rl.horizon: 0 is out of range; expected a value in (0, 1000]"), "{e}");
        let e = error("name: x\nsac-lag: {gamma: high}\n");
        assert!(e.contains("line 2: sac-lag.gamma: invalid type: string \"high\", expected f64"), "{e}");
        assert!(e.contains("s.yaml") && e.contains("docs/baselines.md"), "{e}");
    }
}
