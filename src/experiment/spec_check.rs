//! The checks a spec passes at load time beyond its YAML schema: names that become directory
//! names, the agent override blocks (known keys, values in range, each error with its key path
//! and line), and the bounds on spec files (size, include depth). Pure functions over text and
//! values; `spec` turns their messages into errors naming the file.

use serde_yaml::{Mapping, Value};

use crate::agent::config::AgentConfig;

/// Spec files larger than this are refused (a spec lists scenes and methods; 1 MiB is
/// thousands of lines).
pub const MAX_SPEC_BYTES: u64 = 1 << 20;
/// Includes nested deeper than this are refused (a chain this long is a mistake even
/// without a cycle).
pub const MAX_INCLUDE_DEPTH: usize = 16;
/// Longest spec or variant name: it becomes part of directory names.
pub const MAX_NAME_LEN: usize = 64;

/// Checks a name that becomes a directory name (the spec's `name`: results/<name>; a
/// variant's: part of each run directory's name): 1 to 64 ASCII letters, digits, `-`, `_`
/// or `.`, not starting with `.` (so no `..`, no hidden directories, no separators, no
/// control characters).
pub fn check_name(value: &str) -> Result<(), String> {
    let rule = format!("expected 1 to {MAX_NAME_LEN} ASCII letters, digits, '-', '_' or '.', not starting with '.' (it names a directory)");
    let shown = if value.chars().count() > 40 {
        format!("{:?}...", value.chars().take(40).collect::<String>())
    } else {
        format!("{value:?}")
    };
    if value.is_empty() {
        return Err(format!("is empty; {rule}"));
    }
    if value.chars().count() > MAX_NAME_LEN {
        return Err(format!("{shown} is {} characters long; {rule}", value.chars().count()));
    }
    if let Some(c) = value.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))) {
        let what = match c {
            '/' | '\\' => "a path separator".to_string(),
            c if c.is_control() => format!("a control character ({:?})", c),
            c => format!("'{c}'"),
        };
        return Err(format!("{shown} holds {what}; {rule}"));
    }
    if value.starts_with('.') {
        return Err(format!("{shown} starts with '.'; {rule}"));
    }
    Ok(())
}

/// The allowed values of an agent config field.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Range {
    /// A count of at least 1.
    AtLeastOne,
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
    /// A finite number in [0, 1].
    Unit,
    /// A finite number in (0, 1].
    UnitOpen,
}

/// The fields with a range; every other number only needs to be finite.
const RANGES: &[(&str, Range)] = &[
    ("ensemble_size", Range::AtLeastOne),
    ("horizon", Range::AtLeastOne),
    ("candidates", Range::AtLeastOne),
    ("critics", Range::AtLeastOne),
    ("hidden", Range::AtLeastOne),
    ("offline_every", Range::AtLeastOne),
    ("batch_size", Range::AtLeastOne),
    ("gate_segment", Range::AtLeastOne),
    ("buffer_capacity", Range::AtLeastOne),
    ("eta_steps", Range::AtLeastOne),
    ("lr_model", Range::Positive),
    ("lr_critic", Range::Positive),
    ("lr_actor", Range::Positive),
    ("lr_short_actor", Range::Positive),
    ("lr_gate", Range::Positive),
    ("gamma", Range::UnitOpen),
    ("tau", Range::UnitOpen),
    ("beta", Range::Unit),
    ("phi", Range::Unit),
    ("eps_fear", Range::Positive),
    ("eps_kl", Range::Positive),
    ("kl_weight", Range::NonNegative),
    ("actor_mean_penalty", Range::NonNegative),
    ("eta_init", Range::Positive),
    ("lambda_init", Range::NonNegative),
    ("lambda_lr", Range::NonNegative),
    ("dist_risk", Range::Positive),
    ("ttc_risk", Range::Positive),
    ("dist_min", Range::NonNegative),
    ("imitation_weight", Range::Unit),
    ("short_noise", Range::NonNegative),
    ("normaliser_std_floor", Range::Positive),
    ("w_model", Range::NonNegative),
    ("w_gate", Range::NonNegative),
    ("w_long_critic", Range::NonNegative),
    ("w_short", Range::NonNegative),
    ("col_weight", Range::NonNegative),
    ("gate_w_safe", Range::NonNegative),
    ("gate_w_reward", Range::NonNegative),
    ("gate_w_ne", Range::NonNegative),
    ("gate_w_5ht", Range::NonNegative),
    ("gate_eta_init", Range::Unit),
    ("gate_gamma_init", Range::Unit),
];

fn in_range(range: Option<Range>, x: f64) -> Result<(), &'static str> {
    let ok = x.is_finite()
        && match range {
            None => true,
            Some(Range::AtLeastOne) => x >= 1.0,
            Some(Range::Positive) => x > 0.0,
            Some(Range::NonNegative) => x >= 0.0,
            Some(Range::Unit) => (0.0..=1.0).contains(&x),
            Some(Range::UnitOpen) => x > 0.0 && x <= 1.0,
        };
    if ok {
        return Ok(());
    }
    Err(match range {
        None => "a finite number",
        Some(Range::AtLeastOne) => "at least 1",
        Some(Range::Positive) => "a finite number above 0",
        Some(Range::NonNegative) => "a finite number, 0 or more",
        Some(Range::Unit) => "a number in [0, 1]",
        Some(Range::UnitOpen) => "a number in (0, 1]",
    })
}

/// The first field of `config` out of its range, as (field, value, what is expected).
pub fn out_of_range(config: &AgentConfig) -> Option<(String, String, &'static str)> {
    let Value::Mapping(fields) = serde_yaml::to_value(config).expect("config serialises") else { return None };
    for (k, v) in &fields {
        let (Some(name), Some(x)) = (k.as_str(), v.as_f64()) else { continue };
        let range = RANGES.iter().find(|(n, _)| *n == name).map(|(_, r)| *r);
        if let Err(expected) = in_range(range, x) {
            let shown = match v {
                Value::Number(n) => n.to_string(),
                other => format!("{other:?}"),
            };
            return Some((name.to_string(), shown, expected));
        }
    }
    None
}

/// The key path of `field` inside an override block named `block` (`agent`,
/// `matrix.variants[1].agent`), descending into `ablation` when the key is there.
pub fn key_path(block: &str, overrides: &Mapping, field: &str) -> String {
    if overrides.contains_key(field) {
        return format!("{block}.{field}");
    }
    match overrides.get("ablation") {
        Some(Value::Mapping(a)) if a.contains_key(field) => format!("{block}.ablation.{field}"),
        _ => format!("{block}.{field}"),
    }
}

/// The 1-based line of the first `key:` in `text` (as a YAML key: at a line's start, or after
/// `{`, `,` or a space), for messages about values that carry no position of their own.
pub fn line_of_key(text: &str, key: &str) -> Option<usize> {
    let needle = format!("{key}:");
    text.lines()
        .position(|l| {
            l.match_indices(&needle)
                .any(|(i, _)| i == 0 || matches!(l.as_bytes()[i - 1], b' ' | b'{' | b',' | b'-' | b'\t'))
        })
        .map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_are_safe_directory_names() {
        assert!(check_name("paper-v2.1_final").is_ok());
        assert!(check_name("../../x").unwrap_err().contains("a path separator"));
        assert!(check_name("..").unwrap_err().contains("starts with '.'"));
        assert!(check_name("a\tb").unwrap_err().contains("a control character ('\\t')"));
        assert!(check_name("").unwrap_err().starts_with("is empty"));
        // 65 characters: one over the bound; the message shows the first 40 and the length.
        let long = "x".repeat(65);
        let e = check_name(&long).unwrap_err();
        assert!(e.contains("is 65 characters long") && e.contains(&format!("{:?}...", "x".repeat(40))), "{e}");
        assert!(check_name(&"x".repeat(64)).is_ok());
    }

    #[test]
    fn agent_ranges() {
        assert_eq!(out_of_range(&AgentConfig::default()), None);
        let c = AgentConfig { ensemble_size: 0, ..AgentConfig::default() };
        assert_eq!(out_of_range(&c), Some(("ensemble_size".into(), "0".into(), "at least 1")));
        let c = AgentConfig { lr_model: -1e-3, ..AgentConfig::default() };
        assert_eq!(out_of_range(&c), Some(("lr_model".into(), "-0.001".into(), "a finite number above 0")));
        // gamma = 1 is allowed (no discount), 1.5 is not; beta = 0 and 1 are combos 2 and 3.
        assert_eq!(out_of_range(&AgentConfig { gamma: 1.0, beta: 0.0, ..AgentConfig::default() }), None);
        assert_eq!(
            out_of_range(&AgentConfig { gamma: 1.5, ..AgentConfig::default() }).unwrap().2,
            "a number in (0, 1]"
        );
        // A field without a range still has to be finite.
        let c = AgentConfig { gate_bias_init: f64::NAN, ..AgentConfig::default() };
        assert_eq!(out_of_range(&c).unwrap().0, "gate_bias_init");
    }

    #[test]
    fn key_paths_and_lines() {
        let m: Mapping = serde_yaml::from_str("{hidden: 3, ablation: {gate: random}}").unwrap();
        assert_eq!(key_path("agent", &m, "hidden"), "agent.hidden");
        assert_eq!(key_path("matrix.variants[1].agent", &m, "gate"), "matrix.variants[1].agent.ablation.gate");
        let text = "name: x\nscenes: [A]\nagent: {hidden: 3,\n  lr_model: -1}\n";
        assert_eq!(line_of_key(text, "lr_model"), Some(4));
        assert_eq!(line_of_key(text, "hidden"), Some(3));
        assert_eq!(line_of_key(text, "den"), None);
    }
}
