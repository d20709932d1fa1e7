//! The exact evaluation of a candidate active set: every path of the QP allocator (closed
//! form, fast path, Clarabel's polish, the fallback) ends here, so two paths that find the same
//! set return the same numbers.
//!
//! For a set `S` (rows at a bound, with their values `u_S`) and the free rows `Fr`:
//!
//! ```text
//!   r    = d − B_S u_S − B_Fr u_p,Fr
//!   G    = B_Fr W_Fr⁻¹ B_Frᵀ  (+ ρ_s⁻¹ I  when B_Fr is rank deficient, or in slack mode)
//!   λ    = G⁻¹ r,     u_Fr = u_p,Fr + W_Fr⁻¹ B_Frᵀ λ,     ν_j = b_jᵀλ − w_j (u_j − u_p,j)  (j ∈ S)
//! ```
//!
//! and the local map `u = A_loc d + o` at `S`: rows `A_Fr = W_Fr⁻¹ B_Frᵀ G⁻¹` with offsets
//! `o_Fr = u_p,Fr − A_Fr (B_S u_S + B_Fr u_p,Fr)`, zero rows with offsets `u_S` at a bound.
//!
//! *Why the map waits.* With the exact problem (the demand attainable) `G` is a well-conditioned
//! Gram matrix of rank-`n` columns and `u_Fr` comes from `λ` directly, the same numbers as
//! `A_Fr r` to rounding; the map's `h` rows are formed only when asked for, from the data kept
//! at the evaluation, so a caller that needs only the solution and its active set does not pay
//! for them. The regularized Gram matrix of the slack problem can be ill-conditioned, so there
//! `u` is evaluated through the map's own rows, formed at once, and the map reproduces `u` to
//! rounding.
//!
//! For `n ≤ SMALL_N` the fixed-size kernels of `small` are used (the same factor and rank rule
//! as the fixed `pinv` map); larger `n` goes through the dynamic-size kernels of `linalg`.

use crate::linalg::{cholesky_solve_in_place, weighted_pinv_into, MAX_N};
use crate::problem::{LocalMap, QpData, RowState};
use crate::small::{columns, dot, free_gram, map_row, with_small_n};
use crate::solution::{QpSolution, SolvePath};
use nalgebra::{DMatrix, DVector};

/// The last evaluation of a candidate set and the workspaces it fills, preallocated so that an
/// evaluation never allocates.
pub(crate) struct Evaluation {
    n: usize,
    h: usize,
    /// the point, multipliers and residual of the last evaluation (and the solve's bookkeeping,
    /// which the allocator writes)
    pub solution: QpSolution,
    /// the local map at the last evaluated set: its rows are always current, its map and
    /// offsets once [`form_map`](Self::form_map) has run
    pub local: LocalMap,
    /// largest stationarity term of the last evaluation (the scale of the multiplier test)
    pub scale: f64,
    /// the local map of the last exact evaluation is not formed yet ([`Self::form_map`] forms
    /// it from `map_b`, `map_preferred`, `map_shift` and the solution)
    map_due: bool,
    /// of the last exact evaluation, for the map formed on request: `B`, `u_p` and
    /// `s = d − r = B_S u_S + B_Fr u_p,Fr`
    map_b: DMatrix<f64>,
    map_preferred: DVector<f64>,
    map_shift: DVector<f64>,
    // workspaces of the dynamic sizes
    free: Vec<bool>,
    g: DMatrix<f64>,
    rhs: DVector<f64>,
}

impl Evaluation {
    /// Storage for `n` forces and `h` actuators; the solution starts at zero on the closed-form
    /// path.
    pub fn new(n: usize, h: usize) -> Self {
        Self {
            n,
            h,
            solution: QpSolution {
                u: DVector::zeros(h),
                force_multiplier: DVector::zeros(n),
                bound_multiplier: DVector::zeros(h),
                residual: DVector::zeros(n),
                path: SolvePath::ClosedForm,
                clarabel_status: None,
                clarabel_exact_status: None,
                clarabel_iterations: 0,
                active_set_iterations: 0,
                unattainable: false,
            },
            local: LocalMap::zeros(h, n),
            scale: 1.0,
            map_due: false,
            map_b: DMatrix::zeros(n, h),
            map_preferred: DVector::zeros(h),
            map_shift: DVector::zeros(n),
            free: vec![true; h],
            g: DMatrix::zeros(n, n),
            rhs: DVector::zeros(n),
        }
    }

    /// The exact minimizer on the free rows for the active set `rows` (crate docs): solution,
    /// multipliers, residual and local map (formed now or due), and `self.scale`. With
    /// `slack_mode` (the demand is known to be unattainable) the free set is solved with the
    /// ρ_s-regularized map, i.e. the slack QP exactly.
    pub fn solve_free_rows(&mut self, data: &QpData<'_>, rows: &[RowState], slack_mode: bool) {
        self.map_due = false;
        with_small_n!(self.n, N => self.solve_free_rows_small::<N>(data, rows, slack_mode), _ => self.solve_free_rows_dyn(data, rows, slack_mode))
    }

    /// Forms the local map of the last exact evaluation if it is due, as the eager evaluation
    /// of the regularized (slack) case forms its own: rows `G⁻¹b_j/w_j` of the free set's
    /// factor, offsets `u_p,j − A_j s` (so with `u_p = 0` and no row at a bound, `s = 0` and the
    /// offsets are exactly 0, the pinv map's). `inv_weights` are the `1 / w_j` of the solve.
    pub fn form_map(&mut self, inv_weights: &[f64]) {
        if self.map_due {
            with_small_n!(self.n, N => self.form_map_small::<N>(inv_weights), _ => unreachable!("the dynamic sizes form the map eagerly"));
            self.map_due = false;
        }
    }

    fn form_map_small<const N: usize>(&mut self, inv_weights: &[f64]) {
        let h = self.h;
        let cols = columns::<N>(self.map_b.as_slice());
        let rows = &self.local.rows[..];
        let inv_w = &inv_weights[..h];
        let f = free_gram(cols, |j| inv_w[j], |j| !rows[j].is_active(), 0.0)
            .factor()
            .expect("the free set's Gram matrix factored at the solve, from the same data");
        let mut shift = [0.0; N];
        shift.copy_from_slice(self.map_shift.as_slice());
        let (map, offset, u) = (
            self.local.map.as_mut_slice(),
            self.local.offset.as_mut_slice(),
            self.solution.u.as_slice(),
        );
        let up = self.map_preferred.as_slice();
        for (j, b) in cols.iter().enumerate() {
            if rows[j].is_active() {
                for c in 0..N {
                    map[c * h + j] = 0.0;
                }
                offset[j] = u[j];
            } else {
                // A_Fr row = (G⁻¹ b_j / w_j)ᵀ ; offset_Fr = u_p − A_Fr s
                let a = map_row(&f, b, inv_w[j]);
                for c in 0..N {
                    map[c * h + j] = a[c];
                }
                offset[j] = up[j] - dot(&a, &shift);
            }
        }
    }

    /// [`solve_free_rows`](Self::solve_free_rows) with fixed-size kernels (`n ≤ SMALL_N`).
    fn solve_free_rows_small<const N: usize>(&mut self, data: &QpData<'_>, rows: &[RowState], slack_mode: bool) {
        let h = self.h;
        let cols = columns::<N>(data.b.as_slice());
        let w = data.weights.as_slice();
        let inv_w = |j: usize| data.inv_weights[j];
        let free = |j: usize| !rows[j].is_active();
        let mut unattainable = slack_mode;
        let exact = if slack_mode {
            None
        } else {
            free_gram(cols, inv_w, free, 0.0).factor()
        };
        let f = match exact {
            Some(f) => f,
            None => {
                unattainable = true;
                let reg = 1.0 / data.slack_weight;
                free_gram(cols, inv_w, free, reg)
                    .factor_regularized()
                    .expect("the regularized Gram matrix of finite data is positive definite")
            }
        };
        let (lo, hi, up) = (
            data.bounds.lower.as_slice(),
            data.bounds.upper.as_slice(),
            data.preferred.as_slice(),
        );
        let sol = &mut self.solution;
        let mut d = [0.0; N];
        d.copy_from_slice(data.demand.as_slice());
        // r = d − B_S u_S − B_Fr u_p,Fr
        let mut r = d;
        for (j, b) in cols.iter().enumerate() {
            let base = match rows[j] {
                RowState::AtUpper => hi[j],
                RowState::AtLower => lo[j],
                RowState::Free => up[j],
            };
            sol.u[j] = base;
            for i in 0..N {
                r[i] -= b[i] * base;
            }
        }
        let lam = f.solve(&r);
        sol.force_multiplier.copy_from_slice(&lam);
        let mut resid = d;
        let mut scale = 1e-300f64;
        if !unattainable {
            // The exact problem: u_Fr = u_p + W⁻¹B_Frᵀλ (= u_p + A_Fr r), the map formed only
            // on request (`form_map`).
            let (u, nu, inv_w) = (
                &mut sol.u.as_mut_slice()[..h],
                &mut sol.bound_multiplier.as_mut_slice()[..h],
                &data.inv_weights[..h],
            );
            let (w, up, local_rows) = (&w[..h], &up[..h], &mut self.local.rows[..h]);
            for (j, b) in cols.iter().enumerate() {
                local_rows[j] = rows[j];
                let bl = dot(b, &lam);
                if free(j) {
                    u[j] += bl * inv_w[j];
                    nu[j] = 0.0;
                } else {
                    nu[j] = bl - w[j] * (u[j] - up[j]);
                }
                // (data checked finite: a plain comparison is `f64::max` here)
                let (a, c) = (bl.abs(), (w[j] * (u[j] - up[j])).abs());
                if a > scale {
                    scale = a;
                }
                if c > scale {
                    scale = c;
                }
                for i in 0..N {
                    resid[i] -= b[i] * u[j];
                }
            }
            sol.residual.copy_from_slice(&resid);
            sol.unattainable = false;
            self.scale = scale;
            self.map_b.copy_from(data.b);
            self.map_preferred.copy_from(data.preferred);
            for i in 0..N {
                self.map_shift[i] = d[i] - r[i];
            }
            self.map_due = true;
            return;
        }
        // The regularized (slack) problem: its Gram matrix can be ill-conditioned, so u is
        // evaluated through the map's own rows (and the map reproduces it to rounding).
        let map = self.local.map.as_mut_slice();
        let offset = self.local.offset.as_mut_slice();
        for (j, b) in cols.iter().enumerate() {
            self.local.rows[j] = rows[j];
            let bl = dot(b, &lam);
            if free(j) {
                // u_Fr = u_p + A_Fr r ; offset_Fr = u_p − A_Fr (d − r)
                let a = map_row(&f, b, data.inv_weights[j]);
                for c in 0..N {
                    map[c * h + j] = a[c];
                }
                let u = sol.u[j] + dot(&a, &r);
                sol.u[j] = u;
                offset[j] = u - dot(&a, &d);
                sol.bound_multiplier[j] = 0.0;
            } else {
                for c in 0..N {
                    map[c * h + j] = 0.0;
                }
                offset[j] = sol.u[j];
                sol.bound_multiplier[j] = bl - w[j] * (sol.u[j] - up[j]);
            }
            scale = scale.max(bl.abs()).max((w[j] * (sol.u[j] - up[j])).abs());
            for i in 0..N {
                resid[i] -= b[i] * sol.u[j];
            }
        }
        sol.residual.copy_from_slice(&resid);
        sol.unattainable = unattainable;
        self.scale = scale;
    }

    /// [`solve_free_rows`](Self::solve_free_rows) for any `n` (dynamic sizes).
    fn solve_free_rows_dyn(&mut self, data: &QpData<'_>, rows: &[RowState], slack_mode: bool) {
        let (n, h) = (self.n, self.h);
        for j in 0..h {
            self.free[j] = !rows[j].is_active();
            self.local.rows[j] = rows[j];
        }
        let mut unattainable = slack_mode;
        if slack_mode || !weighted_pinv_into(data.b, data.weights, &self.free, 0.0, &mut self.g, &mut self.local.map) {
            unattainable = true;
            let reg = 1.0 / data.slack_weight;
            let ok = weighted_pinv_into(data.b, data.weights, &self.free, reg, &mut self.g, &mut self.local.map);
            debug_assert!(ok, "regularized Gram matrix is positive definite");
        }
        // Bound values of the active rows and the offset c = B_S u_S + B_Fr u_p,Fr.
        let sol = &mut self.solution;
        for j in 0..h {
            sol.u[j] = match rows[j] {
                RowState::AtUpper => data.bounds.upper[j],
                RowState::AtLower => data.bounds.lower[j],
                RowState::Free => data.preferred[j],
            };
        }
        // rhs = r = d − B_S u_S − B_Fr u_p
        self.rhs.copy_from(data.demand);
        self.rhs.gemv(-1.0, data.b, &sol.u, 1.0);
        // λ = G⁻¹ r
        let mut lam = [0.0f64; MAX_N];
        lam[..n].copy_from_slice(self.rhs.as_slice());
        cholesky_solve_in_place(&self.g, n, &mut lam[..n]);
        for r in 0..n {
            sol.force_multiplier[r] = lam[r];
        }
        // u_Fr = u_p + A_Fr r ; offset_Fr = u_p − A_Fr (d − r) ; offset_S = u_S
        for j in 0..h {
            if self.free[j] {
                let mut ar = 0.0;
                let mut ad = 0.0;
                for r in 0..n {
                    ar += self.local.map[(j, r)] * self.rhs[r];
                    ad += self.local.map[(j, r)] * data.demand[r];
                }
                let up = sol.u[j];
                sol.u[j] = up + ar;
                self.local.offset[j] = up + ar - ad;
            } else {
                for r in 0..n {
                    self.local.map[(j, r)] = 0.0;
                }
                self.local.offset[j] = sol.u[j];
            }
        }
        sol.residual.copy_from(data.demand);
        sol.residual.gemv(-1.0, data.b, &sol.u, 1.0);
        for j in 0..h {
            let bl: f64 = (0..n).map(|r| data.b[(r, j)] * lam[r]).sum();
            sol.bound_multiplier[j] = if self.free[j] {
                0.0
            } else {
                bl - data.weights[j] * (sol.u[j] - data.preferred[j])
            };
        }
        sol.unattainable = unattainable;
        let mut scale = 1e-300f64;
        for j in 0..h {
            let bl: f64 = (0..n).map(|r| data.b[(r, j)] * sol.force_multiplier[r]).sum();
            scale = scale.max(bl.abs()).max((data.weights[j] * (sol.u[j] - data.preferred[j])).abs());
        }
        self.scale = scale;
    }
}
