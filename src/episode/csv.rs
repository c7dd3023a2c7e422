//! The rollout CSV as an [`Observer`]: one row per step with the observation, the action,
//! reward, cost and the info record. Each row is written as it is made and the writer is
//! flushed at every episode's end, so an error later loses nothing already stepped.

use std::io::Write;

use super::{Decision, EpisodeStats, Observer};
use crate::env::observation::{OBS_DIM, SECTORS};
use crate::env::{Action, Observation, Transition};
use crate::error::{Error, Result};

pub fn csv_header() -> String {
    let mut h: Vec<String> = vec!["episode".into(), "step".into()];
    h.extend((0..OBS_DIM).map(|i| format!("obs_{i}")));
    h.extend(
        [
            "steer",
            "accel_cmd",
            "reward",
            "cost",
            "time",
            "x",
            "y",
            "heading",
            "speed",
            "accel",
            "speed_limit",
            "lateral_offset",
        ]
        .map(String::from),
    );
    for s in SECTORS {
        h.extend([format!("{s}_dist"), format!("{s}_closing"), format!("{s}_ttc")]);
    }
    h.extend(["min_ttc", "collision", "ending", "vehicles"].map(String::from));
    h.join(",")
}

fn fmt_f(v: f64) -> String {
    if v.is_infinite() {
        "inf".into()
    } else {
        format!("{v:.4}")
    }
}

pub fn csv_row(episode: u32, step: u32, action: &Action, t: &Transition) -> String {
    let mut r: Vec<String> = vec![episode.to_string(), step.to_string()];
    r.extend(t.obs.state.iter().map(|v| format!("{v:.5}")));
    let i = &t.info;
    r.extend(
        [
            action[0] as f64,
            action[1] as f64,
            t.reward,
            t.cost,
            i.time,
            i.ego.x,
            i.ego.y,
            i.ego.heading,
            i.ego.speed,
            i.ego_accel,
            i.speed_limit,
            i.lateral_offset,
        ]
        .map(fmt_f),
    );
    for n in &i.neighbours {
        r.extend([fmt_f(n.dist), fmt_f(n.closing_speed), fmt_f(n.ttc())]);
    }
    r.push(fmt_f(i.min_ttc));
    r.push((i.collision as u8).to_string());
    r.push(t.ending.map(|e| e.as_str()).unwrap_or("").to_string());
    r.push(i.poses.len().to_string());
    r.join(",")
}

/// Writes the CSV to `out` (the header when created) and hands every finished episode to
/// `on_episode`.
pub struct CsvRollout<'a, F: FnMut(&EpisodeStats)> {
    out: Option<&'a mut dyn Write>,
    on_episode: F,
}

fn io(e: std::io::Error) -> Error {
    Error::Io { path: "rollout output".into(), source: e }
}

impl<'a, F: FnMut(&EpisodeStats)> CsvRollout<'a, F> {
    pub fn new(mut out: Option<&'a mut dyn Write>, on_episode: F) -> Result<Self> {
        if let Some(w) = out.as_deref_mut() {
            writeln!(w, "{}", csv_header()).map_err(io)?;
        }
        Ok(CsvRollout { out, on_episode })
    }
}

impl<F: FnMut(&EpisodeStats)> Observer for CsvRollout<'_, F> {
    fn step(&mut self, episode: u32, step: u32, _obs: &Observation, d: &Decision, t: &Transition) -> Result<()> {
        if let Some(w) = self.out.as_deref_mut() {
            writeln!(w, "{}", csv_row(episode, step, &d.action, t)).map_err(io)?;
        }
        Ok(())
    }
    fn episode(&mut self, stats: &EpisodeStats) -> Result<()> {
        (self.on_episode)(stats);
        if let Some(w) = self.out.as_deref_mut() {
            w.flush().map_err(io)?;
        }
        Ok(())
    }
}

/// Runs `episodes` episodes of `policy` (seeds `seed`, `seed + 1`, ...) without learning,
/// writing CSV rows to `out` if given (`brainsad scene rollout`).
pub fn rollout(
    env: &mut dyn crate::env::Environment,
    policy: &mut dyn super::Policy,
    seed: u64,
    episodes: u32,
    out: Option<&mut dyn Write>,
    on_episode: impl FnMut(&EpisodeStats),
) -> Result<Vec<EpisodeStats>> {
    let mut csv = CsvRollout::new(out, on_episode)?;
    let plan = super::Episodes { count: episodes, seed, mode: super::Mode::Act };
    super::run_episodes(policy, env, plan, &mut csv, &mut crate::profile::Profile::new())
}
