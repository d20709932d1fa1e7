//! The compensator bank (thesis §4.4, §6.3, §7.3, §8.3; docs/mathematics.md, "The compensator bank" and "Optimized allocation").
//!
//! For each pattern i (failed set `F_i`, healthy set `H_i`) a compensator holds an allocation
//! map `A_i` (|H_i| × n) and per-row estimates. Row j ∈ H_i of its command is
//!
//! ```text
//!   τ_c(i),j = χ_ij μ_ij + η_ij θ_ij + Σ_{k∈F_i} (ρ_ik(j)ᵀ f_ak(t)) φ_ik,j + o_ij
//!   μ_i = A_i w₀,   η_i = A_i Y,   φ_ik = −A_i b_k
//! ```
//!
//! and the bank commands `τ_c = Σ_i τ_c(i)`. With the true pattern i*, estimates equal to
//! `χ_i*` (1 for i*, 0 otherwise), `χ_i* θ*`, `χ_i* ρ_k*`, the compensator delivers
//! `B_H τ_H + Σ_{k∈F} b_k τ̄_k = w₀ + Yθ* = w_d` exactly, since `B_H A = I`. The error
//! `τ_c − τ_c*` is linear in the estimation errors, row by row, and the laws (with
//! `g_j = e_aᵀ b_j`, b_j the column of the row's actuator)
//!
//! ```text
//!   χ̇_ij = −γ_χ g_j μ_ij,    θ̇_ij = −γ_θ g_j η_ijᵀ,    ρ̇_ik(j) = −γ_ρ g_j φ_ik,j f_ak
//! ```
//!
//! cancel the cross terms in `V = ½e_aᵀMe_a + Σ_{rows of healthy actuators} (χ̃²/2γ_χ + …)`, so
//! `V̇ ≤ −e_aᵀK_d e_a` (backstepping: `−c₁‖z₁‖² − c₂‖z₂‖²`) for every pattern; rows of failed
//! actuators never reach the plant and drop out of V. Projection keeps `χ ∈ [0, 1]` and
//! θ, ρ in the convex hull of 0 and the known box of θ*, ρ* (they estimate `χ_i* θ*`, and
//! χ_i* ∈ {0, 1}). The laws are integrated at the control rate (Euler) and projected by a clamp.
//!
//! **Allocation.** Fixed rules give `A_i` directly (offset 0). A QP compensator first
//! evaluates its rows with the unconstrained map (W-weighted `pinv`) and takes the demand
//! `d_i = B_H τ_unc` — with row-consistent estimates exactly the force it means to deliver,
//! `χ w₀ + Yθ − Σ b_k ρ_kᵀf_ak` — then solves the QP for `d_i` in the room it is given, and
//! forms its command in one of two ways ([`QpRows`]):
//!
//! * `Solution` (default): the command is the QP solution u* plus as much (`α ∈ [0, 1]`) of the
//!   null-space part `n = τ_unc − A_unc d_i` of the row-wise command as fits the room; the
//!   regressors stay those of the unconstrained map. `B_H n = 0`, so whenever the demand fits
//!   the room `B_H u = d_i = B_H τ_unc`: the compensator delivers exactly the force of the
//!   unconstrained row-wise parameterization, so for every compensator whose healthy set the
//!   true failure leaves intact (all of them before a failure, and the true pattern's always)
//!   the adaptive laws with its regressors are the exact ones; the command never leaves the
//!   room and is continuous in the state. With the interior solution, `u_p = 0` and all of n
//!   fitting, `u = τ_unc`, the fixed `pinv` bank's command.
//!   When the demand does *not* fit (the QP reports it unattainable) that exactness is lost,
//!   and the compensator uses the `LocalMap` rows below for that step, whose saturated rows stop
//!   adapting.
//! * `LocalMap` (the local map taken literally): re-evaluate the rows with the QP's local map — free
//!   rows get the local weighted pseudo-inverse and the known offset
//!   `o = u_p,Fr − A_Fr (B_S u_S + B_Fr u_p,Fr)` (`−A_Fr B_S u_S` for `u_p = 0`), rows
//!   at a bound output the bound with zero regressors (they do not adapt while saturated). With
//!   row-consistent estimates this reproduces u*; with the per-row estimates of a running bank
//!   it does not, so rows pushed out of the room are pinned at the bound and the rest re-mapped.
//!   Because the local map jumps when a row reaches its bound while the per-row estimates
//!   differ, this variant can chatter at an active-set boundary (measured on
//!   `ch4_lock_in_place_limited`: u1 swinging by 15 N from step to step during the u2 failure,
//!   the error stalling at 4e-4 instead of converging); it is kept for comparison.
//!
//! With no bound active both reduce to the weighted pseudo-inverse — the QP bank is then the
//! fixed `pinv` bank, number for number.
//!
//! **Interior shortcut.** With `u_p = 0` the QP's unconstrained minimizer is `u₀ = A_unc d_i`,
//! the pass-1 map applied to the demand, so when `u₀` lies in the compensator's box it *is*
//! the QP's solution (no bound active) and the allocator is not called: the step costs one
//! `h × n` product more than the fixed bank's. This is exact, not a heuristic; it is taken with
//! solver `auto` and `Solution` rows only (`--solver clarabel` sends every solve to Clarabel).
//! The allocator's warm start is then left at the last active set it found. A compensator with
//! no finite limit or rate limit on any healthy row never meets a bound: its command is
//! `τ_unc` and pass 1 skips the demand and n (the 299-pattern bank without limits: its QP step
//! then costs about the fixed bank's). A solution with no
//! bound active that the allocator returns (on either solver) forms its command with the same
//! interior formula, so `auto` and `--solver clarabel` give the same bits wherever they agree
//! on the active set.
//!
//! **Evaluating pinv rows.** For the W-weighted pseudo-inverse `A = W⁻¹B_Hᵀ G⁻¹` (`G = B_H
//! W⁻¹ B_Hᵀ`; every QP compensator's pass 1 and every fixed `pinv` rule) the map is not formed:
//! with `Z = G⁻¹ S`, `S = [w₀ | Y | B_F]` (1 + p + |F| solves with one Cholesky factor of the
//! n × n Gram matrix), row r of `[μ | η | −φ] = A S` is `b_rᵀ Z / w_r`, read from the plant's
//! `B` in place; the QP's null-space part is `n = τ − W⁻¹B_Hᵀ (G⁻¹ d)`, one more solve. The
//! Gram matrix, its factor and its rank test are those of the allocator's `pinv` map.
//!
//! **Ranges and finiteness.** The laws' pass also widens, per compensator, the range of each
//! estimate column `[χ | θ | ρ]` over the values it writes, and notes a NaN (after the clamp
//! onto a finite box the only non-finite value left). The loop's finiteness check and the
//! metrics' ranges read these, instead of passing over the ~30 000 estimates of a 299-pattern
//! bank twice more every step (hundreds of small arrays that are out of cache by then).
//!
//! The limits bind the *total* command, so the compensators allocate in turn, most likely
//! pattern first (largest mean χ, with a hysteresis of 0.02 so near-ties do not swap places
//! every step), each into the room the earlier ones
//! left: `[τ_min − Σ_earlier, τ_max − Σ_earlier]`. Rate limits bind the change of the total:
//! once every compensator has allocated, where the total's change `Δ_j = Σ_i (u_ij − u_ij,prev)`
//! exceeds `r_j T_s`, every compensator's change on actuator j is scaled by the same
//! `r_j T_s / |Δ_j|`. The total then moves by exactly what the plant's rate limiter would have
//! let through, stays a convex combination of two totals inside the limits (so inside them
//! too), and the plant never has to act; the most likely compensator may use the whole rate
//! budget when the others do not move.

use super::AllocationMode;
use super::{FamilySignals, Pattern};
use crate::failures::Basis;
use afc_allocation::{AllocError, Bounds, FixedAllocator, FixedRule, GramFactor, LocalMap, QpAllocator, QpSettings, RowState, SolvePath};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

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

/// How much larger a compensator's mean χ must be than its predecessor's before it takes its
/// place in the allocation order (QP mode).
pub const ORDER_HYSTERESIS: f64 = 0.02;

/// The box an estimate of `χ_i* x*` must stay in, for a known box `[lo, hi]` of `x*`: with
/// `χ_i* ∈ {0, 1}` it is the convex hull of 0 and the known box.
pub fn estimate_box(known: (f64, f64)) -> (f64, f64) {
    (known.0.min(0.0), known.1.max(0.0))
}

/// The projection boxes of the estimates (the known boxes widened by [`estimate_box`]):
/// θ (p intervals) and ρ (per actuator, per basis function).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateBoxes {
    pub theta: Vec<(f64, f64)>,
    pub rho: Vec<Vec<(f64, f64)>>,
}

impl EstimateBoxes {
    pub fn from_known(theta: &[(f64, f64)], rho: &[Vec<(f64, f64)>]) -> Self {
        Self {
            theta: theta.iter().map(|&b| estimate_box(b)).collect(),
            rho: rho.iter().map(|v| v.iter().map(|&b| estimate_box(b)).collect()).collect(),
        }
    }
}

/// Gains, boxes, bases and initial estimates of the bank.
#[derive(Debug, Clone)]
pub struct BankConfig {
    pub gamma_chi: f64,
    pub gamma_theta: f64,
    pub gamma_rho: f64,
    /// known box of θ* (p entries)
    pub theta_box: Vec<(f64, f64)>,
    /// known box of ρ_k* for each actuator k and basis component
    pub rho_box: Vec<Vec<(f64, f64)>>,
    /// the controller's failure basis f_ak for each actuator k (all of one length)
    pub basis: Vec<Vec<Basis>>,
    /// χ_ij(0), one value per pattern
    pub chi_init: Vec<f64>,
    /// θ_ij(0) (p)
    pub theta_init: Vec<f64>,
    pub rho_init: f64,
    pub sample_period: f64,
}

/// A fixed rule for one pattern, with actuator numbers as the scenario file writes them
/// (1-based, global).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(from = "FixedRuleForm")]
pub enum FixedRuleSpec {
    Select(Vec<usize>),
    Share(Vec<Vec<usize>>),
    Pinv,
}

/// The file form of [`FixedRuleSpec`] (`{ rule = "select", actuators = [..] }`, …).
#[derive(serde::Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
enum FixedRuleForm {
    Select {
        actuators: Vec<usize>,
    },
    Share {
        groups: Vec<Vec<usize>>,
    },
    /// (a struct variant: serde lets unit variants of an internally tagged enum ignore extra
    /// keys, and unknown keys must be rejected)
    Pinv {},
}

impl From<FixedRuleForm> for FixedRuleSpec {
    fn from(f: FixedRuleForm) -> Self {
        match f {
            FixedRuleForm::Select { actuators } => FixedRuleSpec::Select(actuators),
            FixedRuleForm::Share { groups } => FixedRuleSpec::Share(groups),
            FixedRuleForm::Pinv {} => FixedRuleSpec::Pinv,
        }
    }
}

/// Why a fixed rule cannot be built for a pattern.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RuleError {
    /// the rule names an actuator (1-based) that is not among the pattern's healthy ones, at
    /// (group, index) of the rule's list (group `None` for `select`)
    #[error("actuator {actuator} is not a healthy actuator of this pattern")]
    NotHealthy { actuator: usize, at: (Option<usize>, usize) },
    #[error("{0}")]
    Alloc(#[from] AllocError),
}

/// Which allocation the bank uses.
#[derive(Debug, Clone)]
pub enum AllocationSetup {
    /// one rule per pattern; `weights` (m) serve the `pinv` rule
    Fixed { rules: Vec<FixedRuleSpec>, weights: Vec<f64> },
    /// W (m), u_p (m), and the actuator limits and rate limits (m; ±∞ / ∞ for none)
    Qp {
        weights: Vec<f64>,
        preferred: Vec<f64>,
        lower: Vec<f64>,
        upper: Vec<f64>,
        rate: Vec<f64>,
        settings: QpSettings,
        rows: QpRows,
    },
}

/// How a QP compensator turns its solution into rows of command and regressors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpRows {
    /// Command = the QP solution u* (plus the null-space part of the row-wise command that
    /// fits); regressors = those of the unconstrained map (pass 1). Exact while the demand fits
    /// the room (`B_H u = d`), continuous, never leaves the room; `LocalMap` rows on steps where
    /// the demand does not fit.
    #[default]
    Solution,
    /// The local map taken literally: re-evaluate the rows with it (free rows: local
    /// pseudo-inverse and offset; rows at a bound: the bound, zero regressors), pinning rows
    /// that per-row estimates push out of the room.
    LocalMap,
}

/// One pattern's estimates and allocation state at a step. Row r refers to actuator
/// `healthy[r]` of the pattern.
#[derive(Debug, Clone, Copy)]
pub struct PatternView<'a> {
    /// χ_ij, one per healthy row
    pub chi: &'a [f64],
    /// θ_ij, row-major |H| × p
    pub theta: &'a [f64],
    /// ρ_ik(j), row-major |H| × (|F|·basis_len): for row r, failed actuator k (in `failed`
    /// order), basis component b at index r·(|F|·basis_len) + k·basis_len + b
    pub rho: &'a [f64],
    /// allocation row states (all Free for fixed allocation)
    pub rows: &'a [RowState],
    /// this compensator's command on its healthy rows
    pub command: &'a [f64],
    /// the smallest and largest value each column of the estimates has taken since the run
    /// began, this step's included: columns `[χ | θ (p) | ρ (|F|·basis_len, as in a row of
    /// `rho`)]`, one entry each
    pub range_lo: &'a [f64],
    pub range_hi: &'a [f64],
}

/// What one control step cost and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepStats {
    pub allocation_ns: u64,
    pub qp_solves: u32,
    pub clarabel_solves: u32,
    pub fallbacks: u32,
    /// times a compensator had to pin rows its per-row estimates pushed out of the room
    pub pinned: u32,
    /// the first few fallbacks of the step: pattern, Clarabel status, iterations
    pub fallback_log: super::fallback::FallbackLog,
}

/// Errors of the bank: a configuration that does not fit, or an allocation that failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BankError {
    #[error("{what}: expected {expected}")]
    Config { what: &'static str, expected: String },
    #[error("pattern {pattern}: {source}")]
    Rule { pattern: String, source: RuleError },
    #[error("pattern {pattern}: {source}")]
    Allocation { pattern: String, source: AllocError },
}

/// The bank's allocation, by mode: one fixed allocator per compensator, or the QP machinery.
enum Allocation {
    Fixed(Vec<FixedAllocator>),
    Qp(Box<QpBank>),
}

/// QP mode: one QP compensator per pattern, the limits the bank's total must respect, and the
/// room the compensators share in turn.
struct QpBank {
    comps: Vec<QpCompensator>,
    /// u_p (m)
    preferred: Vec<f64>,
    limits: Bounds,
    /// rate limits (m; ∞ for none)
    rate: DVector<f64>,
    /// some rate limit is finite (the compensators' previous commands are kept)
    rated: bool,
    /// what the compensators allocated so far this step left of the limits
    room: Bounds,
    /// allocation order (most likely pattern first)
    order: Vec<usize>,
    rows: QpRows,
    first_step: bool,
    /// u_p = 0 on every actuator
    preferred_is_zero: bool,
    /// take the interior shortcut (u_p = 0, `Solution` rows, solver `auto`)
    interior_shortcut: bool,
    /// mean χ per compensator at this step (scratch of the ordering)
    mean_chi: Vec<f64>,
    /// the total command's change and its scale per actuator (m; scratch of the rate limit)
    rate_change: Vec<f64>,
    rate_scale: Vec<f64>,
}

/// One compensator's QP allocator and its scratch.
struct QpCompensator {
    qp: Box<QpAllocator>,
    /// the W-weighted pseudo-inverse of the pattern (pass 1: the demand)
    unconstrained: FixedAllocator,
    /// scratch for pinning rows (`LocalMap` rows)
    pin_rows: Vec<RowState>,
    /// this compensator's command at the previous step (rate limits)
    last_command: DVector<f64>,
    /// null-space part of the row-wise command (`Solution` rows)
    null: DVector<f64>,
    /// some healthy row has a finite limit or rate limit: without one the QP is never
    /// constrained, its solution is the unconstrained minimizer and all of n fits
    bounded: bool,
}

struct Compensator {
    pattern: Pattern,
    /// χ_ij (h)
    chi: DVector<f64>,
    /// θ_ij stored as p × h (column r = row r's θ), i.e. row-major h × p
    theta: DMatrix<f64>,
    /// ρ_ik(j) stored as (nf·nb) × h (column r = row r's ρ's, failed actuator major)
    rho: DMatrix<f64>,
    b_h: DMatrix<f64>,
    b_f: DMatrix<f64>,
    /// 1 / w of each healthy row when the pattern's (unconstrained) map is the W-weighted
    /// pseudo-inverse, so the rows can be evaluated without forming it
    /// ([`Compensator::evaluate_pinv_rows`]); empty for the `select` and `share` rules
    inv_w: Vec<f64>,
    map: LocalMap,
    /// μ_ij (h)
    mu: Vec<f64>,
    /// η_ij, row-major h × p (row r contiguous, as θ)
    eta: Vec<f64>,
    /// φ_ik,j, row-major h × nf
    phi: Vec<f64>,
    /// basis values of the failed actuators at t, row-major nf × nb
    fvals: Vec<f64>,
    /// the projection box of each entry of a row's ρ (nf × nb, failed actuator major)
    rho_box: Vec<(f64, f64)>,
    command: DVector<f64>,
    demand: DVector<f64>,
}

/// The bank of compensators and its adaptive laws. All storage is allocated in [`Bank::new`].
pub struct Bank {
    n: usize,
    m: usize,
    p: usize,
    nb: usize,
    config: BankConfig,
    boxes: EstimateBoxes,
    comps: Vec<Compensator>,
    allocation: Allocation,
    /// g_j = e_aᵀ b_j per actuator (m), scratch of [`Bank::adapt`]
    gains: Vec<f64>,
    /// the range of every estimate column since the run began ([`PatternView::range_lo`]),
    /// widened by the laws as they write the estimates: compensator i's `[lo | hi]` (each
    /// `range_width` long) at `range_at[i]`, one contiguous array for the whole bank
    ranges: Vec<f64>,
    range_at: Vec<usize>,
    /// every estimate is finite (kept by the laws' pass, see [`Bank::estimates_finite`])
    finite: bool,
}

/// The fixed allocator of one pattern, with the rule's actuator numbers (1-based, global)
/// translated to the pattern's healthy columns.
pub fn fixed_allocator(pat: &Pattern, rule: &FixedRuleSpec, weights: &[f64], n: usize) -> Result<FixedAllocator, RuleError> {
    let h = pat.healthy.len();
    let local = |actuator: usize, at: (Option<usize>, usize)| {
        pat.healthy
            .iter()
            .position(|&x| x + 1 == actuator)
            .ok_or(RuleError::NotHealthy { actuator, at })
    };
    let rule = match rule {
        FixedRuleSpec::Pinv => FixedRule::Pinv(DVector::from_iterator(h, pat.healthy.iter().map(|&j| weights[j]))),
        FixedRuleSpec::Select(s) => FixedRule::Select(s.iter().enumerate().map(|(k, &a)| local(a, (None, k))).collect::<Result<_, _>>()?),
        FixedRuleSpec::Share(groups) => FixedRule::Share(
            groups
                .iter()
                .enumerate()
                .map(|(g, grp)| {
                    grp.iter()
                        .enumerate()
                        .map(|(k, &a)| local(a, (Some(g), k)))
                        .collect::<Result<Vec<_>, _>>()
                })
                .collect::<Result<_, _>>()?,
        ),
    };
    Ok(FixedAllocator::new(rule, n, h)?)
}

impl Bank {
    pub fn new(
        patterns: Vec<Pattern>,
        n: usize,
        m: usize,
        p: usize,
        config: BankConfig,
        setup: AllocationSetup,
    ) -> Result<Self, BankError> {
        let nb = config.basis.first().map_or(0, |b| b.len());
        let config_error = |what, expected: String| BankError::Config { what, expected };
        if config.basis.len() != m || config.basis.iter().any(|b| b.len() != nb) {
            return Err(config_error(
                "failure basis",
                format!("the same number of functions for each of the {m} actuators"),
            ));
        }
        if config.rho_box.len() != m || config.rho_box.iter().any(|b| b.len() != nb) {
            return Err(config_error("rho box", format!("{nb} intervals for each of the {m} actuators")));
        }
        if config.theta_box.len() != p || config.theta_init.len() != p {
            return Err(config_error("theta box and initial theta", format!("{p} entries")));
        }
        let is_interval = |&(lo, hi): &(f64, f64)| lo <= hi && lo.is_finite() && hi.is_finite();
        if !config.theta_box.iter().all(is_interval) || !config.rho_box.iter().flatten().all(is_interval) {
            return Err(config_error(
                "theta box and rho box",
                "finite intervals [lo, hi] with lo ≤ hi".into(),
            ));
        }
        if n > afc_allocation::MAX_N {
            return Err(config_error(
                "force dimension",
                format!("at most {} generalized forces", afc_allocation::MAX_N),
            ));
        }
        if let Some(pat) = patterns.iter().find(|pat| 1 + p + pat.failed.len() > K_MAX) {
            return Err(config_error(
                "bank size",
                format!(
                    "at most {} unknown parameters and failed actuators per pattern together (pattern {}: {p} + {})",
                    K_MAX - 1,
                    pat.name,
                    pat.failed.len()
                ),
            ));
        }
        if config.chi_init.len() != patterns.len() {
            return Err(config_error("chi_init", format!("one value per pattern ({})", patterns.len())));
        }
        let allocation = match &setup {
            AllocationSetup::Fixed { rules, weights } => {
                if rules.len() != patterns.len() {
                    return Err(config_error("fixed rules", format!("one per pattern ({})", patterns.len())));
                }
                let fixed = patterns
                    .iter()
                    .zip(rules)
                    .map(|(pat, rule)| {
                        fixed_allocator(pat, rule, weights, n).map_err(|source| BankError::Rule {
                            pattern: pat.name.clone(),
                            source,
                        })
                    })
                    .collect::<Result<_, _>>()?;
                Allocation::Fixed(fixed)
            }
            AllocationSetup::Qp {
                weights,
                preferred,
                lower,
                upper,
                rate,
                settings,
                rows,
            } => {
                let mut comps = Vec::with_capacity(patterns.len());
                for pat in &patterns {
                    let h = pat.healthy.len();
                    let alloc_error = |source| BankError::Allocation {
                        pattern: pat.name.clone(),
                        source,
                    };
                    let w = DVector::from_iterator(h, pat.healthy.iter().map(|&j| weights[j]));
                    // A side of the box is finite when the limit or the rate limit is.
                    let side = |j: usize, limit: f64, finite: f64, infinite: f64| {
                        if limit.is_finite() || rate[j].is_finite() {
                            finite
                        } else {
                            infinite
                        }
                    };
                    let structure = Bounds {
                        lower: DVector::from_iterator(h, pat.healthy.iter().map(|&j| side(j, lower[j], -1.0, f64::NEG_INFINITY))),
                        upper: DVector::from_iterator(h, pat.healthy.iter().map(|&j| side(j, upper[j], 1.0, f64::INFINITY))),
                    };
                    let qp = QpAllocator::new(n, w.clone(), &structure, settings.clone()).map_err(alloc_error)?;
                    let unconstrained = FixedAllocator::new(FixedRule::Pinv(w), n, h).map_err(alloc_error)?;
                    comps.push(QpCompensator {
                        qp: Box::new(qp),
                        unconstrained,
                        pin_rows: vec![RowState::Free; h],
                        last_command: DVector::zeros(h),
                        null: DVector::zeros(h),
                        bounded: structure.lower.iter().chain(structure.upper.iter()).any(|b| b.is_finite()),
                    });
                }
                let limits = Bounds {
                    lower: DVector::from_vec(lower.clone()),
                    upper: DVector::from_vec(upper.clone()),
                };
                Allocation::Qp(Box::new(QpBank {
                    comps,
                    preferred: preferred.clone(),
                    room: limits.clone(),
                    limits,
                    rate: DVector::from_vec(rate.clone()),
                    rated: rate.iter().any(|r| r.is_finite()),
                    order: (0..patterns.len()).collect(),
                    rows: *rows,
                    first_step: true,
                    preferred_is_zero: preferred.iter().all(|&p| p == 0.0),
                    interior_shortcut: preferred.iter().all(|&p| p == 0.0)
                        && *rows == QpRows::Solution
                        && settings.solver == afc_allocation::SolverChoice::Auto,
                    mean_chi: vec![0.0; patterns.len()],
                    rate_change: vec![0.0; m],
                    rate_scale: vec![1.0; m],
                }))
            }
        };
        // W of each pattern whose (unconstrained) map is the weighted pseudo-inverse
        let pinv_weights: Vec<Vec<f64>> = patterns
            .iter()
            .enumerate()
            .map(|(i, pat)| {
                let weights = match &setup {
                    AllocationSetup::Fixed { rules, weights } => matches!(rules[i], FixedRuleSpec::Pinv).then_some(weights),
                    AllocationSetup::Qp { weights, .. } => Some(weights),
                };
                weights.map_or_else(Vec::new, |w| pat.healthy.iter().map(|&j| w[j]).collect())
            })
            .collect();
        let mut comps = Vec::with_capacity(patterns.len());
        for (i, pat) in patterns.into_iter().enumerate() {
            let h = pat.healthy.len();
            let nf = pat.failed.len();
            let th0 = DVector::from_iterator(p, config.theta_init.iter().copied());
            let mut theta = DMatrix::zeros(p, h);
            for r in 0..h {
                theta.set_column(r, &th0);
            }
            comps.push(Compensator {
                chi: DVector::from_element(h, config.chi_init[i]),
                theta,
                rho: DMatrix::from_element(nf * nb, h, config.rho_init),
                b_h: DMatrix::zeros(n, h),
                b_f: DMatrix::zeros(n, nf),
                inv_w: pinv_weights[i].iter().map(|w| 1.0 / w).collect(),
                map: LocalMap::zeros(h, n),
                mu: vec![0.0; h],
                eta: vec![0.0; h * p],
                phi: vec![0.0; h * nf],
                fvals: vec![0.0; nf * nb],
                rho_box: Vec::new(),
                command: DVector::zeros(h),
                demand: DVector::zeros(n),
                pattern: pat,
            });
        }
        let boxes = EstimateBoxes::from_known(&config.theta_box, &config.rho_box);
        for c in comps.iter_mut() {
            c.rho_box = c
                .pattern
                .failed
                .iter()
                .flat_map(|&jf| boxes.rho[jf][..nb].iter().copied())
                .collect();
        }
        let mut bank = Self {
            n,
            m,
            p,
            nb,
            boxes,
            config,
            comps,
            allocation,
            gains: vec![0.0; m],
            ranges: Vec::new(),
            range_at: Vec::new(),
            finite: true,
        };
        bank.project_all();
        let mut at = 0;
        for c in &bank.comps {
            bank.range_at.push(at);
            at += 2 * c.range_width();
        }
        bank.ranges = vec![0.0; at];
        bank.restart_ranges();
        Ok(bank)
    }

    pub fn patterns(&self) -> impl Iterator<Item = &Pattern> {
        self.comps.iter().map(|c| &c.pattern)
    }
    pub fn len(&self) -> usize {
        self.comps.len()
    }
    pub fn is_empty(&self) -> bool {
        self.comps.is_empty()
    }
    pub fn dims(&self) -> (usize, usize, usize, usize) {
        (self.n, self.m, self.p, self.nb)
    }
    pub fn mode(&self) -> AllocationMode {
        match self.allocation {
            Allocation::Fixed(_) => AllocationMode::Fixed,
            Allocation::Qp(_) => AllocationMode::Qp,
        }
    }
    pub fn config(&self) -> &BankConfig {
        &self.config
    }

    /// χ, θ (row-major h×p), ρ (row-major h×(nf·nb)), allocation rows and command of pattern i.
    pub fn view(&self, i: usize) -> PatternView<'_> {
        let c = &self.comps[i];
        let (range_lo, range_hi) = self.ranges[self.range_at[i]..][..2 * c.range_width()].split_at(c.range_width());
        PatternView {
            chi: c.chi.as_slice(),
            theta: c.theta.as_slice(),
            rho: c.rho.as_slice(),
            rows: &c.map.rows,
            command: c.command.as_slice(),
            range_lo,
            range_hi,
        }
    }

    /// Whether every estimate (χ, θ, ρ of every compensator) is finite. The laws keep this as
    /// they write the estimates ([`Bank::adapt`]; a clamp onto a finite box leaves only NaN
    /// to find), so a loop can check every step for free and look for the culprit only when
    /// there is one.
    pub fn estimates_finite(&self) -> bool {
        self.finite
    }

    /// Starts the estimates' ranges afresh at their current values (a run's first step; also
    /// after [`Bank::set_nominal_estimates`]), and checks every estimate is finite: one
    /// branch-free pass (`x · 0` is 0 for a finite x and NaN otherwise).
    pub fn restart_ranges(&mut self) {
        use afc_allocation::non_finite_poison as poison;
        let mut total = 0.0;
        for (c, &at) in self.comps.iter().zip(&self.range_at) {
            let w = c.range_width();
            let (lo, hi) = self.ranges[at..][..2 * w].split_at_mut(w);
            lo.fill(f64::INFINITY);
            hi.fill(f64::NEG_INFINITY);
            c.widen_ranges(lo, hi);
            total += poison(c.chi.as_slice()) + poison(c.theta.as_slice()) + poison(c.rho.as_slice());
        }
        self.finite = total == 0.0;
    }

    /// The boxes the estimates stay in (the known boxes widened to contain 0).
    pub fn estimate_boxes(&self) -> &EstimateBoxes {
        &self.boxes
    }

    /// Sets every estimate to its nominal value for the case that pattern `truth` is the true
    /// one: `χ = 1` on its rows and 0 elsewhere, `θ = χ θ*`, `ρ_k = χ ρ_k*` (`rho_star[k]` per
    /// actuator). For tests and what-if studies; a controller never knows these.
    pub fn set_nominal_estimates(&mut self, truth: usize, theta_star: &[f64], rho_star: &[Vec<f64>]) {
        let nb = self.nb;
        for (i, c) in self.comps.iter_mut().enumerate() {
            let chi = if i == truth { 1.0 } else { 0.0 };
            c.chi.fill(chi);
            for r in 0..c.pattern.healthy.len() {
                for (l, th) in theta_star.iter().enumerate().take(self.p) {
                    c.theta[(l, r)] = chi * th;
                }
                for (k, &j) in c.pattern.failed.iter().enumerate() {
                    for (b, rh) in rho_star[j].iter().enumerate().take(nb) {
                        c.rho[(k * nb + b, r)] = chi * rh;
                    }
                }
            }
        }
        self.restart_ranges();
    }

    /// Computes the bank's total command `tau_c` (m) for the signals at time t.
    pub fn command(&mut self, t: f64, sig: &FamilySignals, tau_c: &mut DVector<f64>) -> Result<StepStats, BankError> {
        let start = Instant::now();
        let mut stats = StepStats::default();
        for c in self.comps.iter_mut() {
            c.load_basis(&self.config.basis, t);
        }
        tau_c.fill(0.0);
        match &mut self.allocation {
            Allocation::Fixed(fixed) => {
                for (c, alloc) in self.comps.iter_mut().zip(fixed.iter_mut()) {
                    c.evaluate_unconstrained(alloc, sig, None)?;
                }
            }
            Allocation::Qp(qp) => qp.command(&mut self.comps, sig, self.config.sample_period, &mut stats)?,
        }
        // Sum in bank order (not allocation order), so that with no bound active the QP total
        // is the fixed pinv bank's number for number.
        let total = tau_c.as_mut_slice();
        for c in &self.comps {
            for (&j, &u) in c.pattern.healthy.iter().zip(c.command.as_slice()) {
                total[j] += u;
            }
        }
        stats.allocation_ns = start.elapsed().as_nanos() as u64;
        Ok(stats)
    }
    /// One Euler step of the adaptive laws with the regressors of the last [`Bank::command`],
    /// followed by the projection (clamp) onto the boxes; in the same pass, the ranges of the
    /// estimates widen to hold the new values and their finiteness is checked.
    pub fn adapt(&mut self, sig: &FamilySignals) {
        let dt = self.config.sample_period;
        let (gc, gt, gr) = (self.config.gamma_chi, self.config.gamma_theta, self.config.gamma_rho);
        let (n, p, nb) = (self.n, self.p, self.nb);
        // g_j = e_aᵀ b_j depends on the actuator only: once per step, not once per row.
        let e_a = sig.e_a.as_slice();
        for (j, g) in self.gains.iter_mut().enumerate() {
            *g = e_a.iter().zip(&sig.b.as_slice()[j * n..(j + 1) * n]).map(|(e, b)| e * b).sum();
        }
        let boxes = &self.boxes;
        let gains = &self.gains;
        let rates = (dt * gc, dt * gt, dt * gr);
        let mut nan = false;
        let mut ranges = &mut self.ranges[..];
        for c in self.comps.iter_mut() {
            let nf = c.pattern.failed.len();
            let w = c.range_width();
            let (mine, rest) = std::mem::take(&mut ranges).split_at_mut(2 * w);
            ranges = rest;
            let range = mine.split_at_mut(w);
            // unrolled as the row kernel is (`Compensator::evaluate_rows`)
            nan |= with_robot_sizes!(n, p, _N, P => with_failure_sizes!(nf, nb, failed, basis => {
                c.adapt_rows(Fixed::<P>, failed, basis, gains, rates, &boxes.theta, range)
            }), _ => c.adapt_rows(p, nf, nb, gains, rates, &boxes.theta, range));
        }
        // (sticky: a NaN the laws skip because its row's g is 0 is still there)
        self.finite &= !nan;
    }

    fn project_all(&mut self) {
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

/// Compensator `c` has allocated: its command is gone from the room.
fn take_room(room: &mut Bounds, c: &Compensator) {
    let (lower, upper) = (room.lower.as_mut_slice(), room.upper.as_mut_slice());
    for (&j, &u) in c.pattern.healthy.iter().zip(c.command.as_slice()) {
        lower[j] -= u;
        upper[j] -= u;
    }
}

impl QpBank {
    /// Every compensator allocates in turn, most likely pattern first, into the room the
    /// earlier ones left (see the module docs).
    fn command(
        &mut self,
        comps: &mut [Compensator],
        sig: &FamilySignals,
        sample_period: f64,
        stats: &mut StepStats,
    ) -> Result<(), BankError> {
        // Most likely pattern first. Starting from the last step's order, a compensator moves
        // ahead only when its mean χ exceeds its predecessor's by ORDER_HYSTERESIS: patterns
        // with (nearly) equal χ would otherwise swap places from step to step, and the room each
        // gets — hence the command — would chatter.
        for (m, c) in self.mean_chi.iter_mut().zip(comps.iter()) {
            // (nalgebra's `mean`, summed in the same order, without its strided iterator)
            let chi = c.chi.as_slice();
            *m = if chi.is_empty() {
                0.0
            } else {
                chi.iter().fold(0.0, |a, &x| a + x) / chi.len() as f64
            };
        }
        for i in 1..self.order.len() {
            let mut k = i;
            while k > 0 && self.mean_chi[self.order[k]] > self.mean_chi[self.order[k - 1]] + ORDER_HYSTERESIS {
                self.order.swap(k, k - 1);
                k -= 1;
            }
        }
        // The room starts as the position limits; every compensator allocates into what the
        // earlier ones left. Rate limits bind the change of the total: after every compensator
        // has allocated, the changes are scaled back together ([`QpBank::limit_total_rate`]).
        self.room.lower.copy_from(&self.limits.lower);
        self.room.upper.copy_from(&self.limits.upper);
        for &i in &self.order {
            let c = &mut comps[i];
            let QpCompensator {
                qp,
                unconstrained,
                pin_rows,
                last_command: _,
                null,
                bounded,
            } = &mut self.comps[i];
            if self.interior_shortcut && !*bounded {
                // No bound on any row: the interior shortcut always holds and all of n fits,
                // so the command is τ_unc, and neither the demand nor n is needed.
                c.evaluate_unconstrained(unconstrained, sig, None)?;
                stats.qp_solves += 1;
                take_room(&mut self.room, c);
                continue;
            }
            // Pass 1: the rows of the unconstrained map, the demand d = B_H τ_unc, and the
            // null-space part n = τ_unc − A_unc d of the row-wise command.
            c.evaluate_unconstrained(unconstrained, sig, Some(null.as_mut_slice()))?;
            // The box of this compensator: its room, intersected with its rate box; and whether
            // the unconstrained minimizer u₀ = τ_unc − n and τ_unc itself lie in it.
            let (room_lo, room_hi, rate) = (self.room.lower.as_slice(), self.room.upper.as_slice(), self.rate.as_slice());
            let (box_lo, box_hi) = (qp.bounds.lower.as_mut_slice(), qp.bounds.upper.as_mut_slice());
            let (cmd, nul) = (c.command.as_mut_slice(), null.as_slice());
            let (mut u0_inside, mut unc_inside) = (true, true);
            for (r, &j) in c.pattern.healthy.iter().enumerate() {
                let (mut lo, mut hi) = (room_lo[j], room_hi[j]);
                if rate[j].is_finite() {
                    // the rate binds the total, after the loop: only the position room binds
                    // here (a finite stand-in keeps the box structure the allocator was built
                    // for when the actuator has no position limit)
                    lo = lo.max(-1e12);
                    hi = hi.min(1e12);
                }
                box_lo[r] = lo;
                box_hi[r] = hi;
                let (u, u0) = (cmd[r], cmd[r] - nul[r]);
                u0_inside &= u0 >= lo && u0 <= hi;
                unc_inside &= u >= lo && u <= hi;
            }
            stats.qp_solves += 1;
            // Interior shortcut (exact): with u_p = 0 the unconstrained minimizer of the QP is
            // u₀ = A_unc d, the pass-1 map applied to the demand. When it lies in the box it is
            // the QP's solution (the closed form, no bound active), so the allocator's own
            // factorization of the same Gram matrix is not needed. The null-space part is then
            // n = τ_unc − u₀. `--solver clarabel` never takes it.
            if self.interior_shortcut && u0_inside {
                // With τ_unc in the box too, all of n fits (α = 1, the box is convex) and the
                // command is τ_unc itself, bit for bit (the fixed pinv bank's). Else α < 1 is
                // set by the rows where τ_unc leaves the box.
                if !unc_inside {
                    interior_command(cmd, nul, box_lo, box_hi);
                }
                take_room(&mut self.room, c);
                continue;
            }
            // Pass 2: QP in the room left, then the rows.
            c.load_columns(sig);
            qp.b.copy_from(&c.b_h);
            qp.demand.copy_from(&c.demand);
            for (r, &j) in c.pattern.healthy.iter().enumerate() {
                qp.preferred[r] = self.preferred[j];
            }
            let sol = qp.solve().map_err(|source| BankError::Allocation {
                pattern: c.pattern.name.clone(),
                source,
            })?;
            if sol.clarabel_status.is_some() {
                stats.clarabel_solves += 1;
            }
            if sol.path == SolvePath::Fallback {
                stats.fallbacks += 1;
                stats.fallback_log.push(i, sol.clarabel_status, sol.clarabel_iterations);
            }
            let rows_mode = if self.rows == QpRows::Solution && qp.solution().unattainable {
                QpRows::LocalMap
            } else {
                self.rows
            };
            match rows_mode {
                QpRows::Solution => {
                    // Command u* + α n: the QP's solution plus as much (α ∈ [0, 1]) of the
                    // null-space part n = τ_unc − A_unc d of the row-wise command as fits the
                    // room. B_H n = 0, so B_H u = d_i whenever the demand fits: the plant
                    // receives exactly the force of the unconstrained row-wise
                    // parameterization, whose regressors (pass 1) the laws keep. With the
                    // interior solution and all of n fitting, u = τ_unc: the fixed pinv bank.
                    let sol = qp.solution();
                    let (lo, hi) = (qp.bounds.lower.as_slice(), qp.bounds.upper.as_slice());
                    if self.preferred_is_zero && !sol.unattainable && !qp.active_rows().iter().any(|r| r.is_active()) {
                        // No bound active, u_p = 0: the solution is u₀ = τ_unc − n, the
                        // interior shortcut's case, and its formula forms the command whichever
                        // solver found it — so `auto` and `--solver clarabel` give the same
                        // bits wherever they agree on the active set.
                        if !unc_inside {
                            interior_command(c.command.as_mut_slice(), null.as_slice(), lo, hi);
                        }
                    } else {
                        let alpha = fitting_fraction(null.as_slice(), lo, hi, |r| sol.u[r]).max(0.0);
                        c.command.copy_from(&sol.u);
                        c.command.axpy(alpha, null, 1.0);
                    }
                    c.map.rows.copy_from_slice(qp.active_rows());
                }
                QpRows::LocalMap => {
                    c.map.copy_from(qp.local_map());
                    c.evaluate_rows(sig);
                    // Per-row estimates can push a free row slightly past the room the QP
                    // respected; pin such rows at the bound and re-map the rest, until every
                    // row fits.
                    for _ in 0..c.pattern.healthy.len() {
                        let mut pinned = false;
                        for r in 0..c.pattern.healthy.len() {
                            if c.map.rows[r] != RowState::Free {
                                continue;
                            }
                            let (lo, hi) = (qp.bounds.lower[r], qp.bounds.upper[r]);
                            if c.command[r] > hi {
                                c.map.rows[r] = RowState::AtUpper;
                                pinned = true;
                            } else if c.command[r] < lo {
                                c.map.rows[r] = RowState::AtLower;
                                pinned = true;
                            }
                        }
                        if !pinned {
                            break;
                        }
                        stats.pinned += 1;
                        pin_rows.copy_from_slice(&c.map.rows);
                        c.map.copy_from(qp.remap(pin_rows));
                        c.evaluate_rows(sig);
                    }
                }
            }
            take_room(&mut self.room, c);
        }
        if self.rated {
            self.limit_total_rate(comps, sample_period);
        }
        self.first_step = false;
        Ok(())
    }

    /// Keeps the total command's change inside the rate box: where the change of actuator j,
    /// `Δ_j = Σ_i (u_ij − u_ij,prev)`, exceeds `r_j T_s`, every compensator's change on j is
    /// scaled by the same `s_j = r_j T_s / |Δ_j|`. The total then moves by exactly `±r_j T_s`
    /// (what the plant's rate limiter would have let through of the unscaled total), and it is
    /// a convex combination of the previous total and the new one, both inside the position
    /// limits, so it stays inside them too. No compensator is held to a share of the rate
    /// budget fixed in advance: the most likely one, which allocates first, may use all of it
    /// when the others do not move. The scaled commands become the compensators' previous
    /// commands. (The first step has no previous command: nothing is scaled.)
    fn limit_total_rate(&mut self, comps: &mut [Compensator], sample_period: f64) {
        if !self.first_step {
            let change = self.rate_change.as_mut_slice();
            change.fill(0.0);
            for (c, qc) in comps.iter().zip(&self.comps) {
                for ((&j, &u), &last) in c.pattern.healthy.iter().zip(c.command.as_slice()).zip(qc.last_command.as_slice()) {
                    change[j] += u - last;
                }
            }
            let scale = self.rate_scale.as_mut_slice();
            let mut any = false;
            for ((s, &d), &r) in scale.iter_mut().zip(change.iter()).zip(self.rate.as_slice()) {
                let budget = r * sample_period;
                *s = if d.abs() > budget { budget / d.abs() } else { 1.0 };
                any |= *s < 1.0;
            }
            if any {
                for (c, qc) in comps.iter_mut().zip(&self.comps) {
                    for ((&j, u), &last) in c
                        .pattern
                        .healthy
                        .iter()
                        .zip(c.command.as_mut_slice())
                        .zip(qc.last_command.as_slice())
                    {
                        if scale[j] < 1.0 {
                            *u = last + scale[j] * (*u - last);
                        }
                    }
                }
            }
        }
        for (c, qc) in comps.iter().zip(self.comps.iter_mut()) {
            qc.last_command.copy_from(&c.command);
        }
    }
}

/// The largest `α ≤ 1` with `u_r + α n_r` inside `[lo_r, hi_r]` on every row (`u` by row; the
/// caller clamps at 0).
fn fitting_fraction(nul: &[f64], lo: &[f64], hi: &[f64], u: impl Fn(usize) -> f64) -> f64 {
    let mut alpha = 1.0f64;
    for (r, &nr) in nul.iter().enumerate() {
        if nr > 0.0 {
            alpha = alpha.min((hi[r] - u(r)) / nr);
        } else if nr < 0.0 {
            alpha = alpha.min((lo[r] - u(r)) / nr);
        }
    }
    alpha
}

/// The command of a compensator whose QP solution is its unconstrained minimizer `u₀ = τ − n`
/// (u_p = 0, no bound active) when `τ` itself leaves the box: `u₀ + α n` with the largest
/// `α ∈ [0, 1]` that keeps every row inside it (the box is convex and holds u₀). `cmd` holds τ.
fn interior_command(cmd: &mut [f64], nul: &[f64], box_lo: &[f64], box_hi: &[f64]) {
    let alpha = fitting_fraction(nul, box_lo, box_hi, |r| cmd[r] - nul[r]);
    if alpha < 1.0 {
        let alpha = alpha.max(0.0);
        for r in 0..nul.len() {
            cmd[r] -= (1.0 - alpha) * nul[r];
        }
    }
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
trait Size: Copy {
    fn get(self) -> usize;
}
#[derive(Clone, Copy)]
struct Fixed<const K: usize>;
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
const K_MAX: usize = 24;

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
    fn range_width(&self) -> usize {
        1 + self.theta.nrows() + self.rho.nrows()
    }

    /// Widens `lo`/`hi` ([`Compensator::range_width`] each) to hold the current estimates.
    fn widen_ranges(&self, lo: &mut [f64], hi: &mut [f64]) {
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

    /// The basis values of the failed actuators at t.
    fn load_basis(&mut self, basis: &[Vec<Basis>], t: f64) {
        let nb = basis.first().map_or(0, |b| b.len());
        for (k, &j) in self.pattern.failed.iter().enumerate() {
            for (bi, f) in basis[j].iter().enumerate() {
                self.fvals[k * nb + bi] = f.eval(t);
            }
        }
    }

    /// This pattern's columns of B, healthy (`b_h`) and failed (`b_f`), for the kernels that
    /// read them from the pattern (the pinv kernel reads them from `sig.b` in place).
    fn load_columns(&mut self, sig: &FamilySignals) {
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
    fn evaluate_unconstrained(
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
    fn evaluate_rows(&mut self, sig: &FamilySignals) {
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
