//! The observation of eq (1): six sectors around the ego in the ego's own frame, the nearest
//! vehicle of each within the sensing radius, Z = [distance, bearing, closing speed, relative
//! heading], then the ego's speed and heading: 26 numbers, each scaled to [-1, 1].
//!
//! Scales (docs/environment.md): distance / sensing radius (box-to-box gap, in [0, 1]);
//! bearing / pi (0 = dead ahead, positive = left); closing speed / 20 m/s clipped to [-1, 1]
//! (positive = approaching); relative heading / pi; ego speed / 20 m/s clipped to [0, 1]; ego
//! heading (world, 0 = east, counter-clockwise) / pi. An empty sector reads distance 1 (the
//! sensing radius), bearing = the sector's centre / pi, closing speed 0, relative heading 0,
//! so it is never a risk neighbour of eq (12).

use std::f64::consts::PI;

use crate::geometry::{box_gap, wrap_angle, OrientedBox, Pose};

pub const OBS_DIM: usize = 26;
pub const N_SECTORS: usize = 6;
/// Sector names in observation order.
pub const SECTORS: [&str; N_SECTORS] = ["front_right", "front", "front_left", "rear_left", "rear", "rear_right"];
/// Sector centres, radians from dead ahead (positive = left).
const SECTOR_CENTRES_DEG: [f64; N_SECTORS] = [-60.0, 0.0, 60.0, 120.0, 180.0, -120.0];
/// Speed scale for closing and ego speeds, m/s.
pub const SPEED_SCALE: f64 = 20.0;

/// The nearest vehicle in one sector, in physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbour {
    /// Vehicle id; `None` for an empty sector.
    pub id: Option<String>,
    /// Box-to-box gap, m (the sensing radius when empty).
    pub dist: f64,
    /// Radians from the ego's heading, positive = left.
    pub bearing: f64,
    /// Closing speed along the line of sight, m/s, positive = approaching.
    pub closing_speed: f64,
    /// Neighbour heading minus ego heading, radians.
    pub rel_heading: f64,
    /// Time until the two boxes would touch if both kept their velocity, s (infinite when
    /// they would not within [`TTC_HORIZON`]). This is the TTC of the info record, the cost
    /// and the metrics; eq (12)'s own dist / closing-speed TTC is [`line_of_sight_ttc`].
    pub ttc: f64,
}

impl Neighbour {
    pub fn empty(sector: usize, radius: f64) -> Self {
        Neighbour {
            id: None,
            dist: radius,
            bearing: SECTOR_CENTRES_DEG[sector].to_radians(),
            closing_speed: 0.0,
            rel_heading: 0.0,
            ttc: f64::INFINITY,
        }
    }
    pub fn ttc(&self) -> f64 {
        self.ttc
    }
}

/// Horizon of the predicted TTC, s.
pub const TTC_HORIZON: f64 = 8.0;
const TTC_STEP: f64 = 0.1;

/// Constant-velocity TTC: the first time (searched in 0.1 s steps, then halved twice) at which
/// the two oriented boxes, each moving on at its current velocity, overlap; 0 when they
/// overlap now; infinite when they do not within [`TTC_HORIZON`].
pub fn predicted_ttc(ego: &Pose, other: &Pose) -> f64 {
    let (be, bo) = (OrientedBox::of(ego), OrientedBox::of(other));
    if be.overlaps(&bo) {
        return 0.0;
    }
    // Only the relative motion matters: move the other box by (v_o - v_e) t.
    let (ve, vo) = (ego.velocity(), other.velocity());
    let (rvx, rvy) = (vo.0 - ve.0, vo.1 - ve.1);
    // Out of reach within the horizon: the centres cannot come within the two radii.
    let centre = (other.x - ego.x).hypot(other.y - ego.y);
    if centre - ego.radius() - other.radius() > rvx.hypot(rvy) * TTC_HORIZON {
        return f64::INFINITY;
    }
    let hits = |t: f64| be.overlaps(&bo.shifted(rvx * t, rvy * t));
    let mut t = TTC_STEP;
    while t <= TTC_HORIZON + 1e-9 {
        if hits(t) {
            // Refine inside (t - step, t].
            let (mut lo, mut hi) = (t - TTC_STEP, t);
            for _ in 0..4 {
                let mid = 0.5 * (lo + hi);
                if hits(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return hi;
        }
        t += TTC_STEP;
    }
    f64::INFINITY
}

/// Eq (12)'s TTC = dist / closing speed for an approaching vehicle; infinite otherwise.
pub fn line_of_sight_ttc(dist: f64, closing_speed: f64) -> f64 {
    if closing_speed > 0.0 {
        dist.max(0.0) / closing_speed
    } else {
        f64::INFINITY
    }
}

/// The sector of a bearing (radians, 0 = ahead, positive = left).
pub fn sector_of(bearing: f64) -> usize {
    let d = wrap_angle(bearing).to_degrees();
    if d.abs() < 30.0 {
        1
    } else if (30.0..90.0).contains(&d) {
        2
    } else if (90.0..150.0).contains(&d) {
        3
    } else if d >= 150.0 || d < -150.0 {
        4
    } else if (-150.0..-90.0).contains(&d) {
        5
    } else {
        0
    }
}

/// Describes `other` as seen from `ego` (its predicted TTC included).
pub fn relate(ego: &Pose, id: &str, other: &Pose) -> Neighbour {
    let mut n = relate_without_ttc(ego, id, other);
    n.ttc = predicted_ttc(ego, other);
    n
}

fn relate_without_ttc(ego: &Pose, id: &str, other: &Pose) -> Neighbour {
    let (ahead, left) = ego.to_local(other.x, other.y);
    let bearing = left.atan2(ahead);
    let (dx, dy) = (other.x - ego.x, other.y - ego.y);
    let norm = (dx * dx + dy * dy).sqrt().max(1e-9);
    let (ve, vo) = (ego.velocity(), other.velocity());
    let closing = -((vo.0 - ve.0) * dx + (vo.1 - ve.1) * dy) / norm;
    Neighbour {
        id: Some(id.to_string()),
        dist: box_gap(ego, other),
        bearing,
        closing_speed: closing,
        rel_heading: wrap_angle(other.heading - ego.heading),
        ttc: f64::INFINITY,
    }
}

/// The nearest vehicle per sector within `radius` (by gap).
pub fn sectors<'a>(ego: &Pose, others: impl Iterator<Item = (&'a str, &'a Pose)>, radius: f64) -> [Neighbour; N_SECTORS] {
    let mut out: [Neighbour; N_SECTORS] = std::array::from_fn(|i| Neighbour::empty(i, radius));
    let mut winners: [Option<&Pose>; N_SECTORS] = [None; N_SECTORS];
    for (id, p) in others {
        // Cheap rejection before the box gap: centres farther apart than radius + both radii.
        if (p.x - ego.x).hypot(p.y - ego.y) > radius + ego.radius() + p.radius() {
            continue;
        }
        let n = relate_without_ttc(ego, id, p);
        if n.dist > radius {
            continue;
        }
        let s = sector_of(n.bearing);
        if out[s].id.is_none() || n.dist < out[s].dist {
            out[s] = n;
            winners[s] = Some(p);
        }
    }
    for (n, p) in out.iter_mut().zip(winners) {
        if let Some(p) = p {
            n.ttc = predicted_ttc(ego, p);
        }
    }
    out
}

/// The normalised 26-number state of eq (1).
pub fn state_vector(neighbours: &[Neighbour; N_SECTORS], ego: &Pose, radius: f64) -> [f32; OBS_DIM] {
    let mut s = [0f32; OBS_DIM];
    for (i, n) in neighbours.iter().enumerate() {
        s[4 * i] = (n.dist / radius).clamp(0.0, 1.0) as f32;
        s[4 * i + 1] = (wrap_angle(n.bearing) / PI) as f32;
        s[4 * i + 2] = (n.closing_speed / SPEED_SCALE).clamp(-1.0, 1.0) as f32;
        s[4 * i + 3] = (n.rel_heading / PI) as f32;
    }
    s[24] = (ego.speed / SPEED_SCALE).clamp(0.0, 1.0) as f32;
    s[25] = (wrap_angle(ego.heading) / PI) as f32;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, heading: f64, speed: f64) -> Pose {
        Pose { x, y, heading, length: 4.0, width: 2.0, speed }
    }

    #[test]
    fn sectors_follow_the_ego_frame() {
        assert_eq!(sector_of(0.0), 1);
        assert_eq!(sector_of(45f64.to_radians()), 2);
        assert_eq!(sector_of(100f64.to_radians()), 3);
        assert_eq!(sector_of(PI), 4);
        assert_eq!(sector_of(-100f64.to_radians()), 5);
        assert_eq!(sector_of(-45f64.to_radians()), 0);
    }

    #[test]
    fn oncoming_car_ahead_of_a_north_facing_ego() {
        // Ego at origin facing north at 10 m/s; a car 20 m north (centres) facing south at 5 m/s.
        let ego = pose(0.0, 0.0, PI / 2.0, 10.0);
        let other = pose(0.0, 20.0, -PI / 2.0, 5.0);
        let n = relate(&ego, "v", &other);
        assert_eq!(sector_of(n.bearing), 1);
        assert!((n.dist - 16.0).abs() < 1e-9); // 20 - 2 - 2
        assert!((n.closing_speed - 15.0).abs() < 1e-9);
        assert!((n.rel_heading.abs() - PI).abs() < 1e-9);
        assert!((line_of_sight_ttc(n.dist, n.closing_speed) - 16.0 / 15.0).abs() < 1e-9);
        // Head-on in the same lane: the 16 m gap closes at 15 m/s: 1.0667 s, found to 1/160 s.
        assert!((n.ttc - 16.0 / 15.0).abs() < 0.01, "{}", n.ttc);
    }

    #[test]
    fn oncoming_car_in_the_next_lane_never_collides() {
        // Same as above but 3.5 m to the left: closing along the line of sight, no overlap ever.
        let ego = pose(0.0, 0.0, PI / 2.0, 10.0);
        let other = pose(-3.5, 20.0, -PI / 2.0, 5.0);
        let n = relate(&ego, "v", &other);
        assert!(n.closing_speed > 0.0);
        assert!(n.ttc.is_infinite());
    }

    #[test]
    fn crossing_car_predicted_ttc() {
        // Ego north at 10 m/s from the origin; a car 20 m ahead coming from the right (heading
        // west) at 10 m/s, 20 m to the right. Both reach (0, 20) at t = 2 s; the boxes (4 x 2)
        // first touch earlier: ego front at 2 + 10t must reach 20 - 1, the car's left side
        // at 20 - 10t - 2 (its front) within ego's half width 1: t ~ 1.7 s.
        let ego = pose(0.0, 0.0, PI / 2.0, 10.0);
        let other = pose(20.0, 20.0, PI, 10.0);
        let t = predicted_ttc(&ego, &other);
        assert!((t - 1.7).abs() < 0.02, "{t}");
    }

    #[test]
    fn receding_car_has_infinite_ttc() {
        let ego = pose(0.0, 0.0, 0.0, 5.0);
        let other = pose(20.0, 0.0, 0.0, 10.0);
        let n = relate(&ego, "v", &other);
        assert!(n.closing_speed < 0.0 && n.ttc.is_infinite());
        assert!(line_of_sight_ttc(n.dist, n.closing_speed).is_infinite());
    }

    #[test]
    fn empty_sectors_and_normalisation() {
        let ego = pose(0.0, 0.0, 0.0, 10.0);
        let others = [("a".to_string(), pose(-30.0, 0.0, 0.0, 12.0)), ("far".to_string(), pose(0.0, 80.0, 0.0, 0.0))];
        let ns = sectors(&ego, others.iter().map(|(i, p)| (i.as_str(), p)), 50.0);
        assert_eq!(ns[4].id.as_deref(), Some("a")); // rear
        assert!(ns[2].id.is_none()); // the car 80 m left is outside the radius
        let s = state_vector(&ns, &ego, 50.0);
        assert!((s[16] - 26.0 / 50.0).abs() < 1e-6); // rear gap 30 - 4
        assert!((s[18] - 0.1).abs() < 1e-6); // closing 2 m/s / 20
        assert_eq!(s[8], 1.0); // front-left empty: distance 1
        assert!((s[9] - 1.0 / 3.0).abs() < 1e-6); // its bearing: 60 deg / 180
        assert!((s[24] - 0.5).abs() < 1e-6);
        assert!(s.iter().all(|v| (-1.0..=1.0).contains(v)));
    }
}
