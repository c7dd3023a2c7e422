//! Lays the cells out: the paper's tables (ours with confidence intervals, then the paper's
//! values as their own column group; our FNI-RL on the paper's FNI-RL row, methods the paper
//! lacks, such as SAC-Lag, marked "not in the paper"), the cells no paper table holds, the
//! paired differences against FULL, the two TTC definitions side by side, training against
//! evaluation, and where the runs came from; as Markdown, CSV (long form) and JSON.

use crate::experiment::spec::DEFAULT_VARIANT;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;
use serde_json::{json, Value};

use super::collect::{cells, load_done, Cell};
use super::paper::{holds, paper_row, Paper, TableDef, FULL, TABLES};
use super::{summarize, Metric, Summary};
use crate::error::Result;
use crate::experiment::finished::FinishedRun;
use crate::experiment::metrics::{Metrics, METRICS_VERSION};
use crate::experiment::provenance::{build_dirty, short, BUILD_COMMIT};
use crate::experiment::sweep::PlannedRun;

/// The report in its three forms, and a one-line summary for the terminal.
pub struct Rendered {
    pub markdown: String,
    /// (file name, text)
    pub csv: Vec<(String, String)>,
    pub json: String,
    pub summary: String,
}

/// Our columns for a paper table: its metrics, each followed by what it hides.
fn our_columns(paper_metrics: &[Metric]) -> Vec<Metric> {
    paper_metrics.iter().flat_map(|m| std::iter::once(*m).chain(m.companions().iter().copied())).collect()
}

use Metric::*;
const OTHER_COLUMNS: &[Metric] =
    &[Tct, Rect, Unrecovered, Sr, Cr, OffRoad, Timeout, Reward, Slc, Comfortable, MedianTtc, NoApproach];
const DIFF_COLUMNS: &[Metric] = &[Tct, Rect, Sr, Cr, OffRoad, Timeout, Reward, Slc, Comfortable, MedianTtc];
const TTC_COLUMNS: &[Metric] = &[
    MedianTtc,
    NoApproach,
    Rect,
    Unrecovered,
    CrashedSpells,
    MedianTtcConflicts,
    NoConflict,
    RectConflicts,
    UnrecoveredConflicts,
];
const OUTCOME_COLUMNS: &[Metric] = &[Sr, Cr, OffRoad, Timeout, ShortTerm, Reward, Tct, MedianTtc];

/// The paper column of a row of ours the paper has no row for, and the note under such a table.
const NOT_IN_PAPER: &str = "– (not in the paper)";
const NOT_IN_PAPER_NOTE: &str = "*not in the paper*: ours only, the paper publishes no such row: the scripted drivers, and `sac-lag`, SAC-Lagrangian trained in this harness (docs/baselines.md). Our `fni-rl`, trained here too, sits on the paper's *FNI-RL* row.";

fn train(c: &Cell) -> Vec<&Metrics> {
    c.rounds.iter().map(|r| &r.train).collect()
}
fn eval(c: &Cell) -> Vec<&Metrics> {
    c.rounds.iter().filter_map(|r| r.eval.as_ref()).collect()
}

fn show(s: Option<Summary>, metric: Metric, rounds: usize) -> String {
    s.map(|s| s.show(metric.decimals(), false, rounds)).unwrap_or_else(|| "–".into())
}

fn header(md: &mut String, cols: &[String]) {
    let _ = writeln!(md, "| {} |", cols.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(cols.len()));
}

/// One long-form CSV row per (cell, phase, metric).
fn csv_summary(s: &Option<Summary>) -> String {
    match s {
        None => "0,,,,".into(),
        Some(s) => {
            let o = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
            let (lo, hi) = s.ci().map(|(a, b)| (Some(a), Some(b))).unwrap_or((None, None));
            format!("{},{},{},{},{}", s.n, s.mean, o(s.std), o(lo), o(hi))
        }
    }
}

fn summary_json(s: &Option<Summary>) -> Value {
    match s {
        None => Value::Null,
        Some(s) => json!({"n": s.n, "mean": s.mean, "std": s.std, "ci95": s.ci().map(|(a, b)| [a, b])}),
    }
}

fn metrics_json(rounds: &[&Metrics]) -> Value {
    let mut o = serde_json::Map::new();
    for m in Metric::ALL {
        o.insert(m.name().into(), summary_json(&summarize(rounds, m)));
    }
    Value::Object(o)
}

/// A paper table: ours (with CIs) ‖ the paper's row (as published).
fn paper_table(md: &mut String, csv: &mut String, t: &TableDef, cs: &[&Cell], paper: &Paper) -> Vec<Value> {
    let ours = our_columns(t.metrics);
    let mut cols: Vec<String> = vec!["method".into(), "runs".into()];
    cols.extend(ours.iter().map(|k| k.header().to_string()));
    cols.push("‖ the paper's row".into());
    cols.extend(t.metrics.iter().map(|k| format!("paper {k}")));
    let _ = writeln!(md, "\n## {}\n", t.title);
    header(md, &cols);
    let mut rows_json = Vec::new();
    let paper_cells = |row: &Option<String>| -> Vec<String> {
        t.metrics
            .iter()
            .map(|k| {
                row.as_ref()
                    .and_then(|r| paper.value(t.number, r, *k))
                    .map(|(m, s)| format!("{m:.d$} ± {s:.d$}", d = k.decimals()))
                    .unwrap_or_else(|| "–".into())
            })
            .collect()
    };
    let mut matched = std::collections::HashSet::new();
    for c in cs {
        let row = paper_row(t.number, &c.method);
        if let Some(r) = &row {
            matched.insert(r.clone());
        }
        let rounds = train(c);
        let mut line = vec![c.label(), c.runs()];
        line.extend(ours.iter().map(|k| show(summarize(&rounds, *k), *k, c.done)));
        let name = row
            .as_ref()
            .and_then(|r| paper.rows.get(&(t.number, r.clone())))
            .map(|n| format!("*{n}*"))
            .unwrap_or_else(|| NOT_IN_PAPER.into());
        line.push(format!("‖ {name}"));
        line.extend(paper_cells(&row));
        let _ = writeln!(md, "| {} |", line.join(" | "));
        for k in &ours {
            let p = row.as_ref().and_then(|r| paper.value(t.number, r, *k));
            let (pm, ps) = p.map(|(m, s)| (m.to_string(), s.to_string())).unwrap_or_default();
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                t.number,
                c.scene,
                c.method,
                c.variant,
                c.expected,
                c.done,
                c.failed,
                c.missing,
                c.outdated,
                k,
                csv_summary(&summarize(&rounds, *k)),
                row.clone().unwrap_or_default(),
                pm,
                ps
            );
        }
        rows_json.push(json!({"scene": c.scene, "method": c.method, "variant": c.variant, "paper_row": row}));
    }
    for (no, name) in paper.rows_of(t.number).into_iter().filter(|(no, _)| !matched.contains(no)) {
        let mut line = vec!["·".to_string(), "–".into()];
        line.extend(ours.iter().map(|_| "·".to_string()));
        line.push(format!("‖ *{name}*"));
        line.extend(paper_cells(&Some(no.clone())));
        let _ = writeln!(md, "| {} |", line.join(" | "));
        for k in t.metrics {
            if let Some((m, s)) = paper.value(t.number, &no, *k) {
                let _ = writeln!(csv, "{},{},,,0,0,0,0,0,{k},0,,,,,{no},{m},{s}", t.number, t.scene);
            }
        }
    }
    if cs.iter().any(|c| paper_row(t.number, &c.method).is_none()) {
        let _ = writeln!(md, "\n{NOT_IN_PAPER_NOTE}");
    }
    let paper_json: Vec<Value> = paper
        .rows_of(t.number)
        .into_iter()
        .map(|(no, name)| {
            let vals: serde_json::Map<String, Value> = t
                .metrics
                .iter()
                .filter_map(|k| {
                    paper.value(t.number, &no, *k).map(|(m, s)| (k.to_string(), json!({"mean": m, "std": s})))
                })
                .collect();
            json!({"row": no, "method": name, "values": vals})
        })
        .collect();
    vec![json!({"table": t.number, "scene": t.scene, "title": t.title, "ours": rows_json, "paper": paper_json})]
}

#[derive(Serialize)]
struct DiffJson {
    scene: String,
    method: String,
    variant: String,
    metric: String,
    pairs: usize,
    mean: f64,
    ci95: Option<[f64; 2]>,
    excludes_zero: bool,
}

/// Paired differences (method − FULL) per scene and variant on the seeds both ran.
fn differences(md: &mut String, csv: &mut String, all: &[Cell]) -> Vec<DiffJson> {
    let mut out = Vec::new();
    let mut any = false;
    for full in all.iter().filter(|c| c.method == FULL && !c.rounds.is_empty()) {
        let others: Vec<&Cell> = all
            .iter()
            .filter(|c| c.scene == full.scene && c.variant == full.variant && c.method != FULL && !c.rounds.is_empty())
            .collect();
        if others.is_empty() {
            continue;
        }
        if !any {
            md.push_str("\n## Differences against FULL, paired by seed\n\nPer scene: each method's round minus FULL's round on the same seed (same episode seeds), mean ± 95% CI (t over pairs); **bold** where the interval excludes 0.\n");
            any = true;
        }
        let v = if full.variant == DEFAULT_VARIANT { String::new() } else { format!(", variant {}", full.variant) };
        let _ = writeln!(md, "\n### Scene {}{v}\n", full.scene);
        let mut cols: Vec<String> = vec!["method − FULL".into(), "pairs".into()];
        cols.extend(DIFF_COLUMNS.iter().map(|k| format!("Δ {}", k.header())));
        header(md, &cols);
        for c in others {
            let seeds = |cell: &Cell, k: Metric| -> Vec<(u64, Option<f64>)> {
                cell.rounds.iter().map(|r| (r.seed, k.of(&r.train))).collect()
            };
            let pairs = c.rounds.iter().filter(|r| full.rounds.iter().any(|f| f.seed == r.seed)).count();
            let mut line = vec![c.method.clone(), pairs.to_string()];
            for k in DIFF_COLUMNS {
                let d = super::paired(&seeds(c, *k), &seeds(full, *k));
                let s = Summary::of(&d);
                line.push(match &s {
                    None => "–".into(),
                    Some(s) if s.excludes_zero() => format!("**{}**", s.show(k.decimals(), true, pairs)),
                    Some(s) => s.show(k.decimals(), true, pairs),
                });
                if let Some(s) = s {
                    let (lo, hi) = s.ci().map(|(a, b)| (a.to_string(), b.to_string())).unwrap_or_default();
                    let _ = writeln!(
                        csv,
                        "{},{},{},{k},{},{},{lo},{hi},{}",
                        c.scene,
                        c.method,
                        c.variant,
                        s.n,
                        s.mean,
                        s.excludes_zero()
                    );
                    out.push(DiffJson {
                        scene: c.scene.clone(),
                        method: c.method.clone(),
                        variant: c.variant.clone(),
                        metric: k.to_string(),
                        pairs: s.n,
                        mean: s.mean,
                        ci95: s.ci().map(|(a, b)| [a, b]),
                        excludes_zero: s.excludes_zero(),
                    });
                }
            }
            let _ = writeln!(md, "| {} |", line.join(" | "));
        }
    }
    out
}

/// A table of `columns` over `cells` for one phase.
fn plain_table(
    md: &mut String,
    cs: &[&Cell],
    columns: &[Metric],
    phase: fn(&Cell) -> Vec<&Metrics>,
    with_phase: Option<&str>,
) {
    for c in cs {
        let rounds = phase(c);
        if rounds.is_empty() && with_phase == Some("eval") {
            continue;
        }
        let mut line = vec![c.scene.clone(), c.label(), c.runs()];
        if let Some(p) = with_phase {
            line.push(p.to_string());
        }
        line.extend(columns.iter().map(|k| show(summarize(&rounds, *k), *k, rounds.len())));
        let _ = writeln!(md, "| {} |", line.join(" | "));
    }
}

/// The report of a plan's runs (reads its done runs; `report` reads them once for this and the
/// figures, with [`render_loaded`]).
pub fn render(spec_path: &Path, results: &Path, planned: &[PlannedRun]) -> Result<Rendered> {
    render_loaded(spec_path, results, planned, &load_done(planned)?)
}

/// The report of a plan's runs, its done runs loaded (`collect::load_done`).
pub fn render_loaded(
    spec_path: &Path,
    results: &Path,
    planned: &[PlannedRun],
    finished: &[Option<FinishedRun>],
) -> Result<Rendered> {
    let all = cells(planned, finished)?;
    let paper = Paper::load();
    let spec_name = planned.first().map(|r| r.run.spec.clone()).unwrap_or_default();
    let count = |f: fn(&Cell) -> usize| all.iter().map(f).sum::<usize>();
    let (expected, done, failed, missing, outdated) =
        (count(|c| c.expected), count(|c| c.done), count(|c| c.failed), count(|c| c.missing), count(|c| c.outdated));
    let binary = format!("{}{}", short(BUILD_COMMIT), if build_dirty() { "+dirty" } else { "" });
    let summary = format!("{}: {} cells, {done} of {expected} runs done, {failed} failed, {missing} missing, {outdated} with older metrics", spec_path.display(), all.len());
    let mut md = format!(
        "# brainsad report: {spec_name}\n\nSpec `{}`, runs in `{}`: {} cells, {done} of {expected} planned runs done, {failed} failed, {missing} missing, {outdated} left out for older metrics. Report by commit {binary}, metrics v{METRICS_VERSION} (docs/metrics.md).\n\n\
         Ours: the training rounds' mean ± the half-width of its 95% confidence interval (Student's t over rounds, n − 1 degrees of freedom); \"(n = 1)\" is a single round, which has no interval; \"(n = k)\" where fewer rounds than the cell's have the metric. *runs*: done / planned, and how many failed, are missing or have older metrics (none of those is averaged); † marks a cell whose rounds come from more than one commit or a dirty tree (see Provenance). Right of ‖: the paper's row, its published mean ± std (not comparable digit for digit: docs/metrics.md).\n",
        spec_path.display(),
        results.display(),
        all.len()
    );
    let mut csv_tables = String::from("table,scene,method,variant,expected,done,failed,missing,outdated,metric,n,mean,std,ci_low,ci_high,paper_row,paper_mean,paper_std\n");
    let mut tables_json = Vec::new();
    let mut in_a_table = std::collections::HashSet::new();
    for t in TABLES {
        let cs: Vec<&Cell> = all.iter().filter(|c| holds(t, &c.scene, &c.method)).collect();
        if cs.is_empty() {
            continue;
        }
        in_a_table.extend(cs.iter().map(|c| (c.scene.clone(), c.method.clone(), c.variant.clone())));
        tables_json.extend(paper_table(&mut md, &mut csv_tables, t, &cs, &paper));
    }
    let other: Vec<&Cell> =
        all.iter().filter(|c| !in_a_table.contains(&(c.scene.clone(), c.method.clone(), c.variant.clone()))).collect();
    if !other.is_empty() {
        md.push_str("\n## Cells no paper table holds\n\n");
        let mut cols: Vec<String> = vec!["scene".into(), "method".into(), "runs".into()];
        cols.extend(OTHER_COLUMNS.iter().map(|k| k.header().to_string()));
        header(&mut md, &cols);
        plain_table(&mut md, &other, OTHER_COLUMNS, train, None);
    }
    let mut csv_diff = String::from("scene,method,variant,metric,pairs,mean_diff,ci_low,ci_high,excludes_zero\n");
    let diffs = differences(&mut md, &mut csv_diff, &all);
    let refs: Vec<&Cell> = all.iter().collect();
    md.push_str("\n## TTC: the two definitions side by side\n\nMedian-TTC and RECT (the tables') use the line-of-sight TTC of eq (12), dist / closing speed to the approaching sector neighbours, on the steps that have one; the predicted TTC (the environment's, the cost's) counts only vehicles whose boxes would touch the ego's within 8 s. Unrecovered: spells still open when the episode ended; crashed: those that ended in a collision. docs/metrics.md.\n\n");
    let mut cols: Vec<String> = vec!["scene".into(), "method".into(), "runs".into()];
    cols.extend(TTC_COLUMNS.iter().map(|k| k.header().to_string()));
    header(&mut md, &cols);
    plain_table(&mut md, &refs, TTC_COLUMNS, train, None);
    md.push_str("\n## Training and evaluation\n\nTraining: all episodes of the round (the tables above). Evaluation: the frozen policy (mean action, no learning) on seeds disjoint from training, after the round. Rates in % of episodes.\n\n");
    let mut cols: Vec<String> = vec!["scene".into(), "method".into(), "runs".into(), "phase".into()];
    cols.extend(OUTCOME_COLUMNS.iter().map(|k| k.header().to_string()));
    header(&mut md, &cols);
    for c in &refs {
        plain_table(&mut md, &[c], OUTCOME_COLUMNS, train, Some("train"));
        plain_table(&mut md, &[c], OUTCOME_COLUMNS, eval, Some("eval"));
    }
    // Provenance: which commits made the rounds, and every planned run left out.
    md.push_str("\n## Provenance\n\n");
    let mut commits: std::collections::BTreeMap<String, usize> = Default::default();
    for c in &all {
        for r in &c.rounds {
            let o = &r.origin;
            let k = format!(
                "{}{}",
                o.commit.as_deref().map(short).unwrap_or("unknown"),
                if o.dirty { "+dirty" } else { "" }
            );
            *commits.entry(k).or_default() += 1;
        }
    }
    if commits.is_empty() {
        md.push_str("No round is averaged yet.\n");
    } else {
        for (k, n) in &commits {
            let own = if *k == binary { " (this binary's)" } else { "" };
            let _ = writeln!(md, "- {n} round(s) by commit {k}{own}");
        }
    }
    // Failed and outdated runs one by one; runs not made yet as a count (a new spec has them all).
    let spec_arg = spec_path.display().to_string();
    let left: Vec<_> =
        all.iter().flat_map(|c| c.left_out.iter()).filter(|l| l.status == "failed" || l.status == "done").collect();
    if !left.is_empty() {
        let _ = writeln!(md, "\nLeft out of the cells ({}):\n", left.len());
        for l in &left {
            let _ = writeln!(md, "- {} ({}): {}", l.slug, l.status, l.reason.replace("<spec>", &spec_arg));
        }
    }
    if missing > 0 {
        let stale = all.iter().flat_map(|c| c.left_out.iter()).filter(|l| l.status == "stale").count();
        let _ = writeln!(md, "\n{missing} planned run(s) not made yet ({stale} of them stale, killed mid-run): `brainsad sweep {spec_arg}` makes them.");
    }
    // The long-form CSV of every cell, both phases, every metric.
    let mut csv_cells = String::from(
        "scene,method,variant,expected,done,failed,missing,outdated,phase,metric,n,mean,std,ci_low,ci_high\n",
    );
    let mut cells_json = Vec::new();
    for c in &all {
        for (phase, rounds) in [("train", train(c)), ("eval", eval(c))] {
            for m in Metric::ALL {
                let s = summarize(&rounds, m);
                let _ = writeln!(
                    csv_cells,
                    "{},{},{},{},{},{},{},{},{phase},{},{}",
                    c.scene,
                    c.method,
                    c.variant,
                    c.expected,
                    c.done,
                    c.failed,
                    c.missing,
                    c.outdated,
                    m.name(),
                    csv_summary(&s)
                );
            }
        }
        cells_json.push(json!({
            "scene": c.scene, "method": c.method, "variant": c.variant,
            "expected": c.expected, "done": c.done, "failed": c.failed, "missing": c.missing, "outdated": c.outdated,
            "commits": c.commits, "left_out": c.left_out,
            "rounds": c.rounds.iter().map(|r| json!({"round": r.round, "seed": r.seed, "dir": r.dir})).collect::<Vec<_>>(),
            "train": metrics_json(&train(c)), "eval": metrics_json(&eval(c)),
        }));
    }
    let json = json!({
        "spec": spec_name, "spec_file": spec_path, "results": results,
        "binary_commit": BUILD_COMMIT, "binary_dirty": build_dirty(), "metrics_version": METRICS_VERSION,
        "runs": {"expected": expected, "done": done, "failed": failed, "missing": missing, "outdated": outdated},
        "cells": cells_json, "tables": tables_json, "differences": diffs,
    });
    Ok(Rendered {
        markdown: md,
        csv: vec![
            ("tables.csv".into(), csv_tables),
            ("cells.csv".into(), csv_cells),
            ("differences.csv".into(), csv_diff),
        ],
        json: serde_json::to_string_pretty(&json).expect("serialises"),
        summary,
    })
}
