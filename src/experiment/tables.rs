//! A run's tables, recorded as it goes and written with Polars: one Parquet file of steps per
//! episode (`steps/ep-NNNN.parquet`, written when the episode ends) and the episodes table
//! (`episodes.parquet`, rewritten after every episode), so a failure later loses nothing. The
//! steps hold what the metrics need (speeds, limits, both TTCs' inputs: the predicted TTC and
//! every sector neighbour's gap and closing speed), so `report --recompute` can redo them.

use std::path::{Path, PathBuf};

use polars::prelude::*;

use crate::agent::PolicyStep;
use crate::env::observation::{N_SECTORS, SECTORS};
use crate::env::Transition;
use crate::episode::Decision;
use crate::episode::EpisodeStats;
use crate::error::{Error, Result};

pub const EPISODES_FILE: &str = "episodes.parquet";
pub const STEPS_DIR: &str = "steps";

fn polars_err(path: &Path, e: PolarsError) -> Error {
    Error::table(path, e)
}

/// Column buffers of the current episode's steps.
#[derive(Default)]
struct StepColumns {
    episode: Vec<u32>,
    step: Vec<u32>,
    time: Vec<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
    heading: Vec<f64>,
    speed: Vec<f64>,
    speed_limit: Vec<f64>,
    accel: Vec<f64>,
    min_ttc: Vec<f64>,
    /// Per sector (observation order): the neighbour's box gap and closing speed (the metrics'
    /// line-of-sight TTC); an empty sector reads the sensing radius and 0.
    sector_dist: [Vec<f64>; N_SECTORS],
    sector_closing: [Vec<f64>; N_SECTORS],
    collision: Vec<bool>,
    reward: Vec<f64>,
    cost: Vec<f64>,
    steer: Vec<f64>,
    accel_cmd: Vec<f64>,
    fear: Vec<Option<f64>>,
    ne: Vec<Option<f64>>,
    serotonin: Vec<Option<f64>>,
    gate: Vec<Option<f64>>,
    long: Vec<Option<bool>>,
    risk_steer: Vec<Option<f64>>,
    risk_accel: Vec<Option<f64>>,
    brake_bound: Vec<Option<f64>>,
    lambda: Vec<Option<f64>>,
    eta: Vec<Option<f64>>,
    weight_entropy: Vec<Option<f64>>,
    /// A policy's own named signals ([`Decision::signals`]), one column each, None on the
    /// steps that did not report it.
    signals: Vec<(&'static str, Vec<Option<f64>>)>,
}

/// Records a run's steps and episodes into `dir`.
pub struct TableWriter {
    dir: PathBuf,
    steps: StepColumns,
    episodes: Vec<EpisodeStats>,
}

impl TableWriter {
    pub fn new(dir: &Path) -> Result<Self> {
        let steps_dir = dir.join(STEPS_DIR);
        std::fs::create_dir_all(&steps_dir).map_err(|e| Error::io(&steps_dir, e))?;
        Ok(TableWriter { dir: dir.to_path_buf(), steps: StepColumns::default(), episodes: Vec::new() })
    }

    pub fn episodes(&self) -> &[EpisodeStats] {
        &self.episodes
    }

    pub fn step(&mut self, episode: u32, step: u32, d: &Decision, t: &Transition) {
        let (action, trace) = (d.action, d.trace.as_ref());
        let c = &mut self.steps;
        let i = &t.info;
        c.episode.push(episode);
        c.step.push(step);
        c.time.push(i.time);
        c.x.push(i.ego.x);
        c.y.push(i.ego.y);
        c.heading.push(i.ego.heading);
        c.speed.push(i.ego.speed);
        c.speed_limit.push(i.speed_limit);
        c.accel.push(i.ego_accel);
        c.min_ttc.push(i.min_ttc);
        for (k, n) in i.neighbours.iter().enumerate() {
            c.sector_dist[k].push(n.dist);
            c.sector_closing[k].push(n.closing_speed);
        }
        c.collision.push(i.collision);
        c.reward.push(t.reward);
        c.cost.push(t.cost);
        c.steer.push(action[0] as f64);
        c.accel_cmd.push(action[1] as f64);
        c.fear.push(trace.map(|x| x.fear));
        c.ne.push(trace.map(|x| x.ne));
        c.serotonin.push(trace.map(|x| x.serotonin));
        c.gate.push(trace.map(|x| x.gate));
        c.long.push(trace.map(|x| x.is_long()));
        c.risk_steer.push(trace.and_then(|x| x.risk_action()).map(|a| a[0] as f64));
        c.risk_accel.push(trace.and_then(|x| x.risk_action()).map(|a| a[1] as f64));
        c.brake_bound.push(trace.and_then(|x| x.brake_bound()));
        c.lambda.push(trace.map(|x| x.lambda));
        c.eta.push(trace.map(|x| x.eta));
        c.weight_entropy.push(trace.and_then(|x| match &x.policy {
            PolicyStep::Long { weight_entropy, .. } => Some(*weight_entropy),
            PolicyStep::Short { .. } => None,
        }));
        let rows = c.episode.len();
        for (name, v) in &d.signals {
            let i = match c.signals.iter().position(|(n, _)| n == name) {
                Some(i) => i,
                None => {
                    c.signals.push((name, vec![None; rows - 1]));
                    c.signals.len() - 1
                }
            };
            c.signals[i].1.push(Some(*v));
        }
        for (_, col) in &mut c.signals {
            col.resize(rows, None);
        }
    }

    /// Writes the finished episode's steps and the episodes table.
    pub fn end_episode(&mut self, stats: &EpisodeStats) -> Result<()> {
        let c = std::mem::take(&mut self.steps);
        let height = c.episode.len();
        let mut columns = vec![
            Column::new("episode".into(), c.episode),
            Column::new("step".into(), c.step),
            Column::new("time".into(), c.time),
            Column::new("x".into(), c.x),
            Column::new("y".into(), c.y),
            Column::new("heading".into(), c.heading),
            Column::new("speed".into(), c.speed),
            Column::new("speed_limit".into(), c.speed_limit),
            Column::new("accel".into(), c.accel),
            Column::new("min_ttc".into(), c.min_ttc),
            Column::new("collision".into(), c.collision),
            Column::new("reward".into(), c.reward),
            Column::new("cost".into(), c.cost),
            Column::new("steer".into(), c.steer),
            Column::new("accel_cmd".into(), c.accel_cmd),
            Column::new("fear".into(), c.fear),
            Column::new("ne".into(), c.ne),
            Column::new("serotonin".into(), c.serotonin),
            Column::new("gate".into(), c.gate),
            Column::new("long".into(), c.long),
            Column::new("risk_steer".into(), c.risk_steer),
            Column::new("risk_accel".into(), c.risk_accel),
            Column::new("brake_bound".into(), c.brake_bound),
            Column::new("lambda".into(), c.lambda),
            Column::new("eta".into(), c.eta),
            Column::new("weight_entropy".into(), c.weight_entropy),
        ];
        for (k, (d, v)) in c.sector_dist.into_iter().zip(c.sector_closing).enumerate() {
            columns.push(Column::new(format!("{}_dist", SECTORS[k]).into(), d));
            columns.push(Column::new(format!("{}_closing", SECTORS[k]).into(), v));
        }
        for (name, v) in c.signals {
            columns.push(Column::new(name.into(), v));
        }
        let mut df = DataFrame::new(height, columns).map_err(|e| polars_err(&self.dir, e))?;
        let path = self.dir.join(STEPS_DIR).join(format!("ep-{:04}.parquet", stats.episode));
        write_parquet(&mut df, &path)?;
        self.episodes.push(stats.clone());
        let mut eps = episodes_frame(&self.episodes).map_err(|e| polars_err(&self.dir, e))?;
        write_parquet(&mut eps, &self.dir.join(EPISODES_FILE))
    }
}

pub fn episodes_frame(eps: &[EpisodeStats]) -> PolarsResult<DataFrame> {
    DataFrame::new(
        eps.len(),
        vec![
            Column::new("episode".into(), eps.iter().map(|e| e.episode).collect::<Vec<_>>()),
            Column::new("seed".into(), eps.iter().map(|e| e.seed).collect::<Vec<_>>()),
            Column::new("steps".into(), eps.iter().map(|e| e.steps).collect::<Vec<_>>()),
            Column::new("ending".into(), eps.iter().map(|e| e.ending.as_str()).collect::<Vec<_>>()),
            Column::new("total_reward".into(), eps.iter().map(|e| e.total_reward).collect::<Vec<_>>()),
            Column::new("total_cost".into(), eps.iter().map(|e| e.total_cost).collect::<Vec<_>>()),
            Column::new("long_steps".into(), eps.iter().map(|e| e.long_steps).collect::<Vec<_>>()),
            Column::new("short_share".into(), eps.iter().map(|e| e.short_share).collect::<Vec<_>>()),
            Column::new("mean_fear".into(), eps.iter().map(|e| e.mean_fear).collect::<Vec<_>>()),
            Column::new(
                "duration".into(),
                eps.iter().map(|e| e.steps as f64 * crate::env::sumo_env::DT).collect::<Vec<_>>(),
            ),
        ],
    )
}

/// Writes through a temporary file and a rename, so a reader never sees half a file.
pub fn write_parquet(df: &mut DataFrame, path: &Path) -> Result<()> {
    let tmp = path.with_extension("parquet.tmp");
    let f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    ParquetWriter::new(f).finish(df).map_err(|e| polars_err(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Reads a run's steps (all episode files) and episodes.
pub fn read_run(dir: &Path) -> Result<(DataFrame, DataFrame)> {
    let eps_path = dir.join(EPISODES_FILE);
    let f = std::fs::File::open(&eps_path).map_err(|e| Error::io(&eps_path, e))?;
    let episodes = ParquetReader::new(f).finish().map_err(|e| polars_err(&eps_path, e))?;
    let steps_dir = dir.join(STEPS_DIR);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&steps_dir)
        .map_err(|e| Error::io(&steps_dir, e))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
        .collect();
    files.sort();
    let mut frames = Vec::with_capacity(files.len());
    for p in &files {
        let f = std::fs::File::open(p).map_err(|e| Error::io(p, e))?;
        frames.push(ParquetReader::new(f).finish().map_err(|e| polars_err(p, e))?.lazy());
    }
    let steps = if frames.is_empty() {
        DataFrame::new(0, vec![]).map_err(|e| polars_err(&steps_dir, e))?
    } else {
        concat(frames, UnionArgs::default()).and_then(|l| l.collect()).map_err(|e| polars_err(&steps_dir, e))?
    };
    Ok((steps, episodes))
}
