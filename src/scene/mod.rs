//! Declarative scene definitions (YAML under experiments/scenes/): their schema, validation,
//! and compilation to SUMO plain XML (nodes, edges, routes with vTypes, flows, sudden vehicles
//! and the ego).
//!
//! Unknown keys are rejected; every validation error names the scene file and the key path.

pub mod prepare;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Junction types accepted by netconvert that SUMO checks for collisions. `unregulated` is
/// refused: SUMO never registers junction collisions there, even with the check on.
pub const JUNCTION_TYPES: &[&str] =
    &["priority", "right_before_left", "left_before_right", "allway_stop", "priority_stop", "zipper", "dead_end"];

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneDef {
    /// Short name (`A`, `B`, `C`, `stress`, ...).
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub nodes: Vec<NodeDef>,
    pub edges: Vec<EdgeDef>,
    pub vtypes: Vec<VTypeDef>,
    #[serde(default)]
    pub flows: Vec<FlowDef>,
    /// Vehicles that appear at a given time and speed, ignoring insertion checks and foes.
    #[serde(default)]
    pub sudden: Vec<SuddenDef>,
    pub ego: EgoDef,
    /// Episode step cap (0.1 s steps). Default 600.
    #[serde(default = "default_max_steps")]
    pub max_steps: u32,
    /// Radius (m) within which neighbours are sensed. Default 50.
    #[serde(default = "default_sensing_radius")]
    pub sensing_radius: f64,
}

fn default_max_steps() -> u32 {
    600
}
fn default_sensing_radius() -> f64 {
    50.0
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NodeDef {
    pub id: String,
    pub x: f64,
    pub y: f64,
    /// netconvert node type; default `priority` for junctions, `dead_end` is allowed for ends.
    #[serde(default = "default_node_type", rename = "type")]
    pub kind: String,
}
fn default_node_type() -> String {
    "priority".into()
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EdgeDef {
    pub id: String,
    pub from: String,
    pub to: String,
    #[serde(default = "one")]
    pub lanes: u32,
    /// Speed limit, m/s.
    pub speed: f64,
    #[serde(default = "one")]
    pub priority: u32,
    /// Lane width, m. Default 3.2 (four 0.8 m sublanes).
    #[serde(default = "default_lane_width")]
    pub lane_width: f64,
}
fn one() -> u32 {
    1
}
fn default_lane_width() -> f64 {
    3.2
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VTypeDef {
    pub id: String,
    /// m/s^2
    pub accel: f64,
    /// Comfortable (and, for the ego, maximum) braking, m/s^2, positive.
    pub decel: f64,
    #[serde(default = "default_length")]
    pub length: f64,
    #[serde(default = "default_width")]
    pub width: f64,
    pub max_speed: f64,
    /// Lateral speed limit of the sublane model, m/s.
    #[serde(default = "default_lat_speed")]
    pub max_speed_lat: f64,
    /// Driver imperfection (Krauss sigma).
    #[serde(default = "default_sigma")]
    pub sigma: f64,
    /// "r,g,b" in 0..255.
    #[serde(default = "default_color")]
    pub color: String,
    /// Drive through junctions ignoring foes (the sudden vehicles).
    #[serde(default)]
    pub ignore_foes: bool,
}
fn default_length() -> f64 {
    5.0
}
fn default_width() -> f64 {
    1.8
}
fn default_lat_speed() -> f64 {
    1.0
}
fn default_sigma() -> f64 {
    0.5
}
fn default_color() -> String {
    "255,255,0".into()
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FlowDef {
    pub id: String,
    pub route: Vec<String>,
    pub vtype: String,
    /// Departure probability per second.
    pub probability: f64,
    #[serde(default)]
    pub begin: f64,
    #[serde(default = "default_flow_end")]
    pub end: f64,
    /// Lane index to depart on, or "best".
    #[serde(default = "default_depart_lane")]
    pub depart_lane: String,
}
fn default_flow_end() -> f64 {
    3600.0
}
fn default_depart_lane() -> String {
    "best".into()
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SuddenDef {
    pub id: String,
    pub route: Vec<String>,
    pub vtype: String,
    /// Depart time, s (a vehicle of the route file). Exactly one of `depart` and
    /// `release_distance`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depart: Option<f64>,
    /// Released by the ego's approach instead (`env::release`): inserted when the ego's front
    /// comes within this straight-line distance (m) of the junction the vehicle's first edge
    /// ends at, on that edge where, holding `speed`, it reaches the junction `meet_delay` s after
    /// an ego keeping its own speed would.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub release_distance: Option<f64>,
    /// Seconds after the ego that a released vehicle reaches the junction (default 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub meet_delay: f64,
    /// Depart speed, m/s (a released vehicle holds it).
    pub speed: f64,
    /// Position along the first edge, m (with `depart` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depart_pos: Option<f64>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EgoDef {
    pub route: Vec<String>,
    pub vtype: String,
    pub depart: f64,
    #[serde(default)]
    pub depart_speed: f64,
    #[serde(default)]
    pub depart_pos: f64,
}

/// The scenes compiled into the binary (so `brainsad scene list` works from anywhere);
/// experiments/scenes/ holds the same files.
pub const BUILTIN: &[(&str, &str)] = &[
    ("A", include_str!("../../experiments/scenes/A.yaml")),
    ("B", include_str!("../../experiments/scenes/B.yaml")),
    ("C", include_str!("../../experiments/scenes/C.yaml")),
    ("stress", include_str!("../../experiments/scenes/stress.yaml")),
];

/// Parses and validates a scene; `file` names the source in errors.
pub fn parse(text: &str, file: &Path) -> Result<SceneDef> {
    let def: SceneDef = serde_yaml::from_str(text).map_err(|e| {
        let at = e.location().map(|l| format!("line {}, column {}: ", l.line(), l.column())).unwrap_or_default();
        Error::scene(file, format!("{at}{e}"))
    })?;
    def.validate(file)?;
    Ok(def)
}

/// A built-in scene by name (case-insensitive).
pub fn builtin(name: &str) -> Option<SceneDef> {
    BUILTIN.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)).map(|(n, text)| {
        parse(text, &PathBuf::from(format!("experiments/scenes/{n}.yaml"))).expect("built-in scenes are valid")
    })
}

impl SceneDef {
    fn edge(&self, id: &str) -> Option<&EdgeDef> {
        self.edges.iter().find(|e| e.id == id)
    }

    /// Checks every reference and range; errors name the key path.
    pub fn validate(&self, file: &Path) -> Result<()> {
        let err = |key: String, msg: String| Err(Error::scene(file, format!("{key}: {msg}")));
        let mut ids = std::collections::HashSet::new();
        for (i, n) in self.nodes.iter().enumerate() {
            if !ids.insert(n.id.as_str()) {
                return err(format!("nodes[{i}].id"), format!("duplicate node id '{}'", n.id));
            }
            if n.kind == "unregulated" {
                return err(
                    format!("nodes[{i}].type"),
                    "'unregulated' junctions never register collisions in SUMO; use 'priority' or 'right_before_left'"
                        .into(),
                );
            }
            if !JUNCTION_TYPES.contains(&n.kind.as_str()) {
                return err(
                    format!("nodes[{i}].type"),
                    format!("unknown junction type '{}'; one of {JUNCTION_TYPES:?}", n.kind),
                );
            }
        }
        for (i, e) in self.edges.iter().enumerate() {
            for (k, node) in [("from", &e.from), ("to", &e.to)] {
                if !self.nodes.iter().any(|n| &n.id == node) {
                    return err(format!("edges[{i}].{k}"), format!("no node '{node}' (edge '{}')", e.id));
                }
            }
            if e.lanes == 0 || e.speed <= 0.0 || e.lane_width < 2.0 {
                return err(
                    format!("edges[{i}]"),
                    format!("edge '{}' needs lanes >= 1, speed > 0 and lane_width >= 2", e.id),
                );
            }
        }
        for (i, t) in self.vtypes.iter().enumerate() {
            if t.accel <= 0.0 || t.decel <= 0.0 || t.max_speed <= 0.0 {
                return err(format!("vtypes[{i}]"), format!("vtype '{}' needs accel, decel and max_speed > 0", t.id));
            }
            parse_color(&t.color).map_err(|m| Error::scene(file, format!("vtypes[{i}].color: {m}")))?;
        }
        let check_route = |key: String, route: &[String]| -> Result<()> {
            if route.is_empty() {
                return err(key, "empty route".into());
            }
            for (j, w) in route.windows(2).enumerate() {
                let (a, b) = (self.edge(&w[0]), self.edge(&w[1]));
                match (a, b) {
                    (Some(a), Some(b)) if a.to == b.from => {}
                    (Some(_), Some(_)) => {
                        return err(
                            format!("{key}[{}]", j + 1),
                            format!("edge '{}' does not start where '{}' ends", w[1], w[0]),
                        )
                    }
                    _ => {}
                }
            }
            for (j, e) in route.iter().enumerate() {
                if self.edge(e).is_none() {
                    return err(format!("{key}[{j}]"), format!("no edge '{e}'"));
                }
            }
            Ok(())
        };
        let check_type = |key: String, t: &str| -> Result<()> {
            if self.vtypes.iter().any(|v| v.id == t) {
                Ok(())
            } else {
                err(key, format!("no vtype '{t}'"))
            }
        };
        for (i, f) in self.flows.iter().enumerate() {
            check_route(format!("flows[{i}].route"), &f.route)?;
            check_type(format!("flows[{i}].vtype"), &f.vtype)?;
            if !(f.probability > 0.0 && f.probability <= 1.0) {
                return err(format!("flows[{i}].probability"), format!("{} is not in (0, 1]", f.probability));
            }
        }
        for (i, s) in self.sudden.iter().enumerate() {
            check_route(format!("sudden[{i}].route"), &s.route)?;
            check_type(format!("sudden[{i}].vtype"), &s.vtype)?;
            match (s.depart, s.release_distance) {
                (Some(_), None) if s.meet_delay != 0.0 => {
                    return err(format!("sudden[{i}].meet_delay"), "only a vehicle with release_distance meets the ego: remove it or replace depart with release_distance".into())
                }
                (Some(_), None) => {}
                (None, Some(d)) if d > 0.0 && s.depart_pos.is_none() => {}
                (None, Some(_)) if s.depart_pos.is_some() => {
                    return err(format!("sudden[{i}].depart_pos"), "a released vehicle's position is computed from the ego's approach: remove depart_pos".into())
                }
                (None, Some(d)) => return err(format!("sudden[{i}].release_distance"), format!("{d} is not a positive distance in metres")),
                _ => {
                    return err(format!("sudden[{i}]"), format!("sudden vehicle '{}' needs exactly one of depart (s) and release_distance (m)", s.id))
                }
            }
            if s.speed <= 0.0 {
                return err(format!("sudden[{i}].speed"), format!("{} is not a positive speed in m/s", s.speed));
            }
        }
        check_route("ego.route".into(), &self.ego.route)?;
        check_type("ego.vtype".into(), &self.ego.vtype)?;
        if self.max_steps == 0 {
            return err("max_steps".into(), "must be at least 1".into());
        }
        if self.sensing_radius <= 0.0 {
            return err("sensing_radius".into(), "must be positive".into());
        }
        Ok(())
    }

    /// The ego's vType.
    pub fn ego_vtype(&self) -> &VTypeDef {
        self.vtypes.iter().find(|v| v.id == self.ego.vtype).expect("validated")
    }

    pub fn nodes_xml(&self) -> String {
        let mut s = String::from("<nodes>\n");
        for n in &self.nodes {
            let _ = writeln!(s, r#"  <node id="{}" x="{}" y="{}" type="{}"/>"#, n.id, n.x, n.y, n.kind);
        }
        s.push_str("</nodes>\n");
        s
    }

    pub fn edges_xml(&self) -> String {
        let mut s = String::from("<edges>\n");
        for e in &self.edges {
            let _ = writeln!(
                s,
                r#"  <edge id="{}" from="{}" to="{}" numLanes="{}" speed="{}" priority="{}" width="{}"/>"#,
                e.id, e.from, e.to, e.lanes, e.speed, e.priority, e.lane_width
            );
        }
        s.push_str("</edges>\n");
        s
    }

    /// Routes, vTypes, flows, sudden vehicles and the ego (id `ego`), sorted by departure.
    pub fn routes_xml(&self) -> String {
        let mut s = String::from("<routes>\n");
        for t in &self.vtypes {
            let ignore = if t.ignore_foes {
                r#" jmIgnoreFoeProb="1" jmIgnoreFoeSpeed="100" jmIgnoreJunctionFoeProb="1" impatience="1""#
            } else {
                ""
            };
            let _ = writeln!(
                s,
                r#"  <vType id="{}" accel="{}" decel="{}" emergencyDecel="{}" length="{}" width="{}" maxSpeed="{}" maxSpeedLat="{}" sigma="{}" color="{}" latAlignment="center"{ignore}/>"#,
                t.id,
                t.accel,
                t.decel,
                t.decel.max(9.0),
                t.length,
                t.width,
                t.max_speed,
                t.max_speed_lat,
                t.sigma,
                t.color
            );
        }
        let route = |s: &mut String, id: &str, edges: &[String]| {
            let _ = writeln!(s, r#"  <route id="r_{id}" edges="{}"/>"#, edges.join(" "));
        };
        for f in &self.flows {
            route(&mut s, &f.id, &f.route);
        }
        // Every sudden vehicle's route; a released one is inserted through TraCI on it.
        for v in &self.sudden {
            route(&mut s, &v.id, &v.route);
        }
        route(&mut s, "ego", &self.ego.route);
        for f in &self.flows {
            let _ = writeln!(
                s,
                r#"  <flow id="{}" type="{}" route="r_{}" begin="{}" end="{}" probability="{}" departSpeed="max" departLane="{}"/>"#,
                f.id, f.vtype, f.id, f.begin, f.end, f.probability, f.depart_lane
            );
        }
        let mut vehicles: Vec<(f64, String)> = self
            .sudden
            .iter()
            .filter_map(|v| {
                let depart = v.depart?;
                Some((
                    depart,
                    format!(
                        r#"  <vehicle id="{}" type="{}" route="r_{}" depart="{}" departSpeed="{}" departPos="{}" insertionChecks="none"/>"#,
                        v.id,
                        v.vtype,
                        v.id,
                        depart,
                        v.speed,
                        v.depart_pos.unwrap_or(0.0)
                    ),
                ))
            })
            .collect();
        vehicles.push((
            self.ego.depart,
            format!(
                r#"  <vehicle id="ego" type="{}" route="r_ego" depart="{}" departSpeed="{}" departPos="{}" departLane="best"/>"#,
                self.ego.vtype, self.ego.depart, self.ego.depart_speed, self.ego.depart_pos
            ),
        ));
        vehicles.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, v) in vehicles {
            s.push_str(&v);
            s.push('\n');
        }
        s.push_str("</routes>\n");
        s
    }
}

/// "r,g,b" or "r,g,b,a" (0..255) to RGBA.
pub fn parse_color(s: &str) -> std::result::Result<[u8; 4], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 && parts.len() != 4 {
        return Err(format!("'{s}' is not 'r,g,b' with 0..255 components"));
    }
    let mut c = [255u8; 4];
    for (i, p) in parts.iter().enumerate() {
        c[i] = p.parse().map_err(|_| format!("'{p}' in '{s}' is not a number in 0..255"))?;
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scene_parses_and_validates() {
        for (name, _) in BUILTIN {
            let s = builtin(name).unwrap();
            assert_eq!(&s.name, name);
        }
    }

    #[test]
    fn unknown_key_is_rejected_with_its_line() {
        let text = BUILTIN[0].1.replacen("max_steps:", "max_stepz:", 1);
        let e = parse(&text, Path::new("x.yaml")).unwrap_err().to_string();
        assert!(e.contains("x.yaml") && e.contains("max_stepz") && e.contains("line"), "{e}");
    }

    #[test]
    fn unregulated_junction_is_refused_with_the_fix() {
        let text = BUILTIN[0].1.replacen("type: priority", "type: unregulated", 1);
        let e = parse(&text, Path::new("x.yaml")).unwrap_err().to_string();
        assert!(e.contains("nodes[") && e.contains("right_before_left"), "{e}");
    }

    #[test]
    fn broken_route_names_the_key() {
        let mut s = builtin("A").unwrap();
        s.ego.route.push("nope".into());
        let e = s.validate(Path::new("a.yaml")).unwrap_err().to_string();
        assert!(e.contains("ego.route[") && e.contains("nope"), "{e}");
    }

    #[test]
    fn routes_are_sorted_by_departure() {
        let s = builtin("stress").unwrap();
        let xml = s.routes_xml();
        let pos = |id: &str| xml.find(&format!(r#"<vehicle id="{id}""#)).unwrap();
        assert!(pos("ego") < pos("sudden_j3") && pos("sudden_j3") < pos("sudden_j4"));
        assert!(xml.contains(r#"insertionChecks="none""#));
    }

    #[test]
    fn released_sudden_vehicles_have_a_route_but_no_vehicle_in_the_route_file() {
        let s = builtin("C").unwrap();
        let xml = s.routes_xml();
        for id in ["sudden_right", "sudden_left"] {
            assert!(xml.contains(&format!(r#"<route id="r_{id}""#)), "{xml}");
            assert!(!xml.contains(&format!(r#"<vehicle id="{id}""#)), "{xml}");
        }
        assert_eq!(s.sudden[1].release_distance, Some(45.0));
        assert_eq!(s.sudden[1].meet_delay, 1.0);
    }

    #[test]
    fn a_sudden_vehicle_needs_exactly_one_of_depart_and_release_distance() {
        let check = |edit: &dyn Fn(&mut SuddenDef)| {
            let mut s = builtin("B").unwrap();
            edit(&mut s.sudden[0]);
            s.validate(Path::new("b.yaml")).unwrap_err().to_string()
        };
        let e = check(&|v| v.depart = Some(39.0));
        assert!(e.contains("b.yaml") && e.contains("sudden[0]") && e.contains("exactly one of depart"), "{e}");
        let e = check(&|v| v.release_distance = None);
        assert!(e.contains("exactly one of depart"), "{e}");
        let e = check(&|v| v.depart_pos = Some(10.0));
        assert!(e.contains("sudden[0].depart_pos") && e.contains("remove depart_pos"), "{e}");
        let e = check(&|v| v.release_distance = Some(-5.0));
        assert!(e.contains("sudden[0].release_distance") && e.contains("-5"), "{e}");
        let e = check(&|v| {
            v.release_distance = None;
            v.depart = Some(39.0);
            v.meet_delay = 1.0;
        });
        assert!(e.contains("sudden[0].meet_delay"), "{e}");
        let e = check(&|v| v.speed = 0.0);
        assert!(e.contains("sudden[0].speed"), "{e}");
    }
}
