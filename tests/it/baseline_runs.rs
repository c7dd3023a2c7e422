//! `sac-lag` and `fni-rl` as methods of a sweep against real SUMO: each run trains and
//! evaluates through the one loop, writes its config (with its own block only), tables with
//! the method's signal columns, a checkpoint, metrics and a recording with `signals/<name>` and
//! `losses/<name>` series; and the report puts our FNI-RL on the paper's FNI-RL row and marks
//! SAC-Lag as a row the paper does not have (snapshots/report-baselines.md).

use crate::common::*;
use crate::sweep::{fixture_run, snapshot, write_spec};

/// Small enough for seconds: 3 episodes of at most 60 steps on scene B, updates from step 30,
/// FNI-RL's model fitted from the second episode.
const SPEC: &str = "name: t\nscenes: [B]\nmethods: [sac-lag, fni-rl]\nepisodes: 3\nmax_steps: 60\neval_episodes: 2\nseed: 3\n\
    trace: {every: 1, max_collisions: 0}\n\
    sac-lag: {hidden: 32, batch_size: 16, schedule: {warmup_steps: 30}}\n\
    fni-rl:\n  ensemble_size: 2\n  model_hidden: 32\n  hidden: 32\n  model_fit_steps: 20\n  model_warmup_episodes: 1\n  \
    horizon: 2\n  rollout_batch: 8\n  fear_particles: 4\n  batch_size: 16\n  schedule: {warmup_steps: 30, updates_per_step: 1}\n";

fn column_values(df: &polars::prelude::DataFrame, name: &str) -> Vec<Option<f64>> {
    let c = df.column(name).unwrap_or_else(|_| panic!("no column {name} in {:?}", df.get_column_names()));
    let ca = c.f64().unwrap();
    (0..ca.len()).map(|i| ca.get(i)).collect()
}

#[test]
fn baseline_runs_write_their_signals_losses_checkpoint_and_metrics() {
    let dir = tempdir("baseline-runs");
    let spec = write_spec(&dir, SPEC);
    let o = bin().current_dir(&dir).args(["sweep", spec.to_str().unwrap(), "-j", "1"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let runs = brainsad::experiment::run::find_runs(&dir.join("results/t"));
    assert_eq!(runs.len(), 2);
    let run = |m: &str| runs.iter().find(|d| d.to_string_lossy().contains(&format!("B-{m}-r0"))).unwrap().clone();
    for (method, own, other, signals, losses) in [
        (
            "sac-lag",
            "sac_lag:",
            "fni_rl:",
            &["sac_alpha", "sac_lambda", "sac_q_reward", "sac_q_cost"][..],
            "reward_critic",
        ),
        ("fni-rl", "fni_rl:", "sac_lag:", &["fni_fear", "fni_p_violation", "fni_beta", "fni_q"][..], "critic"),
    ] {
        let d = run(method);
        assert!(d.join("DONE").is_file() && d.join("metrics.json").is_file(), "{method}");
        // The resolved config holds the method's own block, with the spec's values.
        let config = std::fs::read_to_string(d.join("config.yaml")).unwrap();
        assert!(config.contains(own) && !config.contains(other) && config.contains("hidden: 32"), "{config}");
        assert!(config.contains(&format!("method: {}", method.replace('-', "_"))), "{config}");
        // The checkpoint is the method's.
        let state = std::fs::read_to_string(d.join("checkpoint/baseline_state.json")).unwrap();
        assert!(state.contains(&format!("\"method\": \"{method}\"")), "{state}");
        assert!(d.join("checkpoint/weights.safetensors").is_file());
        // Every step of training and evaluation carries the method's signals as columns.
        let (steps, episodes) = brainsad::experiment::tables::read_run(&d).unwrap();
        assert_eq!(episodes.height(), 3);
        for name in signals {
            let v = column_values(&steps, name);
            assert!(v.iter().all(Option::is_some), "{method}: {name} on every step");
            assert!(v.iter().flatten().any(|x| x.is_finite()), "{method}: {name} is defined somewhere");
        }
        let (eval_steps, eval_episodes) = brainsad::experiment::tables::read_run(&d.join("eval")).unwrap();
        assert_eq!(eval_episodes.height(), 2);
        assert!(column_values(&eval_steps, signals[0]).iter().all(|x| x.is_some_and(f64::is_finite)), "{method}");
        // The recording has the signals as `signals/<name>` and the update's values as losses.
        let rec = brainsad::experiment::trace::summarize(&d.join("trace.rrd")).unwrap();
        for name in signals {
            assert!(rec.get(&format!("/signals/{name}")).is_some_and(|e| e.rows > 0), "{method}: /signals/{name}");
        }
        assert!(rec.get(&format!("/losses/{losses}")).is_some_and(|e| e.rows > 0), "{method}: /losses/{losses}");
        assert!(rec.get("/signals/gate").is_none_or(|e| e.rows == 0), "{method}: no Brain-SAD signals");
        let log = std::fs::read_to_string(d.join("log.txt")).unwrap();
        assert!(log.contains("training: "), "{log}");
    }
    // FNI-RL's fear is defined from its first model fit (episode 1) on, and lies in [0, 1].
    let (steps, _) = brainsad::experiment::tables::read_run(&run("fni-rl")).unwrap();
    let fear: Vec<f64> = column_values(&steps, "fni_fear").into_iter().flatten().filter(|x| x.is_finite()).collect();
    assert!(!fear.is_empty() && fear.iter().all(|f| (0.0..=1.0).contains(f)), "{fear:?}");
}

#[test]
fn the_report_puts_our_fni_rl_on_the_papers_row_and_marks_sac_lag_snapshot() {
    use brainsad::experiment::metrics::METRICS_VERSION;
    use brainsad::experiment::provenance::BUILD_COMMIT;
    let dir = tempdir("report-baselines");
    let results = dir.join("results");
    let text = format!(
        "name: fx\nscenes: [B, C]\nmethods: [combo-01, fni-rl, sac-lag]\nrounds: 2\nepisodes: 2\noutput: {}\n",
        results.display()
    );
    let p = write_spec(&dir, &text);
    let (_, runs) = brainsad::experiment::spec::load(&p).unwrap();
    for (i, r) in runs.iter().enumerate() {
        fixture_run(&results.join(r.dir_name()), r, i as f64 % 4.0, BUILD_COMMIT, METRICS_VERSION);
    }
    let (out, planned) = brainsad::experiment::sweep::plan_runs(&p, &Default::default()).unwrap();
    let r = brainsad::report::render(&p, &out, &planned).unwrap();
    // Tables 3 and 4 only (the rest of the layout is snapshots/report.md's).
    let md = r.markdown;
    let start = md.find("## Table 3").unwrap();
    let t4 = md.find("## Table 4").unwrap();
    let end = md[t4 + 3..].find("\n## ").map_or(md.len(), |e| t4 + 3 + e);
    let tables = md[start..end].to_string();
    snapshot("report-baselines.md", &tables);
    for t in ["Table 3", "Table 4"] {
        let section = &tables[tables.find(t).unwrap()..];
        let row = |m: &str| section.lines().find(|l| l.starts_with(&format!("| {m} |"))).unwrap().to_string();
        assert!(row("fni-rl").contains("‖ *FNI-RL*"), "{t}: {}", row("fni-rl"));
        assert!(row("sac-lag").contains("‖ – (not in the paper)"), "{t}: {}", row("sac-lag"));
        // The paper's FNI-RL row is ours now, not listed again on its own.
        let table = section.split("\n## ").next().unwrap();
        assert!(!table.lines().any(|l| l.starts_with("| · |") && l.contains("*FNI-RL*")), "{t}");
    }
    // The CSV carries our FNI-RL cells with the paper's row 11 values (table 3, SR 96.67).
    let csv = &r.csv.iter().find(|(n, _)| n == "tables.csv").unwrap().1;
    assert!(
        csv.lines().any(|l| l.starts_with("3,B,fni-rl,") && l.contains(",SR,") && l.ends_with(",11,96.67,1.15")),
        "{csv}"
    );
}
