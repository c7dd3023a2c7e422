//! Training curves per (scene, method, variant), averaged over rounds, as one SVG of four
//! panels like the paper's Fig. 6, 7 and 9 (a-d): (a) episode time (TCT), (b) success rate and
//! (c) collision rate over a sliding window of 10 episodes, (d) cumulative reward.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use polars::prelude::*;

use crate::error::{Error, Result};
use crate::run::{find_runs, status, Status, CONFIG};
use crate::spec::RunSpec;

pub const WINDOW: usize = 10;

/// Per-episode series of one run.
struct Series {
    duration: Vec<f64>,
    success: Vec<f64>,
    collision: Vec<f64>,
    reward: Vec<f64>,
}

fn read_series(dir: &Path) -> Result<Series> {
    let p = dir.join(crate::tables::EPISODES_FILE);
    let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
    let df = ParquetReader::new(f).finish().map_err(|e| Error::Model(format!("{}: {e}", p.display())))?;
    let get = |name: &str| -> Result<Vec<f64>> {
        let c = df.column(name).and_then(|c| c.cast(&DataType::Float64)).map_err(|e| Error::Model(format!("{}: {e}", p.display())))?;
        let ca = c.f64().map_err(|e| Error::Model(e.to_string()))?;
        Ok((0..ca.len()).map(|i| ca.get(i).unwrap_or(f64::NAN)).collect())
    };
    let ending: Vec<String> = df
        .column("ending")
        .and_then(|c| c.str().map(|s| (0..s.len()).map(|i| s.get(i).unwrap_or("").to_string()).collect()))
        .map_err(|e| Error::Model(format!("{}: {e}", p.display())))?;
    Ok(Series {
        duration: get("duration")?,
        success: ending.iter().map(|e| (e == "success") as u8 as f64).collect(),
        collision: ending.iter().map(|e| (e == "collision") as u8 as f64).collect(),
        reward: get("total_reward")?,
    })
}

fn mean_over_rounds(all: &[Vec<f64>]) -> Vec<f64> {
    let n = all.iter().map(Vec::len).min().unwrap_or(0);
    (0..n).map(|i| all.iter().map(|s| s[i]).sum::<f64>() / all.len() as f64).collect()
}

/// Trailing mean over `WINDOW` episodes, in percent.
pub fn rolling_percent(v: &[f64]) -> Vec<f64> {
    (0..v.len()).map(|i| {
        let lo = i.saturating_sub(WINDOW - 1);
        100.0 * v[lo..=i].iter().sum::<f64>() / (i - lo + 1) as f64
    }).collect()
}

fn panel(svg: &mut String, x0: f64, y0: f64, w: f64, h: f64, title: &str, ys: &[f64]) {
    let finite: Vec<f64> = ys.iter().cloned().filter(|v| v.is_finite()).collect();
    let (lo, hi) = finite.iter().fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
    let (lo, hi) = if finite.is_empty() { (0.0, 1.0) } else if hi - lo < 1e-9 { (lo - 1.0, hi + 1.0) } else { (lo, hi) };
    let _ = write!(svg, r##"<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#888"/><text x="{}" y="{}" font-size="13">{title}</text>"##, x0 + 4.0, y0 + 15.0);
    let _ = write!(svg, r##"<text x="{}" y="{}" font-size="10">{hi:.1}</text><text x="{}" y="{}" font-size="10">{lo:.1}</text>"##, x0 + w - 40.0, y0 + 12.0, x0 + w - 40.0, y0 + h - 4.0);
    let n = ys.len().max(2) as f64 - 1.0;
    let mut d = String::new();
    for (i, y) in ys.iter().enumerate() {
        if !y.is_finite() {
            continue;
        }
        let px = x0 + 5.0 + (w - 10.0) * i as f64 / n;
        let py = y0 + h - 5.0 - (h - 25.0) * (y - lo) / (hi - lo);
        let _ = write!(d, "{}{px:.1},{py:.1} ", if d.is_empty() { "M" } else { "L" });
    }
    let _ = write!(svg, r##"<path d="{d}" fill="none" stroke="#c0392b" stroke-width="1.5"/>"##);
}

/// Writes `curves-<scene>-<method>[-<variant>].svg` into `out`; returns how many.
pub fn write_all(results: &Path, out: &Path) -> Result<usize> {
    let mut groups: BTreeMap<String, Vec<Series>> = BTreeMap::new();
    for dir in find_runs(results) {
        if status(&dir) != Status::Done {
            continue;
        }
        let text = std::fs::read_to_string(dir.join(CONFIG)).map_err(|e| Error::io(&dir.join(CONFIG), e))?;
        let run: RunSpec = serde_yaml::from_str(&text).map_err(|e| Error::scene(&dir.join(CONFIG), e.to_string()))?;
        let v = if run.variant == "default" { String::new() } else { format!("-{}", run.variant) };
        groups.entry(format!("{}-{}{v}", run.scene.label(), run.method.label())).or_default().push(read_series(&dir)?);
    }
    for (name, series) in &groups {
        let col = |f: fn(&Series) -> &Vec<f64>| mean_over_rounds(&series.iter().map(|s| f(s).clone()).collect::<Vec<_>>());
        let (w, h) = (420.0, 220.0);
        let mut svg = format!(r##"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif"><text x="8" y="18" font-size="15">{name}: training curves, mean of {} rounds, x = episode</text>"##, 2.0 * w + 30.0, 2.0 * h + 50.0, series.len());
        panel(&mut svg, 10.0, 30.0, w, h, "(a) TCT: episode time, s", &col(|s| &s.duration));
        panel(&mut svg, 20.0 + w, 30.0, w, h, "(b) SR, %, last 10 episodes", &rolling_percent(&col(|s| &s.success)));
        panel(&mut svg, 10.0, 40.0 + h, w, h, "(c) collision rate, %, last 10 episodes", &rolling_percent(&col(|s| &s.collision)));
        panel(&mut svg, 20.0 + w, 40.0 + h, w, h, "(d) cumulative reward", &col(|s| &s.reward));
        svg.push_str("</svg>\n");
        let p = out.join(format!("curves-{name}.svg"));
        std::fs::write(&p, svg).map_err(|e| Error::io(&p, e))?;
    }
    Ok(groups.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_success_rate() {
        let v = [1.0, 0.0, 1.0, 1.0];
        assert_eq!(rolling_percent(&v), vec![100.0, 50.0, 200.0 / 3.0, 75.0]);
    }
}
