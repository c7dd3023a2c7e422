//! Eq (12)-(15): the short-term policy's dynamic fear boundary. Risk neighbours (ahead of the
//! ego, distance below dist_r, approaching, TTC below TTC_r), their braking demand brake_req, the bound
//! b_req (the most negative demand, normalised by the ego's maximum braking), and the
//! minimum-shift projection of the risk action onto the box [-1, 1]^2 with the vertical
//! component capped at b_req.

use crate::agent::config::ProjectionMode;

/// Eq (12)'s epsilon.
pub const EPS: f64 = 1e-3;

/// brake_req = -max(v_rel, 0)^2 / (2 max(dist - dist_min, eps)), m/s^2 (<= 0).
pub fn brake_req(dist: f64, closing: f64, dist_min: f64) -> f64 {
    -(closing.max(0.0).powi(2)) / (2.0 * (dist - dist_min).max(EPS))
}

/// Eq (12)'s TTC = dist / max(v_rel, eps).
pub fn ttc(dist: f64, closing: f64) -> f64 {
    dist / closing.max(EPS)
}

/// A neighbour as eq (12) sees it: box-to-box distance (m), closing speed along the line of
/// sight (m/s, > 0 approaching) and bearing in the ego's frame (rad, 0 = dead ahead).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiskInput {
    pub dist: f64,
    pub closing: f64,
    pub bearing: f64,
}

/// The direction rule of the risk set: only neighbours in the ego's front half-plane
/// (|bearing| < 90 degrees). Braking cannot avoid a vehicle closing in from behind or from the
/// rear sides (it makes those conflicts worse), so they never bound the vertical action.
pub fn ahead(bearing: f64) -> bool {
    bearing.cos() > 0.0
}

/// The risk set's brake demands: neighbours ahead with dist < dist_r, v_rel > 0, TTC < TTC_r.
pub fn risk_brake_demands(neighbours: &[RiskInput], dist_r: f64, ttc_r: f64, dist_min: f64) -> Vec<f64> {
    neighbours
        .iter()
        .filter(|n| ahead(n.bearing) && n.dist < dist_r && n.closing > 0.0 && ttc(n.dist, n.closing) < ttc_r)
        .map(|n| brake_req(n.dist, n.closing, dist_min))
        .collect()
}

/// Eq (15)'s b_req normalised by the maximum braking, floored at -1; None without risk.
pub fn brake_bound(demands: &[f64], max_brake: f64) -> Option<f64> {
    demands.iter().cloned().reduce(f64::min).map(|b| (b / max_brake).max(-1.0))
}

/// Eq (13)-(15): the minimum-shift safe action. Each component is clipped to [-1, 1]
/// (tau_safe); with a bound, the vertical component is also capped at b_req. Both constraints
/// act on separate coordinates, so the componentwise clip is the Euclidean projection.
pub fn project(risk: [f32; 2], bound: Option<f64>, mode: ProjectionMode) -> [f32; 2] {
    match mode {
        ProjectionMode::None => risk,
        ProjectionMode::BoxOnly => [risk[0].clamp(-1.0, 1.0), risk[1].clamp(-1.0, 1.0)],
        ProjectionMode::FearBoundary => {
            let vertical = risk[1].clamp(-1.0, 1.0);
            let vertical = match bound {
                Some(b) => vertical.min(b as f32),
                None => vertical,
            };
            [risk[0].clamp(-1.0, 1.0), vertical]
        }
    }
}

/// Lateral position (observation index 26, +-1 = the body touching the road's edge) beyond
/// which the fear boundary forbids steering further towards that edge.
pub const EDGE_ZONE: f64 = 0.8;

/// The road edge's part of the fear boundary (ours; eq 13-15 bound only the vertical action):
/// near an edge the steer towards it is clipped to 0, the minimum shift that keeps the car on
/// the road (steer > 0 = right, lateral > 0 = left). Only with the full fear boundary (combos
/// 1-8); the box-only and no-boundary ablations keep the steer as it is.
pub fn keep_on_road(action: [f32; 2], lateral: f64, mode: ProjectionMode) -> [f32; 2] {
    if mode != ProjectionMode::FearBoundary {
        return action;
    }
    let mut a = action;
    if lateral > EDGE_ZONE {
        a[0] = a[0].max(0.0);
    }
    if lateral < -EDGE_ZONE {
        a[0] = a[0].min(0.0);
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brake_req_and_ttc_by_hand() {
        // Closing at 10 m/s, 12 m away, keeping 2 m: -100 / (2 * 10) = -5 m/s^2; TTC 1.2 s.
        assert!((brake_req(12.0, 10.0, 2.0) + 5.0).abs() < 1e-12);
        assert!((ttc(12.0, 10.0) - 1.2).abs() < 1e-12);
        assert_eq!(brake_req(12.0, -3.0, 2.0), 0.0);
        // Inside dist_min: the denominator floors at 2 eps: -4 / 0.002 = -2000.
        assert!((brake_req(1.0, 2.0, 2.0) + 2000.0).abs() < 1e-9);
    }

    #[test]
    fn risk_set_filters_distance_approach_and_ttc() {
        let r = |dist, closing, deg: f64| RiskInput { dist, closing, bearing: deg.to_radians() };
        let n = [
            r(12.0, 10.0, 0.0),
            r(40.0, 20.0, 0.0),
            r(10.0, -1.0, 0.0),
            r(20.0, 2.0, 0.0),
            r(8.0, 6.0, 180.0),
            r(8.0, 6.0, -120.0),
        ];
        // (40, 20): beyond dist_r 30; (10, -1): receding; (20, 2): TTC 10 > 3; the two at 8 m
        // closing at 6 m/s (TTC 1.33 s) are behind and rear-right: not in the risk set.
        let d = risk_brake_demands(&n, 30.0, 3.0, 2.0);
        assert_eq!(d.len(), 1);
        // The same car closing from the front-left (60 degrees) is.
        assert_eq!(risk_brake_demands(&[r(8.0, 6.0, 60.0)], 30.0, 3.0, 2.0).len(), 1);
        assert!(ahead(0.0) && ahead(1.5) && !ahead(1.6) && !ahead(std::f64::consts::PI));
        assert!((brake_bound(&d, 6.0).unwrap() + 5.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn projection_cases() {
        let m = ProjectionMode::FearBoundary;
        // No risk neighbour: only the box.
        assert_eq!(project([1.5, 0.5], None, m), [1.0, 0.5]);
        // Bound active: vertical capped at -0.3.
        assert_eq!(project([0.2, 0.5], Some(-0.3), m), [0.2, -0.3]);
        // A bound below -1 is floored at -1 by brake_bound: -12 / 6 -> -1.
        let b = brake_bound(&[-12.0], 6.0);
        assert_eq!(b, Some(-1.0));
        assert_eq!(project([0.0, 0.9], b, m), [0.0, -1.0]);
        // Already below the bound: unchanged.
        assert_eq!(project([0.0, -0.8], Some(-0.3), m), [0.0, -0.8]);
        // Ablations: box only ignores the bound; none passes the raw action.
        assert_eq!(project([0.2, 0.5], Some(-0.3), ProjectionMode::BoxOnly), [0.2, 0.5]);
        assert_eq!(project([1.2, 0.5], Some(-0.3), ProjectionMode::None), [1.2, 0.5]);
    }

    #[test]
    fn the_road_edge_bounds_the_steer() {
        let m = ProjectionMode::FearBoundary;
        // Near the left edge (0.9 > 0.8) a left steer (-0.4) becomes 0, a right one stays.
        assert_eq!(keep_on_road([-0.4, 0.2], 0.9, m), [0.0, 0.2]);
        assert_eq!(keep_on_road([0.3, 0.2], 0.9, m), [0.3, 0.2]);
        // Near the right edge the mirror; in the middle nothing changes.
        assert_eq!(keep_on_road([0.5, 0.0], -0.85, m), [0.0, 0.0]);
        assert_eq!(keep_on_road([0.5, 0.0], 0.5, m), [0.5, 0.0]);
        // The ablations without the fear boundary keep the steer.
        assert_eq!(keep_on_road([-0.4, 0.2], 0.9, ProjectionMode::BoxOnly), [-0.4, 0.2]);
    }
}
