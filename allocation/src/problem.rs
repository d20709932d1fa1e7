//! Problem data shared by the allocators: bounds and the local allocation map.

use nalgebra::{DMatrix, DVector};

/// Per-actuator box `lo ≤ u ≤ hi`; `±∞` marks a side without a limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// `lo`, one entry per actuator (`−∞`: no lower limit)
    pub lower: DVector<f64>,
    /// `hi`, one entry per actuator (`+∞`: no upper limit)
    pub upper: DVector<f64>,
}

impl Bounds {
    /// No limit on any of `h` actuators.
    pub fn unbounded(h: usize) -> Self {
        Self {
            lower: DVector::from_element(h, f64::NEG_INFINITY),
            upper: DVector::from_element(h, f64::INFINITY),
        }
    }

    /// The number of actuators.
    pub fn len(&self) -> usize {
        self.lower.len()
    }

    /// No actuator at all.
    pub fn is_empty(&self) -> bool {
        self.lower.is_empty()
    }
}

/// Which box wins where the rate box around the previous value misses the position limits
/// (the previous value lies more than one rate step outside them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxPriority {
    /// the value is pinned to the limit nearest the rate box: what an allocator commands, so
    /// that its command is always legal
    Limits,
    /// the value moves one rate step toward the limits: what a physical actuator does when it
    /// returns from outside its limits (e.g. recovering from a failure value)
    Rate,
}

/// The box `[lo, hi] ∩ [prev − step, prev + step]` of one actuator (`step` = rate limit ×
/// time, `∞` for none). Where the two boxes are disjoint the result is the single point of the
/// winning box ([`BoxPriority`]) nearest the other one.
pub fn limit_and_rate_box(lo: f64, hi: f64, prev: f64, step: f64, priority: BoxPriority) -> (f64, f64) {
    let (rlo, rhi) = (prev - step, prev + step);
    if rhi < lo {
        let v = if priority == BoxPriority::Limits { lo } else { rhi };
        (v, v)
    } else if rlo > hi {
        let v = if priority == BoxPriority::Limits { hi } else { rlo };
        (v, v)
    } else {
        (lo.max(rlo), hi.min(rhi))
    }
}

/// Where a row of an allocation sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowState {
    /// not pinned: its effort is solved from the demand
    Free,
    /// pinned at its lower bound
    AtLower,
    /// pinned at its upper bound
    AtUpper,
}

impl RowState {
    /// At a bound (a member of the active set).
    pub fn is_active(self) -> bool {
        !matches!(self, RowState::Free)
    }
}

/// The affine allocation `u = map · d + offset` valid at the current active set.
///
/// Rows of free actuators carry the (weighted pseudo-inverse) map and the known offset
/// `o_Fr = u_p,Fr − A_Fr(B_S u_S + B_Fr u_p,Fr)`; rows at a bound carry a zero map and the bound
/// value as offset. For a fixed rule the offset is zero and every row is free.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalMap {
    /// `h × n`
    pub map: DMatrix<f64>,
    /// `h`
    pub offset: DVector<f64>,
    /// `h`: which rows are free and which are pinned at a bound
    pub rows: Vec<RowState>,
}

impl LocalMap {
    /// The zero map of `h` actuators and `n` forces, every row free.
    pub fn zeros(h: usize, n: usize) -> Self {
        Self {
            map: DMatrix::zeros(h, n),
            offset: DVector::zeros(h),
            rows: vec![RowState::Free; h],
        }
    }

    /// `u = map · d + offset`, written into `u` without allocating.
    pub fn apply_into(&self, d: &DVector<f64>, u: &mut DVector<f64>) {
        u.copy_from(&self.offset);
        u.gemv(1.0, &self.map, d, 1.0);
    }

    /// Copies another map of the same shape without allocating.
    pub fn copy_from(&mut self, other: &LocalMap) {
        self.map.copy_from(&other.map);
        self.offset.copy_from(&other.offset);
        self.rows.copy_from_slice(&other.rows);
    }

    /// The number of rows at a bound.
    pub fn active_count(&self) -> usize {
        self.rows.iter().filter(|r| r.is_active()).count()
    }
}

/// The data of one QP solve, borrowed from the allocator by the stages that solve it (the
/// exact evaluation, Clarabel).
pub(crate) struct QpData<'a> {
    /// `n × h` effectiveness
    pub b: &'a DMatrix<f64>,
    /// `d`
    pub demand: &'a DVector<f64>,
    /// the box of this solve
    pub bounds: &'a Bounds,
    /// `u_p`
    pub preferred: &'a DVector<f64>,
    /// the diagonal of `W`
    pub weights: &'a DVector<f64>,
    /// `1 / w_j`
    pub inv_weights: &'a [f64],
    /// which upper sides are finite (fixed at construction)
    pub finite_upper: &'a [bool],
    /// which lower sides are finite (fixed at construction)
    pub finite_lower: &'a [bool],
    /// ρ_s
    pub slack_weight: f64,
}
