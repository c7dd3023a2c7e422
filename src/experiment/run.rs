//! One run of a sweep, in its own directory `<slug>-<hash>`: the resolved config, the
//! provenance, the episodes and steps tables (written as each episode ends), the evaluation
//! episodes' tables after training (`eval/`, same layout), the metrics of both, the
//! agent's checkpoint, a log, and last, atomically, the completion marker `DONE`. A run that
//! failed for good gets `FAILED` with its failure class, reason and the log's last lines. A run
//! with a live claim (`crate::experiment::claim`) is `running`; a directory with none of these is stale
//! (killed mid-run) and is redone.

use crate::experiment::spec::DEFAULT_VARIANT;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::Serialize;

use crate::agent::offline::LossTrace;
use crate::agent::Agent;
use crate::baselines::{fni_rl::FniRl, policy::Baseline, sac_lag::SacLag};
use crate::env::scripted::Scripted;
use crate::env::sumo::Sumo;
use crate::env::sumo_env::{EnvOptions, SumoEnv};
use crate::env::{Observation, Transition};
use crate::episode::{run_episodes, Decision, EpisodeStats, Episodes, Mode, Observer, Policy};
use crate::error::{Error, Result};
use crate::experiment::claim::ClaimState;
use crate::experiment::provenance::{now, Provenance};
use crate::experiment::spec::{Method, RunSpec, SceneRef};
use crate::experiment::tables::TableWriter;
use crate::experiment::trace::{RecordingMeta, TraceTargets, TraceWriter, TRACE_FILE};
use crate::profile::{Phase, Profile, RunProfile};
use crate::scene::prepare::{prepare, CustomEgo};

pub const DONE: &str = "DONE";
pub const FAILED: &str = "FAILED";
pub const CONFIG: &str = "config.yaml";
pub const METRICS: &str = "metrics.json";
/// Where the training round's time went, per phase (src/profile.rs).
pub const PROFILE: &str = "profile.json";
/// The evaluation episodes' tables, inside a run directory.
pub const EVAL_DIR: &str = "eval";
/// Evaluation episode e of a run with base episode seed s uses seed s + EVAL_SEED_OFFSET + e,
/// disjoint from the training seeds s .. s + episodes (episodes < 50_000).
pub const EVAL_SEED_OFFSET: u64 = 50_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    New,
    Done,
    Failed,
    /// Claimed by a live process (this or another sweep).
    Running,
    Stale,
}

impl Status {
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::New => "new",
            Status::Done => "done",
            Status::Failed => "failed",
            Status::Running => "running",
            Status::Stale => "stale",
        }
    }
}

pub fn status(dir: &Path) -> Status {
    if dir.join(DONE).is_file() {
        Status::Done
    } else if dir.join(FAILED).is_file() {
        Status::Failed
    } else {
        match crate::experiment::claim::state(dir) {
            ClaimState::Live(_) => Status::Running,
            ClaimState::Dead(_) => Status::Stale,
            ClaimState::Unclaimed if dir.is_dir() => Status::Stale,
            ClaimState::Unclaimed => Status::New,
        }
    }
}

/// Whether retrying a failed run can help.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FailureClass {
    /// Repeats with the same seed and inputs (a bad scene or network, a non-finite loss, an
    /// environment state it cannot go on from, a command SUMO refuses): never retried.
    Deterministic,
    /// May pass on a second attempt (SUMO crashed or lost the connection, did not start,
    /// timed out; a file system error): retried up to `--retries` times.
    Transient,
}

impl FailureClass {
    pub fn as_str(&self) -> &'static str {
        match self {
            FailureClass::Deterministic => "deterministic",
            FailureClass::Transient => "transient",
        }
    }
}

/// The class of a run's error.
pub fn failure_class(e: &Error) -> FailureClass {
    use traci::TraciError as T;
    match e {
        Error::Traci(T::ConnectionLost { .. } | T::Timeout { .. } | T::Spawn { .. } | T::Io { .. }) => {
            FailureClass::Transient
        }
        Error::Io { .. } => FailureClass::Transient,
        Error::Traci(_)
        | Error::Scene { .. }
        | Error::Spec { .. }
        | Error::Sumo(_)
        | Error::Usage(_)
        | Error::Flag(_)
        | Error::Env(_)
        | Error::Tool(_)
        | Error::Data { .. }
        | Error::Table { .. }
        | Error::Trace { .. }
        | Error::Checkpoint { .. }
        | Error::Tensor(_)
        | Error::Model(_) => FailureClass::Deterministic,
        Error::Interrupted | Error::SweepFailed { .. } => FailureClass::Deterministic,
    }
}

/// Log lines kept in `FAILED`.
pub const FAILED_LOG_LINES: usize = 20;

/// Writes `FAILED` into `dir`: the class, the attempts made, the reason, and the last
/// [`FAILED_LOG_LINES`] lines of the run's log.
pub fn write_failed(dir: &Path, class: FailureClass, attempts: u32, reason: &str) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let log = std::fs::read_to_string(dir.join("log.txt")).unwrap_or_default();
    let lines: Vec<&str> = log.lines().collect();
    let tail = lines[lines.len().saturating_sub(FAILED_LOG_LINES)..].join("\n");
    let text = format!(
        "class: {}\nattempts: {attempts}\nat: {}\nreason: {reason}\n\nlast lines of log.txt:\n{}\n",
        class.as_str(),
        now(),
        if tail.is_empty() { "(empty)".to_string() } else { tail }
    );
    write_marker(dir, FAILED, &text)
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).expect("serialises");
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Atomically creates a marker file with `text`.
pub fn write_marker(dir: &Path, name: &str, text: &str) -> Result<()> {
    let tmp = dir.join(format!(".{name}.tmp"));
    std::fs::write(&tmp, text).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, dir.join(name)).map_err(|e| Error::io(&dir.join(name), e))
}

/// Progress of a running run: (episode done, episodes, success rate so far).
pub type Progress<'a> = &'a (dyn Fn(u32, u32, f64) + Sync);

struct RunObserver<'a> {
    tables: TableWriter,
    trace: Option<TraceWriter>,
    log: std::fs::File,
    progress: Progress<'a>,
    stop: &'a AtomicBool,
    episodes: u32,
    successes: u32,
    /// Time spent in each writer (tables, trace, log and progress).
    profile: Profile,
}

impl Observer for RunObserver<'_> {
    fn step(&mut self, episode: u32, step: u32, _obs: &Observation, d: &Decision, t: &Transition) -> Result<()> {
        let start = Instant::now();
        self.tables.step(episode, step, d, t);
        let start = self.profile.lap(Phase::Tables, start);
        if let Some(w) = self.trace.as_mut() {
            w.step(episode, step, d, t)?;
            self.profile.lap(Phase::Trace, start);
        }
        Ok(())
    }
    fn offline(&mut self, loss: &LossTrace) -> Result<()> {
        let start = Instant::now();
        if let Some(w) = self.trace.as_mut() {
            w.loss(loss)?;
        }
        let start = self.profile.lap(Phase::Trace, start);
        if loss.update.is_multiple_of(100) {
            let _ = writeln!(self.log, "offline update {}: {loss:?}", loss.update);
        }
        self.profile.lap(Phase::Progress, start);
        Ok(())
    }
    fn episode(&mut self, s: &EpisodeStats) -> Result<()> {
        let start = Instant::now();
        self.tables.end_episode(s)?;
        let start = self.profile.lap(Phase::Tables, start);
        if let Some(w) = self.trace.as_mut() {
            w.end_episode(s.episode, s.ending)?;
        }
        let start = self.profile.lap(Phase::Trace, start);
        self.successes += (s.ending == crate::env::Ending::Success) as u32;
        let _ = writeln!(
            self.log,
            "episode {} seed {}: {} after {} steps, reward {:.2}, long-term steps {}, mean fear {:.3}",
            s.episode,
            s.seed,
            s.ending.as_str(),
            s.steps,
            s.total_reward,
            s.long_steps,
            s.mean_fear
        );
        (self.progress)(s.episode + 1, self.episodes, self.successes as f64 / (s.episode + 1) as f64);
        self.profile.lap(Phase::Progress, start);
        if self.stop.load(Ordering::SeqCst) {
            return Err(Error::Interrupted);
        }
        Ok(())
    }
}

fn open_env(run: &RunSpec, sumo: &Sumo, dir: &Path, live: bool) -> Result<SumoEnv> {
    let custom = match &run.scene {
        SceneRef::Custom(c) => CustomEgo { id: c.ego.clone(), route: c.ego_route.clone(), depart: c.ego_depart },
        SceneRef::Name(_) => CustomEgo::default(),
    };
    let scene = prepare(&run.scene_arg, sumo, &custom)?;
    // The traces draw the neighbours, so the environment reports every vehicle's pose.
    let opts = EnvOptions {
        record_poses: run.trace.enabled || live,
        max_steps: run.max_steps,
        action_repeat: run.action_repeat,
        log_dir: dir.join("sumo"),
    };
    SumoEnv::new(sumo, scene, opts)
}

/// The evaluation episodes report no progress of their own.
fn no_progress(_: u32, _: u32, _: f64) {}

/// The recordings' name and properties for `run`.
fn recording_meta(run: &RunSpec, commit: &str, dirty: bool) -> RecordingMeta {
    let method = if run.variant == DEFAULT_VARIANT {
        run.method.label()
    } else {
        format!("{}-{}", run.method.label(), run.variant)
    };
    let run_label = format!("{} · {method} · r{}", run.scene.label(), run.round);
    let commit = if dirty { format!("{commit} (dirty)") } else { commit.to_string() };
    let properties = [
        ("spec", run.spec.clone()),
        ("scene", run.scene.label()),
        ("method", method),
        ("round", run.round.to_string()),
        ("seed", run.seed.to_string()),
        ("commit", commit),
        ("config", serde_yaml::to_string(run).expect("run serialises")),
    ];
    RecordingMeta {
        run_label,
        app: format!(
            "brainsad-{}",
            run.scene.label().replace(|c: char| !c.is_ascii_alphanumeric() && c != '-' && c != '_', "-")
        ),
        properties: properties.into(),
    }
}

/// Runs `run` in `dir` from scratch (an old partial directory is cleared first); `live`, a
/// viewer's address, also streams the run to that viewer (`sweep --live`).
pub fn execute(
    run: &RunSpec,
    dir: &Path,
    sumo: &Sumo,
    progress: Progress,
    stop: &AtomicBool,
    live: Option<&str>,
) -> Result<()> {
    let wall = Instant::now();
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let config = dir.join(CONFIG);
    std::fs::write(&config, serde_yaml::to_string(run).expect("run serialises")).map_err(|e| Error::io(&config, e))?;
    let ep0 = run.seed * 100_000;
    let mut prov = Provenance::start(&sumo.version, run.seed, format!("{ep0}..{}", ep0 + run.episodes as u64));
    prov.write(dir)?;
    let log_path = dir.join("log.txt");
    let log = std::fs::File::create(&log_path).map_err(|e| Error::io(&log_path, e))?;
    let mut env = open_env(run, sumo, dir, live.is_some())?;
    let targets =
        TraceTargets { file: run.trace.enabled.then(|| dir.join(TRACE_FILE)), live: live.map(str::to_string) };
    let trace = if targets.file.is_some() || targets.live.is_some() {
        let risk = (run.agent.dist_risk, run.agent.ttc_risk);
        let meta = recording_meta(run, &prov.git_commit, prov.git_dirty);
        Some(TraceWriter::create(
            &targets,
            run.trace.clone(),
            meta,
            run.episodes,
            env.network(),
            risk,
            env.scene().sensing_radius,
        )?)
    } else {
        None
    };
    let eval_log = log.try_clone().map_err(|e| Error::io(&log_path, e))?;
    let mut obs = RunObserver {
        tables: TableWriter::new(dir)?,
        trace,
        log,
        progress,
        stop,
        episodes: run.episodes,
        successes: 0,
        profile: Profile::new(),
    };
    let eval_dir = dir.join(EVAL_DIR);
    let quiet: Progress = &no_progress;
    let eval_seed = ep0 + EVAL_SEED_OFFSET;
    // The evaluation episodes' own tables (no recording, no progress of their own).
    let mut eval_obs = if run.eval_episodes > 0 {
        Some(RunObserver {
            tables: TableWriter::new(&eval_dir)?,
            trace: None,
            log: eval_log,
            progress: quiet,
            stop,
            episodes: run.eval_episodes,
            successes: 0,
            profile: Profile::new(),
        })
    } else {
        None
    };
    // Training round, then evaluation of the frozen policy: one loop for every method.
    let mut policy = build_policy(run, &env)?;
    let mut loop_profile = Profile::new();
    let t = Instant::now();
    run_episodes(
        policy.as_mut(),
        &mut env,
        Episodes { count: run.episodes, seed: ep0, mode: Mode::Learn },
        &mut obs,
        &mut loop_profile,
    )?;
    let train_seconds = t.elapsed().as_secs_f64();
    let mut profile = policy.profile().cloned().unwrap_or_default();
    profile.merge(&loop_profile);
    if policy.schedule().is_some() {
        let _ = writeln!(obs.log, "training: {train_seconds:.3} s");
    }
    policy.save(&dir.join("checkpoint"))?;
    if let Some(eval) = eval_obs.as_mut() {
        policy.freeze();
        run_episodes(
            policy.as_mut(),
            &mut env,
            Episodes { count: run.eval_episodes, seed: eval_seed, mode: Mode::Act },
            eval,
            &mut Profile::new(),
        )?;
    }
    if let Some(w) = obs.trace.take() {
        // (After the training round: in the run's wall time, not in its phases.)
        if live.is_some() {
            let _ = writeln!(obs.log, "live streaming: {:.3} s on the training thread", w.live_time.as_secs_f64());
        }
        w.finish()?;
    }
    // Where the training round's time went (`brainsad bench train` prints it).
    profile.merge(&obs.profile);
    let steps = profile.count(Phase::Environment);
    let episodes = profile.count(Phase::Reset);
    let mut timing = RunProfile { steps, episodes, wall_seconds: 0.0, train_seconds, profile };
    write_json(&dir.join(METRICS), &crate::experiment::metrics::of_run(dir, run.eval_episodes > 0)?)?;
    timing.wall_seconds = wall.elapsed().as_secs_f64();
    write_json(&dir.join(PROFILE), &timing)?;
    prov.end = Some(now());
    prov.write(dir)?;
    write_marker(dir, DONE, &now())
}

/// The policy a run's method names, ready for the episode loop. Every method is built here.
fn build_policy(run: &RunSpec, env: &SumoEnv) -> Result<Box<dyn Policy>> {
    Ok(match &run.method {
        Method::BrainSad { .. } => Box::new(Agent::new(run.agent.clone(), run.seed)?),
        Method::Scripted { policy } => Box::new(
            Scripted::named(policy, env)
                .ok_or_else(|| crate::error::Error::Usage(format!("no scripted driver `{policy}`")))?,
        ),
        Method::SacLag => Box::new(Baseline::new(SacLag::new(run.sac_lag.clone().unwrap_or_default(), run.seed)?)),
        Method::FniRl => Box::new(Baseline::new(FniRl::new(run.fni_rl.clone().unwrap_or_default(), run.seed)?)),
    })
}

/// Every run directory below `root` (those holding a config.yaml), sorted.
pub fn find_runs(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        if d.join(CONFIG).is_file() {
            out.push(d);
            continue;
        }
        if let Ok(rd) = std::fs::read_dir(&d) {
            stack.extend(rd.flatten().map(|e| e.path()).filter(|p| p.is_dir()));
        }
    }
    out.sort();
    out
}
