//! The ch. 7 parallel-manipulator scenarios end to end: the thesis's run (θ1, θ2 unknown) and
//! its all-unknown variant converge after every failure event with fixed and QP allocation and
//! keep every estimate in its box; under limits the QP keeps the bank's total inside them and
//! tracks at least as well as the fixed bank, which clips; a chain driven into its singularity
//! stops the run with the time, the chain and the state.

use crate::common::{assert_converges_to_the_end, assert_qp_loses_nothing_and_tracks_no_worse, overrides, run, scenario};
use afc::scenario::AllocationMode;

#[test]
fn ch7_constant_failure_converges_after_every_event() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch7_constant_failure", mode);
        assert_eq!(s.system, "manipulator_ch7");
        assert_eq!(s.segments.len(), 4);
        assert_converges_to_the_end(&s);
        // the tail criterion is met relatively too, not only through the 1e-3 floor (the
        // workspace is a few centimetres wide)
        for g in &s.segments {
            assert!(
                g.tail_peak <= 0.05 * g.peak,
                "{} segment {}: {} vs {}",
                s.allocation,
                g.start_s,
                g.tail_peak,
                g.peak
            );
        }
    }
}

#[test]
fn ch7_all_unknown_converges_after_every_event() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch7_all_unknown", mode);
        assert_eq!(s.segments.len(), 4);
        assert_converges_to_the_end(&s);
        for g in &s.segments {
            assert!(g.tail_peak <= 0.05 * g.peak);
        }
    }
}

#[test]
fn ch7_limited_qp_stays_inside_the_limits_and_tracks_no_worse() {
    let name = "ch7_constant_failure_limited";
    let fixed = run(name, AllocationMode::Fixed);
    let qp = run(name, AllocationMode::Qp);
    assert!(
        fixed.saturation_fraction > 0.0 && fixed.force_error_rms > 1e-3,
        "the limits must make the fixed bank saturate"
    );
    assert_qp_loses_nothing_and_tracks_no_worse(name, &fixed, &qp);
    assert!(qp.limit_fraction > 0.0, "the QP should use the limits, not avoid them");
    assert_converges_to_the_end(&qp);
    assert!(fixed.estimates_inside_boxes);
}

#[test]
fn ch7_a_chain_driven_into_its_singularity_stops_the_run_with_time_chain_and_state() {
    // The thesis run with limits ±9 N·m: the 5 N·m lock of τ1 pulls chain 1 straight (its
    // holding torques, 7.6 and 6.8 N·m, leave too little room for the transient), the plant's
    // check stops the run before the chain is singular.
    let limits = "[limits]\nlower = [-9.0, -9.0, -9.0]\nupper = [9.0, 9.0, 9.0]\n\n[initial]";
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let sc = scenario(
            "ch7_constant_failure",
            &[
                ("[initial]", limits),
                ("end = 100.0", "end = 56.0"),
                ("start = 150.0", "start = 58.0"),
                ("duration = 200.0", "duration = 60.0"),
            ],
        );
        let mut built = sc.build(overrides(mode)).unwrap();
        let err = built.simulation.run(&built.info, &mut [&mut built.metrics]).unwrap_err();
        // a typed stop: the plant refused the state, with the time and the state
        let afc::sim::SimError::Plant { t, state, .. } = &err else {
            panic!("expected the plant to stop the run, got: {err}")
        };
        assert!((50.0..56.0).contains(t), "{err}");
        assert!(state.iter().all(|v| v.is_finite()), "{err}");
        let msg = err.to_string();
        assert!(
            msg.contains("chain 1 singular (fully stretched)") && msg.contains("state ["),
            "{msg}"
        );
        assert!(!msg.contains("not finite") && !msg.contains("NaN"), "{msg}");
    }
}
