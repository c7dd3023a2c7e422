//! Specs, plans, sweeps, resume, metrics and the report, end to end against real SUMO.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::*;

pub(crate) fn spec_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments").join(name)
}

pub(crate) fn run_in(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let o = bin().current_dir(dir).args(args).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

pub(crate) fn write_spec(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("spec.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn spec_expansion_snapshot() {
    let dir = tempdir("expand");
    let p = write_spec(
        &dir,
        "name: m\nscenes: [A, B]\nmethods: [combo-01, combo-08, scripted-idm]\nrounds: 2\nepisodes: 3\n\
         matrix:\n  exclude: [{scene: B, method: scripted-idm}]\n  include: [{scene: C, method: combo-05}]\n  variants:\n    - {name: base}\n    - {name: wide, agent: {hidden: 512}}\n",
    );
    let (_, runs) = brainsad::experiment::spec::load(&p).unwrap();
    let slugs: Vec<String> = runs.iter().map(|r| r.slug()).collect();
    let expected = "A-combo-01-full-base-r0 A-combo-01-full-base-r1 A-combo-01-full-wide-r0 A-combo-01-full-wide-r1 \
        A-combo-08-short-only-base-r0 A-combo-08-short-only-base-r1 A-combo-08-short-only-wide-r0 A-combo-08-short-only-wide-r1 \
        A-scripted-idm-base-r0 A-scripted-idm-base-r1 A-scripted-idm-wide-r0 A-scripted-idm-wide-r1 \
        B-combo-01-full-base-r0 B-combo-01-full-base-r1 B-combo-01-full-wide-r0 B-combo-01-full-wide-r1 \
        B-combo-08-short-only-base-r0 B-combo-08-short-only-base-r1 B-combo-08-short-only-wide-r0 B-combo-08-short-only-wide-r1 \
        C-combo-05-long-only-base-r0 C-combo-05-long-only-base-r1";
    assert_eq!(slugs.join(" "), expected);
    let wide = runs.iter().find(|r| r.variant == "wide").unwrap();
    assert_eq!(wide.agent.hidden, 512);
    assert_eq!(runs.iter().find(|r| r.slug() == "A-combo-08-short-only-base-r1").unwrap().seed, 2);
    // Ids: content hashes, distinct per run, stable across loads.
    let ids: std::collections::HashSet<String> = runs.iter().map(|r| r.id()).collect();
    assert_eq!(ids.len(), runs.len());
    assert_eq!(brainsad::experiment::spec::load(&p).unwrap().1[0].id(), runs[0].id());
}

#[test]
fn plan_of_the_smoke_spec() {
    let dir = tempdir("plan");
    let (code, out, err) = run_in(&dir, &["plan", spec_path("smoke.yaml").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 6, "{out}");
    assert!(lines[1].contains("A") && lines[1].contains("combo-01-full") && lines[1].ends_with("new"), "{out}");
    assert!(
        lines[5].starts_with(
            "4 runs in results/smoke: 4 new, 0 done, 0 failed, 0 running, 0 stale; at most 640 environment steps"
        ),
        "{out}"
    );
    let (code, json, _) = run_in(&dir, &["plan", spec_path("smoke.yaml").to_str().unwrap(), "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 4);
    assert_eq!(v[0]["status"], "new");
}

pub(crate) fn metrics_of(dir: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for d in brainsad::experiment::run::find_runs(dir) {
        if let Ok(m) = std::fs::read_to_string(d.join("metrics.json")) {
            out.push((d.file_name().unwrap().to_string_lossy().to_string(), m));
        }
    }
    out.sort();
    out
}

#[test]
fn a_killed_sweep_resumes_without_redoing_completed_runs_and_agrees_with_a_clean_one() {
    let spec = spec_path("smoke.yaml");
    // A clean sweep for reference.
    let clean = tempdir("sweep-clean");
    let (code, out, err) = run_in(&clean, &["sweep", spec.to_str().unwrap(), "-j", "1"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("4 runs done now, 0 already done, 0 failed"), "{out}");
    // The report of the end-to-end sweep.
    let (code, out, err) = run_in(&clean, &["report", spec.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("2 cells, 4 of 4 runs done, 0 failed, 0 missing")
            && out.contains("report written to results/smoke/report"),
        "{out}"
    );
    let md = std::fs::read_to_string(clean.join("results/smoke/report/report.md")).unwrap();
    assert!(md.contains("## Table 1: ablations on scene A") && md.contains("| combo-01-full | 2/2"), "{md}");
    // (2/2, with † when the binary was built from a dirty tree.)
    assert!(
        md.contains("## Training and evaluation")
            && md.contains("| A | combo-01-full | 2/2")
            && md.contains(" | eval |"),
        "{md}"
    );
    assert!(md.contains("### Scene A") && md.contains("| scripted-idm | 2 |"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(clean.join("results/smoke/report/report.json")).unwrap())
            .unwrap();
    assert_eq!(json["runs"]["done"], 4);
    assert!(clean.join("results/smoke/report/tables.csv").is_file());
    for f in ["curves-A", "actions-A", "episode-A-combo-01-full"] {
        for ext in ["svg", "png"] {
            assert!(clean.join(format!("results/smoke/report/{f}.{ext}")).is_file(), "{f}.{ext}");
        }
    }
    // Every run says which code made it; recomputing from the tables gives the same metrics.
    let before = metrics_of(&clean.join("results/smoke"));
    let prov: brainsad::experiment::provenance::Provenance = serde_json::from_str(
        &std::fs::read_to_string(
            brainsad::experiment::run::find_runs(&clean.join("results/smoke"))[0].join("provenance.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(prov.git_commit, brainsad::experiment::provenance::BUILD_COMMIT);
    assert!(
        prov.cargo_lock_sha256.len() == 64
            && prov.rustc.starts_with("rustc ")
            && prov.threads >= 1
            && prov.command_line.iter().any(|a| a == "sweep"),
        "{prov:?}"
    );
    let (code, out, err) = run_in(&clean, &["report", spec.to_str().unwrap(), "--recompute", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("recomputed the metrics of 4 of 4 done runs"), "{out}");
    let norm = |v: Vec<(String, String)>| {
        v.into_iter()
            .map(|(d, m)| (d, serde_json::from_str::<brainsad::experiment::metrics::RunMetrics>(&m).unwrap()))
            .collect::<Vec<_>>()
    };
    assert_eq!(norm(metrics_of(&clean.join("results/smoke"))), norm(before));
    // A run with older metrics is flagged by plan and left out of the report until recomputed.
    let first = brainsad::experiment::run::find_runs(&clean.join("results/smoke"))[0].clone();
    let text = std::fs::read_to_string(first.join("metrics.json")).unwrap().replace("\"version\": 2", "\"version\": 1");
    std::fs::write(first.join("metrics.json"), text).unwrap();
    let (_, out, _) = run_in(&clean, &["plan", spec.to_str().unwrap()]);
    assert!(out.contains("metrics v1 (report --recompute))") && out.contains("done run(s) flagged"), "{out}");
    let (_, out, _) = run_in(&clean, &["report", spec.to_str().unwrap()]);
    assert!(out.contains("3 of 4 runs done, 0 failed, 0 missing, 1 with older metrics"), "{out}");
    let (_, out, _) = run_in(&clean, &["report", spec.to_str().unwrap(), "--recompute"]);
    assert!(out.contains("4 of 4 runs done, 0 failed, 0 missing, 0 with older metrics"), "{out}");
    // A directory is not a spec.
    let (code, _, err) = run_in(&clean, &["report", "results"]);
    assert_eq!(code, 2, "a usage error");
    assert!(
        err.contains("results: a directory") && err.contains("brainsad report experiments/quickstart.yaml"),
        "{err}"
    );
    // Every run played its evaluation episodes after training, on seeds of their own.
    for d in brainsad::experiment::run::find_runs(&clean.join("results/smoke")) {
        let m: brainsad::experiment::metrics::RunMetrics =
            serde_json::from_str(&std::fs::read_to_string(d.join("metrics.json")).unwrap()).unwrap();
        assert_eq!((m.train.episodes, m.eval.as_ref().map(|e| e.episodes)), (2, Some(2)), "{}", d.display());
        let (_, eval_eps) = brainsad::experiment::tables::read_run(&d.join("eval")).unwrap();
        let (_, train_eps) = brainsad::experiment::tables::read_run(&d).unwrap();
        let seeds = |df: &polars::prelude::DataFrame| {
            df.column("seed").unwrap().u64().unwrap().into_no_null_iter().collect::<Vec<_>>()
        };
        assert!(seeds(&eval_eps).iter().all(|s| !seeds(&train_eps).contains(s)));
    }
    // With no run finished, --no-run refuses to write empty tables over existing ones.
    let nothing = tempdir("bench-nothing-done");
    std::fs::create_dir_all(nothing.join("results/smoke")).unwrap();
    std::fs::write(nothing.join("results/smoke/windows.md"), "the committed tables").unwrap();
    let (code, _, err) =
        run_in(&nothing, &["bench", "learning", "--spec", spec.to_str().unwrap(), "--no-run", "--window", "1"]);
    assert_eq!(code, 2, "a usage error: {err}");
    assert!(err.contains("none of the 4 runs") && err.contains("without --no-run"), "{err}");
    assert_eq!(std::fs::read_to_string(nothing.join("results/smoke/windows.md")).unwrap(), "the committed tables");
    // The learning benchmark's tables over the finished runs.
    let (code, out, err) =
        run_in(&clean, &["bench", "learning", "--spec", spec.to_str().unwrap(), "--no-run", "--window", "1"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(
        out.contains("4 of 4 runs finished")
            && out.contains("### A combo-01-full round 0 (seed 7)")
            && out.contains("| 1-1 |"),
        "{out}"
    );
    let csv = std::fs::read_to_string(clean.join("results/smoke/windows.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4 * 2, "{csv}");
    // A sweep killed once its first run is done.
    let killed = tempdir("sweep-killed");
    let mut child = bin()
        .current_dir(&killed)
        .args(["sweep", spec.to_str().unwrap(), "-j", "1"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let results = killed.join("results/smoke");
    let done_count =
        || brainsad::experiment::run::find_runs(&results).iter().filter(|d| d.join("DONE").is_file()).count();
    while done_count() < 1 {
        assert!(child.try_wait().unwrap().is_none(), "the sweep ended before it could be killed");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    Command::new("kill").args(["-9", &child.id().to_string()]).status().unwrap();
    let _ = child.wait();
    let first_done: Vec<PathBuf> =
        brainsad::experiment::run::find_runs(&results).into_iter().filter(|d| d.join("DONE").is_file()).collect();
    let stamps: Vec<String> = first_done.iter().map(|d| std::fs::read_to_string(d.join("DONE")).unwrap()).collect();
    let (code, out, _) = run_in(&killed, &["plan", spec.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains(&format!("{} done", first_done.len())), "{out}");
    let (code, out, err) = run_in(&killed, &["sweep", spec.to_str().unwrap(), "-j", "1"]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(
        out.contains(&format!("{} runs done now, {} already done", 4 - first_done.len(), first_done.len())),
        "{out}"
    );
    for (d, s) in first_done.iter().zip(&stamps) {
        assert_eq!(&std::fs::read_to_string(d.join("DONE")).unwrap(), s, "{} was redone", d.display());
    }
    assert_eq!(
        metrics_of(&results),
        metrics_of(&clean.join("results/smoke")),
        "resumed results differ from a clean sweep's"
    );
    // Nothing left to do.
    let (_, out, _) = run_in(&killed, &["sweep", spec.to_str().unwrap()]);
    assert!(out.contains("0 runs done now, 4 already done"), "{out}");
}

/// Compares `actual` with tests/it/snapshots/<name>; UPDATE_SNAPSHOTS=1 rewrites it.
pub(crate) fn snapshot(name: &str, actual: &str) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/it/snapshots").join(name);
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&p, actual).unwrap();
    }
    let expected = std::fs::read_to_string(&p).unwrap_or_default();
    assert_eq!(actual, expected, "snapshot {} differs (UPDATE_SNAPSHOTS=1 to accept)", p.display());
}

/// A finished run of the fixture: its tables (two episodes), metrics and provenance.
pub(crate) fn fixture_run(d: &Path, r: &brainsad::experiment::spec::RunSpec, k: f64, commit: &str, version: u32) {
    use brainsad::experiment::metrics::Metrics;
    std::fs::create_dir_all(d).unwrap();
    std::fs::write(d.join("config.yaml"), serde_yaml::to_string(r).unwrap()).unwrap();
    let m = Metrics {
        episodes: 2,
        tct: Some(28.0 + k),
        sr: 90.0 + k,
        reward: 95.0 + 2.0 * k,
        slc: 88.0 - k,
        comfortable: Some(80.0 + k),
        rect: if k < 2.0 { Some(0.5 + 0.1 * k) } else { None },
        rect_spells: 4,
        rect_unrecovered: Some(25.0),
        rect_crashed: Some(25.0 * (k % 2.0)),
        median_ttc: Some(1.5 + 0.25 * k),
        no_approach: Some(10.0),
        conflict_median_ttc: Some(2.5),
        no_conflict: Some(95.0),
        conflict_rect: Some(0.8),
        conflict_rect_unrecovered: Some(0.0),
        collision_rate: 10.0 - k,
        off_road_rate: k,
        timeout_rate: 0.0,
        short_share: if r.method.label().starts_with("combo") { Some(20.0 + k) } else { None },
    };
    let eval = Metrics { sr: 100.0 - k, ..m.clone() };
    let both = brainsad::experiment::metrics::RunMetrics { version, train: m, eval: Some(eval) };
    std::fs::write(d.join("metrics.json"), serde_json::to_string(&both).unwrap()).unwrap();
    let mut prov =
        brainsad::experiment::provenance::Provenance::start("Eclipse SUMO sumo Version 1.24.0", r.seed, "0..2".into());
    prov.git_commit = commit.into();
    prov.git_dirty = false;
    prov.write(d).unwrap();
    let eps: Vec<brainsad::episode::EpisodeStats> = (0..2)
        .map(|e| brainsad::episode::EpisodeStats {
            short_share: None,
            episode: e,
            seed: e as u64,
            steps: 100 + e,
            ending: if e == 0 { brainsad::env::Ending::Success } else { brainsad::env::Ending::Collision },
            total_reward: 50.0 * (e + 1) as f64,
            total_cost: 1.0,
            long_steps: 10,
            mean_fear: 0.2,
            start_time: 0.0,
            end_time: 10.0,
        })
        .collect();
    let mut df = brainsad::experiment::tables::episodes_frame(&eps).unwrap();
    brainsad::experiment::tables::write_parquet(&mut df, &d.join("episodes.parquet")).unwrap();
    std::fs::write(d.join("DONE"), "0").unwrap();
}

#[test]
fn the_report_is_scoped_to_its_spec_and_counts_what_is_missing_snapshot() {
    use brainsad::experiment::provenance::BUILD_COMMIT;
    let dir = tempdir("report-fixture");
    let results = dir.join("results");
    let spec_text = format!(
        "name: fx\nscenes: [A, B]\nmethods: [combo-01, combo-08, scripted-idm]\nrounds: 3\nepisodes: 2\noutput: {}\n",
        results.display()
    );
    let p = write_spec(&dir, &spec_text);
    let (_, runs) = brainsad::experiment::spec::load(&p).unwrap();
    for (i, r) in runs.iter().enumerate() {
        let d = results.join(r.dir_name());
        let (scene, method, round) = (r.scene.label(), r.method.label(), r.round);
        let k = i as f64 % 3.0 + if method == "combo-01-full" { 0.0 } else { 1.0 + 0.1 * round as f64 };
        match (scene.as_str(), method.as_str(), round) {
            // B: combo-08's round 2 failed, scripted-idm's round 1 never ran, its round 2 has
            // the old metrics definition, combo-01's round 0 comes from another commit.
            ("B", "combo-08-short-only", 2) => {
                std::fs::create_dir_all(&d).unwrap();
                std::fs::write(d.join("FAILED"), "SUMO: the scene did not load\nmore").unwrap();
            }
            ("B", "scripted-idm", 1) => {}
            ("B", "scripted-idm", 2) => fixture_run(&d, r, k, BUILD_COMMIT, 1),
            ("B", "combo-01-full", 0) => {
                fixture_run(&d, r, k, "0123456789abcdef", brainsad::experiment::metrics::METRICS_VERSION)
            }
            _ => fixture_run(&d, r, k, BUILD_COMMIT, brainsad::experiment::metrics::METRICS_VERSION),
        }
    }
    // Runs that are not this spec's are never counted: the quickstart's in the same directory,
    // and a copy of a planned run under another name.
    let other_spec = write_spec(&dir, "name: other\nscenes: [A]\nmethods: [combo-01]\nrounds: 5\nepisodes: 40\n");
    for r in brainsad::experiment::spec::load(&other_spec).unwrap().1 {
        fixture_run(
            &results.join(r.dir_name()),
            &r,
            50.0,
            BUILD_COMMIT,
            brainsad::experiment::metrics::METRICS_VERSION,
        );
    }
    let p = write_spec(&dir, &spec_text);
    let (out, planned) = brainsad::experiment::sweep::plan_runs(&p, &Default::default()).unwrap();
    assert_eq!(planned.len(), 18);
    let r = brainsad::report::render(&p, &out, &planned).unwrap();
    let own = brainsad::experiment::provenance::short(BUILD_COMMIT);
    // (Whether the fixture's clean commit is "this binary's" depends on the build being clean.)
    let clean = |t: &str| {
        t.replace(&dir.display().to_string(), "DIR")
            .replace(" (this binary's)", "")
            .replace(&format!("{own}+dirty"), "BINARY")
            .replace(own, "BINARY")
    };
    let md = clean(&r.markdown);
    snapshot("report.md", &md);
    snapshot("differences.csv", &r.csv.iter().find(|(n, _)| n == "differences.csv").unwrap().1);
    // The A cells: 3 of 3 rounds each, one commit; B's show what is missing.
    assert!(md.contains("| combo-01-full | 3/3 |") && md.contains("| combo-08-short-only | 2/3: 1 failed |"), "{md}");
    assert!(
        md.contains("| combo-01-full | 3/3 † |")
            && md.contains("| scripted-idm | 1/3: 1 missing, 1 old metrics | 29.00 (n = 1) |"),
        "{md}"
    );
    let v: serde_json::Value = serde_json::from_str(&r.json).unwrap();
    assert_eq!(v["runs"], serde_json::json!({"expected": 18, "done": 15, "failed": 1, "missing": 1, "outdated": 1}));
    let a_full =
        v["cells"].as_array().unwrap().iter().find(|c| c["scene"] == "A" && c["method"] == "combo-01-full").unwrap();
    assert_eq!(a_full["train"]["SR"]["n"], 3, "{a_full}");
    // One training-curve figure per scene with every method of the spec on it, of exactly the
    // spec's rounds (the other spec's 5 rounds in the same directory are not drawn); the fixture
    // keeps no step tables, so no best-episode figures.
    let figs = dir.join("figures");
    std::fs::create_dir_all(&figs).unwrap();
    let n = brainsad::report::curves::write_figures(&planned.iter().map(|r| r.dir.clone()).collect::<Vec<_>>(), &figs)
        .unwrap();
    assert_eq!(n, 2);
    let svg = std::fs::read_to_string(figs.join("curves-A.svg")).unwrap();
    for label in [
        "of 3 rounds",
        "(a) TCT: episode time",
        "(b) SR, last 10 episodes",
        "episode",
        "combo-01-full",
        "combo-08-short-only",
        "scripted-idm",
        "reward",
    ] {
        assert!(svg.contains(label), "{label} missing from curves-A.svg");
    }
    let png = std::fs::read(figs.join("curves-B.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 20_000, "{} bytes", png.len());
}

#[test]
fn a_failing_run_is_retried_recorded_and_the_sweep_goes_on() {
    let dir = tempdir("sweep-fail");
    std::fs::write(dir.join("broken.net.xml"), "this is not a network").unwrap();
    std::fs::write(
        dir.join("broken.sumocfg"),
        r#"<configuration><input><net-file value="broken.net.xml"/></input></configuration>"#,
    )
    .unwrap();
    let p = write_spec(
        &dir,
        "name: f\nscenes: [A, {sumocfg: broken.sumocfg, ego: me}]\nmethods: [scripted-idm]\nepisodes: 1\nmax_steps: 20\noutput: out\n",
    );
    let (code, out, err) = run_in(&dir, &["sweep", p.to_str().unwrap(), "--retries", "1", "-j", "1"]);
    assert_eq!(code, 1, "{out}\n{err}");
    assert!(out.contains("1 runs done now, 0 already done, 1 failed"), "{out}");
    assert!(out.contains("FAILED broken-scripted-idm-r0") && out.contains("not a SUMO network"), "{out}");
    assert!(err.contains("--rerun-failed"), "{err}");
    let failed: Vec<_> = brainsad::experiment::run::find_runs(&dir.join("out"))
        .into_iter()
        .filter(|d| d.join("FAILED").is_file())
        .collect();
    assert_eq!(failed.len(), 1);
    // A broken network fails the same way every time: not retried despite --retries 1, and
    // FAILED says so, with the log's last lines (ending with the error).
    let text = std::fs::read_to_string(failed[0].join("FAILED")).unwrap();
    assert!(text.starts_with("class: deterministic\nattempts: 1\n"), "{text}");
    assert!(text.contains("reason: ") && text.contains("not a SUMO network"), "{text}");
    let log = text.split("last lines of log.txt:\n").nth(1).unwrap();
    assert!(log.contains("attempt 1 failed (deterministic)") && log.contains("not a SUMO network"), "{text}");
    assert!(out.contains("(deterministic failure, 1 attempt)"), "{out}");
    // Failed runs are skipped unless asked for.
    let (code, out, _) = run_in(&dir, &["sweep", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("0 runs done now, 1 already done, 0 failed, 1 failed earlier and skipped"), "{out}");
    let (code, out, _) = run_in(&dir, &["sweep", p.to_str().unwrap(), "--rerun-failed", "--retries", "0"]);
    assert_eq!(code, 1);
    assert!(out.contains("0 runs done now, 1 already done, 1 failed"), "{out}");
    // --fail-fast stops at the failure with exit code 1 (a failed sweep), not 130.
    let (code, out, err) = run_in(&dir, &["sweep", p.to_str().unwrap(), "--rerun-failed", "--fail-fast"]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(!err.contains("interrupted") && err.contains("1 run(s) failed"), "{err}");
}
