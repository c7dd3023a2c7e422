//! The Slurm backend against a real single-node Slurm cluster (scripts/slurm-local.sh: Debian's
//! slurmctld, slurmd and munge, installed and started when the tests run as root with apt; the
//! tests skip, saying so, otherwise). Every task is the real binary running a real SUMO.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::common::*;
use crate::sweep::{metrics_of, run_in, spec_path, write_spec};

/// Starts the local cluster once per test process; `false` (after printing why) when this
/// machine cannot have one.
fn cluster() -> bool {
    static UP: OnceLock<bool> = OnceLock::new();
    *UP.get_or_init(|| {
        let root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
        let apt = Command::new("sh").args(["-c", "command -v apt-get"]).output().is_ok_and(|o| o.status.success());
        if !root || !apt {
            // Straight to stderr, past the test harness's capture, so a passing run shows it.
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "SKIPPED the Slurm tests: they start a local Slurm cluster with scripts/slurm-local.sh, which needs root and apt-get (root: {root}, apt-get: {apt})");
            return false;
        }
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh");
        let t = Instant::now();
        let o = Command::new("bash").arg(&script).arg("start").output().unwrap();
        assert!(o.status.success(), "slurm-local.sh start: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        eprintln!("local Slurm cluster up in {:.1} s", t.elapsed().as_secs_f64());
        true
    })
}

/// `sweep --backend slurm` arguments shared by the tests: our SUMO (the nodes have no other),
/// a scratch directory of the test's own, and a 1 s poll.
fn slurm_sweep<'a>(spec: &'a str, scratch: &'a str) -> Vec<&'a str> {
    vec![
        "--sumo",
        sumo().sumo.to_str().unwrap(),
        "sweep",
        spec,
        "--backend",
        "slurm",
        "--scratch",
        scratch,
        "--poll",
        "1",
    ]
}

fn submissions(out: &Path) -> usize {
    std::fs::read_dir(out.join(".slurm")).map(|rd| rd.count()).unwrap_or(0)
}

fn job_id(out: &Path) -> Option<String> {
    let rd = std::fs::read_dir(out.join(".slurm")).ok()?;
    rd.flatten().find_map(|e| std::fs::read_to_string(e.path().join("job")).ok()).map(|j| j.trim().to_string())
}

#[test]
fn a_four_run_array_matches_a_local_sweep_and_a_second_submission_submits_nothing() {
    if !cluster() {
        return;
    }
    let spec = spec_path("smoke.yaml");
    let spec = spec.to_str().unwrap();
    let dir = tempdir("slurm-array");
    let scratch = dir.join("scratch");
    let t = Instant::now();
    let (code, out, err) = run_in(&dir, &slurm_sweep(spec, scratch.to_str().unwrap()));
    let slurm_time = t.elapsed();
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("submitted job array") && out.contains("(4 tasks)"), "{out}");
    assert!(out.contains("4 runs done now, 0 already done, 0 failed"), "{out}");
    // Each task built its scene in the node-local scratch directory, not the shared cache.
    assert!(std::fs::read_dir(scratch.join("scenes"))
        .unwrap()
        .flatten()
        .any(|e| e.file_name().to_string_lossy().starts_with("A-")));
    let results = dir.join("results/smoke");
    // The same runs as a local sweep of the same spec, and the same report.
    let local = tempdir("slurm-array-local");
    let t = Instant::now();
    let (code, lout, lerr) = run_in(&local, &["sweep", spec, "-j", "2"]);
    let local_time = t.elapsed();
    assert_eq!(code, 0, "{lout}{lerr}");
    eprintln!(
        "4-run smoke spec: slurm array {:.1} s, local sweep -j 2 {:.1} s",
        slurm_time.as_secs_f64(),
        local_time.as_secs_f64()
    );
    assert_eq!(metrics_of(&results), metrics_of(&local.join("results/smoke")));
    for d in [&dir, &local] {
        let (code, o, e) = run_in(d, &["report", spec]);
        assert_eq!(code, 0, "{o}{e}");
    }
    for f in ["report.md", "tables.csv"] {
        let read = |d: &Path| std::fs::read_to_string(d.join("results/smoke/report").join(f)).unwrap();
        assert_eq!(read(&dir), read(&local), "{f}");
    }
    // Everything done: a second submission submits nothing.
    let (code, out, err) = run_in(&dir, &slurm_sweep(spec, scratch.to_str().unwrap()));
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("nothing to submit: 4 of 4 runs done"), "{out}");
    assert_eq!(submissions(&results), 1, "no second array");
    // Status reads the run directories and names the submission.
    let (code, out, _) = run_in(&dir, &["status", spec]);
    assert_eq!(code, 0);
    assert!(out.contains("4 runs in results/smoke: 4 done, 0 running, 0 failed, 0 new, 0 stale"), "{out}");
    assert!(out.contains(&format!("last Slurm submission: job {} (4 tasks)", job_id(&results).unwrap())), "{out}");
}

#[test]
fn a_bad_scene_is_failed_with_slurms_reason_and_the_good_run_is_done() {
    if !cluster() {
        return;
    }
    let dir = tempdir("slurm-bad-scene");
    std::fs::write(dir.join("broken.net.xml"), "this is not a network").unwrap();
    std::fs::write(
        dir.join("broken.sumocfg"),
        r#"<configuration><input><net-file value="broken.net.xml"/></input></configuration>"#,
    )
    .unwrap();
    let spec = write_spec(&dir, "name: f\nscenes: [A, {sumocfg: broken.sumocfg, ego: me}]\nmethods: [scripted-idm]\nepisodes: 1\nmax_steps: 20\noutput: out\n");
    let scratch = dir.join("scratch");
    let (code, out, err) = run_in(&dir, &slurm_sweep(spec.to_str().unwrap(), scratch.to_str().unwrap()));
    assert_eq!(code, 1, "a failed run fails the sweep: {out}\n{err}");
    assert!(out.contains("1 runs done now, 0 already done, 1 failed"), "{out}");
    let job = job_id(&dir.join("out")).unwrap();
    assert!(
        out.contains("FAILED broken-scripted-idm-r0")
            && out.contains("not a SUMO network")
            && out.contains(&format!("slurm: job {job}_1 FAILED (NonZeroExitCode, exit 1:0)")),
        "{out}"
    );
    let runs = brainsad::experiment::run::find_runs(&dir.join("out"));
    let broken = runs.iter().find(|d| d.to_string_lossy().contains("broken")).unwrap();
    let failed = std::fs::read_to_string(broken.join("FAILED")).unwrap();
    assert!(
        failed.starts_with("class: deterministic\nattempts: 1\n")
            && failed.ends_with(&format!("slurm: job {job}_1 FAILED (NonZeroExitCode, exit 1:0)\n")),
        "{failed}"
    );
    assert!(runs.iter().any(|d| d.join("DONE").is_file() && !d.to_string_lossy().contains("broken")));
    let (_, status, _) = run_in(&dir, &["status", spec.to_str().unwrap()]);
    assert!(
        status.contains("1 done, 0 running, 1 failed")
            && status.contains("FAILED broken-scripted-idm-r0: ")
            && status.contains("[slurm: job"),
        "{status}"
    );
}

/// The cache directory a task with `BRAINSAD_CACHE=scratch` builds scene A in.
fn scene_a_lock(scratch: &Path) -> PathBuf {
    let elsewhere = scratch.with_extension("probe");
    let o = bin()
        .env("BRAINSAD_CACHE", &elsewhere)
        .args(["--sumo", sumo().sumo.to_str().unwrap(), "scene", "build", "A"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let built =
        text.lines().next().and_then(|l| l.rsplit(' ').next()).map(PathBuf::from).unwrap_or_else(|| panic!("{text}"));
    let name = built.file_name().unwrap().to_string_lossy().to_string();
    scratch.join("scenes").join(format!("{name}.lock"))
}

#[test]
fn a_task_killed_by_its_time_limit_is_timeout_and_the_retry_completes_it() {
    if !cluster() {
        return;
    }
    let dir = tempdir("slurm-timeout");
    let spec =
        write_spec(&dir, "name: t\nscenes: [A]\nmethods: [scripted-idm]\nepisodes: 1\nmax_steps: 20\noutput: out\n");
    let scratch = dir.join("scratch");
    // The first attempt hangs: its node-local scene cache is locked (as by a stuck process),
    // so Slurm stops it at its 1-minute limit.
    let lock_path = scene_a_lock(&scratch);
    std::fs::create_dir_all(lock_path.parent().unwrap()).unwrap();
    let lock = std::fs::File::create(&lock_path).unwrap();
    lock.lock().unwrap();
    let mut args = slurm_sweep(spec.to_str().unwrap(), scratch.to_str().unwrap());
    args.extend(["--time", "1", "--retries", "1"]);
    let child = bin().current_dir(&dir).args(&args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let out_dir = dir.join("out");
    let failed = loop {
        let f = brainsad::experiment::run::find_runs(&out_dir)
            .first()
            .and_then(|d| std::fs::read_to_string(d.join("FAILED")).ok());
        if let Some(f) = f.filter(|f| f.contains("TIMEOUT")) {
            break f;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    drop(lock); // the retry finds the cache free
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(failed.starts_with("class: transient\n") && failed.contains("TIMEOUT (TimeLimit, exit 0:"), "{failed}");
    assert!(out.contains("retrying A-scripted-idm-r0: slurm: job") && out.contains("TIMEOUT"), "{out}");
    assert_eq!(submissions(&out_dir), 2, "the retry is a second array of the failed index only");
    assert!(out.contains("1 runs done now, 0 already done, 0 failed"), "{out}");
    let run = &brainsad::experiment::run::find_runs(&out_dir)[0];
    assert!(run.join("DONE").is_file() && !run.join("FAILED").exists());
}

#[test]
fn scancel_from_outside_leaves_no_run_marked_done_that_is_not() {
    if !cluster() {
        return;
    }
    let dir = tempdir("slurm-scancel");
    let spec = write_spec(
        &dir,
        "name: c\nscenes: [A]\nmethods: [combo-01-full]\nrounds: 3\nepisodes: 3\nmax_steps: 80\neval_episodes: 1\noutput: out\n\
         agent: {ensemble_size: 2, horizon: 2, candidates: 8, hidden: 32, warmup_steps: 40, batch_size: 16}\n",
    );
    let scratch = dir.join("scratch");
    let mut args = slurm_sweep(spec.to_str().unwrap(), scratch.to_str().unwrap());
    args.extend(["--array-parallelism", "1"]);
    let child = bin().current_dir(&dir).args(&args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let out_dir = dir.join("out");
    // Once the first task is making its run (its log has an episode), cancel the whole array.
    let started = || {
        brainsad::experiment::run::find_runs(&out_dir)
            .iter()
            .any(|d| std::fs::read_to_string(d.join("log.txt")).is_ok_and(|l| l.contains("episode 0 ")))
    };
    while !started() {
        std::thread::sleep(Duration::from_millis(50));
    }
    let job = job_id(&out_dir).unwrap();
    assert!(Command::new("scancel").arg(&job).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(1),
        "cancelled runs are failures of this sweep: {out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let plan: serde_json::Value =
        serde_json::from_str(&run_in(&dir, &["plan", spec.to_str().unwrap(), "--json"]).1).unwrap();
    let mut not_done = 0;
    for r in plan.as_array().unwrap() {
        let d = dir.join(r["dir"].as_str().unwrap());
        if d.join("DONE").is_file() {
            // Marked done: complete, every episode and the metrics there.
            let m: brainsad::experiment::metrics::RunMetrics =
                serde_json::from_str(&std::fs::read_to_string(d.join("metrics.json")).unwrap()).unwrap();
            assert_eq!((m.train.episodes, m.eval.map(|e| e.episodes)), (3, Some(1)), "{}", d.display());
        } else {
            not_done += 1;
            let failed = std::fs::read_to_string(d.join("FAILED"))
                .unwrap_or_else(|_| panic!("{} has no marker: {out}", d.display()));
            assert!(failed.contains(&format!("slurm: job {job}_")) && failed.contains(" CANCELLED ("), "{failed}");
            assert!(!d.join("metrics.json").exists());
        }
    }
    assert!(not_done >= 2, "the pending tasks were cancelled before they ran: {out}");
    assert!(out.contains(&format!("{not_done} failed")), "{out}");
}

#[test]
fn ctrl_c_cancels_exactly_our_jobs_and_leaves_their_runs_to_redo() {
    if !cluster() {
        return;
    }
    let dir = tempdir("slurm-ctrl-c");
    let spec = write_spec(
        &dir,
        "name: i\nscenes: [A]\nmethods: [combo-01-full]\nrounds: 3\nepisodes: 3\nmax_steps: 80\noutput: out\n\
         agent: {ensemble_size: 2, horizon: 2, candidates: 8, hidden: 32, warmup_steps: 40, batch_size: 16}\n",
    );
    // A job of somebody else's, which our Ctrl-C must leave alone (held: it takes no CPU).
    let other =
        Command::new("sbatch").args(["--parsable", "--hold", "--wrap", "sleep 1", "-o", "/dev/null"]).output().unwrap();
    let other = String::from_utf8_lossy(&other.stdout).trim().to_string();
    let scratch = dir.join("scratch");
    // One task at a time, so tasks are still pending when Ctrl-C comes.
    let mut args = slurm_sweep(spec.to_str().unwrap(), scratch.to_str().unwrap());
    args.extend(["--array-parallelism", "1"]);
    let child = bin().current_dir(&dir).args(&args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let out_dir = dir.join("out");
    let started = || {
        brainsad::experiment::run::find_runs(&out_dir)
            .iter()
            .any(|d| std::fs::read_to_string(d.join("log.txt")).is_ok_and(|l| l.contains("episode 0 ")))
    };
    while !started() {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(130), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("interrupted (cancelled runs are left to redo)"), "{out}");
    let job = job_id(&out_dir).unwrap();
    let state = |id: &str| {
        String::from_utf8_lossy(
            &Command::new("squeue").args(["-h", "-t", "all", "-j", id, "-o", "%T"]).output().unwrap().stdout,
        )
        .to_string()
    };
    assert!(state(&job).lines().all(|s| s == "CANCELLED" || s == "COMPLETED"), "{}", state(&job));
    assert_eq!(state(&other).trim(), "PENDING", "not our job");
    let _ = Command::new("scancel").arg(&other).status();
    // Nothing failed, nothing marked done that is not: the next sweep makes them.
    for d in brainsad::experiment::run::find_runs(&out_dir) {
        assert!(!d.join("FAILED").exists(), "{}", d.display());
        assert!(!d.join("DONE").exists() || d.join("metrics.json").is_file());
    }
    let (_, status, _) = run_in(&dir, &["status", spec.to_str().unwrap()]);
    assert!(status.contains(" 0 failed"), "{status}");
}

#[test]
fn shards_split_a_plan_and_run_makes_one_run_by_index_or_id() {
    let dir = tempdir("shards");
    let spec = write_spec(
        &dir,
        "name: s\nscenes: [A]\nmethods: [scripted-idm]\nrounds: 3\nepisodes: 1\nmax_steps: 20\noutput: out\n",
    );
    let spec = spec.to_str().unwrap();
    // Slices 0/2 and 1/2 of three runs: positions 0, 2 and 1.
    for (shard, made) in [("0/2", 2), ("1/2", 1)] {
        let (code, out, err) = run_in(&dir, &["sweep", spec, "-j", "1", "--shard", shard]);
        assert_eq!(code, 0, "{out}{err}");
        assert!(out.contains(&format!("{made} runs done now, 0 already done, 0 failed")), "{shard}: {out}");
    }
    let (_, status, _) = run_in(&dir, &["status", spec]);
    assert!(status.contains("3 runs in out: 3 done"), "{status}");
    // One run by id: already done; by index after removing it: made again.
    let plan: serde_json::Value = serde_json::from_str(&run_in(&dir, &["plan", spec, "--json"]).1).unwrap();
    let (code, out, _) = run_in(&dir, &["run", spec, "--id", plan[1]["id"].as_str().unwrap()]);
    assert_eq!(code, 0, "{out}");
    assert!(out.starts_with("run A-scripted-idm-r1: already done -> out/A-scripted-idm-r1-"), "{out}");
    std::fs::remove_dir_all(dir.join(plan[2]["dir"].as_str().unwrap())).unwrap();
    let (code, out, err) = run_in(&dir, &["run", spec, "--index", "2"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.starts_with("run A-scripted-idm-r2: done -> out/A-scripted-idm-r2-"), "{out}");
    assert!(dir.join(plan[2]["dir"].as_str().unwrap()).join("DONE").is_file());
}

/// The flag errors of `run`, `status` and the backends, snapshotted: each names the flag, the
/// bad value and the fix, with exit code 2.
#[test]
fn backend_flag_errors_snapshot() {
    let dir = tempdir("backend-flags");
    let spec = write_spec(&dir, "name: s\nscenes: [A]\nmethods: [scripted-idm]\nrounds: 2\nepisodes: 1\noutput: out\n");
    let spec = spec.to_str().unwrap();
    let cases: &[&[&str]] = &[
        &["sweep", spec, "--shard", "2/2"],
        &["sweep", spec, "--partition", "cpu"],
        &["sweep", spec, "--backend", "slurm", "-j", "2"],
        &["sweep", spec, "--backend", "slurm", "--poll", "300"],
        &["sweep", spec, "--backend", "slurm", "--array-parallelism", "0"],
        &["run", spec, "--index", "2"],
        &["run", spec, "--id", "nope"],
    ];
    let mut report = String::new();
    for args in cases {
        let (code, out, err) = run_in(&dir, args);
        let shown: Vec<&str> = args.iter().map(|a| if *a == spec { "spec.yaml" } else { a }).collect();
        let err = err.replace(spec, "spec.yaml");
        let first = err.lines().find(|l| l.starts_with("error") || l.starts_with("brainsad: error")).unwrap_or("");
        report += &format!(
            "$ brainsad {}\nexit {code}{}\n{first}\n\n",
            shown.join(" "),
            if out.is_empty() { "" } else { " (with stdout)" }
        );
    }
    assert!(!dir.join("out").exists(), "nothing written");
    crate::sweep::snapshot("backend_errors.txt", &report);
}
