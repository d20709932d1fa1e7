//! The SVG recorder: a [`FileRecorder`] whose format fills a [`Trace`] step by step
//! (failure windows at every control step, curves at every recorded one) and draws the figure
//! at `finish`.

use super::trace::Trace;
use crate::record::file::OutputFile;
use crate::record::session::{Format, Setup};
use crate::record::{chi_mean, FileRecorder, RecordError, RunInfo, RunProblem, StepView};

/// Records a run as an SVG figure (see the [module docs](super)).
pub type SvgPlotRecorder = FileRecorder<SvgFormat>;

/// The SVG format of [`SvgPlotRecorder`]: the run's [`Trace`], drawn at `finish`.
pub struct SvgFormat {
    file: OutputFile,
    trace: Trace,
}

impl Format for SvgFormat {
    /// (of the patterns, only the mean χ)
    const WRITES_PATTERN_DETAIL: bool = false;

    fn validate(info: &RunInfo, _: &Setup) -> Result<(), RunProblem> {
        if info.duration.is_finite() && info.duration > 0.0 {
            Ok(())
        } else {
            Err(RunProblem::Duration(info.duration))
        }
    }

    fn begin(file: OutputFile, info: &RunInfo, setup: &Setup) -> Result<Self, RecordError> {
        Ok(SvgFormat {
            file,
            trace: Trace::new(info, setup.every),
        })
    }

    /// Failure windows are tracked at every control step.
    fn observe(&mut self, view: &StepView<'_>) {
        self.trace.observe_failures(view.t, view.failed);
    }

    fn write(&mut self, view: &StepView<'_>) -> Result<(), RecordError> {
        let chi = view.patterns.iter().map(|p| chi_mean(p.chi));
        self.trace
            .push(view.t, view.output, view.reference, view.error_norm, view.applied, chi);
        Ok(())
    }

    fn finish(mut self) -> Result<OutputFile, RecordError> {
        let svg = self.trace.figure(self.file.target())?;
        self.file.put(svg.as_bytes())?;
        Ok(self.file)
    }
}
