//! The paper's Tables 1-5 (baselines/paper/*.csv, embedded), which of our cells each table
//! holds, and which paper row a cell of ours corresponds to.

use std::collections::BTreeMap;

use super::Metric;

const PAPER: &[(u32, &str)] = &[
    (1, include_str!("../../baselines/paper/table1.csv")),
    (2, include_str!("../../baselines/paper/table2.csv")),
    (3, include_str!("../../baselines/paper/table3.csv")),
    (4, include_str!("../../baselines/paper/table4.csv")),
    (5, include_str!("../../baselines/paper/table5.csv")),
];

/// The paper's published values: (table, row number, metric) -> (mean, std), and the method
/// name of each (table, row number).
pub struct Paper {
    pub cells: BTreeMap<(u32, String, String), (f64, f64)>,
    pub rows: BTreeMap<(u32, String), String>,
}

impl Paper {
    pub fn load() -> Paper {
        let mut cells = BTreeMap::new();
        let mut rows = BTreeMap::new();
        for (t, text) in PAPER {
            for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
                // table,scene,no,method,metric,mean,std (the method may be quoted and hold commas)
                let mut front = line.splitn(4, ',');
                let (_table, _scene, no, rest) =
                    (front.next(), front.next(), front.next().unwrap_or("").to_string(), front.next().unwrap_or(""));
                let mut back: Vec<&str> = rest.rsplitn(4, ',').collect();
                back.reverse();
                if back.len() < 4 {
                    continue;
                }
                let (method, metric) = (back[0].trim_matches('"').to_string(), back[1].to_string());
                cells.insert(
                    (*t, no.clone(), metric),
                    (back[2].parse().unwrap_or(f64::NAN), back[3].parse().unwrap_or(f64::NAN)),
                );
                rows.insert((*t, no), method);
            }
        }
        Paper { cells, rows }
    }

    /// The rows of a table in the paper's order: (row number, method).
    pub fn rows_of(&self, table: u32) -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> =
            self.rows.iter().filter(|((t, _), _)| *t == table).map(|((_, no), m)| (no.clone(), m.clone())).collect();
        v.sort_by_key(|(no, _)| no.parse::<u32>().unwrap_or(u32::MAX));
        v
    }

    pub fn value(&self, table: u32, row: &str, metric: Metric) -> Option<(f64, f64)> {
        self.cells.get(&(table, row.to_string(), metric.name().to_string())).copied()
    }
}

/// One of the paper's tables.
pub struct TableDef {
    pub number: u32,
    pub scene: &'static str,
    pub title: &'static str,
    /// The paper's metrics, in its order.
    pub metrics: &'static [Metric],
}

const ALL: &[Metric] =
    &[Metric::Tct, Metric::Rect, Metric::Sr, Metric::Reward, Metric::Slc, Metric::Comfortable, Metric::MedianTtc];

pub const TABLES: &[TableDef] = &[
    TableDef {
        number: 1,
        scene: "A",
        title: "Table 1: ablations on scene A",
        metrics: &[Metric::Tct, Metric::Sr, Metric::Reward, Metric::Slc, Metric::Comfortable],
    },
    TableDef {
        number: 2,
        scene: "B",
        title: "Table 2: ablations on scene B",
        metrics: &[Metric::Tct, Metric::Sr, Metric::Reward, Metric::Slc, Metric::Comfortable],
    },
    TableDef { number: 3, scene: "B", title: "Table 3: comparison on scene B", metrics: ALL },
    TableDef { number: 4, scene: "C", title: "Table 4: comparison on scene C", metrics: ALL },
    TableDef { number: 5, scene: "stress", title: "Table 5: stress test, 6 intersections", metrics: ALL },
];

pub const FULL: &str = "combo-01-full";
/// Our FNI-RL (`crate::baselines::fni_rl`), trained here: it sits on the paper's FNI-RL row.
pub const FNI_RL: &str = crate::baselines::fni_rl::METHOD;

/// Does a cell of ours (scene, method) belong in the table? Tables 1-2: the ablation combos;
/// Tables 3-5: FULL and the comparators (the scripted drivers).
pub fn holds(t: &TableDef, scene: &str, method: &str) -> bool {
    if !scene.eq_ignore_ascii_case(t.scene) {
        return false;
    }
    let combo = method.starts_with("combo-");
    if t.number <= 2 {
        combo
    } else {
        !combo || method == FULL
    }
}

/// The paper row our method corresponds to in a table: the combos' own rows in Tables 1-2,
/// FULL on "Brain-SAD (Ours)" and our FNI-RL on the paper's FNI-RL in Tables 3-5. Every other
/// method (the scripted drivers, SAC-Lag) has no paper row.
pub fn paper_row(table: u32, method: &str) -> Option<String> {
    match table {
        1 | 2 => method
            .strip_prefix("combo-")
            .and_then(|r| r.get(..2))
            .and_then(|n| n.parse::<u32>().ok())
            .map(|n| n.to_string()),
        3 | 4 if method == FULL => Some("15".into()),
        5 if method == FULL => Some("4".into()),
        3 | 4 if method == FNI_RL => Some("11".into()),
        5 if method == FNI_RL => Some("2".into()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_tables_parse_and_full_maps_to_the_papers_own_row() {
        let p = Paper::load();
        assert_eq!(p.value(1, "1", Metric::Tct), Some((28.50, 0.10)));
        assert_eq!(p.rows_of(1).len(), 10);
        assert_eq!(p.rows.get(&(3, "15".to_string())).map(String::as_str), Some("Brain-SAD (Ours)"));
        assert_eq!(paper_row(3, FULL).as_deref(), Some("15"));
        assert_eq!(paper_row(1, "combo-08-short-only").as_deref(), Some("8"));
        // Our FNI-RL sits on the paper's FNI-RL row of each comparison table; SAC-Lag on none.
        for t in [3, 4, 5] {
            let row = paper_row(t, FNI_RL).unwrap();
            assert_eq!(p.rows.get(&(t, row)).map(String::as_str), Some("FNI-RL"), "table {t}");
            assert_eq!(paper_row(t, "sac-lag"), None);
        }
        assert!(
            holds(&TABLES[2], "B", "scripted-idm")
                && !holds(&TABLES[0], "A", "scripted-idm")
                && !holds(&TABLES[2], "B", "combo-05-long-only")
        );
    }
}
