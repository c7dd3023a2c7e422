//! Reward and cost of one step (docs/environment.md).
//!
//! Reward = progress + terminal terms, scaled to the route so that the cumulative reward of a
//! successful episode is about 100 whatever its length (the paper's Reward is 85-105 in every
//! table, for 22 s and 240 s episodes alike):
//!   r_t = 80 * (route progress this step / route length)
//!         - 1.0 * (overspeed / speed limit)         (per step, overspeed = max(0, v - limit))
//!         - 1 while the steer pushes past the road's edge (per step; 10 in a row leave it)
//!         + 20 on success, - 30 on collision or leaving the road.
//! Cost c_t in [0, 1]: 1 on collision or leaving the road, else max(0, 1 - minTTC / 3 s).

/// Reward of reaching the end of the route, spread over the progress.
pub const PROGRESS_REWARD: f64 = 80.0;
pub const SUCCESS_BONUS: f64 = 20.0;
pub const CRASH_PENALTY: f64 = 30.0;
/// Per step, times overspeed / limit. Sized so that driving at the limit is the discounted
/// optimum (`tests::driving_at_the_limit_pays_more_than_speeding`): at 0.05 a free run over
/// scene A's route paid most at the ego's top speed (the guide's SLC-near-40% finding; our
/// frozen policies drove at 16.67 m/s under a 13.89 limit, SLC 8-13%).
pub const OVERSPEED_WEIGHT: f64 = 1.0;
/// Per step the steer pushes the body past the road's edge (the car is held there; 10 such
/// steps in a row leave the road, -30). Without it the critics see nothing of the 9 steps
/// before the crash, and a steer bias learnt for other reasons (its reward is flat) drives the
/// frozen policy off the road.
pub const EDGE_PENALTY: f64 = 1.0;
/// TTC below which the cost grows linearly from 0 (at this TTC) to 1 (at TTC 0), s.
pub const COST_TTC: f64 = 3.0;

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The ego arrived at its destination.
    Success,
    Collision,
    OffRoad,
    /// The step cap was reached.
    Timeout,
}

impl Ending {
    pub fn as_str(&self) -> &'static str {
        match self {
            Ending::Success => "success",
            Ending::Collision => "collision",
            Ending::OffRoad => "off_road",
            Ending::Timeout => "timeout",
        }
    }
    pub fn is_crash(&self) -> bool {
        matches!(self, Ending::Collision | Ending::OffRoad)
    }
}

/// r_t for `progress` metres of a `route_length` route at `speed` under `limit`, the steer
/// pushing past the road's edge or not.
pub fn reward(
    progress: f64,
    route_length: f64,
    speed: f64,
    limit: f64,
    pushing_edge: bool,
    ending: Option<Ending>,
) -> f64 {
    let mut r = PROGRESS_REWARD * progress.max(0.0) / route_length.max(1.0);
    if pushing_edge {
        r -= EDGE_PENALTY;
    }
    if limit > 0.0 {
        r -= OVERSPEED_WEIGHT * (speed - limit).max(0.0) / limit;
    }
    match ending {
        Some(Ending::Success) => r += SUCCESS_BONUS,
        Some(e) if e.is_crash() => r -= CRASH_PENALTY,
        _ => {}
    }
    r
}

/// c_t in [0, 1].
pub fn cost(min_ttc: f64, crashed: bool) -> f64 {
    if crashed {
        1.0
    } else {
        (1.0 - min_ttc / COST_TTC).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_whole_route_earns_eighty_plus_the_bonus() {
        // 300 m route in 300 steps of 1 m each, never over the limit, then success.
        let total: f64 = (0..300)
            .map(|i| reward(1.0, 300.0, 10.0, 13.89, false, if i == 299 { Some(Ending::Success) } else { None }))
            .sum();
        assert!((total - 100.0).abs() < 1e-9, "{total}");
    }

    #[test]
    fn overspeed_and_crash_terms() {
        // 0 progress, 2 m/s over a 10 m/s limit: -1.0 * 0.2 = -0.2; collision: -30.
        assert!((reward(0.0, 100.0, 12.0, 10.0, false, None) + 0.2).abs() < 1e-12);
        assert!((reward(0.0, 100.0, 5.0, 10.0, false, Some(Ending::Collision)) + 30.0).abs() < 1e-12);
        assert_eq!(reward(0.0, 100.0, 5.0, 10.0, false, Some(Ending::Timeout)), 0.0);
        // Pushing past the road's edge: -1 a step.
        assert!((reward(0.0, 100.0, 5.0, 10.0, true, None) + 1.0).abs() < 1e-12);
    }

    /// Discounted return (gamma 0.99, 0.1 s steps) of a free run over scene A's 279.25 m at a
    /// constant speed under a 13.89 m/s limit, with the overspeed weight `w`.
    fn free_run_return(speed: f64, w: f64) -> f64 {
        let (len, limit, gamma): (f64, f64, f64) = (279.25, 13.89, 0.99);
        let (mut driven, mut ret, mut t) = (0.0, 0.0, 0);
        while driven < len {
            let d = (speed * 0.1).min(len - driven);
            driven += d;
            let done = driven >= len;
            let r = PROGRESS_REWARD * d / len - w * (speed - limit).max(0.0) / limit
                + if done { SUCCESS_BONUS } else { 0.0 };
            ret += gamma.powi(t) * r;
            t += 1;
        }
        ret
    }

    #[test]
    fn driving_at_the_limit_pays_more_than_speeding() {
        // At the limit: 202 steps of 80 * 1.389 / 279.25 = 0.398 each plus 20 at the end,
        // discounted: 0.398 * (1 - 0.99^202) / 0.01 + 20 * 0.99^201 = 34.5 + 2.7 = 37.2.
        // At the ego's top speed 16.67 (0.2 over the limit, relative) each step also pays
        // -w * 0.2: with w = 1, 168 steps of 0.478 - 0.2 plus 20 * 0.99^167 = 22.6 + 3.7 = 26.3;
        // with the old w = 0.05 it was 41.8, the top speed paid most.
        let at_limit = free_run_return(13.89, OVERSPEED_WEIGHT);
        assert!((at_limit - 37.17).abs() < 0.01, "{at_limit}");
        for over in [14.5, 15.0, 16.67] {
            assert!(free_run_return(over, OVERSPEED_WEIGHT) < at_limit - 1.0, "{over} m/s");
        }
        assert!(free_run_return(16.67, 0.05) > at_limit + 4.0);
        // And slower than the limit is worse too: the optimum is the limit.
        assert!(free_run_return(12.5, OVERSPEED_WEIGHT) < at_limit);
    }

    #[test]
    fn cost_ramps_with_ttc() {
        assert_eq!(cost(f64::INFINITY, false), 0.0);
        assert_eq!(cost(3.0, false), 0.0);
        assert!((cost(1.5, false) - 0.5).abs() < 1e-12);
        assert_eq!(cost(0.0, false), 1.0);
        assert_eq!(cost(10.0, true), 1.0);
    }
}
