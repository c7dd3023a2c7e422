//! `brainsad report <spec>`: the paper's Tables 1-5 for exactly the runs of one spec's plan.
//! Each cell says how many rounds were expected, done, failed, missing or left out for older
//! metrics; ours are mean ± the 95% confidence interval over rounds (t), next to the paper's
//! published values as their own column group; paired differences against FULL per scene on the
//! shared seeds; training and evaluation apart; as Markdown, CSV and JSON, plus the training
//! curves ([`crate::report::curves`]).

mod collect;
pub mod curves;
mod paper;
mod render;
mod stats;

use std::path::PathBuf;

use clap::Args;

use crate::error::{Error, Result};
use crate::experiment::metrics::Metrics;

pub use collect::{Cell, Round};
pub use render::{render, Rendered};
pub use stats::{paired, t975, Summary};

/// A report's output format (`--format`).
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// report.md: the tables and the figures' links.
    Md,
    /// One CSV per table.
    Csv,
    /// report.json: every cell.
    Json,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The experiment spec whose runs are reported (its plan, read from its output directory).
    pub spec: PathBuf,
    /// Output formats, comma-separated: md, csv, json.
    #[arg(long, value_enum, default_value = "md,csv,json", value_delimiter = ',')]
    pub format: Vec<Format>,
    /// Where to write the report (default: <the spec's output>/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// First recompute every done run's metrics.json from its step and episode tables (with
    /// this binary's metrics definition).
    #[arg(long)]
    pub recompute: bool,
    /// The runs' directory and a subset of them, as for `sweep` (--output DIR, --only ...).
    #[command(flatten)]
    pub select: crate::experiment::sweep::Selection,
}

/// A metric as the report shows it.
pub struct MetricDef {
    pub key: &'static str,
    /// Column header, with the unit.
    pub header: &'static str,
    pub decimals: usize,
    pub get: fn(&Metrics) -> Option<f64>,
}

pub const METRIC_DEFS: &[MetricDef] = &[
    MetricDef { key: "TCT", header: "TCT (s)", decimals: 2, get: |m| m.tct },
    MetricDef { key: "RECT", header: "RECT (s)", decimals: 4, get: |m| m.rect },
    MetricDef { key: "unrecovered", header: "unrecovered spells (%)", decimals: 1, get: |m| m.rect_unrecovered },
    MetricDef { key: "crashed spells", header: "spells ending in a crash (%)", decimals: 1, get: |m| m.rect_crashed },
    MetricDef { key: "SR", header: "SR (%)", decimals: 2, get: |m| Some(m.sr) },
    MetricDef { key: "CR", header: "CR (%)", decimals: 2, get: |m| Some(m.collision_rate) },
    MetricDef { key: "off-road", header: "off-road (%)", decimals: 2, get: |m| Some(m.off_road_rate) },
    MetricDef { key: "timeout", header: "timeout (%)", decimals: 2, get: |m| Some(m.timeout_rate) },
    MetricDef { key: "Reward", header: "Reward", decimals: 2, get: |m| Some(m.reward) },
    MetricDef { key: "SLC", header: "SLC (%)", decimals: 2, get: |m| Some(m.slc) },
    MetricDef { key: "Comfortable", header: "Comfortable (%)", decimals: 2, get: |m| m.comfortable },
    MetricDef { key: "Median-TTC", header: "Median-TTC (s)", decimals: 4, get: |m| m.median_ttc },
    MetricDef {
        key: "no approach",
        header: "no approaching neighbour (% of steps)",
        decimals: 1,
        get: |m| m.no_approach,
    },
    MetricDef { key: "short-term", header: "short-term share (% of steps)", decimals: 1, get: |m| m.short_share },
    MetricDef {
        key: "Median-TTC (conflicts)",
        header: "median predicted TTC, conflict steps (s)",
        decimals: 4,
        get: |m| m.conflict_median_ttc,
    },
    MetricDef { key: "no conflict", header: "no predicted conflict (% of steps)", decimals: 1, get: |m| m.no_conflict },
    MetricDef { key: "RECT (conflicts)", header: "RECT on predicted TTC (s)", decimals: 4, get: |m| m.conflict_rect },
    MetricDef {
        key: "unrecovered (conflicts)",
        header: "its unrecovered spells (%)",
        decimals: 1,
        get: |m| m.conflict_rect_unrecovered,
    },
];

pub fn metric_def(key: &str) -> &'static MetricDef {
    METRIC_DEFS.iter().find(|d| d.key == key).unwrap_or_else(|| panic!("no metric {key}"))
}

/// A metric over a cell's rounds (training or evaluation).
pub fn summarize(rounds: &[&Metrics], key: &str) -> Option<Summary> {
    let get = metric_def(key).get;
    Summary::of(&rounds.iter().filter_map(|m| get(m)).collect::<Vec<_>>())
}

pub fn report(args: &ReportArgs) -> Result<()> {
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
    let r = render(&args.spec, &results, &planned)?;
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
    let figures =
        crate::report::curves::write_figures(&planned.iter().map(|r| r.dir.clone()).collect::<Vec<_>>(), &out)?;
    println!("{}", r.summary);
    println!("report written to {} ({} files, {} figures, each as SVG and PNG)", out.display(), written.len(), figures);
    Ok(())
}
