//! `brainsad view <run-dir | file.rrd>`: opens a recording in the Rerun viewer when it is
//! installed (the PyPI rerun-sdk matching our crate, 0.36.3), else says how to install it;
//! `--print` lists the recording's entity paths, row counts and timelines without a viewer.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::error::{Error, Result};

pub const VIEWER_VERSION: &str = "0.36.3";

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// A run directory (its trace.rrd) or an .rrd file.
    pub target: PathBuf,
    /// Print the entity paths, rows and timelines instead of opening the viewer.
    #[arg(long)]
    pub print: bool,
}

fn viewer() -> Option<PathBuf> {
    let cached = crate::sumo::cache_dir().join(format!("rerun-sdk-{VIEWER_VERSION}")).join("bin").join("rerun");
    if cached.is_file() {
        return Some(cached);
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("rerun")).find(|p| p.is_file())
}

pub fn resolve(target: &Path) -> Result<PathBuf> {
    let file = if target.is_dir() { target.join(crate::trace::TRACE_FILE) } else { target.to_path_buf() };
    if !file.is_file() {
        return Err(Error::Usage(format!(
            "{}: no recording there (a run directory holds trace.rrd once its first episode is written)",
            file.display()
        )));
    }
    Ok(file)
}

pub fn view(args: &ViewArgs) -> Result<()> {
    let file = resolve(&args.target)?;
    if args.print {
        for (entity, s) in crate::trace::summarize(&file)? {
            let timelines: Vec<&str> = s.timelines.iter().map(String::as_str).collect();
            let stat = if s.is_static { format!(" (+{} static)", s.static_rows) } else { String::new() };
            println!("{entity:40} {:6} rows{stat}  {}", s.rows, timelines.join(", "));
        }
        return Ok(());
    }
    match viewer() {
        Some(v) => {
            let status = std::process::Command::new(&v).arg(&file).status().map_err(|e| Error::Usage(format!("{} failed to start: {e}", v.display())))?;
            if !status.success() {
                return Err(Error::Usage(format!("{} exited with {status}", v.display())));
            }
            Ok(())
        }
        None => {
            let venv = crate::sumo::cache_dir().join(format!("rerun-sdk-{VIEWER_VERSION}"));
            Err(Error::Usage(format!(
                "the Rerun viewer is not installed. Install the one matching brainsad's recordings:\n  \
                 python3 -m venv {v} && {v}/bin/pip install rerun-sdk=={VIEWER_VERSION}\n\
                 then run this command again (or `{v}/bin/rerun {f}`); `brainsad view {f} --print` lists the recording without a viewer",
                v = venv.display(),
                f = file.display()
            )))
        }
    }
}
