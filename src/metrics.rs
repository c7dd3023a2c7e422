//! The seven metrics of the paper (and collision rate, episode count), computed with Polars from
//! a run's episode and step tables, exactly as docs/metrics.md defines them. One run = one round;
//! the report averages rounds.

use polars::prelude::*;
use serde::{Deserialize, Serialize};

/// RECT's TTC threshold tau, s.
pub const TTC_TAU: f64 = 3.0;
/// TTC values above this (and infinite ones) count as this in Median-TTC, s.
pub const TTC_CAP: f64 = 10.0;
/// The comfortable acceleration band between adjacent steps, m/s^2.
pub const COMFORT_MIN: f64 = -3.0;
pub const COMFORT_MAX: f64 = 2.0;
/// Speed-limit tolerance, m/s.
pub const SLC_TOLERANCE: f64 = 0.01;
pub const DT: f64 = 0.1;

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
    /// % of steps with speed <= limit + tolerance.
    pub slc: f64,
    /// % of adjacent step pairs with acceleration in [COMFORT_MIN, COMFORT_MAX].
    pub comfortable: Option<f64>,
    /// Mean length of the closed spells of TTC < tau, s.
    pub rect: Option<f64>,
    /// Median over steps of min(TTC, TTC_CAP), s.
    pub median_ttc: Option<f64>,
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

/// A run's metrics file: the training round's metrics (the paper's), and the evaluation
/// episodes' (the frozen policy) when the run had any.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RunMetrics {
    pub train: Metrics,
    pub eval: Option<Metrics>,
}

fn scalar_f64(df: &DataFrame, name: &str) -> PolarsResult<Option<f64>> {
    let c = df.column(name)?.cast(&DataType::Float64)?;
    Ok(c.f64()?.get(0).filter(|v| v.is_finite()))
}

/// Computes the metrics of one run from its tables.
pub fn compute(steps: &DataFrame, episodes: &DataFrame) -> PolarsResult<Metrics> {
    let n = episodes.height() as u32;
    if n == 0 {
        return Ok(Metrics::default());
    }
    let e = episodes
        .clone()
        .lazy()
        .select([
            (col("ending").eq(lit("success")).cast(DataType::Float64).mean() * lit(100.0)).alias("sr"),
            (col("ending").eq(lit("collision")).cast(DataType::Float64).mean() * lit(100.0)).alias("collision_rate"),
            (col("ending").eq(lit("off_road")).cast(DataType::Float64).mean() * lit(100.0)).alias("off_road_rate"),
            (col("ending").eq(lit("timeout")).cast(DataType::Float64).mean() * lit(100.0)).alias("timeout_rate"),
            col("total_reward").mean().alias("reward"),
            col("duration").filter(col("ending").eq(lit("success"))).mean().alias("tct"),
        ])
        .collect()?;
    let s = steps
        .clone()
        .lazy()
        .sort(["episode", "step"], SortMultipleOptions::default())
        .with_columns([
            ((col("speed") - col("speed").shift(lit(1)).over([col("episode")])?) / lit(DT)).alias("dv"),
            when(col("min_ttc").gt(lit(TTC_CAP))).then(lit(TTC_CAP)).otherwise(col("min_ttc")).alias("ttc_capped"),
        ])
        .select([
            (col("speed").lt_eq(col("speed_limit") + lit(SLC_TOLERANCE)).cast(DataType::Float64).mean() * lit(100.0)).alias("slc"),
            (col("dv").gt_eq(lit(COMFORT_MIN)).and(col("dv").lt_eq(lit(COMFORT_MAX))).cast(DataType::Float64).filter(col("dv").is_not_null()).mean()
                * lit(100.0))
            .alias("comfortable"),
            col("ttc_capped").median().alias("median_ttc"),
        ])
        .collect()?;
    // RECT: spells of TTC < tau within an episode (run ids over the "below" flag); a spell
    // counts when the episode goes on after it (TTC recovered), its length in seconds.
    let spells = steps
        .clone()
        .lazy()
        .sort(["episode", "step"], SortMultipleOptions::default())
        .with_columns([col("min_ttc").lt(lit(TTC_TAU)).alias("below")])
        .with_columns([col("below").rle_id().over([col("episode")])?.alias("spell"), col("step").max().over([col("episode")])?.alias("last")])
        .group_by([col("episode"), col("spell")])
        .agg([col("below").first().alias("below"), len().alias("n"), col("step").max().alias("end"), col("last").first().alias("last")])
        .filter(col("below").and(col("end").lt(col("last"))))
        .select([(col("n").cast(DataType::Float64).mean() * lit(DT)).alias("rect")])
        .collect()?;
    Ok(Metrics {
        episodes: n,
        tct: scalar_f64(&e, "tct")?,
        sr: scalar_f64(&e, "sr")?.unwrap_or(0.0),
        reward: scalar_f64(&e, "reward")?.unwrap_or(0.0),
        slc: scalar_f64(&s, "slc")?.unwrap_or(0.0),
        comfortable: scalar_f64(&s, "comfortable")?,
        rect: scalar_f64(&spells, "rect")?,
        median_ttc: scalar_f64(&s, "median_ttc")?,
        collision_rate: scalar_f64(&e, "collision_rate")?.unwrap_or(0.0),
        off_road_rate: scalar_f64(&e, "off_road_rate")?.unwrap_or(0.0),
        timeout_rate: scalar_f64(&e, "timeout_rate")?.unwrap_or(0.0),
        short_share: short_share(episodes)?,
    })
}

/// Mean of the episodes' `short_share` column, %, when it has values.
fn short_share(episodes: &DataFrame) -> PolarsResult<Option<f64>> {
    if episodes.column("short_share").is_err() {
        return Ok(None);
    }
    let m = episodes.clone().lazy().select([(col("short_share").cast(DataType::Float64).mean() * lit(100.0)).alias("s")]).collect()?;
    scalar_f64(&m, "s")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> (DataFrame, DataFrame) {
        // Episode 0: 5 steps, success. Episode 1: 3 steps, collision.
        let steps = df!(
            "episode" => [0u32, 0, 0, 0, 0, 1, 1, 1],
            "step" => [1u32, 2, 3, 4, 5, 1, 2, 3],
            "speed" => [10.0, 10.1, 10.4, 10.3, 14.0, 5.0, 5.1, 5.0],
            "speed_limit" => [13.89; 8],
            "min_ttc" => [f64::INFINITY, 2.0, 1.0, 5.0, 20.0, 2.5, 2.0, 1.0],
        )
        .unwrap();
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
        let (s, e) = frames();
        let m = compute(&s, &e).unwrap();
        assert_eq!(m.episodes, 2);
        assert_eq!(m.sr, 50.0);
        assert_eq!(m.collision_rate, 50.0);
        assert_eq!((m.off_road_rate, m.timeout_rate, m.short_share), (0.0, 0.0, None));
        assert_eq!(m.reward, 55.0);
        assert_eq!(m.tct, Some(0.5)); // only the successful episode
        // SLC: 14.0 > 13.89 + 0.01 on one step of 8: 87.5 %.
        assert_eq!(m.slc, 87.5);
        // Comfortable: pairs (per episode) with dv/dt in [-3, 2]: ep 0: +1, +3, -1, +37 -> 2 of 4;
        // ep 1: +1, -1 -> 2 of 2. 4 of 6 = 66.67 %.
        assert!((m.comfortable.unwrap() - 400.0 / 6.0).abs() < 1e-9, "{:?}", m.comfortable);
        // RECT: ep 0 has one spell below 3 s (steps 2-3, 2 steps) that recovers at step 4: 0.2 s;
        // ep 1 is below from step 1 to its end (no recovery): not counted.
        assert!((m.rect.unwrap() - 0.2).abs() < 1e-9, "{:?}", m.rect);
        // Median-TTC of capped [10, 2, 1, 5, 10, 2.5, 2, 1] = mean of the middle two (2, 2.5).
        assert!((m.median_ttc.unwrap() - 2.25).abs() < 1e-9);
    }

    #[test]
    fn no_success_no_tct_and_no_spell_no_rect() {
        let steps = df!("episode" => [0u32, 0], "step" => [1u32, 2], "speed" => [1.0, 1.0], "speed_limit" => [10.0, 10.0], "min_ttc" => [9.0, 9.0]).unwrap();
        let eps = df!("episode" => [0u32], "ending" => ["timeout"], "total_reward" => [3.0], "duration" => [0.2]).unwrap();
        let m = compute(&steps, &eps).unwrap();
        assert_eq!(m.tct, None);
        assert_eq!(m.rect, None);
        assert_eq!(m.sr, 0.0);
        assert_eq!(m.timeout_rate, 100.0);
    }

    #[test]
    fn short_share_is_the_mean_over_episodes() {
        // Episode shares 0.25 and 0.75 (a long and a short episode weigh the same): 50 %;
        // off-road one of two.
        let steps = df!("episode" => [0u32, 1], "step" => [1u32, 1], "speed" => [1.0, 1.0], "speed_limit" => [10.0, 10.0], "min_ttc" => [9.0, 9.0]).unwrap();
        let eps = df!("episode" => [0u32, 1], "ending" => ["off_road", "success"], "total_reward" => [3.0, 4.0], "duration" => [0.2, 60.0], "short_share" => [Some(0.25), Some(0.75)]).unwrap();
        let m = compute(&steps, &eps).unwrap();
        assert_eq!(m.short_share, Some(50.0));
        assert_eq!(m.off_road_rate, 50.0);
    }
}
