//! Sudden vehicles released by the ego's approach (a scene's `sudden[].release_distance`).
//!
//! A sudden vehicle of the route file departs on the clock, so it only tests an ego that drives
//! the speed profile the scene was timed for: on scenes B and C an ego at its top speed was
//! through the junction before the vehicle arrived, and a constant full-throttle driver passed
//! every episode (docs/learning.md). A released vehicle is inserted through TraCI when the ego's
//! front comes within `release_distance` (straight line) of the point where the vehicle's path
//! first meets the ego's (its *meeting point*: the first point of its path within
//! [`MEETING_GAP`] of the ego's route's centre line), on its first edge at the position from
//! which, holding its speed, its front reaches that point `meet_delay` seconds after the ego's
//! front would, the ego keeping its speed. An ego that keeps going meets it whatever speed it
//! drove; one that brakes or waits lets it pass.
//!
//! This module owns the pure part (the meeting point, when, where on its lane) and the
//! episode's bookkeeping; `SumoEnv` gives it the paths from the network and queues the
//! insertions in a step's message.

use crate::env::network::point_along;

/// Two centre lines this close (m) carry vehicles that touch: a car's width (1.8 m) plus a
/// margin, below the 3.2 m between adjacent lanes' centres.
pub const MEETING_GAP: f64 = 2.0;

/// The ego's speed is floored at this to compute its arrival time, m/s (a stopped ego would
/// never arrive: its vehicle goes to the start of its edge).
pub const MIN_EGO_SPEED: f64 = 1.0;

/// A position is kept this far before the lane's end, m (SUMO refuses a depart position at or
/// past a lane's length).
const LANE_END_MARGIN: f64 = 0.1;

/// Step along a path when looking for its meeting point, m.
const MEETING_STEP: f64 = 0.25;

/// One sudden vehicle released by the ego's approach, as the scene defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct Release {
    /// The vehicle's id.
    pub id: String,
    /// Its route's id in the scene's route file (`r_<id>`) and the route's edges.
    pub route: String,
    pub edges: Vec<String>,
    pub vtype: String,
    /// The lane its path is taken from (its first edge's lane 0; `departLane="best"` picks the
    /// lane, and every lane of an edge has its length).
    pub lane: String,
    /// Its speed, which it holds, m/s.
    pub speed: f64,
    /// The ego's distance from the meeting point that releases it, m.
    pub distance: f64,
    /// Seconds after the ego it reaches the meeting point.
    pub meet_delay: f64,
}

/// The distance from a point to a polyline, m.
fn distance_to_path(p: (f64, f64), path: &[(f64, f64)]) -> f64 {
    path.windows(2)
        .map(|w| {
            let (dx, dy) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 { (((p.0 - w[0].0) * dx + (p.1 - w[0].1) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            (p.0 - w[0].0 - t * dx).hypot(p.1 - w[0].1 - t * dy)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The first point along `path` (from its start, every 0.25 m) within `gap` of `other`: its arc
/// length along `path` and the point. None when the two never come that close.
pub fn meeting_point(path: &[(f64, f64)], other: &[(f64, f64)], gap: f64) -> Option<(f64, (f64, f64))> {
    let length: f64 = path.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum();
    let mut s = 0.0;
    while s <= length {
        let p = point_along(path, s);
        if distance_to_path(p, other) <= gap {
            return Some((s, p));
        }
        s += MEETING_STEP;
    }
    None
}

/// Where on its lane (m from the lane's start) a vehicle departs so that, at `speed`, its front
/// reaches its meeting point (`meeting_s` m along its path from the lane's start) `meet_delay`
/// s after an ego `ego_distance` m from that point at `ego_speed` would. Clamped to the lane.
pub fn depart_pos(
    ego_distance: f64,
    ego_speed: f64,
    speed: f64,
    meet_delay: f64,
    lane_length: f64,
    meeting_s: f64,
) -> f64 {
    let meet_in = ego_distance / ego_speed.max(MIN_EGO_SPEED) + meet_delay;
    (meeting_s - speed * meet_in).clamp(0.0, (lane_length - LANE_END_MARGIN).max(0.0))
}

/// A release with its lane's length and its meeting point on the ego's route.
#[derive(Debug, Clone)]
struct Planned {
    release: Release,
    lane_length: f64,
    meeting_s: f64,
    meeting: (f64, f64),
}

/// The scene's released vehicles, planned against the ego's route, and which of them are on
/// the road this episode.
#[derive(Debug, Clone, Default)]
pub struct Releases {
    planned: Vec<Planned>,
    released: Vec<bool>,
}

/// An insertion to queue: the vehicle and its depart position on its lane, m.
#[derive(Debug, Clone, PartialEq)]
pub struct Insertion<'a> {
    pub release: &'a Release,
    pub depart_pos: f64,
}

impl Releases {
    /// Plans each release: `path` gives a vehicle's lane length and the centre line of its
    /// route from its lane's start, `ego_path` is the ego's route's. A vehicle whose path the
    /// network lacks, or which never meets the ego's route, is an error naming it.
    pub fn plan(
        releases: &[Release],
        path: impl Fn(&Release) -> Option<(f64, Vec<(f64, f64)>)>,
        ego_path: &[(f64, f64)],
    ) -> std::result::Result<Self, String> {
        let mut planned = Vec::with_capacity(releases.len());
        for r in releases {
            let (lane_length, line) =
                path(r).ok_or_else(|| format!("sudden vehicle '{}': the network has no lane '{}'", r.id, r.lane))?;
            let (meeting_s, meeting) = meeting_point(&line, ego_path, MEETING_GAP).ok_or_else(|| {
                format!(
                    "sudden vehicle '{}' has release_distance but its route never comes within {MEETING_GAP} m of the ego's: give it a depart time instead",
                    r.id
                )
            })?;
            planned.push(Planned { release: r.clone(), lane_length, meeting_s, meeting });
        }
        Ok(Releases { released: vec![false; planned.len()], planned })
    }

    /// A new episode: nothing released.
    pub fn reset(&mut self) {
        self.released.iter_mut().for_each(|r| *r = false);
    }

    /// Each planned vehicle's meeting point.
    pub fn meeting_points(&self) -> impl Iterator<Item = (&str, (f64, f64))> {
        self.planned.iter().map(|p| (p.release.id.as_str(), p.meeting))
    }

    /// The vehicles the ego's front at (x, y), driving at `speed`, releases now (each once an
    /// episode).
    pub fn due(&mut self, x: f64, y: f64, speed: f64) -> Vec<Insertion<'_>> {
        let mut out = Vec::new();
        for (p, released) in self.planned.iter().zip(self.released.iter_mut()) {
            let d = (x - p.meeting.0).hypot(y - p.meeting.1);
            if !*released && d <= p.release.distance {
                *released = true;
                let r = &p.release;
                out.push(Insertion {
                    release: r,
                    depart_pos: depart_pos(d, speed, r.speed, r.meet_delay, p.lane_length, p.meeting_s),
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_meeting_point_is_where_the_paths_first_come_within_the_gap() {
        // A vehicle eastbound along y = -1.6 from x = -150, then north along x = 1.6 (a left turn
        // drawn as a corner); the ego northbound along x = 1.6. The first point within 2 m of
        // x = 1.6 is at x = -0.4: 149.6 m along the vehicle's path. (At 0.25 m steps: -0.5 is
        // 2.1 m away, -0.25 is 1.85 m: s = 149.75.)
        let vehicle = [(-150.0, -1.6), (1.6, -1.6), (1.6, 150.0)];
        let ego = [(1.6, -150.0), (1.6, 150.0)];
        let (s, p) = meeting_point(&vehicle, &ego, 2.0).unwrap();
        assert!((s - 149.75).abs() < 1e-9, "{s}");
        assert!((p.0 + 0.25).abs() < 1e-9 && (p.1 + 1.6).abs() < 1e-9, "{p:?}");
        // A parallel lane 3.2 m to the side never meets it.
        assert!(meeting_point(&[(4.8, -150.0), (4.8, 150.0)], &ego, 2.0).is_none());
    }

    #[test]
    fn the_vehicle_is_placed_to_meet_an_ego_keeping_its_speed() {
        // The ego 50 m from the meeting point at 12.5 m/s arrives in 4 s. A vehicle at 9 m/s
        // covers 36 m in 4 s; its meeting point is 150 m along its path: it departs at 114 m.
        assert!((depart_pos(50.0, 12.5, 9.0, 0.0, 136.4, 150.0) - 114.0).abs() < 1e-9);
        // Meeting 1 s later: 9 m further back, 105 m.
        assert!((depart_pos(50.0, 12.5, 9.0, 1.0, 136.4, 150.0) - 105.0).abs() < 1e-9);
        // A faster ego (25 m/s: 2 s) brings it 18 m closer: 150 - 18 = 132 m.
        assert!((depart_pos(50.0, 25.0, 9.0, 0.0, 136.4, 150.0) - 132.0).abs() < 1e-9);
    }

    #[test]
    fn the_position_stays_on_the_lane() {
        // A stopped ego (floored at 1 m/s: 50 s away) puts the vehicle at its lane's start.
        assert_eq!(depart_pos(50.0, 0.0, 9.0, 0.0, 136.4, 150.0), 0.0);
        // One that should already be past the lane's end departs just before it.
        assert!((depart_pos(1.0, 20.0, 9.0, 0.0, 136.4, 150.0) - 136.3).abs() < 1e-9);
    }

    #[test]
    fn each_vehicle_is_released_once_an_episode_within_its_distance() {
        let r = |id: &str, distance: f64| Release {
            id: id.into(),
            route: format!("r_{id}"),
            edges: vec!["W2C".into(), "C2N".into()],
            vtype: "sudden".into(),
            lane: "W2C_0".into(),
            speed: 9.0,
            distance,
            meet_delay: 0.0,
        };
        let vehicle = vec![(-150.0, -1.6), (1.6, -1.6), (1.6, 150.0)];
        let ego = [(1.6, -150.0), (1.6, 150.0)];
        let mut rel =
            Releases::plan(&[r("near", 40.0), r("far", 60.0)], |_| Some((136.4, vehicle.clone())), &ego).unwrap();
        // The meeting point is (-0.25, -1.6), 149.75 m along the path. The ego at (1.6, -71.6)
        // is 70.02 m from it: nothing; at (1.6, -51.6) (50.03 m) only "far".
        assert!(rel.due(1.6, -71.6, 10.0).is_empty());
        let now = rel.due(1.6, -51.6, 10.0);
        assert_eq!(now.len(), 1);
        assert_eq!(now[0].release.id, "far");
        // 5.003 s away at 9 m/s is 45.03 m: 149.75 - 45.03 = 104.72 m.
        let d = (1.85f64).hypot(50.0);
        assert!((now[0].depart_pos - (149.75 - 9.0 * d / 10.0)).abs() < 1e-9);
        assert!((now[0].depart_pos - 104.72).abs() < 0.01);
        // At 39 m "near" follows; "far" is not released twice.
        let ids: Vec<String> = rel.due(1.6, -40.6, 10.0).iter().map(|i| i.release.id.clone()).collect();
        assert_eq!(ids, ["near"]);
        assert!(rel.due(1.6, -10.0, 10.0).is_empty());
        // A new episode releases them again.
        rel.reset();
        assert_eq!(rel.due(1.6, -10.0, 10.0).len(), 2);
        // A lane the network lacks, or a route that never meets the ego's, is named.
        let e = Releases::plan(&[r("x", 1.0)], |_| None, &ego).unwrap_err();
        assert!(e.contains("'W2C_0'"), "{e}");
        let e = Releases::plan(&[r("x", 1.0)], |_| Some((100.0, vec![(4.8, -150.0), (4.8, 150.0)])), &ego).unwrap_err();
        assert!(e.contains("'x'") && e.contains("depart time"), "{e}");
    }
}
