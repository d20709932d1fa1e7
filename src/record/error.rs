//! The errors of the recorders: each names the file it is about and what went wrong (an I/O
//! action, the MCAP writer, a run or step that does not fit, a call out of order).

use std::fmt;
use std::path::PathBuf;

use super::{RunProblem, StepFault};

/// Errors of the file recorders; each names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// an operation on the output file or its directory failed
    #[error("{}: cannot {action}: {source}", .path.display())]
    Io {
        /// the output file
        path: PathBuf,
        /// what the recorder was doing
        action: IoAction,
        /// the I/O error
        source: std::io::Error,
    },
    /// the output path has no file name (e.g. it ends in `..`)
    #[error("{}: not a file path", .path.display())]
    NotAFile {
        /// the output path
        path: PathBuf,
    },
    /// the MCAP writer failed
    #[error("{}: MCAP: {source}", .path.display())]
    Mcap {
        /// the output file
        path: PathBuf,
        /// the writer's error
        source: ::mcap::McapError,
    },
    /// a JSON document (`what`: a schema or a topic's message) could not be written
    #[error("{}: {what}: JSON: {source}", .path.display())]
    Json {
        /// the output file
        path: PathBuf,
        /// the document: `schema <name>` or the topic
        what: String,
        /// the serializer's error
        source: serde_json::Error,
    },
    /// the run, as `begin` sees it, does not suit the recorder
    #[error("{}: {problem}", .path.display())]
    Run {
        /// the output file
        path: PathBuf,
        /// what does not suit
        problem: RunProblem,
    },
    /// a step failed its shape check or, when written, its value check
    /// ([`StepShape`](super::StepShape))
    #[error("{}: {fault}", .path.display())]
    Step {
        /// the output file
        path: PathBuf,
        /// the failed check
        fault: StepFault,
    },
    /// a simulation time that no MCAP log time (u64 ns from 0) can hold
    #[error("{}: simulation time t = {t} s cannot be an MCAP log time (ns from 0)", .path.display())]
    LogTime {
        /// the output file
        path: PathBuf,
        /// the time, s
        t: f64,
    },
    /// a point of a figure's curve that has no finite place on the page
    #[error("{}: cannot plot `{series}` at t = {t} s: value {value} is out of range", .path.display())]
    Plot {
        /// the output file
        path: PathBuf,
        /// the curve's legend label
        series: String,
        /// the point's horizontal value (time, s, on a time axis)
        t: f64,
        /// the point's value
        value: f64,
    },
    /// a figure of a run that recorded no step
    #[error("{}: nothing to plot: no step was recorded", .path.display())]
    NothingToPlot {
        /// the output file
        path: PathBuf,
    },
    /// a call out of order: `begin` twice, a step before `begin` or after an error, …
    #[error("{}: cannot {call}: {state}", .path.display())]
    Lifecycle {
        /// the output file
        path: PathBuf,
        /// the call made
        call: Call,
        /// where the recorder was
        state: RecorderState,
    },
}

/// What a recorder was doing to its file when an I/O error struck.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IoAction {
    /// creating the output's directory
    CreateDir,
    /// creating the temporary file next to the target
    CreateTemp,
    /// writing into the temporary file
    Write,
    /// syncing the file or its directory
    Sync,
    /// renaming the temporary file onto the target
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

/// A [`Recorder`](super::Recorder) call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    /// `begin`
    Begin,
    /// `step`
    Step,
    /// `event`
    Event,
    /// `finish`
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
    /// before `begin`
    NotBegun,
    /// between `begin` and `finish`
    Open,
    /// after a successful `finish`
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
