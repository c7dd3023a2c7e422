//! Rollouts of a scripted policy through an environment, written as CSV: one row per step with
//! the observation, the action, reward, cost and the info record. Each row is written as it is
//! made, so an error later loses nothing already stepped.

use std::io::Write;

use crate::env::{Action, Environment, Transition};
use crate::error::{Error, Result};
use crate::observation::{OBS_DIM, SECTORS};
use crate::scripted::Scripted;
use crate::train::EpisodeStats;

pub fn csv_header() -> String {
    let mut h: Vec<String> = vec!["episode".into(), "step".into()];
    h.extend((0..OBS_DIM).map(|i| format!("obs_{i}")));
    h.extend(["steer", "accel_cmd", "reward", "cost", "time", "x", "y", "heading", "speed", "accel", "speed_limit", "lateral_offset"].map(String::from));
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
    r.extend([action[0] as f64, action[1] as f64, t.reward, t.cost, i.time, i.ego.x, i.ego.y, i.ego.heading, i.ego.speed, i.ego_accel, i.speed_limit, i.lateral_offset].map(fmt_f));
    for n in &i.neighbours {
        r.extend([fmt_f(n.dist), fmt_f(n.closing_speed), fmt_f(n.ttc())]);
    }
    r.push(fmt_f(i.min_ttc));
    r.push((i.collision as u8).to_string());
    r.push(t.ending.map(|e| e.as_str()).unwrap_or("").to_string());
    r.push(i.poses.len().to_string());
    r.join(",")
}

/// Runs `episodes` episodes (seeds `seed`, `seed + 1`, ...), writing CSV rows to `out` if given.
pub fn rollout(
    env: &mut dyn Environment,
    policy: &mut Scripted,
    seed: u64,
    episodes: u32,
    mut out: Option<&mut dyn Write>,
    mut on_episode: impl FnMut(&EpisodeStats),
) -> Result<Vec<EpisodeStats>> {
    let io = |e| Error::Io { path: "rollout output".into(), source: e };
    if let Some(w) = out.as_deref_mut() {
        writeln!(w, "{}", csv_header()).map_err(io)?;
    }
    let mut summaries = Vec::new();
    for episode in 0..episodes {
        let ep_seed = seed + episode as u64;
        let mut obs = env.reset(ep_seed)?;
        let (mut total_reward, mut total_cost) = (0.0, 0.0);
        let mut start_time = None;
        let mut step = 0;
        loop {
            let action = policy.act(&obs);
            let t = env.step(action)?;
            step += 1;
            total_reward += t.reward;
            total_cost += t.cost;
            let start = *start_time.get_or_insert(t.info.time - crate::sumo_env::DT);
            if let Some(w) = out.as_deref_mut() {
                writeln!(w, "{}", csv_row(episode, step, &action, &t)).map_err(io)?;
            }
            if let Some(ending) = t.ending {
                let s = EpisodeStats {
                    short_share: None,
                    episode,
                    seed: ep_seed,
                    steps: step,
                    ending,
                    total_reward,
                    total_cost,
                    long_steps: 0,
                    mean_fear: f64::NAN,
                    start_time: start,
                    end_time: t.info.time,
                };
                on_episode(&s);
                summaries.push(s);
                break;
            }
            obs = t.obs;
        }
        if let Some(w) = out.as_deref_mut() {
            w.flush().map_err(io)?;
        }
    }
    Ok(summaries)
}
