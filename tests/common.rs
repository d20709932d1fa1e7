//! Shared helpers of the integration tests.

use afc::scenario::{self, Overrides, Scenario};
use std::io::Write as _;
use std::process::Command;

/// Whether the `mcap` Python package imports (`python3 -c "import mcap"`), for the checks
/// by the official reader. With `CI` set it must (CI installs it), so its absence fails
/// `test`; elsewhere the checks are skipped with a notice, written straight to stderr so
/// that the test harness does not swallow it.
pub fn python_mcap(test: &str) -> bool {
    let why = match Command::new("python3").args(["-c", "import mcap"]).output() {
        Ok(o) if o.status.success() => return true,
        Ok(o) => String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("").trim().to_string(),
        Err(e) => e.to_string(),
    };
    assert!(
        std::env::var_os("CI").is_none(),
        "{test}: CI is set but the `mcap` Python package is not importable (pip install mcap): {why}"
    );
    let _ = writeln!(
        std::io::stderr().lock(),
        "notice: {test}: the checks by the official Python reader are skipped: `python3 -c 'import mcap'` failed ({why})"
    );
    false
}

/// SplitMix64: seeded, tiny, enough for test inputs.
pub struct Rng(pub u64);
impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A built-in scenario, optionally edited (each `(from, to)` replaced once; panics if absent
/// so a stale edit cannot silently test the unedited file).
pub fn scenario(name: &str, edits: &[(&str, &str)]) -> Scenario {
    let mut text = afc::scenario::builtin::find(name)
        .unwrap_or_else(|| panic!("no built-in {name}"))
        .to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "edit `{from}` not found in {name}");
        text = text.replacen(from, to, 1);
    }
    scenario::parse(name, &format!("{name}.toml"), &text).unwrap_or_else(|e| panic!("{e}"))
}

pub fn overrides(mode: afc::scenario::AllocationMode) -> Overrides {
    Overrides {
        allocation: Some(mode),
        solver: None,
    }
}

/// Runs a scenario to the end through the library's entry point ([`afc::run`], no files) and
/// returns its summary; panics unless the run completed.
pub fn run_summary(sc: &Scenario, mode: afc::scenario::AllocationMode) -> afc::metrics::Summary {
    let report = afc::run(sc, afc::RunOptions::default().allocation(mode)).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
    assert_eq!(report.status, afc::Status::Completed, "{} ({mode}): {:?}", sc.name, report.stop);
    report.summary
}

/// A built-in scenario run to the end (see [`run_summary`]).
pub fn run(name: &str, mode: afc::scenario::AllocationMode) -> afc::metrics::Summary {
    run_summary(&scenario(name, &[]), mode)
}

/// The acceptance check of every thesis run: in every segment between failure events the peak
/// over the segment's last 10 % is at most 5 % of the segment's peak (or below 1e-3), every
/// estimate stays inside its box, and no QP solve fell back.
pub fn assert_converges(s: &afc::metrics::Summary) {
    assert!(
        s.estimates_inside_boxes,
        "{} {}: an estimate left its box",
        s.scenario, s.allocation
    );
    assert_eq!(s.solver_fallbacks, 0, "{} {}: solver fallbacks", s.scenario, s.allocation);
    for g in &s.segments {
        assert!(
            g.tail_peak <= 0.05 * g.peak || g.tail_peak < 1e-3,
            "{} {} segment {}–{} s: peak {:e}, tail peak {:e}, final {:e}",
            s.scenario,
            s.allocation,
            g.start_s,
            g.end_s,
            g.peak,
            g.tail_peak,
            g.last
        );
    }
}

/// [`assert_converges`], and the last sample of every segment is low too (at most 5 % of the
/// segment's peak, or of 0.02).
pub fn assert_converges_to_the_end(s: &afc::metrics::Summary) {
    assert_converges(s);
    for g in &s.segments {
        assert!(
            g.last <= 0.05 * g.peak.max(0.02),
            "{} {} segment {}–{} s: peak {:e}, final {:e}",
            s.scenario,
            s.allocation,
            g.start_s,
            g.end_s,
            g.peak,
            g.last
        );
    }
}

/// The limit-aware check on a run pair: the QP loses at most 1 % of the generalized force the
/// fixed bank loses to clipping (or below 1e-6), and tracks no worse (whole-run RMS).
pub fn assert_qp_loses_nothing_and_tracks_no_worse(what: &str, fixed: &afc::metrics::Summary, qp: &afc::metrics::Summary) {
    assert!(
        qp.force_error_rms <= 0.01 * fixed.force_error_rms || qp.force_error_rms < 1e-6,
        "{what}: QP lost {} vs fixed {}",
        qp.force_error_rms,
        fixed.force_error_rms
    );
    assert!(
        qp.tracking.rms <= fixed.tracking.rms,
        "{what}: QP rms {} > fixed {}",
        qp.tracking.rms,
        fixed.tracking.rms
    );
}
