//! The adaptive laws of a compensator's rows, their projection, and the ranges of the
//! estimates (the laws themselves and their Lyapunov argument are in the bank's module docs).
//!
//! **Laws.** With `g_j = e_aᵀ b_j` (once per actuator and step), row j ∈ H_i moves by one Euler
//! step, `χ_ij −= T_s γ_χ g_j μ_ij`, `θ_ij −= T_s γ_θ g_j η_ijᵀ`,
//! `ρ_ik(j) −= T_s γ_ρ g_j φ_ik,j f_ak`, and is clamped onto its box at once. The projection is
//! elementwise, so this equals the update of every row followed by the clamp of every row. A row
//! whose actuator has `g_j = 0` does not move.
//!
//! **Ranges and finiteness.** The same pass widens, per compensator, the range of each
//! estimate column `[χ | θ | ρ]` over the values it writes, and notes a NaN (after the clamp
//! onto a finite box the only non-finite value left). The loop's finiteness check and the
//! metrics' ranges read these instead of passing over every estimate of the bank again each
//! step: for a large bank those are many small arrays that have left the cache by then.

use super::config::EstimateBoxes;
use super::kernels::{Fixed, Size, K_MAX};
use super::{Bank, Compensator};

/// `min(a, x)` for a range's lower bound: a NaN x leaves it (the finiteness check reports it).
#[inline(always)]
fn range_min(a: f64, x: f64) -> f64 {
    if x < a {
        x
    } else {
        a
    }
}

/// `max(a, x)` for a range's upper bound: a NaN x leaves it.
#[inline(always)]
fn range_max(a: f64, x: f64) -> f64 {
    if x > a {
        x
    } else {
        a
    }
}

/// `x` clamped to the box `(lo, hi)` (`lo ≤ hi`, checked in [`Bank::new`]). A NaN stays NaN,
/// so the loop's divergence check sees it. (`f64::clamp` asserts `lo ≤ hi` on every call.)
#[inline(always)]
fn clamp(x: f64, (lo, hi): (f64, f64)) -> f64 {
    let x = if x < lo { lo } else { x };
    if x > hi {
        hi
    } else {
        x
    }
}

impl Compensator {
    /// Entries of each of this compensator's range bounds: `[χ | θ (p) | ρ (|F|·nb)]`.
    pub(super) fn range_width(&self) -> usize {
        1 + self.theta.nrows() + self.rho.nrows()
    }

    /// Widens `lo`/`hi` ([`Compensator::range_width`] each) to hold the current estimates.
    pub(super) fn widen_ranges(&self, lo: &mut [f64], hi: &mut [f64]) {
        let (p, w) = (self.theta.nrows(), self.rho.nrows());
        let columns = [
            (self.chi.as_slice(), 1, 0),
            (self.theta.as_slice(), p, 1),
            (self.rho.as_slice(), w, 1 + p),
        ];
        for (values, width, at) in columns {
            if width == 0 {
                continue;
            }
            for row in values.chunks_exact(width) {
                for (c, &x) in row.iter().enumerate() {
                    lo[at + c] = range_min(lo[at + c], x);
                    hi[at + c] = range_max(hi[at + c], x);
                }
            }
        }
    }

    /// One Euler step of the laws for every row and the clamp ([`Compensator::adapt_rows`]),
    /// unrolled as the row kernels are (`Compensator::evaluate_rows`) for robot sizes `n`, `p`
    /// and basis length `nb`. Returns whether an estimate is NaN.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn adapt(
        &mut self,
        n: usize,
        p: usize,
        nb: usize,
        gains: &[f64],
        rates: (f64, f64, f64),
        boxes: &EstimateBoxes,
        range: (&mut [f64], &mut [f64]),
    ) -> bool {
        let nf = self.pattern.failed.len();
        with_robot_sizes!(n, p, _N, P => with_failure_sizes!(nf, nb, failed, basis => {
            self.adapt_rows(Fixed::<P>, failed, basis, gains, rates, &boxes.theta, range)
        }), _ => self.adapt_rows(p, nf, nb, gains, rates, &boxes.theta, range))
    }

    /// One Euler step of the laws for every row, each followed by its clamp (the projection is
    /// elementwise, so this equals the update of every row followed by the clamp of every row).
    /// `rates` = (T_s γ_χ, T_s γ_θ, T_s γ_ρ); `gains[j]` = e_aᵀ b_j. Widens `range` (lo, hi;
    /// [`Compensator::range_width`] each) to hold the new values; returns whether one is NaN
    /// (after a clamp onto a finite box, the only non-finite value left).
    #[allow(clippy::too_many_arguments)]
    fn adapt_rows(
        &mut self,
        p: impl Size,
        nf: impl Size,
        nb: impl Size,
        gains: &[f64],
        rates: (f64, f64, f64),
        theta_box: &[(f64, f64)],
        range: (&mut [f64], &mut [f64]),
    ) -> bool {
        let (p, nf, nb) = (p.get(), nf.get(), nb.get());
        let (rc, rt, rr) = rates;
        let w = nf * nb;
        let theta_box = &theta_box[..p];
        let (rho_box, fvals) = (&self.rho_box[..w], &self.fvals[..w]);
        let (chi, theta, rho) = (self.chi.as_mut_slice(), self.theta.as_mut_slice(), self.rho.as_mut_slice());
        let healthy = &self.pattern.healthy;
        // the bounds of each column in registers while the rows pass (K_MAX ≥ 1 + p + w)
        let (range_lo, range_hi) = (&mut range.0[..1 + p + w], &mut range.1[..1 + p + w]);
        let (mut lo, mut hi) = ([0.0f64; K_MAX], [0.0f64; K_MAX]);
        lo[..1 + p + w].copy_from_slice(range_lo);
        hi[..1 + p + w].copy_from_slice(range_hi);
        let mut nan = false;
        // One pass per estimate, each over exact-size rows (no index checks inside); a row whose
        // actuator has g = 0 does not move (and is inside the range already).
        for ((x, &m), &j) in chi.iter_mut().zip(&self.mu).zip(healthy) {
            let g = gains[j];
            if g != 0.0 {
                *x = clamp(*x - rc * g * m, (0.0, 1.0));
                (lo[0], hi[0]) = (range_min(lo[0], *x), range_max(hi[0], *x));
                nan |= x.is_nan();
            }
        }
        if p > 0 {
            let (lo, hi) = (&mut lo[1..1 + p], &mut hi[1..1 + p]);
            for ((th, eta), &j) in theta.chunks_exact_mut(p).zip(self.eta.chunks_exact(p)).zip(healthy) {
                let g = gains[j];
                if g != 0.0 {
                    for ((t, &e), (&bx, (lo, hi))) in th.iter_mut().zip(eta).zip(theta_box.iter().zip(lo.iter_mut().zip(hi.iter_mut()))) {
                        *t = clamp(*t - rt * g * e, bx);
                        (*lo, *hi) = (range_min(*lo, *t), range_max(*hi, *t));
                        nan |= t.is_nan();
                    }
                }
            }
        }
        if w > 0 {
            let (lo, hi) = (&mut lo[1 + p..1 + p + w], &mut hi[1 + p..1 + p + w]);
            for ((rh, phi), &j) in rho.chunks_exact_mut(w).zip(self.phi.chunks_exact(nf)).zip(healthy) {
                let g = gains[j];
                if g != 0.0 {
                    let bounds = lo.chunks_exact_mut(nb).zip(hi.chunks_exact_mut(nb));
                    for ((rk, (bk, fk)), (&ph, (lo, hi))) in rh
                        .chunks_exact_mut(nb)
                        .zip(rho_box.chunks_exact(nb).zip(fvals.chunks_exact(nb)))
                        .zip(phi.iter().zip(bounds))
                    {
                        let step = rr * g * ph;
                        for (((x, &bx), &f), (lo, hi)) in rk.iter_mut().zip(bk).zip(fk).zip(lo.iter_mut().zip(hi.iter_mut())) {
                            *x = clamp(*x - step * f, bx);
                            (*lo, *hi) = (range_min(*lo, *x), range_max(*hi, *x));
                            nan |= x.is_nan();
                        }
                    }
                }
            }
        }
        range_lo.copy_from_slice(&lo[..1 + p + w]);
        range_hi.copy_from_slice(&hi[..1 + p + w]);
        nan
    }
}

impl Bank {
    /// Clamps every estimate onto its box (the initial estimates).
    pub(super) fn project_all(&mut self) {
        let nb = self.nb;
        for c in self.comps.iter_mut() {
            c.chi.iter_mut().for_each(|x| *x = x.clamp(0.0, 1.0));
            for r in 0..c.pattern.healthy.len() {
                for (l, &(lo, hi)) in self.boxes.theta.iter().enumerate() {
                    c.theta[(l, r)] = c.theta[(l, r)].clamp(lo, hi);
                }
                for (k, &jf) in c.pattern.failed.iter().enumerate() {
                    for bi in 0..nb {
                        let (lo, hi) = self.boxes.rho[jf][bi];
                        c.rho[(k * nb + bi, r)] = c.rho[(k * nb + bi, r)].clamp(lo, hi);
                    }
                }
            }
        }
    }
}
