//! The rollout CSV as an [`Observer`]: one row per step with the observation, the action,
//! reward, cost and the info record; the columns it shares with the steps table come from that
//! table's one schema ([`StepColumn`]), the rest are listed in `CSV_LAYOUT` with why. Each row is written as it is made and the writer is
//! flushed at every episode's end, so an error later loses nothing already stepped.

use std::io::Write;

use super::{Decision, EpisodeStats, Observer};
use crate::env::observation::{OBS_DIM, SECTORS};
use crate::env::{Observation, Transition};
use crate::error::{Error, Result};
use crate::experiment::tables::{StepColumn, StepValue};

/// One part of a CSV row, in the CSV's order. `Table` columns are the steps table's own
/// ([`StepColumn`]: name and value from its one schema, `experiment::tables`); the others are
/// the rollout's alone. Why the CSV is not the steps table: it is `scene rollout`'s dump of the
/// environment for a scripted driver, so it also has the eq (1) observation vector, the lateral
/// offset, each sector's TTC, the ending on every step and the scene's vehicle count, and none of
/// the agent's signals (fear, gate, lambda, ..: a scripted driver has none); its column order
/// (observation first, then the action) is the format users' scripts read, kept as it was.
#[derive(Debug, Clone, Copy)]
enum CsvPart {
    Table(StepColumn),
    /// obs_0 .. obs_{OBS_DIM - 1}: the observation the transition ends in.
    Observation,
    LateralOffset,
    /// Per sector: `<sector>_dist`, `<sector>_closing`, `<sector>_ttc`.
    Sectors,
    /// The ending on the episode's last step, empty before.
    Ending,
    /// Vehicles in the scene (with every pose recorded).
    Vehicles,
}

const CSV_LAYOUT: &[CsvPart] = {
    use CsvPart::*;
    use StepColumn as C;
    &[
        Table(C::episode),
        Table(C::step),
        Observation,
        Table(C::steer),
        Table(C::accel_cmd),
        Table(C::reward),
        Table(C::cost),
        Table(C::time),
        Table(C::x),
        Table(C::y),
        Table(C::heading),
        Table(C::speed),
        Table(C::accel),
        Table(C::speed_limit),
        LateralOffset,
        Sectors,
        Table(C::min_ttc),
        Table(C::collision),
        Ending,
        Vehicles,
    ]
};

pub fn csv_header() -> String {
    let mut h: Vec<String> = Vec::new();
    for part in CSV_LAYOUT {
        match part {
            CsvPart::Table(c) => h.push(c.name().into()),
            CsvPart::Observation => h.extend((0..OBS_DIM).map(|i| format!("obs_{i}"))),
            CsvPart::LateralOffset => h.push("lateral_offset".into()),
            CsvPart::Sectors => {
                for s in SECTORS {
                    h.extend([format!("{s}_dist"), format!("{s}_closing"), format!("{s}_ttc")]);
                }
            }
            CsvPart::Ending => h.push("ending".into()),
            CsvPart::Vehicles => h.push("vehicles".into()),
        }
    }
    h.join(",")
}

fn fmt_f(v: f64) -> String {
    if v.is_infinite() {
        "inf".into()
    } else {
        format!("{v:.4}")
    }
}

/// A table value as CSV text: counts as integers, reals with 4 decimals ("inf"), flags as 0/1.
fn fmt_value(v: StepValue) -> String {
    match v {
        StepValue::Count(n) => n.to_string(),
        StepValue::Real(x) => fmt_f(x),
        StepValue::Flag(b) => (b as u8).to_string(),
        StepValue::Missing => String::new(),
    }
}

pub fn csv_row(episode: u32, step: u32, d: &Decision, t: &Transition) -> String {
    let mut r: Vec<String> = Vec::new();
    let i = &t.info;
    for part in CSV_LAYOUT {
        match part {
            CsvPart::Table(c) => r.push(fmt_value(c.value(episode, step, d, t))),
            CsvPart::Observation => r.extend(t.obs.state.iter().map(|v| format!("{v:.5}"))),
            CsvPart::LateralOffset => r.push(fmt_f(i.lateral_offset)),
            CsvPart::Sectors => {
                for n in &i.neighbours {
                    r.extend([fmt_f(n.dist), fmt_f(n.closing_speed), fmt_f(n.ttc())]);
                }
            }
            CsvPart::Ending => r.push(t.ending.map(|e| e.as_str()).unwrap_or("").to_string()),
            CsvPart::Vehicles => r.push(i.poses.len().to_string()),
        }
    }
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
            writeln!(w, "{}", csv_row(episode, step, d, t)).map_err(io)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::observation::N_SECTORS;

    #[test]
    fn the_header_keeps_the_rollout_format() {
        // 2 (episode, step) + the observation + 12 (action, reward, cost, time, pose, speed,
        // accel, limit, lateral offset) + 3 per sector + 4 (min_ttc, collision, ending, vehicles).
        let h = csv_header();
        assert_eq!(h.split(',').count(), 2 + OBS_DIM + 12 + 3 * N_SECTORS + 4);
        assert!(h.starts_with("episode,step,obs_0,obs_1,"), "{h}");
        let middle = ",steer,accel_cmd,reward,cost,time,x,y,heading,speed,accel,speed_limit,lateral_offset,";
        assert!(h.contains(&format!("obs_{}{middle}{}_dist,", OBS_DIM - 1, SECTORS[0])), "{h}");
        assert!(h.ends_with(&format!("{}_ttc,min_ttc,collision,ending,vehicles", SECTORS[N_SECTORS - 1])), "{h}");
    }
}
