//! The ch. 5 hexapod scenarios end to end: the thesis's three runs (fixed and QP allocation),
//! the tuned two-failure run, the limit-aware variants and the full bank of 42 patterns; and
//! no heap allocation per control step with 42 compensators.

use crate::common::{assert_converges, assert_qp_loses_nothing_and_tracks_no_worse, overrides, run, run_summary, scenario};
use afc::scenario::{AllocationMode, Overrides, Scenario};

#[test]
fn ch5_one_failure_converges_after_every_event() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch5_one_failure", mode);
        assert_eq!(s.segments.len(), 3);
        assert_converges(&s);
    }
}

#[test]
fn ch5_three_failures_converges_after_every_event() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch5_three_failures", mode);
        assert_eq!(s.segments.len(), 3);
        assert_converges(&s);
    }
}

#[test]
fn ch5_two_failures_thesis_gains_fall_short_and_tuned_converges() {
    // recorded, not hidden: with γ = Γ = 0.01 the u1+u2 failure is not compensated in 50 s
    let thesis = run("ch5_two_failures", AllocationMode::Fixed);
    let g = &thesis.segments[1];
    assert!(
        g.tail_peak > 0.1 * g.peak,
        "the ch. 4 gains now converge on ch5_two_failures: update the docs and drop the tuned scenario"
    );
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        assert_converges(&run("ch5_two_failures_tuned", mode));
    }
}

#[test]
fn ch5_limited_qp_stays_inside_the_limits_and_tracks_no_worse() {
    for name in ["ch5_one_failure_limited", "ch5_two_failures_tuned_limited"] {
        let fixed = run(name, AllocationMode::Fixed);
        let qp = run(name, AllocationMode::Qp);
        assert!(
            fixed.saturation_fraction > 0.0 && fixed.force_error_rms > 1e-3,
            "{name}: the limits must make the fixed bank saturate"
        );
        assert_qp_loses_nothing_and_tracks_no_worse(name, &fixed, &qp);
        assert_converges(&qp);
        assert!(fixed.estimates_inside_boxes);
    }
}

/// The full bank, shortened (failures of u1, u3, u5 from 10 to 20 s, end at 30 s).
fn short_full_bank(name: &str, duration: &str) -> Scenario {
    scenario(
        name,
        &[
            ("duration = 150.0", duration),
            ("start = 50.0", "start = 10.0"),
            ("start = 50.0", "start = 10.0"),
            ("start = 50.0", "start = 10.0"),
            ("end = 100.0", "end = 20.0"),
            ("end = 100.0", "end = 20.0"),
            ("end = 100.0", "end = 20.0"),
        ],
    )
}

#[test]
fn ch5_full_bank_has_42_admissible_patterns_and_the_qp_reduces_to_pinv() {
    for name in ["ch5_full_bank", "ch5_full_bank_rules"] {
        let built = scenario(name, &[]).build(Overrides::default()).unwrap();
        assert_eq!(built.info.patterns.len(), 42, "{name}");
        assert!(
            built.patterns_left_out.is_empty(),
            "{name}: every pattern of up to three struts keeps rank 3: {:?}",
            built.patterns_left_out
        );
    }
    // without limits the QP bank is the fixed pinv bank, number for number
    let sc = short_full_bank("ch5_full_bank", "duration = 30.0");
    let fixed = run_summary(&sc, AllocationMode::Fixed);
    let qp = run_summary(&sc, AllocationMode::Qp);
    assert_eq!(fixed.segments.len(), 3);
    for (a, b) in fixed.segments.iter().zip(qp.segments.iter()) {
        assert!((a.rms - b.rms).abs() <= 1e-9 * a.rms && (a.peak - b.peak).abs() <= 1e-9 * a.peak);
    }
    assert!(fixed.estimates_inside_boxes && qp.estimates_inside_boxes);
}

#[test]
fn ch5_steps_do_not_allocate_with_42_compensators() {
    // one run to 12.5 s, counted step by step after the warm-up: it holds the failure of u1,
    // u3, u5 at 10 s and 2500 steps after it
    let sc = short_full_bank("ch5_full_bank", "duration = 12.5");
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let c = crate::realtime::count_run(&sc, overrides(mode), &mut []);
        assert_eq!(c.made, 0, "{mode:?}: {}", c.describe());
    }
}
