//! `brainsad plan` and `brainsad sweep`: a spec's runs with their status, and running the ones
//! not done, in parallel (one SUMO per run), with progress bars, retries, a failure summary,
//! and a clean stop on Ctrl-C that loses no completed run.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::run::{self, Status};
use crate::spec::{self, RunSpec};

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// Print the plan as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// Runs in parallel (default: the number of cores).
    #[arg(short = 'j', long)]
    pub jobs: Option<usize>,
    /// Also redo runs recorded as failed.
    #[arg(long)]
    pub rerun_failed: bool,
    /// Stop the sweep at the first run that fails for good.
    #[arg(long)]
    pub fail_fast: bool,
    /// Retries of a failing run before it is recorded as failed.
    #[arg(long, default_value_t = 1)]
    pub retries: u32,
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

/// The spec's runs, their directories and status.
pub fn plan_runs(spec_path: &Path) -> Result<(PathBuf, Vec<PlannedRun>)> {
    let (spec, runs) = spec::load(spec_path)?;
    let out = spec::output_dir(&spec);
    let mut seen = std::collections::HashSet::new();
    let mut planned = Vec::new();
    for r in runs {
        let dir = out.join(r.dir_name());
        if !seen.insert(dir.clone()) {
            continue; // the same run listed twice (e.g. through includes)
        }
        let cap = r.max_steps.unwrap_or_else(|| {
            crate::scene::builtin(&r.scene_arg).map(|s| s.max_steps).unwrap_or(600)
        }) as u64;
        let notes = if run::status(&dir) == Status::Done { crate::provenance::Origin::of(&dir).notes() } else { Vec::new() };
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
    Ok((out, planned))
}

pub fn plan(args: &PlanArgs) -> Result<()> {
    let (out, runs) = plan_runs(&args.spec)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&runs).expect("plan serialises"));
        return Ok(());
    }
    println!("{:<12} {:<8} {:<30} {:<10} {:>5} {:>6} status", "id", "scene", "method", "variant", "round", "seed");
    for r in &runs {
        let notes = if r.notes.is_empty() { String::new() } else { format!(" ({})", r.notes.join(", ")) };
        println!("{:<12} {:<8} {:<30} {:<10} {:>5} {:>6} {}{notes}", r.id, r.scene, r.method, r.variant, r.round, r.seed, r.status.as_str());
    }
    let flagged = runs.iter().filter(|r| !r.notes.is_empty()).count();
    if flagged > 0 {
        println!("{flagged} done run(s) flagged (another commit than this binary's {}, a dirty tree, or older metrics): see the notes", crate::provenance::short(crate::provenance::BUILD_COMMIT));
    }
    let count = |s: Status| runs.iter().filter(|r| r.status == s).count();
    let todo: u64 = runs.iter().filter(|r| r.status != Status::Done).map(|r| r.max_env_steps).sum();
    println!(
        "{} runs in {}: {} new, {} done, {} failed, {} stale; at most {} environment steps to go",
        runs.len(),
        out.display(),
        count(Status::New),
        count(Status::Done),
        count(Status::Failed),
        count(Status::Stale),
        todo
    );
    Ok(())
}

/// What a sweep ended with.
#[derive(Debug, Default)]
pub struct SweepSummary {
    pub done: usize,
    pub skipped: usize,
    pub failed: Vec<(String, String)>,
    pub interrupted: bool,
}

pub fn sweep(args: &SweepArgs, sumo_flag: Option<&Path>) -> Result<SweepSummary> {
    let (out, planned) = plan_runs(&args.spec)?;
    let sumo = crate::sumo::locate(sumo_flag)?;
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let todo: Vec<&PlannedRun> = planned
        .iter()
        .filter(|r| match r.status {
            Status::Done => false,
            Status::Failed => args.rerun_failed,
            Status::New | Status::Stale => true,
        })
        .collect();
    let already_done = planned.iter().filter(|r| r.status == Status::Done).count();
    let skipped_failed = planned.len() - todo.len() - already_done;
    let mut summary = SweepSummary { skipped: already_done, ..SweepSummary::default() };
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2);
    let jobs = args.jobs.unwrap_or(cores).max(1);
    // Candle's matmuls share the sweep's pool; each run may split them over cores / jobs.
    std::env::set_var("RAYON_NUM_THREADS", (cores / jobs).max(1).to_string());
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || {
            eprintln!("\nbrainsad: stopping after the running episodes (completed runs are kept)");
            stop.store(true, Ordering::SeqCst);
        });
    }
    let bars = MultiProgress::new();
    let main = bars.add(ProgressBar::new(todo.len() as u64));
    main.set_style(ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} runs, {msg} ETA {eta}").expect("template").progress_chars("=> "));
    main.set_prefix(format!("sweep {}", args.spec.display()));
    let running = AtomicUsize::new(0);
    let failed = Mutex::new(Vec::new());
    let done = AtomicUsize::new(0);
    let update_main = |main: &ProgressBar| {
        main.set_message(format!("{} running, {} failed", running.load(Ordering::SeqCst), failed.lock().unwrap().len()));
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(|e| Error::Usage(format!("thread pool: {e}")))?;
    pool.scope(|scope| {
        for r in &todo {
            let (stop, bars, main, running, failed, done, sumo) = (&stop, &bars, &main, &running, &failed, &done, &sumo);
            let update_main = &update_main;
            scope.spawn(move |_| {
                if stop.load(Ordering::SeqCst) {
                    return;
                }
                running.fetch_add(1, Ordering::SeqCst);
                update_main(main);
                let bar = bars.add(ProgressBar::new(r.episodes as u64));
                bar.set_style(ProgressStyle::with_template("  {prefix:40} episode {pos}/{len} {msg}").expect("template"));
                bar.set_prefix(r.run.slug());
                bar.enable_steady_tick(Duration::from_millis(500));
                let progress = |k: u32, _n: u32, sr: f64| {
                    bar.set_position(k as u64);
                    bar.set_message(format!("SR {:.0}%", 100.0 * sr));
                };
                let mut attempt = 0;
                let outcome = loop {
                    match run::execute(&r.run, &r.dir, sumo, &progress, stop) {
                        Ok(()) => break Ok(()),
                        Err(Error::Interrupted) => break Err(None),
                        Err(e) if attempt < args.retries => {
                            attempt += 1;
                            bar.set_message(format!("retry {attempt} after: {e}"));
                        }
                        Err(e) => break Err(Some(e.to_string())),
                    }
                };
                bar.finish_and_clear();
                running.fetch_sub(1, Ordering::SeqCst);
                match outcome {
                    Ok(()) => {
                        done.fetch_add(1, Ordering::SeqCst);
                    }
                    Err(None) => {}
                    Err(Some(reason)) => {
                        let _ = std::fs::create_dir_all(&r.dir);
                        let _ = run::write_marker(&r.dir, run::FAILED, &reason);
                        failed.lock().unwrap().push((r.run.slug(), reason));
                        if args.fail_fast {
                            stop.store(true, Ordering::SeqCst);
                        }
                    }
                }
                main.inc(1);
                update_main(main);
            });
        }
    });
    main.finish_and_clear();
    summary.done = done.load(Ordering::SeqCst);
    summary.failed = failed.into_inner().unwrap();
    summary.interrupted = stop.load(Ordering::SeqCst) && summary.done + summary.failed.len() < todo.len();
    println!(
        "sweep {}: {} runs done now, {} already done, {} failed{}{} -> {}",
        args.spec.display(),
        summary.done,
        summary.skipped,
        summary.failed.len(),
        if skipped_failed > 0 { format!(", {skipped_failed} failed earlier and skipped (--rerun-failed redoes them)") } else { String::new() },
        if summary.interrupted { ", interrupted" } else { "" },
        out.display()
    );
    for (slug, reason) in &summary.failed {
        println!("  FAILED {slug}: {reason}");
    }
    Ok(summary)
}
