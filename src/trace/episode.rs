//! One step of a recording, and how it is logged: the scalars (each series named, with its
//! unit in the panel title), the actions under distinct names, the candidates' weights, the
//! losses, the scene (ego and neighbours as oriented boxes, the path, markers where the policy
//! switched and where the ego collided) and the events (policy switches, the collision, the
//! ending, and a note when the episode never switched policy).

use rerun::{BarChart, Color, LineStrips2D, Points2D, RecordingStream, Scalars, TextLog};

use crate::agent::StepTrace;
use crate::agent_offline::LossTrace;
use crate::env::Ending;
use crate::error::Result;
use crate::geometry::Pose;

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

/// What the logger remembers within an episode.
#[derive(Default)]
pub struct EpisodeLog {
    path: Vec<[f32; 2]>,
    last_long: Option<bool>,
    switches: Vec<[f32; 2]>,
    switch_labels: Vec<String>,
}

impl EpisodeLog {
    /// Logs step `s` of `episode` to `rec`; `live` adds the `episode` and `run_step` timelines
    /// (the live recording holds every episode of the run).
    pub fn log(&mut self, rec: &RecordingStream, episode: u32, s: &StepRecord, live: bool) -> Result<()> {
        if live {
            rec.set_time_sequence("episode", episode as i64);
        }
        rec.set_time_sequence("run_step", s.run_step as i64);
        rec.set_time_sequence("step", s.step as i64);
        rec.set_duration_secs("sim_time", s.time);
        if self.path.is_empty() {
            // A live recording runs on into the next episode: its markers start afresh.
            rec.log("scene/markers", &rerun::Clear::recursive()).map_err(rr)?;
        }
        let scalar = |p: &str, v: f64| rec.log(p, &Scalars::single(v)).map_err(rr);
        scalar("reward/step", s.reward)?;
        scalar("reward/cumulative", s.cumulative)?;
        scalar("cost/step", s.cost)?;
        scalar("cost/cumulative", s.cumulative_cost)?;
        scalar("ego/speed", s.speed)?;
        scalar("ego/speed_limit", s.speed_limit)?;
        scalar("ego/min_ttc", s.min_ttc)?;
        scalar("actions/executed/steer", s.action[0] as f64)?;
        scalar("actions/executed/accel", s.action[1] as f64)?;
        let here = to_view(s.ego.x, s.ego.y);
        if let Some(t) = &s.trace {
            scalar("signals/fear", t.fear)?;
            scalar("signals/ne", t.ne)?;
            scalar("signals/serotonin", t.serotonin)?;
            scalar("signals/gate", t.gate)?;
            scalar("signals/policy", t.long as u8 as f64)?;
            scalar("signals/lambda", t.lambda)?;
            scalar("signals/eta", t.eta)?;
            // The threshold's line: two points per episode, at its first and last step.
            if self.last_long.is_none() || s.ending.is_some() {
                scalar("signals/gate_threshold", 0.5)?;
            }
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
            if self.last_long.is_some_and(|l| l != t.long) {
                let to = if t.long { "long-term" } else { "short-term" };
                let text = format!("policy switch to {to} at step {} (Fear {:.3}, g_PFC {:.3})", s.step, t.fear, t.gate);
                rec.log("events/policy_switch", &TextLog::new(text).with_level(rerun::TextLogLevel::INFO)).map_err(rr)?;
                self.switches.push(here);
                self.switch_labels.push(format!("→ {to}"));
                let marks = Points2D::new(self.switches.clone()).with_radii([1.5]).with_colors([Color::from_rgb(40, 160, 80)]).with_labels(self.switch_labels.clone());
                rec.log("scene/markers/policy_switch", &marks).map_err(rr)?;
            }
            self.last_long = Some(t.long);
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
        self.path.push(here);
        let mut strips = vec![box_strip(&s.ego)];
        let mut colors = vec![Color::from_rgb(220, 30, 30)];
        for (p, risky) in &s.others {
            strips.push(box_strip(p));
            colors.push(if *risky { Color::from_rgb(255, 150, 0) } else { Color::from_rgb(60, 120, 220) });
        }
        rec.log("scene/vehicles", &LineStrips2D::new(strips).with_colors(colors)).map_err(rr)?;
        // The path so far, every 10th step and at the end (each log holds the whole path).
        if s.step % 10 == 0 || s.ending.is_some() {
            rec.log("scene/ego_path", &LineStrips2D::new([self.path.clone()]).with_colors([Color::from_rgb(220, 30, 30)])).map_err(rr)?;
        }
        if let Some(e) = s.ending {
            if e == Ending::Collision {
                let text = format!("collision at step {} ({:.1}, {:.1}) at {:.1} m/s", s.step, s.ego.x, s.ego.y, s.speed);
                rec.log("events/collision", &TextLog::new(text).with_level(rerun::TextLogLevel::ERROR)).map_err(rr)?;
                let mark = Points2D::new([here]).with_radii([4.0]).with_colors([Color::from_rgb(255, 0, 0)]).with_labels(["collision"]);
                rec.log("scene/markers/collision", &mark).map_err(rr)?;
            }
            if let Some(long) = self.last_long.filter(|_| self.switches.is_empty()) {
                let kept = if long { "long-term" } else { "short-term" };
                let text = format!("note: this episode never switched policy ({kept} for all {} steps)", s.step);
                rec.log("events/note", &TextLog::new(text).with_level(rerun::TextLogLevel::WARN)).map_err(rr)?;
            }
            rec.log("events/ending", &TextLog::new(format!("episode {episode}: {}", e.as_str()))).map_err(rr)?;
        }
        Ok(())
    }

    /// Policy switches logged so far in this episode.
    pub fn switches(&self) -> usize {
        self.switches.len()
    }
}
