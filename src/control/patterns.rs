//! Failure patterns of the bank: which units the controller believes may have failed.
//!
//! A pattern is admissible only if the columns of B that remain have rank n (thesis
//! Assumption 3.1 / 6.1). For a state-dependent B the rank is checked at the initial state.

use crate::failures::FailureUnits;
use nalgebra::DMatrix;

/// How the scenario lists the bank.
#[derive(Debug, Clone, PartialEq)]
pub enum PatternSpec {
    /// explicit list of failed-unit sets (0-based units)
    Explicit(Vec<Vec<usize>>),
    /// "no failure" plus every set of up to k failed units
    UpTo(usize),
}

/// One failure pattern of the bank: the units the controller believes failed, and the
/// failed and healthy actuators they give.
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    /// "none", "u1", "u1+u3", … (1-based actuator numbers; units of several actuators list them all)
    pub name: String,
    /// the failed units (0-based), sorted and distinct
    pub failed_units: Vec<usize>,
    /// failed actuators, ascending
    pub failed: Vec<usize>,
    /// healthy actuators, ascending
    pub healthy: Vec<usize>,
    /// position of this pattern in the bank's list (explicit list, or `up_to`'s enumeration),
    /// counting the patterns left out
    pub spec_index: usize,
}

fn rank(b: &DMatrix<f64>) -> usize {
    if b.ncols() == 0 {
        return 0;
    }
    let sv = b.clone().svd(false, false).singular_values;
    let max = sv.max();
    sv.iter().filter(|&&s| s > 1e-9 * max.max(1e-300)).count()
}

fn combinations(n: usize, k: usize, start: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
    if cur.len() == k {
        out.push(cur.clone());
        return;
    }
    for u in start..n {
        cur.push(u);
        combinations(n, k, u + 1, cur, out);
        cur.pop();
    }
}

/// Builds the bank's patterns from unit sets that are sorted and distinct (the scenario
/// normalizes an explicit list; `up_to` enumerates them so). Returns the admissible patterns
/// and one message per pattern left out (rank deficient).
pub fn build_patterns(spec: &PatternSpec, units: &FailureUnits, b: &DMatrix<f64>) -> (Vec<Pattern>, Vec<String>) {
    let (n, m) = b.shape();
    let sets: Vec<Vec<usize>> = match spec {
        PatternSpec::Explicit(list) => list.clone(),
        PatternSpec::UpTo(k) => {
            let mut out = Vec::new();
            for size in 0..=(*k).min(units.len()) {
                combinations(units.len(), size, 0, &mut Vec::new(), &mut out);
            }
            out
        }
    };
    let mut patterns: Vec<Pattern> = Vec::new();
    let mut left_out = Vec::new();
    for (spec_index, set) in sets.into_iter().enumerate() {
        debug_assert!(set.windows(2).all(|w| w[0] < w[1]), "unit sets are sorted and distinct");
        let mut failed: Vec<usize> = set.iter().flat_map(|&u| units.actuators(u).iter().copied()).collect();
        failed.sort_unstable();
        let healthy: Vec<usize> = (0..m).filter(|j| !failed.contains(j)).collect();
        let name = if failed.is_empty() {
            "none".to_string()
        } else {
            failed.iter().map(|j| format!("u{}", j + 1)).collect::<Vec<_>>().join("+")
        };
        let sub = b.select_columns(healthy.iter());
        let r = rank(&sub);
        if r < n {
            left_out.push(format!(
                "pattern {name} left out: the remaining actuators' columns of B have rank {r} < {n} (Assumption 3.1), so no allocation can deliver every force"
            ));
            continue;
        }
        patterns.push(Pattern {
            name,
            failed_units: set,
            failed,
            healthy,
            spec_index,
        });
    }
    (patterns, left_out)
}
