//! What a QP solve returns: the solution with its multipliers and residual, how it was obtained
//! ([`SolvePath`]), and the running totals of an allocator ([`QpCounters`]).
//!
//! The multipliers are those of the QP in the crate docs: `λ` of the force equation
//! `B u + ξ = d` and `ν_j` of the bounds, so a caller can check optimality
//! (`ν_j ≥ 0` at an upper bound, `≤ 0` at a lower one) without re-solving.

use nalgebra::DVector;

/// Clarabel's own termination status, kept as data in every [`QpSolution`].
pub type ClarabelStatus = clarabel::solver::SolverStatus;

/// How a solution was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvePath {
    /// The unconstrained minimizer was inside the box: it is the solution (convexity).
    ClosedForm,
    /// The dual active-set method (crate docs, "Fast path") found the active set, warm-started
    /// from the previous solve's; the free rows were re-solved exactly and verified (KKT).
    ActiveSet,
    /// Clarabel found the active set; the free rows were re-solved exactly and verified (KKT).
    Clarabel,
    /// Clarabel returned neither `Solved` nor `AlmostSolved`, or its active set failed
    /// verification: the unconstrained solution was clipped into the box and the free rows
    /// re-solved, repeatedly, until no free row violates a bound. Feasible, not guaranteed
    /// optimal. Counted.
    Fallback,
}

/// The result of one solve. `u = local_map · d + offset` holds to rounding.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// `u`, the efforts of the actuators (`h`).
    pub u: DVector<f64>,
    /// `λ`, the multiplier of `B u + ξ = d` (equal to `ρ_s ξ` when the demand is unattainable).
    pub force_multiplier: DVector<f64>,
    /// `ν_j = b_jᵀλ − w_j(u_j − u_p,j)`: ≥ 0 at an upper bound, ≤ 0 at a lower one, 0 when free.
    pub bound_multiplier: DVector<f64>,
    /// `ξ = d − B u`, the force the allocation does not deliver.
    pub residual: DVector<f64>,
    /// Which path found the answer.
    pub path: SolvePath,
    /// Clarabel's status when Clarabel ran on this solve (of its last stage).
    pub clarabel_status: Option<ClarabelStatus>,
    /// The status of Clarabel's stage 1 (hard equality) when Clarabel ran: anything but
    /// `Solved`/`AlmostSolved` sent the solve to stage 2, i.e. made the demand count as
    /// unattainable — `PrimalInfeasible` is the proof, `MaxIterations` and the like are not.
    pub clarabel_exact_status: Option<ClarabelStatus>,
    /// Clarabel's interior-point iterations on this solve, both stages together (0 when it did
    /// not run).
    pub clarabel_iterations: u32,
    /// Evaluations the active-set fast path made on this solve (0 when it did not run): one
    /// per working-set change.
    pub active_set_iterations: u32,
    /// The free columns of `B` did not have rank n: the demand was not attainable.
    pub unattainable: bool,
}

/// Running totals over the life of an allocator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct QpCounters {
    /// every solve
    pub solves: u64,
    /// answered by the closed form (the unconstrained minimizer inside the box), including an
    /// empty optimal set found by the fast path
    pub closed_form: u64,
    /// answered by the active-set fast path
    pub active_set: u64,
    /// the fast path ran but could not certify an answer (iteration budget, a borderline
    /// attainability decision, a failed verification), so Clarabel answered
    pub active_set_rejected: u64,
    /// solves that ran Clarabel (whatever it returned)
    pub clarabel: u64,
    /// solves that ended in the clip-and-refix fallback ([`SolvePath::Fallback`])
    pub fallbacks: u64,
}
