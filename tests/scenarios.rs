//! The thesis scenarios and the limit-aware ones, run end to end (issue #2, "How it will be
//! checked"): after every failure event the tracking error comes back toward zero, every
//! estimate stays in its box, the square-wave bases beat the constant basis, and under limits
//! the QP keeps the command inside them and tracks at least as well as the fixed bank.

use crate::common::{assert_converges_to_the_end, assert_qp_loses_nothing_and_tracks_no_worse, run, scenario};
use afc::scenario::{AllocationMode, Overrides};

#[test]
fn ch4_lock_in_place_converges_after_every_event() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch4_lock_in_place", mode);
        assert_eq!(s.segments.len(), 4);
        assert_converges_to_the_end(&s);
    }
}

#[test]
fn ch4_sinusoidal_thesis_gains_fall_short_and_tuned_converges() {
    // The thesis's γ = 0.01 leaves a large error at the end of the u2 failure: recorded, not hidden.
    let thesis = run("ch4_sinusoidal", AllocationMode::Fixed);
    assert!(
        thesis.segments[1].tail_peak > 0.1 * thesis.segments[1].peak,
        "the thesis gains now converge: update the README and drop the tuned scenario"
    );
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        assert_converges_to_the_end(&run("ch4_sinusoidal_tuned", mode));
    }
}

#[test]
fn ch6_lock_in_place_converges_after_every_event() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch6_lock_in_place", mode);
        assert_eq!(s.segments.len(), 4);
        assert_converges_to_the_end(&s);
    }
}

#[test]
fn ch6_payload_change_is_an_event_the_bank_recovers_from() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let s = run("ch6_payload_change", mode);
        let bounds: Vec<(f64, f64)> = s.segments.iter().map(|g| (g.start_s, g.end_s)).collect();
        assert_eq!(bounds, [(0.0, 50.0), (50.0, 100.0), (100.0, 120.0), (120.0, 150.0), (150.0, 200.0)]);
        // the change disturbs a converged loop (so it happened), and the loop recovers
        let (before, after) = (&s.segments[2], &s.segments[3]);
        assert!(
            after.peak > 100.0 * before.tail_peak,
            "{mode}: no disturbance at the change: {after:?}"
        );
        assert_converges_to_the_end(&s);
    }
}

#[test]
fn ch6_square_wave_bases_beat_the_constant_basis() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let constant = run("ch6_square_constant_basis_tuned", mode);
        let square = run("ch6_square_wave_basis_tuned", mode);
        let (c, q) = (&constant.segments[1], &square.segments[1]);
        // the constant basis stays bounded but does not converge (thesis Remark 6.4) …
        assert!(
            c.peak < 1.0 && c.tail_peak > 0.05 * c.peak,
            "constant basis: peak {}, tail {}",
            c.peak,
            c.tail_peak
        );
        // … the square-wave bases do, with a clearly smaller error after the failure
        assert_converges_to_the_end(&square);
        assert!(q.rms < 0.8 * c.rms, "square {} vs constant {}", q.rms, c.rms);
        assert!(
            q.tail_peak < 0.01 * c.tail_peak,
            "square tail {} vs constant tail {}",
            q.tail_peak,
            c.tail_peak
        );
        assert!(constant.estimates_inside_boxes && square.estimates_inside_boxes);
    }
}

#[test]
fn limited_scenarios_qp_stays_inside_the_limits_and_tracks_no_worse() {
    for name in ["ch6_lock_in_place_limited", "ch4_lock_in_place_limited"] {
        let fixed = run(name, AllocationMode::Fixed);
        let qp = run(name, AllocationMode::Qp);
        assert!(
            fixed.saturation_fraction > 0.0 && fixed.force_error_rms > 1e-3,
            "{name}: the limits must make the fixed bank saturate"
        );
        assert_qp_loses_nothing_and_tracks_no_worse(name, &fixed, &qp);
        assert!(qp.limit_fraction > 0.0, "{name}: the QP should use the limits, not avoid them");
        assert_converges_to_the_end(&qp);
        assert!(fixed.estimates_inside_boxes);
    }
}

/// Records the bank's total command and whether the plant clipped.
#[derive(Default)]
struct Commands {
    rows: Vec<(f64, Vec<f64>, bool)>,
}
impl afc::record::Recorder for Commands {
    fn begin(&mut self, _: &afc::record::RunInfo) -> Result<(), afc::record::RecordError> {
        Ok(())
    }
    fn step(&mut self, v: &afc::record::StepView<'_>) -> Result<(), afc::record::RecordError> {
        self.rows.push((v.t, v.command.to_vec(), v.clipped));
        Ok(())
    }
    fn finish(&mut self) -> Result<(), afc::record::RecordError> {
        Ok(())
    }
}

#[test]
fn rate_limited_qp_moves_the_total_command_within_the_rate_box() {
    let sc = scenario(
        "ch6_lock_in_place_rate_limited",
        &[("duration = 200.0", "duration = 120.0"), ("start = 150.0", "start = 110.0")],
    );
    let mut built = sc
        .build(Overrides {
            allocation: Some(AllocationMode::Qp),
            solver: None,
        })
        .unwrap();
    let mut rec = Commands::default();
    built.simulation.run(&built.info, &mut [&mut rec]).unwrap();
    let step = 500.0 * 1e-3;
    for w in rec.rows.windows(2) {
        for j in 0..3 {
            let d = (w[1].1[j] - w[0].1[j]).abs();
            assert!(d <= step * (1.0 + 1e-9), "t = {}: actuator {} moved {d} > {step}", w[1].0, j + 1);
        }
    }
    // The plant clips only while a recovered actuator slews from its locked value (τ1 at 100 s).
    for (t, _, clipped) in &rec.rows {
        assert!(!clipped || (100.0..101.0).contains(t), "clipped at t = {t}");
    }
}

/// With rate limits the QP bank scales the compensators' changes back together where the
/// total's change would leave the rate box, so the most likely compensator may use the whole
/// rate budget: over the whole run it tracks no worse than the fixed bank, whose clipping
/// the plant absorbs, loses less force to clipping (only while a recovered actuator slews from
/// its locked value), and no solve falls back.
#[test]
fn rate_limited_qp_tracks_no_worse_than_the_fixed_bank() {
    let name = "ch6_lock_in_place_rate_limited";
    let fixed = run(name, AllocationMode::Fixed);
    let qp = run(name, AllocationMode::Qp);
    assert!(fixed.saturation_fraction > 0.0, "{name}: the fixed bank must meet the limits");
    assert!(
        qp.tracking.rms <= fixed.tracking.rms,
        "{name}: QP rms {} > fixed {}",
        qp.tracking.rms,
        fixed.tracking.rms
    );
    assert!(
        qp.tracking.peak <= fixed.tracking.peak,
        "{name}: QP peak {} > fixed {}",
        qp.tracking.peak,
        fixed.tracking.peak
    );
    assert!(
        qp.force_error_rms < fixed.force_error_rms && qp.saturation_fraction < fixed.saturation_fraction,
        "{name}: QP lost {} on {} of the steps vs fixed {} on {}",
        qp.force_error_rms,
        qp.saturation_fraction,
        fixed.force_error_rms,
        fixed.saturation_fraction
    );
    assert_eq!(qp.solver_fallbacks, 0, "{name}: fallbacks");
}
