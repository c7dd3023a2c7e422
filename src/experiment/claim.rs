//! Run claims: which process is making a run, so that two sweeps of one spec (two terminals,
//! two cluster tasks) never make the same run twice nor delete each other's runs.
//!
//! The protocol, for every backend that runs runs (this sweep today, a Slurm backend later):
//! 1. Before a run starts, [`acquire`] creates the claim file `<run dir>.claim` next to the run
//!    directory, exclusively (`O_CREAT|O_EXCL`), holding [`ClaimInfo`]: host, pid, start time and
//!    a heartbeat (Unix seconds), as `key: value` lines. Acquisition is serialised by an
//!    advisory lock on `<output dir>/.claims.lock`, held only while the claim is checked and
//!    written, so that taking over a dead claim is atomic too.
//! 2. While the run runs, a background thread rewrites the heartbeat every
//!    [`HEARTBEAT_EVERY`] (atomically: a temporary file renamed over the claim).
//! 3. The run ends by writing `DONE` or `FAILED` into its directory, and only then the claim is
//!    removed ([`Claim`]'s `Drop`; also on Ctrl-C, leaving an unfinished directory to redo).
//!
//! A claim is live, and its run `running`, unless it is dead by [`is_live`]'s rule: its host is
//! this host and its pid is not alive (no `/proc/<pid>`), or its heartbeat is older than
//! [`STALE_AFTER`] (the rule for claims of other hosts, and for a frozen process). Only a run
//! directory without `DONE`, `FAILED` or a live claim is stale, and only a stale one is cleared.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::error::{Error, Result};

/// How often a live claim's heartbeat is rewritten.
pub const HEARTBEAT_EVERY: Duration = Duration::from_secs(5);
/// A claim whose heartbeat is older than this is dead, whatever its host: 24 missed
/// heartbeats, far beyond a busy machine's scheduling delays or a slow shared file system.
pub const STALE_AFTER: Duration = Duration::from_secs(120);
/// The lock file serialising claim acquisition in an output directory.
pub const LOCK_FILE: &str = ".claims.lock";

/// What a claim file says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClaimInfo {
    pub host: String,
    pub pid: u32,
    /// When the claim was made, Unix seconds.
    pub start: u64,
    /// The last heartbeat, Unix seconds.
    pub heartbeat: u64,
}

impl ClaimInfo {
    fn render(&self) -> String {
        format!("host: {}\npid: {}\nstart: {}\nheartbeat: {}\n", self.host, self.pid, self.start, self.heartbeat)
    }

    /// Parses a claim file's text; `None` when a field is missing or malformed.
    pub fn parse(text: &str) -> Option<ClaimInfo> {
        let field = |key: &str| text.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix(": ").map(str::trim));
        Some(ClaimInfo {
            host: field("host")?.to_string(),
            pid: field("pid")?.parse().ok()?,
            start: field("start")?.parse().ok()?,
            heartbeat: field("heartbeat")?.parse().ok()?,
        })
    }
}

/// The liveness rule. Dead when `info`'s host is `this_host` and its pid is not alive, or when
/// its heartbeat is more than [`STALE_AFTER`] before `now` (all Unix seconds). A heartbeat in
/// the future (clocks of two hosts apart) counts as fresh.
pub fn is_live(info: &ClaimInfo, now: u64, this_host: &str, pid_alive: impl Fn(u32) -> bool) -> bool {
    if info.host == this_host && !pid_alive(info.pid) {
        return false;
    }
    now.saturating_sub(info.heartbeat) <= STALE_AFTER.as_secs()
}

/// Is process `pid` alive on this host?
pub fn pid_alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// This host's name (`/etc/hostname`, else `HOSTNAME`, else "localhost").
pub fn this_host() -> String {
    std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "localhost".into())
}

/// Unix seconds now.
pub fn unix_now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

/// The claim file of run directory `dir`: `<dir>.claim`, beside it (so clearing a stale
/// directory never removes a claim).
pub fn claim_path(dir: &Path) -> PathBuf {
    let mut name = dir.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".claim");
    dir.with_file_name(name)
}

/// The state of a run's claim.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClaimState {
    /// No claim file.
    Unclaimed,
    /// A process is making the run.
    Live(ClaimInfo),
    /// The claiming process is gone (or silent for longer than [`STALE_AFTER`]).
    Dead(Option<ClaimInfo>),
}

/// Reads and judges the claim of run directory `dir`. An unreadable claim (being written, or
/// damaged) counts as live while its file is younger than [`STALE_AFTER`].
pub fn state(dir: &Path) -> ClaimState {
    let path = claim_path(dir);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return if path.exists() { ClaimState::Live(unknown_claim()) } else { ClaimState::Unclaimed };
    };
    match ClaimInfo::parse(&text) {
        Some(info) if is_live(&info, unix_now(), &this_host(), pid_alive) => ClaimState::Live(info),
        Some(info) => ClaimState::Dead(Some(info)),
        None => {
            let age = std::fs::metadata(&path)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .unwrap_or_default();
            if age <= STALE_AFTER {
                ClaimState::Live(unknown_claim())
            } else {
                ClaimState::Dead(None)
            }
        }
    }
}

fn unknown_claim() -> ClaimInfo {
    ClaimInfo { host: "?".into(), pid: 0, start: 0, heartbeat: 0 }
}

/// A claim this process holds. Dropping it stops the heartbeat and removes the claim file.
#[derive(Debug)]
pub struct Claim {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    heartbeat: Option<JoinHandle<()>>,
}

/// Claims run directory `dir` for this process: `Ok(None)` when another live process holds it.
/// A dead claim is replaced. The caller checks `DONE`/`FAILED` again after acquiring, since
/// another sweep may have finished the run since it was planned.
pub fn acquire(dir: &Path) -> Result<Option<Claim>> {
    let out = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let lock_path = out.join(LOCK_FILE);
    let lock = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| Error::io(&lock_path, e))?;
    lock.lock().map_err(|e| Error::io(&lock_path, e))?;
    let path = claim_path(dir);
    match state(dir) {
        ClaimState::Live(_) => return Ok(None),
        ClaimState::Dead(_) => std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?,
        ClaimState::Unclaimed => {}
    }
    let now = unix_now();
    let info = ClaimInfo { host: this_host(), pid: std::process::id(), start: now, heartbeat: now };
    let mut file = match OpenOptions::new().write(true).create_new(true).open(&path) {
        Ok(f) => f,
        // Made by a process that does not take the lock: it holds the run.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Ok(None),
        Err(e) => return Err(Error::io(&path, e)),
    };
    file.write_all(info.render().as_bytes()).and_then(|_| file.sync_all()).map_err(|e| Error::io(&path, e))?;
    drop(lock);
    let stop = Arc::new(AtomicBool::new(false));
    let heartbeat = {
        let (stop, beat_path) = (stop.clone(), path.clone());
        std::thread::Builder::new()
            .name("claim-heartbeat".into())
            .spawn(move || beat(&beat_path, info, &stop))
            .map_err(|e| Error::io(&path, e))?
    };
    Ok(Some(Claim { path, stop, heartbeat: Some(heartbeat) }))
}

/// Rewrites the heartbeat every [`HEARTBEAT_EVERY`] until `stop`, while the claim is still ours.
fn beat(path: &Path, mut info: ClaimInfo, stop: &AtomicBool) {
    let tick = Duration::from_millis(100);
    let mut since = Duration::ZERO;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(tick);
        since += tick;
        if since < HEARTBEAT_EVERY {
            continue;
        }
        since = Duration::ZERO;
        let ours = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| ClaimInfo::parse(&t))
            .is_some_and(|c| c.pid == info.pid && c.start == info.start && c.host == info.host);
        if !ours {
            return; // taken over (we were silent too long) or removed: leave it alone
        }
        info.heartbeat = unix_now();
        let tmp = path.with_extension(format!("claim.tmp-{}", info.pid));
        if File::create(&tmp).and_then(|mut f| f.write_all(info.render().as_bytes())).is_ok() {
            let _ = std::fs::rename(&tmp, path);
        }
    }
}

impl Claim {
    /// The claim file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.heartbeat.take() {
            let _ = h.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn claim(host: &str, pid: u32, heartbeat: u64) -> ClaimInfo {
        ClaimInfo { host: host.into(), pid, start: 1_000, heartbeat }
    }

    #[test]
    fn liveness_rule() {
        let alive = |pid: u32| pid == 42;
        // This host, pid alive, heartbeat 5 s old: live.
        assert!(is_live(&claim("me", 42, 1_995), 2_000, "me", alive));
        // This host, pid gone: dead at once, however fresh the heartbeat.
        assert!(!is_live(&claim("me", 43, 2_000), 2_000, "me", alive));
        // Another host: its pid means nothing here; live while the heartbeat is at most
        // 120 s old: 2000 - 1880 = 120 is live, 2000 - 1879 = 121 is dead.
        assert!(is_live(&claim("other", 43, 1_880), 2_000, "me", alive));
        assert!(!is_live(&claim("other", 43, 1_879), 2_000, "me", alive));
        // This host, pid alive but silent for 121 s (frozen, or the pid reused): dead.
        assert!(!is_live(&claim("me", 42, 1_879), 2_000, "me", alive));
        // A heartbeat ahead of our clock counts as fresh.
        assert!(is_live(&claim("other", 1, 2_050), 2_000, "me", alive));
    }

    #[test]
    fn claim_files_round_trip_and_sit_beside_the_run() {
        let c = claim("node7", 1234, 1_010);
        assert_eq!(ClaimInfo::parse(&c.render()), Some(c));
        assert_eq!(ClaimInfo::parse("host: x\npid: 12\n"), None);
        assert_eq!(claim_path(Path::new("results/s/A-r0-abc")), Path::new("results/s/A-r0-abc.claim"));
    }

    #[test]
    fn acquire_is_exclusive_and_release_removes_the_claim() {
        let out = std::env::temp_dir().join(format!("brainsad-claim-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let dir = out.join("run-1");
        let first = acquire(&dir).unwrap().expect("unclaimed");
        assert!(matches!(state(&dir), ClaimState::Live(ref i) if i.pid == std::process::id()));
        assert!(acquire(&dir).unwrap().is_none(), "a live claim is not taken twice");
        drop(first);
        assert_eq!(state(&dir), ClaimState::Unclaimed);
        // A dead claim (a pid that is not running on this host) is taken over.
        let dead = ClaimInfo { host: this_host(), pid: u32::MAX, start: 1, heartbeat: unix_now() };
        std::fs::write(claim_path(&dir), dead.render()).unwrap();
        assert_eq!(state(&dir), ClaimState::Dead(Some(dead)));
        let taken = acquire(&dir).unwrap().expect("dead claims are replaced");
        assert!(std::fs::read_to_string(taken.path()).unwrap().contains(&format!("pid: {}", std::process::id())));
        drop(taken);
        let _ = std::fs::remove_dir_all(&out);
    }
}
