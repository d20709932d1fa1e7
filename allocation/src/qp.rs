//! The QP allocator: closed-form interior check, the warm-started dual active-set fast path,
//! Clarabel with active-set polishing, and a counted fallback. See the crate docs for the
//! mathematics.

use crate::active_set::{self, Params, StageEnd, View, Work};
use crate::linalg::{all_finite, cholesky_solve_in_place, weighted_pinv_into, MAX_N};
use crate::small::{columns, dot, free_gram, map_row, with_small_n, SMALL_N};
use crate::{AllocError, Bounds, LocalMap, RowState};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use nalgebra::{DMatrix, DVector};

/// Clarabel's own termination status, kept as data in every [`QpSolution`].
pub type ClarabelStatus = clarabel::solver::SolverStatus;

/// Which solver answers a QP: the closed-form interior check, then the exact active-set fast
/// path, then Clarabel when the fast path cannot certify its answer (`Auto`); or Clarabel on
/// every solve (`Clarabel`, the reference).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize), serde(rename_all = "snake_case"))]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SolverChoice {
    #[default]
    Auto,
    Clarabel,
}

impl SolverChoice {
    pub fn name(self) -> &'static str {
        match self {
            SolverChoice::Auto => "auto",
            SolverChoice::Clarabel => "clarabel",
        }
    }
}

/// Settings of a [`QpAllocator`].
#[derive(Debug, Clone, PartialEq)]
pub struct QpSettings {
    /// ρ_s, the weight of the force slack. Only the rank-deficient (unattainable) case uses it.
    pub slack_weight: f64,
    /// `Clarabel` skips the closed-form interior check and runs Clarabel on every solve.
    pub solver: SolverChoice,
    /// Clarabel's gap and feasibility tolerances. Tight, because its stopping tests are relative
    /// and the polish step needs the right active set; the polish then makes the answer exact.
    pub solver_tolerance: f64,
    /// Relative tolerance of the KKT verification of a candidate active set.
    pub verify_tolerance: f64,
    /// Clarabel's iteration limit.
    pub max_iterations: u32,
    /// The active-set fast path's budget (evaluations, both stages together); past it the
    /// solve goes to Clarabel. 0 disables the fast path (`Auto` is then closed form → Clarabel).
    pub max_active_set_iterations: u32,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            slack_weight: 1e6,
            solver: SolverChoice::Auto,
            solver_tolerance: 1e-10,
            verify_tolerance: 1e-9,
            max_iterations: 100,
            max_active_set_iterations: 64,
        }
    }
}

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
    /// verification: the
    /// unconstrained solution was clipped into the box and the free rows re-solved, repeatedly,
    /// until no free row violates a bound. Feasible, not guaranteed optimal. Counted.
    Fallback,
}

/// The result of one solve. `u = local_map · d + offset` holds to rounding.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    pub u: DVector<f64>,
    /// `λ`, the multiplier of `B u + ξ = d` (equal to `ρ_s ξ` when the demand is unattainable).
    pub force_multiplier: DVector<f64>,
    /// `ν_j = b_jᵀλ − w_j(u_j − u_p,j)`: ≥ 0 at an upper bound, ≤ 0 at a lower one, 0 when free.
    pub bound_multiplier: DVector<f64>,
    /// `ξ = d − B u`, the force the allocation does not deliver.
    pub residual: DVector<f64>,
    pub path: SolvePath,
    /// Clarabel's status when Clarabel ran on this solve (of its last stage).
    pub clarabel_status: Option<ClarabelStatus>,
    /// The status of Clarabel's stage 1 (hard equality) when Clarabel ran: anything but
    /// `Solved`/`AlmostSolved` sent the solve to stage 2, i.e. made the demand count as
    /// unattainable — `PrimalInfeasible` is the proof, `MaxIterations` and the like are not.
    pub clarabel_exact_status: Option<ClarabelStatus>,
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
    pub solves: u64,
    pub closed_form: u64,
    /// answered by the active-set fast path
    pub active_set: u64,
    /// the fast path ran but could not certify an answer (iteration budget, a borderline
    /// attainability decision, a failed verification), so Clarabel answered
    pub active_set_rejected: u64,
    pub clarabel: u64,
    pub fallbacks: u64,
}

/// One QP allocator per failure pattern: a persistent Clarabel solver whose data is updated in
/// place (presolve off), plus preallocated workspaces. After [`QpAllocator::new`] no solve on
/// the closed-form or the active-set path allocates.
///
/// The active-set path starts from the previous solve's active set ([`warm_start`](Self::warm_start)),
/// so one allocator per pattern, solved every step, warm-starts itself.
///
/// Usage per step: write [`b`](Self::b), [`demand`](Self::demand), [`bounds`](Self::bounds) (and
/// optionally [`preferred`](Self::preferred)), call [`solve`](Self::solve), read
/// [`solution`](Self::solution) and [`local_map`](Self::local_map).
pub struct QpAllocator {
    n: usize,
    h: usize,
    settings: QpSettings,
    weights: DVector<f64>,
    inv_weights: Vec<f64>,
    /// `n × h` effectiveness of the actuators of this problem.
    pub b: DMatrix<f64>,
    /// `n` demanded generalized force.
    pub demand: DVector<f64>,
    /// The box for this solve. Which sides are finite is fixed at construction.
    pub bounds: Bounds,
    /// `u_p`, preferred effort (default 0).
    pub preferred: DVector<f64>,
    finite_upper: Vec<bool>,
    finite_lower: Vec<bool>,
    /// hard equality `B u = d`: the answer whenever the demand is attainable
    exact: ClarabelStage,
    /// slack eliminated, weight ρ_s: the least-violation answer when it is not
    slack: ClarabelStage,
    raw: DVector<f64>,
    /// the demand is known to be unattainable (stage 1 found no solution): every free set is
    /// solved with the ρ_s-regularized map, i.e. the slack QP exactly
    slack_mode: bool,
    /// the active set the next solve's fast path starts from (the last solve's answer)
    warm: Vec<RowState>,
    /// the last solve's demand was unattainable (its stage-2 set is the warm start of stage 2)
    warm_unattainable: bool,
    fast: Work,
    /// largest stationarity term of the last exact evaluation (scale of the multiplier test)
    scale: f64,
    // workspaces
    rows: Vec<RowState>,
    free: Vec<bool>,
    g: DMatrix<f64>,
    rhs: DVector<f64>,
    local: LocalMap,
    /// the local map of the last exact evaluation is not formed yet ([`Self::local_map`] forms
    /// it from `map_b`, `map_preferred`, `map_shift` and the solution); its rows are always
    /// current
    map_due: bool,
    /// of the last exact evaluation, for the map formed on request: `B`, `u_p` and
    /// `s = d − r = B_S u_S + B_Fr u_p,Fr`
    map_b: DMatrix<f64>,
    map_preferred: DVector<f64>,
    map_shift: DVector<f64>,
    solution: QpSolution,
    counters: QpCounters,
}

impl QpAllocator {
    /// `weights` are the diagonal of W (> 0); `structure` says which bounds are finite (their
    /// values are taken as the initial bounds).
    pub fn new(n: usize, weights: DVector<f64>, structure: &Bounds, settings: QpSettings) -> Result<Self, AllocError> {
        let h = weights.len();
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
        if structure.len() != h {
            return Err(AllocError::Dimension {
                what: "bounds",
                expected: h,
                got: structure.len(),
            });
        }
        if weights.iter().any(|&w| !(w > 0.0 && w.is_finite())) {
            return Err(AllocError::Invalid {
                what: "weights",
                why: "every effort weight must be positive and finite".into(),
            });
        }
        if !(settings.slack_weight > 0.0 && settings.slack_weight.is_finite()) {
            return Err(AllocError::Invalid {
                what: "slack weight",
                why: "must be positive and finite".into(),
            });
        }
        for j in 0..h {
            let (lo, hi) = (structure.lower[j], structure.upper[j]);
            if lo.is_nan() || hi.is_nan() || lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                return Err(AllocError::Invalid {
                    what: "bounds",
                    why: format!("actuator {j}: [{lo}, {hi}] is not a box"),
                });
            }
        }
        let finite_upper: Vec<bool> = structure.upper.iter().map(|x| x.is_finite()).collect();
        let finite_lower: Vec<bool> = structure.lower.iter().map(|x| x.is_finite()).collect();
        let exact = ClarabelStage::new(Formulation::Exact, n, h, &weights, &finite_upper, &finite_lower, &settings)?;
        let slack = ClarabelStage::new(Formulation::Slack, n, h, &weights, &finite_upper, &finite_lower, &settings)?;
        let solution = QpSolution {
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
        };
        Ok(Self {
            n,
            h,
            settings,
            inv_weights: weights.iter().map(|w| 1.0 / w).collect(),
            weights,
            b: DMatrix::zeros(n, h),
            demand: DVector::zeros(n),
            bounds: structure.clone(),
            preferred: DVector::zeros(h),
            finite_upper,
            finite_lower,
            exact,
            slack,
            raw: DVector::zeros(h),
            slack_mode: false,
            warm: vec![RowState::Free; h],
            warm_unattainable: false,
            fast: Work::new(h),
            scale: 1.0,
            rows: vec![RowState::Free; h],
            free: vec![true; h],
            g: DMatrix::zeros(n, n),
            rhs: DVector::zeros(n),
            local: LocalMap::zeros(h, n),
            map_due: false,
            map_b: DMatrix::zeros(n, h),
            map_preferred: DVector::zeros(h),
            map_shift: DVector::zeros(n),
            solution,
            counters: QpCounters::default(),
        })
    }

    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    pub fn set_solver(&mut self, solver: SolverChoice) {
        self.settings.solver = solver;
    }

    pub fn weights(&self) -> &DVector<f64> {
        &self.weights
    }

    pub fn dims(&self) -> (usize, usize) {
        (self.n, self.h)
    }

    pub fn solution(&self) -> &QpSolution {
        &self.solution
    }

    /// The local map at the last solve's active set. With the exact problem (the demand
    /// attainable) the solve leaves it unformed — a controller that uses only the solution and
    /// the active set ([`Self::active_rows`]) does not pay for the h map rows — and the first
    /// call forms it from that solve's data (kept at the solve, so later writes to
    /// [`b`](Self::b), [`demand`](Self::demand) or [`preferred`](Self::preferred) do not
    /// change it).
    pub fn local_map(&mut self) -> &LocalMap {
        self.form_map();
        &self.local
    }

    /// The last solve's active set (the rows of its local map), without forming the map.
    pub fn active_rows(&self) -> &[RowState] {
        &self.local.rows
    }

    pub fn counters(&self) -> QpCounters {
        self.counters
    }

    /// The active set the next solve's fast path starts from: the last solve's answer, or what
    /// [`set_warm_start`](Self::set_warm_start) wrote. [`remap`](Self::remap) leaves it alone.
    pub fn warm_start(&self) -> &[RowState] {
        &self.warm
    }

    /// Prescribes the fast path's starting set for the next solve (any set: rows whose side is
    /// infinite are started free, a set that is not dual feasible is pruned). `unattainable`
    /// says whether it is a slack-problem set (then it also starts stage 2).
    pub fn set_warm_start(&mut self, rows: &[RowState], unattainable: bool) -> Result<(), AllocError> {
        if rows.len() != self.h {
            return Err(AllocError::Dimension {
                what: "warm-start rows",
                expected: self.h,
                got: rows.len(),
            });
        }
        self.warm.copy_from_slice(rows);
        self.warm_unattainable = unattainable;
        Ok(())
    }

    /// Clarabel's unpolished `u` from the last solve that ran Clarabel (for tests and audits).
    pub fn clarabel_raw(&self) -> &DVector<f64> {
        &self.raw
    }

    /// Solves the QP for the current data. Errors only on inconsistent data (a bound that was
    /// declared finite became infinite, a NaN); the solver's own status is data in the solution.
    pub fn solve(&mut self) -> Result<&QpSolution, AllocError> {
        self.check_data()?;
        self.counters.solves += 1;
        self.solution.clarabel_status = None;
        self.solution.clarabel_exact_status = None;
        self.solution.clarabel_iterations = 0;
        self.solution.active_set_iterations = 0;
        self.slack_mode = false;
        self.solve_paths();
        self.warm.copy_from_slice(&self.rows);
        self.warm_unattainable = self.solution.unattainable;
        Ok(&self.solution)
    }

    /// Closed form → active set → Clarabel (+ polish) → fallback; leaves the answer in
    /// `self.solution`, `self.local` and `self.rows`.
    fn solve_paths(&mut self) {
        if self.settings.solver == SolverChoice::Auto {
            let fast = self.settings.max_active_set_iterations > 0 && self.n <= SMALL_N;
            // With a non-empty warm start the active-set method's first evaluation replaces
            // the closed-form check (an empty optimal set is still reported as closed form).
            let closed_form_first = !fast || !self.warm.iter().any(|r| r.is_active());
            if closed_form_first && self.closed_form() {
                return;
            }
            if fast {
                if self.active_set() {
                    if !self.slack_mode && !self.rows.iter().any(|r| r.is_active()) {
                        self.solution.path = SolvePath::ClosedForm;
                        self.counters.closed_form += 1;
                    } else {
                        self.solution.path = SolvePath::ActiveSet;
                        self.counters.active_set += 1;
                    }
                    return;
                }
                self.counters.active_set_rejected += 1;
                self.slack_mode = false;
                if !closed_form_first && self.closed_form() {
                    return;
                }
            }
        }

        self.counters.clarabel += 1;
        // Stage 1: hard equality. Stage 2 (slack) only when stage 1 finds no solution, which
        // is how an unattainable demand shows itself.
        let mut status = self.exact.solve(
            &self.b,
            &self.demand,
            &self.bounds,
            &self.preferred,
            &self.weights,
            &self.finite_upper,
            &self.finite_lower,
            self.settings.slack_weight,
        );
        self.solution.clarabel_exact_status = Some(status);
        let mut iterations = self.exact.solver.info.iterations;
        let mut stage_is_exact = true;
        if !matches!(status, ClarabelStatus::Solved | ClarabelStatus::AlmostSolved) {
            status = self.slack.solve(
                &self.b,
                &self.demand,
                &self.bounds,
                &self.preferred,
                &self.weights,
                &self.finite_upper,
                &self.finite_lower,
                self.settings.slack_weight,
            );
            iterations += self.slack.solver.info.iterations;
            stage_is_exact = false;
            self.slack_mode = true;
        }
        self.solution.clarabel_status = Some(status);
        self.solution.clarabel_iterations = iterations;
        let usable = matches!(status, ClarabelStatus::Solved | ClarabelStatus::AlmostSolved);
        let stage = if stage_is_exact { &self.exact } else { &self.slack };
        if usable {
            stage.active_set(&self.finite_upper, &self.finite_lower, &mut self.rows);
            for j in 0..self.h {
                self.raw[j] = stage.solver.solution.x[j];
            }
        } else {
            self.rows.iter_mut().for_each(|r| *r = RowState::Free);
        }
        if usable && self.refine_active_set() {
            self.solution.path = SolvePath::Clarabel;
            return;
        }
        self.fallback();
        self.solution.path = SolvePath::Fallback;
        self.counters.fallbacks += 1;
    }

    /// The closed-form check: the unconstrained minimizer, if it is inside the box.
    fn closed_form(&mut self) -> bool {
        self.rows.iter_mut().for_each(|r| *r = RowState::Free);
        if self.evaluate_candidate(false) {
            self.solution.path = SolvePath::ClosedForm;
            self.counters.closed_form += 1;
            true
        } else {
            false
        }
    }

    /// The fast path (crate docs): the dual active-set method on the exact problem from the
    /// warm set; if it proves the demand unattainable (a verified separating direction), on the
    /// slack problem. The answer is re-solved exactly and verified like Clarabel's; `false`
    /// when anything could not be certified (the caller then runs Clarabel).
    fn active_set(&mut self) -> bool {
        let ok = with_small_n!(self.n, N => self.active_set_small::<N>(), _ => false);
        self.solution.active_set_iterations = self.fast.iterations;
        ok && self.evaluate_candidate(true) && (self.solution.unattainable || self.demand_met())
    }

    /// An attainable answer meets the demand: `|ξ_i| ≤ FORCE_TOLERANCE` of the size of the
    /// terms of `(B u)_i` and `d_i` (the exact evaluation meets it by construction; this catches a
    /// free set whose Gram matrix passed the rank test but is too ill-conditioned to trust).
    fn demand_met(&self) -> bool {
        let s = &self.solution;
        let mut size = 0.0f64;
        for i in 0..self.n {
            let mut row = self.demand[i].abs();
            for j in 0..self.h {
                row += (self.b[(i, j)] * s.u[j]).abs();
            }
            size = size.max(row);
        }
        s.residual.amax() <= FORCE_TOLERANCE * size
    }

    fn active_set_small<const N: usize>(&mut self) -> bool {
        let mut d = [0.0; N];
        d.copy_from_slice(self.demand.as_slice());
        let v = View::<N> {
            cols: columns::<N>(self.b.as_slice()),
            w: self.weights.as_slice(),
            inv_w: &self.inv_weights,
            up: self.preferred.as_slice(),
            lo: self.bounds.lower.as_slice(),
            hi: self.bounds.upper.as_slice(),
            d,
        };
        let tol = self.settings.verify_tolerance;
        let prm = Params {
            primal: 1e-3 * tol,
            dual: 1e-3 * tol,
            max_iterations: self.settings.max_active_set_iterations,
        };
        let work = &mut self.fast;
        work.iterations = 0;
        let warm = |work: &mut Work, warm: &[RowState]| {
            for j in 0..warm.len() {
                work.rows[j] = match warm[j] {
                    RowState::AtUpper if v.hi[j].is_finite() => RowState::AtUpper,
                    RowState::AtLower if v.lo[j].is_finite() => RowState::AtLower,
                    _ => RowState::Free,
                };
            }
        };
        let reg = 1.0 / self.settings.slack_weight;
        // A demand that was unattainable on the last solve usually still is: solve the slack
        // problem first from the last slack set, and keep its answer if its own multiplier λ
        // separates d from the attainable set (then stage 1 cannot have a solution).
        let mut slack_answer = false;
        if self.warm_unattainable {
            warm(work, &self.warm);
            if let StageEnd::Optimal { lam } = active_set::stage(&v, work, reg, &prm) {
                if active_set::separates(&v, &lam, CERTIFICATE_TOLERANCE) {
                    self.rows.copy_from_slice(&work.rows);
                    self.slack_mode = true;
                    return true;
                }
                work.spare.copy_from_slice(&work.rows);
                slack_answer = true;
            }
        }
        warm(work, &self.warm);
        let slack = match active_set::stage(&v, work, 0.0, &prm) {
            StageEnd::Optimal { .. } => false,
            StageEnd::Failed => return false,
            StageEnd::Infeasible { y } => {
                // The exact problem has no solution; stage 2 only once the ray is verified to
                // separate d from everything the box can deliver (borderline: Clarabel decides).
                if !active_set::separates(&v, &y, CERTIFICATE_TOLERANCE) {
                    return false;
                }
                if slack_answer {
                    work.rows.copy_from_slice(&work.spare);
                } else {
                    if self.warm_unattainable {
                        warm(work, &self.warm);
                    }
                    match active_set::stage(&v, work, reg, &prm) {
                        StageEnd::Optimal { .. } => {}
                        _ => return false,
                    }
                }
                true
            }
        };
        self.rows.copy_from_slice(&work.rows);
        self.slack_mode = slack;
        true
    }

    fn check_data(&self) -> Result<(), AllocError> {
        for j in 0..self.h {
            let (lo, hi) = (self.bounds.lower[j], self.bounds.upper[j]);
            if lo.is_finite() != self.finite_lower[j] || hi.is_finite() != self.finite_upper[j] || lo > hi || lo.is_nan() || hi.is_nan() {
                return Err(AllocError::Invalid {
                    what: "bounds",
                    why: format!("actuator {j}: [{lo}, {hi}] does not match the structure the allocator was built for"),
                });
            }
            if !self.preferred[j].is_finite() {
                return Err(AllocError::Invalid {
                    what: "preferred effort",
                    why: format!("actuator {j} is not finite"),
                });
            }
        }
        if !all_finite(self.b.as_slice()) || !all_finite(self.demand.as_slice()) {
            return Err(AllocError::Invalid {
                what: "B or demand",
                why: "contains a non-finite entry".into(),
            });
        }
        Ok(())
    }

    /// Solves the free rows for the active set in `self.rows` and fills the local map and the
    /// solution. Returns whether the candidate passes the KKT verification (primal feasibility
    /// of free rows; with `check_duals`, also the multiplier signs of the active rows).
    fn evaluate_candidate(&mut self, check_duals: bool) -> bool {
        self.solve_free_rows();
        let tol = self.settings.verify_tolerance;
        let s = &self.solution;
        // One scale for the multiplier test: the largest stationarity term.
        let scale = self.scale;
        for j in 0..self.h {
            let nu = s.bound_multiplier[j];
            let ok = match self.rows[j] {
                RowState::Free => {
                    let (lo, hi) = (self.bounds.lower[j], self.bounds.upper[j]);
                    let u = s.u[j];
                    u <= hi + tol * (1.0 + hi.abs()) && u >= lo - tol * (1.0 + lo.abs())
                }
                _ if !check_duals => true,
                RowState::AtUpper => nu >= -tol * scale,
                RowState::AtLower => nu <= tol * scale,
            };
            if !ok {
                return false;
            }
        }
        true
    }

    /// The local map at a prescribed active set (rows at a bound are pinned there, the others
    /// solved exactly), for callers that must keep rows inside the box after evaluating the
    /// map with their own per-row data. Updates [`solution`](Self::solution) to that point,
    /// which is feasible for the pinned rows but need not be the QP optimum.
    pub fn remap(&mut self, rows: &[RowState]) -> &LocalMap {
        self.rows.copy_from_slice(rows);
        self.solve_free_rows();
        self.local_map()
    }

    /// Polishes Clarabel's active set: evaluates it exactly and, while the KKT verification
    /// fails, applies primal–dual active-set corrections (fix free rows that leave the box at
    /// the violated bound; release active rows whose multiplier has the wrong sign). Clarabel's
    /// guess is almost always right, so this is one evaluation; a few rounds repair borderline
    /// rows. Returns whether a verified (KKT) active set was reached.
    fn refine_active_set(&mut self) -> bool {
        let tol = self.settings.verify_tolerance;
        for _ in 0..(2 * self.h + 2) {
            if self.evaluate_candidate(true) {
                return true;
            }
            let mut changed = false;
            for j in 0..self.h {
                let (lo, hi) = (self.bounds.lower[j], self.bounds.upper[j]);
                let u = self.solution.u[j];
                let nu = self.solution.bound_multiplier[j];
                let next = match self.rows[j] {
                    RowState::Free if u > hi + tol * (1.0 + hi.abs()) => RowState::AtUpper,
                    RowState::Free if u < lo - tol * (1.0 + lo.abs()) => RowState::AtLower,
                    RowState::AtUpper if nu < 0.0 => RowState::Free,
                    RowState::AtLower if nu > 0.0 => RowState::Free,
                    state => state,
                };
                if next != self.rows[j] {
                    self.rows[j] = next;
                    changed = true;
                }
            }
            if !changed {
                return false;
            }
        }
        false
    }

    /// The exact minimizer on the free rows for the active set in `self.rows` (crate docs):
    /// solution, multipliers, residual and local map, and `self.scale`.
    fn solve_free_rows(&mut self) {
        self.map_due = false;
        with_small_n!(self.n, N => self.solve_free_rows_small::<N>(), _ => self.solve_free_rows_dyn())
    }

    /// Forms the local map of the last exact evaluation if it is due, as the eager evaluation
    /// of the regularized (slack) case forms its own: rows `G⁻¹b_j/w_j` of the free set's
    /// factor, offsets `u_p,j − A_j s` (so with `u_p = 0` and no row at a bound, `s = 0` and the
    /// offsets are exactly 0, the pinv map's).
    fn form_map(&mut self) {
        if self.map_due {
            with_small_n!(self.n, N => self.form_map_small::<N>(), _ => unreachable!("the dynamic sizes form the map eagerly"));
            self.map_due = false;
        }
    }

    fn form_map_small<const N: usize>(&mut self) {
        let h = self.h;
        let cols = columns::<N>(self.map_b.as_slice());
        let rows = &self.local.rows[..];
        let inv_w = &self.inv_weights[..h];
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
    fn solve_free_rows_small<const N: usize>(&mut self) {
        let h = self.h;
        let cols = columns::<N>(self.b.as_slice());
        let w = self.weights.as_slice();
        let inv_w = |j: usize| self.inv_weights[j];
        let rows = &self.rows[..];
        let free = |j: usize| !rows[j].is_active();
        let mut unattainable = self.slack_mode;
        let exact = if self.slack_mode {
            None
        } else {
            free_gram(cols, inv_w, free, 0.0).factor()
        };
        let f = match exact {
            Some(f) => f,
            None => {
                unattainable = true;
                let reg = 1.0 / self.settings.slack_weight;
                free_gram(cols, inv_w, free, reg)
                    .factor_regularized()
                    .expect("the regularized Gram matrix of finite data is positive definite")
            }
        };
        let (lo, hi, up) = (
            self.bounds.lower.as_slice(),
            self.bounds.upper.as_slice(),
            self.preferred.as_slice(),
        );
        let sol = &mut self.solution;
        let mut d = [0.0; N];
        d.copy_from_slice(self.demand.as_slice());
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
                &self.inv_weights[..h],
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
            self.map_b.copy_from(&self.b);
            self.map_preferred.copy_from(&self.preferred);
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
                let a = map_row(&f, b, self.inv_weights[j]);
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
    fn solve_free_rows_dyn(&mut self) {
        let (n, h) = (self.n, self.h);
        for j in 0..h {
            self.free[j] = !self.rows[j].is_active();
            self.local.rows[j] = self.rows[j];
        }
        let mut unattainable = self.slack_mode;
        if self.slack_mode || !weighted_pinv_into(&self.b, &self.weights, &self.free, 0.0, &mut self.g, &mut self.local.map) {
            unattainable = true;
            let reg = 1.0 / self.settings.slack_weight;
            let ok = weighted_pinv_into(&self.b, &self.weights, &self.free, reg, &mut self.g, &mut self.local.map);
            debug_assert!(ok, "regularized Gram matrix is positive definite");
        }
        // Bound values of the active rows and the offset c = B_S u_S + B_Fr u_p,Fr.
        let sol = &mut self.solution;
        for j in 0..h {
            sol.u[j] = match self.rows[j] {
                RowState::AtUpper => self.bounds.upper[j],
                RowState::AtLower => self.bounds.lower[j],
                RowState::Free => self.preferred[j],
            };
        }
        // rhs = r = d − B_S u_S − B_Fr u_p
        self.rhs.copy_from(&self.demand);
        self.rhs.gemv(-1.0, &self.b, &sol.u, 1.0);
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
                    ad += self.local.map[(j, r)] * self.demand[r];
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
        sol.residual.copy_from(&self.demand);
        sol.residual.gemv(-1.0, &self.b, &sol.u, 1.0);
        for j in 0..h {
            let bl: f64 = (0..n).map(|r| self.b[(r, j)] * lam[r]).sum();
            sol.bound_multiplier[j] = if self.free[j] {
                0.0
            } else {
                bl - self.weights[j] * (sol.u[j] - self.preferred[j])
            };
        }
        sol.unattainable = unattainable;
        let mut scale = 1e-300f64;
        for j in 0..h {
            let bl: f64 = (0..n).map(|r| self.b[(r, j)] * sol.force_multiplier[r]).sum();
            scale = scale.max(bl.abs()).max((self.weights[j] * (sol.u[j] - self.preferred[j])).abs());
        }
        self.scale = scale;
    }

    /// Clip-and-refix from the current candidate: fix every free row that violates its box at
    /// the violated bound and re-solve, until no free row violates (at most h rounds).
    fn fallback(&mut self) {
        for _ in 0..=self.h {
            self.solve_free_rows();
            let mut changed = false;
            for j in 0..self.h {
                if self.rows[j].is_active() {
                    continue;
                }
                let u = self.solution.u[j];
                if u > self.bounds.upper[j] {
                    self.rows[j] = RowState::AtUpper;
                    changed = true;
                } else if u < self.bounds.lower[j] {
                    self.rows[j] = RowState::AtLower;
                    changed = true;
                }
            }
            if !changed {
                return;
            }
        }
    }
}

/// Largest unmet force of an attainable fast answer, relative to the size of the terms of `B u`.
const FORCE_TOLERANCE: f64 = 1e-8;

/// Margin (relative to the size of its terms) by which a separating direction must separate
/// the demand from the attainable set before the fast path calls a demand unattainable: 10⁴
/// times the rounding of the support-function sum (≈ h·ε of its size), so a certified margin
/// is a proof, and a demand that misses the attainable set by only ~1e-8 (which a control loop
/// produces at the edge of the rate box) is still decided here — Clarabel's stage 1 is erratic
/// exactly there (`AlmostSolved`, then a failed polish).
const CERTIFICATE_TOLERANCE: f64 = 1e-11;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Formulation {
    /// `min ½(u−u_p)ᵀW(u−u_p)  s.t.  B u = d,  box` — infeasible when `d` is unattainable.
    Exact,
    /// `min ½uᵀ(W + ρ_s BᵀB)u − (W u_p + ρ_s Bᵀd)ᵀu  s.t.  box` — the slack `ξ = d − Bu`
    /// eliminated, so it is feasible for every demand and has no tiny coefficients.
    Slack,
}

/// One persistent Clarabel solver and the buffers its in-place updates read from.
struct ClarabelStage {
    form: Formulation,
    solver: DefaultSolver<f64>,
    p_nz: Vec<f64>,
    a_nz: Vec<f64>,
    q_vec: Vec<f64>,
    b_vec: Vec<f64>,
    n_eq: usize,
}

impl ClarabelStage {
    #[allow(clippy::too_many_arguments)]
    fn new(
        form: Formulation,
        n: usize,
        h: usize,
        weights: &DVector<f64>,
        finite_upper: &[bool],
        finite_lower: &[bool],
        settings: &QpSettings,
    ) -> Result<Self, AllocError> {
        let n_eq = if form == Formulation::Exact { n } else { 0 };
        // P: diagonal W (exact) or the dense upper triangle of W + ρ_s BᵀB (slack).
        let mut p_colptr = vec![0usize];
        let mut p_rowval = Vec::new();
        let mut p_nz = Vec::new();
        for c in 0..h {
            let first = if form == Formulation::Exact { c } else { 0 };
            for r in first..=c {
                p_rowval.push(r);
                p_nz.push(if r == c { weights[c] } else { 0.0 });
            }
            p_colptr.push(p_rowval.len());
        }
        let p = CscMatrix::new(h, h, p_colptr, p_rowval, p_nz.clone());
        // A: equality rows (B, dense: every entry structural so updates keep the pattern), then
        // one row per finite bound: +u_j ≤ hi_j, −u_j ≤ −lo_j.
        let mut colptr = vec![0usize];
        let mut rowval = Vec::new();
        let mut a_nz = Vec::new();
        let mut box_row = n_eq;
        for j in 0..h {
            for r in 0..n_eq {
                rowval.push(r);
                a_nz.push(1.0);
            }
            if finite_upper[j] {
                rowval.push(box_row);
                a_nz.push(1.0);
                box_row += 1;
            }
            if finite_lower[j] {
                rowval.push(box_row);
                a_nz.push(-1.0);
                box_row += 1;
            }
            colptr.push(rowval.len());
        }
        let m = box_row;
        let a = CscMatrix::new(m, h, colptr, rowval, a_nz.clone());
        let mut cones = Vec::new();
        if n_eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(n_eq));
        }
        if m > n_eq {
            cones.push(SupportedConeT::NonnegativeConeT(m - n_eq));
        }
        let q_vec = vec![0.0; h];
        let b_vec = vec![0.0; m];
        let tol = settings.solver_tolerance;
        let cl_settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .tol_ktratio(tol.sqrt())
            .max_iter(settings.max_iterations)
            .build()
            .map_err(|e| AllocError::Solver(e.to_string()))?;
        let solver = DefaultSolver::new(&p, &q_vec, &a, &b_vec, &cones, cl_settings).map_err(|e| AllocError::Solver(e.to_string()))?;
        Ok(Self {
            form,
            solver,
            p_nz,
            a_nz,
            q_vec,
            b_vec,
            n_eq,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn solve(
        &mut self,
        b: &DMatrix<f64>,
        d: &DVector<f64>,
        bounds: &Bounds,
        preferred: &DVector<f64>,
        w: &DVector<f64>,
        finite_upper: &[bool],
        finite_lower: &[bool],
        rho: f64,
    ) -> ClarabelStatus {
        let (n, h) = b.shape();
        let mut k = 0;
        let mut ka = 0;
        for c in 0..h {
            match self.form {
                Formulation::Exact => {
                    self.p_nz[k] = w[c];
                    k += 1;
                    for r in 0..n {
                        self.a_nz[ka] = b[(r, c)];
                        ka += 1;
                    }
                    ka += finite_upper[c] as usize + finite_lower[c] as usize;
                }
                Formulation::Slack => {
                    for r in 0..=c {
                        let btb: f64 = (0..n).map(|i| b[(i, r)] * b[(i, c)]).sum();
                        self.p_nz[k] = rho * btb + if r == c { w[c] } else { 0.0 };
                        k += 1;
                    }
                }
            }
            let btd: f64 = (0..n).map(|i| b[(i, c)] * d[i]).sum();
            self.q_vec[c] = -w[c] * preferred[c] - if self.form == Formulation::Slack { rho * btd } else { 0.0 };
        }
        let mut row = 0;
        for r in 0..self.n_eq {
            self.b_vec[row] = d[r];
            row += 1;
        }
        for j in 0..h {
            if finite_upper[j] {
                self.b_vec[row] = bounds.upper[j];
                row += 1;
            }
            if finite_lower[j] {
                self.b_vec[row] = -bounds.lower[j];
                row += 1;
            }
        }
        let updated = self.solver.update_P(&self.p_nz).is_ok()
            && (self.n_eq == 0 || self.solver.update_A(&self.a_nz).is_ok())
            && self.solver.update_b(&self.b_vec).is_ok()
            && self.solver.update_q(&self.q_vec).is_ok();
        if !updated {
            return ClarabelStatus::Unsolved;
        }
        self.solver.solve();
        self.solver.solution.status
    }

    /// A box row is active when its dual exceeds its slack (the strict side of complementarity).
    fn active_set(&self, finite_upper: &[bool], finite_lower: &[bool], rows: &mut [RowState]) {
        let sol = &self.solver.solution;
        let mut row = self.n_eq;
        for j in 0..rows.len() {
            rows[j] = RowState::Free;
            if finite_upper[j] {
                if sol.z[row] > sol.s[row] {
                    rows[j] = RowState::AtUpper;
                }
                row += 1;
            }
            if finite_lower[j] {
                if sol.z[row] > sol.s[row] {
                    rows[j] = RowState::AtLower;
                }
                row += 1;
            }
        }
    }
}
