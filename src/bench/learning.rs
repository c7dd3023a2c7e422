//! `brainsad bench learning`: does Brain-SAD learn to drive? Runs (or resumes) the learning
//! spec (experiments/learning.yaml: combo-01, combo-05, combo-08 and the scripted drivers on
//! scenes A and B, 150 episodes x 3 seeds, 20 evaluation episodes each), then tabulates every
//! finished run per window of episodes (SR, collision, off-road and timeout rates, the
//! short-term policy's share, mean |steer|, lambda, eta, the posterior weights' entropy),
//! checks the targets per seed, and writes the windows (CSV, Markdown), the targets and
//! the report (Tables 1-2 layout, outcomes, curves) into the spec's output directory.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use crate::error::{Error, Result};
use crate::experiment::finished::FinishedRun;
use crate::experiment::run::Status;
use crate::experiment::sweep::{plan_runs, PlannedRun, SweepOptions};

#[derive(Debug, Clone)]
pub struct BenchLearningOptions {
    /// The learning spec.
    pub spec: PathBuf,
    /// Runs in parallel (default: the number of cores).
    pub jobs: Option<usize>,
    /// Episodes per window of the tables.
    pub window: u32,
    /// Only tabulate the runs already finished; run nothing.
    pub no_run: bool,
}

/// One window of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    pub first: u32,
    pub last: u32,
    pub sr: f64,
    pub collision: f64,
    pub off_road: f64,
    pub timeout: f64,
    pub short_share: Option<f64>,
    pub abs_steer: f64,
    pub lambda: Option<f64>,
    pub eta: Option<f64>,
    pub weight_entropy: Option<f64>,
}

fn perr(dir: &Path, e: PolarsError) -> Error {
    Error::table(dir, e)
}

/// A polars result as the run directory's table error.
fn table<T>(dir: &Path, r: PolarsResult<T>) -> Result<T> {
    r.map_err(|e| perr(dir, e))
}

/// The `episode` column as u32 (a row without an episode number is an error).
fn episode_numbers(df: &DataFrame) -> PolarsResult<UInt32Chunked> {
    let numbers = df.column("episode")?.cast(&DataType::UInt32)?.u32()?.clone();
    polars_ensure!(numbers.null_count() == 0, ComputeError: "a row without an episode number");
    Ok(numbers)
}

/// Each row's window: its episode / `size`.
fn window_ids(numbers: &UInt32Chunked, size: u32) -> Vec<u32> {
    numbers.into_no_null_iter().map(|e| e / size).collect()
}

/// Column `name` as f64 (an error names a missing column).
fn f64_col(df: &DataFrame, name: &str) -> PolarsResult<Float64Chunked> {
    Ok(df.column(name)?.cast(&DataType::Float64)?.f64()?.clone())
}

/// The finite mean of `values` over the rows of `rows`; None when they have no values there
/// (a scripted driver's lambda, say).
fn mean_over(values: &Float64Chunked, rows: &BooleanChunked) -> PolarsResult<Option<f64>> {
    Ok(values.filter(rows)?.mean().filter(|v| v.is_finite()))
}

/// The run's episodes grouped into windows of `size` episodes (episodes `w * size` to
/// `(w + 1) * size - 1`), in order.
pub fn windows(run: &FinishedRun, size: u32) -> Result<Vec<Window>> {
    let dir = &run.dir;
    let (steps, episodes) = (run.steps()?, &run.episodes);
    let size = size.max(1);
    let numbers = table(dir, episode_numbers(episodes))?;
    let of_episode = window_ids(&numbers, size);
    let of_step = window_ids(&table(dir, episode_numbers(&steps))?, size);
    let ending = table(dir, episodes.column("ending").and_then(|c| c.str()))?;
    let short_share = table(dir, f64_col(episodes, "short_share"))?;
    let abs_steer = table(dir, f64_col(&steps, "steer"))?.apply_values(f64::abs);
    let [lambda, eta, entropy] = ["lambda", "eta", "weight_entropy"].map(|c| f64_col(&steps, c));
    let (lambda, eta, entropy) = (table(dir, lambda)?, table(dir, eta)?, table(dir, entropy)?);
    let mut ids: Vec<u32> = of_episode.clone();
    ids.sort_unstable();
    ids.dedup();
    let mut out = Vec::with_capacity(ids.len());
    for w in ids {
        let in_w = |of: &[u32]| BooleanChunked::from_iter_values("in_window".into(), of.iter().map(|x| *x == w));
        let (eps, stp) = (in_w(&of_episode), in_w(&of_step));
        let ending = table(dir, ending.filter(&eps))?;
        // The share of the window's episodes ending `what`, %.
        let rate = |what: &str| ending.equal(what).mean().map_or(0.0, |m| m * 100.0);
        let numbers = table(dir, numbers.filter(&eps))?;
        out.push(Window {
            first: numbers.min().unwrap_or(0),
            last: numbers.max().unwrap_or(0),
            sr: rate("success"),
            collision: rate("collision"),
            off_road: rate("off_road"),
            timeout: rate("timeout"),
            short_share: table(dir, mean_over(&short_share, &eps))?.map(|m| m * 100.0),
            abs_steer: table(dir, mean_over(&abs_steer, &stp))?.unwrap_or(f64::NAN),
            lambda: table(dir, mean_over(&lambda, &stp))?,
            eta: table(dir, mean_over(&eta, &stp))?,
            weight_entropy: table(dir, mean_over(&entropy, &stp))?,
        });
    }
    Ok(out)
}

fn opt(v: Option<f64>, d: usize) -> String {
    v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "–".into())
}

/// SR (%) of a run's last `n` training episodes, and of its evaluation episodes.
fn late_and_eval_sr(run: &FinishedRun, n: u32) -> Result<(f64, Option<f64>)> {
    let sr = |eps: &DataFrame| -> f64 {
        let c = eps.column("ending").ok().and_then(|c| {
            c.str().ok().map(|s| s.iter().map(|x| (x == Some("success")) as u32 as f64).collect::<Vec<_>>())
        });
        let v = c.unwrap_or_default();
        if v.is_empty() {
            0.0
        } else {
            100.0 * v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let late = run.episodes.tail(Some(n as usize));
    let eval = run.eval_episodes()?.map(|eps| sr(&eps));
    Ok((sr(&late), eval))
}

/// Everything the benchmark prints and writes, from the finished runs of a plan.
pub fn tabulate(planned: &[PlannedRun], size: u32) -> Result<(String, String)> {
    let mut md = String::from("# Learning benchmark\n\n");
    let mut csv = String::from("scene,method,round,seed,first,last,sr,collision,off_road,timeout,short_share,abs_steer,lambda,eta,weight_entropy\n");
    let mut targets = String::from("\n## Targets per seed\n\n| scene | method | round | SR last 50 (%) | eval SR (%) | min window SR after ep 50 (%) |\n|---|---|---|---|---|---|\n");
    let done: Vec<&PlannedRun> = planned.iter().filter(|r| r.status == Status::Done).collect();
    let _ = writeln!(md, "{} of {} runs finished. Windows of {size} training episodes; rates in % of episodes, short-term share in % of steps (mean over episodes), |steer| over all steps, lambda / eta / weight entropy over the long-term steps.", done.len(), planned.len());
    for r in &done {
        let run = FinishedRun::load(&r.dir)?;
        let ws = windows(&run, size)?;
        let _ = write!(
            md,
            "\n### {} {} round {} (seed {})\n\n| episodes | SR | collision | off-road | timeout | short-term | mean abs steer | lambda | eta | weight entropy |\n|---|---|---|---|---|---|---|---|---|---|\n",
            r.scene, r.method, r.round, r.seed
        );
        for w in &ws {
            // One row, as Markdown (rounded) and as CSV (full precision).
            let o = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
            let shown = [
                format!("{}-{}", w.first, w.last),
                format!("{:.0}", w.sr),
                format!("{:.0}", w.collision),
                format!("{:.0}", w.off_road),
                format!("{:.0}", w.timeout),
                opt(w.short_share, 0),
                format!("{:.2}", w.abs_steer),
                opt(w.lambda, 3),
                opt(w.eta, 3),
                opt(w.weight_entropy, 2),
            ];
            let raw = [
                r.scene.clone(),
                r.method.clone(),
                r.round.to_string(),
                r.seed.to_string(),
                w.first.to_string(),
                w.last.to_string(),
                w.sr.to_string(),
                w.collision.to_string(),
                w.off_road.to_string(),
                w.timeout.to_string(),
                o(w.short_share),
                w.abs_steer.to_string(),
                o(w.lambda),
                o(w.eta),
                o(w.weight_entropy),
            ];
            let _ = writeln!(md, "| {} |", shown.join(" | "));
            let _ = writeln!(csv, "{}", raw.join(","));
        }
        let (late, eval) = late_and_eval_sr(&run, 50)?;
        let min_after = ws.iter().filter(|w| w.first >= 50).map(|w| w.sr).fold(f64::INFINITY, f64::min);
        let _ = writeln!(
            targets,
            "| {} | {} | {} | {late:.0} | {} | {} |",
            r.scene,
            r.method,
            r.round,
            opt(eval, 0),
            if min_after.is_finite() { format!("{min_after:.0}") } else { "–".into() }
        );
    }
    md.push_str(&targets);
    md.push_str("\nTargets (issue 9): FULL on A, each seed: SR >= 90 over the last 50 training episodes, >= 95 in evaluation, no window after episode 50 below 70; FULL beats scripted-cautious on A and B on SR and TCT; FULL >= combo-05 and FULL >= combo-08 on SR and Reward on A and B (see the report's tables).\n");
    Ok((md, csv))
}

pub fn run(args: &BenchLearningOptions, sumo_flag: Option<&Path>, stop: &crate::experiment::Stop) -> Result<()> {
    if !args.no_run {
        let sweep = SweepOptions {
            spec: args.spec.clone(),
            jobs: args.jobs,
            rerun_failed: false,
            fail_fast: false,
            retries: 1,
            live: None,
            shard: None,
            backend: crate::experiment::sweep::Backend::Local,
            slurm: Default::default(),
            select: Default::default(),
        };
        let s = crate::experiment::sweep::sweep(&sweep, sumo_flag, stop)?;
        if s.interrupted {
            return Err(Error::Interrupted);
        }
    }
    let (out, planned) = plan_runs(&args.spec, &Default::default())?;
    // With nothing finished the tables would be empty: never overwrite the committed ones so.
    if args.no_run && !planned.iter().any(|r| r.status == Status::Done) {
        return Err(Error::Usage(format!(
            "bench learning --no-run: none of the {} runs of {} has finished under {}, so there is nothing to tabulate \
             (its windows.md is left as it was); run it without --no-run, or point the spec's `output` at the runs",
            planned.len(),
            args.spec.display(),
            out.display()
        )));
    }
    let (md, csv) = tabulate(&planned, args.window)?;
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    for (name, text) in [("windows.md", &md), ("windows.csv", &csv)] {
        let p = out.join(name);
        std::fs::write(&p, text).map_err(|e| Error::io(&p, e))?;
    }
    let report = crate::report::ReportOptions {
        spec: args.spec.clone(),
        format: vec![crate::report::Format::Md, crate::report::Format::Csv, crate::report::Format::Json],
        out: Some(out.join("report")),
        recompute: false,
        select: Default::default(),
    };
    crate::report::report(&report)?;
    println!("{md}");
    println!("windows written to {}", out.join("windows.md").display());
    Ok(())
}
