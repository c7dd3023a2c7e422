//! `brainsad bench train`: one real training run (real SUMO, the run directory's tables and
//! recording, the same code a sweep runs) with the per-step time of each phase (src/profile.rs):
//! the agent's parts, the environment, each writer; the remainder of the training round's wall
//! time that no phase accounts for; the whole process's wall time; steps per second; and the
//! projected wall time of a 150-episode run and of experiments/ablations.yaml at -j 1 and -j N;
//! and the step's compute floor at the machine's plain matmul rate ([`super::flops`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::experiment::run::PROFILE;
use crate::profile::{Phase, RunProfile};

#[derive(Debug, Clone)]
pub struct BenchTrainOptions {
    /// The scene to train on.
    pub scene: String,
    /// Training episodes (each up to 600 steps).
    pub episodes: u32,
    /// The learning benchmark's agent sizes (K 3, L 3, N_c 16, hidden 64) instead of the defaults.
    pub small: bool,
    /// Also write the Rerun recording, as sweeps do by default.
    pub trace: bool,
    /// The seed of the run.
    pub seed: u64,
    /// Where the run directory goes (default: a fresh temporary directory, removed after).
    pub keep: Option<PathBuf>,
    /// The spec whose runs the projection counts.
    pub project: PathBuf,
    /// Threads for candle's matmuls (set by the caller before any pool starts).
    pub threads: usize,
}

/// The spec of the benchmark's one run.
fn spec_text(args: &BenchTrainOptions, output: &Path) -> String {
    let agent = if args.small { "agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64}\n" } else { "" };
    format!(
        "name: bench-train\nscenes: [{}]\nmethods: [combo-01-full]\nrounds: 1\nepisodes: {}\neval_episodes: 0\nseed: {}\noutput: {}\ntrace: {{enabled: {}}}\n{agent}",
        args.scene,
        args.episodes,
        args.seed,
        output.display(),
        args.trace
    )
}

/// The breakdown as a Markdown table, from a run's profile and the process's wall time.
pub fn breakdown(p: &RunProfile, process_seconds: f64) -> String {
    let steps = p.steps.max(1) as f64;
    let ms = |s: f64| 1000.0 * s / steps;
    let mut out = String::new();
    let _ = writeln!(out, "| phase | calls | total (s) | per step (ms) | share of the training round |");
    let _ = writeln!(out, "|---|---|---|---|---|");
    for ph in Phase::ALL {
        let s = p.profile.seconds(ph);
        let _ = writeln!(
            out,
            "| {} | {} | {:.2} | {:.3} | {:.1}% |",
            ph.name(),
            p.profile.count(ph),
            s,
            ms(s),
            100.0 * s / p.train_seconds.max(1e-9)
        );
    }
    let accounted = p.profile.total();
    let rest = p.train_seconds - accounted;
    let _ = writeln!(
        out,
        "| (not in any phase) | | {:.2} | {:.3} | {:.1}% |",
        rest,
        ms(rest),
        100.0 * rest / p.train_seconds.max(1e-9)
    );
    let _ = writeln!(
        out,
        "| **training round** | {} steps, {} episodes | {:.2} | {:.3} | 100% |",
        p.steps,
        p.episodes,
        p.train_seconds,
        ms(p.train_seconds)
    );
    let agent: f64 = Phase::ALL.iter().filter(|ph| ph.is_agent()).map(|ph| p.profile.seconds(*ph)).sum();
    let env = p.profile.seconds(Phase::Environment) + p.profile.seconds(Phase::Reset);
    let writers =
        p.profile.seconds(Phase::Tables) + p.profile.seconds(Phase::Trace) + p.profile.seconds(Phase::Progress);
    let _ = writeln!(
        out,
        "\nAgent {:.3} ms a step, environment (SUMO + TraCI, resets included) {:.3} ms, writers {:.3} ms ({:.1}% of a step), outside the agent and SUMO {:.1}%. {:.0} steps a second. The run's wall time {:.2} s (start-up and metrics included), this process {:.2} s.",
        ms(agent),
        ms(env),
        ms(writers),
        100.0 * writers / p.train_seconds.max(1e-9),
        100.0 * (p.train_seconds - agent - env) / p.train_seconds.max(1e-9),
        steps / p.train_seconds.max(1e-9),
        p.wall_seconds,
        process_seconds
    );
    out
}

/// Projected wall times at this run's per-step time: a 150-episode run at `steps_per_episode`,
/// and the `runs` of a spec (None: it could not be read) at -j 1 and -j `jobs` (assuming the
/// jobs scale linearly on separate cores).
pub fn projection(p: &RunProfile, steps_per_episode: f64, runs: Option<usize>, jobs: usize) -> String {
    let per_step = p.train_seconds / p.steps.max(1) as f64;
    let run = 150.0 * steps_per_episode * per_step;
    let jobs = jobs.max(1);
    let one = format!("A 150-episode run at {steps_per_episode:.0} steps an episode: {:.1} min.", run / 60.0);
    match runs {
        Some(runs) => format!(
            "{one} {runs} such runs: {:.1} h at -j 1, {:.1} h at -j {jobs} (if -j {jobs} scaled linearly; measure with two of these benchmarks at once).",
            runs as f64 * run / 3600.0,
            runs as f64 * run / 3600.0 / jobs as f64
        ),
        None => format!("{one} No spec's runs projected."),
    }
}

pub fn run(args: &BenchTrainOptions, sumo_flag: Option<&Path>) -> Result<()> {
    let process = Instant::now();
    let sumo = crate::env::sumo::locate(sumo_flag)?;
    let tmp;
    let base = match &args.keep {
        Some(d) => d.clone(),
        None => {
            tmp = std::env::temp_dir().join(format!("brainsad-bench-train-{}", std::process::id()));
            tmp.clone()
        }
    };
    std::fs::create_dir_all(&base).map_err(|e| Error::io(&base, e))?;
    let spec_path = base.join("bench-train.yaml");
    std::fs::write(&spec_path, spec_text(args, &base.join("runs"))).map_err(|e| Error::io(&spec_path, e))?;
    let (_, runs) = crate::experiment::spec::load(&spec_path)?;
    let run =
        runs.into_iter().next().ok_or_else(|| Error::Usage("bench train: the spec expanded into no run".into()))?;
    let dir = base.join("runs").join(run.dir_name());
    let stop = AtomicBool::new(false);
    let progress =
        |done: u32, total: u32, sr: f64| eprintln!("bench train: episode {done}/{total}, SR so far {:.0}%", 100.0 * sr);
    crate::experiment::run::execute(&run, &dir, &sumo, &progress, &stop, None)?;
    let p = dir.join(PROFILE);
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    let prof: RunProfile = serde_json::from_str(&text).map_err(|e| Error::scene(&p, e.to_string()))?;
    let planned = match crate::experiment::spec::load(&args.project) {
        Ok((_, r)) => Some(r.len()),
        Err(e) => {
            eprintln!("bench train: no projection for a spec: {e}");
            None
        }
    };
    let jobs = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let sizes =
        if args.small { "the learning benchmark's sizes (K 3, L 3, N_c 16, hidden 64)" } else { "the default sizes" };
    println!(
        "# bench train: scene {}, {} episodes, combo-01-full at {sizes}, trace {}, {} matmul thread{} ({})\n",
        args.scene,
        args.episodes,
        if args.trace { "on" } else { "off" },
        args.threads,
        if args.threads == 1 { "" } else { "s" },
        crate::experiment::provenance::MATMUL
    );
    println!("{}", breakdown(&prof, process.elapsed().as_secs_f64()));
    let spe = prof.steps as f64 / prof.episodes.max(1) as f64;
    let name = match planned {
        Some(_) => args.project.display().to_string(),
        None => format!("{} not read; pass --project <spec.yaml>", args.project.display()),
    };
    println!("{} ({name})", projection(&prof, spe, planned, jobs));
    println!("(150-episode runs average fewer steps an episode than the first few: the learning benchmark's FULL runs on A averaged about 150; at that rate: {})", projection(&prof, 150.0, planned, jobs));
    // The step's compute floor: its matmuls at the rate of a plain one, measured now (after the
    // run, so the two do not share the cores), plus this run's SUMO and TraCI.
    let (_, gflops) = super::flops::plain_matmul(10)?;
    let env_ms = 1000.0 * (prof.profile.seconds(Phase::Environment) + prof.profile.seconds(Phase::Reset))
        / prof.steps.max(1) as f64;
    println!("\n{}", super::flops::floor_text(&super::flops::StepFlops::of(&run.agent), gflops, env_ms));
    if args.keep.is_none() {
        let _ = std::fs::remove_dir_all(&base);
    } else {
        println!("\nthe run directory: {}", dir.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::Profile;
    use std::time::Duration;

    #[test]
    fn the_breakdown_accounts_for_the_round_and_projects_by_steps() {
        // 100 steps: 0.5 s environment, 1.0 s M-step, 0.1 s tables, in a 2.0 s round: 0.4 s
        // (20%) in no phase; 20 ms a step, so 150 episodes x 100 steps = 300 s = 5.0 min, and
        // 60 runs 5 h at -j 1, 2.5 h at -j 2.
        let mut profile = Profile::new();
        for _ in 0..100 {
            profile.add(Phase::Environment, Duration::from_millis(5));
            profile.add(Phase::MStep, Duration::from_millis(10));
            profile.add(Phase::Tables, Duration::from_millis(1));
        }
        let p = RunProfile { steps: 100, episodes: 1, wall_seconds: 3.0, train_seconds: 2.0, profile };
        let b = breakdown(&p, 3.5);
        assert!(b.contains("| environment step | 100 | 0.50 | 5.000 | 25.0% |"), "{b}");
        assert!(b.contains("| (not in any phase) | | 0.40 | 4.000 | 20.0% |"), "{b}");
        assert!(b.contains("writers 1.000 ms (5.0% of a step)"), "{b}");
        let j = projection(&p, 100.0, Some(60), 2);
        assert!(j.contains("5.0 min") && j.contains("5.0 h at -j 1") && j.contains("2.5 h at -j 2"), "{j}");
        // A spec that could not be read projects no runs (not "0 such runs: 0.0 h").
        let none = projection(&p, 100.0, None, 2);
        assert!(none.contains("5.0 min") && !none.contains(" h at -j"), "{none}");
    }
}
