//! QP allocator: KKT optimality on seeded random problems, agreement with Clarabel's own
//! (unpolished) solution, closed-form path = forced Clarabel, local map consistency, and the
//! interior map = the fixed `pinv` map = `W⁻¹Bᵀ(BW⁻¹Bᵀ)⁻¹` formed independently.

use afc_allocation::{kkt_residuals, Bounds, FixedAllocator, FixedRule, LocalMap, QpAllocator, QpSettings, SolvePath};
use nalgebra::{DMatrix, DVector};

/// SplitMix64: a tiny seeded generator so every run draws the same problems.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn index(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// What kind of random problem to draw.
#[derive(Clone, Copy, Debug)]
enum Kind {
    /// generous box: the unconstrained minimizer is usually inside
    Loose,
    /// tight box: several bounds active, demand still attainable
    Tight,
    /// demand far beyond what the box allows
    Unattainable,
}

struct Problem {
    b: DMatrix<f64>,
    w: DVector<f64>,
    up: DVector<f64>,
    bounds: Bounds,
    d: DVector<f64>,
}

fn draw(rng: &mut Rng, kind: Kind) -> Problem {
    let n = 2 + rng.index(2);
    let h = (n + 1).max(3) + rng.index(12 - (n + 1).max(3) + 1);
    let b = DMatrix::from_fn(n, h, |_, _| rng.uniform(-2.0, 2.0));
    let w = DVector::from_fn(h, |_, _| {
        if rng.index(4) == 0 {
            rng.uniform(10.0, 100.0)
        } else {
            rng.uniform(0.5, 2.0)
        }
    });
    let up = if rng.index(3) == 0 {
        DVector::from_fn(h, |_, _| rng.uniform(-0.3, 0.3))
    } else {
        DVector::zeros(h)
    };
    let width = match kind {
        Kind::Loose => 50.0,
        Kind::Tight | Kind::Unattainable => 1.0,
    };
    let lower = DVector::from_fn(h, |_, _| -rng.uniform(0.2, 1.0) * width);
    let upper = DVector::from_fn(h, |_, _| rng.uniform(0.2, 1.0) * width);
    // An attainable demand: B times a point inside the box.
    let inside = DVector::from_fn(h, |j, _| rng.uniform(0.3 * lower[j], 0.9 * upper[j]));
    let mut d = &b * inside;
    if let Kind::Unattainable = kind {
        d *= 40.0;
    }
    Problem {
        b,
        w,
        up,
        bounds: Bounds { lower, upper },
        d,
    }
}

fn allocator(p: &Problem, force: bool) -> QpAllocator {
    let settings = QpSettings {
        solver: if force {
            afc_allocation::SolverChoice::Clarabel
        } else {
            afc_allocation::SolverChoice::Auto
        },
        ..QpSettings::default()
    };
    let mut a = QpAllocator::new(p.b.nrows(), p.w.clone(), &p.bounds, settings).unwrap();
    a.b.copy_from(&p.b);
    a.demand.copy_from(&p.d);
    a.bounds = p.bounds.clone();
    a.preferred.copy_from(&p.up);
    a
}

#[test]
fn kkt_holds_on_random_problems_and_agrees_with_clarabel() {
    let mut rng = Rng(20261212);
    let mut counts = [0usize; 3];
    let mut active_seen = 0;
    let mut unattainable_seen = 0;
    for case in 0..1200 {
        let kind = [Kind::Loose, Kind::Tight, Kind::Unattainable][case % 3];
        let p = draw(&mut rng, kind);
        let slack = QpSettings::default().slack_weight;

        let mut auto = allocator(&p, false);
        let sol = auto.solve().unwrap().clone();
        assert_ne!(
            sol.path,
            SolvePath::Fallback,
            "case {case} ({kind:?}) needed the fallback: {:?}",
            sol.clarabel_status
        );
        let rep = kkt_residuals(&p.b, &p.w, &p.up, &p.bounds, &p.d, slack, &sol.u, 1e-7);
        assert!(rep.worst() < 1e-6, "case {case} ({kind:?}): KKT {rep:?}");
        counts[match sol.path {
            SolvePath::ClosedForm => 0,
            SolvePath::ActiveSet | SolvePath::Clarabel => 1,
            SolvePath::Fallback => 2,
        }] += 1;
        active_seen += (auto.local_map().active_count() > 0) as usize;
        unattainable_seen += sol.unattainable as usize;

        // Local map reproduces the solution.
        let mut u = DVector::zeros(p.w.len());
        auto.local_map().apply_into(&p.d, &mut u);
        assert!(
            (&u - &sol.u).amax() <= 1e-9 * (1.0 + sol.u.amax()),
            "case {case}: local map inconsistent"
        );

        // Forced Clarabel gives the same answer, and so does Clarabel's raw iterate.
        let mut forced = allocator(&p, true);
        let fsol = forced.solve().unwrap().clone();
        assert_eq!(fsol.path, SolvePath::Clarabel, "case {case}: {:?}", fsol.clarabel_status);
        let scale = 1.0 + sol.u.amax();
        assert!((&fsol.u - &sol.u).amax() <= 1e-6 * scale, "case {case}: forced clarabel differs");
        let raw = forced.clarabel_raw();
        assert!(
            (raw - &sol.u).amax() <= 1e-6 * scale,
            "case {case} ({kind:?}): raw clarabel {raw} vs {}",
            sol.u
        );
        assert_eq!(
            rep.unattainable, sol.unattainable,
            "case {case}: the KKT reading must match the allocator's"
        );
    }
    // The sample must exercise every regime, or the test proves less than it claims.
    assert!(counts[0] > 100 && counts[1] > 300, "paths {counts:?}");
    assert!(
        active_seen > 300 && unattainable_seen > 200,
        "active {active_seen}, unattainable {unattainable_seen}"
    );
}

/// `W⁻¹Bᵀ(BW⁻¹Bᵀ)⁻¹` formed directly with nalgebra's own products and inverse, independent of
/// the crate's kernels.
fn pinv_by_nalgebra(b: &DMatrix<f64>, w: &DVector<f64>) -> DMatrix<f64> {
    let w_inv = DMatrix::from_diagonal(&w.map(|x| 1.0 / x));
    let gram = b * &w_inv * b.transpose();
    let gram_inv = gram.try_inverse().expect("random B has full row rank");
    &w_inv * b.transpose() * gram_inv
}

#[test]
fn no_active_bound_reduces_to_fixed_pinv() {
    let mut rng = Rng(7);
    let cases = 200;
    let mut checked = 0;
    for case in 0..cases {
        let p = draw(&mut rng, Kind::Loose);
        let mut qp = allocator(&p, false);
        qp.preferred.fill(0.0);
        let sol = qp.solve().unwrap().clone();
        if sol.path != SolvePath::ClosedForm {
            continue;
        }
        checked += 1;
        let (n, h) = p.b.shape();
        let mut fixed = FixedAllocator::new(FixedRule::Pinv(p.w.clone()), n, h).unwrap();
        let mut map = LocalMap::zeros(h, n);
        fixed.map_into(&p.b, &mut map).unwrap();
        // the QP's interior map and the fixed pinv rule share one kernel: the same numbers
        assert_eq!(map.map, qp.local_map().map, "case {case}: maps must be the same numbers");
        assert!(qp.local_map().offset.amax() == 0.0);
        // and that kernel is the weighted pseudo-inverse
        let expected = pinv_by_nalgebra(&p.b, &p.w);
        let err = (&map.map - &expected).amax();
        assert!(
            err <= 1e-12 * expected.amax(),
            "case {case} ({n} × {h}): the map differs from W⁻¹Bᵀ(BW⁻¹Bᵀ)⁻¹ by {err:e}"
        );
    }
    assert!(checked >= cases * 3 / 4, "only {checked} of {cases} cases took the closed form");
}
