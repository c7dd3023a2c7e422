//! `brainsad bench env`: environment steps per second on scene C with full observations, next
//! to (1) the official Python TraCI client making the same per-step queries on the same scene
//! and seeds (scripts/bench/python_traci_env.py, shipped inside the binary and written to the
//! cache when run, so it works from any directory; it installs traci with pip itself) and (2)
//! SUMO stepping the same scene alone over the same simulated time (the limit). All three are
//! measured in the same run; the output is their ratios.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::env::scripted::Scripted;
use crate::env::sumo::{self, Sumo};
use crate::env::sumo_env::{EnvOptions, SumoEnv, DT};
use crate::episode::{run_episodes, Episodes, Mode, Quiet};
use crate::error::{Error, Result};
use crate::profile::{Phase, Profile};
use crate::scene::prepare::{self, CustomEgo, EgoSource, PreparedScene};

#[derive(Debug, Clone)]
pub struct BenchEnvOptions {
    /// Scene to measure on.
    pub scene: String,
    /// Episodes (one seed each) to time.
    pub episodes: u32,
    pub seed: u64,
    /// Skip the Python client comparator.
    pub no_python: bool,
    /// Observe only the sensing radius (no scene-wide poses) instead of full observations.
    pub sensing_only: bool,
}

/// Per-episode measurement of our environment.
struct Episode {
    seed: u64,
    steps: u32,
    seconds: f64,
}

fn time_sumo_alone(sumo: &Sumo, scene: &PreparedScene, seed: u64, end: f64) -> Result<f64> {
    let args = scene.sumo_args(seed);
    let t = Instant::now();
    let out = sumo
        .command(&sumo.sumo)
        .args(&args)
        .args(["--end", &format!("{end:.1}")])
        .output()
        .map_err(|e| Error::Sumo(format!("{} failed to start: {e}", sumo.sumo.display())))?;
    if !out.status.success() {
        return Err(Error::Sumo(format!("sumo alone failed: {}", String::from_utf8_lossy(&out.stderr))));
    }
    Ok(t.elapsed().as_secs_f64())
}

/// The Python comparator, compiled into the binary (a moved or deleted checkout cannot break it).
pub const PYTHON_COMPARATOR: &str = include_str!("../../scripts/bench/python_traci_env.py");

/// Writes the shipped comparator into the cache (when missing or different) and returns its path.
pub fn python_comparator_script() -> Result<std::path::PathBuf> {
    let dir = sumo::cache_dir().join("bench");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let script = dir.join("python_traci_env.py");
    if std::fs::read_to_string(&script).ok().as_deref() != Some(PYTHON_COMPARATOR) {
        // Written beside and renamed, so a parallel run never sees half a script.
        let partial = dir.join(format!("python_traci_env.py.partial-{}", std::process::id()));
        std::fs::write(&partial, PYTHON_COMPARATOR).map_err(|e| Error::io(&partial, e))?;
        std::fs::rename(&partial, &script).map_err(|e| Error::io(&script, e))?;
    }
    Ok(script)
}

fn python_comparator(sumo: &Sumo, scene: &PreparedScene, episodes: &[Episode], depart: f64) -> Result<(u64, f64)> {
    let script = python_comparator_script()?;
    let plan: Vec<String> = episodes.iter().map(|e| format!("{}:{}", e.seed, e.steps)).collect();
    let mut cmd = Command::new("python3");
    if let Some(h) = &sumo.home {
        cmd.env("SUMO_HOME", h);
    }
    let out = cmd
        .arg(&script)
        .arg("--sumo")
        .arg(&sumo.sumo)
        .arg("--depart")
        .arg(depart.to_string())
        .arg("--radius")
        .arg(scene.sensing_radius.to_string())
        .arg("--episodes")
        .arg(plan.join(","))
        .arg("--")
        .args(scene.sumo_args(0))
        .output()
        .map_err(|e| Error::Tool(format!("python3 failed to start: {e}")))?;
    if !out.status.success() {
        return Err(Error::Tool(format!(
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr).lines().rev().take(5).collect::<Vec<_>>().join(" | ")
        )));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.starts_with("RESULT"))
        .ok_or_else(|| Error::Tool(format!("no RESULT line from {}", script.display())))?;
    let mut it = line.split_whitespace().skip(1);
    let steps: u64 = it.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let secs: f64 = it.next().and_then(|s| s.parse().ok()).unwrap_or(f64::NAN);
    Ok((steps, secs))
}

pub fn run(sumo_flag: Option<&Path>, args: &BenchEnvOptions) -> Result<()> {
    let sumo = sumo::locate(sumo_flag)?;
    let scene = prepare::prepare(&args.scene, &sumo, &CustomEgo::default())?;
    let depart = match &scene.ego {
        EgoSource::InRoutes { depart: Some(d), .. } => *d,
        _ => return Err(Error::Usage("bench env needs a scene whose ego has a fixed depart time".into())),
    };
    let mut env =
        SumoEnv::new(&sumo, scene.clone(), EnvOptions { record_poses: !args.sensing_only, ..EnvOptions::default() })?;
    let mut policy = Scripted::idm(&env, false);

    // (0) our environment: full observations (ego, sensing radius, every vehicle's pose),
    // timed per episode over its environment steps (the loop's `Environment` phase).
    let mut episodes = Vec::new();
    for e in 0..args.episodes {
        let seed = args.seed + e as u64;
        let mut profile = Profile::new();
        let plan = Episodes { count: 1, seed, mode: Mode::Act };
        let stats = run_episodes(&mut policy, &mut env, plan, &mut Quiet, &mut profile)?;
        episodes.push(Episode { seed, steps: stats[0].steps, seconds: profile.seconds(Phase::Environment) });
    }
    drop(env);
    let our_steps: u32 = episodes.iter().map(|e| e.steps).sum();
    let our_secs: f64 = episodes.iter().map(|e| e.seconds).sum();

    // (2) SUMO alone over the same simulated windows: run to the end of each window and to
    // the ego's departure, and take the difference (start-up and warm-up cancel).
    let mut alone_secs = 0.0;
    for e in &episodes {
        let full = time_sumo_alone(&sumo, &scene, e.seed, depart + e.steps as f64 * DT)?;
        let warm = time_sumo_alone(&sumo, &scene, e.seed, depart)?;
        alone_secs += (full - warm).max(1e-6);
    }

    let what = if args.sensing_only { "sensing radius only" } else { "full observations + every vehicle's pose" };
    println!("bench env: scene {}, {} episodes, {} steps, {what}", scene.name, episodes.len(), our_steps);
    let ours_rate = our_steps as f64 / our_secs;
    let alone_rate = our_steps as f64 / alone_secs;
    println!("  brainsad env (one round trip per step): {:8.0} steps/s  ({:.3} ms/step)", ours_rate, 1e3 / ours_rate);
    println!("  SUMO alone, no client (the limit):      {:8.0} steps/s  ({:.3} ms/step)", alone_rate, 1e3 / alone_rate);
    println!("  step time vs SUMO alone:                {:8.2}x  (target <= 1.3x)", alone_rate / ours_rate);
    if args.no_python {
        println!("  Python TraCI client: skipped (--no-python)");
        return Ok(());
    }
    match python_comparator(&sumo, &scene, &episodes, depart) {
        Ok((steps, secs)) => {
            let py_rate = steps as f64 / secs;
            println!(
                "  Python TraCI client, per-vehicle gets:  {:8.0} steps/s  ({:.3} ms/step)",
                py_rate,
                1e3 / py_rate
            );
            println!("  brainsad vs Python client:              {:8.2}x  (target >= 2.5x)", ours_rate / py_rate);
        }
        Err(e) => println!("  Python TraCI client: not measured ({e})"),
    }
    Ok(())
}
