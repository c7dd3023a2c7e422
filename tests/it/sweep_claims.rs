//! Sweeps side by side and interrupted: two sweeps of one spec at once, claims seen by `plan`
//! and respected by `sweep`, a dead claim's run redone, `--only` and `--output`, and Ctrl-C
//! to the whole process group mid-episode. All against real SUMO through the real binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::common::*;
use crate::sweep::{metrics_of, run_in, spec_path, write_spec};

/// The number in "<N> <what>" of a sweep's summary line.
fn count_of(out: &str, what: &str) -> usize {
    let line = out.lines().find(|l| l.starts_with("sweep ")).unwrap_or_else(|| panic!("no summary in {out}"));
    let Some(at) = line.find(what) else { return 0 };
    line[..at].trim_end().rsplit([' ', ':']).next().unwrap().parse().unwrap()
}

fn claims_in(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .map(|rd| rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "claim")).collect())
        .unwrap_or_default()
}

#[test]
fn two_sweeps_of_one_spec_at_once_make_every_run_exactly_once() {
    let spec = spec_path("smoke.yaml");
    let dir = tempdir("two-sweeps");
    let start = || {
        bin()
            .current_dir(&dir)
            .args(["sweep", spec.to_str().unwrap(), "-j", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (first, second) = (start(), start());
    let (first, second) = (first.wait_with_output().unwrap(), second.wait_with_output().unwrap());
    let mut done_now = 0;
    for o in [&first, &second] {
        let out = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(count_of(&out, "failed"), 0, "{out}");
        // Each sweep accounts for all four runs: made, found done, or left to the other.
        assert_eq!(
            count_of(&out, "runs done now")
                + count_of(&out, "already done")
                + count_of(&out, "running in another process"),
            4,
            "{out}"
        );
        done_now += count_of(&out, "runs done now");
    }
    assert_eq!(done_now, 4, "every run made exactly once between the two sweeps");
    let results = dir.join("results/smoke");
    let runs = brainsad::experiment::run::find_runs(&results);
    assert_eq!(runs.len(), 4);
    assert!(runs.iter().all(|d| d.join("DONE").is_file() && !d.join("FAILED").exists()), "{runs:?}");
    assert!(claims_in(&results).is_empty(), "claims are released");
    // The same results as one sweep alone.
    let alone = tempdir("two-sweeps-alone");
    let (code, out, err) = run_in(&alone, &["sweep", spec.to_str().unwrap(), "-j", "2"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_of(&results), metrics_of(&alone.join("results/smoke")));
}

#[test]
fn a_live_claim_is_running_and_skipped_and_a_dead_one_is_redone() {
    let spec = spec_path("smoke.yaml");
    let dir = tempdir("claims");
    let spec = spec.to_str().unwrap();
    let one = ["--only", "method=scripted-idm,round=0", "--output", "elsewhere"];
    let (code, json, err) = run_in(&dir, &[&["plan", spec, "--json"][..], &one].concat());
    assert_eq!(code, 0, "{err}");
    let plan: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(plan.as_array().unwrap().len(), 1, "--only keeps one run");
    let run_dir = dir.join(plan[0]["dir"].as_str().unwrap());
    assert!(run_dir.starts_with(dir.join("elsewhere")), "--output moves it: {}", run_dir.display());
    // Another process (this test) holds the run, mid-way through it.
    let claim = brainsad::experiment::claim::acquire(&run_dir).unwrap().expect("unclaimed");
    std::fs::create_dir_all(&run_dir).unwrap();
    std::fs::write(run_dir.join("partial"), "mine").unwrap();
    let (_, out, _) = run_in(&dir, &[&["plan", spec][..], &one].concat());
    assert!(
        out.lines().nth(1).unwrap().ends_with("running")
            && out.contains("1 runs in elsewhere: 0 new, 0 done, 0 failed, 1 running, 0 stale"),
        "{out}"
    );
    let (code, out, err) = run_in(&dir, &[&["sweep", spec][..], &one].concat());
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains(
            "0 runs done now, 0 already done, 0 failed, 1 running in another process and skipped -> elsewhere"
        ),
        "{out}"
    );
    assert_eq!(
        std::fs::read_to_string(run_dir.join("partial")).unwrap(),
        "mine",
        "a claimed run's directory is left alone"
    );
    drop(claim);
    // Its claimant died (a pid that has exited, on this host): the run is stale and redone.
    let mut gone = Command::new("true").spawn().unwrap();
    let pid = gone.id();
    gone.wait().unwrap();
    let now = brainsad::experiment::claim::unix_now();
    let dead =
        format!("host: {}\npid: {pid}\nstart: {now}\nheartbeat: {now}\n", brainsad::experiment::claim::this_host());
    std::fs::write(brainsad::experiment::claim::claim_path(&run_dir), dead).unwrap();
    let (_, out, _) = run_in(&dir, &[&["plan", spec][..], &one].concat());
    assert!(out.lines().nth(1).unwrap().ends_with("stale"), "{out}");
    let (code, out, err) = run_in(&dir, &[&["sweep", spec][..], &one].concat());
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("1 runs done now, 0 already done, 0 failed -> elsewhere"), "{out}");
    assert!(run_dir.join("DONE").is_file() && !run_dir.join("partial").exists());
    assert!(claims_in(&dir.join("elsewhere")).is_empty());
    assert!(!dir.join("results").exists(), "nothing in the spec's own output directory");
}

#[test]
fn ctrl_c_to_the_process_group_mid_episode_exits_130_and_keeps_completed_runs() {
    let dir = tempdir("sigint");
    // A fast scripted run first, then a learning run long enough to be signalled mid-episode.
    let spec = write_spec(
        &dir,
        "name: int\nscenes: [A]\nmethods: [scripted-idm, combo-01]\nepisodes: 30\nmax_steps: 300\neval_episodes: 0\nseed: 3\n\
         agent: {ensemble_size: 2, horizon: 2, candidates: 8, hidden: 32, warmup_steps: 40, batch_size: 16}\n",
    );
    let results = dir.join("results/int");
    use std::os::unix::process::CommandExt;
    // Its own process group, as a shell gives a foreground job: the SIGINT below reaches the
    // whole group, as Ctrl-C in a terminal does.
    let child = bin()
        .current_dir(&dir)
        .args(["sweep", spec.to_str().unwrap(), "-j", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap();
    let pgid = child.id();
    let dirs = || brainsad::experiment::run::find_runs(&results);
    // Wait until the scripted run is done and the learning run has played an episode.
    let learning_started = || {
        dirs().iter().any(|d| {
            d.to_string_lossy().contains("combo-01")
                && std::fs::read_to_string(d.join("log.txt")).is_ok_and(|l| l.contains("episode 0 "))
        })
    };
    while !learning_started() {
        std::thread::sleep(Duration::from_millis(50));
    }
    // Its SUMO runs in a process group of its own, so the group's SIGINT does not reach it
    // (SUMO would start "trying to exit gracefully" on it) and the episode ends normally.
    let sumos = children_of(pgid);
    assert!(
        !sumos.is_empty() && sumos.iter().all(|c| c.comm == "sumo" && c.pgrp == c.pid && c.pgrp != pgid),
        "{sumos:?}"
    );
    assert!(Command::new("kill").args(["-s", "INT", "--", &format!("-{pgid}")]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(130), "{out}\n{err}");
    assert!(out.contains("1 runs done now, 0 already done, 0 failed, interrupted"), "{out}");
    assert!(err.contains("completed runs are kept"), "{err}");
    let runs = dirs();
    let (done, rest): (Vec<&PathBuf>, Vec<&PathBuf>) = runs.iter().partition(|d| d.join("DONE").is_file());
    assert_eq!((done.len(), rest.len()), (1, 1), "{runs:?}");
    assert!(done[0].to_string_lossy().contains("scripted-idm"));
    assert!(!rest[0].join("FAILED").exists(), "an interrupted run is not a failed one");
    // The run's episode ended normally: no failed attempt.
    let log = std::fs::read_to_string(rest[0].join("log.txt")).unwrap();
    assert!(!log.contains("failed"), "{log}");
    assert!(claims_in(&results).is_empty(), "the interrupted run's claim is released");
    let (_, plan, _) = run_in(&dir, &["plan", spec.to_str().unwrap()]);
    assert!(plan.contains("2 runs in results/int: 0 new, 1 done, 0 failed, 0 running, 1 stale"), "{plan}");
}

/// Kills the sweep's SUMO once a run (not an old failed one) has finished an episode.
fn kill_sumo_mid_run(sweep_pid: u32, results: &Path) {
    let started = || {
        brainsad::experiment::run::find_runs(results).iter().any(|d| {
            !d.join("FAILED").exists()
                && std::fs::read_to_string(d.join("log.txt")).is_ok_and(|l| l.contains("episode 0 "))
        })
    };
    while !started() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let sumos: Vec<u32> = children_of(sweep_pid).into_iter().filter(|c| c.comm == "sumo").map(|c| c.pid).collect();
    assert_eq!(sumos.len(), 1, "one run, one SUMO");
    assert!(Command::new("kill").args(["-9", &sumos[0].to_string()]).status().unwrap().success());
}

#[test]
fn a_sumo_crash_is_transient_retried_and_recorded_with_its_class() {
    let dir = tempdir("transient");
    let spec = write_spec(
        &dir,
        "name: tr\nscenes: [A]\nmethods: [scripted-idm]\nepisodes: 40\nmax_steps: 300\neval_episodes: 0\n",
    );
    let results = dir.join("results/tr");
    let sweep = |extra: &[&str]| {
        bin()
            .current_dir(&dir)
            .args(["sweep", spec.to_str().unwrap(), "-j", "1"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // No retries: the crash is recorded, as a transient failure, with SUMO's lost connection.
    let child = sweep(&["--retries", "0"]);
    kill_sumo_mid_run(child.id(), &results);
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("(transient failure, 1 attempt)"), "{out}");
    let run = &brainsad::experiment::run::find_runs(&results)[0];
    let failed = std::fs::read_to_string(run.join("FAILED")).unwrap();
    assert!(
        failed.starts_with("class: transient\nattempts: 1\n") && failed.contains("connection to SUMO lost"),
        "{failed}"
    );
    // The log's last lines: the episodes before the crash, then the error.
    assert!(failed.contains("episode 0 seed") && failed.contains("attempt 1 failed (transient)"), "{failed}");
    // One retry: the second attempt, on a fresh SUMO, completes the run.
    let child = sweep(&["--rerun-failed", "--retries", "1"]);
    kill_sumo_mid_run(child.id(), &results);
    let o = child.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(out.contains("1 runs done now, 0 already done, 0 failed"), "{out}");
    assert!(run.join("DONE").is_file() && !run.join("FAILED").exists());
}
