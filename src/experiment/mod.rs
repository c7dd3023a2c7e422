//! Experiments: a declarative spec ([`spec`], checked by [`spec_check`], its baselines'
//! config blocks read by [`baseline_spec`]) expands into a plan of
//! runs ([`sweep`]), each run executed in its own directory ([`run`], one run by id or index in
//! [`run_one`], claimed by one process at a time through [`claim`], on this machine or as a
//! Slurm job array, [`slurm`]); a run records its tables ([`tables`]), its Rerun recording
//! ([`trace`]) and its provenance ([`provenance`]), and ends with its metrics ([`metrics`]). A finished run's directory is read back through one
//! loader, [`finished::FinishedRun`].

pub mod baseline_spec;
pub mod claim;
pub(crate) mod finished;
pub mod metrics;
pub mod provenance;
pub mod run;
pub(crate) mod run_one;
pub(crate) mod slurm;
pub mod spec;
pub(crate) mod spec_check;
pub mod sweep;
pub mod tables;
pub mod trace;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// How a running command is asked to stop: `requested` (no new runs; running ones end after
/// their episode) and `interrupted` (it was Ctrl-C or SIGTERM, not `--fail-fast`). The command
/// line installs the one signal handler that sets both (`cli::install_stop`); library code
/// only reads them, and `--fail-fast` sets `requested`.
#[derive(Debug, Clone, Default)]
pub struct Stop {
    pub requested: Arc<AtomicBool>,
    pub interrupted: Arc<AtomicBool>,
}
