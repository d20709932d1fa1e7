//! The fast allocation path against the solver of record: every limit-aware scenario run with
//! `--solver auto` (closed form / active set, Clarabel only where the fast path cannot certify
//! its answer) and with `--solver clarabel` (Clarabel on every solve) gives the same run to
//! the last bit — at every control step the time, the outputs, the command, the applied
//! efforts and every pattern's estimates (χ, θ, ρ) have the same `f64` bits.
//!
//! Why the bits can agree: both paths end in the same exact evaluation of the active set they
//! found (Clarabel's answer is polished and KKT-verified), and a solution with no bound active
//! forms its command with the interior formula whichever solver found it. So wherever the two
//! agree on the active sets the runs are the same to the last bit; where they part, the
//! closed adaptive loop carries the difference along and the first step and quantity that
//! differ are named.
//!
//! Each scenario is cut 5 s after its first failure starts: that window holds the first steps
//! at which bounds bind, where the two paths would part if either answered differently. Whole
//! runs are left to `tools/solver_agreement.py` (see README), which takes minutes per scenario.
//!
//! The comparison means something only if both paths ran: the reference run must have called
//! Clarabel, and the `auto` run must have done without it nearly everywhere.

use crate::common::scenario;
use afc::metrics::Summary;
use afc::record::{RecordError, Recorder, RunInfo, StepView};
use afc::scenario::{AllocationMode, Scenario, SolverChoice};

/// Seconds kept after the first failure starts.
const WINDOW_S: f64 = 5.0;

fn cut(name: &str) -> Scenario {
    let mut sc = scenario(name, &[]);
    let first = sc.file().failures.iter().map(|f| f.start).fold(f64::INFINITY, f64::min);
    let end = (first + WINDOW_S).min(sc.file().simulation.duration);
    sc.edit(|file| {
        file.simulation.duration = end;
        file.failures.retain(|f| f.start < end);
        file.parameter_changes.retain(|c| c.time < end);
    })
    .unwrap_or_else(|e| panic!("{e}"));
    sc
}

/// A run's trajectory: per control step its number and the values of the quantities of
/// `layout` (name, length), flattened in that order into `values`.
#[derive(Default)]
struct Trajectory {
    layout: Vec<(String, usize)>,
    patterns: Vec<String>,
    steps: Vec<u64>,
    values: Vec<f64>,
}

impl Trajectory {
    /// The quantities a step shows, with their lengths (the same at every step of a run).
    fn layout_of(&self, v: &StepView<'_>) -> Vec<(String, usize)> {
        let mut layout = vec![
            ("time".to_string(), 1),
            ("output".to_string(), v.output.len()),
            ("command".to_string(), v.command.len()),
            ("applied effort".to_string(), v.applied.len()),
        ];
        for (name, p) in self.patterns.iter().zip(v.patterns) {
            layout.push((format!("pattern {name} χ"), p.chi.len()));
            layout.push((format!("pattern {name} θ"), p.theta.len()));
            layout.push((format!("pattern {name} ρ"), p.rho.len()));
        }
        layout
    }

    fn stride(&self) -> usize {
        self.layout.iter().map(|(_, n)| n).sum()
    }

    /// The quantity and the index in it of position `i` of a step's values.
    fn quantity(&self, mut i: usize) -> (&str, usize) {
        for (name, n) in &self.layout {
            if i < *n {
                return (name, i);
            }
            i -= n;
        }
        unreachable!("position past the layout")
    }
}

impl Recorder for Trajectory {
    fn begin(&mut self, info: &RunInfo) -> Result<(), RecordError> {
        self.patterns = info.patterns.iter().map(|p| p.name.clone()).collect();
        Ok(())
    }
    fn step(&mut self, v: &StepView<'_>) -> Result<(), RecordError> {
        if self.steps.is_empty() {
            self.layout = self.layout_of(v);
        } else {
            assert_eq!(self.layout_of(v), self.layout, "step {}: the step's shape changed", v.step);
        }
        self.steps.push(v.step);
        self.values.push(v.t);
        self.values.extend_from_slice(v.output);
        self.values.extend_from_slice(v.command);
        self.values.extend_from_slice(v.applied);
        for p in v.patterns {
            self.values.extend_from_slice(p.chi);
            self.values.extend_from_slice(p.theta);
            self.values.extend_from_slice(p.rho);
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}

fn run_with(sc: &Scenario, solver: SolverChoice) -> (Summary, Trajectory) {
    let mut trajectory = Trajectory::default();
    let options = afc::RunOptions::default()
        .allocation(AllocationMode::Qp)
        .solver(solver)
        .observe(&mut trajectory);
    let report = afc::run(sc, options).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
    assert_eq!(report.status, afc::Status::Completed, "{} ({solver:?}): {:?}", sc.name, report.stop);
    (report.summary, trajectory)
}

/// The two runs show the same steps with the same quantities, every value the same bits.
fn assert_bit_identical(name: &str, auto: &Trajectory, clarabel: &Trajectory) {
    assert_eq!(auto.layout, clarabel.layout, "{name}: the runs' steps show different quantities");
    assert_eq!(auto.steps, clarabel.steps, "{name}: the runs took different steps");
    assert!(!auto.steps.is_empty(), "{name}: no step recorded");
    let stride = auto.stride();
    assert_eq!(auto.values.len(), auto.steps.len() * stride);
    assert_eq!(clarabel.values.len(), clarabel.steps.len() * stride);
    let rows = auto.values.chunks_exact(stride).zip(clarabel.values.chunks_exact(stride));
    for (k, (a, c)) in rows.enumerate() {
        if let Some(i) = (0..stride).find(|&i| a[i].to_bits() != c[i].to_bits()) {
            let (what, j) = auto.quantity(i);
            panic!(
                "{name}: first difference at step {} (t = {} s): {what}[{j}]: auto {:e} vs clarabel {:e}",
                auto.steps[k], a[0], a[i], c[i]
            );
        }
    }
}

fn check(name: &str) {
    let sc = cut(name);
    let (auto, auto_run) = run_with(&sc, SolverChoice::Auto);
    let (clarabel, clarabel_run) = run_with(&sc, SolverChoice::Clarabel);
    // Both paths were exercised: Clarabel answered every solve of the reference run that the
    // closed form would have, and the fast path did without it nearly everywhere.
    assert!(clarabel.clarabel_solves > 0, "{name}: the reference run never called Clarabel");
    assert!(
        auto.clarabel_solves * 10 < clarabel.clarabel_solves.max(1),
        "{name}: auto called Clarabel {} times of {}",
        auto.clarabel_solves,
        clarabel.clarabel_solves
    );
    assert_eq!(auto.solver_fallbacks, 0, "{name}: fallbacks of the fast path");
    assert_bit_identical(name, &auto_run, &clarabel_run);
}

#[test]
fn auto_and_clarabel_agree_ch4_limited() {
    check("ch4_lock_in_place_limited");
    check("ch4_lock_in_place_limited_uniform");
}

#[test]
fn auto_and_clarabel_agree_ch5_limited() {
    check("ch5_one_failure_limited");
    check("ch5_two_failures_tuned_limited");
}

#[test]
fn auto_and_clarabel_agree_ch6_limited() {
    check("ch6_lock_in_place_limited");
    check("ch6_lock_in_place_limited_uniform");
    check("ch6_lock_in_place_rate_limited");
}

#[test]
fn auto_and_clarabel_agree_ch7_limited() {
    // (a slack weight of 1e4: many demands unattainable, the slack stage on both paths)
    check("ch7_constant_failure_limited");
}

#[test]
fn auto_and_clarabel_agree_ch8_limited() {
    check("ch8_concurrent_failure_limited");
}
