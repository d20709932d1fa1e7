//! An independent KKT check of an allocation, computed from the primal solution alone.
//!
//! Rows within `active_tol` (relative) of a bound count as active. Two readings of optimality
//! are checked and the better one is reported:
//! * *attainable*: the demand is met (`ξ = 0`) and λ is recovered from the free rows'
//!   stationarity `w_j(u_j − u_p,j) = b_jᵀλ` by least squares (needs rank-n free columns);
//! * *unattainable*: the slack QP's own multiplier `λ = ρ_s ξ`.
//!
//! A wrong solution fails both. The report holds relative residuals.

use crate::linalg::{cholesky_in_place, cholesky_solve_in_place, MAX_N};
use crate::problem::Bounds;
use nalgebra::{DMatrix, DVector};

/// Relative KKT residuals; all are ≈ 0 at an optimum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KktReport {
    /// `max |w_j δ_j − b_jᵀλ|` over free rows, relative to the size of the terms.
    pub stationarity: f64,
    /// largest bound violation, relative to `1 + |bound|`.
    pub primal: f64,
    /// largest wrong-sign bound multiplier, relative to the size of its terms.
    pub dual: f64,
    /// `‖ξ‖∞ / (1 + ‖d‖∞)` in the attainable reading (the demand must be met), else 0.
    pub force: f64,
    /// which reading fitted: the slack QP's (demand unattainable) or the exact one
    pub unattainable: bool,
}

impl KktReport {
    /// The largest of the residuals: what must be small for the point to be optimal.
    pub fn worst(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.dual).max(self.force)
    }
}

/// Checks the KKT conditions of the allocation QP (crate docs) at `u`.
#[allow(clippy::too_many_arguments)]
pub fn kkt_residuals(
    b: &DMatrix<f64>,
    w: &DVector<f64>,
    preferred: &DVector<f64>,
    bounds: &Bounds,
    demand: &DVector<f64>,
    slack_weight: f64,
    u: &DVector<f64>,
    active_tol: f64,
) -> KktReport {
    let (n, h) = b.shape();
    assert!(n <= MAX_N);
    let xi = demand - b * u;
    let delta = u - preferred;
    let mut primal = 0.0f64;
    let mut state = vec![0i8; h]; // 0 free, 1 upper, -1 lower
    for j in 0..h {
        let (lo, hi) = (bounds.lower[j], bounds.upper[j]);
        primal = primal.max((u[j] - hi) / (1.0 + hi.abs())).max((lo - u[j]) / (1.0 + lo.abs()));
        if hi.is_finite() && (u[j] - hi).abs() <= active_tol * (1.0 + hi.abs()) {
            state[j] = 1;
        } else if lo.is_finite() && (u[j] - lo).abs() <= active_tol * (1.0 + lo.abs()) {
            state[j] = -1;
        }
    }
    let exact = report(b, w, &delta, &xi, demand, &state, primal, None);
    let slack = report(b, w, &delta, &xi, demand, &state, primal, Some(&xi * slack_weight));
    if slack.worst() < exact.worst() {
        slack
    } else {
        exact
    }
}

#[allow(clippy::too_many_arguments)]
fn report(
    b: &DMatrix<f64>,
    w: &DVector<f64>,
    delta: &DVector<f64>,
    xi: &DVector<f64>,
    demand: &DVector<f64>,
    state: &[i8],
    primal: f64,
    slack_lambda: Option<DVector<f64>>,
) -> KktReport {
    let (n, h) = b.shape();
    let unattainable = slack_lambda.is_some();
    let (lambda, force) = match slack_lambda {
        Some(l) => (l, 0.0),
        None => {
            // Normal equations of the free rows: (Σ b_j b_jᵀ) λ = Σ b_j w_j δ_j.
            let mut gram = DMatrix::zeros(n, n);
            let mut rhs = vec![0.0; n];
            for j in 0..h {
                if state[j] != 0 {
                    continue;
                }
                for r in 0..n {
                    rhs[r] += b[(r, j)] * w[j] * delta[j];
                    for c in 0..n {
                        gram[(r, c)] += b[(r, j)] * b[(c, j)];
                    }
                }
            }
            if !cholesky_in_place(&mut gram, n) {
                return KktReport {
                    stationarity: f64::INFINITY,
                    primal,
                    dual: 0.0,
                    force: f64::INFINITY,
                    unattainable: false,
                };
            }
            cholesky_solve_in_place(&gram, n, &mut rhs);
            (DVector::from_vec(rhs), xi.amax() / (1.0 + demand.amax()))
        }
    };
    // One scale for the whole problem: the largest term of the stationarity equations.
    let mut terms = vec![(0.0, 0.0); h];
    let mut scale = 1e-300f64;
    for j in 0..h {
        let bl: f64 = (0..n).map(|r| b[(r, j)] * lambda[r]).sum();
        let wd = w[j] * delta[j];
        terms[j] = (bl, wd);
        scale = scale.max(bl.abs()).max(wd.abs());
    }
    let mut stationarity = 0.0f64;
    let mut dual = 0.0f64;
    for j in 0..h {
        let nu = terms[j].0 - terms[j].1;
        match state[j] {
            0 => stationarity = stationarity.max(nu.abs() / scale),
            1 => dual = dual.max(-nu / scale),
            _ => dual = dual.max(nu / scale),
        }
    }
    KktReport {
        stationarity,
        primal: primal.max(0.0),
        dual: dual.max(0.0),
        force,
        unattainable,
    }
}
