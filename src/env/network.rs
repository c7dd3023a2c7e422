//! The road network as read from a SUMO .net.xml: edges with their lanes (index, width,
//! length, shape), the connections between lanes with the chains of internal (junction) lanes
//! they run through, junctions with their types, and the bounding box. Used for route lengths
//! (the reward's progress), route connectivity checks, the lanes a vehicle drives next (the
//! predicted TTC's paths), the road's width (the off-road check) and the traces' road map.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Error, Result};

#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    pub id: String,
    pub index: u32,
    pub width: f64,
    pub length: f64,
    pub shape: Vec<(f64, f64)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    pub id: String,
    /// Internal (junction) edges have ids starting with ':'.
    pub internal: bool,
    pub lanes: Vec<Lane>,
    /// Junctions it leaves and enters (empty for internal edges).
    pub from: String,
    pub to: String,
}

/// One `<connection>`: from a lane to a lane of the next edge, through an internal lane
/// (`via`) when it crosses a junction. Internal lanes have connections of their own (to the
/// next internal lane of a chain, or to the lane the chain ends on).
#[derive(Debug, Clone, PartialEq)]
pub struct Connection {
    pub from: String,
    pub from_lane: u32,
    pub to: String,
    pub to_lane: u32,
    pub via: Option<String>,
}

impl Connection {
    /// The lane the connection leaves (`<edge>_<index>`).
    pub fn source_lane_id(&self) -> String {
        format!("{}_{}", self.from, self.from_lane)
    }
    /// The lane it enters.
    pub fn target_lane_id(&self) -> String {
        format!("{}_{}", self.to, self.to_lane)
    }
}

impl Lane {
    /// Length of the drawn shape, m (SUMO's `length` may differ from it).
    pub fn shape_length(&self) -> f64 {
        self.shape.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum()
    }
}

impl Edge {
    /// Total width of the road (all lanes side by side).
    pub fn width(&self) -> f64 {
        self.lanes.iter().map(|l| l.width).sum()
    }
    pub fn length(&self) -> f64 {
        self.lanes.first().map(|l| l.length).unwrap_or(0.0)
    }
}

#[derive(Debug, Clone, Default)]
pub struct Network {
    pub edges: HashMap<String, Edge>,
    /// Every connection, in file order.
    pub connections: Vec<Connection>,
    /// From-lane id -> indices into `connections` leaving it.
    leaving: HashMap<String, Vec<usize>>,
    /// Non-internal junction ids.
    pub junctions: Vec<String>,
    /// Junctions of type `unregulated`, where SUMO never registers collisions.
    pub unregulated: Vec<String>,
    /// (min x, min y, max x, max y)
    pub bounds: (f64, f64, f64, f64),
}

fn parse_shape(s: &str) -> Vec<(f64, f64)> {
    s.split_whitespace()
        .filter_map(|p| {
            let mut it = p.split(',');
            Some((it.next()?.parse().ok()?, it.next()?.parse().ok()?))
        })
        .collect()
}

impl Network {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text).map_err(|m| Error::scene(path, m))
    }

    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let doc = roxmltree::Document::parse(text).map_err(|e| format!("not a SUMO network: {e}"))?;
        let mut net = Network::default();
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for node in doc.root_element().children().filter(|n| n.is_element()) {
            match node.tag_name().name() {
                "edge" => {
                    let id = node.attribute("id").unwrap_or_default().to_string();
                    let internal = node.attribute("function") == Some("internal") || id.starts_with(':');
                    let mut lanes = Vec::new();
                    for l in node.children().filter(|n| n.has_tag_name("lane")) {
                        let shape = parse_shape(l.attribute("shape").unwrap_or_default());
                        for &(x, y) in &shape {
                            x0 = x0.min(x);
                            y0 = y0.min(y);
                            x1 = x1.max(x);
                            y1 = y1.max(y);
                        }
                        lanes.push(Lane {
                            id: l.attribute("id").unwrap_or_default().to_string(),
                            index: l.attribute("index").and_then(|v| v.parse().ok()).unwrap_or(0),
                            width: l.attribute("width").and_then(|v| v.parse().ok()).unwrap_or(3.2),
                            length: l.attribute("length").and_then(|v| v.parse().ok()).unwrap_or(0.0),
                            shape,
                        });
                    }
                    lanes.sort_by_key(|l| l.index);
                    let from = node.attribute("from").unwrap_or_default().to_string();
                    let to = node.attribute("to").unwrap_or_default().to_string();
                    net.edges.insert(id.clone(), Edge { id, internal, lanes, from, to });
                }
                "junction" => {
                    let id = node.attribute("id").unwrap_or_default().to_string();
                    match node.attribute("type") {
                        Some("internal") => {}
                        Some("unregulated") => {
                            net.unregulated.push(id.clone());
                            net.junctions.push(id);
                        }
                        _ => net.junctions.push(id),
                    }
                }
                "connection" => {
                    let lane = |k: &str| node.attribute(k).and_then(|v| v.parse().ok()).unwrap_or(0);
                    if let (Some(f), Some(t)) = (node.attribute("from"), node.attribute("to")) {
                        let c = Connection {
                            from: f.to_string(),
                            from_lane: lane("fromLane"),
                            to: t.to_string(),
                            to_lane: lane("toLane"),
                            via: node.attribute("via").map(str::to_string),
                        };
                        net.leaving.entry(c.source_lane_id()).or_default().push(net.connections.len());
                        net.connections.push(c);
                    }
                }
                _ => {}
            }
        }
        if net.edges.is_empty() {
            return Err("the network has no edges".into());
        }
        net.bounds = (x0, y0, x1, y1);
        Ok(net)
    }

    /// The edge a lane id belongs to (`edge_index`, internal lanes `:J_k_i`).
    pub fn edge_of_lane(&self, lane: &str) -> Option<&Edge> {
        let (edge, _) = lane.rsplit_once('_')?;
        self.edges.get(edge)
    }

    pub fn lane(&self, lane: &str) -> Option<&Lane> {
        self.edge_of_lane(lane)?.lanes.iter().find(|l| l.id == lane)
    }

    /// The connections leaving a lane, in file order.
    pub fn leaving(&self, lane: &str) -> impl Iterator<Item = &Connection> {
        self.leaving.get(lane).into_iter().flatten().map(|&i| &self.connections[i])
    }

    /// The first connection (in file order) from edge `from` to edge `to`.
    fn connection_between(&self, from: &str, to: &str) -> Option<&Connection> {
        self.connections.iter().find(|c| c.from == from && c.to == to)
    }

    /// The whole chain of internal lanes a connection runs through: its `via` lane, then each
    /// internal lane's own connection's `via`, and so on (a left turn that waits inside the
    /// junction runs through two, e.g. `:C_8_0` then `:C_13_0`).
    pub fn internal_chain(&self, c: &Connection) -> Vec<&Lane> {
        let mut chain = Vec::new();
        let mut via = c.via.clone();
        while let Some(v) = via {
            let Some(lane) = self.lane(&v) else { break };
            if chain.len() > 16 || chain.iter().any(|l: &&Lane| l.id == v) {
                break; // a malformed network: never loop
            }
            chain.push(lane);
            via =
                self.leaving(&v).find(|n| n.to == c.to).or_else(|| self.leaving(&v).next()).and_then(|n| n.via.clone());
        }
        chain
    }

    /// Length of a route: its edges plus every internal lane joining them.
    pub fn route_length(&self, route: &[String]) -> std::result::Result<f64, String> {
        let mut total = 0.0;
        for (i, e) in route.iter().enumerate() {
            total += self.edges.get(e).ok_or_else(|| format!("route edge '{e}' is not in the network"))?.length();
            if let Some(next) = route.get(i + 1) {
                if let Some(c) = self.connection_between(e, next) {
                    total += self.internal_chain(c).iter().map(|l| l.length).sum::<f64>();
                }
            }
        }
        Ok(total)
    }

    /// Checks that every edge of `route` exists and each leads to the next; the error names
    /// the edges that do not connect and where the first one does lead.
    pub fn check_route(&self, route: &[String]) -> std::result::Result<(), String> {
        if route.is_empty() {
            return Err("the route is empty".into());
        }
        for e in route {
            if !self.edges.contains_key(e) || e.starts_with(':') {
                let mut known: Vec<&str> = self.edges.values().filter(|x| !x.internal).map(|x| x.id.as_str()).collect();
                known.sort_by_key(|k| (crate::env::network::edit_distance(k, e), *k));
                known.truncate(6);
                return Err(format!("edge '{e}' is not in the network (nearest ids: {})", known.join(", ")));
            }
        }
        for w in route.windows(2) {
            if self.connection_between(&w[0], &w[1]).is_none() {
                let mut leads: Vec<&str> =
                    self.connections.iter().filter(|c| c.from == w[0]).map(|c| c.to.as_str()).collect();
                leads.dedup();
                let leads = if leads.is_empty() { "nowhere".to_string() } else { leads.join(", ") };
                return Err(format!(
                    "edges '{}' and '{}' do not connect: the network has no connection from '{}' to '{}' ('{}' leads to: {leads})",
                    w[0], w[1], w[0], w[1], w[0]
                ));
            }
        }
        Ok(())
    }

    /// The lane a vehicle on `lane` drives onto next. On an internal lane that is fixed by the
    /// network; on a normal lane it is the connection towards the next edge of `route` (the
    /// edges still ahead after the current one; advanced when the path enters one of them),
    /// or, when the route is unknown, the lane's only connection. None where the known path
    /// ends.
    pub fn next_lane<'a>(&'a self, lane: &str, route: &mut Option<&[String]>) -> Option<&'a Lane> {
        let edge = self.edge_of_lane(lane)?;
        let conn = if edge.internal {
            self.leaving(lane).next()?
        } else {
            match route {
                Some(r) => {
                    let next = r.first()?;
                    self.leaving(lane).find(|c| &c.to == next).or_else(|| self.connection_between(&edge.id, next))?
                }
                None => {
                    let mut it = self.leaving(lane);
                    let first = it.next()?;
                    if it.next().is_some() {
                        return None;
                    }
                    first
                }
            }
        };
        if let Some(v) = &conn.via {
            return self.lane(v);
        }
        let to = self.lane(&conn.target_lane_id())?;
        if let Some(r) = route {
            if r.first() == Some(&conn.to) {
                *r = &r[1..];
            }
        }
        Some(to)
    }

    /// The part of `route` still ahead of a vehicle on `lane`, as [`Network::next_lane`] takes
    /// it: the edges after the lane's own edge, or, on an internal lane, from the edge its
    /// connection leads to. None when the lane's edge is not on the route.
    pub fn route_ahead<'r>(&self, lane: &str, route: &'r [String]) -> Option<&'r [String]> {
        let edge = self.edge_of_lane(lane)?;
        if edge.internal {
            let to = &self.leaving(lane).next()?.to;
            let i = route.iter().position(|e| e == to)?;
            Some(&route[i..])
        } else {
            let i = route.iter().position(|e| *e == edge.id)?;
            Some(&route[i + 1..])
        }
    }

    /// The centre line ahead of a vehicle whose front is `lane_pos` (SUMO's lane position) along
    /// `lane`: the rest of that lane, then the lanes it drives next ([`Network::next_lane`]),
    /// until `min_length` metres are covered or the known path ends. Starts at the point of
    /// the lane at `lane_pos`. Empty when the lane is unknown.
    pub fn path_ahead(
        &self,
        lane: &str,
        lane_pos: f64,
        mut route: Option<&[String]>,
        min_length: f64,
    ) -> Vec<(f64, f64)> {
        let Some(first) = self.lane(lane) else { return Vec::new() };
        let geo = first.shape_length();
        let s0 = if first.length > 0.0 { (lane_pos * geo / first.length).clamp(0.0, geo) } else { 0.0 };
        let mut pts = vec![point_along(&first.shape, s0)];
        let mut covered = 0.0;
        let mut walked = 0.0;
        for w in first.shape.windows(2) {
            let seg = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
            if walked + seg > s0 + 1e-9 {
                covered += (walked + seg - s0).min(seg);
                pts.push(w[1]);
            }
            walked += seg;
        }
        let mut current = first;
        let mut hops = 0;
        while covered < min_length && hops < 12 {
            let Some(next) = self.next_lane(&current.id, &mut route) else { break };
            for &p in next.shape.iter() {
                let last = *pts.last().unwrap();
                let d = (p.0 - last.0).hypot(p.1 - last.1);
                if d > 1e-6 {
                    covered += d;
                    pts.push(p);
                }
            }
            current = next;
            hops += 1;
        }
        pts
    }

    /// Diagonal of the bounding box: a radius that covers the whole network from anywhere in it.
    pub fn diameter(&self) -> f64 {
        let (x0, y0, x1, y1) = self.bounds;
        ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt()
    }
}

/// The point at arc length `s` along a polyline (clamped to its ends).
pub(crate) fn point_along(shape: &[(f64, f64)], s: f64) -> (f64, f64) {
    let mut left = s.max(0.0);
    for w in shape.windows(2) {
        let seg = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
        if left <= seg && seg > 0.0 {
            let f = left / seg;
            return (w[0].0 + f * (w[1].0 - w[0].0), w[0].1 + f * (w[1].1 - w[0].1));
        }
        left -= seg;
    }
    shape.last().copied().unwrap_or_default()
}

/// Levenshtein distance, for "did you mean" lists of ids.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = if ca == *cb { prev } else { 1 + prev.min(cur).min(row[j]) };
            prev = cur;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    const NET: &str = r#"<net version="1.20">
  <edge id=":C_0" function="internal"><lane id=":C_0_0" index="0" speed="13" length="10.5" width="3.2" shape="0,-5 0,5"/></edge>
  <edge id="S2C" from="S" to="C"><lane id="S2C_0" index="0" speed="13" length="95.0" width="3.2" shape="0,-100 0,-5"/></edge>
  <edge id="C2N" from="C" to="N">
    <lane id="C2N_1" index="1" speed="13" length="95.0" width="3.0" shape="3,5 3,100"/>
    <lane id="C2N_0" index="0" speed="13" length="95.0" width="3.2" shape="0,5 0,100"/>
  </edge>
  <junction id="C" type="priority" x="0" y="0"/>
  <junction id=":C_0_0" type="internal" x="0" y="0"/>
  <connection from="S2C" to="C2N" fromLane="0" toLane="0" via=":C_0_0"/>
</net>"#;

    #[test]
    fn route_length_adds_internal_lanes() {
        let net = Network::parse(NET).unwrap();
        // 95 + 10.5 (via :C_0_0) + 95
        let len = net.route_length(&["S2C".into(), "C2N".into()]).unwrap();
        assert!((len - 200.5).abs() < 1e-9, "{len}");
    }

    /// Scene A's left turn as netconvert writes it: the connection runs through `:C_8_0`
    /// (3.71 m, up to the waiting point inside the junction), whose own connection runs
    /// through `:C_13_0` (13.14 m), whose connection ends on C2W_0.
    const LEFT_TURN: &str = r#"<net version="1.20">
  <edge id=":C_8" function="internal"><lane id=":C_8_0" index="0" speed="8.67" length="3.71" width="3.20" shape="1.60,-7.20 0.89,-3.56"/></edge>
  <edge id=":C_13" function="internal"><lane id=":C_13_0" index="0" speed="8.67" length="13.14" width="3.20" shape="0.89,-3.56 0.85,-3.35 -1.40,-0.60 -5.15,1.05 -10.40,1.60"/></edge>
  <edge id="S2C" from="S" to="C" priority="3"><lane id="S2C_0" index="0" speed="13.89" length="142.80" width="3.20" shape="1.60,-150.00 1.60,-7.20"/></edge>
  <edge id="C2W" from="C" to="W" priority="3"><lane id="C2W_0" index="0" speed="13.89" length="139.60" width="3.20" shape="-10.40,1.60 -150.00,1.60"/></edge>
  <edge id="C2N" from="C" to="N"><lane id="C2N_0" index="0" speed="13.89" length="142.80" width="3.20" shape="-1.60,7.20 -1.60,150.00"/></edge>
  <junction id="C" type="priority" x="0" y="0"/>
  <junction id="W" type="unregulated" x="-150" y="0"/>
  <connection from="S2C" to="C2W" fromLane="0" toLane="0" via=":C_8_0" dir="l" state="m"/>
  <connection from=":C_8" to="C2W" fromLane="0" toLane="0" via=":C_13_0" dir="l" state="m"/>
  <connection from=":C_13" to="C2W" fromLane="0" toLane="0" dir="l" state="M"/>
</net>"#;

    #[test]
    fn route_length_follows_the_whole_chain_of_internal_lanes() {
        let net = Network::parse(LEFT_TURN).unwrap();
        let c = net.connection_between("S2C", "C2W").unwrap();
        let chain: Vec<&str> = net.internal_chain(c).iter().map(|l| l.id.as_str()).collect();
        assert_eq!(chain, [":C_8_0", ":C_13_0"]);
        // 142.80 + 3.71 + 13.14 + 139.60 (the first via lane alone gave 286.11)
        let len = net.route_length(&["S2C".into(), "C2W".into()]).unwrap();
        assert!((len - 299.25).abs() < 1e-9, "{len}");
    }

    #[test]
    fn the_path_ahead_runs_through_the_junction_along_the_route() {
        let net = Network::parse(LEFT_TURN).unwrap();
        let route = ["C2W".to_string()];
        // 2.8 m before the end of S2C, 20 m of path: through both internal lanes onto C2W.
        let p = net.path_ahead("S2C_0", 140.0, Some(&route), 20.0);
        assert!((p[0].0 - 1.6).abs() < 1e-9 && (p[0].1 + 10.0).abs() < 1e-9, "{p:?}");
        assert!(p.contains(&(0.89, -3.56)) && p.contains(&(-10.40, 1.60)), "{p:?}");
        assert_eq!(*p.last().unwrap(), (-150.0, 1.6));
        // An internal lane's successor needs no route.
        let mut none = None;
        assert_eq!(net.next_lane(":C_8_0", &mut none).unwrap().id, ":C_13_0");
        assert_eq!(net.next_lane(":C_13_0", &mut none).unwrap().id, "C2W_0");
    }

    #[test]
    fn unconnected_routes_name_the_edges() {
        let net = Network::parse(LEFT_TURN).unwrap();
        assert!(net.check_route(&["S2C".into(), "C2W".into()]).is_ok());
        let e = net.check_route(&["S2C".into(), "C2N".into()]).unwrap_err();
        assert!(e.contains("'S2C' and 'C2N' do not connect") && e.contains("leads to: C2W"), "{e}");
        let e = net.check_route(&["S2X".into()]).unwrap_err();
        assert!(e.contains("'S2X' is not in the network") && e.contains("S2C"), "{e}");
        assert_eq!(net.unregulated, ["W"]);
    }

    #[test]
    fn lanes_sorted_and_widths_summed() {
        let net = Network::parse(NET).unwrap();
        let e = &net.edges["C2N"];
        assert_eq!(e.lanes[0].id, "C2N_0");
        assert!((e.width() - 6.2).abs() < 1e-9);
        assert_eq!(net.edge_of_lane(":C_0_0").unwrap().id, ":C_0");
        assert_eq!(net.junctions, vec!["C".to_string()]);
        assert_eq!(net.bounds, (0.0, -100.0, 3.0, 100.0));
    }
}
