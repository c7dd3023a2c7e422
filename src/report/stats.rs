//! The report's statistics: mean, sample std and the 95% confidence interval by Student's t
//! over rounds, and the paired differences of two cells' rounds matched by seed.

use serde::Serialize;

/// The two-sided 95% quantile of Student's t, t_{0.975}(df), df = 1 .. 30 (the printed tables).
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
    2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
];

/// t_{0.975}(df): the table up to 30, beyond it the Cornish-Fisher expansion around z = 1.95996
/// (at df = 60 it gives 2.0003 against the exact 2.0003).
pub fn t975(df: usize) -> f64 {
    assert!(df >= 1, "a t interval needs at least one degree of freedom");
    if df <= 30 {
        return T975[df - 1];
    }
    let z: f64 = 1.959964;
    let n = df as f64;
    z + (z.powi(3) + z) / (4.0 * n) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
}

/// A metric over rounds (or a difference over pairs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// How many values (rounds with the metric defined).
    pub n: usize,
    pub mean: f64,
    /// Sample std (n - 1); None for one value.
    pub std: Option<f64>,
    /// The 95% interval's half-width, t_{0.975}(n - 1) * std / sqrt(n); None for one value.
    pub ci_half: Option<f64>,
}

impl Summary {
    /// None when there are no values.
    pub fn of(values: &[f64]) -> Option<Summary> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Some(Summary { n, mean, std: None, ci_half: None });
        }
        let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        Some(Summary { n, mean, std: Some(std), ci_half: Some(t975(n - 1) * std / (n as f64).sqrt()) })
    }
    pub fn ci(&self) -> Option<(f64, f64)> {
        self.ci_half.map(|h| (self.mean - h, self.mean + h))
    }
    /// Does the interval exclude 0 (a difference that is not noise at 95%)?
    pub fn excludes_zero(&self) -> bool {
        self.ci().is_some_and(|(lo, hi)| lo > 0.0 || hi < 0.0)
    }
    /// "12.34 ± 0.56", "12.34 (n = 1)"; `of_rounds` appends the n when fewer rounds than the
    /// cell's have the metric.
    pub fn show(&self, decimals: usize, signed: bool, of_rounds: usize) -> String {
        let m = if signed { format!("{:+.decimals$}", self.mean) } else { format!("{:.decimals$}", self.mean) };
        match self.ci_half {
            None => format!("{m} (n = 1)"),
            Some(h) if self.n < of_rounds => format!("{m} ± {h:.decimals$} (n = {})", self.n),
            Some(h) => format!("{m} ± {h:.decimals$}"),
        }
    }
}

/// Differences a - b over the seeds both have a value for (the pairs sorted by seed).
pub fn paired(a: &[(u64, Option<f64>)], b: &[(u64, Option<f64>)]) -> Vec<f64> {
    let mut pairs: Vec<(u64, f64)> = a
        .iter()
        .filter_map(|(s, x)| {
            let y = b.iter().find(|(t, _)| t == s)?.1?;
            Some((*s, (*x)? - y))
        })
        .collect();
    pairs.sort_by_key(|p| p.0);
    pairs.into_iter().map(|p| p.1).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_rounds_by_hand() {
        // 1, 2, 6: mean 3, squares 4 + 1 + 9 = 14, std sqrt(14 / 2) = 2.6458; half-width
        // 4.303 * 2.6458 / sqrt(3) = 6.5729.
        let s = Summary::of(&[1.0, 2.0, 6.0]).unwrap();
        assert_eq!((s.n, s.mean), (3, 3.0));
        assert!((s.std.unwrap() - 7f64.sqrt()).abs() < 1e-12);
        assert!((s.ci_half.unwrap() - 4.303 * 7f64.sqrt() / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.show(2, false, 3), "3.00 ± 6.57");
        assert_eq!(s.show(1, true, 4), "+3.0 ± 6.6 (n = 3)");
        assert!(!s.excludes_zero());
    }

    #[test]
    fn one_value_has_no_interval() {
        let s = Summary::of(&[4.5]).unwrap();
        assert_eq!((s.std, s.ci_half), (None, None));
        assert_eq!(s.show(2, false, 1), "4.50 (n = 1)");
        assert!(!s.excludes_zero());
        assert_eq!(Summary::of(&[]), None);
    }

    #[test]
    fn t_quantiles_table_and_expansion() {
        assert_eq!(t975(1), 12.706);
        assert_eq!(t975(30), 2.042);
        // Exact values: df 40: 2.0211, df 120: 1.9799.
        assert!((t975(40) - 2.0211).abs() < 5e-4, "{}", t975(40));
        assert!((t975(120) - 1.9799).abs() < 5e-4, "{}", t975(120));
    }

    #[test]
    fn pairs_match_seeds_and_skip_undefined_rounds() {
        // Seeds 1, 2, 3 against 2, 3, 1: pairs (1: 5 - 1), (2: 7 - 2), seed 3 undefined in a.
        let a = [(1, Some(5.0)), (2, Some(7.0)), (3, None)];
        let b = [(2, Some(2.0)), (3, Some(9.0)), (1, Some(1.0))];
        let d = paired(&a, &b);
        assert_eq!(d, vec![4.0, 5.0]);
        // 4, 5: mean 4.5, std 0.7071, half 12.706 * 0.7071 / 1.4142 = 6.353: includes 0.
        assert!(!Summary::of(&d).unwrap().excludes_zero());
        // 4, 5, 4.5: mean 4.5, std 0.5, half 4.303 * 0.5 / 1.732 = 1.242: excludes 0.
        assert!(Summary::of(&[4.0, 5.0, 4.5]).unwrap().excludes_zero());
    }
}
