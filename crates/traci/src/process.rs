//! The SUMO child process: started on a free loopback port in a process group of its own (so a
//! Ctrl-C to the terminal's group reaches only the program driving it, which ends its episode
//! and stops SUMO itself), its stderr kept in a file so a lost connection can show what SUMO
//! said last, killed and reaped on `Drop`. On Linux it is also killed when the thread that
//! started it dies without dropping it (the kernel's parent-death signal, `PR_SET_PDEATHSIG`):
//! a driving process killed with SIGKILL, or by the OOM killer, runs no `Drop`, and a SUMO it
//! had started but not yet connected to would otherwise wait in `accept` for good (seen: an
//! orphan of the kill-and-resume sweep test, still listening 41 minutes later). So the thread
//! that starts a `SumoProcess` must outlive its use: every caller here starts, drives and drops
//! its SUMO on one thread (a run on its sweep worker), though nothing in the types enforces it.
//!
//! The port race: a free port is found by binding port 0 and releasing it, so two starts can
//! pick the same port. The loser's SUMO reports that it cannot bind ("Address already in
//! use") and exits; it is then started again on a new port. So that a client never connects
//! to another process's SUMO listening on the same port, it connects only once the listening
//! socket on the port is one of its own child's (Linux: `/proc/net/tcp*` and
//! `/proc/<pid>/fd`; elsewhere it connects as soon as the port accepts). Within one process
//! (a sweep's parallel runs, the tests' 50 parallel starts) a port in use by one start is
//! never handed to another: each chosen port is reserved until its SUMO is gone, so the race is
//! left to starts in other processes.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::net::{TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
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
    /// The port came from [`free_port`] and is reserved until this process is dropped.
    reserved: bool,
}

/// How long to wait for SUMO to accept the connection before starting again on a new port.
const CONNECT_WINDOW: Duration = Duration::from_secs(20);
/// Starts on new ports after a bind failure or a start that timed out.
pub const PORT_ATTEMPTS: usize = 8;

fn free_port() -> Result<u16, TraciError> {
    loop {
        let l = TcpListener::bind(("127.0.0.1", 0))
            .map_err(|source| TraciError::Io { context: "finding a free loopback port".into(), source })?;
        let port =
            l.local_addr().map_err(|source| TraciError::Io { context: "reading the port".into(), source })?.port();
        // The kernel may hand a just-released port to another thread of this process while
        // that thread's SUMO is still starting on it: take only ports nobody here holds.
        if reserve(port) {
            return Ok(port);
        }
    }
}

/// Ports this process's starts hold (from choosing them until their SUMO is dropped).
static RESERVED: std::sync::Mutex<Vec<u16>> = std::sync::Mutex::new(Vec::new());

fn reserve(port: u16) -> bool {
    let mut r = RESERVED.lock().unwrap_or_else(|e| e.into_inner());
    if r.contains(&port) {
        return false;
    }
    r.push(port);
    true
}

fn release(port: u16) {
    RESERVED.lock().unwrap_or_else(|e| e.into_inner()).retain(|p| *p != port);
}

/// In the child, before exec: ask the kernel for SIGKILL when the thread that forked this
/// process dies, and give up at once if the parent is already gone (then no signal would come).
#[cfg(target_os = "linux")]
fn die_with_parent(parent: u32) -> std::io::Result<()> {
    extern "C" {
        fn prctl(option: std::os::raw::c_int, ...) -> std::os::raw::c_int;
        fn getppid() -> std::os::raw::c_int;
    }
    const PR_SET_PDEATHSIG: std::os::raw::c_int = 1;
    const SIGKILL: std::os::raw::c_ulong = 9;
    // SAFETY: prctl(PR_SET_PDEATHSIG, signal) reads one integer argument; getppid takes none.
    if unsafe { prctl(PR_SET_PDEATHSIG, SIGKILL) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    if unsafe { getppid() } as u32 != parent {
        // ESRCH ("no such process"), the starting process; an error made without allocating.
        return Err(std::io::Error::from_raw_os_error(3));
    }
    Ok(())
}

/// Elsewhere there is no parent-death signal: `Drop` alone stops SUMO.
#[cfg(not(target_os = "linux"))]
fn die_with_parent(_parent: u32) -> std::io::Result<()> {
    Ok(())
}

/// How a start attempt failed.
enum Start {
    /// On another port it may work (the port was taken, or SUMO did not answer in time).
    Retry(TraciError),
    /// SUMO refused its configuration: the same on every port.
    Fatal(TraciError),
}

/// Does SUMO's stderr say it could not bind its port?
pub fn is_bind_failure(stderr: &str) -> bool {
    stderr.contains("Address already in use") || stderr.contains("Unable to create listening socket")
}

/// Who listens on a loopback port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Listener {
    /// A socket of the given process.
    Child,
    /// Some other process.
    Other,
    /// Nobody yet.
    Nobody,
}

/// Who listens on TCP `port`, from `/proc/net/tcp` and `tcp6` and the socket inodes of
/// `/proc/<pid>/fd`; `None` where /proc cannot tell (not Linux).
pub fn listener_of(port: u16, pid: u32) -> Option<Listener> {
    let mut inodes = Vec::new();
    let mut readable = false;
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(text) = std::fs::read_to_string(table) else { continue };
        readable = true;
        inodes.extend(listening_inodes(&text, port));
    }
    if !readable {
        return None;
    }
    if inodes.is_empty() {
        return Some(Listener::Nobody);
    }
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?;
    let ours = fds.flatten().filter_map(|e| std::fs::read_link(e.path()).ok()).any(|target| {
        let t = target.to_string_lossy();
        inodes.iter().any(|i| t == format!("socket:[{i}]"))
    });
    Some(if ours { Listener::Child } else { Listener::Other })
}

/// The inodes of the sockets listening (state 0A) on `port` in a `/proc/net/tcp` table:
/// `sl local_address rem_address st ... uid timeout inode`, addresses as hex `ADDR:PORT`.
pub fn listening_inodes(table: &str, port: u16) -> Vec<u64> {
    table
        .lines()
        .skip(1)
        .filter_map(|line| {
            let cols: Vec<&str> = line.split_whitespace().collect();
            let local_port = u16::from_str_radix(cols.get(1)?.rsplit(':').next()?, 16).ok()?;
            (local_port == port && *cols.get(3)? == "0A").then(|| cols.get(9)?.parse().ok()).flatten()
        })
        .collect()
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
    /// A port taken between choosing it and SUMO binding it shows as SUMO reporting a bind
    /// failure and exiting; then it starts again on a new port, up to [`PORT_ATTEMPTS`] times.
    /// Any other early exit (a bad configuration) is returned at once. `log_dir` receives the
    /// stderr file.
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
        Self::spawn_trying_ports(program, args, log_dir, envs, &[])
    }

    /// [`SumoProcess::spawn_with_env`] trying the ports `first` before free ones (a caller's
    /// own port range; the tests use a taken port to exercise the retry).
    pub fn spawn_trying_ports(
        program: &Path,
        args: &[String],
        log_dir: &Path,
        envs: &[(String, String)],
        first: &[u16],
    ) -> Result<(Self, TcpStream), TraciError> {
        let program_s = program.display().to_string();
        std::fs::create_dir_all(log_dir)
            .map_err(|source| TraciError::Io { context: format!("creating {}", log_dir.display()), source })?;
        let mut last_err = None;
        for attempt in 0..PORT_ATTEMPTS.max(first.len() + 1) {
            let (port, reserved) = match first.get(attempt) {
                Some(p) => (*p, false),
                None => (free_port()?, true),
            };
            let stderr_path = log_dir.join(format!("sumo-{}-{port}.stderr", std::process::id()));
            let stderr = File::create(&stderr_path)
                .map_err(|source| TraciError::Io { context: format!("creating {}", stderr_path.display()), source })?;
            let mut command = Command::new(program);
            command
                .args(args)
                .arg("--remote-port")
                .arg(port.to_string())
                .envs(envs.iter().map(|(k, v)| (k.as_str(), v.as_str())))
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(stderr)
                .process_group(0);
            let parent = std::process::id();
            // SAFETY: the hook runs in the forked child before exec and calls only prctl and
            // getppid, thin system-call wrappers that take no lock; it allocates nothing.
            unsafe { command.pre_exec(move || die_with_parent(parent)) };
            let child = command.spawn().map_err(|e| {
                if reserved {
                    release(port);
                }
                TraciError::Spawn { program: program_s.clone(), reason: e.to_string(), stderr_tail: String::new() }
            })?;
            let mut proc = SumoProcess { child, port, stderr_path, program: program_s.clone(), reserved };
            match proc.connect() {
                Ok(stream) => return Ok((proc, stream)),
                Err(Start::Retry(e)) => last_err = Some(e), // proc dropped: killed and reaped
                Err(Start::Fatal(e)) => return Err(e),
            }
        }
        Err(last_err.expect("at least one attempt"))
    }

    fn connect(&mut self) -> Result<TcpStream, Start> {
        let deadline = Instant::now() + CONNECT_WINDOW;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                let stderr_tail = self.stderr_tail();
                let e = TraciError::Spawn {
                    program: self.program.clone(),
                    reason: format!("it exited with {status} before accepting a connection on port {}", self.port),
                    stderr_tail: stderr_tail.clone(),
                };
                return Err(if is_bind_failure(&stderr_tail) { Start::Retry(e) } else { Start::Fatal(e) });
            }
            let ready = match listener_of(self.port, self.child.id()) {
                Some(Listener::Child) | None => true, // ours, or no /proc to tell
                Some(Listener::Other | Listener::Nobody) => false,
            };
            let attempt = if ready {
                TcpStream::connect(("127.0.0.1", self.port))
            } else {
                Err(std::io::ErrorKind::NotConnected.into())
            };
            match attempt {
                Ok(s) => return Ok(s),
                Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                Err(e) => {
                    return Err(Start::Retry(TraciError::Spawn {
                        program: self.program.clone(),
                        reason: format!("no connection on port {} within {:?}: {e}", self.port, CONNECT_WINDOW),
                        stderr_tail: self.stderr_tail(),
                    }))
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
        if self.reserved {
            release(self.port);
        }
        let _ = std::fs::remove_file(&self.stderr_path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reserved_port_is_not_handed_out_again_until_released() {
        let p = free_port().unwrap();
        assert!(!reserve(p), "free_port reserved it");
        let q = free_port().unwrap();
        assert_ne!(p, q);
        release(p);
        assert!(reserve(p));
        release(p);
        release(q);
    }

    #[test]
    fn listening_sockets_from_a_proc_table() {
        // Port 0x1F90 = 8080 listening (0A) with inode 4242; the same port in an established
        // connection (01) and another listening port (0x07E8 = 2024) do not count.
        let table =
            "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode\n\
   0: 0100007F:1F90 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 4242 1 0 100 0 0 10 0\n\
   1: 0100007F:1F90 0100007F:D431 01 00000000:00000000 00:00000000 00000000     0        0 4343 1 0 20 4 30 10 -1\n\
   2: 00000000:07E8 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 352 1 0 100 0 0 10 0\n";
        assert_eq!(listening_inodes(table, 8080), vec![4242]);
        assert_eq!(listening_inodes(table, 2024), vec![352]);
        assert!(listening_inodes(table, 1).is_empty());
    }

    #[test]
    fn a_bind_failure_is_told_from_other_errors() {
        assert!(is_bind_failure("Error: tcpip::Socket::accept() Unable to create listening socket: Address already in use\nQuitting (on error)."));
        assert!(!is_bind_failure("Error: Cannot read file 'x.net.xml'.\nQuitting (on error)."));
    }

    #[test]
    fn this_process_listening_is_told_from_another() {
        let l = TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let port = l.local_addr().unwrap().port();
        if listener_of(port, std::process::id()).is_none() {
            return; // no /proc here
        }
        assert_eq!(listener_of(port, std::process::id()), Some(Listener::Child));
        assert_eq!(listener_of(port, 1), Some(Listener::Other));
        drop(l);
        assert_eq!(listener_of(port, std::process::id()), Some(Listener::Nobody));
    }
}
