//! The fast allocation path against the solver of record: every limit-aware scenario run with
//! `--solver auto` (closed form / active set, Clarabel only where the fast path cannot certify
//! its answer) and with `--solver clarabel` (Clarabel on every solve) gives the same run — the
//! summaries' numbers to a relative 1e-6.
//!
//! Both paths end in the same exact evaluation of the active set they found (Clarabel's is
//! polished and KKT-verified), and a solution with no bound active forms its command with the
//! interior formula whichever solver found it; so wherever the two agree on the active sets the
//! runs are the same to the last bit. Measured over the full-length runs
//! (`python3 tools/solver_agreement.py`, see README): every thesis and limited scenario of
//! ch. 4–8 but the 299-pattern banks is bit-identical.
//!
//! Each scenario is cut 5 s after its first failure starts: that window holds the first steps
//! at which bounds bind, where the two paths would part if either answered differently.

use crate::common::scenario;
use afc::metrics::Summary;
use afc::scenario::{AllocationMode, Overrides, Scenario, SolverChoice};

/// Relative agreement of the summaries' numbers (plus an absolute floor for quantities that are
/// zero up to rounding, like a force lost to clipping of 1e-13).
const RELATIVE: f64 = 1e-6;
const ABSOLUTE: f64 = 1e-12;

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

fn run_with(sc: &Scenario, solver: SolverChoice) -> Summary {
    let ov = Overrides {
        allocation: Some(AllocationMode::Qp),
        solver: Some(solver),
    };
    let mut built = sc.build(ov).unwrap_or_else(|e| panic!("{e}"));
    built
        .simulation
        .run(&built.info, &mut [&mut built.metrics])
        .unwrap_or_else(|e| panic!("{}: {e}", sc.name));
    built.metrics.summary(built.patterns_left_out.clone())
}

fn agree(name: &str, what: &str, a: f64, b: f64) {
    assert!(
        (a - b).abs() <= RELATIVE * a.abs().max(b.abs()) + ABSOLUTE,
        "{name}: {what}: auto {a:e} vs clarabel {b:e}"
    );
}

fn assert_same_run(name: &str, auto: &Summary, clarabel: &Summary) {
    agree(name, "tracking rms", auto.tracking.rms, clarabel.tracking.rms);
    agree(name, "tracking peak", auto.tracking.peak, clarabel.tracking.peak);
    agree(name, "tracking final", auto.tracking.last, clarabel.tracking.last);
    agree(name, "force lost (rms)", auto.force_error_rms, clarabel.force_error_rms);
    agree(name, "clipped share", auto.saturation_fraction, clarabel.saturation_fraction);
    assert_eq!(auto.segments.len(), clarabel.segments.len(), "{name}: segments");
    for (k, (a, c)) in auto.segments.iter().zip(&clarabel.segments).enumerate() {
        agree(name, &format!("segment {k} rms"), a.rms, c.rms);
        agree(name, &format!("segment {k} peak"), a.peak, c.peak);
        agree(name, &format!("segment {k} tail peak"), a.tail_peak, c.tail_peak);
    }
    for (a, c) in auto.effort.iter().zip(&clarabel.effort) {
        agree(name, &format!("actuator {} rms effort", a.actuator), a.rms, c.rms);
        agree(name, &format!("actuator {} peak effort", a.actuator), a.peak, c.peak);
    }
    for (a, c) in auto.estimates.iter().zip(&clarabel.estimates) {
        agree(name, &format!("{} final mean χ", a.name), a.chi_final_mean, c.chi_final_mean);
    }
}

fn check(name: &str) {
    let sc = cut(name);
    let auto = run_with(&sc, SolverChoice::Auto);
    let clarabel = run_with(&sc, SolverChoice::Clarabel);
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
    assert_same_run(name, &auto, &clarabel);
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
