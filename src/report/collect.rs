//! The report's input: exactly the runs of one spec's plan (its expansion, deduplicated, each
//! run's directory by its content id), grouped into cells (scene, method, variant) with how many
//! rounds were expected, done, failed, missing, and done with an older metrics definition; the
//! done rounds' metrics and the commits that made them. `--recompute` rewrites the done runs'
//! metrics.json from their tables first.

use crate::experiment::spec::DEFAULT_VARIANT;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::finished::FinishedRun;
use crate::experiment::metrics::Metrics;
use crate::experiment::provenance::Origin;
use crate::experiment::run::{Status, FAILED, METRICS};
use crate::experiment::sweep::PlannedRun;

/// One done round of a cell.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    pub round: u32,
    pub seed: u64,
    pub dir: PathBuf,
    pub train: Metrics,
    pub eval: Option<Metrics>,
    /// The code that made it.
    #[serde(skip)]
    pub origin: Origin,
}

/// A run of the plan that is not a round of its cell, and why.
#[derive(Debug, Clone, Serialize)]
pub struct Left {
    pub slug: String,
    pub status: String,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    pub scene: String,
    pub method: String,
    pub variant: String,
    /// Runs the spec plans for the cell.
    pub expected: usize,
    /// Done with the current metrics definition: the rounds averaged.
    pub done: usize,
    pub failed: usize,
    /// Never run, or stale (killed mid-run).
    pub missing: usize,
    /// Done, but its metrics.json is of an older definition (not averaged).
    pub outdated: usize,
    /// The commits (10 digits) that made the averaged rounds; "dirty" marks a dirty tree.
    pub commits: BTreeSet<String>,
    pub rounds: Vec<Round>,
    pub left_out: Vec<Left>,
}

impl Cell {
    pub fn label(&self) -> String {
        if self.variant == DEFAULT_VARIANT {
            self.method.clone()
        } else {
            format!("{} ({})", self.method, self.variant)
        }
    }
    /// Are the averaged rounds from more than one commit, or a dirty tree?
    pub fn mixed(&self) -> bool {
        self.commits.len() > 1 || self.commits.iter().any(|c| c.ends_with("+dirty"))
    }
    /// "3/3", "2/3: 1 failed", "0/3: 3 missing".
    pub fn runs(&self) -> String {
        let mut extra = Vec::new();
        for (n, what) in [(self.failed, "failed"), (self.missing, "missing"), (self.outdated, "old metrics")] {
            if n > 0 {
                extra.push(format!("{n} {what}"));
            }
        }
        let mark = if self.mixed() { " †" } else { "" };
        if extra.is_empty() {
            format!("{}/{}{mark}", self.done, self.expected)
        } else {
            format!("{}/{}{mark}: {}", self.done, self.expected, extra.join(", "))
        }
    }
}

/// Rewrites every done run's metrics.json from its tables (atomically); returns the runs that
/// could not be recomputed and why (their metrics.json is left as it was).
pub fn recompute(planned: &[PlannedRun]) -> Vec<(String, String)> {
    let mut failures = Vec::new();
    for r in planned.iter().filter(|r| r.status == Status::Done) {
        let result = crate::experiment::metrics::of_run(&r.dir, r.run.eval_episodes > 0).and_then(|m| {
            let p = r.dir.join(METRICS);
            let tmp = r.dir.join(".metrics.json.tmp");
            std::fs::write(&tmp, serde_json::to_string_pretty(&m).expect("serialises"))
                .map_err(|e| Error::io(&tmp, e))?;
            std::fs::rename(&tmp, &p).map_err(|e| Error::io(&p, e))
        });
        if let Err(e) = result {
            failures.push((r.run.slug(), e.to_string()));
        }
    }
    failures
}

/// The done runs of the plan, loaded once (element i is planned run i's; `None`: not done).
pub fn load_done(planned: &[PlannedRun]) -> Result<Vec<Option<FinishedRun>>> {
    planned.iter().map(|r| (r.status == Status::Done).then(|| FinishedRun::load(&r.dir)).transpose()).collect()
}

/// The plan's cells in the plan's order, from its done runs (`load_done`).
pub fn cells(planned: &[PlannedRun], finished: &[Option<FinishedRun>]) -> Result<Vec<Cell>> {
    let mut order: Vec<(String, String, String)> = Vec::new();
    let mut by_key: BTreeMap<(String, String, String), Cell> = BTreeMap::new();
    for (r, loaded) in planned.iter().zip(finished) {
        let key = (r.scene.clone(), r.method.clone(), r.variant.clone());
        let cell = by_key.entry(key.clone()).or_insert_with(|| {
            order.push(key.clone());
            Cell {
                scene: r.scene.clone(),
                method: r.method.clone(),
                variant: r.variant.clone(),
                expected: 0,
                done: 0,
                failed: 0,
                missing: 0,
                outdated: 0,
                commits: BTreeSet::new(),
                rounds: Vec::new(),
                left_out: Vec::new(),
            }
        });
        cell.expected += 1;
        let slug = r.run.slug();
        match r.status {
            Status::Done => {
                let Some(loaded) = loaded else { unreachable!("load_done loads every done run") };
                let origin = &loaded.origin;
                if !origin.metrics_current() {
                    cell.outdated += 1;
                    let v = origin.metrics_version.map(|v| format!("v{v}")).unwrap_or_else(|| "unreadable".into());
                    cell.left_out.push(Left {
                        slug,
                        status: "done".into(),
                        reason: format!("metrics {v}: brainsad report <spec> --recompute"),
                    });
                    continue;
                }
                let m = loaded.current_metrics()?.clone();
                let commit =
                    origin.commit.as_deref().map(crate::experiment::provenance::short).unwrap_or("unknown").to_string();
                cell.commits.insert(if origin.dirty { format!("{commit}+dirty") } else { commit });
                cell.done += 1;
                cell.rounds.push(Round {
                    round: r.round,
                    seed: r.seed,
                    dir: r.dir.clone(),
                    train: m.train,
                    eval: m.eval,
                    origin: origin.clone(),
                });
            }
            Status::Failed => {
                cell.failed += 1;
                let reason = std::fs::read_to_string(r.dir.join(FAILED))
                    .unwrap_or_default()
                    .lines()
                    .next()
                    .unwrap_or("")
                    .to_string();
                cell.left_out.push(Left { slug, status: "failed".into(), reason });
            }
            Status::Running => {
                cell.missing += 1;
                cell.left_out.push(Left {
                    slug,
                    status: "running".into(),
                    reason: "being made by a sweep now (its claim is live)".into(),
                });
            }
            Status::New | Status::Stale => {
                cell.missing += 1;
                cell.left_out.push(Left {
                    slug,
                    status: r.status.as_str().into(),
                    reason: "not run (brainsad sweep <spec>)".into(),
                });
            }
        }
    }
    Ok(order.into_iter().map(|k| by_key.remove(&k).expect("inserted")).collect())
}
