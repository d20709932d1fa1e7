//! Backstepping with known parameters (thesis §4.3.1; docs/mathematics.md, "Controller families").
//!
//! ```text
//!   z₁ = x₁ − y_m,           β = f⁻¹(−c₁z₁ + ẏ_m),       z₂ = x₂ − β
//!   ż₁ = f x₂ − ẏ_m,         β̇ = (d/dt f⁻¹)(−c₁z₁ + ẏ_m) + f⁻¹(−c₁ż₁ + ÿ_m)
//!   ω_d = −g₁ − c₂z₂ − fᵀz₁ + β̇
//! ```
//!
//! With `g₂u = ω_d`: `ż₁ = −c₁z₁ + f z₂`, `ż₂ = −fᵀz₁ − c₂z₂`, and
//! `V = ½(z₁ᵀz₁ + z₂ᵀz₂)` gives `V̇ = −c₁‖z₁‖² − c₂‖z₂‖²` (thesis eq. 4.60). β̇ is analytic.

use super::{FamilySignals, Reference};
use crate::plants::BacksteppingModel;
use nalgebra::{DMatrix, DVector};

/// The backstepping family: its gains and the scratch of [`Backstepping::signals`].
#[derive(Debug, Clone)]
pub struct Backstepping {
    /// c₁, the gain of the first step (`β = f⁻¹(−c₁z₁ + ẏ_m)`)
    pub c1: f64,
    /// c₂, the gain of the second step (`−c₂z₂` in ω_d)
    pub c2: f64,
    x1: DVector<f64>,
    x2: DVector<f64>,
    ym: DVector<f64>,
    ymd: DVector<f64>,
    ymdd: DVector<f64>,
    z1: DVector<f64>,
    z1d: DVector<f64>,
    f: DMatrix<f64>,
    f_inv: DMatrix<f64>,
    f_inv_dot: DMatrix<f64>,
    t1: DVector<f64>,
    t2: DVector<f64>,
    g1: DVector<f64>,
}

impl Backstepping {
    /// The family for n outputs with gains c₁, c₂.
    pub fn new(n: usize, c1: f64, c2: f64) -> Self {
        let v = || DVector::zeros(n);
        let m = || DMatrix::zeros(n, n);
        Self {
            c1,
            c2,
            x1: v(),
            x2: v(),
            ym: v(),
            ymd: v(),
            ymdd: v(),
            z1: v(),
            z1d: v(),
            f: m(),
            f_inv: m(),
            f_inv_dot: m(),
            t1: v(),
            t2: v(),
            g1: v(),
        }
    }

    /// Fills `out` for state `x` at time `t`. Allocation-free.
    pub fn signals(&mut self, model: &dyn BacksteppingModel, x: &DVector<f64>, reference: &Reference, t: f64, out: &mut FamilySignals) {
        model.split(x, &mut self.x1, &mut self.x2);
        reference.eval(t, &mut self.ym, &mut self.ymd, &mut self.ymdd);
        model.f(&self.x1, &mut self.f);
        model.f_inv(&self.x1, &mut self.f_inv);
        model.f_inv_dot(&self.x1, &self.x2, &mut self.f_inv_dot);
        model.g1(x, &mut self.g1);
        model.g2(x, &mut out.b);
        // z₁, ż₁
        self.z1.copy_from(&self.x1);
        self.z1 -= &self.ym;
        self.f.mul_to(&self.x2, &mut self.z1d);
        self.z1d -= &self.ymd;
        // t1 = −c₁z₁ + ẏ_m ;  β = f⁻¹ t1  (kept in e_a, then z₂ = x₂ − β)
        self.t1.copy_from(&self.ymd);
        self.t1.axpy(-self.c1, &self.z1, 1.0);
        self.f_inv.mul_to(&self.t1, &mut out.e_a);
        out.e_a.axpy(1.0, &self.x2, -1.0); // z₂ = x₂ − β
                                           // t2 = −c₁ż₁ + ÿ_m ; β̇ = ḟ⁻¹ t1 + f⁻¹ t2  (accumulated into w0)
        self.t2.copy_from(&self.ymdd);
        self.t2.axpy(-self.c1, &self.z1d, 1.0);
        self.f_inv_dot.mul_to(&self.t1, &mut out.w0);
        out.w0.gemv(1.0, &self.f_inv, &self.t2, 1.0);
        // ω_d = β̇ − g₁ − c₂z₂ − fᵀz₁
        out.w0 -= &self.g1;
        out.w0.axpy(-self.c2, &out.e_a, 1.0);
        out.w0.gemv_tr(-1.0, &self.f, &self.z1, 1.0);
        out.tracking_error.copy_from(&self.z1);
        out.reference.copy_from(&self.ym);
    }
}
