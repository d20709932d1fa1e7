//! Problem data shared by the allocators: bounds and the local allocation map.

use nalgebra::{DMatrix, DVector};

/// Per-actuator box `lo ≤ u ≤ hi`; `±∞` marks a side without a limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub lower: DVector<f64>,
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

    pub fn len(&self) -> usize {
        self.lower.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lower.is_empty()
    }

    /// Intersects the box with the rate box `[last − rate·dt, last + rate·dt]` (entries of
    /// `rate` that are infinite leave their actuator alone). If the two boxes do not meet (the
    /// last command was outside the limits) the position limit wins: the actuator is pinned to
    /// the limit nearest the rate box, which is the reachable value closest to legal.
    pub fn intersect_rate(&mut self, last: &DVector<f64>, rate: &DVector<f64>, dt: f64) {
        for j in 0..self.len() {
            if !rate[j].is_finite() {
                continue;
            }
            let lo = last[j] - rate[j] * dt;
            let hi = last[j] + rate[j] * dt;
            let new_lo = self.lower[j].max(lo);
            let new_hi = self.upper[j].min(hi);
            if new_lo <= new_hi {
                self.lower[j] = new_lo;
                self.upper[j] = new_hi;
            } else if hi < self.lower[j] {
                self.upper[j] = self.lower[j];
            } else {
                self.lower[j] = self.upper[j];
            }
        }
    }
}

/// Where a row of an allocation sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowState {
    Free,
    AtLower,
    AtUpper,
}

impl RowState {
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
    pub rows: Vec<RowState>,
}

impl LocalMap {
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

    pub fn active_count(&self) -> usize {
        self.rows.iter().filter(|r| r.is_active()).count()
    }
}
