//! `brainsad run SPEC --id RUN-ID | --index N`: exactly one run of a spec, through the same
//! claim / `DONE` / `FAILED` protocol as a local sweep (`sweep::make_run`). Useful alone, to
//! debug one run, and the unit every backend schedules: a Slurm array task is
//! `brainsad run SPEC --manifest FILE --index $SLURM_ARRAY_TASK_ID`. Also `brainsad status
//! SPEC`: a spec's progress read from its run directories (the ground truth), with the
//! failures' reasons and the last Slurm submission.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use crate::error::{Error, Result};
use crate::experiment::run::{self, Status};
use crate::experiment::sweep::{self, Outcome, PlannedRun, RunPolicy, Selection};

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// The run: its id (first column of `brainsad plan`), its slug or its directory name.
    pub id: Option<String>,
    /// The run at position N (0 is the first) of the plan's order, or of --manifest's lines.
    pub index: Option<usize>,
    /// A manifest written by a backend (one run id per line, `#` comments): --index N picks
    /// its N-th id. While another live process holds that run, waits for it (a requeued task
    /// waits for its previous attempt's claim to die), then goes on.
    pub manifest: Option<PathBuf>,
    /// Retries of a transient failure (as `sweep --retries`).
    pub retries: u32,
    /// Redo the run when it is recorded as failed.
    pub rerun_failed: bool,
    pub select: Selection,
}

/// The ids listed by a manifest's text: its lines without blanks and `#` comments.
pub fn manifest_ids(text: &str) -> Vec<&str> {
    text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).collect()
}

/// Which planned run `args` names.
fn pick(args: &RunOptions, planned: Vec<PlannedRun>) -> Result<PlannedRun> {
    let spec = args.spec.display();
    let id = match (&args.id, args.index, &args.manifest) {
        (Some(id), _, _) => id.clone(),
        (None, Some(i), Some(m)) => {
            let text = std::fs::read_to_string(m).map_err(|e| Error::io(m, e))?;
            let ids = manifest_ids(&text);
            ids.get(i).map(|s| s.to_string()).ok_or_else(|| {
                Error::Flag(format!(
                    "--index {i}: manifest {} lists {} runs (0..{})",
                    m.display(),
                    ids.len(),
                    ids.len()
                ))
            })?
        }
        (None, Some(i), None) => {
            let n = planned.len();
            return planned.into_iter().nth(i).ok_or_else(|| {
                Error::Flag(format!(
                    "--index {i}: the plan of {spec} has {n} runs (0..{n}); see `brainsad plan {spec}`"
                ))
            });
        }
        (None, None, _) => return Err(Error::Flag("give --id RUN-ID or --index N".into())),
    };
    let n = planned.len();
    planned
        .into_iter()
        .find(|r| r.id == id || r.run.slug() == id || r.dir.file_name().is_some_and(|f| f.to_string_lossy() == id))
        .ok_or_else(|| Error::Flag(format!("--id {id}: none of the {n} runs of {spec} (with these --only/--output) has that id; `brainsad plan {spec}` lists them")))
}

pub fn run(
    args: &RunOptions,
    sumo_flag: Option<&std::path::Path>,
    stop_signal: &crate::experiment::Stop,
) -> Result<()> {
    let (_, planned) = sweep::plan_runs(&args.spec, &args.select)?;
    let mut r = pick(args, planned)?;
    let sumo = crate::env::sumo::locate(sumo_flag)?;
    // Ctrl-C, and SIGTERM (Slurm's scancel, time limit and preemption): stop after the episode,
    // leaving the run to redo; never a DONE for an unfinished run.
    let stop = &*stop_signal.requested;
    let slug = r.run.slug();
    eprintln!("brainsad: run {slug} ({}) in {} on {}", r.id, r.dir.display(), crate::experiment::claim::this_host());
    let progress = |k: u32, n: u32, sr: f64| eprintln!("{slug}: episode {k}/{n}, success rate {:.0}%", 100.0 * sr);
    let retry_note = |attempt: u32, e: &Error| eprintln!("{slug}: retry {attempt} after: {e}");
    let policy = RunPolicy { retries: args.retries, rerun_failed: args.rerun_failed, live: None };
    let outcome = loop {
        let o = sweep::make_run(&r, policy.clone(), &sumo, &progress, &retry_note, stop)?;
        if !matches!(o, Outcome::RunningElsewhere) || args.manifest.is_none() || stop.load(Ordering::SeqCst) {
            break o;
        }
        eprintln!("{slug}: claimed by another live process; waiting for it to finish or die");
        while !stop.load(Ordering::SeqCst) && run::status(&r.dir) == Status::Running {
            std::thread::sleep(Duration::from_secs(2));
        }
        r.status = run::status(&r.dir);
    };
    let dir = r.dir.display();
    match outcome {
        Outcome::Done => println!("run {slug}: done -> {dir}"),
        Outcome::DoneElsewhere => println!("run {slug}: already done -> {dir}"),
        Outcome::RunningElsewhere => println!("run {slug}: running in another process; left to it"),
        Outcome::FailedElsewhere => {
            println!("run {slug}: recorded as failed in {dir}/FAILED; --rerun-failed redoes it");
            return Err(Error::SweepFailed { failed: 1 });
        }
        Outcome::Failed(reason) => {
            println!("run {slug}: FAILED: {reason} (see {dir}/FAILED)");
            return Err(Error::SweepFailed { failed: 1 });
        }
        Outcome::Interrupted => return Err(Error::Interrupted),
    }
    Ok(())
}

#[derive(Debug, Clone)]
pub struct StatusOptions {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    pub select: Selection,
}

/// The `reason:` line of a `FAILED` file, and its `slurm:` line when a backend added one.
pub fn failed_reason(text: &str) -> String {
    let field = |k: &str| text.lines().find_map(|l| l.strip_prefix(k).map(|v| v.trim().to_string()));
    match (field("reason:"), field("slurm:")) {
        (Some(r), Some(s)) if !r.contains(&s) => format!("{r} [slurm: {s}]"),
        (Some(r), _) => r,
        (None, Some(s)) => s,
        (None, None) => "(no reason recorded)".into(),
    }
}

pub fn status(args: &StatusOptions) -> Result<()> {
    let (out, planned) = sweep::plan_runs(&args.spec, &args.select)?;
    let count = |s: Status| planned.iter().filter(|r| r.status == s).count();
    let mut text = format!(
        "{}: {} runs in {}: {} done, {} running, {} failed, {} new, {} stale\n",
        args.spec.display(),
        planned.len(),
        out.display(),
        count(Status::Done),
        count(Status::Running),
        count(Status::Failed),
        count(Status::New),
        count(Status::Stale)
    );
    for r in planned.iter().filter(|r| r.status == Status::Running) {
        let who = match crate::experiment::claim::state(&r.dir) {
            crate::experiment::claim::ClaimState::Live(c) => format!(" on {} (pid {})", c.host, c.pid),
            _ => String::new(),
        };
        text += &format!("  running {}{who}\n", r.run.slug());
    }
    for r in planned.iter().filter(|r| r.status == Status::Failed) {
        let reason = std::fs::read_to_string(r.dir.join(run::FAILED)).map(|t| failed_reason(&t)).unwrap_or_default();
        text += &format!("  FAILED {}: {reason}\n", r.run.slug());
    }
    if let Some(last) = crate::experiment::slurm::last_submission(&out) {
        text += &format!("last Slurm submission: {last}\n");
    }
    print!("{text}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifests_skip_comments_and_blanks() {
        let text = "# brainsad manifest\n\nabc123\n  def456  \n# end\n";
        assert_eq!(manifest_ids(text), vec!["abc123", "def456"]);
    }

    #[test]
    fn failed_reasons_show_slurms_word_once() {
        let task = "class: deterministic\nattempts: 1\nat: 5\nreason: bad scene\n\nlast lines\n";
        assert_eq!(failed_reason(task), "bad scene");
        let both = format!("{task}slurm: job 7_1 FAILED (NonZeroExitCode, exit 1:0)\n");
        assert_eq!(failed_reason(&both), "bad scene [slurm: job 7_1 FAILED (NonZeroExitCode, exit 1:0)]");
        // Written by the backend alone: its reason already is Slurm's.
        let slurm =
            "class: transient\nreason: slurm: job 7_2 TIMEOUT (TimeLimit)\nslurm: job 7_2 TIMEOUT (TimeLimit)\n";
        assert_eq!(failed_reason(slurm), "slurm: job 7_2 TIMEOUT (TimeLimit)");
    }
}
