//! The seven metrics of the paper, and the rates and shares that say what they hide (collision,
//! off-road and timeout rates, the share of steps with no approaching neighbour, the share of
//! unrecovered TTC spells), computed from a run's episode and step tables exactly as
//! docs/metrics.md defines them. One run = one round; the report averages rounds.
//!
//! Episode-level metrics (SR, rates, Reward, TCT) come from the episodes table with Polars; the
//! step-level ones are computed per episode from the step table's columns (SLC, Comfortable,
//! Median-TTC per episode, then averaged over episodes; RECT over the round's TTC spells) by the
//! pure functions below.

use std::collections::HashMap;

use polars::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::observation::{line_of_sight_ttc, SECTORS};

/// The definition's version, written into every metrics.json: runs whose metrics are older are
/// flagged by `plan` and left out of the report's cells until `report --recompute`.
/// 1: Median-TTC over all steps of the capped predicted TTC; SLC and Comfortable pooled over steps.
/// 2: Median-TTC and RECT on the line-of-sight TTC of approaching neighbours; SLC, Comfortable and
///    Median-TTC per episode, then averaged; RECT's unrecovered spells reported.
pub const METRICS_VERSION: u32 = 2;
/// RECT's TTC threshold tau, s.
pub const TTC_TAU: f64 = 3.0;
/// The comfortable acceleration band between adjacent steps, m/s^2.
pub const COMFORT_MIN: f64 = -3.0;
pub const COMFORT_MAX: f64 = 2.0;
/// Speed-limit tolerance, m/s.
pub const SLC_TOLERANCE: f64 = 0.01;
/// The environment's step length, s.
pub use crate::env::sumo_env::DT;
/// Predicted TTC is capped here (s) where it is drawn (traces and curves).
pub const TTC_CAP: f64 = 10.0;

/// A round's metrics. `None` where the definition has nothing to average.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Metrics {
    pub episodes: u32,
    /// Mean duration of the successful episodes, s.
    pub tct: Option<f64>,
    /// % of episodes ending at the goal.
    pub sr: f64,
    /// Mean cumulative reward per episode.
    pub reward: f64,
    /// Mean over episodes of the % of the episode's steps with speed <= limit + tolerance.
    pub slc: f64,
    /// Mean over episodes (with a step pair) of the % of the episode's adjacent step pairs with
    /// acceleration in [COMFORT_MIN, COMFORT_MAX].
    pub comfortable: Option<f64>,
    /// Mean length of the recovered spells of line-of-sight TTC < tau, s.
    pub rect: Option<f64>,
    /// The round's TTC spells (recovered or not).
    #[serde(default)]
    pub rect_spells: u32,
    /// % of the spells still open when their episode ended (a crash, the goal, the step cap).
    #[serde(default)]
    pub rect_unrecovered: Option<f64>,
    /// % of the spells that ended in a collision (part of the unrecovered ones).
    #[serde(default)]
    pub rect_crashed: Option<f64>,
    /// Mean over episodes (with an approaching step) of the median line-of-sight TTC over the
    /// episode's steps with an approaching neighbour, s.
    pub median_ttc: Option<f64>,
    /// Mean over episodes of the % of steps with no approaching neighbour.
    #[serde(default)]
    pub no_approach: Option<f64>,
    /// The same two on the environment's predicted box-overlap TTC (`min_ttc`): the median over
    /// the steps with a predicted conflict (finite TTC), and RECT on its spells.
    #[serde(default)]
    pub conflict_median_ttc: Option<f64>,
    /// Mean over episodes of the % of steps with no predicted conflict.
    #[serde(default)]
    pub no_conflict: Option<f64>,
    #[serde(default)]
    pub conflict_rect: Option<f64>,
    #[serde(default)]
    pub conflict_rect_unrecovered: Option<f64>,
    /// % of episodes ending in a collision.
    pub collision_rate: f64,
    /// % of episodes ending off the road.
    #[serde(default)]
    pub off_road_rate: f64,
    /// % of episodes reaching the step cap.
    #[serde(default)]
    pub timeout_rate: f64,
    /// Mean over episodes of the share of steps the short-term policy acted, % (None for the
    /// scripted drivers).
    #[serde(default)]
    pub short_share: Option<f64>,
}

fn version_one() -> u32 {
    1
}

/// A run's metrics file: the definition's version, the training round's metrics (the paper's),
/// and the evaluation episodes' (the frozen policy) when the run had any.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// [`METRICS_VERSION`] when written; files from before versions existed read as 1.
    #[serde(default = "version_one")]
    pub version: u32,
    pub train: Metrics,
    pub eval: Option<Metrics>,
}

impl Default for RunMetrics {
    fn default() -> Self {
        RunMetrics { version: METRICS_VERSION, train: Metrics::default(), eval: None }
    }
}

fn f64_column(df: &DataFrame, name: &str) -> PolarsResult<Vec<f64>> {
    let c = df.column(name)?.cast(&DataType::Float64)?;
    Ok(c.f64()?.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

/// The step columns the metrics read; a step table without them predates metrics v2.
pub fn required_step_columns() -> Vec<String> {
    let mut v: Vec<String> = ["episode", "step", "speed", "speed_limit", "min_ttc"].map(String::from).to_vec();
    for s in SECTORS {
        v.push(format!("{s}_dist"));
        v.push(format!("{s}_closing"));
    }
    v
}

/// One step as the step-level metrics see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepView {
    pub speed: f64,
    pub speed_limit: f64,
    /// Minimum line-of-sight TTC over the approaching sector neighbours (infinite: none).
    pub los_ttc: f64,
    /// The environment's predicted box-overlap TTC (infinite: no conflict).
    pub predicted_ttc: f64,
    /// The step's length, s: 0.1 ([`DT`]) times the run's `action_repeat` (less for a last
    /// step the episode's end cut short); from the step's time and the one before it.
    pub dt: f64,
}

/// Eq (12)'s TTC of one step: the minimum of dist / closing speed over the sector neighbours
/// (each within the sensing radius) that approach (closing speed > 0); infinite when none does.
pub fn step_los_ttc(neighbours: &[(f64, f64)]) -> f64 {
    neighbours.iter().map(|&(d, c)| line_of_sight_ttc(d, c)).fold(f64::INFINITY, f64::min)
}

/// % of steps at or under the limit (+ tolerance); None for no steps.
pub fn slc(steps: &[StepView]) -> Option<f64> {
    (!steps.is_empty()).then(|| {
        100.0 * steps.iter().filter(|s| s.speed <= s.speed_limit + SLC_TOLERANCE).count() as f64 / steps.len() as f64
    })
}

/// % of adjacent step pairs whose acceleration (v_t - v_{t-1}) / dt lies in the band.
pub fn comfortable(steps: &[StepView]) -> Option<f64> {
    let pairs: Vec<bool> = steps
        .windows(2)
        .map(|w| (w[1].speed - w[0].speed) / w[1].dt)
        .map(|a| (COMFORT_MIN..=COMFORT_MAX).contains(&a))
        .collect();
    (!pairs.is_empty()).then(|| 100.0 * pairs.iter().filter(|&&c| c).count() as f64 / pairs.len() as f64)
}

/// The median of the finite values and the % of values that are infinite (no approaching
/// neighbour / no conflict); the median is None when every value is infinite.
pub fn median_finite(ttc: impl Iterator<Item = f64>) -> (Option<f64>, Option<f64>) {
    let all: Vec<f64> = ttc.collect();
    if all.is_empty() {
        return (None, None);
    }
    let mut fin: Vec<f64> = all.iter().copied().filter(|t| t.is_finite()).collect();
    let none = 100.0 * (all.len() - fin.len()) as f64 / all.len() as f64;
    if fin.is_empty() {
        return (None, Some(none));
    }
    fin.sort_by(|a, b| a.total_cmp(b));
    let n = fin.len();
    let m = if n % 2 == 1 { fin[n / 2] } else { 0.5 * (fin[n / 2 - 1] + fin[n / 2]) };
    (Some(m), Some(none))
}

/// The TTC spells of one episode: maximal runs of consecutive steps with TTC < tau.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Spells {
    /// Recovered spells (a later step of the episode has TTC >= tau) and their total time, s.
    pub recovered: u32,
    pub recovered_time: f64,
    /// Spells still open at the episode's last step.
    pub open: u32,
    /// Open spells of episodes that ended in a collision.
    pub crashed: u32,
}

impl Spells {
    /// `ttc` per step, the steps `dt[i]` seconds long.
    pub fn of_episode(ttc: &[f64], collided: bool, dt: &[f64]) -> Spells {
        let mut s = Spells::default();
        let (mut run, mut run_time) = (0u32, 0.0);
        for (&t, &d) in ttc.iter().zip(dt) {
            if t < TTC_TAU {
                run += 1;
                run_time += d;
            } else if run > 0 {
                s.recovered += 1;
                s.recovered_time += run_time;
                (run, run_time) = (0, 0.0);
            }
        }
        if run > 0 {
            s.open = 1;
            s.crashed = collided as u32;
        }
        s
    }
    pub fn add(&mut self, o: Spells) {
        self.recovered += o.recovered;
        self.recovered_time += o.recovered_time;
        self.open += o.open;
        self.crashed += o.crashed;
    }
    pub fn total(&self) -> u32 {
        self.recovered + self.open
    }
    /// Mean recovered spell, s.
    pub fn rect(&self) -> Option<f64> {
        (self.recovered > 0).then(|| self.recovered_time / self.recovered as f64)
    }
    pub fn unrecovered_share(&self) -> Option<f64> {
        (self.total() > 0).then(|| 100.0 * self.open as f64 / self.total() as f64)
    }
    pub fn crashed_share(&self) -> Option<f64> {
        (self.total() > 0).then(|| 100.0 * self.crashed as f64 / self.total() as f64)
    }
}

fn mean_of(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let xs: Vec<f64> = v.flatten().collect();
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// The step-level metrics of a round from its episodes' steps (each in step order) and whether
/// each episode ended in a collision.
pub fn step_metrics(episodes: &[(Vec<StepView>, bool)], m: &mut Metrics) {
    m.slc = mean_of(episodes.iter().map(|(s, _)| slc(s))).unwrap_or(0.0);
    m.comfortable = mean_of(episodes.iter().map(|(s, _)| comfortable(s)));
    let los: Vec<_> = episodes.iter().map(|(s, _)| median_finite(s.iter().map(|x| x.los_ttc))).collect();
    m.median_ttc = mean_of(los.iter().map(|x| x.0));
    m.no_approach = mean_of(los.iter().map(|x| x.1));
    let pred: Vec<_> = episodes.iter().map(|(s, _)| median_finite(s.iter().map(|x| x.predicted_ttc))).collect();
    m.conflict_median_ttc = mean_of(pred.iter().map(|x| x.0));
    m.no_conflict = mean_of(pred.iter().map(|x| x.1));
    let (mut los_spells, mut pred_spells) = (Spells::default(), Spells::default());
    for (s, collided) in episodes {
        let dt: Vec<f64> = s.iter().map(|x| x.dt).collect();
        los_spells.add(Spells::of_episode(&s.iter().map(|x| x.los_ttc).collect::<Vec<_>>(), *collided, &dt));
        pred_spells.add(Spells::of_episode(&s.iter().map(|x| x.predicted_ttc).collect::<Vec<_>>(), *collided, &dt));
    }
    m.rect = los_spells.rect();
    m.rect_spells = los_spells.total();
    m.rect_unrecovered = los_spells.unrecovered_share();
    m.rect_crashed = los_spells.crashed_share();
    m.conflict_rect = pred_spells.rect();
    m.conflict_rect_unrecovered = pred_spells.unrecovered_share();
}

/// The steps table split into episodes (in step order), each with its collision flag.
fn episode_steps(steps: &DataFrame, collided: &HashMap<u32, bool>) -> PolarsResult<Vec<(Vec<StepView>, bool)>> {
    let missing: Vec<String> = required_step_columns().into_iter().filter(|c| steps.column(c).is_err()).collect();
    if !missing.is_empty() {
        polars_bail!(ColumnNotFound: "the steps table has no {} column(s): it was recorded before metrics version {METRICS_VERSION}; rerun the run (delete its directory, then `brainsad sweep`)", missing.join(", "));
    }
    let sorted = steps.sort(["episode", "step"], SortMultipleOptions::default())?;
    let episode = f64_column(&sorted, "episode")?;
    let speed = f64_column(&sorted, "speed")?;
    let limit = f64_column(&sorted, "speed_limit")?;
    let predicted = f64_column(&sorted, "min_ttc")?;
    // Optional (tables of tests and hand-made runs may lack it): without it, 0.1 s steps.
    let time = f64_column(&sorted, "time").ok();
    let mut sectors = Vec::new();
    for s in SECTORS {
        sectors.push((f64_column(&sorted, &format!("{s}_dist"))?, f64_column(&sorted, &format!("{s}_closing"))?));
    }
    let mut out: Vec<(Vec<StepView>, bool)> = Vec::new();
    let mut current = None;
    for i in 0..sorted.height() {
        let e = episode[i] as u32;
        if current != Some(e) {
            out.push((Vec::new(), collided.get(&e).copied().unwrap_or(false)));
            current = Some(e);
        }
        let neighbours: Vec<(f64, f64)> = sectors.iter().map(|(d, c)| (d[i], c[i])).collect();
        let predicted_ttc = if predicted[i].is_nan() { f64::INFINITY } else { predicted[i] };
        out.last_mut().expect("pushed").0.push(StepView {
            speed: speed[i],
            speed_limit: limit[i],
            los_ttc: step_los_ttc(&neighbours),
            predicted_ttc,
            dt: DT,
        });
    }
    // Each step's length from its time and the one before it, a whole number of 0.1 s
    // simulation steps (exactly DT at action_repeat 1); an episode's first step takes its
    // second's (the table holds no time before it).
    if let Some(time) = time {
        let mut i = 0;
        for (steps, _) in &mut out {
            let n = steps.len();
            for k in 1..n {
                let dt = ((time[i + k] - time[i + k - 1]) / DT).round() * DT;
                if dt.is_finite() && dt > 0.0 {
                    steps[k].dt = dt;
                }
            }
            if n >= 2 {
                steps[0].dt = steps[1].dt;
            }
            i += n;
        }
    }
    Ok(out)
}

/// Computes the metrics of one run from its tables.
pub fn compute(steps: &DataFrame, episodes: &DataFrame) -> PolarsResult<Metrics> {
    let n = episodes.height() as u32;
    if n == 0 {
        return Ok(Metrics::default());
    }
    let ending = episodes.column("ending")?.str()?;
    // The share of episodes ending `what`, % (an episode without an ending counts in neither).
    let rate = |what: &str| ending.equal(what).mean().map(|m| m * 100.0);
    let success = ending.equal("success");
    let tct = episodes.column("duration")?.cast(&DataType::Float64)?.filter(&success)?.f64()?.mean();
    let reward = episodes.column("total_reward")?.cast(&DataType::Float64)?.f64()?.mean();
    let ids = f64_column(episodes, "episode")?;
    let collided: HashMap<u32, bool> =
        ids.iter().zip(ending.iter()).map(|(i, e)| (*i as u32, e == Some("collision"))).collect();
    let mut m = Metrics {
        episodes: n,
        tct: tct.filter(|v| v.is_finite()),
        sr: rate("success").unwrap_or(0.0),
        reward: reward.filter(|v| v.is_finite()).unwrap_or(0.0),
        collision_rate: rate("collision").unwrap_or(0.0),
        off_road_rate: rate("off_road").unwrap_or(0.0),
        timeout_rate: rate("timeout").unwrap_or(0.0),
        short_share: short_share(episodes)?,
        ..Metrics::default()
    };
    step_metrics(&episode_steps(steps, &collided)?, &mut m);
    Ok(m)
}

/// The metrics of a run directory's tables, and of its `eval/` tables when `eval`.
pub fn of_run(dir: &std::path::Path, eval: bool) -> crate::error::Result<RunMetrics> {
    let of = |d: &std::path::Path| -> crate::error::Result<Metrics> {
        let (steps, episodes) = crate::experiment::tables::read_run(d)?;
        compute(&steps, &episodes).map_err(|e| crate::error::Error::data(d, format!("metrics: {e}")))
    };
    Ok(RunMetrics {
        version: METRICS_VERSION,
        train: of(dir)?,
        eval: if eval { Some(of(&dir.join(crate::experiment::run::EVAL_DIR))?) } else { None },
    })
}

/// Mean of the episodes' `short_share` column, %, when it has values.
fn short_share(episodes: &DataFrame) -> PolarsResult<Option<f64>> {
    if episodes.column("short_share").is_err() {
        return Ok(None);
    }
    let mean = episodes.column("short_share")?.cast(&DataType::Float64)?.f64()?.mean();
    Ok(mean.map(|m| m * 100.0).filter(|v| v.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const INF: f64 = f64::INFINITY;

    /// Steps whose only approaching neighbour is the front one at `dist` closing at `closing`.
    fn frames(rows: &[(u32, u32, f64, f64, f64, f64)]) -> DataFrame {
        let mut cols = vec![
            Column::new("episode".into(), rows.iter().map(|r| r.0).collect::<Vec<_>>()),
            Column::new("step".into(), rows.iter().map(|r| r.1).collect::<Vec<_>>()),
            Column::new("speed".into(), rows.iter().map(|r| r.2).collect::<Vec<_>>()),
            Column::new("speed_limit".into(), vec![13.89; rows.len()]),
            Column::new("min_ttc".into(), rows.iter().map(|r| r.5).collect::<Vec<_>>()),
        ];
        for s in SECTORS {
            let front = s == "front";
            cols.push(Column::new(
                format!("{s}_dist").into(),
                rows.iter().map(|r| if front { r.3 } else { 50.0 }).collect::<Vec<_>>(),
            ));
            // The rear neighbour recedes (closing < 0): never approaching.
            cols.push(Column::new(
                format!("{s}_closing").into(),
                rows.iter()
                    .map(|r| {
                        if front {
                            r.4
                        } else if s == "rear" {
                            -2.0
                        } else {
                            0.0
                        }
                    })
                    .collect::<Vec<_>>(),
            ));
        }
        DataFrame::new(rows.len(), cols).unwrap()
    }

    fn two_episodes() -> (DataFrame, DataFrame) {
        // (episode, step, speed, front dist, front closing, predicted TTC)
        // Episode 0, 5 steps, success. LOS TTC: inf, 10/5 = 2, 4/4 = 1, 20/4 = 5, inf.
        // Episode 1, 3 steps, collision. LOS TTC: 5/2 = 2.5, 4/2 = 2, 1/1 = 1.
        let steps = frames(&[
            (0, 1, 10.0, 30.0, 0.0, INF),
            (0, 2, 10.1, 10.0, 5.0, 2.0),
            (0, 3, 10.4, 4.0, 4.0, INF),
            (0, 4, 10.3, 20.0, 4.0, INF),
            (0, 5, 14.0, 30.0, -1.0, INF),
            (1, 1, 5.0, 5.0, 2.0, INF),
            (1, 2, 5.1, 4.0, 2.0, 2.5),
            (1, 3, 5.0, 1.0, 1.0, 0.5),
        ]);
        let episodes = df!(
            "episode" => [0u32, 1],
            "ending" => ["success", "collision"],
            "total_reward" => [100.0, 10.0],
            "duration" => [0.5, 0.3],
        )
        .unwrap();
        (steps, episodes)
    }

    #[test]
    fn metrics_by_hand() {
        let (s, e) = two_episodes();
        let m = compute(&s, &e).unwrap();
        assert_eq!(m.episodes, 2);
        assert_eq!((m.sr, m.collision_rate), (50.0, 50.0));
        assert_eq!((m.off_road_rate, m.timeout_rate, m.short_share), (0.0, 0.0, None));
        assert_eq!(m.reward, 55.0);
        assert_eq!(m.tct, Some(0.5)); // only the successful episode
                                      // SLC per episode: ep 0 has 14.0 > 13.89 + 0.01 on 1 of 5 steps: 80 %; ep 1: 100 %. Mean 90
                                      // (pooled over steps it would be 7 of 8 = 87.5).
        assert_eq!(m.slc, 90.0);
        // Comfortable per episode: ep 0's pairs dv/dt = +1, +3, -1, +37 -> 2 of 4 = 50 %; ep 1's
        // +1, -1 -> 100 %. Mean 75 (pooled: 4 of 6).
        assert!((m.comfortable.unwrap() - 75.0).abs() < 1e-9, "{:?}", m.comfortable);
        // Median-TTC per episode over the approaching steps: ep 0 {2, 1, 5} -> 2; ep 1
        // {2.5, 2, 1} -> 2. Mean 2. No approaching neighbour: ep 0 2 of 5 = 40 %, ep 1 0 %: 20 %.
        assert!((m.median_ttc.unwrap() - 2.0).abs() < 1e-9, "{:?}", m.median_ttc);
        assert!((m.no_approach.unwrap() - 20.0).abs() < 1e-9);
        // RECT: ep 0 has one spell below 3 s (steps 2-3) recovered at step 4: 0.2 s; ep 1 is below
        // from step 1 to its collision: unrecovered, crashed. 2 spells, 50 % unrecovered.
        assert!((m.rect.unwrap() - 0.2).abs() < 1e-9, "{:?}", m.rect);
        assert_eq!((m.rect_spells, m.rect_unrecovered, m.rect_crashed), (2, Some(50.0), Some(50.0)));
        // Predicted TTC: ep 0 {2} (4 of 5 conflict-free), ep 1 {2.5, 0.5} -> 1.5 (1 of 3 free).
        assert!((m.conflict_median_ttc.unwrap() - 1.75).abs() < 1e-9);
        assert!((m.no_conflict.unwrap() - (80.0 + 100.0 / 3.0) / 2.0).abs() < 1e-9);
        // Its spells: ep 0 step 2 (0.1 s, recovered), ep 1 steps 2-3 (open): 0.1 s, 50 %.
        assert!((m.conflict_rect.unwrap() - 0.1).abs() < 1e-9);
        assert_eq!(m.conflict_rect_unrecovered, Some(50.0));
    }

    #[test]
    fn held_actions_time_the_steps_from_the_recorded_times() {
        // The same two episodes at action_repeat 3: 0.3 s steps (times 0.3, 0.6, ...), except
        // episode 1's last, cut short by its collision after 0.1 s. Comfortable: ep 0's pairs
        // dv/dt = 0.1/0.3, 0.3/0.3, -0.1/0.3, 3.7/0.3 = +0.33, +1, -0.33, +12.3: 3 of 4 in the band;
        // ep 1's 0.1/0.3 = +0.33 and -0.1/0.1 = -1: 2 of 2. Mean 87.5.
        // RECT: ep 0's spell (steps 2-3) lasts 0.6 s.
        let (mut s, e) = two_episodes();
        let time = Column::new("time".into(), [0.3, 0.6, 0.9, 1.2, 1.5, 0.3, 0.6, 0.7]);
        s.with_column(time).unwrap();
        let m = compute(&s, &e).unwrap();
        assert!((m.comfortable.unwrap() - 87.5).abs() < 1e-9, "{:?}", m.comfortable);
        assert!((m.rect.unwrap() - 0.6).abs() < 1e-9, "{:?}", m.rect);
        // At 0.1 s steps the times give what their absence does (the test above).
        let (mut s, e) = two_episodes();
        let time = Column::new("time".into(), [0.1, 0.2, 0.3, 0.4, 0.5, 0.1, 0.2, 0.3]);
        s.with_column(time).unwrap();
        let m = compute(&s, &e).unwrap();
        assert_eq!((m.comfortable, m.rect), (compute(&two_episodes().0, &e).unwrap().comfortable, Some(0.2)));
    }

    #[test]
    fn no_success_no_tct_and_no_approach_no_median() {
        let steps = frames(&[(0, 1, 1.0, 30.0, 0.0, INF), (0, 2, 1.0, 30.0, -1.0, INF)]);
        let eps =
            df!("episode" => [0u32], "ending" => ["timeout"], "total_reward" => [3.0], "duration" => [0.2]).unwrap();
        let m = compute(&steps, &eps).unwrap();
        assert_eq!((m.tct, m.rect, m.median_ttc, m.rect_unrecovered), (None, None, None, None));
        assert_eq!((m.sr, m.timeout_rate, m.no_approach, m.rect_spells), (0.0, 100.0, Some(100.0), 0));
    }

    #[test]
    fn a_spell_open_at_the_goal_is_unrecovered_but_not_crashed() {
        // 3 steps below tau, recovered; then 2 below at the end of a successful episode.
        let s = Spells::of_episode(&[1.0, 2.0, 2.9, 3.0, 1.0, 1.0], false, &[0.1; 6]);
        assert_eq!((s.recovered, s.open, s.crashed), (1, 1, 0));
        assert!((s.recovered_time - 0.3).abs() < 1e-12 && (s.rect().unwrap() - 0.3).abs() < 1e-12);
        // The same spells at 0.3 s steps (action_repeat 3): 0.9 s.
        let s = Spells::of_episode(&[1.0, 2.0, 2.9, 3.0, 1.0, 1.0], false, &[0.3; 6]);
        assert!((s.rect().unwrap() - 0.9).abs() < 1e-12);
        assert_eq!((s.unrecovered_share(), s.crashed_share()), (Some(50.0), Some(0.0)));
    }

    #[test]
    fn line_of_sight_ttc_of_a_step_is_over_approaching_neighbours_only() {
        // 12 m closing at 4 m/s = 3 s; 5 m receding; 8 m closing at 2 m/s = 4 s: min 3 s.
        assert_eq!(step_los_ttc(&[(12.0, 4.0), (5.0, -1.0), (8.0, 2.0)]), 3.0);
        assert!(step_los_ttc(&[(5.0, 0.0), (1.0, -3.0)]).is_infinite());
    }

    #[test]
    fn old_step_tables_are_refused_with_the_fix() {
        let steps =
            df!("episode" => [0u32], "step" => [1u32], "speed" => [1.0], "speed_limit" => [10.0], "min_ttc" => [9.0])
                .unwrap();
        let eps =
            df!("episode" => [0u32], "ending" => ["timeout"], "total_reward" => [3.0], "duration" => [0.2]).unwrap();
        let e = compute(&steps, &eps).unwrap_err().to_string();
        assert!(
            e.contains("front_right_dist") && e.contains("before metrics version 2") && e.contains("brainsad sweep"),
            "{e}"
        );
    }

    #[test]
    fn short_share_is_the_mean_over_episodes() {
        // Episode shares 0.25 and 0.75 (a long and a short episode weigh the same): 50 %;
        // off-road one of two.
        let steps = frames(&[(0, 1, 1.0, 30.0, 0.0, INF), (1, 1, 1.0, 30.0, 0.0, INF)]);
        let eps = df!("episode" => [0u32, 1], "ending" => ["off_road", "success"], "total_reward" => [3.0, 4.0], "duration" => [0.2, 60.0], "short_share" => [Some(0.25), Some(0.75)]).unwrap();
        let m = compute(&steps, &eps).unwrap();
        assert_eq!(m.short_share, Some(50.0));
        assert_eq!(m.off_road_rate, 50.0);
    }
}
