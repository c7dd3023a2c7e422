//! How a recording looks in the viewer: the recording's name, the scene's focus window (the
//! junctions with a margin, in the viewer's frame where y is SUMO's y negated so north stays up
//! and nothing is mirrored), the default blueprint (scene and events beside the signal, action,
//! speed, reward / cost and weight panels), and the sink that adds the scene view's bounds to
//! that blueprint (the blueprint API of rerun 0.36.3 sets 2D bounds for graph views only).

use std::sync::Arc;
use std::time::Duration;

use re_sdk::blueprint::components::{PanelState, PlayState};
use re_sdk::blueprint::{
    BarChartView, Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView, TextLogView,
    TimePanel, TimeSeriesView, Vertical,
};
use re_sdk::log::LogMsg;
use re_sdk::sink::{LogSink, SinkFlushError};

use crate::env::network::Network;

/// The scene view's display name; the sink finds the view by it.
pub const SCENE_VIEW: &str = "Scene (m, north up): ego red, neighbours blue, risk neighbours orange";
/// Margin around the junctions in the scene view, m.
const FOCUS_MARGIN: f64 = 30.0;
/// Margin around the ego's path in the scene view, m.
const PATH_MARGIN: f64 = 10.0;

/// A SUMO point in the viewer's 2D frame (y down): y negated, so SUMO's north is up.
pub fn to_view(x: f64, y: f64) -> [f32; 2] {
    [x as f32, -y as f32]
}

/// The scene view's window in the viewer's frame, [x_min, x_max, y_min, y_max]: the bounding
/// box of the junctions' internal lanes plus `FOCUS_MARGIN` on every side, or the whole
/// network when it has no junction lanes. A crossing at the origin whose internal lanes span
/// x, y in [-6, 6] gives [-36, 36, -36, 36].
pub fn focus_window(net: &Network) -> [f64; 4] {
    let pts: Vec<(f64, f64)> = net
        .edges
        .values()
        .filter(|e| e.internal)
        .flat_map(|e| e.lanes.iter().flat_map(|l| l.shape.iter().copied()))
        .collect();
    let (x0, y0, x1, y1) = if pts.is_empty() {
        net.bounds
    } else {
        pts.iter()
            .fold((f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY), |(a, b, c, d), &(x, y)| {
                (a.min(x), b.min(y), c.max(x), d.max(y))
            })
    };
    let m = FOCUS_MARGIN;
    // SUMO's y range [y0, y1] is [-y1, -y0] in the viewer's frame.
    [x0 - m, x1 + m, -y1 - m, -y0 + m]
}

/// `window` grown to hold `points` (viewer frame) with `PATH_MARGIN` around them: the
/// junctions' window [-36, 36, -36, 36] and an ego from (0, 150) to (0, 120) give
/// [-36, 36, -36, 160].
pub fn include(window: [f64; 4], points: &[[f32; 2]]) -> [f64; 4] {
    points.iter().fold(window, |[a, b, c, d], p| {
        let (x, y) = (p[0] as f64, p[1] as f64);
        [a.min(x - PATH_MARGIN), b.max(x + PATH_MARGIN), c.min(y - PATH_MARGIN), d.max(y + PATH_MARGIN)]
    })
}

/// "A · combo-01 · r0 · ep 25 · collision".
pub fn recording_name(run_label: &str, episode: u32, ending: &str) -> String {
    format!("{run_label} · ep {episode} · {ending}")
}

fn series(name: &str, contents: &[&str]) -> ContainerLike {
    TimeSeriesView::new(name).with_contents(contents.iter().map(|p| p.to_string())).into()
}

/// The default layout. `timeline` is the one the time panel opens on (`step` in a file's
/// per-episode recordings, `run_step` in a live run's recording); it follows the latest data,
/// so a file opens on its episode's last step (the whole path, the ending's markers) and a
/// live recording keeps up with the run. The side panels start collapsed.
pub fn blueprint(timeline: &str) -> Blueprint {
    let scene = Vertical::new([
        Spatial2DView::new(SCENE_VIEW).with_origin("/scene").into(),
        TextLogView::new("Events (policy switches, collisions, the ending)").with_contents(["/events/**"]).into(),
    ])
    .with_row_shares([3.0, 1.0]);
    let signals = Vertical::new([
        series(
            "Fear, g_PFC (0.5 = switch threshold), policy (1 long-term, 0 short-term)",
            &["/signals/fear", "/signals/gate", "/signals/gate_threshold", "/signals/policy"],
        ),
        series("NE and 5-HT (eq 4)", &["/signals/ne", "/signals/serotonin"]),
        series(
            "Steer (-1 left .. 1 right): executed, risk, safe",
            &["/actions/executed/steer", "/actions/risk/steer", "/actions/safe/steer"],
        ),
        series(
            "Acceleration (-1 brake .. 1 full): executed, risk, safe",
            &["/actions/executed/accel", "/actions/risk/accel", "/actions/safe/accel"],
        ),
    ]);
    let outcome = Vertical::new([
        series("Speed and limit (m/s), min TTC (s, capped at 10)", &["/ego/**"]),
        series("Reward and cost per step", &["/reward/step", "/cost/step"]),
        series("Reward and cost, cumulative", &["/reward/cumulative", "/cost/cumulative"]),
        BarChartView::new("Candidate weights (long-term posterior, eq 10)")
            .with_contents(["/actions/candidate_weights"])
            .into(),
    ]);
    Blueprint::new(Horizontal::new([scene.into(), signals.into(), outcome.into()]).with_column_shares([0.4, 0.3, 0.3]))
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_timeline(timeline)
                .with_play_state(PlayState::Following)
                .with_state(PanelState::Collapsed),
        )
}

/// Forwards to a shared sink (the run's one file, or a viewer) and adds the scene view's
/// `VisualBounds2D` to every blueprint sent through it.
pub struct SceneSink {
    pub inner: Arc<dyn LogSink>,
    pub window: [f64; 4],
}

impl SceneSink {
    /// For the blueprint message of the view named `SCENE_VIEW` (entity `view/<id>`), the
    /// message setting that view's `VisualBounds2D` to the window.
    fn bounds_msg(&self, msg: &LogMsg) -> Option<LogMsg> {
        use re_sdk::blueprint::components::VisualBounds2D as Bounds;
        let LogMsg::ArrowMsg(store, arrow) = msg else { return None };
        if store.is_recording() {
            return None;
        }
        let chunk = re_sdk::log::Chunk::from_arrow_msg(arrow).ok()?;
        let view = chunk.entity_path().to_string();
        let parts: Vec<&str> = view.trim_start_matches('/').split('/').collect();
        let named = parts.len() == 2
            && parts[0] == "view"
            && chunk.component_descriptors().any(|d| {
                chunk
                    .raw_component_array(d.component)
                    .is_some_and(|a| super::strings(a.as_ref()).iter().any(|s| s == SCENE_VIEW))
            });
        if !named {
            return None;
        }
        let [x0, x1, y0, y1] = self.window;
        let bounds =
            re_sdk_types::blueprint::archetypes::VisualBounds2D::new(Bounds(re_sdk_types::datatypes::Range2D {
                x_range: [x0, x1].into(),
                y_range: [y0, y1].into(),
            }));
        let time = re_sdk::TimePoint::default().with(re_sdk::Timeline::new_sequence("blueprint"), 0);
        let chunk = re_sdk::log::Chunk::builder(format!("{view}/VisualBounds2D"))
            .with_archetype(re_sdk::log::RowId::new(), time, &bounds)
            .build()
            .ok()?;
        Some(LogMsg::ArrowMsg(store.clone(), chunk.to_arrow_msg().ok()?))
    }
}

impl LogSink for SceneSink {
    fn send(&self, msg: LogMsg) {
        let bounds = self.bounds_msg(&msg);
        self.inner.send(msg);
        if let Some(b) = bounds {
            self.inner.send(b);
        }
    }
    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        self.inner.flush_blocking(timeout)
    }
}

/// Shares one sink between several recording streams (one per recorded episode).
pub struct Shared<S: LogSink>(pub Arc<S>);

impl<S: LogSink> LogSink for Shared<S> {
    fn send(&self, msg: LogMsg) {
        self.0.send(msg);
    }
    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        self.0.flush_blocking(timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::network::{Edge, Lane};

    #[test]
    fn the_window_is_the_junction_lanes_plus_the_margin_with_y_negated() {
        let mut net = Network::default();
        net.bounds = (-300.0, -300.0, 300.0, 300.0);
        // Whole network only while there are no junction lanes.
        assert_eq!(focus_window(&net), [-330.0, 330.0, -330.0, 330.0]);
        let lane = |shape: Vec<(f64, f64)>| Lane { id: "l".into(), index: 0, width: 3.2, length: 10.0, shape };
        net.edges.insert(
            ":C_0".into(),
            Edge {
                id: ":C_0".into(),
                internal: true,
                lanes: vec![lane(vec![(-6.0, 2.0), (4.0, 10.0)])],
                from: String::new(),
                to: String::new(),
            },
        );
        net.edges.insert(
            "in".into(),
            Edge {
                id: "in".into(),
                internal: false,
                lanes: vec![lane(vec![(0.0, -300.0), (0.0, -10.0)])],
                from: String::new(),
                to: String::new(),
            },
        );
        // x in [-6, 4] -> [-36, 34]; SUMO y in [2, 10] is [-10, -2] in the viewer -> [-40, 28].
        assert_eq!(focus_window(&net), [-36.0, 34.0, -40.0, 28.0]);
        assert_eq!(to_view(3.0, 7.5), [3.0, -7.5]);
        // An ego approaching from SUMO's south, y = -150 .. -120, is at viewer y 120 .. 150.
        let w = [-36.0, 36.0, -36.0, 36.0];
        assert_eq!(include(w, &[to_view(0.0, -150.0), to_view(0.0, -120.0)]), [-36.0, 36.0, -36.0, 160.0]);
        assert_eq!(include(w, &[]), w);
    }

    #[test]
    fn names_read_scene_method_round_episode_ending() {
        assert_eq!(recording_name("A · combo-01 · r0", 25, "collision"), "A · combo-01 · r0 · ep 25 · collision");
    }
}
