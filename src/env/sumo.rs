//! Finding SUMO, and installing the pinned one when there is none.
//!
//! Order: `--sumo PATH` (the sumo binary or a SUMO home), `SUMO_HOME`, `sumo` on PATH, the
//! per-user cache. When none has SUMO, eclipse-sumo 1.28.0 from PyPI is installed into the cache
//! with `python3 -m venv` + pip, once, under a file lock so parallel processes do not race.
//! The PyPI package's `bin/sumo` is a Python wrapper that runs the real binary as a child (so
//! killing the wrapper would orphan SUMO); we always resolve to the real binary.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::Error;

pub const PINNED_VERSION: &str = "1.28.0";

/// Where brainsad keeps per-user caches: `BRAINSAD_CACHE`, else `$XDG_CACHE_HOME/brainsad`,
/// else `~/.cache/brainsad`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("BRAINSAD_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("brainsad");
    }
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/tmp"));
    home.join(".cache").join("brainsad")
}

/// How a SUMO was found.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    Flag,
    SumoHome,
    Path,
    Cache,
    Installed,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Source::Flag => "--sumo",
            Source::SumoHome => "SUMO_HOME",
            Source::Path => "PATH",
            Source::Cache => "brainsad cache",
            Source::Installed => "brainsad cache (installed just now)",
        })
    }
}

/// A usable SUMO installation.
#[derive(Debug, Clone)]
pub struct Sumo {
    pub sumo: PathBuf,
    pub netconvert: PathBuf,
    /// SUMO_HOME to give child processes (data files, PROJ).
    pub home: Option<PathBuf>,
    /// "Eclipse SUMO sumo 1.28.0"
    pub version: String,
    pub source: Source,
}

fn venv_dir() -> PathBuf {
    cache_dir().join(format!("sumo-{PINNED_VERSION}"))
}

/// The real binaries inside an eclipse-sumo venv, if present.
fn venv_binaries(venv: &Path) -> Option<(PathBuf, PathBuf, PathBuf)> {
    let lib = venv.join("lib");
    for entry in std::fs::read_dir(&lib).ok()?.flatten() {
        let home = entry.path().join("site-packages").join("sumo");
        let sumo = home.join("bin").join("sumo");
        if sumo.is_file() {
            return Some((sumo, home.join("bin").join("netconvert"), home));
        }
    }
    None
}

/// Is `path` a script (the PyPI wrapper) rather than a binary?
fn is_script(path: &Path) -> bool {
    let mut buf = [0u8; 2];
    use std::io::Read;
    File::open(path).and_then(|mut f| f.read_exact(&mut buf)).map(|_| &buf == b"#!").unwrap_or(false)
}

/// From a `sumo` path (binary, PyPI wrapper, or a directory holding bin/sumo) to the binaries.
fn resolve(path: &Path) -> Option<(PathBuf, PathBuf, Option<PathBuf>)> {
    if path.is_dir() {
        let bin = path.join("bin").join("sumo");
        if bin.is_file() {
            return resolve(&bin).map(|(s, n, h)| (s, n, h.or(Some(path.to_path_buf()))));
        }
        return venv_binaries(path).map(|(s, n, h)| (s, n, Some(h)));
    }
    if !path.is_file() {
        return None;
    }
    if is_script(path) {
        // <venv>/bin/sumo -> <venv>/lib/python*/site-packages/sumo/bin/sumo
        let venv = path.parent()?.parent()?;
        return venv_binaries(venv).map(|(s, n, h)| (s, n, Some(h)));
    }
    let netconvert = path.with_file_name("netconvert");
    let home = path.parent().and_then(Path::parent).map(Path::to_path_buf);
    Some((path.to_path_buf(), netconvert, home))
}

fn version_of(sumo: &Path) -> Result<String, Error> {
    let out = Command::new(sumo)
        .arg("--version")
        .output()
        .map_err(|e| Error::Sumo(format!("{} --version failed to run: {e}", sumo.display())))?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find(|l| l.contains("SUMO"))
        .map(|l| l.trim().to_string())
        .ok_or_else(|| Error::Sumo(format!("{} --version printed no version line", sumo.display())))
}

fn which(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

fn make(found: (PathBuf, PathBuf, Option<PathBuf>), source: Source) -> Result<Sumo, Error> {
    let (sumo, netconvert, home) = found;
    if !netconvert.is_file() {
        return Err(Error::Sumo(format!(
            "found sumo at {} but no netconvert beside it at {}: install the whole SUMO package",
            sumo.display(),
            netconvert.display()
        )));
    }
    let version = version_of(&sumo)?;
    Ok(Sumo { sumo, netconvert, home, version, source })
}

/// Finds SUMO without installing it.
pub fn find(explicit: Option<&Path>) -> Result<Option<Sumo>, Error> {
    if let Some(p) = explicit {
        let found = resolve(p).ok_or_else(|| {
            Error::Sumo(format!(
                "--sumo {}: no sumo binary there; give the path of the sumo binary or of a SUMO home holding bin/sumo",
                p.display()
            ))
        })?;
        return make(found, Source::Flag).map(Some);
    }
    if let Some(home) = std::env::var_os("SUMO_HOME").filter(|h| !h.is_empty()) {
        let home = PathBuf::from(home);
        let found = resolve(&home).ok_or_else(|| {
            Error::Sumo(format!(
                "SUMO_HOME={} holds no bin/sumo: fix SUMO_HOME or unset it to let brainsad install SUMO {PINNED_VERSION}",
                home.display()
            ))
        })?;
        return make(found, Source::SumoHome).map(Some);
    }
    if let Some(found) = which("sumo").and_then(|p| resolve(&p)) {
        return make(found, Source::Path).map(Some);
    }
    if let Some((s, n, h)) = venv_binaries(&venv_dir()) {
        return make((s, n, Some(h)), Source::Cache).map(Some);
    }
    Ok(None)
}

/// Finds SUMO, installing the pinned eclipse-sumo into the cache when there is none.
pub fn locate(explicit: Option<&Path>) -> Result<Sumo, Error> {
    if let Some(s) = find(explicit)? {
        return Ok(s);
    }
    install()
}

/// Installs eclipse-sumo into the cache under a file lock (a second process waits, then finds it).
pub fn install() -> Result<Sumo, Error> {
    let cache = cache_dir();
    std::fs::create_dir_all(&cache).map_err(|e| Error::io(&cache, e))?;
    let lock_path = cache.join("sumo-install.lock");
    let lock = File::create(&lock_path).map_err(|e| Error::io(&lock_path, e))?;
    lock.lock().map_err(|e| Error::io(&lock_path, e))?;
    let venv = venv_dir();
    if let Some((s, n, h)) = venv_binaries(&venv) {
        return make((s, n, Some(h)), Source::Cache);
    }
    let python = which("python3").ok_or_else(|| {
        Error::Sumo(format!(
            "no SUMO found (no --sumo, SUMO_HOME or sumo on PATH) and no python3 to install it with: \
             install python3 with venv and pip (Debian: apt install python3-venv python3-pip), \
             or install SUMO {PINNED_VERSION} yourself and set SUMO_HOME"
        ))
    })?;
    eprintln!(
        "brainsad: no SUMO found; installing eclipse-sumo=={PINNED_VERSION} from PyPI into {} (once, about 0.5 GB)",
        venv.display()
    );
    let staging = cache.join(format!("sumo-{PINNED_VERSION}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    let run = |cmd: &mut Command, what: &str| -> Result<(), Error> {
        let out = cmd.output().map_err(|e| Error::Sumo(format!("{what} failed to start: {e}")))?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: Vec<&str> = err.lines().rev().take(8).collect();
            return Err(Error::Sumo(format!(
                "{what} failed ({}):\n{}\nCheck that PyPI is reachable, or install SUMO {PINNED_VERSION} and set SUMO_HOME",
                out.status,
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            )));
        }
        Ok(())
    };
    run(Command::new(&python).args(["-m", "venv"]).arg(&staging), "python3 -m venv")?;
    run(
        Command::new(staging.join("bin").join("pip"))
            .args(["install", "--quiet", "--disable-pip-version-check"])
            .arg(format!("eclipse-sumo=={PINNED_VERSION}")),
        "pip install eclipse-sumo",
    )?;
    // A venv's scripts name its absolute path; the real binaries do not, so moving the
    // finished venv into place is safe for what we use.
    std::fs::rename(&staging, &venv).map_err(|e| Error::io(&venv, e))?;
    let (s, n, h) = venv_binaries(&venv)
        .ok_or_else(|| Error::Sumo(format!("eclipse-sumo installed into {} but holds no bin/sumo", venv.display())))?;
    eprintln!("brainsad: SUMO {PINNED_VERSION} installed");
    make((s, n, Some(h)), Source::Installed)
}

impl Sumo {
    /// A Command for a SUMO tool with SUMO_HOME set for it.
    pub fn command(&self, program: &Path) -> Command {
        let mut c = Command::new(program);
        if let Some(h) = &self.home {
            c.env("SUMO_HOME", h);
        }
        c
    }
}
