//! The `[sweep]` table: the ranges `afc sweep` draws a campaign's variants from.
//!
//! A drawn variant replaces the scenario's `[[failure]]` list by `events` failure events in
//! sequence: the first starts at a time drawn from `start`; each event fails the units of one
//! of the bank's admissible (non-empty) patterns of at most `max_units` units at once, lasts a
//! time drawn from `length` and then recovers (the last event instead stays failed to the end
//! with probability `permanent_last`); the next event starts a time drawn from `gap` after the
//! previous one recovered. Events that would start at or after the end of the run are not
//! placed. Each failed unit outputs a signal of a kind drawn from `signals` (`constant`: a
//! value drawn from `value`; `complete`: zero). The `[system]` keys named in
//! `[sweep.parameters]` are drawn from their ranges, and every actuator limit (lower, upper
//! and rate) is multiplied by a factor drawn from `limit_scale`.
//!
//! Every range is `[low, high]` (drawn uniformly) or a single number (fixed). Checked here,
//! like every other table: unknown keys, wrong types, empty or reversed ranges, times outside
//! the run, parameters the system does not have or rejects, a limit scale on a scenario
//! without limits.

use super::config::ScenarioConfig;
use super::locate::Locator;
use super::schema::ScenarioFile;
pub use super::sweep_table::{Range, RangeSpec, SweepConfig, SweepSignal, SweepSpec};
use super::ScenarioError;

fn range(loc: &Locator, path: &str, r: &RangeSpec) -> Result<Range, ScenarioError> {
    let (lo, hi) = match r {
        RangeSpec::Fixed(v) => (*v, *v),
        RangeSpec::Pair(v) if v.len() == 2 => (v[0], v[1]),
        RangeSpec::Pair(v) => {
            return Err(loc.error(
                path,
                format!("expected a number or a range [low, high] of 2 numbers, got {} numbers", v.len()),
            ))
        }
    };
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(loc.error(
            path,
            format!("expected a range [low, high] with finite low <= high, got [{lo}, {hi}]"),
        ));
    }
    Ok(Range { lo, hi })
}

fn opt_range(loc: &Locator, path: &str, r: &Option<RangeSpec>, default: Range) -> Result<Range, ScenarioError> {
    r.as_ref().map_or(Ok(default), |r| range(loc, path, r))
}

/// Validates `[sweep]` (if present) against the validated rest of the scenario.
pub fn validate(f: &ScenarioFile, raw: &toml::Table, loc: &Locator, cfg: &ScenarioConfig) -> Result<Option<SweepConfig>, ScenarioError> {
    let Some(s) = &f.sweep else { return Ok(None) };
    let d = cfg.timing.duration;
    let events = match &s.events {
        None => (1, 1),
        Some(r) => {
            let r = range(loc, "sweep.events", r)?;
            if r.lo < 1.0 || r.lo.fract() != 0.0 || r.hi.fract() != 0.0 || r.hi > 100.0 {
                return Err(loc.error(
                    "sweep.events",
                    format!("expected whole numbers of failure events in 1..=100, got [{}, {}]", r.lo, r.hi),
                ));
            }
            (r.lo as usize, r.hi as usize)
        }
    };
    let largest = cfg.patterns.iter().map(|p| p.failed_units.len()).max().unwrap_or(0);
    if largest == 0 {
        return Err(loc.error(
            "sweep",
            "the bank has no pattern with a failed unit; a campaign draws its failures among the bank's patterns",
        ));
    }
    let max_units = match s.max_units {
        None => largest,
        Some(k) if (1..=largest).contains(&k) => k,
        Some(k) => {
            return Err(loc.error(
                "sweep.max_units",
                format!("expected 1..={largest} (the bank's largest pattern fails {largest} units), got {k}"),
            ))
        }
    };
    let patterns: Vec<Vec<usize>> = cfg
        .patterns
        .iter()
        .filter(|p| !p.failed_units.is_empty() && p.failed_units.len() <= max_units)
        .map(|p| p.failed_units.clone())
        .collect();
    let start = opt_range(loc, "sweep.start", &s.start, Range { lo: 0.1 * d, hi: 0.5 * d })?;
    if !(start.lo >= 0.0 && start.hi < d) {
        return Err(loc.error(
            "sweep.start",
            format!(
                "expected times in [0, {d}) s (the run's duration), got [{}, {}]",
                start.lo, start.hi
            ),
        ));
    }
    let length = opt_range(loc, "sweep.length", &s.length, Range { lo: 0.1 * d, hi: 0.3 * d })?;
    if !(length.lo > 0.0) {
        return Err(loc.error(
            "sweep.length",
            format!("expected positive durations in s, got [{}, {}]", length.lo, length.hi),
        ));
    }
    let gap = opt_range(loc, "sweep.gap", &s.gap, Range { lo: 0.05 * d, hi: 0.2 * d })?;
    if !(gap.lo >= 0.0) {
        return Err(loc.error("sweep.gap", format!("expected durations >= 0 s, got [{}, {}]", gap.lo, gap.hi)));
    }
    let permanent_last = s.permanent_last.unwrap_or(0.0);
    if !(0.0..=1.0).contains(&permanent_last) {
        return Err(loc.error(
            "sweep.permanent_last",
            format!("expected a probability in [0, 1], got {permanent_last}"),
        ));
    }
    let signals = s.signals.clone().unwrap_or_else(|| vec![SweepSignal::Constant]);
    if signals.is_empty() {
        return Err(loc.error("sweep.signals", "expected at least one of \"constant\", \"complete\""));
    }
    let value =
        match (&s.value, signals.contains(&SweepSignal::Constant)) {
            (Some(r), _) => range(loc, "sweep.value", r)?,
            (None, false) => Range::fixed(0.0),
            (None, true) => return Err(loc.error(
                "sweep",
                "a campaign with \"constant\" failures needs `value`: the range [low, high] of the locked values, in the actuator's unit",
            )),
        };
    let limit_scale = opt_range(loc, "sweep.limit_scale", &s.limit_scale, Range::fixed(1.0))?;
    if !(limit_scale.lo > 0.0) {
        return Err(loc.error(
            "sweep.limit_scale",
            format!("expected positive factors, got [{}, {}]", limit_scale.lo, limit_scale.hi),
        ));
    }
    if limit_scale != Range::fixed(1.0) && !cfg.limits.any() {
        return Err(loc.error(
            "sweep.limit_scale",
            "the scenario has no actuator limits to scale; add a [limits] table or remove limit_scale",
        ));
    }
    let empty = toml::Table::new();
    let system = raw.get("system").and_then(|s| s.as_table()).unwrap_or(&empty);
    let mut parameters = Vec::new();
    for (key, r) in &s.parameters {
        let path = format!("sweep.parameters.{key}");
        let r = range(loc, &path, r)?;
        for v in [r.lo, r.hi] {
            check_parameter(system, key, v).map_err(|why| loc.error(&path, why))?;
        }
        parameters.push((key.clone(), r));
    }
    Ok(Some(SweepConfig {
        events,
        max_units,
        start,
        length,
        gap,
        permanent_last,
        signals,
        value,
        limit_scale,
        parameters,
        patterns,
    }))
}

/// Whether `[system] key = v` makes a system the plant accepts; the reason if not. `system`
/// is the file's `[system]` table as written: the same deserializer and the same plant checks
/// as the scenario itself.
fn check_parameter(system: &toml::Table, key: &str, v: f64) -> Result<(), String> {
    if key == "kind" {
        return Err("expected a numeric [system] key; `kind` is not a number to draw".into());
    }
    let kind = system.get("kind").and_then(|k| k.as_str()).unwrap_or("?").to_string();
    let mut table = system.clone();
    table.insert(key.to_string(), toml::Value::Float(v));
    let spec: super::schema::SystemSpec = table.try_into().map_err(|e: toml::de::Error| {
        let m = e.message().trim().replace('\n', " ");
        if m.starts_with("unknown field") {
            format!("system {kind} has no parameter `{key}`; {m}")
        } else {
            format!("expected a numeric [system] key of system {kind}: {m}")
        }
    })?;
    let plant = spec.plant().map_err(|e| e.to_string())?;
    plant.check_parameters().map_err(|e| e.to_string())
}
