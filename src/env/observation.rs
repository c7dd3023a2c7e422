//! The observation of eq (1): six sectors around the ego in the ego's own frame, the nearest
//! vehicle of each within the sensing radius, Z = [distance, bearing, closing speed, relative
//! heading], then the ego's speed and heading (26 numbers, the paper's), and the ego's lateral
//! position on its road (one more, ours: with a steering action and no road edge in eq (1) the
//! policy cannot tell where the edge is, and a steer bias drives it off the road), the speed
//! limit at the ego and the distance to the next junction or the route's end (two more, ours: the reward charges
//! speed over the limit, which drops inside a junction, and a state without the limit or the
//! junction ahead gives the critics a reward they cannot predict from the state): 29 numbers,
//! each scaled to [-1, 1].
//!
//! Scales (docs/environment.md): distance / sensing radius (box-to-box gap, in [0, 1]);
//! bearing / pi (0 = dead ahead, positive = left); closing speed / 20 m/s clipped to [-1, 1]
//! (positive = approaching); relative heading / pi; ego speed / 20 m/s clipped to [0, 1]; ego
//! heading (world, 0 = east, counter-clockwise) / pi; lateral position = the centre's offset
//! from the road's centre line / the room the body has on either side (+-1 = touching the
//! edge, positive = left); speed limit / 20 m/s clipped to [0, 1]; distance to the end of the
//! ego's lane / sensing radius clipped to [0, 1] (0 inside a junction). An empty sector reads distance 1 (the
//! sensing radius), bearing = the sector's centre / pi, closing speed 0, relative heading 0,
//! so it is never a risk neighbour of eq (12).
//!
//! It also owns the predicted TTC: vehicles moved on at their current speed along their
//! [`Track`]s (their lanes ahead, through the junction, when known; straight on otherwise).

use std::f64::consts::PI;

use crate::env::geometry::{box_gap, wrap_angle, OrientedBox, Polyline, Pose};

pub const OBS_DIM: usize = 29;
/// Index of the ego's lateral position in the state.
pub const LATERAL: usize = 26;
/// Index of the speed limit at the ego in the state.
pub const SPEED_LIMIT: usize = 27;
/// Index of the distance to the end of the ego's lane (the next junction, or the route's end).
pub const TO_JUNCTION: usize = 28;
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
    /// Time until the two boxes would touch if both drove on at their speed along their lanes
    /// ahead ([`Track`]), s (infinite when they would not within [`TTC_HORIZON`]). This is the TTC of the info record, the cost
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

/// A vehicle's predicted motion over the TTC horizon: its front bumper moves on at its
/// current speed along a path (from one length behind the front, so the box at t = 0 is the
/// vehicle's), the box's axis from its rear to its front.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub pose: Pose,
    path: Polyline,
    /// Arc length of the front bumper on `path` at t = 0.
    front_s: f64,
}

impl Track {
    /// Straight on along the current heading: the constant-velocity prediction, for a vehicle
    /// whose lanes ahead are unknown.
    pub fn straight(pose: &Pose) -> Self {
        let (c, s) = (pose.heading.cos(), pose.heading.sin());
        let half = 0.5 * pose.length;
        let behind = half + 1.0;
        let path = Polyline::new([(pose.x - behind * c, pose.y - behind * s), (pose.x + half * c, pose.y + half * s)])
            .expect("two distinct points");
        Track { pose: *pose, path, front_s: pose.length + 1.0 }
    }

    /// Along `ahead`, the centre line ahead of the vehicle's front from the point of its lane
    /// at its lane position ([`crate::env::network::Network::path_ahead`]), keeping the front's
    /// current lateral offset from that line; straight on beyond its end. Straight when
    /// `ahead` has fewer than two distinct points.
    pub fn along(pose: &Pose, ahead: &[(f64, f64)]) -> Self {
        let (c, s) = (pose.heading.cos(), pose.heading.sin());
        let half = 0.5 * pose.length;
        let front = (pose.x + half * c, pose.y + half * s);
        let behind = (front.0 - (pose.length + 1.0) * c, front.1 - (pose.length + 1.0) * s);
        let Some(line) = Polyline::new(ahead.iter().copied()) else { return Self::straight(pose) };
        let pts = line.points();
        let normal = |a: (f64, f64), b: (f64, f64)| {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let n = dx.hypot(dy);
            (-dy / n, dx / n)
        };
        // Signed offset of the front from the line (left positive), from its first segment.
        let n0 = normal(pts[0], pts[1]);
        let offset = (front.0 - pts[0].0) * n0.0 + (front.1 - pts[0].1) * n0.1;
        // Each later point moved by the offset along its mitred normal (the bisector of the two
        // segments' normals, lengthened so both segments stay `offset` from the line).
        let shifted = (1..pts.len()).map(|i| {
            let n_in = normal(pts[i - 1], pts[i]);
            let n = match pts.get(i + 1) {
                Some(&next) => {
                    let n_out = normal(pts[i], next);
                    let (bx, by) = (n_in.0 + n_out.0, n_in.1 + n_out.1);
                    let b = bx.hypot(by);
                    if b < 1e-9 {
                        n_in
                    } else {
                        let cos = ((bx * n_in.0 + by * n_in.1) / b).max(0.2);
                        (bx / b / cos, by / b / cos)
                    }
                }
                None => n_in,
            };
            (pts[i].0 + offset * n.0, pts[i].1 + offset * n.1)
        });
        match Polyline::new([behind, front].into_iter().chain(shifted)) {
            Some(path) => Track { pose: *pose, path, front_s: pose.length + 1.0 },
            None => Self::straight(pose),
        }
    }

    /// The vehicle's box `t` seconds ahead.
    pub fn box_at(&self, t: f64) -> OrientedBox {
        if t == 0.0 {
            return OrientedBox::of(&self.pose);
        }
        let s = self.front_s + self.pose.speed * t;
        let front = self.path.at(s);
        let rear = self.path.at(s - self.pose.length);
        OrientedBox::from_ends(front, rear, self.pose.width, self.pose.heading)
    }
}

/// The ego's forecast boxes on the search grid, computed once per step and tested against
/// every other vehicle's track.
#[derive(Debug, Clone)]
pub struct TtcPredictor {
    ego: Track,
    grid: Vec<OrientedBox>,
}

impl TtcPredictor {
    pub fn new(ego: Track) -> Self {
        let n = (TTC_HORIZON / TTC_STEP).round() as usize;
        let grid = (0..=n).map(|k| ego.box_at(k as f64 * TTC_STEP)).collect();
        TtcPredictor { ego, grid }
    }

    /// The first time within [`TTC_HORIZON`] at which the two boxes, each moving on along its
    /// track, overlap (searched in 0.1 s steps, refined by bisection to 1/160 s); 0 when they
    /// overlap now; infinite when they do not within the horizon.
    pub fn ttc(&self, other: &Track) -> f64 {
        if self.grid[0].overlaps(&other.box_at(0.0)) {
            return 0.0;
        }
        let (e, o) = (&self.ego.pose, &other.pose);
        // Out of reach: the centres cannot come within the two radii in the horizon.
        let centre = (o.x - e.x).hypot(o.y - e.y);
        if centre - e.radius() - o.radius() > (e.speed.abs() + o.speed.abs()) * TTC_HORIZON {
            return f64::INFINITY;
        }
        let hits = |t: f64| self.ego.box_at(t).overlaps(&other.box_at(t));
        for k in 1..self.grid.len() {
            let t = k as f64 * TTC_STEP;
            if self.grid[k].overlaps(&other.box_at(t)) {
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
        }
        f64::INFINITY
    }
}

/// Constant-velocity TTC: [`TtcPredictor::ttc`] with both vehicles moving straight on along
/// their headings (the prediction for vehicles whose lanes are unknown).
pub fn predicted_ttc(ego: &Pose, other: &Pose) -> f64 {
    TtcPredictor::new(Track::straight(ego)).ttc(&Track::straight(other))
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
    } else if !(-150.0..150.0).contains(&d) {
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

/// The nearest vehicle per sector within `radius` (by gap); each winner's TTC from `ttc`.
pub fn sectors<'a>(
    ego: &Pose,
    others: impl Iterator<Item = (&'a str, &'a Pose)>,
    radius: f64,
    mut ttc: impl FnMut(&str, &Pose) -> f64,
) -> [Neighbour; N_SECTORS] {
    let mut out: [Neighbour; N_SECTORS] = std::array::from_fn(|i| Neighbour::empty(i, radius));
    let mut winners: [Option<&Pose>; N_SECTORS] = [None; N_SECTORS];
    for (id, p) in others {
        if !within_radius(ego, p, radius) {
            continue;
        }
        let n = relate_without_ttc(ego, id, p);
        let s = sector_of(n.bearing);
        if out[s].id.is_none() || n.dist < out[s].dist {
            out[s] = n;
            winners[s] = Some(p);
        }
    }
    for (n, p) in out.iter_mut().zip(winners) {
        if let (Some(p), Some(id)) = (p, n.id.as_deref()) {
            n.ttc = ttc(id, p);
        }
    }
    out
}

/// Is `other` within the sensing radius of `ego`, by box-to-box gap (as the sectors and the
/// step's minimum TTC count them)?
pub fn within_radius(ego: &Pose, other: &Pose, radius: f64) -> bool {
    // Cheap rejection before the box gap: centres farther apart than radius + both radii.
    (other.x - ego.x).hypot(other.y - ego.y) <= radius + ego.radius() + other.radius() && box_gap(ego, other) <= radius
}

/// Where the ego stands on its road, beyond eq (1): the inputs of the state's last three numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadPosition {
    /// Offset from the road's centre line over the body's room to the edge (+-1 = touching it).
    pub lateral: f64,
    /// Speed limit at the ego, m/s.
    pub speed_limit: f64,
    /// Distance to the end of the ego's lane (the next junction), m; 0 inside a junction.
    pub to_junction: f64,
}

/// The normalised state: eq (1)'s 26 numbers, then the ego's lateral position (clipped to
/// [-1, 1]), the speed limit / 20 m/s and the distance to the junction / `radius` (both clipped
/// to [0, 1]).
pub fn state_vector(
    neighbours: &[Neighbour; N_SECTORS],
    ego: &Pose,
    radius: f64,
    road: RoadPosition,
) -> [f32; OBS_DIM] {
    let mut s = [0f32; OBS_DIM];
    for (i, n) in neighbours.iter().enumerate() {
        s[4 * i] = (n.dist / radius).clamp(0.0, 1.0) as f32;
        s[4 * i + 1] = (wrap_angle(n.bearing) / PI) as f32;
        s[4 * i + 2] = (n.closing_speed / SPEED_SCALE).clamp(-1.0, 1.0) as f32;
        s[4 * i + 3] = (n.rel_heading / PI) as f32;
    }
    s[24] = (ego.speed / SPEED_SCALE).clamp(0.0, 1.0) as f32;
    s[25] = (wrap_angle(ego.heading) / PI) as f32;
    s[LATERAL] = road.lateral.clamp(-1.0, 1.0) as f32;
    s[SPEED_LIMIT] = (road.speed_limit / SPEED_SCALE).clamp(0.0, 1.0) as f32;
    s[TO_JUNCTION] = (road.to_junction / radius).clamp(0.0, 1.0) as f32;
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

    /// Scene B's junction as netconvert builds it: the ego goes north on x = 1.6 (S2C_0, then
    /// :C_8_0); an oncoming straight-through car crosses on the diagonal internal lane :C_1_1,
    /// from N2C_1 (x = -4.8) to C2S_1 (x = -1.6), pointing 21 degrees east of south.
    #[test]
    fn an_oncoming_car_on_a_diagonal_internal_lane_is_no_conflict_along_its_lane() {
        let ego = pose(1.6, -16.0, PI / 2.0, 10.0); // front at y = -14
        let ego_ahead = [(1.6, -14.0), (1.6, -7.2), (1.6, 7.2), (1.6, 150.0)];
        // The oncoming car's front at (-3.2, 0.0) on :C_1_1, heading along its third segment.
        let dir = (1.1f64, -2.88f64);
        let heading = dir.1.atan2(dir.0);
        let n = dir.0.hypot(dir.1);
        let (cx, cy) = (-3.2 - 2.0 * dir.0 / n, 0.0 - 2.0 * dir.1 / n); // length 4: centre 2 m behind
        let other = pose(cx, cy, heading, 10.0);
        let other_ahead = [(-3.2, 0.0), (-2.1, -2.88), (-1.6, -7.2), (-1.6, -150.0)];
        // Straight on, its heading carries it into the ego's lane: a false conflict.
        let straight = predicted_ttc(&ego, &other);
        assert!(straight < 2.0, "{straight}");
        // Along the lanes it passes 1.2 m away (centres 3.2 m apart, widths 2): no conflict.
        let predictor = TtcPredictor::new(Track::along(&ego, &ego_ahead));
        let along = predictor.ttc(&Track::along(&other, &other_ahead));
        assert!(along.is_infinite(), "{along}");
        // A car crossing from the west along y = -1.6 is a real conflict, the same either way.
        let crossing = pose(-12.0, -1.6, 0.0, 10.0);
        let crossing_ahead = [(-10.0, -1.6), (150.0, -1.6)];
        let t_along = predictor.ttc(&Track::along(&crossing, &crossing_ahead));
        let t_straight = predicted_ttc(&ego, &crossing);
        assert!(t_along.is_finite() && (t_along - t_straight).abs() < 0.01, "{t_along} {t_straight}");
    }

    #[test]
    fn a_track_along_a_bend_turns_the_box_and_keeps_the_lateral_offset() {
        // Front at (0.5, 0) heading east, 0.5 m left of a line that turns north at x = 10.
        let p = pose(-1.5, 0.5, 0.0, 10.0);
        let t = Track::along(&p, &[(0.0, 0.0), (10.0, 0.0), (10.0, 50.0)]);
        let b0 = t.box_at(0.0);
        assert_eq!(b0, OrientedBox::of(&p));
        // 2 s later the front has driven 20 m: past the bend, heading north, on x = 10 - 0.5.
        let b = t.box_at(2.0);
        assert!(b.axes[0].0.abs() < 1e-9 && (b.axes[0].1 - 1.0).abs() < 1e-9, "{b:?}");
        let front_x = 0.5 * (b.corners[0].0 + b.corners[3].0);
        assert!((front_x - 9.5).abs() < 1e-9, "{b:?}");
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
        let ns = sectors(&ego, others.iter().map(|(i, p)| (i.as_str(), p)), 50.0, |_, p| predicted_ttc(&ego, p));
        assert_eq!(ns[4].id.as_deref(), Some("a")); // rear
        assert!(ns[2].id.is_none()); // the car 80 m left is outside the radius
        let road = |lateral| RoadPosition { lateral, speed_limit: 13.89, to_junction: 20.0 };
        let s = state_vector(&ns, &ego, 50.0, road(-0.4));
        assert!((s[16] - 26.0 / 50.0).abs() < 1e-6); // rear gap 30 - 4
        assert!((s[18] - 0.1).abs() < 1e-6); // closing 2 m/s / 20
        assert_eq!(s[8], 1.0); // front-left empty: distance 1
        assert!((s[9] - 1.0 / 3.0).abs() < 1e-6); // its bearing: 60 deg / 180
        assert!((s[24] - 0.5).abs() < 1e-6);
        // The lateral position, as given; beyond the edge it is clipped.
        assert_eq!(s[26], -0.4);
        assert_eq!(state_vector(&ns, &ego, 50.0, road(3.0))[26], 1.0);
        // The limit over 20 m/s, the junction 20 m ahead over the 50 m radius; farther than the
        // radius reads 1, inside the junction 0.
        assert!((s[SPEED_LIMIT] - 13.89 / 20.0).abs() < 1e-6 && (s[TO_JUNCTION] - 0.4).abs() < 1e-6);
        let far = RoadPosition { to_junction: 120.0, ..road(0.0) };
        assert_eq!(state_vector(&ns, &ego, 50.0, far)[TO_JUNCTION], 1.0);
        assert!(s.iter().all(|v| (-1.0..=1.0).contains(v)));
    }
}
