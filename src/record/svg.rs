//! SVG plot recorder: at the end of a run, one self-contained SVG figure in the style of the
//! thesis's plots.
//!
//! # The figure
//!
//! Stacked panels share the time axis (time tick labels under the last panel only):
//!
//! 1. one panel per controlled output: the output (solid) and its reference (dashed);
//! 2. the tracking error norm ‖y − y_r‖₂ on a log₁₀ axis, values below
//!    [`ERROR_FLOOR`] drawn at the floor (so an exact zero is a point at the bottom, not −∞);
//! 3. the applied effort of every actuator;
//! 4. the mean χ of every pattern, on [0, 1] (widened only if an estimate leaves it);
//!    legend entries `pattern <name>`.
//!
//! Every time window with a constant, non-empty set of failed actuators is shaded light red
//! behind every panel (`<rect class="failure">`) and labelled above the first panel, e.g.
//! "u1 failed". The title names the scenario and the allocation; the subtitle the system,
//! the controller family and the sampling. Each panel has axis ticks at 1/2/5×10ᵏ steps
//! (decades on the log axis), an axis label and a legend on its right.
//!
//! The file is plain SVG 1.1: `<rect>`, `<line>`, `<polyline>`, `<text>`/`<tspan>` and `<g>`
//! only, no scripts, no style sheets, no external fonts (the generic `sans-serif` family).
//! Each curve is one `<polyline class="series" data-series="…">`.
//!
//! # Time → x
//!
//! The time axis runs from the first recorded time t₀ to t₁ = max(last recorded time, the
//! run's duration) over the plot width: x = left + (t − t₀) / (t₁ − t₀) · width, where left
//! and width are those of every panel's frame (`<rect class="frame">`). A failure still
//! active at the end of the run is shaded up to t₁.
//!
//! Within the effort and χ panels, curves differ in colour and in line style (solid, dashed,
//! dash-dotted, dotted), so that coinciding curves stay visible.
//!
//! # Decimation
//!
//! Steps are first decimated as by every file recorder ([`super`]: every N-th step,
//! N = max(1, round(T_r / T_s)), plus the final step). Then each curve is cut down to at most
//! [`MAX_POINTS`] points by min/max-preserving bucketing: the run's duration is split into
//! [`MAX_POINTS`]/4 equal time buckets, and of the samples in a bucket only the first, the
//! last, the smallest and the largest are kept (a bucket of up to four samples keeps them
//! all), so spikes survive. Failure windows are tracked at every control step.
//!
//! # Errors and atomic write
//!
//! As for every file recorder ([`super`]): a non-finite value in a step (written or skipped
//! by decimation) fails the step, naming the field and the time; the figure is written into a
//! temporary file next to the target at `finish` and renamed onto it; on any error, and when
//! the recorder is dropped unfinished, the temporary file is removed. A run of no step, or a
//! duration that is not positive and finite, has no figure.

use std::fmt::Write as _;

use super::file::OutputFile;
use super::session::{Format, Setup};
use super::{chi_mean, FileRecorder, RecordError, RunInfo, RunProblem, StepView};

/// The most points a curve has in the figure.
pub const MAX_POINTS: usize = 2000;
const BUCKETS: usize = MAX_POINTS / 4;

/// Error norms below this are drawn at this value on the log axis.
pub const ERROR_FLOOR: f64 = 1e-9;

/// Records a run as an SVG figure (see the [module docs](self)).
pub type SvgPlotRecorder = FileRecorder<SvgFormat>;

// ---------------------------------------------------------------------------------------
// recording

/// The SVG format of [`SvgPlotRecorder`]: the run's [`Trace`], drawn at `finish`.
pub struct SvgFormat {
    file: OutputFile,
    trace: Trace,
}

/// What a run's figure is drawn from: the curves, reduced as they come (outputs, references,
/// error norm, applied efforts, χ means), and the failure windows. Filled by the SVG recorder
/// during a run, or from a run's MCAP log ([`super::plot`]).
pub struct Trace {
    info: RunInfo,
    every: u64,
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
    fn closed(&self) -> Option<(f64, f64, Vec<Window>)> {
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

    fn points(&self) -> Vec<Vec<(f64, f64)>> {
        (0..Layout::of(&self.info).len()).map(|s| self.reducer.points(s)).collect()
    }

    /// The run's figure (see the [module docs](self)), written to `path` in messages.
    pub fn figure(&self, path: &std::path::Path) -> Result<String, RecordError> {
        let (t0, t1, windows) = self
            .closed()
            .ok_or_else(|| RecordError::NothingToPlot { path: path.to_path_buf() })?;
        let info = &self.info;
        let chart = Chart {
            title: format!("{} \u{2014} {} allocation", info.scenario, info.allocation.name()),
            subtitle: format!(
                "{} \u{b7} {} controller \u{b7} T_s = {} s, plotted every {} step{} (at most {} points per \
                 curve) \u{b7} shaded: actuator failures",
                info.system,
                info.family,
                info.sample_period,
                self.every,
                if self.every == 1 { "" } else { "s" },
                MAX_POINTS
            ),
            x: Axis::time(t0, t1),
            shaded: shading(&windows),
            panels: run_panels(info, &self.points(), None),
        };
        chart.render().map_err(|(series, t, value)| RecordError::Plot {
            path: path.to_path_buf(),
            series,
            t,
            value,
        })
    }
}

/// Where the series of a run sit in a sample.
#[derive(Clone, Copy, PartialEq)]
struct Layout {
    n: usize,
    m: usize,
    patterns: usize,
}

impl Layout {
    fn of(info: &RunInfo) -> Self {
        Layout {
            n: info.output_names.len(),
            m: info.actuators,
            patterns: info.patterns.len(),
        }
    }
    fn output(self, i: usize) -> usize {
        i
    }
    fn reference(self, i: usize) -> usize {
        self.n + i
    }
    fn error_norm(self) -> usize {
        2 * self.n
    }
    fn applied(self, j: usize) -> usize {
        2 * self.n + 1 + j
    }
    fn chi(self, p: usize) -> usize {
        2 * self.n + 1 + self.m + p
    }
    fn len(self) -> usize {
        2 * self.n + 1 + self.m + self.patterns
    }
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

/// A kept sample of one series: its index in the recorded sequence, time and value.
#[derive(Debug, Clone, Copy, Default)]
struct Kept {
    index: u64,
    t: f64,
    v: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct M4 {
    first: Kept,
    last: Kept,
    min: Kept,
    max: Kept,
}

/// Min/max-preserving bucketing of all series at once (they share the sample times).
struct Reducer {
    t_end: f64,
    series: usize,
    count: u64,
    used: Vec<bool>,
    /// bucket-major: bucket b, series s at b · series + s
    cells: Vec<M4>,
}

impl Reducer {
    fn new(t_end: f64, series: usize) -> Self {
        Reducer {
            t_end,
            series,
            count: 0,
            used: vec![false; BUCKETS],
            cells: vec![M4::default(); BUCKETS * series],
        }
    }

    fn bucket(&self, t: f64) -> usize {
        // `as` saturates: negative times go to the first bucket, late ones to the last
        ((t / self.t_end * BUCKETS as f64).floor() as usize).min(BUCKETS - 1)
    }

    fn push(&mut self, t: f64, values: &[f64]) {
        debug_assert_eq!(values.len(), self.series);
        let b = self.bucket(t);
        let index = self.count;
        self.count += 1;
        let cells = &mut self.cells[b * self.series..(b + 1) * self.series];
        let fresh = !self.used[b];
        self.used[b] = true;
        for (c, &v) in cells.iter_mut().zip(values) {
            let k = Kept { index, t, v };
            if fresh {
                *c = M4 {
                    first: k,
                    last: k,
                    min: k,
                    max: k,
                };
            } else {
                c.last = k;
                if v < c.min.v {
                    c.min = k;
                }
                if v > c.max.v {
                    c.max = k;
                }
            }
        }
    }

    /// The kept (t, value) points of series `s`, in recording order.
    fn points(&self, s: usize) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for b in (0..BUCKETS).filter(|&b| self.used[b]) {
            let c = self.cells[b * self.series + s];
            let mut four = [c.first, c.min, c.max, c.last];
            four.sort_by_key(|k| k.index);
            let mut last = None;
            for k in four {
                if last != Some(k.index) {
                    out.push((k.t, k.v));
                    last = Some(k.index);
                }
            }
        }
        out
    }
}

/// A time window with a constant, non-empty set of failed actuators.
#[derive(Debug, Clone, PartialEq)]
struct Window {
    start: f64,
    end: f64,
    /// 0-based
    actuators: Vec<usize>,
}

struct Failures {
    current: Vec<bool>,
    open: Option<(f64, Vec<usize>)>,
    windows: Vec<Window>,
}

impl Failures {
    fn new(m: usize) -> Self {
        Failures {
            current: vec![false; m],
            open: None,
            windows: Vec::new(),
        }
    }

    fn observe(&mut self, t: f64, failed: &[bool]) {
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

    fn close(&mut self, t: f64) {
        if let Some((start, actuators)) = self.open.take() {
            self.windows.push(Window { start, end: t, actuators });
        }
    }
}

// ---------------------------------------------------------------------------------------
// drawing

const WIDTH: f64 = 1000.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 175.0;
const PLOT_W: f64 = WIDTH - LEFT - RIGHT;
const TOP: f64 = 64.0;
const PANEL_H: f64 = 150.0;
const GAP: f64 = 18.0;
const BOTTOM: f64 = 50.0;

pub(crate) const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
];
const REFERENCE: &str = "#222222";
const REFERENCE_DASH: &str = "6 4";
/// line styles of the curves of one panel, in turn
pub(crate) const STYLES: [Option<&str>; 4] = [None, Some("7 4"), Some("9 3 2 3"), Some("2 3")];

fn dash_attr(dash: Option<&str>) -> String {
    dash.map(|d| format!(" stroke-dasharray=\"{d}\"")).unwrap_or_default()
}
const FAILURE_FILL: &str = "#fbdcd8";
const FAILURE_TEXT: &str = "#a93226";
const GRID: &str = "#e4e4e4";
const FRAME: &str = "#333333";

/// The time → x mapping of every panel.
#[derive(Debug, Clone, Copy)]
struct TimeAxis {
    t0: f64,
    t1: f64,
}

impl TimeAxis {
    fn new(t0: f64, t1: f64) -> Self {
        if t1 > t0 {
            TimeAxis { t0, t1 }
        } else {
            TimeAxis { t0, t1: t0 + 1.0 }
        }
    }

    #[cfg(test)]
    fn x(&self, t: f64) -> f64 {
        LEFT + (t - self.t0) / (self.t1 - self.t0) * PLOT_W
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum Scale {
    Linear {
        lo: f64,
        hi: f64,
    },
    /// decades lo..hi of log₁₀
    Log {
        lo: i32,
        hi: i32,
    },
}

impl Scale {
    /// A linear scale over the data, padded by 4 % on each side.
    pub(crate) fn linear(lo: f64, hi: f64) -> Self {
        let (lo, hi) = if hi - lo > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
            (lo, hi)
        } else {
            let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
            (lo - d, hi + d)
        };
        let pad = 0.04 * (hi - lo);
        Scale::Linear {
            lo: lo - pad,
            hi: hi + pad,
        }
    }

    /// A log scale over whole decades covering the data (clamped at [`ERROR_FLOOR`]).
    pub(crate) fn log(lo: f64, hi: f64) -> Self {
        // a tolerance, so that an exact power of ten is its own decade bound
        let lo = (lo.max(ERROR_FLOOR).log10() + 1e-9).floor() as i32;
        let hi = (hi.max(ERROR_FLOOR).log10() - 1e-9).ceil() as i32;
        Scale::Log { lo, hi: hi.max(lo + 1) }
    }

    /// Fraction of the panel height from the bottom.
    fn frac(&self, v: f64) -> f64 {
        match *self {
            Scale::Linear { lo, hi } => (v - lo) / (hi - lo),
            Scale::Log { lo, hi } => (v.max(ERROR_FLOOR).log10() - lo as f64) / (hi - lo) as f64,
        }
    }

    /// (value, label markup) of the ticks.
    fn ticks(&self) -> Vec<(f64, String)> {
        match *self {
            Scale::Linear { lo, hi } => linear_ticks(lo, hi, 5),
            Scale::Log { lo, hi } => {
                let step = ((hi - lo) as f64 / 5.0).ceil().max(1.0) as i32;
                (lo..=hi)
                    .filter(|k| k.rem_euclid(step) == 0)
                    .map(|k| {
                        let exp = if k < 0 { format!("\u{2212}{}", -k) } else { k.to_string() };
                        (10f64.powi(k), format!("10<tspan dy=\"-5\" font-size=\"8\">{exp}</tspan>"))
                    })
                    .collect()
            }
        }
    }
}

/// A 1, 2 or 5 × 10ᵏ step giving about `target` intervals over `range` (between about
/// 0.7 and 1.5 times as many).
fn nice_step(range: f64, target: usize) -> f64 {
    let raw = range / target as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    // the nearest of 1, 2, 5, 10 (on a log scale, roughly)
    let m = if f < 1.5 {
        1.0
    } else if f < 3.0 {
        2.0
    } else if f < 7.0 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// Ticks at the multiples of a nice step inside [lo, hi], with labels.
pub(crate) fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<(f64, String)> {
    let step = nice_step(hi - lo, target);
    if !(step.is_finite() && step > 0.0) {
        return Vec::new();
    }
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    // decimals for a step of m·10^e
    let e = (step.log10() + 1e-9).floor() as i32;
    (first..=last)
        .take(100)
        .map(|k| {
            let v = k as f64 * step;
            (v, tick_label(k, step, e))
        })
        .collect()
}

/// The label of tick k·step, step = m·10^e.
fn tick_label(k: i64, step: f64, e: i32) -> String {
    if k == 0 {
        return "0".to_string();
    }
    let v = k as f64 * step;
    let text = if (-4..=5).contains(&e) {
        format!("{:.*}", (-e).max(0) as usize, v)
    } else {
        // k·m in units of 10^e, normalised to a mantissa without trailing zeros
        let mut mant = (v / 10f64.powi(e)).round() as i64;
        let mut exp = e;
        while mant % 10 == 0 {
            mant /= 10;
            exp += 1;
        }
        format!("{mant}e{exp}")
    };
    text.replace('-', "\u{2212}")
}

/// Escapes text for XML content and attribute values.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // characters XML 1.0 cannot hold
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// A coordinate with at most `decimals` decimals, trailing zeros trimmed.
fn coord(out: &mut String, v: f64, decimals: usize) {
    let start = out.len();
    let _ = write!(out, "{v:.decimals$}");
    if out[start..].contains('.') {
        let trimmed = out[start..].trim_end_matches('0').trim_end_matches('.').len();
        out.truncate(start + trimmed);
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

/// `<line x1 x2 y1 y2 stroke/>` and a line break, coordinates to 2 decimals.
fn line(out: &mut String, [x1, x2]: [f64; 2], [y1, y2]: [f64; 2], stroke: &str) {
    for (name, v) in [("<line x1=\"", x1), ("\" x2=\"", x2), ("\" y1=\"", y1), ("\" y2=\"", y2)] {
        out.push_str(name);
        coord(out, v, 2);
    }
    let _ = writeln!(out, "\" stroke=\"{stroke}\"/>");
}

/// Physical units of a system's outputs and of its actuators' efforts (by the system's name;
/// empty for a system this table does not know).
pub fn units(system: &str, outputs: &[String]) -> (Vec<&'static str>, &'static str) {
    let angle = |o: &String| o.starts_with("theta") || o == "roll" || o == "pitch";
    let (out, effort): (Vec<&'static str>, &'static str) = match system {
        "platform_ch4" | "platform_ch6" | "manipulator_ch7" | "helicopter_ch8" | "hexapod_ch5" => (
            outputs.iter().map(|o| if angle(o) { "rad" } else { "m" }).collect(),
            if matches!(system, "manipulator_ch7" | "helicopter_ch8") {
                "N\u{b7}m"
            } else {
                "N"
            },
        ),
        _ => (vec![""; outputs.len()], ""),
    };
    (out, effort)
}

/// `label (unit)`, or the label alone without a unit.
pub(crate) fn with_unit(label: &str, unit: &str) -> String {
    if unit.is_empty() {
        label.to_string()
    } else {
        format!("{label} ({unit})")
    }
}

/// The unit of the error norm: the outputs' common unit, or "output units" when they differ.
pub(crate) fn norm_unit<'a>(units: &[&'a str]) -> &'a str {
    match units.split_first() {
        Some((first, rest)) if rest.iter().all(|u| u == first) => first,
        Some(_) => "output units",
        None => "",
    }
}

/// A curve of a panel.
pub(crate) struct Line {
    pub label: String,
    pub color: &'static str,
    /// `stroke-dasharray`, None for solid
    pub dash: Option<&'static str>,
    /// (x, y) in data units
    pub points: Vec<(f64, f64)>,
    /// draw a marker at every point: filled (true) or hollow (false)
    pub markers: Option<Vec<bool>>,
}

/// A horizontal (`y`) or vertical (`x`) reference line across a panel, with its legend label
/// (`None`: no legend entry).
pub(crate) struct Rule {
    pub at: f64,
    pub vertical: bool,
    pub color: &'static str,
    pub dash: Option<&'static str>,
    pub label: Option<String>,
}

pub(crate) struct Panel {
    pub ylabel: String,
    pub scale: Scale,
    pub lines: Vec<Line>,
    pub rules: Vec<Rule>,
}

impl Panel {
    pub(crate) fn new(ylabel: String, scale: Scale, lines: Vec<Line>) -> Self {
        Panel {
            ylabel,
            scale,
            lines,
            rules: Vec::new(),
        }
    }

    /// Rows of the legend.
    fn legend_rows(&self) -> usize {
        self.lines.len() + self.rules.iter().filter(|r| r.label.is_some()).count()
    }

    /// The panel's height: [`PANEL_H`], taller when the legend needs it.
    fn height(&self) -> f64 {
        PANEL_H.max(12.0 + 16.0 * self.legend_rows() as f64)
    }
}

/// The horizontal axis shared by the panels of a chart.
pub(crate) struct Axis {
    pub lo: f64,
    pub hi: f64,
    pub label: String,
    pub ticks: Vec<(f64, String)>,
}

impl Axis {
    /// The time axis from t0 to t1 (one second if that is empty).
    pub(crate) fn time(t0: f64, t1: f64) -> Self {
        let a = TimeAxis::new(t0, t1);
        Axis {
            lo: a.t0,
            hi: a.t1,
            label: "time (s)".into(),
            ticks: linear_ticks(a.t0, a.t1, 10),
        }
    }

    pub(crate) fn x(&self, v: f64) -> f64 {
        LEFT + (v - self.lo) / (self.hi - self.lo) * PLOT_W
    }
}

/// A shaded span of the horizontal axis with its label above the first panel.
pub(crate) struct Shade {
    pub from: f64,
    pub to: f64,
    pub label: String,
}

/// The failure windows as shaded spans.
fn shading(windows: &[Window]) -> Vec<Shade> {
    windows
        .iter()
        .map(|w| {
            let names: Vec<String> = w.actuators.iter().map(|j| format!("u{}", j + 1)).collect();
            Shade {
                from: w.start,
                to: w.end,
                label: format!("{} failed", names.join(", ")),
            }
        })
        .collect()
}

/// Stacked panels sharing a horizontal axis, with a title, a subtitle and shaded spans.
pub(crate) struct Chart {
    pub title: String,
    pub subtitle: String,
    pub x: Axis,
    pub shaded: Vec<Shade>,
    pub panels: Vec<Panel>,
}

/// The (lo, hi) of the values of these point lists ((0, 1) for none).
fn value_range<'a>(lists: impl IntoIterator<Item = &'a [(f64, f64)]>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for list in lists {
        for &(_, v) in list {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo > hi {
        (0.0, 1.0)
    } else {
        (lo, hi)
    }
}

/// How the runs of a figure are drawn: one run, or several overlaid (each with its name and
/// line style, and for the efforts a panel of its own).
pub(crate) struct Overlay<'a> {
    pub name: &'a str,
    pub points: &'a [Vec<(f64, f64)>],
    pub dash: Option<&'static str>,
}

/// The finite actuator limits to draw on the effort panels: (lower, upper) per actuator.
pub(crate) type Limits<'a> = (&'a [f64], &'a [f64]);

/// The panels of a run's figure: with one run, exactly the single-run figure; with several,
/// each output panel and the error and χ panels overlay the runs, and each run has its own
/// effort panel.
fn panels_of(info: &RunInfo, runs: &[Overlay<'_>], limits: Option<Limits<'_>>) -> Vec<Panel> {
    let l = Layout::of(info);
    let (out_units, effort_unit) = units(&info.system, &info.output_names);
    let single = runs.len() == 1;
    let suffix = |run: &Overlay<'_>| if single { String::new() } else { format!(" {}", run.name) };
    let curve = |run: &Overlay<'_>, label: String, color, dash, series: usize| Line {
        label,
        color,
        dash,
        points: run.points[series].clone(),
        markers: None,
    };
    let mut panels = Vec::new();
    for (i, name) in info.output_names.iter().enumerate() {
        let (lo, hi) = value_range(
            runs.iter()
                .flat_map(|r| [&r.points[l.output(i)][..], &r.points[l.reference(i)][..]]),
        );
        let mut lines: Vec<Line> = runs
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let color = if single {
                    PALETTE[i % PALETTE.len()]
                } else {
                    PALETTE[k % PALETTE.len()]
                };
                curve(r, format!("{name}{}", suffix(r)), color, r.dash, l.output(i))
            })
            .collect();
        lines.push(curve(
            &runs[0],
            format!("{name} reference"),
            REFERENCE,
            Some(REFERENCE_DASH),
            l.reference(i),
        ));
        if !single {
            // the reference last, so it stays visible over the runs
            lines.last_mut().expect("a reference").dash = Some("2 3");
        }
        panels.push(Panel::new(with_unit(name, out_units[i]), Scale::linear(lo, hi), lines));
    }
    let (lo, hi) = value_range(runs.iter().map(|r| &r.points[l.error_norm()][..]));
    panels.push(Panel::new(
        with_unit("\u{2016}y \u{2212} y_r\u{2016}\u{2082}", norm_unit(&out_units)),
        Scale::log(lo, hi),
        runs.iter()
            .enumerate()
            .map(|(k, r)| {
                curve(
                    r,
                    format!("error norm{}", suffix(r)),
                    PALETTE[k % PALETTE.len()],
                    r.dash,
                    l.error_norm(),
                )
            })
            .collect(),
    ));
    for r in runs {
        let applied: Vec<&[(f64, f64)]> = (0..l.m).map(|j| &r.points[l.applied(j)][..]).collect();
        let (mut lo, mut hi) = value_range(applied.iter().copied());
        let mut rules = Vec::new();
        if let Some((lower, upper)) = limits {
            let mut bounds: Vec<f64> = lower.iter().chain(upper).copied().filter(|b| b.is_finite()).collect();
            bounds.sort_by(f64::total_cmp);
            bounds.dedup();
            for (k, &b) in bounds.iter().enumerate() {
                lo = lo.min(b);
                hi = hi.max(b);
                let label = (k == 0).then(|| {
                    let shown: Vec<String> = bounds.iter().map(|b| format!("{b}")).collect();
                    format!("limits {}", shown.join(", ").replace('-', "\u{2212}"))
                });
                rules.push(Rule {
                    at: b,
                    vertical: false,
                    color: FAILURE_TEXT,
                    dash: Some("4 3"),
                    label,
                });
            }
        }
        let title = if single {
            "applied effort".to_string()
        } else {
            format!("effort, {}", r.name)
        };
        let mut panel = Panel::new(
            with_unit(&title, effort_unit),
            Scale::linear(lo, hi),
            (0..l.m)
                .map(|j| {
                    curve(
                        r,
                        format!("u{}", j + 1),
                        PALETTE[j % PALETTE.len()],
                        STYLES[j % STYLES.len()],
                        l.applied(j),
                    )
                })
                .collect(),
        );
        panel.rules = rules;
        panels.push(panel);
    }
    let chi: Vec<&[(f64, f64)]> = runs.iter().flat_map(|r| (0..l.patterns).map(|p| &r.points[l.chi(p)][..])).collect();
    let (lo, hi) = value_range(chi);
    let mut lines = Vec::new();
    for r in runs {
        for (p, pat) in info.patterns.iter().enumerate() {
            let dash = if single { STYLES[p % STYLES.len()] } else { r.dash };
            lines.push(curve(
                r,
                format!("pattern {}{}", pat.name, suffix(r)),
                PALETTE[p % PALETTE.len()],
                dash,
                l.chi(p),
            ));
        }
    }
    panels.push(Panel::new(
        "mean \u{3c7}".to_string(),
        Scale::linear(lo.min(0.0), hi.max(1.0)),
        lines,
    ));
    panels
}

/// The panels of one run's figure.
fn run_panels(info: &RunInfo, points: &[Vec<(f64, f64)>], limits: Option<Limits<'_>>) -> Vec<Panel> {
    let run = Overlay {
        name: info.allocation.name(),
        points,
        dash: None,
    };
    panels_of(info, &[run], limits)
}

/// The compare figure: `runs` (e.g. fixed and QP on the same scenario) overlaid, outputs and
/// references, error norm on a log axis, each run's efforts with the `limits` drawn, χ per
/// pattern; the failure windows of the first run shaded. `title` names the figure.
pub fn compare_figure(runs: &[(&str, &Trace)], limits: Limits<'_>, path: &std::path::Path) -> Result<String, RecordError> {
    let nothing = || RecordError::NothingToPlot { path: path.to_path_buf() };
    let (first_name, first) = runs.first().ok_or_else(nothing)?;
    let (t0, mut t1, windows) = first.closed().ok_or_else(nothing)?;
    let points: Vec<Vec<Vec<(f64, f64)>>> = runs.iter().map(|(_, t)| t.points()).collect();
    for (name, t) in runs {
        let (_, end, _) = t.closed().ok_or_else(nothing)?;
        t1 = t1.max(end);
        if Layout::of(&t.info) != Layout::of(&first.info) {
            return Err(RecordError::Run {
                path: path.to_path_buf(),
                problem: RunProblem::Mismatch(format!(
                    "{name} and {first_name} do not have the same outputs, actuators and patterns"
                )),
            });
        }
    }
    let dashes = [None, Some("7 4"), Some("2 3"), Some("9 3 2 3")];
    let overlays: Vec<Overlay<'_>> = runs
        .iter()
        .zip(&points)
        .enumerate()
        .map(|(k, ((name, _), p))| Overlay {
            name,
            points: p,
            dash: dashes[k % dashes.len()],
        })
        .collect();
    let info = &first.info;
    let styles: Vec<String> = overlays
        .iter()
        .map(|o| format!("{} {}", o.name, if o.dash.is_none() { "solid" } else { "dashed" }))
        .collect();
    let names: Vec<&str> = runs.iter().map(|(n, _)| *n).collect();
    let chart = Chart {
        title: format!("{} \u{2014} {} allocation", info.scenario, names.join(" vs ")),
        subtitle: format!(
            "{} \u{b7} {} controller \u{b7} T_s = {} s \u{b7} {} \u{b7} shaded: actuator failures",
            info.system,
            info.family,
            info.sample_period,
            styles.join(", ")
        ),
        x: Axis::time(t0, t1),
        shaded: shading(&windows),
        panels: panels_of(info, &overlays, Some(limits)),
    };
    chart.render().map_err(|(series, t, value)| RecordError::Plot {
        path: path.to_path_buf(),
        series,
        t,
        value,
    })
}

impl Chart {
    /// The document, or the series, x and value of a point that cannot be drawn.
    pub(crate) fn render(&self) -> Result<String, (String, f64, f64)> {
        let axis = &self.x;
        let mut tops = Vec::with_capacity(self.panels.len());
        let mut y = TOP;
        for p in &self.panels {
            tops.push(y);
            y += p.height() + GAP;
        }
        let height = y - GAP + BOTTOM;

        let mut o = String::with_capacity(64 * 1024);
        let _ = writeln!(o, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
        let _ = writeln!(
            o,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{WIDTH}\" \
             height=\"{height}\" viewBox=\"0 0 {WIDTH} {height}\" font-family=\"sans-serif\" \
             font-size=\"11\">"
        );
        let _ = writeln!(o, "<title>{}</title>", esc(&self.title));
        let _ = writeln!(o, "<rect x=\"0\" y=\"0\" width=\"{WIDTH}\" height=\"{height}\" fill=\"white\"/>");
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"24\" text-anchor=\"middle\" font-size=\"16\" \
             font-weight=\"bold\">{}</text>",
            WIDTH / 2.0,
            esc(&self.title)
        );
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"42\" text-anchor=\"middle\" fill=\"#555555\">{}</text>",
            WIDTH / 2.0,
            esc(&self.subtitle)
        );
        // shade labels, above the first panel
        for w in &self.shaded {
            o.push_str("<text class=\"failure-label\" x=\"");
            coord(&mut o, axis.x(w.from) + 2.0, 2);
            let _ = writeln!(
                o,
                "\" y=\"{}\" font-size=\"11\" fill=\"{FAILURE_TEXT}\">{}</text>",
                TOP - 6.0,
                esc(&w.label)
            );
        }

        for (k, panel) in self.panels.iter().enumerate() {
            let top = tops[k];
            let ph = panel.height();
            let bottom = top + ph;
            let y_of = |v: f64| top + (1.0 - panel.scale.frac(v)) * ph;
            let _ = writeln!(o, "<g class=\"panel\">");
            // shading, behind everything
            for w in &self.shaded {
                let (x0, x1) = (axis.x(w.from), axis.x(w.to));
                o.push_str("<rect class=\"failure\" x=\"");
                coord(&mut o, x0, 2);
                let _ = write!(o, "\" y=\"{top}\" width=\"");
                coord(&mut o, x1 - x0, 2);
                let _ = writeln!(o, "\" height=\"{ph}\" fill=\"{FAILURE_FILL}\"/>");
            }
            // grid
            let y_ticks = panel.scale.ticks();
            for (v, _) in &y_ticks {
                let y = y_of(*v);
                line(&mut o, [LEFT, LEFT + PLOT_W], [y, y], GRID);
            }
            for (t, _) in &axis.ticks {
                let x = axis.x(*t);
                line(&mut o, [x, x], [top, bottom], GRID);
            }
            // reference lines
            for r in &panel.rules {
                let (x1, x2, y1, y2) = if r.vertical {
                    let x = axis.x(r.at);
                    (x, x, top, bottom)
                } else {
                    let y = y_of(r.at);
                    (LEFT, LEFT + PLOT_W, y, y)
                };
                if !(x1.is_finite() && y1.is_finite()) {
                    return Err((r.label.clone().unwrap_or_default(), r.at, r.at));
                }
                o.push_str("<line class=\"rule\" x1=\"");
                coord(&mut o, x1, 2);
                o.push_str("\" x2=\"");
                coord(&mut o, x2, 2);
                o.push_str("\" y1=\"");
                coord(&mut o, y1, 2);
                o.push_str("\" y2=\"");
                coord(&mut o, y2, 2);
                let _ = writeln!(o, "\" stroke=\"{}\" stroke-width=\"1.2\"{}/>", r.color, dash_attr(r.dash));
            }
            // curves
            for line in &panel.lines {
                let _ = write!(
                    o,
                    "<polyline class=\"series\" data-series=\"{}\" fill=\"none\" \
                     stroke=\"{}\" stroke-width=\"1.3\" stroke-linejoin=\"round\"{} points=\"",
                    esc(&line.label),
                    line.color,
                    dash_attr(line.dash)
                );
                let mut previous = String::new();
                let mut point = String::new();
                let mut first = true;
                for &(t, v) in &line.points {
                    let (x, y) = (axis.x(t), y_of(v));
                    if !(x.is_finite() && y.is_finite()) {
                        return Err((line.label.clone(), t, v));
                    }
                    point.clear();
                    coord(&mut point, x, 1);
                    point.push(',');
                    coord(&mut point, y, 1);
                    if point != previous {
                        if !first {
                            o.push(' ');
                        }
                        o.push_str(&point);
                        first = false;
                        std::mem::swap(&mut point, &mut previous);
                    }
                }
                o.push_str("\"/>\n");
                if let Some(filled) = &line.markers {
                    for (&(t, v), &full) in line.points.iter().zip(filled) {
                        o.push_str("<circle class=\"marker\" cx=\"");
                        coord(&mut o, axis.x(t), 2);
                        o.push_str("\" cy=\"");
                        coord(&mut o, y_of(v), 2);
                        let fill = if full { line.color } else { "white" };
                        let _ = writeln!(o, "\" r=\"3.5\" fill=\"{fill}\" stroke=\"{}\" stroke-width=\"1.3\"/>", line.color);
                    }
                }
            }
            // frame, ticks and labels
            let _ = writeln!(
                o,
                "<rect class=\"frame\" x=\"{LEFT}\" y=\"{top}\" width=\"{PLOT_W}\" \
                 height=\"{ph}\" fill=\"none\" stroke=\"{FRAME}\"/>"
            );
            for (v, label) in &y_ticks {
                let y = y_of(*v);
                line(&mut o, [LEFT - 4.0, LEFT], [y, y], FRAME);
                let _ = write!(o, "<text x=\"{}\" y=\"", LEFT - 7.0);
                coord(&mut o, y + 4.0, 2);
                let _ = writeln!(o, "\" text-anchor=\"end\">{label}</text>");
            }
            let last_panel = k + 1 == self.panels.len();
            for (t, label) in &axis.ticks {
                let x = axis.x(*t);
                line(&mut o, [x, x], [bottom, bottom + 4.0], FRAME);
                if last_panel {
                    o.push_str("<text x=\"");
                    coord(&mut o, x, 2);
                    let _ = writeln!(o, "\" y=\"{}\" text-anchor=\"middle\">{label}</text>", bottom + 17.0);
                }
            }
            let _ = writeln!(
                o,
                "<text transform=\"translate(22,{}) rotate(-90)\" text-anchor=\"middle\" \
                 font-size=\"12\">{}</text>",
                top + ph / 2.0,
                esc(&panel.ylabel)
            );
            // legend, right of the frame
            let lx = LEFT + PLOT_W + 14.0;
            let entries = panel.lines.iter().map(|l| (&l.label, l.color, l.dash)).chain(
                panel
                    .rules
                    .iter()
                    .filter_map(|r| r.label.as_ref().map(|label| (label, r.color, r.dash))),
            );
            for (r, (label, color, dash)) in entries.enumerate() {
                let y = top + 12.0 + 16.0 * r as f64;
                let _ = writeln!(
                    o,
                    "<line x1=\"{lx}\" x2=\"{}\" y1=\"{y}\" y2=\"{y}\" stroke=\"{}\" \
                     stroke-width=\"2\"{}/>\n<text x=\"{}\" y=\"{}\">{}</text>",
                    lx + 24.0,
                    color,
                    dash_attr(dash),
                    lx + 30.0,
                    y + 4.0,
                    esc(label)
                );
            }
            let _ = writeln!(o, "</g>");
        }
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
            LEFT + PLOT_W / 2.0,
            height - 12.0,
            esc(&axis.label)
        );
        o.push_str("</svg>\n");
        Ok(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::fixtures::{info, record, Fake, TestDir, FAIL_END, FAIL_START, TS};
    use crate::record::Recorder;
    use std::collections::HashMap;
    use std::fs;

    /// An element of the checked document: name, attributes and all the text inside it.
    #[derive(Debug)]
    struct Element {
        name: String,
        attrs: HashMap<String, String>,
        text: String,
    }

    /// Parses the document (well-formed XML, or the test fails), checks that no number in it
    /// is non-finite and that it holds nothing active, and returns its elements in document
    /// order.
    fn check(doc: &str) -> Vec<Element> {
        assert!(!doc.contains("NaN"), "NaN in the SVG");
        assert!(!doc.contains("inf"), "inf in the SVG");
        for banned in ["<script", "<style", "@import", "href", "<image", "<foreignObject"] {
            assert!(!doc.contains(banned), "`{banned}` in the SVG");
        }
        let tree = roxmltree::Document::parse(doc).unwrap_or_else(|e| panic!("malformed SVG: {e}"));
        assert_eq!(tree.root_element().tag_name().namespace(), Some("http://www.w3.org/2000/svg"));
        let elements: Vec<Element> = tree
            .descendants()
            .filter(|n| n.is_element())
            .map(|n| Element {
                name: n.tag_name().name().to_string(),
                attrs: n.attributes().map(|a| (a.name().to_string(), a.value().to_string())).collect(),
                text: n.descendants().filter(|d| d.is_text()).map(|d| d.text().unwrap()).collect(),
            })
            .collect();
        assert_eq!(elements[0].name, "svg");
        elements
    }

    fn points_of(e: &Element) -> Vec<(f64, f64)> {
        e.attrs["points"]
            .split_whitespace()
            .map(|p| {
                let (x, y) = p.split_once(',').expect("x,y");
                let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
                assert!(x.is_finite() && y.is_finite());
                (x, y)
            })
            .collect()
    }

    fn num(e: &Element, attr: &str) -> f64 {
        e.attrs[attr].parse().unwrap()
    }

    /// Records steps 0..=last, with `tweak` applied to each step's data, and returns the SVG.
    fn record_svg(info: &RunInfo, dir: &TestDir, record_period: f64, last: u64, tweak: impl Fn(&mut Fake)) -> String {
        let path = dir.join("plot.svg");
        record(&mut SvgPlotRecorder::new(&path, record_period), info, last, tweak);
        assert_eq!(dir.entries(), vec!["plot.svg".to_string()]);
        fs::read_to_string(&path).unwrap()
    }

    fn frames(elements: &[Element]) -> Vec<&Element> {
        elements
            .iter()
            .filter(|e| e.name == "rect" && e.attrs.get("class").map(String::as_str) == Some("frame"))
            .collect()
    }

    fn series<'a>(elements: &'a [Element], name: &str) -> &'a Element {
        let mut found = elements
            .iter()
            .filter(|e| e.name == "polyline" && e.attrs.get("data-series").map(String::as_str) == Some(name));
        let e = found.next().unwrap_or_else(|| panic!("no series `{name}`"));
        assert!(found.next().is_none(), "two series `{name}`");
        e
    }

    #[test]
    fn output_is_well_formed_with_one_polyline_per_series() {
        let dir = TestDir::new();
        let doc = record_svg(&info(), &dir, 0.03, 100, |_| {});
        let elements = check(&doc);
        let polylines: Vec<&Element> = elements.iter().filter(|e| e.name == "polyline").collect();
        // 2 × (output, reference) + error norm + 3 actuators + 2 patterns
        assert_eq!(polylines.len(), 10);
        let names: Vec<&str> = polylines.iter().map(|e| e.attrs["data-series"].as_str()).collect();
        assert_eq!(
            names,
            [
                "h",
                "h reference",
                "theta",
                "theta reference",
                "error norm",
                "u1",
                "u2",
                "u3",
                "pattern nominal",
                "pattern a3_failed"
            ]
        );
        // 35 decimated samples (incl. the final step), all kept
        for p in &polylines {
            let n = points_of(p).len();
            assert!(n <= 35, "{n}");
        }
        assert_eq!(points_of(series(&elements, "h")).len(), 35);
        assert!(elements
            .iter()
            .all(|e| ["svg", "title", "rect", "line", "polyline", "text", "tspan", "g"].contains(&e.name.as_str())));
        // 5 panels, each with a frame of the same x extent
        let frames = frames(&elements);
        assert_eq!(frames.len(), 5);
        assert!(frames.iter().all(|f| num(f, "x") == LEFT && num(f, "width") == PLOT_W));
        // title, labels, legend
        let texts: Vec<&str> = elements.iter().filter(|e| e.name == "text").map(|e| e.text.as_str()).collect();
        assert!(texts.contains(&"demo \u{2014} qp allocation"), "{texts:?}");
        assert!(texts.contains(&"time (s)"));
        assert!(texts.contains(&"mean \u{3c7}"));
        for legend in ["h reference", "u3", "pattern a3_failed", "error norm"] {
            assert!(texts.contains(&legend), "legend `{legend}`");
        }
        // readable time ticks: 0, 0.1, …, 1
        for tick in ["0", "0.1", "0.5", "1.0"] {
            assert!(texts.contains(&tick), "tick {tick} in {texts:?}");
        }
        // the reference is dashed, the output is not
        let h = series(&elements, "h");
        assert!(!h.attrs.contains_key("stroke-dasharray"));
        assert!(series(&elements, "h reference").attrs.contains_key("stroke-dasharray"));
    }

    #[test]
    fn failure_window_is_shaded_behind_every_panel() {
        let dir = TestDir::new();
        let info = info();
        let doc = record_svg(&info, &dir, 0.03, 100, |_| {});
        let elements = check(&doc);
        let frames = frames(&elements);
        let failures: Vec<&Element> = elements
            .iter()
            .filter(|e| e.name == "rect" && e.attrs.get("class").map(String::as_str) == Some("failure"))
            .collect();
        assert_eq!(failures.len(), frames.len(), "one per panel");
        let (t0, t1) = (0.0, 100.0 * TS);
        let (start, end) = (FAIL_START as f64 * TS, FAIL_END as f64 * TS);
        for (rect, frame) in failures.iter().zip(&frames) {
            let (fx, fw) = (num(frame, "x"), num(frame, "width"));
            let x_of = |t: f64| fx + (t - t0) / (t1 - t0) * fw;
            assert!((num(rect, "x") - x_of(start)).abs() < 0.01, "{:?}", rect.attrs);
            let right = num(rect, "x") + num(rect, "width");
            assert!((right - x_of(end)).abs() < 0.02, "{:?}", rect.attrs);
            assert_eq!(num(rect, "y"), num(frame, "y"));
            assert_eq!(num(rect, "height"), num(frame, "height"));
        }
        // the shading comes before the curves of its panel
        let first_rect = doc.find("class=\"failure\"").unwrap();
        let first_line = doc.find("<polyline").unwrap();
        assert!(first_rect < first_line);
        let labels: Vec<&Element> = elements
            .iter()
            .filter(|e| e.attrs.get("class").map(String::as_str) == Some("failure-label"))
            .collect();
        assert_eq!(labels.len(), 1);
        assert_eq!(labels[0].text, "u3 failed");

        // the window matches the mapping of the module too
        let axis = TimeAxis::new(t0, t1);
        assert!((num(failures[0], "x") - axis.x(start)).abs() < 0.01);
    }

    #[test]
    fn failure_to_the_end_is_shaded_to_the_axis_end() {
        let dir = TestDir::new();
        // the last step is at 0.99 s, the run's duration is 1 s: the axis ends at 1 s
        let doc = record_svg(&info(), &dir, 0.0, 99, |f| f.failed[0] = f.step >= 80);
        let elements = check(&doc);
        let frame = frames(&elements)[0];
        let right = num(frame, "x") + num(frame, "width");
        let failures: Vec<&Element> = elements
            .iter()
            .filter(|e| e.attrs.get("class").map(String::as_str) == Some("failure"))
            .collect();
        assert_eq!(failures.len(), 2 * 5);
        let x_of = |t: f64| num(frame, "x") + t * num(frame, "width");
        let (a, b) = (failures[0], failures[1]);
        assert!((num(a, "x") - x_of(0.4)).abs() < 0.01);
        assert!((num(b, "x") - x_of(0.8)).abs() < 0.01);
        assert!((num(b, "x") + num(b, "width") - right).abs() < 0.02);
        let labels: Vec<&str> = elements
            .iter()
            .filter(|e| e.attrs.get("class").map(String::as_str) == Some("failure-label"))
            .map(|e| e.text.as_str())
            .collect();
        assert_eq!(labels, ["u3 failed", "u1 failed"]);
    }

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

    #[test]
    fn polylines_respect_the_cap_and_keep_spikes() {
        let dir = TestDir::new();
        let mut info = info();
        info.sample_period = 0.001;
        info.duration = 30.0;
        let spike = 12_345;
        let doc = record_svg(&info, &dir, 0.0, 30_000, |f| {
            if f.step == spike {
                f.output[0] = 100.0;
                f.applied[1] = -1e3;
            }
        });
        let elements = check(&doc);
        for p in elements.iter().filter(|e| e.name == "polyline") {
            let n = points_of(p).len();
            assert!(n <= MAX_POINTS, "{}: {n} points", p.attrs["data-series"]);
        }
        let axis = TimeAxis::new(0.0, 30.0);
        let x_spike = axis.x(spike as f64 * 0.001);
        // the top-most point of h is the spike; the lowest of u2 too
        let h = points_of(series(&elements, "h"));
        let top = h.iter().cloned().fold((0.0, f64::INFINITY), |a, p| if p.1 < a.1 { p } else { a });
        assert!((top.0 - x_spike).abs() < 0.06, "{top:?} vs {x_spike}");
        let u2 = points_of(series(&elements, "u2"));
        let low = u2
            .iter()
            .cloned()
            .fold((0.0, f64::NEG_INFINITY), |a, p| if p.1 > a.1 { p } else { a });
        assert!((low.0 - x_spike).abs() < 0.06, "{low:?} vs {x_spike}");
    }

    #[test]
    fn reducer_keeps_first_last_and_extremes() {
        let mut r = Reducer::new(1.0, 2);
        let n = 100_000u64;
        for k in 0..n {
            let t = k as f64 / (n - 1) as f64;
            let mut v = (t * 40.0).sin();
            if k == 31_337 {
                v = 7.0;
            }
            if k == 77_777 {
                v = -9.0;
            }
            r.push(t, &[v, k as f64]);
        }
        let p = r.points(0);
        assert!(p.len() <= MAX_POINTS);
        assert!(p.contains(&(31_337.0 / (n - 1) as f64, 7.0)));
        assert!(p.contains(&(77_777.0 / (n - 1) as f64, -9.0)));
        assert_eq!(p[0].0, 0.0);
        assert_eq!(p.last().unwrap().0, 1.0);
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0), "in time order");
        // a monotonic series keeps each bucket's first and last sample only
        let q = r.points(1);
        assert_eq!(q.len(), 2 * BUCKETS);
        // few samples are all kept
        let mut few = Reducer::new(1.0, 1);
        for k in 0..=100 {
            few.push(k as f64 / 100.0, &[(k % 7) as f64]);
        }
        assert_eq!(few.points(0).len(), 101);
    }

    #[test]
    fn zero_error_is_clamped_on_the_log_axis() {
        let dir = TestDir::new();
        let doc = record_svg(&info(), &dir, 0.0, 100, |f| {
            if (10..20).contains(&f.step) {
                f.error_norm = 0.0;
            }
            if f.step == 30 {
                f.error_norm = 1e-300;
            }
        });
        let elements = check(&doc);
        let frame = frames(&elements)[2];
        let (top, bottom) = (num(frame, "y"), num(frame, "y") + num(frame, "height"));
        let e = points_of(series(&elements, "error norm"));
        assert!(e.iter().all(|&(_, y)| (top - 0.05..=bottom + 0.05).contains(&y)));
        // the floor, 1e-9, is the bottom decade; zero and 1e-300 sit on it
        let lowest = e.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        assert!((lowest - bottom).abs() < 0.06, "{lowest} vs {bottom}");
        let axis = TimeAxis::new(0.0, 1.0);
        let at = |t: f64| {
            e.iter()
                .find(|p| (p.0 - axis.x(t)).abs() < 0.06)
                .unwrap_or_else(|| panic!("no point at t = {t}"))
                .1
        };
        assert!((at(0.15) - bottom).abs() < 0.06);
        assert!((at(0.30) - bottom).abs() < 0.06);
        // decade labels, down to 10^−9
        let texts: Vec<&str> = elements.iter().filter(|e| e.name == "text").map(|e| e.text.as_str()).collect();
        assert!(texts.contains(&"10\u{2212}9"), "{texts:?}");
        assert!(texts.contains(&"100"), "{texts:?}");
        assert_eq!(Scale::log(0.0, 0.0).frac(0.0), 0.0);
        assert!(Scale::log(0.0, 5.0).frac(f64::MIN_POSITIVE).is_finite());
    }

    #[test]
    fn ticks_use_1_2_5_steps_and_readable_labels() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        for (range, target, step) in [
            (200.0, 10, 20.0),
            (1.0, 10, 0.1),
            (0.3, 4, 0.1),
            (7.0, 4, 2.0),
            (0.002, 4, 0.0005),
            (1.08, 5, 0.2),
            (3.3e-5, 5, 5e-6),
        ] {
            let got = nice_step(range, target);
            assert!(close(got, step), "nice_step({range}, {target}) = {got}");
        }
        let labels = |lo, hi, target| -> Vec<String> { linear_ticks(lo, hi, target).into_iter().map(|(_, l)| l).collect() };
        assert_eq!(labels(0.0, 200.0, 10), (0..=10).map(|k| (20 * k).to_string()).collect::<Vec<_>>());
        assert_eq!(labels(-0.95, 1.05, 4), ["\u{2212}0.5", "0", "0.5", "1.0"]);
        assert_eq!(labels(0.0009, 0.0029, 4), ["0.0010", "0.0015", "0.0020", "0.0025"]);
        assert_eq!(labels(-0.04, 1.04, 5), ["0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        assert_eq!(labels(0.0, 3e7, 3), ["0", "1e7", "2e7", "3e7"]);
        assert_eq!(labels(0.0, 3e-6, 3), ["0", "1e\u{2212}6", "2e\u{2212}6", "3e\u{2212}6"]);
        let mut s = String::new();
        coord(&mut s, -0.001, 2);
        s.push(' ');
        coord(&mut s, 12.50, 2);
        s.push(' ');
        coord(&mut s, 3.0, 1);
        assert_eq!(s, "0 12.5 3");
    }

    #[test]
    fn names_are_escaped() {
        let dir = TestDir::new();
        let mut info = info();
        info.scenario = "a<b & \"c\"".into();
        info.output_names[0] = "x'<y>".into();
        info.patterns[1].name = "p&q".into();
        let doc = record_svg(&info, &dir, 0.1, 20, |_| {});
        let elements = check(&doc);
        let texts: Vec<&str> = elements.iter().filter(|e| e.name == "text").map(|e| e.text.as_str()).collect();
        assert!(texts.contains(&"a<b & \"c\" \u{2014} qp allocation"), "{texts:?}");
        assert!(texts.contains(&"x'<y> reference"));
        series(&elements, "pattern p&q");
    }

    #[test]
    fn an_empty_run_or_a_bad_duration_has_no_figure() {
        let dir = TestDir::new();
        let path = dir.join("plot.svg");
        let info = info();
        let mut rec = SvgPlotRecorder::new(&path, 0.03);
        rec.begin(&info).unwrap();
        let err = rec.finish().unwrap_err();
        assert!(matches!(err, RecordError::NothingToPlot { .. }), "{err}");
        assert!(err.to_string().contains("no step"), "{err}");
        assert!(dir.entries().is_empty(), "left {:?}", dir.entries());

        for duration in [0.0, f64::INFINITY] {
            let mut info = info.clone();
            info.duration = duration;
            let mut rec = SvgPlotRecorder::new(&path, 0.03);
            let err = rec.begin(&info).unwrap_err();
            assert!(
                matches!(
                    err,
                    RecordError::Run {
                        problem: RunProblem::Duration(_),
                        ..
                    }
                ),
                "{err}"
            );
        }
        assert!(dir.entries().is_empty(), "left {:?}", dir.entries());
    }
}
