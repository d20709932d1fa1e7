//! The cooperative platform of thesis ch. 4 (known parameters, backstepping form).
//!
//! Three prismatic actuators hold a rigid platform: q₁ and q₂ stacked on the left, q₃ on the
//! right, base length b₀. Generalized coordinates `q = (q₁, q₂, q₃)`, with
//!
//! ```text
//!   q̄₁ = aᵀq = q₁ + q₂ + q₃,   q̄₂ = cᵀq = q₁ + q₂ − q₃,   a = (1,1,1), c = (1,1,−1)
//!   h = q̄₁/2,                   θ = atan(q̄₂/b₀),   θ̇ = k(q̄₂) q̄̇₂,   k = b₀/(b₀² + q̄₂²)
//! ```
//!
//! Energies (thesis eqs. 4.11–4.12):
//!
//! ```text
//!   T = ½(m₁q̇₁² + (m₁+m₂)q̇₂² + m₃q̇₃²) + ½ m_p ḣ² + ½ I_p θ̇²
//!   V = g (m₁q₁ + (m₁+m₂)q₂ + m₃q₃) + m_p g h
//! ```
//!
//! so `M(q) = diag(m₁, m₁+m₂, m₃) + (m_p/4) a aᵀ + I_p k² c cᵀ`. Only the last term depends on
//! q (through q̄₂), with `∂M_ij/∂q_l = 2 I_p k k' c_i c_j c_l` symmetric in all indices, so the
//! Christoffel symbols give `C = I_p k k' q̄̇₂ c cᵀ`, hence `Ṁ = 2C` and `Ṁ − 2C = 0` (skew),
//! `C q̇ = I_p k k' q̄̇₂² c`, `k' = −2 b₀ q̄₂ /(b₀² + q̄₂²)²`, and `G = g(m₁, m₁+m₂, m₃) + (m_p g/2) a`.
//! The actuators act along their coordinates: `M q̈ + C q̇ + G = τ`.
//!
//! **Backstepping form** (thesis eqs. 4.37–4.47, corrected). Outputs `x₁ = y = (h, θ)`, and
//! `x₂ = (q̄̇₁, q̄̇₂) = P q̇`, `P = [aᵀ; cᵀ]`:
//!
//! ```text
//!   ẋ₁ = f(x₁) x₂,   f = diag(½, b₀/(b₀² + q̄₂²)) = diag(½, cos²θ / b₀)
//!   ẋ₂ = g₁ + g₂ u,  g₁ = −P M⁻¹ (C q̇ + G),   g₂ = P M⁻¹
//! ```
//!
//! The thesis's `f₂₂ = 1/(b₀(1 + θ²))` (eq. 4.43) is wrong; `q̄₂ = b₀ tan θ` gives the form above.
//! Since M depends on q only through q̄₂ and `C q̇` only through (q̄₂, q̄̇₂), g₁ and g₂ are
//! functions of (x₁, x₂) alone: the outputs evolve independently of the internal coordinate
//! `q₁ − q₂`, which the controller neither sees nor controls (it drifts when the left-hand
//! actuators push against each other — a property of the thesis's model, kept).
//! `f⁻¹ = diag(2, b₀/cos²θ)` and `d/dt f⁻¹ = diag(0, 2 tanθ · q̄̇₂)`.
//!
//! u₃ cannot fail: columns 1 and 2 of g₂ are parallel (both left actuators push the same
//! generalized directions), so without u₃ the rank is 1 (thesis §4.1.4).

use super::{check_positive_parameters, BacksteppingModel, PhysicalUnits, Plant, PlantError};
use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, Vector3};

/// The scenario file's `[system]` keys are the field names (`m_p`, `i_p` for the platform);
/// missing keys take the thesis's values.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlatformCh4 {
    /// `m1`: mass of actuator 1 (lower left), kg; default 1.0
    pub m1: f64,
    /// `m2`: mass of actuator 2 (upper left, carried by actuator 1), kg; default 1.0
    pub m2: f64,
    /// `m3`: mass of actuator 3 (right), kg; default 1.0
    pub m3: f64,
    /// `m_p`: platform mass, kg; default 10.0
    #[serde(rename = "m_p")]
    pub mp: f64,
    /// `i_p`: platform moment of inertia, kg·m²; default 1.0
    #[serde(rename = "i_p")]
    pub ip: f64,
    /// `b0`: base length between the left and right actuators, m; default 1.0
    pub b0: f64,
    /// `g`: gravitational acceleration, m/s²; default 9.81
    pub g: f64,
}

impl Default for PlatformCh4 {
    /// Thesis §4.6.1: m₁ = m₂ = m₃ = 1 kg, m_p = 10 kg, I_p = 1 kg·m², b₀ = 1 m; g = 9.81 m/s².
    fn default() -> Self {
        Self {
            m1: 1.0,
            m2: 1.0,
            m3: 1.0,
            mp: 10.0,
            ip: 1.0,
            b0: 1.0,
            g: 9.81,
        }
    }
}

const A: Vector3<f64> = Vector3::new(1.0, 1.0, 1.0);
const C: Vector3<f64> = Vector3::new(1.0, 1.0, -1.0);
const P: Matrix2x3<f64> = Matrix2x3::new(1.0, 1.0, 1.0, 1.0, 1.0, -1.0);

impl PlatformCh4 {
    fn k(&self, qb2: f64) -> f64 {
        self.b0 / (self.b0 * self.b0 + qb2 * qb2)
    }
    fn k_prime(&self, qb2: f64) -> f64 {
        let den = self.b0 * self.b0 + qb2 * qb2;
        -2.0 * self.b0 * qb2 / (den * den)
    }
    /// M(q) in actuator coordinates.
    pub fn mass_matrix(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let k = self.k(C.dot(q));
        Matrix3::from_diagonal(&Vector3::new(self.m1, self.m1 + self.m2, self.m3))
            + A * A.transpose() * (self.mp / 4.0)
            + C * C.transpose() * (self.ip * k * k)
    }
    /// C(q, q̇) in actuator coordinates.
    pub fn coriolis_matrix(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        let qb2 = C.dot(q);
        C * C.transpose() * (self.ip * self.k(qb2) * self.k_prime(qb2) * C.dot(qd))
    }
    /// G(q) in actuator coordinates, N (constant: gravity does not depend on q here).
    pub fn gravity_vector(&self) -> Vector3<f64> {
        Vector3::new(self.m1, self.m1 + self.m2, self.m3) * self.g + A * (self.mp * self.g / 2.0)
    }
    fn unpack(x: &DVector<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]))
    }
    /// M⁻¹ by Cholesky (M is SPD by construction).
    fn mass_inverse(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        self.mass_matrix(q).cholesky().expect("M is positive definite").inverse()
    }
}

impl Plant for PlatformCh4 {
    fn name(&self) -> &'static str {
        "platform_ch4"
    }
    fn state_dim(&self) -> usize {
        6
    }
    fn n_outputs(&self) -> usize {
        2
    }
    fn n_actuators(&self) -> usize {
        3
    }
    fn output_names(&self) -> Vec<String> {
        vec!["h".into(), "theta".into()]
    }
    fn physical_units(&self) -> PhysicalUnits {
        PhysicalUnits {
            outputs: &["m", "rad"],
            effort: "N",
        }
    }
    fn derivative(&self, x: &DVector<f64>, tau: &DVector<f64>, dx: &mut DVector<f64>) {
        let (q, qd) = Self::unpack(x);
        let rhs = Vector3::new(tau[0], tau[1], tau[2]) - self.coriolis_matrix(&q, &qd) * qd - self.gravity_vector();
        let qdd = self.mass_matrix(&q).cholesky().expect("M is positive definite").solve(&rhs);
        for i in 0..3 {
            dx[i] = qd[i];
            dx[3 + i] = qdd[i];
        }
    }
    fn output(&self, x: &DVector<f64>, y: &mut DVector<f64>) {
        let (q, _) = Self::unpack(x);
        y[0] = A.dot(&q) / 2.0;
        y[1] = (C.dot(&q) / self.b0).atan();
    }
    fn input_matrix(&self, x: &DVector<f64>, b: &mut DMatrix<f64>) {
        BacksteppingModel::g2(self, x, b)
    }
    fn energy(&self, x: &DVector<f64>) -> f64 {
        let (q, qd) = Self::unpack(x);
        let t = 0.5 * qd.dot(&(self.mass_matrix(&q) * qd));
        let v = self.g * (self.m1 * q[0] + (self.m1 + self.m2) * q[1] + self.m3 * q[2]) + self.mp * self.g * A.dot(&q) / 2.0;
        t + v
    }
    fn input_power(&self, x: &DVector<f64>, tau: &DVector<f64>) -> f64 {
        (0..3).map(|i| x[3 + i] * tau[i]).sum()
    }
    fn check_parameters(&self) -> Result<(), PlantError> {
        check_positive_parameters(&[
            ("m1", self.m1),
            ("m2", self.m2),
            ("m3", self.m3),
            ("m_p", self.mp),
            ("i_p", self.ip),
            ("b0", self.b0),
            ("g", self.g),
        ])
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
    /// Outputs (h, θ) and their rates; the left stack is split evenly (q₁ = q₂), which the
    /// thesis leaves open.
    fn initial_state(&self, y0: &[f64], ydot0: &[f64]) -> Result<DVector<f64>, PlantError> {
        if y0.len() != 2 || ydot0.len() != 2 {
            return Err(PlantError::InvalidInitial("platform_ch4 has 2 outputs (h, theta)".into()));
        }
        if y0[1].abs() >= std::f64::consts::FRAC_PI_2 {
            return Err(PlantError::InvalidInitial(format!(
                "theta = {} must lie strictly inside (-pi/2, pi/2)",
                y0[1]
            )));
        }
        let qb1 = 2.0 * y0[0];
        let qb2 = self.b0 * y0[1].tan();
        let qbd1 = 2.0 * ydot0[0];
        let qbd2 = ydot0[1] / self.k(qb2);
        let left = (qb1 + qb2) / 2.0;
        let right = (qb1 - qb2) / 2.0;
        let leftd = (qbd1 + qbd2) / 2.0;
        let rightd = (qbd1 - qbd2) / 2.0;
        Ok(DVector::from_vec(vec![
            left / 2.0,
            left / 2.0,
            right,
            leftd / 2.0,
            leftd / 2.0,
            rightd,
        ]))
    }
    fn as_backstepping(&self) -> Option<&dyn BacksteppingModel> {
        Some(self)
    }
}

impl BacksteppingModel for PlatformCh4 {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        3
    }
    fn split(&self, x: &DVector<f64>, x1: &mut DVector<f64>, x2: &mut DVector<f64>) {
        self.output(x, x1);
        let (_, qd) = Self::unpack(x);
        x2[0] = A.dot(&qd);
        x2[1] = C.dot(&qd);
    }
    fn f(&self, x1: &DVector<f64>, f: &mut DMatrix<f64>) {
        f.fill(0.0);
        f[(0, 0)] = 0.5;
        f[(1, 1)] = x1[1].cos().powi(2) / self.b0;
    }
    fn f_inv(&self, x1: &DVector<f64>, f_inv: &mut DMatrix<f64>) {
        f_inv.fill(0.0);
        f_inv[(0, 0)] = 2.0;
        f_inv[(1, 1)] = self.b0 / x1[1].cos().powi(2);
    }
    fn f_inv_dot(&self, x1: &DVector<f64>, x2: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.fill(0.0);
        out[(1, 1)] = 2.0 * x1[1].tan() * x2[1];
    }
    fn g1(&self, x: &DVector<f64>, g1: &mut DVector<f64>) {
        let (q, qd) = Self::unpack(x);
        let v = P * (self.mass_inverse(&q) * (self.coriolis_matrix(&q, &qd) * qd + self.gravity_vector()));
        g1[0] = -v[0];
        g1[1] = -v[1];
    }
    fn g2(&self, x: &DVector<f64>, g2: &mut DMatrix<f64>) {
        let (q, _) = Self::unpack(x);
        let m = P * self.mass_inverse(&q);
        for r in 0..2 {
            for c in 0..3 {
                g2[(r, c)] = m[(r, c)];
            }
        }
    }
}
