//! A finished run's directory, read once: its run spec (run.yaml), the code that made it
//! (provenance.json, as an [`Origin`]), its metrics.json and its training episodes table. The
//! report's cells and figures (`report::collect`, `report::curves`) and `bench learning` read
//! runs only through it; the per-step tables, large, are read on demand
//! ([`FinishedRun::episode_steps`], [`FinishedRun::steps`]).

use std::path::{Path, PathBuf};

use polars::prelude::*;

use crate::error::{Error, Result};
use crate::experiment::metrics::RunMetrics;
use crate::experiment::provenance::{Origin, Provenance};
use crate::experiment::run::{CONFIG, EVAL_DIR, METRICS};
use crate::experiment::spec::RunSpec;
use crate::experiment::tables::{self, EPISODES_FILE, STEPS_DIR};

/// One finished run, loaded.
#[derive(Debug, Clone)]
pub struct FinishedRun {
    pub dir: PathBuf,
    /// The run as it was made (its run.yaml).
    pub run: RunSpec,
    pub origin: Origin,
    /// Its metrics.json, when readable (`origin.metrics_version` says which definition).
    pub metrics: Option<RunMetrics>,
    /// Its training episodes table (one row per episode).
    pub episodes: DataFrame,
}

/// A Parquet file as a table.
fn read_parquet(p: &Path) -> Result<DataFrame> {
    let f = std::fs::File::open(p).map_err(|e| Error::io(p, e))?;
    ParquetReader::new(f).finish().map_err(|e| Error::table(p, e))
}

impl FinishedRun {
    /// Reads the run directory `dir` (a done run's).
    pub fn load(dir: &Path) -> Result<FinishedRun> {
        let p = dir.join(CONFIG);
        let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        let run: RunSpec = serde_yaml::from_str(&text).map_err(|e| Error::data(&p, e.to_string()))?;
        let metrics =
            std::fs::read_to_string(dir.join(METRICS)).ok().and_then(|t| serde_json::from_str::<RunMetrics>(&t).ok());
        let origin = Origin::from_files(Provenance::read(dir).ok().as_ref(), metrics.as_ref());
        let episodes = read_parquet(&dir.join(EPISODES_FILE))?;
        Ok(FinishedRun { dir: dir.to_path_buf(), run, origin, metrics, episodes })
    }

    /// Its metrics.json, which a run of the current definition has (`origin.metrics_current()`).
    pub fn current_metrics(&self) -> Result<&RunMetrics> {
        self.metrics.as_ref().ok_or_else(|| {
            Error::data(
                &self.dir.join(METRICS),
                "unreadable (recompute it from the run's tables: brainsad report <spec> --recompute)",
            )
        })
    }

    /// A numeric column of the episodes table as f64 (booleans as 0/1, nulls as NaN).
    pub fn episode_column(&self, name: &str) -> Result<Vec<f64>> {
        column(&self.episodes, &self.dir.join(EPISODES_FILE), name)
    }

    /// Each episode's ending ("success", "collision", "off_road", "timeout").
    pub fn endings(&self) -> Result<Vec<String>> {
        let p = self.dir.join(EPISODES_FILE);
        self.episodes
            .column("ending")
            .and_then(|c| c.str().map(|s| (0..s.len()).map(|i| s.get(i).unwrap_or("").to_string()).collect()))
            .map_err(|e| Error::table(&p, e))
    }

    /// The step table of training episode `episode`, `None` if the run kept none for it.
    pub fn episode_steps(&self, episode: usize) -> Result<Option<(PathBuf, DataFrame)>> {
        let p = self.dir.join(STEPS_DIR).join(format!("ep-{episode:04}.parquet"));
        if !p.is_file() {
            return Ok(None);
        }
        let df = read_parquet(&p)?;
        Ok(Some((p, df)))
    }

    /// Every training step (all episodes' step tables, in episode order).
    pub fn steps(&self) -> Result<DataFrame> {
        Ok(tables::read_run(&self.dir)?.0)
    }

    /// The evaluation episodes table (`eval/`), when the run evaluated.
    pub fn eval_episodes(&self) -> Result<Option<DataFrame>> {
        let p = self.dir.join(EVAL_DIR).join(EPISODES_FILE);
        if p.is_file() {
            read_parquet(&p).map(Some)
        } else {
            Ok(None)
        }
    }
}

/// A numeric column of `df` (read from `p`) as f64 (booleans as 0/1, nulls as NaN).
pub fn column(df: &DataFrame, p: &Path, name: &str) -> Result<Vec<f64>> {
    let c = df.column(name).and_then(|c| c.cast(&DataType::Float64)).map_err(|e| Error::table(p, e))?;
    let ca = c.f64().map_err(|e| Error::table(p, e))?;
    Ok((0..ca.len()).map(|i| ca.get(i).unwrap_or(f64::NAN)).collect())
}
