//! Plane geometry of vehicles: poses in the math convention (x east, y north, heading in
//! radians counter-clockwise from east), oriented boxes, their overlap (our geometric
//! collision check, beside SUMO's), the gap between them (the relative distance of eq 1), and
//! polylines walked by arc length (the paths the predicted TTC moves vehicles along).

use std::f64::consts::PI;

/// A vehicle's centre, heading and size.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    /// Radians, 0 = east, counter-clockwise.
    pub heading: f64,
    pub length: f64,
    pub width: f64,
    pub speed: f64,
}

/// Wraps an angle into [-pi, pi).
pub fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// SUMO's angle (degrees, 0 = north, clockwise) to a math heading (radians, 0 = east, ccw).
pub fn heading_from_sumo(angle_deg: f64) -> f64 {
    wrap_angle((90.0 - angle_deg).to_radians())
}

impl Pose {
    /// From SUMO's front-bumper position and angle to the box centre.
    pub fn from_sumo(v: &traci::VehicleState) -> Self {
        let heading = heading_from_sumo(v.angle_deg);
        Pose {
            x: v.x - 0.5 * v.length * heading.cos(),
            y: v.y - 0.5 * v.length * heading.sin(),
            heading,
            length: v.length,
            width: v.width,
            speed: v.speed,
        }
    }

    pub fn velocity(&self) -> (f64, f64) {
        (self.speed * self.heading.cos(), self.speed * self.heading.sin())
    }

    /// Half the diagonal: no point of the box is farther from the centre.
    pub fn radius(&self) -> f64 {
        0.5 * self.length.hypot(self.width)
    }

    /// Corners, counter-clockwise from front-left.
    pub fn corners(&self) -> [(f64, f64); 4] {
        let (c, s) = (self.heading.cos(), self.heading.sin());
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        let at = |l: f64, w: f64| (self.x + l * c - w * s, self.y + l * s + w * c);
        [at(hl, hw), at(-hl, hw), at(-hl, -hw), at(hl, -hw)]
    }

    /// `other`'s position in this pose's frame: (ahead, left).
    pub fn to_local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.x, y - self.y);
        let (c, s) = (self.heading.cos(), self.heading.sin());
        (dx * c + dy * s, -dx * s + dy * c)
    }
}

/// A pose's box with its corners and its two edge directions computed once, so overlap
/// tests in a loop (the predicted TTC) do no trigonometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    pub corners: [(f64, f64); 4],
    /// Unit vectors along the length and the width.
    pub axes: [(f64, f64); 2],
}

impl OrientedBox {
    pub fn of(p: &Pose) -> Self {
        let (c, s) = (p.heading.cos(), p.heading.sin());
        OrientedBox { corners: p.corners(), axes: [(c, s), (-s, c)] }
    }
    /// The same box moved by (dx, dy).
    pub fn shifted(&self, dx: f64, dy: f64) -> Self {
        let mut b = *self;
        for c in &mut b.corners {
            c.0 += dx;
            c.1 += dy;
        }
        b
    }
    /// Separating-axis test.
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        for axis in self.axes.iter().chain(other.axes.iter()) {
            let (a0, a1) = project(&self.corners, *axis);
            let (b0, b1) = project(&other.corners, *axis);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
        true
    }
}

impl OrientedBox {
    /// The box of a vehicle whose front bumper's centre is at `front` and rear bumper's at
    /// `rear` (so its length is their distance), `width` wide. No trigonometry.
    pub fn from_ends(front: (f64, f64), rear: (f64, f64), width: f64, fallback_heading: f64) -> Self {
        let (dx, dy) = (front.0 - rear.0, front.1 - rear.1);
        let len = dx.hypot(dy);
        let (c, s) = if len > 1e-9 { (dx / len, dy / len) } else { (fallback_heading.cos(), fallback_heading.sin()) };
        let hw = 0.5 * width;
        let (nx, ny) = (-s * hw, c * hw);
        OrientedBox {
            corners: [
                (front.0 + nx, front.1 + ny),
                (rear.0 + nx, rear.1 + ny),
                (rear.0 - nx, rear.1 - ny),
                (front.0 - nx, front.1 - ny),
            ],
            axes: [(c, s), (-s, c)],
        }
    }
}

/// A polyline with its cumulative arc lengths, walked by arc length; beyond either end it goes
/// on straight along its first or last segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    pts: Vec<(f64, f64)>,
    cum: Vec<f64>,
}

impl Polyline {
    /// From points; consecutive duplicates are dropped. Needs two distinct points.
    pub fn new(points: impl IntoIterator<Item = (f64, f64)>) -> Option<Self> {
        let mut pts: Vec<(f64, f64)> = Vec::new();
        let mut cum = Vec::new();
        for p in points {
            match pts.last() {
                None => cum.push(0.0),
                Some(&q) => {
                    let d = (p.0 - q.0).hypot(p.1 - q.1);
                    if d < 1e-6 {
                        continue;
                    }
                    cum.push(cum.last().unwrap() + d);
                }
            }
            pts.push(p);
        }
        (pts.len() >= 2).then_some(Polyline { pts, cum })
    }
    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap()
    }
    pub fn points(&self) -> &[(f64, f64)] {
        &self.pts
    }
    /// The point at arc length `s`.
    pub fn at(&self, s: f64) -> (f64, f64) {
        // The segment holding s: i such that cum[i] <= s < cum[i + 1], clamped to the ends.
        let i = self.cum.partition_point(|&c| c <= s).saturating_sub(1).min(self.pts.len() - 2);
        let (a, b) = (self.pts[i], self.pts[i + 1]);
        let f = (s - self.cum[i]) / (self.cum[i + 1] - self.cum[i]);
        (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
    }
}

fn project(corners: &[(f64, f64); 4], axis: (f64, f64)) -> (f64, f64) {
    let mut lo = f64::MAX;
    let mut hi = f64::MIN;
    for &(x, y) in corners {
        let p = x * axis.0 + y * axis.1;
        lo = lo.min(p);
        hi = hi.max(p);
    }
    (lo, hi)
}

/// Do two oriented boxes overlap (separating-axis test)?
pub fn boxes_overlap(a: &Pose, b: &Pose) -> bool {
    OrientedBox::of(a).overlaps(&OrientedBox::of(b))
}

fn point_segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (qx, qy) = (a.0 + t * dx, a.1 + t * dy);
    ((p.0 - qx).powi(2) + (p.1 - qy).powi(2)).sqrt()
}

/// The shortest distance between two oriented boxes; 0 when they overlap.
pub fn box_gap(a: &Pose, b: &Pose) -> f64 {
    let (ba, bb) = (OrientedBox::of(a), OrientedBox::of(b));
    if ba.overlaps(&bb) {
        return 0.0;
    }
    let (ca, cb) = (ba.corners, bb.corners);
    let mut best = f64::MAX;
    for (from, to) in [(&ca, &cb), (&cb, &ca)] {
        for &p in from.iter() {
            for i in 0..4 {
                best = best.min(point_segment_distance(p, to[i], to[(i + 1) % 4]));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(x: f64, y: f64, heading: f64) -> Pose {
        Pose { x, y, heading, length: 4.0, width: 2.0, speed: 0.0 }
    }

    #[test]
    fn sumo_angles_convert() {
        assert!((heading_from_sumo(0.0) - PI / 2.0).abs() < 1e-12); // north
        assert!(heading_from_sumo(90.0).abs() < 1e-12); // east
        assert!((heading_from_sumo(180.0) + PI / 2.0).abs() < 1e-12); // south
        assert!((wrap_angle(3.0 * PI) + PI).abs() < 1e-12);
    }

    #[test]
    fn front_bumper_to_centre() {
        // Heading north (SUMO 0 deg), front bumper at (0, 10), length 5: centre at (0, 7.5).
        let v = traci::VehicleState {
            id: "v".into(),
            x: 0.0,
            y: 10.0,
            angle_deg: 0.0,
            speed: 1.0,
            length: 5.0,
            width: 2.0,
        };
        let p = Pose::from_sumo(&v);
        assert!(p.x.abs() < 1e-12 && (p.y - 7.5).abs() < 1e-12);
    }

    #[test]
    fn gap_between_aligned_boxes_is_bumper_to_bumper() {
        // Centres 10 m apart along x, each 4 m long: 10 - 2 - 2 = 6.
        assert!((box_gap(&car(0.0, 0.0, 0.0), &car(10.0, 0.0, 0.0)) - 6.0).abs() < 1e-12);
        // Side by side, centres 3 m apart laterally, widths 2: gap 1.
        assert!((box_gap(&car(0.0, 0.0, 0.0), &car(0.0, 3.0, 0.0)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rotated_overlap_and_separation() {
        // A car crossing another's nose at right angles, 2.5 m ahead: the crossing car's
        // half-width 1 reaches x = 1.5 < 2 (nose): overlap.
        assert!(boxes_overlap(&car(0.0, 0.0, 0.0), &car(2.5, 0.0, PI / 2.0)));
        // At 3.5 m ahead its near side is at 2.5: gap 0.5 to the nose at 2.
        let g = box_gap(&car(0.0, 0.0, 0.0), &car(3.5, 0.0, PI / 2.0));
        assert!((g - 0.5).abs() < 1e-12, "{g}");
    }

    #[test]
    fn polylines_walk_by_arc_length_and_extrapolate() {
        let p = Polyline::new([(0.0, 0.0), (10.0, 0.0), (10.0, 0.0), (10.0, 5.0)]).unwrap();
        assert_eq!(p.points().len(), 3);
        assert!((p.length() - 15.0).abs() < 1e-12);
        assert_eq!(p.at(4.0), (4.0, 0.0));
        assert_eq!(p.at(12.0), (10.0, 2.0));
        assert_eq!(p.at(20.0), (10.0, 10.0)); // on along the last segment
        assert_eq!(p.at(-2.0), (-2.0, 0.0)); // back along the first
        assert!(Polyline::new([(1.0, 1.0), (1.0, 1.0)]).is_none());
    }

    #[test]
    fn a_box_from_its_ends_is_the_box_of_its_pose() {
        let p = Pose { x: 1.0, y: 2.0, heading: 0.7, length: 4.0, width: 2.0, speed: 0.0 };
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let b = OrientedBox::from_ends((1.0 + 2.0 * c, 2.0 + 2.0 * s), (1.0 - 2.0 * c, 2.0 - 2.0 * s), 2.0, 0.0);
        let a = OrientedBox::of(&p);
        for (x, y) in a.corners.iter().zip(b.corners.iter()) {
            assert!((x.0 - y.0).abs() < 1e-12 && (x.1 - y.1).abs() < 1e-12, "{a:?} {b:?}");
        }
    }

    #[test]
    fn local_frame() {
        let ego = car(1.0, 1.0, PI / 2.0); // facing north
        let (ahead, left) = ego.to_local(1.0, 5.0);
        assert!((ahead - 4.0).abs() < 1e-12 && left.abs() < 1e-12);
        let (ahead, left) = ego.to_local(-2.0, 1.0); // west = left when facing north
        assert!(ahead.abs() < 1e-12 && (left - 3.0).abs() < 1e-12);
    }
}
