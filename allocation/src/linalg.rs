//! Small dense kernels that work in caller-provided storage, so the control loop never
//! allocates. Matrices here are robot-sized (`n ≤ MAX_N` forces).

use crate::rank::RANK_TOL;
use crate::small::{columns, free_gram, map_row, with_small_n, Chol, Gram};
use nalgebra::{DMatrix, DVector};

/// In-place Cholesky `G = L Lᵀ` of the leading `k × k` block (lower triangle holds `L`).
/// Returns `false` if a pivot is not positive relative to the largest diagonal entry.
pub(crate) fn cholesky_in_place(g: &mut DMatrix<f64>, k: usize) -> bool {
    let mut scale = 0.0f64;
    for i in 0..k {
        scale = scale.max(g[(i, i)].abs());
    }
    if !(scale > 0.0) || !scale.is_finite() {
        return false;
    }
    for j in 0..k {
        let mut d = g[(j, j)];
        for p in 0..j {
            d -= g[(j, p)] * g[(j, p)];
        }
        if !(d > RANK_TOL * scale) {
            return false;
        }
        let ljj = d.sqrt();
        g[(j, j)] = ljj;
        for i in (j + 1)..k {
            let mut s = g[(i, j)];
            for p in 0..j {
                s -= g[(i, p)] * g[(j, p)];
            }
            g[(i, j)] = s / ljj;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place with the factor from [`cholesky_in_place`] (leading `k` entries).
pub(crate) fn cholesky_solve_in_place(l: &DMatrix<f64>, k: usize, x: &mut [f64]) {
    for i in 0..k {
        let mut s = x[i];
        for p in 0..i {
            s -= l[(i, p)] * x[p];
        }
        x[i] = s / l[(i, i)];
    }
    for i in (0..k).rev() {
        let mut s = x[i];
        for p in (i + 1)..k {
            s -= l[(p, i)] * x[p];
        }
        x[i] = s / l[(i, i)];
    }
}

/// The (regularized) W-weighted pseudo-inverse restricted to the rows marked `free`:
///
/// ```text
///   G = Σ_{j free} b_j b_jᵀ / w_j + reg·I,   A[j,:] = b_jᵀ G⁻¹ / w_j (j free),  A[j,:] = 0 otherwise
/// ```
///
/// With `reg = 0` this is `W⁻¹Bᵀ(BW⁻¹Bᵀ)⁻¹` on the free columns. `g` (n×n) is scratch (for
/// `n ≤ 6` untouched; a fixed-size, diagonal-pivoted Cholesky factor on the stack is used, the
/// same kernel as the QP's exact evaluation). Returns `false` (and leaves `a` unspecified) when
/// `G` is numerically singular (a pivot at or below `1e-10` of the largest diagonal entry).
pub fn weighted_pinv_into(b: &DMatrix<f64>, w: &DVector<f64>, free: &[bool], reg: f64, g: &mut DMatrix<f64>, a: &mut DMatrix<f64>) -> bool {
    let n = b.nrows();
    let h = b.ncols();
    debug_assert_eq!(a.shape(), (h, n));
    debug_assert_eq!(g.shape(), (n, n));
    debug_assert!(free.len() >= h && w.len() == h);
    with_small_n!(n, N => {
        let _ = &g;
        // Fixed-size kernel (the same one the QP's exact evaluation uses, so both give the
        // same numbers for the same free set).
        let cols = columns::<N>(b.as_slice());
        let Some(f) = free_gram(cols, |j| 1.0 / w[j], |j| free[j], reg).factor() else {
            return false;
        };
        let out = a.as_mut_slice();
        for (j, bj) in cols.iter().enumerate() {
            let row = if free[j] { map_row(&f, bj, 1.0 / w[j]) } else { [0.0; N] };
            for c in 0..N {
                out[c * h + j] = row[c];
            }
        }
        true
    }, _ => weighted_pinv_dyn(b, w, free, reg, g, a))
}

/// The factored weighted Gram matrix `G = B W⁻¹ Bᵀ = Σ_j b_j b_jᵀ / w_j` of `N × h` columns `B`,
/// for callers that need the pseudo-inverse map `A = W⁻¹Bᵀ G⁻¹` only applied to a few vectors:
/// `A s = W⁻¹ Bᵀ (G⁻¹ s)`, so row j of `A S` is `b_jᵀ (G⁻¹ S) / w_j` and `A` itself is never
/// formed. The Gram matrix, its factor and the rank rule are those of [`weighted_pinv_into`]
/// (the same accumulation order, the same diagonally pivoted Cholesky), so both agree on which
/// `B` are rank deficient.
#[derive(Clone, Copy, Debug)]
pub struct GramFactor<const N: usize>(Chol<N>);

impl<const N: usize> GramFactor<N> {
    /// Factors `G` of the columns `all[j]` for `j` in `selected` (in that order), with
    /// `inv_w[r] = 1 / w` of the r-th selected column; `None` when `G` is numerically singular
    /// (a pivot at or below `1e-10` of the largest diagonal entry).
    #[inline(always)]
    pub fn of_selected(all: &[[f64; N]], selected: &[usize], inv_w: &[f64]) -> Option<Self> {
        debug_assert_eq!(selected.len(), inv_w.len());
        let mut g = Gram::zero();
        for (&j, &iw) in selected.iter().zip(inv_w) {
            g.add(&all[j], iw);
        }
        g.factor().map(GramFactor)
    }

    /// `G⁻¹ s`.
    #[inline(always)]
    pub fn solve(&self, s: &[f64; N]) -> [f64; N] {
        self.0.solve(s)
    }
}

fn weighted_pinv_dyn(b: &DMatrix<f64>, w: &DVector<f64>, free: &[bool], reg: f64, g: &mut DMatrix<f64>, a: &mut DMatrix<f64>) -> bool {
    let n = b.nrows();
    let h = b.ncols();
    g.fill(0.0);
    for j in 0..h {
        if !free[j] {
            continue;
        }
        let inv_w = 1.0 / w[j];
        for r in 0..n {
            let br = b[(r, j)] * inv_w;
            for c in 0..=r {
                g[(r, c)] += br * b[(c, j)];
            }
        }
    }
    for r in 0..n {
        g[(r, r)] += reg;
    }
    if !cholesky_in_place(g, n) {
        return false;
    }
    // Row j of A solves G a_jᵀ = b_j / w_j (G symmetric).
    let mut col = [0.0f64; MAX_N];
    for j in 0..h {
        if !free[j] {
            for c in 0..n {
                a[(j, c)] = 0.0;
            }
            continue;
        }
        let inv_w = 1.0 / w[j];
        for r in 0..n {
            col[r] = b[(r, j)] * inv_w;
        }
        cholesky_solve_in_place(g, n, &mut col[..n]);
        for c in 0..n {
            a[(j, c)] = col[c];
        }
    }
    true
}

/// Largest number of generalized forces the kernels support without allocating.
pub const MAX_N: usize = 16;

/// In-place LU with partial pivoting of the leading `k × k` block; `perm` receives the row order.
/// Returns `false` when a pivot is zero relative to the matrix scale.
pub(crate) fn lu_in_place(m: &mut DMatrix<f64>, k: usize, perm: &mut [usize]) -> bool {
    let mut scale = 0.0f64;
    for i in 0..k {
        for j in 0..k {
            scale = scale.max(m[(i, j)].abs());
        }
        perm[i] = i;
    }
    if !(scale > 0.0) || !scale.is_finite() {
        return false;
    }
    for c in 0..k {
        let mut p = c;
        for r in (c + 1)..k {
            if m[(r, c)].abs() > m[(p, c)].abs() {
                p = r;
            }
        }
        if !(m[(p, c)].abs() > RANK_TOL * scale) {
            return false;
        }
        if p != c {
            m.swap_rows(p, c);
            perm.swap(p, c);
        }
        let piv = m[(c, c)];
        for r in (c + 1)..k {
            let f = m[(r, c)] / piv;
            m[(r, c)] = f;
            for cc in (c + 1)..k {
                let v = m[(c, cc)];
                m[(r, cc)] -= f * v;
            }
        }
    }
    true
}

/// Solves `M x = b` in place with the factor from [`lu_in_place`].
pub(crate) fn lu_solve_in_place(lu: &DMatrix<f64>, k: usize, perm: &[usize], b: &[f64], x: &mut [f64]) {
    for i in 0..k {
        x[i] = b[perm[i]];
    }
    for i in 0..k {
        let mut s = x[i];
        for p in 0..i {
            s -= lu[(i, p)] * x[p];
        }
        x[i] = s;
    }
    for i in (0..k).rev() {
        let mut s = x[i];
        for p in (i + 1)..k {
            s -= lu[(i, p)] * x[p];
        }
        x[i] = s / lu[(i, i)];
    }
}

/// 0 (±0) when every value is finite and NaN when some value is NaN or ±∞: `x · 0` is ±0 for a
/// finite x and NaN otherwise, summed in four lanes, which the compiler vectorizes. Sums of
/// poisons over many slices test them all with one comparison at the end.
pub fn non_finite_poison(values: &[f64]) -> f64 {
    let (chunks, rest) = values.as_chunks::<4>();
    let mut acc = [0.0f64; 4];
    for c in chunks {
        for i in 0..4 {
            acc[i] += c[i] * 0.0;
        }
    }
    rest.iter().fold((acc[0] + acc[1]) + (acc[2] + acc[3]), |a, &x| a + x * 0.0)
}

/// Whether every value is finite ([`non_finite_poison`] is 0).
pub fn all_finite(values: &[f64]) -> bool {
    non_finite_poison(values) == 0.0
}

#[cfg(test)]
mod finiteness_tests {
    use super::*;

    #[test]
    fn every_position_and_every_kind_of_non_finite_value_is_seen() {
        for len in 0..11 {
            let clean: Vec<f64> = (0..len).map(|i| (i as f64 - 4.5) * 1e300).collect();
            assert!(all_finite(&clean), "len {len}");
            for at in 0..len {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut v = clean.clone();
                    v[at] = bad;
                    assert!(!all_finite(&v), "len {len}, {bad} at {at}");
                    assert!(non_finite_poison(&v).is_nan());
                }
            }
        }
    }
}
