//! One run of a campaign or a limit sweep and the record of how it ended.
//!
//! A campaign row ([`super::row::Row`]) and a limit-sweep point
//! ([`super::limit_sweep::Point`]) say the same things about their run: its
//! [`RunStatus`], whether every segment settles, the tracking error and the saturation. Both
//! hold one [`RunOutcome`], filled in one place ([`RunOutcome::of`]) from the run's metrics
//! summary or from why it stopped.
//!
//! A run that a stop request (the binary's SIGINT/SIGTERM handler, or any stop flag given to the library) cut
//! short is `interrupted`, not `failed`: it says nothing about the controller, so it has no
//! metrics, is left out of every statistic and worst case, and a resumed campaign runs it
//! again. [`RunCounts`] counts a campaign's or a limit sweep's runs by how they ended
//! (including the runs never started); [`SweepStatus`] says whether all of them ran.
//!
//! A segment *settles* when its `settling_time_s` is not null and at most 90 % of the
//! segment's length: the error is inside its band (5 % of the segment's peak, or 1e-3) over at
//! least the segment's last 10 %. A run settles when every segment does.

use crate::control::AllocationMode;
use crate::metrics::{Segment, Summary};
use crate::outcome::Status;
use crate::record::Recorder;
use crate::runner::RunOptions;
use crate::scenario::{Overrides, Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use std::sync::atomic::AtomicBool;

/// How a run of a campaign ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// the run reached its end
    Ok,
    /// the run itself failed: it diverged, the plant refused its state, or the variant does
    /// not build (`error` says why)
    Failed,
    /// a stop was requested while the run was going (`error` says when)
    Interrupted,
}

impl RunStatus {
    /// The word in `runs.csv` and `runs.json`.
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Ok => "ok",
            RunStatus::Failed => "failed",
            RunStatus::Interrupted => "interrupted",
        }
    }

    /// Whether the run ended on its own (ok or failed), so that its row stands.
    pub fn completed(self) -> bool {
        self != RunStatus::Interrupted
    }
}

/// Whether every run of a campaign or limit sweep ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepStatus {
    /// every run completed (ok or failed)
    Completed,
    /// a stop was requested: some runs were interrupted or never started
    Interrupted,
}

/// A campaign's or a limit sweep's runs counted by how they ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunCounts {
    /// every run it has (draws × allocations; factors × allocations)
    pub runs: usize,
    /// runs that reached their end
    pub done: usize,
    /// runs that failed
    pub failed: usize,
    /// runs cut short by a stop request
    pub interrupted: usize,
    /// runs never started
    pub not_started: usize,
}

impl RunCounts {
    /// The counts of `runs` runs of which these statuses are known (the rest never started).
    pub fn of(runs: usize, statuses: impl IntoIterator<Item = RunStatus>) -> Self {
        let mut c = RunCounts {
            runs,
            done: 0,
            failed: 0,
            interrupted: 0,
            not_started: 0,
        };
        for s in statuses {
            match s {
                RunStatus::Ok => c.done += 1,
                RunStatus::Failed => c.failed += 1,
                RunStatus::Interrupted => c.interrupted += 1,
            }
        }
        c.not_started = runs.saturating_sub(c.done + c.failed + c.interrupted);
        c
    }

    /// Completed when every run completed.
    pub fn status(&self) -> SweepStatus {
        if self.done + self.failed == self.runs {
            SweepStatus::Completed
        } else {
            SweepStatus::Interrupted
        }
    }

    /// `status: interrupted — 3 done, 1 failed, 2 interrupted, 10 not started of 16 runs`.
    pub fn line(&self) -> String {
        match self.status() {
            SweepStatus::Completed => format!("status: completed — {} done, {} failed", self.done, self.failed),
            SweepStatus::Interrupted => format!(
                "status: interrupted — {} done, {} failed, {} interrupted, {} not started of {} runs",
                self.done, self.failed, self.interrupted, self.not_started, self.runs
            ),
        }
    }
}

/// Why a run produced no summary.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// the text of a drawn variant is not a valid scenario
    #[error("drawn variant is not a valid scenario: {0}")]
    InvalidVariant(ScenarioError),
    /// the scenario with its limits scaled is not a valid scenario
    #[error(transparent)]
    InvalidScaled(ScenarioError),
    /// the scenario does not build (its plant, its bank)
    #[error(transparent)]
    Build(ScenarioError),
    /// the run diverged (`message` says where and what)
    #[error("{path} ({mode}): {message}")]
    Diverged {
        /// the scenario's path
        path: String,
        /// the allocation it ran with
        mode: AllocationMode,
        /// the divergence
        message: String,
    },
    /// a stop was requested before the run's end
    #[error("{path} ({mode}): interrupted at t = {t_s:.3} s")]
    Interrupted {
        /// the scenario's path
        path: String,
        /// the allocation it ran with
        mode: AllocationMode,
        /// the simulation time reached, s
        t_s: f64,
    },
    /// the run could not go on (the plant refused its state, a recorder failed)
    #[error(transparent)]
    Failed(Box<crate::runner::RunError>),
}

impl RunError {
    /// Whether the run was stopped by a request rather than failing.
    pub fn is_interrupted(&self) -> bool {
        matches!(self, RunError::Interrupted { .. })
    }
}

/// How one run ended: its status and summary metrics (`None` where the run has none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    /// `ok`, `failed` or `interrupted` (`error` says why and when)
    pub status: RunStatus,
    /// every segment settles (false for a failed or interrupted run)
    pub settled: bool,
    /// segments of the run (between failure events)
    pub segments: usize,
    /// segments that settle
    pub segments_settled: usize,
    /// RMS of the tracking error norm over the run
    pub rms: Option<f64>,
    /// peak of the tracking error norm
    pub peak: Option<f64>,
    /// the tracking error norm at the last step
    #[serde(rename = "final")]
    pub last: Option<f64>,
    /// the largest over segments of (peak over the segment's last 10 %) / (segment peak)
    pub worst_tail_ratio: Option<f64>,
    /// the longest settling time over segments (null when a segment does not settle)
    pub max_settling_time_s: Option<f64>,
    /// share of steps at which the plant clipped a healthy command
    pub saturation_fraction: Option<f64>,
    /// share of steps with a healthy actuator at a limit
    pub limit_fraction: Option<f64>,
    /// RMS of the generalized force lost to clipping
    pub force_error_rms: Option<f64>,
    /// QP solves that fell back
    pub solver_fallbacks: Option<u64>,
    /// every estimate stayed in its box
    pub estimates_inside_boxes: Option<bool>,
    /// why and when a run that did not reach its end stopped
    pub error: Option<String>,
}

/// Whether a segment of a summary settles (see the [module docs](self)).
pub fn segment_settles(g: &Segment) -> bool {
    g.settling_time_s.is_some_and(|t| t <= 0.9 * (g.end_s - g.start_s))
}

impl RunOutcome {
    /// The outcome of a run that returned `result`.
    pub fn of(result: Result<Summary, RunError>) -> Self {
        let mut o = RunOutcome {
            status: RunStatus::Ok,
            settled: false,
            segments: 0,
            segments_settled: 0,
            rms: None,
            peak: None,
            last: None,
            worst_tail_ratio: None,
            max_settling_time_s: None,
            saturation_fraction: None,
            limit_fraction: None,
            force_error_rms: None,
            solver_fallbacks: None,
            estimates_inside_boxes: None,
            error: None,
        };
        match result {
            Err(e) => {
                o.status = if e.is_interrupted() {
                    RunStatus::Interrupted
                } else {
                    RunStatus::Failed
                };
                o.error = Some(e.to_string());
            }
            Ok(s) => {
                o.segments = s.segments.len();
                o.segments_settled = s.segments.iter().filter(|g| segment_settles(g)).count();
                o.settled = o.segments_settled == o.segments;
                o.rms = Some(s.tracking.rms);
                o.peak = Some(s.tracking.peak);
                o.last = Some(s.tracking.last);
                o.worst_tail_ratio = Some(
                    s.segments
                        .iter()
                        .map(|g| if g.peak > 0.0 { g.tail_peak / g.peak } else { 0.0 })
                        .fold(0.0, f64::max),
                );
                o.max_settling_time_s = s
                    .segments
                    .iter()
                    .map(|g| g.settling_time_s)
                    .try_fold(0.0f64, |acc, t| t.map(|t| acc.max(t)));
                o.saturation_fraction = Some(s.saturation_fraction);
                o.limit_fraction = Some(s.limit_fraction);
                o.force_error_rms = Some(s.force_error_rms);
                o.solver_fallbacks = Some(s.solver_fallbacks);
                o.estimates_inside_boxes = Some(s.estimates_inside_boxes);
            }
        }
        o
    }
}

/// Runs one configuration of a scenario through [`crate::run`] (metrics only, plus `extra`
/// observers) until its end or until `stop` is set, and returns its summary, or why it has
/// none: a diverged or interrupted run's metrics are not a campaign's.
pub fn run_metrics(sc: &Scenario, ov: Overrides, extra: &mut [&mut dyn Recorder], stop: &AtomicBool) -> Result<Summary, RunError> {
    let mut options = RunOptions {
        allocation: ov.allocation,
        solver: ov.solver,
        ..RunOptions::default()
    }
    .stop_flag(stop);
    for r in extra.iter_mut() {
        options = options.observe(&mut **r);
    }
    let report = crate::runner::run(sc, options).map_err(|e| match e {
        crate::runner::RunError::Scenario(e) => RunError::Build(e),
        failed => RunError::Failed(Box::new(failed)),
    })?;
    let (path, mode) = (sc.path.clone(), sc.mode(ov));
    match report.status {
        Status::Completed => Ok(report.summary),
        Status::Diverged => Err(RunError::Diverged {
            path,
            mode,
            message: report.stop.map_or_else(|| "diverged".into(), |s| s.message),
        }),
        Status::Interrupted => Err(RunError::Interrupted {
            path,
            mode,
            t_s: report.stop.map_or(report.summary.sim_time_s, |s| s.t_s),
        }),
    }
}
