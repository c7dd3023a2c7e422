//! Stage one of the command line: the raw flags of the spec commands (`plan`, `sweep`, `run`,
//! `status`, `report`) and of `bench`, as clap parses them, and their resolution into the
//! library's option structs (stage two: `experiment::sweep::SweepOptions`,
//! `report::ReportOptions`, `bench::*Options`, ...). Only this module and `cli/mod.rs` know
//! clap; the library takes the resolved options (and tests build them directly).

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use crate::bench::agent::BenchAgentOptions;
use crate::bench::env::BenchEnvOptions;
use crate::bench::learning::BenchLearningOptions;
use crate::bench::train::BenchTrainOptions;
use crate::experiment::run_one::{RunOptions, StatusOptions};
use crate::experiment::slurm::SlurmOptions;
use crate::experiment::sweep::{self, Backend, PlanOptions, Selection, Shard, SweepOptions};
use crate::report::{Format, ReportOptions};

/// Where a spec's runs go and which of them a command handles.
#[derive(Args, Debug, Default, Clone)]
pub struct SelectionArgs {
    /// The results directory (default: the spec's `output`, else results/<name>).
    #[arg(long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Only the runs matching every given key: --only scene=A,method=combo-01,variant=wide,round=0
    /// (a key given twice matches either value: --only scene=A,scene=B).
    #[arg(long, value_name = "KEY=VALUE,...", value_delimiter = ',')]
    pub only: Vec<String>,
}

impl SelectionArgs {
    pub fn resolve(self) -> Selection {
        Selection { output: self.output, only: self.only }
    }
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// Print the plan as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub select: SelectionArgs,
}

impl PlanArgs {
    pub fn resolve(self) -> PlanOptions {
        PlanOptions { spec: self.spec, json: self.json, select: self.select.resolve() }
    }
}

/// `--backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    Local,
    Slurm,
}

/// Parses `--shard i/n`.
fn parse_shard(s: &str) -> std::result::Result<Shard, String> {
    sweep::parse_shard(s)
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// Runs in parallel (default: the number of cores).
    #[arg(short = 'j', long)]
    pub jobs: Option<usize>,
    /// Also redo runs recorded as failed.
    #[arg(long)]
    pub rerun_failed: bool,
    /// Stop the sweep at the first run that fails for good (exit code 1).
    #[arg(long)]
    pub fail_fast: bool,
    /// Retries of a run failing for a transient reason (SUMO crashed, lost the connection or
    /// did not start; a file system error) before it is recorded as failed. Deterministic
    /// failures (a bad scene, a non-finite loss) are never retried.
    #[arg(long, default_value_t = 1)]
    pub retries: u32,
    /// Only the i-th of n disjoint slices of the plan (0 <= i < n): the runs at plan positions
    /// i, i + n, i + 2n, ... For any scheduler: a cron job, a Kubernetes indexed Job, GNU parallel.
    #[arg(long, value_name = "i/n", value_parser = parse_shard)]
    pub shard: Option<Shard>,
    /// Where the runs run: `local` (this machine, -j at once) or `slurm` (one job array).
    #[arg(long, value_enum, default_value_t = BackendArg::Local)]
    pub backend: BackendArg,
    #[command(flatten)]
    pub slurm: SlurmArgs,
    /// Also stream every running run to a Rerun viewer as it trains, one recording per run
    /// (start the viewer first: `brainsad view --live`; default address: the viewer's own).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = crate::experiment::trace::DEFAULT_LIVE_URL)]
    pub live: Option<String>,
    #[command(flatten)]
    pub select: SelectionArgs,
}

impl SweepArgs {
    pub fn resolve(self) -> SweepOptions {
        SweepOptions {
            spec: self.spec,
            jobs: self.jobs,
            rerun_failed: self.rerun_failed,
            fail_fast: self.fail_fast,
            retries: self.retries,
            shard: self.shard,
            backend: match self.backend {
                BackendArg::Local => Backend::Local,
                BackendArg::Slurm => Backend::Slurm,
            },
            slurm: self.slurm.resolve(),
            live: self.live,
            select: self.select.resolve(),
        }
    }
}

/// Flags of the Slurm backend (`sweep --backend slurm`).
#[derive(Args, Debug, Default, Clone)]
#[command(next_help_heading = "Slurm backend (--backend slurm)")]
pub struct SlurmArgs {
    /// The partition (sbatch --partition).
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// Each task's time limit (sbatch --time: minutes, or [D-]HH:MM:SS).
    #[arg(long, value_name = "T")]
    pub time: Option<String>,
    /// Memory per CPU (sbatch --mem-per-cpu, e.g. 2G).
    #[arg(long, value_name = "M")]
    pub mem_per_cpu: Option<String>,
    /// At most N tasks of the array at once (the array's %N).
    #[arg(long, value_name = "N")]
    pub array_parallelism: Option<usize>,
    /// One more argument for sbatch, as is (repeat it: --sbatch-arg=--account=lab --sbatch-arg=--qos=low).
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// Submit and return; `brainsad status SPEC` shows the progress later.
    #[arg(long)]
    pub no_wait: bool,
    /// The node-local directory each task builds its scene cache (and, without SUMO on the node,
    /// its SUMO install) in; default `${TMPDIR:-/tmp}/brainsad-$USER` on the node.
    #[arg(long, value_name = "DIR")]
    pub scratch: Option<PathBuf>,
    /// Seconds between two squeue polls (well under Slurm's MinJobAge, 300 s by default, after
    /// which finished tasks vanish from squeue).
    #[arg(long, value_name = "SECONDS")]
    pub poll: Option<u64>,
}

impl SlurmArgs {
    pub fn resolve(self) -> SlurmOptions {
        SlurmOptions {
            partition: self.partition,
            time: self.time,
            mem_per_cpu: self.mem_per_cpu,
            array_parallelism: self.array_parallelism,
            sbatch_args: self.sbatch_args,
            no_wait: self.no_wait,
            scratch: self.scratch,
            poll: self.poll,
        }
    }
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    /// The run: its id (first column of `brainsad plan`), its slug or its directory name.
    #[arg(long, value_name = "RUN-ID", required_unless_present = "index", conflicts_with = "index")]
    pub id: Option<String>,
    /// The run at position N (0 is the first) of the plan's order, or of --manifest's lines.
    #[arg(long, value_name = "N")]
    pub index: Option<usize>,
    /// A manifest written by a backend (one run id per line, `#` comments): --index N picks
    /// its N-th id. While another live process holds that run, waits for it (a requeued task
    /// waits for its previous attempt's claim to die), then goes on.
    #[arg(long, value_name = "FILE", requires = "index")]
    pub manifest: Option<PathBuf>,
    /// Retries of a transient failure (as `sweep --retries`).
    #[arg(long, default_value_t = 1)]
    pub retries: u32,
    /// Redo the run when it is recorded as failed.
    #[arg(long)]
    pub rerun_failed: bool,
    #[command(flatten)]
    pub select: SelectionArgs,
}

impl RunArgs {
    pub fn resolve(self) -> RunOptions {
        RunOptions {
            spec: self.spec,
            id: self.id,
            index: self.index,
            manifest: self.manifest,
            retries: self.retries,
            rerun_failed: self.rerun_failed,
            select: self.select.resolve(),
        }
    }
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    /// The experiment spec (YAML).
    pub spec: PathBuf,
    #[command(flatten)]
    pub select: SelectionArgs,
}

impl StatusArgs {
    pub fn resolve(self) -> StatusOptions {
        StatusOptions { spec: self.spec, select: self.select.resolve() }
    }
}

/// A report's output format (`--format`).
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormatArg {
    /// report.md: the tables and the figures' links.
    Md,
    /// One CSV per table.
    Csv,
    /// report.json: every cell.
    Json,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The experiment spec whose runs are reported (its plan, read from its output directory).
    pub spec: PathBuf,
    /// Output formats, comma-separated: md, csv, json.
    #[arg(long, value_enum, default_value = "md,csv,json", value_delimiter = ',')]
    pub format: Vec<FormatArg>,
    /// Where to write the report (default: <the spec's output>/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// First recompute every done run's metrics.json from its step and episode tables (with
    /// this binary's metrics definition).
    #[arg(long)]
    pub recompute: bool,
    /// The runs' directory and a subset of them, as for `sweep` (--output DIR, --only ...).
    #[command(flatten)]
    pub select: SelectionArgs,
}

impl ReportArgs {
    pub fn resolve(self) -> ReportOptions {
        let format = self
            .format
            .iter()
            .map(|f| match f {
                FormatArg::Md => Format::Md,
                FormatArg::Csv => Format::Csv,
                FormatArg::Json => Format::Json,
            })
            .collect();
        ReportOptions {
            spec: self.spec,
            format,
            out: self.out,
            recompute: self.recompute,
            select: self.select.resolve(),
        }
    }
}

#[derive(Args, Debug)]
pub struct BenchEnvArgs {
    /// Scene to measure on.
    #[arg(long, default_value = "C")]
    pub scene: String,
    /// Episodes (one seed each) to time.
    #[arg(long, default_value_t = 5)]
    pub episodes: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Skip the Python client comparator.
    #[arg(long)]
    pub no_python: bool,
    /// Observe only the sensing radius (no scene-wide poses) instead of full observations.
    #[arg(long)]
    pub sensing_only: bool,
}

impl BenchEnvArgs {
    pub fn resolve(self) -> BenchEnvOptions {
        BenchEnvOptions {
            scene: self.scene,
            episodes: self.episodes,
            seed: self.seed,
            no_python: self.no_python,
            sensing_only: self.sensing_only,
        }
    }
}

#[derive(Args, Debug)]
pub struct BenchAgentArgs {
    /// Repetitions of each measured operation.
    #[arg(long, default_value_t = 30)]
    pub reps: usize,
    /// Threads for candle's matmuls (the targets are for one).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

impl BenchAgentArgs {
    pub fn resolve(self) -> BenchAgentOptions {
        BenchAgentOptions { reps: self.reps, threads: self.threads }
    }
}

#[derive(Args, Debug)]
pub struct BenchLearningArgs {
    /// The learning spec.
    #[arg(long, default_value = "experiments/learning.yaml")]
    pub spec: PathBuf,
    /// Runs in parallel (default: the number of cores).
    #[arg(short = 'j', long)]
    pub jobs: Option<usize>,
    /// Episodes per window of the tables.
    #[arg(long, default_value_t = 25)]
    pub window: u32,
    /// Only tabulate the runs already finished; run nothing.
    #[arg(long)]
    pub no_run: bool,
}

impl BenchLearningArgs {
    pub fn resolve(self) -> BenchLearningOptions {
        BenchLearningOptions { spec: self.spec, jobs: self.jobs, window: self.window, no_run: self.no_run }
    }
}

#[derive(Args, Debug)]
pub struct BenchTrainArgs {
    /// The scene to train on.
    #[arg(long, default_value = "A")]
    pub scene: String,
    /// Training episodes (each up to 600 steps).
    #[arg(long, default_value_t = 4)]
    pub episodes: u32,
    /// The learning benchmark's agent sizes (K 3, L 3, N_c 16, hidden 64) instead of the defaults.
    #[arg(long)]
    pub small: bool,
    /// Also write the Rerun recording, as sweeps do by default.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub trace: bool,
    /// The seed of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where the run directory goes (default: a fresh temporary directory, removed after).
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// The spec whose runs the projection counts.
    #[arg(long, default_value = "experiments/ablations.yaml")]
    pub project: PathBuf,
    /// Threads for candle's matmuls (1: what each run of a sweep gets, at any -j).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

impl BenchTrainArgs {
    pub fn resolve(self) -> BenchTrainOptions {
        BenchTrainOptions {
            scene: self.scene,
            episodes: self.episodes,
            small: self.small,
            trace: self.trace,
            seed: self.seed,
            keep: self.keep,
            project: self.project,
            threads: self.threads,
        }
    }
}
