//! The ch. 5 hexapod scenarios end to end: the thesis's three runs (fixed and QP allocation),
//! the tuned two-failure run, the limit-aware variants and the full bank of 42 patterns; and
//! no heap allocation per control step with 42 compensators.

use crate::common::{assert_converges, assert_qp_loses_nothing_and_tracks_no_worse, run, run_summary, scenario};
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

/// Allocations made inside `Simulation::run` for a run of `duration` (metrics attached).
fn run_allocations(sc: &Scenario, mode: AllocationMode) -> i64 {
    let mut built = sc
        .build(Overrides {
            allocation: Some(mode),
            solver: None,
        })
        .unwrap();
    let before = crate::realtime::allocations();
    built.simulation.run(&built.info, &mut [&mut built.metrics]).unwrap();
    (crate::realtime::allocations() - before) as i64
}

#[test]
fn ch5_steps_do_not_allocate_with_42_compensators() {
    // the window 10–12 s holds the failure of u1, u3, u5 at 10 s; 2000 more steps, no more allocations
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let short = run_allocations(&short_full_bank("ch5_full_bank", "duration = 10.5"), mode);
        let long = run_allocations(&short_full_bank("ch5_full_bank", "duration = 12.5"), mode);
        assert_eq!(long - short, 0, "{mode:?}: 2000 extra steps made {} allocations", long - short);
    }
}
