//! brainsad's error type. Every message names what was wrong (the file, the key, the value) and,
//! where there is one, the fix; `main` prints it and exits non-zero.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug)]
pub enum Error {
    /// Finding, installing or running SUMO's tools.
    Sumo(String),
    /// A scene definition or custom scenario that cannot be used.
    Scene { file: PathBuf, message: String },
    /// The TraCI client failed.
    Traci(traci::TraciError),
    /// A file could not be read or written.
    Io { path: PathBuf, source: std::io::Error },
    /// A bad command-line value, or a missing tool it asks for (exit code 1).
    Usage(String),
    /// A bad value of `plan`'s or `sweep`'s flags (exit code 2, as clap's parse errors).
    Flag(String),
    /// An experiment spec that cannot be used (exit code 2): the file, then the line or key
    /// path, what is wrong and what is expected.
    Spec { file: PathBuf, message: String },
    /// A sweep ended with runs that failed for good (exit code 1).
    SweepFailed { failed: usize },
    /// The environment reached a state it cannot continue from.
    Env(String),
    /// A tensor operation of the agent failed (shape, NaN check, checkpoint I/O).
    Model(String),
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
    /// The process exit code for this error: 2 for bad input to plan and sweep (a flag, a
    /// spec), 130 for an interruption, 1 for everything else (a failed sweep, a run-time error).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Flag(_) | Error::Spec { .. } => 2,
            Error::Interrupted => 130,
            _ => 1,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Sumo(m) => write!(f, "SUMO: {m}"),
            Error::Scene { file, message } => write!(f, "{}: {message}", file.display()),
            Error::Traci(e) => write!(f, "TraCI: {e}"),
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Usage(m) | Error::Flag(m) => write!(f, "{m}"),
            Error::Spec { file, message } => write!(f, "{}: {message}", file.display()),
            Error::SweepFailed { failed } => {
                write!(f, "{failed} run(s) failed (see above); rerun them with --rerun-failed")
            }
            Error::Env(m) => write!(f, "environment: {m}"),
            Error::Model(m) => write!(f, "agent: {m}"),
            Error::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Traci(e) => Some(e),
            Error::Io { source, .. } => Some(source),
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
        Error::Model(e.to_string())
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
