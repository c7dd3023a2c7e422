//! The Slurm backend of `brainsad sweep --backend slurm`: writes a manifest of the runs still to
//! do, submits ONE job array for them (`sbatch --parsable --array=0-(n-1)%N`) whose task k runs
//! `brainsad run SPEC --manifest M --index k`, polls `squeue` (never `sacct`: clusters without
//! accounting storage have none) until every task has left the queue, and ends with a local
//! sweep's summary. The run directories are the ground truth; Slurm's states only explain
//! failures: a task that ended TIMEOUT, OUT_OF_MEMORY, NODE_FAIL, CANCELLED, with a non-zero exit
//! or without leaving a marker (lost) gets `FAILED` with Slurm's reason (a `slurm:` line added
//! to the task's own `FAILED`). `--retries` resubmits only the runs Slurm ended for a transient
//! reason; Ctrl-C cancels exactly the job ids this sweep submitted. Each submission's files
//! (manifest, batch script, job id, task logs) are kept in `<output>/.slurm/<stamp>/`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use crate::error::{Error, Result};
use crate::experiment::run::{self, FailureClass, Status};
use crate::experiment::sweep::{PlannedRun, SweepOptions, SweepSummary};

/// Flags of the Slurm backend (`sweep --backend slurm`).
#[derive(Debug, Default, Clone)]
pub struct SlurmOptions {
    /// The partition (sbatch --partition).
    pub partition: Option<String>,
    /// Each task's time limit (sbatch --time: minutes, or [D-]HH:MM:SS).
    pub time: Option<String>,
    /// Memory per CPU (sbatch --mem-per-cpu, e.g. 2G).
    pub mem_per_cpu: Option<String>,
    /// At most N tasks of the array at once (the array's %N).
    pub array_parallelism: Option<usize>,
    /// One more argument for sbatch, as is (repeat it: --sbatch-arg=--account=lab --sbatch-arg=--qos=low).
    pub sbatch_args: Vec<String>,
    /// Submit and return; `brainsad status SPEC` shows the progress later.
    pub no_wait: bool,
    /// The node-local directory each task builds its scene cache (and, without SUMO on the node,
    /// its SUMO install) in; default `${TMPDIR:-/tmp}/brainsad-$USER` on the node.
    pub scratch: Option<PathBuf>,
    /// Seconds between two squeue polls (well under Slurm's MinJobAge, 300 s by default, after
    /// which finished tasks vanish from squeue).
    pub poll: Option<u64>,
}

/// With the local backend, a Slurm flag is a mistake worth saying.
pub fn reject_slurm_flags(a: &SlurmOptions) -> Result<()> {
    let given = [
        ("--partition", a.partition.is_some()),
        ("--time", a.time.is_some()),
        ("--mem-per-cpu", a.mem_per_cpu.is_some()),
        ("--array-parallelism", a.array_parallelism.is_some()),
        ("--sbatch-arg", !a.sbatch_args.is_empty()),
        ("--no-wait", a.no_wait),
        ("--scratch", a.scratch.is_some()),
        ("--poll", a.poll.is_some()),
    ];
    match given.iter().find(|(_, set)| *set) {
        Some((flag, _)) => {
            Err(Error::Flag(format!("{flag} is a flag of the Slurm backend: add --backend slurm (or drop {flag})")))
        }
        None => Ok(()),
    }
}

/// One array task as squeue shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskRow {
    pub task: usize,
    pub state: String,
    pub reason: String,
    /// The raw wait status (768 = exit 3; 9 = killed by signal 9).
    pub wait_status: i64,
}

/// Parses `squeue -h -t all -r -j ID -O JobArrayID:40,State:24,Reason:40,exit_code:12`.
/// Rows whose id has no single task number (a pending range `12_[0-3%2]`) are left out: their
/// tasks are pending, as are tasks without a row before they first appear.
pub fn parse_squeue(text: &str) -> Vec<TaskRow> {
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let [id, state, reason, code] = f[..] else { return None };
            let task = id.rsplit_once('_')?.1.parse().ok()?;
            Some(TaskRow {
                task,
                state: state.to_string(),
                reason: reason.to_string(),
                wait_status: code.parse().unwrap_or(0),
            })
        })
        .collect()
}

/// `exit:signal` of a raw wait status, as `scontrol` prints it: 768 is 3:0, 9 is 0:9.
pub fn exit_signal(wait_status: i64) -> String {
    format!("{}:{}", (wait_status >> 8) & 0xff, wait_status & 0x7f)
}

/// Has a task in `state` ended (its processes gone)? COMPLETING, REQUEUED and the like have not.
pub fn is_terminal(state: &str) -> bool {
    matches!(
        state,
        "COMPLETED"
            | "FAILED"
            | "TIMEOUT"
            | "CANCELLED"
            | "OUT_OF_MEMORY"
            | "NODE_FAIL"
            | "BOOT_FAIL"
            | "DEADLINE"
            | "PREEMPTED"
    )
}

/// The class of a failure Slurm ended a task with (no marker of the run's own): a non-zero
/// exit without `FAILED` (the binary missing on the node, a bad flag) repeats; a time limit,
/// memory, a node or a preemption may not.
pub fn slurm_failure_class(state: &str) -> FailureClass {
    match state {
        "FAILED" | "COMPLETED" => FailureClass::Deterministic,
        _ => FailureClass::Transient,
    }
}

/// Whether `--retries` resubmits a run Slurm ended in `state` without a marker: transient ones,
/// except CANCELLED (somebody cancelled it on purpose).
pub fn resubmits(state: &str) -> bool {
    slurm_failure_class(state) == FailureClass::Transient && state != "CANCELLED"
}

/// What Slurm says about task `task` of array `job`: `job 12_3 TIMEOUT (TimeLimit, exit 0:15)`;
/// a task gone from squeue without a marker is `lost`.
pub fn describe(job: &str, task: usize, row: Option<&TaskRow>) -> String {
    match row {
        Some(r) => format!("job {job}_{task} {} ({}, exit {})", r.state, r.reason, exit_signal(r.wait_status)),
        None => format!("job {job}_{task} lost: it left the queue without DONE or FAILED"),
    }
}

/// The state word of [`describe`]'s row (`LOST` when there is none).
fn state_of(row: Option<&TaskRow>) -> &str {
    row.map(|r| r.state.as_str()).unwrap_or("LOST")
}

/// The batch script of a submission: node-local cache, one thread per allocated CPU, then the
/// one run of the task's index.
pub fn batch_script(
    brainsad: &Path,
    sumo: Option<&Path>,
    spec: &Path,
    output: &Path,
    manifest: &Path,
    scratch: Option<&Path>,
    retries: u32,
) -> String {
    let q = |p: &Path| shell_quote(&p.to_string_lossy());
    let cache = match scratch {
        Some(d) => q(d),
        None => "\"${TMPDIR:-/tmp}/brainsad-$(id -un)\"".into(),
    };
    let sumo = sumo.map(|s| format!(" --sumo {}", q(s))).unwrap_or_default();
    format!(
        "#!/bin/bash\n# Written by brainsad sweep --backend slurm: array task k makes the k-th run of the manifest.\n\
         # Node-local scene cache and SUMO install (file locks over NFS are unreliable).\n\
         export BRAINSAD_CACHE={cache}\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
         exec {}{sumo} run {} --output {} --manifest {} --index \"$SLURM_ARRAY_TASK_ID\" --rerun-failed --retries {retries}\n",
        q(brainsad),
        q(spec),
        q(output),
        q(manifest)
    )
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// Runs a Slurm command; its stdout, or an error naming the command and what it said.
fn slurm_cmd(program: &str, args: &[String]) -> Result<String> {
    let out = Command::new(program).args(args).output().map_err(|e| {
        Error::Tool(format!("{program} could not be started ({e}): the Slurm backend needs Slurm's client commands (sbatch, squeue, scancel) on PATH"))
    })?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(Error::Tool(format!("{program} {} failed ({}): {}", args.join(" "), out.status, err.trim())));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The tasks of array `job` squeue still knows; an empty list once the job has aged out.
fn poll(job: &str) -> Result<Vec<TaskRow>> {
    let args =
        ["-h", "-t", "all", "-r", "-j", job, "-O", "JobArrayID:40,State:24,Reason:40,exit_code:12"].map(String::from);
    match slurm_cmd("squeue", &args) {
        Ok(text) => Ok(parse_squeue(&text)),
        Err(Error::Tool(m)) if m.contains("Invalid job id") => Ok(Vec::new()),
        Err(e) => Err(e),
    }
}

/// The directory of a new submission's files, `<output>/.slurm/<unix seconds>-<attempt>`.
fn submission_dir(out: &Path, attempt: u32) -> Result<PathBuf> {
    let dir = out.join(".slurm").join(format!("{}-{attempt}", crate::experiment::claim::unix_now()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    Ok(dir)
}

/// The last submission under `out` ("job 12 (4 tasks), files in DIR"), if any.
pub fn last_submission(out: &Path) -> Option<String> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(out.join(".slurm"))
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("job").is_file())
        .collect();
    dirs.sort_by_key(|p| std::fs::metadata(p.join("job")).and_then(|m| m.modified()).ok());
    let dir = dirs.pop()?;
    let job = std::fs::read_to_string(dir.join("job")).ok()?;
    let tasks = std::fs::read_to_string(dir.join("manifest.txt"))
        .map(|t| crate::experiment::run_one::manifest_ids(&t).len())
        .unwrap_or(0);
    Some(format!("job {} ({tasks} tasks), files in {}", job.trim(), dir.display()))
}

/// Submits one array for `runs`; returns the job id and the submission directory.
fn submit(
    args: &SweepOptions,
    sumo_flag: Option<&Path>,
    out: &Path,
    runs: &[&PlannedRun],
    attempt: u32,
) -> Result<(String, PathBuf)> {
    let cwd = std::env::current_dir().map_err(|e| Error::io(Path::new("."), e))?;
    let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { cwd.join(p) };
    let dir = submission_dir(&abs(out), attempt)?;
    let manifest = dir.join("manifest.txt");
    let mut text = format!(
        "# brainsad manifest: spec {}, output {}; array task k makes the k-th run below\n",
        abs(&args.spec).display(),
        abs(out).display()
    );
    for r in runs {
        text += &format!("{}\n", r.id);
    }
    std::fs::write(&manifest, text).map_err(|e| Error::io(&manifest, e))?;
    let exe = std::env::current_exe().map_err(|e| Error::io(Path::new("brainsad"), e))?;
    let script = dir.join("job.sh");
    let body = batch_script(
        &exe,
        sumo_flag.map(abs).as_deref(),
        &abs(&args.spec),
        &abs(out),
        &manifest,
        args.slurm.scratch.as_deref().map(abs).as_deref(),
        args.retries,
    );
    std::fs::write(&script, body).map_err(|e| Error::io(&script, e))?;
    let s = &args.slurm;
    let mut array = format!("--array=0-{}", runs.len() - 1);
    if let Some(n) = s.array_parallelism {
        array += &format!("%{n}");
    }
    let name = args.spec.file_stem().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let mut sb = vec![
        "--parsable".to_string(),
        array,
        format!("--job-name=brainsad-{name}"),
        format!("--output={}/%A_%a.out", dir.display()),
        "--open-mode=append".into(),
        format!("--chdir={}", cwd.display()),
    ];
    sb.extend(s.partition.iter().map(|p| format!("--partition={p}")));
    sb.extend(s.time.iter().map(|t| format!("--time={t}")));
    sb.extend(s.mem_per_cpu.iter().map(|m| format!("--mem-per-cpu={m}")));
    sb.extend(s.sbatch_args.iter().cloned());
    sb.push(script.to_string_lossy().into_owned());
    let job = slurm_cmd("sbatch", &sb)?.trim().split(';').next().unwrap_or("").to_string();
    if job.is_empty() || !job.chars().all(|c| c.is_ascii_digit()) {
        return Err(Error::Tool(format!("sbatch --parsable printed `{job}`, not a job id")));
    }
    let job_file = dir.join("job");
    std::fs::write(&job_file, format!("{job}\n")).map_err(|e| Error::io(&job_file, e))?;
    Ok((job, dir))
}

/// How a task of the array ended, read from its run directory and squeue.
#[derive(Debug, Clone)]
enum Ended {
    Done,
    /// The run's `FAILED` with Slurm's word; `resubmit` when `--retries` may redo it.
    Failed {
        reason: String,
        resubmit: bool,
    },
    /// Cancelled by our own Ctrl-C: left to redo, not failed.
    Stopped,
}

/// Records Slurm's word on task `task`'s run: a `slurm:` line added to the task's own `FAILED`,
/// or a `FAILED` of its own when the task left none.
fn record(r: &PlannedRun, job: &str, task: usize, row: Option<&TaskRow>, log: &Path) -> Result<Ended> {
    let said = describe(job, task, row);
    let path = r.dir.join(run::FAILED);
    if let Ok(text) = std::fs::read_to_string(&path) {
        let reason = crate::experiment::run_one::failed_reason(&text);
        if !text.contains("\nslurm: ") {
            run::write_marker(&r.dir, run::FAILED, &format!("{text}slurm: {said}\n"))?;
        }
        return Ok(Ended::Failed { reason: format!("{reason} [slurm: {said}]"), resubmit: false });
    }
    let state = state_of(row);
    let class = slurm_failure_class(state);
    let reason =
        if log.is_file() { format!("slurm: {said}; task log {}", log.display()) } else { format!("slurm: {said}") };
    run::write_failed(&r.dir, class, 1, &reason)?;
    // The task's own output (a shell error when brainsad could not even start on the node).
    let task_log = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = task_log.lines().collect();
    let tail = lines[lines.len().saturating_sub(run::FAILED_LOG_LINES)..].join("\n");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let text =
        if tail.is_empty() { text } else { format!("{text}\nlast lines of the task log {}:\n{tail}\n", log.display()) };
    run::write_marker(&r.dir, run::FAILED, &format!("{text}slurm: {said}\n"))?;
    Ok(Ended::Failed { reason: format!("{reason} ({} failure)", class.as_str()), resubmit: resubmits(state) })
}

/// Waits for every task of array `job` (task k makes `runs[k]`) to end; `stop` (Ctrl-C) cancels
/// the arrays of `ours` and waits for the tasks to go.
fn follow(
    job: &str,
    dir: &Path,
    runs: &[&PlannedRun],
    every: Duration,
    stop: &AtomicBool,
    ours: &[String],
    bar: &ProgressBar,
) -> Result<Vec<Ended>> {
    let mut ended: Vec<Option<Ended>> = vec![None; runs.len()];
    let mut cancelled_at: Option<Instant> = None;
    let mut squeue_errors = 0u32;
    loop {
        if stop.load(Ordering::SeqCst) && cancelled_at.is_none() {
            bar.println(format!("brainsad: cancelling job(s) {}", ours.join(" ")));
            slurm_cmd("scancel", ours)?;
            cancelled_at = Some(Instant::now());
        }
        // squeue can time out on a busy controller: tolerated for a minute of polls.
        let rows = match poll(job) {
            Ok(rows) => {
                squeue_errors = 0;
                rows
            }
            Err(e) if squeue_errors * every < Duration::from_secs(60) => {
                squeue_errors += 1;
                bar.println(format!("brainsad: squeue failed ({e}); trying again in {} s", every.as_secs()));
                std::thread::sleep(every);
                continue;
            }
            Err(e) => return Err(e),
        };
        let mut running = 0;
        for (k, r) in runs.iter().enumerate() {
            if ended[k].is_some() {
                continue;
            }
            let row = rows.iter().find(|t| t.task == k);
            let left = row.is_none_or(|t| is_terminal(&t.state));
            // A task Slurm has let go of holds no live claim; one on another node may take up
            // to claim::STALE_AFTER to look dead, and is waited for.
            let claim_live = run::status(&r.dir) == Status::Running;
            ended[k] = match run::status(&r.dir) {
                Status::Done => Some(Ended::Done),
                _ if !left || claim_live => None,
                // Never seen, never ran: a task squeue has not listed yet.
                _ if row.is_none()
                    && cancelled_at.is_none()
                    && !r.dir.exists()
                    && rows.iter().any(|t| !is_terminal(&t.state)) =>
                {
                    None
                }
                _ if cancelled_at.is_some()
                    && row.is_none_or(|t| t.state == "CANCELLED")
                    && !r.dir.join(run::FAILED).exists() =>
                {
                    Some(Ended::Stopped)
                }
                _ => Some(record(r, job, k, row, &dir.join(format!("{job}_{k}.out")))?),
            };
            running += (row.is_some_and(|t| t.state == "RUNNING") && ended[k].is_none()) as u64;
        }
        let finished = ended.iter().filter(|e| e.is_some()).count();
        let failed = ended.iter().filter(|e| matches!(e, Some(Ended::Failed { .. }))).count();
        bar.set_position(finished as u64);
        bar.set_message(format!("{running} running, {failed} failed"));
        if finished == runs.len() {
            return Ok(ended.into_iter().map(|e| e.expect("every task ended")).collect());
        }
        if cancelled_at.is_some_and(|t| t.elapsed() > Duration::from_secs(120)) {
            return Err(Error::Tool(format!(
                "job(s) {} still in the queue 120 s after scancel; see squeue",
                ours.join(" ")
            )));
        }
        let until = Instant::now() + every;
        while Instant::now() < until && (cancelled_at.is_some() || !stop.load(Ordering::SeqCst)) {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// `brainsad sweep --backend slurm`.
pub fn sweep(
    args: &SweepOptions,
    sumo_flag: Option<&Path>,
    stop_signal: &crate::experiment::Stop,
) -> Result<SweepSummary> {
    if args.jobs.is_some() || args.fail_fast {
        return Err(Error::Flag(
            "-j and --fail-fast are flags of the local backend; with --backend slurm use --array-parallelism N".into(),
        ));
    }
    if args.slurm.array_parallelism == Some(0) {
        return Err(Error::Flag("--array-parallelism 0: at least 1 task at once".into()));
    }
    let every = Duration::from_secs(args.slurm.poll.unwrap_or(5).max(1));
    if every >= Duration::from_secs(300) {
        return Err(Error::Flag(format!(
            "--poll {}: keep it well under Slurm's MinJobAge (300 s), after which finished tasks vanish from squeue",
            every.as_secs()
        )));
    }
    let (out, mut planned) = crate::experiment::sweep::plan_runs(&args.spec, &args.select)?;
    if let Some(shard) = args.shard {
        planned = crate::experiment::sweep::shard_of(planned, shard);
    }
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let already_done = planned.iter().filter(|r| r.status == Status::Done).count();
    let skipped_failed = planned.iter().filter(|r| r.status == Status::Failed && !args.rerun_failed).count();
    let mut todo: Vec<&PlannedRun> = planned
        .iter()
        .filter(|r| r.status != Status::Done && (r.status != Status::Failed || args.rerun_failed))
        .collect();
    let mut summary = SweepSummary { skipped: already_done, ..SweepSummary::default() };
    let spec = args.spec.display();
    if todo.is_empty() {
        println!("sweep {spec}: nothing to submit: {already_done} of {} runs done, {skipped_failed} failed (--rerun-failed redoes them) -> {}", planned.len(), out.display());
        return Ok(summary);
    }
    let stop = &*stop_signal.requested;
    let mut ours: Vec<String> = Vec::new();
    let mut attempt = 0;
    loop {
        let (job, dir) = submit(args, sumo_flag, &out, &todo, attempt)?;
        ours.push(job.clone());
        println!("sweep {spec}: submitted job array {job} ({} tasks), files in {}", todo.len(), dir.display());
        if args.slurm.no_wait {
            println!("follow it with `brainsad status {spec}` (or squeue -j {job}); cancel it with scancel {job}");
            return Ok(summary);
        }
        let bar = ProgressBar::new(todo.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} tasks, {msg} ETA {eta}")
                .expect("template")
                .progress_chars("=> "),
        );
        bar.set_prefix(format!("slurm {job}"));
        let ended = follow(&job, &dir, &todo, every, stop, &ours, &bar)?;
        bar.finish_and_clear();
        let mut again = Vec::new();
        for (r, e) in todo.iter().zip(ended) {
            match e {
                Ended::Done => summary.done += 1,
                Ended::Stopped => summary.interrupted = true,
                Ended::Failed { resubmit: true, reason } if attempt < args.retries && !stop.load(Ordering::SeqCst) => {
                    println!("  retrying {}: {reason}", r.run.slug());
                    again.push(*r);
                }
                Ended::Failed { reason, .. } => summary.failed.push((r.run.slug(), reason)),
            }
        }
        if again.is_empty() || stop.load(Ordering::SeqCst) {
            break;
        }
        attempt += 1;
        todo = again;
    }
    summary.interrupted |= stop.load(Ordering::SeqCst);
    println!(
        "sweep {spec}: {} runs done now, {} already done, {} failed{}{} -> {}",
        summary.done,
        summary.skipped,
        summary.failed.len(),
        if skipped_failed > 0 {
            format!(", {skipped_failed} failed earlier and skipped (--rerun-failed redoes them)")
        } else {
            String::new()
        },
        if summary.interrupted { ", interrupted (cancelled runs are left to redo)" } else { "" },
        out.display()
    );
    for (slug, reason) in &summary.failed {
        println!("  FAILED {slug}: {reason}");
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_rows_per_task() {
        // What Slurm 22.05 prints for an array of 3 (one task exited 3) and a pending range.
        let text = "12_2    COMPLETED   None              0\n12_1    FAILED      NonZeroExitCode   768\n13_[0-3%2]  PENDING  None  0\n";
        let rows = parse_squeue(text);
        assert_eq!(rows.len(), 2, "the pending range has no single task");
        assert_eq!(
            rows[1],
            TaskRow { task: 1, state: "FAILED".into(), reason: "NonZeroExitCode".into(), wait_status: 768 }
        );
        // 768 = 3 << 8: exit 3, no signal; 9: killed by SIGKILL; 15 | 0x80 (core) still 0:15.
        assert_eq!(exit_signal(768), "3:0");
        assert_eq!(exit_signal(9), "0:9");
        assert_eq!(exit_signal(15 | 0x80), "0:15");
    }

    #[test]
    fn slurm_states_classified() {
        assert!(
            is_terminal("TIMEOUT") && is_terminal("CANCELLED") && !is_terminal("COMPLETING") && !is_terminal("RUNNING")
        );
        assert_eq!(slurm_failure_class("FAILED"), FailureClass::Deterministic);
        assert!(resubmits("TIMEOUT") && resubmits("NODE_FAIL") && resubmits("OUT_OF_MEMORY") && resubmits("LOST"));
        assert!(!resubmits("CANCELLED") && !resubmits("FAILED"));
        let row = TaskRow { task: 3, state: "TIMEOUT".into(), reason: "TimeLimit".into(), wait_status: 9 };
        assert_eq!(describe("12", 3, Some(&row)), "job 12_3 TIMEOUT (TimeLimit, exit 0:9)");
        assert_eq!(describe("12", 0, None), "job 12_0 lost: it left the queue without DONE or FAILED");
    }

    #[test]
    fn batch_script_quotes_and_uses_node_local_scratch() {
        let s = batch_script(
            Path::new("/opt/b/brainsad"),
            None,
            Path::new("/home/me/it's.yaml"),
            Path::new("/home/me/out"),
            Path::new("/home/me/out/.slurm/1-0/manifest.txt"),
            None,
            1,
        );
        assert!(s.contains("export BRAINSAD_CACHE=\"${TMPDIR:-/tmp}/brainsad-$(id -un)\""), "{s}");
        assert!(s.contains("exec '/opt/b/brainsad' run '/home/me/it'\\''s.yaml' --output '/home/me/out' --manifest '/home/me/out/.slurm/1-0/manifest.txt' --index \"$SLURM_ARRAY_TASK_ID\""), "{s}");
        let s = batch_script(
            Path::new("/b"),
            Some(Path::new("/sumo/bin/sumo")),
            Path::new("/s.yaml"),
            Path::new("/o"),
            Path::new("/m"),
            Some(Path::new("/scratch/x")),
            0,
        );
        assert!(s.contains("BRAINSAD_CACHE='/scratch/x'") && s.contains("'/b' --sumo '/sumo/bin/sumo' run"), "{s}");
    }
}
