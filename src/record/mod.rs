//! Recorders observe a run: the simulation loop hands each one a [`RunInfo`] once, a
//! [`StepView`] at every control step, and calls `finish` at the end. Recorders never change
//! the run.
//!
//! # The file recorders
//!
//! The MCAP log ([`mcap`]), the CSV table ([`csv`]) and the SVG figure ([`svg`]) are one
//! machinery with three formats:
//!
//! * [`FileRecorder`] (`session.rs`) is the life cycle every file recorder has: `begin` once,
//!   steps, `finish` once; any error discards the output and makes every later call fail. It
//!   checks the run once at `begin` and each step with [`StepShape`] ([the
//!   checks](#the-checks)), decimates the steps ([decimation](#decimation)) and keeps a copy of
//!   the last step seen, so that the final step of the run is always written.
//! * `file.rs` is the atomic output file: a temporary file next to the target, synced and
//!   renamed onto it by a successful `finish` (the directory synced too); on any error, and
//!   when the recorder is dropped unfinished, the temporary file is removed. A half-written
//!   file never appears at the target path, and an existing file there is replaced only by a
//!   complete one.
//! * a format (`McapFormat`, `CsvFormat`, `SvgFormat`) only turns the steps it is handed
//!   into its bytes.
//!
//! # Decimation
//!
//! With sample period T_s (from [`RunInfo`]) and record period T_r, every N-th control step
//! is written, N = max(1, round(T_r / T_s)), counted in whole steps (so no float drift):
//! step 0 (the first step seen), then each step at least N steps after the last one
//! written. The final step of the run is always written too, even if it falls between.
//!
//! # The checks
//!
//! Every step, written or skipped by decimation, is checked for its shape
//! ([`StepShape::check_lengths`]: every slice has the size the run's [`RunInfo`] fixes, the
//! time is finite); every step that is written (the final one too) is also checked for its
//! values ([`StepShape::check_finite`]: every number is finite), before a byte of it is
//! written. So no file ever holds a non-finite number. A failure names the field and the time;
//! a non-finite value in the simulation is a bug upstream (the loop stops on one before it
//! reaches a recorder, see [`crate::divergence`]), and no recorder ever writes a sentinel for
//! one.

pub mod csv;
pub mod event_log;
pub mod mcap;
pub mod plot;
pub mod svg;

mod check;
mod file;
mod session;

#[cfg(test)]
mod fixtures;

use std::fmt;
use std::path::PathBuf;

pub use check::{RunProblem, StepFault, StepShape};
pub use event_log::EventLog;
pub use file::{open_temp_files, remove_stale_temp_files, remove_temp_files, temp_file_pid};

/// Writes `bytes` to `path` atomically (a temporary file next to it, synced and renamed onto
/// it): a half-written file never appears at `path`. For outputs that are not recorders
/// (campaign tables, redrawn figures).
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), RecordError> {
    let mut f = file::OutputFile::create(path)?;
    f.put(bytes)?;
    f.commit()
}
pub use session::FileRecorder;

use crate::control::{AllocationMode, PatternView, StepStats};
use crate::events::RunEvent;
use crate::plants::PhysicalUnits;

/// What a recorder learns once, before the first step.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// scenario name (the file stem)
    pub scenario: String,
    /// the scenario file's text, stored as an attachment
    pub scenario_text: String,
    /// e.g. "platform_ch6"
    pub system: String,
    pub allocation: AllocationMode,
    /// "backstepping" or "slotine_li"
    pub family: String,
    /// names of the controlled outputs, e.g. ["h", "theta"]
    pub output_names: Vec<String>,
    /// the plant's units of the outputs (in the order of `output_names`) and of the efforts,
    /// for the figures' labels
    pub physical_units: PhysicalUnits,
    /// number of actuators m
    pub actuators: usize,
    /// number of unknown plant parameters p (0 for backstepping)
    pub params: usize,
    /// number of basis functions per failed actuator
    pub basis_len: usize,
    pub patterns: Vec<PatternInfo>,
    pub sample_period: f64,
    pub duration: f64,
    /// flat key/value parameters stored as MCAP metadata
    pub parameters: Vec<(String, String)>,
}

#[derive(Debug, Clone)]
pub struct PatternInfo {
    pub name: String,
    /// 0-based actuator indices
    pub healthy: Vec<usize>,
    pub failed: Vec<usize>,
}

/// Everything observable at one control step. Slices are valid only during the call.
#[derive(Debug, Clone, Copy)]
pub struct StepView<'a> {
    pub step: u64,
    /// simulation time, seconds from 0
    pub t: f64,
    pub output: &'a [f64],
    pub reference: &'a [f64],
    /// output − reference
    pub error: &'a [f64],
    /// ‖output − reference‖₂
    pub error_norm: f64,
    /// the bank's total command τ_c (m)
    pub command: &'a [f64],
    /// what reached the plant (m): saturated command on healthy actuators, failure value on failed ones
    pub applied: &'a [f64],
    /// σ_j: actuator j has failed
    pub failed: &'a [bool],
    /// whether the plant clipped a healthy actuator's command at this step
    pub clipped: bool,
    /// ‖B (τ_applied − τ_command)‖ over healthy actuators
    pub force_error: f64,
    /// what the bank's step cost and did: allocation time, QP / Clarabel solves, fallbacks, pinned rows
    pub stats: StepStats,
    pub patterns: &'a [PatternView<'a>],
}

/// An observer of a run.
pub trait Recorder {
    fn begin(&mut self, info: &RunInfo) -> Result<(), RecordError>;
    fn step(&mut self, view: &StepView<'_>) -> Result<(), RecordError>;
    /// Something happened at a time ([`RunEvent`]: a failure starting or ending, a solver
    /// fallback, a divergence, an interruption); between `begin` and `finish`, after the step
    /// it belongs to. Ignored unless the recorder keeps events.
    fn event(&mut self, _event: &RunEvent<'_>) -> Result<(), RecordError> {
        Ok(())
    }
    /// Completes the output. A recorder that writes files writes them atomically here (or
    /// leaves nothing behind on error).
    fn finish(&mut self) -> Result<(), RecordError>;
}

/// The mean of a pattern's χ estimates, 0 for a pattern without healthy rows.
pub fn chi_mean(chi: &[f64]) -> f64 {
    if chi.is_empty() {
        0.0
    } else {
        chi.iter().sum::<f64>() / chi.len() as f64
    }
}

/// Errors of the file recorders; each names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// an operation on the output file or its directory failed
    #[error("{}: cannot {action}: {source}", .path.display())]
    Io {
        path: PathBuf,
        action: IoAction,
        source: std::io::Error,
    },
    #[error("{}: not a file path", .path.display())]
    NotAFile { path: PathBuf },
    /// the MCAP writer failed
    #[error("{}: MCAP: {source}", .path.display())]
    Mcap { path: PathBuf, source: ::mcap::McapError },
    /// a JSON document (`what`: a schema or a topic's message) could not be written
    #[error("{}: {what}: JSON: {source}", .path.display())]
    Json {
        path: PathBuf,
        what: String,
        source: serde_json::Error,
    },
    /// the run, as `begin` sees it, does not suit the recorder
    #[error("{}: {problem}", .path.display())]
    Run { path: PathBuf, problem: RunProblem },
    /// a step failed its shape check or, when written, its value check ([`StepShape`])
    #[error("{}: {fault}", .path.display())]
    Step { path: PathBuf, fault: StepFault },
    #[error("{}: simulation time t = {t} s cannot be an MCAP log time (ns from 0)", .path.display())]
    LogTime { path: PathBuf, t: f64 },
    #[error("{}: cannot plot `{series}` at t = {t} s: value {value} is out of range", .path.display())]
    Plot { path: PathBuf, series: String, t: f64, value: f64 },
    #[error("{}: nothing to plot: no step was recorded", .path.display())]
    NothingToPlot { path: PathBuf },
    /// a call out of order: `begin` twice, a step before `begin` or after an error, …
    #[error("{}: cannot {call}: {state}", .path.display())]
    Lifecycle { path: PathBuf, call: Call, state: RecorderState },
}

/// What a recorder was doing to its file when an I/O error struck.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IoAction {
    CreateDir,
    CreateTemp,
    Write,
    Sync,
    Rename,
}

impl fmt::Display for IoAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IoAction::CreateDir => "create the directory",
            IoAction::CreateTemp => "create its temporary file",
            IoAction::Write => "write",
            IoAction::Sync => "sync",
            IoAction::Rename => "rename its temporary file onto it",
        })
    }
}

/// A [`Recorder`] call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    Begin,
    Step,
    Event,
    Finish,
}

impl fmt::Display for Call {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Call::Begin => "begin",
            Call::Step => "record a step",
            Call::Event => "record an event",
            Call::Finish => "finish",
        })
    }
}

/// Where a file recorder is in its life cycle.
#[derive(Debug, Clone, PartialEq)]
pub enum RecorderState {
    NotBegun,
    Open,
    Finished,
    /// an error (its message) discarded the recording
    Aborted(String),
}

impl fmt::Display for RecorderState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecorderState::NotBegun => f.write_str("begin was not called"),
            RecorderState::Open => f.write_str("the recording is open"),
            RecorderState::Finished => f.write_str("the recording is already finished"),
            RecorderState::Aborted(e) => write!(f, "the recording was aborted by an earlier error ({e})"),
        }
    }
}
