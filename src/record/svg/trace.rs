//! The trace a run's figure is drawn from: every curve of the run, reduced as its samples come
//! ([`super::decimate`]), where each series sits in a sample ([`Layout`]), and the time
//! windows with a constant, non-empty set of failed actuators.

use super::decimate::Reducer;
use crate::record::RunInfo;

/// What a run's figure is drawn from: the curves, reduced as they come (outputs, references,
/// error norm, applied efforts, χ means), and the failure windows. Filled by the SVG recorder
/// during a run, or from a run's MCAP log ([`crate::record::plot`]).
pub struct Trace {
    pub(super) info: RunInfo,
    pub(super) every: u64,
    /// the plotted values of a step: outputs, references, error norm, applied efforts, χ means
    sample: Vec<f64>,
    reducer: Reducer,
    failures: Failures,
    t_first: Option<f64>,
    t_last: f64,
}

impl Trace {
    /// An empty trace of a run recorded every `every` control steps.
    pub fn new(info: &RunInfo, every: u64) -> Self {
        let len = Layout::of(info).len();
        Trace {
            info: info.clone(),
            every,
            sample: Vec::with_capacity(len),
            reducer: Reducer::new(info.duration, len),
            failures: Failures::new(info.actuators),
            t_first: None,
            t_last: 0.0,
        }
    }

    /// The run's description.
    pub fn info(&self) -> &RunInfo {
        &self.info
    }

    /// The failed set at time `t` (every control step, or every recorded one).
    pub fn observe_failures(&mut self, t: f64, failed: &[bool]) {
        self.failures.observe(t, failed);
    }

    /// A recorded step: per output its value and reference, the error norm, per actuator the
    /// applied effort, per pattern the mean χ.
    pub fn push(
        &mut self,
        t: f64,
        output: &[f64],
        reference: &[f64],
        error_norm: f64,
        applied: &[f64],
        chi_means: impl Iterator<Item = f64>,
    ) {
        self.t_first.get_or_insert(t);
        self.t_last = t;
        let s = &mut self.sample;
        s.clear();
        s.extend_from_slice(output);
        s.extend_from_slice(reference);
        s.push(error_norm);
        s.extend_from_slice(applied);
        s.extend(chi_means);
        self.reducer.push(t, &self.sample);
    }

    /// The time span (first recorded time, max(last, duration)) and the closed failure
    /// windows; `None` before the first step.
    pub(super) fn closed(&self) -> Option<(f64, f64, Vec<Window>)> {
        let t0 = self.t_first?;
        let t1 = self.t_last.max(self.info.duration);
        let mut windows = self.failures.windows.clone();
        if let Some((start, actuators)) = &self.failures.open {
            windows.push(Window {
                start: *start,
                end: t1,
                actuators: actuators.clone(),
            });
        }
        Some((t0, t1, windows))
    }

    pub(super) fn points(&self) -> Vec<Vec<(f64, f64)>> {
        (0..Layout::of(&self.info).len()).map(|s| self.reducer.points(s)).collect()
    }
}

/// Where the series of a run sit in a sample.
#[derive(Clone, Copy, PartialEq)]
pub(super) struct Layout {
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) patterns: usize,
}

impl Layout {
    pub(super) fn of(info: &RunInfo) -> Self {
        Layout {
            n: info.output_names.len(),
            m: info.actuators,
            patterns: info.patterns.len(),
        }
    }
    pub(super) fn output(self, i: usize) -> usize {
        i
    }
    pub(super) fn reference(self, i: usize) -> usize {
        self.n + i
    }
    pub(super) fn error_norm(self) -> usize {
        2 * self.n
    }
    pub(super) fn applied(self, j: usize) -> usize {
        2 * self.n + 1 + j
    }
    pub(super) fn chi(self, p: usize) -> usize {
        2 * self.n + 1 + self.m + p
    }
    pub(super) fn len(self) -> usize {
        2 * self.n + 1 + self.m + self.patterns
    }
}

/// A time window with a constant, non-empty set of failed actuators.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Window {
    pub(super) start: f64,
    pub(super) end: f64,
    /// 0-based
    pub(super) actuators: Vec<usize>,
}

pub(super) struct Failures {
    current: Vec<bool>,
    open: Option<(f64, Vec<usize>)>,
    windows: Vec<Window>,
}

impl Failures {
    pub(super) fn new(m: usize) -> Self {
        Failures {
            current: vec![false; m],
            open: None,
            windows: Vec::new(),
        }
    }

    pub(super) fn observe(&mut self, t: f64, failed: &[bool]) {
        if failed == self.current.as_slice() {
            return;
        }
        self.close(t);
        let actuators: Vec<usize> = (0..failed.len()).filter(|&j| failed[j]).collect();
        if !actuators.is_empty() {
            self.open = Some((t, actuators));
        }
        self.current.clear();
        self.current.extend_from_slice(failed);
    }

    pub(super) fn close(&mut self, t: f64) {
        if let Some((start, actuators)) = self.open.take() {
            self.windows.push(Window { start, end: t, actuators });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failure_windows_follow_the_failed_set() {
        let mut f = Failures::new(3);
        let steps: [(f64, [bool; 3]); 6] = [
            (0.0, [false; 3]),
            (1.0, [true, false, false]),
            (2.0, [true, false, true]),
            (3.0, [false; 3]),
            (4.0, [false, true, false]),
            (5.0, [false, true, false]),
        ];
        for (t, failed) in steps {
            f.observe(t, &failed);
        }
        f.close(6.0);
        let w = |start, end, actuators: &[usize]| Window {
            start,
            end,
            actuators: actuators.to_vec(),
        };
        assert_eq!(f.windows, vec![w(1.0, 2.0, &[0]), w(2.0, 3.0, &[0, 2]), w(4.0, 6.0, &[1])]);
    }
}
