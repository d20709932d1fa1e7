//! Fixed allocation rules `A = H (B H)⁺` (thesis §4.3.2, §6.2.2; docs/mathematics.md, "Fixed allocation").

use crate::error::AllocError;
use crate::linalg::{lu_in_place, lu_solve_in_place, weighted_pinv_into, MAX_N};
use crate::problem::{LocalMap, RowState};
use nalgebra::{DMatrix, DVector};

/// A named design-matrix rule. Indices are *local*: columns of the `B` handed to the allocator.
#[derive(Debug, Clone, PartialEq)]
pub enum FixedRule {
    /// Only the listed actuators work (thesis ch. 4/6: "turn u1 off").
    Select(Vec<usize>),
    /// Equal effort inside each group (thesis ch. 5 pairs).
    Share(Vec<Vec<usize>>),
    /// W-weighted minimum-norm map `W⁻¹Bᵀ(BW⁻¹Bᵀ)⁻¹` with the given diagonal weights.
    Pinv(DVector<f64>),
}

/// Evaluates a [`FixedRule`] for a (possibly state-dependent) `B` in preallocated storage.
#[derive(Debug, Clone)]
pub struct FixedAllocator {
    rule: FixedRule,
    n: usize,
    h: usize,
    /// design matrix `H` (h × k) for select/share
    design: DMatrix<f64>,
    /// `B H` (n × k)
    bh: DMatrix<f64>,
    /// `(B H)⁺` (k × n)
    bh_inv: DMatrix<f64>,
    g: DMatrix<f64>,
    ones: DVector<f64>,
    all_free: Vec<bool>,
    perm: Vec<usize>,
}

impl FixedAllocator {
    /// Checks the rule against the problem size (`n` forces, `h` actuators).
    pub fn new(rule: FixedRule, n: usize, h: usize) -> Result<Self, AllocError> {
        if n == 0 || n > MAX_N {
            return Err(AllocError::Invalid {
                what: "force dimension",
                why: format!("n = {n} must be in 1..={MAX_N}"),
            });
        }
        if h < n {
            return Err(AllocError::Invalid {
                what: "actuator count",
                why: format!("{h} actuators cannot deliver {n} forces"),
            });
        }
        let check = |j: usize| -> Result<(), AllocError> {
            if j >= h {
                Err(AllocError::Invalid {
                    what: "rule index",
                    why: format!("actuator {j} is not among the {h} healthy ones"),
                })
            } else {
                Ok(())
            }
        };
        let design = match &rule {
            FixedRule::Select(s) => {
                if s.len() < n {
                    return Err(AllocError::Invalid {
                        what: "select rule",
                        why: format!("selects {} actuators, needs at least {n}", s.len()),
                    });
                }
                let mut hm = DMatrix::zeros(h, s.len());
                for (c, &j) in s.iter().enumerate() {
                    check(j)?;
                    if s[..c].contains(&j) {
                        return Err(AllocError::Invalid {
                            what: "select rule",
                            why: format!("actuator {j} listed twice"),
                        });
                    }
                    hm[(j, c)] = 1.0;
                }
                hm
            }
            FixedRule::Share(groups) => {
                if groups.len() < n {
                    return Err(AllocError::Invalid {
                        what: "share rule",
                        why: format!("has {} groups, needs at least {n}", groups.len()),
                    });
                }
                let mut hm = DMatrix::zeros(h, groups.len());
                for (c, g) in groups.iter().enumerate() {
                    if g.is_empty() {
                        return Err(AllocError::Invalid {
                            what: "share rule",
                            why: format!("group {c} is empty"),
                        });
                    }
                    for &j in g {
                        check(j)?;
                        if hm.row(j).iter().any(|&x| x != 0.0) {
                            return Err(AllocError::Invalid {
                                what: "share rule",
                                why: format!("actuator {j} in two groups"),
                            });
                        }
                        hm[(j, c)] = 1.0;
                    }
                }
                hm
            }
            FixedRule::Pinv(w) => {
                if w.len() != h {
                    return Err(AllocError::Dimension {
                        what: "pinv weights",
                        expected: h,
                        got: w.len(),
                    });
                }
                if w.iter().any(|&x| !(x > 0.0 && x.is_finite())) {
                    return Err(AllocError::Invalid {
                        what: "pinv weights",
                        why: "every weight must be positive and finite".into(),
                    });
                }
                DMatrix::zeros(h, 0)
            }
        };
        let k = design.ncols();
        Ok(Self {
            rule,
            n,
            h,
            bh: DMatrix::zeros(n, k),
            bh_inv: DMatrix::zeros(k, n),
            design,
            g: DMatrix::zeros(n, n),
            ones: DVector::from_element(k, 1.0),
            all_free: vec![true; k.max(h)],
            perm: vec![0; n],
        })
    }

    /// The rule this allocator evaluates.
    pub fn rule(&self) -> &FixedRule {
        &self.rule
    }

    /// Writes `A = H (B H)⁺` into `out` (offset zero, every row free). `b` is `n × h`.
    pub fn map_into(&mut self, b: &DMatrix<f64>, out: &mut LocalMap) -> Result<(), AllocError> {
        if b.shape() != (self.n, self.h) {
            return Err(AllocError::Dimension {
                what: "B columns",
                expected: self.h,
                got: b.ncols(),
            });
        }
        out.offset.fill(0.0);
        out.rows.iter_mut().for_each(|r| *r = RowState::Free);
        if let FixedRule::Pinv(w) = &self.rule {
            return if weighted_pinv_into(b, w, &self.all_free[..self.h], 0.0, &mut self.g, &mut out.map) {
                Ok(())
            } else {
                Err(AllocError::RankDeficient { n: self.n })
            };
        }
        let n = self.n;
        let k = self.design.ncols();
        b.mul_to(&self.design, &mut self.bh);
        if k == n {
            // Square: (BH)⁻¹ column by column from one LU.
            let mut lu = std::mem::replace(&mut self.g, DMatrix::zeros(0, 0));
            lu.copy_from(&self.bh);
            let ok = lu_in_place(&mut lu, n, &mut self.perm);
            if ok {
                let mut e = [0.0f64; MAX_N];
                let mut x = [0.0f64; MAX_N];
                for c in 0..n {
                    e[..n].fill(0.0);
                    e[c] = 1.0;
                    lu_solve_in_place(&lu, n, &self.perm, &e[..n], &mut x[..n]);
                    for r in 0..n {
                        self.bh_inv[(r, c)] = x[r];
                    }
                }
            }
            self.g = lu;
            if !ok {
                return Err(AllocError::RankDeficient { n });
            }
        } else if !weighted_pinv_into(&self.bh, &self.ones, &self.all_free[..k], 0.0, &mut self.g, &mut self.bh_inv) {
            return Err(AllocError::RankDeficient { n });
        }
        self.design.mul_to(&self.bh_inv, &mut out.map);
        Ok(())
    }
}
