//! The metrics the report shows, as one enum: each [`Metric`] has its name (its key in
//! report.json, the CSVs and the paper's table file), its column header with the unit, the
//! decimals it is shown with, and where it is read from a run's [`Metrics`].

use std::fmt;

use crate::experiment::metrics::Metrics;

/// A metric of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    Tct,
    Rect,
    Unrecovered,
    CrashedSpells,
    Sr,
    Cr,
    OffRoad,
    Timeout,
    Reward,
    Slc,
    Comfortable,
    MedianTtc,
    NoApproach,
    ShortTerm,
    MedianTtcConflicts,
    NoConflict,
    RectConflicts,
    UnrecoveredConflicts,
}

use Metric::*;

impl Metric {
    /// Every metric, in the order of report.json and cells.csv.
    pub const ALL: [Metric; 18] = [
        Tct,
        Rect,
        Unrecovered,
        CrashedSpells,
        Sr,
        Cr,
        OffRoad,
        Timeout,
        Reward,
        Slc,
        Comfortable,
        MedianTtc,
        NoApproach,
        ShortTerm,
        MedianTtcConflicts,
        NoConflict,
        RectConflicts,
        UnrecoveredConflicts,
    ];

    /// The key: the paper's own name for its metrics (TCT, SR, ...), ours for the rest.
    pub fn name(self) -> &'static str {
        match self {
            Tct => "TCT",
            Rect => "RECT",
            Unrecovered => "unrecovered",
            CrashedSpells => "crashed spells",
            Sr => "SR",
            Cr => "CR",
            OffRoad => "off-road",
            Timeout => "timeout",
            Reward => "Reward",
            Slc => "SLC",
            Comfortable => "Comfortable",
            MedianTtc => "Median-TTC",
            NoApproach => "no approach",
            ShortTerm => "short-term",
            MedianTtcConflicts => "Median-TTC (conflicts)",
            NoConflict => "no conflict",
            RectConflicts => "RECT (conflicts)",
            UnrecoveredConflicts => "unrecovered (conflicts)",
        }
    }

    /// The column header, with the unit.
    pub fn header(self) -> &'static str {
        match self {
            Tct => "TCT (s)",
            Rect => "RECT (s)",
            Unrecovered => "unrecovered spells (%)",
            CrashedSpells => "spells ending in a crash (%)",
            Sr => "SR (%)",
            Cr => "CR (%)",
            OffRoad => "off-road (%)",
            Timeout => "timeout (%)",
            Reward => "Reward",
            Slc => "SLC (%)",
            Comfortable => "Comfortable (%)",
            MedianTtc => "Median-TTC (s)",
            NoApproach => "no approaching neighbour (% of steps)",
            ShortTerm => "short-term share (% of steps)",
            MedianTtcConflicts => "median predicted TTC, conflict steps (s)",
            NoConflict => "no predicted conflict (% of steps)",
            RectConflicts => "RECT on predicted TTC (s)",
            UnrecoveredConflicts => "its unrecovered spells (%)",
        }
    }

    /// Decimals shown: 4 for the TTC times (RECT is often a few hundredths of a second), 1 for
    /// shares of spells and steps, 2 for the rest (as the paper's tables).
    pub fn decimals(self) -> usize {
        match self {
            Rect | MedianTtc | MedianTtcConflicts | RectConflicts => 4,
            Unrecovered | CrashedSpells | NoApproach | ShortTerm | NoConflict | UnrecoveredConflicts => 1,
            Tct | Sr | Cr | OffRoad | Timeout | Reward | Slc | Comfortable => 2,
        }
    }

    /// The metric's value in one run's metrics (`None`: not defined there, e.g. no spell).
    pub fn of(self, m: &Metrics) -> Option<f64> {
        match self {
            Tct => m.tct,
            Rect => m.rect,
            Unrecovered => m.rect_unrecovered,
            CrashedSpells => m.rect_crashed,
            Sr => Some(m.sr),
            Cr => Some(m.collision_rate),
            OffRoad => Some(m.off_road_rate),
            Timeout => Some(m.timeout_rate),
            Reward => Some(m.reward),
            Slc => Some(m.slc),
            Comfortable => m.comfortable,
            MedianTtc => m.median_ttc,
            NoApproach => m.no_approach,
            ShortTerm => m.short_share,
            MedianTtcConflicts => m.conflict_median_ttc,
            NoConflict => m.no_conflict,
            RectConflicts => m.conflict_rect,
            UnrecoveredConflicts => m.conflict_rect_unrecovered,
        }
    }

    /// What a paper metric hides, shown next to it: RECT its unrecovered spells, SR how the
    /// other episodes ended, Median-TTC the steps with no approaching neighbour.
    pub fn companions(self) -> &'static [Metric] {
        match self {
            Rect => &[Unrecovered],
            Sr => &[Cr, OffRoad, Timeout],
            MedianTtc => &[NoApproach],
            _ => &[],
        }
    }
}

impl fmt::Display for Metric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_metric_is_listed_once_with_its_own_name() {
        let names: std::collections::HashSet<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(names.len(), Metric::ALL.len());
        assert_eq!(Sr.to_string(), "SR");
        assert_eq!((Rect.header(), Rect.decimals()), ("RECT (s)", 4));
    }

    #[test]
    fn a_metric_reads_its_own_field() {
        // SR 75 % and CR 25 % of four episodes: each metric reads its field, not its neighbour's.
        let m = Metrics { sr: 75.0, collision_rate: 25.0, tct: None, ..Default::default() };
        assert_eq!(Sr.of(&m), Some(75.0));
        assert_eq!(Cr.of(&m), Some(25.0));
        assert_eq!(Tct.of(&m), None);
    }
}
