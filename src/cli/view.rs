//! `brainsad view`: opens a run's recordings (its trace.rrd: one recording per recorded
//! episode), or every run's under a results directory, in the Rerun viewer matching the rerun
//! crate that wrote them (the PyPI rerun-sdk 0.36.3, looked for in the cache, then on PATH;
//! without it, says how to install it); `--live` starts that viewer empty, listening for
//! `brainsad sweep --live`; `--print` lists the recordings, their properties and entities
//! without a viewer.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::error::{Error, Result};

pub const VIEWER_VERSION: &str = "0.36.3";

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// A run directory (its trace.rrd), a results directory (every run's), or an .rrd file.
    #[arg(required_unless_present = "live")]
    pub target: Option<PathBuf>,
    /// Print the recordings (name, properties, entity paths, rows, timelines) instead.
    #[arg(long, conflicts_with = "live")]
    pub print: bool,
    /// Start the viewer empty, listening for `brainsad sweep --live`.
    #[arg(long)]
    pub live: bool,
}

/// Where `install_hint` puts the viewer.
pub fn viewer_venv() -> PathBuf {
    crate::env::sumo::cache_dir().join(format!("rerun-sdk-{VIEWER_VERSION}"))
}

/// The viewer: the cached rerun-sdk 0.36.3, else a `rerun` on PATH.
pub fn viewer() -> Option<PathBuf> {
    let cached = viewer_venv().join("bin").join("rerun");
    if cached.is_file() {
        return Some(cached);
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("rerun")).find(|p| p.is_file())
}

/// The version a viewer reports ("rerun-cli 0.36.3 ..." -> "0.36.3").
pub fn viewer_version(viewer: &Path) -> Option<String> {
    let o = std::process::Command::new(viewer).arg("--version").output().ok()?;
    String::from_utf8_lossy(&o.stdout).split_whitespace().nth(1).map(str::to_string)
}

pub fn install_hint() -> String {
    let v = viewer_venv();
    format!("python3 -m venv {v} && {v}/bin/pip install rerun-sdk=={VIEWER_VERSION}", v = v.display())
}

/// The recordings `target` names: its own trace.rrd, an .rrd, or every run's under it.
pub fn resolve(target: &Path) -> Result<Vec<PathBuf>> {
    if target.is_file() {
        return Ok(vec![target.to_path_buf()]);
    }
    let own = target.join(crate::experiment::trace::TRACE_FILE);
    if own.is_file() {
        return Ok(vec![own]);
    }
    let mut files: Vec<PathBuf> = if target.is_dir() {
        crate::experiment::run::find_runs(target)
            .into_iter()
            .map(|d| d.join(crate::experiment::trace::TRACE_FILE))
            .filter(|f| f.is_file())
            .collect()
    } else {
        Vec::new()
    };
    files.sort();
    if files.is_empty() {
        return Err(Error::Usage(format!(
            "{}: no recording there (a run directory holds trace.rrd once its first recorded episode ends; a results directory, its runs' recordings)",
            own.display()
        )));
    }
    Ok(files)
}

/// The listing of `--print`.
fn listing(files: &[PathBuf]) -> Result<String> {
    use std::fmt::Write;
    let mut out = String::new();
    for file in files {
        let size = std::fs::metadata(file).map(|m| m.len()).unwrap_or(0);
        let recs = crate::experiment::trace::recordings(file)?;
        let _ = writeln!(out, "{} ({:.2} MB, {} recordings)", file.display(), size as f64 / 1e6, recs.len());
        for r in recs {
            let _ = writeln!(out, "  recording \"{}\"", r.name);
            for (k, v) in r.properties.iter().filter(|(k, _)| !k.ends_with("/config")) {
                let _ = writeln!(out, "    {k:24} {v}");
            }
            for (entity, s) in &r.entities {
                let timelines: Vec<&str> =
                    s.timelines.iter().filter(|t| *t != "log_time").map(String::as_str).collect();
                let stat = if s.is_static { format!(" (+{} static)", s.static_rows) } else { String::new() };
                let _ = writeln!(out, "    {entity:38} {:6} rows{stat}  {}", s.rows, timelines.join(", "));
            }
        }
    }
    Ok(out)
}

pub fn view(args: &ViewArgs) -> Result<()> {
    let files = match &args.target {
        Some(t) => resolve(t)?,
        None => Vec::new(),
    };
    if args.print {
        return crate::experiment::sweep::print_quietly(&listing(&files)?);
    }
    let Some(v) = viewer() else {
        let then = match files.first() {
            Some(f) => format!(
                " (or `{}/bin/rerun {}`); `brainsad view {} --print` lists the recording without a viewer",
                viewer_venv().display(),
                f.display(),
                f.display()
            ),
            None => String::new(),
        };
        return Err(Error::Tool(format!(
            "the Rerun viewer is not installed. Install the one matching brainsad's recordings:\n  {}\nthen run this command again{then}",
            install_hint()
        )));
    };
    match viewer_version(&v) {
        Some(found) if found == VIEWER_VERSION => {}
        found => eprintln!(
            "note: {} is rerun {}, the recordings are written by rerun {VIEWER_VERSION} (newer viewers migrate them on load); for the exact match: {}",
            v.display(),
            found.as_deref().unwrap_or("of an unknown version"),
            install_hint()
        ),
    }
    if args.live {
        eprintln!(
            "viewer listening on {}: run `brainsad sweep <spec> --live` now",
            crate::experiment::trace::DEFAULT_LIVE_URL
        );
    }
    let status = std::process::Command::new(&v)
        .args(&files)
        .status()
        .map_err(|e| Error::Tool(format!("{} failed to start: {e}", v.display())))?;
    if !status.success() {
        return Err(Error::Tool(format!("{} exited with {status}", v.display())));
    }
    Ok(())
}
