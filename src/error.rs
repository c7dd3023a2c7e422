//! brainsad's error type. Every message names what was wrong (the file, the key, the value) and,
//! where there is one, the fix; `main` prints it and exits with the code of its [`Kind`].
//!
//! The variants are grouped by kind: bad input from the user (a spec, a flag, a command-line
//! value), files that cannot be read or written (results tables, recordings, checkpoints, scene
//! files), the tools brainsad drives (SUMO, TraCI, Slurm, the Rerun viewer, python), the agent's
//! tensor code, and an interruption. Errors from a library keep it as their `source()`.

use std::fmt;
use std::path::{Path, PathBuf};

/// Another library's error kept whole (a Rerun or Polars error).
pub type Source = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What kind of failure an [`Error`] is; it decides the process exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Bad input: a spec, a flag, a command-line value (exit code 2, as clap's parse errors).
    Spec,
    /// A file that cannot be read, written or used: results, recordings, checkpoints, scenes.
    Data,
    /// A tool brainsad drives failed or is missing: SUMO, TraCI, Slurm, the Rerun viewer.
    Tool,
    /// The agent's tensor code failed (a shape, a non-finite loss).
    Model,
    /// A sweep ended with runs that failed for good.
    RunsFailed,
    /// Stopped by Ctrl-C (or --fail-fast) between episodes (exit code 130).
    Interrupted,
}

impl Kind {
    /// The process exit code: 0 is success, 1 a run or the command failed, 2 a usage or spec
    /// error, 130 an interruption (128 + SIGINT, as shells report it).
    pub fn exit_code(self) -> i32 {
        match self {
            Kind::Spec => 2,
            Kind::Interrupted => 130,
            Kind::Data | Kind::Tool | Kind::Model | Kind::RunsFailed => 1,
        }
    }
}

#[derive(Debug)]
pub enum Error {
    // Kind::Spec
    /// A bad command-line value (an unknown scene name, an out-of-range flag).
    Usage(String),
    /// A bad value of `plan`'s or `sweep`'s flags.
    Flag(String),
    /// An experiment spec that cannot be used: the file, then the line or key path, what is
    /// wrong and what is expected.
    Spec { file: PathBuf, message: String },
    // Kind::Data
    /// A file could not be read or written.
    Io { path: PathBuf, source: std::io::Error },
    /// A scene definition or custom scenario that cannot be used.
    Scene { file: PathBuf, message: String },
    /// A results file (metrics.json, run.yaml, a table) that does not say what it should.
    Data { path: PathBuf, message: String },
    /// A steps or episodes table could not be written or read.
    Table { path: PathBuf, source: polars::error::PolarsError },
    /// A Rerun recording could not be written, streamed or read (`path`: the .rrd, if a file).
    Trace { path: Option<PathBuf>, source: Source },
    /// A checkpoint (weights.safetensors, agent_state.json) that cannot be written or loaded.
    Checkpoint { path: PathBuf, message: String },
    // Kind::Tool
    /// Finding, installing or running SUMO's tools.
    Sumo(String),
    /// The TraCI client failed.
    Traci(traci::TraciError),
    /// The environment reached a state it cannot continue from.
    Env(String),
    /// Another program brainsad runs (sbatch, the Rerun viewer, python3) is missing or failed.
    Tool(String),
    // Kind::Model
    /// A tensor operation of the agent failed.
    Tensor(candle_core::Error),
    /// The agent cannot go on (a non-finite loss, a decision it did not make).
    Model(String),
    // Kind::RunsFailed, Kind::Interrupted
    /// A sweep ended with runs that failed for good.
    SweepFailed { failed: usize },
    /// Stopped by Ctrl-C (or --fail-fast) between episodes.
    Interrupted,
}

impl Error {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), source }
    }
    pub fn scene(file: &Path, message: impl Into<String>) -> Self {
        Error::Scene { file: file.to_path_buf(), message: message.into() }
    }
    pub fn spec(file: &Path, message: impl Into<String>) -> Self {
        Error::Spec { file: file.to_path_buf(), message: message.into() }
    }
    pub fn data(path: &Path, message: impl Into<String>) -> Self {
        Error::Data { path: path.to_path_buf(), message: message.into() }
    }
    pub fn table(path: &Path, source: polars::error::PolarsError) -> Self {
        Error::Table { path: path.to_path_buf(), source }
    }
    pub fn checkpoint(path: &Path, message: impl Into<String>) -> Self {
        Error::Checkpoint { path: path.to_path_buf(), message: message.into() }
    }
    /// A Rerun error of the recording at `path` (`None`: a stream, not a file).
    pub fn trace(path: Option<&Path>, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        Error::Trace { path: path.map(Path::to_path_buf), source: Box::new(source) }
    }

    pub fn kind(&self) -> Kind {
        match self {
            Error::Usage(_) | Error::Flag(_) | Error::Spec { .. } => Kind::Spec,
            Error::Io { .. }
            | Error::Scene { .. }
            | Error::Data { .. }
            | Error::Table { .. }
            | Error::Trace { .. }
            | Error::Checkpoint { .. } => Kind::Data,
            Error::Sumo(_) | Error::Traci(_) | Error::Env(_) | Error::Tool(_) => Kind::Tool,
            Error::Tensor(_) | Error::Model(_) => Kind::Model,
            Error::SweepFailed { .. } => Kind::RunsFailed,
            Error::Interrupted => Kind::Interrupted,
        }
    }

    /// The process exit code for this error, from its [`Kind`].
    pub fn exit_code(&self) -> i32 {
        self.kind().exit_code()
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Usage(m) | Error::Flag(m) | Error::Tool(m) => write!(f, "{m}"),
            Error::Spec { file, message } => write!(f, "{}: {message}", file.display()),
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Scene { file, message } => write!(f, "{}: {message}", file.display()),
            Error::Data { path, message } | Error::Checkpoint { path, message } => {
                write!(f, "{}: {message}", path.display())
            }
            Error::Table { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Trace { path: Some(p), source } => write!(f, "{}: {source}", p.display()),
            Error::Trace { path: None, source } => write!(f, "rerun: {source}"),
            Error::Sumo(m) => write!(f, "SUMO: {m}"),
            Error::Traci(e) => write!(f, "TraCI: {e}"),
            Error::Env(m) => write!(f, "environment: {m}"),
            Error::Tensor(e) => write!(f, "agent: {e}"),
            Error::Model(m) => write!(f, "agent: {m}"),
            Error::SweepFailed { failed } => {
                write!(f, "{failed} run(s) failed (see above); rerun them with --rerun-failed")
            }
            Error::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Traci(e) => Some(e),
            Error::Io { source, .. } => Some(source),
            Error::Table { source, .. } => Some(source),
            Error::Trace { source, .. } => Some(source.as_ref()),
            Error::Tensor(e) => Some(e),
            _ => None,
        }
    }
}

impl From<traci::TraciError> for Error {
    fn from(e: traci::TraciError) -> Self {
        Error::Traci(e)
    }
}

impl From<candle_core::Error> for Error {
    fn from(e: candle_core::Error) -> Self {
        Error::Tensor(e)
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_follow_the_kind() {
        // 2 for the user's input, 130 for Ctrl-C, 1 for every failure while running.
        assert_eq!(Error::Usage("x".into()).exit_code(), 2);
        assert_eq!(Error::spec(Path::new("s.yaml"), "x").exit_code(), 2);
        assert_eq!(Error::Interrupted.exit_code(), 130);
        assert_eq!(Error::SweepFailed { failed: 3 }.exit_code(), 1);
        assert_eq!(Error::Tool("sbatch".into()).kind(), Kind::Tool);
        assert_eq!(Error::scene(Path::new("a.yaml"), "x").kind(), Kind::Data);
    }

    #[test]
    fn library_errors_are_kept_as_sources() {
        let polars = polars::error::PolarsError::NoData("empty".into());
        let e = Error::table(Path::new("steps/0.parquet"), polars);
        assert_eq!(e.kind(), Kind::Data);
        assert!(std::error::Error::source(&e).is_some());
        assert!(e.to_string().starts_with("steps/0.parquet: "), "{e}");
        let t: Error = candle_core::Error::Msg("shape".into()).into();
        assert_eq!(t.kind(), Kind::Model);
        assert!(std::error::Error::source(&t).is_some());
    }
}
