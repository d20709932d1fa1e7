//! Run events: what happened at a time during a run, beyond the per-step numbers — the
//! scenario's failures starting and ending, each solver fallback, a divergence, an
//! interruption. The loop hands each to every recorder ([`Recorder::event`]); the MCAP
//! recorder writes them to `/events` as `foxglove.Log` messages, and [`EventLog`] keeps the
//! first few (and the counts) for the summary.
//!
//! A fallback is reported by the bank in its [`StepStats`](crate::control::StepStats) as a
//! [`FallbackLog`](crate::control::FallbackLog): a fixed-capacity record of the step's first
//! [`FALLBACK_LOG_LEN`](crate::control::FALLBACK_LOG_LEN) fallbacks (pattern, Clarabel status,
//! iterations), so that reporting one allocates nothing; further fallbacks of the same step are
//! counted (`StepStats::fallbacks`) and reported as one [`RunEvent::FallbacksNotListed`].
//!
//! [`Recorder::event`]: crate::record::Recorder::event

use crate::control::FallbackRecord;
use crate::divergence::{short, Divergence};
use crate::record::{RecordError, Recorder, RunInfo, StepView};
use serde::Serialize;

/// Severity, with the values of `foxglove.LogLevel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    Debug = 1,
    Info = 2,
    Warning = 3,
    Error = 4,
    Fatal = 5,
}

/// Something that happened during a run. Borrowed data is valid only during the call.
#[derive(Debug, Clone, Copy)]
pub enum RunEvent<'a> {
    /// failure unit `unit` (0-based) failed at `t`; `actuators` 0-based
    FailureStart { t: f64, unit: usize, actuators: &'a [usize] },
    /// failure unit `unit` recovered at `t`
    FailureEnd { t: f64, unit: usize, actuators: &'a [usize] },
    /// a QP solve of a compensator fell back (clip and re-fix) at the step at `t`
    Fallback { t: f64, record: FallbackRecord },
    /// `count` further fallbacks at the step at `t`, beyond the ones reported individually
    FallbacksNotListed { t: f64, count: u32 },
    /// the run left a bound at `t` and stops
    Diverged { divergence: &'a Divergence },
    /// a stop was requested (SIGINT/SIGTERM); the run stops with time `t` reached
    Interrupted { t: f64 },
}

impl RunEvent<'_> {
    pub fn t(&self) -> f64 {
        match *self {
            RunEvent::FailureStart { t, .. }
            | RunEvent::FailureEnd { t, .. }
            | RunEvent::Fallback { t, .. }
            | RunEvent::FallbacksNotListed { t, .. }
            | RunEvent::Interrupted { t } => t,
            RunEvent::Diverged { divergence } => divergence.t,
        }
    }

    pub fn level(&self) -> Level {
        match self {
            RunEvent::FailureStart { .. } | RunEvent::Fallback { .. } | RunEvent::FallbacksNotListed { .. } => Level::Warning,
            RunEvent::FailureEnd { .. } | RunEvent::Interrupted { .. } => Level::Info,
            RunEvent::Diverged { .. } => Level::Error,
        }
    }

    /// The event's kind: `failure_start`, `failure_end`, `solver_fallback`, `diverged`,
    /// `interrupted` (the `name` of its `foxglove.Log` message).
    pub fn kind(&self) -> &'static str {
        match self {
            RunEvent::FailureStart { .. } => "failure_start",
            RunEvent::FailureEnd { .. } => "failure_end",
            RunEvent::Fallback { .. } | RunEvent::FallbacksNotListed { .. } => "solver_fallback",
            RunEvent::Diverged { .. } => "diverged",
            RunEvent::Interrupted { .. } => "interrupted",
        }
    }

    /// A one-line message (`patterns`: the bank's pattern names, as in `RunInfo::patterns`).
    pub fn message(&self, patterns: &[String]) -> String {
        let units = |unit: usize, actuators: &[usize]| {
            let names: Vec<String> = actuators.iter().map(|a| format!("u{}", a + 1)).collect();
            format!("unit {} ({})", unit + 1, names.join("+"))
        };
        match self {
            RunEvent::FailureStart { t, unit, actuators } => format!("t = {} s: {} failed", short(*t), units(*unit, actuators)),
            RunEvent::FailureEnd { t, unit, actuators } => format!("t = {} s: {} recovered", short(*t), units(*unit, actuators)),
            RunEvent::Fallback { t, record } => {
                let pattern = patterns
                    .get(record.pattern as usize)
                    .map_or_else(|| format!("#{}", record.pattern), Clone::clone);
                let status = record.status.map_or_else(|| "did not run".to_string(), |s| format!("{s:?}"));
                format!(
                    "t = {} s: QP of pattern {pattern} fell back to clip-and-refix (Clarabel status {status}, {} iterations)",
                    short(*t),
                    record.iterations
                )
            }
            RunEvent::FallbacksNotListed { t, count } => {
                format!("t = {} s: {count} more QP fallbacks at this step (counted, not listed)", short(*t))
            }
            RunEvent::Diverged { divergence } => divergence.to_string(),
            RunEvent::Interrupted { t } => format!("t = {} s: interrupted; the run stops here", short(*t)),
        }
    }
}

/// An event as the summary lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventEntry {
    pub t: f64,
    pub level: Level,
    pub kind: &'static str,
    pub message: String,
}

/// How many events the summary lists.
pub const SUMMARY_EVENTS: usize = 10;
/// How many solver fallbacks the summary lists (besides the first events).
pub const SUMMARY_FALLBACKS: usize = 5;

/// A recorder that keeps the first [`SUMMARY_EVENTS`] events and the first
/// [`SUMMARY_FALLBACKS`] solver fallbacks, and counts them all by kind.
/// Its storage is reserved at `begin`, so a run allocates only for the first few events.
#[derive(Debug, Default)]
pub struct EventLog {
    patterns: Vec<String>,
    pub first: Vec<EventEntry>,
    pub first_fallbacks: Vec<EventEntry>,
    pub failures: u64,
    pub fallbacks: u64,
    pub total: u64,
}

impl Recorder for EventLog {
    fn begin(&mut self, info: &RunInfo) -> Result<(), RecordError> {
        self.patterns = info.patterns.iter().map(|p| p.name.clone()).collect();
        self.first = Vec::with_capacity(SUMMARY_EVENTS);
        self.first_fallbacks = Vec::with_capacity(SUMMARY_FALLBACKS);
        Ok(())
    }
    fn step(&mut self, _: &StepView<'_>) -> Result<(), RecordError> {
        Ok(())
    }
    fn event(&mut self, e: &RunEvent<'_>) -> Result<(), RecordError> {
        self.total += 1;
        match e {
            RunEvent::FailureStart { .. } => self.failures += 1,
            RunEvent::Fallback { .. } => self.fallbacks += 1,
            RunEvent::FallbacksNotListed { count, .. } => self.fallbacks += u64::from(*count),
            _ => {}
        }
        let entry = || EventEntry {
            t: e.t(),
            level: e.level(),
            kind: e.kind(),
            message: e.message(&self.patterns),
        };
        let fallback = matches!(e, RunEvent::Fallback { .. } | RunEvent::FallbacksNotListed { .. });
        if fallback && self.first_fallbacks.len() < SUMMARY_FALLBACKS {
            self.first_fallbacks.push(entry());
        }
        if self.first.len() < SUMMARY_EVENTS {
            self.first.push(entry());
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}
