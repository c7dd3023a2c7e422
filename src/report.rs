//! `brainsad report`: the paper's Tables 1-5 laid out from a results directory (mean +- std over
//! rounds, each cell next to the paper's published value and our difference), as Markdown and
//! CSV, and the training curves per (scene, method) as SVG (the paper's Fig. 6, 7, 9 a-d).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;

use crate::error::{Error, Result};
use crate::metrics::{Metrics, RunMetrics};
use crate::run::{find_runs, status, Status, CONFIG, METRICS};
use crate::spec::RunSpec;

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The results directory (searched recursively for runs).
    #[arg(default_value = "results")]
    pub results: PathBuf,
    /// Output formats, comma-separated: md, csv.
    #[arg(long, default_value = "md,csv", value_delimiter = ',')]
    pub format: Vec<String>,
    /// Where to write the report (default: <results>/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

const PAPER: &[(u32, &str)] = &[
    (1, include_str!("../baselines/paper/table1.csv")),
    (2, include_str!("../baselines/paper/table2.csv")),
    (3, include_str!("../baselines/paper/table3.csv")),
    (4, include_str!("../baselines/paper/table4.csv")),
    (5, include_str!("../baselines/paper/table5.csv")),
];

/// (table, paper row key, metric) -> (mean, std); and the paper's method names per row.
struct Paper {
    cells: BTreeMap<(u32, String, String), (f64, f64)>,
    rows: BTreeMap<(u32, String), String>,
}

fn paper() -> Paper {
    let mut cells = BTreeMap::new();
    let mut rows = BTreeMap::new();
    for (t, text) in PAPER {
        for line in text.lines().skip(1) {
            // table,scene,no,method,metric,mean,std (the method may be quoted and hold commas)
            let (head, rest) = line.split_at(line.find(',').unwrap_or(0));
            let _ = head;
            let parts: Vec<&str> = rest[1..].splitn(3, ',').collect();
            let (no, tail) = (parts[1].to_string(), parts[2]);
            let mut back: Vec<&str> = tail.rsplitn(4, ',').collect();
            back.reverse();
            let (method, metric, mean, std) = (back[0].trim_matches('"').to_string(), back[1].to_string(), back[2], back[3]);
            cells.insert((*t, no.clone(), metric), (mean.parse().unwrap_or(f64::NAN), std.parse().unwrap_or(f64::NAN)));
            rows.insert((*t, no), method);
        }
    }
    Paper { cells, rows }
}

/// The paper row our method corresponds to in a table.
fn paper_row(table: u32, method: &str) -> Option<String> {
    match table {
        1 | 2 => method.strip_prefix("combo-").and_then(|r| r.get(..2)).and_then(|n| n.parse::<u32>().ok()).map(|n| n.to_string()),
        3 | 4 if method == "combo-01-full" => Some("15".into()),
        5 if method == "combo-01-full" => Some("4".into()),
        _ => None,
    }
}

/// One finished run's identity and metrics.
struct Finished {
    run: RunSpec,
    /// The training round's metrics (the paper's tables).
    metrics: Metrics,
    /// The evaluation episodes' metrics, when the run had any.
    eval: Option<Metrics>,
}

fn load_finished(root: &Path) -> Result<Vec<Finished>> {
    let mut out = Vec::new();
    for dir in find_runs(root) {
        if status(&dir) != Status::Done {
            continue;
        }
        let cfg = dir.join(CONFIG);
        let text = std::fs::read_to_string(&cfg).map_err(|e| Error::io(&cfg, e))?;
        let run: RunSpec = serde_yaml::from_str(&text).map_err(|e| Error::scene(&cfg, e.to_string()))?;
        let m = dir.join(METRICS);
        let text = std::fs::read_to_string(&m).map_err(|e| Error::io(&m, e))?;
        let both: RunMetrics = serde_json::from_str(&text).map_err(|e| Error::scene(&m, e.to_string()))?;
        out.push(Finished { run, metrics: both.train, eval: both.eval });
    }
    Ok(out)
}

const METRIC_NAMES: [&str; 7] = ["TCT", "RECT", "SR", "Reward", "SLC", "Comfortable", "Median-TTC"];

fn metric(m: &Metrics, name: &str) -> Option<f64> {
    match name {
        "TCT" => m.tct,
        "RECT" => m.rect,
        "SR" => Some(m.sr),
        "Reward" => Some(m.reward),
        "SLC" => Some(m.slc),
        "Comfortable" => m.comfortable,
        "Median-TTC" => m.median_ttc,
        _ => None,
    }
}

/// Mean and sample std over rounds (std 0 for one round); None when no round has a value.
pub fn mean_std(values: &[f64]) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = if values.len() > 1 { (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    Some((mean, std))
}

struct TableDef {
    number: u32,
    scene: &'static str,
    title: &'static str,
    metrics: &'static [&'static str],
}

const TABLES: &[TableDef] = &[
    TableDef { number: 1, scene: "A", title: "Table 1: ablations on scene A", metrics: &["TCT", "SR", "Reward", "SLC", "Comfortable"] },
    TableDef { number: 2, scene: "B", title: "Table 2: ablations on scene B", metrics: &["TCT", "SR", "Reward", "SLC", "Comfortable"] },
    TableDef { number: 3, scene: "B", title: "Table 3: comparison on scene B", metrics: &METRIC_NAMES },
    TableDef { number: 4, scene: "C", title: "Table 4: comparison on scene C", metrics: &METRIC_NAMES },
    TableDef { number: 5, scene: "stress", title: "Table 5: stress test, 6 intersections", metrics: &METRIC_NAMES },
];

/// Decimals a metric is shown with (the paper's: 4 for RECT and Median-TTC, else 2).
fn decimals(metric: &str) -> usize {
    if metric == "RECT" || metric == "Median-TTC" {
        4
    } else {
        2
    }
}

fn fmt(v: Option<(f64, f64)>, d: usize) -> String {
    v.map(|(m, s)| format!("{m:.d$} ± {s:.d$}")).unwrap_or_else(|| "–".into())
}

/// Renders the report; returns (markdown, csv files (name, text)).
pub fn render(root: &Path) -> Result<(String, Vec<(String, String)>)> {
    let runs = load_finished(root)?;
    let paper = paper();
    let mut md = format!("# brainsad report\n\nResults: `{}` ({} finished runs). Cells: ours (mean ± std over rounds, n = rounds) | paper | ours − paper.\n", root.display(), runs.len());
    let mut csvs = Vec::new();
    for t in TABLES {
        // (method, variant) -> rounds' metrics.
        let mut groups: BTreeMap<(String, String), Vec<&Metrics>> = BTreeMap::new();
        for f in runs.iter().filter(|f| f.run.scene.label().eq_ignore_ascii_case(t.scene)) {
            let is_combo = f.run.method.label().starts_with("combo-");
            if t.number <= 2 && !is_combo {
                continue;
            }
            if t.number >= 3 && is_combo && f.run.method.label() != "combo-01-full" {
                continue;
            }
            groups.entry((f.run.method.label(), f.run.variant.clone())).or_default().push(&f.metrics);
        }
        let _ = write!(md, "\n## {}\n\n| method | n |", t.title);
        for m in t.metrics {
            let _ = write!(md, " {m} |");
        }
        md.push_str("\n|---|---|");
        md.push_str(&"---|".repeat(t.metrics.len()));
        md.push('\n');
        let mut csv = String::from("table,scene,method,variant,rounds,metric,ours_mean,ours_std,paper_mean,paper_std,diff\n");
        let mut shown_paper_rows = std::collections::HashSet::new();
        for ((method, variant), ms) in &groups {
            let row = paper_row(t.number, method);
            if let Some(r) = &row {
                shown_paper_rows.insert(r.clone());
            }
            let label = if variant == "default" { method.clone() } else { format!("{method} ({variant})") };
            let _ = write!(md, "| {label} | {} |", ms.len());
            for m in t.metrics {
                let vals: Vec<f64> = ms.iter().filter_map(|x| metric(x, m)).collect();
                let ours = mean_std(&vals);
                let pub_ = row.as_ref().and_then(|r| paper.cells.get(&(t.number, r.clone(), m.to_string())).copied());
                let diff = ours.zip(pub_).map(|(o, p)| o.0 - p.0);
                let _ = write!(
                    md,
                    " {} \\| {} \\| {} |",
                    fmt(ours, decimals(m)),
                    fmt(pub_, decimals(m)),
                    diff.map(|x| format!("{x:+.p$}", p = decimals(m))).unwrap_or_else(|| "–".into())
                );
                let o = ours.map(|x| (x.0.to_string(), x.1.to_string())).unwrap_or_default();
                let p = pub_.map(|x| (x.0.to_string(), x.1.to_string())).unwrap_or_default();
                let _ = writeln!(
                    csv,
                    "{},{},{},{},{},{},{},{},{},{},{}",
                    t.number,
                    t.scene,
                    method,
                    variant,
                    ms.len(),
                    m,
                    o.0,
                    o.1,
                    p.0,
                    p.1,
                    diff.map(|d| d.to_string()).unwrap_or_default()
                );
            }
            md.push('\n');
        }
        // The paper's rows we have no run for, with their published values.
        let mut missing: Vec<(&(u32, String), &String)> =
            paper.rows.iter().filter(|((tn, no), _)| *tn == t.number && !shown_paper_rows.contains(no)).collect();
        missing.sort_by_key(|((_, no), _)| no.parse::<u32>().unwrap_or(u32::MAX));
        for ((tn, no), name) in missing {
            let _ = write!(md, "| *{name}* (paper) | 0 |");
            for m in t.metrics {
                let p = paper.cells.get(&(*tn, no.clone(), m.to_string())).copied();
                let _ = write!(md, " – \\| {} \\| – |", fmt(p, decimals(m)));
            }
            md.push('\n');
        }
        csvs.push((format!("table{}.csv", t.number), csv));
    }
    let (section, csv) = outcomes(&runs);
    md.push_str(&section);
    csvs.push(("outcomes.csv".into(), csv));
    Ok((md, csvs))
}

/// How the episodes ended, in training and in evaluation, and the short-term policy's share:
/// every finished run's scene and method, mean ± std over rounds.
fn outcomes(runs: &[Finished]) -> (String, String) {
    const COLS: [(&str, usize); 7] = [("SR", 0), ("CR", 1), ("off-road", 2), ("timeout", 3), ("short-term share", 4), ("Reward", 5), ("TCT", 6)];
    fn value(m: &Metrics, i: usize) -> Option<f64> {
        match i {
            0 => Some(m.sr),
            1 => Some(m.collision_rate),
            2 => Some(m.off_road_rate),
            3 => Some(m.timeout_rate),
            4 => m.short_share,
            5 => Some(m.reward),
            _ => m.tct,
        }
    }
    let mut groups: BTreeMap<(String, String, String), Vec<&Finished>> = BTreeMap::new();
    for f in runs {
        groups.entry((f.run.scene.label(), f.run.method.label(), f.run.variant.clone())).or_default().push(f);
    }
    let mut md = String::from("\n## Outcomes: training round and evaluation\n\nTraining: all episodes of the round (the tables above). Evaluation: the frozen policy (mean action, no learning) on seeds disjoint from training, after the round. Rates in % of episodes; short-term share in % of steps, averaged over episodes.\n\n| scene | method | n | phase |");
    for (c, _) in COLS {
        let _ = write!(md, " {c} |");
    }
    md.push_str("\n|---|---|---|---|");
    md.push_str(&"---|".repeat(COLS.len()));
    md.push('\n');
    let mut csv = String::from("scene,method,variant,rounds,phase,metric,mean,std\n");
    for ((scene, method, variant), fs) in &groups {
        let label = if variant == "default" { method.clone() } else { format!("{method} ({variant})") };
        for (phase, ms) in [("train", fs.iter().map(|f| Some(&f.metrics)).collect::<Vec<_>>()), ("eval", fs.iter().map(|f| f.eval.as_ref()).collect())] {
            let ms: Vec<&Metrics> = ms.into_iter().flatten().collect();
            if ms.is_empty() {
                continue;
            }
            let _ = write!(md, "| {scene} | {label} | {} | {phase} |", ms.len());
            for (c, i) in COLS {
                let v = mean_std(&ms.iter().filter_map(|m| value(m, i)).collect::<Vec<_>>());
                let _ = write!(md, " {} |", fmt(v, 1));
                if let Some((m, s)) = v {
                    let _ = writeln!(csv, "{scene},{method},{variant},{},{phase},{c},{m},{s}", ms.len());
                }
            }
            md.push('\n');
        }
    }
    (md, csv)
}

pub fn report(args: &ReportArgs) -> Result<()> {
    if !args.results.is_dir() {
        return Err(Error::Usage(format!("{}: no such results directory (run `brainsad sweep <spec>` first)", args.results.display())));
    }
    for f in &args.format {
        if f != "md" && f != "csv" {
            return Err(Error::Usage(format!("--format {f}: expected md and/or csv, e.g. --format md,csv")));
        }
    }
    let out = args.out.clone().unwrap_or_else(|| args.results.join("report"));
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let (md, csvs) = render(&args.results)?;
    if args.format.iter().any(|f| f == "md") {
        let p = out.join("report.md");
        std::fs::write(&p, &md).map_err(|e| Error::io(&p, e))?;
    }
    if args.format.iter().any(|f| f == "csv") {
        for (name, text) in &csvs {
            let p = out.join(name);
            std::fs::write(&p, text).map_err(|e| Error::io(&p, e))?;
        }
    }
    let curves = crate::curves::write_all(&args.results, &out)?;
    println!("report written to {} ({} figures, each as SVG and PNG)", out.display(), curves);
    Ok(())
}
