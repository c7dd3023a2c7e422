//! `brainsad plan` and `brainsad sweep`: a spec's runs with their status, and running the ones
//! not done, in parallel (one SUMO per run), with progress bars, retries, a failure summary,
//! and a clean stop on Ctrl-C that loses no completed run.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::run::{self, Status};
use crate::experiment::spec::{self, RunSpec};

#[derive(Debug, Clone)]
pub struct PlanOptions {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// Print the plan as JSON.
    pub json: bool,
    pub select: Selection,
}

#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// Runs in parallel (default: the number of cores).
    pub jobs: Option<usize>,
    /// Also redo runs recorded as failed.
    pub rerun_failed: bool,
    /// Stop the sweep at the first run that fails for good (exit code 1).
    pub fail_fast: bool,
    /// Retries of a run failing for a transient reason (SUMO crashed, lost the connection or
    /// did not start; a file system error) before it is recorded as failed. Deterministic
    /// failures (a bad scene, a non-finite loss) are never retried.
    pub retries: u32,
    /// Only the i-th of n disjoint slices of the plan (0 <= i < n): the runs at plan positions
    /// i, i + n, i + 2n, ... For any scheduler: a cron job, a Kubernetes indexed Job, GNU parallel.
    pub shard: Option<Shard>,
    /// Where the runs run: `local` (this machine, -j at once) or `slurm` (one job array).
    pub backend: Backend,
    pub slurm: crate::experiment::slurm::SlurmOptions,
    /// Also stream every running run to a Rerun viewer as it trains, one recording per run
    /// (start the viewer first: `brainsad view --live`; default address: the viewer's own).
    pub live: Option<String>,
    pub select: Selection,
}

/// Where a sweep's runs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Local,
    Slurm,
}

/// `--shard i/n`: slice `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Does plan position `k` belong to this slice? Slices are strided (k mod n), so each gets
    /// every scene and method in turn: with 10 runs and n = 3, slice 0 has 0, 3, 6, 9.
    pub fn keeps(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

/// Parses `--shard i/n`.
pub fn parse_shard(s: &str) -> std::result::Result<Shard, String> {
    let bad = || format!("`{s}`: expected i/n with 0 <= i < n, e.g. --shard 0/4 (the first of four slices)");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (index, count): (usize, usize) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if count == 0 || index >= count {
        return Err(bad());
    }
    Ok(Shard { index, count })
}

/// Where a spec's runs go and which of them a command handles.
#[derive(Debug, Default, Clone)]
pub struct Selection {
    /// The results directory (default: the spec's `output`, else results/<name>).
    pub output: Option<PathBuf>,
    /// Only the runs matching every given key: --only scene=A,method=combo-01,variant=wide,round=0
    /// (a key given twice matches either value: --only scene=A,scene=B).
    pub only: Vec<String>,
}

/// A key of `--only`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnlyKey {
    Scene,
    Method,
    Variant,
    Round,
}

const ONLY_KEYS: &[(&str, OnlyKey)] =
    &[("scene", OnlyKey::Scene), ("method", OnlyKey::Method), ("variant", OnlyKey::Variant), ("round", OnlyKey::Round)];

/// Parses `--only`'s `key=value` items.
pub fn parse_only(items: &[String]) -> Result<Vec<(OnlyKey, String)>> {
    let keys: Vec<&str> = ONLY_KEYS.iter().map(|(k, _)| *k).collect();
    let mut out = Vec::new();
    for item in items.iter().map(|i| i.trim()).filter(|i| !i.is_empty()) {
        let Some((k, v)) = item.split_once('=') else {
            return Err(Error::Flag(format!(
                "--only {item}: expected key=value with a key of {keys:?}, e.g. --only scene=A,method=combo-01"
            )));
        };
        let Some((_, key)) = ONLY_KEYS.iter().find(|(name, _)| *name == k.trim()) else {
            let hint = spec::nearest(k.trim(), keys.iter().copied())
                .map(|n| format!(" (did you mean `{n}`?)"))
                .unwrap_or_default();
            return Err(Error::Flag(format!("--only {item}: unknown key `{}`{hint}; keys are {keys:?}", k.trim())));
        };
        if *key == OnlyKey::Round && v.trim().parse::<u32>().is_err() {
            return Err(Error::Flag(format!("--only {item}: a round is a number (0 is the first)")));
        }
        out.push((*key, v.trim().to_string()));
    }
    Ok(out)
}

/// Does `run` pass the filters? Every key given must match one of its values; scenes match
/// case-insensitively, methods by any name `methods:` accepts (`combo-01`, `combo-01-full`).
pub fn only_matches(filters: &[(OnlyKey, String)], run: &RunSpec) -> bool {
    ONLY_KEYS.iter().all(|(_, key)| {
        let values: Vec<&str> = filters.iter().filter(|(k, _)| k == key).map(|(_, v)| v.as_str()).collect();
        values.is_empty()
            || values.iter().any(|v| match key {
                OnlyKey::Scene => run.scene.label().eq_ignore_ascii_case(v),
                OnlyKey::Method => spec::parse_method(v).as_ref() == Some(&run.method),
                OnlyKey::Variant => run.variant == *v,
                OnlyKey::Round => v.parse::<u32>().ok() == Some(run.round),
            })
    })
}

#[derive(Debug, Serialize)]
pub struct PlannedRun {
    pub id: String,
    pub dir: PathBuf,
    pub scene: String,
    pub method: String,
    pub variant: String,
    pub round: u32,
    pub seed: u64,
    pub episodes: u32,
    pub status: Status,
    /// Upper bound of the environment steps (episodes x step cap).
    pub max_env_steps: u64,
    /// For a done run made by other code: another commit, a dirty tree, older metrics.
    pub notes: Vec<String>,
    #[serde(skip)]
    pub run: RunSpec,
}

/// The spec's runs (those `select` keeps), their directories and status.
pub fn plan_runs(spec_path: &Path, select: &Selection) -> Result<(PathBuf, Vec<PlannedRun>)> {
    let filters = parse_only(&select.only)?;
    let (spec, runs) = spec::load(spec_path)?;
    let out = select.output.clone().unwrap_or_else(|| spec::output_dir(&spec));
    let mut seen = std::collections::HashSet::new();
    let mut planned = Vec::new();
    let total = runs.len();
    for r in runs {
        if !only_matches(&filters, &r) {
            continue;
        }
        let dir = out.join(r.dir_name());
        if !seen.insert(dir.clone()) {
            continue; // the same run listed twice (e.g. through includes)
        }
        // Environment steps: the cap counts 0.1 s simulation steps, a step holds `action_repeat`.
        let cap = r
            .max_steps
            .unwrap_or_else(|| crate::scene::builtin(&r.scene_arg).map(|s| s.max_steps).unwrap_or(600))
            .div_ceil(r.action_repeat.max(1)) as u64;
        let notes = if run::status(&dir) == Status::Done {
            crate::experiment::provenance::Origin::of(&dir).notes()
        } else {
            Vec::new()
        };
        planned.push(PlannedRun {
            id: r.id(),
            status: run::status(&dir),
            dir,
            scene: r.scene.label(),
            method: r.method.label(),
            variant: r.variant.clone(),
            round: r.round,
            seed: r.seed,
            episodes: r.episodes,
            max_env_steps: cap * r.episodes as u64,
            notes,
            run: r,
        });
    }
    if planned.is_empty() && !filters.is_empty() {
        return Err(Error::Flag(format!(
            "--only {}: matches none of the spec's {total} runs (see `brainsad plan {}`)",
            select.only.join(","),
            spec_path.display()
        )));
    }
    Ok((out, planned))
}

/// Writes `text` to stdout; a closed pipe (`brainsad plan | head`) ends the output quietly.
pub(crate) fn print_quietly(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Error::io(Path::new("<stdout>"), e)),
        _ => Ok(()),
    }
}

pub fn plan(args: &PlanOptions) -> Result<()> {
    let (out, runs) = plan_runs(&args.spec, &args.select)?;
    if args.json {
        return print_quietly(&format!("{}\n", serde_json::to_string_pretty(&runs).expect("plan serialises")));
    }
    let mut text =
        format!("{:<12} {:<8} {:<30} {:<10} {:>5} {:>6} status\n", "id", "scene", "method", "variant", "round", "seed");
    for r in &runs {
        let notes = if r.notes.is_empty() { String::new() } else { format!(" ({})", r.notes.join(", ")) };
        text += &format!(
            "{:<12} {:<8} {:<30} {:<10} {:>5} {:>6} {}{notes}\n",
            r.id,
            r.scene,
            r.method,
            r.variant,
            r.round,
            r.seed,
            r.status.as_str()
        );
    }
    let flagged = runs.iter().filter(|r| !r.notes.is_empty()).count();
    if flagged > 0 {
        text += &format!(
            "{flagged} done run(s) flagged (another commit than this binary's {}, a dirty tree, or older metrics): see the notes\n",
            crate::experiment::provenance::short(crate::experiment::provenance::BUILD_COMMIT)
        );
    }
    let count = |s: Status| runs.iter().filter(|r| r.status == s).count();
    let todo: u64 = runs.iter().filter(|r| r.status != Status::Done).map(|r| r.max_env_steps).sum();
    text += &format!(
        "{} runs in {}: {} new, {} done, {} failed, {} running, {} stale; at most {} environment steps to go\n",
        runs.len(),
        out.display(),
        count(Status::New),
        count(Status::Done),
        count(Status::Failed),
        count(Status::Running),
        count(Status::Stale),
        todo
    );
    print_quietly(&text)
}

/// The runs of slice `shard` of a plan.
pub fn shard_of(planned: Vec<PlannedRun>, shard: Shard) -> Vec<PlannedRun> {
    planned.into_iter().enumerate().filter(|(k, _)| shard.keeps(*k)).map(|(_, r)| r).collect()
}

/// What a sweep ended with.
#[derive(Debug, Default)]
pub struct SweepSummary {
    pub done: usize,
    /// Done before this sweep, or by another process while it ran.
    pub skipped: usize,
    /// Claimed by another live process when this sweep came to them.
    pub running_elsewhere: usize,
    pub failed: Vec<(String, String)>,
    /// Stopped by Ctrl-C before every run was handled.
    pub interrupted: bool,
}

/// How one run of the sweep ended.
#[derive(Debug)]
pub enum Outcome {
    Done,
    /// Finished by another process between the plan and the claim.
    DoneElsewhere,
    /// Failed for good in another process between the plan and the claim.
    FailedElsewhere,
    RunningElsewhere,
    Failed(String),
    Interrupted,
}

/// The rayon threads each run uses for its matmuls, whatever `--jobs` is: RAYON_NUM_THREADS
/// when it is set (a Slurm task sets it to its CPUs), else 1. At this agent's shapes a second
/// thread waits more than it helps: on 2 idle cores a FULL run at the default sizes took 21.5
/// ms a step with 2 threads (the cores / jobs rule's share at -j 1) and 13 ms with one while a
/// second run shared the machine, with the same results (docs/performance.md, "Runs in
/// parallel"). The command line sets it once, before any pool starts.
pub fn matmul_threads() -> usize {
    std::env::var("RAYON_NUM_THREADS").ok().and_then(|v| v.parse().ok()).filter(|n: &usize| *n > 0).unwrap_or(1)
}

pub fn sweep(
    args: &SweepOptions,
    sumo_flag: Option<&Path>,
    stop_signal: &crate::experiment::Stop,
) -> Result<SweepSummary> {
    if args.backend == Backend::Slurm {
        return crate::experiment::slurm::sweep(args, sumo_flag, stop_signal);
    }
    crate::experiment::slurm::reject_slurm_flags(&args.slurm)?;
    let (out, mut planned) = plan_runs(&args.spec, &args.select)?;
    if let Some(shard) = args.shard {
        planned = shard_of(planned, shard);
    }
    let sumo = crate::env::sumo::locate(sumo_flag)?;
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let todo: Vec<&PlannedRun> = planned
        .iter()
        .filter(|r| match r.status {
            Status::Done => false,
            Status::Failed => args.rerun_failed,
            // Claimed now; tried anyway, since the claim may be released by the time we get
            // there (then the run is found done, or taken over if its claimant died).
            Status::Running | Status::New | Status::Stale => true,
        })
        .collect();
    let already_done = planned.iter().filter(|r| r.status == Status::Done).count();
    let skipped_failed = planned.len() - todo.len() - already_done;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2);
    let jobs = args.jobs.unwrap_or(cores).max(1);
    // `stop`: no new runs, and running ones end after their episode (Ctrl-C or --fail-fast);
    // `interrupted`: it was Ctrl-C.
    let (stop, interrupted) = (&*stop_signal.requested, &*stop_signal.interrupted);
    let bars = MultiProgress::new();
    let main = bars.add(ProgressBar::new(todo.len() as u64));
    main.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} runs, {msg} ETA {eta}")
            .expect("template")
            .progress_chars("=> "),
    );
    main.set_prefix(format!("sweep {}", args.spec.display()));
    let running = AtomicUsize::new(0);
    let outcomes = Mutex::new(Vec::new());
    let failures = AtomicUsize::new(0);
    let update_main = |main: &ProgressBar| {
        main.set_message(format!(
            "{} running, {} failed",
            running.load(Ordering::SeqCst),
            failures.load(Ordering::SeqCst)
        ));
    };
    // `jobs` worker threads taking the runs in order. Not rayon tasks: a worker waiting inside
    // a run's own rayon work (candle, polars) would steal and start another run, breaking -j.
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(todo.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(r) = todo.get(i) else { return };
                if stop.load(Ordering::SeqCst) {
                    return;
                }
                running.fetch_add(1, Ordering::SeqCst);
                update_main(&main);
                let outcome = match one_run(r, args, &sumo, &bars, stop) {
                    Ok(o) => o,
                    Err(e) => Outcome::Failed(format!("claiming the run: {e}")),
                };
                running.fetch_sub(1, Ordering::SeqCst);
                if let Outcome::Failed(_) = &outcome {
                    failures.fetch_add(1, Ordering::SeqCst);
                    if args.fail_fast {
                        stop.store(true, Ordering::SeqCst);
                    }
                }
                outcomes.lock().unwrap().push((r.run.slug(), outcome));
                main.inc(1);
                update_main(&main);
            });
        }
    });
    main.finish_and_clear();
    let mut summary = SweepSummary { skipped: already_done, ..SweepSummary::default() };
    let outcomes = outcomes.into_inner().unwrap();
    let mut failed_elsewhere = 0;
    for (slug, o) in outcomes.iter() {
        match o {
            Outcome::Done => summary.done += 1,
            Outcome::DoneElsewhere => summary.skipped += 1,
            Outcome::FailedElsewhere => failed_elsewhere += 1,
            Outcome::RunningElsewhere => summary.running_elsewhere += 1,
            Outcome::Failed(reason) => summary.failed.push((slug.clone(), reason.clone())),
            Outcome::Interrupted => {}
        }
    }
    summary.interrupted = interrupted.load(Ordering::SeqCst)
        && (outcomes.len() < todo.len() || outcomes.iter().any(|(_, o)| matches!(o, Outcome::Interrupted)));
    let fail_fast_stop = args.fail_fast && !summary.failed.is_empty() && outcomes.len() < todo.len();
    println!(
        "sweep {}: {} runs done now, {} already done, {} failed{}{}{}{} -> {}",
        args.spec.display(),
        summary.done,
        summary.skipped,
        summary.failed.len(),
        match skipped_failed + failed_elsewhere {
            0 => String::new(),
            n => format!(", {n} failed earlier and skipped (--rerun-failed redoes them)"),
        },
        if summary.running_elsewhere > 0 {
            format!(", {} running in another process and skipped", summary.running_elsewhere)
        } else {
            String::new()
        },
        if summary.interrupted { ", interrupted" } else { "" },
        if fail_fast_stop { ", stopped by --fail-fast" } else { "" },
        out.display()
    );
    for (slug, reason) in &summary.failed {
        println!("  FAILED {slug}: {reason}");
    }
    Ok(summary)
}

/// One run of the sweep with its progress bar.
fn one_run(
    r: &PlannedRun,
    args: &SweepOptions,
    sumo: &crate::env::sumo::Sumo,
    bars: &MultiProgress,
    stop: &AtomicBool,
) -> Result<Outcome> {
    let bar = bars.add(ProgressBar::new(r.episodes as u64));
    bar.set_style(ProgressStyle::with_template("  {prefix:40} episode {pos}/{len} {msg}").expect("template"));
    bar.set_prefix(r.run.slug());
    bar.enable_steady_tick(Duration::from_millis(500));
    let progress = |k: u32, _n: u32, sr: f64| {
        bar.set_position(k as u64);
        bar.set_message(format!("SR {:.0}%", 100.0 * sr));
    };
    let retry_note = |attempt: u32, e: &Error| bar.set_message(format!("retry {attempt} after: {e}"));
    let outcome = make_run(
        r,
        RunPolicy { retries: args.retries, rerun_failed: args.rerun_failed, live: args.live.clone() },
        sumo,
        &progress,
        &retry_note,
        stop,
    );
    bar.finish_and_clear();
    outcome
}

/// What [`make_run`] may redo.
#[derive(Debug, Clone)]
pub struct RunPolicy {
    /// Retries of transient failures.
    pub retries: u32,
    /// Redo a run recorded as failed.
    pub rerun_failed: bool,
    /// Stream the run to this viewer as it trains (`sweep --live`).
    pub live: Option<String>,
}

/// The claim protocol around one run, for every backend: claims the run, checks `DONE` and
/// `FAILED` again, makes it, retries transient failures up to `policy.retries` times, records
/// a failure for good in `FAILED` (class, attempts, reason, the log's last lines), and releases
/// the claim after `DONE` or `FAILED` is written (or on a stop, leaving the run to redo).
pub fn make_run(
    r: &PlannedRun,
    policy: RunPolicy,
    sumo: &crate::env::sumo::Sumo,
    progress: run::Progress,
    retry_note: &dyn Fn(u32, &Error),
    stop: &AtomicBool,
) -> Result<Outcome> {
    let Some(claim) = crate::experiment::claim::acquire(&r.dir)? else {
        return Ok(Outcome::RunningElsewhere);
    };
    // Another sweep may have finished (or failed) the run since the plan was made.
    match run::status(&r.dir) {
        Status::Done => return Ok(Outcome::DoneElsewhere),
        Status::Failed if !policy.rerun_failed || r.status != Status::Failed => return Ok(Outcome::FailedElsewhere),
        _ => {}
    }
    let mut attempts = 0;
    let outcome = loop {
        attempts += 1;
        let e = match run::execute(&r.run, &r.dir, sumo, progress, stop, policy.live.as_deref()) {
            Ok(()) => break Outcome::Done,
            Err(e) => e,
        };
        if matches!(e, Error::Interrupted) {
            break Outcome::Interrupted;
        }
        let class = run::failure_class(&e);
        log_error(&r.dir, attempts, class, &e);
        // An error once the sweep is stopping (e.g. a SUMO killed by the same Ctrl-C) is the
        // stop, not a failure of the run.
        if stop.load(Ordering::SeqCst) {
            break Outcome::Interrupted;
        }
        if class == run::FailureClass::Transient && attempts <= policy.retries {
            retry_note(attempts, &e);
            continue;
        }
        let reason =
            format!("{e} ({} failure, {attempts} attempt{})", class.as_str(), if attempts == 1 { "" } else { "s" });
        let _ = run::write_failed(&r.dir, class, attempts, &e.to_string());
        break Outcome::Failed(reason);
    };
    drop(claim); // after DONE / FAILED
    Ok(outcome)
}

/// Appends a failed attempt's error to the run's log, so `FAILED`'s log lines end with it.
fn log_error(dir: &Path, attempt: u32, class: run::FailureClass, e: &Error) {
    use std::io::Write;
    if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("log.txt")) {
        let _ = writeln!(f, "attempt {attempt} failed ({}): {e}", class.as_str());
    }
}
