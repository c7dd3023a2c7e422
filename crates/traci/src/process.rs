//! The SUMO child process: started on a free loopback port, its stderr kept in a file so a
//! lost connection can show what SUMO said last, killed and reaped on `Drop`.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::TraciError;

/// A running `sumo --remote-port` process.
#[derive(Debug)]
pub struct SumoProcess {
    child: Child,
    port: u16,
    stderr_path: PathBuf,
    program: String,
}

/// How long to wait for SUMO to accept the connection before starting again on a new port.
const CONNECT_WINDOW: Duration = Duration::from_secs(20);
const PORT_ATTEMPTS: usize = 5;

fn free_port() -> Result<u16, TraciError> {
    let l = TcpListener::bind(("127.0.0.1", 0))
        .map_err(|source| TraciError::Io { context: "finding a free loopback port".into(), source })?;
    let port = l.local_addr().map_err(|source| TraciError::Io { context: "reading the port".into(), source })?.port();
    Ok(port)
}

fn tail_of(path: &Path, max_bytes: u64) -> String {
    let Ok(mut f) = File::open(path) else { return String::new() };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let _ = f.seek(SeekFrom::Start(len.saturating_sub(max_bytes)));
    let mut s = String::new();
    let _ = f.read_to_string(&mut s);
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(12)..].join("\n")
}

impl SumoProcess {
    /// Starts `program` with `args` plus `--remote-port P` on a free port and connects to it.
    /// A port taken between choosing it and SUMO binding it shows as SUMO exiting early; then
    /// it starts again on a new port, up to five times. `log_dir` receives the stderr file.
    pub fn spawn(program: &Path, args: &[String], log_dir: &Path) -> Result<(Self, TcpStream), TraciError> {
        Self::spawn_with_env(program, args, log_dir, &[])
    }

    /// [`SumoProcess::spawn`] with environment variables for SUMO (e.g. `SUMO_HOME`, without
    /// which SUMO disables XML validation and says so on every start).
    pub fn spawn_with_env(
        program: &Path,
        args: &[String],
        log_dir: &Path,
        envs: &[(String, String)],
    ) -> Result<(Self, TcpStream), TraciError> {
        let program_s = program.display().to_string();
        std::fs::create_dir_all(log_dir)
            .map_err(|source| TraciError::Io { context: format!("creating {}", log_dir.display()), source })?;
        let mut last_err = None;
        for _ in 0..PORT_ATTEMPTS {
            let port = free_port()?;
            let stderr_path = log_dir.join(format!("sumo-{}-{port}.stderr", std::process::id()));
            let stderr = File::create(&stderr_path)
                .map_err(|source| TraciError::Io { context: format!("creating {}", stderr_path.display()), source })?;
            let child = Command::new(program)
                .args(args)
                .arg("--remote-port")
                .arg(port.to_string())
                .envs(envs.iter().map(|(k, v)| (k.as_str(), v.as_str())))
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(stderr)
                .spawn()
                .map_err(|e| TraciError::Spawn { program: program_s.clone(), reason: e.to_string(), stderr_tail: String::new() })?;
            let mut proc = SumoProcess { child, port, stderr_path, program: program_s.clone() };
            match proc.connect() {
                Ok(stream) => return Ok((proc, stream)),
                Err(e) => last_err = Some(e), // proc dropped: killed and reaped
            }
        }
        Err(last_err.unwrap())
    }

    fn connect(&mut self) -> Result<TcpStream, TraciError> {
        let deadline = Instant::now() + CONNECT_WINDOW;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Err(TraciError::Spawn {
                    program: self.program.clone(),
                    reason: format!("it exited with {status} before accepting a connection on port {}", self.port),
                    stderr_tail: self.stderr_tail(),
                });
            }
            match TcpStream::connect(("127.0.0.1", self.port)) {
                Ok(s) => return Ok(s),
                Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                Err(e) => {
                    return Err(TraciError::Spawn {
                        program: self.program.clone(),
                        reason: format!("no connection on port {} within {:?}: {e}", self.port, CONNECT_WINDOW),
                        stderr_tail: self.stderr_tail(),
                    })
                }
            }
        }
    }

    pub fn port(&self) -> u16 {
        self.port
    }
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
    /// The last lines SUMO wrote to stderr.
    pub fn stderr_tail(&self) -> String {
        tail_of(&self.stderr_path, 4096)
    }
    /// Has the process exited?
    pub fn exited(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(Some(_)))
    }
    /// Kills the process now (also done on drop).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for SumoProcess {
    fn drop(&mut self) {
        self.kill();
        let _ = std::fs::remove_file(&self.stderr_path);
    }
}
