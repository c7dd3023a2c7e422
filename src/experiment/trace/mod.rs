//! Rerun recordings of a run. The run's `trace.rrd` holds one recording per recorded episode,
//! named "A · combo-01 · r0 · ep 25 · collision", with the run's spec, scene, method, seed,
//! commit and resolved config as properties and a default blueprint (`layout`); its timelines
//! are `step` (within the episode), `sim_time` and `run_step` (steps of the run before it).
//! `brainsad sweep --live` also streams every episode of a run, as it ends, into one
//! recording per run in a viewer, on the `run_step` timeline (plus `episode`). What a step
//! logs is in `episode`.
//!
//! An episode is buffered while it runs and written at its end only if it is selected: the
//! first, every `every`-th, the last, and (up to `max_collisions`) every one ending in a
//! collision. That bounds a recording's size (docs/traces.md).

mod episode;
pub(crate) mod layout;

use std::path::Path;
use std::sync::Arc;

use re_sdk::blueprint::BlueprintActivation;
use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{LineStrips2D, SeriesLines};
use re_sdk_types::components::Color;
use serde::{Deserialize, Serialize};

use crate::agent::offline::LossTrace;
use crate::env::network::Network;
use crate::env::{Ending, Transition};
use crate::error::{Error, Result};

use episode::{log_episode, StepRecord, SERIES};
use layout::{SceneSink, Shared};

pub const TRACE_FILE: &str = "trace.rrd";
use crate::experiment::metrics::TTC_CAP;
/// The viewer's default address (`rerun` listens there).
pub const DEFAULT_LIVE_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Which episodes a run records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraceConfig {
    /// Record at all. Default true.
    pub enabled: bool,
    /// Every this many episodes (plus the first and the last). Default 25.
    pub every: u32,
    /// Also episodes ending in a collision, at most this many. Default 10.
    pub max_collisions: u32,
}

impl Default for TraceConfig {
    fn default() -> Self {
        TraceConfig { enabled: true, every: 25, max_collisions: 10 }
    }
}

/// Who the run is, for the recordings' names and properties.
#[derive(Debug, Clone, Default)]
pub struct RecordingMeta {
    /// "A · combo-01 · r0" (scene · method[-variant] · round).
    pub run_label: String,
    /// The viewer's application id, one per scene ("brainsad-A"): the viewer keeps one
    /// default blueprint per application, and the scene window differs between scenes.
    pub app: String,
    /// (key, value): spec, scene, method, variant, round, seed, commit, config (YAML).
    pub properties: Vec<(&'static str, String)>,
}

/// Where the recordings go: the run's file, a live viewer, or both.
#[derive(Debug, Clone, Default)]
pub struct TraceTargets {
    pub file: Option<std::path::PathBuf>,
    /// A viewer's gRPC address, e.g. `DEFAULT_LIVE_URL`.
    pub live: Option<String>,
}

/// The live recording, opened at the end of the run's first episode (so its scene window
/// includes the ego's path).
struct Live {
    uri: re_sdk::external::re_uri::ProxyUri,
    rec: Option<RecordingStream>,
}

/// Keeps the recordings out of the training loop: an `Observer` feeds it steps, losses and
/// episode endings.
pub struct TraceWriter {
    file: Option<Arc<re_sdk::sink::FileSink>>,
    live: Option<Live>,
    cfg: TraceConfig,
    meta: RecordingMeta,
    episodes: u32,
    collisions_recorded: u32,
    buffer: Vec<StepRecord>,
    cumulative: (f64, f64),
    run_step: u64,
    pending_loss: Option<LossTrace>,
    risk: (f64, f64),
    radius: f64,
    lanes: Vec<Vec<[f32; 2]>>,
    window: [f64; 4],
    pub recorded: Vec<u32>,
    /// Time spent streaming to the live viewer, on the training thread.
    pub live_time: std::time::Duration,
}

pub(crate) fn rr(e: impl std::error::Error + Send + Sync + 'static) -> Error {
    Error::trace(None, e)
}

/// A recording stream named `name` on `sink`, with the static road, the series' names and
/// colours, the properties, and the default blueprint opening on `timeline`.
fn open_recording(
    name: String,
    sink: SceneSink,
    lanes: &[Vec<[f32; 2]>],
    meta: &RecordingMeta,
    timeline: &str,
    make_active: bool,
) -> Result<RecordingStream> {
    let app = re_sdk::external::re_log_types::ApplicationId::new_or_unknown(meta.app.clone());
    let builder = re_sdk::RecordingStreamBuilder::new(app).recording_name(name);
    let (_, store_info, recording_info, batcher, hooks, _) = builder.into_args();
    let rec = RecordingStream::new(store_info, recording_info, batcher, hooks, Box::new(sink)).map_err(rr)?;
    layout::blueprint(timeline).send(&rec, BlueprintActivation { make_active, make_default: true }).map_err(rr)?;
    rec.log_static("scene/road", &LineStrips2D::new(lanes.to_vec()).with_colors([Color::from_rgb(150, 150, 150)]))
        .map_err(rr)?;
    for (path, name, [r, g, b]) in SERIES {
        rec.log_static(*path, &SeriesLines::new().with_names([*name]).with_colors([Color::from_rgb(*r, *g, *b)]))
            .map_err(rr)?;
    }
    let mut props = re_sdk_types::AnyValues::default();
    for (k, v) in &meta.properties {
        props = props
            .with_component::<re_sdk_types::components::Text>(*k, [re_sdk_types::components::Text::from(v.as_str())]);
    }
    rec.send_property("brainsad", &props).map_err(rr)?;
    Ok(rec)
}

impl TraceWriter {
    /// Opens the targets and keeps the road map of `net`. `risk` = (dist_r, TTC_r) of eq 12,
    /// `radius` the sensing radius.
    pub fn create(
        targets: &TraceTargets,
        cfg: TraceConfig,
        meta: RecordingMeta,
        episodes: u32,
        net: &Network,
        risk: (f64, f64),
        radius: f64,
    ) -> Result<Self> {
        let lanes: Vec<Vec<[f32; 2]>> = net
            .edges
            .values()
            .flat_map(|e| e.lanes.iter().map(|l| l.shape.iter().map(|(x, y)| layout::to_view(*x, *y)).collect()))
            .collect();
        let window = layout::focus_window(net);
        let file = match &targets.file {
            Some(p) => Some(Arc::new(re_sdk::sink::FileSink::new(p).map_err(|e| Error::trace(Some(p), e))?)),
            None => None,
        };
        let live = match &targets.live {
            Some(url) => {
                let re_sdk::external::re_uri::RedapUri::Proxy(uri) = url
                    .parse()
                    .map_err(|e| Error::Usage(format!("--live {url}: {e} (expected e.g. {DEFAULT_LIVE_URL})")))?
                else {
                    return Err(Error::Usage(format!(
                        "--live {url}: not a viewer's proxy address (expected e.g. {DEFAULT_LIVE_URL})"
                    )));
                };
                Some(Live { uri, rec: None })
            }
            None => None,
        };
        Ok(TraceWriter {
            file,
            live,
            cfg,
            meta,
            episodes,
            collisions_recorded: 0,
            buffer: Vec::new(),
            cumulative: (0.0, 0.0),
            run_step: 0,
            pending_loss: None,
            risk,
            radius,
            lanes,
            window,
            recorded: Vec::new(),
            live_time: Default::default(),
        })
    }

    pub fn step(&mut self, _episode: u32, step: u32, d: &crate::episode::Decision, t: &Transition) -> Result<()> {
        self.cumulative.0 += t.reward;
        self.cumulative.1 += t.cost;
        let ego = t.info.ego;
        let others = t
            .info
            .poses
            .iter()
            .filter(|(_, p)| (p.x - ego.x).hypot(p.y - ego.y) > 0.1 && (p.x - ego.x).hypot(p.y - ego.y) <= self.radius)
            .map(|(id, p)| {
                let risky = t.obs.neighbours.iter().any(|n| {
                    n.id.as_deref() == Some(id.as_str())
                        && n.dist < self.risk.0
                        && n.closing_speed > 0.0
                        && crate::agent::projection::ttc(n.dist, n.closing_speed) < self.risk.1
                });
                (*p, risky)
            })
            .collect();
        let record = StepRecord {
            step,
            run_step: self.run_step,
            time: t.info.time,
            trace: d.trace.clone(),
            signals: d.signals.clone(),
            action: d.action,
            reward: t.reward,
            cumulative: self.cumulative.0,
            cost: t.cost,
            cumulative_cost: self.cumulative.1,
            speed: ego.speed,
            speed_limit: t.info.speed_limit,
            min_ttc: t.info.min_ttc.min(TTC_CAP),
            ego,
            others,
            losses: self.pending_loss.take(),
            ending: t.ending,
        };
        self.run_step += 1;
        if self.file.is_some() || self.live.is_some() {
            self.buffer.push(record);
        }
        Ok(())
    }

    /// An offline update's losses, logged at the step that triggered it.
    pub fn loss(&mut self, loss: &LossTrace) -> Result<()> {
        if let Some(last) = self.buffer.last_mut() {
            last.losses = Some(loss.clone());
        } else {
            self.pending_loss = Some(loss.clone());
        }
        Ok(())
    }

    fn selected(&mut self, episode: u32, ending: Ending) -> bool {
        if !self.cfg.enabled {
            return false;
        }
        let regular = episode == 0
            || episode + 1 == self.episodes
            || (self.cfg.every > 0 && episode.is_multiple_of(self.cfg.every));
        if regular {
            return true;
        }
        if ending == Ending::Collision && self.collisions_recorded < self.cfg.max_collisions {
            self.collisions_recorded += 1;
            return true;
        }
        false
    }

    /// Streams the buffered episode to the live viewer, and writes it, if it is selected, as a
    /// recording of its own.
    pub fn end_episode(&mut self, episode: u32, ending: Ending) -> Result<()> {
        let steps = std::mem::take(&mut self.buffer);
        self.cumulative = (0.0, 0.0);
        let path: Vec<[f32; 2]> = steps.iter().map(|s| layout::to_view(s.ego.x, s.ego.y)).collect();
        if let Some(live) = self.live.as_mut() {
            let started = std::time::Instant::now();
            if live.rec.is_none() {
                let sink = SceneSink {
                    inner: Arc::new(re_sdk::sink::GrpcSink::new(live.uri.clone())),
                    window: layout::include(self.window, &path),
                };
                live.rec = Some(open_recording(
                    format!("{} · live", self.meta.run_label),
                    sink,
                    &self.lanes,
                    &self.meta,
                    "run_step",
                    true,
                )?);
            }
            if let Some(rec) = &live.rec {
                log_episode(rec, episode, &steps, true)?;
            }
            self.live_time += started.elapsed();
        }
        let Some(file) = self.file.clone() else { return Ok(()) };
        if !self.selected(episode, ending) {
            return Ok(());
        }
        self.recorded.push(episode);
        let name = layout::recording_name(&self.meta.run_label, episode, ending.as_str());
        let sink = SceneSink { inner: Arc::new(Shared(file)), window: layout::include(self.window, &path) };
        let rec = open_recording(name, sink, &self.lanes, &self.meta, "step", false)?;
        let switches = log_episode(&rec, episode, &steps, false)?;
        let facts = re_sdk_types::AnyValues::default()
            .with_component::<re_sdk_types::components::Text>(
                "episode",
                [re_sdk_types::components::Text::from(episode.to_string())],
            )
            .with_component::<re_sdk_types::components::Text>(
                "ending",
                [re_sdk_types::components::Text::from(ending.as_str())],
            )
            .with_component::<re_sdk_types::components::Text>(
                "steps",
                [re_sdk_types::components::Text::from(steps.len().to_string())],
            )
            .with_component::<re_sdk_types::components::Text>(
                "policy_switches",
                [re_sdk_types::components::Text::from(switches.to_string())],
            );
        rec.send_property("episode", &facts).map_err(rr)?;
        rec.flush_blocking().map_err(rr)
    }

    pub fn finish(self) -> Result<()> {
        if let Some(rec) = self.live.and_then(|l| l.rec) {
            // A viewer that went away must not hold the run up.
            let _ = rec.flush_with_timeout(std::time::Duration::from_secs(5));
        }
        if let Some(file) = self.file {
            file.flush_blocking(std::time::Duration::MAX).map_err(rr)?;
        }
        Ok(())
    }
}

/// One entity of a recording as read back: its rows and the timelines it is on.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EntitySummary {
    /// Rows on the timelines (static rows not counted).
    pub rows: usize,
    pub static_rows: usize,
    pub timelines: std::collections::BTreeSet<String>,
    pub is_static: bool,
}

/// One recording of a file as read back: its name, properties and entities.
#[derive(Debug, Clone, Default)]
pub struct RecordingSummary {
    pub name: String,
    /// "brainsad/spec", "episode/ending", ... -> value.
    pub properties: std::collections::BTreeMap<String, String>,
    pub entities: std::collections::BTreeMap<String, EntitySummary>,
}

/// The strings of a (list of) string array(s).
pub(crate) fn strings(a: &dyn re_sdk::external::arrow::array::Array) -> Vec<String> {
    use re_sdk::external::arrow::array::{ListArray, StringArray};
    if let Some(s) = a.as_any().downcast_ref::<StringArray>() {
        return s.iter().flatten().map(str::to_string).collect();
    }
    if let Some(l) = a.as_any().downcast_ref::<ListArray>() {
        return strings(l.values().as_ref());
    }
    Vec::new()
}

/// Reads a .rrd back with the rerun crates: its recordings in file order (blueprints left out).
pub fn recordings(path: &Path) -> Result<Vec<RecordingSummary>> {
    use re_sdk::external::re_log_encoding::DecoderApp;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut order: Vec<String> = Vec::new();
    let mut out: std::collections::HashMap<String, RecordingSummary> = Default::default();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        let msg = msg.map_err(|e| Error::trace(Some(path), e))?;
        let re_sdk::log::LogMsg::ArrowMsg(store, arrow) = msg else { continue };
        if !store.is_recording() {
            continue;
        }
        let key = format!("{store:?}");
        if !out.contains_key(&key) {
            order.push(key.clone());
        }
        let r = out.entry(key).or_default();
        let chunk = re_sdk::log::Chunk::from_arrow_msg(&arrow).map_err(|e| Error::trace(Some(path), e))?;
        let entity = chunk.entity_path().to_string();
        if let Some(group) = entity.strip_prefix("/__properties") {
            for d in chunk.component_descriptors() {
                let Some(values) = chunk.raw_component_array(d.component) else { continue };
                let value = strings(values.as_ref()).join(", ");
                let field = d.component.as_str().rsplit(':').next().unwrap_or_default().to_string();
                if group.is_empty() && field == "name" {
                    r.name = value;
                } else if !group.is_empty() {
                    r.properties.insert(format!("{}/{field}", group.trim_start_matches('/')), value);
                }
            }
            continue;
        }
        let e = r.entities.entry(entity).or_default();
        if chunk.is_static() {
            e.is_static = true;
            e.static_rows += chunk.num_rows();
        } else {
            e.rows += chunk.num_rows();
        }
        e.timelines.extend(chunk.timelines().keys().map(|k| k.to_string()));
    }
    Ok(order.into_iter().filter_map(|k| out.remove(&k)).collect())
}

/// The entity paths of a .rrd's blueprints (the layout sent with each recording), e.g.
/// `/viewport`, `/view/<id>/VisualBounds2D`.
pub fn blueprint_paths(path: &Path) -> Result<std::collections::BTreeSet<String>> {
    use re_sdk::external::re_log_encoding::DecoderApp;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut out = std::collections::BTreeSet::new();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        let msg = msg.map_err(|e| Error::trace(Some(path), e))?;
        if let re_sdk::log::LogMsg::ArrowMsg(store, arrow) = msg {
            if !store.is_recording() {
                let chunk = re_sdk::log::Chunk::from_arrow_msg(&arrow).map_err(|e| Error::trace(Some(path), e))?;
                out.insert(chunk.entity_path().to_string());
            }
        }
    }
    Ok(out)
}

/// Every recording's entities of a .rrd merged: entity path -> rows and timelines.
pub fn summarize(path: &Path) -> Result<std::collections::BTreeMap<String, EntitySummary>> {
    let mut out: std::collections::BTreeMap<String, EntitySummary> = Default::default();
    for r in recordings(path)? {
        for (k, s) in r.entities {
            let e = out.entry(k).or_default();
            e.rows += s.rows;
            e.static_rows += s.static_rows;
            e.is_static |= s.is_static;
            e.timelines.extend(s.timelines);
        }
    }
    Ok(out)
}
