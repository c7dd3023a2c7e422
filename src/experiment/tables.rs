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

/// The steps table's fixed columns, written once: each column's name (the field), its type, and
/// the value a step gives it (from the episode `ep`, the step index `n`, the policy's decision
/// `d` and the transition `t`). The macro makes the column buffers, the push of one step and the
/// Polars columns in this order; the sector columns and the policies' own signals follow them.
/// It also makes [`StepColumn`], the same columns as values (name, value of a step), from which
/// the rollout CSV (`episode::csv`) takes the columns it shares with the table.
macro_rules! step_columns {
    (|$ep:ident, $n:ident, $d:ident, $t:ident| { $($name:ident: $ty:ty = $value:expr,)* }) => {
        /// Column buffers of the current episode's steps.
        #[derive(Default)]
        struct StepColumns {
            $($name: Vec<$ty>,)*
            /// Per sector (observation order): the neighbour's box gap and closing speed (the
            /// metrics' line-of-sight TTC); an empty sector reads the sensing radius and 0.
            sector_dist: [Vec<f64>; N_SECTORS],
            sector_closing: [Vec<f64>; N_SECTORS],
            /// A policy's own named signals ([`Decision::signals`]), one column each, None on
            /// the steps that did not report it.
            signals: Vec<(&'static str, Vec<Option<f64>>)>,
        }

        impl StepColumns {
            fn push_fixed(&mut self, $ep: u32, $n: u32, $d: &Decision, $t: &Transition) {
                $(self.$name.push($value);)*
            }
            fn fixed_columns(&mut self) -> Vec<Column> {
                vec![$(Column::new(stringify!($name).into(), std::mem::take(&mut self.$name)),)*]
            }
        }

        /// A fixed column of the steps table (variants named as the columns).
        #[allow(non_camel_case_types)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum StepColumn {
            $($name,)*
        }

        impl StepColumn {
            /// The column's name in the table (and in the rollout CSV).
            pub fn name(self) -> &'static str {
                match self {
                    $(StepColumn::$name => stringify!($name),)*
                }
            }

            /// The value a step gives the column (the table's push, as a [`StepValue`]).
            pub fn value(self, $ep: u32, $n: u32, $d: &Decision, $t: &Transition) -> StepValue {
                let _ = ($ep, $n, $d, $t);
                match self {
                    $(StepColumn::$name => StepValue::from($value),)*
                }
            }
        }
    };
}

/// One step's value of a column, whatever the column's type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepValue {
    Count(u32),
    Real(f64),
    Flag(bool),
    /// An optional column (a policy signal) on a step without it.
    Missing,
}

impl From<u32> for StepValue {
    fn from(v: u32) -> Self {
        StepValue::Count(v)
    }
}
impl From<f64> for StepValue {
    fn from(v: f64) -> Self {
        StepValue::Real(v)
    }
}
impl From<bool> for StepValue {
    fn from(v: bool) -> Self {
        StepValue::Flag(v)
    }
}
impl<T: Into<StepValue>> From<Option<T>> for StepValue {
    fn from(v: Option<T>) -> Self {
        v.map(Into::into).unwrap_or(StepValue::Missing)
    }
}

step_columns!(|ep, n, d, t| {
    episode: u32 = ep,
    step: u32 = n,
    time: f64 = t.info.time,
    x: f64 = t.info.ego.x,
    y: f64 = t.info.ego.y,
    heading: f64 = t.info.ego.heading,
    speed: f64 = t.info.ego.speed,
    speed_limit: f64 = t.info.speed_limit,
    accel: f64 = t.info.ego_accel,
    min_ttc: f64 = t.info.min_ttc,
    collision: bool = t.info.collision,
    reward: f64 = t.reward,
    cost: f64 = t.cost,
    steer: f64 = d.action[0] as f64,
    accel_cmd: f64 = d.action[1] as f64,
    fear: Option<f64> = d.trace.as_ref().map(|x| x.fear),
    // Eq (3)'s two parts for the prior action: the mean collision probability and the mean
    // state deviation (before the squash), over the K members and L steps.
    p_col: Option<f64> = d.trace.as_ref().map(|x| x.p_col),
    fear_deviation: Option<f64> = d.trace.as_ref().map(|x| x.deviation),
    ne: Option<f64> = d.trace.as_ref().map(|x| x.ne),
    serotonin: Option<f64> = d.trace.as_ref().map(|x| x.serotonin),
    gate: Option<f64> = d.trace.as_ref().map(|x| x.gate),
    long: Option<bool> = d.trace.as_ref().map(|x| x.is_long()),
    risk_steer: Option<f64> = d.trace.as_ref().and_then(|x| x.risk_action()).map(|a| a[0] as f64),
    risk_accel: Option<f64> = d.trace.as_ref().and_then(|x| x.risk_action()).map(|a| a[1] as f64),
    brake_bound: Option<f64> = d.trace.as_ref().and_then(|x| x.brake_bound()),
    lambda: Option<f64> = d.trace.as_ref().map(|x| x.lambda),
    eta: Option<f64> = d.trace.as_ref().map(|x| x.eta),
    weight_entropy: Option<f64> = d.trace.as_ref().and_then(|x| match &x.policy {
        PolicyStep::Long { weight_entropy, .. } => Some(*weight_entropy),
        PolicyStep::Short { .. } => None,
    }),
    // What the E-step saw at the step's state (`posterior::EStepSignal`, long-term steps).
    q_spread: Option<f64> = d.trace.as_ref().and_then(|x| x.e_step()).map(|e| e.q_spread),
    q_disagreement: Option<f64> = d.trace.as_ref().and_then(|x| x.e_step()).map(|e| e.q_disagreement),
    q_accel_slope: Option<f64> = d.trace.as_ref().and_then(|x| x.e_step()).map(|e| e.q_accel_slope),
    accel_shift: Option<f64> = d.trace.as_ref().and_then(|x| x.e_step()).map(|e| e.accel_shift),
});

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
        let c = &mut self.steps;
        c.push_fixed(episode, step, d, t);
        for (k, n) in t.info.neighbours.iter().enumerate() {
            c.sector_dist[k].push(n.dist);
            c.sector_closing[k].push(n.closing_speed);
        }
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
        let mut c = std::mem::take(&mut self.steps);
        let height = c.episode.len();
        let mut columns = c.fixed_columns();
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
            Column::new("duration".into(), eps.iter().map(|e| e.end_time - e.start_time).collect::<Vec<_>>()),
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
        frames.push((p, ParquetReader::new(f).finish().map_err(|e| polars_err(p, e))?));
    }
    // The episodes' tables one after another (each must have the first's columns and types).
    let mut frames = frames.into_iter();
    let steps = match frames.next() {
        None => DataFrame::new(0, vec![]).map_err(|e| polars_err(&steps_dir, e))?,
        Some((first, mut steps)) => {
            for (p, df) in frames {
                steps.vstack_mut_owned(df).map_err(|e| {
                    let against = first.file_name().unwrap_or_default().to_string_lossy();
                    polars_err(p, PolarsError::SchemaMismatch(format!("{e} (against {against}'s columns)").into()))
                })?;
            }
            steps.rechunk_mut();
            steps
        }
    };
    Ok((steps, episodes))
}
