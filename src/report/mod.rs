//! `brainsad report <spec>`: the paper's Tables 1-5 for exactly the runs of one spec's plan.
//! Each cell says how many rounds were expected, done, failed, missing or left out for older
//! metrics; ours are mean ± the 95% confidence interval over rounds (t), next to the paper's
//! published values as their own column group; paired differences against FULL per scene on the
//! shared seeds; training and evaluation apart; as Markdown, CSV and JSON, plus the training
//! curves ([`crate::report::curves`]).

mod collect;
pub mod curves;
mod metric;
mod paper;
mod render;
mod stats;

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::experiment::metrics::Metrics;
pub use metric::Metric;

pub use collect::{Cell, Round};
pub use render::{render, Rendered};
pub use stats::{paired, t975, Summary};

/// A report's output format (`--format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// report.md: the tables and the figures' links.
    Md,
    /// One CSV per table.
    Csv,
    /// report.json: every cell.
    Json,
}

#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// The experiment spec whose runs are reported (its plan, read from its output directory).
    pub spec: PathBuf,
    /// Output formats, comma-separated: md, csv, json.
    pub format: Vec<Format>,
    /// Where to write the report (default: <the spec's output>/report).
    pub out: Option<PathBuf>,
    /// First recompute every done run's metrics.json from its step and episode tables (with
    /// this binary's metrics definition).
    pub recompute: bool,
    /// The runs' directory and a subset of them, as for `sweep` (--output DIR, --only ...).
    pub select: crate::experiment::sweep::Selection,
}

/// A metric over a cell's rounds (training or evaluation).
pub fn summarize(rounds: &[&Metrics], metric: Metric) -> Option<Summary> {
    Summary::of(&rounds.iter().filter_map(|m| metric.of(m)).collect::<Vec<_>>())
}

pub fn report(args: &ReportOptions) -> Result<()> {
    if args.spec.is_dir() {
        return Err(Error::Usage(format!(
            "{}: a directory; `brainsad report` takes the experiment spec whose runs it reports, e.g. `brainsad report experiments/quickstart.yaml` (it reads them from the spec's output directory)",
            args.spec.display()
        )));
    }
    let (results, mut planned) = crate::experiment::sweep::plan_runs(&args.spec, &args.select)?;
    if args.recompute {
        let failures = collect::recompute(&planned);
        let done = planned.iter().filter(|r| r.status == crate::experiment::run::Status::Done).count();
        println!("recomputed the metrics of {} of {done} done runs", done - failures.len());
        for (slug, why) in &failures {
            eprintln!("brainsad: not recomputed {slug}: {why}");
        }
        planned = crate::experiment::sweep::plan_runs(&args.spec, &args.select)?.1;
    }
    let out = args.out.clone().unwrap_or_else(|| results.join("report"));
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    // Every done run's directory read once, for the tables and the figures.
    let finished = collect::load_done(&planned)?;
    let r = render::render_loaded(&args.spec, &results, &planned, &finished)?;
    let mut written = Vec::new();
    if args.format.contains(&Format::Md) {
        written.push(("report.md".to_string(), r.markdown.clone()));
    }
    if args.format.contains(&Format::Csv) {
        written.extend(r.csv.iter().cloned());
    }
    if args.format.contains(&Format::Json) {
        written.push(("report.json".to_string(), r.json.clone()));
    }
    for (name, text) in &written {
        let p = out.join(name);
        std::fs::write(&p, text).map_err(|e| Error::io(&p, e))?;
    }
    // The figures of exactly these runs.
    let figures = curves::draw_figures(&finished.iter().flatten().collect::<Vec<_>>(), &out)?;
    println!("{}", r.summary);
    println!("report written to {} ({} files, {} figures, each as SVG and PNG)", out.display(), written.len(), figures);
    Ok(())
}
