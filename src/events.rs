//! Run events: what happened at a time during a run, beyond the per-step numbers — the
//! scenario's failures starting and ending, each solver fallback, a divergence, an
//! interruption. Plain data: the simulation loop hands each event to every recorder (the MCAP
//! recorder writes them to `/events` as `foxglove.Log` messages, the event log keeps the first
//! few and the counts for the summary); this module knows nothing of recorders.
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
use serde::Serialize;

/// Severity, with the values of `foxglove.LogLevel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// detail for debugging
    Debug = 1,
    /// an expected change (a failure ending, an interruption)
    Info = 2,
    /// something the bank must compensate or that degraded a step (a failure, a fallback)
    Warning = 3,
    /// the run cannot go on (a divergence)
    Error = 4,
    /// the program cannot go on
    Fatal = 5,
}

/// Something that happened during a run. Borrowed data is valid only during the call.
#[derive(Debug, Clone, Copy)]
pub enum RunEvent<'a> {
    /// failure unit `unit` failed at `t`
    FailureStart {
        /// the time, s
        t: f64,
        /// the failure unit, 0-based
        unit: usize,
        /// its actuators, 0-based
        actuators: &'a [usize],
    },
    /// failure unit `unit` recovered at `t`
    FailureEnd {
        /// the time, s
        t: f64,
        /// the failure unit, 0-based
        unit: usize,
        /// its actuators, 0-based
        actuators: &'a [usize],
    },
    /// a QP solve of a compensator fell back (clip and re-fix) at the step at `t`
    Fallback {
        /// the step's time, s
        t: f64,
        /// which compensator, and how Clarabel ended
        record: FallbackRecord,
    },
    /// `count` further fallbacks at the step at `t`, beyond the ones reported individually
    FallbacksNotListed {
        /// the step's time, s
        t: f64,
        /// the fallbacks not reported one by one
        count: u32,
    },
    /// the run left a bound and stops
    Diverged {
        /// what left which bound, and when
        divergence: &'a Divergence,
    },
    /// a stop was requested (SIGINT/SIGTERM); the run stops with time `t` reached
    Interrupted {
        /// the time reached, s
        t: f64,
    },
}

impl RunEvent<'_> {
    /// When it happened, s of simulation time.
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

    /// How severe it is.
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
    /// when it happened, s of simulation time
    pub t: f64,
    /// how severe it is
    pub level: Level,
    /// its kind ([`RunEvent::kind`])
    pub kind: &'static str,
    /// its one-line message ([`RunEvent::message`])
    pub message: String,
}
