//! The report's figures, drawn with plotters as SVG and PNG, with axes, units and legends
//! (docs/metrics.md, "Figures"). Per scene:
//! - `curves-<scene>.{svg,png}`: the paper's Fig. 6/7/9 (a)-(d), every method of the scene on
//!   one figure: (a) TCT (episode time, s), (b) SR and (c) collision rate (%, trailing window of
//!   `WINDOW` episodes), (d) cumulative reward, each the mean over the rounds with a band from
//!   the lowest to the highest round;
//! - `actions-<scene>.{svg,png}`: Fig. 6/7/9 (e)-(h), the (accelerate, steer) commands of each
//!   method's best episode, joined in time order and coloured by time;
//! - `episode-<scene>-<method>.{svg,png}`, for methods with a fear signal: the Fig. 10-11 story
//!   of that best episode over time: Fear, NE, 5-HT and g_PFC with the 0.5 threshold and the
//!   short-term steps shaded; the executed commands and eq (15)'s braking bound; speed, limit
//!   and the predicted minimum TTC.
//!
//! The best episode is the paper's (Fig. 9 caption): the highest cumulative reward in the round
//! with the highest mean cumulative reward.

use crate::experiment::spec::DEFAULT_VARIANT;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::experiment::finished::{column, FinishedRun};
use crate::experiment::run::{status, Status};

/// Episodes in the trailing window of the SR and collision-rate curves.
pub const WINDOW: usize = 10;
use crate::experiment::metrics::TTC_CAP;
const SIZE_CURVES: (u32, u32) = (1200, 860);
const SIZE_EPISODE: (u32, u32) = (1200, 900);

/// Per-episode series of one run (one round).
struct Round<'a> {
    round: u32,
    duration: Vec<f64>,
    success: Vec<f64>,
    collision: Vec<f64>,
    reward: Vec<f64>,
    source: &'a FinishedRun,
}

/// One method of one scene: its label and its rounds.
struct MethodRuns<'a> {
    label: String,
    rounds: Vec<Round<'a>>,
}

fn draw_err(p: &Path, e: impl std::fmt::Display) -> Error {
    Error::io(p, std::io::Error::other(format!("drawing the figure: {e}")))
}

fn read_round(run: &FinishedRun) -> Result<Round<'_>> {
    let ending = run.endings()?;
    Ok(Round {
        round: run.run.round,
        duration: run.episode_column("duration")?,
        success: ending.iter().map(|e| (e == "success") as u8 as f64).collect(),
        collision: ending.iter().map(|e| (e == "collision") as u8 as f64).collect(),
        reward: run.episode_column("total_reward")?,
        source: run,
    })
}

/// Trailing mean over `WINDOW` episodes, in percent.
pub fn rolling_percent(v: &[f64]) -> Vec<f64> {
    (0..v.len())
        .map(|i| {
            let lo = i.saturating_sub(WINDOW - 1);
            100.0 * v[lo..=i].iter().sum::<f64>() / (i - lo + 1) as f64
        })
        .collect()
}

/// Per episode over the rounds: (mean, lowest, highest), NaN-aware; as long as the shortest round.
pub fn band(rounds: &[Vec<f64>]) -> Vec<(f64, f64, f64)> {
    let n = rounds.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|i| {
            let v: Vec<f64> = rounds.iter().map(|r| r[i]).filter(|x| x.is_finite()).collect();
            if v.is_empty() {
                return (f64::NAN, f64::NAN, f64::NAN);
            }
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            (mean, v.iter().cloned().fold(f64::MAX, f64::min), v.iter().cloned().fold(f64::MIN, f64::max))
        })
        .collect()
}

/// (round index, episode) of the best episode: the highest cumulative reward in the round with
/// the highest mean cumulative reward; among equal rewards (every success earns 100) the shortest.
fn best_episode(rounds: &[Round]) -> Option<(usize, usize)> {
    let mean = |r: &Round| r.reward.iter().sum::<f64>() / r.reward.len().max(1) as f64;
    let best_round = (0..rounds.len())
        .filter(|i| !rounds[*i].reward.is_empty())
        .max_by(|a, b| mean(&rounds[*a]).total_cmp(&mean(&rounds[*b])))?;
    let r = &rounds[best_round].reward;
    let d = &rounds[best_round].duration;
    let ep = (0..r.len()).max_by(|a, b| r[*a].total_cmp(&r[*b]).then(d[*b].total_cmp(&d[*a])))?;
    Some((best_round, ep))
}

fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(200, 30, 30),
        RGBColor(31, 100, 200),
        RGBColor(30, 150, 60),
        RGBColor(140, 60, 170),
        RGBColor(60, 60, 60),
        RGBColor(240, 150, 0),
        RGBColor(0, 170, 190),
        RGBColor(150, 90, 40),
    ];
    C[i % C.len()]
}

/// y-range of the finite values (padded; a flat series gets +-1).
fn y_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return 0.0..1.0;
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0)..(hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad)..(hi + pad)
}

type DrawResult<DB> = std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Per point of a curve: the mean over rounds and its band (low, high).
type Band = Vec<(f64, f64, f64)>;

/// One panel of the training curves: each method's mean line with its band over rounds.
fn curve_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    lines: &[(String, Band)],
    fixed: Option<std::ops::Range<f64>>,
) -> DrawResult<DB> {
    let n = lines.iter().map(|(_, v)| v.len()).max().unwrap_or(1).max(2);
    let y = fixed
        .unwrap_or_else(|| y_range(lines.iter().flat_map(|(_, v)| v.iter().flat_map(|(m, lo, hi)| [*m, *lo, *hi]))));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..(n - 1) as f64, y)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    for (i, (label, v)) in lines.iter().enumerate() {
        let c = palette(i);
        let pts: Vec<(usize, &(f64, f64, f64))> = v.iter().enumerate().filter(|(_, p)| p.0.is_finite()).collect();
        if pts.len() > 1 {
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|(x, p)| (*x as f64, p.2)).collect();
            poly.extend(pts.iter().rev().map(|(x, p)| (*x as f64, p.1)));
            chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.15))))?;
        }
        chart
            .draw_series(LineSeries::new(pts.iter().map(|(x, p)| (*x as f64, p.0)), c.stroke_width(2)))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    scene: &str,
    methods: &[MethodRuns],
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let rounds = methods.iter().map(|m| m.rounds.len()).max().unwrap_or(0);
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        format!("Scene {scene}: training curves (mean over rounds, band = lowest to highest of {rounds} rounds)"),
        (12, 10),
        ("sans-serif", 22),
    ))?;
    let panels = body.split_evenly((2, 2));
    let series = |f: &dyn Fn(&Round) -> Vec<f64>| -> Vec<(String, Band)> {
        methods.iter().map(|m| (m.label.clone(), band(&m.rounds.iter().map(f).collect::<Vec<_>>()))).collect()
    };
    curve_panel(&panels[0], "(a) TCT: episode time", "s", &series(&|r| r.duration.clone()), None)?;
    curve_panel(
        &panels[1],
        &format!("(b) SR, last {WINDOW} episodes"),
        "%",
        &series(&|r| rolling_percent(&r.success)),
        Some(-2.0..102.0),
    )?;
    curve_panel(
        &panels[2],
        &format!("(c) collision rate, last {WINDOW} episodes"),
        "%",
        &series(&|r| rolling_percent(&r.collision)),
        Some(-2.0..102.0),
    )?;
    curve_panel(
        &panels[3],
        "(d) Reward: cumulative reward per episode",
        "reward",
        &series(&|r| r.reward.clone()),
        None,
    )?;
    root.present()
}

/// The per-step signals of one episode.
struct Steps {
    time: Vec<f64>,
    steer: Vec<f64>,
    accel: Vec<f64>,
    fear: Vec<f64>,
    ne: Vec<f64>,
    serotonin: Vec<f64>,
    gate: Vec<f64>,
    long: Vec<f64>,
    brake_bound: Vec<f64>,
    speed: Vec<f64>,
    limit: Vec<f64>,
    ttc: Vec<f64>,
}

/// The step table of one episode, `None` if the run kept none for it.
fn read_steps(run: &FinishedRun, episode: usize) -> Result<Option<Steps>> {
    let Some((p, df)) = run.episode_steps(episode)? else { return Ok(None) };
    let c = |n: &str| column(&df, &p, n);
    Ok(Some(Steps {
        time: c("time")?,
        steer: c("steer")?,
        accel: c("accel_cmd")?,
        fear: c("fear")?,
        ne: c("ne")?,
        serotonin: c("serotonin")?,
        gate: c("gate")?,
        long: c("long")?,
        brake_bound: c("brake_bound")?,
        speed: c("speed")?,
        limit: c("speed_limit")?,
        ttc: c("min_ttc")?.into_iter().map(|t| if t.is_finite() { t.min(TTC_CAP) } else { TTC_CAP }).collect(),
    }))
}

/// A best episode of one method: its label, where it came from and its steps.
struct Best {
    label: String,
    caption: String,
    steps: Steps,
}

fn draw_actions<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, scene: &str, bests: &[Best]) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        format!(
            "Scene {scene}: (accelerate, steer) commands of each method's best episode, light = early, dark = late"
        ),
        (12, 10),
        ("sans-serif", 22),
    ))?;
    let cols = bests.len().clamp(1, 3);
    let rows = bests.len().div_ceil(cols).max(1);
    for (b, area) in bests.iter().zip(body.split_evenly((rows, cols)).iter()) {
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{}: {}", b.label, b.caption), ("sans-serif", 13))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-1.05..1.05, -1.05..1.05)?;
        chart
            .configure_mesh()
            .x_desc("accelerate (-1 brake .. +1 throttle)")
            .y_desc("steer (-1 .. +1)")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        let n = b.steps.accel.len().max(2) as f64 - 1.0;
        let pts: Vec<(f64, f64)> = b.steps.accel.iter().zip(&b.steps.steer).map(|(a, s)| (*a, *s)).collect();
        let shade = |i: usize| {
            let t = i as f64 / n;
            RGBColor((200.0 - 170.0 * t) as u8, (210.0 - 150.0 * t) as u8, (240.0 - 90.0 * t) as u8)
        };
        for (i, w) in pts.windows(2).enumerate() {
            chart.draw_series(std::iter::once(PathElement::new(vec![w[0], w[1]], shade(i).stroke_width(1))))?;
        }
        chart.draw_series(pts.iter().enumerate().map(|(i, p)| Circle::new(*p, 2, shade(i).filled())))?;
    }
    root.present()
}

fn draw_episode<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, scene: &str, b: &Best) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        format!("Scene {scene}, {}: {} (shaded: short-term policy acting)", b.label, b.caption),
        (12, 10),
        ("sans-serif", 22),
    ))?;
    let panels = body.split_evenly((3, 1));
    let s = &b.steps;
    let t_end = s.time.last().cloned().unwrap_or(1.0);
    let t0 = s.time.first().cloned().unwrap_or(0.0);
    let x = t0..t_end.max(t0 + 0.1);
    let shade_short = |chart: &mut ChartContext<
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
                       lo: f64,
                       hi: f64|
     -> DrawResult<DB> {
        let dt = if s.time.len() > 1 { s.time[1] - s.time[0] } else { 0.1 };
        chart.draw_series(s.time.iter().zip(&s.long).filter(|(_, l)| **l < 0.5).map(|(t, _)| {
            Rectangle::new([(*t - dt / 2.0, lo), (*t + dt / 2.0, hi)], RGBColor(250, 215, 215).filled())
        }))?;
        Ok(())
    };
    let line = |v: &[f64]| -> Vec<(f64, f64)> {
        s.time.iter().zip(v).filter(|(_, y)| y.is_finite()).map(|(t, y)| (*t, *y)).collect()
    };
    // (1) Fear, NE, 5-HT and the gate.
    let mut c1 = ChartBuilder::on(&panels[0])
        .caption("fear signal and gate", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(x.clone(), -0.02..1.02)?;
    c1.configure_mesh()
        .x_desc("time, s")
        .y_desc("signal (0..1)")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    shade_short(&mut c1, -0.02, 1.02)?;
    c1.draw_series(std::iter::once(PathElement::new(
        vec![(x.start, 0.5), (x.end, 0.5)],
        BLACK.mix(0.5).stroke_width(1),
    )))?
    .label("g_PFC = 0.5 (below: short-term)")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
    for (i, (name, v)) in [("Fear (eq 3)", &s.fear), ("NE", &s.ne), ("5-HT", &s.serotonin), ("g_PFC (eq 4)", &s.gate)]
        .into_iter()
        .enumerate()
    {
        let c = palette(i);
        c1.draw_series(LineSeries::new(line(v), c.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    c1.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()?;
    // (2) The executed commands and the braking bound.
    let mut c2 = ChartBuilder::on(&panels[1])
        .caption("executed action", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(x.clone(), -1.05..1.05)?;
    c2.configure_mesh()
        .x_desc("time, s")
        .y_desc("command (-1..1)")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    shade_short(&mut c2, -1.05, 1.05)?;
    for (i, (name, v)) in
        [("steer", &s.steer), ("accelerate", &s.accel), ("b_req bound (eq 15)", &s.brake_bound)].into_iter().enumerate()
    {
        let c = palette(i + 4);
        c2.draw_series(LineSeries::new(line(v), c.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    c2.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()?;
    // (3) Speed, limit and TTC.
    let top = y_range(s.speed.iter().chain(&s.limit).cloned().chain([TTC_CAP])).end;
    let mut c3 = ChartBuilder::on(&panels[2])
        .caption("speed and predicted minimum TTC", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(x, 0.0..top)?;
    c3.configure_mesh()
        .x_desc("time, s")
        .y_desc("m/s  |  TTC, s (capped at 10)")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    for (i, (name, v)) in
        [("speed, m/s", &s.speed), ("speed limit, m/s", &s.limit), ("min TTC, s", &s.ttc)].into_iter().enumerate()
    {
        let c = palette(i + 1);
        c3.draw_series(LineSeries::new(line(v), c.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    c3.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()?;
    root.present()
}

/// One figure, drawn on any backend.
enum Figure<'a> {
    Curves { scene: &'a str, methods: &'a [MethodRuns<'a>] },
    Actions { scene: &'a str, bests: &'a [Best] },
    Episode { scene: &'a str, best: &'a Best },
}

impl Figure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult<DB> {
        match self {
            Figure::Curves { scene, methods } => draw_curves(root, scene, methods),
            Figure::Actions { scene, bests } => draw_actions(root, scene, bests),
            Figure::Episode { scene, best } => draw_episode(root, scene, best),
        }
    }

    /// Draws it as `<stem>.svg` and `<stem>.png` in `out`.
    fn write(&self, out: &Path, stem: &str, size: (u32, u32)) -> Result<()> {
        let svg = out.join(format!("{stem}.svg"));
        self.draw(SVGBackend::new(&svg, size).into_drawing_area()).map_err(|e| draw_err(&svg, e))?;
        let png = out.join(format!("{stem}.png"));
        self.draw(BitMapBackend::new(&png, size).into_drawing_area()).map_err(|e| draw_err(&png, e))?;
        Ok(())
    }
}

/// Draws every figure of the finished runs among the run directories `runs` into `out`;
/// returns how many figures (each as SVG and PNG).
pub fn write_figures(runs: &[PathBuf], out: &Path) -> Result<usize> {
    let finished: Vec<FinishedRun> =
        runs.iter().filter(|d| status(d) == Status::Done).map(|d| FinishedRun::load(d)).collect::<Result<_>>()?;
    draw_figures(&finished.iter().collect::<Vec<_>>(), out)
}

/// Draws every figure of the (loaded) finished runs `runs` into `out`; returns how many.
pub fn draw_figures(runs: &[&FinishedRun], out: &Path) -> Result<usize> {
    // scene -> method label -> rounds
    let mut scenes: BTreeMap<String, BTreeMap<String, Vec<Round>>> = BTreeMap::new();
    for finished in runs {
        let run = &finished.run;
        let v = if run.variant == DEFAULT_VARIANT { String::new() } else { format!(" ({})", run.variant) };
        let label = format!("{}{v}", run.method.label());
        scenes.entry(run.scene.label()).or_default().entry(label).or_default().push(read_round(finished)?);
    }
    let mut figures = 0;
    for (scene, methods) in scenes {
        let methods: Vec<MethodRuns> = methods
            .into_iter()
            .map(|(label, mut rounds)| {
                rounds.sort_by_key(|r| r.round);
                MethodRuns { label, rounds }
            })
            .collect();
        Figure::Curves { scene: &scene, methods: &methods }.write(out, &format!("curves-{scene}"), SIZE_CURVES)?;
        figures += 1;
        let mut bests = Vec::new();
        for m in &methods {
            let Some((ri, ep)) = best_episode(&m.rounds) else { continue };
            let r = &m.rounds[ri];
            let Some(steps) = read_steps(r.source, ep)? else { continue };
            let caption =
                format!("round {}, episode {ep}, reward {:.1}, {:.1} s", r.round, r.reward[ep], r.duration[ep]);
            bests.push(Best { label: m.label.clone(), caption, steps });
        }
        if !bests.is_empty() {
            Figure::Actions { scene: &scene, bests: &bests }.write(out, &format!("actions-{scene}"), SIZE_CURVES)?;
            figures += 1;
        }
        for b in bests.iter().filter(|b| b.steps.fear.iter().any(|f| f.is_finite())) {
            let stem = format!("episode-{scene}-{}", b.label.replace([' ', '(', ')'], ""));
            Figure::Episode { scene: &scene, best: b }.write(out, &stem, SIZE_EPISODE)?;
            figures += 1;
        }
    }
    Ok(figures)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_success_rate() {
        let v = [1.0, 0.0, 1.0, 1.0];
        assert_eq!(rolling_percent(&v), vec![100.0, 50.0, 200.0 / 3.0, 75.0]);
    }

    #[test]
    fn band_is_mean_lowest_highest_per_episode() {
        // Episode 0: rounds 1, 3 -> (2, 1, 3); episode 1: 4 and NaN -> (4, 4, 4); the longer
        // round's third episode is cut.
        let b = band(&[vec![1.0, 4.0, 9.0], vec![3.0, f64::NAN]]);
        assert_eq!(b, vec![(2.0, 1.0, 3.0), (4.0, 4.0, 4.0)]);
    }
}
