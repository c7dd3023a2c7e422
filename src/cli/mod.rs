//! The command line: raw flags parsed by clap (stage one), then resolved into SUMO, scenes and
//! policies (stage two), then the command runs. `main` only maps the result to an exit code.

pub(crate) mod args;
pub mod view;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::env::scripted::{Scripted, SplitMix64};
use crate::env::sumo::{self, Sumo};
use crate::env::sumo_env::{EnvOptions, SumoEnv};
use crate::error::{Error, Result};
use crate::scene;
use crate::scene::prepare::{self, CustomEgo};

#[derive(Parser, Debug)]
#[command(name = "brainsad", version, about = "Brain-SAD safe-driving RL on SUMO: scenes, rollouts, benchmarks")]
pub struct Cli {
    /// The sumo binary (or a SUMO home) to use; default: SUMO_HOME, PATH, then brainsad's cache
    /// (installing eclipse-sumo there when none is found).
    #[arg(long, global = true, value_name = "PATH")]
    pub sumo: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Which SUMO is used (path, version) and where the caches live.
    Doctor,
    /// List, build and roll out scenes.
    #[command(subcommand)]
    Scene(SceneCommand),
    /// The runs an experiment spec expands into, with their status.
    Plan(args::PlanArgs),
    /// Run an experiment spec's runs (skipping completed ones), here or as a Slurm job array.
    Sweep(args::SweepArgs),
    /// Make exactly one run of a spec (--id RUN-ID or --index N), with a sweep's claims and markers.
    Run(args::RunArgs),
    /// A spec's progress, read from its run directories (failures with their reasons).
    Status(args::StatusArgs),
    /// Tables 1-5, differences against FULL and training curves for one spec's runs.
    Report(args::ReportArgs),
    /// Open a run's Rerun recording in the viewer (or --print its contents).
    View(crate::cli::view::ViewArgs),
    /// Benchmarks, reported as ratios against comparators measured in the same run.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand, Debug)]
pub enum SceneCommand {
    /// The built-in scenes.
    List,
    /// Write a scene's SUMO files (cached) and print where they are.
    Build {
        /// A built-in scene name, or a scene .yaml.
        scene: String,
    },
    /// Drive a scripted policy through a scene and write one CSV row per step.
    Rollout(RolloutArgs),
}

#[derive(Args, Debug)]
pub struct ScenarioArgs {
    /// A built-in scene (A, B, C, stress), a scene .yaml, or a custom .sumocfg / .net.xml.
    pub scene: String,
    /// Custom scenario: the id of the ego vehicle in its routes.
    #[arg(long, allow_hyphen_values = true)]
    pub ego: Option<String>,
    /// Custom scenario: insert the ego on these edges (comma-separated; ids may start with '-',
    /// as netedit's reverse edges do: --ego-route -E1,E3) instead.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub ego_route: Option<Vec<String>>,
    /// Custom scenario: the inserted ego's depart time, s.
    #[arg(long, default_value_t = 0.0)]
    pub ego_depart: f64,
    /// Override the scene's step cap (0.1 s simulation steps).
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// Hold each action for this many 0.1 s simulation steps (the spec's `action_repeat`).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub action_repeat: u32,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
pub enum PolicyKind {
    /// The fixed --action.
    Constant,
    /// IDM car-following; yields to vehicles with a short predicted TTC.
    Idm,
    /// IDM that also waits for approaching front-half traffic (oncoming included) to pass.
    Cautious,
    /// Uniform in [-1, 1]^2, seeded by --seed.
    Random,
}

#[derive(Args, Debug)]
pub struct RolloutArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[arg(long, value_enum, default_value_t = PolicyKind::Idm)]
    pub policy: PolicyKind,
    /// The constant policy's action "steer,accel", each in [-1, 1].
    #[arg(long, default_value = "0,0", allow_hyphen_values = true)]
    pub action: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value_t = 1)]
    pub episodes: u32,
    /// CSV output file (one row per step).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Environment steps per second on scene C, against the Python TraCI client and SUMO alone.
    Env(args::BenchEnvArgs),
    /// One online step and one offline update of the agent at default sizes on one thread.
    Agent(args::BenchAgentArgs),
    /// Does Brain-SAD learn? Trains the learning spec (FULL, long-only, short-only and the
    /// scripted drivers on scenes A and B, 3 seeds) and tabulates every run per window.
    Learning(args::BenchLearningArgs),
    /// One real training run with the time of each phase per step (agent parts, SUMO, each
    /// writer) and the projected wall time of 150-episode runs and of ablations.yaml.
    Train(args::BenchTrainArgs),
}

/// Parses `--action "s,a"`.
pub fn parse_action(s: &str) -> Result<[f32; 2]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad =
        || Error::Usage(format!("--action '{s}': expected 'steer,accel' with both in [-1, 1], e.g. --action 0,0.5"));
    if parts.len() != 2 {
        return Err(bad());
    }
    let steer: f32 = parts[0].parse().map_err(|_| bad())?;
    let accel: f32 = parts[1].parse().map_err(|_| bad())?;
    if !(-1.0..=1.0).contains(&steer) || !(-1.0..=1.0).contains(&accel) {
        return Err(bad());
    }
    Ok([steer, accel])
}

impl ScenarioArgs {
    pub fn custom(&self) -> CustomEgo {
        CustomEgo { id: self.ego.clone(), route: self.ego_route.clone(), depart: self.ego_depart }
    }
    /// Stage two: the environment for these arguments.
    pub fn open_env(&self, sumo: &Sumo, record_poses: bool) -> Result<SumoEnv> {
        let scene = prepare::prepare(&self.scene, sumo, &self.custom())?;
        let opts = EnvOptions {
            record_poses,
            max_steps: self.max_steps,
            action_repeat: self.action_repeat,
            ..EnvOptions::default()
        };
        SumoEnv::new(sumo, scene, opts)
    }
}

/// Installs the process's one Ctrl-C / SIGTERM handler: it asks the running command to stop
/// (after the running episodes), saying `message` once.
fn install_stop(message: Option<&'static str>) -> crate::experiment::Stop {
    let stop = crate::experiment::Stop::default();
    let (requested, interrupted) = (stop.requested.clone(), stop.interrupted.clone());
    let _ = ctrlc::set_handler(move || {
        if let Some(m) = message {
            eprintln!("{m}");
        }
        interrupted.store(true, std::sync::atomic::Ordering::SeqCst);
        requested.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    stop
}

/// Sets how many threads candle's CPU matmuls use: once, here, before any pool starts. Rayon's
/// global pool and candle's gemm read RAYON_NUM_THREADS; MKL's OpenMP threads (the `mkl` cargo
/// feature, docs/performance.md) read MKL_NUM_THREADS at its first call.
fn set_matmul_threads(n: usize) {
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    std::env::set_var("MKL_NUM_THREADS", n.to_string());
}

/// Keeps freed memory in the process for reuse: no trimming of the heap's top, and blocks up
/// to 32 MiB from the heap instead of mappings of their own (32 MiB is the most glibc accepts
/// before 2.35; a training step's largest tensors, the E-step critics' [2, 544, 256] hidden
/// layers, are about 1 MiB). Candle allocates a fresh buffer for every tensor op, and a
/// training step frees tens of megabytes of them; glibc's defaults give large freed blocks
/// back to the kernel, so the next step's buffers arrive as new zero-filled pages. `bench train` on A (3 episodes) measured 865,000-930,000
/// minor page faults and 2.1-2.9 s of kernel time with the defaults, 23,400 and 0.3 s with these
/// settings, peak RSS 83 MiB against 86 (docs/performance.md, "Page faults and the normals").
/// Called once, from [`run`], before any thread starts; a no-op where the C library is not glibc.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // glibc's malloc.h. Setting either also stops glibc adjusting both as blocks are freed,
        // so the trim threshold is set only once the mmap threshold was accepted (a refused
        // one would stay at its 128 KiB start).
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        // SAFETY: mallopt only sets allocator parameters, before other threads exist; a refused
        // value (it returns 0) changes nothing.
        unsafe {
            if mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1 {
                mallopt(M_TRIM_THRESHOLD, i32::MAX);
            }
        }
    }
}

pub fn run(cli: Cli) -> Result<()> {
    keep_freed_memory();
    let sumo_flag = cli.sumo.as_deref();
    match cli.command {
        Command::Doctor => doctor(sumo_flag),
        Command::Scene(SceneCommand::List) => {
            for (name, _) in scene::BUILTIN {
                let s = scene::builtin(name).expect("built-in");
                println!("{name:8} {:5} steps  {}", s.max_steps, s.description);
            }
            Ok(())
        }
        Command::Scene(SceneCommand::Build { scene: name }) => {
            let sumo = sumo::locate(sumo_flag)?;
            let p = prepare::prepare(&name, &sumo, &CustomEgo::default())?;
            println!("scene {} built in {}", p.name, p.dir.display());
            println!("  network: {}", p.net_file.display());
            println!("  config:  {}", p.dir.join("scene.sumocfg").display());
            Ok(())
        }
        Command::Scene(SceneCommand::Rollout(args)) => rollout(sumo_flag, args),
        Command::Plan(args) => crate::experiment::sweep::plan(&args.resolve()),
        Command::Sweep(args) => {
            let options = args.resolve();
            let stop = if options.backend == crate::experiment::sweep::Backend::Slurm {
                install_stop(None)
            } else {
                set_matmul_threads(crate::experiment::sweep::matmul_threads());
                install_stop(Some("\nbrainsad: stopping after the running episodes (completed runs are kept)"))
            };
            let s = crate::experiment::sweep::sweep(&options, sumo_flag, &stop)?;
            if s.interrupted {
                return Err(Error::Interrupted);
            }
            if !s.failed.is_empty() {
                return Err(Error::SweepFailed { failed: s.failed.len() });
            }
            Ok(())
        }
        Command::Run(args) => {
            set_matmul_threads(crate::experiment::sweep::matmul_threads());
            let stop = install_stop(Some("brainsad: stopping after the running episode (the run is left to redo)"));
            crate::experiment::run_one::run(&args.resolve(), sumo_flag, &stop)
        }
        Command::Status(args) => crate::experiment::run_one::status(&args.resolve()),
        Command::Report(args) => crate::report::report(&args.resolve()),
        Command::View(args) => crate::cli::view::view(&args),
        Command::Bench(BenchCommand::Env(args)) => crate::bench::env::run(sumo_flag, &args.resolve()),
        Command::Bench(BenchCommand::Agent(args)) => {
            set_matmul_threads(args.threads);
            crate::bench::agent::run(&args.resolve())
        }
        Command::Bench(BenchCommand::Learning(args)) => {
            set_matmul_threads(crate::experiment::sweep::matmul_threads());
            let stop = install_stop(Some("\nbrainsad: stopping after the running episodes (completed runs are kept)"));
            crate::bench::learning::run(&args.resolve(), sumo_flag, &stop)
        }
        Command::Bench(BenchCommand::Train(args)) => {
            set_matmul_threads(args.threads);
            crate::bench::train::run(&args.resolve(), sumo_flag)
        }
    }
}

fn doctor(sumo_flag: Option<&std::path::Path>) -> Result<()> {
    let sumo = sumo::locate(sumo_flag)?;
    println!("sumo:       {}", sumo.sumo.display());
    println!("netconvert: {}", sumo.netconvert.display());
    println!("version:    {}", sumo.version);
    println!("found via:  {}", sumo.source);
    if let Some(h) = &sumo.home {
        println!("SUMO_HOME:  {}", h.display());
    }
    println!("cache:      {}", sumo::cache_dir().display());
    println!("scenes:     {}", sumo::cache_dir().join("scenes").display());
    if !sumo.version.contains(sumo::PINNED_VERSION) {
        println!("note: brainsad is tested with SUMO {}", sumo::PINNED_VERSION);
    }
    Ok(())
}

fn rollout(sumo_flag: Option<&std::path::Path>, args: RolloutArgs) -> Result<()> {
    let action = parse_action(&args.action)?;
    if args.episodes == 0 {
        return Err(Error::Usage("--episodes must be at least 1".into()));
    }
    let sumo = sumo::locate(sumo_flag)?;
    // With every vehicle's pose, so the CSV's `vehicles` column counts the whole scene.
    let mut env = args.scenario.open_env(&sumo, true)?;
    let mut policy = match args.policy {
        PolicyKind::Constant => Scripted::Constant(action),
        PolicyKind::Random => Scripted::Random(SplitMix64::new(args.seed)),
        PolicyKind::Idm => Scripted::idm(&env, false),
        PolicyKind::Cautious => Scripted::idm(&env, true),
    };
    let mut file = match &args.out {
        Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p).map_err(|e| Error::io(p, e))?)),
        None => None,
    };
    let out = file.as_mut().map(|f| f as &mut dyn std::io::Write);
    let summaries = crate::episode::csv::rollout(&mut env, &mut policy, args.seed, args.episodes, out, |s| {
        println!(
            "episode {} seed {}: {} after {} steps ({:.1} s), reward {:.2}, cost {:.2}",
            s.episode,
            s.seed,
            s.ending.as_str(),
            s.steps,
            s.end_time - s.start_time,
            s.total_reward,
            s.total_cost
        );
    })?;
    let ok = summaries.iter().filter(|s| s.ending == crate::env::Ending::Success).count();
    println!("{ok}/{} episodes reached the goal", summaries.len());
    if let Some(p) = &args.out {
        println!("steps written to {}", p.display());
    }
    Ok(())
}
