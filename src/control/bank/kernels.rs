//! The per-row kernels that evaluate a compensator's rows: `μ = A w₀`, `η = A Y`,
//! `φ = −A B_F` and the row-wise command with the current estimates, for its map `A`; and the
//! size macros that let them unroll for the robot sizes.
//!
//! **Rows of a formed map.** One pass over the rows of `A` (h × n), each read once: row r of
//! `[μ | η | −φ]` is `a_rᵀ S` with `S = [w₀ | Y | B_F]`, kept on the stack.
//!
//! **Rows of the pinv map.** For the W-weighted pseudo-inverse `A = W⁻¹B_Hᵀ G⁻¹` (`G = B_H
//! W⁻¹ B_Hᵀ`; every QP compensator's pass 1 and every fixed `pinv` rule) the map is not formed:
//! with `Z = G⁻¹ S` (1 + p + |F| solves with one Cholesky factor of the n × n Gram matrix), row
//! r of `[μ | η | −φ] = A S` is `b_rᵀ Z / w_r`, read from the plant's `B` in place; the QP's
//! null-space part is `n = τ − W⁻¹B_Hᵀ (G⁻¹ d)`, one more solve. The Gram matrix, its factor
//! and its rank test are those of the allocator's `pinv` map.
//!
//! **Sizes.** [`Size`] is a size known at compile time ([`Fixed`]) or at run time; the macros
//! `with_robot_sizes!` and `with_failure_sizes!` bind the common sizes to [`Fixed`] ones, so one
//! kernel serves every size and unrolls for the common ones. Every sum runs in index order, so
//! the unrolled and the run-time kernels give the same bits.

use super::config::BankError;
use super::{Compensator, FamilySignals};
use crate::failures::Basis;
use afc_allocation::{AllocError, FixedAllocator, GramFactor, RowState};
use nalgebra::DMatrix;

/// Runs `$body` with `const $N`, `const $P` bound to the robot-sized (n, p) of the thesis's
/// systems (n ∈ {2, 3}, p ∈ {0, 2, 3, 9}), so the per-row kernels unroll; else `$other`.
macro_rules! with_robot_sizes {
    ($n:expr, $p:expr, $N:ident, $P:ident => $body:expr, _ => $other:expr) => {
        match ($n, $p) {
            (2, 0) => {
                const $N: usize = 2;
                const $P: usize = 0;
                $body
            }
            (2, 2) => {
                const $N: usize = 2;
                const $P: usize = 2;
                $body
            }
            (2, 9) => {
                const $N: usize = 2;
                const $P: usize = 9;
                $body
            }
            (3, 0) => {
                const $N: usize = 3;
                const $P: usize = 0;
                $body
            }
            (3, 2) => {
                const $N: usize = 3;
                const $P: usize = 2;
                $body
            }
            (3, 3) => {
                const $N: usize = 3;
                const $P: usize = 3;
                $body
            }
            _ => $other,
        }
    };
}

/// Runs `$body` with `$f`, `$b` bound to the number of failed actuators `$nf` and the basis
/// length `$nb` as [`Fixed`] sizes for no failed actuator and for up to six failed actuators with
/// one basis function (complete and stuck failures: the helicopter's joints, one at a time or as
/// legs of two), so the per-row kernels unroll; else to the run-time sizes.
macro_rules! with_failure_sizes {
    ($nf:expr, $nb:expr, $f:ident, $b:ident => $body:expr) => {
        with_failure_sizes!(@arms ($nf, $nb), $f, $b, $body, [1, 2, 3, 4, 5, 6])
    };
    (@arms $sizes:expr, $f:ident, $b:ident, $body:expr, [$($k:literal),*]) => {
        match $sizes {
            (0, _) => {
                let ($f, $b) = (Fixed::<0>, Fixed::<1>);
                $body
            }
            $(($k, 1) => {
                let ($f, $b) = (Fixed::<$k>, Fixed::<1>);
                $body
            })*
            (nf, nb) => {
                let ($f, $b) = (nf, nb);
                $body
            }
        }
    };
}

/// `out = B u` for `B` (n × h, column-major) — the robot-sized products of the loop, without
/// nalgebra's dynamic-size dispatch.
fn mul_columns(b: &DMatrix<f64>, u: &[f64], out: &mut [f64]) {
    fn fixed<const N: usize>(b: &[f64], u: &[f64], out: &mut [f64]) {
        let mut acc = [0.0f64; N];
        for (col, &x) in b.chunks_exact(N).zip(u) {
            for i in 0..N {
                acc[i] += col[i] * x;
            }
        }
        out.copy_from_slice(&acc);
    }
    match b.nrows() {
        2 => fixed::<2>(b.as_slice(), u, out),
        3 => fixed::<3>(b.as_slice(), u, out),
        _ => {
            out.fill(0.0);
            for (col, &x) in b.as_slice().chunks_exact(b.nrows()).zip(u) {
                for (o, c) in out.iter_mut().zip(col) {
                    *o += c * x;
                }
            }
        }
    }
}

/// `out = v − A d` for the map `A` (h × n, column-major).
fn residual_of_map(a: &DMatrix<f64>, d: &[f64], v: &[f64], out: &mut [f64]) {
    let h = a.nrows();
    out.copy_from_slice(v);
    for (col, &di) in a.as_slice().chunks_exact(h).zip(d) {
        for (o, c) in out.iter_mut().zip(col) {
            *o -= c * di;
        }
    }
}

/// A size known at compile time ([`Fixed`]) or at run time (`usize`): one kernel serves both,
/// and with a [`Fixed`] size its loops unroll.
pub(super) trait Size: Copy {
    /// The size.
    fn get(self) -> usize;
}
/// The size `K`, known at compile time.
#[derive(Clone, Copy)]
pub(super) struct Fixed<const K: usize>;
impl<const K: usize> Size for Fixed<K> {
    #[inline(always)]
    fn get(self) -> usize {
        K
    }
}
impl Size for usize {
    #[inline(always)]
    fn get(self) -> usize {
        self
    }
}

/// Columns of S = [w₀ | Y | B_F] the row kernel keeps on the stack.
pub(super) const K_MAX: usize = 24;

impl Compensator {
    /// The basis values of the failed actuators at t.
    pub(super) fn load_basis(&mut self, basis: &[Vec<Basis>], t: f64) {
        let nb = basis.first().map_or(0, |b| b.len());
        for (k, &j) in self.pattern.failed.iter().enumerate() {
            for (bi, f) in basis[j].iter().enumerate() {
                self.fvals[k * nb + bi] = f.eval(t);
            }
        }
    }

    /// This pattern's columns of B, healthy (`b_h`) and failed (`b_f`), for the kernels that
    /// read them from the pattern (the pinv kernel reads them from `sig.b` in place).
    pub(super) fn load_columns(&mut self, sig: &FamilySignals) {
        // (for the robot sizes a column is a register copy, not a call to memcpy)
        fn gather<const N: usize>(b: &[f64], columns: &[usize], out: &mut [f64]) {
            let b = b.as_chunks::<N>().0;
            for (col, &j) in out.as_chunks_mut::<N>().0.iter_mut().zip(columns) {
                *col = b[j];
            }
        }
        let n = sig.b.nrows();
        let b = sig.b.as_slice();
        let (healthy, failed) = (&self.pattern.healthy, &self.pattern.failed);
        let (b_h, b_f) = (self.b_h.as_mut_slice(), self.b_f.as_mut_slice());
        match n {
            2 => {
                gather::<2>(b, healthy, b_h);
                gather::<2>(b, failed, b_f);
            }
            3 => {
                gather::<3>(b, healthy, b_h);
                gather::<3>(b, failed, b_f);
            }
            _ => {
                for (col, &j) in b_h.chunks_exact_mut(n).zip(healthy).chain(b_f.chunks_exact_mut(n).zip(failed)) {
                    col.copy_from_slice(&b[j * n..(j + 1) * n]);
                }
            }
        }
    }

    /// The rows of the pattern's unconstrained map: its fixed rule (fixed mode) or the weighted
    /// pseudo-inverse (the QP's pass 1). With `null`, also the demand `d = B_H τ` into `demand`
    /// and the null-space part `n = τ − A d` of the row-wise command into `null`.
    pub(super) fn evaluate_unconstrained(
        &mut self,
        alloc: &mut FixedAllocator,
        sig: &FamilySignals,
        mut null: Option<&mut [f64]>,
    ) -> Result<(), BankError> {
        let error = |c: &Self, source| BankError::Allocation {
            pattern: c.pattern.name.clone(),
            source,
        };
        if !self.inv_w.is_empty() {
            match self.evaluate_pinv_rows(sig, null.as_deref_mut()) {
                Some(true) => return Ok(()),
                Some(false) => return Err(error(self, AllocError::RankDeficient { n: sig.w0.len() })),
                None => {} // sizes without an unrolled kernel: form the map
            }
        }
        self.load_columns(sig);
        if let Err(source) = alloc.map_into(&self.b_h, &mut self.map) {
            return Err(error(self, source));
        }
        self.evaluate_rows(sig);
        if let Some(null) = null {
            mul_columns(&self.b_h, self.command.as_slice(), self.demand.as_mut_slice());
            residual_of_map(&self.map.map, self.demand.as_slice(), self.command.as_slice(), null);
        }
        Ok(())
    }

    /// The row kernel for the weighted pseudo-inverse `A = W⁻¹B_Hᵀ G⁻¹` (`G = B_H W⁻¹ B_Hᵀ`)
    /// without forming `A`: `Z = G⁻¹ S` for `S = [w₀ | Y | B_F]` (1 + p + |F| solves of one
    /// factor), then row r of `[μ | η | −φ]` is `b_rᵀ Z / w_r` — n·(1 + p + |F|) products a
    /// row, the same as `a_rᵀ S`, but the h solves that form `A` are gone. With `null`, also
    /// `d = B_H τ` and `n = τ − W⁻¹B_Hᵀ (G⁻¹ d)`. `Some(false)`: `G` is rank deficient;
    /// `None`: no unrolled kernel for these sizes.
    fn evaluate_pinv_rows(&mut self, sig: &FamilySignals, null: Option<&mut [f64]>) -> Option<bool> {
        let (n, p) = (sig.w0.len(), self.theta.nrows());
        let nf = self.pattern.failed.len();
        let nb = self.fvals.len().checked_div(nf).unwrap_or(0);
        self.map.rows.fill(RowState::Free);
        with_robot_sizes!(n, p, N, P => Some(with_failure_sizes!(nf, nb, failed, basis => {
            self.evaluate_pinv_rows_with::<N>(sig, Fixed::<P>, failed, basis, null)
        })), _ => None)
    }

    fn evaluate_pinv_rows_with<const N: usize>(
        &mut self,
        sig: &FamilySignals,
        p: impl Size,
        nf: impl Size,
        nb: impl Size,
        null: Option<&mut [f64]>,
    ) -> bool {
        let (p, nf, nb) = (p.get(), nf.get(), nb.get());
        let w = nf * nb;
        let all = sig.b.as_slice().as_chunks::<N>().0;
        let healthy = &self.pattern.healthy;
        let inv_w = &self.inv_w[..healthy.len()];
        let Some(factor) = GramFactor::<N>::of_selected(all, healthy, inv_w) else {
            return false;
        };
        let cols = || healthy.iter().map(|&j| &all[j]);
        let column = |x: &[f64]| -> [f64; N] { x.try_into().expect("n entries") };
        // Z = G⁻¹ [w₀ | Y | B_F], column by column, on the stack
        let mut z = [[0.0f64; N]; K_MAX];
        z[0] = factor.solve(&column(sig.w0.as_slice()));
        for (zl, y) in z[1..1 + p].iter_mut().zip(sig.y.as_slice().chunks_exact(N)) {
            *zl = factor.solve(&column(y));
        }
        for (zk, &j) in z[1 + p..1 + p + nf].iter_mut().zip(&self.pattern.failed) {
            *zk = factor.solve(&all[j]);
        }
        let (z_w0, z_y, z_f) = (&z[0], &z[1..1 + p], &z[1 + p..1 + p + nf]);
        let (theta, rho, fvals) = (self.theta.as_slice(), self.rho.as_slice(), &self.fvals[..w]);
        let dot = |a: &[f64; N], b: &[f64; N]| {
            let mut acc = 0.0;
            for i in 0..N {
                acc += a[i] * b[i];
            }
            acc
        };
        let command = self.command.as_mut_slice();
        for (r, (b, &iw)) in cols().zip(inv_w).enumerate() {
            // b_r / w_r: the row of W⁻¹B_Hᵀ
            let mut v = *b;
            for x in v.iter_mut() {
                *x *= iw;
            }
            let mu = dot(&v, z_w0);
            self.mu[r] = mu;
            let mut u = self.chi[r] * mu;
            let (eta, th) = (&mut self.eta[r * p..][..p], &theta[r * p..][..p]);
            for l in 0..p {
                let e = dot(&v, &z_y[l]);
                eta[l] = e;
                u += e * th[l];
            }
            if nf > 0 {
                let (phi, rho_r) = (&mut self.phi[r * nf..][..nf], &rho[r * w..][..w]);
                for k in 0..nf {
                    let ph = -dot(&v, &z_f[k]);
                    phi[k] = ph;
                    let mut rf = 0.0;
                    for b in 0..nb {
                        rf += rho_r[k * nb + b] * fvals[k * nb + b];
                    }
                    u += rf * ph;
                }
            }
            command[r] = u;
        }
        if let Some(null) = null {
            let mut d = [0.0f64; N];
            for (b, &u) in cols().zip(command.iter()) {
                for i in 0..N {
                    d[i] += b[i] * u;
                }
            }
            self.demand.as_mut_slice().copy_from_slice(&d);
            let z_d = factor.solve(&d);
            for ((nr, b), (&u, &iw)) in null.iter_mut().zip(cols()).zip(command.iter().zip(inv_w)) {
                *nr = u - dot(b, &z_d) * iw;
            }
        }
        true
    }

    /// μ = A w₀, η = A Y, φ = −A B_F, then the row-wise command with the current estimates:
    /// one pass over the rows of A (h × n), each row read once; row r of [μ | η | −φ] is
    /// `a_rᵀ S` with `S = [w₀ | Y | B_F]`.
    pub(super) fn evaluate_rows(&mut self, sig: &FamilySignals) {
        // (sizes checked in `Bank::new`: n ≤ MAX_N, 1 + p + |F| ≤ K_MAX)
        let (n, p) = (sig.w0.len(), self.theta.nrows());
        let nf = self.pattern.failed.len();
        let nb = self.fvals.len().checked_div(nf).unwrap_or(0);
        // the robot sizes and the common failure sizes unrolled; every other size through the
        // same code at run time
        with_robot_sizes!(n, p, N, P => with_failure_sizes!(nf, nb, failed, basis => {
            self.evaluate_rows_with::<N>(sig, Fixed::<N>, Fixed::<P>, failed, basis)
        }), _ => self.evaluate_rows_with::<{ afc_allocation::MAX_N }>(sig, n, p, nf, nb))
    }

    /// `CAP` ≥ n: the stack arrays' length (n itself for the robot sizes); `nf` = |F|, `nb` the
    /// basis length.
    fn evaluate_rows_with<const CAP: usize>(&mut self, sig: &FamilySignals, n: impl Size, p: impl Size, nf: impl Size, nb: impl Size) {
        let (n, p, nf, nb) = (n.get(), p.get(), nf.get(), nb.get());
        let h = self.command.len();
        let w = nf * nb;
        // S = [w₀ | Y | B_F], column by column, on the stack (once per pattern)
        let mut s = [[0.0f64; CAP]; K_MAX];
        s[0][..n].copy_from_slice(sig.w0.as_slice());
        for (col, y) in s[1..1 + p].iter_mut().zip(sig.y.as_slice().chunks_exact(n)) {
            col[..n].copy_from_slice(y);
        }
        for (col, b) in s[1 + p..1 + p + nf].iter_mut().zip(self.b_f.as_slice().chunks_exact(n)) {
            col[..n].copy_from_slice(b);
        }
        let (w0, y, b_f) = (&s[0], &s[1..1 + p], &s[1 + p..1 + p + nf]);
        let map = self.map.map.as_slice();
        let (theta, rho, fvals) = (self.theta.as_slice(), self.rho.as_slice(), self.fvals.as_slice());
        for r in 0..h {
            let mut a = [0.0f64; CAP];
            for i in 0..n {
                a[i] = map[i * h + r];
            }
            // a_rᵀ col, summed in index order (the order the results are compared in)
            let dot = |col: &[f64; CAP]| {
                let mut acc = 0.0;
                for i in 0..n {
                    acc += a[i] * col[i];
                }
                acc
            };
            let mu = dot(w0);
            self.mu[r] = mu;
            let mut u = self.chi[r] * mu + self.map.offset[r];
            let (eta, th) = (&mut self.eta[r * p..(r + 1) * p], &theta[r * p..(r + 1) * p]);
            for l in 0..p {
                let e = dot(&y[l]);
                eta[l] = e;
                u += e * th[l];
            }
            if nf > 0 {
                let (phi, rho_r) = (&mut self.phi[r * nf..(r + 1) * nf], &rho[r * w..(r + 1) * w]);
                for k in 0..nf {
                    let ph = -dot(&b_f[k]);
                    phi[k] = ph;
                    let mut rf = 0.0;
                    for b in 0..nb {
                        rf += rho_r[k * nb + b] * fvals[k * nb + b];
                    }
                    u += rf * ph;
                }
            }
            self.command[r] = u;
        }
    }
}
