//! Fixed-size kernels for `n ≤ SMALL_N` forces: the Gram matrix `G = Σ b_j b_jᵀ / w_j (+ reg I)`
//! of a set of columns, its Cholesky factor and solves, as const-generic stack arrays so the
//! compiler unrolls the `n`-loops and no bounds checks remain in them.
//!
//! The rank rule: with diagonal pivoting, a pivot at or below `RANK_TOL` times the largest
//! diagonal entry means "rank deficient". Every user of
//! a free set's Gram matrix (the exact evaluation, the fixed `pinv` map, the active-set solver's
//! linear-dependence test) goes through these functions, so they all make the same decision.

use crate::rank::RANK_TOL;

/// Largest force dimension with a fixed-size kernel (and the active-set fast path).
pub(crate) const SMALL_N: usize = 6;

/// `P G Pᵀ = L Lᵀ` (diagonal pivoting: the largest remaining diagonal entry first) with the
/// reciprocals of the diagonal of `L` (solves multiply instead of divide). Pivoting makes the
/// pivot test rank-revealing: without it a tiny early pivot amplifies rounding in the later
/// ones, and a singular `G` can pass the test.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Chol<const N: usize> {
    /// lower triangle, `l[i][k]` for `k ≤ i` (rows and columns in pivot order)
    l: [[f64; N]; N],
    inv_diag: [f64; N],
    /// `perm[i]`: the row of `G` in pivot position `i`
    perm: [usize; N],
}

/// The lower triangle of a symmetric `N × N` matrix being accumulated.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Gram<const N: usize>(pub [[f64; N]; N]);

impl<const N: usize> Gram<N> {
    #[inline(always)]
    pub fn zero() -> Self {
        Gram([[0.0; N]; N])
    }

    /// `G += b bᵀ · inv_w` (lower triangle).
    #[inline(always)]
    pub fn add(&mut self, b: &[f64; N], inv_w: f64) {
        for r in 0..N {
            let br = b[r] * inv_w;
            for c in 0..=r {
                self.0[r][c] += br * b[c];
            }
        }
    }

    /// `G += reg · I`.
    #[inline(always)]
    pub fn add_diagonal(&mut self, reg: f64) {
        if reg != 0.0 {
            for r in 0..N {
                self.0[r][r] += reg;
            }
        }
    }

    /// Cholesky factor, or `None` when a pivot is not positive relative to the largest diagonal
    /// entry (rank deficiency) or the matrix is not finite.
    #[inline(always)]
    pub fn factor(&self) -> Option<Chol<N>> {
        self.factor_with(RANK_TOL)
    }

    /// Cholesky factor of a matrix that is positive definite by construction (`+ reg·I`, the
    /// slack problem): only a non-positive or non-finite pivot fails. Should rounding make a
    /// pivot non-positive (a `reg` below the rounding of a huge Gram matrix), the diagonal is
    /// raised by `RANK_TOL` times its largest entry and factored again; `None` only for
    /// non-finite data.
    #[inline(always)]
    pub fn factor_regularized(&self) -> Option<Chol<N>> {
        self.factor_with(0.0).or_else(|| {
            let mut g = *self;
            let scale = (0..N).fold(0.0f64, |m, i| m.max(g.0[i][i].abs()));
            g.add_diagonal(RANK_TOL * scale);
            g.factor_with(0.0)
        })
    }

    #[inline(always)]
    fn factor_with(&self, rank_tol: f64) -> Option<Chol<N>> {
        let g = &self.0;
        let mut scale = 0.0f64;
        for i in 0..N {
            scale = scale.max(g[i][i].abs());
        }
        if !(scale > 0.0) || !scale.is_finite() {
            return None;
        }
        // the full symmetric matrix; right-looking, the trailing block updated in full so that
        // rows and columns can be swapped
        let mut a = [[0.0; N]; N];
        for r in 0..N {
            for c in 0..=r {
                a[r][c] = g[r][c];
                a[c][r] = g[r][c];
            }
        }
        let mut perm = [0usize; N];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        let mut inv_diag = [0.0; N];
        for j in 0..N {
            let mut k = j;
            for i in (j + 1)..N {
                if a[i][i] > a[k][k] {
                    k = i;
                }
            }
            if k != j {
                a.swap(j, k);
                for row in a.iter_mut() {
                    row.swap(j, k);
                }
                perm.swap(j, k);
            }
            let d = a[j][j];
            if !(d > rank_tol * scale) || !d.is_finite() {
                return None;
            }
            let ljj = d.sqrt();
            let inv = 1.0 / ljj;
            a[j][j] = ljj;
            inv_diag[j] = inv;
            for i in (j + 1)..N {
                a[i][j] *= inv;
            }
            for i in (j + 1)..N {
                for c in (j + 1)..N {
                    a[i][c] -= a[i][j] * a[c][j];
                }
            }
        }
        Some(Chol { l: a, inv_diag, perm })
    }
}

impl<const N: usize> Chol<N> {
    /// `x = G⁻¹ b`.
    #[inline(always)]
    pub fn solve(&self, b: &[f64; N]) -> [f64; N] {
        let mut x = [0.0; N];
        for i in 0..N {
            x[i] = b[self.perm[i]];
        }
        for i in 0..N {
            let mut s = x[i];
            for p in 0..i {
                s -= self.l[i][p] * x[p];
            }
            x[i] = s * self.inv_diag[i];
        }
        for i in (0..N).rev() {
            let mut s = x[i];
            for p in (i + 1)..N {
                s -= self.l[p][i] * x[p];
            }
            x[i] = s * self.inv_diag[i];
        }
        let mut out = [0.0; N];
        for i in 0..N {
            out[self.perm[i]] = x[i];
        }
        out
    }
}

#[inline(always)]
pub(crate) fn free_gram<const N: usize>(
    cols: &[[f64; N]],
    inv_w: impl Fn(usize) -> f64,
    free: impl Fn(usize) -> bool,
    reg: f64,
) -> Gram<N> {
    let mut g = Gram::zero();
    for (j, b) in cols.iter().enumerate() {
        if free(j) {
            g.add(b, inv_w(j));
        }
    }
    g.add_diagonal(reg);
    g
}

/// Row `j` of the weighted pseudo-inverse map, `G⁻¹ b_j / w_j` (`inv_w = 1.0 / w_j`).
#[inline(always)]
pub(crate) fn map_row<const N: usize>(f: &Chol<N>, b: &[f64; N], inv_w: f64) -> [f64; N] {
    let mut x = *b;
    for v in x.iter_mut() {
        *v *= inv_w;
    }
    f.solve(&x)
}

#[inline(always)]
pub(crate) fn dot<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    let mut s = 0.0;
    for i in 0..N {
        s += a[i] * b[i];
    }
    s
}

/// The columns of a column-major `N × h` matrix as fixed-size arrays.
#[inline(always)]
pub(crate) fn columns<const N: usize>(data: &[f64]) -> &[[f64; N]] {
    let (cols, rest) = data.as_chunks::<N>();
    debug_assert!(rest.is_empty());
    cols
}

/// Runs `$body` with `const $N: usize` bound to `$n` for `1 ..= SMALL_N`, else evaluates `$other`.
macro_rules! with_small_n {
    ($n:expr, $N:ident => $body:expr, _ => $other:expr) => {
        match $n {
            1 => {
                const $N: usize = 1;
                $body
            }
            2 => {
                const $N: usize = 2;
                $body
            }
            3 => {
                const $N: usize = 3;
                $body
            }
            4 => {
                const $N: usize = 4;
                $body
            }
            5 => {
                const $N: usize = 5;
                $body
            }
            6 => {
                const $N: usize = 6;
                $body
            }
            _ => $other,
        }
    };
}
pub(crate) use with_small_n;
