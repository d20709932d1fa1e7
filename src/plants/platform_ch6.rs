//! The cooperative platform of thesis ch. 6 in its general form (eqs. 6.65–6.67), with the
//! platform's mass m_p and inertia I_p unknown to the controller.
//!
//! ```text
//!   D_c ẍ_o + C_c ẋ_o + G_c = E τ,    x_o ∈ R², τ ∈ R³
//!   D_c = [[2 + 3m_p/2 + 3I_p/b₀,  m_p/2 − I_p/b₀],
//!          [m_p/2 − I_p/b₀,        1 + m_p/2 + I_p/b₀]],   C_c = 0
//!   G_c = (4g + 3m_p g/2,  g + m_p g/2),                   E = [[2, 1, 0], [0, 0, 1]]
//! ```
//!
//! D_c is constant, so `Ḋ_c − 2C_c = 0`, and symmetric positive definite for m_p, I_p ≥ 0
//! (`D_c = D₀ + m_p D_m + I_p D_I` with `D₀ = diag(2, 1)`, `D_m = [[3/2, 1/2], [1/2, 1/2]]`,
//! `D_I = [[3, −1], [−1, 1]]/b₀`, all positive definite). Gravity is a constant force, so
//! `V = G_cᵀ x_o` and `d/dt(½ẋ_oᵀD_cẋ_o + V) = ẋ_oᵀ E τ`.
//!
//! Linear parameterization with `θ* = (m_p, I_p)`:
//!
//! ```text
//!   D_c v̇ + C_c v + G_c = Y θ* + F,   Y = [D_m v̇ + g(3/2, 1/2),  D_I v̇],   F = D₀ v̇ + (4g, g)
//! ```
//!
//! τ₃ cannot fail: without it `E` has rank 1 (thesis §6.4.2).

use super::{check_positive_parameters, LagrangianModel, PhysicalUnits, Plant, PlantError};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

/// The scenario file's `[system]` keys are the field names (`m_p`, `i_p` for the platform);
/// missing keys take the thesis's values.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlatformCh6 {
    /// `m_p`: platform mass, kg, unknown to the controller; default 10.0
    #[serde(rename = "m_p")]
    pub mp: f64,
    /// `i_p`: platform moment of inertia, kg·m², unknown to the controller; default 1.0
    #[serde(rename = "i_p")]
    pub ip: f64,
    /// `b0`: base length, m; default 1.0
    pub b0: f64,
    /// `g`: gravitational acceleration, m/s²; default 9.81
    pub g: f64,
}

impl Default for PlatformCh6 {
    /// Thesis §6.4.3: m_p = 10 kg, I_p = 1 kg·m², b₀ = 1 m; g = 9.81 m/s².
    fn default() -> Self {
        Self {
            mp: 10.0,
            ip: 1.0,
            b0: 1.0,
            g: 9.81,
        }
    }
}

impl PlatformCh6 {
    const E: [[f64; 3]; 2] = [[2.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    fn d0() -> Matrix2<f64> {
        Matrix2::new(2.0, 0.0, 0.0, 1.0)
    }
    fn dm() -> Matrix2<f64> {
        Matrix2::new(1.5, 0.5, 0.5, 0.5)
    }
    fn di(&self) -> Matrix2<f64> {
        Matrix2::new(3.0, -1.0, -1.0, 1.0) / self.b0
    }
    /// D_c, the (constant) inertia matrix in the output coordinates x_o.
    pub fn mass_matrix(&self) -> Matrix2<f64> {
        Self::d0() + Self::dm() * self.mp + self.di() * self.ip
    }
    /// G_c, the (constant) gravity force in the output coordinates x_o, N.
    pub fn gravity_vector(&self) -> Vector2<f64> {
        Vector2::new(4.0 * self.g, self.g) + Vector2::new(1.5, 0.5) * (self.mp * self.g)
    }
    fn generalized_force(tau: &DVector<f64>) -> Vector2<f64> {
        let e = Self::E;
        Vector2::new(
            e[0][0] * tau[0] + e[0][1] * tau[1] + e[0][2] * tau[2],
            e[1][0] * tau[0] + e[1][1] * tau[1] + e[1][2] * tau[2],
        )
    }
}

impl Plant for PlatformCh6 {
    fn name(&self) -> &'static str {
        "platform_ch6"
    }
    fn state_dim(&self) -> usize {
        4
    }
    fn n_outputs(&self) -> usize {
        2
    }
    fn n_actuators(&self) -> usize {
        3
    }
    fn output_names(&self) -> Vec<String> {
        vec!["x_o1".into(), "x_o2".into()]
    }
    fn physical_units(&self) -> PhysicalUnits {
        PhysicalUnits {
            outputs: &["m", "m"],
            effort: "N",
        }
    }
    fn derivative(&self, x: &DVector<f64>, tau: &DVector<f64>, dx: &mut DVector<f64>) {
        let rhs = Self::generalized_force(tau) - self.gravity_vector();
        let acc = self.mass_matrix().cholesky().expect("D_c is positive definite").solve(&rhs);
        dx[0] = x[2];
        dx[1] = x[3];
        dx[2] = acc[0];
        dx[3] = acc[1];
    }
    fn output(&self, x: &DVector<f64>, y: &mut DVector<f64>) {
        y[0] = x[0];
        y[1] = x[1];
    }
    fn input_matrix(&self, _x: &DVector<f64>, b: &mut DMatrix<f64>) {
        for r in 0..2 {
            for c in 0..3 {
                b[(r, c)] = Self::E[r][c];
            }
        }
    }
    fn energy(&self, x: &DVector<f64>) -> f64 {
        let v = Vector2::new(x[2], x[3]);
        0.5 * v.dot(&(self.mass_matrix() * v)) + self.gravity_vector().dot(&Vector2::new(x[0], x[1]))
    }
    fn input_power(&self, x: &DVector<f64>, tau: &DVector<f64>) -> f64 {
        Vector2::new(x[2], x[3]).dot(&Self::generalized_force(tau))
    }
    fn check_parameters(&self) -> Result<(), PlantError> {
        check_positive_parameters(&[("m_p", self.mp), ("i_p", self.ip), ("b0", self.b0), ("g", self.g)])
    }
    /// The payload can change during a run (picked up or dropped).
    fn parameter_names(&self) -> &'static [&'static str] {
        &["m_p", "i_p"]
    }
    fn set_parameter(&mut self, name: &str, value: f64) -> Result<(), PlantError> {
        match name {
            "m_p" => self.mp = value,
            "i_p" => self.ip = value,
            _ => return Err(PlantError::unknown_parameter(name, self.parameter_names())),
        }
        self.check_parameters()
    }
    fn initial_state(&self, y0: &[f64], ydot0: &[f64]) -> Result<DVector<f64>, PlantError> {
        if y0.len() != 2 || ydot0.len() != 2 {
            return Err(PlantError::InvalidInitial("platform_ch6 has 2 outputs (x_o1, x_o2)".into()));
        }
        Ok(DVector::from_vec(vec![y0[0], y0[1], ydot0[0], ydot0[1]]))
    }
    fn as_lagrangian(&self) -> Option<&dyn LagrangianModel> {
        Some(self)
    }
}

impl LagrangianModel for PlatformCh6 {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        3
    }
    fn p(&self) -> usize {
        2
    }
    fn param_names(&self) -> Vec<String> {
        vec!["m_p".into(), "I_p".into()]
    }
    fn split(&self, x: &DVector<f64>, q: &mut DVector<f64>, qd: &mut DVector<f64>) {
        q[0] = x[0];
        q[1] = x[1];
        qd[0] = x[2];
        qd[1] = x[3];
    }
    fn mass(&self, _q: &DVector<f64>, m: &mut DMatrix<f64>) {
        m.copy_from(&self.mass_matrix());
    }
    fn coriolis(&self, _q: &DVector<f64>, _qd: &DVector<f64>, c: &mut DMatrix<f64>) {
        c.fill(0.0);
    }
    fn gravity(&self, _q: &DVector<f64>, g: &mut DVector<f64>) {
        g.copy_from(&self.gravity_vector());
    }
    fn input(&self, q: &DVector<f64>, b: &mut DMatrix<f64>) {
        self.input_matrix(q, b)
    }
    fn regressor(
        &self,
        _q: &DVector<f64>,
        _qd: &DVector<f64>,
        _v: &DVector<f64>,
        vd: &DVector<f64>,
        y: &mut DMatrix<f64>,
        f: &mut DVector<f64>,
    ) {
        let vd = Vector2::new(vd[0], vd[1]);
        let ym = Self::dm() * vd + Vector2::new(1.5, 0.5) * self.g;
        let yi = self.di() * vd;
        for r in 0..2 {
            y[(r, 0)] = ym[r];
            y[(r, 1)] = yi[r];
        }
        let fk = Self::d0() * vd + Vector2::new(4.0 * self.g, self.g);
        f[0] = fk[0];
        f[1] = fk[1];
    }
    fn true_params(&self) -> DVector<f64> {
        DVector::from_vec(vec![self.mp, self.ip])
    }
}
