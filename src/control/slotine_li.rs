//! Slotine–Li with unknown parameters (thesis §6.2.1; docs/mathematics.md, "Controller families").
//!
//! ```text
//!   e = q − q_d,   s = ė + Λe,   v = q̇_d − Λe,   v̇ = q̈_d − Λė
//!   M v̇ + C v + G = Y(q,q̇,v,v̇) θ* + F(q,q̇,v,v̇)
//!   w_d = Y θ* + F − K_d s
//! ```
//!
//! With `Bτ = w_d` the closed loop is `M ṡ + C s + K_d s = 0`, and `V = ½sᵀMs` gives
//! `V̇ = −sᵀK_d s` by the skew-symmetry of `Ṁ − 2C`. Λ and K_d are diagonal here.

use super::{FamilySignals, Reference};
use crate::plants::LagrangianModel;
use nalgebra::DVector;

/// The Slotine–Li family: its gains and the scratch of [`SlotineLi::signals`].
#[derive(Debug, Clone)]
pub struct SlotineLi {
    /// the diagonal of Λ (n)
    pub lambda: DVector<f64>,
    /// the diagonal of K_d (n)
    pub kd: DVector<f64>,
    q: DVector<f64>,
    qd: DVector<f64>,
    q_ref: DVector<f64>,
    qd_ref: DVector<f64>,
    qdd_ref: DVector<f64>,
    v: DVector<f64>,
    vd: DVector<f64>,
    f: DVector<f64>,
}

impl SlotineLi {
    /// The family with the diagonals of Λ and K_d (n each).
    pub fn new(lambda: DVector<f64>, kd: DVector<f64>) -> Self {
        let n = lambda.len();
        let z = || DVector::zeros(n);
        Self {
            lambda,
            kd,
            q: z(),
            qd: z(),
            q_ref: z(),
            qd_ref: z(),
            qdd_ref: z(),
            v: z(),
            vd: z(),
            f: z(),
        }
    }

    /// Fills `out` for state `x` at time `t`. Allocation-free.
    pub fn signals(&mut self, model: &dyn LagrangianModel, x: &DVector<f64>, reference: &Reference, t: f64, out: &mut FamilySignals) {
        model.split(x, &mut self.q, &mut self.qd);
        reference.eval(t, &mut self.q_ref, &mut self.qd_ref, &mut self.qdd_ref);
        for k in 0..self.q.len() {
            let e = self.q[k] - self.q_ref[k];
            let ed = self.qd[k] - self.qd_ref[k];
            let l = self.lambda[k];
            out.tracking_error[k] = e;
            out.e_a[k] = ed + l * e;
            self.v[k] = self.qd_ref[k] - l * e;
            self.vd[k] = self.qdd_ref[k] - l * ed;
        }
        model.regressor(&self.q, &self.qd, &self.v, &self.vd, &mut out.y, &mut self.f);
        model.input(&self.q, &mut out.b);
        for k in 0..self.q.len() {
            out.w0[k] = self.f[k] - self.kd[k] * out.e_a[k];
        }
        out.reference.copy_from(&self.q_ref);
    }
}
