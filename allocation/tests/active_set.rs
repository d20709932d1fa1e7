//! The active-set fast path against the reference (Clarabel on every solve, then the same
//! exact polish): same active set, same attainability decision, the same solution to 1e-9
//! relative, and KKT residuals at rounding level on every fast answer.

mod common;

use afc_allocation::{kkt_residuals, ClarabelStatus, QpAllocator, QpSettings, QpSolution, RowState, SolvePath, SolverChoice};
use common::{allocator, draw, load, resized, Kind, Problem, Rng, KINDS};
use nalgebra::DVector;

/// Agreement of a fast answer with the reference answer on the same problem.
#[derive(Debug)]
struct Agreement {
    /// rows whose state differs but that are weakly active in both answers (at the bound to
    /// 1e-9 and with a multiplier below 1e-9 of the problem's scale): both sets are optimal
    degenerate_rows: usize,
    /// the reference called the demand unattainable (its stage 1 did not return `Solved`) but
    /// the fast path returned a certified exact solution ([`assert_exact_solution`])
    reference_missed_attainable: bool,
}

/// An independent certificate that `u` solves the exact problem (so the demand is attainable
/// and `u` is its answer): inside the box, `B u = d` to 1e-8 of the size of the terms of `B u`,
/// and the KKT conditions of the exact reading to 1e-9.
fn assert_exact_solution(p: &Problem, s: &QpSolution, what: &str) {
    let (n, h) = p.dims();
    for j in 0..h {
        let (lo, hi) = (p.bounds.lower[j], p.bounds.upper[j]);
        assert!(
            s.u[j] <= hi + 1e-12 * (1.0 + hi.abs()) && s.u[j] >= lo - 1e-12 * (1.0 + lo.abs()),
            "{what}: row {j} outside its box"
        );
    }
    let xi = &p.d - &p.b * &s.u;
    let size = (0..n)
        .map(|i| p.d[i].abs() + (0..h).map(|j| (p.b[(i, j)] * s.u[j]).abs()).sum::<f64>())
        .fold(0.0, f64::max);
    assert!(xi.amax() <= 1e-8 * size, "{what}: B u − d = {xi:?}");
    let rep = kkt_residuals(&p.b, &p.w, &p.up, &p.bounds, &p.d, 1e300, &s.u, 1e-9);
    assert!(
        rep.stationarity <= 1e-9 && rep.dual <= 1e-9 && rep.primal <= 1e-12,
        "{what}: exact KKT {rep:?}"
    );
}

fn relative_gap(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).amax() / (1.0 + a.amax().max(b.amax()))
}

/// Panics with `what` unless `fast` and `reference` are the same answer.
fn assert_same(p: &Problem, fast: &mut QpAllocator, reference: &mut QpAllocator, what: &str) -> Agreement {
    // (the fast path forms its local map on request; both are formed here)
    let (fast_map, reference_map) = (fast.local_map().clone(), reference.local_map().clone());
    let (fs, rs) = (fast.solution(), reference.solution());
    if fs.unattainable != rs.unattainable {
        // Only one way round, and only with a certificate: Clarabel's stage 1 can miss a
        // solution that needs efforts far beyond the demand's scale (its stopping tests are
        // relative) and then the reference answers the slack problem; the fast path found the
        // exact solution and it is checked here independently. The other way round (fast:
        // unattainable, reference: solved stage 1) the fast path has a separating direction,
        // so it would be a real disagreement.
        assert!(
            !fs.unattainable && !matches!(rs.clarabel_exact_status, Some(ClarabelStatus::Solved)),
            "{what}: attainability differs ({:?} vs {:?}, reference stage 1 {:?})",
            fs.path,
            rs.path,
            rs.clarabel_exact_status
        );
        assert_exact_solution(p, fs, what);
        eprintln!(
            "{what}: the reference's stage 1 ({:?}) missed an attainable demand; the fast answer is certified exact",
            rs.clarabel_exact_status
        );
        return Agreement {
            degenerate_rows: 0,
            reference_missed_attainable: true,
        };
    }
    let du = relative_gap(&fs.u, &rs.u);
    assert!(
        du <= 1e-9,
        "{what}: u differs by {du:e} relative\n fast {:?}\n ref  {:?}",
        fs.u,
        rs.u
    );
    let dl = relative_gap(&fs.force_multiplier, &rs.force_multiplier);
    assert!(dl <= 1e-7, "{what}: λ differs by {dl:e} relative");
    let mut agreement = Agreement {
        degenerate_rows: 0,
        reference_missed_attainable: false,
    };
    let (fr, rr) = (&fast_map.rows, &reference_map.rows);
    let scale = fs.force_multiplier.amax() * p.b.amax() + 1e-300;
    for j in 0..fr.len() {
        if fr[j] == rr[j] {
            continue;
        }
        let weak = |rows: &[RowState], s: &QpSolution| match rows[j] {
            RowState::Free => true,
            RowState::AtUpper | RowState::AtLower => s.bound_multiplier[j].abs() <= 1e-9 * scale,
        };
        let at_bound = [p.bounds.lower[j], p.bounds.upper[j]]
            .iter()
            .any(|&bd| bd.is_finite() && (fs.u[j] - bd).abs() <= 1e-9 * (1.0 + bd.abs()));
        assert!(
            at_bound && weak(fr, fs) && weak(rr, rs),
            "{what}: row {j} is {:?} (fast) but {:?} (reference)\n fast rows {fr:?}\n ref  rows {rr:?}",
            fr[j],
            rr[j]
        );
        agreement.degenerate_rows += 1;
    }
    if agreement.degenerate_rows == 0 {
        let dm = (&fast_map.map - &reference_map.map).amax();
        assert!(
            dm <= 1e-12 * (1.0 + reference_map.map.amax()),
            "{what}: local maps differ by {dm:e}"
        );
    }
    agreement
}

/// KKT residuals of an answer, computed independently from `u` alone (the crate's check);
/// returns the worst one. Bounded by 1e-7 in the exact reading (a barely attainable demand
/// needs nearly dependent free columns, whose ill-conditioning shows in the force residual) and
/// 1e-6 in the unattainable one (the check's own λ = ρ_s (d − B u) carries ρ_s times the
/// rounding of `B u`); the seeded test counts how many exceed 1e-9. When the unmet force is
/// tiny (≤ 1e-6) the two readings cannot be told apart, so only then may the better-fitting
/// reading differ from the answer's.
fn assert_kkt(p: &Problem, s: &QpSolution, what: &str) -> f64 {
    let rep = kkt_residuals(&p.b, &p.w, &p.up, &p.bounds, &p.d, QpSettings::default().slack_weight, &s.u, 1e-9);
    let bound = if rep.unattainable { 1e-6 } else { 1e-7 };
    assert!(rep.worst() <= bound, "{what}: KKT residuals {rep:?}");
    let unmet = s.residual.amax() / (1.0 + p.d.amax());
    if !s.unattainable || unmet > 1e-6 {
        assert_eq!(
            rep.unattainable, s.unattainable,
            "{what}: the KKT reading must match the allocator's"
        );
    }
    rep.worst()
}

/// Per-path tallies, printed so a run shows what it covered.
#[derive(Debug, Default)]
struct Tally {
    cases: usize,
    closed_form: usize,
    active_set: usize,
    rejected: usize,
    unattainable: usize,
    infinite_sides: usize,
    active_rows: usize,
    max_active: usize,
    warm_from_previous: usize,
    iterations: u64,
    max_iterations: u32,
    degenerate_rows: usize,
    reference_missed_attainable: usize,
    /// fast answers whose KKT residual exceeds 1e-9, and the largest residual
    kkt_above_1e9: usize,
    kkt_worst: f64,
}

impl Tally {
    fn add(&mut self, p: &Problem, s: &QpSolution, a: &QpAllocator) {
        self.cases += 1;
        match s.path {
            SolvePath::ClosedForm => self.closed_form += 1,
            SolvePath::ActiveSet => self.active_set += 1,
            SolvePath::Clarabel => self.rejected += 1,
            SolvePath::Fallback => panic!("the fallback ran"),
        }
        self.unattainable += s.unattainable as usize;
        self.infinite_sides += p.bounds.lower.iter().chain(p.bounds.upper.iter()).any(|x| !x.is_finite()) as usize;
        let active = a.active_rows().iter().filter(|r| r.is_active()).count();
        self.active_rows += active;
        self.max_active = self.max_active.max(active);
        self.iterations += s.active_set_iterations as u64;
        self.max_iterations = self.max_iterations.max(s.active_set_iterations);
    }
}

/// ≥ 10 000 seeded random problems, a third of each kind, each warm-started from the previous
/// problem's answer.
#[test]
fn fast_path_matches_clarabel_on_random_problems() {
    let mut rng = Rng(0xFA57_0007);
    let mut tally = Tally::default();
    let mut previous: Vec<RowState> = Vec::new();
    let mut previous_unattainable = false;
    const CASES: usize = 10_500;
    for case in 0..CASES {
        let kind = KINDS[case % 3];
        let p = draw(&mut rng, kind);
        let (_, h) = p.dims();
        let what = format!("case {case} ({kind:?}, n×h = {:?})", p.dims());
        let mut fast = allocator(&p, SolverChoice::Auto);
        fast.set_warm_start(&resized(&previous, h), previous_unattainable).unwrap();
        tally.warm_from_previous += previous.iter().any(|r| r.is_active()) as usize;
        let fs = fast.solve().unwrap().clone();
        let mut reference = allocator(&p, SolverChoice::Clarabel);
        let rs = reference.solve().unwrap().clone();
        assert_eq!(
            rs.path,
            SolvePath::Clarabel,
            "{what}: the reference must be Clarabel's ({:?})",
            rs.clarabel_status
        );
        tally.add(&p, &fs, &fast);
        let agreement = assert_same(&p, &mut fast, &mut reference, &what);
        tally.degenerate_rows += agreement.degenerate_rows;
        tally.reference_missed_attainable += agreement.reference_missed_attainable as usize;
        if fs.path == SolvePath::ActiveSet {
            let worst = assert_kkt(&p, &fs, &what);
            tally.kkt_above_1e9 += (worst > 1e-9) as usize;
            tally.kkt_worst = tally.kkt_worst.max(worst);
        }
        // The local map reproduces the solution.
        let mut u = DVector::zeros(h);
        fast.local_map().apply_into(&p.d, &mut u);
        assert!(relative_gap(&u, &fs.u) <= 1e-9, "{what}: local map inconsistent");
        previous = fast.local_map().rows.clone();
        previous_unattainable = fs.unattainable;
    }
    eprintln!("{tally:#?}");
    assert_eq!(tally.cases, CASES);
    // The sample must exercise every regime, or the test proves less than it claims.
    assert!(tally.closed_form > 1000 && tally.active_set > 5000, "{tally:?}");
    assert!(
        tally.unattainable > 2000 && tally.infinite_sides > 1500 && tally.max_active >= 8,
        "{tally:?}"
    );
    assert!(
        tally.kkt_above_1e9 <= CASES / 200,
        "{} answers with KKT residuals above 1e-9",
        tally.kkt_above_1e9
    );
    assert!(tally.reference_missed_attainable <= CASES / 1000, "{tally:?}");
    // The fast path answers essentially everything itself.
    assert!(tally.rejected <= CASES / 1000, "{} of {CASES} went to Clarabel", tally.rejected);
}

/// Consecutive solves of one allocator on a slowly moving demand (a control loop): the warm
/// start makes most solves cost one or two evaluations, and every answer is the reference's.
#[test]
fn warm_start_follows_a_moving_demand() {
    let mut rng = Rng(42);
    let mut total_iterations = 0u64;
    let mut fast_solves = 0u64;
    for run in 0..12 {
        let kind = [Kind::Tight, Kind::Unattainable][run % 2];
        let p0 = draw(&mut rng, kind);
        let mut p = p0.clone();
        let mut fast = allocator(&p, SolverChoice::Auto);
        let mut reference = allocator(&p, SolverChoice::Clarabel);
        for step in 0..200 {
            let phase = step as f64 * 0.01;
            p.d = &p0.d * (1.0 + 0.3 * phase.sin());
            load(&mut fast, &p);
            load(&mut reference, &p);
            let s = fast.solve().unwrap().clone();
            reference.solve().unwrap();
            assert_same(&p, &mut fast, &mut reference, &format!("run {run} step {step}"));
            if s.path == SolvePath::ActiveSet {
                total_iterations += s.active_set_iterations as u64;
                fast_solves += 1;
            }
        }
        assert_eq!(fast.counters().active_set_rejected, 0, "run {run}");
    }
    let mean = total_iterations as f64 / fast_solves as f64;
    eprintln!("{fast_solves} warm fast solves, {mean:.2} evaluations on average");
    assert!(
        fast_solves > 1000 && mean < 1.5,
        "{fast_solves} fast solves, {mean} evaluations each"
    );
}

/// Two problems taken from the bank in `ch6_lock_in_place_rate_limited` (QP mode).
#[test]
fn problems_from_the_rate_limited_bank() {
    use afc_allocation::Bounds;
    use nalgebra::DMatrix;
    let problem = |b: &[f64], d: &[f64], lo: &[f64], hi: &[f64], w: &[f64]| Problem {
        b: DMatrix::from_column_slice(d.len(), w.len(), b),
        w: DVector::from_column_slice(w),
        up: DVector::zeros(w.len()),
        bounds: Bounds {
            lower: DVector::from_column_slice(lo),
            upper: DVector::from_column_slice(hi),
        },
        d: DVector::from_column_slice(d),
    };
    // t = 52.8 s: attainable with u₁ at its lower bound and u₀ strictly inside its box (1.3e-4
    // below its upper bound). The reference (Clarabel, stage 1 `Solved`) classifies u₀ at its
    // upper bound too; with one free column for two forces its polish switches to the
    // regularized map and returns an "unattainable" answer that misses the demand by 2.6e-4 —
    // the only solve of the whole run where the two paths differ.
    let p = problem(
        &[2.0, 0.0, 1.0, 0.0, 0.0, 1.0],
        &[30.503711324540003, 15.231473987292262],
        &[-13.174263025732888, 56.185830230631645, 15.070230028316308],
        &[-12.840929692399556, 56.51916356396497, 15.40356336164964],
        &[100.0, 1.0, 1.0],
    );
    let mut fast = allocator(&p, SolverChoice::Auto);
    let s = fast.solve().unwrap().clone();
    assert_eq!(s.path, SolvePath::ActiveSet);
    assert_eq!(fast.local_map().rows, [RowState::Free, RowState::AtLower, RowState::Free]);
    assert_exact_solution(&p, &s, "t = 52.8 s");
    // The demand at the edge of the rate box, beyond it by 1.9e-8 relative: u₀ would need
    // 150.0000028 against its bound 150. The fast path proves it unattainable (margin ≫
    // rounding) and answers the slack problem; the reference's stage 1 says `AlmostSolved`
    // on such demands and its polish can fail (three fallbacks in that run).
    let p = problem(
        &[2.0, 0.0, 0.0, 1.0],
        &[300.0000055955111, 19.860069300158152],
        &[149.83080746066818, 19.693402840066685],
        &[150.0, 20.02673617340002],
        &[100.0, 1.0],
    );
    let mut fast = allocator(&p, SolverChoice::Auto);
    let s = fast.solve().unwrap().clone();
    assert_eq!(s.path, SolvePath::ActiveSet);
    assert!(s.unattainable);
    // (with ρ_s = 1e6 the slack optimum lies inside the box: u₀ ≈ 149.996)
    assert_eq!(fast.local_map().rows, [RowState::Free, RowState::Free]);
    assert_kkt(&p, &s, "edge of the rate box");
}

mod property {
    //! proptest: random problems (sizes, weights, preferred efforts, box widths, infinite sides,
    //! demands inside and beyond the attainable set) with random warm-start sets.

    use super::{assert_kkt, assert_same};
    use crate::common::{allocator, Problem};
    use afc_allocation::{Bounds, RowState, SolvePath, SolverChoice};
    use nalgebra::{DMatrix, DVector};
    use proptest::collection::vec;

    /// Cases the property runs (a fixed seed: every run draws the same ones).
    const CASES_RUN: u32 = 3000;
    use proptest::prelude::*;

    /// One actuator: weight, preferred effort, lower/upper width, which sides are infinite
    /// (0–5 both finite, 6 no upper, 7 no lower, 8 neither), the fraction of the box its share of
    /// the demand uses, and its warm-start state.
    type Row = (f64, f64, f64, f64, u8, f64, u8);

    fn row() -> impl Strategy<Value = Row> {
        (
            prop_oneof![3 => 0.5..2.0f64, 1 => 10.0..100.0f64],
            prop_oneof![2 => Just(0.0), 1 => -0.3..0.3f64],
            0.05..1.0f64,
            0.05..1.0f64,
            0u8..9,
            -1.0..1.0f64,
            0u8..3,
        )
    }

    prop_compose! {
        fn case()(n in 2usize..=3, extra in 0usize..=10)
            (n in Just(n),
             rows in vec(row(), (n + extra).min(12)),
             b in vec(-2.0..2.0f64, n * (n + extra).min(12)),
             width in prop_oneof![Just(1.0), Just(50.0)],
             scale in prop_oneof![2 => 0.0..1.0f64, 1 => 1.0..4.0f64],
             warm_unattainable in any::<bool>())
            -> (Problem, Vec<RowState>, bool)
        {
            let h = rows.len();
            let b = DMatrix::from_column_slice(n, h, &b);
            let lower = DVector::from_fn(h, |j, _| if rows[j].4 >= 7 { f64::NEG_INFINITY } else { -rows[j].2 * width });
            let upper = DVector::from_fn(h, |j, _| if rows[j].4 == 6 || rows[j].4 == 8 { f64::INFINITY } else { rows[j].3 * width });
            // a point of the box (finite stand-ins for infinite sides), scaled: inside for scale ≤ 1
            let inside = DVector::from_fn(h, |j, _| {
                let f = rows[j].5;
                if f >= 0.0 { f * upper[j].min(width) } else { -f * lower[j].max(-width) }
            });
            let d = &b * inside * scale;
            let problem = Problem {
                b,
                w: DVector::from_fn(h, |j, _| rows[j].0),
                up: DVector::from_fn(h, |j, _| rows[j].1),
                bounds: Bounds { lower, upper },
                d,
            };
            let warm = rows.iter().map(|r| [RowState::Free, RowState::AtLower, RowState::AtUpper][r.6 as usize]).collect();
            (problem, warm, warm_unattainable)
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: CASES_RUN,
            failure_persistence: None,
            rng_seed: proptest::test_runner::RngSeed::Fixed(std::env::var("AFC_PROPTEST_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0xAFC7)),
            ..ProptestConfig::default()
        })]

        #[test]
        fn fast_path_equals_clarabel_from_any_warm_start((p, warm, warm_unattainable) in case()) {
            let mut fast = allocator(&p, SolverChoice::Auto);
            fast.set_warm_start(&warm, warm_unattainable).unwrap();
            let fs = fast.solve().unwrap().clone();
            let mut reference = allocator(&p, SolverChoice::Clarabel);
            let rs = reference.solve().unwrap().clone();
            prop_assume!(rs.path == SolvePath::Clarabel, "the reference itself needed the fallback");
            prop_assert_ne!(fs.path, SolvePath::Fallback);
            assert_same(&p, &mut fast, &mut reference, "proptest case");
            if fs.path == SolvePath::ActiveSet {
                assert_kkt(&p, &fs, "proptest case");
            }
        }
    }
}
