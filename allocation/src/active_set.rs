//! The exact fast path: a Goldfarb–Idnani dual active-set method, specialized to a diagonal
//! `W`, `n ≤ SMALL_N` equality rows and bound constraints, warm-started from a working set
//! (crate docs, "Fast path", for the method, its termination and its certificates).
//!
//! Everything is expressed through the free set's `n × n` Gram matrix: for a working set `S`
//! (rows at a bound, with a side each) and optionally one *pending* row `p` being added with
//! partial multiplier `t`,
//!
//! ```text
//!   G = Σ_{j∉S} b_j b_jᵀ / w_j + reg·I,      λ = G⁻¹ (d − Σ_{j∈S} b_j u_j − Σ_{j∉S} b_j u'_p,j)
//!   u_j = u'_p,j + b_jᵀλ / w_j  (j ∉ S),     u'_p,p = u_p,p − σ t / w_p,  u'_p,j = u_p,j otherwise
//!   μ_k = σ_k (b_kᵀλ − w_k (u_k − u_p,k))  (k ∈ S; ≥ 0 is dual feasible)
//! ```
//!
//! with `reg = 0` for the exact problem (`B u = d`) and `reg = 1/ρ_s` for the slack problem.
//! Every point is recomputed from `(S, p, t)` — a Gram matrix and a Cholesky factor of size
//! `n` — rather than updated, so no error accumulates over the iterations.

use crate::problem::RowState;
use crate::small::{dot, Chol, Gram};

/// The problem data of one solve, borrowed from the allocator.
pub(crate) struct View<'a, const N: usize> {
    pub cols: &'a [[f64; N]],
    pub w: &'a [f64],
    pub inv_w: &'a [f64],
    pub up: &'a [f64],
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    pub d: [f64; N],
}

/// Tolerances and the iteration budget of one solve.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Params {
    /// a free row is violated when it leaves its box by more than `primal · (1 + |bound|)`
    pub primal: f64,
    /// an active row's multiplier has the wrong sign when `μ < −dual · scale` (scale: the
    /// largest stationarity term)
    pub dual: f64,
    /// evaluations allowed (both stages together) before giving up
    pub max_iterations: u32,
}

/// How a stage ended.
#[derive(Clone, Copy, Debug)]
pub(crate) enum StageEnd<const N: usize> {
    /// primal and dual feasible: the working set is optimal; `lam` is its force multiplier
    Optimal { lam: [f64; N] },
    /// the row to be added is linearly dependent on the working set and no active multiplier
    /// decreases: the exact problem has no solution; `y` is the dual ray (a candidate
    /// separating direction, `yᵀB u < yᵀd` for every `u` in the box)
    Infeasible { y: [f64; N] },
    /// the iteration budget ran out, or a factorization failed that theory says cannot
    Failed,
}

/// Preallocated state: the working set and, per row, `u_j` (free) or `μ_j` (active).
#[derive(Debug, Clone)]
pub(crate) struct Work {
    pub rows: Vec<RowState>,
    /// a second working set (the slack answer kept while the exact problem is tried)
    pub spare: Vec<RowState>,
    val: Vec<f64>,
    pub iterations: u32,
}

impl Work {
    pub fn new(h: usize) -> Self {
        Self {
            rows: vec![RowState::Free; h],
            spare: vec![RowState::Free; h],
            val: vec![0.0; h],
            iterations: 0,
        }
    }
}

/// A point of the dual method: the factor of the free set's Gram matrix and `λ`.
struct Point<const N: usize> {
    f: Chol<N>,
    lam: [f64; N],
}

/// The pending row and the shift `−σ t / w_p` of its preferred value.
type Pending = Option<(usize, f64)>;

fn evaluate<const N: usize>(v: &View<N>, rows: &[RowState], pending: Pending, reg: f64) -> Option<Point<N>> {
    let mut g = Gram::<N>::zero();
    let mut r = v.d;
    for (j, b) in v.cols.iter().enumerate() {
        let base = match rows[j] {
            RowState::Free => {
                g.add(b, v.inv_w[j]);
                match pending {
                    Some((p, shift)) if p == j => v.up[j] + shift,
                    _ => v.up[j],
                }
            }
            RowState::AtUpper => v.hi[j],
            RowState::AtLower => v.lo[j],
        };
        for i in 0..N {
            r[i] -= b[i] * base;
        }
    }
    let f = if reg > 0.0 {
        g.add_diagonal(reg);
        g.factor_regularized()
    } else {
        g.factor()
    }?;
    Some(Point { lam: f.solve(&r), f })
}

/// What a pass over the rows found at a point.
struct Scan {
    /// the most violated free row and its side (+1 upper, −1 lower)
    violated: Option<(usize, f64)>,
    /// the active row with the most negative multiplier, when beyond the tolerance
    wrong_sign: Option<usize>,
    /// the multiplier below which a sign is wrong (`−dual · scale`)
    mu_floor: f64,
}

/// Fills `val` (u of free rows, μ of active rows) and finds the worst violations.
fn scan<const N: usize>(v: &View<N>, w: &mut Work, pt: &Point<N>, pending: Pending, prm: &Params) -> Scan {
    let mut worst_primal = prm.primal;
    let mut violated = None;
    let mut worst_mu = 0.0f64;
    let mut wrong = None;
    let mut scale = 1e-300f64;
    for (j, b) in v.cols.iter().enumerate() {
        let bl = dot(b, &pt.lam);
        scale = scale.max(bl.abs());
        match w.rows[j] {
            RowState::Free => {
                let up = match pending {
                    Some((p, shift)) if p == j => v.up[j] + shift,
                    _ => v.up[j],
                };
                let u = up + bl * v.inv_w[j];
                w.val[j] = u;
                let (lo, hi) = (v.lo[j], v.hi[j]);
                if u > hi {
                    let e = (u - hi) / (1.0 + hi.abs());
                    if e > worst_primal {
                        worst_primal = e;
                        violated = Some((j, 1.0));
                    }
                } else if u < lo {
                    let e = (lo - u) / (1.0 + lo.abs());
                    if e > worst_primal {
                        worst_primal = e;
                        violated = Some((j, -1.0));
                    }
                }
            }
            state => {
                let (bound, sigma) = if state == RowState::AtUpper {
                    (v.hi[j], 1.0)
                } else {
                    (v.lo[j], -1.0)
                };
                let wd = v.w[j] * (bound - v.up[j]);
                scale = scale.max(wd.abs());
                let mu = sigma * (bl - wd);
                w.val[j] = mu;
                if mu < worst_mu {
                    worst_mu = mu;
                    wrong = Some(j);
                }
            }
        }
    }
    Scan {
        violated,
        wrong_sign: if worst_mu < -prm.dual * scale { wrong } else { None },
        mu_floor: -prm.dual * scale,
    }
}

fn side(sigma: f64) -> RowState {
    if sigma > 0.0 {
        RowState::AtUpper
    } else {
        RowState::AtLower
    }
}

/// One stage of the dual active-set method from the working set in `w.rows` (`reg = 0`: the
/// exact problem, `reg = 1/ρ_s`: the slack problem). On `Optimal`, `w.rows` is the optimal set.
/// On `Infeasible`, `w.rows` is the (dual-feasible) working set at which the ray was found.
pub(crate) fn stage<const N: usize>(v: &View<N>, w: &mut Work, reg: f64, prm: &Params) -> StageEnd<N> {
    // A working set whose free columns do not have rank n is no start: use the empty set.
    let mut pt = match evaluate(v, &w.rows, None, reg) {
        Some(pt) => pt,
        None => {
            w.rows.iter_mut().for_each(|r| *r = RowState::Free);
            match evaluate(v, &w.rows, None, reg) {
                Some(pt) => pt,
                None => return StageEnd::Failed,
            }
        }
    };
    let mut first = true;
    loop {
        let s = scan(v, w, &pt, None, prm);
        // Dual feasibility first (a warm start may carry rows that must be released): at the
        // start release every row with a wrong-sign multiplier at once (a stale warm start
        // then costs one evaluation, not one per row), afterwards the most negative one (the
        // method keeps the signs; only rounding can flip one). Releasing rows adds columns to
        // the free set, so the Gram matrix stays positive definite.
        if let Some(k) = s.wrong_sign {
            if first {
                for j in 0..w.rows.len() {
                    if w.rows[j].is_active() && w.val[j] < s.mu_floor {
                        w.rows[j] = RowState::Free;
                    }
                }
            }
            w.rows[k] = RowState::Free;
            first = false;
            if !tick(w, prm) {
                return StageEnd::Failed;
            }
            pt = match evaluate(v, &w.rows, None, reg) {
                Some(pt) => pt,
                None => return StageEnd::Failed,
            };
            continue;
        }
        first = false;
        // Primal feasible and dual feasible: optimal.
        let Some((p, sigma)) = s.violated else {
            return StageEnd::Optimal { lam: pt.lam };
        };
        // Add p: raise its multiplier t from 0 until p reaches its bound (full step), dropping
        // every active row whose multiplier reaches zero on the way (partial steps).
        let bound = if sigma > 0.0 { v.hi[p] } else { v.lo[p] };
        let bp = &v.cols[p];
        let mut t = 0.0f64;
        loop {
            if !tick(w, prm) {
                return StageEnd::Failed;
            }
            let mut scaled = *bp;
            for x in scaled.iter_mut() {
                *x *= v.inv_w[p];
            }
            // dλ/dt = σ g; du_p/dt = −σ (1 − ℓ) / w_p; dμ_k/dt = σ_k σ b_kᵀg.
            let g = pt.f.solve(&scaled);
            let leverage = dot(bp, &g);
            let mut t2 = f64::INFINITY;
            let mut block = None;
            for (k, bk) in v.cols.iter().enumerate() {
                let sk = match w.rows[k] {
                    RowState::Free => continue,
                    RowState::AtUpper => 1.0,
                    RowState::AtLower => -1.0,
                };
                let dmu = sk * sigma * dot(bk, &g);
                if dmu < 0.0 {
                    let ratio = w.val[k].max(0.0) / -dmu;
                    if ratio < t2 {
                        t2 = ratio;
                        block = Some(k);
                    }
                }
            }
            let violation = sigma * (w.val[p] - bound);
            let t1 = (violation * v.w[p] / (1.0 - leverage)).max(0.0);
            if !(block.is_some() && t2 < t1) {
                // Full step: p reaches its bound and joins the working set.
                w.rows[p] = side(sigma);
                match evaluate(v, &w.rows, None, reg) {
                    Some(nx) => {
                        pt = nx;
                        break;
                    }
                    // p depends on the working set (the free columns without p do not have
                    // rank n): there is no primal step, only the dual one.
                    None if reg == 0.0 => w.rows[p] = RowState::Free,
                    None => return StageEnd::Failed,
                }
            }
            let Some(k) = block else {
                // dependent and nothing blocks: the dual is unbounded along the ray
                let mut y = g;
                for x in y.iter_mut() {
                    *x *= sigma;
                }
                return StageEnd::Infeasible { y };
            };
            // Partial step: t += t2, row k's multiplier is zero, release it.
            t += t2;
            w.rows[k] = RowState::Free;
            let pending = Some((p, -sigma * t * v.inv_w[p]));
            pt = match evaluate(v, &w.rows, pending, reg) {
                Some(pt) => pt,
                None => return StageEnd::Failed,
            };
            scan(v, w, &pt, pending, prm);
        }
    }
}

fn tick(w: &mut Work, prm: &Params) -> bool {
    w.iterations += 1;
    w.iterations <= prm.max_iterations
}

/// Whether `y` proves the demand unattainable: `max_{u ∈ box} yᵀB u < yᵀd` with a margin of
/// `tol` relative to the size of the terms (the support function of the attainable set
/// `B·box` in the direction `y`).
///
/// A row with an infinite side needs `b_jᵀy = 0` exactly (else the support is infinite). A
/// computed ray has `b_jᵀy` at rounding times the conditioning of `G` there, so `y` is first
/// projected onto the orthogonal complement of those rows' columns (the ones with an infinite
/// side and `|b_jᵀy| ≤ 1e-6` of its size): afterwards their `b_jᵀy` is at plain rounding, and
/// must be below `1e-12` of its size. The margin is then that of the projected `y`, which is
/// itself the certificate.
pub(crate) fn separates<const N: usize>(v: &View<N>, y: &[f64; N], tol: f64) -> bool {
    let mut y = *y;
    let mut basis = [[0.0f64; N]; N];
    let mut rank = 0;
    for (j, b) in v.cols.iter().enumerate() {
        if v.lo[j].is_finite() && v.hi[j].is_finite() {
            continue;
        }
        let c = dot(b, &y);
        let toward_infinite = (c > 0.0 && !v.hi[j].is_finite()) || (c < 0.0 && !v.lo[j].is_finite());
        let size = abs_dot(b, &y);
        if c.abs() > 1e-6 * size {
            if toward_infinite {
                return false;
            }
            continue;
        }
        // Gram–Schmidt, twice: the part of b_j not yet in the basis.
        let mut q = *b;
        for _ in 0..2 {
            for e in &basis[..rank] {
                let a = dot(e, &q);
                for i in 0..N {
                    q[i] -= a * e[i];
                }
            }
        }
        let (nq, nb) = (dot(&q, &q).sqrt(), dot(b, b).sqrt());
        if nq > 1e-9 * nb {
            for i in 0..N {
                basis[rank][i] = q[i] / nq;
            }
            rank += 1;
            if rank == N {
                // y must be orthogonal to all of Rⁿ: nothing is proved
                return false;
            }
        }
    }
    for _ in 0..2 {
        for e in &basis[..rank] {
            let a = dot(e, &y);
            for i in 0..N {
                y[i] -= a * e[i];
            }
        }
    }
    let mut support = 0.0f64;
    let mut size = 0.0f64;
    for i in 0..N {
        size += (y[i] * v.d[i]).abs();
    }
    for (j, b) in v.cols.iter().enumerate() {
        let c = dot(b, &y);
        let bound = if c > 0.0 { v.hi[j] } else { v.lo[j] };
        if bound.is_finite() {
            support += c * bound;
            size += (c * bound).abs();
        } else if c.abs() > 1e-12 * abs_dot(b, &y) {
            return false;
        }
    }
    dot(&y, &v.d) - support > tol * size
}

fn abs_dot<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    let mut s = 0.0;
    for i in 0..N {
        s += (a[i] * b[i]).abs();
    }
    s
}
