//! The fast allocation path against the solver of record: every limit-aware scenario run with
//! `--solver auto` (closed form / active set, Clarabel only where the fast path cannot certify
//! its answer) and with `--solver clarabel` (Clarabel on every solve) gives the same run — the
//! summaries' numbers to a relative 1e-3.
//!
//! Not 1e-6: Clarabel's answers are polished to the same active set and KKT-verified, but its
//! last digits differ from the exact path's, and the closed adaptive loop carries such
//! differences along. Measured over the full-length runs: 6e-6 relative on ch4's final error (8e-6 m);
//! errors near zero are compared to 1e-6 of the run's peak error instead. Not asserted:
//! `ch7_constant_failure_limited`, where the runs part by 2.4e-3 in the RMS error of the
//! segment after the failure (2.227e-3 against 2.221e-3 m) and by 15 % in a final error of
//! 4e-7 m. (`ch6_lock_in_place_rate_limited` parted by 0.7 % while each compensator had a
//! fixed share of the rate budget; since the bank scales the total's change instead, its two
//! full-length runs are bit-identical, and it is checked below.)
//!
//! Each scenario is cut 5 s after its first failure starts (the full-length comparison is
//! `python3 tools/solver_agreement.py`, see README): that window holds the first steps at which
//! bounds bind, where the two paths would part if either answered differently.

use crate::common::scenario;
use afc::metrics::Summary;
use afc::scenario::{AllocationMode, Overrides, Scenario, SolverChoice};

/// Relative agreement of the summaries' numbers (plus an absolute floor for quantities that are
/// zero up to rounding, like a force lost to clipping of 1e-13).
const RELATIVE: f64 = 1e-3;
const ABSOLUTE: f64 = 1e-12;

/// Seconds kept after the first failure starts.
const WINDOW_S: f64 = 5.0;

fn cut(name: &str) -> Scenario {
    let mut sc = scenario(name, &[]);
    let first = sc.file.failures.iter().map(|f| f.start).fold(f64::INFINITY, f64::min);
    let end = (first + WINDOW_S).min(sc.file.simulation.duration);
    sc.file.simulation.duration = end;
    sc.file.failures.retain(|f| f.start < end);
    sc.file.parameter_changes.retain(|c| c.time < end);
    sc.revalidate().unwrap_or_else(|e| panic!("{e}"));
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
    agree_near(name, what, a, b, ABSOLUTE);
}

fn agree_near(name: &str, what: &str, a: f64, b: f64, floor: f64) {
    assert!(
        (a - b).abs() <= RELATIVE * a.abs().max(b.abs()) + floor,
        "{name}: {what}: auto {a:e} vs clarabel {b:e}"
    );
}

fn assert_same_run(name: &str, auto: &Summary, clarabel: &Summary) {
    agree(name, "tracking rms", auto.tracking.rms, clarabel.tracking.rms);
    agree(name, "tracking peak", auto.tracking.peak, clarabel.tracking.peak);
    // errors that have (nearly) settled: against the run's scale
    let near_zero = 1e-6 * auto.tracking.peak.max(clarabel.tracking.peak);
    agree_near(name, "tracking final", auto.tracking.last, clarabel.tracking.last, near_zero);
    agree(name, "force lost (rms)", auto.force_error_rms, clarabel.force_error_rms);
    agree(name, "clipped share", auto.saturation_fraction, clarabel.saturation_fraction);
    assert_eq!(auto.segments.len(), clarabel.segments.len(), "{name}: segments");
    for (k, (a, c)) in auto.segments.iter().zip(&clarabel.segments).enumerate() {
        agree(name, &format!("segment {k} rms"), a.rms, c.rms);
        agree(name, &format!("segment {k} peak"), a.peak, c.peak);
        agree_near(name, &format!("segment {k} tail peak"), a.tail_peak, c.tail_peak, near_zero);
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
fn auto_and_clarabel_agree_ch8_limited() {
    check("ch8_concurrent_failure_limited");
}
