//! Every malformed spec: a non-zero exit (2, a spec error), no panic, a message naming the
//! file, the line or key path and what is expected (the messages are snapshotted in
//! snapshots/spec_errors.txt), and nothing written, by `plan` or by `sweep`.

use crate::common::*;
use crate::sweep::{run_in, snapshot, write_spec};

/// (what the case is, the spec text); `include` cases add the files below.
fn cases() -> Vec<(&'static str, String)> {
    let ok = "scenes: [A]\nmethods: [combo-01]\n";
    vec![
        ("no scenes, no methods", "name: x\n".into()),
        ("empty methods", "name: x\nscenes: [A]\nmethods: []\n".into()),
        ("missing methods", "name: x\nscenes: [A, B]\n".into()),
        ("empty scenes", "name: x\nscenes: []\nmethods: [combo-01, scripted-idm]\n".into()),
        ("every cell excluded", format!("name: x\n{ok}matrix: {{exclude: [{{scene: A}}]}}\n")),
        ("a name with path separators", format!("name: ../../x\n{ok}")),
        ("a name that is `..`", format!("name: '..'\n{ok}")),
        ("a name with a control character", format!("name: \"a\\x07b\"\n{ok}")),
        ("a name hundreds of characters long", format!("name: {}\n{ok}", "n".repeat(300))),
        ("a variant name with a separator", format!("name: x\n{ok}matrix:\n  variants:\n    - {{name: a/b}}\n")),
        (
            "a variant listed twice",
            format!("name: x\n{ok}matrix:\n  variants:\n    - {{name: w}}\n    - {{name: w}}\n"),
        ),
        ("ensemble_size 0 and no methods", "name: x\nagent: {ensemble_size: 0}\n".into()),
        ("a negative learning rate", format!("name: x\n{ok}agent:\n  hidden: 32\n  lr_model: -0.001\n")),
        ("a negative count", format!("name: x\n{ok}agent: {{hidden: 32, ensemble_size: -1}}\n")),
        ("an unknown agent key and no methods", "name: x\nagent: {hiden: 3}\n".into()),
        ("an unknown ablation key", format!("name: x\n{ok}agent: {{ablation: {{gat: random}}}}\n")),
        (
            "a variant's value out of range",
            format!("name: x\n{ok}matrix:\n  variants:\n    - {{name: w, agent: {{tau: 2}}}}\n"),
        ),
        ("an include cycle", "name: x\ninclude: [a.yaml]\n".into()),
        ("a spec that includes itself", "name: x\ninclude: [spec.yaml]\n".into()),
        ("no rounds", format!("name: x\n{ok}rounds: 0\n")),
        ("an action held for no step", format!("name: x\n{ok}action_repeat: 0\n")),
        ("an unknown key", "name: x\nscenez: [A]\nmethods: [combo-01]\n".into()),
        ("an unknown method", "name: x\nscenes: [A]\nmethods: [combo-1-full]\n".into()),
        ("an unknown scene", "name: x\nscenes: [Q]\nmethods: [combo-01]\n".into()),
        ("a value of the wrong type", format!("name: x\n{ok}episodes: ten\n")),
        ("a missing include", "name: x\ninclude: [nope.yaml]\n".into()),
        ("a typo in matrix.exclude", format!("name: x\n{ok}matrix: {{exclude: [{{scene: A, methd: combo-01}}]}}\n")),
        ("an unknown fni-rl key", format!("name: x\n{ok}fni-rl:\n  horizn: 3\n")),
        ("an unknown sac-lag schedule key", format!("name: x\n{ok}sac-lag:\n  schedule: {{warmup: 10}}\n")),
        ("an fni-rl value out of range", "name: x\nscenes: [A]\nmethods: [fni-rl]\nfni-rl: {horizon: 0}\n".into()),
        (
            "a sac-lag value of the wrong type",
            "name: x\nscenes: [A]\nmethods: [sac-lag]\nsac-lag: {gamma: high}\n".into(),
        ),
        ("a spec over the size bound", format!("name: x\n{ok}{}", "# padding\n".repeat(110_000))),
    ]
}

#[test]
fn every_malformed_spec_is_refused_with_its_file_key_and_fix_and_nothing_written() {
    let dir = tempdir("spec-errors");
    std::fs::write(dir.join("a.yaml"), "name: a\ninclude: [b.yaml]\n").unwrap();
    std::fs::write(dir.join("b.yaml"), "name: b\ninclude: [a.yaml]\n").unwrap();
    let mut report = String::new();
    for (what, text) in cases() {
        let p = write_spec(&dir, &text);
        let (code, out, err) = run_in(&dir, &["sweep", p.to_str().unwrap(), "-j", "1"]);
        assert_eq!(code, 2, "{what}: {out}{err}");
        assert!(err.starts_with("brainsad: error: ") && !err.contains("panicked"), "{what}: {err}");
        let (plan_code, _, plan_err) = run_in(&dir, &["plan", p.to_str().unwrap()]);
        assert_eq!((plan_code, &plan_err), (2, &err), "{what}: plan and sweep agree");
        let mut left: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect();
        left.sort();
        assert_eq!(left, ["a.yaml", "b.yaml", "spec.yaml"], "{what}: nothing is written");
        let shown =
            if text.len() > 200 { format!("{}... ({} bytes)\n", &text[..60], text.len()) } else { text.clone() };
        report += &format!(
            "## {what}\n{shown}-> exit {code}: {}\n",
            err.trim_end().replace(&dir.display().to_string(), "DIR")
        );
    }
    snapshot("spec_errors.txt", &report);
}

#[test]
fn bad_only_filters_are_usage_errors() {
    let dir = tempdir("only-errors");
    let spec = crate::sweep::spec_path("smoke.yaml");
    for (only, needle) in [
        ("methd=combo-01", "unknown key `methd` (did you mean `method`?)"),
        ("scene", "expected key=value"),
        ("round=first", "a round is a number"),
        ("scene=Q", "matches none of the spec's 4 runs"),
    ] {
        let (code, _, err) = run_in(&dir, &["sweep", spec.to_str().unwrap(), "--only", only]);
        assert_eq!(code, 2, "{only}: {err}");
        assert!(err.contains(&format!("--only {only}")) && err.contains(needle), "{only}: {err}");
    }
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none(), "nothing is written");
}
