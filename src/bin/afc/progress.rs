//! Progress bars on the terminal (`indicatif`), on stderr only, only when stderr is a
//! terminal and `--quiet` is not given.
//!
//! A run's bar ([`SimProgress`], a [`Recorder`]) counts simulated time; it stays hidden for the
//! first second of wall-clock time, so short runs print nothing, and it is updated every
//! [`UPDATE_EVERY`] control steps (no allocation per step: the bar redraws itself at most a
//! few times a second). A campaign's bar ([`Progress::runs`]) counts runs done.

use afc::record::{RecordError, Recorder, RunInfo, StepView};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Control steps between two updates of a run's bar.
pub const UPDATE_EVERY: u64 = 500;
/// A run's bar appears once the run has taken this long.
pub const SHOW_AFTER: Duration = Duration::from_secs(1);

/// Where bars go: nowhere (quiet, or stderr is not a terminal), or stderr.
#[derive(Clone)]
pub struct Progress {
    multi: Option<MultiProgress>,
}

impl Progress {
    /// Bars on stderr if it is a terminal and not `quiet`.
    pub fn new(quiet: bool) -> Self {
        let on = !quiet && std::io::stderr().is_terminal();
        Progress {
            multi: on.then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr())),
        }
    }

    /// A bar for a run's simulated time (a recorder to add to the run).
    pub fn sim(&self, label: &str) -> SimProgress {
        SimProgress {
            multi: self.multi.clone(),
            label: label.to_string(),
            bar: None,
            shown: false,
            started: Instant::now(),
        }
    }

    /// A bar counting `total` runs (shown at once), or `None` when bars are off.
    pub fn runs(&self, total: u64, label: &str) -> Option<ProgressBar> {
        let multi = self.multi.as_ref()?;
        let style = ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} runs · {per_sec} · {elapsed} · left {eta}")
            .expect("valid template")
            .progress_chars("=> ");
        let bar = multi.add(ProgressBar::new(total).with_style(style).with_prefix(label.to_string()));
        bar.enable_steady_tick(Duration::from_millis(500));
        Some(bar)
    }
}

/// The bar of one run (see the [module docs](self)).
pub struct SimProgress {
    multi: Option<MultiProgress>,
    label: String,
    bar: Option<ProgressBar>,
    shown: bool,
    started: Instant,
}

fn sim_style() -> ProgressStyle {
    ProgressStyle::with_template("{prefix} [{bar:30}] t = {sim_t} · {speed} · {elapsed} · left {eta}")
        .expect("valid template")
        .with_key("sim_t", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = write!(w, "{:.1} / {:.1} s", s.pos() as f64 / 1e3, s.len().unwrap_or(0) as f64 / 1e3);
        })
        .with_key("speed", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = write!(w, "{:.1}× real time", s.per_sec() / 1e3);
        })
        .progress_chars("=> ")
}

impl Recorder for SimProgress {
    fn begin(&mut self, info: &RunInfo) -> Result<(), RecordError> {
        if self.multi.is_some() {
            let len = (info.duration * 1e3).round().max(1.0) as u64;
            self.bar = Some(ProgressBar::hidden().with_style(sim_style()).with_prefix(self.label.clone()));
            if let Some(b) = &self.bar {
                b.set_length(len);
            }
            self.started = Instant::now();
        }
        Ok(())
    }

    fn step(&mut self, view: &StepView<'_>) -> Result<(), RecordError> {
        if !view.step.is_multiple_of(UPDATE_EVERY) {
            return Ok(());
        }
        let (Some(bar), Some(multi)) = (&self.bar, &self.multi) else {
            return Ok(());
        };
        if !self.shown && self.started.elapsed() >= SHOW_AFTER {
            self.shown = true;
            multi.add(bar.clone()).reset_eta();
        }
        bar.set_position((view.t * 1e3) as u64);
        Ok(())
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        Ok(())
    }
}

impl Drop for SimProgress {
    /// A run that stopped early (an error) clears its bar too.
    fn drop(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}
