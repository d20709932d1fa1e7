//! The ch. 8 helicopter scenarios end to end: the thesis's run converges after the failure and
//! mass drop (fixed and QP) with the body within 1 cm and 0.01 rad of the reference at the end,
//! the full banks hold every pattern (299 and 42, none left out), the limited variant makes
//! the fixed bank clip while the QP stays inside the limits (also on the 299-pattern bank, over
//! a shortened window, where the fixed bank clips only after the failure and the QP tracks no
//! worse), and `[[parameter_change]]` changes the plant at its time and only then.

use crate::common::{assert_converges, assert_qp_loses_nothing_and_tracks_no_worse, scenario};
use afc::metrics::Summary;
use afc::record::{RecordError, Recorder, RunInfo, StepView};
use afc::scenario::{AllocationMode, Overrides};

/// Keeps the output error of every step (and the time).
#[derive(Default)]
struct Errors {
    rows: Vec<(f64, Vec<f64>)>,
}
impl Recorder for Errors {
    fn begin(&mut self, _: &RunInfo) -> Result<(), RecordError> {
        Ok(())
    }
    fn step(&mut self, v: &StepView<'_>) -> Result<(), RecordError> {
        self.rows.push((v.t, v.error.to_vec()));
        Ok(())
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}

fn run(name: &str, edits: &[(&str, &str)], mode: AllocationMode) -> (Summary, Errors) {
    let sc = scenario(name, edits);
    let mut built = sc
        .build(Overrides {
            allocation: Some(mode),
            solver: None,
        })
        .unwrap();
    let mut errors = Errors::default();
    built.simulation.run(&built.info, &mut [&mut built.metrics, &mut errors]).unwrap();
    (built.metrics.summary(built.patterns_left_out.clone()), errors)
}

/// After the failure: height within 1 cm, roll and pitch within 0.01 rad at the end (the last
/// second, not only the last sample).
fn assert_body_on_reference(e: &Errors, end: f64) {
    for (t, err) in e.rows.iter().filter(|(t, _)| *t >= end - 1.0) {
        assert!(err[0].abs() < 0.01, "t = {t}: height error {} m", err[0]);
        assert!(
            err[1].abs() < 0.01 && err[2].abs() < 0.01,
            "t = {t}: roll/pitch error {:?} rad",
            &err[1..]
        );
    }
}

#[test]
fn ch8_concurrent_failure_converges_with_the_body_on_its_reference() {
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let (s, e) = run("ch8_concurrent_failure", &[], mode);
        assert_eq!(s.segments.len(), 2);
        assert_eq!(s.patterns.len(), 3);
        assert_converges(&s);
        assert_body_on_reference(&e, 200.0);
        // the failure and the mass drop do disturb the body: the check is not vacuous
        assert!(s.segments[1].peak > 0.01, "segment 2 peak {}", s.segments[1].peak);
    }
}

#[test]
fn ch8_full_banks_hold_every_pattern() {
    for (name, count) in [("ch8_full_bank", 299), ("ch8_leg_units", 42), ("ch8_full_bank_limited", 299)] {
        let built = scenario(name, &[]).build(Overrides::default()).unwrap();
        assert_eq!(built.simulation.bank.len(), count, "{name}");
        assert!(
            built.patterns_left_out.is_empty(),
            "{name}: every pattern keeps rank 3: {:?}",
            built.patterns_left_out
        );
    }
    // with a leg as the unit, a failed leg takes both of its joints
    let built = scenario("ch8_leg_units", &[]).build(Overrides::default()).unwrap();
    let p = built.simulation.bank.patterns().find(|p| p.failed_units == vec![0, 2, 4]).unwrap();
    assert_eq!(p.failed, vec![0, 2, 4, 6, 8, 10]);
}

#[test]
fn ch8_limited_the_fixed_bank_clips_and_the_qp_stays_inside() {
    // 70 s (20 s after the failure) keeps the test short; the 200 s numbers are in the docs
    let edits = [("duration = 200.0", "duration = 70.0")];
    let (fixed, _) = run("ch8_concurrent_failure_limited", &edits, AllocationMode::Fixed);
    let (qp, e) = run("ch8_concurrent_failure_limited", &edits, AllocationMode::Qp);
    assert!(
        fixed.saturation_fraction > 0.5 && fixed.force_error_rms > 1.0,
        "the limits must make the fixed bank saturate: {} of the steps, {} lost",
        fixed.saturation_fraction,
        fixed.force_error_rms
    );
    assert_qp_loses_nothing_and_tracks_no_worse("ch8_concurrent_failure_limited", &fixed, &qp);
    assert!(qp.limit_fraction > 0.5, "the QP should use the limits, not avoid them");
    assert_converges(&qp);
    assert_body_on_reference(&e, 70.0);
}

#[test]
fn ch8_full_bank_limited_the_qp_loses_nothing_and_tracks_no_worse() {
    // The 299-pattern bank with the failure and the mass drop moved from 50 s to 2 s, 4 s in
    // all (the 200 s runs are in docs/systems/ch8.md). Before the failure the limits should
    // hardly bind (with γ_θ = 1000 the start-up rang and the fixed bank's clipping trimmed it,
    // so the QP tracked worse there); after it the fixed bank clips and the QP delivers
    // everything, inside the limits.
    let edits = [
        ("start = 50.0", "start = 2.0"),
        ("start = 50.0", "start = 2.0"),
        ("start = 50.0", "start = 2.0"),
        ("time = 50.0", "time = 2.0"),
        ("duration = 200.0", "duration = 4.0"),
    ];
    let (fixed, _) = run("ch8_full_bank_limited", &edits, AllocationMode::Fixed);
    let (qp, _) = run("ch8_full_bank_limited", &edits, AllocationMode::Qp);
    assert_eq!(fixed.segments.len(), 2);
    // (the start-up touches the knee limits on ≈ 65 steps, 3 % of the first 2 s; at γ_θ = 1000
    // it clipped on 43 % of them)
    assert!(
        fixed.segments[0].saturation_fraction < 0.05,
        "start-up clipped on {} of the steps",
        fixed.segments[0].saturation_fraction
    );
    assert!(fixed.segments[1].saturation_fraction > 0.9 && fixed.force_error_rms > 100.0);
    assert_eq!(qp.saturation_fraction, 0.0);
    for (f, q) in fixed.segments.iter().zip(&qp.segments) {
        assert!(
            q.rms <= f.rms * (1.0 + 1e-3),
            "segment {}–{} s: QP rms {} > fixed {}",
            f.start_s,
            f.end_s,
            q.rms,
            f.rms
        );
    }
    assert_qp_loses_nothing_and_tracks_no_worse("ch8_full_bank_limited", &fixed, &qp);
    assert!(qp.estimates_inside_boxes && fixed.estimates_inside_boxes);
}

#[test]
fn ch8_parameter_change_acts_at_its_time_and_only_then() {
    let short = [("duration = 200.0", "duration = 60.0")];
    let (_, with) = run("ch8_concurrent_failure", &short, AllocationMode::Fixed);
    let edits = [
        ("duration = 200.0", "duration = 60.0"),
        ("value = 450.0", "value = 500.0"), // "changes" M_c to its own value: no change
    ];
    let (_, without) = run("ch8_concurrent_failure", &edits, AllocationMode::Fixed);
    let first = with
        .rows
        .iter()
        .zip(without.rows.iter())
        .position(|(a, b)| a.1 != b.1)
        .expect("the mass drop changes the run");
    // identical up to the sample at 50 s (the change acts from that sample's interval on, so
    // the outputs first differ one sample later)
    assert_eq!(first, 50_001, "first difference at t = {}", with.rows[first].0);
    // a bad parameter name or time is a scenario error naming the field
    let bad = scenario("ch8_concurrent_failure", &[]);
    let text = bad.text().replace("parameter = \"m_c\"", "parameter = \"m_p\"");
    let err = afc::scenario::parse("x", "x.toml", &text).unwrap_err();
    assert_eq!(err.field, "parameter_change[0].parameter", "{err}");
    assert!(err.message.contains("`m_c`, `i_r`, `i_p`"), "{err}");
    let text = bad.text().replace("time = 50.0", "time = 250.0");
    let err = afc::scenario::parse("x", "x.toml", &text).unwrap_err();
    assert_eq!(err.field, "parameter_change[0].time", "{err}");
    let text = bad.text().replace("value = 450.0", "value = -450.0");
    let err = afc::scenario::parse("x", "x.toml", &text).unwrap_err();
    assert_eq!(err.field, "parameter_change[0].value", "{err}");
}
