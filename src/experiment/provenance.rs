//! Which code made a run: the run's `provenance.json` (the commit the binary was built from and
//! whether its tree was dirty, Cargo.lock's sha256, rustc, the metrics definition's version,
//! SUMO's version, the thread count, the command line, seeds, host, times), written by
//! [`crate::experiment::run::execute`]; and the notes `plan` and `report` print for a finished run made by
//! another commit, a dirty tree or an older metrics definition.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::experiment::metrics::{RunMetrics, METRICS_VERSION};

pub const PROVENANCE: &str = "provenance.json";

/// This binary's build facts (embedded by build.rs).
pub const BUILD_COMMIT: &str = env!("BRAINSAD_GIT_COMMIT");
pub const BUILD_DIRTY: &str = env!("BRAINSAD_GIT_DIRTY");
pub const CARGO_LOCK_SHA256: &str = env!("BRAINSAD_CARGO_LOCK_SHA256");
pub const RUSTC: &str = env!("BRAINSAD_RUSTC");
/// The library behind candle's CPU matmuls in this binary: the gemm crate, or Intel MKL with the
/// optional `mkl` cargo feature (docs/performance.md). Their sums round differently, so runs of
/// the two are not bit-identical.
pub const MATMUL: &str = if cfg!(feature = "mkl") { "mkl" } else { "gemm" };

pub fn build_dirty() -> bool {
    BUILD_DIRTY == "true"
}

/// The first 10 digits of a commit (all of "unknown").
pub fn short(commit: &str) -> &str {
    commit.get(..10).unwrap_or(commit)
}

/// Facts about where and how a run was made. Fields added later default when an older file
/// is read.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Provenance {
    pub brainsad_version: String,
    /// The commit the binary was built from ("unknown" outside git).
    pub git_commit: String,
    /// Whether that tree had uncommitted changes to tracked files.
    pub git_dirty: bool,
    #[serde(default)]
    pub cargo_lock_sha256: String,
    #[serde(default)]
    pub rustc: String,
    /// [`MATMUL`]: "gemm" or "mkl" ("" in files written before it was recorded).
    #[serde(default)]
    pub matmul: String,
    /// The metrics definition the run's metrics.json was first written with.
    #[serde(default)]
    pub metrics_version: u32,
    pub sumo_version: String,
    /// Rayon threads the run's matmuls may use (RAYON_NUM_THREADS or the cores).
    #[serde(default)]
    pub threads: usize,
    #[serde(default)]
    pub command_line: Vec<String>,
    pub agent_seed: u64,
    pub episode_seeds: String,
    pub host: String,
    pub start: String,
    pub end: Option<String>,
}

fn threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
}

/// Seconds since the Unix epoch.
pub fn now() -> String {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    format!("{}", t.as_secs())
}

impl Provenance {
    /// A run starting now with this binary.
    pub fn start(sumo_version: &str, agent_seed: u64, episode_seeds: String) -> Self {
        Provenance {
            brainsad_version: env!("CARGO_PKG_VERSION").into(),
            git_commit: BUILD_COMMIT.into(),
            git_dirty: build_dirty(),
            cargo_lock_sha256: CARGO_LOCK_SHA256.into(),
            rustc: RUSTC.into(),
            matmul: MATMUL.into(),
            metrics_version: METRICS_VERSION,
            sumo_version: sumo_version.into(),
            threads: threads(),
            command_line: std::env::args().collect(),
            agent_seed,
            episode_seeds,
            host: std::fs::read_to_string("/etc/hostname").unwrap_or_default().trim().to_string(),
            start: now(),
            end: None,
        }
    }

    pub fn write(&self, dir: &Path) -> Result<()> {
        let p = dir.join(PROVENANCE);
        std::fs::write(&p, serde_json::to_string_pretty(self).expect("serialises")).map_err(|e| Error::io(&p, e))
    }

    pub fn read(dir: &Path) -> Result<Self> {
        let p = dir.join(PROVENANCE);
        let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
        serde_json::from_str(&text).map_err(|e| Error::scene(&p, e.to_string()))
    }
}

/// What a finished run's files say about the code that made it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Origin {
    /// The commit (None: no readable provenance.json).
    pub commit: Option<String>,
    pub dirty: bool,
    /// The version of its metrics.json (None: unreadable).
    pub metrics_version: Option<u32>,
    /// The library behind its matmuls, [`MATMUL`] (None: no readable provenance.json; files
    /// from before it was recorded were all "gemm").
    pub matmul: Option<String>,
}

impl Origin {
    pub fn of(dir: &Path) -> Origin {
        let metrics = std::fs::read_to_string(dir.join(crate::experiment::run::METRICS))
            .ok()
            .and_then(|t| serde_json::from_str::<RunMetrics>(&t).ok());
        Origin::from_files(Provenance::read(dir).ok().as_ref(), metrics.as_ref())
    }

    /// From a run's provenance.json and metrics.json, each when readable.
    pub fn from_files(prov: Option<&Provenance>, metrics: Option<&RunMetrics>) -> Origin {
        Origin {
            commit: prov.map(|p| p.git_commit.clone()),
            dirty: prov.is_some_and(|p| p.git_dirty),
            metrics_version: metrics.map(|m| m.version),
            matmul: prov.map(|p| if p.matmul.is_empty() { "gemm".to_string() } else { p.matmul.clone() }),
        }
    }

    /// Are its metrics of the current definition?
    pub fn metrics_current(&self) -> bool {
        self.metrics_version == Some(METRICS_VERSION)
    }

    /// Notes for `plan` and `report`, against this binary: another commit, a dirty tree, older
    /// metrics, another matmul library. Empty when the run is this binary's own.
    pub fn notes(&self) -> Vec<String> {
        let mut out = Vec::new();
        match &self.commit {
            None => out.push("no provenance".to_string()),
            Some(c) if c != BUILD_COMMIT => out.push(format!("commit {}", short(c))),
            Some(_) => {}
        }
        if self.dirty {
            out.push("dirty tree".into());
        }
        match self.metrics_version {
            Some(v) if v != METRICS_VERSION => out.push(format!("metrics v{v} (report --recompute)")),
            None => out.push("no metrics".into()),
            _ => {}
        }
        if let Some(m) = self.matmul.as_deref().filter(|m| *m != MATMUL) {
            out.push(format!("{m} matmuls"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notes_name_another_commit_a_dirty_tree_and_old_metrics() {
        let own = Origin {
            commit: Some(BUILD_COMMIT.into()),
            dirty: false,
            metrics_version: Some(METRICS_VERSION),
            matmul: Some(MATMUL.into()),
        };
        assert!(own.notes().is_empty() && own.metrics_current());
        let other = if MATMUL == "gemm" { "mkl" } else { "gemm" };
        let old = Origin {
            commit: Some("0123456789abcdef".into()),
            dirty: true,
            metrics_version: Some(1),
            matmul: Some(other.into()),
        };
        let n = old.notes();
        let want = [
            "commit 0123456789".to_string(),
            "dirty tree".into(),
            "metrics v1 (report --recompute)".into(),
            format!("{other} matmuls"),
        ];
        assert_eq!(n, want);
        assert!(!old.metrics_current());
    }

    #[test]
    fn an_old_provenance_file_still_reads() {
        let text = r#"{"brainsad_version":"0.1.0","git_commit":"abc","git_dirty":false,"sumo_version":"1.2","agent_seed":1,"episode_seeds":"0..2","host":"h","start":"1","end":"2"}"#;
        let p: Provenance = serde_json::from_str(text).unwrap();
        assert_eq!((p.metrics_version, p.threads, p.cargo_lock_sha256.as_str(), p.matmul.as_str()), (0, 0, "", ""));
        // A file from before the matmul library was recorded: the gemm crate made it.
        assert_eq!(Origin::from_files(Some(&p), None).matmul.as_deref(), Some("gemm"));
    }
}
