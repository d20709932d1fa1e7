//! Fixed rules: every rule gives `B A = I`; `select` uses only the listed actuators; `share`
//! gives equal effort inside a group; `pinv` is the W-weighted minimum-norm map.

use afc_allocation::{AllocError, FixedAllocator, FixedRule, LocalMap};
use nalgebra::{DMatrix, DVector};

fn mat(n: usize, h: usize, seed: u64) -> DMatrix<f64> {
    let mut s = seed;
    DMatrix::from_fn(n, h, |_, _| {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0
    })
}

fn map(rule: FixedRule, b: &DMatrix<f64>) -> Result<DMatrix<f64>, AllocError> {
    let (n, h) = b.shape();
    let mut a = FixedAllocator::new(rule, n, h)?;
    let mut out = LocalMap::zeros(h, n);
    a.map_into(b, &mut out)?;
    Ok(out.map)
}

#[test]
fn every_rule_inverts_b() {
    for seed in 0..200 {
        let n = 2 + (seed % 2) as usize;
        let h = n + 1 + (seed % 5) as usize;
        let b = mat(n, h, seed);
        let w = DVector::from_fn(h, |j, _| 1.0 + j as f64);
        let sel: Vec<usize> = (0..n)
            .map(|k| (k * 2 + seed as usize) % h)
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let groups: Vec<Vec<usize>> = (0..n).map(|g| (0..h).filter(|j| j % n == g).collect()).collect();
        let mut rules = vec![FixedRule::Pinv(w.clone()), FixedRule::Share(groups.clone())];
        if sel.len() == n {
            rules.push(FixedRule::Select(sel.clone()));
        }
        for rule in rules {
            let a = map(rule.clone(), &b).unwrap();
            let id = &b * &a;
            assert!((id - DMatrix::identity(n, n)).amax() < 1e-9, "{rule:?}: B A ≠ I");
            match &rule {
                FixedRule::Select(s) => {
                    for j in (0..h).filter(|j| !s.contains(j)) {
                        assert!(a.row(j).amax() == 0.0, "select must leave actuator {j} idle");
                    }
                }
                FixedRule::Share(gs) => {
                    for g in gs {
                        for &j in g {
                            assert!((a.row(j) - a.row(g[0])).amax() < 1e-12, "share: unequal effort in a group");
                        }
                    }
                }
                FixedRule::Pinv(w) => {
                    // minimum W-norm: A = W⁻¹Bᵀ(BW⁻¹Bᵀ)⁻¹, i.e. W A lies in the row space of B
                    let wa = DMatrix::from_diagonal(w) * &a;
                    let proj = b.transpose() * (&b * b.transpose()).try_inverse().unwrap() * &b;
                    assert!((&proj * &wa - &wa).amax() < 1e-9 * (1.0 + wa.amax()));
                }
            }
        }
    }
}

#[test]
fn singular_and_malformed_rules_are_errors_not_panics() {
    let b = DMatrix::from_row_slice(2, 3, &[2.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    // actuators 1 and 2 push the same direction: selecting them is singular
    assert_eq!(map(FixedRule::Select(vec![0, 1]), &b), Err(AllocError::RankDeficient { n: 2 }));
    assert!(matches!(
        FixedAllocator::new(FixedRule::Select(vec![0]), 2, 3),
        Err(AllocError::Invalid { .. })
    ));
    assert!(matches!(
        FixedAllocator::new(FixedRule::Select(vec![0, 7]), 2, 3),
        Err(AllocError::Invalid { .. })
    ));
    assert!(matches!(
        FixedAllocator::new(FixedRule::Pinv(DVector::from_vec(vec![1.0, -1.0, 1.0])), 2, 3),
        Err(AllocError::Invalid { .. })
    ));
    assert!(matches!(
        FixedAllocator::new(FixedRule::Share(vec![vec![0, 1], vec![1, 2]]), 2, 3),
        Err(AllocError::Invalid { .. })
    ));
    // and the thesis's choice is fine
    assert!(map(FixedRule::Select(vec![1, 2]), &b).is_ok());
}

/// `GramFactor` applies the `pinv` map without forming it: `W⁻¹Bᵀ(G⁻¹ s)` equals `A s` for the
/// map `A` of `weighted_pinv_into`, on any selection of columns of a larger `B`, and it refuses
/// the same rank-deficient selections.
#[test]
fn gram_factor_applies_the_pinv_map() {
    use afc_allocation::GramFactor;
    for seed in 0..200u64 {
        let m = 12;
        let all = mat(3, m, seed);
        let selected: Vec<usize> = (0..m).filter(|j| !(j + seed as usize).is_multiple_of(4)).collect();
        let h = selected.len();
        let w = DVector::from_fn(h, |r, _| 0.5 + r as f64);
        let b = DMatrix::from_fn(3, h, |i, r| all[(i, selected[r])]);
        let a = map(FixedRule::Pinv(w.clone()), &b).expect("full rank");
        let cols: Vec<[f64; 3]> = (0..m).map(|j| [all[(0, j)], all[(1, j)], all[(2, j)]]).collect();
        let inv_w: Vec<f64> = w.iter().map(|x| 1.0 / x).collect();
        let f = GramFactor::<3>::of_selected(&cols, &selected, &inv_w).expect("full rank");
        let s = [1.0 - seed as f64 * 0.01, 2.0, -0.5];
        let z = f.solve(&s);
        let expect = &a * DVector::from_column_slice(&s);
        for r in 0..h {
            let c = &cols[selected[r]];
            let got = (c[0] * z[0] + c[1] * z[1] + c[2] * z[2]) * inv_w[r];
            assert!(
                (got - expect[r]).abs() <= 1e-12 * (1.0 + expect.amax()),
                "seed {seed} row {r}: {got} vs {}",
                expect[r]
            );
        }
    }
    // two columns cannot span three forces
    let all = mat(3, 4, 7);
    let cols: Vec<[f64; 3]> = (0..4).map(|j| [all[(0, j)], all[(1, j)], all[(2, j)]]).collect();
    assert!(GramFactor::<3>::of_selected(&cols, &[0, 2], &[1.0, 1.0]).is_none());
    assert!(map(
        FixedRule::Pinv(DVector::from_element(2, 1.0)),
        &DMatrix::from_fn(3, 2, |i, r| all[(i, [0, 2][r])])
    )
    .is_err());
}
