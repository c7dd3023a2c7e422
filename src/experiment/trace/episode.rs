//! One step of a recording, and how an episode of them is logged: the scalars as columns
//! (each series named, with its unit in the panel title), the actions under distinct names, the candidates' weights, the
//! losses, the scene (ego and neighbours as oriented boxes, the path, markers where the policy
//! switched and where the ego collided) and the events (policy switches, the collision, the
//! ending, and a note when the episode never switched policy).

use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{BarChart, LineStrips2D, Points2D, Scalars, TextLog};
use re_sdk_types::components::Color;

use crate::agent::offline::LossTrace;
use crate::agent::{PolicyStep, StepTrace};
use crate::env::geometry::Pose;
use crate::env::Ending;
use crate::error::Result;

use super::layout::to_view;
use super::rr;

/// One buffered step.
pub struct StepRecord {
    /// Step within the episode (1 = the first after the ego's departure).
    pub step: u32,
    /// Steps of the run before this one, over all episodes (the live recording's timeline).
    pub run_step: u64,
    pub time: f64,
    pub trace: Option<StepTrace>,
    /// The policy's own named signals (`Decision::signals`), logged as `signals/<name>`.
    pub signals: Vec<(&'static str, f64)>,
    pub action: [f32; 2],
    pub reward: f64,
    pub cumulative: f64,
    pub cost: f64,
    pub cumulative_cost: f64,
    pub speed: f64,
    pub speed_limit: f64,
    pub min_ttc: f64,
    pub ego: Pose,
    /// Neighbours within the sensing radius, with a risk flag.
    pub others: Vec<(Pose, bool)>,
    pub losses: Option<LossTrace>,
    pub ending: Option<Ending>,
}

/// Every series: entity path, legend name, colour.
pub const SERIES: &[(&str, &str, [u8; 3])] = &[
    ("signals/fear", "Fear", [200, 40, 40]),
    ("signals/gate", "g_PFC", [40, 90, 200]),
    ("signals/gate_threshold", "g_PFC = 0.5 (switch)", [140, 140, 140]),
    ("signals/policy", "policy (1 long-term)", [40, 160, 80]),
    ("signals/ne", "NE", [220, 120, 0]),
    ("signals/serotonin", "5-HT", [130, 60, 180]),
    ("signals/lambda", "lambda", [100, 100, 100]),
    ("signals/eta", "eta", [60, 60, 60]),
    ("actions/executed/steer", "executed steer", [235, 235, 235]),
    ("actions/risk/steer", "risk steer (before projection)", [230, 120, 0]),
    ("actions/safe/steer", "safe steer (after projection)", [30, 150, 60]),
    ("actions/executed/accel", "executed accel", [235, 235, 235]),
    ("actions/risk/accel", "risk accel (before projection)", [230, 120, 0]),
    ("actions/safe/accel", "safe accel (after projection)", [30, 150, 60]),
    ("actions/weight_entropy", "weight entropy (nats)", [90, 90, 90]),
    ("ego/speed", "speed (m/s)", [40, 90, 200]),
    ("ego/speed_limit", "limit (m/s)", [140, 140, 140]),
    ("ego/min_ttc", "min TTC (s)", [200, 40, 40]),
    ("reward/step", "reward r_t", [40, 160, 80]),
    ("cost/step", "cost c_t", [200, 40, 40]),
    ("reward/cumulative", "reward, cumulative", [40, 160, 80]),
    ("cost/cumulative", "cost, cumulative", [200, 40, 40]),
];

fn box_strip(p: &Pose) -> Vec<[f32; 2]> {
    let mut v: Vec<[f32; 2]> = p.corners().iter().map(|(x, y)| to_view(*x, *y)).collect();
    v.push(v[0]);
    v
}

/// The scalar series of an episode, gathered to be sent as columns (one chunk per series,
/// far cheaper than a log call per value): path -> (row, value).
#[derive(Default)]
struct Columns(std::collections::BTreeMap<String, Vec<(usize, f64)>>);

impl Columns {
    fn push(&mut self, path: impl Into<String>, row: usize, v: f64) {
        self.0.entry(path.into()).or_default().push((row, v));
    }
    fn send(self, rec: &RecordingStream, steps: &[StepRecord], episode: Option<u32>) -> Result<()> {
        for (path, rows) in self.0 {
            let idx: Vec<usize> = rows.iter().map(|(i, _)| *i).collect();
            let times = time_columns(steps, &idx, episode);
            let values = Scalars::new(rows.iter().map(|(_, v)| *v)).columns_of_unit_batches().map_err(rr)?;
            rec.send_columns(path.as_str(), times, values).map_err(rr)?;
        }
        Ok(())
    }
}

/// The timelines of `steps[i]` for each i of `rows`.
fn time_columns(steps: &[StepRecord], rows: &[usize], episode: Option<u32>) -> Vec<re_sdk::log::TimeColumn> {
    use re_sdk::log::TimeColumn;
    let mut times = vec![
        TimeColumn::new_sequence("step", rows.iter().map(|i| steps[*i].step as i64)),
        TimeColumn::new_sequence("run_step", rows.iter().map(|i| steps[*i].run_step as i64)),
        TimeColumn::new_duration_secs("sim_time", rows.iter().map(|i| steps[*i].time)),
    ];
    if let Some(e) = episode {
        times.push(TimeColumn::new_sequence("episode", rows.iter().map(|_| e as i64)));
    }
    times
}

fn policy_name(long: bool) -> &'static str {
    if long {
        "long-term"
    } else {
        "short-term"
    }
}

/// Logs an episode's steps to `rec`; `live` adds the `episode` timeline (the live recording
/// holds every episode of the run). Returns the number of policy switches.
pub fn log_episode(rec: &RecordingStream, episode: u32, steps: &[StepRecord], live: bool) -> Result<usize> {
    let mut cols = Columns::default();
    let mut path: Vec<[f32; 2]> = Vec::with_capacity(steps.len());
    let mut last_long: Option<bool> = None;
    let mut switches: Vec<[f32; 2]> = Vec::new();
    let mut switch_labels: Vec<String> = Vec::new();
    // Every step's vehicle boxes, sent as one column at the end.
    let (mut boxes, mut box_colors, mut boxes_per_step) = (Vec::new(), Vec::new(), Vec::with_capacity(steps.len()));
    for (i, s) in steps.iter().enumerate() {
        if live {
            rec.set_time_sequence("episode", episode as i64);
        }
        rec.set_time_sequence("run_step", s.run_step as i64);
        rec.set_time_sequence("step", s.step as i64);
        rec.set_duration_secs("sim_time", s.time);
        if i == 0 {
            // A live recording runs on into the next episode: its markers start afresh.
            rec.log("scene/markers", &re_sdk_types::archetypes::Clear::recursive()).map_err(rr)?;
        }
        cols.push("reward/step", i, s.reward);
        cols.push("reward/cumulative", i, s.cumulative);
        cols.push("cost/step", i, s.cost);
        cols.push("cost/cumulative", i, s.cumulative_cost);
        cols.push("ego/speed", i, s.speed);
        cols.push("ego/speed_limit", i, s.speed_limit);
        cols.push("ego/min_ttc", i, s.min_ttc);
        cols.push("actions/executed/steer", i, s.action[0] as f64);
        cols.push("actions/executed/accel", i, s.action[1] as f64);
        let here = to_view(s.ego.x, s.ego.y);
        if let Some(t) = &s.trace {
            cols.push("signals/fear", i, t.fear);
            cols.push("signals/ne", i, t.ne);
            cols.push("signals/serotonin", i, t.serotonin);
            cols.push("signals/gate", i, t.gate);
            let long = t.is_long();
            cols.push("signals/policy", i, long as u8 as f64);
            cols.push("signals/lambda", i, t.lambda);
            cols.push("signals/eta", i, t.eta);
            // The threshold's line: two points per episode, at its first and last step.
            if i == 0 || i + 1 == steps.len() {
                cols.push("signals/gate_threshold", i, 0.5);
            }
            match &t.policy {
                PolicyStep::Short { risk_action: r, safe_action: a, .. } => {
                    cols.push("actions/risk/steer", i, r[0] as f64);
                    cols.push("actions/risk/accel", i, r[1] as f64);
                    cols.push("actions/safe/steer", i, a[0] as f64);
                    cols.push("actions/safe/accel", i, a[1] as f64);
                }
                PolicyStep::Long { weights, weight_entropy, .. } => {
                    rec.log("actions/candidate_weights", &BarChart::new(weights.clone())).map_err(rr)?;
                    cols.push("actions/weight_entropy", i, *weight_entropy);
                }
            }
            if last_long.is_some_and(|l| l != long) {
                let text = format!(
                    "policy switch to {} at step {} (Fear {:.3}, g_PFC {:.3})",
                    policy_name(long),
                    s.step,
                    t.fear,
                    t.gate
                );
                rec.log(
                    "events/policy_switch",
                    &TextLog::new(text).with_level(re_sdk_types::components::TextLogLevel::INFO),
                )
                .map_err(rr)?;
                switches.push(here);
                switch_labels.push(format!("→ {}", policy_name(long)));
                let marks = Points2D::new(switches.clone())
                    .with_radii([1.5])
                    .with_colors([Color::from_rgb(40, 160, 80)])
                    .with_labels(switch_labels.clone());
                rec.log("scene/markers/policy_switch", &marks).map_err(rr)?;
            }
            last_long = Some(long);
        }
        for (name, v) in &s.signals {
            cols.push(format!("signals/{name}"), i, *v);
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
                    cols.push(p, i, v);
                }
            }
            for (name, v) in &l.extra {
                if v.is_finite() {
                    cols.push(format!("losses/{name}"), i, *v);
                }
            }
        }
        path.push(here);
        boxes.push(box_strip(&s.ego));
        box_colors.push(Color::from_rgb(220, 30, 30));
        for (p, risky) in &s.others {
            boxes.push(box_strip(p));
            box_colors.push(if *risky { Color::from_rgb(255, 150, 0) } else { Color::from_rgb(60, 120, 220) });
        }
        boxes_per_step.push(1 + s.others.len());
        // The path so far, every 10th step and at the end (each log holds the whole path).
        if s.step % 10 == 0 || s.ending.is_some() {
            rec.log("scene/ego_path", &LineStrips2D::new([path.clone()]).with_colors([Color::from_rgb(220, 30, 30)]))
                .map_err(rr)?;
        }
        if let Some(e) = s.ending {
            if e == Ending::Collision {
                let text =
                    format!("collision at step {} ({:.1}, {:.1}) at {:.1} m/s", s.step, s.ego.x, s.ego.y, s.speed);
                rec.log(
                    "events/collision",
                    &TextLog::new(text).with_level(re_sdk_types::components::TextLogLevel::ERROR),
                )
                .map_err(rr)?;
                let mark = Points2D::new([here])
                    .with_radii([4.0])
                    .with_colors([Color::from_rgb(255, 0, 0)])
                    .with_labels(["collision"]);
                rec.log("scene/markers/collision", &mark).map_err(rr)?;
            }
            if let Some(long) = last_long.filter(|_| switches.is_empty()) {
                let text = format!(
                    "note: this episode never switched policy ({} for all {} steps)",
                    policy_name(long),
                    s.step
                );
                rec.log("events/note", &TextLog::new(text).with_level(re_sdk_types::components::TextLogLevel::WARN))
                    .map_err(rr)?;
            }
            rec.log("events/ending", &TextLog::new(format!("episode {episode}: {}", e.as_str()))).map_err(rr)?;
        }
    }
    cols.send(rec, steps, live.then_some(episode))?;
    let all: Vec<usize> = (0..steps.len()).collect();
    let vehicles =
        LineStrips2D::update_fields().with_strips(boxes).with_colors(box_colors).columns(boxes_per_step).map_err(rr)?;
    rec.send_columns("scene/vehicles", time_columns(steps, &all, live.then_some(episode)), vehicles).map_err(rr)?;
    Ok(switches.len())
}
