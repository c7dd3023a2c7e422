//! Rerun recordings of a run (`trace.rrd`): the timelines `episode`, `step` and `sim_time`;
//! the fear / NE / 5-HT / gate / policy / lambda / eta / reward / cost / speed / TTC scalars; the
//! risk, safe and executed actions and the candidates' weights; the losses of every offline
//! update; and a top-down scene (the road network, static; the ego and its neighbours as
//! oriented boxes, ego red, risk neighbours orange; the ego's path; events as text).
//!
//! An episode is buffered while it runs and written at its end only if it is selected: the
//! first, every `every`-th, the last, and (up to `max_collisions`) every one ending in a
//! collision. That bounds a recording's size (docs/traces.md).

use std::path::Path;

use rerun::{BarChart, Color, LineStrips2D, RecordingStream, Scalars, SeriesLines, TextLog};
use serde::{Deserialize, Serialize};

use crate::agent::StepTrace;
use crate::agent_offline::LossTrace;
use crate::env::{Ending, Transition};
use crate::error::{Error, Result};
use crate::geometry::Pose;
use crate::network::Network;

pub const TRACE_FILE: &str = "trace.rrd";
/// TTC values are capped here in the trace, s.
const TTC_CAP: f64 = 10.0;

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

/// One buffered step.
struct StepRecord {
    step: u32,
    time: f64,
    trace: Option<StepTrace>,
    action: [f32; 2],
    reward: f64,
    cumulative: f64,
    cost: f64,
    speed: f64,
    speed_limit: f64,
    min_ttc: f64,
    ego: Pose,
    /// Neighbours within the sensing radius, with a risk flag.
    others: Vec<(Pose, bool)>,
    losses: Option<LossTrace>,
    ending: Option<Ending>,
}

pub struct TraceWriter {
    rec: RecordingStream,
    cfg: TraceConfig,
    episodes: u32,
    collisions_recorded: u32,
    buffer: Vec<StepRecord>,
    cumulative: f64,
    pending_loss: Option<LossTrace>,
    risk: (f64, f64),
    radius: f64,
    pub recorded: Vec<u32>,
}

fn box_strip(p: &Pose) -> Vec<[f32; 2]> {
    let c = p.corners();
    let mut v: Vec<[f32; 2]> = c.iter().map(|(x, y)| [*x as f32, *y as f32]).collect();
    v.push(v[0]);
    v
}

fn rr(e: impl std::fmt::Display) -> Error {
    Error::Model(format!("rerun: {e}"))
}

impl TraceWriter {
    /// Opens `path` and logs the static road map from `net`. `risk` = (dist_r, TTC_r) of eq 12,
    /// `radius` the sensing radius.
    pub fn create(path: &Path, cfg: TraceConfig, episodes: u32, net: &Network, risk: (f64, f64), radius: f64) -> Result<Self> {
        let rec = rerun::RecordingStreamBuilder::new("brainsad").save(path).map_err(rr)?;
        let lanes: Vec<Vec<[f32; 2]>> = net
            .edges
            .values()
            .flat_map(|e| e.lanes.iter().map(|l| l.shape.iter().map(|(x, y)| [*x as f32, *y as f32]).collect()))
            .collect();
        rec.log_static("scene/road", &LineStrips2D::new(lanes).with_colors([Color::from_rgb(150, 150, 150)])).map_err(rr)?;
        for (path, name) in [
            ("signals/fear", "Fear"),
            ("signals/ne", "NE"),
            ("signals/serotonin", "5-HT"),
            ("signals/gate", "g_PFC"),
            ("signals/policy", "long-term (1) / short-term (0)"),
        ] {
            rec.log_static(path, &SeriesLines::new().with_names([name])).map_err(rr)?;
        }
        Ok(TraceWriter {
            rec,
            cfg,
            episodes,
            collisions_recorded: 0,
            buffer: Vec::new(),
            cumulative: 0.0,
            pending_loss: None,
            risk,
            radius,
            recorded: Vec::new(),
        })
    }

    pub fn step(&mut self, step: u32, action: [f32; 2], t: &Transition, trace: Option<&StepTrace>) {
        self.cumulative += t.reward;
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
                        && crate::projection::ttc(n.dist, n.closing_speed) < self.risk.1
                });
                (*p, risky)
            })
            .collect();
        self.buffer.push(StepRecord {
            step,
            time: t.info.time,
            trace: trace.cloned(),
            action,
            reward: t.reward,
            cumulative: self.cumulative,
            cost: t.cost,
            speed: ego.speed,
            speed_limit: t.info.speed_limit,
            min_ttc: t.info.min_ttc.min(TTC_CAP),
            ego,
            others,
            losses: self.pending_loss.take(),
            ending: t.ending,
        });
    }

    /// An offline update's losses, logged at the step that triggered it.
    pub fn loss(&mut self, loss: &LossTrace) {
        if let Some(last) = self.buffer.last_mut() {
            last.losses = Some(loss.clone());
        } else {
            self.pending_loss = Some(loss.clone());
        }
    }

    fn selected(&mut self, episode: u32, ending: Ending) -> bool {
        if !self.cfg.enabled {
            return false;
        }
        let regular = episode == 0 || episode + 1 == self.episodes || (self.cfg.every > 0 && episode % self.cfg.every == 0);
        if regular {
            return true;
        }
        if ending == Ending::Collision && self.collisions_recorded < self.cfg.max_collisions {
            self.collisions_recorded += 1;
            return true;
        }
        false
    }

    /// Writes the buffered episode if it is selected.
    pub fn end_episode(&mut self, episode: u32, ending: Ending) -> Result<()> {
        let steps = std::mem::take(&mut self.buffer);
        self.cumulative = 0.0;
        if !self.selected(episode, ending) {
            return Ok(());
        }
        self.recorded.push(episode);
        let rec = &self.rec;
        let mut path: Vec<[f32; 2]> = Vec::with_capacity(steps.len());
        let mut last_long: Option<bool> = None;
        for s in &steps {
            rec.set_time_sequence("episode", episode as i64);
            rec.set_time_sequence("step", s.step as i64);
            rec.set_duration_secs("sim_time", s.time);
            let scalar = |p: &str, v: f64| rec.log(p, &Scalars::single(v)).map_err(rr);
            scalar("reward/step", s.reward)?;
            scalar("reward/cumulative", s.cumulative)?;
            scalar("cost/step", s.cost)?;
            scalar("ego/speed", s.speed)?;
            scalar("ego/speed_limit", s.speed_limit)?;
            scalar("ego/min_ttc", s.min_ttc)?;
            scalar("actions/executed/steer", s.action[0] as f64)?;
            scalar("actions/executed/accel", s.action[1] as f64)?;
            if let Some(t) = &s.trace {
                scalar("signals/fear", t.fear)?;
                scalar("signals/ne", t.ne)?;
                scalar("signals/serotonin", t.serotonin)?;
                scalar("signals/gate", t.gate)?;
                scalar("signals/policy", t.long as u8 as f64)?;
                scalar("signals/lambda", t.lambda)?;
                scalar("signals/eta", t.eta)?;
                if let (Some(r), Some(a)) = (t.risk_action, t.safe_action) {
                    scalar("actions/risk/steer", r[0] as f64)?;
                    scalar("actions/risk/accel", r[1] as f64)?;
                    scalar("actions/safe/steer", a[0] as f64)?;
                    scalar("actions/safe/accel", a[1] as f64)?;
                }
                if !t.weights.is_empty() {
                    rec.log("actions/candidate_weights", &BarChart::new(t.weights.clone())).map_err(rr)?;
                    scalar("actions/weight_entropy", t.weight_entropy)?;
                }
                if last_long.is_some_and(|l| l != t.long) {
                    let to = if t.long { "long-term" } else { "short-term" };
                    rec.log("events", &TextLog::new(format!("policy switch to {to} (Fear {:.3}, g {:.3})", t.fear, t.gate))).map_err(rr)?;
                }
                last_long = Some(t.long);
            }
            if let Some(l) = &s.losses {
                for (p, v) in [
                    ("losses/model_nll", l.model_nll),
                    ("losses/model_bce", l.model_bce),
                    ("losses/gate", l.gate),
                    ("losses/reward_critic", l.reward_critic),
                    ("losses/cost_critic", l.cost_critic),
                    ("losses/short_critic", l.short_critic),
                    ("losses/short_actor", l.short_actor),
                ] {
                    if v.is_finite() {
                        scalar(p, v)?;
                    }
                }
            }
            path.push([s.ego.x as f32, s.ego.y as f32]);
            let mut strips = vec![box_strip(&s.ego)];
            let mut colors = vec![Color::from_rgb(220, 30, 30)];
            for (p, risky) in &s.others {
                strips.push(box_strip(p));
                colors.push(if *risky { Color::from_rgb(255, 150, 0) } else { Color::from_rgb(60, 120, 220) });
            }
            rec.log("scene/vehicles", &LineStrips2D::new(strips).with_colors(colors)).map_err(rr)?;
            // The path so far, every 10th step and at the end (each log holds the whole path).
            if s.step % 10 == 0 || s.ending.is_some() {
                rec.log("scene/ego_path", &LineStrips2D::new([path.clone()]).with_colors([Color::from_rgb(220, 30, 30)])).map_err(rr)?;
            }
            if let Some(e) = s.ending {
                rec.log("events", &TextLog::new(format!("episode {episode}: {}", e.as_str()))).map_err(rr)?;
            }
        }
        Ok(())
    }

    pub fn finish(self) -> Result<()> {
        self.rec.flush_blocking().map_err(rr)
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

/// Reads a .rrd back with the rerun crates: entity path -> rows and timelines.
pub fn summarize(path: &Path) -> Result<std::collections::BTreeMap<String, EntitySummary>> {
    use rerun::external::re_log_encoding::DecoderApp;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut out: std::collections::BTreeMap<String, EntitySummary> = Default::default();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        let msg = msg.map_err(|e| Error::Model(format!("{}: {e}", path.display())))?;
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = msg {
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).map_err(|e| Error::Model(format!("{}: {e}", path.display())))?;
            let e = out.entry(chunk.entity_path().to_string()).or_default();
            if chunk.is_static() {
                e.is_static = true;
                e.static_rows += chunk.num_rows();
            } else {
                e.rows += chunk.num_rows();
            }
            e.timelines.extend(chunk.timelines().keys().map(|k| k.to_string()));
        }
    }
    Ok(out)
}
