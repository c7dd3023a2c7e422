//! The road network as read from a SUMO .net.xml: edges with their lanes (index, width,
//! length, shape), the connections' internal lanes, junction ids and the bounding box. Used for
//! route lengths (the reward's progress), the road's width (the off-road check) and, later, the
//! static road map of the traces.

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
    /// (from edge, to edge) -> internal lane the connection runs through.
    pub via: HashMap<(String, String), String>,
    pub junctions: Vec<String>,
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
                    net.edges.insert(id.clone(), Edge { id, internal, lanes });
                }
                "junction" => {
                    if node.attribute("type") != Some("internal") {
                        net.junctions.push(node.attribute("id").unwrap_or_default().to_string());
                    }
                }
                "connection" => {
                    if let (Some(f), Some(t), Some(via)) = (node.attribute("from"), node.attribute("to"), node.attribute("via")) {
                        net.via.entry((f.to_string(), t.to_string())).or_insert_with(|| via.to_string());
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

    fn lane(&self, lane: &str) -> Option<&Lane> {
        self.edge_of_lane(lane)?.lanes.iter().find(|l| l.id == lane)
    }

    /// Length of a route: its edges plus the internal lanes joining them.
    pub fn route_length(&self, route: &[String]) -> std::result::Result<f64, String> {
        let mut total = 0.0;
        for (i, e) in route.iter().enumerate() {
            total += self.edges.get(e).ok_or_else(|| format!("route edge '{e}' is not in the network"))?.length();
            if let Some(next) = route.get(i + 1) {
                if let Some(via) = self.via.get(&(e.clone(), next.clone())) {
                    total += self.lane(via).map(|l| l.length).unwrap_or(0.0);
                }
            }
        }
        Ok(total)
    }

    /// Diagonal of the bounding box: a radius that covers the whole network from anywhere in it.
    pub fn diameter(&self) -> f64 {
        let (x0, y0, x1, y1) = self.bounds;
        ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt()
    }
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
