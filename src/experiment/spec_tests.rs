//! The spec module's tests: the combo overlays, key suggestions and method names, and which
//! parts of a spec enter a baseline run's id.

use super::*;

#[test]
fn overlays_equal_the_code_presets() {
    for (i, (name, _)) in COMBOS.iter().enumerate() {
        let from_file = resolve_agent(Path::new("x"), "", name, &[]).unwrap();
        assert_eq!(from_file, AgentConfig::combo(i + 1).unwrap(), "{name}");
    }
}

#[test]
fn nearest_key_suggestions() {
    assert_eq!(nearest("scenez", ["name", "scenes", "methods"]), Some("scenes"));
    assert_eq!(nearest("zzzzzzzz", ["name", "scenes"]), None);
    assert_eq!(parse_method("combo-08"), Some(Method::BrainSad { combo: "combo-08-short-only".into() }));
    assert_eq!(parse_method("scripted-idm"), Some(Method::Scripted { policy: "idm".into() }));
    assert_eq!(parse_method("scripted-full-throttle"), Some(Method::Scripted { policy: "full-throttle".into() }));
    assert_eq!(parse_method("combo-11"), None);
    assert_eq!(parse_method("sac-lag"), Some(Method::SacLag));
    assert_eq!(parse_method("fni-rl").map(|m| m.label()).as_deref(), Some("fni-rl"));
    assert_eq!(parse_method("fni"), None);
}

mod baseline_id_tests {
    use super::super::*;

    fn ids(agent_line: &str) -> Vec<(String, String, usize)> {
        let dir = std::env::temp_dir().join(format!("brainsad-spec-ids-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("s{}.yaml", agent_line.len()));
        let text = format!(
            "name: ids\nscenes: [A]\nmethods: [combo-01-full, sac-lag, fni-rl]\nrounds: 1\nepisodes: 2\n{agent_line}"
        );
        std::fs::write(&p, text).unwrap();
        let (_, runs) = load(&p).unwrap();
        runs.iter().map(|r| (r.method.label(), r.id(), r.agent.hidden)).collect()
    }

    #[test]
    fn the_agent_block_enters_brain_sads_runs_only() {
        // The same spec with and without `agent: {hidden: 32}`: FULL's run changes (its config
        // and id), the baselines' runs keep the default agent config and their ids.
        let (plain, sized) = (ids(""), ids("agent: {hidden: 32}\n"));
        let default_hidden = AgentConfig::default().hidden;
        // A variant's agent block does not enter them either (its name does, as every run's).
        let variant = ids("matrix: {variants: [{name: wide, agent: {hidden: 48}}]}\n");
        assert_eq!(variant.iter().map(|r| r.2).collect::<Vec<_>>(), [48, default_hidden, default_hidden]);
        // The recording's risk thresholds do enter a baseline's run (its trace marks the
        // neighbours by them).
        let risk = ids("agent: {hidden: 32, dist_risk: 20.0}\n");
        assert_ne!(risk[1].1, plain[1].1);
        assert_eq!(plain[0].0, "combo-01-full");
        assert_ne!(plain[0].1, sized[0].1);
        assert_eq!(sized[0].2, 32);
        for i in 1..3 {
            assert_eq!(plain[i], sized[i], "{}", plain[i].0);
            assert_eq!(sized[i].2, default_hidden);
        }
    }
}
