//! Typed errors of the TraCI client: each message states the command, the value or the
//! SUMO output that went wrong, so a caller can print it as it is.

use std::fmt;

#[derive(Debug)]
pub enum TraciError {
    /// SUMO answered a command with an error status; `message` is SUMO's own text.
    Command { command: String, status: u8, message: String },
    /// The connection to SUMO was lost (EOF, reset); `stderr_tail` holds the last lines SUMO
    /// printed, when this client started the process.
    ConnectionLost { context: String, stderr_tail: String },
    /// No answer within the read timeout.
    Timeout { seconds: f64, context: String },
    /// The peer speaks a TraCI API version this client does not support.
    UnsupportedVersion { found: i32, software: String, supported: &'static [i32] },
    /// The reply did not have the expected shape.
    Protocol(String),
    /// Starting SUMO failed.
    Spawn { program: String, reason: String, stderr_tail: String },
    /// Any other I/O failure.
    Io { context: String, source: std::io::Error },
}

impl fmt::Display for TraciError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TraciError::Command { command, status, message } => {
                let kind = match *status {
                    0x01 => "not implemented",
                    0xFF => "error",
                    _ => "unexpected status",
                };
                write!(f, "SUMO refused {command} ({kind}, status 0x{status:02x}): {message}")
            }
            TraciError::ConnectionLost { context, stderr_tail } => {
                write!(f, "connection to SUMO lost while {context}")?;
                if stderr_tail.trim().is_empty() {
                    write!(f, " (SUMO printed nothing on stderr)")
                } else {
                    write!(f, "; SUMO's last stderr lines:\n{}", stderr_tail.trim_end())
                }
            }
            TraciError::Timeout { seconds, context } => {
                write!(f, "SUMO did not answer within {seconds:.1} s while {context}")
            }
            TraciError::UnsupportedVersion { found, software, supported } => write!(
                f,
                "SUMO speaks TraCI API version {found} ({software}); this client supports {supported:?}: \
                 install eclipse-sumo 1.28.0 or point --sumo / SUMO_HOME at a matching SUMO"
            ),
            TraciError::Protocol(m) => write!(f, "malformed TraCI reply: {m}"),
            TraciError::Spawn { program, reason, stderr_tail } => {
                write!(f, "could not start {program}: {reason}")?;
                if !stderr_tail.trim().is_empty() {
                    write!(f, "; its stderr:\n{}", stderr_tail.trim_end())?;
                }
                Ok(())
            }
            TraciError::Io { context, source } => write!(f, "I/O error while {context}: {source}"),
        }
    }
}

impl std::error::Error for TraciError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TraciError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
