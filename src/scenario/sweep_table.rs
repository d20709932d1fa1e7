//! The `[sweep]` table's types: as the file writes it ([`SweepSpec`], deserialized with the
//! rest of the file) and as validated ([`SweepConfig`], part of the scenario's configuration).
//! The validation itself is in [`super::sweep`], which needs the rest of the configuration;
//! keeping the types here lets the schema and the configuration hold them without a cycle.

use serde::Deserialize;
use std::collections::BTreeMap;

/// A range as the file gives it: one number, or `[low, high]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum RangeSpec {
    /// one number: always this value
    Fixed(f64),
    /// `[low, high]`: drawn uniformly (any other length is an error)
    Pair(Vec<f64>),
}

/// The kinds of failure signal a campaign draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepSignal {
    /// lock-in-place at a value drawn from `value`
    Constant,
    /// the actuator outputs zero
    Complete,
}

impl SweepSignal {
    /// Its name in the file and in the campaign's outputs.
    pub fn name(self) -> &'static str {
        match self {
            SweepSignal::Constant => "constant",
            SweepSignal::Complete => "complete",
        }
    }
}

/// `[sweep]` as deserialized.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// number of failure events per variant, whole numbers in 1..=100 (default 1)
    pub events: Option<RangeSpec>,
    /// most units failing at once, 1..=the bank's largest pattern (default that largest)
    pub max_units: Option<usize>,
    /// start of the first event, s, inside [0, duration) (default 10 % to 50 % of the duration)
    pub start: Option<RangeSpec>,
    /// how long an event lasts before its units recover, s, > 0 (default 10 % to 30 % of the
    /// duration)
    pub length: Option<RangeSpec>,
    /// from one event's recovery to the next event's start, s, ≥ 0 (default 5 % to 20 % of the
    /// duration)
    pub gap: Option<RangeSpec>,
    /// probability in [0, 1] that the last event does not recover (default 0)
    pub permanent_last: Option<f64>,
    /// signal kinds drawn from, `"constant"` and `"complete"` (default `["constant"]`)
    pub signals: Option<Vec<SweepSignal>>,
    /// value of a constant (lock-in-place) failure, in the actuator's unit (required with
    /// `constant`)
    pub value: Option<RangeSpec>,
    /// factor > 0 on every actuator limit (lower, upper, rate); needs `[limits]` (default 1)
    pub limit_scale: Option<RangeSpec>,
    /// `[sweep.parameters]`: numeric `[system]` keys and their ranges, in the keys' units;
    /// each end must be a value the system accepts (default none)
    #[serde(default)]
    pub parameters: BTreeMap<String, RangeSpec>,
}

/// A validated range, `lo <= hi`, both finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// the low end
    pub lo: f64,
    /// the high end
    pub hi: f64,
}

impl Range {
    /// The range of the single value `v`.
    pub fn fixed(v: f64) -> Self {
        Range { lo: v, hi: v }
    }
    /// The value at `u` in [0, 1): `lo + u (hi − lo)` (exactly `lo` for a fixed range).
    pub fn at(&self, u: f64) -> f64 {
        if self.lo == self.hi {
            self.lo
        } else {
            self.lo + u * (self.hi - self.lo)
        }
    }
}

/// `[sweep]`, validated against the rest of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// `events`: the least and most failure events per variant
    pub events: (usize, usize),
    /// `max_units`: most units failing at once
    pub max_units: usize,
    /// `start`: start of the first event, s
    pub start: Range,
    /// `length`: how long an event lasts, s
    pub length: Range,
    /// `gap`: from a recovery to the next event, s
    pub gap: Range,
    /// `permanent_last`: probability that the last event does not recover
    pub permanent_last: f64,
    /// `signals`: the signal kinds drawn from
    pub signals: Vec<SweepSignal>,
    /// `value`: the lock-in-place value, actuator units (0 without `constant`)
    pub value: Range,
    /// `limit_scale`: the factor on every actuator limit
    pub limit_scale: Range,
    /// `[system]` key → range, in key order
    pub parameters: Vec<(String, Range)>,
    /// the bank's admissible patterns a variant may fail, as 0-based unit sets (in bank order)
    pub patterns: Vec<Vec<usize>>,
}
